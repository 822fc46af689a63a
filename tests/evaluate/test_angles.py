"""Tests of pomona.evaluate.angles: angle between directions (001's θ) and its statistics."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pomona.errors import InputError
from pomona.evaluate import angle_error_deg, angle_error_stats


def test_angle_error_hand_computed() -> None:
    x = [1.0, 0.0, 0.0]
    est = np.array([x, x, x, x, [0.0, 0.0, 2.0]])
    truth = np.array([[0.0, 1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [-1.0, 1.0, 0.0], x])
    signed = angle_error_deg(est, truth)
    # x vs y: 90; x vs (1,1,0): 45; x vs -x: 180; x vs (-1,1,0): 135; z vs x: 90
    assert signed == pytest.approx([90.0, 45.0, 180.0, 135.0, 90.0])
    unsigned = angle_error_deg(est, truth, axis_is_signed=False)
    # an axis has no sign: min(θ, 180 - θ)
    assert unsigned == pytest.approx([90.0, 45.0, 0.0, 45.0, 90.0])


def test_angle_error_is_scale_free() -> None:
    est = np.array([[0.0, 3.0, 4.0]])
    truth = np.array([[0.0, 0.0, 1e-6]])
    # cos θ = 4/5 -> θ = 36.87°
    assert angle_error_deg(est, truth)[0] == pytest.approx(math.degrees(math.acos(0.8)))
    assert angle_error_deg(est * 1e6, truth * 7)[0] == pytest.approx(math.degrees(math.acos(0.8)))


def test_angle_error_keeps_precision_for_tiny_angles() -> None:
    # 1e-9 rad apart: arccos(clip(dot)) would return 0 (dot rounds to 1.0)
    est = np.array([[1.0, 1e-9, 0.0]])
    truth = np.array([[1.0, 0.0, 0.0]])
    assert angle_error_deg(est, truth)[0] == pytest.approx(math.degrees(1e-9), rel=1e-6)
    # and near 180° for signed directions, near 0° for the unsigned axis
    flipped = angle_error_deg(-est, truth)[0]
    assert 180.0 - flipped == pytest.approx(math.degrees(1e-9), rel=1e-6)
    unsigned = angle_error_deg(-est, truth, axis_is_signed=False)[0]
    assert unsigned == pytest.approx(math.degrees(1e-9), rel=1e-3)


def test_angle_error_2d_directions() -> None:
    est = np.array([[1.0, 0.0], [1.0, 1.0]])
    truth = np.array([[0.0, 1.0], [1.0, 0.0]])
    assert angle_error_deg(est, truth) == pytest.approx([90.0, 45.0])


def test_angle_error_empty_input() -> None:
    assert angle_error_deg(np.zeros((0, 3)), np.zeros((0, 3))).shape == (0,)
    assert angle_error_deg([], []).shape == (0,)


@pytest.mark.parametrize(
    ("est", "truth", "name"),
    [
        (np.zeros((1, 3)), np.ones((1, 3)), "estimated"),
        (np.ones((2, 3)), np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]), "truth"),
        (np.ones((2, 3)), np.ones((3, 3)), "truth"),
        (np.ones((2, 3)), np.ones((2, 2)), "truth"),
        (np.ones(3), np.ones(3), "estimated"),
        (np.ones((2, 1)), np.ones((2, 1)), "estimated"),
        (np.array([[np.nan, 1.0, 0.0]]), np.ones((1, 3)), "estimated"),
    ],
)
def test_angle_error_bad_inputs_name_the_argument(
    est: np.ndarray, truth: np.ndarray, name: str
) -> None:
    with pytest.raises(InputError, match=f"^{name}:"):
        angle_error_deg(est, truth)


def test_zero_vector_message() -> None:
    with pytest.raises(InputError, match="zero vector at row 1"):
        angle_error_deg(np.array([[1.0, 0, 0], [0, 0, 0]]), np.ones((2, 3)))


@settings(database=None, max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 40))
def test_angle_error_invariants(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(n, 3))
    b = rng.normal(size=(n, 3))
    theta = angle_error_deg(a, b)
    assert np.all((theta >= 0.0) & (theta <= 180.0))
    assert np.allclose(theta, angle_error_deg(b, a))
    # agrees with the textbook arccos of the normalised dot product away from 0 and 180
    cos = np.sum(a * b, axis=1) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)
    assert np.allclose(theta, np.degrees(np.arccos(np.clip(cos, -1, 1))), atol=1e-6)
    # reversing one direction gives the supplement
    assert np.allclose(angle_error_deg(a, -b), 180.0 - theta)
    # unsigned = min(θ, 180 - θ), in [0, 90], and insensitive to either sign
    unsigned = angle_error_deg(a, b, axis_is_signed=False)
    assert np.allclose(unsigned, np.minimum(theta, 180.0 - theta))
    assert np.all(unsigned <= 90.0 + 1e-12)
    assert np.allclose(angle_error_deg(-a, b, axis_is_signed=False), unsigned)
    # a common rotation of both sets changes nothing
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    assert np.allclose(angle_error_deg(a @ q.T, b @ q.T), theta, atol=1e-9)


def test_angle_error_stats_hand_computed() -> None:
    est = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    truth = np.array([[2.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0]])
    s = angle_error_stats(est, truth)
    # angles 0, 90, 45
    assert s.n == 3
    assert s.mean_deg == pytest.approx(45.0)
    assert s.median_deg == pytest.approx(45.0)
    assert s.rmse_deg == pytest.approx(math.sqrt((0 + 90**2 + 45**2) / 3))
    assert s.max_deg == pytest.approx(90.0)
    assert s.axis_is_signed
    d = s.to_dict()
    assert json.loads(json.dumps(d)) == d
    assert set(d) == {"n", "mean_deg", "median_deg", "rmse_deg", "max_deg", "axis_is_signed"}


def test_angle_error_stats_unsigned_and_empty() -> None:
    est = np.array([[1.0, 0.0, 0.0]])
    truth = np.array([[-1.0, 0.1, 0.0]])
    assert angle_error_stats(est, truth).mean_deg > 170.0
    assert angle_error_stats(est, truth, axis_is_signed=False).mean_deg < 10.0
    with pytest.raises(InputError, match="estimated"):
        angle_error_stats(np.zeros((0, 3)), np.zeros((0, 3)))
