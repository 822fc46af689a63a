"""Synthetic labelled frames drawn with numpy (the shared real datasets: tests/conftest.py)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from pomona.core import CameraIntrinsics, Detections, Fruit, LabeledFrame, RGBDFrame, Transform

CLASSES = ("apple", "pear")


def disc(shape_hw: tuple[int, int], cx: float, cy: float, r: float) -> np.ndarray:
    v, u = np.mgrid[: shape_hw[0], : shape_hw[1]]
    return (u - cx) ** 2 + (v - cy) ** 2 <= r**2


def make_frame(
    frame_id: str,
    *,
    seed: int,
    shape_hw: tuple[int, int] = (40, 60),
    n: int = 3,
    color: bool = True,
    depth: bool = True,
    ir: bool = True,
    fruits: bool = True,
    semantic: bool = True,
    split: str | None = None,
) -> LabeledFrame:
    """A frame with ``n`` disc-shaped objects: masks, boxes from the masks (shifted by a random
    sub-pixel amount so boxes are not pixel-aligned), two classes, data columns with a NaN."""
    rng = np.random.default_rng(seed)
    h, w = shape_hw
    image = rng.integers(0, 60, size=(h, w, 3), dtype=np.uint8)
    masks = []
    for _ in range(n):
        r = rng.uniform(3, 8)
        masks.append(disc(shape_hw, rng.uniform(r, w - r), rng.uniform(r, h - r), r))
    masks_a = np.array(masks, dtype=bool).reshape(n, h, w)
    for m in masks_a:
        image[m] = (200, 30, 30)
    depth_m = (rng.integers(300, 2000, size=shape_hw) / 1000).astype(np.float32)
    depth_m[rng.random(shape_hw) < 0.2] = np.nan
    det = Detections.from_masks(
        masks_a,
        class_ids=rng.integers(0, 2, size=n),
        scores=np.ones(n),
        data={
            "label": np.array([f"{frame_id}-{k}" for k in range(n)]),
            "diameter_equatorial_mm": rng.uniform(50, 90, size=n),
            "occluded": rng.random(n) < 0.5,
            "visible_fraction": np.where(np.arange(n) == 0, np.nan, rng.random(n)),
        },
        class_names=CLASSES,
    )
    # sub-pixel boxes (as a detector or a synthetic renderer gives): not on any pixel grid
    boxes = det.xyxy_px + rng.uniform(-0.3, 0.3, size=(n, 4)) * np.array([1, 1, -1, -1])
    boxes = np.clip(boxes, -0.5, [w - 0.5, h - 0.5, w - 0.5, h - 0.5])
    det = Detections(
        boxes,
        scores=det.scores,
        class_ids=det.class_ids,
        masks=det.masks,
        data=det.data,
        class_names=CLASSES,
    )
    intr = CameraIntrinsics(50.0, 51.0, w / 2 - 0.5, h / 2 - 0.5, w, h, name="synthetic")
    truth_fruits: tuple[Fruit, ...] = ()
    if fruits and n:
        truth_fruits = tuple(
            Fruit(
                fruit_id=k,
                center_m=rng.uniform(-0.2, 0.2, size=3) + np.array([0.0, 0.0, 1.0]),
                diameter_polar_mm=float(rng.uniform(50, 80)),
                diameter_equatorial_mm=float(det.data["diameter_equatorial_mm"][k]),
                box_xyxy_px=det.xyxy_px[k],
                class_name=CLASSES[int(det.class_ids[k])],  # type: ignore[index]
                label=f"{frame_id}-{k}",
            )
            for k in range(n)
        )
    frame = RGBDFrame(
        image if color else None,
        depth_m if depth else None,
        intr,
        rng.integers(0, 4000, size=shape_hw).astype(np.uint16) if ir else None,
        1_700_000_000.25 + seed,
        frame_id,
    )
    sem = None
    if semantic:
        sem = np.zeros(shape_hw, dtype=np.int32)
        sem[masks_a.any(axis=0)] = 1
        sem[:3] = 2
    pose = Transform(np.eye(3), np.array([0.1, 0.0, seed * 0.5]), "world", "camera")
    return LabeledFrame(
        frame,
        det,
        fruits=truth_fruits,
        semantic=sem,
        camera_pose=pose,
        source={"split": split} if split else {},
    )


@pytest.fixture
def frames() -> list[LabeledFrame]:
    """Four colour frames (one without objects) with masks, depth, IR and 3D fruits."""
    return [
        make_frame("f0", seed=0),
        make_frame("f1", seed=1, n=4),
        make_frame("empty", seed=2, n=0, fruits=False),
        make_frame("f3", seed=3, n=2, fruits=False, semantic=False, ir=False),
    ]


@pytest.fixture
def frame_factory() -> Callable[..., LabeledFrame]:
    return make_frame
