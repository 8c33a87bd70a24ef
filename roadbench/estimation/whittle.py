"""Maximum-likelihood vehicle parameters under the wheelbase constraint (debiased Whittle).

The measurements of a linear time-invariant vehicle driven by a stationary road, plus
white noise, are a stationary vector process with the spectral density matrix

    S(f) = |H(f)|^2 [P(f) a(f) a(f)^H + D],   a(f) = h_f(f) + h_r(f) exp(-i 2 pi f L / v)

with ``h_f``, ``h_r`` the channels' responses to the front and rear road inputs (from the
dynamic stiffness ``K - w^2 M + i w C``; tyres in series with the pavement's point
compliance ``c (1 - i w tau)``, ``tau`` a loss fitted with the vehicle), ``P`` the road's
temporal PSD at speed ``v`` (first-order ISO 8608 shape, level ``gd0`` fitted), ``D``
the stated white noise, ``H`` the known anti-aliasing filters (the grade's and the
decimation's) and the wheelbase delay an exact phase factor.

The likelihood is the *debiased* Whittle likelihood (Sykulski et al., "The debiased
Whittle likelihood", Biometrika 106, 2019): the tapered periodogram ``Y Y^H`` is
compared with its exact expectation for the finite record, ``E(f) = sum_tau r_w(tau)
gamma(tau) e^{-i 2 pi f tau}`` (``gamma`` the autocovariance of ``S``, ``r_w`` the
taper's autocorrelation), computed by FFT. The plain Whittle likelihood (``S`` in place
of ``E``) is biased by leakage and, here, by the wheelbase: over a record of ``T`` s the
rear wheel's road differs from the front's delayed by the ``L / v`` s at each end; both
are exact in ``E``. Cost O(N log N) per evaluation; the gradient is analytic (the
operator ``S -> E`` is linear and self-adjoint, so it is applied once to the weight
matrices; the vehicle matrices are polynomial in each parameter and are differentiated
exactly by central differences). Offsets move only frequency 0, which is left out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.fft
import scipy.optimize
import scipy.signal

from roadbench.physics.road import ISO8608_N0
from roadbench.physics.vehicle import CHANNELS, HalfCar

__all__ = ["WhittleData", "whittle_data", "whittle_nll", "whittle_fit", "WhittleFit",
           "decimation_response"]

#: The pavement loss ``tau`` is optimised in units of 1 ms (a scale like the log-parameters').
TAU_UNIT = 1e-3


def decimation_response(q: int, f: np.ndarray, fs: float) -> np.ndarray:
    """Amplitude response at ``f`` Hz of ``scipy.signal.decimate(..., q, ftype="fir",
    zero_phase=True)`` applied at ``fs`` Hz (its FIR: ``firwin(20 q + 1, 1 / q)``,
    Hamming); ones for ``q = 1``."""
    if q <= 1:
        return np.ones_like(np.asarray(f, float))
    b = scipy.signal.firwin(20 * q + 1, 1.0 / q, window="hamming")
    _, h = scipy.signal.freqz(b, worN=np.asarray(f, float), fs=fs)
    return np.abs(h)


@dataclass
class WhittleData:
    """Tapered, normalised DFT ordinates ``Y`` (F, m) at the band's bins ``bins`` of an
    ``n``-point record at ``fs`` Hz (``E[Y Y^H]`` is the model's ``E``), the taper's
    autocorrelation ``r_w`` on a 2n circle, the white-noise PSD per channel
    (``std^2 / fs_raw``, per Hz) and the filters' squared response on the 2n grid."""

    fs: float
    n: int
    bins: np.ndarray
    Y: np.ndarray
    r_w: np.ndarray
    noise_psd: np.ndarray
    filt2: np.ndarray
    noise_filt2: np.ndarray
    channels: tuple[str, ...]
    speed: float
    n_min: float


def whittle_data(y: np.ndarray, fs: float, channels, speed: float, noise_std: np.ndarray,
                 f_min: float = 0.5, f_max: float = 60.0, grade_decimation: int = 1,
                 grade_fs: float | None = None, n_min: float = 0.011,
                 oversample: float = 2.5, floor: float = 1e-3) -> WhittleData:
    """The :class:`WhittleData` of measurements ``y`` (N, m) sampled at ``fs`` Hz: low-pass
    filtered and decimated to at least ``oversample f_max`` Hz (``scipy.signal.decimate``, FIR,
    zero phase), each channel's mean removed, a Hann taper, the bins in ``[f_min,
    f_max]`` Hz. ``grade_decimation``: the sensor's own decimation from ``grade_fs``
    (its anti-aliasing filter is part of ``H``); ``noise_std`` per sample at ``fs``,
    floored at ``floor`` times each channel's RMS: a linear model of a drive is never exact
    (pavement dynamics, contact), and with noise-free data a rank-one spectrum would weigh
    that model error without limit."""
    y = np.asarray(y, float)
    rms = np.sqrt(np.mean((y - y.mean(axis=0)) ** 2, axis=0))
    noise_std = np.maximum(np.asarray(noise_std, float), floor * rms)
    f_max = min(float(f_max), 0.35 * fs)
    q = max(1, int(fs // (oversample * f_max)))
    if q > 1:
        y = scipy.signal.decimate(y, q, ftype="fir", axis=0, zero_phase=True)
    fs2 = fs / q
    n = y.shape[0]
    while scipy.fft.next_fast_len(n) != n:  # a 5-smooth length: the FFTs of 2n stay fast
        n -= 1
    y = y[(y.shape[0] - n) // 2:(y.shape[0] - n) // 2 + n]
    y = y - y.mean(axis=0)
    win = np.hanning(n)
    Y = np.fft.fft(y * win[:, None], axis=0) / np.sqrt(fs2 * np.sum(win**2))
    f = np.fft.fftfreq(n, 1.0 / fs2)
    bins = np.flatnonzero((f >= f_min) & (f <= f_max))
    # taper autocorrelation r_w(tau) / sum w^2 on a circle of 2n lags
    wpad = np.zeros(2 * n)
    wpad[:n] = win
    r = np.fft.ifft(np.abs(np.fft.fft(wpad)) ** 2).real / np.sum(win**2)
    f2 = np.abs(np.fft.fftfreq(2 * n, 1.0 / fs2))
    noise_filt2 = decimation_response(q, f2, fs) ** 2  # the noise comes after the grade's
    filt2 = noise_filt2.copy()
    if grade_decimation > 1 and grade_fs is not None:
        filt2 = filt2 * decimation_response(grade_decimation, f2, grade_fs) ** 2
    return WhittleData(fs=fs2, n=n, bins=bins, Y=Y[bins], r_w=r,
                       noise_psd=np.asarray(noise_std, float) ** 2 / fs,
                       filt2=filt2, noise_filt2=noise_filt2, channels=tuple(channels),
                       speed=float(speed), n_min=float(n_min))


def _selector(channels):
    sel = np.zeros((len(channels), 4))
    power = np.zeros(len(channels))
    for j, c in enumerate(channels):
        kind, idx = CHANNELS[c]
        sel[j, idx] = 1.0
        power[j] = 2.0 if kind == "acc" else 0.0
    return sel, power


def _raw(vehicle: HalfCar):
    K = vehicle.stiffness_matrix()
    K[2, 2] -= vehicle.kt1
    K[3, 3] -= vehicle.kt2
    return K, vehicle.damping_matrix(), vehicle.mass_matrix(), vehicle.wheelbase


def whittle_nll(vehicle: HalfCar, log_gd0: float, data: WhittleData, compliance: float = 0.0,
                names: tuple[str, ...] = (), grad: bool = False, tau: float = 0.0):
    """Debiased Whittle negative log-likelihood (nats, up to a constant) of ``vehicle``,
    the road level ``exp(log_gd0)`` (m^3) and the pavement's point compliance
    ``compliance (1 - i w tau)`` (m/N, ``tau`` s). With ``grad``, also its gradient with
    respect to ``log`` of each parameter in ``names``, to ``log_gd0`` and to ``tau``."""
    n2 = 2 * data.n
    fgrid = np.fft.fftfreq(n2, 1.0 / data.fs)
    pos = np.arange(n2 // 2 + 1)  # f >= 0 (the Nyquist bin included)
    f = np.abs(fgrid[pos])
    w = 2 * np.pi * f
    iw = 1j * w
    v = data.speed
    K, Cd, M, L = _raw(vehicle)
    cw = compliance * (1.0 - iw * tau)
    kt = np.array([vehicle.kt1, vehicle.kt2])
    kte = kt[None, :] / (1.0 + kt[None, :] * cw[:, None])
    Z = (K[None] + iw[:, None, None] * Cd[None] - (w**2)[:, None, None] * M[None]).astype(complex)
    Z[:, 2, 2] += kte[:, 0]
    Z[:, 3, 3] += kte[:, 1]
    Zinv = np.linalg.inv(Z)
    Q = np.stack([Zinv[:, :, 2] * kte[:, 0:1], Zinv[:, :, 3] * kte[:, 1:2]], axis=2)
    sel, power = _selector(data.channels)
    coord = np.argmax(sel, axis=1)  # the generalised coordinate of each channel
    mult = iw[:, None] ** power[None, :]
    hr = Q[:, coord, 1] * mult
    phase = np.exp(-iw * L / v)
    a = Q[:, coord, 0] * mult + hr * phase[:, None]  # (F+, m)
    gd0 = np.exp(log_gd0)
    alpha = 2 * np.pi * data.n_min * v  # first-order road: 2 s2 v / (alpha^2 + w^2) one-sided
    s2 = 2 * np.pi**2 * gd0 * ISO8608_N0**2
    P = s2 * v / (alpha**2 + w**2)  # two-sided temporal PSD, m^2/Hz
    filt2 = data.filt2[pos]
    m = a.shape[1]

    S = (filt2 * P)[:, None, None] * (a[:, :, None] * np.conj(a)[:, None, :])
    nf2 = data.noise_filt2[pos]
    S = S + (nf2[:, None] * data.noise_psd[None, :])[:, :, None] * np.eye(m)[None]
    # a real process: S(-f) = conj(S(f)) elementwise, so the autocovariance is real
    gam = scipy.fft.irfft(S.reshape(pos.size, m * m).T, n=n2, axis=1)  # (m m, 2n)
    Ehat = scipy.fft.rfft(gam * data.r_w[None, :], axis=1)  # (m m, F+)
    idx = 2 * np.asarray(data.bins)  # the record's n-grid is every 2nd bin of the 2n grid
    E = Ehat[:, idx].T.reshape(idx.size, m, m)
    E = 0.5 * (E + np.conj(np.transpose(E, (0, 2, 1))))
    Lc = np.linalg.cholesky(E)
    logdet = 2.0 * np.sum(np.log(np.abs(np.einsum("fii->fi", Lc))))
    Y = data.Y
    sol = np.linalg.solve(E, Y[:, :, None])[:, :, 0]  # E^-1 Y
    nll = float(logdet + np.sum((np.conj(Y) * sol).real))
    if not grad:
        return nll
    # d nll = sum_k tr(A_k dE_k), A = E^-1 - E^-1 Y Y^H E^-1; dE = debias(dS): push A back
    Einv = np.linalg.inv(E)
    A = Einv - sol[:, :, None] * np.conj(sol)[:, None, :]
    # dE_k,ij = sum_tau r(tau) dgam_ij(tau) e^{-i w_k tau} with dgam = irfft(dS): so
    # d nll = sum_tau sum_ij dgam_ij(tau) Re G_ij(tau), G_ij = r sum_k A_k,ji e^{-i w_k tau},
    # and sum_tau g irfft(X) = Re sum_l (c_l / 2n) conj(rfft(g)_l) X_l (c = 1 at 0 and
    # Nyquist, else 2): d nll = Re sum_l tr(W_l dS_l) with W_l below
    A_grid = np.zeros((m * m, n2), complex)
    A_grid[:, idx] = np.transpose(A, (0, 2, 1)).reshape(idx.size, m * m).T  # A_k,ji at ij
    G = (scipy.fft.fft(A_grid, axis=1) * data.r_w[None, :]).real
    ghat = scipy.fft.rfft(G, axis=1)  # (m m, F+)
    c_l = np.full(pos.size, 2.0)
    c_l[0] = 1.0
    c_l[-1] = 1.0
    W = np.transpose((np.conj(ghat) * (c_l / n2)[None, :]).T.reshape(pos.size, m, m),
                     (0, 2, 1))  # W_l = (conj ghat_l)^T

    # dS for a change da of a: filt2 P (da a^H + a da^H); for dP: filt2 dP a a^H
    Wa = np.matmul(W, a[:, :, None])[:, :, 0]  # W a
    aW = np.matmul(np.conj(a)[:, None, :], W)[:, 0, :]  # a^H W

    def via_a(da):
        # tr(W (da a^H + a da^H)) = a^H W da + da^H W a
        t = np.sum(aW * da, axis=1) + np.sum(np.conj(da) * Wa, axis=1)
        return float(np.sum((filt2 * P * t).real))

    def through(rhs, dL=0.0):  # rhs = dF - dZ Q (F+, 4, 2)
        dQ = np.matmul(Zinv, rhs)
        dhf = dQ[:, coord, 0] * mult
        dhr = dQ[:, coord, 1] * mult
        da = dhf + (dhr - hr * (iw * dL / v)[:, None]) * phase[:, None]
        return via_a(da)

    def tyre(i, dk):  # dF - dZ Q for a change dk (F+,) of tyre i's effective stiffness
        rhs = np.zeros((w.size, 4, 2), complex)
        rhs[:, 2 + i, :] = -dk[:, None] * Q[:, 2 + i, :]
        rhs[:, 2 + i, i] += dk
        return rhs

    out = []
    base = vehicle.as_dict()
    for name in names:
        value = base[name]
        if name in ("kt1", "kt2"):
            i = 0 if name == "kt1" else 1
            out.append(through(tyre(i, kt[i] / (1.0 + kt[i] * cw) ** 2)))
            continue
        h = 1e-6 * value
        mp = _raw(vehicle.replace(**{name: value + h}))
        mm = _raw(vehicle.replace(**{name: value - h}))
        dK, dC, dM = ((x - y) * value / (2 * h) for x, y in zip(mp[:3], mm[:3], strict=True))
        dL = (mp[3] - mm[3]) * value / (2 * h)
        dZQ = (np.matmul(dK, Q) + iw[:, None, None] * np.matmul(dC, Q)
               - (w**2)[:, None, None] * np.matmul(dM, Q))
        out.append(through(-dZQ, dL))
    # d/d log gd0: dP = P
    aWa = np.sum(aW * a, axis=1)
    out.append(float(np.sum((filt2 * P * aWa).real)))
    # d/d tau
    dc = -iw * compliance
    out.append(through(sum(tyre(i, -kt[i] ** 2 * dc / (1.0 + kt[i] * cw) ** 2)
                           for i in (0, 1))))
    return nll, np.array(out)


@dataclass
class WhittleFit:
    """The fit: ``values`` of the unknowns, ``gd0`` (m^3), the pavement loss ``tau`` (s),
    the final negative log-likelihood, iterations and evaluations, the optimiser's
    message."""

    values: dict[str, float]
    gd0: float
    tau: float
    nll: float
    iterations: int
    evaluations: int
    message: str


def whittle_fit(nominal: HalfCar, names: tuple[str, ...], bounds: dict[str, tuple[float, float]],
                data: WhittleData, compliance: float = 0.0, start: dict[str, float] | None = None,
                gtol: float = 1e-2, ftol: float = 1e-11, max_iter: int = 200) -> WhittleFit:
    """Minimise :func:`whittle_nll` over ``log`` of the parameters ``names`` (within
    ``bounds``), ``log gd0`` and the pavement loss, from ``start`` (default: nominal).
    L-BFGS-B stops when the largest projected gradient component is below ``gtol`` nats
    per unit log-parameter (with the likelihood's curvature at the optimum, 1e4-1e7 nats
    per unit log-parameter squared here, a parameter change below 1e-6) or when a step
    gains less than ``ftol`` of the likelihood's magnitude (1e4-1e5 nats: 1e-6 nats, far
    below the half nat of one standard error)."""
    base = nominal.as_dict()
    start = start or {}
    x0 = np.array([np.log(start.get(n, base[n])) for n in names])
    lo = np.array([np.log(bounds[n][0]) for n in names])
    hi = np.array([np.log(bounds[n][1]) for n in names])
    x0 = np.clip(x0, lo, hi)
    k = len(names)

    def unpack(x):
        vals = dict(zip(names, np.exp(x[:k]), strict=True))
        return nominal.replace(**vals), x[k], x[k + 1] * TAU_UNIT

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
                                  options={"maxiter": max_iter, "gtol": gtol, "ftol": ftol,
                                           "maxcor": 20})
    veh, lg, tau = unpack(res.x)
    return WhittleFit(values={n: getattr(veh, n) for n in names}, gd0=float(np.exp(lg)),
                      tau=float(tau), nll=float(res.fun), iterations=int(res.nit),
                      evaluations=n_eval, message=str(res.message))
