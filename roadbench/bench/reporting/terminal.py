"""The leaderboard for a terminal (``roadbench leaderboard``, the board after ``roadbench
run``): human labels, at most :data:`WIDTH` columns (``wide`` for every column and
untruncated text), a one-line legend, intervals as ``value [low, high]`` at the precision
their width supports, and no ranks where the suite cannot separate any pair."""

from __future__ import annotations

import math
import textwrap
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from roadbench.bench.reporting.statistics import ALPHA
from roadbench.bench.running.anchors import ORACLE, UPPER, UPPER_NAMES

__all__ = ["leaderboard_text", "online_text", "interval_text", "WIDTH"]

#: The default width of the terminal board, characters.
WIDTH = 120
#: The longest estimator name shown in full by default; longer ones end in "~".
_NAME = 24
#: What each upper anchor is, in the few words the legend has room for.
_ANCHOR_WORDS = {UPPER: "true-vehicle MVE", ORACLE: "true-model smoother"}


def _finite(v: Any) -> bool:
    try:
        return math.isfinite(float(v))
    except (TypeError, ValueError):
        return False


def _decimals(v: float, sig: int) -> int:
    """Decimals that show ``v`` to ``sig`` significant digits (0 for large values)."""
    if v == 0 or not math.isfinite(v):
        return max(0, sig - 1)
    return max(0, sig - 1 - math.floor(math.log10(abs(v))))


def interval_text(v: float, lo: float = math.nan, hi: float = math.nan, sig: int = 3,
                  least: int = 2) -> str:
    """``v [lo, hi]`` with the three numbers at one precision: two significant digits of
    the interval's width, but at least ``least`` of ``v`` (and at most ``sig`` + 1), so a
    score ``5.048 (-119–93.4)`` reads ``5 [-119, 93]`` with ``least=1``; ``v`` alone to
    ``sig`` digits without a finite interval or with an empty one; ``""`` for a
    non-finite ``v``."""
    if not _finite(v):
        return ""
    v = float(v)
    if not (_finite(lo) and _finite(hi)) or float(hi) - float(lo) <= 0:
        return f"{v:.{sig}g}" if _finite(lo) else f"{v:.{_decimals(v, sig)}f}"
    lo, hi = float(lo), float(hi)
    d = max(_decimals(hi - lo, 2), _decimals(v, least) if v != 0 else 0)
    d = min(d, _decimals(v, sig + 1)) if v != 0 else d

    def f(x: float) -> str:  # never "-0": a value that rounds to zero is 0
        text = f"{x:.{d}f}"
        return text.lstrip("-") if float(text) == 0 else text

    return f"{f(v)} [{f(lo)}, {f(hi)}]"


@dataclass
class _Column:
    head: str
    cells: list[str]
    right: bool = True
    #: 0: always shown; higher: dropped first when the board is too wide; None: wide only.
    drop: int | None = 0

    def width(self) -> int:
        return max([len(self.head), *map(len, self.cells)])


def _ci(summ: pd.DataFrame, m: str, scale: float = 1.0, least: int = 2) -> list[str]:
    cols = [f"{m}", f"{m}_lo", f"{m}_hi"]
    return [interval_text(*(scale * float(x) if _finite(x) else math.nan for x in r),
                          least=least) for r in summ.reindex(columns=cols).to_numpy()]


def _plain(values: Sequence[Any], fmt: Callable[[float], str]) -> list[str]:
    return [fmt(float(v)) if _finite(v) else "" for v in values]


def _columns(summ: pd.DataFrame, ranked: bool, name_width: int) -> list[_Column]:
    def short(n: str) -> str:
        return n if len(n) <= name_width else n[:name_width - 1] + "~"

    def p(v: float) -> str:
        return f"{v:.2g}" if v >= 1e-3 else f"{v:.1e}"

    cols = []
    if ranked:
        cols.append(_Column("rank", _plain(summ["rank"], lambda v: f"{v:.0f}")))
    cols += [
        _Column("estimator", [short(str(n)) for n in summ["estimator"]], right=False),
        _Column("version", [str(v) for v in summ["version"]], right=False, drop=None),
        _Column("score", _ci(summ, "score", least=1)),
        _Column("median nRMSE", _ci(summ, "nrmse_median")),
        _Column("RMSE (mm)", _ci(summ, "rmse_m_median", 1e3), drop=None),
        _Column("param. error (%)", _ci(summ, "param_error_pct_median"), drop=2),
        _Column("|IRI error| (%)", _ci(summ, "iri_error_pct_median"), drop=3),
        _Column("class right (%)", _plain(summ["class_agreement_pct"], lambda v: f"{v:.0f}"),
                drop=None),
        _Column("failed", [f"{int(f)}/{int(n)}" for f, n in zip(
            summ["failures"], summ["scenarios"], strict=True)]),
        _Column("CPU (s)", _plain(summ["cpu_s_median"], lambda v: f"{v:.3g}"), drop=1),
        _Column("wall (s)", _plain(summ["wall_s_mean"], lambda v: f"{v:.3g}"), drop=None),
    ]
    if ranked:
        cols.append(_Column("p vs above", _plain(summ["p_above"], p), drop=None))
    return cols


