"""Vehicle parameters and road level by the Whittle likelihood of any channel set.

Works from accelerations alone (the ``phone`` grade) as from any other channels: the
model is the half car's linear response to *one* road, the rear wheel's input the front
wheel's one wheelbase ``L`` later (speed ``v``). Per frequency ``f`` (Hz) the channels'
response to the front wheel's road is ``h(f) = H_1(f) + H_2(f) e^{-i 2 pi f L / v}``
(``H_j = C (i w I - A)^-1 G_j + D_j``), the road's one-sided temporal PSD
``G_t(f) = G_d(f / v) / v`` with ISO 8608's ``G_d(n) = G_d(n_0) (n / n_0)^-2`` seen through
the tyre's moving average of base ``B`` (gain ``sinc²(n B)``; ``B = 0`` a point
follower), and each channel carries white noise of a stated std. The expected
periodogram of the channels (per sample, two-sided) is then rank one plus diagonal::

    S(f) = G_t(f) / (2 dt) h(f) h(f)^*  +  diag(sigma²)

and the Whittle negative log-likelihood of the (Hann-tapered, mean-removed) record's
DFT vectors ``d_k`` is ``sum_k log det S(f_k) + d_k^* S(f_k)^-1 d_k / N`` over the
frequencies of a band (:func:`whittle_nll`). Double integration never happens: an
accelerometer's drift, its offset, sits in the DC bin, which the band leaves out, and
long road waves, which accelerations do not see, get no weight.

The rear-follows-front delay is what makes the parameters identifiable from
accelerations: it ties the two wheels' inputs together, so the body's heave and pitch
responses cannot trade against the road's level. The pavement's compliance and lift-off
are left out (a rigid road, permanent contact).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.optimize

from roadbench.physics.road import ISO8608_N0
from roadbench.physics.vehicle import HalfCar

__all__ = ["one_road_response", "Periodogram", "periodogram", "expected_periodogram",
           "whittle_nll", "WhittleFit",
           "whittle_fit"]


def one_road_response(vehicle: HalfCar, channels: Sequence[str], speed: float,
                      f: np.ndarray) -> np.ndarray:
    """``h(f)`` (F, m): each channel's complex response (SI per m of road) to the front
    wheel's road at frequencies ``f`` (Hz), the rear wheel on the same road one wheelbase
    later."""
    a, g = vehicle.state_space()
    c, d = vehicle.measurement(list(channels))
    w = 2j * np.pi * np.asarray(f, float)
    resolvent = np.linalg.solve(w[:, None, None] * np.eye(a.shape[0])[None] - a[None], g[None])
    hf = np.einsum("mk,fkj->fmj", c, resolvent) + d[None]
    delay = np.exp(-w * vehicle.wheelbase / speed)
    return hf[:, :, 0] + hf[:, :, 1] * delay[:, None]


@dataclass(frozen=True)
class Periodogram:
    """The tapered DFT vectors ``d`` (F, m) of a record of ``n`` samples at the Fourier
    frequencies ``f`` (F,) Hz (bin indices ``k``) of a band, normalised so that
    ``E[d d^*] / n`` is the taper-smoothed per-sample PSD (``sum(taper²) = n``);
    ``rho`` (n,) the taper's autocorrelation ``sum_t w_t w_{t+tau} / n``."""

    f: np.ndarray
    k: np.ndarray
    d: np.ndarray
    n: int
    dt: float
    rho: np.ndarray


def periodogram(y: np.ndarray, dt: float, band: tuple[float, float]) -> Periodogram:
    """The :class:`Periodogram` of the columns of ``y`` (N, m) sampled every ``dt`` s:
    each column's mean removed, a Hann taper (scaled to unit mean square), the DFT bins
    with ``band[0] <= f <= band[1]`` Hz and at least two bins from 0 (where the mean and
    the channels' constant offsets leak)."""
    y = np.asarray(y, float)
    n = y.shape[0]
    taper = np.hanning(n)
    taper /= np.sqrt(np.mean(taper**2))
    spec = np.fft.rfft((y - y.mean(axis=0)) * taper[:, None], axis=0)
    f = np.fft.rfftfreq(n, dt)
    k = np.arange(f.size)
    keep = (f >= band[0]) & (f <= band[1]) & (k >= 2)
    full = np.fft.irfft(np.abs(np.fft.rfft(taper, 2 * n)) ** 2, 2 * n)[:n] / n
    return Periodogram(f=f[keep], k=k[keep], d=spec[keep], n=n, dt=float(dt), rho=full)


