"""What the hidden run's sandbox costs per estimate (pytest-benchmark, opt-in with -m bench).

One estimate of ``t-zero`` (a flat road: the estimator's own work is nil, so what is
timed is the boundary) on a u8 task, two ways in the same run and the same group:

- ``public``: the public runs' worker, :func:`roadbench.bench.running.worker.run_isolated`
  forked from a pre-imported server (:func:`roadbench.bench.running.forkserver.serving`), as
  ``roadbench run`` does without a key;
- ``sandbox``: :meth:`roadbench.bench.running.sandbox.Sandbox.estimate`, a fresh cell of the
  bubblewrap server in new namespaces with its own tmpfs, the task and answer over pipes.

Both servers are started and warmed up before the timing, as in a run, where they are
started once per thread. The added cost is the difference of the two measured means
(``extra_info["added_ms"]``, on the sandbox's row), asserted at most 50 ms; no wall
clock constant is compared with one measurement.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from roadbench.scenarios.cache import DriveCache
from roadbench.scenarios.task import make_task

pytestmark = pytest.mark.bench

SCN = "A-v15-n10-u8-s0"
ESTIMATOR = "t-zero"
ROUNDS = 30
MAX_ADDED_S = 0.050
_means: dict[str, float] = {}


@pytest.fixture(scope="module")
def task(tmp_path_factory):
    return make_task(SCN, DriveCache(tmp_path_factory.mktemp("bench-sandbox")))[0]


def _check(res, task) -> None:
    assert res.status == "ok", res.error
    assert res.estimate.profile.shape == (task.n_samples, 2)
    assert np.all(res.estimate.profile == 0.0)


@pytest.mark.benchmark(group="estimate-boundary")
def test_public_worker(benchmark, plugins, task):
    from roadbench.bench.running.forkserver import serving
    from roadbench.bench.running.worker import run_isolated

    with serving():
        _check(run_isolated(task, ESTIMATOR), task)  # the server starts here
        res = benchmark.pedantic(run_isolated, args=(task, ESTIMATOR), rounds=ROUNDS,
                                 iterations=1, warmup_rounds=2)
    _check(res, task)
    _means["public"] = benchmark.stats.stats.mean


@pytest.mark.skipif(shutil.which("bwrap") is None, reason="bubblewrap (bwrap) is not installed")
@pytest.mark.benchmark(group="estimate-boundary")
def test_sandbox(benchmark, plugins, task):
    from roadbench.bench.running.sandbox import sandboxing

    with sandboxing() as box:
        assert ESTIMATOR in box.discover()
        _check(box.estimate(task, ESTIMATOR), task)  # the server starts here
        res = benchmark.pedantic(box.estimate, args=(task, ESTIMATOR), rounds=ROUNDS,
                                 iterations=1, warmup_rounds=2)
    _check(res, task)
    mean = benchmark.stats.stats.mean
    if "public" not in _means:
        pytest.skip("the public worker was not measured in this run (run the module)")
    added = mean - _means["public"]
    benchmark.extra_info["public_mean_ms"] = 1e3 * _means["public"]
    benchmark.extra_info["added_ms"] = 1e3 * added
    benchmark.extra_info["ratio"] = mean / _means["public"]
    assert added <= MAX_ADDED_S, f"the sandbox adds {1e3 * added:.1f} ms per estimate"
