"""control.actions: the arm's actions on the real simulator, on a plan for the oracle's targets."""

from __future__ import annotations

import mink
import numpy as np
import pytest

from control.ik import pose_error
from tests.oracle_control import oracle_control


@pytest.fixture(scope="module")
def picked_and_poured():
    """Seed 1's cup: the approach, 0.5 s at rest at the grasp, the grasp, a lift, 0.5 m of transport (0.25 m
    sideways and back), the transport to the pour start, the tilt and the hold, with what each left measured."""
    from sim import KitchenSim

    sim = KitchenSim()
    sim.reset(1, target="cup")
    control = oracle_control(sim)
    plan, act, sk = control.planner.plan(), control.actions, control.skills
    seen = {}
    assert act.to_approach_start(plan).ok and act.close_in(plan).ok
    assert sk.hold(0.5).ok
    seen["rest_error_m"] = pose_error(sk.measured_tool_pose(), plan.grasp)[0]
    assert act.grasp(plan, control.targets.bottle).ok
    assert sk.move_to(plan.lift, max_speed=0.15).ok
    seen["lifted_z"] = sim.object_pose("bottle")[0][2]
    lift = plan.lift
    side = np.cross([0.0, 0.0, 1.0], lift.rotation().as_matrix()[:, 2])
    away = mink.SE3.from_rotation_and_translation(lift.rotation(), lift.translation() + side / np.linalg.norm(side)
                                                  * 0.25)
    assert sk.move_to(away).ok and sk.move_to(lift).ok
    seen["held_after_carry"] = sk.held_body()
    seen["bottle_from_hand_m"] = np.linalg.norm(sim.object_pose("bottle")[0][:2] -
                                                sk.measured_tool_pose().translation()[:2])
    assert act.transport(plan).ok and act.tilt(plan).ok and act.hold().ok
    seen["liquid"] = sim.liquid_metrics()
    seen["held_after_pour"] = sk.held_body()
    seen["tracking"] = sk.tracking.summary()
    seen["bottle"] = sim.model.body("bottle").id
    seen["surface_z"] = sim.config.workspace.surface_height
    yield seen
    sim.close()


@pytest.mark.slow
def test_the_tool_rests_within_5mm_of_the_grasp_before_the_fingers_close(picked_and_poured):
    assert picked_and_poured["rest_error_m"] < 0.005


@pytest.mark.slow
def test_the_lift_raises_the_bottle_off_the_counter(picked_and_poured):
    assert picked_and_poured["lifted_z"] > picked_and_poured["surface_z"] + 0.03


@pytest.mark.slow
def test_the_grasp_holds_the_bottle_through_half_a_metre_of_transport(picked_and_poured):
    assert picked_and_poured["held_after_carry"] == picked_and_poured["bottle"]
    assert picked_and_poured["bottle_from_hand_m"] < 0.08


@pytest.mark.slow
def test_the_tilt_and_hold_pour_most_of_the_liquid_into_the_cup(picked_and_poured):
    assert picked_and_poured["liquid"].poured_fraction >= 0.8, picked_and_poured["liquid"]
    assert picked_and_poured["held_after_pour"] == picked_and_poured["bottle"]


@pytest.mark.slow
def test_the_servo_tracks_within_5mm_on_average_at_rest(picked_and_poured):
    assert picked_and_poured["tracking"]["rest_pos_mean_m"] < 0.005


@pytest.mark.slow
def test_a_held_bellied_jar_stays_put_in_the_fingers(kitchen_scene):
    """Seed 8140's jar (its body narrows above the grasp) held up for 6 s: it stays within 3 mm of where the
    fingers took it. With the kitchen MJCF's finger gain (500 N/m, ~16 N per finger) it crept ~2 mm/s down the
    fingers under pyramidal cones until they reached its shoulder and it dropped."""
    sim = kitchen_scene(8140)
    assert sim.scene.objects[0].family == "jar"
    control = oracle_control(sim)
    plan, act, sk = control.planner.plan(), control.actions, control.skills
    assert act.to_approach_start(plan).ok and act.close_in(plan).ok and act.grasp(plan, control.targets.bottle).ok
    assert sk.move_to(plan.lift, max_speed=0.15).ok

    def bottle_in_hand() -> np.ndarray:
        hand = sk.measured_tool_pose()
        return hand.rotation().inverse().apply(sim.object_pose("bottle")[0] - hand.translation())

    start = bottle_in_hand()
    assert sk.hold(6.0).ok
    assert sk.held_body() == sim.model.body("bottle").id
    assert np.linalg.norm(bottle_in_hand() - start) < 0.003, (start, bottle_in_hand())
