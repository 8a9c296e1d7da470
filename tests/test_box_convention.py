"""One box convention (exclusive ends: x2 = last column + 1) from the simulator's labels to the pasted masks."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from perception.affordancenet.mask_targets import build_mask_target
from perception.affordancenet.robust_resize import box_to_pixel_window, paste_label_mask
from perception.dataset import AffordanceDataset, Sample, write_sample
from perception.train import hflip
from scenes.iit_aff import AFFORDANCE_ID, OBJECT_ID

H, W = 48, 64


def _exclusive_box(mask: np.ndarray) -> np.ndarray:
    rows, cols = np.nonzero(mask)
    return np.array([cols.min(), rows.min(), cols.max() + 1, rows.max() + 1], np.float32)


def _small_part() -> tuple[np.ndarray, np.ndarray]:
    """A 10x10 `contain` part at rows 20-29, columns 30-39, and its exclusive box."""
    aff = np.zeros((H, W), np.uint8)
    aff[20:30, 30:40] = AFFORDANCE_ID["contain"]
    return aff, _exclusive_box(aff > 0)


def test_box_window_of_a_10px_part_is_10px_wide_and_high():
    _, box = _small_part()
    np.testing.assert_array_equal(box, [30, 20, 40, 30])
    assert box_to_pixel_window(box, (H, W)) == (30, 20, 40, 30)


def test_perfect_prediction_of_a_small_part_pastes_back_every_pixel():
    aff, box = _small_part()
    target = build_mask_target(box, box, aff, size=244)
    assert not np.any(target == 255)  # no pixel of the object's own box is ignored by the loss
    pasted = paste_label_mask(target, box, (H, W))
    assert int((pasted == AFFORDANCE_ID["contain"]).sum()) == 100
    np.testing.assert_array_equal(pasted, aff)


def _sample(aff: np.ndarray, box: np.ndarray) -> Sample:
    image = np.zeros((H, W, 3), np.uint8)
    image[aff > 0] = 200
    return Sample("s0", image, box[None], np.array([OBJECT_ID["cup"]]), aff, (aff > 0).astype(np.uint8))


def test_hflip_maps_the_box_onto_the_flipped_mask_and_twice_onto_itself():
    aff, box = _small_part()
    flipped = hflip(_sample(aff, box))
    np.testing.assert_array_equal(flipped.boxes[0], _exclusive_box(flipped.affordance_map > 0))
    np.testing.assert_array_equal(hflip(flipped).boxes[0], box)


def test_label_files_hold_the_last_pixel_and_read_back_exclusive(tmp_path: Path):
    aff, box = _small_part()
    write_sample(tmp_path, "test", _sample(aff, box))
    line = (tmp_path / "test" / "object_labels" / "s0.txt").read_text().split()
    assert [int(v) for v in line[1:]] == [30, 20, 39, 29]
    np.testing.assert_array_equal(AffordanceDataset(tmp_path, "test")[0].boxes[0], box)


def test_aligned_roi_align_is_torchvisions_half_cell_correction_and_off_by_default():
    import torch
    from torchvision.ops import roi_align

    from perception.affordancenet.config import get_config
    from perception.affordancenet.poolers import build_roi_pool

    torch.manual_seed(0)
    feats = {"0": torch.randn(1, 3, 12, 16)}
    boxes = [torch.tensor([[16.0, 8.0, 120.0, 100.0]])]
    plain = build_roi_pool(get_config("lite"))(feats, boxes, [(192, 256)])
    aligned = build_roi_pool(get_config("lite", roi_aligned=True))(feats, boxes, [(192, 256)])
    for out, flag in ((plain, False), (aligned, True)):
        torch.testing.assert_close(out, roi_align(feats["0"], boxes, (7, 7), spatial_scale=1 / 16,
                                                  sampling_ratio=2, aligned=flag))
    assert not torch.allclose(plain, aligned)


def test_the_training_command_line_switches_roialign_half_cell_correction_and_keeps_the_default_otherwise():
    from perception.train import model_config, parse_args

    base = ["--data", "d", "--out", "o"]
    assert model_config(parse_args(base)).roi_aligned is False
    assert model_config(parse_args([*base, "--roi-aligned"])).roi_aligned is True
    assert model_config(parse_args([*base, "--no-roi-aligned"])).roi_aligned is False
    assert model_config(parse_args([*base, "--roi-aligned", "--min-size", "320"])).min_size == 320
