"""Profile reconstruction for a given vehicle: the MVE on a task's measurements.

The building block of the paper's method: with a candidate vehicle, the Gillijns–De Moor
filter (``roadbench.estimation.mve``) estimates the unknown road input under each wheel (roughness
minus pavement deflection) and the states from measurement set I. It is also what the
benchmark's ``reference`` row runs with the true vehicle.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from roadbench.estimation.mve import mve_filter, mve_filter_steady
from roadbench.physics.vehicle import HalfCar, discretize
from roadbench.scenarios.scenario import SET_I

if TYPE_CHECKING:  # annotations only: importing this module stays light
    from roadbench.scenarios.task import Task

__all__ = ["noise_std", "mve_reconstruct", "Q_DEFAULT"]

#: Process-noise variance of the MVE (per state, SI²): the simulated vehicle has no
#: process noise; a tiny Q keeps the recursion well conditioned (docs/paper-notes.md: the paper's
#: Q = 0.1 I mixes units and costs accuracy).
Q_DEFAULT = 1e-14


def noise_std(task: Task, channels: Sequence[str]) -> np.ndarray:
    """Noise std (SI) of each channel implied by the stated noise level.

    The noise is ``p`` % of the clean RMS, and ``RMS_noisy² = RMS_clean² (1 + p²)``, so the
    clean RMS is estimated from the whole record without the truth. A floor of 1e-6 of
    the RMS keeps ``R`` invertible at 0 % noise. In world 2 the sensor grade's stated
    white noise (``task.meta["sensor_noise_std"]``) is added in quadrature. In world 3
    (``task.meta["noise_reference"]``) ``p`` % is of the stated reference RMS of each
    channel, an absolute level: the std is exactly ``p × rms``.
    """
    p = task.noise_pct / 100.0
    sensor = task.meta.get("sensor_noise_std")
    reference = task.meta.get("noise_reference")
    if reference:
        rms = np.array([reference["rms"][c] for c in channels])
        std = np.maximum(p * rms, 1e-6 * rms)
    else:
        rms = np.sqrt(np.mean(task.record[list(channels)].to_numpy() ** 2, axis=0))
        std = np.maximum(p * rms / np.sqrt(1.0 + p**2), 1e-6 * rms)
    if sensor:  # world 2: the grade's stated white noise, in quadrature
        std = np.sqrt(std**2 + np.array([sensor[c] for c in channels]) ** 2)
    return std


def mve_reconstruct(
    task: Task,
    vehicle: HalfCar,
    channels: Sequence[str] = SET_I,
    q_var: float = Q_DEFAULT,
    steady: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Road input under both wheels (N, 2) in m and states (N, 8) over the task window.

    ``steady=False`` (default) runs the exact per-sample recursion from the task's prior
    (compiled when numba is available: ``mve.mve_filter(compiled=True)``);
    ``steady=True`` uses the converged gains as an LTI system: faster, but the start-up
    transient from the initial-state error then decays only with the filter's slowest
    pole (~600 samples at dt = 0.0005 s) and costs accuracy on a 40 m window.
    """
    missing = [ch for ch in channels if ch not in task.channels]
    if missing:
        raise ValueError(f"the MVE needs channel(s) {', '.join(missing)}; this task has "
                         f"{', '.join(task.channels)}")
    a, g = vehicle.state_space()
    ad, gd = discretize(a, g, task.dt, hold="zoh")
    c, h = vehicle.measurement(list(channels))
    y = task.y(list(channels))
    r = np.diag(noise_std(task, channels) ** 2)
    q = np.eye(8) * q_var
    if steady:
        res = mve_filter_steady(ad, gd, c, h, q, r, y, task.x0_mean, task.x0_cov)
    else:
        res = mve_filter(ad, gd, c, h, q, r, y, task.x0_mean, task.x0_cov, compiled=True)
    return res.d_hat, res.x_hat
