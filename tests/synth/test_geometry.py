"""Rendered geometry against the true shapes: depth back-projects onto the primitives."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pomona.synth import generate_scene, render, render_rgbd
from pomona.synth import raycast as rc


def test_fruit_pixels_lie_on_the_true_spheroid_without_noise() -> None:
    scene = generate_scene("cluster", seed=4, resolution_scale=0.4)
    lf = render_rgbd(scene, noise=False)
    k = lf.frame.require_intrinsics()
    depth = lf.frame.require_depth()
    assert len(lf.truth) >= 2
    for j, fruit in enumerate(lf.fruits):
        mask = lf.truth.masks[j] & np.isfinite(depth)
        pts = _backproject(k, depth, mask)
        res = _residual(pts, fruit)
        assert pts.shape[0] > 10
        assert np.abs(res).max() < 2e-4  # float32 depth: |Δz| < 1e-7·z


def _backproject(k: Any, depth: np.ndarray, mask: np.ndarray) -> np.ndarray:
    v, u = np.nonzero(mask)
    z = depth[v, u].astype(np.float64)
    return np.stack([(u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z], axis=1)


def _residual(pts: np.ndarray, fruit: Any) -> np.ndarray:
    q = pts - fruit.center_m
    a = fruit.stem_direction
    along = q @ a
    perp2 = np.einsum("ij,ij->i", q, q) - along**2
    return (
        perp2 / (fruit.diameter_equatorial_mm / 2000) ** 2
        + along**2 / (fruit.diameter_polar_mm / 2000) ** 2
        - 1.0
    )


@pytest.mark.parametrize("preset", ["close-shot", "tree-row"])
def test_noisy_depth_stays_within_three_sigma_of_the_surface(preset: str, helpers: Any) -> None:
    scene = generate_scene(preset, seed=1, resolution_scale=0.3)
    lf = render_rgbd(scene)
    k = lf.frame.require_intrinsics()
    depth = lf.frame.require_depth()
    sensor = scene.sensor
    checked = inside = 0
    for j, fruit in enumerate(lf.fruits):
        v, u = np.nonzero(lf.truth.masks[j] & np.isfinite(depth))
        if u.size == 0:
            continue
        z_true = helpers.ray_spheroid_depth(
            k,
            u.astype(float),
            v.astype(float),
            fruit.center_m,
            fruit.stem_direction,
            fruit.diameter_polar_mm,
            fruit.diameter_equatorial_mm,
        )
        err = depth[v, u] - z_true
        bound = 3 * sensor.sigma_m(z_true) + sensor.depth_unit_m / 2 + 1e-6
        assert np.isfinite(z_true).all()
        inside += int((np.abs(err) <= bound).sum())
        checked += u.size
    assert checked > 50
    assert inside / checked >= 0.99  # 3σ (+ half a depth unit) holds 99.7 % of Gaussian errors


def test_branch_and_leaf_pixels_lie_on_their_surfaces() -> None:
    scene = generate_scene("close-shot", seed=2, resolution_scale=0.5)
    r = render(scene, noise=False)
    k = scene.sensor.intrinsics
    depth = r.depth_true_m
    tab = r.buffers.tables  # camera frame
    inst = r.instance_id
    n_checked = 0
    for gid in np.unique(inst[inst > 0]) - 1:
        mask = inst == gid + 1
        pts = _backproject(k, depth, mask)
        kind, loc = int(tab.kind[gid]), int(tab.local[gid])
        if kind == rc.KIND_CAPSULE:
            p0, w = tab.cap_p0[loc], tab.cap_w[loc]
            s = np.clip((pts - p0) @ w, 0, tab.cap_len[loc])
            dist = np.linalg.norm(pts - (p0 + s[:, None] * w), axis=1)
            assert np.abs(dist - tab.cap_r[loc]).max() < 1e-5
            n_checked += 1
        elif kind == rc.KIND_LEAF:
            q = pts - tab.leaf_p[loc]
            uu, vv, ww = q @ tab.leaf_e1[loc], q @ tab.leaf_e2[loc], q @ tab.leaf_n[loc]
            sheet = 0.5 * (tab.leaf_ku[loc] * uu**2 + tab.leaf_kv[loc] * vv**2)
            assert np.abs(ww - sheet).max() < 1e-5
            x = uu / tab.leaf_a[loc]
            assert (np.abs(vv / tab.leaf_b[loc]) <= (1 - x**2) ** tab.leaf_g[loc] + 1e-6).all()
            n_checked += 1
    assert n_checked > 5


@settings(max_examples=40, deadline=None)
@given(
    cx=st.floats(-0.1, 0.1),
    cy=st.floats(-0.1, 0.1),
    cz=st.floats(0.3, 2.0),
    ax=st.floats(-1, 1),
    ay=st.floats(-1, 1),
    az=st.floats(-1, 1),
    dp=st.floats(30, 100),
    de=st.floats(30, 100),
)
def test_spheroid_intersection_is_on_the_surface(
    cx: float, cy: float, cz: float, ax: float, ay: float, az: float, dp: float, de: float
) -> None:
    axis = np.array([ax, ay, az + 1e-3])
    axis /= np.linalg.norm(axis)
    n = 1
    e1 = np.cross(axis, [0.0, 1.0, 0.0] if abs(axis[0]) > 0.9 else [1.0, 0.0, 0.0])
    tab = rc.PrimTables(
        sph_c=np.array([[cx, cy, cz]]),
        sph_a=axis[None],
        sph_e1=(e1 / np.linalg.norm(e1))[None],
        sph_rp=np.array([dp / 2000]),
        sph_re=np.array([de / 2000]),
        **_empty_except_spheroids(n),
    )
    grid = rc.PerspectiveGrid(200.0, 200.0, 31.5, 31.5, 64, 64)
    res = rc.cast(tab, grid)
    hit = np.flatnonzero(res.gid.ravel() == 0)
    v, u = np.divmod(hit, 64)
    z = res.t.ravel()[hit]
    pts = np.stack([(u - 31.5) / 200 * z, (v - 31.5) / 200 * z, z], axis=1)
    q = pts - np.array([cx, cy, cz])
    along = q @ axis
    perp2 = np.einsum("ij,ij->i", q, q) - along**2
    f = perp2 / (de / 2000) ** 2 + along**2 / (dp / 2000) ** 2 - 1
    assert np.abs(f).max(initial=0.0) < 1e-8
    # every pixel whose ray meets the spheroid is a hit (and only those)
    all_u, all_v = np.meshgrid(np.arange(64), np.arange(64))
    d = np.stack([(all_u.ravel() - 31.5) / 200, (all_v.ravel() - 31.5) / 200, np.ones(64 * 64)], 1)
    re, rp = de / 2000, dp / 2000
    k = 1 / rp**2 - 1 / re**2
    c = np.array([cx, cy, cz])
    a2 = np.einsum("ij,ij->i", d, d) / re**2 + k * (d @ axis) ** 2
    b2 = -2 * ((d @ c) / re**2 + k * (d @ axis) * (c @ axis))
    c2 = c @ c / re**2 + k * (c @ axis) ** 2 - 1
    disc = b2**2 - 4 * a2 * c2
    expected = np.flatnonzero(disc > 1e-9 * np.abs(b2) ** 2)
    assert set(expected) <= set(hit)
    assert len(hit) - len(expected) <= 2  # tangent rays


def _empty_except_spheroids(n: int) -> dict[str, Any]:
    z3 = np.zeros((0, 3))
    z = np.zeros(0)
    zi = np.zeros(0, dtype=np.int64)
    return {
        "cap_p0": z3,
        "cap_w": z3,
        "cap_e1": z3,
        "cap_len": z,
        "cap_r": z,
        "leaf_p": z3,
        "leaf_e1": z3,
        "leaf_e2": z3,
        "leaf_n": z3,
        "leaf_a": z,
        "leaf_b": z,
        "leaf_ku": z,
        "leaf_kv": z,
        "leaf_g": z,
        "ell_c": z3,
        "ell_axes": np.zeros((0, 3, 3)),
        "ell_r": z3,
        "ell_seed": zi,
        "ell_freq": z,
        "gid_sph": np.arange(n),
        "gid_cap": zi,
        "gid_leaf": zi,
        "gid_ell": zi,
        "kind": np.zeros(n, dtype=np.int64),
        "local": np.arange(n),
        "class_id": np.ones(n, dtype=np.int64),
        "owner_fruit": np.full(n, -1),
        "stem_of_fruit": np.full(n, -1),
    }
