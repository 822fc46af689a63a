"""Arc-based tests for partial intersection curves (beyond 000; the ``"arc"`` curve test).

000 eq. 6 classifies a curve domain by the eccentricity of its second moments, which accepts a
curve only when at least about half of the intersection circle is visible (E0 = 0.90 is a half
circle's eccentricity). Under serious occlusion the visible part of a fruit is a sliver and its
depth-sphere curves are arcs of about 100–150° (median 123° on the synthetic serious-occlusion
scenes): eq. 6 rejects them although they are, to the pixel, arcs of the circle in which the
sphere cuts the fruit (000 §3.1, Fig. 5). The improved variant therefore tests the geometry the
paper's theory predicts directly:

1. :func:`arc_features` fits a circle to every connected domain of a curve (algebraic Kåsa fit,
   then one refit on the inliers within ``inlier_px`` of the first circle, so that a short tail
   of a fruit's arc running on into an adhering leaf is dropped; a tail as long as the arc
   still pulls the first fit too far for one refit to recover), and measures the RMS radial
   residual, the angular span covered by the inliers (360° minus the largest angular gap) and
   the circle's radius.
2. :func:`arc_passes`: a domain is a fruit candidate if the inliers are many enough, lie on the
   circle (RMS ≤ ``max_rms_px``), cover ``min_span_deg`` of it, and the circle is no larger than a
   fruit can cut: its radius in millimetres R_C' = r_px·R_C/f must not exceed the largest fruit
   radius (eq. 3: R_C' ≤ R). A plane leaf cuts straight lines (radius → ∞), which fail.
3. :func:`fit_fruit_sphere` then checks the 3D surface around the arcs: a sphere fitted (with
   trimming) to the aggregate's points around the arcs must have a fruit's radius, relative to the
   variety's Table 2 radius, and fit to ``DepthSphereParams.max_sphere_rms_mm``.
5. A depth-support check (the same function with ``count_invalid``): the sphere's silhouette must
   mostly return depth.
4. :func:`see_through_fraction` is the occluder-aware test: a fruit is opaque, so inside the
   fitted sphere's silhouette nothing may be seen *behind* its surface (occluding leaves in front
   of it are allowed). Curved leaves pass steps 1–3 surprisingly often (their iso-depth lines are
   arcs and a band of them lies on some sphere), but the rest of the leaf or the backdrop is then
   seen "through" the would-be fruit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pomona.core.camera import CameraIntrinsics

__all__ = [
    "ArcFeatures",
    "ArcTest",
    "SphereFit",
    "arc_features",
    "arc_passes",
    "fit_fruit_sphere",
    "see_through_fraction",
    "silhouette_fractions",
]

F64 = NDArray[np.float64]
B = NDArray[np.bool_]


@dataclass(frozen=True, slots=True)
class ArcTest:
    """Thresholds of the arc test (all assumed, none in 000).

    Args:
        min_span_deg: angular span of the circle the inlier pixels cover.
        max_rms_px: RMS radial residual of the inliers, pixels.
        min_px: fewest inlier pixels.
        min_radius_px: smallest circle radius (shorter arcs are pixel noise).
        inlier_px: inlier band around the first circle fit, pixels.
        min_density: inlier pixels per pixel of arc length (span × radius), so that a few pixels
            strewn along a large circle are no arc.
    """

    min_span_deg: float = 80.0
    max_rms_px: float = 1.2
    min_px: int = 15
    min_radius_px: float = 5.0
    inlier_px: float = 2.0
    min_density: float = 0.6


@dataclass(frozen=True, slots=True)
class ArcFeatures:
    """Per-domain arc features (arrays over the domain labels 0..n−1; label 0 unused)."""

    center_u: F64
    center_v: F64
    radius_px: F64
    rms_px: F64
    span_deg: F64
    n_inliers: F64
    inlier: B
    """Per pixel: inlier of its domain's circle."""


