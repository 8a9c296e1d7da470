"""perception.geometry: back-projection, robust fits, and task targets from oracle masks vs true object poses."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import pytest

from perception.geometry import (
    AFF_CONTAIN,
    AFF_GRASP,
    AFF_WRAP_GRASP,
    GeometryError,
    NoGraspTarget,
    NoPourTarget,
    DepthChangeParams,
    PerceivedObject,
    backproject,
    best_container,
    compute_task_targets,
    estimate_bottle,
    fit_circle_xy,
    obstacle_from_points,
    region_change,
    reject_outliers,
    remeasure_bottle,
)
from pour.episode import load_geometry_params
from pour.oracle import oracle_objects
from scenes.iit_aff import OBJECT_ID
from sim import KitchenSim, TaskConfig

# Tolerances (m) of targets from a single oracle view against the simulator's ground truth, each a little above
# the largest error measured on the four scenes of `scenes` and on seeds 10-12 of every container kind (mm):
# bottle axis 0.06, mouth 0.01, base -1.2 on all twelve (the counter measured around the bottle, which lies that
# far below the resting bottle body's origin; the lowest body pixels alone sat 1.3-5.2 above), body
# radius 0.26, grasp width 0.52; opening centre 1.5-2.6, rim 0.5, opening radius -0.7..-1.0 for cups and pans
# and -2.5..-2.8 for bowls (the top band of a sloped wall reaches inside the rim).
GEOMETRY = load_geometry_params(TaskConfig.load())
AXIS_TOL = 0.001
MOUTH_TOL = 0.001
BASE_TOL = 0.002
BOTTLE_RADIUS_TOL = 0.001
GRASP_WIDTH_TOL = 0.0015
CONTAINER_CENTRE_TOL = 0.0035
RIM_TOL = 0.0015
RADIUS_TOL = {"bowl": 0.0035, "cup": 0.002, "pan": 0.002}
# (family set, seed, target): every family set, each container kind at least once per set. The fast loop checks
# three (every container kind once, the train and the novel families; the scene tests below use the first two),
# the slow run the other nine.
SCENES = tuple((family_set, seed, target) for family_set in ("train", "novel", "primitives")
               for seed, target in ((0, "bowl"), (1, "cup"), (2, "pan"), (3, "cup")))
FAST_SCENES = (SCENES[0], SCENES[1], SCENES[6])  # train bowl, train cup, novel pan


@dataclass
class _K:
    fx: float = 500.0
    fy: float = 500.0
    cx: float = 31.5
    cy: float = 23.5


def test_backproject_recovers_points_seen_by_a_synthetic_camera():
    rng = np.random.default_rng(0)
    k = _K()
    # Camera at (0.2, -0.1, 1.0) looking straight down (-z_cam = -z_world): camera x = world x, y = world y.
    T = np.eye(4)
    T[:3, 3] = [0.2, -0.1, 1.0]
    h, w = 48, 64
    depth = rng.uniform(0.5, 0.9, (h, w)).astype(np.float32)
    depth[0, 0] = np.nan
    depth[0, 1] = 0.0
    mask = np.ones((h, w), dtype=bool)
    pts = backproject(mask, depth, k, T)
    assert len(pts) == h * w - 2  # invalid depths dropped
    v, u = 10, 20
    d = float(depth[v, u])
    expected = np.array([0.2 + (u - k.cx) / k.fx * d, -0.1 - (v - k.cy) / k.fy * d, 1.0 - d])
    assert np.min(np.linalg.norm(pts - expected, axis=1)) < 1e-6


def test_circle_fit_on_a_half_arc_with_noise_and_outliers():
    rng = np.random.default_rng(1)
    ang = rng.uniform(-0.2, np.pi + 0.2, 400)
    centre, r = np.array([0.11, 0.52]), 0.031
    pts = np.column_stack([centre + r * np.column_stack([np.cos(ang), np.sin(ang)]), np.zeros(400)])
    pts[:, :2] += rng.normal(0, 0.0005, (400, 2))
    pts[:10, :2] += 0.05  # outliers
    c, rad = fit_circle_xy(pts)
    assert np.linalg.norm(c - centre) < 1e-3
    assert abs(rad - r) < 1e-3


def test_circle_fit_ignores_a_cluster_of_foreign_points_on_one_side():
    """A learned bottle mask that spills onto a tool beside it adds a streak of points 3-15 cm off the axis on
    one side (learned episode seed 15: 121 of 2202 points, which dragged the fit 2.8 cm away; here the least-
    squares start with trimming lands half a metre off)."""
    rng = np.random.default_rng(2)
    ang = rng.uniform(-0.2, np.pi + 0.2, 400)
    centre, r = np.array([-0.21, 0.47]), 0.031
    arc = centre + r * np.column_stack([np.cos(ang), np.sin(ang)]) + rng.normal(0, 0.0005, (400, 2))
    t = rng.uniform(0.03, 0.15, 30)  # along a tool's handle, which runs away from the bottle
    foreign = centre + np.column_stack([t, 0.3 * t + 0.01]) + rng.normal(0, 0.003, (30, 2))
    pts = np.column_stack([np.vstack([arc, foreign]), np.zeros(430)])
    c, rad = fit_circle_xy(pts)
    assert np.linalg.norm(c - centre) < 1e-3
    assert abs(rad - r) < 1e-3
    with pytest.raises(GeometryError, match="collinear"):
        fit_circle_xy(np.column_stack([np.linspace(0, 1, 20), np.zeros(20), np.zeros(20)]))


def test_reject_outliers_drops_far_points_and_keeps_the_cloud():
    rng = np.random.default_rng(2)
    pts = rng.normal(0, 0.01, (500, 3))
    pts[:5] += 1.0
    kept = reject_outliers(pts, GEOMETRY.bottle_outlier_mads)
    assert len(kept) >= 490 and np.abs(kept).max() < 0.2


def scene_targets(family_set: str, seed: int, target: str) -> tuple:
    """(targets from oracle masks, bottle geometry, bottle base, container geometry, container base, frame,
    perceived objects, sim) of one scene."""
    sim = KitchenSim(family_set=family_set)
    sim.reset(seed, target=target)
    frame = sim.render(rgb=False)
    objs = oracle_objects(frame.labels)
    tt = compute_task_targets(objs, frame.depth, frame.intrinsics, frame.world_from_camera, OBJECT_ID[target],
                              sim.config.robot.base_position[:2], GEOMETRY)
    bpos, _ = sim.object_pose("bottle")
    cpos, _ = sim.object_pose(target)
    return tt, sim.object("bottle").geometry, bpos, sim.object(target).geometry, cpos, frame, objs, sim


def _tool(objs: list[PerceivedObject]) -> PerceivedObject:
    """The perceived tool of a cup scene (neither the bottle nor the cup)."""
    return next(o for o in objs if o.class_id not in (OBJECT_ID["bottle"], OBJECT_ID["cup"]))


def _tool_obstacle(tt, tool_class: int):
    return next(ob for ob in tt.obstacles if ob.class_id == tool_class)


@pytest.fixture(scope="module")
def scenes():
    """The fast loop's scenes: every container kind once, train and novel families."""
    return [scene_targets(*scene) for scene in FAST_SCENES]


