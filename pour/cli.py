"""What `run_demo.py` does with its parsed arguments: one episode with a summary, or an evaluation.

Every problem the user can fix is raised as a `CommandError` (one line, the exit code of its kind); the checks
in `pour.preflight` run before the first episode.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from commandline.exit_codes import EnvironmentProblem, ExitCode, UsageError
from commandline.files import check_writable_file, check_writable_folder
from perception.shipped import DEFAULT_WEIGHTS
from pour.evaluate import (
    ERROR,
    EpisodeJob,
    EpisodePlan,
    EvaluationInterrupted,
    OutputUnwritable,
    ResultsConflict,
    ResultsCorrupt,
    ResultsWriteFailed,
    markdown_report,
    recording_path,
    run_evaluation,
    summarise,
    write_report,
)
from pour.evaluate.jobs import LEARNED_MODES
from sim.errors import SceneConfigError
from pour.preflight import (
    check_backend,
    check_rendering,
    check_weights,
    check_workers,
    report_paths,
)

DEFAULT_REPORT = Path("reports/eval.json")


def format_summary(outcome: dict) -> str:
    """A one-screen summary of one episode's outcome record."""
    from control.planning import PlannedMotion  # ompl and mujoco: only when a summary is printed

    precision = f" ({outcome['perception_precision']})" if outcome.get("perception_precision") else ""
    lines = [f"episode seed {outcome.get('seed')}  perception {outcome.get('perception')}{precision}  "
             f"target {outcome.get('target')}  objects {outcome.get('objects')}"]
    if outcome.get("families"):
        lines.append("  families " + ", ".join(f"{name} {family}" for name, family in outcome["families"].items()))
    disturbance = outcome.get("disturbance")
    if disturbance:
        moved = f" {disturbance['moved_object']} by {disturbance['offset_m']} m" if disturbance.get("moved_object") \
            else (f" offset {disturbance['offset_m']} m" if disturbance.get("offset_m") else "")
        when = "" if disturbance.get("at", "first_look") == "first_look" else f" at {disturbance['at']}"
        if disturbance.get("time_s") is not None:
            when += f" ({disturbance['time_s']:.2f} s)"
        lines.append(f"  disturbance {disturbance['kind']} {disturbance['strength_m']} m{when}:{moved}"
                     + (f" ({disturbance['note']})" if disturbance.get("note") else ""))
    if "looks" in outcome:
        unchanged = outcome.get("unchanged_looks", 0)
        lines.append(f"  looked {outcome['looks']} time(s)"
                     + (f" and {unchanged} more with depth alone" if unchanged else "")
                     + f", closed loop {'on' if outcome.get('closed_loop') else 'off'}")
    for det in outcome.get("detections") or []:
        lines.append(f"  detected {det['class_name']:<8s} score {det['score']:.2f}  box {det['box']}")
    targets = outcome.get("targets") or {}
    for name, value in targets.items():
        lines.append(f"  {name:<22s} {value}")
    if outcome.get("attempts") or outcome.get("pour_placement"):
        # the record of an episode that ran: the controller's own words for its attempts and its pour
        from control.outcome import GraspAttempt, PourPlacement

        for a in outcome.get("attempts") or []:
            ended = "holding" if a["failure_reason"] is None else \
                f"{a['failure_reason']} in {a['phase']}: {a['detail']}"
            lines.append(f"  attempt {a['number']} ({GraspAttempt.from_dict(a).describe_plan()}): {ended}")
    if outcome.get("unchanged_looks"):
        lines.append("  look before the pour: the container's depth as the last perception saw it, targets kept")
    elif outcome.get("pour_target_shift_m") is not None:
        lines.append(f"  look before the pour: opening moved {100 * outcome['pour_target_shift_m']:.1f} cm"
                     + (", pour planned again" if outcome.get("pour_replanned") else ""))
    if outcome.get("pour_placement"):
        lines.append(f"  {PourPlacement(**outcome['pour_placement']).describe()}")
    for phase, seconds in (outcome.get("phase_times") or {}).items():
        lines.append(f"  phase {phase:<16s} {seconds:6.2f} s")
    lines += [f"  {PlannedMotion.from_dict(m).describe()}" for m in outcome.get("planned_motions") or []]
    lines.append(f"  poured {outcome.get('poured_fraction', 0):.2f}  spilled {outcome.get('spilled_fraction', 0):.2f}  "
                 f"in bottle {outcome.get('in_bottle_fraction', 0):.2f}  wall time {outcome.get('wall_time', 0):.1f} s")
    verdict = "SUCCESS" if outcome.get("success") else f"FAILED: {outcome.get('failure_reason')}"
    detail = outcome.get("failure_detail")
    lines.append(f"  outcome: {verdict}" + (f" ({detail})" if detail and not outcome.get("success") else ""))
    return "\n".join(lines)


