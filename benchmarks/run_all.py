"""Run every benchmark, one after another, and write docs/benchmarks.md from their JSON results.

    python benchmarks/run_all.py [--quick] [--only NAME ...] [--skip NAME ...] [--docs-only] [--docs FILE]
                                 [--before REV]

Benchmarks (NAME): sim_timing, perception_latency, episode_oracle, episode_learned, episode_learned_record,
eval_scaling, eval_scaling_learned, data_and_training (eval_scaling*: episodes per hour with 1 and 2 workers,
oracle and learned). The three episode runs are benchmarks/episode_profile.py with oracle perception
without recording, AffordanceNet without recording, and AffordanceNet with a Rerun recording (the issue's real-time
targets). `--quick` uses the smallest settings (a smoke run, not figures to quote). `--docs-only` runs nothing and
rebuilds the markdown from the JSON files already in benchmarks/results/. The scripts run sequentially, each in
its own process, so one benchmark never competes with another; the 1-minute load average before each is kept
(benchmarks/results/run_all.json) and tables whose figures were taken under load (other processes on the CPUs)
are marked so.

`--before REV` also runs every chosen benchmark at git revision REV, checked out into a temporary worktree, just
before the working tree's run of the same benchmark, so that each before/after ratio is measured side by side on
one machine at one time. REV's results go to benchmarks/results/before/ (replacing what was there, with a
README naming the revision and the command) and the docs' "Before and after" table compares the two.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
from benchmarks._common import RESULTS, cpu_model, load_average, under_load

ROOT = HERE.parent
DOCS = ROOT / "docs" / "benchmarks.md"
META = RESULTS / "run_all.json"

# name -> (script, result file, full arguments, --quick arguments)
BENCHMARKS: dict[str, tuple[str, str, list[str], list[str]]] = {
    "sim_timing": ("sim_timing.py", "sim_timing.json", [], ["--repeats", "2", "--seconds", "1"]),
    "perception_latency": ("perception_latency.py", "perception_latency.json", [],
                           ["--runs", "1", "--train-iters", "1", "--skip-paper"]),
    "episode_oracle": ("episode_profile.py", "episode_profile.json", ["--perception", "oracle", "--no-record"],
                       ["--perception", "oracle", "--no-record", "--physics-seconds", "2"]),
    "episode_learned": ("episode_profile.py", "episode_profile_affordancenet.json",
                        ["--perception", "affordancenet", "--no-record"],
                        ["--perception", "affordancenet", "--no-record", "--physics-seconds", "2"]),
    "episode_learned_record": ("episode_profile.py", "episode_profile_affordancenet_record.json",
                               ["--perception", "affordancenet", "--record"],
                               ["--perception", "affordancenet", "--record", "--physics-seconds", "2"]),
    # episodes per hour, 1 and 2 workers: the oracle (eval_scaling) and the learned perception
    "eval_scaling": ("eval_scaling.py", "eval_scaling.json", [], ["--episodes", "2"]),
    "eval_scaling_learned": ("eval_scaling.py", "eval_scaling_learned.json",
                             ["--perception", "affordancenet", "--out", "{results}/eval_scaling_learned.json"],
                             ["--perception", "affordancenet", "--episodes", "2",
                              "--out", "{results}/eval_scaling_learned.json"]),
    "data_and_training": ("data_and_training.py", "data_and_training.json", [],
                          ["--images", "2", "--train-iters", "2"]),
}


def _run_one(name: str, root: Path, quick: bool, timeout: float | None) -> dict:
    """Run benchmark `name` from the tree at `root` (its own modules: `python -m`, run in `root`) writing into
    `root`'s benchmarks/results; returns what run_all.json keeps of the run."""
    script, result, full, small = BENCHMARKS[name]
    results = root / "benchmarks" / "results"
    args = [a.replace("{results}", str(results)) for a in (small if quick else full)]
    if script == "episode_profile.py":
        args = args + ["--out", str(results / result)]
    cmd = [sys.executable, "-m", f"benchmarks.{Path(script).stem}", *args]
    load0 = load_average()
    print(f"\n=== {name} in {root}: {' '.join(cmd[1:])} (load {load0})", flush=True)
    t0 = time.perf_counter()
    env = {**os.environ, "PYTHONPATH": str(root)}
    try:
        rc = subprocess.run(cmd, cwd=root, timeout=timeout, env=env).returncode
    except subprocess.TimeoutExpired:
        rc = "timeout"
    if rc != 0:
        print(f"!!! {name} failed (rc {rc})", flush=True)
    return {"command": " ".join(["python", *[c.replace(str(root) + "/", "") for c in cmd[1:]]]), "rc": rc,
            "wall_s": round(time.perf_counter() - t0, 1),
            "date": dt.datetime.now().astimezone().isoformat(timespec="seconds"), "load_average_start": load0,
            "quick": quick}


