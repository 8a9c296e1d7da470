"""One seeded put-away episode: reset a kitchen that holds the tool and the container, look, compute the handle
grasp and the container's opening from the perceived masks and depth, run the controller, judge the result.

    from pour.put_away.episode import run_put_away_episode
    record = run_put_away_episode(seed=0, perception="oracle")

Perception, depth projection, the IK model and the skills are the pour's; what differs is the tool's grasp
(`perception.handle_grasp`), the controller (`control.put_away`) and the verdict (`pour.put_away.verdict`).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Sequence

import mujoco
import numpy as np

from control.ik import DifferentialIK
from control.ik_model import ik_model_builder, move_obstacle
from control.observer import EpisodeObserver, ObserverGroup
from control.outcome import FailureReason
from control.planning import PlannedMotion
from control.put_away import PutAway, PutAwayMotionParams, PutAwayPhase, PutAwayTargets
from control.servo import actuator_velocity_limits
from perception.geometry import (
    GeometryError,
    GeometryParams,
    Obstacle,
    PerceivedObject,
    backproject,
    best_container,
    compute_container_targets,
    obstacle_from_points,
    obstacles_by_part,
    part_clouds,
    region_change,
    surface_around,
)
from perception.handle_grasp import HandleGrasp, HandleGraspParams, NoHandleGrasp, handle_grasp
from pour.disturbance import Disturbance, DisturbanceKind, DisturbanceMoment, DisturbanceRun
from pour.episode import make_perception, perceive, warm_sim
from pour.put_away.config import PutAwayConfig
from pour.scene import franka_spec, free_space_planner, load_control_params, load_geometry_params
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
    looks: int = 1  # scene-camera looks (the first, and the closed loop's before the transport)
    look_notes: tuple[str, ...] = ()  # what each look after the first saw
    disturbance: dict[str, Any] | None = None  # pour.disturbance.AppliedDisturbance.to_dict(), when one was asked
    task: str = "put_away"
    planned_motions: tuple[PlannedMotion, ...] = ()  # the free-space motions that ran planned (control.planning)

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["detections"] = [dict(d) for d in self.detections]
        out.pop("planned_motions")
        if self.planned_motions:  # absent when none ran planned (the planner off), as in the pour's records
            out["planned_motions"] = [m.to_dict() for m in self.planned_motions]
        return out


def _record_targets(g: HandleGrasp, pour_centre: np.ndarray, radius: float) -> dict[str, Any]:
    r = lambda v: [round(float(x), 4) for x in np.atleast_1d(v)]  # noqa: E731
    return {"handle_centre_m": r(g.centre), "handle_axis": r(g.axis), "handle_width_m": round(float(g.width), 4),
            "tool_reach_m": round(float(g.reach), 4), "opening_centre_m": r(pour_centre),
            "opening_radius_m": round(float(radius), 4)}


def put_away_targets(objects: Sequence[PerceivedObject], frame: Frame, tool_class: int, container_class: int,
                     geometry: GeometryParams, handle: HandleGraspParams
                     ) -> tuple[HandleGrasp, PutAwayTargets, tuple[Obstacle, ...], np.ndarray]:
    """The handle grasp, the controller's targets, the obstacles (the tool's first, then every other perceived
    object's) and the handle's points (N, 3) from one look; raises NoHandleGrasp (the tool) or NoPourTarget (the
    container), both GeometryErrors."""
    def cloud(mask: np.ndarray) -> np.ndarray:
        return backproject(mask, frame.depth, frame.intrinsics, frame.world_from_camera)

    tools = sorted((o for o in objects if o.class_id == tool_class), key=lambda o: -o.score)
    if not tools:
        raise NoHandleGrasp(f"no object of class {tool_class} among the perceived objects")
    tool = tools[0]
    work = AFFORDANCE_ID[WORKING_AFFORDANCE[_class_name(tool_class)]]
    handle_points = cloud(tool.region(AFFORDANCE_ID["grasp"]))
    grasp = handle_grasp(handle_points, cloud(tool.region(work)), handle)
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
        obstacles.extend(obstacles_by_part(part_clouds(o, o.mask & ~claimed, cloud), o.class_id, surface, geometry,
                                           geometry.obstacle_surface_margin))
        claimed = claimed | o.mask
    passing = tuple((float(o.centre_xy[0]), float(o.centre_xy[1]), float(o.radius), float(o.top_z))
                    for o in obstacles[1:])
    handles = tuple((float(o.centre_xy[0]), float(o.centre_xy[1]), float(o.radius)) for o in container_obstacles[1:])
    targets = PutAwayTargets(grasp_centre=grasp.centre, axis=grasp.axis, closing=grasp.closing, width=grasp.width,
                             tool_bottom_z=surface, reach=grasp.reach, tail=grasp.tail,
                             opening_centre=np.asarray(pour.centre), opening_radius=float(pour.radius),
                             passing=passing, keep_clear=handles,
                             working_along=float(np.dot(grasp.working_centre[:2] - grasp.centre[:2], grasp.axis)))
    return grasp, targets, tuple(obstacles), handle_points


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


def set_grip_force(sim: KitchenSim, force: float, width: float) -> None:
    """Set each finger actuator's position gain so that, closed (target 0) on a handle `width` m wide, it squeezes
    with `force` N: a position actuator squeezes with gain x its finger's travel (half the width), so the pour's
    gain holds a 1-2 cm handle with a fifth of a bottle's force."""
    gain = force / max(0.5 * width, 1e-3)
    for name in sim.config.robot.finger_actuators:
        act = sim.model.actuator(name)
        act.gainprm[0], act.biasprm[1] = gain, -gain


