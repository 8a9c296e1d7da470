"""The one command-line convention: one exit-code enum, shared output-file checks, console entry points."""

from __future__ import annotations

import hashlib
import importlib
import os
import tomllib
from pathlib import Path

import pytest

from commandline import files
from commandline.exit_codes import CommandError, EnvironmentProblem, ExitCode, UsageError

REPO = Path(__file__).resolve().parents[1]


def test_every_console_entry_point_names_a_main_function_of_a_module_with_a_python_m_form():
    scripts = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["scripts"]
    assert {"pour-demo", "affordance-predict", "affordance-train"} <= set(scripts)
    for name, target in scripts.items():
        module_name, function = target.split(":")
        module = importlib.import_module(module_name)
        assert callable(getattr(module, function)), name
        assert 'if __name__ == "__main__":' in Path(module.__file__).read_text(), module_name


def test_the_commands_use_the_one_enum():
    import perception.predict
    import pour.cli

    assert perception.predict.ExitCode is ExitCode and pour.cli.ExitCode is ExitCode
    assert not (REPO / "pour" / "exit_codes.py").exists()
    assert ExitCode.INPUTS_FAILED == ExitCode.TASK_FAILED == 1 and ExitCode.ENVIRONMENT == 3
    for path in (REPO / "perception").rglob("*.py"):
        assert "class ExitCode" not in path.read_text(), path
        assert "return 2\n" not in path.read_text() or path.name == "ablation_mask_size.py", path


def test_a_folder_under_a_file_is_usage_and_a_folder_without_room_is_environment(tmp_path, monkeypatch):
    (tmp_path / "f").write_text("x")
    with pytest.raises(UsageError, match="is a file, not a folder"):
        files.check_writable_folder(tmp_path / "f" / "out", "--out")
    monkeypatch.setattr(files, "free_bytes", lambda folder: 1_000_000)
    with pytest.raises(EnvironmentProblem) as err:
        files.check_writable_folder(tmp_path / "out", "--out")
    assert err.value.exit_code == ExitCode.ENVIRONMENT and "1.0 MB free" in str(err.value)
    files.check_writable_folder(tmp_path / "out", "--out", need_bytes=1000)  # enough for what is asked


def test_an_atomic_write_that_fails_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    target = tmp_path / "report.json"
    files.write_atomically(target, "old\n")
    real_fsync = os.fsync

    def full_disk(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", full_disk)
    with pytest.raises(OSError, match="No space"):
        files.write_atomically(target, "new\n" * 1000)
    monkeypatch.setattr(os, "fsync", real_fsync)
    assert target.read_text() == "old\n" and sorted(p.name for p in tmp_path.iterdir()) == ["report.json"]


def test_file_sha256_is_the_content_hash_and_follows_a_change(tmp_path):
    path = tmp_path / "w.bin"
    path.write_bytes(b"abc")
    assert files.file_sha256(path) == hashlib.sha256(b"abc").hexdigest()
    path.write_bytes(b"abcd")
    assert files.file_sha256(path) == hashlib.sha256(b"abcd").hexdigest()


def test_a_command_error_carries_the_code_of_its_kind():
    assert UsageError("x").exit_code == ExitCode.USAGE and EnvironmentProblem("x").exit_code == ExitCode.ENVIRONMENT
    assert CommandError("x", ExitCode.CHECKPOINT).exit_code == ExitCode.CHECKPOINT
