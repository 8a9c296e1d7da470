"""Rerun recordings of pick-and-pour episodes: one `.rrd` per episode with a default blueprint.

Entity layout (Rerun's world is z-up, metres; quaternions converted from MuJoCo's w,x,y,z to Rerun's x,y,z,w here,
at the edge):

    world/scene/<body>/<geom>     the kitchen, robot and objects (static shapes, moving body transforms)
    world/liquid                  the liquid particles
    world/camera                  the scene camera (pose + pinhole, MuJoCo camera axes = RUB)
    world/affordance_points       back-projected affordance pixels, coloured in the paper's palette
    world/targets/...             grasp pose, pour point, container opening
    world/tool_trajectory         the tool frame's path (updated at every flush of the state buffer)
    camera/rgb, camera/rgb/detections, camera/affordance_pred, camera/affordance_gt, camera/depth
    metrics/*, robot/*, control/* time series;  log/phases text log
Timeline: `sim_time` (seconds of simulated time).

The per-tick state (moving bodies, liquid, tool, time series) is buffered and sent as columns
(`send_columns`, one call per entity) every `flush_period` seconds of simulated time, at every text line (phase
starts) and at `close`: one `rr.log` per body and tick cost ~2 s per episode. A crash loses at most the last
`flush_period` of state; everything before it is already in the file.
"""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from scenes.iit_aff import AFFORDANCE_COLORS, AFFORDANCES, OBJECT_CLASSES

TIMELINE = "sim_time"
VISIBLE_GROUPS = (0, 1, 2)
AFFORDANCE_PALETTE = np.asarray(AFFORDANCE_COLORS, dtype=np.uint8)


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


