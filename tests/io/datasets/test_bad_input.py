"""Bad input never loses work: a frame that cannot be read or written is listed in the summary's
``failed`` and every other frame is written, for every output format and from the CLI."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest

from pomona.cli import main
from pomona.core import LabeledFrame
from pomona.errors import DataFileError
from pomona.io.datasets import DatasetWarning, convert_dataset, open_dataset, write_dataset

GOOD = ("a", "b", "c")


def _bad_yolo(root: Path) -> Path:
    """A YOLO dataset of five frames: three good ones, one with a malformed label file
    (``badlabel``), one whose image is not an image (``corrupt``)."""
    (root / "images").mkdir(parents=True)
    (root / "labels").mkdir()
    rng = np.random.default_rng(0)
    for name in (*GOOD, "badlabel"):
        image = rng.integers(0, 255, (20, 30, 3), dtype=np.uint8)
        assert cv2.imwrite(str(root / "images" / f"{name}.png"), image)
        (root / "labels" / f"{name}.txt").write_text("0 0.5 0.5 0.4 0.4\n1 0.2 0.3 0.2 0.2\n")
    (root / "labels" / "badlabel.txt").write_text("0 0.5 0.5 0.4 0.4\n0 0.5 oops 0.1 0.1\n")
    (root / "images" / "corrupt.png").write_bytes(b"this is not a PNG file at all")
    (root / "labels" / "corrupt.txt").write_text("0 0.5 0.5 0.4 0.4\n")
    (root / "data.yaml").write_text("names: [apple, pear]\n")
    return root


def _check_failed(failed: list[dict[str, str]]) -> None:
    assert [f["frame_id"] for f in failed] == ["badlabel", "corrupt"]
    assert "badlabel.txt" in failed[0]["error"]
    assert "line 2" in failed[0]["error"]
    assert "'oops' is not a number" in failed[0]["error"]
    assert "corrupt.png" in failed[1]["error"]


@pytest.mark.parametrize("to", ["coco", "voc", "pomona", "yolo"])
def test_convert_writes_every_good_frame_and_lists_the_failed(tmp_path: Path, to: str):
    src = _bad_yolo(tmp_path / "src")
    with pytest.warns(DatasetWarning) as caught:
        summary = convert_dataset(src, tmp_path / "out", to=to)
    messages = [str(w.message) for w in caught]
    assert sum("not written" in m for m in messages) == 2
    assert any("frame 'badlabel' not written" in m and "badlabel.txt" in m for m in messages)
    assert any("frame 'corrupt' not written" in m and "corrupt.png" in m for m in messages)
    _check_failed(summary["failed"])
    assert summary["skipped"] == []
    assert summary["frames_read"] == 5
    assert (summary["frames"], summary["objects"]) == (3, 6)
    assert summary["files"]  # the annotation files are written
    out = open_dataset(tmp_path / "out")
    assert sorted(out.frame_ids) == list(GOOD)
    assert out.class_names == ("apple", "pear")
    for i in range(len(out)):
        assert len(out[i].truth) == 2
    # nothing of the failed frames is left in the output folder
    leftovers = [p for p in (tmp_path / "out").rglob("*") if "badlabel" in p.name]
    assert leftovers == []
    assert not [p for p in (tmp_path / "out").rglob("*") if "corrupt" in p.name]


def test_strict_raises_the_first_error(tmp_path: Path):
    src = _bad_yolo(tmp_path / "src")
    with pytest.raises(DataFileError, match=r"badlabel.txt: line 2"):
        convert_dataset(src, tmp_path / "out", to="coco", strict=True)
    ds = open_dataset(src)
    with pytest.raises(DataFileError, match=r"badlabel\.txt"):
        write_dataset(ds, tmp_path / "out2", format="yolo", strict=True)


def test_a_frame_failing_half_way_leaves_no_entry_and_no_file(tmp_path: Path, frames):
    """The depth map of one pomona frame is corrupt: its colour image is copied before the
    depth is decoded (to re-encode it as .npy), then the frame fails; the copy is removed and
    annotations.json has no record of it."""
    write_dataset(frames, tmp_path / "p", format="pomona")
    src = open_dataset(tmp_path / "p")
    victim = src.frame_ids[1]
    depth_file = src.files(1)["depth"]
    depth_file.write_bytes(b"\x89PNG\r\n\x1a\n broken")
    with pytest.warns(DatasetWarning, match=f"frame '{victim}' not written"):
        summary = convert_dataset(tmp_path / "p", tmp_path / "q", to="pomona", depth_encoding="npy")
    assert [f["frame_id"] for f in summary["failed"]] == [victim]
    assert depth_file.name in summary["failed"][0]["error"]
    assert summary["frames"] == len(frames) - 1
    assert summary["images_copied"] == len(frames) - 1
    doc = json.loads((tmp_path / "q" / "annotations.json").read_text())
    assert victim not in [r["frame_id"] for r in doc["images"]]
    assert [r["id"] for r in doc["images"]] == list(range(1, len(frames)))
    image_ids = {r["id"] for r in doc["images"]}
    assert all(a["image_id"] in image_ids for a in doc["annotations"])
    assert not list((tmp_path / "q").rglob(f"{victim}.*"))
    again = open_dataset(tmp_path / "q")
    assert sorted(again.frame_ids) == sorted(f for f in src.frame_ids if f != victim)
    for i in range(len(again)):
        assert again[i].frame.depth_m is not None


def test_a_failing_frame_iterable_is_reported(tmp_path: Path, frames):
    def gen() -> Iterator[LabeledFrame]:
        yield frames[0]
        yield frames[1]
        raise DataFileError(tmp_path / "x.png", "cannot read the image")

    with pytest.warns(DatasetWarning, match=r"frame 'frames\[2\]' not written: .*x.png"):
        summary = write_dataset(gen(), tmp_path / "out", format="coco")
    assert summary["frames"] == 2
    assert summary["failed"] == [
        {"frame_id": "frames[2]", "error": f"{tmp_path / 'x.png'}: cannot read the image"}
    ]
    with pytest.raises(DataFileError, match=r"x\.png"):
        write_dataset(gen(), tmp_path / "out2", format="coco", strict=True)

    # an iterator that goes on after a failure (map) gets its later frames written too
    def load(k: int) -> LabeledFrame:
        if k == 1:
            raise DataFileError(tmp_path / "one.png", "cannot read the image")
        return frames[k]

    with pytest.warns(DatasetWarning, match=r"frame 'frames\[1\]' not written"):
        summary = write_dataset(map(load, range(4)), tmp_path / "out3", format="coco")
    assert summary["frames"] == 3
    assert [f["frame_id"] for f in summary["failed"]] == ["frames[1]"]

    class Stuck:
        def __iter__(self) -> Stuck:
            return self

        def __next__(self) -> LabeledFrame:
            raise DataFileError(tmp_path / "stuck.png", "cannot read the image")

    with pytest.warns(DatasetWarning, match="stuck"):
        summary = write_dataset(Stuck(), tmp_path / "out4", format="coco")
    assert [f["frame_id"] for f in summary["failed"]] == ["frames[0]"]


def test_cli_convert_prints_the_failures_and_exits_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
):
    src = _bad_yolo(tmp_path / "src")
    dst = tmp_path / "coco"
    code = main(["dataset", "convert", str(src), str(dst), "--to", "coco", "--json"])
    captured = capsys.readouterr()
    assert code == 1
    summary = json.loads(captured.out)
    _check_failed(summary["failed"])
    assert summary["frames"] == 3
    assert "badlabel.txt" in captured.err
    assert "corrupt.png" in captured.err
    assert "Traceback" not in captured.err
    assert sorted(open_dataset(dst).frame_ids) == list(GOOD)
    # the table output says the same; a clean dataset still exits 0
    code = main(["dataset", "convert", str(src), str(tmp_path / "voc"), "--to", "voc"])
    captured = capsys.readouterr()
    assert code == 1
    assert "2 of 5 frames not written" in captured.err
    clean = tmp_path / "clean"
    convert_dataset(tmp_path / "voc", clean, to="yolo")
    code = main(["dataset", "convert", str(clean), str(tmp_path / "again"), "--to", "coco"])
    assert code == 0
    assert "not written" not in capsys.readouterr().err
