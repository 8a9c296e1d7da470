"""The free-space motions of one pick-and-pour, planned and timed: what the sequencer asks of the planner.

`FreeSpacePlanner` plans against the differential IK's model as the IK sees it at that moment (the obstacles it
has not dropped, the held bottle while it carries one), seeds OMPL with the YAML's seed plus the number of
planning calls made so far in the episode (the same episode plans the same paths), and times each path under the
joint speed limits it is given (what the position actuators sustain, `planning.velocity_headroom` of it) and the
YAML's acceleration and jerk limits, sampled at the control period.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import mink
import numpy as np

from control.ik import DifferentialIK
from control.planning.collision import ArmCollisionChecker, Upright, ik_arm_geoms
from control.planning.errors import OffTheLine
from control.planning.goals import goal_configurations
from control.planning.params import PlanningParams
from control.planning.path import JointPath
from control.planning.planner import JointSpacePlanner
from control.planning.trajectory import JointLimits, JointTrajectory, time_parameterise


@dataclass(frozen=True)
class PlannedMotion:
    """What one planned free-space motion was: its name (approach, descend, back_off, return), what found its path
    ("direct": the straight joint segment was clear; else the OMPL planner), the wall-clock planning time (s),
    the collision checks it cost, the path's joint-space length (rad) and waypoints, and the timed trajectory's
    duration (s, simulated)."""

    motion: str
    planner: str
    planning_time_s: float
    checks: int
    path_length_rad: float
    waypoints: int
    duration_s: float

    def to_dict(self) -> dict[str, Any]:
        return {"motion": self.motion, "planner": self.planner, "planning_time_s": round(self.planning_time_s, 4),
                "checks": self.checks, "path_length_rad": round(self.path_length_rad, 4),
                "waypoints": self.waypoints, "duration_s": round(self.duration_s, 3)}

    @staticmethod
    def from_dict(raw: dict[str, Any]) -> "PlannedMotion":
        return PlannedMotion(**raw)

    def describe(self) -> str:
        """One line for a summary: the motion, what found its path, its size, duration and planning time."""
        return (f"planned {self.motion:<14s} {self.planner}, {self.waypoints} waypoints, {self.path_length_rad:.2f} "
                f"rad, {self.duration_s:.2f} s, planned in {1000 * self.planning_time_s:.0f} ms")


@dataclass(frozen=True)
class TimedPath:
    """A planned path, its trajectory and its record."""

    path: JointPath
    trajectory: JointTrajectory
    record: PlannedMotion


class FreeSpacePlanner:
    """Plans the free-space motions of one episode on `ik`'s model (see the module's docstring); its trajectories
    keep within `velocity_limits` (rad/s per arm joint; default the IK's)."""

    def __init__(self, ik: DifferentialIK, params: PlanningParams, control_dt: float, rotation_tolerance: float,
                 velocity_limits: np.ndarray | None = None):
        self.ik, self.params = ik, params
        self.control_dt, self.rotation_tolerance = float(control_dt), float(rotation_tolerance)
        self.checker = ArmCollisionChecker(ik.model, ik_arm_geoms(ik), params.clearance, params.proximal_clearance,
                                           params.joint_margin)
        velocity = ik.velocity_limits if velocity_limits is None else np.asarray(velocity_limits, dtype=float)
        self.limits = JointLimits(velocity, np.asarray(params.max_acceleration),
                                  np.asarray(params.max_jerk))
        self.calls = 0  # planning calls so far: each one's OMPL seed is params.seed plus this

    def _watch_now(self, upright: Upright | None = None) -> None:
        self.checker.geoms = ik_arm_geoms(self.ik)
        self.checker.upright = upright

    def plan(self, motion: str, start: np.ndarray, goals: Sequence[np.ndarray],
             upright: Upright | None = None) -> TimedPath:
        """A timed collision-free path from `start` to one of `goals` (rad), keeping a held bottle within
        `upright`'s tilt when given. Raises `control.planning.PlanningError`."""
        self._watch_now(upright)
        seed = self.params.seed + self.calls
        self.calls += 1
        path = JointSpacePlanner(self.checker, self.params).plan(start, goals, seed)
        trajectory = time_parameterise(path, self.limits, self.control_dt)
        record = PlannedMotion(motion, path.planner, path.planning_time, path.checks, path.length,
                               len(path.waypoints), trajectory.duration)
        return TimedPath(path, trajectory, record)

    def plan_line(self, motion: str, start: np.ndarray, goal: np.ndarray) -> TimedPath:
        """The straight joint segment from `start` to `goal` (rad), timed, when it is clear and keeps the tool
        within `params.line_tolerance` (m) of the straight line between its two ends at every sample (a short
        move between two nearby configurations, whose tool path the planner's obstacles alone would not keep
        where the differential IK's line runs). Raises `control.planning.PlanningError` (`OffTheLine` when
        only a detour or a bowed tool path is found)."""
        timed = self.plan(motion, start, [goal])
        if timed.path.planner != "direct":
            raise OffTheLine(f"{motion}: the straight joint segment is blocked")
        ends = [self.ik.tool_pose(q).translation() for q in (start, goal)]
        axis = ends[1] - ends[0]
        axis = axis / max(float(np.linalg.norm(axis)), 1e-12)
        worst = 0.0
        for q in timed.trajectory.positions:
            off = self.ik.tool_pose(q).translation() - ends[0]
            worst = max(worst, float(np.linalg.norm(off - np.dot(off, axis) * axis)))
        if worst > self.params.line_tolerance:
            raise OffTheLine(f"{motion}: the tool strays {worst * 1000:.1f} mm from the straight line")
        return timed

    def goal_configurations(self, pose: mink.SE3, nominal: np.ndarray) -> list[np.ndarray]:
        """Clear configurations for the tool at `pose` from several IK seeds around `nominal` (rad), as
        `control.planning.goal_configurations` finds them; its random seeds follow the planning calls'."""
        self._watch_now()
        rng = np.random.default_rng(self.params.seed + self.calls)
        self.calls += 1
        return goal_configurations(self.ik, pose, nominal, self.checker, self.params, rng, self.rotation_tolerance)
