"""Foundation: scene building, determinism, depth geometry, labels, liquid, clear errors."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import NamedTuple
import mujoco
import numpy as np
import pytest

from scenes.iit_aff import AFFORDANCE_ID, OBJECT_ID
from sim import KitchenSim, SceneConfigError, TaskConfig


@pytest.fixture(scope="module")
def sim0() -> KitchenSim:
    sim = KitchenSim(target="bowl", distractor_count=2)
    sim.reset(5)
    return sim


def backproject(frame, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """World points of pixels (rows, cols) from metric depth, intrinsics and camera pose (MuJoCo camera axes)."""
    k = frame.intrinsics
    d = frame.depth[rows, cols].astype(np.float64)
    cam = np.stack([(cols - k.cx) / k.fx * d, -(rows - k.cy) / k.fy * d, -d], axis=1)
    pose = frame.world_from_camera
    return cam @ pose[:3, :3].T + pose[:3, 3]


@pytest.mark.slow
def test_same_seed_same_scene_different_seed_different_scene():
    a, b, c = KitchenSim(), KitchenSim(), KitchenSim()
    a.reset(11)
    b.reset(11)
    c.reset(12)
    fa, fb, fc = a.render(), b.render(), c.render()
    assert np.array_equal(fa.rgb, fb.rgb)
    assert np.array_equal(fa.depth, fb.depth)
    assert np.array_equal(fa.labels.affordance_map, fb.labels.affordance_map)
    assert np.array_equal(fa.labels.instance_map, fb.labels.instance_map)
    assert np.array_equal(a.data.qpos, b.data.qpos)
    placements_a = [(o.kind, o.placement.x, o.placement.y) for o in a.objects]
    placements_c = [(o.kind, o.placement.x, o.placement.y) for o in c.objects]
    assert placements_a != placements_c
    assert np.mean(fa.rgb != fc.rgb) > 0.01


def _box_surface_distance(points_local: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Unsigned distance of points (geom frame) to the surface of a box of half sizes `half`."""
    q = np.abs(points_local) - half
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = np.minimum(q.max(axis=1), 0.0)
    return np.abs(outside + inside)


def test_depth_backprojects_onto_true_box_surfaces_within_2mm(sim0):
    frame = sim0.render()
    m, d = sim0.model, sim0.data
    checked = 0
    for gid in np.unique(frame.labels.geom_id_map):
        if gid < 0 or m.geom_type[gid] != mujoco.mjtGeom.mjGEOM_BOX:
            continue
        rows, cols = np.nonzero(frame.labels.geom_id_map == gid)
        # Pixels on the geom's silhouette mix two surfaces; keep those whose 3x3 neighbourhood is the same geom.
        keep = [(r, c) for r, c in zip(rows, cols)
                if 0 < r < frame.depth.shape[0] - 1 and 0 < c < frame.depth.shape[1] - 1
                and np.all(frame.labels.geom_id_map[r - 1:r + 2, c - 1:c + 2] == gid)]
        if len(keep) < 20:
            continue
        rr, cc = np.array(keep).T
        world = backproject(frame, rr, cc)
        local = (world - d.geom_xpos[gid]) @ d.geom_xmat[gid].reshape(3, 3)
        dist = _box_surface_distance(local, m.geom_size[gid])
        assert np.percentile(dist, 99) < 0.002, (m.geom(gid).name, float(np.percentile(dist, 99)))
        checked += 1
    assert checked >= 5  # walls, handles and kitchen boxes were actually tested


