"""One seeded pick-and-pour episode: reset the kitchen, look once, compute the task targets, run the controller.

    from pour.episode import run_episode
    outcome = run_episode(seed=0, perception="oracle")

The perception step (a `pour.perception.Perception`) returns a `PerceptionResult`: the `PerceivedObject`s (class +
instance mask + affordance map) and their detections; the oracle builds it from the rendered ground truth, the
learned detector from AffordanceNet, and any other plugs in at the same point (`detector=`).
"""

from __future__ import annotations

import time
from typing import Callable, Sequence

import numpy as np

from control import FailureReason, FrankaSpec, NullObserver, PickAndPour, PourResult
from control.config import ControlParams
from control.ik import DifferentialIK
from control.ik_model import ik_model_builder
from control.servo import actuator_velocity_limits
from perception.geometry import (
    GeometryError,
    GeometryParams,
    NoGraspTarget,
    PerceivedObject,
    TaskTargets,
    compute_task_targets,
)
from pour.perception import OraclePerception, Perception, PerceptionResult
from pour.record import EpisodeRecord
from scenes.iit_aff import OBJECT_ID
from sim import Frame, KitchenSim, SceneConfigError, TaskConfig
from sim.families import FamilySet

def make_perception(perception: str = "oracle", weights=None, precision: str = "auto") -> Perception:
    """The perception of a mode: 'oracle' (ground-truth masks), or 'affordancenet' / 'learned' (AffordanceNet with
    `weights`, default the shipped ones, at compute precision `precision`: "auto", "fp32" or "bf16")."""
    if perception == "oracle":
        return OraclePerception()
    from pour.learned import DEFAULT_WEIGHTS, AffordanceNetDetector

    return AffordanceNetDetector(weights or DEFAULT_WEIGHTS, precision=precision)


def perceive(perceiver: Perception, frame: Frame, required_classes: Sequence[int]) -> PerceptionResult:
    """One look: what `perceiver` makes of `frame` (kept as a function so that profiles can time it)."""
    return perceiver.perceive(frame, tuple(required_classes))


def load_control_params(config: TaskConfig) -> ControlParams:
    """The controller's tuning from the scene YAML's `sequencer:`, `skills:` and `ik:` sections; a bad section is
    a SceneConfigError naming the key and the file."""
    try:
        return ControlParams.from_mapping(config.control)
    except ValueError as err:
        raise SceneConfigError(f"{config.source_path}: {err}") from None


def targets_from_frame(frame: Frame, objects: Sequence[PerceivedObject], target_kind: str,
                       robot_base: Sequence[float], params: GeometryParams = GeometryParams()) -> TaskTargets:
    """TaskTargets for pouring into a container of kind `target_kind` (raises GeometryError)."""
    return compute_task_targets(objects, frame.depth, frame.intrinsics, frame.world_from_camera,
                                OBJECT_ID[target_kind], robot_base[:2], params)


def run_episode(seed: int, perception: str = "oracle", target: str | None = None,
                detector: Perception | None = None, sim: KitchenSim | None = None,
                control_params: ControlParams | None = None,
                geometry_params: GeometryParams = GeometryParams(),
                object_filter: Callable[[list[PerceivedObject]], list[PerceivedObject]] | None = None,
                targets_override: Callable[[TaskTargets], TaskTargets] | None = None,
                weights=None, precision: str = "auto", record_path=None, verbose: bool = False,
                objects: FamilySet | str = FamilySet.TRAIN) -> EpisodeRecord:
    """Run one episode and return its record; task failures become a failure reason, never an exception.

    perception: 'oracle' (ground-truth masks) or 'affordancenet' / 'learned' (AffordanceNet with `weights`,
    unless a `detector`, any `Perception`, is given; `precision` "auto", "fp32" or "bf16" is its compute
    precision).
    `object_filter` and `targets_override` let tests inject perception failures (a missing mask) or impossible
    targets (an unreachable container). `record_path`: a Rerun recording of the
    whole episode, streamed to the file as it runs. `objects`: the object family set the scene draws from
    (ignored when a `sim` is given: its own set is used).
    """
    wall0 = time.perf_counter()
    perceiver = OraclePerception() if perception == "oracle" else \
        detector or make_perception(perception, weights, precision)
    sim = sim or KitchenSim(family_set=objects)
    sim.reset(seed, target=target)
    kind = sim.scene.target
    recorder = _start_recording(record_path, seed, perception, sim) if record_path is not None else None
    frame = sim.render(rgb=perceiver.needs_rgb or recorder is not None, depth=True, labels=True)
    # the task names what it needs: the bottle and this container
    seen = perceive(perceiver, frame, (OBJECT_ID["bottle"], OBJECT_ID[kind]))
    objects = list(seen.objects)
    if object_filter is not None:
        objects = object_filter(objects)
    detections = [d.to_dict() for d in seen.detections]
    if recorder is not None:
        _record_perception(recorder, frame, objects, seen)
    base = np.asarray(sim.config.robot.base_position, dtype=float)

    def finish(result: PourResult, target_summary: dict | None = None) -> EpisodeRecord:
        record = EpisodeRecord(seed=seed, target=kind, perception=perception, objects=sim.family_set.value,
                               result=result, families={o.name: o.family for o in sim.scene.objects},
                               detections=tuple(detections), targets=target_summary or {},
                               perception_precision=seen.precision, wall_time=time.perf_counter() - wall0)
        if verbose:
            print(f"seed {seed} {kind}: {'success' if record.success else record.failure_reason} "
                  f"poured {record.poured_fraction:.2f} {record.failure_detail}")
        if recorder is not None:
            recorder.set_time(float(sim.data.time))
            recorder.log_outcome(record.to_dict())
            recorder.close()
        return record

    try:
        targets = targets_from_frame(frame, objects, kind, base, geometry_params)
    except GeometryError as err:
        reason = FailureReason.NO_GRASP_TARGET if isinstance(err, NoGraspTarget) else FailureReason.NO_POUR_TARGET
        lm = sim.liquid_metrics()
        return finish(PourResult(False, lm.poured_fraction, lm.spilled_fraction, lm.in_bottle_fraction, reason,
                                 str(err)))
    if targets_override is not None:
        targets = targets_override(targets)
    target_summary = _targets_summary(targets)
    if recorder is not None:
        _record_targets(recorder, targets)
    franka = FrankaSpec(tool_site=sim.config.robot.tool_site, finger_open_width=sim.config.robot.finger_open_width)
    # the kitchen without task objects is shared by every reset in this process: reduce it for IK only once
    ik_model = ik_model_builder(sim.scene.robot_spec, franka).build(targets.obstacles)
    params = control_params if control_params is not None else load_control_params(sim.config)
    ik = DifferentialIK(ik_model, params.ik, franka, q0=sim.arm_qpos(),
                        velocity_limits=actuator_velocity_limits(sim.model, franka))
    robot, observer = sim, NullObserver()
    if recorder is not None:
        from pour.recording import RecordedRobot

        robot = observer = RecordedRobot(sim, recorder, franka.tool_site)
    result = PickAndPour(robot, ik, targets, base, params.sequencer, params.skills, franka, observer=observer).run()
    return finish(result, target_summary)


