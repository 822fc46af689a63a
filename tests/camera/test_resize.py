"""Resized and cropped frames and intrinsics, pixel-centre convention."""

from __future__ import annotations

import numpy as np
import pytest

from pomona.camera import (
    crop_frame,
    depth_to_points,
    project_points,
    resize_frame,
    resize_nearest,
    unproject_pixels,
)
from pomona.core.camera import CameraIntrinsics
from pomona.core.frames import RGBDFrame
from pomona.errors import InputError


def _points_in_view(seed: int, n: int = 400) -> np.ndarray:
    rng = np.random.default_rng(seed)
    z = rng.uniform(0.2, 2.0, n)
    return np.column_stack([rng.uniform(-0.35, 0.35, (n, 2)) * z[:, None], z])


def _frame(intr: CameraIntrinsics, seed: int = 30) -> RGBDFrame:
    rng = np.random.default_rng(seed)
    h, w = intr.shape_hw
    color = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    depth = rng.uniform(0.2, 1.0, (h, w)).astype(np.float32)
    depth[rng.random((h, w)) < 0.25] = np.nan
    ir = rng.integers(0, 4000, (h, w), dtype=np.uint16)
    return RGBDFrame(color, depth, intr, ir, timestamp_s=1.25, frame_id="f7")


# -- intrinsics round trips -----------------------------------------------------------------------
@pytest.mark.parametrize(("width", "height"), [(320, 240), (1280, 960), (500, 301), (641, 480)])
def test_scaled_intrinsics_follow_pixel_centres(
    camera: CameraIntrinsics, width: int, height: int
) -> None:
    points = _points_in_view(31)
    uv = project_points(points, camera)
    scaled = camera.scaled(width=width, height=height)
    sx, sy = width / camera.width, height / camera.height
    expected = np.column_stack([sx * (uv[:, 0] + 0.5) - 0.5, sy * (uv[:, 1] + 0.5) - 0.5])
    np.testing.assert_allclose(project_points(points, scaled), expected, atol=1e-9)
    # and back: the resized pixel with the same depth is the same 3D point
    np.testing.assert_allclose(unproject_pixels(expected, points[:, 2], scaled), points, atol=1e-9)


def test_cropped_intrinsics_shift_pixels(camera: CameraIntrinsics) -> None:
    points = _points_in_view(32)
    uv = project_points(points, camera)
    cropped = camera.cropped(x0=37, y0=11, width=400, height=300)
    np.testing.assert_allclose(project_points(points, cropped), uv - [37, 11], atol=1e-9)
    np.testing.assert_allclose(unproject_pixels(uv - [37, 11], points[:, 2], cropped), points)


# -- frames ---------------------------------------------------------------------------------------
def test_resize_frame_channels(cameras: dict[str, CameraIntrinsics]) -> None:
    frame = _frame(cameras["opencv5"])
    out = resize_frame(frame, width=320, height=240)
    assert out.shape_hw == (240, 320)
    assert out.color_rgb is not None
    assert out.color_rgb.dtype == np.uint8
    assert out.depth_m is not None
    assert out.depth_m.dtype == np.float32
    assert out.ir is not None
    assert out.ir.dtype == np.uint16
    assert out.intrinsics == cameras["opencv5"].scaled(width=320, height=240)
    assert (out.frame_id, out.timestamp_s) == ("f7", 1.25)


def test_resize_depth_is_nearest_pixel_centre(cameras: dict[str, CameraIntrinsics]) -> None:
    frame = _frame(cameras["pinhole"])
    assert frame.depth_m is not None
    assert frame.ir is not None
    for width, height in [(320, 240), (213, 160), (1000, 700)]:
        out = resize_frame(frame, width=width, height=height)
        assert out.depth_m is not None
        assert out.ir is not None
        rows = np.floor((np.arange(height) + 0.5) * 480 / height).astype(int)
        cols = np.floor((np.arange(width) + 0.5) * 640 / width).astype(int)
        np.testing.assert_array_equal(out.depth_m, frame.depth_m[np.ix_(rows, cols)])
        np.testing.assert_array_equal(out.ir, frame.ir[np.ix_(rows, cols)])


def test_upscaled_depth_reproduces_original_points(camera: CameraIntrinsics) -> None:
    """At ×3, resized pixel 3k + 1 is centred on original pixel k: same ray, same depth."""
    frame = _frame(camera)
    assert frame.depth_m is not None
    big = resize_frame(frame, width=3 * camera.width, height=3 * camera.height)
    assert big.depth_m is not None
    assert big.intrinsics is not None
    original = depth_to_points(frame.depth_m, camera)[::7, ::9].reshape(-1, 3)
    rows, cols = np.mgrid[0 : camera.height : 7, 0 : camera.width : 9]
    uv_big = np.column_stack([3 * cols.ravel() + 1, 3 * rows.ravel() + 1]).astype(float)
    z_big = big.depth_m[3 * rows.ravel() + 1, 3 * cols.ravel() + 1]
    resized = unproject_pixels(uv_big, z_big, big.intrinsics)
    np.testing.assert_allclose(resized, original, rtol=1e-5, atol=1e-6)
    assert np.array_equal(np.isnan(resized), np.isnan(original))
    assert np.isnan(original).any()


