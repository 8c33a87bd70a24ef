"""The trust boundary of a hidden run: every estimate in a bubblewrap sandbox.

The trusted process (the runner, which holds the key and every ``Truth``) never imports
a plugin and never touches a path a sandboxed process can write. It starts, per thread,
one server under ``bwrap`` (:mod:`roadbench.bench.running.cell`): new user, pid, network, IPC,
UTS and cgroup namespaces, ``--die-with-parent``, a read-only view of only the system
directories, the Python installation, the import roots of roadbench and of the plugins
and a verified read-only copy of roadbench's compiled kernels; a private size-capped
tmpfs as ``/tmp`` (and ``HOME``). When the trusted side is root, bwrap builds the view
as root (so an interpreter under ``/root`` can be shown) and the server inside it then
runs, through ``setpriv``, as the unprivileged ``ROADBENCH_WORKER_USER`` (default
``nobody``) with no capability left, so the sandbox is not the owner of root's files
either; otherwise bwrap makes a user namespace of its own. Each estimate is a further
cell inside it, in new namespaces of its own (:mod:`roadbench.bench.running.cell`).

The task goes in over the server's stdin and the answer comes back over its stdout, both
pipes this process owns, as length-prefixed frames it reads with a cap computed from
the task and parses without pickle (:mod:`roadbench.bench.running.wire`). Wall time is this
process's clock; CPU time is the kernel's account of the server's reaped children
(``/proc/<server>/stat`` ``cutime + cstime``, which holds the estimate and everything it
started), never a number the estimate reports. A failed row's error is one of the fixed
:data:`ERRORS`. See docs/security.md.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import select
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

from roadbench.bench.running import wire
from roadbench.bench.running.discovery import DiscoveredEstimator, parse_listing
from roadbench.bench.running.estimator import Estimate
from roadbench.bench.running.view import (
    INSTALL_HINT,
    SANDBOX_PATH,
    check_outside_view,
    plugin_sources,
    require_bwrap,
    sandbox_path,
    system_binds,
    view,
)

if TYPE_CHECKING:
    from roadbench.bench.running.worker import WorkerResult
    from roadbench.scenarios.task import Task

__all__ = ["Sandbox", "sandboxing", "require_bwrap", "view", "ERRORS", "INSTALL_HINT",
           "check_outside_view", "plugin_sources", "SANDBOX_PATH",
           "sandbox_path", "system_binds"]

#: The only error texts a hidden row can carry (worker text never reaches a row).
ERRORS = {
    "timeout": "timeout: exceeded the run's --timeout",
    "exception": "failed: the estimator raised an exception",
    "memory": "failed: the estimator exceeded its memory limit",
    "exit": "failed: the estimator exited",
    "setup": "failed: the estimate's sandbox could not be set up",
    "crash": "failed: the estimate ended without an answer (crash or signal)",
    "oversized": "failed: the answer exceeded its size cap",
    "malformed": "failed: the answer was malformed",
    "invalid": "invalid: the estimate breaks the contract (shape, finiteness, parameters)",
    "sandbox": "failed: the sandbox server failed",
}
#: Set (to anything) to let the sandbox's stderr through to this terminal: the server's
#: and the estimates' tracebacks, for debugging a plugin or the sandbox itself.
DEBUG = "ROADBENCH_SANDBOX_DEBUG"
#: Where the kernel cache copy appears in the sandbox.
KERNEL_DIR = "/run/roadbench-kernels"
_START_TIMEOUT_S = 180.0
_KILL_WAIT_S = 10.0
_POLL_S = 0.05
_TMPFS_BYTES = 256 << 20
_DISCOVERY_CAP = 1 << 18


class _Kernels:
    """A private copy of roadbench's compiled numba kernels, laid out as numba's
    ``NUMBA_CACHE_DIR`` locator expects, with the SHA-256 of every file (the server
    checks them before numba reads one)."""

    def __init__(self) -> None:
        from roadbench.estimation import _kernels

        src = Path(_kernels.__file__).resolve().parent
        self.dir = Path(tempfile.mkdtemp(prefix="roadbench-kernels-"))
        self.manifest: dict[str, str] = {}
        # numba.core.caching._CacheLocator.get_suitable_cache_subpath
        sub = f"{src.name}_{hashlib.sha1(str(src).encode()).hexdigest()}"
        (self.dir / sub).mkdir()
        for pattern in _kernels.CACHE_FILES:
            for f in sorted((src / "__pycache__").glob(pattern)):
                data = f.read_bytes()
                (self.dir / sub / f.name).write_bytes(data)
                os.chmod(self.dir / sub / f.name, 0o644)
                self.manifest[f"{sub}/{f.name}"] = hashlib.sha256(data).hexdigest()
        os.chmod(self.dir / sub, 0o755)
        os.chmod(self.dir, 0o755)  # root-owned, writable by nobody else

    def close(self) -> None:
        shutil.rmtree(self.dir, ignore_errors=True)


def _env(manifest: dict[str, str], binds: list[str] | None = None) -> dict[str, str]:
    """The sandbox server's whole environment (bwrap ``--clearenv``): no ``ROADBENCH_*``
    but the plugin selection, no key, no host paths but the import path and the view's
    directories under ``/tmp`` (``binds``), which each cell binds again over its own
    ``/tmp`` (:data:`roadbench.bench.running.cell.VIEW_ENV`)."""
    from roadbench.bench.running.worker import SINGLE_THREAD_ENV

    env = {"PATH": "/usr/local/bin:/usr/bin:/bin", "HOME": "/tmp", "TMPDIR": "/tmp",
           "LANG": "C.UTF-8", "PYTHONDONTWRITEBYTECODE": "1", **SINGLE_THREAD_ENV,
           # no purging thread in pyarrow's jemalloc (pandas imports it): the server
           # stays one thread, which its clone(2) of each cell needs (cell._spawn)
           "JE_ARROW_MALLOC_CONF": "background_thread:false",
           "NUMBA_CACHE_DIR": KERNEL_DIR, "ROADBENCH_KERNEL_MANIFEST": json.dumps(manifest),
           "ROADBENCH_SANDBOX_VIEW": json.dumps(
               [b for b in binds or [] if Path(b).is_relative_to("/tmp")])}
    for k in ("ROADBENCH_PLUGINS", "ROADBENCH_PLUGIN_MODULES", DEBUG):
        if k in os.environ:
            env[k] = os.environ[k]
    for k, v in os.environ.items():
        if k.startswith("NUMBA_") and k != "NUMBA_CACHE_DIR":
            env[k] = v
    entries = [*sandbox_path(), *(os.path.abspath(e) for e in os.environ.get(
        "PYTHONPATH", "").split(os.pathsep) if e)]
    if os.environ.get("ROADBENCH_PLUGIN_MODULES", "").strip():
        entries.append(os.getcwd())  # where an unpackaged plugin module is looked for
    if entries:
        env["PYTHONPATH"] = os.pathsep.join(dict.fromkeys(entries))
    return env


def _command(bwrap: str, kernels: _Kernels, info_fd: int) -> list[str]:
    from roadbench.bench.running.worker import sandbox_user

    user = sandbox_user()  # root: bwrap builds the view as root, then drops (below)
    spaces = ["--unshare-user"] if user is None else []
    cmd = [bwrap, *spaces, "--unshare-pid", "--unshare-net", "--unshare-ipc",
           "--unshare-uts", "--unshare-cgroup-try", "--die-with-parent",
           "--new-session", "--as-pid-1", "--clearenv", "--ro-bind", "/usr", "/usr"]
    cmd += system_binds()
    cmd += ["--proc", "/proc", "--dev", "/dev", "--perms", "1777", "--size",
            str(_TMPFS_BYTES), "--tmpfs", "/tmp", "--perms", "1777", "--size",
            str(16 << 20), "--tmpfs", "/dev/shm"]
    binds = view()
    exe = Path(sys.executable).absolute()
    if not any(exe.is_relative_to(p) for p in binds):
        binds.append(str(exe))
    made: set[str] = set()
    for p in binds:  # traversable parents (bwrap makes them 0700 as root otherwise)
        for parent in reversed(Path(p).parents[:-1]):
            if str(parent) not in made and str(parent) != "/tmp" and not \
                    str(parent).startswith("/usr/"):
                made.add(str(parent))
                cmd += ["--perms", "0755", "--dir", str(parent)]
        cmd += ["--ro-bind", p, p]
    cmd += ["--perms", "0755", "--dir", str(Path(KERNEL_DIR).parent),
            "--ro-bind", str(kernels.dir), KERNEL_DIR, "--remount-ro", "/dev",
            "--remount-ro", "/"]
    for k, v in _env(kernels.manifest, binds).items():
        cmd += ["--setenv", k, v]
    cmd += ["--chdir", "/tmp", "--info-fd", str(info_fd), "--"]
    if user is not None:  # the server as the unprivileged user, no capability at all
        cmd += [_setpriv(), f"--reuid={user[0]}", f"--regid={user[1]}", "--clear-groups",
                "--no-new-privs", "--inh-caps=-all", "--bounding-set=-all", "--"]
    cmd += [str(exe), "-m", "roadbench.bench.running.cell"]
    return cmd


def _setpriv() -> str:
    """util-linux's ``setpriv`` as the sandbox sees it (``/usr`` is in its view)."""
    from roadbench.bench.running.worker import SandboxError

    for p in ("/usr/bin/setpriv", "/usr/sbin/setpriv"):
        if os.path.exists(p):
            return p
    raise SandboxError("a hidden run as root drops the sandbox to an unprivileged user "
                       "with util-linux's setpriv (/usr/bin/setpriv), which is not installed")


