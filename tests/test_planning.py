"""control.planning: the whole-arm collision checker, RRT-Connect around an obstacle the straight joint line hits,
same seed same path, goal configurations from several IK seeds, and time parameterisation within the limits."""

from __future__ import annotations

from dataclasses import dataclass, replace

import mink
import mujoco
import numpy as np
import pytest

from control.ik import DifferentialIK
from control.ik_model import ik_model_builder
from control.planning import (
    ArmCollisionChecker,
    FreeSpacePlanner,
    JointLimits,
    JointPath,
    JointSpacePlanner,
    NoValidGoal,
    OffTheLine,
    StartInCollision,
    goal_configurations,
    ik_arm_geoms,
    time_parameterise,
)
from pour.scene import franka_spec, load_control_params
from sim import TaskConfig
from sim.kitchen import kitchen_spec

CONFIG = TaskConfig.load()
FRANKA = franka_spec(CONFIG)
CONTROL = load_control_params(CONFIG)
PLANNING = CONTROL.planning
READY = np.array(CONTROL.sequencer.approach.ready_q)
# two configurations of the ready posture turned about joint 1: the tool sweeps an arc about 45 cm from the base
LEFT, RIGHT = READY + [0.45, 0, 0, 0, 0, 0, 0], READY - [0.45, 0, 0, 0, 0, 0, 0]


@dataclass(frozen=True)
class Box:
    """An obstacle as the IK model takes one (`control.targets.ObstacleLike`): a box standing on the counter."""

    centre_xy: np.ndarray
    radius: float
    bottom_z: float
    top_z: float
    half_extents_xy: np.ndarray | None
    yaw: float = 0.0
    of_target: bool = False


def _tool_position(model: mujoco.MjModel, q: np.ndarray) -> np.ndarray:
    d = mujoco.MjData(model)
    d.qpos[:] = q
    mujoco.mj_kinematics(model, d)
    return d.site(FRANKA.tool_site).xpos.copy()


@pytest.fixture(scope="module")
def blocked():
    """The IK model with a box under the middle of the arc LEFT -> RIGHT, reaching 3 cm above the tool."""
    builder = ik_model_builder(kitchen_spec(CONFIG), FRANKA)
    mid = _tool_position(builder.build(), (LEFT + RIGHT) / 2)
    box = Box(np.asarray(mid[:2]), 0.085, CONFIG.workspace.surface_height, float(mid[2]) + 0.03,
              np.array([0.06, 0.06]))
    model = builder.build([box])
    ik = DifferentialIK(model, CONTROL.ik, FRANKA, q0=LEFT)
    checker = ArmCollisionChecker(model, ik_arm_geoms(ik), PLANNING.clearance, PLANNING.proximal_clearance,
                                  PLANNING.joint_margin)
    return ik, checker


def _pair_distances(checker: ArmCollisionChecker, q: np.ndarray) -> tuple[float, float]:
    """The smallest gap (m) of the hand and wrist to the scene and base, and of the upper arm to the scene."""
    m, g = checker.model, checker.geoms
    d = mujoco.MjData(m)
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    ft = np.zeros(6)
    dist = lambda a, b: min(mujoco.mj_geomDistance(m, d, i, j, 0.2, ft) for i in a for j in b)  # noqa: E731
    return dist(g.hand + g.wrist, g.scene + g.base), dist(g.upper, g.scene)


def _box_gap(checker: ArmCollisionChecker, q: np.ndarray) -> float:
    """The arm's smallest gap (m) to the box."""
    m, g = checker.model, checker.geoms
    d = mujoco.MjData(m)
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    box = m.geom("ik_obstacle/0").id
    return min(mujoco.mj_geomDistance(m, d, i, box, 0.2, np.zeros(6)) for i in g.hand + g.wrist + g.upper)


