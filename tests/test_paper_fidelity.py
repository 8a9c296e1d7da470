"""AffordanceNet against the paper and the original code, with the reference values computed independently here:
the affordance loss on hand-made targets, the robust resize against the original's formula, pasting, the box
loss's smooth-L1, RoIAlign's max over a bin's samples, the built paper model and the training schedules."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from torch import nn
from torchvision.models.detection.roi_heads import fastrcnn_loss as torchvision_fastrcnn_loss
from torchvision.ops import MultiScaleRoIAlign

from perception.affordancenet import AffordanceNet, get_config, robust_resize
from perception.affordancenet.inference import paste_affordance_masks
from perception.affordancenet.poolers import FixedScaleRoIAlign, MaxSampleRoIAlign, build_roi_pool
from perception.affordancenet.roi_heads import AffordanceRoIHeads, fastrcnn_loss
from perception.train import SCHEDULES, parse_args, resolve_schedule, to_model_inputs
from perception.dataset import Sample
from scenes.iit_aff import AFFORDANCE_ID, OBJECT_ID

torch.set_num_threads(min(2, torch.get_num_threads()))  # 1 under pytest-xdist (conftest)
IGNORE = 255


# ------------------------------------------------------------------------------------------ references
def bilinear_resize(image: np.ndarray, out_hw: tuple[int, int]) -> np.ndarray:
    """Bilinear resize with half-pixel centres and edge clamping (OpenCV's INTER_LINEAR convention), written
    out in numpy: output pixel i samples the input at (i + 0.5) * in / out - 0.5."""
    image = np.asarray(image, dtype=np.float64)

    def axis(n_in: int, n_out: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        src = np.clip((np.arange(n_out) + 0.5) * n_in / n_out - 0.5, 0.0, n_in - 1)
        lo = np.floor(src).astype(int)
        hi = np.minimum(lo + 1, n_in - 1)
        return lo, hi, src - lo

    y0, y1, wy = axis(image.shape[0], out_hw[0])
    x0, x1, wx = axis(image.shape[1], out_hw[1])
    top = image[y0][:, x0] * (1 - wx) + image[y0][:, x1] * wx
    bottom = image[y1][:, x0] * (1 - wx) + image[y1][:, x1] * wx
    return top * (1 - wy)[:, None] + bottom * wy[:, None]


def original_two_label_resize(label_map: np.ndarray, out_hw: tuple[int, int],
                              alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """The original's ``reset_mask_ids`` + bilinear resize + ``convert_mask_to_original_ids_manual`` for a map
    of two labels: ids reset to 0 and 1, the id map resized as a float image, a pixel keeps a label where the
    resized value lies within ``alpha`` of its reset id, else IGNORE. Also returns how far each pixel's value is
    from the decision (for float ties)."""
    ids = np.unique(label_map)
    assert len(ids) == 2
    value = bilinear_resize((label_map == ids[1]).astype(np.float64), out_hw)
    out = np.full(out_hw, IGNORE, np.uint8)
    out[np.abs(value - 0) < alpha] = ids[0]
    out[np.abs(value - 1) < alpha] = ids[1]
    margin = np.minimum(np.abs(np.abs(value) - alpha), np.abs(np.abs(value - 1) - alpha))
    return out, margin


def smooth_l1_sigma(x: torch.Tensor, sigma: float) -> torch.Tensor:
    """py-faster-rcnn's SmoothL1Loss: 0.5 (sigma x)^2 where |x| < 1 / sigma^2, else |x| - 0.5 / sigma^2."""
    s2 = sigma * sigma
    return torch.where(x.abs() < 1.0 / s2, 0.5 * s2 * x * x, x.abs() - 0.5 / s2)


# ------------------------------------------------------------------------------------------ the affordance loss
def _roi_heads(**changes) -> AffordanceRoIHeads:
    cfg = get_config("lite", fc_dim=64, mask_conv_channels=8, mask_deconv_channels=8, **changes)
    torch.manual_seed(0)
    heads = AffordanceRoIHeads(cfg, in_channels=8)
    for m in heads.affordance_head.modules():  # logits far from uniform, so a wrong target changes the loss
        if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d)):
            nn.init.normal_(m.weight, std=0.3)
    return heads


