"""The leaderboard's figures as PNG bytes, each with a caption in words.

Every estimator keeps one colour, marker and line style across figures; curves on a
categorical axis are dodged sideways a little so that two estimators with the same
values (``mve-cuckoo`` and ``mve-pso`` reach the same minimum) both stay visible;
legends sit outside the data.
"""

from __future__ import annotations

import io
from dataclasses import dataclass

import numpy as np
import pandas as pd

from roadbench.bench.reporting.profiles import pareto_front, performance_profile
from roadbench.bench.running.anchors import UPPER

__all__ = ["Figure", "figures", "styles", "AXES"]

#: Breakdown axes: column → axis label.
AXES = {"speed": "speed (m/s)", "road_class": "ISO 8608 road class", "noise_pct": "noise (%)"}

_MARKERS = ["o", "s", "^", "D", "v", "P", "X", "<", ">", "h", "*", "p"]
_LINES = ["-", "--", "-.", ":", (0, (5, 1)), (0, (3, 1, 1, 1, 1, 1))]


@dataclass(frozen=True)
class Figure:
    """One figure: file stem, caption (a sentence), PNG bytes."""

    name: str
    caption: str
    png: bytes


def styles(names: list[str]) -> dict[str, dict]:
    """Matplotlib style (colour, marker, line style) of each name; the upper anchor is
    black and dashed. Returns ``{name: kwargs}``."""
    import matplotlib

    cmap = matplotlib.colormaps["tab10"]
    out = {}
    others = [n for n in sorted(names) if n != UPPER]
    for i, n in enumerate(others):
        out[n] = {"color": cmap(i % 10), "marker": _MARKERS[i % len(_MARKERS)],
                  "ls": _LINES[i % len(_LINES)], "mfc": "none" if i % 2 else None}
    out[UPPER] = {"color": "k", "marker": "*", "ls": "--", "mfc": None}
    return out


def _png(fig) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()


def _legend(ax) -> None:
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0,
              frameon=False)


def figures(ok: pd.DataFrame, errors: pd.DataFrame, cost: pd.Series,
            accuracy: pd.Series, metric_label: str = "median nRMSE of the profile"
            ) -> list[Figure]:
    """The breakdowns by speed, class and noise (medians of ``ok`` rows' nRMSE), the
    performance profile of ``errors`` (scenarios × competitors) and accuracy
    (``accuracy``, median nRMSE) against median CPU time per estimate (``cost``, s) with
    the Pareto front. Returns the figures that have data."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = sorted(set(ok["estimator"]) | set(errors.columns) | set(cost.index))
    st = styles(names)
    out: list[Figure] = []
    for by, label in AXES.items():
        if by not in ok.columns or ok.empty:
            continue
        table = ok.assign(nrmse=pd.to_numeric(ok["nrmse"], errors="coerce")).pivot_table(
            index="estimator", columns=by, values="nrmse", aggfunc="median")
        if table.empty:
            continue
        fig, ax = plt.subplots(figsize=(7.4, 3.6), constrained_layout=True)
        x = np.arange(table.shape[1], dtype=float)
        k = len(table)
        for j, (name, series) in enumerate(table.iterrows()):
            dodge = 0.25 * (j - (k - 1) / 2) / max(k - 1, 1)
            # earlier curves are drawn wider, so one that coincides with a later one peeks out
            ax.plot(x + dodge, series.to_numpy(float), label=name, ms=6,
                    lw=2.6 - 1.4 * j / max(k - 1, 1), **st[name])
        ax.set_xticks(x, [f"{c:g}" if isinstance(c, float) else str(c) for c in table.columns])
        ax.set_xlabel(label)
        ax.set_ylabel(metric_label)
        ax.set_yscale("log")
        ax.grid(alpha=0.3, which="both")
        _legend(ax)
        out.append(Figure(
            f"nrmse_vs_{by}",
            f"Median profile error (nRMSE, dimensionless; lower is better) of each estimator "
            f"by {label}, over the scenarios of each value; points are shifted sideways a "
            f"little so that coinciding curves stay visible.", _png(fig)))
    prof = performance_profile(errors)
    if not prof.empty and len(prof.columns) > 1:
        fig, ax = plt.subplots(figsize=(7.4, 3.6), constrained_layout=True)
        taus = prof.index.to_numpy()
        k = len(prof.columns)
        for j, name in enumerate(prof.columns):
            s = {k: v for k, v in st[name].items() if k != "marker" and k != "mfc"}
            ax.step(taus, prof[name].to_numpy(), where="post", label=name,
                    lw=3.0 - 1.8 * j / max(k - 1, 1), **s)
        ax.set_xscale("log")
        ax.set_xlim(1.0, max(2.0, float(taus.max()) * 1.05))
        ax.set_ylim(0, 1.02)
        ax.set_xlabel("τ: error within a factor τ of the best estimator on the scenario")
        ax.set_ylabel("fraction of scenarios")
        ax.grid(alpha=0.3, which="both")
        _legend(ax)
        out.append(Figure(
            "performance_profile",
            "Performance profile (Dolan and Moré): for each estimator, the fraction of "
            "scenarios on which its nRMSE is within a factor τ of the best competitor's on "
            "that scenario; higher and further left is better, the value at τ = 1 is how "
            "often it is the best. Earlier curves in the legend are drawn wider, so that "
            "coinciding curves both show.", _png(fig)))
    both = pd.DataFrame({"c": cost, "e": accuracy}).replace([np.inf, -np.inf], np.nan).dropna()
    both = both[both["c"] > 0]
    if len(both):
        front = pareto_front(both["c"], both["e"])
        fig, ax = plt.subplots(figsize=(7.4, 3.6), constrained_layout=True)
        for name, r in both.iterrows():
            ax.plot([r["c"]], [r["e"]], ls="none", ms=8, label=name,
                    **{k: v for k, v in st[name].items() if k != "ls"})
        if len(front) > 1:
            ax.plot(both.loc[front, "c"], both.loc[front, "e"], color="0.5", lw=1, ls=":",
                    zorder=0, label="Pareto front")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("median CPU time per estimate (s)")
        ax.set_ylabel(metric_label)
        ax.grid(alpha=0.3, which="both")
        _legend(ax)
        out.append(Figure(
            "accuracy_vs_cpu",
            "Accuracy against cost: median nRMSE (lower is better) against the median CPU "
            "seconds one estimate takes; the dotted line joins the Pareto front, the "
            f"estimators no other beats on both ({', '.join(front)}).", _png(fig)))
    return out