def test_checker_agrees_with_pairwise_distances_and_gives_the_ik_model_its_contact_bits_back(blocked):
    ik, checker = blocked
    model = ik.model
    bits = (model.geom_contype.copy(), model.geom_conaffinity.copy(), model.geom_margin.copy())
    rng = np.random.default_rng(0)
    verdicts = {True: 0, False: 0}
    for q in rng.uniform(checker.lower, checker.upper, (60, 7)):
        ok = checker.valid(q)
        hand, upper = _pair_distances(checker, q)
        clear = hand >= PLANNING.clearance and upper >= PLANNING.proximal_clearance
        if ok:
            assert clear, (hand, upper)
        elif not clear:
            assert checker.closest_contact(q) is not None
        verdicts[ok] += 1
    assert verdicts[True] > 10 and verdicts[False] > 0
    # the straight arc passes through the box; its ends are clear
    assert checker.valid(LEFT) and checker.valid(RIGHT)
    assert not checker.valid((LEFT + RIGHT) / 2)
    hit = checker.closest_contact((LEFT + RIGHT) / 2)
    assert hit.other == "ik_obstacle/0" and hit.distance < PLANNING.clearance
    for before, after in zip(bits, (model.geom_contype, model.geom_conaffinity, model.geom_margin)):
        assert np.array_equal(before, after)


def test_planner_finds_a_path_around_a_box_the_straight_line_hits(blocked):
    _, checker = blocked
    assert not checker.segment_valid(LEFT, RIGHT, PLANNING.check_step)
    path = JointSpacePlanner(checker, PLANNING).plan(LEFT, [RIGHT], seed=0)
    assert path.planner == "RRTConnect"
    assert len(path.waypoints) >= 3
    assert np.allclose(path.start, LEFT) and np.allclose(path.goal, RIGHT)
    for a, b in zip(path.waypoints[:-1], path.waypoints[1:]):
        assert checker.segment_valid(a, b, PLANNING.check_step)
        # between the checks the arm may graze the clearance, never the obstacle itself
        n = int(np.ceil(np.linalg.norm(b - a) / (PLANNING.check_step / 4)))
        for s in np.linspace(0.0, 1.0, n + 1):
            assert _box_gap(checker, a + s * (b - a)) > 0.0
    assert path.length > np.linalg.norm(RIGHT - LEFT)
    # without the box the straight segment is the path
    box = checker.model.geom("ik_obstacle/0").id
    free = ArmCollisionChecker(checker.model, replace(checker.geoms, scene=tuple(g for g in checker.geoms.scene
                                                                                 if g != box)),
                               PLANNING.clearance, PLANNING.proximal_clearance, PLANNING.joint_margin)
    direct = JointSpacePlanner(free, PLANNING).plan(LEFT, [RIGHT], seed=0)
    assert direct.planner == "direct" and len(direct.waypoints) == 2


def test_same_seed_gives_the_same_path_whatever_was_planned_before(blocked):
    _, checker = blocked
    planner = JointSpacePlanner(checker, PLANNING)
    first = planner.plan(LEFT, [RIGHT], seed=7)
    other = planner.plan(LEFT, [RIGHT], seed=8)
    again = planner.plan(LEFT, [RIGHT], seed=7)
    assert np.array_equal(first.waypoints, again.waypoints)
    assert first.checks == again.checks
    assert not (len(other.waypoints) == len(first.waypoints) and np.array_equal(other.waypoints, first.waypoints))


def test_start_or_goals_in_collision_or_past_a_limit_are_named(blocked):
    _, checker = blocked
    planner = JointSpacePlanner(checker, PLANNING)
    inside = (LEFT + RIGHT) / 2
    with pytest.raises(StartInCollision, match="ik_obstacle/0"):
        planner.plan(inside, [RIGHT], seed=0)
    with pytest.raises(NoValidGoal, match="none of 1 goal"):
        planner.plan(LEFT, [inside], seed=0)
    # a goal nearer a joint limit than the sampling margin (as the IK may give one) is reached; one past the
    # limit is not
    near = LEFT.copy()
    near[0] = checker.limits[0, 1] - PLANNING.joint_margin / 2
    assert near[0] > checker.upper[0]
    assert planner.plan(LEFT, [near], seed=0).planner == "direct"
    near[0] = checker.limits[0, 1] + 0.01
    with pytest.raises(NoValidGoal, match="outside the joint limits"):
        planner.plan(LEFT, [near], seed=0)


