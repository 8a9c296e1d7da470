"""Headless pick-and-pour in the simulated kitchen.

    python run_demo.py                                  # one episode, seed 0, shipped AffordanceNet weights
    python run_demo.py --perception oracle --seed 3     # ground-truth masks instead of the network
    python run_demo.py --episodes 100 --workers 2 --report reports/eval.json   # success rates, both modes

One episode prints a summary (detections, targets, phases, poured and spilled fractions, outcome) and writes a
Rerun recording under recordings/ (open it with `rerun FILE.rrd`). Several episodes run as an evaluation:
outcomes are appended to a JSON-lines file as they finish (a rerun skips finished seeds) and a report with
Wilson intervals is written as JSON and markdown.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

TARGETS = ("bowl", "cup", "pan")


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _non_negative_int(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seed", type=_non_negative_int, default=0,
                   help="seed of the (first) episode; episodes use seeds seed .. seed+episodes-1 (default 0)")
    p.add_argument("--episodes", type=_positive_int, default=1, help="number of seeded episodes (default 1)")
    p.add_argument("--perception", choices=("affordancenet", "oracle", "both"), default=None,
                   help="where the masks come from: the network on RGB ('affordancenet', default for one episode), "
                        "the simulator's ground truth ('oracle'), or 'both' side by side (default for several)")
    p.add_argument("--target", choices=TARGETS, default=None,
                   help="container to pour into (default: chosen by each seed)")
    p.add_argument("--weights", type=Path, default=None,
                   help="AffordanceNet checkpoint (default: perception/weights/affordancenet_lite.pt)")
    # the names of perception.affordancenet.precision.PRECISIONS, written out: the parser imports no torch
    p.add_argument("--precision", choices=("auto", "fp32", "bf16"), default="auto",
                   help="AffordanceNet compute precision: auto (bf16 convolutions where the CPU has bfloat16 in "
                        "hardware, else fp32), fp32 or bf16 (default auto)")
    p.add_argument("--workers", type=_positive_int, default=1, help="parallel episode processes (default 1)")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="'local' process pool, or 'ray' tasks (pip install -e '.[ray]')")
    p.add_argument("--ray-address", default=None, help="address of an existing Ray cluster (default: start one)")
    rec = p.add_mutually_exclusive_group()
    rec.add_argument("--record", dest="record", action="store_true", default=None,
                     help="write a Rerun recording per episode (default for a single episode)")
    rec.add_argument("--no-record", dest="record", action="store_false", help="write no recording")
    p.add_argument("--recordings", type=Path, default=Path("recordings"), help="folder for .rrd files")
    p.add_argument("--report", type=Path, default=None,
                   help="JSON report path for several episodes (default reports/eval.json); the per-episode "
                        "results go beside it as .jsonl and a markdown table as .md")
    p.add_argument("-v", "--verbose", action="count", default=0, help="more output (-v phases, -vv debug)")
    p.add_argument("-q", "--quiet", action="store_true", help="print only the outcome line(s)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from pour.cli import run_cli

    return run_cli(args)


if __name__ == "__main__":
    sys.exit(main())
