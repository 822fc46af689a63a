"""PCA OBB, sign rule, stem frame and transform chains of pomona.pick (001 §3.4)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from pomona.core import Transform
from pomona.errors import FrameMismatchError, InputError
from pomona.pick import (
    deflection_angles_deg,
    estimate_pick_pose,
    fit_obb,
    fruit_points,
    gripper_from_stem,
    reject_outliers,
    stem_axis_from_points,
    stem_frame_rotation,
)


def spheroid_points(
    rng: np.random.Generator,
    *,
    axis: np.ndarray,
    a_polar_m: float,
    a_eq_m: float,
    center_m: tuple[float, float, float] = (0.02, -0.01, 0.4),
    n: int = 3000,
    noise_m: float = 0.0,
) -> np.ndarray:
    """Points on a whole spheroid with polar semi-axis along ``axis``."""
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    axis = axis / np.linalg.norm(axis)
    e1 = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    p = (
        np.asarray(center_m)
        + (u[:, 0] * a_eq_m)[:, None] * e1
        + (u[:, 1] * a_eq_m)[:, None] * e2
        + (u[:, 2] * a_polar_m)[:, None] * axis
    )
    return p + rng.normal(0, noise_m, p.shape)


def _axis_angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(
        np.degrees(np.arccos(min(1.0, abs(float(a @ b)) / np.linalg.norm(a) / np.linalg.norm(b))))
    )


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("noise_m", [0.0, 0.001])
def test_prolate_spheroid_axis_is_v1(seed: int, noise_m: float) -> None:
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=3)
    pts = spheroid_points(rng, axis=axis, a_polar_m=0.045, a_eq_m=0.03, noise_m=noise_m)
    box = fit_obb(pts)
    assert _axis_angle_deg(box.axes[0], axis) < 3.0
    assert box.extents_m[0] == pytest.approx(0.09, abs=0.004)
    assert box.extents_m[1] == pytest.approx(0.06, abs=0.004)
    assert np.all(np.diff(box.eigenvalues_m2) <= 0)


@pytest.mark.parametrize("seed", range(4))
def test_oblate_spheroid_axis_is_v3(seed: int) -> None:
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=3)
    pts = spheroid_points(rng, axis=axis, a_polar_m=0.02, a_eq_m=0.03, noise_m=0.0005)
    box = fit_obb(pts)
    assert _axis_angle_deg(box.axes[2], axis) < 3.0  # the polar axis has the least spread
    assert box.extents_m[2] == pytest.approx(0.04, abs=0.003)


def test_axes_orthonormal_right_handed_and_signed() -> None:
    rng = np.random.default_rng(7)
    for _ in range(20):
        pts = spheroid_points(rng, axis=rng.normal(size=3), a_polar_m=0.04, a_eq_m=0.028)
        box = fit_obb(pts)
        v1, v2, v3 = box.axes
        np.testing.assert_allclose(box.axes @ box.axes.T, np.eye(3), atol=1e-9)
        np.testing.assert_allclose(np.cross(v2, v1), v3, atol=1e-9)  # {S} = (v2, v1, v3)
        assert np.linalg.det(box.rotation) == pytest.approx(1.0)
        assert v1 @ np.array([0.0, -1.0, 0.0]) >= 0  # towards the image's up
        assert v3 @ box.centroid_m >= 0  # away from the camera


def test_signs_do_not_depend_on_point_order_or_small_noise() -> None:
    rng = np.random.default_rng(3)
    pts = spheroid_points(rng, axis=np.array([0.3, -1.0, 0.2]), a_polar_m=0.045, a_eq_m=0.03)
    ref = fit_obb(pts).axes
    for _ in range(10):
        perm = rng.permutation(len(pts))
        noisy = pts[perm] + rng.normal(0, 0.0005, pts.shape)
        axes = fit_obb(noisy).axes
        assert np.all(np.sum(axes * ref, axis=1) > 0.98)  # same signs, near-same axes


def test_stem_frame_pi_rotation_aligns_upright_fruit_with_camera() -> None:
    v1 = np.array([0.0, -1.0, 0.0])  # stem up in the image
    v3 = np.array([0.0, 0.0, 1.0])  # away from the camera
    v2 = np.cross(v1, v3)
    np.testing.assert_allclose(stem_frame_rotation(v1, v2, v3), np.eye(3), atol=1e-12)
    r_s = np.stack([v2, v1, v3], axis=1)
    rz_pi = Rotation.from_rotvec([0, 0, np.pi]).as_matrix()
    np.testing.assert_allclose(stem_frame_rotation(v1, v2, v3), r_s @ rz_pi, atol=1e-12)


def _cap(rng: np.random.Generator, axis: np.ndarray, center: np.ndarray) -> np.ndarray:
    """The camera-facing half of a sphere of radius 30 mm (a visible surface)."""
    p = spheroid_points(rng, axis=axis, a_polar_m=0.03, a_eq_m=0.03, center_m=tuple(center), n=4000)
    return p[(p - center) @ (-center / np.linalg.norm(center)) > 0]


def test_pick_pose_from_stem_points_and_frames() -> None:
    rng = np.random.default_rng(1)
    c = np.array([0.01, 0.02, 0.35])
    axis = np.array([0.3, -0.9, 0.1])
    axis /= np.linalg.norm(axis)
    pts = _cap(rng, axis, c)
    stem = c + np.linspace(0.032, 0.05, 15)[:, None] * axis + rng.normal(0, 0.0005, (15, 3))
    pose = estimate_pick_pose(pts, stem_points_m=stem)
    assert pose.source == "stem-pixels"
    assert _axis_angle_deg(pose.stem_direction, axis) < 3.0
    assert pose.stem_direction @ axis > 0
    truth_pick = c + (0.03 + 0.010) * axis
    assert np.linalg.norm(pose.picking_point_m - truth_pick) < 0.004
    r = pose.camera_from_stem.rotation
    np.testing.assert_allclose(r[:, 1], -pose.stem_direction, atol=1e-9)  # y' = −v1 after π
    np.testing.assert_allclose(r[:, 2], pose.approach_direction, atol=1e-9)
    np.testing.assert_allclose(pose.camera_from_stem.translation_m, pose.picking_point_m)
    prior = estimate_pick_pose(pts, method="prior")
    np.testing.assert_allclose(prior.stem_direction, [0.0, -1.0, 0.0], atol=1e-12)
    with pytest.raises(InputError):
        estimate_pick_pose(pts, method="stem-pixels")


def test_transform_chain_round_trip() -> None:
    rng = np.random.default_rng(5)
    cam_from_stem = Transform.from_rotvec(
        rng.normal(size=3), [0.02, -0.03, 0.4], to_frame="camera", from_frame="stem"
    )
    grip_from_cam = Transform.from_rotvec(
        rng.normal(size=3) * 0.2, [0.0, 0.05, 0.1], to_frame="gripper", from_frame="camera"
    )
    base_from_grip = Transform.from_rotvec(
        rng.normal(size=3), [0.5, 0.1, 0.8], to_frame="base", from_frame="gripper"
    )
    g = gripper_from_stem(cam_from_stem, grip_from_cam)
    assert g.name == "gripper_from_stem"
    b = base_from_grip @ g
    p_stem = rng.normal(size=(5, 3)) * 0.05
    back = (cam_from_stem.inverse() @ grip_from_cam.inverse() @ base_from_grip.inverse()).apply(
        b.apply(p_stem)
    )
    np.testing.assert_allclose(back, p_stem, atol=1e-12)
    np.testing.assert_allclose(
        g.apply(p_stem), grip_from_cam.apply(cam_from_stem.apply(p_stem)), atol=1e-12
    )
    with pytest.raises(FrameMismatchError):
        gripper_from_stem(cam_from_stem, base_from_grip)
    ang = deflection_angles_deg(
        Transform.from_rotvec(
            [0, 0, np.radians(30)], [0, 0, 0], to_frame="gripper", from_frame="stem"
        )
    )
    assert ang["yaw_deg"] == pytest.approx(30.0)
    assert ang["tilt_deg"] == pytest.approx(0.0, abs=1e-6)


def test_outliers_and_bad_input() -> None:
    rng = np.random.default_rng(2)
    c = np.array([0.0, 0.0, 0.4])
    pts = _cap(rng, np.array([0.0, -1.0, 0.0]), c)
    bad = np.vstack([pts, [[0.0, 0.0, 1.5], [0.2, 0.2, 0.1]]])
    kept = reject_outliers(bad)
    assert len(kept) >= 0.9 * len(pts)
    assert kept[:, 2].max() < 0.45
    with pytest.raises(InputError):
        fit_obb(np.zeros((3, 3)))
    with pytest.raises(InputError):
        fit_obb(np.zeros((10, 2)))
    with pytest.raises(InputError):
        estimate_pick_pose(pts, method="nope")  # type: ignore[arg-type]
    with pytest.raises(InputError):
        stem_axis_from_points(np.zeros((0, 3)), center_m=c)
    with pytest.raises(InputError):
        fit_obb(pts, up=(0.0, 0.0, 0.0))


def test_fruit_points_from_mask_and_box() -> None:
    from pomona.core import CameraIntrinsics

    k = CameraIntrinsics(500.0, 500.0, 31.5, 23.5, 64, 48)
    depth = np.full((48, 64), 0.5, np.float32)
    depth[0, 0] = np.nan
    mask = np.zeros((48, 64), bool)
    mask[10:30, 20:40] = True
    pts = fruit_points(depth, k, mask)
    assert pts.shape[1] == 3
    assert len(pts) > 100
    assert np.allclose(pts[:, 2], 0.5)
    assert len(fruit_points(depth, k, np.array([19.5, 9.5, 39.5, 29.5]), erode_px=0)) == 400
    with pytest.raises(InputError):
        fruit_points(depth, k, np.zeros((10, 10), bool))


@given(
    seed=st.integers(0, 10_000),
    axis=st.tuples(*(st.floats(-1, 1) for _ in range(3))).filter(
        lambda a: float(np.linalg.norm(a)) > 0.2
    ),
)
@settings(max_examples=25, deadline=None)
def test_obb_invariant_under_permutation(seed: int, axis: tuple[float, float, float]) -> None:
    rng = np.random.default_rng(seed)
    pts = spheroid_points(rng, axis=np.asarray(axis), a_polar_m=0.045, a_eq_m=0.03, n=800)
    a = fit_obb(pts)
    b = fit_obb(pts[rng.permutation(len(pts))])
    np.testing.assert_allclose(a.axes, b.axes, atol=1e-8)
    np.testing.assert_allclose(a.extents_m, b.extents_m, atol=1e-12)


def test_fast_sphere_fit_with_outliers() -> None:
    from pomona.pick import fit_sphere_fast

    rng = np.random.default_rng(9)
    c = np.array([0.01, 0.0, 0.45])
    pts = _cap(rng, np.array([0.0, -1.0, 0.0]), c) + rng.normal(0, 0.0005, (1, 3))
    bad = np.vstack([pts, rng.uniform(-0.05, 0.05, (60, 3)) + c - [0, 0, 0.05]])
    center, radius = fit_sphere_fast(bad)
    assert np.linalg.norm(center - c) < 0.003
    assert radius == pytest.approx(0.03, abs=0.002)
