"""Cameras and helpers shared by the camera-geometry tests."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from numpy.typing import NDArray

from pomona.core.camera import CameraIntrinsics

_K = {"fx": 610.5, "fy": 612.25, "cx": 318.7, "cy": 242.1, "width": 640, "height": 480}

CAMERAS: dict[str, CameraIntrinsics] = {
    "pinhole": CameraIntrinsics(**_K),
    "opencv4": CameraIntrinsics(**_K, distortion_model="opencv",
                                distortion_coeffs=(-0.12, 0.05, 0.0008, -0.0005)),
    "opencv5": CameraIntrinsics(**_K, distortion_model="opencv",
                                distortion_coeffs=(-0.28, 0.08, 0.0008, -0.0005, -0.01)),
    "opencv8": CameraIntrinsics(
        **_K, distortion_model="opencv",
        distortion_coeffs=(0.35, -0.12, 0.0006, -0.0004, 0.01, 0.62, -0.08, 0.03),
    ),
    "opencv14": CameraIntrinsics(
        **_K, distortion_model="opencv",
        distortion_coeffs=(-0.2, 0.05, 0.0006, -0.0004, 0.0, 0.0, 0.0, 0.0,
                           0.001, -0.0005, 0.0008, 0.0002, 0.01, -0.008),
    ),
    "fisheye": CameraIntrinsics(
        fx=285.3, fy=285.9, cx=322.4, cy=238.6, width=640, height=480,
        distortion_model="fisheye", distortion_coeffs=(-0.005, 0.04, -0.04, 0.008),
    ),
}  # fmt: skip
DISTORTED = [name for name, cam in CAMERAS.items() if cam.has_distortion]


@pytest.fixture(params=sorted(CAMERAS))
def camera(request: pytest.FixtureRequest) -> CameraIntrinsics:
    """Every test camera: ideal pinhole, each OpenCV coefficient count, and fisheye."""
    return CAMERAS[request.param]


@pytest.fixture(params=DISTORTED)
def distorted_camera(request: pytest.FixtureRequest) -> CameraIntrinsics:
    return CAMERAS[request.param]


@pytest.fixture
def cameras() -> dict[str, CameraIntrinsics]:
    """The test cameras by name."""
    return dict(CAMERAS)


def _random_pixels(
    intrinsics: CameraIntrinsics, n: int, seed: int, margin_px: float = 0.0
) -> NDArray[np.float64]:
    """(n, 2) uniformly random sub-pixel positions inside the image (pixel-centre convention:
    the image spans −0.5 … width − 0.5)."""
    rng = np.random.default_rng(seed)
    lo = -0.5 + margin_px
    u = rng.uniform(lo, intrinsics.width - 0.5 - margin_px, n)
    v = rng.uniform(lo, intrinsics.height - 0.5 - margin_px, n)
    return np.stack([u, v], axis=1)


@pytest.fixture
def random_pixels() -> Callable[..., NDArray[np.float64]]:
    """``random_pixels(intrinsics, n, seed, margin_px=0.0)`` → (n, 2) pixels in the image."""
    return _random_pixels
