"""Render a :class:`~pomona.synth.scene.Scene` into an RGB-D(-IR) frame with exact ground truth.

Pipeline of one view (:func:`render_view`):

1. ray-cast every primitive (:mod:`pomona.synth.raycast`): nearest hit per pixel, and each fruit's
   silhouette as if it were alone (for the visible fraction);
2. background rays: the ground plane, the far-canopy wall, the sky;
3. deferred shading: per-pixel normal, albedo with seeded surface textures, Lambert sun term with
   a shadow map, hemispherical ambient with a screen-space occlusion term, Blinn–Phong highlights
   on fruit, light transmitted through back-lit leaves;
4. the sensor: optics blur, vignetting, exposure, shot/read noise and gamma for colour
   (:func:`~pomona.synth.noise.color_sensor`); depth noise and artefacts
   (:func:`~pomona.synth.noise.depth_sensor`); active IR (:func:`~pomona.synth.noise.ir_sensor`);
5. ground truth: instance and class maps, visible masks and boxes, visible fractions, 3D fruit.

Visible fraction of a fruit = its visible pixels ÷ the pixels its silhouette covers when it is
rendered alone (in the image), not counting pixels hidden by its own stem. Fruits with no visible
pixel are left out of the ground truth (they are still in the scene).
"""

from __future__ import annotations

import statistics
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from pomona.core.detections import Detections
from pomona.core.frames import RGBDFrame
from pomona.core.labeled import SEMANTIC_CLASSES, LabeledFrame
from pomona.core.results import Fruit, FruitQuality
from pomona.core.transform import Transform
from pomona.synth import raycast as rc
from pomona.synth.noise import color_sensor, depth_sensor, ir_sensor
from pomona.synth.scene import Scene
from pomona.synth.textures import fbm2, fbm3, value_noise2, value_noise3
from pomona.synth.varieties import VARIETIES

__all__ = [
    "OCCLUDED_BELOW",
    "Rendered",
    "ShadowMap",
    "ViewBuffers",
    "render",
    "render_rgbd",
    "render_view",
    "shadow_map",
    "shadow_resolution",
    "truth_from_view",
]

F64 = NDArray[np.float64]


def _rownorm(a: NDArray[np.floating[Any]]) -> NDArray[np.float64]:
    """Euclidean norms of the rows of an (n, 3) array, as an (n, 1) column."""
    out: NDArray[np.float64] = np.sqrt(np.einsum("ij,ij->i", a, a))[:, None]
    return out


I64 = NDArray[np.int64]

OCCLUDED_BELOW = 0.95
"""A fruit whose visible fraction is below this is flagged ``occluded`` in the ground truth."""

_STYLE_CITRUS, _STYLE_POMEGRANATE, _STYLE_APPLE = 0, 1, 2
_UP = np.array([0.0, 0.0, 1.0])


# =================================================================================================
# materials
# =================================================================================================
@dataclass(frozen=True, eq=False)
class Materials:
    """Per-primitive (gid) appearance parameters."""

    albedo: F64
    albedo2: F64
    ir: F64
    spec: F64
    shin: F64
    seed: I64
    bump: F64
    alt_thr: F64
    style: I64


def materials(scene: Scene) -> Materials:
    """Appearance arrays of a scene's primitives in gid order (see :class:`raycast.PrimTables`)."""
    rows: list[tuple[Any, ...]] = []
    for f in scene.fruits:
        v = VARIETIES.get(f.variety)
        style = (
            _STYLE_POMEGRANATE
            if f.variety == "pomegranate"
            else _STYLE_APPLE
            if f.variety == "apple"
            else _STYLE_CITRUS
        )
        frac = v.alt_fraction if v is not None else 0.3
        bump = v.peel_bump if v is not None else 0.05
        thr = 0.5 + 0.11 * statistics.NormalDist().inv_cdf(min(max(1.0 - frac, 0.01), 0.99))
        rows.append(
            (
                f.albedo_rgb,
                f.albedo_alt_rgb,
                f.albedo_ir,
                f.specular,
                f.shininess,
                f.texture_seed,
                bump,
                thr,
                style,
            )
        )
    for f in scene.fruits:
        if f.stem is not None:
            s = f.stem
            rows.append(
                (s.albedo_rgb, s.albedo_rgb, s.albedo_ir, 0.05, 10.0, s.texture_seed, 0.0, 0.0, 0)
            )
    for lf in scene.leaves:
        rows.append(
            (
                lf.albedo_rgb,
                lf.albedo_back_rgb,
                lf.albedo_ir,
                lf.specular,
                24.0,
                lf.texture_seed,
                0.0,
                0.0,
                0,
            )
        )
    for b in scene.branches:
        rows.append(
            (
                b.albedo_rgb,
                b.albedo_rgb,
                b.albedo_ir,
                0.02,
                8.0,
                b.texture_seed,
                0.0,
                0.0,
                1 if b.kind == "twig" else 0,
            )
        )
    for c in scene.canopies:
        rows.append(
            (
                c.albedo_rgb,
                c.albedo_rgb,
                c.albedo_ir,
                0.08,
                20.0,
                c.texture_seed,
                c.leaf_scale_m,
                0.0,
                0,
            )
        )
    if not rows:
        z3 = np.zeros((0, 3))
        z = np.zeros(0)
        zi = np.zeros(0, dtype=np.int64)
        return Materials(z3, z3, z, z, z, zi, z, z, zi)
    cols = list(zip(*rows, strict=True))
    return Materials(
        albedo=np.asarray(cols[0], dtype=np.float64),
        albedo2=np.asarray(cols[1], dtype=np.float64),
        ir=np.asarray(cols[2], dtype=np.float64),
        spec=np.asarray(cols[3], dtype=np.float64),
        shin=np.asarray(cols[4], dtype=np.float64),
        seed=np.asarray(cols[5], dtype=np.int64),
        bump=np.asarray(cols[6], dtype=np.float64),
        alt_thr=np.asarray(cols[7], dtype=np.float64),
        style=np.asarray(cols[8], dtype=np.int64),
    )


