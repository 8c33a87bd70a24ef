"""The worker's child: load the estimator by name, run it on the pickled public task of
its private directory, write back plain arrays and JSON (``python -m
roadbench.bench.running.child DIR``, or forked by :mod:`roadbench.bench.running.forkserver`).
:func:`_tail` reads the last line a process logged, for the error message."""

from __future__ import annotations

import json
import os
import pickle
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from roadbench.bench.running.estimator import Estimate

_LOG_TAIL = 400


def _tail(path: Path) -> str:
    try:
        with open(path, "rb") as fh:
            fh.seek(0, 2)
            size = fh.tell()
            fh.seek(max(0, size - 4000))
            text = fh.read().decode("utf-8", "replace")
    except OSError:
        return ""
    lines = [ln for ln in text.splitlines() if ln.strip()]
    return lines[-1][-_LOG_TAIL:] if lines else ""


def _watch_parent(parent: int) -> None:
    while True:
        time.sleep(1.0)
        if os.getppid() != parent:  # orphaned: the runner was killed
            os._exit(1)


def _child(tmp: Path) -> None:
    threading.Thread(target=_watch_parent, args=(os.getppid(),), daemon=True).start()
    job = json.loads((tmp / "job.json").read_text())
    os.environ.update(job.get("env") or {})
    tempfile.tempdir = None  # TMPDIR may have changed (a forked child)
    if "NUMBA_CACHE_DIR" in (job.get("env") or {}) and "numba" in sys.modules:
        # numba read its configuration when the server imported it: a plugin's own
        # cached functions must use this estimate's private directory
        sys.modules["numba"].config.CACHE_DIR = job["env"]["NUMBA_CACHE_DIR"]
    limit = job.get("memory_limit")
    if limit:
        import resource

        resource.setrlimit(resource.RLIMIT_AS, (int(limit), int(limit)))
    result: dict[str, Any] = {"status": "failed", "pid": os.getpid()}
    try:
        task = pickle.loads((tmp / "task.pkl").read_bytes())
        (tmp / "task.pkl").unlink()
        from roadbench.bench.running.plugins import get_estimator

        cls = get_estimator(job["estimator"]).cls
        estimator = cls(**job["options"])
        t0, c0 = time.perf_counter(), time.process_time()
        if job.get("online_chunk"):
            from roadbench.bench.running.causal import causal_estimate

            est = causal_estimate(estimator, task, int(job["online_chunk"]))
        else:
            est = estimator.estimate(task)
        result["wall_s"] = time.perf_counter() - t0
        result["cpu_s"] = time.process_time() - c0
        if not isinstance(est, Estimate):
            raise TypeError(f"estimate() returned {type(est).__name__}, not roadbench.Estimate")
        arrays = {"profile": np.asarray(est.profile, dtype=float)}
        if est.states is not None:
            arrays["states"] = np.asarray(est.states, dtype=float)
        params = est.parameters if isinstance(est.parameters, dict) else {}
        result.update(
            status="ok",
            parameters={str(k): _number(v) for k, v in params.items()},
            info=json.loads(json.dumps(est.info if isinstance(est.info, dict) else {},
                                       default=str)),
        )
        np.savez(tmp / "arrays.npz", **arrays)
    except MemoryError:
        result["error"] = "MemoryError: the estimator exceeded the worker's memory limit"
    except SystemExit as exc:
        result["error"] = f"the estimator called sys.exit({exc.code!r})"
    except BaseException as exc:  # noqa: BLE001 - every failure is a row, not a crash
        result["error"] = f"{type(exc).__name__}: {exc}"
    (tmp / "result.json").write_text(json.dumps(result, default=str))


def _number(v: Any) -> Any:
    try:
        return float(v)
    except (TypeError, ValueError):
        return str(v)


if __name__ == "__main__":
    _child(Path(sys.argv[1]))
