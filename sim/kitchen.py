"""Assemble the pick-and-pour kitchen with `mujoco.MjSpec`: the Franka Kitchen from gymnasium-robotics, the task
objects, the liquid particles, the cameras and the lighting, all randomised from one seed.
"""

from __future__ import annotations

import importlib.util
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import mujoco
import numpy as np

from sim.config import SceneConfigError, TaskConfig
from sim.families import FamilySet, ObjectFamily, draw_family
from sim.asset_objects import build_asset_object, check_asset_family
from sim.mesh_objects import MESH_BUILDERS
from sim.objects import BUILDERS, ObjectGeometry, set_body_inertia
from sim.shapes import ShapeError

WRIST_CAMERA = "wrist_camera"
BOTTLE_MOCAP = "bottle_mocap"
BOTTLE_WELD = "bottle_mocap_weld"


class KitchenAssetsNotFound(RuntimeError):
    """gymnasium-robotics (which ships the Franka Kitchen MJCF) is not installed."""


@dataclass(frozen=True)
class Placement:
    """Where an object stands on the counter: base centre (world x, y in m) and yaw about world z (rad)."""

    kind: str
    x: float
    y: float
    yaw: float


@dataclass
class ObjectInstance:
    """One task object in the built scene. `instance_id` starts at 1 (0 is background in label maps)."""

    instance_id: int
    name: str
    kind: str
    geometry: ObjectGeometry
    placement: Placement
    role: str  # "source", "target", "tool" (the put-away's) or "distractor"

    @property
    def family(self) -> str:
        """The shape family it was built from (``objects.<class>.families.<family>`` in the task YAML)."""
        return self.geometry.family


@dataclass
class BuiltScene:
    spec: mujoco.MjSpec
    model: mujoco.MjModel
    objects: list[ObjectInstance]
    particle_bodies: list[str]
    target: str
    cameras: list[str] = field(default_factory=list)
    robot_spec: mujoco.MjSpec | None = None  # kitchen_spec(cfg): the scene without task objects (do not modify)
    family_set: FamilySet = FamilySet.TRAIN


def kitchen_model_path(cfg: TaskConfig) -> Path:
    """The kitchen MJCF inside the installed package, found without importing it (importing prints warnings)."""
    spec = importlib.util.find_spec(cfg.kitchen.package)
    if spec is None or spec.origin is None:
        raise KitchenAssetsNotFound(
            f"the Franka Kitchen assets come from the '{cfg.kitchen.package}' package, which is not installed; "
            "run: pip install -e '.[test]' (see README)")
    path = Path(spec.origin).parent / cfg.kitchen.model
    if not path.is_file():
        raise KitchenAssetsNotFound(f"{path} not found inside {cfg.kitchen.package}; install the version pinned in "
                                    "pyproject.toml")
    return path


def _footprint_world(geometry: ObjectGeometry, p: Placement) -> list[tuple[float, float, float]]:
    c, s = math.cos(p.yaw), math.sin(p.yaw)
    return [(p.x + c * dx - s * dy, p.y + s * dx + c * dy, r) for dx, dy, r in geometry.footprint.circles]


def _clear_of(circles: list[tuple[float, float, float]], other: list[tuple[float, float, float]], gap: float) -> bool:
    """Whether every circle of one footprint keeps `gap` (m) from every circle of the other."""
    return all(math.hypot(x - ox, y - oy) >= r + orad + gap for x, y, r in circles for ox, oy, orad in other)


def _fits(cfg: TaskConfig, circles: list[tuple[float, float, float]], placed: list[list[tuple[float, float, float]]],
          centre: tuple[float, float], must_reach: bool) -> bool:
    ws = cfg.workspace
    for x, y, r in circles:
        if not (ws.x_range[0] + r <= x <= ws.x_range[1] - r and ws.y_range[0] + r <= y <= ws.y_range[1] - r):
            return False
    if must_reach:
        bx, by = cfg.robot.base_position[:2]
        dist = math.hypot(centre[0] - bx, centre[1] - by)
        if not ws.reach_radius[0] <= dist <= ws.reach_radius[1]:
            return False
    return all(_clear_of(circles, other, ws.min_clearance) for other in placed)


