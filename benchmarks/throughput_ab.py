"""Episodes per hour with 2 workers, this working tree against a git revision, in alternating rounds.

    python benchmarks/throughput_ab.py --before REV [--rounds 3] [--episodes 8] [--first-seed 0] [--workers 2]
                                       [--perception oracle affordancenet]

A shared 2-core VM's speed drifts (the same episode took 4 s and 11 s within ten minutes on the AMD EPYC VM), so a
single before-then-after pair can be off by a third either way. Here each round runs every perception mode's
evaluation (`pour.evaluate.run_evaluation` with N workers on seeds first-seed .. first-seed + episodes - 1, timed
as `benchmarks/eval_scaling.py` times it) at REV, checked out into a temporary worktree, and in the working
tree, in the order before, after in even rounds and after, before in odd ones, so that a steady drift weighs on
both sides alike. The figure per side is pooled over the
rounds (all episodes / all wall time); each round's own ratio is kept to show the spread. Beside it, the CPU
seconds each run's processes used (the evaluation and its workers, user + system, from the children's resource
usage) per episode, pooled the same way: a VM's stolen time counts in the wall time but not there (on the AMD
EPYC VM of docs/benchmarks.md the two moved together: its slow spells were slower cores, not stolen time). It
also counts the evaluation process's start-up, which the wall time leaves out. Each side's successes, the mean
poured fraction of its successes, the approach phase's simulated time and the records' tracking errors come from
the same runs.

Prints a table and writes JSON to benchmarks/results/throughput_ab.json, or `--out` (after every run the runs so
far, marked `partial`, which the summary replaces at the end)
(`python benchmarks/run_all.py --docs-only` puts every benchmarks/results/throughput_ab*.json in
docs/benchmarks.md: a short workload, whose episodes weigh the workers' start-up heavily, and a full
100-seed evaluation's can stand side by side).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

from tqdm import tqdm

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
from benchmarks._common import load_average, machine, write_json  # noqa: E402

ROOT = HERE.parent


# Run in the tree measured (its own modules): the evaluation of the given seeds, timed as eval_scaling times it
# (the run_evaluation call: a pool's start-up in, the process's imports out), and its records.
_EVALUATE = """
import json, sys, tempfile, time
from pathlib import Path
from pour.evaluate import EpisodeJob, run_evaluation
perception, out = sys.argv[1], sys.argv[5]
first, episodes, workers = (int(a) for a in sys.argv[2:5])
jobs = [EpisodeJob(seed=s, perception=perception) for s in range(first, first + episodes)]
with tempfile.TemporaryDirectory(prefix="throughput_ab_") as tmp:
    t0 = time.perf_counter()
    records = run_evaluation(jobs, Path(tmp) / "results.jsonl", workers=workers, progress=False)
    wall = time.perf_counter() - t0
Path(out).write_text(json.dumps({"wall_s": wall, "records": records}))
"""


def _mean(values: list) -> float | None:
    values = [float(v) for v in values if v is not None and v == v]
    return round(sum(values) / len(values), 6) if values else None


def _evaluate(tree: Path, perception: str, first_seed: int, episodes: int, workers: int, out: Path) -> dict:
    """One evaluation of seeds first_seed .. first_seed + episodes - 1 in `tree`: its wall time, CPU time,
    outcomes, and per episode the approach phase's simulated time and the tracking errors of its record."""
    cmd = [sys.executable, "-c", _EVALUATE, perception, str(first_seed), str(episodes), str(workers), str(out)]
    used = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run(cmd, cwd=tree, check=True, env={**os.environ, "PYTHONPATH": str(tree)},
                   stdout=subprocess.DEVNULL)
    now = resource.getrusage(resource.RUSAGE_CHILDREN)  # includes the workers the evaluation waited for
    run = json.loads(out.read_text())
    records, wall = run["records"], float(run["wall_s"])
    tracking = [r.get("tracking") or {} for r in records]
    return {"wall_s": round(wall, 2), "episodes": len(records),
            "successes": sum(1 for r in records if r.get("success")),
            "episodes_per_hour": round(3600 * len(records) / wall, 1),
            "cpu_s": round(now.ru_utime + now.ru_stime - used.ru_utime - used.ru_stime, 2),
            "outcomes": {str(r["seed"]): ("success" if r.get("success") else r.get("failure_reason"))
                         for r in records},
            "poured_fractions": {str(r["seed"]): round(float(r.get("poured_fraction", 0.0)), 4) for r in records},
            "approach_s": {str(r["seed"]): (r.get("phase_times") or {}).get("approach") for r in records},
            "tool_tracking_moving_mean_m": _mean([t.get("moving_pos_mean_m") for t in tracking]),
            "tool_tracking_moving_max_m": _mean([t.get("moving_pos_max_m") for t in tracking]),
            "tool_tracking_rest_mean_m": _mean([t.get("rest_pos_mean_m") for t in tracking]),
            "joint_tracking_max_rad": _mean([t.get("joint_moving_max_rad") for t in tracking])}


