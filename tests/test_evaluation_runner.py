"""Evaluation runner: JSON-lines results as episodes finish, resume, crash isolation, Wilson intervals."""

import json

import pytest

from pour.evaluate import (
    EpisodeJob,
    ResultsConflict,
    ResultsCorrupt,
    ResultsWriteFailed,
    RunIdentity,
    identity_of,
    load_results,
    markdown_report,
    run_evaluation,
    summarise,
    wilson_interval,
)
from tests.child_process import sigint_default

FAKE = "tests.fake_episodes:run"


def test_wilson_interval_matches_known_values():
    lo, hi = wilson_interval(9, 10)
    assert lo == pytest.approx(0.5958, abs=1e-4) and hi == pytest.approx(0.9821, abs=1e-4)
    lo, hi = wilson_interval(0, 20)
    assert lo == 0.0 and hi == pytest.approx(0.1611, abs=1e-4)
    assert wilson_interval(0, 0) == (0.0, 1.0)


def test_results_are_appended_and_a_rerun_skips_finished_seeds(tmp_path):
    path = tmp_path / "eval.jsonl"
    jobs = [EpisodeJob(s, "oracle", runner=FAKE) for s in range(6)]
    records = run_evaluation(jobs[:3], path, progress=False)
    assert [r["seed"] for r in records] == [0, 1, 2]
    assert len(path.read_text().splitlines()) == 3
    path.write_text(path.read_text() + '{"seed": 9, "perc')  # a torn last line from a killed run
    records = run_evaluation(jobs, path, progress=False)
    assert len(load_results(path)) == 6  # 3 old + 3 new, the torn line ignored, no seed run twice
    assert sorted(r["seed"] for r in records) == list(range(6))
    assert json.loads(path.read_text().splitlines()[0])["seed"] == 0
    summary = summarise(records)["oracle"]
    assert summary.successes == 4 and summary.episodes == 6  # seeds 0 and 4 spill
    assert summary.failure_reasons == {"spilled": 2}
    assert summary.mean_poured_of_successes == pytest.approx((0.91 + 0.92 + 0.90 + 0.92) / 4)  # seeds 1, 2, 3, 5
    assert "66.7%" in markdown_report(summarise(records))


def test_the_report_breaks_success_down_by_target_class_and_family(tmp_path):
    """Seeds 0-7: even seeds pour a wine bottle into a mug (seeds 0 and 4 spill), odd ones a jar into a bowl."""
    jobs = [EpisodeJob(s, "oracle", runner=FAKE, objects="novel") for s in range(8)]
    records = run_evaluation(jobs, tmp_path / "eval.jsonl", progress=False)
    assert {r["objects"] for r in records} == {"novel"}
    summary = summarise(records)["oracle"]
    assert summary.by_target_class == {"bowl": [4, 4], "cup": [2, 4]}
    assert summary.by_family == {"bottle/jar": [4, 4], "bottle/wine": [2, 4], "bowl/straight": [4, 4],
                                 "cup/mug": [2, 4]}  # distractors' families are not the task's
    md = markdown_report(summarise(records))
    assert "| cup | 2/4 (15-85%) |" in md and "| bottle/wine | 2/4 (15-85%) |" in md
    assert "| bowl/straight | 4/4 (51-100%) |" in md  # successes / episodes (Wilson 95%)
    # results of another family set are another run: refused, not merged
    with pytest.raises(ResultsConflict, match="objects novel there, train here"):
        run_evaluation([EpisodeJob(0, "oracle", runner=FAKE)], tmp_path / "eval.jsonl", progress=False)


