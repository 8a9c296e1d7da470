"""One seeded pick-and-pour episode: reset the kitchen, look once, compute the task targets, run the controller.

    from pour.episode import run_episode
    outcome = run_episode(seed=0, perception="oracle")

The perception step returns a list of `PerceivedObject` (class + instance mask + affordance map); the oracle
builds it from the rendered ground truth, a learned detector plugs in at the same point (`detector=`).
"""

from __future__ import annotations

import time
from typing import Callable, Sequence

import numpy as np

from control import EpisodeOutcome, FrankaSpec, PickAndPour, SequencerParams
from control.ik import DifferentialIK, build_ik_model
from control.servo import actuator_velocity_limits
from perception.geometry import (
    GeometryError,
    GeometryParams,
    PerceivedObject,
    TaskTargets,
    compute_task_targets,
)
from pour.oracle import oracle_objects
from scenes.iit_aff import OBJECT_ID
from sim import Frame, KitchenSim

Detector = Callable[[Frame], Sequence[PerceivedObject]]


def perceive(frame: Frame, perception: str = "oracle", detector: Detector | None = None) -> list[PerceivedObject]:
    """Per-object masks for one frame: from ground truth ('oracle') or from `detector` (any other mode)."""
    if perception == "oracle":
        return oracle_objects(frame.labels)
    if detector is None:
        raise ValueError(f"perception='{perception}' needs a detector (a callable Frame -> [PerceivedObject]); "
                         "use perception='oracle' for ground-truth masks")
    return list(detector(frame))


def targets_from_frame(frame: Frame, objects: Sequence[PerceivedObject], target_kind: str,
                       robot_base: Sequence[float], params: GeometryParams = GeometryParams()) -> TaskTargets:
    """TaskTargets for pouring into a container of kind `target_kind` (raises GeometryError)."""
    return compute_task_targets(objects, frame.depth, frame.intrinsics, frame.world_from_camera,
                                OBJECT_ID[target_kind], robot_base[:2], params)


def run_episode(seed: int, perception: str = "oracle", target: str | None = None,
                detector: Detector | None = None, sim: KitchenSim | None = None,
                sequencer_params: SequencerParams = SequencerParams(),
                geometry_params: GeometryParams = GeometryParams(),
                object_filter: Callable[[list[PerceivedObject]], list[PerceivedObject]] | None = None,
                targets_override: Callable[[TaskTargets], TaskTargets] | None = None,
                weights=None, record_path=None, verbose: bool = False) -> EpisodeOutcome:
    """Run one episode and return its outcome; task failures become a failure reason, never an exception.

    perception: 'oracle' (ground-truth masks) or 'affordancenet' / 'learned' (AffordanceNet with `weights`,
    unless a `detector` is given). `object_filter` and `targets_override` let tests inject perception failures
    (a missing mask) or impossible targets (an unreachable container). `record_path`: a Rerun recording of the
    camera frame and the outcome (best effort; a recording error never fails the episode).
    """
    wall0 = time.perf_counter()
    if perception != "oracle" and detector is None:
        from pour.learned import DEFAULT_WEIGHTS, AffordanceNetDetector

        detector = AffordanceNetDetector(weights or DEFAULT_WEIGHTS)
    sim = sim or KitchenSim()
    sim.reset(seed, target=target)
    kind = sim.scene.target
    frame = sim.render(rgb=perception != "oracle" or record_path is not None, depth=True, labels=True)
    objects = perceive(frame, perception, detector)
    if object_filter is not None:
        objects = object_filter(objects)
    base = np.asarray(sim.config.robot.base_position, dtype=float)
    try:
        targets = targets_from_frame(frame, objects, kind, base, geometry_params)
    except GeometryError as err:
        reason = "no_grasp_target" if "bottle" in str(err) else "no_pour_target"
        lm = sim.liquid_metrics()
        return EpisodeOutcome(False, lm.poured_fraction, lm.spilled_fraction, lm.in_bottle_fraction, reason,
                              str(err), seed=seed, target=kind, wall_time=time.perf_counter() - wall0)
    if targets_override is not None:
        targets = targets_override(targets)
    franka = FrankaSpec(tool_site=sim.config.robot.tool_site, finger_open_width=sim.config.robot.finger_open_width)
    ik_model = build_ik_model(sim.scene.spec, franka, targets.obstacles)
    ik = DifferentialIK(ik_model, franka, q0=sim.arm_qpos(),
                        velocity_limits=actuator_velocity_limits(sim.model, franka))
    outcome = PickAndPour(sim, ik, targets, base, franka, sequencer_params).run()
    outcome.seed, outcome.target = seed, kind
    outcome.wall_time = time.perf_counter() - wall0
    if verbose:
        print(f"seed {seed} {kind}: {'success' if outcome.success else outcome.failure_reason} "
              f"poured {outcome.poured_fraction:.2f} {outcome.failure_detail}")
    if record_path is not None:
        _record(record_path, seed, sim, frame, targets, outcome)
    return outcome


def _record(path, seed: int, sim: KitchenSim, frame: Frame, targets: TaskTargets, outcome: EpisodeOutcome) -> None:
    """Best-effort Rerun recording: the start frame, the task targets, the final scene state and the outcome."""
    try:
        from pour.recording import EpisodeRecorder

        rec = EpisodeRecorder(path, seed, {"target": outcome.target})
        rec.set_time(0.0)
        rec.log_camera(frame, frame.labels.affordance_map if frame.labels is not None else None)
        rec.log_point("targets/grasp", targets.grasp.position)
        rec.log_point("targets/mouth", targets.bottle.mouth)
        rec.log_circle("targets/opening", targets.pour.centre, targets.pour.radius)
        rec.set_time(float(sim.data.time))
        rec.log_outcome(outcome.to_dict())
        rec.close()
    except Exception as err:  # recording is a side product: never fail the episode for it
        outcome.failure_detail = (outcome.failure_detail + f"; recording failed: {err}").lstrip("; ")
