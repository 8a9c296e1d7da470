"""control: IK accuracy and limits, motion profiles, servo accuracy at rest, grasp through a transport, pouring."""

from __future__ import annotations

import math

import mink
import mujoco
import numpy as np
import pytest

from control import LinearMotion, min_jerk
from control.ik import DifferentialIK, pose_error
from control.ik_model import build_ik_model, ik_model_builder
from control.motion import PourMotion, trapezoid
from pour.episode import targets_from_frame
from pour.scene import franka_spec, load_control_params, load_geometry_params
from pour.oracle import oracle_objects
from sim import KitchenSim, TaskConfig
from tests.oracle_control import oracle_control

FRANKA = franka_spec(TaskConfig.load())
CONTROL = load_control_params(TaskConfig.load())
GEOMETRY = load_geometry_params(TaskConfig.load())


@pytest.fixture(scope="module")
def ik_model():
    sim = KitchenSim()
    sim.reset(0)
    return build_ik_model(sim.scene.spec, FRANKA)


def _compiled_with_obstacles(builder, obstacles) -> mujoco.MjModel:
    """The reduced scene with the obstacles' geoms compiled in (what building once did every episode)."""
    sp = builder._reduced.copy()
    for i, ob in enumerate(obstacles):
        g = sp.worldbody.add_geom()
        g.name = f"ik_obstacle/{i}"
        half = max((ob.top_z - ob.bottom_z) / 2, 0.005)
        if ob.half_extents_xy is not None:
            g.type, g.size = mujoco.mjtGeom.mjGEOM_BOX, [*map(float, ob.half_extents_xy), half]
            g.quat = [np.cos(ob.yaw / 2), 0.0, 0.0, np.sin(ob.yaw / 2)]
        else:
            g.type, g.size = mujoco.mjtGeom.mjGEOM_CYLINDER, [float(ob.radius), half, 0.0]
        g.pos = [float(ob.centre_xy[0]), float(ob.centre_xy[1]), float(ob.bottom_z + half)]
        g.contype, g.conaffinity = 0, 1
    g = sp.body(FRANKA.hand_body).add_geom()
    g.name, g.type, g.size = "ik_carried_bottle", mujoco.mjtGeom.mjGEOM_CYLINDER, [0.035, 0.1, 0.0]
    g.contype, g.conaffinity, g.mass, g.density = 1, 0, 0.0, 0.0
    return sp.compile()


@pytest.mark.slow
def test_cached_ik_builder_matches_a_fresh_reduction_and_adds_each_episodes_obstacles(ik_model):
    sim = KitchenSim()
    sim.reset(0)
    builder = ik_model_builder(sim.scene.robot_spec, FRANKA)
    sim.reset(1)
    assert ik_model_builder(sim.scene.robot_spec, FRANKA) is builder  # every reset shares the reduced kitchen
    plain = builder.build()
    assert plain.nv == 7 and plain.ngeom == ik_model.ngeom  # same model as reducing the full scene
    frame = sim.render(rgb=False)
    obstacles = targets_from_frame(frame, oracle_objects(frame.labels), sim.scene.target,
                                   np.asarray(sim.config.robot.base_position), GEOMETRY).obstacles
    assert len(obstacles) >= 2 and {o.half_extents_xy is None for o in obstacles} == {True, False}
    builder.build(obstacles[::-1])  # another episode with as many obstacles: its shapes must not stay
    with_obstacles = builder.build(obstacles)
    compiled = _compiled_with_obstacles(builder, obstacles)
    assert with_obstacles.ngeom == plain.ngeom + len(obstacles) == compiled.ngeom
    for i in range(len(obstacles)):  # each obstacle's geom is the one a compile makes, with the same id
        g = compiled.geom(f"ik_obstacle/{i}").id
        assert with_obstacles.geom(f"ik_obstacle/{i}").id == g
        for field in ("type", "size", "pos", "quat", "rbound", "aabb", "sameframe", "contype", "conaffinity"):
            ours, theirs = (getattr(m, f"geom_{field}")[g] for m in (with_obstacles, compiled))
            assert np.array_equal(ours, theirs), (i, field, ours, theirs)
    # each obstacle stands where it was perceived, and the arm's geoms are as far from it as in the compiled model
    q0 = sim.arm_qpos()
    iks = [DifferentialIK(m, CONTROL.ik, FRANKA, q0=q0) for m in (with_obstacles, compiled)]
    distances = []
    for m, ik in zip((with_obstacles, compiled), iks):
        d = mujoco.MjData(m)
        d.qpos[:] = q0
        mujoco.mj_kinematics(m, d)
        for i, ob in enumerate(obstacles):
            assert d.geom_xpos[m.geom(f"ik_obstacle/{i}").id][:2] == pytest.approx(np.asarray(ob.centre_xy))
        distances.append([mujoco.mj_geomDistance(m, d, a, m.geom(f"ik_obstacle/{i}").id, 5.0, None)
                          for a in ik._hand for i in range(len(obstacles))])
    assert distances[0] == distances[1] and max(distances[0]) < 5.0
    # so the IK avoids the same geom pairs, in the same order, and solves the same steps to the last bit
    assert iks[0]._collision_free.geom_id_pairs == iks[1]._collision_free.geom_id_pairs
    goal = iks[0].tool_pose()
    goal = mink.SE3.from_rotation_and_translation(goal.rotation(), goal.translation() + np.array([0.0, 0.05, -0.3]))
    steps = [np.array([ik.step(goal, 0.02) for _ in range(20)]) for ik in iks]
    assert np.array_equal(steps[0], steps[1]) and np.abs(steps[0][-1] - q0).max() > 0.05


