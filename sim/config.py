"""Typed view of the task configuration in `scenes/kitchen_pour.yaml`, read by `strict_config`.

The YAML is the single place where physical constants and randomisation ranges live; this module only says what
each of its simulator sections may hold (types and checks in the field annotations) and what must hold across
sections. Any problem is one `SceneConfigError` line naming the file, the key path and the fix, at load time.
The sections of the layers above (the controller's `sequencer:`, `skills:`, `ik:`, `planning:`, the pour's
`verdict:`, target estimation's `geometry:`, the put-away's `put_away:`) are handed over as written and read by
the same reader where their parameter classes live (`pour.scene` reads them all before anything runs).
"""

from __future__ import annotations

import difflib
import math

from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Iterable, Literal, Mapping

from scenes import DEFAULT_TASK_CONFIG
from sim.errors import SceneConfigError
from sim.families import FamilySet, ObjectFamily, families_in, parse_families
from strict_config import (Between, ConfigError, ConfigSource, NonNegative, Ordered, Positive, Range,
                           from_mapping)
from strict_config.errors import shown

Vec3 = tuple[float, float, float]
PositiveFloat = Annotated[float, Positive]
NonNegativeFloat = Annotated[float, NonNegative]
PositiveInt = Annotated[int, Positive]
Fraction = Annotated[float, Between(0.0, 1.0)]
FieldOfView = Annotated[float, Between(0.0, 180.0, low_open=True, high_open=True)]  # degrees, as MuJoCo's fovy

SOLVERS = ("Newton", "CG", "PGS")
CONES = ("pyramidal", "elliptic")


@dataclass(frozen=True)
class KitchenConfig:
    package: str
    model: str
    remove_bodies: tuple[str, ...]
    shadowsize: PositiveInt
    offsamples: Annotated[int, NonNegative]
    offscreen_size: tuple[PositiveInt, PositiveInt]


@dataclass(frozen=True)
class PhysicsConfig:
    """MuJoCo solver options (``mjOption``) that the scene sets on top of the kitchen MJCF's."""

    solver: Literal["Newton", "CG", "PGS"]
    iterations: PositiveInt
    tolerance: PositiveFloat
    ls_iterations: PositiveInt
    cone: Literal["pyramidal", "elliptic"]  # friction cone
    impratio: Annotated[float, Between(1.0)]  # frictional / normal constraint impedance ratio (> 1: stiffer friction)
    sleep_tolerance: PositiveFloat | None  # m/s; set: islands at rest below it sleep (MuJoCo's mjENBL_SLEEP)
    # s; set: the physics timestep of the episode phases in which no liquid moves (control.phases.PHASE_SIMULATION)
    quiet_timestep: PositiveFloat | None


@dataclass(frozen=True)
class RobotConfig:
    base_position: Vec3
    home_qpos: tuple[float, ...]
    gravity_compensation: bool
    tool_site: str
    finger_open_width: PositiveFloat
    arm_joints: tuple[str, ...]
    finger_joints: tuple[str, ...]
    arm_actuators: tuple[str, ...]
    finger_actuators: tuple[str, ...]
    hand_body: str
    finger_bodies: tuple[str, ...]
    base_body: str
    link_prefix: str
    velocity_limits: tuple[PositiveFloat, ...]  # rad/s
    pad_centre_depth: NonNegativeFloat  # m along the tool's z axis
    finger_pad_half_height: PositiveFloat  # m: the pads touch this far above and below their centre
    finger_grip_gain: PositiveFloat  # N/m: position gain of each finger actuator (the squeeze is gain x half the width)


@dataclass(frozen=True)
class WorkspaceConfig:
    surface_height: float
    x_range: Range
    y_range: Range
    reach_radius: Annotated[Range, NonNegative]
    min_clearance: NonNegativeFloat
    tool_bottle_clearance: NonNegativeFloat
    max_placement_tries: PositiveInt
    layout_restarts: PositiveInt


