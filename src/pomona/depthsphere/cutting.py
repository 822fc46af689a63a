"""Cutting depth from fruit size: 000 eq. 3–5 and Table 2.

Geometry (000 Fig. 5–6, eq. 3). The sensor's optical centre O is the centre of the depth sphere.
An ideal spherical fruit of radius ``R`` whose closest point A lies at distance ``R_A`` from O has
its centre at ``D = R_A + R`` on the ray O–A. The depth sphere of radius ``R_C = R_A + L``
(eq. 2, cutting depth ``L``) meets the fruit in a circle lying in a plane perpendicular to O–A at
``x = (R_C² − R² + D²) / (2D)`` from O, i.e. ``d = D − x = (2R² + 2(R − L)R_A − L²) / (2(R_A + R))``
from the fruit centre (the inner term of eq. 5). Its radius is

    R_C' = √(R² − d²)                                   (sphere cut, eq. 3 / eq. 5)

and for a *plane* cut (z = const, what a depth image cut "without conversion" is) at depth L behind
the closest point,

    R_C' = √(2RL − L²)                                  (plane cut, the R_A → ∞ limit of eq. 3)

Eq. 4 counts the depth points on that circle: its angular circumference ``2π R_C' / R_C``
(radians) times the sensor's pixels per radian, the smaller of ``m/θ0`` and ``n/φ0``, times the
safety factor ``k_a`` (0.8 in 000 §4.1):

    N1 = 2 k_a π R_C' / R_C · min(m/θ0, n/φ0)           (eq. 4; eq. 5 after substituting eq. 3)

Table 2's "minimum cutting depth" is the smallest integer L whose N1 reaches a required count. The
paper leaves open which radius, which distance and which required count it used; :func:`table2`
states the assumptions made here (:data:`TABLE2_ASSUMPTIONS`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from pomona.errors import InputError

__all__ = [
    "CITRUS_L_MM",
    "F200_FOV_DEG",
    "F200_RESOLUTION_WH",
    "PAPER_TABLE2",
    "TABLE2_ASSUMPTIONS",
    "Table2Row",
    "curve_points_n1",
    "intersection_radius_mm",
    "min_cutting_depth_mm",
    "paper_cutting_depth_mm",
    "table2",
]

CutMode = Literal["sphere", "plane"]

F200_RESOLUTION_WH = (640, 480)
"""RealSense F200 depth resolution (000 Table 1)."""
F200_FOV_DEG = (73.0, 59.0)
"""RealSense F200 depth field of view, horizontal × vertical (datasheet; 000 gives none)."""

PAPER_TABLE2: tuple[tuple[str, str, float, float, int], ...] = (
    # (variety key in pomona.synth.VARIETIES, paper name, Dp mm, De mm, L mm)
    ("jiangxinzhou-tangerine", "Jiangxinzhou tangerine", 43.2, 55.0, 5),
    ("yunnan-sugar-orange", "Yunnan sugar orange", 49.9, 54.3, 6),
    ("sichuan-orange", "Sichuan orange", 55.0, 68.7, 4),
    ("yongchun-ponkan", "Yongchun ponkan", 58.6, 75.0, 4),
    ("gannan-navel-orange", "Gannan navel orange", 66.9, 71.4, 4),
    ("egyptian-orange", "Egyptian orange", 86.6, 77.9, 3),
)
"""000 Table 2: mean polar and equatorial diameters and the paper's cutting depth L."""

CITRUS_L_MM: dict[str, int] = {row[0]: row[4] for row in PAPER_TABLE2}
"""The paper's cutting depth L (mm) by variety key (000 Table 2)."""

TABLE2_ASSUMPTIONS: tuple[str, ...] = (
    "fruit radius R = equatorial diameter / 2 (fruit hang with the polar axis vertical and the "
    "camera looks horizontally, so the front cap is curved with the equatorial radius)",
    "distance of the closest point R_A = 700 mm, the far end of the 160–700 mm range gate "
    "(N1 falls with distance, so this is the worst case of the 'depth of field')",
    "sensor: RealSense F200 640×480 depth with a 73°×59° field of view (datasheet)",
    "safety factor k_a = 0.8 (000 §4.1)",
    "required N1 = 50 points at R_A = 700 mm, so that an incomplete curve of >= 50 % of the "
    "circle (000 §4.1) keeps 25 points (the pixel threshold A(N0) of eq. 6 there)",
    "sphere cut (eq. 5); L is the smallest integer number of millimetres reaching the required N1",
)
"""What :func:`table2` assumes where 000 is silent (none of these was tuned to match)."""


def _positive(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v) or v <= 0:
        raise InputError(name, "a finite number > 0", repr(value))
    return v


def intersection_radius_mm(
    radius_mm: float,
    cutting_depth_mm: float,
    *,
    distance_mm: float,
    mode: CutMode = "sphere",
) -> float:
    """Radius R_C' of the intersection circle of a spherical fruit (000 eq. 3).

    Args:
        radius_mm: fruit radius R.
        cutting_depth_mm: cutting depth L (000 eq. 2), 0 < L ≤ 2R.
        distance_mm: distance R_A of the fruit's closest point from the sensor.
        mode: ``"sphere"`` (depth sphere of radius R_A + L centred on the sensor, eq. 3) or
            ``"plane"`` (the plane z = z_A + L; R_C' = √(2RL − L²)).
    """
    r = _positive("radius_mm", radius_mm)
    cut = _positive("cutting_depth_mm", cutting_depth_mm)
    ra = _positive("distance_mm", distance_mm)
    if mode == "plane":
        return math.sqrt(max(2 * r * cut - cut * cut, 0.0))
    if mode != "sphere":
        raise InputError("mode", "'sphere' or 'plane'", repr(mode))
    d = (2 * r * r + 2 * (r - cut) * ra - cut * cut) / (2 * (ra + r))
    return math.sqrt(max(r * r - d * d, 0.0))


