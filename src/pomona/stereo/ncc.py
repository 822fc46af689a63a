"""Normalised cross-correlation along an image row band (002 eq. 1).

002 eq. 1 scores a disparity ``d`` by the zero-mean normalised cross-correlation of the M×N
template around ``(u, v)`` in the left image with the M×N window around ``(u − d, v)`` in the right
image. This is exactly OpenCV's ``TM_CCOEFF_NORMED``; restricting the search image to the rows of
the template (the epipolar band of a rectified pair) and to the columns of the allowed disparity
range makes one search a 1-D correlation, which OpenCV evaluates in O(M·N·D) with SIMD or via the
DFT. :func:`ncc_brute_force` is the literal double sum of eq. 1, for tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from pomona.errors import InputError, describe_array

__all__ = [
    "RowSearch",
    "masked_ncc_brute_force",
    "masked_ncc_row_scores",
    "ncc_brute_force",
    "ncc_row_scores",
    "parabola_offset",
    "search_row",
]

FLAT_STD = 1e-3
"""Templates with a grey-value standard deviation below this are 'flat' (eq. 1 undefined)."""


def ncc_brute_force(template: ArrayLike, window: ArrayLike) -> float:
    """002 eq. 1 for one template and one window of the same shape (NaN if either is flat)."""
    t = np.asarray(template, dtype=np.float64)
    w = np.asarray(window, dtype=np.float64)
    if t.shape != w.shape:
        raise InputError("window", f"shape {t.shape} like the template", describe_array(w))
    a = t - t.mean()
    b = w - w.mean()
    den = np.sqrt((a * a).sum()) * np.sqrt((b * b).sum())
    if den <= 0:
        return float("nan")
    return float((a * b).sum() / den)


def ncc_row_scores(
    template: NDArray[np.uint8] | NDArray[np.float32], band: NDArray[np.uint8] | NDArray[np.float32]
) -> NDArray[np.float32]:
    """Eq. 1 for every horizontal position of ``template`` (h, w) in ``band`` (h, W ≥ w).

    Returns:
        (W − w + 1,) float32 scores; position ``k`` is the window at band columns ``k .. k+w−1``.
    """
    if template.ndim != 2 or band.ndim != 2 or template.shape[0] != band.shape[0]:
        raise InputError(
            "band", f"a 2-D band of the template's height {template.shape[0]}", describe_array(band)
        )
    if band.shape[1] < template.shape[1]:
        raise InputError("band", f"at least {template.shape[1]} columns", describe_array(band))
    n_pos = band.shape[1] - template.shape[1] + 1
    if _direct_is_faster(template.shape[0], template.shape[1], n_pos):
        return _ncc_direct(template, band)
    res = cv2.matchTemplate(band, template, cv2.TM_CCOEFF_NORMED)
    scores = np.asarray(res, dtype=np.float32).reshape(-1)
    # windows with zero variance give inf/NaN in OpenCV: they do not match
    scores[~np.isfinite(scores)] = -1.0
    return scores


DIRECT_MAX_POSITIONS = 32
"""At most this many positions (and at most a quarter of the template's width, at least
:data:`DIRECT_MIN_PX` template pixels) :func:`ncc_row_scores` sums eq. 1 directly instead of
``cv2.matchTemplate``, whose transform-based correlation costs about as much for a dozen
positions as for hundreds (the short refinement searches of the coarse-to-fine search)."""

DIRECT_MIN_PX = 1600
"""Smallest template (pixels) for the direct sum (smaller ones are cheap for OpenCV)."""


def _direct_is_faster(h: int, w: int, n_pos: int) -> bool:
    return n_pos <= DIRECT_MAX_POSITIONS and 4 * n_pos <= w and h * w >= DIRECT_MIN_PX


def _ncc_direct(
    template: NDArray[np.uint8] | NDArray[np.float32], band: NDArray[np.uint8] | NDArray[np.float32]
) -> NDArray[np.float32]:
    """Eq. 1 at every horizontal position by direct sums in float64 (``cv2.TM_CCOEFF_NORMED``'s
    value to float32 rounding; 0 where the template or the window is flat, as OpenCV gives).

    ``NCC(k) = Σ t'·B_k / (‖t'‖ · sqrt(Σ B_k² − (Σ B_k)² / n))`` with ``t' = T − mean T``: the
    numerator is one contraction over a strided view of the band (no copy), the window sums
    come from the band's cumulated column sums (exact: integer sums in float64)."""
    h, w = template.shape
    n = h * w
    n_pos = band.shape[1] - w + 1
    t = template.astype(np.float64)
    t -= t.mean()
    t_norm = math.sqrt(float(np.einsum("rc,rc->", t, t)))
    if not t_norm > 0:
        return np.zeros(n_pos, dtype=np.float32)
    b = np.ascontiguousarray(band, dtype=np.float64)
    view = np.ndarray(
        (h, n_pos, w), dtype=np.float64, buffer=b, strides=(b.strides[0], 8, 8)
    )  # view[r, k, c] = b[r, k + c]
    num = np.einsum("rc,rkc->k", t, view)
    cum = np.zeros((2, b.shape[1] + 1))
    np.cumsum(b.sum(axis=0), out=cum[0, 1:])
    np.cumsum(np.einsum("rc,rc->c", b, b), out=cum[1, 1:])
    s1, s2 = cum[:, w:] - cum[:, :-w]
    var_n = n * s2 - s1 * s1  # n² × the window's variance, exact for uint8 sums
    den = np.sqrt(np.maximum(var_n, 0.0)) * (t_norm / math.sqrt(n))
    scores = np.divide(num, den, out=np.zeros(n_pos), where=var_n > 0)
    np.minimum(scores, 1.0, out=scores)
    np.maximum(scores, -1.0, out=scores)
    out: NDArray[np.float32] = scores.astype(np.float32)
    return out


