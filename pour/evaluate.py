"""Success-rate evaluation over many seeded episodes: a process pool (default) or Ray, results appended as JSON
lines as each episode finishes, a report with Wilson intervals, learned vs oracle side by side.

An interrupted run loses nothing: rerunning with the same results file skips the (seed, perception, target)
episodes already done. A worker that crashes turns into an `error` outcome for its episode.
"""

from __future__ import annotations

import importlib
import json
import math
import multiprocessing as mp
import os
import statistics
import time
import traceback
from collections import Counter
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

from tqdm import tqdm

PERCEPTION_MODES = ("affordancenet", "oracle")


@dataclass(frozen=True)
class EpisodeJob:
    """One episode to run. `target` None lets the seed choose the container."""

    seed: int
    perception: str
    target: str | None = None
    record_dir: str | None = None
    weights: str | None = None  # AffordanceNet checkpoint for perception="affordancenet"
    precision: str = "auto"  # AffordanceNet compute precision (perception/affordancenet/precision.py)
    runner: str = "pour.episode:run_episode"  # "module:function" that runs one episode (tests plug in fakes)

    def key(self) -> tuple[int, str, str | None]:
        return (self.seed, self.perception, self.target)


def recording_path(folder: Path | str, seed: int, perception: str) -> Path:
    """Where an episode's Rerun recording goes inside `folder`."""
    return Path(folder) / f"episode_seed{seed}_{perception}.rrd"


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95% Wilson score interval of a binomial proportion."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def run_job(job: EpisodeJob) -> dict[str, Any]:
    """Run one episode in this process and return its outcome as a JSON-ready dict (never raises)."""
    start = time.perf_counter()
    try:
        module_name, function_name = job.runner.split(":")
        run_episode = getattr(importlib.import_module(module_name), function_name)
        kwargs: dict[str, Any] = {"perception": job.perception, "target": job.target, "precision": job.precision}
        if job.weights is not None:
            kwargs["weights"] = Path(job.weights)
        if job.record_dir is not None:
            kwargs["record_path"] = recording_path(job.record_dir, job.seed, job.perception)
        outcome = run_episode(job.seed, **kwargs).to_dict()
    except Exception as err:  # an unexpected crash is an outcome too, never a lost run
        outcome = {"success": False, "failure_reason": "error",
                   "failure_detail": f"{type(err).__name__}: {err}\n{traceback.format_exc(limit=5)}"}
    outcome.update(seed=job.seed, perception=job.perception, requested_target=job.target,
                   wall_time=outcome.get("wall_time") or time.perf_counter() - start)
    return outcome


def _job_key(record: dict[str, Any]) -> tuple[int, str, str | None]:
    return (int(record["seed"]), str(record["perception"]), record.get("requested_target"))


def load_results(path: Path) -> list[dict[str, Any]]:
    """Read a JSON-lines results file; a torn last line (a run killed mid-write) is ignored."""
    if not path.exists():
        return []
    records = []
    for line in path.read_text().splitlines():
        line = line.strip()
        if not line:
            continue
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return records


def _error_record(job: EpisodeJob, detail: str) -> dict[str, Any]:
    return {"seed": job.seed, "perception": job.perception, "requested_target": job.target, "success": False,
            "failure_reason": "error", "failure_detail": detail}


def _needs_learned(jobs: list[EpisodeJob]) -> bool:
    return any(j.perception in ("affordancenet", "learned") for j in jobs)


def _prepare_process(learned: bool) -> None:
    """Before a process's first episode: load torchvision now when a job may use AffordanceNet (it cannot be
    loaded after rendering, see ``pour.prepare_learned_perception``); oracle-only processes skip the imports."""
    if learned:
        from pour import prepare_learned_perception

        prepare_learned_perception()


def init_worker(threads: int, learned: bool) -> None:
    """Set up an evaluation worker process before its first episode.

    ``threads``: CPU threads for its math and rendering libraries (OpenMP/torch, MKL, Mesa's llvmpipe), so that
    the workers share the cores instead of each starting one thread per core. ``learned``: some job of the batch
    uses AffordanceNet, so torchvision is loaded now, before the worker renders (see
    ``pour.prepare_learned_perception``); oracle-only workers skip those imports.
    """
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "LP_NUM_THREADS"):
        os.environ[var] = str(threads)
    _prepare_process(learned)
    if learned:
        import torch

        torch.set_num_threads(threads)