def shifted_placement(cfg: TaskConfig, objects: list[ObjectInstance], name: str, distance: float,
                      rng: np.random.Generator, directions: int = 16) -> Placement | None:
    """The placement of object `name` moved `distance` m across the counter in a direction drawn from `rng`
    (the first of `directions` evenly spaced ones, in a random order, where it stands clear of every other object,
    inside the workspace and within the robot's reach); None when no direction fits."""
    obj = next(o for o in objects if o.name == name)
    others = [_footprint_world(o.geometry, o.placement) for o in objects if o.name != name]
    start = rng.uniform(0.0, 2 * math.pi)
    for k in rng.permutation(directions):
        angle = start + 2 * math.pi * int(k) / directions
        moved = Placement(obj.placement.kind, obj.placement.x + distance * math.cos(angle),
                          obj.placement.y + distance * math.sin(angle), obj.placement.yaw)
        if _fits(cfg, _footprint_world(obj.geometry, moved), others, (moved.x, moved.y), must_reach=True):
            return moved
    return None


def sample_layout(cfg: TaskConfig, rng: np.random.Generator, geometries: list[ObjectGeometry],
                  roles: list[str]) -> list[Placement | None]:
    """Non-overlapping placements inside the workspace; the source, the target and the tool also within reach.

    The target stands at a distance from the source inside `task.bottle_target_distance`; the tool (the
    put-away's, placed after both) keeps `workspace.tool_bottle_clearance` from the source, so that the hand can
    come down over its handle. Raises
    `SceneConfigError` when the source or the target cannot be fitted after `workspace.max_placement_tries`
    attempts; a distractor that does not fit is left out (None), since a crowded counter simply has fewer.
    """
    # The target's feasible positions depend on where the source stands: retry the pair from scratch.
    for _ in range(cfg.workspace.layout_restarts):
        layout = _try_layout(cfg, rng, geometries, roles)
        if layout is not None:
            return layout
    raise SceneConfigError(
        f"could not place the source and the target ({geometries[1].kind}) without overlap after "
        f"{cfg.workspace.layout_restarts} layouts of {cfg.workspace.max_placement_tries} tries; enlarge "
        "workspace.x_range / y_range or reach_radius, or lower the object sizes in the task YAML")


def _try_layout(cfg: TaskConfig, rng: np.random.Generator, geometries: list[ObjectGeometry],
                roles: list[str]) -> list[Placement | None] | None:
    ws, task = cfg.workspace, cfg.task
    placed: list[list[tuple[float, float, float]]] = []
    placements: list[Placement | None] = []
    for geometry, role in zip(geometries, roles):
        for _ in range(ws.max_placement_tries):
            yaw = float(rng.uniform(*task.object_yaw))
            if role == "target" and placements:
                src = placements[0]
                dist = float(rng.uniform(*task.bottle_target_distance))
                ang = float(rng.uniform(-math.pi, math.pi))
                x, y = src.x + dist * math.cos(ang), src.y + dist * math.sin(ang)
            else:
                x, y = float(rng.uniform(*ws.x_range)), float(rng.uniform(*ws.y_range))
            p = Placement(geometry.kind, x, y, yaw)
            circles = _footprint_world(geometry, p)
            if role == "tool" and not _clear_of(circles, placed[0], ws.tool_bottle_clearance):
                continue
            if _fits(cfg, circles, placed, (x, y), must_reach=role != "distractor"):
                placed.append(circles)
                placements.append(p)
                break
        else:
            if role == "distractor":
                placements.append(None)
                continue
            return None
    return placements


def _look_at_xyaxes(position: np.ndarray, target: np.ndarray) -> list[float]:
    """MuJoCo camera axes (x right, y up; the camera looks along -z) pointing from position at target."""
    forward = target - position
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    return [*right, *up]