def _table(cols: list[_Column], anchors: np.ndarray, gap: str = "  ") -> list[str]:
    widths = [c.width() for c in cols]

    def line(cells: Sequence[str]) -> str:
        return gap.join(c.rjust(w) if col.right else c.ljust(w)
                        for c, w, col in zip(cells, widths, cols, strict=True)).rstrip()

    out = [line([c.head for c in cols]), gap.join("-" * w for w in widths)]
    rows = list(range(len(anchors)))
    for i in [r for r in rows if not anchors[r]] + [r for r in rows if anchors[r]]:
        if anchors[i] and (i == 0 or not anchors[i - 1]) and not anchors.all():
            out.append("")  # the runner's anchor rows, unranked, below the competitors
        out.append(line([c.cells[i] for c in cols]))
    return out


def _fit(summ: pd.DataFrame, ranked: bool, wide: bool, width: int) -> list[str]:
    """The table's lines: every column when ``wide``; otherwise the default columns,
    dropping the least needed and then shortening long names until it fits ``width``."""
    anchors = summ["estimator"].isin(UPPER_NAMES).to_numpy()
    if wide:
        return _table(_columns(summ, ranked, 10**6), anchors)
    name_width = _NAME
    while True:
        cols = [c for c in _columns(summ, ranked, name_width) if c.drop is not None]
        lines = _table(cols, anchors)
        while max(map(len, lines)) > width and any(c.drop for c in cols):
            cols.remove(max((c for c in cols if c.drop), key=lambda c: c.drop or 0))
            lines = _table(cols, anchors)
        if max(map(len, lines)) <= width or name_width <= 8:
            return lines
        name_width -= 4


def _legend(summ: pd.DataFrame, lower: str, upper: str) -> str:
    """One line: the score's anchors, what the runner's anchor rows are, the intervals."""
    names = set(summ["estimator"]) if len(summ) else set()
    parts = [f"score: 0 = {lower}, 100 = {upper}"]
    parts += [f"{a}: {_ANCHOR_WORDS[a]}" for a in (UPPER, ORACLE) if a in names]
    parts.append("[a, b]: 95 % interval")
    return " | ".join(parts)


def _wrap(text: str, width: int, prefix: str = "") -> list[str]:
    return textwrap.wrap(text, width, initial_indent=prefix,
                         subsequent_indent=" " * len(prefix)) or [prefix.rstrip()]


def leaderboard_text(b: Any, lower: str, upper: str, *, wide: bool = False,
                     width: int = WIDTH, environment: str = "") -> str:
    """The :class:`~roadbench.bench.reporting.leaderboard.Board` ``b`` for a terminal: a title line,
    the summary table, the legend, the notes (each once), the failures. Every line is at
    most ``width`` characters unless ``wide`` (every column, names and errors in full,
    the numerical ``environment``); ranks only where the summary has them."""
    summ = b.summary
    n_scn = b.df["scenario"].nunique() if len(b.df) else 0
    out = [f"roadbench leaderboard: {len(summ)} estimators on {n_scn} scenarios"]
    if not len(summ):
        return "\n".join([*out, *(line for n in b.notes for line in _wrap(n, width, "note: "))])
    ranked = bool(summ["rank"].notna().any())
    out += ["", *_fit(summ, ranked, wide, width), "", _legend(summ, lower, upper)]
    if ranked:
        out += _wrap("rank: failures last, then median nRMSE; shared unless a paired "
                     f"Wilcoxon test (Holm, α = {ALPHA}) separates the two", width)
    for n in b.notes:
        out += _wrap(n, width if not wide else 10**6, "note: ")
    if wide and environment:
        out += _wrap(f"computed with: {environment}", 10**6)
    failures = b.df[b.df["status"] != "ok"] if len(b.df) else b.df
    if len(failures):
        out += ["", f"failures ({len(failures)}):"]
        shown = failures if wide else failures.head(10)
        for r in shown.itertuples():
            line = f"  {r.estimator}  {r.scenario}  {r.status}: {r.error}".replace("\n", " ")
            out.append(line if wide or len(line) <= width else line[:width - 1] + "~")
        if len(shown) < len(failures):
            out.append(f"  ... and {len(failures) - len(shown)} more (--wide for all)")
    out += ["", "breakdowns by axis, the paired tests and every row: --format html or md"
            + ("" if wide else "; every column: --wide")]
    return "\n".join(out)


def online_text(summ: pd.DataFrame, *, wide: bool = False, width: int = WIDTH) -> str:
    """The online track's section for a terminal, from
    :func:`roadbench.bench.running.online.online_summary` (empty when ``summ`` is)."""
    if summ.empty:
        return ""

    def g(v: float) -> str:
        return f"{v:.4g}"

    cols = [
        _Column("online estimator", [str(n) for n in summ["estimator"]], right=False),
        _Column("failed", [f"{int(f)}/{int(n)}" for f, n in zip(
            summ["failures"], summ["scenarios"], strict=True)]),
        _Column("median nRMSE", _plain(summ["nrmse_median"], g)),
        _Column("offline counterpart", [str(n) for n in summ["offline"]], right=False),
        _Column("its median nRMSE", _plain(summ["offline_nrmse_median"], g)),
    ]
    if wide:
        cols.insert(3, _Column("median RMSE (mm)", _plain(1e3 * summ["rmse_m_median"], g)))
        cols.append(_Column("its median RMSE (mm)",
                            _plain(1e3 * summ["offline_rmse_m_median"], g)))
    lines = _table(cols, np.zeros(len(summ), bool))
    note = ("online track (causal, scored through RoadProfile-v0 chunks); the offline "
            "counterpart's median is over the scenarios both ran")
    return "\n".join([*_wrap(note, width if not wide else 10**6), "", *lines])
