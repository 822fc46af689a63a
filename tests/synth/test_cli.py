"""``pomona synth`` on the command line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest


def _main() -> object:
    try:
        import pomona.cli.synth  # noqa: F401  (registers the command)
        from pomona.cli import main
    except ImportError as err:  # the CLI package is assembled by other work in progress
        pytest.skip(f"pomona.cli is not importable yet: {err}")
    return main


def test_synth_list(capsys: pytest.CaptureFixture[str]) -> None:
    main = _main()
    assert main(["synth", "--list", "--json"]) == 0  # type: ignore[operator]
    listing = json.loads(capsys.readouterr().out)
    assert "tree-row" in listing["presets"]
    assert "dark" in listing["lighting"]


def test_synth_writes_a_dataset(tmp_path: Path) -> None:
    main = _main()
    out = tmp_path / "ds"
    code = main(
        [
            "synth",
            "--preset",
            "isolated-leaf",
            "--n",
            "2",
            "--seed",
            "3",  # type: ignore[operator]
            "--out",
            str(out),
            "--scale",
            "0.2",
            "--n-previews",
            "1",
        ]
    )
    assert code == 0
    assert (out / "annotations.json").is_file()
    assert len(list((out / "images").glob("*.png"))) == 2
    assert len(list((out / "previews").glob("*.png"))) >= 3


def test_synth_bad_preset_exits_non_zero(tmp_path: Path) -> None:
    main = _main()
    assert main(["synth", "--preset", "orchard", "--out", str(tmp_path / "x")]) == 1  # type: ignore[operator]
    assert main(["synth", "--out", str(tmp_path / "y")]) == 2  # type: ignore[operator]
