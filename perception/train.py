"""Train AffordanceNet from scratch on an IIT-AFF-layout dataset.

    python -m perception.train --data data/synth --config lite --iters 20000 --out runs/lite
    python -m perception.train --data data/synth --config lite --iters 40000 --out runs/lite --resume
    python -m perception.train --data data/synth --config lite --iters 4000 --out runs/lite_ft \
        --init runs/lite/model.pt      # fine-tune: start from those weights, fresh optimizer and schedule

Writes into --out: ``checkpoint.pt`` (latest, with optimizer state; --resume continues from it), ``model.pt``
(final weights for ``AffordancePredictor.from_checkpoint``), ``losses.jsonl`` (one JSON object per logged
iteration) and ``losses.png``.

Two schedules (``--schedule``; each configuration uses its own unless told otherwise, and ``--config paper``
with anything but the paper's schedule warns):
  * ``paper``: the original solver (``solver.prototxt``): SGD lr 0.001, momentum 0.9, weight decay 5e-4, x0.1
    at 150k of 200k iterations (``--lr-steps 0.75``), no warm-up, no gradient clipping, horizontal flip only;
  * ``lite``: lr 0.01 with a 200-iteration linear warm-up, gradient-norm clipping at 10 and colour jitter
    (brightness, contrast, saturation +-20%) besides the flip, chosen to train from scratch within hours on
    a CPU; it has not been compared with the paper's schedule here.
``--lr``, ``--warmup``, ``--lr-steps`` override single fields of the chosen schedule.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from perception.affordancenet.checkpoint import CheckpointError, read_checkpoint, save_checkpoint
from perception.affordancenet.config import MASK_SIZE_VARIANTS, AffordanceNetConfig, get_config
from perception.affordancenet.model import LOSS_KEYS, AffordanceNet
from perception.affordancenet.roi_heads import MASK_ROI_SAMPLING
from perception.affordancenet.warm_start import init_weights_from


# ---------------------------------------------------------------------------------------------- augmentation
def hflip(sample: Any) -> Any:
    """Mirror a ``perception.dataset.Sample`` left-right: image, label maps and boxes (x -> W - x)."""
    W = sample.image.shape[1]
    boxes = np.asarray(sample.boxes, dtype=np.float32).copy()
    if len(boxes):
        boxes[:, [0, 2]] = W - boxes[:, [2, 0]]
    inst = None if sample.instance_masks is None else np.ascontiguousarray(sample.instance_masks[:, ::-1])
    return type(sample)(
        sample_id=sample.sample_id,
        image=np.ascontiguousarray(sample.image[:, ::-1]),
        boxes=boxes,
        labels=np.asarray(sample.labels, dtype=np.int64),
        affordance_map=np.ascontiguousarray(sample.affordance_map[:, ::-1]),
        instance_masks=inst,
    )


def color_jitter(image: torch.Tensor, rng: np.random.Generator, strength: float = 0.2) -> torch.Tensor:
    """Random brightness, contrast and saturation (factors in [1 - strength, 1 + strength]) on (3, H, W) [0, 1]."""
    b, c, s = rng.uniform(1 - strength, 1 + strength, size=3)
    image = image * b
    mean = image.mean()
    image = (image - mean) * c + mean
    gray = (0.299 * image[0] + 0.587 * image[1] + 0.114 * image[2])[None]
    image = (image - gray) * s + gray
    return image.clamp(0.0, 1.0)


def to_model_inputs(
    sample: Any, rng: np.random.Generator | None = None, augment: bool = False, jitter: bool = True
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """Sample -> ((3, H, W) float image in [0, 1], target dict for :class:`AffordanceNet`). ``augment``: a
    random horizontal flip, and colour jitter where ``jitter``."""
    if augment and rng is not None and rng.random() < 0.5:
        sample = hflip(sample)
    image = torch.from_numpy(np.ascontiguousarray(sample.image)).permute(2, 0, 1).float() / 255.0
    if augment and jitter and rng is not None:
        image = color_jitter(image, rng)
    target = {
        "boxes": torch.as_tensor(np.asarray(sample.boxes, dtype=np.float32).reshape(-1, 4)),
        "labels": torch.as_tensor(np.asarray(sample.labels, dtype=np.int64).reshape(-1)),
        "affordance_map": torch.from_numpy(np.ascontiguousarray(sample.affordance_map, dtype=np.uint8)),
    }
    if sample.instance_masks is not None:
        target["instance_masks"] = torch.from_numpy(np.ascontiguousarray(sample.instance_masks, dtype=np.uint8))
    return image, target


# ---------------------------------------------------------------------------------------------- fine-tuning
# parameter-name prefix of the affordance branch (``heads.AffordanceHead``), the part the mask-size study varies
AFFORDANCE_BRANCH = "roi_heads.affordance_head."


def freeze_all_but(model: AffordanceNet, prefix: str) -> int:
    """Stop gradients to every parameter whose name does not start with ``prefix``; returns how many still train.

    The frozen parts still run in training (the RPN's proposals and the RoI sampling feed the affordance loss),
    but without gradients their forward pass records no graph, so an iteration costs the branch's backward only.
    """
    trainable = 0
    for name, param in model.named_parameters():
        param.requires_grad_(name.startswith(prefix))
        trainable += param.numel() if param.requires_grad else 0
    if trainable == 0:
        raise ValueError(f"no parameter of the model starts with {prefix!r}: nothing would train")
    return trainable


# ---------------------------------------------------------------------------------------------- schedule
@dataclass(frozen=True)
class TrainSchedule:
    """Optimiser and augmentation settings of a training run (SGD; rates per iteration of one batch)."""

    name: str
    lr: float
    momentum: float
    weight_decay: float
    warmup: int  # iterations of linear warm-up (0: none)
    lr_steps: tuple[float, ...]  # x0.1 at each of these fractions of the run's iterations
    clip_grad: float  # gradient-norm clipping (0: none)
    color_jitter: bool  # brightness, contrast and saturation jitter besides the horizontal flip

    def replace(self, **changes: Any) -> "TrainSchedule":
        return dataclasses.replace(self, **changes)


SCHEDULES: dict[str, TrainSchedule] = {
    "paper": TrainSchedule("paper", lr=0.001, momentum=0.9, weight_decay=5e-4, warmup=0, lr_steps=(0.75,),
                           clip_grad=0.0, color_jitter=False),
    "lite": TrainSchedule("lite", lr=0.01, momentum=0.9, weight_decay=5e-4, warmup=200, lr_steps=(0.75,),
                          clip_grad=10.0, color_jitter=True),
}


def lr_factor(it: int, iters: int, warmup: int, steps: Sequence[float], gamma: float = 0.1) -> float:
    """Linear warm-up over ``warmup`` iterations, then x``gamma`` at each fraction in ``steps`` of ``iters``."""
    warm = min(1.0, (it + 1) / warmup) if warmup > 0 else 1.0
    return warm * gamma ** sum(it >= int(f * iters) for f in steps)


def plot_losses(log_path: Path, out_png: Path) -> None:
    """Plot every loss term of ``losses.jsonl`` (log scale) into ``out_png`` with the Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [json.loads(line) for line in log_path.read_text().splitlines() if line.strip()]
    if not rows:
        return
    fig, ax = plt.subplots(figsize=(8, 4.5))
    its = [r["iter"] for r in rows]
    for k in ("loss",) + LOSS_KEYS:
        ax.plot(its, [max(r[k], 1e-6) for r in rows], label=k, lw=1.5 if k == "loss" else 1.0)
    ax.set_yscale("log")
    ax.set_xlabel("iteration")
    ax.set_ylabel("loss")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out_png, dpi=100)
    plt.close(fig)


