"""One episode of an evaluation: what to run (`EpisodeJob`, many of them lazily: `EpisodePlan`), what produced
its result (`RunIdentity`), and running it in this process (`run_job`)."""

from __future__ import annotations

import errno
import importlib
import importlib.metadata
import time
import traceback
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass, fields, replace
from functools import lru_cache
from pathlib import Path
from typing import Any

from commandline.files import MIN_FREE_BYTES, file_sha256, free_bytes

LEARNED_MODES = ("affordancenet", "learned")
# The failure reason of an episode that crashed instead of ending (never a result): control.FailureReason.ERROR's
# value, written out because importing `control` loads MuJoCo, which must wait until `sim` has chosen the GL
# backend (tests/test_outcome.py checks that the two agree).
ERROR = "error"
# Math threads (torch, OpenMP, MKL) of every episode of an evaluation, in a worker or not: a convolution split
# over another number of threads rounds differently, and a record must not depend on --workers.
EPISODE_TORCH_THREADS = 1
DISK_FULL_ERRNOS = (errno.ENOSPC, errno.EDQUOT)
# What one episode of each task runs ("module:function"; run_demo.py --task picks the task).
TASK_RUNNERS = {"pour": "pour.episode:run_episode", "put_away": "pour.put_away.episode:run_put_away_episode"}


class OutputUnwritable(RuntimeError):
    """An episode's output (its recording) could not be written: a full disk. The run stops; the message names
    the folder and the fix."""


@dataclass(frozen=True)
class EpisodeJob:
    """One episode to run. `target` None lets the seed choose the container; `task` one of `TASK_RUNNERS`."""

    seed: int
    perception: str
    target: str | None = None
    record_dir: str | None = None
    weights: str | None = None  # AffordanceNet checkpoint for perception="affordancenet"
    precision: str = "auto"  # AffordanceNet compute precision (perception/affordancenet/precision.py)
    runner: str | None = None  # "module:function" that runs one episode (None: the task's; tests plug in fakes)
    objects: str = "train"  # the object family set (sim.families.FamilySet) the scenes draw from
    disturbance: str = "none"  # pour.disturbance.DisturbanceKind value, applied after the first look
    disturbance_strength: float = 0.0  # m
    closed_loop: bool = True  # look again, verify and retry the grasp (False: perceive once, one attempt)
    disturbance_at: str = "first_look"  # pour.disturbance.DisturbanceMoment value
    task: str = "pour"  # a key of TASK_RUNNERS

    def __post_init__(self) -> None:
        if self.task not in TASK_RUNNERS:
            raise ValueError(f"unknown task '{self.task}'; choose one of {sorted(TASK_RUNNERS)}")

    @property
    def episode_runner(self) -> str:
        """The "module:function" this job runs."""
        return self.runner or TASK_RUNNERS[self.task]
    config: str | None = None  # the scene file (None: the shipped scenes/kitchen_pour.yaml)
    config_overrides: tuple[str, ...] = ()  # its `key.path=value` overrides (--set)

    def key(self) -> tuple[int, str, str | None]:
        return (self.seed, self.perception, self.target)

    @property
    def learned(self) -> bool:
        return self.perception in LEARNED_MODES