def check_bottle(scene: tuple) -> None:
    tt, bg, bpos, _, _, _, _, sim = scene
    assert np.linalg.norm(tt.bottle.axis_xy - bpos[:2]) < AXIS_TOL
    assert abs(tt.bottle.top_z - (bpos[2] + bg.height)) < MOUTH_TOL
    assert abs(tt.bottle.bottom_z - bpos[2]) < BASE_TOL
    assert abs(tt.bottle.radius - bg.outer_radius) < BOTTLE_RADIUS_TOL, bg.family
    g = tt.grasp
    # The grasp point lies on the true axis, on the wrap-grasp region (below the neck with the fingers' half
    # height to spare), above the finger clearance.
    assert np.linalg.norm(g.position[:2] - bpos[:2]) < AXIS_TOL
    assert bpos[2] + 0.04 < g.position[2] < bpos[2] + bg.wrap_grasp_top - 0.015, bg.family
    # Horizontal approach from the robot base towards the bottle; closing axis horizontal and across it.
    to_bottle = bpos[:2] - np.asarray(sim.config.robot.base_position[:2])
    assert abs(g.approach[2]) < 1e-9 and abs(np.linalg.norm(g.approach) - 1) < 1e-9
    assert np.dot(g.approach[:2], to_bottle / np.linalg.norm(to_bottle)) > 0.999
    assert abs(np.dot(g.closing, g.approach)) < 1e-9 and abs(g.closing[2]) < 1e-9
    true_width = 2 * bg.outer_radius_at(g.position[2] - bpos[2])
    assert abs(g.width - true_width) < GRASP_WIDTH_TOL, bg.family


def check_container(scene: tuple) -> None:
    tt, _, _, cg, cpos, _, _, _ = scene
    assert np.linalg.norm(tt.pour.centre[:2] - cpos[:2]) < CONTAINER_CENTRE_TOL
    assert abs(tt.pour.rim_z - (cpos[2] + cg.rim_height)) < RIM_TOL
    assert abs(tt.pour.radius - cg.inner_rim_radius) < RADIUS_TOL[cg.kind], cg.kind
    assert tt.pour.mouth_point[2] > tt.pour.rim_z
    assert np.allclose(tt.pour.mouth_point[:2], tt.pour.centre[:2])


def test_bottle_axis_mouth_and_grasp_match_ground_truth(scenes):
    for scene in scenes:
        check_bottle(scene)


def test_container_opening_matches_ground_truth(scenes):
    for scene in scenes:
        check_container(scene)