def _outcomes(runs: list[dict]) -> dict:
    """Successes and mean poured fraction of the successes of a side's runs (the same seeds every round: the
    simulator is deterministic, so `rounds_agree` says whether every round had the same outcomes)."""
    first = runs[0]
    poured, outcomes = first.get("poured_fractions"), first.get("outcomes", {})
    won = [seed for seed, outcome in outcomes.items() if outcome == "success"]
    mean = round(sum(poured[seed] for seed in won) / len(won), 4) if poured and won else None
    return {"successes": first["successes"], "episodes": first["episodes"], "mean_poured_of_successes": mean,
            "rounds_agree": all(r["successes"] == first["successes"] and r.get("outcomes") == first.get("outcomes")
                                for r in runs)}


def _motion(run: dict) -> dict:
    """A side's motion figures, from one round (the simulator is deterministic: every round has the same): the
    approach phase's simulated time (mean over the episodes that ran one, s) and the records' tracking errors
    (each the mean over the episodes of an episode's figure: the tool's mean and largest error while moving and
    its mean at rest, m; the planned joint paths' largest joint error, rad, where planned paths ran)."""
    approach = [v for v in run.get("approach_s", {}).values() if v is not None]
    keys = ("tool_tracking_moving_mean_m", "tool_tracking_moving_max_m", "tool_tracking_rest_mean_m",
            "joint_tracking_max_rad")
    return {"approach_s_mean": round(sum(approach) / len(approach), 3) if approach else None,
            **{k: run.get(k) for k in keys}}