def test_labels_carry_class_and_part_affordances_and_boxes_enclose_masks(sim0):
    labels = sim0.render().labels
    expected_parts = {
        "bottle": {AFFORDANCE_ID["w-grasp"], AFFORDANCE_ID["contain"]},
        "bowl": {AFFORDANCE_ID["contain"], AFFORDANCE_ID["w-grasp"]},
        "cup": {AFFORDANCE_ID["contain"], AFFORDANCE_ID["w-grasp"]},
        "pan": {AFFORDANCE_ID["contain"], AFFORDANCE_ID["grasp"]},
        "knife": {AFFORDANCE_ID["cut"], AFFORDANCE_ID["grasp"]},
        "spatula": {AFFORDANCE_ID["support"], AFFORDANCE_ID["grasp"]},
        "hammer": {AFFORDANCE_ID["pound"], AFFORDANCE_ID["grasp"]},
    }
    visible = set(labels.box_instance_ids.tolist())
    assert {1, 2} <= visible  # bottle and target are in view
    for obj in sim0.objects:
        mask = labels.instance_map == obj.instance_id
        if obj.instance_id not in visible:
            continue
        assert labels.instance_classes[obj.instance_id] == OBJECT_ID[obj.kind]
        present = set(np.unique(labels.affordance_map[mask]).tolist())
        assert present <= expected_parts[obj.kind] | {0}, (obj.kind, present)
        assert len(present - {0}) == 2, (obj.kind, present)  # both parts of every object are seen from above
        i = int(np.nonzero(labels.box_instance_ids == obj.instance_id)[0][0])
        x1, y1, x2, y2 = labels.boxes[i].astype(int)
        rows, cols = np.nonzero(mask)
        assert (x1, y1, x2, y2) == (cols.min(), rows.min(), cols.max() + 1, rows.max() + 1)  # exclusive ends
        assert labels.box_classes[i] == OBJECT_ID[obj.kind]
    # Everything that is not a task object is background.
    assert np.all(labels.affordance_map[labels.instance_map == 0] == 0)


def test_intrinsics_follow_fovy(sim0):
    frame = sim0.render(rgb=False, labels=False)
    fovy = math.radians(sim0.config.camera.fovy_deg)
    assert frame.intrinsics.fy == pytest.approx(240 / math.tan(fovy / 2))
    assert frame.depth.dtype == np.float32 and frame.depth.shape == (480, 640)


def test_the_robot_and_the_wrist_camera_are_the_yamls(sim0):
    robot, camera = sim0.config.robot, sim0.config.camera
    m, d = sim0.model, sim0.data
    d.qpos[[m.jnt_qposadr[m.joint(j).id] for j in robot.arm_joints]] = np.arange(1, 8) * 0.1
    assert np.allclose(sim0.arm_qpos(), np.arange(1, 8) * 0.1)  # the simulator reads the YAML's joints
    wrist = m.camera("wrist_camera")
    assert m.body(int(wrist.bodyid[0])).name == robot.hand_body
    assert np.allclose(wrist.pos, camera.wrist_camera_position) and wrist.fovy[0] == camera.wrist_camera_fovy_deg
    assert all(m.body_gravcomp[i] == 1.0 for i in range(m.nbody) if m.body(i).name.startswith(robot.link_prefix))
    for name in robot.finger_actuators:  # the YAML's grip, not the kitchen MJCF's 500 N/m
        a = m.actuator(name)
        assert a.gainprm[0] == robot.finger_grip_gain == -a.biasprm[1] and robot.finger_grip_gain != 500.0
    sim0.reset(5)  # the joints set above


def test_a_kitchen_without_liquid_builds_and_steps():
    from dataclasses import replace

    cfg = TaskConfig.load()
    dry = KitchenSim(replace(cfg, liquid=replace(cfg.liquid, particle_count=0)), target="bowl")
    dry.reset(0)  # an empty particle list once indexed the model with a float array
    dry.step(10)
    assert dry.particle_positions().shape == (0, 3) and dry.liquid_metrics().poured_fraction == 0.0


@pytest.mark.slow
def test_upright_bottle_keeps_every_particle_for_10_s():
    sim = KitchenSim(target="cup", distractor_count=0)
    sim.reset(2)
    sim.step(5000)  # 10 s at 2 ms
    metrics = sim.liquid_metrics()
    assert metrics.in_bottle_fraction == 1.0
    assert metrics.bottle_upright and metrics.unstable is None


def _smoothstep(a: float) -> float:
    return a * a * (3 - 2 * a)


