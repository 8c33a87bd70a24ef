"""The leaderboard as one static HTML page: works offline (no CDN, no server), with the
project's own small script (sortable columns, row filters, the profile of a chosen saved
estimate) inline, the figures embedded as PNG, and every metric defined with its unit.
"""

from __future__ import annotations

import base64
import json
import math
from collections.abc import Mapping, Sequence
from html import escape
from pathlib import Path

import numpy as np
import pandas as pd

from roadbench.bench.reporting.axes import AXES
from roadbench.bench.reporting.figures import Figure
from roadbench.bench.reporting.statistics import ALPHA, MARGIN, PairedTest
from roadbench.bench.reporting.terminal import interval_text
from roadbench.bench.running.anchors import UPPER_DESCRIPTIONS, UPPER_NAMES

__all__ = ["html_page", "downsample_estimate", "saved_estimates", "DEFINITIONS", "ROW_COLUMNS"]

#: Metric definitions shown on the page: column → (name, unit, definition).
DEFINITIONS = {
    "score": ("score", "points", "100 × (median nRMSE of the lower anchor − the estimator's) "
              "/ (lower anchor's − upper anchor's), over the scenarios the three share: 0 = "
              "as good as the lower anchor, 100 = as good as the upper anchor; above 100 "
              "beats it"),
    "nrmse": ("nRMSE", "dimensionless", "RMSE of the estimated road profile under each wheel "
              "after removing the mean difference, averaged over both wheels, divided by the "
              "RMS of the mean-removed true profile"),
    "rmse_m": ("RMSE", "m", "the same error before dividing by the profile's RMS"),
    "param_error_pct": ("parameter error", "%", "mean absolute percent error of the "
                        "estimated vehicle parameters over the scenario's unknowns"),
    "iri_error_pct": ("IRI error", "%", "absolute percent error of the IRI (ASTM E1926, "
                      "m/km) of the estimated profile against the true profile's"),
    "class_agreement_pct": ("class agreement", "%", "share of scenarios whose ISO 8608 class "
                            "fitted to the estimated profile equals the true profile's"),
    "wall_s": ("wall time", "s", "wall-clock seconds of one estimate, in its worker"),
    "cpu_s": ("CPU time", "s", "CPU seconds of one estimate, in its worker"),
    "ci": ("95 % interval", "as the figure", "percentile bootstrap over scenarios and over "
           "seeds within each condition (class, speed, noise, unknowns)"),
    "p": ("p-value", "probability", "two-sided Wilcoxon signed-rank test of paired nRMSE log "
          "ratios on the scenarios both estimators ran, Holm-corrected over all pairs"),
}

#: Columns of the per-scenario table (the drill-down), as in the results.
ROW_COLUMNS = ["estimator", "scenario", "vehicle", "sensor", "road_class", "speed",
               "noise_pct", "n_unknowns", "seed", "status", "nrmse", "rmse_m",
               "param_error_pct", "iri_error_pct", "class_est", "wall_s", "cpu_s", "error"]
#: Short headers (with units) of the per-scenario table.
_ROW_HEADS = {"sensor": "sensor grade", "road_class": "class", "speed": "speed (m/s)",
              "noise_pct": "noise (%)", "n_unknowns": "unknowns", "nrmse": "nRMSE",
              "rmse_m": "RMSE (m)",
              "param_error_pct": "param. error (%)", "iri_error_pct": "IRI error (%)",
              "class_est": "class est.", "wall_s": "wall (s)", "cpu_s": "CPU (s)"}
_FILTERS = ["estimator", "vehicle", "sensor", "road_class", "speed", "noise_pct", "n_unknowns",
            "seed", "status"]

