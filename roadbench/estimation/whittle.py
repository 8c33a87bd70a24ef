"""Maximum-likelihood vehicle parameters under the wheelbase constraint (Whittle).

The measurements of a linear time-invariant vehicle driven by a stationary road, plus
white noise, are a stationary vector process whose spectral density at each frequency is
rank one plus diagonal:

    S(w) = P(w) a(w) a(w)^H + D,      a(w) = h_f(w) + h_r(w) exp(-i w L / v)

with ``h_f``, ``h_r`` the channels' responses to the front and rear road inputs (from the
dynamic stiffness ``K - w^2 M + i w C``; tyres in series with the pavement's static
compliance), ``P`` the road's temporal PSD at speed ``v`` (ISO 8608 shape
``gd0 (n / n0)^-2``, ``gd0`` estimated), ``D`` the white noise (stated) and the
wheelbase delay an exact phase factor. The Whittle likelihood
``sum_w log det S + Y^H S^-1 Y`` of the tapered periodogram ``Y`` is evaluated in O(N m)
through the matrix determinant lemma and Sherman-Morrison, with an analytic gradient
(the matrices ``K, M, C, F`` are polynomial in each parameter, so their derivatives are
taken exactly by central differences of the matrices; everything downstream is chain
rule). Offsets only move the zero frequency, which is left out.

:func:`whittle_fit` minimises it over the log-parameters within the task's bounds
(L-BFGS-B).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.optimize

from roadbench.physics.road import ISO8608_N0
from roadbench.physics.vehicle import CHANNELS, HalfCar

__all__ = ["WhittleData", "whittle_data", "whittle_nll", "whittle_fit", "WhittleFit"]


@dataclass
class WhittleData:
    """Tapered, normalised DFT ordinates ``Y`` (F, m) at angular frequencies ``w`` (F,)
    rad/s, such that ``E[Y Y^H] = S(w)`` (two-sided PSD per Hz); ``noise_var`` (m,) the
    white-noise PSD per channel (std^2 / fs)."""

    w: np.ndarray
    Y: np.ndarray
    noise_psd: np.ndarray
    channels: tuple[str, ...]
    speed: float


def whittle_data(y: np.ndarray, fs: float, channels, speed: float, noise_std: np.ndarray,
                 f_min: float = 0.5, f_max: float | None = None, taper: str = "hann"
                 ) -> WhittleData:
    """The :class:`WhittleData` of measurements ``y`` (N, m) sampled at ``fs`` Hz: each
    channel's mean removed, a Hann taper, frequencies in ``[f_min, f_max]`` Hz (default
    ``f_max``: 0.35 fs, inside every grade's anti-aliasing pass band)."""
    y = np.asarray(y, float)
    y = y - y.mean(axis=0)
    n = y.shape[0]
    import scipy.signal.windows as windows

    win = {"hann": lambda: np.hanning(n), "none": lambda: np.ones(n),
           "tukey": lambda: windows.tukey(n, 0.3),
           "blackman": lambda: np.blackman(n)}[taper]()
    Y = np.fft.rfft(y * win[:, None], axis=0) / np.sqrt(fs * np.sum(win**2))
    f = np.fft.rfftfreq(n, 1.0 / fs)
    f_max = 0.35 * fs if f_max is None else min(f_max, 0.45 * fs)
    keep = (f >= f_min) & (f <= f_max)
    return WhittleData(w=2 * np.pi * f[keep], Y=Y[keep], noise_psd=np.asarray(noise_std) ** 2 / fs,
                       channels=tuple(channels), speed=float(speed))


def _selector(channels):
    """(m, 4) selector of generalised coordinates and (m,) power of i w per channel
    (2 for accelerations, 0 for displacements)."""
    sel = np.zeros((len(channels), 4))
    power = np.zeros(len(channels))
    for j, c in enumerate(channels):
        kind, idx = CHANNELS[c]
        sel[j, idx] = 1.0
        power[j] = 2.0 if kind == "acc" else 0.0
    return sel, power


def _raw(vehicle: HalfCar):
    """K without the tyres, C, M and the wheelbase of ``vehicle``."""
    K = vehicle.stiffness_matrix()
    K[2, 2] -= vehicle.kt1
    K[3, 3] -= vehicle.kt2
    return K, vehicle.damping_matrix(), vehicle.mass_matrix(), vehicle.wheelbase


