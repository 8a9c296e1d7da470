"""Data and training throughput: labelled images per second from the synthetic generator with 1 and 2 workers,
and AffordanceNet `lite` training iterations per second.

    python benchmarks/data_and_training.py [--images 6] [--workers 1 2] [--train-iters 5] [--threads 2]
                                           [--skip-training]

Images: `perception.generate.generate` writes `--images` training samples (the same seeds for every worker count)
into a fresh temporary directory per run; the rate is the generator's own (rendering + labels + PNG writing,
process-pool start-up included for more than one worker). Training: `training_speed` from
benchmarks/perception_latency.py (batch 2 of 640x480 synthetic samples, two warm-up iterations first), with
`torch.set_num_threads(--threads)`. Figures taken while other processes load the CPUs are marked `under_load`.

Prints a table and writes JSON to benchmarks/results/data_and_training.json.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from benchmarks._common import RESULTS, load_average, machine, under_load, write_json


def main() -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--images", type=int, default=6, help="images per worker count")
    p.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    p.add_argument("--train-iters", type=int, default=5, help="timed training iterations (after 2 warm-up)")
    p.add_argument("--threads", type=int, default=2, help="torch threads for training")
    p.add_argument("--skip-training", action="store_true")
    p.add_argument("--out", type=Path, default=RESULTS / "data_and_training.json")
    args = p.parse_args()
    if args.images < 1 or min(args.workers) < 1:
        p.error("--images and --workers must be >= 1")

    if not args.skip_training:
        # torch and torchvision first: loading torchvision's C extension after an EGL (Mesa llvmpipe) context
        # exists in the process segfaults, and the 1-worker generator renders in this process.
        import torch
        from perception_latency import training_speed
    from perception.generate import generate

    results: dict = {"benchmark": "data_and_training", "machine": machine(), "generation": {}}
    print(f"load {results['machine']['load_average_start']} on {results['machine']['cores']} CPUs", flush=True)
    for w in args.workers:
        load0 = load_average()
        with tempfile.TemporaryDirectory(prefix="gen_bench_") as tmp:
            r = generate(Path(tmp) / "data", {"train": args.images}, workers=w)
            written = sorted((Path(tmp) / "data" / "train" / "rgb").glob("*.png"))
        results["generation"][str(w)] = {"workers": w, "images": int(r["images"]), "seconds": round(r["seconds"], 2),
                                         "images_per_s": round(r["images_per_second"], 3),
                                         "files_written": len(written), "load_average_start": load0,
                                         "under_load": under_load(load0)}
    gen = results["generation"]
    base = gen[str(args.workers[0])]["images_per_s"]
    results["generation_ratio_to_first"] = {k: round(v["images_per_s"] / base, 2) if base else None
                                            for k, v in gen.items()}

    if not args.skip_training:
        torch.set_num_threads(args.threads)
        load0 = load_average()
        print(f"training lite for {args.train_iters} iterations ({torch.get_num_threads()} threads) ...", flush=True)
        tr = training_speed(args.train_iters)
        tr.update(threads=torch.get_num_threads(), load_average_start=load0, under_load=under_load(load0))
        results["training"] = tr

    print(f"\n{'workers':>7}{'images':>8}{'seconds':>9}{'images/s':>10}{'ratio':>7}{'load1':>7}")
    for k, v in gen.items():
        print(f"{k:>7}{v['images']:>8}{v['seconds']:>9.1f}{v['images_per_s']:>10.3f}"
              f"{results['generation_ratio_to_first'][k] or float('nan'):>7.2f}"
              f"{(v['load_average_start'] or [float('nan')])[0]:>7.2f}")
    if "training" in results:
        tr = results["training"]
        print(f"\nlite training, batch {tr['batch_size']} of 640x480, {tr['threads']} threads: "
              f"{tr['iters_per_s']:.3f} it/s (median {tr['s_per_iter']['median_s']:.2f} s/it over "
              f"{tr['iterations']} iterations)")
    if results["machine"]["under_load"]:
        print(f"NOTE: measured under load (load average {results['machine']['load_average_start']})")
    write_json(args.out.name, results, args.out)
    return results


if __name__ == "__main__":
    main()
