"""The public task an estimator receives, and the hidden truth it is scored against.

:func:`make_task` is the one place where a scenario becomes data: the Gymnasium
environment and the offline runner both call it, so both routes carry identical
measurements. The :class:`Task` holds only what a real instrumented vehicle would give:
noisy measurements, the nominal vehicle, search bounds, and a prior on the initial
state. The :class:`Truth` stays with the caller.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from roadbench.physics.drive import Drive
from roadbench.physics.pavement import Pavement
from roadbench.physics.road import RoadProfile
from roadbench.physics.sensors import measure, measure_sensor
from roadbench.physics.simulator import PROFILE_DX, SIMULATOR_VERSION, default_modes, simulate
from roadbench.physics.vehicle import PARAMETER_NAMES, STATE_NAMES, HalfCar
from roadbench.scenarios.cache import DriveCache
from roadbench.scenarios.scenario import Scenario

__all__ = ["Task", "Truth", "make_task", "PRIOR_STD", "simulate_scenario", "road_profile",
           "measured_road"]

#: Standard deviation of the initial-state prior at the window start, per state of
#: ``[q_dot, q]`` (m/s, rad/s, m, rad): the estimator is told the prior mean (the true
#: state plus one draw of this noise) and the covariance diag(PRIOR_STD²).
PRIOR_STD = np.array([0.01, 0.005, 0.02, 0.02, 1e-3, 5e-4, 1e-3, 1e-3])


@dataclass(frozen=True, eq=False)
class Task:
    """Everything an estimator may see (SI units).

    - ``measurements``: DataFrame over the identification window, column ``t`` (s) and
      one column per channel; ``record``: the same channels over the whole drive (for
      spectral analysis, e.g. natural frequencies), with ``window`` the ``[i0, i1)`` row
      range of the identification window in ``record``.
    - ``x``: front-wheel position (m) at each window sample; the rear wheel is one
      wheelbase behind.
    - ``nominal``: the nominal vehicle; ``unknowns``: names to estimate; ``bounds``:
      their search bounds; ``known``: exact values of all other parameters.
    - ``x0_mean``, ``x0_cov``: prior of the state ``[q_dot, q]`` at the window start.
    - ``noise_pct``: the stated noise level (% of each channel's RMS; where
      ``meta["noise_reference"]`` is given, world 3, of its ``rms`` per channel: the RMS
      the nominal vehicle's channel has on a class-A road at this speed above
      ``highpass_hz``, ``roadbench.physics.sensors.reference_rms``: an absolute level).
    - ``meta``: ``state_names``, ``window_m``; in world 2 also ``world``, ``sensor``
      (the grade's figures: ``rate_hz``, noise density, LSB, offset std),
      ``sensor_noise_std`` (per channel: the grade's white noise std of one sample, SI,
      on top of the proportional ``noise_pct``) and ``bias_std`` (per channel offset
      std, SI). ``dt`` is then the sensor's sample period and every channel arrives at
      that rate. Every world: ``pavement_compliance``, the pavement's static point
      compliance (m/N, :meth:`roadbench.physics.pavement.Pavement.static_compliance`) in
      series with each tyre. It is public knowledge in the sense a road agency's
      structural design of the road (layer moduli and thicknesses, subgrade modulus) is:
      a property of the road type, not of the vehicle or the drive.
    """

    scenario_id: str
    dt: float
    speed: float
    channels: tuple[str, ...]
    measurements: pd.DataFrame
    record: pd.DataFrame
    window: tuple[int, int]
    x: np.ndarray
    nominal: HalfCar
    unknowns: tuple[str, ...]
    bounds: dict[str, tuple[float, float]]
    known: dict[str, float]
    x0_mean: np.ndarray
    x0_cov: np.ndarray
    noise_pct: float
    meta: dict = field(default_factory=dict)

    @property
    def n_samples(self) -> int:
        """Samples in the identification window."""
        return len(self.measurements)

    def y(self, channels: tuple[str, ...] | list[str] | None = None) -> np.ndarray:
        """Window measurements as an (N, m) array of the given channels (default: all)."""
        return self.measurements[list(channels or self.channels)].to_numpy()

    def vehicle(self, values: dict[str, float] | None = None) -> HalfCar:
        """The vehicle with the known parameters and ``values`` for the unknowns
        (nominal values where not given)."""
        params = {p: getattr(self.nominal, p) for p in PARAMETER_NAMES}
        params.update(self.known)
        params.update(values or {})
        return HalfCar.from_dict(params)


@dataclass(frozen=True, eq=False)
class Truth:
    """The hidden truth of a scenario: never given to an estimator."""

    scenario: Scenario
    vehicle: HalfCar
    drive: Drive
    window: tuple[int, int]
    #: Simulation samples per task sample (world 2: the sensor's decimation).
    stride: int = 1
    #: The true noise statistics per channel (SI): ``noise_std`` (white, all sources)
    #: and ``bias_std`` (offsets); for the oracle.
    noise: dict = field(default_factory=dict)

    @property
    def profile(self) -> np.ndarray:
        """True roughness under the front and rear wheel at the task's samples (N, 2), m
        (world 3: the enveloped road the tyre follows, what estimates are scored against)."""
        i0, i1 = self.window
        return self.drive.roughness[i0:i1:self.stride]

    @property
    def road_input(self) -> np.ndarray:
        """True tyre-base input (roughness minus deflection) at the task's samples (N, 2), m."""
        i0, i1 = self.window
        return self.drive.road_input[i0:i1:self.stride]

    @property
    def states(self) -> np.ndarray:
        """True states at the task's samples (N, 8)."""
        i0, i1 = self.window
        return self.drive.states[i0:i1:self.stride]

    @property
    def parameters(self) -> dict[str, float]:
        """True values of the unknown parameters."""
        return {p: getattr(self.vehicle, p) for p in self.scenario.unknowns}


def _drive_description(scenario: Scenario, vehicle: HalfCar, pavement: Pavement) -> dict:
    from dataclasses import asdict

    from roadbench.scenarios.world import envelops, supported_options

    extra = {} if scenario.world == 1 else {
        "world": scenario.world, "simulate_options": supported_options(scenario.world),
        "road_entropy": [str(e) for e in scenario.stream_entropy()["road"]]}
    if scenario.world != 1 and envelops(scenario.world):
        from roadbench.physics.envelope import ENVELOPE_BASE

        extra["tyre"] = {"envelope": "moving average (ASTM E1926)", "base_m": ENVELOPE_BASE}
    if scenario.measured:  # the road's content: its data file's digest
        from roadbench.physics.measured import provenance

        extra["measured_sha256"] = provenance(scenario.road_class)["sha256"]
    return extra | {
        "simulator_version": SIMULATOR_VERSION,
        "vehicle": vehicle.as_dict(),
        "pavement": asdict(pavement),
        "road_class": scenario.road_class,
        "seed": scenario.seed,
        "profile_dx": PROFILE_DX,
        "speed": scenario.speed,
        "dt": scenario.dt,
        "n_modes": scenario.n_modes or default_modes(pavement),
        "tol": scenario.tol,
    }


def road_profile(scenario: Scenario, vehicle: HalfCar | None = None,
                 pavement: Pavement | None = None, enveloped: bool = True) -> RoadProfile:
    """The road ``scenario`` is driven on (the truth: never give it to an estimator), m,
    from one lead length before the pavement to its end: its ISO 8608 profile from the
    ``road`` stream, or (world 3) the measured profile it names (:func:`measured_road`).
    World 3 (:func:`roadbench.scenarios.world.envelops`): the enveloped road the tyre
    follows (:func:`roadbench.physics.envelope.envelope`; ``enveloped=False``: the raw
    road under it, half a 250 mm base longer at each end)."""
    from roadbench.scenarios.world import envelops

    vehicle = scenario.true_vehicle() if vehicle is None else vehicle
    pavement = Pavement(L=scenario.length) if pavement is None else pavement
    wb = vehicle.wheelbase
    # worlds 2 and 3: one road length for every fleet vehicle (the longest wheelbase)
    lead = wb if scenario.world == 1 else max(wb, 8.0)
    if scenario.world != 1 and envelops(scenario.world):
        from roadbench.physics.envelope import ENVELOPE_BASE, envelope

        # half a base more at each end, so the average is exact wherever a wheel goes
        m = ENVELOPE_BASE / 2
        if scenario.measured:
            raw = measured_road(scenario, -lead - m, pavement.L + m)
        else:
            raw = RoadProfile.iso8608(
                scenario.road_class, pavement.L + lead + 2 * m, PROFILE_DX,
                scenario.streams()["road"], x_start=-lead - m,
            )
        return envelope(raw) if enveloped else raw
    return RoadProfile.iso8608(
        scenario.road_class, pavement.L + lead, PROFILE_DX, scenario.streams()["road"],
        x_start=-lead,
    )


def measured_road(scenario: Scenario, start: float, stop: float) -> RoadProfile:
    """The measured road of a world-3 scenario over ``[start, stop]`` (m, pavement
    coordinates), resampled every ``PROFILE_DX`` by linear interpolation.

    A long road (``kind = "road"``): the segment beginning ``(seed mod n) * (stop -
    start)`` m into the record, ``n`` the number of whole segments it holds (seeds
    cycle through them), less its own least-squares line. A patch (a short scan): laid
    in a flat road (:func:`roadbench.physics.measured.lay_in_flat`), its centre under the
    front wheel at ``MEASURED_PATCH_CENTRE`` m. ``meta`` keeps the profile's provenance (sha256)."""
    from roadbench.physics.measured import MEASURED, lay_in_flat, measured_profile
    from roadbench.scenarios.scenario import MEASURED_PATCH_CENTRE

    name = scenario.road_class
    source = measured_profile(name)
    span = stop - start
    n = int(round(span / PROFILE_DX)) + 1
    if MEASURED[name].kind == "patch":
        at = MEASURED_PATCH_CENTRE - start - source.length / 2
        laid = lay_in_flat(source, span, at, dx=PROFILE_DX)
        z = laid.z[:n]
        where = {"laid_at_m": float(at + start)}
    else:
        segments = int((source.length + 1e-9) // span)
        if segments < 1:
            raise ValueError(f"measured road {name!r} ({source.length:g} m) is shorter than a "
                             f"drive ({span:g} m)")
        offset = (scenario.seed % segments) * span
        z = np.interp(offset + PROFILE_DX * np.arange(n), source.x - source.x[0], source.z)
        # the segment's own grade and datum are not roughness either (as for the record)
        xs = PROFILE_DX * np.arange(n)
        z = z - np.polyval(np.polyfit(xs, z, 1), xs)
        where = {"offset_m": float(offset)}
    prov = source.meta.get("provenance", {})
    meta = {"measured": name, "sha256": str(prov.get("sha256", "")), **where}
    return RoadProfile(start + PROFILE_DX * np.arange(n), z, label=f"measured {name}",
                       meta=meta)


def simulate_scenario(scenario: Scenario, cache: DriveCache | None = None) -> tuple[HalfCar, Drive]:
    """The true vehicle and the simulated drive of ``scenario`` (through ``cache``; a
    hidden scenario's drive is never cached: it must not exist where a worker can read it)."""
    if scenario.hidden:
        cache = None

    vehicle = scenario.true_vehicle()
    pavement = Pavement(L=scenario.length)

    def make() -> Drive:
        from roadbench.scenarios.world import supported_options

        options = {} if scenario.world == 1 else supported_options(scenario.world)
        profile = road_profile(scenario, vehicle, pavement)
        return simulate(
            profile, vehicle=vehicle, pavement=pavement, speed=scenario.speed,
            dt=scenario.dt, n_modes=scenario.n_modes, tol=scenario.tol, **options,
        )

    description = _drive_description(scenario, vehicle, pavement)
    drive = cache.get_or_make(description, make) if cache is not None else make()
    return vehicle, drive


def make_task(scenario: Scenario | str, cache: DriveCache | None = None) -> tuple[Task, Truth]:
    """The public :class:`Task` and the hidden :class:`Truth` of a scenario (or id)."""
    scenario = Scenario.coerce(scenario)
    vehicle, drive = simulate_scenario(scenario, cache)
    streams = scenario.streams()
    stride = 1
    sensor_meta: dict = {}
    if scenario.world == 1:
        record = measure(drive, scenario.channels, scenario.noise_pct, streams["noise"])
        noise = {"noise_std": dict(record.attrs["noise_std"]),
                 "bias_std": dict.fromkeys(scenario.channels, 0.0)}
    else:
        grade = scenario.grade
        stride = grade.decimation(1.0 / scenario.dt)
        from roadbench.scenarios.world import reference_noise

        reference = None
        if reference_noise(scenario.world):
            from roadbench.physics.envelope import ENVELOPE_BASE
            from roadbench.physics.road import ISO8608_GD0
            from roadbench.physics.sensors import NOISE_HIGHPASS_HZ, reference_rms

            # of the nominal vehicle (public): the level says nothing about the truth
            reference = reference_rms(scenario.nominal_vehicle(), scenario.channels,
                                      scenario.speed, grade.rate_hz)
        record = measure_sensor(drive, scenario.channels, grade, scenario.noise_pct,
                                streams["noise"], streams["sensor"], reference=reference)
        sensor_meta = {"world": scenario.world, "sensor": grade.as_dict(),
                       "sensor_noise_std": dict(record.attrs["sensor_noise_std"]),
                       "bias_std": dict(record.attrs["bias_std"])}
        if reference is not None:
            sensor_meta["noise_reference"] = {
                "road": "ISO 8608 class A", "gd0": ISO8608_GD0["A"],
                "highpass_hz": NOISE_HIGHPASS_HZ, "envelope_base_m": ENVELOPE_BASE,
                "rms": dict(zip(scenario.channels, map(float, reference), strict=True))}
        noise = {"noise_std": dict(record.attrs["noise_std"]),
                 "bias_std": dict(record.attrs["bias_std"])}
    mask = drive.window(*scenario.window)
    idx = np.flatnonzero(mask)
    if stride > 1:  # the sensor samples inside the window (simulation index k * stride)
        idx = idx[idx % stride == 0]
    if idx.size < 2:
        raise ValueError(f"scenario {scenario.id}: the window {scenario.window} m has no samples")
    i0, i1 = int(idx[0]), int(idx[-1]) + 1
    r0, r1 = i0 // stride, (i1 - 1) // stride + 1  # rows of the record
    nominal = scenario.nominal_vehicle()
    x0_cov = np.diag(PRIOR_STD**2)
    x0_mean = drive.states[i0] + streams["prior"].standard_normal(8) * PRIOR_STD
    measurements = record.iloc[r0:r1].reset_index(drop=True)
    measurements.attrs = {}
    record.attrs = {}
    known = {p: getattr(vehicle, p) for p in PARAMETER_NAMES if p not in scenario.unknowns}
    task = Task(
        scenario_id=scenario.task_name if scenario.hidden else scenario.id,
        dt=scenario.dt * stride,
        speed=scenario.speed,
        channels=scenario.channels,
        measurements=measurements,
        record=record,
        window=(r0, r1),
        x=drive.x_wheel[i0:i1:stride, 0].copy(),
        nominal=nominal,
        unknowns=scenario.unknowns,
        bounds=scenario.bounds(),
        known=known,
        x0_mean=x0_mean,
        x0_cov=x0_cov,
        noise_pct=scenario.noise_pct,
        meta={"state_names": STATE_NAMES, "window_m": scenario.window,
              "pavement_compliance": Pavement(L=scenario.length).static_compliance()}
        | sensor_meta,
    )
    return task, Truth(scenario=scenario, vehicle=vehicle, drive=drive, window=(i0, i1),
                       stride=stride, noise=noise)