_STYLE = """
*{box-sizing:border-box}
body{font:14px/1.45 system-ui,sans-serif;max-width:1240px;margin:1em auto;padding:0 12px;
color:#222}
p,li,dd,dt,figcaption,summary{overflow-wrap:anywhere}
.scroll{overflow-x:auto;max-width:100%}
details{margin:.6em 0}details>summary{cursor:pointer;font-weight:600}
.lede{font-size:15px}
h1{margin:.2em 0}h2{margin-top:1.6em;border-bottom:1px solid #ccc}
nav a{margin-right:1em}
.note{background:#fff4d6;border-left:4px solid #e0a800;padding:.4em .8em}
table{border-collapse:collapse;margin:.5em 0;font-size:13px}
td,th{padding:3px 6px;border-bottom:1px solid #ddd;text-align:right;vertical-align:top}
th{background:#f3f3f3;position:sticky;top:0}
th.s{cursor:pointer;user-select:none}th.s:after{content:" \\2195";color:#999}
th[aria-sort=ascending]:after{content:" \\25B2";color:#000}
th[aria-sort=descending]:after{content:" \\25BC";color:#000}
td.t,th.t{text-align:left}.n{white-space:nowrap}
small{color:#666;white-space:nowrap}
th{font-weight:600}#rows th{max-width:6.5em}
#rows td,#rows th{padding:3px 4px;font-size:12px}
td.err{max-width:16em;overflow-wrap:anywhere;text-align:left;font-size:12px}
.sig-b{background:#d8f0d8}.sig-w{background:#f6d6d6}.ns{color:#555}
figure{margin:1em 0;max-width:100%}figure img{max-width:100%;height:auto}
figcaption{font-size:13px;color:#333;max-width:60em}
.filters label{margin-right:.8em;white-space:nowrap}
#rows-wrap{max-height:36em;overflow-y:auto}
#profile svg{max-width:100%;height:auto;border:1px solid #ddd}
dt{font-weight:600}dd{margin:0 0 .5em 1.5em}
tr.pick{outline:2px solid #36c}
td.na{color:#777;font-style:italic}
@media (max-width:640px){body{font-size:13px;padding:0 8px;margin:.5em auto}
.opt{display:none}td,th{padding:2px 4px}nav a{display:inline-block;margin:.15em .9em .15em 0}
.filters label{display:inline-block;margin:.2em .6em .2em 0}small{white-space:normal}}
"""

#: The page's own script (sortable tables, filters, the profile of a saved estimate).
_SCRIPT_FILE = Path(__file__).with_name("page.js")


def _num(v: object) -> float:
    try:
        f = float(v)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return math.nan
    return f


def _f(v: object, digits: int = 4) -> str:
    f = _num(v)
    return "" if not math.isfinite(f) else f"{f:.{digits}g}"


def _cell(v: object, lo: object = None, hi: object = None, cls: str = "",
          least: int = 2) -> str:
    """A numeric cell sorted by its value, with an optional interval below it: value and
    interval at the precision the interval's width supports (as on the terminal,
    :func:`~roadbench.bench.reporting.terminal.interval_text`)."""
    f = _num(v)
    data = f' data-v="{f!r}"' if math.isfinite(f) else ' data-v=""'
    text = _f(v)
    if lo is not None and math.isfinite(f) and math.isfinite(_num(lo)) and math.isfinite(
            _num(hi)) and _num(hi) > _num(lo):
        shown, _, ci = interval_text(f, _num(lo), _num(hi), least=least).partition(" ")
        text = f"{shown}<br><small>{ci}</small>"
    klass = f' class="{cls}"' if cls else ""
    return f"<td{data}{klass}>{text}</td>"


def _p(p: float) -> str:
    return "" if not math.isfinite(p) else (f"{p:.2g}" if p >= 1e-3 else f"{p:.1e}")


def _table(head: Sequence[str], rows: Sequence[str], tid: str = "", sortable: bool = True,
           left: int = 1, optional: Sequence[int] = ()) -> str:
    """A table in its own horizontally scrolling box (the page never scrolls sideways);
    the ``optional`` columns (indices) are hidden on a narrow screen."""
    ths = "".join(f'<th class="{"t" if i < left else ""}{" opt" if i in optional else ""}">'
                  f"{h}</th>" for i, h in enumerate(head))
    cls = ' class="sortable"' if sortable else ""
    ident = f' id="{tid}"' if tid else ""
    return (f'<div class="scroll"><table{ident}{cls}><thead><tr>{ths}</tr></thead><tbody>'
            f"{''.join(rows)}</tbody></table></div>")


#: Columns of the summary hidden on a narrow screen (indices into its head).
_SUMMARY_OPTIONAL = (2, 5, 6, 7, 8, 10, 11, 12, 13)


