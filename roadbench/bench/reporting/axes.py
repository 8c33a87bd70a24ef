"""The axes of a suite (vehicle, sensor grade, road class, speed, noise, unknowns) and the
leaderboard broken down along each: per estimator and axis value, the median nRMSE with
its 95 % bootstrap interval over that value's scenarios."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from roadbench.bench.reporting.statistics import (
    N_BOOT,
    SEED,
    bootstrap_indices,
    bootstrap_interval,
    condition_of,
)

__all__ = ["AXES", "axes_of", "axis_breakdown"]

#: Scenario axes of the result rows: column → label (with its unit).
AXES = {"vehicle": "vehicle", "sensor": "sensor grade", "road_class": "road class",
        "speed": "speed (m/s)", "noise_pct": "noise (%)", "n_unknowns": "unknowns"}


def axes_of(df: pd.DataFrame) -> list[str]:
    """The :data:`AXES` along which the rows ``df`` vary (two values or more)."""
    return [a for a in AXES if a in df.columns and df[a].dropna().nunique() > 1]


def _sorted_values(values: pd.Series) -> list:
    vals = values.dropna().unique().tolist()
    try:
        return sorted(vals, key=float)
    except (TypeError, ValueError):
        return sorted(vals, key=str)


def axis_breakdown(df: pd.DataFrame, by: str, n_boot: int = N_BOOT,
                   seed: int = SEED) -> pd.DataFrame:
    """One row per value of ``by`` and estimator of the rows ``df``: ``scenarios`` (rows
    of that estimator with that value), ``failures``, ``median`` nRMSE over its successful
    rows and the 95 % percentile bootstrap interval ``lo``, ``hi`` (``n_boot`` resamples
    from ``seed`` over the value's scenarios, and over seeds within a condition; the same
    resamples for every estimator; NaN with fewer than two finite values)."""
    cols = [by, "estimator", "scenarios", "failures", "median", "lo", "hi"]
    if by not in df.columns or df.empty:
        return pd.DataFrame(columns=cols)
    err = pd.to_numeric(df["nrmse"], errors="coerce").where(df["status"] == "ok")
    d = pd.DataFrame({"scenario": df["scenario"], "estimator": df["estimator"], "v": err,
                      "by": df[by], "failed": df["status"] != "ok"})
    rows = []
    for value in _sorted_values(d["by"]):
        sub = d[d["by"] == value]
        mat = sub.pivot_table(index="scenario", columns="estimator", values="v",
                              aggfunc="first", dropna=False)
        idx = bootstrap_indices([condition_of(s) for s in mat.index], n_boot, seed)
        for name, g in sub.groupby("estimator"):
            vals = mat[name].reindex(mat.index).to_numpy(float) if name in mat else \
                np.full(len(mat), np.nan)
            lo, hi = bootstrap_interval(vals, idx)
            fin = g["v"].dropna()
            rows.append({by: value, "estimator": name, "scenarios": len(g),
                         "failures": int(g["failed"].sum()),
                         "median": float(fin.median()) if len(fin) else math.nan,
                         "lo": lo, "hi": hi})
    return pd.DataFrame(rows, columns=cols)
