"""Output files of the commands: can a folder be written, has it room, write a file whole or not at all, and
the SHA-256 that identifies an input file.

Every check raises a `CommandError` of the right kind (a path that is a file where a folder is wanted: usage;
a folder that cannot be written or has no room: environment) with one line naming the path and the fix.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
from functools import lru_cache
from pathlib import Path

from commandline.exit_codes import EnvironmentProblem, UsageError

# Room a command wants on the disk of an output folder before its first write (bytes): a results line is ~2 kB,
# a report ~50 kB, a recording a few MB; under this much a run would fail at its first write.
MIN_FREE_BYTES = 64 * 1024 * 1024
# Bytes the writability probe writes and syncs: an empty file can be created on a full disk, a block cannot.
PROBE_BYTES = 64 * 1024


def _existing_parent(path: Path) -> Path:
    parent = path.parent if str(path.parent) else Path(".")
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    return parent


def free_bytes(folder: Path) -> int:
    """Bytes free to this process on the file system of `folder` (or of its nearest existing parent)."""
    probe = folder if folder.exists() else _existing_parent(folder)
    return shutil.disk_usage(probe).free


def check_free_space(folder: Path, flag: str, need_bytes: int = MIN_FREE_BYTES) -> None:
    """`EnvironmentProblem` when the disk of `folder` has less than `need_bytes` free."""
    free = free_bytes(folder)
    if free < need_bytes:
        raise EnvironmentProblem(f"{flag} {folder}: only {free / 1e6:.1f} MB free on its disk (a run needs at least "
                                 f"{need_bytes / 1e6:.0f} MB); free space or pass a folder on another disk")


def check_writable_folder(folder: Path, flag: str, need_bytes: int = MIN_FREE_BYTES) -> None:
    """`folder` is (or can be made) a folder in which this process can create and fill files, with at least
    `need_bytes` free on its disk."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise UsageError(f"{flag} {folder} is a file, not a folder; pass a folder path (it is created if missing)")
    blocker = _existing_parent(folder / "probe")
    if not blocker.is_dir():
        raise UsageError(f"{flag} {folder}: {blocker} is a file, not a folder; pass a path under a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".write-check-") as fh:
            fh.write(b"\0" * PROBE_BYTES)
            fh.flush()
            os.fsync(fh.fileno())
    except OSError as err:
        raise EnvironmentProblem(f"{flag} {folder}: cannot write there ({err.strerror or err}); pass a folder you "
                                 "can write to, or free space on its disk") from None
    check_free_space(folder, flag, need_bytes)


def check_writable_file(path: Path, flag: str, example_suffix: str = ".json") -> None:
    """`path` is not a folder, its folder is writable (with room), and an existing file there can be appended to."""
    path = Path(path)
    if path.is_dir():
        raise UsageError(f"{flag} {path} is a folder; pass a file path such as {path / ('eval' + example_suffix)}")
    check_writable_folder(path.parent, flag)
    if path.exists():
        try:
            with path.open("a"):
                pass
        except OSError as err:
            raise EnvironmentProblem(f"{flag} {path}: cannot write it ({err.strerror or err}); pass another path "
                                     "or make the file writable") from None


def write_atomically(path: Path, data: bytes | str) -> None:
    """Write `data` to `path` whole or not at all: a temporary file beside it, synced, then renamed over it.

    On any `OSError` (a full disk, a folder made read-only) the temporary file is removed, whatever stood at
    `path` before is untouched, and the error passes on.
    """
    path = Path(path)
    payload = data.encode() if isinstance(data, str) else data
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(payload)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


@lru_cache(maxsize=32)
def _file_sha256(path: str, mtime_ns: int, size: int) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def file_sha256(path: Path | str) -> str:
    """Hex SHA-256 of a file's bytes (cached while its modification time and size stay the same)."""
    stat = Path(path).stat()
    return _file_sha256(str(Path(path).resolve()), stat.st_mtime_ns, stat.st_size)
