"""`python -m pour.compare`: pairing, the per-mode and per-class verdicts, the flipped seeds and their rerun
commands, the markdown/JSON/PNG/JUnit outputs, and one line with exit 2 for every input it cannot compare.

The evaluations here are made-up records in the results format `run_demo.py --report` writes (no episodes run):
their outcomes are chosen so that the right answer is known.
"""

from __future__ import annotations

import json
import shlex
import subprocess
import sys
from pathlib import Path

import junitparser
import pytest
import xmlschema

from commandline.exit_codes import ExitCode
from pour.compare.cli import main
from pour.evaluate.jobs import RunIdentity, package_version, scene_sha256
from pour.stats import mcnemar_exact

ROOT = Path(__file__).resolve().parent.parent
SCHEMA = Path(__file__).parent / "data" / "junit.xsd"
TARGETS = ("bowl", "cup", "pan")
FAMILIES = {"bowl": "conical", "cup": "mug", "pan": "straight"}


def identity(mode: str = "oracle", objects: str = "train", closed_loop: bool = True, scene: str | None = None,
             disturbance: str = "none") -> dict:
    return RunIdentity(mode, None, None, scene or scene_sha256(), package_version(), objects,
                       disturbance, closed_loop).to_dict()


def record(seed: int, success: bool, mode: str = "oracle", objects: str = "train", reason: str = "spilled",
           poured: float | None = None, **identity_options) -> dict:
    target = TARGETS[seed % 3]
    return {"seed": seed, "perception": mode, "objects": objects, "requested_target": None, "target": target,
            "families": {"bottle": "wine" if seed % 2 else "jar", target: FAMILIES[target]},
            "success": success, "failure_reason": None if success else reason,
            "failure_detail": "" if success else f"made-up {reason}", "disturbance": None,
            "poured_fraction": (1.0 if success else 0.4) if poured is None else poured, "wall_time": 5.0,
            "identity": identity(mode, objects, **identity_options)}


