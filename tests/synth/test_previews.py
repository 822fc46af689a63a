"""Previews: readable PNGs with the expected content; contact sheets; the benchmark runs."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from pomona.synth import contact_sheet, generate_scene, render_rgbd, render_stereo, write_previews
from pomona.synth.bench import bench_synth
from pomona.synth.previews import depth_preview


def test_write_previews(tmp_path: Path) -> None:
    lf = render_rgbd(generate_scene("close-shot", seed=0, resolution_scale=0.3))
    paths = write_previews(lf, tmp_path, stem="x")
    names = sorted(p.name for p in paths)
    assert names == ["x_color.png", "x_depth.png", "x_ir.png", "x_labels.png"]
    h, w = lf.frame.shape_hw
    color = cv2.imread(str(tmp_path / "x_color.png"))[:, :, ::-1]
    np.testing.assert_array_equal(color, lf.frame.color_rgb)
    depth = cv2.imread(str(tmp_path / "x_depth.png"))
    assert depth.shape[0] == h
    assert depth.shape[1] > w
    labels = cv2.imread(str(tmp_path / "x_labels.png"))
    assert labels.shape[:2] == (h, w)
    assert not np.array_equal(labels[:, :, ::-1], lf.frame.color_rgb)


def test_stereo_previews_and_contact_sheet(tmp_path: Path) -> None:
    s = render_stereo(generate_scene("stereo-orchard", seed=0, resolution_scale=0.15))
    names = sorted(p.name for p in write_previews(s, tmp_path, stem="s"))
    assert names == ["s_color.png", "s_depth.png", "s_labels.png", "s_right.png"]
    sheet = contact_sheet(s, tmp_path / "sheet.png", width=320)
    assert cv2.imread(str(sheet)).shape[1] == 320


def test_depth_preview_marks_missing_depth_black() -> None:
    d = np.full((40, 60), 1.0, np.float32)
    d[:, :10] = np.nan
    img = depth_preview(d)
    assert (img[:, :10] == 0).all()
    assert img.shape[0] == 40
    assert img.shape[1] > 60


def test_bench_synth_reports_times() -> None:
    r = bench_synth(presets=["isolated-fruit"], repeats=1, resolution_scale=0.2)
    row = r["presets"]["isolated-fruit"]
    assert row["width"] == 128
    assert row["render_ms"] > 0
    assert row["objects"] >= 1
