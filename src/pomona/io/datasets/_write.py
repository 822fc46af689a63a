"""What the format writers consume: one :class:`WriteItem` per frame (built from a
:class:`~pomona.core.LabeledFrame` or lazily from a :class:`~pomona.io.datasets.Dataset` without
decoding its images), and a :class:`WriteContext` that maps class names and puts image files.

A format writer is a :class:`FrameWriter`: ``write(item)`` puts one frame's files and, as its
last step, records the frame in the writer's own state; ``finish()`` writes the annotation
file(s). :func:`write_items` drives one over the items, each frame under
:meth:`WriteContext.guard`: a frame that raises a :class:`~pomona.errors.PomonaError` (a malformed
label file, an unreadable image or depth map, an unknown class) is listed in the summary's
``"failed"`` with a :class:`~pomona.io.datasets.DatasetWarning`, the files already written for it
are removed and the context's counters and class names are restored, so the annotations hold no
half-written entry; the other frames are written. ``strict=True`` re-raises instead. The same
guard wraps the building of each item (where a dataset's labels and image headers are read).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from pomona.core.camera import CameraIntrinsics
from pomona.core.detections import Detections
from pomona.core.frames import RGBDFrame
from pomona.core.labeled import LabeledFrame
from pomona.core.results import Fruit
from pomona.core.transform import Transform
from pomona.errors import InputError, PomonaError
from pomona.io._paths import COLOR_IMAGE_SUFFIXES
from pomona.io.datasets._common import copy_file, image_size_hw, warn
from pomona.io.images import write_color


@dataclass(eq=False)
class WriteItem:
    """One frame to write. ``files`` are existing source files by role; ``load`` decodes the
    frame (called only when pixels are needed)."""

    frame_id: str
    split: str | None
    truth: Detections
    fruits: tuple[Fruit, ...]
    shape_hw: tuple[int, int]
    intrinsics: CameraIntrinsics | None
    timestamp_s: float | None
    channels: frozenset[str]
    files: Mapping[str, Path]
    load: Callable[[], LabeledFrame]
    depth_copyable: bool = False
    semantic_names: tuple[str, ...] | None = None
    camera_pose: Transform | None = None
    _labeled: LabeledFrame | None = field(default=None, repr=False)

    @property
    def rel_id(self) -> str:
        """The frame id without its split prefix (the file stem to write under the split)."""
        prefix = f"{self.split}/"
        if self.split and self.frame_id.startswith(prefix):
            return self.frame_id[len(prefix) :]
        return self.frame_id

    def labeled(self) -> LabeledFrame:
        """The whole frame (decoded on first call)."""
        if self._labeled is None:
            self._labeled = self.load()
        return self._labeled

    def frame(self) -> RGBDFrame:
        return self.labeled().frame

    @classmethod
    def from_labeled(cls, lf: LabeledFrame) -> WriteItem:
        f = lf.frame
        arrays = {"color": f.color_rgb, "depth": f.depth_m, "ir": f.ir, "semantic": lf.semantic}
        channels = frozenset(ch for ch, a in arrays.items() if a is not None)
        source = dict(lf.source)
        files: dict[str, Path] = {
            role: Path(source[role])
            for role in ("color", "depth", "ir")
            if role in source and role in channels and Path(source[role]).is_file()
        }
        return cls(
            frame_id=lf.frame_id,
            split=source.get("split") or None,
            truth=lf.truth,
            fruits=lf.fruits,
            shape_hw=f.shape_hw,
            intrinsics=f.intrinsics,
            timestamp_s=f.timestamp_s,
            channels=channels,
            files=files,
            load=lambda: lf,
            depth_copyable=False,
            semantic_names=lf.semantic_names if lf.semantic is not None else None,
            camera_pose=lf.camera_pose,
            _labeled=lf,
        )


class WriteContext:
    """Shared state of one write: target class names, image-file policy, counters."""

    def __init__(
        self,
        out: Path,
        *,
        class_names: Sequence[str] | None,
        copy_images: bool,
        image_format: str,
        strict: bool = False,
    ) -> None:
        self.out = out
        self.fixed_names = class_names is not None
        self.class_names: list[str] = list(class_names or [])
        self.copy_images = copy_images
        ext = image_format.lower()
        ext = ext if ext.startswith(".") else f".{ext}"
        if ext not in (".png", ".jpg", ".jpeg"):
            raise InputError("image_format", "'png' or 'jpg'", repr(image_format))
        self.image_ext = ext
        self.frames = 0
        self.objects = 0
        self.images_copied = 0
        self.images_encoded = 0
        self.images_referenced = 0
        self.skipped: list[str] = []
        self.failed: list[dict[str, str]] = []
        self.files: list[str] = []
        self.strict = strict
        self._written: list[Path] | None = None  # files put for the frame being written

    @contextmanager
    def guard(self, frame_id: str) -> Iterator[None]:
        """Run one frame's work; a :class:`~pomona.errors.PomonaError` inside fails only that
        frame (see the module docstring) unless ``strict``. Files put through :meth:`track`
        while inside are removed when the frame fails."""
        state = (
            self.frames,
            self.objects,
            self.images_copied,
            self.images_encoded,
            self.images_referenced,
            len(self.class_names),
            len(self.skipped),
            len(self.files),
        )
        outer, self._written = self._written, []
        try:
            yield
        except PomonaError as err:
            if self.strict:
                raise
            for path in reversed(self._written):
                path.unlink(missing_ok=True)
            (
                self.frames,
                self.objects,
                self.images_copied,
                self.images_encoded,
                self.images_referenced,
                n_names,
                n_skipped,
                n_files,
            ) = state
            del self.class_names[n_names:], self.skipped[n_skipped:], self.files[n_files:]
            self.fail(frame_id, err)
        finally:
            self._written = outer

    def fail(self, frame_id: str, err: BaseException) -> None:
        """List a frame as not written because of ``err`` (with a warning)."""
        self.failed.append({"frame_id": frame_id, "error": str(err)})
        warn(f"frame '{frame_id}' not written: {err}")

    def track(self, path: Path) -> Path:
        """Note a file written for the current frame (removed if the frame fails); returns it."""
        if self._written is not None:
            self._written.append(path)
        return path

    def class_ids(self, det: Detections, frame_id: str) -> NDArray[np.int64]:
        """The detections' class ids re-indexed into the target class names (by name). Without
        fixed names, the target list is the union of the frames' ``class_names`` in order."""
        assert det.class_ids is not None
        if not self.fixed_names:
            self.class_names.extend(n for n in det.class_names if n not in self.class_names)
        labels = det.class_labels
        out = np.zeros(len(det), dtype=np.int64)
        for i, name in enumerate(labels):
            if name not in self.class_names:
                if self.fixed_names:
                    raise InputError(
                        f"frame '{frame_id}' class",
                        f"one of the class names {self.class_names}",
                        repr(name),
                    )
                self.class_names.append(name)
            out[i] = self.class_names.index(name)
        return out

    def split_dir(self, split: str | None) -> Path:
        """The folder a split is written to: ``<out>/<split>``, or ``<out>`` without a split."""
        return self.out / split if split else self.out

    def skip(self, item: WriteItem, why: str) -> None:
        self.skipped.append(item.frame_id)
        warn(f"frame '{item.frame_id}' not written: {why}")

    def put_color(self, item: WriteItem, stem: Path) -> Path | None:
        """Place the frame's colour image at ``stem`` + suffix and return its path.

        ``copy_images=True``: a source file of a usable type whose size matches is copied byte
        for byte (keeping its suffix); otherwise the pixels are encoded (``image_format``).
        ``copy_images=False``: an existing source file is referenced where it is (its path is
        returned, nothing is written); a frame with no source file is still encoded.
        Returns None when the frame has no colour image.
        """
        if "color" not in item.channels:
            return None
        src = item.files.get("color")
        if src is not None and src.is_file():
            if not self.copy_images:
                self.images_referenced += 1
                return src.resolve()
            if src.suffix.lower() in COLOR_IMAGE_SUFFIXES and image_size_hw(src) == item.shape_hw:
                dst = stem.with_name(stem.name + src.suffix.lower())
                copy_file(src, self.track(dst))
                self.images_copied += 1
                return dst
        color = item.frame().color_rgb
        if color is None:
            return None
        dst = stem.with_name(stem.name + self.image_ext)
        write_color(self.track(dst), color)
        self.images_encoded += 1
        return dst

    def summary(self, fmt: str, extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
        return {
            "format": fmt,
            "out": str(self.out),
            "frames": self.frames,
            "objects": self.objects,
            "class_names": list(self.class_names),
            "images_copied": self.images_copied,
            "images_encoded": self.images_encoded,
            "images_referenced": self.images_referenced,
            "skipped": list(self.skipped),
            "failed": [dict(f) for f in self.failed],
            "files": list(self.files),
            **dict(extra or {}),
        }


class FrameWriter(Protocol):
    """One format's writer (see the module docstring)."""

    def write(self, item: WriteItem) -> None:
        """Put one frame's files, then record it (the last step, so a failure records nothing)."""

    def finish(self) -> dict[str, Any]:
        """Write the annotation file(s); returns the format's summary entries."""


def write_items(
    items: Iterable[WriteItem], ctx: WriteContext, writer: FrameWriter
) -> dict[str, Any]:
    """Write every item with ``writer``, each under :meth:`WriteContext.guard`, then finish."""
    for item in items:
        with ctx.guard(item.frame_id):
            writer.write(item)
    return writer.finish()
