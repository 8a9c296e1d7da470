"""run_demo.py front door: bad input fails before the first episode with one line (problem and fix) and the exit
code of its kind; an evaluation's verdict (errors, --fail-under) is its exit code."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import pytest

import run_demo
from commandline.exit_codes import ExitCode
from pour.cli import _is_single_episode, _verdict
from pour.evaluate import summarise
from tests.child_process import sigint_default

ROOT = Path(__file__).resolve().parent.parent


def _run(capsys, *argv: str) -> tuple[int, str]:
    code = run_demo.main(list(argv))
    err = capsys.readouterr().err.strip()
    return code, err


def _one_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("run_demo.py: error: ")
    return lines[0]


def test_a_report_path_that_is_not_a_json_file_is_a_usage_error(capsys, tmp_path):
    code, err = _run(capsys, "--episodes", "2", "--perception", "oracle", "--report", str(tmp_path / "r.jsonl"))
    assert code == ExitCode.USAGE and "pass e.g. --report" in _one_line(err) and str(tmp_path / "r.json") in err
    code, err = _run(capsys, "--episodes", "2", "--perception", "oracle", "--report", str(tmp_path))
    assert code == ExitCode.USAGE and "is a folder" in _one_line(err)
    assert not list(tmp_path.iterdir())  # nothing was written, nothing ran


def test_output_paths_of_the_wrong_kind_or_unwritable_fail_first(capsys, tmp_path):
    a_file = tmp_path / "file"
    a_file.write_text("x")
    code, err = _run(capsys, "--perception", "oracle", "--recordings", str(a_file))
    assert code == ExitCode.USAGE and "is a file, not a folder" in _one_line(err)
    code, err = _run(capsys, "--episodes", "2", "--perception", "oracle", "--report", str(a_file / "eval.json"))
    assert code == ExitCode.USAGE and "is a file" in _one_line(err)
    # /proc/1 exists and takes no new files, even for root (a read-only folder does not stop root)
    code, err = _run(capsys, "--episodes", "2", "--perception", "oracle", "--report", "/proc/1/eval.json")
    assert code == ExitCode.ENVIRONMENT and "cannot write there" in _one_line(err)


@pytest.mark.parametrize("content, reason", [(None, "no AffordanceNet weights at"), (b"", "file is empty"),
                                             (b"PK\x03\x04 truncated", "cannot be read safely")])
def test_unusable_weights_are_a_checkpoint_error_with_the_fix(capsys, tmp_path, content, reason):
    weights = tmp_path / "w.pt"
    if content is not None:
        weights.write_bytes(content)
    code, err = _run(capsys, "--episodes", "2", "--perception", "affordancenet", "--weights", str(weights),
                     "--no-record", "--report", str(tmp_path / "r" / "eval.json"))
    line = _one_line(err)
    assert code == ExitCode.CHECKPOINT and reason in line and "--perception oracle" in line
    assert "--config" not in line  # run_demo.py has no --config
    assert not (tmp_path / "r" / "eval.jsonl").exists()  # no episode ran, no error was stored as a result


def test_the_ray_backend_without_ray_says_how_to_install_it(capsys, tmp_path):
    import importlib.util

    if importlib.util.find_spec("ray") is not None:
        pytest.skip("Ray is installed here")
    code, err = _run(capsys, "--episodes", "2", "--perception", "oracle", "--backend", "ray",
                     "--report", str(tmp_path / "eval.json"))
    assert code == ExitCode.ENVIRONMENT and "pip install -e '.[ray]'" in _one_line(err)


def test_argument_errors_name_the_value(capsys):
    with pytest.raises(SystemExit) as exit_info:
        run_demo.main(["--seed", "abc"])
    assert exit_info.value.code == ExitCode.USAGE
    assert "argument --seed: must be a whole number >= 0, got 'abc'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        run_demo.main(["--fail-under", "95"])
    assert "between 0 and 1" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:
        run_demo.main(["--disturb", "container_shift", "--disturb-strength", "5"])  # centimetres, not metres
    assert exit_info.value.code == ExitCode.USAGE
    assert "argument --disturb-strength: must be a distance in metres between 0 and 1" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        run_demo.main(["--disturb", "wind"])
    assert "invalid choice: 'wind'" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:  # noise acts on every look: a moment is for the shifts only
        run_demo.main(["--disturb", "depth_noise", "--disturb-strength", "0.004", "--disturb-at", "lift"])
    assert exit_info.value.code == ExitCode.USAGE
    assert "depth_noise acts on every look; a moment (--disturb-at lift) is for the shifts" in capsys.readouterr().err


def test_help_lists_the_exit_codes(capsys):
    with pytest.raises(SystemExit):
        run_demo.main(["--help"])
    out = capsys.readouterr().out
    for code in ExitCode:
        assert f"\n  {int(code):<4d} " in out, code


def _args(**kw) -> argparse.Namespace:
    base = dict(episodes=1, perception=None, report=None, fail_under=None, baseline=None, before=None)
    return argparse.Namespace(**{**base, **kw})


def test_a_report_or_a_gate_makes_one_episode_an_evaluation():
    assert _is_single_episode(_args())
    assert not _is_single_episode(_args(report=Path("r/eval.json")))
    assert not _is_single_episode(_args(fail_under=0.9))
    assert not _is_single_episode(_args(perception="both"))
    assert not _is_single_episode(_args(episodes=2))
    assert not _is_single_episode(_args(baseline=Path("r/base.json")))
    assert not _is_single_episode(_args(before="main"))


def _record(seed: int, mode: str, success: bool, reason: str | None = None, detail: str = "") -> dict:
    return {"seed": seed, "perception": mode, "success": success, "failure_reason": reason,
            "failure_detail": detail, "poured_fraction": 0.9 if success else 0.0}


def test_the_verdict_exit_codes(capsys):
    good = [_record(s, "oracle", s != 3, None if s != 3 else "spilled") for s in range(10)]  # 9/10
    assert _verdict(good, summarise(good), None) == ExitCode.OK
    assert _verdict(good, summarise(good), 0.9) == ExitCode.OK  # 0.9 is not below 0.9
    assert _verdict(good, summarise(good), 0.95) == ExitCode.TASK_FAILED
    assert "below --fail-under 0.95: oracle 0.900" in capsys.readouterr().err
    errored = [_record(s, "oracle", False, "error", f"RuntimeError: boom {s}\nTraceback ...") for s in range(3)]
    assert _verdict(errored, summarise(errored), None) == ExitCode.EPISODE_ERRORS
    line = _one_line(capsys.readouterr().err)
    assert "3 of 3 episodes crashed" in line and "seed 0 oracle: RuntimeError: boom 0" in line
    assert "retry" in line


def _subprocess_demo(env_updates: dict, *argv: str) -> subprocess.CompletedProcess:
    # as a user's shell would have it: no display, and no PYOPENGL_PLATFORM (importing sim sets it for EGL)
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "PYOPENGL_PLATFORM")}
    env.update(env_updates)
    return subprocess.run([sys.executable, str(ROOT / "run_demo.py"), *argv], capture_output=True, text=True,
                          env=env, timeout=300, cwd=ROOT)


@pytest.mark.parametrize("backend, says", [("glx", "offscreen rendering with MUJOCO_GL=glx failed"),
                                           # osmesa fails at import or at the first context, by PyOpenGL's mood
                                           ("osmesa", "MUJOCO_GL=osmesa")])
def test_a_renderer_that_cannot_work_is_an_environment_error_before_any_episode(tmp_path, backend, says):
    if backend == "osmesa":
        try:
            import ctypes.util

            if ctypes.util.find_library("OSMesa"):
                pytest.skip("this machine has OSMesa, so MUJOCO_GL=osmesa works here")
        except ImportError:
            pass
    report = tmp_path / "eval.json"
    proc = _subprocess_demo({"MUJOCO_GL": backend}, "--episodes", "2", "--perception", "oracle",
                            "--report", str(report))
    assert proc.returncode == ExitCode.ENVIRONMENT, proc.stderr[-2000:]
    line = [ln for ln in proc.stderr.splitlines() if ln.startswith("run_demo.py: error:")]
    assert len(line) == 1 and says in line[0] and "apt-get install libegl1" in line[0]
    assert "Traceback" not in proc.stderr and "libc++abi" not in proc.stderr
    assert not report.with_suffix(".jsonl").exists()


@pytest.mark.slow
def test_ctrl_c_during_an_evaluation_prints_the_resume_command_and_a_rerun_resumes(tmp_path):
    import signal
    import time

    report = tmp_path / "eval.json"
    argv = ["--episodes", "6", "--perception", "oracle", "--workers", "2", "--no-record", "--report", str(report)]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, str(ROOT / "run_demo.py"), *argv], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=sigint_default)
    results = report.with_suffix(".jsonl")
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and not (results.exists() and results.read_text().count("\n") >= 1):
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == ExitCode.INTERRUPTED, err[-2000:]
    assert "Traceback" not in err
    assert f"resume with: python run_demo.py {' '.join(argv)}" in err
    kept = results.read_text().count("\n")
    assert 1 <= kept < 6
    assert not report.exists()  # no report of a run that did not finish



def test_the_episode_summary_says_what_each_attempt_and_the_pour_did():
    """One episode's summary names each attempt's approach, the wrist camera's finding and its end, and the pour's
    side, tilt and raise, from the record alone (an older record without the wrist fields still prints)."""
    from control import PourResult
    from control.outcome import FailureReason, GraspAttempt, PourPlacement
    from pour.cli import format_summary
    from pour.record import EpisodeRecord

    attempts = (GraspAttempt(1, 20.0, -29.0, 0.072, "grasp", FailureReason.GRASP_FAILED, "finger gap 0 mm",
                             wrist_shift_m=0.004),
                GraspAttempt(2, 0.0, 0.0, 0.097, "verify", looked_again=True, wrist_shift_m=0.0301,
                             wrist_replanned=True))
    result = PourResult(True, 0.98, 0.0, 0.02, attempts=attempts, pour_placement=PourPlacement(-30.0, -140.0, 0.02))
    text = format_summary(EpisodeRecord(5, "cup", "oracle", "train", result).to_dict())
    assert ("attempt 1 (approach pitch 20 deg, yaw -29 deg, grasp 7.2 cm up, wrist camera saw the bottle 0.4 cm "
            "from the plan's): grasp_failed in grasp: finger gap 0 mm") in text
    assert ("attempt 2 (approach pitch 0 deg, yaw 0 deg, grasp 9.7 cm up, after a new look, wrist camera saw the "
            "bottle 3.0 cm from the plan's and planned again): holding") in text
    assert "pour from yaw -30 deg, tilt -140 deg, pour point raised 2.0 cm" in text
    old = EpisodeRecord(5, "cup", "oracle", "train", result).to_dict()
    for a in old["attempts"]:
        del a["wrist_shift_m"], a["wrist_replanned"]
    del old["pour_placement"]
    assert "attempt 2 (approach pitch 0 deg, yaw 0 deg, grasp 9.7 cm up, after a new look): holding" in \
        format_summary(old)