def _summary_table(summ: pd.DataFrame) -> str:
    head = ["rank", "estimator", "version", "score<br><small>95 % interval</small>",
            "median nRMSE<br><small>95 % interval</small>", "median RMSE (m)",
            "median param. error (%)", "median |IRI error| (%)", "class agreement (%)",
            "failures", "scenarios", "mean wall (s)", "median CPU (s)",
            "p vs the one above"]
    o = "opt"
    rows = []
    for r in summ.to_dict("records"):
        name = escape(str(r["estimator"]))
        rank = _f(r.get("rank")) if math.isfinite(_num(r.get("rank"))) else (
            "anchor" if r["estimator"] in UPPER_NAMES else "–")
        rows.append(
            f'<tr data-estimator="{name}"><td data-v="{_num(r.get("position"))!r}">{rank}</td>'
            f'<td class="t n"><a href="#est-{name}">{name}</a></td>'
            f'<td class="t opt">{escape(str(r["version"]))}</td>'
            + _cell(r["score"], r.get("score_lo"), r.get("score_hi"), least=1)
            + _cell(r["nrmse_median"], r.get("nrmse_median_lo"), r.get("nrmse_median_hi"))
            + _cell(r["rmse_m_median"], r.get("rmse_m_median_lo"), r.get("rmse_m_median_hi"),
                    o)
            + _cell(r["param_error_pct_median"], r.get("param_error_pct_median_lo"),
                    r.get("param_error_pct_median_hi"), o)
            + _cell(r["iri_error_pct_median"], r.get("iri_error_pct_median_lo"),
                    r.get("iri_error_pct_median_hi"), o)
            + _cell(r["class_agreement_pct"], cls=o) + _cell(r["failures"])
            + _cell(r["scenarios"], cls=o) + _cell(r["wall_s_mean"], cls=o)
            + _cell(r.get("cpu_s_median"), cls=o)
            + f'<td class="opt" data-v="{_num(r.get("p_above"))!r}">'
            f'{_p(_num(r.get("p_above")))}</td></tr>')
    return _table(head, rows, "summary", left=3, optional=_SUMMARY_OPTIONAL)


def _significance(summ: pd.DataFrame, tests: Sequence[PairedTest]) -> str:
    order = summ["estimator"].tolist()
    pos = {n: i for i, n in enumerate(order)}
    tests = sorted(tests, key=lambda t: (min(pos.get(t.a, 99), pos.get(t.b, 99)),
                                         max(pos.get(t.a, 99), pos.get(t.b, 99))))
    rows = []
    for t in tests:
        a, b = (t.a, t.b) if pos.get(t.a, 99) <= pos.get(t.b, 99) else (t.b, t.a)
        w, ll = (t.wins, t.losses) if a == t.a else (t.losses, t.wins)
        ratio = t.ratio if a == t.a else (1.0 / t.ratio if t.ratio else math.nan)
        verdict = t.verdict()
        cls = "ns" if verdict == "not significant" else ""
        shown = escape(verdict) if cls else f"<b>{escape(verdict)}</b>"
        rows.append(
            f'<tr class="{cls}" data-pair="{escape(a)}|{escape(b)}"><td class="t n">'
            f'{escape(a)}</td><td class="t n">{escape(b)}</td><td data-v="{t.n}">{t.n}</td>'
            f'<td data-v="{w}">{w} / {t.ties} / {ll}</td>' + _cell(ratio)
            + f'<td data-v="{t.p!r}">{_p(t.p)}</td><td class="p-holm" data-v="{t.p_holm!r}">'
            f'{_p(t.p_holm)}</td><td class="t n verdict">{shown}</td></tr>')
    head = ["A", "B", "shared scenarios", "A wins / ties / losses", "median nRMSE ratio A/B",
            "p", "p (Holm)", "verdict"]
    table = _groups(summ, tests) + _table(head, rows, "pairs", left=2)
    # the win/tie/loss matrix, rows and columns in leaderboard order
    by = {}
    for t in tests:
        by[(t.a, t.b)] = (t.wins, t.ties, t.losses, t)
        by[(t.b, t.a)] = (t.losses, t.ties, t.wins, t)
    labels = [f"{i + 1}" for i in range(len(order))]
    head2 = ["row vs column"] + [f'<span title="{escape(n)}">{lab}</span>'
                                 for lab, n in zip(labels, order, strict=True)]
    mrows = []
    for lab, a in zip(labels, order, strict=True):
        cells = []
        for b in order:
            if a == b or (a, b) not in by:
                cells.append("<td></td>")
                continue
            w, tie, ll, t = by[(a, b)]
            cls = ("sig-b" if (t.lead < 0) == (a == t.a) else "sig-w") if t.significant() else "ns"
            cells.append(f'<td class="{cls}" title="{escape(a)} vs {escape(b)}: p (Holm) = '
                         f'{_p(t.p_holm)}">{w}/{tie}/{ll}</td>')
        mrows.append(f'<tr><th class="t n">{lab} {escape(a)}</th>{"".join(cells)}</tr>')
    matrix = _table(head2, mrows, "wtl", sortable=False)
    return table + (
        "<p>Win / tie / loss matrix: each cell counts the scenarios on which the row's "
        "estimator has the lower, the same (within the margin) or the higher nRMSE than the "
        "column's; green: the row is significantly better, red: significantly worse, grey: "
        "not significant (hover for the p-value).</p>" + matrix)


