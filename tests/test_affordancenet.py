"""AffordanceNet: shapes, robust resize, targets, training, inference, checkpoints (CPU, well under 2 min)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import torch
from torch import nn

from perception.affordancenet import (
    AffordanceNet,
    AffordancePredictor,
    CheckpointError,
    get_config,
    robust_resize,
    save_checkpoint,
)
from perception.affordancenet.backbone import build_backbone
from perception.affordancenet.config import ORIGINAL_MASK_DECONVS, AffordanceNetConfig, deconv_output_sizes
from perception.affordancenet.heads import AffordanceHead, CroppedConvTranspose2d
from perception.affordance_map import merge_by_priority
from perception.affordancenet.mask_targets import build_mask_targets
from perception.affordancenet.robust_resize import paste_label_mask
from perception.affordancenet.roi_heads import sample_mask_rois
from perception.dataset import Sample
from perception.train import SCHEDULES, hflip, init_weights_from, train
from scenes.iit_aff import AFFORDANCE_ID, NUM_AFFORDANCES, OBJECT_ID

torch.set_num_threads(min(2, torch.get_num_threads()))  # 1 under pytest-xdist (conftest)
IGNORE = 255


def tiny_config(**changes) -> AffordanceNetConfig:
    """``lite`` structure at 128x160 input with a narrow head, for fast tests."""
    base = dict(
        min_size=128, max_size=160, fc_dim=128, mask_conv_channels=16, mask_deconv_channels=16,
        max_mask_rois_per_image=2, rpn_pre_nms_train=600, rpn_post_nms_train=100,
        rpn_pre_nms_test=300, rpn_post_nms_test=50,
    )
    base.update(changes)
    return get_config("lite", **base)


def synthetic_samples(n: int, hw: tuple[int, int] = (128, 160), seed: int = 0) -> list[Sample]:
    """Bottles (blue rectangle: contain top third, grasp below) and bowls (red ellipse: contain) on grey noise."""
    rng = np.random.default_rng(seed)
    H, W = hw
    out = []
    for i in range(n):
        img = rng.integers(90, 140, size=(H, W, 3), dtype=np.uint8)
        aff = np.zeros((H, W), np.uint8)
        inst = np.zeros((H, W), np.uint8)
        w, h = int(rng.integers(22, 34)), int(rng.integers(55, 80))
        x0, y0 = int(rng.integers(4, W // 2 - w)), int(rng.integers(4, H - h - 4))
        img[y0 : y0 + h, x0 : x0 + w] = (30, 60, 220)
        aff[y0 : y0 + h // 3, x0 : x0 + w] = AFFORDANCE_ID["contain"]
        aff[y0 + h // 3 : y0 + h, x0 : x0 + w] = AFFORDANCE_ID["grasp"]
        inst[y0 : y0 + h, x0 : x0 + w] = 1
        a, b = int(rng.integers(18, 28)), int(rng.integers(12, 20))
        cx, cy = int(rng.integers(W // 2 + a + 2, W - a - 2)), int(rng.integers(b + 4, H - b - 4))
        m = np.zeros((H, W), np.uint8)
        cv2.ellipse(m, (cx, cy), (a, b), 0, 0, 360, 1, -1)
        img[m > 0] = (220, 40, 40)
        aff[m > 0] = AFFORDANCE_ID["contain"]
        inst[m > 0] = 2
        ys, xs = np.nonzero(m)
        boxes = [[x0, y0, x0 + w, y0 + h], [xs.min(), ys.min(), xs.max() + 1, ys.max() + 1]]
        out.append(
            Sample(sample_id=f"s{i}", image=img, boxes=np.array(boxes, np.float32),
                   labels=np.array([OBJECT_ID["bottle"], OBJECT_ID["bowl"]], np.int64),
                   affordance_map=aff, instance_masks=inst)
        )
    return out


def deconv_sizes(head: nn.Module, x: torch.Tensor) -> tuple[list[int], torch.Tensor]:
    """Spatial size after each deconvolution of the branch, and its output.

    The deconvolution modules report theirs through hooks; the last one runs fused with the score layer
    (``AffordanceHead.scored_last_deconv``), so its size is the output's.
    """
    sizes: list[int] = []
    hooks = [m.register_forward_hook(lambda _m, _i, o: sizes.append(o.shape[-1]))
             for m in head.modules() if isinstance(m, nn.ConvTranspose2d)]
    classes = torch.ones(len(x), dtype=torch.long)  # bottles, for a class-conditioned head
    with torch.no_grad():
        y = head(x, classes) if head.class_conditioned else head(x)
    for h in hooks:
        h.remove()
    return sizes + [y.shape[-1]], y


# ------------------------------------------------------------------------------------------ structure
def test_lite_affordance_branch_7_30_122_244():
    torch.manual_seed(0)
    model = AffordanceNet(get_config("lite"))
    head = model.roi_heads.affordance_head
    deconvs = [m for m in head.modules() if isinstance(m, nn.ConvTranspose2d)]
    assert [(m.kernel_size[0], m.stride[0], m.padding[0]) for m in deconvs] == [(8, 4, 1), (8, 4, 1), (4, 2, 1)]
    sizes, y = deconv_sizes(head, torch.randn(2, model.backbone.out_channels, 7, 7))
    assert sizes == [30, 122, 244] == deconv_output_sizes(7, ORIGINAL_MASK_DECONVS)
    assert y.shape == (2, NUM_AFFORDANCES, 244, 244)
    # RPN: 15 anchors per location on one map; detection branch: 11 classes, per-class boxes
    assert model.rpn.anchor_generator.num_anchors_per_location() == [15]
    assert model.rpn.head.cls_logits.out_channels == 15 and model.rpn.head.bbox_pred.out_channels == 60
    assert model.roi_heads.box_predictor.cls_score.out_features == 11
    assert model.roi_heads.box_predictor.bbox_pred.out_features == 44
    assert model.roi_heads.box_roi_pool.output_size == (7, 7)


@pytest.mark.parametrize("c_in, c_out, kernel, stride, padding, groups, size",
                         [(6, 5, 8, 4, 1, 1, 7), (6, 5, 8, 4, 1, 1, 30), (6, 4, 4, 2, 1, 1, 12), (6, 6, 8, 4, 2, 3, 7),
                          (4, 4, 8, 4, 0, 1, 5)])
def test_the_cropped_deconvolution_is_the_padded_one(c_in, c_out, kernel, stride, padding, groups, size):
    """The branch's deconvolutions run unpadded and cropped (a fast oneDNN kernel): the same map, size and
    gradients as nn.ConvTranspose2d with the padding, for the original's stages, a grouped one and no padding."""
    torch.manual_seed(0)
    stock = nn.ConvTranspose2d(c_in, c_out, kernel, stride=stride, padding=padding, groups=groups).double()
    cropped = CroppedConvTranspose2d(c_in, c_out, kernel, stride=stride, padding=padding, groups=groups).double()
    cropped.load_state_dict(stock.state_dict())
    x = torch.randn(2, c_in, size, size, dtype=torch.float64, requires_grad=True)
    y, z = stock(x), cropped(x)
    assert z.shape == y.shape == (2, c_out, (size - 1) * stride - 2 * padding + kernel,
                                  (size - 1) * stride - 2 * padding + kernel)
    assert torch.allclose(z, y, atol=1e-12)
    gy = torch.autograd.grad(y.square().sum(), (x, stock.weight))
    gz = torch.autograd.grad(z.square().sum(), (x, cropped.weight))
    assert all(torch.allclose(a, b, atol=1e-10) for a, b in zip(gy, gz))


