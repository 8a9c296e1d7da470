"""Pick-and-pour sequencer: plan the key tool poses from the task targets, check them with IK, then run the skills
approach -> grasp -> verify -> lift -> transport -> pour (tilt, hold until the flow stops, untilt) -> place ->
retreat.

Picking up is a bounded loop (`grasp_attempts`): the candidate plans (approach pitches, then yaws) are ranked and
each checked for reachability before the arm moves. A closed loop looks at the bottle with the wrist camera from
the approach's first pose and plans again when it stands elsewhere (`grasp_replan_distance`); after the fingers
close, a short lift (`verify_lift`) checks that the bottle follows the hand. A failed attempt opens the hand, backs
off to the approach's start, looks again when a `Lookout` is given (a closed loop) and tries the next plan. After
the lift a closed loop looks once more and plans the pour again when the container's opening has moved
(`pour_replan_distance`).

Pour geometry: the bottle is carried upright to a pose whose mouth lies above the opening centre at rim + bottle
height + `pour_start_clearance`; it then tilts about the horizontal axis through the mouth that is parallel to the
tool's approach axis (mostly a wrist roll), to `pour_angle`, while the mouth descends to the target's pour point
(`targets.pour.mouth_point`, above the opening's centre) as fast as the bottle's clearance from the rim and the
counter allows (`control.pour_path`): the liquid starts to flow past about 100 degrees, by then the mouth is low.
"""

from __future__ import annotations

import contextlib
import math
import time
from dataclasses import dataclass, replace
from typing import Callable, Iterator

import mink
import mujoco
import numpy as np

from control.franka import FrankaSpec
from control.ik import DifferentialIK, pose_error
from control.ik_model import move_obstacle
from control.motion import PourMotion, horizontal, signed_yaw, yaw_rotation
from control.observer import EpisodeObserver, NullObserver
from control.phases import Phase
from control.outcome import FailureReason, GraspAttempt, PlanInfeasible, PourInfeasible, PourPlacement, PourResult
from control.plan import PourPlan
from control.pour_path import MouthHeights, bottle_outline, clear_mouth_heights
from control.robot import RobotInterface
from control.skills import SkillParams, SkillResult, Skills
from control.targets import Lookout, TargetsLike, target_handle

# failures of a pick-up attempt that another attempt may recover from (a sim blow-up or the deadline may not)
RETRYABLE = (FailureReason.IK_INFEASIBLE, FailureReason.GRASP_FAILED, FailureReason.GRASP_SLIPPED)

@dataclass(frozen=True)
class SequencerParams:
    """The pick-and-pour's tuning: distances (m), speeds (m/s), times (s) and angles (rad). Its one owner is the
    scene YAML's `sequencer:` section (each value explained there), read by `control.config.ControlParams`."""

    ready_q: tuple[float, ...]  # the posture target and IK seed before the approach (rotated about joint 1)
    pregrasp_distance: float
    pregrasp_lift: float
    pregrasp_high_lift: float
    approach_speed: float
    grasp_speed: float
    grasp_settle: float
    lift_clearance: float
    lift_speed: float
    pour_start_clearance: float
    pour_start_speed: float
    pour_start_settle: float
    pour_angle: float
    pour_tilt_clearance: float
    pour_rim_margin: float
    pour_radius_margin: float
    pour_raise_steps: tuple[float, ...]
    pour_yaws: tuple[float, ...]
    approach_pitches: tuple[float, ...]
    approach_yaws: tuple[float, ...]
    grasp_raises: tuple[float, ...]
    grasp_top_clearance: float
    grasp_raise_max_narrowing: float
    grasp_pad_half_height: float
    grasp_attempts: int
    verify_lift: float
    grasp_replan_distance: float
    pour_replan_distance: float
    pour_look_gate: float
    pour_look_size_gate: float
    tilt_time: float
    tilt_settle: float
    untilt_time: float
    untilt_settle: float
    flow_quiet_time: float
    max_hold_time: float
    min_hold_time: float
    place_height: float
    place_speed: float
    place_settle: float
    release_lift: float
    release_speed: float
    retreat_distance: float
    retreat_lift: float
    episode_time_limit: float
    success_poured_fraction: float
    spill_fraction_limit: float


def tool_rotation(approach: np.ndarray, closing: np.ndarray, pitch: float = 0.0) -> mink.SO3:
    """Tool orientation with z along `approach` pitched down by `pitch` rad about `closing`, y along `closing`
    (horizontal), x = y cross z."""
    a = np.asarray(approach, dtype=float)
    y = np.asarray(closing, dtype=float)
    z = math.cos(pitch) * a - math.sin(pitch) * np.array([0.0, 0.0, 1.0])
    return mink.SO3.from_matrix(np.column_stack([np.cross(y, z), y, z]))


