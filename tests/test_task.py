"""control.task: the pour task's verdict on what the controller's run left in the world."""

from __future__ import annotations

import numpy as np
import pytest

from control import FAILURE_REASONS, ControlRun
from tests.fake_control import TASK, FakeRobot, Liquid, liquid

STEP_REASONS = ("ik_infeasible", "grasp_failed", "grasp_slipped", "sim_unstable", "timeout")  # what skills return
VERDICT = TASK.params


def ran(reason: str | None = None, detail: str = "", dropped: bool = False) -> ControlRun:
    """A run that ended with `reason` (None: every phase ran)."""
    return ControlRun(reason, detail, {"tilt": 3.5}, {"rest_pos_mean_m": 0.001}, {"count": 9.0}, dropped, 2.0)


def test_a_dropped_bottle_is_a_failure_even_when_the_liquid_landed_in_the_container(fake_robot_kitchen):
    robot = FakeRobot(fake_robot_kitchen)
    robot.liquid = liquid(40, 0)
    out = TASK.judge(ran(dropped=True), robot)
    assert not out.success and out.bottle_dropped
    assert out.failure_reason == "grasp_slipped" and out.failure_detail == "the bottle left the hand"


def test_an_unstable_simulation_fails_even_with_the_liquid_poured(fake_robot_kitchen):
    robot = FakeRobot(fake_robot_kitchen)
    robot.liquid, robot.unstable = liquid(40, 0), "non-finite state (NaN or inf in qpos/qvel)"
    out = TASK.judge(ran(), robot)
    assert not out.success and out.failure_reason == "sim_unstable"
    assert out.failure_detail == "non-finite state (NaN or inf in qpos/qvel)"


def test_the_runs_own_failure_stands_over_the_liquid_and_the_simulation(fake_robot_kitchen):
    robot = FakeRobot(fake_robot_kitchen)
    robot.liquid, robot.unstable = liquid(40, 0), "exploded"
    out = TASK.judge(ran("grasp_failed", "grasp: finger gap 2 mm", dropped=True), robot)
    assert (out.failure_reason, out.failure_detail) == ("grasp_failed", "grasp: finger gap 2 mm")


def test_the_result_carries_the_runs_report(fake_robot_kitchen):
    robot = FakeRobot(fake_robot_kitchen)
    robot.liquid = liquid(38, 1)
    out = TASK.judge(ran(), robot)
    assert out.success and (out.phase_times, out.tracking, out.ik_time_ms) == ({"tilt": 3.5},
                                                                              {"rest_pos_mean_m": 0.001},
                                                                              {"count": 9.0})
    assert (out.poured_fraction, out.spilled_fraction, out.in_bottle_fraction) == (38 / 40, 1 / 40, 1 / 40)


@pytest.mark.parametrize("poured, spilled, reason", [
    (32, 0, None),  # exactly success_poured_fraction (0.8) poured: success
    (31, 9, "spilled"), (31, 5, "spilled"),  # spilled at least as much as is left in the bottle
    (30, 5, "spilled"),  # spilled == left in the bottle: spilled
    (30, 4, "timeout"),  # less spilled than left in the bottle: the pour did not finish
    (4, 9, "spilled"),  # more than spill_fraction_limit (0.2) spilled, though more is left in the bottle
    (4, 8, "timeout"),  # exactly spill_fraction_limit spilled, more left in the bottle
    (0, 0, "timeout"),  # nothing left the bottle
])
def test_the_final_liquid_decides_between_success_spilled_and_timeout(fake_robot_kitchen, poured, spilled, reason):
    assert VERDICT.success_poured_fraction == 0.8 and VERDICT.spill_fraction_limit == 0.2  # the cases' premise
    robot = FakeRobot(fake_robot_kitchen)
    robot.liquid = liquid(poured, spilled)
    out = TASK.judge(ran(), robot)
    assert out.failure_reason == reason and out.success == (reason is None)
    if reason is not None:
        assert out.failure_detail == (f"poured {poured / 40:.2f}, spilled {spilled / 40:.2f}, "
                                      f"left in bottle {(40 - poured - spilled) / 40:.2f}")


def test_no_random_ending_is_a_failure_without_a_reason_or_a_success_with_one(fake_robot_kitchen):
    """Property over 3000 random endings (seeded): random liquid fractions, stability, a dropped bottle or not,
    and a random failure of the run (or none)."""
    rng = np.random.default_rng(20)
    robot = FakeRobot(fake_robot_kitchen)
    for _ in range(3000):
        poured, spilled, in_bottle = rng.dirichlet(rng.uniform(0.2, 3.0, 3))
        robot.liquid = Liquid(float(poured), float(spilled), float(in_bottle))
        robot.unstable = "exploded" if rng.random() < 0.2 else None
        dropped = bool(rng.random() < 0.2)
        given = None if rng.random() < 0.5 else str(rng.choice(STEP_REASONS))
        out = TASK.judge(ran(given, dropped=dropped), robot)
        assert out.success == (out.failure_reason is None)
        assert out.success or out.failure_reason in set(FAILURE_REASONS) - {"error"}, out.failure_reason
        if given is not None:
            assert out.failure_reason == given  # the first cause is the one reported
        if out.success:
            assert poured >= VERDICT.success_poured_fraction and robot.unstable is None and not dropped
        else:
            assert given is not None or dropped or robot.unstable is not None or \
                poured < VERDICT.success_poured_fraction