def test_roi_context_sees_the_whole_roi_and_widened_init_starts_identical(tmp_path):
    torch.manual_seed(0)
    head = AffordanceHead(8, 4, 4, 1, NUM_AFFORDANCES, roi_context=True).eval()
    assert head.body[0].in_channels == 16
    x = torch.randn(1, 8, 7, 7)
    far = x.clone()
    far[..., 6, 6] += 5.0  # a change in the far corner of the RoI
    with torch.no_grad():
        # the top-left output pixel only sees the top-left cells locally; with the RoI mean it sees the change
        assert not torch.allclose(head(x)[0, :, 0, 0], head(far)[0, :, 0, 0])
        plain = AffordanceHead(8, 4, 4, 1, NUM_AFFORDANCES).eval()
        assert torch.allclose(plain(x)[0, :, 0, 0], plain(far)[0, :, 0, 0])
    # fine-tuning a checkpoint without the context: same outputs at the start, new inputs weighted zero
    old = AffordanceNet(tiny_config(mask_roi_context=False, mask_class_conditioning=False)).eval()
    path = save_checkpoint(tmp_path / "old.pt", old)
    new = AffordanceNet(tiny_config(mask_roi_context=True, mask_class_conditioning=False)).eval()
    assert init_weights_from(new, path) == ["roi_heads.affordance_head.body.0.weight (widened)"]
    feats = torch.randn(3, old.backbone.out_channels, 7, 7)
    with torch.no_grad():
        assert torch.allclose(old.roi_heads.affordance_head(feats), new.roi_heads.affordance_head(feats), atol=1e-6)
    with pytest.raises(CheckpointError, match="do not fit"):
        init_weights_from(AffordanceNet(tiny_config(fc_dim=64)), path)