def _kasa(lab: NDArray[np.intp], x: F64, y: F64, w: F64 | None, n: int) -> tuple[F64, F64, F64]:
    """Weighted algebraic circle fits of every label at once: centre (u, v) and radius
    (``w=None``: unit weights, the same result without the products by 1)."""
    if w is None:
        sw: F64 = np.bincount(lab, None, n).astype(np.float64)
        safe = np.maximum(sw, 1e-12)
        mx = np.bincount(lab, x, n) / safe
        my = np.bincount(lab, y, n) / safe
        xc, yc = x - mx[lab], y - my[lab]
        z = xc * xc + yc * yc
        sxx = np.bincount(lab, xc * xc, n)
        syy = np.bincount(lab, yc * yc, n)
        sxy = np.bincount(lab, xc * yc, n)
        sxz = np.bincount(lab, xc * z, n)
        syz = np.bincount(lab, yc * z, n)
    else:
        sw = np.asarray(np.bincount(lab, w, n), dtype=np.float64)
        safe = np.maximum(sw, 1e-12)
        mx = np.bincount(lab, w * x, n) / safe
        my = np.bincount(lab, w * y, n) / safe
        xc, yc = x - mx[lab], y - my[lab]
        z = xc * xc + yc * yc
        sxx = np.bincount(lab, w * xc * xc, n)
        syy = np.bincount(lab, w * yc * yc, n)
        sxy = np.bincount(lab, w * xc * yc, n)
        sxz = np.bincount(lab, w * xc * z, n)
        syz = np.bincount(lab, w * yc * z, n)
    det = sxx * syy - sxy * sxy
    ok = np.abs(det) > 1e-9 * np.maximum(sxx * syy, 1e-12)
    dets = np.where(ok, det, 1.0)
    a = np.where(ok, (sxz * syy - syz * sxy) / dets, 0.0)
    b = np.where(ok, (syz * sxx - sxz * sxy) / dets, 0.0)
    c = (sxx + syy) / safe
    cu, cv = a / 2, b / 2
    r2 = c + cu * cu + cv * cv
    r = np.where(ok, np.sqrt(np.maximum(r2, 0.0)), np.inf)
    return cu + mx, cv + my, r


def arc_features(
    lab: NDArray[np.intp], fu: F64, fv: F64, n: int, *, inlier_px: float = 2.0
) -> ArcFeatures:
    """Circle fit, inliers, RMS residual and angular span of every domain (label) at once.

    Args:
        lab: (P,) domain label of each curve pixel (0..n−1).
        fu, fv: (P,) pixel coordinates.
        n: number of labels.
        inlier_px: inliers lie within this radial distance of the first fit.
    """
    cu, cv, r = _kasa(lab, fu, fv, None, n)
    res = np.hypot(fu - cu[lab], fv - cv[lab]) - r[lab]
    inl = np.abs(res) <= inlier_px
    w = inl.astype(np.float64)
    cu2, cv2, r2 = _kasa(lab, fu, fv, w, n)
    use = np.bincount(lab, w, n) >= 3
    cu = np.where(use, cu2, cu)
    cv = np.where(use, cv2, cv)
    r = np.where(use, r2, r)
    res = np.hypot(fu - cu[lab], fv - cv[lab]) - r[lab]
    inl = np.abs(res) <= inlier_px  # False where the fit degenerated (r = inf, res = −inf)
    w = inl.astype(np.float64)
    n_in = np.bincount(lab, w, n)
    res_in = np.where(inl, res, 0.0)
    rms = np.sqrt(np.bincount(lab, res_in * res_in, n) / np.maximum(n_in, 1))
    # span: 360° minus the largest angular gap between consecutive inliers around the centre
    span = np.zeros(n)
    sel = np.flatnonzero(inl)
    if sel.size:
        ls = lab[sel]
        ang = np.arctan2(fv[sel] - cv[ls], fu[sel] - cu[ls])
        order = np.lexsort((ang, ls))
        ls, ang = ls[order], ang[order]
        starts = np.flatnonzero(np.r_[True, ls[1:] != ls[:-1]])
        ends = np.r_[starts[1:], ls.size]
        gaps = np.diff(ang)
        gaps = np.r_[gaps, 0.0]
        gaps[ends - 1] = ang[starts] + 2 * math.pi - ang[ends - 1]  # wrap-around gap
        maxgap = np.maximum.reduceat(gaps, starts)
        span[ls[starts]] = np.degrees(2 * math.pi - maxgap)
    return ArcFeatures(cu, cv, r, rms, span, np.asarray(n_in, dtype=np.float64), inl)


def arc_passes(f: ArcFeatures, test: ArcTest, *, max_radius_px: float | F64) -> B:
    """The arc test (module docstring, step 2) for every domain."""
    arc_len = np.radians(f.span_deg) * np.where(np.isfinite(f.radius_px), f.radius_px, 0.0)
    out: B = (
        (f.n_inliers >= test.min_px)
        & np.isfinite(f.radius_px)
        & (f.radius_px >= test.min_radius_px)
        & (f.radius_px <= max_radius_px)
        & (f.rms_px <= test.max_rms_px)
        & (f.span_deg >= test.min_span_deg)
        & (f.n_inliers >= test.min_density * arc_len)
    )
    return out


