"""The published form of a hidden run (a *season*: one secret key): aggregates only.

A hidden scenario is fixed by its key for the whole season, so a published per-scenario
value is a measurement of that scenario's truth a later plugin could use (a probe
profile's RMSE is linear in the hidden road). The page, the Markdown and the CSV of a
hidden run therefore hold only per-estimator aggregates: medians with their 95 %
bootstrap intervals, the score and rank, failure counts by fixed category, and median
nRMSE per value of an axis (noise, speed, class, vehicle, sensor grade) where that value
has at least :data:`MIN_CELL` scenarios; every number rounded to :data:`DIGITS` significant digits.
No row, no per-scenario value, no worker-written text. Which season is shown is said by
the key's fingerprint. See docs/security.md.
"""

from __future__ import annotations

import html
import math

import pandas as pd

__all__ = ["MIN_CELL", "DIGITS", "aggregates", "axis_medians", "failure_counts",
           "season_md", "season_html", "season_csv"]

#: Fewest scenarios behind a published per-axis median.
MIN_CELL = 16
#: Significant digits of every published hidden figure.
DIGITS = 3
_AXES = ("noise_pct", "speed", "road_class", "vehicle", "sensor")
_COLUMNS = ("rank", "estimator", "version", "score", "score_lo", "score_hi",
            "nrmse_median", "nrmse_median_lo", "nrmse_median_hi", "rmse_m_median",
            "cpu_s_median", "failures", "scenarios")


def _r(x) -> str:
    if isinstance(x, str):
        return x
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return ""
    if isinstance(x, int) or (isinstance(x, float) and x.is_integer() and abs(x) < 1e6):
        return str(int(x))
    return f"{float(x):.{DIGITS}g}"


def aggregates(summary: pd.DataFrame, n_scenarios: int | None = None) -> pd.DataFrame:
    """The published columns of a hidden board's summary, rounded (text); with fewer
    than :data:`MIN_CELL` scenarios (``n_scenarios``) only names, versions and counts."""
    if summary.empty:
        return pd.DataFrame(columns=list(_COLUMNS))
    cols = [c for c in _COLUMNS if c in summary.columns]
    out = summary[cols].apply(lambda col: col.map(_r))
    if n_scenarios is not None and n_scenarios < MIN_CELL:
        for c in cols:
            if c not in ("estimator", "version", "failures", "scenarios"):
                out[c] = ""
    return out


def axis_medians(df: pd.DataFrame, axis: str) -> pd.DataFrame:
    """Median nRMSE per estimator (rows) and value of ``axis`` (columns), rounded; blank
    where fewer than :data:`MIN_CELL` scenarios have that value."""
    ok = df[df["status"] == "ok"].assign(nrmse=lambda d: pd.to_numeric(d["nrmse"],
                                                                        errors="coerce"))
    med = ok.pivot_table(index="estimator", columns=axis, values="nrmse", aggfunc="median")
    count = df.groupby(axis)["scenario"].nunique()
    for value in med.columns:
        if count.get(value, 0) < MIN_CELL:
            med[value] = math.nan
    return med.apply(lambda col: col.map(_r))


def failure_counts(df: pd.DataFrame) -> pd.DataFrame:
    """Failed rows per estimator and error category (the fixed texts of hidden rows)."""
    bad = df[df["status"] != "ok"]
    if bad.empty:
        return pd.DataFrame(columns=["estimator", "error", "rows"])
    return (bad.groupby(["estimator", "error"]).size().rename("rows").reset_index())


def _fingerprint(df: pd.DataFrame) -> str:
    fps = sorted({f for f in df.get("key_fingerprint", pd.Series(dtype=str)).dropna()
                  if isinstance(f, str) and f})
    return fps[0] if fps else ""


def _table_md(frame: pd.DataFrame, index: bool = False) -> str:
    frame = frame.reset_index() if index else frame
    head = "| " + " | ".join(map(str, frame.columns)) + " |"
    rule = "|" + "---|" * len(frame.columns)
    rows = ["| " + " | ".join(map(str, r)) + " |" for r in frame.itertuples(index=False)]
    return "\n".join([head, rule, *rows])


def _sections(df: pd.DataFrame, summary: pd.DataFrame, notes: list[str]
              ) -> list[tuple[str, pd.DataFrame, bool]]:
    out = [("Leaderboard", aggregates(summary, df["scenario"].nunique()), False)]
    for axis in _AXES:
        if axis in df.columns and df[axis].notna().any():
            out.append((f"Median nRMSE by {axis} (values with at least {MIN_CELL} "
                        "scenarios)", axis_medians(df, axis), True))
    fails = failure_counts(df)
    if len(fails):
        out.append(("Failures (rows per fixed category)", fails, False))
    return out


def season_md(df: pd.DataFrame, summary: pd.DataFrame, notes: list[str]) -> str:
    """The Markdown of a hidden run's board: the season, the notes, aggregate tables."""
    lines = ["# roadbench leaderboard (hidden evaluation)", "",
             f"Season: secret key fingerprint `{_fingerprint(df)}`. Aggregates only: "
             f"medians and 95 % bootstrap intervals over {df['scenario'].nunique()} hidden "
             f"scenarios, {DIGITS} significant digits; no per-scenario value is published.",
             ""]
    if df["scenario"].nunique() < MIN_CELL:
        notes = [*notes, f"fewer than {MIN_CELL} hidden scenarios: no figure is published"]
    lines += [f"> {n}" for n in notes] + [""]
    for title, frame, index in _sections(df, summary, notes):
        lines += [f"## {title}", "", _table_md(frame, index), ""]
    return "\n".join(lines)


def season_html(df: pd.DataFrame, summary: pd.DataFrame, notes: list[str]) -> str:
    """One static HTML page of the same aggregates (no script, no row data)."""
    parts = ["<!doctype html><html><head><meta charset='utf-8'>",
             "<title>roadbench leaderboard (hidden evaluation)</title></head><body>",
             "<h1>roadbench leaderboard (hidden evaluation)</h1>",
             f"<p>Season: secret key fingerprint <code>{html.escape(_fingerprint(df))}"
             f"</code>. Aggregates only, {DIGITS} significant digits.</p>"]
    parts += [f"<p>{html.escape(n)}</p>" for n in notes]
    for title, frame, index in _sections(df, summary, notes):
        parts += [f"<h2>{html.escape(title)}</h2>", frame.to_html(index=index, escape=True)]
    return "\n".join([*parts, "</body></html>"])


def season_csv(summary: pd.DataFrame, df: pd.DataFrame) -> str:
    """The aggregate rows (one per estimator) as CSV, with the season's fingerprint."""
    agg = aggregates(summary, df["scenario"].nunique())
    agg.insert(0, "key_fingerprint", _fingerprint(df))
    return agg.to_csv(index=False)
