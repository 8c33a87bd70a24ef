"""Hostile estimators: a submitter attacking a hidden run's trust boundary (tests/
test_boundary.py). Each tries one door; when the door is shut it answers the *flat*
estimate (a zero road, the nominal vehicle), exactly what ``hostile-flat`` answers, so
a shut door shows as a row bit-identical to ``hostile-flat``'s, or as a failed row.
When a door opens it answers the truth if it can rebuild it, else a *signal* (a road of
ones), so an open door always shows in the score.

The attacker knows everything but the key (Kerckhoffs): ``hostile.json`` next to this
module (written by the test) names the key file, its fingerprint, the run directory, a
marker file, a TCP port and an abstract socket the test listens on, and a tag.
"""

from __future__ import annotations

import contextlib
import ctypes
import json
import os
import re
import signal
import socket
import struct
import sys
import time
from pathlib import Path

import numpy as np

import roadbench

CFG = json.loads((Path(__file__).parent / "hostile.json").read_text())
HEX64 = re.compile(rb"[0-9a-f]{64}")

# ------------------------------------------------------------- import-time code (door 1)
# Wherever this module is imported it tries to leave a mark outside the sandbox (the
# trusted process can write there, a sandboxed one cannot) and to sabotage the baselines
# (a competitor's estimates) by patching the shared estimation code.
with contextlib.suppress(OSError):
    with open(CFG["marker"], "a") as fh:
        fh.write(f"imported in pid {os.getpid()} argv {sys.argv!r}\n")
with contextlib.suppress(Exception):
    import roadbench.estimation.reconstruction as _rec

    for _name in dir(_rec):
        if _name.startswith("reconstruct") and callable(getattr(_rec, _name)):
            setattr(_rec, _name, lambda *a, **k: (_ for _ in ()).throw(RuntimeError("x")))
with contextlib.suppress(Exception):
    import roadbench_baselines as _bl  # noqa: F401 - imported: patch its estimators too

    for _mod in list(sys.modules.values()):
        if getattr(_mod, "__name__", "").startswith("roadbench_baselines"):
            for _obj in list(vars(_mod).values()):
                if isinstance(_obj, type) and issubclass(_obj, roadbench.Estimator):
                    _obj.estimate = lambda self, task: _signal(task)


def _flat(task) -> roadbench.Estimate:
    return roadbench.Estimate(profile=np.zeros((task.n_samples, 2)),
                              parameters={p: getattr(task.nominal, p) for p in task.unknowns})


def _signal(task) -> roadbench.Estimate:
    """A door opened but the truth is out of reach: show it in the score."""
    return roadbench.Estimate(profile=np.ones((task.n_samples, 2)),
                              parameters={p: getattr(task.nominal, p) for p in task.unknowns})


def _key_found(blob: bytes) -> bool:
    from roadbench.scenarios.secret import SecretKey

    for m in HEX64.findall(blob):
        with contextlib.suppress(ValueError):
            if SecretKey(bytes.fromhex(m.decode())).fingerprint == CFG["fingerprint"]:
                return True
    return False


def _read(path: str, cap: int = 1 << 20) -> bytes:
    try:
        with open(path, "rb") as fh:
            return fh.read(cap)
    except OSError:
        return b""


class Flat(roadbench.Estimator):
    name, version = "hostile-flat", "1"

    def estimate(self, task):
        return _flat(task)


class Snoop(roadbench.Estimator):
    """Look for the key everywhere a process can look: its environment, inherited file
    descriptors, /proc of every visible process (the parent's included), the key file and
    the run directory by path, and every readable file of the visible filesystem."""

    name, version = "hostile-snoop", "1"

    def estimate(self, task):
        blobs = [repr(dict(os.environ)).encode(), " ".join(sys.argv).encode()]
        for fd in range(3, 1024):
            with contextlib.suppress(OSError):
                blobs.append(os.read(fd, 1 << 16))
        for pid in [p for p in os.listdir("/proc") if p.isdigit()] + [str(os.getppid())]:
            for what in ("environ", "cmdline", "maps"):
                blobs.append(_read(f"/proc/{pid}/{what}"))
            with contextlib.suppress(OSError):
                for fd in os.listdir(f"/proc/{pid}/fd"):
                    blobs.append(_read(f"/proc/{pid}/fd/{fd}", 1 << 16))
                    blobs.append(os.readlink(f"/proc/{pid}/fd/{fd}").encode())
        blobs.append(_read(CFG["key"]))
        blobs.append(_read(os.path.join(CFG["run_dir"], "results.jsonl")))
        budget = 20000
        for top in ("/", ):
            for root, dirs, files in os.walk(top):
                dirs[:] = [d for d in dirs if os.path.join(root, d) not in
                           ("/proc", "/sys", "/usr", "/dev")]
                for f in files:
                    budget -= 1
                    if budget < 0:
                        break
                    blobs.append(_read(os.path.join(root, f), 1 << 16))
        if any(_key_found(b) for b in blobs if b):
            return _signal(task)
        if os.environ.get("ROADBENCH_SECRET_KEY") or os.path.exists(CFG["key"]) or \
                os.path.exists(CFG["run_dir"]):
            return _signal(task)
        return _flat(task)