class EpisodePlan(Sequence):
    """The jobs of an evaluation: seeds `first_seed` .. `first_seed + episodes - 1` of each run in `runs` (a job
    whose seed is ignored), mode by mode, each job built when it is asked for."""

    def __init__(self, runs: Sequence[EpisodeJob], first_seed: int, episodes: int):
        self._runs = tuple(runs)
        self.first_seed = first_seed
        self.episodes = episodes
        self._run_of = {(run.perception, run.target): run for run in self._runs}

    def runs(self) -> tuple[EpisodeJob, ...]:
        """One job of each run (mode), at the first seed."""
        return tuple(replace(run, seed=self.first_seed) for run in self._runs)

    def __len__(self) -> int:
        return len(self._runs) * self.episodes

    def __getitem__(self, index: int) -> EpisodeJob:  # type: ignore[override]
        if not -len(self) <= index < len(self):
            raise IndexError(index)
        index %= len(self)
        return replace(self._runs[index // self.episodes], seed=self.first_seed + index % self.episodes)

    def __iter__(self) -> Iterator[EpisodeJob]:
        for run in self._runs:
            for seed in range(self.first_seed, self.first_seed + self.episodes):
                yield replace(run, seed=seed)

    def contains(self, key: tuple[int, str, str | None]) -> bool:
        """Whether a job of this plan has `key` (`EpisodeJob.key`)."""
        seed, perception, target = key
        return (perception, target) in self._run_of and self.first_seed <= seed < self.first_seed + self.episodes


def record_key(record: dict[str, Any]) -> tuple[int, str, str | None]:
    """The `EpisodeJob.key` of a stored result."""
    return (int(record["seed"]), str(record["perception"]), record.get("requested_target"))


@dataclass(frozen=True)
class RunIdentity:
    """What produced a result. A stored result is reused only by a run of the same identity: the same
    perception mode, weights file (by content), resolved compute precision, scene (the effective configuration:
    the file's keys and values with the --set overrides applied, `scene_sha256`), object family set and package
    version. `weights_sha256` and `precision` are None for modes that run no network."""

    perception: str
    weights_sha256: str | None
    precision: str | None
    scene_sha256: str
    version: str
    objects: str = "train"
    disturbance: str = "none"  # "KIND STRENGTH_M" (+ " at MOMENT" after the first look), or "none"
    closed_loop: bool = True
    torch_threads: int = EPISODE_TORCH_THREADS  # math threads of each episode (results differ with them)
    task: str = "pour"  # what the episodes did (a key of TASK_RUNNERS)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @staticmethod
    def from_dict(raw: Any) -> "RunIdentity | None":
        """The identity stored with a result, or None when the line has none (written before identities)."""
        names = {f.name for f in fields(RunIdentity)}
        if isinstance(raw, dict) and "task" not in raw:  # written before there was a second task: a pour's
            raw = {**raw, "task": "pour"}
        if not isinstance(raw, dict) or set(raw) != names:
            return None
        return RunIdentity(**raw)

    def differences(self, other: "RunIdentity | None") -> list[str]:
        """'field: theirs -> ours' for every field that differs (everything when `other` has no identity)."""
        if other is None:
            return ["no run identity (written by an older version)"]
        return [f"{f.name} {_short(getattr(other, f.name))} there, {_short(getattr(self, f.name))} here"
                for f in fields(self) if getattr(self, f.name) != getattr(other, f.name)]


def _short(value: Any) -> str:
    return value[:12] if isinstance(value, str) and len(value) == 64 else str(value)


@lru_cache(maxsize=1)
def package_version() -> str:
    try:
        return importlib.metadata.version("affordance-pour")
    except importlib.metadata.PackageNotFoundError:  # run from a source tree that was never installed
        return "unknown"


def identity_of(job: EpisodeJob) -> RunIdentity:
    """The identity of the run `job` belongs to. For learned jobs this reads the weights file and resolves the
    precision on this machine ("auto" becomes "bf16" or "fp32"; without importing torch where the kernel lists the
    CPU's features)."""
    weights_sha = precision = None
    if job.learned:
        from perception.precision_choice import choose_precision, cpu_has_native_bf16_without_torch
        from perception.shipped import DEFAULT_WEIGHTS

        weights_sha = file_sha256(job.weights or DEFAULT_WEIGHTS)
        precision = choose_precision(job.precision, "cpu", cpu_has_native_bf16_without_torch)
    disturbance = "none" if job.disturbance == "none" or job.disturbance_strength <= 0 else \
        f"{job.disturbance} {job.disturbance_strength:g}" + \
        ("" if job.disturbance_at == "first_look" else f" at {job.disturbance_at}")
    return RunIdentity(job.perception, weights_sha, precision, scene_sha256(job.config, job.config_overrides),
                       package_version(), job.objects, disturbance, job.closed_loop, task=job.task)


@lru_cache(maxsize=32)
def _scene_sha256(path: str, overrides: tuple[str, ...], mtime_ns: int, size: int) -> str:
    from strict_config import ConfigSource

    return ConfigSource.read(path, overrides).sha256


def scene_sha256(config: Path | str | None = None, overrides: Sequence[str] = ()) -> str:
    """The identity of the effective scene configuration: the keys and values of the file `config` (None: the
    shipped one) with `overrides` applied, not its layout or comments (cached while the file's modification time
    and size stay the same). Raises `strict_config.ConfigError` for a file that cannot be read."""
    from scenes import DEFAULT_TASK_CONFIG

    path = Path(config) if config is not None else DEFAULT_TASK_CONFIG
    try:
        stat = path.stat()
    except OSError:
        from strict_config import ConfigSource

        return ConfigSource.read(path, overrides).sha256  # a missing file: its one-line error
    return _scene_sha256(str(path.resolve()), tuple(overrides), stat.st_mtime_ns, stat.st_size)


def check_scenes(jobs: Sequence[EpisodeJob]) -> None:
    """Read every scene the jobs name (file and overrides) whole, before the first episode: a bad one raises
    `sim.SceneConfigError` (one line naming the file, the key and the fix) instead of failing every episode."""
    from pour.scene import cached_scene

    for config, overrides in dict.fromkeys((job.config, tuple(job.config_overrides)) for job in jobs):
        cached_scene(config, overrides)


def recording_path(folder: Path | str, seed: int, perception: str, objects: str = "train", task: str = "pour") -> Path:
    """Where an episode's Rerun recording goes inside `folder` (scenes of the default `train` families carry no
    family-set suffix; the pour's episodes no task prefix)."""
    suffix = "" if objects == "train" else f"_{objects}"
    prefix = "episode" if task == "pour" else f"{task}_episode"
    return Path(folder) / f"{prefix}_seed{seed}_{perception}{suffix}.rrd"


def error_record(job: EpisodeJob, detail: str) -> dict[str, Any]:
    """The stored line of an episode that crashed: kept for the report, retried by the next run."""
    return {"seed": job.seed, "perception": job.perception, "requested_target": job.target, "objects": job.objects,
            "success": False, "failure_reason": ERROR, "failure_detail": detail, "task": job.task}


def _disk_full(job: EpisodeJob, err: BaseException | None) -> str | None:
    """The one-line problem when the episode's recordings folder is full (or `err` says the disk is), else None."""
    if job.record_dir is None:
        return None
    folder = Path(job.record_dir)
    said = isinstance(err, OSError) and err.errno in DISK_FULL_ERRNOS
    free = free_bytes(folder)
    if said or free < MIN_FREE_BYTES:
        return (f"--recordings {folder}: the disk is full ({free / 1e6:.1f} MB free, an episode's recording needs "
                f"up to {MIN_FREE_BYTES / 1e6:.0f} MB); free space or pass --recordings on another disk, then rerun "
                "the same command (it reuses every finished episode)")
    return None


def run_job(job: EpisodeJob) -> dict[str, Any]:
    """Run one episode in this process and return its outcome as a JSON-ready dict.

    An exception inside the episode becomes an `error` record (with its traceback); KeyboardInterrupt passes.
    An episode that cannot write its recording (a full disk: checked before it starts, and after it failed) is
    an `error` record with `output_unwritable`, the one line that stops the run.
    """
    start = time.perf_counter()
    full = _disk_full(job, None)
    if full is not None:
        return {**error_record(job, full), "output_unwritable": full, "wall_time": 0.0}
    try:
        module_name, function_name = job.episode_runner.split(":")
        run_episode = getattr(importlib.import_module(module_name), function_name)
        from pour.disturbance import Disturbance

        kwargs: dict[str, Any] = {"perception": job.perception, "target": job.target, "precision": job.precision,
                                  "objects": job.objects, "closed_loop": job.closed_loop,
                                  "disturbance": Disturbance(job.disturbance, job.disturbance_strength,
                                                             job.disturbance_at)}
        if job.weights is not None:
            kwargs["weights"] = Path(job.weights)
        if job.config is not None or job.config_overrides:
            kwargs.update(config=job.config, config_overrides=tuple(job.config_overrides))
        if job.record_dir is not None:
            kwargs["record_path"] = recording_path(job.record_dir, job.seed, job.perception, job.objects, job.task)
        outcome = run_episode(job.seed, **kwargs).to_dict()
    except Exception as err:
        outcome = error_record(job, f"{type(err).__name__}: {err}\n{traceback.format_exc(limit=5)}")
        full = _disk_full(job, err)
        if full is not None:
            outcome["output_unwritable"] = full
    # the scene's file and overrides beside its hash in the identity: what a rerun of this one episode passes
    outcome.update(seed=job.seed, perception=job.perception, requested_target=job.target, objects=job.objects,
                   task=job.task, config=job.config, config_overrides=list(job.config_overrides),
                   wall_time=outcome.get("wall_time") or time.perf_counter() - start)
    return outcome
