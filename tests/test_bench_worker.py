"""The cost of starting an estimate's worker process (pytest-benchmark, opt-in with
-m bench; one group, so the table shows the ratio): a fresh interpreter per estimate (the
reference, how every estimate ran before roadbench.bench.running.forkserver) against a child forked
from a pre-imported server, both running the trivial ``t-zero`` on the same task and
``mve-nominal`` (whose numba kernels the fresh interpreter must load from the cache)."""

from __future__ import annotations

import pytest

from roadbench.bench.running.forkserver import serving
from roadbench.bench.running.worker import run_isolated
from roadbench.scenarios.scenario import Scenario
from roadbench.scenarios.task import make_task

pytestmark = pytest.mark.bench


@pytest.fixture(scope="module")
def task():
    return make_task(Scenario("B", 20.0, 5.0, 3, 1, length=90.0, window=(30.0, 60.0)))[0]


@pytest.mark.benchmark(group="worker-start")
@pytest.mark.parametrize("estimator", ["t-zero", "mve-nominal"])
@pytest.mark.parametrize("mode", ["fresh interpreter (reference)", "forked from a server"])
def test_worker_start(benchmark, plugins, task, estimator, mode):
    def once():
        return run_isolated(task, estimator)

    if mode.startswith("forked"):
        with serving():
            once()  # the server starts once per thread and run
            res = benchmark.pedantic(once, rounds=10, iterations=1, warmup_rounds=1)
    else:
        res = benchmark.pedantic(once, rounds=10, iterations=1, warmup_rounds=1)
    assert res.status == "ok"
