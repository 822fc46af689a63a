"""Tests of pomona.evaluate.detection: IoU, greedy matching, P/R/F1, AP and the summary."""

from __future__ import annotations

import json
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pomona.errors import InputError
from pomona.evaluate import (
    average_precision,
    box_iou,
    detection_arrays,
    match_detections,
    summarize_detections,
)

# ---------------------------------------------------------------------------------------------
# helpers


def _random_boxes(rng: np.random.Generator, n: int, size: float = 100.0) -> np.ndarray:
    xy = rng.uniform(0.0, size, (n, 2))
    wh = rng.uniform(1.0, size / 4, (n, 2))
    return np.hstack([xy, xy + wh])


def _grid_truths(rng: np.random.Generator, n: int) -> np.ndarray:
    """n disjoint boxes on a grid (cells 50 px apart, boxes at most 30 px wide)."""
    cells = rng.choice(100, size=n, replace=False)
    x0 = (cells % 10) * 50.0 + rng.uniform(0, 10, n)
    y0 = (cells // 10) * 50.0 + rng.uniform(0, 10, n)
    w = rng.uniform(10, 30, n)
    h = rng.uniform(10, 30, n)
    return np.stack([x0, y0, x0 + w, y0 + h], axis=1)


def _scalar_iou(a: list[float], b: list[float]) -> float:
    """IoU of two boxes written out with Python floats (independent of the vectorised code)."""
    iw = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    ih = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = iw * ih
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def _reference_voc_ap(
    frames: list[tuple[np.ndarray, np.ndarray]],
    truths: list[np.ndarray],
    thr: float,
    eleven_point: bool,
) -> float:
    """The py-faster-rcnn ``voc_eval``/``voc_ap`` procedure, loop by loop.

    Detections of all frames are sorted by score; each takes its frame's highest-IoU truth and is a
    TP if that IoU >= thr and the truth is unused. The 11-point levels are k/10 (exact decimals).
    """
    dets = [
        (float(s), f, list(map(float, box)))
        for f, (boxes, scores) in enumerate(frames)
        for box, s in zip(boxes, scores, strict=True)
    ]
    dets.sort(key=lambda d: -d[0])
    used = [np.zeros(len(t), dtype=bool) for t in truths]
    npos = sum(len(t) for t in truths)
    tp, fp = [], []
    for _, f, box in dets:
        ious = [_scalar_iou(box, list(map(float, t))) for t in truths[f]]
        j = int(np.argmax(ious)) if ious else -1
        if j >= 0 and ious[j] >= thr and not used[f][j]:
            used[f][j] = True
            tp.append(1.0)
            fp.append(0.0)
        else:
            tp.append(0.0)
            fp.append(1.0)
    tpc, fpc = np.cumsum(tp), np.cumsum(fp)
    rec = tpc / npos
    prec = tpc / (tpc + fpc)
    if eleven_point:
        ap = 0.0
        for k in range(11):
            t = k / 10
            ap += (float(np.max(prec[rec >= t])) if np.sum(rec >= t) > 0 else 0.0) / 11
        return ap
    mrec = np.concatenate(([0.0], rec, [1.0]))
    mpre = np.concatenate(([0.0], prec, [0.0]))
    for i in range(mpre.size - 1, 0, -1):
        mpre[i - 1] = max(mpre[i - 1], mpre[i])
    steps = np.where(mrec[1:] != mrec[:-1])[0]
    return float(np.sum((mrec[steps + 1] - mrec[steps]) * mpre[steps + 1]))


# ---------------------------------------------------------------------------------------------
# box_iou


def test_box_iou_hand_computed() -> None:
    a = np.array([[0.0, 0.0, 2.0, 2.0], [0.0, 0.0, 2.0, 1.0]])
    b = np.array([[1.0, 1.0, 3.0, 3.0], [0.0, 0.0, 1.0, 1.0], [5.0, 5.0, 6.0, 6.0]])
    iou = box_iou(a, b)
    assert iou.shape == (2, 3)
    # [0,0,2,2] vs [1,1,3,3]: inter 1x1 = 1, union 4 + 4 - 1 = 7
    assert iou[0, 0] == pytest.approx(1 / 7)
    # [0,0,2,2] vs [0,0,1,1]: inter 1, union 4
    assert iou[0, 1] == pytest.approx(1 / 4)
    # [0,0,2,1] vs [1,1,3,3]: they only touch at y = 1 -> inter 0
    assert iou[1, 0] == 0.0
    # [0,0,2,1] vs [0,0,1,1]: inter 1, union 2 + 1 - 1 = 2
    assert iou[1, 1] == 0.5
    # disjoint
    assert iou[0, 2] == 0.0
    assert iou[1, 2] == 0.0


def test_box_iou_zero_area_boxes_give_zero_without_warnings() -> None:
    degenerate = np.array([[1.0, 1.0, 1.0, 3.0], [2.0, 2.0, 2.0, 2.0]])
    normal = np.array([[0.0, 0.0, 4.0, 4.0]])
    # two identical degenerate boxes: union 0 -> defined as 0 (no 0/0 warning; warnings are errors)
    assert np.array_equal(box_iou(degenerate, degenerate), np.zeros((2, 2)))
    assert np.array_equal(box_iou(degenerate, normal), np.zeros((2, 1)))


def test_box_iou_empty_inputs() -> None:
    assert box_iou(np.zeros((0, 4)), np.zeros((3, 4))).shape == (0, 3)
    assert box_iou([], []).shape == (0, 0)
    assert box_iou([[0, 0, 1, 1]], []).shape == (1, 0)


@pytest.mark.parametrize(
    ("a", "b", "name"),
    [
        (np.zeros((2, 3)), np.zeros((1, 4)), "a_xyxy"),
        (np.zeros((2, 4)), np.zeros(4), "b_xyxy"),
        (np.array([[0.0, 0.0, np.nan, 1.0]]), np.zeros((1, 4)), "a_xyxy"),
        # an xywh box read as xyxy is inverted: x1 = 2 < x0 = 5
        (np.zeros((1, 4)), np.array([[5.0, 5.0, 2.0, 2.0]]), "b_xyxy"),
    ],
)
def test_box_iou_bad_input_names_the_argument(a: np.ndarray, b: np.ndarray, name: str) -> None:
    with pytest.raises(InputError, match=name):
        box_iou(a, b)


def test_box_iou_accepts_detections_like_objects() -> None:
    dets = SimpleNamespace(xyxy_px=np.array([[0.0, 0.0, 2.0, 1.0]]), scores=np.array([0.3]))
    assert box_iou(dets, [[0.0, 0.0, 1.0, 1.0]])[0, 0] == 0.5


@settings(database=None, max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(0, 12), m=st.integers(0, 12))
def test_box_iou_symmetric_bounded_and_matches_scalar_formula(seed: int, n: int, m: int) -> None:
    rng = np.random.default_rng(seed)
    a, b = _random_boxes(rng, n), _random_boxes(rng, m)
    iou = box_iou(a, b)
    assert iou.shape == (n, m)
    assert np.array_equal(iou, box_iou(b, a).T)
    assert np.all((iou >= 0.0) & (iou <= 1.0))
    for i in range(n):
        for j in range(m):
            assert iou[i, j] == pytest.approx(_scalar_iou(list(a[i]), list(b[j])), abs=1e-12)
    # a box with positive area overlaps itself perfectly
    assert np.allclose(np.diag(box_iou(a, a)), 1.0)


def test_box_iou_invariant_to_translation_and_scale() -> None:
    rng = np.random.default_rng(7)
    a, b = _random_boxes(rng, 8), _random_boxes(rng, 9)
    shift = np.array([13.5, -4.0, 13.5, -4.0])
    assert np.allclose(box_iou(a + shift, b + shift), box_iou(a, b))
    assert np.allclose(box_iou(a * 3.0, b * 3.0), box_iou(a, b))


# ---------------------------------------------------------------------------------------------
# match_detections


def test_match_hand_computed_counts_and_ratios() -> None:
    truth = np.array([[0.0, 0.0, 10.0, 10.0], [20.0, 0.0, 30.0, 10.0], [40.0, 0.0, 50.0, 10.0]])
    pred = np.array(
        [
            [0.0, 0.0, 10.0, 10.0],  # IoU 1 with truth 0
            [1.0, 0.0, 11.0, 10.0],  # IoU 9/11 with truth 0: a duplicate -> FP
            [20.0, 0.0, 30.0, 5.0],  # IoU 50/100 = 0.5 with truth 1: a match (>= threshold)
            [60.0, 0.0, 70.0, 10.0],  # overlaps nothing -> FP
        ]
    )
    scores = np.array([0.9, 0.8, 0.7, 0.6])
    m = match_detections(pred, truth, pred_scores=scores)
    assert m.pred_to_truth.tolist() == [0, -1, 1, -1]
    assert m.truth_to_pred.tolist() == [0, 2, -1]
    assert m.matched_iou.tolist() == [1.0, 0.0, 0.5, 0.0]
    # tp 2, fp 2, fn 1: precision 2/4, recall 2/3, F1 = 2*2 / (2*2 + 2 + 1) = 4/7
    assert (m.tp, m.fp, m.fn) == (2, 2, 1)
    assert m.precision == pytest.approx(0.5)
    assert m.recall == pytest.approx(2 / 3)
    assert m.f1 == pytest.approx(4 / 7)
    # F1 is the harmonic mean of precision and recall
    assert m.f1 == pytest.approx(2 * m.precision * m.recall / (m.precision + m.recall))


def test_match_threshold_is_inclusive_and_configurable() -> None:
    truth = [[0.0, 0.0, 1.0, 1.0]]
    pred = [[0.0, 0.0, 2.0, 1.0]]  # IoU exactly 0.5
    assert match_detections(pred, truth).tp == 1
    assert match_detections(pred, truth, iou_threshold=0.51).tp == 0


def test_match_order_follows_scores_not_input_order() -> None:
    truth = [[0.0, 0.0, 10.0, 10.0]]
    pred = [[0.0, 0.0, 10.0, 8.0], [0.0, 0.0, 10.0, 10.0]]  # IoU 0.8 and 1.0
    # without scores, input order: the first prediction takes the truth
    assert match_detections(pred, truth).pred_to_truth.tolist() == [0, -1]
    # with scores, the higher-scored second prediction takes it even though its IoU is higher
    # only incidentally: reverse the scores to see the order decide
    assert match_detections(pred, truth, pred_scores=[0.1, 0.9]).pred_to_truth.tolist() == [-1, 0]
    assert match_detections(pred, truth, pred_scores=[0.9, 0.1]).pred_to_truth.tolist() == [0, -1]


def test_match_takes_best_unmatched_truth() -> None:
    # A prediction whose best truth is already taken falls back to another truth it overlaps
    # enough (the COCO rule).
    t1 = [0.0, 0.0, 10.0, 10.0]
    t2 = [2.0, 0.0, 12.0, 10.0]
    a = [0.0, 0.0, 10.0, 10.0]  # IoU 1 with t1, 8/12 with t2
    b = [1.0, 0.0, 11.0, 10.0]  # IoU 9/11 with both; argmax picks t1 first
    iou = box_iou([a, b], [t1, t2])
    assert iou[0, 0] > iou[0, 1] >= 0.5
    assert iou[1, 0] == pytest.approx(iou[1, 1])
    assert iou[1, 1] >= 0.5
    m = match_detections([a, b], [t1, t2], pred_scores=[0.9, 0.8])
    assert m.pred_to_truth.tolist() == [0, 1]
    assert m.tp == 2
    assert m.fp == 0
    assert m.fn == 0


def test_match_empty_cases() -> None:
    none = np.zeros((0, 4))
    boxes = np.array([[0.0, 0.0, 1.0, 1.0], [2.0, 2.0, 3.0, 3.0]])
    # nothing to find, nothing reported: perfect
    m = match_detections(none, none)
    assert (m.tp, m.fp, m.fn) == (0, 0, 0)
    assert (m.precision, m.recall, m.f1) == (1.0, 1.0, 1.0)
    # truths but no predictions: everything missed
    m = match_detections(none, boxes)
    assert (m.tp, m.fp, m.fn) == (0, 0, 2)
    assert (m.precision, m.recall, m.f1) == (0.0, 0.0, 0.0)
    assert m.truth_to_pred.tolist() == [-1, -1]
    # predictions on a frame without truths: all false
    m = match_detections(boxes, none)
    assert (m.tp, m.fp, m.fn) == (0, 2, 0)
    assert (m.precision, m.recall, m.f1) == (0.0, 0.0, 0.0)
    assert m.pred_to_truth.tolist() == [-1, -1]


def test_match_with_detections_like_object_uses_its_scores() -> None:
    truth = [[0.0, 0.0, 10.0, 10.0]]
    pred = SimpleNamespace(
        xyxy_px=np.array([[0.0, 0.0, 10.0, 8.0], [0.0, 0.0, 10.0, 10.0]]),
        scores=np.array([0.2, 0.7]),
    )
    assert match_detections(pred, truth).pred_to_truth.tolist() == [-1, 0]
    # explicit scores override the object's
    assert match_detections(pred, truth, pred_scores=[0.7, 0.2]).pred_to_truth.tolist() == [0, -1]
    truth_obj = SimpleNamespace(xyxy_px=np.array(truth))
    assert match_detections(pred, truth_obj).tp == 1


def test_match_with_pomona_detections() -> None:
    core = pytest.importorskip("pomona.core")
    pred = core.Detections(np.array([[0.0, 0.0, 2.0, 1.0]]), scores=np.array([0.9]))
    truth = core.Detections(np.array([[0.0, 0.0, 1.0, 1.0]]))
    m = match_detections(pred, truth)
    assert m.tp == 1
    assert m.matched_iou[0] == 0.5


def test_match_bad_inputs() -> None:
    boxes = np.array([[0.0, 0.0, 1.0, 1.0]])
    with pytest.raises(InputError, match="pred_scores"):
        match_detections(boxes, boxes, pred_scores=[0.1, 0.2])
    with pytest.raises(InputError, match="pred_scores"):
        match_detections(boxes, boxes, pred_scores=[np.nan])
    with pytest.raises(InputError, match="truth_xyxy"):
        match_detections(boxes, np.zeros((1, 5)))
    with pytest.raises(InputError, match="pred_xyxy"):
        match_detections(np.zeros((2, 2)), boxes)
    for bad in (0.0, -0.1, 1.5):
        with pytest.raises(InputError, match="iou_threshold"):
            match_detections(boxes, boxes, iou_threshold=bad)


def test_match_result_is_frozen_and_json_ready() -> None:
    m = match_detections([[0.0, 0.0, 2.0, 1.0]], [[0.0, 0.0, 1.0, 1.0]], pred_scores=[0.5])
    with pytest.raises(AttributeError):
        m.tp = 3  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        m.pred_to_truth[0] = 5
    d = m.to_dict()
    assert json.loads(json.dumps(d)) == d
    assert type(d["tp"]) is int
    assert type(d["precision"]) is float
    assert d["matched_iou"] == [0.5]


@settings(database=None, max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(0, 15), m=st.integers(0, 10))
def test_match_invariants_under_permutation(seed: int, n: int, m: int) -> None:
    rng = np.random.default_rng(seed)
    truth = _random_boxes(rng, m, size=60.0)
    pred = np.vstack([truth + rng.normal(0, 2.0, truth.shape), _random_boxes(rng, n, 60.0)])
    pred[:, 2:] = np.maximum(pred[:, 2:], pred[:, :2])
    scores = rng.permutation(pred.shape[0]).astype(float) / max(pred.shape[0], 1)
    base = match_detections(pred, truth, pred_scores=scores)
    # bookkeeping: counts, one truth per prediction at most, IoU above threshold
    assert base.tp + base.fp == pred.shape[0]
    assert base.tp + base.fn == truth.shape[0]
    matched = base.pred_to_truth[base.pred_to_truth >= 0]
    assert len(set(matched.tolist())) == matched.size
    for i, j in enumerate(base.pred_to_truth):
        if j >= 0:
            assert base.truth_to_pred[j] == i
            assert base.matched_iou[i] >= 0.5
    # permuting predictions (with their scores) permutes the matches and nothing else
    perm = rng.permutation(pred.shape[0])
    moved = match_detections(pred[perm], truth, pred_scores=scores[perm])
    assert np.array_equal(moved.pred_to_truth, base.pred_to_truth[perm])
    assert (moved.tp, moved.fp, moved.fn) == (base.tp, base.fp, base.fn)
    # permuting truths relabels them
    tperm = rng.permutation(truth.shape[0])
    relabelled = match_detections(pred, truth[tperm], pred_scores=scores)
    inverse = np.append(np.argsort(tperm), -1)  # index -1 (unmatched) maps to -1
    expected = inverse[base.pred_to_truth]
    assert np.array_equal(relabelled.pred_to_truth, expected)


def test_detection_arrays_forms() -> None:
    boxes = [[0.0, 0.0, 1.0, 1.0]]
    b, s = detection_arrays(boxes)
    assert b.shape == (1, 4)
    assert s is None
    b, s = detection_arrays((boxes, [0.4]))
    assert s is not None
    assert s.tolist() == [0.4]
    b, s = detection_arrays(SimpleNamespace(xyxy_px=boxes))
    assert b.dtype == np.float64
    assert s is None
    with pytest.raises(InputError, match="frame 3 scores"):
        detection_arrays((boxes, [0.4, 0.5]), "frame 3")


# ---------------------------------------------------------------------------------------------
# average_precision


def _one_frame_example() -> tuple[list[Any], list[np.ndarray]]:
    truths = np.array([[0.0, 0.0, 10.0, 10.0], [20.0, 0.0, 30.0, 10.0]])
    preds = np.array(
        [
            [0.0, 0.0, 10.0, 10.0],  # score 0.9: TP (truth 0)
            [50.0, 0.0, 60.0, 10.0],  # score 0.8: FP
            [20.0, 0.0, 30.0, 10.0],  # score 0.7: TP (truth 1)
        ]
    )
    return [(preds, np.array([0.9, 0.8, 0.7]))], [truths]


def test_average_precision_all_point_hand_computed() -> None:
    preds, truths = _one_frame_example()
    # ranked: TP, FP, TP with 2 truths -> (r, p) = (0.5, 1), (0.5, 1/2), (1, 2/3)
    # envelope p_interp = 1, 2/3, 2/3; AP = 0.5 * 1 + 0 * 2/3 + 0.5 * 2/3 = 5/6
    assert average_precision(preds, truths) == pytest.approx(5 / 6)


def test_average_precision_eleven_point_hand_computed() -> None:
    preds, truths = _one_frame_example()
    # recall levels 0, 0.1, ..., 0.5 (6 levels) have max precision 1;
    # 0.6 ... 1.0 (5 levels) have max precision 2/3 -> AP = (6 + 5 * 2/3) / 11 = 28/33
    ap = average_precision(preds, truths, interpolation="11-point")
    assert ap == pytest.approx(28 / 33)


def test_average_precision_pools_frames() -> None:
    # frame 0: one truth, a TP at 0.9; frame 1: one truth, an FP at 0.95 and a TP at 0.5
    t = np.array([[0.0, 0.0, 10.0, 10.0]])
    far = np.array([[40.0, 40.0, 50.0, 50.0]])
    preds = [(t, [0.9]), (np.vstack([far, t]), [0.95, 0.5])]
    # ranked across frames: FP(0.95), TP(0.9), TP(0.5), 2 truths
    # (r, p) = (0, 0), (0.5, 1/2), (1, 2/3); envelope at r=0.5 is 2/3
    # AP = 0.5 * 2/3 + 0.5 * 2/3 = 2/3
    assert average_precision(preds, [t, t]) == pytest.approx(2 / 3)


def test_average_precision_empty_cases() -> None:
    none = np.zeros((0, 4))
    t = np.array([[0.0, 0.0, 1.0, 1.0]])
    assert average_precision([], []) == 1.0
    assert average_precision([(none, [])], [none]) == 1.0
    # predictions but no truths anywhere: nothing right
    assert average_precision([(t, [0.5])], [none]) == 0.0
    # truths but no predictions: nothing found
    assert average_precision([(none, [])], [t]) == 0.0
    # predictions that all miss
    assert average_precision([(t + 5.0, [0.5])], [t]) == 0.0


def test_average_precision_lowest_scored_false_positive_changes_nothing() -> None:
    preds, truths = _one_frame_example()
    boxes, scores = preds[0]
    ap = average_precision(preds, truths)
    more = [(np.vstack([boxes, [[80.0, 80.0, 90.0, 90.0]]]), np.append(scores, 0.01))]
    assert average_precision(more, truths) == pytest.approx(ap)
    # ... but a top-scored false positive lowers it
    top = [(np.vstack([boxes, [[80.0, 80.0, 90.0, 90.0]]]), np.append(scores, 0.99))]
    assert average_precision(top, truths) < ap


def test_average_precision_ties_do_not_depend_on_order() -> None:
    truth = np.array([[0.0, 0.0, 10.0, 10.0]])
    hit = [0.0, 0.0, 10.0, 10.0]
    miss = [50.0, 50.0, 60.0, 60.0]
    # one TP and one FP with the same score: a single operating point (r=1, p=1/2)
    ap_a = average_precision([(np.array([hit, miss]), [0.5, 0.5])], [truth])
    ap_b = average_precision([(np.array([miss, hit]), [0.5, 0.5])], [truth])
    assert ap_a == ap_b == pytest.approx(0.5)


def test_average_precision_bad_inputs() -> None:
    t = np.array([[0.0, 0.0, 1.0, 1.0]])
    with pytest.raises(InputError, match="per_frame_truths"):
        average_precision([(t, [0.5])], [t, t])
    with pytest.raises(InputError, match=r"per_frame_preds\[0\] scores"):
        average_precision([t], [t])
    with pytest.raises(InputError, match="interpolation"):
        average_precision([(t, [0.5])], [t], interpolation="101-point")  # type: ignore[arg-type]
    with pytest.raises(InputError, match=r"per_frame_truths\[1\]"):
        average_precision([(t, [0.5]), (t, [0.5])], [t, np.zeros((1, 3))])


@settings(database=None, max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_frames=st.integers(1, 6))
def test_average_precision_of_perfect_predictions_is_one(seed: int, n_frames: int) -> None:
    rng = np.random.default_rng(seed)
    truths = [_grid_truths(rng, int(rng.integers(1, 6))) for _ in range(n_frames)]
    preds = [(t.copy(), rng.uniform(0.1, 1.0, len(t))) for t in truths]
    assert average_precision(preds, truths) == pytest.approx(1.0)
    assert average_precision(preds, truths, interpolation="11-point") == pytest.approx(1.0)


@settings(database=None, max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_frames=st.integers(1, 5))
def test_average_precision_matches_reference_voc_procedure(seed: int, n_frames: int) -> None:
    rng = np.random.default_rng(seed)
    truths, preds = [], []
    for _ in range(n_frames):
        t = _grid_truths(rng, int(rng.integers(0, 6)))
        jittered = t + rng.normal(0.0, 3.0, t.shape)
        jittered[:, 2:] = np.maximum(jittered[:, 2:], jittered[:, :2] + 1.0)
        keep = rng.random(len(t)) < 0.8
        boxes = np.vstack([jittered[keep], _random_boxes(rng, int(rng.integers(0, 4)), 500.0)])
        truths.append(t)
        preds.append((boxes, rng.random(len(boxes))))  # distinct scores (almost surely)
    if sum(len(t) for t in truths) == 0:
        truths[0] = _grid_truths(rng, 1)
    for eleven in (False, True):
        expected = _reference_voc_ap(preds, truths, 0.5, eleven)
        got = average_precision(preds, truths, interpolation="11-point" if eleven else "all-point")
        assert got == pytest.approx(expected, abs=1e-12)
    # frame order does not matter
    order = rng.permutation(n_frames)
    shuffled = average_precision([preds[i] for i in order], [truths[i] for i in order])
    assert shuffled == pytest.approx(average_precision(preds, truths), abs=1e-12)


# ---------------------------------------------------------------------------------------------
# summarize_detections


def test_summary_pools_frame_counts() -> None:
    rng = np.random.default_rng(3)
    truths = [_grid_truths(rng, k) for k in (3, 0, 4, 2)]
    preds = []
    for t in truths:
        boxes = np.vstack([t[: max(len(t) - 1, 0)] + 1.0, _random_boxes(rng, 2, 500.0)])
        preds.append((boxes, rng.random(len(boxes))))
    summary = summarize_detections(preds, truths)
    per_frame = [
        match_detections(b, t, pred_scores=s) for (b, s), t in zip(preds, truths, strict=True)
    ]
    tp = sum(m.tp for m in per_frame)
    fp = sum(m.fp for m in per_frame)
    fn = sum(m.fn for m in per_frame)
    assert (summary.tp, summary.fp, summary.fn) == (tp, fp, fn)
    assert summary.n_frames == 4
    assert summary.n_truth == 9
    assert summary.n_pred == sum(len(b) for b, _ in preds)
    assert summary.precision == pytest.approx(tp / (tp + fp))
    assert summary.recall == pytest.approx(tp / (tp + fn))
    assert summary.ap == pytest.approx(average_precision(preds, truths))
    ious = np.concatenate([m.matched_iou[m.pred_to_truth >= 0] for m in per_frame])
    assert summary.mean_iou == pytest.approx(ious.mean())


def test_summary_score_threshold_equals_filtering_first() -> None:
    rng = np.random.default_rng(11)
    truths = [_grid_truths(rng, 5) for _ in range(3)]
    preds = []
    for t in truths:
        boxes = np.vstack([t + rng.normal(0, 2.0, t.shape), t + 0.5, _random_boxes(rng, 3, 500)])
        boxes[:, 2:] = np.maximum(boxes[:, 2:], boxes[:, :2])
        preds.append((boxes, rng.random(len(boxes))))
    thresholded = summarize_detections(preds, truths, score_threshold=0.5)
    filtered = [(b[s >= 0.5], s[s >= 0.5]) for b, s in preds]
    direct = summarize_detections(filtered, truths)
    assert (thresholded.tp, thresholded.fp, thresholded.fn) == (direct.tp, direct.fp, direct.fn)
    assert thresholded.mean_iou == pytest.approx(direct.mean_iou)
    # AP ignores the operating point
    assert thresholded.ap == pytest.approx(summarize_detections(preds, truths).ap)
    assert thresholded.score_threshold == 0.5


def test_summary_without_scores_has_no_ap() -> None:
    t = np.array([[0.0, 0.0, 1.0, 1.0]])
    summary = summarize_detections([t], [t])
    assert summary.ap is None
    assert summary.tp == 1
    assert summary.f1 == 1.0
    with pytest.raises(InputError, match="score_threshold"):
        summarize_detections([t], [t], score_threshold=0.3)


def test_summary_empty_and_json() -> None:
    summary = summarize_detections([], [])
    assert (summary.precision, summary.recall, summary.f1, summary.ap) == (1.0, 1.0, 1.0, 1.0)
    assert summary.mean_iou is None
    t = np.array([[0.0, 0.0, 1.0, 1.0]])
    d = summarize_detections([(t, [0.8])], [t]).to_dict()
    assert json.loads(json.dumps(d)) == d
    assert set(d) == {
        "n_frames",
        "n_pred",
        "n_truth",
        "tp",
        "fp",
        "fn",
        "precision",
        "recall",
        "f1",
        "mean_iou",
        "ap",
        "iou_threshold",
        "score_threshold",
        "interpolation",
    }
    assert d["ap"] == 1.0
    assert d["score_threshold"] is None
