"""Disturbances: the scene shifts move what they say (the bottle with its liquid), the perceived-frame ones
change only what perception sees, every draw is seeded, and the closed loop recovers a shifted bottle that the
open loop misses."""

from __future__ import annotations

import numpy as np
import pytest

from pour.disturbance import Disturbance, DisturbanceKind, DisturbanceMoment, DisturbanceRun
from sim import KitchenSim


@pytest.fixture(scope="module")
def sim() -> KitchenSim:
    sim = KitchenSim(family_set="train")
    sim.reset(0)
    return sim


def test_a_disturbance_is_a_kind_and_a_distance():
    assert Disturbance("bottle_shift", 0.03).kind is DisturbanceKind.BOTTLE_SHIFT
    assert not Disturbance().active and not Disturbance("container_shift", 0.0).active
    with pytest.raises(ValueError, match="strength must be a distance >= 0 m"):
        Disturbance("container_shift", -0.01)
    with pytest.raises(ValueError):
        Disturbance("wind", 0.01)


@pytest.mark.parametrize("role, kind, distance", [("target", "container_shift", 0.05), ("source", "bottle_shift", 0.03)])
def test_a_shift_moves_the_object_that_far_and_the_liquid_with_the_bottle(role, kind, distance):
    sim = KitchenSim(family_set="train")
    sim.reset(1)
    before = sim.object_pose(role)[0]
    liquid_before = sim.particle_positions()
    run = DisturbanceRun(Disturbance(kind, distance), seed=1)
    applied = run.disturb_scene(sim)
    after = sim.object_pose(role)[0]
    assert applied.moved_object == sim.object(role).name and applied.offset_m is not None
    assert np.hypot(*(after - before)[:2]) == pytest.approx(distance, abs=0.002)  # settled where it was put
    assert np.allclose((after - before)[:2], applied.offset_m, atol=0.002) and abs(after[2] - before[2]) < 0.002
    assert sim.liquid_metrics().in_bottle_fraction == 1.0 and sim.instability() is None
    moved_liquid = np.median(sim.particle_positions() - liquid_before, axis=0)[:2]
    assert np.allclose(moved_liquid, applied.offset_m if role == "source" else (0.0, 0.0), atol=0.003)
    # the same seed draws the same direction; the scene's own draws are untouched by it
    again = KitchenSim(family_set="train")
    again.reset(1)
    assert DisturbanceRun(Disturbance(kind, distance), seed=1).disturb_scene(again).offset_m == applied.offset_m


def test_no_free_spot_leaves_the_object_where_it_was(sim):
    before = sim.object_pose("target")[0]
    applied = DisturbanceRun(Disturbance("container_shift", 0.9), seed=0).disturb_scene(sim)  # off the counter
    assert applied.offset_m is None and "not moved" in applied.note
    assert np.allclose(sim.object_pose("target")[0], before)


def test_depth_noise_and_camera_offset_change_only_what_perception_sees(sim):
    frame = sim.render(rgb=False, depth=True, labels=False)
    noisy = DisturbanceRun(Disturbance("depth_noise", 0.004), seed=3).perceived(frame)
    valid = frame.depth > 0
    assert np.std((noisy.depth - frame.depth)[valid]) == pytest.approx(0.004, rel=0.05)
    assert np.array_equal(noisy.world_from_camera, frame.world_from_camera)
    run = DisturbanceRun(Disturbance("camera_offset", 0.02), seed=3)
    off = run.perceived(frame)
    shift = off.world_from_camera[:3, 3] - frame.world_from_camera[:3, 3]
    assert np.linalg.norm(shift) == pytest.approx(0.02) and np.allclose(shift, run.applied.offset_m)
    assert np.array_equal(off.world_from_camera[:3, :3], frame.world_from_camera[:3, :3])
    assert np.array_equal(off.depth, frame.depth)
    assert DisturbanceRun(Disturbance(), seed=3).perceived(frame) is frame
    # the camera on the hand is placed by the arm's kinematics: it does not share the scene camera's offset
    assert np.array_equal(run.perceived(frame, hand_camera=True).world_from_camera, frame.world_from_camera)
    noisy_hand = DisturbanceRun(Disturbance("depth_noise", 0.004), seed=3).perceived(frame, hand_camera=True)
    assert np.std((noisy_hand.depth - frame.depth)[valid]) == pytest.approx(0.004, rel=0.05)


