"""The README's commands run as written: every `python` command in it (its shell blocks, its tables and its inline
code) names a script or module whose `--help` works and lists every option the command uses; CI installs and tests
as the README says; the README stays short."""

from __future__ import annotations

import json
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
MAX_LINES = 200

# Runs in one child process, so that the scripts' imports are paid once: each command's --help text, or the
# exit code it gave instead.
HELP_RUNNER = """
import contextlib, io, json, runpy, sys
out = {}
for target in json.loads(sys.argv[1]):
    buf = io.StringIO()
    sys.argv = [target, "--help"]
    try:
        with contextlib.redirect_stdout(buf):
            if target.endswith(".py"):
                runpy.run_path(target, run_name="__main__")
            else:
                runpy.run_module(target, run_name="__main__", alter_sys=True)
        code = 0
    except SystemExit as stop:
        code = stop.code or 0
    out[target] = {"code": code, "help": buf.getvalue()}
print(json.dumps(out))
"""


def shell_lines(text: str) -> list[str]:
    """The commands of the README's ```bash blocks: one per line and per `&&`, comments dropped."""
    commands = []
    for block in re.findall(r"```bash\n(.*?)```", text, flags=re.S):
        for line in block.splitlines():
            line = re.sub(r"\s+#\s.*$", "", line).strip()
            commands += [part.strip() for part in line.split("&&") if part.strip()]
    return commands


def inline_commands(text: str) -> list[str]:
    """The `python ...` code spans outside the shell blocks (tables and prose)."""
    prose = re.sub(r"```.*?```", "", text, flags=re.S)
    return [span for span in re.findall(r"`([^`\n]+)`", prose) if span.startswith("python ")]


def target_and_options(command: str) -> tuple[str, list[str]]:
    """The script or module a `python` command runs, and the long options it passes."""
    words = shlex.split(command)
    assert words[0] == "python", command
    target = words[2] if words[1] == "-m" else words[1]
    return target, [w.split("=")[0] for w in words if w.startswith("--")]


def python_commands() -> list[str]:
    text = README.read_text()
    return [c for c in shell_lines(text) + inline_commands(text) if c.startswith("python ")]


def test_the_readme_is_short():
    assert len(README.read_text().splitlines()) <= MAX_LINES


def test_the_readme_names_its_commands_so_that_this_test_can_find_them():
    commands = python_commands()
    targets = {target_and_options(c)[0] for c in commands}
    assert {"run_demo.py", "pytest", "pour.snapshot", "perception.evaluate"} <= targets, targets
    assert len(commands) >= 10


@pytest.mark.slow  # imports every command's modules (torch, rerun, matplotlib): ~15 s on an idle machine
def test_every_python_command_of_the_readme_has_a_help_that_lists_its_options():
    wanted: dict[str, set[str]] = {}
    for command in python_commands():
        target, options = target_and_options(command)
        if target != "pytest":
            wanted.setdefault(target, set()).update(options)
    result = subprocess.run([sys.executable, "-c", HELP_RUNNER, json.dumps(sorted(wanted))], cwd=REPO,
                            capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stderr[-2000:]
    helps = json.loads(result.stdout.strip().splitlines()[-1])
    for target, options in wanted.items():
        assert helps[target]["code"] == 0, (target, helps[target])
        missing = [o for o in sorted(options) if o not in helps[target]["help"]]
        assert not missing, f"{target} --help does not list {missing}"


def test_the_readmes_pytest_options_exist():
    options = set()
    for command in python_commands():
        target, opts = target_and_options(command)
        if target == "pytest":
            options.update(opts)
            assert "-n" not in shlex.split(command) or "auto" in shlex.split(command), command
    help_text = subprocess.run([sys.executable, "-m", "pytest", "--help"], cwd=REPO, capture_output=True,
                               text=True, timeout=120).stdout
    assert options and all(o in help_text for o in options), options
    assert "-n numprocesses" in help_text  # pytest-xdist, for -n auto


def test_the_readmes_viewer_command_is_installed():
    viewers = [c for c in shell_lines(README.read_text()) if c.startswith("rerun ")]
    assert viewers and (shutil.which("rerun") or (Path(sys.executable).parent / "rerun").exists())


def test_ci_installs_and_tests_as_the_readme_says():
    readme = shell_lines(README.read_text())
    install = next(c for c in readme if c.startswith("pip install"))
    ci = (REPO / ".ci" / "run").read_text().splitlines()
    assert install in ci and "python -m pytest" in readme and "python -m pytest" in ci
    assert ci.index(install) < ci.index("python -m pytest")
