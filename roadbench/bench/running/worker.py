"""Run one estimate in its own process, sent only the public task.

:func:`run_isolated` writes the pickled :class:`~roadbench.scenarios.task.Task` to a private
temporary directory, starts ``python -m roadbench.bench.running.child`` there, and waits with a
timeout. The child loads the estimator by name, runs it, and writes back plain arrays
and JSON (never a pickle: the parent does not unpickle what a plugin produced). A crash,
a ``sys.exit``, a signal, a timeout or a memory limit becomes a failure with a reason;
the parent process is never at risk. Output the plugin prints goes to a log file whose
tail is kept for the error message.

Subprocesses (not ``multiprocessing``) keep this usable from any executor: a thread
pool here, or Dask workers, which are daemonic and could not fork children otherwise.
A subprocess is a fresh interpreter (``exec``): it inherits no memory of the parent.

``sandbox=True`` (hidden runs, README "Security model"): the child gets an environment
without any ``ROADBENCH_*`` variable but the plugin list, ``HOME`` and ``TMPDIR`` in its
private directory, and, when the parent is root, runs as the unprivileged user
``ROADBENCH_WORKER_USER`` (default ``nobody``) that owns only that directory.
"""

from __future__ import annotations

import json
import os
import pickle
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from roadbench.bench.running.child import _tail
from roadbench.bench.running.estimator import Estimate

if TYPE_CHECKING:
    from roadbench.scenarios.task import Task

__all__ = ["WorkerResult", "run_isolated", "DEFAULT_MEMORY_LIMIT", "sandbox_user",
           "check_sandbox", "SandboxError"]

#: Address-space limit of a worker (bytes): 6 GiB.
DEFAULT_MEMORY_LIMIT = 6 << 30


@dataclass
class WorkerResult:
    """What came back: ``status`` ok / failed / timeout / interrupted, the raw estimate (ok only),
    the estimator's wall and CPU seconds, and an ``error`` line otherwise."""

    status: str
    estimate: Estimate | None = None
    wall_s: float = float("nan")
    cpu_s: float = float("nan")
    error: str = ""
    log_tail: str = ""
    meta: dict[str, Any] = field(default_factory=dict)


class SandboxError(RuntimeError):
    """A hidden run's worker sandbox cannot be set up (one-line reason)."""


#: Environment variables a sandboxed worker keeps of the ``ROADBENCH_*`` family.
_KEEP = ("ROADBENCH_PLUGIN_MODULES",)


def sandbox_user() -> tuple[int, int, str] | None:
    """``(uid, gid, name)`` the sandboxed worker runs as when the parent is root
    (``ROADBENCH_WORKER_USER``, default ``nobody``); None when not root."""
    if os.geteuid() != 0:
        return None
    import pwd

    name = os.environ.get("ROADBENCH_WORKER_USER", "nobody")
    try:
        entry = pwd.getpwnam(name)
    except KeyError:
        raise SandboxError(f"worker user {name!r} does not exist (ROADBENCH_WORKER_USER)") from None
    if entry.pw_uid == 0:
        raise SandboxError(f"worker user {name!r} is root: choose an unprivileged user")
    return entry.pw_uid, entry.pw_gid, name


def _child_env(tmp: Path, sandbox: bool) -> dict[str, str]:
    """:func:`worker_env`; sandboxed: without ``ROADBENCH_*`` but the plugin list, and
    ``HOME``, ``TMPDIR`` in the worker's private directory."""
    env = worker_env()
    env.pop("ROADBENCH_SECRET_KEY", None)  # never to a plugin, even in a public run
    if sandbox:
        env = {k: v for k, v in env.items() if not k.startswith("ROADBENCH_") or k in _KEEP}
        env.update(HOME=str(tmp), TMPDIR=str(tmp))
        env.pop("NUMBA_CACHE_DIR", None)
        if _copy_kernel_cache(tmp / "numba-cache"):
            env["NUMBA_CACHE_DIR"] = str(tmp / "numba-cache")
    return env


