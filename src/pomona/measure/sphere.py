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


def fit_sphere(points_m: ArrayLike, *, iterations: int = 10) -> SphereFit:
    """Fit a sphere to (N, 3) points (N >= 4, not coplanar); NaN rows are ignored.

    Args:
        points_m: (N, 3) surface points in metres.
        iterations: Gauss–Newton refinements of the geometric residual after the algebraic fit.
    """
    pts = np.asarray(points_m, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise InputError("points_m", "array of shape (N, 3)", describe_array(pts))
    pts = pts[np.isfinite(pts).all(axis=1)]
    if pts.shape[0] < 4:
        raise InputError("points_m", "at least 4 finite points", f"{pts.shape[0]} points")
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
