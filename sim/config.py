"""Typed view of the task configuration in `scenes/kitchen_pour.yaml`.

The YAML is the single place where physical constants and randomisation ranges live; this module only reads and
validates it, so that a typo in a name fails once, at load time, with a message that says what to fix.
"""

from __future__ import annotations

import math

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from scenes import DEFAULT_TASK_CONFIG
from sim.errors import SceneConfigError
from sim.families import FamilySet, ObjectFamily, families_in, parse_families


Range = tuple[float, float]


def _range(value: Any, key: str) -> Range:
    if isinstance(value, (int, float)):
        return float(value), float(value)
    if isinstance(value, (list, tuple)) and len(value) == 2 and float(value[0]) <= float(value[1]):
        return float(value[0]), float(value[1])
    raise SceneConfigError(f"'{key}' must be a number or a [low, high] range with low <= high, got {value!r}")


def _positive(value: Any, key: str) -> float:
    if isinstance(value, (int, float)) and not isinstance(value, bool) and value > 0:
        return float(value)
    raise SceneConfigError(f"'{key}' must be a positive number, got {value!r}")


def _sleep_tolerance(value: Any, path: Path) -> float | None:
    if value is None:
        return None
    if isinstance(value, (int, float)) and not isinstance(value, bool) and value > 0:
        return float(value)
    raise SceneConfigError(f"{path}: physics.sleep_tolerance must be a positive speed in m/s, or null to keep every "
                           f"body awake; got {value!r}")


def _quiet_timestep(value: Any, control_dt: Any, path: Path) -> float | None:
    """None, or a positive timestep (s) that divides the control period (`skills.control_dt`) into whole steps."""
    if value is None:
        return None
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and value > 0
    if ok and isinstance(control_dt, (int, float)):
        steps = control_dt / value
        ok = steps >= 1 and abs(steps - round(steps)) < 1e-9
    if ok:
        return float(value)
    raise SceneConfigError(f"{path}: physics.quiet_timestep must be a positive timestep in s that divides "
                           f"skills.control_dt ({control_dt}) into whole steps, or null to keep the model's; "
                           f"got {value!r}")


def _tilt(value: Any, key: str, path: Path) -> float:
    if not isinstance(value, bool) and isinstance(value, (int, float)) and 0.0 <= value < math.pi / 2:
        return float(value)
    raise SceneConfigError(f"{path}: {key} must be an angle in radians from 0 up to (not including) pi/2, "
                           f"got {value!r}")


def _flag(value: Any, key: str, path: Path) -> bool:
    if isinstance(value, bool):
        return value
    raise SceneConfigError(f"{path}: {key} must be true or false, got {value!r}")


@dataclass(frozen=True)
class KitchenConfig:
    package: str
    model: str
    remove_bodies: tuple[str, ...]
    shadowsize: int
    offsamples: int
    offscreen_size: tuple[int, int]


SOLVERS = ("Newton", "CG", "PGS")
CONES = ("pyramidal", "elliptic")


@dataclass(frozen=True)
class PhysicsConfig:
    """MuJoCo solver options (``mjOption``) that the scene sets on top of the kitchen MJCF's."""

    solver: str  # one of SOLVERS
    iterations: int
    tolerance: float
    ls_iterations: int
    cone: str  # friction cone, one of CONES
    impratio: float  # frictional / normal constraint impedance ratio (> 1: stiffer friction, less creep)
    sleep_tolerance: float | None = None  # m/s; set: islands at rest below it sleep (MuJoCo's mjENBL_SLEEP)
    # s; set: the physics timestep of the episode phases in which no liquid moves (control.phases.PHASE_SIMULATION)
    quiet_timestep: float | None = None


@dataclass(frozen=True)
class RobotConfig:
    base_position: tuple[float, float, float]
    home_qpos: tuple[float, ...]
    gravity_compensation: bool
    tool_site: str
    finger_open_width: float
    arm_joints: tuple[str, ...]
    finger_joints: tuple[str, ...]
    arm_actuators: tuple[str, ...]
    finger_actuators: tuple[str, ...]
    hand_body: str
    finger_bodies: tuple[str, ...]
    base_body: str
    link_prefix: str
    velocity_limits: tuple[float, ...]  # rad/s
    pad_centre_depth: float  # m along the tool's z axis
    finger_grip_gain: float  # N/m: position gain of each finger actuator (the squeeze is gain x half the width)


@dataclass(frozen=True)
class WorkspaceConfig:
    surface_height: float
    x_range: Range
    y_range: Range
    reach_radius: Range
    min_clearance: float
    max_placement_tries: int
    layout_restarts: int


