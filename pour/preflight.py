"""Checks that run before the first episode, so that a run that cannot finish fails in its first seconds with
one line naming the problem and the fix (a `CommandError` of the right kind), not after its first episode."""

from __future__ import annotations

from pathlib import Path

from commandline.exit_codes import CheckpointProblem, EnvironmentProblem, UsageError

REPORT_SUFFIX = ".json"
# Memory one episode worker holds (bytes): MuJoCo, an EGL context, torch and the network; about 1 GB measured.
WORKER_MEMORY_BYTES = 1_000_000_000


def total_memory_bytes() -> int | None:
    """MemTotal of /proc/meminfo (bytes), or None where there is none. The total, not what is free now: free
    memory swings with the other processes of a shared machine, and a run's limit should not."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def check_workers(workers: int, episodes: int) -> str | None:
    """`UsageError` when the worker processes the run would start (at most one per episode; none for
    `workers` 1, which runs in this process) need more memory than the machine has; a warning line (returned)
    when they outnumber the cores, None otherwise."""
    import os

    started = min(workers, episodes) if workers > 1 else 0
    memory = total_memory_bytes()
    if memory is not None and started * WORKER_MEMORY_BYTES > memory:
        fits = max(1, memory // WORKER_MEMORY_BYTES)
        raise UsageError(f"--workers {workers} would start {started} processes of about "
                         f"{WORKER_MEMORY_BYTES / 1e9:.0f} GB each, and this machine has {memory / 1e9:.1f} GB "
                         f"of memory; pass --workers {min(fits, os.cpu_count() or 1)} or fewer")
    cores = os.cpu_count() or 1
    if started > cores:
        return (f"--workers {workers} starts {started} processes on {cores} cores: they take turns, so the run is "
                f"no faster than with --workers {cores}")
    return None


def report_paths(report: Path) -> tuple[Path, Path, Path]:
    """(JSON summary, per-episode JSON lines, markdown) for `--report FILE.json`; other suffixes are refused,
    since the three files are named by replacing it."""
    if report.is_dir():
        raise UsageError(f"--report {report} is a folder; pass a file path such as {report / ('eval' + REPORT_SUFFIX)}")
    if report.suffix != REPORT_SUFFIX:
        raise UsageError(f"--report {report}: the report is a {REPORT_SUFFIX} file (per-episode results go beside "
                         f"it as .jsonl, a markdown table as .md); pass e.g. --report "
                         f"{report.with_suffix(REPORT_SUFFIX)}")
    return report, report.with_suffix(".jsonl"), report.with_suffix(".md")


def check_weights(weights: Path, precision: str) -> None:
    """The AffordanceNet checkpoint loads (into this process's predictor cache) at `precision`."""
    from perception.affordancenet.checkpoint import CheckpointError
    from pour.learned import load_predictor

    fix = ("pass --weights with a checkpoint written by perception.train (the shipped one is "
           "perception/weights/affordancenet_lite.pt, see perception/weights/MODEL_CARD.md), or run --perception "
           "oracle")
    if not weights.is_file():
        raise CheckpointProblem(f"no AffordanceNet weights at {weights}; {fix}")
    try:
        load_predictor(weights, precision=precision)
    except CheckpointError as err:
        raise CheckpointProblem(f"AffordanceNet weights {weights}: {err.reason}; {fix}") from None
    except ValueError as err:  # a precision this device does not support
        raise UsageError(f"--precision {precision}: {err}") from None


def check_backend(backend: str) -> None:
    """The evaluation backend can be used here (Ray is an optional extra)."""
    if backend == "ray":
        import importlib.util

        if importlib.util.find_spec("ray") is None:
            raise EnvironmentProblem("--backend ray needs Ray, an optional extra: pip install -e '.[ray]' (or use "
                                     "--backend local)")


def check_rendering() -> None:
    """One tiny offscreen frame renders (see `sim.gl.check_rendering`)."""
    try:
        from sim import gl
    except Exception as err:  # sim's import loads MuJoCo with the chosen GL backend
        raise EnvironmentProblem(str(err)) from None
    try:
        gl.check_rendering()
    except gl.RenderingUnavailable as err:
        raise EnvironmentProblem(str(err)) from None

