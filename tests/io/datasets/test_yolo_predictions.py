"""YOLO prediction files (Ultralytics ``save_conf=True``): a trailing confidence per line is read
into ``Detections.scores``, written back as the last column, and ``pomona eval detection`` uses
it."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from pomona.cli import main
from pomona.core import Detections, LabeledFrame, RGBDFrame
from pomona.errors import DataFileError, InputError
from pomona.io.datasets import convert_dataset, open_dataset, write_dataset

BOXES = np.array([[4.5, 5.5, 20.5, 30.5], [30.5, 2.5, 55.5, 12.5]])


def _frame(frame_id: str, boxes: np.ndarray, scores: np.ndarray | None = None) -> LabeledFrame:
    color = np.random.default_rng(len(frame_id)).integers(0, 255, (40, 60, 3), dtype=np.uint8)
    det = Detections(boxes, scores=scores, class_names=("apple",))
    return LabeledFrame(RGBDFrame(color, None, frame_id=frame_id), det)


def _lines(root: Path, name: str) -> list[list[str]]:
    return [ln.split() for ln in (root / "labels" / f"{name}.txt").read_text().splitlines()]


def test_scores_are_written_as_a_sixth_column_and_read_back(tmp_path: Path):
    pred = [_frame("img0", BOXES, np.array([0.9, 0.25])), _frame("img1", BOXES[:1])]
    summary = write_dataset(pred, tmp_path / "p", format="yolo")
    assert summary["frames_with_conf"] == 1
    lines = _lines(tmp_path / "p", "img0")
    assert [len(ln) for ln in lines] == [6, 6]
    assert [ln[-1] for ln in lines] == ["0.9", "0.25"]
    assert [len(ln) for ln in _lines(tmp_path / "p", "img1")] == [5]  # all scores 1: plain label
    ds = open_dataset(tmp_path / "p")
    t = ds.truth(ds.index_of("img0"))
    np.testing.assert_array_equal(t.scores, [0.9, 0.25])
    np.testing.assert_allclose(t.xyxy_px, BOXES, atol=1e-9)
    np.testing.assert_array_equal(ds.truth(ds.index_of("img1")).scores, [1.0])


def test_save_conf_option(tmp_path: Path):
    truth = [_frame("img0", BOXES)]
    write_dataset(truth, tmp_path / "t", format="yolo", save_conf=True)
    assert [ln[-1] for ln in _lines(tmp_path / "t", "img0")] == ["1", "1"]
    pred = [_frame("img0", BOXES, np.array([0.5, 0.75]))]
    write_dataset(pred, tmp_path / "f", format="yolo", save_conf=False)
    assert [len(ln) for ln in _lines(tmp_path / "f", "img0")] == [5, 5]


def test_ultralytics_prediction_files_round_trip_as_text(tmp_path: Path):
    """Read and re-written (YOLO → YOLO, and YOLO → COCO → YOLO), prediction lines come back as
    the same text."""
    root = tmp_path / "pred"
    (root / "images").mkdir(parents=True)
    (root / "labels").mkdir()
    assert cv2.imwrite(str(root / "images" / "a.png"), np.zeros((10, 20, 3), np.uint8))
    text = "0 0.5 0.5 0.25 0.4 0.87654\n1 0.125 0.3 0.15 0.2 0.031\n"
    (root / "labels" / "a.txt").write_text(text)
    (root / "data.yaml").write_text("names: [apple, pear]\n")
    convert_dataset(root, tmp_path / "y", to="yolo")
    assert (tmp_path / "y" / "labels" / "a.txt").read_text() == text
    summary = convert_dataset(root, tmp_path / "c", to="coco")
    doc = json.loads(Path(summary["files"][0]).read_text())
    assert [a["score"] for a in doc["annotations"]] == [0.87654, 0.031]
    convert_dataset(tmp_path / "c", tmp_path / "y2", to="yolo")
    assert (tmp_path / "y2" / "labels" / "a.txt").read_text() == text


def test_obb_and_segment_predictions_round_trip_their_scores(tmp_path: Path):
    obb = np.array([[20.0, 15.0, 12.0, 6.0, 0.3], [40.0, 20.0, 8.0, 8.0, -0.2]])
    box = np.array([[12.0, 10.0, 28.0, 20.0], [34.0, 14.0, 46.0, 26.0]])
    det = Detections(box, scores=[0.6, 0.125], obb_px=obb, class_names=("apple",))
    color = np.zeros((40, 60, 3), np.uint8)
    lf = LabeledFrame(RGBDFrame(color, None, frame_id="o"), det)
    write_dataset([lf], tmp_path / "o", format="yolo", task="obb")
    assert [len(ln) for ln in _lines(tmp_path / "o", "o")] == [10, 10]
    t = open_dataset(tmp_path / "o").truth(0)
    np.testing.assert_array_equal(t.scores, [0.6, 0.125])
    np.testing.assert_allclose(t.obb_px, obb, atol=1e-9)

    v, u = np.mgrid[:40, :60]
    masks = np.stack([(u - 15) ** 2 + (v - 10) ** 2 <= 30, (u - 40) ** 2 + (v - 25) ** 2 <= 50])
    det = Detections.from_masks(masks, scores=[0.7, 0.2], class_names=("apple",))
    lf = LabeledFrame(RGBDFrame(color, None, frame_id="s"), det)
    write_dataset([lf], tmp_path / "s", format="yolo", task="segment")
    lines = _lines(tmp_path / "s", "s")
    assert all(len(ln) % 2 == 0 for ln in lines)  # class + coordinate pairs + conf
    ds = open_dataset(tmp_path / "s")
    assert ds.task == "segment"
    t = ds.truth(0)
    np.testing.assert_array_equal(t.scores, [0.7, 0.2])
    np.testing.assert_array_equal(t.masks, masks)


def test_a_file_mixing_lines_with_and_without_confidence_is_an_error(tmp_path: Path):
    root = tmp_path / "m"
    (root / "images").mkdir(parents=True)
    (root / "labels").mkdir()
    assert cv2.imwrite(str(root / "images" / "a.png"), np.zeros((10, 20, 3), np.uint8))
    # a polygon that lost a coordinate would look like a shorter polygon plus a confidence
    (root / "labels" / "a.txt").write_text("0 .1 .1 .2 .1 .2 .2 .1 .2\n0 .5 .5 .6 .5 .6 .6 .5\n")
    with pytest.raises(DataFileError, match=r"a.txt: line 2: line 2 ends in a confidence"):
        open_dataset(root, class_names=["apple"]).truth(0)


def test_the_writer_refuses_a_score_outside_0_1():
    # scores outside [0, 1] are refused by Detections already; guard the writer anyway
    from pomona.io.datasets._write import WriteItem
    from pomona.io.datasets.yolo import _label_lines

    item = WriteItem.from_labeled(_frame("x", BOXES, np.array([0.5, 1.0])))
    object.__setattr__(item.truth, "scores", np.array([0.5, 2.0]))
    with pytest.raises(InputError, match="confidence in \\[0, 1\\]"):
        _label_lines(item, np.zeros(2, dtype=np.int64), "detect", True)


def test_eval_detection_on_a_yolo_prediction_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
):
    truth = [_frame(f"img{i}", BOXES[: 1 + i % 2]) for i in range(3)]
    write_dataset(truth, tmp_path / "truth", format="yolo")
    # predictions: every object found (scores 0.9 / 0.8), plus one false positive at 0.1
    fp = np.array([[40.5, 25.5, 55.5, 38.5]])
    pred = [
        _frame(f.frame_id, np.vstack([f.truth.xyxy_px, fp]), [*[0.9, 0.8][: len(f.truth)], 0.1])
        for f in truth
    ]
    write_dataset(pred, tmp_path / "pred", format="yolo")
    assert all(len(ln) == 6 for ln in _lines(tmp_path / "pred", "img1"))
    t, p = str(tmp_path / "truth"), str(tmp_path / "pred")
    assert main(["eval", "detection", t, p, "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert (data["tp"], data["fp"], data["fn"]) == (4, 3, 0)
    assert data["ap"] == pytest.approx(1.0)  # the false positives score lowest
    assert main(["eval", "detection", t, p, "--json", "--score-threshold", "0.5"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert (data["tp"], data["fp"], data["fn"]) == (4, 0, 0)
