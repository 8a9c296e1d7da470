"""CPU timing of AffordanceNet with random weights (a benchmark, not a test).

    python -m perception.affordancenet.benchmark [--threads 2] [--runs 5] [--train-iters 6] [--skip-paper]

Prints the median inference latency of ``AffordancePredictor`` on a 640x480 RGB image for ``lite`` and
``paper`` (both with min_size 480 so the image is not rescaled; with random weights the top-1 fallback keeps
one detection, so the affordance branch runs once) and training iterations per second for ``lite``
(batch 2 of 640x480 synthetic images with two boxes each).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

from perception.affordancenet.config import get_config
from perception.affordancenet.model import AffordanceNet
from perception.affordancenet.predict import AffordancePredictor
from perception.train import train


def _fake_sample(rng: np.random.Generator, i: int):
    from perception.dataset import Sample

    img = rng.integers(0, 255, size=(480, 640, 3), dtype=np.uint8)
    aff = np.zeros((480, 640), np.uint8)
    inst = np.zeros((480, 640), np.uint8)
    boxes = np.array([[100, 120, 220, 400], [350, 200, 560, 330]], np.float32)
    for k, (x0, y0, x1, y1) in enumerate(boxes.astype(int)):
        img[y0:y1, x0:x1] = (40 + 150 * k, 80, 200 - 150 * k)
        aff[y0:y1, x0:x1] = 1
        aff[(y0 + y1) // 2 : y1, x0:x1] = 5 if k == 0 else 1
        inst[y0:y1, x0:x1] = k + 1
    return Sample(sample_id=f"b{i}", image=img, boxes=boxes, labels=np.array([10, 1]), affordance_map=aff,
                  instance_masks=inst)


def latency(name: str, runs: int) -> float:
    torch.manual_seed(0)
    cfg = get_config(name, min_size=480, max_size=640)
    pred = AffordancePredictor(AffordanceNet(cfg))
    rgb = np.random.default_rng(0).integers(0, 255, size=(480, 640, 3), dtype=np.uint8)
    pred(rgb)  # warm-up
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        out = pred(rgb)
        times.append(time.perf_counter() - t0)
    assert len(out.detections) >= 1
    return statistics.median(times)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--runs", type=int, default=5)
    p.add_argument("--train-iters", type=int, default=6)
    p.add_argument("--skip-paper", action="store_true")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads")
    print(f"lite  inference 640x480: {latency('lite', args.runs):.3f} s (median of {args.runs})")
    if not args.skip_paper:
        print(f"paper inference 640x480: {latency('paper', max(1, args.runs // 2)):.3f} s")
    rng = np.random.default_rng(0)
    data = [_fake_sample(rng, i) for i in range(4)]
    model = AffordanceNet(get_config("lite"))
    train(model, data, 2, None, warmup=1, batch_size=2, progress=False)  # warm-up
    t0 = time.perf_counter()
    train(model, data, args.train_iters, None, warmup=1, batch_size=2, progress=False)
    dt = time.perf_counter() - t0
    print(f"lite  training 640x480, batch 2: {args.train_iters / dt:.2f} it/s ({dt / args.train_iters:.2f} s/it)")


if __name__ == "__main__":
    main()
