"""Do two revisions give the same episode records? The check that a refactoring changed no behaviour.

    python benchmarks/same_records.py --before REV [--seeds 0 20] [--modes oracle affordancenet]
                                      [--objects train] [--after REV]

Checks `REV` (and `--after`, default: the working tree) out into temporary git worktrees, runs the seeded
episodes of every mode in each (the two revisions side by side, one process each), and compares the records
field by field, leaving out what is wall-clock timing (`pour.record.WALL_CLOCK_FIELDS`, at any depth) or identity
(`identity`). Prints one line
per differing record and field, writes benchmarks/results/same_records.json, and exits 1 when any record differs.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from benchmarks._common import write_json
from pour.record import without_wall_clock

ROOT = Path(__file__).resolve().parents[1]
IDENTITY_FIELDS = {"identity"}  # the run identity names the commit, which differs by design

# Runs in the checked-out tree: its own modules, not this one's.
RUNNER = """
import json, sys
from pour.episode import run_episode
first, count, objects, out = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], sys.argv[4]
modes = sys.argv[5:]
with open(out, "w") as f:
    for mode in modes:
        for seed in range(first, first + count):
            record = run_episode(seed, perception=mode, objects=objects).to_dict()
            f.write(json.dumps({"mode": mode, **record}) + "\\n")
            f.flush()
"""


def _worktree(rev: str, where: Path) -> Path:
    path = where / rev.replace("/", "_")
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(path), rev], check=True,
                   capture_output=True)
    return path


def _launch(tree: Path, args: argparse.Namespace, out: Path) -> subprocess.Popen:
    cmd = [sys.executable, "-c", RUNNER, str(args.seeds[0]), str(args.seeds[1]), args.objects, str(out),
           *args.modes]
    return subprocess.Popen(cmd, cwd=tree, env={"PYTHONPATH": str(tree), **_env()})


def _env() -> dict:
    import os

    return {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}


def _records(path: Path) -> dict[tuple[str, int], dict]:
    out = {}
    for line in path.read_text().splitlines():
        r = json.loads(line)
        out[(r["mode"], r["seed"])] = {k: v for k, v in without_wall_clock(r).items() if k not in IDENTITY_FIELDS}
    return out


def compare(before: dict, after: dict) -> list[str]:
    """One line per (mode, seed, field) that differs, or a record present on one side only."""
    diffs = []
    for key in sorted(set(before) | set(after)):
        if key not in before or key not in after:
            diffs.append(f"{key[0]} seed {key[1]}: only {'after' if key in after else 'before'} has a record")
            continue
        b, a = before[key], after[key]
        for field in sorted(set(b) | set(a)):
            if b.get(field) != a.get(field):
                diffs.append(f"{key[0]} seed {key[1]}: {field} {b.get(field)!r} before, {a.get(field)!r} after")
    return diffs


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--before", required=True, help="git revision to compare against")
    p.add_argument("--after", default=None, help="git revision to compare (default: the working tree)")
    p.add_argument("--seeds", type=int, nargs=2, default=(0, 20), metavar=("FIRST", "COUNT"))
    p.add_argument("--modes", nargs="+", default=["oracle", "affordancenet"])
    p.add_argument("--objects", default="train", choices=("train", "novel", "primitives"))
    args = p.parse_args()
    with tempfile.TemporaryDirectory(prefix="same_records_") as tmp:
        tmp = Path(tmp)
        trees = {"before": _worktree(args.before, tmp)}
        trees["after"] = _worktree(args.after, tmp) if args.after else ROOT
        try:
            procs = {side: _launch(tree, args, tmp / f"{side}.jsonl") for side, tree in trees.items()}
            codes = {side: proc.wait() for side, proc in procs.items()}
            if any(codes.values()):
                print(f"an episode run failed: exit codes {codes}", file=sys.stderr)
                return 2
            before, after = _records(tmp / "before.jsonl"), _records(tmp / "after.jsonl")
        finally:
            for side, tree in trees.items():
                if tree != ROOT:
                    subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree)],
                                   capture_output=True)
    diffs = compare(before, after)
    for line in diffs:
        print(line)
    print(f"{len(after)} records compared ({', '.join(args.modes)}; seeds {args.seeds[0]}-"
          f"{args.seeds[0] + args.seeds[1] - 1}; {args.objects}): {len(diffs)} differences against {args.before}")
    write_json("same_records.json", {"before": args.before, "after": args.after or "working tree",
                                     "modes": args.modes, "seeds": list(args.seeds), "objects": args.objects,
                                     "records": len(after), "differences": diffs})
    return 1 if diffs else 0


if __name__ == "__main__":
    raise SystemExit(main())
