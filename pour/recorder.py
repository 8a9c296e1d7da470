"""The stream of one episode's Rerun recording: the model, the buffered per-tick state, and perception results
tied to the look that made them (pour/recording.py draws an episode's steps with it).

Perception results are snapshots. Each is logged at the simulated time of its look and carries that look in its own
data (`look`, `look_time_s`, `look_camera`: `LOOK_FIELDS`), and it is cleared, at the time it stops being true:

- when a later look replaces it: a look's results of one kind (`replace`: the affordance points of the scene
  camera's looks, the obstacles of the targets) clear those of the earlier look that it did not log again;
- when its object moves (`hide_when_moved`): the object's pose at the latest look that logged the result is the
  reference, so that a look after a disturbance arms the check at the moved pose;
- when the pour begins (`clear_at_pour`): the container's points and the pour point would cover the stream.

The per-tick state (moving bodies, liquid, tool, time series) is buffered and sent as columns (`send_columns`, one
call per entity) every `flush_period` seconds of simulated time, at every text line and at `close`: one `rr.log` per
body and tick cost ~2 s per episode. A body's pose is sent only at the ticks where it moved. A crash loses at most
the last `flush_period` of state; everything before it is already in the file.
"""

from __future__ import annotations

import importlib.metadata
import textwrap
from dataclasses import dataclass, replace
from pathlib import Path

import mujoco
import numpy as np
import rerun as rr

from pour.blueprint import OUTCOME_ENTITY, SERIES, TIMELINE, WorkspaceFraming, affordance_annotations, \
    default_blueprint
from pour.scene_entities import SceneShapes, body_entity_names, visual_parts

# A body whose pose changed less than this since its last logged pose is not logged again (m, and quaternion
# component difference, about rad / 2): far below what a viewer can show.
POSE_TOLERANCE = 1e-4
# Perception results of an object are cleared once it has moved this far from where it was seen (m, rad): the
# fingers closing on the bottle shift it by about a millimetre, the lift moves it at once.
MOVED_DISTANCE = 0.005
MOVED_ANGLE = 0.05
LIQUID_COLOR = (64, 140, 242)
LINE_WIDTH = 60  # characters of a phase-log line: what the Phases view shows at the default layout's width
CONTINUATION = " " * 10  # a wrapped line's continuation entries start with this (past the time column)
LOOK_FIELDS = ("look", "look_time_s", "look_camera")  # the components every perception result carries
IN_FLIGHT = "metrics/in_flight_fraction"
TOOL_TRAJECTORY = "world/tool_trajectory"  # the tool frame's path, one child entity per flushed stretch
# The pour plot spans the ticks with at least this fraction of the liquid in flight (two of 40 particles: a drop
# falling from the mouth after the untilt is not the pour), with a margin (s) before and after.
POUR_IN_FLIGHT = 0.05
POUR_MARGIN_S = (0.6, 0.9)


def xyzw(quat_wxyz: np.ndarray) -> np.ndarray:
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


def _pose_changed(pose: np.ndarray, last: np.ndarray) -> bool:
    """Whether a pose (x y z qx qy qz qw) differs from `last` beyond POSE_TOLERANCE (q and -q are the same)."""
    if np.max(np.abs(pose[:3] - last[:3])) > POSE_TOLERANCE:
        return True
    dq = min(np.max(np.abs(pose[3:] - last[3:])), np.max(np.abs(pose[3:] + last[3:])))
    return dq > POSE_TOLERANCE


@dataclass(frozen=True)
class Look:
    """One look of a camera: its number in the episode (1, 2, ... over every camera), the camera, its time (s)."""

    index: int
    camera: str
    time: float

    def stamp(self) -> rr.AnyValues:
        """The components naming this look, logged with every result it made."""
        return rr.AnyValues(look=self.index, look_time_s=self.time, look_camera=self.camera)

    def describe(self) -> str:
        return f"look {self.index}, {self.camera} at {self.time:.2f} s"


@dataclass(frozen=True)
class _Watch:
    """A perception result about one body, cleared when the body leaves the pose it had at its look."""

    body: int
    label: str
    position: np.ndarray
    quat_wxyz: np.ndarray