@pytest.mark.slow
def test_box_cull_gives_the_collision_rows_mink_gives_with_fewer_narrow_phases_and_rows():
    """Carrying a bottle down onto a perceived box obstacle (a hammer's), until the collision limit holds it
    above: the box-culled collision limit's QP rows are mink's own limit's rows that constrain anything (finite
    bound), bit for bit and in its order, box pairs among them, while it runs the narrow phase on fewer pairs."""
    sim = KitchenSim()
    sim.reset(0)
    frame = sim.render(rgb=False)
    obstacles = targets_from_frame(frame, oracle_objects(frame.labels), sim.scene.target,
                                   np.asarray(sim.config.robot.base_position), GEOMETRY).obstacles
    model = ik_model_builder(sim.scene.robot_spec, FRANKA).build(obstacles)
    ik = DifferentialIK(model, CONTROL.ik, FRANKA, q0=sim.arm_qpos())
    ik.set_carried_bottle(np.array([0.0, 0.0, 0.1]), np.array([1.0, 0.0, 0.0, 0.0]), 0.03, 0.08)
    ours = ik._collision_carry
    theirs = mink.CollisionAvoidanceLimit(model, ik._carry_pairs, **ik._collision_kw)
    box = next(o for o in obstacles if o.half_extents_xy is not None)
    goal = mink.SE3.from_rotation_and_translation(ik.tool_pose().rotation(), np.array([*box.centre_xy, 1.70]))
    active, fewer = 0, 0
    for _ in range(120):
        # the IK's own QP assembly (DAQP without qpsolvers' objects) gives mink.solve_ik's velocity bit for bit
        ik.frame_task.set_target(goal)
        mine = ik._velocity(ik._active_limits(), 0.02)
        minks = mink.solve_ik(ik.configuration, [ik.frame_task, ik.posture_task], 0.02, "daqp",
                              damping=CONTROL.ik.damping, limits=ik._active_limits())
        assert mine is not None and np.array_equal(mine, minks)
        ik.step(goal, 0.02)
        a, b = (lim.compute_qp_inequalities(ik.configuration, 0.02) for lim in (ours, theirs))
        constraining = np.isfinite(b.h)  # mink's other rows are 0 <= inf
        assert not np.any(b.G[~constraining])
        if not constraining.any():
            assert a.inactive
            continue
        assert np.array_equal(a.G, b.G[constraining]) and np.array_equal(a.h, b.h[constraining])
        active += int(ours._box_pair[constraining].sum())
        fewer += len(ours._broadphase_survivors(ik.configuration.data)) < len(theirs._broadphase_survivors(
            ik.configuration.data))
    assert active > 0 and fewer > 30
    assert 0 < ours.culls < 120  # 240 calls (two a step): the survivors were mostly reused, made again as it moved


def test_min_jerk_and_trapezoid_profiles():
    s = np.linspace(0, 1, 2001)
    for fn, peak in ((min_jerk, 1.875), (trapezoid, 1.25)):
        y = np.array([fn(x) for x in s])
        v = np.diff(y) / np.diff(s)
        assert y[0] == pytest.approx(0.0) and y[-1] == pytest.approx(1.0)
        assert np.all(v >= -1e-9)
        assert v.max() == pytest.approx(peak, rel=1e-2)
        assert abs(v[0]) < 1e-2 and abs(v[-1]) < 1e-2


