"""Matching of the left image's labels in the right image (002 §II-F).

Each matching label (window-zooming label, or the raw box for the previous method) is the
template; it is searched along its own rows of the rectified right image (the **epipolar
constraint**: matches in other rows are discarded) over the disparity range of the depth range,
scored by NCC (eq. 1). A match is accepted when

* its NCC reaches the threshold (002's "preset threshold");
* its window centre lies on a fruit recognised in the right image, when right detections are
  given (002: a fruit with no fruit at its place in the right image "was ignored");
* it keeps the **ordering constraint** with the other accepted matches: of two fruit sharing
  rows, the one on the left in the left image is on the left in the right image too, and no two
  left fruit take the same right fruit (greedy, best NCC first);
* optionally (``lr_check``, not in 002) the right window searched back in the left image finds
  the left label again within ``lr_tol_px``.

Fruit that fail are reported with their reason, never guessed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from pomona.stereo.ncc import FLAT_STD, RowSearch, search_row
from pomona.stereo.params import StereoParams

__all__ = ["MATCH_STATUS", "MatchOutcome", "match_labels"]

MATCH_STATUS = (
    "matched",
    "flat-template",
    "no-candidate",
    "low-score",
    "ordering",
    "lr-inconsistent",
)
"""Outcomes of one fruit's matching; all but ``"matched"`` leave it unmatched."""


@dataclass(frozen=True, slots=True)
class MatchOutcome:
    """Matches of N left labels.

    Attributes:
        disparity_px: (N,) ``u_left − u_right`` of the label centre; NaN where unmatched.
        score: (N,) best NCC (−1 where no candidate).
        status: per label, one of :data:`MATCH_STATUS`.
        right_index: (N,) index of the right detection the match lies on, −1 if none/unknown.
    """

    disparity_px: NDArray[np.float64]
    score: NDArray[np.float64]
    status: tuple[str, ...]
    right_index: NDArray[np.int64]

    @property
    def matched(self) -> NDArray[np.bool_]:
        return np.array([s == "matched" for s in self.status], dtype=bool)


def _right_index(u: float, v: float, boxes: NDArray[np.float64] | None, tol: float) -> int:
    if boxes is None or boxes.shape[0] == 0:
        return -1
    inside = (
        (boxes[:, 0] - tol <= u)
        & (u <= boxes[:, 2] + tol)
        & (boxes[:, 1] - tol <= v)
        & (v <= boxes[:, 3] + tol)
    )
    idx = np.flatnonzero(inside)
    if idx.size == 0:
        return -1
    cx = 0.5 * (boxes[idx, 0] + boxes[idx, 2])
    cy = 0.5 * (boxes[idx, 1] + boxes[idx, 3])
    return int(idx[np.argmin((cx - u) ** 2 + (cy - v) ** 2)])


def _allowed(
    u: NDArray[np.float64], v: float, boxes: NDArray[np.float64], tol: float
) -> NDArray[np.bool_] | None:
    """Which candidate window centres ``(u[k], v)`` lie in one of ``boxes`` (± tol); None if no
    box shares the row."""
    rb = boxes[(boxes[:, 1] - tol <= v) & (v <= boxes[:, 3] + tol)]
    if rb.shape[0] == 0:
        return None
    inside = (rb[None, :, 0] - tol <= u[:, None]) & (u[:, None] <= rb[None, :, 2] + tol)
    return np.asarray(inside.any(axis=1), dtype=bool)


