"""Least-squares sphere fit to surface points.

The algebraic (Kåsa) fit solves the linear system obtained from
``‖p − c‖² = r²``  ⇔  ``2 pᵀc + (r² − ‖c‖²) = ‖p‖²`` for ``c`` and ``k = r² − ‖c‖²`` in one
least-squares step, then refines ``(c, r)`` by a few Gauss–Newton iterations on the geometric
residual ``‖p − c‖ − r`` (which the algebraic fit only approximates when the points cover a small
cap of the sphere, as on a fruit seen from one side).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pomona.errors import InputError, describe_array


@dataclass(frozen=True, slots=True)
class SphereFit:
    """Result of :func:`fit_sphere`.

    Attributes:
        center_m: (3,) sphere centre.
        radius_m: sphere radius.
        rms_residual_m: RMS of ``‖p − c‖ − r`` over the points used.
        n_points: number of points used.
    """

    center_m: NDArray[np.float64]
    radius_m: float
    rms_residual_m: float
    n_points: int


def _finite_points(points_m: ArrayLike) -> NDArray[np.float64]:
    """The finite rows of an (N, 3) array; at least 4 of them, else an InputError."""
    pts = np.asarray(points_m, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise InputError("points_m", "array of shape (N, 3)", describe_array(pts))
    pts = pts[np.isfinite(pts).all(axis=1)]
    if pts.shape[0] < 4:
        raise InputError("points_m", "at least 4 finite points", f"{pts.shape[0]} points")
    return pts


def fit_sphere(points_m: ArrayLike, *, iterations: int = 10) -> SphereFit:
    """Fit a sphere to (N, 3) points (N >= 4, not coplanar); NaN rows are ignored.

    Args:
        points_m: (N, 3) surface points in metres.
        iterations: Gauss–Newton refinements of the geometric residual after the algebraic fit.
    """
    pts = _finite_points(points_m)
    origin = pts.mean(axis=0)
    q = pts - origin  # centring keeps the normal equations well conditioned
    A = np.c_[2.0 * q, np.ones(len(q))]
    b = (q * q).sum(axis=1)
    solution, *_ = np.linalg.lstsq(A, b, rcond=None)
    center = solution[:3]
    radius = float(np.sqrt(max(solution[3] + center @ center, 0.0)))
    if not np.isfinite(radius) or radius == 0.0:
        raise InputError("points_m", "points spread over a curved surface", "degenerate points")
    for _ in range(iterations):
        diff = q - center
        dist = np.linalg.norm(diff, axis=1)
        dist = np.where(dist > 0, dist, 1e-12)
        residual = dist - radius
        J = np.c_[-diff / dist[:, None], -np.ones(len(q))]
        step, *_ = np.linalg.lstsq(J, -residual, rcond=None)
        center = center + step[:3]
        radius = radius + float(step[3])
        if np.abs(step).max() < 1e-10:
            break
    residual = np.linalg.norm(q - center, axis=1) - radius
    return SphereFit(
        center_m=center + origin,
        radius_m=abs(radius),
        rms_residual_m=float(np.sqrt(np.mean(residual**2))),
        n_points=int(pts.shape[0]),
    )


def fit_sphere_robust(
    points_m: ArrayLike,
    *,
    radius_range_m: tuple[float, float] = (0.01, 0.12),
    inlier_tol_m: float = 0.003,
    hypotheses: int = 100,
    seed: int = 0,
) -> SphereFit:
    """Sphere fit robust to outliers: RANSAC over minimal 4-point spheres, then the least-squares
    fit of :func:`fit_sphere` on the inliers of the best hypothesis.

    Mixed pixels at a fruit's silhouette (depth between fruit and background), flying pixels and
    leaf points inside a mask are the outliers this removes; the radius range (default 10–120 mm,
    i.e. fruit of 20–240 mm diameter) rejects spheres that explain such points instead.

    Args:
        points_m: (N, 3) surface points; NaN rows are ignored.
        radius_range_m: plausible radii; hypotheses outside are discarded.
        inlier_tol_m: a point is an inlier when ``|‖p − c‖ − r|`` is below this.
        hypotheses: number of random 4-point samples (seeded: the result is deterministic).
        seed: seed of the sampler.
    """
    pts = _finite_points(points_m)
    origin = pts.mean(axis=0)
    q = pts - origin
    rng = np.random.default_rng(seed)
    idx = np.stack([rng.choice(len(q), 4, replace=False) for _ in range(hypotheses)])
    sample = q[idx]  # (H, 4, 3)
    A = np.concatenate([2.0 * sample, np.ones((hypotheses, 4, 1))], axis=2)
    b = (sample * sample).sum(axis=2)
    ok = np.abs(np.linalg.det(A)) > 1e-18
    solution = np.zeros((hypotheses, 4))
    solution[ok] = np.linalg.solve(A[ok], b[ok][..., None])[..., 0]
    centers = solution[:, :3]
    r2 = solution[:, 3] + (centers * centers).sum(axis=1)
    radius = np.sqrt(np.where(ok & (r2 > 0), r2, 0.0))
    lo, hi = radius_range_m
    valid = ok & (radius >= lo) & (radius <= hi)
    if not valid.any():
        return fit_sphere(pts)
    # score the hypotheses on at most 400 points (the best one is then refit on all inliers)
    probe = q if len(q) <= 400 else q[rng.choice(len(q), 400, replace=False)]
    dist = np.linalg.norm(probe[None, :, :] - centers[valid][:, None, :], axis=2)
    votes = (np.abs(dist - radius[valid][:, None]) < inlier_tol_m).sum(axis=1)
    best = int(np.argmax(votes))
    center, r = centers[valid][best], radius[valid][best]
    keep = np.abs(np.linalg.norm(q - center, axis=1) - r) < inlier_tol_m
    if int(keep.sum()) < 4:
        return fit_sphere(pts)
    fit = fit_sphere(pts[keep])
    # one more pass with the refined sphere, so inliers are judged against the least-squares fit
    residual = np.abs(np.linalg.norm(pts - fit.center_m, axis=1) - fit.radius_m)
    keep = residual < inlier_tol_m
    return fit_sphere(pts[keep]) if int(keep.sum()) >= 4 else fit
