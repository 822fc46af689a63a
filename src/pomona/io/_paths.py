"""Shared helpers of the file readers and writers in :mod:`pomona.io`.

Every failure here is a :class:`~pomona.errors.DataFileError` that names the file and says what is
wrong with it (missing, a directory, empty, not the kind of file expected), so that callers never
see OpenCV's silent ``None`` or a traceback from deep inside a decoder.

Images are decoded from bytes read in Python (``cv2.imdecode``) rather than by ``cv2.imread``, so
paths with non-ASCII characters work on every platform and a missing file is told apart from an
undecodable one.
"""

from __future__ import annotations

import io
import os
import uuid
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from pomona.errors import DataFileError

__all__ = [
    "COLOR_IMAGE_SUFFIXES",
    "PNG_SIGNATURE",
    "StrPath",
    "as_path",
    "decode_image",
    "describe_image",
    "encode_image",
    "load_npy",
    "npy_bytes",
    "png_ihdr",
    "read_bytes",
    "read_text",
    "require_suffix",
    "sniff_kind",
    "write_bytes",
    "write_text",
]

StrPath = str | os.PathLike[str]
"""A file path: ``str`` or any ``os.PathLike[str]`` such as :class:`pathlib.Path`."""

COLOR_IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")
"""Suffixes (lower case) of the colour images :func:`pomona.io.images.read_color` reads, and so of
the image files the dataset readers list."""

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
"""The first eight bytes of every PNG file."""

_MAGIC: tuple[tuple[bytes, int, str], ...] = (
    (PNG_SIGNATURE, 0, "a PNG image"),
    (b"\xff\xd8\xff", 0, "a JPEG image"),
    (b"II*\x00", 0, "a TIFF image"),
    (b"MM\x00*", 0, "a TIFF image"),
    (b"BM", 0, "a BMP image"),
    (b"\x93NUMPY", 0, "a NumPy .npy file"),
    (b"PK\x03\x04", 0, "a ZIP archive (e.g. a NumPy .npz file)"),
    (b"\x89HDF\r\n\x1a\n", 0, "an HDF5 file"),
    (b"\x89HDF\r\n\x1a\n", 512, "an HDF5 file (e.g. a MATLAB v7.3 .mat file)"),
    (b"MATLAB", 0, "a MATLAB .mat file"),
    (b"v/1\x01", 0, "an OpenEXR image"),
    (b"GIF8", 0, "a GIF image"),
    (b"RIFF", 0, "a RIFF container (e.g. a WebP image)"),
)


def as_path(path: StrPath) -> Path:
    """``path`` as a :class:`~pathlib.Path` (``~`` is expanded)."""
    return Path(os.fspath(path)).expanduser()


def require_suffix(path: Path, allowed: tuple[str, ...], what: str) -> str:
    """The lower-case suffix of ``path``; raises unless it is one of ``allowed``."""
    suffix = path.suffix.lower()
    if suffix not in allowed:
        shown = suffix or "no suffix"
        raise DataFileError(path, f"unsupported file type '{shown}' for {what}; use {_or(allowed)}")
    return suffix


def read_bytes(path: StrPath, *, what: str = "file", allow_empty: bool = False) -> bytes:
    """The contents of an existing regular file, non-empty unless ``allow_empty``.

    ``what`` names the file in the error messages (``"file not found"``, ``"YOLO label file not
    found"``).
    """
    p = as_path(path)
    if not p.exists():
        raise DataFileError(p, f"{what} not found")
    if p.is_dir():
        raise DataFileError(p, f"is a directory, expected a {what}")
    try:
        data = p.read_bytes()
    except OSError as err:
        raise DataFileError(p, f"cannot read the {what}: {err.strerror or err}") from None
    if not data and not allow_empty:
        raise DataFileError(p, f"the {what} is empty")
    return data


def read_text(path: StrPath, *, what: str = "file", allow_empty: bool = False) -> str:
    """The contents of an existing UTF-8 text file (a BOM is dropped).

    A file that is empty or holds only white space is refused unless ``allow_empty``; ``what``
    names the file in the error messages, as for :func:`read_bytes`.
    """
    p = as_path(path)
    data = read_bytes(p, what=what, allow_empty=allow_empty)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        which = "" if what == "file" else f" ({what})"
        raise DataFileError(
            p, f"expected a UTF-8 text file{which}, got binary data ({sniff_kind(data)})"
        ) from None
    if not text.strip() and not allow_empty:
        raise DataFileError(p, f"the {what} contains only white space")
    return text


def write_bytes(path: StrPath, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temporary file + rename), creating parent folders.

    A reader never sees a half-written file, and a failed write leaves any old file in place.
    """
    p = as_path(path)
    tmp = p.with_name(f".{p.name}.{os.getpid()}.{uuid.uuid4().hex[:12]}.tmp")
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        # os.open applies the process umask to 0o666, as a plain open() would.
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), 0o666)
    except OSError as err:
        raise DataFileError(p, f"cannot create the file: {err.strerror or err}") from None
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        tmp.replace(p)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise DataFileError(p, f"cannot write the file: {err.strerror or err}") from None
    return p


def write_text(path: StrPath, text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically, creating parent folders."""
    return write_bytes(path, text.encode("utf-8"))


