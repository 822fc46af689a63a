"""Same seed → same scene and same bytes; different seed → different scene."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pomona.synth import generate_scene, render_dataset, render_rgbd, render_stereo


def test_same_seed_same_scene_different_seed_different_scene() -> None:
    a = generate_scene("cluster", seed=11, resolution_scale=0.2)
    b = generate_scene("cluster", seed=11, resolution_scale=0.2)
    c = generate_scene("cluster", seed=12, resolution_scale=0.2)
    assert a == b
    assert a.fruits != c.fruits
    assert a.camera_pose == b.camera_pose


def test_same_seed_renders_identical_arrays() -> None:
    scene = generate_scene("close-shot", seed=9, resolution_scale=0.3)
    x, y = render_rgbd(scene), render_rgbd(scene)
    for attr in ("color_rgb", "depth_m", "ir"):
        np.testing.assert_array_equal(getattr(x.frame, attr), getattr(y.frame, attr))
    np.testing.assert_array_equal(x.semantic, y.semantic)
    assert x.truth == y.truth
    assert x.fruits == y.fruits
    other = render_rgbd(generate_scene("close-shot", seed=10, resolution_scale=0.3))
    assert not np.array_equal(x.frame.color_rgb, other.frame.color_rgb)
    s1 = render_stereo(generate_scene("stereo-orchard", seed=1, resolution_scale=0.15))
    s2 = render_stereo(generate_scene("stereo-orchard", seed=1, resolution_scale=0.15))
    np.testing.assert_array_equal(s1.frame.right_rgb, s2.frame.right_rgb)


def _files(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


def test_written_dataset_bytes_are_identical(tmp_path: Path) -> None:
    kw = {"n": 2, "seed": 4, "previews": 1, "resolution_scale": 0.2}
    a = _files(render_dataset("fruit-leaf", out=tmp_path / "a", **kw))
    b = _files(render_dataset("fruit-leaf", out=tmp_path / "b", **kw))
    assert a.keys() == b.keys()
    assert any(k.startswith("images/") for k in a)
    assert any(k.startswith("depth/") for k in a)
    assert any(k.startswith("previews/") for k in a)
    for k in a:
        assert a[k] == b[k], k
