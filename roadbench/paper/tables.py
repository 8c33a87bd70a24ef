"""The paper's tables (4-8) and Figs. 6, 7, 11, 12 as numbers: computed or read from a
``roadbench run`` of the paper suite, side by side with the printed values."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

from roadbench.estimation.mve import mve_gains
from roadbench.estimation.reconstruction import Q_DEFAULT, noise_std
from roadbench.physics.sensors import add_noise, clean_channels
from roadbench.physics.vehicle import discretize
from roadbench.scenarios.cache import DriveCache
from roadbench.scenarios.scenario import Scenario
from roadbench.scenarios.task import make_task

__all__ = ["MVE_COMBINATIONS", "PAPER_TABLE4", "table4", "table4_over_seeds", "batched_mve",
           "parameter_tables", "speed_class_tables", "table5_columns", "table5_section",
           "fig67_table"]

#: Table 4's measurement combinations (set I candidates), MVE I to VI.
MVE_COMBINATIONS: dict[str, tuple[str, ...]] = {
    "MVE I": ("acc_pitch", "acc_front", "acc_rear"),
    "MVE II": ("acc_body", "acc_front", "acc_rear"),
    "MVE III": ("acc_body", "acc_pitch", "acc_front", "acc_rear"),
    "MVE IV": ("acc_body", "acc_pitch", "acc_front", "acc_rear", "disp_front"),
    "MVE V": ("acc_body", "acc_pitch", "acc_front", "acc_rear", "disp_rear"),
    "MVE VI": ("acc_body", "acc_pitch", "acc_front", "acc_rear", "disp_front", "disp_rear"),
}
#: Table 4 as printed (E_r, m). docs/paper-notes.md: the last row is very likely 1.17e-4.
PAPER_TABLE4 = {"MVE I": 2.74e-4, "MVE II": 2.20e-4, "MVE III": 1.26e-4, "MVE IV": 1.22e-4,
                "MVE V": 1.23e-4, "MVE VI": 1.17e-5}
#: Table 4 as read (docs/paper-notes.md): the misprinted last row corrected; the ratio is to these.
PAPER_TABLE4_READ = {**PAPER_TABLE4, "MVE VI": 1.17e-4}
#: The paper's covariances (section 4.1): P = 10 I, Q = 0.1 I, R = 0.1 I (mixed units).
PAPER_P, PAPER_Q, PAPER_R = 10.0, 0.1, 0.1


def batched_mve(a, g, c, h, gains, y: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """Input estimates ``d`` (N, p, B) of the MVE with a precomputed gain sequence for B
    measurement records ``y`` (N, m, B) at once (the gains do not depend on the data)."""
    n_steps = y.shape[0]
    x = np.repeat(x0[:, None], y.shape[2], axis=1)
    d_all = np.empty((n_steps, g.shape[1], y.shape[2]))
    for k in range(n_steps):
        innov = y[k] - c @ x
        d = gains.M[k] @ innov
        x = x + gains.K[k] @ (innov - h @ d)
        d_all[k] = d
        x = a @ x + g @ d
    return d_all


def table4(scenario: str = "A-v15-n10-u0-s0", n_samples: int = 100,
           cache: DriveCache | None = None, seed: int = 1000) -> pd.DataFrame:
    """Roughness error of the MVE with the known vehicle for each measurement combination,
    over ``n_samples`` independent noise draws of the same drive (the same draws for both
    covariance choices).

    Columns: ``rmse_m`` (mean-removed, both wheels, averaged over the draws) and its
    spread with roadbench's covariances (R = the noise variances, a tiny Q, the task's
    prior); ``rmse_paper_cov_m`` with the paper's P = 10 I, Q = 0.1 I, R = 0.1 I; the
    printed E_r and ``ratio`` = ``rmse_m`` / E_r as read (MVE VI corrected, docs/paper-notes.md).
    The paper's eq. (35) divides a root-sum-square by m, which is not a length scale
    comparable with its other RMSE figures; we read E_r as the RMSE. All lengths in m.
    """
    task, truth = make_task(Scenario.parse(scenario), cache)
    vehicle = truth.vehicle
    a_c, g_c = vehicle.state_space()
    a, g = discretize(a_c, g_c, task.dt, hold="zoh")
    i0, i1 = truth.window
    rng = np.random.default_rng(seed)
    rows = []
    for label, channels in MVE_COMBINATIONS.items():
        c, h = vehicle.measurement(list(channels))
        clean_full = clean_channels(truth.drive, channels)
        ys = np.stack([
            add_noise(clean_full, task.noise_pct, rng)[0][i0:i1] for _ in range(n_samples)
        ], axis=2)
        r = np.diag(noise_std(task, channels) ** 2)
        ours = mve_gains(a, g, c, h, np.eye(8) * Q_DEFAULT, r, task.x0_cov, i1 - i0)
        papers = mve_gains(a, g, c, h, PAPER_Q * np.eye(8), PAPER_R * np.eye(len(channels)),
                           PAPER_P * np.eye(8), i1 - i0)
        rmse, rmse_paper = (_draw_rmse(batched_mve(a, g, c, h, gains, ys, task.x0_mean),
                                       truth.profile) for gains in (ours, papers))
        rows.append({
            "combination": label,
            "channels": " ".join(channels),
            "rmse_m": float(rmse.mean()),
            "rmse_std_m": float(rmse.std(ddof=1)) if n_samples > 1 else float("nan"),
            "rmse_paper_cov_m": float(rmse_paper.mean()),
            "paper_Er_m": PAPER_TABLE4[label],
            "paper_Er_read_m": PAPER_TABLE4_READ[label],
        })
    df = pd.DataFrame(rows)
    df["ratio"] = df["rmse_m"] / df["paper_Er_read_m"]
    return df


def table4_over_seeds(seeds: set[int], n_samples: int = 100,
                      cache: DriveCache | None = None) -> pd.DataFrame:
    """:func:`table4` on the drive of each seed (``A-v15-n10-u0-s<seed>``), summarised per
    combination: ``rmse_m`` the median over seeds of the mean over noise draws, with
    ``rmse_min_m`` / ``rmse_max_m`` over seeds, ``rmse_paper_cov_m`` likewise the median,
    ``Er_eq35_m`` eq. (35) taken literally (RMSE / √m), and ``ratio`` to E_r as read."""
    per_seed = pd.concat([
        table4(f"A-v15-n10-u0-s{seed}", n_samples=n_samples, cache=cache).assign(seed=seed)
        for seed in sorted(seeds)
    ])
    g = per_seed.groupby("combination", sort=False)
    out = g.agg(channels=("channels", "first"), rmse_m=("rmse_m", "median"),
                rmse_min_m=("rmse_m", "min"), rmse_max_m=("rmse_m", "max"),
                rmse_paper_cov_m=("rmse_paper_cov_m", "median"),
                paper_Er_m=("paper_Er_m", "first"),
                paper_Er_read_m=("paper_Er_read_m", "first")).reset_index()
    m = int(round((100.0 - 60.0) / (15.0 * 5e-4)))  # samples in the 40 m window
    out["Er_eq35_m"] = out["rmse_m"] / np.sqrt(m)
    out["ratio"] = out["rmse_m"] / out["paper_Er_read_m"]
    out["n_seeds"] = len(seeds)
    return out


def _draw_rmse(d: np.ndarray, profile: np.ndarray) -> np.ndarray:
    """Mean-removed RMSE (m) per draw of estimates ``d`` (N, 2, B), averaged over wheels."""
    err = d - profile[:, :, None]
    err -= err.mean(axis=0, keepdims=True)
    return np.sqrt(np.mean(err**2, axis=0)).mean(axis=0)


# ----------------------------------------------------------------------------- the page
#: Printed parameter errors (%), by table / case.
PAPER_PARAMS: dict[str, dict[str, float]] = {
    "Table 5 (J1, no noise, u5)": {"Mv": 0.32, "Iv": 0.10, "ks1": 0.13, "cs1": 0.19,
                                   "cs2": 0.25},
    "Table 6 (J1, 10 % noise, u5)": {"Mv": 1.4, "Iv": 0.93, "ks1": 0.03, "cs1": 0.92,
                                     "cs2": 1.67},
    "Table 7 (J2, no noise, u8)": {"Mv": 0.18, "Iv": 0.17, "ks1": 0.22, "cs1": 0.32,
                                   "ks2": 2.46, "cs2": 1.51, "kt1": 0.10, "kt2": 2.44},
    "Table 7 (J2, 10 % noise, u8)": {"Mv": 0.21, "Iv": 0.15, "ks1": 0.88, "cs1": 0.62,
                                     "ks2": 2.17, "cs2": 5.52, "kt1": 0.65, "kt2": 2.13},
    "Table 8 (J2, class B, 5 m/s, 10 %)": {"Mv": 0.48, "Iv": 0.28, "ks1": 2.06, "cs1": 8.63,
                                           "ks2": 0.36, "cs2": 1.86, "kt1": 1.48,
                                           "kt2": 0.42},
    "Table 8 (J2, class C, 5 m/s, 10 %)": {"Mv": 0.19, "Iv": 0.26, "ks1": 0.08, "cs1": 2.65,
                                           "ks2": 2.81, "cs2": 4.53, "kt1": 0.01,
                                           "kt2": 2.75},
}
#: Table 5's five columns (J1, no noise): the unknown set and the printed |error| (%).
#: The first is the scenario set u5; the other four are explicit ``Scenario.unknowns``.
TABLE5_COLUMNS: list[dict[str, float]] = [
    {"Mv": 0.32, "Iv": 0.10, "ks1": 0.13, "cs1": 0.19, "cs2": 0.25},
    {"Mv": 0.20, "Iv": 0.03, "cs1": 0.06, "ks2": 0.11, "cs2": 0.13},
    {"Mv": 0.11, "Iv": 0.15, "ks1": 0.10, "ks2": 0.17, "cs2": 0.07},
    {"Mv": 0.10, "Iv": 0.12, "ks1": 0.10, "cs1": 0.12, "ks2": 0.22},
    {"Mv": 0.16, "Iv": 0.05, "ks1": 0.03, "ks2": 0.15, "kt2": 6.94},
]


def _table5_case(unknowns: tuple[str, ...], seed: int, estimator: str, options: dict,
                 cache: DriveCache | None) -> dict:
    """One Table 5 column on one seed: the estimator on ``A-v15-n0`` with ``unknowns``,
    run in an isolated worker (:func:`roadbench.bench.running.worker.run_isolated`, one BLAS thread)
    and scored here."""
    from roadbench.bench.running.estimator import validate_estimate
    from roadbench.bench.running.scoring import score
    from roadbench.bench.running.worker import run_isolated

    scenario = Scenario("A", 15.0, 0.0, len(unknowns), seed, unknowns=tuple(unknowns))
    task, truth = make_task(scenario, cache)
    res = run_isolated(task, estimator, options)
    if res.status != "ok":
        raise RuntimeError(f"{estimator} failed on Table 5 set {unknowns}, seed {seed}: "
                           f"{res.error}")
    row = score(task, truth, validate_estimate(res.estimate, task))
    keep = {k: row[k] for k in row if k.startswith("err_") or k in ("rmse_m", "nrmse")}
    return {"unknowns": " ".join(unknowns), "seed": seed, **keep}


def table5_columns(seeds: set[int], path: Path, jobs: int | None = None,
                   cache: DriveCache | None = None, options: dict | None = None,
                   progress: bool = True) -> pd.DataFrame:
    """Table 5's columns 2–5 with ``mve-cuckoo-j1`` over ``seeds`` (column 1 is the run's
    u5 rows): one row per (column, seed) with ``err_<p>_pct`` and ``rmse_m``. Kept in
    ``path`` (CSV) and reused when it holds the same seeds."""
    import concurrent.futures as cf
    import os

    if path.exists():
        done = pd.read_csv(path)
        if set(done["seed"]) == set(seeds):
            return done
    options = options or {}
    jobs = jobs or os.cpu_count() or 1
    cases = [(tuple(col), seed) for col in TABLE5_COLUMNS[1:] for seed in sorted(seeds)]
    rows = []
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(cases), desc="Table 5 sets 2-5", unit="task")
    from roadbench.bench.running.forkserver import serving

    with serving(), cf.ThreadPoolExecutor(max_workers=jobs) as pool:  # one worker each
        futures = [pool.submit(_table5_case, u, sd, "mve-cuckoo-j1", options, cache)
                   for u, sd in cases]
        for fut in cf.as_completed(futures):
            rows.append(fut.result())
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()
    df = pd.DataFrame(rows).sort_values(["unknowns", "seed"]).reset_index(drop=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(path, index=False)
    return df


def table5_section(df: pd.DataFrame, columns: pd.DataFrame) -> str:
    """Table 5 laid out as printed: one row per parameter, one column per unknown set;
    each cell 'paper / roadbench median (range)'; the ratio of medians below."""
    first = case_rows(df, "A-v15-n0-u5", "mve-cuckoo-j1")
    per_col = []
    for k, printed in enumerate(TABLE5_COLUMNS):
        rows = first if k == 0 else columns[columns["unknowns"] == " ".join(printed)]
        per_col.append(rows)
    params = [p for p in PARAMS8 if any(p in c for c in TABLE5_COLUMNS)]
    head = ["parameter"] + [f"set {k + 1}" for k in range(len(TABLE5_COLUMNS))]
    lines = ["### Table 5, all five unknown sets (J1, no noise, A-v15-n0)", "",
             "Each cell: paper / `mve-cuckoo-j1` median (range) over seeds, |error| in %; "
             "'known' where the parameter is not estimated. Set 1 is the scenario set u5 "
             "(the table above); sets 2–5 are explicit unknown sets of the same drives.", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    ratios = []
    for p in params:
        cells = [p]
        for printed, rows in zip(TABLE5_COLUMNS, per_col, strict=True):
            if p not in printed:
                cells.append("known")
                continue
            ours = rows[f"err_{p}_pct"].abs() if len(rows) else pd.Series(dtype=float)
            ratio = float(np.median(ours)) / printed[p] if len(ours) else np.nan
            ratios.append(ratio)
            cells.append(f"{printed[p]:g} / {fmt_range(ours)}{flag(ratio)}")
        lines.append("| " + " | ".join(cells) + " |")
    rmse = ["roughness RMSE (m)"] + [fmt_range(r["rmse_m"]) if len(r) else "n/a"
                                      for r in per_col]
    lines.append("| " + " | ".join(rmse) + " |")
    r = np.asarray(ratios, float)
    r = r[np.isfinite(r)]
    if r.size:
        lines += ["", f"Ratio roadbench / paper over the {r.size} cells: median {np.median(r):.3g}"
                  f", range {r.min():.3g}–{r.max():.3g}."]
    return "\n".join(lines)


#: The J1W objective (not in the paper), shown next to the paper's J2 on the u8 cases.
ALTERNATIVE = "mve-cuckoo-w"
#: Which scenarios (id without the seed) and estimator each case is.
CASES: dict[str, tuple[str, str]] = {
    "Table 5 (J1, no noise, u5)": ("A-v15-n0-u5", "mve-cuckoo-j1"),
    "Table 6 (J1, 10 % noise, u5)": ("A-v15-n10-u5", "mve-cuckoo-j1"),
    "Table 7 (J2, no noise, u8)": ("A-v15-n0-u8", "mve-cuckoo"),
    "Table 7 (J2, 10 % noise, u8)": ("A-v15-n10-u8", "mve-cuckoo"),
    "Table 8 (J2, class B, 5 m/s, 10 %)": ("B-v5-n10-u8", "mve-cuckoo"),
    "Table 8 (J2, class C, 5 m/s, 10 %)": ("C-v5-n10-u8", "mve-cuckoo"),
}
#: Printed roughness RMSE (m) of each case, where the paper gives one.
PAPER_RMSE: dict[str, float] = {
    "Table 5 (J1, no noise, u5)": 1.3e-4,
    "Table 6 (J1, 10 % noise, u5)": 8.3e-4,
    "Table 7 (J2, no noise, u8)": 1.6e-4,
    "Table 7 (J2, 10 % noise, u8)": 1.6e-4,
}


def case_rows(df: pd.DataFrame, stem: str, estimator: str) -> pd.DataFrame:
    sel = df[(df["estimator"] == estimator) & df["scenario"].str.startswith(stem + "-s")]
    return sel[sel["status"] == "ok"]


def fmt_range(values: pd.Series, scale: float = 1.0, digits: int = 3) -> str:
    v = values.dropna().to_numpy(float) * scale
    if v.size == 0:
        return "n/a"
    med = np.median(v)
    if v.size == 1:
        return f"{med:.{digits}g}"
    return f"{med:.{digits}g} ({v.min():.{digits}g}–{v.max():.{digits}g})"


def flag(ratio: float) -> str:
    return " **×2+**" if np.isfinite(ratio) and (ratio > 2 or ratio < 0.5) else ""


def _in_range(values: pd.Series, printed: float) -> str:
    v = values.dropna().to_numpy(float)
    return "yes" if v.size and v.min() <= printed <= v.max() else "no"


def parameter_tables(df: pd.DataFrame) -> list[str]:
    """Markdown sections for Tables 5–8: paper vs roadbench (median and range of |error|
    over seeds), the ratio, whether the printed value lies inside roadbench's range over
    seeds, and for the J2 cases the J1W alternative (``mve-cuckoo-w``); plus the roughness
    RMSE where the paper prints one."""
    out = []
    for case, printed in PAPER_PARAMS.items():
        stem, est = CASES[case]
        rows = case_rows(df, stem, est)
        ref = case_rows(df, stem, "reference")
        alt = case_rows(df, stem, ALTERNATIVE) if est == "mve-cuckoo" else rows.iloc[:0]
        head = ["parameter", "paper", f"`{est}` median (range)", "ratio", "paper in range"]
        if len(alt):
            head += [f"`{ALTERNATIVE}` (J1W) median (range)", "ratio"]
        lines = [f"### {case}", "",
                 f"`{est}` on `{stem}-s*` ({len(rows)} seed(s)); |error| in %.", "",
                 "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]

        def cells(vals: pd.Series, val: float) -> list[str]:
            ratio = float(np.median(vals)) / val if len(vals) else np.nan
            return [fmt_range(vals), f"{ratio:.3g}{flag(ratio)}"]

        for p, val in printed.items():
            col = f"err_{p}_pct"
            ours = rows[col].abs() if col in rows else pd.Series(dtype=float)
            line = [p, f"{val:g}", *cells(ours, val), _in_range(ours, val)]
            if len(alt):
                line += cells(alt[col].abs(), val)
            lines.append("| " + " | ".join(line) + " |")
        if case in PAPER_RMSE and len(rows):
            val = PAPER_RMSE[case]
            line = ["roughness RMSE (m)", f"{val:.2g}", *cells(rows["rmse_m"], val),
                    _in_range(rows["rmse_m"], val)]
            if len(alt):
                line += cells(alt["rmse_m"], val)
            lines.append("| " + " | ".join(line) + " |")
        if len(ref):
            lines.append(f"| reference RMSE (m), true vehicle | | {fmt_range(ref['rmse_m'])} "
                         "|" + " |" * (len(head) - 3))
        out.append("\n".join(lines))
    return out


#: Figs. 10 and 11 as printed: the RMSE "of the order of 1e-4 m" for classes A–C; "1e-4 to
#: 1e-3 m" over speeds, the largest 1.1e-3 m at 25 m/s. Fig. 12: "well within 10 %".
PAPER_FIG10_RMSE = 1e-4
PAPER_FIG11_RANGE = (1e-4, 1e-3)
PAPER_FIG11_MAX = 1.1e-3
PAPER_FIG12_BOUND_PCT = 10.0


PARAMS8 = ["Mv", "Iv", "ks1", "cs1", "ks2", "cs2", "kt1", "kt2"]
#: Figs. 10 and 11: (label, scenario stem) of each point.
FIG10_POINTS = [(c, f"{c}-v5-n10-u8") for c in "ABC"]
FIG11_POINTS = [(str(v), f"A-v{v}-n10-u8") for v in (5, 10, 15, 20, 25)]


def median_of(rows: pd.DataFrame, col: str) -> float:
    return float(np.median(rows[col])) if len(rows) else np.nan


def _fig11_ratio(label: str, med: float) -> tuple[str, float]:
    """Fig. 11's printed value at a speed and the ratio to it (1 = inside the range)."""
    lo, hi = PAPER_FIG11_RANGE
    if not np.isfinite(med):
        return (f"{PAPER_FIG11_MAX:.2g}" if label == "25" else f"{lo:.0e}–{hi:.0e}"), np.nan
    if label == "25":
        return f"{PAPER_FIG11_MAX:.2g}", med / PAPER_FIG11_MAX
    return f"{lo:.0e}–{hi:.0e}", med / lo if med < lo else (med / hi if med > hi else 1.0)


