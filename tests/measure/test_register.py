"""Depth-to-mask registration (estimated shift) and the free-space silhouette constraint, on
analytic sphere scenes with exact truth."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from pomona import InputError
from pomona.measure import fit_spheroid, measure_fruits
from pomona.measure.register import align_depth, estimate_depth_shift, shift_depth

CENTERS = [(-0.15, -0.08, 1.0), (0.0, 0.05, 1.1), (0.14, -0.06, 0.95), (0.1, 0.12, 1.2)]
RADII = [0.035, 0.04, 0.03, 0.038]


def test_shift_depth_moves_content_and_fills_nan() -> None:
    d = np.arange(20, dtype=np.float32).reshape(4, 5)
    s = shift_depth(d, 1, -2)  # s[v, u] = d[v + 1, u − 2]
    assert s[0, 2] == d[1, 0]
    assert s[2, 4] == d[3, 2]
    assert np.isnan(s[3]).all()
    assert np.isnan(s[:, :2]).all()
    assert np.array_equal(shift_depth(d, 0, 0), d)
    with pytest.raises(InputError, match="depth_m"):
        shift_depth(np.zeros(3, np.float32), 1, 1)


@pytest.mark.parametrize("shift", [(0, 0), (5, 3), (-4, 2)])
def test_estimate_recovers_a_known_registration_error(shift: tuple[int, int], spheres: Any) -> None:
    frame, dets = spheres(CENTERS, RADII, noise_m=0.002, seed=2)
    assert dets.masks is not None
    dv, du = shift
    # misregistered: the depth seen at (v, u) is the truth at (v − dv, u − du)
    bad = shift_depth(frame.depth_m, -dv, -du)
    assert estimate_depth_shift(bad, dets.masks, frame.intrinsics) == (dv, du)


def test_align_depth_restores_the_sizes(spheres: Any) -> None:
    frame, dets = spheres(CENTERS, RADII)
    assert dets.masks is not None
    bad = type(frame)(None, shift_depth(frame.depth_m, -6, -3), frame.intrinsics, frame_id="x")
    fixed, shift = align_depth(bad, dets.masks)
    assert shift == (6, 3)
    truth = [2000 * r for r in RADII]

    def err(fr: Any, **kw: Any) -> float:
        sizes = [f.diameter_equatorial_mm for f in measure_fruits(fr, dets, **kw)]
        return float(np.mean([abs(s - t) for s, t in zip(sizes, truth, strict=True)]))

    assert err(fixed) < 1.0  # as on the registered scene
    assert err(bad, register_depth=True) == pytest.approx(err(fixed))
    assert err(bad) == pytest.approx(err(fixed))  # on by default
    assert err(bad, register_depth=False) > err(fixed) + 1.0
    # too few masks: nothing is shifted
    assert estimate_depth_shift(bad.depth_m, dets.masks[:2], frame.intrinsics) == (0, 0)
    with pytest.raises(InputError, match="masks"):
        estimate_depth_shift(bad.depth_m, dets.masks[0], frame.intrinsics)


def test_free_space_rays_bound_a_fit_from_outside() -> None:
    # a sphere of radius 40 mm at 1 m; rays tangent to its upper half only, and rays through
    # points just beyond its lower outline where the background is seen
    c = np.array([0.0, 0.0, 1.0])
    ang = np.linspace(np.pi, 2 * np.pi, 40)  # upper half (v < 0)
    rim = np.c_[0.04 * np.cos(ang), 0.04 * np.sin(ang), np.zeros_like(ang)] + c
    tangent = rim / np.linalg.norm(rim, axis=1, keepdims=True)
    low = np.linspace(0.2, np.pi - 0.2, 30)
    out_pts = np.c_[0.043 * np.cos(low), 0.043 * np.sin(low), np.zeros_like(low)] + c
    outside = out_pts / np.linalg.norm(out_pts, axis=1, keepdims=True)
    start = {"init_center_m": (0.0, 0.03, 1.0), "init_radius_m": 0.06, "free_ratio": False}
    free = fit_spheroid(np.zeros((0, 3)), tangent_rays=tangent, outside_rays=outside, **start)
    assert free.equatorial_radius_m == pytest.approx(0.04, abs=0.002)
    # the outside rays are one-sided: rays far from the sphere change nothing
    far = outside * 0 + np.array([0.5, 0.5, 1.0]) / np.linalg.norm([0.5, 0.5, 1.0])
    both = fit_spheroid(np.zeros((0, 3)), tangent_rays=tangent, outside_rays=far, **start)
    none = fit_spheroid(np.zeros((0, 3)), tangent_rays=tangent, **start)
    assert both.equatorial_radius_m == pytest.approx(none.equatorial_radius_m, abs=1e-6)


def test_free_space_pixels_are_behind_and_off_the_mask(spheres: Any) -> None:
    from pomona.measure._blob import make_blob
    from pomona.measure.silhouette import free_space_pixels

    frame, dets = spheres([(0.0, 0.0, 1.0)], [0.04], occluder=(350, 0, 639, 479, 0.6))
    assert dets.masks is not None
    blob = make_blob(dets.masks[0][190:290, 240:400], frame.depth_m[190:290, 240:400], 190, 240,
                     frame.shape_hw)  # fmt: skip
    assert blob is not None
    uv = free_space_pixels(blob, behind_m=1.2, max_rays=10_000)
    assert len(uv) > 0
    u, v = uv[:, 0].astype(int), uv[:, 1].astype(int)
    assert (frame.depth_m[v, u] > 1.2).all()  # the wall, never the occluder at 0.6 m
    assert not dets.masks[0][v, u].any()
    # on by option, the sizes on an unoccluded sphere stay put
    frame, dets = spheres([(0.05, -0.03, 1.0)], [0.04])
    (on,) = measure_fruits(frame, dets, method="silhouette-sphere", free_space=True)
    assert on.diameter_equatorial_mm == pytest.approx(80.0, abs=1.0)
