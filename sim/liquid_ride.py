"""The liquid carried as a rigid load of the bottle while nothing can make it flow.

Held upright and carried, the 40 spheres only sit in the bottle's bottom, yet their ~140 contacts make every
physics step about 15x dearer than the arm's alone (`benchmarks/episode_profile.py`). Riding, the spheres touch
nothing (their geoms' contype and conaffinity are zero) and before every step they are put where the bottle's
motion carries them, at the bottle's rigid velocity, from where they sat in the bottle's frame when the ride
began; their weight pulls on the bottle (an external force at their centre of mass) so that the grip carries
the same load. Their inertia (20 g against the bottle's 150 g and more) and their sloshing are what is not
simulated. When the ride ends the spheres are put in place once more and touch things again, moving with the
bottle, so the pour starts from the state a rigid carry gives. A ride ends by itself the moment the bottle
tilts beyond `max_tilt` (knocked over, or falling from a grasp that did not hold): liquid that could flow then
is simulated.
"""

from __future__ import annotations

import mujoco
import numpy as np


class LiquidRide:
    """Carries the liquid particles rigidly with the bottle (a free body) from `start` to `stop`.

    Positions are world metres; MuJoCo's free joints keep the linear velocity in the world frame and the angular
    velocity in the body frame.
    """

    def __init__(self, model: mujoco.MjModel, bottle_body: int, particle_bodies: np.ndarray, max_tilt: float):
        """`max_tilt` (rad): the tilt of the bottle's axis (its body z) from vertical that ends a ride."""
        m = model
        self._min_axis_z = float(np.cos(max_tilt))
        self._model = m
        self._bottle = int(bottle_body)
        joint = m.body_jntadr[self._bottle]
        self._bottle_qpos = int(m.jnt_qposadr[joint])
        self._bottle_dof = int(m.jnt_dofadr[joint])
        particle_bodies = np.asarray(particle_bodies, dtype=int)
        joints = m.body_jntadr[particle_bodies]
        self._particle_pos = m.jnt_qposadr[joints][:, None] + np.arange(3)  # (N, 3) qpos indices
        self._particle_vel = m.jnt_dofadr[joints][:, None] + np.arange(6)  # (N, 6) qvel indices
        self._geoms = np.concatenate([np.arange(m.body_geomadr[b], m.body_geomadr[b] + m.body_geomnum[b])
                                      for b in particle_bodies]) if particle_bodies.size else np.zeros(0, int)
        self._contype = m.geom_contype[self._geoms].copy()
        self._conaffinity = m.geom_conaffinity[self._geoms].copy()
        self._trees = np.unique(m.body_treeid[particle_bodies])
        self._sleep_policy = m.tree_sleep_policy[self._trees].copy()
        self._weight = float(m.body_mass[particle_bodies].sum()) * np.asarray(m.opt.gravity, dtype=float)
        self._local: np.ndarray | None = None  # (N, 3) particle positions in the bottle frame while riding
        self._local_com = np.zeros(3)
        self._velocity = np.zeros((0, 6))

    @property
    def active(self) -> bool:
        return self._local is not None

    def _bottle_pose(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        q = data.qpos[self._bottle_qpos:self._bottle_qpos + 7]
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, q[3:7])
        return q[:3].copy(), rot.reshape(3, 3)

    def start(self, data: mujoco.MjData) -> None:
        """Fix the particles where they are now, in the bottle's frame, and take them out of the collisions."""
        if self.active:
            return
        position, rot = self._bottle_pose(data)
        self._local = (data.qpos[self._particle_pos] - position) @ rot
        self._local_com = self._local.mean(axis=0) if len(self._local) else np.zeros(3)
        self._velocity = np.zeros((len(self._local), 6))  # angular stays zero: spheres need no spin
        m = self._model
        m.geom_contype[self._geoms] = 0
        m.geom_conaffinity[self._geoms] = 0
        # Touching nothing and moving with the bottle, a particle would fall asleep whenever the hand holds still
        # and then stop following it.
        m.tree_sleep_policy[self._trees] = int(mujoco.mjtSleepPolicy.mjSLEEP_NEVER)
        self.carry(data)

    def carry(self, data: mujoco.MjData) -> None:
        """Put the riding particles where the bottle carries them, at its velocity, and hang their weight on it;
        end the ride when the bottle has tilted beyond `max_tilt`."""
        if self._local is None:
            return
        position, rot = self._bottle_pose(data)
        if rot[2, 2] < self._min_axis_z:
            self.stop(data)
        else:
            self._place(data, position, rot)

    def _place(self, data: mujoco.MjData, position: np.ndarray, rot: np.ndarray) -> None:
        offsets = self._local @ rot.T  # bottle origin -> particle, world frame
        data.qpos[self._particle_pos] = position + offsets
        v = data.qvel[self._bottle_dof:self._bottle_dof + 6]
        w = rot @ v[3:6]  # angular velocity, world frame
        velocity = self._velocity
        velocity[:, 0] = v[0] + w[1] * offsets[:, 2] - w[2] * offsets[:, 1]
        velocity[:, 1] = v[1] + w[2] * offsets[:, 0] - w[0] * offsets[:, 2]
        velocity[:, 2] = v[2] + w[0] * offsets[:, 1] - w[1] * offsets[:, 0]
        data.qvel[self._particle_vel] = velocity
        # The weight acts at the particles' centre of mass; xfrc_applied acts at the bottle's (xipos).
        r = rot @ (self._local_com - self._model.body_ipos[self._bottle])
        f = self._weight
        data.xfrc_applied[self._bottle] = (f[0], f[1], f[2], r[1] * f[2] - r[2] * f[1], r[2] * f[0] - r[0] * f[2],
                                           r[0] * f[1] - r[1] * f[0])

    def stop(self, data: mujoco.MjData) -> None:
        """Put the particles in place one last time and give them back their contacts and their own weight."""
        if self._local is None:
            return
        self._place(data, *self._bottle_pose(data))
        m = self._model
        m.geom_contype[self._geoms] = self._contype
        m.geom_conaffinity[self._geoms] = self._conaffinity
        m.tree_sleep_policy[self._trees] = self._sleep_policy
        data.xfrc_applied[self._bottle] = 0.0
        self._local = None
