"""Reading hand-written files of each format: coordinate conventions, layouts, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pomona.core.rle import mask_to_rle
from pomona.errors import DataFileError
from pomona.io.datasets import (
    Dataset,
    DatasetWarning,
    base,
    detect_format,
    image_size_hw,
    open_dataset,
)
from pomona.io.datasets.coco import decode_rle_counts, encode_rle_counts, fast_mask_to_rle


def _image(path: Path, shape_hw: tuple[int, int] = (10, 20)) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), np.full((*shape_hw, 3), 128, dtype=np.uint8))
    return path


def _yolo(root: Path, labels: dict[str, str], shape_hw=(10, 20), ext=".png") -> Path:
    for name, text in labels.items():
        _image(root / "images" / f"{name}{ext}", shape_hw)
        if text is not None:
            (root / "labels").mkdir(parents=True, exist_ok=True)
            (root / "labels" / f"{name}.txt").write_text(text)
    (root / "labels").mkdir(parents=True, exist_ok=True)
    return root


# -- YOLO ------------------------------------------------------------------------------------------
def test_yolo_box_convention(tmp_path: Path):
    root = _yolo(tmp_path, {"a": "0 0.5 0.5 0.5 0.4\n1 0.1 0.2 0.2 0.4\n"})
    (root / "data.yaml").write_text("names:\n  0: apple\n  1: pear\nnc: 2\n")
    ds = open_dataset(root)
    assert detect_format(root) == "yolo"
    assert ds.class_names == ("apple", "pear")
    truth = ds.truth(0)
    # W=20, H=10: cx=0.5, w=0.5 -> corner-origin x in [5, 15] -> pomona [4.5, 14.5]
    np.testing.assert_allclose(truth.xyxy_px[0], [4.5, 2.5, 14.5, 6.5], atol=1e-12)
    np.testing.assert_allclose(truth.xyxy_px[1], [-0.5, -0.5, 3.5, 3.5], atol=1e-12)
    assert truth.class_labels == ["apple", "pear"]


def test_yolo_class_names_sources(tmp_path: Path):
    root = _yolo(tmp_path / "a", {"a": "2 0.5 0.5 0.1 0.1\n"})
    assert open_dataset(root).class_names == ("class_0", "class_1", "class_2")
    assert open_dataset(root, class_names=["x", "y", "z"]).class_names == ("x", "y", "z")
    (root / "classes.txt").write_text("r\ns\nt\n")
    assert open_dataset(root).class_names == ("r", "s", "t")
    root_b = _yolo(tmp_path / "b", {"a": "0 0.5 0.5 0.1 0.1\n"})
    (root_b / "data.yaml").write_text("names: [apple]\n")
    assert open_dataset(root_b / "data.yaml").class_names == ("apple",)


def test_yolo_empty_and_missing_label_files_mean_no_objects(tmp_path: Path):
    root = _yolo(tmp_path, {"a": "", "b": None, "c": "\n\n0 0.5 0.5 0.2 0.2\n"})
    ds = open_dataset(root, class_names=["apple"])
    assert [len(ds.truth(i)) for i in range(3)] == [0, 0, 1]
    assert [len(f.truth) for f in ds] == [0, 0, 1]
    assert ds.describe()["extra"]["images_without_labels"] == 1


@pytest.mark.parametrize(
    ("line", "problem"),
    [
        ("0 0.5 0.5 0.2", "got 4 values"),
        ("0 0.5 0.5 0.2 0.2 0.3", "line 3 ends in a confidence .* but line 1 does not"),
        ("0 0.5 0.5", "got 3 values"),
        ("0 0.5 0.5 0.2 0.2 1.5", "confidence 1.5 .* is outside \\[0, 1\\]"),
        ("0 0.5 0.5 0.2 0.2 -0.1", "confidence -0.1 .* is outside \\[0, 1\\]"),
        ("0 0.5 abc 0.2 0.2", "'abc' is not a number"),
        ("0 0.5 0.5 1.2 0.2", "outside \\[0, 1\\]"),
        ("0 -0.1 0.5 0.2 0.2", "outside \\[0, 1\\]"),
        ("3 0.5 0.5 0.2 0.2", "class id 3 is unknown"),
        ("-1 0.5 0.5 0.2 0.2", "class id must be an integer"),
        ("0.5 0.5 0.5 0.2 0.2", "class id must be an integer"),
    ],
)
def test_yolo_malformed_line_names_file_and_line(tmp_path: Path, line: str, problem: str):
    root = _yolo(tmp_path, {"a": f"0 0.5 0.5 0.1 0.1\n\n{line}\n"})
    ds = open_dataset(root, class_names=["apple"])
    with pytest.raises(DataFileError, match=f"line 3: .*{problem}") as info:
        ds[0]
    assert info.value.path == root / "labels" / "a.txt"
    assert "a.txt" in str(info.value)


def test_yolo_prediction_lines_with_confidence(tmp_path: Path):
    # detect: 'class cx cy w h conf' (6 values) -> scores; the box is read as without it
    root = _yolo(tmp_path / "d", {"a": "0 0.5 0.5 0.5 0.4 0.25\n0 0.1 0.2 0.2 0.4 1\n", "b": ""})
    ds = open_dataset(root, class_names=["apple"])
    assert ds.task == "detect"
    t = ds.truth(0)
    np.testing.assert_allclose(t.xyxy_px[0], [4.5, 2.5, 14.5, 6.5], atol=1e-12)
    np.testing.assert_array_equal(t.scores, [0.25, 1.0])
    assert len(ds.truth(1)) == 0
    # obb: 'class x1 y1 ... x4 y4 conf' (10 values)
    root = _yolo(tmp_path / "o", {"a": "0 0.25 0 0.75 0 0.75 1 0.25 1 0.5\n"})
    ds = open_dataset(root, class_names=["apple"])
    assert ds.task == "obb"
    t = ds.truth(0)
    np.testing.assert_allclose(t.obb_px[0], [9.5, 4.5, 10.0, 10.0, 0.0], atol=1e-12)
    np.testing.assert_array_equal(t.scores, [0.5])
    # segment: a 3-point polygon plus conf (8 values)
    root = _yolo(tmp_path / "s", {"a": "0 0.1 0.1 0.2 0.1 0.2 0.2 0.75\n"})
    ds = open_dataset(root, class_names=["apple"])
    assert ds.task == "segment"
    t = ds.truth(0)
    np.testing.assert_array_equal(t.scores, [0.75])
    np.testing.assert_allclose(t.xyxy_px[0], [1.5, 0.5, 3.5, 1.5], atol=1e-12)
    # a box with a confidence in a segment dataset is still a box line
    root = _yolo(
        tmp_path / "m", {"a": "0 0.1 0.1 0.2 0.1 0.2 0.2 0.75\n", "b": "0 .5 .5 .1 .1 .9\n"}
    )
    with pytest.raises(DataFileError, match=r"b.txt: object 1: a box line in a 'segment'"):
        open_dataset(root, class_names=["apple"]).truth(1)


def test_yolo_tolerance_and_lenient_forms(tmp_path: Path):
    root = _yolo(tmp_path, {"a": "0.0 1.0000005 0.5 0.0 0.2\n"})
    truth = open_dataset(root, class_names=["apple"]).truth(0)
    assert len(truth) == 1
    assert truth.class_ids.tolist() == [0]


def test_yolo_segment_and_obb_lines(tmp_path: Path):
    # a 10x10 square polygon in a 20x10 image: corner-origin x 5..15, y 0..10
    root = _yolo(tmp_path / "s", {"a": "0 0.25 0 0.75 0 0.75 1 0.25 1\n0 0 0 0.1 0 0.1 0.5\n"})
    ds = open_dataset(root, class_names=["apple"])
    assert ds.task == "segment"
    t = ds.truth(0)
    np.testing.assert_allclose(t.xyxy_px[0], [4.5, -0.5, 14.5, 9.5])
    assert t.masks is not None
    assert t.masks[0, :, 5:15].all()
    assert not t.masks[0, :, :4].any()
    assert ds.describe()["channels"]["masks"] == 1
    # the same 4-corner lines as oriented boxes
    root = _yolo(tmp_path / "o", {"a": "0 0.25 0 0.75 0 0.75 1 0.25 1\n"})
    ds = open_dataset(root, class_names=["apple"])
    assert ds.task == "obb"
    t = ds.truth(0)
    assert t.obb_px is not None
    np.testing.assert_allclose(t.obb_px[0], [9.5, 4.5, 10.0, 10.0, 0.0], atol=1e-12)
    # ... or as boxes only
    t = open_dataset(root, class_names=["apple"], task="detect").truth(0)
    assert t.obb_px is None
    assert t.masks is None
    np.testing.assert_allclose(t.xyxy_px[0], [4.5, -0.5, 14.5, 9.5])


def test_yolo_box_line_in_a_segment_dataset_is_an_error(tmp_path: Path):
    root = _yolo(tmp_path, {"a": "0 0.1 0.1 0.2 0.1 0.2 0.2\n", "b": "0 0.5 0.5 0.1 0.1\n"})
    ds = open_dataset(root, class_names=["apple"])
    assert len(ds[0].truth) == 1
    with pytest.raises(DataFileError, match=r"b.txt: object 1: a box line in a 'segment'"):
        ds[1]


def test_yolo_missing_folders(tmp_path: Path):
    (tmp_path / "labels").mkdir()
    with pytest.raises(DataFileError, match="no 'images' folder"):
        open_dataset(tmp_path, format="yolo")
    root = tmp_path / "r"
    _image(root / "images" / "a.png")
    with pytest.raises(DataFileError, match="labels folder not found"):
        open_dataset(root, format="yolo")


def test_yolo_splits_and_ultralytics_layout(tmp_path: Path):
    for split in ("valid", "train"):
        _yolo(tmp_path / "rf" / split, {"x": "0 0.5 0.5 0.1 0.1\n"})
    ds = open_dataset(tmp_path / "rf")
    assert ds.splits == ("train", "valid")
    assert ds.frame_ids == ["train/x", "valid/x"]
    with pytest.raises(DataFileError, match=r"no split 'test'.*'train', 'valid'"):
        open_dataset(tmp_path / "rf", split="test")
    ul = tmp_path / "ul"
    for split in ("train", "val"):
        _image(ul / "images" / split / "x.jpg")
        (ul / "labels" / split).mkdir(parents=True)
        (ul / "labels" / split / "x.txt").write_text("0 0.5 0.5 0.1 0.1\n")
    ds = open_dataset(ul)
    assert ds.frame_ids == ["train/x", "val/x"]
    assert ds.describe()["frames_per_split"] == {"train": 1, "val": 1}


def test_bad_frame_is_skipped_with_a_warning(tmp_path: Path):
    root = _yolo(tmp_path, {"a": "0 0.5 0.5 0.1 0.1\n", "b": "0 x\n", "c": ""})
    ds = open_dataset(root, class_names=["apple"])
    with pytest.warns(DatasetWarning, match="skipped frame 'b'"):
        ids = [f.frame_id for f in ds.iter_frames(skip_errors=True)]
    assert ids == ["a", "c"]


def test_opening_and_describing_decode_no_image(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    root = _yolo(tmp_path, {"a": "0 0.5 0.5 0.1 0.1\n", "b": ""}, ext=".jpg")

    def refuse(path: Path) -> None:
        raise AssertionError(f"decoded {path}")

    monkeypatch.setattr(base, "read_color", refuse)
    monkeypatch.setattr(cv2, "imread", refuse)
    monkeypatch.setattr(cv2, "imdecode", refuse)
    ds = open_dataset(root)
    summary = ds.describe()
    json.dumps(summary)
    assert summary["frames"] == 2
    assert summary["objects"] == 1
    assert summary["image_sizes"] == {"20x10": 2}
    assert len(ds.truth(0)) == 1
    with pytest.raises(AssertionError, match="decoded"):
        ds[0]


@pytest.mark.parametrize("ext", [".png", ".jpg"])
@pytest.mark.parametrize("shape_hw", [(1, 1), (17, 33), (480, 640)])
def test_image_size_from_header(tmp_path: Path, ext: str, shape_hw: tuple[int, int]):
    path = _image(tmp_path / f"x{ext}", shape_hw)
    assert image_size_hw(path) == shape_hw
    with pytest.raises(DataFileError, match="not found"):
        image_size_hw(tmp_path / "missing.png")


def test_describe_keys(tmp_path: Path):
    root = _yolo(tmp_path, {"a": "0 0.5 0.5 0.1 0.1\n1 0.5 0.5 0.1 0.1\n", "b": ""})
    d = open_dataset(root, class_names=["apple", "pear"]).describe()
    assert d["format"] == "yolo"
    assert d["objects_per_class"] == {"apple": 1, "pear": 1}
    assert d["frames_without_objects"] == 1
    assert d["channels"] == {"color": 2, "depth": 0, "ir": 0, "masks": 0, "semantic": 0}
    assert set(d) >= {"name", "root", "splits", "data_columns", "truth_fields", "extra"}


def test_nothing_recognised(tmp_path: Path):
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(DataFileError, match="no known dataset layout found; looked for: ak-apple"):
        open_dataset(tmp_path)
    with pytest.raises(DataFileError, match="dataset path not found"):
        open_dataset(tmp_path / "nope")


# -- COCO ------------------------------------------------------------------------------------------
def _coco(root: Path, annotations: list[dict], *, categories=None, images=None) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    _image(root / "images" / "a.png", (10, 20))
    data = {
        "images": images or [{"id": 7, "file_name": "a.png", "width": 20, "height": 10}],
        "annotations": annotations,
        "categories": categories or [{"id": 3, "name": "pear"}, {"id": 1, "name": "apple"}],
    }
    (root / "annotations.json").write_text(json.dumps(data))
    return root


def test_coco_boxes_categories_polygons_rle(tmp_path: Path):
    mask = np.zeros((10, 20), dtype=bool)
    mask[2:5, 3:9] = True
    rle = mask_to_rle(mask)
    compressed = {"size": rle["size"], "counts": encode_rle_counts(rle["counts"])}
    anns = [
        {"id": 1, "image_id": 7, "category_id": 3, "bbox": [5, 0, 10, 10], "iscrowd": 0,
         "area": 100, "segmentation": [[5, 0, 15, 0, 15, 10, 5, 10]]},
        {"id": 2, "image_id": 7, "category_id": 1, "bbox": [3, 2, 6, 3], "iscrowd": 1,
         "area": 18, "segmentation": rle},
        {"id": 3, "image_id": 7, "category_id": 1, "bbox": [3, 2, 6, 3],
         "segmentation": compressed},
        {"id": 4, "image_id": 7, "category_id": 1, "bbox": [0, 0, 2, 2]},
    ]  # fmt: skip
    ds = open_dataset(_coco(tmp_path, anns))
    assert ds.format == "coco"
    assert ds.class_names == ("apple", "pear")  # sorted by category id
    lf = ds[0]
    t = lf.truth
    assert lf.frame_id == "a"
    np.testing.assert_allclose(t.xyxy_px[0], [4.5, -0.5, 14.5, 9.5])
    assert t.class_labels == ["pear", "apple", "apple", "apple"]
    assert t.masks is not None
    assert t.masks[0, :, 5:15].all()
    assert t.masks[0].sum() == 100
    np.testing.assert_array_equal(t.masks[1], mask)
    np.testing.assert_array_equal(t.masks[2], mask)
    assert t.masks[3].sum() == 4  # no segmentation: the box's pixels
    assert t.data["iscrowd"].tolist() == [False, True, False, False]
    assert t.data["area"][:2].tolist() == [100.0, 18.0]


def test_compressed_rle_counts_round_trip():
    rng = np.random.default_rng(5)
    for _ in range(20):
        counts = rng.integers(0, 300, size=rng.integers(1, 40)).tolist()
        assert decode_rle_counts(encode_rle_counts(counts)) == counts
    # a 2x2 mask with the bottom-right pixel set: runs [3, 1]; pycocotools writes "31"
    assert encode_rle_counts([3, 1]) == "31"
    assert decode_rle_counts("31") == [3, 1]


def test_coco_annotation_with_missing_image_id(tmp_path: Path):
    root = _coco(tmp_path, [{"id": 5, "image_id": 99, "category_id": 1, "bbox": [0, 0, 1, 1]}])
    with pytest.raises(DataFileError, match=r"annotations\[0\] \(id 5\) refers to image_id 99"):
        open_dataset(root)


@pytest.mark.parametrize(
    ("ann", "problem"),
    [
        ({"category_id": 2, "bbox": [0, 0, 1, 1]}, "category_id 2, which is not in 'categories'"),
        ({"category_id": 1}, "'bbox' must be"),
        ({"category_id": 1, "bbox": [0, 0, -1, 1]}, "negative width"),
        ({"category_id": 1, "bbox": [0, 0, 1, 1], "segmentation": {"x": 1}}, "neither polygons"),
    ],
)
def test_coco_bad_annotations(tmp_path: Path, ann: dict, problem: str):
    root = _coco(tmp_path, [{"id": 1, "image_id": 7, **ann}])
    with pytest.raises(DataFileError, match=problem):
        open_dataset(root)[0]


def test_coco_missing_image_file_and_bad_json(tmp_path: Path):
    images = [{"id": 7, "file_name": "nothere.png", "width": 20, "height": 10}]
    ds = open_dataset(_coco(tmp_path / "a", [], images=images))
    with pytest.raises(DataFileError, match=r"image 'nothere.png' not found"):
        ds[0]
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "annotations.json").write_text('{"images": [}')
    with pytest.raises(DataFileError, match=r"not valid JSON.*line 1"):
        open_dataset(tmp_path / "b")


def test_coco_size_mismatch_is_reported(tmp_path: Path):
    images = [{"id": 7, "file_name": "a.png", "width": 21, "height": 10}]
    ds = open_dataset(_coco(tmp_path, [], images=images))
    with pytest.raises(DataFileError, match=r"image is 10x20 .* labels say 10x21"):
        ds[0]


def test_pomona_newer_schema_is_refused(tmp_path: Path):
    root = _coco(tmp_path, [])
    data = json.loads((root / "annotations.json").read_text())
    data["pomona"] = {"schema_version": 2}
    (root / "annotations.json").write_text(json.dumps(data))
    with pytest.raises(DataFileError, match="upgrade pomona"):
        open_dataset(root)


# -- VOC -------------------------------------------------------------------------------------------
_VOC = """<annotation><filename>a.png</filename>
<size><width>20</width><height>10</height><depth>3</depth></size>
<object><name>apple</name><difficult>1</difficult>
<bndbox><xmin>5</xmin><ymin>0</ymin><xmax>15</xmax><ymax>10</ymax></bndbox></object>
{extra}</annotation>"""


def test_voc_layouts_and_convention(tmp_path: Path):
    root = tmp_path / "voc"
    _image(root / "JPEGImages" / "a.png")
    (root / "Annotations").mkdir()
    (root / "Annotations" / "a.xml").write_text(_VOC.format(extra=""))
    (root / "ImageSets" / "Main").mkdir(parents=True)
    (root / "ImageSets" / "Main" / "train.txt").write_text("a\n")
    assert detect_format(root) == "voc"
    ds = open_dataset(root)
    assert ds.class_names == ("apple",)
    assert ds.splits == ("train",)
    t = ds[0].truth
    np.testing.assert_allclose(t.xyxy_px[0], [4.5, -0.5, 14.5, 9.5])
    assert t.data["difficult"].tolist() == [True]
    assert open_dataset(root, split="train").frame_ids == ["a"]
    flat = tmp_path / "flat"
    _image(flat / "a.png")
    (flat / "a.xml").write_text(_VOC.format(extra="").replace("bndbox", "bbox"))
    assert len(open_dataset(flat)[0].truth) == 1


@pytest.mark.parametrize(
    ("extra", "problem"),
    [
        ("<object><name>pear</name></object>", "object 2 \\('pear'\\): missing <bndbox>"),
        (
            "<object><name>pear</name><bndbox><xmin>1</xmin><ymin>1</ymin><xmax>2</xmax>"
            "</bndbox></object>",
            "object 2 \\('pear'\\): missing <ymax>",
        ),
        (
            "<object><name>pear</name><bndbox><xmin>1</xmin><ymin>1</ymin><xmax>two</xmax>"
            "<ymax>2</ymax></bndbox></object>",
            "<xmax> is not a number",
        ),
        ("<object><bndbox/></object>", "object 2: missing <name>"),
    ],
)
def test_voc_missing_bbox_fields(tmp_path: Path, extra: str, problem: str):
    _image(tmp_path / "a.png")
    (tmp_path / "a.xml").write_text(_VOC.format(extra=extra))
    ds = open_dataset(tmp_path)
    with pytest.raises(DataFileError, match=problem) as info:
        ds[0]
    assert info.value.path == tmp_path / "a.xml"


def test_voc_missing_image(tmp_path: Path):
    (tmp_path / "a.xml").write_text(_VOC.format(extra=""))
    with pytest.raises(DataFileError, match=r"image of frame 'a' \(a.png\) not found"):
        open_dataset(tmp_path)[0]


def test_dataset_is_a_dataset(tmp_path: Path):
    ds = open_dataset(_yolo(tmp_path, {"a": ""}), class_names=["apple"])
    assert isinstance(ds, Dataset)
    assert len(ds) == 1
    assert ds.index_of("a") == 0
    with pytest.raises(IndexError):
        ds[1]
    with pytest.raises(KeyError, match="no frame 'zz'"):
        ds.index_of("zz")
    assert "YoloDataset" in repr(ds)


@settings(max_examples=60, deadline=None)
@given(
    h=st.integers(1, 12),
    w=st.integers(1, 12),
    seed=st.integers(0, 2**32 - 1),
    density=st.floats(0, 1),
)
def test_fast_rle_equals_core_rle(h: int, w: int, seed: int, density: float):
    rng = np.random.default_rng(seed)
    mask = rng.random((h, w)) < density
    if rng.random() < 0.5:  # objects that leave whole columns empty on either side
        mask[:, : rng.integers(0, w + 1)] = False
        mask[:, rng.integers(0, w + 1) :] = False
    assert fast_mask_to_rle(mask) == mask_to_rle(mask)
