"""Success-rate regression: a small batch of fresh seeds per perception mode against the committed baseline
(`tests/baselines/success_rates.json`, seeds 0-199, measured with the command it names).

Seeds: 100000-100005 for both modes. They lie outside the baseline's sample and outside every range used in
development (seeds 0-199 for evaluation, the low seeds in the other tests), so the batch is an independent sample
and no tuning has seen it.

Decision rule (`contradicts_baseline`): the batch fails when its success count would be improbable, below 5%
(exact one-sided binomial tail), for a system whose success rate is the lower end of the baseline's 95% Wilson
interval (oracle 198/200: 0.964; affordancenet 200/200: 0.981). With 6 episodes per mode that tolerates one
failure in either mode and fails at two (tail probability of 4/6: 1.7% oracle, 0.5% affordancenet; of 5/6: 20%
and 11%). A system as good as the oracle baseline (99%) fails the check with probability 0.15%; one that
dropped to 80% success fails it with probability 34%, to 60% with 77%: a coarse alarm, sized for CI time.
`test_the_decision_rule_on_made_up_counts` checks these figures against the committed baseline, so this
docstring stays true. (The rule before compared Wilson intervals; at 6 episodes Wilson's upper end for 5/6 is
0.970 where the exact one is 0.996, so a single learned failure in 9 or fewer episodes counted as a regression.)
One process pool runs all 12 episodes (2 workers).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from pour.evaluate import EpisodeJob, run_evaluation, wilson_interval
from pour.learned import DEFAULT_WEIGHTS

BASELINE = Path(__file__).parent / "baselines" / "success_rates.json"
MODES = ("oracle", "affordancenet")
CI_SEEDS = tuple(range(100000, 100006))
TOLERATED_FAILURES = 1  # what the rule implies for len(CI_SEEDS) episodes and either committed baseline
SIGNIFICANCE = 0.05


def binomial_tail(successes: int, episodes: int, rate: float) -> float:
    """P(at most `successes` successes in `episodes` independent episodes of success probability `rate`)."""
    return sum(math.comb(episodes, k) * rate**k * (1 - rate) ** (episodes - k) for k in range(successes + 1))


def contradicts_baseline(successes: int, episodes: int, base_successes: int, base_episodes: int,
                         significance: float = SIGNIFICANCE) -> bool:
    """True when `successes` of `episodes` is too few for the baseline: less likely than `significance` for a
    system whose success rate is the lower end of the baseline's 95% Wilson interval."""
    base_low = wilson_interval(base_successes, base_episodes)[0]
    return binomial_tail(successes, episodes, base_low) < significance


def tolerated_failures(episodes: int, base_successes: int, base_episodes: int) -> int:
    """The most failures in `episodes` that `contradicts_baseline` lets pass."""
    return max(episodes - s for s in range(episodes + 1)
               if not contradicts_baseline(s, episodes, base_successes, base_episodes))


def _baseline(mode: str) -> tuple[int, int]:
    """(successes, episodes) of the committed baseline of `mode`."""
    entry = json.loads(BASELINE.read_text())[mode]
    return round(entry["success_rate"] * entry["episodes"]), entry["episodes"]


def test_the_decision_rule_on_made_up_counts():
    assert binomial_tail(6, 6, 0.9) == pytest.approx(1.0) and binomial_tail(0, 3, 0.5) == pytest.approx(0.125)
    assert binomial_tail(4, 6, 0.8) == pytest.approx(1 - 0.8**6 - 6 * 0.2 * 0.8**5)
    for base in ((198, 200), (200, 200)):
        assert not contradicts_baseline(6, 6, *base) and not contradicts_baseline(5, 6, *base)
        assert contradicts_baseline(4, 6, *base) and contradicts_baseline(0, 6, *base)
    assert not contradicts_baseline(0, 0, 198, 200)  # no episodes say nothing
    assert not contradicts_baseline(960, 1000, 198, 200) and contradicts_baseline(940, 1000, 198, 200)
    assert contradicts_baseline(40, 50, 198, 200) and not contradicts_baseline(40, 50, 160, 200)
    for n in range(1, 25):  # more successes never turn a passing batch into a failing one
        verdicts = [contradicts_baseline(s, n, 198, 200) for s in range(n + 1)]
        assert verdicts == sorted(verdicts, reverse=True)
    assert [tolerated_failures(n, 198, 200) for n in (4, 6, 10, 20, 30)] == [1, 1, 1, 2, 3]
    # the module docstring's figures, for the committed baselines and this batch size
    assert _baseline("oracle") == (198, 200) and _baseline("affordancenet") == (200, 200)
    for mode in MODES:
        assert tolerated_failures(len(CI_SEEDS), *_baseline(mode)) == TOLERATED_FAILURES, mode
    low = {mode: wilson_interval(*_baseline(mode))[0] for mode in MODES}
    assert [round(binomial_tail(4, 6, low[m]), 3) for m in MODES] == [0.017, 0.005]
    assert [round(binomial_tail(5, 6, low[m]), 2) for m in MODES] == [0.20, 0.11]
    # how often the check fails (4 or fewer successes) for a system of each true success rate
    assert [round(binomial_tail(4, 6, rate), 4) for rate in (0.99, 0.8, 0.6)] == [0.0015, 0.3446, 0.7667]
    assert not set(CI_SEEDS) & set(range(200))  # outside the baseline's sample


@pytest.fixture(scope="module")
def batch(tmp_path_factory) -> list[dict]:
    """The outcome records of every CI seed in every mode (the learned ones only when the weights exist)."""
    modes = [m for m in MODES if m != "affordancenet" or DEFAULT_WEIGHTS.is_file()]
    jobs = [EpisodeJob(seed, mode) for mode in modes for seed in CI_SEEDS]
    return run_evaluation(jobs, tmp_path_factory.mktemp("regression") / "batch.jsonl", workers=2, progress=False)


@pytest.mark.slow
@pytest.mark.parametrize("mode", MODES)
def test_success_rate_has_not_regressed(mode, batch):
    if mode == "affordancenet" and not DEFAULT_WEIGHTS.is_file():
        pytest.fail(f"the shipped weights {DEFAULT_WEIGHTS} are missing; the regression test needs them")
    records = [r for r in batch if r["perception"] == mode]
    assert sorted(r["seed"] for r in records) == list(CI_SEEDS)
    assert not [r for r in records if r.get("failure_reason") == "error"], records  # no crashed episodes
    successes = sum(bool(r["success"]) for r in records)
    base_successes, base_episodes = _baseline(mode)
    base_low = wilson_interval(base_successes, base_episodes)[0]
    assert not contradicts_baseline(successes, len(records), base_successes, base_episodes), (
        f"{mode}: {successes}/{len(records)} successes has probability "
        f"{binomial_tail(successes, len(records), base_low):.4f} (< {SIGNIFICANCE}) at the lower end "
        f"{base_low:.3f} of the baseline {base_successes}/{base_episodes}; this batch tolerates "
        f"{TOLERATED_FAILURES} failure(s); failures: "
        + "; ".join(f"seed {r['seed']}: {r.get('failure_reason')} ({r.get('failure_detail')})"
                    for r in records if not r["success"]))
