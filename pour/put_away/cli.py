"""What `run_demo.py --task put_away` does: one put-away episode with a summary, or an evaluation."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from commandline.exit_codes import ExitCode, UsageError
from commandline.files import check_writable_file, write_atomically

# Options of run_demo.py the put-away does not take yet, with the value that means "not asked for".
UNSUPPORTED = {"disturb": "none", "closed_loop": "on", "backend": "local", "fail_under": None}


def format_summary(rec: dict) -> str:
    lines = [f"put-away seed {rec['seed']}  perception {rec['perception']}  tool {rec['tool']}  "
             f"container {rec['target']}  objects {rec['objects']}",
             "  families " + ", ".join(f"{k} {v}" for k, v in rec["families"].items())]
    for det in rec.get("detections") or []:
        lines.append(f"  detected {det['class_name']:<8s} score {det['score']:.2f}  box {det['box']}")
    for name, value in (rec.get("targets") or {}).items():
        lines.append(f"  {name:<22s} {value}")
    for phase, seconds in (rec.get("phase_times") or {}).items():
        lines.append(f"  phase {phase:<14s} {seconds:6.2f} s")
    outcome = "SUCCESS" if rec["success"] else f"FAILED ({rec['failure_reason']}: {rec['failure_detail']})"
    lines.append(f"  tool at rest {rec['placement']}, container moved {100 * rec['container_shift_m']:.1f} cm, "
                 f"wall time {rec['wall_time']:.1f} s")
    lines.append(f"  outcome: {outcome}")
    return "\n".join(lines)


def _scene_sim(args: argparse.Namespace):
    """The simulator of the scene `--config` / `--set` give, or None for the shipped scene as it is."""
    config, overrides = getattr(args, "config", None), tuple(getattr(args, "overrides", ()))
    if config is None and not overrides:
        return None
    from sim import KitchenSim, TaskConfig

    return KitchenSim(TaskConfig.load(config, overrides), family_set=args.objects)


def run_put_away_cli(args: argparse.Namespace) -> int:
    for name, default in UNSUPPORTED.items():
        if getattr(args, name, default) != default:
            raise UsageError(f"--{name.replace('_', '-')} is not available with --task put_away yet; leave it out")
    if getattr(args, "workers", 1) != 1:
        raise UsageError("--task put_away runs its episodes in one process; leave out --workers")
    if args.target is not None and args.target == "cup":
        raise UsageError("--task put_away puts a tool into a bowl or a pan; choose --target bowl or pan")
    modes = ("oracle", "affordancenet") if args.perception in (None, "both") and args.episodes > 1 else \
        (args.perception or "affordancenet",) if args.perception != "both" else ("oracle", "affordancenet")
    if args.episodes == 1 and len(modes) == 1:
        from pour.put_away.episode import run_put_away_episode

        rec = run_put_away_episode(args.seed, perception=modes[0], objects=args.objects, weights=args.weights,
                                   precision=args.precision, target=args.target, sim=_scene_sim(args)).to_dict()
        print(format_summary(rec))
        return int(ExitCode.OK if rec["success"] else ExitCode.TASK_FAILED)
    from pour.put_away import evaluate

    out = Path(args.report) if args.report is not None else Path("reports/put_away.jsonl")
    out = out if out.suffix == ".jsonl" else out.with_suffix(".jsonl")
    out.parent.mkdir(parents=True, exist_ok=True)
    check_writable_file(out, "--report", ".jsonl")
    seeds = range(args.seed, args.seed + args.episodes)
    summary = evaluate.run(seeds, modes, args.objects, out, weights=args.weights, precision=args.precision,
                           sim=_scene_sim(args))
    title = f"Put-away, objects {args.objects}, seeds {seeds.start}-{seeds.stop - 1}"
    write_atomically(out.with_suffix(".json"), json.dumps(summary, indent=2) + "\n")
    write_atomically(out.with_suffix(".md"), evaluate.markdown(summary, title))
    print(evaluate.markdown(summary, title))
    return int(ExitCode.OK)
