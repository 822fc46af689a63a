"""Helpers shared by the dataset readers and writers: frame entries, cheap image-size probes,
polygon rasterisation in pomona's pixel convention, number formatting, small file utilities."""

from __future__ import annotations

import math
import struct
import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any, TypeVar

import cv2
import numpy as np
from numpy.typing import NDArray

from pomona.errors import DataFileError, InputError
from pomona.io._paths import (
    COLOR_IMAGE_SUFFIXES,
    decode_image,
    png_ihdr,
    read_bytes,
    read_text,
    write_bytes,
)

SPLIT_NAMES = ("train", "valid", "val", "test")
"""Split folder names listed first, in this order; other split names follow alphabetically."""

_Found = TypeVar("_Found", bound=tuple[Any, ...])


class DatasetWarning(UserWarning):
    """A non-fatal problem met while reading or writing a dataset (a skipped frame, a value
    clipped to the image). The message names the frame or file."""


def warn(message: str) -> None:
    warnings.warn(message, DatasetWarning, stacklevel=3)


@dataclass(frozen=True, slots=True)
class FrameEntry:
    """What a reader knows about one frame before reading any image.

    Args:
        frame_id: unique id within the dataset (``"train/IMG_1"`` when the dataset has splits).
        split: split name, or None.
        files: file paths by role: ``"color"``, ``"depth"``, ``"ir"``, ``"mask"``, ``"labels"``.
        meta: format-specific record (a COCO image record, a parsed XML ...).
    """

    frame_id: str
    split: str | None
    files: Mapping[str, Path]
    meta: Mapping[str, Any] = field(default_factory=dict)


def split_order(names: Iterable[str]) -> list[str]:
    """Known split names first (train, valid, val, test), then the others alphabetically."""
    names = list(dict.fromkeys(names))
    known = [n for n in SPLIT_NAMES if n in names]
    return known + sorted(n for n in names if n not in SPLIT_NAMES)


def select_split(
    root: Path, found: Sequence[_Found], split: str | None
) -> tuple[list[_Found], tuple[str, ...]]:
    """``(selected, all_splits)`` of the ``(split name or None, ...)`` tuples a reader ``found``:
    all of them when ``split`` is None, else those of that split (none is an error naming the
    splits there are)."""
    all_splits = tuple(f[0] for f in found if f[0] is not None)
    if split is None:
        return list(found), all_splits
    selected = [f for f in found if f[0] == split]
    if not selected:
        raise DataFileError(
            root, f"no split '{split}'; the splits are {list(all_splits) or 'none (one split)'}"
        )
    return selected, all_splits


def relative_id(path: Path, base: Path) -> str:
    """``path`` relative to ``base`` without its suffix, '/'-separated: the frame id of a file."""
    rel = path.relative_to(base)
    return PurePosixPath(*rel.parts).with_suffix("").as_posix()


def list_images(folder: Path) -> list[Path]:
    """Image files under ``folder`` (recursively), sorted by their relative path."""
    found = [
        p
        for p in folder.rglob("*")
        if p.suffix.lower() in COLOR_IMAGE_SUFFIXES and p.is_file() and not p.name.startswith(".")
    ]
    return sorted(found, key=lambda p: p.relative_to(folder).as_posix())


# -- image size from the file header ---------------------------------------------------------------
_SOF_MARKERS = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}


def image_size_hw(path: Path) -> tuple[int, int]:
    """``(height, width)`` of an image file, read from the PNG or JPEG header without decoding
    the pixels (other formats are decoded). Raises :class:`DataFileError` for a missing or
    unreadable file."""
    try:
        with path.open("rb") as handle:
            head = handle.read(32)
            ihdr = png_ihdr(head)
            if ihdr is not None:
                width, height = struct.unpack(">II", ihdr[:8])
                return (int(height), int(width))
            if head[:2] == b"\xff\xd8":
                handle.seek(2)
                size = _jpeg_size_hw(handle)
                if size is not None:
                    return size
    except FileNotFoundError:
        raise DataFileError(path, "image file not found") from None
    except OSError as err:
        raise DataFileError(path, f"cannot read the image: {err.strerror or err}") from None
    image = decode_image(path, expected="an image")
    return (int(image.shape[0]), int(image.shape[1]))


def _jpeg_size_hw(handle: Any) -> tuple[int, int] | None:
    while True:
        byte = handle.read(1)
        if not byte:
            return None
        if byte != b"\xff":
            continue
        marker = handle.read(1)
        while marker == b"\xff":  # fill bytes
            marker = handle.read(1)
        if not marker:
            return None
        code = marker[0]
        if code in (0x01, *range(0xD0, 0xDA)):  # standalone markers, no length
            if code == 0xD9:
                return None
            continue
        length_bytes = handle.read(2)
        if len(length_bytes) < 2:
            return None
        (length,) = struct.unpack(">H", length_bytes)
        if code in _SOF_MARKERS:
            body = handle.read(5)
            if len(body) < 5:
                return None
            height, width = struct.unpack(">HH", body[1:5])
            return (int(height), int(width))
        handle.seek(length - 2, 1)


