"""The improved variant's cut-depth cap, relative-misfit tests and the speed-ups that must not
change results (pixel grouping by label, the sphere fit's point preselection)."""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
import pytest

from pomona.depthsphere import improved_params, recognise
from pomona.depthsphere.arcs import fit_fruit_sphere
from pomona.depthsphere.recognise import cluster_aggregates, range_gate

from ._clouds import F200, compose, plane_z, sphere_z

R_M = 0.03


def _occluded_sphere() -> tuple[np.ndarray, np.ndarray]:
    c = np.array([0.0, 0.0, 0.30 + R_M])
    leaf = plane_z((-0.0225, 0.0, 0.275), (0.0, 0.0, -1.0), (0.03, 0.06))
    return compose(sphere_z(tuple(c), R_M), leaf), c


def test_successive_cuts_stop_at_the_variety_radius_factor() -> None:
    # a steep plane 45° to the view: one aggregate ~140 mm deep
    z = compose(plane_z((0.0, 0.0, 0.4), (0.0, 1.0, -1.0), (0.05, 0.1)))
    deep = float(np.nanmax(z) - np.nanmin(z)) * 1000
    assert deep > 100
    p = replace(improved_params(), fruit_radius_mm=20.0)
    capped = recognise(z, F200, params=p, debug=True)
    uncapped = recognise(z, F200, params=replace(p, max_cut_radius_factor=None), debug=True)
    l_capped = max(c.cut_depth_mm for a in capped.aggregates for c in a.curves)
    l_uncapped = max(c.cut_depth_mm for a in uncapped.aggregates for c in a.curves)
    assert l_capped <= 2.0 * 20.0 + 1e-6
    assert l_uncapped > 2.0 * 20.0 + 10


def test_relative_misfit_and_sparse_support_reject() -> None:
    z, c = _occluded_sphere()
    rng = np.random.default_rng(0)
    z = (z + rng.normal(0.0, 0.0004, z.shape)).astype(np.float32)  # RMS ≈ 0.4 mm ≈ 0.013 R
    p = improved_params()
    found = recognise(z, F200, params=p)
    assert len(found) == 1
    assert np.allclose(found.data["center_m"][0], c, atol=0.004)
    assert len(recognise(z, F200, params=replace(p, max_sphere_rms_fraction=0.004))) == 0
    # sparse_support applies only above its empty fraction
    assert len(recognise(z, F200, params=replace(p, sparse_support=(-1.0, 0.004)))) == 0
    assert len(recognise(z, F200, params=replace(p, sparse_support=(0.99, 0.004)))) == 1


def test_aggregates_equal_opencv_component_statistics() -> None:
    z, _c = _occluded_sphere()
    z = compose(z, plane_z((0.05, 0.04, 0.45), (0.2, 0.0, -1.0), (0.02, 0.01)))
    gate = range_gate(z)
    labels, n = cluster_aggregates(z, gate, fx_px=F200.fx)
    assert n >= 2
    # same areas as OpenCV's statistics of the labelled image
    _n, _lab, stats, _ = cv2.connectedComponentsWithStats(
        (labels > 0).astype(np.uint8), connectivity=4
    )
    areas = sorted(int((labels == k).sum()) for k in range(1, n + 1))
    assert areas == sorted(int(a) for a in stats[1:, cv2.CC_STAT_AREA] if a >= 150)


def test_sphere_fit_preselection_keeps_indices_into_the_given_points() -> None:
    c = np.array([0.02, -0.01, 0.35])
    z = compose(sphere_z(tuple(c), R_M), plane_z((-0.1, 0.05, 0.5), (0, 0, -1), (0.03, 0.03)))
    vs, us = np.nonzero(np.isfinite(z))
    zs = z[vs, us].astype(np.float64)
    pts = np.column_stack([(us - F200.cx) / F200.fx * zs, (vs - F200.cy) / F200.fy * zs, zs])
    us, vs = us.astype(np.int32), vs.astype(np.int32)
    z_front = float(np.nanmin(z))
    cut = 0.01
    rho = float(np.sqrt(R_M**2 - (R_M - cut) ** 2))
    cu = c[0] / c[2] * F200.fx + F200.cx
    cv = c[1] / c[2] * F200.fy + F200.cy
    fit = fit_fruit_sphere(
        pts,
        us,
        vs,
        circle_px=(cu, cv, rho * F200.fx / (z_front + cut)),
        cut_z_m=z_front + cut,
        expected_radius_m=0.027,
        intrinsics=F200,
    )
    assert fit is not None
    assert fit.radius_m == pytest.approx(R_M, rel=0.03)
    # the inliers index the full arrays and lie on the sphere, none on the far plane
    d = np.linalg.norm(pts[fit.inliers] - fit.center_m, axis=1)
    assert np.all(np.abs(d - fit.radius_m) < 0.004)
    assert np.all(pts[fit.inliers, 2] < 0.45)
    assert fit.inliers.size > 500
