"""Speed of one objective evaluation (pytest-benchmark; opt-in: pytest -m bench).

One evaluation = one MVE pass over the 40 m window (5 334 samples) for one candidate
vehicle, plus the objective. The fast path evaluates a whole population (25 candidates,
one cuckoo-search half-generation) per call, with the compiled kernels
(``roadbench.estimation._kernels``, numba) or, as the reference measured in the same
run, the pure-numpy path (``ROADBENCH_NUMBA=0``: the engine as it was before issue 15,
a strided scan and real matrix products). The plain per-sample loop
(``MVEObjective.loop``, ``mve.mve_filter`` with time-varying gains) is timed too, one
candidate per call. All three are in the group ``objective-<kind>``; ``extra_info``
holds evaluations per second and the speed-ups per evaluation measured in the same run
(``speedup_vs_numpy``, ``speedup_vs_loop``). No timed asserts: the machine is shared,
the ratios are the result (README "Performance").

One core means one BLAS thread too (as in the benchmark's worker processes,
``roadbench.bench.running.worker.worker_env``): the module pins every loaded OpenBLAS to one
thread for its duration. Left multi-threaded on a shared machine, OpenBLAS's threads on
the stacked 8x8 and 10x10 products (the matrix exponentials, the gains) made one
population's evaluation 3-5x slower and its timing erratic.
"""

from __future__ import annotations

import ctypes

import numpy as np
import pytest

from roadbench.estimation import _kernels
from roadbench.estimation.objectives import MVEObjective
from roadbench.scenarios.cache import DriveCache
from roadbench.scenarios.task import make_task

pytestmark = pytest.mark.bench

SCN = "A-v15-n10-u8-s0"
POPULATION = 25
_seconds: dict[tuple[str, str], float] = {}


def _openblas_threads(count: int) -> list[tuple[object, int]]:
    """Set every loaded OpenBLAS (numpy's, scipy's) to ``count`` threads for this
    thread; returns ``(setter, previous count)`` pairs to restore."""
    try:
        with open("/proc/self/maps") as fh:
            paths = sorted({ln.split()[-1] for ln in fh
                            if "openblas" in ln.lower() and ".so" in ln})
    except OSError:  # not Linux: leave the libraries alone
        return []
    done = []
    for path in paths:
        setter = getattr(ctypes.CDLL(path), "openblas_set_num_threads_local", None)
        if setter is not None:
            setter.restype, setter.argtypes = ctypes.c_int, [ctypes.c_int]
            done.append((setter, int(setter(count))))
    return done


@pytest.fixture(scope="module", autouse=True)
def one_blas_thread():
    previous = _openblas_threads(1)
    yield
    for setter, count in previous:
        setter(count)


@pytest.fixture(scope="module")
def task(tmp_path_factory):
    return make_task(SCN, DriveCache(tmp_path_factory.mktemp("bench-objectives")))[0]


def _population(obj: MVEObjective) -> np.ndarray:
    rng = np.random.default_rng(0)
    return obj.lower + rng.random((POPULATION, len(obj.names))) * (obj.upper - obj.lower)


@pytest.mark.parametrize("kind", ["J1", "J2", "J1W"])
def test_loop_objective(benchmark, task, kind):
    obj = MVEObjective(task, kind)
    x = _population(obj)[0]
    benchmark.group = f"objective-{kind}"
    benchmark.pedantic(obj.loop, args=(x,), rounds=3, iterations=1, warmup_rounds=0)
    _seconds[kind, "loop"] = benchmark.stats.stats.min
    benchmark.extra_info["evaluations_per_s"] = 1.0 / benchmark.stats.stats.min


@pytest.mark.parametrize("kind", ["J1", "J2", "J1W"])
def test_numpy_objective_population(benchmark, task, kind, monkeypatch):
    monkeypatch.setattr(_kernels, "numba_enabled", lambda: False)
    obj = MVEObjective(task, kind)
    X = _population(obj)
    benchmark.group = f"objective-{kind}"
    values = benchmark.pedantic(obj, args=(X,), rounds=30, iterations=1, warmup_rounds=2)
    assert np.all(np.isfinite(values))
    per_eval = benchmark.stats.stats.min / POPULATION
    _seconds[kind, "numpy"] = per_eval
    benchmark.extra_info["evaluations_per_s"] = 1.0 / per_eval


