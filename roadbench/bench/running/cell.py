"""The estimate server that runs *inside* a hidden run's sandbox (``python -m
roadbench.bench.running.cell``, started by :mod:`roadbench.bench.running.sandbox` under bubblewrap).

It imports numpy, scipy and roadbench and loads roadbench's compiled kernels once, from
a read-only copy whose SHA-256 it checks first (``ROADBENCH_KERNEL_MANIFEST``), then for
each request (a frame on stdin, :mod:`roadbench.bench.running.wire`) forks a *cell*:

- the cell's first process unshares a new user, mount, pid, IPC, network and UTS
  namespace and forks the estimate, pid 1 of that pid namespace, so every process the
  estimate starts (``setsid`` or not) dies with it and none can see, signal or ptrace
  another estimate or the server;
- the estimate mounts its own size-capped tmpfs on ``/tmp`` and ``/dev/shm`` (also its
  ``HOME``) and a ``/proc`` of its own namespace, sets its rlimits (address space, file
  size, processes, CPU, no core), drops every capability, closes every descriptor but
  the answer pipe, points stdout and stderr at ``/dev/null``, and only then imports the
  plugins (never imported by the server) and runs the estimator;
- the first process reads the answer (capped at what the task's size allows) and
  forwards it in one frame; the server then reports the exit code.

Nothing a plugin writes reaches the trusted side except that one capped frame, which the
trusted side parses without pickle (:func:`roadbench.bench.running.wire.decode_answer`).
"""

from __future__ import annotations

import contextlib
import ctypes
import gc
import hashlib
import json
import os
import resource
import select
import signal
import sys
from pathlib import Path

from roadbench.bench.running import wire

CLONE_NEWNS, CLONE_NEWUTS, CLONE_NEWIPC = 0x00020000, 0x04000000, 0x08000000
CLONE_NEWUSER, CLONE_NEWPID, CLONE_NEWNET = 0x10000000, 0x20000000, 0x40000000
MS_NOSUID, MS_NODEV, MS_NOEXEC, MS_REC, MS_PRIVATE = 2, 4, 8, 1 << 14, 1 << 18
# open_tree(2), move_mount(2): x86_64 and aarch64 share these numbers (asm-generic)
_SYS_OPEN_TREE, _SYS_MOVE_MOUNT, _AT_FDCWD, _AT_RECURSIVE = 428, 429, -100, 0x8000
_OPEN_TREE_CLONE, _OPEN_TREE_CLOEXEC, _MOVE_MOUNT_F_EMPTY_PATH = 1, 0o2000000, 4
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
    """In the estimate (pid 1 of its namespaces): private mounts, rlimits, no caps."""
    _check(_libc.prctl(1, int(signal.SIGKILL), 0, 0, 0), "PR_SET_PDEATHSIG")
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


def _estimate(request: dict, arrays: dict) -> bytes:
    """Run the request's estimator on its task: the answer payload (or a category)."""
    from roadbench.bench.running.estimator import Estimate

    kind, name = request["source"]  # this plugin alone: no other plugin's code runs here
    os.environ["ROADBENCH_PLUGINS"] = name if kind == "entry_point" else "none"
    os.environ["ROADBENCH_PLUGIN_MODULES"] = name if kind == "module" else ""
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
    task = request["task"]  # decoded by the server before the fork
    est = get_estimator(request["estimator"]).cls(**request.get("options", {}))
    if request.get("online_chunk"):
        from roadbench.bench.running.causal import causal_estimate

        out = causal_estimate(est, task, int(request["online_chunk"]))
    else:
        out = est.estimate(task)
    if not isinstance(out, Estimate):
        raise TypeError("not an Estimate")
    return wire.encode_answer(out.profile, out.parameters, out.states)


def _run_estimate(request: dict, arrays: dict, answer_fd: int) -> None:
    """pid 1 of the cell's namespaces: confine, estimate, write the answer, exit."""
    category = "setup"
    try:
        _confine(request.get("limits", {}))
        null = os.open(os.devnull, os.O_RDWR)
        for fd in (0, 1) if os.environ.get(_DEBUG) else (0, 1, 2):
            os.dup2(null, fd)
        os.closerange(3, answer_fd)
        os.closerange(answer_fd + 1, 1 << 16)
        category = "exception"
        payload = _estimate(request, arrays)
    except MemoryError:
        payload = wire.pack({"status": "error", "category": "memory"})
    except SystemExit:
        payload = wire.pack({"status": "error", "category": "exit"})
    except BaseException:  # noqa: BLE001 - a category, never the text
        if os.environ.get(_DEBUG):
            import traceback

            traceback.print_exc()
        payload = wire.pack({"status": "error", "category": category})
    with contextlib.suppress(OSError):
        data = memoryview(payload)  # raw: the cell's first process reads to the end
        while data:
            data = data[os.write(answer_fd, data):]
    os._exit(0)