def _scene(size: int = 512):
    """Object 0 (grasp handle under a contain top) in gt box 0; object 1's pixels (pound) inside that box."""
    aff = np.zeros((size, size), np.uint8)
    inst = np.zeros((size, size), np.uint8)
    aff[100:344, 140:344] = AFFORDANCE_ID["contain"]
    aff[200:344, 140:344] = AFFORDANCE_ID["grasp"]
    inst[100:344, 140:344] = 1
    aff[300:344, 300:344] = AFFORDANCE_ID["pound"]  # another object in front of object 0's corner
    inst[300:344, 300:344] = 2
    gt = torch.tensor([[140.0, 100.0, 344.0, 344.0], [300.0, 300.0, 344.0, 344.0]])
    return aff, inst, gt


def _loss_and_logits(heads: AffordanceRoIHeads, roi: list[float], with_instances: bool = True):
    aff, inst, gt = _scene()
    torch.manual_seed(1)
    features = {"0": torch.randn(1, 8, 32, 32)}
    proposal = torch.tensor([roi])
    labels = torch.tensor([OBJECT_ID["bottle"]])
    target = {"boxes": gt, "labels": torch.tensor([OBJECT_ID["bottle"], OBJECT_ID["hammer"]]),
              "affordance_map": torch.from_numpy(aff)}
    if with_instances:
        target["instance_masks"] = torch.from_numpy(inst)
    loss = heads.affordance_loss(features, [proposal], [torch.tensor([0])], [labels], [(512, 512)], [(512, 512)],
                                 [target]).detach()
    with torch.no_grad():
        logits = heads.affordance_head(heads.mask_roi_pool(features, [proposal], [(512, 512)]), labels)
    return loss, logits[0], aff, inst


def _expected_loss(logits: torch.Tensor, target: np.ndarray) -> float:
    log_p = torch.log_softmax(logits.double(), dim=0).numpy()
    keep = target != IGNORE
    rows, cols = np.nonzero(keep)
    return float(-log_p[target[keep], rows, cols].mean())


@pytest.mark.parametrize("outside_gt_ignored", [True, False])
def test_affordance_loss_on_a_hand_made_target(outside_gt_ignored):
    # the RoI's window is 244 x 244 pixels, the target's size: no resizing, the target is the window itself
    heads = _roi_heads(mask_outside_gt_ignored=outside_gt_ignored)
    loss, logits, aff, inst = _loss_and_logits(heads, [100.0, 100.0, 344.0, 344.0])
    window = aff[100:344, 100:344].copy()
    window[inst[100:344, 100:344] != 1] = 0  # other objects' pixels are background for object 0
    window[:, :40] = IGNORE if outside_gt_ignored else 0  # the RoI's 40 columns left of gt box 0
    assert float(loss) == pytest.approx(_expected_loss(logits, window), rel=1e-5)
    # the same loss without instance masks sees object 1's pound pixels as object 0's
    loss_full, _, _, _ = _loss_and_logits(heads, [100.0, 100.0, 344.0, 344.0], with_instances=False)
    full = aff[100:344, 100:344].copy()
    full[:, :40] = IGNORE if outside_gt_ignored else 0
    assert float(loss_full) == pytest.approx(_expected_loss(logits, full), rel=1e-5)
    assert abs(float(loss_full) - float(loss)) > 1e-3


def test_affordance_loss_of_a_window_below_the_minimum_is_zero():
    heads = _roi_heads()
    loss, _, _, _ = _loss_and_logits(heads, [200.0, 200.0, 203.0, 260.0])  # 3 px wide: MIN_WINDOW is 4
    assert float(loss) == 0.0
    loss4, _, _, _ = _loss_and_logits(heads, [200.0, 200.0, 204.0, 260.0])
    assert float(loss4) > 0.0


# ------------------------------------------------------------------------------------------ robust resize
@pytest.mark.parametrize("out_hw", [(244, 244), (61, 83), (500, 37)])
@pytest.mark.parametrize("alpha", [0.005, 0.1])
def test_robust_resize_matches_the_original_formula_for_two_labels(out_hw, alpha):
    rng = np.random.default_rng(3)
    label_map = np.full((37, 53), 4, np.uint8)
    for _ in range(6):  # rectangles of id 9 (ids reset to 0 and 1 as the original does)
        y, x = rng.integers(0, 30), rng.integers(0, 45)
        label_map[y : y + rng.integers(2, 9), x : x + rng.integers(2, 9)] = 9
    ours = robust_resize(label_map, out_hw, alpha=alpha, uncertain=IGNORE)
    theirs, margin = original_two_label_resize(label_map, out_hw, alpha)
    differ = ours != theirs
    assert np.all(margin[differ] < 1e-5), f"{differ.sum()} pixels differ away from a float tie"
    assert (theirs == IGNORE).any() and (theirs == 9).any()


