"""The fast test loop's wall time: the README's parallel command beside the same tests in one process.

    python -m benchmarks.fast_loop [--repeats 2]

Runs `python -m pytest -m "not slow" -q` and the README's `... -n auto --dist worksteal` alternately, `--repeats`
times each, in this checkout, and prints each run's wall time, the medians and their ratio (serial / parallel).
Alternating the two keeps a slow spell of the machine from landing on one of them only. Writes JSON to
benchmarks/results/fast_loop.json (`--out` to change).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path

from benchmarks._common import load_average, machine, under_load, write_json

ROOT = Path(__file__).resolve().parent.parent
BASE = [sys.executable, "-m", "pytest", "-m", "not slow", "-q", "-p", "no:cacheprovider"]
VARIANTS = {"serial": [], "parallel": ["-n", "auto", "--dist", "worksteal"]}


def run_once(extra: list[str]) -> float:
    """Wall seconds of one fast-loop run; raises when the tests fail (a failing loop is no time to report)."""
    t0 = time.perf_counter()
    done = subprocess.run(BASE + extra, cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"the fast loop failed ({' '.join(extra) or 'serial'}):\n{done.stdout[-2000:]}")
    return wall


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.fast_loop", description=__doc__.split("\n")[0])
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    load0 = load_average()
    walls: dict[str, list[float]] = {name: [] for name in VARIANTS}
    for i in range(args.repeats):
        for name, extra in VARIANTS.items():
            walls[name].append(run_once(extra))
            print(f"run {i + 1} {name:8s} {walls[name][-1]:6.1f} s", flush=True)
    median = {name: statistics.median(w) for name, w in walls.items()}
    ratio = median["serial"] / median["parallel"]
    print(f"median serial {median['serial']:.1f} s, parallel {median['parallel']:.1f} s: {ratio:.2f}x")
    if under_load(load0):
        print(f"NOTE: measured under load (load average {load0})")
    results = {"machine": machine(), "load_average": load0, "walls_s": walls, "median_s": median,
               "serial_over_parallel": ratio, "command": " ".join(BASE[1:] + VARIANTS["parallel"])}
    write_json("fast_loop.json", results, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
