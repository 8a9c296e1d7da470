"""One seeded put-away episode: reset a kitchen that holds the tool and the container, look, compute the handle
grasp and the container's opening from the perceived masks and depth, run the controller, judge the result.

    from pour.put_away.episode import run_put_away_episode
    record = run_put_away_episode(seed=0, perception="oracle")

Perception, depth projection, the IK model and the skills are the pour's; what differs is the tool's grasp
(`perception.handle_grasp`), the controller (`control.put_away`) and the verdict (`pour.put_away.verdict`).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from typing import Any, Sequence

import mujoco
import numpy as np

from control.ik import DifferentialIK
from control.ik_model import ik_model_builder
from control.observer import EpisodeObserver, ObserverGroup
from control.outcome import FailureReason
from control.put_away import PutAway, PutAwayMotionParams, PutAwayPhase, PutAwayTargets
from control.servo import actuator_velocity_limits
from perception.geometry import (
    GeometryError,
    GeometryParams,
    Obstacle,
    PerceivedObject,
    backproject,
    compute_container_targets,
    obstacle_from_points,
    surface_around,
)
from perception.handle_grasp import HandleGrasp, HandleGraspParams, NoHandleGrasp, handle_grasp
from pour.episode import make_perception, perceive
from pour.put_away.config import PutAwayConfig
from pour.scene import franka_spec, load_control_params, load_geometry_params
from pour.perception import OraclePerception, Perception
from pour.put_away.verdict import (
    ContainerPose,
    InnerVolume,
    PutAwayVerdict,
    ToolState,
    VerdictParams,
    judge_put_away,
)
from scenes.iit_aff import AFFORDANCE_ID, OBJECT_ID
from sim import Frame, KitchenSim
from sim.families import FamilySet

# The affordance of each tool's working part (the scene YAML's `objects.<tool>.affordances`).
WORKING_AFFORDANCE = {"knife": "cut", "spatula": "support", "hammer": "pound"}
PUT_AWAY_SEED_STREAM = 0x9A7  # the task's own draws (which tool, which container) come from (seed, this)


@dataclass(frozen=True)
class PutAwayRecord:
    """One put-away episode: the scene (seed, tool, container, families), what perception gave, the
    controller's run and the verdict. `success` is the verdict's; `failure_reason` the controller's when it
    failed first, else the verdict's."""

    seed: int
    tool: str
    target: str
    perception: str
    objects: str
    success: bool
    failure_reason: str | None
    failure_detail: str
    placement: str = "outside"
    phase_times: dict[str, float] = field(default_factory=dict)
    tracking: dict[str, float] = field(default_factory=dict)
    families: dict[str, str] = field(default_factory=dict)
    detections: tuple[dict[str, Any], ...] = ()
    targets: dict[str, Any] = field(default_factory=dict)
    container_shift_m: float = 0.0
    tool_com_m: tuple[float, ...] = ()
    wall_time: float = 0.0
    task: str = "put_away"

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["detections"] = [dict(d) for d in self.detections]
        return out


def _record_targets(g: HandleGrasp, pour_centre: np.ndarray, radius: float) -> dict[str, Any]:
    r = lambda v: [round(float(x), 4) for x in np.atleast_1d(v)]  # noqa: E731
    return {"handle_centre_m": r(g.centre), "handle_axis": r(g.axis), "handle_width_m": round(float(g.width), 4),
            "tool_reach_m": round(float(g.reach), 4), "opening_centre_m": r(pour_centre),
            "opening_radius_m": round(float(radius), 4)}


