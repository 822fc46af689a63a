"""Close-shot fruit recognition from depth alone by depth-sphere cutting (000 §3).

Steps (000 Fig. 8), each a pure function here:

1. :func:`range_gate`: keep valid depth in the close-shot range 160–700 mm (000 §3.3.4, §5.2(2)).
   The gate acts on z (the sensor's depth, measured from the focal plane as 000 §3.1 says).
2. :func:`remove_thin_branches`: morphological opening with a disc as wide as the thickest
   branch to remove ("fine column" point clouds, 000 §3.3.2), sized in millimetres at the median
   depth of the gated points.
3. :func:`cluster_aggregates`: connected components of the gated image, cut at depth jumps, i.e.
   unconnected point-cloud aggregates (000 §3.3.2).
4. :func:`split_isolated`: isolated (≤ N0 points) vs adhered aggregates (000 §3.3.2).
5. :func:`closest_point`: the closest point A of an aggregate, ``A = P(min D, θ, φ)`` (eq. 1).
6. :func:`cut_band`: the intersection curve of the depth sphere of radius ``R_C = R_A + L``
   (eq. 2): the aggregate's points whose distance D lies within ``curve_width_mm / 2`` of R_C.
   ``cut_mode="sphere"`` uses the ray length ``r = z·‖((u−cx)/fx, (v−cy)/fy, 1)‖`` (a true sphere
   centred on the optical centre); ``"plane"`` uses z itself, which is what cutting the raw depth
   image "without any conversion" (000 §3.1) really does: a plane parallel to the focal plane.
7. :func:`curve_domains`: connected domains of the intersection curve with pixel count and
   eccentricity (the ellipse with the same second central moments, as MATLAB ``regionprops``).
8. :func:`double_threshold`: 000 eq. 6, ``E ≤ E0`` and ``A_N ≥ A(N0)``.
9. Adhered aggregates are cut successively with increasing L (:func:`successive_cuts`) and the
   curves of one object, nested circles with nearly the same centre, are merged (000 §3.3.3).

Each recognised curve becomes one fruit: a sphere is fitted to the aggregate's points around it,
which gives the 3D centre, the radius estimate and the fruit's visible mask.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Literal, overload

import cv2
import numpy as np
from numpy.typing import NDArray

from pomona.core.camera import CameraIntrinsics
from pomona.core.detections import Detections
from pomona.core.frames import RGBDFrame
from pomona.depthsphere.arcs import (
    ArcFeatures,
    ArcTest,
    arc_features,
    arc_passes,
    fit_fruit_sphere,
    silhouette_fractions,
)
from pomona.errors import InputError, describe_array

__all__ = [
    "PAPER_PARAMS",
    "AggregateInfo",
    "CurveDomain",
    "DepthSphereDebug",
    "DepthSphereParams",
    "closest_point",
    "cluster_aggregates",
    "curve_domains",
    "cut_band",
    "cut_distance_m",
    "double_threshold",
    "eccentricity_from_moments",
    "improved_params",
    "range_gate",
    "recognise",
    "recognise_frame",
    "remove_thin_branches",
    "split_isolated",
    "successive_cuts",
    "successive_params",
]

CutMode = Literal["sphere", "plane"]
CurveTest = Literal["eccentricity", "arc"]
F32 = NDArray[np.float32]
F64 = NDArray[np.float64]
B = NDArray[np.bool_]
I32 = NDArray[np.int32]


@dataclass(frozen=True, slots=True)
class DepthSphereParams:
    """Parameters of depth-sphere recognition. Defaults follow 000 where it gives a value; the
    others are assumptions, marked so (000 gives no number for N0, E0 or A(N0)).

    Args:
        range_m: close-shot range gate on z, 160–700 mm (000 §3.3.4).
        cut_mode: ``"plane"`` (default: z, what 000 computes, since it cuts the F200's depth,
            "the distance between the detected point and the focal plane", without conversion,
            §3.1) or ``"sphere"`` (ray length: the true depth sphere centred on the sensor that
            000's figures draw).
        cutting_depth_mm: cutting depth L (eq. 2); 5 mm is Table 2's value for the Jiangxinzhou
            tangerine, the paper's main variety. Use :func:`~pomona.depthsphere.cutting.
            paper_cutting_depth_mm` for the others.
        curve_width_mm: thickness of the intersection curve in D (assumed: 2 mm, two 1-mm depth
            steps of the F200's millimetre depth).
        e0: eccentricity threshold E0 of eq. 6. Assumed 0.90: the eccentricity of a half circle is
            √(1 − (1/2 − 4/π²)/(1/2)) = 0.900, so E ≤ 0.90 accepts the "incomplete intersection
            curve (≥ 50 %)" of 000 §4.1 and rejects flatter arcs and lines (leaves).
        min_curve_px: pixel threshold A(N0) of eq. 6 as a fixed number, or None (default) for
            000 §4.1's rule: "according to Formula (5), the depth points of the double
            thresholding of the incomplete intersection curve (≥ 50 %) can be determined", i.e.
            ``A = incomplete_fraction · N1(fruit_radius_mm, L, R_A)`` with N1 from eq. 5 for
            this camera at the aggregate's closest distance R_A (k_a = 0.8).
        fruit_radius_mm: the fruit radius R of that rule (27.5 mm: Jiangxinzhou tangerine,
            equatorial diameter 55.0 mm, Table 2).
        incomplete_fraction: the "≥ 50 %" of the rule.
        curve: ``"contour"`` (the one-pixel curve where the sphere crosses the surface, what
            eq. 4 counts) or ``"band"`` (points within ``curve_width_mm`` of the sphere).
        n0_points: N0, aggregates with more points are adhered (assumed 20 000: an isolated
            fruit at 200–500 mm covers 2 000–20 000 pixels of the F200).
        jump_mm: depth step between neighbouring pixels that separates aggregates (assumed).
        jump_footprints: ... or this many pixel footprints z/f, whichever is larger (assumed).
        branch_width_mm: opening width for thin-branch removal (assumed 8 mm).
        min_aggregate_px: aggregates smaller than this are dropped (assumed).
        successive_step_mm: step of the successive cuts of adhered aggregates (default: the
            curve width, so the curves tile the aggregate's depth range).
        max_cut_depth_mm: the successive cuts stop this far behind the closest point (assumed).
        max_cut_radius_factor: when set, the successive cuts stop already at this many fruit
            radii (``fruit_radius_mm``) behind the closest point, if that is less than
            ``max_cut_depth_mm`` (not in 000; see :func:`improved_params`): a fruit's curves
            lie within 2R of its own nearest point (eq. 3 gives R_C' = 0 at L = 2R).
        merge_fraction: curves whose centres are closer than this × the larger curve radius are
            merged as one object (000 §3.3.3 "special position relations"; assumed 0.5).
        max_circle_rms: a passing curve is placed (merged, turned into a fruit) only if a circle
            fits it to this RMS fraction of its radius (assumed 0.25).
        radius_range_mm: when set, a fruit whose fitted radius is outside is dropped (not in
            000; see :func:`improved_params`).
        all_successive: cut every aggregate successively, isolated ones too (not in 000).
        curve_test: ``"eccentricity"`` (000 eq. 6, the default) or ``"arc"`` (not in 000,
            :mod:`~pomona.depthsphere.arcs`): a curve domain passes if a circle fits its pixels
            (after trimming outliers) over at least ``arc.min_span_deg`` and that circle is no
            larger than a fruit of ``max_arc_radius_factor × fruit_radius_mm`` can cut (eq. 3);
            each passing group of arcs is then verified by a sphere fit to the surface around
            it (radius within ``sphere_radius_range × fruit_radius_mm``, RMS ≤
            ``max_sphere_rms_mm``). A(N0) and E0 are not used in this mode.
        arc: thresholds of the arc test.
        max_arc_radius_factor: see ``curve_test``.
        sphere_radius_range: see ``curve_test`` (factors of ``fruit_radius_mm``).
        max_sphere_rms_mm: see ``curve_test``.
        max_sphere_rms_fraction: arc test only: when set, the sphere's RMS residual must also
            be at most this fraction of its fitted radius (not in 000; see
            :func:`improved_params`). A curled leaf bent into a cylinder or saddle that a sphere
            roughly fits gives a small sphere with a large relative misfit (on the synthetic
            isolated leaves RMS/radius 0.06–0.10, fruit ≤ 0.07 even under serious occlusion).
        max_see_through: arc test only: the largest fraction of the fitted sphere's silhouette
            (its inner ``see_through_shrink`` × radius disc) seen more than
            ``see_through_tol_mm`` behind its surface
            (:func:`~pomona.depthsphere.arcs.see_through_fraction`).
        see_through_tol_mm: see ``max_see_through``.
        see_through_shrink: see ``max_see_through``.
        max_invalid_fraction: arc test only: the largest fraction of the fitted sphere's
            silhouette (inner 90 %) without depth; a fruit facing the sensor inside the range
            returns depth over nearly all of it, occluder shadows and holes are small, while a
            sphere fitted to a curved isolated leaf has the empty background inside it.
        sparse_support: arc test only: when set to (fraction, rms_fraction), a sphere whose
            silhouette is more than ``fraction`` without depth (see ``max_invalid_fraction``)
            must fit within ``rms_fraction`` × its radius (not in 000; see
            :func:`improved_params`): curved leaves that pass the other tests are sparse (the
            backdrop shows inside the would-be fruit) and misfit (RMS/radius ≥ 0.063 on the
            synthetic leaves), sparse fruit under occlusion fit well (≤ 0.03).
        min_arcs: arc test only: a fruit needs arcs from at least this many successive cuts
            merged into it (concentric arcs, 000 §3.3.3's "special position relations").
    """

    range_m: tuple[float, float] = (0.16, 0.70)
    cut_mode: CutMode = "plane"
    cutting_depth_mm: float = 5.0
    curve_width_mm: float = 2.0
    e0: float = 0.90
    min_curve_px: int | None = None
    fruit_radius_mm: float = 27.5
    incomplete_fraction: float = 0.5
    curve: Literal["contour", "band"] = "contour"
    n0_points: int = 20_000
    jump_mm: float = 6.0
    jump_footprints: float = 6.0
    branch_width_mm: float = 8.0
    min_aggregate_px: int = 150
    successive_step_mm: float | None = None
    max_cut_depth_mm: float = 120.0
    max_cut_radius_factor: float | None = None
    merge_fraction: float = 0.5
    max_circle_rms: float = 0.25
    radius_range_mm: tuple[float, float] | None = None
    all_successive: bool = False
    curve_test: CurveTest = "eccentricity"
    arc: ArcTest = field(default_factory=ArcTest)
    max_arc_radius_factor: float = 1.3
    sphere_radius_range: tuple[float, float] = (0.6, 1.6)
    max_sphere_rms_mm: float = 2.0
    max_sphere_rms_fraction: float | None = None
    sparse_support: tuple[float, float] | None = None
    max_see_through: float = 0.03
    see_through_tol_mm: float = 4.0
    see_through_shrink: float = 0.6
    max_invalid_fraction: float = 0.3
    min_arcs: int = 2

    def __post_init__(self) -> None:
        lo, hi = (float(x) for x in self.range_m)
        if not (0 < lo < hi):
            raise InputError(
                "DepthSphereParams.range_m", "0 < min < max metres", repr(self.range_m)
            )
        if self.cut_mode not in ("sphere", "plane"):
            raise InputError("DepthSphereParams.cut_mode", "'sphere' or 'plane'", self.cut_mode)
        for name in ("cutting_depth_mm", "curve_width_mm", "max_cut_depth_mm"):
            v = float(getattr(self, name))
            if not math.isfinite(v) or v <= 0:
                raise InputError(f"DepthSphereParams.{name}", "a number > 0", repr(v))
        if self.curve_test not in ("eccentricity", "arc"):
            raise InputError(
                "DepthSphereParams.curve_test", "'eccentricity' or 'arc'", repr(self.curve_test)
            )
        if not 0 < float(self.e0) <= 1:
            raise InputError("DepthSphereParams.e0", "0 < E0 <= 1", repr(self.e0))

    @property
    def step_mm(self) -> float:
        return float(self.successive_step_mm or self.curve_width_mm)


PAPER_PARAMS = DepthSphereParams()
"""000's method with the paper's values (and the stated assumptions where it has none)."""


def improved_params(base: DepthSphereParams = PAPER_PARAMS) -> DepthSphereParams:
    """The improved variant (beyond 000, measured by ``pomona eval depthsphere``): every
    aggregate is cut successively (an isolated-looking aggregate may hide a fruit behind a leaf
    or a second fruit) and the curves are tested as arcs, not by eq. 6 (``curve_test="arc"``,
    :mod:`~pomona.depthsphere.arcs`): a partial intersection curve is accepted if it is an arc
    of a circle a fruit of the expected size can cut, seen in at least two successive cuts, and
    the sphere fitted around it has a fruit's radius, fits the surface and is opaque (nothing
    seen behind it) and supported by depth over its silhouette, and whose misfit is small for
    its size (RMS ≤ 0.075 × radius, which rejects curled leaves). The successive cuts stop 2R of
    the variety behind the aggregate's closest point (a fruit's curves end 2R behind its own
    front, eq. 3), not at ``max_cut_depth_mm``; a sparsely supported sphere must fit within
    0.06 R (``sparse_support``)."""
    return replace(
        base,
        all_successive=True,
        curve_test="arc",
        max_cut_radius_factor=2.0,
        max_sphere_rms_fraction=0.075,
        sparse_support=(0.12, 0.06),
    )


def successive_params(base: DepthSphereParams = PAPER_PARAMS) -> DepthSphereParams:
    """The earlier improvement, kept for comparison: every aggregate cut successively and a
    15–60 mm radius prior on the fitted sphere, with 000's eq. 6 test unchanged."""
    return replace(base, all_successive=True, radius_range_mm=(15.0, 60.0))


# =================================================================================================
# steps
# =================================================================================================
@functools.lru_cache(maxsize=8)
def _ray_norm(intr: CameraIntrinsics) -> F32:
    u = (np.arange(intr.width, dtype=np.float64) - intr.cx) / intr.fx
    v = (np.arange(intr.height, dtype=np.float64) - intr.cy) / intr.fy
    norm = np.sqrt(1.0 + u[None, :] ** 2 + v[:, None] ** 2).astype(np.float32)
    norm.setflags(write=False)
    return norm


def _check_inputs(depth_m: Any, intrinsics: Any, name: str = "depth_m") -> F32:
    if intrinsics is None:
        raise InputError(f"{name} intrinsics", "camera intrinsics", "None")
    if not isinstance(intrinsics, CameraIntrinsics):
        raise InputError(f"{name} intrinsics", "CameraIntrinsics", type(intrinsics).__name__)
    depth = np.asarray(depth_m)
    if depth.ndim != 2 or depth.dtype.kind != "f":
        raise InputError(name, "float z-depth in metres of shape (H, W)", describe_array(depth))
    if depth.shape != intrinsics.shape_hw:
        raise InputError(
            name, f"shape {intrinsics.shape_hw} like the intrinsics", describe_array(depth)
        )
    depth = depth.astype(np.float32, copy=False)
    if not np.isfinite(depth).any():
        raise InputError(name, "at least one valid depth pixel", "all pixels invalid")
    return depth


def range_gate(depth_m: F32, *, range_m: tuple[float, float] = (0.16, 0.70)) -> B:
    """Pixels with valid z inside the close-shot range (000 §3.3.4, first step of Fig. 8)."""
    with np.errstate(invalid="ignore"):
        out: B = (depth_m >= range_m[0]) & (depth_m <= range_m[1])
    return out


def cut_distance_m(depth_m: F32, intrinsics: CameraIntrinsics, *, mode: CutMode) -> F32:
    """The distance D that the depth sphere cuts: ray length (``"sphere"``) or z (``"plane"``)."""
    if mode == "plane":
        return depth_m
    out: F32 = np.multiply(depth_m, _ray_norm(intrinsics), dtype=np.float32)
    return out


def remove_thin_branches(mask: B, *, width_px: float) -> B:
    """Morphological opening with a disc of ``width_px``: structures thinner than it (branches,
    twigs, stems, leaf margins) go, fruit and leaf blades stay (000 §3.3.2)."""
    k = round(width_px)
    if k < 2:
        return mask
    k += 1 - k % 2
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
    opened = cv2.morphologyEx(mask.view(np.uint8), cv2.MORPH_OPEN, kernel)
    out: B = opened.astype(bool)
    return out


def _window(mask: B, *, pad: int) -> tuple[int, int, int, int]:
    """``(v0, v1, u0, u1)``: the bounding box of ``mask`` grown by ``pad`` pixels, clipped to
    the image (a 1×1 window for an empty mask)."""
    x, y, bw, bh = cv2.boundingRect(mask.view(np.uint8))
    if bw == 0 or bh == 0:
        return 0, 1, 0, 1
    h, w = mask.shape
    return max(y - pad, 0), min(y + bh + pad, h), max(x - pad, 0), min(x + bw + pad, w)


def _components_z(
    depth_m: F32,
    mask: B,
    *,
    fx_px: float,
    jump_mm: float,
    jump_footprints: float,
    min_points: int,
) -> tuple[I32, NDArray[np.int64], NDArray[np.int64], NDArray[np.intp], NDArray[np.int32], F32]:
    """:func:`_components`, the flat indices of the labelled pixels with their labels, and z on
    the labelled pixels, 0 elsewhere (the input of :func:`neighbour_max_distance` for plane
    cuts)."""
    z = np.where(mask, depth_m, np.float32(0.0)).astype(np.float32, copy=False)
    thr = z * np.float32(jump_footprints / fx_px)
    np.maximum(thr, np.float32(jump_mm / 1000.0), out=thr)
    dx = cv2.absdiff(z[:, 1:], z[:, :-1]) > thr[:, 1:]
    dx &= mask[:, 1:]
    dx &= mask[:, :-1]
    dy = cv2.absdiff(z[1:, :], z[:-1, :]) > thr[1:, :]
    dy &= mask[1:, :]
    dy &= mask[:-1, :]
    fg = mask.copy()
    np.logical_not(dx, out=dx)
    np.logical_not(dy, out=dy)
    fg[:, 1:] &= dx
    fg[:, :-1] &= dx
    fg[1:, :] &= dy
    fg[:-1, :] &= dy
    # labels only (OpenCV's statistics cost 5× the labelling); areas by one bincount
    n, labels = cv2.connectedComponents(fg.view(np.uint8), connectivity=4, ltype=cv2.CV_32S)
    fg_idx = np.flatnonzero(fg)
    fg_lab = labels.reshape(-1)[fg_idx]
    areas = np.bincount(fg_lab, minlength=n)  # 0: background
    keep = np.flatnonzero(areas >= min_points)
    keep = keep[keep > 0].astype(np.int64)
    np.logical_not(fg, out=fg)
    z[fg] = 0.0
    lab_fg: NDArray[np.int32] = np.asarray(fg_lab, dtype=np.int32)
    return np.asarray(labels, dtype=np.int32), areas.astype(np.int64), keep, fg_idx, lab_fg, z


def _components(
    depth_m: F32,
    mask: B,
    *,
    fx_px: float,
    jump_mm: float,
    jump_footprints: float,
    min_points: int,
) -> tuple[I32, NDArray[np.int64], NDArray[np.int64]]:
    """cv2 labels, the pixel count of every label and the ids of the components kept (see
    cluster_aggregates)."""
    labels, areas, keep, _, _, _ = _components_z(
        depth_m,
        mask,
        fx_px=fx_px,
        jump_mm=jump_mm,
        jump_footprints=jump_footprints,
        min_points=min_points,
    )
    return labels, areas, keep


def cluster_aggregates(
    depth_m: F32,
    mask: B,
    *,
    fx_px: float,
    jump_mm: float = 6.0,
    jump_footprints: float = 6.0,
    min_points: int = 150,
) -> tuple[I32, int]:
    """Unconnected point-cloud aggregates (000 §3.3.2): 4-connected components of ``mask`` with
    pixels at a depth jump to a neighbour (more than ``max(jump_mm, jump_footprints·z/f)``)
    removed. Components under ``min_points`` are dropped.

    Returns:
        (labels, n): (H, W) int32 labels 1..n, 0 for no aggregate.
    """
    labels, areas, keep = _components(
        depth_m,
        mask,
        fx_px=fx_px,
        jump_mm=jump_mm,
        jump_footprints=jump_footprints,
        min_points=min_points,
    )
    remap = np.zeros(areas.size, dtype=np.int32)
    remap[keep] = np.arange(1, keep.size + 1, dtype=np.int32)
    out: I32 = remap[labels]
    return out, int(keep.size)


def split_isolated(point_counts: NDArray[np.integer[Any]], *, n0: int) -> B:
    """True for isolated aggregates (≤ N0 points), False for adhered ones (000 §3.3.2)."""
    out: B = np.asarray(point_counts) <= n0
    return out


def closest_point(distance: F32 | F64) -> tuple[int, float]:
    """Index and distance of the closest point A of an aggregate's distances (000 eq. 1)."""
    i = int(np.argmin(distance))
    return i, float(distance[i])


def cut_band(distance: F32 | F64, *, radius: float, width: float) -> B:
    """The intersection curve with the depth sphere of radius R_C (eq. 2): distances within
    ``width / 2`` of it."""
    out: B = np.abs(distance - radius) <= width / 2
    return out


def eccentricity_from_moments(mu20: F64, mu02: F64, mu11: F64) -> F64:
    """Eccentricity of the ellipse with these second central moments (per pixel, MATLAB's
    ``regionprops`` convention incl. its 1/12 pixel term): 0 for a circle, → 1 for a line."""
    a = mu20 + 1 / 12
    c = mu02 + 1 / 12
    common = np.sqrt(((a - c) / 2) ** 2 + mu11**2)
    lam1 = (a + c) / 2 + common
    lam2 = (a + c) / 2 - common
    out: F64 = np.sqrt(np.clip(1 - lam2 / np.maximum(lam1, 1e-12), 0.0, 1.0))
    return out


@dataclass(frozen=True, slots=True)
class CurveDomain:
    """One connected domain of an intersection curve, with its eq. 6 features and circle fit."""

    cut_radius_m: float
    cut_depth_mm: float
    pixel_count: int
    eccentricity: float
    centroid_px: tuple[float, float]
    circle_px: tuple[float, float, float]
    circle_rms_px: float
    passed: bool
    us: NDArray[np.int32] = field(repr=False)
    vs: NDArray[np.int32] = field(repr=False)
    span_deg: float = float("nan")
    """Angular span of the fitted circle the curve covers (arc test only)."""


def _fit_circle(us: F64, vs: F64) -> tuple[tuple[float, float, float], float]:
    """Algebraic (Kåsa) circle fit: (centre u, centre v, radius) in pixels and the RMS radial
    residual."""
    mu, mv = float(us.mean()), float(vs.mean())
    x, y = us - mu, vs - mv
    a = np.column_stack([x, y, np.ones_like(x)])
    b = x * x + y * y
    sol, *_ = np.linalg.lstsq(a, b, rcond=None)
    cu, cv = sol[0] / 2, sol[1] / 2
    r = math.sqrt(max(float(sol[2] + cu * cu + cv * cv), 0.0))
    rms = float(np.sqrt(np.mean((np.hypot(x - cu, y - cv) - r) ** 2)))
    return (float(cu + mu), float(cv + mv), r), rms


def curve_domains(
    us: NDArray[np.int32],
    vs: NDArray[np.int32],
    *,
    e0: float,
    min_px: int,
    cut_radius_m: float = 0.0,
    cut_depth_mm: float = 0.0,
    arc: ArcTest | None = None,
    max_radius_px: float = math.inf,
) -> list[CurveDomain]:
    """8-connected domains of the curve pixels ``(us, vs)`` with pixel count A_N, eccentricity E
    and whether they pass eq. 6 (:func:`double_threshold`).

    With ``arc`` the domains are tested as arcs instead (:func:`~pomona.depthsphere.arcs.
    arc_passes`, circles up to ``max_radius_px``); a passing domain then keeps only its inlier
    pixels, with their count as ``pixel_count``, and ``min_px``/``e0`` are not used."""
    if us.size == 0:
        return []
    u0, v0 = int(us.min()), int(vs.min())
    w, h = int(us.max()) - u0 + 1, int(vs.max()) - v0 + 1
    img = np.zeros((h, w), dtype=np.uint8)
    lu, lv = us - u0, vs - v0
    img[lv, lu] = 1
    n, labels = cv2.connectedComponents(img, connectivity=8, ltype=cv2.CV_32S)
    lab = labels[lv, lu]
    cnt = np.bincount(lab, minlength=n).astype(np.float64)
    fu, fv = lu.astype(np.float64), lv.astype(np.float64)
    su = np.bincount(lab, fu, n)
    sv = np.bincount(lab, fv, n)
    suu = np.bincount(lab, fu * fu, n)
    svv = np.bincount(lab, fv * fv, n)
    suv = np.bincount(lab, fu * fv, n)
    safe = np.maximum(cnt, 1)
    mu, mv = su / safe, sv / safe
    ecc = eccentricity_from_moments(
        suu / safe - mu * mu, svv / safe - mv * mv, suv / safe - mu * mv
    )
    if arc is not None:
        return _arc_domains(
            np.asarray(lab, dtype=np.int32),
            lu,
            lv,
            us,
            vs,
            n,
            cnt,
            ecc,
            mu,
            mv,
            (u0, v0),
            arc,
            max_radius_px,
            cut_radius_m,
            cut_depth_mm,
        )
    ok = double_threshold(ecc, cnt, e0=e0, min_px=min_px)
    out = []
    order = np.argsort(lab, kind="stable")
    bounds = np.searchsorted(lab[order], np.arange(n + 1))
    for k in range(1, n):
        if cnt[k] < max(min_px, 6) and not ok[k]:
            continue
        idx = order[bounds[k] : bounds[k + 1]]
        du, dv = us[idx], vs[idx]
        if ok[k]:
            circle, rms = _fit_circle(du.astype(np.float64), dv.astype(np.float64))
        else:
            circle, rms = (float(mu[k] + u0), float(mv[k] + v0), 0.0), 0.0
        out.append(
            CurveDomain(
                cut_radius_m=cut_radius_m,
                cut_depth_mm=cut_depth_mm,
                pixel_count=int(cnt[k]),
                eccentricity=float(ecc[k]),
                centroid_px=(float(mu[k] + u0), float(mv[k] + v0)),
                circle_px=circle,
                circle_rms_px=rms,
                passed=bool(ok[k]),
                us=du,
                vs=dv,
            )
        )
    return out


def _arc_domains(
    lab: NDArray[np.int32],
    lu: NDArray[np.int32],
    lv: NDArray[np.int32],
    us: NDArray[np.int32],
    vs: NDArray[np.int32],
    n: int,
    cnt: F64,
    ecc: F64,
    mu: F64,
    mv: F64,
    origin: tuple[int, int],
    arc: ArcTest,
    max_radius_px: float,
    cut_radius_m: float,
    cut_depth_mm: float,
) -> list[CurveDomain]:
    """The arc-test branch of :func:`curve_domains` (domains under ``arc.min_px`` pixels are
    dropped)."""
    u0, v0 = origin
    big = cnt >= max(arc.min_px, 6)
    big[0] = False
    if not big.any():
        return []
    keep = big[lab]
    sl, su, sv = lab[keep].astype(np.intp), lu[keep], lv[keep]
    feats = arc_features(
        sl, su.astype(np.float64), sv.astype(np.float64), n, inlier_px=arc.inlier_px
    )
    ok = arc_passes(feats, arc, max_radius_px=max_radius_px)
    gu, gv = us[keep], vs[keep]
    order = np.argsort(sl, kind="stable")
    bounds = np.searchsorted(sl[order], np.arange(n + 1))
    out = []
    for k in np.flatnonzero(big):
        idx = order[bounds[k] : bounds[k + 1]]
        if ok[k]:
            idx = idx[feats.inlier[idx]]
        out.append(
            CurveDomain(
                cut_radius_m=cut_radius_m,
                cut_depth_mm=cut_depth_mm,
                pixel_count=int(feats.n_inliers[k]) if ok[k] else int(cnt[k]),
                eccentricity=float(ecc[k]),
                centroid_px=(float(mu[k] + u0), float(mv[k] + v0)),
                circle_px=(
                    float(feats.center_u[k] + u0),
                    float(feats.center_v[k] + v0),
                    float(feats.radius_px[k]),
                ),
                circle_rms_px=float(feats.rms_px[k]),
                passed=bool(ok[k]),
                us=gu[idx],
                vs=gv[idx],
                span_deg=float(feats.span_deg[k]),
            )
        )
    return out


def double_threshold(
    eccentricity: F64, pixel_count: F64, *, e0: float = 0.90, min_px: int = 25
) -> B:
    """000 eq. 6: a curve domain is a fruit's if ``E ≤ E0`` and ``A_N ≥ A(N0)``."""
    out: B = (eccentricity <= e0) & (pixel_count >= min_px)
    return out


def neighbour_max_distance(distance: F32, labels: I32) -> F32:
    """For each pixel, the largest D among itself and its 4-neighbours in an aggregate (0 if
    none).

    A pixel p lies on the intersection curve of the depth sphere of radius R_C when
    ``D_p ≤ R_C < max D(neighbours)``: the sphere passes between p and a neighbour, so the curve is
    the one-pixel contour of the cap ``D ≤ R_C`` inside the aggregate (:func:`contour_pixels`).
    Aggregates are 4-connected components, so 4-neighbours that are both labelled share the label
    and one max filter over the labelled pixels serves every aggregate."""
    d = np.where(labels > 0, distance, np.float32(0.0)).astype(np.float32, copy=False)
    out: F32 = np.asarray(cv2.dilate(d, _CROSS), dtype=np.float32)
    return out


_CROSS = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))


def contour_pixels(distance: F32, neighbour_max: F32, *, radius: float) -> B:
    """The one-pixel intersection curve of the depth sphere of radius R_C (eq. 2): points inside
    the sphere with a neighbour outside it. Its length in pixels is what eq. 4 counts (N1)."""
    out: B = (distance <= radius) & (neighbour_max > radius)
    return out


def successive_cuts(
    us: NDArray[np.int32],
    vs: NDArray[np.int32],
    distance: F32,
    *,
    r_a: float,
    first_depth_m: float,
    step_m: float,
    width_m: float,
    max_depth_m: float,
    e0: float,
    min_px: int | Callable[[float], int],
    neighbour_max: F32 | None = None,
    arc: ArcTest | None = None,
    max_radius_px: Callable[[float], float] | None = None,
    keep_failed: bool = True,
) -> list[CurveDomain]:
    """Cut an aggregate's points with depth spheres of radius ``R_A + L``, ``R_A + L + step`` …
    up to ``R_A + max_depth`` (000 §3.3.3, Fig. 7c) and return every curve domain. With a single
    cut (``max_depth ≤ first_depth``) this is the isolated-aggregate case.

    The curve of a cut is the one-pixel contour (:func:`contour_pixels`) when ``neighbour_max``
    is given, else the band ``|D − R_C| ≤ width / 2`` (:func:`cut_band`). ``min_px`` is A(N0),
    a number or a function of the cut's depth-sphere radius R_C (metres). With ``arc`` the
    domains get the arc test (:func:`curve_domains`), circles up to ``max_radius_px(R_C)``;
    ``keep_failed=False`` then returns only the passing domains (faster)."""

    def cut_domains(k: int, rc: float, part: NDArray[np.intp]) -> list[CurveDomain]:
        """The curve domains of cut ``k`` (radius ``rc``) on the points ``part``."""
        a_min = min_px(rc) if callable(min_px) else int(min_px)
        if part.size < a_min:
            return []
        return curve_domains(
            us[part],
            vs[part],
            e0=e0,
            min_px=a_min,
            cut_radius_m=rc,
            cut_depth_mm=(first_depth_m + k * step_m) * 1000,
            arc=arc,
            max_radius_px=math.inf if max_radius_px is None else max_radius_px(rc),
        )

    out: list[CurveDomain] = []
    n_cuts = max(math.floor((max_depth_m - first_depth_m) / step_m + 1e-9) + 1, 1)
    d_max = float(distance.max())
    if neighbour_max is not None and n_cuts > 1:
        # every pixel is on the curves of the cuts R_C with D ≤ R_C < max D(neighbours): list
        # (pixel, cut) pairs once instead of testing every pixel at every cut
        base = r_a + first_depth_m
        lo = np.maximum(np.ceil((distance.astype(np.float64) - base) / step_m), 0)
        hi = np.minimum(np.ceil((neighbour_max.astype(np.float64) - base) / step_m) - 1, n_cuts - 1)
        reps = np.maximum(hi - lo + 1, 0).astype(np.int64)
        src = np.flatnonzero(reps)
        if src.size == 0:
            return out
        reps_s = reps[src]
        pix = np.repeat(src, reps_s)
        start = np.repeat(np.cumsum(reps_s) - reps_s, reps_s)
        ks = np.repeat(lo[src].astype(np.int64), reps_s) + (np.arange(pix.size) - start)
        order = np.argsort(ks, kind="stable")
        pix, ks = pix[order], ks[order]
        bounds = np.searchsorted(ks, np.arange(n_cuts + 1))
        if arc is not None:
            cuts = [
                (
                    base + k * step_m,
                    (first_depth_m + k * step_m) * 1000,
                    pix[bounds[k] : bounds[k + 1]],
                )
                for k in range(n_cuts)
                if bounds[k + 1] - bounds[k] >= arc.min_px
            ]
            return _arc_domains_batch(us, vs, cuts, arc, max_radius_px, keep_failed=keep_failed)
        for k in range(n_cuts):
            part = pix[bounds[k] : bounds[k + 1]]
            if part.size:
                out.extend(cut_domains(k, base + k * step_m, part))
        return out
    for k in range(n_cuts):
        rc = r_a + first_depth_m + k * step_m
        if rc > d_max:
            break
        if neighbour_max is not None:
            on = contour_pixels(distance, neighbour_max, radius=rc)
        else:
            on = cut_band(distance, radius=rc, width=width_m)
        out.extend(cut_domains(k, rc, np.flatnonzero(on)))
    return out


def _domain_features(
    lab: NDArray[np.intp],
    us: NDArray[np.int32],
    vs: NDArray[np.int32],
    m: int,
    arc: ArcTest,
) -> tuple[F64, F64, F64, F64, ArcFeatures]:
    """Pixel count, centroid (u, v), eccentricity (eq. 6) and arc features of ``m`` curve
    domains, the pixels ``(us, vs)`` labelled ``lab`` (0..m−1)."""
    fu = us.astype(np.float64)
    fv = vs.astype(np.float64)
    c = np.bincount(lab, minlength=m).astype(np.float64)
    mu = np.bincount(lab, fu, m) / c
    mv = np.bincount(lab, fv, m) / c
    du, dv = fu - mu[lab], fv - mv[lab]
    ecc = eccentricity_from_moments(
        np.bincount(lab, du * du, m) / c,
        np.bincount(lab, dv * dv, m) / c,
        np.bincount(lab, du * dv, m) / c,
    )
    return c, mu, mv, ecc, arc_features(lab, fu, fv, m, inlier_px=arc.inlier_px)


def _curve_domains(
    lab: NDArray[np.intp],
    pix: NDArray[np.int64],
    us: NDArray[np.int32],
    vs: NDArray[np.int32],
    count: F64,
    mu: F64,
    mv: F64,
    ecc: F64,
    feats: ArcFeatures,
    ok: NDArray[np.bool_],
    cut_radius_m: F64,
    cut_depth_mm: F64,
    *,
    keep_failed: bool,
) -> list[tuple[int, CurveDomain]]:
    """``(k, CurveDomain)`` of the domains ``k`` (all, or the passing ones unless
    ``keep_failed``) from :func:`_domain_features` and :func:`arc_passes`; a passing domain keeps
    its arc's inliers only. ``pix`` indexes ``us``/``vs`` for each labelled pixel."""
    m = int(count.size)
    order = np.argsort(lab, kind="stable")
    bounds = np.searchsorted(lab[order], np.arange(m + 1)).tolist()
    # Python floats once per array (float(x[k]) per domain is the slow part here)
    rc_l, l_mm_l, ecc_l = cut_radius_m.tolist(), cut_depth_mm.tolist(), ecc.tolist()
    mu_l, mv_l, cnt_l = mu.tolist(), mv.tolist(), count.astype(np.int64).tolist()
    cu_l, cv_l, r_l = feats.center_u.tolist(), feats.center_v.tolist(), feats.radius_px.tolist()
    rms_l, span_l = feats.rms_px.tolist(), feats.span_deg.tolist()
    n_in_l, ok_l = feats.n_inliers.astype(np.int64).tolist(), ok.tolist()
    out: list[tuple[int, CurveDomain]] = []
    for k in range(m) if keep_failed else np.flatnonzero(ok).tolist():
        idx = order[bounds[k] : bounds[k + 1]]
        if ok_l[k]:
            idx = idx[feats.inlier[idx]]
        sel = pix[idx]
        out.append(
            (
                k,
                CurveDomain(
                    cut_radius_m=rc_l[k],
                    cut_depth_mm=l_mm_l[k],
                    pixel_count=n_in_l[k] if ok_l[k] else cnt_l[k],
                    eccentricity=ecc_l[k],
                    centroid_px=(mu_l[k], mv_l[k]),
                    circle_px=(cu_l[k], cv_l[k], r_l[k]),
                    circle_rms_px=rms_l[k],
                    passed=ok_l[k],
                    us=us[sel],
                    vs=vs[sel],
                    span_deg=span_l[k],
                ),
            )
        )
    return out


def _arc_domains_batch(
    us: NDArray[np.int32],
    vs: NDArray[np.int32],
    cuts: list[tuple[float, float, NDArray[np.intp]]],
    arc: ArcTest,
    max_radius_px: Callable[[float], float] | None,
    *,
    keep_failed: bool = True,
) -> list[CurveDomain]:
    """:func:`curve_domains` with the arc test for many cuts at once: the 8-connected domains of
    each cut ``(R_C, L_mm, pixel indices)`` are labelled per cut, and the arc features of all of
    them computed in one vectorised pass (same result as cut by cut)."""
    if not cuts:
        return []
    # label all cuts in one image: cut k's bounding box is tiled at its own column offset, one
    # blank column apart, so 8-connected domains never join across cuts and the labels come
    # out in raster order within each cut (as labelling cut by cut)
    sizes = np.array([c[2].size for c in cuts], dtype=np.int64)
    gpix = np.concatenate([c[2] for c in cuts])
    starts = np.zeros(sizes.size, dtype=np.int64)
    starts[1:] = np.cumsum(sizes)[:-1]
    cid = np.repeat(np.arange(sizes.size), sizes)
    pu, pv = us[gpix], vs[gpix]
    u0 = np.minimum.reduceat(pu, starts)
    v0 = np.minimum.reduceat(pv, starts)
    tw = np.maximum.reduceat(pu, starts) - u0 + 2
    th = np.maximum.reduceat(pv, starts) - v0 + 1
    off = np.zeros(sizes.size, dtype=np.int64)
    off[1:] = np.cumsum(tw)[:-1]
    x = pu - u0[cid] + off[cid]
    y = pv - v0[cid]
    img = np.zeros((int(th.max()), int(tw.sum())), dtype=np.uint8)
    img[y, x] = 1
    n_lab, lab_img = cv2.connectedComponents(img, connectivity=8, ltype=cv2.CV_32S)
    offset = n_lab - 1
    if offset == 0:
        return []
    glab = np.asarray(lab_img[y, x], dtype=np.int64) - 1
    gcut = np.zeros(offset, dtype=np.int64)
    gcut[glab] = cid
    cnt = np.bincount(glab, minlength=offset)
    big = cnt >= max(arc.min_px, 6)
    if not big.any():
        return []
    remap = np.cumsum(big) - 1
    keep = big[glab]
    lab = remap[glab[keep]].astype(np.intp)
    pix = gpix[keep]
    m = int(big.sum())
    label_cut = gcut[big]
    c, mu, mv, ecc, feats = _domain_features(lab, us[pix], vs[pix], m, arc)
    rmax = np.array(
        [math.inf if max_radius_px is None else max_radius_px(cuts[k][0]) for k in label_cut]
    )
    ok = arc_passes(feats, arc, max_radius_px=rmax)
    rc = np.array([cuts[k][0] for k in label_cut.tolist()], dtype=np.float64)
    l_mm = np.array([cuts[k][1] for k in label_cut.tolist()], dtype=np.float64)
    out = [
        d
        for _, d in _curve_domains(
            lab, pix, us, vs, c, mu, mv, ecc, feats, ok, rc, l_mm, keep_failed=keep_failed
        )
    ]
    out.sort(key=lambda d: d.cut_depth_mm)
    return out


def _label_tiles(
    pu: NDArray[np.int64], pv: NDArray[np.int64], t_start: NDArray[np.intp], tix: NDArray[np.intp]
) -> tuple[int, NDArray[np.int64]]:
    """8-connected domains of many pixel sets ("tiles") at once: the pixels ``(pu, pv)``, tile
    after tile (tile ``tix[i]``, starting at ``t_start``), are drawn into one image, each tile
    moved from its bounding box into a shelf of tiles (tallest first), one blank column and at
    least one blank row from the others, and labelled by one ``cv2.connectedComponents``.

    Domains never join across tiles, and within a tile the labels come in the order that
    labelling the tile alone gives: OpenCV's 8-connected labelling scans 2×2 blocks, so every
    shelf starts on an even row (a tile starting on an odd row can order two domains that start
    on neighbouring rows the other way round).

    Returns:
        (number of domains n, the domain 0..n−1 of each pixel).
    """
    tu0 = np.minimum.reduceat(pu, t_start)
    tv0 = np.minimum.reduceat(pv, t_start)
    tw = np.maximum.reduceat(pu, t_start) - tu0 + 2  # one blank column after each tile
    th = np.maximum.reduceat(pv, t_start) - tv0 + 1
    n_t = int(t_start.size)
    by_h = np.argsort(-th, kind="stable")
    cum = np.cumsum(tw[by_h]) - tw[by_h]
    shelf_w = max(int(tw.max()), int(2.0 * math.sqrt(float((tw * (th + 1)).sum()))))
    shelf = cum // shelf_w
    first = np.flatnonzero(np.r_[True, shelf[1:] != shelf[:-1]])
    shelf_h = th[by_h][first] + 1
    shelf_h += shelf_h % 2  # even heights: every shelf starts on an even row
    shelf_y = np.cumsum(shelf_h) - shelf_h
    sid = np.repeat(np.arange(first.size), np.diff(np.r_[first, by_h.size]))
    xoff = np.empty(n_t, dtype=np.int64)
    yoff = np.empty(n_t, dtype=np.int64)
    xoff[by_h] = cum - cum[first][sid]
    yoff[by_h] = shelf_y[sid]
    x = pu - tu0[tix] + xoff[tix]
    y = pv - tv0[tix] + yoff[tix]
    img = np.zeros((int(shelf_h.sum()), int((xoff + tw).max())), dtype=np.uint8)
    img[y, x] = 1
    n_lab, lab_img = cv2.connectedComponents(img, connectivity=8, ltype=cv2.CV_32S)
    return int(n_lab) - 1, np.asarray(lab_img[y, x], dtype=np.int64) - 1


def _arc_domains_all(
    us: NDArray[np.int32],
    vs: NDArray[np.int32],
    distance: F32,
    neighbour_max: F32,
    seg_start: NDArray[np.int64],
    n_cuts: NDArray[np.int64],
    *,
    first_depth_m: float,
    step_m: float,
    arc: ArcTest,
    r_max_m: float,
    fx_px: float,
    keep_failed: bool,
) -> list[list[CurveDomain]]:
    """:func:`successive_cuts` with contour curves and the arc test for every aggregate of a
    frame at once: the same domains, in the same order, as cutting aggregate by aggregate.

    Args:
        us, vs, distance, neighbour_max: every aggregate's pixels (full-frame pixel
            coordinates), distance D and the largest D of its 4-neighbourhood, aggregate after
            aggregate (aggregate ``a`` is ``seg_start[a]:seg_start[a + 1]``).
        n_cuts: cuts of each aggregate (all > 1).
        r_max_m: the largest circle a fruit can cut (eq. 3), metres; the pixel bound at a cut of
            radius R_C is ``r_max_m · f / R_C`` as in :func:`recognise`.

    Returns:
        Per aggregate, its curve domains (only the passing ones unless ``keep_failed``).
    """
    n_agg = int(seg_start.size - 1)
    out: list[list[CurveDomain]] = [[] for _ in range(n_agg)]
    seg = np.repeat(np.arange(n_agg, dtype=np.int64), np.diff(seg_start))
    r_a = np.minimum.reduceat(distance, seg_start[:-1]).astype(np.float64)  # closest point A
    base = r_a + first_depth_m
    b_pix = base[seg]
    # every pixel is on the curves of the cuts R_C with D ≤ R_C < max D(neighbours)
    lo = np.maximum(np.ceil((distance.astype(np.float64) - b_pix) / step_m), 0)
    hi = np.minimum(
        np.ceil((neighbour_max.astype(np.float64) - b_pix) / step_m) - 1, n_cuts[seg] - 1
    )
    reps = np.maximum(hi - lo + 1, 0).astype(np.int64)
    src = np.flatnonzero(reps)
    if src.size == 0:
        return out
    reps_s = reps[src]
    pix = np.repeat(src, reps_s)
    start = np.repeat(np.cumsum(reps_s) - reps_s, reps_s)
    ks = np.repeat(lo[src].astype(np.int64), reps_s) + (np.arange(pix.size) - start)
    nc = int(n_cuts.max())
    tile = seg[pix] * nc + ks  # one tile per (aggregate, cut)
    n_tiles = n_agg * nc
    tile_px = np.bincount(tile, minlength=n_tiles)
    use = tile_px[tile] >= arc.min_px  # smaller cuts hold no arc
    pix, tile = pix[use], tile[use]
    if pix.size == 0:
        return out
    key = tile.astype(np.uint16) if n_tiles <= 1 << 16 else tile
    order = np.argsort(key, kind="stable")  # by tile, each tile's pixels in raster order
    pix, tile = pix[order], tile[order]
    t_start = np.flatnonzero(np.r_[True, tile[1:] != tile[:-1]])
    t_id = tile[t_start]
    n_t = int(t_start.size)
    t_size = np.diff(np.r_[t_start, tile.size])
    tix = np.repeat(np.arange(n_t), t_size)
    pu, pv = us[pix].astype(np.int64), vs[pix].astype(np.int64)
    n_lab, glab = _label_tiles(pu, pv, t_start, tix)
    if n_lab == 0:
        return out
    gtile = np.zeros(n_lab, dtype=np.int64)
    gtile[glab] = tix
    cnt = np.bincount(glab, minlength=n_lab)
    big = np.flatnonzero(cnt >= max(arc.min_px, 6))
    if big.size == 0:
        return out
    # domains ordered by tile (aggregate, then cut), then label (raster order in the tile)
    dom = big[np.lexsort((big, gtile[big]))]
    m = int(dom.size)
    remap = np.full(n_lab, -1, dtype=np.int64)
    remap[dom] = np.arange(m)
    lab_all = remap[glab]
    keep = lab_all >= 0
    lab = lab_all[keep].astype(np.intp)
    dpix = pix[keep]
    d_tile = t_id[gtile[dom]]
    d_agg = d_tile // nc
    d_k = d_tile % nc
    c, mu, mv, ecc, feats = _domain_features(lab, us[dpix], vs[dpix], m, arc)
    rc = base[d_agg] + d_k.astype(np.float64) * step_m
    rmax = r_max_m * fx_px / rc
    ok = arc_passes(feats, arc, max_radius_px=rmax)
    l_mm = (first_depth_m + d_k.astype(np.float64) * step_m) * 1000
    agg_l = d_agg.tolist()
    for k, curve in _curve_domains(
        lab, dpix, us, vs, c, mu, mv, ecc, feats, ok, rc, l_mm, keep_failed=keep_failed
    ):
        out[agg_l[k]].append(curve)
    return out


def _merge(domains: list[CurveDomain], frac: float, max_rms: float) -> list[list[CurveDomain]]:
    """Group the passing curves of one object (000 §3.3.3 "special position relations"): taken
    in order of cutting depth, a curve joins the first group whose first curve has nearly the
    same centre (closer than ``frac`` × the larger radius), else it starts a group. Curves that
    are no circle (RMS radial residual over ``max_rms`` × radius, e.g. two fruits' curves joined
    into a figure eight) cannot be placed and are left out."""
    good = [
        d
        for d in domains
        if d.passed and d.circle_px[2] > 0 and d.circle_rms_px <= max_rms * d.circle_px[2]
    ]
    good.sort(key=lambda d: d.cut_depth_mm)
    groups: list[list[CurveDomain]] = []
    for d in good:
        u, v, r = d.circle_px
        for g in groups:
            u0, v0, r0 = g[0].circle_px
            if math.hypot(u - u0, v - v0) <= frac * max(r, r0, 1.0):
                g.append(d)
                break
        else:
            groups.append([d])
    return groups


def _fit_sphere(p: F64) -> tuple[F64, float]:
    a = np.column_stack([2 * p, np.ones(len(p))])
    b = np.einsum("ij,ij->i", p, p)
    sol, *_ = np.linalg.lstsq(a, b, rcond=None)
    c = sol[:3]
    r2 = float(sol[3] + c @ c)
    return c, math.sqrt(max(r2, 0.0))


@dataclass(frozen=True, slots=True)
class _Fruit:
    mask_idx: NDArray[np.intp]
    center_px: tuple[float, float]
    radius_px: float
    center_m: F64
    radius_mm: float
    eccentricity: float
    curve_px: int
    n_curves: int
    cut_depth_mm: float
    aggregate: int


def _fruit_from_group(
    group: list[CurveDomain],
    pts: F64,
    dist: F32,
    us: NDArray[np.int32],
    vs: NDArray[np.int32],
    intr: CameraIntrinsics,
    aggregate: int,
) -> _Fruit | None:
    best = max(group, key=lambda d: d.circle_px[2])
    cu, cv, r_px = best.circle_px
    rc = best.cut_radius_m
    # cap: aggregate points inside the curve and in front of the cut
    inside = ((us - cu) ** 2 + (vs - cv) ** 2 <= (r_px + 1.0) ** 2) & (dist <= rc + 1e-3)
    if inside.sum() < 6:
        return None
    front = float(dist[inside].min())
    depth_in = max(rc - front, 1e-3)
    r_ring_m = r_px * rc / intr.fx
    radius = (r_ring_m**2 + depth_in**2) / (2 * depth_in)  # inverse of eq. 3 (plane limit)
    radius = float(np.clip(radius, 0.01, 0.08))
    ray = np.array([(cu - intr.cx) / intr.fx, (cv - intr.cy) / intr.fy, 1.0])
    ray /= np.linalg.norm(ray)
    centre = ray * (front + radius)
    sel = np.zeros(len(us), dtype=bool)
    for _ in range(3):
        d = np.linalg.norm(pts - centre, axis=1)
        tol = max(0.003, 0.15 * radius)
        sel = np.abs(d - radius) < tol
        if sel.sum() < 12:
            break
        c_new, r_new = _fit_sphere(pts[sel])
        if not (0.005 < r_new < 0.12) or np.linalg.norm(c_new - centre) > radius:
            break
        centre, radius = c_new, r_new
    d = np.linalg.norm(pts - centre, axis=1)
    sel = np.abs(d - radius) < max(0.003, 0.15 * radius)
    if sel.sum() < 6:
        sel = inside
    z = float(centre[2])
    cpx = (
        float(intr.fx * centre[0] / z + intr.cx) if z > 0 else cu,
        float(intr.fy * centre[1] / z + intr.cy) if z > 0 else cv,
    )
    return _Fruit(
        mask_idx=np.flatnonzero(sel),
        center_px=cpx,
        radius_px=float(intr.fx * radius / max(z, 1e-6)),
        center_m=centre,
        radius_mm=radius * 1000,
        eccentricity=min(g.eccentricity for g in group),
        curve_px=sum(g.pixel_count for g in group),
        n_curves=len(group),
        cut_depth_mm=best.cut_depth_mm,
        aggregate=aggregate,
    )


def _fruit_from_arcs(
    group: list[CurveDomain],
    pts: F64,
    us: NDArray[np.int32],
    vs: NDArray[np.int32],
    intr: CameraIntrinsics,
    aggregate: int,
    p: DepthSphereParams,
    depth: F32,
) -> _Fruit | None:
    """The arc test's fruit: a sphere fitted to the surface around the group's largest arc
    (:func:`~pomona.depthsphere.arcs.fit_fruit_sphere`) must have a fruit's radius and fit."""
    if len(group) < p.min_arcs:
        return None
    best = max(group, key=lambda d: d.circle_px[2])
    expected = p.fruit_radius_mm / 1000
    z_cut = best.cut_radius_m
    if p.cut_mode == "sphere":  # the circle's plane lies a little in front of R_C
        z_cut = best.cut_radius_m / float(
            np.hypot(
                1.0,
                np.hypot(
                    (best.circle_px[0] - intr.cx) / intr.fx, (best.circle_px[1] - intr.cy) / intr.fy
                ),
            )
        )
    fit = fit_fruit_sphere(
        pts,
        us,
        vs,
        circle_px=best.circle_px,
        cut_z_m=z_cut,
        expected_radius_m=expected,
        intrinsics=intr,
    )
    if fit is None:
        return None
    lo, hi = p.sphere_radius_range
    if not (lo * expected <= fit.radius_m <= hi * expected):
        return None
    if fit.rms_m * 1000 > p.max_sphere_rms_mm:
        return None
    if (
        p.max_sphere_rms_fraction is not None
        and fit.rms_m > p.max_sphere_rms_fraction * fit.radius_m
    ):
        return None
    st, empty = silhouette_fractions(
        depth,
        intr,
        fit.center_m,
        fit.radius_m,
        shrink=p.see_through_shrink,
        tol_m=p.see_through_tol_mm / 1000,
        invalid_shrink=0.9,
    )
    if st > p.max_see_through:
        return None
    if empty > p.max_invalid_fraction:
        return None
    if p.sparse_support is not None:
        sparse, frac = p.sparse_support
        if empty > sparse and fit.rms_m > frac * fit.radius_m:
            return None
    c = fit.center_m
    z = float(c[2])
    return _Fruit(
        mask_idx=fit.inliers,
        center_px=(float(intr.fx * c[0] / z + intr.cx), float(intr.fy * c[1] / z + intr.cy)),
        radius_px=float(intr.fx * fit.radius_m / z),
        center_m=c,
        radius_mm=fit.radius_m * 1000,
        eccentricity=min(g.eccentricity for g in group),
        curve_px=sum(g.pixel_count for g in group),
        n_curves=len(group),
        cut_depth_mm=best.cut_depth_mm,
        aggregate=aggregate,
    )


def _pixel_threshold(p: DepthSphereParams, intr: CameraIntrinsics) -> int | Callable[[float], int]:
    """A(N0) of eq. 6: fixed, or ``incomplete_fraction · N1`` of eq. 5 at the cut (000 §4.1)."""
    if p.min_curve_px is not None:
        return int(p.min_curve_px)
    from pomona.depthsphere.cutting import curve_points_n1

    fov = intr.fov_deg
    cut_mm = p.cutting_depth_mm

    @functools.lru_cache(maxsize=4096)
    def rule_mm(rc_um: int) -> int:
        ra_mm = max(rc_um / 1000 - cut_mm, 1.0)
        n1 = curve_points_n1(
            p.fruit_radius_mm,
            cut_mm,
            distance_mm=ra_mm,
            resolution_wh=intr.resolution_wh,
            fov_deg=fov,
            mode=p.cut_mode,
        )
        return max(math.ceil(p.incomplete_fraction * n1), 6)

    def rule(rc_m: float) -> int:
        return rule_mm(round(rc_m * 1e6))

    return rule


# =================================================================================================
# recognise
# =================================================================================================
@dataclass(frozen=True, slots=True)
class AggregateInfo:
    """Diagnostics of one aggregate: size, kind, closest point and its curves."""

    label: int
    n_points: int
    isolated: bool
    closest_px: tuple[int, int]
    closest_m: float
    curves: tuple[CurveDomain, ...]
    n_fruits: int


@dataclass(frozen=True, slots=True)
class DepthSphereDebug:
    """``recognise(..., debug=True)``: the detections and every intermediate result."""

    detections: Detections
    gate: B
    labels: I32
    aggregates: tuple[AggregateInfo, ...]
    params: DepthSphereParams


@overload
def recognise(
    depth_m: Any,
    intrinsics: CameraIntrinsics | None,
    *,
    params: DepthSphereParams = ...,
    debug: Literal[False] = ...,
) -> Detections: ...


@overload
def recognise(
    depth_m: Any,
    intrinsics: CameraIntrinsics | None,
    *,
    params: DepthSphereParams = ...,
    debug: Literal[True],
) -> DepthSphereDebug: ...


def recognise(
    depth_m: Any,
    intrinsics: CameraIntrinsics | None,
    *,
    params: DepthSphereParams = PAPER_PARAMS,
    debug: bool = False,
) -> Detections | DepthSphereDebug:
    """Recognise fruit in a close-shot depth image by depth-sphere cutting (000 §3, Fig. 8).

    Args:
        depth_m: (H, W) float z-depth in metres, NaN invalid (docs/conventions.md).
        intrinsics: the depth camera.
        params: :class:`DepthSphereParams` (default: 000's method, :data:`PAPER_PARAMS`).
        debug: also return the gate, the aggregates and every curve (:class:`DepthSphereDebug`).

    Returns:
        :class:`~pomona.core.Detections` of fruit with visible masks and data columns
        ``center_px`` (N, 2), ``radius_px``, ``center_m`` (N, 3, camera frame), ``radius_mm``
        (fitted sphere), ``eccentricity`` (of the best curve), ``curve_px`` (A_N summed over the
        merged curves), ``n_curves``, ``cut_depth_mm`` and ``aggregate``; scores are 1 − E.

    Raises:
        InputError: no intrinsics, a depth image of the wrong shape or dtype, or no valid pixel.
    """
    depth = _check_inputs(depth_m, intrinsics)
    assert intrinsics is not None
    p = params
    h, w = depth.shape
    gate = range_gate(depth, range_m=p.range_m)
    # every later step works on the window of the gated pixels (padded for the opening), which
    # gives the same result as on the full frame (nothing outside it is gated)
    width_px = 0.0
    if gate.any():
        sub = depth[::4, ::4][gate[::4, ::4]]
        z_med = float(np.median(sub if sub.size else depth[gate]))
        width_px = p.branch_width_mm / 1000 * intrinsics.fx / z_med
    v0, v1, u0, u1 = _window(gate, pad=round(width_px) // 2 + 2)
    gate_c = np.ascontiguousarray(gate[v0:v1, u0:u1])
    depth_c = depth[v0:v1, u0:u1]
    if width_px > 0:
        gate_c = remove_thin_branches(gate_c, width_px=width_px)
    labels, areas, keep, fg_idx, fg_lab, z_fg = _components_z(
        depth_c,
        gate_c,
        fx_px=intrinsics.fx,
        jump_mm=p.jump_mm,
        jump_footprints=p.jump_footprints,
        min_points=p.min_aggregate_px,
    )
    wc = u1 - u0
    n_agg = int(keep.size)
    nmax_img: F32 | None = None
    if p.cut_mode == "plane":
        dist_c = depth_c
        if p.curve == "contour":  # neighbour_max_distance(dist_c, labels), z_fg is its input
            nmax_img = np.asarray(cv2.dilate(z_fg, _CROSS), dtype=np.float32)
    else:
        dist_c = np.multiply(depth_c, _ray_norm(intrinsics)[v0:v1, u0:u1], dtype=np.float32)
        if p.curve == "contour":
            nmax_img = neighbour_max_distance(dist_c, labels)
    counts = areas[keep]
    # the pixels of every kept aggregate, grouped by label (one stable sort of the labels)
    kept = np.zeros(areas.size, dtype=bool)
    kept[keep] = True
    sel = kept[fg_lab]
    flat_idx = fg_idx[sel]
    flat_lab = fg_lab[sel]
    if areas.size <= 1 << 16:  # numpy sorts 16-bit keys by radix sort
        flat_lab = flat_lab.astype(np.uint16)
    by_label = flat_idx[np.argsort(flat_lab, kind="stable")]
    label_start = np.zeros(areas.size + 1, dtype=np.int64)
    label_start[1:] = np.cumsum(np.bincount(flat_lab, minlength=areas.size))
    seg_start = np.zeros(n_agg + 1, dtype=np.int64)
    seg_start[1:] = np.cumsum(counts)
    all_vs = (by_label // wc).astype(np.int32)
    all_us = (by_label % wc).astype(np.int32)
    all_dist = dist_c[all_vs, all_us]
    all_us += u0
    all_vs += v0
    isolated = split_isolated(counts, n0=p.n0_points)
    fruits: list[_Fruit] = []
    infos: list[AggregateInfo] = []
    cut_l = p.cutting_depth_mm / 1000
    width = p.curve_width_mm / 1000
    step = p.step_mm / 1000
    arc_mode = p.curve_test == "arc"
    a_rule = _pixel_threshold(p, intrinsics)
    r_max_m = p.max_arc_radius_factor * p.fruit_radius_mm / 1000
    max_cut_m = p.max_cut_depth_mm / 1000
    if p.max_cut_radius_factor is not None:
        max_cut_m = min(max_cut_m, p.max_cut_radius_factor * p.fruit_radius_mm / 1000)
    max_depth = np.where(isolated & (not p.all_successive), cut_l, max(max_cut_m, cut_l))
    n_cuts = np.maximum(np.floor((max_depth - cut_l) / step + 1e-9).astype(np.int64) + 1, 1)

    def max_radius_px(rc_m: float) -> float:
        return r_max_m * intrinsics.fx / rc_m

    batched: list[list[CurveDomain]] | None = None
    if arc_mode and nmax_img is not None and n_agg and bool((n_cuts > 1).all()):
        # the arc test on every cut of every aggregate at once (same domains as successive_cuts)
        batched = _arc_domains_all(
            all_us,
            all_vs,
            all_dist,
            nmax_img[all_vs - v0, all_us - u0],
            seg_start,
            n_cuts,
            first_depth_m=cut_l,
            step_m=step,
            arc=p.arc,
            r_max_m=r_max_m,
            fx_px=intrinsics.fx,
            keep_failed=debug,
        )
    for a in range(n_agg):
        s0, s1 = int(seg_start[a]), int(seg_start[a + 1])
        if batched is not None and not debug and sum(d.passed for d in batched[a]) < p.min_arcs:
            continue  # no group of min_arcs passing curves, so no fruit (_fruit_from_arcs)
        us, vs, dist = all_us[s0:s1], all_vs[s0:s1], all_dist[s0:s1]
        i_a, r_a = closest_point(dist)
        if batched is not None:
            domains = batched[a]
        else:
            domains = successive_cuts(
                us,
                vs,
                dist,
                r_a=r_a,
                first_depth_m=cut_l,
                step_m=step,
                width_m=width,
                max_depth_m=float(max_depth[a]),
                e0=p.e0,
                min_px=p.arc.min_px if arc_mode else a_rule,
                neighbour_max=None if nmax_img is None else nmax_img[vs - v0, us - u0],
                arc=p.arc if arc_mode else None,
                max_radius_px=max_radius_px,
                keep_failed=debug,
            )
        n_before = len(fruits)
        groups = _merge(domains, p.merge_fraction, p.max_circle_rms)
        if groups:
            zs = depth[vs, us].astype(np.float64)
            pts = np.column_stack(
                [
                    (us - intrinsics.cx) / intrinsics.fx * zs,
                    (vs - intrinsics.cy) / intrinsics.fy * zs,
                    zs,
                ]
            )
            if arc_mode:  # strongest first, so a weaker curve group of a found fruit is skipped
                groups.sort(key=lambda g: -sum(d.pixel_count for d in g))
            for g in groups:
                if arc_mode:
                    if _inside_found(g, fruits[n_before:]):
                        continue
                    f = _fruit_from_arcs(g, pts, us, vs, intrinsics, a + 1, p, depth)
                else:
                    f = _fruit_from_group(g, pts, dist, us, vs, intrinsics, a + 1)
                if f is None:
                    continue
                if p.radius_range_mm is not None and not (
                    p.radius_range_mm[0] <= f.radius_mm <= p.radius_range_mm[1]
                ):
                    continue
                mask_idx = vs[f.mask_idx].astype(np.intp) * w + us[f.mask_idx]
                fruits.append(replace(f, mask_idx=mask_idx))
        if debug:
            infos.append(
                AggregateInfo(
                    label=a + 1,
                    n_points=int(counts[a]),
                    isolated=bool(isolated[a]),
                    closest_px=(int(us[i_a]), int(vs[i_a])),
                    closest_m=r_a,
                    curves=tuple(domains),
                    n_fruits=len(fruits) - n_before,
                )
            )
    dets = _detections(_dedupe(fruits), (h, w))
    if debug:
        remap = np.zeros(areas.size, dtype=np.int32)
        remap[keep] = np.arange(1, n_agg + 1, dtype=np.int32)
        full_labels = np.zeros((h, w), dtype=np.int32)
        full_labels[v0:v1, u0:u1] = remap[labels]
        full_gate = np.zeros((h, w), dtype=bool)
        full_gate[v0:v1, u0:u1] = gate_c
        return DepthSphereDebug(dets, full_gate, full_labels, tuple(infos), p)
    return dets


def _inside_found(group: list[CurveDomain], found: list[_Fruit], frac: float = 0.5) -> bool:
    """Whether the group's largest circle is centred within ``frac`` of the silhouette radius
    of a fruit already found in the aggregate: a second curve group of that fruit, which
    :func:`_dedupe` would drop (skipping it saves its sphere fit)."""
    u, v, _r = max(group, key=lambda d: d.circle_px[2]).circle_px
    return any(
        math.hypot(u - f.center_px[0], v - f.center_px[1]) <= frac * f.radius_px for f in found
    )


def _dedupe(fruits: list[_Fruit], overlap: float = 0.5) -> list[_Fruit]:
    """Merge fruit found twice (curves of one object that were not concentric enough, e.g. two
    partial arcs): a fruit whose mask overlaps an earlier, stronger one by more than ``overlap`` of
    the smaller mask is the same object (000 §3.3.3 merging)."""
    kept: list[_Fruit] = []
    for f in sorted(fruits, key=lambda f: -f.curve_px):
        same = False
        for k in kept:
            inter = np.intersect1d(f.mask_idx, k.mask_idx, assume_unique=True).size
            if inter > overlap * min(f.mask_idx.size, k.mask_idx.size):
                same = True
                break
        if not same:
            kept.append(f)
    return kept


def _detections(fruits: list[_Fruit], shape_hw: tuple[int, int]) -> Detections:
    h, w = shape_hw
    if not fruits:
        det = Detections.empty(mask_shape_hw=shape_hw)
        data: dict[str, Any] = {
            "center_px": np.zeros((0, 2)),
            "radius_px": np.zeros(0),
            "center_m": np.zeros((0, 3)),
            "radius_mm": np.zeros(0),
            "eccentricity": np.zeros(0),
            "curve_px": np.zeros(0, dtype=np.int64),
            "n_curves": np.zeros(0, dtype=np.int64),
            "cut_depth_mm": np.zeros(0),
            "aggregate": np.zeros(0, dtype=np.int64),
        }
        return Detections(det.xyxy_px, masks=det.masks, data=data)
    masks = np.zeros((len(fruits), h * w), dtype=bool)
    boxes = np.zeros((len(fruits), 4))
    for i, f in enumerate(fruits):
        masks[i, f.mask_idx] = True
        rows, cols = np.divmod(f.mask_idx, w)  # the tight box of mask_box_xyxy_px
        boxes[i] = (cols.min() - 0.5, rows.min() - 0.5, cols.max() + 0.5, rows.max() + 0.5)
    return Detections(
        boxes,
        masks=masks.reshape(len(fruits), h, w),
        scores=np.array([1.0 - f.eccentricity for f in fruits]),
        data={
            "center_px": np.array([f.center_px for f in fruits]),
            "radius_px": np.array([f.radius_px for f in fruits]),
            "center_m": np.array([f.center_m for f in fruits]),
            "radius_mm": np.array([f.radius_mm for f in fruits]),
            "eccentricity": np.array([f.eccentricity for f in fruits]),
            "curve_px": np.array([f.curve_px for f in fruits], dtype=np.int64),
            "n_curves": np.array([f.n_curves for f in fruits], dtype=np.int64),
            "cut_depth_mm": np.array([f.cut_depth_mm for f in fruits]),
            "aggregate": np.array([f.aggregate for f in fruits], dtype=np.int64),
        },
    )


def recognise_frame(frame: RGBDFrame, *, params: DepthSphereParams = PAPER_PARAMS) -> Detections:
    """:func:`recognise` on a frame's depth (colour and IR are not used); errors name the frame."""
    depth = frame.require_depth()
    intr = frame.require_intrinsics()
    return recognise(depth, intr, params=params)