def _inside_footprint(xy: np.ndarray, ob, margin: float) -> np.ndarray:
    """Whether each world point (N, 2) lies within an obstacle's footprint grown by `margin` (m)."""
    d = np.asarray(xy, dtype=float) - np.asarray(ob.centre_xy)
    if ob.half_extents_xy is None:
        return np.linalg.norm(d, axis=1) <= ob.radius + margin
    c, s = np.cos(ob.yaw), np.sin(ob.yaw)
    local = d @ np.array([[c, -s], [s, c]])  # the box's axes as columns
    return np.all(np.abs(local) <= np.asarray(ob.half_extents_xy) + margin, axis=1)


def test_a_container_handle_gets_an_obstacle_of_its_own_whatever_its_label(scenes):
    """A mug's handle and a pan's reach beyond the wall's cylinder (learned seed 9048: the wrist knocked a mug by
    its handle). Each handle geom lies inside a second obstacle of the target, the same when the network calls the
    handle w-grasp (as it did on 9048); a bowl has none, and its one obstacle is the wall's."""
    for scene, kind in zip(scenes, ("bowl", "cup", "pan")):
        tt, _, _, cg, _, frame, objs, sim = scene
        parts = [ob for ob in tt.obstacles if ob.of_target]
        assert parts[0] is tt.obstacles[0] and parts[0].half_extents_xy is None
        assert np.allclose(parts[0].centre_xy, tt.pour.centre[:2])
        m, d = sim.model, sim.data
        handle = [g for g in range(m.ngeom) if m.geom(g).name.startswith(f"{kind}/handle/")]
        if not handle:
            assert len(parts) == 1, cg.family
            continue
        assert len(parts) == 2, cg.family
        # the handle's geoms beyond the wall (those where it joins the wall lie within the wall's cylinder plus
        # the margin that is left to the IK's own): the second obstacle covers them, the first does not
        assert (m.geom_type[handle] == mujoco.mjtGeom.mjGEOM_CAPSULE).all()
        along = np.linspace(-1.0, 1.0, 9)[:, None, None] * m.geom_size[handle, 1][None, :, None]
        xy = (d.geom_xpos[handle] + along * d.geom_xmat[handle][:, [2, 5, 8]]).reshape(-1, 3)[:, :2]  # on the axes
        out = ~_inside_footprint(xy, parts[0], margin=GEOMETRY.container_axis_margin)
        assert out.sum() >= 5, cg.family
        assert _inside_footprint(xy[out], parts[1], margin=0.003).all(), cg.family
        relabelled = [PerceivedObject(o.class_id, o.mask, np.where(o.affordance == AFF_GRASP, AFF_WRAP_GRASP,
                                                                   o.affordance), o.score)
                      if o.class_id == OBJECT_ID[kind] else o for o in objs]
        again = compute_task_targets(relabelled, frame.depth, frame.intrinsics, frame.world_from_camera,
                                     OBJECT_ID[kind], sim.config.robot.base_position[:2], GEOMETRY)
        assert np.allclose(again.obstacles[1].centre_xy, parts[1].centre_xy, atol=0.003), cg.family
        assert np.allclose(again.obstacles[1].half_extents_xy, parts[1].half_extents_xy, atol=0.003), cg.family


def test_a_container_mask_that_takes_the_bottle_keeps_its_opening(scenes):
    """Learned seed 9318: the pan's mask, pasted into a box over the bottle, took the bottle's pixels, and the pan's
    opening was fitted to the bottle's mouth (the highest contain points), 20 cm from the pan. Here the container's
    mask takes the whole bottle, labelled contain: the bottle's pixels and the points about its axis are not the
    container's, and the opening stays where ground truth has it."""
    for scene in scenes:
        tt, _, _, cg, _, frame, objs, sim = scene
        bottle = next(o for o in objs if o.class_id == OBJECT_ID["bottle"])
        container = next(o for o in objs if o.class_id == cg.class_id)
        greedy = PerceivedObject(container.class_id, container.mask | bottle.mask,
                                 np.where(bottle.mask, AFF_CONTAIN, container.affordance), container.score)
        taken = [greedy if o is container else o for o in objs]
        again = compute_task_targets(taken, frame.depth, frame.intrinsics, frame.world_from_camera, cg.class_id,
                                     sim.config.robot.base_position[:2], GEOMETRY)
        check_container((again, *scene[1:]))
        assert np.allclose(again.pour.centre, tt.pour.centre, atol=1e-9), cg.family


@pytest.mark.slow
@pytest.mark.parametrize("family_set, seed, target", [s for s in SCENES if s not in FAST_SCENES])
def test_the_other_scenes_match_ground_truth_too(family_set, seed, target):
    scene = scene_targets(family_set, seed, target)
    check_bottle(scene)
    check_container(scene)


