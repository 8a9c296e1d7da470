"""Shared bits of the benchmark scripts: machine description, load, JSON output, phase timers."""

from __future__ import annotations

import datetime as _dt
import functools
import json
import os
import platform
import time
from collections import defaultdict
from pathlib import Path
from typing import Any, Callable

RESULTS = Path(__file__).resolve().parent / "results"


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def load_average() -> list[float]:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return []


def under_load(load: list[float] | None, cores: int | None = None) -> bool:
    """True when the 1-minute load average says something else was competing for the CPUs (> 1/4 of the cores,
    at least 0.5): figures taken then are pessimistic and noisy."""
    cores = cores or os.cpu_count() or 1
    return bool(load) and load[0] > max(0.5, 0.25 * cores)


def machine() -> dict[str, Any]:
    load = load_average()
    return {
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "host": platform.node(),
        "python": platform.python_version(),
        "date": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
        "load_average_start": load,
        "under_load": under_load(load),
    }


def write_json(name: str, results: dict[str, Any], out: Path | None = None) -> Path:
    out = out or RESULTS / name
    out.parent.mkdir(parents=True, exist_ok=True)
    results.setdefault("load_average_end", load_average())
    out.write_text(json.dumps(results, indent=2, default=str) + "\n")
    print(f"wrote {out}")
    return out


class PhaseTimer:
    """Wall-time accumulators around wrapped callables, exclusive of nested wrapped calls.

    `wrap(phase, fn)` returns a function that adds its own wall time to `phase`, minus the time spent in any other
    wrapped call it makes (those count in their own phase), so the phases partition the time they cover and
    `total - sum(phases)` is the unwrapped rest. `inclusive[phase]` keeps the outermost-call time as well.
    """

    def __init__(self) -> None:
        self.exclusive: dict[str, float] = defaultdict(float)
        self.inclusive: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)
        self._stack: list[list] = []  # [phase, child seconds]
        self._patched: list[tuple[object, str, object]] = []

    def wrap(self, phase: str, fn: Callable) -> Callable:
        stack, exclusive, inclusive, calls, clock = self._stack, self.exclusive, self.inclusive, self.calls, \
            time.perf_counter

        @functools.wraps(fn)
        def timed(*args, **kwargs):
            frame = [phase, 0.0]
            stack.append(frame)
            t0 = clock()
            try:
                return fn(*args, **kwargs)
            finally:
                dt = clock() - t0
                stack.pop()
                exclusive[phase] += dt - frame[1]
                calls[phase] += 1
                if stack:
                    stack[-1][1] += dt
                if not any(f[0] == phase for f in stack):  # outermost call of this phase
                    inclusive[phase] += dt

        return timed

    def patch(self, owner: object, name: str, phase: str) -> None:
        """Replace `owner.name` (a class or module attribute) by its timed version until `restore()`."""
        original = owner.__dict__[name] if isinstance(owner, type) else getattr(owner, name)
        self._patched.append((owner, name, original))
        setattr(owner, name, self.wrap(phase, original))

    def restore(self) -> None:
        for owner, name, original in reversed(self._patched):
            setattr(owner, name, original)
        self._patched.clear()

    def overhead_per_call_s(self, n: int = 20000) -> float:
        """Wall cost the wrapper adds to one call (s), measured on a no-op, for an instrumentation-error estimate."""
        probe = PhaseTimer()

        def noop():
            return None

        timed = probe.wrap("probe", noop)
        t0 = time.perf_counter()
        for _ in range(n):
            noop()
        bare = time.perf_counter() - t0
        t0 = time.perf_counter()
        for _ in range(n):
            timed()
        return max(0.0, (time.perf_counter() - t0 - bare) / n)