@dataclass(frozen=True, slots=True)
class SphereFit:
    """A sphere fitted to the surface around a fruit's arcs: centre (m, camera frame), radius
    (m), RMS residual of the inliers (m) and the inliers (indices into the points given)."""

    center_m: F64
    radius_m: float
    rms_m: float
    inliers: NDArray[np.intp]


def _solve3(
    a00: float, a01: float, a02: float, a11: float, a12: float, a22: float, b: tuple[float, ...]
) -> tuple[float, float, float] | None:
    """The symmetric 3×3 system ``A x = b`` by Cramer's rule (None when singular)."""
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    det = a00 * c00 + a01 * c01 + a02 * c02
    if not abs(det) > 1e-300:
        return None
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    b0, b1, b2 = b
    return (
        (c00 * b0 + c01 * b1 + c02 * b2) / det,
        (c01 * b0 + c11 * b1 + c12 * b2) / det,
        (c02 * b0 + c12 * b1 + c22 * b2) / det,
    )


def _sphere_from_moments(s: list[float]) -> tuple[tuple[float, float, float], float] | None:
    """The algebraic (Kåsa) sphere of a band from its moments ``s`` (see :func:`_moment_columns`):
    least squares of ``[2q 1]·(c, k) = |q|²`` over the band, by its normal equations in the
    band's centred coordinates, where they decouple into ``4·Σq̃q̃ᵀ·c = 2·Σq̃|q̃|²`` and
    ``k = mean |q̃|²`` (q̃ = q − mean q). Returns (centre, radius), None when degenerate."""
    n = s[0]
    m0, m1, m2 = s[1] / n, s[2] / n, s[3] / n
    sb = s[4]
    mm = m0 * m0 + m1 * m1 + m2 * m2
    # Σ q̃q̃ᵀ = Σ qqᵀ − n m mᵀ;  Σ q̃|q̃|² = Σ q|q|² − m Σ|q|² − 2 (Σ qqᵀ m − n m |m|²)
    sq0 = s[5] * m0 + s[8] * m1 + s[9] * m2
    sq1 = s[8] * m0 + s[6] * m1 + s[10] * m2
    sq2 = s[9] * m0 + s[10] * m1 + s[7] * m2
    sol = _solve3(
        2.0 * (s[5] - n * m0 * m0),
        2.0 * (s[8] - n * m0 * m1),
        2.0 * (s[9] - n * m0 * m2),
        2.0 * (s[6] - n * m1 * m1),
        2.0 * (s[10] - n * m1 * m2),
        2.0 * (s[7] - n * m2 * m2),
        (
            s[11] - m0 * sb - 2.0 * (sq0 - n * m0 * mm),
            s[12] - m1 * sb - 2.0 * (sq1 - n * m1 * mm),
            s[13] - m2 * sb - 2.0 * (sq2 - n * m2 * mm),
        ),
    )
    if sol is None:
        return None
    k = sb / n - mm
    rad = math.sqrt(max(k + sol[0] ** 2 + sol[1] ** 2 + sol[2] ** 2, 0.0))
    return (sol[0] + m0, sol[1] + m1, sol[2] + m2), rad


def _moment_columns(q: F64, qq: F64) -> F64:
    """Per point ``[1, q, |q|², q0², q1², q2², q0q1, q0q2, q1q2, q|q|²]`` (column-major), so
    that the moments of a band are one product ``w @ f``."""
    f = np.empty((q.shape[0], 14), order="F")
    f[:, 0] = 1.0
    f[:, 1:4] = q
    f[:, 4] = qq
    np.multiply(q, q, out=f[:, 5:8])
    np.multiply(q[:, 0], q[:, 1], out=f[:, 8])
    np.multiply(q[:, 0], q[:, 2], out=f[:, 9])
    np.multiply(q[:, 1], q[:, 2], out=f[:, 10])
    np.multiply(q, qq[:, None], out=f[:, 11:14])
    return f