# ------------------------------------------------------------------------------------------ pasting
def test_paste_modes_background_thins_the_parts_nearest_fills_them():
    mask = np.full((244, 244), AFFORDANCE_ID["grasp"], np.uint8)
    mask[:, :121] = AFFORDANCE_ID["contain"]  # the seam falls between output pixels' samples
    box = np.array([[20.0, 10.0, 120.0, 70.0]])  # 100 x 60 pixels: ambiguous pixels along the seam
    nearest = paste_affordance_masks(mask[None], box, (80, 140), uncertain="nearest")[0]
    background = paste_affordance_masks(mask[None], box, (80, 140), uncertain="background")[0]
    inside = np.zeros((80, 140), bool)
    inside[10:70, 20:120] = True
    assert np.all(nearest[inside] > 0) and np.all(nearest[~inside] == 0)
    weight = bilinear_resize((mask == AFFORDANCE_ID["grasp"]).astype(float), (60, 100))
    certain = (weight >= 1 - 0.005) | (weight <= 0.005)
    assert 0 < (~certain).sum() < 0.1 * certain.size
    assert np.array_equal(background[10:70, 20:120] == 0, ~certain)
    assert np.array_equal(background[10:70, 20:120][certain], nearest[10:70, 20:120][certain])
    assert get_config("paper").paste_uncertain == "background" and get_config("lite").paste_uncertain == "nearest"
    with pytest.raises(ValueError, match="uncertain must be"):
        paste_affordance_masks(mask[None], box, (80, 140), uncertain="ignore")


# ------------------------------------------------------------------------------------------ box loss
def _box_inputs(n_per_image=(6, 5), k=11):
    g = torch.Generator().manual_seed(5)
    n = sum(n_per_image)
    logits = torch.randn(n, k, generator=g)
    regression = 2.0 * torch.randn(n, 4 * k, generator=g)  # deltas on both sides of both transitions
    labels = [torch.tensor([3, 0, 7, 0, 1, 10]), torch.tensor([0, 0, 2, 5, 0])]
    targets = [torch.randn(m, 4, generator=g) for m in n_per_image]
    return logits, regression, labels, targets


def test_box_loss_is_torchvisions_at_one_ninth_and_the_originals_at_sigma_one():
    logits, regression, labels, targets = _box_inputs()
    cls_ours, box_ours = fastrcnn_loss(logits, regression, labels, targets, beta=1.0 / 9.0)
    cls_tv, box_tv = torchvision_fastrcnn_loss(logits, regression, labels, targets)
    assert torch.allclose(cls_ours, cls_tv) and torch.allclose(box_ours, box_tv)
    _, box_sigma1 = fastrcnn_loss(logits, regression, labels, targets, beta=1.0)
    lab, tgt = torch.cat(labels), torch.cat(targets)
    pos = torch.nonzero(lab > 0).flatten()
    deltas = torch.stack([regression[i, 4 * lab[i] : 4 * lab[i] + 4] for i in pos])
    expected = smooth_l1_sigma(deltas - tgt[pos], sigma=1.0).sum() / lab.numel()
    assert float(box_sigma1) == pytest.approx(float(expected), rel=1e-6)
    assert abs(float(box_sigma1) - float(box_tv)) > 0.1
    assert get_config("paper").box_loss_beta == 1.0 and get_config("lite").box_loss_beta == pytest.approx(1 / 9)


