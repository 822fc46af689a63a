"""Analytic RGB-D scenes for the sizing tests: spheres (and a flat occluder) ray-cast exactly."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from pomona.core import CameraIntrinsics, Detections, RGBDFrame

INTR = CameraIntrinsics(fx=600.0, fy=600.0, cx=319.5, cy=239.5, width=640, height=480)


def sphere_frame(
    centers: list[tuple[float, float, float]],
    radii: list[float],
    *,
    intrinsics: CameraIntrinsics = INTR,
    background_m: float = 3.0,
    noise_m: float = 0.0,
    occluder: tuple[float, float, float, float, float] | None = None,
    seed: int = 0,
) -> tuple[RGBDFrame, Detections]:
    """Depth of spheres in front of a wall at ``background_m``; masks = visible sphere pixels.

    ``occluder = (u0, v0, u1, v1, z)``: a flat patch at depth ``z`` over that pixel rectangle."""
    h, w = intrinsics.height, intrinsics.width
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    d = np.stack([(u - intrinsics.cx) / intrinsics.fx, (v - intrinsics.cy) / intrinsics.fy,
                  np.ones_like(u)], -1)  # fmt: skip
    depth = np.full((h, w), background_m)
    owner = np.full((h, w), -1)
    for k, (c, r) in enumerate(zip(centers, radii, strict=True)):
        c = np.asarray(c)
        # ray p = t·d (z = t): |t·d − c|² = r² → a t² − 2 b t + (|c|² − r²) = 0
        a = (d * d).sum(-1)
        b = d @ c
        disc = b * b - a * (c @ c - r * r)
        t = (b - np.sqrt(np.maximum(disc, 0))) / a
        hit = (disc > 0) & (t < depth)
        depth[hit] = t[hit]
        owner[hit] = k
    if occluder is not None:
        u0, v0, u1, v1, z = occluder
        sel = (u >= u0) & (u <= u1) & (v >= v0) & (v <= v1) & (z < depth)
        depth[sel] = z
        owner[sel] = -1
    if noise_m:
        depth = depth + np.random.default_rng(seed).normal(0, noise_m, depth.shape)
    masks = np.stack([owner == k for k in range(len(centers))])
    frame = RGBDFrame(None, depth.astype(np.float32), intrinsics, frame_id="spheres")
    dets = Detections.from_masks(
        masks, data={"label": np.array([f"S{k}" for k in range(len(centers))])}
    )
    return frame, dets


@pytest.fixture
def spheres() -> Callable[..., tuple[RGBDFrame, Detections]]:
    """:func:`sphere_frame` (import-free access from the test modules)."""
    return sphere_frame
