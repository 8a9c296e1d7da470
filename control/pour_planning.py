"""The pour's geometry and its rehearsal: where the held bottle starts its tilt over the container, how its mouth
descends as it tilts, and a run of the differential IK through the tilt and the untilt before the arm moves.

The bottle is carried upright to a pose whose mouth lies above the opening centre at rim + bottle height +
`carry.pour_start_clearance`; it then tilts about the horizontal axis through the mouth that is parallel to the
tool's approach axis (mostly a wrist roll), to `pour.angle`, while the mouth descends to the target's pour point
(`targets.pour.mouth_point`, above the opening's centre) as fast as the bottle's clearance from the rim and the
counter allows (`control.pour_path`): the liquid starts to flow past about 100 degrees, by then the mouth is low.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import replace
from typing import Iterator, NamedTuple

import mink
import mujoco
import numpy as np

from control.franka import FrankaSpec
from control.ik import DifferentialIK, pose_error
from control.motion import PourMotion, horizontal, signed_yaw, yaw_rotation
from control.outcome import PourInfeasible, PourPlacement
from control.pour_path import MouthHeights, bottle_outline, clear_mouth_heights
from control.sequencer_params import SequencerParams
from control.skills import SkillParams
from control.targets import TargetsLike, target_handle


class PlannedPour(NamedTuple):
    """The pour's part of a plan: the carry pose above the pour start, the pour start (upright, the mouth above
    the opening), the tilt and where it is placed. Poses are world_from_tool."""

    over: mink.SE3
    pour_start: mink.SE3
    pour: PourMotion
    placement: PourPlacement


@contextlib.contextmanager
def ik_kept(ik: DifferentialIK) -> Iterator[None]:
    """Planning runs the IK through poses the arm is not at, holding the bottle as the plan would: afterwards its
    configuration, posture target and carried bottle are what they were, whether the plan was made or not."""
    q_saved, posture_saved = ik.q, ik.posture_task.target_q
    carried_saved = ik.carried_bottle()
    try:
        yield
    finally:
        ik.reset(q_saved)
        if posture_saved is not None:
            ik.set_posture(posture_saved)
        if carried_saved is None:
            ik.release_bottle()
        else:
            ik.set_carried_bottle(*carried_saved)


class PourPlanner:
    """Plans and rehearses the pour of a bottle held at a grasp, over the targets' container (`plan`)."""

    def __init__(self, ik: DifferentialIK, params: SequencerParams, skill_params: SkillParams,
                 franka: FrankaSpec, robot_base: np.ndarray):
        self.ik, self.params, self.skill_params, self.franka = ik, params, skill_params, franka
        self.base = np.asarray(robot_base, dtype=float)

    def tilt_floors(self, targets: TargetsLike) -> tuple[float, float | None, float | None]:
        """Where the tilting bottle and the hand may go, in world m: (the height above which what swings over the
        container's wall stays: the rim and every object within the bottle's length of the opening's centre;
        the container's outer radius, its obstacle's; the height above which what swings beyond the container
        stays: the counter under it and those other objects), each height plus the clearance. The last two are
        None when no obstacle stands at the opening."""
        t, clearance = targets, self.params.pour.tilt_clearance
        centre = np.asarray(t.pour.centre)[:2]
        reach = t.bottle.height + t.bottle.radius
        # the container's handle is left to the IK's collision limits: counted here it would lift every pour over
        # a pan as high as its handle rises (up to 5 cm above the rim)
        handle = set(target_handle(t.obstacles))
        body = [o for i, o in enumerate(t.obstacles) if i not in handle]
        dist = [float(np.linalg.norm(np.asarray(o.centre_xy) - centre)) for o in body]
        near = [o for o, d in zip(body, dist) if d - o.radius < reach]
        over_wall = max([t.pour.rim_z] + [o.top_z for o in near]) + clearance
        if not dist or min(dist) > t.pour.radius:
            return over_wall, None, None
        own = body[int(np.argmin(dist))]
        beyond = max([own.bottom_z] + [o.top_z for o in near if o is not own]) + clearance
        return over_wall, float(own.radius), beyond

    def mouth_heights(self, targets: TargetsLike, end_z: float, held: np.ndarray,
                      start_z: float | None = None) -> MouthHeights:
        """The mouth's heights along the tilt (the bottle and the hand holding it, `held` in the pour frame, clear
        of the rim and its neighbours), ending at `end_z`; starting at `start_z` when given (the carry height can
        be above what the clearance needs)."""
        t, p = targets, self.params.pour
        over_wall, outer, beyond = self.tilt_floors(t)
        heights = clear_mouth_heights(p.angle, bottle_outline(t.bottle).padded(p.radius_margin),
                                      over_wall, t.pour.rim_z, t.pour.radius, end_z, p.rim_margin,
                                      held_points=held, outer_radius=outer, surround_z=beyond)
        if start_z is not None:
            heights = replace(heights, z=np.concatenate([[max(start_z, heights.z[0])], heights.z[1:]]))
        return heights

    @staticmethod
    def held_in_pour_frame(hand_from_mouth: np.ndarray, axis: np.ndarray, sign: float) -> np.ndarray:
        """World offsets of the hand's points from the mouth at the pour start, in the pour frame of a tilt by
        `sign` about `axis` (`control.pour_path`: z up, y such that the tilt turns the base towards +x)."""
        y = -sign * np.asarray(axis, dtype=float)
        z = np.array([0.0, 0.0, 1.0])
        return hand_from_mouth @ np.column_stack([np.cross(y, z), y, z])

    def hand_points_in_tool(self, q_grasp: np.ndarray, grasp: mink.SE3) -> np.ndarray:
        """Corners of the bounding boxes of the hand's and the fingers' geoms in the tool frame (m), from the IK
        model at the grasp configuration."""
        m = self.ik.model
        d = mujoco.MjData(m)
        d.qpos[: len(q_grasp)] = q_grasp
        mujoco.mj_kinematics(m, d)
        bodies = {m.body(self.franka.hand_body).id, *(m.body(b).id for b in self.franka.finger_bodies)}
        signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], dtype=float)
        corners = []
        for g in range(m.ngeom):
            if int(m.geom_bodyid[g]) not in bodies or m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0:
                continue
            centre, half = m.geom_aabb[g, :3], m.geom_aabb[g, 3:]
            local = centre + signs * half
            corners.append(d.geom_xpos[g] + local @ d.geom_xmat[g].reshape(3, 3).T)
        if not corners:
            return np.zeros((0, 3))
        # world -> tool frame at the grasp: R^T (p - t), row-wise
        return (np.vstack(corners) - grasp.translation()) @ grasp.rotation().as_matrix()

    def choose_pour(self, targets: TargetsLike, start: mink.SE3, mouth_tool: np.ndarray, axis: np.ndarray,
                    mouth0: np.ndarray, mouth1: np.ndarray, q_lift: np.ndarray, held: dict[float, np.ndarray]
                    ) -> tuple[PourMotion, float]:
        """The pour to run and its pour point's raise (m): the lowest pour point (raised by `pour.raise_steps`)
        from which a tilt direction's rehearsal reaches its end (a short bottle poured into a wide pan brings the
        wrist down over the pan, and a wrist roll may run into its limit); of the two directions, the one with
        more joint margin. Raises PourInfeasible."""
        p = self.params.pour
        for raise_z in p.raise_steps:
            end = np.asarray(mouth1, dtype=float) + [0.0, 0.0, raise_z]
            best = None
            for sign in (1.0, -1.0):
                heights = self.mouth_heights(targets, float(end[2]), held[sign], float(mouth0[2]))
                motion = PourMotion(start, mouth_tool, axis, sign * p.angle, mouth0, end, p.tilt_time,
                                    mouth_heights=heights)
                margin = self.rehearse(motion, q_lift)
                if margin is not None and (best is None or margin > best[0]):
                    best = (margin, motion)
            if best is not None:
                return best[1], float(raise_z)
        raise PourInfeasible("no tilt direction keeps the pour reachable and clear")

    def rehearse(self, motion: PourMotion, q_from: np.ndarray) -> float | None:
        """Run the differential IK through `motion` as the tilt will (at the control rate, with the hand's
        collision limits) from the configuration that reaches its start, and back upright as the untilt will;
        the smallest joint-limit margin (rad) along the way, or None when the start, the end or the start again
        is not reached within the skills' tolerance."""
        ik, sp, p = self.ik, self.skill_params, self.params.pour
        lo, hi = ik.model.jnt_range[:, 0], ik.model.jnt_range[:, 1]
        ik.reset(q_from)
        if not ik.solve(motion.pose_at(0.0), collision=True).converged:
            return None

        def run(leg: PourMotion, settle: float) -> float | None:
            """The leg's smallest joint margin, or None when its end is not reached after `settle` s there."""
            leg_margin = np.inf
            for k in range(1, int(np.ceil(leg.duration / sp.control_dt)) + 1):
                q = ik.step(leg.pose(k * sp.control_dt), sp.control_dt)
                leg_margin = min(leg_margin, float(np.min(np.minimum(q - lo, hi - q))))
            goal = leg.pose(leg.duration)
            for _ in range(int(round(settle / sp.control_dt))):
                ik.step(goal, sp.control_dt)
            dp, dr = pose_error(ik.tool_pose(), goal)
            return leg_margin if dp <= sp.ik_position_tolerance and dr <= sp.ik_rotation_tolerance else None

        tilt = run(motion, p.tilt_settle)
        if tilt is None:
            return None
        # and back upright: the arm comes back in another configuration, where the bottle or the hand can meet
        # something the way in did not (the bottle 7.5 mm from the robot's base, the untilt 10.2 mm short)
        untilt = run(motion.reversed(p.untilt_time), p.untilt_settle)
        return None if untilt is None else min(tilt, untilt)

    def plan(self, targets: TargetsLike, grasp: mink.SE3, lift: mink.SE3, mouth_tool: np.ndarray,
             q_grasp: np.ndarray, q_lift: np.ndarray, pour_yaw: float = 0.0) -> PlannedPour:
        """The pour's poses for the bottle held as at `grasp` and lifted to `lift` (configurations `q_grasp`,
        `q_lift`) over the targets' pour target, the hand turned by `pour_yaw` (rad) from the radial direction.
        Leaves the IK where the rehearsal ended (wrap it in `ik_kept`). Raises PourInfeasible."""
        t = targets
        b, pour = t.bottle, t.pour
        r_grasp = grasp.rotation()
        a0 = horizontal(r_grasp.as_matrix()[:, 2])
        carry_bottom = float(lift.translation()[2]) - (float(grasp.translation()[2]) - b.bottom_z)
        # Pour start: upright, approach turned to the radial direction of the container and by `pour_yaw` from it
        # (the tilt axis is the approach's: the yaw picks the side of the container the body swings out over).
        a1 = yaw_rotation(pour_yaw).apply(horizontal(np.asarray(pour.centre) - self.base))
        r_pour = yaw_rotation(signed_yaw(a0, a1)) @ r_grasp
        mouth1 = np.asarray(pour.mouth_point, dtype=float)  # where the mouth sits at full tilt
        # The hand tilts with the bottle: its points, offset from the mouth at the pour start, in each tilt's frame.
        hand_from_mouth = (self.hand_points_in_tool(q_grasp, grasp) - mouth_tool) @ r_pour.as_matrix().T
        held = {sign: self.held_in_pour_frame(hand_from_mouth, a1, sign) for sign in (1.0, -1.0)}
        upright = max(self.mouth_heights(t, float(mouth1[2]), held[sign]).z[0] for sign in held)
        clearance = self.params.carry.pour_start_clearance
        mouth0 = np.array([pour.centre[0], pour.centre[1], max(pour.rim_z + b.height + clearance,
                                                                 carry_bottom + b.height, upright)])
        start = mink.SE3.from_rotation_and_translation(r_pour, mouth0 - r_pour.apply(mouth_tool))
        over = mink.SE3.from_rotation_and_translation(r_pour, np.array([*start.translation()[:2],
                                                                         lift.translation()[2]]))
        motion, raise_z = self.choose_pour(t, start, mouth_tool, a1, mouth0, mouth1, q_lift, held)
        return PlannedPour(over, start, motion,
                           PourPlacement(math.degrees(pour_yaw), math.degrees(motion.angle), raise_z))