def _milli(v: float | None) -> str:
    """m as mm, rad as mrad."""
    return "-" if v is None else f"{1000 * v:.2f}"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--before", metavar="REV", required=True, help="the git revision to compare with")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--episodes", type=int, default=8, help="episodes per evaluation")
    p.add_argument("--first-seed", type=int, default=0, help="the evaluations' first seed (default 0)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--perception", nargs="+", choices=["oracle", "affordancenet"],
                   default=["oracle", "affordancenet"])
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args()
    if args.rounds < 1 or args.episodes < 1 or args.workers < 1:
        p.error("--rounds, --episodes and --workers must be at least 1")
    revision = subprocess.run(["git", "log", "-1", "--format=%h of %cI", args.before], cwd=ROOT,
                              capture_output=True, text=True)
    if revision.returncode != 0:
        print(f"throughput_ab: no git revision {args.before!r} in {ROOT}; give a commit, tag or branch",
              file=sys.stderr)
        sys.exit(2)
    results = {"benchmark": "throughput_ab", "machine": machine(), "before": args.before,
               "before_commit": revision.stdout.strip(), "rounds": args.rounds, "episodes": args.episodes,
               "workers": args.workers, "seeds": list(range(args.first_seed, args.first_seed + args.episodes)),
               "modes": {}}
    with tempfile.TemporaryDirectory(prefix="throughput_ab_") as tmp:
        tree = Path(tmp) / "tree"
        subprocess.run(["git", "worktree", "add", "--detach", str(tree), args.before], cwd=ROOT, check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            runs = {mode: {"before": [], "after": []} for mode in args.perception}
            steps = [(k, mode, side) for k in range(args.rounds) for mode in args.perception
                     for side in (("before", "after") if k % 2 == 0 else ("after", "before"))]
            for k, mode, side in tqdm(steps, desc="evaluations", unit="run"):
                where = tree if side == "before" else ROOT
                run = _evaluate(where, mode, args.first_seed, args.episodes, args.workers,
                                Path(tmp) / f"{side}_{mode}.json")
                run.update(round=k, load_average_start=load_average())
                runs[mode][side].append(run)
                # the runs so far, in case the rest does not finish (the summary below replaces them)
                write_json("throughput_ab.json", {**results, "partial": True, "runs": runs}, args.out)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    print(f"\n{args.workers} workers, {args.episodes} episodes, {args.rounds} rounds; before = {args.before} "
          f"({results['before_commit']})")
    print(f"{'mode':14s} {'before ep/h':>11s} {'after ep/h':>10s} {'ratio':>6s}  {'CPU s/ep before':>15s} "
          f"{'after':>6s} {'ratio':>6s}  per-round ratios (episodes/h)")
    for mode, sides in runs.items():
        pooled = {side: 3600.0 * sum(r["episodes"] for r in rs) / sum(r["wall_s"] for r in rs)
                  for side, rs in sides.items()}
        cpu = {side: sum(r["cpu_s"] for r in rs) / sum(r["episodes"] for r in rs) for side, rs in sides.items()}
        per_round = [a["episodes_per_hour"] / b["episodes_per_hour"] for b, a in zip(sides["before"], sides["after"])]
        results["modes"][mode] = {
            "before_episodes_per_hour": round(pooled["before"], 1), "after_episodes_per_hour": round(pooled["after"], 1),
            "ratio": round(pooled["after"] / pooled["before"], 3), "round_ratios": [round(r, 3) for r in per_round],
            "before_cpu_s_per_episode": round(cpu["before"], 2), "after_cpu_s_per_episode": round(cpu["after"], 2),
            "cpu_ratio": round(cpu["before"] / cpu["after"], 3),
            "outcomes": {side: _outcomes(rs) for side, rs in sides.items()},
            "motion": {side: _motion(rs[0]) for side, rs in sides.items()}, "runs": sides}
        print(f"{mode:14s} {pooled['before']:11.0f} {pooled['after']:10.0f} {pooled['after'] / pooled['before']:6.2f}"
              f"  {cpu['before']:15.2f} {cpu['after']:6.2f} {cpu['before'] / cpu['after']:6.2f}"
              f"  {', '.join(f'{r:.2f}' for r in per_round)}")
        for side, o in results["modes"][mode]["outcomes"].items():
            mean = o["mean_poured_of_successes"]
            mean = "" if mean is None else f", mean poured of successes {mean:.3f}"
            print(f"{'':14s} {side}: {o['successes']}/{o['episodes']} successes{mean}"
                  f"{'' if o['rounds_agree'] else ' (the rounds differ)'}")
        motion = results["modes"][mode]["motion"]
        for side, f in motion.items():
            print(f"{'':14s} {side}: approach {f['approach_s_mean']} s (simulated, mean), tool tracking moving "
                  f"mean {_milli(f['tool_tracking_moving_mean_m'])} / max {_milli(f['tool_tracking_moving_max_m'])}, "
                  f"at rest {_milli(f['tool_tracking_rest_mean_m'])} mm; planned paths' joint error max "
                  f"{_milli(f['joint_tracking_max_rad'])} mrad")
        b, a = motion["before"]["approach_s_mean"], motion["after"]["approach_s_mean"]
        if a is not None and b:
            results["modes"][mode]["approach_ratio"] = round(a / b, 3)
            print(f"{'':14s} approach after / before {a / b:.3f} ({100 * (a / b - 1):+.0f}%)")
    write_json("throughput_ab.json", results, args.out)


if __name__ == "__main__":
    main()