def put_away_targets(objects: Sequence[PerceivedObject], frame: Frame, tool_class: int, container_class: int,
                     geometry: GeometryParams, handle: HandleGraspParams
                     ) -> tuple[HandleGrasp, PutAwayTargets, tuple[Obstacle, ...]]:
    """The handle grasp, the controller's targets and the obstacles (the tool's first, then every other perceived
    object's) from one look; raises NoHandleGrasp (the tool) or NoPourTarget (the container), both GeometryErrors."""
    def cloud(mask: np.ndarray) -> np.ndarray:
        return backproject(mask, frame.depth, frame.intrinsics, frame.world_from_camera)

    tools = sorted((o for o in objects if o.class_id == tool_class), key=lambda o: -o.score)
    if not tools:
        raise NoHandleGrasp(f"no object of class {tool_class} among the perceived objects")
    tool = tools[0]
    work = AFFORDANCE_ID[WORKING_AFFORDANCE[_class_name(tool_class)]]
    grasp = handle_grasp(cloud(tool.region(AFFORDANCE_ID["grasp"])), cloud(tool.region(work)), handle)
    occupied = np.logical_or.reduce([o.mask for o in objects])
    surface = surface_around(tool.mask, occupied, cloud, geometry.surface_ring_px, geometry.surface_max_spread)
    if surface is None:
        surface = float(np.percentile(cloud(tool.mask)[:, 2], geometry.extreme_percentile))
    pour, container_obstacles = compute_container_targets(objects, frame.depth, frame.intrinsics,
                                                           frame.world_from_camera, container_class, surface,
                                                           geometry)
    container = max((o for o in objects if o.class_id == container_class), key=lambda o: o.score)
    tool_obstacle = obstacle_from_points(cloud(tool.mask), tool_class, surface, geometry, geometry.obstacle_surface_margin)
    if tool_obstacle is None:
        raise NoHandleGrasp("the tool's points give no footprint")
    obstacles = [tool_obstacle, *container_obstacles]  # the tool first: control.put_away.TOOL_OBSTACLE
    claimed = tool.mask | container.mask
    for o in sorted((o for o in objects if o is not tool and o is not container), key=lambda o: -o.score):
        obs = obstacle_from_points(cloud(o.mask & ~claimed), o.class_id, surface, geometry,
                                   geometry.obstacle_surface_margin)
        claimed = claimed | o.mask
        if obs is not None:
            obstacles.append(obs)
    # the carried tool passes over the obstacles between the tool and the container: all of them, to be safe
    top = max([float(o.top_z) for o in obstacles[1:]] + [pour.rim_z])
    handles = tuple((float(o.centre_xy[0]), float(o.centre_xy[1]), float(o.radius)) for o in container_obstacles[1:])
    targets = PutAwayTargets(grasp_centre=grasp.centre, axis=grasp.axis, closing=grasp.closing, width=grasp.width,
                             tool_bottom_z=surface, reach=grasp.reach, tail=grasp.tail,
                             opening_centre=np.asarray(pour.centre), opening_radius=float(pour.radius),
                             obstacles_top_z=top, keep_clear=handles)
    return grasp, targets, tuple(obstacles)


def _class_name(class_id: int) -> str:
    return next(name for name, i in OBJECT_ID.items() if i == class_id)


def _container_pose(sim: KitchenSim, name: str) -> ContainerPose:
    body = sim.model.body(name).id
    return ContainerPose(sim.data.xpos[body].copy(), sim.data.xmat[body].reshape(3, 3).copy())


def _tool_state(sim: KitchenSim, name: str) -> ToolState:
    m, d = sim.model, sim.data
    body = m.body(name).id
    work = AFFORDANCE_ID[WORKING_AFFORDANCE[sim.object(name).kind]]
    geoms = [g for g, aff in sim.object(name).geometry.geom_affordance.items() if aff == work]
    centres = [d.geom_xpos[m.geom(g).id] for g in geoms]
    working = np.mean(centres, axis=0) if centres else d.xipos[body].copy()
    vel = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, body, vel, 0)
    return ToolState(d.xipos[body].copy(), np.asarray(working), float(np.linalg.norm(vel[3:])))


