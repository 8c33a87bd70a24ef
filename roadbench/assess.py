"""``roadbench assess``: pavement condition from a real (or exported) drive.

Input: a CSV with a time column ``t`` (s) and any of the channels of DESIGN.md in SI units
(``acc_body`` m/s², ``acc_pitch`` rad/s², ``acc_front``/``acc_rear`` m/s², ``disp_*`` m or
rad). The checks below turn every common mistake into one clear message:
missing columns, NaN, a non-monotonic, duplicated or irregular time column, and units
that look wrong (accelerations in g or with gravity left in, displacements in mm).

The estimator (default ``mve-cuckoo``) identifies the vehicle's unknown parameters and
the road under both wheels; the two are combined into one distance-domain profile on
which IRI (per segment and whole) and the ISO 8608 class are computed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import scipy.signal

from roadbench.bench.running.estimator import validate_estimate
from roadbench.physics.vehicle import CHANNELS, HalfCar
from roadbench.scenarios.scenario import UNKNOWN_ORDER, unknown_set
from roadbench.scenarios.task import PRIOR_STD, Task

__all__ = ["read_measurements", "task_from_measurements", "assess", "Assessment",
           "plot_assessment", "ASSESS_PRIOR_STD", "tyre_load_fraction", "liftoff",
           "on_bounds", "LIFTOFF_LOAD_FRACTION", "BOUND_TOLERANCE"]

#: Prior std of the initial state when nothing is known about it: ten times the
#: benchmark's (m/s, rad/s, m, rad).
ASSESS_PRIOR_STD = 10.0 * PRIOR_STD
#: Band (Hz) where the measured acceleration is compared with the displacement's second
#: derivative: above the body modes' low-frequency drift, below the wheel hop.
RATIO_BAND_HZ = (1.0, 5.0)
#: Welch segment (s) of the unit check: 0.25 Hz bins, 17 of them in the band.
RATIO_SEGMENT_S = 4.0
#: Coherence a bin needs to count in the unit check: at 0.5 noise moves the gain by about
#: a factor sqrt(2) either way (a few-segment coherence is biased high, so a little more:
#: 0.59-1.05 on the real-road drives of docs/assess.md), far from g (0.10) or mm (0.001).
RATIO_MIN_COHERENCE = 0.5
#: Gain acc / (d²disp/dt²) that means accelerations in g (1/9.80665 = 0.102).
G_RATIO_BAND = (0.06, 0.16)
#: Gain that means displacements in mm (1/1000).
MM_RATIO_BAND = (4e-4, 2.5e-3)
#: A wheel is taken as off the road where its tyre load, from the measured accelerations,
#: is below this fraction of its static load (in flight it is 0 within the noise: ±3 %
#: at 5 % noise on the real-road drives of docs/assess.md; a 10 % error in the masses
#: moves it by 0.1).
LIFTOFF_LOAD_FRACTION = 0.1
#: Shortest lift-off (s) reported; shorter dips of the load are taken as noise.
LIFTOFF_MIN_S = 0.005
#: A parameter within this fraction of a bound is "on its bound" (the search was stopped
#: by the bound, so the estimate is not an identification).
BOUND_TOLERANCE = 1e-3
#: Lead-in (m): segments that begin within it of the record's start are at most ``low``.
#: The estimate starts from an unknown state and the IRI's reference quarter car from the
#: profile's first slope; both transients decay over distance. Measured on roadbench's
#: own exports of the surveyed road (docs/assess.md, 10 and 25 m/s): IRI errors of
#: +700-1000 % in 0-10 m, +100-170 % in 10-20 m, +17-30 % in 20-30 m, and a median of
#: 4 % beyond.
LEAD_IN_M = 30.0


def read_measurements(path: str | Path) -> pd.DataFrame:
    """The validated measurements of a CSV: ``t`` plus the known channels present.

    Raises ``ValueError`` with a one-line reason for anything that would make the
    assessment meaningless.
    """
    path = Path(path)
    try:
        df = pd.read_csv(path)
    except FileNotFoundError:
        raise ValueError(f"measurement file not found: {path}") from None
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not a readable CSV ({' '.join(str(exc).split())})") from None
    if "t" not in df.columns:
        raise ValueError(f"{path}: missing column 't' (time in s)")
    channels = [c for c in df.columns if c in CHANNELS]
    unknown = [c for c in df.columns if c != "t" and c not in CHANNELS]
    if unknown:
        raise ValueError(
            f"{path}: unknown column(s) {', '.join(unknown)}; channels are "
            f"{', '.join(CHANNELS)}"
        )
    needed = {"acc_front", "acc_rear"}
    if not needed <= set(channels):
        raise ValueError(
            f"{path}: missing channel(s) {', '.join(sorted(needed - set(channels)))}: the axle "
            "accelerations carry the road input (rank H = 2)"
        )
    for c in ["t", *channels]:
        col = pd.to_numeric(df[c], errors="coerce")
        bad = int(col.isna().sum())
        if bad:
            first = int(np.flatnonzero(col.isna().to_numpy())[0]) + 2
            raise ValueError(f"{path}: column {c} has {bad} NaN or non-numeric value(s) "
                             f"(first at line {first})")
        if not np.all(np.isfinite(col.to_numpy())):
            raise ValueError(f"{path}: column {c} has infinite values")
        df[c] = col.astype(float)
    if len(df) < 200:
        raise ValueError(f"{path}: only {len(df)} samples; need at least 200")
    t = df["t"].to_numpy()
    dt = np.diff(t)
    if np.any(dt == 0):
        i = int(np.flatnonzero(dt == 0)[0]) + 3
        raise ValueError(f"{path}: duplicate time at line {i}")
    if np.any(dt < 0):
        i = int(np.flatnonzero(dt < 0)[0]) + 3
        raise ValueError(f"{path}: time decreases at line {i}; sort the file by t")
    step = np.median(dt)
    if np.max(np.abs(dt - step)) > 1e-3 * step:
        raise ValueError(
            f"{path}: irregular time column (steps from {dt.min():.6g} to {dt.max():.6g} s); "
            "resample to a uniform rate first"
        )
    if step > 0.02:
        raise ValueError(f"{path}: time step {step:g} s (< 50 Hz): is t in ms? "
                         "the wheel-hop modes (10-15 Hz) need at least 50 Hz")
    ratios = {}
    for acc, disp in (("acc_front", "disp_front"), ("acc_rear", "disp_rear"),
                      ("acc_body", "disp_body")):
        if acc in channels and disp in channels:
            ratios[(acc, disp)] = _acc_disp_ratio(df[acc].to_numpy(), df[disp].to_numpy(),
                                                  step)
    for (acc, disp), ratio in ratios.items():
        if np.isfinite(ratio) and G_RATIO_BAND[0] < ratio < G_RATIO_BAND[1]:
            raise ValueError(
                f"{path}: {acc} is about {ratio:.3f} × the second derivative of {disp}: "
                "it looks like g; convert to m/s² (× 9.80665)"
            )
        if np.isfinite(ratio) and MM_RATIO_BAND[0] < ratio < MM_RATIO_BAND[1]:
            raise ValueError(
                f"{path}: {acc} is about {ratio:.2g} × the second derivative of {disp}: "
                f"{disp} looks like mm (mm given?); convert to m"
            )
    for c in channels:
        kind, idx = CHANNELS[c]
        x = df[c].to_numpy()
        mean, rms = float(np.mean(x)), float(np.sqrt(np.mean((x - x.mean()) ** 2)))
        if kind == "acc" and idx in (0, 2, 3):
            if abs(mean - 9.81) < 0.5 or abs(mean + 9.81) < 0.5:
                raise ValueError(f"{path}: {c} has a mean of {mean:.3g} m/s²: remove gravity")
            if abs(abs(mean) - 1.0) < 0.05 and rms < 0.5:
                raise ValueError(f"{path}: {c} looks like it is in g (mean {mean:.3g}); "
                                 "convert to m/s² (× 9.80665) and remove gravity")
        checked = any(d == c and np.isfinite(r) for (_, d), r in ratios.items())
        if kind == "disp" and not checked:
            # no acceleration to compare with: the size of the detrended record
            resid = scipy.signal.detrend(x, type="linear")
            if float(np.sqrt(np.mean(resid**2))) > 0.5:
                raise ValueError(f"{path}: {c} varies by {rms:.3g} (RMS): displacements "
                                 "are in m (mm given?)")
    return df[["t", *channels]].reset_index(drop=True)


def _acc_disp_ratio(acc: np.ndarray, disp: np.ndarray, dt: float) -> float:
    """The gain from ``disp`` to ``acc`` over 1–5 Hz: 1 for consistent SI data.

    ``acc`` is compared with the second central difference of ``disp`` (an acceleration:
    a grade or a vertical curve becomes a constant or a line), corrected for the
    difference's gain ``(2 - 2 cos(2πf dt)) / dt²`` against ``(2πf)²``. Both are cut into
    Welch segments of 4 s (at most a quarter of the record: a coherence needs several),
    each linearly detrended and Hann-windowed (a record that does not
    return to its start would otherwise leak into the band), and the gain
    ``sqrt(P_aa / P_dd)`` is taken as the median over the band's bins whose coherence is
    at least ``RATIO_MIN_COHERENCE``: bins where noise dominates either channel (noise
    biases any ratio) are left out. NaN if fewer than 3 bins qualify: the check is then
    not made.
    """
    a = np.asarray(acc, float)[1:-1]
    d2 = (disp[2:] - 2.0 * disp[1:-1] + disp[:-2]) / dt**2
    nper = min(a.size // 4, int(round(RATIO_SEGMENT_S / dt)))  # >= 7 segments (overlap)
    nfft = max(nper, int(round(RATIO_SEGMENT_S / dt)))  # short records: padded to 0.25 Hz
    kw = {"fs": 1.0 / dt, "window": "hann", "nperseg": nper, "nfft": nfft,
          "detrend": "linear"}
    f, paa = scipy.signal.welch(a, **kw)
    _, pdd = scipy.signal.welch(d2, **kw)
    _, pad = scipy.signal.csd(a, d2, **kw)
    band = (f >= RATIO_BAND_HZ[0]) & (f <= RATIO_BAND_HZ[1]) & (paa > 0) & (pdd > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        coh = np.abs(pad) ** 2 / (paa * pdd)
    sel = band & (coh >= RATIO_MIN_COHERENCE)
    if np.count_nonzero(sel) < 3:
        return float("nan")
    w = 2 * np.pi * f[sel]
    gain = np.sqrt(paa[sel] / pdd[sel]) * w**2 * dt**2 / (2.0 - 2.0 * np.cos(w * dt))
    return float(np.median(gain))


def task_from_measurements(
    df: pd.DataFrame, vehicle: HalfCar, speed: float, n_unknowns: int = 8,
    noise_pct: float = 5.0,
) -> Task:
    """A :class:`Task` for measured data: the whole record is the identification window,
    the initial state is unknown (zero mean, ``ASSESS_PRIOR_STD``), the first
    ``n_unknowns`` parameters (``UNKNOWN_ORDER``) are searched in [0.6, 1.4] × nominal."""
    if not np.isfinite(speed) or speed <= 0:
        raise ValueError(f"speed must be positive, got {speed} m/s")
    if not 0 <= n_unknowns <= len(UNKNOWN_ORDER):
        raise ValueError(f"unknowns must be 0..{len(UNKNOWN_ORDER)}")
    unknowns = unknown_set(n_unknowns)
    t = df["t"].to_numpy()
    dt = float(np.median(np.diff(t)))
    channels = tuple(c for c in df.columns if c != "t")
    return Task(
        scenario_id="measured",
        dt=dt,
        speed=float(speed),
        channels=channels,
        measurements=df.reset_index(drop=True),
        record=df.reset_index(drop=True),
        window=(0, len(df)),
        x=speed * (t - t[0]),
        nominal=vehicle,
        unknowns=unknowns,
        bounds={p: (0.6 * getattr(vehicle, p), 1.4 * getattr(vehicle, p)) for p in unknowns},
        known={p: getattr(vehicle, p) for p in vehicle.as_dict() if p not in unknowns},
        x0_mean=np.zeros(8),
        x0_cov=np.diag(ASSESS_PRIOR_STD**2),
        noise_pct=float(noise_pct),
        meta={"source": "measured"},
    )


def tyre_load_fraction(df: pd.DataFrame, vehicle: HalfCar) -> np.ndarray | None:
    """Tyre load of each wheel over its static load, (N, 2) [front, rear], from the
    measured accelerations alone; ``None`` without all four acceleration channels.

    The body's equations give the dynamic suspension forces on the axles,
    ``F_1 = (a2 Mv a_body + Iv a_pitch) / (a1 + a2)``, ``F_2 = (a1 Mv a_body - Iv a_pitch)
    / (a1 + a2)``; each axle's gives its dynamic tyre force ``m_i a_i + F_i``. Added to
    the static load ``W_i`` (:meth:`HalfCar.static_axle_loads`) this is the load on the
    road: 1 at rest, 0 when the axle is in free fall with the wheel off the road
    (whatever the road, stiffness or damping: only masses and geometry enter).
    """
    need = ("acc_body", "acc_pitch", "acc_front", "acc_rear")
    if not all(c in df.columns for c in need):
        return None
    ab, ap, a1, a2 = (df[c].to_numpy(float) for c in need)
    v = vehicle
    lb = v.a1 + v.a2
    f1 = (v.a2 * v.Mv * ab + v.Iv * ap) / lb
    f2 = (v.a1 * v.Mv * ab - v.Iv * ap) / lb
    w = v.static_axle_loads()
    return np.column_stack([w[0] + v.m1 * a1 + f1, w[1] + v.m2 * a2 + f2]) / w


def liftoff(df: pd.DataFrame, vehicle: HalfCar) -> np.ndarray | None:
    """Wheel-samples off the road, (N, 2) bool [front, rear]: the tyre load
    (:func:`tyre_load_fraction`) below ``LIFTOFF_LOAD_FRACTION`` of the static load for
    at least ``LIFTOFF_MIN_S`` (gaps shorter than that inside a flight are closed).
    ``None`` if the accelerations needed are not all measured."""
    import scipy.ndimage

    load = tyre_load_fraction(df, vehicle)
    if load is None:
        return None
    dt = float(np.median(np.diff(df["t"].to_numpy())))
    n = max(1, int(round(LIFTOFF_MIN_S / dt)))
    out = np.zeros(load.shape, bool)
    for i in range(2):
        low = load[:, i] < LIFTOFF_LOAD_FRACTION
        low = scipy.ndimage.binary_closing(low, np.ones(n, bool), border_value=0)
        out[:, i] = scipy.ndimage.binary_opening(low, np.ones(n, bool))
    return out


def on_bounds(parameters: dict[str, float], bounds: dict[str, tuple[float, float]],
              tol: float = BOUND_TOLERANCE) -> dict[str, str]:
    """Parameters within ``tol`` (relative) of a search bound: name -> "lower"/"upper"."""
    out = {}
    for name, (lo, hi) in bounds.items():
        if name not in parameters:
            continue
        value = parameters[name]
        if abs(value - lo) <= tol * abs(lo):
            out[name] = "lower"
        elif abs(value - hi) <= tol * abs(hi):
            out[name] = "upper"
    return out


@dataclass
class Assessment:
    """Result of :func:`assess`: the combined profile (``x`` m, ``z`` m), IRI per segment
    (m/km, with condition band, lift-off share and confidence), the whole IRI, the ISO
    8608 class fit, the estimated parameters, and the estimate under each wheel.

    ``segments`` columns: ``start_m``, ``end_m``, ``iri_m_per_km``, ``condition``,
    ``airborne_pct`` (% of the segment's profile samples with either wheel off the road;
    NaN if lift-off could not be checked), ``confidence``: ``unreliable`` where a wheel
    left the road (every estimator assumes contact: the profile there is not the road's),
    ``low`` where a parameter ended on its bound or lift-off could not be checked,
    ``high`` otherwise."""

    profile: pd.DataFrame
    segments: pd.DataFrame
    iri: float
    road_class: str
    gd0: float
    parameters: dict[str, float]
    wheel_profile: np.ndarray
    estimator: str
    info: dict = field(default_factory=dict)
    #: wheel-samples off the road (N, 2) detected from the measurements, or None
    airborne: np.ndarray | None = None
    #: parameters that ended within ``BOUND_TOLERANCE`` of a bound: name -> side
    bounded: dict[str, str] = field(default_factory=dict)


def assess(task: Task, estimator: str = "mve-cuckoo", segment: float = 10.0,
           options: dict | None = None, progress: bool = False) -> Assessment:
    """Estimate the road of ``task`` with ``estimator`` and compute its condition.

    ``progress``: show a progress bar (stderr) while the estimator runs, fed by its
    ``report_progress`` (estimators that report nothing show an idle bar)."""
    import warnings

    from roadbench.bench.running.plugins import get_estimator
    from roadbench.bench.running.scoring import combined_profile
    from roadbench.condition.iri import iri, iri_condition, iri_segments
    from roadbench.condition.roadclass import iso8608_class

    cls = get_estimator(estimator).cls
    instance = cls(**(options or {}))
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=100, desc=f"estimating ({estimator})", unit="%",
                   bar_format="{desc}: {percentage:3.0f}%|{bar}| [{elapsed}<{remaining}]")

        def _update(done: float, total: float) -> None:
            bar.n = min(100.0, 100.0 * done / total) if total > 0 else 0.0
            bar.refresh()

        instance.progress = _update
        try:
            raw = instance.estimate(task)
        finally:
            bar.close()
    else:
        raw = instance.estimate(task)
    est = validate_estimate(raw, task)
    z, dx = combined_profile(est.profile, task)
    z = z - z.mean()
    x = task.x[0] + dx * np.arange(z.size)
    seg = iri_segments(z, dx, segment=segment, x_start=float(x[0]))
    seg["condition"] = [iri_condition(v) if np.isfinite(v) else "" for v in seg["iri_m_per_km"]]
    air = liftoff(task.measurements, task.nominal)
    bounded = on_bounds(dict(est.parameters), task.bounds)
    seg["airborne_pct"] = _segment_airborne(air, task, x, seg, z.size)
    lead_in = seg["start_m"].to_numpy() < float(x[0]) + LEAD_IN_M
    seg["confidence"] = [
        "unreliable" if p > 0 else ("low" if bounded or not np.isfinite(p) or early else "high")
        for p, early in zip(seg["airborne_pct"], lead_in, strict=True)]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fit = iso8608_class(z, dx)
    return Assessment(
        profile=pd.DataFrame({"x": x, "z": z}),
        segments=seg,
        iri=float(iri(z, dx)),
        road_class=fit.road_class,
        gd0=float(fit.gd0),
        parameters=dict(est.parameters),
        wheel_profile=est.profile,
        estimator=estimator,
        info={"warnings": [str(w.message) for w in caught] + _notes(air, bounded, seg)
              + [f"the first {LEAD_IN_M:g} m are a lead-in (the estimator's and the IRI's "
                 "start-up): their segments' confidence is at most low"]},
        airborne=air,
        bounded=bounded,
    )


def _segment_airborne(air: np.ndarray | None, task: Task, x: np.ndarray,
                      seg: pd.DataFrame, n: int) -> np.ndarray:
    """% of each segment's combined-profile samples with either wheel off the road."""
    if air is None:
        return np.full(len(seg), np.nan)
    dx = task.speed * task.dt
    lag = int(round(task.vehicle().wheelbase / dx))
    either = air[:n, 0].copy()
    if 0 < lag < air.shape[0]:
        either |= air[lag:lag + n, 1]
    idx = np.searchsorted(seg["start_m"].to_numpy(), x, side="right") - 1
    idx = np.clip(idx, 0, len(seg) - 1)
    counts = np.bincount(idx, minlength=len(seg))
    hits = np.bincount(idx, weights=either.astype(float), minlength=len(seg))
    return 100.0 * hits / np.maximum(counts, 1)


def _notes(air: np.ndarray | None, bounded: dict[str, str], seg: pd.DataFrame) -> list[str]:
    notes = []
    if air is None:
        notes.append("lift-off not checked: it needs acc_body, acc_pitch, acc_front and "
                     "acc_rear")
    elif air.any():
        bad = seg.loc[seg["airborne_pct"] > 0]
        front, rear = 100 * air.mean(axis=0)
        notes.append(f"wheels left the road (front {front:.2f} %, rear {rear:.2f} % of the "
                     f"samples); IRI unreliable in {len(bad)} of {len(seg)} segment(s): "
                     + ", ".join(f"{a:.0f}-{b:.0f} m" for a, b in
                                 zip(bad["start_m"], bad["end_m"], strict=True)))
    if bounded:
        notes.append("parameter(s) on a search bound (not identified): "
                     + ", ".join(f"{k} ({v})" for k, v in sorted(bounded.items())))
    return notes


def plot_assessment(result: Assessment, path: str | Path) -> Path:
    """A report figure: the profile (mm); IRI bars per segment coloured by condition and
    hatched by confidence (``//`` unreliable, ``..`` low); the share of each segment
    with a wheel off the road (%)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    colours = {"good": "#2e7d32", "fair": "#f9a825", "poor": "#c62828", "": "0.6"}
    hatches = {"unreliable": "///", "low": "..", "high": ""}
    fig, (a0, a1, a2) = plt.subplots(3, 1, figsize=(10, 7.5), sharex=True,
                                     constrained_layout=True,
                                     gridspec_kw={"height_ratios": [3, 3, 1.4]})
    a0.plot(result.profile["x"], result.profile["z"] * 1e3, lw=0.7, color="k")
    a0.set_ylabel("estimated profile (mm)")
    a0.set_title(f"IRI {result.iri:.2f} m/km, ISO 8608 class {result.road_class} "
                 f"(G_d(n0) = {result.gd0:.3g} m³), estimator {result.estimator}")
    seg = result.segments
    width = (seg["end_m"] - seg["start_m"]) * 0.95
    conf = seg.get("confidence", pd.Series(["high"] * len(seg)))
    for (_, r), w, c in zip(seg.iterrows(), width, conf, strict=True):
        a1.bar(r["start_m"], r["iri_m_per_km"], width=w, align="edge",
               color=colours.get(r["condition"], "0.6"), hatch=hatches.get(c, ""),
               edgecolor="k" if c != "high" else colours.get(r["condition"], "0.6"),
               linewidth=0.6)
    handles = [Patch(color=colour, label=band) for band, colour in colours.items() if band]
    handles += [Patch(facecolor="white", edgecolor="k", hatch=h, label=f"confidence {c}")
                for c, h in hatches.items() if c != "high"]
    a1.legend(handles=handles, title="condition (FHWA) / confidence", fontsize=8)
    a1.set_ylabel("IRI (m/km)")
    if np.nanmax(seg["iri_m_per_km"]) > 20 * max(np.nanmedian(seg["iri_m_per_km"]), 1e-9):
        a1.set_yscale("log")
    air = seg.get("airborne_pct", pd.Series([np.nan] * len(seg)))
    if np.all(np.isnan(air)):
        a2.text(0.5, 0.5, "lift-off not checked (needs all four accelerations)",
                ha="center", va="center", transform=a2.transAxes)
    else:
        a2.bar(seg["start_m"], air, width=width, align="edge", color="#6a1b9a")
    a2.set_ylabel("wheel off\nthe road (%)")
    bounded = result.bounded
    a2.set_xlabel("distance (m)" + ("" if not bounded else "   parameters on a bound: "
                                    + ", ".join(sorted(bounded))))
    for ax in (a0, a1, a2):
        ax.grid(alpha=0.3)
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
