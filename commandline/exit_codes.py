"""The exit status of every command of the project, and the errors that carry one.

A `CommandError` is a problem the user can fix; its message is one line naming the problem and the fix, and the
front end prints it without a traceback.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from enum import IntEnum


class ExitCode(IntEnum):
    OK = 0  # everything ran (an evaluation: every episode ended, every --fail-under gate passed)
    TASK_FAILED = 1  # the single episode failed, or a success rate fell below --fail-under
    INPUTS_FAILED = 1  # some inputs (images) could not be used; the others were processed
    REGRESSED = 1  # a comparison of two evaluations found a significant drop, or one beyond --max-drop
    USAGE = 2  # a bad argument or path (argparse uses 2 too)
    ENVIRONMENT = 3  # the machine cannot run it: no renderer, an output path that cannot be written, a full disk
    CHECKPOINT = 4  # the AffordanceNet weights are missing or unusable
    EPISODE_ERRORS = 5  # episodes crashed instead of ending (an `error` record); rerun to retry them
    INTERRUPTED = 130  # Ctrl-C or SIGTERM (128 + SIGINT, as shells report Ctrl-C)


EXIT_CODES_HELP = """exit codes:
  0    ran (an evaluation: every episode ended and every --fail-under gate passed)
  1    the single episode failed, a success rate fell below --fail-under, or a comparison (--baseline,
       --before, python -m pour.compare) found a significant drop
  2    usage: a bad argument or path
  3    environment: no offscreen renderer, an output path that cannot be written, or a full disk
  4    checkpoint: the AffordanceNet weights are missing or unusable
  5    some episodes crashed (error records); rerunning the same command retries only those
  130  interrupted (Ctrl-C or SIGTERM); finished results are kept and the same command resumes"""


class CommandError(Exception):
    """A problem the user can fix: one line with the problem and the fix, and the exit code of its kind."""

    exit_code: ExitCode = ExitCode.USAGE

    def __init__(self, message: str, exit_code: ExitCode | None = None):
        super().__init__(message)
        if exit_code is not None:
            self.exit_code = exit_code


class UsageError(CommandError):
    exit_code = ExitCode.USAGE


class EnvironmentProblem(CommandError):
    exit_code = ExitCode.ENVIRONMENT


class CheckpointProblem(CommandError):
    exit_code = ExitCode.CHECKPOINT


def run_command(prog: str, body: Callable[[], int]) -> int:
    """The exit code of `body()`, a command's work after its arguments were parsed: a `CommandError` becomes the
    one line `PROG: error: MESSAGE` on stderr and its exit code, Ctrl-C the line `PROG: interrupted` and
    `ExitCode.INTERRUPTED`, neither with a traceback."""
    try:
        return int(body())
    except CommandError as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return int(err.exit_code)
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return int(ExitCode.INTERRUPTED)