def _groups(summ: pd.DataFrame, tests: Sequence[PairedTest]) -> str:
    """Sentences on the shared ranks, computed from the tests."""
    by = {}
    for t in tests:
        by[frozenset((t.a, t.b))] = t
    ranked = summ.dropna(subset=["rank"]) if "rank" in summ else summ.iloc[:0]
    items = []
    for rank, g in ranked.groupby("rank", sort=True):
        names = g["estimator"].tolist()
        if len(names) < 2:
            continue
        ps = [by[frozenset((a, b))].p_holm for i, a in enumerate(names) for b in names[i + 1:]
              if frozenset((a, b)) in by]
        low = min((p for p in ps if math.isfinite(p)), default=math.nan)
        items.append(f"<li>rank {rank:.0f} is shared by {', '.join(map(escape, names))}: no "
                     f"two of them differ significantly (smallest p (Holm) = {_p(low)})</li>")
    if not items:
        return ""
    return "<p>Shared ranks:</p><ul>" + "".join(items) + "</ul>"


def _breakdown(table: pd.DataFrame, by: str, order: Sequence[str]) -> str:
    """One axis's table: estimators (rows, in leaderboard ``order``) × the axis's values,
    each cell the median nRMSE over that value's scenarios with its 95 % interval."""
    if table.empty:
        return ""
    values = list(dict.fromkeys(table[by].tolist()))
    n = table.groupby(by, sort=False)["scenarios"].max()
    head = ["estimator"] + [f'{escape(_f(v) if isinstance(v, float) else str(v))}'
                            f"<br><small>{int(n[v])} scenarios</small>" for v in values]
    cells = {(r["estimator"], r[by]): r for r in table.to_dict("records")}
    rows = []
    for name in [e for e in order if e in set(table["estimator"])]:
        tds = []
        for v in values:
            r = cells.get((name, v))
            tds.append("<td></td>" if r is None else _cell(r["median"], r["lo"], r["hi"]))
        rows.append(f'<tr data-estimator="{escape(str(name))}"><td class="t n">'
                    f'{escape(str(name))}</td>{"".join(tds)}</tr>')
    return (f"<h3>Median nRMSE by {escape(AXES.get(by, by))}</h3>"
            + _table(head, rows, f"by-{by}"))


def _blank(col: pd.Series) -> bool:
    """Whether a column holds nothing to show (every value NaN, None or empty)."""
    return bool(col.map(lambda v: v is None or v == "" or (isinstance(v, float)
                                                         and math.isnan(v))).all())


def _row_columns(df: pd.DataFrame) -> list[str]:
    """The per-scenario table's columns: :data:`ROW_COLUMNS` that ``df`` has, but a column
    blank on every row (a hidden run's redacted class, no error) is left out."""
    return [c for c in ROW_COLUMNS if c in df.columns
            and (c in ("estimator", "scenario", "status") or not _blank(df[c]))]


def _rows_json(df: pd.DataFrame) -> str:
    cols = _row_columns(df)
    numeric = [c in {"speed", "noise_pct", "n_unknowns", "seed", "nrmse", "rmse_m",
                     "param_error_pct", "iri_error_pct", "wall_s", "cpu_s"} for c in cols]
    rows = []
    for rec in df[cols].itertuples(index=False):
        out = []
        for v, isnum in zip(rec, numeric, strict=True):
            if isnum:
                f = _num(v)
                out.append(f if math.isfinite(f) else None)
            else:
                out.append(None if v is None or (isinstance(v, float) and math.isnan(v))
                           else str(v))
        rows.append(out)
    return _script_json({"columns": cols, "numeric": numeric, "rows": rows})


def _script_json(obj: object) -> str:
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")


