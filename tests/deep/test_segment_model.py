"""DeepLabv3+ segmenters: architectures, pre/post-processing, the torch back-end, bad inputs."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from pomona.errors import DataFileError, InputError, MissingDependencyError

pytest.importorskip("torch")
pytest.importorskip("segmentation_models_pytorch")

from pomona.deep.modelfile import SegmenterModel, save_checkpoint
from pomona.deep.segmenter import (
    SEGMENTER_ARCHS,
    STRIDE_PX,
    TorchSegmenter,
    build_segmenter,
    labels_from_scores,
    load_segmenter,
    preprocess,
    resized_shape_hw,
    segmenter_header,
)

FAST = "deeplabv3plus-mobilenetv3s"


def test_registry_has_003s_resnet18_and_a_lighter_encoder() -> None:
    assert "deeplabv3plus-resnet18" in SEGMENTER_ARCHS
    assert SEGMENTER_ARCHS["deeplabv3plus-resnet18"].encoder == "resnet18"
    assert any(a.encoder != "resnet18" for a in SEGMENTER_ARCHS.values())


def test_preprocess_resizes_longer_side_and_pads_to_stride() -> None:
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (70, 100, 3), dtype=np.uint8)
    x, h, w = preprocess(rgb, 96)
    assert (h, w) == resized_shape_hw((70, 100), 96) == (67, 96)
    assert x.dtype == np.float32
    assert x.shape[:2] == (1, 3)
    assert x.shape[2] % STRIDE_PX == 0
    assert x.shape[3] % STRIDE_PX == 0
    assert x.shape[2] >= h
    assert x.shape[3] >= w
    assert np.all(x[0, :, h:, :] == 0)
    assert not np.all(x[0, :, :h, :w] == 0)


def test_labels_from_scores_crops_and_resizes_back() -> None:
    scores = np.zeros((2, 64, 64), dtype=np.float32)
    scores[1, :16, :32] = 5.0  # class 1 on the top half of the 32x32 valid area
    scores[1, 40:, 40:] = 9.0  # padding: must be ignored
    lab = labels_from_scores(scores, (32, 32), (64, 64))
    assert lab.shape == (64, 64)
    assert lab.dtype == np.int32
    assert lab[:28, :].min() == 1
    assert lab[36:, :].max() == 0


def test_torch_segmenter_label_map_shape_and_ids() -> None:
    model = build_segmenter(FAST, num_classes=3)
    seg = TorchSegmenter(model, label_names=("background", "fruit", "leaf"), input_size=64)
    assert isinstance(seg, SegmenterModel)
    rgb = np.random.default_rng(1).integers(0, 256, (45, 77, 3), dtype=np.uint8)
    lab = seg.segment(rgb)
    assert lab.shape == (45, 77)
    assert lab.dtype == np.int32
    assert lab.min() >= 0
    assert lab.max() <= 2


@pytest.mark.parametrize(
    "bad",
    [
        np.zeros((10, 10), dtype=np.uint8),
        np.zeros((10, 10, 4), dtype=np.uint8),
        np.zeros((10, 10, 3), dtype=np.float32),
    ],
)
def test_bad_images_raise_input_error(bad: np.ndarray) -> None:
    seg = TorchSegmenter(
        build_segmenter(FAST, num_classes=2), label_names=("b", "f"), input_size=64
    )
    with pytest.raises(InputError, match="rgb"):
        seg.segment(bad)


def test_bad_arch_and_class_count() -> None:
    with pytest.raises(InputError, match="arch"):
        build_segmenter("unet-nope", num_classes=2)
    with pytest.raises(InputError, match="num_classes"):
        build_segmenter(FAST, num_classes=1)


def test_load_segmenter_round_trip_and_file_errors(tmp_path: Path) -> None:
    model = build_segmenter(FAST, num_classes=2)
    head = segmenter_header(arch=FAST, label_names=("background", "fruit"), input_size=64)
    path = save_checkpoint(tmp_path / "m.pt", head, model.state_dict())
    seg = load_segmenter(path, device="cpu", threads=1)
    assert isinstance(seg, TorchSegmenter)
    assert seg.label_names == ("background", "fruit")
    assert seg.input_size == 64
    rgb = np.random.default_rng(2).integers(0, 256, (50, 60, 3), dtype=np.uint8)
    ref = TorchSegmenter(model, label_names=seg.label_names, input_size=64)
    np.testing.assert_allclose(seg.scores(rgb)[0], ref.scores(rgb)[0], atol=1e-5)
    with pytest.raises(DataFileError, match="not found"):
        load_segmenter(tmp_path / "missing.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(DataFileError):
        load_segmenter(tmp_path / "junk.pt")
    det = dict(head, task="detect")
    save_checkpoint(tmp_path / "det.pt", det, model.state_dict())
    with pytest.raises(DataFileError, match="not a segmenter"):
        load_segmenter(tmp_path / "det.pt")


def test_missing_smp_raises_missing_dependency(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "segmentation_models_pytorch", None)
    with pytest.raises(MissingDependencyError, match=r"pomona\[deep\]"):
        build_segmenter(FAST, num_classes=2)
