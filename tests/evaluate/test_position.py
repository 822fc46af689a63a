"""Tests of pomona.evaluate.position: 3D error statistics and the 002 Fig. 9 range table."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pomona.errors import InputError
from pomona.evaluate import (
    FIG9_BIN_EDGES_M,
    position_error_by_range,
    position_error_stats,
)


def test_position_error_stats_hand_computed() -> None:
    truth = np.array([[0.0, 0.0, 1.0], [0.1, -0.2, 2.0], [0.0, 0.0, 0.5]])
    offsets_mm = np.array([[3.0, 4.0, 0.0], [0.0, 0.0, -12.0], [-2.0, 0.0, 0.0]])
    s = position_error_stats(truth + offsets_mm / 1000.0, truth)
    # Euclidean errors: 5, 12, 2 mm
    assert s.n == 3
    assert s.mean_mm == pytest.approx(19 / 3)
    assert s.rmse_mm == pytest.approx(math.sqrt((25 + 144 + 4) / 3))
    assert s.median_mm == pytest.approx(5.0)
    assert s.max_mm == pytest.approx(12.0)
    # per axis |e|: x (3, 0, 2) -> 5/3, y (4, 0, 0) -> 4/3, z (0, 12, 0) -> 4
    assert s.mae_x_mm == pytest.approx(5 / 3)
    assert s.mae_y_mm == pytest.approx(4 / 3)
    assert s.mae_z_mm == pytest.approx(4.0)
    # signed: x (3 + 0 - 2) / 3, z -12 / 3
    assert s.bias_x_mm == pytest.approx(1 / 3)
    assert s.bias_z_mm == pytest.approx(-4.0)


def test_position_error_stats_missing_and_bad_input() -> None:
    truth = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 2.0]])
    est = np.array([[0.0, 0.0, 1.01], [np.nan, 0.0, 2.0]])
    with pytest.raises(InputError, match=r"estimated_m.*row 1"):
        position_error_stats(est, truth)
    s = position_error_stats(est, truth, drop_missing=True)
    assert (s.n, s.n_missing) == (1, 1)
    assert s.mean_mm == pytest.approx(10.0)
    with pytest.raises(InputError, match="truth_m"):
        position_error_stats(truth, truth[:1])
    with pytest.raises(InputError, match="truth_m"):
        position_error_stats(truth, np.array([[0.0, np.inf, 1.0], [0.0, 0.0, 1.0]]))
    with pytest.raises(InputError, match="estimated_m"):
        position_error_stats(np.zeros((0, 3)), np.zeros((0, 3)))


def test_position_error_stats_names_estimated_shape() -> None:
    with pytest.raises(InputError, match=r"estimated_m: expected an array of shape \(N, 3\)"):
        position_error_stats(np.zeros((2, 2)), np.zeros((2, 3)))


@settings(database=None, max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 30))
def test_position_error_stats_invariants(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    truth = rng.uniform([-0.5, -0.5, 0.3], [0.5, 0.5, 1.6], (n, 3))
    est = truth + rng.normal(0.0, 0.01, (n, 3))
    s = position_error_stats(est, truth)
    assert 0.0 <= s.median_mm <= s.max_mm + 1e-12
    assert s.mean_mm <= s.rmse_mm + 1e-9
    assert s.rmse_mm <= s.max_mm + 1e-9
    # the Euclidean error is at least the error along any one axis
    assert s.mean_mm >= max(s.mae_x_mm, s.mae_y_mm, s.mae_z_mm) - 1e-9
    # a rigid translation of both sets changes nothing
    shifted = position_error_stats(est + 0.25, truth + 0.25)
    assert shifted.mean_mm == pytest.approx(s.mean_mm, abs=1e-6)
    # swapping estimate and truth flips the bias only
    swapped = position_error_stats(truth, est)
    assert swapped.bias_z_mm == pytest.approx(-s.bias_z_mm, abs=1e-9)
    assert swapped.rmse_mm == pytest.approx(s.rmse_mm)


def test_fig9_bins_are_centred_on_002_measurement_distances() -> None:
    edges = np.array(FIG9_BIN_EDGES_M)
    assert edges.size == 15
    centres = (edges[:-1] + edges[1:]) / 2
    # 002 §III-C: "15 random targets per 100 mm from 300 mm to 1600 mm" -> 0.3, 0.4, ..., 1.6 m
    assert np.allclose(centres, np.arange(3, 17) / 10)
    assert np.allclose(np.diff(edges), 0.1)


def test_position_error_by_range_hand_computed() -> None:
    truth = np.array(
        [
            [0.0, 0.0, 0.30],  # bin [0.25, 0.35)
            [0.0, 0.0, 0.32],  # same bin
            [0.0, 0.0, 0.35],  # lower edge of [0.35, 0.45): half-open bins
            [0.0, 0.0, 1.65],  # upper edge of the last bin, which is closed
            [0.0, 0.0, 2.00],  # outside every bin
        ]
    )
    dz_mm = np.array([10.0, -10.0, 4.0, -6.0, 99.0])
    est = truth.copy()
    est[:, 2] += dz_mm / 1000.0
    table = position_error_by_range(est, truth, bin_edges_m=FIG9_BIN_EDGES_M)
    assert len(table.rows) == 14
    first, second = table.rows[0], table.rows[1]
    assert (first.lo_m, first.hi_m, first.n) == (0.25, 0.35, 2)
    # signed errors +10 and -10 cancel; absolute ones do not
    assert first.mean_range_error_mm == pytest.approx(0.0, abs=1e-9)
    assert first.mean_abs_range_error_mm == pytest.approx(10.0)
    assert first.mean_mm == pytest.approx(10.0)
    assert first.rmse_mm == pytest.approx(10.0)
    assert second.n == 1
    assert second.mean_range_error_mm == pytest.approx(4.0)
    last = table.rows[-1]
    assert last.n == 1
    assert last.mean_range_error_mm == pytest.approx(-6.0)
    assert last.max_mm == pytest.approx(6.0)
    assert table.n_outside == 1
    # empty bins: n = 0 and None figures, also in JSON
    empty = table.rows[5]
    assert empty.n == 0
    assert empty.mean_range_error_mm is None
    assert empty.mean_mm is None
    assert empty.max_mm is None
    d = table.to_dict()
    assert json.loads(json.dumps(d)) == d
    assert d["rows"][5]["mean_abs_range_error_mm"] is None
    assert d["range_of"] == "z"
    assert d["n_outside"] == 1


def test_position_error_by_range_distance_vs_z() -> None:
    # a point at (0.3, 0, 0.4) m: z = 0.4 m, distance 0.5 m
    truth = np.array([[0.3, 0.0, 0.4]])
    est = truth * 1.01  # 1 % further along the ray
    by_z = position_error_by_range(est, truth, bin_edges_m=[0.35, 0.45, 0.55], range_of="z")
    by_d = position_error_by_range(est, truth, bin_edges_m=[0.35, 0.45, 0.55], range_of="distance")
    assert [r.n for r in by_z.rows] == [1, 0]
    assert [r.n for r in by_d.rows] == [0, 1]
    # range errors: z 0.4 * 1 % = 4 mm; distance 0.5 * 1 % = 5 mm (= the 3D error here)
    assert by_z.rows[0].mean_range_error_mm == pytest.approx(4.0)
    assert by_d.rows[1].mean_range_error_mm == pytest.approx(5.0)
    assert by_d.rows[1].mean_mm == pytest.approx(5.0)


def test_position_error_by_range_bins_by_true_range() -> None:
    # a wild estimate does not move the point to the estimate's bin
    truth = np.array([[0.0, 0.0, 0.5]])
    est = np.array([[0.0, 0.0, 1.5]])
    table = position_error_by_range(est, truth, bin_edges_m=[0.0, 1.0, 2.0])
    assert [r.n for r in table.rows] == [1, 0]
    assert table.rows[0].mean_range_error_mm == pytest.approx(1000.0)


@settings(database=None, max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(0, 60))
def test_position_error_by_range_counts_every_point_once(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    truth = rng.uniform([-0.3, -0.3, 0.1], [0.3, 0.3, 1.9], (n, 3))
    est = truth + rng.normal(0.0, 0.005, (n, 3))
    table = position_error_by_range(est, truth, bin_edges_m=FIG9_BIN_EDGES_M)
    assert sum(r.n for r in table.rows) + table.n_outside == n
    expected = np.histogram(truth[:, 2], bins=np.array(FIG9_BIN_EDGES_M))[0]
    assert [r.n for r in table.rows] == expected.tolist()
    if n:
        # one bin holding everything reproduces the overall statistics
        whole = position_error_by_range(est, truth, bin_edges_m=[0.0, 2.0]).rows[0]
        overall = position_error_stats(est, truth)
        assert whole.n == n
        assert whole.mean_mm == pytest.approx(overall.mean_mm)
        assert whole.rmse_mm == pytest.approx(overall.rmse_mm)
        assert whole.mean_abs_range_error_mm == pytest.approx(overall.mae_z_mm)
        assert whole.mean_range_error_mm == pytest.approx(overall.bias_z_mm, abs=1e-9)


def test_position_error_by_range_bad_options() -> None:
    pts = np.array([[0.0, 0.0, 1.0]])
    for edges in ([1.0], [1.0, 1.0], [2.0, 1.0], [0.0, np.nan]):
        with pytest.raises(InputError, match="bin_edges_m"):
            position_error_by_range(pts, pts, bin_edges_m=edges)
    with pytest.raises(InputError, match="range_of"):
        position_error_by_range(pts, pts, bin_edges_m=[0, 2], range_of="x")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="estimated_m"):
        position_error_by_range(pts * np.nan, pts, bin_edges_m=[0, 2])
    table = position_error_by_range(pts * np.nan, pts, bin_edges_m=[0, 2], drop_missing=True)
    assert table.n_missing == 1
    assert table.rows[0].n == 0