def test_the_detection_branch_trains_with_the_configured_transition():
    image = np.full((128, 160, 3), 120, np.uint8)
    image[30:90, 40:70] = (30, 60, 220)
    aff = np.zeros((128, 160), np.uint8)
    aff[30:90, 40:70] = AFFORDANCE_ID["grasp"]
    sample = Sample(sample_id="s", image=image, boxes=np.array([[40, 30, 70, 90]], np.float32),
                    labels=np.array([OBJECT_ID["bottle"]]), affordance_map=aff, instance_masks=None)
    losses = {}
    for beta in (1.0 / 9.0, 1.0):
        torch.manual_seed(0)
        model = AffordanceNet(get_config("lite", min_size=128, max_size=160, fc_dim=64, mask_conv_channels=8,
                                         mask_deconv_channels=8, box_loss_beta=beta))
        model.train()
        image_t, target = to_model_inputs(sample)
        torch.manual_seed(1)
        losses[beta] = {k: float(v.detach()) for k, v in model([image_t], [target]).items()}
    assert losses[1.0]["loss_cls"] == pytest.approx(losses[1 / 9]["loss_cls"], rel=1e-6)
    assert losses[1.0]["loss_box"] != pytest.approx(losses[1 / 9]["loss_box"], rel=1e-3)


# ------------------------------------------------------------------------------------------ RoIAlign
def _bilinear_sample(fmap: np.ndarray, y: float, x: float) -> np.ndarray:
    """Caffe2 / torchvision RoIAlign's bilinear sample of a (C, H, W) map at a point inside it."""
    y0, x0 = int(math.floor(y)), int(math.floor(x))
    ly, lx = y - y0, x - x0
    return ((1 - ly) * (1 - lx) * fmap[:, y0, x0] + (1 - ly) * lx * fmap[:, y0, x0 + 1]
            + ly * (1 - lx) * fmap[:, y0 + 1, x0] + ly * lx * fmap[:, y0 + 1, x0 + 1])


def test_max_roi_align_takes_the_max_of_each_bins_four_samples():
    torch.manual_seed(2)
    fmap = torch.randn(1, 3, 20, 24)
    box = [37.0, 52.0, 251.0, 199.0]  # image pixels; stride 16, well inside the map
    image_shapes = [(320, 384)]
    ours = MaxSampleRoIAlign("0", 7, 2, 1 / 16)({"0": fmap}, [torch.tensor([box])], image_shapes)[0].numpy()
    average = FixedScaleRoIAlign("0", 7, 2, 1 / 16)({"0": fmap}, [torch.tensor([box])], image_shapes)[0].numpy()
    torchvision_average = MultiScaleRoIAlign(["0"], 7, 2)({"0": fmap}, [torch.tensor([box])], image_shapes)[0]
    assert torch.equal(torch.from_numpy(average), torchvision_average)  # the same pooling at a well-shaped image
    f = fmap[0].numpy().astype(np.float64)
    x1, y1, x2, y2 = (v / 16 for v in box)
    bw, bh = (x2 - x1) / 7, (y2 - y1) / 7
    for i in range(7):
        for j in range(7):
            samples = np.stack([_bilinear_sample(f, y1 + bh * (i + (a + 0.5) / 2), x1 + bw * (j + (b + 0.5) / 2))
                                for a in range(2) for b in range(2)])
            assert np.allclose(samples.mean(0), average[:, i, j], atol=1e-5)  # the same four points
            assert np.allclose(samples.max(0), ours[:, i, j], atol=1e-5)
    assert isinstance(build_roi_pool(get_config("paper")), MaxSampleRoIAlign)
    assert isinstance(build_roi_pool(get_config("lite")), FixedScaleRoIAlign)


