"""Each step of 000 §3 on constructed point clouds."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from pomona.core import RGBDFrame
from pomona.depthsphere import DepthSphereParams, recognise, recognise_frame
from pomona.depthsphere.cutting import intersection_radius_mm
from pomona.depthsphere.recognise import (
    closest_point,
    cluster_aggregates,
    contour_pixels,
    curve_domains,
    cut_distance_m,
    eccentricity_from_moments,
    neighbour_max_distance,
    range_gate,
    remove_thin_branches,
    split_isolated,
    successive_cuts,
)
from pomona.errors import InputError

from ._clouds import F200, compose, plane_z, sphere_z

R_M = 0.03


def _ring(radius: float, start: float, stop: float) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(start, stop, 2000)
    u = np.round(200 + radius * np.cos(t)).astype(np.int32)
    v = np.round(200 + radius * np.sin(t)).astype(np.int32)
    uv = np.unique(np.stack([u, v], 1), axis=0)
    return uv[:, 0], uv[:, 1]


@pytest.mark.parametrize("mode", ["plane", "sphere"])
def test_sphere_cut_gives_the_circle_eq3_predicts(mode: str) -> None:
    z = compose(sphere_z((0.01, -0.005, 0.3 + R_M), R_M)).astype(np.float32)
    labels = np.where(np.isfinite(z), 1, 0).astype(np.int32)
    dist = cut_distance_m(z, F200, mode=mode)  # type: ignore[arg-type]
    _i, r_a = closest_point(dist[labels > 0])
    cut = 0.005
    on = contour_pixels(dist, neighbour_max_distance(dist, labels), radius=r_a + cut)
    vs, us = np.nonzero(on)
    doms = curve_domains(us.astype(np.int32), vs.astype(np.int32), e0=0.9, min_px=25)
    assert len(doms) == 1
    assert doms[0].passed
    assert doms[0].eccentricity < 0.2
    _cu, _cv, r_px = doms[0].circle_px
    # the circle's radius in mm: pixel radius × distance of its plane / f
    if mode == "plane":
        r_mm = r_px * (r_a + cut) / F200.fx * 1000
        want = intersection_radius_mm(R_M * 1000, cut * 1000, distance_mm=r_a * 1000, mode="plane")
    else:
        want = intersection_radius_mm(R_M * 1000, cut * 1000, distance_mm=r_a * 1000)
        x = math.sqrt((r_a + cut) ** 2 - (want / 1000) ** 2)  # plane of the circle
        r_mm = r_px * x / F200.fx * 1000
    assert r_mm == pytest.approx(want, rel=0.06)
    assert abs(doms[0].pixel_count - 2 * math.pi * r_px) < 0.35 * 2 * math.pi * r_px


def test_eccentricity_circle_half_circle_line() -> None:
    for (start, stop), lo, hi in (
        ((0, 2 * math.pi), 0.0, 0.1),
        ((0, math.pi), 0.86, 0.93),
    ):
        u, v = _ring(40.0, start, stop)
        (d,) = curve_domains(u, v, e0=0.95, min_px=10)
        assert lo <= d.eccentricity <= hi
    u = np.arange(100, 180, dtype=np.int32)
    v = np.full(80, 50, dtype=np.int32)
    (d,) = curve_domains(u, v, e0=0.9, min_px=10)
    assert d.eccentricity > 0.99
    assert not d.passed
    assert eccentricity_from_moments(np.array([4.0]), np.array([4.0]), np.array([0.0]))[0] == 0


def test_plane_gives_an_open_arc_that_eq6_rejects() -> None:
    for mode in ("plane", "sphere"):
        z = compose(plane_z((0.0, 0.0, 0.3), (0.6, 0.2, -1.0), (0.04, 0.02)))
        params = replace(
            DepthSphereParams(),
            cut_mode=mode,  # type: ignore[arg-type]
            n0_points=0,  # cut it successively so that many curves are tried
            min_curve_px=5,
        )
        dbg = recognise(z, F200, params=params, debug=True)
        assert len(dbg.detections) == 0
        curves = [c for a in dbg.aggregates for c in a.curves]
        assert curves
        assert all(c.eccentricity > 0.9 for c in curves)


def test_sphere_in_front_of_a_plane_is_recognised() -> None:
    z = compose(
        sphere_z((0.0, 0.0, 0.3 + R_M), R_M),
        plane_z((0.08, 0.0, 0.31), (0.5, 0.1, -1.0), (0.04, 0.02)),
    )
    dets = recognise(z, F200)
    assert len(dets) == 1
    assert dets.data["radius_mm"][0] == pytest.approx(30.0, rel=0.15)
    c = dets.data["center_m"][0]
    assert np.allclose(c, (0.0, 0.0, 0.33), atol=0.006)
    u, v = dets.data["center_px"][0]
    assert abs(u - F200.cx) < 4
    assert abs(v - F200.cy) < 4


def test_range_gate() -> None:
    z = np.array([[0.1, 0.16, 0.5], [0.7, 0.71, np.nan]], dtype=np.float32)
    assert range_gate(z).tolist() == [[False, True, True], [True, False, False]]


def test_thin_branch_removal_splits_aggregates() -> None:
    mask = np.zeros((120, 200), dtype=bool)
    yy, xx = np.mgrid[:120, :200]
    mask |= (xx - 40) ** 2 + (yy - 60) ** 2 < 30**2
    mask |= (xx - 160) ** 2 + (yy - 60) ** 2 < 30**2
    mask[58:63, 40:160] = True  # a 5-px branch joining them
    depth = np.full(mask.shape, 0.3, dtype=np.float32)
    _, n_before = cluster_aggregates(depth, mask, fx_px=432.4)
    opened = remove_thin_branches(mask, width_px=9)
    _labels, n_after = cluster_aggregates(depth, opened, fx_px=432.4)
    assert (n_before, n_after) == (1, 2)
    assert not opened[60, 100]
    assert opened[60, 40]


def test_depth_jump_separates_aggregates() -> None:
    depth = np.full((50, 100), 0.30, dtype=np.float32)
    depth[:, 50:] = 0.36
    labels, n = cluster_aggregates(depth, np.ones(depth.shape, bool), fx_px=432.4, min_points=10)
    assert n == 2
    assert labels[0, 0] != labels[0, 99]


def test_isolated_vs_adhered_split() -> None:
    assert split_isolated(np.array([100, 20_000, 20_001]), n0=20_000).tolist() == [
        True,
        True,
        False,
    ]


def test_successive_cuts_separate_two_touching_spheres() -> None:
    r2 = 0.026
    c1 = np.array([-0.02, 0.0, 0.30 + R_M])
    c2 = c1 + np.array([0.046, 0.0, 0.004])  # pressed together, its front 8 mm further away
    z = compose(sphere_z(tuple(c1), R_M), sphere_z(tuple(c2), r2))
    # one aggregate (they adhere) ...
    _labels, n = cluster_aggregates(z, np.isfinite(z), fx_px=F200.fx)
    assert n == 1
    # ... a single cut from the closest point finds only the nearer fruit
    single = recognise(z, F200, params=DepthSphereParams(n0_points=10**9))
    assert len(single) == 1
    # successive cuts (the aggregate is adhered) find both, and merge each one's curves
    dbg = recognise(z, F200, params=DepthSphereParams(n0_points=1000), debug=True)
    assert len(dbg.detections) == 2
    assert all(k > 1 for k in dbg.detections.data["n_curves"])
    centres = dbg.detections.data["center_m"]
    for want in (c1, c2):
        assert min(np.linalg.norm(centres - want, axis=1)) < 0.006


def test_bad_input_names_the_input() -> None:
    z = np.full((480, 640), 0.3, dtype=np.float32)
    with pytest.raises(InputError, match="intrinsics"):
        recognise(z, None)
    with pytest.raises(InputError, match="all pixels invalid"):
        recognise(np.full((480, 640), np.nan, dtype=np.float32), F200)
    with pytest.raises(InputError, match="shape"):
        recognise(z[:10], F200)
    frame = RGBDFrame(None, np.full((480, 640), np.nan, dtype=np.float32), F200, frame_id="f7")
    with pytest.raises(InputError, match="f7"):
        recognise_frame(frame)
    frame = RGBDFrame(None, z, None, frame_id="f8")
    with pytest.raises(InputError, match=r"f8.*intrinsics"):
        recognise_frame(frame)
    with pytest.raises(InputError, match="cut_mode"):
        DepthSphereParams(cut_mode="cone")  # type: ignore[arg-type]


def test_successive_cuts_equal_cut_by_cut_contours() -> None:
    z = compose(
        sphere_z((0.0, 0.0, 0.3 + R_M), R_M),
        plane_z((0.05, 0.0, 0.32), (0.5, 0.1, -1.0), (0.04, 0.02)),
    )
    labels = np.where(np.isfinite(z), 1, 0).astype(np.int32)
    dist = cut_distance_m(z, F200, mode="plane")
    nmax = neighbour_max_distance(dist, labels)
    vs, us = np.nonzero(labels)
    d, nm = dist[vs, us], nmax[vs, us]
    _i, r_a = closest_point(d)
    kw = {"r_a": r_a, "first_depth_m": 0.005, "step_m": 0.002, "width_m": 0.002}
    fast = successive_cuts(
        us.astype(np.int32),
        vs.astype(np.int32),
        d,
        max_depth_m=0.04,
        e0=0.9,
        min_px=10,
        neighbour_max=nm,
        **kw,
    )
    slow = []
    for k in range(18):
        rc = r_a + 0.005 + k * 0.002
        on = contour_pixels(d, nm, radius=rc)
        if on.sum() >= 10:
            slow += curve_domains(
                us[on].astype(np.int32), vs[on].astype(np.int32), e0=0.9, min_px=10
            )
    assert [(c.pixel_count, round(c.eccentricity, 6)) for c in fast] == [
        (c.pixel_count, round(c.eccentricity, 6)) for c in slow
    ]
