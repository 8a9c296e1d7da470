"""benchmarks.same_records: the record comparison that says whether a refactoring changed behaviour."""

from __future__ import annotations

from benchmarks.same_records import TIMING_FIELDS, compare


def test_compare_names_each_differing_field_and_missing_record_and_ignores_timings():
    record = {"success": True, "poured_fraction": 0.95, "phase_times": {"tilt": 3.5}, "seed": 0}
    before = {("oracle", 0): dict(record), ("oracle", 1): dict(record, seed=1)}
    after = {("oracle", 0): dict(record, poured_fraction=0.9), ("affordancenet", 0): dict(record)}
    diffs = compare(before, after)
    assert diffs == ["affordancenet seed 0: only after has a record",
                     "oracle seed 0: poured_fraction 0.95 before, 0.9 after",
                     "oracle seed 1: only before has a record"]
    assert compare(before, before) == []
    assert {"wall_time", "ik_time_ms"} <= TIMING_FIELDS and "phase_times" not in TIMING_FIELDS
