"""An evaluation under faults and bad input: a failed report write, a disturbance that did not happen, SIGTERM,
a killed parent, two runs on one results file, a vanished or edited results file, full disks, huge or
hostile --episodes/--workers, and worker-count independence of the records. Episodes are stand-ins
(`tests/fake_episodes.py`) except where a real one is needed."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from dataclasses import replace
from pathlib import Path

import pytest

import pour.cli
import run_demo
from commandline import files
from commandline.exit_codes import ExitCode, UsageError
from commandline.interrupts import sigterm_as_keyboard_interrupt
from pour import preflight
from pour.evaluate import (
    EpisodeJob,
    EpisodePlan,
    EvaluationInterrupted,
    ResultsCorrupt,
    ResultsLocked,
    ResultsStore,
    ResultsWriteFailed,
    identity_of,
    run_evaluation,
    summarise,
)
from pour.evaluate import jobs as jobs_module
from pour.record import without_wall_clock
from pour.evaluate.report import markdown_report

FAKE = "tests.fake_episodes:run"
ROOT = Path(__file__).resolve().parents[1]


def _lines(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


@pytest.fixture
def fake_cli(monkeypatch):
    """`run_demo.main` with stand-in episodes and no renderer or weights check: the CLI's own handling."""
    real = pour.cli.run_evaluation

    def with_fake_episodes(plan, *args, **kwargs):
        runs = [replace(r, runner=FAKE) for r in plan.runs()]
        return real(EpisodePlan(runs, plan.first_seed, plan.episodes), *args, **kwargs)

    monkeypatch.setattr(pour.cli, "run_evaluation", with_fake_episodes)
    monkeypatch.setattr(pour.cli, "_preflight", lambda *a, **k: None)

    def run(*argv: str) -> int:
        return run_demo.main(["--perception", "oracle", "--no-record", "-q", *argv])

    return run


def _error_lines(err: str) -> list[str]:
    return [line for line in err.splitlines() if line.startswith("run_demo.py: error:")]


# ---------------------------------------------------------------------------------------------- the report
def test_a_failed_report_write_is_exit_3_keeps_every_result_and_leaves_no_empty_report(fake_cli, tmp_path,
                                                                                       monkeypatch, capsys):
    report = tmp_path / "eval.json"
    real_write = files.write_atomically

    def full_for_reports(path, data):
        if Path(path).suffix in (".json", ".md"):
            raise OSError(28, "No space left on device")
        real_write(path, data)

    monkeypatch.setattr("pour.evaluate.report.write_atomically", full_for_reports)
    code = fake_cli("--episodes", "3", "--report", str(report))
    err = capsys.readouterr().err
    (line,) = _error_lines(err)
    assert code == ExitCode.ENVIRONMENT and "No space left" in line and str(report.with_suffix(".jsonl")) in line
    assert not report.exists() and not report.with_suffix(".md").exists()
    assert [r["seed"] for r in _lines(report.with_suffix(".jsonl"))] == [0, 1, 2]  # nothing lost
    monkeypatch.setattr("pour.evaluate.report.write_atomically", real_write)
    assert fake_cli("--episodes", "3", "--report", str(report)) == ExitCode.OK  # the rerun writes it, runs nothing
    assert json.loads(report.read_text())["oracle"]["episodes"] == 3 and len(_lines(report.with_suffix(".jsonl"))) == 3


# ---------------------------------------------------------------------------------------------- disturbances
def _record(seed: int, success: bool, applied: bool | None) -> dict:
    disturbance = None if applied is None else {"kind": "container_shift", "strength_m": 1.0, "applied": applied,
                                                "note": "" if applied else "no free spot at that distance: not moved"}
    return {"seed": seed, "perception": "oracle", "success": success, "poured_fraction": 0.9 if success else 0.0,
            "failure_reason": None if success else "spilled", "disturbance": disturbance}


