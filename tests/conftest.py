"""Fixtures shared by the whole test suite.

Real datasets live in ``../shared/data`` beside the repository (never copied into it); tests that
need them take the ``shared_data`` / ``ak_apple`` / ``fuji_sfm`` fixtures, which skip with a
message naming the missing folder when it is absent.
"""

from __future__ import annotations

from pathlib import Path

import pytest

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def _require(path: Path) -> Path:
    if not path.is_dir():
        pytest.skip(f"real-data test: {path} (../shared/data) is absent")
    return path


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data``, or a skip."""
    return _require(SHARED_DATA)


@pytest.fixture(scope="session")
def ak_apple() -> Path:
    """``../shared/data/ak-apple-rgbd``, or a skip."""
    return _require(SHARED_DATA / "ak-apple-rgbd")


@pytest.fixture(scope="session")
def fuji_sfm() -> Path:
    """``../shared/data/fuji-sfm``, or a skip."""
    return _require(SHARED_DATA / "fuji-sfm")
