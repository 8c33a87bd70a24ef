"""The ``oracle`` row: what a perfect estimator could reach (trusted parent only).

:func:`oracle_estimate` runs :func:`roadbench.estimation.smoother.oracle_smoother` with
the truth's vehicle, pavement compliance, the road's true class spectrum and the true
noise statistics of every channel. It is computed like the ``reference`` row and
returns the true parameters.
"""

from __future__ import annotations

import numpy as np

from roadbench.bench.estimator import Estimate
from roadbench.estimation.smoother import oracle_smoother, pavement_compliance, road_prior
from roadbench.physics.pavement import Pavement
from roadbench.scenarios.task import Task, Truth

__all__ = ["oracle_estimate", "oracle_inputs"]


def oracle_inputs(task: Task, truth: Truth) -> dict:
    """The true model of a scenario as keyword arguments of ``oracle_smoother``."""
    meta = truth.drive.meta.get("profile_meta", {})
    if "gd0" in meta:
        prior = road_prior(float(meta["gd0"]), float(meta["n_min"]))
    else:  # a measured road (world 3): its own ISO 8608 fit, over the front wheel's road
        from roadbench.condition.roadclass import iso8608_class

        dx = truth.scenario.speed * truth.scenario.dt
        road = truth.drive.roughness[truth.drive.x_wheel[:, 0] >= 0.0, 0]
        fit = iso8608_class(road, dx)
        prior = road_prior(float(fit.gd0), 1.0 / (road.size * dx))
    channels = list(task.channels)
    rms = np.sqrt(np.mean(task.record[channels].to_numpy() ** 2, axis=0))
    std = np.array([truth.noise["noise_std"][c] for c in channels])
    return {
        "vehicle": truth.vehicle, "channels": channels, "dt": task.dt, "speed": task.speed,
        "prior": prior, "noise_std": np.maximum(std, 1e-6 * rms),
        "bias_std": np.array([truth.noise["bias_std"][c] for c in channels]),
        "x0_mean": task.x0_mean, "x0_cov": task.x0_cov,
        "compliance": pavement_compliance(Pavement(L=truth.scenario.length)),
    }


def oracle_estimate(task: Task, truth: Truth) -> Estimate:
    """The oracle's :class:`Estimate`: smoothed roughness (N, 2) m, states, the true
    parameters."""
    profile, states, _ = oracle_smoother(y=task.y(), **oracle_inputs(task, truth))
    return Estimate(profile=profile, parameters=dict(truth.parameters), states=states)
