"""Success-rate regression: a small seeded batch per perception mode must stay within its interval of the
committed baseline (`tests/baselines/success_rates.json`, measured over many seeds with the command it names).

The batch is small for CI, so the test fails only when the two disagree beyond their uncertainty: when the upper
end of the batch's 95% Wilson interval falls below the lower end of the baseline's.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pour.evaluate import EpisodeJob, run_evaluation, wilson_interval
from pour.learned import DEFAULT_WEIGHTS

BASELINE = Path(__file__).parent / "baselines" / "success_rates.json"
CI_SEEDS = {"oracle": [0, 1, 2, 3], "affordancenet": [0, 1, 2, 3]}


@pytest.mark.parametrize("mode", sorted(CI_SEEDS))
def test_success_rate_has_not_regressed(mode, tmp_path):
    baseline = json.loads(BASELINE.read_text())[mode]
    if mode == "affordancenet" and not DEFAULT_WEIGHTS.is_file():
        pytest.fail(f"the shipped weights {DEFAULT_WEIGHTS} are missing; the regression test needs them")
    jobs = [EpisodeJob(seed, mode) for seed in CI_SEEDS[mode]]
    records = run_evaluation(jobs, tmp_path / f"{mode}.jsonl", workers=2, progress=False)
    assert not [r for r in records if r.get("failure_reason") == "error"], records  # no crashed episodes
    successes = sum(bool(r["success"]) for r in records)
    low, high = wilson_interval(successes, len(records))
    base_low, base_high = wilson_interval(round(baseline["success_rate"] * baseline["episodes"]), baseline["episodes"])
    assert high >= base_low, (
        f"{mode}: {successes}/{len(records)} successes (95% interval {low:.2f}-{high:.2f}) is below the baseline "
        f"{baseline['success_rate']:.2f} (interval {base_low:.2f}-{base_high:.2f}) measured with "
        f"`{baseline['command']}`; failures: "
        + "; ".join(f"seed {r['seed']}: {r.get('failure_reason')}" for r in records if not r["success"]))