def _widen(fd: int) -> None:
    """Make the pipe ``fd`` hold a whole task (8 MiB, or the unprivileged maximum,
    ``/proc/sys/fs/pipe-max-size``): a task is written in one call, not in as many
    wake-ups of the server as 64 KiB go into it."""
    import fcntl

    for size in (8 << 20, 1 << 20):
        try:
            fcntl.fcntl(fd, fcntl.F_SETPIPE_SZ, size)
            return
        except OSError:
            continue


class _Server:
    """One sandbox server (see the module docstring), used by one thread at a time."""

    def __init__(self, command: Any) -> None:
        info_r, info_w = os.pipe()
        try:
            self.proc = subprocess.Popen(
                command(info_w), stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                stderr=None if os.environ.get(DEBUG) else subprocess.DEVNULL,
                pass_fds=(info_w,), start_new_session=True)
        finally:
            os.close(info_w)
        self._buf = bytearray()
        self.broken = False
        for pipe in (self.proc.stdin, self.proc.stdout):  # a task in one write, if it fits
            _widen(pipe.fileno())
        try:
            info = self._read_info(info_r)
            self.pid = int(info["child-pid"])
            if self._frame(_START_TIMEOUT_S, 16) != b"R":
                raise OSError("the sandbox server did not start")
        except BaseException:
            self.close(kill=True)
            raise
        finally:
            os.close(info_r)

    def _read_info(self, fd: int) -> dict:
        data = b""
        deadline = time.monotonic() + _START_TIMEOUT_S
        while b"}" not in data:
            ready, _, _ = select.select([fd], [], [], max(0.0, deadline - time.monotonic()))
            chunk = os.read(fd, 4096) if ready else b""
            if not chunk or len(data) > 4096:
                raise OSError("bwrap did not start the sandbox (is it allowed to create "
                              "user namespaces here?)")
            data += chunk
        return json.loads(data[:data.index(b"}") + 1])

    def _frame(self, timeout: float | None, cap: int) -> bytes | None:
        """The next frame of at most ``cap`` bytes, or None if none within ``timeout``;
        ``EOFError`` if the server went, :class:`~roadbench.bench.running.wire.WireError` if a
        frame breaks the cap (the server is then unusable)."""
        fd = self.proc.stdout.fileno()
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            if len(self._buf) >= 8:
                (n,) = struct.unpack(">Q", self._buf[:8])
                if n > cap:
                    self.broken = True
                    raise wire.WireError("frame over its cap")
                if len(self._buf) >= 8 + n:
                    frame = bytes(self._buf[8:8 + n])
                    del self._buf[:8 + n]
                    return frame
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            ready, _, _ = select.select([fd], [], [], left)
            if not ready:
                return None
            chunk = os.read(fd, 1 << 20)
            if not chunk:
                self.broken = True
                raise EOFError("the sandbox server exited")
            self._buf += chunk

    def children_cpu(self) -> float:
        """CPU seconds of the server's reaped children, by the kernel's account."""
        with open(f"/proc/{self.pid}/stat", "rb") as fh:
            fields = fh.read().rsplit(b")", 1)[1].split()
        return (int(fields[13]) + int(fields[14])) / os.sysconf("SC_CLK_TCK")

    def request(self, payload: bytes, cap: int, timeout: float | None,
                stop: threading.Event | None) -> tuple[str, bytes, float, float]:
        """Send one request; ``(outcome, answer, wall_s, cpu_s)``: outcome ``answer``,
        ``none``, ``oversized``, ``timeout``, ``interrupted`` or ``sandbox``."""
        cpu0 = self.children_cpu()
        t0 = time.perf_counter()
        try:
            wire.write_frame(self.proc.stdin.fileno(), payload)
        except OSError:
            self.broken = True
            return "sandbox", b"", 0.0, 0.0
        outcome, answer, killed = "none", b"", False
        try:
            while True:
                frame = self._frame(_POLL_S, cap + 16)
                if frame is None:
                    late = timeout is not None and time.perf_counter() - t0 > timeout
                    halt = stop is not None and stop.is_set()
                    if (late or halt) and not killed:
                        outcome, killed = ("timeout" if late else "interrupted"), True
                        kill_at = time.monotonic()
                        wire.write_frame(self.proc.stdin.fileno(), b"K")
                    if killed and time.monotonic() - kill_at > _KILL_WAIT_S:
                        raise EOFError("the sandbox server did not end the estimate")
                    continue
                if frame[:1] == b"X":
                    break
                if not killed:
                    outcome = {b"A": "answer", b"O": "oversized"}.get(frame[:1], "none")
                    answer = frame[1:]
        except (EOFError, OSError, wire.WireError):
            self.close(kill=True)
            return outcome if killed else "sandbox", b"", time.perf_counter() - t0, 0.0
        wall = time.perf_counter() - t0
        return outcome, answer, wall, self.children_cpu() - cpu0

    def close(self, kill: bool = False) -> None:
        self.broken = True
        with contextlib.suppress(OSError, ValueError):
            self.proc.stdin.close()
        if kill:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(self.proc.pid, signal.SIGKILL)
        try:
            self.proc.wait(timeout=1.0 if kill else 10.0)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()
        with contextlib.suppress(OSError, ValueError):
            self.proc.stdout.close()


