"""The ``roadbench`` command line.

Exit codes: 0 ok, 1 a check failed, 130 interrupted, 2 bad usage or bad input (one-line message on
stderr, no traceback).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

__all__ = ["main"]


class UsageError(Exception):
    """Bad usage or bad input: reported in one line, exit code 2."""


def _positive(kind: type = float):
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not value > 0:
            raise argparse.ArgumentTypeError(f"must be positive, got {text}")
        return value

    return parse


def _writable(path: str | None, what: str) -> None:
    """UsageError naming ``path`` unless a file can be created there (checked before any
    work, so nothing computed is lost to a typo in an output path)."""
    if not path:
        return
    target = Path(path)
    parent = target.parent if str(target.parent) else Path(".")
    if target.is_dir():
        raise UsageError(f"{what} {path} is a directory; give a file name")
    if not parent.is_dir():
        raise UsageError(f"cannot write {what} {path}: directory {parent} does not exist")
    import os

    if not os.access(parent, os.W_OK | os.X_OK):
        raise UsageError(f"cannot write {what} {path}: directory {parent} is not writable")


_WARNED: set[str] = set()


def _warn(command: str, warnings: list[str]) -> None:
    """Print each warning once per process, on stderr."""
    for w in warnings:
        if w not in _WARNED:
            _WARNED.add(w)
            print(f"roadbench {command}: warning: {w}", file=sys.stderr)


def _physical_checks(command: str, vehicle, speed: float, dt: float, length: float,
                     n_modes: int | None, coupled: bool = True) -> None:
    """Errors of :func:`roadbench.physics.simulator.drive_checks` as a UsageError (exit 2),
    its warnings on stderr."""
    from roadbench.physics.pavement import Pavement
    from roadbench.physics.simulator import default_modes, drive_checks

    modes = n_modes if n_modes is not None else default_modes(Pavement(L=length))
    errors, warnings = drive_checks(vehicle, speed, dt, length, modes, coupled)
    if errors:
        raise UsageError("; ".join(errors))
    _warn(command, warnings)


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


def _scenarios_from(args: argparse.Namespace, hidden: bool = False) -> list:
    """The scenarios of ``--suite``/``--scenario``; ``hidden``: a hidden run, whose
    process never imports a plugin, so only roadbench's own suites are known."""
    from roadbench.scenarios.scenario import Scenario
    from roadbench.scenarios.suites import SUITES, suite_ids

    if hidden:
        def plugin_suites() -> dict:
            return {}
    else:
        from roadbench.bench.running.plugins import plugin_suites
    config = {"vehicle": args.vehicle} if getattr(args, "vehicle", None) else {}
    ids: list[str] = []
    for name in args.suite or []:
        if name in SUITES:
            ids += suite_ids(name)
        elif name in plugin_suites():
            ids += list(plugin_suites()[name][0]())
        else:
            known = ", ".join(list(SUITES) + list(plugin_suites()))
            raise UsageError(f"unknown suite {name!r}; known: {known}")
    ids += args.scenario or []
    if not ids:
        raise UsageError("nothing to run: give --suite NAME and/or --scenario ID")
    scenarios = [Scenario.parse(i, **config) for i in dict.fromkeys(ids)]
    # bad input before any work: the vehicle file (all 12 parameters, each positive) and
    # the physical sense of every scenario
    vehicle = scenarios[0].nominal_vehicle()
    for s in scenarios:
        _physical_checks(args.command, vehicle, s.speed, s.dt, s.length, s.n_modes)
    return scenarios


def _cmd_run_online(args: argparse.Namespace, scenarios: list, secret) -> int:
    """``roadbench run --online``: the causal track (``roadbench.bench.running.online``)."""
    if secret is not None:
        raise UsageError("hidden (secret-keyed) online runs are not supported yet")
    if args.executor != "process":
        raise UsageError("--online runs with local worker processes only (no --executor dask)")
    from roadbench.bench.running.online import is_online, run_online
    from roadbench.bench.running.plugins import get_estimator
    from roadbench.scenarios.cache import DriveCache

    for name in args.estimator:
        if not is_online(get_estimator(name).cls):
            raise UsageError(f"estimator {name!r} has no online mode (reset/step)")
    out = Path(args.out)
    summary = run_online(
        args.estimator, scenarios, out, chunk=args.chunk, jobs=args.jobs,
        timeout=args.timeout,
        memory_limit=int(args.memory_limit * 2**30) if args.memory_limit else None,
        cache=DriveCache(enabled=not args.no_cache), progress=not args.quiet,
    )
    print(f"{out}: {summary.written} online row(s) written, {summary.skipped} already done, "
          f"{summary.failed} failed, in {summary.elapsed_s:.1f} s")
    if not args.quiet:
        from roadbench.bench.running.online import render_online_track

        print(render_online_track(summary.results, "md"))
    return 0


