"""``roadbench run``: estimators × scenarios → scored, resumable result rows.

The parent prepares each scenario's :class:`~roadbench.scenarios.task.Task` and
:class:`~roadbench.scenarios.task.Truth` (drives from the cache), sends only the task to a worker
(:func:`roadbench.bench.running.worker.run_isolated`), validates and scores what comes back, and
appends the row to the results store. Workers run through any
``concurrent.futures.Executor``: local threads each driving one worker process
(``executor="process"``, ``jobs`` at a time), or Dask distributed
(``executor="dask"``, ``Client.get_executor()``).

The ``reference`` row of every scenario is the MVE with the true vehicle, the ``oracle``
row the posterior mean of the true model: both computed on the trusted side with the
scenario's drive (in the parent, or in a hidden run in its trusted pool).

A hidden run (``secret=``, :class:`~roadbench.scenarios.secret.SecretKey`) draws every
scenario from the key and a nonce of the run (:meth:`Scenario.keyed`), never caches its
drives, prepares them (and the runner's rows) ahead in trusted processes with
single-threaded BLAS (one per job, or the Dask workers: the rows are the same for every
``jobs`` and executor), makes the parent non-dumpable (its memory and environment
unreadable through ``/proc``), keeps the run directory private, never imports a plugin,
and runs every estimate in the bubblewrap sandbox
(:mod:`roadbench.bench.running.sandbox`); its rows carry the key's fingerprint, which is
part of their key, and an HMAC (docs/security.md).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import os
import pickle
import queue
import secrets
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from roadbench.bench.running.capabilities import skip_not_applicable
from roadbench.bench.running.forkserver import make_undumpable, serving
from roadbench.bench.running.plugins import get_estimator
from roadbench.bench.running.preparation import (
    SINGLE_THREAD_ENV,
    _environment,
    _prepared,
    trusted_pool,
)
from roadbench.bench.running.rows import (
    ORACLE,
    ORACLE_VERSION,
    REFERENCE,
    REFERENCE_VERSION,
    _base_row,
    _finish,
    check_world,
    estimate_path,
    load_saved_estimate,
    oracle_estimate,
    reference_estimate,
    scenario_config,
)
from roadbench.bench.running.store import ResultsStore, canonical_options, fingerprint, row_key
from roadbench.bench.running.worker import DEFAULT_MEMORY_LIMIT, WorkerResult, run_isolated
from roadbench.scenarios.cache import DriveCache
from roadbench.scenarios.scenario import Scenario
from roadbench.scenarios.secret import SecretKey
from roadbench.scenarios.task import Task, Truth

__all__ = ["run", "RunSummary", "RunInterrupted", "scenario_config", "REFERENCE",
           "REFERENCE_VERSION", "reference_estimate", "ORACLE", "ORACLE_VERSION",
           "oracle_estimate", "estimate_path", "load_saved_estimate", "check_world"]

@dataclass
class RunSummary:
    """What a run did: rows written, skipped (already done), and failures among them."""

    directory: Path
    written: int
    skipped: int
    failed: int
    elapsed_s: float
    results: pd.DataFrame


def _dask_estimate(task: bytes, estimator: str, options: dict[str, Any],
                   timeout: float | None, memory_limit: int | None) -> WorkerResult:
    """One hidden estimate on a Dask worker, in that worker's own sandbox
    (:class:`~roadbench.bench.running.sandbox.Sandbox`, one per worker process, closed at its
    exit): the worker is a trusted process, like this one; the estimate never runs
    outside a sandbox. ``task``: the pickled :class:`Task` (from the trusted run process;
    the sandbox receives it over its own wire format)."""
    global _WORKER_BOX
    make_undumpable()
    task = pickle.loads(task)  # noqa: S301 - written by the trusted run process
    if _WORKER_BOX is None:
        import atexit

        from roadbench.bench.running.sandbox import Sandbox

        _WORKER_BOX = Sandbox()
        atexit.register(_WORKER_BOX.close)
    return _WORKER_BOX.estimate(task, estimator, options, timeout, memory_limit)


_WORKER_BOX: Any = None


def _make_executor(executor: str, jobs: int, scheduler: str | None):
    if executor == "process":
        return cf.ThreadPoolExecutor(max_workers=jobs), None
    if executor == "dask":
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise ValueError(
                "--executor dask needs the dask extra: pip install 'roadbench[dask]'"
            ) from None
        if scheduler:
            client = Client(scheduler)
        else:
            import dask

            # Dask's default MALLOC_TRIM_THRESHOLD_ for its workers fixes glibc's mmap
            # threshold, so every large array is a fresh mmap: one world-3 drive and its
            # oracle took 1.71 s in such a worker against 0.89 s without it. And one BLAS
            # thread, as in the process pool (SINGLE_THREAD_ENV), even when this process's
            # environment says otherwise (a nanny prefers os.environ to its config)
            environ = {k: v for k, v in dask.config.get(
                "distributed.nanny.pre-spawn-environ", {}).items()
                if k != "MALLOC_TRIM_THRESHOLD_"} | SINGLE_THREAD_ENV
            with dask.config.set({"distributed.nanny.pre-spawn-environ": environ}), \
                    _environment(SINGLE_THREAD_ENV):
                client = Client(LocalCluster(n_workers=jobs, threads_per_worker=1,
                                             processes=True, dashboard_address=None))
        return client.get_executor(), client
    raise ValueError(f"unknown executor {executor!r}; expected 'process' or 'dask'")


class RunInterrupted(KeyboardInterrupt):
    """``run`` was stopped by SIGINT or SIGTERM; ``summary`` is what it kept (every row
    that had finished, the workers in flight killed)."""

    def __init__(self, summary: RunSummary):
        super().__init__("interrupted")
        self.summary = summary


class _Progress:
    """A tqdm bar on a terminal; elsewhere (logs, CI) one line per finished task."""

    def __init__(self, total: int, enabled: bool):
        self.total, self.done, self.bar, self.enabled = total, 0, None, enabled and total > 0
        if self.enabled and sys.stderr.isatty():
            from tqdm.auto import tqdm

            self.bar = tqdm(total=total, desc="roadbench run", unit="task", leave=True)

    def update(self, row: dict[str, Any]) -> None:
        self.done += 1
        text = f"{row['estimator']} {row['scenario']} {row['status']}"
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix_str(text)
        elif self.enabled:
            wall = row.get("wall_s")
            took = f" ({wall:.1f} s)" if isinstance(wall, float) and wall == wall else ""
            print(f"roadbench run: [{self.done}/{self.total}] {text}{took}", file=sys.stderr,
                  flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _raise_interrupt(signum, frame):  # SIGTERM behaves as Ctrl-C during a run
    raise KeyboardInterrupt


def run(
    estimators: Sequence[str],
    scenarios: Iterable[Scenario | str],
    out_dir: str | Path,
    *,
    jobs: int | None = None,
    executor: str | cf.Executor = "process",
    scheduler: str | None = None,
    timeout: float | None = None,
    memory_limit: int | None = DEFAULT_MEMORY_LIMIT,
    options: dict[str, dict[str, Any]] | None = None,
    cache: DriveCache | None = None,
    reference: bool = True,
    oracle: bool | None = None,
    progress: bool = True,
    on_row: Callable[[dict[str, Any]], None] | None = None,
    save_estimates: bool = False,
    secret: SecretKey | None = None,
    anchors: bool = False,
) -> RunSummary:
    """Run ``estimators`` on ``scenarios``, appending scored rows to ``out_dir``.

    Resumable: rows whose key (:func:`roadbench.bench.running.store.row_key`: scenario, estimator,
    version, ``options[name]``, the vehicle's parameters, ...) already has an ``ok`` row
    are skipped; failures are rerun. ``executor`` is ``"process"``, ``"dask"`` or any
    ``concurrent.futures.Executor`` (whose ``submit`` accepts
    :func:`roadbench.bench.running.worker.run_isolated`). ``timeout`` (s) and ``memory_limit``
    (bytes) apply per estimate. ``save_estimates`` keeps every competitor's accepted
    estimate under ``out_dir/estimates`` (:func:`estimate_path`; never the reference's,
    which is derived from the truth). ``progress``: a bar on a terminal, else a line per
    finished task on stderr. A vehicle file that does not load raises ``ValueError``
    before any work. On SIGINT or SIGTERM the local workers are killed at once, every
    finished row is kept and :class:`RunInterrupted` (a ``KeyboardInterrupt``) is raised.
    ``secret``: a hidden run (module docstring). ``anchors`` adds the score's lower anchor
    (:data:`roadbench.bench.running.anchors.LOWER`) when it is registered, as ``roadbench run``
    does. ``oracle`` adds the oracle row of every scenario (default: for the scenarios of
    worlds 2 and 3, so paper-world runs are unchanged). Rows of world-2 and world-3
    scenarios carry ``world`` and ``sensor``; a store holding rows of another world is refused
    (:func:`check_world`). A pair whose estimator cannot use the scenario (its
    ``requires``) is not run: it gets a ``not applicable`` row, before any drive is
    simulated (:mod:`roadbench.bench.running.capabilities`). Returns a :class:`RunSummary`.
    """
    t_start = time.perf_counter()
    scenarios = [Scenario.coerce(s) for s in scenarios]
    key_fp, hidden = "", secret is not None
    box = None
    jobs = jobs or os.cpu_count() or 1
    cache = cache if cache is not None else DriveCache()
    options = options or {}
    for opts in options.values():
        canonical_options(opts)  # a bad options value raises before any work
    vehicle_sha: dict[str, str] = {}
    for s in scenarios:  # a vehicle file that does not load is bad input: raise now
        if s.vehicle not in vehicle_sha:
            vehicle_sha[s.vehicle] = fingerprint(s.nominal_vehicle().as_dict())
    store = ResultsStore(out_dir, secret=secret)
    store.repair()  # a torn last line of a killed run: cut off (and said) before appending
    check_world(store, scenarios)  # before keyed: the ids and worlds are the public ones
    done = store.completed()  # a store whose hidden rows do not verify raises here
    if hidden:  # before any work: bwrap, the view, the executor (bad input: exit 2)
        from roadbench.bench.running.sandbox import Sandbox, check_outside_view, require_bwrap

        require_bwrap()
        if not (isinstance(executor, str) and executor in ("process", "dask")):
            raise ValueError("a hidden run runs its estimates in roadbench's sandboxes: "
                             "--executor process or dask, not another executor")
        check_outside_view({"the secret key file": secret.path, "the run directory": out_dir})
        make_undumpable()
        nonce = secrets.token_bytes(16)  # opaque task ids of this run only
        scenarios = [s.keyed(secret, nonce) for s in scenarios]
        key_fp = secret.fingerprint
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        os.chmod(out_dir, 0o700)
        box = Sandbox()
        try:
            infos = _discovered(box, estimators, anchors)
        except BaseException:
            box.close()
            raise
        estimators = list(infos)
    else:
        if anchors:
            from roadbench.bench.running.anchors import with_anchors

            estimators = with_anchors(estimators)
        infos = {name: get_estimator(name) for name in estimators}  # unknown names raise
    keep = Path(out_dir) if save_estimates else None

    def base_row(s: Scenario, name: str, version: str) -> dict[str, Any]:
        return _base_row(s, name, version,
                         {} if name in (REFERENCE, ORACLE) else options.get(name, {}),
                         vehicle_sha[s.vehicle], key_fp)

    # a class (public run) or a sandbox's validated report (hidden run): both carry requires
    skip = skip_not_applicable({n: getattr(infos[n], "cls", infos[n]) for n in estimators},
                               scenarios,
                               (REFERENCE, ORACLE), base_row,
                               {n: infos[n].version for n in estimators}, store, progress)
    pending: dict[Scenario, list[tuple[str, str]]] = {}
    skipped = n_pending = 0
    for s in scenarios:
        names = [(n, infos[n].version) for n in estimators]
        if reference:
            names.insert(0, (REFERENCE, REFERENCE_VERSION))
        if oracle or (oracle is None and s.world != 1):
            names.insert(0, (ORACLE, ORACLE_VERSION))
        for name, version in names:
            if (s, name) in skip:  # not applicable: its row is written, nothing to run
                continue
            if row_key(base_row(s, name, version)) in done:
                skipped += 1
            else:
                pending.setdefault(s, []).append((name, version))
                n_pending += 1

    bar = _Progress(n_pending, progress)
    written = failed = 0

    def record(row: dict[str, Any]) -> None:
        nonlocal written, failed
        store.append(row)
        written += 1
        failed += row["status"] != "ok"
        if on_row is not None:
            on_row(row)
        bar.update(row)

    stop = threading.Event()
    in_main = threading.current_thread() is threading.main_thread()
    previous_term = signal.signal(signal.SIGTERM, _raise_interrupt) if in_main else None
    if isinstance(executor, str):
        pool, client = _make_executor(executor, jobs, scheduler)
    else:
        pool, client = executor, None
    local = isinstance(executor, str) and executor == "process"
    servers = contextlib.ExitStack()
    if box is not None:
        servers.callback(box.close)
    elif local:  # estimates forked from pre-imported per-thread servers (bench.forkserver)
        servers.enter_context(serving())
    futures = _InFlight()
    try:
        # the drives of a hidden run (never cached) and its runner rows are prepared ahead
        # in trusted processes with single-threaded BLAS (SINGLE_THREAD_ENV): a pool of
        # this interpreter (spawned: this process has threads), one process per job, or
        # the Dask workers; for public runs (their drives come from the cache) here
        if client is not None:
            prep_pool = pool
        elif hidden and pending:
            prep_pool = trusted_pool(jobs, len(pending), stop, servers)
        else:
            prep_pool = None
        for s, entries, get in _prepared(pending, cache, prep_pool, 2 * jobs):
            try:
                task, truth, done_anchors = get()
            except Exception as exc:  # noqa: BLE001 - a scenario that cannot be built
                for name, version in entries:
                    row = base_row(s, name, version)
                    row.update(status="failed", error=f"scenario could not be prepared: {exc}")
                    record(row)
                continue
            packed = None  # the task as one buffer, for Dask's workers
            for name, version in entries:
                row = base_row(s, name, version)
                if name in done_anchors:
                    record(_finish(row, task, truth, done_anchors[name]))
                    continue
                args = (task, name, options.get(name, {}), timeout, memory_limit)
                if box is not None and client is not None:
                    if packed is None:
                        packed = pickle.dumps(task, protocol=pickle.HIGHEST_PROTOCOL)
                    fut = pool.submit(_dask_estimate, packed, *args[1:])
                elif box is not None:
                    fut = pool.submit(box.estimate, *args, stop=stop)
                elif local:
                    fut = pool.submit(run_isolated, *args, stop=stop)
                else:
                    fut = pool.submit(run_isolated, *args)
                futures.add(fut, (row, task, truth))
            while len(futures) >= 4 * jobs:  # bound the tasks held in memory
                _drain(futures, record, block=True, keep=keep)
            _drain(futures, record, block=False, keep=keep)
        while futures:
            _drain(futures, record, block=True, keep=keep)
    except KeyboardInterrupt:
        stop.set()  # local workers are killed within a poll interval
        for fut in futures.pending:
            fut.cancel()
        # keep every row that finished meanwhile (interrupted ones are not rows)
        futures.settle(5.0)
        _drain(futures, record, block=False, keep=keep)
        bar.close()
        raise RunInterrupted(RunSummary(Path(out_dir), written, skipped, failed,
                                        time.perf_counter() - t_start, store.frame())) from None
    finally:
        bar.close()
        if in_main:
            signal.signal(signal.SIGTERM, previous_term)
        with contextlib.ExitStack() as closing:  # each closes even if one before raised
            closing.callback(servers.close)
            if client is not None:
                if client.cluster is not None:  # the LocalCluster this run started
                    closing.callback(client.cluster.close)
                closing.callback(client.close)
            elif isinstance(executor, str):
                closing.callback(pool.shutdown, wait=not stop.is_set(), cancel_futures=True)
    return RunSummary(Path(out_dir), written, skipped, failed, time.perf_counter() - t_start,
                      store.frame())


def _discovered(box: Any, names: Sequence[str], anchors: bool) -> dict[str, Any]:
    """The estimators ``names`` (and the lower anchor when ``anchors`` and it is
    registered) as the sandboxed discovery lists them; ``UnknownEstimatorError`` for a
    name it does not list (this process imports no plugin)."""
    from roadbench.bench.running.anchors import LOWER
    from roadbench.bench.running.plugins import UnknownEstimatorError

    found = box.discover()
    names = list(names)
    if anchors and LOWER not in names and LOWER in found:
        names.append(LOWER)
    for n in names:
        if n not in found:
            raise UnknownEstimatorError(f"unknown estimator {n!r}; the sandboxed discovery "
                                        f"lists: {', '.join(sorted(found)) or 'none'}")
    return {n: found[n] for n in names}


class _InFlight:
    """The estimates in flight (future -> its row, task and truth) and the queue their
    futures are put on when done (a done callback, in the worker's thread). The run's
    thread waits on that queue, never inside ``concurrent.futures.wait``: that takes every
    future's lock in a Python loop, and a Ctrl-C raised there left some held, so the
    worker finishing such a future blocked for ever (and the interpreter at exit, joining
    it)."""

    def __init__(self) -> None:
        self.pending: dict[cf.Future, tuple[dict[str, Any], Task, Truth]] = {}
        self._done: queue.SimpleQueue = queue.SimpleQueue()

    def __len__(self) -> int:
        return len(self.pending)

    def add(self, fut: cf.Future, item: tuple[dict[str, Any], Task, Truth]) -> None:
        self.pending[fut] = item
        fut.add_done_callback(self._done.put)

    def finished(self, block: bool) -> list[cf.Future]:
        """The futures done since the last call (with ``block``, at least one)."""
        out = []
        with contextlib.suppress(queue.Empty):
            if block:
                out.append(self._done.get())
            while True:
                out.append(self._done.get_nowait())
        return [f for f in out if f in self.pending]

    def settle(self, timeout: float) -> None:
        """Wait until every future is done, at most ``timeout`` seconds."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not all(f.done() for f in self.pending):
            time.sleep(0.05)


def _drain(futures: _InFlight, record: Callable, block: bool, keep: Path | None = None
           ) -> None:
    """Record every finished future (not the cancelled or interrupted ones); with
    ``block``, first wait for at least one."""
    if not futures:
        return
    for fut in futures.finished(block):
        row, task, truth = futures.pending.pop(fut)
        if fut.cancelled():
            continue
        try:
            res = fut.result()
        except Exception as exc:  # noqa: BLE001 - executor-level failure
            res = WorkerResult("failed", error=f"executor error: {type(exc).__name__}: {exc}")
        if res.status == "interrupted":
            continue
        record(_finish(row, task, truth, res, keep))
