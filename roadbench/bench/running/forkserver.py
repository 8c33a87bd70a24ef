"""A pre-imported worker server that forks one child process per estimate.

Each estimate still runs in a process of its own, sent only the public task
(:mod:`roadbench.bench.running.worker`), but that process is forked from a server which has
already imported numpy, scipy, pandas and the plugins and loaded roadbench's compiled
kernels, instead of being a fresh interpreter that imports them again: that start-up
cost about 1.2 CPU-s per estimate here (measured), more than most estimates themselves.

What the server is, and why it keeps the isolation:

- a fresh ``exec``\\ ed interpreter, started exactly like a worker (the worker's
  environment, the sandbox user in a hidden run): it never held anything of the parent,
  no truth, no key. It reads task *directory names* only; the child it forks for a task
  loads that task itself.
- a child inherits the server's memory copy-on-write: whatever an estimate changes in its
  process (a module global, a monkeypatch) dies with it, and the next child starts from
  the server's state again. The server makes itself undumpable
  (``prctl(PR_SET_DUMPABLE, 0)``, inherited by its children), so no child can ptrace or
  read the memory of the server or of another child; in a hidden run the compiled
  kernels are loaded before the first fork and the children never read or write a numba
  cache file, and the plugins are imported in each child, not in the server (nothing on
  disk is shared between estimates).
- it dies with the thread that started it (``PR_SET_PDEATHSIG``) and when its pipe closes.

Protocol, one line each way: parent → server ``<task directory>``; server → parent
``pid <n>`` after the fork, then ``exit <code>`` when the child has ended (negative: the
signal that killed it). The child leads its own session, so the parent kills it and
anything it started with ``killpg``.

Servers exist only inside :func:`serving` (the runner, ``roadbench paper`` and the online
track enter it around their thread pools): one per thread, for that block only, so a
plugin edited between two runs of one Python session is imported afresh. Outside it, and
with ``ROADBENCH_FORKSERVER=0`` or without ``os.fork``, every estimate gets a fresh
interpreter as before. A server that cannot start or stops answering is replaced by a
fresh interpreter for that estimate.
"""

from __future__ import annotations

import contextlib
import os
import select
import shutil
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

__all__ = ["serving", "enabled", "ForkServer", "make_undumpable"]

#: How long a server may take to import everything and report ready, s.
_START_TIMEOUT_S = 120.0
#: How long a fork may take to report the child's pid, s.
_FORK_TIMEOUT_S = 30.0


def make_undumpable() -> None:
    """``prctl(PR_SET_DUMPABLE, 0)``: no other process of this user (and none of another)
    may read this process's memory, environment or file descriptors through ``/proc`` or
    ptrace; inherited by ``fork``. Linux only; elsewhere a no-op (README "Security
    model")."""
    _prctl(4, 0)  # PR_SET_DUMPABLE


def _prctl(option: int, value: int) -> None:
    import ctypes
    import ctypes.util

    if not sys.platform.startswith("linux"):
        return
    libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    if libc.prctl(option, value, 0, 0, 0) != 0:
        raise OSError(ctypes.get_errno(), f"prctl({option}, {value}) failed")


def enabled() -> bool:
    """Whether estimates may be forked from a server here (``os.fork`` exists and
    ``ROADBENCH_FORKSERVER`` is not ``0``)."""
    return hasattr(os, "fork") and os.environ.get("ROADBENCH_FORKSERVER", "1") != "0"


