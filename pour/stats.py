"""The statistical rules that decide whether success rates got worse, one implementation of each.

- `wilson_interval`: the 95% interval of one success rate (reports, plots);
- `binomial_tail`, `contradicts_baseline`, `tolerated_failures`: fresh, unpaired seeds against a committed
  baseline's counts (the test suite's regression batches), where only the counts can be compared;
- `mcnemar_exact`: two evaluations on the same seeds, where only the seeds whose outcome flipped carry
  information (`pour.compare`);
- `paired_bootstrap`: the change in a per-episode quantity (the poured fraction) over paired seeds, with a
  percentile interval from resampling the pairs.

Pure functions of counts and arrays: no simulator, no files.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

SIGNIFICANCE = 0.05
Z_95 = 1.959964  # the standard normal's 97.5% quantile


def wilson_interval(successes: int, n: int, z: float = Z_95) -> tuple[float, float]:
    """95% Wilson score interval of a binomial proportion ((0, 1) when `n` is 0)."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def binomial_tail(successes: int, episodes: int, rate: float) -> float:
    """P(at most `successes` successes in `episodes` independent episodes of success probability `rate`)."""
    return min(1.0, sum(math.comb(episodes, k) * rate**k * (1 - rate) ** (episodes - k)
                        for k in range(successes + 1)))


def contradicts_baseline(successes: int, episodes: int, base_successes: int, base_episodes: int,
                         significance: float = SIGNIFICANCE) -> bool:
    """True when `successes` of `episodes` fresh (unpaired) episodes is too few for the baseline: less likely than
    `significance` for a system whose success rate is the lower end of the baseline's 95% Wilson interval."""
    base_low = wilson_interval(base_successes, base_episodes)[0]
    return binomial_tail(successes, episodes, base_low) < significance


def tolerated_failures(episodes: int, base_successes: int, base_episodes: int,
                       significance: float = SIGNIFICANCE) -> int:
    """The most failures in `episodes` that `contradicts_baseline` lets pass."""
    return max(episodes - s for s in range(episodes + 1)
               if not contradicts_baseline(s, episodes, base_successes, base_episodes, significance))


@dataclass(frozen=True)
class McNemar:
    """The exact McNemar test on paired outcomes. `worse`: pairs the baseline won and the candidate lost;
    `better`: the reverse. `p_two_sided`: the chance of a split at least this uneven either way, `p_worse`: of at
    least `worse` of the flips going against the candidate, both when a flip is equally likely either way."""

    worse: int
    better: int
    p_two_sided: float
    p_worse: float

    @property
    def discordant(self) -> int:
        return self.worse + self.better


def mcnemar_exact(worse: int, better: int) -> McNemar:
    """Exact (binomial) McNemar test: under no change each of the `worse + better` discordant pairs flips either
    way with probability 1/2. No discordant pairs give p = 1 both ways."""
    if worse < 0 or better < 0:
        raise ValueError(f"discordant counts must be >= 0, got {worse} and {better}")
    n = worse + better
    two_sided = min(1.0, 2.0 * binomial_tail(min(worse, better), n, 0.5))
    return McNemar(worse, better, two_sided, binomial_tail(better, n, 0.5))


@dataclass(frozen=True)
class PairedChange:
    """mean(candidate - base) over `pairs` pairs, and its percentile bootstrap interval at `confidence`."""

    mean: float
    low: float
    high: float
    pairs: int
    confidence: float


def paired_bootstrap(base: np.ndarray | list[float], candidate: np.ndarray | list[float], resamples: int = 10000,
                     seed: int = 0, confidence: float = 0.95) -> PairedChange:
    """The change in the mean from `base` to `candidate` (same length, element i of each from the same seed),
    with a percentile interval from `resamples` resamplings of the pairs (with replacement), drawn from
    `numpy.random.default_rng(seed)`: the same inputs give the same interval. No pairs give NaN."""
    diff = np.asarray(candidate, dtype=float) - np.asarray(base, dtype=float)
    if diff.ndim != 1 or np.shape(base) != np.shape(candidate):
        raise ValueError(f"base and candidate must be 1-D and paired, got shapes {np.shape(base)} and "
                         f"{np.shape(candidate)}")
    n = diff.size
    if n == 0:
        return PairedChange(float("nan"), float("nan"), float("nan"), 0, confidence)
    rng = np.random.default_rng(seed)
    means = np.empty(resamples)
    chunk = max(1, 2_000_000 // n)  # resample in blocks of ~2M draws, whatever the number of pairs
    for start in range(0, resamples, chunk):
        stop = min(resamples, start + chunk)
        means[start:stop] = diff[rng.integers(0, n, size=(stop - start, n))].mean(axis=1)
    tail = 100 * (1 - confidence) / 2
    low, high = np.percentile(means, [tail, 100 - tail])
    return PairedChange(float(diff.mean()), float(low), float(high), n, confidence)
