"""sim.env liquid metrics on hand-placed particles: poured, spilled and in-bottle fractions must be exact.

Every particle is put at a known place (free-joint qpos, then `mj_forward`; nothing is simulated), for every
container kind the task names: in the bottle, in the container, above the rim, on the counter, beside the
container, in flight, and in the bottle while the bottle stands inside the container. Places are chosen well
clear of every boundary (at least a particle radius), so the expected class of each particle does not depend on
how the boundary itself is drawn. Object frames: origin at the base centre, z up along the object's axis; metres.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from sim import KitchenSim, TaskConfig
from sim.kitchen import ObjectInstance

CONTAINER_KINDS = TaskConfig.load().task.targets  # every container an episode can name
SEED = 4


@pytest.fixture(scope="module", params=CONTAINER_KINDS)
def scene(request) -> tuple[KitchenSim, np.ndarray]:
    """A bottle and a container of each kind (no distractors), with the settled state to restore."""
    sim = KitchenSim(target=request.param, distractor_count=0)
    sim.reset(SEED)
    return sim, sim.data.qpos.copy()


def _restored(scene: tuple[KitchenSim, np.ndarray]) -> KitchenSim:
    sim, qpos = scene
    sim.data.qpos[:] = qpos
    sim.data.qvel[:] = 0.0
    mujoco.mj_forward(sim.model, sim.data)
    return sim


def _free_qpos(sim: KitchenSim, body_name: str) -> int:
    body = sim.model.body(body_name)
    return int(sim.model.jnt_qposadr[sim.model.body_jntadr[body.id]])


def _place_particles(sim: KitchenSim, world_points: np.ndarray) -> None:
    """Put every particle at one of `world_points` (N, 3), in the order of the scene's particle bodies."""
    assert world_points.shape == (len(sim.scene.particle_bodies), 3)
    for name, point in zip(sim.scene.particle_bodies, world_points):
        adr = _free_qpos(sim, name)
        sim.data.qpos[adr:adr + 7] = [*point, 1.0, 0.0, 0.0, 0.0]
    mujoco.mj_forward(sim.model, sim.data)


def _place_body(sim: KitchenSim, obj: ObjectInstance, position: np.ndarray, quat_wxyz: np.ndarray) -> None:
    adr = _free_qpos(sim, obj.name)
    sim.data.qpos[adr:adr + 7] = [*position, *quat_wxyz]
    mujoco.mj_forward(sim.model, sim.data)


def _to_world(sim: KitchenSim, obj: ObjectInstance, local: np.ndarray) -> np.ndarray:
    """Points given in `obj`'s frame (N, 3) in world coordinates."""
    body = sim.model.body(obj.name).id
    return np.atleast_2d(local) @ sim.data.xmat[body].reshape(3, 3).T + sim.data.xpos[body]


def _ring(radius: float, z: float, count: int, phase: float = 0.0) -> np.ndarray:
    """`count` points on a horizontal circle of `radius` at height z (object frame)."""
    a = phase + 2 * np.pi * np.arange(count) / max(count, 1)
    return np.column_stack([radius * np.cos(a), radius * np.sin(a), np.full(count, z)])


def _reach(obj: ObjectInstance) -> float:
    """Horizontal distance (m) from the object's axis that bounds its whole footprint (a pan's handle included)."""
    return max(math.hypot(x, y) + r for x, y, r in obj.geometry.footprint.circles)


def _bottle_interior(sim: KitchenSim, count: int) -> np.ndarray:
    """Points (bottle frame) in the bottle's body, half way up, well inside its walls."""
    g, r_p = sim.object("bottle").geometry, sim.config.liquid.particle_radius
    z = np.linspace(g.floor_height + 2 * r_p, 0.5 * g.rim_height, count)
    return np.column_stack([_ring(0.4 * g.inner_floor_radius, 0.0, count, 0.3)[:, :2], z])


def _container_interior(sim: KitchenSim, count: int, radius: float | None = None) -> np.ndarray:
    """Points (container frame) inside the container's inner volume, between the floor and the rim: at radii up
    to 80% of the narrower of its floor and rim radii, or all at `radius`."""
    g, r_p = sim.object("target").geometry, sim.config.liquid.particle_radius
    r_max = 0.8 * min(g.inner_floor_radius, g.inner_rim_radius)
    z = np.linspace(g.floor_height + r_p, g.rim_height - 2 * r_p, count)
    r = np.linspace(0.0, r_max, count) if radius is None else np.full(count, radius)
    a = 2 * np.pi * np.arange(count) / count
    return np.column_stack([r * np.cos(a), r * np.sin(a), z])


def _expected(sim: KitchenSim, poured: int, in_bottle: int) -> tuple[float, float, float]:
    n = len(sim.scene.particle_bodies)
    return poured / n, (n - poured - in_bottle) / n, in_bottle / n


def _fractions(sim: KitchenSim) -> tuple[float, float, float]:
    m = sim.liquid_metrics()
    return m.poured_fraction, m.spilled_fraction, m.in_bottle_fraction