def masked_ncc_brute_force(template: ArrayLike, window: ArrayLike, mask: ArrayLike) -> float:
    """002 eq. 1 restricted to the pixels where ``mask`` is true (not in 002): both means and all
    three sums run over the masked pixels only. NaN if either side is flat there."""
    m = np.asarray(mask, dtype=bool)
    t = np.asarray(template, dtype=np.float64)
    w = np.asarray(window, dtype=np.float64)
    if t.shape != w.shape or m.shape != t.shape:
        raise InputError("window/mask", f"shape {t.shape} like the template", describe_array(w))
    return ncc_brute_force(t[m], w[m])


MIN_MASK_PX = 16
"""Fewest mask pixels :func:`masked_ncc_row_scores` scores (fewer: every position scores −1)."""


def masked_ncc_row_scores(
    template: NDArray[np.uint8] | NDArray[np.float32],
    mask: NDArray[np.bool_],
    band: NDArray[np.uint8] | NDArray[np.float32],
) -> NDArray[np.float32]:
    """Masked eq. 1 (:func:`masked_ncc_brute_force`) at every horizontal position of
    ``template`` (h, w) in ``band`` (h, W ≥ w).

    With ``n = Σ m``, ``t' = m·(T − mean_m T)`` (so ``Σ t' = 0``) and the window ``B_k``:

        NCC_m(k) = Σ t'·B_k / ( ‖t'‖ · sqrt(Σ m·B_k² − (Σ m·B_k)² / n) )

    — three correlations (``cv2.matchTemplate(TM_CCORR)``: ``t'``, ``m`` against ``B`` and
    ``m`` against ``B²``), so its cost is that of three unmasked searches. The band is shifted
    by its mean first (NCC is offset-invariant) to keep float32 sums exact enough.

    Returns:
        (W − w + 1,) float32 scores; −1 for positions whose masked window is flat and everywhere
        when the masked template is flat or has fewer than :data:`MIN_MASK_PX` pixels.
    """
    m = np.asarray(mask, dtype=bool)
    if template.ndim != 2 or band.ndim != 2 or template.shape[0] != band.shape[0]:
        raise InputError(
            "band", f"a 2-D band of the template's height {template.shape[0]}", describe_array(band)
        )
    if m.shape != template.shape:
        raise InputError("mask", f"shape {template.shape} like the template", describe_array(m))
    if band.shape[1] < template.shape[1]:
        raise InputError("band", f"at least {template.shape[1]} columns", describe_array(band))
    n_pos = band.shape[1] - template.shape[1] + 1
    n = int(m.sum())
    if n < MIN_MASK_PX:
        return np.full(n_pos, -1.0, dtype=np.float32)
    t = template.astype(np.float32)
    tz = np.where(m, t - float(t[m].mean()), 0.0).astype(np.float32)
    t_norm = float(np.sqrt(np.sum(tz.astype(np.float64) ** 2)))
    if t_norm <= FLAT_STD * np.sqrt(n):
        return np.full(n_pos, -1.0, dtype=np.float32)
    b = band.astype(np.float32)
    b -= float(b.mean())
    mf = m.astype(np.float32)
    num = np.asarray(cv2.matchTemplate(b, tz, cv2.TM_CCORR), dtype=np.float64).reshape(-1)
    s1 = np.asarray(cv2.matchTemplate(b, mf, cv2.TM_CCORR), dtype=np.float64).reshape(-1)
    s2 = np.asarray(cv2.matchTemplate(b * b, mf, cv2.TM_CCORR), dtype=np.float64).reshape(-1)
    var = s2 - s1 * s1 / n
    flat = var <= (FLAT_STD**2) * n
    with np.errstate(invalid="ignore", divide="ignore"):
        scores = num / (t_norm * np.sqrt(np.where(flat, 1.0, var)))
    scores = np.clip(scores, -1.0, 1.0)
    scores[flat | ~np.isfinite(scores)] = -1.0
    return scores.astype(np.float32)


