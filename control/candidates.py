"""Candidate plans for picking the bottle up and pouring it, each checked with the IK before the arm moves.

A candidate is a grasp height, an approach pitch and yaw, and a pour yaw. `CandidatePlanner.plans` makes the
feasible ones best first, each when asked for: the key tool poses (`control.plan.PourPlan`) reached by the IK
with the hand's collision limits, and the pour rehearsed with the bottle in the hand (`control.pour_planning`).
With a free-space planner (`control.planning.FreeSpacePlanner`) the joint path to the approach's first pose is
planned in the same check, and the IK tries other seeds where the nominal one stops short of that pose.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Iterator

import mink
import numpy as np

from control.franka import FrankaSpec
from control.ik import DifferentialIK
from control.motion import horizontal, signed_yaw, yaw_rotation
from control.outcome import MotionPlanningFailed, PlanInfeasible, PourInfeasible
from control.plan import PourPlan
from control.planning import FreeSpacePlanner, PlanningError
from control.pour_planning import PlannedPour, PourPlanner, ik_kept
from control.sequencer_params import SequencerParams
from control.targets import BottleLike, TargetsLike, target_handle


def tool_rotation(approach: np.ndarray, closing: np.ndarray, pitch: float = 0.0) -> mink.SO3:
    """Tool orientation with z along `approach` pitched down by `pitch` rad about `closing`, y along `closing`
    (horizontal), x = y cross z."""
    a = np.asarray(approach, dtype=float)
    y = np.asarray(closing, dtype=float)
    z = math.cos(pitch) * a - math.sin(pitch) * np.array([0.0, 0.0, 1.0])
    return mink.SO3.from_matrix(np.column_stack([np.cross(y, z), y, z]))


def carry_in_ik(ik: DifferentialIK, franka: FrankaSpec, bottle: BottleLike, mouth_in_tool: np.ndarray,
                base_in_tool: np.ndarray) -> None:
    """Tell the IK model where the bottle sits in the hand (a cylinder along the bottle axis), from its mouth and
    base centres in the tool frame (m); the hand's collision limits include it from now on."""
    cfg = ik.configuration
    site = cfg.get_transform_frame_to_world(franka.tool_site, "site")
    hand = cfg.get_transform_frame_to_world(franka.hand_body, "body")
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
    ik.set_carried_bottle(hand.inverse().apply(centre_w), rot.wxyz, bottle.radius, max(bottle.height / 2 - 0.01, 0.02))


