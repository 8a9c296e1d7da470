"""IIT-AFF dataset layout: exact write/read round trips, the real IIT-AFF text forms, and clear errors."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from perception.dataset import AffordanceDataset, DatasetError, Sample, write_meta, write_sample
from scenes.iit_aff import AFFORDANCE_ID, OBJECT_ID


def make_sample(sample_id: str, seed: int, h: int = 36, w: int = 52, with_instances: bool = True) -> Sample:
    rng = np.random.default_rng(seed)
    image = rng.integers(0, 256, size=(h, w, 3), dtype=np.uint8)
    image[0, 0] = (255, 0, 0)  # pure red at the top-left: catches an RGB/BGR swap
    aff = rng.integers(0, 10, size=(h, w)).astype(np.uint8)
    boxes = np.array([[2, 3, 20, 30], [10, 1, 50, 35]], dtype=np.float32)
    labels = np.array([OBJECT_ID["bottle"], OBJECT_ID["bowl"]], dtype=np.int64)
    inst = rng.integers(0, 3, size=(h, w)).astype(np.uint8) if with_instances else None
    return Sample(sample_id, image, boxes, labels, aff, inst)


def assert_same(a: Sample, b: Sample) -> None:
    assert a.sample_id == b.sample_id
    for name in ("image", "boxes", "labels", "affordance_map", "instance_masks"):
        x, y = getattr(a, name), getattr(b, name)
        if x is None or y is None:
            assert x is None and y is None, name
            continue
        assert x.dtype == y.dtype and x.shape == y.shape, name
        np.testing.assert_array_equal(x, y, err_msg=name)


def test_round_trip_is_exact_and_ids_sorted(tmp_path: Path):
    samples = [make_sample("0003", 3), make_sample("0001", 1, with_instances=False), make_sample("0002", 2)]
    for s in samples:
        write_sample(tmp_path, "train", s)
    ds = AffordanceDataset(tmp_path, "train")
    assert len(ds) == 3
    assert ds.ids == ["0001", "0002", "0003"]
    by_id = {s.sample_id: s for s in samples}
    for i in range(len(ds)):
        got = ds[i]
        assert_same(got, by_id[ds.ids[i]])
        assert got.image.dtype == np.uint8 and got.boxes.dtype == np.float32 and got.labels.dtype == np.int64
    assert tuple(ds[0].image[0, 0]) == (255, 0, 0)
    # on disk the RGB PNG is a normal colour image: red where the sample is red
    assert tuple(cv2.imread(str(tmp_path / "train" / "rgb" / "0001.png"))[0, 0]) == (0, 0, 255)  # BGR
    assert (tmp_path / "train" / "object_labels" / "0001.txt").read_text() == "10 2 3 19 29\n1 10 1 49 34\n"  # the last pixel on disk
    assert ds[0].instance_masks is None
    with pytest.raises(IndexError):
        ds[3]


def test_round_trip_no_objects_rounding_and_meta(tmp_path: Path):
    s = make_sample("a", 0, with_instances=False)
    s = Sample("a", s.image, np.zeros((0, 4), np.float32), np.zeros((0,), np.int64), s.affordance_map, None)
    write_sample(tmp_path, "val", s)
    t = make_sample("b", 1, with_instances=False)
    t.boxes = np.array([[2.4, 3.6, 20.5, 29.49], [10, 1, 50, 35]], np.float32)
    write_sample(tmp_path, "val", t)
    write_meta(tmp_path, "val", {"generator": "test", "seed": 7})
    ds = AffordanceDataset(tmp_path, "val")
    assert_same(ds[0], s)
    assert ds[0].boxes.shape == (0, 4) and ds[0].labels.shape == (0,)
    np.testing.assert_array_equal(ds[1].boxes, [[2, 4, 20, 29], [10, 1, 50, 35]])  # integer pixels on disk
    assert ds.meta == {"generator": "test", "seed": 7}
    assert AffordanceDataset(tmp_path, "val").load("b").labels.tolist() == [10, 1]


def test_reads_real_iit_aff_text_form_and_jpg(tmp_path: Path):
    base = tmp_path / "test"
    for sub in ("rgb", "affordances_labels", "object_labels"):
        (base / sub).mkdir(parents=True)
    rng = np.random.default_rng(5)
    rgb = rng.integers(0, 256, size=(12, 16, 3), dtype=np.uint8)
    cv2.imwrite(str(base / "rgb" / "00_00000001.jpg"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    aff = rng.integers(0, 10, size=(12, 16))
    np.savetxt(base / "affordances_labels" / "00_00000001.txt", aff, fmt="%d")
    (base / "object_labels" / "00_00000001.txt").write_text("10 1 2 8 11\n6 3 0 15 9\n\n")
    ds = AffordanceDataset(tmp_path, "test")
    s = ds[0]
    assert s.sample_id == "00_00000001"
    np.testing.assert_array_equal(s.affordance_map, aff.astype(np.uint8))
    assert s.affordance_map.dtype == np.uint8
    np.testing.assert_array_equal(s.boxes, [[1, 2, 9, 12], [3, 0, 16, 10]])  # exclusive ends in memory
    np.testing.assert_array_equal(s.labels, [OBJECT_ID["bottle"], OBJECT_ID["cup"]])
    decoded = cv2.cvtColor(cv2.imread(str(base / "rgb" / "00_00000001.jpg")), cv2.COLOR_BGR2RGB)
    np.testing.assert_array_equal(s.image, decoded)


def test_grey_three_channel_label_png_is_accepted(tmp_path: Path):
    s = make_sample("x", 4, with_instances=False)
    write_sample(tmp_path, "train", s)
    path = tmp_path / "train" / "affordances_labels" / "x.png"
    cv2.imwrite(str(path), np.repeat(s.affordance_map[..., None], 3, axis=2))
    np.testing.assert_array_equal(AffordanceDataset(tmp_path, "train")[0].affordance_map, s.affordance_map)


# ---------------------------------------------------------------------------------------------------------
# errors


def test_dataset_error_is_value_error():
    assert issubclass(DatasetError, ValueError)


def test_missing_root_and_split(tmp_path: Path):
    with pytest.raises(DatasetError, match="does not exist") as e:
        AffordanceDataset(tmp_path / "nope", "train")
    assert str(tmp_path / "nope") in str(e.value)
    write_sample(tmp_path, "train", make_sample("a", 0))
    with pytest.raises(DatasetError, match=r"split folder .*test.* does not exist \(found \['train'\]\)"):
        AffordanceDataset(tmp_path, "test")
    (tmp_path / "val" / "rgb").mkdir(parents=True)
    with pytest.raises(DatasetError, match="affordances_labels"):
        AffordanceDataset(tmp_path, "val")


def test_empty_split_and_missing_label_files(tmp_path: Path):
    for sub in ("rgb", "affordances_labels", "object_labels"):
        (tmp_path / "train" / sub).mkdir(parents=True)
    with pytest.raises(DatasetError, match="no images"):
        AffordanceDataset(tmp_path, "train")
    write_sample(tmp_path, "train", make_sample("a", 0))
    (tmp_path / "train" / "object_labels" / "a.txt").unlink()
    with pytest.raises(DatasetError, match=r"object label file .*a\.txt.* is missing"):
        AffordanceDataset(tmp_path, "train")
    write_sample(tmp_path, "train", make_sample("a", 0))
    (tmp_path / "train" / "affordances_labels" / "a.png").unlink()
    with pytest.raises(DatasetError, match=r"affordance label for .*a\.png is missing"):
        AffordanceDataset(tmp_path, "train")


def test_mismatched_label_size(tmp_path: Path):
    write_sample(tmp_path, "train", make_sample("a", 0))
    path = tmp_path / "train" / "affordances_labels" / "a.png"
    cv2.imwrite(str(path), np.zeros((36, 50), np.uint8))
    ds = AffordanceDataset(tmp_path, "train")
    with pytest.raises(DatasetError, match=r"affordances_labels/a\.png is 36x50 but image .* is 36x52"):
        ds[0]
    write_sample(tmp_path, "train", make_sample("a", 0))
    cv2.imwrite(str(tmp_path / "train" / "instance_masks" / "a.png"), np.zeros((10, 52), np.uint8))
    with pytest.raises(DatasetError, match=r"instance mask .*a\.png is 10x52"):
        AffordanceDataset(tmp_path, "train")[0]


def test_bad_ids_on_disk_name_the_file(tmp_path: Path):
    write_sample(tmp_path, "train", make_sample("a", 0))
    obj = tmp_path / "train" / "object_labels" / "a.txt"
    ds = AffordanceDataset(tmp_path, "train")
    for bad_class in (11, 0):
        obj.write_text(f"10 2 3 20 30\n{bad_class} 1 1 5 5\n")
        with pytest.raises(DatasetError, match=rf"object_labels/a\.txt.*class ids \[{bad_class}\] outside 1\.\.10"):
            ds[0]
    obj.write_text("10 2 3 20\n")
    with pytest.raises(DatasetError, match=r"a\.txt line 1"):
        ds[0]
    obj.write_text("10 2 3 20 30\n1 10 1 50 35\n")
    aff = tmp_path / "train" / "affordances_labels" / "a.png"
    cv2.imwrite(str(aff), np.full((36, 52), 12, np.uint8))
    with pytest.raises(DatasetError, match=r"affordances_labels/a\.png: affordance ids \[12\] outside 0\.\.9"):
        ds[0]
    aff.unlink()
    txt = aff.with_suffix(".txt")
    labels = np.zeros((36, 52), int)
    labels[3, 4] = 10
    np.savetxt(txt, labels, fmt="%d")
    with pytest.raises(DatasetError, match=r"a\.txt: affordance ids \[10\] outside 0\.\.9"):
        AffordanceDataset(tmp_path, "train")[0]
    txt.unlink()
    write_sample(tmp_path, "train", make_sample("a", 0))
    cv2.imwrite(str(tmp_path / "train" / "instance_masks" / "a.png"), np.full((36, 52), 3, np.uint8))
    with pytest.raises(DatasetError, match="instance id 3 but only 2 objects"):
        AffordanceDataset(tmp_path, "train")[0]


def test_write_sample_validates(tmp_path: Path):
    s = make_sample("a", 0)
    bad = Sample("a", s.image, s.boxes, np.array([10, 11]), s.affordance_map, None)
    with pytest.raises(DatasetError, match=r"class ids \[11\] outside 1\.\.10"):
        write_sample(tmp_path, "train", bad)
    bad = Sample("a", s.image, s.boxes, s.labels, np.full((36, 52), AFFORDANCE_ID["w-grasp"] + 1, np.uint8))
    with pytest.raises(DatasetError, match=r"affordance ids \[10\] outside 0\.\.9"):
        write_sample(tmp_path, "train", bad)
    bad = Sample("a", s.image, s.boxes, s.labels, s.affordance_map[:, :-1])
    with pytest.raises(DatasetError, match=r"affordance map is \(36, 51\) but the image is \(36, 52\)"):
        write_sample(tmp_path, "train", bad)
    bad = Sample("a", s.image.astype(np.float32), s.boxes, s.labels, s.affordance_map)
    with pytest.raises(DatasetError, match="uint8"):
        write_sample(tmp_path, "train", bad)
    bad = Sample("a", s.image, s.boxes[:, [2, 1, 0, 3]], s.labels, s.affordance_map)
    with pytest.raises(DatasetError, match="x2 < x1"):
        write_sample(tmp_path, "train", bad)
    bad = Sample("../a", s.image, s.boxes, s.labels, s.affordance_map)
    with pytest.raises(DatasetError, match="sample_id"):
        write_sample(tmp_path, "train", bad)
    assert not (tmp_path / "train").exists()  # nothing was written by the failed calls
