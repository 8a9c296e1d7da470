"""A recorded closed-loop episode whose cup is shifted 5 cm after the first look, read back with Rerun's own reader:
every perception result names the look that made it, the second look's targets stand at the moved cup, nothing a
later look replaced is left on screen, the shift is drawn at the cup's rim in a colour of its own, and the outcome
is there at the last tick."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pour.disturbance import Disturbance
from pour.recorder import LOOK_FIELDS, EpisodeRecorder
from tests.recording_rows import temporal_rows

pytestmark = pytest.mark.slow

SEED = 1  # a cup, shifted 5 cm after the first look; looked at again before the grasp
CUP = "/world/scene/cup"
PERCEPTION = ("/camera/", "/wrist/", "/world/camera", "/world/wrist_camera", "/world/affordance_points/",
              "/world/targets/")
CLEAR = "Clear:is_recursive"


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> tuple[Path, object]:
    from pour.episode import run_episode

    path = tmp_path_factory.mktemp("disturbed") / "cup_shifted.rrd"
    outcome = run_episode(SEED, perception="oracle", record_path=path,
                          disturbance=Disturbance("container_shift", 0.05))
    return path, outcome


@pytest.fixture(scope="module")
def rows(recorded) -> dict[str, list[tuple[float, dict]]]:
    """Entity path -> its temporal rows as (sim time s, {column: value}) in time order (None values left out)."""
    return temporal_rows(recorded[0])


def _latest(rows: list[tuple[float, dict]], t: float) -> dict | None:
    """The last row at or before `t` (s), or None."""
    before = [values for time, values in rows if time <= t + 1e-9]
    return before[-1] if before else None


def _vector(values: dict, column: str) -> np.ndarray:
    """The first 3-vector of a row's column (a batch of one, or a translation)."""
    return np.asarray(values[column], dtype=float).reshape(-1, 3)[0]


def _looks(rows) -> list[tuple[int, float, str]]:
    """(look, time s, camera) of every look, from the look labels of both cameras."""
    out = []
    for path in ("/camera/look", "/wrist/look"):
        for t, v in rows.get(path, []):
            out.append((v["look"][0], v["look_time_s"][0], v["look_camera"][0]))
    return sorted(out)


def test_every_perception_result_carries_the_time_of_its_look(rows):
    looks = {index: (t, camera) for index, t, camera in _looks(rows)}
    assert len(looks) >= 3 and sorted(looks) == list(range(1, len(looks) + 1))  # two scene looks, the wrist's
    checked = 0
    for path, entity in rows.items():
        if not path.startswith(PERCEPTION):
            continue
        for t, values in entity:
            if CLEAR in values:
                continue
            assert set(LOOK_FIELDS) <= set(values), path
            look = values["look"][0]
            assert values["look_time_s"][0] == pytest.approx(t, abs=1e-6) == pytest.approx(looks[look][0]), path
            assert values["look_camera"][0] == looks[look][1], path
            checked += 1
    assert checked > 20


def test_after_the_second_look_the_cups_targets_stand_at_the_moved_cup(recorded, rows):
    _, outcome = recorded
    scene = [t for _, t, camera in _looks(rows) if camera == "scene camera"]
    assert outcome.success and outcome.looks == len(scene) >= 2
    moved = np.asarray(outcome.disturbance["offset_m"][:2])
    assert np.linalg.norm(moved) == pytest.approx(0.05, abs=1e-3)
    first, second = scene[:2]
    cup_then = _vector(_latest(rows[CUP], first), "Transform3D:translation")
    tilt = next(t for t, v in rows["/log/phases"] if "phase tilt" in v["TextLog:text"][0])
    for t in (second, (second + tilt) / 2, tilt - 0.01):
        cup = _vector(_latest(rows[CUP], t), "Transform3D:translation")
        assert np.linalg.norm(cup[:2] - cup_then[:2] - moved) < 0.005  # it stands where it was moved to
        point, ring = (_latest(rows[f"/world/targets/{e}"], t) for e in ("pour_point", "container_opening"))
        assert point is not None and CLEAR not in point and ring is not None and CLEAR not in ring, t
        assert np.linalg.norm(_vector(point, "Points3D:positions")[:2] - cup[:2]) < 0.01
        assert np.linalg.norm(np.mean(ring["LineStrips3D:strips"][0], axis=0)[:2] - cup[:2]) < 0.01
    # its affordance points: cleared as it slid, logged again by the second look at the moved cup
    points = rows["/world/affordance_points/cup"]
    assert [CLEAR in v for t, v in points if t <= second] == [False, True, False]
    seen = np.asarray(_latest(points, second)["Points3D:positions"])
    assert np.linalg.norm(np.median(seen[:, :2], axis=0) - cup[:2]) < 0.03  # the visible side of a 4 cm cup


