"""Tests of pomona.evaluate.size against hand arithmetic and 003 Table 1."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pomona.errors import InputError
from pomona.evaluate import size_error_stats

# 003 Table 1, in cm: (MAE, St.Dev. of the absolute error, RMSE, MAPE %)
TABLE1_CM = {"equatorial": (1.10, 0.78, 1.35, 12.4), "polar": (1.05, 0.79, 1.31, 13.3)}


def test_size_error_stats_hand_computed() -> None:
    truth = [100.0, 100.0, 100.0, 100.0]
    estimated = [110.0, 90.0, 100.0, 140.0]
    s = size_error_stats(estimated, truth)
    # e = +10, -10, 0, +40; |e| = 10, 10, 0, 40
    # MAE = 60 / 4 = 15
    assert s.mae_mm == pytest.approx(15.0)
    # SD (ddof 0) of |e|: deviations -5, -5, -15, 25 -> squares 25 + 25 + 225 + 625 = 900 -> 900/4
    assert s.sd_mm == pytest.approx(15.0)
    # RMSE = sqrt((100 + 100 + 0 + 1600) / 4) = sqrt(450)
    assert s.rmse_mm == pytest.approx(math.sqrt(450.0))
    # MAPE = mean(10, 10, 0, 40 %) = 15 %
    assert s.mape_pct == pytest.approx(15.0)
    # bias = (10 - 10 + 0 + 40) / 4 = 10 (overestimate)
    assert s.bias_mm == pytest.approx(10.0)
    assert (s.n, s.n_missing) == (4, 0)


def test_mape_uses_each_true_size() -> None:
    # errors 5 mm on 50 mm (10 %) and 5 mm on 100 mm (5 %): MAPE 7.5 %, not 5/75 = 6.67 %
    s = size_error_stats([55.0, 95.0], [50.0, 100.0])
    assert s.mape_pct == pytest.approx(7.5)
    assert s.bias_mm == pytest.approx(0.0)


@pytest.mark.parametrize("row", sorted(TABLE1_CM))
def test_table1_rows_reproduced_from_their_mae_and_sd(row: str) -> None:
    # With the population SD of |e|: RMSE^2 = MAE^2 + SD^2. 003's rounded figures agree:
    # equatorial sqrt(1.10^2 + 0.78^2) = 1.3485 -> 1.35;
    # polar sqrt(1.05^2 + 0.79^2) = 1.3140 -> 1.31
    mae_cm, sd_cm, rmse_cm, _ = TABLE1_CM[row]
    assert round(math.hypot(mae_cm, sd_cm), 2) == rmse_cm
    # 96 fruit (as in 003) whose |e| is MAE - SD for half and MAE + SD for the other half
    # (mean MAE, population SD exactly SD), with alternating signs, on a 89.1 mm fruit
    mae, sd = 10 * mae_cm, 10 * sd_cm
    abs_err = np.repeat([mae - sd, mae + sd], 48)
    sign = np.tile([1.0, -1.0], 48)
    truth = np.full(96, 89.1)
    s = size_error_stats(truth + sign * abs_err, truth)
    assert s.n == 96
    assert s.mae_mm == pytest.approx(mae)
    assert s.sd_mm == pytest.approx(sd)
    assert round(s.rmse_mm / 10, 2) == rmse_cm
    assert s.bias_mm == pytest.approx(0.0, abs=1e-9)


def test_table1_like_sample_reproduces_identity_and_units() -> None:
    # A 96-fruit sample shaped like 003's equatorial data (truth ~ 89 mm, errors ~ 11 mm MAE):
    rng = np.random.default_rng(96)
    truth = rng.normal(89.1, 8.5, 96)
    estimated = truth + rng.normal(2.4, 13.0, 96)
    s = size_error_stats(estimated, truth)
    assert s.rmse_mm**2 == pytest.approx(s.mae_mm**2 + s.sd_mm**2, rel=1e-12)
    # sd is the population SD of the absolute error, not the sample SD nor the SD of the error
    abs_err = np.abs(estimated - truth)
    assert s.sd_mm == pytest.approx(float(np.sqrt(np.mean((abs_err - abs_err.mean()) ** 2))))
    assert s.sd_mm != pytest.approx(float(np.std(abs_err, ddof=1)), rel=1e-6)
    assert s.sd_mm != pytest.approx(float(np.std(estimated - truth)), rel=1e-3)


@settings(database=None, max_examples=80, deadline=None)
@given(
    errors=st.lists(
        st.floats(-50, 50, allow_nan=False, allow_infinity=False), min_size=1, max_size=40
    ),
    base=st.floats(20, 150),
)
def test_size_error_stats_invariants(errors: list[float], base: float) -> None:
    truth = np.full(len(errors), base)
    estimated = truth + np.array(errors)
    s = size_error_stats(estimated, truth)
    assert s.rmse_mm**2 == pytest.approx(s.mae_mm**2 + s.sd_mm**2, rel=1e-9, abs=1e-9)
    assert 0.0 <= s.mae_mm <= s.rmse_mm + 1e-12
    assert abs(s.bias_mm) <= s.mae_mm + 1e-9
    # with equal true sizes MAPE is the MAE as a percentage of that size
    assert s.mape_pct == pytest.approx(100.0 * s.mae_mm / base, rel=1e-9, abs=1e-9)
    # the order of the pairs does not matter
    r = size_error_stats(estimated[::-1], truth[::-1])
    assert r.mae_mm == pytest.approx(s.mae_mm)
    assert r.rmse_mm == pytest.approx(s.rmse_mm)


def test_nan_estimates_raise_by_default_and_drop_on_request() -> None:
    est = [100.0, np.nan, 90.0]
    truth = [100.0, 80.0, 100.0]
    with pytest.raises(InputError, match=r"estimated_mm.*index 1"):
        size_error_stats(est, truth)
    s = size_error_stats(est, truth, drop_missing=True)
    # kept pairs: errors 0 and -10
    assert (s.n, s.n_missing) == (2, 1)
    assert s.mae_mm == pytest.approx(5.0)
    assert s.bias_mm == pytest.approx(-5.0)
    with pytest.raises(InputError, match="estimated_mm"):
        size_error_stats([np.nan, np.nan], [1.0, 2.0], drop_missing=True)


@pytest.mark.parametrize(
    ("est", "truth", "name"),
    [
        ([1.0, 2.0], [1.0, 2.0, 3.0], "truth_mm"),
        ([[1.0, 2.0]], [[1.0, 2.0]], "estimated_mm"),
        ([1.0], [0.0], "truth_mm"),
        ([1.0], [-3.0], "truth_mm"),
        ([1.0], [np.nan], "truth_mm"),
        ([np.inf], [1.0], "estimated_mm"),
        ([], [], "estimated_mm"),
        (["a"], [1.0], "estimated_mm"),
    ],
)
def test_bad_inputs_name_the_argument(est: object, truth: object, name: str) -> None:
    with pytest.raises(InputError, match=name):
        size_error_stats(est, truth)  # type: ignore[arg-type]


def test_to_dict_keys_and_json() -> None:
    d = size_error_stats([101.0, 99.0], [100.0, 100.0]).to_dict()
    assert set(d) == {"mae_mm", "sd_mm", "rmse_mm", "mape_pct", "n", "bias_mm", "n_missing"}
    assert json.loads(json.dumps(d)) == d
    assert type(d["n"]) is int
    assert type(d["mae_mm"]) is float
    assert d["mae_mm"] == pytest.approx(1.0)
    assert d["sd_mm"] == pytest.approx(0.0)