def test_a_disturbance_that_could_not_be_applied_is_counted_apart_and_said():
    records = [_record(0, True, False), _record(1, True, False), _record(2, False, True), _record(3, True, True)]
    s = summarise(records)["oracle"]
    assert (s.episodes, s.successes, s.disturbance_not_applied) == (2, 1, 2)  # only the disturbed ones are rated
    assert s.success_rate == 0.5 and "no free spot" in s.disturbance_not_applied_note
    assert "| disturbance not applied (not counted) | 2 (no free spot" in markdown_report({"oracle": s})
    assert summarise([_record(0, True, None)])["oracle"].disturbance_not_applied == 0  # no disturbance asked


# ---------------------------------------------------------------------------------------------- signals
def test_sigterm_raises_keyboard_interrupt_inside_and_not_after():
    with pytest.raises(KeyboardInterrupt):
        with sigterm_as_keyboard_interrupt():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL


def sleeping_runner(seed: int, **kwargs):
    """A stand-in episode: quick for seeds 0 and 1, 30 s for the others (a worker stopped or orphaned then is
    inside an episode that would outlive the test's patience)."""
    from tests.fake_episodes import run

    if seed >= 2:
        time.sleep(30)
    return run(seed, **kwargs)


DRIVER = textwrap.dedent("""
    import sys
    from pour.evaluate import EpisodeJob, EvaluationInterrupted, run_evaluation
    jobs = [EpisodeJob(s, "oracle", runner="tests.test_evaluation_faults:sleeping_runner") for s in range(40)]
    try:
        run_evaluation(jobs, sys.argv[1], workers=2, progress=False)
    except EvaluationInterrupted as err:
        print("INTERRUPTED", err.finished, flush=True)
        sys.exit(130)
""")


def _children(pid: int) -> list[int]:
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text().rsplit(")", 1)[1].split()
                cmdline = (entry / "cmdline").read_bytes()
            except OSError:
                continue
            if int(stat[1]) == pid and stat[0] != "Z" and b"resource_tracker" not in cmdline:
                out.append(int(entry.name))
    return out


