"""perception.geometry.targets: what is missing is a named error, and each pixel is one object's (the bottle and
the target first, then the neighbours by score), from oracle masks made to overlap as learned ones do."""

from __future__ import annotations

import numpy as np
import pytest

from perception.geometry import NoGraspTarget, NoPourTarget, PerceivedObject, backproject
from scenes.iit_aff import OBJECT_ID
from tests.geometry_scenes import CUP_SCENE, GEOMETRY, obstacle_of


def test_no_bottle_detection_is_no_grasp_target(geometry_scenes):
    s = geometry_scenes[0]
    with pytest.raises(NoGraspTarget, match="bottle"):
        s.targets_with([o for o in s.objects if o.class_id != OBJECT_ID["bottle"]])


def test_no_detection_of_the_target_kind_is_no_pour_target(geometry_scenes):
    s = geometry_scenes[0]  # a bowl scene, asked for a cup
    with pytest.raises(NoPourTarget, match="container"):
        s.targets_with(s.objects, target=OBJECT_ID["cup"])


def test_a_bottle_mask_without_depth_is_no_grasp_target(geometry_scenes):
    """A bottle mask with no depth behind it (all invalid) is "not seen", not a bogus target."""
    s = geometry_scenes[0]
    depth = s.frame.depth.copy()
    depth[s.detection(OBJECT_ID["bottle"]).mask] = np.nan
    with pytest.raises(NoGraspTarget, match="bottle"):
        s.targets_with(s.objects, depth=depth)


def test_a_neighbour_mask_bleeding_onto_the_bottle_does_not_wall_it_in(geometry_scenes):
    """Learned masks are pasted into boxes that overlap: a tool's mask may cover part of the bottle. The tool's
    obstacle must still come from the tool's own pixels, or its cylinder grows to the bottle's height around the
    grasp (learned episode seed 1 was ik_infeasible that way, with a hammer)."""
    s = geometry_scenes[CUP_SCENE]
    bottle, tool = s.detection(OBJECT_ID["bottle"]), s.tool()
    bled = PerceivedObject(tool.class_id, tool.mask | bottle.mask, np.where(bottle.mask, 1, tool.affordance))
    tt_bled = s.targets_with([bled if o is tool else o for o in s.objects])
    clean = [ob for ob in s.targets.obstacles if ob.class_id == tool.class_id]
    got = [ob for ob in tt_bled.obstacles if ob.class_id == tool.class_id]
    assert len(clean) == len(got) == 1
    assert np.allclose(got[0].centre_xy, clean[0].centre_xy) and got[0].radius == clean[0].radius
    # the tool lies flat: its prism stays as low as the tool (not the bottle's height), below the fingers
    assert got[0].top_z == clean[0].top_z < min(tt_bled.surface_z + 0.03, tt_bled.grasp.position[2] - 0.03)


def test_container_rim_pixels_in_a_neighbours_mask_do_not_raise_its_obstacle(geometry_scenes):
    """Learned seed 140 was ik_infeasible: a spatula's mask took 28 pixels of the cup's rim that the cup's own
    mask missed, and the spatula's obstacle grew to the rim's height, across the path to the bottle."""
    s = geometry_scenes[CUP_SCENE]
    cup, tool, f = s.detection(OBJECT_ID["cup"]), s.tool(), s.frame
    # the cup's top 40 pixels (its rim) move from the cup's mask to the tool's
    rows, cols = np.nonzero(cup.mask)
    pts = backproject(cup.mask, f.depth, f.intrinsics, f.world_from_camera)
    assert len(pts) == len(rows)  # every cup pixel has depth, so points and pixels line up
    rim = np.argsort(pts[:, 2])[-40:]
    moved = np.zeros_like(cup.mask)
    moved[rows[rim], cols[rim]] = True
    cup_missing = PerceivedObject(cup.class_id, cup.mask & ~moved, np.where(moved, 0, cup.affordance))
    tool_bled = PerceivedObject(tool.class_id, tool.mask | moved, np.where(moved, 1, tool.affordance))
    swap = {id(cup): cup_missing, id(tool): tool_bled}
    tt_bled = s.targets_with([swap.get(id(o), o) for o in s.objects])
    clean, got = obstacle_of(s.targets, tool.class_id), obstacle_of(tt_bled, tool.class_id)
    assert pts[rim, 2].min() > clean.top_z + 0.03  # the moved pixels are far above the tool
    assert got.top_z == pytest.approx(clean.top_z, abs=0.002)
    assert np.allclose(got.centre_xy, clean.centre_xy, atol=0.005)


