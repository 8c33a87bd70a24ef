"""Sensors: measured channels of a drive, with seeded noise and optional decimation."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd
import scipy.signal

from roadbench.physics.drive import Drive
from roadbench.physics.vehicle import CHANNELS, HalfCar

__all__ = ["clean_channels", "measure", "add_noise", "dynamic_rms", "reference_rms",
           "NOISE_HIGHPASS_HZ"]

#: The band world 3's noise reference (:func:`reference_rms`) starts at, Hz: a zero-phase
#: high-pass under half the lowest body mode of world 3's fleet (1.16 Hz, the paper's
#: vehicle), so that road waves the vehicle follows quasi-statically (at 10 m/s, those
#: over 20 m) count for nothing (docs/world.md, "World 3").
NOISE_HIGHPASS_HZ = 0.5


def clean_channels(drive: Drive, channels: Sequence[str]) -> np.ndarray:
    """Noise-free channel histories (N, len(channels)) in SI units (DESIGN.md names)."""
    cols = []
    for name in channels:
        if name not in CHANNELS:
            raise ValueError(f"unknown channel {name!r}; known: {', '.join(CHANNELS)}")
        kind, idx = CHANNELS[name]
        cols.append(drive.accelerations[:, idx] if kind == "acc" else drive.states[:, 4 + idx])
    return np.column_stack(cols) if cols else np.empty((drive.n_samples, 0))


def dynamic_rms(values: np.ndarray, dt: float, cutoff: float | None = None) -> np.ndarray:
    """RMS of each column of ``values`` (N, m) sampled every ``dt`` s after a linear
    detrend and a zero-phase 2nd-order Butterworth high-pass at ``cutoff`` Hz (default
    :data:`NOISE_HIGHPASS_HZ`; applied forward and backward: 4th-order magnitude, no
    phase), in the columns' units."""
    cutoff = NOISE_HIGHPASS_HZ if cutoff is None else float(cutoff)
    values = np.asarray(values, float)
    if values.ndim == 1:
        values = values[:, None]
    flat = scipy.signal.detrend(values, axis=0, type="linear")
    sos = scipy.signal.butter(2, cutoff, btype="highpass", fs=1.0 / dt, output="sos")
    return np.sqrt(np.mean(scipy.signal.sosfiltfilt(sos, flat, axis=0) ** 2, axis=0))


def reference_rms(
    vehicle: HalfCar,
    channels: Sequence[str],
    speed: float,
    rate_hz: float,
    gd0: float | None = None,
    cutoff: float | None = None,
    envelope_base: float = 0.25,
    n_freq: int = 4000,
) -> np.ndarray:
    """The RMS each channel of ``vehicle`` would have on an ISO 8608 road of level
    ``gd0`` (m³; default class A's, 16e-6) at ``speed`` m/s, in the band the world-3
    noise rule looks at: from the zero-phase high-pass at ``cutoff`` Hz (default
    :data:`NOISE_HIGHPASS_HZ`; its forward-backward power gain ``1/(1+(fc/f)^4)^2``) up
    to the sensor's Nyquist frequency ``rate_hz / 2``, the road seen through the tyre's
    ``envelope_base`` moving average (gain ``sinc²(n B)``). SI units of each channel.

    Exact for the linear half car on a rigid road (no pavement, no lift-off): the road's
    temporal PSD is ``G_d(f/v)/v``, the rear wheel sees it one wheelbase later, so a
    channel's PSD is ``|H_1(f) + H_2(f) e^{-i 2 pi f b/v}|² G_d(f/v)/v``, integrated on a
    log-spaced grid of ``n_freq`` points (trapezoid).
    """
    from roadbench.physics.road import ISO8608_GD0, ISO8608_N0

    gd0 = ISO8608_GD0["A"] if gd0 is None else float(gd0)
    fc = NOISE_HIGHPASS_HZ if cutoff is None else float(cutoff)
    f = np.geomspace(fc / 20.0, rate_hz / 2.0, n_freq)
    a, g = vehicle.state_space()
    c, h = vehicle.measurement(list(channels))
    w = 2j * np.pi * f
    # H(f) = C (iw I - A)^-1 G + H, for both wheel inputs: (F, m, 2)
    resolvent = np.linalg.solve(w[:, None, None] * np.eye(8)[None] - a[None], g[None])
    hf = np.einsum("mk,fkj->fmj", c, resolvent) + h[None]
    delay = np.exp(-w * vehicle.wheelbase / speed)
    gain = hf[:, :, 0] + hf[:, :, 1] * delay[:, None]
    n = f / speed
    road = gd0 * (n / ISO8608_N0) ** -2 / speed * np.sinc(n * envelope_base) ** 2
    highpass = 1.0 / (1.0 + (fc / f) ** 4) ** 2
    psd = np.abs(gain) ** 2 * (road * highpass)[:, None]
    return np.sqrt(np.trapezoid(psd, f, axis=0))


