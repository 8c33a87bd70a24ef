"""The estimate server that runs *inside* a hidden run's sandbox (``python -m
roadbench.bench.running.cell``, started by :mod:`roadbench.bench.running.sandbox` under bubblewrap).

It imports numpy, scipy and roadbench and loads roadbench's compiled kernels once, from
a read-only copy whose SHA-256 it checks first (``ROADBENCH_KERNEL_MANIFEST``); it is pid
1 of the sandbox and a subreaper. Each estimate runs in a *cell*, one ``clone(2)`` of the
server, pid 1 of new user, mount, pid, IPC, network and UTS namespaces (so every process
it starts, ``setsid`` or not, dies with it, and none can see, signal or ptrace another
estimate or the server). The cell mounts its own size-capped tmpfs on ``/tmp`` (its
``HOME``) and ``/dev/shm`` and its own ``/proc``, sets its rlimits, drops every
capability, keeps only its task and answer pipes (stdout, stderr: ``/dev/null``), imports
its one plugin (the server never does), and only then reads its one request (a frame,
:mod:`roadbench.bench.running.wire`), estimates, answers and exits. The server reads the answer
(capped at what the task allows), reaps the cell, and sends the trusted side the answer
in one frame, then the exit code.

Since a cell has nothing of its task before it arrives, the server makes the next cell
for the same plugin and limits while the current estimate runs. A cell's CPU time (its
import included) is reaped in the window of its own request alone. Nothing a plugin
writes reaches the trusted side but that one capped frame, parsed without pickle
(:func:`roadbench.bench.running.wire.decode_answer`).
"""

from __future__ import annotations

import contextlib
import ctypes
import fcntl
import functools
import gc
import hashlib
import json
import os
import platform
import resource
import select
import signal
import struct
import sys
from pathlib import Path

from roadbench.bench.running import wire

CLONE_NEWNS, CLONE_NEWUTS, CLONE_NEWIPC = 0x00020000, 0x04000000, 0x08000000
CLONE_NEWUSER, CLONE_NEWPID, CLONE_NEWNET = 0x10000000, 0x20000000, 0x40000000
MS_NOSUID, MS_NODEV, MS_NOEXEC, MS_REC, MS_PRIVATE = 2, 4, 8, 1 << 14, 1 << 18
# open_tree(2), move_mount(2): x86_64 and aarch64 share these numbers (asm-generic)
_SYS_OPEN_TREE, _SYS_MOVE_MOUNT, _AT_FDCWD, _AT_RECURSIVE = 428, 429, -100, 0x8000
_OPEN_TREE_CLONE, _OPEN_TREE_CLOEXEC, _MOVE_MOUNT_F_EMPTY_PATH = 1, 0o2000000, 4
#: clone(2): one call makes the estimate, pid 1 of its new namespaces
_SYS_CLONE = {"x86_64": 56, "aarch64": 220}.get(platform.machine())
_CELL_SPACES = (CLONE_NEWUSER | CLONE_NEWNS | CLONE_NEWPID | CLONE_NEWIPC | CLONE_NEWNET
                | CLONE_NEWUTS)
#: Fixed categories a cell may report for a failed estimate (never free text).
CATEGORIES = ("exception", "memory", "exit", "setup")
_REQUEST_CAP = 1 << 31
_DEBUG = "ROADBENCH_SANDBOX_DEBUG"  # roadbench.bench.running.sandbox.DEBUG
#: The view's read-only directories under ``/tmp`` (JSON list), bound again over the
#: cell's own ``/tmp`` (a plugin or an environment that lives under ``/tmp``).
VIEW_ENV = "ROADBENCH_SANDBOX_VIEW"
_libc = ctypes.CDLL(None, use_errno=True)



def _check(rc: int, what: str) -> None:
    if rc != 0:
        err = ctypes.get_errno()
        raise OSError(err, f"{what}: {os.strerror(err)}")


def _mount(src: str, target: str, fstype: str, flags: int, data: str) -> None:
    _check(_libc.mount(src.encode(), target.encode(), fstype.encode(), flags,
                       data.encode() if data else None), f"mount {target}")


def _open_tree(path: str) -> int:
    """A detached recursive clone of the mounts at ``path`` (``open_tree(2)``), an fd."""
    fd = _libc.syscall(_SYS_OPEN_TREE, _AT_FDCWD, path.encode(),
                       _OPEN_TREE_CLONE | _OPEN_TREE_CLOEXEC | _AT_RECURSIVE)
    if fd < 0:
        _check(-1, f"open_tree {path}")
    return fd


