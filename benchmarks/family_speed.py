"""Episode speed by object family set: the mesh families against the primitives, in one invocation.

    python benchmarks/family_speed.py [--episodes 4] [--perception oracle]

Runs the same seeds (0 .. N-1) without recording for each family set in turn, in this one process (after one
untimed warm-up episode per set, so the parsed kitchen and the IK reduction are cached for all alike), and
prints each set's real-time factor (simulated seconds per wall second, summed over its episodes) and its ratio to
the `primitives` set measured in the same run. Writes benchmarks/results/family_speed.json.
"""

from __future__ import annotations

import argparse
import time

from benchmarks._common import machine, write_json

SETS = ("primitives", "train", "novel")


def main() -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", type=int, default=4, help="seeded episodes per family set (default 4)")
    p.add_argument("--perception", choices=("oracle", "affordancenet"), default="oracle")
    args = p.parse_args()

    from pour.episode import run_episode
    from sim import KitchenSim

    results: dict = {"machine": machine(), "episodes": args.episodes, "perception": args.perception, "sets": {}}
    for family_set in SETS:
        sim = KitchenSim(family_set=family_set)
        run_episode(args.episodes, perception=args.perception, sim=sim)  # warm-up, a seed outside the timed ones
        sim_s = wall_s = 0.0
        outcomes = []
        for seed in range(args.episodes):
            start = time.perf_counter()
            outcome = run_episode(seed, perception=args.perception, sim=sim)
            wall_s += time.perf_counter() - start
            sim_s += float(sim.data.time)
            outcomes.append(outcome.success)
        results["sets"][family_set] = {"simulated_s": round(sim_s, 2), "wall_s": round(wall_s, 2),
                                       "real_time_factor": round(sim_s / wall_s, 2), "successes": sum(outcomes)}
    base = results["sets"]["primitives"]["real_time_factor"]
    print(f"{'set':<11s} {'sim s':>8s} {'wall s':>8s} {'RTF':>6s} {'vs primitives':>14s}")
    for family_set, r in results["sets"].items():
        r["ratio_to_primitives"] = round(r["real_time_factor"] / base, 3)
        print(f"{family_set:<11s} {r['simulated_s']:8.1f} {r['wall_s']:8.1f} {r['real_time_factor']:6.2f} "
              f"{r['ratio_to_primitives']:14.3f}")
    write_json("family_speed.json", results)
    return results


if __name__ == "__main__":
    main()
