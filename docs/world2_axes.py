"""Per-axis table of a world-2 run and the oracle check (issue 16, items 6 and 7).

    python docs/world2_axes.py RUN_DIR [ESTIMATOR ...]

For each axis (class, speed, noise, vehicle, sensor) and value: the median nRMSE of
each estimator over the scenarios where all of them have an ok row, and in brackets the
medians of each seed separately (the seed-to-seed range). Then, for the oracle
and the reference, whether each axis moves the median by more than that spread, with a
Mann-Whitney test (each world-2 scenario is its own road: independent draws); last, per
estimator, the share of scenarios on which its nRMSE is more than 5 % below the
oracle's (issue 16 item 6: if it is above 5 %, the oracle is wrong).
"""

from __future__ import annotations

import sys

import numpy as np
import pandas as pd

from roadbench.bench.reporting.leaderboard import newest_per_place
from roadbench.bench.running.store import ResultsStore
from roadbench.scenarios.scenario import Scenario

AXES = ("road_class", "speed", "noise_pct", "vehicle", "sensor")


def frame(run_dir: str) -> pd.DataFrame:
    df = newest_per_place(ResultsStore(run_dir).frame())  # the board's row of each place
    df = df[df["status"] == "ok"].copy()
    sc = [Scenario.parse(s) for s in df["scenario"]]
    for ax in AXES + ("seed",):
        df[ax] = [getattr(s, ax) for s in sc]
    df["nrmse"] = pd.to_numeric(df["nrmse"])
    return df


def table(df: pd.DataFrame, names: list[str]) -> str:
    lines = ["| axis | value | " + " | ".join(names) + " |",
             "|---|---|" + "---|" * len(names)]
    for ax in AXES:
        for value, g in df.groupby(ax):
            cells = []
            for n in names:
                e = g[g["estimator"] == n]
                if e.empty:
                    cells.append("—")
                    continue
                by_seed = e.groupby("seed")["nrmse"].median()
                rng = "–".join(f"{by_seed.get(s, float('nan')):.3g}" for s in sorted(by_seed.index))
                cells.append(f"{e['nrmse'].median():.3g} [{rng}] (n={len(e)})")
            lines.append(f"| {ax} | {value} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _median_ci(x: np.ndarray, rng: np.random.Generator, n_boot: int = 2000) -> tuple:
    x = np.asarray(x, float)
    boot = np.median(x[rng.integers(0, len(x), size=(n_boot, len(x)))], axis=1)
    return tuple(np.percentile(boot, [2.5, 97.5]))


def axis_tests(df: pd.DataFrame, name: str) -> str:
    """Is each axis informative for ``name``? Every world-2 scenario is its own road, so
    the scenarios are independent draws and two values of an axis are two independent
    samples (the other axes balanced): for each value against the axis's first, the
    ratio of the medians, each side's median with its 95 % bootstrap interval (2000
    resamples of the scenarios, seed 0; "beyond the spread" when the two intervals do not
    overlap) and a two-sided Mann-Whitney U test, Holm-adjusted over the comparisons. The
    class is also compared within each sensor grade, where its effect (through the
    sensor's absolute floors) would show."""
    import numpy as np
    from scipy.stats import mannwhitneyu

    rng = np.random.default_rng(0)
    e = df[df["estimator"] == name]
    groups = []
    for ax in AXES:
        values = sorted(e[ax].unique(), key=str)
        if ax == "vehicle" and "paper" in values:  # the paper's vehicle first
            values = ["paper"] + [v for v in values if v != "paper"]
        for val in values[1:]:
            groups.append((ax, f"{val} / {values[0]}", e[e[ax] == values[0]], e[e[ax] == val]))
    for sen in sorted(e["sensor"].unique()):
        w = e[e["sensor"] == sen]
        groups.append((f"road_class ({sen})", "C / A", w[w["road_class"] == "A"],
                       w[w["road_class"] == "C"]))
    rows = []
    for ax, label, a, b in groups:
        ca, cb = _median_ci(a["nrmse"], rng), _median_ci(b["nrmse"], rng)
        beyond = cb[0] > ca[1] or cb[1] < ca[0]
        p = mannwhitneyu(b["nrmse"], a["nrmse"], alternative="two-sided").pvalue
        rows.append([ax, label, b["nrmse"].median() / a["nrmse"].median(),
                     (a["nrmse"].median(), *ca), (b["nrmse"].median(), *cb), beyond, p,
                     len(a), len(b)])
    order = np.argsort([r[6] for r in rows])
    m = len(rows)
    holm, running = [0.0] * m, 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * rows[i][6]))
        holm[i] = running
    fmt = lambda t: f"{t[0]:.3g} ({t[1]:.3g}–{t[2]:.3g})"  # noqa: E731
    lines = [f"{name}: does each axis move the median nRMSE?",
             "| axis | values | ratio of medians | median (first) | median (this) "
             "| beyond the spread | Mann-Whitney p (Holm) | n |",
             "|---|---|---|---|---|---|---|---|"]
    for r, h in zip(rows, holm, strict=True):
        lines.append(f"| {r[0]} | {r[1]} | {r[2]:.3g} | {fmt(r[3])} | {fmt(r[4])} | "
                     f"{'yes' if r[5] else 'no'} | {r[6]:.2g} ({h:.2g}) | {r[7]}+{r[8]} |")
    return "\n".join(lines)


def oracle_check(df: pd.DataFrame, names: list[str]) -> str:
    o = df[df["estimator"] == "oracle"].set_index("scenario")["nrmse"]
    out = []
    for n in names:
        if n in ("oracle",):
            continue
        e = df[df["estimator"] == n].set_index("scenario")["nrmse"]
        common = e.index.intersection(o.index)
        below = (e[common] < 0.95 * o[common])
        worst = (e[common] / o[common]).min() if len(common) else float("nan")
        out.append(f"- {n}: {int(below.sum())} of {len(common)} scenarios more than 5 % below "
                   f"the oracle ({100 * below.mean():.1f} %); lowest ratio to the oracle "
                   f"{worst:.3f}")
    return "\n".join(out)


if __name__ == "__main__":
    run_dir = sys.argv[1]
    names = sys.argv[2:] or ["oracle", "reference", "mve-nominal"]
    df = frame(run_dir)
    sets = [set(df.loc[df["estimator"] == n, "scenario"]) for n in names]
    common = set.intersection(*sets) if sets else set()
    print(f"{df['scenario'].nunique()} scenarios with ok rows in {run_dir}; "
          f"{len(common)} with an ok row of every one of {', '.join(names)}\n")
    print(table(df[df["scenario"].isin(common)], names))
    print()
    for n in ("oracle", "reference"):
        if n in names:
            print(axis_tests(df, n))
            print()
    print(oracle_check(df, names))