def _drop_capabilities() -> None:
    """capset(2) with empty effective, permitted and inheritable sets (header v3)."""
    class Header(ctypes.Structure):
        _fields_ = [("version", ctypes.c_uint32), ("pid", ctypes.c_int)]

    class Data(ctypes.Structure):
        _fields_ = [("effective", ctypes.c_uint32), ("permitted", ctypes.c_uint32),
                    ("inheritable", ctypes.c_uint32)]

    for cap in range(64):  # the bounding set first (needs CAP_SETPCAP, held until capset)
        _libc.prctl(24, cap, 0, 0, 0)  # PR_CAPBSET_DROP; EINVAL past the last cap
    data = (Data * 2)()
    _check(_libc.capset(ctypes.byref(Header(0x20080522, 0)), data), "capset")


def _verify_kernels() -> None:
    """Copy the read-only kernel cache (``NUMBA_CACHE_DIR``) into the server's private
    ``/tmp``, checking every file against the SHA-256 the trusted side recorded when it
    made the copy (``ROADBENCH_KERNEL_MANIFEST``), before numba reads any of them; exit on
    a mismatch. (numba only uses a cache directory it can write.)"""
    manifest = json.loads(os.environ.get("ROADBENCH_KERNEL_MANIFEST") or "{}")
    root = Path(os.environ.get("NUMBA_CACHE_DIR", "/nonexistent"))
    mine = Path("/tmp/roadbench-kernels")
    for rel, digest in manifest.items():
        data = (root / rel).read_bytes()
        if hashlib.sha256(data).hexdigest() != digest:
            raise SystemExit(f"kernel cache file {rel} does not match its manifest")
        (mine / rel).parent.mkdir(parents=True, exist_ok=True)
        (mine / rel).write_bytes(data)
    os.environ["NUMBA_CACHE_DIR"] = str(mine)


def _preload() -> None:
    import numpy  # noqa: F401
    import pandas  # noqa: F401
    import scipy.linalg  # noqa: F401
    import scipy.optimize  # noqa: F401
    import scipy.signal  # noqa: F401

    import roadbench.bench.running.causal  # noqa: F401
    import roadbench.bench.running.estimator  # noqa: F401
    import roadbench.bench.running.plugins  # noqa: F401  (the module, not the plugins)
    import roadbench.estimation.engine  # noqa: F401
    import roadbench.estimation.objectives  # noqa: F401
    import roadbench.estimation.optimize  # noqa: F401
    import roadbench.estimation.reconstruction  # noqa: F401
    import roadbench.scenarios.task  # noqa: F401
    from roadbench.estimation import _kernels

    _kernels.preload(freeze=True)


# ------------------------------------------------------------------------ the estimate
def _confine(limits: dict) -> None:
    """In the estimate (pid 1 of its namespaces): private mounts, rlimits, no caps. (It
    dies with the server: the server is pid 1 of the sandbox's pid namespace, and when a
    namespace's init ends the kernel kills every process in it, nested ones included.)"""
    _mount("none", "/", "", MS_REC | MS_PRIVATE, "")
    tmp = int(limits.get("tmpfs_bytes", 256 << 20))
    keep = [(p, _open_tree(p)) for p in json.loads(os.environ.get(VIEW_ENV) or "[]")
            if os.path.isdir(p)]
    _mount("tmpfs", "/tmp", "tmpfs", MS_NOSUID | MS_NODEV, f"size={tmp},mode=1777")
    for p, fd in keep:  # the read-only view under /tmp, again (a clone keeps its flags)
        os.makedirs(p, mode=0o755, exist_ok=True)
        _check(_libc.syscall(_SYS_MOVE_MOUNT, fd, b"", _AT_FDCWD, p.encode(),
                             _MOVE_MOUNT_F_EMPTY_PATH), f"move_mount {p}")
        os.close(fd)
    _mount("tmpfs", "/dev/shm", "tmpfs", MS_NOSUID | MS_NODEV | MS_NOEXEC,
           f"size={16 << 20},mode=1777")
    try:
        _mount("proc", "/proc", "proc", MS_NOSUID | MS_NODEV | MS_NOEXEC, "")
    except OSError:  # the kernel refused a new procfs: hide the server's instead
        _mount("tmpfs", "/proc", "tmpfs", MS_NOSUID | MS_NODEV | MS_NOEXEC, "size=4096")
    for name, value in (("RLIMIT_AS", limits.get("memory_bytes")),
                        ("RLIMIT_FSIZE", limits.get("file_bytes", 256 << 20)),
                        ("RLIMIT_NPROC", limits.get("processes", 256)),
                        ("RLIMIT_CPU", limits.get("cpu_s")),
                        ("RLIMIT_CORE", 0)):
        if value is not None:
            resource.setrlimit(getattr(resource, name), (int(value), int(value)))
    _drop_capabilities()
    os.environ.update(HOME="/tmp", TMPDIR="/tmp")
    os.chdir("/tmp")