def test_a_bottle_mask_short_of_the_base_still_stands_on_the_counter(scenes):
    """A learned wrap-grasp mask often stops short of the bottle's base (learned seed 7071: its lowest points 1.5 cm
    high, and the grasp chosen from that base slipped in the tilt). The base comes from the counter around the
    bottle, so the base and the grasp stay where the full mask puts them."""
    tt, _, bpos, _, _, frame, objs, sim = scenes[0]
    bottle = next(o for o in objs if o.class_id == OBJECT_ID["bottle"])
    rows = np.nonzero(bottle.mask)[0]
    cut = bottle.mask & (np.arange(bottle.mask.shape[0])[:, None] > rows.max() - 12)  # the image's lowest 12 rows
    short = PerceivedObject(bottle.class_id, bottle.mask & ~cut, np.where(cut, 0, bottle.affordance))
    objs_short = [short if o is bottle else o for o in objs]
    tt_short = compute_task_targets(objs_short, frame.depth, frame.intrinsics, frame.world_from_camera,
                                    OBJECT_ID["bowl"], sim.config.robot.base_position[:2], GEOMETRY)
    # the points alone would put the base well above the counter ...
    grasp_pts = backproject(short.region(AFF_WRAP_GRASP), frame.depth, frame.intrinsics, frame.world_from_camera)
    assert estimate_bottle(grasp_pts, None, GEOMETRY).bottom_z > bpos[2] + 0.01
    # ... the counter keeps it, and the grasp, where they were
    assert abs(tt_short.bottle.bottom_z - bpos[2]) < BASE_TOL
    assert np.allclose(tt_short.grasp.position, tt.grasp.position, atol=0.002)


def test_stray_points_below_the_base_leave_the_body_radius_measured():
    """Learned primitives seeds 8809, 8819, 8823, 8851, 8880: the wrap-grasp mask stops a few mm above the counter
    and takes a few pixels below it. With the base put on the counter the lowest profile slice held none of the
    body's points, the strays below the base were counted in it, and its radius (so the body's) was NaN: every
    plan that carried the bottle in the IK's hand then failed. The radius is the body's, and every slice is finite."""
    rng = np.random.default_rng(3)
    radius, surface_z = 0.03, 1.0
    angle = rng.uniform(-np.pi / 2, np.pi / 2, 3000)  # the half facing a camera on -y
    z = rng.uniform(surface_z + 0.006, surface_z + 0.20, 3000)  # the mask stops 6 mm above the counter
    body = np.stack([radius * np.sin(angle), -radius * np.cos(angle), z], axis=1)
    strays = np.stack([np.zeros(30), np.full(30, -radius), np.full(30, surface_z - 0.01)], axis=1)
    bottle = estimate_bottle(np.concatenate([body, strays]), None, GEOMETRY, surface_z=surface_z)
    assert bottle.bottom_z == surface_z
    assert np.all(np.isfinite(bottle.profile_radius)) and len(bottle.profile_radius) > 10
    assert abs(bottle.radius - radius) < BOTTLE_RADIUS_TOL
    assert bottle.profile_z.min() > surface_z + 0.005  # no slice below the body's lowest point


def _half_body(centre_xy, radius_at, z_range, n, rng, facing=(0.0, -1.0)) -> np.ndarray:
    """Points on the half of a vertical body of revolution facing `facing` (xy), radius `radius_at(z)`."""
    z = rng.uniform(*z_range, n)
    base = np.arctan2(facing[1], facing[0])
    angle = base + rng.uniform(-np.pi / 2, np.pi / 2, n)
    r = radius_at(z)
    return np.stack([centre_xy[0] + r * np.cos(angle), centre_xy[1] + r * np.sin(angle), z], axis=1)


def test_a_second_view_finds_a_bottle_that_slid_and_refuses_what_is_not_it():
    """`remeasure_bottle`: a tapered bottle (3.2 cm radius at its foot, 2.6 at 15 cm) known at (0, 0) that slid
    3 cm, seen from another side, among counter points and a neighbour's wall: its axis is found to 1 mm with
    its shape kept; too few points, or points of another shape, are refused."""
    from perception.geometry import BottleEstimate, GeometryError

    rng = np.random.default_rng(5)
    z_prof = np.linspace(1.005, 1.15, 30)
    r_prof = 0.032 - 0.006 * (z_prof - 1.0) / 0.15
    known = BottleEstimate(np.zeros(2), 1.0, 1.2, 0.032, 1.16, z_prof, r_prof, None)
    moved = np.array([0.021, -0.0215])  # 3.0 cm
    body = _half_body(moved, lambda z: np.interp(z, z_prof, r_prof), (1.0, 1.16), 4000, rng, facing=(-1.0, -0.3))
    counter = np.column_stack([rng.uniform(-0.2, 0.2, (3000, 2)), np.full(3000, 1.0)])
    wall = np.column_stack([np.full(300, 0.075), rng.uniform(-0.05, 0.05, 300), rng.uniform(1.02, 1.1, 300)])
    seen = remeasure_bottle(np.concatenate([body, counter, wall]), known, GEOMETRY)
    assert np.linalg.norm(seen.axis_xy - moved) < 0.001
    assert (seen.bottom_z, seen.shoulder_z, seen.radius) == (known.bottom_z, known.shoulder_z, known.radius)
    assert seen.profile_radius is known.profile_radius
    with pytest.raises(GeometryError, match="points about the bottle"):
        remeasure_bottle(body[:10], known, GEOMETRY)
    box = np.column_stack([rng.uniform(-0.03, 0.03, 2000), np.full(2000, -0.02), rng.uniform(1.02, 1.1, 2000)])
    with pytest.raises(GeometryError, match="something else"):
        remeasure_bottle(box, known, GEOMETRY)


