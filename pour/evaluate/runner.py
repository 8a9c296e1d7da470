"""Run many episodes: in this process, in a pool of worker processes, or as Ray tasks; every finished episode
goes to the results store at once.

Workers are processes of our own, one episode at a time each, so a worker that dies (segfault, OOM kill) is
known exactly: its episode becomes an `error` record (retried by the next run) and a fresh worker takes its
place. Ctrl-C or SIGTERM (KeyboardInterrupt in this process) stops every worker within seconds and raises
`EvaluationInterrupted`; whatever had finished is already on disk. A worker whose parent dies (kill -9) ends
itself (the kernel's parent-death signal, and a check of its parent between episodes), so no orphan runs on.

The jobs may be an `EpisodePlan`, which builds each job only when it is run: a run of 10^9 episodes starts at
once and holds only the records it has finished. Every episode computes with one torch thread (in a worker and
in this process alike), so that its record does not depend on `--workers`.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
import threading
from contextlib import contextmanager
from dataclasses import replace
from multiprocessing.connection import Connection, wait
from typing import Any, Callable, Iterable, Iterator

from tqdm import tqdm

from commandline.interrupts import sigterm_as_keyboard_interrupt
from pour.evaluate.jobs import (
    EPISODE_TORCH_THREADS,
    EpisodeJob,
    EpisodePlan,
    OutputUnwritable,
    RunIdentity,
    check_scenes,
    error_record,
    identity_of,
    record_key,
    run_job,
)
from pour.evaluate.store import ResultsStore

OnResult = Callable[[dict[str, Any]], None]
WORKER_STOP_TIMEOUT_S = 5.0  # a worker that has not exited this long after SIGTERM is killed


class EvaluationInterrupted(Exception):
    """Ctrl-C stopped an evaluation; `finished` episodes of this run are in the results file."""

    def __init__(self, finished: int):
        super().__init__(f"interrupted after {finished} finished episodes")
        self.finished = finished


def threads_per_worker(workers: int) -> int:
    return max(1, (os.cpu_count() or 1) // max(1, workers))


def set_thread_budget(threads: int) -> None:
    """CPU threads for this process's libraries, read when they load: Mesa's llvmpipe shares the cores among
    the workers; the math libraries (OpenMP/torch, MKL) compute on `EPISODE_TORCH_THREADS`, since a convolution
    split over another number of threads rounds differently (a box edge at 256 against 257 px)."""
    os.environ["LP_NUM_THREADS"] = str(threads)
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(EPISODE_TORCH_THREADS)


def _end_with_parent(parent_pid: int) -> None:
    """Have the kernel send SIGTERM to this process when its parent dies (Linux), and end now if it already has."""
    try:
        import ctypes

        PR_SET_PDEATHSIG = 1
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    except (OSError, AttributeError):  # not Linux: the check between episodes remains
        pass
    if os.getppid() != parent_pid:
        os._exit(0)


@contextmanager
def _sigint_ignored() -> Iterator[None]:
    """Processes started inside inherit SIGINT ignored (Python keeps an inherited SIG_IGN), so Ctrl-C in a
    terminal reaches only this process, which stops them; no worker prints a KeyboardInterrupt traceback."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _worker_main(conn: Connection, threads: int, parent_pid: int) -> None:
    """A worker process: episodes in, records out, until it receives None, or its parent is gone (then it ends
    quietly: nobody is left to read a record or a traceback)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, lambda *_: os._exit(128 + signal.SIGTERM))
    _end_with_parent(parent_pid)
    set_thread_budget(threads)
    try:
        while True:
            job = conn.recv()
            if job is None or os.getppid() != parent_pid:
                return
            conn.send(run_job(job))
    except (EOFError, OSError):  # the parent closed the pipe or died
        return


class _Worker:
    def __init__(self, ctx, threads: int):
        self.conn, child_conn = ctx.Pipe()
        self.process = ctx.Process(target=_worker_main, args=(child_conn, threads, os.getpid()), daemon=True)
        with _sigint_ignored():
            self.process.start()
        child_conn.close()
        self.job: EpisodeJob | None = None

    def give(self, job: EpisodeJob) -> None:
        self.job = job
        self.conn.send(job)

    def stop(self) -> None:
        if self.process.is_alive():
            self.process.terminate()
        self.process.join(WORKER_STOP_TIMEOUT_S)
        if self.process.is_alive():
            self.process.kill()
            self.process.join()
        self.conn.close()


def pin_episode_threads() -> None:
    """This process computes its episodes on `EPISODE_TORCH_THREADS` math threads (torch, if loaded, at once)."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(EPISODE_TORCH_THREADS)
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(EPISODE_TORCH_THREADS)


