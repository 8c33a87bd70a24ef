"""Uncertainty and significance for the leaderboard: bootstrap intervals over scenarios
(and over seeds within a condition) and paired Wilcoxon signed-rank comparisons with
Holm's correction (Demšar 2006; ties split evenly between the two sides).

Everything here is a function of the result rows alone: the bootstrap draws come from
``numpy.random.default_rng(seed)`` with the seed written on the page, so a page is
reproduced bit for bit from its store.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

__all__ = [
    "condition_of",
    "bootstrap_indices",
    "bootstrap_interval",
    "PairedTest",
    "paired_test",
    "holm",
    "pairwise",
    "shared_ranks",
    "smallest_p",
    "can_separate",
    "N_BOOT",
    "SEED",
    "MARGIN",
    "ALPHA",
]

#: Bootstrap resamples, their seed, the practical-equivalence margin (relative), the level.
N_BOOT = 2000
SEED = 0
#: Two nRMSEs within 1 % of each other are a tie: 1 % is the tolerance the simulator's
#: coupling iteration converges to, so smaller differences are below what the benchmark
#: resolves (COCO likewise compares at a target precision, not at machine precision).
MARGIN = 0.01
ALPHA = 0.05

_SEED_PART = re.compile(r"-s\d+(?=$|-)")


def condition_of(scenario: str) -> str:
    """The scenario id without its seed part (``A-v15-n10-u8-s1`` → ``A-v15-n10-u8``):
    the condition whose seeds the bootstrap resamples within."""
    return _SEED_PART.sub("", str(scenario))


def bootstrap_indices(clusters: Sequence[str], n_boot: int = N_BOOT,
                      seed: int = SEED) -> np.ndarray:
    """Two-level bootstrap resamples of items grouped in ``clusters`` (one label per item).

    Each resample draws as many clusters as there are, with replacement, then within each
    drawn cluster as many of its items as it has, with replacement (with one item per
    cluster this is the ordinary bootstrap over items). Returns an int array
    (``n_boot``, width) of item indices; when clusters differ in size a resample can be
    shorter than ``width`` and is padded with the index ``n_items``, which
    :func:`bootstrap_interval` reads as a missing value."""
    labels = list(clusters)
    n = len(labels)
    rng = np.random.default_rng(seed)
    if n == 0:
        return np.zeros((n_boot, 0), dtype=int)
    codes, uniques = pd.factorize(pd.Index(labels))
    members = [np.flatnonzero(codes == c) for c in range(len(uniques))]
    sizes = np.array([len(m) for m in members])
    if np.all(sizes == 1):
        return rng.integers(0, n, size=(n_boot, n))
    k = len(members)
    if np.all(sizes == sizes[0]):  # equal clusters (every condition has its seeds): vectorised
        table = np.stack(members)
        picks = rng.integers(0, k, size=(n_boot, k))
        within = rng.integers(0, sizes[0], size=(n_boot, k, sizes[0]))
        return table[picks[:, :, None], within].reshape(n_boot, -1)
    rows = []
    for _ in range(n_boot):
        picks = rng.integers(0, k, size=k)
        rows.append(np.concatenate([members[c][rng.integers(0, sizes[c], size=sizes[c])]
                                    for c in picks]))
    width = max(len(r) for r in rows)
    out = np.full((n_boot, width), n, dtype=int)
    for b, r in enumerate(rows):
        out[b, :len(r)] = r
    return out


def bootstrap_interval(values: np.ndarray, indices: np.ndarray,
                       stat: Callable[[np.ndarray], np.ndarray] | None = None,
                       level: float = 0.95) -> tuple[float, float]:
    """Percentile bootstrap interval ``(low, high)`` of ``stat`` (default: the median,
    ignoring NaN) of ``values`` over the resamples ``indices`` (from
    :func:`bootstrap_indices`). NaN entries are missing items; returns ``(nan, nan)`` when
    fewer than two values are finite."""
    values = np.asarray(values, float)
    if np.isfinite(values).sum() < 2 or indices.size == 0 or indices.max() > len(values):
        return math.nan, math.nan
    values = np.append(values, np.nan)  # the padding index of unequal clusters
    if stat is None:
        def stat(a: np.ndarray) -> np.ndarray:
            return _nanmedian_rows(a)
    boot = stat(values[indices])
    boot = boot[np.isfinite(boot)]
    if len(boot) == 0:
        return math.nan, math.nan
    a = 100.0 * (1.0 - level) / 2.0
    lo, hi = np.percentile(boot, [a, 100.0 - a])
    return float(lo), float(hi)


def _nanmedian_rows(a: np.ndarray) -> np.ndarray:
    """Row-wise median ignoring NaN (NaN for an all-NaN row, without a warning)."""
    out = np.full(a.shape[0], np.nan)
    ok = np.isfinite(a).any(axis=1)
    if ok.any():
        out[ok] = np.nanmedian(a[ok], axis=1)
    return out


@dataclass(frozen=True)
class PairedTest:
    """A paired comparison of estimators ``a`` and ``b`` on their shared scenarios.

    ``wins``/``ties``/``losses`` count scenarios where ``a``'s error is lower by more than
    the margin / within it / higher; ``ratio`` is the median of ``a``/``b`` errors;
    ``lead`` the sign of the signed-rank sum of log(a/b) (−1: ``a`` has the lower errors);
    ``p`` the two-sided Wilcoxon signed-rank p-value (ties split evenly), ``p_holm`` after
    Holm's correction over the whole table (NaN until :func:`pairwise` fills it)."""

    a: str
    b: str
    n: int
    wins: int
    ties: int
    losses: int
    ratio: float
    p: float
    p_holm: float = math.nan
    lead: int = 0

    def significant(self, alpha: float = ALPHA) -> bool:
        """True if the Holm-adjusted p-value is below ``alpha``."""
        return bool(np.isfinite(self.p_holm) and self.p_holm < alpha)

    def verdict(self, alpha: float = ALPHA) -> str:
        """``"a better"``, ``"b better"`` or ``"not significant"`` in words."""
        if not self.significant(alpha):
            return "not significant"
        return f"{self.a} better" if self.lead < 0 else f"{self.b} better"


