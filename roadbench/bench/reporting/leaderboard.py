"""The leaderboard: per-estimator summaries, breakdowns, plots, and the CI check."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from roadbench.bench.reporting.axes import axes_of, axis_breakdown
from roadbench.bench.reporting.check import CheckReport, check
from roadbench.bench.reporting.evaluations import hidden_notes, redact, split
from roadbench.bench.reporting.statistics import (
    ALPHA,
    MARGIN,
    N_BOOT,
    SEED,
    PairedTest,
    _nanmedian_rows,
    bootstrap_indices,
    bootstrap_interval,
    can_separate,
    condition_of,
    pairwise,
    shared_ranks,
    smallest_p,
)
from roadbench.bench.running.anchors import LOWER, ORACLE, UPPER, anchor_problems, upper_anchor
from roadbench.bench.running.capabilities import NOT_APPLICABLE, split_not_applicable
from roadbench.bench.running.scoring import SCORE_COLUMNS
from roadbench.bench.running.store import RESULTS_FILE, ResultsStore
from roadbench.scenarios.suites import STANDARD_SUITES

__all__ = [
    "load_results",
    "summary",
    "breakdown",
    "render",
    "render_text",
    "check",
    "CheckReport",
    "NAIVE",
    "publish",
    "board",
    "Board",
    "comparisons",
    "error_matrix",
    "BOARD_COLUMNS",
    "ROW_EXTRA_COLUMNS",
]

#: The naive baseline the score is normalised against (0 = as bad as it, 100 = the upper
#: anchor: the oracle where the rows have one, else the reference; ``upper_anchor``).
NAIVE = LOWER
REFERENCE = UPPER
_METRICS = ("rmse_m", "nrmse", "param_error_pct", "iri_error_pct")
_NUMERIC = {*_METRICS, "wall_s", "cpu_s", "rmse_front_m", "rmse_rear_m", "rmse_raw_m",
            "iri_true", "iri_est", "speed", "noise_pct"}


#: The fields that place a result on a board: a row's key without the code and version
#: that computed it. A store resumed after the code changed holds the old rows beside the
#: new ones; the board shows the newest of each place.
PLACE = ("estimator", "scenario", "options", "vehicle_sha256", "scenario_config",
         "key_fingerprint", "track", "chunk")


def newest_per_place(df: pd.DataFrame) -> pd.DataFrame:
    """The last-written row of every :data:`PLACE` in ``df`` (rows in store order)."""
    cols = [c for c in PLACE if c in df.columns]
    return df[~df[cols].astype(str).duplicated(keep="last")] if cols else df


def load_results(path: str | Path, secret=None) -> pd.DataFrame:
    """Result rows of a run directory (its results.jsonl) or a CSV written by
    ``roadbench leaderboard --format csv``; one row per place on the board (the newest
    computation of it, :func:`newest_per_place`), DESIGN.md columns first.
    Hidden rows of a run directory are read only if they verify under ``secret``
    (:class:`~roadbench.bench.running.store.UnverifiedRowsError` otherwise)."""
    path = Path(path)
    if not path.exists():
        raise ValueError(f"{path}: no such run directory or results file")
    if path.is_dir():
        if not (path / RESULTS_FILE).exists():
            raise ValueError(f"{path} holds no {RESULTS_FILE}: not a roadbench run directory")
        df = newest_per_place(ResultsStore(path, secret=secret).frame())
    elif path.suffix == ".csv":
        if not path.exists():
            raise ValueError(f"results file not found: {path}")
        df = pd.read_csv(path, keep_default_na=True)
    else:
        raise ValueError(f"{path}: expected a run directory or a .csv of results")
    missing = [c for c in ("estimator", "version", "scenario", "status") if c not in df.columns]
    if missing:
        raise ValueError(f"{path}: missing column(s) {', '.join(missing)}")
    for c in SCORE_COLUMNS:
        if c not in df.columns:
            df[c] = np.nan
    extra = sorted(c for c in df.columns if c not in SCORE_COLUMNS)
    df = df[list(SCORE_COLUMNS) + extra]
    for c in df.columns:  # a column with no value at all reads back as None objects
        if c in _NUMERIC or (c.startswith("err_") and c.endswith("_pct")):
            df[c] = pd.to_numeric(df[c], errors="coerce")
    df["error"] = df["error"].astype(object).fillna("")  # all-NaN reads back as float
    return df.sort_values(["estimator", "scenario"]).reset_index(drop=True)


def _score(err: pd.Series, naive: pd.Series, ref: pd.Series) -> float:
    """100 × (naive − est) / (naive − reference) on the median, over shared scenarios."""
    n, r, e = (float(pd.to_numeric(x, errors="coerce").median()) for x in (naive, ref, err))
    if not np.isfinite(n) or not np.isfinite(r) or n <= r:
        return math.nan
    return float(100.0 * (n - e) / (n - r))


def _shared_scenarios(df: pd.DataFrame) -> set[str]:
    """The scenarios every estimator in ``df`` has a row for (ok or not)."""
    sets = [set(g["scenario"]) for _, g in df.groupby("estimator")]
    return set.intersection(*sets) if sets else set()


def narrow_estimators(df: pd.DataFrame) -> dict[str, int]:
    """Competitors that did not run every scenario the lower anchor ran (an estimator
    that declares fewer sensor grades, say): name → its number of scenarios. They are
    not ranked (:func:`summary`): on their own subset they could not be compared like for
    like with the others, and letting them shrink the shared scenarios would rank the
    rest on that subset. Empty when the rows hold no lower anchor."""
    if not len(df) or NAIVE not in set(df["estimator"]):
        return {}
    base = set(df.loc[df["estimator"] == NAIVE, "scenario"])
    return {name: int(g["scenario"].nunique()) for name, g in df.groupby("estimator")
            if name not in (REFERENCE, ORACLE) and not base <= set(g["scenario"])}


def error_matrix(df: pd.DataFrame, metric: str = "nrmse") -> tuple[pd.DataFrame, pd.DataFrame]:
    """``(errors, present)``: scenarios × estimators frames of ``metric`` (NaN where the
    row failed or is missing; IRI error as its absolute value) and of whether a row exists.
    """
    vals = pd.to_numeric(df[metric], errors="coerce").where(df["status"] == "ok")
    if metric == "iri_error_pct":
        vals = vals.abs()
    d = pd.DataFrame({"scenario": df["scenario"], "estimator": df["estimator"], "v": vals})
    errors = d.pivot_table(index="scenario", columns="estimator", values="v",
                           aggfunc="first", dropna=False)
    present = d.assign(x=1.0).pivot_table(index="scenario", columns="estimator", values="x",
                                          aggfunc="first", dropna=False)
    errors = errors.reindex(index=present.index, columns=present.columns)
    errors.columns.name = present.columns.name = None
    return errors.astype(float), present.notna()


def _boot_score(idx: np.ndarray, est: np.ndarray, naive: np.ndarray, ref: np.ndarray
                ) -> tuple[float, float]:
    """Bootstrap interval of the score, the three medians taken on each resample."""
    common = np.isfinite(est) & np.isfinite(naive) & np.isfinite(ref)
    e, n, r = (np.where(common, a, np.nan) for a in (est, naive, ref))

    def stat(_: np.ndarray) -> np.ndarray:
        med = [_nanmedian_rows(np.append(a, np.nan)[idx]) for a in (e, n, r)]
        with np.errstate(divide="ignore", invalid="ignore"):
            out = 100.0 * (med[1] - med[0]) / (med[1] - med[2])
        return np.where(med[1] > med[2], out, np.nan)

    return bootstrap_interval(e, idx, stat)


def comparisons(df: pd.DataFrame, margin: float = MARGIN) -> list[PairedTest]:
    """Paired Wilcoxon tests of nRMSE between every two estimators of ``df`` over the
    scenarios both ran (failures count as worse than any success; ties within ``margin``),
    Holm-corrected over all pairs (:func:`roadbench.bench.reporting.statistics.pairwise`)."""
    errors, present = error_matrix(df, "nrmse")
    return pairwise(errors, present, margin)


def summary(df: pd.DataFrame, n_boot: int = N_BOOT, seed: int = SEED,
            tests: list[PairedTest] | None = None) -> pd.DataFrame:
    """One row per estimator: counts, mean and median of the metrics (IRI error as an
    absolute value), the share of scenarios whose ISO 8608 class it got right, failures,
    time, the position, the rank and the normalised score.

    Position is like for like: competitors (not the reference) are ordered by any failure,
    then by median nRMSE on the scenarios that every estimator in ``df`` has a row for
    (``shared_scenarios`` and ``nrmse_median_shared``), so an estimator run on an easier
    subset cannot rank above one run on the whole suite; a competitor that did not run
    every scenario of the lower anchor (:func:`narrow_estimators`) is not ranked and does
    not shrink that set. The rank is shared: walking down
    the positions, an estimator takes the rank of the group leader above it unless their
    paired test (``tests``, default :func:`comparisons`) is significant
    (:func:`roadbench.bench.reporting.statistics.shared_ranks`); ``p_above`` is the Holm-adjusted
    p-value against the competitor just above. Each headline figure ``F`` (median nRMSE,
    RMSE (m), parameter error (%), IRI error (%), score) has a 95 % bootstrap interval
    ``F_lo``, ``F_hi`` over scenarios and over seeds within a condition (``n_boot``
    resamples from ``seed``, the same resamples for every estimator)."""
    ok = df[df["status"] == "ok"]
    narrow = narrow_estimators(df)
    shared = _shared_scenarios(df[~df["estimator"].isin(narrow)])
    upper = upper_anchor(df)
    rows = []
    by_scn = {name: g.set_index("scenario")["nrmse"] for name, g in ok.groupby("estimator")}
    mats = {m: error_matrix(df, m)[0] for m in _METRICS} if len(df) else {}
    scn = mats["nrmse"].index if mats else pd.Index([])
    idx = bootstrap_indices([condition_of(s) for s in scn], n_boot, seed)
    for name, g in df.groupby("estimator"):
        good = g[g["status"] == "ok"]
        row = {
            "estimator": name,
            "version": ",".join(sorted(map(str, g["version"].unique()))),
            "scenarios": len(g),
            "failures": int((g["status"] != "ok").sum()),
        }
        for m in _METRICS:
            vals = pd.to_numeric(good[m], errors="coerce")
            if m == "iri_error_pct":  # signed per row; summarised as absolute error
                vals = vals.abs()
            row[f"{m}_mean"] = vals.mean()
            row[f"{m}_median"] = vals.median()
            row[f"{m}_median_lo"], row[f"{m}_median_hi"] = bootstrap_interval(
                mats[m][name].to_numpy(), idx)
        on_shared = g[g["scenario"].isin(shared)]
        row["shared_scenarios"] = len(shared)
        row["nrmse_median_shared"] = pd.to_numeric(
            on_shared.loc[on_shared["status"] == "ok", "nrmse"], errors="coerce").median()
        row["wall_s_mean"] = pd.to_numeric(good["wall_s"], errors="coerce").mean()
        cpu = pd.to_numeric(good["cpu_s"], errors="coerce")
        row["cpu_s_median"] = (cpu if cpu.notna().any() else
                               pd.to_numeric(good["wall_s"], errors="coerce")).median()
        classes = good[["class_true", "class_est"]].dropna()
        classes = classes[classes["class_true"].astype(str) != ""]
        row["class_agreement_pct"] = (
            100.0 * float((classes["class_true"] == classes["class_est"]).mean())
            if len(classes) else math.nan
        )
        mine = by_scn.get(name)
        naive, ref = by_scn.get(NAIVE), by_scn.get(upper)
        row["score_lo"] = row["score_hi"] = math.nan
        if mine is not None and naive is not None and ref is not None:
            common = mine.index.intersection(naive.index).intersection(ref.index)
            row["score"] = _score(mine[common], naive[common], ref[common])
            if np.isfinite(row["score"]):
                e = mats["nrmse"]
                row["score_lo"], row["score_hi"] = _boot_score(
                    idx, e[name].to_numpy(), e[NAIVE].to_numpy(), e[upper].to_numpy())
        else:
            row["score"] = math.nan
        rows.append(row)
    out = pd.DataFrame(rows)
    if out.empty:
        return out
    # competitors ordered by (any failure, median nRMSE) on the shared scenarios;
    # the reference is not ranked
    out["_fail"] = out["failures"] > 0
    out["_ref"] = out["estimator"].isin((REFERENCE, ORACLE, *narrow))
    out = out.sort_values(["_ref", "_fail", "nrmse_median_shared", "estimator"],
                          na_position="last", kind="mergesort").reset_index(drop=True)
    out["position"] = np.where(out["_ref"], np.nan, np.cumsum(~out["_ref"].to_numpy()))
    tests = comparisons(df) if tests is None else tests
    order = out.loc[~out["_ref"], "estimator"].tolist()
    ranks = shared_ranks(order, tests)
    holm_p = {}
    for t in tests:
        holm_p[(t.a, t.b)] = holm_p[(t.b, t.a)] = t.p_holm
    out["rank"] = [float(ranks[n]) if n in ranks else math.nan for n in out["estimator"]]
    above = [math.nan] + [holm_p.get(pair, math.nan) for pair in zip(order[:-1], order[1:],
                                                                        strict=True)]
    out["p_above"] = out["estimator"].map(dict(zip(order, above, strict=True))).astype(float)
    return out.drop(columns=["_fail", "_ref"])


def breakdown(df: pd.DataFrame, by: str, metric: str = "nrmse") -> pd.DataFrame:
    """Median ``metric`` per estimator (rows) and value of ``by`` (columns)."""
    ok = df[df["status"] == "ok"].copy()
    ok[metric] = pd.to_numeric(ok[metric], errors="coerce")
    return ok.pivot_table(index="estimator", columns=by, values=metric, aggfunc="median")


#: Estimator-level columns the CSV of rows gains (each row carries its estimator's figures).
BOARD_COLUMNS = (
    "rank", "position", "score", "score_lo", "score_hi", "nrmse_median", "nrmse_median_lo",
    "nrmse_median_hi", "param_error_pct_median", "param_error_pct_median_lo",
    "param_error_pct_median_hi", "iri_error_pct_median", "iri_error_pct_median_lo",
    "iri_error_pct_median_hi", "p_above",
)
#: Row-level columns the CSV gains: the bootstrap cluster, the ratio to the scenario's best.
ROW_EXTRA_COLUMNS = ("condition", "perf_ratio")


@dataclass
class Board:
    """Everything the renderers show, computed once from the rows: the rows ``df``, the
    ``summary``, the paired ``tests``, the ``notes`` (why a score is blank)."""

    df: pd.DataFrame
    summary: pd.DataFrame
    tests: list[PairedTest]
    notes: list[str]


def board(df: pd.DataFrame, n_boot: int = N_BOOT, seed: int = SEED) -> Board:
    """The leaderboard of the rows ``df``: a :class:`Board`. Never raises on odd but
    well-formed rows (one estimator, one scenario, all failures, NaN figures): what cannot
    be computed is NaN and said in ``notes``."""
    df = df.drop(columns=[c for c in BOARD_COLUMNS + ROW_EXTRA_COLUMNS if c in df.columns])
    df, notes = split_not_applicable(df)  # not run, not failed: in no figure
    if df.empty:
        return Board(df, pd.DataFrame(), [], [*notes, "no result rows"])
    tests = comparisons(df)
    summ = summary(df, n_boot, seed, tests)
    if summ["score"].isna().any() or not np.isfinite(summ["score"]).any():
        notes += anchor_problems(df, NAIVE, upper_anchor(df))
    n_ok = int((df["status"] == "ok").sum())
    if n_ok == 0:
        notes.append("no successful row: every estimate failed (reasons under Failures)")
    elif not np.isfinite(pd.to_numeric(df["nrmse"], errors="coerce")).any():
        notes.append("no finite nRMSE in these rows: medians and intervals are blank")
    if df["scenario"].nunique() < 2:
        notes.append("fewer than two scenarios: no bootstrap interval or paired test is "
                     "possible, so the intervals and p-values are blank")
    base = set(df.loc[df["estimator"] == NAIVE, "scenario"])
    for name, n in narrow_estimators(df).items():
        missing = len(base - set(df.loc[df["estimator"] == name, "scenario"]))
        notes.append(f"not ranked: {name} ran {n} scenario(s) and not {missing} of the "
                     f"{len(base)} the lower anchor {NAIVE} ran; its figures are over its own "
                     "scenarios, so they compare with the others' only where the axes (e.g. "
                     "by sensor grade) match")
    if summ["estimator"].nunique() < 2:
        notes.append("a single estimator: nothing to compare it with")
    elif tests and not can_separate(tests):  # everyone "rank 1" would say nothing
        summ["rank"] = math.nan
        if df["scenario"].nunique() >= 2:
            notes.append(_no_ranks_note(tests, df.get("world", pd.Series([1]))))
    return Board(df, summ, tests, notes)


def _no_ranks_note(tests: list[PairedTest], worlds: pd.Series) -> str:
    """Why a board shows no ranks (statistics.can_separate); names the rows' standard suite."""
    world = pd.to_numeric(worlds, errors="coerce").fillna(1).max()  # no world: world 1
    n = max(t.n for t in tests)
    m = sum(bool(np.isfinite(t.p)) for t in tests)
    p = smallest_p(n)
    holm = f", {min(1.0, m * p):.3g} after Holm's correction over {m} pairs" if m > 1 else ""
    return (f"no ranks: with {n} scenarios the paired test cannot separate any two "
            f"estimators (the smallest possible Wilcoxon p is {p:.3g}{holm}; α = {ALPHA}); "
            "rows are in order of median nRMSE. A larger suite (e.g. "
            f"{STANDARD_SUITES.get(world, 'standard-w3')}) ranks them.")


