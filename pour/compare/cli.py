"""`python -m pour.compare BASE CANDIDATE`: the command line of a comparison, shared with `run_demo.py --baseline`.

Exit codes (`commandline.ExitCode`): 0 no significant drop, 1 a significant drop or one beyond --max-drop,
2 usage (a file that cannot be read or compared: one line naming it and the fix).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from commandline.exit_codes import CommandError, ExitCode, UsageError, run_command
from pour.stats import SIGNIFICANCE

DESCRIPTION = """Compare two evaluations (run_demo.py --report) seed by seed: the episodes of the same perception mode,
seed, family set, target and disturbance are paired; per mode it reports both sides' successes, the seeds that
flipped (with the run_demo.py command that reruns and records each), the exact McNemar test on the flips and the
change in mean poured fraction with a paired bootstrap 95% interval, and the same by target class, family and
failure reason. Details: docs/regression.md."""

EXIT_CODES_HELP = """exit codes:
  0    no significant drop in any perception mode
  1    a significant drop (McNemar one-sided p < --alpha) or a fall beyond --max-drop points in some mode
  2    usage: a file that cannot be read, or two evaluations that do not pair (one line names it and the fix)"""


@dataclass(frozen=True)
class CompareOptions:
    """How to decide and what to write. `max_drop`: percentage points (None: no limit); `out`: the markdown,
    JSON and PNG go beside it; `weights`: checkpoint files that rebuild a learned side's identity for its rerun
    command (the shipped weights are always looked at)."""

    alpha: float = SIGNIFICANCE
    max_drop: float | None = None
    out: Path | None = None
    junit: Path | None = None
    weights: tuple[str, ...] = ()
    recordings: str = "recordings/compare"
    resamples: int = 10000
    bootstrap_seed: int = 0


def summary_lines(comparison) -> list[str]:
    from pour.compare.output import left_out_lines, verdict_line

    c = comparison
    lines = [f"compared {c.paired} paired episodes ({len(c.left_out)} left out)"
             + (": " + "; ".join(left_out_lines(c)) if c.left_out else "")]
    for d in c.identity_differences:
        lines.append(f"  identity {d['mode']}: {d['field']} {d['base']} (base) -> {d['candidate']} (candidate)")
    for m in c.modes:
        g = m.overall
        lines.append(f"  {m.mode}: base {g.base_successes}/{g.pairs}, candidate {g.candidate_successes}/{g.pairs}; "
                     f"worse {g.mcnemar.worse}, better {g.mcnemar.better}; McNemar p {g.mcnemar.p_two_sided:.4g} "
                     f"(two-sided), {g.mcnemar.p_worse:.4g} (candidate worse); mean poured "
                     f"{g.poured_change.mean:+.3f} [{g.poured_change.low:+.3f}, {g.poured_change.high:+.3f}]")
        for f in m.flips:
            what = f"base ok, candidate {f.candidate_reason}" if f.direction == "worse" else \
                f"base {f.base_reason}, candidate ok"
            lines.append(f"    seed {f.seed} {f.target}: {what}   rerun: {f.rerun.candidate}")
    lines.append(verdict_line(c))
    return lines


def run_comparison(base: Path, candidate: Path, options: CompareOptions,
                   say: Callable[[str], None] = print) -> ExitCode:
    """Compare the evaluations at `base` and `candidate`, write what `options` asks for, print a summary;
    returns OK or REGRESSED. Raises `CommandError` (usage) for files that do not compare."""
    from pour.compare.analysis import compare
    from pour.compare.output import write_all
    from pour.compare.pairing import load_evaluation, pair

    pairing = pair(load_evaluation(base, "base"), load_evaluation(candidate, "candidate"))
    comparison = compare(pairing, options.alpha, options.max_drop, options.resamples, options.bootstrap_seed,
                         options.recordings, options.weights)
    for line in summary_lines(comparison):
        say(line)
    try:
        written = write_all(comparison, pairing, options.out, options.junit)
    except OSError as err:
        raise CommandError(f"writing the comparison failed ({err.strerror or err}); pass --out/--junit paths you "
                           "can write", ExitCode.ENVIRONMENT) from None
    if written:
        say("wrote " + ", ".join(str(p) for p in written))
    return ExitCode.REGRESSED if comparison.regressed else ExitCode.OK


def _probability(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0.0 < value < 1.0:
        raise argparse.ArgumentTypeError(f"must be a probability between 0 and 1 (e.g. 0.05), got {text!r}")
    return value


def _points(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0.0 <= value <= 100.0:
        raise argparse.ArgumentTypeError(f"must be percentage points between 0 and 100 (e.g. 5), got {text!r}")
    return value


def add_decision_arguments(p: argparse.ArgumentParser) -> None:
    """--alpha, --max-drop, --junit and --compare-weights: shared with run_demo.py --baseline."""
    p.add_argument("--alpha", type=_probability, default=SIGNIFICANCE,
                   help="significance of the one-sided exact McNemar test that the candidate is worse (default 0.05)")
    p.add_argument("--max-drop", type=_points, default=None, metavar="POINTS",
                   help="also fail when a mode's success rate falls by more than POINTS percentage points, "
                        "significant or not (default: no such limit)")
    p.add_argument("--junit", type=Path, default=None, metavar="FILE",
                   help="write JUnit XML: one test case per paired seed and mode, failed where the candidate failed "
                        "and the baseline did not")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m pour.compare", description=DESCRIPTION,
                                epilog=EXIT_CODES_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("base", type=Path, help="the baseline evaluation: a run_demo.py --report .json (its .jsonl "
                                           "beside it is read) or the .jsonl")
    p.add_argument("candidate", type=Path, help="the candidate evaluation, likewise")
    p.add_argument("--out", type=Path, default=None,
                   help="write OUT.md, OUT.json and OUT.png (success by target class, flipped seeds marked)")
    add_decision_arguments(p)
    p.add_argument("--weights", action="append", default=[], metavar="FILE",
                   help="a checkpoint a learned side ran with, so that its rerun command can name it (repeatable; "
                        "the shipped weights are always recognised)")
    p.add_argument("--recordings", default="recordings/compare",
                   help="folder the rerun commands record into (/candidate and /base under it)")
    p.add_argument("--resamples", type=int, default=10000, help="paired bootstrap resamples (default 10000)")
    p.add_argument("--bootstrap-seed", type=int, default=0, help="seed of the bootstrap's resampling (default 0)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    options = CompareOptions(args.alpha, args.max_drop, args.out, args.junit, tuple(args.weights), args.recordings,
                             max(1, args.resamples), args.bootstrap_seed)

    def compare() -> int:
        if args.out is not None and args.out.is_dir():
            raise UsageError(f"--out {args.out} is a folder; pass a path such as {args.out / 'compare'} "
                             "(.md, .json and .png are written beside it)")
        return int(run_comparison(args.base, args.candidate, options))

    return run_command("pour.compare", compare)