# =================================================================================================
# shadow map
# =================================================================================================
@dataclass(frozen=True, eq=False)
class ShadowMap:
    """Depth of the first surface along the light, on an orthographic grid in the light frame."""

    rot_lw: F64
    grid: rc.OrthoGrid
    z: F64
    gid: I64

    def lit(self, points_world: F64, own_gid: I64) -> F64:
        """Fraction (0–1) of the light reaching each point (bilinear PCF over 4 texels)."""
        p = points_world @ self.rot_lw.T
        g = self.grid
        fu = (p[:, 0] - g.x0) / g.pitch_m
        fv = (p[:, 1] - g.y0) / g.pitch_m
        u0 = np.floor(fu).astype(np.int64)
        v0 = np.floor(fv).astype(np.int64)
        au = fu - u0
        av = fv - v0
        zl = p[:, 2] - g.z0
        bias = 2.0 * g.pitch_m + 0.002
        out = np.zeros(p.shape[0])
        for du, dv, w in (
            (0, 0, (1 - au) * (1 - av)),
            (1, 0, au * (1 - av)),
            (0, 1, (1 - au) * av),
            (1, 1, au * av),
        ):
            uu = u0 + du
            vv = v0 + dv
            inside = (uu >= 0) & (uu < g.width) & (vv >= 0) & (vv < g.height)
            uc = np.clip(uu, 0, g.width - 1)
            vc = np.clip(vv, 0, g.height - 1)
            zm = self.z[vc, uc]
            gm = self.gid[vc, uc]
            ok = ~inside | (gm < 0) | (gm == own_gid) | (zl <= zm + bias)
            out += w * ok
        return out


def shadow_resolution(width: int, height: int) -> int:
    """Texels along the longer side of the shadow map for a ``width`` × ``height`` camera
    (shadows are soft; a map coarser than the image is enough and much cheaper)."""
    return int(np.clip(0.6 * max(width, height), 96, 768))


def shadow_map(
    scene: Scene, tab_world: rc.PrimTables, *, resolution: int = 1024
) -> ShadowMap | None:
    """The shadow map of the scene's direct light, or None (no primitives, or shadows off)."""
    light = scene.lighting
    if not light.shadows or tab_world.n == 0 or max(light.sun_rgb) <= 0:
        return None
    zl = -np.asarray(light.sun_direction, dtype=np.float64)
    xl = np.cross(zl, _UP)
    if np.linalg.norm(xl) < 1e-6:
        xl = np.array([1.0, 0.0, 0.0])
    xl /= np.linalg.norm(xl)
    yl = np.cross(zl, xl)
    rot = np.stack([xl, yl, zl])
    tab = tab_world.transformed(rot, np.zeros(3))
    corners = tab.all_corners().reshape(-1, 3)
    lo = corners.min(axis=0)
    hi = corners.max(axis=0)
    extent = float(max(hi[0] - lo[0], hi[1] - lo[1]))
    pitch = max(extent / resolution, 2e-4)
    width = int(np.ceil((hi[0] - lo[0]) / pitch)) + 2
    height = int(np.ceil((hi[1] - lo[1]) / pitch)) + 2
    grid = rc.OrthoGrid(
        x0=float(lo[0]),
        y0=float(lo[1]),
        z0=float(lo[2]) - 0.01,
        pitch_m=pitch,
        width=width,
        height=height,
    )
    res = rc.cast(tab, grid)
    return ShadowMap(rot_lw=rot, grid=grid, z=res.t, gid=res.gid)


