"""The paper's mask-size study (Table III) on the synthetic kitchen data.

    python -m perception.ablation_mask_size --data data/kitchen_aff --init runs/lite_v9/model.pt \\
        --iters 2000 --out runs/ablation_mask_size [--variants 14 28 56 112 244 14_6conv] \\
        [--split test] [--doc docs/ablation_mask_size.md]

Every branch of ``config.MASK_SIZE_VARIANTS`` (AffordanceNet14, 28, 56, 112, 244 and 14_6Conv) is trained the
same way from the same start: the backbone, RPN and detection branch of ``--init`` (copied and frozen), a fresh
affordance branch of that variant (seeded alike), ``--iters`` iterations of the ``lite`` schedule on the train
split. Each is then scored like Table I (``perception.evaluate``) on ``--split``. Freezing the detector keeps
the detections the same for all six, so the F_beta^w differences come from the branch alone, and it makes an
iteration cost the branch's backward pass only.

Resumable: a variant with ``OUT/VARIANT/model.pt`` is not trained again, one with only ``checkpoint.pt``
resumes, and one with ``eval_SPLIT.json`` is not scored again; ``--doc`` is rewritten from whatever is done.
The doc's reading (the text between ``<!-- reading -->`` and ``<!-- /reading -->``) is kept when it is
rewritten: it is written by a person who looked at the numbers.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from perception.affordancenet.config import MASK_SIZE_VARIANTS, deconv_output_sizes, get_config

# The paper's Table III: F_beta^w (%) on IIT-AFF. Its AffordanceNet244 is the network of its Table I (73.35).
PAPER_FBETA: dict[str, float] = {"14": 57.71, "28": 66.13, "56": 71.54, "112": 72.52, "244": 73.35,
                                 "14_6conv": 60.27}
READING_START, READING_END = "<!-- reading -->", "<!-- /reading -->"
# The hammer head's affordance, the rarest part in the kitchen data: a fresh branch learns it late or, within a
# short budget, not at all (0 to 78 F_beta^w across the branches at 2000 iterations), which swings a branch's
# mean by up to 13 points; the report shows the mean without it beside the paper's mean.
RARE_AFFORDANCE = "pound"


@dataclass(frozen=True)
class VariantResult:
    """One trained and scored branch; F_beta^w and AP50 in [0, 1] keyed by affordance / object name."""

    variant: str
    mask_size: int
    deconv_sizes: tuple[int, ...]
    convs: int
    branch_parameters: int
    iterations: int
    train_seconds_per_iteration: float
    mean_fbeta: float
    fbeta: dict[str, float]
    map50: float
    seconds_per_image: float
    resolution_ceiling: float  # mean F_beta^w of the ground truth sent through this map size (resolution_ceiling)


def variant_config(variant: str, base: str = "lite"):
    """The configuration of one Table III branch: ``base`` with that variant's deconvolutions and mask size."""
    try:
        changes = MASK_SIZE_VARIANTS[variant]
    except KeyError:
        raise ValueError(f"unknown mask-size variant {variant!r}; choose from {sorted(MASK_SIZE_VARIANTS)}") from None
    return get_config(base, **changes)


def _seconds_per_iteration(log: Path) -> float:
    """Median wall time of one logged iteration (``losses.jsonl`` rows carry cumulative seconds per process)."""
    rows = [json.loads(line) for line in log.read_text().splitlines() if line.strip()]
    steps = [(b["seconds"] - a["seconds"]) / (b["iter"] - a["iter"])
             for a, b in zip(rows, rows[1:]) if b["seconds"] > a["seconds"] and b["iter"] > a["iter"]]
    return float(statistics.median(steps)) if steps else float("nan")


