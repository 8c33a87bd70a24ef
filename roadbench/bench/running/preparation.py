"""Preparing a run's scenarios: each scenario's task, truth and the runner's own rows
(``oracle``, ``reference``), in this process or ahead in a pool of trusted processes
(a hidden run: :func:`trusted_pool`, one spawned process per job, single-threaded BLAS,
deaf to Ctrl-C; or the Dask workers). What they send back is pickled by a trusted process
and read by the trusted run process; no plugin code runs in either."""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import functools
import os
import pickle
import signal
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from roadbench.bench.running.forkserver import make_undumpable
from roadbench.bench.running.rows import (
    ORACLE,
    REFERENCE,
    oracle_estimate,
    reference_estimate,
)
from roadbench.bench.running.worker import SINGLE_THREAD_ENV, WorkerResult
from roadbench.scenarios.cache import DriveCache
from roadbench.scenarios.scenario import Scenario
from roadbench.scenarios.task import Task, Truth, make_task

__all__ = ["SINGLE_THREAD_ENV", "trusted_pool"]


def _anchor(name: str, task: Task, truth: Truth) -> WorkerResult:
    """The runner's own row ``name`` (reference or oracle) of one scenario, timed here."""
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        est = (reference_estimate if name == REFERENCE else oracle_estimate)(task, truth)
    except Exception as exc:  # noqa: BLE001
        return WorkerResult("failed", error=f"{type(exc).__name__}: {exc}")
    return WorkerResult("ok", estimate=est, wall_s=time.perf_counter() - t0,
                        cpu_s=time.process_time() - c0)


def _prepare(scenario: Scenario, cache: DriveCache | None, anchors: Sequence[str] = ()
             ) -> tuple[Task, Truth, dict[str, WorkerResult]]:
    """A scenario's task, truth and the results of its runner rows ``anchors``."""
    task, truth = make_task(scenario, cache)
    return task, truth, {name: _anchor(name, task, truth) for name in anchors}


def _prepare_trusted(scenario: Scenario, cache: DriveCache | None, anchors: Sequence[str] = ()
                     ) -> tuple[Task, Truth, dict[str, WorkerResult]]:
    """:func:`_prepare` in a trusted helper process (a process pool of this interpreter
    or a Dask worker): made non-dumpable first, since it holds a hidden drive's truth."""
    make_undumpable()
    return _prepare(scenario, cache, anchors)


def _prepare_packed(scenario: Scenario, cache: DriveCache | None, anchors: Sequence[str] = ()
                    ) -> bytes:
    """:func:`_prepare_trusted`'s result pickled into one bytes object. A trusted process
    sends it to the trusted run process (never to or from a sandbox): one buffer moves
    faster than the objects do through Dask (0.7 s per scenario of world 3 when Dask
    serialises the task, truth and rows itself, against 0.07 s as bytes)."""
    return pickle.dumps(_prepare_trusted(scenario, cache, anchors),
                        protocol=pickle.HIGHEST_PROTOCOL)


def _unpacked(fut: cf.Future) -> Callable[[], Any]:
    return lambda: pickle.loads(fut.result())  # noqa: S301 - written by a trusted process


def _init_trusted() -> None:
    """Initializer of a trusted preparing process: non-dumpable before its first task, and
    deaf to the terminal's Ctrl-C (the run process stops it: :func:`_close_pool`)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    make_undumpable()


def _close_pool(pool: cf.ProcessPoolExecutor, stop: threading.Event) -> None:
    """Shut the preparing pool down; after an interrupt (``stop``) its processes are
    terminated first, so a drive or an oracle in progress does not delay the exit."""
    if stop.is_set():
        for proc in list((getattr(pool, "_processes", None) or {}).values()):
            with contextlib.suppress(Exception):
                proc.terminate()
    pool.shutdown(wait=False, cancel_futures=True)


def _prepared(pending: dict, cache: DriveCache | None, pool: Any, window: int):
    """``(scenario, entries, get)`` for every pending scenario in order; ``get()`` returns
    its ``(task, truth, anchors)`` (:func:`_prepare`; the runner's rows among ``entries``
    computed with the drive). With ``pool`` (an executor of trusted processes) the next
    ``window`` scenarios are prepared ahead in it, else each in this process when asked."""
    def anchors(entries):
        return tuple(name for name, _ in entries if name in (REFERENCE, ORACLE))

    items = list(pending.items())
    if pool is None:
        for s, entries in items:
            yield s, entries, functools.partial(_prepare, s, cache, anchors(entries))
        return
    def submit(s, entries):
        """``(future or None, get)``: a pool that cannot take the scenario (broken: one of
        its processes died) gives a ``get`` that raises, so its rows fail, not the run."""
        try:
            fut = pool.submit(_prepare_packed, s, cache, anchors(entries))
        except Exception as exc:  # noqa: BLE001 - BrokenProcessPool, shut down
            def failed(exc=exc):
                raise exc
            return None, failed
        return fut, _unpacked(fut)

    ahead: list = []
    it = iter(items)
    try:
        for s, entries in it:
            ahead.append((s, entries, *submit(s, entries)))
            if len(ahead) >= window:
                break
        while ahead:
            s, entries, _, get = ahead.pop(0)
            nxt = next(it, None)
            if nxt is not None:
                ahead.append((*nxt, *submit(*nxt)))
            yield s, entries, get
    finally:
        for _, _, fut, _ in ahead:
            if fut is not None:
                fut.cancel()


@contextlib.contextmanager
def _environment(values: dict[str, str]):
    """``os.environ`` with ``values`` set (for the processes started meanwhile), restored
    after."""
    saved = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def trusted_pool(jobs: int, n_scenarios: int, stop: threading.Event,
                 stack: contextlib.ExitStack) -> cf.ProcessPoolExecutor:
    """A pool of ``min(jobs, n_scenarios)`` spawned trusted processes with single-threaded
    BLAS (:data:`SINGLE_THREAD_ENV`, set in ``os.environ`` until ``stack`` closes), closed
    by ``stack`` (its processes terminated first once ``stop`` is set)."""
    import multiprocessing

    stack.enter_context(_environment(SINGLE_THREAD_ENV))
    pool = cf.ProcessPoolExecutor(max_workers=min(jobs, n_scenarios), initializer=_init_trusted,
                                  mp_context=multiprocessing.get_context("spawn"))
    stack.callback(_close_pool, pool, stop)
    return pool