def _with_board_columns(b: Board) -> pd.DataFrame:
    """The rows with ``ROW_EXTRA_COLUMNS`` and the estimator's ``BOARD_COLUMNS`` appended
    (every original column kept, in order)."""
    from roadbench.bench.reporting.profiles import error_ratios

    df = b.df.copy()
    df["condition"] = df["scenario"].map(condition_of)
    errors, _ = error_matrix(df, "nrmse") if len(df) else (pd.DataFrame(), None)
    comp = [c for c in errors.columns if c != REFERENCE]
    ratio = error_ratios(errors[comp]) if comp else pd.DataFrame()
    look = ratio.stack().to_dict() if not ratio.empty else {}
    df["perf_ratio"] = [look.get((s, e), math.nan) if st == "ok" else math.nan
                        for s, e, st in zip(df["scenario"], df["estimator"], df["status"],
                                            strict=True)]
    df["perf_ratio"] = df["perf_ratio"].replace(np.inf, np.nan)
    if len(b.summary):
        cols = [c for c in BOARD_COLUMNS if c in b.summary.columns]
        df = df.merge(b.summary[["estimator", *cols]], on="estimator", how="left")
    return df


def _figures(b: Board) -> list:
    from roadbench.bench.reporting.figures import figures

    if b.df.empty:
        return []
    ok = b.df[b.df["status"] == "ok"]
    errors, _ = error_matrix(b.df, "nrmse")
    comp = errors[[c for c in errors.columns if c != REFERENCE]]
    s = b.summary.set_index("estimator")
    try:
        return figures(ok, comp, s["cpu_s_median"], s["nrmse_median"])
    except ValueError:  # e.g. nothing finite to put on a log axis
        return []