def threads_per_worker(workers: int) -> int:
    return max(1, (os.cpu_count() or 1) // max(1, workers))


def _run_pool(jobs: list[EpisodeJob], workers: int, on_result: Callable[[dict[str, Any]], None]) -> list[EpisodeJob]:
    """Run jobs in one process pool; returns the jobs left unfinished because a worker process died."""
    finished: set[tuple] = set()
    ctx = mp.get_context("spawn")  # each worker gets its own EGL context and MuJoCo state
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=init_worker,
                             initargs=(threads_per_worker(workers), _needs_learned(jobs))) as pool:
        futures = {pool.submit(run_job, job): job for job in jobs}
        try:
            for fut in as_completed(futures):
                on_result(fut.result())
                finished.add(futures[fut].key())
        except BrokenProcessPool:
            pass
    return [j for j in jobs if j.key() not in finished]


def _run_local(jobs: list[EpisodeJob], workers: int, on_result: Callable[[dict[str, Any]], None]) -> None:
    if workers <= 1:
        _prepare_process(_needs_learned(jobs))  # this process renders before a later learned job comes
        for job in jobs:
            on_result(run_job(job))
        return
    # When a worker dies (segfault, OOM kill) every unfinished future of its pool fails, so the culprit is not
    # known: retry the unfinished jobs in a fresh pool; a job caught in two crashes runs alone, and if it
    # crashes alone it becomes an `error` outcome.
    breaks: Counter = Counter()
    pending = list(jobs)
    while pending:
        suspects = [j for j in pending if breaks[j.key()] >= 2]
        for job in suspects:
            if _run_pool([job], 1, on_result):
                on_result(_error_record(job, "the worker process running this episode crashed"))
        pending = [j for j in pending if breaks[j.key()] < 2]
        if pending:
            pending = _run_pool(pending, workers, on_result)
            for job in pending:
                breaks[job.key()] += 1


def _run_job_in_ray_worker(job: EpisodeJob, learned: bool) -> dict[str, Any]:
    """A Ray task: a worker may run several jobs, so it loads torchvision first whenever the batch needs it."""
    _prepare_process(learned)
    return run_job(job)


def _run_ray(jobs: list[EpisodeJob], workers: int, address: str | None,
             on_result: Callable[[dict[str, Any]], None]) -> None:
    try:
        import ray
    except ImportError:
        raise SystemExit("--backend ray needs Ray: pip install -e '.[ray]'") from None
    started_here = not ray.is_initialized()
    if started_here:
        if address is None:
            # Ray starts its workers at nice 15: beside any other busy process they got a sliver of the CPU and
            # an episode took 110 s instead of 7 s. A local cluster started here runs them at normal priority.
            os.environ.setdefault("RAY_worker_niceness", "0")
        ray.init(address=address, num_cpus=None if address else workers, include_dashboard=False,
                 log_to_driver=False)
    remote = ray.remote(num_cpus=1, max_retries=0)(_run_job_in_ray_worker)
    learned = _needs_learned(jobs)
    refs = {remote.remote(job, learned): job for job in jobs}
    try:
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1)
            job = refs.pop(ready[0])
            try:
                result = ray.get(ready[0])
            except Exception as err:  # the task's worker died
                result = _error_record(job, repr(err))
            on_result(result)
    finally:
        if started_here:
            ray.shutdown()


def run_evaluation(jobs: Iterable[EpisodeJob], results_path: Path, workers: int = 1, backend: str = "local",
                   ray_address: str | None = None, progress: bool = True) -> list[dict[str, Any]]:
    """Run the jobs not yet in `results_path`, appending each outcome as one JSON line as it finishes.

    Returns every record of the requested jobs (old and new).
    """
    jobs = list(jobs)
    results_path.parent.mkdir(parents=True, exist_ok=True)
    existing = {_job_key(r): r for r in load_results(results_path)}
    if results_path.exists() and results_path.stat().st_size and not results_path.read_bytes().endswith(b"\n"):
        with results_path.open("a") as fh:  # end a line torn by a killed run, so the next record stands alone
            fh.write("\n")
    todo = [j for j in jobs if j.key() not in existing]
    bar = tqdm(total=len(todo), desc="episodes", unit="ep", disable=not progress)

    def on_result(record: dict[str, Any]) -> None:
        with results_path.open("a") as fh:
            fh.write(json.dumps(record, default=str) + "\n")
            fh.flush()
        existing[_job_key(record)] = record
        bar.update(1)
        bar.set_postfix_str(f"seed {record['seed']} {record['perception']}: "
                            f"{'ok' if record.get('success') else record.get('failure_reason')}")

    if todo:
        if backend == "ray":
            _run_ray(todo, workers, ray_address, on_result)
        elif backend == "local":
            _run_local(todo, workers, on_result)
        else:
            raise ValueError(f"unknown backend '{backend}'; choose 'local' or 'ray'")
    bar.close()
    return [existing[j.key()] for j in jobs if j.key() in existing]