def _particle_offsets(geometry: ObjectGeometry, radius: float, gap: float, count: int) -> np.ndarray:
    """Non-overlapping sphere centres (bottle frame) on a square grid inside the bottle's body, bottom up.

    Each layer's grid keeps every sphere inside the bottle's inner polygon over the sphere's own height span, so
    a bellied or shouldered body is filled as far as its narrowest point around that layer allows.
    """
    inner = geometry.inner
    pitch = 2 * radius + gap
    if not (radius > 0 and gap >= 0 and count >= 0):  # a non-positive pitch would never leave the loop
        raise SceneConfigError(f"liquid.particle_radius ({radius}) must be positive and liquid.spawn_gap ({gap}) "
                               f"and liquid.particle_count ({count}) >= 0; fix them in the scene YAML")
    offsets: list[tuple[float, float, float]] = []
    z = geometry.floor_height + radius + gap
    while len(offsets) < count:
        if z > geometry.rim_height * 0.7:  # keep the liquid below the shoulder
            raise SceneConfigError(f"{count} particles of radius {radius} m do not fit in the {geometry.family} "
                                   "bottle; lower liquid.particle_count or enlarge that bottle family's body")
        span = np.linspace(z - radius, z + radius, 5)
        max_r = float(inner.apothem(span).min()) - radius - gap
        n = int(max(max_r, 0.0) // pitch)
        offsets += [(i * pitch, j * pitch, z) for i in range(-n, n + 1) for j in range(-n, n + 1)
                    if math.hypot(i * pitch, j * pitch) <= max_r]
        z += pitch
    return np.asarray(offsets[:count])


def build_object(spec: mujoco.MjSpec, body: mujoco.MjsBody, family: ObjectFamily, cfg: TaskConfig,
                 rng: np.random.Generator) -> ObjectGeometry:
    """Add one object of ``family`` to ``body`` (a fresh free body of ``spec``), its parameters drawn from ``rng``."""
    params = {**family.params, "solref": cfg.liquid.solref}
    try:
        if family.shape == "primitive":
            geometry = BUILDERS[family.object_class](body, body.name, params, rng)
        elif family.shape == "asset":
            check_asset_family(params, f"{cfg.source_path}: objects.{family.object_class}.families.{family.name}",
                               cfg.robot.finger_open_width)
            geometry = build_asset_object(spec, body, body.name, params, rng)
        else:
            geometry = MESH_BUILDERS[family.shape](spec, body, body.name, params, rng)
    except ShapeError as err:
        raise SceneConfigError(f"{cfg.source_path}: objects.{family.object_class}.families.{family.name}: {err}; "
                               "adjust that family's ranges") from None
    # an imported object names its asset (records and reports break results down by it)
    geometry.family = str(params["asset"]) if family.shape == "asset" else family.name
    return geometry


_KITCHEN_SPECS: dict[tuple, mujoco.MjSpec] = {}


def kitchen_spec(cfg: TaskConfig) -> mujoco.MjSpec:
    """The kitchen and the robot without any task object, camera or lighting choice: the same for every seed.

    Parsed once per process and configuration, then shared (parsing the kitchen MJCF and deleting the kettle
    cost ~0.2 s per reset). Callers must not modify it: ``build_scene`` works on a copy, and the IK model builder
    (``control.ik_model.ik_model_builder``) caches its reduced model per spec object.
    """
    key = (cfg.kitchen, cfg.physics, cfg.robot.gravity_compensation)
    cached = _KITCHEN_SPECS.get(key)
    if cached is not None:
        return cached
    spec = mujoco.MjSpec.from_file(str(kitchen_model_path(cfg)))
    for name in cfg.kitchen.remove_bodies:
        body = spec.body(name)
        if body is None:
            raise SceneConfigError(f"kitchen.remove_bodies names '{name}', which the kitchen MJCF does not have")
        spec.delete(body)
    for key_frame in list(spec.keys):  # the stock keyframe refers to the removed kettle's joints
        spec.delete(key_frame)
    spec.option.solver = getattr(mujoco.mjtSolver, f"mjSOL_{cfg.physics.solver.upper()}")
    spec.option.iterations = cfg.physics.iterations
    spec.option.tolerance = cfg.physics.tolerance
    spec.option.ls_iterations = cfg.physics.ls_iterations
    spec.option.cone = getattr(mujoco.mjtCone, f"mjCONE_{cfg.physics.cone.upper()}")
    spec.option.impratio = cfg.physics.impratio
    if cfg.physics.sleep_tolerance is not None:
        spec.option.enableflags |= int(mujoco.mjtEnableBit.mjENBL_SLEEP)
        spec.option.sleep_tolerance = cfg.physics.sleep_tolerance
    spec.visual.quality.shadowsize = cfg.kitchen.shadowsize
    spec.visual.quality.offsamples = cfg.kitchen.offsamples
    spec.visual.global_.offwidth, spec.visual.global_.offheight = cfg.kitchen.offscreen_size
    # Liquid needs more contacts than the kitchen's stock njmax/nconmax; let MuJoCo size its arena itself.
    spec.njmax, spec.nconmax = -1, -1
    if cfg.robot.gravity_compensation:
        for body in spec.bodies:
            if body.name.startswith(cfg.robot.link_prefix):
                body.gravcomp = 1.0
    for name in cfg.robot.finger_actuators:
        actuator = spec.actuator(name)
        actuator.gainprm[0], actuator.biasprm[1] = cfg.robot.finger_grip_gain, -cfg.robot.finger_grip_gain
    _KITCHEN_SPECS[key] = spec
    return spec


def build_scene(cfg: TaskConfig, rng: np.random.Generator, target: str | None = None,
                distractor_count: int | None = None, family_set: FamilySet | str = FamilySet.TRAIN,
                families: Mapping[str, str] | None = None, tool: str | None = None) -> BuiltScene:
    """Build and compile one randomised task scene of objects from ``family_set``. All random choices come from
    `rng`. ``families`` pins classes to named families (``{"bottle": "flask"}``), whatever their split.
    ``tool``: a tool class that the scene must hold within reach (the put-away's), role "tool", named by its
    class; no distractor is of its class, so that "the knife" names one object."""
    family_set = FamilySet.parse(family_set)
    pinned = {cls: cfg.family(cls, name) for cls, name in (families or {}).items()}
    robot_spec = kitchen_spec(cfg)
    spec = robot_spec.copy()

    # Which objects this episode has.
    # an asset set's targets are the classes it has assets of (the tools alone come from the train families)
    targets = tuple(t for t in cfg.task.targets if not family_set.imported
                    or any(f.split is family_set for f in cfg.families.get(t, ())))
    tgt = cfg.check_target(target) if target is not None else str(rng.choice(targets))
    lo, hi = cfg.task.distractor_count
    n_distractors = int(rng.integers(lo, hi + 1)) if distractor_count is None else int(distractor_count)
    if n_distractors < 0:
        raise SceneConfigError(f"distractor_count must be >= 0, got {n_distractors}")
    choices = [k for k in cfg.task.distractors if k != tool]
    distractors = [str(k) for k in rng.choice(choices, size=n_distractors, replace=True)] if choices else []
    kinds = [cfg.task.source, tgt, *([tool] if tool is not None else []), *distractors]
    roles = ["source", "target", *(["tool"] if tool is not None else [])] + ["distractor"] * len(distractors)

    objects: list[ObjectInstance] = []
    geometries: list[ObjectGeometry] = []
    bodies: list[mujoco.MjsBody] = []
    for i, kind in enumerate(kinds):
        name = f"{kind}_{i}" if roles[i] == "distractor" else kind
        body = spec.worldbody.add_body()
        body.name = name
        body.add_freejoint().name = f"{name}/free"
        family = pinned.get(kind) or draw_family(cfg.families_of(kind, family_set), rng)
        geometries.append(build_object(spec, body, family, cfg, rng))
        bodies.append(body)
    placements = sample_layout(cfg, rng, geometries, roles)
    z0 = cfg.workspace.surface_height + 0.0005
    for body, geometry, placement, role in zip(bodies, geometries, placements, roles):
        if placement is None:
            spec.delete(body)
            continue
        body.pos = [placement.x, placement.y, z0]
        body.quat = [math.cos(placement.yaw / 2), 0.0, 0.0, math.sin(placement.yaw / 2)]
        objects.append(ObjectInstance(len(objects) + 1, body.name, geometry.kind, geometry, placement, role))

    # Liquid: free spheres spawned without overlap inside the bottle's body.
    lq = cfg.liquid
    bottle = objects[0]
    c, s = math.cos(bottle.placement.yaw), math.sin(bottle.placement.yaw)
    particle_bodies = []
    for k, (dx, dy, dz) in enumerate(_particle_offsets(bottle.geometry, lq.particle_radius, lq.spawn_gap,
                                                       lq.particle_count)):
        body = spec.worldbody.add_body()
        body.name = f"liquid/{k}"
        body.pos = [bottle.placement.x + c * dx - s * dy, bottle.placement.y + s * dx + c * dy, z0 + dz]
        body.add_freejoint()
        geom = body.add_geom()
        geom.type = mujoco.mjtGeom.mjGEOM_SPHERE
        geom.size = [lq.particle_radius, 0, 0]
        geom.rgba = list(lq.particle_rgba)
        geom.friction = list(lq.particle_friction)
        geom.condim, geom.priority = lq.particle_condim, 1
        geom.solref = list(lq.solref)
        geom.group = 2
        set_body_inertia(body, lq.particle_mass, (0, 0, 0), (1.26 * lq.particle_radius,) * 3)
        particle_bodies.append(body.name)

    # A mocap body and an (inactive) weld let tests and scripted checks move the bottle kinematically.
    mocap = spec.worldbody.add_body()
    mocap.name, mocap.mocap = BOTTLE_MOCAP, True
    mocap.pos, mocap.quat = bodies[0].pos, bodies[0].quat
    weld = spec.add_equality()
    weld.name, weld.type, weld.active = BOTTLE_WELD, mujoco.mjtEq.mjEQ_WELD, False
    weld.objtype, weld.name1, weld.name2 = mujoco.mjtObj.mjOBJ_BODY, BOTTLE_MOCAP, bottle.name
    # anchor (3), relative pose (pos 3, quat 4), torque scale: the bottle's frame coincides with the mocap's.
    weld.data = [0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1] + [0] * (len(weld.data) - 11)

    # Cameras: the fixed head camera, jittered, and optionally one on the hand.
    cam_cfg = cfg.camera
    pos = np.asarray(cam_cfg.position) + rng.uniform(-1, 1, 3) * cam_cfg.position_jitter
    look = np.asarray(cam_cfg.look_at) + rng.uniform(-1, 1, 3) * cam_cfg.look_at_jitter
    cam = spec.worldbody.add_camera()
    cam.name, cam.pos, cam.fovy = cam_cfg.name, list(pos), cam_cfg.fovy_deg
    cam.alt.type = mujoco.mjtOrientation.mjORIENTATION_XYAXES
    cam.alt.xyaxes = _look_at_xyaxes(pos, look)
    cameras = [cam_cfg.name]
    if cam_cfg.wrist_camera:
        wrist = spec.body(cfg.robot.hand_body).add_camera()
        wrist.name, wrist.pos = WRIST_CAMERA, list(cam_cfg.wrist_camera_position)
        wrist.fovy = cam_cfg.wrist_camera_fovy_deg
        wrist.alt.type = mujoco.mjtOrientation.mjORIENTATION_XYAXES
        wrist.alt.xyaxes = list(cam_cfg.wrist_camera_xyaxes)
        cameras.append(WRIST_CAMERA)

    # Lighting.
    for light in spec.lights:
        if light.type == mujoco.mjtLightType.mjLIGHT_DIRECTIONAL:
            d = float(rng.uniform(*cfg.lighting.directional_diffuse))
            light.diffuse = [d, d, d]
    amb = float(rng.uniform(*cfg.lighting.headlight_ambient))
    spec.visual.headlight.ambient = [amb, amb, amb]

    try:
        model = spec.compile()
    except ValueError as err:
        raise SceneConfigError(f"the task scene does not compile: {err}") from err
    return BuiltScene(spec, model, objects, particle_bodies, tgt, cameras, robot_spec, family_set)
