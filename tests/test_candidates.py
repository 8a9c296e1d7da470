"""control.candidates and control.pour_planning: which candidate plans are made, in which order, and the pour's
geometry; on stand-in targets (milliseconds) and on the seed-1 kitchen's oracle targets."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pytest

from control import PlanInfeasible
from control.candidates import CandidatePlanner
from control.ik import pose_error
from control.outcome import PourInfeasible, PourPlacement
from control.plan import PourPlan
from control.pour_planning import PlannedPour
from tests.fake_control import FRANKA, PARAMS, PostureIK, StubIK, StubPlan
from tests.oracle_control import CONTROL, oracle_control


# ------------------------------------------------------------------ grasp heights as plan candidates
@dataclass(frozen=True)
class ProfiledBottle:
    """A bottle standing on z = 0 whose measured radius narrows from 3.3 cm at its foot to 2.8 cm at 12 cm."""

    bottom_z: float = 0.0
    shoulder_z: float = 0.12
    profile_z: tuple[float, ...] = (0.0, 0.12)
    profile_radius: tuple[float, ...] = (0.033, 0.028)


@dataclass(frozen=True)
class RaisedGrasp:
    height: float = 0.07
    width: float = 2 * (0.033 - 0.005 * 0.07 / 0.12)  # the profile's diameter at 7 cm
    position: tuple[float, ...] = (0.3, 0.5, 0.07)


@dataclass(frozen=True)
class BottleTargets:
    bottle: Any = ProfiledBottle()
    grasp: Any = RaisedGrasp()
    obstacles: tuple = ()


def planner(targets=BottleTargets(), params=PARAMS, ik=None, pour_planner=None) -> CandidatePlanner:
    return CandidatePlanner(ik or StubIK(), targets, np.zeros(3), params, FRANKA, pour_planner)


def test_grasp_heights_go_up_the_body_from_perceptions_choice_and_stop_below_the_shoulder():
    assert PARAMS.grasp.raises == (0.0, 0.025, 0.05) and PARAMS.grasp.top_margin == 0.02
    # 7 cm, 9.5 cm; 12 cm would put the fingers on the shoulder (top of the body 12 cm, less 2 cm)
    assert planner().grasp_heights() == pytest.approx([0.07, 0.095])


def test_the_grasp_width_is_the_measured_bodys_at_each_height():
    plans = planner()
    assert plans.grasp_width(0.07) == pytest.approx(RaisedGrasp.width)  # the targets' own width at their height
    assert plans.grasp_width(0.095) == pytest.approx(2 * (0.033 - 0.005 * 0.095 / 0.12))  # narrower up the body


@dataclass(frozen=True)
class RoundBottle:
    """A round flask's measured body on z = 0: 3.2 cm radius up to 8 cm, narrowing 2.5 mm per cm above it."""

    bottom_z: float = 0.0
    shoulder_z: float = 0.16
    profile_z: tuple[float, ...] = (0.0, 0.08, 0.16)
    profile_radius: tuple[float, ...] = (0.032, 0.032, 0.012)


def test_a_raise_onto_a_body_that_narrows_above_the_fingers_is_not_tried():
    """A flask grasped 2.5 cm above its chosen height, where the body narrows by ~5 mm over the pads, slides down
    the fingers. Raises go only where it narrows by at most `grasp.raise_max_narrowing` (2 mm) over the pads
    (+-1 cm): here 7 cm (perception's choice) and 7.5 cm stay (0 and 1.25 mm), 10.5 and 13 cm do not (5 mm)."""
    assert (PARAMS.grasp.raise_max_narrowing, PARAMS.grasp.pad_half_height) == (0.002, 0.01)
    params = replace(PARAMS, grasp=replace(PARAMS.grasp, raises=(0.0, 0.005, 0.035, 0.06)))
    plans = planner(BottleTargets(RoundBottle()), params)
    assert plans.grasp_heights() == pytest.approx([0.07, 0.075])
    assert plans.narrowing(0.105) == pytest.approx(0.005) and plans.narrowing(0.06) == pytest.approx(0.0)