def _copy_kernel_cache(dest: Path) -> bool:
    """Give a sandboxed worker a private copy of roadbench's own compiled numba kernels
    (``roadbench/estimation/__pycache__``: ``_kernels.CACHE_FILES``,
    written by any earlier unsandboxed use), laid out as numba's ``NUMBA_CACHE_DIR``
    locator expects. Without it the worker, which cannot write the in-tree cache,
    recompiles every kernel (measured: ``mve-nominal`` 5.5 CPU-s instead of 0.4, and a
    CPU column that counts the compiler).
    A copy per worker, never a shared writable directory: a plugin may alter only its
    own copy. Returns whether anything was copied."""
    from roadbench.estimation import _kernels

    src = Path(_kernels.__file__).resolve().parent
    files = sorted(f for pattern in _kernels.CACHE_FILES
                   for f in (src / "__pycache__").glob(pattern))
    if not files:
        return False
    import hashlib

    # numba.core.caching._CacheLocator.get_suitable_cache_subpath
    sub = dest / f"{src.name}_{hashlib.sha1(str(src).encode()).hexdigest()}"
    sub.mkdir(parents=True, exist_ok=True)
    for f in files:
        shutil.copyfile(f, sub / f.name)
    return True


def _sandbox_prefix(sandbox: bool) -> list[str]:
    """The command prefix that runs a process as the sandbox user (root parents only):
    util-linux's ``setpriv``, which drops the user, group, supplementary groups and every
    capability before it runs Python.

    Not ``Popen(user=...)``: that makes CPython ``fork()`` instead of ``vfork()``, and a
    ``fork()`` from a thread of a parent whose allocator (pyarrow's jemalloc) has its own
    threads deadlocked a hidden run here (the forking thread held the GIL, blocked in the
    allocator's fork handler)."""
    user = sandbox_user() if sandbox else None
    if user is None:
        return []
    uid, gid, _ = user
    setpriv = shutil.which("setpriv")
    if setpriv is None:
        raise SandboxError("a hidden run as root drops each worker to an unprivileged user "
                           "with util-linux's setpriv, which is not installed")
    return [setpriv, f"--reuid={uid}", f"--regid={gid}", "--clear-groups",
            "--no-new-privs", "--"]


def _hand_over(tmp: Path, sandbox: bool) -> None:
    """Give ``tmp`` and everything in it to the sandbox user (root parents only)."""
    user = sandbox_user() if sandbox else None
    if user is not None:
        for p in (tmp, *tmp.rglob("*")):
            os.chown(p, user[0], user[1])


def check_sandbox() -> None:
    """Raise :class:`SandboxError` unless a sandboxed worker can start here (the worker
    user must be able to run this interpreter and import roadbench)."""
    user = sandbox_user()
    with tempfile.TemporaryDirectory(prefix="roadbench-sandbox-check-") as tmp:
        tmp = Path(tmp)
        try:
            env = _child_env(tmp, True)
            prefix = _sandbox_prefix(True)
            _hand_over(tmp, True)
            proc = subprocess.run(
                [*prefix, sys.executable, "-c",
                 "import os, roadbench.bench.running.worker; assert os.geteuid() != 0 or "
                 f"{user is None!r}"], cwd=tmp,
                env=env, capture_output=True, text=True,
            )
        except OSError as exc:
            proc = subprocess.CompletedProcess([], 1, "", f"{exc.strerror}: {exc.filename}")
    if proc.returncode != 0:
        who = f"user {user[2]!r}" if user else "the worker"
        last = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        raise SandboxError(
            f"{who} cannot run {sys.executable} with roadbench ({last}); every directory "
            "above the interpreter, the virtual environment and the source must be "
            "traversable by that user (e.g. chmod o+x on each)"
        )


#: How often a waiting parent checks its stop event and the timeout, s.
_POLL_S = 0.05