# ---------------------------------------------------------------------------------------------- loop
def train(
    model: AffordanceNet,
    dataset: Sequence[Any],
    iters: int,
    out_dir: Path | None = None,
    *,
    schedule: TrainSchedule = SCHEDULES["lite"],
    batch_size: int = 2,
    augment: bool = True,
    seed: int = 0,
    log_every: int = 10,
    ckpt_every: int = 500,
    resume: bool = False,
    init_from: Path | None = None,
    fresh: Sequence[str] = (),
    train_only: str | None = None,
    progress: bool = True,
) -> list[dict[str, float]]:
    """Run SGD for ``iters`` iterations over ``dataset`` (any sequence of ``Sample``); returns per-iteration losses.

    With ``out_dir`` it writes the log, plot and checkpoints described in the module docstring; ``resume``
    continues from ``out_dir/checkpoint.pt`` (same config required) up to ``iters`` in total. ``init_from``
    (a checkpoint of the same architecture; training-only fields such as the mask-RoI sampling may differ)
    sets the starting weights of a new run; it is ignored when resuming, whose checkpoint already holds them.
    ``fresh`` (prefixes, with ``init_from``) keeps those parameters as initialised instead of copying them;
    ``train_only`` (a prefix, e.g. :data:`AFFORDANCE_BRANCH`) freezes every other parameter.
    """
    if len(dataset) == 0:
        raise ValueError("training dataset is empty; generate data first (python -m perception.generate)")
    if fresh and init_from is None:
        raise ValueError("fresh parameters are kept fresh against --init: pass the checkpoint to start from")
    torch.manual_seed(seed)
    if train_only is not None:
        freeze_all_but(model, train_only)
    # channels-last weights put the convolutions on oneDNN's NHWC kernels: ~12% faster iterations on the CPU
    model.to(memory_format=torch.channels_last)
    params = [p for p in model.parameters() if p.requires_grad]
    opt = torch.optim.SGD(params, lr=schedule.lr, momentum=schedule.momentum, weight_decay=schedule.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda it: lr_factor(it, iters, schedule.warmup, schedule.lr_steps))
    start = 0
    log_path = ckpt_path = None
    if out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        log_path, ckpt_path = out_dir / "losses.jsonl", out_dir / "checkpoint.pt"
        if resume:
            payload = read_checkpoint(ckpt_path)
            stored, current = payload["config"], model.cfg.to_dict()
            if stored != current:
                diff = sorted(k for k in set(stored) | set(current) if stored.get(k) != current.get(k))
                shown = ", ".join(f"{k}={stored.get(k)!r} (now {current.get(k)!r})" for k in diff[:4])
                raise CheckpointError(
                    ckpt_path, f"was trained with another config: {shown}", "resume with the same --config/--min-size"
                )
            model.load_state_dict(payload["state_dict"])
            state = payload.get("training_state") or {}
            if "optimizer" in state:
                opt.load_state_dict(state["optimizer"])
                sched.load_state_dict(state["scheduler"])
            start = int(state.get("iteration", 0))
        elif log_path.exists():
            log_path.unlink()
    if init_from is not None and start == 0 and not resume:
        changed = init_weights_from(model, init_from, fresh)
        kept = [c for c in changed if c.endswith("(fresh)")]
        changed = [c for c in changed if c not in kept]
        print(f"initialised from {init_from}" + (f"; not copied one to one: {', '.join(changed)}" if changed else "")
              + (f"; {len(kept)} tensors under {', '.join(fresh)} start fresh" if kept else ""))

    def save(it: int, path: Path) -> None:
        save_checkpoint(
            path,
            model,
            metadata={"iteration": it, "dataset_size": len(dataset), "seed": seed, "lr": schedule.lr,
                      "schedule": schedule.name,
                      "init_from": None if init_from is None else str(init_from),
                      "fresh": list(fresh), "train_only": train_only},
            training_state={"optimizer": opt.state_dict(), "scheduler": sched.state_dict(), "iteration": it},
        )

    rng = np.random.default_rng([seed, start])
    order: list[int] = []
    history: list[dict[str, float]] = []
    model.train()
    bar = range(start, iters)
    if progress:
        from tqdm import tqdm

        bar = tqdm(bar, initial=start, total=iters, desc="train", dynamic_ncols=True)
    t0 = time.time()
    for it in bar:
        images, targets = [], []
        for _ in range(batch_size):
            if not order:
                order = rng.permutation(len(dataset)).tolist()
            img, tgt = to_model_inputs(dataset[order.pop()], rng, augment, schedule.color_jitter)
            images.append(img)
            targets.append(tgt)
        losses = model(images, targets)
        loss = losses["loss"]
        if not math.isfinite(float(loss.detach())):
            raise FloatingPointError(f"loss became {float(loss.detach())} at iteration {it}; lower --lr")
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if schedule.clip_grad > 0:
            torch.nn.utils.clip_grad_norm_(params, schedule.clip_grad)
        opt.step()
        sched.step()
        rec = {k: float(v.detach()) for k, v in losses.items()}
        rec.update(iter=it + 1, lr=opt.param_groups[0]["lr"], seconds=round(time.time() - t0, 2))
        history.append(rec)
        if progress:
            bar.set_postfix(loss=f"{rec['loss']:.3f}", aff=f"{rec['loss_aff']:.3f}")
        if log_path is not None and ((it + 1) % log_every == 0 or it + 1 == iters):
            with log_path.open("a") as f:
                f.write(json.dumps(rec) + "\n")
        if ckpt_path is not None and ((it + 1) % ckpt_every == 0 or it + 1 == iters):
            save(it + 1, ckpt_path)
            plot_losses(log_path, out_dir / "losses.png")
    if out_dir is not None:
        save(max(iters, start), out_dir / "model.pt")
        if log_path.exists():
            plot_losses(log_path, out_dir / "losses.png")
    model.eval()
    return history


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m perception.train", description=__doc__.split("\n")[0])
    p.add_argument("--data", type=Path, required=True, help="dataset root (IIT-AFF layout)")
    p.add_argument("--split", default="train")
    p.add_argument("--config", default="lite", choices=["lite", "paper"])
    p.add_argument("--min-size", type=int, default=None, help="shorter input side in pixels (config default)")
    p.add_argument("--max-size", type=int, default=None, help="longer side cap in pixels (config default)")
    p.add_argument("--max-mask-rois", type=int, default=None,
                   help="positive RoIs per image through the affordance branch in training (config default)")
    p.add_argument("--iters", type=int, default=20000)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--schedule", choices=sorted(SCHEDULES), default=None,
                   help="optimiser and augmentation preset (default: the --config's own)")
    p.add_argument("--lr", type=float, default=None, help="base learning rate (the schedule's)")
    p.add_argument("--warmup", type=int, default=None, help="warm-up iterations (the schedule's)")
    p.add_argument("--lr-steps", type=float, nargs="*", default=None,
                   help="fractions of --iters where the rate drops x0.1 (the schedule's)")
    p.add_argument("--batch-size", type=int, default=2)
    p.add_argument("--no-augment", action="store_true")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--log-every", type=int, default=10)
    p.add_argument("--ckpt-every", type=int, default=500)
    p.add_argument("--threads", type=int, default=0, help="torch threads (0 = torch default)")
    p.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.pt")
    p.add_argument("--init", type=Path, default=None,
                   help="start from these weights (fine-tuning: fresh optimizer and schedule)")
    p.add_argument("--mask-variant", choices=sorted(MASK_SIZE_VARIANTS), default=None,
                   help="affordance branch of the paper's mask-size study (Table III); default: the config's 244")
    p.add_argument("--fresh-branch", action="store_true",
                   help="with --init: the affordance branch starts fresh (the rest from --init)")
    p.add_argument("--train-branch-only", action="store_true",
                   help="freeze everything but the affordance branch")
    p.add_argument("--mask-roi-sampling", choices=MASK_ROI_SAMPLING, default=None,
                   help="how positives fill --max-mask-rois (config default)")
    p.add_argument("--anchor-ratios", type=float, nargs="+", default=None,
                   help="RPN anchor aspect ratios, height/width (config default 0.5 1 2); with --init the RPN's "
                        "outputs start from the checkpoint's nearest ratio")
    p.add_argument("--roi-aligned", action=argparse.BooleanOptionalAction, default=None,
                   help="RoIAlign with torchvision's half-cell correction (config default: off, the original's)")
    return p.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> None:
    args = parse_args(argv)
    from perception.dataset import AffordanceDataset, DatasetError

    if args.threads > 0:
        torch.set_num_threads(args.threads)
    if args.fresh_branch and args.init is None:
        raise SystemExit("error: --fresh-branch keeps the affordance branch fresh on --init's weights: pass --init")
    cfg = model_config(args)
    schedule = resolve_schedule(args)
    model = AffordanceNet(cfg)
    try:
        dataset = AffordanceDataset(args.data, args.split)
        hist = _run(args, model, dataset, schedule)
    except (CheckpointError, DatasetError) as e:
        raise SystemExit(f"error: {e}") from None
    if hist:
        print(f"done: {len(hist)} iterations, last loss {hist[-1]['loss']:.4f}; weights in {args.out / 'model.pt'}")