@pytest.mark.slow
def test_scripted_tilt_pours_most_of_the_liquid_into_the_bowl():
    sim = KitchenSim(target="bowl", distractor_count=0)
    sim.reset(3)
    sim.hold_bottle_kinematically(True)
    bottle_pos, bottle_quat = sim.object_pose("bottle")
    bowl_pos, _ = sim.object_pose("target")
    bottle, bowl = sim.object("bottle").geometry, sim.object("target").geometry
    towards = (bowl_pos - bottle_pos) * np.array([1.0, 1.0, 0.0])
    axis = np.cross([0.0, 0.0, 1.0], towards / np.linalg.norm(towards))
    lift = bottle_pos + np.array([0.0, 0.0, 0.25])
    steps = 1500

    def pose_at(tilt: float, lower: float) -> tuple[np.ndarray, np.ndarray]:
        q = np.zeros(4)
        mujoco.mju_axisAngle2Quat(q, axis, tilt)
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, q)
        mouth = bowl_pos + [0.0, 0.0, bowl.rim_height + 0.05 + (bottle.height + 0.03) * (1 - lower)]
        out = np.zeros(4)
        mujoco.mju_mulQuat(out, q, bottle_quat)
        return mouth - rot.reshape(3, 3) @ [0.0, 0.0, bottle.height], out

    for i in range(steps):  # lift
        sim.set_bottle_mocap(bottle_pos + (lift - bottle_pos) * _smoothstep((i + 1) / steps), bottle_quat)
        sim.step(1)
    above, _ = pose_at(0.0, 0.0)
    for i in range(steps):  # carry over the bowl
        sim.set_bottle_mocap(lift + (above - lift) * _smoothstep((i + 1) / steps), bottle_quat)
        sim.step(1)
    for i in range(steps):  # tilt to 130 degrees about the mouth while lowering it
        a = _smoothstep((i + 1) / steps)
        sim.set_bottle_mocap(*pose_at(math.radians(130) * a, a))
        sim.step(1)
    sim.step(1500)
    metrics = sim.liquid_metrics()
    assert metrics.in_bottle_fraction <= 0.2
    assert metrics.poured_fraction >= 0.8
    assert not metrics.bottle_upright and metrics.unstable is None


def test_unknown_names_fail_with_one_clear_error(sim0):
    with pytest.raises(SceneConfigError, match="unknown target container 'teapot'.*bowl"):
        KitchenSim(target="teapot")
    with pytest.raises(SceneConfigError, match="unknown camera 'ceiling'"):
        sim0.render("ceiling")
    with pytest.raises(SceneConfigError, match="no object named 'teapot'"):
        sim0.object("teapot")


def test_unknown_object_in_yaml_and_impossible_placement_fail_clearly(tmp_path):
    import yaml

    from scenes import DEFAULT_TASK_CONFIG

    raw = yaml.safe_load(DEFAULT_TASK_CONFIG.read_text())
    raw["task"]["distractors"] = ["teapot"]
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(SceneConfigError, match="'teapot'.*add its parameter block"):
        TaskConfig.load(path)
    raw = yaml.safe_load(DEFAULT_TASK_CONFIG.read_text())
    raw["workspace"]["x_range"] = [-0.05, 0.05]
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(SceneConfigError, match="could not place .* without overlap"):
        KitchenSim(path).reset(0)
    with pytest.raises(SceneConfigError, match="does not exist"):
        TaskConfig.load(tmp_path / "missing.yaml")
    raw = yaml.safe_load(DEFAULT_TASK_CONFIG.read_text())
    raw["physics"]["solver"] = "Jacobi"
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(SceneConfigError, match="physics.solver is 'Jacobi'; choose one of"):
        TaskConfig.load(path)


def test_solver_options_come_from_the_yaml_and_the_kitchen_is_parsed_once(tmp_path):
    import yaml

    from scenes import DEFAULT_TASK_CONFIG

    sim = KitchenSim(target="cup")
    sim.reset(1)
    cfg = sim.config.physics
    assert sim.model.opt.solver == getattr(mujoco.mjtSolver, f"mjSOL_{cfg.solver.upper()}")
    assert sim.model.opt.iterations == cfg.iterations and sim.model.opt.tolerance == cfg.tolerance
    shared = sim.scene.robot_spec
    n_bodies = len(list(shared.bodies))
    sim.reset(2)
    # every reset starts from the same parsed kitchen and adds its objects to a copy, never to the shared spec
    assert sim.scene.robot_spec is shared and len(list(shared.bodies)) == n_bodies
    assert len(list(sim.scene.spec.bodies)) > n_bodies + sim.config.liquid.particle_count
    raw = yaml.safe_load(DEFAULT_TASK_CONFIG.read_text())
    raw["physics"]["solver"] = "Newton"
    path = tmp_path / "newton.yaml"
    path.write_text(yaml.safe_dump(raw))
    newton = KitchenSim(path, target="cup")
    newton.reset(1)
    assert newton.model.opt.solver == mujoco.mjtSolver.mjSOL_NEWTON and newton.scene.robot_spec is not shared