def _load(source: list) -> None:
    """Import the plugin ``source`` (``[kind, name]``) alone and register its estimators:
    no other plugin's code runs in this cell."""
    kind, name = source
    os.environ["ROADBENCH_PLUGINS"] = name if kind == "entry_point" else "none"
    os.environ["ROADBENCH_PLUGIN_MODULES"] = name if kind == "module" else ""
    from roadbench.bench.running.plugins import estimators

    estimators()


def _estimate(request: dict, arrays: dict) -> bytes:
    """Run the request's estimator on its task: the answer payload (or a category)."""
    from roadbench.bench.running.estimator import Estimate
    from roadbench.bench.running.plugins import estimators, get_estimator, load_errors

    if request["op"] == "discover":
        from roadbench.bench.running.capabilities import requirements_of

        def needs(cls: type) -> dict | None:
            try:
                r = requirements_of(cls)
            except TypeError:
                return None  # an invalid declaration: the trusted side assumes none
            return {"channels": list(r.channels), "sensors": list(r.sensors),
                    "unknowns": list(r.unknowns)}

        found = [{"name": i.name, "version": i.version, "description": i.description,
                  "origin": i.origin, "requires": needs(i.cls)}
                 for i in estimators().values()]
        return wire.pack({"status": "ok", "estimators": found,
                          "errors": len(load_errors())})
    task = wire.decode_task(request, arrays)
    est = get_estimator(request["estimator"]).cls(**request.get("options", {}))
    if request.get("online_chunk"):
        from roadbench.bench.running.causal import causal_estimate

        out = causal_estimate(est, task, int(request["online_chunk"]))
    else:
        out = est.estimate(task)
    if not isinstance(out, Estimate):
        raise TypeError("not an Estimate")
    return wire.encode_answer(out.profile, out.parameters, out.states)


def _error(exc: BaseException, category: str) -> bytes:
    """The answer of a failed estimate: a fixed category, never the exception's text."""
    if isinstance(exc, MemoryError):
        category = "memory"
    elif isinstance(exc, SystemExit):
        category = "exit"
    elif os.environ.get(_DEBUG):
        import traceback

        traceback.print_exception(exc)
    return wire.pack({"status": "error", "category": category})


def _run_estimate(source: list, limits: dict, task_fd: int, answer_fd: int) -> None:
    """pid 1 of the cell's namespaces: confine, import the plugin, *then* read the task
    (the request frame) from ``task_fd``, estimate, write the answer to ``answer_fd``,
    exit. Before its task arrives this process has nothing of it to see."""
    category, payload = "setup", None
    try:
        _confine(limits)
        null = os.open(os.devnull, os.O_RDWR)
        for fd in (0, 1) if os.environ.get(_DEBUG) else (0, 1, 2):
            os.dup2(null, fd)
        _close_all_but(task_fd, answer_fd)
        category = "exception"
        _load(source)
    except BaseException as exc:  # noqa: BLE001 - a category, never the text
        payload = _error(exc, category)
    try:
        request = wire.read_frame(task_fd, _REQUEST_CAP)
    except BaseException:  # noqa: BLE001 - the server went or killed the request
        os._exit(0)
    os.close(task_fd)
    if payload is None:
        try:
            payload = _estimate(*wire.unpack(request, _REQUEST_CAP))
        except BaseException as exc:  # noqa: BLE001
            payload = _error(exc, "exception")
    del request
    with contextlib.suppress(OSError):
        data = memoryview(payload)  # raw: the server reads to the end
        while data:
            data = data[os.write(answer_fd, data):]
        os.close(answer_fd)
    os._exit(0)


def _close_all_but(*keep: int) -> None:
    """Close every descriptor above stderr but ``keep``."""
    low = 3
    for fd in sorted(keep):
        os.closerange(low, fd)
        low = fd + 1
    os.closerange(low, 1 << 16)