def run_put_away_episode(seed: int, perception: str = "oracle", objects: FamilySet | str = FamilySet.TRAIN,
                         detector: Perception | None = None, sim: KitchenSim | None = None,
                         weights=None, precision: str = "auto", observer: EpisodeObserver | None = None,
                         verbose: bool = False, tool: str | None = None, target: str | None = None,
                         release_after: str = "place") -> PutAwayRecord:
    """Run one put-away episode and return its record; task failures become a failure reason, never an
    exception. `tool` / `target` pin the tool's and the container's classes (else drawn from the seed);
    `release_after` is the controller's (`control.put_away.PutAway`)."""
    wall0 = time.perf_counter()
    perceiver = OraclePerception() if perception == "oracle" else \
        detector or make_perception(perception, weights, precision)
    sim = sim or KitchenSim(family_set=objects)
    config = PutAwayConfig.from_task_config(sim.config)
    rng = np.random.default_rng([seed, PUT_AWAY_SEED_STREAM])
    tool_kind = tool or str(rng.choice(config.tools))
    container_kind = target or str(rng.choice(config.containers))
    lo, hi = config.distractor_count
    sim.reset(seed, target=container_kind, distractor_count=int(rng.integers(lo, hi + 1)), tool=tool_kind)
    container_name = next(o.name for o in sim.scene.objects if o.role == "target")
    tool_name = next(o.name for o in sim.scene.objects if o.role == "tool")
    tool_body = sim.model.body(tool_name).id
    sim.model.geom_condim[sim.model.geom_bodyid == tool_body] = config.tool_condim
    if config.elliptic_cone:
        sim.model.opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    sim.model.opt.impratio = config.impratio
    start_pose = _container_pose(sim, container_name)
    families = {o.name: o.family for o in sim.scene.objects}

    def record(ok: bool, reason: FailureReason | None, detail: str, **kw: Any) -> PutAwayRecord:
        rec = PutAwayRecord(seed=seed, tool=tool_kind, target=container_kind, perception=perception,
                            objects=sim.family_set.value, success=ok,
                            failure_reason=None if reason is None else FailureReason(reason).value,
                            failure_detail=detail, families=families, wall_time=time.perf_counter() - wall0, **kw)
        if verbose:
            print(f"put-away seed {seed} {tool_kind} -> {container_kind}: "
                  f"{'success' if rec.success else rec.failure_reason} {rec.placement} {rec.failure_detail}")
        return rec

    frame = sim.render(rgb=perceiver.needs_rgb, depth=True, labels=perceiver.needs_labels)
    seen = perceive(perceiver, frame, (OBJECT_ID[tool_kind], OBJECT_ID[container_kind]))
    detections = tuple(d.to_dict() for d in seen.detections)
    geometry = load_geometry_params(sim.config)
    try:
        grasp, targets, obstacles = put_away_targets(seen.objects, frame, OBJECT_ID[tool_kind],
                                                     OBJECT_ID[container_kind], geometry, config.handle)
    except NoHandleGrasp as err:
        return record(False, FailureReason.NO_TOOL_TARGET, str(err), detections=detections)
    except GeometryError as err:
        return record(False, FailureReason.NO_PLACE_TARGET, str(err), detections=detections)
    summary = _record_targets(grasp, targets.opening_centre, targets.opening_radius)

    franka = franka_spec(sim.config)
    control = load_control_params(sim.config)
    ik_model = ik_model_builder(sim.scene.robot_spec, franka).build(obstacles)
    ik = DifferentialIK(ik_model, control.ik, franka, q0=sim.arm_qpos(),
                        velocity_limits=actuator_velocity_limits(sim.model, franka, control.ik.actuator_speed_headroom))
    base = np.asarray(sim.config.robot.base_position, dtype=float)
    quiet = sim.config.physics.quiet_timestep

    def before_phase(phase: PutAwayPhase) -> None:
        # the liquid stays in the bottle on the counter, riding with it; the quiet timestep where no finger
        # contact forms
        sim.ride_liquid()
        sim.set_timestep(None if phase.forms_contacts else quiet)

    controller = PutAway(sim, ik, targets, base, config.motion, control.skills, franka,
                         observer=ObserverGroup(*([observer] if observer is not None else [])),
                         before_phase=before_phase, time_limit=config.episode_time_limit,
                         release_after=release_after)
    result = controller.run()
    if result.ok:
        # let the released tool come to rest (or the time run out)
        dt = control.skills.control_dt
        steps = max(1, int(round(dt / sim.model.opt.timestep)))
        waited = 0.0
        while waited < config.rest_wait and _tool_state(sim, tool_name).speed > config.verdict.rest_speed:
            sim.step(steps)
            waited += dt
    sim.release_liquid()
    sim.set_timestep(None)
    tool_state = _tool_state(sim, tool_name)
    volume_geom = sim.object(container_name).geometry
    volume = InnerVolume(volume_geom.floor_height, volume_geom.rim_height, volume_geom.inner_floor_radius,
                         volume_geom.inner_rim_radius)
    verdict: PutAwayVerdict = judge_put_away(tool_state, volume, start_pose, _container_pose(sim, container_name),
                                             config.verdict)
    common = dict(placement=verdict.placement, phase_times=result.phase_times, tracking=result.tracking,
                  detections=detections, targets=summary, container_shift_m=round(verdict.container_shift_m, 4),
                  tool_com_m=tuple(round(float(v), 4) for v in tool_state.com))
    if not result.ok:
        return record(False, result.reason, f"{result.phase}: {result.detail}", **common)
    return record(verdict.success, verdict.failure_reason, verdict.detail, **common)