def run_variant(variant: str, data: Path, split: str, init: Path, iters: int, out: Path, seed: int,
                limit: int | None = None) -> VariantResult:
    """Train (or resume, or reuse) one branch and score it on ``split``; files under ``out/variant``."""
    import torch

    from perception.affordancenet import AffordanceNet, AffordancePredictor
    from perception.affordancenet.checkpoint import read_checkpoint
    from perception.dataset import AffordanceDataset
    from perception.evaluate import evaluate
    from perception.train import AFFORDANCE_BRANCH, SCHEDULES, train

    vdir = out / variant
    cfg = variant_config(variant)
    torch.manual_seed(seed)  # the fresh branch starts from the same draw in every run
    model = AffordanceNet(cfg)
    if not (vdir / "model.pt").is_file():
        print(f"== AffordanceNet{variant}: training {iters} iterations into {vdir}")
        resume = (vdir / "checkpoint.pt").is_file()
        train(model, AffordanceDataset(data, "train"), iters, vdir, schedule=SCHEDULES["lite"], seed=seed,
              resume=resume, init_from=init, fresh=(AFFORDANCE_BRANCH,), train_only=AFFORDANCE_BRANCH)
    eval_path = vdir / f"eval_{split}.json"
    if not eval_path.is_file():
        print(f"== AffordanceNet{variant}: scoring on {split}")
        predictor = AffordancePredictor.from_checkpoint(vdir / "model.pt")
        report = evaluate(predictor, AffordanceDataset(data, split), limit, checkpoint=str(vdir / "model.pt"))
        eval_path.write_text(json.dumps(report.to_dict(), indent=2) + "\n")
    scores = json.loads(eval_path.read_text())
    ceiling_path = vdir / f"ceiling_{split}.json"
    if not ceiling_path.is_file():
        print(f"== AffordanceNet{variant}: the ground truth through a {cfg.mask_size}x{cfg.mask_size} map")
        ceiling = resolution_ceiling(AffordanceDataset(data, split), cfg.mask_size, cfg.robust_alpha, limit)
        ceiling_path.write_text(json.dumps(ceiling, indent=2) + "\n")
    ceiling = json.loads(ceiling_path.read_text())
    head = model.roi_heads.affordance_head  # its layout and size, whatever weights it holds
    meta = read_checkpoint(vdir / "model.pt").get("metadata", {})
    return VariantResult(
        variant=variant,
        mask_size=cfg.mask_size,
        deconv_sizes=tuple(deconv_output_sizes(cfg.roi_size, cfg.mask_deconvs)),
        convs=sum(isinstance(m, torch.nn.Conv2d) for m in head.body),
        branch_parameters=sum(p.numel() for p in head.parameters()),
        iterations=int(meta.get("iteration", iters)),
        train_seconds_per_iteration=_seconds_per_iteration(vdir / "losses.jsonl"),
        mean_fbeta=float(scores["mean_fbeta_w"]),
        fbeta={k: float(v) for k, v in scores["fbeta_w"].items()},
        map50=float(scores["map50"]),
        seconds_per_image=float(scores["seconds_per_image"]),
        resolution_ceiling=float(ceiling["mean"]),
    )


def resolution_ceiling(dataset: Sequence[Any], size: int, alpha: float = 0.005,
                       limit: int | None = None) -> dict[str, float]:
    """F_beta^w (per affordance name, and ``"mean"``) of the ground truth itself sent through a size x size map.

    Each object's ground-truth affordance ids inside its own box are robust-resized to size x size and pasted back
    (ambiguous pixels take their likeliest label, as ``lite`` pastes), the objects merged by priority, and the
    image scored against its ground truth like Table I: what a perfect branch of that size with perfect boxes
    would score, i.e. the cost of the map's resolution alone on these images.
    """
    from perception.affordance_map import merge_by_priority
    from perception.affordancenet.mask_targets import instance_affordance_map
    from perception.affordancenet.robust_resize import box_to_pixel_window, paste_label_mask, robust_resize
    from perception.metrics import affordance_fbeta_table
    from scenes.iit_aff import AFFORDANCES

    per_class: dict[int, list[float]] = {}
    n = len(dataset) if limit is None else min(limit, len(dataset))
    for i in range(n):
        sample = dataset[i]
        gt = np.asarray(sample.affordance_map)
        masks = []
        for k, box in enumerate(np.asarray(sample.boxes, np.float64).reshape(-1, 4)):
            own = instance_affordance_map(gt, sample.instance_masks, k)
            x0, y0, x1, y1 = box_to_pixel_window(box, gt.shape)
            small = robust_resize(own[y0:y1, x0:x1], (size, size), alpha=alpha)
            masks.append(paste_label_mask(small, box, gt.shape, alpha=alpha))
        pred = merge_by_priority(np.asarray(masks, np.uint8).reshape(-1, *gt.shape), gt.shape)
        for k, v in affordance_fbeta_table([pred], [gt]).items():
            per_class.setdefault(k, []).append(v)
    scores = {AFFORDANCES[k]: float(np.mean(v)) for k, v in sorted(per_class.items())}
    scores["mean"] = float(np.mean(list(scores.values())))
    return scores


def _spearman(a: Sequence[float], b: Sequence[float]) -> float:
    def ranks(v: Sequence[float]) -> list[float]:
        order = sorted(range(len(v)), key=lambda i: v[i])
        r = [0.0] * len(v)
        for rank, i in enumerate(order):
            r[i] = float(rank)
        return r

    ra, rb = ranks(a), ranks(b)
    n = len(a)
    return 1.0 - 6.0 * sum((x - y) ** 2 for x, y in zip(ra, rb)) / (n * (n * n - 1))


