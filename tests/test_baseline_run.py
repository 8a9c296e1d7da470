"""`run_demo.py --baseline BASE` / `--before REV`: the plan a baseline fixes, the refusal of options that contradict
it (before any episode), the options handed to the baseline's own run, and (slow) a real comparison of a
revision against this tree on two seeds."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from pour.compare.against import BaselinePlan, baseline_argv, check_options, plan_of
from pour.compare.pairing import load_evaluation
from tests.test_compare import record, write_evaluation

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
import run_demo  # noqa: E402


@pytest.fixture
def baseline(tmp_path) -> Path:
    records = [{**record(s, True, disturbance="container_shift 0.03 at lift"), "objects": "novel",
                "requested_target": "cup"} for s in range(40, 50)]
    for r in records:
        r["identity"]["objects"] = "novel"
    return write_evaluation(tmp_path / "base" / "eval.json", records)


def test_the_plan_of_a_baseline_is_its_seeds_modes_family_set_target_and_disturbance(baseline):
    plan = plan_of(load_evaluation(baseline, "--baseline"))
    assert plan == BaselinePlan(tuple(range(40, 50)), ("oracle",), "novel", "cup", "container_shift 0.03 at lift")
    assert plan.disturb == ("container_shift", 0.03, "lift") and plan.describe_seeds() == "40-49"
    assert BaselinePlan((1, 5, 9), ("oracle",), "train", None, "none").disturb == ("none", None, "first_look")


def test_options_that_agree_with_the_plan_pass_and_each_contradiction_is_named():
    plan = BaselinePlan(tuple(range(40, 50)), ("affordancenet", "oracle"), "novel", None, "depth_noise 0.01")
    check_options(plan, {}, "--baseline b.json")
    check_options(plan, {"seed": 40, "episodes": 10, "perception": "both", "objects": "novel",
                         "disturb": "depth_noise", "disturb_strength": 0.01, "closed_loop": "off",
                         "weights": Path("w.pt")}, "--baseline b.json")
    cases = [({"seed": 0}, "--seed/--episodes ask for seeds 0-9, the baseline ran 40-49"),
             ({"episodes": 50}, "seeds 40-89"), ({"perception": "oracle"}, "--perception oracle"),
             ({"objects": "train"}, "--objects train, the baseline ran novel"),
             ({"target": "pan"}, "--target pan, the baseline's was chosen by each seed"),
             ({"disturb": "none"}, "--disturb none"), ({"disturb_strength": 0.02}, "--disturb-strength 0.02")]
    for given, words in cases:
        with pytest.raises(Exception) as err:
            check_options(plan, given, "--baseline b.json")
        assert words in str(err.value) and err.value.exit_code == 2, given


def test_run_demo_refuses_a_contradicting_option_before_any_episode(baseline, tmp_path, capsys):
    code = run_demo.main(["--baseline", str(baseline), "--objects", "train", "--report",
                          str(tmp_path / "cand.json")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "--objects train, the baseline ran novel" in err[0]
    assert not (tmp_path / "cand.jsonl").exists()  # nothing ran
    assert run_demo.main(["--baseline", str(baseline.with_suffix(".md"))]) == 2
    assert "markdown table" in capsys.readouterr().err
    assert run_demo.main(["--baseline", str(baseline), "--report", str(baseline)]) == 2
    assert "the baseline's own report" in capsys.readouterr().err


def test_given_options_tell_an_explicit_default_from_an_omitted_one():
    assert run_demo.given_options(["--objects", "train", "--epis", "3"]) == {"objects": "train", "episodes": 3}
    assert run_demo.given_options([]) == {}


def test_the_baseline_run_gets_the_options_without_the_comparisons_own(tmp_path):
    argv = ["--perception", "oracle", "--before", "HEAD~1", "--junit", "x.xml", "--alpha=0.1", "--report", "r.json",
            "--episodes", "5", "--weights", "w.pt", "--record", "--recordings", "recs", "--closed-loop", "off"]
    out = baseline_argv(argv, tmp_path / "b.json")
    assert out == ["--perception", "oracle", "--episodes", "5", "--weights", str(Path("w.pt").resolve()),
                   "--closed-loop", "off", "--report", str((tmp_path / "b.json").resolve())]


def test_an_unknown_revision_is_one_line_and_exit_2(tmp_path, capsys):
    code = run_demo.main(["--before", "no-such-revision-anywhere", "--perception", "oracle", "--episodes", "2",
                          "--report", str(tmp_path / "c.json")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "not a commit of the git checkout" in err[0]


@pytest.mark.slow
@pytest.mark.timeout(1800)
def test_before_head_against_this_tree_has_no_discordant_pairs(tmp_path):
    """The committed tree (HEAD, in a worktree) against the working tree on one oracle seed: deterministic
    episodes, so nothing flips where the working tree's task code equals HEAD's."""
    dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--", "sim", "control", "perception",
                            "scenes", "pour/episode.py"], capture_output=True, text=True).stdout.strip()
    if dirty:
        pytest.skip("the working tree's task code differs from HEAD's; the two sides would differ by design")
    report = tmp_path / "cand.json"
    junit = tmp_path / "cand.xml"
    done = subprocess.run([sys.executable, "run_demo.py", "--before", "HEAD", "--perception", "oracle", "--seed",
                           "7", "--episodes", "1", "--quiet", "--report", str(report), "--junit", str(junit)],
                          cwd=ROOT, capture_output=True, text=True, timeout=1700)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    data = json.loads(report.with_name("cand.compare.json").read_text())
    overall = data["modes"][0]["overall"]
    assert data["paired"] == 1 and overall["mcnemar"]["worse"] == overall["mcnemar"]["better"] == 0
    assert len(list(tmp_path.glob("cand.before-*.jsonl"))) == 1
    assert junit.read_text().count("<testcase ") == 1
