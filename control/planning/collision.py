"""Whole-arm collision checks on the differential IK's reduced kitchen model, for the joint-space planner.

The IK's collision limit watches the hand, the fingers, links 4-6 and (while held) the bottle against the
scene; a joint-space path swings the whole arm, so the checker also watches the upper arm (links 2-3) against
the scene and the wrist, the hand and the held bottle against the robot's own base and upper arm. It runs
MuJoCo's own collision pipeline (`mj_collision`) on the IK model with contact bits that select exactly those
pairs and margins that are the clearances: a configuration is valid when no pair comes closer than its
clearance. One check (forward kinematics and the collision pass) costs about 0.3 ms.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from typing import Iterator, Sequence

import mujoco
import numpy as np

# contact bits: a pair collides when (contype1 & conaffinity2) or (contype2 & conaffinity1)
_SCENE, _BASE, _UPPER = 1, 2, 4


@dataclass(frozen=True)
class ArmGeoms:
    """Geom ids of an IK model, by role: `upper` (links 2-3), `wrist` (links 4-5), `hand` (links 6-7, the
    fingers, the held bottle), `base` (links 0-1), `scene` (the obstacles and the kitchen)."""

    upper: tuple[int, ...]
    wrist: tuple[int, ...]
    hand: tuple[int, ...]
    base: tuple[int, ...]
    scene: tuple[int, ...]


@dataclass(frozen=True)
class Upright:
    """A held bottle kept upright: its axis `axis_in_site` (unit, in the frame of site `site`) within `max_tilt`
    rad of the world's +z."""

    site: int
    axis_in_site: np.ndarray
    max_tilt: float


@dataclass(frozen=True)
class Contact:
    """The closest offending pair of a configuration: geom names (or their bodies' names) and the gap (m)."""

    robot: str
    other: str
    distance: float

    def describe(self) -> str:
        return f"{self.robot} {1000 * self.distance:.1f} mm from {self.other}"


class ArmCollisionChecker:
    """Valid configurations: within the joint limits and every watched pair at least its clearance apart (m;
    `clearance` for the wrist and the hand, `upper_clearance` for links 2-3). `lower` and `upper` (rad) are the
    limits less `joint_margin`, where a sampling planner draws its configurations: the IK's own configurations
    may come closer to a limit (it keeps none from them), and a path to one of them stays valid.

    It works on the IK's own model (a copy of the kitchen costs ~0.3 s): its contact bits and margins are set
    for the checks inside `applied()` and given back afterwards (the IK's limits read them only when made, and
    its distance queries never), so every check runs inside it; `valid` outside it applies them itself."""

    def __init__(self, model: mujoco.MjModel, geoms: ArmGeoms, clearance: float, upper_clearance: float,
                 joint_margin: float = 0.0):
        self.model = model
        self.data = mujoco.MjData(model)
        self.geoms = geoms
        self.clearance, self.upper_clearance = float(clearance), float(upper_clearance)
        self.nq = model.nq
        self.limits = model.jnt_range.copy()  # (nq, 2) rad
        self.lower = self.limits[:, 0] + joint_margin
        self.upper = self.limits[:, 1] - joint_margin
        self.checks = 0  # configurations checked so far (the planner's budget counts them)
        self.upright: Upright | None = None  # a held bottle's tilt bound, checked with the clearances
        self._depth = 0

    @contextlib.contextmanager
    def applied(self) -> Iterator[None]:
        """The model's contact bits and margins set for these checks, given back on leaving (re-entrant)."""
        m = self.model
        if self._depth:
            self._depth += 1
            try:
                yield
            finally:
                self._depth -= 1
            return
        saved = (m.geom_contype.copy(), m.geom_conaffinity.copy(), m.geom_margin.copy(), m.geom_gap.copy(),
                 int(m.opt.disableflags))
        g = self.geoms
        try:
            m.geom_contype[:] = 0
            m.geom_conaffinity[:] = 0
            m.geom_margin[:] = 0.0
            m.geom_gap[:] = 0.0
            for ids, contype, affinity, margin in ((g.scene, 0, _SCENE, 0.0), (g.base, 0, _BASE, 0.0),
                                                   (g.upper, _SCENE, _UPPER, self.upper_clearance),
                                                   (g.wrist, _SCENE | _BASE, 0, self.clearance),
                                                   (g.hand, _SCENE | _BASE | _UPPER, 0, self.clearance)):
                idx = np.asarray(ids, dtype=int)
                m.geom_contype[idx], m.geom_conaffinity[idx], m.geom_margin[idx] = contype, affinity, margin
            # no midphase: the world body's bounding-volume tree is the compile's, which put the obstacles' geoms
            # at the origin, small (`control.ik_model.shape_obstacle` shapes and places them after); its pairs
            # are then culled by the geoms' bounding spheres, which are set
            m.opt.disableflags = (saved[4] & ~int(mujoco.mjtDisableBit.mjDSBL_CONTACT)) | int(
                mujoco.mjtDisableBit.mjDSBL_MIDPHASE)
            self._depth = 1
            yield
        finally:
            self._depth = 0
            m.geom_contype[:], m.geom_conaffinity[:], m.geom_margin[:], m.geom_gap[:] = saved[:4]
            m.opt.disableflags = saved[4]

    def within_limits(self, q: np.ndarray) -> bool:
        q = np.asarray(q, dtype=float)
        return bool(np.all(q >= self.limits[:, 0]) and np.all(q <= self.limits[:, 1]))

    def valid(self, q: Sequence[float]) -> bool:
        """Whether arm configuration `q` (rad) is within the limits and clear of every watched obstacle."""
        return self.within_limits(q) and self.clear(q)

    def clear(self, q: Sequence[float]) -> bool:
        """Whether `q` keeps every watched pair at least its clearance apart and a held bottle within `upright`'s
        tilt (the limits unchecked: OMPL samples within them)."""
        if not self._depth:
            with self.applied():
                return self.clear(q)
        self.checks += 1
        d = self.data
        d.qpos[:] = q
        mujoco.mj_kinematics(self.model, d)
        up = self.upright
        if up is not None:
            axis_z = d.site_xmat[up.site].reshape(3, 3)[2] @ up.axis_in_site
            if axis_z < np.cos(up.max_tilt):
                return False
        mujoco.mj_collision(self.model, d)
        return d.ncon == 0

    def segment_valid(self, q0: np.ndarray, q1: np.ndarray, step: float) -> bool:
        """Whether the straight joint-space segment q0 -> q1 is valid at every `step` rad (Euclidean) along it,
        its end included (its start is taken as checked)."""
        q0, q1 = np.asarray(q0, dtype=float), np.asarray(q1, dtype=float)
        n = max(1, int(np.ceil(np.linalg.norm(q1 - q0) / step)))
        return all(self.valid(q0 + (q1 - q0) * (k / n)) for k in range(1, n + 1))

    def closest_contact(self, q: Sequence[float]) -> Contact | None:
        """The pair that makes `q` invalid, closest first; None when `q` is valid (or only out of its limits)."""
        if not self._depth:
            with self.applied():
                return self.closest_contact(q)
        d = self.data
        d.qpos[:] = q
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_collision(self.model, d)
        if d.ncon == 0:
            return None
        c = min(d.contact[:d.ncon], key=lambda c: c.dist)
        robot_side = set(self.geoms.upper) | set(self.geoms.wrist) | set(self.geoms.hand)
        g1, g2 = (int(c.geom[0]), int(c.geom[1])) if int(c.geom[0]) in robot_side else (int(c.geom[1]),
                                                                                        int(c.geom[0]))
        return Contact(self._name(g1), self._name(g2), float(c.dist))

    def _name(self, g: int) -> str:
        m = self.model
        return m.geom(g).name or m.body(int(m.geom_bodyid[g])).name