@pytest.mark.skipif(not _kernels.numba_enabled(), reason="numba not available")
@pytest.mark.parametrize("kind", ["J1", "J2", "J1W"])
def test_fast_objective_population(benchmark, task, kind):
    obj = MVEObjective(task, kind)
    X = _population(obj)
    obj(X)  # JIT compilation / cache load outside the timing
    benchmark.group = f"objective-{kind}"
    values = benchmark.pedantic(obj, args=(X,), rounds=30, iterations=1, warmup_rounds=2)
    assert np.all(np.isfinite(values))
    per_eval = benchmark.stats.stats.min / POPULATION
    benchmark.extra_info["evaluations_per_s"] = 1.0 / per_eval
    benchmark.extra_info["median_evaluations_per_s"] = POPULATION / benchmark.stats.stats.median
    for ref in ("numpy", "loop"):
        if (kind, ref) in _seconds:
            benchmark.extra_info[f"speedup_vs_{ref}"] = _seconds[kind, ref] / per_eval


@pytest.mark.parametrize("compiled", [False, True], ids=["numpy", "compiled"])
def test_reconstruction_loop(benchmark, task, compiled):
    """The exact time-varying MVE over the window (``mve_reconstruct``'s loop), numpy
    reference vs the numba kernel; ``extra_info["speedup_vs_numpy"]`` on the second."""
    from roadbench.estimation import mve
    from roadbench.estimation.reconstruction import Q_DEFAULT, noise_std
    from roadbench.physics import lti
    from roadbench.scenarios.scenario import SET_I

    veh = task.nominal
    A, G = lti.discretize(*veh.state_space(), task.dt, hold="zoh")
    C, H = veh.measurement(list(SET_I))
    R = np.diag(noise_std(task, SET_I) ** 2)
    Q = np.eye(8) * Q_DEFAULT
    y = task.y(list(SET_I))
    if compiled and not _kernels.numba_enabled():
        pytest.skip("numba not available")
    args = (A, G, C, H, Q, R, y, task.x0_mean, task.x0_cov)
    mve.mve_filter(*args, compiled=compiled)
    benchmark.group = "reconstruction-loop"
    benchmark.pedantic(mve.mve_filter, args=args, kwargs={"compiled": compiled},
                       rounds=5 if not compiled else 30, iterations=1)
    _seconds["loop", str(compiled)] = benchmark.stats.stats.min
    if compiled and ("loop", "False") in _seconds:
        benchmark.extra_info["speedup_vs_numpy"] = (_seconds["loop", "False"]
                                                    / benchmark.stats.stats.min)


IDEAL = "w2-A-v10-n0-u8-paper-ideal-s0"  # ideal sensors: steady filters with 4-6 real poles


@pytest.mark.skipif(not _kernels.numba_enabled(), reason="numba not available")
@pytest.mark.parametrize("kernel", ["generic", "generated"])
def test_real_pole_population(benchmark, tmp_path_factory, kernel, monkeypatch):
    """J1W on a world-2 scenario whose candidates' filters have real poles, population
    25: the generic compiled pass (modes padded to 7-8 per candidate) against the
    generated one (real modes two to a slot: 4 slots), ``speedup_vs_generic`` on the
    second."""
    task = make_task(IDEAL, DriveCache(tmp_path_factory.mktemp("bench-ideal")))[0]
    obj = MVEObjective(task, "J1W")
    X = _population(obj)
    if kernel == "generic":
        monkeypatch.setattr(_kernels, "_lane_variant", lambda *a: None)
    obj(X)
    benchmark.group = "objective-J1W-real-poles"
    benchmark.pedantic(obj, args=(X,), rounds=20, iterations=1, warmup_rounds=2)
    per_eval = benchmark.stats.stats.min / POPULATION
    _seconds["ideal", kernel] = per_eval
    benchmark.extra_info["evaluations_per_s"] = 1.0 / per_eval
    benchmark.extra_info["median_evaluations_per_s"] = POPULATION / benchmark.stats.stats.median
    if kernel == "generated" and ("ideal", "generic") in _seconds:
        benchmark.extra_info["speedup_vs_generic"] = _seconds["ideal", "generic"] / per_eval
