"""A recorded episode read back with Rerun's own reader agrees with the episode's outcome record."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import rerun.chunk as rc

from pour.episode import run_episode


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "episode_seed2.rrd"
    outcome = run_episode(2, perception="oracle", record_path=path)
    return path, outcome


def _read(path: Path):
    chunks: dict[str, list] = {}
    timelines: set[str] = set()
    for chunk in rc.RrdReader(path).store().stream():
        chunks.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
        timelines |= set(chunk.timeline_names)
    return chunks, timelines


def test_recording_has_the_entities_and_the_sim_timeline(recorded):
    path, outcome = recorded
    chunks, timelines = _read(path)
    assert "sim_time" in timelines
    for entity in ("/world/liquid", "/world/camera", "/world/affordance_points", "/world/targets/grasp_pose",
                   "/world/targets/pour_point", "/world/targets/container_opening", "/world/tool_trajectory",
                   "/world/targets/obstacles/cylinders",  # the container, always
                   "/camera/rgb", "/camera/rgb/detections", "/camera/affordance_pred", "/camera/affordance_gt",
                   "/camera/depth", "/metrics/poured_fraction", "/metrics/spilled_fraction", "/robot/gripper_width",
                   "/robot/joints/q1", "/control/tool_position_error_mm", "/log/phases",
                   "/world/scene/panda0_link7", "/world/scene/bottle"):
        assert entity in chunks, entity
    assert subprocess.run([str(Path(sys.executable).parent / "rerun"), "rrd", "verify", str(path)],
                          capture_output=True).returncode == 0


def test_logged_outcome_and_liquid_series_agree_with_the_outcome_record(recorded):
    path, outcome = recorded
    chunks, _ = _read(path)
    props = chunks["/__properties/outcome"][-1]
    assert props.column("success").to_pylist()[0][0] == str(outcome.success)
    assert props.column("poured_fraction").to_pylist()[0][0] == str(outcome.poured_fraction)
    # The last logged poured fraction is the episode's final one (logged every 50 ms of simulated time).
    series = [(t, v[0]) for rb in chunks["/metrics/poured_fraction"]
              for t, v in zip(rb.column("sim_time").to_pylist(), rb.column("Scalars:scalars").to_pylist())]
    series.sort()
    assert series[-1][1] == pytest.approx(outcome.poured_fraction, abs=0.051)
    assert series[0][1] == 0.0  # nothing poured at the start
    phases = [t for rb in chunks["/log/phases"] for t in rb.column("TextLog:text").to_pylist()]
    phases = [p[0] if isinstance(p, list) else p for p in phases]
    assert any("phase tilt" in p for p in phases) and any(p.startswith("outcome:") for p in phases)
    assert outcome.success