def log_ratios(a: np.ndarray, b: np.ndarray, margin: float = MARGIN) -> np.ndarray:
    """``log(a / b)`` per paired item, 0 where the two are within ``margin`` (relative).
    A non-finite error (a failure) is worse than any finite one: its log ratio is larger
    in magnitude than every finite one; two failures tie."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    fa, fb = ~np.isfinite(a) | (a <= 0), ~np.isfinite(b) | (b <= 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.log(np.where(fa, 1.0, a)) - np.log(np.where(fb, 1.0, b))
    both = ~fa & ~fb
    d[~both] = 0.0
    big = 1.0 + (float(np.max(np.abs(d[both]))) if both.any() else 0.0)
    d[fa & ~fb] = big
    d[fb & ~fa] = -big
    d[np.abs(d) < math.log1p(margin)] = 0.0
    return d


def paired_test(a: np.ndarray, b: np.ndarray, names: tuple[str, str] = ("a", "b"),
                margin: float = MARGIN) -> PairedTest:
    """Wilcoxon signed-rank test of paired errors ``a`` and ``b`` (lower is better; NaN or
    inf = a failure) on their log ratios, differences within ``margin`` counted as ties and
    split evenly between the signs (``zero_method="zsplit"``). Returns a
    :class:`PairedTest` (p = 1 when every pair ties; NaN with no pairs)."""
    from scipy import stats

    d = log_ratios(a, b, margin)
    n = len(d)
    wins, losses = int((d < 0).sum()), int((d > 0).sum())
    fin = np.isfinite(np.asarray(a, float)) & np.isfinite(np.asarray(b, float))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = float(np.median(np.asarray(a, float)[fin] / np.asarray(b, float)[fin])) \
            if fin.any() else math.nan
    if n == 0:
        p = math.nan
    elif wins + losses == 0:
        p = 1.0
    else:
        p = float(stats.wilcoxon(d, zero_method="zsplit").pvalue)
    nz = d[d != 0]
    lead = int(np.sign(np.sum(np.sign(nz) * stats.rankdata(np.abs(nz))))) if len(nz) else 0
    return PairedTest(names[0], names[1], n, wins, n - wins - losses, losses, ratio, p,
                      lead=lead)


def holm(p: Sequence[float]) -> np.ndarray:
    """Holm's step-down adjusted p-values (NaN stays NaN and is not counted)."""
    p = np.asarray(p, float)
    out = np.full(p.shape, np.nan)
    ok = np.flatnonzero(np.isfinite(p))
    m = len(ok)
    order = ok[np.argsort(p[ok], kind="stable")]
    running = 0.0
    for i, j in enumerate(order):
        running = max(running, min(1.0, (m - i) * p[j]))
        out[j] = running
    return out


