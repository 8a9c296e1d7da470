"""The put-away's closed loop and recording: a container moved after the first look is found again by the look
before the transport (open loop, the tool falls beside it), and the episode's recording holds the handle, the
grasp, the placement, the phase log and the outcome."""

from __future__ import annotations

import numpy as np
import pytest

from pour.disturbance import Disturbance
from pour.put_away.episode import run_put_away_episode
from tests.recording_rows import temporal_rows

SEED = 3  # a knife into a pan (train families); the pan slides 5 cm after the first look
SHIFT = Disturbance("container_shift", 0.05)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    path = tmp_path_factory.mktemp("put_away") / "put_away.rrd"
    return path, run_put_away_episode(SEED, perception="oracle", disturbance=SHIFT, record_path=path)


@pytest.mark.slow
def test_the_look_before_the_transport_finds_the_moved_container_and_the_open_loop_misses_it(recorded):
    _, closed = recorded
    assert closed.disturbance["applied"] and closed.looks == 2
    assert closed.success, closed.failure_detail
    assert "moved 5.0 cm; the place re-planned" in closed.look_notes[0]
    opened = run_put_away_episode(SEED, perception="oracle", disturbance=SHIFT, closed_loop=False)
    assert opened.looks == 1 and not opened.success and opened.failure_reason == "dropped"


@pytest.mark.slow
def test_the_recording_holds_the_handle_the_grasp_the_placement_and_the_outcome(recorded):
    path, record = recorded
    rows = temporal_rows(path)
    handle = np.asarray(rows["/world/targets/handle_points"][0][1]["Points3D:positions"], dtype=float)
    centre = np.asarray(record.targets["handle_centre_m"])
    assert len(handle) > 20 and np.linalg.norm(np.median(handle, axis=0)[:2] - centre[:2]) < 0.05
    for entity in ("/world/targets/grasp_pose", "/world/targets/handle_axis", "/world/targets/container_opening",
                   "/world/targets/placement/footprint", "/world/targets/placement/release_pose"):
        assert entity in rows, entity
    # the place was planned twice (the second look's container moved): the last release is over the moved pan
    footprints = rows["/world/targets/placement/footprint"]
    assert len(footprints) == 2
    log = [v["TextLog:text"] for _, v in rows["/log/phases"]]
    text = "\n".join(str(line) for line in log)
    for phase in ("approach", "grasp", "lift", "transport", "place", "release", "retreat"):
        assert f"phase {phase}" in text
    assert "handle grasp at" in text and "placement: release at" in text
    (_, outcome), = rows["/log/outcome"]
    assert outcome["TextDocument:text"][0].startswith("**SUCCESS**")
    assert f"at rest {record.placement} the pan" in outcome["TextDocument:text"][0]


class _UnsureLater:
    """The oracle, except that after the first look the container is not seen; asked for it as a required class,
    an unsure "container" is offered instead: the bottle, misread (as a learned detector's best guess may be)."""

    name, needs_rgb, needs_labels = "affordancenet", False, True

    def __init__(self, container_class: int):
        from pour.perception import OraclePerception

        self.oracle, self.container_class, self.looks = OraclePerception(), container_class, 0

    def perceive(self, frame, required_classes=()):
        from dataclasses import replace

        from scenes.iit_aff import OBJECT_ID

        result = self.oracle.perceive(frame, required_classes)
        self.looks += 1
        if self.looks == 1:
            return result
        objects = [o for o in result.objects if o.class_id != self.container_class]
        if self.container_class in required_classes:
            bottle = next(o for o in objects if o.class_id == OBJECT_ID["bottle"])
            objects.append(replace(bottle, class_id=self.container_class, score=0.3))
        return replace(result, objects=tuple(objects))


@pytest.mark.slow
def test_the_look_before_the_transport_takes_confident_detections_only():
    """Seed 3's pan pushed 5 cm after the first look and unseen at the second: the place stays where the first
    look put it (an unsure best "pan", the bottle, re-planned the release onto the bottle when the look asked for
    the class)."""
    from scenes.iit_aff import OBJECT_ID

    detector = _UnsureLater(OBJECT_ID["pan"])
    record = run_put_away_episode(SEED, perception="affordancenet", detector=detector, disturbance=SHIFT)
    assert detector.looks == 2 and record.looks == 2
    assert "no pan" in record.look_notes[0] and "the first look's kept" in record.look_notes[0]


@pytest.mark.slow
def test_an_unmoved_container_keeps_its_place_whatever_the_second_perception_says():
    """Undisturbed, the pan's pixels of the first look measure the same depth at the second: its place stands
    without the fresh detections (a detector that then misreads the bottle as the pan does not move it)."""
    from scenes.iit_aff import OBJECT_ID

    detector = _UnsureLater(OBJECT_ID["pan"])
    record = run_put_away_episode(SEED, perception="affordancenet", detector=detector)
    assert record.looks == 2 and "the pan is where it was" in record.look_notes[0]
    assert "% same depth" in record.look_notes[0]
    assert record.success, record.failure_detail
