"""Speed of ``ml-wheelbase`` against ``mve-cuckoo-w`` on the same scenarios, in the same run.

Each estimator's whole ``estimate(task)`` (what a worker runs), one BLAS thread, after one
untimed call (kernels compiled or loaded from the cache). ``extra_info["speedup_vs_cuckoo_w"]``
on the ``ml-wheelbase`` rows is the ratio of the two minimum times: >1 means ``ml-wheelbase``
is faster.
"""

from __future__ import annotations

import pytest
from test_bench_objectives import _openblas_threads

from roadbench.bench.running.plugins import estimators
from roadbench.scenarios.cache import DriveCache
from roadbench.scenarios.task import make_task

pytestmark = pytest.mark.bench

#: two cells of world 2's standard suite: a slow car on lab sensors, a fast truck on MEMS
SCENARIOS = ["w2-A-v10-n5-u8-car-lab-s0", "w2-C-v25-n5-u8-truck-mems-s1"]
_seconds: dict[tuple[str, str], float] = {}


@pytest.fixture(scope="module", autouse=True)
def one_blas_thread():
    previous = _openblas_threads(1)
    yield
    for setter, count in previous:
        setter(count)


@pytest.fixture(scope="module")
def tasks(tmp_path_factory):
    cache = DriveCache(tmp_path_factory.mktemp("bench-ml-wheelbase"))
    return {s: make_task(s, cache)[0] for s in SCENARIOS}


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("name", ["mve-cuckoo-w", "ml-wheelbase"])  # cuckoo-w first
def test_estimate(benchmark, tasks, scenario, name):
    est = estimators()[name].cls()
    task = tasks[scenario]
    est.estimate(task)  # compilation / cache load outside the timing
    benchmark.group = f"estimate-{scenario}"
    out = benchmark.pedantic(est.estimate, args=(task,), rounds=3, iterations=1)
    assert out.profile.shape == (len(task.measurements), 2)
    _seconds[scenario, name] = benchmark.stats.stats.min
    if name == "ml-wheelbase" and (scenario, "mve-cuckoo-w") in _seconds:
        benchmark.extra_info["speedup_vs_cuckoo_w"] = (_seconds[scenario, "mve-cuckoo-w"]
                                                       / _seconds[scenario, name])