def run_benchmarks(names: list[str], quick: bool, timeout: float | None, before: str | None = None) -> dict:
    meta = json.loads(META.read_text()) if META.exists() else {}
    meta.setdefault("runs", {})
    if before is None:
        for name in names:
            meta["runs"][name] = _run_one(name, ROOT, quick, timeout)
            META.parent.mkdir(parents=True, exist_ok=True)
            META.write_text(json.dumps(meta, indent=2) + "\n")
        return meta
    with tempfile.TemporaryDirectory(prefix="run_all_before_") as tmp:
        tree = Path(tmp) / "tree"
        subprocess.run(["git", "worktree", "add", "--detach", str(tree), before], cwd=ROOT, check=True,
                       stdout=subprocess.DEVNULL)
        try:
            revision = subprocess.run(["git", "log", "-1", "--format=%h of %cI", before], cwd=ROOT, check=True,
                                      capture_output=True, text=True).stdout.strip()
            if BEFORE.is_dir():
                shutil.rmtree(BEFORE)
            BEFORE.mkdir(parents=True)
            meta["before"] = {"revision": before, "commit": revision, "runs": {}}
            for name in names:
                result = tree / "benchmarks" / "results" / BENCHMARKS[name][1]
                result.unlink(missing_ok=True)  # REV's committed figures are not this run's
                meta["before"]["runs"][name] = _run_one(name, tree, quick, timeout)
                if meta["before"]["runs"][name]["rc"] == 0 and result.exists():
                    shutil.copy(result, BEFORE / result.name)
                meta["runs"][name] = _run_one(name, ROOT, quick, timeout)
                META.parent.mkdir(parents=True, exist_ok=True)
                META.write_text(json.dumps(meta, indent=2) + "\n")
            (BEFORE / "README.md").write_text(
                f'"Before" is revision `{before}` ({revision}), run by `python benchmarks/run_all.py --before '
                f'{before}` in a temporary worktree, each benchmark just before the working tree\'s run of it, on '
                f'{dt.datetime.now().astimezone().isoformat(timespec="seconds")}.\n')
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return meta


# ---------------------------------------------------------------------------------------------- markdown
def _load(result: str, folder: Path = RESULTS) -> dict | None:
    path = folder / result
    return json.loads(path.read_text()) if path.exists() else None


BEFORE = RESULTS / "before"  # the results of the latest `--before REV` run (see BEFORE/README.md)


def _get(d: dict | None, *keys):
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return None
        d = d[k]
    return d


# (label, result file, key path, higher is better)
KEY_FIGURES = [
    ("episodes per hour, oracle, 2 workers", "eval_scaling.json", ("runs", "2", "episodes_per_hour"), True),
    ("episodes per hour, oracle, 1 worker", "eval_scaling.json", ("runs", "1", "episodes_per_hour"), True),
    ("episodes per hour, learned, 2 workers", "eval_scaling_learned.json", ("runs", "2", "episodes_per_hour"), True),
    ("episodes per hour, learned, 1 worker", "eval_scaling_learned.json", ("runs", "1", "episodes_per_hour"), True),
    ("lite inference s (2 threads)", "perception_latency.json", ("inference", "affordancenet_lite", "median_s"), False),
    ("Mask R-CNN R50-FPN inference s", "perception_latency.json", ("inference", "maskrcnn_resnet50_fpn", "median_s"),
     False),
    ("Mask R-CNN (fastest setting) / lite", "perception_latency.json", ("ratio_maskrcnn_over_lite",), True),
    ("Mask R-CNN / lite, both float32", "perception_latency.json", ("ratio_same_precision", "fp32"), True),
    ("physics RTF with liquid (sim_timing)", "sim_timing.json", ("physics_rtf_with_liquid",), True),
    ("episode RTF, oracle, first in its process", "episode_profile.json", ("cold_episode_rtf",), True),
    ("episode RTF, learned, first in its process", "episode_profile_affordancenet.json", ("cold_episode_rtf",), True),
    ("episode RTF, learned + recording, first in its process", "episode_profile_affordancenet_record.json",
     ("cold_episode_rtf",), True),
    ("episode RTF, learned, later episodes (warm)", "episode_profile_affordancenet.json", ("episode_rtf",), True),
    ("physics s per episode, learned", "episode_profile_affordancenet.json", ("phases_s", "physics"), False),
    ("ik_setup s per episode, learned", "episode_profile_affordancenet.json", ("phases_s", "ik_setup"), False),
    ("recording s per episode", "episode_profile_affordancenet_record.json", ("phases_s", "recording"), False),
    ("2 workers / 1 worker, episodes per hour", "eval_scaling.json", ("ratio_2_over_1",), True),
]


