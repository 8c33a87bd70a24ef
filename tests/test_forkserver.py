"""Estimates forked from a pre-imported server (roadbench.bench.running.forkserver) against the
fresh interpreter per estimate they replace: the same numbers bit for bit, the same
isolation (module state and monkeypatches die with each estimate, undumpable processes,
timeouts and interrupts kill only the estimate), and servers that end with their block."""

from __future__ import annotations

import importlib.util
import os
import threading
import time

import numpy as np
import pytest

from roadbench.bench.running.forkserver import serving
from roadbench.bench.running.worker import run_isolated
from roadbench.scenarios.scenario import Scenario
from roadbench.scenarios.task import make_task

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="fork servers need fork()")

SCENARIO = Scenario("B", 20.0, 5.0, 3, 1, length=90.0, window=(30.0, 60.0))


@pytest.fixture(scope="module")
def task(tmp_path_factory):
    from roadbench.scenarios.cache import DriveCache

    return make_task(SCENARIO, DriveCache(tmp_path_factory.mktemp("drives")))[0]


@pytest.mark.parametrize("name", ["mve-nominal", "ekf-augmented"])
def test_forked_estimates_equal_fresh_interpreter_estimates_bit_for_bit(task, name):
    fresh = run_isolated(task, name)
    with serving():
        forked = [run_isolated(task, name) for _ in range(2)]
    assert fresh.status == "ok" and all(f.status == "ok" for f in forked)
    for f in forked:
        np.testing.assert_array_equal(f.estimate.profile, fresh.estimate.profile)
        assert f.estimate.parameters == fresh.estimate.parameters


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_each_forked_estimate_starts_from_the_servers_state_not_the_last_ones(plugins, task):
    with serving():
        a, b = (run_isolated(task, "t-counts") for _ in range(2))
        server = a.estimate.info["ppid"]
        assert _alive(server)
    assert a.status == b.status == "ok"
    ia, ib = a.estimate.info, b.estimate.info
    assert ia["ppid"] == ib["ppid"] != os.getpid()  # one server forked both
    assert ia["pid"] != ib["pid"] and ia["sid"] == ia["pid"]  # each its own session
    assert ia["calls"] == ib["calls"] == 1  # the first one's count did not carry over
    assert ia["mean_before"] == ib["mean_before"] == 2.0  # nor its patch of numpy
    assert ia["dumpable"] == ib["dumpable"] == 0  # no process can read their memory
    deadline = time.monotonic() + 120  # an event wait: generous on a loaded machine
    while _alive(server) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(server)  # the server ended with its block
    # outside a block: a fresh interpreter per estimate, as before
    c = run_isolated(task, "t-counts")
    assert c.estimate.info["ppid"] == os.getpid() and c.estimate.info["calls"] == 1


def test_timeout_and_interrupt_kill_the_forked_estimate_and_the_server_goes_on(plugins, task):
    with serving():
        # t-sleeps sleeps for an hour: only the timeout or the stop event can end it (no
        # wall-clock assert: the statuses say which one did)
        slow = run_isolated(task, "t-sleeps", timeout=1.0)
        assert slow.status == "timeout"
        stop = threading.Event()
        threading.Timer(0.5, stop.set).start()
        cut = run_isolated(task, "t-sleeps", stop=stop)
        assert cut.status == "interrupted"
        after = run_isolated(task, "t-counts")
        crashed = run_isolated(task, "t-kill")  # SIGSEGVs itself
        again = run_isolated(task, "t-counts")
    assert after.status == "ok" and again.status == "ok"
    assert after.estimate.info["ppid"] == again.estimate.info["ppid"]  # the same server
    assert crashed.status == "failed" and "SIGSEGV" in crashed.error


def test_threads_get_their_own_servers(plugins, task):
    import concurrent.futures as cf

    with serving(), cf.ThreadPoolExecutor(max_workers=2) as pool:
        barrier = threading.Barrier(2)

        def one(_):
            barrier.wait()  # both threads at once: each needs its own server
            return run_isolated(task, "t-counts")

        res = list(pool.map(one, range(2)))
    assert all(r.status == "ok" for r in res)
    assert res[0].estimate.info["ppid"] != res[1].estimate.info["ppid"]


def test_hidden_run_children_import_the_plugins_and_keep_numba_caches_private(plugins, task):
    """In a hidden run nothing a plugin binds at import may be shared by two estimates
    forked from one server: the plugin module is imported by each child (public runs:
    by the server, the control), and numba's cache directory is the child's own."""
    with serving():
        public = run_isolated(task, "t-counts")
        hidden = [run_isolated(task, "t-counts", sandbox=True) for _ in range(2)]
    assert public.status == "ok" and all(h.status == "ok" for h in hidden)
    assert public.estimate.info["imported_by"] == public.estimate.info["ppid"]  # the server
    a, b = (h.estimate.info for h in hidden)
    assert a["ppid"] == b["ppid"]  # one server forked both
    for info in (a, b):
        assert info["imported_by"] == info["pid"]  # imported in the child itself
        if importlib.util.find_spec("numba") is not None:  # the server loaded the kernels
            assert info["numba_cache"] == os.path.join(info["home"], "numba-cache")
    assert a["home"] != b["home"]
