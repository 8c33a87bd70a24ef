"""``roadbench paper``: the paper's results regenerated, side by side with the printed ones.

Table 4 (measurement combinations MVE I–VI, known vehicle, n noise samples) is computed
here directly; Tables 5–8 and Figs. 10–12 come from a ``roadbench run`` of the ``paper``
suite with the J1 and J2 variants of the paper's method (``mve-cuckoo-j1``,
``mve-cuckoo``). The page says where and why roadbench differs from the paper by more
than a factor of two.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

from roadbench.cache import DriveCache
from roadbench.mve import mve_gains
from roadbench.reconstruction import Q_DEFAULT, noise_std
from roadbench.scenario import Scenario
from roadbench.sensors import add_noise, clean_channels
from roadbench.task import make_task
from roadbench.vehicle import HalfCar, discretize

__all__ = ["MVE_COMBINATIONS", "PAPER_TABLE4", "table4", "table4_over_seeds", "batched_mve",
           "reproduce"]

#: Table 4's measurement combinations (set I candidates), MVE I to VI.
MVE_COMBINATIONS: dict[str, tuple[str, ...]] = {
    "MVE I": ("acc_pitch", "acc_front", "acc_rear"),
    "MVE II": ("acc_body", "acc_front", "acc_rear"),
    "MVE III": ("acc_body", "acc_pitch", "acc_front", "acc_rear"),
    "MVE IV": ("acc_body", "acc_pitch", "acc_front", "acc_rear", "disp_front"),
    "MVE V": ("acc_body", "acc_pitch", "acc_front", "acc_rear", "disp_rear"),
    "MVE VI": ("acc_body", "acc_pitch", "acc_front", "acc_rear", "disp_front", "disp_rear"),
}
#: Table 4 as printed (E_r, m). NOTES.md: the last row is very likely 1.17e-4.
PAPER_TABLE4 = {"MVE I": 2.74e-4, "MVE II": 2.20e-4, "MVE III": 1.26e-4, "MVE IV": 1.22e-4,
                "MVE V": 1.23e-4, "MVE VI": 1.17e-5}
#: Table 4 as read (NOTES.md): the misprinted last row corrected; the ratio is to these.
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
    printed E_r and ``ratio`` = ``rmse_m`` / E_r as read (MVE VI corrected, NOTES.md).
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


def write_page(path: str | Path, sections: list[str]) -> Path:
    """Write the reproduction page from Markdown sections."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n\n".join(sections) + "\n")
    return path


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
    run in an isolated worker (:func:`roadbench.worker.run_isolated`, one BLAS thread)
    and scored here."""
    from roadbench.estimator import validate_estimate
    from roadbench.scoring import score
    from roadbench.worker import run_isolated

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
    with cf.ThreadPoolExecutor(max_workers=jobs) as pool:  # each drives one worker process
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
    first = _case_rows(df, "A-v15-n0-u5", "mve-cuckoo-j1")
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
            cells.append(f"{printed[p]:g} / {_fmt_range(ours)}{_flag(ratio)}")
        lines.append("| " + " | ".join(cells) + " |")
    rmse = ["roughness RMSE (m)"] + [_fmt_range(r["rmse_m"]) if len(r) else "n/a"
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


def _case_rows(df: pd.DataFrame, stem: str, estimator: str) -> pd.DataFrame:
    sel = df[(df["estimator"] == estimator) & df["scenario"].str.startswith(stem + "-s")]
    return sel[sel["status"] == "ok"]


def _fmt_range(values: pd.Series, scale: float = 1.0, digits: int = 3) -> str:
    v = values.dropna().to_numpy(float) * scale
    if v.size == 0:
        return "n/a"
    med = np.median(v)
    if v.size == 1:
        return f"{med:.{digits}g}"
    return f"{med:.{digits}g} ({v.min():.{digits}g}–{v.max():.{digits}g})"


def _flag(ratio: float) -> str:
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
        rows = _case_rows(df, stem, est)
        ref = _case_rows(df, stem, "reference")
        alt = _case_rows(df, stem, ALTERNATIVE) if est == "mve-cuckoo" else rows.iloc[:0]
        head = ["parameter", "paper", f"`{est}` median (range)", "ratio", "paper in range"]
        if len(alt):
            head += [f"`{ALTERNATIVE}` (J1W) median (range)", "ratio"]
        lines = [f"### {case}", "",
                 f"`{est}` on `{stem}-s*` ({len(rows)} seed(s)); |error| in %.", "",
                 "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]

        def cells(vals: pd.Series, val: float) -> list[str]:
            ratio = float(np.median(vals)) / val if len(vals) else np.nan
            return [_fmt_range(vals), f"{ratio:.3g}{_flag(ratio)}"]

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
            lines.append(f"| reference RMSE (m), true vehicle | | {_fmt_range(ref['rmse_m'])} "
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


def _median(rows: pd.DataFrame, col: str) -> float:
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
        j2, alt = _case_rows(df, stem, "mve-cuckoo"), _case_rows(df, stem, ALTERNATIVE)
        ref = _case_rows(df, stem, "reference")
        shown, r2 = printed(label, _median(j2, "rmse_m"))
        _, rw = printed(label, _median(alt, "rmse_m"))
        lines.append(f"| {label} | {shown} | {_fmt_range(j2['rmse_m'])} | {r2:.3g}{_flag(r2)} "
                     f"| {_fmt_range(j2['nrmse'])} | {_fmt_range(alt['rmse_m'])} | "
                     f"{rw:.3g}{_flag(rw)} | {_fmt_range(ref['rmse_m'])} |")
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
            rows = _case_rows(df, stem, est)
            meds = [float(np.median(rows[f"err_{p}_pct"].abs())) if len(rows) else np.nan
                    for p in PARAMS8]
            ratio = max(meds) / PAPER_FIG12_BOUND_PCT if len(rows) else np.nan
            if not len(rows):
                continue
            mark = _flag(ratio) if ratio > 2 else (" (over 10 %)" if ratio > 1 else "")
            fig12.append(f"| {label} | {v} | " + " | ".join(f"{m:.2g}" for m in meds)
                         + f" | {ratio:.3g}{mark} |")
    return ["\n".join(fig10), "\n".join(fig11), "\n".join(fig12)]


#: The estimators drawn in Figs. 10–12, with their line styles.
FIG_ESTIMATORS = (("mve-cuckoo", "J2 (mve-cuckoo)", "o-"),
                  (ALTERNATIVE, f"J1W ({ALTERNATIVE})", "s-"),
                  ("reference", "reference (true vehicle)", "k--"))


def figures(df: pd.DataFrame, directory: Path) -> list[Path]:
    """Figs. 10(d), 11(f) and 12 drawn like the paper's, from the run results."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for points, xlabel, title, name in (
        (FIG10_POINTS, "ISO 8608 class", "Fig. 10(d): 5 m/s, 10 % noise, u8",
         "fig10_nrmse_by_class.png"),
        (FIG11_POINTS, "speed (m/s)", "Fig. 11(f): class A, 10 % noise, u8",
         "fig11_nrmse_by_speed.png"),
    ):
        fig, ax = plt.subplots(figsize=(5, 3.5), constrained_layout=True)
        for est, label, style in FIG_ESTIMATORS:
            med = [_median(_case_rows(df, stem, est), "nrmse") for _, stem in points]
            ax.plot([p for p, _ in points], med, style, label=label)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("normalised RMSE")
        ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        paths.append(directory / name)
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)

    fig, axes = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True, sharey=True,
                             constrained_layout=True)
    width = 0.8 / len(FIG11_POINTS)
    for ax, (est, label, _) in zip(axes, FIG_ESTIMATORS[:2], strict=True):
        for i, (v, stem) in enumerate(FIG11_POINTS):
            rows = _case_rows(df, stem, est)
            vals = [float(np.median(rows[f"err_{p}_pct"].abs())) if len(rows) else np.nan
                    for p in PARAMS8]
            ax.bar(np.arange(len(PARAMS8)) + i * width, vals, width, label=f"{v} m/s")
        ax.axhline(PAPER_FIG12_BOUND_PCT, color="k", ls=":", lw=0.8)
        ax.set_ylabel("|error| (%)")
        ax.set_title(f"Fig. 12, {label}: median over seeds (dotted: the paper's 10 %)",
                     fontsize=9)
    axes[0].legend(fontsize=7, ncols=5)
    axes[-1].set_xticks(np.arange(len(PARAMS8)) + 0.4 - width / 2, PARAMS8)
    paths.append(directory / "fig12_param_errors_by_speed.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths


def profile_figure(panels: list[tuple[str, np.ndarray, np.ndarray, np.ndarray]],
                   path: Path) -> Path:
    """Figs. 6/7: estimated (mean of both wheels) against true roughness, one panel each.
    ``panels``: (title, x (m), true (N, 2), estimate (N, 2))."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(panels), 1, figsize=(9, 2.4 * len(panels)), sharex=True,
                             constrained_layout=True)
    axes = np.atleast_1d(axes)
    for ax, (title, x, true, est) in zip(axes, panels, strict=True):
        t = true.mean(axis=1)
        e = est.mean(axis=1)
        e = e - e.mean() + t.mean()  # a profile has no datum: align the means
        ax.plot(x, t * 1e3, "k", lw=1.0, label="actual")
        ax.plot(x, e * 1e3, "r", lw=0.7, label="estimated")
        ax.set_ylabel("roughness (mm)")
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("distance (m)")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


#: The profile figures: file name → panels (title, scenario, estimator), seed 0.
PROFILE_FIGURES: dict[str, list[tuple[str, str, str]]] = {
    "fig6_7_profiles.png": [
        ("Fig. 6(a): J1, no noise, u5", "A-v15-n0-u5-s0", "mve-cuckoo-j1"),
        ("Fig. 6(b): J1, 10 % noise, u5", "A-v15-n10-u5-s0", "mve-cuckoo-j1"),
        ("Fig. 7(a): J2, no noise, u8", "A-v15-n0-u8-s0", "mve-cuckoo"),
        ("Fig. 7(b): J2, 10 % noise, u8", "A-v15-n10-u8-s0", "mve-cuckoo"),
    ],
    "fig10_profiles.png": [
        (f"Fig. 10({k}): class {c}, 5 m/s, 10 % noise, J2 u8", f"{c}-v5-n10-u8-s0",
         "mve-cuckoo") for k, c in zip("abc", "ABC", strict=True)
    ],
    "fig11_profiles.png": [
        (f"Fig. 11({k}): {v} m/s, class A, 10 % noise, J2 u8", f"A-v{v}-n10-u8-s0",
         "mve-cuckoo") for k, v in zip("abcde", (5, 10, 15, 20, 25), strict=True)
    ],
}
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
        rows, ref = _case_rows(df, stem, est), _case_rows(df, stem, "reference")
        ratio = float(np.median(rows["rmse_m"])) / printed if len(rows) else np.nan
        lines.append(f"| {panel} | `{est}` on `{stem}` | {printed:.2g} | "
                     f"{_fmt_range(rows['rmse_m'])} | {ratio:.3g}{_flag(ratio)} | "
                     f"{_fmt_range(ref['rmse_m'])} |")
    return "\n".join(lines)


def profile_panels(df_dir: Path, figure: str, cache: DriveCache | None,
                   options: dict) -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
    """The panels of one profile figure: each estimate from the run's saved estimates
    (``roadbench run --save-estimates``), or estimated again if it was not kept."""
    from roadbench.plugins import get_estimator
    from roadbench.runner import load_saved_estimate

    panels = []
    for title, sid, est in PROFILE_FIGURES[figure]:
        task, truth = make_task(sid, cache)
        saved = load_saved_estimate(df_dir, est, sid)
        if saved is not None and saved[1].profile.shape == truth.profile.shape:
            profile = saved[1].profile
        else:
            profile = np.asarray(get_estimator(est).cls(**options).estimate(task).profile)
        panels.append((title, task.x, truth.profile, profile))
    return panels


#: The paper's FFT read-out (section 5.2, nominal vehicle, 160 m, 5 % noise), Hz.
PAPER_FFT_HZ = (1.163, 2.28, 10.21, 14.8)


def frequency_targets(cache: DriveCache | None, seeds: set[int]) -> str:
    """J2's frequency term, checked: the natural frequencies read from the record's FFT
    peaks (what J2 fits) against the true damped frequencies (Hz), on the worn vehicles
    of Table 7 and on the nominal vehicle of Table 4's drives (the paper's own read-out
    was of the nominal vehicle)."""
    from roadbench.objectives import fft_natural_frequencies

    nominal = np.asarray(HalfCar.nominal().natural_frequencies(damped=True))
    paper_err = 100.0 * (np.asarray(PAPER_FFT_HZ) - nominal) / nominal
    lines = ["### J2's frequency targets against the truth", "",
             "What J2 fits (FFT peaks of the accelerations over the whole record, "
             "`roadbench.objectives.fft_natural_frequencies`) against the true damped "
             "natural frequencies, on the worn vehicles of Table 7 (10 % noise) and on the "
             "nominal vehicle of Table 4's drives. An error of a few percent in a frequency is "
             "an error of twice as much in a stiffness. The paper's read-out of the nominal "
             f"vehicle, {', '.join(f'{f:g}' for f in PAPER_FFT_HZ)} Hz, is off by "
             f"{', '.join(f'{e:+.1f}' for e in paper_err)} %.", "",
             "| scenario | FFT peaks (Hz) | true (Hz) | error (%) |", "|---|---|---|---|"]
    worst = {}
    for stem, label in (("A-v15-n10-u8", "worn"), ("A-v15-n10-u0", "nominal")):
        errs = []
        for seed in sorted(seeds):
            sid = f"{stem}-s{seed}"
            task, truth = make_task(sid, cache)
            fft = fft_natural_frequencies(task.record, task.dt, task.nominal)
            true = truth.vehicle.natural_frequencies(damped=True)
            err = 100.0 * (fft - true) / true
            errs.append(np.abs(err))
            lines.append(f"| {sid} | {', '.join(f'{f:.3f}' for f in fft)} | "
                         f"{', '.join(f'{f:.3f}' for f in true)} | "
                         f"{', '.join(f'{e:+.1f}' for e in err)} |")
        worst[label] = (float(np.median(errs)), float(np.max(errs)))
    lines += ["", "Median and largest |error|: " + "; ".join(
        f"{k} vehicle {m:.1f} % and {w:.1f} %" for k, (m, w) in worst.items()) + "."]
    return "\n".join(lines)


def class_scaling(df: pd.DataFrame) -> str:
    """Fig. 10 / Table 8: RMSE ratios between classes at the same seed (an exact factor 2
    per class if the problem only scales)."""
    lines = ["### Roughness class is a scale here", "",
             "RMSE ratio between neighbouring classes, same seeds (5 m/s, 10 % noise, u8); "
             "ISO 8608 classes differ by 4 in G_d, so 2 in amplitude.", "",
             "| estimator | B / A | C / B |", "|---|---|---|"]
    for est, _, _ in FIG_ESTIMATORS:
        rmse = {c: _case_rows(df, stem, est).set_index("seed")["rmse_m"]
                for c, stem in FIG10_POINTS}
        cells = []
        for lo, hi in (("A", "B"), ("B", "C")):
            r = (rmse[hi] / rmse[lo]).dropna()
            cells.append(_fmt_range(r, digits=4))
        lines.append(f"| `{est}` | {cells[0]} | {cells[1]} |")
    return "\n".join(lines)


EXPLANATIONS = """\
## Why roadbench and the paper differ