def test_linear_motion_respects_speed_bounds():
    a = mink.SE3.from_translation(np.array([0.0, 0.5, 1.8]))
    b = mink.SE3.from_rotation_and_translation(mink.SO3.from_z_radians(1.0), np.array([0.3, 0.4, 1.9]))
    m = LinearMotion.between(a, b, max_speed=0.2, max_angular_speed=0.5, min_duration=0.3)
    ts = np.linspace(0, m.duration, 400)
    poses = [m.pose(t) for t in ts]
    dt = ts[1] - ts[0]
    lin = [np.linalg.norm(q.translation() - p.translation()) / dt for p, q in zip(poses, poses[1:])]
    ang = [pose_error(p, q)[1] / dt for p, q in zip(poses, poses[1:])]
    assert max(lin) <= 0.2 * 1.01 and max(ang) <= 0.5 * 1.01
    assert pose_error(poses[-1], b) == pytest.approx((0.0, 0.0), abs=1e-9)


def test_pour_motion_keeps_the_mouth_on_its_line():
    start = mink.SE3.from_rotation_and_translation(mink.SO3.from_x_radians(0.3), np.array([0.1, 0.5, 1.8]))
    mouth_in_tool = np.array([-0.1, 0.0, 0.03])
    m0, m1 = np.array([0.0, 0.55, 1.95]), np.array([0.0, 0.55, 1.8])
    pm = PourMotion(start, mouth_in_tool, np.array([1.0, 0.0, 0.0]), math.radians(130), m0, m1, 3.0)
    for s in (0.0, 0.3, 0.7, 1.0):
        pose = pm.pose_at(s)
        assert np.allclose(pose.apply(mouth_in_tool), (1 - s) * m0 + s * m1, atol=1e-9)
    tilt = pose_error(pm.pose_at(1.0), pm.pose_at(0.0))[1]
    assert tilt == pytest.approx(math.radians(130), abs=1e-6)



def test_ik_reaches_random_reachable_poses_within_limits(ik_model):
    """From a perturbed start, IK converges to poses that random in-limit configurations reach, within 2 mm and
    1 degree, with every intermediate configuration inside the joint limits and every step within the Franka's
    joint velocity limits."""
    rng = np.random.default_rng(0)
    lo, hi = ik_model.jnt_range[:, 0], ik_model.jnt_range[:, 1]
    vmax = np.asarray(FRANKA.velocity_limits)
    ik = DifferentialIK(ik_model, CONTROL.ik, FRANKA, collision=False)
    dt = 0.02
    solved = 0
    for _ in range(12):
        q_goal = rng.uniform(lo + 0.3, hi - 0.3)
        target = ik.tool_pose(q_goal)
        q0 = np.clip(q_goal + rng.uniform(-0.35, 0.35, 7), lo + 0.05, hi - 0.05)
        ik.reset(q0)
        ik.set_posture(q0)
        q_prev = ik.q
        for _ in range(400):
            q = ik.step(target, dt)
            assert np.all(q >= lo - 1e-6) and np.all(q <= hi + 1e-6)
            assert np.all(np.abs(q - q_prev) / dt <= vmax * (1 + 1e-6) + 1e-9)
            q_prev = q
            dp, dr = pose_error(ik.tool_pose(), target)
            if dp < 0.002 and dr < math.radians(1.0):
                solved += 1
                break
    assert solved == 12


def test_the_ik_stops_avoiding_only_the_obstacles_it_is_told_to_drop(seed1_cup_kitchen):
    """The mug of seed 1 has a handle obstacle (the target's second): dropped, the hand and the carried bottle no
    longer keep clear of it; the mug's body and the counter stay obstacles."""
    control = oracle_control(seed1_cup_kitchen)
    ik = control.ik
    parts = [i for i, o in enumerate(control.targets.obstacles) if o.of_target]
    assert len(parts) == 2
    body, handle = (ik.model.geom(f"ik_obstacle/{i}").id for i in parts)

    def avoided() -> tuple[set[int], set[int]]:
        return tuple({g for pair in limit.geom_id_pairs for g in pair}
                     for limit in (ik._collision_free, ik._collision_carry))

    before = avoided()
    assert all({body, handle} <= geoms for geoms in before)
    ik.drop_obstacles([parts[1]])
    after = avoided()
    assert all(body in geoms and handle not in geoms for geoms in after)
    assert all(b - a == {handle} for b, a in zip(before, after))


