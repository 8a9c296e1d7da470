"""control: IK accuracy and limits, motion profiles, servo accuracy at rest, grasp through a transport, pouring."""

from __future__ import annotations

import math

import mink
import mujoco
import numpy as np
import pytest

from control import LinearMotion, PickAndPour, PlanInfeasible, min_jerk
from control.ik import DifferentialIK, pose_error
from control.ik_model import build_ik_model, ik_model_builder
from control.motion import PourMotion, trapezoid
from control.servo import actuator_velocity_limits
from pour.episode import franka_spec, load_control_params, load_geometry_params, targets_from_frame
from pour.oracle import oracle_objects
from sim import KitchenSim, TaskConfig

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
    m = LinearMotion.between(a, b, max_speed=0.2, max_angular_speed=0.5)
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


def oracle_sequencer(sim: KitchenSim) -> PickAndPour:
    """A sequencer for the reset `sim`'s scene, on targets from the oracle's masks, ready to plan and run."""
    frame = sim.render(rgb=False)
    base = np.asarray(sim.config.robot.base_position)
    targets = targets_from_frame(frame, oracle_objects(frame.labels), sim.scene.target, base, GEOMETRY)
    ik = DifferentialIK(build_ik_model(sim.scene.spec, FRANKA, obstacles=targets.obstacles), CONTROL.ik, FRANKA,
                        q0=sim.arm_qpos(),
                        velocity_limits=actuator_velocity_limits(sim.model, FRANKA,
                                                                 CONTROL.ik.actuator_speed_headroom))
    return PickAndPour(sim, ik, targets, base, CONTROL.sequencer, CONTROL.skills, FRANKA)


def test_the_ik_stops_avoiding_only_the_obstacles_it_is_told_to_drop():
    """The mug of seed 1 has a handle obstacle (the target's second): dropped, the hand and the carried bottle no
    longer keep clear of it; the mug's body and the counter stay obstacles."""
    sim = KitchenSim()
    sim.reset(1, target="cup")
    seq = oracle_sequencer(sim)
    ik = seq.ik
    parts = [i for i, o in enumerate(seq.targets.obstacles) if o.of_target]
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


@pytest.fixture(scope="module")
def pick_scene():
    """Seed-1 scene (a cup) with targets from oracle masks and a sequencer ready to run."""
    sim = KitchenSim()
    sim.reset(1, target="cup")
    seq = oracle_sequencer(sim)
    return sim, seq, seq.plan()


@pytest.mark.slow
def test_servo_tracks_within_5mm_at_rest_grasp_holds_through_transport_and_pour_fills_the_cup(pick_scene):
    sim, seq, plan = pick_scene
    sk = seq.skills
    assert seq._approach(plan)[0].ok  # no lookout: the plan it followed is `plan`
    # At rest before the grasp: the measured tool is within 5 mm of the commanded pose.
    assert sk.hold(0.5).ok
    dp, _ = pose_error(sk.measured_tool_pose(), plan.grasp)
    assert dp < 0.005
    assert seq._grasp(plan).ok
    assert sk.move_to(plan.lift, max_speed=0.15).ok
    z_lifted = sim.object_pose("bottle")[0][2]
    assert z_lifted > sim.config.workspace.surface_height + 0.03
    # 0.5 m of transport: 0.25 m sideways and back.
    lift = plan.lift
    side = np.cross([0.0, 0.0, 1.0], lift.rotation().as_matrix()[:, 2])
    side = side / np.linalg.norm(side) * 0.25
    away = mink.SE3.from_rotation_and_translation(lift.rotation(), lift.translation() + side)
    assert sk.move_to(away).ok
    assert sk.move_to(lift).ok
    bottle = sim.model.body("bottle").id
    assert sk.held_body() == bottle
    hand = sk.measured_tool_pose().translation()
    assert np.linalg.norm(sim.object_pose("bottle")[0][:2] - hand[:2]) < 0.08
    # Pour over the container: most particles end up in it.
    assert seq._transport(plan).ok
    assert sk.follow(plan.pour, settle=0.5).ok
    assert seq._hold_until_flow_stops().ok
    lm = sim.liquid_metrics()
    assert lm.poured_fraction >= 0.8, lm
    assert sk.held_body() == bottle
    stats = sk.tracking.summary()
    assert stats["rest_pos_mean_m"] < 0.005