def expected_periodogram(gain: np.ndarray, noise_std: np.ndarray, pg: Periodogram,
                         psd: np.ndarray) -> np.ndarray:
    """``E[d_k d_k^*] / n`` (F, m, m) exactly, for the band of ``pg``: the model's
    per-sample cross-spectral matrix ``psd(nu) h h^* + diag(sigma²)`` given on the grid
    ``nu_j = j / M`` cycles per sample (``gain``: ``h`` (M//2 + 1, m), ``psd`` the road's
    per-sample two-sided PSD there), turned into cross-covariances by inverse FFT,
    weighted by the taper's autocorrelation and transformed back at the record's
    Fourier frequencies (the debiased Whittle likelihood's expectation: leakage and the
    taper's smoothing included)."""
    n = pg.n
    half = gain.shape[0]
    big_m = 2 * (half - 1)
    s = psd[:, None, None] * gain[:, :, None] * np.conj(gain[:, None, :])
    # the two-sided grid: S(-nu) = conj(S(nu)) for a real process
    full = np.concatenate([s, np.conj(s[-2:0:-1])], axis=0)
    c = np.fft.ifft(full, axis=0)  # c[tau] = E[y_{t+tau} y_t^T], tau mod M
    lags = np.zeros((2 * n,) + c.shape[1:], complex)
    lags[:n] = c[:n] * pg.rho[:, None, None]
    lags[n + 1:] = c[big_m - n + 1:] * pg.rho[1:][::-1, None, None]
    e = np.fft.fft(lags, axis=0)[2 * pg.k]
    e[:, np.arange(gain.shape[1]), np.arange(gain.shape[1])] += np.asarray(noise_std) ** 2
    return e


def _grid(pg: Periodogram, oversample: int = 16) -> np.ndarray:
    """Frequencies (Hz) of the grid :func:`expected_periodogram` integrates on."""
    big_m = oversample * pg.n
    return np.arange(big_m // 2 + 1) / (big_m * pg.dt)


def whittle_nll(vehicle: HalfCar, channels: Sequence[str], speed: float, dt: float,
                gd0: float, noise_std: np.ndarray, pg: Periodogram,
                envelope_base: float = 0.0) -> float:
    """The debiased Whittle negative log-likelihood (module docstring) of ``pg`` for
    ``vehicle`` on an ISO 8608 road of level ``gd0`` (m³), channel noise ``noise_std``
    (m,) SI, the tyre enveloping over ``envelope_base`` m. Constant terms dropped."""
    f = _grid(pg)
    h = np.zeros((f.size, len(channels)), complex)
    h[1:] = one_road_response(vehicle, channels, speed, f[1:])
    n = np.maximum(f, f[1]) / speed
    road = gd0 * (n / ISO8608_N0) ** -2 / speed * np.sinc(n * envelope_base) ** 2
    road[0] = 0.0
    e = expected_periodogram(h, noise_std, pg, road / (2.0 * dt))
    sign, logdet = np.linalg.slogdet(e)
    sol = np.linalg.solve(e, pg.d[:, :, None])[:, :, 0]
    quad = np.real(np.sum(np.conj(pg.d) * sol, axis=1))
    return float(np.sum(logdet + quad / pg.n))


@dataclass(frozen=True)
class WhittleFit:
    """A maximum-likelihood fit: ``parameters`` (name -> SI value), the road level ``gd0``
    (m³), the negative log-likelihood and the optimiser's evaluation count."""

    parameters: dict[str, float]
    gd0: float
    nll: float
    evaluations: int


def whittle_fit(
    nominal: HalfCar,
    unknowns: Sequence[str],
    bounds: dict[str, tuple[float, float]],
    channels: Sequence[str],
    y: np.ndarray,
    dt: float,
    speed: float,
    noise_std: np.ndarray,
    envelope_base: float = 0.0,
    band: tuple[float, float] = (0.3, 40.0),
    gd0_range: tuple[float, float] = (1e-7, 1e-3),
) -> WhittleFit:
    """Maximise the Whittle likelihood over the ``unknowns`` of ``nominal`` (within
    ``bounds``, SI) and the road level (within ``gd0_range`` m³, ISO 8608 classes A to E
    and beyond), from measurements ``y`` (N, m) of ``channels`` every ``dt`` s at ``speed``
    m/s. The band is cut at 0.8 of the Nyquist frequency (the sensor's anti-aliasing
    filter's pass band). Bounded L-BFGS in log parameters, from the nominal vehicle with
    the level first fitted alone."""
    hi = min(band[1], 0.8 / (2.0 * dt))
    pg = periodogram(y, dt, (band[0], hi))
    names = list(unknowns)
    base = np.array([getattr(nominal, p) for p in names], float)
    lo_b = np.log([bounds[p][0] / b for p, b in zip(names, base, strict=True)])
    hi_b = np.log([bounds[p][1] / b for p, b in zip(names, base, strict=True)])
    count = [0]

    def nll(theta: np.ndarray) -> float:
        count[0] += 1
        values = dict(zip(names, base * np.exp(theta[:-1]), strict=True))
        return whittle_nll(nominal.replace(**values), channels, speed, dt,
                           float(np.exp(theta[-1])), noise_std, pg, envelope_base)

    lg = np.log(gd0_range)
    # the level alone first (one dimension, bounded), then everything together
    level = scipy.optimize.minimize_scalar(
        lambda t: nll(np.append(np.zeros(len(names)), t)), bounds=tuple(lg), method="bounded")
    x0 = np.append(np.zeros(len(names)), level.x)
    res = scipy.optimize.minimize(nll, x0, method="L-BFGS-B",
                                  bounds=list(zip(np.append(lo_b, lg[0]),
                                                  np.append(hi_b, lg[1]), strict=True)))
    theta = res.x
    params = {p: float(v) for p, v in zip(names, base * np.exp(theta[:-1]), strict=True)}
    return WhittleFit(parameters=params, gd0=float(np.exp(theta[-1])), nll=float(res.fun),
                      evaluations=count[0])