def test_the_controller_tuning_comes_from_the_yaml_and_a_bad_section_is_one_clear_error(tmp_path):
    import yaml

    from control import SequencerParams, VerdictParams
    from control.ik import IKParams
    from control.skills import SkillParams
    from perception.geometry import GeometryParams
    from scenes import DEFAULT_TASK_CONFIG
    from sim import SceneConfigError

    raw = yaml.safe_load(DEFAULT_TASK_CONFIG.read_text())
    params = load_control_params(TaskConfig.load())
    assert params.sequencer.pour.angle == pytest.approx(math.radians(140))
    assert params.sequencer.approach.ready_q == tuple(raw["sequencer"]["approach"]["ready_q"])
    assert params.sequencer.approach.pitches == pytest.approx((0.0, math.radians(20), math.radians(35)))
    assert params.verdict.success_poured_fraction == raw["verdict"]["success_poured_fraction"]
    assert params.skills.control_dt == 0.02 and params.ik.environment_box == ((-0.7, 0.15, 1.55), (0.7, 1.1, 2.5))
    path = tmp_path / "task.yaml"
    for section, change, message in (
            ("sequencer", {"tilt_speed": 1.0}, r"task\.yaml: sequencer\.tilt_speed is not a known key; the keys of "
                                               r"sequencer are approach, grasp"),
            ("sequencer.pour", {"tilt_time": "slow"},
             r"task\.yaml: sequencer\.pour\.tilt_time is 'slow', not a number; write a number"),
            ("sequencer.approach", {"yaws": 0.5}, r"task\.yaml: sequencer\.approach\.yaws is 0\.5, not a list"),
            ("verdict", {"success_poured_fraction": "most"},
             r"task\.yaml: verdict\.success_poured_fraction is 'most', not a number"),
            ("skills", {"control_dt": True}, r"task\.yaml: skills\.control_dt is True, not a number"),
            ("ik", {"environment_box": [[0, 0, 2], [1, 1, 1]]}, r"task\.yaml: ik\.environment_box is .*whose first corner is above its second")):
        bad = yaml.safe_load(DEFAULT_TASK_CONFIG.read_text())
        group = bad
        for key in section.split("."):
            group = group[key]
        group.update(change)
        path.write_text(yaml.safe_dump(bad))
        with pytest.raises(SceneConfigError, match=message):
            load_control_params(TaskConfig.load(path))
    bad = yaml.safe_load(DEFAULT_TASK_CONFIG.read_text())
    del bad["sequencer"]["pour"]["tilt_time"], bad["sequencer"]["pour"]["yaws"]
    path.write_text(yaml.safe_dump(bad))
    with pytest.raises(SceneConfigError, match=r"sequencer\.pour misses yaws, tilt_time; add them"):
        load_control_params(TaskConfig.load(path))
    for cls, section in ((SequencerParams, "sequencer"), (SkillParams, "skills"), (IKParams, "ik"),
                         (VerdictParams, "verdict"),
                         (GeometryParams, "geometry")):
        # every value has its one owner in the YAML (the finger pads' height is the robot's)
        assert set(cls.__dataclass_fields__) - {"finger_pad_half_height"} == set(raw[section])
    shared = {"grasp": {"top_margin", "pad_half_height"}}  # read from geometry: and robot:
    for name, group in SequencerParams.__dataclass_fields__.items():
        if name != "episode_time_limit":
            own = set(getattr(params.sequencer, name).__dataclass_fields__) - shared.get(name, set())
            assert own == set(raw["sequencer"][name]), name
    assert params.sequencer.grasp.top_margin == raw["geometry"]["grasp_top_margin"]
    assert params.sequencer.grasp.pad_half_height == raw["robot"]["finger_pad_half_height"]
    geometry = load_geometry_params(TaskConfig.load())
    assert geometry.pour_mouth_clearance == raw["geometry"]["pour_mouth_clearance"]
    assert isinstance(geometry.profile_min_points, int) and geometry.profile_min_points == 12
    for change, message in (({"profile_min_points": 12.5}, r"geometry\.profile_min_points is 12\.5, not a whole number"),
                            ({"rim_band": "wide"}, r"geometry\.rim_band is 'wide', not a number"),
                            ({"rim_width": 0.01}, r"geometry\.rim_width is not a known key; did you mean"),
                            ({"finger_pad_half_height": 0.01}, r"geometry\.finger_pad_half_height is set elsewhere; "
                                                                r"remove it here: it is read from robot\.")):
        bad = yaml.safe_load(DEFAULT_TASK_CONFIG.read_text())
        bad["geometry"].update(change)
        path.write_text(yaml.safe_dump(bad))
        with pytest.raises(SceneConfigError, match=message):
            load_geometry_params(TaskConfig.load(path))