def _filters(df: pd.DataFrame) -> str:
    parts = []
    for c in _FILTERS:
        if c not in df.columns:
            continue
        vals = df[c].dropna().unique().tolist()
        if len(vals) < 2 and c not in ("estimator", "status"):
            continue  # one value: nothing to filter by
        try:
            vals = sorted(vals, key=float)
            text = [_f(v) for v in vals]
        except (TypeError, ValueError):
            text = sorted(map(str, vals))
        opts = "".join(f'<option value="{escape(t)}">{escape(t)}</option>' for t in text)
        parts.append(f'<label>{escape(_ROW_HEADS.get(c, c))} <select name="{escape(c)}">'
                     f'<option value="">all'
                     f"</option>{opts}</select></label>")
    parts.append('<label>scenario contains <input id="f-scenario" size="14"></label>')
    return f'<div class="filters">{"".join(parts)} <b id="rows-count"></b></div>'


def html_page(df: pd.DataFrame, summ: pd.DataFrame, tests: Sequence[PairedTest],
              figs: Sequence[Figure], breakdowns: Mapping[str, pd.DataFrame],
              notes: Sequence[str], *, anchors: tuple[str, str],
              descriptions: Mapping[str, str] | None = None,
              estimates: Mapping[str, dict] | None = None, paper: str | None = None,
              n_boot: int = 0, seed: int = 0) -> str:
    """The whole page as a string: ``df`` the result rows, ``summ`` their
    :func:`~roadbench.bench.reporting.leaderboard.summary`, ``tests`` the paired comparisons,
    ``figs`` the figures, ``breakdowns`` axis → its
    :func:`~roadbench.bench.reporting.axes.axis_breakdown`, ``notes`` sentences (why a score is
    blank, a bad input: collapsed under the summary, but why there are no ranks shown
    there), ``anchors`` (lower, upper) names,
    ``descriptions`` estimator → text, ``estimates`` "estimator|scenario" → downsampled
    ``{x, front, rear}`` (m), ``paper`` a relative link to the paper page."""
    lower, upper = anchors
    descriptions = descriptions or {}
    nav = ["<a href='#summary-h'>summary</a>", "<a href='#breakdowns'>by axis</a>",
           "<a href='#significance'>significance</a>", "<a href='#figures'>figures</a>",
           "<a href='#all-rows'>every row</a>", "<a href='#definitions'>definitions</a>"]
    if paper:
        nav.append(f"<a href='{escape(paper)}'>the paper, reproduced</a>")
    body = ["<h1>roadbench leaderboard</h1>", f"<nav>{''.join(nav)}</nav>"]
    n_scn = df["scenario"].nunique() if len(df) else 0
    order = summ["estimator"].tolist() if len(summ) else []
    body.append(
        f"<p class='lede'>{summ.shape[0]} estimators on {n_scn} scenarios ({len(df)} result "
        f"rows), best first. <b>Score</b>: 0 = as good as <code>{escape(lower)}</code>, "
        f"100 = as good as <code>{escape(upper)}</code> "
        f"({escape(UPPER_DESCRIPTIONS.get(upper, upper))}).</p>")
    body.append("<h2 id='summary-h'>Summary</h2>")
    body.append(_summary_table(summ) if len(summ) else "<p>No result rows.</p>")
    rank_notes = [n for n in notes if n.startswith(("no ranks", "not applicable"))]
    body += [f'<p class="note">{escape(n)}</p>' for n in rank_notes]
    body.append(
        "<details><summary>How to read the summary</summary><p><b>Rank</b>: by any "
        "failure, then median nRMSE on the scenarios every estimator ran; estimators whose "
        "difference is not significant share a rank (paired Wilcoxon signed-rank test of "
        f"nRMSE, Holm-corrected, α = {ALPHA}; differences within {100 * MARGIN:g} % count "
        "as ties); <code>anchor</code>: a row the runner computes with the truth, not "
        f"ranked. Intervals: 95 %, {n_boot} bootstrap resamples (seed {seed}) over "
        "scenarios and seeds. Click a column header to sort. On a narrow screen the table "
        "shows its main columns; the rest are on a wider one.</p></details>")
    other = [n for n in notes if n not in rank_notes]
    if other:
        body.append(f"<details class='notes'><summary>Notes ({len(other)})</summary><ul>"
                    + "".join(f"<li>{escape(n)}</li>" for n in other) + "</ul></details>")
    body.append("<h2 id='breakdowns'>By axis</h2><p>Median nRMSE of each estimator over the "
                "scenarios of each value of each axis of the suite, with its 95 % bootstrap "
                "interval; filter the rows by the same axes under <a href='#all-rows'>every "
                "row</a>.</p>")
    for by, t in breakdowns.items():
        body.append(_breakdown(t, by, order))
    body.append("<h2 id='significance'>Significance</h2>")
    body.append(_significance(summ, tests) if tests else
                "<p>No pair of estimators to compare.</p>")
    body.append("<h2 id='figures'>Figures</h2>")
    for f in figs:
        body.append(f'<figure id="fig-{f.name}"><img alt="{escape(f.caption)}" '
                    f'src="data:image/png;base64,{base64.b64encode(f.png).decode()}">'
                    f"<figcaption>{escape(f.caption)}</figcaption></figure>")
    if not figs:
        body.append("<p>No successful rows to plot.</p>")
    body.append("<h2 id='all-rows'>Every row</h2><p>Filter by any scenario axis; click a "
                "row for the profile of its saved estimate.</p>")
    body.append(_filters(df))
    head = "".join(f'<th class="{"t" if c in ("estimator", "scenario") else ""}" '
                   f'data-col="{c}">{escape(_ROW_HEADS.get(c, c))}</th>'
                   for c in _row_columns(df))
    body.append(f'<div id="rows-wrap" class="scroll"><table id="rows" class="sortable"><thead>'
                f"<tr>{head}</tr></thead><tbody></tbody></table></div><div id='profile'></div>")
    body.append("<h2 id='definitions'>Definitions</h2><dl>")
    for name, unit, text in DEFINITIONS.values():
        body.append(f"<dt>{escape(name)} ({escape(unit)})</dt><dd>{escape(text)}</dd>")
    body.append("</dl><h3>Estimators</h3><dl>")
    for name in summ["estimator"] if len(summ) else []:
        text = descriptions.get(name) or "no description: its plugin is not installed here"
        body.append(f'<dt id="est-{escape(name)}">{escape(name)}</dt><dd>{escape(text)}</dd>')
    body.append("</dl>")
    failures = df[df["status"] != "ok"] if len(df) else df
    if len(failures):
        rows = [f'<tr><td class="t n">{escape(str(r.estimator))}</td><td class="t n">'
                f'{escape(str(r.scenario))}</td><td class="t">{escape(str(r.status))}</td>'
                f'<td class="err">{escape(str(r.error))}</td></tr>'
                for r in failures.itertuples()]
        body.append("<h2 id='failures'>Failures</h2>"
                    + _table(["estimator", "scenario", "status", "error"], rows, "fails", left=4))
    scripts = (f'<script type="application/json" id="rows-data">{_rows_json(df)}</script>'
               f'<script type="application/json" id="estimates-data">'
               f"{_script_json(dict(estimates or {}))}</script>"
               f"<script>{_SCRIPT_FILE.read_text()}</script>")
    return ("<!doctype html><html lang='en'><head><meta charset='utf-8'><meta name='viewport' "
            "content='width=device-width, initial-scale=1'><title>roadbench leaderboard</title>"
            f"<style>{_STYLE}</style></head><body>{''.join(body)}{scripts}</body></html>")