@dataclass(frozen=True)
class CameraConfig:
    name: str
    width: PositiveInt
    height: PositiveInt
    fovy_deg: FieldOfView
    position: Vec3
    look_at: Vec3
    position_jitter: NonNegativeFloat
    look_at_jitter: NonNegativeFloat
    wrist_camera: bool
    wrist_camera_position: Vec3  # m, in the hand body's frame
    wrist_camera_xyaxes: tuple[float, float, float, float, float, float]
    wrist_camera_fovy_deg: FieldOfView


@dataclass(frozen=True)
class LightingConfig:
    directional_diffuse: Annotated[Range, Between(0.0, 1.0)]
    headlight_ambient: Annotated[Range, Between(0.0, 1.0)]


@dataclass(frozen=True)
class LiquidConfig:
    particle_count: Annotated[int, NonNegative]
    particle_radius: PositiveFloat
    particle_mass: PositiveFloat
    particle_condim: Literal[1, 3, 4, 6]
    particle_friction: tuple[NonNegativeFloat, NonNegativeFloat, NonNegativeFloat]
    particle_rgba: tuple[Fraction, Fraction, Fraction, Fraction]
    spawn_gap: NonNegativeFloat
    solref: tuple[PositiveFloat, PositiveFloat]  # MuJoCo's (time constant s, damping ratio)
    settle_time: NonNegativeFloat
    ride_while_still: bool  # held upright and still, the liquid moves rigidly with the bottle (sim.liquid_ride)
    rest_after_pour: bool  # after the pour, the liquid at rest moves rigidly with its vessel (KitchenSim.rest_liquid)
    # rad; the ride carries on into the tilt until the bottle is this far from upright
    ride_into_tilt: Annotated[float, Between(0.0, math.pi / 2, high_open=True)]


@dataclass(frozen=True)
class MetricsConfig:
    bottle_upright_max_tilt: Annotated[float, Between(0.0, math.pi, low_open=True)]  # rad
    unstable_velocity: PositiveFloat
    # m/s; a particle outside every vessel and faster than this, touching nothing, is in flight
    in_flight_speed: PositiveFloat


@dataclass(frozen=True)
class TaskSpec:
    source: str
    targets: tuple[str, ...]
    distractors: tuple[str, ...]
    distractor_count: Annotated[tuple[int, int], NonNegative, Ordered]  # inclusive
    object_yaw: Range
    bottle_target_distance: Annotated[Range, Positive]


def _check_quiet_timestep(value: float | None, control_dt: Any) -> None:
    """None, or a timestep (s) that divides the control period (`skills.control_dt`) into whole steps."""
    if value is None or not isinstance(control_dt, (int, float)) or isinstance(control_dt, bool) or control_dt <= 0:
        return  # skills.control_dt itself is checked where the skills are read
    steps = control_dt / value
    if steps < 1 or abs(steps - round(steps)) >= 1e-9:
        raise ConfigError("physics.quiet_timestep", f"is {value} s, which does not divide skills.control_dt "
                          f"({control_dt} s) into whole steps", "choose a divisor of it, or null to keep the model's")


# the top-level sections of a scene file: those read here (and their types), and those handed over as written
SIM_SECTION_TYPES: dict[str, type] = {
    "kitchen": KitchenConfig, "physics": PhysicsConfig, "robot": RobotConfig, "workspace": WorkspaceConfig,
    "camera": CameraConfig, "lighting": LightingConfig, "liquid": LiquidConfig, "metrics": MetricsConfig,
    "task": TaskSpec}
