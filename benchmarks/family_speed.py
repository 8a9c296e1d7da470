"""Episode speed by object family set: the mesh families against the primitives, in one invocation.

    python benchmarks/family_speed.py [--episodes 4] [--perception oracle] [--awake]

Runs the same seeds (0 .. N-1) without recording for each family set in turn, in this one process (after one
untimed warm-up episode per set, so the parsed kitchen and the IK reduction are cached for all alike), and
prints each set's real-time factor (simulated seconds per wall second, summed over its episodes) and its ratio to
the `primitives` set measured in the same run. `--awake` also runs every set with sleeping turned off
(`physics.sleep_tolerance: null`, the physics before it was on), episode by episode alternating with the scene's
own settings so that both see the same machine, and prints the speed-up. Writes
benchmarks/results/family_speed.json.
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
    p.add_argument("--awake", action="store_true", help="also run with sleeping off, alternating, and compare")
    args = p.parse_args()

    import dataclasses

    from pour.episode import run_episode
    from sim import KitchenSim, TaskConfig

    config = TaskConfig.load()
    variants = {"": config}
    if args.awake:
        variants["awake"] = dataclasses.replace(config, physics=dataclasses.replace(config.physics,
                                                                                    sleep_tolerance=None))
    results: dict = {"machine": machine(), "episodes": args.episodes, "perception": args.perception,
                     "sleep_tolerance": config.physics.sleep_tolerance, "sets": {}}
    for family_set in SETS:
        sims = {name: KitchenSim(cfg, family_set=family_set) for name, cfg in variants.items()}
        totals = {name: [0.0, 0.0, 0] for name in variants}  # simulated s, wall s, successes
        for name, sim in sims.items():  # warm-up, a seed outside the timed ones
            run_episode(args.episodes, perception=args.perception, sim=sim)
        for seed in range(args.episodes):
            for name, sim in sims.items():
                start = time.perf_counter()
                outcome = run_episode(seed, perception=args.perception, sim=sim)
                totals[name][1] += time.perf_counter() - start
                totals[name][0] += float(sim.data.time)
                totals[name][2] += int(outcome.success)
        for name, (sim_s, wall_s, ok) in totals.items():
            key = family_set if not name else f"{family_set} ({name})"
            results["sets"][key] = {"simulated_s": round(sim_s, 2), "wall_s": round(wall_s, 2),
                                    "real_time_factor": round(sim_s / wall_s, 2), "successes": ok}
    base = results["sets"]["primitives"]["real_time_factor"]
    print(f"{'set':<20s} {'sim s':>8s} {'wall s':>8s} {'RTF':>6s} {'vs primitives':>14s} {'successes':>10s}")
    for family_set, r in results["sets"].items():
        r["ratio_to_primitives"] = round(r["real_time_factor"] / base, 3)
        print(f"{family_set:<20s} {r['simulated_s']:8.1f} {r['wall_s']:8.1f} {r['real_time_factor']:6.2f} "
              f"{r['ratio_to_primitives']:14.3f} {r['successes']:>10d}")
    if args.awake:
        for family_set in SETS:
            ratio = results["sets"][family_set]["real_time_factor"] / \
                results["sets"][f"{family_set} (awake)"]["real_time_factor"]
            results["sets"][family_set]["speedup_over_awake"] = round(ratio, 3)
            print(f"{family_set}: sleeping {ratio:.2f}x the speed of awake physics")
    write_json("family_speed.json", results)
    return results


if __name__ == "__main__":
    main()