def test_a_crashing_worker_becomes_an_error_outcome_and_loses_nothing(tmp_path):
    path = tmp_path / "eval.jsonl"
    jobs = [EpisodeJob(s, "crash", runner=FAKE) for s in range(5, 10)]
    jobs.append(EpisodeJob(5, "raise", runner=FAKE))
    records = {(r["seed"], r["perception"]): r for r in run_evaluation(jobs, path, workers=2, progress=False)}
    assert len(records) == 6
    assert records[(7, "crash")]["failure_reason"] == "error"
    assert "crashed" in records[(7, "crash")]["failure_detail"]
    assert records[(5, "raise")]["failure_reason"] == "error" and "boom" in records[(5, "raise")]["failure_detail"]
    assert all(records[(s, "crash")]["success"] for s in (5, 6, 9))
    assert records[(8, "crash")]["failure_reason"] == "spilled"
    assert len(load_results(path)) == 6


def test_ray_backend_runs_every_job_and_isolates_a_crash(tmp_path):
    pytest.importorskip("ray", reason="Ray is an optional extra: pip install -e '.[ray]'")
    path = tmp_path / "eval.jsonl"
    jobs = [EpisodeJob(s, "crash", runner=FAKE) for s in range(5, 10)]
    records = {r["seed"]: r for r in run_evaluation(jobs, path, workers=2, backend="ray", progress=False)}
    assert sorted(records) == [5, 6, 7, 8, 9]
    assert records[7]["failure_reason"] == "error"  # its Ray worker died; the others finished
    assert all(records[s]["success"] for s in (5, 6, 9)) and records[8]["failure_reason"] == "spilled"
    assert len(load_results(path)) == 5


def _lines(path):
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def test_every_result_carries_the_run_identity_and_another_identity_is_refused(tmp_path):
    path = tmp_path / "eval.jsonl"
    jobs = [EpisodeJob(s, "oracle", runner=FAKE) for s in range(2)]
    run_evaluation(jobs, path, progress=False)
    identity = RunIdentity.from_dict(_lines(path)[0]["identity"])
    assert identity == identity_of(jobs[0])
    assert identity.weights_sha256 is None and identity.precision is None  # the oracle runs no network
    assert len(identity.scene_sha256) == 64
    # the same file, rewritten as if another scene file had produced it: never merged, the fix named
    other = [{**r, "identity": {**r["identity"], "scene_sha256": "0" * 64}} for r in _lines(path)]
    path.write_text("".join(json.dumps(r) + "\n" for r in other))
    with pytest.raises(ResultsConflict, match=r"scene_sha256 000000000000 there.*another --report"):
        run_evaluation(jobs, path, progress=False)
    # lines written before identities existed are another run too
    path.write_text("".join(json.dumps({k: v for k, v in r.items() if k != "identity"}) + "\n" for r in other))
    with pytest.raises(ResultsConflict, match="no run identity"):
        run_evaluation(jobs, path, progress=False)
    # another perception mode's lines in the same file are neither reused nor a conflict
    messages = []
    records = run_evaluation([EpisodeJob(0, "slow", runner=FAKE)], path, progress=False, notify=messages.append)
    assert [r["perception"] for r in records] == ["slow"] and messages == []


def test_a_disturbed_or_open_loop_run_is_another_run():
    plain = identity_of(EpisodeJob(0, "oracle"))
    assert (plain.disturbance, plain.closed_loop) == ("none", True)
    shifted = identity_of(EpisodeJob(0, "oracle", disturbance="container_shift", disturbance_strength=0.05))
    assert shifted.disturbance == "container_shift 0.05" and shifted != plain
    assert identity_of(EpisodeJob(0, "oracle", closed_loop=False)) != plain
    # a strength of zero disturbs nothing: the same run as none
    assert identity_of(EpisodeJob(0, "oracle", disturbance="bottle_shift", disturbance_strength=0.0)) == plain


def test_a_learned_identity_names_the_weights_by_content_and_the_resolved_precision(tmp_path):
    import hashlib

    from perception.affordancenet.precision import resolve_precision

    weights = tmp_path / "w.pt"
    weights.write_bytes(b"weights one")
    first = identity_of(EpisodeJob(0, "affordancenet", weights=str(weights), precision="auto"))
    assert first.weights_sha256 == hashlib.sha256(b"weights one").hexdigest()
    assert first.precision == resolve_precision("auto", "cpu") and first.precision in ("fp32", "bf16")
    weights.write_bytes(b"weights two!")
    second = identity_of(EpisodeJob(0, "affordancenet", weights=str(weights), precision="auto"))
    assert second.weights_sha256 != first.weights_sha256
    assert identity_of(EpisodeJob(0, "affordancenet", weights=str(weights), precision="fp32")).precision == "fp32"


