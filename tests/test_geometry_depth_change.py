"""perception.geometry.depth_change: has the container moved since a look? Synthetic depth images, and the
scene camera's depth of a container that stands or slid."""

from __future__ import annotations

import functools

import mujoco
import numpy as np
import pytest

from perception.geometry import DepthChangeParams, best_container, region_change
from pour.oracle import oracle_objects
from scenes.iit_aff import OBJECT_ID
from sim import KitchenSim
from tests.geometry_scenes import GEOMETRY

CHANGE = DepthChangeParams(tolerance=0.002, occluder_gap=0.03, min_same=0.5, max_changed=0.01)
BEFORE = np.full((20, 30), 1.2, dtype=np.float32)
MASK = np.zeros((20, 30), dtype=bool)
MASK[5:15, 5:25] = True  # 200 pixels


def test_the_values_of_these_tests_are_the_scenes():
    assert GEOMETRY.container_unchanged == CHANGE


def test_depth_within_the_tolerance_is_the_same_surface():
    same = region_change(MASK, BEFORE, BEFORE + 0.001, CHANGE)
    assert (same.pixels, same.same, same.hidden, same.changed) == (200, 1.0, 0.0, 0.0) and same.unchanged(CHANGE)


def test_an_occluder_in_front_of_half_the_region_hides_no_move():
    after = BEFORE.copy()
    after[5:10, 5:25] = 0.9  # an arm 30 cm in front of half of it: hidden, and the other half the same
    occluded = region_change(MASK, BEFORE, after, CHANGE)
    assert (occluded.same, occluded.hidden, occluded.changed) == (0.5, 0.5, 0.0) and occluded.unchanged(CHANGE)


def test_a_region_mostly_hidden_is_too_little_seen_to_call_unchanged():
    after = BEFORE.copy()
    after[5:11, 5:25] = 0.9  # the arm before 60% of it
    assert not region_change(MASK, BEFORE, after, CHANGE).unchanged(CHANGE)


def test_the_counter_seen_past_a_moved_edge_is_a_change():
    slid = BEFORE.copy()
    slid[5:15, 5:7] = 1.25  # the counter 5 cm behind, seen where the object stood: 2 of 20 columns
    change = region_change(MASK, BEFORE, slid, CHANGE)
    assert change.changed == pytest.approx(0.1) and not change.unchanged(CHANGE)


def test_a_surface_nearer_by_less_than_an_occluders_gap_is_a_change():
    slid = BEFORE.copy()
    slid[5:15, 5:7] = 1.19  # 1 cm nearer (the object came towards the camera) is not an occluder
    assert region_change(MASK, BEFORE, slid, CHANGE).changed == pytest.approx(0.1)


def test_a_region_without_depth_is_not_unchanged():
    nodepth = np.zeros_like(BEFORE)
    assert region_change(MASK, BEFORE, nodepth, CHANGE).pixels == 0
    assert not region_change(MASK, BEFORE, nodepth, CHANGE).unchanged(CHANGE)


def test_noisy_depth_is_not_unchanged():
    noisy = BEFORE + np.random.default_rng(0).normal(0.0, 0.003, BEFORE.shape).astype(np.float32)
    assert not region_change(MASK, BEFORE, noisy, CHANGE).unchanged(CHANGE)


def test_images_of_other_shapes_are_a_value_error():
    with pytest.raises(ValueError, match="one shape"):
        region_change(MASK[:10], BEFORE, BEFORE, CHANGE)


@functools.lru_cache(maxsize=None)
def _container_depths(seed: int, target: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(the container's mask, the scene camera's depth, its depth again, and its depth after sliding the
    container 5 mm along world x with no physics step, as a disturbance's shift does)."""
    sim = KitchenSim()
    sim.reset(seed, target=target)
    first = sim.render(rgb=False)
    mask = best_container(oracle_objects(first.labels), OBJECT_ID[target]).mask
    again = sim.render(rgb=False, labels=False).depth
    m, d = sim.model, sim.data
    joint = m.body_jntadr[m.body(sim.object("target").name).id]
    d.qpos[m.jnt_qposadr[joint]] += 0.005
    mujoco.mj_forward(m, d)
    return mask, first.depth, again, sim.render(rgb=False, labels=False).depth


@pytest.mark.parametrize("seed, target", [(0, "bowl"), (1, "cup"), (2, "pan")])
def test_a_standing_container_measures_exactly_the_same_depth(seed, target):
    """The renderer is deterministic: while nothing moved, the container's pixels measure what they did."""
    mask, first, again, _ = _container_depths(seed, target)
    change = region_change(mask, first, again, CHANGE)
    assert change.same == 1.0 and change.unchanged(CHANGE)


@pytest.mark.parametrize("seed, target", [(0, "bowl"), (1, "cup"), (2, "pan")])
def test_a_5_mm_slide_changes_more_of_the_container_than_the_check_allows(seed, target):
    mask, first, _, slid = _container_depths(seed, target)
    change = region_change(mask, first, slid, CHANGE)
    assert change.changed > 3 * CHANGE.max_changed and not change.unchanged(CHANGE), change.describe()
