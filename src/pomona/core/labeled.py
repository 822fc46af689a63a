"""A frame together with its ground truth, as dataset loaders yield it."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from pomona.core.detections import Detections
from pomona.core.frames import RGBDFrame
from pomona.core.results import Fruit
from pomona.errors import InputError


@dataclass(frozen=True, eq=False, slots=True)
class LabeledFrame:
    """A frame and what is known to be in it.

    Args:
        frame: the sensor frame.
        truth: ground-truth 2D objects (boxes, optional masks). Per-object facts travel in
            ``truth.data``; loaders use these column names where they have them:
            ``"label"`` (dataset object id, str), ``"diameter_equatorial_mm"``,
            ``"diameter_polar_mm"`` (caliper), ``"occluded"`` (bool), ``"visible_fraction"``.
        fruits: ground-truth 3D fruits where known (synthetic scenes), index-aligned with
            ``truth`` when both are given.
        source: where it came from (file paths by role: ``{"color": ..., "depth": ...}``).
    """

    frame: RGBDFrame
    truth: Detections
    fruits: tuple[Fruit, ...] = ()
    source: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.frame, RGBDFrame):
            raise InputError("LabeledFrame.frame", "RGBDFrame", type(self.frame).__name__)
        if not isinstance(self.truth, Detections):
            raise InputError("LabeledFrame.truth", "Detections", type(self.truth).__name__)
        if self.truth.masks is not None and self.truth.masks.shape[1:] != self.frame.shape_hw:
            raise InputError(
                f"frame '{self.frame.frame_id}' ground-truth masks",
                f"size {self.frame.shape_hw} (HxW) like the frame",
                str(self.truth.masks.shape[1:]),
            )
        fruits = tuple(self.fruits)
        if fruits and len(fruits) != len(self.truth):
            raise InputError(
                f"frame '{self.frame.frame_id}' ground-truth fruits",
                f"{len(self.truth)} fruits, one per truth detection",
                str(len(fruits)),
            )
        object.__setattr__(self, "fruits", fruits)
        object.__setattr__(
            self, "source", MappingProxyType({str(k): str(v) for k, v in self.source.items()})
        )

    @property
    def frame_id(self) -> str:
        return self.frame.frame_id

    def truth_column(self, key: str) -> Any:
        """A ground-truth data column, or an error naming the frame and the missing column."""
        if key not in self.truth.data:
            raise InputError(
                f"frame '{self.frame_id}' ground truth",
                f"a '{key}' column",
                f"columns {sorted(self.truth.data)}",
            )
        return self.truth.data[key]
