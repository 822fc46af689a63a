"""Tests of pomona.evaluate.pixel: per-class pixel metrics, confusion matrix, binary masks."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pomona.errors import InputError
from pomona.evaluate import mask_metrics, pixel_metrics

TRUTH = np.array([[0, 0, 1], [1, 1, 2], [2, 2, 255]])
PRED = np.array([[0, 1, 1], [1, 0, 2], [2, 1, 0]])
# counted (truth, pred) pairs, the 255 pixel ignored:
# (0,0) (0,1) (1,1) (1,1) (1,0) (2,2) (2,2) (2,1)


def test_pixel_metrics_hand_computed() -> None:
    r = pixel_metrics(
        PRED,
        TRUTH,
        class_ids=[0, 1, 2],
        class_names=["background", "fruit", "branch"],
        ignore_label=255,
    )
    assert r.n_pixels == 8
    assert r.n_ignored == 1
    bg, fruit, branch = r.classes
    # background: TP 1, FP 1 (truth 1 -> 0), FN 1 (truth 0 -> 1)
    assert (bg.tp, bg.fp, bg.fn) == (1, 1, 1)
    assert (bg.precision, bg.recall, bg.f1) == (0.5, 0.5, 0.5)
    assert bg.iou == pytest.approx(1 / 3)
    # fruit: TP 2, FP 2 (0 -> 1 and 2 -> 1), FN 1 (1 -> 0)
    assert (fruit.tp, fruit.fp, fruit.fn) == (2, 2, 1)
    assert fruit.precision == pytest.approx(0.5)
    assert fruit.recall == pytest.approx(2 / 3)
    assert fruit.f1 == pytest.approx(4 / 7)  # 2*2 / (2*2 + 2 + 1)
    assert fruit.iou == pytest.approx(2 / 5)  # 2 / (2 + 2 + 1)
    # branch: TP 2, FP 0, FN 1 (2 -> 1)
    assert (branch.tp, branch.fp, branch.fn) == (2, 0, 1)
    assert branch.precision == 1.0
    assert branch.recall == pytest.approx(2 / 3)
    assert branch.f1 == pytest.approx(0.8)
    assert branch.iou == pytest.approx(2 / 3)
    assert (branch.n_truth, branch.n_pred) == (3, 2)
    # pixel accuracy: 5 of 8 counted pixels right
    assert r.pixel_accuracy == pytest.approx(5 / 8)
    assert r.mean_iou == pytest.approx((1 / 3 + 2 / 5 + 2 / 3) / 3)
    assert r.mean_f1 == pytest.approx((0.5 + 4 / 7 + 0.8) / 3)
    # rows truth, columns prediction, last = other
    assert r.confusion.tolist() == [[1, 1, 0, 0], [1, 2, 0, 0], [0, 1, 2, 0], [0, 0, 0, 0]]
    assert r.confusion_labels == ("background", "fruit", "branch", "other")
    assert r.by_name("fruit") is fruit


def test_pixel_metrics_without_ignore_counts_everything() -> None:
    # the 255 truth pixel is now "other" and predicted 0: an FP of class 0
    r = pixel_metrics(PRED, TRUTH, class_ids=[0, 1, 2])
    assert r.n_pixels == 9
    assert r.n_ignored == 0
    assert r.classes[0].fp == 2
    assert r.confusion[3].tolist() == [1, 0, 0, 0]
    assert r.confusion_labels == ("0", "1", "2", "other")


def test_pixel_metrics_labels_outside_class_ids_go_to_other() -> None:
    truth = np.array([0, 1, 1, 3, 3, 4])
    pred = np.array([1, 1, 3, 1, 3, 5])
    r = pixel_metrics(pred, truth, class_ids=[1])
    fruit = r.classes[0]
    # truth 1 pixels: predicted 1 (TP), 3 (FN); truth non-1 predicted 1: two FPs
    assert (fruit.tp, fruit.fp, fruit.fn) == (1, 2, 1)
    # rows [1, other]: truth 1 -> (1, other) = (1, 1); truth 0/3/4 -> (1, other) = (2, 2).
    # Accuracy compares labels by value: 1 -> 1 and 3 -> 3 are right, 4 -> 5 is not: 2 / 6
    assert r.confusion.tolist() == [[1, 1], [2, 2]]
    assert r.pixel_accuracy == pytest.approx(2 / 6)


def test_pixel_metrics_absent_class_is_perfect_and_left_out_of_means() -> None:
    truth = np.array([[0, 1], [1, 1]])
    pred = np.array([[0, 1], [0, 1]])
    r = pixel_metrics(pred, truth, class_ids=[0, 1, 7])
    absent = r.classes[2]
    assert not absent.present
    assert (absent.precision, absent.recall, absent.f1, absent.iou) == (1.0, 1.0, 1.0, 1.0)
    # class 0: TP 1, FP 1 -> IoU 1/2; class 1: TP 2, FN 1 -> IoU 2/3
    assert r.mean_iou == pytest.approx((1 / 2 + 2 / 3) / 2)
    assert r.classes[0].present
    assert r.classes[1].present


def test_pixel_metrics_empty_maps() -> None:
    r = pixel_metrics(np.zeros((0, 5), int), np.zeros((0, 5), int), class_ids=[1])
    assert r.n_pixels == 0
    assert r.pixel_accuracy == 1.0
    assert r.mean_iou == 1.0
    # a map that is entirely ignored
    r = pixel_metrics(np.ones((2, 2), int), np.full((2, 2), 9), class_ids=[1], ignore_label=9)
    assert r.n_pixels == 0
    assert r.n_ignored == 4
    assert r.classes[0].tp == 0
    assert r.classes[0].fp == 0


def test_pixel_metrics_stack_pools_frames() -> None:
    rng = np.random.default_rng(5)
    truth = rng.integers(0, 3, (4, 16, 16))
    pred = rng.integers(0, 3, (4, 16, 16))
    pooled = pixel_metrics(pred, truth, class_ids=[0, 1, 2])
    parts = [pixel_metrics(p, t, class_ids=[0, 1, 2]) for p, t in zip(pred, truth, strict=True)]
    assert np.array_equal(pooled.confusion, sum(p.confusion for p in parts))


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"class_ids": []}, "class_ids"),
        ({"class_ids": [1, 1]}, "class_ids"),
        ({"class_ids": [0, 1], "class_names": ["a"]}, "class_names"),
        ({"class_ids": [0, 1], "ignore_label": 1}, "ignore_label"),
    ],
)
def test_pixel_metrics_bad_options(kwargs: dict[str, object], name: str) -> None:
    with pytest.raises(InputError, match=name):
        pixel_metrics(PRED, TRUTH, **kwargs)  # type: ignore[arg-type]


def test_pixel_metrics_bad_maps_name_the_input() -> None:
    with pytest.raises(InputError, match="truth_labels"):
        pixel_metrics(PRED, TRUTH[:2], class_ids=[0])
    with pytest.raises(InputError, match="pred_labels"):
        pixel_metrics(PRED.astype(float), TRUTH, class_ids=[0])
    with pytest.raises(InputError, match="truth_labels"):
        pixel_metrics(PRED, np.int64(3), class_ids=[0])


def test_pixel_metrics_json_and_immutability() -> None:
    r = pixel_metrics(PRED, TRUTH, class_ids=[0, 1, 2], ignore_label=255)
    d = r.to_dict()
    assert json.loads(json.dumps(d)) == d
    assert [c["class_id"] for c in d["classes"]] == [0, 1, 2]
    assert d["confusion"][1] == [1, 2, 0, 0]
    with pytest.raises(ValueError, match="read-only"):
        r.confusion[0, 0] = 9


@settings(database=None, max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(1, 5))
def test_pixel_metrics_invariants(seed: int, k: int) -> None:
    rng = np.random.default_rng(seed)
    shape = tuple(int(v) for v in rng.integers(1, 12, 2))
    truth = rng.integers(0, k + 2, shape)
    pred = np.where(rng.random(shape) < 0.6, truth, rng.integers(0, k + 2, shape))
    ids = list(range(k))
    r = pixel_metrics(pred, truth, class_ids=ids)
    assert int(r.confusion.sum()) == r.n_pixels == truth.size
    for c in r.classes:
        assert 0.0 <= c.iou <= c.f1 <= 1.0
        if c.present:
            # IoU and F1 (Dice) are tied: IoU = F1 / (2 - F1)
            assert c.iou == pytest.approx(c.f1 / (2 - c.f1))
            if c.precision + c.recall > 0:
                hm = 2 * c.precision * c.recall / (c.precision + c.recall)
                assert c.f1 == pytest.approx(hm)
        assert c.n_truth == int(np.count_nonzero(truth == c.class_id))
        assert c.n_pred == int(np.count_nonzero(pred == c.class_id))
    # reordering class_ids reorders the results, nothing else
    rev = pixel_metrics(pred, truth, class_ids=ids[::-1])
    assert [c.to_dict() for c in rev.classes] == [c.to_dict() for c in r.classes[::-1]]
    assert r.mean_iou == pytest.approx(rev.mean_iou)
    # swapping prediction and truth swaps precision and recall
    swapped = pixel_metrics(truth, pred, class_ids=ids)
    for a, b in zip(r.classes, swapped.classes, strict=True):
        assert a.precision == pytest.approx(b.recall)
        assert a.iou == pytest.approx(b.iou)


# ---------------------------------------------------------------------------------------------
# mask_metrics


def test_mask_metrics_hand_computed() -> None:
    truth = np.array([[1, 1, 0], [0, 1, 0]], dtype=bool)
    pred = np.array([[1, 0, 0], [1, 1, 1]], dtype=bool)
    m = mask_metrics(pred, truth)
    # TP 2 (0,0),(1,1); FP 2 (1,0),(1,2); FN 1 (0,1); TN 1 (0,2)
    assert (m.tp, m.fp, m.fn, m.tn) == (2, 2, 1, 1)
    assert m.precision == pytest.approx(0.5)
    assert m.recall == pytest.approx(2 / 3)
    assert m.f1 == pytest.approx(4 / 7)
    assert m.iou == pytest.approx(2 / 5)
    assert m.accuracy == pytest.approx(3 / 6)


def test_mask_metrics_empty_cases() -> None:
    empty = np.zeros((3, 3), dtype=bool)
    full = np.ones((3, 3), dtype=bool)
    m = mask_metrics(empty, empty)
    assert (m.precision, m.recall, m.f1, m.iou, m.accuracy) == (1.0, 1.0, 1.0, 1.0, 1.0)
    m = mask_metrics(empty, full)
    assert (m.precision, m.recall, m.f1, m.iou) == (0.0, 0.0, 0.0, 0.0)
    m = mask_metrics(full, empty)
    assert (m.precision, m.recall, m.f1, m.iou) == (0.0, 0.0, 0.0, 0.0)
    m = mask_metrics(np.zeros((0, 4), bool), np.zeros((0, 4), bool))
    assert m.accuracy == 1.0
    assert m.tn == 0


def test_mask_metrics_accepts_01_integers_and_agrees_with_pixel_metrics() -> None:
    rng = np.random.default_rng(2)
    truth = rng.integers(0, 2, (20, 30))
    pred = rng.integers(0, 2, (20, 30)).astype(np.uint8)
    m = mask_metrics(pred, truth)
    fruit = pixel_metrics(pred, truth, class_ids=[1]).classes[0]
    assert (m.tp, m.fp, m.fn) == (fruit.tp, fruit.fp, fruit.fn)
    assert (m.precision, m.recall, m.f1, m.iou) == (
        fruit.precision,
        fruit.recall,
        fruit.f1,
        fruit.iou,
    )
    assert m.tp + m.fp + m.fn + m.tn == truth.size


def test_mask_metrics_bad_inputs() -> None:
    mask = np.zeros((4, 4), dtype=bool)
    with pytest.raises(InputError, match="truth_mask"):
        mask_metrics(mask, np.zeros((4, 5), dtype=bool))
    with pytest.raises(InputError, match="pred_mask"):
        mask_metrics(np.full((4, 4), 2), mask)
    with pytest.raises(InputError, match="pred_mask"):
        mask_metrics(np.zeros((4, 4)), mask)
    assert set(mask_metrics(mask, mask).to_dict()) == {
        "tp",
        "fp",
        "fn",
        "tn",
        "precision",
        "recall",
        "f1",
        "iou",
        "accuracy",
    }