def pairwise(errors: pd.DataFrame, present: pd.DataFrame | None = None,
             margin: float = MARGIN) -> list[PairedTest]:
    """Paired tests of every pair of columns of ``errors`` (scenarios × estimators, lower
    is better, NaN = a failure), each on the scenarios both have a row for (``present``,
    a boolean frame like ``errors``; default: every scenario), Holm-corrected over all
    pairs. Returns the :class:`PairedTest` of each pair, in column order."""
    names = list(errors.columns)
    tests = []
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            mask = (present[a] & present[b]).to_numpy() if present is not None else \
                np.ones(len(errors), bool)
            tests.append(paired_test(errors[a].to_numpy()[mask], errors[b].to_numpy()[mask],
                                     (a, b), margin))
    adj = holm([t.p for t in tests])
    return [PairedTest(**{**t.__dict__, "p_holm": float(q)}) for t, q in zip(tests, adj,
                                                                             strict=True)]


def shared_ranks(order: Sequence[str], tests: Sequence[PairedTest],
                 alpha: float = ALPHA) -> dict[str, int]:
    """Competition ranks (1, 1, 3, …) of ``order`` (best first): walking down the order,
    an estimator joins the current group, taking its rank, when its difference from every
    member of the group is not significant (Holm-adjusted p ≥ ``alpha``), and starts a new
    group at its own position otherwise. Returns ``{name: rank}``."""
    sig = {}
    for t in tests:
        sig[(t.a, t.b)] = sig[(t.b, t.a)] = t.significant(alpha)
    ranks: dict[str, int] = {}
    group: list[str] = []
    rank = 0
    for pos, name in enumerate(order, start=1):
        if not group or any(sig.get((m, name), True) for m in group):
            group, rank = [], pos
        group.append(name)
        ranks[name] = rank
    return ranks


def smallest_p(n: int) -> float:
    """The smallest two-sided p-value :func:`paired_test` can give on ``n`` paired
    scenarios: every log ratio of one sign, either all distinct (scipy's exact null
    distribution) or all tied (every scenario a failure of one side, where scipy may use
    the tie-corrected normal approximation); the lower of the two, from
    ``scipy.stats.wilcoxon`` itself. NaN for ``n`` < 1."""
    from scipy import stats

    if n < 1:
        return math.nan
    distinct = stats.wilcoxon(np.arange(1.0, n + 1.0), zero_method="zsplit").pvalue
    tied = stats.wilcoxon(np.ones(n), zero_method="zsplit").pvalue
    return float(min(distinct, tied))


def can_separate(tests: Sequence[PairedTest], alpha: float = ALPHA) -> bool:
    """Whether any pair of ``tests`` could come out significant whatever the errors: the
    smallest Holm-adjusted p-value is the smallest raw one times the number of tests, so
    no pair can when ``min(smallest_p(n)) × m ≥ alpha`` (e.g. five scenarios: 0.0625 even
    for a single pair)."""
    ns = [t.n for t in tests if np.isfinite(t.p)]
    if not ns:
        return False
    return min(smallest_p(n) for n in set(ns)) * len(ns) < alpha