def test_resting_bodies_sleep_and_the_arm_never_does(tmp_path):
    """With `physics.sleep_tolerance` set, the bottle and its liquid settle asleep while the arm (actuated) stays
    awake; with null nothing sleeps; a bad value is one clear error naming the key and the file."""
    import yaml

    from scenes import DEFAULT_TASK_CONFIG

    sim = KitchenSim(target="cup", distractor_count=0)
    sim.reset(1)
    sim.step(250)
    m, d = sim.model, sim.data
    asleep, awake = int(mujoco.mjtSleepState.mjS_ASLEEP), int(mujoco.mjtSleepState.mjS_AWAKE)
    assert m.opt.sleep_tolerance == sim.config.physics.sleep_tolerance > 0
    assert d.body_awake[m.body(sim.object("bottle").name).id] == asleep
    assert all(d.body_awake[m.body(f"liquid/{i}").id] == asleep for i in range(sim.config.liquid.particle_count))
    assert d.body_awake[m.body("panda0_link7").id] == awake
    raw = yaml.safe_load(DEFAULT_TASK_CONFIG.read_text())
    raw["physics"]["sleep_tolerance"] = None
    path = tmp_path / "awake.yaml"
    path.write_text(yaml.safe_dump(raw))
    always = KitchenSim(path, target="cup", distractor_count=0)
    always.reset(1)
    always.step(250)
    assert always.data.ntree_awake == always.model.ntree
    raw["physics"]["sleep_tolerance"] = -1
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(SceneConfigError, match=r"awake\.yaml: physics\.sleep_tolerance is -1\.0; write a positive number, or null"):
        KitchenSim(path)


def _frame_of(sim, name: str, points: np.ndarray) -> np.ndarray:
    """World points (N, 3) in the frame of the body `name`."""
    body = sim.model.body(name).id
    return (points - sim.data.xpos[body]) @ sim.data.xmat[body].reshape(3, 3)


def _bottle_frame(sim, points: np.ndarray) -> np.ndarray:
    """World points (N, 3) in the bottle body's frame."""
    return _frame_of(sim, sim.object("bottle").name, points)


def _particle_geoms(sim) -> np.ndarray:
    m = sim.model
    return np.array([g for i in range(sim.config.liquid.particle_count)
                     for b in [m.body(f"liquid/{i}").id]
                     for g in range(m.body_geomadr[b], m.body_geomadr[b] + m.body_geomnum[b])])


class RidingBottle(NamedTuple):
    sim: KitchenSim
    geoms: np.ndarray  # the particles' geoms
    contype: np.ndarray  # their contype before the ride
    bottle: int  # body id
    start_pos: np.ndarray
    start_quat: np.ndarray


def _riding_bottle() -> RidingBottle:
    """Seed 1's cup scene, the bottle welded to the mocap body where it stands, and its liquid riding."""
    sim = KitchenSim(target="cup", distractor_count=0)
    sim.reset(1)
    m, d = sim.model, sim.data
    geoms = _particle_geoms(sim)
    bottle = m.body(sim.object("bottle").name).id
    ride = RidingBottle(sim, geoms, m.geom_contype[geoms].copy(), bottle, d.xpos[bottle].copy(),
                        d.xquat[bottle].copy())
    sim.hold_bottle_kinematically(True)
    sim.ride_liquid()
    return ride


def _tipped_about_x(quat: np.ndarray, angle: float) -> np.ndarray:
    """The orientation `quat` (wxyz) turned by `angle` (rad) about the world x axis."""
    tip, out = np.empty(4), np.empty(4)
    mujoco.mju_axisAngle2Quat(tip, np.array([1.0, 0.0, 0.0]), angle)
    mujoco.mju_mulQuat(out, tip, quat)
    return out


