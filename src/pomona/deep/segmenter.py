"""DeepLabv3+ semantic segmenters (003 §2.3) and their torch inference back-end.

003 segments fruit from background with DeepLabv3+ on a ResNet18 backbone (§2.3: "the DeepLabv3+
architecture with a pre-trained ResNet18 backbone"); pomona builds it with
segmentation-models-pytorch (MIT) and adds lighter encoders for CPU speed. No weights are ever
downloaded (``encoder_weights=None``): models start from scratch or from a user's file.

Inference, the same for every back-end (:class:`TorchSegmenter`, and the onnxruntime one in
:mod:`pomona.deep.segment_onnx`, which shares the numpy pre/post-processing below):

1. resize the image so that its longer side is the model's ``input_size`` (aspect kept);
2. normalise with the ImageNet mean/std and pad right/bottom to a multiple of 32 (the encoder's
   output stride);
3. run the network, crop the padding, resize the class scores bilinearly back to the image size
   and take the arg-max → an (H, W) int32 label map with ids into ``label_names``.

Importing this module does not import torch; every function that needs it imports it when called
(:func:`pomona.deep._runtime.require_torch`).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pomona.deep._runtime import require_torch, select_device, set_threads
from pomona.deep.modelfile import SegmenterModel, header, load_checkpoint, model_kind
from pomona.errors import DataFileError, InputError, MissingDependencyError, describe_array

__all__ = [
    "DEFAULT_LABEL_NAMES",
    "IMAGENET_MEAN",
    "IMAGENET_STD",
    "SEGMENTER_ARCHS",
    "STRIDE_PX",
    "SegmenterArch",
    "TorchSegmenter",
    "build_segmenter",
    "check_rgb",
    "export_segmenter_onnx",
    "labels_from_scores",
    "load_segmenter",
    "preprocess",
    "resized_shape_hw",
    "segmenter_from_checkpoint",
    "segmenter_header",
]

DEFAULT_LABEL_NAMES: tuple[str, ...] = ("background", "fruit")
"""003's two classes (fruit vs non-fruit), in the order of their ids."""

STRIDE_PX = 32
"""Inputs are padded to a multiple of this (the encoders' total down-sampling)."""

IMAGENET_MEAN = np.array([0.485, 0.456, 0.406], dtype=np.float32)
IMAGENET_STD = np.array([0.229, 0.224, 0.225], dtype=np.float32)


@dataclass(frozen=True, slots=True)
class SegmenterArch:
    """A segmenter architecture: segmentation-models-pytorch decoder + encoder names."""

    name: str
    decoder: str
    encoder: str
    description: str


SEGMENTER_ARCHS: dict[str, SegmenterArch] = {
    a.name: a
    for a in (
        SegmenterArch(
            "deeplabv3plus-resnet18",
            "DeepLabV3Plus",
            "resnet18",
            "DeepLabv3+ with a ResNet18 encoder (003 §2.3), 12.3 M parameters",
        ),
        SegmenterArch(
            "deeplabv3plus-mobilenetv2",
            "DeepLabV3Plus",
            "mobilenet_v2",
            "DeepLabv3+ with a MobileNetV2 encoder, 4.4 M parameters",
        ),
        SegmenterArch(
            "deeplabv3plus-mobilenetv3s",
            "DeepLabV3Plus",
            "tu-mobilenetv3_small_100",
            "DeepLabv3+ with a MobileNetV3-small encoder (fastest on a CPU), 2.2 M parameters",
        ),
    )
}
"""Architectures by name (``pomona train segmenter --arch NAME``)."""


def _arch(name: str) -> SegmenterArch:
    if name not in SEGMENTER_ARCHS:
        raise InputError("arch", f"one of {sorted(SEGMENTER_ARCHS)}", repr(name))
    return SEGMENTER_ARCHS[name]


