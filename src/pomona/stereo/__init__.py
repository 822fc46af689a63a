"""Stereo fruit localisation (002): window zooming, NCC epipolar matching, triangulation.

``localise_pair(frame, detector=..., params=StereoParams())`` → :class:`~pomona.core.SceneResult`.
See docs/stereo.md for the method, the choices made where 002's Algorithm 1 is ambiguous, and
the evaluation (``pomona eval stereo``).
"""

from __future__ import annotations

from pomona.stereo.detect import Detector, colour_detector, pad_boxes
from pomona.stereo.localise import (
    StereoBatchItem,
    localise_pair,
    localise_rectified,
    pairs_from_folder,
    run_stereo_batch,
)
from pomona.stereo.match import MATCH_STATUS, MatchOutcome, match_labels
from pomona.stereo.ncc import (
    masked_ncc_brute_force,
    masked_ncc_row_scores,
    ncc_brute_force,
    ncc_row_scores,
    search_row,
)
from pomona.stereo.params import StereoParams
from pomona.stereo.silhouette import (
    EllipseFit,
    SilhouetteFit,
    outline_points_px,
    robust_ellipse,
    silhouette_centre,
)
from pomona.stereo.sphere import (
    SphereFit,
    fruit_circle_px,
    sphere_disparity_gain,
    sphere_ncc_scores,
    sphere_refine,
)
from pomona.stereo.zoom import ZoomResult, box_pixels, window_zoom

__all__ = [
    "MATCH_STATUS",
    "Detector",
    "EllipseFit",
    "MatchOutcome",
    "SilhouetteFit",
    "SphereFit",
    "StereoBatchItem",
    "StereoParams",
    "ZoomResult",
    "box_pixels",
    "colour_detector",
    "fruit_circle_px",
    "localise_pair",
    "localise_rectified",
    "masked_ncc_brute_force",
    "masked_ncc_row_scores",
    "match_labels",
    "ncc_brute_force",
    "ncc_row_scores",
    "outline_points_px",
    "pad_boxes",
    "pairs_from_folder",
    "robust_ellipse",
    "run_stereo_batch",
    "search_row",
    "silhouette_centre",
    "sphere_disparity_gain",
    "sphere_ncc_scores",
    "sphere_refine",
    "window_zoom",
]