def test_a_warm_start_onto_more_anchor_ratios_keeps_every_old_anchors_outputs_and_seeds_new_ones_from_the_nearest(tmp_path):
    torch.manual_seed(0)
    old = AffordanceNet(tiny_config(anchor_ratios=(0.5, 1.0, 2.0))).eval()
    path = save_checkpoint(tmp_path / "old.pt", old)
    new = AffordanceNet(tiny_config(anchor_ratios=(0.25, 0.5, 1.0, 2.0, 4.0))).eval()
    changed = init_weights_from(new, path)
    assert sorted(changed) == sorted(f"rpn.head.{p}.{w} (anchors remapped)" for p in ("cls_logits", "bbox_pred")
                                     for w in ("weight", "bias"))
    feats = torch.randn(1, old.backbone.out_channels, 6, 8)
    with torch.no_grad():
        (old_obj,), (old_box,) = old.rpn.head([feats])
        (new_obj,), (new_box,) = new.rpn.head([feats])
    n_sizes = len(old.cfg.anchor_sizes)
    assert new_obj.shape[1] == 5 * n_sizes and new_box.shape[1] == 4 * 5 * n_sizes
    # ratio-major anchors: the old ratios 0.5, 1, 2 are the new ratio indices 1, 2, 3; 0.25 starts as 0.5, 4 as 2
    for new_r, old_r in ((0, 0), (1, 0), (2, 1), (3, 2), (4, 2)):
        for s in range(n_sizes):
            a, b = new_r * n_sizes + s, old_r * n_sizes + s
            assert torch.equal(new_obj[:, a], old_obj[:, b])
            assert torch.equal(new_box[:, 4 * a:4 * a + 4], old_box[:, 4 * b:4 * b + 4])
    with pytest.raises(CheckpointError, match="anchor sizes"):
        init_weights_from(AffordanceNet(tiny_config(anchor_sizes=(16, 32, 64, 128, 256))), path)


def test_class_film_conditions_the_branch_and_starts_as_the_identity(tmp_path):
    torch.manual_seed(0)
    head = AffordanceHead(8, 4, 4, 1, NUM_AFFORDANCES, num_classes=11).eval()
    plain = AffordanceHead(8, 4, 4, 1, NUM_AFFORDANCES).eval()
    plain.load_state_dict({k: v for k, v in head.state_dict().items() if not k.startswith("class_film")})
    assert len(head.class_film) == 3  # one per convolution
    x = torch.randn(2, 8, 7, 7)
    hammer, spatula = torch.tensor([7, 7]), torch.tensor([9, 9])
    with torch.no_grad():
        # zero scales and shifts: the identity, whatever the class
        assert torch.allclose(head(x, hammer), plain(x), atol=1e-6)
        for film in head.class_film:
            film.embed.weight.normal_()
        # the same RoI features give different labels for different object classes, equal ones for equal classes
        assert not torch.allclose(head(x, hammer), head(x, spatula), atol=1e-3)
        assert torch.allclose(head(x, torch.tensor([7, 9]))[1], head(x, spatula)[1], atol=1e-6)
    with pytest.raises(ValueError, match="one object id per RoI"):
        head(x)
    # fine-tuning a checkpoint without the FiLM: its parameters are added at zero, same outputs at the start
    old = AffordanceNet(tiny_config(mask_class_conditioning=False)).eval()
    path = save_checkpoint(tmp_path / "old.pt", old)
    new = AffordanceNet(tiny_config(mask_class_conditioning=True)).eval()
    changed = init_weights_from(new, path)
    assert changed == [f"roi_heads.affordance_head.class_film.{i}.embed.weight (added)" for i in range(3)]
    feats = torch.randn(3, old.backbone.out_channels, 7, 7)
    with torch.no_grad():
        assert torch.allclose(old.roi_heads.affordance_head(feats), new.roi_heads.affordance_head(feats, hammer[:1].repeat(3)),
                              atol=1e-6)


