"""What the tests that interrupt a child process need from it."""

from __future__ import annotations

import signal


def sigint_default() -> None:
    """``preexec_fn`` of a child the test will Ctrl-C: SIGINT's default action. A shell starts background jobs with
    SIGINT ignored and children inherit that, so a suite run with `&` would otherwise test a process that cannot
    be interrupted."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