@dataclass(frozen=True)
class CameraConfig:
    name: str
    width: int
    height: int
    fovy_deg: float
    position: tuple[float, float, float]
    look_at: tuple[float, float, float]
    position_jitter: float
    look_at_jitter: float
    wrist_camera: bool
    wrist_camera_position: tuple[float, float, float]  # m, in the hand body's frame
    wrist_camera_xyaxes: tuple[float, ...]
    wrist_camera_fovy_deg: float


@dataclass(frozen=True)
class LightingConfig:
    directional_diffuse: Range
    headlight_ambient: Range


@dataclass(frozen=True)
class LiquidConfig:
    particle_count: int
    particle_radius: float
    particle_mass: float
    particle_condim: int
    particle_friction: tuple[float, float, float]
    particle_rgba: tuple[float, float, float, float]
    spawn_gap: float
    solref: tuple[float, float]
    settle_time: float
    ride_while_still: bool  # held upright and still, the liquid moves rigidly with the bottle (sim.liquid_ride)
    rest_after_pour: bool  # after the pour, the liquid at rest moves rigidly with its vessel (KitchenSim.rest_liquid)
    ride_into_tilt: float  # rad; the ride carries on into the tilt until the bottle is this far from upright


@dataclass(frozen=True)
class MetricsConfig:
    bottle_upright_max_tilt: float
    unstable_velocity: float
    in_flight_speed: float  # m/s; a particle outside every vessel and faster than this, touching nothing, is in flight


@dataclass(frozen=True)
class TaskSpec:
    source: str
    targets: tuple[str, ...]
    distractors: tuple[str, ...]
    distractor_count: tuple[int, int]
    object_yaw: Range
    bottle_target_distance: Range


