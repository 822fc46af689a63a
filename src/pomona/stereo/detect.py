"""Recognisers for both images of a pair, behind one signature ``detector(rgb) -> Detections``.

002 recognises fruit with Faster R-CNN; any pomona detector that returns boxes (and, for window
zooming's target/non-target mask, instance masks) plugs in here. Until the colour segmentation
(``pomona.segment``) and the deep detector land, :func:`colour_detector` — a red/orange/yellow hue
threshold with connected components — is the built-in one; :func:`pad_boxes` loosens tight
(ground-truth) boxes the way a detector's boxes are "not tangent to the target contour" (002
Fig. 4a).
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np
from numpy.typing import NDArray

from pomona.core.detections import Detections
from pomona.errors import InputError, describe_array

__all__ = ["Detector", "colour_detector", "pad_boxes"]

Detector = Callable[[NDArray[np.uint8]], Detections]
"""A recogniser: RGB uint8 (H, W, 3) → fruit :class:`Detections` (masks where it has them)."""


def colour_detector(
    rgb: NDArray[np.uint8],
    *,
    min_area_px: int = 150,
    min_saturation: int = 90,
    min_value: int = 40,
) -> Detections:
    """Fruit by hue: red, orange and yellow pixels (OpenCV hue < 32 or > 165 of 180) that are
    saturated and not dark, opened 3×3, split into connected components of ``min_area_px`` or
    more. Returns boxes, masks and ``scores`` = 1."""
    image = np.asarray(rgb)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise InputError("rgb", "RGB uint8 array of shape (H, W, 3)", describe_array(image))
    hsv = cv2.cvtColor(image, cv2.COLOR_RGB2HSV)
    h, s, v = hsv[..., 0], hsv[..., 1], hsv[..., 2]
    fruit = ((h < 32) | (h > 165)) & (s >= min_saturation) & (v >= min_value)
    mask = cv2.morphologyEx(fruit.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    n, lab, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    keep = [i for i in range(1, n) if stats[i, cv2.CC_STAT_AREA] >= min_area_px]
    if not keep:
        return Detections.empty(mask_shape_hw=(image.shape[0], image.shape[1]))
    boxes = np.array(
        [
            (
                stats[i, 0] - 0.5,
                stats[i, 1] - 0.5,
                stats[i, 0] + stats[i, 2] - 0.5,
                stats[i, 1] + stats[i, 3] - 0.5,
            )
            for i in keep
        ],
        dtype=np.float64,
    )
    masks = lab[None, :, :] == np.array(keep, dtype=lab.dtype)[:, None, None]
    return Detections(boxes, masks=masks)


def pad_boxes(detections: Detections, *, frac: float, shape_hw: tuple[int, int]) -> Detections:
    """Boxes grown by ``frac`` of their size on every side (clipped to the image); masks kept."""
    b = np.array(detections.xyxy_px, dtype=np.float64)
    if b.shape[0] == 0 or frac == 0:
        return detections
    w = b[:, 2] - b[:, 0]
    h = b[:, 3] - b[:, 1]
    b[:, 0] -= frac * w
    b[:, 2] += frac * w
    b[:, 1] -= frac * h
    b[:, 3] += frac * h
    b[:, [0, 2]] = np.clip(b[:, [0, 2]], -0.5, shape_hw[1] - 0.5)
    b[:, [1, 3]] = np.clip(b[:, [1, 3]], -0.5, shape_hw[0] - 0.5)
    return Detections(
        b,
        scores=detections.scores,
        class_ids=detections.class_ids,
        masks=detections.masks,
        data=dict(detections.data),
        class_names=detections.class_names,
    )
