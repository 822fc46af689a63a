"""Writing datasets: :func:`write_dataset` and :func:`convert_dataset`.

Frames are written one at a time as they come. Given a :class:`Dataset` (as
:func:`convert_dataset` does), images are not decoded when they can be copied: the colour file is
copied byte for byte (a JPEG stays the same JPEG), and only pixels that must be re-encoded (e.g.
a ``.mat`` depth map for the pomona format) are read.

Frames without a colour image: the pomona format writes them (depth, IR, labels; ``file_name``
is null); YOLO, COCO and VOC need a colour image, so such frames are skipped with a
:class:`~pomona.io.datasets.DatasetWarning` and listed in the summary's ``"skipped"``.

Splits: a frame whose ``source["split"]`` is set (as datasets with splits give) is written under
``<out>/<split>/`` (YOLO, COCO, pomona) or listed in ``ImageSets/Main/<split>.txt`` (VOC), so a
dataset with train/valid splits converts into one with the same splits and frame ids.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any

from pomona.core.labeled import LabeledFrame
from pomona.errors import DataFileError, InputError
from pomona.io._paths import StrPath, as_path
from pomona.io.datasets._write import WriteContext, WriteItem
from pomona.io.datasets.base import Dataset, normalize_format, open_dataset

__all__ = ["WRITE_FORMATS", "convert_dataset", "write_dataset"]

WRITE_FORMATS = ("yolo", "coco", "voc", "pomona")
_COPYABLE_ROLES = ("color", "depth", "ir", "semantic")


def _loader(dataset: Dataset, i: int) -> Callable[[], LabeledFrame]:
    return lambda: dataset[i]


def _items_of(dataset: Dataset) -> Iterator[WriteItem]:
    for i in range(len(dataset)):
        entry = dataset._entry(i)
        shape = dataset.image_size_hw(i)
        yield WriteItem(
            frame_id=entry.frame_id,
            split=entry.split,
            truth=dataset._truth(entry, shape, masks=True),
            fruits=dataset._fruits(entry),
            shape_hw=shape,
            intrinsics=dataset._intrinsics(entry, shape),
            timestamp_s=dataset._timestamp(entry),
            channels=frozenset(c for c in dataset._channels(entry) if c != "masks"),
            files={r: p for r, p in entry.files.items() if r in _COPYABLE_ROLES},
            load=_loader(dataset, i),
            depth_copyable=dataset.format == "pomona",
            semantic_names=dataset._semantic_names(entry),
            camera_pose=dataset._camera_pose(entry),
        )


def _items(frames: Iterable[LabeledFrame] | Dataset) -> Iterator[WriteItem]:
    if isinstance(frames, Dataset):
        yield from _items_of(frames)
        return
    for k, lf in enumerate(frames):
        if not isinstance(lf, LabeledFrame):
            raise InputError(f"frames[{k}]", "a LabeledFrame", type(lf).__name__)
        yield WriteItem.from_labeled(lf)


def _tapped(items: Iterator[WriteItem], on_frame: Callable[[str], None]) -> Iterator[WriteItem]:
    for item in items:
        on_frame(item.frame_id)
        yield item


def write_dataset(
    frames: Iterable[LabeledFrame] | Dataset,
    out: StrPath,
    *,
    format: str,
    class_names: Sequence[str] | None = None,
    copy_images: bool = True,
    overwrite: bool = False,
    image_format: str = "png",
    on_frame: Callable[[str], None] | None = None,
    **options: Any,
) -> dict[str, Any]:
    """Write labelled frames as a dataset other tools (and :func:`open_dataset`) can read.

    Args:
        frames: :class:`~pomona.core.LabeledFrame` objects, or an open :class:`Dataset`
            (then images are copied without decoding).
        out: the folder to create.
        format: ``"yolo"``, ``"coco"``, ``"voc"`` or ``"pomona"``.
        class_names: the target classes, in id order; objects are mapped to them by name (an
            unknown name is an error). Default: the frames' class names, in order of appearance.
        copy_images: True: put image files into ``out`` (copied byte for byte from the source
            file where the frame has one, else encoded as ``image_format``). False: refer to the
            source files where they are (COCO/pomona ``file_name``, VOC ``<path>`` hold absolute
            paths; YOLO writes labels only — put the images beside them yourself); frames
            without a source file are still written.
        overwrite: allow writing into a folder that is not empty.
        image_format: ``"png"`` (lossless, default) or ``"jpg"`` for encoded colour images.
        on_frame: called with each frame id as that frame is taken up (progress bars).
        **options: per format: YOLO ``task="detect"|"segment"|"obb"``; COCO
            ``extensions=False`` for plain COCO without pomona's keys; pomona
            ``depth_encoding="png16"`` (16-bit mm, default) or ``"npy"`` (float32 m, lossless).

    Returns:
        A summary: ``format``, ``out``, ``frames`` and ``objects`` written, ``class_names``,
        ``images_copied`` / ``images_encoded`` / ``images_referenced``, ``skipped`` frame ids,
        ``files`` (annotation files written) and format details.
    """
    fmt = normalize_format(format)
    if fmt not in WRITE_FORMATS:
        raise InputError("format", f"one of {list(WRITE_FORMATS)} (writable formats)", repr(format))
    root = as_path(out)
    if root.exists() and not root.is_dir():
        raise DataFileError(root, "exists and is not a folder")
    if root.is_dir() and any(root.iterdir()) and not overwrite:
        raise DataFileError(root, "folder is not empty (pass overwrite=True to write into it)")
    ctx = WriteContext(
        root, class_names=class_names, copy_images=copy_images, image_format=image_format
    )
    allowed = {"yolo": {"task"}, "coco": {"extensions"}, "pomona": {"depth_encoding"}, "voc": set()}
    unknown = set(options) - allowed[fmt]
    if unknown:
        raise InputError(
            f"write_dataset options for {fmt}",
            f"only {sorted(allowed[fmt]) or 'none'}",
            str(sorted(unknown)),
        )
    root.mkdir(parents=True, exist_ok=True)
    items = _items(frames)
    if on_frame is not None:
        items = _tapped(items, on_frame)
    if fmt == "yolo":
        from pomona.io.datasets.yolo import write_yolo

        extra = write_yolo(items, ctx, **options)
    elif fmt == "voc":
        from pomona.io.datasets.voc import write_voc

        extra = write_voc(items, ctx)
    else:
        from pomona.io.datasets.coco import write_coco

        extra = write_coco(items, ctx, pomona=fmt == "pomona", **options)
    return ctx.summary(fmt, extra)


def convert_dataset(
    src: StrPath,
    dst: StrPath,
    *,
    to: str,
    src_format: str | None = None,
    split: str | None = None,
    read_options: dict[str, Any] | None = None,
    **write_options: Any,
) -> dict[str, Any]:
    """Convert the dataset at ``src`` into format ``to`` at ``dst`` (``pomona dataset convert``).

    Args:
        src: dataset folder or file; its format is detected unless ``src_format`` is given.
        dst: output folder (must be empty or absent unless ``overwrite=True``).
        to: ``"yolo"``, ``"coco"``, ``"voc"`` or ``"pomona"``.
        split: convert one split only.
        read_options: options for :func:`open_dataset` (e.g. ``{"class_names": ["apple"]}``).
        **write_options: passed to :func:`write_dataset`.

    Returns:
        :func:`write_dataset`'s summary plus ``source`` (path), ``source_format`` and
        ``frames_read``.
    """
    dataset = open_dataset(src, format=src_format, split=split, **(read_options or {}))
    summary = write_dataset(dataset, dst, format=to, **write_options)
    return {
        "source": str(as_path(src)),
        "source_format": dataset.format,
        "frames_read": len(dataset),
        **summary,
    }
