"""Headless pick-and-pour in the simulated kitchen.

    python run_demo.py                                  # one episode, seed 0, shipped AffordanceNet weights
    python run_demo.py --perception oracle --seed 3     # ground-truth masks instead of the network
    python run_demo.py --episodes 100 --workers 2 --report reports/eval.json   # success rates, both modes
    python run_demo.py --objects novel --episodes 100 --workers 2 --report reports/novel.json   # unseen shapes

One episode prints a summary (detections, targets, phases, poured and spilled fractions, outcome) and writes a
Rerun recording under recordings/ (open it with `rerun FILE.rrd`). Several episodes run as an evaluation:
outcomes are appended to a JSON-lines file as they finish (a rerun skips the finished episodes of the same run
and retries crashed ones; Ctrl-C keeps everything finished) and a report with Wilson intervals is written as JSON
and markdown. Bad input fails before the first episode with one line naming the problem and the fix.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from commandline.exit_codes import EXIT_CODES_HELP, UsageError, run_command
from pour.disturbance import Disturbance, DisturbanceKind, DisturbanceMoment
from scenes import DEFAULT_TASK_CONFIG
from strict_config import add_config_arguments

TARGETS = ("bowl", "cup", "pan")


def _whole_number(minimum: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a whole number >= {minimum}, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {value}")
        return value

    return parse


def _number_in(low: float, high: float, meaning: str, example: str):
    """An argparse type: a number in [low, high], else one line naming `meaning` (e.g. a success rate)."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = float("nan")
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be {meaning} between {low:g} and {high:g} (e.g. {example}), "
                                             f"got {text!r}")
        return value

    return parse


_rate = _number_in(0.0, 1.0, "a success rate", "0.95")
_distance = _number_in(0.0, 1.0, "a distance in metres", "0.05")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, epilog=EXIT_CODES_HELP,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", choices=("pour", "put_away"), default="pour",
                   help="pour (default): pick the bottle up and pour; put_away: pick a tool up by its handle and "
                        "put it into a bowl or a pan")
    p.add_argument("--seed", type=_whole_number(0), default=0,
                   help="seed of the (first) episode; episodes use seeds seed .. seed+episodes-1 (default 0)")
    p.add_argument("--episodes", type=_whole_number(1), default=1, help="number of seeded episodes (default 1)")
    p.add_argument("--perception", choices=("affordancenet", "oracle", "both"), default=None,
                   help="where the masks come from: the network on RGB ('affordancenet', default for one episode), "
                        "the simulator's ground truth ('oracle'), or 'both' side by side (default for several)")
    p.add_argument("--target", choices=TARGETS, default=None,
                   help="container to pour into (default: chosen by each seed)")
    p.add_argument("--objects", choices=("train", "novel", "primitives", "assets_train", "assets_novel"),
                   default="train",
                   help="object family set: train (the detector's training families, default), novel (families it "
                        "never saw), primitives (hand-built box shapes), assets_train / assets_novel "
                        "(LIBERO's models; pip install -e '.[assets]')")
    p.add_argument("--weights", type=Path, default=None,
                   help="AffordanceNet checkpoint (default: perception/weights/affordancenet_lite.pt)")
    # the names of perception.affordancenet.precision.PRECISIONS, written out: the parser imports no torch
    p.add_argument("--precision", choices=("auto", "fp32", "bf16"), default="auto",
                   help="AffordanceNet compute precision: auto (bf16 convolutions where the CPU has bfloat16 in "
                        "hardware, else fp32), fp32 or bf16 (default auto)")
    p.add_argument("--workers", type=_whole_number(1), default=1, help="parallel episode processes (default 1)")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="'local' process pool, or 'ray' tasks (pip install -e '.[ray]')")
    p.add_argument("--ray-address", default=None, help="address of an existing Ray cluster (default: start one)")
    rec = p.add_mutually_exclusive_group()
    rec.add_argument("--record", dest="record", action="store_true", default=None,
                     help="write a Rerun recording per episode (default for a single episode)")
    rec.add_argument("--no-record", dest="record", action="store_false", help="write no recording")
    p.add_argument("--recordings", type=Path, default=Path("recordings"), help="folder for .rrd files")
    p.add_argument("--report", type=Path, default=None,
                   help="JSON report path (default reports/eval.json; given, it makes even one episode an "
                        "evaluation); the per-episode results go beside it as .jsonl and a markdown table as .md. "
                        "A rerun reuses the finished episodes of the same run identity (perception, weights, "
                        "precision, the scene's keys and values with its --set overrides, version) and retries "
                        "those that ended in error")
    p.add_argument("--disturb", choices=[k.value for k in DisturbanceKind], default="none",
                   help="disturb each episode after its first look: move the container or the bottle, noise on "
                        "the depth, or an offset on the camera pose the perception believes (default none)")
    p.add_argument("--disturb-strength", type=_distance, default=0.05, metavar="M",
                   help="the disturbance's size in metres: the shift, the depth noise's standard deviation or the "
                        "camera offset (default 0.05)")
    p.add_argument("--disturb-at", choices=[m.value for m in DisturbanceMoment], default="first_look",
                   help="when a shift happens: first_look (right after the first perception, default), approach (as "
                        "the arm sets off: the grasp misses unless it is verified and retried) or lift (as the held "
                        "bottle is lifted: the pour misses unless the container is looked at again)")
    p.add_argument("--closed-loop", choices=("on", "off"), default="on",
                   help="on (default): look again before the grasp when the world has moved on since the first "
                        "look, check the grasp with a short lift and retry a failed one after a new look, look at "
                        "the container again before the pour; off: perceive once and execute open loop")
    p.add_argument("--fail-under", type=_rate, default=None, metavar="RATE",
                   help="exit 1 when a perception mode's success rate falls below RATE (0-1), for CI gates; "
                        "runs an evaluation even for one episode")
    base = p.add_mutually_exclusive_group()
    base.add_argument("--baseline", type=Path, default=None, metavar="BASE",
                      help="regression test against an earlier evaluation (its .json report or .jsonl): run exactly "
                           "its seeds, perception modes, family set, target and disturbance (options contradicting "
                           "them are refused), then compare seed by seed (python -m pour.compare) and exit 1 on a "
                           "significant drop; the comparison goes beside --report as .compare.md/.json/.png")
    base.add_argument("--before", default=None, metavar="REV",
                      help="as --baseline, with the baseline produced first at git revision REV (in a temporary "
                           "worktree, with the options given here; its report goes beside --report)")
    from pour.compare.cli import add_decision_arguments

    add_decision_arguments(p)
    add_config_arguments(p, DEFAULT_TASK_CONFIG)
    p.add_argument("-v", "--verbose", action="count", default=0, help="more output (-v phases, -vv debug)")
    p.add_argument("-q", "--quiet", action="store_true", help="print only the outcome line(s)")
    return p


