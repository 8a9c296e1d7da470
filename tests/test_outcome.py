"""control.outcome: the failure reasons and the records a run leaves."""

from __future__ import annotations

from dataclasses import replace

import pytest

from control import FAILURE_REASONS, FailureReason, SkillResult
from control.outcome import PourPlacement


def test_failure_reasons_are_one_enum_and_records_carry_their_strings():
    from pour.evaluate.jobs import ERROR

    assert ERROR == FailureReason.ERROR.value  # the runner's crash records use the enum's value
    assert FAILURE_REASONS == tuple(r.value for r in FailureReason) and "error" in FAILURE_REASONS
    assert f"{FailureReason.SPILLED}" == str(FailureReason.SPILLED) == "spilled"
    assert SkillResult.failure("grasp_failed").reason is FailureReason.GRASP_FAILED
    with pytest.raises(ValueError):
        SkillResult.failure("grasp_faild")  # a misspelt reason is an error, not a new reason
    from control import PourResult

    record = PourResult(False, failure_reason=FailureReason.IK_INFEASIBLE).to_dict()
    assert type(record["failure_reason"]) is str and record["failure_reason"] == "ik_infeasible"
    assert PourResult(False, failure_reason="spilled").failure_reason is FailureReason.SPILLED
    with pytest.raises(ValueError, match="a success exactly when it names no failure reason"):
        PourResult(True, failure_reason=FailureReason.SPILLED)
    with pytest.raises(ValueError, match="a success exactly when it names no failure reason"):
        PourResult(False)


def test_an_episode_record_is_frozen_and_flattens_its_result():
    import dataclasses

    from control import PourResult
    from pour.record import EpisodeRecord

    result = PourResult(False, 0.5, 0.4, 0.1, FailureReason.SPILLED, "poured 0.50", {"tilt": 3.5}, wall_time=2.0)
    record = EpisodeRecord(7, "cup", "oracle", "train", result, {"bottle": "wine"}, wall_time=9.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        record.seed = 8
    assert (record.success, record.failure_reason, record.poured_fraction) == (False, FailureReason.SPILLED, 0.5)
    for name in ("in_bottle_fraction", "failure_detail", "phase_times", "tracking", "ik_time_ms", "bottle_dropped"):
        assert getattr(record, name) == getattr(result, name), name  # every result field reads through
    flat = record.to_dict()
    assert flat["failure_reason"] == "spilled" and flat["seed"] == 7 and flat["families"] == {"bottle": "wine"}
    assert flat["wall_time"] == 9.0  # the whole episode's, not the controller's
    assert set(flat) >= {"phase_times", "tracking", "ik_time_ms", "detections", "targets", "objects"}
    assert flat["pour_placement"] is None  # no pour planned
    placed = replace(result, pour_placement=PourPlacement(-30.0, 140.0, 0.02)).to_dict()["pour_placement"]
    assert placed == {"yaw_deg": -30.0, "tilt_deg": 140.0, "raise_m": 0.02}
