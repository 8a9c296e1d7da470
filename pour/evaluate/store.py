"""The results file of an evaluation: one JSON line per finished episode, appended (and synced to disk) the moment
it finishes, so that a killed run, a crashed worker or Ctrl-C loses nothing that had finished.

A line is reused by a later run only when it is a result (not an `error`) of the same `RunIdentity`; a file that
holds results of another identity for a mode being run is refused, never merged. `error` lines are never results:
those of the same identity are retried, those of another (a run before its scene file was fixed) are passed over.
One run at a time writes a file: `lock` holds an exclusive lock on `FILE.jsonl.lock` (with the holder's PID in
it) for the whole run, and every append checks that the file is still the one the run opened (not deleted or
replaced meanwhile).
"""

from __future__ import annotations

import fcntl
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

from pour.evaluate.jobs import ERROR, EpisodeJob, RunIdentity, record_key


class ResultsConflict(ValueError):
    """The results file holds results of another run; the message names the difference and the fix."""


class ResultsLocked(ResultsConflict):
    """Another run is writing the results file; the message names its PID."""


class ResultsWriteFailed(RuntimeError):
    """A result could not be written (disk full, file removed or made read-only); the run stops at once."""


class ResultsCorrupt(ValueError):
    """A line inside the results file (not a torn last line) is not a record, or two lines hold results of one
    episode; the message names the line numbers."""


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


def _parse_line(raw: bytes) -> dict[str, Any]:
    """One stored record, or ValueError saying what is wrong with the line."""
    try:
        record = json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise ValueError("not UTF-8 text") from None
    except json.JSONDecodeError:
        raise ValueError("not JSON") from None
    if not isinstance(record, dict):
        raise ValueError(f"a JSON {type(record).__name__}, not an object")
    if not isinstance(record.get("seed"), int) or not isinstance(record.get("perception"), str):
        raise ValueError("no integer 'seed' or no 'perception' name")
    return record