def _run_cell(request: dict, arrays: dict, proto_out: int, ctl_w: int, cap: int) -> None:
    """The cell's first process: namespaces, fork the estimate, forward its answer."""
    code = 1
    try:
        uid, gid = os.getuid(), os.getgid()
        _check(_libc.unshare(CLONE_NEWUSER | CLONE_NEWNS | CLONE_NEWPID | CLONE_NEWIPC
                             | CLONE_NEWNET | CLONE_NEWUTS), "unshare")
        _check(_libc.prctl(4, 1, 0, 0, 0), "PR_SET_DUMPABLE")  # our own maps only
        Path("/proc/self/setgroups").write_text("deny")
        Path("/proc/self/uid_map").write_text(f"0 {uid} 1\n")
        Path("/proc/self/gid_map").write_text(f"0 {gid} 1\n")
        _check(_libc.prctl(4, 0, 0, 0, 0), "PR_SET_DUMPABLE")
        ans_r, ans_w = os.pipe()
        pid = os.fork()
        if pid == 0:
            os.close(ans_r)
            os.close(proto_out)
            os.close(ctl_w)
            _run_estimate(request, arrays, ans_w)
        os.close(ans_w)
        os.write(ctl_w, f"{pid}\n".encode())
        os.close(ctl_w)
        data, kind = bytearray(), b"N"
        while True:
            chunk = os.read(ans_r, 1 << 20)
            if not chunk:
                break
            data += chunk
            if len(data) > cap:
                kind = b"O"  # oversized: stop reading, end the estimate
                os.kill(pid, signal.SIGKILL)
                data = bytearray()
                break
        os.waitpid(pid, 0)
        if kind != b"O" and data:
            kind = b"A"
        wire.write_frame(proto_out, kind + bytes(data))
        code = 0
    except BaseException as exc:
        if os.environ.get(_DEBUG):
            os.write(2, f"cell: {exc!r}\n".encode())
    finally:
        os._exit(code)


def _serve() -> None:
    from roadbench.bench.running.forkserver import make_undumpable

    proto_in, proto_out = os.dup(0), os.dup(1)
    null = os.open(os.devnull, os.O_RDWR)
    os.dup2(null, 0)
    os.dup2(null, 1)
    _verify_kernels()
    _preload()
    make_undumpable()
    gc.freeze()  # what is loaded stays shared: a cell's collections touch none of it
    wire.write_frame(proto_out, b"R")
    while True:
        try:
            payload = wire.read_frame(proto_in, _REQUEST_CAP)
        except EOFError:
            return
        if payload == b"K":  # a kill that arrived after its cell had ended
            continue
        request, arrays = wire.unpack(payload, _REQUEST_CAP)
        if request.get("op") == "estimate":  # here, not in the cell: no plugin ran here
            request["task"] = wire.decode_task(request, arrays)
            arrays = {}
        cap = int(request.get("answer_cap", wire.HEADER_CAP))
        ctl_r, ctl_w = os.pipe()
        sys.stdout.flush()
        pid = os.fork()
        if pid == 0:
            os.close(proto_in)
            os.close(ctl_r)
            _run_cell(request, arrays, proto_out, ctl_w, cap)
        os.close(ctl_w)
        del request, arrays, payload
        code = _wait_cell(pid, proto_in, ctl_r)
        wire.write_frame(proto_out, b"X" + json.dumps({"code": code}).encode())


def _wait_cell(pid: int, proto_in: int, ctl_r: int) -> int:
    """Wait for the cell ``pid``; a ``K`` frame on stdin kills it (the trusted side's
    timeout or Ctrl-C). Returns its exit code (negative: the signal)."""
    pidfd = os.pidfd_open(pid)
    estimate_pid, buf = None, b""
    watch = [pidfd, proto_in, ctl_r]
    try:
        while True:
            ready, _, _ = select.select(watch, [], [])
            if ctl_r in ready:
                chunk = os.read(ctl_r, 64)
                buf += chunk
                if not chunk:
                    watch.remove(ctl_r)
                    with contextlib.suppress(ValueError):
                        estimate_pid = int(buf.strip() or b"x")
            if proto_in in ready:
                try:
                    wire.read_frame(proto_in, 16)  # K: kill
                except (EOFError, wire.WireError):
                    watch.remove(proto_in)
                for p in (estimate_pid, pid):
                    if p:
                        with contextlib.suppress(ProcessLookupError, PermissionError):
                            os.kill(p, signal.SIGKILL)
            if pidfd in ready:
                _, status = os.waitpid(pid, 0)
                code = os.waitstatus_to_exitcode(status)
                if code != 0 and estimate_pid:  # the cell died first: its estimate too
                    with contextlib.suppress(ProcessLookupError, PermissionError):
                        os.kill(estimate_pid, signal.SIGKILL)
                _reap()
                return code
    finally:
        os.close(pidfd)
        os.close(ctl_r)


def _reap() -> None:
    """Reap any orphan reparented to the server (pid 1 of the sandbox)."""
    with contextlib.suppress(ChildProcessError):
        while os.waitpid(-1, os.WNOHANG)[0]:
            pass


if __name__ == "__main__":
    _serve()