#: One BLAS thread, for every process that computes a run's rows: a worker, a sandbox and
#: the trusted processes of a hidden run (set before a process starts: a loaded OpenBLAS
#: keeps its thread count). One simulation gains no wall time from a second BLAS thread
#: and spends twice the CPU (0.3 s wall either way, 0.6 against 0.3 CPU-s on world 3),
#: and the thread count changes round-off (1e-12 relative): with one thread everywhere a
#: hidden run's rows are the same for every ``jobs`` and executor (Dask starts its
#: workers so: ``distributed.nanny.pre-spawn-environ``); a worker's CPU time is one core's.
SINGLE_THREAD_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
                     "MKL_NUM_THREADS": "1"}


def worker_env() -> dict[str, str]:
    """The environment of a worker process: the parent's, one BLAS thread, and a
    ``PYTHONPATH`` of absolute directories (the parent's entries resolved against its
    current directory, plus where it found the ``ROADBENCH_PLUGIN_MODULES``), because the
    worker runs in a private temporary directory where a relative path means something
    else."""
    from roadbench.bench.running.plugins import plugin_module_paths

    env = dict(os.environ) | SINGLE_THREAD_ENV
    entries = [os.path.abspath(e or os.curdir)
               for e in env.get("PYTHONPATH", "").split(os.pathsep) if e]
    entries += [d for d in plugin_module_paths() if d not in entries]
    if entries:
        env["PYTHONPATH"] = os.pathsep.join(entries)
    return env


def run_isolated(
    task: Task,
    estimator: str,
    options: dict[str, Any] | None = None,
    timeout: float | None = None,
    memory_limit: int | None = DEFAULT_MEMORY_LIMIT,
    stop: threading.Event | None = None,
    sandbox: bool = False,
    online_chunk: int | None = None,
) -> WorkerResult:
    """Run ``estimator`` (a registered name) on ``task`` in a fresh process.

    ``timeout`` (s) and ``memory_limit`` (bytes) bound the worker; when ``stop`` is set
    (the runner's Ctrl-C), the worker is killed within about 0.05 s and the result has
    status ``"interrupted"``; ``sandbox`` as in the module docstring (hidden runs);
    ``online_chunk``: run it online, causally, in chunks of that many samples
    (:func:`roadbench.bench.running.online.causal_estimate`). Returns a :class:`WorkerResult`."""
    if stop is not None and stop.is_set():
        return WorkerResult("interrupted", error="interrupted before it started")
    with tempfile.TemporaryDirectory(prefix="roadbench-worker-") as tmp:
        tmp = Path(tmp)
        (tmp / "task.pkl").write_bytes(pickle.dumps(task, protocol=pickle.HIGHEST_PROTOCOL))
        (tmp / "job.json").write_text(json.dumps({
            "estimator": estimator, "options": options or {}, "memory_limit": memory_limit,
            "online_chunk": online_chunk,
            # a forked child sets these itself (a fresh worker has them in its environment)
            "env": {"HOME": str(tmp), "TMPDIR": str(tmp),
                    "NUMBA_CACHE_DIR": str(tmp / "numba-cache")} if sandbox else {},
        }))
        log = tmp / "output.log"
        log.touch()
        t0 = time.perf_counter()
        child = _start(tmp, log, sandbox)
        try:
            while True:
                code = child.wait(_POLL_S)
                if code is not None:
                    break
                if stop is not None and stop.is_set():
                    child.kill()
                    return WorkerResult("interrupted", error="interrupted (SIGINT/SIGTERM)",
                                        wall_s=time.perf_counter() - t0)
                if timeout is not None and time.perf_counter() - t0 > timeout:
                    child.kill()
                    return WorkerResult("timeout", error=f"exceeded the {timeout:g} s "
                                        "timeout", wall_s=time.perf_counter() - t0,
                                        log_tail=_tail(log))
        finally:
            child.kill()
        return _collect(tmp, code, log)


