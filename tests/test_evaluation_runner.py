"""Evaluation runner: JSON-lines results as episodes finish, resume, crash isolation, Wilson intervals."""

import json

import pytest

from pour.evaluate import EpisodeJob, load_results, markdown_report, run_evaluation, summarise, wilson_interval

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