def test_missing_bottle_or_target_mask_raises_geometry_error(scenes):
    tt, _, _, _, _, frame, objs, sim = scenes[0]
    no_bottle = [o for o in objs if o.class_id != OBJECT_ID["bottle"]]
    with pytest.raises(NoGraspTarget, match="bottle"):
        compute_task_targets(no_bottle, frame.depth, frame.intrinsics, frame.world_from_camera, OBJECT_ID["bowl"],
                             (0, 0), GEOMETRY)
    with pytest.raises(NoPourTarget, match="container"):
        compute_task_targets(objs, frame.depth, frame.intrinsics, frame.world_from_camera, OBJECT_ID["cup"], (0, 0),
                             GEOMETRY)
    # A bottle mask with no depth behind it (all invalid) is "not seen", not a bogus target.
    empty = [PerceivedObject(o.class_id, o.mask, o.affordance) for o in objs]
    depth = frame.depth.copy()
    depth[empty[0].mask] = np.nan
    with pytest.raises(NoGraspTarget, match="bottle"):
        compute_task_targets(empty, depth, frame.intrinsics, frame.world_from_camera, OBJECT_ID["bowl"], (0, 0),
                             GEOMETRY)


def test_a_neighbour_mask_bleeding_onto_the_bottle_does_not_wall_it_in(scenes):
    """Learned masks are pasted into boxes that overlap: a tool's mask may cover part of the bottle. The tool's
    obstacle must still come from the tool's own pixels, or its cylinder grows to the bottle's height around the
    grasp (learned episode seed 1 was ik_infeasible that way, with a hammer)."""
    tt, _, _, _, _, frame, objs, sim = scenes[1]  # a cup scene with a spatula beside the bottle
    bottle = next(o for o in objs if o.class_id == OBJECT_ID["bottle"])
    tool = _tool(objs)
    bled = PerceivedObject(tool.class_id, tool.mask | bottle.mask, np.where(bottle.mask, 1, tool.affordance))
    objs_bled = [bled if o is tool else o for o in objs]
    tt_bled = compute_task_targets(objs_bled, frame.depth, frame.intrinsics, frame.world_from_camera,
                                   OBJECT_ID["cup"], sim.config.robot.base_position[:2], GEOMETRY)
    clean = [ob for ob in tt.obstacles if ob.class_id == tool.class_id]
    got = [ob for ob in tt_bled.obstacles if ob.class_id == tool.class_id]
    assert len(clean) == len(got) == 1
    assert np.allclose(got[0].centre_xy, clean[0].centre_xy) and got[0].radius == clean[0].radius
    # the tool lies flat: its prism stays as low as the tool (not the bottle's height), below the fingers
    assert got[0].top_z == clean[0].top_z < min(tt_bled.surface_z + 0.03, tt_bled.grasp.position[2] - 0.03)


def test_container_rim_pixels_in_a_neighbours_mask_do_not_raise_its_obstacle(scenes):
    """Learned seed 140 was ik_infeasible: a spatula's mask took 28 pixels of the cup's rim that the cup's own
    mask missed, and the spatula's obstacle grew to the rim's height, across the path to the bottle."""
    tt, _, _, _, _, frame, objs, sim = scenes[1]  # a cup scene with a spatula beside the bottle
    cup = next(o for o in objs if o.class_id == OBJECT_ID["cup"])
    tool = _tool(objs)
    # the cup's top 40 pixels (its rim) move from the cup's mask to the tool's
    rows, cols = np.nonzero(cup.mask)
    pts = backproject(cup.mask, frame.depth, frame.intrinsics, frame.world_from_camera)
    assert len(pts) == len(rows)  # every cup pixel has depth, so points and pixels line up
    rim = np.argsort(pts[:, 2])[-40:]
    moved = np.zeros_like(cup.mask)
    moved[rows[rim], cols[rim]] = True
    cup_missing = PerceivedObject(cup.class_id, cup.mask & ~moved, np.where(moved, 0, cup.affordance))
    tool_bled = PerceivedObject(tool.class_id, tool.mask | moved, np.where(moved, 1, tool.affordance))
    swap = {id(cup): cup_missing, id(tool): tool_bled}
    tt_bled = compute_task_targets([swap.get(id(o), o) for o in objs], frame.depth, frame.intrinsics,
                                   frame.world_from_camera, OBJECT_ID["cup"], sim.config.robot.base_position[:2],
                                   GEOMETRY)
    clean = next(ob for ob in tt.obstacles if ob.class_id == tool.class_id)
    got = next(ob for ob in tt_bled.obstacles if ob.class_id == tool.class_id)
    assert pts[rim, 2].min() > clean.top_z + 0.03  # the moved pixels are far above the tool
    assert got.top_z == pytest.approx(clean.top_z, abs=0.002)
    assert np.allclose(got.centre_xy, clean.centre_xy, atol=0.005)