def _run_serial(jobs: Iterator[EpisodeJob], on_result: OnResult) -> None:
    pin_episode_threads()
    for job in jobs:
        on_result(run_job(job))


class _Pending:
    """The jobs not yet handed out, taken one at a time from an iterator."""

    def __init__(self, jobs: Iterator[EpisodeJob]):
        self._jobs = jobs
        self._next = next(jobs, None)

    def __bool__(self) -> bool:
        return self._next is not None

    def take(self) -> EpisodeJob:
        job, self._next = self._next, next(self._jobs, None)
        return job


def _run_pool(jobs: Iterator[EpisodeJob], count: int, workers: int, on_result: OnResult) -> None:
    ctx = mp.get_context("spawn")  # each worker gets its own EGL context and MuJoCo state
    threads = threads_per_worker(workers)
    pool = [_Worker(ctx, threads) for _ in range(min(workers, count))]
    pending = _Pending(jobs)
    try:
        while pending or any(w.job is not None for w in pool):
            for i, w in enumerate(pool):
                if w.job is None and pending:
                    if not w.process.is_alive():  # died between episodes (killed from outside): replace it
                        w.stop()
                        pool[i] = w = _Worker(ctx, threads)
                    w.give(pending.take())
            busy = [w for w in pool if w.job is not None]
            ready = set(wait([w.conn for w in busy] + [w.process.sentinel for w in busy]))
            for i, w in enumerate(pool):
                if w.job is None:
                    continue
                if w.conn in ready or w.conn.poll():
                    try:
                        record = w.conn.recv()
                    except EOFError:  # died after it had started sending
                        record = None
                    if record is not None:
                        w.job = None
                        on_result(record)
                        continue
                if w.process.sentinel in ready or not w.process.is_alive():
                    w.process.join()
                    on_result(error_record(w.job, "the worker process running this episode crashed "
                                                  f"(exit code {w.process.exitcode})"))
                    w.stop()
                    pool[i] = _Worker(ctx, threads)
    finally:
        for w in pool:
            if w.job is None and w.process.is_alive():
                try:
                    w.conn.send(None)
                except OSError:
                    pass
            w.stop()


def _run_ray(jobs: Iterator[EpisodeJob], workers: int, address: str | None, on_result: OnResult) -> None:
    try:
        import ray
    except ImportError:
        raise ImportError("--backend ray needs Ray: pip install -e '.[ray]'") from None
    started_here = not ray.is_initialized()
    if started_here:
        if address is None:
            # Ray starts its workers at nice 15: beside any other busy process they got a sliver of the CPU and
            # an episode took 110 s instead of 7 s. A local cluster started here runs them at normal priority.
            os.environ.setdefault("RAY_worker_niceness", "0")
        ray.init(address=address, num_cpus=None if address else workers, include_dashboard=False,
                 log_to_driver=False)
    remote = ray.remote(num_cpus=1, max_retries=0)(run_job)
    pending = _Pending(jobs)
    refs: dict[Any, EpisodeJob] = {}
    try:
        while pending or refs:
            while pending and len(refs) < 2 * workers:  # a window in flight, not every job at once
                job = pending.take()
                refs[remote.remote(job)] = job
            ready, _ = ray.wait(list(refs), num_returns=1)
            job = refs.pop(ready[0])
            try:
                result = ray.get(ready[0])
            except Exception as err:  # the task's worker died
                result = error_record(job, f"the Ray worker running this episode crashed ({err!r})")
            on_result(result)
    finally:
        for ref in refs:  # Ctrl-C or a failed write: stop the episodes still running
            ray.cancel(ref, force=True)
        if started_here:
            ray.shutdown()


class _Identities:
    """The run identity of each job, computed once per distinct run (the weights hashed, the precision resolved)
    rather than once per episode."""

    def __init__(self) -> None:
        self._by_run: dict[EpisodeJob, RunIdentity] = {}

    def __call__(self, job: EpisodeJob) -> RunIdentity:
        run = replace(job, seed=0, target=None, record_dir=None)
        if run not in self._by_run:
            self._by_run[run] = identity_of(job)
        return self._by_run[run]


