"""``roadbench evaluate``: the maintainers' side of a submission (``docs/submitting.md``).

``evaluate(bundle, key, board)``:

1. verifies the bundle in memory (:func:`roadbench.bundle.read_bundle`: caps, plain member
   names, wheels only, every SHA-256) and checks the board's season (its key fingerprint);
2. returns at once if the board already holds this bundle for this key and suite (the
   content key: the bundle's SHA-256, the key fingerprint, the suite);
3. builds a fresh virtual environment from the lock (``requirements/lock.txt`` or a given
   file; without one, the pins of roadbench's runtime dependencies in this environment)
   with ``pip install --no-index --only-binary :all:`` from a wheelhouse and the bundle's
   wheels: nothing is fetched, nothing is built, no ``setup.py`` runs, and the bundle's
   wheels may not change a pinned package;
4. discovers the plugin's estimators and runs the conformance kit in that environment
   (:func:`probe`), comparing names and versions with the manifest;
5. runs the hidden suite there (:func:`run_hidden_suite`) under the published limits;
6. only when every step succeeded: adds the new rows to the board's own files, writes the
   provenance record ``BOARD/submissions/<bundle sha256>.json`` and re-publishes the board.

Every failure returns an :class:`Evaluation` with a status and a one-line reason, and
leaves the board's files as they were (the work directory keeps the logs).

Code of the bundle runs only through :func:`run_untrusted` (discovery, conformance) and
:func:`run_hidden_suite` (the hidden run): these two calls are where the bubblewrap
sandbox of hidden runs plugs in.
"""

from __future__ import annotations

import json
import platform
import shutil
import subprocess
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from roadbench._version import __version__
from roadbench.bundle import BundleError, read_bundle, sha256_hex
from roadbench.evaluate.environment import (
    LOCK,
    EvaluateError,
    Limits,
    _pip_env,
    _source_root,
    build_environment,
    offline_prefix,
    pinned_requirements,
    probe,
    run_hidden_suite,
    run_untrusted,
)
from roadbench.scenarios import OFFICIAL_SUITE

__all__ = ["Limits", "Evaluation", "EvaluateError", "evaluate", "pinned_requirements",
           "probe", "run_untrusted", "run_hidden_suite", "SUBMISSIONS"]

#: The board's directory of provenance records, one per published bundle.
SUBMISSIONS = "submissions"


@dataclass
class Evaluation:
    """The outcome: ``status`` (``published``, ``already-published``, ``invalid-bundle``,
    ``install-failed``, ``conformance-failed``, ``run-failed``), a one-line ``detail``,
    the provenance record when published, and the work directory (logs)."""

    status: str
    bundle_sha256: str
    detail: str
    record: dict[str, Any] | None = None
    work: Path | None = None
    counts: dict[str, dict[str, int]] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status in ("published", "already-published")


def _why_rows(rows: Any, name: str) -> str:
    """``name: 5 × failed: the estimator exceeded its memory limit`` (the hidden rows'
    fixed error texts, :data:`roadbench.bench.running.sandbox.ERRORS`, counted)."""
    mine = rows[rows["estimator"] == name]
    errors = mine["error"].fillna("").astype(str) if "error" in mine else None
    if errors is None:
        return f"{name}: {len(mine)} row(s) without a result"
    parts = [f"{c} × {e or s}" for (s, e), c in
             mine.assign(error=errors).groupby(["status", "error"]).size().items()]
    return f"{name}: {', '.join(parts)}"


# --------------------------------------------------------------------------- the board
def _board_frames(board: Path, store: Path, key: Any):
    """The rows the board is published from: its public rows (``baseline.csv``) and the
    season's hidden rows, read from the private ``store`` (verified under ``key``)."""
    import pandas as pd

    from roadbench.bench.reporting.leaderboard import load_results
    from roadbench.bench.running.store import RESULTS_FILE

    frames = [load_results(board / "baseline.csv")] if (board / "baseline.csv").is_file() \
        else []
    if (store / RESULTS_FILE).is_file():
        frames.append(load_results(store, secret=key))
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def _board_fingerprints(df) -> list[str]:
    from roadbench.bench.reporting.evaluations import fingerprints

    return fingerprints(df) if len(df) else []


def _publish_or_restore(board: Path, df: Any, backup: Path, publish: Any) -> None:
    """``publish(df, board)``; if it raises, the board's top-level files and plots are
    put back as they were (copied to ``backup`` first) and the error re-raised."""
    backup.mkdir()
    saved = [f for f in board.iterdir() if f.is_file()]
    for f in saved:
        shutil.copy2(f, backup / f.name)
    if (board / "plots").is_dir():
        shutil.copytree(board / "plots", backup / "plots")
    try:
        publish(df, board)
    except BaseException:
        for f in board.iterdir():
            if f.is_file() and not (backup / f.name).exists():
                f.unlink()
        for f in saved:
            shutil.copy2(backup / f.name, f)
        if (backup / "plots").is_dir():
            shutil.rmtree(board / "plots", ignore_errors=True)
            shutil.copytree(backup / "plots", board / "plots")
        raise


