"""The whole scene file, read once and checked everywhere: the simulator's sections (`sim.TaskConfig`), the
controller's and the pour verdict's (`control.config.ControlParams`), target estimation's
(`perception.geometry.GeometryParams`) and the put-away's (`pour.put_away.config.PutAwayConfig`).

    scene = load_scene("scenes/kitchen_pour.yaml", ["liquid.particle_count=20"])

Every problem is one `SceneConfigError` line naming the file, the key path and the fix, before any episode runs.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Iterable

from sim import TaskConfig  # first: it chooses the GL backend before MuJoCo loads

import mujoco  # noqa: E402

from control import FrankaSpec  # noqa: E402
from control.config import ControlParams  # noqa: E402
from control.ik import DifferentialIK  # noqa: E402
from control.planning import FreeSpacePlanner  # noqa: E402
from control.servo import actuator_velocity_limits  # noqa: E402
from perception.geometry import GeometryParams  # noqa: E402
from scenes import DEFAULT_TASK_CONFIG  # noqa: E402
from strict_config import ConfigError, NonNegative, from_mapping, project  # noqa: E402


@dataclass(frozen=True)
class Scene:
    """A scene file read whole: the simulator's configuration and the tuning of the layers above it."""

    config: TaskConfig
    control: ControlParams
    geometry: GeometryParams
    franka: FrankaSpec

    @property
    def sha256(self) -> str:
        """The effective configuration's identity (the file's keys and values with the overrides applied)."""
        return self.config.source.sha256 if self.config.source is not None else ""


def load_geometry_params(config: TaskConfig) -> GeometryParams:
    """Target estimation's tuning from the `geometry:` section (every number >= 0), with the finger pads' height
    from `robot:`; a bad key is a SceneConfigError naming it and the file."""
    shared = {"finger_pad_half_height": (config.robot.finger_pad_half_height, "robot.finger_pad_half_height")}
    try:
        return from_mapping(GeometryParams, config.geometry, "geometry", shared, NonNegative)
    except ConfigError as err:
        raise config.locate(err) from None


def load_control_params(config: TaskConfig) -> ControlParams:
    """The controller's tuning and the pour's verdict from the `sequencer:`, `skills:`, `ik:`, `verdict:` and
    `planning:` sections, with the grasp margins the sequencer shares with target estimation from `geometry:`
    and `robot:`; a bad key is a SceneConfigError naming it and the file."""
    geometry = load_geometry_params(config)  # the shared margin is checked where it is written
    shared = {"grasp.top_margin": (geometry.grasp_top_margin, "geometry.grasp_top_margin"),
              "grasp.pad_half_height": (config.robot.finger_pad_half_height, "robot.finger_pad_half_height")}
    try:
        return ControlParams.from_mapping(config.control, shared)
    except ConfigError as err:
        raise config.locate(err) from None


def free_space_planner(model: mujoco.MjModel, ik: DifferentialIK, franka: FrankaSpec,
                       params: ControlParams) -> FreeSpacePlanner | None:
    """The episode's joint-space planner on `ik`, its trajectories within `planning.velocity_headroom` of what
    `model`'s position actuators sustain; None with `planning.enabled` off. Both tasks' episodes make theirs here."""
    if not params.planning.enabled:
        return None
    return FreeSpacePlanner(ik, params.planning, params.skills.control_dt, params.skills.ik_rotation_tolerance,
                            actuator_velocity_limits(model, franka, params.planning.velocity_headroom))


def franka_spec(config: TaskConfig) -> FrankaSpec:
    """The controller's names and limits of the Franka: its view of the `robot:` section."""
    return project(FrankaSpec, config.robot)


def scene_of(config: TaskConfig) -> Scene:
    """Every layer's view of an already read configuration (the put-away's section checked too); raises
    SceneConfigError."""
    from pour.put_away.config import PutAwayConfig

    scene = Scene(config, load_control_params(config), load_geometry_params(config), franka_spec(config))
    PutAwayConfig.from_task_config(config)
    return scene


def load_scene(path: Path | str | None = None, overrides: Iterable[str] = ()) -> Scene:
    """Read and check a scene file (default: the shipped one) with `key.path=value` overrides; raises
    SceneConfigError (one line: file, key path, fix)."""
    return scene_of(TaskConfig.load(path, overrides))


@lru_cache(maxsize=8)
def _cached_scene(path: str, overrides: tuple[str, ...], mtime_ns: int, size: int) -> Scene:
    return load_scene(path, overrides)


def cached_scene(path: Path | str | None = None, overrides: Iterable[str] = ()) -> Scene:
    """`load_scene`, read again only when the file changes (an evaluation asks it for every episode)."""
    path = Path(path) if path is not None else DEFAULT_TASK_CONFIG
    try:
        stat = path.stat()
    except OSError:
        return load_scene(path, overrides)  # a missing file: its one-line error
    return _cached_scene(str(path.resolve()), tuple(overrides), stat.st_mtime_ns, stat.st_size)
