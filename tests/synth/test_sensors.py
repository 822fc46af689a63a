"""Sensor models: range gate, noise growing with range, quantisation, holes, IR, darkness."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from pomona.errors import InputError
from pomona.synth import SENSORS, generate_scene, get_sensor, render, render_rgbd
from pomona.synth.noise import second_view_occlusion


def test_depth_outside_the_sensor_range_is_nan(helpers: Any) -> None:
    near = helpers.fruit_at((-0.03, 0.0, 0.12), dp_mm=40, de_mm=40, stem=False)  # < 0.16 m
    ok = helpers.fruit_at((0.05, 0.0, 0.6), stem=False)
    far = helpers.fruit_at((0.25, 0.0, 1.6), dp_mm=90, de_mm=90, stem=False)  # > 1.2 m
    sensor = helpers.small_sensor(width=320, height=240)
    for noise in (False, True):
        lf = render_rgbd(helpers.make_scene(fruits=[near, ok, far], sensor=sensor), noise=noise)
        depth = lf.frame.require_depth()
        labels = list(lf.truth.data["label"])
        assert labels == ["f0", "f1", "f2"]
        assert np.isnan(depth[lf.truth.masks[0]]).all()
        assert np.isnan(depth[lf.truth.masks[2]]).all()
        assert np.isfinite(depth[lf.truth.masks[1]]).mean() > 0.7
        valid = depth[np.isfinite(depth)]
        assert valid.min() >= sensor.depth_min_m
        assert valid.max() <= sensor.depth_max_m
        assert lf.fruits[0].quality.valid_depth_count == 0


def test_noise_grows_with_range_and_depth_is_quantised(helpers: Any) -> None:
    sensor = replace(helpers.small_sensor(width=320, height=240), dropout_fraction=0.0)
    near = helpers.fruit_at((-0.03, 0.0, 0.3), dp_mm=60, de_mm=60, stem=False)
    far = helpers.fruit_at((0.2, 0.0, 1.05), dp_mm=90, de_mm=90, stem=False)
    scene = helpers.make_scene(fruits=[near, far], sensor=sensor)
    clean = render(scene, noise=False)
    noisy = render_rgbd(scene)
    depth = noisy.frame.require_depth()
    stds = []
    for j in range(2):
        m = noisy.truth.masks[j] & np.isfinite(depth)
        err = depth[m].astype(float) - clean.depth_true_m[m].astype(float)
        z = float(np.median(clean.depth_true_m[m]))
        stds.append(float(np.std(err)))
        # the error is within the model's noise plus quantisation
        sigma = float(sensor.sigma_m(z))
        assert np.std(err) == pytest.approx(np.sqrt(sigma**2 + 1e-6 / 12), rel=0.35)
    assert stds[1] > 2 * stds[0]
    mm = depth[np.isfinite(depth)].astype(np.float64) * 1000
    assert np.abs(mm - np.round(mm)).max() < 2e-3


def test_holes_at_depth_edges_and_the_second_view_shadow(helpers: Any) -> None:
    sensor = replace(get_sensor("realsense-d435i-480p"), dropout_fraction=0.0)
    fruit = helpers.fruit_at((0.0, 0.0, 0.5), stem=False)
    wall_leaf = helpers.flat_leaf_at((0.0, 0.0, 0.9), length_m=0.6, width_m=0.4)
    scene = helpers.make_scene(fruits=[fruit], leaves=[wall_leaf], sensor=sensor)
    clean = render(scene, noise=False)
    lf = render_rgbd(scene)
    depth = lf.frame.require_depth()
    zt = clean.depth_true_m
    # the leaf just left of the fruit is hidden from the right imager (50 mm baseline)
    shadow = second_view_occlusion(
        zt.astype(float), f_px=sensor.intrinsics.fx, baseline_m=sensor.shadow_baseline_m
    )
    assert shadow.sum() > 100
    assert np.isnan(depth[shadow]).all()
    _v, u = np.nonzero(shadow)
    mask = lf.truth.masks[0]
    fruit_u = np.nonzero(mask.any(axis=0))[0]
    assert np.median(u) < fruit_u.mean()  # the shadow is on the left side
    # fewer valid pixels along the fruit's outline than inside it
    inner = (
        mask
        & np.roll(mask, 3, 0)
        & np.roll(mask, -3, 0)
        & np.roll(mask, 3, 1)
        & np.roll(mask, -3, 1)
    )
    rim = mask & ~inner
    assert np.isfinite(depth[rim]).mean() < np.isfinite(depth[inner]).mean() - 0.2


def test_darkness_changes_colour_but_not_depth_or_ir() -> None:
    lit = generate_scene("close-shot", seed=5, resolution_scale=0.3, lighting="lamp")
    dark = generate_scene("close-shot", seed=5, resolution_scale=0.3, lighting="dark")
    assert lit.fruits == dark.fruits
    assert lit.leaves == dark.leaves
    a, b = render_rgbd(lit), render_rgbd(dark)
    assert a.frame.ir is not None
    assert b.frame.ir is not None
    np.testing.assert_array_equal(a.frame.depth_m, b.frame.depth_m)
    np.testing.assert_array_equal(a.frame.ir, b.frame.ir)
    assert float(b.frame.color_rgb.mean()) < 25
    assert float(a.frame.color_rgb.mean()) > 2 * float(b.frame.color_rgb.mean())
    assert b.frame.color_rgb.std() > 0  # sensor noise, not a flat black image


def test_ir_falls_with_distance(helpers: Any) -> None:
    near = helpers.fruit_at((-0.06, 0.0, 0.35), stem=False)
    far = helpers.fruit_at((0.15, 0.0, 0.9), stem=False)
    lf = render_rgbd(helpers.make_scene(fruits=[near, far]), noise=False)
    ir = lf.frame.ir
    assert ir is not None
    assert ir.dtype == np.uint16
    i_near = np.median(ir[lf.truth.masks[0]])
    i_far = np.median(ir[lf.truth.masks[1]])
    assert i_near / i_far == pytest.approx((0.9 / 0.35) ** 2, rel=0.35)


def test_registered_depth_is_nan_outside_the_azure_depth_fov() -> None:
    scene = generate_scene("tree-row", seed=0, sensor="azure-kinect-1080p", resolution_scale=0.2)
    lf = render_rgbd(scene)
    depth = lf.frame.require_depth()
    k = scene.sensor.intrinsics
    xn = np.abs((np.arange(k.width) - k.cx) / k.fx)
    outside = xn > np.tan(np.radians(75.0 / 2))
    assert outside.any()
    assert np.isnan(depth[:, outside]).all()
    assert np.isfinite(depth[:, ~outside]).any()


def test_sensor_presets_and_scaling() -> None:
    f200 = SENSORS["realsense-f200"]
    assert f200.intrinsics.resolution_wh == (640, 480)
    assert (f200.depth_min_m, f200.depth_max_m) == (0.16, 1.2)
    d435 = SENSORS["realsense-d435-720p"]
    assert d435.intrinsics.resolution_wh == (1280, 720)
    assert (d435.depth_min_m, d435.depth_max_m) == (0.3, 3.0)
    assert d435.sigma_m(2.0) > d435.sigma_m(1.0) > d435.sigma_m(0.5)
    ccd = SENSORS["ccd-stereo-1280x960"]
    assert ccd.kind == "stereo"
    assert ccd.stereo_baseline_m == 0.2
    assert ccd.intrinsics.fx == 1600.0
    assert ccd.intrinsics.resolution_wh == (1280, 960)
    small = d435.scaled(0.25)
    assert small.intrinsics.resolution_wh == (320, 180)
    assert small.intrinsics.fx == pytest.approx(d435.intrinsics.fx / 4)
    with pytest.raises(InputError):
        d435.scaled(0.0)
    with pytest.raises(InputError):
        get_sensor("kinect-v9")


def test_sensor_intrinsics_agree_with_the_io_presets() -> None:
    calibration = pytest.importorskip("pomona.io.calibration")
    pairs = {
        "realsense-f200": "realsense-f200-depth-480p",
        "realsense-d435-720p": "realsense-d435-color-720p",
        "realsense-d435-1080p": "realsense-d435-color-1080p",
        "realsense-d435-depth-720p": "realsense-d435-depth-720p",
        "azure-kinect-1080p": "azure-kinect-1080p-nominal",
        "ccd-stereo-1280x960": "ccd-stereo-1280x960-6mm",
    }
    for ours, theirs in pairs.items():
        a = SENSORS[ours].intrinsics
        b = calibration.preset_intrinsics(theirs)
        assert (a.fx, a.fy, a.cx, a.cy, a.width, a.height) == pytest.approx(
            (b.fx, b.fy, b.cx, b.cy, b.width, b.height)
        )