@pytest.mark.slow
def test_paper_head_and_backbone():
    cfg = get_config("paper")
    assert (cfg.backbone, cfg.fc_dim, cfg.mask_conv_channels, cfg.mask_convs_per_stage) == ("vgg16", 4096, 512, 2)
    head = AffordanceHead(512, cfg.mask_conv_channels, cfg.mask_deconv_channels, cfg.mask_convs_per_stage, 10,
                          deconv_groups=cfg.mask_deconv_groups)
    convs = [m for m in head.body if isinstance(m, nn.Conv2d) and not isinstance(m, nn.ConvTranspose2d)]
    assert [c.kernel_size[0] for c in convs] == [1, 3, 3, 3, 3, 3]  # as pool5_2_conv .. pool5_2_conv6
    assert all(c.out_channels == 512 for c in convs)
    assert [(m.out_channels, m.groups) for m in head.body if isinstance(m, nn.ConvTranspose2d)] == [(256, 256)] * 3
    sizes, y = deconv_sizes(head, torch.randn(1, 512, 7, 7))
    assert sizes == [30, 122, 244] and y.shape == (1, 10, 244, 244)
    backbone = build_backbone(cfg)
    with torch.no_grad():
        f = backbone(torch.randn(1, 3, 64, 96))
    assert f.shape == (1, 512, 4, 6)  # conv5_3, stride 16
    assert sum(isinstance(m, nn.Conv2d) for m in backbone.modules()) == 13


def test_config_round_trip_and_names():
    cfg = get_config("lite", min_size=384)
    assert AffordanceNetConfig.from_dict(cfg.to_dict()) == cfg
    assert cfg.min_size == 384 and cfg.num_anchors == 15
    assert (cfg.w_rpn_cls, cfg.w_rpn_box, cfg.w_cls, cfg.w_box, cfg.w_aff) == (1, 1, 3, 2, 3)
    with pytest.raises(ValueError, match="unknown AffordanceNet configuration"):
        get_config("huge")


# ------------------------------------------------------------------------------------------ robust resize
def _stripes() -> np.ndarray:
    m = np.zeros((37, 53), np.uint8)
    m[:, 10:25] = 1
    m[:, 25:40] = 5  # 1 next to 5: bilinear on ids would pass through 2, 3, 4
    m[30:, :] = 9
    return m


@pytest.mark.parametrize("size", [(244, 244), (16, 20), (101, 7)])
def test_robust_resize_never_invents_labels(size):
    m = _stripes()
    out = robust_resize(m, size)
    assert out.shape == size and out.dtype == np.uint8
    assert set(np.unique(out)) <= {0, 1, 5, 9}
    naive = np.rint(cv2.resize(m.astype(np.float32), size[::-1], interpolation=cv2.INTER_LINEAR))
    if size == (244, 244):
        assert set(np.unique(out)) == {0, 1, 5, 9}  # upscaling keeps every label
        assert {2, 3, 4} & set(np.unique(naive).astype(int))  # what the robust resize protects against


@pytest.mark.parametrize("alpha", [0.005, 0.2])
def test_robust_resize_alpha_respected(alpha):
    m = _stripes()
    out = robust_resize(m, (244, 244), alpha=alpha, uncertain=IGNORE)
    weights = {l: cv2.resize((m == l).astype(np.float32), (244, 244), interpolation=cv2.INTER_LINEAR)
               for l in (0, 1, 5, 9)}
    best = np.max(np.stack(list(weights.values())), axis=0)
    certain = best >= 1 - alpha
    assert np.array_equal(out == IGNORE, ~certain)
    for l, w in weights.items():
        assert np.all(w[out == l] >= 1 - alpha)
    # uncertain pixels form thin seams only: a larger alpha marks fewer of them
    assert 0 < (~certain).mean() < 0.2