def _before_after() -> list[str]:
    if not BEFORE.is_dir():
        return []
    rows = []
    for label, result, keys, higher in KEY_FIGURES:
        b, a = _get(_load(result, BEFORE), *keys), _get(_load(result), *keys)
        if b is None:
            continue  # not measured in the before run
        gain = None
        if isinstance(a, (int, float)) and isinstance(b, (int, float)) and a and b:
            gain = f"{(a / b if higher else b / a):.2f}x"
        rows.append([label, b, a, gain])
    note = (BEFORE / "README.md").read_text().strip() if (BEFORE / "README.md").exists() else ""
    out = ["## Before and after", ""] + ([note, ""] if note else []) + [
        "One before run and one after run per figure: where the machine's speed drifts between the two (a shared "
        "VM), the ratio drifts with it; `benchmarks/throughput_ab.py` (above, when run) alternates the two sides "
        "over several rounds.", ""]
    return out + _table(["figure", "before", "after", "improvement"], rows)


def _throughput_abs() -> list[str]:
    """Every alternating-rounds comparison of `benchmarks/throughput_ab.py` in the results folder
    (`throughput_ab*.json`: one per workload, for example 8 episodes and the 100 of a full evaluation), fewest
    episodes first; the runs so far of one that did not finish (`partial`) are not a comparison and are left out."""
    runs = [r for path in RESULTS.glob("throughput_ab*.json") if not (r := json.loads(path.read_text())).get("partial")]
    out: list[str] = []
    for r in sorted(runs, key=lambda r: (r["episodes"], r["machine"]["date"])):
        out += _throughput_ab(r) + [""]
    return out[:-1]


def _throughput_ab(r: dict) -> list[str]:
    """One alternating-rounds comparison of `benchmarks/throughput_ab.py`."""
    def outcome(m: dict, side: str) -> str:
        o = m.get("outcomes", {}).get(side)
        if o is None:
            return "-"
        mean = o["mean_poured_of_successes"]
        return f"{o['successes']}/{o['episodes']}" + ("" if mean is None else f", {mean:.3f}")

    rows = [[mode, m["before_episodes_per_hour"], m["after_episodes_per_hour"], f"{m['ratio']:.2f}x",
             ", ".join(f"{x:.2f}" for x in m["round_ratios"]),
             f"{m['before_cpu_s_per_episode']:.2f} -> {m['after_cpu_s_per_episode']:.2f} ({m['cpu_ratio']:.2f}x)"
             if "cpu_ratio" in m else "-", outcome(m, "before"), outcome(m, "after")]
            for mode, m in r["modes"].items()]
    mach = r["machine"]
    return [f"## Before and after, alternating rounds of {r['episodes']} episodes", "",
            f"`python benchmarks/throughput_ab.py --before {r['before']} --rounds {r['rounds']} --episodes "
            f"{r['episodes']} --workers {r['workers']}` on {mach['date']} ({mach['cpu']}, {mach['cores']} cores): "
            f"before = `{r['before']}` ({r['before_commit']}) in a temporary worktree. Each round runs every mode "
            "before and after (before first in even rounds, after first in odd ones); episodes per hour are pooled "
            "over the rounds (all episodes / all wall time), each round's own ratio shows the spread. CPU seconds "
            "per episode: what the run's processes used (user + system, the workers included), pooled the same way; "
            "a VM's stolen time would not count in it (on the AMD EPYC VM it moved with the wall time all the same: its "
            "slow spells are slower cores, not stolen time).", ""] + _table(
        ["perception", "before episodes/h", "after episodes/h", "ratio (pooled)", "per-round ratios",
         "CPU s/episode before -> after", "successes before (mean poured of successes)", "after"], rows)


def _fmt(x, digits: int = 2) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.{digits}f}"
    return str(x)