class Sandbox:
    """The sandbox of one hidden run: per-thread servers, the kernel copy. Use through
    :func:`sandboxing`."""

    def __init__(self) -> None:
        self.bwrap = require_bwrap()
        self.kernels = _Kernels()
        self._lock = threading.Lock()
        self._servers: dict[int, _Server] = {}
        self._sources: dict[str, tuple[str, str]] | None = None

    def _server(self) -> _Server:
        tid = threading.get_ident()
        with self._lock:
            srv = self._servers.get(tid)
        if srv is None or srv.broken or srv.proc.poll() is not None:
            if srv is not None:
                srv.close(kill=True)
            srv = _Server(lambda fd: _command(self.bwrap, self.kernels, fd))
            with self._lock:
                self._servers[tid] = srv
        return srv

    def discover(self) -> dict[str, DiscoveredEstimator]:
        """Every registered estimator, listed plugin by plugin (:func:`plugin_sources`),
        each in a sandboxed cell that imported that plugin alone (this process never
        does): validated names, versions, descriptions. A plugin whose listing fails lists
        nothing; a name two plugins claim raises
        :class:`~roadbench.bench.running.worker.SandboxError`, as does a server that cannot
        start."""
        from roadbench.bench.running.worker import SandboxError

        found: dict[str, DiscoveredEstimator] = {}
        try:
            srv = self._server()
        except (OSError, EOFError, wire.WireError):
            raise SandboxError("the sandbox server could not start") from None
        for source in plugin_sources():
            for e in self._list(srv, source):
                if e.name in found:
                    raise SandboxError(f"estimator name {e.name!r} is registered twice: by "
                                       f"{found[e.name].source[1]} and by {source[1]}")
                found[e.name] = e
            if srv.broken:
                srv = self._server()
        self._sources = {n: e.source for n, e in found.items()}
        return found

    def _list(self, srv: _Server, source: tuple[str, str]) -> list[DiscoveredEstimator]:
        """The estimators the plugin ``source`` registers, listed in a cell of ``srv``."""
        out, answer, _, _ = srv.request(
            wire.pack({"op": "discover", "source": list(source),
                       "answer_cap": _DISCOVERY_CAP, "limits": {
                           "tmpfs_bytes": 16 << 20, "cpu_s": 120, "memory_bytes": 4 << 30}}),
            _DISCOVERY_CAP, 120.0, None)
        return parse_listing(out, answer, source)

    def estimate(self, task: Task, estimator: str, options: dict[str, Any] | None = None,
                 timeout: float | None = None, memory_limit: int | None = None,
                 stop: threading.Event | None = None,
                 online_chunk: int | None = None) -> WorkerResult:
        """Run ``estimator`` on ``task`` in a fresh cell of this thread's server: a
        :class:`~roadbench.bench.running.worker.WorkerResult` whose times this process measured
        and whose error is one of :data:`ERRORS`."""
        from roadbench.bench.running.worker import WorkerResult

        if stop is not None and stop.is_set():
            return WorkerResult("interrupted", error="interrupted before it started")
        n = task.n_samples
        limits = {"memory_bytes": memory_limit, "tmpfs_bytes": _TMPFS_BYTES,
                  "cpu_s": None if timeout is None else int(timeout) + 5}
        if self._sources is None:
            self.discover()
        source = self._sources.get(estimator)
        if source is None:
            return WorkerResult("failed", error=ERRORS["setup"])
        payload = wire.encode_task(task, {
            "op": "estimate", "estimator": estimator, "source": list(source),
            "options": options or {},
            "online_chunk": online_chunk, "limits": limits,
            "answer_cap": wire.answer_cap(n)})
        try:
            srv = self._server()
        except (OSError, EOFError, wire.WireError):
            return WorkerResult("failed", error=ERRORS["sandbox"])
        out, answer, wall, cpu = srv.request(payload, wire.answer_cap(n), timeout, stop)
        if out == "interrupted":
            return WorkerResult("interrupted", error="interrupted (SIGINT/SIGTERM)")
        if out in ("timeout", "oversized", "sandbox"):
            return WorkerResult("timeout" if out == "timeout" else "failed",
                                error=ERRORS[out], wall_s=wall, cpu_s=cpu)
        if out != "answer":
            return WorkerResult("failed", error=ERRORS["crash"], wall_s=wall, cpu_s=cpu)
        header: dict = {}
        if len(answer) < 4096:  # an error report is a small header without arrays
            with contextlib.suppress(wire.WireError):
                header = wire.unpack(answer)[0]
        if header.get("status") == "error":
            cat = header.get("category")
            return WorkerResult("failed", error=ERRORS.get(cat, ERRORS["exception"])
                                if cat in ("exception", "memory", "exit", "setup")
                                else ERRORS["exception"], wall_s=wall, cpu_s=cpu)
        try:
            profile, params, states = wire.decode_answer(answer, n, tuple(task.unknowns))
        except wire.WireError:
            return WorkerResult("failed", error=ERRORS["malformed"], wall_s=wall,
                                cpu_s=cpu)
        return WorkerResult("ok", estimate=Estimate(profile=profile, parameters=params,
                                                    states=states),
                            wall_s=wall, cpu_s=cpu)

    def close(self) -> None:
        with self._lock:
            servers, self._servers = list(self._servers.values()), {}
        for srv in servers:
            srv.close()
        self.kernels.close()


@contextlib.contextmanager
def sandboxing() -> Iterator[Sandbox]:
    """A :class:`Sandbox` for the block; its servers and kernel copy end with it."""
    box = Sandbox()
    try:
        yield box
    finally:
        box.close()