#: The runner's own rows, described without importing any plugin.
RUNNER_DESCRIPTIONS = {
    REFERENCE: "computed by the runner: the MVE profile with the true vehicle (what an "
               "estimator could reach knowing the vehicle exactly)",
    ORACLE: "computed by the runner: the smoother of the true model (true vehicle, the "
            "pavement's static compliance, the road class's spectrum as the prior, the true "
            "noise statistics, both wheels on one road one wheelbase apart); see "
            "docs/ceiling.md for where it is not a strict ceiling"}


def _descriptions(names: list[str]) -> dict[str, str]:
    """Descriptions of the installed estimators (and of the runner's reference row)."""
    out = dict(RUNNER_DESCRIPTIONS)
    try:
        from roadbench.bench.running.plugins import estimators

        reg = estimators()
    except Exception:  # noqa: BLE001 - a broken plugin must not take the page down
        reg = {}
    for n in names:
        if n in reg:
            out[n] = reg[n].description + (f" ({reg[n].origin})" if reg[n].origin else "")
    return out


def render(df: pd.DataFrame, fmt: str = "md", run_dir: str | Path | None = None,
           paper: str | None = None) -> str:
    """The leaderboard as a terminal's text (``text``: :func:`render_text`), Markdown
    (``md``), CSV of every row (``csv``: every result column,
    then ``ROW_EXTRA_COLUMNS`` and the estimator's ``BOARD_COLUMNS``) or one static HTML
    page (``html``: sortable tables, filters, figures embedded; the profiles of saved
    estimates under ``run_dir`` when given; ``paper`` a link to the paper page)."""
    if fmt not in ("md", "csv", "html", "text"):
        raise ValueError(f"unknown format {fmt!r}; expected md, csv, html or text")
    if fmt == "text":
        return render_text(df)
    from roadbench.bench.running.online import render_online_track, split_tracks

    online_section = ""
    if fmt != "csv":  # the online track has its own section; the CSV keeps every row
        full, (df, _) = df, split_tracks(df)
        online_section = render_online_track(full, "md")
        online_section = ("\n" + online_section) if online_section else ""
    public, hidden = split(df)
    if len(hidden):  # a hidden run: aggregates only (roadbench.bench.reporting.season)
        from roadbench.bench.reporting.season import season_csv, season_html, season_md

        b = board(redact(hidden))
        notes = hidden_notes(hidden, public) + b.notes
        if fmt == "csv":
            return season_csv(b.summary, b.df)
        if fmt == "md":
            return season_md(b.df, b.summary, notes) + online_section
        # the trusted side of a hidden run imports no plugin, so no plugin's description
        return season_html(b.df, b.summary, notes, descriptions=RUNNER_DESCRIPTIONS)
    b = board(df)
    if fmt == "csv":  # every row: the not-applicable ones too, after the board's
        na = df[df["status"] == NOT_APPLICABLE] if "status" in df else df.iloc[:0]
        return pd.concat([_with_board_columns(b), na], ignore_index=True).to_csv(index=False)
    if fmt == "md":
        from roadbench.bench.reporting.markdown import leaderboard_md

        tables = {by: breakdown(b.df, by) for by in axes_of(b.df)}
        return leaderboard_md(b, tables, NAIVE, upper_anchor(b.df)) + online_section
    from roadbench.bench.reporting.page import html_page, saved_estimates

    tables = {by: axis_breakdown(b.df, by) for by in axes_of(b.df)}
    names = b.summary["estimator"].tolist() if len(b.summary) else []
    if online_section:
        b.notes = [*b.notes, "This run also has online-track rows (causal estimators): "
                   "their section is in LEADERBOARD.md (roadbench leaderboard DIR)."]
    return html_page(b.df, b.summary, b.tests, _figures(b), tables, b.notes,
                     anchors=(NAIVE, upper_anchor(b.df)), descriptions=_descriptions(names),
                     estimates=saved_estimates(run_dir, b.df) if run_dir else None,
                     paper=paper, n_boot=N_BOOT, seed=SEED)