def _alive(pid: int) -> bool:
    try:
        return (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _start_driver(results: Path) -> tuple[subprocess.Popen, list[int]]:
    proc = subprocess.Popen([sys.executable, "-c", DRIVER, str(results)], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (results.exists() and results.read_text().count("\n") >= 2):
        time.sleep(0.1)
    workers = _children(proc.pid)
    assert len(workers) == 2, workers
    return proc, workers


def _wait_gone(pids: list[int], seconds: float) -> list[int]:
    deadline = time.monotonic() + seconds
    while any(_alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.1)
    return [p for p in pids if _alive(p)]


@pytest.mark.slow
def test_sigterm_stops_the_workers_like_ctrl_c_without_tracebacks(tmp_path):
    results = tmp_path / "eval.jsonl"
    proc, workers = _start_driver(results)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "INTERRUPTED" in out, err[-2000:]
    assert "Traceback" not in err and "BrokenPipe" not in err, err[-2000:]
    assert not _wait_gone(workers, 10)
    assert 2 <= len(_lines(results)) < 40


@pytest.mark.slow
def test_the_workers_of_a_killed_run_end_themselves(tmp_path):
    results = tmp_path / "eval.jsonl"
    proc, workers = _start_driver(results)
    proc.kill()
    proc.communicate(timeout=60)
    left = _wait_gone(workers, 10)
    for pid in left:
        os.kill(pid, signal.SIGKILL)
    assert not left, "orphan workers ran on after their parent was killed"


# ---------------------------------------------------------------------------------------------- the results file
def test_a_second_run_on_a_locked_results_file_is_refused_naming_the_first_runs_pid(tmp_path, fake_cli, capsys):
    path = tmp_path / "eval.jsonl"
    holder = ResultsStore(path)
    holder.lock()
    try:
        with pytest.raises(ResultsLocked, match=rf"being written by another run \(PID {os.getpid()}\)"):
            run_evaluation([EpisodeJob(0, "oracle", runner=FAKE)], path, progress=False)
        code = fake_cli("--episodes", "2", "--report", str(tmp_path / "eval.json"))
        (line,) = _error_lines(capsys.readouterr().err)
        assert code == ExitCode.USAGE and f"PID {os.getpid()}" in line and "another --report" in line
    finally:
        holder.unlock()
    assert not path.exists() or path.read_text() == ""  # the refused runs wrote nothing
    run_evaluation([EpisodeJob(0, "oracle", runner=FAKE)], path, progress=False)  # free again
    assert len(_lines(path)) == 1


def deleting_runner(seed: int, **kwargs):
    """A stand-in episode that deletes the results file named by $DELETE_AT_SEED_1 at seed 1 (as a user's `rm`
    mid-run would)."""
    from tests.fake_episodes import run

    if seed == 1:
        Path(os.environ["DELETE_AT_SEED_1"]).unlink()
    return run(seed, **kwargs)


def test_a_results_file_deleted_mid_run_stops_the_run(tmp_path, monkeypatch):
    path = tmp_path / "eval.jsonl"
    monkeypatch.setenv("DELETE_AT_SEED_1", str(path))
    jobs = [EpisodeJob(s, "oracle", runner="tests.test_evaluation_faults:deleting_runner") for s in range(4)]
    with pytest.raises(ResultsWriteFailed, match="was deleted while this run wrote to it"):
        run_evaluation(jobs, path, progress=False)
    assert not path.exists()  # not recreated with a part of the run


def test_a_second_result_line_of_one_episode_is_refused_naming_both_lines(tmp_path):
    path = tmp_path / "eval.jsonl"
    jobs = [EpisodeJob(s, "oracle", runner=FAKE) for s in range(3)]
    run_evaluation(jobs, path, progress=False)
    lines = path.read_text().splitlines()
    flipped = json.loads(lines[1])
    flipped["success"] = not flipped["success"]
    path.write_text("\n".join(lines + [json.dumps(flipped)]) + "\n")
    with pytest.raises(ResultsCorrupt, match=r"lines 2 and 4 both hold a result of seed 1 oracle \(different "
                                             r"outcomes\)"):
        run_evaluation(jobs, path, progress=False)


@pytest.mark.parametrize("bad, says", [(b"[1, 2]", "a JSON list, not an object"),
                                       (b'{"perception": "oracle"}', "no integer 'seed'"),
                                       (b'{"seed": 1, "perception": "or\xff\xfe"}', "not UTF-8 text")])
def test_an_unreadable_results_line_is_one_line_naming_its_number(tmp_path, fake_cli, capsys, bad, says):
    report = tmp_path / "eval.json"
    assert fake_cli("--episodes", "2", "--report", str(report)) == ExitCode.OK
    results = report.with_suffix(".jsonl")
    first, second = results.read_bytes().splitlines()
    results.write_bytes(first + b"\n" + bad + b"\n" + second + b"\n")
    capsys.readouterr()
    code = fake_cli("--episodes", "2", "--report", str(report))
    err = capsys.readouterr().err
    (line,) = _error_lines(err)
    assert code == ExitCode.USAGE and f"line 2 is not a JSON record ({says}" in line and "Traceback" not in err


# ---------------------------------------------------------------------------------------------- full disks
def test_a_full_recordings_disk_is_exit_3_at_the_first_episode_not_crashed_episodes(tmp_path, monkeypatch):
    real = files.free_bytes
    recordings = tmp_path / "recordings"

    def full(folder):
        return 10_000 if Path(folder) == recordings else real(folder)

    monkeypatch.setattr(jobs_module, "free_bytes", full)
    jobs = [EpisodeJob(s, "oracle", runner=FAKE, record_dir=str(recordings)) for s in range(3)]
    with pytest.raises(jobs_module.OutputUnwritable, match=r"--recordings .*: the disk is full \(0.0 MB free"):
        run_evaluation(jobs, tmp_path / "eval.jsonl", progress=False)
    (line,) = _lines(tmp_path / "eval.jsonl")  # the first episode's error line, retried by the next run
    assert line["failure_reason"] == "error" and line["seed"] == 0


def test_a_full_disk_is_refused_before_the_first_episode(fake_cli, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(files, "free_bytes", lambda folder: 5_000_000)
    code = fake_cli("--episodes", "2", "--report", str(tmp_path / "eval.json"))
    (line,) = _error_lines(capsys.readouterr().err)
    assert code == ExitCode.ENVIRONMENT and "5.0 MB free" in line and "--report" in line
    assert not (tmp_path / "eval.jsonl").exists()


def test_a_results_write_on_a_full_disk_is_exit_3(fake_cli, tmp_path, monkeypatch, capsys):
    def full(self, line):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(ResultsStore, "_write_line", full)
    code = fake_cli("--episodes", "2", "--report", str(tmp_path / "eval.json"))
    (line,) = _error_lines(capsys.readouterr().err)
    assert code == ExitCode.ENVIRONMENT and "No space left" in line and "rerun the same command" in line


# ---------------------------------------------------------------------------------------------- bounds
def test_a_billion_episodes_start_at_once_with_one_identity_per_mode(tmp_path, monkeypatch):
    calls = []
    real = jobs_module.identity_of
    monkeypatch.setattr("pour.evaluate.runner.identity_of", lambda job: calls.append(job) or real(job))
    plan = EpisodePlan([EpisodeJob(0, "oracle", runner="tests.fake_episodes:run")], 0, 10**9)
    assert len(plan) == 10**9 and plan[10**9 - 1].seed == 10**9 - 1 and plan.contains((5, "oracle", None))
    seen = []

    def stop_after_three(message):
        seen.append(message)

    path = tmp_path / "eval.jsonl"
    jobs_module.package_version.cache_clear()
    with pytest.raises(EvaluationInterrupted):
        run_evaluation(_Interrupting(plan, after=3), path, progress=False, notify=stop_after_three)
    assert len(_lines(path)) == 3 and len(calls) == 1 and jobs_module.package_version.cache_info().misses == 1


class _Interrupting(EpisodePlan):
    """A plan whose iteration raises KeyboardInterrupt (as Ctrl-C would) after `after` jobs."""

    def __init__(self, plan: EpisodePlan, after: int):
        super().__init__(plan._runs, plan.first_seed, plan.episodes)
        self.after = after

    def __iter__(self):
        for i, job in enumerate(super().__iter__()):
            if i == self.after:
                raise KeyboardInterrupt
            yield job


def test_workers_above_the_cores_warn_and_above_the_memory_are_refused(monkeypatch, fake_cli, tmp_path, capsys):
    monkeypatch.setattr(preflight, "total_memory_bytes", lambda: 8_000_000_000)
    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    assert preflight.check_workers(2, 100) is None
    assert "on 2 cores" in preflight.check_workers(4, 100)
    assert "starts 3 processes" in preflight.check_workers(1000, 3)  # one process per episode at most
    with pytest.raises(UsageError, match=r"--workers 1000 would start 100 processes of about 1 GB each, and this "
                                         r"machine has 8.0 GB of memory; pass --workers 2 or fewer"):
        preflight.check_workers(1000, 100)
    code = fake_cli("--episodes", "100", "--workers", "1000", "--report", str(tmp_path / "eval.json"))
    (line,) = _error_lines(capsys.readouterr().err)
    assert code == ExitCode.USAGE and "--workers 1000" in line and not (tmp_path / "eval.jsonl").exists()


# ---------------------------------------------------------------------------------------------- worker counts
def test_every_episode_computes_on_one_math_thread_and_the_identity_says_so(monkeypatch):
    from pour.evaluate.runner import set_thread_budget

    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "LP_NUM_THREADS"):
        monkeypatch.delenv(var, raising=False)
    set_thread_budget(4)
    assert os.environ["OMP_NUM_THREADS"] == os.environ["MKL_NUM_THREADS"] == "1"
    assert os.environ["LP_NUM_THREADS"] == "4"  # the renderer still shares the cores
    assert identity_of(EpisodeJob(0, "oracle")).torch_threads == 1


@pytest.mark.slow
def test_learned_records_are_the_same_at_one_and_two_workers(tmp_path):
    seeds = [0, 1]
    out = {}
    for workers in (1, 2):
        jobs = [EpisodeJob(s, "affordancenet") for s in seeds]
        records = run_evaluation(jobs, tmp_path / f"w{workers}.jsonl", workers=workers, progress=False)
        out[workers] = [without_wall_clock(r) for r in records]
    assert out[1] == out[2]
    assert any(r.get("planned_motions") for r in out[1])  # the planned motions are compared too, less their timing