# =================================================================================================
# one view
# =================================================================================================
@dataclass(frozen=True, eq=False)
class ViewBuffers:
    """Everything rendered for one camera.

    Args:
        color_rgb: (H, W, 3) uint8.
        depth_m: (H, W) float32 sensor depth (NaN invalid), or None for colour-only sensors.
        ir: (H, W) uint16 active IR, or None.
        depth_true_m: (H, W) float32 true z-depth of the nearest surface (ground and far canopy
            included), NaN for sky.
        instance_id: (H, W) int32: gid + 1 of the visible primitive, 0 for background.
        semantic: (H, W) int32 class ids into :data:`~pomona.core.SEMANTIC_CLASSES`.
        normals: (H, W, 3) float32 unit normals in the camera frame facing the camera (0 for sky).
        visible_px, unoccluded_px: per scene fruit: visible pixels, and pixels of its silhouette
            when rendered alone (minus those behind its own stem).
        truncated: per scene fruit: its silhouette touches the image border.
        world_from_camera: the camera pose.
        tables: the primitives in this camera's frame.
    """

    color_rgb: NDArray[np.uint8]
    depth_m: NDArray[np.float32] | None
    ir: NDArray[np.uint16] | None
    depth_true_m: NDArray[np.float32]
    instance_id: NDArray[np.int32]
    semantic: NDArray[np.int32]
    normals: NDArray[np.float32]
    visible_px: I64
    unoccluded_px: I64
    truncated: NDArray[np.bool_]
    world_from_camera: Transform
    tables: rc.PrimTables

    @property
    def visible_fraction(self) -> F64:
        """Per scene fruit: visible ÷ unoccluded pixels (NaN if not in the image)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            out: F64 = np.where(
                self.unoccluded_px > 0,
                np.minimum(self.visible_px / np.maximum(self.unoccluded_px, 1), 1.0),
                np.nan,
            )
        return out


def _smoothstep(e0: float | F64, e1: float | F64, x: NDArray[Any]) -> F64:
    t = np.clip((x - e0) / (np.asarray(e1) - e0), 0.0, 1.0)
    out: F64 = t * t * (3 - 2 * t)
    return out


def _fruit_surface(tab: rc.PrimTables, mat: Materials, k: I64, p: F64) -> tuple[F64, F64]:
    """Shading normals (bumped) and albedo at points on fruit ``k``."""
    nrm = rc.normals_spheroid(tab, k, p)
    a = tab.sph_a[k]
    e1 = tab.sph_e1[k]
    e2 = np.cross(a, e1)
    q = p - tab.sph_c[k]
    # point on the unit sphere of the fruit's local frame (x: e1, y: e2, z: stem axis)
    qx = np.einsum("ij,ij->i", q, e1) / tab.sph_re[k]
    qy = np.einsum("ij,ij->i", q, e2) / tab.sph_re[k]
    qz = np.einsum("ij,ij->i", q, a) / tab.sph_rp[k]
    seed = mat.seed[k]
    style = mat.style[k]
    base = mat.albedo[k]
    alt = mat.albedo2[k]
    low = fbm3(qx * 1.7, qy * 1.7, qz * 1.7, seed=seed, octaves=3)
    streak = value_noise3(qx * 9.0, qy * 9.0, qz * 1.2, seed=seed + 17)
    width = np.where(style == _STYLE_POMEGRANATE, 0.16, 0.07)
    mix = _smoothstep(mat.alt_thr[k] - width, mat.alt_thr[k] + width, low)
    apple = style == _STYLE_APPLE
    # apples: a red blush over one side, streaked along the meridians, on a yellow-green ground
    red = _smoothstep(-0.55, 0.35, 0.9 * qx + 0.9 * (low - 0.5) + 1.0 * (streak - 0.5))
    mix = np.where(apple, 1.0 - red, mix)
    alb = base * (1 - mix)[:, None] + alt * mix[:, None]
    # greener shoulder around the stem of citrus
    citrus = style == _STYLE_CITRUS
    shoulder = np.where(citrus, 0.55 * _smoothstep(0.70, 0.97, qz), 0.0)
    alb = alb * (1 - shoulder)[:, None] + np.array([0.38, 0.36, 0.05]) * shoulder[:, None]
    # fine peel texture (oil glands / lenticels)
    fine = value_noise3(qx * 38.0, qy * 38.0, qz * 38.0, seed=seed + 5)
    alb = alb * (1.0 + 2.0 * mat.bump[k] * (fine - 0.5))[:, None]
    # apple lenticels: sparse light dots
    dots = np.where(apple & (fine > 0.93), 0.5, 0.0)
    alb = alb * (1 - dots)[:, None] + np.array([0.55, 0.45, 0.25]) * dots[:, None]
    # stem scar and calyx (pomegranate: a dark crown)
    scar = _smoothstep(0.985, 0.996, qz)
    alb = alb * (1 - scar)[:, None] + np.array([0.10, 0.09, 0.03]) * scar[:, None]
    pom = style == _STYLE_POMEGRANATE
    calyx = np.where(pom, _smoothstep(-0.90, -0.97, qz), _smoothstep(-0.985, -0.996, qz))
    alb = alb * (1 - calyx)[:, None] + np.array([0.12, 0.06, 0.03]) * calyx[:, None]
    # bumped shading normal
    amp = 1.4 * mat.bump[k]
    jx = value_noise3(qx * 45.0, qy * 45.0, qz * 45.0, seed=seed + 101) - 0.5
    jy = value_noise3(qx * 45.0, qy * 45.0, qz * 45.0, seed=seed + 202) - 0.5
    jz = value_noise3(qx * 45.0, qy * 45.0, qz * 45.0, seed=seed + 303) - 0.5
    bumped = nrm + amp[:, None] * np.stack([jx, jy, jz], axis=1)
    bumped /= _rownorm(bumped)
    return bumped, alb


def _leaf_surface(
    tab: rc.PrimTables, mat: Materials, gid: I64, k: I64, p: F64, view: F64
) -> tuple[F64, F64, NDArray[np.bool_]]:
    """Camera-facing normals, albedo and 'upper side seen' at points on leaves ``k``."""
    nrm, u, v = rc.leaf_local(tab, k, p)
    upper = np.einsum("ij,ij->i", nrm, view) < 0  # view = ray direction
    nrm = np.where(upper[:, None], nrm, -nrm)
    a = tab.leaf_a[k]
    b = tab.leaf_b[k]
    x = u / a
    y = v / b
    seed = mat.seed[gid]
    alb = np.where(upper[:, None], mat.albedo[gid], mat.albedo2[gid])
    mott = fbm2(u * 55.0, v * 55.0, seed=seed, octaves=3)
    alb = alb * (0.72 + 0.56 * mott)[:, None]
    g = np.power(np.maximum(1 - x * x, 1e-6), tab.leaf_g[k])
    rel = np.abs(y) / g
    midrib = 1.0 - _smoothstep(0.02, 0.07, rel)
    rib_col = np.where(upper[:, None], np.array([0.12, 0.20, 0.04]), np.array([0.20, 0.26, 0.10]))
    alb = alb * (1 - 0.6 * midrib)[:, None] + rib_col * (0.6 * midrib)[:, None]
    vein_phase = 5.0 * x + 2.6 * rel
    vein = 1.0 - _smoothstep(0.0, 0.12, np.abs(vein_phase - np.round(vein_phase)))
    alb = alb * (1.0 + 0.22 * vein * (rel > 0.08))[:, None]
    alb = alb * (1.0 - 0.2 * _smoothstep(0.8, 1.0, rel))[:, None]
    return nrm, alb, upper


def _branch_surface(
    tab: rc.PrimTables, mat: Materials, gid: I64, k: I64, p: F64
) -> tuple[F64, F64]:
    nrm, s, ang = rc.normals_capsule(tab, k, p)
    seed = mat.seed[gid]
    r = tab.cap_r[k]
    circ = ang * np.maximum(r, 1e-3)  # arc length around the branch (m)
    bark = fbm2(s * 18.0, circ * 160.0, seed=seed, octaves=3)
    cracks = value_noise2(s * 90.0, circ * 700.0, seed=seed + 9)
    alb = mat.albedo[gid] * (0.6 + 0.8 * bark)[:, None] * (1.0 - 0.35 * (cracks > 0.8))[:, None]
    return nrm, alb


def _foliage(
    p_world: F64, seed: I64 | int, scale_m: F64 | float, *, sharp: float = 1.0
) -> tuple[F64, F64]:
    """Leafy texture of a canopy surface at world points: albedo factor and a normal jitter
    (``sharp`` < 1 softens the leaf pattern, for distant foliage)."""
    sc = np.asarray(scale_m, dtype=np.float64)
    x = p_world[:, 0] / sc
    y = p_world[:, 1] / sc
    z = p_world[:, 2] / sc
    leaf = value_noise3(x, y, z, seed=seed)
    leaf2 = value_noise3(x * 2.1 + 5.3, y * 2.1, z * 2.1, seed=np.asarray(seed) + 1)
    clump = fbm3(x * 0.15, y * 0.15, z * 0.15, seed=np.asarray(seed) + 2, octaves=2)
    lit = _smoothstep(0.52 - 0.1 / sharp, 0.52 + 0.1 / sharp, 0.6 * leaf + 0.4 * leaf2)
    factor = (0.7 + 1.0 * clump**2) * (0.35 + 0.95 * lit)
    jit = np.stack(
        [leaf - 0.5, leaf2 - 0.5, value_noise3(x, z, y, seed=np.asarray(seed) + 3) - 0.5], axis=1
    )
    return factor.astype(np.float64), jit.astype(np.float64) * 2.2


@dataclass(frozen=True, eq=False)
class _Background:
    depth: F64  # ray parameter (z-depth), inf for sky
    kind: I64  # 0 ground, 1 far canopy, 2 sky
    radiance_sky: F64  # (m, 3) for sky pixels (others 0)
    albedo: F64  # (m, 3)
    normal_w: F64  # (m, 3)
    ir: F64  # (m,)


def _background(scene: Scene, d_world: F64, eye: F64) -> _Background:
    bg = scene.background
    light = scene.lighting
    m = d_world.shape[0]
    dn = d_world / _rownorm(d_world)
    with np.errstate(divide="ignore", invalid="ignore"):
        tg = np.where(d_world[:, 2] < -1e-9, -eye[2] / d_world[:, 2], np.inf)
        nf = np.asarray(bg.far_normal, dtype=np.float64)
        denom = d_world @ nf
        tf = np.where(denom < -1e-9, ((np.asarray(bg.far_point_m) - eye) @ nf) / denom, np.inf)
    tf = np.where(tf > 0, tf, np.inf)
    tangent = np.cross(_UP, nf)
    tangent /= max(float(np.linalg.norm(tangent)), 1e-9)
    pf = eye + np.where(np.isfinite(tf), tf, 0.0)[:, None] * d_world
    hcoord = (pf - np.asarray(bg.far_point_m)) @ tangent
    seed = bg.texture_seed
    on_wall = np.isfinite(tf)
    top = np.full(m, -np.inf)
    in_canopy = np.zeros(m, dtype=bool)
    if on_wall.any():
        hw = hcoord[on_wall]
        zw = pf[on_wall, 2]
        # the skyline depends on the horizontal coordinate only: sample it in 1D and interpolate
        hs = np.linspace(float(hw.min()) - 0.01, float(hw.max()) + 0.01, 1024)
        line = bg.canopy_top_m + bg.canopy_top_var_m * 2.0 * (
            fbm2(hs * 0.9, np.zeros_like(hs), seed=seed + 3, octaves=5) - 0.5
        )
        top_w = np.interp(hw, hs, line)
        top[on_wall] = top_w
        near_top = zw > top_w - 0.9
        gaps = np.zeros(hw.size)
        if near_top.any():
            depth_in = np.clip((top_w[near_top] - zw[near_top]) / 0.9, 0.0, 1.0)
            gaps[near_top] = (
                fbm2(hw[near_top] * 9.0, zw[near_top] * 9.0, seed=seed + 4, octaves=3)
                - 0.25 * depth_in
            )
        in_canopy[on_wall] = (zw < top_w) & ~((gaps > 0.6) & near_top)
    tf = np.where(in_canopy, tf, np.inf)
    kind = np.full(m, 2, dtype=np.int64)
    kind = np.where(tf < tg, 1, np.where(np.isfinite(tg), 0, 2))
    t = np.where(kind == 1, tf, np.where(kind == 0, tg, np.inf))
    albedo = np.zeros((m, 3))
    normal = np.zeros((m, 3))
    ir = np.zeros(m)
    # ground: grass with soil patches
    gsel = kind == 0
    if gsel.any():
        pg = eye + tg[gsel, None] * d_world[gsel]
        soil = _smoothstep(
            0.55, 0.75, fbm2(pg[:, 0] * 1.3, pg[:, 1] * 1.3, seed=seed + 1, octaves=2)
        )
        blades = value_noise2(pg[:, 0] * 260.0, pg[:, 1] * 260.0, seed=seed + 2)
        mid = fbm2(pg[:, 0] * 14.0, pg[:, 1] * 14.0, seed=seed + 5, octaves=2)
        grass = np.asarray(bg.ground_albedo_rgb) * (0.45 + 0.6 * blades + 0.4 * mid)[:, None]
        dirt = np.asarray(bg.soil_albedo_rgb) * (0.75 + 0.5 * mid)[:, None]
        albedo[gsel] = grass * (1 - soil)[:, None] + dirt * soil[:, None]
        normal[gsel] = _UP
        ir[gsel] = 0.30
    csel = kind == 1
    if csel.any():
        hc = hcoord[csel]
        zc = pf[csel, 2]
        clump = fbm2(hc * 2.5, zc * 2.5, seed=seed + 6, octaves=3)
        fine = value_noise2(hc * 16.0, zc * 16.0, seed=seed + 7)
        finer = value_noise2(hc * 41.0, zc * 41.0, seed=seed + 8)
        shade = (0.35 + 1.3 * clump**2) * (0.55 + 0.35 * fine + 0.25 * finer)
        col = np.asarray(bg.canopy_albedo_rgb) * shade[:, None]
        albedo[csel] = col
        normal[csel] = nf
        ir[csel] = 0.35
    # sky
    sky = np.zeros((m, 3))
    ssel = kind == 2
    if ssel.any():
        ds = dn[ssel]
        elev = np.clip(ds[:, 2], 0.0, 1.0)
        zen = np.asarray(light.sky_zenith_rgb)
        hor = np.asarray(light.sky_horizon_rgb)
        w = np.power(elev, 0.55)[:, None]
        col = hor * (1 - w) + zen * w
        s = np.asarray(light.sun_direction)
        cosang = np.clip(ds @ s, -1.0, 1.0)
        glow = light.sun_glow * (np.exp((cosang - 1.0) * 60.0) + 0.2 * np.exp((cosang - 1.0) * 5.0))
        col = col + glow[:, None] * np.asarray(light.sun_rgb)
        disk = cosang > np.cos(np.radians(0.8))
        col[disk] = 8.0
        # clouds: a noise layer on a plane above
        with np.errstate(divide="ignore", invalid="ignore"):
            cx = ds[:, 0] / np.maximum(ds[:, 2], 0.08)
            cy = ds[:, 1] / np.maximum(ds[:, 2], 0.08)
        cloud = fbm2(cx * 2.2, cy * 2.2, seed=seed + 11, octaves=3)
        if light.name == "cloudy":
            col = col * (0.82 + 0.35 * cloud)[:, None]
        else:
            wisp = _smoothstep(0.56, 0.8, cloud) * 0.6
            col = (
                col * (1 - wisp)[:, None]
                + (np.asarray(light.sky_horizon_rgb) * 1.1) * wisp[:, None]
            )
        sky[ssel] = col
    return _Background(depth=t, kind=kind, radiance_sky=sky, albedo=albedo, normal_w=normal, ir=ir)


def _ambient_occlusion(z: F64, f_px: float) -> F64:
    """Screen-space occlusion of the sky light: surfaces well behind their neighbourhood's nearest
    surface are inside the canopy and get less ambient light (1 = open)."""
    zz = np.where(np.isfinite(z), z, 50.0).astype(np.float32)
    h, w = zz.shape
    finite = np.isfinite(z)
    med = float(np.median(z[finite])) if finite.any() else 1.0
    radius = int(np.clip(f_px * 0.10 / max(med, 0.05) / 4.0, 1, 40))
    small = cv2.resize(zz, (max(1, w // 4), max(1, h // 4)), interpolation=cv2.INTER_AREA)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    near = cv2.erode(small, kernel)
    near = cv2.GaussianBlur(near, (0, 0), max(radius / 2.0, 0.5))
    near_full = cv2.resize(near, (w, h), interpolation=cv2.INTER_LINEAR)
    gap = np.maximum(zz - near_full, 0.0)
    out: F64 = (0.3 + 0.7 * np.exp(-gap / 0.15)).astype(np.float64)
    return out


def render_view(
    scene: Scene,
    *,
    world_from_camera: Transform,
    view: int,
    noise: bool,
    tab_world: rc.PrimTables,
    mats: Materials,
    shadows: ShadowMap | None,
) -> ViewBuffers:
    """Render one camera of ``scene`` (``view`` picks independent noise streams)."""
    sensor = scene.sensor
    k = sensor.intrinsics
    width, height = k.width, k.height
    r_wc = np.asarray(world_from_camera.rotation)
    eye = np.asarray(world_from_camera.translation_m)
    r_cw = r_wc.T
    tab = tab_world.transformed(r_cw, -r_cw @ eye)
    grid = rc.PerspectiveGrid(k.fx, k.fy, k.cx, k.cy, width, height)
    hits = rc.cast(tab, grid)
    t = hits.t.ravel()
    gid = hits.gid.ravel()
    npx = width * height
    uu = np.tile(np.arange(width), height)
    vv = np.repeat(np.arange(height), width)
    dcam = np.stack([grid.xn[uu], grid.yn[vv], np.ones(npx)], axis=1)

    light = scene.lighting
    s_cam = r_cw @ np.asarray(light.sun_direction, dtype=np.float64)
    up_cam = r_cw @ _UP
    sun = np.asarray(light.sun_rgb)
    amb = np.asarray(light.ambient_rgb)

    radiance = np.zeros((npx, 3))
    normals = np.zeros((npx, 3))
    albedo_ir = np.zeros(npx)
    zdepth = np.where(gid >= 0, t, np.inf)

    # ---- background ------------------------------------------------------------------------------
    bsel = np.flatnonzero(gid < 0)
    back = _background(scene, dcam[bsel] @ r_wc.T, eye)
    zdepth[bsel] = back.depth
    # ---- primitives ------------------------------------------------------------------------------
    psel = np.flatnonzero(gid >= 0)
    g = gid[psel]
    kinds = tab.kind[g]
    loc = tab.local[g]
    dp = dcam[psel]
    p_cam = t[psel, None] * dp
    nrm = np.zeros((psel.size, 3))
    alb = np.zeros((psel.size, 3))
    trans = np.zeros(psel.size)
    gloss = np.zeros(psel.size)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        fsel = kinds == rc.KIND_SPHEROID
        if fsel.any():
            nrm[fsel], alb[fsel] = _fruit_surface(tab, mats, loc[fsel], p_cam[fsel])
            gloss[fsel] = 1.0
        lsel = kinds == rc.KIND_LEAF
        if lsel.any():
            n_l, a_l, upper = _leaf_surface(tab, mats, g[lsel], loc[lsel], p_cam[lsel], dp[lsel])
            nrm[lsel], alb[lsel] = n_l, a_l
            trans[lsel] = 0.45
            gloss[lsel] = np.where(upper, 1.0, 0.25)
        csel = kinds == rc.KIND_CAPSULE
        if csel.any():
            n_c, a_c = _branch_surface(tab, mats, g[csel], loc[csel], p_cam[csel])
            nrm[csel], alb[csel] = n_c, a_c
            gloss[csel] = 1.0
        esel = kinds == rc.KIND_ELLIPSOID
        if esel.any():
            n_e = rc.normals_ellipsoid(tab, loc[esel], p_cam[esel])
            fac, jit = _foliage(p_cam[esel] @ r_wc.T + eye, mats.seed[g[esel]], mats.bump[g[esel]])
            n_e = n_e + jit @ r_wc  # world jitter → camera frame
            nrm[esel] = n_e / _rownorm(n_e)
            alb[esel] = mats.albedo[g[esel]] * fac[:, None]
            trans[esel] = 0.2
            gloss[esel] = 0.4
    # geometric normals facing the camera, for depth/IR
    normals[psel] = nrm
    normals[bsel] = (back.normal_w @ r_wc) * (back.kind != 2)[:, None]
    albedo_ir[psel] = mats.ir[g]
    albedo_ir[bsel] = back.ir

    # ---- lighting --------------------------------------------------------------------------------
    zimg = zdepth.reshape(height, width)
    ao = _ambient_occlusion(zimg, k.fx).ravel()
    if shadows is not None:
        p_world = p_cam @ r_wc.T + eye
        lit = shadows.lit(p_world, g)
    else:
        lit = np.ones(psel.size)
    ndl = nrm @ s_cam
    ndu = nrm @ up_cam
    hemi = (0.55 + 0.45 * ndu) * ao[psel] * np.where(kinds == rc.KIND_ELLIPSOID, 0.8, 1.0)
    diffuse = sun[None, :] * (np.maximum(ndl, 0.0) * lit)[:, None] + amb[None, :] * hemi[:, None]
    through = sun[None, :] * (np.maximum(-ndl, 0.0) * lit * trans)[:, None]
    through = through * np.array([0.85, 1.15, 0.35])
    col = alb * diffuse + alb * through
    vdir = -dp / _rownorm(dp)
    half = vdir + s_cam[None, :]
    half /= np.maximum(_rownorm(half), 1e-9)
    ndh = np.einsum("ij,ij->i", nrm, half)
    # Blinn–Phong, evaluated only where it is not negligible (n·h > 0.7)
    shiny = np.flatnonzero((ndh > 0.7) & (ndl > 0) & (lit > 0))
    if shiny.size:
        gs = g[shiny]
        spec = mats.spec[gs] * gloss[shiny] * np.power(ndh[shiny], mats.shin[gs]) * lit[shiny]
        col[shiny] += spec[:, None] * sun[None, :]
    # sky reflection gloss (fresnel-ish rim) on fruit
    fr = np.flatnonzero(kinds == rc.KIND_SPHEROID)
    if fr.size:
        x = 1.0 - np.clip(np.einsum("ij,ij->i", nrm[fr], vdir[fr]), 0, 1)
        x2 = x * x
        col[fr] += (x2 * x2 * mats.spec[g[fr]] * 0.2)[:, None] * amb[None, :]
    radiance[psel] = col
    # background shading
    ground_canopy = back.kind != 2
    if ground_canopy.any():
        gsel = bsel[ground_canopy]
        nb = back.normal_w[ground_canopy]
        pb = eye + back.depth[ground_canopy, None] * (dcam[gsel] @ r_wc.T)
        if shadows is not None:
            lit_b = shadows.lit(pb, np.full(gsel.size, -2, dtype=np.int64))
        else:
            lit_b = np.ones(gsel.size)
        is_canopy = back.kind[ground_canopy] == 1
        ndl_b = np.maximum(nb @ np.asarray(light.sun_direction), 0.0)
        ndl_b = np.where(is_canopy, 0.35 + 0.3 * ndl_b, ndl_b)
        diff_b = sun[None, :] * (ndl_b * lit_b)[:, None] + amb[None, :] * 0.9
        radiance[gsel] = back.albedo[ground_canopy] * diff_b
    radiance[bsel[~ground_canopy]] = back.radiance_sky[~ground_canopy]

    # ---- sensor ----------------------------------------------------------------------------------
    rng_color = np.random.default_rng([scene.seed, 13, view])
    rng_depth = np.random.default_rng([scene.seed, 11, view])
    rng_ir = np.random.default_rng([scene.seed, 12, view])
    color = color_sensor(
        radiance.reshape(height, width, 3), sensor, rng_color, exposure=light.exposure, noise=noise
    )
    dnorm = np.linalg.norm(dcam, axis=1)
    cos_view = np.abs(np.einsum("ij,ij->i", normals, dcam)) / dnorm
    cos_img = cos_view.reshape(height, width)
    depth = None
    ir = None
    if sensor.kind == "rgbd" and sensor.has_depth:
        depth = depth_sensor(zimg, cos_img, sensor, rng_depth, noise=noise)
    if sensor.kind == "rgbd" and sensor.has_ir:
        ir = ir_sensor(
            (zdepth * dnorm).reshape(height, width),
            cos_img,
            albedo_ir.reshape(height, width),
            sensor,
            rng_ir,
            noise=noise,
        )

    # ---- labels ----------------------------------------------------------------------------------
    inst = (gid + 1).astype(np.int32)
    sem = np.where(gid >= 0, tab.class_id[np.maximum(gid, 0)], 0).astype(np.int32)
    n_f = tab.gid_sph.size
    visible = np.bincount(gid[gid >= 0], minlength=tab.n)[:n_f].astype(np.int64)
    alone = np.bincount(hits.fruit_k, minlength=n_f).astype(np.int64)
    stem_of = tab.stem_of_fruit[hits.fruit_k] if n_f else np.zeros(0, dtype=np.int64)
    own = (gid[hits.fruit_pix] == stem_of) & (stem_of >= 0)
    behind_stem = np.bincount(hits.fruit_k[own], minlength=n_f).astype(np.int64)
    fu = hits.fruit_pix % width
    fv = hits.fruit_pix // width
    edge = (fu == 0) | (fv == 0) | (fu == width - 1) | (fv == height - 1)
    truncated = np.bincount(hits.fruit_k[edge], minlength=n_f) > 0
    z_true = np.where(np.isfinite(zdepth), zdepth, np.nan).astype(np.float32)
    return ViewBuffers(
        color_rgb=color,
        depth_m=depth,
        ir=ir,
        depth_true_m=z_true.reshape(height, width),
        instance_id=inst.reshape(height, width),
        semantic=sem.reshape(height, width),
        normals=normals.reshape(height, width, 3).astype(np.float32),
        visible_px=visible,
        unoccluded_px=alone - behind_stem,
        truncated=truncated[:n_f],
        world_from_camera=world_from_camera,
        tables=tab,
    )


# =================================================================================================
# ground truth
# =================================================================================================
TRUTH_COLUMNS = (
    "label",
    "fruit_index",
    "variety",
    "diameter_polar_mm",
    "diameter_equatorial_mm",
    "visible_fraction",
    "occluded",
    "truncated",
    "visible_area_px",
    "unoccluded_area_px",
    "center_m",
    "stem_direction",
    "picking_point_m",
)
"""Data columns of the ground-truth :class:`~pomona.core.Detections` of synthetic frames."""


def truth_from_view(
    scene: Scene, vb: ViewBuffers, *, depth_m: NDArray[np.float32] | None
) -> tuple[Detections, tuple[Fruit, ...]]:
    """Ground-truth detections (visible masks) and 3D fruits (camera frame) of one view."""
    h, w = vb.instance_id.shape
    vf = vb.visible_fraction
    keep = np.flatnonzero(vb.visible_px > 0)
    r_cw = np.asarray(vb.world_from_camera.rotation).T
    eye = np.asarray(vb.world_from_camera.translation_m)
    masks = vb.instance_id[None, :, :] == (keep + 1)[:, None, None].astype(np.int32)
    centers = vb.tables.sph_c[keep] if keep.size else np.zeros((0, 3))
    axes = vb.tables.sph_a[keep] if keep.size else np.zeros((0, 3))
    picks = np.zeros((keep.size, 3))
    fruits: list[Fruit] = []
    for j, i in enumerate(keep):
        spec = scene.fruits[int(i)]
        if spec.stem is not None:
            picks[j] = r_cw @ (np.asarray(spec.stem.picking_point_m) - eye)
        else:
            picks[j] = centers[j] + axes[j] * spec.radius_polar_m
    data = {
        "label": np.array([f"f{int(i)}" for i in keep], dtype=str).reshape(-1),
        "fruit_index": keep.astype(np.int64),
        "variety": np.array([scene.fruits[int(i)].variety for i in keep], dtype=str).reshape(-1),
        "diameter_polar_mm": np.array(
            [scene.fruits[int(i)].diameter_polar_mm for i in keep], dtype=np.float64
        ),
        "diameter_equatorial_mm": np.array(
            [scene.fruits[int(i)].diameter_equatorial_mm for i in keep], dtype=np.float64
        ),
        "visible_fraction": vf[keep].astype(np.float64),
        "occluded": (vf[keep] < OCCLUDED_BELOW),
        "truncated": vb.truncated[keep].astype(bool),
        "visible_area_px": vb.visible_px[keep].astype(np.int64),
        "unoccluded_area_px": vb.unoccluded_px[keep].astype(np.int64),
        "center_m": centers.astype(np.float64).reshape(-1, 3),
        "stem_direction": axes.astype(np.float64).reshape(-1, 3),
        "picking_point_m": picks.reshape(-1, 3),
    }
    if keep.size:
        truth = Detections.from_masks(masks, data=data, class_names=("fruit",))
    else:
        truth = Detections(
            np.zeros((0, 4)),
            masks=np.zeros((0, h, w), dtype=bool),
            data=data,
            class_names=("fruit",),
        )
    for j, i in enumerate(keep):
        spec = scene.fruits[int(i)]
        flags = []
        if vf[i] < OCCLUDED_BELOW:
            flags.append("occluded")
        if vb.truncated[i]:
            flags.append("truncated")
        valid = 0 if depth_m is None else int(np.isfinite(depth_m[masks[j]]).sum())
        fruits.append(
            Fruit(
                fruit_id=j,
                center_m=centers[j],
                diameter_polar_mm=spec.diameter_polar_mm,
                diameter_equatorial_mm=spec.diameter_equatorial_mm,
                picking_point_m=picks[j],
                stem_direction=axes[j],
                box_xyxy_px=truth.xyxy_px[j],
                class_name="fruit",
                label=f"f{int(i)}",
                quality=FruitQuality(
                    valid_depth_count=valid,
                    visible_fraction=float(min(vf[i], 1.0)),
                    flags=tuple(flags),
                ),
                method="synth",
            )
        )
    return truth, tuple(fruits)


# =================================================================================================
# public entry points
# =================================================================================================
@dataclass(frozen=True, eq=False)
class Rendered:
    """A rendered RGB-D frame with its ground truth and the renderer's buffers."""

    frame: LabeledFrame
    buffers: ViewBuffers

    @property
    def instance_id(self) -> NDArray[np.int32]:
        return self.buffers.instance_id

    @property
    def depth_true_m(self) -> NDArray[np.float32]:
        return self.buffers.depth_true_m


