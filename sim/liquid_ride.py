"""The liquid carried as a rigid load of the bottle while nothing can make it flow.

Held upright and carried, the 40 spheres only sit in the bottle's bottom, yet their ~140 contacts make every
physics step about 15x dearer than the arm's alone (`benchmarks/episode_profile.py`). Riding, the spheres touch
nothing (their geoms' contype and conaffinity are zero), weigh nothing (gravity compensation) and stand still,
so that MuJoCo puts them to sleep (`physics.sleep_tolerance`) and their 240 dofs leave the pipeline: awake, they
cost about as much again as the held bottle's contacts. Where the bottle carries them is computed when someone
looks (`show`: the positions, renders and metrics read it), from where they sat in the bottle's frame when the
ride began; their weight pulls on the bottle (an external force at their centre of mass) so that the grip
carries the same load. Their inertia (20 g against the bottle's 150 g and more) and their sloshing are what is
not simulated. When the ride ends the spheres are put in place, at the bottle's rigid velocity, and touch things
again, so the pour starts from the state a rigid carry gives. A ride ends by itself the moment the bottle tilts
beyond `max_tilt` (knocked over, or falling from a grasp that did not hold): liquid that could flow then is
simulated.

The same carry serves the liquid that has come to rest after the pour (`KitchenSim.rest_liquid`): what settled
in the container rides with the container, what stayed in the upright bottle with the bottle, so that the
untilt, the return and the place no longer pay for spheres that only slide about a vessel's floor.
"""

from __future__ import annotations

import mujoco
import numpy as np


