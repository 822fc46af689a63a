"""Fruit centre from a stereo match by a sphere model of the fruit (not in 002).

002 triangulates the *feature point*, the centre of the matching label, at the disparity where
eq. 1 peaks. That disparity belongs to no single 3D point: the template holds the fruit's
silhouette (whose disparity is the centre's) and its textured front surface (up to a radius
nearer, so a larger disparity), and, for an occluded fruit, the leaf in front of it. Measured on
the synthetic 002 scenes (docs/stereo.md) the peak lies 0–1 px above the centre's disparity for
unoccluded fruit and 6–8 px above it (about a radius nearer) for occluded ones, so no constant
"surface → centre" offset fits both.

This module matches a *sphere* instead of a plane: a fruit of image radius ``R`` px centred on
pixel ``(u_c, v_c)`` at centre disparity ``d_c`` has, at pixel ``p`` of its visible disc
(``ρ = ‖p − c‖``, orthographic within the fruit), the surface depth ``Z_c − r·s_p`` with
``s_p = sqrt(1 − ρ²/R²)`` and ``r = R·Z_c/f``; with ``Z = f·B/d`` (002 eq. 2) its disparity is

    d_p = d_c · g_p,      g_p = 1 / (1 − R·s_p / f)

— a per-pixel gain that does not depend on ``d_c``. :func:`sphere_ncc_scores` scores candidate
centre disparities by the zero-mean NCC (eq. 1's form) of the fruit's own mask pixels with the
right image sampled at ``u_p − d_c·g_p`` (linear interpolation along the row: the pair is
rectified, so ``v`` does not change), and :func:`sphere_refine` takes the best one. The centre
pixel and ``R`` come from the minimum enclosing circle of the mask (:func:`fruit_circle_px`),
which for a fruit occluded up to half its disc is still the fruit's circle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from pomona.errors import InputError, describe_array
from pomona.stereo.ncc import parabola_offset

__all__ = [
    "SphereFit",
    "fruit_circle_px",
    "sphere_disparity_gain",
    "sphere_ncc_scores",
    "sphere_refine",
]

DEPTH_RATIOS: tuple[float, ...] = (0.8,)
"""Spheroid depth ratios κ tried by :func:`sphere_refine` by default. A fruit's depth semi-axis
is rarely its image radius: citrus and pomegranate are oblate (polar/equatorial ≈ 0.75–0.8).
Measured on the synthetic 002 scenes (193 targets, docs/stereo.md): κ = 0.8 alone gave a mean
|z error| of 11.7 / 7.9 mm (≤ 1 m / > 1 m), κ = 1 14.3 / 8.8 mm, the grid 0.6…1.0 (best NCC
wins) 13.2 / 8.3 mm — NCC does not separate κ from d_c well, so one prior is used."""

MAX_SAMPLES = 2000
"""Mask pixels scored per fruit at most (a regular sub-grid of a larger mask)."""


def fruit_circle_px(mask: NDArray[np.bool_]) -> tuple[float, float, float]:
    """``(u_c, v_c, R)`` in pixels of the minimum enclosing circle of a mask's pixels (pixel
    centres, so ``R`` is grown by half a pixel to reach the pixel edges).

    Raises:
        InputError: an empty or non-2-D mask.
    """
    m = np.asarray(mask, dtype=bool)
    if m.ndim != 2 or not m.any():
        raise InputError("mask", "a non-empty (H, W) boolean mask", describe_array(m))
    contours, _ = cv2.findContours(m.view(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    pts = np.concatenate([c.reshape(-1, 2) for c in contours], axis=0).astype(np.float32)
    (u, v), r = cv2.minEnclosingCircle(pts)
    return float(u), float(v), float(r) + 0.5


def sphere_disparity_gain(
    u_px: NDArray[np.float64],
    v_px: NDArray[np.float64],
    circle_px: tuple[float, float, float],
    focal_px: float,
    *,
    depth_ratio: float = 1.0,
) -> NDArray[np.float64]:
    """``g_p`` of the module docstring: a sphere's disparity at pixel ``p`` over its centre's;
    ``depth_ratio`` κ scales the depth semi-axis (a spheroid ``κ·r`` deep: ``R·s_p`` becomes
    ``κ·R·s_p``).

    Pixels outside the circle get 1 (the silhouette's disparity)."""
    uc, vc, radius = circle_px
    if not (radius > 0 and focal_px > radius):
        raise InputError("circle_px/focal_px", "0 < R < focal length", f"R={radius}, f={focal_px}")
    rho2 = ((u_px - uc) ** 2 + (v_px - vc) ** 2) / (radius * radius)
    s = np.sqrt(np.clip(1.0 - rho2, 0.0, 1.0))
    out: NDArray[np.float64] = 1.0 / (1.0 - (depth_ratio * radius / focal_px) * s)
    return out


def sphere_ncc_scores(
    left: NDArray[np.uint8],
    right: NDArray[np.uint8],
    u_px: NDArray[np.int64],
    v_px: NDArray[np.int64],
    gain: NDArray[np.float64],
    d_centre_px: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Zero-mean NCC of the left pixels ``(u_p, v_p)`` with the right image at
    ``(u_p − d·g_p, v_p)`` for every candidate centre disparity ``d`` (linear interpolation
    along the row; a sample outside the image makes that candidate score −1).

    Returns:
        (K,) scores in [−1, 1] (−1 where flat or outside).
    """
    t = left[v_px, u_px].astype(np.float32)
    t = t - t.mean()
    tn = float(np.sqrt(np.dot(t, t)))
    k = d_centre_px.size
    if tn <= 0 or t.size < 3:
        return np.full(k, -1.0)
    w = right.shape[1]
    x = u_px[None, :].astype(np.float32) - (
        d_centre_px[:, None].astype(np.float32) * gain[None, :].astype(np.float32)
    )
    inside = (x >= 0) & (x <= w - 1)
    x0 = np.clip(np.floor(x).astype(np.int64), 0, w - 2)
    a = np.clip(x - x0, 0.0, 1.0)
    flat = right.reshape(-1)
    idx = v_px[None, :] * w + x0  # (K, n) flat indices: no copy of the rows
    lo = flat[idx].astype(np.float32)
    s = lo + a * (flat[idx + 1].astype(np.float32) - lo)
    s -= s.mean(axis=1, keepdims=True)
    sn = np.sqrt(np.einsum("kn,kn->k", s, s))
    with np.errstate(invalid="ignore", divide="ignore"):
        scores = (s @ t).astype(np.float64) / (sn.astype(np.float64) * tn)
    scores[~inside.all(axis=1) | ~(sn > 0) | ~np.isfinite(scores)] = -1.0
    out: NDArray[np.float64] = np.clip(scores, -1.0, 1.0)
    return out


@dataclass(frozen=True, slots=True)
class SphereFit:
    """The sphere model's match of one fruit.

    Attributes:
        d_centre_px: disparity of the fruit centre (NaN when it could not be fitted).
        score: NCC at the best candidate.
        u_px, v_px, radius_px: the fruit circle in the left image.
    """

    d_centre_px: float
    score: float
    u_px: float
    v_px: float
    radius_px: float


def sphere_refine(
    left: NDArray[np.uint8],
    right: NDArray[np.uint8],
    mask: NDArray[np.bool_],
    origin_uv: tuple[int, int],
    d0_px: float,
    *,
    focal_px: float,
    margin_px: int = 3,
    max_samples: int = MAX_SAMPLES,
    depth_ratios: tuple[float, ...] = DEPTH_RATIOS,
) -> SphereFit:
    """The fruit-centre disparity by the sphere model, searched around a plain match ``d0_px``.

    The plain match lies between the centre's disparity and the front surface's
    (``d_c ≤ d0 ≤ d_c/(1 − R/f)``), so the candidates are the integers from
    ``d0·(1 − R/f) − margin`` to ``d0 + margin``, the best refined by a parabola.

    Args:
        left, right: (H, W) uint8 grey images of the rectified pair.
        mask: (h, w) bool fruit pixels of a window of the left image whose top-left pixel is
            ``origin_uv = (u0, v0)``.
        d0_px: a plain match of the fruit (eq. 1 peak).
        focal_px: the rectified focal length.
        margin_px: candidates beyond the bracket above, on both sides.
        max_samples: mask pixels scored at most (a regular sub-grid beyond that).
        depth_ratios: the spheroid depth ratios κ tried (:func:`sphere_disparity_gain`); the
            best (κ, d_c) pair by NCC wins.
    """
    m = np.asarray(mask, dtype=bool)
    nan = SphereFit(float("nan"), -1.0, float("nan"), float("nan"), float("nan"))
    if m.ndim != 2 or int(m.sum()) < 16 or not math.isfinite(d0_px):
        return nan
    uc, vc, radius = fruit_circle_px(m)
    u0, v0 = origin_uv
    uc, vc = uc + u0, vc + v0
    if not radius < 0.5 * focal_px:
        return nan
    n = int(m.sum())
    step = max(1, math.ceil(math.sqrt(n / max(1, max_samples))))
    grid = np.zeros_like(m)
    grid[::step, ::step] = True
    vv, uu = np.nonzero(m & grid)
    u_px = uu.astype(np.int64) + u0
    v_px = vv.astype(np.int64) + v0
    lo = math.floor(d0_px * (1.0 - radius / focal_px)) - margin_px
    hi = math.ceil(d0_px) + margin_px
    cands = np.arange(max(0, lo), hi + 1, dtype=np.float64)
    if cands.size < 3 or not depth_ratios:
        return nan
    uf, vf = u_px.astype(np.float64), v_px.astype(np.float64)
    best: tuple[float, NDArray[np.float64]] | None = None
    for kappa in depth_ratios:
        gain = sphere_disparity_gain(uf, vf, (uc, vc, radius), focal_px, depth_ratio=kappa)
        sc = sphere_ncc_scores(left, right, u_px, v_px, gain, cands)
        if best is None or float(sc.max()) > best[0]:
            best = (float(sc.max()), sc)
    assert best is not None
    scores = best[1]
    k = int(np.argmax(scores))
    if scores[k] <= -1.0:
        return nan
    d = float(cands[k])
    if 0 < k < cands.size - 1:
        d += parabola_offset(float(scores[k - 1]), float(scores[k]), float(scores[k + 1]))
    return SphereFit(d, float(scores[k]), uc, vc, radius)