def _load_secret(args: argparse.Namespace):
    """The ``--secret-key`` (or ``$ROADBENCH_SECRET_KEY``) key, or None."""
    key_file = args.secret_key or os.environ.get("ROADBENCH_SECRET_KEY")
    if not key_file:
        return None
    from roadbench.scenarios.secret import SecretKey

    return SecretKey.load(key_file)  # a bad key file: one line, exit 2


def _cmd_run(args: argparse.Namespace) -> int:
    from roadbench.bench.running.plugins import UnknownEstimatorError, get_estimator

    secret = _load_secret(args)
    scenarios = _scenarios_from(args, hidden=secret is not None)
    if not args.estimator:
        raise UsageError("give at least one --estimator NAME (see roadbench list)")
    if secret is None:  # a hidden run never imports a plugin here: the sandbox lists them
        for name in args.estimator:
            try:
                get_estimator(name)
            except UnknownEstimatorError as exc:
                raise UsageError(str(exc)) from None
    if args.executor == "process" and args.scheduler:
        raise UsageError("--scheduler goes with --executor dask")
    if secret is not None:
        from roadbench.bench.running.sandbox import require_bwrap

        require_bwrap()  # before any work: one line, exit 2, how to install it
        print(f"hidden run: key fingerprint {secret.fingerprint}", file=sys.stderr)
    if args.online:
        return _cmd_run_online(args, scenarios, secret)
    # heavy: only once the arguments are valid
    from roadbench.bench.running.runner import RunInterrupted, run
    from roadbench.scenarios.cache import DriveCache

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} is a file; give a run directory")
    out.mkdir(parents=True, exist_ok=True)  # an unusable --out fails now, not after a row
    try:
        summary = run(
            args.estimator, scenarios, out, jobs=args.jobs, executor=args.executor,
            scheduler=args.scheduler, timeout=args.timeout,
            memory_limit=int(args.memory_limit * 2**30) if args.memory_limit else None,
            cache=DriveCache(enabled=not args.no_cache), reference=not args.no_reference,
            save_estimates=args.save_estimates, anchors=True,
            oracle=False if args.no_oracle else None,
            progress=not args.quiet, secret=secret,
        )
    except UnknownEstimatorError as exc:  # a hidden run: named by the sandboxed discovery
        raise UsageError(exc.args[0]) from None
    except RunInterrupted as exc:
        s = exc.summary
        print(f"roadbench run: interrupted: {s.written} finished row(s) kept in {out} "
              f"({s.skipped} were already done); rerun the same command to continue",
              file=sys.stderr)
        return 130
    if args.quiet:
        return 0
    print(
        f"{out}: {summary.written} row(s) written, {summary.skipped} already done, "
        f"{summary.failed} failed, in {summary.elapsed_s:.1f} s"
    )
    print(_run_summary(out, secret))
    return 0


def _cmd_keygen(args: argparse.Namespace) -> int:
    from roadbench.scenarios.secret import keygen

    key = keygen(args.file)
    print(f"wrote {args.file} (mode 0600), fingerprint {key.fingerprint}")
    return 0


def _run_summary(out: Path, secret=None) -> str:
    """The terminal board of a run directory (its failures included; a hidden run's
    aggregates only), headed "no estimate succeeded" when nothing did."""
    from roadbench.bench.reporting.leaderboard import load_results, render_text

    df = load_results(out, secret)
    text = render_text(df)
    if not (df["status"] == "ok").any():
        from roadbench.bench.running.capabilities import NOT_APPLICABLE

        if (df["status"] == NOT_APPLICABLE).all():
            return "nothing to run: no estimator can use these scenarios\n\n" + text
        return "no estimate succeeded\n\n" + text
    return text


