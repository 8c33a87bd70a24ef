"""Bootstrap intervals, paired tests, Holm's correction, shared ranks and performance
profiles, against known cases and scipy.stats."""

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from roadbench.bench.reporting.profiles import error_ratios, pareto_front, performance_profile
from roadbench.bench.reporting.statistics import (
    bootstrap_indices,
    bootstrap_interval,
    condition_of,
    holm,
    paired_test,
    pairwise,
    shared_ranks,
)


def _coverage(draw, clusters, reps, n_boot=1000, seed=0):
    """Fraction of ``reps`` samples whose 95 % interval of the median covers 0."""
    rng = np.random.default_rng(seed)
    idx = bootstrap_indices(clusters, n_boot, seed=1)
    hits = 0
    for _ in range(reps):
        lo, hi = bootstrap_interval(draw(rng), idx)
        hits += lo <= 0.0 <= hi
    return hits / reps


def test_bootstrap_interval_of_a_normal_median_covers_95_percent():
    """Percentile interval of the median of N(0, 1) samples (n = 101): the share of 400
    samples whose interval holds the true median 0 is consistent with 95 % (binomial
    test, scipy.stats)."""
    n, reps = 101, 400
    cov = _coverage(lambda rng: rng.standard_normal(n), [str(i) for i in range(n)], reps)
    assert stats.binomtest(round(cov * reps), reps, 0.95).pvalue > 1e-3, cov
    assert 0.90 <= cov <= 0.99


def test_two_level_bootstrap_accounts_for_correlated_seeds():
    """Two seeds per condition sharing the condition's effect: resampling the seeds as if
    independent undercovers; resampling conditions, then seeds within them, does not."""
    k, reps = 50, 300
    labels = [f"c{i}" for i in range(k) for _ in range(2)]

    def draw(rng):
        return np.repeat(rng.standard_normal(k), 2) + 0.1 * rng.standard_normal(2 * k)

    naive = _coverage(draw, [str(i) for i in range(2 * k)], reps)
    nested = _coverage(draw, labels, reps)
    assert nested >= 0.92 and naive < 0.90, (naive, nested)


def test_bootstrap_is_reproducible_and_clusters_come_from_ids():
    ids = ["A-v15-n10-u8-s0", "A-v15-n10-u8-s1", "B-v5-n0-u5-s0"]
    assert [condition_of(i) for i in ids] == ["A-v15-n10-u8", "A-v15-n10-u8", "B-v5-n0-u5"]
    a = bootstrap_indices([condition_of(i) for i in ids], 50, seed=3)
    b = bootstrap_indices([condition_of(i) for i in ids], 50, seed=3)
    np.testing.assert_array_equal(a, b)
    # unequal clusters: padded with the missing index, never a wrong item
    assert a.max() <= len(ids) and a.min() >= 0
    lo, hi = bootstrap_interval(np.array([1.0, 2.0, 3.0]), a)
    assert 1.0 <= lo <= hi <= 3.0
    assert all(np.isnan(bootstrap_interval(np.array([np.nan, 1.0, np.nan]), a)))


def test_paired_test_matches_scipy_when_one_method_is_better_by_construction():
    """b = a × 1.3 × noise: Wilcoxon on the log ratios equals scipy.stats.wilcoxon's, is
    significant, and names a as the better one."""
    rng = np.random.default_rng(7)
    a = rng.lognormal(-3.0, 0.5, 40)
    b = a * 1.3 * rng.lognormal(0.0, 0.2, 40)
    t = paired_test(a, b, ("a", "b"), margin=0.0)
    ref = stats.wilcoxon(np.log(a) - np.log(b))
    assert t.p == pytest.approx(ref.pvalue, rel=1e-12)
    assert t.p < 1e-3 and t.lead == -1 and t.wins > t.losses
    assert t.ratio == pytest.approx(np.median(a / b))
    full = pairwise(pd.DataFrame({"a": a, "b": b}))
    assert full[0].significant() and full[0].verdict() == "a better"


