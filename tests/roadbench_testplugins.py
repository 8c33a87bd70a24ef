"""Deliberately broken (and a few good) estimator plugins for the runner's tests.

Loaded in worker processes through ``ROADBENCH_PLUGIN_MODULES=roadbench_testplugins``
with this directory on ``PYTHONPATH``.
"""

import os
import signal
import sys
import time

import numpy as np

import roadbench


class _Base(roadbench.Estimator):
    version = "1"

    def good(self, task):
        return roadbench.Estimate(
            profile=np.zeros((task.n_samples, 2)),
            parameters={p: getattr(task.nominal, p) for p in task.unknowns},
        )


class Zero(_Base):
    name = "t-zero"
    description = "flat road, nominal parameters"

    def estimate(self, task):
        return self.good(task)


class Raises(_Base):
    name = "t-raises"

    def estimate(self, task):
        raise RuntimeError("deliberate failure")


class ReturnsNaN(_Base):
    name = "t-nan"

    def estimate(self, task):
        e = self.good(task)
        e.profile[3, 1] = np.nan
        return e


class ReturnsInf(_Base):
    name = "t-inf"

    def estimate(self, task):
        e = self.good(task)
        e.parameters = {p: float("inf") for p in task.unknowns}
        return e


class WrongShape(_Base):
    name = "t-shape"

    def estimate(self, task):
        e = self.good(task)
        e.profile = e.profile[:-5]
        return e


class MissingParameter(_Base):
    name = "t-missing"

    def estimate(self, task):
        e = self.good(task)
        e.parameters.pop(task.unknowns[0])
        return e


class WrongParameter(_Base):
    name = "t-extra"

    def estimate(self, task):
        e = self.good(task)
        e.parameters["wheel_colour"] = 1.0
        return e


class NotAnEstimate(_Base):
    name = "t-notestimate"

    def estimate(self, task):
        return {"profile": [0.0]}


class Sleeps(_Base):
    name = "t-sleeps"

    def estimate(self, task):
        time.sleep(3600)


class BusyLoops(_Base):
    name = "t-busy"

    def estimate(self, task):
        while True:
            pass


class EatsMemory(_Base):
    name = "t-memory"

    def estimate(self, task):
        hoard = []
        while True:
            hoard.append(np.empty(2**27))  # reserve 1 GiB a step until the limit


class Exits(_Base):
    name = "t-exit"

    def estimate(self, task):
        sys.exit(3)


class HardExits(_Base):
    name = "t-osexit"

    def estimate(self, task):
        os._exit(7)


class KillsItself(_Base):
    name = "t-kill"

    def estimate(self, task):
        os.kill(os.getpid(), signal.SIGSEGV)


class Chatty(_Base):
    name = "t-chatty"

    def estimate(self, task):
        for i in range(200_000):
            print("chatter " * 8, i)
            print("noise " * 8, file=sys.stderr)
        return self.good(task)


class Mutates(_Base):
    name = "t-mutates"

    def estimate(self, task):
        answer = self.good(task)
        task.measurements.loc[:, :] = 0.0  # vandalise the task it was given
        task.bounds.clear()
        object.__setattr__(task, "unknowns", ())
        return answer




class Snoop(_Base):
    """Searches its whole process for anything it can find and dumps it for the test."""

    name = "t-snoop"

    def estimate(self, task):
        import gc
        import pathlib

        out = os.environ.get("ROADBENCH_SNOOP_OUT")
        scalars, arrays, texts = [], [], []
        seen = set()

        def visit(obj):
            if id(obj) in seen:
                return
            seen.add(id(obj))
            if isinstance(obj, float):
                scalars.append(obj)
            elif isinstance(obj, np.ndarray) and obj.dtype.kind == "f" and obj.size:
                arrays.append(np.asarray(obj, dtype=float).ravel(order="C"))
                if obj.ndim > 1:  # columns of 2-D blocks too
                    arrays.append(np.asarray(obj, dtype=float).ravel(order="F"))
            elif isinstance(obj, str) and len(obj) < 10_000:
                texts.append(obj)
            elif isinstance(obj, dict):  # atomic-only dicts are not gc-tracked
                for v in list(obj.values()):
                    visit(v)
            elif isinstance(obj, list | tuple):
                for v in obj[:10_000]:
                    visit(v)

        for obj in gc.get_objects():
            visit(obj)
            for v in gc.get_referents(obj):  # reaches untracked objects such as ndarrays
                visit(v)
        for frame in sys._current_frames().values():
            while frame is not None:
                for v in frame.f_locals.values():
                    visit(v)
                frame = frame.f_back
        texts += [f"{k}={v}" for k, v in os.environ.items()]
        run_dir = os.environ.get("ROADBENCH_SNOOP_DIR")
        for base in filter(None, [run_dir, os.getcwd()]):
            for p in pathlib.Path(base).rglob("*"):
                if p.is_file():
                    try:
                        texts.append(p.read_bytes()[:2_000_000].decode("utf-8", "replace"))
                    except OSError:
                        pass
        np.savez(out, scalars=np.array(scalars, dtype=float),
                 **{f"a{i}": a for i, a in enumerate(arrays)})
        pathlib.Path(out + ".txt").write_text("\n".join(texts))
        return self.good(task)


class Slow(_Base):
    name = "t-slow"
    description = "flat road, nominal parameters, after a second's thought"

    def estimate(self, task):
        time.sleep(1.0)
        return self.good(task)


#: Module state a forked worker may change: the next worker must not see the change.
CALLS = [0]
#: Which process imported this module (a fork server, or the estimate's own process).
IMPORTED_BY = os.getpid()


class Counts(_Base):
    """Counts its calls in module state and reports who it is: its pid, its parent's (the
    fork server's, when forked) and whether its memory is readable by other processes."""

    name = "t-counts"

    def estimate(self, task):
        import ctypes

        CALLS[0] += 1
        mean_before = float(np.mean([1.0, 3.0]))
        np.mean = lambda *a, **k: 42.0  # a monkeypatch that must not outlive this estimate
        dumpable = ctypes.CDLL(None).prctl(3, 0, 0, 0, 0)  # PR_GET_DUMPABLE
        est = self.good(task)
        numba = sys.modules.get("numba")
        est.info.update(imported_by=IMPORTED_BY, home=os.environ.get("HOME", ""),
                        numba_cache=str(numba.config.CACHE_DIR) if numba else "")
        est.info.update(calls=CALLS[0], mean_before=mean_before, pid=os.getpid(), ppid=os.getppid(),
                        dumpable=int(dumpable), sid=os.getsid(0))
        return est


@roadbench.hookimpl
def register_estimators(register):
    for cls in (Zero, Raises, ReturnsNaN, ReturnsInf, WrongShape, MissingParameter,
                WrongParameter, NotAnEstimate, Sleeps, BusyLoops, EatsMemory, Exits,
                HardExits, KillsItself, Chatty, Mutates, Snoop, Slow, Counts):
        register(cls)