# -- geometry --------------------------------------------------------------------------------------
def fill_polygons(
    polygons_px: Sequence[NDArray[np.float64]], shape_hw: tuple[int, int]
) -> NDArray[np.bool_]:
    """Rasterise polygons given in pomona pixel coordinates (pixel centres at integers) into an
    (H, W) bool mask: a pixel is set when its centre is inside (even-odd rule, half-open on the
    right and bottom edges, so a square with edges on pixel boundaries covers exactly the pixels
    it encloses). Several polygons are OR-ed (COCO stores an object in parts this way).
    ``cv2.fillPoly`` is not used: it also sets the pixels the outline touches."""
    h, w = shape_hw
    mask = np.zeros(shape_hw, dtype=bool)
    for poly in polygons_px:
        pts = np.asarray(poly, dtype=np.float64).reshape(-1, 2)
        if len(pts) < 3:
            continue
        x0, y0 = pts[:, 0], pts[:, 1]
        x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
        lo_row = max(math.ceil(float(y0.min())), 0)
        hi_row = min(math.ceil(float(y0.max())) - 1, h - 1)
        if hi_row < lo_row:
            continue
        rows = np.arange(lo_row, hi_row + 1, dtype=np.float64)
        ylo, yhi = np.minimum(y0, y1)[:, None], np.maximum(y0, y1)[:, None]
        crosses = (ylo <= rows) & (rows < yhi)  # (edges, rows); horizontal edges never cross
        dy = np.where(y1 != y0, y1 - y0, 1.0)[:, None]
        xs = x0[:, None] + (rows - y0[:, None]) / dy * (x1 - x0)[:, None]
        for r in range(rows.size):
            hits = np.sort(xs[crosses[:, r], r])
            for a, b in zip(hits[0::2], hits[1::2], strict=False):
                c0, c1 = max(math.ceil(a), 0), min(math.ceil(b), w)  # centres a <= u < b
                if c0 < c1:
                    mask[lo_row + r, c0:c1] ^= True
    return mask


def box_pixel_ranges(
    box_xyxy_px: NDArray[np.float64], shape_hw: tuple[int, int]
) -> tuple[tuple[int, int], tuple[int, int]]:
    """``((r0, r1), (c0, c1))``: the rows ``r0:r1`` and columns ``c0:c1`` (half-open slices,
    clipped to the image) of the pixels whose centres lie inside the box, pomona convention."""
    h, w = shape_hw
    x0, y0, x1, y1 = (float(v) for v in box_xyxy_px)
    c0, c1 = max(math.ceil(x0), 0), min(math.floor(x1), w - 1) + 1
    r0, r1 = max(math.ceil(y0), 0), min(math.floor(y1), h - 1) + 1
    return (r0, max(r1, r0)), (c0, max(c1, c0))


def box_pixels_mask(
    box_xyxy_px: NDArray[np.float64], shape_hw: tuple[int, int]
) -> NDArray[np.bool_]:
    """(H, W) mask of the pixels whose centres lie inside the box (pomona convention)."""
    (r0, r1), (c0, c1) = box_pixel_ranges(box_xyxy_px, shape_hw)
    mask = np.zeros(shape_hw, dtype=bool)
    mask[r0:r1, c0:c1] = True
    return mask


