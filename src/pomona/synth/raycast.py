"""Vectorised ray casting of spheroids, capsules and curved leaf blades.

All primitives of a scene are packed into struct-of-array tables (:class:`PrimTables`). A view —
a pinhole camera (:class:`PerspectiveGrid`) or the orthographic grid of a shadow map
(:class:`OrthoGrid`) — casts one ray per pixel centre. Each primitive is intersected only with the
rays of its screen-space bounding box (the projection of its oriented bounding box), and all
(pixel, primitive) candidate pairs of a chunk of primitives are intersected in one vectorised call,
so thousands of leaves cost a few numpy passes rather than thousands of Python iterations. The
nearest hit per pixel wins (a z-buffer resolved with ``np.minimum.at``).

Rays are ``p(t) = o + t·d``. For the pinhole camera ``o = 0`` and ``d = ((u − cx)/fx,
(v − cy)/fy, 1)`` in the camera frame, so ``t`` *is* the depth z (docs/conventions.md: depth is
the z coordinate, not the ray length). For the shadow map ``o`` lies on a plane and ``d = (0, 0,
1)`` in the light frame, so ``t`` is the distance along the light.

Intersections (all analytic):

* spheroid with centre c, unit polar axis a, radii rp (polar), re (equatorial): with
  ``M = I/re + (1/rp − 1/re)·a aᵀ`` the surface is ``|M (p − c)| = 1``, a quadratic in t;
* capsule (cylinder of radius r on the segment p0 + s·w, 0 ≤ s ≤ L, with spherical caps): the
  nearest of the cylinder hit with 0 ≤ s ≤ L and the two sphere hits;
* leaf: the paraboloid ``w = (ku·u² + kv·v²)/2`` in the leaf frame (quadratic in t), keeping the
  nearest root inside the outline ``|v|/b <= (1 − (u/a)²)^γ``.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pomona.synth.scene import FruitSpec, LeafSpec, Scene
from pomona.synth.textures import value_noise3

__all__ = [
    "CLASS_BRANCH",
    "CLASS_FRUIT",
    "CLASS_LEAF",
    "CLASS_STEM",
    "KIND_CAPSULE",
    "KIND_ELLIPSOID",
    "KIND_LEAF",
    "KIND_SPHEROID",
    "CastResult",
    "OrthoGrid",
    "PerspectiveGrid",
    "PrimTables",
    "cast",
    "pack_scene",
]

F64 = NDArray[np.float64]


def _rownorm(a: NDArray[np.floating[Any]]) -> NDArray[np.float64]:
    """Euclidean norms of the rows of an (n, 3) array, as an (n, 1) column."""
    out: NDArray[np.float64] = np.sqrt(np.einsum("ij,ij->i", a, a))[:, None]
    return out


I64 = NDArray[np.int64]

CLASS_FRUIT, CLASS_LEAF, CLASS_BRANCH, CLASS_STEM = 1, 2, 3, 4
KIND_SPHEROID, KIND_CAPSULE, KIND_LEAF, KIND_ELLIPSOID = 0, 1, 2, 3
NEAR_M = 1e-4
_CHUNK_PAIRS = 1 << 17


@dataclass(frozen=True, eq=False)
class PrimTables:
    """All primitives of a scene as parallel arrays, in one coordinate frame.

    Global primitive ids (gid): fruits ``[0, F)``, stems ``[F, F+S)``, leaves ``[F+S, F+S+L)``,
    then branches, then canopy cores. The capsule table holds the stems first, then the branches.
    """

    sph_c: F64
    sph_a: F64
    sph_e1: F64
    sph_rp: F64
    sph_re: F64
    cap_p0: F64
    cap_w: F64
    cap_e1: F64
    cap_len: F64
    cap_r: F64
    leaf_p: F64
    leaf_e1: F64
    leaf_e2: F64
    leaf_n: F64
    leaf_a: F64
    leaf_b: F64
    leaf_ku: F64
    leaf_kv: F64
    leaf_g: F64
    ell_c: F64
    ell_axes: F64  # (n, 3, 3): rows are the ellipsoid's axes
    ell_r: F64  # (n, 3)
    ell_seed: I64  # (n,) texture seeds (the ragged outline)
    ell_freq: F64  # (n,) outline noise frequency on the unit sphere
    gid_sph: I64
    gid_cap: I64
    gid_leaf: I64
    gid_ell: I64
    kind: I64  # per gid: KIND_*
    local: I64  # per gid: index in its table
    class_id: I64  # per gid: semantic class
    owner_fruit: I64  # per gid: the fruit a stem belongs to, else -1
    stem_of_fruit: I64  # per fruit: gid of its stem, or -1

    @property
    def n(self) -> int:
        return int(self.kind.size)

    def transformed(self, rotation: F64, translation: F64) -> PrimTables:
        """The tables with points mapped by ``R p + t`` and directions by ``R v``."""

        def pt(a: F64) -> F64:
            out: F64 = a @ rotation.T + translation
            return out

        def vc(a: F64) -> F64:
            out: F64 = a @ rotation.T
            return out

        return replace(
            self,
            sph_c=pt(self.sph_c),
            sph_a=vc(self.sph_a),
            sph_e1=vc(self.sph_e1),
            cap_p0=pt(self.cap_p0),
            cap_w=vc(self.cap_w),
            cap_e1=vc(self.cap_e1),
            leaf_p=pt(self.leaf_p),
            leaf_e1=vc(self.leaf_e1),
            leaf_e2=vc(self.leaf_e2),
            leaf_n=vc(self.leaf_n),
            ell_c=pt(self.ell_c),
            ell_axes=self.ell_axes @ rotation.T,
        )

    # -- oriented bounding boxes: (n, 8, 3) corners ----------------------------------------------
    def corners_spheroid(self) -> F64:
        e2 = np.cross(self.sph_a, self.sph_e1)
        return _box_corners(
            self.sph_c,
            (self.sph_a, self.sph_e1, e2),
            (self.sph_rp, self.sph_re, self.sph_re),
        )

    def corners_capsule(self) -> F64:
        e2 = np.cross(self.cap_w, self.cap_e1)
        half = self.cap_len / 2
        centre = self.cap_p0 + half[:, None] * self.cap_w
        return _box_corners(
            centre, (self.cap_w, self.cap_e1, e2), (half + self.cap_r, self.cap_r, self.cap_r)
        )

    def corners_ellipsoid(self) -> F64:
        ax = self.ell_axes
        return _box_corners(
            self.ell_c,
            (ax[:, 0], ax[:, 1], ax[:, 2]),
            (self.ell_r[:, 0], self.ell_r[:, 1], self.ell_r[:, 2]),
        )

    def all_corners(self) -> F64:
        """(n, 8, 3) corners of every primitive's box, in gid order of kinds (not of gids)."""
        return np.concatenate(
            [
                self.corners_spheroid(),
                self.corners_capsule(),
                self.corners_leaf(),
                self.corners_ellipsoid(),
            ],
            axis=0,
        )

    def corners_leaf(self) -> F64:
        sag = 0.5 * (np.abs(self.leaf_ku) * self.leaf_a**2 + np.abs(self.leaf_kv) * self.leaf_b**2)
        sag_up = 0.5 * (
            np.maximum(self.leaf_ku, 0) * self.leaf_a**2
            + np.maximum(self.leaf_kv, 0) * self.leaf_b**2
        )
        sag_dn = sag - sag_up
        centre = self.leaf_p + (0.5 * (sag_up - sag_dn))[:, None] * self.leaf_n
        half_w = 0.5 * sag + 1e-4
        return _box_corners(
            centre, (self.leaf_e1, self.leaf_e2, self.leaf_n), (self.leaf_a, self.leaf_b, half_w)
        )