class ForkServer:
    """One server process (see the module docstring), used by one thread at a time,
    started in ``home`` (a private directory the caller made and handed to the sandbox
    user; removed by :meth:`close`) with ``env`` and the command ``prefix``."""

    def __init__(self, env: dict[str, str], prefix: list[str], home: Path, sandbox: bool):
        self.home = home
        self._buf = b""
        self.broken = False
        log = open(home / "server.log", "wb")  # noqa: SIM115 - the server's own output
        try:
            self.proc = subprocess.Popen(
                [*prefix, sys.executable, "-m", "roadbench.bench.running.forkserver",
                 *(["--sandbox"] if sandbox else [])],
                cwd=home, env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                stderr=log, start_new_session=True,
            )
        finally:
            log.close()
        if self._readline(_START_TIMEOUT_S) != "ready":
            from roadbench.bench.running.child import _tail

            tail = _tail(home / "server.log") or "no output"
            self.close(kill=True)
            raise OSError(f"the worker server did not start: {tail}")

    def _readline(self, timeout: float | None) -> str | None:
        """The next line from the server, or None if none came within ``timeout``;
        raises ``EOFError`` when the server has gone."""
        fd = self.proc.stdout.fileno()
        while b"\n" not in self._buf:
            ready, _, _ = select.select([fd], [], [], timeout)
            if not ready:
                return None
            chunk = os.read(fd, 4096)
            if not chunk:
                self.broken = True
                raise EOFError("the worker server exited")
            self._buf += chunk
        line, self._buf = self._buf.split(b"\n", 1)
        return line.decode()

    def start(self, task_dir: Path) -> ForkedChild:
        """Fork a child for the task in ``task_dir``; raises ``OSError``/``EOFError`` if
        the server fails (the caller falls back to a fresh interpreter)."""
        try:
            self.proc.stdin.write(f"{task_dir}\n".encode())
            self.proc.stdin.flush()
            line = self._readline(_FORK_TIMEOUT_S)
        except (BrokenPipeError, EOFError, ValueError) as exc:
            self.broken = True
            raise OSError(f"the worker server failed: {exc}") from None
        if line is None or not line.startswith("pid "):
            self.broken = True
            self.close(kill=True)
            raise OSError(f"the worker server did not fork ({line!r})")
        return ForkedChild(self, int(line.split()[1]))

    def close(self, kill: bool = False) -> None:
        """End the server: it exits when its current child has (``kill``: at once)."""
        with contextlib.suppress(OSError, ValueError):
            self.proc.stdin.close()
        if kill:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(self.proc.pid, signal.SIGKILL)
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.proc.wait(timeout=5.0 if not kill else 1.0)
        with contextlib.suppress(OSError, ValueError):
            self.proc.stdout.close()
        shutil.rmtree(self.home, ignore_errors=True)


class ForkedChild:
    """The handle of a forked estimate: ``wait`` for its exit code, ``kill`` it."""

    def __init__(self, server: ForkServer, pid: int):
        self.server, self.pid = server, pid
        self.code: int | None = None

    def wait(self, timeout: float) -> int | None:
        """The child's exit code (negative: a signal), or None if still running."""
        if self.code is None:
            try:
                line = self.server._readline(timeout)
            except EOFError:
                self.code = -int(signal.SIGKILL)  # the server went: its child with it
                return self.code
            if line is not None:
                self.code = int(line.split()[1]) if line.startswith("exit ") else 1
        return self.code

    def kill(self) -> None:
        """Kill the child's session (the child and anything it started) and wait until
        the server has reaped it, so the protocol stays in step."""
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.pid, signal.SIGKILL)
        if self.code is None:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(self.pid, signal.SIGKILL)  # killed before its setsid()
            if self.wait(10.0) is None:
                self.server.broken = True
                self.server.close(kill=True)


class _Session:
    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.servers: dict[tuple[int, tuple], ForkServer] = {}

    def server(self, key: tuple, start) -> ForkServer:
        """This thread's server for ``key`` (started with ``start()`` if it has none or
        its server broke)."""
        slot = (threading.get_ident(), key)
        with self.lock:
            srv = self.servers.get(slot)
        if srv is None or srv.broken or srv.proc.poll() is not None:
            if srv is not None:
                srv.close(kill=True)
            srv = start()
            with self.lock:
                self.servers[slot] = srv
        return srv

    def close(self) -> None:
        with self.lock:
            servers, self.servers = list(self.servers.values()), {}
        for srv in servers:
            srv.close()


