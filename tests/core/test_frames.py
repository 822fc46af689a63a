"""RGBDFrame and StereoFrame validation."""

from __future__ import annotations

import numpy as np
import pytest

from pomona import CameraIntrinsics, InputError, RGBDFrame, StereoFrame, StereoRig

CAM = CameraIntrinsics(fx=500.0, fy=500.0, cx=31.5, cy=23.5, width=64, height=48)


def _color(h: int = 48, w: int = 64) -> np.ndarray:
    return np.zeros((h, w, 3), dtype=np.uint8)


def _depth(h: int = 48, w: int = 64) -> np.ndarray:
    d = np.full((h, w), 1.5, dtype=np.float32)
    d[0, 0] = np.nan
    return d


def test_valid_frame_and_read_only_copies() -> None:
    color = _color()
    frame = RGBDFrame(color, _depth(), CAM, frame_id="f1", timestamp_s=3)
    color[0, 0] = 255  # the frame holds a copy
    assert frame.require_color()[0, 0, 0] == 0
    assert frame.shape_hw == (48, 64)
    assert frame.valid_depth_fraction == pytest.approx(1 - 1 / (48 * 64))
    assert frame.timestamp_s == 3.0
    with pytest.raises(ValueError, match="read-only"):
        frame.require_depth()[1, 1] = 2.0


def test_size_mismatch_names_every_input() -> None:
    with pytest.raises(InputError, match=r"frame 'x'.*color_rgb 48x64.*depth_m 24x32"):
        RGBDFrame(_color(), _depth(24, 32), frame_id="x")
    with pytest.raises(InputError, match="intrinsics 48x64"):
        RGBDFrame(_color(24, 32), None, CAM)


@pytest.mark.parametrize(
    ("color", "depth", "message"),
    [
        (np.zeros((48, 64, 3), dtype=np.float32), None, "RGB uint8"),
        (np.zeros((48, 64), dtype=np.uint8), None, "RGB uint8"),
        (None, np.ones((48, 64), dtype=np.uint16), "float32 metres"),
        (None, np.zeros((48, 64), dtype=np.float32), "NaN for invalid"),
        (None, np.full((48, 64), np.inf, dtype=np.float32), "infinite"),
        (None, None, "neither"),
    ],
)
def test_bad_channels(color: np.ndarray | None, depth: np.ndarray | None, message: str) -> None:
    with pytest.raises(InputError, match=message):
        RGBDFrame(color, depth)


def test_require_helpers_name_the_frame() -> None:
    depth_only = RGBDFrame(None, _depth(), frame_id="d")
    with pytest.raises(InputError, match="frame 'd' color_rgb"):
        depth_only.require_color()
    with pytest.raises(InputError, match="frame 'd' intrinsics"):
        depth_only.require_intrinsics()
    all_invalid = RGBDFrame(None, np.full((4, 4), np.nan, dtype=np.float32), frame_id="e")
    with pytest.raises(InputError, match="all pixels invalid"):
        all_invalid.require_depth()
    assert depth_only.with_intrinsics(CAM).require_intrinsics() == CAM


def test_stereo_frame_checks_sizes_against_rig() -> None:
    rig = StereoRig.parallel(CAM, baseline_m=0.2)
    pair = StereoFrame(_color(), _color(), rig, frame_id="p")
    assert not pair.rectified
    with pytest.raises(InputError, match="right_rgb"):
        StereoFrame(_color(), _color(24, 32), rig)