def test_counter_pixels_in_a_tools_mask_do_not_widen_its_obstacle(geometry_scenes):
    """A learned mask pasted into its box takes counter pixels around a tool (learned seed 8039: a hammer's box
    9.5 cm wide instead of 4.5, across the bottle's approach: ik_infeasible). Points on the counter are not the
    tool's."""
    s = geometry_scenes[CUP_SCENE]
    tool = s.tool()
    free = ~np.logical_or.reduce([o.mask for o in s.objects])
    rows, cols = np.nonzero(tool.mask)
    grown = np.zeros_like(tool.mask)
    grown[max(rows.min() - 20, 0):rows.max() + 21, max(cols.min() - 20, 0):cols.max() + 21] = True  # its box, wider
    bled = PerceivedObject(tool.class_id, tool.mask | (grown & free), tool.affordance, tool.score)
    tt_bled = s.targets_with([bled if o is tool else o for o in s.objects])
    clean, got = obstacle_of(s.targets, tool.class_id), obstacle_of(tt_bled, tool.class_id)
    assert (grown & free).sum() > tool.mask.sum()  # more counter pixels than tool pixels
    assert np.allclose(got.half_extents_xy, clean.half_extents_xy, atol=0.003)
    assert np.allclose(got.centre_xy, clean.centre_xy, atol=0.003)


def test_a_tool_pasted_into_a_less_sure_neighbours_mask_stays_the_surer_ones(geometry_scenes):
    """Two overlapping tool boxes paste one tool's pixels into the other's mask too (learned seed 8068: a hammer's
    box doubled in width over the other hammer). Neighbours claim pixels in order of score: a less sure detection
    that also holds the whole tool gets an obstacle from its own pixels only."""
    s = geometry_scenes[CUP_SCENE]
    tool, f = s.tool(), s.frame
    rows, cols = np.nonzero(tool.mask)
    pts = backproject(tool.mask, f.depth, f.intrinsics, f.world_from_camera)
    # the part that stands above the counter's margin (a flat head thinner than it is no obstacle)
    standing = pts[:, 2] >= obstacle_of(s.targets, tool.class_id).bottom_z + GEOMETRY.obstacle_surface_margin
    rows, cols, pts = rows[standing], cols[standing], pts[standing]
    far_end = np.zeros_like(tool.mask)
    along = (pts[:, :2] - pts[:, :2].mean(axis=0)) @ np.linalg.eigh(np.cov(pts[:, :2].T))[1][:, 1]
    beyond = along > along.min() + 0.7 * np.ptp(along)  # the far 30% of its length
    far_end[rows[beyond], cols[beyond]] = True
    other = OBJECT_ID["hammer"] if tool.class_id != OBJECT_ID["hammer"] else OBJECT_ID["knife"]
    # a surer detection of the tool's far 30% (another class) and the whole tool's own, less sure, detection
    sure = PerceivedObject(other, far_end, tool.affordance, 0.99)
    unsure = PerceivedObject(tool.class_id, tool.mask, tool.affordance, 0.5)
    tt_split = s.targets_with([o for o in s.objects if o is not tool] + [unsure, sure])
    whole, rest = obstacle_of(s.targets, tool.class_id), obstacle_of(tt_split, tool.class_id)
    part = obstacle_of(tt_split, other)
    assert part.half_extents_xy[0] < 0.4 * whole.half_extents_xy[0]  # the surer one keeps its 30%
    assert rest.half_extents_xy[0] < 0.8 * whole.half_extents_xy[0]  # the less sure one lost it
    # together they still cover the whole tool
    assert rest.half_extents_xy[0] + part.half_extents_xy[0] > 0.95 * whole.half_extents_xy[0]
