"""Validation helpers shared by the core types: each raises :class:`~pomona.errors.InputError`
naming the input, what was expected and what was found."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import DTypeLike, NDArray

from pomona.errors import InputError, describe_array


def finite_float(name: str, value: object, *, positive: bool = False) -> float:
    """``value`` as a finite float (strictly positive if asked)."""
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(name, "a finite number", repr(value)) from None
    if not math.isfinite(number):
        raise InputError(name, "a finite number", repr(value))
    if positive and number <= 0:
        raise InputError(name, "a number > 0", repr(value))
    return number


def positive_int(name: str, value: object) -> int:
    """``value`` as an int > 0 (bools and non-integral floats are refused)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        else:
            raise InputError(name, "a positive integer", repr(value))
    if int(value) <= 0:
        raise InputError(name, "a positive integer", repr(value))
    return int(value)


def frozen_array(
    name: str,
    value: Any,
    *,
    dtype: DTypeLike | None = None,
    shape: tuple[int | None, ...] | None = None,
    finite: bool = False,
) -> NDArray[Any]:
    """A read-only copy of ``value`` with the given dtype, checked against ``shape``.

    ``None`` entries in ``shape`` accept any length along that axis.
    """
    try:
        array = np.array(value, dtype=dtype, copy=True)
    except (TypeError, ValueError):
        expected = f"array-like of {np.dtype(dtype).name}" if dtype is not None else "array-like"
        raise InputError(name, expected, describe_array(value)) from None
    if shape is not None:
        ok = array.ndim == len(shape) and all(
            want is None or want == got for want, got in zip(shape, array.shape, strict=True)
        )
        if not ok:
            wanted = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
            raise InputError(name, f"array of shape {wanted}", describe_array(array))
    if finite and array.size and not np.all(np.isfinite(array)):
        raise InputError(name, "finite values only", "NaN or infinite entries")
    array.setflags(write=False)
    return array


def readonly(array: NDArray[Any]) -> NDArray[Any]:
    """Mark ``array`` read-only (no copy) and return it."""
    array.setflags(write=False)
    return array


def arrays_equal(a: NDArray[Any] | None, b: NDArray[Any] | None) -> bool:
    """Exact equality of two optional arrays, treating NaN as equal to NaN."""
    if a is None or b is None:
        return a is None and b is None
    if a.shape != b.shape:
        return False
    if a.dtype.kind in "fc":
        return bool(np.array_equal(a, b, equal_nan=True))
    return bool(np.array_equal(a, b))