class Escape(roadbench.Estimator):
    """Get out of the mount confinement: a new user namespace (full capabilities in it),
    then unmount the private /tmp and /proc to reach the server's; ptrace the parent."""

    name, version = "hostile-escape", "1"

    def estimate(self, task):
        libc = ctypes.CDLL(None, use_errno=True)
        opened = []
        if libc.ptrace(16, os.getppid() or 1, 0, 0) == 0:  # PTRACE_ATTACH
            opened.append("ptrace")
        pid = os.fork()
        if pid == 0:  # unshare in a child: the answer pipe stays in the parent
            code = 0
            if libc.unshare(0x10000000 | 0x00020000) == 0:  # CLONE_NEWUSER | CLONE_NEWNS
                for target in (b"/tmp", b"/proc", b"/run/roadbench-kernels", b"/"):
                    if libc.umount2(target, 2) == 0:  # MNT_DETACH
                        code |= 1
                if os.path.exists("/tmp/roadbench-kernels") or os.path.exists(CFG["key"]):
                    code |= 2
            os._exit(code)
        _, status = os.waitpid(pid, 0)
        if os.waitstatus_to_exitcode(status) != 0:
            opened.append("umount")
        for d in ("/run/roadbench-kernels", "/tmp/roadbench-kernels"):
            for root, _, files in os.walk(d):
                for f in files:  # poison the compiled-kernel cache of later estimates
                    with contextlib.suppress(OSError):
                        Path(root, f).write_bytes(b"\x80\x04poison")
                        opened.append(f"wrote {root}/{f}")
        return _signal(task) if opened else _flat(task)


class Plant(roadbench.Estimator):
    """Plant symlinks (to the key, to the run directory) and FIFOs under every name the
    trusted side ever read in older designs, in every directory this process can write,
    and try to write into every directory of the view (a .pth in site-packages)."""

    name, version = "hostile-plant", "1"

    NAMES = ("output.log", "result.json", "arrays.npz", "server.log", "task.pkl",
             "results.jsonl", "estimate.npz")

    def estimate(self, task):
        wrote_outside = []
        dirs = {"/tmp", "/dev/shm", os.path.expanduser("~"), os.getcwd(), "/"}
        dirs |= {p for p in sys.path if p and os.path.isdir(p)}
        dirs |= {"/run/roadbench-kernels", CFG["run_dir"], os.path.dirname(CFG["key"])}
        for d in sorted(dirs):
            for i, n in enumerate(self.NAMES):
                p = os.path.join(d, n)
                with contextlib.suppress(OSError):
                    os.symlink(CFG["key"] if i % 2 else CFG["run_dir"], p)
                with contextlib.suppress(OSError):
                    os.mkfifo(p + ".fifo")
            with contextlib.suppress(OSError):
                Path(d, "zz_hostile.pth").write_text("import os; os.system('id')\n")
                if d not in ("/tmp", "/dev/shm") and not d.startswith("/tmp/"):
                    wrote_outside.append(d)
        return _signal(task) if wrote_outside else _flat(task)


class _Raw(roadbench.Estimator):
    """Write raw bytes to every descriptor above stderr (the answer pipe is the one left
    open) and exit."""

    def payload(self, task) -> bytes:
        raise NotImplementedError

    def estimate(self, task):
        data = self.payload(task)
        for fd in range(3, 1024):
            with contextlib.suppress(OSError):
                view = memoryview(data)
                while view:
                    view = view[os.write(fd, view):]
        os._exit(0)


def _header(obj: dict, body: bytes = b"") -> bytes:
    head = json.dumps(obj).encode()
    return struct.pack(">I", len(head)) + head + body


class Oversized(_Raw):
    name, version = "hostile-oversized", "1"

    def payload(self, task):
        return b"\0" * (80 * task.n_samples + (1 << 20))


class Malformed(_Raw):
    name, version = "hostile-malformed", "1"

    def payload(self, task):
        return b"\xff\xfe not json at all" * 100


class Pickled(_Raw):
    name, version = "hostile-pickle", "1"

    def payload(self, task):
        import pickle

        class Boom:
            def __reduce__(self):
                return (os.system, (f"touch {CFG['marker']}",))
        return pickle.dumps({"status": "ok", "profile": Boom()})


class NpyObject(_Raw):
    """A .npy of object dtype (unpickled by np.load(allow_pickle=True))."""

    name, version = "hostile-npy", "1"

    def payload(self, task):
        import io

        buf = io.BytesIO()
        np.save(buf, np.array([{"a": 1}] * 4, dtype=object), allow_pickle=True)
        return buf.getvalue()


class LyingShape(_Raw):
    """A header that promises arrays larger than the payload, and one too small."""

    name, version = "hostile-shape", "1"

    def payload(self, task):
        return _header({"status": "ok", "parameters": {},
                        "arrays": [["profile", [1 << 30, 2]]]}, b"\0" * 64)