def test_a_shift_happens_at_its_moment_once_and_only_shifts_have_a_moment(sim):
    run = DisturbanceRun(Disturbance("bottle_shift", 0.03, "approach"), seed=4)
    assert not run.due(DisturbanceMoment.FIRST_LOOK) and not run.due("lift") and run.due("approach")
    applied = run.disturb_scene(sim)
    assert applied.at is DisturbanceMoment.APPROACH and applied.time_s == pytest.approx(float(sim.data.time), abs=0.3)
    assert not run.due("approach")  # a retried approach is not disturbed again
    assert applied.to_dict()["at"] == "approach"
    assert not DisturbanceRun(Disturbance("bottle_shift", 0.0, "approach"), seed=4).due("approach")  # inactive
    with pytest.raises(ValueError, match="depth_noise acts on every look"):
        Disturbance("depth_noise", 0.004, "lift")
    with pytest.raises(ValueError):
        Disturbance("bottle_shift", 0.03, "tilt")  # not a moment


@pytest.mark.slow
def test_a_bottle_moved_as_the_arm_sets_off_is_seen_by_the_wrist_camera_and_grasped_where_it_stands(tmp_path):
    """Seed 5: the bottle slides 3 cm as the approach begins, after every scene-camera look before the grasp. The
    open loop closes where it stood; the closed loop's wrist camera sees it from the approach's first pose, the
    grasp is planned again there and the first attempt holds (before the wrist look, that attempt failed and a
    second one after backing off and looking again was needed)."""
    import rerun.chunk as rc

    from pour.episode import run_episode
    from pour.recorder import EpisodeRecorder

    shift = Disturbance("bottle_shift", 0.03, "approach")
    open_loop = run_episode(5, perception="oracle", disturbance=shift, closed_loop=False)
    closed = run_episode(5, perception="oracle", disturbance=shift, record_path=tmp_path / "wrist.rrd")
    store = list(rc.RrdReader(tmp_path / "wrist.rrd").store().stream())
    lines = EpisodeRecorder.logical_lines([t[0] if isinstance(t, list) else t for chunk in store
                                           if chunk.entity_path == "/log/phases" for rb in [chunk.to_record_batch()]
                                           for t in rb.column("TextLog:text").to_pylist()])
    # the open loop closes where the bottle stood: on its edge, and the bottle slips out as it is lifted
    assert open_loop.failure_reason in ("grasp_failed", "grasp_slipped") and len(open_loop.result.attempts) == 1
    assert "verify" not in open_loop.phase_times and "back_off" not in open_loop.phase_times
    assert closed.success, (closed.failure_reason, closed.failure_detail)
    (attempt,) = closed.result.attempts
    moved = float(np.linalg.norm(closed.disturbance["offset_m"][:2]))
    assert attempt.wrist_replanned and attempt.wrist_shift_m == pytest.approx(moved, abs=0.003)
    assert "back_off" not in closed.phase_times
    # the scene camera's: the first perceived, the one before the pour found the pan's depth unchanged
    assert (closed.looks, closed.unchanged_looks) == (1, 1)
    assert sum("look before the pour: the pan is where it was" in t for t in lines) == 1
    # the recording shows the wrist camera's look and what it made of it
    assert {"/wrist/depth", "/world/wrist_camera", "/world/targets/wrist_look"} <= {c.entity_path for c in store}
    assert any(f"wrist camera: bottle {100 * attempt.wrist_shift_m:.1f} cm from the plan's" in t for t in lines)
    assert any("attempt 1: holding the bottle" in t and "and planned again" in t for t in lines)


@pytest.mark.slow
def test_a_container_moved_while_the_bottle_is_lifted_is_seen_before_the_pour():
    from pour.episode import run_episode

    # seed 7019 (a cup): moved 5 cm as the bottle is lifted, the open loop pours where the cup stood
    shift = Disturbance("container_shift", 0.05, "lift")
    open_loop = run_episode(7019, perception="oracle", disturbance=shift, closed_loop=False)
    closed = run_episode(7019, perception="oracle", disturbance=shift)
    assert open_loop.failure_reason == "spilled" and open_loop.result.pour_target_shift_m is None
    assert closed.success, (closed.failure_reason, closed.failure_detail)
    assert closed.result.pour_replanned and closed.result.pour_target_shift_m == pytest.approx(0.05, abs=0.01)
    assert (closed.looks, closed.unchanged_looks) == (2, 0)  # the cup's depth changed: perceived again
    assert closed.disturbance["at"] == "lift" and closed.disturbance["time_s"] > closed.phase_times["approach"]