def render_text(df: pd.DataFrame, wide: bool = False) -> str:
    """The board of the rows ``df`` for a terminal
    (:func:`roadbench.bench.reporting.terminal.leaderboard_text`: at most 120 columns unless
    ``wide``), then the online track's section when ``df`` has one; the rows
    of a hidden run get their Markdown board (``render(df, "md")``)."""
    from roadbench.bench.reporting.markdown import environments
    from roadbench.bench.reporting.terminal import leaderboard_text, online_text
    from roadbench.bench.running.online import online_summary, split_tracks

    offline, online = split_tracks(df)
    if len(split(offline)[1]):
        return render(df, "md")
    b = board(offline)
    text = leaderboard_text(b, NAIVE, upper_anchor(b.df), wide=wide,
                            environment=environments(b.df))
    if len(online):
        text += "\n\n" + online_text(online_summary(df), wide=wide)
    return text


def publish(df: pd.DataFrame, directory: str | Path, run_dir: str | Path | None = None
            ) -> list[Path]:
    """Write baseline.csv, summary.csv, LEADERBOARD.md, index.html and plots/*.png into
    ``directory`` (the page links ``paper/README.md`` when ``directory`` or its parent has
    one). With
    rows of a hidden run in ``df`` the page and summary are the hidden run's (redacted,
    ``roadbench.bench.reporting.evaluations``), the public rows' figures beside them; ``hidden.csv``
    holds the redacted hidden rows and ``baseline.csv`` the public ones (what CI checks a
    public run against). Returns the paths written."""
    directory = Path(directory)
    (directory / "plots").mkdir(parents=True, exist_ok=True)
    paper = next((link for link, where in (("paper/README.md", directory),
                                           ("../paper/README.md", directory.parent))
                  if (where / "paper" / "README.md").exists()), None)
    public, hidden = split(df)
    out = []
    for name, fmt in (("LEADERBOARD.md", "md"), ("index.html", "html")):
        p = directory / name
        p.write_text(render(df, fmt, run_dir=run_dir, paper=paper))
        out.append(p)
    rows = public if len(hidden) else df
    if len(rows):
        p = directory / "baseline.csv"
        p.write_text(render(rows, "csv"))
        out.append(p)
    p = directory / "summary.csv"
    if len(hidden):  # aggregates only; a per-row hidden.csv of an older release goes
        p.write_text(render(hidden, "csv"))
        (directory / "hidden.csv").unlink(missing_ok=True)
        out.append(p)
        return out  # no figures: their points are per-scenario values
    b = board(df)
    b.summary.to_csv(p, index=False)
    out.append(p)
    for fig in _figures(b):
        p = directory / "plots" / f"{fig.name}.png"
        p.write_bytes(fig.png)
        out.append(p)
    return out
