"""perception.geometry.obstacles: the prism that bounds a perceived object, from synthetic points and from a
scene's tool."""

from __future__ import annotations

import numpy as np
import pytest

from perception.geometry import backproject, obstacle_from_points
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