def sniff_kind(data: bytes) -> str:
    """What the first bytes of a file look like, in words (for error messages)."""
    for magic, offset, kind in _MAGIC:
        if data[offset : offset + len(magic)] == magic:
            return kind
    head = data[:512]
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError as err:
        if err.start < len(head) - 3:  # not just a character cut at the end of the sample
            return "unrecognised binary data"
        text = head[: err.start].decode("utf-8")
    if all(ch.isprintable() or ch in "\r\n\t" for ch in text):
        first = text.strip().splitlines()[0][:40] if text.strip() else ""
        return f"a text file starting {first!r}"
    return "unrecognised binary data"


def png_ihdr(head: bytes) -> bytes | None:
    """The data of the IHDR chunk (width and height as big-endian uint32, then bit depth, colour
    type ...) in ``head``, the first bytes of a file, or None when they are not those of a PNG.

    IHDR is always a PNG's first chunk: signature (8 bytes), length (4), ``b"IHDR"`` (4), data
    (13). Fewer than 29 bytes of ``head`` give that much less of the data.
    """
    if head[:8] == PNG_SIGNATURE and head[12:16] == b"IHDR":
        return head[16:29]
    return None


def describe_image(image: NDArray[Any]) -> str:
    """``"8-bit 3-channel"``, ``"16-bit 1-channel"``, ``"32-bit float 1-channel"``…"""
    channels = 1 if image.ndim == 2 else int(image.shape[2])
    kind = image.dtype.kind
    bits = image.dtype.itemsize * 8
    if kind == "f":
        depth = f"{bits}-bit float"
    elif kind == "b":
        depth = "boolean"
    elif kind == "i":
        depth = f"{bits}-bit signed"
    else:
        depth = f"{bits}-bit"
    return f"{depth} {channels}-channel"


def decode_image(path: StrPath, *, expected: str) -> NDArray[Any]:
    """Decode an image file with ``cv2.IMREAD_UNCHANGED`` (bit depth and channels kept, BGR order).

    Args:
        path: image file.
        expected: what the caller wanted, in words, for the error message (``"a PNG image"``).

    Returns:
        (H, W) or (H, W, C) array exactly as stored (OpenCV channel order, no EXIF rotation).
    """
    p = as_path(path)
    data = read_bytes(p)
    try:
        decoded = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    except Exception as err:  # cv2.error, or SystemError from the binding
        raise DataFileError(
            p, f"cannot decode the file as an image ({_first_line(err)}); expected {expected}"
        ) from None
    if decoded is None:
        raise DataFileError(
            p,
            f"cannot decode the file as an image: it looks like {sniff_kind(data)}, "
            f"expected {expected}",
        )
    image = np.asarray(decoded)
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim not in (2, 3) or image.size == 0:
        raise DataFileError(p, f"decoded to an array of shape {image.shape}, expected {expected}")
    return image


def encode_image(path: Path, image: NDArray[Any], params: list[int] | None = None) -> bytes:
    """Encode ``image`` (OpenCV channel order) in the format given by the suffix of ``path``."""
    suffix = path.suffix.lower()
    try:
        ok, buffer = cv2.imencode(suffix, image, params or [])
    except Exception as err:  # cv2.error, or SystemError from the binding
        raise DataFileError(
            path, f"cannot encode a {describe_image(image)} image as '{suffix}': {_first_line(err)}"
        ) from None
    if not ok:
        raise DataFileError(path, f"cannot encode a {describe_image(image)} image as '{suffix}'")
    return bytes(np.asarray(buffer).tobytes())


def load_npy(path: StrPath) -> NDArray[Any]:
    """The array in a NumPy ``.npy`` file (pickled objects are refused)."""
    p = as_path(path)
    data = read_bytes(p)
    try:
        loaded = np.load(io.BytesIO(data), allow_pickle=False)
    except Exception as err:  # ValueError (bad header, pickles), OSError, EOFError...
        raise DataFileError(
            p,
            f"not a readable NumPy .npy file ({_first_line(err)}); it looks like "
            f"{sniff_kind(data)}",
        ) from None
    if not isinstance(loaded, np.ndarray):
        raise DataFileError(p, "expected a .npy file holding one array, got an .npz archive")
    return loaded


def npy_bytes(array: NDArray[Any]) -> bytes:
    """``array`` serialised as a ``.npy`` file."""
    buffer = io.BytesIO()
    np.save(buffer, np.ascontiguousarray(array), allow_pickle=False)
    return buffer.getvalue()


def _first_line(err: BaseException) -> str:
    text = str(err).strip()
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    # OpenCV's messages look like "OpenCV(4.x) /path/file.cpp:123: error: (-215) what".
    message = lines[-1] if lines else type(err).__name__
    return message.split("error: ", 1)[-1][:200]


def _or(options: tuple[str, ...]) -> str:
    quoted = [f"'{option}'" for option in options]
    if len(quoted) <= 1:
        return "".join(quoted)
    return ", ".join(quoted[:-1]) + " or " + quoted[-1]
