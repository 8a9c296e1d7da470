"""The put-away as a job kind of the evaluation runner: its runner, its identity, its report, its CLI refusals."""

from __future__ import annotations

import pytest

from pour.evaluate import (
    EpisodeJob,
    ResultsConflict,
    RunIdentity,
    identity_of,
    markdown_report,
    recording_path,
    run_evaluation,
    summarise,
)

FAKE = "tests.test_put_away_evaluation:fake_put_away"


def fake_put_away(seed: int, perception: str = "oracle", target=None, objects: str = "train", **_):
    """A stand-in put-away episode: a knife (chef) into a bowl (hemisphere) on even seeds, which succeeds except
    on seeds divisible by 4 (dropped); a hammer (block) into a pan (straight) on odd seeds, always placed."""

    class Record:
        def to_dict(self) -> dict:
            tool, container = ("knife", "bowl") if seed % 2 == 0 else ("hammer", "pan")
            families = {"knife": "chef", "bowl": "hemisphere"} if seed % 2 == 0 else \
                {"hammer": "block", "pan": "straight"}
            ok = seed % 4 != 0
            return {"seed": seed, "perception": perception, "task": "put_away", "tool": tool, "target": container,
                    "objects": objects, "success": ok, "failure_reason": None if ok else "dropped",
                    "failure_detail": "", "placement": "inside" if ok else "outside",
                    "families": {**families, "spatula_2": "turner"}, "phase_times": {"transport": 2.0}}

    return Record()


def test_a_put_away_job_runs_the_put_away_episode_and_names_its_task_in_the_identity():
    job = EpisodeJob(3, "oracle", task="put_away")
    assert job.episode_runner == "pour.put_away.episode:run_put_away_episode"
    assert EpisodeJob(3, "oracle").episode_runner == "pour.episode:run_episode"
    put_away, pour = identity_of(job), identity_of(EpisodeJob(3, "oracle"))
    assert put_away.task == "put_away" and pour.task == "pour"
    assert put_away.differences(pour) == ["task pour there, put_away here"]
    with pytest.raises(ValueError, match="unknown task 'stack'"):
        EpisodeJob(3, "oracle", task="stack")
    assert recording_path("rec", 3, "oracle", "novel", "put_away").name == "put_away_episode_seed3_oracle_novel.rrd"
    assert recording_path("rec", 3, "oracle").name == "episode_seed3_oracle.rrd"


def test_an_identity_stored_before_the_task_existed_is_a_pours():
    stored = identity_of(EpisodeJob(0, "oracle")).to_dict()
    del stored["task"]
    assert RunIdentity.from_dict(stored) == identity_of(EpisodeJob(0, "oracle"))


def test_the_put_away_report_counts_by_tool_family_and_container_with_wilson_intervals(tmp_path):
    path = tmp_path / "put_away.jsonl"
    jobs = [EpisodeJob(s, "oracle", task="put_away", runner=FAKE) for s in range(8)]
    records = run_evaluation(jobs, path, progress=False)
    assert all(r["identity"]["task"] == "put_away" for r in records)
    summary = summarise(records)["oracle"]
    assert summary.task == "put_away" and summary.successes == 6 and summary.episodes == 8
    assert summary.by_family == {"bowl/hemisphere": [2, 4], "hammer/block": [4, 4], "knife/chef": [2, 4],
                                 "pan/straight": [4, 4]}  # the tool's and the container's; not the distractor's
    assert summary.by_target_class == {"bowl": [2, 4], "hammer": [4, 4], "knife": [2, 4], "pan": [4, 4]}
    assert summary.placements == {"inside": 6, "outside": 2}
    assert summary.failure_reasons == {"dropped": 2}
    md = markdown_report(summarise(records))
    assert "| knife/chef | 2/4 (15-85%) |" in md and "| hammer/block | 4/4 (51-100%) |" in md
    assert "| tool at rest | inside: 6, outside: 2 |" in md and "poured" not in md
    # a pour evaluation cannot reuse (or mix into) the put-away's results
    with pytest.raises(ResultsConflict):
        run_evaluation([EpisodeJob(0, "oracle", runner=FAKE)], path, progress=False)


@pytest.mark.parametrize("options, words", [
    (["--disturb", "bottle_shift"], "moves the bottle"),
    (["--target", "cup"], "bowl or a pan"),
    (["--baseline", "reports/eval.json"], "compare pour evaluations"),
])
def test_options_a_put_away_does_not_take_are_refused_with_one_line(options, words, capsys):
    import run_demo

    assert run_demo.main(["--task", "put_away", "--perception", "oracle", *options]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0]
