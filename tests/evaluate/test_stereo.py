"""Tests of pomona.evaluate.stereo against 002 Table 2."""

from __future__ import annotations

import json

import pytest

from pomona.errors import InputError
from pomona.evaluate import count_match_outcomes, stereo_match_rates

# 002 Table 2: condition -> (target pairs, matched by the proposed method, its %,
#                            matched by the previous method, its %)
TABLE2 = {
    "sunny front-lit, partial occlusion": (217, 206, 94.93, 186, 85.71),
    "sunny front-lit, non-occluded": (64, 51, 79.69, 48, 75.00),
    "sunny back-lit, partial occlusion": (303, 294, 97.03, 278, 91.75),
    "sunny back-lit, non-occluded": (110, 97, 88.18, 87, 79.09),
    "cloudy, partial occlusion": (278, 268, 96.40, 243, 87.41),
    "cloudy, non-occluded": (64, 52, 81.25, 46, 71.88),
}
TABLE2_TOTAL = (1036, 968, 93.44, 888, 85.71)


def test_table2_proposed_method_rows_and_pooled_total() -> None:
    rates = stereo_match_rates({k: (v[0], v[1]) for k, v in TABLE2.items()})
    assert [r.condition for r in rates.rows] == list(TABLE2)
    for row in rates.rows:
        assert row.success_pct is not None
        assert round(row.success_pct, 2) == TABLE2[row.condition][2]
    # 002's "Total" is pooled: 968 / 1036 = 93.44 %
    assert (rates.total.n_targets, rates.total.n_matched) == TABLE2_TOTAL[:2]
    assert rates.total.success_pct is not None
    assert round(rates.total.success_pct, 2) == TABLE2_TOTAL[2]
    # ... and not the mean of the six condition rates, 537.48 / 6 = 89.58 %
    assert rates.mean_of_conditions_pct is not None
    assert round(rates.mean_of_conditions_pct, 2) == 89.58
    assert abs(rates.mean_of_conditions_pct - rates.total.success_pct) > 3.0


def test_table2_previous_method_total() -> None:
    rates = stereo_match_rates({k: (v[0], v[3]) for k, v in TABLE2.items()})
    for row in rates.rows:
        assert row.success_pct is not None
        assert round(row.success_pct, 2) == TABLE2[row.condition][4]
    assert rates.total.n_matched == TABLE2_TOTAL[3]
    assert rates.total.success_pct is not None
    assert round(rates.total.success_pct, 2) == TABLE2_TOTAL[4]


def test_recognition_rate_of_004() -> None:
    # 004 §3: 547 of 592 fruits recognised = 92.4 %
    rates = stereo_match_rates({"all images": (592, 547)})
    assert rates.total.success_pct is not None
    assert round(rates.total.success_pct, 1) == 92.4


def test_empty_conditions() -> None:
    rates = stereo_match_rates({"night": (0, 0), "day": (4, 3)})
    assert rates.rows[0].success_pct is None
    assert rates.rows[1].success_pct == pytest.approx(75.0)
    assert rates.total.success_pct == pytest.approx(75.0)
    assert rates.mean_of_conditions_pct == pytest.approx(75.0)
    nothing = stereo_match_rates({})
    assert nothing.rows == ()
    assert nothing.total.success_pct is None
    assert nothing.mean_of_conditions_pct is None
    d = rates.to_dict()
    assert json.loads(json.dumps(d)) == d
    assert d["rows"][0] == {
        "condition": "night",
        "n_targets": 0,
        "n_matched": 0,
        "success_pct": None,
    }
    assert d["total"]["condition"] == "total"


@pytest.mark.parametrize(
    ("pair", "match"),
    [
        ((3, 4), r"counts\['fog'\] n_matched"),
        ((-1, 0), r"counts\['fog'\] n_targets"),
        ((3.5, 1), r"counts\['fog'\] n_targets"),
        ((3,), r"counts\['fog'\]"),
        ("ab", r"counts\['fog'\]"),
    ],
)
def test_bad_counts_name_the_condition(pair: object, match: str) -> None:
    with pytest.raises(InputError, match=match):
        stereo_match_rates({"fog": pair})  # type: ignore[dict-item]


def test_count_match_outcomes() -> None:
    conditions = ["sunny", "cloudy", "sunny", "sunny", "cloudy"]
    matched = [True, False, True, False, True]
    counts = count_match_outcomes(conditions, matched)
    # sunny: 3 targets, 2 matched; cloudy: 2 targets, 1 matched; first-appearance order
    assert counts == {"sunny": (3, 2), "cloudy": (2, 1)}
    assert list(counts) == ["sunny", "cloudy"]
    rates = stereo_match_rates(counts)
    assert rates.total.success_pct == pytest.approx(60.0)
    assert count_match_outcomes([], []) == {}
    with pytest.raises(InputError, match="matched"):
        count_match_outcomes(conditions, matched[:4])
    with pytest.raises(InputError, match="matched"):
        count_match_outcomes(["a"], [1])
