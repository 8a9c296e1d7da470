"""perception.geometry.container: the opening and the target's obstacles from oracle masks against the true
pose, also when the network labels or masks it wrongly."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from perception.geometry import AFF_CONTAIN, AFF_GRASP, AFF_WRAP_GRASP, PerceivedObject
from scenes.iit_aff import OBJECT_ID
from tests.geometry_scenes import (FAST_SCENES, GEOMETRY, SCENES, bottle_errors, BOTTLE_TOL, container_errors,
                                   container_tol, scene)


@pytest.mark.parametrize("estimate", ["centre", "rim", "radius"])
def test_the_opening_matches_ground_truth(geometry_scenes, estimate):
    for s in geometry_scenes:
        assert container_errors(s)[estimate] < container_tol(s.container.kind)[estimate], s.container.family


def test_the_pour_point_is_above_the_openings_centre(geometry_scenes):
    for s in geometry_scenes:
        pour = s.targets.pour
        assert pour.mouth_point[2] > pour.rim_z and np.allclose(pour.mouth_point[:2], pour.centre[:2])


@pytest.mark.slow
@pytest.mark.parametrize("family_set, seed, target", [s for s in SCENES if s not in FAST_SCENES])
def test_the_other_scenes_match_ground_truth_too(family_set, seed, target):
    s = scene(family_set, seed, target)
    bottle, container = bottle_errors(s), container_errors(s)
    assert all(bottle[k] < BOTTLE_TOL[k] for k in bottle), bottle
    tol = container_tol(s.container.kind)
    assert all(container[k] < tol[k] for k in container), container


def test_the_first_obstacle_is_the_wall_about_the_opening(geometry_scenes):
    for s in geometry_scenes:
        wall = s.targets.obstacles[0]
        assert wall.of_target and wall.half_extents_xy is None
        assert np.allclose(wall.centre_xy, s.targets.pour.centre[:2])


def _inside_footprint(xy: np.ndarray, ob, margin: float) -> np.ndarray:
    """Whether each world point (N, 2) lies within an obstacle's footprint grown by `margin` (m)."""
    d = np.asarray(xy, dtype=float) - np.asarray(ob.centre_xy)
    if ob.half_extents_xy is None:
        return np.linalg.norm(d, axis=1) <= ob.radius + margin
    c, s = np.cos(ob.yaw), np.sin(ob.yaw)
    local = d @ np.array([[c, -s], [s, c]])  # the box's axes as columns
    return np.all(np.abs(local) <= np.asarray(ob.half_extents_xy) + margin, axis=1)


def _handle_axis_points(s) -> np.ndarray:
    """World xy (N, 2) of points along the axes of the container's handle capsules (none for a bowl)."""
    m, d = s.sim.model, s.sim.data
    handle = [g for g in range(m.ngeom) if m.geom(g).name.startswith(f"{s.container.kind}/handle/")]
    assert (m.geom_type[handle] == mujoco.mjtGeom.mjGEOM_CAPSULE).all()
    along = np.linspace(-1.0, 1.0, 9)[:, None, None] * m.geom_size[handle, 1][None, :, None]
    return (d.geom_xpos[handle] + along * d.geom_xmat[handle][:, [2, 5, 8]]).reshape(-1, 3)[:, :2]


def test_a_container_handle_gets_an_obstacle_of_its_own(geometry_scenes):
    """A mug's handle and a pan's reach beyond the wall's cylinder (learned seed 9048: the wrist knocked a mug by
    its handle). The handle's points beyond the wall (those where it joins the wall lie within the wall's cylinder
    plus the margin left to the IK's own) lie inside a second obstacle of the target; a bowl has none."""
    for s in geometry_scenes:
        parts = [ob for ob in s.targets.obstacles if ob.of_target]
        xy = _handle_axis_points(s)
        if not len(xy):
            assert len(parts) == 1, s.container.family
            continue
        assert len(parts) == 2, s.container.family
        out = ~_inside_footprint(xy, parts[0], margin=GEOMETRY.container_axis_margin)
        assert out.sum() >= 5, s.container.family
        assert _inside_footprint(xy[out], parts[1], margin=0.003).all(), s.container.family


def test_a_handle_labelled_wrap_grasp_gets_the_same_obstacle(geometry_scenes):
    """The network labels a mug's handle `w-grasp` as often as `grasp` (learned seed 9048: no `grasp` pixel)."""
    for s in geometry_scenes[1:]:  # the cup and the pan, which have handles
        kind = s.container.class_id
        relabelled = [PerceivedObject(o.class_id, o.mask, np.where(o.affordance == AFF_GRASP, AFF_WRAP_GRASP,
                                                                   o.affordance), o.score)
                      if o.class_id == kind else o for o in s.objects]
        handle, again = s.targets.obstacles[1], s.targets_with(relabelled).obstacles[1]
        assert np.allclose(again.centre_xy, handle.centre_xy, atol=0.003), s.container.family
        assert np.allclose(again.half_extents_xy, handle.half_extents_xy, atol=0.003), s.container.family


def test_a_container_mask_that_takes_the_bottle_keeps_its_opening(geometry_scenes):
    """Learned seed 9318: the pan's mask, pasted into a box over the bottle, took the bottle's pixels, and the pan's
    opening was fitted to the bottle's mouth (the highest contain points), 20 cm from the pan. Here the container's
    mask takes the whole bottle, labelled contain: the bottle's pixels and the points about its axis are not the
    container's, and the opening stays where it was."""
    for s in geometry_scenes:
        bottle, container = s.detection(OBJECT_ID["bottle"]), s.detection(s.container.class_id)
        greedy = PerceivedObject(container.class_id, container.mask | bottle.mask,
                                 np.where(bottle.mask, AFF_CONTAIN, container.affordance), container.score)
        again = s.targets_with([greedy if o is container else o for o in s.objects])
        assert np.allclose(again.pour.centre, s.targets.pour.centre, atol=1e-9), s.container.family


def _rim_points(centre_xy, radius: float, arc: float, rng) -> np.ndarray:
    """Points of a container's top 1 cm (z 1.65-1.66) on an arc of `arc` rad of a circle, as a rim band shows."""
    angle = rng.uniform(0.0, arc, 800)
    r = radius + rng.normal(0.0, 0.0005, 800)
    return np.column_stack([centre_xy[0] + r * np.cos(angle), centre_xy[1] + r * np.sin(angle),
                            rng.uniform(1.65, 1.66, 800)])


def test_an_opening_fitted_wider_than_any_container_is_refused_not_used():
    """The rim band of a true 8 cm bowl gives its opening; one along an almost straight line (a learned mask's
    strip across the counter) fits a circle metres wide, which is an error naming the fit, not a target."""
    from perception.geometry.container import estimate_pour
    from perception.geometry.types import GeometryError

    rng = np.random.default_rng(0)
    bowl = estimate_pour(_rim_points((0.1, 0.5), 0.08, 2 * np.pi, rng), None, OBJECT_ID["bowl"], GEOMETRY)
    assert np.allclose(bowl.centre[:2], [0.1, 0.5], atol=0.003)
    assert bowl.radius == pytest.approx(0.08 - GEOMETRY.wall_thickness_prior / 2, abs=0.003)
    strip = _rim_points((0.1, 0.5 - 3.0), 3.0, 0.06, rng)  # 18 cm of a 3 m circle: nearly straight
    with pytest.raises(GeometryError, match="opening fit degenerate"):
        estimate_pour(strip, None, OBJECT_ID["pan"], GEOMETRY)