def _spawn() -> int:
    """The estimate's process in new namespaces (pid 1 in its own): one ``clone(2)``
    (x86_64, aarch64, this process of one thread), else ``unshare(2)`` in a first child
    that forks it and exits (this subreaper gets it). The pid here, 0 in the estimate."""
    sys.stdout.flush()
    if _SYS_CLONE is not None and len(os.listdir("/proc/self/task")) == 1:
        # no CLONE_VM: a copy of this process, as fork makes; only with no other thread,
        # whose locks (held at that instant) fork's handlers would otherwise reset
        pid = _libc.syscall(ctypes.c_long(_SYS_CLONE),
                            ctypes.c_ulong(_CELL_SPACES | signal.SIGCHLD),
                            ctypes.c_void_p(0), ctypes.c_void_p(0), ctypes.c_void_p(0),
                            ctypes.c_void_p(0))
        _check(0 if pid >= 0 else -1, "clone")
        if pid == 0:  # what os.fork's child hook would do for the one module that has one
            random = sys.modules.get("random")
            if random is not None:
                random.seed()
        return pid
    ctl_r, ctl_w = os.pipe()
    first = os.fork()
    if first == 0:
        code = 1
        try:
            os.close(ctl_r)
            _check(_libc.unshare(_CELL_SPACES), "unshare")
            pid = os.fork()
            if pid == 0:
                os.close(ctl_w)
                return 0
            os.write(ctl_w, f"{pid}\n".encode())
            code = 0
        finally:
            if os.getpid() != 1:
                os._exit(code)
    os.close(ctl_w)
    with os.fdopen(ctl_r, "rb") as fh:
        text = fh.read(64)
    os.waitpid(first, 0)
    try:
        return int(text.strip())
    except ValueError:
        raise OSError("the cell's namespaces could not be made") from None


def _map_ids(uid: int, gid: int) -> None:
    """In the estimate: map its user namespace's root to the server's uid and gid only."""
    _check(_libc.prctl(4, 1, 0, 0, 0), "PR_SET_DUMPABLE")  # our own maps only
    Path("/proc/self/setgroups").write_text("deny")
    Path("/proc/self/uid_map").write_text(f"0 {uid} 1\n")
    Path("/proc/self/gid_map").write_text(f"0 {gid} 1\n")
    _check(_libc.prctl(4, 0, 0, 0, 0), "PR_SET_DUMPABLE")


class _Cell:
    """One estimate's cell for a plugin ``source`` and ``limits``, preparing itself
    until its one request arrives on its task pipe (the server owns the other ends)."""

    def __init__(self, source: list, limits: dict) -> None:
        task_r, self.task_w = os.pipe()
        self.answer_r, answer_w = os.pipe()
        with contextlib.suppress(OSError):  # the whole task in one write, if it fits
            fcntl.fcntl(self.task_w, fcntl.F_SETPIPE_SZ, 1 << 20)
        uid, gid = os.getuid(), os.getgid()
        self.pid: int | None = None
        try:
            pid = _spawn()
        except OSError as exc:
            if os.environ.get(_DEBUG):
                os.write(2, f"cell: {exc!r}\n".encode())
            pid = -1
        if pid == 0:
            try:
                _close_all_but(task_r, answer_w)
                _map_ids(uid, gid)
                os.setsid()  # a session of its own, as a public run's forked estimate has
            except BaseException as exc:
                if os.environ.get(_DEBUG):
                    os.write(2, f"cell: {exc!r}\n".encode())
                os._exit(1)
            _run_estimate(source, limits, task_r, answer_w)
        os.close(task_r)
        os.close(answer_w)
        if pid > 0:
            self.pid = pid

    def close(self) -> None:
        for fd in (self.task_w, self.answer_r):
            with contextlib.suppress(OSError):
                os.close(fd)


def _serve() -> None:
    from roadbench.bench.running.forkserver import make_undumpable

    proto_in, proto_out = os.dup(0), os.dup(1)
    null = os.open(os.devnull, os.O_RDWR)
    os.dup2(null, 0)
    os.dup2(null, 1)
    _check(_libc.prctl(36, 1, 0, 0, 0), "PR_SET_CHILD_SUBREAPER")  # estimates come here
    _verify_kernels()
    _preload()
    make_undumpable()
    gc.freeze()  # what is loaded stays shared: a cell's collections touch none of it
    wire.write_frame(proto_out, b"R")
    ready: dict[str, _Cell] = {}  # the next estimate's cell, by plugin and limits
    warm = False
    while True:
        try:
            payload = wire.read_frame(proto_in, _REQUEST_CAP)
        except EOFError:
            return
        if payload == b"K":  # a kill that arrived after its cell had ended
            continue
        request = _header(payload)
        source = list(request.get("source") or ["module", ""])
        limits = dict(request.get("limits") or {})
        cap = int(request.get("answer_cap", wire.HEADER_CAP))
        key = json.dumps([source, limits], sort_keys=True)
        estimate = request.get("op") == "estimate"
        del request
        if estimate and not warm:  # once: what decoding first loads, every cell shares
            warm = _warm(payload)
        cell = ready.pop(key, None) if estimate else None
        if cell is None:
            cell = _Cell(source, limits)
        prepare = functools.partial(_prepare, ready, key, source, limits, estimate)
        code, answer = _run(cell, payload, cap, proto_in, prepare)
        del payload
        wire.write_frame(proto_out, answer)
        wire.write_frame(proto_out, b"X" + json.dumps({"code": code}).encode())