def test_riding_liquid_keeps_its_place_in_a_moving_bottle_and_flows_again_when_released():
    """While the liquid rides, the bottle is carried up 8 cm and tipped 15 degrees: every particle keeps its
    place in the bottle's frame (to a micrometre), none is in a contact, and the bottle carries their weight;
    released, the particles collide again and stay in the bottle, nothing blows up."""
    sim, geoms, contype, bottle, start_pos, start_quat = _riding_bottle()
    m, d = sim.model, sim.data
    assert sim.liquid_rides
    local0 = _bottle_frame(sim, sim.particle_positions())
    steps = 400
    for k in range(1, steps + 1):
        s = k / steps
        sim.set_bottle_mocap(start_pos + np.array([0.0, 0.0, 0.08 * s]),
                             _tipped_about_x(start_quat, math.radians(15.0) * s))
        sim.step(1)
    mujoco.mj_kinematics(m, d)
    assert float(np.linalg.norm(d.xpos[bottle] - start_pos)) > 0.07  # the bottle did move
    local = _bottle_frame(sim, sim.particle_positions())
    assert float(np.abs(local - local0).max()) < 1e-6
    # the riders sleep (out of the pipeline) while the renderer's geoms stand where the bottle carries them
    trees = np.unique(m.body_treeid[sim._particle_ids])
    assert np.all(d.tree_asleep[trees] >= 0)
    assert d.nv_awake <= m.nv - 6 * len(sim._particle_ids)
    np.testing.assert_allclose(d.geom_xpos[geoms], sim.particle_positions(), atol=1e-9)
    # their speed is the bottle's rigid motion at them: the bottle rises at 0.08 m / 400 steps' time
    rising = 0.08 / (steps * m.opt.timestep)
    assert float(np.median(sim.particle_speeds())) == pytest.approx(rising, rel=0.3)
    in_contact = set(d.contact.geom[:d.ncon].ravel().tolist())
    assert not in_contact & set(geoms.tolist())
    weight = sim.config.liquid.particle_mass * sim.config.liquid.particle_count * 9.81
    assert d.xfrc_applied[bottle, 2] == pytest.approx(-weight, rel=1e-3)
    assert sim.liquid_metrics().in_bottle_fraction == 1.0
    sim.release_liquid()
    assert not sim.liquid_rides
    np.testing.assert_array_equal(m.geom_contype[geoms], contype)
    assert np.all(d.xfrc_applied[bottle] == 0.0)
    sim.step(250)
    assert set(d.contact.geom[:d.ncon].ravel().tolist()) & set(geoms.tolist())  # resting on the bottle again
    assert sim.instability() is None
    assert sim.liquid_metrics().in_bottle_fraction == 1.0


def test_a_ride_ends_by_itself_when_the_bottle_tips_past_upright():
    """Tipping the riding bottle slowly about x, to twice metrics.bottle_upright_max_tilt: the ride holds to the
    limit and ends on the first step beyond it, the particles colliding again from their places in the bottle."""
    sim, geoms, contype, bottle, start_pos, start_quat = _riding_bottle()
    m, d = sim.model, sim.data
    limit = sim.config.metrics.bottle_upright_max_tilt
    tilt_at_end = None
    for k in range(1, 1501):  # the weld pulls the bottle after the mocap body with a lag
        s = min(k / 300, 1.0)
        sim.set_bottle_mocap(start_pos + np.array([0.0, 0.0, 0.1 * s]),  # clear of the counter
                             _tipped_about_x(start_quat, 2.0 * limit * s))
        sim.step(1)
        mujoco.mj_kinematics(m, d)  # xmat of the state after the step
        tilt = sim.liquid_metrics().bottle_tilt
        if not sim.liquid_rides:
            tilt_at_end = tilt
            break
        assert tilt <= limit + 1e-9
    assert tilt_at_end is not None and limit < tilt_at_end < limit + 0.01
    np.testing.assert_array_equal(m.geom_contype[geoms], contype)
    assert np.all(d.xfrc_applied[bottle] == 0.0)
    assert sim.liquid_metrics().in_bottle_fraction == 1.0