def _is_single_episode(args: argparse.Namespace) -> bool:
    """One episode with a summary, unless the user asked for what only an evaluation gives (a report, a gate)."""
    return (args.episodes == 1 and args.perception != "both" and args.report is None
            and args.fail_under is None and args.baseline is None and args.before is None)


def _preflight(modes: list[str], weights: Path, precision: str, recordings: Path | None) -> None:
    if recordings is not None:
        check_writable_folder(recordings, "--recordings")
    if any(mode in LEARNED_MODES for mode in modes):
        check_weights(weights, precision)
    check_rendering()


def scene_options(args: argparse.Namespace) -> dict:
    """The episode options naming the scene `--config` / `--set` give (none for the shipped scene as it is)."""
    config, overrides = getattr(args, "config", None), tuple(getattr(args, "overrides", ()))
    return {"config": None if config is None else str(config), "config_overrides": overrides}


def run_cli(args: argparse.Namespace, argv: list[str]) -> int:
    """Run what the arguments ask for; returns the exit code (`ExitCode`), raises `CommandError`."""
    weights = args.weights or DEFAULT_WEIGHTS
    if _is_single_episode(args):
        return _run_single(args, weights)
    if args.baseline is not None or args.before is not None:
        return _run_against_baseline(args, weights, argv)
    return _run_evaluation(args, weights, argv)


def _run_against_baseline(args: argparse.Namespace, weights: Path, argv: list[str]) -> int:
    """--baseline BASE (or --before REV, which produces BASE first): the evaluation of exactly the baseline's
    episodes, then their comparison (`pour.compare`); exits as the comparison does, unless episodes crashed or
    the run was interrupted."""
    from pour.compare import CompareOptions, load_evaluation, run_comparison
    from pour.compare.against import check_options, plan_of, produce_baseline

    report = report_paths(args.report or DEFAULT_REPORT)[0]
    given = dict(getattr(args, "given", {}))
    if args.before is not None:
        for path in report_paths(report):
            check_writable_file(path, "--report")
        baseline = produce_baseline(args.before, argv, report)
        source = f"--before {args.before}"
    else:
        baseline, source = args.baseline, f"--baseline {args.baseline}"
    base = load_evaluation(baseline, "--baseline")
    if base.path.resolve() == report.with_suffix(".jsonl").resolve():
        raise UsageError(f"--report {report} is the baseline's own report; pass another --report for the candidate")
    plan = plan_of(base)
    check_options(plan, given, source)
    kind, strength, at = plan.disturb
    perception = plan.modes[0] if len(plan.modes) == 1 else "both"
    run = argparse.Namespace(**{**vars(args), "perception": perception, "objects": plan.objects, "target": plan.target,
                                "disturb": kind, "disturb_strength": args.disturb_strength if strength is None
                                else strength, "disturb_at": at, "report": report})
    print(f"{source}: running its {len(plan.seeds)} seeds ({plan.describe_seeds()}), {' and '.join(plan.modes)}, "
          f"objects {plan.objects}, target {plan.target or 'chosen by each seed'}, disturbance {plan.disturbance}")
    code = _run_evaluation(run, weights, argv, seeds=plan.seeds, modes=list(plan.modes))
    if code not in (ExitCode.OK, ExitCode.TASK_FAILED):
        return code  # interrupted, or episodes crashed: the comparison waits for a complete candidate
    out = report.with_name(report.stem + ".compare")
    compared = run_comparison(base.path, report.with_suffix(".jsonl"),
                              CompareOptions(args.alpha, args.max_drop, out, args.junit,
                                             (str(weights),), str(args.recordings / "compare")))
    return max(int(code), int(compared))


def _run_single(args: argparse.Namespace, weights: Path) -> int:
    perception = args.perception or "affordancenet"
    record = True if args.record is None else args.record
    _preflight([perception], weights, args.precision, args.recordings if record else None)
    from pour.episode import run_episode

    record_path = recording_path(args.recordings, args.seed, perception, args.objects) if record else None
    from pour.disturbance import Disturbance

    outcome = run_episode(args.seed, perception=perception, target=args.target, weights=weights,
                          precision=args.precision, record_path=record_path, verbose=args.verbose,
                          objects=args.objects,
                          disturbance=Disturbance(args.disturb, args.disturb_strength, args.disturb_at),
                          closed_loop=args.closed_loop == "on", **scene_options(args)).to_dict()
    print(format_summary(outcome) if not args.quiet else
          f"seed {args.seed}: {'success' if outcome['success'] else outcome['failure_reason']}")
    if record_path is not None:
        print(f"recording: {record_path}   open it with: rerun {record_path}")
    return ExitCode.OK if outcome["success"] else ExitCode.TASK_FAILED