def _table(header: list[str], rows: list[list]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(_fmt(c) for c in r) + " |" for r in rows]
    return out


def _provenance(name: str, data: dict, meta: dict) -> str:
    run = meta.get("runs", {}).get(name, {})
    m = data.get("machine") if isinstance(data.get("machine"), dict) else {}
    date = m.get("date") or run.get("date") or dt.datetime.fromtimestamp(
        (RESULTS / BENCHMARKS[name][1]).stat().st_mtime).astimezone().isoformat(timespec="seconds")
    load = m.get("load_average_start") or data.get("load_average_start") or run.get("load_average_start")
    cores = m.get("cores") or os.cpu_count()
    parts = [f"measured {date}"]
    if load:
        parts.append(f"load average at start {', '.join(f'{x:.2f}' for x in load)} on {cores} cores")
    else:
        parts.append("load not recorded")
    if run.get("command"):
        parts.append(f"`{run['command']}`")
    if run.get("quick"):
        parts.append("**quick smoke settings, not figures to quote**")
    text = "; ".join(parts)
    if under_load(load, cores):
        text = "**UNDER LOAD: other processes were using the CPUs, figures are pessimistic and noisy.** " + text
    return f"_{text}_" if not under_load(load, cores) else text


def _sim_timing(d: dict) -> list[str]:
    rows = [[f"render {k} (ms)", d.get(f"render_{k}_ms"), d.get(f"render_{k}_spread_ms")]
            for k in ("rgb", "depth", "labels", "rgb+depth+labels")]
    rows += [["physics RTF with liquid", d.get("physics_rtf_with_liquid"), ""],
             ["physics RTF without liquid", d.get("physics_rtf_without_liquid"), ""],
             ["liquid cost (ratio)", d.get("ratio_liquid_cost"), ""], ["reset (s)", d.get("reset_s"), ""]]
    return _table(["figure", "value", "spread"], rows)


def _perception(d: dict) -> list[str]:
    inf = d.get("inference", {})
    rows = [[k, v.get("precision", "fp32"), v.get("layout", ""), v.get("proposals", ""), v["median_s"], v["min_s"],
             v["max_s"], v["iqr_s"], v["runs"], v["params_M"], d.get("ratio_to_lite", {}).get(k)] for k, v in inf.items()]
    out = _table(["model (640x480, %s threads)" % d.get("threads", "?"), "precision", "layout", "proposals",
                  "median s", "min", "max", "IQR", "runs", "params M", "x lite"], rows)
    if "ratio_maskrcnn_over_lite" in d:
        same = d.get("ratio_same_precision") or {}
        out += ["", f"Mask R-CNN in its fastest setting / `lite` as the predictor runs it: "
                    f"**{d['ratio_maskrcnn_over_lite']:.2f}x** (the target's ratio). Torchvision's stock Mask R-CNN "
                    f"(float32, NCHW) / `lite`: {_fmt(d.get('ratio_stock_maskrcnn_over_lite'))}x. Within one "
                    "precision (each model in its faster layout): "
                    + ", ".join(f"{k} {v:.2f}x" for k, v in same.items()) + "."]
    for key in ("lite_stages_ms", "lite_stages_ms_fp32"):
        stages = d.get(key)
        if not stages:
            continue
        stages = dict(stages)
        precision = stages.pop("precision", "fp32")
        total = stages.get("predict call (total)") or 1.0
        out += ["", f"Where `lite`'s time goes in {precision} (each stage run on its own after the timed calls, "
                    "median ms):", ""]
        out += _table(["`lite` stage", "ms", "share"],
                      [[k, v, "" if k.startswith("predict call") else f"{100 * v / total:.0f}%"]
                       for k, v in stages.items()])
    tr = d.get("training")
    if tr:
        out += ["", f"`lite` training, batch {tr['batch_size']} of 640x480: **{tr['iters_per_s']:.3f} it/s** "
                    f"(median {tr['s_per_iter']['median_s']:.2f} s/iteration over {tr['iterations']})"]
    return out