def _start(tmp: Path, log: Path, sandbox: bool) -> Any:
    """Start the worker for the task in ``tmp``: forked from this thread's server inside
    :func:`roadbench.bench.running.forkserver.serving`, else (or if the server fails) a fresh
    interpreter. Returns a handle with ``wait(timeout) -> exit code | None`` and
    ``kill()``."""
    from roadbench.bench.running import forkserver

    session = forkserver.current_session()
    if session is not None:
        try:
            server = session.server(_server_key(sandbox), lambda: _start_server(sandbox))
            _hand_over(tmp, sandbox)
            return server.start(tmp)
        except OSError:
            pass  # a fresh interpreter for this estimate
    env = _child_env(tmp, sandbox)
    prefix = _sandbox_prefix(sandbox)
    _hand_over(tmp, sandbox)
    with open(log, "wb") as out:
        proc = subprocess.Popen(
            [*prefix, sys.executable, "-m", "roadbench.bench.running.child", str(tmp)],
            cwd=tmp, env=env, stdin=subprocess.DEVNULL, stdout=out, stderr=out,
            start_new_session=True,
        )
    return _ProcessChild(proc)


def _server_key(sandbox: bool) -> tuple:
    """What a server's state depends on: a thread reuses its server only for the same."""
    return (sandbox, tuple(sorted(worker_env().items())))


def _start_server(sandbox: bool) -> Any:
    from roadbench.bench.running.forkserver import ForkServer

    home = Path(tempfile.mkdtemp(prefix="roadbench-forkserver-"))
    try:
        env = _child_env(home, sandbox)
        prefix = _sandbox_prefix(sandbox)
        _hand_over(home, sandbox)
        return ForkServer(env, prefix, home, sandbox)
    except BaseException:
        shutil.rmtree(home, ignore_errors=True)
        raise


class _ProcessChild:
    """:func:`_start`'s handle of a fresh interpreter."""

    def __init__(self, proc: subprocess.Popen):
        self.proc = proc

    def wait(self, timeout: float) -> int | None:
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return None

    def kill(self) -> None:
        _kill(self.proc)


def _kill(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            proc.kill()
        proc.wait()
    else:  # the group may still hold children the estimator started
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass


def _collect(tmp: Path, code: int, log: Path) -> WorkerResult:
    result_file = tmp / "result.json"
    tail = _tail(log)
    if not result_file.exists():
        if code < 0:
            try:
                name = signal.Signals(-code).name
            except ValueError:
                name = str(-code)
            why = f"worker killed by signal {name}"
            if name == "SIGKILL":
                why += " (out of memory?)"
        else:
            why = f"worker exited with code {code} without a result"
        return WorkerResult("failed", error=why + (f"; last output: {tail}" if tail else ""),
                            log_tail=tail)
    try:
        res = json.loads(result_file.read_text())
    except ValueError:
        return WorkerResult("failed", error="worker wrote an unreadable result", log_tail=tail)
    if res.get("status") != "ok":
        return WorkerResult("failed", error=str(res.get("error", "unknown error"))[:2000],
                            wall_s=res.get("wall_s", float("nan")),
                            cpu_s=res.get("cpu_s", float("nan")), log_tail=tail)
    try:
        with np.load(tmp / "arrays.npz", allow_pickle=False) as arr:
            profile = arr["profile"]
            states = arr["states"] if "states" in arr.files else None
    except (OSError, ValueError, KeyError) as exc:
        return WorkerResult("failed", error=f"worker wrote unreadable arrays: {exc}")
    est = Estimate(profile=profile, parameters=res.get("parameters", {}), states=states,
                   info=res.get("info", {}))
    return WorkerResult("ok", estimate=est, wall_s=res["wall_s"], cpu_s=res["cpu_s"],
                        log_tail=tail, meta={"pid": res.get("pid")})
