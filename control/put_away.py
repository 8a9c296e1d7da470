"""Putting a tool away: pick it up by its handle from above, carry it over a container and lower it in.

The controller executes; the task layer (`pour.put_away.verdict`) judges where the tool ended. World frame z up,
metres, seconds, radians. Tool frame as everywhere in `control`: z along the approach (here straight down), y
along the fingers' closing axis, x = y x z.

Placing: the tool is carried level with its handle's axis along the robot base -> container direction, the
handle on the robot's side, and lowered until its lowest point is `release_clearance` above the rim with its
working part's centre over the opening's centre, or further in until the grasp is `grasp_inset` inside the near
rim (its far end at least `far_end_inset` inside the far wall); the open hand lets it fall the rest of the way,
working part first,
the handle coming to rest on or over the near rim (a tool longer than the opening need not fit inside).
"""

from __future__ import annotations

import contextlib
import math
from typing import Callable, Iterator

import mink
import numpy as np

from control.franka import FrankaSpec
from control.ik import DifferentialIK
from control.motion import LinearMotion, signed_yaw
from control.observer import EpisodeObserver, NullObserver
from control.joint_moves import JointMoves
from control.outcome import FailureReason, PlanInfeasible
from control.planning import FreeSpacePlanner, PlanningError
from control.robot import RobotInterface
from control.skills import SkillParams, SkillResult, Skills
from control.put_away_placing import Placing
from control.put_away_types import (
    PUT_AWAY_PHASES,
    TOOL_OBSTACLE,
    PutAwayMotionParams,
    PutAwayPhase,
    PutAwayPlan,
    PutAwayResult,
    PutAwayTargets,
    quat_z_to,
    top_down_rotation,
)

__all__ = ["PUT_AWAY_PHASES", "TOOL_OBSTACLE", "PutAway", "PutAwayMotionParams", "PutAwayPhase", "PutAwayPlan",
           "PutAwayResult", "PutAwayTargets", "top_down_rotation"]

