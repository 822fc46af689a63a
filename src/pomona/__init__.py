"""pomona: fruit perception for harvesting and phenotyping robots.

The core types live in :mod:`pomona.core`; camera geometry in :mod:`pomona.camera`; readers and
writers in :mod:`pomona.io`; metrics in :mod:`pomona.evaluate`. Conventions (units, frames, pixel
centres) are on one page: ``docs/conventions.md``.
"""

from __future__ import annotations

from pomona.core import (
    SCHEMA_VERSION,
    CameraIntrinsics,
    Detections,
    Fruit,
    FruitQuality,
    LabeledFrame,
    RGBDFrame,
    SceneResult,
    StereoFrame,
    StereoRig,
    Transform,
)
from pomona.errors import DataFileError, FrameMismatchError, InputError, PomonaError

__version__ = "0.1.0"

__all__ = [
    "SCHEMA_VERSION",
    "CameraIntrinsics",
    "DataFileError",
    "Detections",
    "FrameMismatchError",
    "Fruit",
    "FruitQuality",
    "InputError",
    "LabeledFrame",
    "PomonaError",
    "RGBDFrame",
    "SceneResult",
    "StereoFrame",
    "StereoRig",
    "Transform",
    "__version__",
]
