"""What the arm does in each phase of a plan, through the skills: every action returns a `SkillResult`.

The phase loop (`control.sequencer.PickAndPour`) decides which action runs when, and looks and plans again
between them; a test may hand it actions of its own (any object with these methods).
"""

from __future__ import annotations

from typing import Protocol

import mink
import numpy as np

from control.candidates import carry_in_ik
from control.franka import FrankaSpec
from control.ik import DifferentialIK
from control.joint_moves import JointMoves
from control.outcome import FailureReason
from control.plan import PourPlan
from control.planning import Upright
from control.sequencer_params import SequencerParams
from control.skills import SkillResult, Skills
from control.targets import BottleLike


class Actions(Protocol):
    """The phase loop's view of the arm's actions (`PhaseActions` is the real one)."""

    def to_approach_start(self, plan: PourPlan) -> SkillResult: ...
    def to_pregrasp_high(self, plan: PourPlan) -> SkillResult: ...
    def close_in(self, plan: PourPlan) -> SkillResult: ...
    def grasp(self, plan: PourPlan, bottle: BottleLike) -> SkillResult: ...
    def verify(self, plan: PourPlan) -> SkillResult: ...
    def back_off(self, plan: PourPlan, start_q: np.ndarray) -> SkillResult: ...
    def lift(self, plan: PourPlan) -> SkillResult: ...
    def transport(self, plan: PourPlan) -> SkillResult: ...
    def tilt(self, plan: PourPlan) -> SkillResult: ...
    def hold(self) -> SkillResult: ...
    def untilt(self, plan: PourPlan) -> SkillResult: ...
    def back_to_lift(self, plan: PourPlan) -> SkillResult: ...
    def place(self, plan: PourPlan) -> SkillResult: ...
    def retreat(self, plan: PourPlan) -> SkillResult: ...