def _source(scene: Scene) -> dict[str, str]:
    return {
        "generator": "pomona.synth",
        "preset": scene.preset,
        "seed": str(scene.seed),
        "sensor": scene.sensor.name,
        "lighting": scene.lighting.name,
        **{f"param.{k}": v for k, v in scene.params},
    }


def render(scene: Scene, *, noise: bool = True) -> Rendered:
    """Render the scene's (left) camera: the labelled frame plus the renderer's buffers.

    Args:
        scene: what to render.
        noise: False renders ideal sensors (no depth noise, quantisation, holes or dropout; no
            colour or IR noise). Depth is still NaN outside the sensor's range.
    """
    tab_world = rc.pack_scene(scene)
    mats = materials(scene)
    k = scene.sensor.intrinsics
    shadows = shadow_map(scene, tab_world, resolution=shadow_resolution(k.width, k.height))
    vb = render_view(
        scene,
        world_from_camera=scene.camera_pose,
        view=0,
        noise=noise,
        tab_world=tab_world,
        mats=mats,
        shadows=shadows,
    )
    truth, fruits = truth_from_view(scene, vb, depth_m=vb.depth_m)
    frame = RGBDFrame(
        vb.color_rgb,
        vb.depth_m,
        k,
        ir=vb.ir,
        frame_id=scene.frame_id or f"{scene.preset}-{scene.seed}",
    )
    labeled = LabeledFrame(
        frame=frame,
        truth=truth,
        fruits=fruits,
        semantic=vb.semantic,
        semantic_names=SEMANTIC_CLASSES,
        camera_pose=scene.camera_pose,
        source=_source(scene),
    )
    return Rendered(frame=labeled, buffers=vb)


def render_rgbd(scene: Scene, *, noise: bool = True) -> LabeledFrame:
    """Render ``scene`` into a :class:`~pomona.core.LabeledFrame`: colour, registered depth and IR
    (as the sensor provides), ground-truth fruit detections with visible masks, 3D fruits in the
    camera frame, the semantic class map and the camera pose (``world_from_camera``).

    Keyword-only ``noise=False`` gives ideal sensor images."""
    return render(scene, noise=noise).frame
