"""Oracle success rate over seeded episodes, with per-seed outcomes and a summary of the controller's figures.

    python -m pour.evaluate_oracle --seeds 0-49 [--workers 2] [--json report.json]
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor

import numpy as np


def _run(seed: int) -> dict:
    from pour.episode import run_episode

    return run_episode(seed, perception="oracle").to_dict()


def parse_seeds(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out += list(range(int(lo), int(hi or lo) + 1))
    return out


def summarize(results: list[dict]) -> dict:
    ok = [r for r in results if r["success"]]
    track = [r["tracking"] for r in results if r["tracking"]]
    ik = [r["ik_time_ms"] for r in results if r["ik_time_ms"].get("count", 0) > 0]

    def nanmean(key: str, rows: list[dict]) -> float:
        vals = [row[key] for row in rows if np.isfinite(row.get(key, np.nan))]
        return float(np.mean(vals)) if vals else float("nan")

    def nanmax(key: str, rows: list[dict]) -> float:
        vals = [row[key] for row in rows if np.isfinite(row.get(key, np.nan))]
        return float(np.max(vals)) if vals else float("nan")

    return {
        "episodes": len(results),
        "success_rate": len(ok) / max(len(results), 1),
        "mean_poured_fraction_of_successes": float(np.mean([r["poured_fraction"] for r in ok])) if ok else 0.0,
        "failure_reasons": dict(Counter(r["failure_reason"] for r in results if not r["success"])),
        "tracking_moving_pos_mean_mm": 1e3 * nanmean("moving_pos_mean_m", track),
        "tracking_moving_pos_max_mm": 1e3 * nanmax("moving_pos_max_m", track),
        "tracking_rest_pos_mean_mm": 1e3 * nanmean("rest_pos_mean_m", track),
        "tracking_rest_pos_max_mm": 1e3 * nanmax("rest_pos_max_m", track),
        "ik_step_mean_ms": nanmean("mean_ms", ik),
        "ik_step_p95_ms": nanmean("p95_ms", ik),
        "mean_wall_time_s": float(np.mean([r["wall_time"] for r in results])),
    }


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0-49", help="e.g. 0-49 or 0,3,7-9")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--json", default=None, help="write per-seed outcomes and the summary here")
    args = ap.parse_args(argv)
    seeds = parse_seeds(args.seeds)
    t0 = time.perf_counter()
    results = []
    with ProcessPoolExecutor(args.workers) if args.workers > 1 else _Serial() as pool:
        for seed, r in zip(seeds, pool.map(_run, seeds)):
            results.append(r)
            tr = r["tracking"]
            print(f"seed {seed:3d} {r['target']:5s} success={r['success']!s:5s} poured={r['poured_fraction']:.2f} "
                  f"spilled={r['spilled_fraction']:.2f} reason={r['failure_reason']} {r['failure_detail'][:90]} "
                  f"track_mov_max={1e3 * tr.get('moving_pos_max_m', float('nan')):.1f}mm "
                  f"wall={r['wall_time']:.1f}s", flush=True)
    summary = summarize(results)
    summary["total_wall_s"] = time.perf_counter() - t0
    print(json.dumps(summary, indent=2))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"summary": summary, "episodes": results}, f, indent=1, default=float)
    return summary


class _Serial:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    @staticmethod
    def map(fn, items):
        return map(fn, items)


if __name__ == "__main__":
    main()