- **Parameter errors (all tables).** The paper reports one run on one road with the
  nominal vehicle as the truth and the optimiser's search started around it. roadbench's
  scenarios drive a *worn* vehicle (every unknown 0.8–1.2 × nominal, drawn per seed) that
  the estimator must find in 0.6–1.4 × nominal, and report the median and range over
  seeds. A single printed value of a few tenths of a percent is one draw from such a
  spread: the column "paper in range" says whether it falls inside roadbench's range over
  the seeds, the fair test for Tables 5 and 6 (J1), where roadbench's errors are of the
  paper's size: below 1 % without noise in all five unknown sets, a few % with 10 % noise.
  The ×2+ marks there are ratios of sub-percent numbers.
- **Table 5, set 5 (kt2 unknown).** J1 is nearly flat in the tyre stiffnesses (NOTES.md):
  kt2 is 26–44 % off here against the paper's 6.94 %, and the roughness RMSE is ten
  times that of sets 1–4. The paper saw the same tendency ("combinations involving tire
  stiffnesses are prone to higher errors").
- **Tables 7, 8 and Fig. 12 (the paper's J2 on eight unknowns): not reproduced.** J1 is
  exactly blind to a common scale of the body and suspension parameters and nearly blind
  to the tyre stiffnesses; only J2's frequency term fixes those directions, and its
  targets, FFT peaks of a record of 9.3 s (140 m at 15 m/s), wander with the road
  realisation: they are off by several percent, up to about 14 %, on the worn *and* on the
  nominal vehicle (the diagnostics above), and at the same seed the peaks of the two
  vehicles nearly coincide (s0: 9.757 and 9.755 Hz for true wheel-hop frequencies of
  10.35 and 10.17 Hz): on a 9 s record the peaks are the road's, not the vehicle's.
  The optimiser then lands 5–50 % off, and it is the objective, not the optimiser: on
  the standard suite (`leaderboard/`) cuckoo search and particle swarm land on the same
  J2 minimum (parameter errors within 0.006 points of each other at the median, RMSE
  within 0.1 % in 87 % of the 108 scenarios). The
  paper's read-out of the nominal vehicle is within 1 % of the true frequencies, which
  this record length does not give in general; its sub-percent errors for eight
  parameters are not reachable with J2 as specified. roadbench's J1W objective
  (`mve-cuckoo-w`, not in the paper: the rear wheel must see the front wheel's road one
  wheelbase later) depends on exactly the directions J1 cannot see; next to J2 in the
  same tables, its median errors are at most 3.9 % on every parameter of Tables 7 and 8
  (the paper prints up to 8.6 %) and its roughness RMSE is at or below the reference's
  (1.2e-4 m at 10 % noise against the printed 1.6e-4 m). The tyre
  stiffness error left (1–3 %) is physical: from vehicle data alone the tyre and the
  pavement compliance in series are what is identifiable, which is also why J1W can
  beat the reference (the true vehicle) on the noise-free cases.
- **Roughness RMSE.** roadbench scores the profile under each wheel against the true
  roughness after removing the mean difference; the estimate is the road input, which
  includes the pavement's dynamic deflection (the paper's eq. 3 unknown input), so part
  of the error is the interaction the paper neglects (its section 5.1). The reference
  row (MVE with the true vehicle) shows this definition's level with the vehicle known.
- **Covariances; Tables 5 and 6 RMSE lower than printed.** The paper's P = 10 I,
  Q = 0.1 I, R = 0.1 I mix units; roadbench uses R from the stated noise level and a tiny
  Q. With the true vehicle, the paper's covariances give about 4 times the RMSE (Table 4,
  MVE VI: 4.8e-4 against 1.2e-4 m, the NOTES.md check), which accounts for most of the
  factor 3–6 by which roadbench's J1 RMSE is below the printed 1.3e-4 and 8.3e-4 m.
