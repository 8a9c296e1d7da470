"""What one pick-and-pour run of the controller did, and the reasons it can fail for."""

from __future__ import annotations

import enum
from dataclasses import asdict, dataclass, field
from typing import Any

from control.planning.free_space import PlannedMotion


class FailureReason(str, enum.Enum):
    """Why an episode did not succeed. Its value is the string records and reports carry."""

    NO_GRASP_TARGET = "no_grasp_target"  # perception gave no usable bottle
    NO_POUR_TARGET = "no_pour_target"  # perception gave no usable target container
    IK_INFEASIBLE = "ik_infeasible"  # no plan, or a motion the arm could not follow
    PLANNING_FAILED = "planning_failed"  # the poses are reachable, but no collision-free joint path joins them
    GRASP_FAILED = "grasp_failed"  # the fingers closed on nothing or on something else
    GRASP_SLIPPED = "grasp_slipped"  # the bottle left the hand
    SPILLED = "spilled"
    SIM_UNSTABLE = "sim_unstable"
    TIMEOUT = "timeout"
    # the put-away task's
    NO_TOOL_TARGET = "no_tool_target"  # perception gave no usable tool handle
    NO_PLACE_TARGET = "no_place_target"  # perception gave no usable container opening
    DROPPED = "dropped"  # the tool came to rest outside the container
    CONTAINER_KNOCKED = "container_knocked"  # the container moved or tipped
    ERROR = "error"  # the episode crashed instead of ending (an evaluation's record, never a result)

    def __str__(self) -> str:
        return self.value

    def __format__(self, spec: str) -> str:
        return format(self.value, spec)


FAILURE_REASONS = tuple(r.value for r in FailureReason)


class PlanInfeasible(Exception):
    """No plan reaches the targets; `detail` says which poses failed. Its reason is `ik_infeasible`."""

    reason = FailureReason.IK_INFEASIBLE

    def __init__(self, detail: str):
        super().__init__(detail)
        self.detail = detail


class MotionPlanningFailed(PlanInfeasible):
    """The IK reaches the plan's poses, but the joint-space planner found no collision-free path between them
    (`control.planning`); `detail` says which motion and why. Its reason is `planning_failed`."""

    reason = FailureReason.PLANNING_FAILED


class PourInfeasible(PlanInfeasible):
    """The bottle can be picked up this way, but no pour placement tried so far is reachable and clear."""


@dataclass(frozen=True)
class PourPlacement:
    """Where and how the bottle pours: the yaw of the hand at the pour start from the radial robot base ->
    container direction (deg; the tilt axis turns with it, so the bottle's body swings out over another side of
    the container), the signed tilt about that axis (deg), and how far the pour point was raised above the
    targets' (m) to keep the tilt reachable."""

    yaw_deg: float
    tilt_deg: float
    raise_m: float

    def to_dict(self) -> dict[str, Any]:
        return {"yaw_deg": round(float(self.yaw_deg), 2), "tilt_deg": round(float(self.tilt_deg), 2),
                "raise_m": round(float(self.raise_m), 4)}

    def describe(self) -> str:
        return (f"pour from yaw {self.yaw_deg:.0f} deg, tilt {self.tilt_deg:+.0f} deg, "
                f"pour point raised {100 * self.raise_m:.1f} cm")


@dataclass(frozen=True)
class GraspAttempt:
    """One try at picking the bottle up: the plan it ran (approach pitch and yaw, deg; grasp height above the
    bottle's base, m), where it ended (`phase`: approach, grasp or verify) and why (None: the bottle is held),
    whether the targets came from a new look made after the previous attempt failed, how far from the targets'
    bottle the wrist camera saw it at the approach's first pose (m; None: no such look, or it saw no usable
    bottle), whether the attempt was planned again from that look, and whether its plan was made without the
    container's handle among the obstacles (no plan clear of it was feasible: the hand may brush it)."""

    number: int
    approach_pitch_deg: float
    approach_yaw_deg: float
    grasp_height_m: float
    phase: str
    failure_reason: FailureReason | None = None
    detail: str = ""
    looked_again: bool = False
    wrist_shift_m: float | None = None
    wrist_replanned: bool = False
    may_touch_target_handle: bool = False

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["failure_reason"] = None if self.failure_reason is None else FailureReason(self.failure_reason).value
        for key in ("approach_pitch_deg", "approach_yaw_deg", "grasp_height_m"):
            out[key] = round(float(out[key]), 4)
        if self.wrist_shift_m is not None:
            out["wrist_shift_m"] = round(float(self.wrist_shift_m), 4)
        return out

    @staticmethod
    def from_dict(raw: dict[str, Any]) -> "GraspAttempt":
        """The attempt of a record's `to_dict()`."""
        return GraspAttempt(**raw)

    def describe_plan(self) -> str:
        """What the attempt ran, in words: its approach, grasp height and looks."""
        out = (f"approach pitch {self.approach_pitch_deg:.0f} deg, yaw {self.approach_yaw_deg:.0f} deg, "
               f"grasp {100 * self.grasp_height_m:.1f} cm up")
        if self.looked_again:
            out += ", after a new look"
        if self.wrist_shift_m is not None:
            out += f", wrist camera saw the bottle {100 * self.wrist_shift_m:.1f} cm from the plan's"
            if self.wrist_replanned:
                out += " and planned again"
        if self.may_touch_target_handle:
            out += ", past the container's handle (no plan clear of it)"
        return out


