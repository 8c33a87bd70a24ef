"""The paper's Figs. 10-12 redrawn from the run's results, and the profile panels of
Figs. 6, 7, 10 and 11 from saved estimates."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from roadbench.paper.tables import (
    ALTERNATIVE,
    FIG10_POINTS,
    FIG11_POINTS,
    PAPER_FIG12_BOUND_PCT,
    PARAMS8,
    case_rows,
    median_of,
)
from roadbench.scenarios.cache import DriveCache
from roadbench.scenarios.task import make_task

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
            med = [median_of(case_rows(df, stem, est), "nrmse") for _, stem in points]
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
            rows = case_rows(df, stem, est)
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


def profile_panels(df_dir: Path, figure: str, cache: DriveCache | None,
                   options: dict) -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
    """The panels of one profile figure: each estimate from the run's saved estimates
    (``roadbench run --save-estimates``), or estimated again if it was not kept."""
    from roadbench.bench.running.plugins import get_estimator
    from roadbench.bench.running.runner import load_saved_estimate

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
