"""Performance profiles (Dolan and Moré 2002) and the accuracy-vs-CPU-time Pareto front.

A performance profile of estimator s is ρ_s(τ) = the fraction of scenarios whose error
ratio r_{p,s} = e_{p,s} / min_s e_{p,s} is at most τ: ρ_s(1) is how often s is the best,
ρ_s(τ → ∞) how often it succeeds at all. With ``relative_to`` an anchor (the reference,
or an oracle), the ratio is taken to that anchor's error instead of the best one's.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

__all__ = ["error_ratios", "performance_profile", "pareto_front"]


def error_ratios(errors: pd.DataFrame, relative_to: str | None = None) -> pd.DataFrame:
    """Ratios r_{p,s} of ``errors`` (scenarios × estimators, lower is better, NaN = failed)
    to the best finite error of each scenario (or to column ``relative_to``, which is then
    dropped). A failure's ratio is ``inf``; a scenario with no finite reference error is
    dropped. Returns a frame like ``errors`` (dimensionless)."""
    e = errors.astype(float)
    if relative_to is not None:
        base = e[relative_to]
        e = e.drop(columns=[relative_to])
    else:
        base = e.where(np.isfinite(e) & (e > 0)).min(axis=1)
    keep = np.isfinite(base) & (base > 0)
    r = e[keep].div(base[keep], axis=0)
    return r.where(np.isfinite(r), np.inf)


def performance_profile(errors: pd.DataFrame, taus: np.ndarray | None = None,
                        relative_to: str | None = None) -> pd.DataFrame:
    """ρ_s(τ): the fraction of scenarios with ratio ≤ τ (:func:`error_ratios`), one column
    per estimator, indexed by τ (default: every distinct finite ratio, so the curve's
    steps are exact). Returns an empty frame when no scenario has a finite error."""
    r = error_ratios(errors, relative_to)
    if r.empty:
        return pd.DataFrame(columns=r.columns, dtype=float)
    if taus is None:
        vals = r.to_numpy().ravel()
        taus = np.unique(vals[np.isfinite(vals)])
    taus = np.asarray(taus, float)
    arr = r.to_numpy()
    frac = (arr[None, :, :] <= taus[:, None, None]).mean(axis=1)
    return pd.DataFrame(frac, index=pd.Index(taus, name="tau"), columns=r.columns)


def pareto_front(cost: pd.Series, error: pd.Series) -> list[str]:
    """Names not dominated in (``cost``, ``error``), both lower-is-better: no other name is
    at least as good in both and better in one. NaN entries are never on the front.
    Returns the names ordered by cost."""
    df = pd.DataFrame({"c": cost, "e": error}).dropna()
    front = []
    for name, row in df.iterrows():
        dominated = ((df["c"] <= row["c"]) & (df["e"] <= row["e"])
                     & ((df["c"] < row["c"]) | (df["e"] < row["e"]))).any()
        if not dominated:
            front.append(name)
    return sorted(front, key=lambda n: (df.loc[n, "c"], df.loc[n, "e"]))
