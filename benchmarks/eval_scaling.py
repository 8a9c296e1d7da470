"""Evaluation throughput: episodes per hour with 1 and 2 workers on the same seeds, and the ratio.

    python benchmarks/eval_scaling.py [--episodes 8] [--perception oracle] [--workers 1 2] [--first-seed 0]

Each worker count runs `pour.evaluate.run_evaluation` on the same seeded `EpisodeJob`s into its own temporary
results file (so nothing is skipped as already done), and the whole call is timed: with 1 worker the episodes run
in this process, with more in a spawned process pool whose start-up (imports, EGL contexts) is part of the cost.
`episode_wall_s` is the sum of the episodes' own wall times (from the records), the work without the pool's
overhead. Episodes differ in length, so with few of them the 2-worker run waits on its longest share: use an
even number of episodes, and more than 2 for a ratio worth quoting. Figures taken under load (other processes competing for
the cores) say little about scaling: the second worker has no free core to run on.

Prints a table and writes JSON to benchmarks/results/eval_scaling.json.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from benchmarks._common import RESULTS, load_average, machine, under_load, write_json


def throughput(jobs, workers: int) -> dict:
    from pour.evaluate import run_evaluation

    load0 = load_average()
    with tempfile.TemporaryDirectory(prefix="eval_scaling_") as tmp:
        t0 = time.perf_counter()
        records = run_evaluation(jobs, Path(tmp) / "results.jsonl", workers=workers, progress=False)
        wall = time.perf_counter() - t0
    ok = sum(1 for r in records if r.get("success"))
    errors = [r for r in records if r.get("failure_reason") == "error"]
    return {
        "workers": workers,
        "episodes": len(records),
        "successes": ok,
        "errors": len(errors),
        "wall_s": round(wall, 2),
        "episodes_per_hour": round(3600 * len(records) / wall, 1),
        "episode_wall_s": round(sum(float(r.get("wall_time", 0.0)) for r in records), 2),
        "per_episode_wall_s": {str(r["seed"]): round(float(r.get("wall_time", 0.0)), 2) for r in records},
        "outcomes": {str(r["seed"]): ("success" if r.get("success") else r.get("failure_reason")) for r in records},
        "poured_fractions": {str(r["seed"]): round(float(r.get("poured_fraction", 0.0)), 4) for r in records},
        "load_average_start": load0,
        "under_load": under_load(load0),
        **({"first_error": str(errors[0].get("failure_detail", ""))[:500]} if errors else {}),
    }


def main() -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", type=int, default=8, help="episodes per worker count (the same seeds each time)")
    p.add_argument("--first-seed", type=int, default=0)
    p.add_argument("--perception", choices=("oracle", "affordancenet"), default="oracle")
    p.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    p.add_argument("--out", type=Path, default=RESULTS / "eval_scaling.json")
    args = p.parse_args()
    if args.episodes < 1 or min(args.workers) < 1:
        p.error("--episodes and --workers must be >= 1")

    from pour.evaluate import EpisodeJob

    jobs = [EpisodeJob(seed=s, perception=args.perception)
            for s in range(args.first_seed, args.first_seed + args.episodes)]
    results: dict = {"benchmark": "eval_scaling", "machine": machine(), "perception": args.perception,
                     "seeds": [j.seed for j in jobs], "runs": {}}
    print(f"{args.episodes} {args.perception} episodes (seeds {results['seeds']}) with workers {args.workers}; "
          f"load {results['machine']['load_average_start']} on {results['machine']['cores']} CPUs", flush=True)
    for w in args.workers:
        r = throughput(jobs, w)
        results["runs"][str(w)] = r
        print(f"  {w} worker(s): {r['wall_s']:.1f} s, {r['episodes_per_hour']:.0f} episodes/h", flush=True)

    base = results["runs"][str(args.workers[0])]
    results["ratio_to_first"] = {k: round(v["episodes_per_hour"] / base["episodes_per_hour"], 2)
                                 for k, v in results["runs"].items()}
    if "1" in results["runs"] and "2" in results["runs"]:
        results["ratio_2_over_1"] = round(results["runs"]["2"]["episodes_per_hour"]
                                          / results["runs"]["1"]["episodes_per_hour"], 2)
    same = len({tuple(sorted(v["outcomes"].items())) for v in results["runs"].values()}) == 1
    results["same_outcomes_across_worker_counts"] = same

    print(f"\n{'workers':>7}{'episodes':>10}{'ok':>4}{'wall s':>9}{'ep wall s':>11}{'ep/hour':>9}{'ratio':>7}"
          f"{'load1':>7}")
    for k, v in results["runs"].items():
        print(f"{k:>7}{v['episodes']:>10}{v['successes']:>4}{v['wall_s']:>9.1f}{v['episode_wall_s']:>11.1f}"
              f"{v['episodes_per_hour']:>9.0f}{results['ratio_to_first'][k]:>7.2f}"
              f"{(v['load_average_start'] or [float('nan')])[0]:>7.2f}")
    if not same:
        print("WARNING: outcomes differ between worker counts (determinism broken?)")
    if any(v["under_load"] for v in results["runs"].values()):
        print("NOTE: measured under load; the scaling ratio is not meaningful while other processes use the cores")
    write_json(args.out.name, results, args.out)
    return results


if __name__ == "__main__":
    main()