def test_the_controller_tuning_comes_from_the_yaml_and_a_bad_section_is_one_clear_error(tmp_path):
    import yaml

    from control import SequencerParams
    from control.ik import IKParams
    from control.skills import SkillParams
    from perception.geometry import GeometryParams
    from scenes import DEFAULT_TASK_CONFIG
    from sim import SceneConfigError

    raw = yaml.safe_load(DEFAULT_TASK_CONFIG.read_text())
    params = load_control_params(TaskConfig.load())
    assert params.sequencer.pour_angle == pytest.approx(math.radians(140))
    assert params.sequencer.ready_q == tuple(raw["sequencer"]["ready_q"])
    assert params.sequencer.approach_pitches == pytest.approx((0.0, math.radians(20), math.radians(35)))
    assert params.skills.control_dt == 0.02 and params.ik.environment_box == ((-0.7, 0.15, 1.55), (0.7, 1.1, 2.5))
    path = tmp_path / "task.yaml"
    for section, change, message in (
            ("sequencer", {"tilt_speed": 1.0}, r"task\.yaml: sequencer: unknown tilt_speed \(the keys are"),
            ("sequencer", {"tilt_time": "slow"}, r"task\.yaml: sequencer\.tilt_time must be a number"),
            ("sequencer", {"approach_yaws": 0.5}, r"task\.yaml: sequencer\.approach_yaws must be a list"),
            ("skills", {"control_dt": True}, r"task\.yaml: skills\.control_dt must be a number"),
            ("ik", {"environment_box": [[0, 0, 2], [1, 1, 1]]}, r"task\.yaml: ik\.environment_box must be .*low < high")):
        bad = yaml.safe_load(DEFAULT_TASK_CONFIG.read_text())
        bad[section].update(change)
        path.write_text(yaml.safe_dump(bad))
        with pytest.raises(SceneConfigError, match=message):
            load_control_params(TaskConfig.load(path))
    bad = yaml.safe_load(DEFAULT_TASK_CONFIG.read_text())
    del bad["sequencer"]["tilt_time"], bad["sequencer"]["approach_yaws"]
    path.write_text(yaml.safe_dump(bad))
    with pytest.raises(SceneConfigError, match=r"sequencer: missing approach_yaws, tilt_time"):
        load_control_params(TaskConfig.load(path))
    for cls, section in ((SequencerParams, "sequencer"), (SkillParams, "skills"), (IKParams, "ik"),
                         (GeometryParams, "geometry")):
        assert set(cls.__dataclass_fields__) == set(raw[section])  # every value has its one owner in the YAML
    geometry = load_geometry_params(TaskConfig.load())
    assert geometry.pour_mouth_clearance == raw["geometry"]["pour_mouth_clearance"]
    assert isinstance(geometry.profile_min_points, int) and geometry.profile_min_points == 12
    for change, message in (({"profile_min_points": 12.5}, r"geometry\.profile_min_points must be a whole number"),
                            ({"rim_band": "wide"}, r"geometry\.rim_band must be a number"),
                            ({"rim_width": 0.01}, r"geometry: unknown rim_width")):
        bad = yaml.safe_load(DEFAULT_TASK_CONFIG.read_text())
        bad["geometry"].update(change)
        path.write_text(yaml.safe_dump(bad))
        with pytest.raises(SceneConfigError, match=message):
            load_geometry_params(TaskConfig.load(path))


@pytest.mark.slow
def test_a_held_bellied_jar_stays_put_in_the_fingers():
    """Seed 8140's jar (its body narrows above the grasp) held up for 6 s: it stays within 3 mm of where the
    fingers took it. With the kitchen MJCF's finger gain (500 N/m, ~16 N per finger) it crept ~2 mm/s down the
    fingers under pyramidal cones until they reached its shoulder and it dropped."""
    sim = KitchenSim()
    sim.reset(8140)
    assert sim.scene.objects[0].family == "jar"
    seq = oracle_sequencer(sim)
    plan = seq.plan()
    sk = seq.skills
    assert seq._approach(plan)[0].ok and seq._grasp(plan).ok
    assert sk.move_to(plan.lift, max_speed=0.15).ok

    def bottle_in_hand() -> np.ndarray:
        hand = sk.measured_tool_pose()
        return hand.rotation().inverse().apply(sim.object_pose("bottle")[0] - hand.translation())

    start = bottle_in_hand()
    assert sk.hold(6.0).ok
    assert sk.held_body() == sim.model.body("bottle").id
    assert np.linalg.norm(bottle_in_hand() - start) < 0.003, (start, bottle_in_hand())