def _run_evaluation(args: argparse.Namespace, weights: Path, argv: list[str], seeds: Sequence[int] | None = None,
                    modes: list[str] | None = None) -> int:
    """The evaluation of `seeds` (default: --seed .. --seed + --episodes - 1) in `modes` (default: --perception's)."""
    if modes is None:
        modes = ["affordancenet", "oracle"] if args.perception in (None, "both") else [args.perception]
    if seeds is None:  # a range, not a tuple: --episodes 1000000000 builds nothing up front
        seeds = range(args.seed, args.seed + args.episodes)
    report, results, markdown = report_paths(args.report or DEFAULT_REPORT)
    for path in (report, results, markdown):
        check_writable_file(path, "--report")
    check_backend(args.backend)
    warning = check_workers(args.workers, len(modes) * len(seeds))
    if warning:
        print(f"run_demo.py: warning: {warning}", file=sys.stderr)
    _preflight(modes, weights, args.precision, args.recordings if args.record else None)
    record_dir = str(args.recordings) if args.record else None
    runs = [EpisodeJob(args.seed, mode, args.target, record_dir, str(weights), args.precision, objects=args.objects,
                       disturbance=args.disturb, disturbance_strength=args.disturb_strength,
                       closed_loop=args.closed_loop == "on", disturbance_at=args.disturb_at,
                       task=getattr(args, "task", "pour"), **scene_options(args))
            for mode in modes]
    contiguous = isinstance(seeds, range) and seeds.step == 1
    jobs = EpisodePlan(runs, seeds.start, len(seeds)) if contiguous else \
        [replace(run, seed=seed) for run in runs for seed in seeds]
    try:
        records = run_evaluation(jobs, results, workers=args.workers,
                                 backend=args.backend, ray_address=args.ray_address, progress=not args.quiet,
                                 notify=print)
    except (ResultsConflict, ResultsCorrupt, SceneConfigError) as err:
        raise UsageError(str(err)) from None
    except EvaluationInterrupted as err:
        print(f"run_demo.py: interrupted; {err.finished} episodes finished in this run and every finished result is "
              f"in {results}\nresume with: python run_demo.py {shlex.join(argv)}", file=sys.stderr)
        return ExitCode.INTERRUPTED
    except (ResultsWriteFailed, OutputUnwritable) as err:
        raise EnvironmentProblem(str(err)) from None
    try:
        write_report(records, report, markdown)
    except OSError as err:
        raise EnvironmentProblem(f"--report {report}: writing the report failed ({err.strerror or err}); every "
                                 f"episode's result is kept in {results}: free space, then rerun the same command "
                                 "(it reuses them and writes the report)") from None
    summaries = summarise(records)
    for mode, s in summaries.items():
        if s.disturbance_not_applied:
            print(f"run_demo.py: note: {s.disturbance_not_applied} {mode} episodes could not be disturbed "
                  f"({s.disturbance_not_applied_note}); they are left out of the rates", file=sys.stderr)
    print(markdown_report(summaries))
    if args.verbose:
        for r in records:
            if not r.get("success"):
                print(f"  seed {r['seed']} {r['perception']}: {r.get('failure_reason')} {r.get('failure_detail', '')}")
    print(f"per-episode results: {results}\nreport: {report} and {markdown}")
    print(json.dumps({m: round(s.success_rate, 3) for m, s in summaries.items()}))
    return _verdict(records, summaries, args.fail_under)


def _verdict(records: list[dict], summaries: dict, fail_under: float | None) -> int:
    errored = [r for r in records if r.get("failure_reason") == ERROR]
    if errored:
        first = errored[0]
        detail = (str(first.get("failure_detail", "")).strip().splitlines() or ["no detail"])[0]
        print(f"run_demo.py: error: {len(errored)} of {len(records)} episodes crashed instead of ending (first: seed "
              f"{first['seed']} {first['perception']}: {detail}); rerun the same command to retry only those",
              file=sys.stderr)
        return ExitCode.EPISODE_ERRORS
    below = {m: s.success_rate for m, s in summaries.items() if fail_under is not None and s.success_rate < fail_under}
    if below:
        print("run_demo.py: success rate below --fail-under " + f"{fail_under:g}: "
              + ", ".join(f"{m} {rate:.3f}" for m, rate in below.items()), file=sys.stderr)
        return ExitCode.TASK_FAILED
    return ExitCode.OK
