"""Soak: many seeded oracle episodes through the real evaluation runner, to show that nothing crashes and that
every episode ends in success or a named failure reason.

    python benchmarks/soak.py [--episodes 1000] [--workers 2] [--first-seed 200000] [--results reports/soak.jsonl]
    python benchmarks/soak.py --summarise-only --results FILE     # count what a results file holds, run nothing

The seeds (200000 and up by default) are used by nothing else in the project. Results go to a JSON-lines file
as they finish, so an interrupted soak (Ctrl-C) resumes where it stopped: rerun the same command. Prints the
counts and writes JSON to benchmarks/results/soak.json (`complete` false when fewer episodes than asked have
ended); exits 1 when any episode crashed (an `error` record) or ended without a reason from
`control.FAILURE_REASONS`, 130 when interrupted.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from pathlib import Path

from benchmarks._common import load_average, machine, write_json


def classify(records: list[dict]) -> dict:
    """Counts of a soak's records: successes, named failures by reason, errors (crashed workers among them),
    and episodes that ended without a success or a known reason (`unexplained`)."""
    from control import FAILURE_REASONS
    from pour.evaluate import ERROR

    errors = [r for r in records if r.get("failure_reason") == ERROR]
    failures = [r for r in records if not r.get("success") and r.get("failure_reason") != ERROR]
    unexplained = [r for r in records if (r.get("success") and r.get("failure_reason"))
                   or (not r.get("success") and r.get("failure_reason") not in (*FAILURE_REASONS, ERROR))]
    return {
        "episodes": len(records),
        "successes": sum(bool(r.get("success")) for r in records),
        "failure_reasons": dict(Counter(r["failure_reason"] for r in failures)),
        "errors": len(errors),
        "crashes": sum("crashed" in str(r.get("failure_detail", "")) for r in errors),
        "unexplained": len(unexplained),
        "unexplained_seeds": [r["seed"] for r in unexplained][:20],
        "error_seeds": [r["seed"] for r in errors][:20],
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--first-seed", type=int, default=200_000)
    p.add_argument("--results", type=Path, default=Path("reports/soak.jsonl"))
    p.add_argument("--summarise-only", action="store_true",
                   help="count the records already in --results (any run identity), run no episode")
    args = p.parse_args()

    from pour.evaluate import EpisodeJob, EvaluationInterrupted, load_results, run_evaluation, summarise

    jobs = [EpisodeJob(seed, "oracle") for seed in range(args.first_seed, args.first_seed + args.episodes)]
    load0 = load_average()
    t0 = time.perf_counter()
    interrupted = False
    if not args.summarise_only:
        try:
            run_evaluation(jobs, args.results, workers=args.workers, notify=print)
        except EvaluationInterrupted as err:
            interrupted = True
            print(f"interrupted after {err.finished} episodes; resume with: python benchmarks/soak.py "
                  + " ".join(sys.argv[1:]))
    wall = time.perf_counter() - t0
    wanted = {job.key() for job in jobs}
    latest = {}
    for record in load_results(args.results):  # the last line of each episode (an error retried later is not kept)
        key = (int(record["seed"]), record["perception"], record.get("requested_target"))
        if key in wanted:
            latest[key] = record
    records = list(latest.values())
    counts = classify(records)
    summary = summarise(records).get("oracle")
    result = {
        "command": "python benchmarks/soak.py " + " ".join(sys.argv[1:]),
        "seeds": [args.first_seed, args.first_seed + args.episodes - 1],
        "complete": len(records) == len(jobs),
        "identities": sorted({str(r.get("identity")) for r in records}),
        "workers": args.workers,
        **counts,
        "success_rate": summary.success_rate if summary else None,
        "success_interval": summary.success_interval if summary else None,
        "wall_s_this_invocation": round(wall, 1),
        "load_average_start": load0,
        "machine": machine(),
    }
    write_json("soak.json", result)
    print(f"soak over seeds {result['seeds'][0]}-{result['seeds'][1]} ({args.workers} workers, "
          f"{'complete' if result['complete'] else f'{len(records)} of {len(jobs)} ended so far'}): "
          f"{counts['episodes']} episodes, {counts['successes']} successes, failures {counts['failure_reasons']}, "
          f"{counts['errors']} errors ({counts['crashes']} crashed workers), {counts['unexplained']} without a reason")
    if counts["errors"] or counts["unexplained"]:
        return 1
    return 130 if interrupted else 0


if __name__ == "__main__":
    sys.exit(main())