def run_put_away_episode(seed: int, perception: str = "oracle", objects: FamilySet | str = FamilySet.TRAIN,
                         detector: Perception | None = None, sim: KitchenSim | None = None,
                         weights=None, precision: str = "auto", observer: EpisodeObserver | None = None,
                         verbose: bool = False, tool: str | None = None, target: str | None = None,
                         release_after: str = "place", closed_loop: bool = True,
                         disturbance: Disturbance = Disturbance(), record_path: Path | str | None = None,
                         config: Path | str | None = None, config_overrides: Sequence[str] = ()) -> PutAwayRecord:
    """Run one put-away episode and return its record; task failures become a failure reason, never an
    exception. `tool` / `target` pin the tool's and the container's classes (else drawn from the seed);
    `release_after` is the controller's (`control.put_away.PutAway`). `closed_loop`: look at the container
    again once the tool is lifted and re-plan the place when it moved; `disturbance` (`pour.disturbance`: the
    container's shift, depth noise, a camera offset) acts at its moment; `record_path`: a Rerun recording;
    `config` / `config_overrides`: the scene file (None: the shipped one) and its `key.path=value` overrides
    (ignored when a simulator is given)."""
    if disturbance.kind is DisturbanceKind.BOTTLE_SHIFT:
        raise ValueError("a put-away picks up a tool, not the bottle: bottle_shift does not apply to it")
    wall0 = time.perf_counter()
    perceiver = OraclePerception() if perception == "oracle" else \
        detector or make_perception(perception, weights, precision)
    sim = sim or warm_sim(objects, config, config_overrides)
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
    sim.model.opt.noslip_iterations = config.noslip_iterations
    disturbing = DisturbanceRun(disturbance, seed)
    start_pose = _container_pose(sim, container_name)
    families = {o.name: o.family for o in sim.scene.objects}

    looks: list[str] = []
    recorder = None
    if record_path is not None:
        from pour import recording  # rerun loads only for a recorded episode
        from pour.put_away import recording as put_away_recording

        recorder = recording.start_episode_recording(record_path, seed, perception, sim)

    def look(required: tuple[int, ...], depth_seen: Frame | None = None):
        """A scene-camera look: the frame as perceived (a disturbance's noise or offset) and what it shows.
        `depth_seen`: the camera's depth at this instant, already taken: only the other images are rendered."""
        rgb, labels = perceiver.needs_rgb or recorder is not None, perceiver.needs_labels or recorder is not None
        if depth_seen is None:
            now = disturbing.perceived(sim.render(rgb=rgb, depth=True, labels=labels))
        else:
            images = sim.render(rgb=rgb, depth=False, labels=labels)
            now = replace(depth_seen, rgb=images.rgb, labels=images.labels)
        result = perceive(perceiver, now, required)
        if recorder is not None:
            recorder.set_time(float(sim.data.time))
            recording.log_perception(recorder, now, result.objects, result)
        return now, result

    def record(ok: bool, reason: FailureReason | None, detail: str, **kw: Any) -> PutAwayRecord:
        rec = PutAwayRecord(seed=seed, tool=tool_kind, target=container_kind, perception=perception,
                            objects=sim.family_set.value, success=ok,
                            failure_reason=None if reason is None else FailureReason(reason).value,
                            failure_detail=detail, families=families, wall_time=time.perf_counter() - wall0,
                            looks=1 + len(looks), look_notes=tuple(looks),
                            disturbance=disturbing.applied.to_dict() if disturbance.active else None, **kw)
        if verbose:
            print(f"put-away seed {seed} {tool_kind} -> {container_kind}: "
                  f"{'success' if rec.success else rec.failure_reason} {rec.placement} {rec.failure_detail}")
        if recorder is not None:
            recorder.set_time(float(sim.data.time))
            recorder.log_outcome(rec.to_dict())
            recorder.close()
        return rec

    frame, seen = look((OBJECT_ID[tool_kind], OBJECT_ID[container_kind]))

    def disturb() -> None:
        nonlocal start_pose
        if recorder is not None:  # applied with its settling recorded
            recording.record_disturbance(recorder, disturbing, sim)
        else:
            disturbing.disturb_scene(sim)
        # the verdict's "moved" is the robot's doing: measured from where the disturbance left the container
        start_pose = _container_pose(sim, container_name)

    if disturbing.due(DisturbanceMoment.FIRST_LOOK):
        disturb()
    detections = tuple(d.to_dict() for d in seen.detections)
    geometry = load_geometry_params(sim.config)
    try:
        grasp, targets, obstacles, handle_points = put_away_targets(seen.objects, frame, OBJECT_ID[tool_kind],
                                                     OBJECT_ID[container_kind], geometry, config.handle)
    except NoHandleGrasp as err:
        return record(False, FailureReason.NO_TOOL_TARGET, str(err), detections=detections)
    except GeometryError as err:
        return record(False, FailureReason.NO_PLACE_TARGET, str(err), detections=detections)
    targets = replace(targets, dips=tool_kind in config.dipping_tools)
    summary = _record_targets(grasp, targets.opening_centre, targets.opening_radius)
    if recorder is not None:
        put_away_recording.log_handle(recorder, handle_points, grasp, tool_name)
        recording.log_obstacles(recorder, obstacles, recorder.last_look)

    franka = franka_spec(sim.config)
    control = load_control_params(sim.config)
    ik_model = ik_model_builder(sim.scene.robot_spec, franka).build(obstacles)
    ik = DifferentialIK(ik_model, control.ik, franka, q0=sim.arm_qpos(),
                        velocity_limits=actuator_velocity_limits(sim.model, franka, control.ik.actuator_speed_headroom))
    base = np.asarray(sim.config.robot.base_position, dtype=float)
    quiet = sim.config.physics.quiet_timestep

    def before_phase(phase: PutAwayPhase) -> None:
        # the disturbance when it is due (a shift as the arm sets off, or as the tool is lifted); the liquid
        # stays in the bottle on the counter, riding with it; the quiet timestep where no finger contact forms
        if disturbing.due(phase.value):
            disturb()
        if phase is PutAwayPhase.LIFT and config.grip_force > 0:  # the squeeze from the fingers' travel now
            set_grip_force(sim, config.grip_force, sim.gripper_width())
        if recorder is not None and (phase is PutAwayPhase.APPROACH or (phase is PutAwayPhase.TRANSPORT and
                                                                      replanned)):
            recorder.set_time(float(sim.data.time))
            put_away_recording.log_plan(recorder, controller.plan_made, controller.targets, container_name)
        sim.ride_liquid()
        sim.set_timestep(None if phase.forms_contacts else quiet)

    def look_again() -> PutAwayTargets | None:
        """The second look, with the tool lifted: the container's opening again; new targets when it moved
        more than `relook_min_shift` (a nearer estimate of an unmoved container is not worth a re-plan)."""
        nonlocal replanned
        # the container's pixels of the first look measuring the same depth: it has not moved, and its place
        # stands without perceiving again (the pour's look before the pour asks the same first; learned, a
        # confident "pan" fit 10-22 cm from an unmoved one re-planned the release beside it)
        depth_now = disturbing.perceived(sim.render(rgb=False, depth=True, labels=False))
        change = region_change(best_container(seen.objects, OBJECT_ID[container_kind]).mask, frame.depth,
                               depth_now.depth, geometry.container_unchanged)
        if change.unchanged(geometry.container_unchanged):
            looks.append(f"{depth_now.time:.2f} s before the transport: the {container_kind} is where it was "
                         f"({change.describe()})")
            return None
        # confident detections only, as the pour's look before the pour: with the tool held over the counter the
        # container may be hidden, and the best unsure one is then another object (learned, a "pan" 48 cm away
        # re-planned the place onto the counter)
        now, fresh = look((), depth_seen=depth_now)
        try:
            pour, container_obstacles = compute_container_targets(
                fresh.objects, now.depth, now.intrinsics, now.world_from_camera, OBJECT_ID[container_kind],
                targets.tool_bottom_z, geometry)
        except GeometryError as err:
            looks.append(f"{now.time:.2f} s before the transport: no {container_kind} ({err}); the first look's kept")
            return None
        shift = np.asarray(pour.centre[:2]) - np.asarray(controller.targets.opening_centre[:2])
        if float(np.linalg.norm(shift)) < config.relook_min_shift:
            looks.append(f"{now.time:.2f} s before the transport: the {container_kind} is where it was "
                         f"({1000 * float(np.linalg.norm(shift)):.0f} mm)")
            return None
        looks.append(f"{now.time:.2f} s before the transport: the {container_kind} moved "
                     f"{100 * float(np.linalg.norm(shift)):.1f} cm; the place re-planned")
        replanned = True
        # the IK model holds one geom per obstacle of the first look: the container's parts move with its opening
        for i in range(1, 1 + n_container_obstacles):
            moved[i] = moved[i] + shift
            move_obstacle(ik.model, i, moved[i])
        dx, dy = float(shift[0]), float(shift[1])
        t = controller.targets
        keep_clear = tuple((x + dx, y + dy, r) for x, y, r in t.keep_clear)
        passing = tuple((x + dx, y + dy, r, top) if i < n_container_obstacles else (x, y, r, top)
                        for i, (x, y, r, top) in enumerate(t.passing))
        return replace(t, opening_centre=np.asarray(pour.centre), opening_radius=float(pour.radius),
                       keep_clear=keep_clear, passing=passing)

    replanned = False
    n_container_obstacles = 1 + len(targets.keep_clear)
    moved = {i: np.asarray(o.centre_xy, dtype=float) for i, o in enumerate(obstacles)}
    robot, watchers = sim, [observer] if observer is not None else []
    if recorder is not None:
        robot = recording.RecordedRobot(sim, recorder, franka.tool_site)
        watchers.append(robot)
    free_space = free_space_planner(sim.model, ik, franka, control)
    controller = PutAway(robot, ik, targets, base, config.motion, control.skills, franka,
                         observer=ObserverGroup(*watchers),
                         before_phase=before_phase, time_limit=config.episode_time_limit,
                         release_after=release_after, look_again=look_again if closed_loop else None,
                         free_space=free_space)
    if config.grip_force > 0:
        set_grip_force(sim, config.grip_force, controller.expected_grip_widths()[0])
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
                  planned_motions=result.planned_motions,
                  detections=detections, targets=summary, container_shift_m=round(verdict.container_shift_m, 4),
                  tool_com_m=tuple(round(float(v), 4) for v in tool_state.com))
    if not result.ok:
        return record(False, result.reason, f"{result.phase}: {result.detail}", **common)
    return record(verdict.success, verdict.failure_reason, verdict.detail, **common)
