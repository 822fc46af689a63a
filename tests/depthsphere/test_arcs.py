"""The improved variant's arc test (pomona.depthsphere.arcs) on constructed curves and clouds."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from pomona.depthsphere import PAPER_PARAMS, improved_params, recognise
from pomona.depthsphere.arcs import (
    ArcTest,
    arc_features,
    arc_passes,
    fit_fruit_sphere,
    see_through_fraction,
)
from pomona.depthsphere.recognise import (
    closest_point,
    contour_pixels,
    curve_domains,
    cut_distance_m,
    neighbour_max_distance,
    successive_cuts,
)

from ._clouds import F200, compose, plane_z, rays, sphere_z

R_M = 0.03


def _arc(
    radius: float, start_deg: float, stop_deg: float, centre: tuple[float, float] = (300, 200)
) -> tuple[np.ndarray, np.ndarray]:
    t = np.radians(np.linspace(start_deg, stop_deg, 4000))
    u = np.round(centre[0] + radius * np.cos(t)).astype(np.int32)
    v = np.round(centre[1] + radius * np.sin(t)).astype(np.int32)
    uv = np.unique(np.stack([u, v], 1), axis=0)
    return uv[:, 0], uv[:, 1]


def _features(us: np.ndarray, vs: np.ndarray) -> tuple[float, float, float, float, float, bool]:
    lab = np.ones(us.size, dtype=np.intp)
    f = arc_features(lab, us.astype(np.float64), vs.astype(np.float64), 2)
    ok = arc_passes(f, ArcTest(), max_radius_px=200.0)
    return (
        float(f.center_u[1]),
        float(f.center_v[1]),
        float(f.radius_px[1]),
        float(f.rms_px[1]),
        float(f.span_deg[1]),
        bool(ok[1]),
    )


def test_partial_arc_gives_its_circle_and_span() -> None:
    # a 120° arc: eq. 6 rejects it (E > 0.90), the arc test recovers the circle
    us, vs = _arc(40.0, 200, 320)
    (d,) = curve_domains(us, vs, e0=0.90, min_px=10)
    assert d.eccentricity > 0.9
    assert not d.passed
    cu, cv, r, rms, span, ok = _features(us, vs)
    assert (cu, cv, r) == pytest.approx((300, 200, 40), abs=1.0)
    assert rms < 0.6
    assert span == pytest.approx(120, abs=5)
    assert ok
    # too short an arc (40°) fails the span threshold
    assert not _features(*_arc(40.0, 200, 240))[5]


def test_trimmed_fit_ignores_a_line_that_runs_on_from_the_arc() -> None:
    # a fruit's arc continued by a short straight iso-depth line on an adhering leaf (a tail as
    # long as the arc is beyond one refit: see arcs.py)
    us, vs = _arc(35.0, 90, 250)
    t = np.arange(1, 16)  # 15 px on from the arc's end at 250°, away from the circle
    lu = np.round(300 + 35 * math.cos(math.radians(250)) - 0.342 * t).astype(np.int32)
    lv = np.round(200 + 35 * math.sin(math.radians(250)) - 0.940 * t).astype(np.int32)
    u = np.concatenate([us, lu])
    v = np.concatenate([vs, lv])
    cu, cv, r, _rms, span, ok = _features(u, v)
    assert (cu, cv, r) == pytest.approx((300, 200, 35), abs=2.0)
    assert span == pytest.approx(160, abs=8)
    assert ok


def test_a_straight_line_is_no_arc() -> None:
    u = np.arange(100, 220, dtype=np.int32)
    v = np.full(u.size, 80, dtype=np.int32)
    assert not _features(u, v)[5]


def test_circle_larger_than_a_fruit_fails() -> None:
    us, vs = _arc(90.0, 0, 150)
    lab = np.ones(us.size, dtype=np.intp)
    f = arc_features(lab, us.astype(np.float64), vs.astype(np.float64), 2)
    assert arc_passes(f, ArcTest(), max_radius_px=120.0)[1]
    assert not arc_passes(f, ArcTest(), max_radius_px=60.0)[1]


def _cloud(z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    vs, us = np.nonzero(np.isfinite(z))
    zs = z[vs, us].astype(np.float64)
    pts = np.column_stack([(us - F200.cx) / F200.fx * zs, (vs - F200.cy) / F200.fy * zs, zs])
    return pts, us.astype(np.int32), vs.astype(np.int32)


def test_sphere_fit_from_an_arc_recovers_the_fruit() -> None:
    c = np.array([0.02, -0.01, 0.35])
    z = sphere_z(tuple(c), R_M)
    pts, us, vs = _cloud(z)
    z_front = float(np.nanmin(z))
    cut = 0.01
    rho = math.sqrt(R_M**2 - (R_M - cut) ** 2)
    cu = c[0] / c[2] * F200.fx + F200.cx
    cv = c[1] / c[2] * F200.fy + F200.cy
    # start from a wrong expected radius: the fit converges to the true one
    fit = fit_fruit_sphere(
        pts,
        us,
        vs,
        circle_px=(cu, cv, rho * F200.fx / (z_front + cut)),
        cut_z_m=z_front + cut,
        expected_radius_m=0.024,
        intrinsics=F200,
    )
    assert fit is not None
    assert fit.radius_m == pytest.approx(R_M, rel=0.03)
    assert np.allclose(fit.center_m, c, atol=0.002)
    assert fit.rms_m < 0.0005


def test_see_through_fraction() -> None:
    c = (0.0, 0.0, 0.33)
    sphere = sphere_z(c, R_M).astype(np.float32)
    assert see_through_fraction(sphere, F200, np.array(c), R_M) < 0.01
    # an occluding plane in front of the sphere is allowed ...
    front = compose(sphere_z(c, R_M), plane_z((0.0, 0.0, 0.27), (0, 0, -1.0), (0.05, 0.05)))
    assert see_through_fraction(front, F200, np.array(c), R_M) < 0.01
    # ... a surface seen behind it is not (no fruit there: a leaf or the backdrop)
    back = compose(plane_z((0.0, 0.0, 0.40), (0, 0, -1.0), (0.2, 0.2))).astype(np.float32)
    assert see_through_fraction(back, F200, np.array(c), R_M) > 0.99
    # holes are left out, or counted as seen through
    holes = sphere.copy()
    holes[:, :320] = np.nan
    assert see_through_fraction(holes, F200, np.array(c), R_M) < 0.01
    assert see_through_fraction(
        holes, F200, np.array(c), R_M, tol_m=math.inf, count_invalid=True
    ) == pytest.approx(0.5, abs=0.05)


def _occluded_sphere() -> tuple[np.ndarray, np.ndarray]:
    """A sphere with only a sliver visible (~30 % of its silhouette) beside a leaf floating
    25 mm in front of it (a separate aggregate)."""
    c = np.array([0.0, 0.0, 0.30 + R_M])
    leaf = plane_z((-0.0225, 0.0, 0.275), (0.0, 0.0, -1.0), (0.03, 0.06))
    return compose(sphere_z(tuple(c), R_M), leaf), c


def test_occluded_sphere_found_by_the_arc_test_not_by_eq6() -> None:
    z, c = _occluded_sphere()
    sph = np.isfinite(sphere_z(tuple(c), R_M))
    visible = sph & (np.abs(z - sphere_z(tuple(c), R_M)) < 1e-6)
    assert 0.2 < visible.sum() / sph.sum() < 0.45
    assert len(recognise(z, F200, params=replace(PAPER_PARAMS, all_successive=True))) == 0
    dets = recognise(z, F200, params=improved_params())
    assert len(dets) == 1
    assert dets.data["radius_mm"][0] == pytest.approx(30.0, rel=0.1)
    assert np.allclose(dets.data["center_m"][0], c, atol=0.004)
    assert dets.data["n_curves"][0] >= 2
    assert dets.masks is not None
    assert (dets.masks[0] & visible).sum() / dets.masks[0].sum() > 0.9


def _cylinder_z(
    axis_point: tuple[float, float, float], radius: float, half_len: float
) -> np.ndarray:
    """z of a horizontal cylinder patch (a leaf rolled around the x axis)."""
    d = rays()
    p0 = np.asarray(axis_point)
    # solve |(t d − p0) projected on the y-z plane| = radius
    dy, dz = d[..., 1], d[..., 2]
    a = dy * dy + dz * dz
    b = -2 * (dy * p0[1] + dz * p0[2])
    cc = p0[1] ** 2 + p0[2] ** 2 - radius**2
    disc = b * b - 4 * a * cc
    with np.errstate(invalid="ignore"):
        t = (-b - np.sqrt(disc)) / (2 * a)
    x = t * d[..., 0] - p0[0]
    ok = (disc >= 0) & (np.abs(x) <= half_len)
    return np.where(ok, t, np.nan)


@pytest.mark.parametrize("shape", ["plane", "cylinder"])
def test_leaves_are_not_fruit_for_the_arc_test(shape: str) -> None:
    if shape == "plane":
        z = compose(plane_z((0.0, 0.0, 0.3), (0.5, 0.2, -1.0), (0.05, 0.025)))
    else:  # rolled with a fruit-like 30 mm radius
        z = compose(_cylinder_z((0.0, 0.0, 0.33), 0.03, 0.05))
    assert np.isfinite(z).sum() > 2000
    assert len(recognise(z, F200, params=improved_params())) == 0


def test_batched_arc_cuts_equal_cut_by_cut() -> None:
    z, _c = _occluded_sphere()
    labels = np.where(np.isfinite(z), 1, 0).astype(np.int32)
    dist = cut_distance_m(z, F200, mode="plane")
    nmax = neighbour_max_distance(dist, labels)
    sel = np.isfinite(z) & (z > 0.29)  # the sphere's aggregate
    vs, us = np.nonzero(sel)
    d, nm = dist[vs, us], nmax[vs, us]
    _i, r_a = closest_point(d)
    arc = ArcTest()
    fast = successive_cuts(
        us.astype(np.int32),
        vs.astype(np.int32),
        d,
        r_a=r_a,
        first_depth_m=0.005,
        step_m=0.002,
        width_m=0.002,
        max_depth_m=0.03,
        e0=0.9,
        min_px=arc.min_px,
        neighbour_max=nm,
        arc=arc,
        max_radius_px=lambda rc: 0.04 * F200.fx / rc,
    )
    slow = []
    for k in range(13):
        rc = r_a + 0.005 + k * 0.002
        on = contour_pixels(d, nm, radius=rc)
        if on.sum() >= arc.min_px:
            slow += curve_domains(
                us[on].astype(np.int32),
                vs[on].astype(np.int32),
                e0=0.9,
                min_px=arc.min_px,
                arc=arc,
                max_radius_px=0.04 * F200.fx / rc,
            )
    key = [(c.pixel_count, c.passed, round(c.circle_px[2], 6)) for c in fast]
    assert key == [(c.pixel_count, c.passed, round(c.circle_px[2], 6)) for c in slow]
    assert any(c.passed for c in fast)


@pytest.mark.parametrize("variant", ["paper", "improved", "successive"])
def test_pipeline_stage_variants(variant: str) -> None:
    from pomona.core import RGBDFrame
    from pomona.pipeline import FrameState, stage_registry

    z, _c = _occluded_sphere()
    stage = stage_registry()["depthsphere"].fn
    out = stage(FrameState(frame=RGBDFrame(None, z, F200, frame_id="occ")), variant=variant)
    assert out.detections is not None
    # only the arc test finds the sliver of the occluded fruit
    assert len(out.detections) == (1 if variant == "improved" else 0)


def test_pipeline_stage_rejects_unknown_variant_and_fields() -> None:
    from pomona.core import RGBDFrame
    from pomona.errors import InputError
    from pomona.pipeline import FrameState, stage_registry

    stage = stage_registry()["depthsphere"].fn
    state = FrameState(frame=RGBDFrame(None, _occluded_sphere()[0], F200, frame_id="occ"))
    with pytest.raises(InputError, match="variant"):
        stage(state, variant="best")
    with pytest.raises(InputError, match="DepthSphereParams"):
        stage(state, variant="improved", no_such_field=1)
    with pytest.raises(InputError, match="curve_test"):
        stage(state, curve_test="moments")
