"""Rerun recordings of pick-and-pour episodes: one `.rrd` per episode with a default blueprint (pour/blueprint.py).

Entity layout (Rerun's world is z-up, metres; quaternions converted from MuJoCo's w,x,y,z to Rerun's x,y,z,w at
the edge):

    world/scene/robot/link3, world/scene/bottle/body, world/scene/kitchen/counters/...   the model, named from the
                                  MJCF (pour/scene_entities.py): shapes static in their body's frame, each body's
                                  pose static when welded to the world, else logged whenever it moves
    world/liquid                  the liquid particles
    world/camera                  the scene camera (pose + pinhole, MuJoCo camera axes = RUB) and the image it saw
    world/affordance_points/<object>   back-projected affordance pixels of each perceived object (depth edges
                                  dropped), coloured by affordance class
    world/targets/...             grasp pose, bottle mouth, pour point, container opening, obstacles
    world/tool_trajectory         the tool frame's path (updated at every flush of the state buffer)
    camera/rgb, camera/rgb/detections, camera/affordance_pred, camera/affordance_gt, camera/depth, camera/legend
    metrics/*, robot/*, control/* time series (each names its unit);  log/phases text log
Timeline: `sim_time` (seconds of simulated time).

Perception is a snapshot: everything it produced is logged at the time of the frame it saw (again at every later
perception) and the 3D results of an object (its points, and the targets computed from it) are cleared as soon
as that object moves (`hide_when_moved`); a phase-log line says when. The camera images stay: they are what the
network saw.

The per-tick state (moving bodies, liquid, tool, time series) is buffered and sent as columns
(`send_columns`, one call per entity) every `flush_period` seconds of simulated time, at every text line (phase
starts) and at `close`: one `rr.log` per body and tick cost ~2 s per episode. A body's pose is sent only at the
ticks where it moved (the kitchen's doors and knobs never do). A crash loses at most the last `flush_period` of
state; everything before it is already in the file.
"""

from __future__ import annotations

import importlib.metadata
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import mujoco
import numpy as np
import rerun as rr

from perception.geometry import PerceivedObject, backproject
from pour.blueprint import SERIES, TIMELINE, affordance_annotations, default_blueprint
from pour.scene_entities import SceneShapes, body_entity_names, visual_parts
from scenes.iit_aff import AFFORDANCES, OBJECT_CLASSES

if TYPE_CHECKING:
    from perception.geometry import TaskTargets
    from pour.perception import PerceptionResult
    from sim import Frame

# A body whose pose changed less than this since its last logged pose is not logged again (m, and quaternion
# component difference, about rad / 2): far below what a viewer can show.
POSE_TOLERANCE = 1e-4
# Perception results of an object are cleared once it has moved this far from where it was seen (m, rad): the
# fingers closing on the bottle shift it by about a millimetre, the lift moves it at once.
MOVED_DISTANCE = 0.005
MOVED_ANGLE = 0.05
# Mask pixels whose 3x3 depth neighbourhood spans more than this (m) are dropped from the recorded affordance points
# (object edges would land on the stove behind the bottle and outside the pan rim). The task targets keep every
# pixel: filtering them too moved the pour point 0.4-0.8 mm away from the container's true centre.
EDGE_DEPTH_SPAN = 0.02
LIQUID_COLOR = (64, 140, 242)


def _xyzw(quat_wxyz: np.ndarray) -> np.ndarray:
    """MuJoCo w, x, y, z quaternion(s) (last axis) as Rerun's x, y, z, w."""
    return np.asarray(quat_wxyz)[..., [1, 2, 3, 0]]


def _sim_times(seconds: np.ndarray) -> np.ndarray:
    """Simulated times as microsecond durations (the timestep is a whole number of microseconds; float seconds
    would become nanoseconds like 2049999999)."""
    return np.round(np.asarray(seconds, dtype=float) * 1e6).astype(np.int64).astype("timedelta64[us]")


def package_versions() -> dict[str, str]:
    out = {}
    for name in ("mujoco", "mink", "torch", "torchvision", "rerun-sdk", "numpy"):
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "absent"
    return out


