"""Put-away success rates over seeded episodes, by perception mode, tool family and container.

    python -m pour.put_away.evaluate --episodes 100 --perception both --objects train --out reports/put_away.jsonl

Each finished episode is appended to the JSON-lines file at once (a rerun of the same command skips the
(mode, seed) pairs it holds, so Ctrl-C loses nothing finished); the summary (Wilson 95% intervals) is written as
JSON and markdown beside it. Episodes run one after another in this process.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any, Iterable

from commandline.exit_codes import EXIT_CODES_HELP, CommandError, ExitCode, UsageError
from commandline.files import check_writable_file, write_atomically
from pour.stats import wilson_interval

MODES = ("oracle", "affordancenet")


def read_records(path: Path) -> list[dict[str, Any]]:
    """The records of a results file; a line that is not a record is one UsageError naming its number."""
    if not path.exists():
        return []
    out = []
    for number, line in enumerate(path.read_text(errors="replace").splitlines(), start=1):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            raise UsageError(f"{path} line {number} is not JSON; delete that line (or the file) and rerun") from None
        if not isinstance(rec, dict) or "seed" not in rec or "perception" not in rec:
            raise UsageError(f"{path} line {number} is not a put-away record; delete that line and rerun")
        out.append(rec)
    return out


def summarise(records: Iterable[dict[str, Any]]) -> dict[str, Any]:
    """Success by mode, and within each mode by tool family, by container and by failure reason."""
    by_mode: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for rec in records:
        by_mode[rec["perception"]].append(rec)
    out: dict[str, Any] = {}
    for mode, recs in sorted(by_mode.items()):
        ok = sum(bool(r["success"]) for r in recs)
        low, high = wilson_interval(ok, len(recs))

        def rates(key) -> dict[str, Any]:
            groups: dict[str, list[bool]] = defaultdict(list)
            for r in recs:
                groups[key(r)].append(bool(r["success"]))
            return {k: {"episodes": len(v), "successes": sum(v)} for k, v in sorted(groups.items())}

        out[mode] = {
            "episodes": len(recs), "successes": ok, "rate": ok / len(recs), "wilson95": [low, high],
            "by_tool_family": rates(lambda r: f"{r['tool']} {r['families'].get(r['tool'], '?')}"),
            "by_container": rates(lambda r: f"{r['target']} {r['families'].get(r['target'], '?')}"),
            "failures": dict(Counter(r["failure_reason"] for r in recs if not r["success"]).most_common()),
        }
    return out


def markdown(summary: dict[str, Any], title: str) -> str:
    lines = [f"# {title}", ""]
    for mode, s in summary.items():
        lo, hi = s["wilson95"]
        lines += [f"## {mode}: {s['successes']}/{s['episodes']} ({100 * s['rate']:.0f}%, Wilson 95% "
                  f"{100 * lo:.0f}-{100 * hi:.0f}%)", "", "| tool family | episodes | successes |", "|---|---:|---:|"]
        lines += [f"| {k} | {v['episodes']} | {v['successes']} |" for k, v in s["by_tool_family"].items()]
        lines += ["", "| container | episodes | successes |", "|---|---:|---:|"]
        lines += [f"| {k} | {v['episodes']} | {v['successes']} |" for k, v in s["by_container"].items()]
        lines += ["", "failures: " + (", ".join(f"{k} {v}" for k, v in s["failures"].items()) or "none"), ""]
    return "\n".join(lines) + "\n"


def run(seeds: range, modes: tuple[str, ...], objects: str, out: Path, weights=None, precision: str = "auto",
        progress: bool = True, sim=None) -> dict[str, Any]:
    """Run the episodes not yet in `out`, appending each record as it finishes; returns the summary of all.
    `sim`: the simulator to run on (default: the shipped scene's, drawing from `objects`)."""
    from tqdm import tqdm

    from pour.episode import make_perception
    from pour.put_away.episode import run_put_away_episode
    from sim import KitchenSim

    done = {(r["perception"], int(r["seed"])) for r in read_records(out) if r.get("objects") == objects}
    todo = [(m, s) for m in modes for s in seeds if (m, s) not in done]
    sim = sim or KitchenSim(family_set=objects)
    detectors = {m: make_perception(m, weights, precision) for m in modes if m != "oracle"}
    with out.open("a") as f:
        for mode, seed in tqdm(todo, desc="put-away episodes", disable=not progress):
            rec = run_put_away_episode(seed, perception=mode, objects=objects, sim=sim, detector=detectors.get(mode))
            f.write(json.dumps(rec.to_dict()) + "\n")
            f.flush()
    records = [r for r in read_records(out) if r.get("objects") == objects and r["perception"] in modes
               and int(r["seed"]) in seeds]
    return summarise(records)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, epilog=EXIT_CODES_HELP,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", type=int, default=20, help="seeded episodes per mode (default 20)")
    p.add_argument("--first-seed", type=int, default=0, help="the first seed (default 0)")
    p.add_argument("--perception", choices=(*MODES, "both"), default="both")
    p.add_argument("--objects", choices=("train", "novel", "primitives"), default="train")
    p.add_argument("--out", type=Path, default=Path("reports/put_away.jsonl"),
                   help="results (JSON lines); the summary goes beside it as .json and .md")
    args = p.parse_args(argv)
    try:
        if args.episodes < 1 or args.first_seed < 0:
            raise UsageError("--episodes must be >= 1 and --first-seed >= 0")
        out = args.out if args.out.suffix == ".jsonl" else args.out.with_suffix(".jsonl")
        out.parent.mkdir(parents=True, exist_ok=True)
        check_writable_file(out, "--out", ".jsonl")
        modes = MODES if args.perception == "both" else (args.perception,)
        seeds = range(args.first_seed, args.first_seed + args.episodes)
        summary = run(seeds, modes, args.objects, out)
        title = f"Put-away, objects {args.objects}, seeds {seeds.start}-{seeds.stop - 1}"
        write_atomically(out.with_suffix(".json"), json.dumps(summary, indent=2) + "\n")
        write_atomically(out.with_suffix(".md"), markdown(summary, title))
        print(markdown(summary, title))
        return int(ExitCode.OK)
    except CommandError as err:
        print(f"pour.put_away.evaluate: error: {err}", file=sys.stderr)
        return int(err.exit_code)
    except KeyboardInterrupt:
        print("pour.put_away.evaluate: interrupted; the finished episodes are kept, rerun to go on", file=sys.stderr)
        return int(ExitCode.INTERRUPTED)


if __name__ == "__main__":
    sys.exit(main())