@pytest.mark.slow
def test_a_pour_whose_untilt_cannot_come_back_is_refused_before_the_arm_moves():
    """Seed 8207: held by the level approach, the wine bottle tilts into the cup beside the robot, but on the way
    back upright the arm takes another configuration and the bottle stops 7.5 mm from the robot's base, 10 mm
    short of the pour's start (ik_infeasible in the untilt, after a full pour). The plan's rehearsal now holds
    the bottle in the hand and runs the untilt too: the level approach is refused and the plan chosen instead
    comes back upright within the skills' tolerance."""
    sim = KitchenSim()
    sim.reset(8207)
    assert sim.scene.target == "cup" and sim.scene.objects[0].family == "wine"
    seq = oracle_sequencer(sim)
    ik = seq.ik
    with pytest.raises(PlanInfeasible, match="no tilt direction"):
        seq._plan(0.0, 0.0)
    plan = seq.plan()
    assert (plan.approach_pitch, plan.approach_yaw) != (0.0, 0.0)
    assert not ik.carrying  # planning leaves the IK as it found it
    # the chosen plan's tilt and untilt through the IK with the bottle in the hand, as the episode runs them
    ik.reset(plan.grasp_q)
    seq._carried_geom(plan.mouth_in_tool, plan.base_in_tool)
    assert ik.solve(plan.pour.pose_at(0.0), max_iterations=400).converged
    dt = CONTROL.skills.control_dt
    for motion in (plan.pour, plan.pour.reversed(CONTROL.sequencer.untilt_time)):
        for k in range(1, int(np.ceil(motion.duration / dt)) + 1):
            ik.step(motion.pose(k * dt), dt)
    for _ in range(int(round(CONTROL.sequencer.untilt_settle / dt))):
        ik.step(plan.pour_start, dt)
    assert pose_error(ik.tool_pose(), plan.pour_start)[0] <= CONTROL.skills.ik_position_tolerance


@pytest.fixture(scope="module")
def cup_scene():
    """Seed-1 scene (a cup) and a sequencer on its oracle targets, for planning only."""
    sim = KitchenSim()
    sim.reset(1, target="cup")
    return sim, oracle_sequencer(sim)


# every pour yaw the YAML's comment lists (the shipped tuning pours radially only): 0, +30, -30, -60, +45, -90 deg
TURNED_POUR_YAWS = tuple(math.radians(d) for d in (0.0, 30.0, -30.0, -60.0, 45.0, -90.0))


def _swing(plan, base_xy: np.ndarray) -> tuple[float, float]:
    """At full tilt, the bottle base's horizontal offset from the mouth: (along the radial robot base ->
    container direction, across it), m."""
    full = plan.pour.pose_at(1.0)
    offset = (full.apply(plan.base_in_tool) - full.apply(plan.mouth_in_tool))[:2]
    radial = np.asarray(plan.pour.mouth_end)[:2] - base_xy
    radial /= np.linalg.norm(radial)
    return float(offset @ radial), float(abs(radial[0] * offset[1] - radial[1] * offset[0]))


def test_a_turned_pour_swings_the_bottle_out_over_another_side_of_the_container(cup_scene):
    """The pour yaw turns the hand, and the tilt axis with it: at yaw 0 the bottle's body swings out across the
    robot's line to the container; turned 90 degrees it swings along that line (towards or away from the robot)."""
    sim, seq = cup_scene
    base_xy = np.asarray(sim.config.robot.base_position)[:2]
    radial_plan = seq._plan(0.0, 0.0, None, 0.0)
    turned = seq._plan(0.0, 0.0, None, -math.pi / 2)
    assert radial_plan.pour_placement.yaw_deg == 0.0 and turned.pour_placement.yaw_deg == pytest.approx(-90.0)
    along, across = _swing(radial_plan, base_xy)
    assert across > 0.05 and abs(along) < 0.01
    along, across = _swing(turned, base_xy)
    assert abs(along) > 0.05 and across < 0.01
    # the mouth ends over the opening either way
    for plan in (radial_plan, turned):
        assert np.asarray(plan.pour.mouth_end)[:2] == pytest.approx(np.asarray(seq.targets.pour.centre)[:2], abs=1e-6)


