"""003's pieces: the moment ellipse and its poles, the σ filter, pole snapping."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from pomona import InputError
from pomona.measure import moment_ellipse, sigma_filter


@pytest.mark.parametrize("angle_deg", [0.0, 30.0, 90.0, -45.0])
def test_moment_ellipse_of_a_drawn_ellipse(angle_deg: float) -> None:
    img = np.zeros((300, 400), np.uint8)
    cv2.ellipse(img, (200, 150), (80, 40), angle_deg, 0, 360, 1, -1)
    e = moment_ellipse(img.astype(bool))
    assert e.center_uv_px == pytest.approx([200, 150], abs=0.2)
    assert e.semi_major_px == pytest.approx(80, abs=1.0)
    assert e.semi_minor_px == pytest.approx(40, abs=1.0)
    # OpenCV's angle is clockwise on screen from +u, as pomona's (v down)
    diff = (math.degrees(e.angle_rad) - angle_deg + 90) % 180 - 90
    assert abs(diff) < 0.5
    poles = e.poles_uv_px
    a = math.radians(angle_deg)
    expect = np.array([200 + 80 * math.cos(a), 150 + 80 * math.sin(a)])
    assert min(np.linalg.norm(poles[0] - expect), np.linalg.norm(poles[1] - expect)) < 1.5
    assert np.linalg.norm(poles[2] - poles[3]) == pytest.approx(80, abs=2.0)


def test_moment_ellipse_refuses_empty() -> None:
    with pytest.raises(InputError, match="empty"):
        moment_ellipse(np.zeros((5, 5), bool))


def test_sigma_filter_drops_outliers_and_invalid() -> None:
    rng = np.random.default_rng(0)
    z = 1.0 + rng.normal(0, 0.002, 500)
    z[:20] = 2.5  # background seen through the mask edge
    z[20:30] = 0.6  # a leaf in front
    z[30:40] = np.nan
    keep = sigma_filter(z, n_sigma=1.0)
    assert not keep[:40].any()
    assert keep[40:].mean() > 0.95  # σ is inflated by the outliers, so most fruit points stay
    assert sigma_filter(np.full(5, 1.0)).all()
    with pytest.raises(InputError):
        sigma_filter(z, n_sigma=0)
