"""Projection, back-projection, dense point clouds and ray length ↔ z."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pomona.camera import (
    clear_geometry_caches,
    depth_to_points,
    depth_to_valid_points,
    pixel_grid,
    pixel_rays,
    pixels_to_normalized,
    project_points,
    ray_grid,
    ray_length_to_z,
    unproject_pixels,
    z_to_ray_length,
)
from pomona.core.camera import CameraIntrinsics
from pomona.errors import InputError

PixelsFn = Callable[..., Any]


def _depth_image(intr: CameraIntrinsics, seed: int, nan_fraction: float = 0.2) -> Any:
    rng = np.random.default_rng(seed)
    depth = rng.uniform(0.16, 0.7, intr.shape_hw).astype(np.float32)
    depth[rng.random(intr.shape_hw) < nan_fraction] = np.nan
    return depth


# -- round trips -----------------------------------------------------------------------------------
def test_project_unproject_round_trip(camera: CameraIntrinsics, random_pixels: PixelsFn) -> None:
    uv = random_pixels(camera, 2000, seed=1)
    depth = np.random.default_rng(2).uniform(0.2, 5.0, len(uv))
    points = unproject_pixels(uv, depth, camera)
    assert points.shape == (2000, 3)
    np.testing.assert_array_equal(points[:, 2], depth)
    np.testing.assert_allclose(project_points(points, camera), uv, atol=1e-7)


def test_unproject_project_round_trip(camera: CameraIntrinsics) -> None:
    rng = np.random.default_rng(3)
    # points inside the field of view: a central cone of normalised radius 0.4
    xy = rng.uniform(-0.4, 0.4, (1500, 2))
    z = rng.uniform(0.16, 3.0, 1500)
    points = np.column_stack([xy * z[:, None], z])
    uv = project_points(points, camera)
    np.testing.assert_allclose(unproject_pixels(uv, z, camera), points, rtol=0, atol=1e-10)


def test_without_distortion_round_trip(camera: CameraIntrinsics, random_pixels: PixelsFn) -> None:
    uv = random_pixels(camera, 500, seed=4)
    points = unproject_pixels(uv, 1.5, camera, undistort=False)
    ideal = camera.without_distortion()
    np.testing.assert_allclose(points, unproject_pixels(uv, 1.5, ideal), atol=1e-12)
    np.testing.assert_allclose(project_points(points, camera, apply_distortion=False), uv)
    if camera.has_distortion:
        assert not np.allclose(project_points(points, camera), uv, atol=0.1)


def test_project_matches_opencv(camera: CameraIntrinsics) -> None:
    rng = np.random.default_rng(5)
    z = rng.uniform(0.3, 2.0, 300)
    points = np.column_stack([rng.uniform(-0.45, 0.45, (300, 2)) * z[:, None], z])
    if camera.distortion_model == "fisheye":
        ref, _ = cv2.fisheye.projectPoints(
            points.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), camera.K, camera.dist_coeffs
        )
    else:
        ref, _ = cv2.projectPoints(points, np.zeros(3), np.zeros(3), camera.K, camera.dist_coeffs)
    np.testing.assert_allclose(project_points(points, camera), ref.reshape(-1, 2), atol=1e-9)


def test_pixel_centre_convention_principal_point(camera: CameraIntrinsics) -> None:
    uv = project_points([[0.0, 0.0, 2.0]], camera)
    np.testing.assert_allclose(uv, [[camera.cx, camera.cy]], atol=1e-12)
    pinhole = camera.without_distortion()
    # a point one focal length off-axis lands fx pixels right of cx
    np.testing.assert_allclose(
        project_points([[1.0, 0.5, 1.0]], pinhole),
        [[pinhole.cx + pinhole.fx, pinhole.cy + 0.5 * pinhole.fy]],
    )


@settings(max_examples=60, deadline=None)
@given(
    x=st.floats(-2, 2),
    y=st.floats(-2, 2),
    z=st.floats(0.05, 20),
    scale=st.floats(0.01, 100),
)
def test_projection_scale_invariant_and_depth_exact(
    x: float, y: float, z: float, scale: float
) -> None:
    cam = CameraIntrinsics(500.0, 510.0, 319.5, 239.5, 640, 480)
    p = np.array([x, y, z])
    uv = project_points(p, cam)
    np.testing.assert_allclose(project_points(scale * p, cam), uv, rtol=1e-12, atol=1e-9)
    back = unproject_pixels(uv, z, cam)
    np.testing.assert_allclose(back, p, rtol=1e-12, atol=1e-12)


# -- NaN and invalid geometry ----------------------------------------------------------------------
def test_project_behind_camera_and_nan(camera: CameraIntrinsics) -> None:
    points = np.array(
        [[0.1, 0.1, 1.0], [0.1, 0.1, 0.0], [0.1, 0.1, -1.0], [np.nan, 0.0, 1.0], [0.0, 0.0, np.nan]]
    )
    uv = project_points(points, camera)
    assert np.isfinite(uv[0]).all()
    assert np.isnan(uv[1:]).all()


def test_unproject_nan_and_nonpositive_depth(camera: CameraIntrinsics) -> None:
    uv = np.array([[10.0, 20.0], [30.0, 40.0], [50.0, 60.0], [np.nan, 3.0]])
    points = unproject_pixels(uv, np.array([1.0, np.nan, 0.0, 1.0]), camera)
    assert np.isfinite(points[0]).all()
    assert np.isnan(points[1:]).all()


def test_project_keeps_leading_shape(camera: CameraIntrinsics) -> None:
    points = np.random.default_rng(6).uniform(0.1, 1.0, (4, 5, 3))
    uv = project_points(points, camera)
    assert uv.shape == (4, 5, 2)
    np.testing.assert_allclose(uv[2, 3], project_points(points[2, 3], camera))


# -- rays ------------------------------------------------------------------------------------------
def test_pixel_grid_layout() -> None:
    grid = pixel_grid(4, 3)
    assert grid.shape == (3, 4, 2)
    np.testing.assert_array_equal(grid[2, 1], [1.0, 2.0])
    with pytest.raises(InputError) as err:
        pixel_grid(0, 3)
    assert err.value.name == "width"


def test_pixel_rays_unit_and_z1(camera: CameraIntrinsics, random_pixels: PixelsFn) -> None:
    uv = random_pixels(camera, 100, seed=7)
    rays = pixel_rays(uv, camera)
    np.testing.assert_array_equal(rays[:, 2], 1.0)
    unit = pixel_rays(uv, camera, unit=True)
    np.testing.assert_allclose(np.linalg.norm(unit, axis=1), 1.0)
    np.testing.assert_allclose(unit * (rays[:, 2:] / unit[:, 2:]), rays, atol=1e-12)
    np.testing.assert_allclose(project_points(rays, camera), uv, atol=1e-7)
    np.testing.assert_allclose(pixels_to_normalized(uv, camera), rays[:, :2])


def test_ray_grid_cached_readonly(camera: CameraIntrinsics) -> None:
    grid = ray_grid(camera)
    assert grid.shape == (*camera.shape_hw, 3)
    assert grid.dtype == np.float32
    assert not grid.flags.writeable
    assert ray_grid(camera) is not None
    assert np.shares_memory(ray_grid(camera), grid)  # the cache, not a recomputation
    np.testing.assert_array_equal(grid[..., 2], 1.0)
    uv = pixel_grid(camera.width, camera.height)[::37, ::41]
    np.testing.assert_allclose(grid[::37, ::41, :2], pixels_to_normalized(uv, camera), atol=2e-6)
    clear_geometry_caches()
    assert not np.shares_memory(ray_grid(camera), grid)


# -- dense clouds ----------------------------------------------------------------------------------
def test_depth_to_points_matches_unproject(camera: CameraIntrinsics) -> None:
    depth = _depth_image(camera, seed=8)
    cloud = depth_to_points(depth, camera)
    assert cloud.shape == (camera.height, camera.width, 3)
    assert cloud.dtype == np.float32
    assert cloud.flags.writeable
    nan = np.isnan(depth)
    assert np.isnan(cloud[nan]).all()
    assert np.isfinite(cloud[~nan]).all()
    np.testing.assert_array_equal(cloud[..., 2][~nan], depth[~nan])
    uv = pixel_grid(camera.width, camera.height)
    ref = unproject_pixels(uv, depth.astype(np.float64), camera)
    np.testing.assert_allclose(cloud[~nan], ref[~nan], rtol=2e-6, atol=1e-7)


def test_depth_to_points_reprojects_to_pixel_centres(camera: CameraIntrinsics) -> None:
    depth = np.full(camera.shape_hw, 0.5, dtype=np.float32)
    cloud = depth_to_points(depth, camera)
    uv = project_points(cloud.astype(np.float64), camera)
    np.testing.assert_allclose(uv, pixel_grid(camera.width, camera.height), atol=2e-3)


def test_depth_to_points_does_not_alias_cache(cameras: dict[str, CameraIntrinsics]) -> None:
    cam = cameras["pinhole"]
    depth = np.ones(cam.shape_hw, np.float32)
    first = depth_to_points(depth, cam)
    first[...] = -1.0
    np.testing.assert_array_equal(depth_to_points(depth, cam)[..., 2], 1.0)


def test_depth_to_valid_points(camera: CameraIntrinsics) -> None:
    depth = _depth_image(camera, seed=9)
    points, vu = depth_to_valid_points(depth, camera)
    valid = ~np.isnan(depth)
    assert points.shape == (int(valid.sum()), 3)
    assert points.dtype == np.float32
    assert vu.shape == (len(points), 2)
    assert vu.dtype.kind == "i"
    np.testing.assert_array_equal(vu, np.argwhere(valid))
    np.testing.assert_array_equal(depth[vu[:, 0], vu[:, 1]], points[:, 2])
    np.testing.assert_array_equal(points, depth_to_points(depth, camera)[valid])


def test_depth_to_valid_points_mask(cameras: dict[str, CameraIntrinsics]) -> None:
    cam = cameras["opencv5"]
    depth = _depth_image(cam, seed=10)
    mask = np.zeros(cam.shape_hw, bool)
    mask[100:200, 300:420] = True
    points, vu = depth_to_valid_points(depth, cam, mask=mask)
    assert len(points) == int((mask & ~np.isnan(depth)).sum())
    assert mask[vu[:, 0], vu[:, 1]].all()
    empty_points, empty_vu = depth_to_valid_points(depth, cam, mask=np.zeros_like(mask))
    assert empty_points.shape == (0, 3)
    assert empty_vu.shape == (0, 2)


def test_all_nan_depth_gives_no_points(cameras: dict[str, CameraIntrinsics]) -> None:
    cam = cameras["pinhole"]
    depth = np.full(cam.shape_hw, np.nan, np.float32)
    assert np.isnan(depth_to_points(depth, cam)).all()
    assert depth_to_valid_points(depth, cam)[0].shape == (0, 3)


def test_pixels_beyond_the_distortion_fold_give_no_points() -> None:
    """k1 = −0.5 cannot reach normalised radius > 0.544: the image corners have no ray."""
    cam = CameraIntrinsics(500.0, 500.0, 319.5, 239.5, 640, 480, "opencv", (-0.5, 0.0, 0.0, 0.0))
    grid = ray_grid(cam)
    no_ray = np.isnan(grid[..., 0])
    assert no_ray[0, 0]
    assert not no_ray[240, 320]
    assert 0 < no_ray.mean() < 0.5
    depth = np.ones(cam.shape_hw, np.float32)
    cloud = depth_to_points(depth, cam)
    assert np.isnan(cloud[no_ray]).all()
    assert np.isfinite(cloud[~no_ray]).all()
    points, vu = depth_to_valid_points(depth, cam)
    assert len(points) == int((~no_ray).sum())
    assert not no_ray[vu[:, 0], vu[:, 1]].any()
    assert np.isnan(unproject_pixels([[0.0, 0.0]], 1.0, cam)).all()


def test_float64_depth_is_accepted(cameras: dict[str, CameraIntrinsics]) -> None:
    cam = cameras["pinhole"]
    depth = _depth_image(cam, seed=11)
    np.testing.assert_array_equal(
        depth_to_points(depth.astype(np.float64), cam), depth_to_points(depth, cam)
    )


# -- ray length <-> z ------------------------------------------------------------------------------
def test_ray_length_round_trip(camera: CameraIntrinsics) -> None:
    depth = _depth_image(camera, seed=12)
    ray_length = z_to_ray_length(depth, camera)
    assert ray_length.dtype == np.float32
    valid = ~np.isnan(depth)
    assert np.isnan(ray_length[~valid]).all()
    cloud = depth_to_points(depth, camera).astype(np.float64)
    np.testing.assert_allclose(ray_length[valid], np.linalg.norm(cloud[valid], axis=1), rtol=1e-6)
    assert (ray_length[valid] >= depth[valid]).all()
    np.testing.assert_allclose(ray_length_to_z(ray_length, camera)[valid], depth[valid], rtol=1e-6)


def test_ray_length_equals_z_on_axis(cameras: dict[str, CameraIntrinsics]) -> None:
    cam = CameraIntrinsics(500.0, 500.0, 2.0, 1.0, 5, 3)
    depth = np.full((3, 5), 2.0, np.float32)
    ray = z_to_ray_length(depth, cam)
    assert ray[1, 2] == pytest.approx(2.0)  # the principal point
    assert ray[0, 0] == pytest.approx(2.0 * np.sqrt(1 + (2 / 500) ** 2 + (1 / 500) ** 2), rel=1e-6)


def test_sphere_of_constant_range_has_varying_z(cameras: dict[str, CameraIntrinsics]) -> None:
    """000 §3.1 cuts with a sphere around the sensor: constant ray length, not constant z."""
    cam = cameras["pinhole"]
    z = ray_length_to_z(np.full(cam.shape_hw, 0.4, np.float32), cam)
    assert z[round(cam.cy), round(cam.cx)] == pytest.approx(0.4, abs=1e-6)
    assert z[0, 0] < 0.4 * 0.95
    points = depth_to_points(z, cam).reshape(-1, 3).astype(np.float64)
    np.testing.assert_allclose(np.linalg.norm(points, axis=1), 0.4, rtol=1e-6)


# -- bad input -------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda cam: project_points(np.zeros((4, 2)), cam), "points_m"),
        (lambda cam: project_points(np.zeros(3), "not a camera"), "intrinsics"),
        (lambda cam: project_points(np.array(["a", "b", "c"]), cam), "points_m"),
        (lambda cam: unproject_pixels(np.zeros((4, 3)), np.ones(4), cam), "uv_px"),
        (lambda cam: unproject_pixels(np.zeros((4, 2)), np.ones(5), cam), "depth_m"),
        (lambda cam: unproject_pixels(np.zeros((4, 2)), np.ones((3, 4)), cam), "depth_m"),
        (lambda cam: depth_to_points(np.ones((480, 641), np.float32), cam), "depth_m"),
        (lambda cam: depth_to_points(np.ones((480, 640, 1), np.float32), cam), "depth_m"),
        (lambda cam: depth_to_points(np.ones((480, 640), np.uint16), cam), "depth_m"),
        (lambda cam: depth_to_points(np.zeros((480, 640), np.float32), cam), "depth_m"),
        (lambda cam: depth_to_points(np.full((480, 640), np.inf, np.float32), cam), "depth_m"),
        (lambda cam: depth_to_valid_points(-np.ones((480, 640), np.float32), cam), "depth_m"),
        (
            lambda cam: depth_to_valid_points(
                np.ones((480, 640), np.float32), cam, mask=np.ones((480, 640), np.uint8)
            ),
            "mask",
        ),
        (
            lambda cam: depth_to_valid_points(
                np.ones((480, 640), np.float32), cam, mask=np.ones((48, 64), bool)
            ),
            "mask",
        ),
        (lambda cam: ray_length_to_z(np.ones((48, 64), np.float32), cam), "range_m"),
        (lambda cam: z_to_ray_length(np.ones((48, 64), np.float32), cam), "depth_m"),
        (lambda cam: pixel_rays(np.zeros(5), cam), "uv_px"),
    ],
)
def test_bad_input_names_the_input(
    call: Callable[[CameraIntrinsics], object], name: str, cameras: dict[str, CameraIntrinsics]
) -> None:
    with pytest.raises(InputError) as err:
        call(cameras["opencv5"])
    assert err.value.name == name
    assert err.value.expected
    assert err.value.got


def test_size_mismatch_message_says_both_sizes(cameras: dict[str, CameraIntrinsics]) -> None:
    with pytest.raises(InputError, match=r"\(480, 640\).*\(240, 320\)"):
        depth_to_points(np.ones((240, 320), np.float32), cameras["pinhole"])


def test_zero_depth_message_counts(cameras: dict[str, CameraIntrinsics]) -> None:
    depth = np.ones((480, 640), np.float32)
    depth[:2, :5] = 0.0
    depth[3, 3] = np.nan
    with pytest.raises(InputError, match="10 zero or negative"):
        depth_to_points(depth, cameras["pinhole"])