# ------------------------------------------------------------------------------------------ the built paper model
def _affordance_branch_parameters(c_in: int, conv: int, deconv: int, groups: int, classes: int) -> int:
    """The original prototxt's branch: 1x1 + 3x3 conv(conv) then deconv(8/4), 2 x 3x3 conv then deconv(8/4),
    2 x 3x3 conv then deconv(4/2), 1x1 score; the deconvolutions grouped ``groups``."""
    convs = (c_in * conv + conv) + (9 * conv * conv + conv)  # stage 1
    convs += 2 * ((9 * deconv * conv + conv) + (9 * conv * conv + conv))  # stages 2 and 3
    deconvs = sum(conv * (deconv // groups) * k * k + deconv for k in (8, 8, 4))
    return convs + deconvs + deconv * classes + classes


@pytest.mark.slow
def test_built_paper_model_has_the_originals_grouped_deconvolutions():
    model = AffordanceNet(get_config("paper"))
    head = model.roi_heads.affordance_head
    deconvs = [m for m in head.modules() if isinstance(m, nn.ConvTranspose2d)]
    assert [(d.in_channels, d.out_channels, d.groups, d.kernel_size[0]) for d in deconvs] == [
        (512, 256, 256, 8), (512, 256, 256, 8), (512, 256, 256, 4)]
    assert sum(p.numel() for p in head.parameters()) == _affordance_branch_parameters(512, 512, 256, 256, 10)
    # Caffe's bilinear filler: every weight is the kernel, so an output channel starts as the sum of its two
    # upsampled inputs; a constant input of 1 comes out as 2 away from the border
    first = deconvs[0]
    with torch.no_grad():
        y = first(torch.ones(1, 512, 7, 7))
    assert torch.allclose(y[0, :, 8:20, 8:20], torch.full((256, 12, 12), 2.0), atol=1e-5)
    assert isinstance(model.roi_heads.box_roi_pool, MaxSampleRoIAlign)
    # the lite branch is dense and starts as the average of its inputs
    lite = AffordanceNet(get_config("lite")).roi_heads.affordance_head
    lite_deconvs = [m for m in lite.modules() if isinstance(m, nn.ConvTranspose2d)]
    assert all(m.groups == 1 for m in lite_deconvs)
    with torch.no_grad():
        y = lite_deconvs[0](torch.ones(1, lite_deconvs[0].in_channels, 7, 7))
    assert torch.allclose(y[0, :, 8:20, 8:20], torch.ones(lite_deconvs[0].out_channels, 12, 12), atol=1e-5)


def test_grouped_last_deconvolution_fuses_with_the_score_layer():
    from perception.affordancenet.heads import AffordanceHead

    torch.manual_seed(4)
    head = AffordanceHead(16, 8, 8, 1, 10, deconv_groups=4)
    for m in head.modules():
        if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d)):
            nn.init.normal_(m.weight, std=0.2)
            nn.init.normal_(m.bias, std=0.2)
    x = torch.randn(2, 16, 7, 7)
    with torch.no_grad():
        assert torch.allclose(head(x), head.score(head.body(x)), atol=1e-5)
    with pytest.raises(ValueError, match="deconv_groups 3 must divide"):
        AffordanceHead(16, 8, 8, 1, 10, deconv_groups=3)


# ------------------------------------------------------------------------------------------ schedules
def test_paper_config_trains_on_the_paper_schedule_and_warns_when_overridden(capsys):
    paper = resolve_schedule(parse_args(["--data", "d", "--out", "o", "--config", "paper"]))
    assert (paper.lr, paper.momentum, paper.weight_decay, paper.warmup, paper.lr_steps, paper.clip_grad,
            paper.color_jitter) == (0.001, 0.9, 5e-4, 0, (0.75,), 0.0, False)
    assert capsys.readouterr().err == ""
    lite = resolve_schedule(parse_args(["--data", "d", "--out", "o"]))
    assert lite == SCHEDULES["lite"]
    assert (lite.lr, lite.warmup, lite.clip_grad, lite.color_jitter) == (0.01, 200, 10.0, True)
    assert capsys.readouterr().err == ""
    faster = resolve_schedule(parse_args(["--data", "d", "--out", "o", "--config", "paper", "--lr", "0.01"]))
    assert faster.lr == 0.01 and faster.warmup == 0
    assert "warning: --config paper" in capsys.readouterr().err
    resolve_schedule(parse_args(["--data", "d", "--out", "o", "--config", "paper", "--schedule", "lite"]))
    assert "not the paper's" in capsys.readouterr().err


def test_paper_schedule_flips_but_never_jitters():
    rng_img = np.random.default_rng(0).integers(0, 255, size=(12, 16, 3), dtype=np.uint8)
    sample = Sample(sample_id="s", image=rng_img, boxes=np.array([[1, 1, 5, 5]], np.float32),
                    labels=np.array([OBJECT_ID["bottle"]]), affordance_map=np.zeros((12, 16), np.uint8),
                    instance_masks=None)
    plain = torch.from_numpy(rng_img).permute(2, 0, 1).float() / 255.0
    rng = np.random.default_rng(1)
    seen_flip = False
    for _ in range(12):
        image, _ = to_model_inputs(sample, rng, augment=True, jitter=False)
        flipped = torch.equal(image, plain.flip(-1))
        assert flipped or torch.equal(image, plain)
        seen_flip |= flipped
    assert seen_flip
    jittered, _ = to_model_inputs(sample, np.random.default_rng(1), augment=True, jitter=True)
    assert not torch.equal(jittered, plain) and not torch.equal(jittered, plain.flip(-1))