def model_config(args: argparse.Namespace) -> AffordanceNetConfig:
    """The network configuration ``--config`` names with the command line's single-field changes."""
    changes = {k: v for k, v in (("min_size", args.min_size), ("max_size", args.max_size),
                                 ("max_mask_rois_per_image", args.max_mask_rois),
                                 ("mask_roi_sampling", args.mask_roi_sampling),
                                 ("roi_aligned", args.roi_aligned),
                                 ("anchor_ratios", None if args.anchor_ratios is None else tuple(args.anchor_ratios)))
               if v is not None}
    if args.mask_variant is not None:
        changes.update(MASK_SIZE_VARIANTS[args.mask_variant])
    return get_config(args.config, **changes)


def resolve_schedule(args: argparse.Namespace) -> TrainSchedule:
    """The schedule ``--schedule`` names (default: the one named like ``--config``) with the single-field
    overrides; warns on stderr when the paper configuration trains on anything but the paper's schedule."""
    schedule = SCHEDULES[args.schedule or args.config]
    overrides = {k: v for k, v in (("lr", args.lr), ("warmup", args.warmup),
                                   ("lr_steps", None if args.lr_steps is None else tuple(args.lr_steps)))
                 if v is not None and v != getattr(schedule, k)}
    if overrides:
        schedule = schedule.replace(name=f"{schedule.name}+overrides", **overrides)
    if args.config == "paper" and schedule != SCHEDULES["paper"]:
        print(f"warning: --config paper trains on schedule '{schedule.name}' ({overrides or 'lite preset'}), not "
              "the paper's; results are not the paper's recipe", file=sys.stderr)
    return schedule


def _run(args: argparse.Namespace, model: AffordanceNet, dataset: Any,
         schedule: TrainSchedule) -> list[dict[str, float]]:
    return train(
        model,
        dataset,
        args.iters,
        args.out,
        schedule=schedule,
        batch_size=args.batch_size,
        augment=not args.no_augment,
        seed=args.seed,
        log_every=args.log_every,
        ckpt_every=args.ckpt_every,
        resume=args.resume,
        init_from=args.init,
        fresh=(AFFORDANCE_BRANCH,) if args.fresh_branch else (),
        train_only=AFFORDANCE_BRANCH if args.train_branch_only else None,
    )


if __name__ == "__main__":
    main()
