"""`KitchenSim`: reset a seeded task scene, step it, render what a camera sees with pixel-perfect labels, and
measure where the liquid went.

Frames: world z is up. Cameras follow MuJoCo's convention: x right, y up, looking along -z (Rerun's RUB); depth is
metric distance along the optical axis. Pixel (u, v) = (column, row), pixel centres at integer coordinates.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping

import mujoco
import numpy as np

from sim import gl
from sim.camera import CameraIntrinsics, Frame
from sim.config import SceneConfigError, TaskConfig
from sim.families import FamilySet
from sim.kitchen import (BOTTLE_MOCAP, BOTTLE_WELD, WRIST_CAMERA, BuiltScene, ObjectInstance, build_scene,
                         shifted_placement)
from sim.labels import GroundTruthLabels, LabelTables
from sim.liquid import Liquid, LiquidMetrics
from sim.rendering import SceneRenderer

__all__ = ["CameraIntrinsics", "Frame", "GroundTruthLabels", "KitchenSim", "LiquidMetrics"]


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
    def reset(self, seed: int, target: str | None = None, distractor_count: int | None = None,
              tool: str | None = None) -> BuiltScene:
        """Build the scene for `seed`, put the robot at home with the gripper open, and let the liquid settle.
        `tool`: a tool class the scene holds within reach (the put-away task's; `build_scene`)."""
        rng = np.random.default_rng(seed)
        target = target if target is not None else self._default_target
        n = distractor_count if distractor_count is not None else self._default_distractors
        self.scene = build_scene(self.config, rng, target=target, distractor_count=n, family_set=self.family_set,
                                 families=self.families, tool=tool)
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
        self._liquid = Liquid(m, self.config, self.scene.objects, self.scene.particle_bodies)
        self._particle_ids = self._liquid.particle_ids
        free = np.nonzero(m.jnt_type == mujoco.mjtJoint.mjJNT_FREE)[0]
        self._free_linear_dofs = (m.jnt_dofadr[free][:, None] + np.arange(3)).ravel()
        self._labels = LabelTables(m, self.scene.objects)
        home = np.asarray(self.config.robot.home_qpos)
        self.data.qpos[self._arm_qpos] = home[:7]
        self.data.qpos[self._finger_qpos] = home[7:]
        self.set_control(home[:7], self.config.robot.finger_open_width)
        mujoco.mj_forward(m, self.data)
        settle_steps = int(round(self.config.liquid.settle_time / m.opt.timestep))
        self.step(settle_steps)
        return self.scene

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
        rides = self._liquid.active_rides()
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

    @property
    def liquid_rides(self) -> bool:
        """Whether some of the liquid is carried rigidly with a vessel (`ride_liquid`, `rest_liquid`) instead of
        simulated."""
        self._require_reset()
        return bool(self._liquid.active_rides())

    def ride_liquid(self, max_tilt: float | None = None) -> None:
        """Carry the liquid rigidly with the bottle from now on (`sim.liquid_ride`): for while it is held upright
        and nothing can make it flow. The physics then costs about what the arm's does. The ride ends by itself
        when the bottle tilts beyond `max_tilt` (rad; default `metrics.bottle_upright_max_tilt`); a ride under
        way carries on with the new limit."""
        self._require_reset()
        self._liquid.ride(self.data, max_tilt)

    def rest_liquid(self) -> None:
        """Carry the liquid that can no longer leave its vessel rigidly with it from now on, for after the pour:
        the particles inside the target container, and those inside the bottle while it stands upright, that are
        too slow to climb over its rim (`sim.liquid.Liquid.rest`); the rest is simulated. Each call starts afresh
        from the state of now (what has settled since the last is carried too)."""
        self._require_reset()
        self._liquid.rest(self.data)

    def release_liquid(self) -> None:
        """Simulate the liquid again from where the rides carried it (nothing happens when none rides)."""
        self._require_reset()
        self._liquid.release(self.data)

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
        self._liquid.show(self.data)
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
            frame.labels = self._labels.labels(seg)
        return frame

    # ------------------------------------------------------------------ task metrics
    def particle_positions(self) -> np.ndarray:
        """World positions (m) of the liquid particles, (N, 3)."""
        self._require_reset()
        return self._liquid.positions(self.data)

    def particle_speeds(self) -> np.ndarray:
        """Linear speed (m/s, world frame) of each liquid particle, (N,)."""
        self._require_reset()
        return self._liquid.speeds(self.data)

    def liquid_metrics(self) -> LiquidMetrics:
        """Poured, spilled, in-flight and remaining fractions of the liquid, the bottle's tilt and the stability
        check."""
        self._require_reset()
        return self._liquid.metrics(self.data, self.instability)
