"""A recorded episode read back with Rerun's own reader agrees with what the episode knew: its outcome record,
its camera, its back-projected affordance points and its liquid fractions."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rerun.chunk as rc
from scipy.ndimage import maximum_filter, minimum_filter
from scipy.spatial import cKDTree

from perception.geometry import backproject
from pour.oracle import oracle_objects
from pour.recorder import EpisodeRecorder
from pour.recording import EDGE_DEPTH_SPAN
from sim import KitchenSim

# The recording runs a whole episode.
pytestmark = pytest.mark.slow

SEED = 2  # the seed of conftest.recorded_oracle_episode
# Entity paths and columns this test reads (pour/recording.py names them; update here when they move).
CAMERA = "/world/camera"
AFFORDANCE_POINTS = "/world/affordance_points/"  # + the object's entity name (bottle, bowl, knife_2, ...)
POURED, SPILLED, IN_BOTTLE = "/metrics/poured_fraction", "/metrics/spilled_fraction", "/metrics/in_bottle_fraction"
IN_FLIGHT = "/metrics/in_flight_fraction"
OUTCOME_PROPERTIES = "/__properties/outcome"
PHASE_LOG = "/log/phases"
EXPECTED_ENTITIES = (
    "/world/liquid", CAMERA, AFFORDANCE_POINTS + "bottle", "/world/targets/grasp_pose", "/world/targets/pour_point",
    "/world/targets/container_opening", "/world/tool_trajectory/segment_0001",
    "/camera/rgb", "/camera/rgb/detections", "/camera/affordance_pred", "/camera/affordance_gt", "/camera/depth",
    POURED, SPILLED, IN_BOTTLE, IN_FLIGHT, "/robot/gripper_width_mm", "/robot/joints/q1", "/control/tool_position_error_mm",
    PHASE_LOG, "/world/scene/robot/link7", "/world/scene/bottle")
TIMELINE = "sim_time"
SCALARS = "Scalars:scalars"
TRANSLATION, MAT3X3 = "Transform3D:translation", "Transform3D:mat3x3"  # Mat3x3 is stored column-major
IMAGE_FROM_CAMERA, RESOLUTION = "Pinhole:image_from_camera", "Pinhole:resolution"
POSITIONS, CLASS_IDS = "Points3D:positions", "Points3D:class_ids"  # class id = affordance id (its colour)


@pytest.fixture(scope="module")
def recorded(recorded_oracle_episode):
    return recorded_oracle_episode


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
    assert TIMELINE in timelines
    for entity in EXPECTED_ENTITIES:
        assert entity in chunks, entity
    target = f"/world/targets/obstacles/{outcome.target}"  # the container, always, named after its body
    assert target in chunks or any(p.startswith(target + "_") for p in chunks), sorted(chunks)
    assert subprocess.run([str(Path(sys.executable).parent / "rerun"), "rrd", "verify", str(path)],
                          capture_output=True).returncode == 0


def test_logged_outcome_and_phases_agree_with_the_outcome_record(recorded):
    path, outcome = recorded
    chunks, _ = _read(path)
    props = chunks[OUTCOME_PROPERTIES][-1]
    assert props.column("success").to_pylist()[0][0] == str(outcome.success)
    assert props.column("poured_fraction").to_pylist()[0][0] == str(outcome.poured_fraction)
    phases = [t for rb in chunks[PHASE_LOG] for t in rb.column("TextLog:text").to_pylist()]
    phases = EpisodeRecorder.logical_lines([p[0] if isinstance(p, list) else p for p in phases])
    assert any("phase tilt" in p for p in phases) and any(p.startswith("outcome:") for p in phases)
    assert outcome.success
    # the closed loop's steps: the lift check, one attempt that holds, the look before the pour
    assert any("phase verify" in p for p in phases) and any("phase look" in p for p in phases)
    assert sum("attempt 1: holding the bottle" in p for p in phases) == 1
    # the look before the pour perceived again, or found the container's depth unchanged and said so
    assert outcome.looks + outcome.unchanged_looks == 2
    assert sum("look before the pour: the" in p for p in phases) == outcome.unchanged_looks


def _column(batches: list, name: str) -> list:
    """The values of column `name` over every record batch (of one entity) that has it."""
    return [v for rb in batches if name in rb.schema.names for v in rb.column(name).to_pylist()]


def _series(batches: list) -> list[tuple[float, float]]:
    """A scalar entity's (sim time s, value) rows, in time order."""
    rows = [(t.total_seconds(), v[0]) for rb in batches if TIMELINE in rb.schema.names  # not the static names
            for t, v in zip(rb.column(TIMELINE).to_pylist(), rb.column(SCALARS).to_pylist())]
    return sorted(rows)


@pytest.fixture(scope="module")
def first_frame():
    """The frame the episode looked at, rendered again: the same seed gives the same scene and camera."""
    sim = KitchenSim()
    sim.reset(SEED)
    return sim.render(rgb=True, depth=True, labels=True)


def test_logged_camera_is_the_frames_pose_and_intrinsics(recorded, first_frame):
    path, outcome = recorded
    chunks, _ = _read(path)
    translations, mats = _column(chunks[CAMERA], TRANSLATION), _column(chunks[CAMERA], MAT3X3)
    assert len(translations) == len(mats) == outcome.looks  # logged at every look (the camera stands still)
    pose = first_frame.world_from_camera
    for translation, mat in zip(translations, mats):
        assert np.allclose(np.ravel(translation), pose[:3, 3], atol=1e-6)
        assert np.allclose(np.reshape(mat, (3, 3)).T, pose[:3, :3], atol=1e-6)
    k, resolution = _column(chunks[CAMERA], IMAGE_FROM_CAMERA)[0], _column(chunks[CAMERA], RESOLUTION)[0]
    assert np.allclose(np.reshape(k, (3, 3)).T, first_frame.intrinsics.matrix(), atol=1e-4)
    assert np.ravel(resolution).tolist() == [first_frame.intrinsics.width, first_frame.intrinsics.height]


