"""Pipeline stages of the measurement package (registered on import by :mod:`pomona.pipeline`)."""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from pomona.camera import depth_to_valid_points
from pomona.core import Detections, Fruit, FruitQuality, RGBDFrame
from pomona.measure.sphere import fit_sphere_robust
from pomona.pipeline import FrameState, register_stage

MIN_POINTS = 50
"""Fewer valid depth points than this inside a (shrunken) mask: the fruit is flagged, not sized."""
PLAUSIBLE_DIAMETER_MM = (20.0, 240.0)
"""A fitted diameter outside this range is flagged ``size_implausible`` and not reported."""


def measure_sphere_fit(
    frame: RGBDFrame,
    detections: Detections,
    *,
    min_points: int = MIN_POINTS,
    erode_px: int = 2,
) -> tuple[Fruit, ...]:
    """Centre and diameter of every detected fruit from a robust sphere fit to its depth points.

    Each mask is eroded by ``erode_px`` pixels first, so silhouette pixels whose depth mixes fruit
    and background are not used; :func:`~pomona.measure.fit_sphere_robust` rejects the remaining
    outliers. A sphere has one diameter: it is reported as the equatorial diameter, the polar
    diameter is left unknown. Fruit with fewer than ``min_points`` valid points are flagged
    ``too_little_depth``, fits outside :data:`PLAUSIBLE_DIAMETER_MM` ``size_implausible``;
    neither is sized.
    """
    depth = frame.require_depth()
    intrinsics = frame.require_intrinsics()
    if detections.masks is None:
        raise ValueError("measure_sphere_fit needs instance masks")
    kernel = np.ones((3, 3), np.uint8)
    visible = detections.data.get("visible_fraction")
    labels = detections.data.get("label")
    fruits = []
    for i in range(len(detections)):
        mask = detections.masks[i]
        if erode_px:
            mask = cv2.erode(mask.astype(np.uint8), kernel, iterations=erode_px).astype(bool)
        points, _ = depth_to_valid_points(depth, intrinsics, mask=mask)
        quality: dict[str, Any] = {
            "valid_depth_count": len(points),
            "visible_fraction": None if visible is None else float(visible[i]),
        }
        common: dict[str, Any] = {
            "fruit_id": i,
            "box_xyxy_px": detections.xyxy_px[i],
            "class_name": detections.class_labels[i],
            "label": "" if labels is None else str(labels[i]),
            "score": float(detections.scores[i]) if detections.scores is not None else 1.0,
            "method": "sphere-fit",
        }
        if len(points) < min_points:
            flags: tuple[str, ...] = ("too_little_depth",)
        else:
            fit = fit_sphere_robust(points)
            diameter_mm = 2000.0 * fit.radius_m
            lo, hi = PLAUSIBLE_DIAMETER_MM
            if lo <= diameter_mm <= hi:
                fruits.append(
                    Fruit(
                        **common,
                        center_m=fit.center_m,
                        diameter_equatorial_mm=diameter_mm,
                        quality=FruitQuality(**quality),
                    )
                )
                continue
            flags = ("size_implausible",)
        fruits.append(Fruit(**common, quality=FruitQuality(**quality, flags=flags)))
    return tuple(fruits)


@register_stage(
    "measure",
    kind="measure",
    description="3D centre and diameter of each detected fruit from its registered depth",
)
def _measure(state: FrameState, *, min_points: int = MIN_POINTS, erode_px: int = 2) -> FrameState:
    detections = state.require_detections("measure")
    fruits = measure_sphere_fit(state.frame, detections, min_points=min_points, erode_px=erode_px)
    return state.replace(fruits=fruits)
