"""The approach phase motion by motion, planning off and on, on the same seeds in the same process: each
motion's simulated time and its tracking error.

    python benchmarks/approach_tracking.py [--seed 0] [--episodes 6] [--perception oracle] [--objects train]

The episode's record keeps one tracking summary for the whole episode, whose mean shifts when a motion changes
kind (the planned descent's samples are joint errors, not tool errors): here `Skills.move_to` (a differential-IK
tool line: the tool's position error against its target, m) and `Skills.follow_joints` (a joint path: the
largest joint's error against the commanded configuration, rad; the minimum-jerk joint line's too, which the
record leaves out) are wrapped while the approach phase runs, and each motion's errors are kept by its order in
the phase: the joint move from the start, without planning the short tool line onto the approach's first pose
that follows it, the descent to the pregrasp (a tool line, or a timed joint segment with planning on), the
slide round the bottle to the grasp (a tool line either way). The record is left as it
would be. Per side: the approach's time and per motion its time, mean and largest error, each averaged over the
episodes whose approach ran these motions in this order (a replanned or retried approach is left out).
Writes JSON to benchmarks/results/approach_tracking.json or `--out`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
from benchmarks._common import machine, write_json  # noqa: E402
from benchmarks.planning_ab import control_params_by_planning  # noqa: E402
from control.observer import NullObserver  # noqa: E402

MOTIONS = ("joint move", "onto the first pose", "descent", "slide to the grasp")
PLANNED = ("joint move", "descent", "slide to the grasp")  # the planned joint move ends on the first pose


class ApproachWatch(NullObserver):
    """Wraps the skills' tool lines and joint paths while the approach phase runs (its observer hears the
    phases) and keeps each motion's kind ("tool" m / "joint" rad), simulated time and errors."""

    def __init__(self):
        from control.phases import Phase
        from control.skills import Skills

        self.phase_approach, self.skills_cls = Phase.APPROACH, Skills
        self.in_approach, self.motions = False, []
        self._originals = {name: Skills.__dict__[name] for name in ("move_to", "follow_joints")}
        move_to, follow_joints = self._originals["move_to"], self._originals["follow_joints"]
        watch = self

        def watched_move_to(skills, *args, **kwargs):
            if not watch.in_approach:
                return move_to(skills, *args, **kwargs)
            n0, t0 = len(skills.tracking.moving_position), float(skills.robot.data.time)
            res = move_to(skills, *args, **kwargs)
            watch._keep("tool", float(skills.robot.data.time) - t0, skills.tracking.moving_position[n0:])
            return res

        def watched_follow_joints(skills, positions, settle=None, joint_error=True, **kwargs):
            if not watch.in_approach:
                return follow_joints(skills, positions, settle, joint_error, **kwargs)
            n0, t0 = len(skills.tracking.joint_moving), float(skills.robot.data.time)
            res = follow_joints(skills, positions, settle, True, **kwargs)
            watch._keep("joint", float(skills.robot.data.time) - t0, skills.tracking.joint_moving[n0:])
            if not joint_error:  # the record keeps what it would have
                del skills.tracking.joint_moving[n0:]
            return res

        self._watched = {"move_to": watched_move_to, "follow_joints": watched_follow_joints}

    def _keep(self, kind: str, duration: float, errors: list[float]) -> None:
        self.motions.append({"kind": kind, "duration_s": duration, "mean": float(np.mean(errors)) if errors else None,
                             "max": float(np.max(errors)) if errors else None})

    def __enter__(self) -> "ApproachWatch":
        for name, fn in self._watched.items():
            setattr(self.skills_cls, name, fn)
        return self

    def __exit__(self, *exc) -> None:
        for name, fn in self._originals.items():
            setattr(self.skills_cls, name, fn)

    # the episode observer's hooks it listens to (control.observer.EpisodeObserver)
    def on_phase(self, name) -> None:
        if name is self.phase_approach:
            self.in_approach, self.motions = True, []

    def on_phase_end(self, name) -> None:
        if name is self.phase_approach:
            self.in_approach = False


def _summary(runs: list[dict], names: tuple[str, ...]) -> dict:
    """Means over the runs whose approach ran the motions `names` once each."""
    whole = [r for r in runs if len(r["motions"]) == len(names)]
    out = {"episodes": len(runs), "summarised": len(whole),
           "approach_s": round(float(np.mean([r["approach_s"] for r in whole])), 3) if whole else None}
    for i, name in enumerate(names):
        ms = [r["motions"][i] for r in whole]
        kinds = sorted({m["kind"] for m in ms})
        out[name] = {"kind": "/".join(kinds),
                     **{k: round(float(np.mean([m[k] for m in ms if m[k] is not None])), 6)
                        for k in ("duration_s", "mean", "max") if any(m[k] is not None for m in ms)}}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--episodes", type=int, default=6)
    ap.add_argument("--perception", default="oracle", choices=["oracle", "affordancenet"])
    ap.add_argument("--objects", default="train", choices=["train", "novel", "primitives"])
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)

    from pour.episode import run_episode

    params = control_params_by_planning()
    runs: dict[bool, list[dict]] = {False: [], True: []}
    seeds = list(range(args.seed, args.seed + args.episodes))
    for seed in tqdm(seeds, desc="seeds"):
        for on in (False, True):
            with ApproachWatch() as watch:
                rec = run_episode(seed, perception=args.perception, objects=args.objects,
                                  control_params=params[on], observer=watch).to_dict()
            runs[on].append({"seed": seed, "outcome": rec["failure_reason"] or "success",
                             "approach_s": rec["phase_times"].get("approach"), "motions": watch.motions})
    sides = {"off": _summary(runs[False], MOTIONS), "on": _summary(runs[True], PLANNED)}
    print(f"{args.objects}, {args.perception}, seeds {seeds[0]}-{seeds[-1]}: the approach motion by motion "
          f"(errors: tool m, joint rad)")
    for side, s in sides.items():
        print(f"planning {side}: approach {s['approach_s']} s over {s['summarised']} of {s['episodes']} episodes")
        for name in MOTIONS if side == "off" else PLANNED:
            m = s[name]
            print(f"  {name:20s} {m['kind']:6s} {m.get('duration_s', float('nan')):6.2f} s  error mean "
                  f"{m.get('mean', float('nan')):.6f} max {m.get('max', float('nan')):.6f}")
    write_json("approach_tracking.json", {"machine": machine(), "objects": args.objects,
                                          "perception": args.perception, "seeds": [seeds[0], seeds[-1]],
                                          **sides, "runs": {"off": runs[False], "on": runs[True]}}, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