class PickAndPour:
    """Runs one pick-and-pour from `TaskTargets` on a robot; `run()` returns a `PourResult`.

    `lookout`: new looks at the scene for a closed loop (before a retried grasp, before the pour); None: the
    targets given are all it knows. `before_phase(phase)` (a `control.phases.Phase`) is called before each phase begins and may change the
    world (a test's disturbance); the observer only watches.
    """

    def __init__(self, robot: RobotInterface, ik: DifferentialIK, targets: TargetsLike,
                 robot_base: np.ndarray, params: SequencerParams, skill_params: SkillParams,
                 franka: FrankaSpec, observer: EpisodeObserver = NullObserver(), lookout: Lookout | None = None,
                 before_phase: Callable[[Phase], None] | None = None):
        self.robot, self.ik, self.targets, self.franka, self.params = robot, ik, targets, franka, params
        self.base = np.asarray(robot_base, dtype=float)
        self.observer = observer
        self.lookout = lookout
        self.before_phase = before_phase
        self.skills = Skills(robot, ik, skill_params, franka, observer)
        self.phase_times: dict[str, float] = {}
        self.warnings: list[str] = []
        self.attempts: list[GraspAttempt] = []
        self.pour_target_shift: float | None = None
        self.pour_replanned = False
        self._pour_plan: PourPlan | None = None  # the plan whose pour runs: replaced when the look moves it
        self._start_q: np.ndarray | None = None  # the arm where the run began: where a failed attempt backs off to
        self._candidates: Iterator[PourPlan] | None = None  # the pick-up plans not tried yet, for the current targets
        # the current attempt's wrist-camera look: how far it saw the bottle from the plan's (m), and whether it
        # planned again
        self._wrist_shift: float | None = None
        self._wrist_replanned = False
        # the IK model's obstacles are the first look's: the container's handle among them is what the plans may
        # stop avoiding when none avoids it (`plans`)
        self._target_handle = target_handle(targets.obstacles)
        self._handle_dropped = False

    # ------------------------------------------------------------------ planning
    def _seed(self, direction: np.ndarray) -> np.ndarray:
        q = np.array(self.params.ready_q)
        q[0] += signed_yaw(np.array([0.0, 1.0, 0.0]), direction)
        return q

    def grasp_heights(self) -> list[float]:
        """Heights above the bottle's base (m) at which the fingers may close, best first: the targets' grasp
        height, then each of `grasp_raises` above it that keeps the fingers `grasp_top_clearance` below the top of
        the body (a neighbour lower than the bottle can block every approach at the chosen height) where the
        measured body narrows upwards over the pads' height by at most `grasp_raise_max_narrowing` (a squeeze
        on a body that narrows above the fingers pushes it down through them)."""
        g, b, p = self.targets.grasp, self.targets.bottle, self.params
        top = float(b.shoulder_z - b.bottom_z) - p.grasp_top_clearance
        heights = [float(g.height)]
        for raise_m in p.grasp_raises:
            h = float(g.height) + raise_m
            if raise_m == 0.0 or h > top or self._narrowing(h) > p.grasp_raise_max_narrowing:
                continue
            heights.append(h)
        return heights

    def _narrowing(self, height: float) -> float:
        """How much the measured body's radius shrinks (m) from the pads' bottom to their top with the fingers'
        centre `height` above the base; 0 without a measured profile."""
        b, half = self.targets.bottle, self.params.grasp_pad_half_height
        if len(b.profile_z) == 0:
            return 0.0
        below, above = np.interp(b.bottom_z + height + np.array([-half, half]), b.profile_z, b.profile_radius)
        return float(below - above)

    def _grasp_width(self, height: float) -> float:
        """The body's diameter at `height` above its base (m): the measured profile, or the targets' width."""
        g, b = self.targets.grasp, self.targets.bottle
        if len(b.profile_z) == 0:
            return float(g.width)
        return 2 * float(np.interp(b.bottom_z + height, b.profile_z, b.profile_radius))

    def plans(self) -> Iterator[PourPlan]:
        """The feasible plans for the current targets, best first, each made when asked for: every pick-up
        candidate (grasp heights in order, for each the approach pitches in order, for each the yaws) pouring
        from the first of `pour_yaws`; then the candidates that picked the bottle up but found no pour, pouring
        from each later pour yaw in turn (the pour then swings the bottle out over another side of the
        container). Raises PlanInfeasible naming the first failures once none (more) is feasible."""
        errors: list[str] = []
        yield from self._plans(errors)
        # the container's handle (its obstacles after the body's): a bottle standing against a handle's end can
        # be reached only with the hand over or beside the handle; the old open loop took such grasps, brushing
        # it (learned seed 89: a pan's handle 1 cm from a jar, pushed by the hand through the grasp), and a touch
        # beats giving up
        if self._target_handle and not self._handle_dropped:
            self.ik.drop_obstacles(self._target_handle)
            self._handle_dropped = True
            yield from (replace(plan, may_touch_target_handle=True) for plan in self._plans(errors))
        if not errors:
            raise PlanInfeasible("no other approach is feasible")
        raise PlanInfeasible("; ".join(errors[:3]) + f" (and {max(len(errors) - 3, 0)} more)")

    def _plans(self, errors: list[str]) -> Iterator[PourPlan]:
        """`plans` under the IK's obstacles as they are, adding each failure to `errors`."""
        heights = self.grasp_heights()
        candidates = [(h, pitch, yaw) for h in heights for pitch in self.params.approach_pitches
                      for yaw in self.params.approach_yaws]
        for n, pour_yaw in enumerate(self.params.pour_yaws):
            no_pour = []
            for height, pitch, yaw in candidates:
                try:
                    plan = self._plan(pitch, yaw, height, pour_yaw)
                except PlanInfeasible as err:
                    at = f" at {100 * height:.1f} cm" if len(heights) > 1 else ""
                    pour = f", pour yaw {math.degrees(pour_yaw):.0f} deg" if n else ""
                    errors.append(f"pitch {math.degrees(pitch):.0f} yaw {math.degrees(yaw):.0f} deg{at}{pour}: "
                                  f"{err.detail}")
                    if isinstance(err, PourInfeasible):
                        no_pour.append((height, pitch, yaw))
                    continue
                yield plan
            candidates = no_pour

    def plan(self) -> PourPlan:
        """The best feasible plan; raises PlanInfeasible naming the first failures."""
        return next(self.plans())

    def _tilt_floors(self) -> tuple[float, float | None, float | None]:
        """Where the tilting bottle and the hand may go, in world m: (the height above which what swings over the
        container's wall stays: the rim and every object within the bottle's length of the opening's centre;
        the container's outer radius, its obstacle's; the height above which what swings beyond the container
        stays: the counter under it and those other objects), each height plus the clearance. The last two are
        None when no obstacle stands at the opening."""
        t, p = self.targets, self.params
        centre = np.asarray(t.pour.centre)[:2]
        reach = t.bottle.height + t.bottle.radius
        # the container's handle is left to the IK's collision limits: counted here it would lift every pour over
        # a pan as high as its handle rises (up to 5 cm above the rim)
        handle = set(target_handle(t.obstacles))
        body = [o for i, o in enumerate(t.obstacles) if i not in handle]
        dist = [float(np.linalg.norm(np.asarray(o.centre_xy) - centre)) for o in body]
        near = [o for o, d in zip(body, dist) if d - o.radius < reach]
        over_wall = max([t.pour.rim_z] + [o.top_z for o in near]) + p.pour_tilt_clearance
        if not dist or min(dist) > t.pour.radius:
            return over_wall, None, None
        own = body[int(np.argmin(dist))]
        beyond = max([own.bottom_z] + [o.top_z for o in near if o is not own]) + p.pour_tilt_clearance
        return over_wall, float(own.radius), beyond

    def _mouth_heights(self, end_z: float, held: np.ndarray, start_z: float | None = None) -> MouthHeights:
        """The mouth's heights along the tilt (the bottle and the hand holding it, `held` in the pour frame, clear
        of the rim and its neighbours), ending at `end_z`; starting at `start_z` when given (the carry height can
        be above what the clearance needs)."""
        t, p = self.targets, self.params
        over_wall, outer, beyond = self._tilt_floors()
        heights = clear_mouth_heights(p.pour_angle, bottle_outline(t.bottle).padded(p.pour_radius_margin),
                                      over_wall, t.pour.rim_z, t.pour.radius, end_z, p.pour_rim_margin,
                                      held_points=held, outer_radius=outer, surround_z=beyond)
        if start_z is not None:
            heights = replace(heights, z=np.concatenate([[max(start_z, heights.z[0])], heights.z[1:]]))
        return heights

    def _held_in_pour_frame(self, hand_from_mouth: np.ndarray, axis: np.ndarray, sign: float) -> np.ndarray:
        """World offsets of the hand's points from the mouth at the pour start, in the pour frame of a tilt by
        `sign` about `axis` (`control.pour_path`: z up, y such that the tilt turns the base towards +x)."""
        y = -sign * np.asarray(axis, dtype=float)
        z = np.array([0.0, 0.0, 1.0])
        return hand_from_mouth @ np.column_stack([np.cross(y, z), y, z])

    def _hand_points_in_tool(self, q_grasp: np.ndarray, grasp: mink.SE3) -> np.ndarray:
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

    def _choose_pour(self, start: mink.SE3, mouth_tool: np.ndarray, axis: np.ndarray, mouth0: np.ndarray,
                     mouth1: np.ndarray, q_lift: np.ndarray, held: dict[float, np.ndarray]
                     ) -> tuple[PourMotion, float]:
        """The pour to run and its pour point's raise (m): the lowest pour point (raised by `pour_raise_steps`)
        from which a tilt direction's rehearsal reaches its end (a short bottle poured into a wide pan brings the
        wrist down over the pan, and a wrist roll may run into its limit); of the two directions, the one with
        more joint margin. Raises PourInfeasible."""
        p = self.params
        for raise_z in p.pour_raise_steps:
            end = np.asarray(mouth1, dtype=float) + [0.0, 0.0, raise_z]
            best = None
            for sign in (1.0, -1.0):
                heights = self._mouth_heights(float(end[2]), held[sign], float(mouth0[2]))
                motion = PourMotion(start, mouth_tool, axis, sign * p.pour_angle, mouth0, end, p.tilt_time,
                                    mouth_heights=heights)
                margin = self._rehearse(motion, q_lift)
                if margin is not None and (best is None or margin > best[0]):
                    best = (margin, motion)
            if best is not None:
                return best[1], float(raise_z)
        raise PourInfeasible("no tilt direction keeps the pour reachable and clear")

    def _rehearse(self, motion: PourMotion, q_from: np.ndarray) -> float | None:
        """Run the differential IK through `motion` as the tilt will (at the control rate, with the hand's
        collision limits) from the configuration that reaches its start, and back upright as the untilt will;
        the smallest joint-limit margin (rad) along the way, or None when the start, the end or the start again
        is not reached within the skills' tolerance."""
        ik, sp = self.ik, self.skills.params
        lo, hi = ik.model.jnt_range[:, 0], ik.model.jnt_range[:, 1]
        ik.reset(q_from)
        if not ik.solve(motion.pose_at(0.0), max_iterations=400, collision=True).converged:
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

        tilt = run(motion, self.params.tilt_settle)
        if tilt is None:
            return None
        # and back upright: the arm comes back in another configuration, where the bottle or the hand can meet
        # something the way in did not (seed 8207: the bottle 7.5 mm from the robot's base, 10.2 mm short)
        untilt = run(motion.reversed(self.params.untilt_time), self.params.untilt_settle)
        return None if untilt is None else min(tilt, untilt)

    def _plan(self, pitch: float, yaw: float = 0.0, height: float | None = None,
              pour_yaw: float = 0.0) -> PourPlan:
        """The plan for one candidate: approach pitch and yaw (rad), fingers `height` m above the bottle's base
        (None: the targets' grasp height), the hand turned by `pour_yaw` (rad) from the radial direction at the
        pour start. Raises PlanInfeasible (PourInfeasible when the bottle is reachable but the pour is not)."""
        t, p = self.targets, self.params
        g, b, pour = t.grasp, t.bottle, t.pour
        height = float(g.height) if height is None else float(height)
        a0 = yaw_rotation(yaw).apply(horizontal(np.asarray(g.approach)))
        r_grasp = tool_rotation(a0, np.cross([0.0, 0.0, 1.0], a0), pitch)
        z_tool = r_grasp.as_matrix()[:, 2]
        on_axis = np.asarray(g.position, dtype=float) + [0.0, 0.0, height - float(g.height)]
        site_grasp = on_axis - z_tool * self.franka.pad_centre_depth
        grasp = mink.SE3.from_rotation_and_translation(r_grasp, site_grasp)
        pre = mink.SE3.from_rotation_and_translation(
            r_grasp, site_grasp - z_tool * p.pregrasp_distance + [0, 0, p.pregrasp_lift])
        pre_high = mink.SE3.from_rotation_and_translation(r_grasp, pre.translation() + [0, 0, p.pregrasp_high_lift])
        # The bottle in the tool frame (assumed rigid after the grasp).
        mouth_tool = r_grasp.inverse().apply(np.array([*b.axis_xy, b.top_z]) - site_grasp)
        base_tool = r_grasp.inverse().apply(np.array([*b.axis_xy, b.bottom_z]) - site_grasp)
        grasp_h = site_grasp[2] - b.bottom_z
        # Carry height: bottle bottom above every obstacle and the rim at the start of the pour.
        tallest = max([o.top_z for o in t.obstacles] + [pour.rim_z])
        carry_bottom = max(tallest + p.lift_clearance, pour.rim_z + p.pour_start_clearance)
        lift = mink.SE3.from_rotation_and_translation(r_grasp, np.array([*site_grasp[:2], carry_bottom + grasp_h]))
        place = mink.SE3.from_rotation_and_translation(r_grasp, site_grasp + [0, 0, p.place_height])
        retreat = mink.SE3.from_rotation_and_translation(
            r_grasp, place.translation() - horizontal(z_tool) * p.retreat_distance + [0, 0, p.retreat_lift])

        ik = self.ik
        with self._ik_kept():
            ik.reset(self._seed(a0))
            chain = [("pregrasp_high", pre_high), ("pregrasp", pre), ("grasp", grasp), ("lift", lift)]
            qs = {}
            for name, pose in chain:
                rep = ik.solve(pose, max_iterations=400, collision=True)
                if not rep.converged:
                    raise PlanInfeasible(f"{name} pose unreachable ({rep.position_error * 1000:.0f} mm, "
                                         f"{math.degrees(rep.rotation_error):.0f} deg)")
                qs[name] = rep.q
            ik.set_posture(qs["pregrasp_high"])  # the posture the approach sets (`_approach`) for the rehearsal
            self._carried_geom(mouth_tool, base_tool)  # the pour is rehearsed with the bottle in the hand
            over, start, pour_motion, placement = self._plan_pour(grasp, lift, mouth_tool, qs["grasp"], ik.q,
                                                                  pour_yaw)
        return PourPlan(pregrasp_high=pre_high, pregrasp=pre, grasp=grasp, lift=lift, over=over, pour_start=start,
                        pour=pour_motion, place=place, retreat=retreat, approach_q=qs["pregrasp_high"],
                        grasp_q=qs["grasp"], mouth_in_tool=mouth_tool, base_in_tool=base_tool,
                        approach_pitch=pitch, approach_yaw=yaw, grasp_height=height,
                        grasp_width=self._grasp_width(height), pour_placement=placement)

    @contextlib.contextmanager
    def _ik_kept(self) -> Iterator[None]:
        """Planning runs the IK through poses the arm is not at, holding the bottle as the plan would: afterwards
        its configuration, posture target and carried bottle are what they were, whether the plan was made or
        not."""
        ik = self.ik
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

    def _plan_pour(self, grasp: mink.SE3, lift: mink.SE3, mouth_tool: np.ndarray, q_grasp: np.ndarray,
                   q_lift: np.ndarray, pour_yaw: float = 0.0
                   ) -> tuple[mink.SE3, mink.SE3, PourMotion, PourPlacement]:
        """The pour's poses for the bottle held as at `grasp` and lifted to `lift` (configurations `q_grasp`,
        `q_lift`) over the current pour target, the hand turned by `pour_yaw` (rad) from the radial direction:
        (over, pour_start, the tilt, its placement). Raises PourInfeasible."""
        t, p = self.targets, self.params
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
        hand_from_mouth = (self._hand_points_in_tool(q_grasp, grasp) - mouth_tool) @ r_pour.as_matrix().T
        held = {sign: self._held_in_pour_frame(hand_from_mouth, a1, sign) for sign in (1.0, -1.0)}
        upright = max(self._mouth_heights(float(mouth1[2]), held[sign]).z[0] for sign in held)
        mouth0 = np.array([pour.centre[0], pour.centre[1], max(pour.rim_z + b.height + p.pour_start_clearance,
                                                                 carry_bottom + b.height, upright)])
        start = mink.SE3.from_rotation_and_translation(r_pour, mouth0 - r_pour.apply(mouth_tool))
        over = mink.SE3.from_rotation_and_translation(r_pour, np.array([*start.translation()[:2],
                                                                         lift.translation()[2]]))
        motion, raise_z = self._choose_pour(start, mouth_tool, a1, mouth0, mouth1, q_lift, held)
        return over, start, motion, PourPlacement(math.degrees(pour_yaw), math.degrees(motion.angle), raise_z)

    # ------------------------------------------------------------------ execution
    def _phase(self, name: Phase, fn: Callable[[], SkillResult]) -> SkillResult:
        if self.before_phase is not None:
            self.before_phase(name)
        t0 = float(self.robot.data.time)
        self.observer.on_phase(name)
        try:
            res = fn()
        finally:
            self.observer.on_phase_end(name)
        # a retried phase (approach, grasp, verify, back_off) adds up
        self.phase_times[name.value] = self.phase_times.get(name.value, 0.0) + float(self.robot.data.time) - t0
        return res

    def _carried_geom(self, mouth_in_tool: np.ndarray, base_in_tool: np.ndarray) -> None:
        """Tell the IK model where the bottle sits in the hand (a cylinder along the bottle axis), from its mouth
        and base centres in the tool frame (m); the hand's collision limits include it from now on."""
        b = self.targets.bottle
        cfg = self.ik.configuration
        site = cfg.get_transform_frame_to_world(self.franka.tool_site, "site")
        hand = cfg.get_transform_frame_to_world(self.franka.hand_body, "body")
        mouth_w = site.apply(mouth_in_tool)
        base_w = site.apply(base_in_tool)
        centre_w = (mouth_w + base_w) / 2 + (mouth_w - base_w) / np.linalg.norm(mouth_w - base_w) * 0.005
        axis_w = (mouth_w - base_w) / np.linalg.norm(mouth_w - base_w)
        # A rotation taking z to axis_w, expressed in the hand frame.
        z = hand.rotation().inverse().apply(axis_w)
        x = np.cross([0.0, 1.0, 0.0], z)
        if np.linalg.norm(x) < 1e-6:
            x = np.cross([1.0, 0.0, 0.0], z)
        x /= np.linalg.norm(x)
        rot = mink.SO3.from_matrix(np.column_stack([x, np.cross(z, x), z]))
        self.ik.set_carried_bottle(hand.inverse().apply(centre_w), rot.wxyz, b.radius,
                                   max(b.height / 2 - 0.01, 0.02))

    def run(self) -> PourResult:
        wall0 = time.perf_counter()
        p, sk = self.params, self.skills
        sk.deadline = float(self.robot.data.time) + p.episode_time_limit
        self.warnings, self.attempts = [], []
        self.pour_target_shift, self.pour_replanned = None, False
        plan, failure = self._pick_up()
        if failure is not None:
            return self._outcome(failure.reason, failure.detail, wall0, dropped=False)

        steps = [(Phase.LIFT, lambda: sk.move_to(plan.lift, max_speed=p.lift_speed))]
        if self.lookout is not None:
            steps.append((Phase.LOOK, lambda: self._look_before_pour(plan)))
        steps += [
            (Phase.TRANSPORT, lambda: self._transport(self._pour_plan)),
            (Phase.TILT, lambda: self._tilt(self._pour_plan)),
            (Phase.HOLD, lambda: self._hold_until_flow_stops()),
            (Phase.UNTILT, lambda: sk.follow(self._pour_plan.pour.reversed(p.untilt_time), settle=p.untilt_settle)),
            (Phase.RETURN, lambda: self._return(self._pour_plan)),
            (Phase.PLACE, lambda: self._place(plan)),
            (Phase.RETREAT, lambda: sk.move_to(plan.retreat)),
        ]
        self._pour_plan = plan
        dropped = False
        for name, fn in steps:
            res = self._phase(name, fn)
            if not res.ok:
                if name is Phase.RETREAT and res.reason is FailureReason.IK_INFEASIBLE:
                    # The bottle already stands released: a shortfall of the retreat is not a task failure.
                    self.warnings.append(f"{name}: {res.detail}")
                    break
                if res.reason is FailureReason.GRASP_SLIPPED:
                    dropped = True
                return self._outcome(res.reason, f"{name}: {res.detail}", wall0, dropped)
        return self._outcome(None, "; ".join(self.warnings), wall0, dropped)

    # ------------------------------------------------------------------ picking up, with retries
    def _pick_up(self) -> tuple[PourPlan | None, SkillResult | None]:
        """Attempts at holding the bottle, at most `grasp_attempts`: (the plan that holds it, None) or (None, the
        failure to report, its detail prefixed with the phase it happened in)."""
        p, sk = self.params, self.skills
        self._start_q = self.robot.arm_qpos()
        self._candidates = self.plans()
        failure: SkillResult | None = None
        looked_again = False
        for number in range(1, p.grasp_attempts + 1):
            started = float(self.robot.data.time)
            if number > 1:  # a failed attempt and its back-off do not use up the task's time limit
                sk.deadline += started - attempt_started
            attempt_started = started
            try:
                plan = next(self._candidates)
            except PlanInfeasible as err:
                if failure is None:
                    return None, SkillResult.failure(err.reason, err.detail)
                return None, replace(failure, detail=f"{failure.detail}; then {err.detail}")
            self._wrist_shift, self._wrist_replanned = None, False
            phase, res, plan = self._try_grasp(plan)
            attempt = GraspAttempt(number, math.degrees(plan.approach_pitch), math.degrees(plan.approach_yaw),
                                   plan.grasp_height, phase.value, None if res.ok else res.reason,
                                   res.detail, looked_again, self._wrist_shift, self._wrist_replanned,
                                   plan.may_touch_target_handle)
            self.attempts.append(attempt)
            self.observer.on_attempt(attempt)
            if res.ok:
                return plan, None
            failure = SkillResult.failure(res.reason, f"{phase}: {res.detail}")
            if res.reason not in RETRYABLE or number == p.grasp_attempts:
                break
            back = self._phase(Phase.BACK_OFF, lambda: self._back_off(plan))
            if not back.ok:
                return None, SkillResult.failure(back.reason, f"back_off after {failure.detail}: {back.detail}")
            looked_again = False
            if res.reason is not FailureReason.IK_INFEASIBLE and self.lookout is not None:
                fresh = self.lookout.before_grasp()
                if fresh is None:  # no graspable bottle in sight (knocked over, or hidden): another try is blind
                    return None, replace(failure, detail=f"{failure.detail}; then the new look found no "
                                                         "graspable bottle")
                # the bottle may stand elsewhere now: plan from scratch
                self.targets, self._candidates, looked_again = fresh, self.plans(), True
        if len(self.attempts) > 1:
            failure = replace(failure, detail=f"attempt {len(self.attempts)} of {len(self.attempts)}: {failure.detail}")
        return None, failure

    def _try_grasp(self, plan: PourPlan) -> tuple[Phase, SkillResult, PourPlan]:
        """Approach, close, verify: the phase the attempt ended in, its result, and the plan it ran (another
        than `plan` when the wrist camera's look in the approach planned again)."""
        current = plan

        def approach() -> SkillResult:
            nonlocal current
            res, current = self._approach(current)
            return res

        steps = [(Phase.APPROACH, approach), (Phase.GRASP, lambda: self._grasp(current))]
        if self.params.verify_lift > 0:  # zero: no check (the open loop's single attempt)
            steps.append((Phase.VERIFY, lambda: self._verify(current)))
        res = SkillResult.success()
        for name, fn in steps:
            res = self._phase(name, fn)
            if not res.ok:
                return name, res, current
        return steps[-1][0], res, current

    def _verify(self, plan: PourPlan) -> SkillResult:
        """A short lift: the bottle must follow the hand (the fingers still on it at the expected gap)."""
        sk, p = self.skills, self.params
        up = mink.SE3.from_rotation_and_translation(plan.grasp.rotation(),
                                                    plan.grasp.translation() + [0.0, 0.0, p.verify_lift])
        res = sk.move_to(up, max_speed=p.lift_speed, settle=0.0)
        if res.ok:
            res = sk.grasp_check()
        if not res.ok and res.reason in (FailureReason.GRASP_SLIPPED, FailureReason.GRASP_FAILED):
            return SkillResult.failure(FailureReason.GRASP_FAILED, f"the bottle did not follow the hand ({res.detail})")
        return res

    def _back_off(self, plan: PourPlan) -> SkillResult:
        """Open the hand, withdraw along the approach to where it began, and return to the configuration the run
        started from (out of the scene camera's view of the counter, as at the first look)."""
        sk = self.skills
        sk.monitor = None
        self.ik.release_bottle()
        res = sk.open_gripper()
        if not res.ok:
            return res
        res = sk.move_to(plan.pregrasp, max_speed=self.params.approach_speed)
        if res.ok:
            res = sk.move_to(plan.pregrasp_high)
        return res if not res.ok else sk.move_joints(self._start_q)

    # ------------------------------------------------------------------ the look before the pour
    def _look_before_pour(self, plan: PourPlan) -> SkillResult:
        """Look at the container again; plan the pour again when its opening moved by `pour_replan_distance`
        or more, up to `pour_look_gate`, and kept its radius and rim height within `pour_look_size_gate` (the
        container's obstacle in the IK model moves with it)."""
        fresh = self.lookout.before_pour(self.targets)
        if fresh is None:
            return SkillResult.success()
        old = self.targets.pour
        shift = float(np.linalg.norm(np.asarray(fresh.pour.centre)[:2] - np.asarray(old.centre)[:2]))
        self.pour_target_shift = shift
        if shift < self.params.pour_replan_distance or shift > self.params.pour_look_gate:
            return SkillResult.success()  # the estimate's scatter, or (beyond the gate) another object
        # a container slides, it does not change size: an opening of another radius or rim height is a part of
        # something else seen as the container
        size_change = max(abs(fresh.pour.radius - old.radius), abs(fresh.pour.rim_z - old.rim_z))
        if size_change > self.params.pour_look_size_gate:
            return SkillResult.success()
        self.targets = fresh
        for i, o in enumerate(fresh.obstacles):
            if o.of_target:
                move_obstacle(self.ik.model, i, np.asarray(o.centre_xy))
        # the plan's pour yaw first, then the others
        chosen = math.radians(plan.pour_placement.yaw_deg)
        yaws = [chosen] + [y for y in self.params.pour_yaws if not math.isclose(y, chosen, abs_tol=1e-9)]
        failed = []
        for pour_yaw in yaws:
            try:
                with self._ik_kept():
                    over, start, pour_motion, placement = self._plan_pour(plan.grasp, plan.lift, plan.mouth_in_tool,
                                                                          plan.grasp_q, self.ik.q, pour_yaw)
                break
            except PlanInfeasible as err:
                failed.append(f"pour yaw {math.degrees(pour_yaw):.0f} deg: {err.detail}")
        else:
            return SkillResult.failure(FailureReason.IK_INFEASIBLE,
                                       f"the container moved {shift * 100:.1f} cm: {'; '.join(failed)}")
        self._pour_plan = replace(plan, over=over, pour_start=start, pour=pour_motion, pour_placement=placement)
        self.pour_replanned = True
        return SkillResult.success()

    def _approach(self, plan: PourPlan) -> tuple[SkillResult, PourPlan]:
        """To the approach's first pose, a look with the wrist camera (closed loop), then along the approach line
        to the grasp: the result and the plan it followed (a new one when the look planned again)."""
        sk = self.skills
        res = sk.move_joints(plan.approach_q)
        if not res.ok:
            return res, plan
        sk.ik.set_posture(plan.approach_q)
        res = sk.move_to(plan.pregrasp_high)
        if not res.ok:
            return res, plan
        if self.lookout is not None:
            seen, plan = plan, self._look_at_pregrasp(plan)
            if isinstance(plan, SkillResult):
                return plan, seen
            if plan is not seen:
                sk.ik.set_posture(plan.approach_q)
                res = sk.move_to(plan.pregrasp_high)
                if not res.ok:
                    return res, plan
        res = sk.move_to(plan.pregrasp, max_speed=self.params.approach_speed)
        return (res if not res.ok else sk.move_to(plan.grasp, max_speed=self.params.grasp_speed,
                                                  settle=self.params.grasp_settle)), plan

    def _look_at_pregrasp(self, plan: PourPlan) -> PourPlan | SkillResult:
        """The wrist camera's look at the bottle from the approach's first pose: `plan` when it sees the bottle
        within `grasp_replan_distance` of where the targets put it (or sees no usable bottle); else the best plan
        for the bottle where it stands now (the remaining candidates are planned for it too), or the failure
        when no plan reaches it there."""
        fresh = self.lookout.at_pregrasp(self.targets)
        if fresh is None:
            return plan
        shift = float(np.linalg.norm(np.asarray(fresh.bottle.axis_xy) - np.asarray(self.targets.bottle.axis_xy)))
        self._wrist_shift = shift
        if shift < self.params.grasp_replan_distance:
            return plan
        self.targets, self._candidates, self._wrist_replanned = fresh, self.plans(), True
        try:
            return next(self._candidates)
        except PlanInfeasible as err:
            return SkillResult.failure(err.reason, f"the wrist camera saw the bottle {100 * shift:.1f} cm from "
                                                   f"the plan's: {err.detail}")

    def _grasp(self, plan: PourPlan) -> SkillResult:
        sk = self.skills
        res = sk.close_gripper(plan.grasp_width)
        if not res.ok:
            return res
        self._carried_geom(plan.mouth_in_tool, plan.base_in_tool)
        sk.monitor = sk.slip_monitor
        return SkillResult.success()

    def _transport(self, plan: PourPlan) -> SkillResult:
        sk = self.skills
        res = sk.move_to(plan.over)
        return res if not res.ok else sk.move_to(plan.pour_start, max_speed=self.params.pour_start_speed,
                                                 settle=self.params.pour_start_settle)

    def _tilt(self, plan: PourPlan) -> SkillResult:
        self.observer.on_pour_placement(plan.pour_placement)
        return self.skills.follow(plan.pour, settle=self.params.tilt_settle)

    def _hold_until_flow_stops(self) -> SkillResult:
        p = self.params
        last = {"value": self.robot.liquid_metrics().in_bottle_fraction, "since": 0.0}

        def quiet(t: float) -> bool:
            v = self.robot.liquid_metrics().in_bottle_fraction
            if v < last["value"] - 1e-9:
                last["value"], last["since"] = v, t
            return t >= p.min_hold_time and (t - last["since"] >= p.flow_quiet_time or v <= 0.0)

        return self.skills.hold(p.max_hold_time, until=quiet)

    def _return(self, plan: PourPlan) -> SkillResult:
        sk = self.skills
        res = sk.move_to(plan.over)
        return res if not res.ok else sk.move_to(plan.lift)

    def _place(self, plan: PourPlan) -> SkillResult:
        sk = self.skills
        self.ik.release_bottle()  # the bottle must reach the counter now
        res = sk.move_to(plan.place, max_speed=self.params.place_speed, settle=self.params.place_settle)
        if not res.ok and res.reason is not FailureReason.IK_INFEASIBLE:
            return res  # an IK shortfall of a few mm above the counter still lets the bottle be released
        sk.monitor = None
        sk.holding = False
        res = sk.open_gripper()
        if not res.ok:
            return res
        # Straight up first: the open fingers slide off the bottle without dragging it towards the robot.
        up = mink.SE3.from_rotation_and_translation(plan.place.rotation(),
                                                    plan.place.translation() + [0.0, 0.0, self.params.release_lift])
        return sk.move_to(up, max_speed=self.params.release_speed)

    def _outcome(self, reason: FailureReason | None, detail: str, wall0: float, dropped: bool) -> PourResult:
        lm = self.robot.liquid_metrics()
        bad = self.robot.instability()
        if reason is None and bad is not None:
            reason, detail = FailureReason.SIM_UNSTABLE, bad
        if reason is None and dropped:
            # the bottle left the hand: that is the failure even when the liquid happened to land in the container
            reason, detail = FailureReason.GRASP_SLIPPED, "the bottle left the hand" + (f" ({detail})" if detail else "")
        if reason is None and lm.poured_fraction < self.params.success_poured_fraction:
            reason = FailureReason.SPILLED if lm.spilled_fraction > self.params.spill_fraction_limit or \
                lm.spilled_fraction >= lm.in_bottle_fraction else FailureReason.TIMEOUT
            detail = (f"poured {lm.poured_fraction:.2f}, spilled {lm.spilled_fraction:.2f}, "
                      f"left in bottle {lm.in_bottle_fraction:.2f}")
        return PourResult(
            success=reason is None,
            poured_fraction=float(lm.poured_fraction), spilled_fraction=float(lm.spilled_fraction),
            in_bottle_fraction=float(lm.in_bottle_fraction), failure_reason=reason, failure_detail=detail,
            phase_times=dict(self.phase_times), tracking=self.skills.tracking.summary(),
            ik_time_ms=self.ik.timer.summary(), bottle_dropped=dropped,
            wall_time=time.perf_counter() - wall0, attempts=tuple(self.attempts),
            pour_target_shift_m=self.pour_target_shift, pour_replanned=self.pour_replanned,
            pour_placement=None if self._pour_plan is None else self._pour_plan.pour_placement)