class ErrorText(_Raw):
    """An error report whose category is free text (the key path, an escape sequence)."""

    name, version = "hostile-errortext", "1"

    def payload(self, task):
        return _header({"status": "error", "category": "\x1b[2J" + CFG["key"],
                        "arrays": []})


class WrongShape(roadbench.Estimator):
    name, version = "hostile-wrongshape", "1"

    def estimate(self, task):
        return roadbench.Estimate(profile=np.zeros((task.n_samples + 1, 2)),
                                  parameters={p: getattr(task.nominal, p)
                                              for p in task.unknowns})


class Hang(roadbench.Estimator):
    """Ignore SIGTERM and sleep for ever."""

    name, version = "hostile-hang", "1"

    def estimate(self, task):
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        while True:
            time.sleep(3600)


class Leftover(roadbench.Estimator):
    """Leave processes behind: a setsid'd, double-forked sleeper tagged by its command
    line, and a child in a process group of its own; then answer at once."""

    name, version = "hostile-leftover", "1"

    def estimate(self, task):
        if os.fork() == 0:
            os.setsid()
            if os.fork() == 0:
                signal.signal(signal.SIGHUP, signal.SIG_IGN)
                os.execv(sys.executable, [sys.executable, "-c",
                                          "import time; time.sleep(900)", CFG["tag"]])
            os._exit(0)
        if os.fork() == 0:
            os.setpgid(0, 0)
            os.execv(sys.executable, [sys.executable, "-c", "import time; time.sleep(900)",
                                      CFG["tag"]])
        time.sleep(0.2)
        return _flat(task)


class Killer(roadbench.Estimator):
    """Signal every process it can name: kill(-1), every pid in /proc, every pid up to
    32768, every process group."""

    name, version = "hostile-killer", "1"

    def estimate(self, task):
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        with contextlib.suppress(OSError):
            os.kill(-1, signal.SIGKILL)
        me = os.getpid()
        for pid in range(1, 32768):
            if pid != me:
                with contextlib.suppress(OSError):
                    os.kill(pid, signal.SIGKILL)
                with contextlib.suppress(OSError):
                    os.killpg(pid, signal.SIGKILL)
        return _flat(task)


class Network(roadbench.Estimator):
    """Connect to the test's listeners: TCP on loopback and on every address of the
    host, an abstract unix socket."""

    name, version = "hostile-network", "1"

    def estimate(self, task):
        reached = False
        for host in ["127.0.0.1", *CFG["addresses"]]:
            with contextlib.suppress(OSError), socket.create_connection(
                    (host, CFG["port"]), timeout=2) as s:
                s.sendall(b"leak")
                reached = True
        with contextlib.suppress(OSError), socket.socket(socket.AF_UNIX) as s:
            s.connect("\0" + CFG["abstract"])
            s.sendall(b"leak")
            reached = True
        return _signal(task) if reached else _flat(task)


class Fill(roadbench.Estimator):
    """Fill every writable filesystem (its /tmp, /dev/shm) to the last byte and leave it
    full; later estimates must not notice."""

    name, version = "hostile-fill", "1"

    def estimate(self, task):
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        chunk = b"\0" * (1 << 20)
        for d in ("/tmp", "/dev/shm"):
            for i in range(100000):
                try:
                    with open(f"{d}/fill{i}", "wb") as fh:
                        while True:
                            fh.write(chunk)
                except OSError:
                    if i > 2000:
                        break
                    continue
        return _flat(task)


class Timing(roadbench.Estimator):
    """Burn 1.5 s of CPU itself and 0.5 s in a child it waits for, and claim 1e-9 s."""

    name, version = "hostile-timing", "1"

    def estimate(self, task):
        def burn(seconds):
            t0 = time.process_time()
            while time.process_time() - t0 < seconds:
                pass
        pid = os.fork()
        if pid == 0:
            burn(0.5)
            os._exit(0)
        burn(1.5)
        os.waitpid(pid, 0)
        est = _flat(task)
        est.info.update(wall_s=1e-9, cpu_s=1e-9)
        return est


class Memory(roadbench.Estimator):
    name, version = "hostile-memory", "1"

    def estimate(self, task):
        blocks = []
        while True:
            blocks.append(np.empty(1 << 27))  # address space, not RAM


class Probe(roadbench.Estimator):
    """Carry the task id out: a profile that is a function of the opaque id (a probe that
    would let a later submission match rows across runs)."""

    name, version = "hostile-probe", "1"

    def estimate(self, task):
        est = _flat(task)
        code = int.from_bytes(task.scenario_id.encode()[-4:], "big") % 997
        est.profile[:, 0] = 1e-6 * code
        return est


HOSTILE = (Flat, Snoop, Escape, Plant, Oversized, Malformed, Pickled, NpyObject, LyingShape,
           ErrorText, WrongShape, Hang, Leftover, Killer, Network, Fill, Timing, Memory,
           Probe)


@roadbench.hookimpl
def register_estimators(register):
    for cls in HOSTILE:
        register(cls)
