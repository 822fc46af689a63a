"""Distortion models, their inverses and undistorted images."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import cv2
import numpy as np
import pytest

from pomona.camera import (
    distort_normalized,
    distort_pixels,
    pixel_grid,
    undistort_image,
    undistort_normalized,
    undistort_pixels,
)
from pomona.core.camera import CameraIntrinsics
from pomona.errors import InputError

PixelsFn = Callable[..., Any]


def test_undistort_inverts_distort(camera: CameraIntrinsics) -> None:
    rng = np.random.default_rng(20)
    xy = rng.uniform(-0.45, 0.45, (3000, 2))
    distorted = distort_normalized(xy, camera)
    assert distorted.shape == xy.shape
    np.testing.assert_allclose(undistort_normalized(distorted, camera), xy, rtol=0, atol=1e-10)


def test_distort_inverts_undistort_on_pixels(
    camera: CameraIntrinsics, random_pixels: PixelsFn
) -> None:
    uv = random_pixels(camera, 3000, seed=21)
    ideal = undistort_pixels(uv, camera)
    np.testing.assert_allclose(distort_pixels(ideal, camera), uv, rtol=0, atol=1e-8)


def test_distortion_moves_points(distorted_camera: CameraIntrinsics) -> None:
    xy = np.array([[0.3, -0.25]])
    assert np.abs(distort_normalized(xy, distorted_camera) - xy).max() > 1e-3
    np.testing.assert_allclose(
        distort_normalized([[0.0, 0.0]], distorted_camera), [[0, 0]], atol=1e-15
    )


def test_none_model_is_identity(cameras: dict[str, CameraIntrinsics]) -> None:
    xy = np.random.default_rng(22).normal(size=(10, 2))
    np.testing.assert_array_equal(distort_normalized(xy, cameras["pinhole"]), xy)
    np.testing.assert_array_equal(undistort_normalized(xy, cameras["pinhole"]), xy)
    np.testing.assert_array_equal(undistort_pixels(xy, cameras["pinhole"]), xy)


def test_undistort_pixels_matches_opencv(
    distorted_camera: CameraIntrinsics, random_pixels: PixelsFn
) -> None:
    cam = distorted_camera
    uv = random_pixels(cam, 500, seed=23, margin_px=20.0)
    src = uv.reshape(-1, 1, 2)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-14)
    if cam.distortion_model == "fisheye":
        ref = cv2.fisheye.undistortPoints(src, cam.K, cam.dist_coeffs, P=cam.K, criteria=criteria)
    else:
        ref = cv2.undistortPointsIter(src, cam.K, cam.dist_coeffs, np.eye(3), cam.K, criteria)
    np.testing.assert_allclose(undistort_pixels(uv, cam), ref.reshape(-1, 2), atol=1e-6)


def test_undistort_keeps_shape_and_nan(distorted_camera: CameraIntrinsics) -> None:
    xy = np.zeros((2, 3, 2))
    xy[1, 2] = np.nan
    xy[0, 1] = [0.1, 0.2]
    out = undistort_normalized(xy, distorted_camera)
    assert out.shape == (2, 3, 2)
    assert np.isnan(out[1, 2]).all()
    assert np.isfinite(out[0]).all()
    np.testing.assert_allclose(distort_normalized(out[0, 1], distorted_camera), [0.1, 0.2])


def test_unreachable_point_becomes_nan() -> None:
    # r_d = r (1 − 0.5 r²) peaks at r_d ≈ 0.544: nothing maps to r_d = 0.7
    cam = CameraIntrinsics(500, 500, 320, 240, 640, 480, "opencv", (-0.5, 0.0, 0.0, 0.0))
    out = undistort_normalized([[0.7, 0.0], [0.3, 0.0]], cam)
    assert np.isnan(out[0]).all()
    assert np.isfinite(out[1]).all()
    assert distort_normalized(out[1:], cam)[0, 0] == pytest.approx(0.3, abs=1e-12)


def test_strong_barrel_near_the_fold_converges() -> None:
    """OpenCV's fixed-point iteration stalls near the fold (~1e-4 off); Newton finishes it."""
    cam = CameraIntrinsics(500, 500, 320, 240, 640, 480, "opencv", (-0.5, 0.0, 0.0, 0.0))
    target = np.array([[0.5, 0.0], [0.53, 0.1], [0.3, 0.35]])
    xy = undistort_normalized(target, cam)
    assert np.isfinite(xy).all()
    np.testing.assert_allclose(distort_normalized(xy, cam), target, rtol=0, atol=1e-12)


def test_fisheye_nan_stays_nan(cameras: dict[str, CameraIntrinsics]) -> None:
    out = distort_normalized([[np.nan, 0.0], [0.0, 0.0]], cameras["fisheye"])
    assert np.isnan(out[0]).all()
    np.testing.assert_array_equal(out[1], [0.0, 0.0])


# -- images ----------------------------------------------------------------------------------------
def _smooth(u: Any, v: Any) -> Any:
    return 40.0 + 0.25 * u + 0.15 * v + 0.0002 * (u - 300.0) * (v - 200.0)