def write_evaluation(path: Path, records: list[dict], report: bool = True) -> Path:
    """The .jsonl of `records` and (with `report`) a .json report beside it, as run_demo.py --report writes."""
    from pour.evaluate import write_report

    path.parent.mkdir(parents=True, exist_ok=True)
    path.with_suffix(".jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    if report:
        write_report(records, path.with_suffix(".json"), path.with_suffix(".md"))
    return path.with_suffix(".json")


SEEDS = range(500, 530)
# the candidate fails where the baseline succeeded on 7 seeds, all into cups (seed % 3 == 1), and fixes one pan
WORSE = (502, 505, 508, 511, 514, 517, 520)
BASE_FAILED = (503, 527)  # pans the baseline spilled; the candidate pours 527 and spills 503 again
BETTER = (527,)


@pytest.fixture
def base(tmp_path) -> Path:
    return write_evaluation(tmp_path / "base" / "eval.json",
                            [record(s, s not in BASE_FAILED) for s in SEEDS])


@pytest.fixture
def candidate(tmp_path) -> Path:
    return write_evaluation(tmp_path / "candidate" / "eval.json",
                            [record(s, (s not in WORSE and s not in BASE_FAILED) or s in BETTER,
                                    reason="ik_infeasible" if s in WORSE else "spilled", closed_loop=False)
                             for s in SEEDS])


def test_a_regression_in_cups_exits_1_and_names_the_seeds_and_the_class(base, candidate, tmp_path, capsys):
    out = tmp_path / "cmp" / "compare"
    assert main([str(base), str(candidate), "--out", str(out)]) == ExitCode.REGRESSED == 1
    printed = capsys.readouterr().out
    assert "REGRESSION" in printed and "cup 7" in printed
    for seed in WORSE:
        assert f"seed {seed} cup: base ok, candidate ik_infeasible" in printed
    assert "seed 527 pan: base spilled, candidate ok" in printed
    assert "closed_loop True (base) -> False (candidate)" in printed
    data = json.loads(out.with_suffix(".json").read_text())
    oracle = data["modes"][0]
    expected = mcnemar_exact(len(WORSE), len(BETTER))
    assert oracle["mode"] == "oracle" and oracle["regressed"]
    assert oracle["overall"]["mcnemar"] == {"worse": 7, "better": 1, "p_two_sided": pytest.approx(expected.p_two_sided),
                                            "p_worse": pytest.approx(expected.p_worse)}
    assert (oracle["overall"]["base_successes"], oracle["overall"]["candidate_successes"]) == (28, 22)
    by_class = {g["name"]: g for g in oracle["by_class"]}
    assert by_class["cup"]["mcnemar"]["worse"] == 7 and by_class["bowl"]["mcnemar"]["worse"] == 0
    assert by_class["pan"]["mcnemar"]["better"] == 1
    # cups lose 0.6 of their pour on 7 of 10 seeds; the pan that was fixed gains 0.6
    assert by_class["cup"]["poured_change"]["mean"] == pytest.approx(-0.42)
    assert oracle["overall"]["poured_change"]["mean"] == pytest.approx((-7 * 0.6 + 0.6) / 30)
    low, high = oracle["overall"]["poured_change"]["low"], oracle["overall"]["poured_change"]["high"]
    assert low < (-7 * 0.6 + 0.6) / 30 < high < 0
    families = {g["name"]: g for g in oracle["by_family"]}
    assert families["cup/mug"]["mcnemar"]["worse"] == 7 and families["bottle/jar"]["pairs"] == 15
    reasons = {r["reason"]: r for r in oracle["by_reason"]}
    assert reasons["ik_infeasible"] == {"reason": "ik_infeasible", "base": 0, "candidate": 7, "newly": 7, "cleared": 0}
    assert reasons["spilled"] == {"reason": "spilled", "base": 2, "candidate": 1, "newly": 0, "cleared": 1}
    assert [f["seed"] for f in oracle["flips"]] == [*WORSE, *BETTER]
    assert {d["field"] for d in data["identity_differences"]} == {"closed_loop"}
    md = out.with_suffix(".md").read_text()
    assert "| cup | 10 | 10 | 3 | 7 | 0 |" in md and "seed 520 (cup; bottle jar, cup mug)" in md
    assert out.with_suffix(".png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_main_against_itself_exits_0_with_no_discordant_pairs(base, tmp_path, capsys):
    out = tmp_path / "self"
    assert main([str(base), str(base.with_suffix(".jsonl")), "--out", str(out)]) == ExitCode.OK == 0
    data = json.loads(out.with_suffix(".json").read_text())
    overall = data["modes"][0]["overall"]
    assert overall["mcnemar"]["worse"] == overall["mcnemar"]["better"] == 0 and data["identity_differences"] == []
    assert overall["poured_change"]["mean"] == overall["poured_change"]["low"] == 0.0
    assert "no significant drop" in capsys.readouterr().out


def test_max_drop_fails_a_fall_too_small_for_the_test(tmp_path):
    # 3 flips alone: p(worse) = 1/8, not significant; but 10 points on 30 pairs
    base = write_evaluation(tmp_path / "b" / "e.json", [record(s, True) for s in SEEDS])
    cand = write_evaluation(tmp_path / "c" / "e.json", [record(s, s not in (500, 501, 502)) for s in SEEDS])
    assert main([str(base), str(cand)]) == 0
    assert main([str(base), str(cand), "--max-drop", "12"]) == 0
    assert main([str(base), str(cand), "--max-drop", "9"]) == 1
    assert main([str(base), str(cand), "--alpha", "0.2"]) == 1  # 0.125 < 0.2


def test_partial_overlap_pairs_what_it_can_and_names_what_was_left_out(base, tmp_path, capsys):
    records = [record(s, True) for s in range(510, 540)]
    records[0] = {**records[0], "success": False, "failure_reason": "error", "failure_detail": "Traceback ..."}
    cand = write_evaluation(tmp_path / "c" / "e.json", records)
    assert main([str(base), str(cand), "--out", str(tmp_path / "o")]) == 0
    data = json.loads((tmp_path / "o.json").read_text())
    assert data["paired"] == 19  # 511-529
    why = [x["why"] for x in data["left_out"]]
    assert why.count("only in base") == 10 and why.count("only in candidate") == 10
    assert [x["key"] for x in data["left_out"] if x["why"].startswith("crashed")] == ["oracle seed 510 train"]
    printed = capsys.readouterr().out
    assert "compared 19 paired episodes (21 left out): " in printed
    for group in ("oracle only in base: 10 seed(s), 500-509", "oracle only in candidate: 10 seed(s), 530-539",
                  "oracle crashed (error) in candidate; rerunning its evaluation retries it: 1 seed(s), 510"):
        assert group in printed
    assert "- oracle only in base: 10 seed(s), 500-509" in (tmp_path / "o.md").read_text()


def test_the_rerun_commands_parse_as_a_recorded_single_episode(base, tmp_path):
    sys.path.insert(0, str(ROOT))
    import run_demo

    from pour.cli import _is_single_episode

    disturbed = write_evaluation(tmp_path / "d" / "e.json", [
        {**record(s, s != 501, disturbance="container_shift 0.03 at lift", closed_loop=False),
         "requested_target": "cup"} for s in SEEDS])
    disturbed_base = write_evaluation(tmp_path / "db" / "e.json", [
        {**record(s, True, disturbance="container_shift 0.03 at lift", closed_loop=False), "requested_target": "cup"}
        for s in SEEDS])
    out = tmp_path / "o"
    assert main([str(disturbed_base), str(disturbed), "--out", str(out)]) == 0  # one flip: p(worse) 1/2
    flip = json.loads(out.with_suffix(".json").read_text())["modes"][0]["flips"][0]
    assert flip["seed"] == 501 and flip["rerun"]["candidate_note"] == ""
    for side in ("candidate", "base"):
        argv = shlex.split(flip["rerun"][side])
        assert argv[:2] == ["python", "run_demo.py"]
        args = run_demo.build_parser().parse_args(argv[2:])
        assert (args.seed, args.perception, args.objects, args.target) == (501, "oracle", "train", "cup")
        assert (args.disturb, args.disturb_strength, args.disturb_at, args.closed_loop) == \
            ("container_shift", 0.03, "lift", "off")
        assert args.record is True and _is_single_episode(args)
        assert str(args.recordings).endswith(side)


def test_a_side_this_tree_cannot_rebuild_gets_a_note_not_a_command(tmp_path):
    other_scene = "ab" * 32
    base = write_evaluation(tmp_path / "b" / "e.json", [record(s, True, scene=other_scene) for s in SEEDS])
    cand = write_evaluation(tmp_path / "c" / "e.json", [record(s, s != 500) for s in SEEDS])
    out = tmp_path / "o"
    main([str(base), str(cand), "--out", str(out)])
    data = json.loads(out.with_suffix(".json").read_text())
    flip = data["modes"][0]["flips"][0]
    assert flip["rerun"]["base"] is None and "scene_sha256 abababababab" in flip["rerun"]["base_note"]
    assert flip["rerun"]["candidate"].startswith("python run_demo.py --perception oracle --seed 500 ")
    assert {d["field"] for d in data["identity_differences"]} == {"scene_sha256"}


def test_the_junit_file_validates_against_the_schema_and_reads_in_junitparser(base, candidate, tmp_path):
    junit = tmp_path / "ci" / "compare.xml"
    assert main([str(base), str(candidate), "--junit", str(junit)]) == 1
    xmlschema.XMLSchema(SCHEMA).validate(junit)  # raises on any element or attribute out of place
    xml = junitparser.JUnitXml.fromfile(str(junit))
    suites = list(xml)
    assert [s.name for s in suites] == ["pour.compare.oracle"] and suites[0].tests == 30
    assert suites[0].failures == len(WORSE) and xml.failures == len(WORSE)
    failed = {}
    for case in suites[0]:
        results = case.result
        if results:
            assert isinstance(results[0], junitparser.Failure)
            failed[case.name] = (case.classname, results[0].type, results[0].message)
    assert sorted(failed) == sorted(f"oracle seed {s} train" for s in WORSE)
    assert set(failed.values()) == {("pour.compare.oracle.cup", "ik_infeasible",
                                     "the baseline succeeded, the candidate failed: ik_infeasible")}
    # the seed the candidate fixed and the one both spilled pass: only regressions fail
    assert "oracle seed 527 train" not in failed and "oracle seed 503 train" not in failed


def test_a_second_mode_is_compared_on_its_own(tmp_path, capsys):
    base = write_evaluation(tmp_path / "b" / "e.json", [record(s, True, mode=m) for m in ("oracle", "affordancenet")
                                                        for s in SEEDS])
    cand = write_evaluation(tmp_path / "c" / "e.json", [
        record(s, m == "oracle" or s not in WORSE, mode=m) for m in ("oracle", "affordancenet") for s in SEEDS])
    assert main([str(base), str(cand), "--out", str(tmp_path / "o")]) == 1
    data = json.loads((tmp_path / "o.json").read_text())
    verdicts = {m["mode"]: (m["regressed"], m["overall"]["mcnemar"]["worse"]) for m in data["modes"]}
    assert verdicts == {"affordancenet": (True, 7), "oracle": (False, 0)}


def _one_line_exit_2(argv: list[str], capsys) -> str:
    assert main(argv) == ExitCode.USAGE == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pour.compare: error: ") and "Traceback" not in captured.err
    return lines[0]


def test_every_input_it_cannot_compare_is_one_line_and_exit_2(base, tmp_path, capsys):
    other_seeds = write_evaluation(tmp_path / "s" / "e.json", [record(s, True) for s in range(900, 930)])
    assert "seeds differ (base 500-529, candidate 900-929)" in _one_line_exit_2([str(base), str(other_seeds)], capsys)
    novel = write_evaluation(tmp_path / "n" / "e.json", [record(s, True, objects="novel") for s in SEEDS])
    assert "family sets differ (base train, candidate novel)" in _one_line_exit_2([str(base), str(novel)], capsys)
    learned = write_evaluation(tmp_path / "l" / "e.json", [record(s, True, mode="affordancenet") for s in SEEDS])
    assert "perception modes differ" in _one_line_exit_2([str(base), str(learned)], capsys)
    torn = tmp_path / "t" / "e.jsonl"
    torn.parent.mkdir()
    torn.write_text(base.with_suffix(".jsonl").read_text() + '{"seed": 530, "perception": "ora')
    assert "torn line" in _one_line_exit_2([str(base), str(torn)], capsys)
    broken = tmp_path / "x" / "e.jsonl"
    broken.parent.mkdir()
    broken.write_text("not json\n" + base.with_suffix(".jsonl").read_text())
    assert "line 1 is not a JSON record" in _one_line_exit_2([str(base), str(broken)], capsys)
    assert "markdown table" in _one_line_exit_2([str(base), str(base.with_suffix(".md"))], capsys)
    assert "cannot read it" in _one_line_exit_2([str(base), str(tmp_path / "nowhere.json")], capsys)
    assert "folder" in _one_line_exit_2([str(tmp_path), str(base)], capsys)
    assert "pass an evaluation report" in _one_line_exit_2([str(base), str(tmp_path / "notes.txt")], capsys)
    not_a_report = tmp_path / "r" / "e.json"
    not_a_report.parent.mkdir()
    not_a_report.write_text('{"runs": [1, 2]}')
    assert "not an evaluation report" in _one_line_exit_2([str(base), str(not_a_report)], capsys)
    no_jsonl = write_evaluation(tmp_path / "j" / "e.json", [record(s, True) for s in SEEDS])
    no_jsonl.with_suffix(".jsonl").unlink()
    assert "per-episode results" in _one_line_exit_2([str(base), str(no_jsonl)], capsys)
    empty = tmp_path / "empty.jsonl"
    empty.write_text("")
    assert "holds no episodes" in _one_line_exit_2([str(empty), str(base)], capsys)
    crashed = write_evaluation(tmp_path / "e" / "e.json", [
        {**record(s, False), "failure_reason": "error"} for s in SEEDS])
    assert "crashed" in _one_line_exit_2([str(base), str(crashed)], capsys)


def test_the_module_runs_as_a_command_with_one_line_for_a_bad_file(base, tmp_path):
    result = subprocess.run([sys.executable, "-m", "pour.compare", str(base), str(tmp_path / "missing.json")],
                            cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.count("\n") == 1 and "missing.json" in result.stderr


def test_a_side_run_with_set_overrides_is_rerun_with_them_and_named_as_the_scene_difference(tmp_path):
    overrides = ["sequencer.pour.angle=110"]
    tilted = scene_sha256(None, overrides)
    assert tilted != scene_sha256()
    base = write_evaluation(tmp_path / "b" / "e.json",
                            [{**record(s, True), "config": None, "config_overrides": []} for s in SEEDS])
    cand = write_evaluation(tmp_path / "c" / "e.json", [
        {**record(s, s != 500, scene=tilted), "config": None, "config_overrides": overrides} for s in SEEDS])
    out = tmp_path / "o"
    main([str(base), str(cand), "--out", str(out)])
    data = json.loads(out.with_suffix(".json").read_text())
    flip = data["modes"][0]["flips"][0]
    # this tree rebuilds the candidate's scene from its overrides, so its command is given without a note
    assert flip["rerun"]["candidate_note"] == "" and flip["rerun"]["base_note"] == ""
    assert "--set sequencer.pour.angle=110" in flip["rerun"]["candidate"]
    assert "--set" not in flip["rerun"]["base"]
    scene_rows = [d for d in data["identity_differences"] if d["field"] == "scene"]
    assert scene_rows == [{"mode": "oracle", "field": "scene", "base": "scenes/kitchen_pour.yaml",
                           "candidate": "scenes/kitchen_pour.yaml --set sequencer.pour.angle=110"}]
