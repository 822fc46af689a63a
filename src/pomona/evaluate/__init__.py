"""Metrics that compare any pomona stage with ground truth, the way the papers report them.

* :mod:`~pomona.evaluate.detection`: box IoU, greedy matching, precision/recall/F1, average
  precision (PASCAL VOC all-point and 11-point).
* :mod:`~pomona.evaluate.pixel`: per-class pixel precision, recall, F1, IoU, confusion matrix
  (004 §3, 003 §2.3).
* :mod:`~pomona.evaluate.size`: MAE, SD of the absolute error, RMSE, MAPE of sizes (003 Table 1).
* :mod:`~pomona.evaluate.position`: 3D position error, overall and by range (002 Fig. 9).
* :mod:`~pomona.evaluate.angles`: angle error between directions, e.g. stem axes (001 θ).
* :mod:`~pomona.evaluate.stereo`: stereo matching success rate per condition (002 Table 2).

Every result is a frozen dataclass whose ``to_dict()`` returns plain JSON-able values. No figure is
ever NaN: empty cases follow the rule stated in each module.
"""

from __future__ import annotations

from pomona.evaluate.angles import AngleErrorStats, angle_error_deg, angle_error_stats
from pomona.evaluate.detection import (
    DetectionMatch,
    DetectionSummary,
    average_precision,
    box_iou,
    detection_arrays,
    match_detections,
    summarize_detections,
)
from pomona.evaluate.pixel import (
    ClassPixelMetrics,
    MaskMetrics,
    PixelMetrics,
    mask_metrics,
    pixel_metrics,
)
from pomona.evaluate.position import (
    FIG9_BIN_EDGES_M,
    PositionErrorByRange,
    PositionErrorStats,
    RangeBinError,
    position_error_by_range,
    position_error_stats,
)
from pomona.evaluate.size import SizeErrorStats, size_error_stats
from pomona.evaluate.stereo import (
    MatchRateRow,
    StereoMatchRates,
    count_match_outcomes,
    stereo_match_rates,
)

__all__ = [
    "FIG9_BIN_EDGES_M",
    "AngleErrorStats",
    "ClassPixelMetrics",
    "DetectionMatch",
    "DetectionSummary",
    "MaskMetrics",
    "MatchRateRow",
    "PixelMetrics",
    "PositionErrorByRange",
    "PositionErrorStats",
    "RangeBinError",
    "SizeErrorStats",
    "StereoMatchRates",
    "angle_error_deg",
    "angle_error_stats",
    "average_precision",
    "box_iou",
    "count_match_outcomes",
    "detection_arrays",
    "mask_metrics",
    "match_detections",
    "pixel_metrics",
    "position_error_by_range",
    "position_error_stats",
    "size_error_stats",
    "stereo_match_rates",
    "summarize_detections",
]
