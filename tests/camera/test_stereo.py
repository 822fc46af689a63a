"""Stereo rectification, disparity ↔ depth and triangulation."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pomona.camera import (
    StereoRectification,
    depth_to_disparity,
    disparity_to_depth,
    is_rectified_rig,
    project_points,
    rectify_pair,
    rectify_stereo,
    triangulate_points,
    triangulate_rectified,
    unproject_pixels,
)
from pomona.core.camera import CameraIntrinsics, StereoRig
from pomona.core.frames import StereoFrame
from pomona.core.transform import Transform
from pomona.errors import InputError

_W, _H = 640, 480


def _rig(kind: str) -> StereoRig:
    if kind == "fisheye":
        left = CameraIntrinsics(
            290.0, 290.5, 321.0, 238.0, _W, _H, "fisheye", (-0.01, 0.03, -0.03, 0.006)
        )
        right = CameraIntrinsics(
            292.0, 291.0, 318.5, 242.0, _W, _H, "fisheye", (-0.008, 0.028, -0.031, 0.007)
        )
    elif kind == "opencv":
        left = CameraIntrinsics(
            610.0, 611.0, 322.0, 238.0, _W, _H, "opencv", (-0.21, 0.06, 0.0007, -0.0004, -0.01)
        )
        right = CameraIntrinsics(
            606.0, 607.5, 316.0, 243.5, _W, _H, "opencv", (-0.19, 0.05, -0.0005, 0.0003, 0.0)
        )
    else:
        left = CameraIntrinsics(600.0, 600.0, 319.5, 239.5, _W, _H)
        right = CameraIntrinsics(605.0, 604.0, 321.0, 236.0, _W, _H)
    transform = Transform.from_rotvec(
        [0.012, -0.021, 0.004], [-0.12, 0.0015, -0.002], to_frame="right", from_frame="left"
    )
    return StereoRig(left, right, transform, name=kind)


RIG_KINDS = ["pinhole", "opencv", "fisheye"]


@pytest.fixture(params=RIG_KINDS, scope="module")
def rig_and_rect(request: pytest.FixtureRequest) -> tuple[StereoRig, StereoRectification]:
    rig = _rig(request.param)
    return rig, rectify_stereo(rig)


def _points_seen_by_both(seed: int, n: int = 300) -> np.ndarray:
    rng = np.random.default_rng(seed)
    z = rng.uniform(0.5, 3.0, n)
    xy = rng.uniform(-0.25, 0.25, (n, 2))
    xy[:, 0] += 0.06 / z  # between the two cameras
    return np.column_stack([xy * z[:, None], z])


# -- disparity <-> depth ---------------------------------------------------------------------------
def test_disparity_depth_round_trip() -> None:
    rng = np.random.default_rng(40)
    depth = rng.uniform(0.3, 1.6, 1000)
    disparity = depth_to_disparity(depth, focal_px=1000.0, baseline_m=0.2)
    np.testing.assert_allclose(disparity, 1000.0 * 0.2 / depth)
    np.testing.assert_allclose(
        disparity_to_depth(disparity, focal_px=1000.0, baseline_m=0.2), depth
    )


def test_disparity_002_eq2_numbers() -> None:
    """002: baseline 200 mm; with a_x = 1000 px a 100 px disparity is 2 m away."""
    assert disparity_to_depth(np.array([100.0]), focal_px=1000.0, baseline_m=0.2)[0] == 2.0


def test_disparity_invalid_and_dtype() -> None:
    d = np.array([[10.0, 0.0], [-3.0, np.nan]], dtype=np.float32)
    z = disparity_to_depth(d, focal_px=500.0, baseline_m=0.1)
    assert z.dtype == np.float32
    assert z[0, 0] == pytest.approx(5.0)
    assert np.isnan(z.ravel()[1:]).all()
    back = depth_to_disparity(np.array([2.0, 0.0, -1.0, np.nan]), focal_px=500.0, baseline_m=0.1)
    assert back.dtype == np.float64
    assert back[0] == pytest.approx(25.0)
    assert np.isnan(back[1:]).all()
    assert disparity_to_depth([1, 2], focal_px=1.0, baseline_m=1.0).dtype == np.float64


@settings(max_examples=50, deadline=None)
@given(st.floats(0.01, 1e4), st.floats(10.0, 5000.0), st.floats(0.01, 2.0))
def test_disparity_depth_inverse(depth: float, focal: float, baseline: float) -> None:
    d = depth_to_disparity(np.array([depth]), focal_px=focal, baseline_m=baseline)
    assert d[0] > 0
    z = disparity_to_depth(d, focal_px=focal, baseline_m=baseline)
    assert z[0] == pytest.approx(depth, rel=1e-12)


@pytest.mark.parametrize("bad", [0.0, -1.0, np.nan, np.inf])
def test_disparity_bad_focal_or_baseline(bad: float) -> None:
    with pytest.raises(InputError) as err:
        disparity_to_depth(np.ones(3), focal_px=bad, baseline_m=0.1)
    assert err.value.name == "focal_px"
    with pytest.raises(InputError) as err:
        depth_to_disparity(np.ones(3), focal_px=500.0, baseline_m=bad)
    assert err.value.name == "baseline_m"


# -- rectified triangulation -----------------------------------------------------------------------
def test_triangulate_rectified_parallel_rig() -> None:
    cam = CameraIntrinsics(1000.0, 990.0, 640.0, 360.0, 1280, 720)
    rig = StereoRig.parallel(cam, baseline_m=0.2)
    points = _points_seen_by_both(41)
    uv_left = project_points(points, cam)
    uv_right = project_points(rig.right_from_left.apply(points), cam)
    np.testing.assert_allclose(uv_left[:, 1], uv_right[:, 1], atol=1e-9)
    disparity = uv_left[:, 0] - uv_right[:, 0]
    assert (disparity > 0).all()
    np.testing.assert_allclose(triangulate_rectified(uv_left, disparity, rig), points, atol=1e-9)


def test_triangulate_rectified_matches_002_eq2() -> None:
    cam = CameraIntrinsics(1200.0, 1180.0, 640.0, 480.0, 1280, 960)
    rig = StereoRig.parallel(cam, baseline_m=0.2)
    u1, v1, d = 700.0, 400.0, 150.0
    x1 = 0.2 * (u1 - 640.0) / d
    y1 = 0.2 * 1200.0 * (v1 - 480.0) / (1180.0 * d)
    z1 = 0.2 * 1200.0 / d
    got = triangulate_rectified([[u1, v1]], [d], rig)
    np.testing.assert_allclose(got, [[x1, y1, z1]], rtol=1e-12)


def test_triangulate_rectified_nan_rows() -> None:
    rig = StereoRig.parallel(CameraIntrinsics(500, 500, 320, 240, 640, 480), baseline_m=0.1)
    out = triangulate_rectified(
        [[1.0, 2.0], [3.0, 4.0], [5.0, 6.0], [np.nan, 1.0]], [5, 0, -2, 3], rig
    )
    assert np.isfinite(out[0]).all()
    assert np.isnan(out[1:]).all()


def test_triangulate_rectified_refuses_unrectified_rig() -> None:
    with pytest.raises(InputError) as err:
        triangulate_rectified([[1.0, 2.0]], [3.0], _rig("pinhole"))
    assert err.value.name == "rig"
    assert not is_rectified_rig(_rig("opencv"))


def test_triangulate_rectified_shape_mismatch() -> None:
    rig = StereoRig.parallel(CameraIntrinsics(500, 500, 320, 240, 640, 480), baseline_m=0.1)
    with pytest.raises(InputError) as err:
        triangulate_rectified(np.zeros((3, 2)), np.ones(4), rig)
    assert err.value.name == "disparity_px"
    with pytest.raises(InputError) as err:
        triangulate_rectified(np.zeros((3, 3)), np.ones(3), rig)
    assert err.value.name == "uv_left_px"


# -- general triangulation -------------------------------------------------------------------------
@pytest.mark.parametrize("kind", RIG_KINDS)
def test_triangulate_points_round_trip(kind: str) -> None:
    rig = _rig(kind)
    points = _points_seen_by_both(42)
    uv_left = project_points(points, rig.left)
    uv_right = project_points(rig.right_from_left.apply(points), rig.right)
    got = triangulate_points(uv_left, uv_right, rig)
    np.testing.assert_allclose(got, points, rtol=0, atol=1e-8)


def test_triangulate_points_nan_and_shapes() -> None:
    rig = _rig("opencv")
    points = _points_seen_by_both(43, n=3)
    uv_left = project_points(points, rig.left)
    uv_right = project_points(rig.right_from_left.apply(points), rig.right)
    uv_right[1] = np.nan
    got = triangulate_points(uv_left, uv_right, rig)
    assert np.isnan(got[1]).all()
    np.testing.assert_allclose(got[[0, 2]], points[[0, 2]], atol=1e-8)
    with pytest.raises(InputError) as err:
        triangulate_points(uv_left, uv_right[:2], rig)
    assert err.value.name == "uv_right_px"
    with pytest.raises(InputError) as err:
        triangulate_points(uv_left, uv_right, rig.left)  # type: ignore[arg-type]
    assert err.value.name == "rig"


# -- rectification ---------------------------------------------------------------------------------
def test_rectified_rig_is_rectified(rig_and_rect: tuple[StereoRig, StereoRectification]) -> None:
    rig, rect = rig_and_rect
    assert is_rectified_rig(rect.rig)
    assert rect.rig.left == rect.rig.right
    assert not rect.rig.left.has_distortion
    np.testing.assert_allclose(rect.rig.right_from_left.rotation, np.eye(3))
    assert rect.rig.right_from_left.translation_m[0] < 0
    assert rect.baseline_m == pytest.approx(rig.baseline_m, rel=1e-9)
    # R2 · right_from_left · R1ᵀ is the rectified rig's pure translation
    composed = (
        rect.right_rectified_from_right
        @ rig.right_from_left
        @ rect.left_rectified_from_left.inverse()
    )
    np.testing.assert_allclose(composed.rotation, np.eye(3), atol=1e-9)
    np.testing.assert_allclose(
        composed.translation_m, rect.rig.right_from_left.translation_m, atol=1e-12
    )
    assert rect.map_left_u.shape == (_H, _W)
    assert rect.map_right_v.dtype == np.float32
    assert not rect.map_left_u.flags.writeable


def test_rectified_projections_share_rows_and_triangulate_back(
    rig_and_rect: tuple[StereoRig, StereoRectification],
) -> None:
    _, rect = rig_and_rect
    points = _points_seen_by_both(44)
    in_rect = rect.left_rectified_from_left.apply(points)
    cam = rect.rig.left
    uv_left = project_points(in_rect, cam)
    uv_right = project_points(rect.rig.right_from_left.apply(in_rect), rect.rig.right)
    np.testing.assert_allclose(uv_left[:, 1], uv_right[:, 1], atol=1e-8)
    disparity = uv_left[:, 0] - uv_right[:, 0]
    assert (disparity > 0).all()
    back = triangulate_rectified(uv_left, disparity, rect.rig)
    np.testing.assert_allclose(back, in_rect, atol=1e-9)
    np.testing.assert_allclose(
        rect.left_rectified_from_left.inverse().apply(back), points, atol=1e-9
    )


def test_remap_tables_point_at_the_original_pixels(
    rig_and_rect: tuple[StereoRig, StereoRectification],
) -> None:
    """Rectified pixel (u, v) samples the raw image where the same 3D point was imaged."""
    rig, rect = rig_and_rect
    cam = rect.rig.left
    rng = np.random.default_rng(45)
    u = rng.integers(200, 440, 50)
    v = rng.integers(150, 330, 50)
    d = rng.integers(20, 80, 50)
    in_rect = triangulate_rectified(
        np.column_stack([u, v]).astype(float), d.astype(float), rect.rig
    )
    points = rect.left_rectified_from_left.inverse().apply(in_rect)
    raw_left = project_points(points, rig.left)
    raw_right = project_points(rig.right_from_left.apply(points), rig.right)
    table_left = np.column_stack([rect.map_left_u[v, u], rect.map_left_v[v, u]])
    table_right = np.column_stack([rect.map_right_u[v, u - d], rect.map_right_v[v, u - d]])
    np.testing.assert_allclose(table_left, raw_left, atol=2e-3)
    np.testing.assert_allclose(table_right, raw_right, atol=2e-3)
    assert cam.width == _W


def _render_disc(intr: CameraIntrinsics, uv: np.ndarray, radius_px: float) -> np.ndarray:
    image = np.zeros((intr.height, intr.width, 3), np.uint8)
    cv2.circle(
        image,
        (round(uv[0] * 16), round(uv[1] * 16)),
        round(radius_px * 16),
        (255, 255, 255),
        -1,
        cv2.LINE_AA,
        shift=4,
    )
    return image


def _centroid(image: np.ndarray) -> np.ndarray:
    weight = image[..., 0].astype(np.float64)
    vv, uu = np.mgrid[: image.shape[0], : image.shape[1]]
    return np.array([(uu * weight).sum(), (vv * weight).sum()]) / weight.sum()


def test_rectify_pair_puts_a_target_on_one_row(
    rig_and_rect: tuple[StereoRig, StereoRectification],
) -> None:
    rig, rect = rig_and_rect
    point = np.array([0.05, -0.03, 1.2])
    left = _render_disc(rig.left, project_points(point, rig.left), 4.0)
    right = _render_disc(
        rig.right, project_points(rig.right_from_left.apply(point), rig.right), 4.0
    )
    frame = StereoFrame(left, right, rig, frame_id="pair-3", timestamp_s=2.0)
    out = rectify_pair(frame, rect)
    assert out.rectified
    assert out.rig is rect.rig
    assert (out.frame_id, out.timestamp_s) == ("pair-3", 2.0)
    c_left, c_right = _centroid(out.left_rgb), _centroid(out.right_rgb)
    assert abs(c_left[1] - c_right[1]) < 0.25
    got = triangulate_rectified(c_left[None], np.array([c_left[0] - c_right[0]]), rect.rig)
    expected = rect.left_rectified_from_left.apply(point)
    assert np.linalg.norm(got[0] - expected) < 0.01  # 1 cm at 1.2 m from a blob centroid


def test_rectify_pair_refuses_other_frames(
    rig_and_rect: tuple[StereoRig, StereoRectification],
) -> None:
    rig, rect = rig_and_rect
    image = np.zeros((_H, _W, 3), np.uint8)
    with pytest.raises(InputError) as err:
        rectify_pair(StereoFrame(image, image, rect.rig, rectified=True), rect)
    assert err.value.name == "frame"
    other = StereoRig.parallel(rig.left, baseline_m=0.3)
    with pytest.raises(InputError) as err:
        rectify_pair(StereoFrame(image, image, other), rect)
    assert err.value.name == "rect"
    with pytest.raises(InputError) as err:
        rectify_pair(StereoFrame(image, image, rig), "rect")  # type: ignore[arg-type]
    assert err.value.name == "rect"


def test_alpha_one_keeps_more_field_of_view() -> None:
    rig = _rig("opencv")
    tight, wide = rectify_stereo(rig, alpha=0.0), rectify_stereo(rig, alpha=1.0)
    assert wide.rig.left.fx < tight.rig.left.fx
    assert wide.alpha == 1.0


def test_rectify_stereo_bad_input() -> None:
    rig = _rig("opencv")
    with pytest.raises(InputError) as err:
        rectify_stereo(rig, alpha=1.5)
    assert err.value.name == "alpha"
    small = CameraIntrinsics(300.0, 300.0, 159.5, 119.5, 320, 240)
    with pytest.raises(InputError) as err:
        rectify_stereo(StereoRig(rig.left, small, rig.right_from_left))
    assert err.value.name == "rig"
    with pytest.raises(InputError) as err:
        rectify_stereo(StereoRig(rig.left, _rig("fisheye").right, rig.right_from_left))
    assert err.value.name == "rig"
    vertical = Transform(np.eye(3), [0.0, -0.1, 0.0], "right", "left")
    with pytest.raises(InputError) as err:
        rectify_stereo(StereoRig(rig.left, rig.right, vertical))
    assert err.value.name == "rig"
    swapped = Transform(np.eye(3), [0.1, 0.0, 0.0], "right", "left")
    with pytest.raises(InputError) as err:
        rectify_stereo(StereoRig(rig.left, rig.right, swapped))
    assert err.value.name == "rig"
    with pytest.raises(InputError) as err:
        rectify_stereo(rig.left)  # type: ignore[arg-type]
    assert err.value.name == "rig"


def test_unproject_in_rectified_frame_matches_triangulation(
    rig_and_rect: tuple[StereoRig, StereoRectification],
) -> None:
    _, rect = rig_and_rect
    uv = np.array([[300.0, 200.0], [350.5, 260.25]])
    d = np.array([40.0, 25.0])
    z = disparity_to_depth(d, focal_px=rect.rig.left.fx, baseline_m=rect.baseline_m)
    np.testing.assert_allclose(
        unproject_pixels(uv, z, rect.rig.left), triangulate_rectified(uv, d, rect.rig), atol=1e-12
    )
