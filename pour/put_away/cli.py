"""What `run_demo.py --task put_away` does: one put-away episode with a summary, or an evaluation through the
evaluation runner (`pour.evaluate`, the pour's workers, results file, resume, report and exit codes)."""

from __future__ import annotations

import argparse
from pathlib import Path

from commandline.exit_codes import ExitCode, UsageError
from perception.shipped import DEFAULT_WEIGHTS
from pour.disturbance import DisturbanceKind

DEFAULT_REPORT = Path("reports/put_away.json")
# The disturbances a put-away takes: the container's shift (at any moment: the look before the transport sees
# it), and noise on the depth or an offset on the camera pose the perception believes (on every look).
DISTURBANCES = (DisturbanceKind.NONE, DisturbanceKind.CONTAINER_SHIFT, DisturbanceKind.DEPTH_NOISE,
                DisturbanceKind.CAMERA_OFFSET)


def format_summary(rec: dict) -> str:
    from control.planning import PlannedMotion  # ompl and mujoco: only when a summary is printed

    lines = [f"put-away seed {rec['seed']}  perception {rec['perception']}  tool {rec['tool']}  "
             f"container {rec['target']}  objects {rec['objects']}",
             "  families " + ", ".join(f"{k} {v}" for k, v in rec["families"].items())]
    for det in rec.get("detections") or []:
        lines.append(f"  detected {det['class_name']:<8s} score {det['score']:.2f}  box {det['box']}")
    for name, value in (rec.get("targets") or {}).items():
        lines.append(f"  {name:<22s} {value}")
    for phase, seconds in (rec.get("phase_times") or {}).items():
        lines.append(f"  phase {phase:<14s} {seconds:6.2f} s")
    lines += [f"  {PlannedMotion.from_dict(m).describe()}" for m in rec.get("planned_motions") or []]
    for note in rec.get("look_notes") or []:
        lines.append(f"  look {note}")
    if rec.get("disturbance"):
        d = rec["disturbance"]
        lines.append(f"  disturbance {d['kind']} {d['strength_m']} m at {d['at']}: "
                     f"{'applied' if d['applied'] else d['note']}")
    outcome = "SUCCESS" if rec["success"] else f"FAILED ({rec['failure_reason']}: {rec['failure_detail']})"
    lines.append(f"  tool at rest {rec['placement']}, container moved {100 * rec['container_shift_m']:.1f} cm, "
                 f"wall time {rec['wall_time']:.1f} s")
    lines.append(f"  outcome: {outcome}")
    return "\n".join(lines)


def check_options(args: argparse.Namespace) -> None:
    """The options a put-away does not take, refused with one line each."""
    if args.target == "cup":
        raise UsageError("--task put_away puts a tool into a bowl or a pan; choose --target bowl or pan")
    if DisturbanceKind(args.disturb) not in DISTURBANCES:
        raise UsageError(f"--disturb {args.disturb} moves the bottle, which the put-away does not pick up; with "
                         f"--task put_away choose one of {', '.join(k.value for k in DISTURBANCES)}")
    if args.baseline is not None or args.before is not None:
        raise UsageError("--baseline / --before compare pour evaluations; with --task put_away compare two reports "
                         "with python -m pour.compare BASE.jsonl CANDIDATE.jsonl")


def run_put_away_cli(args: argparse.Namespace, argv: list[str]) -> int:
    """Run what the arguments ask for with --task put_away; returns the exit code, raises `CommandError`."""
    from pour.cli import _is_single_episode, _preflight, _run_evaluation, scene_options

    check_options(args)
    weights = args.weights or DEFAULT_WEIGHTS
    if not _is_single_episode(args):
        args.report = args.report or DEFAULT_REPORT
        return _run_evaluation(args, weights, argv)
    from pour.disturbance import Disturbance
    from pour.evaluate import recording_path

    perception = args.perception or "affordancenet"
    record = True if args.record is None else args.record
    _preflight([perception], weights, args.precision, args.recordings if record else None)
    from pour.put_away.episode import run_put_away_episode

    path = recording_path(args.recordings, args.seed, perception, args.objects, "put_away") if record else None
    rec = run_put_away_episode(args.seed, perception=perception, objects=args.objects, weights=weights,
                               precision=args.precision, target=args.target, record_path=path,
                               closed_loop=args.closed_loop == "on",
                               disturbance=Disturbance(args.disturb, args.disturb_strength, args.disturb_at),
                               **scene_options(args)).to_dict()
    print(format_summary(rec) if not args.quiet else
          f"put-away seed {args.seed}: {'success' if rec['success'] else rec['failure_reason']}")
    if path is not None:
        print(f"recording: {path}   open it with: rerun {path}")
    return int(ExitCode.OK if rec["success"] else ExitCode.TASK_FAILED)