def run_evaluation(jobs: Iterable[EpisodeJob], results_path, workers: int = 1, backend: str = "local",
                   ray_address: str | None = None, progress: bool = True,
                   notify: Callable[[str], None] | None = None) -> list[dict[str, Any]]:
    """Run the jobs without a reusable result in `results_path`, appending each outcome as a JSON line (with
    its run identity) as it finishes. Returns the records of the requested jobs, in job order.

    `jobs`: an `EpisodePlan` (built lazily) or any iterable of jobs. `notify` receives one-line messages for the
    user (results reused, errors retried, a torn line dropped). The results file is locked for the run.
    Raises `sim.SceneConfigError` before any episode when a scene the jobs name is bad, `ResultsConflict` when
    the file holds another run's results for these modes (`ResultsLocked` while
    another run writes it), `ResultsCorrupt` for a line that is not a record, `EvaluationInterrupted` on Ctrl-C
    or SIGTERM, `ResultsWriteFailed` when a result cannot be written or the file vanished (the run stops at once,
    so do the workers) and `OutputUnwritable` when an episode's recording could not be written (a full disk).
    """
    if backend not in ("local", "ray"):
        raise ValueError(f"unknown backend '{backend}'; choose 'local' or 'ray'")
    if not isinstance(jobs, EpisodePlan):
        jobs = list(jobs)
    identity = _Identities()
    runs = jobs.runs() if isinstance(jobs, EpisodePlan) else jobs
    check_scenes(runs)
    identities = {job.perception: identity(job) for job in runs}
    store = ResultsStore(results_path)
    store.lock()
    try:
        return _run_locked(jobs, store, identities, identity, workers, backend, ray_address, progress,
                           notify or (lambda _: None))
    finally:
        store.unlock()


def _run_locked(jobs, store: ResultsStore, identities: dict[str, RunIdentity], identity: _Identities,
                workers: int, backend: str, ray_address: str | None, progress: bool,
                say: Callable[[str], None]) -> list[dict[str, Any]]:
    wanted = jobs.contains if isinstance(jobs, EpisodePlan) else {job.key() for job in jobs}.__contains__
    reuse = store.reusable(jobs, identities, wanted)
    records = dict(reuse.records)
    if reuse.torn_line_dropped:
        say(f"results: dropped the torn last line of {store.path} (a run stopped mid-write); its episode reruns")
    if records or reuse.errors_to_retry:
        say(f"results: reusing {len(records)} finished episodes from {store.path}"
            + (f"; retrying {reuse.errors_to_retry} that ended in error" if reuse.errors_to_retry else ""))
    store.prepare_for_append()
    stored_before = len(store.read()[0])
    count = len(jobs) - len(records)

    def todo() -> Iterator[EpisodeJob]:
        # the workers run the precision the identity names ("auto" was resolved here, once)
        for job in jobs:
            if job.key() not in records:
                yield replace(job, precision=identity(job).precision) if job.learned else job

    bar = tqdm(total=count, desc="episodes", unit="ep", disable=not progress)

    def on_result(record: dict[str, Any]) -> None:
        record["identity"] = identities[record["perception"]].to_dict()
        store.append(record)
        records[record_key(record)] = record
        bar.update(1)
        bar.set_postfix_str(f"seed {record['seed']} {record['perception']}: "
                            f"{'ok' if record.get('success') else record.get('failure_reason')}")
        if record.get("output_unwritable"):
            raise OutputUnwritable(record["output_unwritable"])

    try:
        with sigterm_as_keyboard_interrupt():
            if count <= 0:
                pass
            elif backend == "ray":
                _run_ray(todo(), workers, ray_address, on_result)
            elif workers <= 1:
                _run_serial(todo(), on_result)
            else:
                _run_pool(todo(), count, workers, on_result)
    except KeyboardInterrupt:
        # what reached the file, counted there: Ctrl-C may land between a record's write and its bookkeeping
        raise EvaluationInterrupted(len(store.read()[0]) - stored_before) from None
    finally:
        bar.close()
    return [records[job.key()] for job in jobs if job.key() in records]