def test_each_place_counts_where_the_particle_is(scene):
    """Upright bottle at its spawn place: 8 particles in it, 10 in the container; the other 22 are spilled:
    above the container's rim, above the bottle's mouth, on the counter, just outside the container's wall and
    in flight between the two."""
    sim = _restored(scene)
    bottle, target = sim.object("bottle"), sim.object("target")
    bg, tg, r_p = bottle.geometry, target.geometry, sim.config.liquid.particle_radius
    assert len(sim.scene.particle_bodies) == 40
    b_pos, t_pos = sim.object_pose("bottle")[0], sim.object_pose("target")[0]
    # the counter: beyond the container on the far side from the bottle, a particle radius above the surface
    away = (t_pos - b_pos) * [1, 1, 0]
    away /= np.linalg.norm(away)
    counter = (t_pos + away * (_reach(target) + 0.03 + 0.015 * np.arange(5))[:, None]) * [1, 1, 0] \
        + [0, 0, sim.config.workspace.surface_height + r_p]
    rim_r = tg.inner_rim_radius
    outer = tg.outer_radius  # the wall at its widest
    mouth_z = b_pos[2] + bg.rim_height
    rim_z = t_pos[2] + tg.rim_height
    in_flight = b_pos + (t_pos - b_pos) * np.linspace(0.3, 0.7, 4)[:, None] * [1, 1, 0] \
        + [0, 0, max(mouth_z, rim_z) + 0.03 - b_pos[2]]
    points = np.vstack([
        _to_world(sim, bottle, _bottle_interior(sim, 8)),                                 # in the bottle
        _to_world(sim, target, _container_interior(sim, 10)),                             # poured
        _to_world(sim, target, _ring(0.5 * rim_r, tg.rim_height + 2 * r_p, 4)),           # just above the rim
        _to_world(sim, target, _ring(0.2 * rim_r, tg.rim_height + 0.05, 3)),              # high above the rim
        _to_world(sim, bottle, _ring(0.3 * bg.inner_rim_radius, bg.rim_height + 2 * r_p, 3)),  # above the mouth
        counter,                                                                          # on the counter
        _to_world(sim, target, _ring(outer + 2 * r_p, 0.5 * tg.rim_height, 3, 0.5)),      # beside the wall
        in_flight,                                                                        # in flight
    ])
    _place_particles(sim, points)
    assert _fractions(sim) == _expected(sim, poured=10, in_bottle=8)
    m = sim.liquid_metrics()
    assert m.bottle_upright and m.bottle_tilt < 0.05 and m.unstable is None


def test_liquid_in_the_bottle_stays_in_the_bottle_while_the_bottle_stands_in_the_container(scene):
    """The bottle lowered into the container (its base on the container's floor): 15 particles inside the
    bottle are also inside the container's volume, and count as in the bottle; 13 in the container around the
    bottle count as poured; 12 on the counter beside the container are spilled."""
    sim = _restored(scene)
    bottle, target = sim.object("bottle"), sim.object("target")
    bg, tg, r_p = bottle.geometry, target.geometry, sim.config.liquid.particle_radius
    t_pos, t_quat = sim.object_pose("target")
    _place_body(sim, bottle, _to_world(sim, target, np.array([0.0, 0.0, tg.floor_height]))[0], t_quat)
    in_bottle = np.column_stack([_ring(0.4 * bg.inner_floor_radius, 0.0, 15)[:, :2],
                                 np.linspace(bg.floor_height + 2 * r_p, tg.rim_height - tg.floor_height - 2 * r_p,
                                             15)])
    # around the bottle: half way between its inner wall and the container's, clear of both by a particle radius
    r_container = min(tg.inner_floor_radius, tg.inner_rim_radius)
    assert (r_container - bg.inner_rim_radius) / 2 >= r_p, (r_container, bg.inner_rim_radius)
    around = _container_interior(sim, 13, radius=(bg.inner_rim_radius + r_container) / 2)
    counter = t_pos * [1, 1, 0] + _ring(_reach(target) + 0.04, sim.config.workspace.surface_height + r_p, 12)
    points = np.vstack([_to_world(sim, bottle, in_bottle), _to_world(sim, target, around), counter])
    # the particles in the bottle are within the container's inner volume too (below its rim, on its axis)
    local = (points[:15] - t_pos) @ sim.data.xmat[sim.model.body(target.name).id].reshape(3, 3)
    assert np.all(local[:, 2] < tg.rim_height - r_p) and np.all(np.hypot(local[:, 0], local[:, 1]) <
                                                                 tg.inner_floor_radius)
    _place_particles(sim, points)
    assert _fractions(sim) == _expected(sim, poured=13, in_bottle=15)


def test_a_tilted_bottle_over_the_container_keeps_what_is_inside_it(scene):
    """The bottle turned 120 degrees over the container, mouth down: 10 particles still inside it (in its own
    frame) count as in the bottle, 20 in flight below its mouth are spilled, 10 already in the container are
    poured; the bottle is not upright and its tilt is 120 degrees."""
    sim = _restored(scene)
    bottle, target = sim.object("bottle"), sim.object("target")
    bg, tg, r_p = bottle.geometry, target.geometry, sim.config.liquid.particle_radius
    t_pos = sim.object_pose("target")[0]
    tilt = math.radians(120)
    quat = np.array([math.cos(tilt / 2), math.sin(tilt / 2), 0.0, 0.0])  # about world x
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, quat)
    mouth_offset = rot.reshape(3, 3) @ [0.0, 0.0, bg.rim_height]
    mouth = t_pos + [0.0, 0.0, tg.rim_height + 0.06]  # the mouth 6 cm above the rim, over the centre
    _place_body(sim, bottle, mouth - mouth_offset, quat)
    flight = mouth + np.linspace(0.015, 0.05, 20)[:, None] * [0, 0, -1] + _ring(0.003, 0.0, 20)
    points = np.vstack([_to_world(sim, bottle, _bottle_interior(sim, 10)), flight,
                        _to_world(sim, target, _container_interior(sim, 10))])
    _place_particles(sim, points)
    assert _fractions(sim) == _expected(sim, poured=10, in_bottle=10)
    m = sim.liquid_metrics()
    assert not m.bottle_upright and m.bottle_tilt == pytest.approx(tilt, abs=1e-6)