class PhaseActions:
    """The arm's actions on `skills` (and its IK, whose carried bottle and posture they keep up to date); the
    free-space motions (to the approach, the back-off's return to the start, the return after the pour) in joint
    space through `moves` (default: unplanned)."""

    def __init__(self, skills: Skills, ik: DifferentialIK, params: SequencerParams, franka: FrankaSpec,
                 moves: JointMoves | None = None):
        self.skills, self.ik, self.params, self.franka = skills, ik, params, franka
        self.moves = moves if moves is not None else JointMoves(skills)

    # ------------------------------------------------------------------ picking up
    def to_approach_start(self, plan: PourPlan) -> SkillResult:
        """To the approach's configuration in joint space, then onto its first pose (above the approach line; a
        planned path ends at rest on the configuration, at the pose already)."""
        res, planned = self.moves.move("approach", plan.approach_q, plan.approach_path)
        if not res.ok:
            return res
        if planned:
            self.skills.ik.set_posture(plan.approach_q)
            return res
        return self.to_pregrasp_high(plan)

    def to_pregrasp_high(self, plan: PourPlan) -> SkillResult:
        """Onto the approach's first pose, with the plan's posture (also after a look that planned again)."""
        self.skills.ik.set_posture(plan.approach_q)
        return self.skills.move_to(plan.pregrasp_high)

    def close_in(self, plan: PourPlan) -> SkillResult:
        """Along the approach line to the pregrasp (with a free-space planner, a timed joint segment where its
        tool keeps to the line: `FreeSpacePlanner.plan_line`), then round the bottle to the grasp."""
        sk, p = self.skills, self.params
        line = lambda: sk.move_to(plan.pregrasp, max_speed=p.approach.speed)  # noqa: E731
        if plan.pregrasp_q is None:
            res = line()
        else:
            res = self.moves.move_straight("descend", plan.pregrasp_q, line)
        return res if not res.ok else sk.move_to(plan.grasp, max_speed=p.grasp.speed, settle=p.grasp.settle)

    def grasp(self, plan: PourPlan, bottle: BottleLike) -> SkillResult:
        """Close the fingers on the plan's width; from now on the IK carries `bottle` and the skills watch for a
        slip."""
        sk = self.skills
        res = sk.close_gripper(plan.grasp_width)
        if not res.ok:
            return res
        carry_in_ik(self.ik, self.franka, bottle, plan.mouth_in_tool, plan.base_in_tool)
        sk.monitor = sk.slip_monitor
        return SkillResult.success()

    def verify(self, plan: PourPlan) -> SkillResult:
        """A short lift: the bottle must follow the hand (the fingers still on it at the expected gap)."""
        sk, p = self.skills, self.params
        up = mink.SE3.from_rotation_and_translation(plan.grasp.rotation(),
                                                    plan.grasp.translation() + [0.0, 0.0, p.grasp.verify_lift])
        res = sk.move_to(up, max_speed=p.carry.lift_speed, settle=0.0)
        if res.ok:
            res = sk.grasp_check()
        if not res.ok and res.reason in (FailureReason.GRASP_SLIPPED, FailureReason.GRASP_FAILED):
            return SkillResult.failure(FailureReason.GRASP_FAILED, f"the bottle did not follow the hand ({res.detail})")
        return res

    def back_off(self, plan: PourPlan, start_q: np.ndarray) -> SkillResult:
        """Open the hand, withdraw along the approach to where it began, and return to `start_q` (where the run
        started: out of the scene camera's view of the counter, as at the first look)."""
        sk = self.skills
        sk.monitor = None
        self.ik.release_bottle()
        res = sk.open_gripper()
        if not res.ok:
            return res
        res = sk.move_to(plan.pregrasp, max_speed=self.params.approach.speed)
        if res.ok:
            res = sk.move_to(plan.pregrasp_high)
        return res if not res.ok else self.moves.move("back_off", start_q)[0]

    # ------------------------------------------------------------------ carrying and pouring
    def lift(self, plan: PourPlan) -> SkillResult:
        return self.skills.move_to(plan.lift, max_speed=self.params.carry.lift_speed)

    def transport(self, plan: PourPlan) -> SkillResult:
        """At the carry height over the pour start, then down to it."""
        sk, c = self.skills, self.params.carry
        res = sk.move_to(plan.over)
        return res if not res.ok else sk.move_to(plan.pour_start, max_speed=c.pour_start_speed,
                                                 settle=c.pour_start_settle)

    def tilt(self, plan: PourPlan) -> SkillResult:
        return self.skills.follow(plan.pour, settle=self.params.pour.tilt_settle)

    def hold(self) -> SkillResult:
        """At full tilt until no particle has left the bottle for `hold.flow_quiet_time` (or it is empty), at
        least `hold.min_time` and at most `hold.max_time`."""
        p, robot = self.params.hold, self.skills.robot
        last = {"value": robot.liquid_metrics().in_bottle_fraction, "since": 0.0}

        def quiet(t: float) -> bool:
            v = robot.liquid_metrics().in_bottle_fraction
            if v < last["value"] - 1e-9:
                last["value"], last["since"] = v, t
            return t >= p.min_time and (t - last["since"] >= p.flow_quiet_time or v <= 0.0)

        return self.skills.hold(p.max_time, until=quiet)

    def untilt(self, plan: PourPlan) -> SkillResult:
        p = self.params.pour
        return self.skills.follow(plan.pour.reversed(p.untilt_time), settle=p.untilt_settle)

    def back_to_lift(self, plan: PourPlan) -> SkillResult:
        """Up to the carry height over the pour start, then back to the lift pose above where the bottle stood:
        along the straight tool lines, or with a planner to the lift's configuration in joint space, the bottle
        kept upright as the lines keep it (what is left in it stays in)."""
        sk = self.skills

        def lines() -> SkillResult:
            res = sk.move_to(plan.over)
            return res if not res.ok else sk.move_to(plan.lift)

        planner = self.moves.planner
        if planner is None or plan.lift_q is None:
            return lines()
        axis = np.asarray(plan.mouth_in_tool) - np.asarray(plan.base_in_tool)
        upright = Upright(self.ik.model.site(self.franka.tool_site).id, axis / np.linalg.norm(axis),
                          planner.params.carry_max_tilt)
        return self.moves.move("return", plan.lift_q, upright=upright, unplanned=lines)[0]

    # ------------------------------------------------------------------ putting down
    def place(self, plan: PourPlan) -> SkillResult:
        """Down to a few mm above the counter, open the hand and lift it straight off the bottle."""
        sk, p = self.skills, self.params.place
        self.ik.release_bottle()  # the bottle must reach the counter now
        res = sk.move_to(plan.place, max_speed=p.speed, settle=p.settle)
        if not res.ok and res.reason is not FailureReason.IK_INFEASIBLE:
            return res  # an IK shortfall of a few mm above the counter still lets the bottle be released
        sk.monitor = None
        sk.holding = False
        res = sk.open_gripper()
        if not res.ok:
            return res
        # Straight up first: the open fingers slide off the bottle without dragging it towards the robot.
        up = mink.SE3.from_rotation_and_translation(plan.place.rotation(),
                                                    plan.place.translation() + [0.0, 0.0, p.release_lift])
        return sk.move_to(up, max_speed=p.release_speed)

    def retreat(self, plan: PourPlan) -> SkillResult:
        return self.skills.move_to(plan.retreat)
