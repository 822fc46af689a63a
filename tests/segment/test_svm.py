"""The 004 SVM colour classifier: training, exact prediction vs scikit-learn, save/load, the
look-up table, post-processing, bad input, and the shipped model's reproducibility."""

from __future__ import annotations

import json
import os
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from pomona.errors import DataFileError, InputError
from pomona.segment import svm
from pomona.segment.training import (
    load_regions,
    region_pixels,
    sample_from_label_map,
    train_from_regions,
)

REGIONS = Path(svm.__file__).resolve().parents[1] / "data" / "svm_regions.json"

CENTRES = np.array([[150, 190, 230], [200, 40, 50], [60, 110, 40], [110, 80, 55]])


def _colour_set(n: int = 60, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    px = np.concatenate([rng.normal(c, 12, size=(n, 3)) for c in CENTRES])
    y = np.repeat(np.arange(4), n)
    return np.clip(px, 0, 255).astype(np.uint8), y


@pytest.fixture(scope="module")
def small_model() -> svm.SvmColorModel:
    px, y = _colour_set()
    return svm.train_svm(px, y, lut_bits=5)


def test_training_separates_colour_clusters(small_model: svm.SvmColorModel) -> None:
    assert small_model.C == 100.0
    assert small_model.gamma == 0.25
    assert small_model.classes == ("background", "fruit", "leaf", "branch")
    pred = svm.predict_pixels(small_model, CENTRES.astype(np.uint8))
    assert pred.tolist() == [0, 1, 2, 3]


def test_exact_prediction_equals_sklearn() -> None:
    px, y = _colour_set(seed=1)
    svc = svm.fit_sklearn(px, y)
    model = svm.model_from_sklearn(svc)
    test = np.random.default_rng(2).integers(0, 256, (3000, 3), dtype=np.uint8)
    ours = svm.predict_pixels(model, test)
    theirs = svc.predict(svm.pixel_features(test))
    assert np.array_equal(ours, theirs)


def test_save_load_round_trip(tmp_path: Path, small_model: svm.SvmColorModel) -> None:
    p = svm.save_model(small_model, tmp_path / "m.npz")
    q = svm.save_model(small_model, tmp_path / "n.npz")
    assert p.read_bytes() == q.read_bytes()  # fixed zip timestamps
    assert json.loads((tmp_path / "m.json").read_text())["schema"] == svm.SCHEMA
    back = svm.load_model(p)
    for attr in ("support_vectors", "n_support", "dual_coef", "intercept", "lut", "lut_fine"):
        assert np.array_equal(getattr(back, attr), getattr(small_model, attr)), attr
    img = np.random.default_rng(3).integers(0, 256, (40, 50, 3), dtype=np.uint8)
    assert np.array_equal(svm.classify(img, back), svm.classify(img, small_model))
    assert np.array_equal(svm.predict_exact(back, img), svm.predict_exact(small_model, img))
    with np.load(p, allow_pickle=False) as z:  # plain arrays only
        assert {"header", "support_vectors", "lut"} <= set(z.files)


def test_lut_agrees_with_exact_on_every_colour_of_a_sample(small_model: svm.SvmColorModel) -> None:
    colours = np.random.default_rng(4).integers(0, 256, (200, 200, 3), dtype=np.uint8)
    agree = np.mean(svm.classify(colours, small_model) == svm.predict_exact(small_model, colours))
    assert agree >= 0.995
    coarse = svm.build_lut(small_model, bits=5, refine=False)
    assert coarse.lut_fine is None
    assert np.mean(svm.classify(colours, coarse) == svm.predict_exact(small_model, colours)) < agree


def test_lut_agreement_on_rendered_frame() -> None:
    from pomona.synth import generate_scene, render_rgbd

    lf = render_rgbd(generate_scene("cluster", seed=3, lighting="sunny-back", resolution_scale=0.3))
    rgb = lf.frame.require_color()
    model = svm.default_model()
    agree = np.mean(svm.classify(rgb, model) == svm.predict_exact(model, rgb))
    assert agree >= 0.995


def test_training_from_a_rendered_label_map() -> None:
    from pomona.synth import generate_scene, render_rgbd

    lf = render_rgbd(generate_scene("cluster", seed=3, lighting="cloudy", resolution_scale=0.3))
    rgb = lf.frame.require_color()
    assert lf.semantic is not None
    px, y = sample_from_label_map(rgb, lf.semantic, max_per_class=80, seed=0)
    assert np.bincount(y).max() <= 80
    model = svm.train_svm(px, y, lut_bits=None)
    pred = svm.predict_exact(model, rgb)
    assert np.mean(pred[lf.semantic == 1] == 1) > 0.8  # most fruit pixels are fruit


def test_postprocess_area_threshold_and_holes() -> None:
    lab = np.full((60, 60), 2, dtype=np.uint8)
    lab[10:40, 10:40] = 1
    lab[20:24, 20:24] = 2  # hole inside the fruit
    lab[50:53, 50:53] = 1  # 9-pixel speck
    out = svm.postprocess_labels(lab, min_area_px=20)
    assert (out[10:40, 10:40] == 1).all()
    assert (out[50:53, 50:53] == 0).all()
    assert out[0, 0] == 2


def test_bad_input(tmp_path: Path, small_model: svm.SvmColorModel) -> None:
    with pytest.raises(InputError, match="rgb"):
        svm.classify(np.zeros((4, 4, 3), dtype=np.float32), small_model)
    with pytest.raises(InputError, match="rgb"):
        svm.classify(np.zeros((4, 4), dtype=np.uint8), small_model)
    with pytest.raises(InputError, match="labels"):
        svm.train_svm(np.zeros((4, 3), np.uint8), np.array([0, 1, 2, 2]))
    with pytest.raises(InputError, match="bits"):
        svm.build_lut(small_model, bits=9)
    bad = tmp_path / "corrupt.npz"
    bad.write_bytes(b"not a zip file")
    with pytest.raises(DataFileError, match=r"corrupt\.npz"):
        svm.load_model(bad)
    with pytest.raises(DataFileError, match=r"missing\.npz"):
        svm.load_model(tmp_path / "missing.npz")
    # a truncated array set
    good = svm.save_model(small_model, tmp_path / "good.npz")
    with zipfile.ZipFile(good) as zin, zipfile.ZipFile(tmp_path / "cut.npz", "w") as zout:
        for name in zin.namelist():
            if name != "dual_coef.npy":
                zout.writestr(name, zin.read(name))
    with pytest.raises(DataFileError, match=r"cut\.npz.*dual_coef"):
        svm.load_model(tmp_path / "cut.npz")


def test_shipped_model_loads_and_is_small() -> None:
    path = svm.default_model_path()
    assert path.stat().st_size < 1_000_000
    model = svm.default_model()
    assert model.lut_bits == 6
    assert model.C == 100.0
    assert model.gamma == 0.25
    assert len(load_regions(REGIONS)) >= 12


@pytest.fixture
def regions_root(shared_data: Path, fuji_sfm: Path, ak_apple: Path) -> Path:
    """``../shared/data`` with both datasets the region file points into (or a skip)."""
    return shared_data


@pytest.mark.shared_data
def test_shipped_model_parameters_reproduce_from_regions(regions_root: Path) -> None:
    model = train_from_regions(REGIONS, regions_root, lut_bits=None)
    shipped = svm.default_model()
    for attr in ("support_vectors", "n_support", "dual_coef", "intercept"):
        assert np.array_equal(getattr(model, attr), getattr(shipped, attr)), attr
    _, y = region_pixels(load_regions(REGIONS), regions_root)
    counts = shipped.meta["pixels_per_class"]
    assert np.bincount(y).tolist() == [counts[c] for c in svm.SVM_CLASSES]


@pytest.mark.shared_data
def test_shipped_table_matches_exact_prediction_and_file_bytes(
    tmp_path: Path, regions_root: Path
) -> None:
    """The shipped file = the retrained parameters + their table: spot-check the table against
    exact prediction and rebuild the file's bytes (the full rebuild, ~1 min, is the next test)."""
    shipped = svm.default_model()
    model = train_from_regions(REGIONS, regions_root, lut_bits=None)
    assert shipped.lut is not None
    rng = np.random.default_rng(0)
    colours = rng.integers(0, 256, (20000, 3), dtype=np.uint8)
    lut = svm.classify(colours[None], shipped)[0]
    assert np.array_equal(lut, svm.predict_pixels(model, colours))
    rebuilt = replace(model, lut=shipped.lut, lut_bits=shipped.lut_bits, lut_fine=shipped.lut_fine)
    path = svm.save_model(rebuilt, tmp_path / "svm_default.npz")
    assert path.read_bytes() == svm.default_model_path().read_bytes()


@pytest.mark.shared_data
@pytest.mark.slow
@pytest.mark.skipif(
    os.environ.get("POMONA_FULL_REPRO") != "1",
    reason="full rebuild of the shipped model (~1 min): set POMONA_FULL_REPRO=1",
)
def test_shipped_model_file_reproduces_bit_for_bit(tmp_path: Path, regions_root: Path) -> None:
    model = train_from_regions(REGIONS, regions_root)
    path = svm.save_model(model, tmp_path / "svm_default.npz")
    assert path.read_bytes() == svm.default_model_path().read_bytes()