def test_liquid_at_rest_rides_with_its_vessel_and_what_still_moves_is_simulated():
    """Ten particles dropped into the cup slide about its floor (up to ~0.06 m/s after a second, frictionless);
    one more is thrown up from its floor fast enough to leave it. `rest_liquid` carries the ten with the cup and
    the bottle's twenty-nine with the upright bottle (asleep, out of the contacts, the liquid fractions as
    before) and leaves the thrown one simulated; the cup shifted 5 cm takes its ten along in its frame;
    released, they collide again and stay in the cup."""
    sim = KitchenSim(target="cup", distractor_count=0)
    sim.reset(1)
    m, d = sim.model, sim.data
    cup = next(o for o in sim.objects if o.role == "target")
    geoms = _particle_geoms(sim).reshape(len(sim._particle_ids), -1)
    qpos = m.jnt_qposadr[m.body_jntadr[sim._particle_ids]]
    qvel = m.jnt_dofadr[m.body_jntadr[sim._particle_ids]]
    centre = d.xpos[m.body(cup.name).id].copy()
    rim = centre[2] + cup.geometry.inner.rim_z
    for k in range(10):  # a loose column above the cup's middle
        d.qpos[qpos[k]:qpos[k] + 3] = centre + [0.004 * (k % 2), 0.004 * (k // 2 % 2), rim - centre[2] + 0.015 * (k + 1)]
        d.qvel[qvel[k]:qvel[k] + 6] = 0.0
    sim.step(500)
    assert sim.particle_speeds()[:10].max() > 0.04  # not at rest, yet trapped
    settled = sim.liquid_metrics()
    assert settled.poured_fraction == pytest.approx(10 / 40) and settled.in_bottle_fraction == pytest.approx(30 / 40)
    thrown = 10
    d.qpos[qpos[thrown]:qpos[thrown] + 3] = centre + [0.0, 0.0, cup.geometry.floor_height + 0.02]
    d.qvel[qvel[thrown]:qvel[thrown] + 6] = [0.0, 0.0, 1.5, 0.0, 0.0, 0.0]  # rises 11 cm: out over the rim
    mujoco.mj_forward(m, d)
    before = sim.liquid_metrics()
    sim.rest_liquid()
    riding = np.all(m.geom_contype[geoms] == 0, axis=1)
    assert riding[:10].all() and not riding[thrown] and riding[11:].all()
    sim.step(20)
    trees = m.body_treeid[sim._particle_ids[riding]]
    assert np.all(d.tree_asleep[trees] >= 0)
    after = sim.liquid_metrics()
    assert (after.poured_fraction, after.in_bottle_fraction) == (before.poured_fraction, before.in_bottle_fraction)
    in_cup = _frame_of(sim, cup.name, sim.particle_positions()[:10])
    assert sim.shift_object(cup.name, 0.05, np.random.default_rng(0)) is not None
    sim.step(5)
    np.testing.assert_allclose(_frame_of(sim, cup.name, sim.particle_positions()[:10]), in_cup, atol=1e-6)
    sim.release_liquid()
    assert not sim.liquid_rides and np.all(m.geom_contype[geoms] != 0)
    sim.step(300)
    assert sim.instability() is None
    final = sim.liquid_metrics()
    assert final.poured_fraction >= 10 / 40 and final.in_bottle_fraction == pytest.approx(29 / 40)


def test_a_ride_under_way_carries_on_into_the_tilt_to_its_new_limit():
    """The pour's tilt begins with the liquid riding (`ride_liquid(max_tilt=liquid.ride_into_tilt)`): tipped
    slowly, the ride started with the upright limit carries on past it to the new one and ends on the first step
    beyond, the particles where the bottle carried them."""
    sim, geoms, contype, bottle, start_pos, start_quat = _riding_bottle()
    m, d = sim.model, sim.data
    upright, into_tilt = sim.config.metrics.bottle_upright_max_tilt, sim.config.liquid.ride_into_tilt
    assert into_tilt > upright + 0.2
    local0 = _bottle_frame(sim, sim.particle_positions())
    tilt_at_end, extended = None, False
    for k in range(1, 3001):
        s = min(k / 1500, 1.0)
        sim.set_bottle_mocap(start_pos + np.array([0.0, 0.0, 0.1 * s]),
                             _tipped_about_x(start_quat, 1.5 * into_tilt * s))
        sim.step(1)
        mujoco.mj_kinematics(m, d)
        tilt = sim.liquid_metrics().bottle_tilt
        if not extended and tilt > 0.5 * upright:
            sim.ride_liquid(max_tilt=into_tilt)  # as the tilt phase begins
            extended = True
        if not sim.liquid_rides:
            tilt_at_end = tilt
            break
        assert tilt <= into_tilt + 1e-9
        np.testing.assert_allclose(_bottle_frame(sim, sim.particle_positions()), local0, atol=1e-6)
    assert extended and tilt_at_end is not None and into_tilt < tilt_at_end < into_tilt + 0.01
    np.testing.assert_array_equal(m.geom_contype[geoms], contype)
    assert sim.liquid_metrics().in_bottle_fraction == 1.0


@pytest.mark.parametrize("value", [2.0, -0.1, True, "46 deg"])
def test_a_ride_into_the_tilt_must_be_an_angle_below_a_right_angle(tmp_path, value):
    import yaml

    from scenes import DEFAULT_TASK_CONFIG

    raw = yaml.safe_load(DEFAULT_TASK_CONFIG.read_text())
    raw["liquid"]["ride_into_tilt"] = value
    path = tmp_path / "tilt.yaml"
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(SceneConfigError, match=r"tilt\.yaml: liquid\.ride_into_tilt is .*; write a number( in \[0, 1\.5708\))?"):
        TaskConfig.load(path)


@pytest.mark.parametrize("value", [0.0, -0.004, 0.003, 0.04, True, "4 ms"])
def test_the_quiet_timestep_must_divide_the_control_period(tmp_path, value):
    import yaml

    from scenes import DEFAULT_TASK_CONFIG

    raw = yaml.safe_load(DEFAULT_TASK_CONFIG.read_text())
    raw["physics"]["quiet_timestep"] = value
    path = tmp_path / "quiet.yaml"
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(SceneConfigError, match=r"quiet\.yaml: physics\.quiet_timestep is .*; (write a (positive )?number, "
                                               r"or null|choose a divisor of it)"):
        TaskConfig.load(path)
    raw["physics"]["quiet_timestep"] = None
    path.write_text(yaml.safe_dump(raw))
    assert TaskConfig.load(path).physics.quiet_timestep is None


def test_the_simulator_steps_at_the_timestep_it_is_set_to_and_a_reset_returns_to_the_models():
    sim = KitchenSim(target="bowl", distractor_count=0)
    sim.reset(3)
    model_dt = sim.timestep
    t0 = sim.time
    sim.set_timestep(2 * model_dt)
    sim.step(10)
    assert sim.time == pytest.approx(t0 + 20 * model_dt) and sim.instability() is None
    sim.set_timestep(None)
    assert sim.timestep == model_dt
    sim.set_timestep(0.004)
    sim.reset(4)
    assert sim.timestep == model_dt
    sim.close()


def test_the_counter_carries_the_riding_liquids_weight():
    """A free bottle standing on the counter with its liquid riding: the counter's contact forces hold up the
    bottle and the liquid together (the weight hangs on the bottle), as they do with the liquid simulated."""
    def counter_load(ride: bool) -> float:
        sim = KitchenSim(target="cup", distractor_count=0)
        sim.reset(1)
        m, d = sim.model, sim.data
        bottle = m.body(sim.object("bottle").name).id
        m.tree_sleep_policy[m.body_treeid[bottle]] = int(mujoco.mjtSleepPolicy.mjSLEEP_NEVER)
        if ride:
            sim.ride_liquid()
        sim.step(200)
        force, total = np.zeros(6), 0.0
        for i in range(d.ncon):
            c = d.contact[i]
            bodies = {int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2])}
            if bottle in bodies and not bodies & set(sim._particle_ids.tolist()):
                mujoco.mj_contactForce(m, d, i, force)
                total += abs(float(c.frame[2])) * force[0]  # the normal force's vertical part
        return total

    g = 9.81
    bottle_weight = KitchenSim(target="cup", distractor_count=0)
    bottle_weight.reset(1)
    mass = float(bottle_weight.model.body_mass[bottle_weight.model.body(bottle_weight.object("bottle").name).id])
    liquid = bottle_weight.config.liquid.particle_mass * bottle_weight.config.liquid.particle_count
    riding, simulated = counter_load(True), counter_load(False)
    assert riding == pytest.approx((mass + liquid) * g, rel=0.02)
    assert riding == pytest.approx(simulated, rel=0.02)