_sessions: list[_Session] = []


@contextlib.contextmanager
def serving() -> Iterator[None]:
    """Within this block, estimates run by :func:`roadbench.bench.running.worker.run_isolated`
    in any thread of this process are forked from per-thread servers (module
    docstring); the servers end with the block."""
    session = _Session()
    _sessions.append(session)
    try:
        yield
    finally:
        _sessions.remove(session)
        session.close()


def current_session() -> _Session | None:
    """The innermost active :func:`serving` block, or None (and None if disabled)."""
    return _sessions[-1] if _sessions and enabled() else None


# ------------------------------------------------------------------------------ server
def _preload(sandbox: bool) -> None:
    """Import what estimates need and load the compiled kernels, once, in the server.

    In a hidden run (``sandbox``) the plugins are *not* imported here but in each child:
    what a plugin sets up at import (a numba cache of its own functions, a file under
    HOME) is then bound to that child's private directory, never to one shared by the
    estimates this server forks."""
    import numpy  # noqa: F401
    import pandas  # noqa: F401  (a Task's measurements are DataFrames)
    import scipy.linalg  # noqa: F401
    import scipy.optimize  # noqa: F401
    import scipy.signal  # noqa: F401

    import roadbench.bench.running.causal  # noqa: F401
    import roadbench.estimation.engine  # noqa: F401
    import roadbench.estimation.objectives  # noqa: F401
    import roadbench.estimation.optimize  # noqa: F401
    import roadbench.estimation.reconstruction  # noqa: F401
    import roadbench.scenarios.task  # noqa: F401
    from roadbench.bench.running.plugins import estimators
    from roadbench.estimation import _kernels

    if not sandbox:
        with contextlib.suppress(Exception):  # a broken plugin: each child reports it
            estimators()
    _kernels.preload(freeze=sandbox)


def _run_child(task_dir: Path, proto: tuple[int, int]) -> None:
    """In the forked child: become a worker for ``task_dir`` and never return."""
    code = 1
    try:
        os.setsid()
        for fd in proto:
            os.close(fd)
        os.chdir(task_dir)
        null = os.open(os.devnull, os.O_RDONLY)
        log = os.open(task_dir / "output.log", os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o600)
        os.dup2(null, 0)
        os.dup2(log, 1)
        os.dup2(log, 2)
        os.close(null)
        os.close(log)
        from roadbench.bench.running.child import _child

        _child(task_dir)
        code = 0
    finally:
        with contextlib.suppress(Exception):
            sys.stdout.flush()
            sys.stderr.flush()
        os._exit(code)


def _serve(sandbox: bool) -> None:
    _prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG: die with the starting thread
    parent = os.getppid()
    if parent == 1:
        return
    make_undumpable()
    # the protocol on private descriptors; fd 0/1 become /dev/null and the log, so that
    # what a plugin prints at import cannot corrupt it
    proto_in, proto_out = os.dup(0), os.dup(1)
    null = os.open(os.devnull, os.O_RDONLY)
    os.dup2(null, 0)
    os.dup2(2, 1)
    os.close(null)
    _preload(sandbox)
    sys.stdout.flush()
    sys.stderr.flush()
    os.write(proto_out, b"ready\n")
    reader = os.fdopen(proto_in, "rb", buffering=0)
    buf = b""
    while True:
        while b"\n" not in buf:
            chunk = reader.read(4096)
            if not chunk:
                return  # the parent closed the pipe
            buf += chunk
        line, buf = buf.split(b"\n", 1)
        task_dir = Path(line.decode())
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:
            _run_child(task_dir, (proto_in, proto_out))
        os.write(proto_out, f"pid {pid}\n".encode())
        _, status = os.waitpid(pid, 0)
        os.write(proto_out, f"exit {os.waitstatus_to_exitcode(status)}\n".encode())


if __name__ == "__main__":
    _serve("--sandbox" in sys.argv[1:])
