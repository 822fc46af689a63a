"""Fruit, FruitQuality and SceneResult: validation and JSON/CSV round trips."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pomona import (
    CameraIntrinsics,
    Detections,
    Fruit,
    FruitQuality,
    InputError,
    SceneResult,
    Transform,
)
from pomona.core import (
    CSV_COLUMNS,
    SCHEMA_VERSION,
    fruits_from_csv,
    results_from_json,
    results_to_csv,
    results_to_json,
)


def _fruit(i: int, rng: np.random.Generator) -> Fruit:
    return Fruit(
        fruit_id=i,
        center_m=rng.normal(size=3),
        diameter_polar_mm=float(rng.uniform(50, 90)),
        diameter_equatorial_mm=float(rng.uniform(50, 90)),
        picking_point_m=rng.normal(size=3),
        stem_direction=rng.normal(size=3),
        box_xyxy_px=np.array([1.5, 2.5, 30.25, 40.125]),
        score=float(rng.random()),
        class_name="apple",
        label=f"A{i}",
        track_id=i + 100,
        quality=FruitQuality(
            valid_depth_count=int(rng.integers(0, 500)), visible_fraction=0.4, flags=("occluded",)
        ),
        method="sphere-fit",
    )


def _result(seed: int = 0, frame_id: str = "frame-1") -> SceneResult:
    rng = np.random.default_rng(seed)
    masks = rng.random((3, 20, 30)) > 0.7
    return SceneResult(
        frame_id=frame_id,
        fruits=(_fruit(0, rng), _fruit(1, rng), Fruit(fruit_id=2)),
        detections=Detections.from_masks(masks, scores=[0.9, 0.8, 0.7]),
        intrinsics=CameraIntrinsics(fx=1040, fy=1040, cx=959.5, cy=539.5, width=1920, height=1080),
        camera_pose=Transform.from_rotvec(
            [0.1, 0.2, 0.3], [1, 2, 3], to_frame="base", from_frame="camera"
        ),
        timestamp_s=1632739212.25,
        pipeline="rgbd-sizing",
        timings_ms={"segment": 12.5, "size": 3.0},
        warnings=("fruit 2: too little depth",),
    )


def test_stem_direction_is_normalised_and_quality_checked() -> None:
    f = Fruit(0, stem_direction=[0.0, -3.0, 0.0])
    np.testing.assert_allclose(f.stem_direction, [0.0, -1.0, 0.0])  # type: ignore[arg-type]
    with pytest.raises(InputError, match="non-zero direction"):
        Fruit(0, stem_direction=[0.0, 0.0, 0.0])
    with pytest.raises(InputError, match=r"visible_fraction: expected a fraction"):
        FruitQuality(visible_fraction=1.5)
    with pytest.raises(InputError, match="diameter_polar_mm"):
        Fruit(0, diameter_polar_mm=-3.0)
    assert Fruit(0, diameter_polar_mm=float("nan")).diameter_polar_mm is None
    assert FruitQuality().ok
    assert not FruitQuality(flags=("too_little_depth",)).ok


def test_scene_result_json_round_trip_is_identical() -> None:
    result = _result()
    text = result.to_json()
    data = json.loads(text)
    assert data["schema"] == "pomona.scene_result"
    assert data["schema_version"] == SCHEMA_VERSION
    back = SceneResult.from_json(text)
    assert back == result
    assert back.fruits[0] == result.fruits[0]
    assert back.fruits[0] != result.fruits[1]


def test_many_results_json_round_trip() -> None:
    results = [_result(0, "a"), _result(1, "b")]
    assert results_from_json(results_to_json(results)) == results


def test_csv_round_trip_is_identical() -> None:
    results = [_result(0, "a"), _result(1, "b")]
    text = results_to_csv(results)
    header = text.splitlines()[0].split(",")
    assert tuple(header) == CSV_COLUMNS
    assert len(text.splitlines()) == 1 + 6
    back = fruits_from_csv(text)
    assert list(back) == ["a", "b"]
    for r in results:
        assert back[r.frame_id] == r.fruits


def test_newer_schema_and_other_schema_are_refused() -> None:
    data = _result().to_dict()
    data["schema_version"] = SCHEMA_VERSION + 1
    with pytest.raises(InputError, match="upgrade pomona"):
        SceneResult.from_dict(data)
    data["schema"] = "something.else"
    with pytest.raises(InputError, match=r"pomona\.scene_result"):
        SceneResult.from_dict(data)
    with pytest.raises(InputError, match="valid JSON"):
        SceneResult.from_json("{not json")


def test_malformed_csv_row_names_the_line() -> None:
    text = results_to_csv([_result()])
    lines = text.splitlines()
    cells = lines[2].split(",")
    cells[CSV_COLUMNS.index("center_y_m")] = ""
    lines[2] = ",".join(cells)
    with pytest.raises(InputError, match="line 3"):
        fruits_from_csv("\n".join(lines), source="x.csv")
