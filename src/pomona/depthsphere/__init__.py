"""Close-shot fruit recognition from depth alone by depth-sphere cutting (000).

:func:`recognise` takes a z-depth image and its intrinsics and returns fruit
:class:`~pomona.core.Detections`; :mod:`~pomona.depthsphere.cutting` gives the cutting depth from
fruit size (000 eq. 3–5, Table 2); :mod:`~pomona.depthsphere.experiments` reproduces 000 §4 on
synthetic close shots (``pomona eval depthsphere``). See ``docs/depthsphere.md``.
"""

from __future__ import annotations

from pomona.depthsphere.cutting import (
    CITRUS_L_MM,
    TABLE2_ASSUMPTIONS,
    curve_points_n1,
    intersection_radius_mm,
    min_cutting_depth_mm,
    paper_cutting_depth_mm,
    table2,
)
from pomona.depthsphere.recognise import (
    PAPER_PARAMS,
    DepthSphereDebug,
    DepthSphereParams,
    improved_params,
    recognise,
    recognise_frame,
    successive_params,
)

__all__ = [
    "CITRUS_L_MM",
    "PAPER_PARAMS",
    "TABLE2_ASSUMPTIONS",
    "DepthSphereDebug",
    "DepthSphereParams",
    "curve_points_n1",
    "improved_params",
    "intersection_radius_mm",
    "min_cutting_depth_mm",
    "paper_cutting_depth_mm",
    "recognise",
    "recognise_frame",
    "successive_params",
    "table2",
]
