"""control.sequencer: the phase loop (the order of the phases, retries, new looks and re-planning), on a fake
robot with scripted plans and arm actions, judged by the pour task.

Every action returns the `SkillResult` the test names (`tests.fake_control.ScriptedActions`), so every ending,
retry and look is reached in milliseconds.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pytest

from control import FAILURE_REASONS, FailureReason, PickAndPour, SkillResult
from control.outcome import PourPlacement
from control.phases import Phase
from tests.fake_control import (CONTROL, FRANKA, PARAMS, PARTICLES, TASK, FakeRobot, Grasp, PostureIK,
                                ScriptedActions, ScriptedPlanner, StubIK, StubPlan, StubTargets, liquid)

# the phases of a closed-loop run that succeeds at once, in order
PHASES = [p.value for p in (Phase.APPROACH, Phase.GRASP, Phase.VERIFY, Phase.LIFT, Phase.TRANSPORT, Phase.TILT,
                            Phase.HOLD, Phase.UNTILT, Phase.RETURN, Phase.PLACE, Phase.RETREAT)]
STEP_REASONS = ("ik_infeasible", "grasp_failed", "grasp_slipped", "sim_unstable", "timeout")  # what skills return
ONE_ATTEMPT = replace(PARAMS, grasp=replace(PARAMS.grasp, attempts=1))
# what `run_episode(closed_loop=False)` runs
OPEN_LOOP = replace(PARAMS, grasp=replace(PARAMS.grasp, attempts=1, verify_lift=0.0))


class StubLookout:
    """Counts the new looks; before the grasp it gives targets whose grasp height tells the looks apart."""

    def __init__(self, sees_nothing: bool = False):
        self.grasp_looks = 0
        self.pour_looks = 0
        self.sees_nothing = sees_nothing

    def before_grasp(self):
        self.grasp_looks += 1
        return None if self.sees_nothing else StubTargets(Grasp(0.1 + 0.01 * self.grasp_looks))

    def at_pregrasp(self, targets):
        return None  # the wrist camera sees no usable bottle: the plan stands

    def before_pour(self, targets):
        self.pour_looks += 1
        return None


def scripted(kitchen, results: dict[str, SkillResult | list[SkillResult]] | None = None,
             plan_error: str | None = None, plans: int = 5, params=PARAMS, lookout=None, targets=None,
             planner: ScriptedPlanner | None = None, ik=None) -> tuple[PickAndPour, FakeRobot, ScriptedActions]:
    """A loop whose candidate plans (`plans` of them for each set of targets) are feasible, or whose planning
    raises `plan_error` at once, and whose actions return `results` (`ScriptedActions`)."""
    robot, actions = FakeRobot(kitchen), ScriptedActions(results)
    targets = targets if targets is not None else StubTargets(Grasp(0.1))
    planner = planner or ScriptedPlanner(targets, plans, plan_error)
    seq = PickAndPour(robot, ik or StubIK(), targets, np.zeros(3), params, CONTROL.skills, FRANKA, lookout=lookout,
                      before_phase=actions.begin, planner=planner, actions=actions)
    return seq, robot, actions


def fail(reason: str, detail: str = "what went wrong") -> SkillResult:
    return SkillResult.failure(reason, detail)


def test_a_full_pour_runs_every_phase_in_order_and_succeeds(fake_robot_kitchen):
    seq, robot, actions = scripted(fake_robot_kitchen)
    robot.liquid = liquid(38, 1)
    out = TASK.judge(seq.run(), robot)
    assert actions.ran == PHASES
    assert out.success and out.failure_reason is None and not out.bottle_dropped
    assert (out.poured_fraction, out.spilled_fraction, out.in_bottle_fraction) == (38 / 40, 1 / 40, 1 / 40)


@pytest.mark.parametrize("phase, reason", [("approach", "ik_infeasible"), ("grasp", "grasp_failed"),
                                           ("tilt", "sim_unstable"), ("hold", "timeout"),
                                           ("place", "ik_infeasible")])
def test_a_failing_phase_ends_the_run_with_its_reason(fake_robot_kitchen, phase, reason):
    seq, robot, actions = scripted(fake_robot_kitchen, {phase: fail(reason)}, params=ONE_ATTEMPT)
    robot.liquid = liquid(36, 0)  # even with the liquid poured: the first failure is the outcome
    out = TASK.judge(seq.run(), robot)
    assert actions.ran == PHASES[:PHASES.index(phase) + 1]  # nothing runs after the failing phase
    assert not out.success and out.failure_reason == reason
    assert out.failure_detail == f"{phase}: what went wrong" and not out.bottle_dropped


def test_an_infeasible_plan_fails_before_moving(fake_robot_kitchen):
    seq, robot, actions = scripted(fake_robot_kitchen, plan_error="grasp pose unreachable (40 mm, 3 deg)")
    robot.liquid = liquid(0, 0)
    out = TASK.judge(seq.run(), robot)
    assert actions.ran == [] and not out.success
    assert (out.failure_reason, out.failure_detail) == ("ik_infeasible", "grasp pose unreachable (40 mm, 3 deg)")
    assert out.in_bottle_fraction == 1.0


def test_a_grasp_that_slips_in_transport_reports_the_bottle_dropped(fake_robot_kitchen):
    seq, robot, actions = scripted(fake_robot_kitchen, {"transport": fail("grasp_slipped", "finger gap 2 mm")})
    robot.liquid = liquid(0, 40)
    run = seq.run()
    assert actions.ran[-1] == "transport" and run.bottle_dropped and run.failure_reason == "grasp_slipped"


def test_a_retreat_the_ik_cannot_finish_is_a_warning_not_a_failure(fake_robot_kitchen):
    seq, robot, actions = scripted(fake_robot_kitchen, {"retreat": fail("ik_infeasible", "IK residual 12 mm")})
    robot.liquid = liquid(35, 2)
    out = TASK.judge(seq.run(), robot)
    assert actions.ran == PHASES and out.success and out.failure_reason is None
    assert out.failure_detail == "retreat: IK residual 12 mm"


def test_no_random_run_ends_in_a_failure_without_a_reason_or_a_success_with_one(fake_robot_kitchen):
    """Property over 300 random scripted runs (seeded): a random phase fails with a random reason, or none."""
    rng = np.random.default_rng(20)
    for _ in range(300):
        phase = str(rng.choice(PHASES))
        results = {phase: fail(str(rng.choice(STEP_REASONS)), "x")} if rng.random() < 0.7 else {}
        seq, robot, _ = scripted(fake_robot_kitchen, results)
        poured = int(rng.integers(0, PARTICLES + 1))
        robot.liquid = liquid(poured, int(rng.integers(0, PARTICLES - poured + 1)))
        out = TASK.judge(seq.run(), robot)
        assert out.success == (out.failure_reason is None)
        assert out.success or out.failure_reason in set(FAILURE_REASONS) - {"error"}
        if out.success:  # only a retreat the IK could not finish may fail without failing the episode
            assert poured >= 32 and (not results or (phase, results[phase].reason) == ("retreat", "ik_infeasible"))


# ------------------------------------------------------------------ picking up: attempts, retries, new looks
def test_a_grasp_that_misses_is_retried_after_backing_off_and_looking_again(fake_robot_kitchen):
    lookout = StubLookout()
    seq, robot, actions = scripted(fake_robot_kitchen, {"grasp": [fail("grasp_failed", "finger gap 2 mm"),
                                                                  SkillResult.success()]}, lookout=lookout)
    robot.liquid = liquid(38, 0)
    out = TASK.judge(seq.run(), robot)
    assert out.success
    assert actions.ran[:6] == ["approach", "grasp", "back_off", "approach", "grasp", "verify"]
    assert actions.ran[6:] == ["lift", "look", *PHASES[4:]]  # a closed loop looks at the container first
    assert lookout.grasp_looks == 1
    first, second = out.attempts
    assert (first.number, first.phase, first.failure_reason, first.looked_again) == (1, "grasp", "grasp_failed", False)
    assert first.detail == "finger gap 2 mm" and first.grasp_height_m == pytest.approx(0.1)
    # the second attempt plans from the new look's targets: the first plan of the new targets, its grasp height
    assert (second.number, second.failure_reason, second.looked_again) == (2, None, True)
    assert second.grasp_height_m == pytest.approx(0.11) and second.approach_yaw_deg == 0.0
    assert out.to_dict()["attempts"][0]["failure_reason"] == "grasp_failed"  # JSON-ready strings


def test_a_bottle_that_does_not_follow_the_lift_check_is_retried(fake_robot_kitchen):
    seq, robot, actions = scripted(fake_robot_kitchen, {"verify": [fail("grasp_failed", "it did not follow"),
                                                                   SkillResult.success()]}, lookout=StubLookout())
    robot.liquid = liquid(38, 0)
    out = TASK.judge(seq.run(), robot)
    assert out.success and [a.phase for a in out.attempts] == ["verify", "verify"]
    assert actions.ran.count("back_off") == 1 and actions.ran.count("verify") == 2


def test_attempts_are_bounded_and_the_last_failure_is_the_outcome(fake_robot_kitchen):
    assert PARAMS.grasp.attempts == 3  # the YAML's bound, the premise of the counts below
    lookout = StubLookout()
    seq, robot, actions = scripted(fake_robot_kitchen, {"grasp": fail("grasp_failed", "finger gap 1 mm")},
                                   lookout=lookout)
    robot.liquid = liquid(0, 0)
    out = TASK.judge(seq.run(), robot)
    assert not out.success and out.failure_reason == "grasp_failed"
    assert len(out.attempts) == 3 and actions.ran.count("approach") == 3 and actions.ran.count("back_off") == 2
    assert lookout.grasp_looks == 2 and "lift" not in actions.ran  # no look after the last attempt
    assert out.failure_detail == "attempt 3 of 3: grasp: finger gap 1 mm"


def test_an_approach_the_arm_cannot_follow_takes_the_next_plan_without_looking(fake_robot_kitchen):
    lookout = StubLookout()
    seq, robot, actions = scripted(fake_robot_kitchen, {"approach": [fail("ik_infeasible", "IK residual 14 mm"),
                                                                     SkillResult.success()]}, lookout=lookout)
    robot.liquid = liquid(38, 0)
    out = TASK.judge(seq.run(), robot)
    assert out.success and lookout.grasp_looks == 0  # the scene did not change: the same targets, the next plan
    assert [a.approach_yaw_deg for a in out.attempts] == pytest.approx([0.0, np.degrees(0.1)])


def test_when_the_plans_run_out_the_failure_names_both(fake_robot_kitchen):
    seq, robot, _ = scripted(fake_robot_kitchen, {"approach": fail("ik_infeasible", "IK residual 14 mm")}, plans=1)
    robot.liquid = liquid(0, 0)
    out = TASK.judge(seq.run(), robot)
    assert not out.success and out.failure_reason == "ik_infeasible" and len(out.attempts) == 1
    assert out.failure_detail == "approach: IK residual 14 mm; then no other approach is feasible"


@pytest.mark.parametrize("reason", ["sim_unstable", "timeout"])
def test_failures_another_attempt_cannot_mend_end_the_run_at_once(fake_robot_kitchen, reason):
    seq, robot, actions = scripted(fake_robot_kitchen, {"grasp": fail(reason)}, lookout=StubLookout())
    robot.liquid = liquid(0, 0)
    out = TASK.judge(seq.run(), robot)
    assert out.failure_reason == reason and actions.ran == ["approach", "grasp"] and len(out.attempts) == 1


def test_a_new_look_that_finds_no_bottle_ends_the_attempts(fake_robot_kitchen):
    lookout = StubLookout(sees_nothing=True)
    seq, robot, actions = scripted(fake_robot_kitchen, {"grasp": [fail("grasp_failed", "finger gap 1 mm"),
                                                                  SkillResult.success()]}, lookout=lookout)
    robot.liquid = liquid(0, 5)
    out = TASK.judge(seq.run(), robot)
    assert not out.success and out.failure_reason == "grasp_failed" and lookout.grasp_looks == 1
    assert len(out.attempts) == 1 and actions.ran == ["approach", "grasp", "back_off"]  # no blind second try
    assert out.failure_detail == "grasp: finger gap 1 mm; then the new look found no graspable bottle"


def test_the_open_loop_makes_one_attempt(fake_robot_kitchen):
    seq, robot, actions = scripted(fake_robot_kitchen, {"grasp": fail("grasp_failed")}, params=OPEN_LOOP)
    robot.liquid = liquid(0, 0)
    out = TASK.judge(seq.run(), robot)
    assert actions.ran == ["approach", "grasp"] and out.failure_detail == "grasp: what went wrong"


def test_the_open_loop_checks_no_lift_and_does_not_look(fake_robot_kitchen):
    seq, robot, actions = scripted(fake_robot_kitchen, params=OPEN_LOOP)
    robot.liquid = liquid(38, 0)
    assert TASK.judge(seq.run(), robot).success and "verify" not in actions.ran and "look" not in actions.ran


# ------------------------------------------------------------------ the wrist camera's look in the approach
@dataclass(frozen=True)
class SeenBottle:
    axis_xy: tuple[float, float]


class WristLookout(StubLookout):
    """The wrist camera sees the bottle `shift` m along x from where the targets put it."""

    def __init__(self, shift: float):
        super().__init__()
        self.shift = shift

    def at_pregrasp(self, targets):
        x, y = targets.bottle.axis_xy
        return replace(targets, bottle=SeenBottle((x + self.shift, y)), grasp=Grasp(0.12))


@pytest.mark.parametrize("shift, replanned", [(0.004, False), (0.03, True)])
def test_the_wrist_camera_plans_again_only_for_a_bottle_that_moved(fake_robot_kitchen, shift, replanned):
    assert PARAMS.looks.grasp_replan_distance == 0.01  # a few mm are the cameras' scatter
    targets = StubTargets(Grasp(0.1), bottle=SeenBottle((0.3, 0.5)))
    seq, robot, actions = scripted(fake_robot_kitchen, lookout=WristLookout(shift), targets=targets)
    robot.liquid = liquid(38, 0)
    out = TASK.judge(seq.run(), robot)
    attempt, = out.attempts
    assert out.success and attempt.wrist_shift_m == pytest.approx(shift) and attempt.wrist_replanned is replanned
    # planned again: the new targets' first plan, at their grasp height
    assert attempt.grasp_height_m == pytest.approx(0.12 if replanned else 0.1)
    assert actions.plans["grasp"].grasp_height == pytest.approx(attempt.grasp_height_m)


# ------------------------------------------------------------------ the look before the pour
class Pour:
    def __init__(self, centre_xy, radius=0.05, rim_z=0.8):
        self.centre = np.array([*centre_xy, rim_z])
        self.radius, self.rim_z = radius, rim_z


class Container:
    """An obstacle of the target (its body, or its handle) or, `of_target` false, a neighbour's."""

    def __init__(self, centre_xy, of_target=True):
        self.centre_xy = np.asarray(centre_xy, dtype=float)
        self.of_target = of_target