def test_an_elongated_object_gets_a_box_and_a_round_one_a_cylinder():
    rng = np.random.default_rng(0)
    yaw = np.radians(30)
    rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    # a 30 x 3 cm tool lying on the counter (z 1.60 .. 1.62) around (0.4, -0.1)
    local = rng.uniform([-0.15, -0.015], [0.15, 0.015], size=(3000, 2))
    tool = np.column_stack([local @ rot.T + [0.4, -0.1], rng.uniform(1.60, 1.62, 3000)])
    box = obstacle_from_points(tool, OBJECT_ID["knife"], 1.60, GEOMETRY)
    assert box is not None and box.is_box
    assert np.allclose(box.centre_xy, [0.4, -0.1], atol=0.005)
    assert np.allclose(box.half_extents_xy, [0.15, 0.015], atol=0.005)
    assert np.isclose(np.cos(2 * (box.yaw - yaw)), 1.0, atol=1e-3)  # the axis, either way along it
    assert box.bottom_z == 1.60 and box.top_z == pytest.approx(1.62, abs=0.001)
    assert box.radius == pytest.approx(np.hypot(0.15, 0.015), abs=0.005)  # bounds the footprint
    # a point 6 cm beside the tool's middle: inside its bounding cylinder, outside the box
    beside = np.array([0.4, -0.1]) + rot @ [0.0, 0.06]
    assert np.linalg.norm(beside - box.centre_xy) < box.radius
    # a cup-like disc of 5 cm keeps its cylinder
    angle, r = rng.uniform(0, 2 * np.pi, 3000), 0.05 * np.sqrt(rng.uniform(0, 1, 3000))
    disc = np.column_stack([0.1 + r * np.cos(angle), 0.2 + r * np.sin(angle), rng.uniform(1.6, 1.7, 3000)])
    cyl = obstacle_from_points(disc, OBJECT_ID["cup"], 1.60, GEOMETRY)
    assert cyl is not None and not cyl.is_box and cyl.radius == pytest.approx(0.05, abs=0.003)


def test_a_tool_beside_the_bottle_is_bounded_by_its_own_footprint(scenes):
    """Seed 15 (learned) was ik_infeasible: the hammer beside the bottle got a bounding cylinder of 15-17 cm
    radius that enclosed the bottle, and a grasp 6 mm lower than the oracle's put the fingers into its top."""
    tt, _, _, _, _, frame, objs, sim = scenes[1]  # a cup scene with a spatula beside the bottle
    tool = _tool(objs)
    ob = next(ob for ob in tt.obstacles if ob.class_id == tool.class_id)
    assert ob.is_box
    pts = backproject(tool.mask, frame.depth, frame.intrinsics, frame.world_from_camera)
    # what stands above the counter's margin: a head thinner than it (this scene's 3 mm pie server) lies below
    # any hand pose and is not an obstacle
    pts = pts[pts[:, 2] >= ob.bottom_z + GEOMETRY.obstacle_surface_margin]
    rot = np.array([[np.cos(ob.yaw), -np.sin(ob.yaw)], [np.sin(ob.yaw), np.cos(ob.yaw)]])
    local = (pts[:, :2] - ob.centre_xy) @ rot
    inside = (np.abs(local) <= ob.half_extents_xy + 0.002).all(axis=1)
    assert len(pts) > 300 and inside.mean() > 0.97  # the box holds the tool
    assert 4 * np.prod(ob.half_extents_xy) < 0.5 * np.pi * ob.radius**2  # and is far smaller than a cylinder
    bottle_local = np.abs((tt.bottle.axis_xy - ob.centre_xy) @ rot) - ob.half_extents_xy
    assert bottle_local.max() > tt.bottle.radius  # the bottle stands clear of it



def test_counter_pixels_in_a_tools_mask_do_not_widen_its_obstacle(scenes):
    """A learned mask pasted into its box takes counter pixels around a tool (learned seed 8039: a hammer's box
    9.5 cm wide instead of 4.5, across the bottle's approach: ik_infeasible). Points on the counter are not the
    tool's."""
    tt, _, _, _, _, frame, objs, sim = scenes[1]  # a cup scene with a spatula beside the bottle
    tool = _tool(objs)
    free = ~np.logical_or.reduce([o.mask for o in objs])
    rows, cols = np.nonzero(tool.mask)
    grown = np.zeros_like(tool.mask)
    grown[max(rows.min() - 20, 0):rows.max() + 21, max(cols.min() - 20, 0):cols.max() + 21] = True  # its box, wider
    bled = PerceivedObject(tool.class_id, tool.mask | (grown & free), tool.affordance, tool.score)
    tt_bled = compute_task_targets([bled if o is tool else o for o in objs], frame.depth, frame.intrinsics,
                                   frame.world_from_camera, OBJECT_ID["cup"], sim.config.robot.base_position[:2],
                                   GEOMETRY)
    clean, got = _tool_obstacle(tt, tool.class_id), _tool_obstacle(tt_bled, tool.class_id)
    assert (grown & free).sum() > tool.mask.sum()  # more counter pixels than tool pixels
    assert np.allclose(got.half_extents_xy, clean.half_extents_xy, atol=0.003)
    assert np.allclose(got.centre_xy, clean.centre_xy, atol=0.003)