def whittle_nll(vehicle: HalfCar, log_gd0: float, data: WhittleData, compliance: float = 0.0,
                names: tuple[str, ...] = (), grad: bool = False, tau: float = 0.0):
    """Whittle negative log-likelihood (nats, up to a constant) of ``vehicle``, the road
    level ``exp(log_gd0)`` (m^3) and the pavement's point compliance
    ``compliance (1 - i w tau)`` (m/N; ``tau`` s: its loss, in series with each tyre).
    With ``grad``, also its gradient with respect to ``log`` of each parameter in
    ``names``, to ``log_gd0`` and to ``tau`` (the last two)."""
    K, Cd, M, L = _raw(vehicle)
    w = data.w
    v = data.speed
    iw = 1j * w
    cw = compliance * (1.0 - iw * tau)  # (F,) complex compliance
    kt = np.array([vehicle.kt1, vehicle.kt2])
    kte = kt[None, :] / (1.0 + kt[None, :] * cw[:, None])  # (F, 2)
    Z = K[None] + iw[:, None, None] * Cd[None] - (w**2)[:, None, None] * M[None]
    Z = Z.astype(complex)
    Z[:, 2, 2] += kte[:, 0]
    Z[:, 3, 3] += kte[:, 1]
    Fw = np.zeros((w.size, 4, 2), complex)
    Fw[:, 2, 0] = kte[:, 0]
    Fw[:, 3, 1] = kte[:, 1]
    phase = np.exp(-iw * L / v)
    sel, power = _selector(data.channels)
    gd0 = np.exp(log_gd0)
    fhz = w / (2 * np.pi)
    P = gd0 * ISO8608_N0**2 * v / (2.0 * fhz**2)  # two-sided temporal PSD, m^2/Hz
    Dn = data.noise_psd
    dinv = 1.0 / Dn
    Q = np.linalg.solve(Z, Fw)  # (F, 4, 2)
    mult = (iw[:, None]) ** power[None, :]  # (F, m)
    hf = (Q[:, :, 0] @ sel.T) * mult
    hr = (Q[:, :, 1] @ sel.T) * mult
    a = hf + hr * phase[:, None]
    Y = data.Y
    s = np.sum(np.abs(a) ** 2 * dinv, axis=1)  # a^H D^-1 a
    t = np.sum(np.conj(a) * dinv * Y, axis=1)  # a^H D^-1 Y
    yy = np.sum(np.abs(Y) ** 2 * dinv, axis=1)
    den = 1.0 + P * s
    nll = float(np.sum(np.log(den) + yy - P * np.abs(t) ** 2 / den)
                + w.size * np.sum(np.log(Dn)))
    if not grad:
        return nll
    # d nll_f = (P/den + P^2 |t|^2/den^2) ds - (P/den) d|t|^2 with ds = 2 Re sum conj(a)
    # D^-1 da and d|t|^2 = 2 Re sum t D^-1 conj(Y) da: d nll = 2 Re sum_j conj(G_j) da_j
    dn_ds = P / den + P**2 * np.abs(t) ** 2 / den**2
    G = (dn_ds[:, None] * a - (P / den)[:, None] * np.conj(t)[:, None] * Y) * dinv[None, :]
    dnll_dP = s / den - np.abs(t) ** 2 / den**2

    def through(dZ, dF, dL=0.0):
        dQ = np.linalg.solve(Z, dF - dZ @ Q)
        dhf = (dQ[:, :, 0] @ sel.T) * mult
        dhr = (dQ[:, :, 1] @ sel.T) * mult
        da = dhf + (dhr - hr * (iw * dL / v)[:, None]) * phase[:, None]
        return 2.0 * float(np.sum((np.conj(G) * da).real))

    def tyre(i, dkte):  # a change dkte (F,) of tyre i's effective stiffness
        dZ = np.zeros((w.size, 4, 4), complex)
        dZ[:, 2 + i, 2 + i] = dkte
        dF = np.zeros((w.size, 4, 2), complex)
        dF[:, 2 + i, i] = dkte
        return dZ, dF

    out = []
    base = vehicle.as_dict()
    for name in names:
        value = base[name]
        if name in ("kt1", "kt2"):
            i = 0 if name == "kt1" else 1
            # d kte / d log kt = kt / (1 + kt c)^2
            out.append(through(*tyre(i, kt[i] / (1.0 + kt[i] * cw) ** 2)))
            continue
        h = 1e-6 * value
        mp = _raw(vehicle.replace(**{name: value + h}))
        mm = _raw(vehicle.replace(**{name: value - h}))
        # p d/dp of matrices polynomial in p: central differences are exact to rounding
        dK, dC, dM = ((x - y) * value / (2 * h) for x, y in zip(mp[:3], mm[:3], strict=True))
        dL = (mp[3] - mm[3]) * value / (2 * h)
        dZ = dK[None] + iw[:, None, None] * dC[None] - (w**2)[:, None, None] * dM[None]
        out.append(through(dZ.astype(complex), np.zeros((w.size, 4, 2), complex), dL))
    out.append(float(np.sum(dnll_dP * P)))  # d/d log gd0: dP = P
    # d/d tau: dc = -i w compliance, dkte = -kt^2 dc / (1 + kt c)^2
    dc = -iw * compliance
    dZ = np.zeros((w.size, 4, 4), complex)
    dF = np.zeros((w.size, 4, 2), complex)
    for i in (0, 1):
        dk = -kt[i] ** 2 * dc / (1.0 + kt[i] * cw) ** 2
        dZ[:, 2 + i, 2 + i] = dk
        dF[:, 2 + i, i] = dk
    out.append(through(dZ, dF))
    return nll, np.array(out)


