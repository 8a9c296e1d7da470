"""The statistical rules (`pour.stats`) on made-up counts whose answers are known: exact binomial sums written out,
McNemar against statsmodels (a second implementation) and hand-computed tails, the bootstrap against cases with a
known interval and against scipy's paired bootstrap."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.stats
from statsmodels.stats.contingency_tables import mcnemar

from pour.stats import (
    binomial_tail,
    contradicts_baseline,
    mcnemar_exact,
    paired_bootstrap,
    tolerated_failures,
    wilson_interval,
)


def test_wilson_interval_matches_its_closed_form():
    # 8/10: centre (0.8 + z^2/20) / (1 + z^2/10), half-width z sqrt(0.016 + z^2/400) / (1 + z^2/10)
    z = 1.959964
    low, high = wilson_interval(8, 10)
    centre, half = (0.8 + z * z / 20) / (1 + z * z / 10), z * math.sqrt(0.016 + z * z / 400) / (1 + z * z / 10)
    assert (low, high) == pytest.approx((centre - half, centre + half))
    assert (low, high) == pytest.approx((0.4902, 0.9433), abs=1e-4)  # the published table value for 8/10
    assert wilson_interval(0, 0) == (0.0, 1.0) and wilson_interval(10, 10)[1] == pytest.approx(1.0)


def test_binomial_tail_on_counts_summed_by_hand():
    assert binomial_tail(6, 6, 0.9) == pytest.approx(1.0) and binomial_tail(0, 3, 0.5) == pytest.approx(0.125)
    assert binomial_tail(4, 6, 0.8) == pytest.approx(1 - 0.8**6 - 6 * 0.2 * 0.8**5)
    assert binomial_tail(2, 12, 0.5) == pytest.approx(79 / 4096)  # (1 + 12 + 66) / 2^12


def test_the_unpaired_rule_against_a_baseline_on_made_up_counts():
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
    assert [tolerated_failures(6, s, 100) for s in (100, 95, 90, 80)] == [1, 2, 3, 4]


def test_mcnemar_exact_on_tables_with_known_p_values():
    # 10 flips against the candidate, 2 for it: P(X <= 2 | 12, 1/2) = 79/4096, doubled for two sides
    t = mcnemar_exact(10, 2)
    assert t.p_two_sided == pytest.approx(158 / 4096) and t.p_worse == pytest.approx(79 / 4096)
    assert t.discordant == 12
    # the reverse split: as improbable two-sided, but the candidate got better
    r = mcnemar_exact(2, 10)
    assert r.p_two_sided == pytest.approx(158 / 4096) and r.p_worse == pytest.approx(1 - 13 / 4096)  # P(X >= 2)
    assert mcnemar_exact(5, 0).p_worse == pytest.approx(1 / 32) and mcnemar_exact(5, 0).p_two_sided == \
        pytest.approx(1 / 16)
    assert mcnemar_exact(4, 0).p_worse == pytest.approx(1 / 16) and 1 / 16 > 0.05  # 4 flips alone never reach 5%
    none = mcnemar_exact(0, 0)
    assert none.p_two_sided == 1.0 and none.p_worse == 1.0
    assert mcnemar_exact(3, 3).p_two_sided == 1.0  # an even split caps at 1
    with pytest.raises(ValueError):
        mcnemar_exact(-1, 2)


def test_mcnemar_exact_agrees_with_statsmodels():
    for worse in range(0, 16):
        for better in range(0, 16):
            table = [[40, worse], [better, 5]]  # rows: base ok / failed, columns: candidate ok / failed
            theirs = mcnemar(table, exact=True)
            assert mcnemar_exact(worse, better).p_two_sided == pytest.approx(theirs.pvalue, abs=1e-12), (worse,
                                                                                                          better)


def test_paired_bootstrap_on_cases_with_a_known_interval():
    base = np.array([1.0, 0.9, 0.8, 1.0, 0.95])
    same = paired_bootstrap(base, base)
    assert (same.mean, same.low, same.high) == (0.0, 0.0, 0.0)
    shifted = paired_bootstrap(base, base - 0.25)  # every pair changes by the same amount: no spread
    assert (shifted.mean, shifted.low, shifted.high) == pytest.approx((-0.25, -0.25, -0.25))
    # one pair in n changes by -1: the resampled mean is -k/n for k ~ Binomial(n, 1/n); its 2.5% and 97.5%
    # quantiles for n = 20 are k = 3 and k = 0
    one = paired_bootstrap(np.ones(20), np.r_[0.0, np.ones(19)], resamples=20000)
    assert one.mean == pytest.approx(-0.05) and one.high == 0.0 and one.low == pytest.approx(-3 / 20)
    # many pairs: close to the normal-theory interval mean +- 1.96 sd / sqrt(n)
    rng = np.random.default_rng(7)
    b = rng.uniform(0.6, 1.0, 400)
    c = b + rng.normal(-0.05, 0.1, 400)
    got = paired_bootstrap(b, c)
    d = c - b
    half = 1.959964 * d.std(ddof=1) / math.sqrt(d.size)
    assert got.mean == pytest.approx(d.mean())
    assert got.low == pytest.approx(d.mean() - half, abs=0.003) and got.high == pytest.approx(d.mean() + half,
                                                                                               abs=0.003)


def test_paired_bootstrap_is_seeded_and_agrees_with_scipy():
    rng = np.random.default_rng(3)
    b = rng.uniform(0.0, 1.0, 60)
    c = np.clip(b + rng.normal(-0.1, 0.2, 60), 0, 1)
    first, again = paired_bootstrap(b, c, seed=11), paired_bootstrap(b, c, seed=11)
    assert first == again and paired_bootstrap(b, c, seed=12) != first
    theirs = scipy.stats.bootstrap((b, c), lambda x, y: np.mean(y - x), paired=True, vectorized=False,
                                   method="percentile", n_resamples=10000, random_state=np.random.default_rng(5))
    ci = theirs.confidence_interval
    assert first.low == pytest.approx(ci.low, abs=0.006) and first.high == pytest.approx(ci.high, abs=0.006)
    with pytest.raises(ValueError):
        paired_bootstrap([1.0, 2.0], [1.0])
    assert math.isnan(paired_bootstrap([], []).mean)