def test_robust_resize_alpha_monotone_and_nearest_fallback():
    m = _stripes()
    n_small = (robust_resize(m, (244, 244), alpha=0.005, uncertain=IGNORE) == IGNORE).sum()
    n_large = (robust_resize(m, (244, 244), alpha=0.3, uncertain=IGNORE) == IGNORE).sum()
    assert n_large < n_small
    nearest = robust_resize(m, (244, 244))
    assert IGNORE not in nearest
    assert np.array_equal(nearest[0, :], robust_resize(m[:1], (1, 244))[0])  # row structure kept


def test_robust_resize_last_row_and_column_and_edges():
    m = np.full((20, 30), 3, np.uint8)
    out = robust_resize(m, (244, 244), uncertain=IGNORE)
    assert np.all(out == 3)  # the original demo left the last row and column at 0
    m2 = np.zeros((20, 30), np.uint8)
    m2[:, 20:] = 2
    m2[15:, :] = 7
    out2 = robust_resize(m2, (61, 83))
    assert np.all(out2[-1, :] == 7) and np.all(out2[:40, -1] == 2) and out2[0, 0] == 0
    assert np.array_equal(robust_resize(m2, m2.shape, uncertain=IGNORE), m2)  # identity size is exact
    assert np.all(robust_resize(np.array([[4]]), (5, 9)) == 4)
    checker = np.array([[1, 2], [3, 4]], np.uint8)
    big = robust_resize(checker, (8, 8))
    assert (big[0, 0], big[0, -1], big[-1, 0], big[-1, -1]) == (1, 2, 3, 4)
    with pytest.raises(ValueError):
        robust_resize(m, (0, 10))


def test_paste_label_mask_fills_whole_box():
    mask = np.full((244, 244), 5, np.uint8)
    mask[:122] = 1
    out = paste_label_mask(mask, np.array([10.2, 20.7, 50.5, 60.1]), (80, 100))
    ys, xs = np.nonzero(out)
    assert (xs.min(), xs.max(), ys.min(), ys.max()) == (10, 50, 20, 60)  # last row and column filled
    assert set(np.unique(out[20:61, 10:51])) == {1, 5} and out[20, 10] == 1 and out[60, 50] == 5
    clipped = paste_label_mask(mask, np.array([-15.0, 70.0, 130.0, 95.0]), (80, 100))
    assert clipped[79, 99] == 5 and clipped[69, 0] == 0 and clipped[70, 0] == 1


# ------------------------------------------------------------------------------------------ targets, merge
def test_mask_targets_instance_restriction_and_ignore_outside_gt():
    H, W = 60, 80
    aff = np.zeros((H, W), np.uint8)
    inst = np.zeros((H, W), np.uint8)
    aff[10:50, 10:40] = 5
    inst[10:50, 10:40] = 1  # object 0: grasp
    aff[20:40, 30:60] = 1
    inst[20:40, 30:60] = 2  # object 1 (contain) in front of object 0's right part
    gt = np.array([[10, 10, 40, 50], [30, 20, 60, 40]], np.float32)
    roi = np.array([[0, 10, 40, 50]], np.float32)  # 10 px wider than gt 0 on the left
    t_inst = build_mask_targets(roi, gt, np.array([0]), aff, inst)[0]
    t_full = build_mask_targets(roi, gt, np.array([0]), aff, None)[0]
    assert t_inst.shape == (244, 244)
    assert np.all(t_inst[:, :55] == IGNORE)  # left quarter of the RoI lies outside gt box 0
    assert t_inst[122, 150] == 5
    # gt 0 window x 10..40, object 1 covers x 30..40, y 20..40 of it (RoI columns 183..244, rows 61..183)
    assert t_inst[122, 230] == 0 and t_full[122, 230] == 1
    assert set(np.unique(t_inst)) <= {0, 5, IGNORE} and set(np.unique(t_full)) <= {0, 1, 5, IGNORE}