def _require_smp() -> Any:
    require_torch("DeepLabv3+ segmenters")
    try:
        import segmentation_models_pytorch as smp  # type: ignore[import-untyped]
    except ModuleNotFoundError as exc:
        if (exc.name or "").split(".")[0] == "segmentation_models_pytorch":
            raise MissingDependencyError(
                "segmentation-models-pytorch", "deep", "DeepLabv3+ segmenters"
            ) from None
        raise
    return smp


def build_segmenter(arch: str, *, num_classes: int) -> Any:
    """A freshly initialised ``torch.nn.Module`` of ``arch`` with ``num_classes`` output maps
    (no pretrained weights: ``encoder_weights=None``)."""
    spec = _arch(arch)
    if isinstance(num_classes, bool) or not isinstance(num_classes, int) or num_classes < 2:
        raise InputError("num_classes", "an integer >= 2", repr(num_classes))
    smp = _require_smp()
    return getattr(smp, spec.decoder)(
        encoder_name=spec.encoder, encoder_weights=None, classes=num_classes
    )


def segmenter_header(
    *,
    arch: str,
    label_names: Sequence[str],
    input_size: int,
    meta: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The :func:`pomona.deep.modelfile.header` of a segmenter checkpoint."""
    _arch(arch)
    return header(
        task="segment",
        arch=arch,
        class_names=tuple(label_names),
        input_size=int(input_size),
        meta=meta,
    )


# -- numpy pre/post-processing, shared with the onnxruntime back-end ---------------------------
def check_rgb(rgb: Any, name: str = "rgb") -> NDArray[np.uint8]:
    """``rgb`` as a contiguous (H, W, 3) uint8 array, or an :class:`InputError`."""
    a = np.asarray(rgb)
    if a.dtype != np.uint8 or a.ndim != 3 or a.shape[2] != 3 or a.shape[0] < 1 or a.shape[1] < 1:
        raise InputError(name, "an RGB uint8 array of shape (H, W, 3)", describe_array(a))
    return np.ascontiguousarray(a)


def resized_shape_hw(shape_hw: tuple[int, int], input_size: int) -> tuple[int, int]:
    """(h, w) after resizing so that the longer side is ``input_size`` (aspect kept)."""
    h, w = int(shape_hw[0]), int(shape_hw[1])
    s = input_size / max(h, w)
    return max(1, round(h * s)), max(1, round(w * s))


def _padded(n: int) -> int:
    return -(-n // STRIDE_PX) * STRIDE_PX


def preprocess(rgb: NDArray[np.uint8], input_size: int) -> tuple[NDArray[np.float32], int, int]:
    """(1, 3, Hp, Wp) float32 network input of ``rgb`` and the resized (h, w) inside it.

    Steps 1–2 of the module docstring: longer side → ``input_size``, ImageNet normalisation, zero
    padding (right/bottom) to multiples of :data:`STRIDE_PX`."""
    import cv2

    img = check_rgb(rgb)
    h, w = resized_shape_hw(img.shape[:2], input_size)
    if (h, w) != img.shape[:2]:
        interp = cv2.INTER_AREA if h < img.shape[0] else cv2.INTER_LINEAR
        img = np.asarray(cv2.resize(img, (w, h), interpolation=interp), dtype=np.uint8)
    x = (img.astype(np.float32) / 255.0 - IMAGENET_MEAN) / IMAGENET_STD
    out = np.zeros((1, 3, _padded(h), _padded(w)), dtype=np.float32)
    out[0, :, :h, :w] = x.transpose(2, 0, 1)
    return out, h, w


def labels_from_scores(
    scores: NDArray[np.float32], resized_hw: tuple[int, int], shape_hw: tuple[int, int]
) -> NDArray[np.int32]:
    """Step 3: (C, Hp, Wp) class scores → (H, W) int32 labels (crop, bilinear resize, arg-max)."""
    import cv2

    h, w = resized_hw
    s = np.ascontiguousarray(scores[:, :h, :w].transpose(1, 2, 0), dtype=np.float32)
    if (h, w) != tuple(shape_hw):
        s = np.asarray(
            cv2.resize(s, (int(shape_hw[1]), int(shape_hw[0])), interpolation=cv2.INTER_LINEAR),
            dtype=np.float32,
        )
        if s.ndim == 2:  # cv2 drops a single channel
            s = s[:, :, None]
    return np.asarray(np.argmax(s, axis=2), dtype=np.int32)


# -- torch back-end -------------------------------------------------------------------------------
class TorchSegmenter:
    """A trained segmenter run with torch (a :class:`~pomona.deep.modelfile.SegmenterModel`).

    Args:
        model: the ``torch.nn.Module`` (put in eval mode here).
        label_names: names of the output classes, in id order.
        input_size: longer image side fed to the network (px).
        arch: architecture name. device: ``"cpu"``, ``"cuda"`` …
    """

    def __init__(
        self,
        model: Any,
        *,
        label_names: Sequence[str],
        input_size: int,
        arch: str = "",
        device: str = "cpu",
    ) -> None:
        self.model = model.to(device).eval()
        self.label_names: tuple[str, ...] = tuple(label_names)
        self.input_size = int(input_size)
        self.arch = arch
        self.device = device

    def scores(self, rgb: NDArray[np.uint8]) -> tuple[NDArray[np.float32], int, int]:
        """Raw (C, Hp, Wp) class scores of the padded input, and the resized (h, w)."""
        torch = require_torch()
        x, h, w = preprocess(rgb, self.input_size)
        with torch.inference_mode():
            y = self.model(torch.from_numpy(x).to(self.device))
        return np.asarray(y[0].float().cpu().numpy(), dtype=np.float32), h, w

    def segment(self, rgb: NDArray[np.uint8]) -> NDArray[np.int32]:
        """(H, W, 3) uint8 RGB → (H, W) int32 label map (ids into ``label_names``)."""
        img = check_rgb(rgb)
        s, h, w = self.scores(img)
        return labels_from_scores(s, (h, w), img.shape[:2])


def segmenter_from_checkpoint(ckpt: dict[str, Any], *, device: str = "cpu") -> TorchSegmenter:
    """A :class:`TorchSegmenter` from a loaded checkpoint dict."""
    if ckpt.get("task") != "segment":
        raise InputError("checkpoint task", "'segment'", repr(ckpt.get("task")))
    names = tuple(str(n) for n in ckpt["class_names"])
    model = build_segmenter(str(ckpt["arch"]), num_classes=len(names))
    model.load_state_dict(ckpt["state_dict"])
    return TorchSegmenter(
        model,
        label_names=names,
        input_size=int(ckpt["input_size"]),
        arch=str(ckpt["arch"]),
        device=device,
    )


def load_segmenter(
    path: str | os.PathLike[str], *, device: str = "auto", threads: int | None = None
) -> SegmenterModel:
    """A segmenter from a pomona model file: ``.onnx`` → onnxruntime
    (:class:`~pomona.deep.segment_onnx.OnnxSegmenter`, no torch needed), anything else → a torch
    checkpoint (:class:`TorchSegmenter` on ``device``; ``"auto"``: GPU when usable)."""
    p = Path(path)
    if not p.is_file():
        raise DataFileError(p, "model file not found")
    if model_kind(p) == "onnx":
        from pomona.deep.segment_onnx import OnnxSegmenter

        return OnnxSegmenter(p, threads=threads)
    ckpt = load_checkpoint(p)
    if ckpt.get("task") != "segment":
        raise DataFileError(p, f"a {ckpt.get('task')!r} model, not a segmenter")
    dev = select_device(device)
    set_threads(threads)
    return segmenter_from_checkpoint(ckpt, device=dev)


def export_segmenter_onnx(
    checkpoint: str | os.PathLike[str], out_path: str | os.PathLike[str], *, opset: int = 17
) -> Path:
    """Export a segmenter checkpoint to ONNX (see
    :func:`pomona.deep.segment_onnx.export_segmenter_onnx`, which this calls)."""
    from pomona.deep.segment_onnx import export_segmenter_onnx as export

    return export(checkpoint, out_path, opset=opset)