def test_a_reset_keeps_the_renderer_and_draws_what_a_fresh_simulator_draws():
    """The renderer outlives a reset (sim.rendering keeps the kitchen's uploaded textures and meshes and uploads
    the meshes that changed, the new objects'): the next scene's RGB, depth and labels, from the scene and the wrist camera, are those of a
    simulator built for that scene alone, pixel for pixel. (Novel seed 4 has 57 meshes, seed 8 54: they fit the
    first scene's context, which is kept.)"""
    from sim.kitchen import WRIST_CAMERA

    reused = KitchenSim(family_set="novel")
    reused.reset(4)
    reused.render(labels=False)
    renderers = dict(reused._renderers)
    reused.reset(8)
    fresh = KitchenSim(family_set="novel")
    fresh.reset(8)
    assert reused._renderers == renderers
    for camera in (None, WRIST_CAMERA):
        a, b = reused.render(camera), fresh.render(camera)
        np.testing.assert_array_equal(a.rgb, b.rgb)
        np.testing.assert_array_equal(a.depth, b.depth)
        np.testing.assert_array_equal(a.labels.instance_map, b.labels.instance_map)
        np.testing.assert_array_equal(a.labels.affordance_map, b.labels.affordance_map)
    assert [r.contexts_made for r in reused._renderers.values()] == [1]
    fresh.close()
    reused.close()