def _add_to_store(store: Path, rows: list[dict], key: Any, board: Path, backup: Path
                  ) -> None:
    """Append the new hidden ``rows`` to the season's store and read it back verified;
    if that fails, the store and the board (from ``backup``) are put back as they were
    and the error re-raised."""
    from roadbench.bench.running.store import RESULTS_FILE, ResultsStore

    path = store / RESULTS_FILE
    before = path.read_bytes() if path.is_file() else None
    try:
        out = ResultsStore(store, secret=key)
        for row in rows:
            out.append(row)
        ResultsStore(store, secret=key).read()
    except BaseException:
        if before is None:
            path.unlink(missing_ok=True)
        else:
            path.write_bytes(before)
        for f in board.iterdir():
            if f.is_file() and not (backup / f.name).exists():
                f.unlink()
        for f in backup.iterdir():
            if f.is_file():
                shutil.copy2(f, board / f.name)
        if (backup / "plots").is_dir():
            shutil.rmtree(board / "plots", ignore_errors=True)
            shutil.copytree(backup / "plots", board / "plots")
        raise


def _record_path(board: Path, sha: str) -> Path:
    return board / SUBMISSIONS / f"{sha}.json"


def _find_record(board: Path, sha: str, fingerprint: str, suite: str) -> dict | None:
    p = _record_path(board, sha)
    if not p.is_file():
        return None
    rec = json.loads(p.read_text())
    same = rec.get("key_fingerprint") == fingerprint and rec.get("suite") == suite
    return rec if same else None


