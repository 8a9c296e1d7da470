"""Stand-ins for the controller's tests: a robot whose liquid reading and stability the test sets, an IK that
only counts, and a planner and arm actions whose results the test scripts, so that the phase loop and the
verdict are reached in milliseconds.

The robot is the kitchen's MuJoCo model (for the joint and body names the skills look up; the `fake_robot_kitchen`
fixture) behind `FakeRobot`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from control import PlanInfeasible, SkillResult
from control.ik import IKTimer
from control.outcome import PourPlacement
from control.phases import Phase
from control.task import PourTask
from pour.scene import franka_spec, load_control_params
from sim import KitchenSim, TaskConfig

PARTICLES = 40
CONTROL = load_control_params(TaskConfig.load())
FRANKA = franka_spec(TaskConfig.load())
PARAMS = CONTROL.sequencer
TASK = PourTask(CONTROL.verdict)


@dataclass
class Liquid:
    """A liquid reading: fractions of all particles."""

    poured_fraction: float
    spilled_fraction: float
    in_bottle_fraction: float


def liquid(poured: int, spilled: int) -> Liquid:
    """The reading for `poured` and `spilled` of the 40 particles; the rest are in the bottle."""
    return Liquid(poured / PARTICLES, spilled / PARTICLES, (PARTICLES - poured - spilled) / PARTICLES)


class FakeRobot:
    """The kitchen model's names and state, with the liquid reading and the instability set by the test."""

    def __init__(self, sim: KitchenSim):
        self.model, self.data = sim.model, sim.data
        self._q = sim.arm_qpos()
        self.liquid = liquid(PARTICLES, 0)
        self.unstable: str | None = None

    def arm_qpos(self) -> np.ndarray:
        return self._q.copy()

    def liquid_metrics(self) -> Liquid:
        return self.liquid

    def instability(self) -> str | None:
        return self.unstable


class StubIK:
    """What the loop reads of the IK (its timer) and what the skills call at construction."""

    def __init__(self):
        self.timer = IKTimer()

    def reset(self, q: np.ndarray) -> None:
        self.q = np.asarray(q, dtype=float)

    def carried_bottle(self) -> None:
        return None  # not carrying

    def release_bottle(self) -> None:
        pass


class PostureIK(StubIK):
    """A stub IK with a posture task, as planning keeps it (`control.pour_planning.ik_kept`)."""

    class Posture:
        target_q = None

    posture_task = Posture()

    def __init__(self):
        super().__init__()
        self.q, self.model = np.zeros(7), None


@dataclass(frozen=True)
class StubPlan:
    """What the pick-up loop reads of a plan when every action is scripted."""

    approach_pitch: float = 0.0
    approach_yaw: float = 0.0
    grasp_height: float = 0.0  # m above the bottle's base
    pour_placement: PourPlacement = PourPlacement(0.0, 140.0, 0.0)
    may_touch_target_handle: bool = False


class Grasp:
    def __init__(self, height: float):
        self.height = height


@dataclass(frozen=True)
class StubTargets:
    """What the pick-up loop reads of the targets: the grasp's height (m above the bottle's base)."""

    grasp: Any
    obstacles: tuple = ()
    bottle: Any = None


class ScriptedPlanner:
    """`plans` feasible candidate plans for each set of targets (their grasp height the targets'), or planning
    that raises `plan_error` at once; `replan_pour` gives `replanned(plan, targets)`, or raises what it returns
    when that is an exception."""

    def __init__(self, targets: Any, plans: int = 5, plan_error: str | None = None, replanned=None):
        self.targets, self.count, self.plan_error, self.replanned = targets, plans, plan_error, replanned
        self.replanned_over: list[Any] = []  # the targets each re-planned pour was planned over

    def plans(self):
        if self.plan_error is not None:
            raise PlanInfeasible(self.plan_error)
        for k in range(self.count):
            yield StubPlan(approach_yaw=0.1 * k, grasp_height=self.targets.grasp.height)
        raise PlanInfeasible("no other approach is feasible")

    def replan_pour(self, plan):
        self.replanned_over.append(self.targets)
        out = self.replanned(plan, self.targets)
        if isinstance(out, Exception):
            raise out
        return out


class ScriptedActions:
    """Arm actions that return, in each phase, the result the test names for it (default ok; a list is used up
    one result per run of that phase, its last one repeating). `begin(phase)` (the loop's `before_phase`) notes
    the phase; `ran` lists the phases as they begin, `plans` the plan each phase's action was handed."""

    def __init__(self, results: dict[str, SkillResult | list[SkillResult]] | None = None):
        self.results = results or {}
        self.runs: dict[str, int] = {}
        self.ran: list[str] = []
        self.plans: dict[str, Any] = {}
        self.phase: Phase | None = None

    def begin(self, phase: Phase) -> None:
        self.phase = phase
        self.ran.append(phase.value)

    def _scripted(self, plan=None) -> SkillResult:
        name = self.phase.value
        self.plans[name] = plan
        result = self.results.get(name, SkillResult.success())
        if isinstance(result, list):
            k = self.runs.get(name, 0)
            self.runs[name] = k + 1
            return result[min(k, len(result) - 1)]
        return result

    def to_approach_start(self, plan):
        return self._scripted(plan)

    def to_pregrasp_high(self, plan):
        return SkillResult.success()

    def close_in(self, plan):
        return SkillResult.success()

    def grasp(self, plan, bottle):
        return self._scripted(plan)

    def verify(self, plan):
        return self._scripted(plan)

    def back_off(self, plan, start_q):
        return self._scripted(plan)

    def lift(self, plan):
        return self._scripted(plan)

    def transport(self, plan):
        return self._scripted(plan)

    def tilt(self, plan):
        return self._scripted(plan)

    def hold(self):
        return self._scripted()

    def untilt(self, plan):
        return self._scripted(plan)

    def back_to_lift(self, plan):
        return self._scripted(plan)

    def place(self, plan):
        return self._scripted(plan)

    def retreat(self, plan):
        return self._scripted(plan)