def test_pick_ups_whose_pour_is_blocked_pour_from_the_next_yaw_only_after_every_radial_plan_failed(cup_scene,
                                                                                                    monkeypatch):
    """With every radial pour refused, every pick-up candidate is tried at the radial yaw first, then the first
    one that could pick the bottle up pours from the next of `pour_yaws` (+30 deg); a candidate whose pick-up
    failed is not tried again."""
    from control.outcome import PourInfeasible

    from dataclasses import replace

    sim, seq = cup_scene
    base_xy = np.asarray(sim.config.robot.base_position)[:2]
    radial = horizontal_unit(np.asarray(seq.targets.pour.centre)[:2] - base_xy)
    choose, plan_one, calls = seq._choose_pour, seq._plan, []
    monkeypatch.setattr(seq, "params", replace(seq.params, pour_yaws=TURNED_POUR_YAWS))

    def choose_blocked(start, mouth_tool, axis, *args):
        if abs(float(np.asarray(axis)[:2] @ radial)) > 0.999:
            raise PourInfeasible("blocked for the test")
        return choose(start, mouth_tool, axis, *args)

    def plan_logged(pitch, yaw, height, pour_yaw):
        try:
            plan = plan_one(pitch, yaw, height, pour_yaw)
        except PlanInfeasible as err:
            calls.append((pitch, yaw, height, pour_yaw, type(err).__name__))
            raise
        calls.append((pitch, yaw, height, pour_yaw, "ok"))
        return plan

    monkeypatch.setattr(seq, "_choose_pour", choose_blocked)
    monkeypatch.setattr(seq, "_plan", plan_logged)
    plan = seq.plan()
    p = seq.params
    n_candidates = len(seq.grasp_heights()) * len(p.approach_pitches) * len(p.approach_yaws)
    first_pass = calls[:n_candidates]
    assert all(c[3] == 0.0 for c in first_pass) and all(c[4] != "ok" for c in first_pass)
    first_picked_up = next(c[:3] for c in first_pass if c[4] == "PourInfeasible")
    assert calls[n_candidates:] == [(*first_picked_up, p.pour_yaws[1], "ok")]
    assert plan.pour_placement.yaw_deg == pytest.approx(math.degrees(p.pour_yaws[1])) == pytest.approx(30.0)
    axis = np.asarray(plan.pour.axis)[:2]
    assert float(axis @ radial) == pytest.approx(math.cos(math.radians(30.0)), abs=1e-6)


def horizontal_unit(v: np.ndarray) -> np.ndarray:
    return np.asarray(v, dtype=float) / np.linalg.norm(v)


@pytest.mark.parametrize("family_set, seed", [("train", 0), pytest.param("train", 2, marks=pytest.mark.slow),
                                              pytest.param("novel", 1, marks=pytest.mark.slow),
                                              pytest.param("novel", 3, marks=pytest.mark.slow)])
def test_the_wrist_camera_at_the_approach_finds_the_bottle_where_it_stands(family_set, seed):
    """The closed loop's look from the approach's first pose (`EpisodeLookout.at_pregrasp`, the wrist camera's
    depth fitted with the bottle's known shape): where the scene camera put it, and 3 cm away after it slid,
    the axis to 2 mm of the simulator's, and the grasp moved with it."""
    from pour.episode import EpisodeLookout

    sim = KitchenSim(family_set=family_set)
    sim.reset(seed)
    seq = oracle_sequencer(sim)
    plan = seq.plan()
    arm = [sim.model.joint(j).qposadr[0] for j in sim.config.robot.arm_joints]
    sim.data.qpos[arm] = plan.approach_q
    mujoco.mj_forward(sim.model, sim.data)
    base = np.asarray(sim.config.robot.base_position)
    lookout = EpisodeLookout(None, lambda: sim.render(sim.wrist_camera, rgb=False, depth=True, labels=False),
                             sim.scene.target, base, GEOMETRY)
    targets = seq.targets
    still = lookout.at_pregrasp(targets)
    truth = sim.object_pose("source")[0][:2]
    assert np.linalg.norm(still.bottle.axis_xy - truth) < 0.002
    moved = sim.shift_object("source", 0.03, np.random.default_rng(seed))
    assert moved is not None
    mujoco.mj_forward(sim.model, sim.data)
    slid = lookout.at_pregrasp(targets)
    truth = sim.object_pose("source")[0][:2]
    assert np.linalg.norm(slid.bottle.axis_xy - truth) < 0.002
    assert slid.grasp.position[:2] == pytest.approx(slid.bottle.axis_xy) and slid.pour is targets.pour
    assert slid.grasp.height == pytest.approx(targets.grasp.height)  # the same bottle: the same grasp height
