"""Private helpers shared by the metric modules: input coercion, ratios and plain-Python casts."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pomona.errors import InputError, describe_array

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


def frozen(array: NDArray[Any]) -> NDArray[Any]:
    """Mark ``array`` read-only, so that frozen result objects are immutable all the way down."""
    array.flags.writeable = False
    return array


def as_float_array(
    value: ArrayLike, name: str, *, ndim: int, width: int | None = None
) -> FloatArray:
    """``value`` as a float64 array with ``ndim`` dimensions (and ``width`` columns if given).

    An empty sequence (``[]``) is accepted as an array with no rows. Non-numeric input, a wrong
    number of dimensions or columns raises :class:`InputError` naming ``name``.
    """
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(name, "a numeric array", describe_array(value)) from exc
    if ndim == 2 and array.ndim == 1 and array.size == 0:
        array = array.reshape(0, 0 if width is None else width)
    expected = f"a {ndim}-D array" if width is None else f"an array of shape (N, {width})"
    if array.ndim != ndim or (width is not None and array.shape[1] != width):
        raise InputError(name, expected, describe_array(array))
    return array


def require_same_shape(a: NDArray[Any], b: NDArray[Any], a_name: str, b_name: str) -> None:
    """Raise :class:`InputError` naming ``b_name`` if ``b`` does not have the shape of ``a``."""
    if a.shape != b.shape:
        raise InputError(
            b_name, f"the shape of {a_name}, {tuple(a.shape)}", f"shape {tuple(b.shape)}"
        )


def require_finite(array: FloatArray, name: str) -> None:
    """Raise :class:`InputError` naming ``name`` if ``array`` holds a NaN or an infinity."""
    bad = ~np.isfinite(array)
    if bad.any():
        first = tuple(int(i) for i in np.argwhere(bad)[0])
        index = first[0] if len(first) == 1 else first
        raise InputError(name, "finite values", f"{array[first]!r} at index {index}")


def ratio(numerator: int, denominator: int, *, nothing_at_all: bool) -> float:
    """``numerator / denominator``, with the package's rule for an empty denominator.

    A ratio whose denominator is zero is ``1.0`` when there was nothing at all to get right
    (``nothing_at_all``: nothing to find and nothing reported) and ``0.0`` otherwise. This keeps
    every figure finite (no NaN in ``--json`` output) and agrees with scikit-learn's
    ``zero_division=0`` everywhere except the all-empty case, which counts as perfect.
    """
    if denominator > 0:
        return numerator / denominator
    return 1.0 if nothing_at_all else 0.0


def opt_float(value: float | None) -> float | None:
    """``value`` as a plain Python float, or ``None``."""
    return None if value is None else float(value)
