"""A foreign or truncated model file gives an error naming the file and what was expected."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("torch")

from pomona.deep.modelfile import load_checkpoint
from pomona.errors import DataFileError


def test_garbage_pt_names_file_and_expected(tmp_path: Path) -> None:
    bad = tmp_path / "junk.pt"
    bad.write_bytes(b"this is not a checkpoint\n")
    with pytest.raises(
        DataFileError, match=r"junk\.pt.*not a readable torch checkpoint.*pomona train"
    ):
        load_checkpoint(bad)


def test_truncated_checkpoint(tmp_path: Path) -> None:
    import torch

    good = tmp_path / "good.pt"
    torch.save({"weights": torch.zeros(1000)}, good)
    cut = tmp_path / "cut.pt"
    cut.write_bytes(good.read_bytes()[:200])
    with pytest.raises(DataFileError, match=r"cut\.pt.*not a readable torch checkpoint"):
        load_checkpoint(cut)