def add_noise(
    clean: np.ndarray, noise_pct: float, rng: np.random.Generator,
    reference_rms: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Add white Gaussian noise of std ``noise_pct/100 × RMS`` of each clean channel (or
    of ``reference_rms``, per channel, if given: world 3's :func:`reference_rms`).

    Returns ``(noisy, std)`` with ``std`` the per-channel noise standard deviation (SI).
    The draws are independent per channel and come from ``rng`` only.
    """
    if not np.isfinite(noise_pct) or noise_pct < 0:
        raise ValueError(f"noise must be a percentage >= 0, got {noise_pct}")
    clean = np.asarray(clean, float)
    rms = np.sqrt(np.mean(clean**2, axis=0)) if reference_rms is None else reference_rms
    std = noise_pct / 100.0 * np.asarray(rms, float)
    noise = rng.standard_normal(clean.shape) * std
    return clean + noise, std


def measure(
    drive: Drive,
    channels: Sequence[str],
    noise_pct: float = 0.0,
    seed: int | np.random.SeedSequence | np.random.Generator = 0,
    decimate: int = 1,
) -> pd.DataFrame:
    """Measured channels of ``drive`` as a DataFrame with a ``t`` column (s) and one
    column per channel (SI units), noise ``noise_pct`` % (see :func:`add_noise`).

    ``decimate > 1`` low-pass filters (zero-phase FIR, ``scipy.signal.decimate``) and
    keeps every ``decimate``-th sample before the noise is added. The noise std and the
    decimation are stored in ``DataFrame.attrs``.
    """
    if int(decimate) != decimate or decimate < 1:
        raise ValueError(f"decimate must be a whole number >= 1, got {decimate}")
    decimate = int(decimate)
    clean = clean_channels(drive, channels)
    t = drive.t
    if decimate > 1:
        clean = scipy.signal.decimate(clean, decimate, ftype="fir", axis=0, zero_phase=True)
        t = t[::decimate][: clean.shape[0]]
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    noisy, std = add_noise(clean, noise_pct, rng)
    df = pd.DataFrame(noisy, columns=list(channels))
    df.insert(0, "t", t)
    df.attrs.update(
        noise_pct=float(noise_pct),
        noise_std=dict(zip(channels, map(float, std), strict=True)),
        decimate=decimate,
    )
    return df


# --------------------------------------------------------------------------- world v2
from roadbench.physics.grades import (  # noqa: E402  (light module, re-exported)
    SENSOR_GRADES,
    SIMULATION_RATE_HZ,
    SensorGrade,
    sensor_grade,
)

__all__ += ["SensorGrade", "SENSOR_GRADES", "sensor_grade", "measure_sensor",
            "SIMULATION_RATE_HZ", "decimation_taps"]


def decimation_taps(q: int) -> np.ndarray:
    """The anti-aliasing FIR (20 q + 1 taps, centred, unit gain at 0 Hz) that
    ``scipy.signal.decimate(..., q, ftype="fir", zero_phase=True)`` applies before it keeps
    every ``q``-th sample (scipy's own choice: ``firwin(20 q + 1, 1 / q,
    window="hamming")``): sample ``k`` of the decimated record is
    ``sum_t taps[t] x[k q + t - 10 q]`` away from the record's ends."""
    return scipy.signal.firwin(20 * int(q) + 1, 1.0 / int(q), window="hamming")


def measure_sensor(
    drive: Drive,
    channels: Sequence[str],
    grade: SensorGrade,
    noise_pct: float,
    noise_rng: np.random.Generator,
    bias_rng: np.random.Generator,
    reference: np.ndarray | None = None,
) -> pd.DataFrame:
    """Channels of ``drive`` as delivered by sensor ``grade`` (worlds 2 and 3), SI units.

    The clean channels are low-pass filtered and decimated to the grade's rate
    (zero-phase FIR anti-aliasing, ``scipy.signal.decimate``), then get, in order: the
    proportional white noise of ``noise_pct`` % (as the paper's, of the decimated RMS;
    world 3: of ``reference``, per channel, :func:`reference_rms`),
    the sensor's white noise (:meth:`SensorGrade.white_std`), a constant offset per
    channel (:meth:`SensorGrade.bias_std`, from ``bias_rng``), and rounding to the
    quantisation step. Returns a DataFrame with ``t`` (s) and the channels; ``attrs``
    hold the true per-channel white-noise std (``noise_std``, proportional part
    included: for the truth side only), the grade's own (``sensor_noise_std``, what a
    datasheet states), the offsets' std (``bias_std``), the rate and the grade.
    """
    q = grade.decimation(1.0 / drive.dt)
    missing = [c for c in channels if c not in grade.channels]
    if missing:
        raise ValueError(f"sensor grade {grade.name!r} has no channel(s) {', '.join(missing)}")
    clean = clean_channels(drive, channels)
    t = drive.t
    if q > 1:
        clean = scipy.signal.decimate(clean, q, ftype="fir", axis=0, zero_phase=True)
        t = t[::q][: clean.shape[0]]
    noisy, pct_std = add_noise(clean, noise_pct, noise_rng, reference)
    white = np.array([grade.white_std(c) for c in channels])
    # rounding adds its own lsb²/12 on the quantised (non-derived) acceleration channels
    lsb = np.array([grade.acc_lsb if CHANNELS[c] in (("acc", 0), ("acc", 2), ("acc", 3))
                    else 0.0 for c in channels])
    drawn = np.sqrt(np.maximum(white**2 - lsb**2 / 12.0, 0.0))
    noisy = noisy + noise_rng.standard_normal(noisy.shape) * drawn
    bias_sd = np.array([grade.bias_std(c) for c in channels])
    bias = bias_rng.standard_normal(len(channels)) * bias_sd
    noisy = noisy + bias
    quantised = lsb > 0
    if quantised.any():
        noisy[:, quantised] = np.round(noisy[:, quantised] / lsb[quantised]) * lsb[quantised]
    df = pd.DataFrame(noisy, columns=list(channels))
    df.insert(0, "t", t)
    df.attrs.update(
        noise_pct=float(noise_pct), sensor=grade.name, rate_hz=grade.rate_hz, decimate=q,
        noise_std=dict(zip(channels, map(float, np.sqrt(pct_std**2 + white**2)), strict=True)),
        sensor_noise_std=dict(zip(channels, map(float, white), strict=True)),
        bias_std=dict(zip(channels, map(float, bias_sd), strict=True)),
    )
    return df
