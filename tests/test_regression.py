"""Success-rate regression: a small batch of fresh seeds per object family set and perception mode against the
committed baselines (`tests/baselines/success_rates.json`, 100 seeded episodes each, measured with the commands
it names).

Batches: every (family set, mode) of the baseline file's `ci` list: the learned mode on `train` and both modes
on `novel` (the mesh families; the file's `primitives` entry keeps the primitive shapes' baseline for reference).
Seeds: 100000-100005 in each. They lie outside the baselines' samples (seeds 8400-8499 for the CI batches; the
primitives' and earlier baselines, kept in the file for reference, used 1000-1099 to 5000-5099) and outside every
range used in development, so
each batch is an independent sample that no tuning has seen.

Decision rule (`pour.stats.contradicts_baseline`, the one implementation of the unpaired rule; two evaluations
on the same seeds are compared pairwise instead, by `pour.compare`'s McNemar test): a batch fails when its success
count would be improbable, below 5% (exact one-sided binomial tail), for a system whose success rate is the lower
end of the baseline's 95% Wilson interval. How many failures in 6 episodes that tolerates depends on the baseline
(`tolerated_failures`); `test_every_committed_baseline_tolerates_a_failure_in_a_batch` computes it for every
committed baseline, and the failure message of a batch names it. A coarse alarm, sized for CI time: 18 episodes, 2 workers.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pour.evaluate import EpisodeJob, run_evaluation
from pour.learned import DEFAULT_WEIGHTS
from pour.stats import SIGNIFICANCE, binomial_tail, contradicts_baseline, tolerated_failures, wilson_interval

BASELINE = Path(__file__).parent / "baselines" / "success_rates.json"
CI_BATCHES = tuple((b["objects"], b["perception"]) for b in json.loads(BASELINE.read_text())["ci"])
CI_SETS = tuple(dict.fromkeys(family_set for family_set, _ in CI_BATCHES))
CI_SEEDS = tuple(range(100000, 100006))


def _baseline(family_set: str, mode: str) -> tuple[int, int]:
    """(successes, episodes) of the committed baseline of `mode` on `family_set`."""
    entry = json.loads(BASELINE.read_text())[family_set][mode]
    return int(entry["successes"]), int(entry["episodes"])


def test_every_committed_baseline_tolerates_a_failure_in_a_batch():
    """The rule itself is tested on made-up counts in tests/test_stats.py; here, on the committed baselines."""
    # every committed baseline the batches run against: 100 episodes, and at least one tolerated failure in 6
    assert {"train", "novel"} <= set(CI_SETS)
    for family_set, mode in CI_BATCHES:
        successes, episodes = _baseline(family_set, mode)
        assert episodes == 100 and 1 <= tolerated_failures(len(CI_SEEDS), successes, episodes) <= 3
    # seeds 1000-1099, 2000-2099, ... 8000-8099, then every block of 100 up to 8899 (evaluations while developing)
    development_seeds = {s for first in (*range(1000, 9000, 1000), *range(8100, 8900, 100))
                         for s in range(first, first + 100)}
    assert not set(CI_SEEDS) & development_seeds


@pytest.fixture(scope="module")
def batch(tmp_path_factory) -> list[dict]:
    """The outcome records of every CI seed in every set and mode (the learned ones only when the weights
    exist)."""
    jobs = [EpisodeJob(seed, mode, objects=family_set) for family_set, mode in CI_BATCHES
            if mode != "affordancenet" or DEFAULT_WEIGHTS.is_file() for seed in CI_SEEDS]
    # one results file per set: a results file holds one run (its identity names the family set)
    records = []
    for family_set in CI_SETS:
        path = tmp_path_factory.mktemp(f"regression_{family_set}") / "batch.jsonl"
        records += run_evaluation([j for j in jobs if j.objects == family_set], path, workers=2, progress=False)
    return records


@pytest.mark.slow
@pytest.mark.parametrize("family_set,mode", CI_BATCHES, ids=[f"{s}-{m}" for s, m in CI_BATCHES])
def test_success_rate_has_not_regressed(family_set, mode, batch):
    if mode == "affordancenet" and not DEFAULT_WEIGHTS.is_file():
        pytest.fail(f"the shipped weights {DEFAULT_WEIGHTS} are missing; the regression test needs them")
    records = [r for r in batch if r["perception"] == mode and r["objects"] == family_set]
    assert sorted(r["seed"] for r in records) == list(CI_SEEDS)
    assert not [r for r in records if r.get("failure_reason") == "error"], records  # no crashed episodes
    successes = sum(bool(r["success"]) for r in records)
    base_successes, base_episodes = _baseline(family_set, mode)
    base_low = wilson_interval(base_successes, base_episodes)[0]
    assert not contradicts_baseline(successes, len(records), base_successes, base_episodes), (
        f"{family_set} {mode}: {successes}/{len(records)} successes has probability "
        f"{binomial_tail(successes, len(records), base_low):.4f} (< {SIGNIFICANCE}) at the lower end "
        f"{base_low:.3f} of the baseline {base_successes}/{base_episodes}; this batch tolerates "
        f"{tolerated_failures(len(records), base_successes, base_episodes)} failure(s); failures: "
        + "; ".join(f"seed {r['seed']}: {r.get('failure_reason')} ({r.get('failure_detail')})"
                    for r in records if not r["success"]))