def test_goal_configurations_reach_the_pose_clear_and_distinct(blocked):
    ik, checker = blocked
    pose = ik.tool_pose(RIGHT)
    q_before = ik.q
    goals = goal_configurations(ik, pose, RIGHT + 0.05, checker, PLANNING, np.random.default_rng(0),
                                CONTROL.skills.ik_rotation_tolerance)
    assert np.array_equal(ik.q, q_before)  # the IK's own state is left as it was
    assert len(goals) >= 2
    for i, q in enumerate(goals):
        dp = float(np.linalg.norm(ik.tool_pose(q).translation() - pose.translation()))
        assert dp <= PLANNING.goal_tolerance and checker.valid(q)
        assert all(np.linalg.norm(q - other) >= 0.05 for other in goals[:i])
    # a pose inside the box has no clear configuration
    inside = mink.SE3.from_rotation_and_translation(pose.rotation(), _tool_position(ik.model, (LEFT + RIGHT) / 2))
    assert goal_configurations(ik, inside, (LEFT + RIGHT) / 2, checker, PLANNING, np.random.default_rng(0),
                               CONTROL.skills.ik_rotation_tolerance) == []


def test_a_straight_move_is_planned_only_where_its_tool_keeps_to_the_line(blocked):
    """`plan_line`: a joint-1 turn moves the tool on an arc about the joint's axis, which strays from the chord
    between its ends by the arc's sagitta; the move is planned under a tolerance above that and refused below,
    and a segment through the box is refused as blocked."""
    ik, _ = blocked
    dt, tol = CONTROL.skills.control_dt, CONTROL.skills.ik_rotation_tolerance
    turn = 0.3
    goal = LEFT + [turn, 0, 0, 0, 0, 0, 0]  # away from the box
    # the tool's distance from joint 1's (vertical) axis, from the model itself
    d = mujoco.MjData(ik.model)
    d.qpos[:] = LEFT
    mujoco.mj_kinematics(ik.model, d)
    j1 = ik.model.joint(FRANKA.arm_joints[0]).id
    radius = float(np.linalg.norm((d.site(FRANKA.tool_site).xpos - d.xanchor[j1])[:2]))
    sagitta = radius * (1.0 - np.cos(turn / 2))
    assert sagitta > 0.004
    loose = FreeSpacePlanner(ik, replace(PLANNING, line_tolerance=sagitta + 0.001), dt, tol)
    timed = loose.plan_line("descend", LEFT, goal)
    assert timed.record.planner == "direct" and np.allclose(timed.trajectory.positions[-1], goal)
    strict = FreeSpacePlanner(ik, replace(PLANNING, line_tolerance=sagitta - 0.001), dt, tol)
    with pytest.raises(OffTheLine, match="strays") as err:
        strict.plan_line("descend", LEFT, goal)
    strayed = float(err.value.detail.split("strays ")[1].split(" mm")[0]) / 1000
    assert abs(strayed - sagitta) < 3e-4
    with pytest.raises(OffTheLine, match="blocked"):
        loose.plan_line("descend", LEFT, RIGHT)


def test_the_servo_keeps_a_timed_trajectory_to_a_fraction_of_a_milliradian(kitchen_scene):
    """Along a timed joint move from the start pose (the approach's, at the trajectories' limits), the servo
    with the trajectory's accelerations (their inertia fed forward, the arm at each sample at its time) keeps
    every joint within 0.5 mrad of it and ends there; the same samples without them are missed by several
    times that."""
    from control.servo import actuator_velocity_limits
    from control.skills import Skills

    errors = {}
    for with_accelerations in (True, False):
        sim = kitchen_scene(0)
        ik = DifferentialIK(ik_model_builder(sim.scene.robot_spec, FRANKA).build(), CONTROL.ik, FRANKA,
                            q0=sim.arm_qpos())
        limits = JointLimits(actuator_velocity_limits(sim.model, FRANKA, PLANNING.velocity_headroom),
                             np.array(PLANNING.max_acceleration), np.array(PLANNING.max_jerk))
        path = JointPath(np.array([sim.arm_qpos(), READY]), "test", 0.0, 0)
        traj = time_parameterise(path, limits, CONTROL.skills.control_dt)
        skills = Skills(sim, ik, CONTROL.skills, FRANKA)
        res = skills.follow_joints(traj.positions, settle=0.0,
                                   accelerations=traj.accelerations if with_accelerations else None)
        assert res.ok, res.detail
        errors[with_accelerations] = max(skills.tracking.joint_moving)
        if with_accelerations:  # and it ends at rest on the goal
            assert np.max(np.abs(sim.arm_qpos() - READY)) < 5e-4
    assert errors[True] < 5e-4, errors
    assert errors[False] > 3 * errors[True], errors


