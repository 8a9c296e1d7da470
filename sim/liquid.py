"""The liquid of one built scene: where its particles are, how fast they move, which vessel carries them
(`sim.liquid_ride`), and the metrics of where it went (poured, spilled, in flight, in the bottle).

World frame, metres, seconds.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import mujoco
import numpy as np

from sim.config import TaskConfig
from sim.kitchen import ObjectInstance
from sim.liquid_ride import LiquidRide


@dataclass(frozen=True)
class LiquidMetrics:
    """Where the liquid is now. Fractions of all particles; the four fractions add up to 1.

    A particle outside the container and the bottle is in flight while it moves faster than
    `metrics.in_flight_speed` and touches nothing but other particles; once it has landed (or come to rest) it is
    spilled. At rest nothing is in flight and spilled is everything outside: so at the end of an episode, when the
    liquid has landed, spilled means everything outside, as it does without the in-flight split.
    """

    poured_fraction: float  # inside the target container's inner volume
    spilled_fraction: float  # outside the container and the bottle, landed or at rest
    in_bottle_fraction: float
    bottle_upright: bool
    bottle_tilt: float  # rad between the bottle's axis and world up
    unstable: str | None  # why the simulation is unstable, or None
    in_flight_fraction: float = 0.0  # outside the container and the bottle, moving and touching no surface


class Liquid:
    """The particles of a built model and the rides that carry them. `objects[0]` is the bottle, and one object
    has the role `target`."""

    def __init__(self, model: mujoco.MjModel, config: TaskConfig, objects: Sequence[ObjectInstance],
                 particle_bodies: Sequence[str]):
        m = model
        self._model = m
        self._config = config
        self.bottle = objects[0]
        self.target = next(o for o in objects if o.role == "target")
        self.particle_ids = np.array([m.body(b).id for b in particle_bodies], dtype=int)
        self._linear_dofs = m.jnt_dofadr[m.body_jntadr[self.particle_ids]][:, None] + np.arange(3)
        self._build_contact_tables()
        self._particle_index = np.full(m.nbody, -1, dtype=int)  # body id -> particle index
        self._particle_index[self.particle_ids] = np.arange(len(self.particle_ids))
        self._bottle_ride = self._ride(self.bottle, self.particle_ids)
        self._resting_rides: list[LiquidRide] = []

    def _build_contact_tables(self) -> None:
        """Per geom: the particle it belongs to (-1 for none), and whether a particle touching it has landed
        (every geom but the particles' and the bottle's: liquid leaving the mouth slides along the neck)."""
        m = self._model
        self._geom_particle = np.full(m.ngeom, -1, dtype=np.int64)
        for k, body in enumerate(self.particle_ids):
            self._geom_particle[m.body_geomadr[body]:m.body_geomadr[body] + m.body_geomnum[body]] = k
        bottle = m.body(self.bottle.name).id
        self._geom_lands = (self._geom_particle < 0) & (m.geom_bodyid != bottle)

    # ------------------------------------------------------------------ rides
    def _ride(self, carrier: ObjectInstance, particle_ids: np.ndarray) -> LiquidRide:
        return LiquidRide(self._model, self._model.body(carrier.name).id, particle_ids,
                          self._config.metrics.bottle_upright_max_tilt)

    def active_rides(self) -> list[LiquidRide]:
        return [ride for ride in (self._bottle_ride, *self._resting_rides) if ride.active]

    def ride(self, data: mujoco.MjData, max_tilt: float | None = None) -> None:
        """Carry the liquid rigidly with the bottle (`KitchenSim.ride_liquid`)."""
        ride = self._bottle_ride
        ride.max_tilt = self._config.metrics.bottle_upright_max_tilt if max_tilt is None else float(max_tilt)
        if ride.active:
            return
        self.release(data)
        ride.start(data)

    def rest(self, data: mujoco.MjData) -> None:
        """Carry what can no longer leave its vessel with the vessel (`KitchenSim.rest_liquid`)."""
        self.release(data)
        points, speeds = self.positions(data), self.speeds(data)
        in_bottle = self._trapped(data, self.bottle, points, speeds)
        in_target = self._trapped(data, self.target, points, speeds) & ~self._inside(data, self.bottle, points)
        self._resting_rides = [self._ride(vessel, self.particle_ids[trapped])
                               for vessel, trapped in ((self.bottle, in_bottle), (self.target, in_target))]
        for ride in self._resting_rides:
            ride.start(data)

    def release(self, data: mujoco.MjData) -> None:
        """Simulate the liquid again from where the rides carried it (nothing happens when none rides)."""
        for ride in (self._bottle_ride, *self._resting_rides):
            ride.stop(data)
        self._resting_rides = []

    def show(self, data: mujoco.MjData) -> None:
        """Put the riding particles where their vessels carry them (for positions, renders and metrics)."""
        for ride in self.active_rides():
            ride.show(data)

    # ------------------------------------------------------------------ state
    def positions(self, data: mujoco.MjData) -> np.ndarray:
        """World positions (m) of the particles, (N, 3)."""
        self.show(data)
        return data.xpos[self.particle_ids].copy()

    def speeds(self, data: mujoco.MjData) -> np.ndarray:
        """Linear speed (m/s, world frame) of each particle, (N,)."""
        speeds = np.linalg.norm(data.qvel[self._linear_dofs], axis=1)
        for ride in self.active_rides():  # asleep, their own velocities are zero
            speeds[self._particle_index[ride.particle_bodies]] = np.linalg.norm(ride.velocities(data), axis=1)
        return speeds

    def _landed(self, data: mujoco.MjData) -> np.ndarray:
        """(N,) bool: the particle touches a geom that is neither a particle nor part of the bottle (the contacts of
        the last step)."""
        landed = np.zeros(len(self.particle_ids), dtype=bool)
        ncon = data.ncon
        if ncon:
            pairs = data.contact.geom[:ncon]
            for a, b in (pairs.T, pairs[:, ::-1].T):
                hit = (self._geom_particle[a] >= 0) & self._geom_lands[b]
                landed[self._geom_particle[a[hit]]] = True
        return landed

    def _inside(self, data: mujoco.MjData, obj: ObjectInstance, points: np.ndarray) -> np.ndarray:
        """(N,) bool: the world points lie inside the object's inner volume (its wall's polygon at their height,
        between its floor, less a particle radius, and its rim)."""
        body = self._model.body(obj.name).id
        rot = data.xmat[body].reshape(3, 3)
        local = (points - data.xpos[body]) @ rot
        return obj.geometry.inner.contains(local, below_floor=self._config.liquid.particle_radius)

    def _trapped(self, data: mujoco.MjData, obj: ObjectInstance, points: np.ndarray, speeds: np.ndarray
                 ) -> np.ndarray:
        """(N,) bool: the points lie inside the object's inner volume and, moving at `speeds` (m/s), could not
        rise to its rim (v^2 / 2g short of the height left): contacts with its wall and floor do not add energy."""
        body = self._model.body(obj.name).id
        height = (points - data.xpos[body]) @ data.xmat[body].reshape(3, 3)[:, 2]
        rise = speeds ** 2 / (2.0 * float(np.linalg.norm(self._model.opt.gravity)))
        return self._inside(data, obj, points) & (height + rise < obj.geometry.inner.rim_z)

    def metrics(self, data: mujoco.MjData, instability: Callable[[], str | None]) -> LiquidMetrics:
        """Poured, spilled, in-flight and remaining fractions, the bottle's tilt, and the stability check
        `instability` (called after the particles were read)."""
        points = self.positions(data)
        n = max(len(points), 1)
        # A particle still in the bottle is not poured, even while the bottle is above (or in) the container.
        in_bottle = self._inside(data, self.bottle, points)
        in_target = self._inside(data, self.target, points) & ~in_bottle
        bottle_z = data.xmat[self._model.body(self.bottle.name).id].reshape(3, 3)[:, 2]
        tilt = float(np.arccos(np.clip(bottle_z[2], -1.0, 1.0)))
        outside = ~(in_bottle | in_target)
        metrics = self._config.metrics
        in_flight = outside & (self.speeds(data) > metrics.in_flight_speed) & ~self._landed(data)
        n_poured, n_bottle, n_flight = int(in_target.sum()), int(in_bottle.sum()), int(in_flight.sum())
        return LiquidMetrics(
            poured_fraction=n_poured / n,
            spilled_fraction=(len(points) - n_poured - n_bottle - n_flight) / n,
            in_bottle_fraction=n_bottle / n,
            bottle_upright=tilt <= metrics.bottle_upright_max_tilt,
            bottle_tilt=tilt,
            unstable=instability(),
            in_flight_fraction=n_flight / n,
        )
