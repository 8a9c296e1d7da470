"""Render a labelled synthetic dataset from randomised kitchen scenes, in the public IIT-AFF layout.

    python -m perception.generate --out data/kitchen_aff --train 1200 --val 100 --test 200 --test-novel 150 \
        --workers 2

Each sample is one seeded scene seen from the scene camera: RGB, per-pixel affordance labels, object boxes and
instance masks, all from the simulator's ground-truth segmentation. Splits come from disjoint seed ranges
(`SPLIT_SEED_BASE`), far from the seeds that episodes use (0 .. 99 999), so no test scene is a training scene.
`train`, `val` and `test` show the `train` object families; `test_novel` shows only the `novel` families, which
no training image contains; `test_primitives` the hand-built primitive shapes (the same scenes as v6's test
split). `--train-assets N` adds N scenes of LIBERO's `assets_train` models to the train split (their own seeds);
`test_assets` and `test_assets_novel` show the `assets_train` and the held-out `assets_novel` models. The network
trained on this data only ever sees the RGB image.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from commandline.exit_codes import ExitCode
from perception.dataset import Sample, write_meta, write_sample
from scenes import DEFAULT_TASK_CONFIG
from sim.families import FamilySet
from strict_config import add_config_arguments

# test_primitives shares v6's test seeds: its images are exactly that test split's.
SPLIT_SEED_BASE = {"train": 1_000_000, "val": 2_000_000, "test": 3_000_000, "test_novel": 4_000_000,
                   "test_primitives": 3_000_000, "train_assets": 6_000_000, "test_assets": 7_000_000,
                   "test_assets_novel": 8_000_000}
SPLIT_FAMILY_SET = {"train": FamilySet.TRAIN, "val": FamilySet.TRAIN, "test": FamilySet.TRAIN,
                    "test_novel": FamilySet.NOVEL, "test_primitives": FamilySet.PRIMITIVES,
                    "train_assets": FamilySet.ASSETS_TRAIN, "test_assets": FamilySet.ASSETS_TRAIN,
                    "test_assets_novel": FamilySet.ASSETS_NOVEL}
# train_assets' images (LIBERO's assets_train models) go into the train folder: one training split of both
SPLIT_FOLDER = {"train_assets": "train"}

_worker_sims: dict = {}


def sample_from_sim(sim, sample_id: str) -> Sample:
    """Render the scene camera of a reset `KitchenSim` into a dataset `Sample` (instance i + 1 = box i)."""
    frame = sim.render()
    labels = frame.labels
    instance_masks = np.zeros(labels.instance_map.shape, dtype=np.uint8)
    for i, instance_id in enumerate(labels.box_instance_ids):
        instance_masks[labels.instance_map == instance_id] = i + 1
    # Pixels of objects too small to get a box carry no affordance either (they are not annotated objects).
    affordance_map = np.where(np.isin(labels.instance_map, labels.box_instance_ids), labels.affordance_map, 0)
    return Sample(
        sample_id=sample_id,
        image=frame.rgb,
        boxes=labels.boxes.astype(np.float32),
        labels=labels.box_classes.astype(np.int64),
        affordance_map=affordance_map.astype(np.uint8),
        instance_masks=instance_masks,
    )


def _render_one(job: tuple[str, int, str, str | None, tuple[str, ...]]) -> tuple[str, int]:
    split, seed, root, config, overrides = job
    family_set = SPLIT_FAMILY_SET[split]
    folder = SPLIT_FOLDER.get(split, split)
    key = (family_set, config, overrides)
    if key not in _worker_sims:
        from sim import KitchenSim, TaskConfig

        _worker_sims[key] = KitchenSim(TaskConfig.load(config, overrides), family_set=family_set)
    sim = _worker_sims[key]
    sim.reset(seed)
    sample = sample_from_sim(sim, f"{seed:08d}")
    write_sample(Path(root), folder, sample)
    return split, len(sample.labels)


def generate(out: Path, counts: dict[str, int], workers: int = 1,
             seed_base: dict[str, int] | None = None, config: Path | None = None,
             overrides: tuple[str, ...] = ()) -> dict[str, float]:
    """Write `counts[split]` samples per split under `out`; returns images per second. Existing samples are kept
    (a rerun continues where an interrupted one stopped).

    `seed_base`: first seed per split where it differs from `SPLIT_SEED_BASE` (e.g. `{"test": 5_000_000}` for
    scenes that no shipped model has seen); sample ids are the seeds. `config` / `overrides`: the scene file
    (default the shipped one) and its `key.path=value` overrides; a bad one raises `sim.SceneConfigError`
    before any image."""
    from sim import TaskConfig

    scene = TaskConfig.load(config, overrides).source
    bases = {**SPLIT_SEED_BASE, **(seed_base or {})}
    jobs = []
    for split, n in counts.items():
        for k in range(n):
            seed = bases[split] + k
            if not (out / SPLIT_FOLDER.get(split, split) / "rgb" / f"{seed:08d}.png").exists():
                jobs.append((split, seed, str(out), str(config) if config else None, tuple(overrides)))
    start = time.perf_counter()
    done = 0
    if jobs:
        ctx = mp.get_context("spawn")  # a fresh EGL context per worker process
        pool = ctx.Pool(workers) if workers > 1 else None
        results = pool.imap_unordered(_render_one, jobs) if pool else map(_render_one, jobs)
        with tqdm(total=len(jobs), desc="rendering", unit="img") as bar:
            for _ in results:
                done += 1
                bar.update(1)
        if pool:
            pool.close()
            pool.join()
    elapsed = time.perf_counter() - start
    rate = done / elapsed if elapsed > 0 else 0.0
    for split, n in counts.items():
        if n > 0 and split not in SPLIT_FOLDER:  # a split asked for zero images gets no folder
            meta = {"generator": "perception.generate", "seed_base": bases[split], "count": n,
                    "camera": "scene_camera", "object_families": SPLIT_FAMILY_SET[split].value,
                    "scene": scene.describe(), "scene_sha256": scene.sha256}
            mixed = {m: {"count": counts[m], "seed_base": bases[m], "object_families": SPLIT_FAMILY_SET[m].value}
                     for m, folder in SPLIT_FOLDER.items() if folder == split and counts.get(m, 0) > 0}
            if mixed:
                meta["mixed_in"] = mixed
            write_meta(out, split, meta)
    print(f"wrote {done} new images in {elapsed:.1f} s ({rate:.2f} images/s with {workers} worker(s)) to {out}")
    return {"images": done, "seconds": elapsed, "images_per_second": rate}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("data/kitchen_aff"), help="dataset root")
    parser.add_argument("--train", type=int, default=1200, help="number of training images")
    parser.add_argument("--val", type=int, default=100, help="number of validation images")
    parser.add_argument("--test", type=int, default=200, help="number of test images")
    parser.add_argument("--test-novel", type=int, default=0,
                        help="number of test images of the novel object families (split test_novel)")
    parser.add_argument("--test-primitives", type=int, default=0,
                        help="number of test images of the primitive shapes (split test_primitives)")
    parser.add_argument("--train-assets", type=int, default=0,
                        help="training images of LIBERO's assets_train models, written into the train split "
                             "(pip install -e '.[assets]')")
    parser.add_argument("--test-assets", type=int, default=0,
                        help="test images of the assets_train models (split test_assets, other seeds)")
    parser.add_argument("--test-assets-novel", type=int, default=0,
                        help="test images of the held-out assets_novel models (split test_assets_novel)")
    parser.add_argument("--workers", type=int, default=1, help="rendering processes")
    parser.add_argument("--seed-base", action="append", default=[], metavar="SPLIT=SEED",
                        help="first seed of a split instead of the default "
                             f"({', '.join(f'{k} {v}' for k, v in SPLIT_SEED_BASE.items())}); repeatable. "
                             "Pick a range no model was trained or validated on, e.g. test=5000000")
    add_config_arguments(parser, DEFAULT_TASK_CONFIG)
    args = parser.parse_args(argv)
    for name in ("train", "val", "test", "test_novel", "test_primitives", "train_assets", "test_assets",
                 "test_assets_novel", "workers"):
        if getattr(args, name) < (1 if name == "workers" else 0):
            parser.error(f"--{name.replace('_', '-')} must be {'>= 1' if name == 'workers' else '>= 0'}")
    seed_base = {}
    for item in args.seed_base:
        split, _, seed = item.partition("=")
        if split not in SPLIT_SEED_BASE or not seed.isdigit():
            parser.error(f"--seed-base {item!r}: write SPLIT=SEED with SPLIT one of {list(SPLIT_SEED_BASE)} and "
                         "SEED a non-negative integer, e.g. --seed-base test=5000000")
        seed_base[split] = int(seed)
    from sim import SceneConfigError

    try:
        generate(args.out, {"train": args.train, "val": args.val, "test": args.test, "test_novel": args.test_novel,
                            "test_primitives": args.test_primitives, "train_assets": args.train_assets,
                            "test_assets": args.test_assets, "test_assets_novel": args.test_assets_novel},
                 workers=args.workers, seed_base=seed_base, config=args.config, overrides=tuple(args.overrides))
    except SceneConfigError as err:
        print(f"perception.generate: error: {err}", file=sys.stderr)
        sys.exit(ExitCode.USAGE)


if __name__ == "__main__":
    main()
