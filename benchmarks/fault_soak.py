"""Fault-injection soak: an oracle evaluation through `run_demo.py`, disturbed every few finished episodes by a
kill -9 of a worker, a SIGTERM of the whole run or a kill -9 of the run (then the same command is started again),
until it ends; then every seed must be recorded exactly once with the outcome of an undisturbed run of the same
seeds.

    python benchmarks/fault_soak.py [--episodes 200] [--workers 2] [--every 20 40] [--first-seed 300000]

The undisturbed run writes reports/fault_soak/reference.json(l) (reused when it is complete), the disturbed one
reports/fault_soak/faults.json(l); both are plain `run_demo.py --perception oracle --no-record` evaluations. After
a kill -9 of the run its workers must end by themselves (no orphan is left); the count of orphans found is in the
summary. Prints the summary and writes it to benchmarks/results/fault_soak.json; exits 1 when a seed is missing,
recorded twice, or differs from the undisturbed run, or an orphan was left.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

from benchmarks._common import machine, write_json

REPO = Path(__file__).resolve().parents[1]
FAULTS = ("kill_worker", "sigterm_run", "kill_run")
OUTCOME_FIELDS = ("success", "failure_reason", "poured_fraction", "spilled_fraction", "target")
ORPHAN_WAIT_S = 15.0  # a worker of a killed run ends within its current episode's next check (the kernel's signal)


def children(pid: int) -> list[int]:
    """Process ids whose parent is `pid` (from /proc)."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    out.append(int(entry.name))
            except (OSError, IndexError, ValueError):
                pass
    return out


def alive(pid: int) -> bool:
    try:
        state = (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def count_lines(path: Path) -> int:
    return path.read_bytes().count(b"\n") if path.exists() else 0


def command(args: argparse.Namespace, report: Path) -> list[str]:
    return [sys.executable, str(REPO / "run_demo.py"), "--perception", "oracle", "--seed", str(args.first_seed),
            "--episodes", str(args.episodes), "--workers", str(args.workers), "--no-record", "--report",
            str(report), "-q"]


def run_plain(args: argparse.Namespace, report: Path) -> int:
    return subprocess.run(command(args, report), cwd=REPO, stdout=subprocess.DEVNULL).returncode


def run_with_faults(args: argparse.Namespace, report: Path, rng: random.Random) -> dict:
    """Start the run, inject a fault after every 20-40 (`--every`) newly finished episodes, restart it after
    faults that end it, until one run ends by itself."""
    results = report.with_suffix(".jsonl")
    faults: Counter = Counter()
    orphans = starts = 0
    log = report.with_suffix(".log").open("a")
    while True:
        proc = subprocess.Popen(command(args, report), cwd=REPO, stdout=log, stderr=log)
        starts += 1
        base = count_lines(results)
        due = base + rng.randint(*args.every)
        fault = None
        while proc.poll() is None:
            time.sleep(0.5)
            if count_lines(results) < due:
                continue
            workers = [pid for pid in children(proc.pid) if alive(pid)
                       and b"resource_tracker" not in Path(f"/proc/{pid}/cmdline").read_bytes()]
            fault = rng.choice(FAULTS if workers else FAULTS[1:])
            faults[fault] += 1
            if fault == "kill_worker":
                os.kill(rng.choice(workers), signal.SIGKILL)
                due = count_lines(results) + rng.randint(*args.every)
                fault = None
                continue
            os.kill(proc.pid, signal.SIGTERM if fault == "sigterm_run" else signal.SIGKILL)
            proc.wait()
            deadline = time.monotonic() + ORPHAN_WAIT_S
            while any(alive(pid) for pid in workers) and time.monotonic() < deadline:
                time.sleep(0.2)
            left = [pid for pid in workers if alive(pid)]
            orphans += len(left)
            for pid in left:
                os.kill(pid, signal.SIGKILL)
            break
        if fault is None and proc.returncode in (0, 1):  # ended by itself: every episode has a result
            return {"faults": dict(faults), "starts": starts, "orphans_left": orphans, "last_exit": proc.returncode}
        if fault is None and proc.returncode != 5:  # 5: episodes crashed (killed workers); the rerun retries them
            raise RuntimeError(f"the run ended with exit {proc.returncode}; see {report.with_suffix('.log')}")


def final_results(path: Path) -> tuple[dict[int, dict], Counter]:
    """The result (non-error) line of each seed, and how many result lines each seed has."""
    latest, counts = {}, Counter()
    for line in path.read_text().splitlines():
        record = json.loads(line)
        if record.get("failure_reason") != "error":
            counts[record["seed"]] += 1
            latest[record["seed"]] = record
    return latest, counts


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--first-seed", type=int, default=300_000)
    p.add_argument("--every", type=int, nargs=2, default=(20, 40), metavar=("MIN", "MAX"),
                   help="finished episodes between two faults (drawn uniformly, default 20 40)")
    p.add_argument("--fault-seed", type=int, default=0, help="seed of the faults' timing and choice")
    p.add_argument("--out", type=Path, default=Path("reports/fault_soak"))
    args = p.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    reference, faulty = args.out / "reference.json", args.out / "faults.json"
    for path in (faulty, faulty.with_suffix(".jsonl"), faulty.with_suffix(".md")):
        path.unlink(missing_ok=True)
    t0 = time.perf_counter()
    code = run_plain(args, reference)  # reuses a complete reference of the same seeds
    if code not in (0, 1):
        print(f"the undisturbed run failed (exit {code})")
        return 1
    t_reference = time.perf_counter() - t0
    injected = run_with_faults(args, faulty, random.Random(args.fault_seed))
    t_faults = time.perf_counter() - t0 - t_reference
    want = set(range(args.first_seed, args.first_seed + args.episodes))
    ref, _ = final_results(reference.with_suffix(".jsonl"))
    got, counts = final_results(faulty.with_suffix(".jsonl"))
    differ = sorted(s for s in want & set(got) & set(ref)
                    if any(got[s].get(f) != ref[s].get(f) for f in OUTCOME_FIELDS))
    summary = {
        "episodes": args.episodes, "workers": args.workers, "first_seed": args.first_seed, "every": list(args.every),
        **injected,
        "error_lines": sum(json.loads(x).get("failure_reason") == "error"
                           for x in faulty.with_suffix(".jsonl").read_text().splitlines()),
        "missing_seeds": sorted(want - set(got)), "seeds_recorded_twice": sorted(s for s, n in counts.items() if n > 1),
        "differing_seeds": differ, "successes": sum(bool(got[s].get("success")) for s in got),
        "reference_successes": sum(bool(ref[s].get("success")) for s in ref),
        "wall_s": {"reference": round(t_reference, 1), "with_faults": round(t_faults, 1)},
        "machine": machine(),
    }
    ok = not (summary["missing_seeds"] or summary["seeds_recorded_twice"] or differ or summary["orphans_left"])
    summary["ok"] = ok
    print(json.dumps(summary, indent=2))
    write_json("fault_soak.json", summary)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