def test_a_tool_pasted_into_a_less_sure_neighbours_mask_stays_the_surer_ones(scenes):
    """Two overlapping tool boxes paste one tool's pixels into the other's mask too (learned seed 8068: a hammer's
    box doubled in width over the other hammer). Neighbours claim pixels in order of score: a less sure detection
    that also holds the whole tool gets an obstacle from its own pixels only."""
    tt, _, _, _, _, frame, objs, sim = scenes[1]
    tool = _tool(objs)
    rows, cols = np.nonzero(tool.mask)
    pts = backproject(tool.mask, frame.depth, frame.intrinsics, frame.world_from_camera)
    # the part that stands above the counter's margin (a flat head thinner than it is no obstacle)
    standing = pts[:, 2] >= _tool_obstacle(tt, tool.class_id).bottom_z + GEOMETRY.obstacle_surface_margin
    rows, cols, pts = rows[standing], cols[standing], pts[standing]
    far_end = np.zeros_like(tool.mask)
    along = (pts[:, :2] - pts[:, :2].mean(axis=0)) @ np.linalg.eigh(np.cov(pts[:, :2].T))[1][:, 1]
    beyond = along > along.min() + 0.7 * np.ptp(along)  # the far 30% of its length
    far_end[rows[beyond], cols[beyond]] = True
    other = OBJECT_ID["hammer"] if tool.class_id != OBJECT_ID["hammer"] else OBJECT_ID["knife"]
    # a surer detection of the tool's far 30% (another class) and the whole tool's own, less sure, detection
    sure = PerceivedObject(other, far_end, tool.affordance, 0.99)
    unsure = PerceivedObject(tool.class_id, tool.mask, tool.affordance, 0.5)
    split = [o for o in objs if o is not tool] + [unsure, sure]
    tt_split = compute_task_targets(split, frame.depth, frame.intrinsics, frame.world_from_camera,
                                    OBJECT_ID["cup"], sim.config.robot.base_position[:2], GEOMETRY)
    whole, rest = _tool_obstacle(tt, tool.class_id), _tool_obstacle(tt_split, tool.class_id)
    part = _tool_obstacle(tt_split, other)
    assert part.half_extents_xy[0] < 0.4 * whole.half_extents_xy[0]  # the surer one keeps its 30%
    assert rest.half_extents_xy[0] < 0.8 * whole.half_extents_xy[0]  # the less sure one lost it
    # together they still cover the whole tool
    assert rest.half_extents_xy[0] + part.half_extents_xy[0] > 0.95 * whole.half_extents_xy[0]


def test_a_known_sphere_renders_where_backprojection_puts_it():
    """One liquid sphere (5 mm) put in front of the scene camera at four places (on the optical axis, off it by
    a fraction of a pixel, and towards two corners): the silhouette predicted from `backproject`'s pinhole model
    (rays through pixel centres, principal point ((w-1)/2, (h-1)/2), the frame's world_from_camera) matches the
    rendered one. Their centroids agree within 0.15 px (measured: 0.05 px at most); a principal point at
    (w/2, h/2), half a pixel off, moves them 0.5 px apart."""
    import mujoco

    sim = KitchenSim(distractor_count=0)
    sim.reset(0)
    m, d = sim.model, sim.data
    body = m.body(sim.scene.particle_bodies[0]).id
    geom = int(m.body_geomadr[body])
    radius, adr = float(m.geom_size[geom, 0]), int(m.jnt_qposadr[m.body_jntadr[body]])
    k, pose = sim.camera_intrinsics(sim.config.camera.name), sim.camera_pose(sim.config.camera.name)
    for (du, dv), distance in (((0.0, 0.0), 0.12), ((0.3, 0.7), 0.10), ((200.0, 150.0), 0.15),
                               ((-250.0, -180.0), 0.20)):
        # the sphere's centre, `distance` m along the optical axis, seen at pixel (cx + du, cy + dv)
        centre_camera = np.array([du / k.fx * distance, -dv / k.fy * distance, -distance])
        centre = pose[:3, :3] @ centre_camera + pose[:3, 3]
        d.qpos[adr:adr + 7] = [*centre, 1.0, 0.0, 0.0, 0.0]
        mujoco.mj_forward(m, d)
        rendered = sim.render(rgb=False, depth=False).labels.geom_id_map == geom
        # predicted: the pixels near it whose ray (through the pixel centre, unit depth) passes within `radius`
        window = np.zeros_like(rendered)
        u, v = int(round(k.cx + du)), int(round(k.cy + dv))
        window[v - 60:v + 61, u - 60:u + 61] = True
        rays = backproject(window, np.ones(window.shape), k, pose) - pose[:3, 3]
        rays /= np.linalg.norm(rays, axis=1, keepdims=True)
        to_centre = centre - pose[:3, 3]
        miss = np.linalg.norm(to_centre - (rays @ to_centre)[:, None] * rays, axis=1)
        rows_p, cols_p = (idx[miss < radius] for idx in np.nonzero(window))
        rows_r, cols_r = np.nonzero(rendered)
        assert not (rendered & ~window).any()  # the whole silhouette lies in the window
        assert len(rows_p) > 500 and abs(len(rows_r) / len(rows_p) - 1) < 0.03  # the same size: fx, fy
        offset = (cols_r.mean() - cols_p.mean(), rows_r.mean() - rows_p.mean())
        assert np.all(np.abs(offset) < 0.15), (du, dv, offset)