@dataclass(frozen=True)
class PourTargets:
    pour: Any
    obstacles: tuple
    grasp: Any = Grasp(0.1)
    bottle: Any = None


class PourLookout(StubLookout):
    def __init__(self, centre_xy, radius=0.05, rim_z=0.8):
        super().__init__()
        self.centre_xy, self.radius, self.rim_z = centre_xy, radius, rim_z

    def before_pour(self, targets):
        # the body at the new opening, its handle 6 cm to one side of it, and a neighbour that stayed
        handle = np.asarray(self.centre_xy) + [0.06, 0.0]
        return PourTargets(Pour(self.centre_xy, self.radius, self.rim_z),
                           (Container(self.centre_xy), Container(handle), Container((0.4, 0.4), of_target=False)))


def moved_plan(plan, targets):
    return replace(plan, pour_placement=PourPlacement(0.0, 140.0, 0.01))


# (shift m, radius m, rim height m, replanned): 4 mm is scatter, 3 cm a move, 30 cm another object; so is an
# opening 3 cm narrower, or 16 cm above the rim
@pytest.mark.parametrize("shift, radius, rim_z, replanned", [(0.004, 0.05, 0.8, False), (0.03, 0.05, 0.8, True),
                                                             (0.03, 0.06, 0.81, True), (0.3, 0.05, 0.8, False),
                                                             (0.03, 0.02, 0.8, False), (0.03, 0.05, 0.96, False)])
