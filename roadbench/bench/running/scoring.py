"""Scores of an estimate against the hidden truth (computed by the trusted run process only)."""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np

from roadbench.bench.running.estimator import Estimate
from roadbench.scenarios.task import Task, Truth

__all__ = ["score", "combined_profile", "SCORE_COLUMNS"]

#: Columns every result row has (DESIGN.md), in order; per-parameter errors follow as
#: ``err_<name>_pct``.
SCORE_COLUMNS = (
    "estimator", "version", "scenario", "status", "rmse_m", "nrmse", "param_error_pct",
    "iri_error_pct", "wall_s", "error",
    "rmse_front_m", "rmse_rear_m", "rmse_raw_m", "iri_true", "iri_est", "class_true",
    "class_est", "cpu_s", "road_class", "speed", "noise_pct", "n_unknowns", "seed",
    "vehicle", "roadbench_version",
)


def combined_profile(profile: np.ndarray, task: Task) -> tuple[np.ndarray, float]:
    """One distance-domain profile from the estimates under both wheels.

    Sample ``k`` of the window is at ``x_k`` under the front wheel; the rear wheel at
    sample ``j`` is at ``x_j - wheelbase = x_{j - lag}`` with ``lag = wheelbase / dx``
    (``dx = speed dt``). The two are averaged where both cover the road,
    ``z_i = (front_i + rear_{i + lag}) / 2`` for ``x_0 <= x_i < x_{N - lag}``. Returns
    ``(z, dx)`` with ``z`` in m (the front series alone if the window is shorter than a
    wheelbase).
    """
    dx = task.speed * task.dt
    lag = int(round(task.vehicle().wheelbase / dx))
    n = profile.shape[0]
    if lag <= 0 or lag >= n:
        return np.asarray(profile[:, 0], float).copy(), dx
    return 0.5 * (profile[: n - lag, 0] + profile[lag:, 1]), dx


def _iri_and_class(z: np.ndarray, dx: float) -> tuple[float, str]:
    from roadbench.condition.iri import iri
    from roadbench.condition.roadclass import iso8608_class

    try:
        value = float(iri(z, dx))
    except ValueError:
        value = math.nan
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cls = iso8608_class(z - z.mean(), dx).road_class
    except ValueError:
        cls = ""
    return value, cls


def score(task: Task, truth: Truth, estimate: Estimate) -> dict[str, Any]:
    """Score columns for a validated ``estimate``.

    Profile: per wheel, the error after removing its mean (a profile has no absolute
    datum), RMS over the window; ``rmse_m`` is the mean of both wheels, ``nrmse`` that
    divided by the mean RMS of the (mean-removed) true profile, ``rmse_raw_m`` without
    mean removal. Parameters: ``err_<p>_pct`` = 100 (est - true) / true, and
    ``param_error_pct`` their mean absolute value (NaN with no unknowns). Condition:
    IRI (m/km) of the combined estimated and true profiles and its error in %, and their
    ISO 8608 classes.
    """
    true = truth.profile
    est = np.asarray(estimate.profile, float)
    err = est - true
    raw = np.sqrt(np.mean(err**2, axis=0))
    err = err - err.mean(axis=0)
    rmse = np.sqrt(np.mean(err**2, axis=0))
    true_c = true - true.mean(axis=0)
    rms_true = np.sqrt(np.mean(true_c**2, axis=0))
    row: dict[str, Any] = {
        "rmse_m": float(rmse.mean()),
        "rmse_front_m": float(rmse[0]),
        "rmse_rear_m": float(rmse[1]),
        "rmse_raw_m": float(raw.mean()),
        "nrmse": float(rmse.mean() / rms_true.mean()) if rms_true.mean() > 0 else math.nan,
    }
    errors = []
    for p, v in truth.parameters.items():
        e = 100.0 * (estimate.parameters[p] - v) / v
        row[f"err_{p}_pct"] = float(e)
        errors.append(abs(e))
    row["param_error_pct"] = float(np.mean(errors)) if errors else math.nan
    z_true, dx = combined_profile(true, task)
    z_est, _ = combined_profile(est, task)
    iri_true, cls_true = _iri_and_class(z_true, dx)
    iri_est, cls_est = _iri_and_class(z_est, dx)
    row.update(
        iri_true=iri_true,
        iri_est=iri_est,
        iri_error_pct=100.0 * (iri_est - iri_true) / iri_true if iri_true > 0 else math.nan,
        class_true=cls_true,
        class_est=cls_est,
    )
    return row