def test_nothing_a_later_look_replaced_stays_on_screen(rows):
    looks = _looks(rows)
    frusta = rows["/world/wrist_camera"]
    for t, values in frusta:
        if CLEAR in values:
            continue
        tilt = next(pt for pt, v in rows["/log/phases"] if "phase tilt" in v["TextLog:text"][0])
        # a later look, not the frustum's own (its stamp and the row's time may differ in the last bits)
        later = min([lt for _, lt, _ in looks if lt > t + 1e-6] + [tilt])
        assert CLEAR in _latest(frusta, later - 1e-6)  # cleared as the hand moved on: before the next look
    obstacles = {p: e for p, e in rows.items() if p.startswith("/world/targets/obstacles/")}
    assert obstacles
    logged_at = sorted({t for e in obstacles.values() for t, v in e if CLEAR not in v})
    assert len(logged_at) >= 2  # the targets of the second look, and the wrist look's
    for later in logged_at[1:]:
        present = {p for p, e in obstacles.items() if CLEAR not in _latest(e, later) if _latest(e, later)}
        fresh = {p for p, e in obstacles.items() if any(abs(t - later) < 1e-9 and CLEAR not in v for t, v in e)}
        assert present == fresh, later  # at each new set of targets only its obstacles are shown
    # each obstacle at the body it bounds: the cup's moved with it
    cup_obstacle = obstacles["/world/targets/obstacles/cup"]
    for t, values in cup_obstacle:
        if CLEAR not in values:
            cup = _vector(_latest(rows[CUP], t), "Transform3D:translation")
            assert np.linalg.norm(_vector(values, "Cylinders3D:centers")[:2] - cup[:2]) < 0.01, t


def test_the_shift_is_drawn_at_the_cups_rim_in_a_colour_of_its_own(recorded, rows):
    _, outcome = recorded
    arrow = next(v for t, v in rows["/world/disturbance/arrow"] if CLEAR not in v)
    origin, vector = _vector(arrow, "Arrows3D:origins"), _vector(arrow, "Arrows3D:vectors")
    base = np.asarray(outcome.disturbance["offset_m"])
    assert np.allclose(vector[:2], base[:2], atol=1e-4)  # the record rounds to 0.1 mm
    cup_base = _vector(rows[CUP][0][1], "Transform3D:translation")  # before the shift
    assert origin[2] > cup_base[2] + 0.05  # at the rim, above the stove
    color = arrow["Arrows3D:colors"][0]
    others = {c for p, e in rows.items() if p != "/world/disturbance/arrow" for _, v in e
              for name, values in v.items() if name.endswith(":colors") for c in values}
    assert color not in others
    ghost = [t for t, v in rows["/world/disturbance/old_pose"] if "Transform3D:translation" in v]
    assert ghost == [pytest.approx(outcome.disturbance["time_s"])]
    lines = EpisodeRecorder.logical_lines([v["TextLog:text"][0] for _, v in rows["/log/phases"]])
    assert any(line.lstrip().startswith(f"{outcome.disturbance['time_s']:.2f} s  disturbance: container_shift 5.0 cm")
               for line in lines)


def test_the_outcome_is_on_screen_at_the_last_tick(recorded, rows):
    _, outcome = recorded
    last = max(t for e in rows.values() for t, _ in e)
    (t, values), = rows["/log/outcome"]
    assert t == pytest.approx(last) and values["TextDocument:text"][0].startswith("**SUCCESS**")
    assert f"poured {outcome.poured_fraction:.2f}" in values["TextDocument:text"][0]
