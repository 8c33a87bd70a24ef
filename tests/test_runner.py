"""The runner: isolation, failures as rows, resumability, executors, the results store."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from roadbench import Scenario
from roadbench.bench.running.runner import REFERENCE, run
from roadbench.bench.running.store import CorruptResultsError, ResultsStore
from roadbench.scenarios.cache import DriveCache

HERE = Path(__file__).parent
TINY = [
    Scenario("C", 25.0, 5.0, 2, 0, length=30.0, window=(10.0, 20.0)),
    Scenario("B", 20.0, 0.0, 3, 1, length=30.0, window=(10.0, 20.0)),
]



@pytest.fixture
def cache(tmp_path_factory):
    return DriveCache(tmp_path_factory.getbasetemp() / "runnercache")


def test_rows_scores_and_reference(plugins, cache, tmp_path):
    s = run(["mve-nominal", "t-zero"], TINY, tmp_path, jobs=2, cache=cache, progress=False)
    df = s.results
    assert s.written == 6 and s.failed == 0 and len(df) == 6
    assert set(df["estimator"]) == {REFERENCE, "mve-nominal", "t-zero"}
    ref = df[df.estimator == REFERENCE].set_index("scenario").sort_index()
    nom = df[df.estimator == "mve-nominal"].set_index("scenario").sort_index()
    zero = df[df.estimator == "t-zero"].set_index("scenario").sort_index()
    # the reference knows the vehicle: it beats the nominal vehicle, which beats a flat road
    assert np.all(ref["rmse_m"] < nom["rmse_m"]) and np.all(nom["rmse_m"] < zero["rmse_m"])
    # a flat estimate has nRMSE = 1 exactly (RMSE of the mean-removed truth / its RMS)
    np.testing.assert_allclose(zero["nrmse"], 1.0, rtol=1e-12)
    assert np.all(ref["param_error_pct"] == 0) and np.all(zero["param_error_pct"] > 0)
    assert np.all(zero["wall_s"] > 0) and np.all(np.isfinite(zero["cpu_s"]))


def test_saved_estimates_rescore_to_the_rows(plugins, cache, tmp_path):
    """A saved estimate, scored again in this process, gives its row's numbers (a second
    path to the same scores); failures and the reference (truth-derived) are not kept."""
    from roadbench.bench.running.runner import estimate_path, load_saved_estimate
    from roadbench.bench.running.scoring import score
    from roadbench.scenarios.task import make_task

    s = run(["mve-nominal", "t-raises"], TINY, tmp_path, jobs=2, cache=cache,
            progress=False, save_estimates=True)
    df = s.results.set_index(["estimator", "scenario"])
    for sc in TINY:
        task, truth = make_task(sc, cache)
        x, est = load_saved_estimate(tmp_path, "mve-nominal", sc.id)
        np.testing.assert_array_equal(x, task.x)
        again = score(task, truth, est)
        row = df.loc[("mve-nominal", sc.id)]
        for m in ("rmse_m", "nrmse", "param_error_pct", "iri_error_pct"):
            assert again[m] == pytest.approx(row[m], rel=1e-12, nan_ok=True)
        assert set(est.parameters) == set(task.unknowns)
        assert not estimate_path(tmp_path, REFERENCE, sc.id).exists()
        assert load_saved_estimate(tmp_path, "t-raises", sc.id) is None


FAULTS = {
    "t-raises": ("failed", "RuntimeError: deliberate failure"),
    "t-nan": ("invalid", "NaN"),
    "t-inf": ("invalid", "parameter"),
    "t-shape": ("invalid", "shape"),
    "t-missing": ("invalid", "missing parameter"),
    "t-extra": ("invalid", "not asked for"),
    "t-notestimate": ("failed", "not roadbench.Estimate"),
    "t-sleeps": ("timeout", "timeout"),
    "t-busy": ("timeout", "timeout"),
    "t-memory": ("failed", "memory"),
    "t-exit": ("failed", "sys.exit(3)"),
    "t-osexit": ("failed", "exited with code 7"),
    "t-kill": ("failed", "SIGSEGV"),
}


@pytest.mark.ci  # ~11 s: a worker per fault, a timeout and a memory limit to hit
def test_every_fault_becomes_a_row_and_spares_the_others(plugins, cache, tmp_path):
    names = ["t-zero", *FAULTS, "t-chatty", "t-mutates"]
    # the timeout must spare the quick ones on a loaded machine (it counts the worker's
    # start-up too); t-sleeps and t-busy never end by themselves
    s = run(names, TINY[:1], tmp_path, jobs=2, cache=cache, timeout=20.0,
            memory_limit=3 << 30, progress=False)
    df = s.results.set_index("estimator")
    for name, (status, needle) in FAULTS.items():
        assert df.loc[name, "status"] == status, (name, df.loc[name, "error"])
        assert needle in df.loc[name, "error"], (name, df.loc[name, "error"])
    # the well-behaved ones are unaffected, including by a plugin that vandalises its task
    for name in ("t-zero", "t-chatty", "t-mutates", REFERENCE):
        assert df.loc[name, "status"] == "ok", df.loc[name, "error"]
    assert df.loc["t-mutates", "rmse_m"] == df.loc["t-zero", "rmse_m"]


def test_rerun_skips_done_and_retries_failures(plugins, cache, tmp_path):
    run(["t-zero", "t-raises"], TINY, tmp_path, cache=cache, progress=False)
    again = run(["t-zero", "t-raises"], TINY, tmp_path, cache=cache, progress=False)
    assert again.skipped == 4 and again.written == 2  # the failures are retried
    rows = ResultsStore(tmp_path).read()
    assert len(rows) == 8


@pytest.mark.ci  # ~8 s: a local Dask cluster
def test_dask_local_cluster_gives_the_same_scores(plugins, cache, tmp_path):
    pytest.importorskip("dask.distributed")
    a = run(["mve-nominal"], TINY, tmp_path / "local", cache=cache, progress=False)
    b = run(["mve-nominal"], TINY, tmp_path / "dask", cache=cache, executor="dask", jobs=2,
            progress=False)
    key = ["estimator", "scenario"]
    cols = ["rmse_m", "nrmse", "param_error_pct", "iri_est"]
    da = a.results.sort_values(key).reset_index(drop=True)
    db = b.results.sort_values(key).reset_index(drop=True)
    np.testing.assert_array_equal(da[cols].to_numpy(float), db[cols].to_numpy(float))


@pytest.mark.ci  # ~5 s: a local Dask cluster
def test_the_local_dask_workers_keep_glibcs_own_malloc_thresholds():
    """Dask sets MALLOC_TRIM_THRESHOLD_ in its workers' environment by default, which fixes
    glibc's mmap threshold (every large array a fresh mmap: one world-3 drive and its
    oracle took 1.71 s in such a worker against 0.89 s); roadbench's own LocalCluster
    drops it and keeps Dask's single-threaded BLAS."""
    pytest.importorskip("dask.distributed")
    from roadbench.bench.running.runner import _make_executor

    pool, client = _make_executor("dask", 2, None)
    try:
        envs = client.run(lambda: {k: os.environ.get(k) for k in (
            "MALLOC_TRIM_THRESHOLD_", "OPENBLAS_NUM_THREADS")})
    finally:
        client.close()
        client.cluster.close()
    assert len(envs) == 2
    assert all(e == {"MALLOC_TRIM_THRESHOLD_": None, "OPENBLAS_NUM_THREADS": "1"}
               for e in envs.values()), envs


