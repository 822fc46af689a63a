"""Ground-truth consistency: boxes, masks, class and instance maps, 3D fruit, camera pose."""

from __future__ import annotations

import numpy as np
import pytest

from pomona.core import mask_box_xyxy_px
from pomona.synth import TRUTH_COLUMNS, generate_scene, render
from pomona.synth import raycast as rc


@pytest.fixture(scope="module")
def rendered() -> list:
    return [
        render(generate_scene(p, seed=s, resolution_scale=0.3))
        for p, s in (("cluster", 0), ("close-shot", 1), ("tree-row", 2), ("fruit-leaf", 3))
    ]


def test_boxes_are_the_tight_boxes_of_the_visible_masks(rendered: list) -> None:
    for r in rendered:
        truth = r.frame.truth
        assert truth.masks is not None
        assert len(truth) > 0
        for box, mask in zip(truth.xyxy_px, truth.masks, strict=True):
            assert mask.any()
            assert np.array_equal(box, mask_box_xyxy_px(mask))
            v, u = np.nonzero(mask)
            assert box[0] <= u.min() - 0.5 + 1e-9
            assert box[2] >= u.max() + 0.5 - 1e-9
            assert box[1] <= v.min() - 0.5 + 1e-9
            assert box[3] >= v.max() + 0.5 - 1e-9


def test_class_map_agrees_with_instance_map(rendered: list) -> None:
    for r in rendered:
        inst = r.instance_id
        sem = r.frame.semantic
        tab = r.buffers.tables
        assert np.array_equal(sem[inst == 0], np.zeros((inst == 0).sum(), np.int32))
        fg = inst > 0
        assert np.array_equal(sem[fg], tab.class_id[inst[fg] - 1])
        # the fruit class is exactly the union of the truth masks
        union = r.frame.truth.masks.any(axis=0)
        assert np.array_equal(union, sem == 1)
        assert set(np.unique(sem)) <= {0, 1, 2, 3, 4}
        assert r.frame.semantic_names == ("background", "fruit", "leaf", "branch", "stem")


def test_data_columns_and_3d_fruit_match_the_scene(rendered: list) -> None:
    for r in rendered:
        lf = r.frame
        scene_pose = lf.camera_pose
        assert scene_pose is not None
        assert (scene_pose.to_frame, scene_pose.from_frame) == ("world", "camera")
        cam_from_world = scene_pose.inverse()
        assert set(TRUTH_COLUMNS) == set(lf.truth.data)
        assert len(lf.fruits) == len(lf.truth)
        for j, fruit in enumerate(lf.fruits):
            i = int(lf.truth.data["fruit_index"][j])
            assert lf.truth.data["label"][j] == fruit.label == f"f{i}"
            assert fruit.fruit_id == j
            spec = _scene_fruit(r, i)
            np.testing.assert_allclose(
                fruit.center_m, cam_from_world.apply(spec.center_m), atol=1e-12
            )
            np.testing.assert_allclose(lf.truth.data["center_m"][j], fruit.center_m)
            np.testing.assert_allclose(
                fruit.stem_direction, cam_from_world.apply_to_vectors(spec.polar_axis), atol=1e-12
            )
            assert fruit.diameter_polar_mm == spec.diameter_polar_mm
            assert fruit.diameter_equatorial_mm == spec.diameter_equatorial_mm
            # the picking point lies on the stem axis, 10 mm (or 0.7 stem lengths) from the peel
            pole = fruit.center_m + fruit.stem_direction * spec.diameter_polar_mm / 2000
            along = fruit.picking_point_m - pole
            assert spec.stem is not None
            assert np.linalg.norm(along) == pytest.approx(spec.stem.picking_distance_m, abs=1e-9)
            assert np.linalg.norm(np.cross(along, fruit.stem_direction)) < 1e-9
            mask = lf.truth.masks[j]
            assert int(lf.truth.data["visible_area_px"][j]) == int(mask.sum())
            assert fruit.quality.valid_depth_count == int(
                np.isfinite(lf.frame.require_depth()[mask]).sum()
            )
            np.testing.assert_array_equal(fruit.box_xyxy_px, lf.truth.xyxy_px[j])
            assert ("occluded" in fruit.quality.flags) == bool(lf.truth.data["occluded"][j])
            assert fruit.method == "synth"


def _scene_fruit(r: object, i: int):  # type: ignore[no-untyped-def]
    src = r.frame.source  # type: ignore[attr-defined]
    scene = generate_scene(src["preset"], seed=int(src["seed"]), resolution_scale=0.3)
    return scene.fruits[i]


def test_instance_ids_follow_the_primitive_order(rendered: list) -> None:
    r = rendered[0]
    tab = r.buffers.tables
    n_f = tab.gid_sph.size
    inst = r.instance_id
    fruit_ids = np.unique(inst[r.frame.semantic == 1])
    assert fruit_ids.max() <= n_f
    assert (tab.kind[fruit_ids - 1] == rc.KIND_SPHEROID).all()
    stems = np.unique(inst[r.frame.semantic == 4])
    assert (tab.owner_fruit[stems - 1] >= 0).all()