def evaluate(bundle_path: str | Path, key_path: str | Path, board: str | Path, *,
             store: str | Path | None = None, first: int | None = None,
             work: str | Path | None = None, suite: str = OFFICIAL_SUITE,
             wheelhouse: str | Path | None = None, lock: str | Path | None = None,
             roadbench_wheel: str | Path | None = None, limits: Limits | None = None,
             jobs: int | None = None, season: str | None = None) -> Evaluation:
    """Evaluate a submission bundle and publish it on ``board`` (module docstring).

    ``store`` is the season's hidden results (a run directory of ``roadbench run
    --secret-key``, kept private: the board publishes aggregates only); the new rows are
    added to it once the board is published. ``first`` evaluates the first ``first``
    scenarios of ``suite`` only (a trial evaluation; the official one is the whole suite).
    ``EvaluateError`` for bad input (before any work); every other failure is the
    returned :class:`Evaluation`'s status."""
    from roadbench.scenarios.secret import SecretKey

    offline_prefix()  # bubblewrap is there, before any work
    limits = limits or Limits()
    board = Path(board)
    if not board.is_dir():
        raise EvaluateError(f"--board {board} is not a directory")
    key = SecretKey.load(key_path)
    if wheelhouse is None or not Path(wheelhouse).is_dir():
        raise EvaluateError(f"--wheelhouse {wheelhouse} is not a directory of wheels (the "
                            "allow-list of docs/submitting.md)")
    wheelhouse = Path(wheelhouse).resolve()
    lock = Path(lock) if lock else (_source_root() / LOCK if _source_root() else None)
    if lock is not None and lock.is_file():
        requirements = [ln.strip() for ln in lock.read_text().replace("\\\n", " ").splitlines()
                        if ln.strip() and not ln.lstrip().startswith("#")]
        lock_desc = {"lock": str(lock), "lock_sha256": sha256_hex(lock.read_bytes())}
    else:
        requirements = pinned_requirements()
        lock_desc = {"lock": None, "pinned": requirements}
    if roadbench_wheel is None or not Path(roadbench_wheel).is_file():
        raise EvaluateError(f"--roadbench-wheel {roadbench_wheel} is not a file (python -m "
                            "build gives one)")
    roadbench_wheel = Path(roadbench_wheel).resolve()
    from roadbench.scenarios.suites import SUITES, suite_ids

    if suite not in SUITES:
        raise EvaluateError(f"unknown suite {suite!r}; known: {', '.join(SUITES)}")
    if store is None or not Path(store).is_dir():
        raise EvaluateError(f"--store {store} is not a directory (the season's hidden "
                            "results: roadbench run --secret-key KEY --out DIR)")
    store = Path(store).resolve()
    ids = suite_ids(suite)
    if first is not None:
        if not 1 <= first <= len(ids):
            raise EvaluateError(f"--first {first}: the suite {suite!r} has {len(ids)} "
                                "scenarios")
        ids = ids[:first]
    scope = suite if first is None else f"{suite}[:{first}]"
    try:
        df = _board_frames(board, store, key)
    except (ValueError, OSError) as exc:
        raise EvaluateError(f"the board or its store cannot be read: {exc}") from None
    prints = _board_fingerprints(df)
    if prints and prints != [key.fingerprint]:
        raise EvaluateError(f"the board {board} is the season of key {prints[0]}; this key "
                            f"is {key.fingerprint}")
    try:
        bundle = read_bundle(bundle_path)
    except BundleError as exc:
        sha = sha256_hex(Path(bundle_path).read_bytes()) if Path(bundle_path).is_file() and \
            Path(bundle_path).stat().st_size < 2**30 else ""
        return Evaluation("invalid-bundle", sha, str(exc))
    done = _find_record(board, bundle.sha256, key.fingerprint, scope)
    if done is not None:
        return Evaluation("already-published", bundle.sha256,
                          f"published on {done.get('evaluated_utc', '?')}: nothing done",
                          done)
    names = bundle.estimator_names
    on_board = set(df["estimator"].astype(str)) if len(df) else set()
    taken = sorted(set(names) & on_board)
    if taken:
        return Evaluation("invalid-bundle", bundle.sha256,
                          f"estimator name(s) {', '.join(taken)} already on the board "
                          "(withdraw the earlier submission first)")
    work = Path(work) if work else Path("evaluations")
    work = (work / bundle.sha256[:16]).resolve()
    if work.exists():
        shutil.rmtree(work)  # an earlier, unfinished evaluation of this bundle: ours
    work.mkdir(parents=True)
    work.chmod(0o711)  # a hidden run as root drops its workers to 'nobody': they traverse it
    bundle_dir = work / "bundle"
    bundle_dir.mkdir()
    for name, blob in bundle.files.items():  # names checked: plain file names
        (bundle_dir / name).write_bytes(blob)
    report = {"bundle_sha256": bundle.sha256, "contact": bundle.manifest["contact"]}

    def fail(status: str, detail: str, **extra: Any) -> Evaluation:
        (work / "report.json").write_text(json.dumps(
            {**report, "status": status, "detail": detail, **extra}, indent=2) + "\n")
        return Evaluation(status, bundle.sha256, detail, work=work, **extra)

    t0 = time.time()
    py, why = build_environment(work, bundle_dir, bundle, wheelhouse, requirements,
                                roadbench_wheel, limits)
    if py is None:
        return fail("install-failed", why)
    why = probe(py, bundle, work, limits)
    if why:
        return fail("conformance-failed", why)
    run_dir = work / "run"
    code, why = run_hidden_suite(py, names, Path(key_path).resolve(), suite, run_dir, work,
                                 limits, jobs, None if first is None else ids)
    if code != 0:
        return fail("run-failed", why)
    import pandas as pd

    from roadbench.bench.reporting.leaderboard import load_results, publish
    from roadbench.bench.running.store import ResultsStore, UnverifiedRowsError

    try:
        rows = load_results(run_dir, secret=key)
        raw = [r for r in ResultsStore(run_dir, secret=key).latest().values()
               if r.get("estimator") in names]
    except (ValueError, OSError, UnverifiedRowsError) as exc:
        return fail("run-failed", f"the hidden run's rows do not verify: {exc}")
    new = rows[rows["estimator"].isin(names)].reset_index(drop=True)
    counts = {n: {str(s): int(c) for s, c in new[new["estimator"] == n]["status"]
                  .value_counts().items()} for n in names}
    wrong = set(new.get("key_fingerprint", pd.Series(dtype=str)).astype(str)) - {
        key.fingerprint}
    if wrong or not len(new):
        return fail("run-failed", "the hidden run wrote no rows of this key", counts=counts)
    dead = [n for n in names if counts[n].get("ok", 0) == 0]
    if dead:
        return fail("run-failed", f"no estimate of {', '.join(dead)} succeeded "
                    f"({'; '.join(_why_rows(new, n) for n in dead)})", counts=counts)
    freeze, mine = (subprocess.run([str(py), "-m", "pip", "list", "--format=freeze", *args],
                                   capture_output=True, text=True, env=_pip_env()
                                   ).stdout.splitlines()
                    for args in ([], ["--path", str(work / "plugin")]))
    record = {
        "bundle_sha256": bundle.sha256,
        "distribution": bundle.manifest["distribution"],
        "version": bundle.manifest["version"],
        "author": bundle.manifest["author"],
        "license": bundle.manifest["license"],
        "estimators": bundle.manifest["estimators"],
        "wheel_sha256": sha256_hex(bundle.files[bundle.wheel_name]),
        "key_fingerprint": key.fingerprint,
        "season": season or key.fingerprint,
        "suite": scope,
        "scenarios": len(ids),
        "rows": counts,
        "limits": asdict(limits),
        "environment": {"roadbench": __version__, "python": platform.python_version(),
                        "platform": platform.platform(), "packages": sorted(freeze),
                        "submission_packages": sorted(mine),
                        **lock_desc},
        "evaluated_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "evaluation_s": round(time.time() - t0, 1),
    }
    _publish_or_restore(board, pd.concat([df, new], ignore_index=True), work / "board-before",
                        publish)
    _add_to_store(store, raw, key, board, work / "board-before")
    p = _record_path(board, bundle.sha256)
    p.parent.mkdir(exist_ok=True)
    tmp = p.with_name(p.name + ".part")
    tmp.write_text(json.dumps(record, indent=2, sort_keys=True) + "\n")
    tmp.replace(p)
    (work / "report.json").write_text(json.dumps(
        {**report, "status": "published", "record": str(p)}, indent=2) + "\n")
    return Evaluation("published", bundle.sha256, f"{len(new)} hidden row(s) of "
                      f"{', '.join(names)} published on {board}", record, work, counts)
