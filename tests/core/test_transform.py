"""Transform: frames, composition, inverse, application; round trips through each representation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pomona import FrameMismatchError, InputError, Transform


def _random_transform(rng: np.random.Generator, to: str, frm: str) -> Transform:
    rotation = Rotation.random(random_state=int(rng.integers(1 << 31))).as_matrix()
    return Transform(rotation, rng.normal(size=3), to, frm)


def test_apply_matches_matrix_product() -> None:
    rng = np.random.default_rng(0)
    t = _random_transform(rng, "camera", "fruit")
    points = rng.normal(size=(50, 3))
    homogeneous = np.c_[points, np.ones(50)] @ t.as_matrix().T
    np.testing.assert_allclose(t.apply(points), homogeneous[:, :3], atol=1e-12)


def test_compose_follows_frames_and_matches_sequential_application() -> None:
    rng = np.random.default_rng(1)
    base_from_camera = _random_transform(rng, "base", "camera")
    camera_from_fruit = _random_transform(rng, "camera", "fruit")
    base_from_fruit = base_from_camera @ camera_from_fruit
    assert base_from_fruit.name == "base_from_fruit"
    points = rng.normal(size=(20, 3))
    np.testing.assert_allclose(
        base_from_fruit.apply(points),
        base_from_camera.apply(camera_from_fruit.apply(points)),
        atol=1e-12,
    )


def test_compose_refuses_mismatched_frames() -> None:
    rng = np.random.default_rng(2)
    a = _random_transform(rng, "base", "camera")
    b = _random_transform(rng, "gripper", "fruit")
    with pytest.raises(FrameMismatchError, match=r"'camera'.*'gripper'"):
        _ = a @ b


def test_inverse_round_trip() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        t = _random_transform(rng, "a", "b")
        inv = t.inverse()
        assert (inv.to_frame, inv.from_frame) == ("b", "a")
        assert (t @ inv).allclose(Transform.identity("a"), atol=1e-12)
        assert (inv @ t).allclose(Transform.identity("b"), atol=1e-12)
        points = rng.normal(size=(10, 3))
        np.testing.assert_allclose(inv.apply(t.apply(points)), points, atol=1e-12)


def test_representation_round_trips() -> None:
    rng = np.random.default_rng(4)
    t = _random_transform(rng, "camera", "stem")
    via_matrix = Transform.from_matrix(t.as_matrix(), to_frame="camera", from_frame="stem")
    via_rotvec = Transform.from_rotvec(
        t.as_rotvec(), t.translation_m, to_frame="camera", from_frame="stem"
    )
    via_quat = Transform.from_quaternion(
        t.as_quaternion_xyzw(), t.translation_m, to_frame="camera", from_frame="stem"
    )
    for other in (via_matrix, via_rotvec, via_quat):
        assert other.allclose(t, atol=1e-12)
    assert Transform.from_dict(t.to_dict()) == t


def test_vectors_are_rotated_not_translated() -> None:
    t = Transform(np.eye(3), np.array([1.0, 2.0, 3.0]), "a", "b")
    np.testing.assert_array_equal(t.apply_to_vectors([0.0, 0.0, 1.0]), [0.0, 0.0, 1.0])


def test_nan_points_stay_nan() -> None:
    t = Transform.identity("a")
    out = t.apply([[np.nan, 0.0, 1.0]])
    assert np.isnan(out[0, 0])


def test_objects_are_frozen_and_arrays_read_only() -> None:
    t = Transform.identity("a")
    with pytest.raises(AttributeError):
        t.to_frame = "b"  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        t.rotation[0, 0] = 2.0


@pytest.mark.parametrize(
    ("rotation", "message"),
    [
        (np.diag([1.0, 1.0, -1.0]), "proper rotation"),
        (np.eye(3) * 2, "orthonormal"),
        (np.eye(2), r"shape \(3, 3\)"),
        (np.full((3, 3), np.nan), "finite"),
    ],
)
def test_invalid_rotations_are_refused(rotation: np.ndarray, message: str) -> None:
    with pytest.raises(InputError, match=message):
        Transform(rotation, np.zeros(3), "a", "b")


def test_bad_frame_names_and_points() -> None:
    with pytest.raises(InputError, match="frame name"):
        Transform(np.eye(3), np.zeros(3), "", "b")
    with pytest.raises(InputError, match=r"\(\.\.\., 3\)"):
        Transform.identity("a").apply(np.zeros((4, 2)))
