"""Public and hidden evaluations in one set of result rows.

A row of a hidden run (``roadbench run --secret-key``) carries the key's fingerprint in
``key_fingerprint``; a public row has none. The leaderboard of a hidden run is published
from its rows *redacted*: a hidden scenario is fixed by the key forever, so nothing that
would tell a later plugin about its truth leaves the maintainers' run directory (the signed
per-parameter errors, which with ``mve-nominal``'s row give the true parameters; the true
and estimated IRI and class, and the IRI and mean parameter errors, which a plugin could
invert with its own estimate; saved estimates, which are close to the hidden road). The
public suite's figures of the same estimators are shown beside them.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from roadbench.bench.reporting.statistics import N_BOOT, SEED, bootstrap_indices, condition_of

__all__ = ["fingerprints", "split", "redact", "side_by_side", "REDACTED", "hidden_notes"]

#: Columns of a hidden row that are never published (besides every ``err_<p>_pct``).
#: The signed IRI error is there because a plugin knows its own estimate's IRI, so the
#: error gives it the hidden road's true IRI (and the task's fields name its public id:
#: the next submission would know it); the mean parameter error likewise pins its own
#: estimate's distance to the hidden vehicle.
REDACTED = ("iri_true", "iri_est", "class_true", "class_est", "iri_error_pct",
            "param_error_pct")


def _fp(df: pd.DataFrame) -> pd.Series:
    if "key_fingerprint" not in df.columns:
        return pd.Series([""] * len(df), index=df.index, dtype=object)
    return df["key_fingerprint"].where(df["key_fingerprint"].notna(), "").astype(str)


def fingerprints(df: pd.DataFrame) -> list[str]:
    """The key fingerprints of the hidden rows of ``df``, sorted (empty: all public)."""
    return sorted(f for f in _fp(df).unique() if f)


def split(df: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """``(public, hidden)`` rows of ``df``; raises ``ValueError`` when the hidden rows come
    from more than one key (they are different worlds and must not be ranked together)."""
    fp = _fp(df)
    keys = fingerprints(df)
    if len(keys) > 1:
        raise ValueError(f"rows of {len(keys)} secret keys ({', '.join(keys)}): publish one "
                         "hidden run at a time")
    return df[fp == ""].reset_index(drop=True), df[fp != ""].reset_index(drop=True)


def redact(hidden: pd.DataFrame) -> pd.DataFrame:
    """``hidden`` rows without what must not be published (module docstring): those
    columns are blank (NaN / empty), every other column is kept."""
    out = hidden.copy()
    for c in out.columns:
        if c in REDACTED or (c.startswith("err_") and c.endswith("_pct")):
            out[c] = np.nan if c not in ("class_true", "class_est") else ""
    return out


def side_by_side(hidden: pd.DataFrame, public: pd.DataFrame, n_boot: int = N_BOOT,
                 seed: int = SEED) -> pd.DataFrame:
    """Per estimator: median nRMSE of its ``ok`` rows in the hidden and in the public run,
    on the scenario ids both ran, their ratio with a 95 % bootstrap interval
    (``ratio_lo``, ``ratio_hi``: ``n_boot`` resamples of those ids, clustered by
    condition like the leaderboard's, from ``seed``) and the number of scenarios."""
    rows = []
    for name in sorted(set(hidden["estimator"]) | set(public["estimator"])):
        h = hidden[(hidden["estimator"] == name) & (hidden["status"] == "ok")]
        p = public[(public["estimator"] == name) & (public["status"] == "ok")]
        shared = sorted(set(h["scenario"]) & set(p["scenario"]))
        hv = pd.to_numeric(h.set_index("scenario")["nrmse"], errors="coerce")
        pv = pd.to_numeric(p.set_index("scenario")["nrmse"], errors="coerce")
        hv = hv[~hv.index.duplicated(keep="last")].reindex(shared).to_numpy(float)
        pv = pv[~pv.index.duplicated(keep="last")].reindex(shared).to_numpy(float)
        hm = float(np.nanmedian(hv)) if shared else np.nan
        pm = float(np.nanmedian(pv)) if shared else np.nan
        lo = hi = np.nan
        if len(shared) >= 2:
            idx = bootstrap_indices([condition_of(x) for x in shared], n_boot, seed)
            hv, pv = np.append(hv, np.nan), np.append(pv, np.nan)  # the padding index
            with np.errstate(all="ignore"):
                r = np.nanmedian(hv[idx], axis=1) / np.nanmedian(pv[idx], axis=1)
            lo, hi = (float(v) for v in np.nanpercentile(r, [2.5, 97.5]))
        rows.append({"estimator": name, "scenarios": len(shared),
                     "nrmse_median_hidden": hm, "nrmse_median_public": pm,
                     "hidden_over_public": hm / pm if pm else np.nan,
                     "ratio_lo": lo, "ratio_hi": hi})
    return pd.DataFrame(rows, columns=["estimator", "scenarios", "nrmse_median_hidden",
                                       "nrmse_median_public", "hidden_over_public",
                                       "ratio_lo", "ratio_hi"])


def hidden_notes(hidden: pd.DataFrame, public: pd.DataFrame) -> list[str]:
    """The sentences a page of hidden results opens with, one per estimator for the
    public-suite figures beside the hidden ones."""
    fp = fingerprints(hidden)[0]
    notes = [f"Hidden evaluation: every row below is from a secret-key run (key fingerprint "
             f"{fp}): its roads, worn vehicles, noise and priors were drawn from that "
             "secret key, so no estimator could rebuild them; only aggregates over "
             "scenarios are published (docs/security.md)."]
    if len(public):
        for r in side_by_side(hidden, public).itertuples():
            if r.scenarios:
                notes.append(f"{r.estimator}: median nRMSE hidden {r.nrmse_median_hidden:.3g}"
                             f", public {r.nrmse_median_public:.3g} on the same "
                             f"{r.scenarios} scenario ids (ratio {r.hidden_over_public:.3g}, 95 % "
                             f"interval {r.ratio_lo:.3g}-{r.ratio_hi:.3g})")
    else:
        notes.append("No public rows were given to compare with.")
    return notes