def test_a_non_positive_particle_pitch_is_refused_not_a_hang():
    """_particle_offsets steps up the bottle by the particles' pitch: a negative radius must not loop for ever."""
    from dataclasses import replace

    cfg = TaskConfig.load()
    for radius, gap in ((-0.005, 0.0006), (0.0, 0.0), (0.005, -0.0106)):
        bad = replace(cfg, liquid=replace(cfg.liquid, particle_radius=radius, spawn_gap=gap))
        with pytest.raises(SceneConfigError, match=r"liquid\.particle_radius"):
            KitchenSim(bad, target="bowl", distractor_count=0).reset(0)


def _layout_gaps(cfg: TaskConfig, seeds: range) -> list[float]:
    """Over seeded layouts of a bottle, a bowl, a 26 cm tool and two distractors (footprints as circles), the gap
    (m) between the tool's footprint and the bottle's."""
    from sim.kitchen import _footprint_world, sample_layout
    from sim.objects import Footprint, ObjectGeometry

    tool = ObjectGeometry("hammer", OBJECT_ID["hammer"], Footprint([(x, 0.0, 0.02) for x in (-0.11, 0.0, 0.11)]),
                          0.04)
    geometries = [ObjectGeometry("bottle", OBJECT_ID["bottle"], Footprint([(0.0, 0.0, 0.04)]), 0.2),
                  ObjectGeometry("bowl", OBJECT_ID["bowl"], Footprint([(0.0, 0.0, 0.09)]), 0.07), tool, tool, tool]
    roles = ["source", "target", "tool", "distractor", "distractor"]
    gaps = []
    for seed in seeds:
        bottle, _, placed, *_ = sample_layout(cfg, np.random.default_rng(seed), geometries, roles)
        gaps.append(min(math.hypot(x - bx, y - by) - r - br
                        for x, y, r in _footprint_world(tool, placed)
                        for bx, by, br in _footprint_world(geometries[0], bottle)))
    return gaps


def test_the_put_away_tool_lies_where_the_hand_can_come_down_beside_the_bottle():
    cfg = TaskConfig.load()
    gaps = _layout_gaps(cfg, range(60))
    assert min(gaps) >= cfg.workspace.tool_bottle_clearance == pytest.approx(0.11)
    # without the rule the same draws put the tool nearer than that (the test can fail)
    loose = replace(cfg, workspace=replace(cfg.workspace, tool_bottle_clearance=cfg.workspace.min_clearance))
    assert min(_layout_gaps(loose, range(60))) < 0.11
