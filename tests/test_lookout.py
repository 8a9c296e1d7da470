"""pour.episode.EpisodeLookout: the closed loop's new looks, on the real simulator."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from pour.episode import EpisodeLookout
from tests.oracle_control import GEOMETRY, oracle_control


@pytest.mark.parametrize("family_set, seed", [("train", 0), pytest.param("train", 2, marks=pytest.mark.slow),
                                              pytest.param("novel", 1, marks=pytest.mark.slow),
                                              pytest.param("novel", 3, marks=pytest.mark.slow)])
def test_the_wrist_camera_at_the_approach_finds_the_bottle_where_it_stands(kitchen_scene, family_set, seed):
    """The look from the approach's first pose (`at_pregrasp`, the wrist camera's depth fitted with the bottle's
    known shape): where the scene camera put it, and 3 cm away after it slid, the axis to 2 mm of the
    simulator's, and the grasp moved with it."""
    sim = kitchen_scene(seed, family_set=family_set)
    control = oracle_control(sim)
    plan = control.planner.plan()
    arm = [sim.model.joint(j).qposadr[0] for j in sim.config.robot.arm_joints]
    sim.data.qpos[arm] = plan.approach_q
    mujoco.mj_forward(sim.model, sim.data)
    base = np.asarray(sim.config.robot.base_position)
    lookout = EpisodeLookout(None, lambda: sim.render(sim.wrist_camera, rgb=False, depth=True, labels=False),
                             sim.scene.target, base, GEOMETRY)
    targets = control.targets
    still = lookout.at_pregrasp(targets)
    truth = sim.object_pose("source")[0][:2]
    assert np.linalg.norm(still.bottle.axis_xy - truth) < 0.002
    moved = sim.shift_object("source", 0.03, np.random.default_rng(seed))
    assert moved is not None
    mujoco.mj_forward(sim.model, sim.data)
    slid = lookout.at_pregrasp(targets)
    truth = sim.object_pose("source")[0][:2]
    assert np.linalg.norm(slid.bottle.axis_xy - truth) < 0.002
    assert slid.grasp.position[:2] == pytest.approx(slid.bottle.axis_xy) and slid.pour is targets.pour
    assert slid.grasp.height == pytest.approx(targets.grasp.height)  # the same bottle: the same grasp height