@pytest.mark.parametrize(("width", "height"), [(32, 24), (16, 12), (40, 30), (128, 96), (96, 72)])
def test_resize_color_keeps_linear_ramps_in_place(width: int, height: int) -> None:
    """A steep linear ramp sampled at pixel centres stays the ramp at the new pixel centres.

    Box averaging at a fractional ratio and uint8 rounding stay within 0.9; a half-pixel shift,
    or nearest neighbour, is off by up to half the slope (2).
    """
    cam = CameraIntrinsics(60.0, 60.0, 31.5, 23.5, 64, 48)
    u = np.arange(64, dtype=np.float64)
    v = np.arange(48, dtype=np.float64)
    red = np.broadcast_to(4.0 * u[None, :] + 3.0, (48, 64))
    green = np.broadcast_to(4.0 * v[:, None] + 10.0, (48, 64))
    color = np.stack([red, green, np.full((48, 64), 99.0)], axis=-1)
    frame = RGBDFrame(np.rint(color).astype(np.uint8), None, cam)
    out = resize_frame(frame, width=width, height=height)
    assert out.color_rgb is not None
    sx, sy = width / 64, height / 48
    u_src = (np.arange(width) + 0.5) / sx - 0.5
    v_src = (np.arange(height) + 0.5) / sy - 0.5
    inner = (slice(2, height - 2), slice(2, width - 2))
    err_red = out.color_rgb[..., 0][inner] - (4.0 * u_src[None, :] + 3.0)[:, inner[1]]
    err_green = out.color_rgb[..., 1][inner] - (4.0 * v_src[:, None] + 10.0)[inner[0], :]
    assert np.abs(err_red).max() <= 0.9
    assert np.abs(err_green).max() <= 0.9
    assert abs(err_red.mean()) < 0.4
    assert abs(err_green.mean()) < 0.4
    assert (out.color_rgb[..., 2] == 99).all()


def test_shrinking_colour_averages_its_source_block() -> None:
    """Shrinking by an integer factor is anti-aliased: each output pixel is its block's mean."""
    rng = np.random.default_rng(33)
    color = rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)
    out = resize_frame(RGBDFrame(color, None), width=16, height=12)
    assert out.color_rgb is not None
    block_mean = color.reshape(12, 4, 16, 4, 3).mean(axis=(1, 3))
    np.testing.assert_allclose(out.color_rgb, block_mean, atol=0.51)


def test_resize_depth_only_frame_without_intrinsics() -> None:
    depth = np.full((40, 60), 0.5, np.float32)
    depth[0, 0] = np.nan
    out = resize_frame(RGBDFrame(None, depth), width=30, height=20)
    assert out.color_rgb is None
    assert out.intrinsics is None
    assert out.depth_m is not None
    assert out.depth_m.shape == (20, 30)
    assert np.isfinite(out.depth_m).all()  # pixel (0, 0) is not the nearest of any output
    assert set(np.unique(out.depth_m[np.isfinite(out.depth_m)])) == {np.float32(0.5)}


def test_resize_nearest_any_dtype() -> None:
    labels = np.arange(12, dtype=np.int64).reshape(3, 4)
    out = resize_nearest(labels, width=8, height=6)
    assert out.dtype == np.int64
    np.testing.assert_array_equal(out[::2, ::2], labels)
    np.testing.assert_array_equal(out[1::2, 1::2], labels)


def test_crop_frame(camera: CameraIntrinsics) -> None:
    frame = _frame(camera)
    assert frame.depth_m is not None
    assert frame.color_rgb is not None
    assert frame.ir is not None
    out = crop_frame(frame, x0=100, y0=50, width=200, height=150)
    assert out.shape_hw == (150, 200)
    assert out.depth_m is not None
    assert out.color_rgb is not None
    assert out.ir is not None
    np.testing.assert_array_equal(out.color_rgb, frame.color_rgb[50:200, 100:300])
    np.testing.assert_array_equal(out.ir, frame.ir[50:200, 100:300])
    assert out.intrinsics == camera.cropped(x0=100, y0=50, width=200, height=150)
    assert out.intrinsics is not None
    np.testing.assert_allclose(
        depth_to_points(out.depth_m, out.intrinsics),
        depth_to_points(frame.depth_m, camera)[50:200, 100:300],
        rtol=1e-6,
        atol=1e-7,
    )


def test_bad_input_names_the_input(cameras: dict[str, CameraIntrinsics]) -> None:
    frame = _frame(cameras["pinhole"])
    with pytest.raises(InputError) as err:
        crop_frame(frame, x0=600, y0=0, width=100, height=100)
    assert err.value.name == "crop window"
    with pytest.raises(InputError) as err:
        crop_frame(frame, x0=-1, y0=0, width=100, height=100)
    assert err.value.name == "crop window"
    with pytest.raises(InputError) as err:
        crop_frame(frame, x0=1.5, y0=0, width=100, height=100)  # type: ignore[arg-type]
    assert err.value.name == "x0"
    with pytest.raises(InputError) as err:
        resize_frame(frame, width=0, height=10)
    assert err.value.name == "width"
    with pytest.raises(InputError) as err:
        resize_frame(frame.depth_m, width=10, height=10)  # type: ignore[arg-type]
    assert err.value.name == "frame"
    with pytest.raises(InputError) as err:
        resize_nearest(np.zeros(5), width=10, height=10)
    assert err.value.name == "image"
