"""perception.geometry.obstacles: the prism that bounds a perceived object, from synthetic points and from a
scene's tool."""

from __future__ import annotations

import numpy as np
import pytest

from perception.geometry import backproject, obstacle_from_points, obstacles_by_part
from scenes.iit_aff import OBJECT_ID
from tests.geometry_scenes import CUP_SCENE, GEOMETRY, obstacle_of

YAW = np.radians(30)
ROT = np.array([[np.cos(YAW), -np.sin(YAW)], [np.sin(YAW), np.cos(YAW)]])


def _tool_points() -> np.ndarray:
    """A 30 x 3 cm tool lying on the counter (z 1.60 .. 1.62) around (0.4, -0.1), its long axis at 30 degrees."""
    rng = np.random.default_rng(0)
    local = rng.uniform([-0.15, -0.015], [0.15, 0.015], size=(3000, 2))
    return np.column_stack([local @ ROT.T + [0.4, -0.1], rng.uniform(1.60, 1.62, 3000)])


def test_an_elongated_object_gets_a_box_along_its_footprint():
    box = obstacle_from_points(_tool_points(), OBJECT_ID["knife"], 1.60, GEOMETRY)
    assert box is not None and box.is_box
    assert np.allclose(box.centre_xy, [0.4, -0.1], atol=0.005)
    assert np.allclose(box.half_extents_xy, [0.15, 0.015], atol=0.005)
    assert np.isclose(np.cos(2 * (box.yaw - YAW)), 1.0, atol=1e-3)  # the axis, either way along it


def test_a_box_obstacle_reaches_from_the_counter_to_the_objects_top():
    box = obstacle_from_points(_tool_points(), OBJECT_ID["knife"], 1.60, GEOMETRY)
    assert box.bottom_z == 1.60 and box.top_z == pytest.approx(1.62, abs=0.001)


def test_a_box_obstacles_radius_bounds_its_footprint_only():
    box = obstacle_from_points(_tool_points(), OBJECT_ID["knife"], 1.60, GEOMETRY)
    assert box.radius == pytest.approx(np.hypot(0.15, 0.015), abs=0.005)
    # a point 6 cm beside the tool's middle: inside its bounding cylinder, outside the box
    beside = np.array([0.4, -0.1]) + ROT @ [0.0, 0.06]
    assert np.linalg.norm(beside - box.centre_xy) < box.radius
    assert abs((ROT.T @ (beside - box.centre_xy))[1]) > box.half_extents_xy[1]


def test_a_round_object_keeps_its_cylinder():
    rng = np.random.default_rng(0)
    angle, r = rng.uniform(0, 2 * np.pi, 3000), 0.05 * np.sqrt(rng.uniform(0, 1, 3000))
    disc = np.column_stack([0.1 + r * np.cos(angle), 0.2 + r * np.sin(angle), rng.uniform(1.6, 1.7, 3000)])
    cyl = obstacle_from_points(disc, OBJECT_ID["cup"], 1.60, GEOMETRY)
    assert cyl is not None and not cyl.is_box and cyl.radius == pytest.approx(0.05, abs=0.003)


def _mallet_parts() -> tuple[np.ndarray, np.ndarray]:
    """A mallet lying along x on the counter (z 1.60): a 20 x 2 cm handle 2 cm high (x 0 .. 0.20) and an
    8 x 8 cm head 4.5 cm high (x 0.20 .. 0.28), as points of its `grasp` and `pound` parts."""
    rng = np.random.default_rng(1)
    handle = np.column_stack([rng.uniform(0.0, 0.20, 2000), rng.uniform(-0.01, 0.01, 2000),
                              rng.uniform(1.61, 1.62, 2000)])
    head = np.column_stack([rng.uniform(0.20, 0.28, 2000), rng.uniform(-0.04, 0.04, 2000),
                            rng.uniform(1.61, 1.645, 2000)])
    return handle, head


def _inside(ob, xy: np.ndarray, z: float) -> bool:
    if not ob.bottom_z <= z <= ob.top_z:
        return False
    if not ob.is_box:
        return bool(np.linalg.norm(np.asarray(xy) - ob.centre_xy) <= ob.radius)
    rot = np.array([[np.cos(ob.yaw), -np.sin(ob.yaw)], [np.sin(ob.yaw), np.cos(ob.yaw)]])
    local = np.abs(rot.T @ (np.asarray(xy) - ob.centre_xy))
    return bool((local <= ob.half_extents_xy).all())


