"""One seeded pick-and-pour episode: reset the kitchen, look once, compute the task targets, run the controller.

    from pour.episode import Episode, EpisodeOptions, run_episode
    outcome = Episode(0, EpisodeOptions(perception="oracle")).run()  # or: run_episode(0, perception="oracle")

The perception step (a `pour.perception.Perception`) returns a `PerceptionResult`: the `PerceivedObject`s (class +
instance mask + affordance map) and their detections; the oracle builds it from the rendered ground truth, the
learned detector from AffordanceNet, and any other plugs in at the same point (`Episode(..., detector=)`).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from control import FailureReason, FrankaSpec, PickAndPour, PourResult, PourTask
from control.observer import EpisodeObserver, ObserverGroup
from control.config import ControlParams
from control.ik import DifferentialIK
from control.ik_model import ik_model_builder
from control.phases import PHASE_SIMULATION, LiquidMode, Phase, PhaseSimulation
from control.servo import actuator_velocity_limits
from perception.geometry import (
    GeometryError,
    GeometryParams,
    NoGraspTarget,
    NoPourTarget,
    PerceivedObject,
    TaskTargets,
    backproject,
    best_container,
    compute_container_targets,
    compute_task_targets,
    grasp_from_bottle,
    region_change,
    remeasure_bottle,
)
from pour.disturbance import Disturbance, DisturbanceMoment, DisturbanceRun
from pour.perception import OraclePerception, Perception, PerceptionResult
from pour.record import EpisodeRecord
from pour.scene import franka_spec, free_space_planner, load_control_params, load_geometry_params
from scenes import DEFAULT_TASK_CONFIG
from scenes.iit_aff import OBJECT_ID
from sim import Frame, KitchenSim, TaskConfig
from sim.families import FamilySet

def make_perception(perception: str = "oracle", weights=None, precision: str = "auto") -> Perception:
    """The perception of a mode: 'oracle' (ground-truth masks), or 'affordancenet' / 'learned' (AffordanceNet with
    `weights`, default the shipped ones, at compute precision `precision`: "auto", "fp32" or "bf16")."""
    if perception == "oracle":
        return OraclePerception()
    from pour.learned import DEFAULT_WEIGHTS, AffordanceNetDetector

    return AffordanceNetDetector(weights or DEFAULT_WEIGHTS, precision=precision)


_WARM = threading.local()  # per thread: an EGL context is current in one thread only


def warm_sim(objects: FamilySet | str = FamilySet.TRAIN, config: Path | str | None = None,
             overrides: Sequence[str] = ()) -> KitchenSim:
    """The simulator of the scene file `config` (default: the shipped one) with `key.path=value` overrides that
    this thread reuses for every episode drawing from `objects`.

    A reset rebuilds the whole scene, so reuse changes no outcome; it saves building the simulator and its
    renderer's GPU resources again (about 1 s of each episode, see `sim.rendering`). A changed file gets a new one.
    """
    path = Path(config) if config is not None else DEFAULT_TASK_CONFIG
    stat = path.stat() if path.is_file() else None
    key = (FamilySet.parse(objects), str(path), tuple(overrides), stat and stat.st_mtime_ns, stat and stat.st_size)
    sims: dict = _WARM.__dict__.setdefault("sims", {})
    if key not in sims:
        for stale in [k for k in sims if k[0] == key[0]]:
            sims.pop(stale).close()
        sims[key] = KitchenSim(TaskConfig.load(path, overrides), family_set=key[0])
    return sims[key]


def perceive(perceiver: Perception, frame: Frame, required_classes: Sequence[int]) -> PerceptionResult:
    """One look: what `perceiver` makes of `frame` (kept as a function so that profiles can time it)."""
    return perceiver.perceive(frame, tuple(required_classes))


def targets_from_frame(frame: Frame, objects: Sequence[PerceivedObject], target_kind: str,
                       robot_base: Sequence[float], params: GeometryParams) -> TaskTargets:
    """TaskTargets for pouring into a container of kind `target_kind` (raises GeometryError)."""
    return compute_task_targets(objects, frame.depth, frame.intrinsics, frame.world_from_camera,
                                OBJECT_ID[target_kind], robot_base[:2], params)


def simulate_phase(sim: KitchenSim, phase: PhaseSimulation) -> None:
    """Set the liquid's mode and the physics timestep for a phase, as far as the scene's `liquid:` and
    `physics:` sections allow (a mode they do not turn on leaves the liquid free; no `quiet_timestep`, the
    model's timestep)."""
    liquid = sim.config.liquid
    ride = liquid.ride_while_still
    if ride and phase.liquid is LiquidMode.RIDE:
        sim.ride_liquid()
    elif ride and phase.liquid is LiquidMode.RIDE_INTO_TILT and liquid.ride_into_tilt > 0.0:
        sim.ride_liquid(max_tilt=liquid.ride_into_tilt)
    elif liquid.rest_after_pour and phase.liquid is LiquidMode.REST:
        sim.rest_liquid()
    else:
        sim.release_liquid()
    sim.set_timestep(sim.config.physics.quiet_timestep if phase.quiet_timestep else None)


@dataclass(frozen=True)
class EpisodeOptions:
    """How one episode runs; the simulator, a detector and an observer are handed to `Episode` beside them.

    perception: 'oracle' (ground-truth masks) or 'affordancenet' / 'learned' (AffordanceNet with `weights`,
    default the shipped ones, unless a detector is given; `precision` "auto", "fp32" or "bf16" is its compute
    precision). `target`: the container's class (None: the seed's draw). `control_params` / `geometry_params`:
    the tuning (None: the scene YAML's). `object_filter` and `targets_override` let tests inject perception
    failures (a missing mask) or impossible targets (an unreachable container). `record_path`: a Rerun recording
    of the whole episode, streamed to the file as it runs. `verbose`: print the outcome. `objects`: the object
    family set the scene draws from (ignored when a simulator is given: its own set is used). `disturbance`
    (`pour.disturbance`) acts at its moment. `closed_loop` looks again before the grasp (when the world has moved
    on since the first look), verifies the grasp with a short lift and retries a failed one after a new look (up
    to the YAML's `sequencer.grasp.attempts`), and looks at the container again before the pour; off, it runs
    the plan of the first look once. `config` / `config_overrides`: the scene file (None: the shipped one) and
    its `key.path=value` overrides (`--set`), for the warm simulator (ignored when a simulator is given).
    """

    perception: str = "oracle"
    target: str | None = None
    control_params: ControlParams | None = None
    geometry_params: GeometryParams | None = None
    object_filter: Callable[[list[PerceivedObject]], list[PerceivedObject]] | None = None
    targets_override: Callable[[TaskTargets], TaskTargets] | None = None
    weights: Any = None
    precision: str = "auto"
    record_path: Any = None
    verbose: bool = False
    objects: FamilySet | str = FamilySet.TRAIN
    disturbance: Disturbance = Disturbance()
    closed_loop: bool = True
    config: str | None = None
    config_overrides: tuple[str, ...] = ()


class Episode:
    """One seeded episode: `run()` resets the kitchen, looks, computes the targets, runs the controller and
    returns the record; task failures become a failure reason, never an exception.

    Its other methods are what the controller and the closed loop call back while it runs: `look` (the scene
    camera, perceived), `depth_look` (its depth alone), `wrist_look` (the wrist camera's depth), `disturb` (the
    disturbance, at its moment) and `before_phase` (a phase's disturbance, liquid mode and timestep); `finish`
    makes the record. `sim`: the simulator to run on (default: this thread's warm one for `options.objects`);
    `detector`: any `Perception` for the learned modes; `observer`: told of the controller's phases and tracking
    (beside the recording, when there is one), e.g. a timer.
    """

    def __init__(self, seed: int, options: EpisodeOptions = EpisodeOptions(), *, sim: KitchenSim | None = None,
                 detector: Perception | None = None, observer: EpisodeObserver | None = None):
        self.seed, self.options, self.observer = seed, options, observer
        self._wall0 = time.perf_counter()
        self.perceiver = OraclePerception() if options.perception == "oracle" else \
            detector or make_perception(options.perception, options.weights, options.precision)
        self.sim = sim or warm_sim(options.objects, options.config, options.config_overrides)
        self.kind: str | None = None  # the container's class, once the scene is reset
        self.recorder = None
        self.disturbing = DisturbanceRun(options.disturbance, seed)
        self.looks = 0  # the scene camera's perceptions
        self.lookout: EpisodeLookout | None = None  # the closed loop's, once the targets are known
        self._seen: PerceptionResult | None = None  # the perception the targets came from
        self._detections: tuple[dict, ...] = ()

    # ------------------------------------------------------------------ looking, and the world's changes
    def _at_now(self) -> None:
        if self.recorder is not None:
            self.recorder.set_time(float(self.sim.data.time))

    def look(self, keep_unsure: bool = True, depth_seen: Frame | None = None
             ) -> tuple[Frame, PerceptionResult, list[PerceivedObject]]:
        """Render the scene camera and perceive what the task needs: the bottle and this container (with
        `keep_unsure`, the best of each class even below the detector's confidence threshold). `depth_seen`: the
        camera's depth at this instant, already taken (`depth_look`): only the images the perception needs
        besides it are rendered."""
        sim, recorder, perceiver = self.sim, self.recorder, self.perceiver
        self.looks += 1
        self._at_now()
        rgb, labels = perceiver.needs_rgb or recorder is not None, perceiver.needs_labels or recorder is not None
        if depth_seen is None:
            frame = self.disturbing.perceived(sim.render(rgb=rgb, depth=True, labels=labels))
        else:
            images = sim.render(rgb=rgb, depth=False, labels=labels)
            frame = replace(depth_seen, rgb=images.rgb, labels=images.labels)
        seen = perceive(perceiver, frame, (OBJECT_ID["bottle"], OBJECT_ID[self.kind]) if keep_unsure else ())
        object_filter = self.options.object_filter
        objects = list(seen.objects) if object_filter is None else object_filter(list(seen.objects))
        if recorder is not None:
            self._recording.log_perception(recorder, frame, objects, seen)
        return frame, seen, objects

    def depth_look(self) -> Frame:
        """The scene camera's depth alone, as the perception gets it: what a look before the pour checks first."""
        self._at_now()
        return self.disturbing.perceived(self.sim.render(rgb=False, depth=True, labels=False))

    def wrist_look(self) -> Frame | None:
        """Render the wrist camera's depth (and its RGB for a recording), or None when the scene mounts none.
        Not counted in `looks` (the scene camera's perceptions): each attempt's record says what it saw."""
        sim, recorder = self.sim, self.recorder
        if sim.wrist_camera is None:
            return None
        self._at_now()
        frame = self.disturbing.perceived(sim.render(sim.wrist_camera, rgb=recorder is not None, depth=True,
                                                     labels=False), hand_camera=True)
        if recorder is not None:
            self._recording.log_wrist_frame(recorder, frame)
        return frame

    def disturb(self) -> None:
        """The disturbance's change to the scene, now (in a recording: the shift, its settling and where the
        object was)."""
        if self.recorder is None:
            self.disturbing.disturb_scene(self.sim)
        else:
            self._recording.record_disturbance(self.recorder, self.disturbing, self.sim)

    def before_phase(self, phase: Phase) -> None:
        """As a controller phase begins: the disturbance when it is due then, and the phase's liquid mode and
        timestep (`control.phases.PHASE_SIMULATION`)."""
        if self.disturbing.due(phase):
            self.disturb()
        simulate_phase(self.sim, PHASE_SIMULATION[phase])

    # ------------------------------------------------------------------ the run
    def run(self) -> EpisodeRecord:
        o, sim = self.options, self.sim
        sim.reset(self.seed, target=o.target)
        self.kind = kind = sim.scene.target
        if o.record_path is not None:
            from pour import recording  # rerun loads only for a recorded episode

            self._recording = recording
            self.recorder = recording.start_episode_recording(o.record_path, self.seed, o.perception, sim)
        recorder = self.recorder
        frame, seen, objects = self.look()
        if self.disturbing.due(DisturbanceMoment.FIRST_LOOK):
            self.disturb()
        # Closed loop: look again before the grasp, so that the plan uses what is there now. Planning takes no
        # simulated time, so a look at the instant of the last one would see the same image: it is made only when
        # the world has moved on since (a disturbance's settling).
        if o.closed_loop and float(sim.data.time) > frame.time:
            frame, seen, objects = self.look()
        self._seen, self._detections = seen, tuple(d.to_dict() for d in seen.detections)
        base = np.asarray(sim.config.robot.base_position, dtype=float)
        geometry = o.geometry_params or load_geometry_params(sim.config)
        try:
            targets = targets_from_frame(frame, objects, kind, base, geometry)
        except GeometryError as err:
            reason = FailureReason.NO_GRASP_TARGET if isinstance(err, NoGraspTarget) else FailureReason.NO_POUR_TARGET
            lm = sim.liquid_metrics()
            return self.finish(PourResult(False, lm.poured_fraction, lm.spilled_fraction, lm.in_bottle_fraction,
                                          reason, str(err)))
        if o.targets_override is not None:
            targets = o.targets_override(targets)
        target_summary = _targets_summary(targets)
        if recorder is not None:
            self._recording.log_targets(recorder, targets)
        franka = franka_spec(sim.config)
        # the kitchen without task objects is shared by every reset in this process: reduce it for IK only once
        ik_model = ik_model_builder(sim.scene.robot_spec, franka).build(targets.obstacles)
        params = o.control_params if o.control_params is not None else load_control_params(sim.config)
        ik = DifferentialIK(ik_model, params.ik, franka, q0=sim.arm_qpos(),
                            velocity_limits=actuator_velocity_limits(sim.model, franka,
                                                                     params.ik.actuator_speed_headroom))
        robot, watchers = sim, []
        if recorder is not None:
            robot = self._recording.RecordedRobot(sim, recorder, franka.tool_site)
            watchers.append(robot)
        if self.observer is not None:
            watchers.append(self.observer)
        sequencer = params.sequencer
        if o.closed_loop:
            self.lookout = EpisodeLookout(self.look, self.wrist_look, kind, base, geometry, recorder, self.depth_look,
                                          (frame, objects))
        else:  # the open loop: one attempt, no lift check, no new look
            sequencer = replace(sequencer, grasp=replace(sequencer.grasp, attempts=1, verify_lift=0.0))
        free_space = free_space_planner(sim.model, ik, franka, params)
        run = PickAndPour(robot, ik, targets, base, sequencer, params.skills, franka,
                          observer=ObserverGroup(*watchers), lookout=self.lookout, before_phase=self.before_phase,
                          free_space=free_space).run()
        result = PourTask(params.verdict).judge(run, robot)
        sim.release_liquid()
        sim.set_timestep(None)
        return self.finish(result, target_summary)

    def finish(self, result: PourResult, target_summary: dict | None = None) -> EpisodeRecord:
        """The episode's record of `result` (printed when verbose; the recording's last entry, then closed)."""
        o, sim, seen = self.options, self.sim, self._seen
        record = EpisodeRecord(seed=self.seed, target=self.kind, perception=o.perception,
                               objects=sim.family_set.value, result=result,
                               families={ob.name: ob.family for ob in sim.scene.objects},
                               detections=self._detections, targets=target_summary or {},
                               perception_precision=seen.precision, wall_time=time.perf_counter() - self._wall0,
                               closed_loop=o.closed_loop, looks=self.looks,
                               unchanged_looks=self.lookout.unchanged_looks if self.lookout is not None else 0,
                               disturbance=self.disturbing.applied.to_dict() if o.disturbance.active else None)
        if o.verbose:
            print(f"seed {self.seed} {self.kind}: {'success' if record.success else record.failure_reason} "
                  f"poured {record.poured_fraction:.2f} {record.failure_detail}")
        if self.recorder is not None:
            self._at_now()
            self.recorder.log_outcome(record.to_dict())
            self.recorder.close()
        return record


def run_episode(seed: int, *, sim: KitchenSim | None = None, detector: Perception | None = None,
                observer: EpisodeObserver | None = None, **options: Any) -> EpisodeRecord:
    """`Episode(seed, EpisodeOptions(**options), sim=sim, detector=detector, observer=observer).run()`: one
    episode's record, its options as keywords (`EpisodeOptions`'s fields)."""
    return Episode(seed, EpisodeOptions(**options), sim=sim, detector=detector, observer=observer).run()


class EpisodeLookout:
    """The closed loop's new looks (`control.targets.Lookout`) through the episode's `look` (the scene camera,
    perceived, recorded and counted in `looks` like the first), `wrist_look` (the wrist camera's depth,
    recorded; each attempt's record says what it saw) and `depth_look` (the scene camera's depth alone); a look
    that gives no target leaves the controller's.

    `seen`: the frame and the objects of the perception that gave the controller's targets (the first look);
    with it, a look before the pour that finds the container's pixels of it at the same depth in `depth_look`'s
    image (`region_change`) keeps the targets without perceiving again, counted in `unchanged_looks`; without
    it, every look before the pour perceives.
    """

    def __init__(self, look: Callable[..., tuple[Frame, PerceptionResult, list[PerceivedObject]]],
                 wrist_look: Callable[[], Frame | None], kind: str, robot_base: np.ndarray, params: GeometryParams,
                 recorder=None, depth_look: Callable[[], Frame] | None = None,
                 seen: tuple[Frame, Sequence[PerceivedObject]] | None = None) -> None:
        self._look, self._wrist_look, self._depth_look = look, wrist_look, depth_look
        self._seen = seen
        self._kind, self._base, self._params, self._recorder = kind, robot_base, params, recorder
        self.unchanged_looks = 0
        if recorder is not None:
            from pour import recording  # loaded already: the episode that gave the recorder started it

            self._recording = recording

    def before_grasp(self) -> TaskTargets | None:
        frame, _, objects = self._look()
        try:
            targets = targets_from_frame(frame, objects, self._kind, self._base, self._params)
        except GeometryError:
            return None
        self._seen = (frame, objects)
        if self._recorder is not None:
            self._recording.log_targets(self._recorder, targets)
        return targets

    def at_pregrasp(self, targets: TaskTargets) -> TaskTargets | None:
        # the network has only seen the scene camera's view: the wrist camera's depth is fitted with the bottle's
        # known shape instead (`remeasure_bottle`), for the learned and the oracle perception alike
        frame = self._wrist_look()
        if frame is None:
            return None
        points = backproject(frame.depth > 0, frame.depth, frame.intrinsics, frame.world_from_camera)
        try:
            bottle = remeasure_bottle(points, targets.bottle, self._params)
        except GeometryError as err:
            if self._recorder is not None:
                self._recorder.log_text(f"{frame.time:6.2f} s  wrist camera: no bottle fit ({err})", level="WARN")
            return None
        fresh = replace(targets, bottle=bottle, grasp=grasp_from_bottle(bottle, self._base[:2], self._params))
        if self._recorder is not None:
            self._recording.log_wrist_bottle(self._recorder, targets.bottle, bottle)
            self._recording.log_targets(self._recorder, fresh)
        return fresh

    def _container_unchanged(self, now: Frame) -> bool:
        """Whether the container's pixels of the perception that gave the targets see the same depth in `now`
        (counted and, in a recording, said)."""
        seen_frame, seen_objects = self._seen
        try:
            container = best_container(seen_objects, OBJECT_ID[self._kind])
        except NoPourTarget:  # none in the perception the targets came from: perceive again
            return False
        change = region_change(container.mask, seen_frame.depth, now.depth, self._params.container_unchanged)
        if not change.unchanged(self._params.container_unchanged):
            return False
        self.unchanged_looks += 1
        if self._recorder is not None:
            self._recorder.log_text(f"{now.time:6.2f} s  look before the pour: the {self._kind} is where it was "
                                    f"({change.describe()}), its targets kept")
        return True

    def before_pour(self, targets: TaskTargets) -> TaskTargets | None:
        now = None
        if self._depth_look is not None and self._seen is not None:
            now = self._depth_look()
            if self._container_unchanged(now):
                return targets
        # confident detections only: with the arm and the bottle over the counter the container may be hidden,
        # and the best unsure "container" is then another object
        frame, _, objects = self._look(keep_unsure=False, depth_seen=now)
        try:
            pour, container = compute_container_targets(objects, frame.depth, frame.intrinsics,
                                                         frame.world_from_camera, OBJECT_ID[self._kind],
                                                         targets.surface_z, self._params)
        except GeometryError:
            return None
        # the IK model holds one geom per obstacle of the first look: the container's body takes its fresh
        # cylinder and its other parts (the handle) move with the opening, so that the tuple keeps its layout
        shift = np.asarray(pour.centre[:2]) - np.asarray(targets.pour.centre[:2])
        obstacles = tuple(container[0] if i == 0 else replace(o, centre_xy=np.asarray(o.centre_xy) + shift)
                          if o.of_target else o for i, o in enumerate(targets.obstacles))
        if self._recorder is not None:
            self._recording.log_pour_target(self._recorder, pour, obstacles)
        return replace(targets, pour=pour, obstacles=obstacles)


def _targets_summary(targets: TaskTargets) -> dict:
    r = lambda v: [round(float(x), 4) for x in np.atleast_1d(v)]  # noqa: E731
    return {"grasp_position_m": r(targets.grasp.position), "approach": r(targets.grasp.approach),
            "mouth_m": r(targets.bottle.mouth), "opening_centre_m": r(targets.pour.centre),
            "opening_radius_m": round(float(targets.pour.radius), 4), "pour_point_m": r(targets.pour.mouth_point)}
