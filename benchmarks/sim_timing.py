"""Render times at 640x480 (RGB, depth, labels) and the physics real-time factor, with and without the liquid.

    python benchmarks/sim_timing.py [--seed 0] [--repeats 10] [--seconds 5]

Prints a table and writes JSON to benchmarks/results/sim_timing.json.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from sim import KitchenSim, TaskConfig


def _median_ms(fn, repeats: int) -> tuple[float, float]:
    fn()  # warm-up (first render compiles shaders and uploads textures)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1000)
    return statistics.median(times), (max(times) - min(times))


def physics_rtf(sim: KitchenSim, seconds: float) -> float:
    steps = int(seconds / sim.model.opt.timestep)
    t0 = time.perf_counter()
    sim.step(steps)
    return seconds / (time.perf_counter() - t0)


def main() -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--seconds", type=float, default=5.0, help="simulated seconds for the physics RTF")
    args = parser.parse_args()

    sim = KitchenSim(target="bowl")
    sim.reset(args.seed)
    results = {"machine": f"{platform.node()} {platform.processor() or platform.machine()}", "seed": args.seed}
    for name, kwargs in {"rgb": dict(rgb=True, depth=False, labels=False),
                         "depth": dict(rgb=False, depth=True, labels=False),
                         "labels": dict(rgb=False, depth=False, labels=True),
                         "rgb+depth+labels": dict(rgb=True, depth=True, labels=True)}.items():
        med, spread = _median_ms(lambda: sim.render(**kwargs), args.repeats)
        results[f"render_{name}_ms"] = round(med, 1)
        results[f"render_{name}_spread_ms"] = round(spread, 1)
    results["physics_rtf_with_liquid"] = round(physics_rtf(sim, args.seconds), 2)
    results["contacts_with_liquid"] = int(sim.data.ncon)

    cfg = TaskConfig.load()
    from dataclasses import replace

    dry = KitchenSim(replace(cfg, liquid=replace(cfg.liquid, particle_count=0)), target="bowl")
    dry.reset(args.seed)
    results["physics_rtf_without_liquid"] = round(physics_rtf(dry, args.seconds), 2)
    results["ratio_liquid_cost"] = round(results["physics_rtf_without_liquid"] / results["physics_rtf_with_liquid"], 2)
    t0 = time.perf_counter()
    sim.reset(args.seed + 1)
    results["reset_s"] = round(time.perf_counter() - t0, 2)

    for key, value in results.items():
        print(f"{key:32s} {value}")
    out = Path(__file__).parent / "results" / "sim_timing.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(results, indent=2))
    return results


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()
