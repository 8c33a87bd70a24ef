"""The commands about estimators and the board: ``run``, ``keygen``, ``leaderboard``,
``check``, ``paper``, ``new-plugin``, ``submit``, ``evaluate``."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from roadbench.cli._common import (
    UsageError,
    _physical_checks,
    _writable,
)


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


def _cmd_new_plugin(args: argparse.Namespace) -> int:
    from roadbench.scaffold import new_plugin

    written = new_plugin(args.name, args.dir, author=args.author, email=args.email,
                         license=args.license)
    root = Path(args.dir) if args.dir else Path(args.name)
    for path in written:
        print(f"wrote {path}")
    print(f"next: pip install -e {root} && python -m pytest {root} && roadbench list")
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
        na = f", {s['not_applicable']} not applicable" if s["not_applicable"] else ""
        print(f"{name}: {s['ok']}/{s['scenarios']} ok{na} on the {args.suite} suite, median "
              f"nRMSE {s['nrmse_median']}")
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
