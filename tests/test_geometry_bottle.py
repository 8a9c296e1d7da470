"""perception.geometry.bottle: the bottle and its grasp from oracle masks against the true pose, and from
synthetic points (a mask short of the base, strays below it, a second view of a bottle that slid)."""

from __future__ import annotations

import numpy as np
import pytest

from perception.geometry import (AFF_WRAP_GRASP, BottleEstimate, GeometryError, PerceivedObject, backproject,
                                 estimate_bottle, remeasure_bottle)
from scenes.iit_aff import OBJECT_ID
from tests.geometry_scenes import BASE_TOL, BOTTLE_RADIUS_TOL, BOTTLE_TOL, GEOMETRY, bottle_errors


@pytest.mark.parametrize("estimate", ["axis", "mouth", "base", "radius"])
def test_the_bottle_matches_ground_truth(geometry_scenes, estimate):
    for s in geometry_scenes:
        assert bottle_errors(s)[estimate] < BOTTLE_TOL[estimate], s.bottle.family


def test_the_grasp_point_lies_on_the_true_axis(geometry_scenes):
    for s in geometry_scenes:
        assert bottle_errors(s)["grasp_axis"] < BOTTLE_TOL["grasp_axis"], s.bottle.family


def test_the_grasp_height_is_on_the_wrap_grasp_region_above_the_finger_clearance(geometry_scenes):
    """Below the neck with the fingers' half height to spare, above the fingers' clearance of the counter."""
    for s in geometry_scenes:
        z = s.targets.grasp.position[2]
        assert s.bottle_pos[2] + 0.04 < z < s.bottle_pos[2] + s.bottle.wrap_grasp_top - 0.015, s.bottle.family


def test_the_grasp_approaches_horizontally_from_the_robot_base(geometry_scenes):
    for s in geometry_scenes:
        g = s.targets.grasp
        to_bottle = s.bottle_pos[:2] - np.asarray(s.sim.config.robot.base_position[:2])
        assert abs(g.approach[2]) < 1e-9 and abs(np.linalg.norm(g.approach) - 1) < 1e-9
        assert np.dot(g.approach[:2], to_bottle / np.linalg.norm(to_bottle)) > 0.999


def test_the_grasp_closes_horizontally_across_the_approach(geometry_scenes):
    for s in geometry_scenes:
        g = s.targets.grasp
        assert abs(np.dot(g.closing, g.approach)) < 1e-9 and abs(g.closing[2]) < 1e-9


def test_the_grasp_width_is_the_true_body_width_at_its_height(geometry_scenes):
    for s in geometry_scenes:
        assert bottle_errors(s)["grasp_width"] < BOTTLE_TOL["grasp_width"], s.bottle.family


def _cut_above_base(s) -> PerceivedObject:
    """The scene's bottle detection without its lowest 12 image rows, as a learned mask short of the base."""
    bottle = s.detection(OBJECT_ID["bottle"])
    rows = np.nonzero(bottle.mask)[0]
    cut = bottle.mask & (np.arange(bottle.mask.shape[0])[:, None] > rows.max() - 12)
    return PerceivedObject(bottle.class_id, bottle.mask & ~cut, np.where(cut, 0, bottle.affordance))


def test_a_bottle_mask_short_of_the_base_lifts_the_base_of_its_points_alone(geometry_scenes):
    """What the counter around the bottle corrects (the next test): a learned wrap-grasp mask often stops short
    of the bottle's base (learned seed 7071: its lowest points 1.5 cm high, and the grasp chosen from that base
    slipped in the tilt)."""
    s = geometry_scenes[0]
    f = s.frame
    grasp_pts = backproject(_cut_above_base(s).region(AFF_WRAP_GRASP), f.depth, f.intrinsics, f.world_from_camera)
    assert estimate_bottle(grasp_pts, None, GEOMETRY).bottom_z > s.bottle_pos[2] + 0.01


def test_a_bottle_mask_short_of_the_base_still_stands_on_the_counter(geometry_scenes):
    """The base comes from the counter around the bottle, so the base and the grasp stay where the full mask
    puts them."""
    s = geometry_scenes[0]
    bottle, short = s.detection(OBJECT_ID["bottle"]), _cut_above_base(s)
    tt_short = s.targets_with([short if o is bottle else o for o in s.objects])
    assert abs(tt_short.bottle.bottom_z - s.bottle_pos[2]) < BASE_TOL
    assert np.allclose(tt_short.grasp.position, s.targets.grasp.position, atol=0.002)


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


def _slid_bottle() -> tuple[BottleEstimate, np.ndarray, np.ndarray, np.random.Generator]:
    """A tapered bottle (3.2 cm radius at its foot, 2.6 at 15 cm) known at (0, 0), its true axis after a 3 cm
    slide, and the points a second view sees of it from another side."""
    rng = np.random.default_rng(5)
    z_prof = np.linspace(1.005, 1.15, 30)
    r_prof = 0.032 - 0.006 * (z_prof - 1.0) / 0.15
    known = BottleEstimate(np.zeros(2), 1.0, 1.2, 0.032, 1.16, z_prof, r_prof, None)
    moved = np.array([0.021, -0.0215])
    body = _half_body(moved, lambda z: np.interp(z, z_prof, r_prof), (1.0, 1.16), 4000, rng, facing=(-1.0, -0.3))
    return known, moved, body, rng


def test_a_second_view_finds_a_bottle_that_slid_among_other_points():
    """Among counter points and a neighbour's wall, its axis is found to 1 mm, its shape kept."""
    known, moved, body, rng = _slid_bottle()
    counter = np.column_stack([rng.uniform(-0.2, 0.2, (3000, 2)), np.full(3000, 1.0)])
    wall = np.column_stack([np.full(300, 0.075), rng.uniform(-0.05, 0.05, 300), rng.uniform(1.02, 1.1, 300)])
    seen = remeasure_bottle(np.concatenate([body, counter, wall]), known, GEOMETRY)
    assert np.linalg.norm(seen.axis_xy - moved) < 0.001
    assert (seen.bottom_z, seen.shoulder_z, seen.radius) == (known.bottom_z, known.shoulder_z, known.radius)
    assert seen.profile_radius is known.profile_radius


def test_a_second_view_with_too_few_points_is_refused():
    known, _, body, _ = _slid_bottle()
    with pytest.raises(GeometryError, match="points about the bottle"):
        remeasure_bottle(body[:10], known, GEOMETRY)


def test_a_second_view_of_another_shape_is_refused():
    known, _, _, rng = _slid_bottle()
    box = np.column_stack([rng.uniform(-0.03, 0.03, 2000), np.full(2000, -0.02), rng.uniform(1.02, 1.1, 2000)])
    with pytest.raises(GeometryError, match="something else"):
        remeasure_bottle(box, known, GEOMETRY)
