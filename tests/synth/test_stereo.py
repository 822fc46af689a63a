"""Stereo pairs: rectified rig, disparities that triangulate to the true depth and points."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from pomona.errors import InputError
from pomona.synth import generate_scene, render_stereo


@pytest.fixture(scope="module")
def sample() -> Any:
    scene = generate_scene("stereo-orchard", seed=3, resolution_scale=0.25)
    return render_stereo(scene, noise=False)


def test_rig_is_the_parallel_ccd_rig(sample: Any) -> None:
    fr = sample.frame
    assert fr.rectified
    assert fr.rig.baseline_m == pytest.approx(0.2)
    assert fr.left_rgb.shape == (240, 320, 3)
    assert fr.right_rgb.shape == (240, 320, 3)
    np.testing.assert_allclose(fr.rig.right_from_left.translation_m, [-0.2, 0.0, 0.0])
    assert not np.array_equal(fr.left_rgb, fr.right_rgb)


def test_disparity_triangulates_to_the_true_depth(sample: Any) -> None:
    k = sample.frame.rig.left
    d = sample.disparity_px.astype(np.float64)
    z = sample.depth_left_m.astype(np.float64)
    valid = np.isfinite(d)
    assert valid.mean() > 0.3
    assert np.array_equal(valid, np.isfinite(z))
    z_from_d = k.fx * 0.2 / d[valid]
    np.testing.assert_allclose(z_from_d, z[valid], rtol=1e-3)


def test_fruit_pixels_triangulate_onto_the_fruit_and_match_across_views(sample: Any) -> None:
    k = sample.frame.rig.left
    b = sample.frame.rig.baseline_m
    assert len(sample.truth_left) >= 1
    matched = total = 0
    for j, fruit in enumerate(sample.fruits):
        v, u = np.nonzero(sample.truth_left.masks[j])
        d = sample.disparity_px[v, u].astype(np.float64)
        z = k.fx * b / d
        pts = np.stack([(u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z], axis=1)
        q = pts - fruit.center_m
        along = q @ fruit.stem_direction
        perp2 = np.einsum("ij,ij->i", q, q) - along**2
        res = (
            perp2 / (fruit.diameter_equatorial_mm / 2000) ** 2
            + along**2 / (fruit.diameter_polar_mm / 2000) ** 2
            - 1
        )
        assert np.abs(res).max() < 1e-3
        # the same surface point appears at (u − d, v) in the right image
        ur = np.round(u - d).astype(int)
        inside = (ur >= 0) & (ur < k.width)
        inst_r = sample.instance_right[v[inside], ur[inside]]
        inst_l = sample.instance_left[v[inside], u[inside]]
        matched += int((inst_r == inst_l).sum())
        total += int(inside.sum())
    assert total > 50
    assert matched / total > 0.85  # the rest is occluded in the right view or on an edge


def test_right_truth_is_in_the_right_camera_frame(sample: Any) -> None:
    labels_l = list(sample.truth_left.data["label"])
    for j, fr in enumerate(sample.fruits_right):
        label = sample.truth_right.data["label"][j]
        if label in labels_l:
            fl = sample.fruits[labels_l.index(label)]
            np.testing.assert_allclose(fr.center_m, fl.center_m - np.array([0.2, 0, 0]), atol=1e-9)


def test_rgbd_sensor_needs_a_baseline() -> None:
    scene = generate_scene("isolated-fruit", seed=0, resolution_scale=0.2)
    with pytest.raises(InputError):
        render_stereo(scene)
    pair = render_stereo(scene, baseline_m=0.05, noise=False)
    assert pair.frame.rig.baseline_m == pytest.approx(0.05)