def arm_geoms(model: mujoco.MjModel, robot_geoms: Sequence[int], scene_geoms: Sequence[int],
              link_prefix: str, carried_geom: int | None = None) -> ArmGeoms:
    """The roles of an IK model's geoms: `robot_geoms` (those the IK keeps off the scene: links 4-7 and the
    fingers) split into the wrist (links 4-5) and the hand, the held bottle's `carried_geom` with the hand; the
    upper arm's collision geoms (links 2-3); `scene_geoms` (what the IK avoids) split into the robot's base
    (links 0-1) and the rest."""
    bodies = [model.body(b).name for b in range(model.nbody)]
    body_of = lambda g: bodies[int(model.geom_bodyid[g])]  # noqa: E731
    links = lambda *i: {f"{link_prefix}link{k}" for k in i}  # noqa: E731
    wrist = tuple(g for g in robot_geoms if body_of(g) in links(4, 5))
    hand = tuple(g for g in robot_geoms if body_of(g) not in links(4, 5)) + (
        () if carried_geom is None else (int(carried_geom),))
    upper = tuple(g for g in range(model.ngeom) if body_of(g) in links(2, 3)
                  and (model.geom_contype[g] or model.geom_conaffinity[g]))
    base = tuple(g for g in scene_geoms if body_of(g) in links(0, 1))
    scene = tuple(g for g in scene_geoms if body_of(g) not in links(0, 1))
    return ArmGeoms(upper=upper, wrist=wrist, hand=hand, base=base, scene=scene)


def ik_arm_geoms(ik) -> ArmGeoms:
    """The roles of a `control.ik.DifferentialIK`'s geoms as its collision limit watches them now (the obstacles
    it has not dropped, the held bottle while it carries one), the upper arm added."""
    if not ik.environment_geoms:
        raise ValueError("the IK was made without collision avoidance: it has no scene to plan against")
    return arm_geoms(ik.model, ik.robot_geoms, ik.environment_geoms, ik.franka.link_prefix, ik.carried_geom)