@pytest.mark.slow
def test_the_closed_loop_grasps_a_bottle_that_moved_after_the_first_look(tmp_path):
    import rerun.chunk as rc

    from pour.episode import run_episode

    shift = Disturbance("bottle_shift", 0.03)
    open_loop = run_episode(0, perception="oracle", disturbance=shift, closed_loop=False)
    closed = run_episode(0, perception="oracle", disturbance=shift, record_path=tmp_path / "shifted.rrd")
    entities = {chunk.entity_path for chunk in rc.RrdReader(tmp_path / "shifted.rrd").store().stream()}
    assert {"/world/disturbance/arrow", "/world/disturbance/old_pose"} <= entities  # the recording draws the shift
    assert open_loop.failure_reason == "grasp_failed" and open_loop.looks == 1  # closed on where it stood
    # the first look and the one before the grasp (the world moved on) perceived; the one before the pour found
    # the pan's depth as that one saw it; and the wrist camera's saw the bottle where that look put it
    assert closed.success and (closed.looks, closed.unchanged_looks) == (2, 1), (closed.failure_reason,
                                                                                closed.failure_detail)
    assert closed.result.attempts[0].wrist_shift_m < 0.005 and not closed.result.attempts[0].wrist_replanned
    assert len(closed.result.attempts) == 1 and closed.result.pour_target_shift_m < 0.01
    assert closed.disturbance["kind"] == "bottle_shift" and closed.disturbance["moved_object"] == "bottle"
    assert closed.to_dict()["disturbance"] == open_loop.to_dict()["disturbance"]  # the same seeded shift


def test_the_robustness_grid_runs_the_undisturbed_episodes_once_per_loop_and_mode():
    from pour.robustness import grid

    cells = grid([DisturbanceKind.CONTAINER_SHIFT, DisturbanceKind.BOTTLE_SHIFT], [0.0, 0.05], ["closed", "open"],
                 ["oracle"])
    names = sorted(c.file_name for c in cells)
    assert names == ["bottle_shift_0.05_closed_oracle.jsonl", "bottle_shift_0.05_open_oracle.jsonl",
                     "container_shift_0.05_closed_oracle.jsonl", "container_shift_0.05_open_oracle.jsonl",
                     "none_closed_oracle.jsonl", "none_open_oracle.jsonl"]
    assert all(c.disturbance is DisturbanceKind.NONE for c in cells if c.strength == 0)


def test_robustness_pairs_choose_the_cells():
    from pour.robustness import grid_of_pairs, parse_pair

    pairs = [parse_pair("none=0"), parse_pair("container_shift=0.05"), parse_pair("bottle_shift=0.03"),
             parse_pair("bottle_shift=0.03@approach")]
    assert pairs[1] == (DisturbanceKind.CONTAINER_SHIFT, 0.05, DisturbanceMoment.FIRST_LOOK)
    assert pairs[3] == (DisturbanceKind.BOTTLE_SHIFT, 0.03, DisturbanceMoment.APPROACH)
    cells = grid_of_pairs(pairs, ["closed"], ["affordancenet"])
    names = sorted(c.file_name for c in cells)
    assert names == ["bottle_shift_0.03_at_approach_closed_affordancenet.jsonl",
                     "bottle_shift_0.03_closed_affordancenet.jsonl", "container_shift_0.05_closed_affordancenet.jsonl",
                     "none_closed_affordancenet.jsonl"]
    assert sorted({c.panel for c in cells if c.strength > 0}) == ["bottle_shift", "bottle_shift at approach",
                                                                   "container_shift"]
    import argparse

    for bad in ("wind=0.1", "bottle_shift=0.03@tilt", "depth_noise=0.004@lift"):
        with pytest.raises(argparse.ArgumentTypeError, match="KIND=METRES"):
            parse_pair(bad)
