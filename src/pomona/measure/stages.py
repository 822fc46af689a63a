"""Pipeline stages of the measurement package (registered on import by :mod:`pomona.pipeline`)."""

from __future__ import annotations

from typing import Any

from pomona.measure.size import DEFAULT_METHOD, measure_fruits
from pomona.pipeline import FrameState, register_stage


@register_stage(
    "measure",
    kind="measure",
    description="3D centre and polar/equatorial diameters of each detected fruit from depth "
    f"(method: {DEFAULT_METHOD} by default; ellipse-poles is 003's)",
)
def _measure(state: FrameState, *, method: str = DEFAULT_METHOD, **options: Any) -> FrameState:
    detections = state.require_detections("measure")
    return state.replace(fruits=measure_fruits(state.frame, detections, method=method, **options))