def curve_points_n1(
    radius_mm: float,
    cutting_depth_mm: float,
    *,
    distance_mm: float,
    resolution_wh: tuple[int, int] = F200_RESOLUTION_WH,
    fov_deg: tuple[float, float] = F200_FOV_DEG,
    k_a: float = 0.8,
    mode: CutMode = "sphere",
) -> float:
    """Number N1 of depth points on the intersection circle (000 eq. 4–5).

    ``N1 = 2 k_a π R_C' / R_C · min(m/θ0, n/φ0)`` with ``R_C = R_A + L`` (eq. 2), ``R_C'`` from
    :func:`intersection_radius_mm` and the field of view in radians. In ``"plane"`` mode the circle
    lies at z = R_A + L and the same expression holds with R_C the z of the circle's plane.
    """
    m, n = (int(x) for x in resolution_wh)
    if m <= 0 or n <= 0:
        raise InputError("resolution_wh", "two positive pixel counts", repr(resolution_wh))
    th = math.radians(_positive("fov_deg[0]", fov_deg[0]))
    ph = math.radians(_positive("fov_deg[1]", fov_deg[1]))
    ka = _positive("k_a", k_a)
    rc_prime = intersection_radius_mm(
        radius_mm, cutting_depth_mm, distance_mm=distance_mm, mode=mode
    )
    rc = float(distance_mm) + float(cutting_depth_mm)
    return 2 * ka * math.pi * rc_prime / rc * min(m / th, n / ph)


def min_cutting_depth_mm(
    radius_mm: float,
    *,
    resolution_wh: tuple[int, int] = F200_RESOLUTION_WH,
    fov_deg: tuple[float, float] = F200_FOV_DEG,
    distance_mm: float = 700.0,
    k_a: float = 0.8,
    n_required: float = 50.0,
    mode: CutMode = "sphere",
) -> int:
    """The smallest integer cutting depth L (mm) whose N1 (eq. 5) reaches ``n_required``.

    000 §4.1: "the values of minimum cutting depth L (integer-valued)". Raises
    :class:`InputError` when no L up to the fruit diameter is enough."""
    r = _positive("radius_mm", radius_mm)
    for cut in range(1, int(2 * r) + 1):
        n1 = curve_points_n1(
            r,
            float(cut),
            distance_mm=distance_mm,
            resolution_wh=resolution_wh,
            fov_deg=fov_deg,
            k_a=k_a,
            mode=mode,
        )
        if n1 >= n_required:
            return cut
    raise InputError(
        "min_cutting_depth_mm",
        f"a fruit large enough for N1 >= {n_required} at {distance_mm} mm",
        f"radius {r} mm",
    )


@dataclass(frozen=True, slots=True)
class Table2Row:
    """One variety of 000 Table 2 with the cutting depth computed here beside the paper's."""

    variety: str
    name: str
    diameter_polar_mm: float
    diameter_equatorial_mm: float
    rho: float
    paper_cutting_depth_mm: int
    cutting_depth_mm: int
    n1_at_l: float
    intersection_radius_mm: float


def table2(
    *,
    distance_mm: float = 700.0,
    n_required: float = 50.0,
    k_a: float = 0.8,
    resolution_wh: tuple[int, int] = F200_RESOLUTION_WH,
    fov_deg: tuple[float, float] = F200_FOV_DEG,
    mode: CutMode = "sphere",
) -> list[Table2Row]:
    """000 Table 2 recomputed with eq. 5 under :data:`TABLE2_ASSUMPTIONS`."""
    rows = []
    for key, name, dp, de, paper_l in PAPER_TABLE2:
        r = de / 2
        cut = min_cutting_depth_mm(
            r,
            resolution_wh=resolution_wh,
            fov_deg=fov_deg,
            distance_mm=distance_mm,
            k_a=k_a,
            n_required=n_required,
            mode=mode,
        )
        n1 = curve_points_n1(
            r,
            float(cut),
            distance_mm=distance_mm,
            resolution_wh=resolution_wh,
            fov_deg=fov_deg,
            k_a=k_a,
            mode=mode,
        )
        rows.append(
            Table2Row(
                variety=key,
                name=name,
                diameter_polar_mm=dp,
                diameter_equatorial_mm=de,
                rho=round(dp / de, 3),
                paper_cutting_depth_mm=paper_l,
                cutting_depth_mm=cut,
                n1_at_l=n1,
                intersection_radius_mm=intersection_radius_mm(
                    r, float(cut), distance_mm=distance_mm, mode=mode
                ),
            )
        )
    return rows


def paper_cutting_depth_mm(variety: str | None, *, default: float = 5.0) -> float:
    """The paper's Table 2 cutting depth for a variety key (``default`` for others)."""
    for key, _name, _dp, _de, cut in PAPER_TABLE2:
        if key == variety:
            return float(cut)
    return float(default)