def _level(
    pyramid: dict[int, tuple[NDArray[np.uint8], NDArray[np.uint8]]],
    left: NDArray[np.uint8],
    right: NDArray[np.uint8],
    k: int,
) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    if k not in pyramid:
        s = 2**k
        size = (max(1, left.shape[1] // s), max(1, left.shape[0] // s))
        pyramid[k] = (
            np.asarray(cv2.resize(left, size, interpolation=cv2.INTER_AREA), dtype=np.uint8),
            np.asarray(cv2.resize(right, size, interpolation=cv2.INTER_AREA), dtype=np.uint8),
        )
    return pyramid[k]


def _search(
    left: NDArray[np.uint8],
    right: NDArray[np.uint8],
    window: tuple[int, int, int, int],
    *,
    d_min: int,
    d_max: int,
    allowed: NDArray[np.bool_] | None,
    params: StereoParams,
    pyramid: dict[int, tuple[NDArray[np.uint8], NDArray[np.uint8]]],
    sign: int = 1,
    mask: NDArray[np.bool_] | None = None,
) -> RowSearch:
    """Eq. 1 over the whole allowed range, or coarse-to-fine (``params.pyramid``): the best
    disparity on a 2^k-downsampled pair, refined over ±(2^k + 2) px at full resolution."""
    c0, r0, c1, r1 = window
    tw, th = c1 - c0 + 1, r1 - r0 + 1
    k = 0
    if params.pyramid:
        while k < 3 and min(tw, th) / 2 ** (k + 1) >= params.pyramid_min_px:
            k += 1
    if k == 0:
        return search_row(
            left,
            right,
            window,
            d_min=d_min,
            d_max=d_max,
            sign=sign,
            allowed=allowed,
            subpixel=params.subpixel,
            mask=mask,
        )
    s = 2**k
    # the pyramid is cached for (left, right) of the pair; sign −1 searches right → left
    a, b = _level(pyramid, *((left, right) if sign == 1 else (right, left)), k)
    lk, rk = (a, b) if sign == 1 else (b, a)
    uc, vc = 0.5 * (c0 + c1), 0.5 * (r0 + r1)
    twk, thk = max(3, round(tw / s)), max(3, round(th / s))
    uck, vck = (uc + 0.5) / s - 0.5, (vc + 0.5) / s - 0.5
    c0k = min(max(0, round(uck - (twk - 1) / 2)), lk.shape[1] - twk)
    r0k = min(max(0, round(vck - (thk - 1) / 2)), lk.shape[0] - thk)
    dk_min, dk_max = d_min // s, -(-d_max // s)
    allowed_k = None
    if allowed is not None:
        dks = np.arange(dk_min, dk_max + 1)
        idx = np.clip(dks * s - d_min, 0, allowed.size - 1)
        lo_idx = np.clip(idx - s // 2, 0, allowed.size - 1)
        hi_idx = np.clip(idx + s // 2, 0, allowed.size - 1)
        csum = np.concatenate([[0], np.cumsum(allowed)])
        allowed_k = (csum[hi_idx + 1] - csum[lo_idx]) > 0
    mask_k = None
    if mask is not None:  # the template's mask at level k (area-averaged, majority)
        small = cv2.resize(mask.astype(np.float32), (twk, thk), interpolation=cv2.INTER_AREA)
        mask_k = np.asarray(small, dtype=np.float32) >= 0.5
    coarse = search_row(
        lk,
        rk,
        (c0k, r0k, c0k + twk - 1, r0k + thk - 1),
        d_min=dk_min,
        d_max=dk_max,
        sign=sign,
        allowed=allowed_k,
        subpixel=False,
        mask=mask_k,
    )
    if not math.isfinite(coarse.disparity_px):
        return coarse
    # the coarse window centre is offset from the label's by (c0k + (twk−1)/2 − uck)·s px
    shift = (c0k + (twk - 1) / 2 - uck) * s
    d_c = round(coarse.disparity_px * s - sign * shift)
    lo = max(d_min, d_c - s - 2)
    hi = min(d_max, d_c + s + 2)
    if lo > hi:
        return coarse
    sub_allowed = None if allowed is None else allowed[lo - d_min : hi - d_min + 1]
    return search_row(
        left,
        right,
        window,
        d_min=lo,
        d_max=hi,
        sign=sign,
        allowed=sub_allowed,
        subpixel=params.subpixel,
        mask=mask,
    )


def masked_refine(
    left: NDArray[np.uint8],
    right: NDArray[np.uint8],
    window: tuple[int, int, int, int],
    weight: NDArray[np.bool_],
    d0: float,
    *,
    radius_px: int,
) -> float:
    """Refine a disparity by eq. 1 restricted to the fruit's own pixels of the template (not
    in 002): leaves in front of the fruit and the background behind it no longer vote. Searches
    ``d0 ± radius_px``, parabola on the peak; returns ``d0`` when the mask is too small."""
    c0, r0, c1, r1 = window
    w = weight.astype(bool)
    if int(w.sum()) < 16:
        return d0
    t = left[r0 : r1 + 1, c0 : c1 + 1].astype(np.float32)[w]
    t = t - t.mean()
    tn = float(np.sqrt((t * t).sum()))
    if tn <= 0:
        return d0
    base = round(d0)
    ds = np.arange(base - radius_px, base + radius_px + 1)
    starts = c0 - ds
    ok = (starts >= 0) & (starts + (c1 - c0 + 1) <= right.shape[1])
    if ok.sum() < 3:
        return d0
    ds, starts = ds[ok], starts[ok]
    rows = right[r0 : r1 + 1].astype(np.float32)
    cols = starts[:, None] + np.arange(c1 - c0 + 1)[None, :]
    wins = rows[:, cols].transpose(1, 0, 2)[:, w]  # (K, n_mask)
    wins = wins - wins.mean(axis=1, keepdims=True)
    den = np.sqrt((wins * wins).sum(axis=1)) * tn
    scores = np.where(den > 0, (wins @ t) / np.where(den > 0, den, 1.0), -1.0)
    k = int(np.argmax(scores))
    d = float(ds[k])
    if 0 < k < ds.size - 1:
        from pomona.stereo.ncc import parabola_offset

        d += parabola_offset(float(scores[k - 1]), float(scores[k]), float(scores[k + 1]))
    return d


def match_labels(
    left_grey: NDArray[np.uint8],
    right_grey: NDArray[np.uint8],
    windows_px: NDArray[np.int64],
    *,
    focal_px: float,
    baseline_m: float,
    params: StereoParams,
    right_boxes_xyxy_px: NDArray[np.float64] | None = None,
    masks: NDArray[np.bool_] | None = None,
) -> MatchOutcome:
    """Match every left window in the right image (NCC along rows + constraints).

    ``masks`` (N, H, W): each fruit's own left mask, for ``params.masked_refine``.

    Args:
        left_grey, right_grey: (H, W) uint8 grey images of a rectified pair.
        windows_px: (N, 4) inclusive pixel bounds ``(c0, r0, c1, r1)`` of the templates.
        focal_px, baseline_m: of the rectified rig (for the disparity range).
        params: thresholds and switches.
        right_boxes_xyxy_px: (M, 4) fruit recognised in the right image, or None.
    """
    n = windows_px.shape[0]
    fb = focal_px * baseline_m
    d_min = max(0, math.floor(fb / params.max_depth_m))
    d_max = math.ceil(fb / params.min_depth_m)
    disp = np.full(n, np.nan)
    score = np.full(n, -1.0)
    status = ["no-candidate"] * n
    right_idx = np.full(n, -1, dtype=np.int64)
    pyramid: dict[int, tuple[NDArray[np.uint8], NDArray[np.uint8]]] = {}
    use_right = params.require_right_detection and right_boxes_xyxy_px is not None
    rboxes = right_boxes_xyxy_px if right_boxes_xyxy_px is not None else None
    ds = np.arange(d_min, d_max + 1, dtype=np.float64)
    lboxes = np.stack(
        [
            windows_px[:, 0] - 0.5,
            windows_px[:, 1] - 0.5,
            windows_px[:, 2] + 0.5,
            windows_px[:, 3] + 0.5,
        ],
        axis=1,
    ).astype(np.float64)
    for i in range(n):
        c0, r0, c1, r1 = (int(v) for v in windows_px[i])
        tmpl = left_grey[r0 : r1 + 1, c0 : c1 + 1]
        if float(tmpl.std()) < FLAT_STD:
            status[i] = "flat-template"
            continue
        uc = 0.5 * (c0 + c1)
        vc = 0.5 * (r0 + r1)
        allowed = None
        if use_right and rboxes is not None:
            allowed = _allowed(uc - ds, vc, rboxes, params.right_box_tol_px)
            if allowed is None:
                continue
        tmask = None
        if params.masked_ncc and masks is not None:
            tmask = np.ascontiguousarray(masks[i, r0 : r1 + 1, c0 : c1 + 1])
        res = _search(
            left_grey,
            right_grey,
            (c0, r0, c1, r1),
            d_min=d_min,
            d_max=d_max,
            allowed=allowed,
            params=params,
            pyramid=pyramid,
            mask=tmask,
        )
        if not math.isfinite(res.disparity_px):
            continue
        score[i] = res.score
        if res.score < params.ncc_threshold:
            status[i] = "low-score"
            continue
        if params.lr_check:
            d_int = round(res.disparity_px)
            back_allowed = None
            if use_right:  # symmetric: the backward match must land on a left fruit
                back_allowed = _allowed(uc - d_int + ds, vc, lboxes, params.right_box_tol_px)
            back = _search(
                right_grey,
                left_grey,
                (c0 - d_int, r0, c1 - d_int, r1),
                d_min=d_min,
                d_max=d_max,
                sign=-1,
                allowed=back_allowed,
                params=params,
                pyramid=pyramid,
            )
            if not (
                math.isfinite(back.disparity_px)
                and abs(back.disparity_px - res.disparity_px) <= params.lr_tol_px
            ):
                status[i] = "lr-inconsistent"
                continue
        if params.masked_refine and masks is not None:
            disp[i] = masked_refine(
                left_grey,
                right_grey,
                (c0, r0, c1, r1),
                masks[i, r0 : r1 + 1, c0 : c1 + 1],
                res.disparity_px,
                radius_px=params.masked_radius_px,
            )
        else:
            disp[i] = res.disparity_px
        status[i] = "matched"
        right_idx[i] = _right_index(uc - res.disparity_px, vc, rboxes, params.right_box_tol_px)
    if params.ordering:
        _ordering(windows_px, disp, score, status, right_idx)
    return MatchOutcome(disp, score, tuple(status), right_idx)


def _ordering(
    windows_px: NDArray[np.int64],
    disp: NDArray[np.float64],
    score: NDArray[np.float64],
    status: list[str],
    right_idx: NDArray[np.int64],
) -> None:
    """002's ordering constraint (and uniqueness), greedily by descending NCC; in place."""
    cand = [i for i, s in enumerate(status) if s == "matched"]
    cand.sort(key=lambda i: -score[i])
    accepted: list[int] = []
    for i in cand:
        ui = 0.5 * (windows_px[i, 0] + windows_px[i, 2])
        uri = ui - disp[i]
        ok = True
        for j in accepted:
            if right_idx[i] >= 0 and right_idx[i] == right_idx[j]:
                ok = False
                break
            rows_overlap = (
                windows_px[i, 1] <= windows_px[j, 3] and windows_px[j, 1] <= windows_px[i, 3]
            )
            if not rows_overlap:
                continue
            uj = 0.5 * (windows_px[j, 0] + windows_px[j, 2])
            urj = uj - disp[j]
            if (ui - uj) * (uri - urj) < 0:
                ok = False
                break
        if ok:
            accepted.append(i)
        else:
            status[i] = "ordering"
            disp[i] = np.nan