def parabola_offset(s_left: float, s_peak: float, s_right: float) -> float:
    """Sub-pixel offset in (−0.5, 0.5) of the vertex of the parabola through three equally spaced
    scores around a discrete maximum (0 when the three are collinear)."""
    den = s_left - 2.0 * s_peak + s_right
    if not den < 0:
        return 0.0
    off = 0.5 * (s_left - s_right) / den
    return float(min(0.5, max(-0.5, off)))


@dataclass(frozen=True, slots=True)
class RowSearch:
    """The result of one template search along the epipolar row band.

    Attributes:
        disparity_px: best disparity (integer, or sub-pixel when refined); NaN when no allowed
            disparity exists.
        score: NCC at the best integer disparity (−1 when none).
        disparities: (K,) the integer disparities scored (descending right-image column order).
        scores: (K,) their NCC.
    """

    disparity_px: float
    score: float
    disparities: NDArray[np.int64]
    scores: NDArray[np.float32]


def search_row(
    src: NDArray[np.uint8],
    dst: NDArray[np.uint8],
    window: tuple[int, int, int, int],
    *,
    d_min: int,
    d_max: int,
    sign: int = 1,
    allowed: NDArray[np.bool_] | None = None,
    subpixel: bool = True,
    mask: NDArray[np.bool_] | None = None,
    template: NDArray[np.uint8] | None = None,
) -> RowSearch:
    """Find the template ``src[r0:r1+1, c0:c1+1]`` in ``dst`` along the same rows.

    The window at disparity ``d`` in ``dst`` starts at column ``c0 − sign·d`` (``sign=1``: left →
    right image, eq. 1; ``sign=−1``: right → left, for the left–right check).

    Args:
        src, dst: (H, W) uint8 grey images of a rectified pair.
        window: inclusive pixel bounds ``(c0, r0, c1, r1)`` of the template in ``src``.
        d_min, d_max: the disparity range searched (inclusive, pixels).
        sign: +1 or −1, see above.
        allowed: optional (d_max − d_min + 1,) mask of the disparities that may win (e.g. those
            whose window centre lies on a fruit recognised in ``dst``), indexed by ``d − d_min``.
        subpixel: refine the best disparity with a parabola through its neighbours' scores.
        mask: optional (r1 − r0 + 1, c1 − c0 + 1) bool mask of the template pixels that vote
            (:func:`masked_ncc_row_scores`, e.g. the fruit's own pixels); None: eq. 1 as printed.
        template: the template itself, (r1 − r0 + 1, c1 − c0 + 1), in place of ``src``'s
            window (``src`` is then not read; the coarse-to-fine search passes the template's
            window of a pyramid level it has not built).
    """
    if sign not in (1, -1):
        raise InputError("sign", "+1 (left → right) or −1 (right → left)", repr(sign))
    c0, r0, c1, r1 = window
    tw = c1 - c0 + 1
    width = dst.shape[1]
    # dst start column for d: s = c0 − sign·d; keep 0 <= s and s + tw <= width
    ds = np.arange(d_min, d_max + 1, dtype=np.int64)
    starts = c0 - sign * ds
    inside = (starts >= 0) & (starts + tw <= width)
    if allowed is not None:
        inside &= allowed
    if not inside.any():
        return RowSearch(float("nan"), -1.0, ds[:0], np.zeros(0, np.float32))
    if template is None:
        template = src[r0 : r1 + 1, c0 : c1 + 1]
    elif template.shape != (r1 - r0 + 1, c1 - c0 + 1):
        raise InputError(
            "template", f"the window's shape {(r1 - r0 + 1, c1 - c0 + 1)}", describe_array(template)
        )
    valid = inside
    scores = np.full(ds.shape, -1.0, dtype=np.float32)
    # score each run of consecutive allowed disparities on its own narrow band (a run of
    # disparities is a run of start columns, descending for sign = +1)
    idx = np.flatnonzero(inside)
    breaks = np.flatnonzero(np.diff(idx) != 1).tolist()
    firsts = [0, *(b + 1 for b in breaks)]
    lasts = [*breaks, idx.size - 1]
    for a, b in zip(firsts, lasts, strict=True):
        i0, i1 = int(idx[a]), int(idx[b])  # the run is ds[i0 .. i1], all allowed
        s0, s1 = int(starts[i0]), int(starts[i1])
        lo, hi = min(s0, s1), max(s0, s1)
        sub = dst[r0 : r1 + 1, lo : hi + tw]
        res = (  # k ↔ start lo + k
            ncc_row_scores(template, sub)
            if mask is None
            else masked_ncc_row_scores(template, mask, sub)
        )
        scores[i0 : i1 + 1] = res[::-1] if sign > 0 else res  # start = c0 − sign·d
    best = int(np.argmax(np.where(valid, scores, -np.inf)))
    d_best = float(ds[best])
    if subpixel and 0 < best < ds.size - 1 and valid[best - 1] and valid[best + 1]:
        d_best += parabola_offset(
            float(scores[best - 1]), float(scores[best]), float(scores[best + 1])
        )
    return RowSearch(d_best, float(scores[best]), ds, scores)
