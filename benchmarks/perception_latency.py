"""CPU inference latency at 640x480 of AffordanceNet (`lite`, `paper`) and torchvision's Mask R-CNN, plus `lite`
training iterations per second. Random weights everywhere (a benchmark, not a test).

    python benchmarks/perception_latency.py [--runs 5] [--threads 2] [--detections 4] [--train-iters 5]
                                            [--skip-paper] [--skip-maskrcnn] [--out FILE]

All models see the same 640x480 RGB image in the same process with ``torch.set_num_threads(threads)``, and none
rescales it (AffordanceNet min_size 480 / max_size 640; Mask R-CNN the same instead of its default 800 / 1333).
With random weights the number of detections would be arbitrary (AffordanceNet's top-1 fallback keeps 1, Mask
R-CNN's 0.05 score threshold keeps ~0), so every model is made to return exactly ``--detections`` objects (a
kitchen scene has 2-4: bottle, container, distractors) and runs its mask/affordance branch on those. Timing is
the whole predict call (normalise, backbone, RPN, heads, pasting masks to full resolution), one warm-up call
first, then ``--runs`` timed calls: median, min, max and IQR.

AffordanceNet runs as ``AffordancePredictor`` runs it: channels-last weights and its default precision
(``precision="auto"``: bfloat16 convolutions where the CPU has bfloat16 in hardware, see
``perception/affordancenet/precision.py``). ``affordancenet_lite_fp32`` is the same model in float32 and
``affordancenet_lite_nchw`` in float32 and PyTorch's default layout (the befores of those two changes). Mask
R-CNN runs as torchvision ships it (float32, NCHW), channels-last, and, where the CPU has native bfloat16,
channels-last under ``torch.autocast(bfloat16)`` (the whole model: the most generous setting for it). The target
ratio (``ratio_maskrcnn_over_lite``) divides Mask R-CNN's fastest setting by lite's default, so that neither a
layout nor a precision counts as an architectural advantage; ``ratio_same_precision`` gives the ratio within
float32 and within bfloat16 (all at torchvision's 1000 proposals; ``maskrcnn_resnet50_fpn_150_proposals``, in
its fastest setting with lite's 150, is reported beside them and kept out of the ratios). ``lite_stages_ms``
(and ``lite_stages_ms_fp32``) time `lite`'s stages one by one (median ms over the same calls; the remainder of
the predict call is pasting and merging the masks at full resolution): the profile that says where the 10x
target's time goes. Training: ``perception.train.train`` on batch 2 of synthetic 640x480 images with two boxes
each, after two warm-up iterations.

Prints a table and writes JSON to benchmarks/results/perception_latency.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np
import torch

from perception.affordancenet.config import get_config
from perception.affordancenet.model import AffordanceNet
from perception.affordancenet.precision import cpu_has_native_bf16
from perception.affordancenet.predict import AffordancePredictor
from perception.dataset import Sample
from perception.train import SCHEDULES, train

H, W = 480, 640
DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "perception_latency.json"


def spread(times: list[float]) -> dict[str, float]:
    q1, _, q3 = np.percentile(times, [25, 50, 75])
    return {
        "median_s": round(statistics.median(times), 4),
        "min_s": round(min(times), 4),
        "max_s": round(max(times), 4),
        "iqr_s": round(float(q3 - q1), 4),
        "runs": len(times),
    }


def time_calls(fn, runs: int) -> tuple[dict[str, float], object]:
    out = fn()  # warm-up: allocator, oneDNN kernels, lazy inits
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return spread(times), out


def affordancenet_latency(name: str, rgb: np.ndarray, runs: int, detections: int,
                          channels_last: bool = True, precision: str = "auto") -> dict:
    torch.manual_seed(0)
    # score_thresh 0 + keep_score 0 + detections_per_img k: exactly k post-NMS detections reach the affordance
    # branch, whatever the random weights score them
    cfg = get_config(name, min_size=H, max_size=W, score_thresh=0.0, keep_score=0.0, detections_per_img=detections)
    pred = AffordancePredictor(AffordanceNet(cfg), channels_last=channels_last, precision=precision)
    stats, out = time_calls(lambda: pred(rgb), runs)
    stats["detections"] = len(out.detections)
    stats["params_M"] = round(sum(p.numel() for p in pred.model.parameters()) / 1e6, 2)
    stats["precision"] = pred.precision
    stats["layout"] = "channels-last" if channels_last else "NCHW"
    stats["proposals"] = cfg.rpn_post_nms_test
    return stats


def maskrcnn_latency(rgb: np.ndarray, runs: int, detections: int, channels_last: bool = False,
                     bf16: bool = False, proposals: int | None = None) -> dict:
    """``proposals``: RPN proposals scored per image (torchvision's default 1000 when None)."""
    from torchvision.models.detection import maskrcnn_resnet50_fpn

    torch.manual_seed(0)
    extra = {} if proposals is None else {"rpn_post_nms_top_n_test": proposals}
    model = maskrcnn_resnet50_fpn(weights=None, weights_backbone=None, min_size=H, max_size=W,
                                  box_score_thresh=0.0, box_detections_per_img=detections, **extra).eval()
    if channels_last:
        model = model.to(memory_format=torch.channels_last)
    image = torch.from_numpy(rgb).permute(2, 0, 1).float() / 255.0

    @torch.inference_mode()
    def run():
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            out = model([image])[0]
        (out["masks"][:, 0] > 0.5).numpy()  # binary full-resolution masks, as the affordance maps are
        return out

    stats, out = time_calls(run, runs)
    stats["detections"] = int(len(out["boxes"]))
    stats["params_M"] = round(sum(p.numel() for p in model.parameters()) / 1e6, 2)
    stats["precision"] = "bf16" if bf16 else "fp32"
    stats["layout"] = "channels-last" if channels_last else "NCHW"
    stats["proposals"] = 1000 if proposals is None else proposals
    return stats


def lite_stage_profile(rgb: np.ndarray, runs: int, detections: int, precision: str = "auto") -> dict:
    """Median ms of each stage of the `lite` predictor (channels-last), run stage by stage on the same image."""
    from collections import OrderedDict

    torch.manual_seed(0)
    cfg = get_config("lite", min_size=H, max_size=W, score_thresh=0.0, keep_score=0.0, detections_per_img=detections)
    pred = AffordancePredictor(AffordanceNet(cfg), precision=precision)
    m, heads = pred.model, pred.model.roi_heads
    times: dict[str, list[float]] = {}

    def tick(name: str, t0: float) -> float:
        t = time.perf_counter()
        times.setdefault(name, []).append(1000 * (t - t0))
        return t

    for i in range(runs + 1):  # the first is a warm-up
        t_call = time.perf_counter()
        pred(rgb)
        tick("predict call (total)", t_call)
        with torch.inference_mode():
            t0 = time.perf_counter()
            images, _ = m.transform([torch.from_numpy(rgb).permute(2, 0, 1).float() / 255])
            x = images.tensors.contiguous(memory_format=torch.channels_last)
            t0 = tick("normalise", t0)
            feats = OrderedDict([("0", m.backbone(x))])
            t0 = tick("backbone (ResNet-18 to C4)", t0)
            proposals, _ = m.rpn(images, feats)
            t0 = tick(f"RPN ({cfg.rpn_post_nms_test} proposals)", t0)
            pooled = heads.box_roi_pool(feats, proposals, images.image_sizes)
            t0 = tick(f"RoIAlign of the {cfg.rpn_post_nms_test} proposals (torchvision, one thread)", t0)
            logits, regression = heads.box_predictor(heads.box_head(pooled))
            boxes, _, labels = heads.select_detections(logits, regression, proposals, images.image_sizes)
            t0 = tick("detection branch (fc6, fc7, predictor) + NMS", t0)
            aff = heads.affordance_head(heads.mask_roi_pool(feats, boxes, images.image_sizes), torch.cat(labels))
            aff.argmax(1)
            tick(f"affordance branch ({detections} RoIs, 244x244) + argmax", t0)
        if i == 0:
            times.clear()
    out = {k: round(statistics.median(v), 1) for k, v in times.items()}
    staged = sum(v for k, v in out.items() if k != "predict call (total)")
    out["pasting + merging at full resolution (remainder)"] = round(out["predict call (total)"] - staged, 1)
    out["precision"] = pred.precision
    return out


def _fake_sample(rng: np.random.Generator, i: int) -> Sample:
    img = rng.integers(0, 255, size=(H, W, 3), dtype=np.uint8)
    aff = np.zeros((H, W), np.uint8)
    inst = np.zeros((H, W), np.uint8)
    boxes = np.array([[100, 120, 220, 400], [350, 200, 560, 330]], np.float32)
    for k, (x0, y0, x1, y1) in enumerate(boxes.astype(int)):
        img[y0:y1, x0:x1] = (40 + 150 * k, 80, 200 - 150 * k)
        aff[y0:y1, x0:x1] = 1
        aff[(y0 + y1) // 2 : y1, x0:x1] = 5 if k == 0 else 1
        inst[y0:y1, x0:x1] = k + 1
    return Sample(sample_id=f"b{i}", image=img, boxes=boxes, labels=np.array([10, 1]), affordance_map=aff,
                  instance_masks=inst)


def training_speed(iters: int, batch_size: int = 2) -> dict:
    rng = np.random.default_rng(0)
    data = [_fake_sample(rng, i) for i in range(4)]
    torch.manual_seed(0)
    model = AffordanceNet(get_config("lite"))
    warm_start = SCHEDULES["lite"].replace(warmup=1)
    train(model, data, 2, None, schedule=warm_start, batch_size=batch_size, progress=False)  # warm-up
    t0 = time.perf_counter()
    hist = train(model, data, iters, None, schedule=warm_start, batch_size=batch_size, progress=False)
    dt = time.perf_counter() - t0
    per_it = np.diff([0.0] + [h["seconds"] for h in hist]).tolist()  # train() logs cumulative seconds (0.01 s)
    return {
        "config": "lite",
        "batch_size": batch_size,
        "iterations": iters,
        "iters_per_s": round(iters / dt, 3),
        "s_per_iter": spread(per_it),
    }


def main() -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", type=int, default=5, help="timed calls per model after one warm-up")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--detections", type=int, default=4, help="objects per image every model returns")
    p.add_argument("--train-iters", type=int, default=5)
    p.add_argument("--skip-paper", action="store_true")
    p.add_argument("--skip-maskrcnn", action="store_true")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    rgb = np.random.default_rng(0).integers(0, 255, size=(H, W, 3), dtype=np.uint8)

    results: dict = {
        "machine": f"{platform.node()} {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs",
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "image_hw": [H, W],
        "detections_per_image": args.detections,
        "weights": "random (torch.manual_seed(0)); no ImageNet weights",
        "load_average_start": [round(x, 2) for x in os.getloadavg()],
        "inference": {},
    }
    inf = results["inference"]
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, 640x480, {args.detections} detections, "
          f"load {results['load_average_start']}", flush=True)
    t_all = time.perf_counter()
    bf16 = cpu_has_native_bf16()
    results["cpu_native_bf16"] = bf16

    def timed(key: str, fn, *a, **kw) -> None:
        inf[key] = fn(*a, **kw)
        print(f"  {key} ({inf[key]['precision']}, {inf[key]['layout']}): {inf[key]['median_s']:.3f} s", flush=True)

    timed("affordancenet_lite", affordancenet_latency, "lite", rgb, args.runs, args.detections)
    if inf["affordancenet_lite"]["precision"] != "fp32":
        timed("affordancenet_lite_fp32", affordancenet_latency, "lite", rgb, args.runs, args.detections,
              precision="fp32")
    timed("affordancenet_lite_nchw", affordancenet_latency, "lite", rgb, args.runs, args.detections,
          channels_last=False, precision="fp32")
    if not args.skip_paper:
        timed("affordancenet_paper", affordancenet_latency, "paper", rgb, args.runs, args.detections)
    if not args.skip_maskrcnn:
        timed("maskrcnn_resnet50_fpn", maskrcnn_latency, rgb, args.runs, args.detections)
        timed("maskrcnn_resnet50_fpn_channels_last", maskrcnn_latency, rgb, args.runs, args.detections,
              channels_last=True)
        if bf16:
            timed("maskrcnn_resnet50_fpn_bf16", maskrcnn_latency, rgb, args.runs, args.detections,
                  channels_last=True, bf16=True)
        # informative, not in the target ratio: Mask R-CNN scoring as few proposals as lite does (an operating
        # point torchvision does not ship), to show how much of the gap the proposal count is
        timed("maskrcnn_resnet50_fpn_150_proposals", maskrcnn_latency, rgb, args.runs, args.detections,
              channels_last=True, bf16=bf16, proposals=get_config("lite").rpn_post_nms_test)
    results["lite_stages_ms"] = lite_stage_profile(rgb, args.runs, args.detections)
    if results["lite_stages_ms"]["precision"] != "fp32":
        results["lite_stages_ms_fp32"] = lite_stage_profile(rgb, args.runs, args.detections, precision="fp32")
    lite = inf["affordancenet_lite"]["median_s"]
    results["ratio_to_lite"] = {k: round(v["median_s"] / lite, 2) for k, v in inf.items()}
    mrcnn = {k: v for k, v in inf.items() if k.startswith("maskrcnn") and v["proposals"] == 1000}
    if mrcnn:
        # the target ratio: Mask R-CNN in its fastest setting over lite as the predictor runs it
        results["ratio_maskrcnn_over_lite"] = round(min(v["median_s"] for v in mrcnn.values()) / lite, 2)
        results["ratio_stock_maskrcnn_over_lite"] = round(inf["maskrcnn_resnet50_fpn"]["median_s"] / lite, 2)
        same = {}
        for prec in ("fp32", "bf16"):
            m_best = [v["median_s"] for v in mrcnn.values() if v["precision"] == prec]
            l_best = [v["median_s"] for k, v in inf.items() if k.startswith("affordancenet_lite")
                      and v["precision"] == prec]
            if m_best and l_best:
                same[prec] = round(min(m_best) / min(l_best), 2)
        results["ratio_same_precision"] = same
        results["ratio_maskrcnn_over_lite_nchw"] = round(inf["maskrcnn_resnet50_fpn"]["median_s"]
                                                         / inf["affordancenet_lite_nchw"]["median_s"], 2)
    results["training"] = training_speed(args.train_iters)
    results["load_average_end"] = [round(x, 2) for x in os.getloadavg()]
    results["wall_s"] = round(time.perf_counter() - t_all, 1)

    print(f"\n{'model':<38}{'prec':>6}{'median s':>10}{'min':>8}{'max':>8}{'IQR':>8}{'dets':>6}{'params M':>10}"
          f"{'x lite':>8}")
    for k, v in inf.items():
        print(f"{k:<38}{v['precision']:>6}{v['median_s']:>10.3f}{v['min_s']:>8.3f}{v['max_s']:>8.3f}"
              f"{v['iqr_s']:>8.3f}{v['detections']:>6d}{v['params_M']:>10.1f}{results['ratio_to_lite'][k]:>8.2f}")
    if "ratio_maskrcnn_over_lite" in results:
        print(f"Mask R-CNN (fastest) / lite: {results['ratio_maskrcnn_over_lite']:.2f}x; stock Mask R-CNN / lite: "
              f"{results['ratio_stock_maskrcnn_over_lite']:.2f}x; same precision: {results['ratio_same_precision']}")
    for key in ("lite_stages_ms", "lite_stages_ms_fp32"):
        if key in results:
            print(f"\nlite stages, {results[key]['precision']} (median ms):")
            for k, v in results[key].items():
                if k != "precision":
                    print(f"  {k:<68}{v:>8.1f}")
    tr = results["training"]
    print(f"\nlite training, batch {tr['batch_size']} of 640x480: {tr['iters_per_s']:.2f} it/s "
          f"(median {tr['s_per_iter']['median_s']:.2f} s/it, {tr['s_per_iter']['min_s']:.2f}-"
          f"{tr['s_per_iter']['max_s']:.2f})")
    print(f"load average {results['load_average_start']} -> {results['load_average_end']} "
          f"on {os.cpu_count()} CPUs; total {results['wall_s']} s")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {args.out}")
    return results


if __name__ == "__main__":
    main()