def trend_facts(results: Sequence[VariantResult]) -> list[str]:
    """Plain statements about the measured trend, each computed from the numbers (nothing hand-written)."""
    by = {r.variant: 100 * r.mean_fbeta for r in results}
    facts = []
    sizes = [v for v in ("14", "28", "56", "112", "244") if v in by]
    if len(sizes) >= 2:
        vals = [by[v] for v in sizes]
        rising = all(b >= a for a, b in zip(vals, vals[1:]))
        facts.append(f"F_beta^w by mask size ({', '.join(sizes)}): {', '.join(f'{x:.2f}' for x in vals)}; "
                     + ("it never falls as the map grows" if rising else "it does not rise monotonically") + ".")
        best = max(sizes, key=lambda v: by[v])
        facts.append(f"The best plain branch is AffordanceNet{best} ({by[best]:.2f}); the paper's is "
                     "AffordanceNet244 (73.35).")
        facts.append(f"From 14 to {sizes[-1]}: {by[sizes[-1]] - by[sizes[0]]:+.2f} points here, "
                     f"{PAPER_FBETA[sizes[-1]] - PAPER_FBETA[sizes[0]]:+.2f} in the paper.")
    if "14_6conv" in by and "14" in by:
        facts.append(f"Six convolutions at 14x14 against one: {by['14_6conv'] - by['14']:+.2f} points here, "
                     f"{PAPER_FBETA['14_6conv'] - PAPER_FBETA['14']:+.2f} in the paper"
                     + (f"; against AffordanceNet244: {by['14_6conv'] - by['244']:+.2f} here, "
                        f"{PAPER_FBETA['14_6conv'] - PAPER_FBETA['244']:+.2f} in the paper" if "244" in by else "")
                     + ".")
    gaps = {r.variant: 100 * (r.resolution_ceiling - r.mean_fbeta) for r in results}
    if gaps:
        facts.append("Below its own ceiling by: " + ", ".join(f"AffordanceNet{v} {g:.2f}" for v, g in gaps.items())
                     + " points.")
    if len(by) >= 3:
        common = [v for v in PAPER_FBETA if v in by]
        facts.append(f"Rank correlation (Spearman) of the {len(common)} branches with the paper's: "
                     f"{_spearman([by[v] for v in common], [PAPER_FBETA[v] for v in common]):+.2f}.")
    return facts