def test_per_object_mask_roi_sampling_covers_every_object_first():
    # 12 positives of a bowl (object 0), 2 of a knife (object 1), 1 of a hammer (object 2)
    matched = torch.tensor([0] * 12 + [1] * 2 + [2])
    for seed in range(20):
        torch.manual_seed(seed)
        picked = sample_mask_rois(matched, 4, "per_object")
        assert picked.numel() == 4 and picked.unique().numel() == 4
        objects = matched[picked].tolist()
        assert set(objects) == {0, 1, 2}  # every object once, the 4th is a second RoI of bowl or knife
    # uniform drawing misses the hammer's single RoI most of the time: 1 - C(14,4)/C(15,4) = 27% hit rate
    torch.manual_seed(0)
    hits = sum(2 in matched[sample_mask_rois(matched, 4, "random")].tolist() for _ in range(400))
    assert 60 < hits < 160
    assert sample_mask_rois(matched, 0, "per_object").numel() == 15  # no cap: all positives
    assert sample_mask_rois(matched[:3], 4, "per_object").numel() == 3
    with pytest.raises(ValueError, match="mask_roi_sampling"):
        sample_mask_rois(matched, 4, "balanced")


def test_merge_by_priority_contain_loses_overlaps():
    H, W = 10, 10
    bowl = np.zeros((H, W), np.uint8)
    bowl[2:8, 2:8] = AFFORDANCE_ID["contain"]
    bottle = np.zeros((H, W), np.uint8)
    bottle[0:5, 4:6] = AFFORDANCE_ID["grasp"]
    for order in ([bowl, bottle], [bottle, bowl]):
        merged = merge_by_priority(np.stack(order), (H, W))
        assert merged[3, 4] == AFFORDANCE_ID["grasp"]  # overlap: grasp beats contain
        assert merged[6, 6] == AFFORDANCE_ID["contain"] and merged[0, 4] == AFFORDANCE_ID["grasp"]
        assert merged[9, 9] == 0
    assert merge_by_priority(np.zeros((0, H, W), np.uint8), (H, W)).shape == (H, W)
    unknown = bowl.copy()
    unknown[0, 0] = 77  # an id the priority does not rank: named, not merged as if it were background
    with pytest.raises(ValueError, match=r"\[77\] are missing from the merge priority"):
        merge_by_priority(np.stack([unknown, bottle]), (H, W))
    with pytest.raises(ValueError, match="uint8"):
        merge_by_priority(np.stack([bowl, bottle]).astype(np.int64), (H, W))


def test_hflip_keeps_boxes_on_their_pixels():
    s = synthetic_samples(1)[0]
    f = hflip(s)
    W = s.image.shape[1]
    assert np.array_equal(f.affordance_map[:, ::-1], s.affordance_map)
    for i, box in enumerate(f.boxes):
        ys, xs = np.nonzero(f.instance_masks == i + 1)
        assert np.allclose(box, [xs.min(), ys.min(), xs.max() + 1, ys.max() + 1])
    assert np.allclose(f.boxes[:, [0, 2]], W - s.boxes[:, [2, 0]])


# ------------------------------------------------------------------------------------------ training
@pytest.mark.slow
def test_loss_falls_and_training_artifacts(tmp_path):
    torch.manual_seed(0)
    model = AffordanceNet(tiny_config())
    data = synthetic_samples(8)
    hist = train(model, data, 24, tmp_path / "run", schedule=SCHEDULES["lite"].replace(warmup=5), batch_size=2,
                 seed=0, log_every=4, ckpt_every=12, progress=False)
    loss = np.array([h["loss"] for h in hist])
    assert len(loss) == 24 and np.all(np.isfinite(loss))
    first, last = loss[:4].mean(), loss[-4:].mean()
    assert last < 0.7 * first, (first, last)
    aff = np.array([h["loss_aff"] for h in hist])
    assert aff[-4:].mean() < 0.7 * aff[:4].mean()  # the affordance branch learns, not only the detector
    run = tmp_path / "run"
    rows = [json.loads(l) for l in (run / "losses.jsonl").read_text().splitlines()]
    assert [r["iter"] for r in rows] == [4, 8, 12, 16, 20, 24]
    assert rows[-1]["loss"] == pytest.approx(hist[-1]["loss"])
    assert (run / "losses.png").stat().st_size > 1000
    payload = torch.load(run / "checkpoint.pt", weights_only=True)
    assert payload["training_state"]["iteration"] == 24
    # resume continues from iteration 24 and appends to the log
    hist2 = train(model, data, 26, run, schedule=SCHEDULES["lite"].replace(warmup=5), seed=0, log_every=1, progress=False, resume=True)
    assert len(hist2) == 2 and hist2[-1]["iter"] == 26
    assert json.loads((run / "losses.jsonl").read_text().splitlines()[-1])["iter"] == 26


