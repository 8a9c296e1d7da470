"""The pour task's success verdict: what the controller's run achieved, judged on the world it left.

The controller (`control.sequencer.PickAndPour`) executes and reports what it did (`ControlRun`); the task
judges the outcome from the liquid and the simulation's health, as a task environment owns its success check.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from control.outcome import ControlRun, FailureReason, PourResult
from control.robot import RobotInterface
from strict_config import Between


@dataclass(frozen=True)
class VerdictParams:
    """The scene YAML's `verdict:` section: fractions of all the liquid's particles."""

    success_poured_fraction: Annotated[float, Between(0.0, 1.0)]  # poured at least this: success
    spill_fraction_limit: Annotated[float, Between(0.0, 1.0)]  # spilled more than this: the failure is `spilled`


class PourTask:
    """Pour the bottle's liquid into the container: success when the run reached its end, the bottle never left
    the hand, the simulation stayed sound and at least `success_poured_fraction` of the liquid is in the
    container."""

    def __init__(self, params: VerdictParams):
        self.params = params

    def judge(self, run: ControlRun, robot: RobotInterface) -> PourResult:
        """The result of `run` on `robot`'s world as it is now. The first named cause stands: the run's own
        failure, else an unsound simulation, else a dropped bottle (even when the liquid happened to land in the
        container), else too little poured (`spilled` when more than `spill_fraction_limit` or at least as much
        as is left in the bottle was spilled, `timeout` otherwise)."""
        lm = robot.liquid_metrics()
        bad = robot.instability()
        reason, detail = run.failure_reason, run.failure_detail
        if reason is None and bad is not None:
            reason, detail = FailureReason.SIM_UNSTABLE, bad
        if reason is None and run.bottle_dropped:
            reason = FailureReason.GRASP_SLIPPED
            detail = "the bottle left the hand" + (f" ({detail})" if detail else "")
        if reason is None and lm.poured_fraction < self.params.success_poured_fraction:
            reason = FailureReason.SPILLED if lm.spilled_fraction > self.params.spill_fraction_limit or \
                lm.spilled_fraction >= lm.in_bottle_fraction else FailureReason.TIMEOUT
            detail = (f"poured {lm.poured_fraction:.2f}, spilled {lm.spilled_fraction:.2f}, "
                      f"left in bottle {lm.in_bottle_fraction:.2f}")
        return PourResult(
            success=reason is None,
            poured_fraction=float(lm.poured_fraction), spilled_fraction=float(lm.spilled_fraction),
            in_bottle_fraction=float(lm.in_bottle_fraction), failure_reason=reason, failure_detail=detail,
            phase_times=dict(run.phase_times), tracking=dict(run.tracking), ik_time_ms=dict(run.ik_time_ms),
            bottle_dropped=run.bottle_dropped, wall_time=run.wall_time, attempts=run.attempts,
            pour_target_shift_m=run.pour_target_shift_m, pour_replanned=run.pour_replanned,
            pour_placement=run.pour_placement, planned_motions=run.planned_motions)
