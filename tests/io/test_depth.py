"""Tests of pomona.io.depth: depth conversions, depth / IR / MATLAB files."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import scipy.io
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from pomona.errors import DataFileError, InputError
from pomona.io.depth import (
    depth_m_to_mm,
    depth_mm_to_m,
    read_depth,
    read_ir,
    read_mat,
    write_depth,
    write_ir,
)


def _depth_m(seed: int = 0, shape: tuple[int, int] = (24, 32)) -> np.ndarray:
    rng = np.random.default_rng(seed)
    depth = rng.uniform(0.16, 6.0, size=shape).astype(np.float32)
    depth[rng.random(shape) < 0.3] = np.nan
    return depth


# -- conversions ----------------------------------------------------------------------------------
def test_mm_to_m_zero_is_nan() -> None:
    depth = depth_mm_to_m(np.array([[0, 1, 1234], [65535, 0, 500]], np.uint16))
    assert depth.dtype == np.float32
    np.testing.assert_array_equal(np.isnan(depth), [[True, False, False], [False, True, False]])
    np.testing.assert_allclose(depth[~np.isnan(depth)], [0.001, 1.234, 65.535, 0.5], rtol=1e-7)


def test_mm_to_m_float_input_and_scale() -> None:
    depth = depth_mm_to_m(np.array([np.nan, 0.0, 2500.0]))
    assert np.isnan(depth[:2]).all()
    assert depth[2] == np.float32(2.5)
    tum = depth_mm_to_m(np.array([5000], np.uint16), scale_m=1 / 5000)
    assert tum[0] == np.float32(1.0)


@pytest.mark.parametrize(
    ("values", "message"),
    [
        (np.array([1, -2], np.int32), "negative"),
        (np.array([1.0, np.inf]), "infinite"),
        (np.array([True, False]), "bool"),
    ],
)
def test_mm_to_m_refuses_bad_values(values: np.ndarray, message: str) -> None:
    with pytest.raises(InputError, match=message):
        depth_mm_to_m(values)


@pytest.mark.parametrize("scale", [0.0, -0.001, float("nan"), True])
def test_bad_scale_is_refused(scale: float) -> None:
    with pytest.raises(InputError, match="scale_m"):
        depth_mm_to_m(np.array([1], np.uint16), scale_m=scale)


def test_m_to_mm_rounds_to_nearest_and_zeroes_nan() -> None:
    mm = depth_m_to_mm(np.array([1.2344, 1.2346, np.nan, 0.0, 0.0006, 65.535]))
    assert mm.dtype == np.uint16
    assert mm.tolist() == [1234, 1235, 0, 0, 1, 65535]


@pytest.mark.parametrize(
    ("values", "message"),
    [
        (np.array([65.5356]), r"65\.535"),
        (np.array([-0.5]), "negative"),
        (np.array([np.inf]), "infinite"),
        (np.array([0.0004]), "stored as 0"),
    ],
)
def test_m_to_mm_refuses_unrepresentable(values: np.ndarray, message: str) -> None:
    with pytest.raises(InputError, match=message):
        depth_m_to_mm(values)


@settings(max_examples=60, deadline=None, database=None)
@given(
    arrays(
        np.float32,
        st.tuples(st.integers(1, 8), st.integers(1, 8)),
        elements=st.one_of(st.just(np.nan), st.floats(float(np.float32(0.001)), 65.5, width=32)),
    )
)
def test_m_mm_m_round_trip_within_half_mm(depth: np.ndarray) -> None:
    back = depth_mm_to_m(depth_m_to_mm(depth))
    np.testing.assert_array_equal(np.isnan(back), np.isnan(depth))
    valid = ~np.isnan(depth)
    assert np.all(np.abs(back[valid].astype(np.float64) - depth[valid]) <= 0.0005 + 1e-6)


# -- depth files: round trips ---------------------------------------------------------------------
def test_png_round_trip_is_16_bit_mm(tmp_path: Path) -> None:
    depth = _depth_m()
    path = write_depth(tmp_path / "d" / "depth.png", depth)
    stored = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert stored.dtype == np.uint16
    assert stored.shape == depth.shape
    np.testing.assert_array_equal(stored == 0, np.isnan(depth))
    back = read_depth(path)
    assert back.dtype == np.float32
    np.testing.assert_array_equal(np.isnan(back), np.isnan(depth))
    assert np.nanmax(np.abs(back - depth)) <= 0.0005 + 1e-6


def test_png_round_trip_is_exact_for_whole_mm(tmp_path: Path) -> None:
    depth = depth_mm_to_m(np.random.default_rng(3).integers(0, 7000, (10, 10)).astype(np.uint16))
    back = read_depth(write_depth(tmp_path / "mm.png", depth))
    np.testing.assert_array_equal(back, depth)  # NaN compares equal here


@pytest.mark.parametrize("suffix", [".npy", ".tif", ".tiff"])
def test_float_round_trip_is_exact(tmp_path: Path, suffix: str) -> None:
    depth = _depth_m(seed=5)
    path = write_depth(tmp_path / f"depth{suffix}", depth)
    back = read_depth(path)
    assert back.dtype == np.float32
    np.testing.assert_array_equal(back, depth)


def test_write_npy_stores_float32_metres_and_zero_as_nan(tmp_path: Path) -> None:
    path = write_depth(tmp_path / "d.npy", np.array([[0.0, 1.5]], np.float64))
    stored = np.load(path)
    assert stored.dtype == np.float32
    assert np.isnan(stored[0, 0])
    assert stored[0, 1] == np.float32(1.5)


def test_npy_integer_is_mm_unless_scale_given(tmp_path: Path) -> None:
    path = tmp_path / "mm.npy"
    np.save(path, np.array([[0, 1500]], np.uint16))
    depth = read_depth(path)
    assert np.isnan(depth[0, 0])
    assert depth[0, 1] == np.float32(1.5)
    assert read_depth(path, scale_m=0.0001)[0, 1] == np.float32(0.15)


def test_float_mm_is_refused_without_scale(tmp_path: Path) -> None:
    path = tmp_path / "float_mm.npy"
    np.save(path, np.full((4, 4), 1234.0, np.float32))
    with pytest.raises(DataFileError, match=r"float_mm\.npy.*looks like millimetres"):
        read_depth(path)
    assert read_depth(path, scale_m=0.001)[0, 0] == np.float32(1.234)


def test_negative_depth_in_file_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "neg.npy"
    np.save(path, np.array([[1.0, -0.5]], np.float32))
    with pytest.raises(DataFileError, match=r"neg\.npy.*negative"):
        read_depth(path)


def test_npy_must_be_2d(tmp_path: Path) -> None:
    path = tmp_path / "rgb.npy"
    np.save(path, np.ones((4, 4, 3), np.float32))
    with pytest.raises(DataFileError, match=r"rgb\.npy.*2-D"):
        read_depth(path)


def test_write_depth_refuses_integer_arrays_and_bad_suffix(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="depth_mm_to_m"):
        write_depth(tmp_path / "d.png", np.ones((3, 3), np.uint16))
    with pytest.raises(DataFileError, match=r"d\.exr.*unsupported"):
        write_depth(tmp_path / "d.exr", np.ones((3, 3), np.float32))
    with pytest.raises(InputError, match=r"65\.535"):
        write_depth(tmp_path / "far.png", np.full((2, 2), 70.0, np.float32))


# -- depth files: bad inputs ----------------------------------------------------------------------
def test_missing_depth_file(tmp_path: Path) -> None:
    with pytest.raises(DataFileError, match=r"absent\.png: file not found"):
        read_depth(tmp_path / "absent.png")


def test_text_file_named_png_as_depth(tmp_path: Path) -> None:
    path = tmp_path / "fake.png"
    path.write_text("depth,1,2,3\n")
    with pytest.raises(DataFileError, match=r"fake\.png.*text file.*16-bit"):
        read_depth(path)


@pytest.mark.parametrize(
    ("image", "got"),
    [
        (np.full((5, 5), 100, np.uint8), "8-bit 1-channel"),
        (np.full((5, 5, 3), 100, np.uint8), "8-bit 3-channel"),
        (np.full((5, 5, 3), 100, np.uint16), "16-bit 3-channel"),
    ],
)
def test_wrong_png_kind_as_depth(tmp_path: Path, image: np.ndarray, got: str) -> None:
    path = tmp_path / "vis.png"
    assert cv2.imwrite(str(path), image)
    with pytest.raises(DataFileError) as info:
        read_depth(path)
    message = str(info.value)
    assert "vis.png" in message
    assert f"expected a 16-bit single-channel PNG of depth in mm, got {got}" in message


def test_unsupported_suffix(tmp_path: Path) -> None:
    path = tmp_path / "depth.exr"
    path.write_bytes(b"v/1\x01rest")
    with pytest.raises(DataFileError, match=r"depth\.exr.*'\.png'"):
        read_depth(path)


def test_variable_only_for_mat(tmp_path: Path) -> None:
    path = write_depth(tmp_path / "d.npy", _depth_m())
    with pytest.raises(InputError, match="variable"):
        read_depth(path, variable="depth")


# -- MATLAB files ---------------------------------------------------------------------------------
def test_mat_single_variable(tmp_path: Path) -> None:
    raw = np.array([[0, 900], [1500, 2000]], np.uint16)
    path = tmp_path / "one.mat"
    scipy.io.savemat(path, {"whatever": raw, "stamp": 12.5, "row": np.arange(5.0)})
    depth = read_depth(path)  # scalars and vectors are not candidates
    np.testing.assert_array_equal(depth, depth_mm_to_m(raw))


def test_mat_prefers_depth_names(tmp_path: Path) -> None:
    path = tmp_path / "two.mat"
    depth_mm = np.full((3, 4), 1000, np.uint16)
    scipy.io.savemat(path, {"transformed_ir": np.ones((3, 4), np.uint16), "depth": depth_mm})
    assert read_depth(path)[0, 0] == np.float32(1.0)
    assert read_ir(path).tolist() == np.ones((3, 4), np.uint16).tolist()


def test_mat_ambiguous_lists_variables(tmp_path: Path) -> None:
    path = tmp_path / "ambiguous.mat"
    scipy.io.savemat(path, {"left": np.ones((3, 4), np.uint16), "right": np.ones((3, 4))})
    with pytest.raises(DataFileError) as info:
        read_depth(path)
    message = str(info.value)
    assert "ambiguous.mat" in message
    assert "left" in message
    assert "right" in message
    assert "variable=" in message
    assert read_depth(path, variable="right")[0, 0] == np.float32(1.0)


def test_mat_missing_variable(tmp_path: Path) -> None:
    path = tmp_path / "m.mat"
    scipy.io.savemat(path, {"a": np.ones((3, 4))})
    with pytest.raises(DataFileError, match=r"m\.mat: no variable 'depth'.*a \(float64 3x4\)"):
        read_depth(path, variable="depth")


def test_mat_without_images(tmp_path: Path) -> None:
    path = tmp_path / "meta.mat"
    scipy.io.savemat(path, {"name": "tree 3", "stamp": 4.0})
    with pytest.raises(DataFileError, match=r"meta\.mat: no 2-D numeric depth variable"):
        read_depth(path)


def test_mat_v73_suggests_h5py(tmp_path: Path) -> None:
    path = tmp_path / "v73.mat"
    header = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  1 00:00:00 2024 HDF5"
    path.write_bytes(header.ljust(512, b" ") + b"\x89HDF\r\n\x1a\n" + b"\x00" * 64)
    with pytest.raises(DataFileError, match=r"v73\.mat.*v7\.3.*h5py"):
        read_depth(path)


def test_text_file_named_mat(tmp_path: Path) -> None:
    path = tmp_path / "notes.mat"
    path.write_text("not a matlab file at all, just some words\n" * 5)
    with pytest.raises(DataFileError, match=r"notes\.mat: not a readable MATLAB \.mat file"):
        read_mat(path)


def test_read_mat_named_variable_any_shape(tmp_path: Path) -> None:
    path = tmp_path / "stack.mat"
    stack = np.arange(24, dtype=np.int16).reshape(2, 3, 4)
    scipy.io.savemat(path, {"stack": stack, "image": np.ones((5, 6), np.uint8)})
    np.testing.assert_array_equal(read_mat(path, variable="stack"), stack)
    assert read_mat(path).shape == (5, 6)  # the only 2-D image-shaped variable
    struct_path = tmp_path / "struct.mat"
    scipy.io.savemat(struct_path, {"s": {"x": 1}})
    with pytest.raises(DataFileError, match=r"struct\.mat: variable 's' is struct"):
        read_mat(struct_path, variable="s")


# -- IR -------------------------------------------------------------------------------------------
def test_ir_png_16_and_8_bit(tmp_path: Path) -> None:
    ir16 = np.random.default_rng(0).integers(0, 65536, (6, 7)).astype(np.uint16)
    assert cv2.imwrite(str(tmp_path / "ir16.png"), ir16)
    np.testing.assert_array_equal(read_ir(tmp_path / "ir16.png"), ir16)
    ir8 = np.arange(42, dtype=np.uint8).reshape(6, 7)
    assert cv2.imwrite(str(tmp_path / "ir8.png"), ir8)
    back = read_ir(tmp_path / "ir8.png")
    assert back.dtype == np.uint8
    np.testing.assert_array_equal(back, ir8)


def test_ir_float_and_refusals(tmp_path: Path) -> None:
    np.save(tmp_path / "amp.npy", np.full((3, 3), 0.25))
    amp = read_ir(tmp_path / "amp.npy")
    assert amp.dtype == np.float32
    assert float(amp[0, 0]) == 0.25
    assert cv2.imwrite(str(tmp_path / "colour.png"), np.zeros((3, 3, 3), np.uint8))
    with pytest.raises(DataFileError, match=r"colour\.png.*single-channel"):
        read_ir(tmp_path / "colour.png")
    np.save(tmp_path / "wide.npy", np.full((3, 3), 70, np.int32))
    wide = read_ir(tmp_path / "wide.npy")
    assert wide.dtype == np.uint16
    assert int(wide[0, 0]) == 70
    np.save(tmp_path / "neg.npy", np.full((3, 3), -1, np.int32))
    with pytest.raises(DataFileError, match=r"neg\.npy.*0\.\.65535"):
        read_ir(tmp_path / "neg.npy")


def test_write_ir_round_trip_keeps_dtype(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    cases = {
        "ir8.png": rng.integers(0, 256, (6, 7)).astype(np.uint8),
        "ir16.png": rng.integers(0, 65536, (6, 7)).astype(np.uint16),
        "ir16.npy": rng.integers(0, 65536, (6, 7)).astype(np.uint16),
        "amp.npy": rng.uniform(0.0, 2.0, (6, 7)).astype(np.float32),
    }
    for name, ir in cases.items():
        path = write_ir(tmp_path / "nested" / name, ir)
        assert path == tmp_path / "nested" / name
        back = read_ir(path)
        assert back.dtype == ir.dtype, name
        np.testing.assert_array_equal(back, ir)
    with pytest.raises(DataFileError, match=r"float\.png.*\.npy"):
        write_ir(tmp_path / "float.png", cases["amp.npy"])
    assert not (tmp_path / "float.png").exists()
    with pytest.raises(DataFileError, match=r"ir\.jpg.*unsupported file type"):
        write_ir(tmp_path / "ir.jpg", cases["ir8.png"])
    with pytest.raises(InputError, match="ir"):
        write_ir(tmp_path / "colour.npy", np.zeros((3, 3, 3), np.uint8))


# -- real data ------------------------------------------------------------------------------------
@pytest.mark.shared_data
def test_ak_apple_depth(ak_apple: Path) -> None:
    files = sorted((ak_apple / "images").glob("*_D.mat"))
    assert len(files) == 4
    for path in files:
        depth = read_depth(path)
        assert depth.shape == (1080, 1920)
        assert depth.dtype == np.float32
        valid = np.isfinite(depth)
        assert 0.1 < valid.mean() < 0.6  # README: about 70 % of pixels have no measurement
        assert 0.3 < float(np.nanmin(depth)) < float(np.nanmax(depth)) < 6.0
        raw = scipy.io.loadmat(path)["transformed_depth"]
        np.testing.assert_array_equal(~valid, raw == 0)
        np.testing.assert_array_equal(depth[valid], (raw[valid] * 0.001).astype(np.float32))


@pytest.mark.shared_data
def test_ak_apple_ir(ak_apple: Path) -> None:
    files = sorted((ak_apple / "images").glob("*_I.mat"))
    assert len(files) == 4
    for path in files:
        ir = read_ir(path)
        assert ir.shape == (1080, 1920)
        assert ir.dtype == np.uint16
        assert int(ir.max()) > 100
        depth = read_depth(path.with_name(path.name.replace("_I.mat", "_D.mat")))
        # IR is registered to the same geometry: it is present where depth is
        assert np.mean(ir[np.isfinite(depth)] > 0) > 0.9
