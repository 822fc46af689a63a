"""Synthetic orchard scenes with exact ground truth: RGB, depth, IR and stereo.

A :class:`Scene` is a frozen description of fruit (spheroids with stems), leaves (curved blades),
branches and twigs (capsules), canopy cores, a background (ground, far canopy, sky), a lighting
preset and a sensor. :func:`generate_scene` draws one from a preset that reproduces a test
condition of the seeds (:data:`PRESETS`); :func:`render_rgbd` ray-casts it into a
:class:`~pomona.core.LabeledFrame` (colour, registered depth with the sensor's noise, IR, visible
fruit masks and boxes, visible fractions, 3D fruit in the camera frame, class map, camera pose);
:func:`render_stereo` renders a rectified pair with true disparity; :func:`render_dataset` writes
a dataset that :func:`pomona.io.datasets.open_dataset` reads; :func:`write_previews` draws PNGs a
person can check.

Example::

    from pomona.synth import generate_scene, render_rgbd
    scene = generate_scene("close-shot", seed=0, lighting="dark")
    frame = render_rgbd(scene)          # LabeledFrame
    frame.truth.data["visible_fraction"], frame.fruits[0].center_m

Everything is seeded: the same preset, seed and overrides give the same bytes.
"""

from __future__ import annotations

from pomona.synth.dataset import frame_seed, render_dataset, render_sample
from pomona.synth.lighting import CONDITIONS_002, LIGHTING_PRESETS, make_lighting
from pomona.synth.presets import OVERRIDES, PRESETS, generate_scene
from pomona.synth.previews import contact_sheet, write_previews
from pomona.synth.render import OCCLUDED_BELOW, TRUTH_COLUMNS, Rendered, render, render_rgbd
from pomona.synth.scene import (
    Background,
    BranchSpec,
    CanopySpec,
    FruitSpec,
    LeafSpec,
    Lighting,
    Scene,
    StemSpec,
    look_at,
)
from pomona.synth.sensors import SENSORS, Sensor, get_sensor
from pomona.synth.stereo import StereoSample, render_stereo, right_camera_pose
from pomona.synth.varieties import CITRUS_VARIETIES, VARIETIES, Variety, draw_diameters_mm

__all__ = [
    "CITRUS_VARIETIES",
    "CONDITIONS_002",
    "LIGHTING_PRESETS",
    "OCCLUDED_BELOW",
    "OVERRIDES",
    "PRESETS",
    "SENSORS",
    "TRUTH_COLUMNS",
    "VARIETIES",
    "Background",
    "BranchSpec",
    "CanopySpec",
    "FruitSpec",
    "LeafSpec",
    "Lighting",
    "Rendered",
    "Scene",
    "Sensor",
    "StemSpec",
    "StereoSample",
    "Variety",
    "contact_sheet",
    "draw_diameters_mm",
    "frame_seed",
    "generate_scene",
    "get_sensor",
    "look_at",
    "make_lighting",
    "render",
    "render_dataset",
    "render_rgbd",
    "render_sample",
    "render_stereo",
    "right_camera_pose",
    "write_previews",
]