@dataclass(frozen=True)
class TaskConfig:
    kitchen: KitchenConfig
    physics: PhysicsConfig
    robot: RobotConfig
    workspace: WorkspaceConfig
    camera: CameraConfig
    lighting: LightingConfig
    liquid: LiquidConfig
    metrics: MetricsConfig
    task: TaskSpec
    objects: dict[str, dict[str, Any]] = field(default_factory=dict)  # the YAML's blocks, as written
    # the controller's tuning and the task's verdict (the sequencer:, skills:, ik:, verdict: and planning:
    # sections), as written; read by pour
    control: dict[str, dict[str, Any]] = field(default_factory=dict)
    geometry: dict[str, Any] = field(default_factory=dict)  # target estimation's tuning, as written; read by pour
    put_away: dict[str, Any] = field(default_factory=dict)  # the put-away task's section, as written; read by pour
    families: dict[str, tuple[ObjectFamily, ...]] = field(default_factory=dict)  # class -> its shape families
    source_path: Path | None = None

    @staticmethod
    def load(path: Path | str | None = None) -> "TaskConfig":
        """Read and validate a task YAML (default: `scenes/kitchen_pour.yaml`)."""
        path = Path(path) if path is not None else DEFAULT_TASK_CONFIG
        if not path.is_file():
            raise SceneConfigError(f"task configuration {path} does not exist; pass the path of a YAML like "
                                   f"{DEFAULT_TASK_CONFIG}")
        raw = yaml.safe_load(path.read_text())
        try:
            return TaskConfig._from_dict(raw, path)
        except KeyError as err:
            raise SceneConfigError(f"{path}: missing key {err}; compare with {DEFAULT_TASK_CONFIG}") from None

    @staticmethod
    def _from_dict(raw: dict[str, Any], path: Path) -> "TaskConfig":
        k, r, w, c = raw["kitchen"], raw["robot"], raw["workspace"], raw["camera"]
        lq, m, t, ph = raw["liquid"], raw["metrics"], raw["task"], raw["physics"]
        if ph["solver"] not in SOLVERS:
            raise SceneConfigError(f"{path}: physics.solver is {ph['solver']!r}; choose one of {list(SOLVERS)}")
        if ph["cone"] not in CONES:
            raise SceneConfigError(f"{path}: physics.cone is {ph['cone']!r}; choose one of {list(CONES)}")
        cfg = TaskConfig(
            kitchen=KitchenConfig(k["package"], k["model"], tuple(k.get("remove_bodies", [])), int(k["shadowsize"]),
                                  int(k["offsamples"]), tuple(k["offscreen_size"])),
            physics=PhysicsConfig(ph["solver"], int(ph["iterations"]), float(ph["tolerance"]),
                                  int(ph["ls_iterations"]), ph["cone"], float(ph["impratio"]),
                                  _sleep_tolerance(ph.get("sleep_tolerance"), path),
                                  _quiet_timestep(ph.get("quiet_timestep"), raw.get("skills", {}).get("control_dt"),
                                                  path)),
            robot=RobotConfig(tuple(r["base_position"]), tuple(float(q) for q in r["home_qpos"]),
                              bool(r["gravity_compensation"]), r["tool_site"], float(r["finger_open_width"]),
                              tuple(r["arm_joints"]), tuple(r["finger_joints"]), tuple(r["arm_actuators"]),
                              tuple(r["finger_actuators"]), r["hand_body"], tuple(r["finger_bodies"]),
                              r["base_body"], r["link_prefix"], tuple(float(v) for v in r["velocity_limits"]),
                              float(r["pad_centre_depth"]), _positive(r["finger_grip_gain"], "robot.finger_grip_gain")),
            workspace=WorkspaceConfig(float(w["surface_height"]), _range(w["x_range"], "workspace.x_range"),
                                      _range(w["y_range"], "workspace.y_range"),
                                      _range(w["reach_radius"], "workspace.reach_radius"),
                                      float(w["min_clearance"]), int(w["max_placement_tries"]),
                                      int(w["layout_restarts"])),
            camera=CameraConfig(c["name"], int(c["width"]), int(c["height"]), float(c["fovy_deg"]),
                                tuple(c["position"]), tuple(c["look_at"]), float(c["position_jitter"]),
                                float(c["look_at_jitter"]), bool(c["wrist_camera"]),
                                tuple(float(v) for v in c["wrist_camera_position"]),
                                tuple(float(v) for v in c["wrist_camera_xyaxes"]), float(c["wrist_camera_fovy_deg"])),
            lighting=LightingConfig(_range(raw["lighting"]["directional_diffuse"], "lighting.directional_diffuse"),
                                    _range(raw["lighting"]["headlight_ambient"], "lighting.headlight_ambient")),
            liquid=LiquidConfig(int(lq["particle_count"]), float(lq["particle_radius"]), float(lq["particle_mass"]),
                                int(lq["particle_condim"]),
                                tuple(lq["particle_friction"]), tuple(lq["particle_rgba"]), float(lq["spawn_gap"]),
                                tuple(lq["solref"]), float(lq["settle_time"]),
                                _flag(lq["ride_while_still"], "liquid.ride_while_still", path),
                                _flag(lq["rest_after_pour"], "liquid.rest_after_pour", path),
                                _tilt(lq["ride_into_tilt"], "liquid.ride_into_tilt", path)),
            metrics=MetricsConfig(float(m["bottle_upright_max_tilt"]),
                                  float(m["unstable_velocity"]), float(m["in_flight_speed"])),
            task=TaskSpec(t["source"], tuple(t["targets"]), tuple(t["distractors"]),
                          tuple(int(v) for v in t["distractor_count"]), _range(t["object_yaw"], "task.object_yaw"),
                          _range(t["bottle_target_distance"], "task.bottle_target_distance")),
            objects=dict(raw["objects"]),
            control={section: dict(raw[section]) for section in ("sequencer", "skills", "ik", "verdict", "planning")},
            geometry=dict(raw["geometry"]),
            put_away=dict(raw["put_away"]),
            families=parse_families(raw["objects"], path, float(r["finger_open_width"])),
            source_path=path,
        )
        for name in (cfg.task.source, *cfg.task.targets, *cfg.task.distractors):
            if name not in cfg.objects:
                raise SceneConfigError(f"{path}: task names object '{name}' but 'objects' defines only "
                                       f"{sorted(cfg.objects)}; add its parameter block")
        for family_set in FamilySet:  # every set must be able to build every object the task names
            for name in (cfg.task.source, *cfg.task.targets, *cfg.task.distractors):
                families_in(cfg.families, name, family_set, path)
        if len(cfg.robot.home_qpos) != 9:
            raise SceneConfigError(f"{path}: robot.home_qpos needs 9 values (7 arm joints, 2 fingers)")
        return cfg

    def families_of(self, cls: str, family_set: FamilySet | str) -> tuple[ObjectFamily, ...]:
        """The shape families of object class ``cls`` in a family set."""
        return families_in(self.families, cls, FamilySet.parse(family_set), self.source_path)

    def family(self, cls: str, name: str) -> ObjectFamily:
        """The family ``name`` of object class ``cls``, whatever its split."""
        if cls not in self.families:
            raise SceneConfigError(f"unknown object class '{cls}'; choose one of {sorted(self.families)}")
        for family in self.families[cls]:
            if family.name == name:
                return family
        raise SceneConfigError(f"{self.source_path}: objects.{cls}.families has no family '{name}'; choose one of "
                               f"{[f.name for f in self.families[cls]]}")

    def check_target(self, target: str) -> str:
        if target not in self.task.targets:
            raise SceneConfigError(f"unknown target container '{target}'; choose one of {list(self.task.targets)}")
        return target
