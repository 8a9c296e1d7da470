"""benchmarks.same_records: the record comparison that says whether a refactoring changed behaviour."""

from __future__ import annotations

from benchmarks.same_records import IDENTITY_FIELDS, compare
from pour.record import WALL_CLOCK_FIELDS, without_wall_clock


def test_compare_names_each_differing_field_and_missing_record_and_ignores_timings():
    record = {"success": True, "poured_fraction": 0.95, "phase_times": {"tilt": 3.5}, "seed": 0}
    before = {("oracle", 0): dict(record), ("oracle", 1): dict(record, seed=1)}
    after = {("oracle", 0): dict(record, poured_fraction=0.9), ("affordancenet", 0): dict(record)}
    diffs = compare(before, after)
    assert diffs == ["affordancenet seed 0: only after has a record",
                     "oracle seed 0: poured_fraction 0.95 before, 0.9 after",
                     "oracle seed 1: only before has a record"]
    assert compare(before, before) == []
    assert {"wall_time", "ik_time_ms", "planning_time_s"} <= WALL_CLOCK_FIELDS and "phase_times" not in WALL_CLOCK_FIELDS
    assert IDENTITY_FIELDS == {"identity"}
    # wall-clock fields go at any depth; simulated times stay
    planned = {"wall_time": 3.0, "phase_times": {"tilt": 3.5},
               "planned_motions": [{"motion": "approach", "planning_time_s": 0.2, "duration_s": 2.9}]}
    assert without_wall_clock(planned) == {"phase_times": {"tilt": 3.5},
                                           "planned_motions": [{"motion": "approach", "duration_s": 2.9}]}
