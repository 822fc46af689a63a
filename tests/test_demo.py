"""``pomona demo`` end to end on small synthetic scenes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pomona.cli import main
from pomona.core import results_from_json
from pomona.demo import run_demo
from pomona.io import open_dataset


def test_demo_writes_dataset_results_and_report(tmp_path: Path) -> None:
    summary = run_demo(tmp_path / "demo", n=2, seed=3, preset="cluster")
    dataset = open_dataset(summary.dataset_dir)
    assert len(dataset) == 2
    truth_count = sum(len(dataset.truth(i, masks=False)) for i in range(len(dataset)))
    results = results_from_json((tmp_path / "demo" / "results.json").read_text())
    assert [r.frame_id for r in results] == dataset.frame_ids
    assert sum(len(r.fruits) for r in results) == truth_count == summary.fruits_true
    csv_rows = (tmp_path / "demo" / "fruits.csv").read_text().splitlines()
    assert len(csv_rows) == 1 + truth_count
    report = summary.report.read_text()
    for result in results:
        assert result.frame_id in report
        for fruit in result.fruits:
            if "too_little_depth" in fruit.quality.flags:
                assert fruit.diameter_equatorial_mm is None
    for image in (tmp_path / "demo" / "overlays").iterdir():
        assert image.name in report
    assert (tmp_path / "demo" / "plots" / "sizes.png").stat().st_size > 1000
    assert "plots/sizes.png" in report
    # close fruit (0.4–0.9 m) with little noise: the sizes must be in the right range
    assert summary.equatorial is not None
    assert summary.equatorial["mae_mm"] < 12.0
    assert summary.polar is not None
    assert summary.polar["mae_mm"] < 12.0
    assert summary.center is not None
    assert summary.center["median_mm"] < 10.0


def test_demo_cli_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(
        ["demo", "--out", str(tmp_path / "d"), "--n", "1", "--preset", "close-shot", "--json"]
    )
    assert code == 0
    data = json.loads(capsys.readouterr().out)
    assert data["frames"] == 1
    assert Path(data["report"]).is_file()


def test_demo_refuses_unknown_preset(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["demo", "--out", str(tmp_path / "d"), "--preset", "moon-orchard"])
    assert code == 1
    assert "preset" in capsys.readouterr().err