class LiquidRide:
    """Carries liquid particles rigidly with a vessel (a free body: the bottle, a container) from `start` to
    `stop`.

    Positions are world metres; MuJoCo's free joints keep the linear velocity in the world frame and the angular
    velocity in the body frame.
    """

    def __init__(self, model: mujoco.MjModel, carrier_body: int, particle_bodies: np.ndarray, max_tilt: float):
        """`max_tilt` (rad): the tilt of the carrier's axis (its body z) from vertical that ends a ride, and
        beyond which none starts."""
        m = model
        self._min_axis_z = float(np.cos(max_tilt))
        self._model = m
        self._carrier = int(carrier_body)
        joint = m.body_jntadr[self._carrier]
        self._carrier_qpos = int(m.jnt_qposadr[joint])
        self._carrier_dof = int(m.jnt_dofadr[joint])
        self._carrier_tree = int(m.body_treeid[self._carrier])
        particle_bodies = np.asarray(particle_bodies, dtype=int)
        joints = m.body_jntadr[particle_bodies]
        self._particle_pos = m.jnt_qposadr[joints][:, None] + np.arange(3)  # (N, 3) qpos indices
        self._particle_vel = m.jnt_dofadr[joints][:, None] + np.arange(6)  # (N, 6) qvel indices
        self._geoms = np.concatenate([np.arange(m.body_geomadr[b], m.body_geomadr[b] + m.body_geomnum[b])
                                      for b in particle_bodies]) if particle_bodies.size else np.zeros(0, int)
        self._contype = m.geom_contype[self._geoms].copy()
        self._conaffinity = m.geom_conaffinity[self._geoms].copy()
        self._bodies = particle_bodies
        self._gravcomp = m.body_gravcomp[particle_bodies].copy()
        index = {int(b): k for k, b in enumerate(particle_bodies)}
        self._geom_body = np.array([index[int(b)] for b in m.geom_bodyid[self._geoms]], dtype=int)  # -> particle
        self._geom_offset = m.geom_pos[self._geoms].copy()  # in the particle's frame
        self._weight = float(m.body_mass[particle_bodies].sum()) * np.asarray(m.opt.gravity, dtype=float)
        self._local: np.ndarray | None = None  # (N, 3) particle positions in the carrier's frame while riding
        self._local_com = np.zeros(3)

    @property
    def active(self) -> bool:
        return self._local is not None

    @property
    def max_tilt(self) -> float:
        """The tilt (rad) of the carrier's axis from vertical that ends the ride; set it to carry on further."""
        return float(np.arccos(self._min_axis_z))

    @max_tilt.setter
    def max_tilt(self, value: float) -> None:
        self._min_axis_z = float(np.cos(value))

    @property
    def particle_bodies(self) -> np.ndarray:
        """The body ids of the particles this ride carries."""
        return self._bodies

    def _carrier_pose(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        q = data.qpos[self._carrier_qpos:self._carrier_qpos + 7]
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, q[3:7])
        return q[:3].copy(), rot.reshape(3, 3)

    def start(self, data: mujoco.MjData) -> None:
        """Fix the particles where they are now, in the carrier's frame, take them out of the collisions and of
        gravity, and stop them (they fall asleep after mujoco.mjMINAWAKE steps). Nothing happens when the carrier
        is tilted beyond `max_tilt` or there are no particles."""
        position, rot = self._carrier_pose(data)
        if self.active or rot[2, 2] < self._min_axis_z or not len(self._bodies):
            return
        self._local = (data.qpos[self._particle_pos] - position) @ rot
        self._local_com = self._local.mean(axis=0)
        m = self._model
        m.geom_contype[self._geoms] = 0
        m.geom_conaffinity[self._geoms] = 0
        m.body_gravcomp[self._bodies] = 1.0
        data.qvel[self._particle_vel] = 0.0
        self.carry(data)

    def carry(self, data: mujoco.MjData) -> None:
        """Hang the riding particles' weight on the carrier; end the ride when it has tilted beyond `max_tilt`.
        Called after every physics step."""
        if self._local is None:
            return
        if data.tree_asleep[self._carrier_tree] >= 0:
            # asleep, the carrier does not move and the weight changes nothing, while an applied force would wake it
            data.xfrc_applied[self._carrier] = 0.0
            return
        _, rot = self._carrier_pose(data)
        if rot[2, 2] < self._min_axis_z:
            self.stop(data)
        else:
            self._hang_weight(data, rot)

    def show(self, data: mujoco.MjData) -> None:
        """Write where the carrier carries the riding particles into the kinematics that readers see (bodies' and
        geoms' world positions), from the carrier's own (`xpos`, `xmat`), without touching the state: the
        particles sleep on."""
        if self._local is None:
            return
        rot = data.xmat[self._carrier].reshape(3, 3)
        positions = data.xpos[self._carrier] + self._local @ rot.T
        data.xpos[self._bodies] = positions
        if len(self._geoms):
            frames = data.xmat[self._bodies].reshape(-1, 3, 3)[self._geom_body]
            data.geom_xpos[self._geoms] = positions[self._geom_body] + np.einsum("gij,gj->gi", frames,
                                                                                 self._geom_offset)

    def velocities(self, data: mujoco.MjData) -> np.ndarray:
        """(N, 3) world linear velocities (m/s) of the riding particles: the carrier's rigid motion at them."""
        _, rot = self._carrier_pose(data)
        return self._rigid_velocities(data, rot, self._local @ rot.T)[:, :3]

    def _rigid_velocities(self, data: mujoco.MjData, rot: np.ndarray, offsets: np.ndarray) -> np.ndarray:
        v = data.qvel[self._carrier_dof:self._carrier_dof + 6]
        w = rot @ v[3:6]  # angular velocity, world frame
        velocity = np.zeros((len(offsets), 6))  # angular stays zero: spheres need no spin
        velocity[:, 0] = v[0] + w[1] * offsets[:, 2] - w[2] * offsets[:, 1]
        velocity[:, 1] = v[1] + w[2] * offsets[:, 0] - w[0] * offsets[:, 2]
        velocity[:, 2] = v[2] + w[0] * offsets[:, 1] - w[1] * offsets[:, 0]
        return velocity

    def _hang_weight(self, data: mujoco.MjData, rot: np.ndarray) -> None:
        # The weight acts at the particles' centre of mass; xfrc_applied acts at the carrier's (xipos).
        r = rot @ (self._local_com - self._model.body_ipos[self._carrier])
        f = self._weight
        data.xfrc_applied[self._carrier] = (f[0], f[1], f[2], r[1] * f[2] - r[2] * f[1], r[2] * f[0] - r[0] * f[2],
                                            r[0] * f[1] - r[1] * f[0])

    def stop(self, data: mujoco.MjData) -> None:
        """Put the particles where the carrier carries them, at its velocity (which wakes them), and give them
        back their contacts and their own weight."""
        if self._local is None:
            return
        position, rot = self._carrier_pose(data)
        offsets = self._local @ rot.T  # carrier origin -> particle, world frame
        data.qpos[self._particle_pos] = position + offsets
        data.qvel[self._particle_vel] = self._rigid_velocities(data, rot, offsets)
        m = self._model
        m.geom_contype[self._geoms] = self._contype
        m.geom_conaffinity[self._geoms] = self._conaffinity
        m.body_gravcomp[self._bodies] = self._gravcomp
        data.xfrc_applied[self._carrier] = 0.0
        self._local = None