def test_an_elongated_object_gets_a_prism_per_part_each_as_high_as_that_part():
    handle, head = _mallet_parts()
    whole = obstacle_from_points(np.concatenate([handle, head]), OBJECT_ID["hammer"], 1.60, GEOMETRY)
    boxes = obstacles_by_part([handle, head], OBJECT_ID["hammer"], 1.60, GEOMETRY)
    assert whole.is_box and len(boxes) == 2
    low, high = sorted(boxes, key=lambda b: b.top_z)  # the head, square, may be the tighter cylinder
    assert low.is_box
    assert low.top_z == pytest.approx(1.62, abs=0.001) and high.top_z == pytest.approx(1.645, abs=0.001)
    assert low.half_extents_xy[1] == pytest.approx(0.01, abs=0.002)  # the handle's own width
    assert np.allclose(high.centre_xy, [0.24, 0.0], atol=0.005)
    # 3 cm beside the handle's middle and 3.5 cm up: inside the one box of the whole tool, clear of its parts'
    beside = np.array([0.10, 0.03])
    assert _inside(whole, beside, 1.635)
    assert not any(_inside(b, beside, 1.635) for b in boxes)
    # and the tool's footprint is still inside its parts' boxes, to the percentiles' trim
    pts = np.concatenate([handle, head])[::10]
    held = [any(_inside(b, p[:2], b.top_z) for b in boxes) for p in pts]
    assert np.mean(held) > 0.97


def test_a_round_object_or_a_tool_with_one_part_keeps_one_prism():
    handle, head = _mallet_parts()
    rng = np.random.default_rng(0)
    angle, r = rng.uniform(0, 2 * np.pi, 3000), 0.05 * np.sqrt(rng.uniform(0, 1, 3000))
    outside = np.column_stack([0.1 + r * np.cos(angle), 0.2 + r * np.sin(angle), rng.uniform(1.6, 1.7, 3000)])
    inside = outside[:1000] - [0, 0, 0.05]  # its contain part, lower
    cup = obstacles_by_part([outside, inside], OBJECT_ID["cup"], 1.60, GEOMETRY)
    assert len(cup) == 1 and not cup[0].is_box and cup[0].radius == pytest.approx(0.05, abs=0.003)
    # a few stray labels on the head give it no box of its own: the whole tool's box stays
    one = obstacles_by_part([np.concatenate([handle, head]), head[:10]], OBJECT_ID["hammer"], 1.60, GEOMETRY)
    assert len(one) == 1 and one[0].half_extents_xy[1] == pytest.approx(0.04, abs=0.003)
    assert obstacles_by_part([handle[:20]], OBJECT_ID["hammer"], 1.60, GEOMETRY) == []


def test_too_few_points_give_no_obstacle():
    assert obstacle_from_points(_tool_points()[:20], OBJECT_ID["knife"], 1.60, GEOMETRY) is None


def test_a_tool_beside_the_bottle_is_bounded_by_its_own_footprint(geometry_scenes):
    """Seed 15 (learned) was ik_infeasible: the hammer beside the bottle got a bounding cylinder of 15-17 cm
    radius that enclosed the bottle, and a grasp 6 mm lower than the oracle's put the fingers into its top."""
    s = geometry_scenes[CUP_SCENE]
    tool = s.tool()
    ob = obstacle_of(s.targets, tool.class_id)
    assert ob.is_box
    pts = backproject(tool.mask, s.frame.depth, s.frame.intrinsics, s.frame.world_from_camera)
    # what stands above the counter's margin: a head thinner than it (this scene's 3 mm pie server) lies below
    # any hand pose and is not an obstacle
    pts = pts[pts[:, 2] >= ob.bottom_z + GEOMETRY.obstacle_surface_margin]
    rot = np.array([[np.cos(ob.yaw), -np.sin(ob.yaw)], [np.sin(ob.yaw), np.cos(ob.yaw)]])
    local = (pts[:, :2] - ob.centre_xy) @ rot
    inside = (np.abs(local) <= ob.half_extents_xy + 0.002).all(axis=1)
    assert len(pts) > 300 and inside.mean() > 0.97  # the box holds the tool
    assert 4 * np.prod(ob.half_extents_xy) < 0.5 * np.pi * ob.radius**2  # and is far smaller than a cylinder
    bottle_local = np.abs((s.targets.bottle.axis_xy - ob.centre_xy) @ rot) - ob.half_extents_xy
    assert bottle_local.max() > s.targets.bottle.radius  # the bottle stands clear of it