def downsample_estimate(x: np.ndarray, profile: np.ndarray, points: int = 400) -> dict:
    """``{x, front, rear}`` lists of at most ``points`` samples of a saved estimate (m)."""
    step = max(1, int(math.ceil(len(x) / points)))
    return {"x": [float(v) for v in np.asarray(x)[::step]],
            "front": [float(v) for v in np.asarray(profile)[::step, 0]],
            "rear": [float(v) for v in np.asarray(profile)[::step, 1]]}


def saved_estimates(run_dir: str | Path, df: pd.DataFrame, limit: int = 300) -> dict[str, dict]:
    """Downsampled saved estimates of ``df``'s ok rows under ``run_dir/estimates`` (at most
    ``limit``, to keep the page small). Returns ``{"estimator|scenario": {x, front, rear}}``."""
    base = Path(run_dir) / "estimates"
    if not base.is_dir() or not len(df):
        return {}
    from roadbench.bench.running.runner import load_saved_estimate

    out: dict[str, dict] = {}
    for r in df[df["status"] == "ok"].itertuples():
        if len(out) >= limit:
            break
        got = load_saved_estimate(run_dir, str(r.estimator), str(r.scenario))
        if got is not None:
            x, est = got
            out[f"{r.estimator}|{r.scenario}"] = downsample_estimate(x, est.profile)
    return out