def given_options(argv: list[str]) -> dict[str, object]:
    """The options `argv` gives explicitly (dest -> value), told apart from defaults by parsing with none."""
    parser = build_parser()
    for action in parser._actions:
        action.default = argparse.SUPPRESS
    return vars(parser.parse_args(argv))


def _check_scene(args: argparse.Namespace) -> None:
    """Read the whole scene file (with its --set overrides) before anything runs: a problem is one line, exit 2."""
    from pour.scene import cached_scene
    from sim import SceneConfigError

    try:
        scene = cached_scene(args.config, args.overrides)
        if args.task == "pour" and args.target is not None:
            scene.config.check_target(args.target)
    except SceneConfigError as err:
        raise UsageError(str(err)) from None


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    args.given = given_options(argv)
    try:  # the combination is checked where a disturbance is defined, before any episode starts
        Disturbance(args.disturb, args.disturb_strength, args.disturb_at)
    except ValueError as err:
        parser.error(str(err))
    return run_command("run_demo.py", lambda: _run(args, argv))


def _run(args: argparse.Namespace, argv: list[str]) -> int:
    """The command once its arguments are known: the scene checked, then the task's runner, SIGTERM as Ctrl-C."""
    from commandline.interrupts import sigterm_as_keyboard_interrupt

    _check_scene(args)
    if args.task == "put_away":
        from pour.put_away.cli import run_put_away_cli

        with sigterm_as_keyboard_interrupt():
            return int(run_put_away_cli(args, argv))
    from pour.cli import run_cli

    with sigterm_as_keyboard_interrupt():  # `kill` stops a run as Ctrl-C does
        return int(run_cli(args, argv))


if __name__ == "__main__":
    sys.exit(main())