@dataclass(frozen=True)
class ControlRun:
    """What the controller did, before the task judges it (`control.task.PourTask.judge` makes the
    `PourResult`): the failure it met (None: it ran every phase), in words, the phases' simulated times (s), the
    tool's tracking (m, rad), the IK step's wall-clock cost (ms), whether the bottle left the hand, the run's
    wall time (s), the pick-up attempts, the look before the pour and the planned motions (as in `PourResult`)."""

    failure_reason: FailureReason | None
    failure_detail: str
    phase_times: dict[str, float]
    tracking: dict[str, float]
    ik_time_ms: dict[str, float]
    bottle_dropped: bool
    wall_time: float
    attempts: tuple[GraspAttempt, ...] = ()
    pour_target_shift_m: float | None = None
    pour_replanned: bool = False
    pour_placement: PourPlacement | None = None
    planned_motions: tuple[PlannedMotion, ...] = ()


@dataclass(frozen=True)
class PourResult:
    """What the controller's run did: success, where the liquid went, how long each phase took (s of simulated
    time), why it failed (a FailureReason, or None), and how closely the tool tracked its targets (m, rad).

    `success` is False exactly when `failure_reason` is set. A dropped bottle (`bottle_dropped`) is always a
    failure, reported as `grasp_slipped` (the bottle left the hand) unless an earlier cause was named.

    On a success `failure_detail` may hold non-fatal warnings (e.g. a retreat the IK could not complete after
    the bottle stood released). `ik_time_ms` summarises the wall-clock cost of one IK step; `wall_time` is the
    run's (s). `attempts` lists every try at picking the bottle up, in order (empty when no plan was feasible);
    `pour_target_shift_m` is how far the container's opening had moved (horizontally, m) when the controller
    looked again before the pour (None: it did not look), and `pour_replanned` whether the pour was planned again
    from that look; `pour_placement` where the pour that ran was placed (None: no pour was planned);
    `planned_motions` the free-space motions that ran planned in joint space (`control.planning`), in order.
    """

    success: bool
    poured_fraction: float = 0.0
    spilled_fraction: float = 0.0
    in_bottle_fraction: float = 1.0
    failure_reason: FailureReason | None = None
    failure_detail: str = ""
    phase_times: dict[str, float] = field(default_factory=dict)
    tracking: dict[str, float] = field(default_factory=dict)
    ik_time_ms: dict[str, float] = field(default_factory=dict)
    bottle_dropped: bool = False
    wall_time: float = 0.0
    attempts: tuple[GraspAttempt, ...] = ()
    pour_target_shift_m: float | None = None
    pour_replanned: bool = False
    pour_placement: PourPlacement | None = None
    planned_motions: tuple[PlannedMotion, ...] = ()

    def __post_init__(self):
        if self.success != (self.failure_reason is None):
            raise ValueError(f"a result is a success exactly when it names no failure reason, got success "
                             f"{self.success} with reason {self.failure_reason!r}")
        if self.failure_reason is not None:
            object.__setattr__(self, "failure_reason", FailureReason(self.failure_reason))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the failure reason as its string."""
        out = asdict(self)
        if self.failure_reason is not None:
            out["failure_reason"] = self.failure_reason.value
        out["attempts"] = [a.to_dict() for a in self.attempts]
        out["pour_placement"] = None if self.pour_placement is None else self.pour_placement.to_dict()
        out.pop("planned_motions")
        if self.planned_motions:  # absent when none ran planned (the planner off): such records stay as they were
            out["planned_motions"] = [m.to_dict() for m in self.planned_motions]
        if self.pour_target_shift_m is not None:
            out["pour_target_shift_m"] = round(float(self.pour_target_shift_m), 4)
        return out

    def key(self) -> tuple:
        """The deterministic part of the result (no wall-clock figures), for same-seed comparisons."""
        return (self.success, round(self.poured_fraction, 6), round(self.spilled_fraction, 6), self.failure_reason,
                tuple(sorted((k, round(v, 6)) for k, v in self.phase_times.items())))
