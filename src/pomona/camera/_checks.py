"""Input validation shared by :mod:`pomona.camera`; every failure is an :class:`InputError`
naming the input, what was expected and what was found."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from pomona.core.camera import CameraIntrinsics, StereoRig
from pomona.errors import InputError, describe_array

__all__ = [
    "check_depth_image",
    "check_intrinsics",
    "check_last_axis",
    "check_rig",
    "float_array",
]


def check_intrinsics(name: str, value: object) -> CameraIntrinsics:
    """``value`` if it is a :class:`CameraIntrinsics`, else an :class:`InputError`."""
    if not isinstance(value, CameraIntrinsics):
        raise InputError(name, "CameraIntrinsics", type(value).__name__)
    return value


def check_rig(name: str, value: object) -> StereoRig:
    """``value`` if it is a :class:`StereoRig`, else an :class:`InputError`."""
    if not isinstance(value, StereoRig):
        raise InputError(name, "StereoRig", type(value).__name__)
    return value


def float_array(
    name: str, value: Any, *, dtype: type[np.floating[Any]] = np.float64
) -> NDArray[Any]:
    """``value`` as a floating array of ``dtype`` (no copy when it already is one)."""
    if isinstance(value, np.ndarray) and value.dtype == dtype:
        return value
    try:
        array = np.asarray(value)
    except (TypeError, ValueError):
        raise InputError(name, "a numeric array", describe_array(value)) from None
    if array.dtype.kind not in "biuf":
        raise InputError(name, "a numeric array", describe_array(array))
    return np.asarray(array, dtype=dtype)


def check_last_axis(name: str, value: Any, size: int, layout: str) -> NDArray[np.float64]:
    """``value`` as float64 of shape ``(..., size)``; ``layout`` spells it (``"(..., 3)"``)."""
    array = float_array(name, value)
    if array.ndim == 0 or array.shape[-1] != size:
        raise InputError(name, f"an array of shape {layout}", describe_array(array))
    return array


def check_depth_image(
    name: str, value: Any, intrinsics: CameraIntrinsics, *, values: bool = True
) -> NDArray[np.float32]:
    """A (H, W) floating depth image of the intrinsics' size, as float32 (copied only if needed).

    With ``values`` the entries must be > 0 or NaN (pomona's invalid-depth marker): zeros, negative
    and infinite values are refused with the count found, so that raw sensor encodings (0 =
    invalid) are caught instead of silently becoming points at the camera centre.
    """
    array = np.asarray(value)
    if array.ndim != 2 or array.dtype.kind != "f":
        raise InputError(
            name,
            "floating-point metres of shape (H, W) with NaN for invalid pixels "
            "(convert uint16 millimetres at the reader)",
            describe_array(array),
        )
    if array.shape != intrinsics.shape_hw:
        raise InputError(
            name,
            f"shape {intrinsics.shape_hw} (H, W) to match the intrinsics "
            f"({intrinsics.width}x{intrinsics.height})",
            f"shape {array.shape}",
        )
    depth = np.asarray(array, dtype=np.float32)
    if values:
        ok = depth > 0
        ok &= depth < np.inf
        n_ok = int(np.count_nonzero(ok))
        if n_ok != depth.size:
            n_nan = int(np.count_nonzero(np.isnan(depth)))
            if n_ok + n_nan != depth.size:
                n_inf = int(np.count_nonzero(np.isinf(depth)))
                n_low = depth.size - n_ok - n_nan - n_inf
                found = ", ".join(
                    text
                    for count, text in (
                        (n_low, f"{n_low} zero or negative values"),
                        (n_inf, f"{n_inf} infinite values"),
                    )
                    if count
                )
                raise InputError(name, "finite depth > 0 m, NaN for invalid pixels", found)
    return depth