def _episodes(runs: dict[str, dict]) -> list[str]:
    names = list(runs)
    phases = list(next(iter(runs.values()))["phases_s"])
    header = ["phase (wall s, share)"] + [f"{runs[n]['perception']}{' + recording' if runs[n]['record'] else ''}"
                                          for n in names]
    rows = [[p] + [f"{runs[n]['phases_s'].get(p, 0):.2f} ({100 * runs[n]['phases_fraction'].get(p, 0):.0f}%)"
                   for n in names] for p in phases]
    rows += [["**total wall s**"] + [f"{runs[n]['wall_s']:.2f}" for n in names],
             ["simulated s"] + [f"{runs[n]['simulated_s']:.2f}" for n in names],
             ["**episode RTF** (sim / wall)"] + [f"**{runs[n]['episode_rtf']:.2f}**" for n in names],
             ["episode RTF without reset / model load"] + [f"{runs[n]['episode_rtf_after_setup']:.2f}" for n in names],
             ["physics RTF inside the episode"] + [f"{runs[n]['physics_rtf_in_episode']:.1f}" for n in names],
             ["raw mj_step RTF, same scene, same run"] + [
                 f"{runs[n]['raw_physics']['rtf']:.1f} ({runs[n]['raw_physics']['simulated_s']:.0f} s sim)"
                 for n in names],
             ["raw physics RTF / episode RTF"] + [f"{runs[n]['ratio_raw_physics_rtf_over_episode_rtf']:.2f}"
                                                  for n in names],
             ["IK ms / call"] + [_fmt(runs[n]["per_call_ms"].get("ik"), 3) for n in names],
             ["physics ms / step"] + [_fmt(runs[n]["per_call_ms"].get("physics"), 3) for n in names],
             ["outcome"] + [("success" if runs[n]["outcome"]["success"] else runs[n]["outcome"]["failure_reason"])
                            + f" (seed {runs[n]['seed']}, {runs[n]['outcome']['target']})" for n in names]]
    return _table(header, rows)


def _eval(d: dict) -> list[str]:
    rows = [[k, v["episodes"], v["successes"], v["wall_s"], v["episode_wall_s"], f"{v['episodes_per_hour']:.0f}",
             d["ratio_to_first"].get(k), (v.get("load_average_start") or [None])[0]] for k, v in d["runs"].items()]
    out = _table(["workers", "episodes", "successes", "wall s", "sum of episode wall s", "episodes / hour",
                  "ratio", "load (1 min) at start"], rows)
    out += ["", f"{d['perception']} perception, seeds {d['seeds']}; same outcomes across worker counts: "
                f"{d.get('same_outcomes_across_worker_counts')}"]
    return out


def _data(d: dict) -> list[str]:
    rows = [[k, v["images"], v["seconds"], v["images_per_s"], d["generation_ratio_to_first"].get(k),
             (v.get("load_average_start") or [None])[0]] for k, v in d["generation"].items()]
    out = _table(["generator workers", "images", "seconds", "images / s", "ratio", "load (1 min) at start"], rows)
    tr = d.get("training")
    if tr:
        out += ["", f"`lite` training, batch {tr['batch_size']} of 640x480, {tr.get('threads')} threads: "
                    f"**{tr['iters_per_s']:.3f} it/s** (median {tr['s_per_iter']['median_s']:.2f} s/iteration over "
                    f"{tr['iterations']})"]
    return out


def _status(value, goal, data) -> str:
    if value is None:
        return "not measured"
    status = "met" if value >= goal else "not met"
    m = data.get("machine") if isinstance(data.get("machine"), dict) else {}
    if under_load(m.get("load_average_start") or data.get("load_average_start")):
        status += " (under load)"
    return status


def _targets(results: dict[str, dict]) -> list[str]:
    rows = []
    p = results.get("perception_latency")
    r = p and p.get("ratio_maskrcnn_over_lite")
    rows.append(["`lite` >= 10x faster than Mask R-CNN R50-FPN", "10x", _fmt(r) + "x" if r else "-",
                 _status(r, 10, p or {})])
    for name, goal, label in (("episode_learned_record", 1.0, "learned perception + recording >= real time"),
                              ("episode_learned", 3.0, "learned perception, no recording >= 3x real time")):
        e = results.get(name)
        # the slower of the cold (first in its process) and the warm episode: both are what users run
        v = e and min(x for x in (e.get("episode_rtf"), e.get("cold_episode_rtf")) if x is not None)
        rows.append([label, f"RTF {goal}", _fmt(v), _status(v, goal, e or {})])
    s = results.get("eval_scaling")
    v = s and s.get("ratio_2_over_1")
    rows.append(["2 workers >= 1.7x the episodes / hour of 1", "1.7x", _fmt(v) + "x" if v else "-",
                 _status(v, 1.7, s or {}) + (f", {s['runs']['1']['episodes']} episodes" if v else "")])
    return _table(["target", "goal", "measured", "status"], rows)


