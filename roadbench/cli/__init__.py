"""The ``roadbench`` command line.

Exit codes: 0 ok, 1 a check failed, 130 interrupted, 2 bad usage or bad input (one-line message on
stderr, no traceback).
"""

from __future__ import annotations

import argparse
import os
import sys

from roadbench.cli._board import (
    _cmd_check,
    _cmd_evaluate,
    _cmd_keygen,
    _cmd_leaderboard,
    _cmd_new_plugin,
    _cmd_paper,
    _cmd_run,
    _cmd_submit,
)
from roadbench.cli._common import UsageError, _positive
from roadbench.cli._drives import _cmd_assess, _cmd_cache, _cmd_list, _cmd_profiles, _cmd_simulate

__all__ = ["main"]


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
                     help="skip the oracle rows (worlds 2 and 3: the posterior mean of the "
                          "true model, one road under both wheels)")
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
    from roadbench.scenarios import OFFICIAL_QUICK_SUITE

    smt.add_argument("--suite", default=OFFICIAL_QUICK_SUITE, metavar="NAME",
                     help=f"the suite run locally (default {OFFICIAL_QUICK_SUITE}, the "
                          "official board's world)")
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
                    help="the published board (e.g. leaderboard/): it is re-published "
                    "from the season's store with the new rows")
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
    from roadbench.scenarios import OFFICIAL_SUITE

    ev.add_argument("--suite", default=OFFICIAL_SUITE, metavar="NAME",
                    help=f"the official suite (default {OFFICIAL_SUITE})")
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