def test_a_broken_preparing_pool_fails_its_scenarios_not_the_run():
    """A preparing process that died (killed, a crash in compiled code) breaks its pool:
    every later submission raises. Each scenario then gets a getter that raises, so its
    rows fail with the pool's error and the run goes on to the end, in order."""
    import concurrent.futures as cf
    from concurrent.futures.process import BrokenProcessPool

    from roadbench.bench.running.preparation import _prepared

    class Broken(cf.Executor):
        def submit(self, fn, /, *args, **kwargs):
            raise BrokenProcessPool("A process in the process pool was terminated abruptly")

    pending = {f"s{i}": [(REFERENCE, "1"), ("mve-nominal", "1")] for i in range(3)}
    got = list(_prepared(pending, None, Broken(), window=2))
    assert [s for s, _, _ in got] == ["s0", "s1", "s2"]
    for _, entries, get in got:
        assert entries == pending["s0"]
        with pytest.raises(BrokenProcessPool, match="terminated abruptly"):
            get()


def test_torn_last_line_is_cut_and_middle_damage_refused(tmp_path):
    store = ResultsStore(tmp_path)
    for i in range(3):
        store.append({"estimator": "e", "version": "1", "scenario": f"s{i}", "status": "ok",
                      "rmse_m": 0.1 * i})
    data = store.path.read_bytes()
    store.path.write_bytes(data[:-25])  # killed mid-write
    torn = store.path.read_bytes()
    reader = ResultsStore(tmp_path)
    rows = reader.read()
    assert [r["scenario"] for r in rows] == ["s0", "s1"] and reader.torn == 3
    assert store.path.read_bytes() == torn  # reading never writes
    assert "torn last line 3" in ResultsStore(tmp_path).repair()
    assert store.path.read_bytes() == data[:data.rindex(b"\n", 0, len(data) - 1) + 1]
    assert ResultsStore(tmp_path).repair() is None  # nothing left to repair
    lines = store.path.read_text().splitlines()
    rec = json.loads(lines[0])
    rec["row"]["rmse_m"] = 1e-9  # a doctored value: the checksum no longer matches
    lines[0] = json.dumps(rec)
    store.path.write_text("\n".join(lines) + "\n")
    with pytest.raises(CorruptResultsError, match="line 1"):
        ResultsStore(tmp_path).read()