def fit_fruit_sphere(
    pts_m: F64,
    us: NDArray[np.int32],
    vs: NDArray[np.int32],
    *,
    circle_px: tuple[float, float, float],
    cut_z_m: float,
    expected_radius_m: float,
    intrinsics: CameraIntrinsics,
    iterations: int = 4,
    min_points: int = 20,
) -> SphereFit | None:
    """Fit a sphere to an aggregate's points around an arc (module docstring, step 3).

    The start is the sphere of the expected radius R through the arc's circle: the circle of
    radius ρ = r_px·z/f at the cut depth z lies √(R² − ρ²) in front of the centre (000 eq. 3,
    plane limit). The points of the current sphere's band are fitted (algebraic sphere) and the
    band re-selected, ``iterations`` times. The band: points inside the sphere's projected disc
    (radius ``1.15·R·f/(z_c − R) + 2`` px), in front of its centre and within max(3 mm, 0.12 R)
    of its surface.

    Every step is written as products with per-point columns computed once (the band tests as
    one ``(P, 7) @ (7, 2)`` product of ``|p − c|²`` and the pixel distance² to the projected
    centre, the fit as one ``w @ (P, 14)`` product of the band's moments and a 3×3 solve), in
    coordinates relative to the start: the same fit as testing the band and solving the least
    squares directly (to ~1e-13 m), at about half the cost on these few hundred points.

    Args:
        pts_m: (P, 3) the aggregate's points, camera frame.
        us, vs: their pixels.
        circle_px: the arc's circle (u, v, radius) in pixels.
        cut_z_m: z of the cut that gave the arc.
        expected_radius_m: the fruit radius R the start assumes.
        intrinsics: the depth camera.

    Returns:
        The fit, or None when fewer than ``min_points`` support it or the radius runs away
        (outside 0.3–3 R).
    """
    fx, fy, cx, cy = intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy
    cu, cv, r_px = circle_px
    rho = r_px * cut_z_m / fx
    rad = expected_radius_m
    z0 = cut_z_m + math.sqrt(max(rad * rad - rho * rho, (0.25 * rad) ** 2))
    start = ((cu - cx) / fx * z0, (cv - cy) / fy * z0, z0)
    # every band below lies in the disc of a sphere up to 3 R near the start: select the
    # aggregate's points there once (the fits then touch only them)
    reach_px = 3.0 * expected_radius_m * fx / max(cut_z_m - 2.0 * rad, 0.05) + r_px + 4
    near = np.flatnonzero((us - cu) ** 2 + (vs - cv) ** 2 <= reach_px * reach_px)
    n_pts = int(near.size)
    if n_pts < min_points:
        return None
    if n_pts < us.size:
        pts_m, us, vs = pts_m[near], us[near], vs[near]
    else:
        near = np.arange(us.size)
    # x = [q, |q|², u', v', |(u', v')|²]: q = p − start, (u', v') = pixel − arc centre
    x = np.empty((n_pts, 7), order="F")
    q = x[:, 0:3]
    np.subtract(pts_m, start, out=q)
    np.einsum("ij,ij->i", q, q, out=x[:, 3])
    np.subtract(us, cu, out=x[:, 4])
    np.subtract(vs, cv, out=x[:, 5])
    np.einsum("ij,ij->i", x[:, 4:6], x[:, 4:6], out=x[:, 6])
    f = _moment_columns(q, x[:, 3])
    qz = x[:, 2]
    wmat = np.zeros((7, 2))
    wmat[3, 0] = wmat[6, 1] = 1.0
    c = (0.0, 0.0, 0.0)  # centre − start
    for it in range(iterations + 1):
        cz = c[2] + start[2]
        zc = max(cz, 1e-3)
        pu = (c[0] + start[0]) / zc * fx + cx - cu
        pv = (c[1] + start[1]) / zc * fy + cy - cv
        disc = 1.15 * rad * fx / max(zc - rad, 0.05) + 2
        tol = max(0.003, 0.12 * rad)
        hi2 = (rad + tol) ** 2
        lo2 = max(rad - tol, 0.0) ** 2
        # |p − c|² − |c'|² = |q|² − 2 q·c',  |pix − proj c|² − |p'|² = |u'|² − 2 u'·p'
        wmat[0:3, 0] = (-2.0 * c[0], -2.0 * c[1], -2.0 * c[2])
        wmat[4:6, 1] = (-2.0 * pu, -2.0 * pv)
        y = x @ wmat
        cc = c[0] * c[0] + c[1] * c[1] + c[2] * c[2]
        sel = np.abs(y[:, 0] - ((hi2 + lo2) / 2 - cc)) < (hi2 - lo2) / 2
        sel &= y[:, 1] <= disc * disc - pu * pu - pv * pv
        sel &= qz < c[2]
        w = sel.astype(np.float64)
        s = (w @ f).tolist()
        if s[0] < min_points:
            return None
        if it == iterations:
            break
        fit = _sphere_from_moments(s)
        if fit is None:
            return None
        c, rad = fit
        if not (0.3 * expected_radius_m < rad < 3.0 * expected_radius_m):
            return None
    d = np.sqrt(np.maximum(y[sel, 0] + cc, 0.0))
    rms = float(np.sqrt(np.mean((d - rad) ** 2)))
    centre = np.array([c[0] + start[0], c[1] + start[1], c[2] + start[2]])
    return SphereFit(centre, float(rad), rms, near[np.flatnonzero(sel)])