def test_the_look_before_the_pour_plans_it_again_only_when_the_opening_moved(fake_robot_kitchen, monkeypatch,
                                                                             shift, radius, rim_z, replanned):
    import control.sequencer as sequencer

    looks = PARAMS.looks
    assert (looks.pour_replan_distance, looks.pour_gate, looks.pour_size_gate) == (0.01, 0.15, 0.015)
    moved_to = []
    monkeypatch.setattr(sequencer, "move_obstacle", lambda model, index, xy: moved_to.append((index, tuple(xy))))
    targets = PourTargets(Pour((0.1, 0.5)), (Container((0.1, 0.5)),))
    planner = ScriptedPlanner(targets, replanned=moved_plan)
    seq, robot, actions = scripted(fake_robot_kitchen, lookout=PourLookout((0.1, 0.5 + shift), radius, rim_z),
                                   planner=planner, ik=PostureIK())
    robot.liquid = liquid(38, 0)
    out = TASK.judge(seq.run(), robot)
    assert out.success and out.pour_target_shift_m == pytest.approx(shift) and out.pour_replanned is replanned
    first_plan = actions.plans["lift"]
    if replanned:
        # planned over the new look's opening; the target's body and its handle move in the IK model, the
        # neighbour does not; the transport, the tilt and the return run the new pour, the place the same plan
        assert [t.pour.centre[:2].tolist() for t in planner.replanned_over] == [pytest.approx([0.1, 0.5 + shift])]
        assert moved_to == [(0, pytest.approx((0.1, 0.5 + shift))), (1, pytest.approx((0.16, 0.5 + shift)))]
        assert actions.plans["transport"] == actions.plans["tilt"] == moved_plan(first_plan, None)
        assert out.pour_placement == PourPlacement(0.0, 140.0, 0.01) and actions.plans["place"] == first_plan
    else:
        assert planner.replanned_over == [] and moved_to == [] and actions.plans["transport"] == first_plan