def default_blueprint() -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(name="Scene", origin="world"),
                rrb.TimeSeriesView(name="Liquid", origin="metrics"),
                row_shares=[3, 1],
            ),
            rrb.Vertical(
                rrb.Horizontal(
                    rrb.Spatial2DView(name="Camera + detections", origin="camera/rgb"),
                    rrb.Spatial2DView(name="Predicted affordances", origin="camera/affordance_pred"),
                ),
                rrb.Horizontal(
                    rrb.Spatial2DView(name="Ground-truth affordances", origin="camera/affordance_gt"),
                    rrb.Spatial2DView(name="Depth", origin="camera/depth"),
                ),
                rrb.Horizontal(
                    rrb.TimeSeriesView(name="Robot", origin="robot"),
                    rrb.TimeSeriesView(name="Control", origin="control"),
                ),
                rrb.TextLogView(name="Phases", origin="log"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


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
        self.rec.log("camera", rr.AnnotationContext(
            [(i, AFFORDANCES[i], tuple(AFFORDANCE_COLORS[i])) for i in range(len(AFFORDANCES))]), static=True)
        self._moving_bodies: list[int] = []
        self._body_paths: dict[int, str] = {}
        self._particle_bodies: np.ndarray = np.zeros(0, dtype=int)
        self._tool_path: list[np.ndarray] = []
        # buffered ticks: times (s), body poses (T, B, 7), liquid (T, P, 3), named scalars
        self._tick_times: list[float] = []
        self._tick_poses: list[np.ndarray] = []
        self._tick_liquid: list[np.ndarray] = []
        self._tick_scalars: dict[str, list[tuple[int, float]]] = {}

    def set_time(self, seconds: float) -> None:
        self.rec.set_time(TIMELINE, duration=float(seconds))

    # ------------------------------------------------------------------ 3D scene
    def log_model(self, model: mujoco.MjModel, data: mujoco.MjData, particle_bodies: list[int]) -> None:
        """Log every visible geom once (static, in its body's frame) and the static bodies' poses."""
        self._particle_bodies = np.asarray(particle_bodies, dtype=int)
        skip = set(self._particle_bodies.tolist())
        for body in range(1, model.nbody):
            if body in skip:
                continue
            name = model.body(body).name or f"body_{body}"
            path = f"world/scene/{name.replace('/', '_').replace(' ', '_')}"
            self._body_paths[body] = path
            geoms = [g for g in range(model.body_geomadr[body], model.body_geomadr[body] + model.body_geomnum[body])
                     if model.geom_group[g] in VISIBLE_GROUPS and model.geom_rgba[g, 3] > 0]
            for g in geoms:
                self._log_geom(model, g, f"{path}/g{g}")
            if model.body_weldid[body] == 0:  # welded to the world: its pose never changes
                self._log_body_pose(data, body, static=True)
            else:
                self._moving_bodies.append(body)

    def _log_geom(self, model: mujoco.MjModel, g: int, path: str) -> None:
        rgba = (np.clip(model.geom_rgba[g], 0, 1) * 255).astype(np.uint8)
        if model.geom_matid[g] >= 0:
            rgba = (np.clip(model.mat_rgba[model.geom_matid[g]], 0, 1) * 255).astype(np.uint8)
        size, gtype = model.geom_size[g], model.geom_type[g]
        self.rec.log(path, rr.Transform3D(translation=model.geom_pos[g], quaternion=_xyzw(model.geom_quat[g])),
                     static=True)
        if gtype == mujoco.mjtGeom.mjGEOM_BOX:
            shape = rr.Boxes3D(half_sizes=[size], colors=[rgba])
        elif gtype == mujoco.mjtGeom.mjGEOM_SPHERE:
            shape = rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], colors=[rgba], fill_mode="solid")
        elif gtype == mujoco.mjtGeom.mjGEOM_CYLINDER:
            shape = rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], colors=[rgba], fill_mode="solid")
        elif gtype == mujoco.mjtGeom.mjGEOM_CAPSULE:
            shape = rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]], translations=[[0, 0, -size[1]]],
                                  colors=[rgba])
        elif gtype == mujoco.mjtGeom.mjGEOM_MESH:
            mesh = model.geom_dataid[g]
            v0, nv = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
            f0, nf = model.mesh_faceadr[mesh], model.mesh_facenum[mesh]
            shape = rr.Mesh3D(vertex_positions=model.mesh_vert[v0:v0 + nv],
                              triangle_indices=model.mesh_face[f0:f0 + nf], albedo_factor=rgba)
        else:  # planes and height fields are not drawn
            return
        self.rec.log(path, shape, static=True)

    def _log_body_pose(self, data: mujoco.MjData, body: int, static: bool = False) -> None:
        self.rec.log(self._body_paths[body],
                     rr.Transform3D(translation=data.xpos[body], quaternion=_xyzw(data.xquat[body])), static=static)

    def log_state(self, data: mujoco.MjData, tool_position: np.ndarray | None = None,
                  scalars: dict[str, float] | None = None) -> None:
        """Buffer the moving bodies' poses, the liquid, the tool path and ``scalars`` (entity path -> value) at
        ``data.time``; sent at the next flush (see the module docstring)."""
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
        if self._tick_times[-1] - self._tick_times[0] >= self.flush_period:
            self.flush_state()

    def flush_state(self) -> None:
        """Send the buffered ticks as columns on the ``sim_time`` timeline, then the tool path so far."""
        if not self._tick_times:
            return
        times = np.asarray(self._tick_times)
        index = [rr.TimeColumn(TIMELINE, duration=_sim_times(times))]
        if self._tick_poses:
            poses = np.stack(self._tick_poses)  # (T, B, 7): x y z, qx qy qz qw
            for j, body in enumerate(self._moving_bodies):
                self.rec.send_columns(self._body_paths[body], indexes=index, columns=rr.Transform3D.columns(
                    translation=poses[:, j, :3], quaternion=poses[:, j, 3:]))
        if self._tick_liquid:
            liquid = np.stack(self._tick_liquid)  # (T, P, 3)
            n = liquid.shape[1]
            self.rec.send_columns("world/liquid", indexes=index, columns=[
                *rr.Points3D.columns(positions=liquid.reshape(-1, 3)).partition([n] * len(times)),
                *rr.Points3D.columns(radii=[0.005] * len(times), colors=[(64, 140, 242)] * len(times))])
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

    # ------------------------------------------------------------------ camera and perception
    def log_camera(self, frame, affordance_gt: np.ndarray | None = None) -> None:
        """The scene camera in 3D (pose + pinhole) and its images in 2D."""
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

    def log_affordance_points(self, points_world: np.ndarray, affordance_ids: np.ndarray) -> None:
        self.rec.log("world/affordance_points", rr.Points3D(points_world, radii=0.003,
                                                            colors=AFFORDANCE_PALETTE[affordance_ids]))

    def log_pose(self, name: str, position: np.ndarray, rotation: np.ndarray, axis_length: float = 0.08) -> None:
        """A target frame (position m, rotation 3x3 world_from_frame) drawn as RGB axes."""
        self.rec.log(f"world/targets/{name}", rr.Arrows3D(
            origins=[position] * 3, vectors=(rotation * axis_length).T,
            colors=[(255, 0, 0), (0, 255, 0), (0, 0, 255)], labels=[name, "", ""]))

    def log_point(self, name: str, position: np.ndarray, radius: float = 0.01) -> None:
        self.rec.log(f"world/targets/{name}", rr.Points3D([position], radii=radius, colors=[(255, 0, 255)],
                                                          labels=[name]))

    def log_circle(self, name: str, centre: np.ndarray, radius: float, n: int = 48) -> None:
        a = np.linspace(0, 2 * np.pi, n + 1)
        ring = np.stack([centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a), np.full_like(a, centre[2])], 1)
        self.rec.log(f"world/targets/{name}", rr.LineStrips3D([ring], radii=0.002, colors=[(205, 0, 0)]))

    def log_obstacles(self, obstacles) -> None:
        """The IK's obstacles (``perception.geometry.Obstacle``): boxes and cylinders, wireframe, labelled."""
        boxes = [o for o in obstacles if o.half_extents_xy is not None]
        cylinders = [o for o in obstacles if o.half_extents_xy is None]

        def label(o) -> str:
            return f"obstacle: {OBJECT_CLASSES[int(o.class_id)]}"

        def centre(o) -> list[float]:
            return [float(o.centre_xy[0]), float(o.centre_xy[1]), (o.bottom_z + o.top_z) / 2]

        if boxes:
            self.rec.log("world/targets/obstacles/boxes", rr.Boxes3D(
                centers=[centre(o) for o in boxes],
                half_sizes=[[*map(float, o.half_extents_xy), (o.top_z - o.bottom_z) / 2] for o in boxes],
                rotation_axis_angles=[rr.RotationAxisAngle(axis=[0, 0, 1], radians=float(o.yaw)) for o in boxes],
                colors=[(255, 140, 0)], labels=[label(o) for o in boxes]))
        if cylinders:
            self.rec.log("world/targets/obstacles/cylinders", rr.Cylinders3D(
                centers=[centre(o) for o in cylinders], radii=[float(o.radius) for o in cylinders],
                lengths=[o.top_z - o.bottom_z for o in cylinders], colors=[(255, 140, 0)],
                labels=[label(o) for o in cylinders]))

    # ------------------------------------------------------------------ time series and text
    def log_text(self, text: str, level: str = "INFO") -> None:
        self.flush_state()  # the state up to this line is in the file before it
        self.rec.log("log/phases", rr.TextLog(text, level=level))

    def log_outcome(self, outcome: dict[str, object]) -> None:
        """The episode's outcome, as a recording property and a final text line."""
        self.rec.send_property("outcome", rr.AnyValues(**{k: str(v) for k, v in outcome.items()}))
        success = bool(outcome.get("success"))
        self.log_text(f"outcome: {'success' if success else outcome.get('failure_reason')}",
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
        self._steps_per_log = max(1, int(round(period / sim.model.opt.timestep)))
        self._step_count = 0
        self._tracking: tuple[float, float] | None = None

    def __getattr__(self, name):  # set_control, arm_qpos, gripper_width, instability, liquid_metrics, ...
        return getattr(self._sim, name)

    def on_tracking(self, position_error: float, rotation_error: float) -> None:
        """Called by the skills with the tool's pose error (m, rad) at each Cartesian control step."""
        self._tracking = (position_error, rotation_error)

    def on_phase(self, name: str) -> None:
        self.recorder.set_time(self.data.time)
        self.recorder.log_text(f"phase {name} starts at t = {self.data.time:.2f} s")

    def step(self, n_steps: int = 1) -> None:
        for _ in range(int(n_steps)):
            self._sim.step(1)
            self._step_count += 1
            if self._step_count % self._steps_per_log == 0:
                self.log_now()

    def log_now(self) -> None:
        d = self.data
        metrics = self._sim.liquid_metrics()
        scalars = {"metrics/poured_fraction": metrics.poured_fraction,
                   "metrics/spilled_fraction": metrics.spilled_fraction,
                   "metrics/in_bottle_fraction": metrics.in_bottle_fraction,
                   "robot/gripper_width": self._sim.gripper_width()}
        for i, q in enumerate(self._sim.arm_qpos()):
            scalars[f"robot/joints/q{i + 1}"] = q
        if self._tracking is not None:
            scalars["control/tool_position_error_mm"] = 1000 * self._tracking[0]
            scalars["control/tool_rotation_error_deg"] = float(np.degrees(self._tracking[1]))
            self._tracking = None
        self.recorder.log_state(d, d.site_xpos[self._tool_site], scalars)