def _rmse_table(df: pd.DataFrame, points: list[tuple[str, str]], key: str,
                printed: Callable[[str, float], tuple[str, float]]) -> list[str]:
    """Rows of an RMSE-by-point table: paper, J2 and J1W RMSE with ratios, reference."""
    lines = [f"| {key} | paper RMSE (m) | `mve-cuckoo` (J2) RMSE (m) | ratio | nRMSE | "
             f"`{ALTERNATIVE}` (J1W) RMSE (m) | ratio | reference RMSE (m) |",
             "|---|---|---|---|---|---|---|---|"]
    for label, stem in points:
        j2, alt = case_rows(df, stem, "mve-cuckoo"), case_rows(df, stem, ALTERNATIVE)
        ref = case_rows(df, stem, "reference")
        shown, r2 = printed(label, median_of(j2, "rmse_m"))
        _, rw = printed(label, median_of(alt, "rmse_m"))
        lines.append(f"| {label} | {shown} | {fmt_range(j2['rmse_m'])} | {r2:.3g}{flag(r2)} "
                     f"| {fmt_range(j2['nrmse'])} | {fmt_range(alt['rmse_m'])} | "
                     f"{rw:.3g}{flag(rw)} | {fmt_range(ref['rmse_m'])} |")
    return lines


