"""mink differential IK on the Franka's tool frame, over the reduced kinematic model of ``control.ik_model``.

Collision avoidance (mink.CollisionAvoidanceLimit) keeps the hand, the fingers and the carried bottle off the
counter, the cabinets and the containers.
"""

from __future__ import annotations

import time
from ctypes import c_int
from dataclasses import dataclass, field
from typing import Annotated, Sequence

import daqp
import mink
import mujoco
import numpy as np
from mink.solve_ik import _compute_qp_objective  # mink is pinned (pyproject.toml): the QP is built as it builds it

from control.collision_limit import BoxCulledCollisionLimit
from control.franka import FrankaSpec
from control.ik_model import CARRIED_GEOM, OBSTACLE_PREFIX
from strict_config import Ordered, Positive, Signed


@dataclass(frozen=True)
class IKParams:
    """The differential IK's tuning; its one owner is the scene YAML's `ik:` section.

    position_cost / orientation_cost / lm_damping: the tool frame task's weights (per m, per rad) and its
    Levenberg-Marquardt damping; posture_cost: weight of the posture task; damping: the QP's velocity damping;
    min_distance / detection_distance: the collision-avoidance limit's minimum gap and the range at which it
    starts to act (m), collision_gain its gain; environment_box: (low corner, high corner), world m: the scene
    geoms whose bounding sphere reaches into it are the IK's obstacles; actuator_speed_headroom: the share of
    the speed the position actuators can sustain that the IK may ask of a joint (`control.servo`); solve_*: the
    static solve's integration step (s), iteration limit and the tolerances (m, rad) within which it has converged
    (the plans' IK checks and rehearsals).
    """

    position_cost: float
    orientation_cost: float
    lm_damping: float
    posture_cost: float
    damping: float
    min_distance: float
    detection_distance: float
    collision_gain: float
    environment_box: Annotated[tuple[tuple[float, float, float], tuple[float, float, float]], Signed, Ordered]
    actuator_speed_headroom: float
    solve_step: Annotated[float, Positive]
    solve_max_iterations: Annotated[int, Positive]
    solve_position_tolerance: Annotated[float, Positive]
    solve_rotation_tolerance: Annotated[float, Positive]

    def __post_init__(self):
        box = self.environment_box
        if len(box) != 2 or any(len(c) != 3 for c in box) or any(lo >= hi for lo, hi in zip(*box)):
            raise ValueError(f"ik.environment_box must be [[x, y, z] low, [x, y, z] high], low < high; got {box}")


@dataclass
class IKReport:
    """Result of a static IK solve: converged within tolerance, final arm q, residual errors (m, rad)."""

    converged: bool
    q: np.ndarray
    position_error: float
    rotation_error: float
    iterations: int


@dataclass
class IKTimer:
    """Wall-clock cost of IK steps (s)."""

    samples: list[float] = field(default_factory=list)

    def summary(self) -> dict[str, float]:
        a = np.asarray(self.samples) if self.samples else np.zeros(1)
        return {"mean_ms": float(a.mean() * 1e3), "p95_ms": float(np.percentile(a, 95) * 1e3),
                "max_ms": float(a.max() * 1e3), "count": float(len(self.samples))}


def pose_error(a: mink.SE3, b: mink.SE3) -> tuple[float, float]:
    """Position (m) and rotation (rad) distance between two poses."""
    dp = float(np.linalg.norm(a.translation() - b.translation()))
    dr = float(np.linalg.norm((a.rotation().inverse() @ b.rotation()).log()))
    return dp, dr