def test_a_blocked_grasp_height_gives_way_to_a_higher_one_only_when_no_approach_is_feasible(monkeypatch):
    plans, tried = planner(), []

    def candidate(pitch, yaw, height, pour_yaw):
        tried.append((pitch, yaw, round(height, 4)))
        if height < 0.08 or yaw != 0.0:  # a hammer's head beside the bottle blocks every approach at 7 cm
            raise PlanInfeasible("grasp pose unreachable (13 mm, 0 deg)")
        return StubPlan(pitch, yaw, height)

    monkeypatch.setattr(plans, "candidate", candidate)
    first = plans.plan()
    per_height = len(PARAMS.approach.pitches) * len(PARAMS.approach.yaws)
    assert len(tried) == per_height + 1  # every pitch and yaw at 7 cm first, then the first one at 9.5 cm
    assert {h for _, _, h in tried[:per_height]} == {0.07} and first.grasp_height == pytest.approx(0.095)


def test_when_no_candidate_is_feasible_the_failure_names_the_first_ones(monkeypatch):
    plans = planner()
    monkeypatch.setattr(plans, "candidate", lambda pitch, yaw, height, pour_yaw:
                        (_ for _ in ()).throw(PlanInfeasible("grasp pose unreachable")))
    with pytest.raises(PlanInfeasible, match=r"^pitch 0 yaw 0 deg at 7\.0 cm: grasp pose unreachable; .* more\)$"):
        plans.plan()


class HandleIK(StubIK):
    """Plans are feasible only once the container's handle is no longer avoided (a bottle against its end)."""

    def __init__(self):
        super().__init__()
        self.dropped: list[int] = []

    def drop_obstacles(self, indices):
        self.dropped.extend(indices)


class Container:
    """An obstacle of the target (its body, or its handle) or, `of_target` false, a neighbour's."""

    def __init__(self, centre_xy, of_target=True):
        self.centre_xy = np.asarray(centre_xy, dtype=float)
        self.of_target = of_target


@pytest.mark.parametrize("handle_blocks", [True, False])
def test_plans_touch_the_containers_handle_only_when_no_plan_clear_of_it_is_feasible(monkeypatch, handle_blocks):
    """A jar 1 cm from a pan handle's end is reachable only with the hand over the handle. Every candidate is
    tried clear of the handle first; then the handle (the target's obstacle after its body, and not a
    neighbour's) is dropped from the IK's obstacles, once, and the plans made so say so; clear plans are taken
    as before."""
    body, handle, knife = Container((0.1, 0.5)), Container((0.16, 0.5)), Container((0.4, 0.4), of_target=False)
    targets = replace(BottleTargets(), obstacles=(body, knife, handle))
    per_height = len(PARAMS.approach.pitches) * len(PARAMS.approach.yaws)
    ik = HandleIK()
    plans, tried = planner(targets, ik=ik), []

    def candidate(pitch, yaw, height, pour_yaw):
        tried.append(bool(ik.dropped))
        if handle_blocks and not ik.dropped:
            raise PlanInfeasible("grasp pose unreachable (28 mm, 1 deg)")
        return StubPlan(pitch, yaw, height)

    monkeypatch.setattr(plans, "candidate", candidate)
    made = plans.plans()
    first = next(made)
    if handle_blocks:
        assert tried == [False] * (per_height * len(plans.grasp_heights())) + [True]
        assert ik.dropped == [2] and first.may_touch_target_handle
        assert next(made).may_touch_target_handle and ik.dropped == [2]  # dropped once
    else:
        assert tried == [False] and ik.dropped == [] and not first.may_touch_target_handle


# ------------------------------------------------------------------ the pour planned again
class YawPourPlanner:
    """A pour planner whose pours are feasible only from `feasible_deg`; it notes every yaw tried (deg)."""

    def __init__(self, feasible_deg):
        self.feasible_deg, self.tried = feasible_deg, []

    def plan(self, targets, grasp, lift, mouth_tool, q_grasp, q_lift, pour_yaw):
        self.tried.append(round(float(np.degrees(pour_yaw)), 6))
        if self.tried[-1] not in self.feasible_deg:
            raise PourInfeasible("blocked")
        return PlannedPour("over", "start", "tilt", PourPlacement(self.tried[-1], 140.0, 0.0))


@pytest.mark.parametrize("feasible_yaws_deg, placed_deg", [((-30.0, 0.0, 30.0), -30.0), ((0.0, 45.0), 0.0),
                                                             ((45.0,), 45.0), ((), None)])