class PutAway:
    """Runs the put-away of one tool (`PutAwayTargets`) over one robot, skill by skill.

    `before_phase(name)` is called as each phase starts (the episode's hook: disturbances, the liquid's mode);
    the IK model's obstacles are those the targets were perceived with, the tool's own first
    (`TOOL_OBSTACLE`). `release_after`: the phase after which the hand opens ("place"; an earlier one drops the
    tool where the hand is, e.g. to check that the verdict sees it). `look_again()`, called once the tool is
    lifted, returns the targets of a second look at the container (None: keep the first look's); the place is
    re-planned for them. `free_space`: when none of the few straight joint routes from the start to high above
    the handle keeps clear, that move is planned and timed by it (against every obstacle the IK model holds,
    the whole arm watched). The straight routes come first: the IK model holds the kitchen only up to
    `ik.environment_box`'s top, and a planned path from the start (the hand near the upper cabinets) may swing
    the fingers into a cabinet handle above it.
    """

    def __init__(self, robot: RobotInterface, ik: DifferentialIK, targets: PutAwayTargets,
                 robot_base: np.ndarray, params: PutAwayMotionParams, skill_params: SkillParams,
                 franka: FrankaSpec, observer: EpisodeObserver = NullObserver(),
                 before_phase: Callable[[PutAwayPhase], None] | None = None, time_limit: float = float("inf"),
                 release_after: PutAwayPhase | str = PutAwayPhase.PLACE,
                 look_again: Callable[[], PutAwayTargets | None] | None = None,
                 free_space: FreeSpacePlanner | None = None):
        self.robot, self.ik, self.params, self.franka = robot, ik, params, franka
        self.base = np.asarray(robot_base, dtype=float)
        self.placing = Placing(targets, params, self.base)
        self.observer = observer
        self.skills = Skills(robot, ik, skill_params, franka, observer)
        self.skills.deadline = time_limit
        self.moves = JointMoves(self.skills, free_space)  # its planner: the free-space planner, or None
        self._before_phase = before_phase or (lambda name: None)
        allowed = PUT_AWAY_PHASES[:PUT_AWAY_PHASES.index(PutAwayPhase.PLACE) + 1]
        if release_after not in [p.value for p in allowed]:
            raise ValueError(f"release_after must be one of {[p.value for p in allowed]}, got {release_after!r}")
        self.release_after = PutAwayPhase(release_after)
        self._look_again = look_again
        self.plan_made: PutAwayPlan | None = None  # the plan the run executes (its place re-planned in place)
        self.phase_times: dict[str, float] = {}
        self._off_since: float | None = None  # since when (s) a finger has been off the held tool

    # ------------------------------------------------------------------ planning
    @property
    def targets(self) -> PutAwayTargets:
        """The targets the plan is made for (a second look's once the place was re-planned)."""
        return self.placing.targets

    def plan(self, closing_sign: float, place_axis: np.ndarray) -> PutAwayPlan:
        """The poses of the put-away with the fingers' y axis along `closing_sign` x the handle's closing axis,
        the tool released along `place_axis`; raises PlanInfeasible when the IK reaches one of them with a
        residual above the skills' tolerances or no joint move to the first is clear."""
        t, p = self.targets, self.params
        grasp_rot = top_down_rotation(closing_sign * t.closing)
        dz = self.placing.site_height()
        grasp_pos = t.grasp_centre + [0.0, 0.0, dz]
        above = grasp_pos + [0.0, 0.0, p.approach_height]
        high = grasp_pos + [0.0, 0.0, p.approach_high]
        carry_z, over, release, retreat = self.placing.poses(closing_sign, place_axis, float(grasp_pos[2]))
        lifted = mink.SE3.from_rotation_and_translation(grasp_rot, np.array([*grasp_pos[:2], carry_z]))
        plan = PutAwayPlan(mink.SE3.from_rotation_and_translation(grasp_rot, high),
                           mink.SE3.from_rotation_and_translation(grasp_rot, above),
                           mink.SE3.from_rotation_and_translation(grasp_rot, grasp_pos), lifted, over, release,
                           retreat, np.zeros(0), closing_sign)
        plan.approach_q = self._rehearse(plan)
        try:
            plan.route = self._route(plan.approach_q, plan.grasp)
        except PlanInfeasible as blocked:
            if self.moves.planner is None:
                raise
            try:
                plan.planned_route = self.moves.planner.plan("approach", self.robot.arm_qpos(), [plan.approach_q])
            except PlanningError as err:
                raise PlanInfeasible(f"{blocked.detail}; no planned path either ({err.detail})") from None
        return plan

    def replan_place(self, plan: PutAwayPlan, targets: PutAwayTargets) -> None:
        """Re-plan the transport's end, the release and the retreat of `plan` (in place) for `targets` (a second
        look's container; the grasp is made): the first heading whose poses the IK reaches from the arm's
        configuration now with the held tool. Raises PlanInfeasible (the targets are then kept as they were)."""
        before, self.placing = self.placing, Placing(targets, self.params, self.base)
        sk = self.skills.params
        failures = []
        grasp_z = float(plan.grasp.translation()[2])
        for yaw, axis in self.placing.headings():
            _, over, release, retreat = self.placing.poses(plan.closing_sign, axis, grasp_z)
            with self._ik_kept():
                self.ik.reset(self.robot.arm_qpos())
                reports = [(name, self.ik.solve(pose, max_iterations=400,
                                                position_tolerance=sk.ik_position_tolerance / 2,
                                                rotation_tolerance=sk.ik_rotation_tolerance / 2))
                           for name, pose in (("over the container", over), ("at the release", release))]
            bad = [(name, r) for name, r in reports if not r.converged]
            if not bad:
                plan.over_container, plan.release, plan.retreat = over, release, retreat
                return
            name, r = bad[0]
            failures.append(f"release heading {math.degrees(yaw):.0f} deg: {name}: IK residual "
                            f"{r.position_error * 1000:.0f} mm")
        self.placing = before
        raise PlanInfeasible("after the second look: " + ("; ".join(failures) or
                                                          "every release heading lies across the container's handle"))

    def _route(self, goal: np.ndarray, grasp: mink.SE3) -> list[np.ndarray]:
        """Joint-move goals from the arm's configuration now to `goal` whose straight joint paths keep the
        hand clear of everything the IK avoids: straight there, or through the hand pointing down higher above
        the grasp (`via_heights`), or through `via_q`; raises PlanInfeasible."""
        start = self.robot.arm_qpos()
        margin = 0.5 * self.ik.params.min_distance
        via = self._turned(self.params.via_q)
        routes = [[goal]]
        # through the hand pointing down higher above the grasp, through the ready posture, and through the ready
        # posture's hand raised (its horizontal tool high over whatever stands in front of it)
        raised = [self._raised(goal, grasp, h) for h in self.params.via_heights]
        routes += [[q, goal] for q in raised if q is not None]
        routes.append([via, goal])
        raised = [self._raised(via, self.ik.tool_pose(via), h) for h in self.params.via_heights]
        routes += [[q, goal] for q in raised if q is not None]
        best = -np.inf
        for route in routes:
            worst = min(self._path_clearance(a, b) for a, b in zip([start, *route[:-1]], route))
            if worst >= margin:
                return route
            best = max(best, worst)
        raise PlanInfeasible(f"no joint move to above the handle keeps {margin * 1000:.0f} mm clear (the "
                             f"clearest of {len(routes)} routes: {best * 1000:.0f} mm)")

    def _raised(self, seed: np.ndarray, pose: mink.SE3, height: float) -> np.ndarray | None:
        """The IK's configuration (from `seed`, without collisions) for `pose` raised by `height` m, or None."""
        goal = mink.SE3.from_rotation_and_translation(pose.rotation(), pose.translation() + [0, 0, height])
        with self._ik_kept():
            self.ik.reset(seed)
            report = self.ik.solve(goal, max_iterations=300, collision=False)
        return report.q.copy() if report.converged else None

    def _path_clearance(self, q_from: np.ndarray, q_to: np.ndarray) -> float:
        n = self.params.joint_path_samples
        return min(self.ik.clearance(q_from + (q_to - q_from) * k / n) for k in range(1, n + 1))

    @contextlib.contextmanager
    def _ik_kept(self) -> Iterator[None]:
        q = self.ik.q
        try:
            yield
        finally:
            self.ik.reset(q)

    def _rehearse(self, plan: PutAwayPlan) -> np.ndarray:
        """Solve the IK for each pose in order from `ready_q` turned towards the tool (the tool among the
        obstacles until the hand is above it); returns the solution above the handle (the approach's posture)."""
        sk = self.skills.params
        poses = [("high above the handle", plan.above_high), ("above the handle", plan.above_grasp),
                 ("at the grasp", plan.grasp),
                 ("lifted", plan.lifted), ("over the container", plan.over_container),
                 ("at the release", plan.release)]
        first = None
        with self._ik_kept(), self._obstacles_kept():
            self.ik.reset(self._turned(self.params.ready_q))
            for name, pose in poses:
                if name == "at the grasp":
                    self.ik.drop_obstacles([TOOL_OBSTACLE])
                self.ik.set_minimum_distance(self.params.grasp_min_distance if name == "at the grasp" else None)
                report = self.ik.solve(pose, position_tolerance=sk.ik_position_tolerance / 2,
                                       rotation_tolerance=sk.ik_rotation_tolerance / 2)
                if not report.converged:
                    raise PlanInfeasible(f"{name}: IK residual {report.position_error * 1000:.0f} mm / "
                                         f"{math.degrees(report.rotation_error):.0f} deg")
                if first is None:
                    first = report.q.copy()
        return first

    @contextlib.contextmanager
    def _obstacles_kept(self) -> Iterator[None]:
        """Restore the IK's obstacles and margin as they were (the rehearsal drops the tool's)."""
        try:
            yield
        finally:
            self.ik.restore_obstacles()
            self.ik.set_minimum_distance(None)

    # ------------------------------------------------------------------ execution
    def _phase(self, name: PutAwayPhase) -> None:
        self.current_phase = name
        self._phase_start = float(self.robot.data.time)
        self._before_phase(name)
        self.observer.on_phase(name.value)

    def _end_phase(self) -> None:
        self.phase_times[self.current_phase.value] = float(self.robot.data.time) - self._phase_start
        self.observer.on_phase_end(self.current_phase.value)

    def run(self) -> PutAwayResult:
        failures = []
        plan = None
        clear = self.placing.headings()
        if not clear:
            failures.append("every release heading lies across the container's handle")
        for yaw, axis in clear:
            for sign in (1.0, -1.0):
                try:
                    plan = self.plan(sign, axis)
                    break
                except PlanInfeasible as err:
                    failures.append(f"release heading {math.degrees(yaw):.0f} deg, fingers "
                                    f"{'+' if sign > 0 else '-'}: {err.detail}")
            if plan is not None:
                break
        if plan is None:
            return self._result(SkillResult.failure(FailureReason.IK_INFEASIBLE, "; ".join(failures)), "plan", 1.0)
        self.plan_made = plan
        sk, p = self.skills, self.params
        P = PutAwayPhase
        steps: list[tuple[PutAwayPhase, Callable[[], SkillResult]]] = [
            (P.APPROACH, lambda: self._approach(plan)),
            (P.GRASP, lambda: self._grasp(plan)),
            (P.LIFT, lambda: self._lift(plan)),
            (P.TRANSPORT, lambda: sk.follow(LinearMotion.between(sk.ik.tool_pose(), plan.over_container,
                                                                 p.carry_speed, p.carry_angular_speed,
                                                                 sk.params.min_motion_time))),
            (P.PLACE, lambda: sk.move_to(plan.release, max_speed=p.descend_speed)),
            (P.RELEASE, self._release),
            (P.RETREAT, lambda: sk.move_to(plan.retreat, max_speed=p.carry_speed)),
        ]
        released = False
        for name, step in steps:
            if released and name in (P.TRANSPORT, P.PLACE, P.RELEASE):
                continue
            self._phase(name)
            res = step()
            self._end_phase()
            if not res.ok:
                return self._result(res, name, plan.closing_sign)
            if name == self.release_after and name != P.PLACE:
                self._phase(P.RELEASE)
                res = self._release()
                self._end_phase()
                released = True
                if not res.ok:
                    return self._result(res, P.RELEASE, plan.closing_sign)
        return self._result(SkillResult.success(), "retreat", plan.closing_sign)

    def _lift(self, plan: PutAwayPlan) -> SkillResult:
        """Up to the carry height, then the second look (`look_again`): a container seen elsewhere re-plans the
        place."""
        sk = self.skills
        res = sk.move_to(plan.lifted, max_speed=self.params.carry_speed, settle=0.0)
        if not res.ok or self._look_again is None:
            return res
        fresh = self._look_again()
        if fresh is None:
            return res
        try:
            self.replan_place(plan, fresh)
        except PlanInfeasible as err:
            return SkillResult.failure(FailureReason.IK_INFEASIBLE, err.detail)
        return res

    def _turned(self, q: tuple[float, ...]) -> np.ndarray:
        """`q` turned about joint 1 from +y towards the tool."""
        out = np.array(q, dtype=float)
        towards = np.array([*(self.targets.grasp_centre[:2] - self.base[:2]), 0.0])
        out[0] += signed_yaw(np.array([0.0, 1.0, 0.0]), towards)
        return out

    def _approach(self, plan: PutAwayPlan) -> SkillResult:
        """Joint moves (checked clear before the run, or planned and timed) to high above the handle, the IK down to above it with the
        tool among the obstacles, then onto the handle with the tool dropped from them and the grasp's small
        margin to the counter."""
        sk = self.skills
        if plan.planned_route is not None:
            res, _ = self.moves.move("approach", plan.approach_q, timed=plan.planned_route)
            if not res.ok:
                return res
        else:
            for q in plan.route:
                res = sk.move_joints(q)
                if not res.ok:
                    return res
        sk.ik.set_posture(plan.approach_q)
        res = sk.move_to(plan.above_grasp)
        if not res.ok:
            return res
        self.ik.drop_obstacles([TOOL_OBSTACLE])
        self.ik.set_minimum_distance(self.params.grasp_min_distance)
        return sk.move_to(plan.grasp, max_speed=self.params.descend_speed, settle=self.params.grasp_settle)

    def expected_grip_widths(self) -> tuple[float, float]:
        """The finger gap expected on the handle (m), least and most, each plus `finger_gap_offset`: between the
        handle's height and its measured width (a round handle seen from above shows less than its diameter, a
        flat one is wider than high, and a learned mask's spill widens the measured width)."""
        t = self.targets
        height = float(t.grasp_centre[2] - t.tool_bottom_z)
        lo, hi = sorted((float(t.width), height))
        return lo + self.params.finger_gap_offset, hi + self.params.finger_gap_offset

    def _grasp(self, plan: PutAwayPlan) -> SkillResult:
        sk = self.skills
        res = sk.close_gripper(*self.expected_grip_widths())
        if not res.ok:
            return res
        # the held tool, as a cylinder along its axis from the handle's end to its far end, joins the hand in the
        # IK's collision model
        t = self.targets
        half = 0.5 * (t.reach + t.tail)
        centre_along = 0.5 * (t.reach - t.tail)  # from the grasp centre, along the axis
        grasp = plan.grasp
        depth = grasp.translation()[2] - t.tool_bottom_z
        radius = max(0.5 * t.width, 0.5 * (t.grasp_centre[2] - t.tool_bottom_z))
        world_centre = np.array([*(grasp.translation()[:2] + centre_along * t.axis),
                                 grasp.translation()[2] - depth + radius])
        hand = self._hand_pose()
        in_hand = hand.inverse().apply(world_centre)
        axis_in_hand = hand.rotation().inverse().apply(np.array([*t.axis, 0.0]))
        quat = quat_z_to(axis_in_hand)
        self.ik.set_carried_bottle(in_hand, quat, radius, half)
        sk.monitor = self._holding
        # straight up off the counter with the grasp's margin, then the free-space margin again
        lift_off = mink.SE3.from_rotation_and_translation(grasp.rotation(),
                                                          grasp.translation() + [0.0, 0.0, self.params.approach_height])
        res = sk.move_to(lift_off, max_speed=self.params.descend_speed, settle=0.0)
        self.ik.set_minimum_distance(None)
        return res

    def _holding(self) -> SkillResult | None:
        """While carrying: grasp_slipped once the fingers stop both touching one object for `slip_debounce` or
        close past `min_held_gap` (the gap's ratio band of the pour's check is too narrow for a 1-2 cm handle squeezed
        harder in the carry than at the close)."""
        sk = self.skills
        if sk.held_body() is None:
            now = float(self.robot.data.time)
            if self._off_since is None:
                self._off_since = now
            if now - self._off_since >= self.params.slip_debounce:
                return SkillResult.failure(FailureReason.GRASP_SLIPPED, "the fingers do not both touch one object")
        else:
            self._off_since = None
        gap = self.robot.gripper_width()
        if gap < self.params.min_held_gap:
            return SkillResult.failure(FailureReason.GRASP_SLIPPED, f"the finger gap closed to {gap * 1000:.1f} mm")
        return None

    def _hand_pose(self) -> mink.SE3:
        cfg = self.ik.configuration
        return cfg.get_transform_frame_to_world(self.franka.hand_body, "body")

    def _release(self) -> SkillResult:
        sk = self.skills
        sk.monitor = None
        self.ik.release_bottle()
        res = sk.open_gripper()
        return res if not res.ok else sk.hold(self.params.release_settle)

    def _result(self, res: SkillResult, phase: PutAwayPhase | str, sign: float) -> PutAwayResult:
        return PutAwayResult(res.ok, res.reason, res.detail, str(phase), dict(self.phase_times),
                             self.skills.tracking.summary(), sign, tuple(self.moves.records))