def _targets_summary(targets: TaskTargets) -> dict:
    r = lambda v: [round(float(x), 4) for x in np.atleast_1d(v)]  # noqa: E731
    return {"grasp_position_m": r(targets.grasp.position), "approach": r(targets.grasp.approach),
            "mouth_m": r(targets.bottle.mouth), "opening_centre_m": r(targets.pour.centre),
            "opening_radius_m": round(float(targets.pour.radius), 4), "pour_point_m": r(targets.pour.mouth_point)}


def _start_recording(path, seed: int, perception: str, sim: KitchenSim):
    from pour.recording import EpisodeRecorder

    recorder = EpisodeRecorder(path, seed, {"perception": perception, "target": sim.scene.target,
                                            "config": sim.config.source_path})
    recorder.set_time(float(sim.data.time))
    particles = [sim.model.body(b).id for b in sim.scene.particle_bodies]
    recorder.log_model(sim.model, sim.data, particles)
    recorder.log_state(sim.data)
    return recorder


def _record_perception(recorder, frame: Frame, objects: Sequence[PerceivedObject], seen: PerceptionResult) -> None:
    """The frame the perception saw, its detections and affordance maps, and each object's back-projected
    affordance points (depth edges dropped), hidden in 3D once that object moves."""
    from pour.recording import affordance_points, depth_edges, entity_names_by_class, scene_body_of_class
    from scenes.iit_aff import OBJECT_CLASSES

    recorder.log_camera(frame, frame.labels.affordance_map if frame.labels is not None else None)
    boxes = np.array([d.box_xyxy for d in seen.detections], dtype=np.float32).reshape(-1, 4)
    classes = np.array([d.class_id for d in seen.detections])
    scores = np.array([d.score for d in seen.detections])
    affordance_map = seen.affordance_map
    recorder.log_detections(boxes, classes, scores, affordance_map)
    seen = ", ".join(OBJECT_CLASSES[int(c)] for c in classes) or "nothing"
    recorder.log_text(f"{frame.time:6.2f} s  perceived: {seen}")
    on_surface = ~depth_edges(frame.depth)
    for name, obj in entity_names_by_class(objects).items():
        points, ids = affordance_points(frame, obj, on_surface)
        if len(points):
            path = recorder.log_affordance_points(name, points, ids)
            body = scene_body_of_class(frame, obj.class_id)
            if body is not None:
                recorder.hide_when_moved(body, [path])


def _record_targets(recorder, targets: TaskTargets) -> None:
    """The task targets; the bottle's (grasp pose, mouth) are hidden once the bottle moves, the container's
    (pour point, opening) once it moves (the scene names the bottle and the target body after their class)."""
    from scenes.iit_aff import OBJECT_CLASSES

    g = targets.grasp
    rotation = np.column_stack([g.closing, np.cross(g.approach, g.closing), g.approach])
    bottle = [recorder.log_pose("grasp_pose", g.position, rotation),
              recorder.log_point("bottle_mouth", targets.bottle.mouth, show_label=False)]
    container = [recorder.log_point("pour_point", targets.pour.mouth_point),
                 recorder.log_circle("container_opening", targets.pour.centre, targets.pour.radius)]
    recorder.log_obstacles(targets.obstacles)
    recorder.hide_when_moved("bottle", bottle)
    recorder.hide_when_moved(OBJECT_CLASSES[targets.pour.class_id], container)
