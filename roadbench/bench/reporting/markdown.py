"""Markdown rendering of the leaderboard (``LEADERBOARD.md``, ``roadbench leaderboard``)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from roadbench.bench.reporting.statistics import N_BOOT, SEED
from roadbench.bench.running.anchors import UPPER_DESCRIPTIONS

__all__ = ["leaderboard_md", "markdown_table", "formatted", "environments"]


def environments(df: pd.DataFrame) -> str:
    """The numerical environments (:func:`roadbench._environment.describe`) the rows of
    ``df`` were computed in, with their row counts, most rows first; rows that predate
    the record count as "not recorded"."""
    if not len(df):
        return ""
    env = df["environment"] if "environment" in df.columns else pd.Series(
        [None] * len(df), index=df.index)
    counts = env.astype(object).where(env.notna(), "not recorded").value_counts()
    return "; ".join(f"{e} ({n} rows)" for e, n in counts.items())


def markdown_table(df: pd.DataFrame) -> str:
    """A GitHub-flavoured Markdown table of ``df`` (strings as they are)."""
    cols = [str(c) for c in df.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for row in df.itertuples(index=False):
        cells = ["" if (isinstance(v, float) and math.isnan(v)) else str(v) for v in row]
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(lines)


def formatted(df: pd.DataFrame) -> pd.DataFrame:
    """A copy of ``df`` with float columns as strings of four significant digits."""
    out = df.copy()
    for c in out.columns:
        if pd.api.types.is_float_dtype(out[c]):
            out[c] = out[c].map(lambda v: "" if pd.isna(v) else f"{v:.4g}")
    return out


def _ci(v: float, lo: float, hi: float) -> str:
    if not np.isfinite(v):
        return ""
    s = f"{v:.4g}"
    return s + (f" ({lo:.3g}–{hi:.3g})" if np.isfinite(lo) and np.isfinite(hi) else "")


def _pfmt(p: float) -> str:
    return "" if not np.isfinite(p) else (f"{p:.2g}" if p >= 1e-3 else f"{p:.1e}")


def leaderboard_md(b: Any, tables: dict[str, pd.DataFrame], naive: str,
                   upper: str = "reference") -> str:
    """The leaderboard in Markdown: the summary with intervals and shared ranks, the
    paired tests, the breakdown ``tables`` (axis → medians) and the failures of the
    :class:`~roadbench.bench.reporting.leaderboard.Board` ``b``."""
    summ = b.summary
    n_shared = int(summ["shared_scenarios"].iloc[0]) if len(summ) else 0
    parts = ["# roadbench leaderboard", "",
             f"Score: 100 = as good as the `{upper}` ({UPPER_DESCRIPTIONS[upper]}), "
             f"0 = as good as the naive `{naive}` (median nRMSE over shared scenarios).",
             f"Rank: failures last, then median nRMSE on the {n_shared} scenarios every "
             "estimator ran; estimators whose difference is not significant (paired "
             "Wilcoxon, Holm, α = 0.05, ties within 1 %) share a rank. Brackets: 95 % "
             f"bootstrap interval ({N_BOOT} resamples over scenarios and seeds, seed {SEED}).",
             ""]
    if len(b.df):
        parts += [f"Computed with: {environments(b.df)}.", ""]
    parts += [f"> {n}" for n in b.notes] + ([""] if b.notes else [])
    if len(summ):
        t = pd.DataFrame({
            "rank": summ["rank"].map(lambda v: "" if pd.isna(v) else f"{v:.0f}"),
            "estimator": summ["estimator"], "version": summ["version"],
            "score": [_ci(*r) for r in summ[["score", "score_lo", "score_hi"]].to_numpy()],
        })
        for m, label in (("nrmse", "nrmse_median"), ("rmse_m", "rmse_m_median"),
                         ("param_error_pct", "param_error_pct_median"),
                         ("iri_error_pct", "iri_error_pct_median")):
            t[label] = [_ci(*r) for r in summ[[f"{m}_median", f"{m}_median_lo",
                                               f"{m}_median_hi"]].to_numpy()]
        for c in ("class_agreement_pct", "failures", "scenarios", "wall_s_mean"):
            t[c] = summ[c]
        t["p_above"] = summ["p_above"].map(_pfmt)
        parts += [markdown_table(formatted(t)), ""]
    if b.tests:
        pos = {n: i for i, n in enumerate(summ["estimator"])}
        rows = []
        for x in sorted(b.tests, key=lambda x: sorted((pos[x.a], pos[x.b]))):
            a, bb = (x.a, x.b) if pos[x.a] <= pos[x.b] else (x.b, x.a)
            w, ll = (x.wins, x.losses) if a == x.a else (x.losses, x.wins)
            rows.append({"A": a, "B": bb, "n": x.n, "A wins/ties/losses": f"{w}/{x.ties}/{ll}",
                         "p": _pfmt(x.p), "p (Holm)": _pfmt(x.p_holm), "verdict": x.verdict()})
        parts += ["## Significance (paired Wilcoxon signed-rank on nRMSE, Holm-corrected)", "",
                  markdown_table(pd.DataFrame(rows)), ""]
    for by, t in tables.items():
        if not t.empty:
            t.columns.name = None
            parts += [f"## Median nRMSE by {by}", "",
                      markdown_table(formatted(t.reset_index())), ""]
    failures = b.df[b.df["status"] != "ok"] if len(b.df) else b.df
    if len(failures):
        parts += ["## Failures", "",
                  markdown_table(failures[["estimator", "scenario", "status", "error"]]), ""]
    return "\n".join(parts)