#: The pavement loss ``tau`` is optimised in units of 1 ms (a scale like the log-parameters').
TAU_UNIT = 1e-3


@dataclass
class WhittleFit:
    """The fit: ``values`` of the unknowns, ``gd0`` (m^3), the pavement loss ``tau`` (s),
    the final negative
    log-likelihood, iterations and evaluations, and the optimiser's message."""

    values: dict[str, float]
    gd0: float
    tau: float
    nll: float
    iterations: int
    evaluations: int
    message: str


def whittle_fit(nominal: HalfCar, names: tuple[str, ...], bounds: dict[str, tuple[float, float]],
                data: WhittleData, compliance: float = 0.0, start: dict[str, float] | None = None,
                gtol: float = 1e-4, max_iter: int = 300) -> WhittleFit:
    """Minimise :func:`whittle_nll` over ``log`` of the parameters ``names`` (within
    ``bounds``) and ``log gd0``, from ``start`` (default: the nominal values). Stops when
    the largest projected gradient component is below ``gtol`` nats per unit
    log-parameter (L-BFGS-B)."""
    base = nominal.as_dict()
    x0 = np.array([np.log((start or base)[n] if start and n in start else base[n])
                   for n in names])
    lo = np.array([np.log(bounds[n][0]) for n in names])
    hi = np.array([np.log(bounds[n][1]) for n in names])

    k = len(names)

    def unpack(x):
        vals = dict(zip(names, np.exp(x[:k]), strict=True))
        return nominal.replace(**vals), x[k], x[k + 1] * TAU_UNIT

    # road level: start from the displacement-free guess 1e-5 m^3 (between A and B)
    g0 = np.log(6.4e-5)
    # a better start: profile the level at the start vehicle by a 1-D search
    veh0 = nominal.replace(**dict(zip(names, np.exp(x0), strict=True)))
    grid = np.log(16e-6) + np.log(4.0) * np.arange(-2, 6)
    g0 = float(grid[np.argmin([whittle_nll(veh0, g, data, compliance) for g in grid])])
    xs = np.concatenate([x0, [g0, 0.0]])
    n_eval = 0

    def fun(x):
        nonlocal n_eval
        n_eval += 1
        veh, lg, tau = unpack(x)
        f, g = whittle_nll(veh, lg, data, compliance, names, grad=True, tau=tau)
        g[-1] *= TAU_UNIT
        return f, g

    bnds = (list(zip(lo, hi, strict=True)) + [(np.log(1e-8), np.log(1e-1))]
            + [(0.0, (0.02 if compliance > 0 else 0.0) / TAU_UNIT)])
    res = scipy.optimize.minimize(fun, xs, jac=True, method="L-BFGS-B", bounds=bnds,
                                  options={"maxiter": max_iter, "gtol": gtol, "ftol": 1e-15,
                                           "maxcor": 20})
    veh, lg, tau = unpack(res.x)
    return WhittleFit(values={n: getattr(veh, n) for n in names}, gd0=float(np.exp(lg)),
                      tau=float(tau),
                      nll=float(res.fun), iterations=int(res.nit), evaluations=n_eval,
                      message=str(res.message))