def _legend() -> dict[str, object]:
    """One swatch per affordance class (coloured through the annotation context) and its name in white beside
    it: a label drawn in its class colour on the viewer's dark plate is hard to read for the dark classes."""
    from scenes.iit_aff import AFFORDANCES

    ids = np.arange(1, len(AFFORDANCES))
    x = 110.0 * (ids - 1)
    return {"legend/swatches": rr.Points2D(np.column_stack([x, np.zeros(len(ids))]), radii=9.0, class_ids=ids,
                                           show_labels=False),
            "legend/names": rr.Points2D(np.column_stack([x, np.zeros(len(ids))]), radii=0.5,
                                        colors=[(255, 255, 255)], labels=[AFFORDANCES[i] for i in ids],
                                        show_labels=True)}


class EpisodeRecorder:
    """Streams one episode to `path` as it runs (nothing is lost if the episode dies half way)."""

    def __init__(self, path: Path, seed: int, properties: dict[str, object] | None = None,
                 flush_period: float = 1.0):
        self.path = Path(path)
        self.flush_period = float(flush_period)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.rec = rr.RecordingStream("affordance_pour", recording_id=f"episode-seed-{seed}")
        self.rec.save(str(self.path))
        props = {"seed": seed, **{f"version_{k}": v for k, v in package_versions().items()}}
        props.update(properties or {})
        self.rec.send_property("episode", rr.AnyValues(**{k: str(v) for k, v in props.items()}))
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        # at the root: the camera's segmentation images and the 3D affordance points share the class table
        self.rec.log("/", affordance_annotations(), static=True)
        for path, swatches in _legend().items():
            self.rec.log(path, swatches, static=True)
        for path, (name, color) in SERIES.items():
            self.rec.log(path, rr.SeriesLines(names=name, colors=[color]), static=True)
        self.framing = WorkspaceFraming()
        self._model: mujoco.MjModel | None = None
        self._data: mujoco.MjData | None = None
        self.shapes: SceneShapes | None = None
        self._moving_bodies: list[int] = []
        self.body_paths: dict[int, str] = {}
        self._last_sent_pose: dict[int, np.ndarray] = {}
        self._particle_bodies: np.ndarray = np.zeros(0, dtype=int)
        self._watches: dict[str, _Watch] = {}
        self._groups: dict[str, list[str]] = {}
        self._at_pour: list[str] = []
        self._looks = 0
        self.last_look: Look | None = None
        # the task's scene bodies (names) and every task object's class id, set by `set_task`
        self.source_body: str = "bottle"
        self.target_body: str | None = None
        self.instances: dict[str, int] = {}
        self._flow: list[float] = []  # first and last tick (s) with liquid in flight
        self._tool_path: list[np.ndarray] = []  # the tool's positions since the last sent segment (its first: the
        # previous segment's last, so that the segments join)
        self._tool_segments = 0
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

    def send_layout(self, framing: WorkspaceFraming) -> None:
        """The default blueprint with `framing`, and the framing as the `view` property (the screenshot script
        rebuilds the blueprint from it)."""
        self.framing = framing
        self.rec.send_blueprint(default_blueprint(framing))
        self.rec.send_property("view", rr.AnyValues(**framing.to_property()))

    # ------------------------------------------------------------------ 3D scene
    def log_model(self, model: mujoco.MjModel, data: mujoco.MjData, particle_bodies: list[int]) -> None:
        """Log every visible part once (static, in its body's frame) and the welded bodies' poses (static)."""
        self._model, self._data = model, data
        self._particle_bodies = np.asarray(particle_bodies, dtype=int)
        self.shapes = SceneShapes(model)
        self.body_paths = body_entity_names(model, set(self._particle_bodies.tolist()))
        for body, path in self.body_paths.items():
            parts = visual_parts(model, body)
            for part, geoms in parts.items():
                entity = path if len(parts) == 1 else f"{path}/{part}"
                self.rec.log(entity, *self.shapes.part_archetypes(geoms), static=True)
            if model.body_weldid[body] == 0:  # welded to the world: its pose never changes
                self.rec.log(path, rr.Transform3D(translation=data.xpos[body], quaternion=xyzw(data.xquat[body])),
                             static=True)
            else:
                self._moving_bodies.append(body)

    @property
    def model(self) -> mujoco.MjModel | None:
        return self._model

    def set_task(self, source: str, target: str, instances: dict[str, int]) -> None:
        """The bottle's and the container's scene bodies, and each task object's IIT-AFF class id (by body)."""
        self.source_body, self.target_body, self.instances = source, target, dict(instances)

    def body_position(self, body: int) -> np.ndarray:
        """A body's world position now (m)."""
        return np.asarray(self._data.xpos[body])

    def camera_body(self, camera: str) -> str | None:
        """The name of the body a camera is mounted on, or None (no such camera, or it is the world's)."""
        if self._model is None:
            return None
        cam = mujoco.mj_name2id(self._model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        body = int(self._model.cam_bodyid[cam]) if cam >= 0 else 0
        return self._model.body(body).name if body > 0 else None

    def body_named(self, name: str) -> int | None:
        """The model's body id of `name`, or None (before `log_model`, or when the model has no such body)."""
        if self._model is None:
            return None
        body = mujoco.mj_name2id(self._model, mujoco.mjtObj.mjOBJ_BODY, name)
        return body if body >= 0 else None

    def log_state(self, data: mujoco.MjData, tool_position: np.ndarray | None = None,
                  scalars: dict[str, float] | None = None) -> None:
        """Buffer the moving bodies' poses, the liquid, the tool path and ``scalars`` (entity path -> value) at
        ``data.time``; sent at the next flush (see the module docstring). Clears the perception of any watched
        body that has moved."""
        self._tick_times.append(float(data.time))
        if self._moving_bodies:
            self._tick_poses.append(np.concatenate([data.xpos[self._moving_bodies],
                                                    xyzw(data.xquat[self._moving_bodies])], axis=1))
        if self._particle_bodies.size:
            self._tick_liquid.append(data.xpos[self._particle_bodies].copy())
        tick = len(self._tick_times) - 1
        for path, value in (scalars or {}).items():
            self._tick_scalars.setdefault(path, []).append((tick, float(value)))
        if (scalars or {}).get(IN_FLIGHT, 0.0) >= POUR_IN_FLIGHT:
            self._flow = [self._flow[0] if self._flow else float(data.time), float(data.time)]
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
                        self.body_paths[body], indexes=[rr.TimeColumn(TIMELINE, duration=_sim_times(times[ticks]))],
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
        if len(self._tool_path) >= 2:
            # each flush's new stretch is an entity of its own, sent once at its last tick (send_columns leaves the
            # stream's time alone): re-sending the whole path at every flush grew the file quadratically
            self._tool_segments += 1
            self.rec.send_columns(f"{TOOL_TRAJECTORY}/segment_{self._tool_segments:04d}",
                                  indexes=[rr.TimeColumn(TIMELINE, duration=_sim_times(times[-1:]))],
                                  columns=[*rr.LineStrips3D.columns(strips=[np.asarray(self._tool_path)]),
                                           *rr.LineStrips3D.columns(radii=[0.002], colors=[(255, 200, 0)])])
            self._tool_path = self._tool_path[-1:]
        self._tick_times, self._tick_poses, self._tick_liquid, self._tick_scalars = [], [], [], {}

    # ------------------------------------------------------------------ perception results
    def begin_look(self, camera: str, seconds: float) -> Look:
        """A new look of `camera` at `seconds` (s): the results logged with it carry it (`log_result`)."""
        self._looks += 1
        self.set_time(seconds)
        self.last_look = Look(self._looks, camera, float(seconds))
        return self.last_look

    def log_result(self, path: str, look: Look | None, *archetypes: object) -> str:
        """A perception result of `look` (None: the latest) at `path`, at the present time, with the look's
        components; returns the path."""
        look = look or self.last_look
        self.rec.log(path, *archetypes, *([look.stamp()] if look is not None else []))
        return path

    def replace(self, kind: str, fresh: list[str]) -> None:
        """`fresh`: the results of kind `kind` that the present look logged; those of an earlier look of that
        kind that it did not log again are cleared now."""
        for path in self._groups.get(kind, []):
            if path not in fresh:
                self.clear(path)
        self._groups[kind] = list(fresh)

    def clear(self, path: str) -> None:
        """Clear `path` (and what is below it) now; it is no longer watched."""
        self.rec.log(path, rr.Clear(recursive=True))
        self._watches.pop(path, None)

    def hide_when_moved(self, body_name: str, paths: list[str], label: str | None = None) -> None:
        """Clear `paths` (perception results about body `body_name`) once the body leaves its present pose by
        MOVED_DISTANCE or MOVED_ANGLE; a path watched before is watched from the present pose on (the look that
        logged it again saw the body here). A body the model lacks is ignored (nothing to watch)."""
        body = self.body_named(body_name)
        if body is None or self._data is None:
            return
        watch = _Watch(body, label or body_name, self._data.xpos[body].copy(), self._data.xquat[body].copy())
        for path in paths:
            self._watches[path] = watch

    def _clear_moved(self, data: mujoco.MjData) -> None:
        moved: dict[str, list[str]] = {}
        for path, w in self._watches.items():
            angle = 2 * np.arccos(min(1.0, abs(float(np.dot(data.xquat[w.body], w.quat_wxyz)))))
            if np.linalg.norm(data.xpos[w.body] - w.position) > MOVED_DISTANCE or angle > MOVED_ANGLE:
                moved.setdefault(w.label, []).append(path)
        if not moved:
            return
        self.set_time(float(data.time))
        for label, paths in moved.items():
            for path in paths:
                self.clear(path)
            self.log_text(f"{data.time:6.2f} s  {label} moved: its 3D perception hidden")

    def clear_at_pour(self, paths: list[str]) -> None:
        """Clear `paths` when the pour begins (`start_pour`), unless they are replaced before."""
        self._at_pour.extend(p for p in paths if p not in self._at_pour)

    def start_pour(self) -> None:
        """The tilt begins: clear what would cover the bottle's mouth, the stream and the liquid in the container."""
        for path in self._at_pour:
            self.clear(path)
        self._at_pour = []

    # ------------------------------------------------------------------ text
    def log_text(self, text: str, level: str = "INFO") -> None:
        """A phase-log line, wrapped at LINE_WIDTH characters into entries of the same time (the view cuts a
        longer one at its width), the continuations indented past the time column."""
        self.flush_state()  # the state up to this line is in the file before it
        for line in textwrap.wrap(text, width=LINE_WIDTH, subsequent_indent=CONTINUATION, break_on_hyphens=False,
                                  drop_whitespace=False) or [""]:
            self.rec.log("log/phases", rr.TextLog(line.rstrip(), level=level))

    def log_outcome(self, outcome: dict[str, object]) -> None:
        """The episode's outcome: a recording property (every field), a markdown document on the Outcome view
        (verdict, fractions, looks, disturbance) and a last phase-log line starting with `outcome:`."""
        self.rec.send_property("outcome", rr.AnyValues(**{k: str(v) for k, v in outcome.items()}))
        success = bool(outcome.get("success"))
        verdict = "SUCCESS" if success else f"FAILED: {outcome.get('failure_reason')}"

        def fraction(key: str) -> str:
            return f"{float(outcome.get(key) or 0.0):.2f}"

        line = (f"outcome: {verdict} at {self._time:.2f} s, poured {fraction('poured_fraction')}, spilled "
                f"{fraction('spilled_fraction')}")
        summary = (f"poured {fraction('poured_fraction')}, spilled {fraction('spilled_fraction')}, in the bottle "
                   f"{fraction('in_bottle_fraction')}")
        if outcome.get("task") == "put_away":
            summary = (f"the {outcome.get('tool')} at rest {outcome.get('placement')} the {outcome.get('target')}, "
                       f"which moved {100 * float(outcome.get('container_shift_m') or 0.0):.1f} cm")
            line = f"outcome: {verdict} at {self._time:.2f} s, {summary}"
        detail = f"\n\n{outcome['failure_detail']}" if not success and outcome.get("failure_detail") else ""
        disturbance = outcome.get("disturbance")
        disturbed = (f"; disturbed: {disturbance.get('kind')} {100 * float(disturbance.get('strength_m', 0)):.1f} cm"
                     if isinstance(disturbance, dict) else "")
        self.rec.log(OUTCOME_ENTITY, rr.TextDocument(
            f"**{verdict}** at {self._time:.2f} s: {summary}{detail}\n\n"
            f"{outcome.get('looks', '?')} look(s){disturbed}", media_type=rr.MediaType.MARKDOWN))
        self.log_text(line, level="INFO" if success else "WARN")

    @staticmethod
    def logical_lines(entries: list[str]) -> list[str]:
        """The phase log's lines as they were logged: each entry joined with its continuations (`log_text`)."""
        out: list[str] = []
        for entry in entries:
            if entry.startswith(CONTINUATION) and out:
                out[-1] += " " + entry.strip()
            else:
                out.append(entry)
        return out

    def pour_window(self) -> tuple[float, float] | None:
        """The pour plot's time range (s): the ticks with liquid in flight and a margin, None before any."""
        if not self._flow:
            return None
        return self._flow[0] - POUR_MARGIN_S[0], self._flow[1] + POUR_MARGIN_S[1]

    def close(self) -> None:
        """Send what is buffered, and the blueprint again when the episode poured (its pour plot's window)."""
        self.flush_state()
        window = self.pour_window()
        if window is not None:
            self.send_layout(replace(self.framing, pour_window=window))
        self.rec.flush()
        self.rec.disconnect()