def test_a_learned_run_resolves_its_precision_once_without_torch_and_hands_it_to_the_episodes(tmp_path):
    import subprocess
    import sys

    from perception.affordancenet.precision import resolve_precision
    from perception.precision_choice import kernel_cpu_flags

    weights = tmp_path / "w.pt"
    weights.write_bytes(b"weights")
    jobs = [EpisodeJob(s, "affordancenet", weights=str(weights), runner=FAKE) for s in (1, 2)]
    records = run_evaluation(jobs, tmp_path / "eval.jsonl", progress=False)
    assert {r["precision"] for r in records} == {r["identity"]["precision"] for r in records} == {
        resolve_precision("auto", "cpu")}
    assert [r["precision"] for r in run_evaluation(
        [EpisodeJob(3, "affordancenet", weights=str(weights), precision="fp32", runner=FAKE)],
        tmp_path / "fp32.jsonl", progress=False)] == ["fp32"]
    if kernel_cpu_flags() is not None:  # Linux: the identity reads the kernel's CPU flags, torch stays unloaded
        code = ("import sys; from pour.evaluate import EpisodeJob, identity_of; "
                "print(identity_of(EpisodeJob(0, 'affordancenet')).precision, 'torch' in sys.modules)")
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
        assert out.split() == [resolve_precision("auto", "cpu"), "False"]


def test_errors_are_not_results_a_rerun_retries_them(tmp_path):
    path = tmp_path / "eval.jsonl"
    jobs = [EpisodeJob(s, "broken", runner=FAKE) for s in range(3)]
    records = run_evaluation(jobs, path, progress=False)
    assert [r["failure_reason"] for r in records] == ["error"] * 3
    assert "boom at seed 0" in records[0]["failure_detail"]
    summary = summarise(records)["broken"]
    assert summary.errored == 3 and summary.episodes == 0  # crashes are counted apart, in no rate
    # the same jobs again: the three errors are retried (and fail again), nothing is reused
    messages = []
    run_evaluation(jobs, path, progress=False, notify=messages.append)
    assert len(_lines(path)) == 6
    assert messages == [f"results: reusing 0 finished episodes from {path}; retrying 3 that ended in error"]


def test_an_error_followed_by_a_result_reuses_the_result(tmp_path):
    path = tmp_path / "eval.jsonl"
    job = EpisodeJob(1, "oracle", runner=FAKE)
    run_evaluation([job], path, progress=False)
    good = _lines(path)[0]
    error = {**good, "success": False, "failure_reason": "error", "failure_detail": "crashed"}
    path.write_text(json.dumps(error) + "\n" + json.dumps(good) + "\n")
    messages = []
    records = run_evaluation([job], path, progress=False, notify=messages.append)
    assert records[0]["success"] and len(_lines(path)) == 2 and "reusing 1" in messages[0]


def test_a_torn_last_line_is_cut_off_and_said_a_broken_line_inside_is_refused(tmp_path):
    path = tmp_path / "eval.jsonl"
    jobs = [EpisodeJob(s, "oracle", runner=FAKE) for s in range(2)]
    run_evaluation(jobs[:1], path, progress=False)
    path.write_text(path.read_text() + '{"seed": 1, "perc')
    messages = []
    run_evaluation(jobs, path, progress=False, notify=messages.append)
    assert "dropped the torn last line" in messages[0]
    assert [r["seed"] for r in _lines(path)] == [0, 1]  # the torn bytes are gone, not hidden in a line
    lines = path.read_text().splitlines()
    path.write_text(lines[0] + "\n" + "not json\n" + lines[1] + "\n")
    with pytest.raises(ResultsCorrupt, match="line 2 is not a JSON record"):
        run_evaluation(jobs, path, progress=False)