def test_time_parameterised_path_respects_every_joint_limit_at_every_sample():
    limits = JointLimits(np.array([0.7, 0.7, 0.7, 0.7, 0.96, 0.96, 0.96]), np.array(PLANNING.max_acceleration),
                         np.array(PLANNING.max_jerk))
    waypoints = np.array([LEFT, LEFT + [0.3, -0.4, 0.2, 0.5, -0.8, 0.1, 1.2], RIGHT])
    dt = CONTROL.skills.control_dt
    traj = time_parameterise(JointPath(waypoints, "test", 0.0, 0), limits, dt)
    tol = 1e-9
    assert np.all(np.abs(traj.velocities) <= limits.velocity + tol)
    assert np.all(np.abs(traj.accelerations) <= limits.acceleration + tol)
    # the samples themselves: finite differences are averages of the velocity and the acceleration
    assert np.all(np.abs(np.diff(traj.positions, axis=0)) <= limits.velocity * dt + tol)
    second = np.diff(traj.positions, 2, axis=0)[:-1]  # the last interval may be shorter than dt
    assert np.all(np.abs(second) <= limits.acceleration * dt * dt + tol)
    assert np.allclose(traj.positions[0], LEFT) and np.allclose(traj.positions[-1], RIGHT)
    assert np.allclose(traj.velocities[[0, -1]], 0.0) and np.all(np.diff(traj.times) <= dt + tol)
    # phase-synchronised: every sample lies on its straight segment, and it stops at the middle waypoint
    for q in traj.positions:
        off = []
        for a, b in zip(waypoints[:-1], waypoints[1:]):
            s = np.clip(np.dot(q - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
            off.append(np.linalg.norm(q - (a + s * (b - a))))
        assert min(off) < 1e-6
    assert np.min(np.linalg.norm(traj.positions - waypoints[1], axis=1)) < 1e-3
    # time-optimal per segment: no faster than the slowest joint at its velocity limit, and not much slower
    lower = sum(np.max(np.abs(b - a) / limits.velocity) for a, b in zip(waypoints[:-1], waypoints[1:]))
    assert lower < traj.duration < lower + 2.5



@pytest.mark.slow
def test_episode_with_planning_on_runs_its_free_space_motions_planned_and_records_them():
    """Oracle seed 0 with `planning.enabled`: the approach's joint move, its descent to the pregrasp and the
    return after the pour run along planned, timed paths; the record lists them in order, the tracking summary
    has the
    planned paths' joint error, and the summary prints a line per planned motion."""
    from pour.cli import format_summary
    from pour.episode import run_episode

    params = replace(CONTROL, planning=replace(PLANNING, enabled=True))
    record = run_episode(0, perception="oracle", control_params=params)
    result = record.result
    assert result.success, result.failure_detail
    motions = [m.motion for m in result.planned_motions]
    assert motions[:2] == ["approach", "descend"] and "return" in motions, motions
    assert all(m.duration_s > 0 and m.path_length_rad > 0 and m.waypoints >= 2 for m in result.planned_motions)
    out = record.to_dict()
    assert [m["motion"] for m in out["planned_motions"]] == motions
    # the joint servo follows the planned paths within a few mrad (a path it did not follow would show here)
    assert 0 < out["tracking"]["joint_moving_max_rad"] < 0.02
    assert sum(line.lstrip().startswith("planned ") for line in format_summary(out).splitlines()) == len(motions)