SIM_SECTIONS = tuple(SIM_SECTION_TYPES)
CONTROL_SECTIONS = ("sequencer", "skills", "ik", "verdict", "planning")
SECTIONS = (*SIM_SECTIONS, "objects", *CONTROL_SECTIONS, "geometry", "put_away")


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
    # the controller's tuning and the pour's verdict (the sequencer:, skills:, ik:, verdict: and planning:
    # sections), as written; read by pour.scene
    control: dict[str, dict[str, Any]] = field(default_factory=dict)
    geometry: dict[str, Any] = field(default_factory=dict)  # target estimation's tuning, as written; read by pour.scene
    put_away: dict[str, Any] = field(default_factory=dict)  # the put-away task's section, as written; read by pour
    families: dict[str, tuple[ObjectFamily, ...]] = field(default_factory=dict)  # class -> its shape families
    source_path: Path | None = None
    source: ConfigSource | None = None  # the file and the --set overrides this was read from

    @staticmethod
    def load(path: Path | str | None = None, overrides: Iterable[str] = ()) -> "TaskConfig":
        """Read and validate a task YAML (default: `scenes/kitchen_pour.yaml`) with `key.path=value` overrides
        on top; raises `SceneConfigError` (one line: file, key path, fix)."""
        path = Path(path) if path is not None else DEFAULT_TASK_CONFIG
        try:
            source = ConfigSource.read(path, overrides)
        except ConfigError as err:
            raise SceneConfigError(str(err.in_file(path))) from None
        return TaskConfig.from_source(source)

    @staticmethod
    def from_source(source: ConfigSource) -> "TaskConfig":
        """Validate an already read file (its effective mapping); raises `ConfigError` or `SceneConfigError`."""
        try:
            return TaskConfig._from_dict(source.raw, source)
        except ConfigError as err:
            raise SceneConfigError(str(source.locate(err))) from None

    def locate(self, err: ConfigError) -> SceneConfigError:
        """A reader's error about this configuration as the one line a user sees: the file (and the `--set`
        that wrote the key, when one did)."""
        if self.source is not None:
            return SceneConfigError(str(self.source.locate(err)))
        return SceneConfigError(str(err.in_file(self.source_path)) if self.source_path else str(err))

    @staticmethod
    def _from_dict(raw: Mapping[str, Any], source: ConfigSource) -> "TaskConfig":
        path = source.path
        for key in raw:
            if key not in SECTIONS:
                close = difflib.get_close_matches(str(key), SECTIONS, n=1)
                raise ConfigError(str(key), "is not a known section",
                                  f"did you mean '{close[0]}'?" if close else f"the sections are {', '.join(SECTIONS)}")
        for key in SECTIONS:
            if key not in raw:
                raise ConfigError(key, "is missing", "add the section (the shipped scenes/kitchen_pour.yaml has it)")
            if not isinstance(raw[key], Mapping):
                raise ConfigError(key, f"is {shown(raw[key])}, not a mapping of its keys",
                                  "write its keys indented below it")
        sections = {name: from_mapping(kind, raw[name], name) for name, kind in SIM_SECTION_TYPES.items()}
        robot = sections["robot"]
        if len(robot.home_qpos) != 9:
            raise ConfigError("robot.home_qpos", f"has {len(robot.home_qpos)} values",
                              "write 9 (7 arm joints, 2 fingers)")
        if len(robot.velocity_limits) != len(robot.arm_joints):
            raise ConfigError("robot.velocity_limits", f"has {len(robot.velocity_limits)} values",
                              f"write one per arm joint ({len(robot.arm_joints)})")
        _check_quiet_timestep(sections["physics"].quiet_timestep, raw["skills"].get("control_dt"))
        cfg = TaskConfig(
            **sections,
            objects=dict(raw["objects"]),
            control={section: dict(raw[section]) for section in CONTROL_SECTIONS},
            geometry=dict(raw["geometry"]),
            put_away=dict(raw["put_away"]),
            families=parse_families(raw["objects"], path, robot.finger_open_width),
            source_path=path,
            source=source,
        )
        task = cfg.task
        for key, names in (("task.source", (task.source,)), ("task.targets", task.targets),
                           ("task.distractors", task.distractors)):
            for name in names:
                if name not in cfg.objects:
                    raise ConfigError(key, f"names object '{name}', but 'objects' defines only {sorted(cfg.objects)}",
                                      "add its parameter block or choose one of those")
        if not task.targets:
            raise ConfigError("task.targets", "is empty", "name at least one container, e.g. [bowl]")
        for family_set in FamilySet:  # every set must be able to build every object the task names
            for name in (task.source, *task.targets, *task.distractors):
                families_in(cfg.families, name, family_set, path)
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
            raise SceneConfigError(f"unknown target container '{target}' ({self.source_path}: task.targets); "
                                   f"choose one of {list(self.task.targets)}")
        return target