def test_a_failed_write_stops_the_run_and_its_workers_at_once(tmp_path, monkeypatch):
    import multiprocessing
    import time

    from pour.evaluate import ResultsStore

    real_write = ResultsStore._write_line
    written = []

    def write_then_fail(self, line):
        if written:
            raise OSError(28, "No space left on device")
        real_write(self, line)
        written.append(line)

    monkeypatch.setattr(ResultsStore, "_write_line", write_then_fail)
    path = tmp_path / "eval.jsonl"
    jobs = [EpisodeJob(s, "slow", runner=FAKE) for s in range(1, 40)]
    t0 = time.perf_counter()
    with pytest.raises(ResultsWriteFailed, match="No space left on device.*results written before are kept"):
        run_evaluation(jobs, path, workers=2, progress=False)
    assert time.perf_counter() - t0 < 15  # 39 episodes of 0.5 s would take 10 s more on 2 workers
    assert multiprocessing.active_children() == []
    assert len(_lines(path)) == 1  # the result written before the failure is kept


CTRL_C_SCRIPT = """
import sys
from pathlib import Path
from pour.evaluate import EpisodeJob, EvaluationInterrupted, run_evaluation
jobs = [EpisodeJob(s, "slow", runner="tests.fake_episodes:run") for s in range(1, 60)]
try:
    run_evaluation(jobs, Path(sys.argv[1]), workers=int(sys.argv[2]), progress=False)
except EvaluationInterrupted as err:
    print("INTERRUPTED", err.finished, flush=True)
    sys.exit(130)
"""


# the worker pool in the fast loop; the in-process runner (one worker) in the full run
@pytest.mark.parametrize("workers", [pytest.param(1, marks=pytest.mark.slow), 2])
def test_ctrl_c_stops_within_seconds_and_keeps_every_finished_result(tmp_path, workers):
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    path = tmp_path / "eval.jsonl"
    root = Path(__file__).resolve().parent.parent
    proc = subprocess.Popen([sys.executable, "-c", CTRL_C_SCRIPT, str(path), str(workers)], cwd=root,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(root)}, start_new_session=True,
                            preexec_fn=sigint_default)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and (not path.exists() or len(path.read_text().splitlines()) < 2):
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the whole foreground process group
    t0 = time.monotonic()
    out, err = proc.communicate(timeout=30)
    assert time.monotonic() - t0 < 8
    assert proc.returncode == 130, err[-2000:]
    finished = int(out.split()[-1])
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    records = _lines(path)
    assert len(records) == finished >= 2 and finished < 59
    assert all(r["failure_reason"] != "error" for r in records)


def test_error_lines_of_another_identity_do_not_block_a_rerun(tmp_path):
    """Error lines written before the scene file was fixed (another scene hash) are passed over; results of
    another identity still refuse a merge."""
    import json
    from dataclasses import replace

    from pour.evaluate import EpisodeJob, ResultsConflict, identity_of, run_evaluation

    results = tmp_path / "eval.jsonl"
    jobs = [EpisodeJob(s, "oracle", runner=FAKE) for s in range(3)]
    old = replace(identity_of(jobs[0]), scene_sha256="0" * 64).to_dict()
    results.write_text("".join(json.dumps({"seed": s, "perception": "oracle", "requested_target": None,
                                           "success": False, "failure_reason": "error", "failure_detail": "boom",
                                           "identity": old}) + "\n" for s in range(3)))
    records = run_evaluation(jobs, results, progress=False)
    assert [r["failure_reason"] != "error" for r in records] == [True] * 3
    results.write_text(json.dumps({**records[0], "identity": old}) + "\n")
    with pytest.raises(ResultsConflict, match="scene_sha256"):
        run_evaluation(jobs, results, progress=False)