# ------------------------------------------------------------------ has the container moved since a look?
CHANGE = DepthChangeParams(tolerance=0.002, occluder_gap=0.03, min_same=0.5, max_changed=0.01)


def test_region_change_tells_the_same_surface_from_an_occluder_and_a_move():
    before = np.full((20, 30), 1.2, dtype=np.float32)
    mask = np.zeros((20, 30), dtype=bool)
    mask[5:15, 5:25] = True  # 200 pixels
    same = region_change(mask, before, before + 0.001, CHANGE)
    assert (same.pixels, same.same, same.hidden, same.changed) == (200, 1.0, 0.0, 0.0) and same.unchanged(CHANGE)
    after = before.copy()
    after[5:10, 5:25] = 0.9  # an arm 30 cm in front of half of it: hidden, and the other half the same
    occluded = region_change(mask, before, after, CHANGE)
    assert (occluded.same, occluded.hidden, occluded.changed) == (0.5, 0.5, 0.0) and occluded.unchanged(CHANGE)
    after[10:11, 5:25] = 0.9  # the arm before 60% of it: too little seen to tell
    assert not region_change(mask, before, after, CHANGE).unchanged(CHANGE)
    slid = before.copy()
    slid[5:15, 5:7] = 1.25  # the counter 5 cm behind, seen past the edge where the object stood: 2 of 20 columns
    change = region_change(mask, before, slid, CHANGE)
    assert change.changed == pytest.approx(0.1) and not change.unchanged(CHANGE)
    slid[5:15, 5:7] = 1.19  # 1 cm nearer (the object came towards the camera) is not an occluder
    assert region_change(mask, before, slid, CHANGE).changed == pytest.approx(0.1)
    nodepth = np.zeros_like(before)
    assert region_change(mask, before, nodepth, CHANGE).pixels == 0
    assert not region_change(mask, before, nodepth, CHANGE).unchanged(CHANGE)
    noisy = before + np.random.default_rng(0).normal(0.0, 0.003, before.shape).astype(np.float32)
    assert not region_change(mask, before, noisy, CHANGE).unchanged(CHANGE)  # noisy depth: perceive again
    with pytest.raises(ValueError, match="one shape"):
        region_change(mask[:10], before, before, CHANGE)


def _slide(sim: KitchenSim, role: str, dx: float) -> None:
    """Move a resting scene object `dx` m along world x (no physics step), as a disturbance's shift does."""
    m, d = sim.model, sim.data
    joint = m.body_jntadr[m.body(sim.object(role).name).id]
    d.qpos[m.jnt_qposadr[joint]] += dx
    mujoco.mj_forward(m, d)


@pytest.mark.parametrize("seed, target", [(0, "bowl"), (1, "cup"), (2, "pan")])
def test_the_container_depth_check_sees_a_5_mm_slide_and_nothing_when_it_stands(seed, target):
    """What the YAML's `geometry.container_unchanged` promises: the scene camera's depth of the container's mask
    is exactly what it was while nothing moved, and a 5 mm slide changes more of it than the check allows."""
    assert GEOMETRY.container_unchanged == CHANGE  # the values these tests use are the scene's
    sim = KitchenSim()
    sim.reset(seed, target=target)
    first = sim.render(rgb=False)
    mask = best_container(oracle_objects(first.labels), OBJECT_ID[target]).mask
    again = region_change(mask, first.depth, sim.render(rgb=False, labels=False).depth, CHANGE)
    assert again.same == 1.0 and again.unchanged(CHANGE)
    _slide(sim, "target", 0.005)
    slid = region_change(mask, first.depth, sim.render(rgb=False, labels=False).depth, CHANGE)
    assert slid.changed > 3 * CHANGE.max_changed and not slid.unchanged(CHANGE), slid.describe()