def test_a_pour_planned_again_keeps_its_side_and_turns_only_when_that_side_is_blocked(feasible_yaws_deg,
                                                                                      placed_deg):
    """The plan poured from -30 deg; planned again, the pour keeps -30 when it can, otherwise takes the first
    feasible of `pour.yaws`; with none feasible it fails naming every yaw tried."""
    params = replace(PARAMS, pour=replace(PARAMS.pour, yaws=tuple(np.radians([0.0, 30.0, -30.0, -60.0, 45.0,
                                                                              -90.0]))))
    pour = YawPourPlanner(feasible_yaws_deg)
    plans = planner(params=params, ik=PostureIK(), pour_planner=pour)
    plan = PourPlan(*(["old"] * 9), approach_q=None, grasp_q=None, mouth_in_tool=None, base_in_tool=None,
                    pour_placement=PourPlacement(-30.0, -140.0, 0.0))
    every = [-30.0] + [round(float(np.degrees(y)), 6) for y in params.pour.yaws if not np.isclose(np.degrees(y), -30)]
    if placed_deg is None:
        with pytest.raises(PlanInfeasible) as err:
            plans.replan_pour(plan)
        assert pour.tried == every and all(f"pour yaw {y:.0f} deg: blocked" in err.value.detail for y in every)
        return
    again = plans.replan_pour(plan)
    assert again.pour_placement.yaw_deg == placed_deg and pour.tried == every[:every.index(placed_deg) + 1]
    assert (again.over, again.pour_start, again.pour, again.grasp) == ("over", "start", "tilt", "old")


# ------------------------------------------------------------------ on the seed-1 kitchen's oracle targets
@pytest.fixture(scope="module")
def cup_control(seed1_cup_kitchen):
    return seed1_cup_kitchen, oracle_control(seed1_cup_kitchen)


# every pour yaw the YAML's comment lists (the shipped tuning pours radially only): 0, +30, -30, -60, +45, -90 deg
TURNED_POUR_YAWS = tuple(math.radians(d) for d in (0.0, 30.0, -30.0, -60.0, 45.0, -90.0))


def _swing(plan, base_xy: np.ndarray) -> tuple[float, float]:
    """At full tilt, the bottle base's horizontal offset from the mouth: (along the radial robot base ->
    container direction, across it), m."""
    full = plan.pour.pose_at(1.0)
    offset = (full.apply(plan.base_in_tool) - full.apply(plan.mouth_in_tool))[:2]
    radial = np.asarray(plan.pour.mouth_end)[:2] - base_xy
    radial /= np.linalg.norm(radial)
    return float(offset @ radial), float(abs(radial[0] * offset[1] - radial[1] * offset[0]))


def test_a_turned_pour_swings_the_bottle_out_over_another_side_of_the_container(cup_control):
    """The pour yaw turns the hand, and the tilt axis with it: at yaw 0 the bottle's body swings out across the
    robot's line to the container; turned 90 degrees it swings along that line (towards or away from the robot);
    the mouth ends over the opening either way."""
    sim, control = cup_control
    base_xy = np.asarray(sim.config.robot.base_position)[:2]
    radial_plan = control.planner.candidate(0.0, 0.0, None, 0.0)
    turned = control.planner.candidate(0.0, 0.0, None, -math.pi / 2)
    assert radial_plan.pour_placement.yaw_deg == 0.0 and turned.pour_placement.yaw_deg == pytest.approx(-90.0)
    along, across = _swing(radial_plan, base_xy)
    assert across > 0.05 and abs(along) < 0.01
    along, across = _swing(turned, base_xy)
    assert abs(along) > 0.05 and across < 0.01
    for plan in (radial_plan, turned):
        assert np.asarray(plan.pour.mouth_end)[:2] == pytest.approx(np.asarray(control.targets.pour.centre)[:2],
                                                                    abs=1e-6)