def write_docs(path: Path, meta: dict) -> None:
    results = {n: _load(BENCHMARKS[n][1]) for n in BENCHMARKS}
    load = meta.get("load_average_start")
    when = "when run_all started" if load else "when these docs were written"
    load = load or load_average()
    lines = ["# Benchmarks", "",
             "Generated by `python benchmarks/run_all.py` from the JSON in `benchmarks/results/`; every figure comes "
             "from one run of one script, ratios are taken within that run. RTF = simulated seconds / wall seconds.",
             "",
             f"Machine: **{cpu_model()}**, {os.cpu_count()} cores, no GPU; load average {when} "
             f"{', '.join(f'{x:.2f}' for x in load)}; written "
             f"{dt.datetime.now().astimezone().isoformat(timespec='seconds')}.", ""]
    if under_load(load):
        lines += ["> **Figures marked UNDER LOAD were measured while other processes used the CPUs** (1-minute load "
                  "average above a quarter of the cores): they are slower and noisier than an idle machine gives, "
                  "and scaling ratios (2 workers) say little then. Rerun on an idle machine before quoting them.", ""]
    lines += ["## Targets", ""] + _targets(results) + [""]
    for section in (_throughput_abs(), _before_after()):
        if section:
            lines += section + [""]
    sections = [("Simulator: render times and physics", "sim_timing", _sim_timing),
                ("Perception latency (random weights)", "perception_latency", _perception)]
    for title, name, fn in sections:
        if results[name]:
            lines += [f"## {title}", "", _provenance(name, results[name], meta), ""] + fn(results[name]) + [""]
    episodes = {n: results[n] for n in ("episode_oracle", "episode_learned", "episode_learned_record") if results[n]}
    if episodes:
        lines += ["## One episode: wall time by phase (benchmarks/episode_profile.py)", ""]
        lines += [f"- {n}: " + _provenance(n, d, meta) for n, d in episodes.items()] + [""]
        lines += _episodes(episodes) + [""]
        lines += ["Phases are exclusive (a phase's own time, not the timed calls inside it); `other` is the "
                  "controller's Python (skills, sequencer, stability checks). The raw physics RTF steps a fresh "
                  "reset of the same scene with the robot at home; Rerun's writer threads are not in `recording`.",
                  ""]
    for title, name, fn in (("Evaluation scaling, oracle (benchmarks/eval_scaling.py)", "eval_scaling", _eval),
                            ("Evaluation scaling, learned (benchmarks/eval_scaling.py --perception affordancenet)",
                             "eval_scaling_learned", _eval),
                            ("Data generation and training (benchmarks/data_and_training.py)", "data_and_training",
                             _data)):
        if results[name]:
            lines += [f"## {title}", "", _provenance(name, results[name], meta), ""] + fn(results[name]) + [""]
    missing = [n for n, d in results.items() if d is None]
    if missing:
        lines += [f"Not measured yet: {', '.join(missing)}.", ""]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines))
    print(f"wrote {path}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="smallest settings (smoke run)")
    p.add_argument("--only", nargs="+", choices=list(BENCHMARKS), default=None)
    p.add_argument("--skip", nargs="+", choices=list(BENCHMARKS), default=[])
    p.add_argument("--docs-only", action="store_true", help="run nothing; rebuild the markdown from the JSON")
    p.add_argument("--timeout", type=float, default=None, help="seconds per benchmark script")
    p.add_argument("--docs", type=Path, default=DOCS)
    p.add_argument("--before", metavar="REV", default=None,
                   help="also run each benchmark at this git revision (a temporary worktree), side by side")
    args = p.parse_args()
    names = [n for n in (args.only or BENCHMARKS) if n not in args.skip]
    load0 = load_average()
    if args.docs_only:
        meta = json.loads(META.read_text()) if META.exists() else {}
    else:
        print(f"{cpu_model()}, {os.cpu_count()} cores, load {load0}; running {names}", flush=True)
        meta = run_benchmarks(names, args.quick, args.timeout, args.before)
        meta["load_average_start"] = load0
        meta["date"] = dt.datetime.now().astimezone().isoformat(timespec="seconds")
        META.write_text(json.dumps(meta, indent=2) + "\n")
        failed = [n for n in names if meta["runs"][n]["rc"] != 0]
        if failed:
            print(f"failed: {failed}")
    write_docs(args.docs, meta)


if __name__ == "__main__":
    main()