- **Table 4.** The printed MVE VI entry 1.17e-5 is very likely 1.17e-4 (NOTES.md); read
  so, roadbench matches it (ratio 1.06, median over 5 seeds). Eq. (35) divides a
  root-sum-square by the number of samples m, which makes E_r scale like RMSE/√m;
  computed literally (last column) it matches no printed entry either, so E_r is read as
  the RMSE. The combinations without
  both axle displacements (I–V) leave the low-frequency road of at least one wheel to
  double integration of accelerations, which drifts: their mean-removed RMSE is
  millimetres with either covariance choice, where the paper prints 1.2–2.7e-4 m. The
  paper's ranking (VI best by far) is reproduced; its values for I–V are not, and no
  reading of eq. (35) or of the covariances that we tried gives them.
- **Fig. 10 and Table 8 (classes).** The vehicle is linear and the noise is a percentage
  of each channel's RMS, so with the same seed (the same road shape and the same worn
  vehicle) class B is class A scaled by 2 and class C by 4, up to the small nonlinearity
  of the foundation: the estimator faces the same problem, its parameter errors are the
  same for B and C, and its RMSE doubles per class (the diagnostics above). The paper's
  differences between classes come from different road realisations. Its 'order of
  1e-4 m' is met by class A; B and C are 2 and 4 times that by construction.
