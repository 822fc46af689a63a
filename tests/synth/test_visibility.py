"""Visible fractions against the occluder layout."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from pomona.synth import generate_scene, render_rgbd


def _analytic_counts(
    k: Any, centre: np.ndarray, radius: float, leaf_z: float, leaf_xy: tuple, a: float, b: float
) -> tuple[int, int]:
    """Pixels whose ray meets the sphere, and those of them not blocked by an elliptic flat leaf
    in the plane z = leaf_z (axes along camera x and y): computed without the renderer."""
    u, v = np.meshgrid(np.arange(k.width), np.arange(k.height))
    d = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u, float)], -1)
    dc = d @ centre
    disc = dc**2 - np.einsum("...i,...i", d, d) * (centre @ centre - radius**2)
    on_sphere = disc >= 0
    x = d[..., 0] * leaf_z - leaf_xy[0]
    y = d[..., 1] * leaf_z - leaf_xy[1]
    on_leaf = (x / a) ** 2 + (y / b) ** 2 <= 1
    return int(on_sphere.sum()), int((on_sphere & ~on_leaf).sum())


@pytest.mark.parametrize("offset_m", [0.0, 0.02, 0.035, 0.05])
def test_visible_fraction_of_a_fruit_behind_a_leaf_matches_the_analytic_count(
    offset_m: float, helpers: Any
) -> None:
    sensor = helpers.small_sensor(width=320, height=240)
    fruit = helpers.fruit_at((0.0, 0.0, 0.5), dp_mm=60.0, de_mm=60.0, stem=False)
    leaf = helpers.flat_leaf_at((offset_m, 0.005, 0.36), length_m=0.07, width_m=0.035)
    scene = helpers.make_scene(fruits=[fruit], leaves=[leaf], sensor=sensor)
    lf = render_rgbd(scene, noise=False)
    k = sensor.intrinsics
    alone, visible = _analytic_counts(
        k, np.array([0.0, 0.0, 0.5]), 0.03, 0.36, (offset_m, 0.005), 0.035, 0.0175
    )
    expected = visible / alone
    assert len(lf.truth) == 1
    got = float(lf.truth.data["visible_fraction"][0])
    assert int(lf.truth.data["unoccluded_area_px"][0]) == pytest.approx(alone, abs=2)
    assert int(lf.truth.data["visible_area_px"][0]) == pytest.approx(visible, abs=2)
    assert got == pytest.approx(expected, abs=3 / alone)
    assert bool(lf.truth.data["occluded"][0]) == (expected < 0.95)
    assert lf.fruits[0].quality.visible_fraction == pytest.approx(got)


def test_a_fully_hidden_fruit_is_left_out_of_the_truth(helpers: Any) -> None:
    front = helpers.fruit_at((0.0, 0.0, 0.4), dp_mm=90.0, de_mm=90.0, stem=False)
    hidden = helpers.fruit_at((0.0, 0.0, 0.7), dp_mm=40.0, de_mm=40.0, stem=False)
    seen = helpers.fruit_at((0.12, 0.0, 0.6), dp_mm=50.0, de_mm=50.0, stem=False)
    lf = render_rgbd(helpers.make_scene(fruits=[front, hidden, seen]), noise=False)
    assert list(lf.truth.data["label"]) == ["f0", "f2"]
    assert list(lf.truth.data["fruit_index"]) == [0, 2]
    assert [f.label for f in lf.fruits] == ["f0", "f2"]


def test_own_stem_does_not_count_as_occlusion(helpers: Any) -> None:
    # the stem points at the camera and covers the middle of the fruit
    fruit = helpers.fruit_at((0.0, 0.0, 0.4), axis_cam=(0.0, 0.0, -1.0))
    sensor = helpers.small_sensor(width=640, height=480)
    lf = render_rgbd(helpers.make_scene(fruits=[fruit], sensor=sensor), noise=False)
    assert lf.truth.data["visible_fraction"][0] == 1.0
    assert lf.truth.data["visible_area_px"][0] < lf.truth.data["unoccluded_area_px"][0] + 1
    assert (lf.semantic == 4).sum() > 0  # the stem is there, in front


@pytest.mark.parametrize("preset", ["isolated-fruit", "fruit-fruit"])
def test_isolated_and_side_by_side_presets(preset: str) -> None:
    for seed in range(3):
        lf = render_rgbd(generate_scene(preset, seed=seed, resolution_scale=0.3), noise=False)
        vf = lf.truth.data["visible_fraction"]
        if preset == "isolated-fruit":
            assert len(vf) == 1
            assert vf[0] == 1.0
        else:
            assert len(vf) >= 2


@pytest.mark.parametrize(
    ("preset", "serious"), [("occlusion-little", False), ("occlusion-serious", True)]
)
def test_occlusion_presets_fall_in_their_bands(preset: str, serious: bool) -> None:
    """000 Fig. 19: little occlusion > 50 % of the fruit visible, serious ≤ 50 %."""
    for seed in range(4):
        scene = generate_scene(preset, seed=seed, resolution_scale=0.5)
        lf = render_rgbd(scene, noise=False)
        assert len(lf.truth) == 1
        vf = float(lf.truth.data["visible_fraction"][0])
        assert vf == pytest.approx(float(dict(scene.params)["visible_fraction"]), abs=1e-3)
        if serious:
            assert 0.0 < vf <= 0.5
        else:
            assert 0.5 < vf < 1.0
