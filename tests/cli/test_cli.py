"""The ``pomona`` command: JSON outputs, dataset commands, exit codes on bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pomona.cli import main
from pomona.core import Detections, LabeledFrame, RGBDFrame
from pomona.io.datasets import write_dataset


def _run(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = main(list(args))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _tiny_yolo(root: Path, n: int = 3) -> Path:
    rng = np.random.default_rng(0)
    frames = []
    for i in range(n):
        color = rng.integers(0, 255, (40, 60, 3), dtype=np.uint8)
        boxes = np.array([[4.5, 5.5, 20.5, 30.5], [30.5, 2.5, 55.5, 12.5]])[: 1 + i % 2]
        frames.append(
            LabeledFrame(
                RGBDFrame(color, None, frame_id=f"img{i}"),
                Detections(boxes, class_names=("apple",)),
            )
        )
    write_dataset(frames, root, format="yolo")
    return root


def test_info_json_lists_extras(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(capsys, "info", "--json")
    assert code == 0
    data = json.loads(out)
    assert data["pomona"]
    assert set(data["optional"]) >= {"torch", "onnxruntime", "pyrealsense2", "rosbags", "open3d"}
    assert all(isinstance(v["available"], bool) for v in data["optional"].values())


def test_dataset_show_json_counts_objects(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    root = _tiny_yolo(tmp_path / "yolo")
    code, out, _ = _run(capsys, "dataset", "show", str(root), "--json", "--frames", "2")
    assert code == 0
    data = json.loads(out)
    assert data["format"] == "yolo"
    assert data["frames"] == 3
    assert data["objects"] == 1 + 2 + 1
    assert [f["objects"] for f in data["frames_listed"]] == [1, 2]


def test_dataset_convert_round_trip_via_cli(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    root = _tiny_yolo(tmp_path / "yolo")
    code, out, _ = _run(
        capsys, "dataset", "convert", str(root), str(tmp_path / "coco"), "--to", "coco", "--json"
    )
    assert code == 0
    assert json.loads(out)["objects"] == 4
    code, _, _ = _run(
        capsys, "dataset", "convert", str(tmp_path / "coco"), str(tmp_path / "back"), "--to", "yolo"
    )
    assert code == 0
    for name in ("img0", "img1", "img2"):
        original = (root / "labels" / f"{name}.txt").read_text()
        again = next((tmp_path / "back").rglob(f"{name}.txt")).read_text()
        assert again == original


def test_eval_detection_perfect_and_partial(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    root = _tiny_yolo(tmp_path / "truth")
    code, out, _ = _run(capsys, "eval", "detection", str(root), str(root), "--json")
    assert code == 0
    data = json.loads(out)
    assert (data["tp"], data["fp"], data["fn"]) == (4, 0, 0)
    assert data["ap"] == pytest.approx(1.0)
    partial = _tiny_yolo(tmp_path / "pred", n=2)  # img2 missing → its object is a miss
    code, out, _ = _run(capsys, "eval", "detection", str(root), str(partial), "--json")
    data = json.loads(out)
    assert (data["tp"], data["fn"], data["frames_without_predictions"]) == (3, 1, 1)
    assert data["recall"] == pytest.approx(0.75)


@pytest.mark.parametrize(
    "args",
    [
        ("dataset", "show", "/definitely/not/here"),
        ("dataset", "convert", "/definitely/not/here", "/tmp/x", "--to", "coco"),
        ("eval", "detection", "/definitely/not/here", "/definitely/not/here"),
    ],
)
def test_missing_input_fails_with_message(
    capsys: pytest.CaptureFixture[str], args: tuple[str, ...]
) -> None:
    code, _, err = _run(capsys, *args)
    assert code != 0
    assert "/definitely/not/here" in err
    assert "Traceback" not in err


def test_malformed_label_line_names_file_and_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    root = _tiny_yolo(tmp_path / "yolo")
    (root / "labels" / "img1.txt").write_text("0 0.5 0.5 0.2\n")
    code, _, err = _run(capsys, "dataset", "show", str(root), "--frames", "3")
    assert code == 1
    assert "img1.txt" in err
    assert "line 1" in err


def test_usage_error_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, _ = _run(capsys, "no-such-command")
    assert code == 2


def test_typer_exit_code_reaches_the_shell(capsys: pytest.CaptureFixture[str]) -> None:
    import typer

    from pomona.cli.app import bench_app

    @bench_app.command("exit-three-for-test")
    def _exit_three() -> None:
        raise typer.Exit(code=3)

    code, _, _ = _run(capsys, "bench", "exit-three-for-test")
    assert code == 3