def test_run_cuts_off_a_torn_line_and_says_so(plugins, cache, tmp_path, capsys):
    """Only a writer repairs: ``run`` cuts the torn line, reports it, and its new rows
    start on a fresh line (every line then verifies)."""
    first = run(["t-zero"], TINY[:1], tmp_path, cache=cache, reference=False,
                progress=False)
    assert first.written == 1
    store = ResultsStore(tmp_path)
    good = store.path.read_bytes()
    store.path.write_bytes(good + good[:40])  # a second row torn after 40 bytes
    second = run(["t-zero"], TINY, tmp_path, cache=cache, reference=False, progress=False)
    assert "cut off a torn last line 2" in capsys.readouterr().err
    assert second.written == 1 and second.skipped == 1
    assert [r["scenario"] for r in ResultsStore(tmp_path).read()] == [s.id for s in TINY]
    assert store.path.read_bytes().startswith(good)


def _cli(*args, env=None):
    exe = Path(sys.executable).parent / "roadbench"
    return subprocess.Popen([str(exe), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env=env, text=True)


@pytest.mark.ci  # 20-30 s: run by .ci/run (-m ci), out of the default run
def test_sigkill_and_resume_loses_and_duplicates_nothing(tmp_path):
    env = {**os.environ, "ROADBENCH_CACHE": str(tmp_path / "cache")}
    out = tmp_path / "run"
    args = ["run", "--suite", "quick-v1", "--estimator", "mve-nominal", "--out", str(out),
            "--quiet", "--jobs", "2"]
    rng = np.random.default_rng(0)
    kills = 0
    for _ in range(5):
        p = _cli(*args, env=env)
        time.sleep(rng.uniform(1.0, 4.0))  # a random point of the run
        if p.poll() is None:
            p.send_signal(signal.SIGKILL)
            kills += 1
        p.wait()
        # after each kill the store reads back whole: no corrupted and no doubled ok row
        ok = [(r["estimator"], r["scenario"]) for r in ResultsStore(out).read()
              if r["status"] == "ok"]
        assert len(ok) == len(set(ok))
    final = _cli(*args, env=env)
    assert final.wait() == 0, final.stderr.read()
    rows = ResultsStore(out).read()
    keys = [(r["estimator"], r["scenario"]) for r in rows]
    assert len(set(keys)) == 10 and len(keys) == 10  # 5 scenarios x (reference + 1)
    print(f"SIGKILLs delivered: {kills}")
    assert all(r["status"] == "ok" for r in rows) and kills >= 1


def _has_run(arrays, needle):
    for a in arrays:
        starts = np.flatnonzero(a == needle[0])
        for i in starts:
            if i + needle.size <= a.size and np.array_equal(a[i:i + needle.size], needle):
                return True
    return False


def test_truth_isolation_a_snooping_plugin_finds_nothing(plugins, cache, tmp_path, monkeypatch):
    """The plugin searches gc objects, frames, globals, environment and the files of the
    run directory; the parent checks the dump for the true parameters and profile."""
    dump = tmp_path / "snoop"
    out = tmp_path / "run"
    monkeypatch.setenv("ROADBENCH_SNOOP_OUT", str(dump))
    monkeypatch.setenv("ROADBENCH_SNOOP_DIR", str(out))
    run(["t-zero"], TINY[:1], out, cache=cache, progress=False)  # rows already in the run dir
    s = run(["t-snoop"], TINY[:1], out, cache=cache, progress=False)
    assert s.failed == 0
    from roadbench import make_task

    task, truth = make_task(TINY[0], cache)
    with np.load(str(dump) + ".npz") as z:
        scalars = z["scalars"]
        arrays = [z[k] for k in z.files if k != "scalars"]
    texts = (tmp_path / "snoop.txt").read_text()
    # controls: the search does find what the plugin was legitimately given
    assert _has_run(arrays, task.measurements["acc_front"].to_numpy()[:32])
    assert np.any(scalars == task.nominal.Mv) or _has_run(arrays, np.array([task.nominal.Mv]))
    # the hidden truth is nowhere
    for p, v in truth.parameters.items():
        assert not np.any(scalars == v), p
        assert not _has_run(arrays, np.array([v])), p
        assert f"{v:.10g}" not in texts and repr(v) not in texts, p
    for col in range(2):
        assert not _has_run(arrays, truth.profile[:32, col])
        assert not _has_run(arrays, truth.profile[500:532, col])
    assert not _has_run(arrays, truth.states[:32, 6])


@pytest.mark.ci  # 20-30 s: run by .ci/run (-m ci), out of the default run
def test_quick_suite_identical_sequential_two_processes_and_dask_four_workers(cache, tmp_path):
    pytest.importorskip("dask.distributed")
    from roadbench import suite

    scenarios = suite("quick-v1")
    runs = {
        "sequential": run(["mve-nominal"], scenarios, tmp_path / "seq", jobs=1, cache=cache,
                          progress=False),
        "two": run(["mve-nominal"], scenarios, tmp_path / "two", jobs=2, cache=cache,
                   progress=False),
        "dask4": run(["mve-nominal"], scenarios, tmp_path / "dask", jobs=4, executor="dask",
                     cache=cache, progress=False),
    }
    key = ["estimator", "scenario"]
    cols = ["rmse_m", "nrmse", "rmse_raw_m", "param_error_pct", "iri_est", "iri_true"]
    frames = {k: v.results.sort_values(key).reset_index(drop=True) for k, v in runs.items()}
    assert len(frames["sequential"]) == 10 and (frames["sequential"]["status"] == "ok").all()
    for k in ("two", "dask4"):
        assert frames[k][key].equals(frames["sequential"][key])
        np.testing.assert_array_equal(frames[k][cols].to_numpy(float),
                                      frames["sequential"][cols].to_numpy(float))