class DifferentialIK:
    """One QP per control step: FrameTask on the tool site + PostureTask, under joint position, velocity and
    collision-avoidance limits. The IK keeps its own configuration (the commanded trajectory), which is what the
    joint servo tracks.
    """

    def __init__(self, model: mujoco.MjModel, params: IKParams, franka: FrankaSpec,
                 q0: np.ndarray | None = None, collision: bool = True, solver: str = "daqp",
                 velocity_limits: np.ndarray | None = None):
        self.model = model
        self.params = params
        self.franka = franka
        self.solver = solver
        self.configuration = mink.Configuration(model, q0)
        self.frame_task = mink.FrameTask(franka.tool_site, "site", position_cost=params.position_cost,
                                         orientation_cost=params.orientation_cost, lm_damping=params.lm_damping)
        self.posture_task = mink.PostureTask(model, cost=params.posture_cost)
        self.posture_task.set_target(self.configuration.q if q0 is None else q0)
        # Default: the Franka's datasheet joint speed limits; pass lower ones (e.g. what the simulated actuators
        # can sustain, control.servo.actuator_velocity_limits) to keep the commanded motion trackable.
        vmax = franka.velocity_limits if velocity_limits is None else velocity_limits
        self.velocity_limits = np.asarray(vmax, dtype=float)  # rad/s per arm joint: what the IK may ask
        self.velocity_limit = mink.VelocityLimit(model, {j: float(v) for j, v in zip(franka.arm_joints, vmax)})
        self.limits: list[mink.Limit] = [mink.ConfigurationLimit(model), self.velocity_limit]
        self._tasks = [self.frame_task, self.posture_task]
        self._velocity_rows: dict[float, mink.Constraint] = {}  # the velocity limit's rows per dt (constant)
        self._collision_free = self._collision_carry = None
        self.carrying = False
        if collision:
            hand = self._robot_geoms()
            env = self._environment_geoms()
            carried = [model.geom(CARRIED_GEOM).id]
            self._collision_kw = dict(minimum_distance_from_collisions=params.min_distance,
                                      collision_detection_distance=params.detection_distance,
                                      gain=params.collision_gain)
            self._hand, self._carried = hand, carried
            self._make_collision_limits(env)
        self.timer = IKTimer()
        self._tool_id = model.site(franka.tool_site).id

    # ------------------------------------------------------------------ geoms
    def _robot_geoms(self) -> list[int]:
        m = self.model
        bodies = {m.body(self.franka.hand_body).id, *(m.body(b).id for b in self.franka.finger_bodies)}
        arm_links = {m.body(self.franka.link_prefix + f"link{i}").id for i in (4, 5, 6)}
        out = []
        for g in range(m.ngeom):
            if m.geom_contype[g] == 0 or m.geom(g).name == CARRIED_GEOM:
                continue
            b = int(m.geom_bodyid[g])
            if b in bodies or b in arm_links:
                out.append(g)
        # Fingers: keep the tip capsules and the base boxes (the rest lie between them).
        fingers = {m.body(b).id for b in self.franka.finger_bodies}
        finger_geoms = [g for g in out if int(m.geom_bodyid[g]) in fingers]
        keep_f = [g for g in finger_geoms if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX
                  or abs(m.geom_pos[g][2] - 0.0875) < 1e-3]
        return [g for g in out if g not in finger_geoms] + keep_f

    def _environment_geoms(self) -> list[int]:
        m, d = self.model, mujoco.MjData(self.model)
        mujoco.mj_forward(m, d)
        lo, hi = (np.asarray(c) for c in self.params.environment_box)
        robot = m.body(self.franka.base_body).id
        out = []
        for g in range(m.ngeom):
            if m.geom_conaffinity[g] == 0 or m.geom_bodyid[g] == 0 and m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
                continue
            b = int(m.geom_bodyid[g])
            base_links = (robot, m.body(self.franka.link_prefix + "link1").id)
            if m.body_rootid[b] == m.body_rootid[robot] and b != 0 and b not in base_links:
                continue
            if m.geom(g).name.startswith(OBSTACLE_PREFIX):
                out.append(g)
                continue
            p, r = d.geom_xpos[g], m.geom_rbound[g]
            if r > 0 and np.all(p + r >= lo) and np.all(p - r <= hi):
                out.append(g)
        return out

    def _make_collision_limits(self, env: list[int]) -> None:
        self._env = env
        self._carry_pairs = [(self._hand + self._carried, env)]
        self._collision_free = BoxCulledCollisionLimit(self.model, [(self._hand, env)], **self._collision_kw)
        self._collision_carry = BoxCulledCollisionLimit(self.model, self._carry_pairs, **self._collision_kw)

    @property
    def robot_geoms(self) -> list[int]:
        """The geoms the collision limit keeps off the scene (links 4-7 and the fingers; the held bottle apart);
        empty without collision avoidance."""
        return list(self._hand) if self._collision_free is not None else []

    @property
    def environment_geoms(self) -> list[int]:
        """The geoms the collision limit avoids now (the kitchen near the counter, the obstacles not dropped)."""
        return list(self._env) if self._collision_free is not None else []

    @property
    def carried_geom(self) -> int | None:
        """The held bottle's geom id while carrying, else None."""
        return self.model.geom(CARRIED_GEOM).id if self.carrying else None

    def drop_obstacles(self, indices: Sequence[int]) -> None:
        """Stop avoiding the obstacles of these indices (of the tuple the IK model was built from) from now on."""
        if self._collision_free is None:
            return
        dropped = {self.model.geom(f"{OBSTACLE_PREFIX}{i}").id for i in indices}
        self._make_collision_limits([g for g in self._env if g not in dropped])

    def clearance(self, q: np.ndarray, distmax: float = 0.05) -> float:
        """The smallest distance (m, capped at `distmax`) between the hand's geoms and everything the IK avoids,
        with the arm at `q`: negative where they overlap. For checking a joint move before it runs."""
        if self._collision_free is None:
            return distmax
        data = self._check_data if hasattr(self, "_check_data") else mujoco.MjData(self.model)
        self._check_data = data
        data.qpos[:] = self.configuration.q
        data.qpos[: len(q)] = q
        mujoco.mj_kinematics(self.model, data)
        fromto = np.zeros(6)
        best = distmax
        for g1, g2 in self._collision_free.geom_id_pairs:
            best = min(best, mujoco.mj_geomDistance(self.model, data, g1, g2, distmax, fromto))
        return float(best)

    def restore_obstacles(self) -> None:
        """Avoid every obstacle of the IK model again (undoes `drop_obstacles`)."""
        if self._collision_free is None:
            return
        self._make_collision_limits(self._environment_geoms())

    def set_minimum_distance(self, distance: float | None) -> None:
        """Keep the hand (and what it carries) `distance` m from every obstacle from now on; None: the IK
        parameters' `min_distance`. A grasp from above closes its fingers nearer the counter than the
        free-space margin allows."""
        if self._collision_free is None:
            return
        self._collision_kw["minimum_distance_from_collisions"] = (self.params.min_distance if distance is None
                                                                  else float(distance))
        self._make_collision_limits(self._env)

    def set_carried_bottle(self, pos_in_hand: np.ndarray, quat_in_hand: np.ndarray, radius: float,
                           half_length: float) -> None:
        """Place the carried-bottle cylinder in the hand (link7) frame and avoid collisions with it from now on."""
        gid = self.model.geom(CARRIED_GEOM).id
        self.model.geom_pos[gid] = pos_in_hand
        self.model.geom_quat[gid] = quat_in_hand
        self.model.geom_size[gid] = [radius, half_length, 0.0]
        self.model.geom_rbound[gid] = float(np.hypot(radius, half_length))
        if self._collision_carry is not None:
            # the limit culls pairs by the geoms' bounding spheres when it is made: make it again for the new size
            self._collision_carry = BoxCulledCollisionLimit(self.model, self._carry_pairs, **self._collision_kw)
        self.carrying = True

    def release_bottle(self) -> None:
        self.carrying = False

    def carried_bottle(self) -> tuple[np.ndarray, np.ndarray, float, float] | None:
        """The carried-bottle cylinder as `set_carried_bottle` took it (position and wxyz quaternion in the hand
        frame, radius and half length, m), or None when not carrying."""
        if not self.carrying:
            return None
        gid = self.model.geom(CARRIED_GEOM).id
        return (self.model.geom_pos[gid].copy(), self.model.geom_quat[gid].copy(),
                float(self.model.geom_size[gid][0]), float(self.model.geom_size[gid][1]))

    # ------------------------------------------------------------------ state
    @property
    def q(self) -> np.ndarray:
        return self.configuration.q.copy()

    def reset(self, q: np.ndarray) -> None:
        self.configuration.update(np.asarray(q, dtype=float).copy())

    def set_posture(self, q: np.ndarray) -> None:
        self.posture_task.set_target(np.asarray(q, dtype=float))

    def tool_pose(self, q: np.ndarray | None = None) -> mink.SE3:
        """World pose of the tool site at the IK configuration (or at `q`, without changing the IK state)."""
        if q is None:
            return self.configuration.get_transform_frame_to_world(self.franka.tool_site, "site")
        cfg = mink.Configuration(self.model, np.asarray(q, dtype=float))
        return cfg.get_transform_frame_to_world(self.franka.tool_site, "site")

    def _active_limits(self) -> list[mink.Limit]:
        col = self._collision_carry if self.carrying else self._collision_free
        return self.limits + ([col] if col is not None else [])

    # ------------------------------------------------------------------ solving
    def _velocity(self, limits: Sequence[mink.Limit], dt: float) -> np.ndarray | None:
        """The tangent velocity (rad/s) of `mink.solve_ik` for the frame and posture tasks under `limits`, or None
        where the QP has no solution. With DAQP the QP is mink's bit for bit (its objective, the limits' rows
        stacked in order) and goes to `daqp.solve` as qpsolvers hands it over, without qpsolvers' problem and
        solution objects; the velocity limit's rows, constant for a dt, are made once. Other solvers go through
        mink."""
        cfg = self.configuration
        if self.solver != "daqp":
            try:
                return mink.solve_ik(cfg, self._tasks, dt, self.solver, damping=self.params.damping, limits=limits)
            except mink.NoSolutionFound:
                return None
        cfg.check_limits(safety_break=False)
        H, c = _compute_qp_objective(cfg, self._tasks, self.params.damping)
        G_parts, h_parts = [], []
        for limit in limits:
            if limit is self.velocity_limit:
                if dt not in self._velocity_rows:
                    self._velocity_rows[dt] = limit.compute_qp_inequalities(cfg, dt)
                rows = self._velocity_rows[dt]
            else:
                rows = limit.compute_qp_inequalities(cfg, dt)
            if not rows.inactive:
                G_parts.append(rows.G)
                h_parts.append(rows.h)
        G = np.vstack(G_parts) if G_parts else np.zeros((0, c.size))
        h = np.hstack(h_parts) if h_parts else np.zeros(0)
        x, _, exitflag, _ = daqp.solve(H, c, G, h, np.full(h.size, -1e30), np.zeros(h.size, dtype=c_int),
                                       primal_start=None)
        return x / dt if exitflag > 0 else None

    def step(self, target: mink.SE3, dt: float) -> np.ndarray:
        """One differential-IK step of duration dt (s) towards `target`; returns the new commanded arm q."""
        t0 = time.perf_counter()
        self.frame_task.set_target(target)
        vel = self._velocity(self._active_limits(), dt)
        if vel is None:
            vel = np.zeros(self.model.nv)
        self.configuration.integrate_inplace(vel, dt)
        self.timer.samples.append(time.perf_counter() - t0)
        return self.q

    def solve(self, target: mink.SE3, collision: bool = True, max_iterations: int | None = None,
              position_tolerance: float | None = None, rotation_tolerance: float | None = None) -> IKReport:
        """Iterate to a static solution for `target` from the current IK configuration (which it updates), in
        steps of `params.solve_step` s, at most `max_iterations` (default `params.solve_max_iterations`), until
        the tool is within `position_tolerance` m and `rotation_tolerance` rad of it (default the params')."""
        p = self.params
        dt = p.solve_step
        max_iterations = p.solve_max_iterations if max_iterations is None else max_iterations
        position_tolerance = p.solve_position_tolerance if position_tolerance is None else position_tolerance
        rotation_tolerance = p.solve_rotation_tolerance if rotation_tolerance is None else rotation_tolerance
        self.frame_task.set_target(target)
        limits = self._active_limits() if collision else self.limits
        dp = dr = np.inf
        for it in range(1, max_iterations + 1):
            vel = self._velocity(limits, dt)
            if vel is None:
                break
            self.configuration.integrate_inplace(vel, dt)
            dp, dr = pose_error(self.tool_pose(), target)
            if dp < position_tolerance and dr < rotation_tolerance:
                return IKReport(True, self.q, dp, dr, it)
        return IKReport(False, self.q, dp, dr, max_iterations)
