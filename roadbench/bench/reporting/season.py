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
_AXIS_NAMES = {"noise_pct": "noise (%)", "speed": "speed (m/s)", "road_class": "road class",
               "vehicle": "vehicle", "sensor": "sensor grade"}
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
            out.append((f"Median nRMSE by {_AXIS_NAMES[axis]} (values with at least {MIN_CELL} "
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


def _season_cell(text: str) -> str:
    """A cell holding a published (rounded) figure, sorted by that figure."""
    try:
        v = repr(float(text)) if text != "" else ""
    except ValueError:
        v = ""
    return f'<td data-v="{v}">{html.escape(text)}</td>'


def _season_summary(agg: pd.DataFrame) -> str:
    """The aggregate table as the page's sortable ``#summary`` (rank, estimator, score
    and median nRMSE with their intervals, then the rest)."""
    from roadbench.bench.reporting.page import _table
    from roadbench.bench.running.anchors import UPPER_NAMES

    head = ["rank", "estimator", "version", "score<br><small>95 % interval</small>",
            "median nRMSE<br><small>95 % interval</small>", "median RMSE (m)",
            "median CPU (s)", "failures", "scenarios"]
    rows = []
    for r in agg.to_dict("records"):
        name = html.escape(str(r["estimator"]))
        rank = r.get("rank", "") or ("anchor" if r["estimator"] in UPPER_NAMES else "–")
        cells = [f'<td data-v="{html.escape(str(r.get("rank", "")))}">{html.escape(rank)}</td>',
                 f'<td class="t n"><a href="#est-{name}">{name}</a></td>',
                 f'<td class="t opt">{html.escape(str(r.get("version", "")))}</td>']
        for col in ("score", "nrmse_median"):
            lo, hi = r.get(f"{col}_lo", ""), r.get(f"{col}_hi", "")
            text = html.escape(str(r.get(col, "")))
            if text and lo and hi:
                text += f"<br><small>{html.escape(lo)}–{html.escape(hi)}</small>"
            v = r.get(col, "")
            cells.append(f'<td data-v="{html.escape(v)}">{text}</td>')
        cells += [_season_cell(str(r.get(c, ""))) for c in
                  ("rmse_m_median", "cpu_s_median", "failures", "scenarios")]
        rows.append(f'<tr data-estimator="{name}">{"".join(cells)}</tr>')
    return _table(head, rows, "summary", left=3, optional=(2, 5, 6))


def _season_table(frame: pd.DataFrame, index: bool, tid: str) -> str:
    from roadbench.bench.reporting.page import _table

    frame = frame.reset_index() if index else frame
    rows = ["<tr>" + "".join(
        f'<td class="t n">{html.escape(str(v))}</td>' if j == 0 else _season_cell(str(v))
        for j, v in enumerate(r)) + "</tr>" for r in frame.itertuples(index=False)]
    return _table([html.escape(str(c)) for c in frame.columns], rows, tid)


def season_html(df: pd.DataFrame, summary: pd.DataFrame, notes: list[str],
                descriptions: dict[str, str] | None = None) -> str:
    """One static HTML page of the same aggregates, styled like the public page (sortable
    tables; the notes collapsed), with no row data: the figures are the Markdown's."""
    from roadbench.bench.reporting.page import _SCRIPT_FILE, _STYLE, DEFINITIONS
    from roadbench.bench.running.anchors import LOWER, UPPER_DESCRIPTIONS, upper_anchor

    fp, n = html.escape(_fingerprint(df)), df["scenario"].nunique()
    upper = upper_anchor(df)
    sections = _sections(df, summary, notes)
    body = ["<h1>roadbench leaderboard</h1>",
            "<nav><a href='#summary-h'>summary</a><a href='#breakdowns'>by axis</a>"
            "<a href='#definitions'>definitions</a></nav>",
            f"<p class='lede'>Hidden evaluation, season <code>{fp}</code> (the secret key's "
            f"fingerprint): {summary.shape[0]} estimators on {n} hidden scenarios, best first. "
            f"Aggregates only, {DIGITS} significant digits; no per-scenario value is "
            f"published. <b>Score</b>: 0 = as good as <code>{LOWER}</code>, 100 = as good "
            f"as <code>{html.escape(upper)}</code> "
            f"({html.escape(UPPER_DESCRIPTIONS.get(upper, upper))}; the score's anchor, "
            "not a ceiling on every scenario: docs/ceiling.md).</p>",
            "<h2 id='summary-h'>Summary</h2>", _season_summary(sections[0][1])]
    if n < MIN_CELL:
        notes = [*notes, f"fewer than {MIN_CELL} hidden scenarios: no figure is published"]
    body.append(f"<details class='notes'><summary>Notes ({len(notes)})</summary><ul>"
                + "".join(f"<li>{html.escape(t)}</li>" for t in notes) + "</ul></details>")
    body.append("<h2 id='breakdowns'>By axis</h2>")
    for i, (title, frame, index) in enumerate(sections[1:]):
        body += [f"<h3>{html.escape(title)}</h3>", _season_table(frame, index, f"axis-{i}")]
    body.append("<h2 id='definitions'>Definitions</h2><dl>")
    for key in ("score", "nrmse", "rmse_m", "cpu_s", "ci"):
        name, unit, text = DEFINITIONS[key]
        body.append(f"<dt>{html.escape(name)} ({html.escape(unit)})</dt>"
                    f"<dd>{html.escape(text)}</dd>")
    body.append("</dl><h3>Estimators</h3><dl>")
    for name in summary["estimator"] if len(summary) else []:
        text = (descriptions or {}).get(name) or (
            "a plugin's estimator: its description is on the public board (a hidden "
            "evaluation's trusted side imports no plugin)")
        body.append(f'<dt id="est-{html.escape(name)}">{html.escape(name)}</dt>'
                    f"<dd>{html.escape(text)}</dd>")
    body.append("</dl>")
    return ("<!doctype html><html lang='en'><head><meta charset='utf-8'><meta name='viewport' "
            "content='width=device-width, initial-scale=1'><title>roadbench leaderboard "
            f"(hidden evaluation, season {fp})</title><style>{_STYLE}</style></head><body>"
            f"{''.join(body)}<script>{_SCRIPT_FILE.read_text()}</script></body></html>")


def season_csv(summary: pd.DataFrame, df: pd.DataFrame) -> str:
    """The aggregate rows (one per estimator) as CSV, with the season's fingerprint."""
    agg = aggregates(summary, df["scenario"].nunique())
    agg.insert(0, "key_fingerprint", _fingerprint(df))
    return agg.to_csv(index=False)