def depth_edges(depth: np.ndarray, max_span: float = EDGE_DEPTH_SPAN) -> np.ndarray:
    """HxW bool: the pixels whose 3x3 neighbourhood's depths (m) span more than `max_span` (m).

    A mask's pixels on a depth discontinuity (a silhouette against the counter behind it, a rim against the floor
    inside) back-project between the two surfaces or onto the far one. Image borders count their inside
    neighbours only.
    """
    d = np.asarray(depth, dtype=np.float32)
    padded = np.pad(d, 1, mode="edge")
    h, w = d.shape
    windows = np.stack([padded[r:r + h, c:c + w] for r in range(3) for c in range(3)])
    return (windows.max(axis=0) - windows.min(axis=0)) > max_span


def entity_names_by_class(objects: Sequence[PerceivedObject]) -> dict[str, PerceivedObject]:
    """Entity names for perceived objects: the class name, numbered from the second object of a class on."""
    out: dict[str, PerceivedObject] = {}
    for obj in objects:
        base = OBJECT_CLASSES[obj.class_id]
        name, k = base, 1
        while name in out:
            name, k = f"{base}_{k}", k + 1
        out[name] = obj
    return out


def affordance_points(frame: Frame, obj: PerceivedObject, on_surface: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World points (N, 3, m) of a perceived object's affordance pixels where `on_surface` (HxW bool, off depth
    edges), and their affordance ids (N,)."""
    points, ids = [np.zeros((0, 3))], [np.zeros(0, dtype=np.int64)]
    for aff in np.unique(obj.affordance[obj.mask]):
        if aff == 0:
            continue
        pts = backproject(obj.region(int(aff)) & on_surface, frame.depth, frame.intrinsics, frame.world_from_camera)
        points.append(pts)
        ids.append(np.full(len(pts), aff, dtype=np.int64))
    return np.concatenate(points), np.concatenate(ids)


def scene_body_of_class(frame: Frame, class_id: int) -> str | None:
    """The scene body of the first ground-truth instance of `class_id` (to tell when a perceived object moves)."""
    if frame.labels is None:
        return None
    for iid, name in enumerate(frame.labels.instance_names, start=1):
        if int(frame.labels.instance_classes[iid]) == class_id:
            return name
    return None


def horizontal_ring(centre_xy: np.ndarray, radius: float, z: float, n: int = 48) -> np.ndarray:
    """(n + 1, 3) world points of a closed horizontal circle of `radius` (m) about `centre_xy` at height `z`."""
    a = np.linspace(0, 2 * np.pi, n + 1)
    return np.stack([centre_xy[0] + radius * np.cos(a), centre_xy[1] + radius * np.sin(a), np.full_like(a, z)], 1)


def _pose_changed(pose: np.ndarray, last: np.ndarray) -> bool:
    """Whether a pose (x y z qx qy qz qw) differs from `last` beyond POSE_TOLERANCE (q and -q are the same)."""
    if np.max(np.abs(pose[:3] - last[:3])) > POSE_TOLERANCE:
        return True
    dq = min(np.max(np.abs(pose[3:] - last[3:])), np.max(np.abs(pose[3:] + last[3:])))
    return dq > POSE_TOLERANCE


@dataclass
class _Watch:
    """Perception entities of one body, cleared when the body leaves the pose it was seen at."""

    body: int
    label: str
    position: np.ndarray
    quat_wxyz: np.ndarray
    paths: list[str]


def _legend() -> rr.Points2D:
    """A row of swatches, one per affordance class, coloured and labelled through the annotation context."""
    ids = np.arange(1, len(AFFORDANCES))
    return rr.Points2D(np.column_stack([100.0 * ids, np.zeros(len(ids))]), radii=8.0, class_ids=ids,
                       labels=[AFFORDANCES[i] for i in ids], show_labels=True)


class EpisodeRecorder:
    """Streams one episode to `path` as it runs (nothing is lost if the episode dies half way)."""

    def __init__(self, path: Path, seed: int, properties: dict[str, object] | None = None,
                 flush_period: float = 1.0):
        self.path = Path(path)
        self.flush_period = float(flush_period)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.rec = rr.RecordingStream("affordance_pour", recording_id=f"episode-seed-{seed}")
        self.rec.save(str(self.path))
        self.rec.send_blueprint(default_blueprint())
        props = {"seed": seed, **{f"version_{k}": v for k, v in package_versions().items()}}
        props.update(properties or {})
        self.rec.send_property("episode", rr.AnyValues(**{k: str(v) for k, v in props.items()}))
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        # at the root: the camera's segmentation images and the 3D affordance points share the class table
        self.rec.log("/", affordance_annotations(), static=True)
        self.rec.log("camera/legend", _legend(), static=True)
        for path, (name, color) in SERIES.items():
            self.rec.log(path, rr.SeriesLines(names=name, colors=[color]), static=True)
        self._model: mujoco.MjModel | None = None
        self._data: mujoco.MjData | None = None
        self._moving_bodies: list[int] = []
        self._body_paths: dict[int, str] = {}
        self._last_sent_pose: dict[int, np.ndarray] = {}
        self._particle_bodies: np.ndarray = np.zeros(0, dtype=int)
        self._watches: list[_Watch] = []
        self._tool_path: list[np.ndarray] = []
        # buffered ticks: times (s), body poses (T, B, 7), liquid (T, P, 3), named scalars
        self._tick_times: list[float] = []
        self._tick_poses: list[np.ndarray] = []
        self._tick_liquid: list[np.ndarray] = []
        self._tick_scalars: dict[str, list[tuple[int, float]]] = {}
        self._time = 0.0

    def set_time(self, seconds: float) -> None:
        self._time = float(seconds)
        self.rec.set_time(TIMELINE, duration=self._time)

    @property
    def time(self) -> float:
        """The simulated time (s) the next entries are logged at."""
        return self._time

    # ------------------------------------------------------------------ 3D scene
    def log_model(self, model: mujoco.MjModel, data: mujoco.MjData, particle_bodies: list[int]) -> None:
        """Log every visible part once (static, in its body's frame) and the welded bodies' poses (static)."""
        self._model, self._data = model, data
        self._particle_bodies = np.asarray(particle_bodies, dtype=int)
        shapes = SceneShapes(model)
        self._body_paths = body_entity_names(model, set(self._particle_bodies.tolist()))
        for body, path in self._body_paths.items():
            parts = visual_parts(model, body)
            for part, geoms in parts.items():
                entity = path if len(parts) == 1 else f"{path}/{part}"
                self.rec.log(entity, *shapes.part_archetypes(geoms), static=True)
            if model.body_weldid[body] == 0:  # welded to the world: its pose never changes
                self.rec.log(path, rr.Transform3D(translation=data.xpos[body], quaternion=_xyzw(data.xquat[body])),
                             static=True)
            else:
                self._moving_bodies.append(body)

    def log_state(self, data: mujoco.MjData, tool_position: np.ndarray | None = None,
                  scalars: dict[str, float] | None = None) -> None:
        """Buffer the moving bodies' poses, the liquid, the tool path and ``scalars`` (entity path -> value) at
        ``data.time``; sent at the next flush (see the module docstring). Clears the perception of any watched
        body that has moved."""
        self._tick_times.append(float(data.time))
        if self._moving_bodies:
            self._tick_poses.append(np.concatenate([data.xpos[self._moving_bodies],
                                                    _xyzw(data.xquat[self._moving_bodies])], axis=1))
        if self._particle_bodies.size:
            self._tick_liquid.append(data.xpos[self._particle_bodies].copy())
        tick = len(self._tick_times) - 1
        for path, value in (scalars or {}).items():
            self._tick_scalars.setdefault(path, []).append((tick, float(value)))
        if tool_position is not None:
            self._tool_path.append(np.asarray(tool_position, dtype=float).copy())
        self._clear_moved(data)
        if self._tick_times and self._tick_times[-1] - self._tick_times[0] >= self.flush_period:
            self.flush_state()

    def _changed_ticks(self, body: int, poses: np.ndarray) -> list[int]:
        """Indices of the buffered ticks at which `body` (poses (T, 7)) moved since its last sent pose."""
        keep, last = [], self._last_sent_pose.get(body)
        for t, pose in enumerate(poses):
            if last is None or _pose_changed(pose, last):
                keep.append(t)
                last = pose
        if keep:
            self._last_sent_pose[body] = poses[keep[-1]].copy()
        return keep

    def flush_state(self) -> None:
        """Send the buffered ticks as columns on the ``sim_time`` timeline, then the tool path so far."""
        if not self._tick_times:
            return
        times = np.asarray(self._tick_times)
        index = [rr.TimeColumn(TIMELINE, duration=_sim_times(times))]
        if self._tick_poses:
            poses = np.stack(self._tick_poses)  # (T, B, 7): x y z, qx qy qz qw
            for j, body in enumerate(self._moving_bodies):
                ticks = self._changed_ticks(body, poses[:, j])
                if ticks:
                    self.rec.send_columns(
                        self._body_paths[body], indexes=[rr.TimeColumn(TIMELINE, duration=_sim_times(times[ticks]))],
                        columns=rr.Transform3D.columns(translation=poses[ticks, j, :3],
                                                       quaternion=poses[ticks, j, 3:]))
        if self._tick_liquid:
            liquid = np.stack(self._tick_liquid)  # (T, P, 3)
            n = liquid.shape[1]
            self.rec.send_columns("world/liquid", indexes=index, columns=[
                *rr.Points3D.columns(positions=liquid.reshape(-1, 3)).partition([n] * len(times)),
                *rr.Points3D.columns(radii=[0.005] * len(times), colors=[LIQUID_COLOR] * len(times))])
        for path, rows in self._tick_scalars.items():
            ticks = [t for t, _ in rows]
            self.rec.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, duration=_sim_times(times[ticks]))],
                                  columns=rr.Scalars.columns(scalars=[v for _, v in rows]))
        if len(self._tool_path) >= 2:  # one row at the last tick; send_columns leaves the stream's time alone
            self.rec.send_columns("world/tool_trajectory",
                                  indexes=[rr.TimeColumn(TIMELINE, duration=_sim_times(times[-1:]))],
                                  columns=[*rr.LineStrips3D.columns(strips=[np.asarray(self._tool_path)]),
                                           *rr.LineStrips3D.columns(radii=[0.002], colors=[(255, 200, 0)])])
        self._tick_times, self._tick_poses, self._tick_liquid, self._tick_scalars = [], [], [], {}

    # ------------------------------------------------------------------ perception snapshots
    def body_named(self, name: str) -> int | None:
        """The model's body id of `name`, or None (before `log_model`, or when the model has no such body)."""
        if self._model is None:
            return None
        body = mujoco.mj_name2id(self._model, mujoco.mjtObj.mjOBJ_BODY, name)
        return body if body >= 0 else None

    def hide_when_moved(self, body_name: str, paths: list[str]) -> None:
        """Clear `paths` (perception results about body `body_name`) once the body leaves its present pose by
        MOVED_DISTANCE or MOVED_ANGLE; a body the model lacks is ignored (nothing to watch)."""
        body = self.body_named(body_name)
        if body is None or self._data is None:
            return
        for watch in self._watches:
            if watch.body == body:
                watch.paths.extend(p for p in paths if p not in watch.paths)
                return
        self._watches.append(_Watch(body, body_name, self._data.xpos[body].copy(), self._data.xquat[body].copy(),
                                    list(paths)))

    def _clear_moved(self, data: mujoco.MjData) -> None:
        still = []
        for w in self._watches:
            angle = 2 * np.arccos(min(1.0, abs(float(np.dot(data.xquat[w.body], w.quat_wxyz)))))
            if np.linalg.norm(data.xpos[w.body] - w.position) <= MOVED_DISTANCE and angle <= MOVED_ANGLE:
                still.append(w)
                continue
            self.set_time(float(data.time))
            for path in w.paths:
                self.rec.log(path, rr.Clear(recursive=True))
            self.log_text(f"{data.time:6.2f} s  {w.label} moved: its 3D perception hidden")
        self._watches = still

    # ------------------------------------------------------------------ camera and perception
    def log_camera(self, frame, affordance_gt: np.ndarray | None = None) -> None:
        """The scene camera in 3D (pose + pinhole) and its images in 2D, at the frame's time; the default
        blueprint is sent again with that time in the camera views' names."""
        self.rec.send_blueprint(default_blueprint(perception_time=float(frame.time)))
        k = frame.intrinsics
        pose = frame.world_from_camera
        self.rec.log("world/camera", rr.Transform3D(translation=pose[:3, 3], mat3x3=pose[:3, :3]))
        self.rec.log("world/camera", rr.Pinhole(focal_length=[k.fx, k.fy], principal_point=[k.cx, k.cy],
                                                width=k.width, height=k.height, camera_xyz=rr.ViewCoordinates.RUB,
                                                image_plane_distance=0.15))
        if frame.rgb is not None:
            self.rec.log("camera/rgb", rr.Image(frame.rgb))
            self.rec.log("world/camera", rr.Image(frame.rgb))
        if frame.depth is not None:
            self.rec.log("camera/depth", rr.DepthImage(frame.depth, meter=1.0))
        if affordance_gt is not None:
            self.rec.log("camera/affordance_gt", rr.SegmentationImage(affordance_gt))

    def log_detections(self, boxes_xyxy: np.ndarray, classes: np.ndarray, scores: np.ndarray,
                       affordance_map: np.ndarray | None) -> None:
        labels = [f"{OBJECT_CLASSES[int(c)]} {s:.2f}" for c, s in zip(classes, scores)]
        self.rec.log("camera/rgb/detections", rr.Boxes2D(array=np.asarray(boxes_xyxy, dtype=np.float32).reshape(-1, 4),
                                                         array_format=rr.Box2DFormat.XYXY, labels=labels))
        if affordance_map is not None:
            self.rec.log("camera/affordance_pred", rr.SegmentationImage(affordance_map))

    def log_affordance_points(self, name: str, points_world: np.ndarray, affordance_ids: np.ndarray) -> str:
        """One perceived object's back-projected points (m, world), coloured by affordance id; returns the path."""
        path = f"world/affordance_points/{name}"
        self.rec.log(path, rr.Points3D(points_world, radii=0.003, class_ids=np.asarray(affordance_ids)))
        return path

    def log_pose(self, name: str, position: np.ndarray, rotation: np.ndarray, axis_length: float = 0.08,
                 show_label: bool = True) -> str:
        """A target frame (position m, rotation 3x3 world_from_frame) drawn as RGB axes; returns the path."""
        path = f"world/targets/{name}"
        self.rec.log(path, rr.Arrows3D(origins=[position] * 3, vectors=(rotation * axis_length).T,
                                       colors=[(255, 0, 0), (0, 255, 0), (0, 0, 255)], labels=[name, "", ""],
                                       show_labels=show_label))
        return path

    def log_point(self, name: str, position: np.ndarray, radius: float = 0.01, show_label: bool = True) -> str:
        path = f"world/targets/{name}"
        self.rec.log(path, rr.Points3D([position], radii=radius, colors=[(255, 0, 255)], labels=[name],
                                       show_labels=show_label))
        return path

    def log_circle(self, name: str, centre: np.ndarray, radius: float, n: int = 48) -> str:
        path = f"world/targets/{name}"
        self.rec.log(path, rr.LineStrips3D([horizontal_ring(centre[:2], radius, centre[2], n)], radii=0.002,
                                           colors=[(205, 0, 0)]))
        return path

    def log_disturbance(self, label: str, origin: np.ndarray, vector: np.ndarray) -> str:
        """A disturbance drawn as an orange arrow (m, world): where a shifted object moved from and by how much,
        or the camera's believed offset from its true position; returns the path."""
        path = "world/disturbance"
        self.rec.log(path, rr.Arrows3D(origins=[origin], vectors=[vector], colors=[(255, 140, 0)], labels=[label],
                                       radii=0.004))
        return path

    def log_obstacles(self, obstacles) -> None:
        """The IK's obstacles (``perception.geometry.Obstacle``): boxes and cylinders, wireframe. Their labels
        show on hover only (at the default zoom they overlap the targets' labels)."""
        boxes = [o for o in obstacles if o.half_extents_xy is not None]
        cylinders = [o for o in obstacles if o.half_extents_xy is None]

        def label(o) -> str:
            return f"obstacle: {OBJECT_CLASSES[int(o.class_id)]}{' (the target)' if o.of_target else ''}"

        def centre(o) -> list[float]:
            return [float(o.centre_xy[0]), float(o.centre_xy[1]), (o.bottom_z + o.top_z) / 2]

        if boxes:
            self.rec.log("world/targets/obstacles/boxes", rr.Boxes3D(
                centers=[centre(o) for o in boxes],
                half_sizes=[[*map(float, o.half_extents_xy), (o.top_z - o.bottom_z) / 2] for o in boxes],
                rotation_axis_angles=[rr.RotationAxisAngle(axis=[0, 0, 1], radians=float(o.yaw)) for o in boxes],
                colors=[(255, 140, 0)], labels=[label(o) for o in boxes], show_labels=False))
        if cylinders:
            self.rec.log("world/targets/obstacles/cylinders", rr.Cylinders3D(
                centers=[centre(o) for o in cylinders], radii=[float(o.radius) for o in cylinders],
                lengths=[o.top_z - o.bottom_z for o in cylinders], colors=[(255, 140, 0)],
                labels=[label(o) for o in cylinders], show_labels=False))

    # ------------------------------------------------------------------ time series and text
    def log_text(self, text: str, level: str = "INFO") -> None:
        self.flush_state()  # the state up to this line is in the file before it
        self.rec.log("log/phases", rr.TextLog(text, level=level))

    def log_attempt(self, attempt) -> None:
        """One pick-up attempt: which approach it took, where it ended and why."""
        how = attempt.describe_plan()
        if attempt.failure_reason is None:
            self.log_text(f"{self._time:6.2f} s  attempt {attempt.number}: holding the bottle ({how})")
        else:
            self.log_text(f"{self._time:6.2f} s  attempt {attempt.number} failed in {attempt.phase}: "
                          f"{attempt.failure_reason.value}, {attempt.detail} ({how})", level="WARN")

    def log_outcome(self, outcome: dict[str, object]) -> None:
        """The episode's outcome, as a recording property (every field) and a final text line short enough for
        the phase log's width (verdict, poured and spilled fractions); it starts with `outcome:` to stand out."""
        self.rec.send_property("outcome", rr.AnyValues(**{k: str(v) for k, v in outcome.items()}))
        success = bool(outcome.get("success"))
        verdict = "SUCCESS" if success else f"FAILED: {outcome.get('failure_reason')}"

        def fraction(key: str) -> str:
            return f"{float(outcome.get(key) or 0.0):.2f}"

        self.log_text(f"outcome: {verdict} at {self._time:.2f} s, poured {fraction('poured_fraction')}, spilled "
                      f"{fraction('spilled_fraction')}",
                      level="INFO" if success else "WARN")

    def close(self) -> None:
        self.flush_state()
        self.rec.flush()
        self.rec.disconnect()


class RecordedRobot:
    """The simulator as the controller's robot interface, logging the episode as physics advances.

    Every `period` seconds of simulated time it logs the moving bodies, the liquid, the tool path, joint
    positions, gripper width, liquid fractions and the latest Cartesian tracking error the skills reported
    (measured tool pose vs the motion's target; none during joint-space moves). Everything else is forwarded to
    the wrapped simulator unchanged, so control behaves exactly the same.
    """

    def __init__(self, sim, recorder: EpisodeRecorder, tool_site: str, period: float = 0.05):
        self._sim = sim
        self.recorder = recorder
        self.model, self.data = sim.model, sim.data
        self._tool_site = sim.model.site(tool_site).id
        self._period = period
        self._next_log = sim.data.time + period  # simulated s: the timestep may change between phases
        self._tracking: tuple[float, float] | None = None

    def __getattr__(self, name):  # set_control, arm_qpos, gripper_width, instability, liquid_metrics, ...
        return getattr(self._sim, name)

    def on_tracking(self, position_error: float, rotation_error: float) -> None:
        """Called by the skills with the tool's pose error (m, rad) at each Cartesian control step."""
        self._tracking = (position_error, rotation_error)

    def on_phase(self, name: str) -> None:
        self.recorder.set_time(self.data.time)
        self.recorder.log_text(f"{self.data.time:6.2f} s  phase {name}")

    def on_phase_end(self, name: str) -> None:
        pass  # the next phase's line (or the outcome) marks it

    def on_attempt(self, attempt) -> None:
        """A pick-up attempt (`control.outcome.GraspAttempt`) ended: a phase-log line (a warning when it failed)."""
        self.recorder.set_time(self.data.time)
        self.recorder.log_attempt(attempt)

    def on_pour_placement(self, placement) -> None:
        """The tilt begins from `placement` (`control.outcome.PourPlacement`): a phase-log line."""
        self.recorder.set_time(self.data.time)
        self.recorder.log_text(f"{self.data.time:6.2f} s  {placement.describe()}")

    def step(self, n_steps: int = 1) -> None:
        for _ in range(int(n_steps)):
            self._sim.step(1)
            if self.data.time >= self._next_log - 1e-9:
                while self._next_log <= self.data.time + 1e-9:
                    self._next_log += self._period
                self.log_now()

    def log_now(self) -> None:
        d = self.data
        metrics = self._sim.liquid_metrics()
        scalars = {"metrics/poured_fraction": metrics.poured_fraction,
                   "metrics/spilled_fraction": metrics.spilled_fraction,
                   "metrics/in_bottle_fraction": metrics.in_bottle_fraction,
                   "metrics/in_flight_fraction": metrics.in_flight_fraction,
                   "robot/gripper_width": self._sim.gripper_width()}
        for i, q in enumerate(self._sim.arm_qpos()):
            scalars[f"robot/joints/q{i + 1}"] = q
        if self._tracking is not None:
            scalars["control/tool_position_error_mm"] = 1000 * self._tracking[0]
            scalars["control/tool_rotation_error_deg"] = float(np.degrees(self._tracking[1]))
            self._tracking = None
        self.recorder.log_state(d, d.site_xpos[self._tool_site], scalars)


# ---------------------------------------------------------------------------------------------- an episode's steps
def start_episode_recording(path, seed: int, perception: str, sim) -> EpisodeRecorder:
    """A recorder streaming to ``path`` with the episode's model and its first state."""
    recorder = EpisodeRecorder(path, seed, {"perception": perception, "target": sim.scene.target,
                                            "config": sim.config.source_path})
    recorder.set_time(float(sim.data.time))
    particles = [sim.model.body(b).id for b in sim.scene.particle_bodies]
    recorder.log_model(sim.model, sim.data, particles)
    recorder.log_state(sim.data)
    return recorder


def log_perception(recorder: EpisodeRecorder, frame: Frame, objects: Sequence[PerceivedObject],
                   seen: PerceptionResult) -> None:
    """The frame the perception saw, its detections and affordance maps, and each object's back-projected
    affordance points (depth edges dropped), hidden in 3D once that object moves."""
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


def log_targets(recorder: EpisodeRecorder, targets: TaskTargets) -> None:
    """The task targets; the bottle's (grasp pose, mouth) are hidden once the bottle moves, the container's
    (pour point, opening) once it moves (the scene names the bottle and the target body after their class)."""
    g = targets.grasp
    rotation = np.column_stack([g.closing, np.cross(g.approach, g.closing), g.approach])
    bottle = [recorder.log_pose("grasp_pose", g.position, rotation),
              recorder.log_point("bottle_mouth", targets.bottle.mouth, show_label=False)]
    container = [recorder.log_point("pour_point", targets.pour.mouth_point),
                 recorder.log_circle("container_opening", targets.pour.centre, targets.pour.radius)]
    recorder.log_obstacles(targets.obstacles)
    recorder.hide_when_moved("bottle", bottle)
    recorder.hide_when_moved(OBJECT_CLASSES[targets.pour.class_id], container)


WRIST_DEPTH_RANGE = (0.05, 0.6)  # m: the wrist camera's depth colour map


def log_wrist_frame(recorder: EpisodeRecorder, frame: Frame) -> None:
    """A look of the wrist camera: its pose and pinhole in 3D (it moves with the hand), its images in 2D."""
    k, pose = frame.intrinsics, frame.world_from_camera
    recorder.rec.log("world/wrist_camera", rr.Transform3D(translation=pose[:3, 3], mat3x3=pose[:3, :3]))
    recorder.rec.log("world/wrist_camera", rr.Pinhole(focal_length=[k.fx, k.fy], principal_point=[k.cx, k.cy],
                                                      width=k.width, height=k.height,
                                                      camera_xyz=rr.ViewCoordinates.RUB, image_plane_distance=0.05))
    if frame.rgb is not None:
        recorder.rec.log("wrist/rgb", rr.Image(frame.rgb))
    # the hand's surroundings, not the kitchen's far walls, span the colour map
    recorder.rec.log("wrist/depth", rr.DepthImage(frame.depth, meter=1.0, depth_range=WRIST_DEPTH_RANGE))


def log_wrist_bottle(recorder: EpisodeRecorder, planned, seen) -> None:
    """The bottle as the plan had it and as the wrist camera sees it (`BottleEstimate`s): a phase-log line and, in
    3D, a ring around each body (5 mm outside it, at the base and the shoulder), grey where the plan had it and
    yellow where the wrist camera sees it."""
    shift = float(np.linalg.norm(np.asarray(seen.axis_xy) - np.asarray(planned.axis_xy)))
    recorder.log_text(f"{recorder.time:6.2f} s  wrist camera: bottle {100 * shift:.1f} cm from the plan's")
    rings, colors = [], []
    for b, color in ((planned, (150, 150, 150)), (seen, (255, 200, 0))):
        for z in (b.bottom_z + 0.01, b.shoulder_z):
            rings.append(horizontal_ring(b.axis_xy, b.radius + 0.005, z))
            colors.append(color)
    recorder.rec.log("world/targets/wrist_look", rr.LineStrips3D(rings, colors=colors, radii=0.002))
    recorder.hide_when_moved("bottle", ["world/targets/wrist_look"])


def log_pour_target(recorder: EpisodeRecorder, pour) -> None:
    """The container's opening and pour point from the look before the pour (they replace the first ones)."""
    recorder.log_text(f"{recorder.time:6.2f} s  container opening at "
                      f"({pour.centre[0]:.3f}, {pour.centre[1]:.3f}) m")
    recorder.log_point("pour_point", pour.mouth_point)
    recorder.log_circle("container_opening", pour.centre, pour.radius)


def log_disturbance(recorder: EpisodeRecorder, applied) -> None:
    """The episode's disturbance (`pour.disturbance.AppliedDisturbance`): a phase-log line and an arrow from its
    origin (the moved object's old base, or the true camera position) along its offset."""
    recorder.log_text(f"disturbance: {applied.kind.value} {100 * applied.strength:.1f} cm"
                      + (f" ({applied.moved_object})" if applied.moved_object else "")
                      + (f"; {applied.note}" if applied.note else ""), level="WARN")
    if applied.offset_m is not None and applied.origin_m is not None:
        offset = np.zeros(3)
        offset[:len(applied.offset_m)] = applied.offset_m
        recorder.log_disturbance(applied.kind.value, np.asarray(applied.origin_m), offset)
