"""The segmentation stage as the pipeline calls it: frame → 004 label map → fruit instances
(003 §2.4) and branch instances (004 §3). Registered under the name :data:`STAGE_NAME`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pomona.core import Detections, RGBDFrame
from pomona.detect.instances import branch_instances, fruit_instances
from pomona.segment.svm import BRANCH, FRUIT, SvmColorModel, classify, default_model

STAGE_NAME = "svm"
"""Name of this stage in a pipeline config."""


@dataclass(frozen=True)
class SegmentOptions:
    """Settings of :func:`segment_image` (defaults: 004 + 003 §2.4)."""

    min_area_px: int = 64
    closing_radius_px: int = 2
    max_eccentricity: float | None = None
    split_touching: bool = False
    postprocess: bool = True


def segment_image(
    rgb: Any,
    *,
    model: SvmColorModel | None = None,
    options: SegmentOptions | None = None,
) -> tuple[NDArray[np.uint8], Detections, Detections]:
    """``(label_map, fruit, branches)`` of an RGB uint8 image: LUT SVM classification with
    004's area threshold and hole filling, then fruit instances with ellipses and poles and
    branch instances with widths."""
    o = options or SegmentOptions()
    labels = classify(rgb, model, postprocess=o.postprocess, min_area_px=o.min_area_px)
    fruit = fruit_instances(
        labels == FRUIT,
        min_area_px=o.min_area_px,
        closing_radius_px=o.closing_radius_px,
        max_eccentricity=o.max_eccentricity,
        split_touching=o.split_touching,
    )
    branches = branch_instances(labels == BRANCH, min_area_px=o.min_area_px)
    return labels, fruit, branches


def segment_frame(
    frame: RGBDFrame,
    *,
    model: SvmColorModel | None = None,
    options: SegmentOptions | None = None,
) -> tuple[NDArray[np.uint8], Detections]:
    """The pipeline entry point: ``(label_map, fruit Detections)`` of a frame's colour image
    (the shipped default model when ``model`` is None)."""
    labels, fruit, _ = segment_image(
        frame.require_color(),
        model=model if model is not None else default_model(),
        options=options,
    )
    return labels, fruit