def speed_class_tables(df: pd.DataFrame) -> list[str]:
    """Figs. 10–12: RMSE by class (5 m/s) and by speed (class A), parameter errors by
    speed, each with the paper's value and the ratio, for J2 and J1W."""
    fig10 = ["### Fig. 10: roughness RMSE by class (5 m/s, 10 % noise, u8)", "",
             "Paper: 'of the order of 1e-4 m' for A, B and C (the ratio is to 1e-4 m, an "
             "order of magnitude). Profiles: `fig10_profiles.png`.", "",
             *_rmse_table(df, FIG10_POINTS, "class",
                          lambda _c, m: (f"~{PAPER_FIG10_RMSE:.0e}", m / PAPER_FIG10_RMSE))]
    lo, hi = PAPER_FIG11_RANGE
    fig11 = ["### Fig. 11: roughness RMSE by speed (class A, 10 % noise, u8)", "",
             f"Paper: {lo:.0e} to {hi:.0e} m, the largest {PAPER_FIG11_MAX:.2g} m at 25 m/s; "
             "the ratio is to 1.1e-3 m at 25 m/s and to the nearer end of the printed range "
             "elsewhere (1 = inside it). Profiles: `fig11_profiles.png`.", "",
             *_rmse_table(df, FIG11_POINTS, "speed (m/s)", _fig11_ratio)]
    fig12 = ["### Fig. 12: parameter errors by speed (class A, 10 % noise, u8)", "",
             f"Paper: all 'well within ... {PAPER_FIG12_BOUND_PCT:g} %'. Median |error| (%) "
             "over seeds; the ratio is the largest of them to 10 % (a bound: below 1 agrees)."
             , "",
             "| objective | speed (m/s) | " + " | ".join(PARAMS8) + " | largest / 10 % |",
             "|---|---|" + "---|" * (len(PARAMS8) + 1)]
    for est, label in (("mve-cuckoo", "J2"), (ALTERNATIVE, "J1W")):
        for v, stem in FIG11_POINTS:
            rows = case_rows(df, stem, est)
            meds = [float(np.median(rows[f"err_{p}_pct"].abs())) if len(rows) else np.nan
                    for p in PARAMS8]
            ratio = max(meds) / PAPER_FIG12_BOUND_PCT if len(rows) else np.nan
            if not len(rows):
                continue
            mark = flag(ratio) if ratio > 2 else (" (over 10 %)" if ratio > 1 else "")
            fig12.append(f"| {label} | {v} | " + " | ".join(f"{m:.2g}" for m in meds)
                         + f" | {ratio:.3g}{mark} |")
    return ["\n".join(fig10), "\n".join(fig11), "\n".join(fig12)]


