"""The results file of an evaluation: one JSON line per finished episode, appended (and synced to disk) the moment
it finishes, so that a killed run, a crashed worker or Ctrl-C loses nothing that had finished.

A line is reused by a later run only when it is a result (not an `error`) of the same `RunIdentity`; a file that
holds results of another identity for a mode being run is refused, never merged. `error` lines are never results:
those of the same identity are retried, those of another (a run before its scene file was fixed) are passed over.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

from pour.evaluate.jobs import ERROR, EpisodeJob, RunIdentity, record_key


class ResultsConflict(ValueError):
    """The results file holds results of another run; the message names the difference and the fix."""


class ResultsWriteFailed(RuntimeError):
    """A result could not be written (disk full, file removed or made read-only); the run stops at once."""


class ResultsCorrupt(ValueError):
    """A line inside the results file (not a torn last line) is not JSON; the message names the line."""


def load_results(path: Path) -> list[dict[str, Any]]:
    """Every record of a JSON-lines results file; a torn last line (a run killed mid-write) is skipped, a broken
    line elsewhere raises `ResultsCorrupt`."""
    return ResultsStore(path).read()[0]


@dataclass(frozen=True)
class Reuse:
    """What a run found in its results file: the reusable records by job key, how many errored episodes it
    will retry, and whether it cut off a torn last line."""

    records: dict[tuple, dict[str, Any]]
    errors_to_retry: int
    torn_line_dropped: bool


class ResultsStore:
    """Append-only JSON-lines results at `path`."""

    def __init__(self, path: Path | str):
        self.path = Path(path)

    def read(self) -> tuple[list[dict[str, Any]], bool]:
        """(records, whether the last line is torn)."""
        if not self.path.exists():
            return [], False
        text = self.path.read_text()
        lines = text.split("\n")
        torn = bool(lines[-1].strip())  # a file whose last write finished ends with a newline
        records = []
        for number, line in enumerate(lines, start=1):
            if not line.strip():
                continue
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError:
                if number == len(lines):
                    continue
                raise ResultsCorrupt(f"{self.path} line {number} is not a JSON record ({line[:60]!r}...); "
                                     "delete that line, or the file to start over") from None
        return records, torn

    def reusable(self, jobs: Iterable[EpisodeJob], identities: dict[EpisodeJob, RunIdentity]) -> Reuse:
        """The stored results `jobs` can reuse. Raises `ResultsConflict` when the file holds results of the
        same perception mode produced by a run of another identity."""
        records, torn = self.read()
        jobs = list(jobs)
        wanted = {job.key() for job in jobs}
        identity_of_mode = {job.perception: identities[job] for job in jobs}
        reusable: dict[tuple, dict[str, Any]] = {}
        errors: set[tuple] = set()
        for record in records:
            mode = record.get("perception")
            if mode not in identity_of_mode:
                continue  # another mode's results share the file; this run neither reads nor checks them
            ours = identity_of_mode[mode]
            theirs = RunIdentity.from_dict(record.get("identity"))
            if record.get("failure_reason") == ERROR and theirs != ours:
                continue  # a crash is no result: it never blocks a run that changed what made it crash (a fixed scene)
            if theirs != ours:
                raise ResultsConflict(
                    f"{self.path} holds {mode} results of another run ({'; '.join(ours.differences(theirs))}); "
                    f"pass another --report path, or delete {self.path} to start over")
            key = record_key(record)
            if key not in wanted:
                continue
            if record.get("failure_reason") == ERROR:
                errors.add(key)
            else:
                reusable[key] = record
        return Reuse(reusable, len(errors - set(reusable)), torn)

    def prepare_for_append(self) -> None:
        """Create the folder and cut off a torn last line, so that the next record starts a line of its own."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if not self.path.exists():
            return
        data = self.path.read_bytes()
        if data and not data.endswith(b"\n"):
            with self.path.open("r+b") as fh:
                fh.truncate(data.rfind(b"\n") + 1)

    def append(self, record: dict[str, Any]) -> None:
        """Write one record as a line and sync it to disk before returning (`ResultsWriteFailed` if it cannot)."""
        try:
            self._write_line(json.dumps(record, default=str) + "\n")
        except OSError as err:
            raise ResultsWriteFailed(f"writing a result to {self.path} failed ({err.strerror or err}); the results "
                                     "written before are kept: free space or pass another --report, then rerun "
                                     "the same command") from err

    def _write_line(self, line: str) -> None:
        with self.path.open("a") as fh:
            fh.write(line)
            fh.flush()
            os.fsync(fh.fileno())