class CandidatePlanner:
    """The feasible plans for the current `targets` (which a new look replaces), checked on `ik`; the pour of each
    planned by `pour_planner`.

    The IK model's obstacles are the first targets': the container's handle among them is what the plans may stop
    avoiding when no plan avoids it (`plans`), once per planner.

    `free_space`: plans each candidate's joint path to its approach's first pose from `approach_from` (rad, where
    the arm is commanded when the candidate is checked; None: no path planned, the arm is at an approach's first
    pose already), and gives the IK other seeds there; None: no joint paths planned.
    """

    def __init__(self, ik: DifferentialIK, targets: TargetsLike, robot_base: np.ndarray, params: SequencerParams,
                 franka: FrankaSpec, pour_planner: PourPlanner, free_space: FreeSpacePlanner | None = None):
        self.ik, self.targets, self.params, self.franka = ik, targets, params, franka
        self.base = np.asarray(robot_base, dtype=float)
        self.pour_planner = pour_planner
        self.free_space = free_space
        self.approach_from: np.ndarray | None = None
        self._planning_failures = 0  # candidates whose reachable poses no collision-free path joined
        self._target_handle = target_handle(targets.obstacles)
        self._handle_dropped = False

    def _seed(self, direction: np.ndarray) -> np.ndarray:
        q = np.array(self.params.approach.ready_q)
        q[0] += signed_yaw(np.array([0.0, 1.0, 0.0]), direction)
        return q

    def grasp_heights(self) -> list[float]:
        """Heights above the bottle's base (m) at which the fingers may close, best first: the targets' grasp
        height, then each of `grasp.raises` above it that keeps the fingers `grasp.top_margin` below the top of
        the body (a neighbour lower than the bottle can block every approach at the chosen height) where the
        measured body narrows upwards over the pads' height by at most `grasp.raise_max_narrowing` (a squeeze
        on a body that narrows above the fingers pushes it down through them)."""
        g, b, p = self.targets.grasp, self.targets.bottle, self.params.grasp
        top = float(b.shoulder_z - b.bottom_z) - p.top_margin
        heights = [float(g.height)]
        for raise_m in p.raises:
            h = float(g.height) + raise_m
            if raise_m == 0.0 or h > top or self.narrowing(h) > p.raise_max_narrowing:
                continue
            heights.append(h)
        return heights

    def narrowing(self, height: float) -> float:
        """How much the measured body's radius shrinks (m) from the pads' bottom to their top with the fingers'
        centre `height` above the base; 0 without a measured profile."""
        b, half = self.targets.bottle, self.params.grasp.pad_half_height
        if len(b.profile_z) == 0:
            return 0.0
        below, above = np.interp(b.bottom_z + height + np.array([-half, half]), b.profile_z, b.profile_radius)
        return float(below - above)

    def grasp_width(self, height: float) -> float:
        """The body's diameter at `height` above its base (m): the measured profile, or the targets' width."""
        g, b = self.targets.grasp, self.targets.bottle
        if len(b.profile_z) == 0:
            return float(g.width)
        return 2 * float(np.interp(b.bottom_z + height, b.profile_z, b.profile_radius))

    def plans(self) -> Iterator[PourPlan]:
        """The feasible plans for the current targets, best first, each made when asked for: every pick-up
        candidate (grasp heights in order, for each the approach pitches in order, for each the yaws) pouring
        from the first of `pour.yaws`; then the candidates that picked the bottle up but found no pour, pouring
        from each later pour yaw in turn (the pour then swings the bottle out over another side of the
        container). Raises PlanInfeasible naming the first failures once none (more) is feasible."""
        errors: list[str] = []
        yield from self._plans(errors)
        # the container's handle (its obstacles after the body's): a bottle standing against a handle's end can
        # be reached only with the hand over or beside the handle; the old open loop took such grasps, brushing
        # it (a pan's handle 1 cm from a jar, pushed by the hand through the grasp), and a touch
        # beats giving up
        if self._target_handle and not self._handle_dropped:
            self.ik.drop_obstacles(self._target_handle)
            self._handle_dropped = True
            yield from (replace(plan, may_touch_target_handle=True) for plan in self._plans(errors))
        if not errors:
            raise PlanInfeasible("no other approach is feasible")
        # reachable poses that no collision-free path joins are the planner's failure, not the IK's
        failure = MotionPlanningFailed if self._planning_failures else PlanInfeasible
        raise failure("; ".join(errors[:3]) + f" (and {max(len(errors) - 3, 0)} more)")

    def _plans(self, errors: list[str]) -> Iterator[PourPlan]:
        """`plans` under the IK's obstacles as they are, adding each failure to `errors`."""
        heights = self.grasp_heights()
        candidates = [(h, pitch, yaw) for h in heights for pitch in self.params.approach.pitches
                      for yaw in self.params.approach.yaws]
        for n, pour_yaw in enumerate(self.params.pour.yaws):
            no_pour = []
            for height, pitch, yaw in candidates:
                try:
                    plan = self.candidate(pitch, yaw, height, pour_yaw)
                except PlanInfeasible as err:
                    self._planning_failures += isinstance(err, MotionPlanningFailed)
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

    def candidate(self, pitch: float, yaw: float = 0.0, height: float | None = None,
                  pour_yaw: float = 0.0) -> PourPlan:
        """The plan for one candidate: approach pitch and yaw (rad), fingers `height` m above the bottle's base
        (None: the targets' grasp height), the hand turned by `pour_yaw` (rad) from the radial direction at the
        pour start. Leaves the IK as it found it. Raises PlanInfeasible (PourInfeasible when the bottle is
        reachable but the pour is not)."""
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
            r_grasp, site_grasp - z_tool * p.approach.pregrasp_distance + [0, 0, p.approach.pregrasp_lift])
        pre_high = mink.SE3.from_rotation_and_translation(r_grasp,
                                                          pre.translation() + [0, 0, p.approach.pregrasp_high_lift])
        # The bottle in the tool frame (assumed rigid after the grasp).
        mouth_tool = r_grasp.inverse().apply(np.array([*b.axis_xy, b.top_z]) - site_grasp)
        base_tool = r_grasp.inverse().apply(np.array([*b.axis_xy, b.bottom_z]) - site_grasp)
        grasp_h = site_grasp[2] - b.bottom_z
        # Carry height: bottle bottom above every obstacle and the rim at the start of the pour.
        tallest = max([o.top_z for o in t.obstacles] + [pour.rim_z])
        carry_bottom = max(tallest + p.carry.lift_clearance, pour.rim_z + p.carry.pour_start_clearance)
        lift = mink.SE3.from_rotation_and_translation(r_grasp, np.array([*site_grasp[:2], carry_bottom + grasp_h]))
        place = mink.SE3.from_rotation_and_translation(r_grasp, site_grasp + [0, 0, p.place.height])
        retreat = mink.SE3.from_rotation_and_translation(
            r_grasp, place.translation() - horizontal(z_tool) * p.place.retreat_distance + [0, 0, p.place.retreat_lift])

        ik = self.ik
        with ik_kept(ik):
            chain = [("pregrasp_high", pre_high), ("pregrasp", pre), ("grasp", grasp), ("lift", lift)]
            qs = self._solve_chain(chain, self._seed(a0))
            ik.set_posture(qs["pregrasp_high"])  # the posture the approach sets for the rehearsal
            carry_in_ik(ik, self.franka, b, mouth_tool, base_tool)  # the pour is rehearsed with the bottle held
            poured = self.pour_planner.plan(t, grasp, lift, mouth_tool, qs["grasp"], ik.q, pour_yaw)
        approach = None
        if self.free_space is not None and self.approach_from is not None:
            try:  # from where the arm is commanded now: the start, or where a failed attempt backed off to
                approach = self.free_space.plan("approach", self.approach_from, [qs["pregrasp_high"]])
            except PlanningError as err:
                raise MotionPlanningFailed(f"approach: {err.detail}") from None
        return PourPlan(pregrasp_high=pre_high, pregrasp=pre, grasp=grasp, lift=lift, over=poured.over,
                        pour_start=poured.pour_start, pour=poured.pour, place=place, retreat=retreat,
                        approach_q=qs["pregrasp_high"], grasp_q=qs["grasp"], mouth_in_tool=mouth_tool,
                        base_in_tool=base_tool, approach_pitch=pitch, approach_yaw=yaw, grasp_height=height,
                        grasp_width=self.grasp_width(height), pour_placement=poured.placement, lift_q=qs["lift"],
                        approach_path=approach, pregrasp_q=qs["pregrasp"])

    def _solve_chain(self, chain: list[tuple[str, mink.SE3]], seed: np.ndarray) -> dict[str, np.ndarray]:
        """The IK's configurations for the approach's poses in order, each solved from the one before (the
        first from `seed`). The IK's local solve from the nominal seed can stop at an obstacle's margin on its
        way to a pose; with a free-space planner, the clear configurations at the first pose from other seeds
        (`FreeSpacePlanner.goal_configurations`; the planned approach reaches any of them) start the rest of
        the chain in turn, and then those at the grasp, backed out to the first pose. Raises the nominal seed's
        PlanInfeasible when none reaches."""
        try:
            return self._chain_from(chain, seed)
        except PlanInfeasible as err:
            if self.free_space is None:
                raise
            first = err
        name, pose = chain[0]
        for q in self.free_space.goal_configurations(pose, seed):
            self.ik.set_posture(q)  # as the approach sets it there
            try:
                return {name: q, **self._chain_from(chain[1:], q)}
            except PlanInfeasible:
                continue
        # the grasp's own clear configurations, the approach's poses solved back from each along the approach
        # line, then the whole chain again forwards from the first pose found so (as the arm will run it)
        grasp = [n for n, _ in chain].index("grasp")
        for q in self.free_space.goal_configurations(chain[grasp][1], seed):
            try:
                start = self._chain_from(chain[grasp - 1::-1], q)[name]
                self.ik.set_posture(start)
                return {name: start, **self._chain_from(chain[1:], start)}
            except PlanInfeasible:
                continue
        raise first

    def _chain_from(self, chain: list[tuple[str, mink.SE3]], q: np.ndarray) -> dict[str, np.ndarray]:
        """The chain's configurations solved in order from `q` (rad); raises PlanInfeasible at the first pose
        the IK does not reach."""
        ik = self.ik
        ik.reset(q)
        qs = {}
        for name, pose in chain:
            rep = ik.solve(pose, collision=True)
            if not rep.converged:
                raise PlanInfeasible(f"{name} pose unreachable ({rep.position_error * 1000:.0f} mm, "
                                     f"{math.degrees(rep.rotation_error):.0f} deg)")
            qs[name] = rep.q
        return qs

    def replan_pour(self, plan: PourPlan) -> PourPlan:
        """`plan` with its pour planned again over the current targets' container (the bottle held as `plan`
        holds it), from the plan's pour yaw first, then the others of `pour.yaws`; leaves the IK as it found it.
        Raises PlanInfeasible naming every yaw tried."""
        chosen = math.radians(plan.pour_placement.yaw_deg)
        yaws = [chosen] + [y for y in self.params.pour.yaws if not math.isclose(y, chosen, abs_tol=1e-9)]
        failed = []
        for pour_yaw in yaws:
            try:
                with ik_kept(self.ik):
                    poured: PlannedPour = self.pour_planner.plan(self.targets, plan.grasp, plan.lift,
                                                                 plan.mouth_in_tool, plan.grasp_q, self.ik.q,
                                                                 pour_yaw)
                break
            except PlanInfeasible as err:
                failed.append(f"pour yaw {math.degrees(pour_yaw):.0f} deg: {err.detail}")
        else:
            raise PlanInfeasible("; ".join(failed))
        return replace(plan, over=poured.over, pour_start=poured.pour_start, pour=poured.pour,
                       pour_placement=poured.placement)
