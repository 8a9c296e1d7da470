"""The arm's moves in joint space: along a planned, timed path when a free-space planner is given
(`control.planning.FreeSpacePlanner`), else the skills' minimum-jerk joint line (or a caller's unplanned move)."""

from __future__ import annotations

from typing import Callable

import numpy as np

from control.planning import FreeSpacePlanner, PlannedMotion, PlanningError, TimedPath, Upright
from control.skills import SkillResult, Skills


class JointMoves:
    """Joint-space moves on `skills`, planned by `planner` (None: never planned). `records` lists the planned
    motions that ran, in order; `warn(text)` hears of a motion that found no path at run time and moved
    unplanned."""

    def __init__(self, skills: Skills, planner: FreeSpacePlanner | None = None,
                 warn: Callable[[str], None] = lambda text: None):
        self.skills, self.planner, self.warn = skills, planner, warn
        self.records: list[PlannedMotion] = []

    def move(self, motion: str, q_goal: np.ndarray, timed: TimedPath | None = None, upright: Upright | None = None,
             unplanned: Callable[[], SkillResult] | None = None) -> tuple[SkillResult, bool]:
        """To `q_goal` (rad): with a planner along a planned, timed path (`timed` when it starts where the arm is
        commanded now, else one planned now, keeping a held bottle within `upright`); without one `unplanned`
        (default: the minimum-jerk joint line), which also runs when no path is found now (what ran before the
        planner: the arm got here along it, or the plan's check passed it). The result, and whether it ran
        planned."""
        sk = self.skills
        unplanned = unplanned or (lambda: sk.move_joints(q_goal))
        if self.planner is None:
            return unplanned(), False
        if timed is None or not np.allclose(timed.path.start, sk.q_cmd, rtol=0.0, atol=1e-9):
            try:
                timed = self.planner.plan(motion, sk.q_cmd, [q_goal], upright)
            except PlanningError as err:
                self.warn(f"{motion}: not planned ({err.detail}), moved unplanned")
                return unplanned(), False
        return self._follow(timed), True

    def move_straight(self, motion: str, q_goal: np.ndarray, line: Callable[[], SkillResult]) -> SkillResult:
        """To `q_goal` (rad) along a timed straight joint segment whose tool keeps to the straight line
        (`FreeSpacePlanner.plan_line`); `line` (the differential IK's straight tool line) without a planner or
        when the segment is blocked or bows off the line."""
        if self.planner is None:
            return line()
        try:
            timed = self.planner.plan_line(motion, self.skills.q_cmd, q_goal)
        except PlanningError:
            return line()
        return self._follow(timed)

    def _follow(self, timed: TimedPath) -> SkillResult:
        sk = self.skills
        self.records.append(timed.record)
        trajectory = timed.trajectory
        return sk.follow_joints(trajectory.positions, settle=self.planner.params.settle_time,
                                accelerations=trajectory.accelerations)
