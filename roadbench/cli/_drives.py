"""The commands about drives and roads: ``simulate``, ``assess``, ``list``, ``cache``,
``profiles``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from roadbench.cli._common import (
    UsageError,
    _physical_checks,
    _writable,
)


def _cmd_simulate(args: argparse.Namespace) -> int:
    from roadbench.physics.road import ISO8608_GD0

    if not args.scenario and args.road_class is not None and (
            str(args.road_class).upper() not in ISO8608_GD0):  # before the heavy imports
        raise UsageError(f"unknown ISO 8608 class {args.road_class!r}; expected one of A–H")
    _writable(args.out, "--out")
    _writable(args.plot, "--plot")
    _writable(args.export_csv, "--export-csv")
    from roadbench.physics.pavement import Pavement
    from roadbench.physics.simulator import simulate
    from roadbench.physics.vehicle import HalfCar

    if args.scenario and args.contact != "bilateral":
        raise UsageError("--contact applies to generated drives: scenario ids are the "
                         "paper's world, with bilateral tyre contact")
    if args.scenario:
        from roadbench.scenarios.cache import DriveCache
        from roadbench.scenarios.scenario import Scenario
        from roadbench.scenarios.task import simulate_scenario

        config = {"vehicle": args.vehicle} if args.vehicle else {}
        scenario = Scenario.parse(args.scenario, **config)
        _physical_checks("simulate", scenario.nominal_vehicle(), scenario.speed, scenario.dt,
                         scenario.length, scenario.n_modes)
        _, drive = simulate_scenario(scenario, DriveCache(enabled=not args.no_cache))
        print(f"scenario {scenario.id}: the worn vehicle of seed {scenario.seed}, "
              f"{len(scenario.unknowns)} parameter(s) worn")
    else:
        vehicle = HalfCar.from_toml(args.vehicle) if args.vehicle else HalfCar.nominal()
        _physical_checks("simulate", vehicle, args.speed, args.dt, args.length, args.modes,
                         coupled=not args.rigid)
        profile = None
        if args.profile:
            from roadbench.physics.road import RoadProfile

            profile = RoadProfile.from_csv(args.profile)
        drive = simulate(
            profile,
            vehicle=vehicle,
            pavement=Pavement(L=args.length),
            speed=args.speed,
            dt=args.dt,
            n_modes=args.modes,
            coupled=not args.rigid,
            tol=args.tol,
            road_class=args.road_class,
            seed=args.seed,
            contact=args.contact,
        )
    status = "converged" if drive.converged else "NOT converged"
    print(
        f"simulated {drive.n_samples} samples ({drive.t[-1]:.3f} s) at {drive.speed:g} m/s; "
        f"coupling {status} in {drive.passes} passes"
        + (f" (last change {drive.coupling_change[-1]:.2e})" if drive.coupling_change else "")
    )
    if drive.airborne is not None:
        front, rear = drive.airborne.mean(axis=0) * 100
        print(f"unilateral contact: wheels off the road in {drive.liftoff_fraction:.2%} of "
              f"wheel-samples (front {front:.2f} %, rear {rear:.2f} %)")
    elif drive.tension_fraction > 0:
        print(f"bilateral contact: the tyres pull on the road in {drive.tension_fraction:.2%} "
              f"of wheel-samples (min {drive.force.min() / 1e3:.1f} kN); see --contact")
    if args.out:
        out = Path(args.out)
        if out.suffix in (".csv", ".parquet"):
            df = drive.to_dataframe()
            if out.suffix == ".csv":
                df.to_csv(out, index=False, float_format="%.12e")
            else:
                df.to_parquet(out, index=False)
        else:
            out = drive.save(out)
        print(f"wrote {out}")
    if args.export_csv:
        from roadbench.physics.sensors import measure
        from roadbench.physics.vehicle import CHANNELS

        noise = args.noise_pct if args.noise_pct is not None else (
            scenario.noise_pct if args.scenario else 0.0)
        df = measure(drive, list(CHANNELS), noise_pct=noise, seed=args.seed)
        df.to_csv(args.export_csv, index=False, float_format="%.10e")
        print(f"wrote {args.export_csv} (measurements, {noise:g} % noise: the format of "
              "roadbench assess)")
    if args.plot:
        from roadbench.physics.plotting import plot_drive

        print(f"wrote {plot_drive(drive, args.plot)}")
    return 0


#: Seconds between the "still estimating" lines of ``roadbench assess``.
HEARTBEAT_S = 10.0


class _Heartbeat:
    """While a long step runs in the main thread, a line on stderr every ``HEARTBEAT_S``
    seconds saying what it is doing and for how long."""

    def __init__(self, text: str):
        import threading

        self.text, self.stop = text, threading.Event()
        self.thread = threading.Thread(target=self._beat, daemon=True)

    def _beat(self) -> None:
        import time

        t0 = time.monotonic()
        while not self.stop.wait(HEARTBEAT_S):
            print(f"roadbench assess: {self.text}: {time.monotonic() - t0:.0f} s so far",
                  file=sys.stderr, flush=True)

    def __enter__(self) -> _Heartbeat:
        self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop.set()
        self.thread.join()


def _cmd_assess(args: argparse.Namespace) -> int:
    import time

    from roadbench.assess import assess, plot_assessment, read_measurements, task_from_measurements
    from roadbench.bench.running.plugins import UnknownEstimatorError, estimators, get_estimator
    from roadbench.condition.iri import IRI_FAIR_MAX, IRI_GOOD_MAX, iri_condition
    from roadbench.physics.vehicle import HalfCar

    name = args.estimator or ("mve-cuckoo" if "mve-cuckoo" in estimators() else "mve-nominal")
    try:
        get_estimator(name)
    except UnknownEstimatorError as exc:
        raise UsageError(str(exc)) from None
    df = read_measurements(args.data)
    vehicle = HalfCar.from_toml(args.vehicle) if args.vehicle else HalfCar.nominal()
    from roadbench.physics.simulator import MAX_SPEED

    if args.speed > MAX_SPEED:
        raise UsageError(f"speed {args.speed:g} m/s ({3.6 * args.speed:g} km/h) is beyond any "
                         f"road vehicle (at most {MAX_SPEED:g} m/s)")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} is a file; give a directory")
    out.mkdir(parents=True, exist_ok=True)  # before minutes of estimation, not after
    task = task_from_measurements(df, vehicle, args.speed, n_unknowns=args.unknowns,
                                  noise_pct=args.noise_pct)
    print(f"{args.data}: {len(df)} samples at {1 / task.dt:g} Hz, {task.x[-1]:.1f} m at "
          f"{args.speed:g} m/s; estimating {len(task.unknowns)} parameter(s) with {name} "
          f"(minutes for an optimiser; a line every {HEARTBEAT_S:g} s on stderr) ...",
          flush=True)
    t0 = time.monotonic()
    if sys.stderr.isatty():  # a bar on a terminal (the estimator's progress reports)
        result = assess(task, name, segment=args.segment, progress=True)
    else:  # a line every HEARTBEAT_S in a log
        with _Heartbeat(f"estimating with {name}"):
            result = assess(task, name, segment=args.segment)
    print(f"estimated in {time.monotonic() - t0:.1f} s", flush=True)
    result.profile.to_csv(out / "profile.csv", index=False, float_format="%.10e")
    seg = result.segments.copy()
    seg.to_csv(out / "iri_segments.csv", index=False, float_format="%.6g")
    fhwa = (f"FHWA IRI bands (23 CFR 490.313): good < {IRI_GOOD_MAX:.2f}, fair "
            f"{IRI_GOOD_MAX:.2f}-{IRI_FAIR_MAX:.2f}, poor > {IRI_FAIR_MAX:.2f} m/km")
    iso = ("ISO 8608 roughness class, from the profile's displacement spectrum G_d(n0) at "
           "n0 = 0.1 cycles/m: A (smoothest) to H")
    summary = {"iri_m_per_km": result.iri, "iri_condition": iri_condition(result.iri),
               "iri_condition_scale": fhwa, "iso8608_class": result.road_class,
               "iso8608_scale": iso, "gd0_m3": result.gd0, "estimator": name,
               "liftoff_checked": result.airborne is not None,
               "airborne_pct": (100.0 * float(result.airborne.mean())
                                if result.airborne is not None else float("nan")),
               "unreliable_segments": int((seg["confidence"] == "unreliable").sum()),
               "params_on_bounds": ";".join(f"{k}:{v}" for k, v in
                                            sorted(result.bounded.items())),
               **{f"param_{k}": v for k, v in result.parameters.items()}}
    import pandas as pd

    pd.DataFrame([summary]).to_csv(out / "summary.csv", index=False)
    plot_assessment(result, out / "report.png")
    print(f"{'start (m)':>10} {'end (m)':>8} {'IRI (m/km)':>11} {'airborne':>9}  "
          f"{'confidence':<11} condition (FHWA IRI band)")
    for _, r in seg.iterrows():
        print(f"{r['start_m']:>10.1f} {r['end_m']:>8.1f} {r['iri_m_per_km']:>11.3f} "
              f"{r['airborne_pct']:>8.2f}%  {r['confidence']:<11} {r['condition']}")
    print(f"whole: IRI {result.iri:.3f} m/km, {iri_condition(result.iri)} by the FHWA IRI "
          f"bands; ISO 8608 class {result.road_class} (G_d(n0) = {result.gd0:.3g} m³)")
    print(f"scales: condition = {fhwa}; class = {iso}. They are different scales: an ISO "
          "class B road can be 'poor' by the FHWA IRI bands, which are set for highways.")
    for w in result.info.get("warnings", []):
        print(f"warning: {w}")
    print(f"wrote {out}/profile.csv, iri_segments.csv, summary.csv, report.png")
    return 0


def _cmd_list(args: argparse.Namespace) -> int:
    from roadbench.bench.running.plugins import estimators, load_errors, plugin_suites
    from roadbench.scenarios.suites import describe_suites, suite_ids

    print("estimators:")
    for name, info in sorted(estimators().items()):
        print(f"  {name:<20} v{info.version:<6} {info.origin}")
        if info.description:
            print(f"  {'':<20} {info.description}")
    print("suites:")
    for name, desc in describe_suites().items():
        print(f"  {name:<20} {len(suite_ids(name)):>4} scenarios  {desc}")
    for name, (ids, desc, origin) in plugin_suites().items():
        print(f"  {name:<20} {len(ids()):>4} scenarios  {desc} ({origin})")
    from roadbench.physics.fleet import FLEET
    from roadbench.physics.fleet_w3 import fleet_w3
    from roadbench.physics.grades import SENSOR_GRADES

    print("vehicles (world 2 ids name one):")
    for name, v in FLEET.items():
        print(f"  {name:<20} {v.kind}; {v.source}")
    print("vehicles (world 3 ids name one):")
    for name, v in fleet_w3().items():
        print(f"  {name:<20} {v.kind}; {v.source}")
    print("sensor grades (world 2 and 3 ids name one, optionally with a rate: mems250):")
    for name, g in SENSOR_GRADES.items():
        print(f"  {name:<20} {g.rate_hz:>6g} Hz  {g.description}")
    errors = load_errors()
    if errors:
        print("plugins that failed to load (skipped):")
        for origin, err in errors:
            print(f"  {origin}: {err}")
    return 0


def _cmd_cache(args: argparse.Namespace) -> int:
    from roadbench.scenarios.cache import DriveCache

    cache = DriveCache()
    n, size = cache.usage()
    mean = f", {size / n / 1e6:.1f} MB a drive" if n else ""
    print(f"drive cache: {cache.directory} ($ROADBENCH_CACHE): {n} drive(s), "
          f"{size / 1e6:.1f} MB{mean}")
    if args.clear:
        print(f"removed {cache.clear()} drive(s)")
    return 0


def _cmd_profiles(args: argparse.Namespace) -> int:
    import warnings

    from roadbench.condition.iri import iri
    from roadbench.condition.roadclass import iso8608_class
    from roadbench.physics.measured import (
        MEASURED,
        measured_names,
        measured_profile,
        provenance,
        read_profile,
    )

    for f in args.files:
        if not Path(f).is_file():
            raise UsageError(f"profile file not found: {f}")
    if args.out:
        out = Path(args.out)
        if out.exists() and not out.is_dir():
            raise UsageError(f"--out {out} is a file; give a directory")
    if args.files:
        rows = [(Path(f).name, read_profile(f, lateral=args.lateral), "", "") for f in args.files]
    else:
        rows = []
        for name in measured_names():
            prov = provenance(name)
            rows.append((name, measured_profile(name), MEASURED[name].kind,
                         f"{prov['licence']}, {prov['repository']} {prov['path']} "
                         f"@ {prov['commit'][:10]}"))
    table = []
    for name, prof, kind, source in rows:  # every fit before any output
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            fit = iso8608_class(prof.z - prof.z.mean(), prof.dx)
        table.append((name, prof, kind, source, fit, iri(prof.z, prof.dx), bool(caught)))
    print(f"{'profile':<22} {'kind':<6} {'length':>8} {'dx':>7} {'IRI':>7} {'class':>5} "
          f"{'G_d(n0)':>9} {'w':>5}  source")
    print(f"{'':<22} {'':<6} {'(m)':>8} {'(m)':>7} {'(m/km)':>7} {'':>5} {'(m³)':>9} "
          f"{'':>5}  (ISO 8608 fit: G_d(n0) at w = 2, free waviness w)")
    for name, prof, kind, source, fit, value, short in table:
        print(f"{name:<22} {kind:<6} {prof.length:>8.2f} {prof.dx:>7.3g} {value:>7.2f} "
              f"{fit.road_class + ('*' if short else ''):>5} {fit.gd0:>9.3g} "
              f"{fit.waviness:>5.2f}  {source}")
        if args.out:
            out.mkdir(parents=True, exist_ok=True)
            prof.to_csv(out / f"{Path(name).stem}.csv")
    if any(r[-1] for r in table):
        print("* profile too short for a well-resolved fit (ISO 8608 class extrapolated "
              "below 0.15 cycles/m)")
    if args.out:
        print(f"wrote {len(rows)} profile(s) as x, z CSV to {out}")
    return 0
