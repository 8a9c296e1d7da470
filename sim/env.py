"""`KitchenSim`: reset a seeded task scene, step it, render what a camera sees with pixel-perfect labels, and
measure where the liquid went.

Frames: world z is up. Cameras follow MuJoCo's convention: x right, y up, looking along -z (Rerun's RUB); depth is
metric distance along the optical axis. Pixel (u, v) = (column, row), pixel centres at integer coordinates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import mujoco
import numpy as np

from sim import gl
from sim.config import SceneConfigError, TaskConfig
from sim.families import FamilySet
from sim.liquid_ride import LiquidRide
from sim.rendering import SceneRenderer
from sim.kitchen import BOTTLE_MOCAP, BOTTLE_WELD, WRIST_CAMERA, BuiltScene, ObjectInstance, build_scene, shifted_placement

MIN_BOX_PIXELS = 30  # an instance with fewer visible pixels gets no box

@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics in pixels for a width x height image (square pixels, principal point at the centre)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    @staticmethod
    def from_fovy(fovy_deg: float, width: int, height: int) -> "CameraIntrinsics":
        fy = 0.5 * height / math.tan(math.radians(fovy_deg) / 2)
        return CameraIntrinsics(fy, fy, (width - 1) / 2, (height - 1) / 2, width, height)

    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass
class GroundTruthLabels:
    """Labels from MuJoCo's segmentation rendering.

    instance_map: int32 HxW, 0 = background (kitchen, robot, liquid), i = task object with instance_id i.
    affordance_map: uint8 HxW IIT-AFF affordance ids. instance_classes: IIT-AFF object class per instance id
    (index 0 is background). geom_id_map: the raw MuJoCo geom per pixel, for checks against the model. boxes: float32 (M, 4) x1, y1, x2, y2 in pixels with exclusive ends (x2 = the last column + 1, y2 = the last row + 1; pixel i spans [i, i + 1)), the one box convention of the project, of the M visible
    instances, whose ids and classes are box_instance_ids and box_classes.
    """

    instance_map: np.ndarray
    affordance_map: np.ndarray
    instance_classes: np.ndarray
    instance_names: list[str]
    boxes: np.ndarray
    box_instance_ids: np.ndarray
    box_classes: np.ndarray
    geom_id_map: np.ndarray  # int32 HxW MuJoCo geom id per pixel, -1 where no geom (sky)


@dataclass
class Frame:
    """What one camera saw at one instant; `world_from_camera` is a 4x4 pose in MuJoCo camera axes."""

    camera: str
    time: float
    intrinsics: CameraIntrinsics
    world_from_camera: np.ndarray
    rgb: np.ndarray | None = None  # uint8 HxWx3
    depth: np.ndarray | None = None  # float32 HxW, metres along the optical axis
    labels: GroundTruthLabels | None = None


@dataclass(frozen=True)
class LiquidMetrics:
    """Where the liquid is now. Fractions of all particles; the four fractions add up to 1.

    A particle outside the container and the bottle is in flight while it moves faster than
    `metrics.in_flight_speed` and touches nothing but other particles; once it has landed (or come to rest) it is
    spilled. At rest nothing is in flight and spilled is everything outside: so at the end of an episode, when the
    liquid has landed (oracle seeds 0-4: outcomes and fractions as before the split), the fields mean what they meant.
    """

    poured_fraction: float  # inside the target container's inner volume
    spilled_fraction: float  # outside the container and the bottle, landed or at rest
    in_bottle_fraction: float
    bottle_upright: bool
    bottle_tilt: float  # rad between the bottle's axis and world up
    unstable: str | None  # why the simulation is unstable, or None
    in_flight_fraction: float = 0.0  # outside the container and the bottle, moving and touching no surface


class KitchenSim:
    """The pick-and-pour kitchen. Call `reset(seed)` before anything else; every reset rebuilds the scene."""

    def __init__(self, config: TaskConfig | Path | str | None = None, target: str | None = None,
                 distractor_count: int | None = None, family_set: FamilySet | str = FamilySet.TRAIN,
                 families: Mapping[str, str] | None = None):
        self.config = config if isinstance(config, TaskConfig) else TaskConfig.load(config)
        self.family_set = FamilySet.parse(family_set)
        self.families = dict(families or {})  # class -> family name, pinned whatever the set
        for cls, name in self.families.items():
            self.config.family(cls, name)
        if target is not None:
            self.config.check_target(target)
        self._default_target = target
        self._default_distractors = distractor_count
        self.scene: BuiltScene | None = None
        self.model: mujoco.MjModel | None = None
        self.data: mujoco.MjData | None = None
        self.seed: int | None = None
        self._renderers: dict[tuple[int, int], SceneRenderer] = {}

    # ------------------------------------------------------------------ building
    def reset(self, seed: int, target: str | None = None, distractor_count: int | None = None) -> BuiltScene:
        """Build the scene for `seed`, put the robot at home with the gripper open, and let the liquid settle."""
        rng = np.random.default_rng(seed)
        target = target if target is not None else self._default_target
        n = distractor_count if distractor_count is not None else self._default_distractors
        self.scene = build_scene(self.config, rng, target=target, distractor_count=n, family_set=self.family_set,
                                 families=self.families)
        self.seed = seed
        self.model = self.scene.model
        self.data = mujoco.MjData(self.model)
        self._model_timestep = float(self.model.opt.timestep)
        for renderer in self._renderers.values():  # keeps the kitchen's textures uploaded (sim.rendering)
            renderer.use_model(self.model)
        m = self.model
        robot = self.config.robot
        self._arm_qpos = np.array([m.jnt_qposadr[m.joint(j).id] for j in robot.arm_joints])
        self._arm_dof = np.array([m.jnt_dofadr[m.joint(j).id] for j in robot.arm_joints])
        self._finger_qpos = np.array([m.jnt_qposadr[m.joint(j).id] for j in robot.finger_joints])
        self._arm_act = np.array([m.actuator(a).id for a in robot.arm_actuators])
        self._finger_act = np.array([m.actuator(a).id for a in robot.finger_actuators])
        self._particle_ids = np.array([m.body(b).id for b in self.scene.particle_bodies], dtype=int)
        self._particle_linear_dofs = m.jnt_dofadr[m.body_jntadr[self._particle_ids]][:, None] + np.arange(3)
        self._build_contact_tables()
        self._particle_index = np.full(m.nbody, -1, dtype=int)  # body id -> particle index
        self._particle_index[self._particle_ids] = np.arange(len(self._particle_ids))
        self._liquid_ride = self._ride(self.scene.objects[0], self._particle_ids)
        self._resting_rides: list[LiquidRide] = []
        free = np.nonzero(m.jnt_type == mujoco.mjtJoint.mjJNT_FREE)[0]
        self._free_linear_dofs = (m.jnt_dofadr[free][:, None] + np.arange(3)).ravel()
        self._build_label_tables()
        home = np.asarray(self.config.robot.home_qpos)
        self.data.qpos[self._arm_qpos] = home[:7]
        self.data.qpos[self._finger_qpos] = home[7:]
        self.set_control(home[:7], self.config.robot.finger_open_width)
        mujoco.mj_forward(m, self.data)
        settle_steps = int(round(self.config.liquid.settle_time / m.opt.timestep))
        self.step(settle_steps)
        return self.scene

    def _build_label_tables(self) -> None:
        m = self.model
        self._geom_instance = np.zeros(m.ngeom + 1, dtype=np.int32)
        self._geom_affordance = np.zeros(m.ngeom + 1, dtype=np.uint8)
        for obj in self.scene.objects:
            for gname, aff in obj.geometry.geom_affordance.items():
                gid = m.geom(gname).id
                self._geom_instance[gid] = obj.instance_id
                self._geom_affordance[gid] = aff
        self._instance_classes = np.zeros(len(self.scene.objects) + 1, dtype=np.int64)
        for obj in self.scene.objects:
            self._instance_classes[obj.instance_id] = obj.geometry.class_id

    def _build_contact_tables(self) -> None:
        """Per geom: the particle it belongs to (-1 for none), and whether a particle touching it has landed
        (every geom but the particles' and the bottle's: liquid leaving the mouth slides along the neck)."""
        m = self.model
        self._geom_particle = np.full(m.ngeom, -1, dtype=np.int64)
        for k, body in enumerate(self._particle_ids):
            self._geom_particle[m.body_geomadr[body]:m.body_geomadr[body] + m.body_geomnum[body]] = k
        bottle = m.body(self.scene.objects[0].name).id
        self._geom_lands = (self._geom_particle < 0) & (m.geom_bodyid != bottle)

    def close(self) -> None:
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers.clear()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

    # ------------------------------------------------------------------ state and control
    def _require_reset(self) -> None:
        if self.data is None:
            raise RuntimeError("KitchenSim.reset(seed) must be called before using the simulator")

    @property
    def time(self) -> float:
        self._require_reset()
        return float(self.data.time)

    @property
    def wrist_camera(self) -> str | None:
        """The name of the camera on the hand (`camera.wrist_camera` in the YAML), None when the scene has none."""
        self._require_reset()
        return WRIST_CAMERA if WRIST_CAMERA in self.scene.cameras else None

    @property
    def objects(self) -> list[ObjectInstance]:
        self._require_reset()
        return self.scene.objects

    def object(self, name: str) -> ObjectInstance:
        self._require_reset()
        for obj in self.scene.objects:
            if obj.name == name or (obj.role in ("source", "target") and obj.role == name):
                return obj
        raise SceneConfigError(f"no object named '{name}' in this scene; it has "
                               f"{[o.name for o in self.scene.objects]} (or use 'source' / 'target')")

    def object_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """Ground-truth world pose (position m, quaternion w,x,y,z) of an object's base frame."""
        body = self.model.body(self.object(name).name)
        return self.data.xpos[body.id].copy(), self.data.xquat[body.id].copy()

    def shift_object(self, name: str, distance: float, rng: np.random.Generator) -> np.ndarray | None:
        """Move a resting object `distance` m across the counter to a free spot (`kitchen.shifted_placement`), the
        bottle with the liquid inside it; returns the world (dx, dy) it moved, or None when no spot was free.
        The physics is not stepped: the object stands where it was put, at rest."""
        self._require_reset()
        obj = self.object(name)
        moved = shifted_placement(self.config, self.scene.objects, obj.name, distance, rng)
        if moved is None:
            return None
        offset = np.array([moved.x - obj.placement.x, moved.y - obj.placement.y])
        m, d = self.model, self.data
        bodies = [m.body(obj.name).id] + (list(self._particle_ids) if obj.role == "source" else [])
        for body in bodies:
            joint = m.body_jntadr[body]
            d.qpos[m.jnt_qposadr[joint]:m.jnt_qposadr[joint] + 2] += offset
            d.qvel[m.jnt_dofadr[joint]:m.jnt_dofadr[joint] + 6] = 0.0
        obj.placement = moved
        mujoco.mj_forward(m, d)
        return offset

    def arm_qpos(self) -> np.ndarray:
        self._require_reset()
        return self.data.qpos[self._arm_qpos].copy()

    def gripper_width(self) -> float:
        """Distance between the fingers (m)."""
        self._require_reset()
        return float(self.data.qpos[self._finger_qpos].sum())

    def set_control(self, arm_targets: np.ndarray, gripper_width: float) -> None:
        """Joint position targets for the 7 arm actuators (rad) and the finger gap target (m)."""
        self._require_reset()
        arm_targets = np.asarray(arm_targets, dtype=float)
        # the sum is finite exactly when every angle is (NaN and inf propagate): one check per physics step
        if arm_targets.shape != (7,) or not math.isfinite(float(arm_targets.sum())):
            raise ValueError(f"arm_targets must be 7 finite joint angles (rad), got {arm_targets!r}")
        self.data.ctrl[self._arm_act] = arm_targets
        self.data.ctrl[self._finger_act] = min(max(gripper_width / 2, 0.0), self.config.robot.finger_open_width / 2)

    def step(self, n_steps: int = 1) -> None:
        """Advance physics by n_steps timesteps (model.opt.timestep each)."""
        self._require_reset()
        m, d = self.model, self.data
        rides = self._active_rides()
        if rides:
            for _ in range(int(n_steps)):  # after each step, so that the state between steps is a rigid carry's
                mujoco.mj_step(m, d)
                for ride in rides:
                    ride.carry(d)
        else:
            for _ in range(int(n_steps)):
                mujoco.mj_step(m, d)

    @property
    def timestep(self) -> float:
        """The physics timestep now (s)."""
        self._require_reset()
        return float(self.model.opt.timestep)

    def set_timestep(self, seconds: float | None) -> None:
        """Step physics `seconds` at a time from now on; None: the model's own timestep (what a reset starts with)."""
        self._require_reset()
        self.model.opt.timestep = self._model_timestep if seconds is None else float(seconds)

    def _ride(self, carrier: ObjectInstance, particle_bodies: np.ndarray) -> LiquidRide:
        return LiquidRide(self.model, self.model.body(carrier.name).id, particle_bodies,
                          self.config.metrics.bottle_upright_max_tilt)

    def _active_rides(self) -> list[LiquidRide]:
        return [ride for ride in (self._liquid_ride, *self._resting_rides) if ride.active]

    @property
    def liquid_rides(self) -> bool:
        """Whether some of the liquid is carried rigidly with a vessel (`ride_liquid`, `rest_liquid`) instead of
        simulated."""
        self._require_reset()
        return bool(self._active_rides())

    def ride_liquid(self, max_tilt: float | None = None) -> None:
        """Carry the liquid rigidly with the bottle from now on (`sim.liquid_ride`): for while it is held upright
        and nothing can make it flow. The physics then costs about what the arm's does. The ride ends by itself
        when the bottle tilts beyond `max_tilt` (rad; default `metrics.bottle_upright_max_tilt`); a ride under
        way carries on with the new limit."""
        self._require_reset()
        ride = self._liquid_ride
        ride.max_tilt = self.config.metrics.bottle_upright_max_tilt if max_tilt is None else float(max_tilt)
        if ride.active:
            return
        self.release_liquid()
        ride.start(self.data)

    def rest_liquid(self) -> None:
        """Carry the liquid that can no longer leave its vessel rigidly with it from now on, for after the pour:
        the particles inside the target container, and those inside the bottle while it stands upright, that are
        too slow to climb over its rim (`_trapped`); the rest is simulated. Each call starts afresh from the
        state of now (what has settled since the last is carried too)."""
        self._require_reset()
        self.release_liquid()
        points, speeds = self.particle_positions(), self.particle_speeds()
        bottle = self.scene.objects[0]
        target = next(o for o in self.scene.objects if o.role == "target")
        in_bottle = self._trapped(bottle, points, speeds)
        in_target = self._trapped(target, points, speeds) & ~self._inside(bottle, points)
        self._resting_rides = [self._ride(vessel, self._particle_ids[trapped])
                               for vessel, trapped in ((bottle, in_bottle), (target, in_target))]
        for ride in self._resting_rides:
            ride.start(self.data)

    def release_liquid(self) -> None:
        """Simulate the liquid again from where the rides carried it (nothing happens when none rides)."""
        self._require_reset()
        for ride in (self._liquid_ride, *self._resting_rides):
            ride.stop(self.data)
        self._resting_rides = []

    def instability(self) -> str | None:
        """Why the simulation is unstable (NaN, exploding velocities, MuJoCo warnings), or None when it is fine."""
        d = self.data
        if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
            return "non-finite state (NaN or inf in qpos/qvel)"
        # Linear speeds of free bodies (m/s); small spheres may legitimately spin fast, so angular dofs only count
        # when they are far beyond anything physical.
        linear = np.abs(d.qvel[self._free_linear_dofs]) if self._free_linear_dofs.size else np.zeros(1)
        limit = self.config.metrics.unstable_velocity
        if float(linear.max()) > limit:
            return f"linear velocity {float(linear.max()):.1f} m/s exceeds metrics.unstable_velocity ({limit})"
        if float(np.max(np.abs(d.qvel))) > 20 * limit:
            return f"joint velocity {float(np.max(np.abs(d.qvel))):.1f} exceeds 20 x metrics.unstable_velocity"
        for warning in (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS,
                        mujoco.mjtWarning.mjWARN_BADQVEL):
            if d.warning[warning].number > 0:
                return f"MuJoCo warning {warning.name}"
        return None

    def hold_bottle_kinematically(self, active: bool) -> None:
        """Weld the bottle to the `bottle_mocap` body (for scripted checks); move it with `set_bottle_mocap`."""
        self._require_reset()
        bottle = self.model.body(self.scene.objects[0].name).id
        mocap_body = self.model.body(BOTTLE_MOCAP)
        mid = self.model.body_mocapid[mocap_body.id]
        self.data.mocap_pos[mid] = self.data.xpos[bottle]
        self.data.mocap_quat[mid] = self.data.xquat[bottle]
        self.data.eq_active[self.model.equality(BOTTLE_WELD).id] = int(active)

    def set_bottle_mocap(self, position: np.ndarray, quat_wxyz: np.ndarray) -> None:
        mid = self.model.body_mocapid[self.model.body(BOTTLE_MOCAP).id]
        self.data.mocap_pos[mid] = position
        self.data.mocap_quat[mid] = quat_wxyz

    # ------------------------------------------------------------------ rendering
    def _renderer(self, width: int, height: int) -> SceneRenderer:
        key = (width, height)
        if key not in self._renderers:
            with gl.creating_context():
                self._renderers[key] = SceneRenderer(self.model, height=height, width=width)
        return self._renderers[key]

    def camera_intrinsics(self, camera: str) -> CameraIntrinsics:
        cam = self._camera(camera)
        w, h = self.config.camera.width, self.config.camera.height
        return CameraIntrinsics.from_fovy(float(self.model.cam_fovy[cam]), w, h)

    def camera_pose(self, camera: str) -> np.ndarray:
        """4x4 world_from_camera (MuJoCo camera axes: x right, y up, looking along -z)."""
        cam = self._camera(camera)
        pose = np.eye(4)
        pose[:3, :3] = self.data.cam_xmat[cam].reshape(3, 3)
        pose[:3, 3] = self.data.cam_xpos[cam]
        return pose

    def _camera(self, camera: str) -> int:
        self._require_reset()
        if camera not in self.scene.cameras:
            raise SceneConfigError(f"unknown camera '{camera}'; this scene has {self.scene.cameras}")
        return self.model.camera(camera).id

    def render(self, camera: str | None = None, rgb: bool = True, depth: bool = True,
               labels: bool = True) -> Frame:
        """Render the requested images from `camera` (default: the scene camera). Only what is asked is drawn."""
        camera = camera or self.config.camera.name
        cam = self._camera(camera)
        intr = self.camera_intrinsics(camera)
        frame = Frame(camera, self.time, intr, self.camera_pose(camera))
        r = self._renderer(intr.width, intr.height)
        self._show_riders()
        r.update_scene(self.data, camera=cam)
        if rgb:
            frame.rgb = r.render().copy()
        if depth:
            r.enable_depth_rendering()
            frame.depth = r.render().astype(np.float32)
            r.disable_depth_rendering()
        if labels:
            r.enable_segmentation_rendering()
            seg = r.render()
            r.disable_segmentation_rendering()
            frame.labels = self._labels_from_segmentation(seg)
        return frame

    def _labels_from_segmentation(self, seg: np.ndarray) -> GroundTruthLabels:
        objid, objtype = seg[..., 0], seg[..., 1]
        is_geom = (objtype == int(mujoco.mjtObj.mjOBJ_GEOM)) & (objid >= 0)
        idx = np.where(is_geom, objid, self.model.ngeom)  # the extra last table entry is background
        instance_map = self._geom_instance[idx]
        affordance_map = self._geom_affordance[idx]
        boxes, ids = [], []
        for obj in self.scene.objects:
            rows, cols = np.nonzero(instance_map == obj.instance_id)
            if rows.size >= MIN_BOX_PIXELS:
                boxes.append([cols.min(), rows.min(), cols.max() + 1, rows.max() + 1])
                ids.append(obj.instance_id)
        ids_arr = np.asarray(ids, dtype=np.int64)
        return GroundTruthLabels(
            instance_map=instance_map.astype(np.int32),
            affordance_map=affordance_map.astype(np.uint8),
            instance_classes=self._instance_classes.copy(),
            instance_names=[o.name for o in self.scene.objects],
            boxes=np.asarray(boxes, dtype=np.float32).reshape(-1, 4),
            box_instance_ids=ids_arr,
            box_classes=self._instance_classes[ids_arr] if ids else np.zeros(0, dtype=np.int64),
            geom_id_map=np.where(is_geom, objid, -1).astype(np.int32),
        )

    # ------------------------------------------------------------------ task metrics
    def particle_positions(self) -> np.ndarray:
        """World positions (m) of the liquid particles, (N, 3)."""
        self._require_reset()
        self._show_riders()
        return self.data.xpos[self._particle_ids].copy()

    def _show_riders(self) -> None:
        for ride in self._active_rides():
            ride.show(self.data)

    def particle_speeds(self) -> np.ndarray:
        """Linear speed (m/s, world frame) of each liquid particle, (N,)."""
        self._require_reset()
        speeds = np.linalg.norm(self.data.qvel[self._particle_linear_dofs], axis=1)
        for ride in self._active_rides():  # asleep, their own velocities are zero
            speeds[self._particle_index[ride.particle_bodies]] = np.linalg.norm(ride.velocities(self.data), axis=1)
        return speeds

    def _particles_landed(self) -> np.ndarray:
        """(N,) bool: the particle touches a geom that is neither a particle nor part of the bottle (the contacts of
        the last step)."""
        landed = np.zeros(len(self._particle_ids), dtype=bool)
        ncon = self.data.ncon
        if ncon:
            pairs = self.data.contact.geom[:ncon]
            for a, b in (pairs.T, pairs[:, ::-1].T):
                hit = (self._geom_particle[a] >= 0) & self._geom_lands[b]
                landed[self._geom_particle[a[hit]]] = True
        return landed

    def _inside(self, obj: ObjectInstance, points: np.ndarray) -> np.ndarray:
        """(N,) bool: the world points lie inside the object's inner volume (its wall's polygon at their height,
        between its floor, less a particle radius, and its rim)."""
        body = self.model.body(obj.name).id
        rot = self.data.xmat[body].reshape(3, 3)
        local = (points - self.data.xpos[body]) @ rot
        return obj.geometry.inner.contains(local, below_floor=self.config.liquid.particle_radius)

    def _trapped(self, obj: ObjectInstance, points: np.ndarray, speeds: np.ndarray) -> np.ndarray:
        """(N,) bool: the points lie inside the object's inner volume and, moving at `speeds` (m/s), could not
        rise to its rim (v^2 / 2g short of the height left): contacts with its wall and floor do not add energy."""
        body = self.model.body(obj.name).id
        height = (points - self.data.xpos[body]) @ self.data.xmat[body].reshape(3, 3)[:, 2]
        rise = speeds ** 2 / (2.0 * float(np.linalg.norm(self.model.opt.gravity)))
        return self._inside(obj, points) & (height + rise < obj.geometry.inner.rim_z)

    def liquid_metrics(self) -> LiquidMetrics:
        """Poured, spilled, in-flight and remaining fractions of the liquid, the bottle's tilt and the stability
        check."""
        self._require_reset()
        points = self.particle_positions()
        n = max(len(points), 1)
        target = next(o for o in self.scene.objects if o.role == "target")
        bottle = self.scene.objects[0]
        # A particle still in the bottle is not poured, even while the bottle is above (or in) the container.
        in_bottle = self._inside(bottle, points)
        in_target = self._inside(target, points) & ~in_bottle
        bottle_z = self.data.xmat[self.model.body(bottle.name).id].reshape(3, 3)[:, 2]
        tilt = float(np.arccos(np.clip(bottle_z[2], -1.0, 1.0)))
        outside = ~(in_bottle | in_target)
        in_flight = (outside & (self.particle_speeds() > self.config.metrics.in_flight_speed)
                     & ~self._particles_landed())
        n_poured, n_bottle, n_flight = int(in_target.sum()), int(in_bottle.sum()), int(in_flight.sum())
        return LiquidMetrics(
            poured_fraction=n_poured / n,
            spilled_fraction=(len(points) - n_poured - n_bottle - n_flight) / n,
            in_bottle_fraction=n_bottle / n,
            bottle_upright=tilt <= self.config.metrics.bottle_upright_max_tilt,
            bottle_tilt=tilt,
            unstable=self.instability(),
            in_flight_fraction=n_flight / n,
        )
