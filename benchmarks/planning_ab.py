"""Free-space motions planned in joint space (the YAML's `planning.enabled`) against the straight lines, on the
same seeds in the same process.

    python benchmarks/planning_ab.py --objects train --seed 20000 --episodes 20 [--perception oracle]

Each seed runs twice, planning off then on (the order alternates from seed to seed, so that a drift of the
shared machine's speed weighs on both alike). Per side: successes, `ik_infeasible` and `planning_failed`
counts, the approach's and the return's simulated time (mean over the episodes that ran them), the whole
episode's simulated time, the planned joint paths' tracking error (the largest joint's error at the end of each
control period, rad: mean over the samples and the episodes' maxima; the minimum-jerk joint lines' is not kept,
so the side without planning has none) and the tool's tracking error in the differential-IK
moves (m), the wall time and the CPU time (this process's) per episode and the planning time in it; then the
seeds whose outcome differs. Writes
JSON to benchmarks/results/planning_ab.json or `--out` (after every seed the runs so far, marked `partial`).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
from benchmarks._common import machine, write_json  # noqa: E402


def _side(records: list[dict]) -> dict:
    def mean(values):
        values = [v for v in values if v is not None and np.isfinite(v)]
        return round(float(np.mean(values)), 4) if values else None

    reasons = [r["failure_reason"] for r in records]
    return {
        "episodes": len(records),
        "successes": sum(r["success"] for r in records),
        "ik_infeasible": reasons.count("ik_infeasible"),
        "planning_failed": reasons.count("planning_failed"),
        "failures": {k: reasons.count(k) for k in sorted({x for x in reasons if x})},
        "approach_s": mean([r["phase_times"].get("approach") for r in records]),
        "return_s": mean([r["phase_times"].get("return") for r in records]),
        "episode_sim_s": mean([sum(r["phase_times"].values()) for r in records]),
        "joint_tracking_mean_rad": mean([r["tracking"].get("joint_moving_mean_rad") for r in records]),
        "joint_tracking_max_rad": mean([r["tracking"].get("joint_moving_max_rad") for r in records]),
        "tool_tracking_mean_m": mean([r["tracking"].get("moving_pos_mean_m") for r in records]),
        "wall_s": mean([r["wall_time"] for r in records]),
        "cpu_s": mean([r["cpu_time"] for r in records]),
        "planning_s": mean([sum(m["planning_time_s"] for m in r["planned_motions"]) for r in records]),
    }


def control_params_by_planning() -> dict:
    """The scene YAML's control parameters with `planning.enabled` False and True (the keys)."""
    from pour.scene import load_control_params
    from sim import TaskConfig

    base = load_control_params(TaskConfig.load())
    return {on: dataclasses.replace(base, planning=dataclasses.replace(base.planning, enabled=on))
            for on in (False, True)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--objects", default="train", choices=["train", "novel", "primitives"])
    ap.add_argument("--perception", default="oracle", choices=["oracle", "affordancenet"])
    ap.add_argument("--seed", type=int, default=20000)
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)

    from pour.episode import run_episode

    params = control_params_by_planning()
    records: dict[bool, list[dict]] = {False: [], True: []}
    seeds = list(range(args.seed, args.seed + args.episodes))
    info = machine()
    for i, seed in enumerate(tqdm(seeds, desc="seeds")):
        for on in ((False, True) if i % 2 == 0 else (True, False)):
            t0, c0 = time.perf_counter(), time.process_time()
            rec = run_episode(seed, perception=args.perception, objects=args.objects, control_params=params[on])
            d = rec.to_dict()
            d["wall_time"], d["cpu_time"] = time.perf_counter() - t0, time.process_time() - c0
            records[on].append(d)
        # the runs so far, so that a stopped run keeps them (the summary below replaces them)
        write_json("planning_ab.json", {"machine": info, "partial": True, "objects": args.objects,
                                        "records": {"off": records[False], "on": records[True]}}, args.out)
    by_seed = {on: {r["seed"]: r for r in records[on]} for on in records}
    flips = [{"seed": s, "off": by_seed[False][s]["failure_reason"] or "success",
              "on": by_seed[True][s]["failure_reason"] or "success"}
             for s in seeds if by_seed[False][s]["success"] != by_seed[True][s]["success"]
             or by_seed[False][s]["failure_reason"] != by_seed[True][s]["failure_reason"]]
    out = {"machine": info, "objects": args.objects, "perception": args.perception, "seeds": [seeds[0], seeds[-1]],
           "off": _side(records[False]), "on": _side(records[True]), "differing_seeds": flips,
           "records": {"off": records[False], "on": records[True]}}
    off, on = out["off"], out["on"]
    print(f"{args.objects}, {args.perception}, seeds {seeds[0]}-{seeds[-1]} ({len(seeds)})"
          + (" (machine under load: wall times are pessimistic)" if info["under_load"] else ""))
    print(f"{'':28}{'planning off':>14}{'planning on':>14}")
    for key in ("successes", "ik_infeasible", "planning_failed", "approach_s", "return_s", "episode_sim_s",
                "joint_tracking_mean_rad", "joint_tracking_max_rad", "tool_tracking_mean_m", "wall_s", "cpu_s",
                "planning_s"):
        print(f"{key:28}{str(off[key]):>14}{str(on[key]):>14}")
    if off["approach_s"] and on["approach_s"]:
        print(f"approach time on / off: {on['approach_s'] / off['approach_s']:.3f}")
    for f in flips:
        print(f"seed {f['seed']}: off {f['off']}, on {f['on']}")
    write_json("planning_ab.json", out, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