@dataclass
class ModeSummary:
    """Aggregates of one perception mode."""

    perception: str
    episodes: int
    successes: int
    success_rate: float
    success_interval: tuple[float, float]
    mean_poured: float
    mean_poured_of_successes: float
    mean_spilled: float
    failure_reasons: dict[str, int] = field(default_factory=dict)
    mean_phase_times: dict[str, float] = field(default_factory=dict)
    mean_wall_time: float = 0.0
    failures: list[dict[str, Any]] = field(default_factory=list)


def summarise(records: list[dict[str, Any]]) -> dict[str, ModeSummary]:
    out = {}
    for mode in sorted({r["perception"] for r in records}):
        rs = [r for r in records if r["perception"] == mode]
        wins = [r for r in rs if r.get("success")]
        phases: dict[str, list[float]] = {}
        for r in rs:
            for k, v in (r.get("phase_times") or {}).items():
                phases.setdefault(k, []).append(float(v))
        out[mode] = ModeSummary(
            perception=mode, episodes=len(rs), successes=len(wins), success_rate=len(wins) / max(len(rs), 1),
            success_interval=wilson_interval(len(wins), len(rs)),
            mean_poured=statistics.fmean([float(r.get("poured_fraction", 0.0)) for r in rs]) if rs else 0.0,
            mean_poured_of_successes=statistics.fmean([float(r["poured_fraction"]) for r in wins]) if wins else 0.0,
            mean_spilled=statistics.fmean([float(r.get("spilled_fraction", 0.0)) for r in rs]) if rs else 0.0,
            failure_reasons=dict(Counter(r.get("failure_reason") for r in rs if not r.get("success"))),
            mean_phase_times={k: statistics.fmean(v) for k, v in sorted(phases.items())},
            mean_wall_time=statistics.fmean([float(r.get("wall_time", 0.0)) for r in rs]) if rs else 0.0,
            failures=[{"seed": r["seed"], "reason": r.get("failure_reason"),
                       "detail": str(r.get("failure_detail", ""))[:200]} for r in rs if not r.get("success")],
        )
    return out


def markdown_report(summaries: dict[str, ModeSummary]) -> str:
    modes = list(summaries)
    rows = [("episodes", lambda s: str(s.episodes)),
            ("success rate", lambda s: f"{100 * s.success_rate:.1f}%"),
            ("95% interval (Wilson)", lambda s: f"{100 * s.success_interval[0]:.1f}-{100 * s.success_interval[1]:.1f}%"),
            ("mean poured", lambda s: f"{s.mean_poured:.3f}"),
            ("mean poured (successes)", lambda s: f"{s.mean_poured_of_successes:.3f}"),
            ("mean spilled", lambda s: f"{s.mean_spilled:.3f}"),
            ("failures", lambda s: ", ".join(f"{k}: {v}" for k, v in sorted(s.failure_reasons.items(),
                                                                           key=lambda kv: str(kv[0]))) or "none"),
            ("mean wall time / episode (s)", lambda s: f"{s.mean_wall_time:.1f}")]
    phases = sorted({p for s in summaries.values() for p in s.mean_phase_times})
    rows += [(f"phase {p} (s sim)", lambda s, p=p: f"{s.mean_phase_times.get(p, float('nan')):.2f}") for p in phases]
    lines = ["| | " + " | ".join(modes) + " |", "| --- |" + " --- |" * len(modes)]
    lines += [f"| {name} | " + " | ".join(fn(summaries[m]) for m in modes) + " |" for name, fn in rows]
    return "\n".join(lines) + "\n"


def write_report(records: list[dict[str, Any]], json_path: Path | None, markdown_path: Path | None) -> dict:
    summaries = summarise(records)
    report = {mode: s.__dict__ for mode, s in summaries.items()}
    if json_path is not None:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(report, indent=2, default=str) + "\n")
    md = markdown_report(summaries)
    if markdown_path is not None:
        markdown_path.parent.mkdir(parents=True, exist_ok=True)
        markdown_path.write_text(md)
    return report