def _column_at(batches: list, name: str, seconds: float) -> list:
    """The values of column `name` in the rows logged at simulated time `seconds`."""
    return [v for rb in batches if name in rb.schema.names and TIMELINE in rb.schema.names
            for t, v in zip(rb.column(TIMELINE).to_pylist(), rb.column(name).to_pylist())
            if v is not None and abs(t.total_seconds() - seconds) < 1e-6]


def test_logged_affordance_points_are_the_back_projected_affordance_pixels(recorded, first_frame):
    """Every point logged at the first look is the back-projection of one labelled object pixel off the depth
    edges, with its affordance as class id, and every such pixel was logged (float32 in the file: 1e-5 m). The
    edge rule (a 3x3 depth span above EDGE_DEPTH_SPAN) is computed here independently of the recorder's."""
    chunks, _ = _read(recorded[0])
    f = first_frame
    entities = [e for e in chunks if e.startswith(AFFORDANCE_POINTS)]
    logged = np.concatenate([np.asarray(p) for e in entities for p in _column_at(chunks[e], POSITIONS, f.time)])
    logged_ids = np.concatenate([np.ravel(c) for e in entities for c in _column_at(chunks[e], CLASS_IDS, f.time)])
    on_surface = maximum_filter(f.depth, size=3, mode="nearest") - minimum_filter(f.depth, size=3, mode="nearest") \
        <= EDGE_DEPTH_SPAN
    assert 0.9 < on_surface.mean() < 1.0  # the rule drops edges, not surfaces
    points, affordances = [], []
    for obj in oracle_objects(f.labels):
        for aff in np.unique(obj.affordance[obj.mask]):
            if aff:
                pts = backproject(obj.region(int(aff)) & on_surface, f.depth, f.intrinsics, f.world_from_camera)
                points.append(pts)
                affordances.append(np.full(len(pts), aff))
    expected, affordance = np.concatenate(points), np.concatenate(affordances)
    assert len(logged) == len(expected) > 1000 and len(logged_ids) == len(logged)
    distance, nearest = cKDTree(expected).query(logged)
    assert distance.max() < 1e-5
    assert len(np.unique(nearest)) == len(expected)  # one logged point per pixel, none left out
    assert np.array_equal(logged_ids, affordance[nearest])


def test_logged_liquid_fractions_start_in_the_bottle_and_end_at_the_records(recorded):
    """At every logged tick the four fractions add up to 1; the first has all the liquid in the bottle and the
    last is exactly the outcome's (the liquid is at rest during the retreat, after the last 50 ms tick)."""
    path, outcome = recorded
    chunks, _ = _read(path)
    poured, spilled, in_bottle, in_flight = (_series(chunks[e]) for e in (POURED, SPILLED, IN_BOTTLE, IN_FLIGHT))
    times = [t for t, _ in poured]
    assert times == [t for t, _ in spilled] == [t for t, _ in in_bottle] == [t for t, _ in in_flight]
    assert len(poured) > 100
    # a tick at the first physics step at or after every 50 ms of simulated time since the reset's settling, in
    # the phases stepped at physics.quiet_timestep too (4 ms steps do not land on every 50 ms mark)
    from sim.config import TaskConfig
    from scenes import DEFAULT_TASK_CONFIG

    config = TaskConfig.load(DEFAULT_TASK_CONFIG)
    marks = config.liquid.settle_time + 0.05 * np.arange(1, len(times) + 1)
    late = np.asarray(times) - marks
    assert late.min() > -1e-9 and late.max() < config.physics.quiet_timestep - 1e-9
    assert 0.0 < late.max() and np.count_nonzero(late < 1e-9) > len(times) / 4
    for (_, p), (_, s), (_, b), (_, f) in zip(poured, spilled, in_bottle, in_flight):
        assert p + s + b + f == pytest.approx(1.0, abs=1e-9)
    assert max(f for _, f in in_flight) > 0.05  # the stream is in flight, not spilled, while it falls
    assert (poured[0][1], spilled[0][1], in_bottle[0][1]) == (0.0, 0.0, 1.0)
    assert (poured[-1][1], spilled[-1][1], in_bottle[-1][1], in_flight[-1][1]) == (
        outcome.poured_fraction, outcome.spilled_fraction, outcome.in_bottle_fraction, 0.0)


def test_the_depth_images_colour_range_spans_their_pixels_in_the_images_own_units(recorded):
    """The viewer reads `depth_range` in the stored units (mm): a range in metres would clamp every pixel."""
    import io

    from PIL import Image

    chunks, _ = _read(recorded[0])
    for entity in ("/camera/depth", "/wrist/depth"):
        batch = chunks[entity][0]
        blob = batch.column("EncodedDepthImage:blob")[0].as_py()
        mm = np.asarray(Image.open(io.BytesIO(bytes(blob[0] if isinstance(blob, list) else blob))))
        low, high = batch.column("EncodedDepthImage:depth_range")[0].as_py()[0]
        meter = batch.column("EncodedDepthImage:meter")[0].as_py()[0]
        valid = mm[mm > 0]
        assert meter == 1000.0 and mm.dtype == np.uint16
        inside = np.mean((valid >= low) & (valid <= high))
        assert 0.05 < inside, (entity, low, high, np.percentile(valid, [2, 50, 98]))
        assert high - low > 100.0  # at least 10 cm of depth over the colour map
