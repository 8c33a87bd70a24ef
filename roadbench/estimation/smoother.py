"""The oracle: the minimum-variance (Rauch–Tung–Striebel) smoother of the true model.

What a perfect estimator could know: the true vehicle, the true pavement (its static
point compliance, in series with each tyre), the road's true ISO 8608 class spectrum as
a prior (a first-order shaping filter per wheel), the true noise statistics (white
noise std and offset std of every channel) and the task's initial-state prior. The
state is ``[q_dot, q, z_front, z_rear, offsets]``; the continuous model is discretised
exactly at the task's sample period (matrix exponential, Van Loan for the process
noise), filtered forward and smoothed backward (fixed interval).

The model leaves out what a linear-Gaussian smoother cannot carry: the rear wheel's
road being the front's one wheelbase later (the two roads are independent a priori),
the pavement's dynamic (not static) response, unilateral contact and the sensor's
anti-aliasing filter (its pass band is taken as flat).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from roadbench.physics.pavement import Pavement
from roadbench.physics.road import ISO8608_N0
from roadbench.physics.vehicle import HalfCar

__all__ = ["RoadPrior", "road_prior", "kalman_smoother", "SmootherResult",
           "oracle_smoother", "pavement_compliance"]


@dataclass(frozen=True)
class RoadPrior:
    """First-order shaping filter ``dz/dx = -alpha z + sigma xi(x)`` (xi unit white in
    space), whose one-sided PSD ``2 sigma² / (alpha² + (2 pi n)²)`` is ``gd0 (n/n0)^-2``
    above ``n_min``: ``sigma² = 2 pi² gd0 n0²``, ``alpha = 2 pi n_min`` (1/m)."""

    alpha: float
    sigma2: float

    @property
    def variance(self) -> float:
        """Stationary variance of the elevation, m²."""
        return self.sigma2 / (2.0 * self.alpha)


def road_prior(gd0: float, n_min: float) -> RoadPrior:
    """The :class:`RoadPrior` of an ISO 8608 spectrum ``gd0`` (m³) cut below ``n_min``
    (cycles/m)."""
    return RoadPrior(alpha=2.0 * np.pi * n_min, sigma2=2.0 * np.pi**2 * gd0 * ISO8608_N0**2)


def pavement_compliance(pavement: Pavement) -> float:
    """Static deflection per unit point load of the beam on its Pasternak foundation,
    ``1 / (2 sqrt(k1) sqrt(Gp + 2 sqrt(D k1)))``, m/N (0 for a rigid road):
    :meth:`Pavement.static_compliance`."""
    return pavement.static_compliance()


@dataclass(frozen=True)
class SmootherResult:
    """Filtered and smoothed means (N, n) and the smoothed covariances (N, n, n)."""

    x_filt: np.ndarray
    x_smooth: np.ndarray
    P_smooth: np.ndarray
    P_filt: np.ndarray


def kalman_smoother(Phi: np.ndarray, Qd: np.ndarray, Cm: np.ndarray, R: np.ndarray,
                    y: np.ndarray, x0: np.ndarray, P0: np.ndarray) -> SmootherResult:
    """Kalman filter and RTS smoother of ``x_{k+1} = Phi x_k + w_k`` (cov ``Qd``),
    ``y_k = Cm x_k + v_k`` (cov ``R``), ``x_0 ~ N(x0, P0)``. Returns a
    :class:`SmootherResult` (means and covariances in the state's units)."""
    with warnings.catch_warnings():
        # a noiseless channel's R is its 1e-6 floor: S is ill-conditioned but positive
        # definite, and the Joseph-form update stays symmetric and stable
        warnings.simplefilter("ignore", scipy.linalg.LinAlgWarning)
        return _kalman_smoother(Phi, Qd, Cm, R, y, x0, P0)


def _kalman_smoother(Phi, Qd, Cm, R, y, x0, P0) -> SmootherResult:
    n_t, n = y.shape[0], Phi.shape[0]
    xf = np.empty((n_t, n))
    Pf = np.empty((n_t, n, n))
    xp = np.empty((n_t, n))
    Pp = np.empty((n_t, n, n))
    x, P = np.asarray(x0, float), np.asarray(P0, float)
    for k in range(n_t):
        xp[k], Pp[k] = x, P
        S = Cm @ P @ Cm.T + R
        K = scipy.linalg.solve(S, Cm @ P, assume_a="pos").T
        x = x + K @ (y[k] - Cm @ x)
        ikc = np.eye(n) - K @ Cm
        P = ikc @ P @ ikc.T + K @ R @ K.T  # Joseph form
        xf[k], Pf[k] = x, P
        x = Phi @ x
        P = Phi @ P @ Phi.T + Qd
    xs = xf.copy()
    Ps = Pf.copy()
    for k in range(n_t - 2, -1, -1):
        J = scipy.linalg.solve(Pp[k + 1], Phi @ Pf[k], assume_a="pos").T
        xs[k] = xf[k] + J @ (xs[k + 1] - xp[k + 1])
        Ps[k] = Pf[k] + J @ (Ps[k + 1] - Pp[k + 1]) @ J.T
    return SmootherResult(x_filt=xf, x_smooth=xs, P_smooth=Ps, P_filt=Pf)


def _van_loan(F: np.ndarray, Qc: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation of ``dx = F x dt + dW`` (intensity ``Qc``): ``(Phi, Qd)``."""
    n = F.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -F
    M[:n, n:] = Qc
    M[n:, n:] = F.T
    E = scipy.linalg.expm(M * dt)
    Phi = E[n:, n:].T
    Qd = Phi @ E[:n, n:]
    return Phi, 0.5 * (Qd + Qd.T)


def oracle_smoother(
    vehicle: HalfCar,
    y: np.ndarray,
    channels: list[str] | tuple[str, ...],
    dt: float,
    speed: float,
    prior: RoadPrior,
    noise_std: np.ndarray,
    bias_std: np.ndarray,
    x0_mean: np.ndarray,
    x0_cov: np.ndarray,
    compliance: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Smoothed roughness under both wheels (N, 2) m, vehicle states (N, 8) and the
    roughness posterior std (N, 2) m, from measurements ``y`` (N, m) of ``channels``
    sampled every ``dt`` s at ``speed`` m/s. Each tyre acts in series with the pavement
    compliance (m/N); ``noise_std``, ``bias_std`` (m,) are the true white-noise and
    offset std of each channel (SI)."""
    c = float(compliance)
    veh = vehicle.replace(kt1=vehicle.kt1 / (1.0 + vehicle.kt1 * c),
                          kt2=vehicle.kt2 / (1.0 + vehicle.kt2 * c))
    a, g = veh.state_space()
    cm, h = veh.measurement(list(channels))
    m = len(channels)
    bias_std = np.asarray(bias_std, float)
    biased = np.flatnonzero(bias_std > 0)
    nb = biased.size
    n = 10 + nb
    F = np.zeros((n, n))
    F[:8, :8] = a
    F[:8, 8:10] = g
    F[8:10, 8:10] = -prior.alpha * speed * np.eye(2)
    Qc = np.zeros((n, n))
    Qc[8:10, 8:10] = prior.sigma2 * speed * np.eye(2)
    Phi, Qd = _van_loan(F, Qc, dt)
    Cm = np.zeros((m, n))
    Cm[:, :8] = cm
    Cm[:, 8:10] = h
    for j, ch in enumerate(biased):
        Cm[ch, 10 + j] = 1.0
    R = np.diag(np.asarray(noise_std, float) ** 2)
    x0 = np.zeros(n)
    x0[:8] = x0_mean
    P0 = np.zeros((n, n))
    P0[:8, :8] = x0_cov
    P0[8:10, 8:10] = prior.variance * np.eye(2)
    # the road under the wheels at the window start: near the axles' prior displacement,
    # with the class's whole variance as the uncertainty
    x0[8:10] = np.asarray(x0_mean)[6:8]
    P0[10:, 10:] = np.diag(bias_std[biased] ** 2)
    res = kalman_smoother(Phi, Qd, Cm, R, np.asarray(y, float), x0, P0)
    std = np.sqrt(np.maximum(res.P_smooth[:, [8, 9], [8, 9]], 0.0))
    return res.x_smooth[:, 8:10], res.x_smooth[:, :8], std
