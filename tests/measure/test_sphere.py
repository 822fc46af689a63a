"""Sphere fit on sampled caps of known spheres."""

from __future__ import annotations

import numpy as np
import pytest

from pomona import InputError
from pomona.measure import fit_sphere, fit_sphere_robust


def _cap(
    center: np.ndarray, radius: float, n: int, half_angle_deg: float, rng: np.random.Generator
) -> np.ndarray:
    """Points on the camera-facing cap of a sphere (the part a camera at the origin sees)."""
    towards_camera = -center / np.linalg.norm(center)
    cos_max = np.cos(np.radians(half_angle_deg))
    cos_t = rng.uniform(cos_max, 1.0, n)
    phi = rng.uniform(0, 2 * np.pi, n)
    sin_t = np.sqrt(1 - cos_t**2)
    a = np.cross(towards_camera, [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(towards_camera, a)
    dirs = cos_t[:, None] * towards_camera + sin_t[:, None] * (
        np.cos(phi)[:, None] * a + np.sin(phi)[:, None] * b
    )
    return center + radius * dirs


@pytest.mark.parametrize("half_angle", [90.0, 60.0, 35.0])
def test_exact_cap_recovers_the_sphere(half_angle: float) -> None:
    rng = np.random.default_rng(0)
    center = np.array([0.1, -0.05, 1.2])
    fit = fit_sphere(_cap(center, 0.04, 500, half_angle, rng))
    np.testing.assert_allclose(fit.center_m, center, atol=1e-9)
    assert fit.radius_m == pytest.approx(0.04, abs=1e-9)
    assert fit.rms_residual_m < 1e-9
    assert fit.n_points == 500


def test_noisy_cap_stays_close() -> None:
    rng = np.random.default_rng(1)
    center = np.array([0.0, 0.0, 0.8])
    pts = _cap(center, 0.035, 2000, 70.0, rng) + rng.normal(0, 0.001, (2000, 3))
    fit = fit_sphere(pts)
    assert np.linalg.norm(fit.center_m - center) < 0.003
    assert fit.radius_m == pytest.approx(0.035, abs=0.003)


def test_nan_rows_are_ignored_and_bad_input_refused() -> None:
    rng = np.random.default_rng(2)
    pts = _cap(np.array([0.0, 0.0, 1.0]), 0.05, 50, 80.0, rng)
    pts[::5] = np.nan
    assert fit_sphere(pts).n_points == 40
    with pytest.raises(InputError, match="at least 4"):
        fit_sphere(pts[:3])
    with pytest.raises(InputError, match=r"\(N, 3\)"):
        fit_sphere(np.zeros((10, 2)))


def test_robust_fit_ignores_mixed_pixels() -> None:
    rng = np.random.default_rng(3)
    center = np.array([0.05, 0.0, 1.0])
    pts = _cap(center, 0.04, 800, 70.0, rng) + rng.normal(0, 0.0005, (800, 3))
    # 10 % of the points pushed 5-30 cm back along their rays (mixed silhouette pixels)
    bad = rng.choice(800, 80, replace=False)
    pts[bad] += (pts[bad] / np.linalg.norm(pts[bad], axis=1, keepdims=True)) * rng.uniform(
        0.05, 0.3, (80, 1)
    )
    plain = fit_sphere(pts)
    robust = fit_sphere_robust(pts)
    assert np.linalg.norm(robust.center_m - center) < 0.002
    assert robust.radius_m == pytest.approx(0.04, abs=0.002)
    assert np.linalg.norm(plain.center_m - center) > 3 * np.linalg.norm(robust.center_m - center)
    assert robust.n_points < 800