# ------------------------------------------------------------------------------------------ inference
@pytest.mark.slow
def test_inference_top1_fallback_and_full_resolution_masks():
    torch.manual_seed(0)
    model = AffordanceNet(tiny_config()).eval()
    rgb = synthetic_samples(1, hw=(120, 170))[0].image
    pred = AffordancePredictor(model)(rgb)
    # random weights: every score ~ 1/11 < 0.9, so exactly the single best detection survives
    assert len(pred.detections) == 1
    d = pred.detections[0]
    assert 0.0 < d.score < 0.9 and 1 <= d.object_class <= 10
    assert d.box_xyxy.dtype == np.float32 and d.box_xyxy.shape == (4,)
    assert d.affordance_mask.shape == (120, 170) and d.affordance_mask.dtype == np.uint8
    x0, y0 = int(np.floor(d.box_xyxy[0])), int(np.floor(d.box_xyxy[1]))
    x1, y1 = int(np.ceil(d.box_xyxy[2])), int(np.ceil(d.box_xyxy[3]))
    outside = d.affordance_mask.copy()
    outside[y0:y1, x0:x1] = 0
    assert not outside.any()
    assert pred.affordance_map.shape == (120, 170)
    assert np.array_equal(pred.affordance_map, d.affordance_mask)  # one object: the merge is its mask
    many = AffordancePredictor(AffordanceNet(tiny_config(keep_score=0.0)).eval())
    many.model.load_state_dict(model.state_dict())
    assert len(many(rgb).detections) > 1  # without the 0.9 threshold every NMS survivor is kept
    with pytest.raises(ValueError, match="uint8 RGB"):
        AffordancePredictor(model)(rgb.astype(np.float32))


@pytest.mark.slow
def test_channels_last_inference_matches_contiguous():
    torch.manual_seed(3)
    state = AffordanceNet(tiny_config(keep_score=0.0)).state_dict()
    rgb = synthetic_samples(1, hw=(128, 160), seed=4)[0].image
    preds = []
    for channels_last in (False, True):
        model = AffordanceNet(tiny_config(keep_score=0.0))
        model.load_state_dict(state)
        predictor = AffordancePredictor(model, channels_last=channels_last, precision="fp32")
        conv = next(w for w in predictor.model.parameters() if w.dim() == 4 and w.shape[-1] > 1)
        assert conv.is_contiguous(memory_format=torch.channels_last) == channels_last
        preds.append(predictor(rgb))
    a, b = preds
    assert len(a.detections) == len(b.detections) > 1
    for da, db in zip(a.detections, b.detections):
        assert da.object_class == db.object_class and da.score == pytest.approx(db.score, abs=1e-4)
        assert np.allclose(da.box_xyxy, db.box_xyxy, atol=1e-2)
    # float sums run in another order: a pixel whose two best labels tie to 1e-6 may flip, nothing more
    assert (a.affordance_map == b.affordance_map).mean() > 0.999


# ------------------------------------------------------------------------------------------ checkpoints
def test_checkpoint_round_trip_identical_outputs(tmp_path):
    torch.manual_seed(1)
    model = AffordanceNet(tiny_config()).eval()
    path = save_checkpoint(tmp_path / "m.pt", model, metadata={"note": "test"})
    payload = torch.load(path, weights_only=True)
    assert payload["config"]["fc_dim"] == 128 and payload["metadata"] == {"note": "test"}
    rgb = synthetic_samples(1)[0].image
    a = AffordancePredictor(model)(rgb)
    b = AffordancePredictor.from_checkpoint(path)(rgb)
    assert len(a.detections) == len(b.detections) >= 1
    for da, db in zip(a.detections, b.detections):
        assert da.object_class == db.object_class and da.score == db.score
        assert np.array_equal(da.box_xyxy, db.box_xyxy)
        assert np.array_equal(da.affordance_mask, db.affordance_mask)
    assert np.array_equal(a.affordance_map, b.affordance_map)