def test_paired_test_ties_within_the_margin_are_split_like_scipy_zsplit():
    rng = np.random.default_rng(1)
    a = rng.lognormal(-3.0, 0.5, 30)
    b = a.copy()
    b[:10] *= 1.2   # a clearly better on 10
    b[10:20] *= 1.004  # within the 1 % margin: ties
    b[20:] *= 0.95  # b better on 10, by less
    t = paired_test(a, b, margin=0.01)
    d = np.log(a) - np.log(b)
    d[10:20] = 0.0
    assert (t.wins, t.ties, t.losses) == (10, 10, 10)
    assert t.p == pytest.approx(stats.wilcoxon(d, zero_method="zsplit").pvalue, rel=1e-12)
    # identical within the margin everywhere: no evidence at all
    assert paired_test(a, a * 1.001).p == 1.0


def test_failures_count_as_worse_than_any_success():
    a = np.array([0.1, 0.2, np.nan, 0.3, np.nan])
    b = np.array([0.1, np.nan, 0.5, 0.3, np.nan])
    t = paired_test(a, b)
    assert (t.wins, t.ties, t.losses) == (1, 3, 1)


def test_holm_step_down():
    """Holm (1979): sorted p_(i) × (m − i + 1), made monotone; NaN left out."""
    p = [0.01, 0.04, 0.03, 0.005, np.nan]
    expected = [0.03, 0.06, 0.06, 0.02, np.nan]
    np.testing.assert_allclose(holm(p), expected, equal_nan=True)
    # every adjusted p at least the raw one and at most 1
    rng = np.random.default_rng(0)
    q = rng.uniform(size=20)
    adj = holm(q)
    assert np.all(adj >= q) and np.all(adj <= 1)


def test_shared_ranks_group_the_indistinguishable():
    from roadbench.bench.reporting.statistics import PairedTest

    def t(a, b, p):
        return PairedTest(a, b, 10, 0, 0, 0, 1.0, p, p_holm=p)

    tests = [t("w", "x", 0.001), t("w", "y", 0.001), t("w", "z", 0.001),
             t("x", "y", 0.5), t("x", "z", 0.001), t("y", "z", 0.3)]
    # y ties x, z ties y but not x: z starts a new group at its own position
    assert shared_ranks(["w", "x", "y", "z"], tests) == {"w": 1, "x": 2, "y": 2, "z": 4}


def test_performance_profile_known_steps():
    """A is best everywhere; B is 2× worse on half the scenarios, 4× on the rest, and
    fails on one: ρ_A(1) = 1, ρ_B jumps at τ = 2 and 4 and never reaches 1."""
    a = np.full(8, 0.01)
    b = a * np.array([2, 2, 2, 2, 4, 4, 4, np.nan])
    e = pd.DataFrame({"A": a, "B": b})
    prof = performance_profile(e, taus=np.array([1.0, 1.9, 2.0, 3.9, 4.0, 100.0]))
    np.testing.assert_allclose(prof["A"], 1.0)
    np.testing.assert_allclose(prof["B"], [0, 0, 4 / 8, 4 / 8, 7 / 8, 7 / 8])
    r = error_ratios(e)
    assert np.isinf(r["B"].iloc[-1])
    # relative to an anchor that is itself beaten: ratios below 1 are kept
    rel = error_ratios(e.assign(ref=0.02), relative_to="ref")
    np.testing.assert_allclose(rel["A"], 0.5)


def test_pareto_front_matches_brute_force():
    rng = np.random.default_rng(3)
    cost = pd.Series(rng.uniform(size=30), index=[f"e{i}" for i in range(30)])
    err = pd.Series(rng.uniform(size=30), index=cost.index)
    front = set(pareto_front(cost, err))
    brute = {i for i in cost.index
             if not any(cost[j] <= cost[i] and err[j] <= err[i] and
                        (cost[j] < cost[i] or err[j] < err[i]) for j in cost.index)}
    assert front == brute and front
