"""What `run_demo.py` does with its parsed arguments: one episode with a summary, or an evaluation."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from pour.evaluate import EpisodeJob, markdown_report, recording_path, run_evaluation, summarise, write_report
from pour.learned import DEFAULT_WEIGHTS


class DemoError(SystemExit):
    """A bad argument or a missing file: one message naming the problem and the fix, exit code 2."""

    def __init__(self, message: str):
        print(f"run_demo.py: error: {message}")
        super().__init__(2)


def _check_weights(weights: Path) -> None:
    if not weights.is_file():
        raise DemoError(f"no AffordanceNet weights at {weights}; train them (see perception/weights/MODEL_CARD.md) "
                        "or pass --weights FILE, or run with --perception oracle")


def format_summary(outcome: dict) -> str:
    """A one-screen summary of one episode's outcome record."""
    precision = f" ({outcome['perception_precision']})" if outcome.get("perception_precision") else ""
    lines = [f"episode seed {outcome.get('seed')}  perception {outcome.get('perception')}{precision}  "
             f"target {outcome.get('target')}"]
    for det in outcome.get("detections") or []:
        lines.append(f"  detected {det['class_name']:<8s} score {det['score']:.2f}  box {det['box']}")
    targets = outcome.get("targets") or {}
    for name, value in targets.items():
        lines.append(f"  {name:<22s} {value}")
    for phase, seconds in (outcome.get("phase_times") or {}).items():
        lines.append(f"  phase {phase:<16s} {seconds:6.2f} s")
    lines.append(f"  poured {outcome.get('poured_fraction', 0):.2f}  spilled {outcome.get('spilled_fraction', 0):.2f}  "
                 f"in bottle {outcome.get('in_bottle_fraction', 0):.2f}  wall time {outcome.get('wall_time', 0):.1f} s")
    verdict = "SUCCESS" if outcome.get("success") else f"FAILED: {outcome.get('failure_reason')}"
    detail = outcome.get("failure_detail")
    lines.append(f"  outcome: {verdict}" + (f" ({detail})" if detail and not outcome.get("success") else ""))
    return "\n".join(lines)


def run_cli(args: argparse.Namespace) -> int:
    weights = args.weights or DEFAULT_WEIGHTS
    single = args.episodes == 1 and args.perception != "both"
    if single:
        perception = args.perception or "affordancenet"
        if perception == "affordancenet":
            _check_weights(weights)
        record = True if args.record is None else args.record
        from pour.episode import run_episode

        record_path = recording_path(args.recordings, args.seed, perception) if record else None
        outcome = run_episode(args.seed, perception=perception, target=args.target, weights=weights,
                              precision=args.precision, record_path=record_path, verbose=args.verbose).to_dict()
        outcome["perception"] = perception
        print(format_summary(outcome) if not args.quiet else
              f"seed {args.seed}: {'success' if outcome['success'] else outcome['failure_reason']}")
        if record_path is not None:
            print(f"recording: {record_path}   open it with: rerun {record_path}")
        return 0 if outcome["success"] else 1

    modes = ["affordancenet", "oracle"] if args.perception in (None, "both") else [args.perception]
    if "affordancenet" in modes:
        _check_weights(weights)
    record_dir = str(args.recordings) if args.record else None
    jobs = [EpisodeJob(seed, mode, args.target, record_dir, str(weights), args.precision)
            for mode in modes for seed in range(args.seed, args.seed + args.episodes)]
    report = args.report or Path("reports/eval.json")
    results = report.with_suffix(".jsonl")
    records = run_evaluation(jobs, results, workers=args.workers, backend=args.backend,
                             ray_address=args.ray_address, progress=not args.quiet)
    write_report(records, report, report.with_suffix(".md"))
    print(markdown_report(summarise(records)))
    if args.verbose:
        for r in records:
            if not r.get("success"):
                print(f"  seed {r['seed']} {r['perception']}: {r.get('failure_reason')} {r.get('failure_detail', '')}")
    print(f"per-episode results: {results}\nreport: {report} and {report.with_suffix('.md')}")
    print(json.dumps({m: round(s.success_rate, 3) for m, s in summarise(records).items()}))
    return 0