def test_checkpoint_errors_name_file_and_fix(tmp_path):
    missing = tmp_path / "nope.pt"
    with pytest.raises(CheckpointError, match="nope.pt.*file not found.*perception.train"):
        AffordancePredictor.from_checkpoint(missing)
    model = AffordanceNet(tiny_config())
    path = save_checkpoint(tmp_path / "tiny.pt", model)
    payload = torch.load(path, weights_only=True)
    payload["config"]["fc_dim"] = 256  # config no longer matches the weights
    torch.save(payload, tmp_path / "bad.pt")
    with pytest.raises(CheckpointError, match=r"bad\.pt: weights do not match config 'lite'.*perception\.train") as e:
        AffordancePredictor.from_checkpoint(tmp_path / "bad.pt")
    assert e.value.path == tmp_path / "bad.pt"
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="junk.pt: cannot be read safely"):
        AffordancePredictor.from_checkpoint(tmp_path / "junk.pt")


def test_exported_half_precision_weights_match_the_source(tmp_path):
    import torch

    from perception.affordancenet.checkpoint import export_weights, load_checkpoint, save_checkpoint
    from perception.affordancenet.config import get_config
    from perception.affordancenet.model import AffordanceNet

    torch.manual_seed(0)
    model = AffordanceNet(get_config("lite", min_size=160, max_size=224)).eval()
    src = save_checkpoint(tmp_path / "full.pt", model, training_state={"iteration": 3})
    dst = export_weights(src, tmp_path / "ship.pt", metadata={"note": "test"})
    assert dst.stat().st_size < 0.6 * src.stat().st_size
    shipped, meta = load_checkpoint(dst)
    assert meta["note"] == "test"
    assert "training_state" not in torch.load(dst, weights_only=True)
    full = {k: v for k, v in model.state_dict().items() if v.is_floating_point()}
    for k, v in shipped.state_dict().items():
        if k in full:
            assert torch.allclose(v, full[k], rtol=1e-3, atol=1e-4), k
    assert all(v.dtype == torch.float32 for v in shipped.state_dict().values() if v.is_floating_point())


def test_inference_overrides_change_only_inference_fields(tmp_path):
    import torch

    from perception.affordancenet.checkpoint import export_weights, load_checkpoint, save_checkpoint

    torch.manual_seed(0)
    src = save_checkpoint(tmp_path / "full.pt", AffordanceNet(tiny_config()).eval())
    model, _ = load_checkpoint(src, inference_overrides={"rpn_post_nms_test": 7})
    assert model.cfg.rpn_post_nms_test == 7 and model.rpn.post_nms_top_n() == 7
    with torch.no_grad():  # the RPN hands at most 7 proposals to the box head
        image_list, _ = model.transform([torch.rand(3, 128, 160)])
        feats = {"0": model.backbone(image_list.tensors)}
        proposals, _ = model.rpn(image_list, feats)
    assert len(proposals[0]) <= 7
    shipped, _ = load_checkpoint(export_weights(src, tmp_path / "ship.pt", inference_overrides={"rpn_post_nms_test": 9}))
    assert shipped.cfg.rpn_post_nms_test == 9
    with pytest.raises(ValueError, match=r"\['fc_dim'\] change the trained network"):
        load_checkpoint(src, inference_overrides={"fc_dim": 64})
    with pytest.raises(ValueError, match="mask_conv_channels"):
        export_weights(src, tmp_path / "x.pt", inference_overrides={"mask_conv_channels": 8})


def test_ensure_classes_keeps_the_best_detection_of_a_required_class_below_the_threshold():
    import torch

    from perception.affordancenet.config import get_config
    from perception.affordancenet.model import AffordanceNet

    heads = AffordanceNet(get_config("lite")).eval().roi_heads
    proposals = [torch.tensor([[10.0, 10.0, 60.0, 80.0], [100.0, 100.0, 200.0, 180.0]])]
    logits = torch.full((2, 11), -10.0)
    logits[0, 10] = 10.0  # a confident bottle
    logits[1, 3], logits[1, 0] = 1.0, 0.6  # a pan at ~0.6 (background ~0.4)
    regression = torch.zeros(2, 11 * 4)
    boxes, scores, labels = heads.select_detections(logits, regression, proposals, [(240, 320)])
    assert labels[0].tolist() == [10]  # the paper's rule: only scores >= 0.9
    boxes, scores, labels = heads.select_detections(logits, regression, proposals, [(240, 320)],
                                                    ensure_classes=(10, 3))
    assert labels[0].tolist() == [10, 3]
    assert 0.5 < float(scores[0][1]) < 0.9
    assert torch.allclose(boxes[0][1], proposals[0][1], atol=1e-3)
