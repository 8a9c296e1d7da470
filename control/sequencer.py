"""The pick-and-pour's phase loop: approach -> grasp -> verify -> lift -> transport -> pour (tilt, hold until the
flow stops, untilt) -> place -> retreat, with retries and re-planning.

Picking up is a bounded loop (`grasp.attempts`): the candidate plans (`control.candidates`: approach pitches,
then yaws) are ranked and each checked for reachability before the arm moves. A closed loop looks at the bottle
with the wrist camera from the approach's first pose and plans again when it stands elsewhere
(`looks.grasp_replan_distance`); after the fingers close, a short lift (`grasp.verify_lift`) checks that the
bottle follows the hand. A failed attempt opens the hand, backs off to the approach's start, looks again when a
`Lookout` is given (a closed loop) and tries the next plan. After the lift a closed loop looks once more and plans
the pour again (`control.pour_planning`) when the container's opening has moved (`looks.pour_replan_distance`).

The loop executes and reports what it did (`ControlRun`); the task judges it (`control.task.PourTask`). What
each phase does to the arm is `control.actions.PhaseActions`; the phases and what they mean for the simulator
are `control.phases`. `SequencerParams` (`control.sequencer_params`) and `tool_rotation`
(`control.candidates`) are importable from here as before.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Callable

import numpy as np

from control.actions import Actions, PhaseActions
from control.candidates import CandidatePlanner, tool_rotation
from control.franka import FrankaSpec
from control.ik import DifferentialIK
from control.ik_model import move_obstacle
from control.observer import EpisodeObserver, NullObserver
from control.outcome import ControlRun, FailureReason, GraspAttempt, PlanInfeasible
from control.phases import Phase
from control.plan import PourPlan
from control.pour_planning import PourPlanner
from control.robot import RobotInterface
from control.sequencer_params import SequencerParams
from control.skills import SkillParams, SkillResult, Skills
from control.targets import Lookout, TargetsLike

__all__ = ["RETRYABLE", "PickAndPour", "SequencerParams", "tool_rotation"]

# failures of a pick-up attempt that another attempt may recover from (a sim blow-up or the deadline may not)
RETRYABLE = (FailureReason.IK_INFEASIBLE, FailureReason.GRASP_FAILED, FailureReason.GRASP_SLIPPED)


class PickAndPour:
    """Runs one pick-and-pour from `TaskTargets` on a robot; `run()` returns a `ControlRun` for the task to judge.

    `lookout`: new looks at the scene for a closed loop (before a retried grasp, before the pour); None: the
    targets given are all it knows. `before_phase(phase)` (a `control.phases.Phase`) is called before each phase
    begins and may change the world (a test's disturbance); the observer only watches. `planner` (default: a
    `CandidatePlanner` on `ik`) makes the plans, `actions` (default: `PhaseActions` on the skills) moves the arm.
    """

    def __init__(self, robot: RobotInterface, ik: DifferentialIK, targets: TargetsLike,
                 robot_base: np.ndarray, params: SequencerParams, skill_params: SkillParams,
                 franka: FrankaSpec, observer: EpisodeObserver = NullObserver(), lookout: Lookout | None = None,
                 before_phase: Callable[[Phase], None] | None = None, *, planner: CandidatePlanner | None = None,
                 actions: Actions | None = None):
        self.robot, self.ik, self.franka, self.params = robot, ik, franka, params
        self.base = np.asarray(robot_base, dtype=float)
        self.observer = observer
        self.lookout = lookout
        self.before_phase = before_phase
        self.skills = Skills(robot, ik, skill_params, franka, observer)
        self.planner = planner if planner is not None else CandidatePlanner(
            ik, targets, self.base, params, franka, PourPlanner(ik, params, skill_params, franka, self.base))
        self.actions = actions if actions is not None else PhaseActions(self.skills, ik, params, franka)
        self.phase_times: dict[str, float] = {}
        self.warnings: list[str] = []
        self.attempts: list[GraspAttempt] = []
        self.pour_target_shift: float | None = None
        self.pour_replanned = False
        self._pour_plan: PourPlan | None = None  # the plan whose pour runs: replaced when the look moves it
        self._start_q: np.ndarray | None = None  # the arm where the run began: where a failed attempt backs off to
        self._candidates = None  # the pick-up plans not tried yet (an iterator), for the current targets
        # the current attempt's wrist-camera look: how far it saw the bottle from the plan's (m), and whether it
        # planned again
        self._wrist_shift: float | None = None
        self._wrist_replanned = False

    @property
    def targets(self) -> TargetsLike:
        """What the run knows of the task now: the first look's targets, or a later look's."""
        return self.planner.targets

    def plan(self) -> PourPlan:
        """The best feasible plan for the current targets (`CandidatePlanner.plan`)."""
        return self.planner.plan()

    # ------------------------------------------------------------------ the run
    def run(self) -> ControlRun:
        wall0 = time.perf_counter()
        p, act = self.params, self.actions
        self.skills.deadline = float(self.robot.data.time) + p.episode_time_limit
        self.warnings, self.attempts = [], []
        self.pour_target_shift, self.pour_replanned = None, False
        plan, failure = self._pick_up()
        if failure is not None:
            return self._report(failure.reason, failure.detail, wall0, dropped=False)

        steps = [(Phase.LIFT, lambda: act.lift(plan))]
        if self.lookout is not None:
            steps.append((Phase.LOOK, lambda: self._look_before_pour(plan)))
        steps += [
            (Phase.TRANSPORT, lambda: act.transport(self._pour_plan)),
            (Phase.TILT, lambda: self._tilt(self._pour_plan)),
            (Phase.HOLD, act.hold),
            (Phase.UNTILT, lambda: act.untilt(self._pour_plan)),
            (Phase.RETURN, lambda: act.back_to_lift(self._pour_plan)),
            (Phase.PLACE, lambda: act.place(plan)),
            (Phase.RETREAT, lambda: act.retreat(plan)),
        ]
        self._pour_plan = plan
        dropped = False
        for name, fn in steps:
            res = self._phase(name, fn)
            if not res.ok:
                if name is Phase.RETREAT and res.reason is FailureReason.IK_INFEASIBLE:
                    # The bottle already stands released: a shortfall of the retreat is not a task failure.
                    self.warnings.append(f"{name}: {res.detail}")
                    break
                if res.reason is FailureReason.GRASP_SLIPPED:
                    dropped = True
                return self._report(res.reason, f"{name}: {res.detail}", wall0, dropped)
        return self._report(None, "; ".join(self.warnings), wall0, dropped)

    def _phase(self, name: Phase, fn: Callable[[], SkillResult]) -> SkillResult:
        if self.before_phase is not None:
            self.before_phase(name)
        t0 = float(self.robot.data.time)
        self.observer.on_phase(name)
        try:
            res = fn()
        finally:
            self.observer.on_phase_end(name)
        # a retried phase (approach, grasp, verify, back_off) adds up
        self.phase_times[name.value] = self.phase_times.get(name.value, 0.0) + float(self.robot.data.time) - t0
        return res

    def _tilt(self, plan: PourPlan) -> SkillResult:
        self.observer.on_pour_placement(plan.pour_placement)
        return self.actions.tilt(plan)

    def _report(self, reason: FailureReason | None, detail: str, wall0: float, dropped: bool) -> ControlRun:
        return ControlRun(
            failure_reason=reason, failure_detail=detail, phase_times=dict(self.phase_times),
            tracking=self.skills.tracking.summary(), ik_time_ms=self.ik.timer.summary(), bottle_dropped=dropped,
            wall_time=time.perf_counter() - wall0, attempts=tuple(self.attempts),
            pour_target_shift_m=self.pour_target_shift, pour_replanned=self.pour_replanned,
            pour_placement=None if self._pour_plan is None else self._pour_plan.pour_placement)

    # ------------------------------------------------------------------ picking up, with retries
    def _pick_up(self) -> tuple[PourPlan | None, SkillResult | None]:
        """Attempts at holding the bottle, at most `grasp.attempts`: (the plan that holds it, None) or (None, the
        failure to report, its detail prefixed with the phase it happened in)."""
        attempts, sk = self.params.grasp.attempts, self.skills
        self._start_q = self.robot.arm_qpos()
        self._candidates = self.planner.plans()
        failure: SkillResult | None = None
        looked_again = False
        for number in range(1, attempts + 1):
            started = float(self.robot.data.time)
            if number > 1:  # a failed attempt and its back-off do not use up the task's time limit
                sk.deadline += started - attempt_started
            attempt_started = started
            try:
                plan = next(self._candidates)
            except PlanInfeasible as err:
                if failure is None:
                    return None, SkillResult.failure(err.reason, err.detail)
                return None, replace(failure, detail=f"{failure.detail}; then {err.detail}")
            self._wrist_shift, self._wrist_replanned = None, False
            phase, res, plan = self._try_grasp(plan)
            attempt = GraspAttempt(number, math.degrees(plan.approach_pitch), math.degrees(plan.approach_yaw),
                                   plan.grasp_height, phase.value, None if res.ok else res.reason,
                                   res.detail, looked_again, self._wrist_shift, self._wrist_replanned,
                                   plan.may_touch_target_handle)
            self.attempts.append(attempt)
            self.observer.on_attempt(attempt)
            if res.ok:
                return plan, None
            failure = SkillResult.failure(res.reason, f"{phase}: {res.detail}")
            if res.reason not in RETRYABLE or number == attempts:
                break
            back = self._phase(Phase.BACK_OFF, lambda: self.actions.back_off(plan, self._start_q))
            if not back.ok:
                return None, SkillResult.failure(back.reason, f"back_off after {failure.detail}: {back.detail}")
            looked_again = False
            if res.reason is not FailureReason.IK_INFEASIBLE and self.lookout is not None:
                fresh = self.lookout.before_grasp()
                if fresh is None:  # no graspable bottle in sight (knocked over, or hidden): another try is blind
                    return None, replace(failure, detail=f"{failure.detail}; then the new look found no "
                                                         "graspable bottle")
                # the bottle may stand elsewhere now: plan from scratch
                self.planner.targets = fresh
                self._candidates, looked_again = self.planner.plans(), True
        if len(self.attempts) > 1:
            failure = replace(failure, detail=f"attempt {len(self.attempts)} of {len(self.attempts)}: {failure.detail}")
        return None, failure

    def _try_grasp(self, plan: PourPlan) -> tuple[Phase, SkillResult, PourPlan]:
        """Approach, close, verify: the phase the attempt ended in, its result, and the plan it ran (another
        than `plan` when the wrist camera's look in the approach planned again)."""
        current = plan

        def approach() -> SkillResult:
            nonlocal current
            res, current = self._approach(current)
            return res

        steps = [(Phase.APPROACH, approach),
                 (Phase.GRASP, lambda: self.actions.grasp(current, self.targets.bottle))]
        if self.params.grasp.verify_lift > 0:  # zero: no check (the open loop's single attempt)
            steps.append((Phase.VERIFY, lambda: self.actions.verify(current)))
        res = SkillResult.success()
        for name, fn in steps:
            res = self._phase(name, fn)
            if not res.ok:
                return name, res, current
        return steps[-1][0], res, current

    def _approach(self, plan: PourPlan) -> tuple[SkillResult, PourPlan]:
        """To the approach's first pose, a look with the wrist camera (closed loop), then along the approach line
        to the grasp: the result and the plan it followed (a new one when the look planned again)."""
        act = self.actions
        res = act.to_approach_start(plan)
        if not res.ok:
            return res, plan
        if self.lookout is not None:
            seen, plan = plan, self._look_at_pregrasp(plan)
            if isinstance(plan, SkillResult):
                return plan, seen
            if plan is not seen:
                res = act.to_pregrasp_high(plan)
                if not res.ok:
                    return res, plan
        return act.close_in(plan), plan

    def _look_at_pregrasp(self, plan: PourPlan) -> PourPlan | SkillResult:
        """The wrist camera's look at the bottle from the approach's first pose: `plan` when it sees the bottle
        within `looks.grasp_replan_distance` of where the targets put it (or sees no usable bottle); else the
        best plan for the bottle where it stands now (the remaining candidates are planned for it too), or the
        failure when no plan reaches it there."""
        fresh = self.lookout.at_pregrasp(self.targets)
        if fresh is None:
            return plan
        shift = float(np.linalg.norm(np.asarray(fresh.bottle.axis_xy) - np.asarray(self.targets.bottle.axis_xy)))
        self._wrist_shift = shift
        if shift < self.params.looks.grasp_replan_distance:
            return plan
        self.planner.targets = fresh
        self._candidates, self._wrist_replanned = self.planner.plans(), True
        try:
            return next(self._candidates)
        except PlanInfeasible as err:
            return SkillResult.failure(err.reason, f"the wrist camera saw the bottle {100 * shift:.1f} cm from "
                                                   f"the plan's: {err.detail}")

    # ------------------------------------------------------------------ the look before the pour
    def _look_before_pour(self, plan: PourPlan) -> SkillResult:
        """Look at the container again; plan the pour again when its opening moved by `looks.pour_replan_distance`
        or more, up to `looks.pour_gate`, and kept its radius and rim height within `looks.pour_size_gate` (the
        container's obstacle in the IK model moves with it)."""
        looks = self.params.looks
        fresh = self.lookout.before_pour(self.targets)
        if fresh is None:
            return SkillResult.success()
        old = self.targets.pour
        shift = float(np.linalg.norm(np.asarray(fresh.pour.centre)[:2] - np.asarray(old.centre)[:2]))
        self.pour_target_shift = shift
        if shift < looks.pour_replan_distance or shift > looks.pour_gate:
            return SkillResult.success()  # the estimate's scatter, or (beyond the gate) another object
        # a container slides, it does not change size: an opening of another radius or rim height is a part of
        # something else seen as the container
        size_change = max(abs(fresh.pour.radius - old.radius), abs(fresh.pour.rim_z - old.rim_z))
        if size_change > looks.pour_size_gate:
            return SkillResult.success()
        self.planner.targets = fresh
        for i, o in enumerate(fresh.obstacles):
            if o.of_target:
                move_obstacle(self.ik.model, i, np.asarray(o.centre_xy))
        try:
            self._pour_plan = self.planner.replan_pour(plan)
        except PlanInfeasible as err:
            return SkillResult.failure(FailureReason.IK_INFEASIBLE, f"the container moved {shift * 100:.1f} cm: "
                                                                    f"{err.detail}")
        self.pour_replanned = True
        return SkillResult.success()
