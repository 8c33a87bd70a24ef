"""Objective functions of the paper's method (eqs. 33, 34) and their fast batched evaluation.

For a candidate vehicle the MVE (``roadbench.estimation.mve``) runs on measurement set I
and predicts set II; the objectives score the prediction (section 3.7 of the paper):

- ``J1`` (eq. 33): squared error between the measured set II (``[disp_body, disp_pitch]``,
  pre-filtered by a Gaussian moving average of 50 samples, section 5.1) and the MVE's
  prediction of it, summed over time and channels;
- ``J2`` (eq. 34): ``J1`` plus the squared mismatch between the natural frequencies read
  from FFT peaks of the measured accelerations (the whole drive, section 5.2) and the
  candidate's damped natural frequencies;
- ``J1W``, ``J2W`` (not in the paper): the same plus a wheelbase-consistency term ``W``
  (the rear wheel runs over the front wheel's road ``(a1 + a2) / speed`` later), which
  sees the directions ``J1`` is blind to; see :class:`MVEObjective`.

What the terms can identify (measured, tests/test_objectives.py). ``J1`` sees only
ratios: a common scale of Mv, Iv, ks, cs and the tyre stiffnesses leave set II unchanged
(the MVE absorbs kt into the road input). ``J2``'s FFT peaks pin those, but on a 9 s
record they scatter by 2-6 % (wheel hop) from the damped frequencies, which moves kt by
10-40 %. ``W`` depends on Mv, Iv, kt1 and kt2 only (the suspension forces follow from the
measured body accelerations); from vehicle data alone it identifies the tyre and
pavement compliances in series, so kt comes out ~1-2 % low on this pavement.

Normalisation (a choice; the paper adds raw m², rad² and Hz²). With ``normalise=True``
(default) each set-II channel's squared error is divided by that channel's measured
energy ``sum_k s_k²``, so ``J1`` is a sum of relative squared errors, free of units and of
the road's amplitude (the paper's raw sum would weight body heave in m² against pitch in
rad², a factor ~30 apart here, and make the frequency weight depend on the road class).
The frequency term is relative, ``sum_k ((f_k - f̂_k) / f_k)²``, times ``freq_weight``.
See :data:`FREQ_WEIGHT` for the default weight and why.

Fast path: :meth:`MVEObjective.__call__` evaluates a whole population at once through
the steady-gain MVE engine (``roadbench.estimation.engine.SteadyMVE``; its module
docstring has the algorithm). It is exact for the MVE with steady gains started at
``(z0*, P_ss)``: :meth:`MVEObjective.loop` with ``start="refined"`` equals it to
round-off; against the plain loop from the task's prior (``start="prior"``) it
differs only in the start-up transient (tests measure it).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from roadbench.estimation.engine import (
    START_WINDOW,
    SteadyMVE,
    damped_frequencies_batch,
    state_space_batch,
)
from roadbench.estimation.reconstruction import Q_DEFAULT, noise_std
from roadbench.estimation.wheelbase import WheelbaseTerm
from roadbench.physics.vehicle import PARAMETER_NAMES, HalfCar
from roadbench.scenarios.scenario import SET_I, SET_II

if TYPE_CHECKING:  # annotations only: importing this module stays light
    import pandas as pd

    from roadbench.scenarios.task import Task

__all__ = [
    "FREQ_WEIGHT",
    "WHEELBASE_WEIGHT",
    "WHEELBASE_CUTOFF",
    "KINDS",
    "PREFILTER_WINDOW",
    "gaussian_prefilter",
    "modal_channels",
    "fft_natural_frequencies",
    "MVEObjective",
]  # the batched engine's names are in roadbench.estimation.engine

#: Window (samples) of the Gaussian moving-average pre-filter of set II (paper, 5.1).
PREFILTER_WINDOW = 50
#: Default weight of the relative frequency term of ``J2`` against the normalised ``J1``.
#: A 1 % error in one frequency adds ``1e-4 * FREQ_WEIGHT``; with 10 % noise the
#: normalised ``J1`` of the true vehicle is of order 1e-3 and a 1 % error in a well
#: identified parameter raises it by a similar amount, so a weight of 1 lets the
#: frequencies decide the directions ``J1`` cannot see (the tyre stiffnesses) without
#: overriding the time-domain fit elsewhere.
FREQ_WEIGHT = 1.0
#: Default weight of the wheelbase-consistency term (``J1W``, ``J2W``).
WHEELBASE_WEIGHT = 1.0
#: Low-pass (4th-order Butterworth) of the wheelbase difference before it is squared, as
#: a multiple of the nominal vehicle's highest natural frequency (None: no filter). The
#: parameters act on the road estimate below the wheel-hop band, the sensor noise is
#: white up to the Nyquist frequency (1 kHz), so this raises the term's signal to noise.
WHEELBASE_CUTOFF = 1.0

_ACC_OF_COORD = ("acc_body", "acc_pitch", "acc_front", "acc_rear")


# --------------------------------------------------------------------------- pre-filter
def gaussian_prefilter(y: np.ndarray, window: int = PREFILTER_WINDOW) -> np.ndarray:
    """Gaussian-weighted moving average along axis 0, same shape as ``y``.

    The kernel spans ``window`` samples (offsets ``-window//2 .. window//2``, centred, so
    no phase lag) with standard deviation ``window / 5`` (MATLAB ``smoothdata``'s
    ``'gaussian'`` convention). Near the ends the kernel is truncated and renormalised.
    ``window <= 1`` returns a copy.
    """
    y = np.asarray(y, dtype=float)
    if window <= 1:
        return y.copy()
    half = int(window) // 2
    offsets = np.arange(-half, half + 1)
    kernel = np.exp(-0.5 * (offsets / (window / 5.0)) ** 2)
    flat = y.reshape(y.shape[0], -1)
    ones = np.ones(flat.shape[0])
    norm = np.convolve(ones, kernel, mode="same")
    out = np.column_stack([np.convolve(c, kernel, mode="same") / norm for c in flat.T])
    return out.reshape(y.shape)


# --------------------------------------------------------------------------- frequencies
def modal_channels(vehicle: HalfCar) -> list[str]:
    """For each damped mode of ``vehicle`` (ascending frequency), the acceleration channel
    of the coordinate that carries most of the mode's kinetic energy
    (``acc_body``, ``acc_pitch``, ``acc_front`` or ``acc_rear``)."""
    lam, vec = np.linalg.eig(vehicle.state_space()[0])
    keep = lam.imag > 1e-9
    lam, vec = lam[keep], vec[:, keep]
    order = np.argsort(lam.imag)
    energy = np.abs(vec[:4, order]) ** 2 * np.diag(vehicle.mass_matrix())[:, None]
    return [_ACC_OF_COORD[int(i)] for i in np.argmax(energy, axis=0)]


def fft_natural_frequencies(
    record: pd.DataFrame, dt: float, nominal: HalfCar, pad: int = 8
) -> np.ndarray:
    """Natural frequencies (Hz, ascending) read from FFT peaks of measured accelerations.

    Mode ``k`` of the ``nominal`` vehicle is read on the acceleration channel of its
    dominant coordinate (:func:`modal_channels`), as the highest peak of the
    Hann-windowed periodogram of the whole record within a band around the nominal
    frequency (edges at the geometric means of neighbouring nominal frequencies, so the
    bands tile the axis), refined by a parabola through the log-power of the three bins
    around the peak on a ``pad``-times zero-padded grid. The resolution of the record is
    ``1 / (N dt)`` Hz. Raises ``ValueError`` if a needed channel is missing.
    """
    fn = nominal.natural_frequencies(damped=True)
    chans = modal_channels(nominal)
    missing = sorted({c for c in chans if c not in record.columns})
    if missing:
        raise ValueError(f"frequency read-out needs channel(s) {', '.join(missing)}")
    edges = np.sqrt(fn[:-1] * fn[1:])
    lo = np.concatenate([[fn[0] ** 2 / edges[0]], edges])
    hi = np.concatenate([edges, [fn[-1] ** 2 / edges[-1]]])
    n = len(record)
    nfft = int(pad) * int(2 ** np.ceil(np.log2(n)))
    freq = np.fft.rfftfreq(nfft, dt)
    window = np.hanning(n)
    spectra: dict[str, np.ndarray] = {}
    out = np.empty(fn.size)
    for k, ch in enumerate(chans):
        if ch not in spectra:
            x = record[ch].to_numpy(dtype=float)
            spectra[ch] = np.abs(np.fft.rfft((x - x.mean()) * window, nfft)) ** 2
        power = spectra[ch]
        idx = np.flatnonzero((freq >= lo[k]) & (freq <= hi[k]))
        i = int(idx[np.argmax(power[idx])])
        shift = 0.0
        if 0 < i < power.size - 1 and np.all(power[i - 1:i + 2] > 0):
            a, b, c = np.log(power[i - 1:i + 2])
            den = a - 2 * b + c
            shift = 0.5 * (a - c) / den if den < 0 else 0.0
        out[k] = freq[i] + shift * freq[1]
    return np.sort(out)

# --------------------------------------------------------------------------- objective
#: Objective kinds: the paper's ``J1`` (eq. 33) and ``J2`` (eq. 34), and the same with the
#: wheelbase-consistency term added (``J1W``, ``J2W``; not in the paper, see
#: :class:`MVEObjective`).
KINDS = ("J1", "J2", "J1W", "J2W")


class MVEObjective(WheelbaseTerm):
    """``J1``/``J2`` (or ``J1W``/``J2W``) of a task, for candidate values of ``task.unknowns``.

    ``value = J1 + freq_weight · F + wheelbase_weight · W`` with the terms of
    :meth:`terms`: ``J1`` (normalised eq. 33, module docstring), ``F`` the relative
    frequency mismatch (``J2``, ``J2W``) and ``W`` the wheelbase consistency (``J1W``,
    ``J2W``): both wheels run over the same road, the rear one ``tau = (a1 + a2) / speed``
    later, so the MVE's road input under the front wheel at ``t`` and under the rear
    wheel at ``t + tau`` (linear interpolation) must agree. ``W`` is the energy of their
    difference (mean removed, low-passed at ``wheelbase_cutoff`` times the nominal
    vehicle's highest natural frequency) over the overlap, divided by the energy of the
    nominal vehicle's front road input there. With ``wheelbase_compliance`` a pavement
    compliance (road input = roughness - c · tyre force) is profiled out in closed form;
    off by default, because c and 1/kt act in series (only their sum is identifiable per
    wheel, so a common c leaves kt1, kt2 free along one direction: measured kt -19 %,
    -23 % on A-v15-n10-u8-s0). ``W`` is not in the paper: ``J1`` cannot see the common
    scale of body mass, inertia and suspension, nor the tyre stiffnesses, and ``J2``'s
    FFT peaks scatter by several percent on a 9 s record; ``W`` sees exactly those
    directions.

    ``mve_channels`` (set I) feed the MVE, ``objective_channels`` (set II) are predicted
    and scored (section 3.4; any channels of the task, rank H = 2 needed for set I).
    ``window``: Gaussian pre-filter of set II (samples). ``q_var``: MVE process-noise
    variance; ``R`` comes from the stated noise level (``reconstruction.noise_std``).
    ``frequencies`` (Hz) overrides the FFT read-out. ``normalise``: module docstring.
    ``start_window``: samples used to refine the start (module docstring, step 3).

    Candidates are rows of ``X`` (B, len(unknowns)) in SI units, columns in
    ``self.names`` order; ``obj(X)`` returns (B,) values by the fast path, ``+inf`` where
    the steady filter does not exist. :meth:`loop` is the plain per-sample reference.
    """

    def __init__(
        self,
        task: Task,
        kind: str = "J2",
        *,
        mve_channels: Sequence[str] = SET_I,
        objective_channels: Sequence[str] = SET_II,
        window: int = PREFILTER_WINDOW,
        q_var: float = Q_DEFAULT,
        freq_weight: float = FREQ_WEIGHT,
        wheelbase_weight: float = WHEELBASE_WEIGHT,
        frequencies: Sequence[float] | None = None,
        normalise: bool = True,
        start_window: int = START_WINDOW,
        wheelbase_cutoff: float | None = WHEELBASE_CUTOFF,
        wheelbase_compliance: bool = False,
    ) -> None:
        import scipy.signal
        if kind not in KINDS:
            raise ValueError(f"objective kind must be one of {', '.join(KINDS)}; got {kind!r}")
        self.task = task
        self.kind = kind
        self.names: tuple[str, ...] = tuple(task.unknowns)
        self.lower = np.array([task.bounds[p][0] for p in self.names], dtype=float)
        self.upper = np.array([task.bounds[p][1] for p in self.names], dtype=float)
        self.mve_channels = tuple(mve_channels)
        self.objective_channels = tuple(objective_channels)
        base = task.vehicle()
        missing = [c for c in self.mve_channels + self.objective_channels
                   if c not in task.measurements.columns]
        if missing:
            raise ValueError(f"the task has no channel(s) {', '.join(missing)}")
        rank = int(np.linalg.matrix_rank(base.measurement(list(self.mve_channels))[1]))
        if rank != 2:
            raise ValueError(
                f"MVE needs rank H = p = 2 on the MVE channels; got rank {rank} for "
                f"{', '.join(self.mve_channels)}"
            )
        self._base = np.array([getattr(base, p) for p in PARAMETER_NAMES])
        self._cols = [PARAMETER_NAMES.index(p) for p in self.names]
        self.measured = gaussian_prefilter(task.y(self.objective_channels), window)
        energy = np.sum(self.measured**2, axis=0)
        self.weights = 1.0 / energy if normalise else np.ones_like(energy)
        self.R = np.diag(noise_std(task, self.mve_channels) ** 2)
        self.Q = np.eye(8) * float(q_var)
        self.x0 = np.asarray(task.x0_mean, dtype=float)
        self.P0 = np.asarray(task.x0_cov, dtype=float)
        self.engine = SteadyMVE(
            task.y(self.mve_channels), task.dt, self.mve_channels, self.objective_channels,
            self.Q, self.R, self.x0, self.P0, self.measured, self.weights, start_window,
        )
        self.freq_weight = float(freq_weight) if kind in ("J2", "J2W") else 0.0
        self.wheelbase_weight = float(wheelbase_weight) if kind in ("J1W", "J2W") else 0.0
        self.frequencies: np.ndarray | None = None
        if self.freq_weight:
            self.frequencies = (
                np.sort(np.asarray(frequencies, dtype=float))
                if frequencies is not None
                else fft_natural_frequencies(task.record, task.dt, task.nominal)
            )
        self._road_norm = 1.0
        self._wb_compliance = bool(wheelbase_compliance)
        self._wb_sos = None
        self._wb_fused: dict[float, tuple[int, float, np.ndarray, np.ndarray]] = {}
        if self.wheelbase_weight and wheelbase_cutoff:
            fc = float(wheelbase_cutoff) * float(task.nominal.natural_frequencies(damped=True)[-1])
            if fc < 0.5 / task.dt:
                self._wb_sos = scipy.signal.butter(4, fc, fs=1.0 / task.dt, output="sos")
                self._wb_zi = scipy.signal.sosfilt_zi(self._wb_sos)
        if self.wheelbase_weight:
            x_nom = np.array([getattr(task.nominal, p) for p in self.names])
            _, outs, _ = self.engine.run(self.parameters(x_nom), road=True, keep=False)
            tau = task.nominal.wheelbase / (task.speed * task.dt)
            n_ov = outs.shape[1] - int(np.floor(tau)) - 1
            front = outs[0, :n_ov, len(self.objective_channels)]
            self._road_norm = float(np.sum((front - front.mean()) ** 2))  # unfiltered

    # ------------------------------------------------------------------ parameters
    def parameters(self, X: np.ndarray) -> np.ndarray:
        """Full parameter stacks (B, 12) in ``PARAMETER_NAMES`` order for candidates ``X``."""
        X = np.atleast_2d(np.asarray(X, dtype=float))
        if X.shape[1] != len(self.names):
            raise ValueError(f"candidates need {len(self.names)} columns, got {X.shape[1]}")
        params = np.repeat(self._base[None, :], X.shape[0], axis=0)
        params[:, self._cols] = X
        return params

    def vehicle(self, x: np.ndarray) -> HalfCar:
        """The :class:`HalfCar` of one candidate ``x`` (len(unknowns),)."""
        return self.task.vehicle(dict(zip(self.names, map(float, x), strict=True)))

    # ------------------------------------------------------------------ values
    def __call__(self, X: np.ndarray) -> np.ndarray:
        """Objective values (B,) of candidates ``X`` (B, len(unknowns)), fast path."""
        t = self.terms(X)
        return t["j1"] + self.freq_weight * t["freq"] + self.wheelbase_weight * t["wheelbase"]

    def terms(self, X: np.ndarray) -> dict[str, np.ndarray]:
        """The terms (B,) each: ``j1`` (normalised eq. 33), ``freq`` (relative frequency
        mismatch, 0 unless weighted), ``wheelbase`` (0 unless weighted)."""
        params = self.parameters(X)
        road = bool(self.wheelbase_weight)
        spec = self._fused_wheelbase(params) if road else None
        if spec is not None:  # W inside the compiled pass, the road inputs never stored
            j1, energy, outs = self.engine.run_wheelbase(params, spec)
            wb = energy / self._road_norm  # NaN where the filter is unstable, as unfused
            miss = np.flatnonzero(np.isnan(energy) & np.isfinite(j1))  # the exact loop's
            if miss.size and outs is not None:  # (no loop candidate: W stays NaN)
                wb[miss] = self._wheelbase_term(params[miss], outs[miss], None)
            return {"j1": j1, "freq": self._freq_term(params), "wheelbase": wb}
        j1, outs, _ = self.engine.run(params, road=road, keep=False, force=self._wb_compliance,
                                      road_only=True)
        if road:  # outs: road input (and tyre forces) only
            force = outs[:, :, 2:4] if self._wb_compliance else None
            wb = self._wheelbase_term(params, outs[:, :, 0:2], force)
        else:
            wb = np.zeros_like(j1)
        return {"j1": j1, "freq": self._freq_term(params), "wheelbase": wb}

    def predict(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Fast path outputs: predicted set II (B, N, q), road input under both wheels
        (B, N, 2) in m, and the refined start ``z0*`` (B, 8)."""
        _, outs, z0 = self.engine.run(self.parameters(X), road=True, keep=True)
        q = len(self.objective_channels)
        return outs[:, :, :q], outs[:, :, q:q + 2], z0

    def frequency_term(self, X: np.ndarray) -> np.ndarray:
        """``sum_k ((f_k - f̂_k) / f_k)²`` (B,) of candidates ``X``; 0 without frequencies."""
        return self._freq_term(self.parameters(X))

    def _freq_term(self, params: np.ndarray) -> np.ndarray:
        if self.frequencies is None:
            return np.zeros(params.shape[0])
        a, _ = state_space_batch(params)
        fhat = damped_frequencies_batch(a, self.frequencies.size)
        return np.sum(((self.frequencies - fhat) / self.frequencies) ** 2, axis=1)

    def score(self, pred: np.ndarray) -> float:
        """``J1`` of one set-II prediction (N, q) against the pre-filtered measurement."""
        return self.engine.score(pred)

    @property
    def n_fallback(self) -> int:
        """Candidates evaluated by the exact loop because their filter was near-defective."""
        return self.engine.n_fallback

    # ------------------------------------------------------------------ reference loop
    def loop(self, x: np.ndarray, start: str = "prior") -> float:
        """The objective of one candidate by the plain per-sample loop ``mve.mve_filter``.

        ``start="prior"``: the exact time-varying MVE from the task's prior
        (``x0_mean``, ``x0_cov``), the paper's method. ``start="refined"``: the same loop
        from ``(z0*, P_ss)`` with ``P_ss`` from ``mve.steady_state_gains`` and ``z0*``
        by explicit sums over time: what the fast path computes, by other means.
        """
        x = np.asarray(x, dtype=float).reshape(-1)
        set2, road, force = self.engine.loop_all(self.parameters(x)[0], start)
        params = self.parameters(x)
        value = self.score(set2)
        if self.freq_weight:
            value += self.freq_weight * float(self._freq_term(params)[0])
        if self.wheelbase_weight:
            wb = self.vehicle(x).wheelbase
            value += self.wheelbase_weight * self.wheelbase_mismatch(road, force, wb)
        return value

    def loop_outputs(self, x: np.ndarray, start: str = "prior") -> tuple[np.ndarray, np.ndarray]:
        """Set-II prediction (N, q) and road input (N, 2) of one candidate by the
        per-sample loop (see :meth:`loop`)."""
        set2, road, _ = self.engine.loop_all(self.parameters(x)[0], start)
        return set2, road
