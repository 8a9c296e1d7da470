"""Inference precision (``perception/affordancenet/precision.py``) and the fused last deconvolution."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn

from perception.affordancenet import AffordanceNet, AffordancePredictor, get_config
from perception.affordancenet.heads import AffordanceHead
from perception.affordancenet import precision
from perception.affordancenet.precision import cpu_has_native_bf16, enable_bf16_compute, resolve_precision
from perception.precision_choice import cpu_has_native_bf16_without_torch, kernel_cpu_flags
from pour.learned import DEFAULT_WEIGHTS

torch.set_num_threads(min(2, torch.get_num_threads()))  # 1 under pytest-xdist (conftest)


def test_fused_last_deconvolution_equals_deconvolution_then_score():
    torch.manual_seed(0)
    for classes in (0, 11):  # the paper's class-agnostic branch and lite's class-conditioned one
        head = AffordanceHead(64, 16, 16, 1, 10, roi_context=True, num_classes=classes).eval()
        for m in head.modules():  # away from the bilinear init, so every weight matters
            if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d, nn.Embedding)):
                nn.init.normal_(m.weight, std=0.2)
        x, labels = torch.randn(3, 64, 7, 7), torch.tensor([1, 4, 10])
        with torch.no_grad():
            fused = head(x, labels)
            # the unfused chain, layer by layer: body (with the FiLM after each conv), then the 1x1 score
            y = torch.cat([x, x.mean(dim=(2, 3), keepdim=True).expand_as(x)], dim=1)
            films = iter(head.class_film)
            for layer in head.body:
                y = layer(y)
                if classes and isinstance(layer, nn.Conv2d):
                    y = next(films)(y, labels)
            reference = head.score(y)
        assert fused.shape == reference.shape == (3, 10, 244, 244)
        assert torch.allclose(fused, reference, atol=1e-4 * reference.abs().max())


def test_precision_names_and_devices(monkeypatch):
    assert resolve_precision("fp32", "cpu") == "fp32" and resolve_precision("bf16", "cpu") == "bf16"
    # "auto" follows the hardware: bf16 exactly where the CPU computes bfloat16 natively
    for native, expected in ((True, "bf16"), (False, "fp32")):
        monkeypatch.setattr(precision, "cpu_has_native_bf16", lambda native=native: native)
        assert resolve_precision("auto", "cpu") == expected
        assert resolve_precision("auto", "cuda") == "fp32"
    monkeypatch.undo()
    flags = kernel_cpu_flags()
    if flags:  # the probe agrees with what the kernel says this CPU has (AMX tiles or AVX-512 BF16)
        assert cpu_has_native_bf16() == bool(flags & {"amx_tile", "avx512_bf16"}), sorted(flags & {
            "amx_tile", "amx_bf16", "avx512_bf16"})
    # what an evaluation names in its identity without torch is what torch's probe finds
    assert cpu_has_native_bf16_without_torch() == cpu_has_native_bf16()
    assert resolve_precision("auto", "cpu") == ("bf16" if cpu_has_native_bf16() else "fp32")
    assert resolve_precision("auto", "cuda") == "fp32"
    with pytest.raises(ValueError, match="unknown inference precision 'fp16'"):
        resolve_precision("fp16", "cpu")
    with pytest.raises(ValueError, match="CPU only"):
        resolve_precision("bf16", "cuda")


def _tiny_lite() -> AffordanceNet:
    torch.manual_seed(0)
    return AffordanceNet(get_config("lite", min_size=128, max_size=160, fc_dim=64, mask_conv_channels=16,
                                    mask_deconv_channels=16, rpn_pre_nms_test=200, rpn_post_nms_test=30)).eval()


@pytest.mark.slow
def test_bf16_runs_the_maths_in_bf16_but_the_stem_and_the_outputs_in_fp32():
    model = _tiny_lite().to(memory_format=torch.channels_last)
    dtypes: dict[str, torch.dtype] = {}

    def record(name):
        return lambda _m, _i, out: dtypes.__setitem__(name, (out[0] if isinstance(out, (tuple, list)) else out).dtype)

    body = model.backbone.body
    watched = {"stem conv": body[0], "stem norm": body[1], "layer1 conv": body[4][0].conv1,
               "layer3": body[6], "rpn conv": model.rpn.head.conv, "fc6": model.roi_heads.box_head.fc6}
    for name, module in watched.items():
        module.register_forward_hook(record(name))  # registered first: sees the output before the cast
    handles = enable_bf16_compute(model)
    x = torch.rand(3, 128, 160)
    with torch.inference_mode():
        out = model([x])[0]
    assert dtypes["stem conv"] == torch.float32  # reads the image: float32 (precision.py says why)
    assert dtypes["stem norm"] == torch.float32
    assert dtypes["layer1 conv"] == dtypes["layer3"] == dtypes["rpn conv"] == dtypes["fc6"] == torch.bfloat16
    assert out["boxes"].dtype == out["scores"].dtype == torch.float32  # pixel maths stays float32
    assert out["affordance_labels"].dtype == torch.uint8
    # the handles restore float32 exactly
    for h in handles:
        h.remove()
    dtypes.clear()
    with torch.inference_mode():
        again = model([x])[0]
        reference = _tiny_lite().to(memory_format=torch.channels_last)([x])[0]
    assert set(dtypes.values()) == {torch.float32}
    assert torch.equal(again["boxes"], reference["boxes"]) and torch.equal(again["scores"], reference["scores"])


def _require_shipped_weights() -> Path:
    """The shipped checkpoint; the test fails (it does not skip) when it is missing: it is part of the repo."""
    if not DEFAULT_WEIGHTS.is_file():
        pytest.fail(f"the shipped weights {DEFAULT_WEIGHTS} are missing (perception/weights/ is part of the "
                    "repository; restore it with git, or retrain: docs/predict.md)")
    return DEFAULT_WEIGHTS


@pytest.mark.slow
def test_shipped_weights_detect_the_same_objects_in_bf16_as_in_fp32():
    from sim import KitchenSim

    _require_shipped_weights()
    fp32 = AffordancePredictor.from_checkpoint(DEFAULT_WEIGHTS, precision="fp32")
    bf16 = AffordancePredictor.from_checkpoint(DEFAULT_WEIGHTS, precision="bf16")
    sim = KitchenSim()
    for seed in (0, 7):
        sim.reset(seed)
        rgb = sim.render().rgb
        a, b = fp32(rgb), bf16(rgb)
        assert [d.object_class for d in a.detections] == [d.object_class for d in b.detections]
        assert len(a.detections) >= 2  # the bottle and the container at least
        for da, db in zip(a.detections, b.detections):
            assert abs(da.score - db.score) < 0.005
            assert np.abs(da.box_xyxy - db.box_xyxy).max() < 0.5  # pixels
            on_object = (da.affordance_mask > 0) | (db.affordance_mask > 0)
            assert (da.affordance_mask == db.affordance_mask)[on_object].mean() > 0.97


def test_precision_reaches_the_episode_detector_and_the_demo_cli():
    import run_demo
    from perception.affordancenet.precision import PRECISIONS
    from pour.learned import AffordanceNetDetector

    action = next(a for a in run_demo.build_parser()._actions if a.dest == "precision")
    assert tuple(action.choices) == PRECISIONS and action.default == "auto"
    _require_shipped_weights()
    fp32 = AffordanceNetDetector(DEFAULT_WEIGHTS, precision="fp32")
    bf16 = AffordanceNetDetector(DEFAULT_WEIGHTS, precision="bf16")
    assert (fp32.predictor.precision, bf16.predictor.precision) == ("fp32", "bf16")
    assert AffordanceNetDetector(DEFAULT_WEIGHTS, precision="fp32").predictor is fp32.predictor  # loaded once
    with pytest.raises(ValueError, match="unknown inference precision"):
        AffordanceNetDetector(DEFAULT_WEIGHTS, precision="half")