def write_doc(results: Sequence[VariantResult], doc: Path, *, command: str, split: str, init: Path,
              plot: Path | None) -> None:
    """Markdown report: the six rows beside the paper's, per-affordance scores, computed trend, kept reading."""
    reading = "\n_No reading yet._\n"
    if doc.is_file():
        text = doc.read_text()
        if READING_START in text and READING_END in text:
            reading = text.split(READING_START, 1)[1].split(READING_END, 1)[0]
    affs = sorted({a for r in results for a in r.fbeta})
    lines = [
        "# Table III on synthetic data: the affordance map's size",
        "",
        "The paper's ablation of its central design choice (Sec. IV, Table III): the same network with affordance",
        "branches whose maps are 14, 28, 56, 112 or 244 pixels square, and a 14x14 branch with six convolutions.",
        f"Here every branch starts fresh on the frozen backbone, RPN and detection branch of `{init}`, trains",
        "with the same budget and seed on the train split of the kitchen data, and is scored on the",
        f"`{split}` split (train families) like Table I. Regenerate this page (training included, resumable):",
        "",
        f"    {command}",
        "",
        "Each size uses the original's two deconvolution shapes (x4: kernel 8, stride 4; x2: kernel 4, stride 2)",
        "in as few stages as give it exactly, one convolution stage before each deconvolution",
        "(`perception/affordancenet/config.py`, `MASK_SIZE_VARIANTS`). The branch is `lite`'s (32 channels, RoI",
        "context, class FiLM), not the paper's 512-wide VGG one; the paper's numbers are F_beta^w on IIT-AFF's",
        "real images, ours on rendered ones, so only the trend compares.",
        "",
        "The ceiling column is what a perfect branch of that size would score with perfect boxes: each object's",
        "ground truth sent through the map and pasted back (`resolution_ceiling`), the cost of the resolution alone.",
        "",
        "| branch | map | sizes after each deconvolution | convs | branch parameters | iterations | train s/it "
        f"| F_beta^w here (%) | the paper (%) | ceiling here (%) | without {RARE_AFFORDANCE} (%) | mAP50 (%) |",
        "|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in results:
        rest = [v for a, v in r.fbeta.items() if a != RARE_AFFORDANCE]
        lines.append(
            f"| AffordanceNet{r.variant} | {r.mask_size} | 7 -> {' -> '.join(map(str, r.deconv_sizes))} | {r.convs} "
            f"| {r.branch_parameters:,} | {r.iterations} | {r.train_seconds_per_iteration:.2f} "
            f"| **{100 * r.mean_fbeta:.2f}** | {PAPER_FBETA[r.variant]:.2f} | {100 * r.resolution_ceiling:.2f} "
            f"| {100 * float(np.mean(rest)):.2f} | {100 * r.map50:.2f} |")
    lines += ["", "F_beta^w (%) per affordance:", "",
              "| branch | " + " | ".join(affs) + " |", "|---|" + "---:|" * len(affs)]
    for r in results:
        lines.append(f"| AffordanceNet{r.variant} | "
                     + " | ".join(f"{100 * r.fbeta[a]:.2f}" if a in r.fbeta else "-" for a in affs) + " |")
    lines += ["", "## What the numbers say (computed)", ""] + [f"- {f}" for f in trend_facts(results)]
    if plot is not None:
        lines += ["", f"![F_beta^w against mask size]({plot.name})"]
    lines += ["", "## Reading", "", READING_START + reading + READING_END, ""]
    doc.parent.mkdir(parents=True, exist_ok=True)
    doc.write_text("\n".join(lines))


def plot_results(results: Sequence[VariantResult], path: Path) -> None:
    """F_beta^w against map size, here and in the paper (14_6Conv as separate markers)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    plain = [r for r in results if r.variant != "14_6conv"]
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    xs = [r.mask_size for r in plain]
    ax.plot(xs, [100 * r.mean_fbeta for r in plain], "o-", label="here (synthetic kitchen, lite branch)")
    ax.plot(xs, [PAPER_FBETA[r.variant] for r in plain], "s--", label="the paper (IIT-AFF, VGG16)")
    ax.plot(xs, [100 * r.resolution_ceiling for r in plain], ":", color="grey",
            label="ground truth through the map (ceiling)")
    for r in results:
        if r.variant == "14_6conv":
            ax.plot([14], [100 * r.mean_fbeta], "o", mfc="none", ms=10, color="C0", label="14_6Conv here")
            ax.plot([14], [PAPER_FBETA["14_6conv"]], "s", mfc="none", ms=10, color="C1", label="14_6Conv, paper")
    ax.set_xscale("log")
    ax.set_xticks([14, 28, 56, 112, 244], ["14", "28", "56", "112", "244"])
    ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
    ax.set_xlabel("affordance map side (pixels)")
    ax.set_ylabel("mean F_beta^w (%)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m perception.ablation_mask_size", description=__doc__.split("\n")[0])
    p.add_argument("--data", type=Path, required=True, help="dataset root (IIT-AFF layout, with a train split)")
    p.add_argument("--init", type=Path, required=True, help="checkpoint whose detector every branch starts on")
    p.add_argument("--iters", type=int, default=2000, help="training iterations per branch (the same for all)")
    p.add_argument("--out", type=Path, default=Path("runs/ablation_mask_size"))
    p.add_argument("--split", default="test", help="split every branch is scored on")
    p.add_argument("--variants", nargs="+", default=list(PAPER_FBETA), choices=sorted(MASK_SIZE_VARIANTS))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--limit", type=int, default=None, help="score only the first N images of --split")
    p.add_argument("--doc", type=Path, default=Path("docs/ablation_mask_size.md"))
    p.add_argument("--threads", type=int, default=0, help="torch threads (0 = torch default)")
    args = p.parse_args(argv)
    if args.iters < 1:
        p.error(f"--iters must be a positive number of iterations, got {args.iters}")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    """CLI entry point; 2 on bad input (one line on stderr)."""
    args = parse_args(argv)
    from perception.dataset import AffordanceDataset, DatasetError

    try:
        for split in ("train", args.split):
            AffordanceDataset(args.data, split)
    except DatasetError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if not args.init.is_file():
        print(f"error: --init {args.init} not found; pass the shipped weights (perception/weights/) or a run's "
              "model.pt", file=sys.stderr)
        return 2
    import torch

    if args.threads > 0:
        torch.set_num_threads(args.threads)
    command = (f"python -m perception.ablation_mask_size --data {args.data} --init {args.init} --iters {args.iters} "
               f"--out {args.out} --split {args.split}")
    plot = args.doc.with_suffix(".png")
    results = []
    for variant in args.variants:
        results.append(run_variant(variant, args.data, args.split, args.init, args.iters, args.out, args.seed,
                                   args.limit))
        (args.out / "results.json").write_text(json.dumps([r.__dict__ for r in results], indent=2) + "\n")
        plot_results(results, plot)
        write_doc(results, args.doc, command=command, split=args.split, init=args.init, plot=plot)
        print(f"AffordanceNet{variant}: F_beta^w {100 * results[-1].mean_fbeta:.2f}% "
              f"(paper {PAPER_FBETA[variant]:.2f}); wrote {args.doc}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
