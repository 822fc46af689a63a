"""Every preset generates and renders, and reproduces the setting it names."""

from __future__ import annotations

import numpy as np
import pytest

from pomona.errors import InputError
from pomona.synth import (
    CITRUS_VARIETIES,
    PRESETS,
    VARIETIES,
    draw_diameters_mm,
    generate_scene,
    render_rgbd,
)

_SCALE = {"tree-row": 0.2, "stereo-orchard": 0.15}


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_every_preset_renders(preset: str) -> None:
    scene = generate_scene(preset, seed=1, resolution_scale=_SCALE.get(preset, 0.3))
    lf = render_rgbd(scene)
    k = scene.sensor.intrinsics
    assert lf.frame.shape_hw == (k.height, k.width)
    sem = lf.semantic
    assert sem is not None
    assert (sem == 2).any()  # leaves everywhere
    if preset == "isolated-leaf":
        assert len(scene.fruits) == 0
        assert len(lf.truth) == 0
    else:
        assert len(lf.truth) >= 1
    cam = scene.camera_pose.inverse()
    z = np.array([cam.apply(f.center_m)[2] for f in scene.fruits])
    if preset in (
        "isolated-fruit",
        "fruit-leaf",
        "fruit-fruit",
        "occlusion-little",
        "occlusion-serious",
        "close-shot",
    ):
        assert scene.sensor.name == "realsense-f200"
        assert ((z > 0.16) & (z < 0.7)).all()  # 000's close-shot range
        assert all(f.variety in CITRUS_VARIETIES for f in scene.fruits)
    if preset == "tree-row":
        assert scene.sensor.name == "realsense-d435-720p"
        assert 3 <= len(scene.fruits) <= 30
        assert all(f.variety == "pomegranate" for f in scene.fruits)
        front = min(cam.apply(lf_.center_m)[2] for lf_ in scene.leaves)
        assert 0.8 < front < 2.2  # the row is seen from 1–2 m (003)
    if preset == "stereo-orchard":
        assert ((z > 0.3) & (z < 1.6 + 0.3)).all()
        assert dict(scene.params)["condition"] in ("SFP", "SFN", "SBP", "SBN", "CP", "CN")


def test_overrides() -> None:
    s = generate_scene(
        "cluster", seed=0, variety="apple", n_fruits=4, lighting="cloudy", resolution_scale=0.2
    )
    assert {f.variety for f in s.fruits} == {"apple"}
    assert len(s.fruits) == 4
    assert s.lighting.name == "cloudy"
    t = generate_scene("tree-row", seed=0, sensor="azure-kinect-1080p", resolution_scale=0.1)
    assert t.sensor.name == "azure-kinect-1080p"
    assert t.sensor.intrinsics.width == 192
    c = generate_scene("stereo-orchard", seed=0, condition="CN", resolution_scale=0.1)
    assert c.lighting.name == "cloudy"
    d = generate_scene("close-shot", seed=0, distance_m=0.3, resolution_scale=0.1)
    assert dict(d.params)["distance_m"] == "0.3"


@pytest.mark.parametrize(
    "kwargs",
    [
        {"colour": "red"},
        {"lighting": "moonlight"},
        {"variety": "banana"},
        {"condition": "XYZ"},
        {"sensor": "realsense-f200"},
        {"n_fruits": -1},
    ],
)
def test_bad_overrides_are_refused(kwargs: dict) -> None:
    with pytest.raises(InputError):
        generate_scene("stereo-orchard", seed=0, **kwargs)


def test_bad_preset_and_seed() -> None:
    with pytest.raises(InputError):
        generate_scene("orchard", seed=0)
    with pytest.raises(InputError):
        generate_scene("cluster", seed=-1)


@pytest.mark.parametrize("name", sorted(VARIETIES))
def test_variety_sizes_follow_their_sources(name: str) -> None:
    v = VARIETIES[name]
    rng = np.random.default_rng(0)
    dp, de = np.array([draw_diameters_mm(v, rng) for _ in range(3000)]).T
    mean, plus, minus = v.de_mm
    if v.spread_is_sd:
        assert de.mean() == pytest.approx(mean, abs=0.1 * plus + 0.5)
        assert de.std() == pytest.approx(plus, rel=0.25)
    else:  # 000 Table 2: mean with the distance to the extreme samples
        assert de.min() >= mean - minus - 1e-9
        assert de.max() <= mean + plus + 1e-9
        assert np.median(de) == pytest.approx(mean, abs=0.35 * (plus + minus) + 0.1)
        pm, pp, pn = v.dp_mm
        assert dp.min() >= pm - pn - 1e-9
        assert dp.max() <= pm + pp + 1e-9
        assert np.median(dp / de) == pytest.approx(v.rho[0], abs=0.05)


def test_table_2_means() -> None:
    table2 = {  # 000 Table 2: Dp, De (mm)
        "jiangxinzhou-tangerine": (43.2, 55.0),
        "yunnan-sugar-orange": (49.9, 54.3),
        "sichuan-orange": (55.0, 68.7),
        "yongchun-ponkan": (58.6, 75.0),
        "gannan-navel-orange": (66.9, 71.4),
        "egyptian-orange": (86.6, 77.9),
    }
    for name, (dp, de) in table2.items():
        assert VARIETIES[name].dp_mm[0] == dp
        assert VARIETIES[name].de_mm[0] == de
    assert VARIETIES["pomegranate"].de_mm[0] == 89.1  # 003
    assert VARIETIES["pomegranate"].dp_mm[0] == 78.9