def _cmd_leaderboard(args: argparse.Namespace) -> int:
    import pandas as pd

    from roadbench.bench.reporting.leaderboard import load_results, publish, render, render_text

    df = load_results(args.dir, _load_secret(args))
    run_dir = args.dir if Path(args.dir).is_dir() else None  # saved estimates, if any
    for extra in args.public or []:  # a hidden run's public counterpart, shown beside it
        public = load_results(extra)
        if "key_fingerprint" in public and public["key_fingerprint"].fillna("").astype(
                str).ne("").any():
            raise UsageError(f"--public {extra} holds rows of a hidden run")
        df = pd.concat([df, public], ignore_index=True)
    if args.publish:
        for p in publish(df, args.publish, run_dir=run_dir):
            print(f"wrote {p}")
        return 0
    fmt = args.format or ("md" if args.out else "text")
    text = render_text(df, wide=args.wide) if fmt == "text" else render(df, fmt,
                                                                       run_dir=run_dir)
    if args.out:
        Path(args.out).write_text(text)
        print(f"wrote {args.out}")
    else:
        print(text)
    return 0


def _cmd_check(args: argparse.Namespace) -> int:
    from roadbench.bench.reporting.leaderboard import check, load_results

    run_df, base_df = load_results(args.dir), load_results(args.baseline)

    def worlds(df) -> set[int]:
        if "world" not in df.columns:
            return {1} if len(df) else set()
        return {int(w) for w in df["world"].fillna(1)}

    if worlds(run_df) and worlds(base_df) and worlds(run_df) != worlds(base_df):
        raise UsageError(
            f"{args.dir} holds world {'/'.join(map(str, sorted(worlds(run_df))))} results, "
            f"the baseline {args.baseline} world "
            f"{'/'.join(map(str, sorted(worlds(base_df))))}: compare like with like")
    report = check(run_df, base_df,
                   tolerance=args.tolerance, param_tolerance_pp=args.param_tolerance)
    print(report.text())
    if report.compared == 0:
        print("no (estimator, scenario) pair in common with the baseline", file=sys.stderr)
        return 1
    if report.new and not args.allow_new:
        print(f"{len(report.new)} estimator(s) with no baseline row: "
              f"{', '.join(report.new)} (add their rows to the baseline, or --allow-new)",
              file=sys.stderr)
        return 1
    return 0 if report.ok else 1


def _cmd_paper(args: argparse.Namespace) -> int:
    from roadbench.paper import reproduce

    page = reproduce(args.out, jobs=args.jobs, fast=args.fast, budget=args.budget,
                     progress=not args.quiet)
    print(f"wrote {page}")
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


def _cmd_new_plugin(args: argparse.Namespace) -> int:
    from roadbench.scaffold import new_plugin

    written = new_plugin(args.name, args.dir, author=args.author, email=args.email,
                         license=args.license)
    root = Path(args.dir) if args.dir else Path(args.name)
    for path in written:
        print(f"wrote {path}")
    print(f"next: pip install -e {root} && python -m pytest {root} && roadbench list")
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