#: The estimators drawn in Figs. 10–12, with their line styles.
#: Figs. 6 and 7: the printed roughness RMSE (m) of each panel, and its table case.
FIG67: dict[str, tuple[str, float]] = {
    "Fig. 6(a)": ("Table 5 (J1, no noise, u5)", 1.3e-4),
    "Fig. 6(b)": ("Table 6 (J1, 10 % noise, u5)", 8.3e-4),
    "Fig. 7(a)": ("Table 7 (J2, no noise, u8)", 1.6e-4),
    "Fig. 7(b)": ("Table 7 (J2, 10 % noise, u8)", 1.6e-4),
}


def fig67_table(df: pd.DataFrame) -> str:
    """Figs. 6 and 7: printed RMSE against roadbench's (median and range over seeds)."""
    lines = ["### Figs. 6 and 7: estimated against actual roughness", "",
             "The profiles (seed 0) are in `fig6_7_profiles.png`; the printed RMSE of each "
             "panel against roadbench's over seeds.", "",
             "| panel | case | paper RMSE (m) | roadbench RMSE (m) | ratio | reference (m) |",
             "|---|---|---|---|---|---|"]
    for panel, (case, printed) in FIG67.items():
        stem, est = CASES[case]
        rows, ref = case_rows(df, stem, est), case_rows(df, stem, "reference")
        ratio = float(np.median(rows["rmse_m"])) / printed if len(rows) else np.nan
        lines.append(f"| {panel} | `{est}` on `{stem}` | {printed:.2g} | "
                     f"{fmt_range(rows['rmse_m'])} | {ratio:.3g}{flag(ratio)} | "
                     f"{fmt_range(ref['rmse_m'])} |")
    return "\n".join(lines)