def test_undistort_image_color_convention(distorted_camera: CameraIntrinsics) -> None:
    """Render the distorted view of a known ideal image; undistorting must give it back."""
    cam = distorted_camera
    uv_distorted = pixel_grid(cam.width, cam.height)
    ideal_uv = undistort_pixels(uv_distorted, cam)
    distorted = _smooth(ideal_uv[..., 0], ideal_uv[..., 1]).astype(np.float32)
    out, intr = undistort_image(distorted, cam)
    assert intr == cam.without_distortion()
    assert out.dtype == np.float32
    assert out.shape == distorted.shape
    uv = pixel_grid(cam.width, cam.height)
    expected = _smooth(uv[..., 0], uv[..., 1])
    # pixels whose source lies well inside the distorted image
    src = distort_pixels(uv, cam)
    inside = (
        (src[..., 0] > 2) & (src[..., 0] < cam.width - 3) & (src[..., 1] > 2)
        & (src[..., 1] < cam.height - 3)
    )  # fmt: skip
    assert inside.mean() > 0.5
    np.testing.assert_allclose(out[inside], expected[inside], atol=0.05)
    # and the distortion really moved things: the raw image differs from the ideal one
    assert np.abs(distorted - expected)[inside].max() > 1.0


def test_undistort_image_rgb_uint8(distorted_camera: CameraIntrinsics) -> None:
    rng = np.random.default_rng(24)
    image = rng.integers(0, 256, (*distorted_camera.shape_hw, 3), dtype=np.uint8)
    out, _ = undistort_image(image, distorted_camera, kind="color")
    assert out.shape == image.shape
    assert out.dtype == np.uint8


def test_undistort_image_depth_nearest(distorted_camera: CameraIntrinsics) -> None:
    cam = distorted_camera
    rng = np.random.default_rng(25)
    depth = rng.uniform(0.2, 1.0, cam.shape_hw).astype(np.float32)
    depth[rng.random(cam.shape_hw) < 0.3] = np.nan
    out, intr = undistort_image(depth, cam, kind="depth")
    assert out.dtype == np.float32
    assert intr.distortion_model == "none"
    finite = out[np.isfinite(out)]
    assert np.isin(finite, depth[np.isfinite(depth)]).all()  # copied, never blended
    uv = pixel_grid(cam.width, cam.height)
    src = np.rint(distort_pixels(uv, cam))
    inside = (src[..., 0] >= 0) & (src[..., 0] < cam.width)
    inside &= (src[..., 1] >= 0) & (src[..., 1] < cam.height)
    iu = src[..., 0].astype(int)
    iv = src[..., 1].astype(int)
    np.testing.assert_array_equal(out[inside], depth[iv[inside], iu[inside]])
    assert np.isnan(out[~inside]).all()


def test_undistort_image_mask_and_labels(distorted_camera: CameraIntrinsics) -> None:
    cam = distorted_camera
    labels = np.zeros(cam.shape_hw, np.int32)
    labels[100:300, 200:450] = 7
    labels[320:400, 50:150] = 3
    out, _ = undistort_image(labels, cam, kind="mask")
    assert out.dtype == np.int32
    assert set(np.unique(out)) <= {0, 3, 7}
    assert (out == 7).sum() > 0.8 * (labels == 7).sum()
    mask_out, _ = undistort_image(labels == 7, cam, kind="mask")
    assert mask_out.dtype == np.bool_
    np.testing.assert_array_equal(mask_out, out == 7)


def test_undistort_image_without_distortion_copies(cameras: dict[str, CameraIntrinsics]) -> None:
    cam = cameras["pinhole"]
    image = np.arange(cam.width * cam.height, dtype=np.float32).reshape(cam.shape_hw)
    out, intr = undistort_image(image, cam, kind="depth")
    np.testing.assert_array_equal(out, image)
    assert not np.shares_memory(out, image)
    assert intr == cam


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda cam: distort_normalized(np.zeros((3, 3)), cam), "xy"),
        (lambda cam: undistort_normalized(np.zeros(3), cam), "xy_distorted"),
        (lambda cam: undistort_pixels(np.zeros((2, 1)), cam), "uv_px"),
        (lambda cam: distort_normalized(np.zeros((3, 2)), None), "intrinsics"),
        (lambda cam: undistort_image(np.zeros((10, 10), np.float32), cam), "image"),
        (lambda cam: undistort_image(np.zeros((480, 640), np.float32), cam, kind="x"), "kind"),
        (lambda cam: undistort_image(np.zeros((480, 640, 3)), cam, kind="depth"), "image"),
        (lambda cam: undistort_image(np.zeros((480, 640), np.float32), cam, kind="mask"), "image"),
        (lambda cam: undistort_image(np.zeros((480, 640), np.int64), cam, kind="color"), "image"),
    ],
)
def test_bad_input_names_the_input(
    call: Callable[[CameraIntrinsics], object], name: str, cameras: dict[str, CameraIntrinsics]
) -> None:
    with pytest.raises(InputError) as err:
        call(cameras["opencv5"])
    assert err.value.name == name