def mask_outline_polygon(mask: NDArray[np.bool_]) -> NDArray[np.float64] | None:
    """The outline of a mask's largest connected part as a (K, 2) polygon in pomona pixel
    coordinates, or None for an empty mask.

    The outline is traced on the mask upsampled 2x, so its vertices lie a quarter pixel outside
    the centres of the boundary pixels; :func:`fill_polygons` of it gives the mask back up to
    pixels at diagonal steps. Lossy: holes and smaller parts are dropped."""
    big = np.repeat(np.repeat(mask.astype(np.uint8), 2, axis=0), 2, axis=1)
    contours, _ = cv2.findContours(big, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return None
    largest = max(contours, key=lambda c: (cv2.contourArea(c), len(c)))
    points = largest.reshape(-1, 2).astype(np.float64)
    # upsampled pixel U has its centre at original coordinate (U - 0.5) / 2: the trace runs
    # through the outer boundary sub-pixels, a quarter pixel outside the boundary pixels' centres
    points = (points - 0.5) / 2.0
    if len(points) < 3:  # a one-pixel-wide sliver: use its bounding square
        (ax, ay), (bx, by) = points.min(axis=0), points.max(axis=0)
        return np.array([[ax - 0.25, ay - 0.25], [bx + 0.25, ay - 0.25], [bx + 0.25, by + 0.25],
                         [ax - 0.25, by + 0.25]])  # fmt: skip
    return points


def obb_corners_px(obb: NDArray[np.float64]) -> NDArray[np.float64]:
    """(4, 2) corners of ``cx, cy, w, h, angle_rad``, in order: start, along +w, +w+h, +h."""
    cx, cy, w, h, a = (float(v) for v in obb)
    ew = np.array([math.cos(a), math.sin(a)])
    eh = np.array([-math.sin(a), math.cos(a)])
    c = np.array([cx, cy])
    return np.stack(
        [
            c - w / 2 * ew - h / 2 * eh,
            c + w / 2 * ew - h / 2 * eh,
            c + w / 2 * ew + h / 2 * eh,
            c - w / 2 * ew + h / 2 * eh,
        ]
    )


def obb_from_corners_px(corners: NDArray[np.float64]) -> NDArray[np.float64]:
    """Inverse of :func:`obb_corners_px` for four corners in that order."""
    p = np.asarray(corners, dtype=np.float64).reshape(4, 2)
    c = p.mean(axis=0)
    d01, d12 = p[1] - p[0], p[2] - p[1]
    return np.array(
        [
            c[0],
            c[1],
            float(np.hypot(*d01)),
            float(np.hypot(*d12)),
            math.atan2(float(d01[1]), float(d01[0])),
        ]
    )


# -- numbers and JSON ------------------------------------------------------------------------------
def fmt(value: float) -> str:
    """Shortest text that reads back as the same float (``repr``); integral values without
    ``.0`` (``"3"``, not ``"3.0"``)."""
    number = float(value)
    if number.is_integer() and abs(number) < 1e15:
        return str(int(number))
    return repr(number)


_GRID = 256.0
_SNAP_TOL = 256e-10  # in 1/256 px: 1e-10 px, ~100x the float noise of a 10^4 px coordinate


def snap(value: float, unit: float = 1.0) -> float:
    """``value`` (in units of ``1/unit`` pixels, e.g. a normalised YOLO value with ``unit=W``)
    moved onto the 1/256-pixel grid when it lies within 1e-10 px of it, else unchanged.

    Converting between pixel and normalised coordinates leaves float noise of ~1e-13 px
    (``0.06060606060606066`` for 62/1023); snapping writes such a value as the one correctly
    rounded division ``62/1023`` again, so pixel-aligned labels read and re-written come back as
    the same text. Values off the grid (any sub-pixel position not a multiple of 1/256 px) are
    written unchanged; the change is never more than 1e-10 px.
    """
    q = float(value) * unit * _GRID
    r = round(q)
    if abs(q - r) < _SNAP_TOL:
        return (r / _GRID) / unit
    return float(value)


def json_scalar(value: Any) -> Any:
    """A NumPy value (scalar or array row) as JSON-able Python; NaN becomes None."""
    if isinstance(value, np.ndarray):
        return [json_scalar(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        if math.isnan(value):
            return None
        raise InputError("dataset value", "a finite number or NaN", repr(value))
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    return value


def column_spec(array: NDArray[Any], name: str) -> dict[str, Any]:
    """``{"dtype": ..., "shape": [...]}`` of a per-object data column (shape after the first
    axis); refuses object arrays, which JSON cannot describe."""
    if array.dtype.kind not in "biufUS":
        raise InputError(
            f"data column '{name}'", "a bool, number or string column", f"dtype {array.dtype}"
        )
    return {"dtype": array.dtype.str, "shape": list(array.shape[1:])}


def column_from_values(values: Sequence[Any], spec: Mapping[str, Any]) -> NDArray[Any]:
    dtype = np.dtype(spec["dtype"])
    tail = tuple(int(s) for s in spec.get("shape", ()))
    if dtype.kind == "f":
        cleaned: Any = _none_to_nan(list(values))
        return np.asarray(cleaned, dtype=dtype).reshape((len(values), *tail))
    return np.asarray(list(values), dtype=dtype).reshape((len(values), *tail))


def _none_to_nan(value: Any) -> Any:
    if value is None:
        return math.nan
    if isinstance(value, list):
        return [_none_to_nan(v) for v in value]
    return value


# -- files -----------------------------------------------------------------------------------------
def copy_file(src: Path, dst: Path) -> None:
    """Copy bytes (atomically at the destination)."""
    write_bytes(dst, read_bytes(src, what="file to copy", allow_empty=True))


def names_from_text(path: Path) -> tuple[str, ...]:
    """Class names from ``classes.txt`` / ``obj.names`` (one per line) or CVAT's
    ``labelmap.txt`` (``name:color:parts:actions``, ``#`` comments)."""
    lines = read_text(path, what="class-name file", allow_empty=True).splitlines()
    names = []
    for line in lines:
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        if path.name == "labelmap.txt":
            text = text.split(":", 1)[0].strip()
            if text == "background":
                continue
        names.append(text)
    return tuple(names)
