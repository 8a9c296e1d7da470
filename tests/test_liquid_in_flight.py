"""`LiquidMetrics.in_flight_fraction`: a particle outside the container and the bottle is in flight while it moves
and touches no surface, and spilled once it has landed or come to rest."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from sim import KitchenSim


@pytest.fixture(scope="module")
def sim():
    sim = KitchenSim()
    sim.reset(0)
    return sim


def _place_particle(sim: KitchenSim, position: np.ndarray, velocity: np.ndarray) -> None:
    """Put liquid particle 0 at `position` (world, m) with linear `velocity` (m/s) and recompute contacts."""
    m, d = sim.model, sim.data
    joint = m.body_jntadr[sim.model.body(sim.scene.particle_bodies[0]).id]
    qpos, dof = m.jnt_qposadr[joint], m.jnt_dofadr[joint]
    d.qpos[qpos:qpos + 3] = position
    d.qpos[qpos + 3:qpos + 7] = [1.0, 0.0, 0.0, 0.0]
    d.qvel[dof:dof + 6] = [*velocity, 0.0, 0.0, 0.0]
    mujoco.mj_forward(m, d)


def _floor_point(sim: KitchenSim) -> np.ndarray:
    """A point on the kitchen floor plane, far from the counter, where a particle rests touching the floor."""
    m = sim.model
    plane = int(np.nonzero(m.geom_type == mujoco.mjtGeom.mjGEOM_PLANE)[0][0])
    r = sim.config.liquid.particle_radius
    return np.array([1.5, -1.5, float(sim.data.geom_xpos[plane][2]) + r - 0.0005])


def test_a_falling_particle_is_in_flight_not_spilled(sim):
    n = len(sim.scene.particle_bodies)
    bottle_top = sim.object_pose("bottle")[0] + [0.0, 0.0, 0.45]  # well above the bottle, outside every vessel
    _place_particle(sim, bottle_top, np.array([0.0, 0.0, -1.0]))
    lm = sim.liquid_metrics()
    assert lm.in_flight_fraction == pytest.approx(1 / n)
    assert lm.spilled_fraction == pytest.approx(0.0)
    total = lm.poured_fraction + lm.spilled_fraction + lm.in_bottle_fraction + lm.in_flight_fraction
    assert total == pytest.approx(1.0)


def test_a_particle_at_rest_outside_is_spilled(sim):
    n = len(sim.scene.particle_bodies)
    _place_particle(sim, sim.object_pose("bottle")[0] + [0.0, 0.0, 0.45], np.zeros(3))  # slower than the threshold
    lm = sim.liquid_metrics()
    assert lm.in_flight_fraction == 0.0 and lm.spilled_fraction == pytest.approx(1 / n)


def test_a_particle_sliding_on_a_surface_has_landed(sim):
    # the particles are frictionless: one that landed slides on, fast, yet it is spilled
    n = len(sim.scene.particle_bodies)
    _place_particle(sim, _floor_point(sim), np.array([0.3, 0.0, 0.0]))
    assert sim.particle_speeds()[0] == pytest.approx(0.3)
    lm = sim.liquid_metrics()
    assert lm.in_flight_fraction == 0.0 and lm.spilled_fraction == pytest.approx(1 / n)