def test_pick_ups_whose_pour_is_blocked_pour_from_the_next_yaw_only_after_every_radial_plan_failed(cup_control,
                                                                                                    monkeypatch):
    """With every radial pour refused, every pick-up candidate is tried at the radial yaw first, then the first
    one that could pick the bottle up pours from the next of `pour.yaws` (+30 deg); a candidate whose pick-up
    failed is not tried again."""
    sim, control = cup_control
    base_xy = np.asarray(sim.config.robot.base_position)[:2]
    radial = np.asarray(control.targets.pour.centre)[:2] - base_xy
    radial /= np.linalg.norm(radial)
    params = replace(control.planner.params, pour=replace(control.planner.params.pour, yaws=TURNED_POUR_YAWS))
    plans = CandidatePlanner(control.ik, control.targets, control.planner.base, params, FRANKA,
                             control.planner.pour_planner)
    pour, choose, candidate, calls = plans.pour_planner, plans.pour_planner.choose_pour, plans.candidate, []

    def choose_blocked(targets, start, mouth_tool, axis, *args):
        if abs(float(np.asarray(axis)[:2] @ radial)) > 0.999:
            raise PourInfeasible("blocked for the test")
        return choose(targets, start, mouth_tool, axis, *args)

    def candidate_logged(pitch, yaw, height, pour_yaw):
        try:
            plan = candidate(pitch, yaw, height, pour_yaw)
        except PlanInfeasible as err:
            calls.append((pitch, yaw, height, pour_yaw, type(err).__name__))
            raise
        calls.append((pitch, yaw, height, pour_yaw, "ok"))
        return plan

    monkeypatch.setattr(pour, "choose_pour", choose_blocked)
    monkeypatch.setattr(plans, "candidate", candidate_logged)
    plan = plans.plan()
    n_candidates = len(plans.grasp_heights()) * len(params.approach.pitches) * len(params.approach.yaws)
    first_pass = calls[:n_candidates]
    assert all(c[3] == 0.0 for c in first_pass) and all(c[4] != "ok" for c in first_pass)
    first_picked_up = next(c[:3] for c in first_pass if c[4] == "PourInfeasible")
    assert calls[n_candidates:] == [(*first_picked_up, params.pour.yaws[1], "ok")]
    assert plan.pour_placement.yaw_deg == pytest.approx(math.degrees(params.pour.yaws[1])) == pytest.approx(30.0)
    axis = np.asarray(plan.pour.axis)[:2]
    assert float(axis @ radial) == pytest.approx(math.cos(math.radians(30.0)), abs=1e-6)


def test_planning_leaves_the_ik_as_it_found_it(cup_control):
    _, control = cup_control
    q = control.ik.q.copy()
    control.planner.plan()
    assert control.ik.q == pytest.approx(q) and not control.ik.carrying


@pytest.mark.slow
def test_a_pour_whose_untilt_cannot_come_back_is_refused_before_the_arm_moves(kitchen_scene):
    """Held by the level approach, seed 8207's wine bottle tilts into the cup beside the robot, but on the way
    back upright the arm takes another configuration and the bottle stops 7.5 mm from the robot's base, 10 mm
    short of the pour's start. The plan's rehearsal holds the bottle in the hand and runs the untilt too: the
    level approach is refused and the plan chosen instead comes back upright within the skills' tolerance."""
    from control.candidates import carry_in_ik

    sim = kitchen_scene(8207)
    assert sim.scene.target == "cup" and sim.scene.objects[0].family == "wine"
    control = oracle_control(sim)
    ik = control.ik
    with pytest.raises(PlanInfeasible, match="no tilt direction"):
        control.planner.candidate(0.0, 0.0)
    plan = control.planner.plan()
    assert (plan.approach_pitch, plan.approach_yaw) != (0.0, 0.0)
    # the chosen plan's tilt and untilt through the IK with the bottle in the hand, as the episode runs them
    ik.reset(plan.grasp_q)
    carry_in_ik(ik, FRANKA, control.targets.bottle, plan.mouth_in_tool, plan.base_in_tool)
    assert ik.solve(plan.pour.pose_at(0.0), max_iterations=400).converged
    dt, pour = CONTROL.skills.control_dt, CONTROL.sequencer.pour
    for motion in (plan.pour, plan.pour.reversed(pour.untilt_time)):
        for k in range(1, int(np.ceil(motion.duration / dt)) + 1):
            ik.step(motion.pose(k * dt), dt)
    for _ in range(int(round(pour.untilt_settle / dt))):
        ik.step(plan.pour_start, dt)
    assert pose_error(ik.tool_pose(), plan.pour_start)[0] <= CONTROL.skills.ik_position_tolerance