#: At most this many prepared cells per server (one per plugin and limits).
_READY_MAX = 16


def _warm(payload: bytes) -> bool:
    """Decode one task here and drop it: what a first decoding loads (pandas' lazy
    parts) is then in every cell's image. No plugin runs in this process."""
    import numpy as np

    with contextlib.suppress(Exception):
        wire.decode_task(*wire.unpack(payload, _REQUEST_CAP))
        wire.encode_answer(np.zeros((4, 2)), {"m": 1.0})
    gc.freeze()
    return True


def _prepare(ready: dict[str, _Cell], key: str, source: list, limits: dict,
             estimate: bool) -> None:
    """Start the next estimate's cell for ``source`` and ``limits`` (not for a
    discovery), unless one is ready or :data:`_READY_MAX` are."""
    if estimate and key not in ready and len(ready) < _READY_MAX:
        ready[key] = _Cell(source, limits)


def _header(payload: bytes) -> dict:
    """The JSON header of a request payload (the arrays are the estimate's to read)."""
    try:
        (n,) = struct.unpack(">I", payload[:4])
        header = json.loads(payload[4:4 + n])
    except (struct.error, ValueError):
        return {}
    return header if isinstance(header, dict) else {}


def _run(cell: _Cell, payload: bytes, cap: int, proto_in: int, prepare) -> tuple[int, bytes]:
    """Hand ``payload`` to ``cell``, ``prepare()`` the next cell, read the answer (at most
    ``cap`` bytes) until the estimate has ended; a ``K`` frame (the trusted side's timeout
    or Ctrl-C) or an oversized answer kills it. ``(exit code, frame)``: ``A`` + answer,
    ``O`` (oversized) or ``N`` (none)."""
    if cell.pid is None:
        cell.close()
        prepare()
        return 1, b"N"
    try:
        pidfd = os.pidfd_open(cell.pid)
    except OSError:  # gone already (reaped): nothing to wait for
        cell.close()
        prepare()
        return 1, b"N"
    frame = memoryview(struct.pack(">Q", len(payload)) + payload)
    os.set_blocking(cell.task_w, False)
    data, kind, prepared = bytearray(), b"N", False
    reading = writing = listening = True

    def kill() -> None:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.kill(cell.pid, signal.SIGKILL)

    try:
        while True:
            ready, writable, _ = select.select(
                [pidfd, *([proto_in] if listening else []),
                 *([cell.answer_r] if reading else [])],
                [cell.task_w] if writing else [], [])
            if writable:
                try:
                    frame = frame[os.write(cell.task_w, frame[:1 << 20]):]
                except BlockingIOError:
                    pass
                except OSError:  # the estimate is gone
                    frame = frame[:0]
                if not frame:
                    writing = False
                    os.close(cell.task_w)
                    cell.task_w = -1
            if not writing and not prepared:
                prepared = True
                prepare()
            if cell.answer_r in ready and reading:
                chunk = os.read(cell.answer_r, 1 << 20)
                data += chunk
                if not chunk:
                    reading = False
                elif len(data) > cap:
                    kind, data, reading = b"O", bytearray(), False  # oversized: end it
                    kill()
            if listening and proto_in in ready:
                try:
                    wire.read_frame(proto_in, 16)  # K: kill
                except (EOFError, wire.WireError):
                    listening = False  # the trusted side went: end the estimate, exit
                kill()
            if pidfd in ready:  # its namespace's processes are gone with it
                while reading and (chunk := os.read(cell.answer_r, 1 << 20)):
                    data += chunk
                    if len(data) > cap:
                        kind, data = b"O", bytearray()
                        break
                _, status = os.waitpid(cell.pid, 0)
                if kind != b"O" and data:
                    kind = b"A"
                if not prepared:
                    prepare()
                return os.waitstatus_to_exitcode(status), kind + bytes(data)
    finally:
        os.close(pidfd)
        cell.close()


if __name__ == "__main__":
    _serve()