def _box_corners(centre: F64, axes: tuple[F64, F64, F64], halves: tuple[F64, F64, F64]) -> F64:
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    out = np.repeat(centre[:, None, :], 8, axis=1)
    for j in range(3):
        out += signs[None, :, j, None] * (halves[j][:, None, None] * axes[j][:, None, :])
    result: F64 = out
    return result


def _stack(vectors: list[tuple[float, float, float]] | list[F64]) -> F64:
    if not vectors:
        return np.zeros((0, 3))
    return np.asarray(vectors, dtype=np.float64).reshape(-1, 3)


def _bases(axes: F64) -> tuple[F64, F64]:
    """Row-wise :func:`~pomona.synth.scene.orthonormal_basis` of unit vectors (n, 3)."""
    if axes.shape[0] == 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    helper = np.where(np.abs(axes[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    e1 = np.cross(axes, helper)
    e1 /= _rownorm(e1)
    e2 = np.cross(axes, e1)
    return e1, e2


def pack_scene(scene: Scene) -> PrimTables:
    """Pack a scene's primitives into world-frame :class:`PrimTables`."""
    fruits: tuple[FruitSpec, ...] = scene.fruits
    leaves: tuple[LeafSpec, ...] = scene.leaves
    stems = [(i, f.stem) for i, f in enumerate(fruits) if f.stem is not None]
    n_f, n_s, n_l, n_b = len(fruits), len(stems), len(leaves), len(scene.branches)

    sph_a = _stack([f.polar_axis for f in fruits])
    e1, e2 = _bases(sph_a)
    # rotate the texture frame about the axis by a per-fruit angle (texture variety)
    ang = np.array([(f.texture_seed % 6283) / 1000.0 for f in fruits], dtype=np.float64)
    sph_e1 = np.cos(ang)[:, None] * e1 + np.sin(ang)[:, None] * e2

    cap_p0: list[F64] = []
    cap_w: list[F64] = []
    cap_len: list[float] = []
    cap_r: list[float] = []
    for i, stem in stems:
        assert stem is not None
        w = np.asarray(stem.direction, dtype=np.float64)
        # start a little inside the fruit so that the stem meets the peel without a gap
        embed = min(stem.radius_m * 2.0, fruits[i].bounding_radius_m * 0.3)
        cap_p0.append(np.asarray(stem.base_m) - embed * w)
        cap_w.append(w)
        cap_len.append(stem.length_m + embed)
        cap_r.append(stem.radius_m)
    for b in scene.branches:
        p0 = np.asarray(b.start_m, dtype=np.float64)
        d = np.asarray(b.end_m, dtype=np.float64) - p0
        length = float(np.linalg.norm(d))
        w = d / length if length > 0 else np.array([0.0, 0.0, 1.0])
        cap_p0.append(p0)
        cap_w.append(w)
        cap_len.append(length)
        cap_r.append(b.radius_m)
    cap_w_arr = _stack(cap_w)
    cap_e1 = _bases(cap_w_arr)[0]

    leaf_n = _stack([lf.normal for lf in leaves])
    leaf_e1 = _stack([lf.major_axis for lf in leaves])
    leaf_e2 = np.cross(leaf_n, leaf_e1) if n_l else np.zeros((0, 3))

    n_c = len(scene.canopies)
    n = n_f + n_s + n_l + n_b + n_c
    kind = np.concatenate(
        [
            np.full(n_f, KIND_SPHEROID),
            np.full(n_s, KIND_CAPSULE),
            np.full(n_l, KIND_LEAF),
            np.full(n_b, KIND_CAPSULE),
            np.full(n_c, KIND_ELLIPSOID),
        ]
    ).astype(np.int64)
    local = np.concatenate(
        [np.arange(n_f), np.arange(n_s), np.arange(n_l), n_s + np.arange(n_b), np.arange(n_c)]
    ).astype(np.int64)
    class_id = np.concatenate(
        [
            np.full(n_f, CLASS_FRUIT),
            np.full(n_s, CLASS_STEM),
            np.full(n_l, CLASS_LEAF),
            np.full(n_b, CLASS_BRANCH),
            np.full(n_c, CLASS_LEAF),
        ]
    ).astype(np.int64)
    owner = np.full(n, -1, dtype=np.int64)
    stem_of = np.full(n_f, -1, dtype=np.int64)
    for j, (i, _) in enumerate(stems):
        owner[n_f + j] = i
        stem_of[i] = n_f + j
    gid_cap = np.concatenate([n_f + np.arange(n_s), n_f + n_s + n_l + np.arange(n_b)])
    return PrimTables(
        sph_c=_stack([f.center_m for f in fruits]),
        sph_a=sph_a,
        sph_e1=sph_e1,
        sph_rp=np.array([f.radius_polar_m for f in fruits], dtype=np.float64),
        sph_re=np.array([f.radius_equatorial_m for f in fruits], dtype=np.float64),
        cap_p0=_stack(cap_p0),
        cap_w=cap_w_arr,
        cap_e1=cap_e1,
        cap_len=np.array(cap_len, dtype=np.float64),
        cap_r=np.array(cap_r, dtype=np.float64),
        leaf_p=_stack([lf.center_m for lf in leaves]),
        leaf_e1=leaf_e1,
        leaf_e2=leaf_e2,
        leaf_n=leaf_n,
        leaf_a=np.array([lf.length_m / 2 for lf in leaves], dtype=np.float64),
        leaf_b=np.array([lf.width_m / 2 for lf in leaves], dtype=np.float64),
        leaf_ku=np.array([lf.curvature_along_per_m for lf in leaves], dtype=np.float64),
        leaf_kv=np.array([lf.curvature_across_per_m for lf in leaves], dtype=np.float64),
        leaf_g=np.array([lf.shape_exponent for lf in leaves], dtype=np.float64),
        ell_c=_stack([c.center_m for c in scene.canopies]),
        ell_axes=np.repeat(np.eye(3)[None], n_c, axis=0),
        ell_r=_stack([c.radii_m for c in scene.canopies]),
        ell_seed=np.array([c.texture_seed for c in scene.canopies], dtype=np.int64),
        ell_freq=np.array(
            [float(np.mean(c.radii_m)) / max(c.leaf_scale_m, 1e-3) for c in scene.canopies],
            dtype=np.float64,
        ),
        gid_sph=np.arange(n_f, dtype=np.int64),
        gid_cap=gid_cap.astype(np.int64),
        gid_leaf=(n_f + n_s + np.arange(n_l)).astype(np.int64),
        gid_ell=(n_f + n_s + n_l + n_b + np.arange(n_c)).astype(np.int64),
        kind=kind,
        local=local,
        class_id=class_id,
        owner_fruit=owner,
        stem_of_fruit=stem_of,
    )


# =================================================================================================
# ray grids
# =================================================================================================
Rays = tuple[Any, Any, Any, Any, Any, Any]  # ox, oy, oz, dx, dy, dz (arrays or scalars)


@dataclass(frozen=True, eq=False)
class PerspectiveGrid:
    """Pinhole rays through pixel centres, camera frame, ``d_z = 1`` (so t = depth z)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    @property
    def xn(self) -> F64:
        return (np.arange(self.width, dtype=np.float64) - self.cx) / self.fx

    @property
    def yn(self) -> F64:
        return (np.arange(self.height, dtype=np.float64) - self.cy) / self.fy

    def rays(self, u: I64, v: I64) -> Rays:
        return 0.0, 0.0, 0.0, self.xn[u], self.yn[v], 1.0

    def project(self, corners: F64) -> tuple[F64, F64, NDArray[np.bool_]]:
        """Pixel coordinates (n, 8) of box corners, and which boxes lie wholly in front."""
        z = corners[..., 2]
        ok = z.min(axis=1) > NEAR_M
        zz = np.where(z > NEAR_M, z, 1.0)
        return (
            self.fx * corners[..., 0] / zz + self.cx,
            self.fy * corners[..., 1] / zz + self.cy,
            ok,
        )

    def tmin(self, corners: F64) -> F64:
        """Smallest ray parameter (depth) a primitive inside the corners' box can have."""
        out: F64 = corners[..., 2].min(axis=1)
        return out

    def boxes(self, corners: F64) -> tuple[I64, I64, I64, I64]:
        """Pixel boxes (inclusive) of the projections of (n, 8, 3) corner sets; empty boxes have
        u1 < u0. A box that reaches behind the camera covers the whole image."""
        z = corners[..., 2]
        zmin = z.min(axis=1)
        zmax = z.max(axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.fx * corners[..., 0] / z + self.cx
            v = self.fy * corners[..., 1] / z + self.cy
        behind = zmin <= NEAR_M
        u0 = np.where(behind, 0, np.floor(np.nan_to_num(u.min(axis=1), nan=0.0)) - 1)
        u1 = np.where(behind, self.width - 1, np.ceil(np.nan_to_num(u.max(axis=1), nan=0.0)) + 1)
        v0 = np.where(behind, 0, np.floor(np.nan_to_num(v.min(axis=1), nan=0.0)) - 1)
        v1 = np.where(behind, self.height - 1, np.ceil(np.nan_to_num(v.max(axis=1), nan=0.0)) + 1)
        u0 = np.clip(u0, 0, self.width)
        v0 = np.clip(v0, 0, self.height)
        u1 = np.clip(u1, -1, self.width - 1)
        v1 = np.clip(v1, -1, self.height - 1)
        gone = zmax <= NEAR_M
        u1 = np.where(gone, -1, u1)
        return u0.astype(np.int64), u1.astype(np.int64), v0.astype(np.int64), v1.astype(np.int64)


@dataclass(frozen=True, eq=False)
class OrthoGrid:
    """Parallel rays along +z of a light frame from the plane z = z0, texel pitch ``pitch_m``;
    texel (u, v) is centred at (x0 + u·pitch, y0 + v·pitch)."""

    x0: float
    y0: float
    z0: float
    pitch_m: float
    width: int
    height: int

    def rays(self, u: I64, v: I64) -> Rays:
        return (self.x0 + u * self.pitch_m, self.y0 + v * self.pitch_m, self.z0, 0.0, 0.0, 1.0)

    def project(self, corners: F64) -> tuple[F64, F64, NDArray[np.bool_]]:
        return (
            (corners[..., 0] - self.x0) / self.pitch_m,
            (corners[..., 1] - self.y0) / self.pitch_m,
            np.ones(corners.shape[0], dtype=bool),
        )

    def tmin(self, corners: F64) -> F64:
        out: F64 = corners[..., 2].min(axis=1) - self.z0
        return out

    def boxes(self, corners: F64) -> tuple[I64, I64, I64, I64]:
        u = (corners[..., 0] - self.x0) / self.pitch_m
        v = (corners[..., 1] - self.y0) / self.pitch_m
        u0 = np.clip(np.floor(u.min(axis=1)) - 1, 0, self.width)
        u1 = np.clip(np.ceil(u.max(axis=1)) + 1, -1, self.width - 1)
        v0 = np.clip(np.floor(v.min(axis=1)) - 1, 0, self.height)
        v1 = np.clip(np.ceil(v.max(axis=1)) + 1, -1, self.height - 1)
        return u0.astype(np.int64), u1.astype(np.int64), v0.astype(np.int64), v1.astype(np.int64)


Grid = PerspectiveGrid | OrthoGrid


# =================================================================================================
# intersections: each returns t (inf where the ray misses)
# =================================================================================================
def _roots(a: F64, b: F64, c: F64) -> tuple[F64, F64]:
    """Both real roots of a t² + b t + c (NaN where none), numerically stable, a may be 0."""
    disc = b * b - 4.0 * a * c
    sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
    q = -0.5 * (b + np.copysign(sq, b))
    r1 = q / a
    r2 = c / q
    return np.fmin(r1, r2), np.fmax(r1, r2)


def hit_spheroid(tab: PrimTables, k: I64, rays: Rays) -> F64:
    ox, oy, oz, dx, dy, dz = rays
    c = tab.sph_c[k]
    a = tab.sph_a[k]
    ia2 = 1.0 / tab.sph_re[k] ** 2
    kk = 1.0 / tab.sph_rp[k] ** 2 - ia2
    qx, qy, qz = ox - c[:, 0], oy - c[:, 1], oz - c[:, 2]
    da = dx * a[:, 0] + dy * a[:, 1] + dz * a[:, 2]
    qa = qx * a[:, 0] + qy * a[:, 1] + qz * a[:, 2]
    dd = dx * dx + dy * dy + dz * dz
    dq = dx * qx + dy * qy + dz * qz
    qq = qx * qx + qy * qy + qz * qz
    A = dd * ia2 + kk * da * da
    B = 2.0 * (dq * ia2 + kk * da * qa)
    C = qq * ia2 + kk * qa * qa - 1.0
    t0, t1 = _roots(A, B, C)
    t = np.where(t0 > NEAR_M, t0, np.where(t1 > NEAR_M, t1, np.inf))
    out: F64 = np.where(np.isnan(t), np.inf, t)
    return out


def _solid(
    ql: list[F64],
    dl: list[F64],
    inv_d: F64,
    t: F64,
    free: NDArray[np.bool_],
    *,
    seed: int,
    freq: float,
) -> NDArray[np.bool_]:
    """Crown cores are ragged near their outline: where the surface is seen at a grazing angle,
    a leaf-sized noise pattern on the unit sphere lets the ray through (``ql``, ``dl``: ray
    origin and direction in the ellipsoid's unit-sphere frame)."""
    ok: NDArray[np.bool_] = free & (t > NEAR_M)
    q = [ql[j] + t * dl[j] for j in range(3)]  # point on the unit sphere
    cos = np.abs(q[0] * dl[0] + q[1] * dl[1] + q[2] * dl[2]) * inv_d
    edge = np.flatnonzero(ok & (cos < 0.7))
    if edge.size:
        thr = 0.95 * (1.0 - cos[edge] / 0.7)
        n = value_noise3(q[0][edge] * freq, q[1][edge] * freq, q[2][edge] * freq, seed=seed)
        ok[edge] = n > thr
    return ok


def hit_ellipsoid(tab: PrimTables, k: I64, rays: Rays) -> F64:
    ox, oy, oz, dx, dy, dz = (
        np.broadcast_to(np.asarray(a, dtype=np.float64), k.shape) for a in rays
    )
    out = np.full(k.shape, np.inf)
    # few, large primitives: one pass per run of pairs of one ellipsoid, scalar parameters
    bounds = np.concatenate(([0], np.flatnonzero(np.diff(k)) + 1, [k.size]))
    for r0, r1 in itertools.pairwise(bounds.tolist()):
        if r1 <= r0:
            continue
        e = int(k[r0])
        sel = slice(int(r0), int(r1))
        m = tab.ell_axes[e] / tab.ell_r[e][:, None]  # rows: axes / radii
        c = tab.ell_c[e]
        qx, qy, qz = ox[sel] - c[0], oy[sel] - c[1], oz[sel] - c[2]
        sx, sy, sz = dx[sel], dy[sel], dz[sel]
        ql = [m[j, 0] * qx + m[j, 1] * qy + m[j, 2] * qz for j in range(3)]
        dl = [m[j, 0] * sx + m[j, 1] * sy + m[j, 2] * sz for j in range(3)]
        a = dl[0] * dl[0] + dl[1] * dl[1] + dl[2] * dl[2]
        b = 2.0 * (dl[0] * ql[0] + dl[1] * ql[1] + dl[2] * ql[2])
        cc = ql[0] * ql[0] + ql[1] * ql[1] + ql[2] * ql[2] - 1.0
        t0, t1 = _roots(a, b, cc)
        inv_d = 1.0 / np.sqrt(a)
        seed = int(tab.ell_seed[e])
        freq = float(tab.ell_freq[e])

        s0 = _solid(ql, dl, inv_d, t0, np.isfinite(t0), seed=seed, freq=freq)
        # the far side only when the ray starts inside; a ray let through near the outline
        # passes the crown (it is thin there)
        s1 = _solid(ql, dl, inv_d, t1, np.isfinite(t1) & ~(t0 > NEAR_M), seed=seed, freq=freq)
        out[sel] = np.where(s0, t0, np.where(s1, t1, np.inf))
    return out


def _sphere_t(dd: F64, dq: F64, qq: F64, r2: F64) -> F64:
    t0, t1 = _roots(dd, 2.0 * dq, qq - r2)
    t = np.where(t0 > NEAR_M, t0, np.where(t1 > NEAR_M, t1, np.inf))
    out: F64 = np.where(np.isnan(t), np.inf, t)
    return out


def hit_capsule(tab: PrimTables, k: I64, rays: Rays) -> F64:
    ox, oy, oz, dx, dy, dz = rays
    p0 = tab.cap_p0[k]
    w = tab.cap_w[k]
    length = tab.cap_len[k]
    r2 = tab.cap_r[k] ** 2
    qx, qy, qz = ox - p0[:, 0], oy - p0[:, 1], oz - p0[:, 2]
    dw = dx * w[:, 0] + dy * w[:, 1] + dz * w[:, 2]
    qw = qx * w[:, 0] + qy * w[:, 1] + qz * w[:, 2]
    dd = dx * dx + dy * dy + dz * dz
    dq = dx * qx + dy * qy + dz * qz
    qq = qx * qx + qy * qy + qz * qz
    A = dd - dw * dw
    B = 2.0 * (dq - dw * qw)
    C = qq - qw * qw - r2
    t0, _ = _roots(A, B, C)
    s = qw + t0 * dw
    body = (t0 > NEAR_M) & (s >= 0) & (s <= length) & (A > 1e-18)
    t = np.where(body, t0, np.inf)
    t = np.fmin(t, _sphere_t(dd, dq, qq, r2))
    # cap at p1 = p0 + L w: q1 = q − L w
    cap1 = _sphere_t(dd, dq - length * dw, qq - 2.0 * length * qw + length * length, r2)
    out: F64 = np.fmin(t, cap1)
    return out


def hit_leaf(tab: PrimTables, k: I64, rays: Rays) -> F64:
    ox, oy, oz, dx, dy, dz = rays
    p = tab.leaf_p[k]
    e1 = tab.leaf_e1[k]
    e2 = tab.leaf_e2[k]
    n = tab.leaf_n[k]
    qx, qy, qz = ox - p[:, 0], oy - p[:, 1], oz - p[:, 2]
    ou = qx * e1[:, 0] + qy * e1[:, 1] + qz * e1[:, 2]
    ov = qx * e2[:, 0] + qy * e2[:, 1] + qz * e2[:, 2]
    ow = qx * n[:, 0] + qy * n[:, 1] + qz * n[:, 2]
    du = dx * e1[:, 0] + dy * e1[:, 1] + dz * e1[:, 2]
    dv = dx * e2[:, 0] + dy * e2[:, 1] + dz * e2[:, 2]
    dw = dx * n[:, 0] + dy * n[:, 1] + dz * n[:, 2]
    ku = tab.leaf_ku[k]
    kv = tab.leaf_kv[k]
    A = 0.5 * (ku * du * du + kv * dv * dv)
    B = ku * ou * du + kv * ov * dv - dw
    C = 0.5 * (ku * ou * ou + kv * ov * ov) - ow
    t0, t1 = _roots(A, B, C)
    ia = 1.0 / tab.leaf_a[k]
    ib = 1.0 / tab.leaf_b[k]
    g2 = 2.0 * tab.leaf_g[k]

    def inside(t: F64, sel: NDArray[np.bool_] | None = None) -> NDArray[np.bool_]:
        """Outline test |v/b| <= (1 − (u/a)²)^γ with γ in [0.5, 1]: (1 − x²)^{2γ} lies between
        (1 − x²)² and (1 − x²), so only the pairs in between need the power."""
        x = (ou + t * du) * ia
        y = (ov + t * dv) * ib
        x2 = x * x
        y2 = y * y
        s2 = 1.0 - x2
        ok: NDArray[np.bool_] = (t > NEAR_M) & (s2 > 0.0) & (y2 <= s2)
        if sel is not None:
            ok &= sel
        unsure = ok & (y2 > s2 * s2)
        if unsure.any():
            idx = np.flatnonzero(unsure)
            ok[idx] = y2[idx] <= np.power(s2[idx], g2[idx])
        return ok

    in0 = inside(t0)
    in1 = inside(t1, ~in0)
    t = np.where(in0, t0, np.where(in1, t1, np.inf))
    out: F64 = np.where(np.isnan(t), np.inf, t)
    return out


# =================================================================================================
# casting
# =================================================================================================
@dataclass(frozen=True, eq=False)
class CastResult:
    """Nearest hits of one view.

    Args:
        t: (H, W) ray parameter of the nearest hit (depth for a pinhole view), inf for none.
        gid: (H, W) global primitive id of the nearest hit, -1 for none.
        fruit_pix, fruit_k: every (pixel, fruit) hit, visible or not: the silhouettes of the
            fruit as if alone (flat pixel indices and fruit indices).
    """

    t: F64
    gid: I64
    fruit_pix: I64
    fruit_k: I64


# the 12 edges of a box whose corners are ordered as in _box_corners (index bits: x, y, z signs)
_EDGE_I = np.array([i for b in (1, 2, 4) for i in range(8) if not i & b])
_EDGE_J = np.array([i | b for b in (1, 2, 4) for i in range(8) if not i & b])


def _spans(
    px: F64, py: F64, ok: NDArray[np.bool_], u0: I64, u1: I64, v0: I64, v1: I64
) -> tuple[I64, I64, I64, I64]:
    """Row spans of the projected boxes: for every box ``i`` and row ``v`` of its pixel box, the
    columns ``lo..hi`` whose pixel centres lie in the convex hull of the 8 projected corners
    (widened by half a pixel). The hull's outline is made of projected box edges, so its
    intersection with a row is the extent of the row's crossings with the 12 edges. Boxes not
    wholly in front of a pinhole (``ok`` False) keep their full pixel box.

    Returns (box index, row, lo, hi) per row; rows of one box are contiguous."""
    rows = np.maximum(v1 - v0 + 1, 0)
    n_rows = int(rows.sum())
    box = np.repeat(np.arange(rows.size, dtype=np.int64), rows)
    start = np.cumsum(rows) - rows
    v = v0[box] + (np.arange(n_rows, dtype=np.int64) - start[box])
    lo = u0[box].copy()
    hi = u1[box].copy()
    sel = np.flatnonzero(ok[box])
    if sel.size:
        b = box[sel]
        y = v[sel].astype(np.float64)[:, None]
        exi, exj = px[:, _EDGE_I], px[:, _EDGE_J]
        eyi, eyj = py[:, _EDGE_I], py[:, _EDGE_J]
        xi, xj, yi, yj = exi[b], exj[b], eyi[b], eyj[b]
        dy = yj - yi
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (y - yi) / dy
        cross = (t >= 0.0) & (t <= 1.0)
        x = xi + np.where(cross, t, 0.0) * (xj - xi)
        # a horizontal segment on this row contributes both ends
        flat = (dy == 0.0) & (np.abs(y - yi) < 1e-9)
        xmin = np.minimum(np.where(cross, x, np.inf), np.where(flat, np.minimum(xi, xj), np.inf))
        xmax = np.maximum(np.where(cross, x, -np.inf), np.where(flat, np.maximum(xi, xj), -np.inf))
        left = xmin.min(axis=1)
        right = xmax.max(axis=1)
        finite = np.isfinite(left) & np.isfinite(right)
        lo_s = np.where(finite, np.ceil(left - 0.5), 1)
        hi_s = np.where(finite, np.floor(right + 0.5), 0)
        lo[sel] = np.maximum(lo[sel], lo_s.astype(np.int64))
        hi[sel] = np.minimum(hi[sel], hi_s.astype(np.int64))
    return box, v, lo, hi


def _span_pairs(box: I64, v: I64, lo: I64, hi: I64) -> tuple[I64, I64, I64]:
    """(box index, u, v) for every pixel of the given row spans."""
    counts = np.maximum(hi - lo + 1, 0)
    total = int(counts.sum())
    if total == 0:
        z = np.zeros(0, dtype=np.int64)
        return z, z, z
    row = np.repeat(np.arange(counts.size, dtype=np.int64), counts)
    start = np.cumsum(counts) - counts
    u = lo[row] + (np.arange(total, dtype=np.int64) - start[row])
    return box[row], u, v[row]


HitFn = Callable[[PrimTables, I64, Rays], F64]


def _cast_kind(
    tab: PrimTables,
    grid: Grid,
    corners: F64,
    fn: HitFn,
    gids: I64,
    zbuf: F64,
    *,
    cull: bool,
) -> tuple[I64, F64, I64]:
    """Hits (flat pixel, t, gid) of one primitive table, updating the z-buffer ``zbuf``.

    Primitives are processed front to back (by the nearest corner of their box); with ``cull``,
    pairs whose pixel already holds a surface nearer than the primitive's nearest point are
    skipped (early-z), and hits behind the current z-buffer are dropped, since they can never
    win. Without ``cull`` every hit is returned (fruit silhouettes for visible fractions)."""
    if corners.shape[0] == 0:
        z = np.zeros(0, dtype=np.int64)
        return z, np.zeros(0), z
    u0, u1, v0, v1 = grid.boxes(corners)
    tmin = grid.tmin(corners)
    nonempty = np.flatnonzero((u1 >= u0) & (v1 >= v0))
    order = nonempty[np.argsort(tmin[nonempty], kind="stable")]
    px, py, ok = grid.project(corners[order])
    box, rows_v, lo, hi = _spans(px, py, ok, u0[order], u1[order], v0[order], v1[order])
    counts = np.maximum(hi - lo + 1, 0)
    sizes = np.bincount(box, weights=counts, minlength=order.size).astype(np.int64)
    row_end = np.cumsum(np.maximum(v1[order] - v0[order] + 1, 0))
    pix_out: list[I64] = []
    t_out: list[F64] = []
    g_out: list[I64] = []
    csum = np.cumsum(sizes)
    start = 0
    while start < order.size:
        base = csum[start - 1] if start else 0
        stop = int(np.searchsorted(csum, base + _CHUNK_PAIRS, side="right"))
        stop = max(stop, start + 1)
        r0 = int(row_end[start - 1]) if start else 0
        r1 = int(row_end[stop - 1])
        bb, u, v = _span_pairs(box[r0:r1], rows_v[r0:r1], lo[r0:r1], hi[r0:r1])
        for s in range(0, bb.size, _CHUNK_PAIRS):
            sl = slice(s, s + _CHUNK_PAIRS)
            k_loc = order[bb[sl]]
            uu, vv = u[sl], v[sl]
            pix = vv * grid.width + uu
            if cull:
                live = zbuf[pix] > tmin[k_loc]
                k_loc, uu, vv, pix = k_loc[live], uu[live], vv[live], pix[live]
                if k_loc.size == 0:
                    continue
            t = fn(tab, k_loc, grid.rays(uu, vv))
            hit = t < zbuf[pix] if cull else np.isfinite(t)
            ph, th = pix[hit], t[hit]
            np.minimum.at(zbuf, ph, th)
            pix_out.append(ph)
            t_out.append(th)
            g_out.append(gids[k_loc[hit]])
        start = stop
    if not pix_out:
        z = np.zeros(0, dtype=np.int64)
        return z, np.zeros(0), z
    return np.concatenate(pix_out), np.concatenate(t_out), np.concatenate(g_out)


def cast(tab: PrimTables, grid: Grid) -> CastResult:
    """Cast one ray per pixel of ``grid`` against every primitive of ``tab`` (same frame)."""
    size = grid.width * grid.height
    zbuf = np.full(size, np.inf)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        parts = [
            _cast_kind(
                tab, grid, tab.corners_spheroid(), hit_spheroid, tab.gid_sph, zbuf, cull=False
            ),
            _cast_kind(tab, grid, tab.corners_leaf(), hit_leaf, tab.gid_leaf, zbuf, cull=True),
            _cast_kind(tab, grid, tab.corners_capsule(), hit_capsule, tab.gid_cap, zbuf, cull=True),
            _cast_kind(
                tab, grid, tab.corners_ellipsoid(), hit_ellipsoid, tab.gid_ell, zbuf, cull=True
            ),
        ]
    pix = np.concatenate([p[0] for p in parts])
    t = np.concatenate([p[1] for p in parts])
    gid = np.concatenate([p[2] for p in parts])
    win = t <= zbuf[pix]
    gmap = np.full(size, -1, dtype=np.int64)
    gmap[pix[win]] = gid[win]
    n_f = tab.gid_sph.size
    fruit_hits = gid < n_f
    return CastResult(
        t=zbuf.reshape(grid.height, grid.width),
        gid=gmap.reshape(grid.height, grid.width),
        fruit_pix=pix[fruit_hits],
        fruit_k=gid[fruit_hits],
    )


# =================================================================================================
# surface attributes at hit points (same frame as the tables)
# =================================================================================================
def normals_spheroid(tab: PrimTables, k: I64, p: F64) -> F64:
    """Outward unit normals at points ``p`` (m, 3) on spheroids ``k``."""
    q = p - tab.sph_c[k]
    a = tab.sph_a[k]
    ia2 = 1.0 / tab.sph_re[k] ** 2
    kk = 1.0 / tab.sph_rp[k] ** 2 - ia2
    qa = np.einsum("ij,ij->i", q, a)
    g = q * ia2[:, None] + (kk * qa)[:, None] * a
    out: F64 = g / _rownorm(g)
    return out


def normals_capsule(tab: PrimTables, k: I64, p: F64) -> tuple[F64, F64, F64]:
    """Unit normals, axial coordinate s (m) and angle around the axis (rad) on capsules ``k``."""
    p0 = tab.cap_p0[k]
    w = tab.cap_w[k]
    s = np.clip(np.einsum("ij,ij->i", p - p0, w), 0.0, tab.cap_len[k])
    g = p - (p0 + s[:, None] * w)
    nrm = g / np.maximum(_rownorm(g), 1e-12)
    e1 = tab.cap_e1[k]
    e2 = np.cross(w, e1)
    ang = np.arctan2(np.einsum("ij,ij->i", nrm, e2), np.einsum("ij,ij->i", nrm, e1))
    return nrm, s, ang


def normals_ellipsoid(tab: PrimTables, k: I64, p: F64) -> F64:
    """Outward unit normals at points on ellipsoids ``k``."""
    ax = tab.ell_axes[k]
    r = tab.ell_r[k]
    ql = np.einsum("nij,nj->ni", ax, p - tab.ell_c[k]) / r**2
    g = np.einsum("nji,nj->ni", ax, ql)
    out: F64 = g / _rownorm(g)
    return out


def leaf_local(tab: PrimTables, k: I64, p: F64) -> tuple[F64, F64, F64]:
    """Upper-side unit normals and local (u, v) blade coordinates (m) at points on leaves ``k``."""
    q = p - tab.leaf_p[k]
    e1 = tab.leaf_e1[k]
    e2 = tab.leaf_e2[k]
    u = np.einsum("ij,ij->i", q, e1)
    v = np.einsum("ij,ij->i", q, e2)
    g = -(tab.leaf_ku[k] * u)[:, None] * e1 - (tab.leaf_kv[k] * v)[:, None] * e2 + tab.leaf_n[k]
    nrm: F64 = g / _rownorm(g)
    return nrm, u, v