def test_a_pour_that_no_yaw_reaches_after_the_container_moved_fails_ik_infeasible(fake_robot_kitchen, monkeypatch):
    import control.sequencer as sequencer
    from control.outcome import PlanInfeasible

    monkeypatch.setattr(sequencer, "move_obstacle", lambda model, index, xy: None)
    targets = PourTargets(Pour((0.1, 0.5)), (Container((0.1, 0.5)),))
    planner = ScriptedPlanner(targets, replanned=lambda plan, t: PlanInfeasible("pour yaw 0 deg: blocked"))
    seq, robot, actions = scripted(fake_robot_kitchen, lookout=PourLookout((0.1, 0.53)), planner=planner,
                                   ik=PostureIK())
    out = TASK.judge(seq.run(), robot)
    assert actions.ran[-1] == "look" and out.failure_reason is FailureReason.IK_INFEASIBLE
    assert out.failure_detail == "look: the container moved 3.0 cm: pour yaw 0 deg: blocked"


def test_the_loop_reports_the_plan_it_picked_up_with(fake_robot_kitchen):
    seq, robot, actions = scripted(fake_robot_kitchen, plans=2)
    run = seq.run()
    assert actions.plans["approach"] == StubPlan(grasp_height=0.1) and run.pour_placement == StubPlan().pour_placement