def see_through_fraction(
    depth_m: NDArray[np.float32],
    intrinsics: CameraIntrinsics,
    center_m: F64,
    radius_m: float,
    *,
    shrink: float = 0.85,
    tol_m: float = 0.004,
    count_invalid: bool = False,
) -> float:
    """Fraction of the valid pixels inside a sphere's silhouette whose depth lies more than
    ``tol_m`` *behind* its front surface: a fruit is opaque, so for a real one this is ≈ 0, while
    occluders in front of it are allowed (they are nearer). A sphere fitted to a curved leaf has
    the leaf's other parts or the backdrop seen "through" it.

    Args:
        depth_m: (H, W) z-depth, NaN invalid (ignored).
        intrinsics: the depth camera.
        center_m: sphere centre, camera frame.
        radius_m: sphere radius.
        shrink: only the disc of ``shrink`` × the silhouette radius is checked (the limb is
            noisy and has mixed pixels).
        tol_m: depth tolerance behind the surface.
        count_invalid: pixels without depth in the disc count as seen through (the sensor sees
            nothing in range there; a fruit facing the camera would return depth). Off: they
            are left out of the fraction.

    Returns:
        The fraction of the disc's pixels (1.0 for an empty disc).
    """
    st, empty = silhouette_fractions(
        depth_m,
        intrinsics,
        center_m,
        radius_m,
        shrink=shrink,
        tol_m=tol_m,
        invalid_shrink=shrink,
    )
    return min(st + empty, 1.0) if count_invalid else st


def silhouette_fractions(
    depth_m: NDArray[np.float32],
    intrinsics: CameraIntrinsics,
    center_m: F64,
    radius_m: float,
    *,
    shrink: float,
    tol_m: float,
    invalid_shrink: float,
) -> tuple[float, float]:
    """``(see_through_fraction(..., shrink=shrink, tol_m=tol_m), see_through_fraction(...,
    shrink=invalid_shrink, tol_m=inf, count_invalid=True))`` from one pass over the larger
    disc: the same two numbers as the two calls (the improved variant's opacity and depth-support
    tests)."""
    c = np.asarray(center_m, dtype=np.float64)
    zc = float(c[2])
    if zc <= radius_m:
        return 1.0, 1.0
    pu = c[0] / zc * intrinsics.fx + intrinsics.cx
    pv = c[1] / zc * intrinsics.fy + intrinsics.cy
    rp0 = intrinsics.fx * radius_m / math.sqrt(zc * zc - radius_m * radius_m)
    rp_st, rp_inv = rp0 * shrink, rp0 * invalid_shrink
    rp = max(rp_st, rp_inv)
    h, w = depth_m.shape
    u0, u1 = int(max(pu - rp, 0)), int(min(pu + rp + 1, w))
    v0, v1 = int(max(pv - rp, 0)), int(min(pv + rp + 1, h))
    if u1 <= u0 or v1 <= v0:
        return 1.0, 1.0
    vv, uu = np.mgrid[v0:v1, u0:u1]
    x = (uu - intrinsics.cx) / intrinsics.fx
    y = (vv - intrinsics.cy) / intrinsics.fy
    dd = x * x + y * y + 1.0
    dc = x * c[0] + y * c[1] + c[2]
    disc = dc * dc - dd * (float(c @ c) - radius_m * radius_m)
    z = depth_m[v0:v1, u0:u1]
    r2 = (uu - pu) ** 2 + (vv - pv) ** 2
    hit = disc > 0
    valid = np.isfinite(z)
    inside = (r2 <= rp_inv * rp_inv) & hit
    n = int(inside.sum())
    empty = 1.0 if n == 0 else float(int((inside & ~valid).sum()) / n)
    inside = (r2 <= rp_st * rp_st) & hit
    n = int(inside.sum())
    if n == 0:
        return 1.0, empty
    ok = inside & valid
    t = (dc[ok] - np.sqrt(disc[ok])) / dd[ok]  # z of the front surface (ray z = 1)
    behind = int((z[ok] - t > tol_m).sum())
    return float(behind / n), empty
