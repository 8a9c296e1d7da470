"""Composable manipulation skills. Each runs the closed control loop (IK at the control rate, joint servo at the
physics rate) and returns a `SkillResult`: ok, or a named `control.outcome.FailureReason`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Protocol

import mink
import mujoco
import numpy as np

from control.franka import FrankaSpec
from control.ik import DifferentialIK, pose_error
from control.motion import HoldMotion, LinearMotion
from control.observer import EpisodeObserver, NullObserver
from control.outcome import FailureReason
from control.robot import RobotInterface
from control.servo import JointServo


class Motion(Protocol):
    duration: float

    def pose(self, t: float) -> mink.SE3: ...


@dataclass
class SkillResult:
    ok: bool
    reason: FailureReason | None = None
    detail: str = ""

    @staticmethod
    def success() -> "SkillResult":
        return SkillResult(True)

    @staticmethod
    def failure(reason: FailureReason | str, detail: str = "") -> "SkillResult":
        """A failed skill; `reason` must name a FailureReason (its value is accepted), anything else raises."""
        return SkillResult(False, FailureReason(reason), detail)


@dataclass
class TrackingStats:
    """Tool tracking errors (m, rad) between the commanded target pose and the measured tool pose, and along the
    planned joint paths (`follow_joints`) the largest joint's error (rad) between the commanded and the measured
    configuration at the end of each control period (summarised only when some were followed: the minimum-jerk
    joint line's are not kept, so that an episode without the planner reports what it always did)."""

    moving_position: list[float] = field(default_factory=list)
    moving_rotation: list[float] = field(default_factory=list)
    rest_position: list[float] = field(default_factory=list)
    rest_rotation: list[float] = field(default_factory=list)
    joint_moving: list[float] = field(default_factory=list)

    def summary(self) -> dict[str, float]:
        def stat(values: list[float], fn) -> float:
            return float(fn(values)) if values else float("nan")

        return {
            "moving_pos_mean_m": stat(self.moving_position, np.mean),
            "moving_pos_max_m": stat(self.moving_position, np.max),
            "moving_rot_max_rad": stat(self.moving_rotation, np.max),
            "rest_pos_mean_m": stat(self.rest_position, np.mean),
            "rest_pos_max_m": stat(self.rest_position, np.max),
            "rest_rot_max_rad": stat(self.rest_rotation, np.max),
        } | ({"joint_moving_mean_rad": stat(self.joint_moving, np.mean),
              "joint_moving_max_rad": stat(self.joint_moving, np.max)} if self.joint_moving else {})


@dataclass(frozen=True)
class SkillParams:
    """The skills' tuning (s, m/s, rad/s, m, rad, ratios); its one owner is the scene YAML's `skills:` section."""

    control_dt: float
    max_speed: float
    max_angular_speed: float
    min_motion_time: float  # s: the shortest straight move, however short its distance
    max_joint_speed: float  # rad/s: the fastest joint's peak speed in a joint-space move
    min_joint_move_time: float  # s: the shortest joint-space move
    settle_time: float
    ik_position_tolerance: float
    ik_rotation_tolerance: float
    close_time: float
    open_time: float
    grasp_min_width_ratio: float
    grasp_max_width_ratio: float


class Skills:
    """Skills over one robot: move along motions, open / close the gripper, check the grasp."""

    def __init__(self, robot: RobotInterface, ik: DifferentialIK, params: SkillParams,
                 franka: FrankaSpec, observer: EpisodeObserver = NullObserver()):
        self.robot, self.ik, self.franka, self.params = robot, ik, franka, params
        self.observer = observer
        self.servo = JointServo(robot, franka)
        m = robot.model
        self._site = m.site(franka.tool_site).id
        self._fingers = [m.body(b).id for b in franka.finger_bodies]
        self._free_body = np.zeros(m.nbody, dtype=bool)  # bodies on a free joint (what a hand can hold)
        jointed = m.body_jntnum > 0
        self._free_body[jointed] = m.jnt_type[m.body_jntadr[jointed]] == mujoco.mjtJoint.mjJNT_FREE
        self.tracking = TrackingStats()
        self.q_cmd = robot.arm_qpos()
        self.ik.reset(self.q_cmd)
        self.expected_width = franka.finger_open_width
        self.widest_width = franka.finger_open_width  # the grasp check's upper end (close_gripper's `widest`)
        self.holding = False  # a grasp is being monitored
        self.monitor: Callable[[], SkillResult | None] | None = None
        self.deadline = float("inf")  # simulated time (s) after which any skill fails with `timeout`

    # ------------------------------------------------------------------ measurements
    def measured_tool_pose(self) -> mink.SE3:
        d = self.robot.data
        return mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(d.site_xmat[self._site].reshape(3, 3)),
                                                      d.site_xpos[self._site].copy())

    def held_body(self) -> int | None:
        """Id of a free body touched by both fingers, or None."""
        m, d = self.robot.model, self.robot.data
        bodies = m.geom_bodyid[d.contact.geom[:d.ncon]]  # (ncon, 2)
        touched: list[set[int]] = []
        for f in self._fingers:
            other = np.concatenate([bodies[bodies[:, 0] == f, 1], bodies[bodies[:, 1] == f, 0]])
            touched.append(set(other[self._free_body[other]].tolist()))
        common = touched[0] & touched[1]
        if not common:
            return None
        # The heaviest common body (the bottle, not a liquid particle).
        return max(common, key=lambda b: float(m.body_mass[b]))

    def grasp_check(self) -> SkillResult:
        """Finger gap within the expected object width band and both fingers on the same free body."""
        w = self.robot.gripper_width()
        lo = self.params.grasp_min_width_ratio * self.expected_width
        hi = self.params.grasp_max_width_ratio * self.widest_width
        if not lo <= w <= hi:
            return SkillResult.failure(FailureReason.GRASP_FAILED, f"finger gap {w * 1000:.1f} mm outside "
                                       f"[{lo * 1000:.1f}, {hi * 1000:.1f}] mm")
        if self.held_body() is None:
            return SkillResult.failure(FailureReason.GRASP_FAILED, "the fingers do not both touch one object")
        return SkillResult.success()

    # ------------------------------------------------------------------ control loop
    def _tick(self, target: mink.SE3, moving: bool | None) -> SkillResult | None:
        """One control period towards `target`; records the tracking error as moving (True), at rest (False) or
        not at all (None, while settling)."""
        dt = self.params.control_dt
        q_next = self.ik.step(target, dt)
        self.servo.track(self.q_cmd, q_next, dt)
        self.q_cmd = q_next
        bad = self.robot.instability()
        if bad is not None:
            return SkillResult.failure(FailureReason.SIM_UNSTABLE, bad)
        if self.robot.data.time > self.deadline:
            return SkillResult.failure(FailureReason.TIMEOUT, f"simulated time {self.robot.data.time:.1f} s past the deadline")
        if moving is not None:
            dp, dr = pose_error(self.measured_tool_pose(), target)
            (self.tracking.moving_position if moving else self.tracking.rest_position).append(dp)
            (self.tracking.moving_rotation if moving else self.tracking.rest_rotation).append(dr)
            self.observer.on_tracking(dp, dr)
        if self.holding and self.monitor is not None:
            return self.monitor()
        return None

    def follow(self, motion: Motion, settle: float | None = None,
               until: Callable[[float], bool] | None = None) -> SkillResult:
        """Track `motion`, then hold its final pose for `settle` s; fail with ik_infeasible when the IK cannot
        reach the final pose. `until(t)` may end the motion early (returns True to stop)."""
        dt = self.params.control_dt
        settle = self.params.settle_time if settle is None else settle
        n_move = int(np.ceil(motion.duration / dt))
        for k in range(1, n_move + 1):
            t = k * dt
            res = self._tick(motion.pose(t), moving=not isinstance(motion, HoldMotion))
            if res is not None:
                return res
            if until is not None and until(t):
                return SkillResult.success()
        goal = motion.pose(motion.duration)
        n_settle = int(round(settle / dt))
        for k in range(n_settle):
            # At rest = the end of the settle period.
            res = self._tick(goal, moving=None if k < n_settle - 1 else False)
            if res is not None:
                return res
        dp, dr = pose_error(self.ik.tool_pose(), goal)
        if dp > self.params.ik_position_tolerance or dr > self.params.ik_rotation_tolerance:
            return SkillResult.failure(FailureReason.IK_INFEASIBLE, f"IK residual {dp * 1000:.1f} mm / {np.degrees(dr):.1f} deg "
                                       "at the end of a motion")
        return SkillResult.success()

    def move_to(self, goal: mink.SE3, max_speed: float | None = None, settle: float | None = None) -> SkillResult:
        """Minimum-jerk straight-line move of the tool from its commanded pose to `goal`."""
        start = self.ik.tool_pose()
        motion = LinearMotion.between(start, goal, max_speed or self.params.max_speed,
                                      self.params.max_angular_speed, self.params.min_motion_time)
        return self.follow(motion, settle)

    def move_joints(self, q_goal: np.ndarray) -> SkillResult:
        """Minimum-jerk joint-space move of the commanded configuration to q_goal (used from the home pose), its
        fastest joint's peak speed within `params.max_joint_speed`, lasting at least `params.min_joint_move_time`."""
        from control.motion import MIN_JERK_PEAK, min_jerk

        q0 = self.q_cmd.copy()
        duration = max(MIN_JERK_PEAK * float(np.max(np.abs(q_goal - q0))) / self.params.max_joint_speed,
                       self.params.min_joint_move_time)
        dt = self.params.control_dt
        s = [min_jerk(k * dt / duration) for k in range(int(np.ceil(duration / dt)) + 1)]
        return self.follow_joints(q0 + np.outer(s, q_goal - q0), joint_error=False)

    def follow_joints(self, positions: np.ndarray, settle: float | None = None,
                      joint_error: bool = True, accelerations: np.ndarray | None = None) -> SkillResult:
        """Track joint positions (n, 7) rad sampled one control period apart, the first being the commanded
        configuration (a time-parameterised planned path, `control.planning`), then hold for `settle` s;
        `joint_error`: keep the joint tracking error in `tracking`. `accelerations` (n, 7) rad/s^2: the
        trajectory's at the samples, whose inertia torque the servo feeds forward (the mean of a period's two
        ends over it)."""
        dt = self.params.control_dt
        positions = np.asarray(positions, dtype=float)
        mean_acc = None if accelerations is None else 0.5 * (accelerations[:-1] + accelerations[1:])
        for k, q_next in enumerate(positions[1:]):
            self.servo.track(self.q_cmd, q_next, dt, None if mean_acc is None else mean_acc[k])
            self.q_cmd = q_next
            if joint_error:
                self.tracking.joint_moving.append(float(np.max(np.abs(self.robot.arm_qpos() - q_next))))
            bad = self.robot.instability()
            if bad is not None:
                return SkillResult.failure(FailureReason.SIM_UNSTABLE, bad)
        self.ik.reset(self.q_cmd)
        return self.hold(self.params.settle_time if settle is None else settle)

    def hold(self, duration: float, until: Callable[[float], bool] | None = None) -> SkillResult:
        """Keep the commanded pose for `duration` s (or until `until(t)` says stop)."""
        return self.follow(HoldMotion(self.ik.tool_pose(), duration), settle=0.0, until=until)

    # ------------------------------------------------------------------ gripper
    def open_gripper(self) -> SkillResult:
        self.holding = False
        self.servo.gripper_width = self.franka.finger_open_width
        return self.hold(self.params.open_time)

    def close_gripper(self, expected_width: float, widest: float | None = None) -> SkillResult:
        """Close on an object of `expected_width` m (or of a width between it and `widest`, when its width is
        known only that well) and check the grasp (finger gap and contacts)."""
        self.expected_width = expected_width
        self.widest_width = expected_width if widest is None else max(widest, expected_width)
        self.servo.gripper_width = 0.0
        res = self.hold(self.params.close_time)
        if not res.ok:
            return res
        res = self.grasp_check()
        if res.ok:
            self.holding = True
        return res

    def slip_monitor(self) -> SkillResult | None:
        """While carrying: fail with grasp_slipped when the grasp check stops passing."""
        res = self.grasp_check()
        return None if res.ok else SkillResult.failure(FailureReason.GRASP_SLIPPED, res.detail)
