"""What the closed loop costs without a disturbance: median wall seconds per episode, closed loop against open
loop, on the same seeds in one process (one warm detector), the two loops alternating in order seed by seed.

    python benchmarks/closed_loop_cost.py [--first-seed 7101] [--episodes 12] [--perception affordancenet]

The closed loop adds a 2 cm lift check after the grasp and a look at the container after the lift (a render and,
learned, a network pass); the goal allows it at most 1.5x the open loop's median. Prints the ratio and writes JSON
to benchmarks/results/closed_loop_cost.json.
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from benchmarks._common import RESULTS, load_average, machine, under_load, write_json


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python benchmarks/closed_loop_cost.py", description=__doc__.split("\n")[0])
    p.add_argument("--first-seed", type=int, default=7101)
    p.add_argument("--episodes", type=int, default=12, help="seeds; each runs once in each loop")
    p.add_argument("--perception", choices=("affordancenet", "oracle"), default="affordancenet")
    p.add_argument("--out", type=Path, default=RESULTS / "closed_loop_cost.json")
    args = p.parse_args(argv)
    if args.episodes < 1:
        p.error("--episodes must be at least 1")
    from pour.episode import make_perception, run_episode

    detector = make_perception(args.perception)
    load0 = load_average()
    run_episode(args.first_seed - 1, perception=args.perception, detector=detector)  # warm-up, not counted
    rows = []
    for seed in range(args.first_seed, args.first_seed + args.episodes):
        for closed in (True, False) if seed % 2 else (False, True):  # neither loop always runs second
            r = run_episode(seed, perception=args.perception, detector=detector, closed_loop=closed)
            rows.append({"seed": seed, "closed_loop": closed, "wall_s": r.wall_time, "success": r.success})
    wall = {loop: [r["wall_s"] for r in rows if r["closed_loop"] is loop] for loop in (True, False)}
    closed, opened = statistics.median(wall[True]), statistics.median(wall[False])
    result = {"machine": machine(), "load_average_start": load0, "under_load": under_load(load0),
              "perception": args.perception, "seeds": [args.first_seed, args.first_seed + args.episodes - 1],
              "median_wall_s_closed": round(closed, 3), "median_wall_s_open": round(opened, 3),
              "ratio": round(closed / opened, 3),
              "successes": {"closed": sum(r["success"] for r in rows if r["closed_loop"]),
                            "open": sum(r["success"] for r in rows if not r["closed_loop"])},
              "episodes": rows}
    write_json(args.out.name, result, args.out)
    print(f"{args.perception}, seeds {args.first_seed}-{args.first_seed + args.episodes - 1}: median wall "
          f"{closed:.2f} s closed loop, {opened:.2f} s open loop, ratio {closed / opened:.2f} (bar 1.5); "
          f"successes {result['successes']['closed']} and {result['successes']['open']} of {args.episodes}"
          + (" (UNDER LOAD)" if result["under_load"] else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
