"""000 eq. 3–5 and Table 2."""

from __future__ import annotations

import math

import pytest

from pomona.depthsphere.cutting import (
    PAPER_TABLE2,
    TABLE2_ASSUMPTIONS,
    curve_points_n1,
    intersection_radius_mm,
    min_cutting_depth_mm,
    paper_cutting_depth_mm,
    table2,
)
from pomona.errors import InputError


def test_plane_cut_radius_is_sqrt_2rl_minus_l2() -> None:
    assert intersection_radius_mm(27.5, 5.0, distance_mm=300, mode="plane") == pytest.approx(
        math.sqrt(2 * 27.5 * 5 - 25)
    )


def test_sphere_cut_radius_matches_direct_geometry() -> None:
    # fruit centre at D = R_A + R on the axis; depth sphere radius R_C = R_A + L
    r, cut, ra = 30.0, 6.0, 250.0
    d, rc = ra + r, ra + cut
    x = (rc**2 - r**2 + d**2) / (2 * d)  # plane of the circle, from the sensor
    expected = math.sqrt(rc**2 - x**2)
    assert intersection_radius_mm(r, cut, distance_mm=ra) == pytest.approx(expected, rel=1e-9)
    # eq. 3: L = R_C − √(R_C² − R_C'²) + R − √(R² − R_C'²)
    rcp = expected
    lhs = rc - math.sqrt(rc**2 - rcp**2) + r - math.sqrt(r**2 - rcp**2)
    assert lhs == pytest.approx(cut, rel=1e-9)
    # far away the sphere cut tends to the plane cut
    far = intersection_radius_mm(r, cut, distance_mm=1e7)
    plane = intersection_radius_mm(r, cut, distance_mm=1, mode="plane")
    assert far == pytest.approx(plane, rel=1e-4)


def test_n1_is_circumference_in_pixels_times_ka() -> None:
    n1 = curve_points_n1(27.5, 5.0, distance_mm=300, resolution_wh=(640, 480), fov_deg=(73, 59))
    ppr = min(640 / math.radians(73), 480 / math.radians(59))
    rcp = intersection_radius_mm(27.5, 5.0, distance_mm=300)
    assert n1 == pytest.approx(2 * 0.8 * math.pi * rcp / 305 * ppr)
    # more points closer, with a deeper cut and with a larger fruit
    assert curve_points_n1(27.5, 5.0, distance_mm=200) > n1
    assert curve_points_n1(27.5, 6.0, distance_mm=300) > n1
    assert curve_points_n1(40.0, 5.0, distance_mm=300) > n1


def test_min_cutting_depth_falls_with_fruit_size() -> None:
    depths = [min_cutting_depth_mm(r) for r in (20.0, 27.5, 35.0, 45.0)]
    assert depths == sorted(depths, reverse=True)
    with pytest.raises(InputError, match="radius_mm"):
        min_cutting_depth_mm(-1.0)


def test_table2_within_one_mm_of_the_paper() -> None:
    rows = table2()
    assert [r.variety for r in rows] == [row[0] for row in PAPER_TABLE2]
    for r in rows:
        assert abs(r.cutting_depth_mm - r.paper_cutting_depth_mm) <= 1, r
        assert r.n1_at_l >= 50
    assert len(TABLE2_ASSUMPTIONS) >= 4
    assert paper_cutting_depth_mm("egyptian-orange") == 3
    assert paper_cutting_depth_mm("apple") == 5