def _cmd_submit(args: argparse.Namespace) -> int:
    from roadbench.submit import submit

    if args.out:
        out = Path(args.out)
        if not out.is_dir():
            _writable(args.out, "--out")
    path, sha, manifest = submit(args.dir, out=args.out, suite=args.suite, jobs=args.jobs,
                                 progress=not args.quiet)
    for name, s in manifest["local_run"]["estimators"].items():
        print(f"{name}: {s['ok']}/{s['scenarios']} ok on the {args.suite} suite, median nRMSE "
              f"{s['nrmse_median']}")
    print(f"wrote {path}")
    print(f"sha256 {sha}")
    return 0


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from roadbench.evaluate import Limits, evaluate

    key = args.secret_key or os.environ.get("ROADBENCH_SECRET_KEY")
    if not key:
        raise UsageError("give --secret-key FILE (or set ROADBENCH_SECRET_KEY)")
    result = evaluate(args.bundle, key, args.board, store=args.store, first=args.first,
                      work=args.work, suite=args.suite,
                      wheelhouse=args.wheelhouse, lock=args.lock,
                      roadbench_wheel=args.roadbench_wheel, jobs=args.jobs,
                      season=args.season,
                      limits=Limits(wall_s=args.timeout, memory_gib=args.memory_limit))
    print(f"bundle {result.bundle_sha256}: {result.status}: {result.detail}")
    for name, counts in result.counts.items():
        print(f"  {name}: " + ", ".join(f"{n} {s}" for s, n in sorted(counts.items())))
    if result.work is not None:
        print(f"report: {result.work / 'report.json'}")
    if result.status == "invalid-bundle":
        return 2
    return 0 if result.ok else 1


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``roadbench`` command."""
    from roadbench._version import __version__

    parser = argparse.ArgumentParser(
        prog="roadbench",
        description="Benchmark for drive-by road-profile and vehicle-parameter estimation.",
    )
    parser.add_argument("--version", action="version", version=f"roadbench {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    sim = sub.add_parser(
        "simulate",
        help="simulate one drive of the half car over the pavement",
        description="Simulate the coupled half car / pavement drive (default: class A, "
        "140 m, 15 m/s, dt = 0.0005 s) and write it and/or a plot.",
    )
    sim.add_argument("--scenario", metavar="ID",
                     help="simulate the (worn-vehicle) drive of a scenario id, e.g. "
                     "A-v15-n10-u8-s0; overrides class, speed and seed")
    sim.add_argument("--no-cache", action="store_true",
                     help="with --scenario: do not read or write the drive cache")
    sim.add_argument("--road-class", "--class", dest="road_class", default="A",
                     help="ISO 8608 class A-H of the generated profile (default A)")
    sim.add_argument("--speed", type=_positive(), default=15.0, help="m/s (default 15)")
    sim.add_argument("--seed", type=int, default=0, help="seed of the road profile (default 0)")
    sim.add_argument("--dt", type=_positive(), default=5e-4, help="time step, s (default 0.0005)")
    sim.add_argument("--length", type=_positive(), default=140.0,
                     help="pavement length, m (default 140)")
    sim.add_argument("--modes", type=_positive(int), default=None,
                     help="Galerkin modes (default: converged rule, 300 for 140 m)")
    sim.add_argument("--tol", type=_positive(), default=0.01,
                     help="coupling tolerance, relative change of deflection (default 0.01)")
    sim.add_argument("--rigid", action="store_true", help="rigid road: no pavement coupling")
    sim.add_argument("--contact", choices=("bilateral", "unilateral"), default="bilateral",
                     help="tyre contact: bilateral (the paper's, may pull on the road) or "
                     "unilateral (the wheel lifts off and lands); default bilateral")
    sim.add_argument("--vehicle", metavar="F.toml", help="vehicle parameters (default nominal)")
    sim.add_argument("--profile", metavar="F.csv", help="road profile CSV with columns x, z (m)")
    sim.add_argument("--out", metavar="F", help="write the drive: .npz (lossless), .csv, .parquet")
    sim.add_argument("--plot", metavar="F.png", help="write a plot of the drive")
    sim.add_argument("--export-csv", metavar="F.csv",
                     help="write the measured channels (t + all 8) as roadbench assess reads them")
    sim.add_argument("--noise-pct", type=float, default=None,
                     help="noise of --export-csv, %% of each channel's RMS (default: the "
                     "scenario's, else 0)")
    sim.set_defaults(func=_cmd_simulate)

    lst = sub.add_parser("list", help="estimators and suites, with origin and version")
    lst.set_defaults(func=_cmd_list)

    run = sub.add_parser(
        "run", help="score estimators on scenarios (resumable: rerun = continue)",
        description="Run estimators on a suite and/or scenario ids; each estimate in its own "
        "worker process sent only the public task; rows appended to DIR/results.jsonl.",
    )
    run.add_argument("--suite", action="append", metavar="NAME",
                     help="quick, standard, paper (or a plugin's suite); repeatable")
    run.add_argument("--scenario", action="append", metavar="ID",
                     help="a scenario id such as A-v15-n10-u8-s0; repeatable")
    run.add_argument("--estimator", action="append", metavar="NAME",
                     help="a registered estimator (roadbench list); repeatable")
    run.add_argument("--vehicle", metavar="F.toml", help="nominal vehicle (default: the paper's)")
    run.add_argument("--jobs", type=_positive(int), default=None,
                     help="parallel workers (default: number of cores)")
    run.add_argument("--executor", choices=("process", "dask"), default="process",
                     help="local worker processes, or Dask distributed")
    run.add_argument("--scheduler", metavar="ADDR",
                     help="Dask scheduler address, e.g. tcp://host:8786 (default: a local cluster)")
    run.add_argument("--out", metavar="DIR", default="runs/latest", help="run directory")
    run.add_argument("--timeout", type=_positive(), default=600.0,
                     help="seconds per estimate (default 600)")
    run.add_argument("--memory-limit", type=_positive(), default=6.0, metavar="GIB",
                     help="address-space limit per worker, GiB (default 6)")
    run.add_argument("--no-reference", action="store_true",
                     help="skip the reference rows (MVE with the true vehicle)")
    run.add_argument("--no-oracle", action="store_true",
                     help="skip the oracle rows (world 2: RTS smoother of the true model)")
    run.add_argument("--no-cache", action="store_true", help="do not use the drive cache")
    run.add_argument("--save-estimates", action="store_true",
                     help="keep each estimate (profile, parameters) as DIR/estimates/"
                     "<estimator>/<scenario>.npz")
    run.add_argument("--quiet", action="store_true",
                     help="no progress (bar on a terminal, a line per task elsewhere) and no "
                     "summary; errors still go to stderr")
    run.add_argument("--secret-key", metavar="FILE", default=None,
                     help="a hidden run: every scenario drawn from this key (default: "
                     "$ROADBENCH_SECRET_KEY if set); see README 'Security model'")
    run.add_argument("--online", action="store_true",
                     help="the online track: estimators with reset/step, scored causally "
                     "chunk by chunk (rows marked track=online)")
    run.add_argument("--chunk", type=_positive(int), default=500,
                     help="samples per step of an --online run (default 500)")
    run.set_defaults(func=_cmd_run)

    kg = sub.add_parser("keygen", help="write a fresh secret key for hidden runs (mode 0600)",
                        description="Write 32 random bytes as 64 hex characters to a new "
                        "file of mode 0600 and print its fingerprint. Never overwrites.")
    kg.add_argument("file", metavar="FILE")
    kg.set_defaults(func=_cmd_keygen)

    lb = sub.add_parser("leaderboard", help="summarise a run directory")
    lb.add_argument("dir", help="run directory (or a results CSV)")
    lb.add_argument("--format", choices=("text", "md", "csv", "html"), default=None,
                    help="text: the terminal's table (the default on stdout); md (the default "
                    "with --out), csv or html")
    lb.add_argument("--wide", action="store_true",
                    help="text: every column and untruncated text (default: at most 120 "
                    "columns)")
    lb.add_argument("--out", metavar="F", help="write to a file instead of stdout")
    lb.add_argument("--publish", metavar="DIR",
                    help="write baseline.csv, LEADERBOARD.md, index.html and plots/ to DIR")
    lb.add_argument("--secret-key", metavar="FILE", default=None,
                    help="the key of a hidden run in DIR (default $ROADBENCH_SECRET_KEY): "
                    "its rows are read only if they verify under it (docs/security.md)")
    lb.add_argument("--public", metavar="DIR", action="append",
                    help="with DIR a hidden run: a public run of the same suite, whose figures "
                    "the page shows beside the hidden ones (README 'Security model')")
    lb.set_defaults(func=_cmd_leaderboard)

    ass = sub.add_parser(
        "assess", help="pavement condition (profile, IRI, ISO class) from a measured drive",
        description="Estimate the vehicle parameters and the road profile from measured "
        "vibrations, then IRI per segment and the ISO 8608 class.",
    )
    ass.add_argument("data", metavar="DATA.csv",
                     help="column t (s) and channels acc_front, acc_rear (required), acc_body, "
                     "acc_pitch, disp_* in SI units")
    ass.add_argument("--vehicle", metavar="F.toml", help="nominal vehicle (default: the paper's)")
    ass.add_argument("--speed", type=_positive(), required=True, help="m/s")
    ass.add_argument("--estimator", default=None,
                     help="estimator name (default mve-cuckoo if installed)")
    ass.add_argument("--unknowns", type=int, default=8,
                     help="how many parameters to identify (default 8: all but the axle masses)")
    ass.add_argument("--noise-pct", type=float, default=5.0,
                     help="assumed sensor noise, %% of each channel's RMS (default 5)")
    ass.add_argument("--segment", type=_positive(), default=10.0, help="IRI segment length, m")
    ass.add_argument("--out", metavar="DIR", default="assessment", help="output directory")
    ass.set_defaults(func=_cmd_assess)

    pap = sub.add_parser("paper", help="reproduce the paper's tables and figures, side by side")
    pap.add_argument("--out", metavar="DIR", default="leaderboard/paper",
                     help="where README.md, the PNGs and the runs go (default "
                     "leaderboard/paper; resumable)")
    pap.add_argument("--jobs", type=_positive(int), default=None,
                     help="worker processes (default: one per core)")
    pap.add_argument("--fast", action="store_true",
                     help="seed 0 only and 10 noise samples for Table 4 (minutes)")
    pap.add_argument("--budget", type=_positive(int), default=None,
                     help="override the estimators' evaluation budget (quick checks)")
    pap.add_argument("--quiet", action="store_true", help="no progress bars")
    pap.set_defaults(func=_cmd_paper)

    chk = sub.add_parser("check", help="benchmark CI: exit 1 on an accuracy regression")
    chk.add_argument("dir", help="run directory (or a results CSV)")
    chk.add_argument("--baseline", required=True, metavar="F.csv",
                     help="committed results, e.g. leaderboard/baseline.csv")
    chk.add_argument("--tolerance", type=_positive(), default=0.10,
                     help="relative rmse_m increase allowed (default 0.10)")
    chk.add_argument("--param-tolerance", type=_positive(), default=1.0, metavar="PP",
                     help="parameter error increase allowed, percentage points (default 1)")
    chk.add_argument("--allow-new", action="store_true",
                     help="do not fail on estimators of the run that have no baseline row "
                     "(they are still named)")
    chk.set_defaults(func=_cmd_check)

    cch = sub.add_parser(
        "cache", help="where the drive cache is and its size; --clear empties it",
        description="Simulated drives are cached by content in $ROADBENCH_CACHE (default "
        "~/.cache/roadbench), so a scenario's drive is simulated once. Prints the "
        "directory, the number of drives and their size; changes nothing unless --clear.",
    )
    cch.add_argument("--clear", action="store_true",
                     help="delete every cached drive (they are re-simulated when needed)")
    cch.set_defaults(func=_cmd_cache)

    prof = sub.add_parser(
        "profiles", help="measured road profiles: the shipped ones, or your files",
        description="List the measured profiles shipped with roadbench (name, kind, length, "
        "spacing, IRI, ISO 8608 fit and waviness, licence and source), or the same for "
        "FILE(s): x, z text/CSV or OpenCRG .crg (a longitudinal cut at --lateral).",
    )
    prof.add_argument("files", nargs="*", metavar="FILE", help="profile files (optional)")
    prof.add_argument("--lateral", type=float, default=0.0,
                      help="lateral offset of a .crg cut, m, left positive (default 0)")
    prof.add_argument("--out", metavar="DIR", help="also write each profile as x, z CSV")
    prof.set_defaults(func=_cmd_profiles)

    new = sub.add_parser(
        "new-plugin", help="write a complete estimator plugin package to start from",
        description="Write NAME/ (or --dir): pyproject.toml with the roadbench entry point, "
        "the estimator module (a working skeleton), a conformance test pytest discovers, "
        "and a README. It installs with pip install -e and passes its test as written.",
    )
    new.add_argument("name", metavar="NAME",
                     help="the estimator's name: lowercase words joined by dashes, e.g. "
                     "my-smoother (module my_smoother, distribution roadbench-my-smoother)")
    new.add_argument("--dir", metavar="DIR", default=None,
                     help="where to write the package (default ./NAME; must be new or empty)")
    new.add_argument("--author", metavar="NAME", default=None,
                     help="the author's name (pyproject authors; roadbench submit needs it)")
    new.add_argument("--email", metavar="ADDR", default=None,
                     help="the author's contact email (roadbench submit needs it)")
    new.add_argument("--license", metavar="SPDX", default=None,
                     help="the plugin's licence, an SPDX expression such as MIT "
                     "(roadbench submit needs it)")
    new.set_defaults(func=_cmd_new_plugin)

    smt = sub.add_parser(
        "submit", help="check a plugin and write its submission bundle (docs/submitting.md)",
        description="From a plugin's directory: read its metadata (author, contact email, "
        "licence, version), run the conformance kit and the quick suite, then write one "
        "bundle file (the plugin's wheel and a manifest) and print its SHA-256.",
    )
    smt.add_argument("dir", nargs="?", default=".", metavar="DIR",
                     help="the plugin's directory, with its pyproject.toml (default .)")
    smt.add_argument("--out", metavar="F", default=None,
                     help="the bundle file, or a directory for its default name "
                     "(default DIR/dist/)")
    smt.add_argument("--suite", default="quick", metavar="NAME",
                     help="the suite run locally (default quick)")
    smt.add_argument("--jobs", type=_positive(int), default=None,
                     help="parallel workers of the local run (default: number of cores)")
    smt.add_argument("--quiet", action="store_true", help="no progress lines")
    smt.set_defaults(func=_cmd_submit)

    ev = sub.add_parser(
        "evaluate", help="maintainers: evaluate a submission bundle and publish it",
        description="Verify a submission bundle, install it offline into a fresh "
        "environment from the lock, run the conformance kit and the hidden suite there, and "
        "re-publish the board with the new rows and a provenance record "
        "(docs/submitting.md). A bundle already on the board is not run again.",
    )
    ev.add_argument("bundle", metavar="BUNDLE", help="the .submission.tar file")
    ev.add_argument("--secret-key", metavar="FILE", default=None,
                    help="the season's key (default: $ROADBENCH_SECRET_KEY)")
    ev.add_argument("--board", metavar="DIR", required=True,
                    help="the published board (e.g. leaderboard/): its hidden.csv and "
                    "baseline.csv are read, and it is re-published")
    ev.add_argument("--store", metavar="DIR", required=True,
                    help="the season's hidden results, kept private (a run directory of "
                    "roadbench run --secret-key): the board is re-published from it and the "
                    "new rows are added to it")
    ev.add_argument("--wheelhouse", metavar="DIR", required=True,
                    help="the allowed wheels: the lock's, and any dependency a plugin may use")
    ev.add_argument("--roadbench-wheel", metavar="F.whl", required=True,
                    help="the roadbench wheel the environment runs (python -m build)")
    ev.add_argument("--lock", metavar="F.txt", default=None,
                    help="pinned requirements (default requirements/lock.txt of the source "
                    "tree; without one, the pins of this environment)")
    ev.add_argument("--suite", default="standard", metavar="NAME",
                    help="the official suite (default standard)")
    ev.add_argument("--first", type=_positive(int), default=None, metavar="N",
                    help="a trial evaluation on the suite's first N scenarios only (the "
                    "official one is the whole suite)")
    ev.add_argument("--season", default=None, help="a name of the season (default: the "
                    "key's fingerprint)")
    ev.add_argument("--work", metavar="DIR", default=None,
                    help="where environments, runs and reports go (default ./evaluations)")
    ev.add_argument("--timeout", type=_positive(), default=600.0,
                    help="wall seconds per estimate (default 600)")
    ev.add_argument("--memory-limit", type=_positive(), default=6.0, metavar="GIB",
                    help="address space per estimate, GiB (default 6)")
    ev.add_argument("--jobs", type=_positive(int), default=None,
                    help="parallel workers of the hidden run (default: number of cores)")
    ev.set_defaults(func=_cmd_evaluate)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    from roadbench.bench.running.plugins import DuplicateEstimatorError
    from roadbench.bench.running.worker import SandboxError

    try:
        return int(args.func(args))
    except BrokenPipeError:  # the reader (e.g. `| head`) closed the pipe: not our error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except (UsageError, ValueError, OSError, DuplicateEstimatorError, SandboxError) as exc:
        message = " ".join(str(exc).split())  # always one line
        print(f"roadbench {args.command}: error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"roadbench {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
