"""Exceptions raised by pomona.

Every error names the input it is about and says what was expected and what was found, so that a
user reading a batch log knows which file or argument to fix. The CLI turns any :class:`PomonaError`
into a one-line message and a non-zero exit status.
"""

from __future__ import annotations

from pathlib import Path


class PomonaError(Exception):
    """Base class of every error pomona raises on purpose."""


class InputError(PomonaError, ValueError):
    """An argument or array has the wrong type, shape, dtype, range or size.

    Args:
        name: what the input is (``"depth_m"``, ``"CameraIntrinsics.fx"``, ``"frame 12 depth"``).
        expected: what was expected, in words (``"float32 array of shape (480, 640)"``).
        got: what was found (``"uint16 array of shape (720, 1280)"``).
    """

    def __init__(self, name: str, expected: str, got: str) -> None:
        self.name = name
        self.expected = expected
        self.got = got
        super().__init__(f"{name}: expected {expected}, got {got}")


class DataFileError(PomonaError, OSError):
    """A file is missing, unreadable or malformed. The message names the file and, where it
    applies, the line or field that is wrong."""

    def __init__(self, path: str | Path, problem: str) -> None:
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class FrameMismatchError(PomonaError, ValueError):
    """Two transforms or points were combined whose coordinate frames do not agree."""


class MissingDependencyError(PomonaError, ImportError):
    """An optional extra is needed for this feature but is not installed."""

    def __init__(self, package: str, extra: str, feature: str) -> None:
        self.package = package
        self.extra = extra
        super().__init__(
            f"{feature} needs the optional package '{package}', which is not installed; "
            f"install it with: pip install 'pomona[{extra}]'"
        )


def describe_array(value: object) -> str:
    """A short description of an array-like for error messages: dtype and shape."""
    shape = getattr(value, "shape", None)
    dtype = getattr(value, "dtype", None)
    if shape is not None and dtype is not None:
        return f"{dtype} array of shape {tuple(shape)}"
    return f"{type(value).__name__} {value!r}"[:120]
