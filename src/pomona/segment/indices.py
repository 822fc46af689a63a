"""Colour-index fruit segmentation baselines that 004 §1 compares the SVM with.

* ``2R − G − B`` with Otsu's threshold (Cai et al., 004 ref. [26]);
* the red chromaticity ``r = R / (R + G + B)`` above a threshold;
* a hue threshold (Slaughter and Harrell, 004 ref. [24]): red/orange hues, with minimum
  saturation and value so grey and black pixels are not taken.

Each returns a bool (H, W) fruit mask from an RGB uint8 image.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from pomona.errors import InputError, describe_array


def _rgb(rgb: Any) -> NDArray[np.uint8]:
    a = np.asarray(rgb)
    if a.dtype != np.uint8 or a.ndim != 3 or a.shape[2] != 3 or a.shape[0] == 0 or a.shape[1] == 0:
        raise InputError("rgb", "RGB uint8 array of shape (H, W, 3)", describe_array(a))
    return a


def exg_red_otsu(rgb: Any) -> NDArray[np.bool_]:
    """Fruit where ``2R − G − B`` exceeds Otsu's threshold of that index (004 ref. [26]).

    The index is clipped to [0, 255] before Otsu (negative values are green/blue: never fruit)."""
    import cv2

    a = _rgb(rgb).astype(np.int16)
    index = np.clip(2 * a[..., 0] - a[..., 1] - a[..., 2], 0, 255).astype(np.uint8)
    _, mask = cv2.threshold(index, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    return np.asarray(mask > 0)


def red_ratio_threshold(rgb: Any, *, threshold: float = 0.45) -> NDArray[np.bool_]:
    """Fruit where the red chromaticity ``R / (R + G + B)`` exceeds ``threshold``."""
    if not 0.0 < threshold < 1.0:
        raise InputError("threshold", "a value in (0, 1)", repr(threshold))
    a = _rgb(rgb).astype(np.float32)
    total = a.sum(axis=2)
    ratio = np.divide(a[..., 0], total, out=np.zeros_like(total), where=total > 0)
    return np.asarray(ratio > threshold)


def hue_threshold(
    rgb: Any,
    *,
    max_hue_deg: float = 25.0,
    min_hue_deg: float = 330.0,
    min_saturation: float = 0.35,
    min_value: float = 0.2,
) -> NDArray[np.bool_]:
    """Fruit where the hue is red/orange (``hue >= min_hue_deg`` or ``hue <= max_hue_deg``,
    degrees on the 0–360 circle) with saturation and value (both 0–1) above the minima
    (004 ref. [24], hue segmentation)."""
    import cv2

    hsv = cv2.cvtColor(_rgb(rgb), cv2.COLOR_RGB2HSV_FULL).astype(np.float32)
    hue = hsv[..., 0] * (360.0 / 256.0)
    sat = hsv[..., 1] / 255.0
    val = hsv[..., 2] / 255.0
    red = (hue >= min_hue_deg) | (hue <= max_hue_deg)
    return np.asarray(red & (sat >= min_saturation) & (val >= min_value))


BASELINES = {
    "2R-G-B+Otsu": exg_red_otsu,
    "R/(R+G+B)": red_ratio_threshold,
    "hue": hue_threshold,
}
"""The baselines by name, as the evaluation tables show them."""