class ResultsStore:
    """Append-only JSON-lines results at `path`."""

    def __init__(self, path: Path | str):
        self.path = Path(path)
        self._lock_fd: int | None = None
        self._file_id: tuple[int, int] | None = None  # (device, inode) of the file this run appends to

    # ------------------------------------------------------------------------------------------ reading
    def read_numbered(self) -> tuple[list[tuple[int, dict[str, Any]]], bool]:
        """([(line number, record)], whether the last line is torn). A line that is not a record raises
        `ResultsCorrupt` naming its number, unless it is a torn last line (no newline after it)."""
        if not self.path.exists():
            return [], False
        lines = self.path.read_bytes().split(b"\n")
        torn = bool(lines[-1].strip())  # a file whose last write finished ends with a newline
        records = []
        for number, line in enumerate(lines, start=1):
            if not line.strip():
                continue
            try:
                records.append((number, _parse_line(line)))
            except ValueError as err:
                if number == len(lines):
                    continue
                shown = line[:60].decode("utf-8", "replace")
                raise ResultsCorrupt(f"{self.path} line {number} is not a JSON record ({err}: {shown!r}); delete "
                                     "that line, or the file to start over") from None
        return records, torn

    def read(self) -> tuple[list[dict[str, Any]], bool]:
        """(records, whether the last line is torn)."""
        numbered, torn = self.read_numbered()
        return [record for _, record in numbered], torn

    def reusable(self, jobs: Iterable[EpisodeJob], identities: dict[str, RunIdentity],
                 wanted=None) -> Reuse:
        """The stored results the jobs can reuse. `identities`: the run identity of each perception mode being
        run; `wanted(key)` says whether a record's job key is one of the jobs (default: the keys of `jobs`).
        Raises `ResultsConflict` when the file holds results of a mode being run produced by a run of another
        identity, `ResultsCorrupt` when two lines hold results of one episode."""
        if wanted is None:
            keys = {job.key() for job in jobs}
            wanted = keys.__contains__
        numbered, torn = self.read_numbered()
        reusable: dict[tuple, dict[str, Any]] = {}
        line_of: dict[tuple, int] = {}
        errors: set[tuple] = set()
        for number, record in numbered:
            mode = record.get("perception")
            if mode not in identities:
                continue  # another mode's results share the file; this run neither reads nor checks them
            ours = identities[mode]
            theirs = RunIdentity.from_dict(record.get("identity"))
            if record.get("failure_reason") == ERROR and theirs != ours:
                continue  # a crash is no result: it never blocks a run that changed what made it crash (a fixed scene)
            if theirs != ours:
                raise ResultsConflict(
                    f"{self.path} holds {mode} results of another run ({'; '.join(ours.differences(theirs))}); "
                    f"pass another --report path, or delete {self.path} to start over")
            key = record_key(record)
            if not wanted(key):
                continue
            if record.get("failure_reason") == ERROR:
                errors.add(key)
            elif key in reusable:
                raise ResultsCorrupt(
                    f"{self.path} lines {line_of[key]} and {number} both hold a result of seed {key[0]} {mode}"
                    + ("" if reusable[key].get("success") == record.get("success") else " (different outcomes)")
                    + "; one episode has one result: delete the line that is wrong, or the file to start over")
            else:
                reusable[key], line_of[key] = record, number
        return Reuse(reusable, len(errors - set(reusable)), torn)

    # ------------------------------------------------------------------------------------------ writing
    @property
    def lock_path(self) -> Path:
        return self.path.with_name(self.path.name + ".lock")

    def lock(self) -> None:
        """Hold the file for this run (until `unlock` or the process ends); `ResultsLocked` naming the PID of the
        run that holds it."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(fd, 32).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise ResultsLocked(f"{self.path} is being written by another run (PID {holder}); wait for it to end "
                                "(it resumes where it stops), or pass another --report path") from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._lock_fd = fd

    def unlock(self) -> None:
        if self._lock_fd is not None:
            os.close(self._lock_fd)  # closing drops the lock; the file stays (removing it would race a new run)
            self._lock_fd = None

    def prepare_for_append(self) -> None:
        """Create the folder and the file, cut off a torn last line (so that the next record starts a line of its
        own), and note which file this run appends to."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if self.path.exists():
            data = self.path.read_bytes()
            if data and not data.endswith(b"\n"):
                with self.path.open("r+b") as fh:
                    fh.truncate(data.rfind(b"\n") + 1)
        with self.path.open("ab"):
            pass
        stat = self.path.stat()
        self._file_id = (stat.st_dev, stat.st_ino)

    def append(self, record: dict[str, Any]) -> None:
        """Write one record as a line and sync it to disk before returning (`ResultsWriteFailed` if it cannot,
        or if the file was deleted or replaced since `prepare_for_append`)."""
        try:
            self._write_line((json.dumps(record, default=str) + "\n").encode())
        except FileNotFoundError:
            raise ResultsWriteFailed(f"{self.path} was deleted while this run wrote to it; the run stops (the "
                                     "results of this run are gone with it): rerun the same command to start "
                                     "over") from None
        except OSError as err:
            raise ResultsWriteFailed(f"writing a result to {self.path} failed ({err.strerror or err}); the results "
                                     "written before are kept: free space or pass another --report, then rerun "
                                     "the same command") from err

    def _write_line(self, line: bytes) -> None:
        flags = os.O_WRONLY | os.O_APPEND | (0 if self._file_id else os.O_CREAT)
        fd = os.open(self.path, flags, 0o644)
        try:
            if self._file_id is not None:
                stat = os.fstat(fd)
                if (stat.st_dev, stat.st_ino) != self._file_id:
                    raise ResultsWriteFailed(f"{self.path} was replaced by another file while this run wrote to "
                                             "it; the run stops: check what replaced it, then rerun the same "
                                             "command")
            view = memoryview(line)
            while view:
                view = view[os.write(fd, view):]
            os.fsync(fd)
        finally:
            os.close(fd)
