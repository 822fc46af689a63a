"""Constructed depth images: analytic spheres and planes seen by an F200-like pinhole camera."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from pomona.core import CameraIntrinsics

F200 = CameraIntrinsics(fx=432.4, fy=432.4, cx=319.5, cy=239.5, width=640, height=480)


def rays(intr: CameraIntrinsics = F200) -> NDArray[np.float64]:
    u = (np.arange(intr.width) - intr.cx) / intr.fx
    v = (np.arange(intr.height) - intr.cy) / intr.fy
    d = np.stack(np.broadcast_arrays(u[None, :], v[:, None], np.ones((1, 1))), axis=-1)
    return d.astype(np.float64)  # (H, W, 3) with z = 1: depth along d is z itself


def sphere_z(
    centre_m: tuple[float, float, float], radius_m: float, intr: CameraIntrinsics = F200
) -> NDArray[np.float64]:
    """z of the first hit of each pixel's ray with a sphere (NaN where it misses)."""
    d = rays(intr)
    c = np.asarray(centre_m)
    a = np.einsum("hwk,hwk->hw", d, d)
    b = -2 * np.einsum("hwk,k->hw", d, c)
    cc = float(c @ c) - radius_m**2
    disc = b * b - 4 * a * cc
    with np.errstate(invalid="ignore"):
        t = (-b - np.sqrt(disc)) / (2 * a)
    return np.where(disc >= 0, t, np.nan)


def plane_z(
    point_m: tuple[float, float, float],
    normal: tuple[float, float, float],
    half_size_m: tuple[float, float],
    intr: CameraIntrinsics = F200,
) -> NDArray[np.float64]:
    """z of a rectangular planar patch (a flat leaf) centred at ``point_m``."""
    d = rays(intr)
    n = np.asarray(normal, dtype=np.float64)
    n /= np.linalg.norm(n)
    p0 = np.asarray(point_m)
    t = (p0 @ n) / np.einsum("hwk,k->hw", d, n)
    hit = d * t[..., None] - p0
    e1 = np.cross(n, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    inside = (np.abs(hit @ e1) <= half_size_m[0]) & (np.abs(hit @ e2) <= half_size_m[1])
    return np.where(inside & (t > 0), t, np.nan)


def compose(*layers: NDArray[np.float64]) -> NDArray[np.float32]:
    """Nearest surface of several depth layers, float32 metres with NaN invalid."""
    stack = np.stack(layers)
    z = np.where(np.isfinite(stack), stack, np.inf).min(axis=0)
    return np.where(np.isfinite(z), z, np.nan).astype(np.float32)
