"""Robustness report: success rate against disturbance strength, open loop against closed loop, per perception.

    python -m pour.robustness --disturb container_shift bottle_shift --strengths 0 0.025 0.05 \\
        --perception affordancenet oracle --episodes 20 --seed 6000 --workers 2
    python -m pour.robustness --pairs none=0 container_shift=0.05 bottle_shift=0.03 --episodes 50   # chosen cells
    python -m pour.robustness --pairs bottle_shift=0.03@approach container_shift=0.05@lift   # later moments

Runs one evaluation (`pour.evaluate.run_evaluation`: resumable, Ctrl-C keeps what finished) per disturbance,
strength, loop and perception mode, each its own JSON-lines file under --out (default reports/robustness/), then
writes a table (docs/robustness.md) and a plot (docs/robustness.png, one panel per disturbance, 95% Wilson
intervals as bars). Strength 0 is the undisturbed episode, run once per loop and mode and shared by every panel.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

from pour.disturbance import Disturbance, DisturbanceKind, DisturbanceMoment
from pour.evaluate import EpisodeJob, EvaluationInterrupted, run_evaluation, summarise, wilson_interval
from commandline.exit_codes import ExitCode

LOOPS = {"closed": True, "open": False}


@dataclass(frozen=True)
class Condition:
    """One cell of the grid: a disturbance at a strength (m) and a moment, a loop, a perception mode."""

    disturbance: DisturbanceKind
    strength: float
    loop: str  # "closed" or "open"
    perception: str
    at: DisturbanceMoment = DisturbanceMoment.FIRST_LOOK

    @property
    def file_name(self) -> str:
        kind = "none" if self.strength == 0 else f"{self.disturbance.value}_{self.strength:g}"
        if self.strength > 0 and self.at is not DisturbanceMoment.FIRST_LOOK:
            kind += f"_at_{self.at.value}"
        return f"{kind}_{self.loop}_{self.perception}.jsonl"

    @property
    def panel(self) -> str:
        """The plot panel of its disturbance and moment."""
        return self.disturbance.value + ("" if self.at is DisturbanceMoment.FIRST_LOOK else f" at {self.at.value}")


def grid(disturbances: list[DisturbanceKind], strengths: list[float], loops: list[str],
         modes: list[str]) -> list[Condition]:
    """Every condition, the undisturbed ones (strength 0) once per loop and mode."""
    return grid_of_pairs([(kind, strength) for kind in disturbances for strength in strengths], loops, modes)


Pair = tuple[DisturbanceKind, float, DisturbanceMoment]


def grid_of_pairs(pairs: list[tuple[DisturbanceKind, float] | Pair], loops: list[str],
                  modes: list[str]) -> list[Condition]:
    """The conditions of each (disturbance, strength[, moment]) in each loop and mode, the undisturbed ones once."""
    cells: dict[str, Condition] = {}
    for kind, strength, *moment in pairs:
        at = moment[0] if moment and strength > 0 else DisturbanceMoment.FIRST_LOOK
        for loop in loops:
            for mode in modes:
                c = Condition(kind if strength > 0 else DisturbanceKind.NONE, strength, loop, mode, at)
                cells.setdefault(c.file_name, c)
    return list(cells.values())


def parse_pair(text: str) -> Pair:
    """'container_shift=0.05' -> (CONTAINER_SHIFT, 0.05, FIRST_LOOK); 'bottle_shift=0.03@approach' names the
    moment; 'none=0' is the undisturbed episode."""
    kind, _, rest = text.partition("=")
    strength, _, moment = rest.partition("@")
    try:
        d = Disturbance(DisturbanceKind(kind), float(strength), DisturbanceMoment(moment or "first_look"))
    except ValueError as err:
        raise argparse.ArgumentTypeError(
            f"expected KIND=METRES[@MOMENT] with KIND one of {[k.value for k in DisturbanceKind]} and MOMENT one "
            f"of {[m.value for m in DisturbanceMoment]}, got {text!r} ({err})") from None
    return d.kind, d.strength, d.at


def run_condition(c: Condition, seed: int, episodes: int, workers: int, out: Path) -> list[dict]:
    jobs = [EpisodeJob(s, c.perception, objects="train", disturbance=c.disturbance.value,
                       disturbance_strength=c.strength, closed_loop=LOOPS[c.loop], disturbance_at=c.at.value)
            for s in range(seed, seed + episodes)]
    print(f"{c.perception} {c.loop} loop, {c.panel} {c.strength:g} m: {episodes} episodes", flush=True)
    return run_evaluation(jobs, out / c.file_name, workers=workers, progress=True)


def table(results: dict[Condition, list[dict]]) -> list[str]:
    lines = ["| disturbance | strength (m) | when | loop | perception | success | Wilson 95% | failures |",
             "|---|---:|---|---|---|---:|---|---|"]
    for c, records in results.items():
        s = summarise(records)[c.perception]
        lo, hi = wilson_interval(s.successes, s.episodes)
        failures = ", ".join(f"{k} {v}" for k, v in sorted(s.failure_reasons.items())) or "-"
        when = "-" if c.strength == 0 else c.at.value
        lines.append(f"| {c.disturbance.value} | {c.strength:g} | {when} | {c.loop} | {c.perception} | "
                     f"{s.successes}/{s.episodes} | {100 * lo:.1f}-{100 * hi:.1f}% | {failures} |")
    return lines


def plot(results: dict[Condition, list[dict]], panels: list[str], path: Path) -> None:
    """One panel per disturbance and moment (`Condition.panel`), the undisturbed cells in each."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 3.8), squeeze=False)
    for ax, panel in zip(axes[0], panels):
        for loop in LOOPS:
            for mode in sorted({c.perception for c in results}):
                points = sorted((c.strength, summarise(r)[mode]) for c, r in results.items()
                                if c.loop == loop and c.perception == mode
                                and (c.panel == panel or c.disturbance is DisturbanceKind.NONE))
                if not points:
                    continue
                xs = [100 * x for x, _ in points]
                rates = [s.success_rate for _, s in points]
                bounds = [wilson_interval(s.successes, s.episodes) for _, s in points]
                err = [[max(r - lo, 0.0) for r, (lo, _) in zip(rates, bounds)],
                       [max(hi - r, 0.0) for r, (_, hi) in zip(rates, bounds)]]  # float ties at 0 and 1
                ax.errorbar(xs, rates, yerr=err, marker="o", capsize=3, linestyle="-" if loop == "closed" else "--",
                            label=f"{mode}, {loop} loop")
        ax.set_title(panel)
        ax.set_xlabel("strength (cm)")
        ax.set_ylabel("success rate")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m pour.robustness", description=__doc__.split("\n")[0])
    p.add_argument("--disturb", nargs="+", default=["container_shift", "bottle_shift"],
                   choices=[k.value for k in DisturbanceKind if k is not DisturbanceKind.NONE])
    p.add_argument("--strengths", type=float, nargs="+", default=[0.0, 0.025, 0.05], help="metres")
    p.add_argument("--pairs", nargs="+", type=parse_pair, default=None, metavar="KIND=M",
                   help="run these (disturbance, strength) pairs instead of every --disturb x --strengths one, "
                        "e.g. none=0 container_shift=0.05 bottle_shift=0.03; KIND=M@MOMENT shifts at a later moment "
                        "(approach, lift: run_demo.py --disturb-at)")
    p.add_argument("--loops", nargs="+", choices=list(LOOPS), default=list(LOOPS))
    p.add_argument("--perception", nargs="+", choices=("affordancenet", "oracle"), default=["affordancenet"])
    p.add_argument("--episodes", type=int, default=20, help="seeded episodes per condition")
    p.add_argument("--seed", type=int, default=6000, help="first seed (the same seeds in every condition)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", type=Path, default=Path("reports/robustness"), help="folder of the results files")
    p.add_argument("--table", type=Path, default=Path("docs/robustness.md"))
    p.add_argument("--figure", type=Path, default=Path("docs/robustness.png"))
    args = p.parse_args(argv)
    if args.episodes < 1 or any(not 0 <= s <= 1 for s in args.strengths):
        p.error("--episodes must be >= 1 and every --strengths value a distance in metres between 0 and 1")
    if args.pairs is not None:
        cells = grid_of_pairs(sorted(args.pairs, key=lambda pair: pair[1]), args.loops, args.perception)
    else:
        cells = grid([DisturbanceKind(k) for k in args.disturb], sorted(set(args.strengths)), args.loops,
                     args.perception)
    panels = list(dict.fromkeys(c.panel for c in cells if c.disturbance is not DisturbanceKind.NONE))
    results: dict[Condition, list[dict]] = {}
    try:
        for c in cells:
            results[c] = run_condition(c, args.seed, args.episodes, args.workers, args.out)
    except EvaluationInterrupted as err:
        print(f"interrupted ({err}); rerun the same command to go on", file=sys.stderr)
        return ExitCode.INTERRUPTED
    command = "python -m pour.robustness " + " ".join(argv if argv is not None else sys.argv[1:])
    lines = ["# Robustness: success against disturbance strength", "",
             f"`{command}` (seeds {args.seed}-{args.seed + args.episodes - 1}, train families; the plot is "
             f"`{args.figure}`).", "", *table(results), ""]
    args.table.parent.mkdir(parents=True, exist_ok=True)
    args.table.write_text("\n".join(lines))
    print("\n".join(lines))
    if panels:  # a panel per disturbance; undisturbed cells alone make none
        plot(results, panels, args.figure)
        print(f"wrote {args.table} and {args.figure}")
    else:
        print(f"wrote {args.table}")
    return ExitCode.OK


if __name__ == "__main__":
    sys.exit(main())