- **Fig. 11 at 25 m/s.** The paper's largest error, 1.1e-3 m at 25 m/s, is about 2.5
  times roadbench's J2 and 7 times J1W's, while roadbench's reference (vehicle known)
  grows only from 0.9e-4 to 1.5e-4 m between 5 and 25 m/s. The paper's covariances (4×
  the RMSE with the vehicle known, Table 4) together with its J2 parameter errors are a
  plausible cause; we have not checked that reading at 25 m/s.
- **Table 5, sets 2–5.** Only the first of its five unknown sets is a scenario id (u5 =
  {Mv, Iv, ks1, cs1, cs2}); the other four are run on the same drives with an explicit
  `Scenario.unknowns` (each parameter keeps its wear factor), outside the leaderboard.
"""


def reproduce(out_dir: str | Path = "leaderboard/paper", jobs: int | None = None,
              fast: bool = False, budget: int | None = None,
              cache: DriveCache | None = None, progress: bool = True) -> Path:
    """Run the paper suite and write ``out_dir/README.md`` with every table side by side
    and the figures as PNGs. ``fast``: seed 0 only and 10 noise samples for Table 4.
    ``budget`` overrides the estimators' evaluation budget (for quick checks).
    Returns the page's path."""
    from roadbench.leaderboard import load_results
    from roadbench.runner import run
    from roadbench.suites import suite_ids

    out = Path(out_dir)
    cache = cache if cache is not None else DriveCache()
    seeds = {0} if fast else set(range(5))
    ids = [i for i in suite_ids("paper") if int(i.rsplit("-s", 1)[1]) in seeds]
    # the results store keys rows by estimator version, not options: one directory per
    # (fast, budget) so that a quick check never stands in for the real run
    runs = out / ("runs" + ("-fast" if fast else "") + (f"-budget{int(budget)}" if budget
                                                       else ""))
    opts = {"budget": int(budget)} if budget else {}
    u5 = [i for i in ids if "-u5-" in i]
    u8 = [i for i in ids if "-u8-" in i]
    u0 = [i for i in ids if "-u0-" in i]
    common = {"jobs": jobs, "cache": cache, "progress": progress, "save_estimates": True}
    run(["mve-cuckoo-j1"], u5, runs, options={"mve-cuckoo-j1": opts}, **common)
    run(["mve-cuckoo", ALTERNATIVE], u8, runs,
        options={"mve-cuckoo": opts, ALTERNATIVE: opts}, **common)
    run([], u0, runs, **common)
    df = load_results(runs)
    t5 = table5_columns(seeds, runs / "table5_columns.csv", jobs=jobs, cache=cache,
                        options=opts, progress=progress)
    t4 = table4_over_seeds(seeds, n_samples=10 if fast else 100, cache=cache)
    figs = figures(df, out)
    for name in PROFILE_FIGURES:
        figs.append(profile_figure(profile_panels(runs, name, cache, opts), out / name))
    lines = ["| combination | channels | paper E_r (m) | roadbench RMSE (m) | ratio | "
             "with the paper's P, Q, R (m) | roadbench E_r by eq. 35 (m) |",
             "|---|---|---|---|---|---|---|"]
    for _, r in t4.iterrows():
        printed = f"{r['paper_Er_m']:.3g}"
        if r["paper_Er_read_m"] != r["paper_Er_m"]:
            printed += f" (read {r['paper_Er_read_m']:.3g})"
        lines.append(f"| {r['combination']} | {r['channels']} | {printed} | "
                     f"{_fmt_range(pd.Series([r['rmse_min_m'], r['rmse_m'], r['rmse_max_m']]))}"
                     " | "
                     f"{r['ratio']:.3g}{_flag(r['ratio'])} | {r['rmse_paper_cov_m']:.3g} | "
                     f"{r['Er_eq35_m']:.3g} |")
    sections = [
        "# The paper, reproduced",
        f"Regenerated by `roadbench paper{' --fast' if fast else ''}` (roadbench "
        f"{__import__('roadbench').__version__}): {len(ids)} scenarios of the `paper` suite, "
        f"seeds {sorted(seeds)}; medians and ranges over seeds. **×2+** marks a ratio "
        "outside [0.5, 2]; the reasons are at the end.",
        "## Table 4: measurement combinations (known vehicle, A-v15-n10, "
        f"{10 if fast else 100} noise samples per drive)\n\n"
        f"roadbench: the RMSE averaged over the noise samples of each seed's drive; median "
        f"(range) over the {len(seeds)} seed(s).\n\n" + "\n".join(lines),
        "## Tables 5–8: parameter errors",
        *parameter_tables(df),
        table5_section(df, t5),
        "## Figs. 6, 7 and 10–12",
        fig67_table(df),
        *speed_class_tables(df),
        "## Diagnostics",
        frequency_targets(cache, seeds),
        class_scaling(df),
        "## Figures\n\n" + "\n".join(f"![{p.stem}]({p.name})" for p in figs),
        EXPLANATIONS,
    ]
    return write_page(out / "README.md", sections)
