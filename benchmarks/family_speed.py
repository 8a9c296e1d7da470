"""Episode speed by object family set: each set against a baseline set, in one invocation.

    python benchmarks/family_speed.py [--episodes 4] [--perception oracle] [--sets primitives train novel]
                                      [--baseline primitives] [--awake]

Runs the same seeds (0 .. N-1) without recording for every family set, seed by seed taking the sets in turn so
that a slow spell of the machine falls on all of them, in this one process (after one untimed warm-up episode
per set, so the parsed kitchen and the IK reduction are cached for all alike), and prints each set's wall
seconds per episode, its real-time factor (simulated seconds per wall second, summed over its episodes) and both
as ratios to the `--baseline` set measured in the same run (`--sets train assets_train assets_novel --baseline
train`: the imported objects against the project's own). `--awake` also runs every set with sleeping turned off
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
    p.add_argument("--sets", nargs="+", default=list(SETS), help=f"family sets to run (default {' '.join(SETS)})")
    p.add_argument("--baseline", default=None, help="the set the ratios are to (default: the first of --sets)")
    args = p.parse_args()
    baseline = args.baseline or args.sets[0]
    if baseline not in args.sets:
        p.error(f"--baseline {baseline} is not one of --sets {' '.join(args.sets)}; add it to --sets")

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
    sims = {(family_set, name): KitchenSim(cfg, family_set=family_set)
            for family_set in args.sets for name, cfg in variants.items()}
    totals = {key: [0.0, 0.0, 0] for key in sims}  # simulated s, wall s, successes
    for sim in sims.values():  # warm-up, a seed outside the timed ones
        run_episode(args.episodes, perception=args.perception, sim=sim)
    for seed in range(args.episodes):
        for key, sim in sims.items():
            start = time.perf_counter()
            outcome = run_episode(seed, perception=args.perception, sim=sim)
            totals[key][1] += time.perf_counter() - start
            totals[key][0] += float(sim.data.time)
            totals[key][2] += int(outcome.success)
    for (family_set, name), (sim_s, wall_s, ok) in totals.items():
        key = family_set if not name else f"{family_set} ({name})"
        results["sets"][key] = {"simulated_s": round(sim_s, 2), "wall_s": round(wall_s, 2),
                                "wall_s_per_episode": round(wall_s / args.episodes, 2),
                                "real_time_factor": round(sim_s / wall_s, 2), "successes": ok}
    results["baseline"] = baseline
    base = results["sets"][baseline]
    print(f"{'set':<20s} {'sim s':>8s} {'wall s':>8s} {'s/episode':>10s} {'RTF':>6s} {'RTF ratio':>10s} "
          f"{'wall ratio':>10s} {'successes':>10s}   (ratios to {baseline})")
    for family_set, r in results["sets"].items():
        r["rtf_ratio_to_baseline"] = round(r["real_time_factor"] / base["real_time_factor"], 3)
        r["wall_per_episode_ratio_to_baseline"] = round(r["wall_s_per_episode"] / base["wall_s_per_episode"], 3)
        print(f"{family_set:<20s} {r['simulated_s']:8.1f} {r['wall_s']:8.1f} {r['wall_s_per_episode']:10.2f} "
              f"{r['real_time_factor']:6.2f} {r['rtf_ratio_to_baseline']:10.3f} "
              f"{r['wall_per_episode_ratio_to_baseline']:10.3f} {r['successes']:>10d}")
    if args.awake:
        for family_set in args.sets:
            ratio = results["sets"][family_set]["real_time_factor"] / \
                results["sets"][f"{family_set} (awake)"]["real_time_factor"]
            results["sets"][family_set]["speedup_over_awake"] = round(ratio, 3)
            print(f"{family_set}: sleeping {ratio:.2f}x the speed of awake physics")
    write_json("family_speed.json", results)
    return results


if __name__ == "__main__":
    main()
