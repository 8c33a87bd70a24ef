"""Issue 13, results integrity: a result is keyed by the content of what determined it,
bad vehicle files are bad input, an all-failed run reports its failures, Ctrl-C keeps
every finished row, outputs are checked before work, --quiet is quiet, and inputs
without physical sense are refused.

Each regression test here failed on the code before the fix (checked by running it on
commit 03014d2; the failure each one saw is noted in its docstring)."""

import json
import os
import signal
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from roadbench import HalfCar, Scenario
from roadbench.bench.running.runner import REFERENCE, run
from roadbench.bench.running.store import ResultsStore, row_key
from roadbench.cli import main
from roadbench.scenarios.cache import DriveCache

HERE = Path(__file__).parent
ROOT = HERE.parent
SID = "C-v25-n5-u2-s0"  # a full-length scenario id for the command line


def tiny(vehicle: str = "nominal", seed: int = 0) -> Scenario:
    return Scenario("C", 25.0, 5.0, 2, seed, length=30.0, window=(10.0, 20.0), vehicle=vehicle)



@pytest.fixture
def cache(tmp_path_factory):
    return DriveCache(tmp_path_factory.getbasetemp() / "integritycache")


@pytest.fixture
def cli_cache(tmp_path_factory, monkeypatch):
    """A drive cache shared by the command-line tests of this module."""
    path = tmp_path_factory.getbasetemp() / "integritycache"
    monkeypatch.setenv("ROADBENCH_CACHE", str(path))
    return path


# ------------------------------------------------------------------ 1. keys by content
def test_editing_the_vehicle_file_reruns_instead_of_reusing(plugins, cache, tmp_path):
    """Old code: the rerun wrote 0 rows, '2 already done' (the key held the file name)."""
    car = tmp_path / "car.toml"
    car.write_text(HalfCar.nominal().to_toml())
    out = tmp_path / "run"
    first = run(["t-zero"], [tiny(str(car))], out, cache=cache, progress=False)
    assert first.written == 2
    car.write_text(HalfCar.nominal().replace(Mv=15000.0).to_toml())
    second = run(["t-zero"], [tiny(str(car))], out, cache=cache, progress=False)
    assert (second.written, second.skipped) == (2, 0)
    rows = ResultsStore(out).read()
    ref = [r for r in rows if r["estimator"] == REFERENCE]
    # a different vehicle really was driven: the reference's score changed
    assert len(ref) == 2 and ref[0]["rmse_m"] != ref[1]["rmse_m"]
    # the key is the content, not the name: the same parameters under another name are
    # already done, and the original file's rows are still there to be found
    twin = tmp_path / "same-car-other-name.toml"
    twin.write_text(car.read_text())
    third = run(["t-zero"], [tiny(str(twin))], out, cache=cache, progress=False)
    assert (third.written, third.skipped) == (0, 2)


def test_the_options_are_part_of_the_key_and_shown(plugins, cache, tmp_path):
    """Old code: a non-default budget was 'already done' (options were not in the key)."""
    run(["t-zero"], [tiny()], tmp_path, cache=cache, progress=False)
    again = run(["t-zero"], [tiny()], tmp_path, cache=cache, progress=False,
                options={"t-zero": {"budget": 7}})
    assert (again.written, again.skipped) == (1, 1)  # the reference has no options
    shown = sorted(r["options"] for r in ResultsStore(tmp_path).read()
                   if r["estimator"] == "t-zero")
    assert shown == ["{\"budget\":7}", "{}"]
    same = run(["t-zero"], [tiny()], tmp_path, cache=cache, progress=False,
               options={"t-zero": {"budget": 7}})
    assert (same.written, same.skipped) == (0, 2)


def test_the_key_is_a_hash_of_named_fields_that_old_rows_keep():
    """A field added later (None for old rows) leaves every existing key unchanged; the
    vehicle's file name does not enter the key, its parameters do."""
    from roadbench.bench.running.store import fingerprint, key_fields

    nominal = fingerprint(HalfCar.nominal().as_dict())
    old = {"scenario": "A-v15-n10-u8-s0", "estimator": "e", "version": "1",
           "roadbench_version": "0.1.0", "vehicle": "nominal"}
    new = {**old, "options": "{}", "vehicle_sha256": nominal, "vehicle": "my-car.toml"}
    assert row_key(old) == row_key(new)
    assert key_fields(new)["vehicle"] == nominal
    worn = fingerprint(HalfCar.nominal().replace(Mv=17735.000000001).as_dict())
    assert row_key({**new, "vehicle_sha256": worn}) != row_key(new)
    assert row_key({**new, "options": "{\"budget\": 3}"}) != row_key(new)


@pytest.mark.parametrize("directory", ["leaderboard/runs/standard-v1", "leaderboard/runs/standard",
                                       "leaderboard/paper/runs"])
def test_committed_stores_load_with_one_row_per_old_key(directory):
    """The committed stores were written with the old key (stored in each line): they
    load with exactly one row per old key; but a
    run of today's code does not take them as done: nothing recorded which code computed
    them (only a release number), so they are recomputed once (roadbench._code)."""
    from roadbench.bench.running.rows import _base_row
    from roadbench.bench.running.store import fingerprint

    store = ResultsStore(ROOT / directory)
    lines = [json.loads(x) for x in store.path.read_text().splitlines() if x.strip()]
    assert len(store.latest()) == len({rec["key"] for rec in lines})
    row = lines[0]["row"]
    scenario = Scenario.parse(row["scenario"])
    base = _base_row(scenario, row["estimator"], str(row["version"]), {},
                     fingerprint(scenario.nominal_vehicle().as_dict()))
    assert "code" not in row and base["code"]
    assert row_key(base) not in store.completed()
    assert row_key({**base, "code": None, "roadbench_version": row["roadbench_version"]}
                   ) in store.completed()  # the control: only the code record differs


def test_ci_check_of_the_committed_run_against_its_baseline_passes(capsys):
    assert main(["check", str(ROOT / "leaderboard/runs/standard-v1"), "--baseline",
                 str(ROOT / "leaderboard/paper-world/baseline.csv")]) == 0
    assert "no accuracy regression" in capsys.readouterr().out


# ------------------------------------------------------------------ 2. bad vehicle files
@pytest.mark.parametrize("content, needle", [
    (HalfCar.nominal().to_toml().replace("Mv = 17735.0", "Mv = -3"),
     "vehicle parameter Mv must be positive and finite, got -3.0"),
    ("Mv = 15000.0\n", "vehicle is missing parameter(s): Iv, m1, m2, ks1"),
])
def test_a_bad_vehicle_file_is_bad_input_before_any_work(tmp_path, capsys, content, needle):
    """Old code: Mv = -3 gave failed rows, then a KeyError traceback, exit 1; a file with
    only Mv gave failed rows and exit 0."""
    car = tmp_path / "car.toml"
    car.write_text(content)
    out = tmp_path / "run"
    code = main(["run", "--scenario", SID, "--vehicle", str(car), "--estimator",
                 "mve-nominal", "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and needle in err[0], err
    assert not out.exists()  # nothing was started


# ------------------------------------------------------------------ 3. all failed
def test_an_all_failed_run_prints_its_failures_table(plugins, cli_cache, tmp_path, capsys,
                                                    monkeypatch):
    """Old code: KeyError: 'rmse_m' in the summary. (The score's lower anchor, which
    ``roadbench run`` adds when it is installed, is taken away so that every row fails.)"""
    monkeypatch.setattr("roadbench.bench.running.anchors.LOWER", "no-such-anchor")
    code = main(["run", "--scenario", SID, "--estimator", "t-raises", "--no-reference",
                 "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert code == 0
    assert "no estimate succeeded" in out and "failures (1):" in out
    assert f"  t-raises  {SID}  failed: RuntimeError: deliberate failure" in out


def test_a_run_with_some_failures_shows_the_table_and_the_failures(plugins, cli_cache, tmp_path,
                                                                   capsys):
    assert main(["run", "--scenario", SID, "--estimator", "t-zero", "--estimator", "t-raises",
                 "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "estimator" in out and "score" in out and "failures (" in out
    assert "deliberate" in out


# ------------------------------------------------------------------ 4. Ctrl-C
def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupt_stops_promptly_keeps_finished_rows_exit_130(tmp_path, sig, cli_cache):
    """Old code: after SIGINT the runner waited for the sleeping worker (an hour here)."""
    env = {**os.environ, "ROADBENCH_CACHE": str(cli_cache),
           "PYTHONPATH": os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")]),
           "ROADBENCH_PLUGIN_MODULES": "roadbench_testplugins"}
    out = tmp_path / "run"
    exe = Path(sys.executable).parent / "roadbench"
    args = [str(exe), "run", "--scenario", SID, "--scenario", "C-v25-n5-u2-s1",
            "--estimator", "t-sleeps", "--estimator", "t-zero", "--jobs", "3",
            "--out", str(out), "--quiet"]
    # SIGINT as a terminal sends it: a shell without job control starts background
    # commands (`bash .ci/run &`) with SIGINT ignored, and the run would inherit that
    p = subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, preexec_fn=_default_sigint)
    store = ResultsStore(out)
    deadline = time.monotonic() + 240
    try:
        # wait for the six quick rows (the reference, the mve-nominal anchor and t-zero
        # of both scenarios); t-sleeps sleeps for an hour
        while time.monotonic() < deadline and p.poll() is None:
            if store.path.exists() and len(store.read()) >= 6:
                break
            time.sleep(0.2)
        assert p.poll() is None, p.communicate()
        before = store.read()
        assert len(before) == 6 and "t-sleeps" not in {r["estimator"] for r in before}
        t0 = time.monotonic()
        p.send_signal(sig)
        code = p.wait(timeout=300)  # t-sleeps sleeps an hour: only the signal ends it
        elapsed = time.monotonic() - t0
    finally:
        if p.poll() is None:  # never leave a run (and its sleeping worker) behind
            p.kill()
            p.wait()
    err = p.stderr.read()
    print(f"{signal.Signals(sig).name} to exit: {elapsed:.2f} s")
    assert code == 130, err
    rows = store.read()
    assert rows == before  # every finished row kept; the interrupted workers are no rows
    assert "interrupted: 6 finished row(s) kept" in err and "rerun the same" in err
    assert all(r["status"] == "ok" for r in rows)


def test_rows_finishing_after_the_interrupt_are_kept(plugins, cache, tmp_path):
    """An estimate that finished while Ctrl-C landed is recorded (old code lost it: the
    KeyboardInterrupt left the loop before the finished future was drained)."""
    import concurrent.futures as cf

    class CtrlCOnSecondSubmit(cf.Executor):
        """Runs the first task at once; Ctrl-C arrives while submitting the second."""

        def __init__(self):
            self.n = 0

        def submit(self, fn, *args, **kwargs):
            self.n += 1
            if self.n == 2:
                raise KeyboardInterrupt
            fut = cf.Future()
            fut.set_result(fn(*args, **kwargs))
            return fut

    with pytest.raises(KeyboardInterrupt) as exc:  # RunInterrupted is one
        run(["t-zero", "t-sleeps"], [tiny()], tmp_path, cache=cache, progress=False,
            executor=CtrlCOnSecondSubmit())
    rows = ResultsStore(tmp_path).read()
    assert {r["estimator"] for r in rows} == {REFERENCE, "t-zero"}
    assert all(r["status"] == "ok" for r in rows) and exc.value.summary.written == 2


def test_the_run_never_waits_inside_the_futures_own_locks(plugins, cache, tmp_path,
                                                          monkeypatch):
    """``concurrent.futures.wait`` takes every future's lock in a Python loop; a Ctrl-C
    landing there left a lock held, the worker finishing that future blocked for ever and
    the interpreter hung at exit joining it (once in CI: SIGINT, no exit in 300 s). The run
    waits on a queue its futures' done callbacks fill: here ``wait`` would fail the run."""
    import concurrent.futures as cf

    def no_wait(*args, **kwargs):
        raise AssertionError("the run called concurrent.futures.wait")

    monkeypatch.setattr(cf, "wait", no_wait)
    summary = run(["t-zero", "mve-nominal"], [tiny()], tmp_path, cache=cache, jobs=2,
                  progress=False)
    rows = ResultsStore(tmp_path).read()
    assert summary.written == len(rows) == 3 and summary.failed == 0
    assert {r["estimator"] for r in rows} == {REFERENCE, "t-zero", "mve-nominal"}


# ------------------------------------------------------------------ 5. output paths
def test_simulate_checks_the_destination_before_simulating(capsys):
    """Old code: simulated first, then failed naming a temporary file."""
    code = main(["simulate", "--out", "/no/such/dir/drive.npz"])
    cap = capsys.readouterr()
    assert code == 2 and "simulated" not in cap.out
    assert cap.err.strip() == ("roadbench simulate: error: cannot write --out "
                               "/no/such/dir/drive.npz: directory /no/such/dir does not exist")


# ------------------------------------------------------------------ 10. quiet, logs
def test_quiet_prints_nothing_and_logs_get_a_line_per_task(plugins, cli_cache, tmp_path,
                                                           capsys):
    """Old code: --quiet printed the summary line; without a terminal the tqdm bar
    wrote its carriage-return updates into the log."""
    assert main(["run", "--scenario", SID, "--estimator", "t-zero", "--out",
                 str(tmp_path / "q"), "--quiet"]) == 0
    cap = capsys.readouterr()
    assert cap.out == "" and cap.err == ""
    assert main(["run", "--scenario", SID, "--scenario", "C-v25-n5-u2-s1", "--estimator",
                 "t-zero", "--out", str(tmp_path / "log")]) == 0
    err = capsys.readouterr().err
    assert "\r" not in err
    lines = [ln for ln in err.splitlines() if ln.startswith("roadbench run: [")]
    # t-zero, the reference and the score's lower anchor (mve-nominal) on two scenarios
    assert len(lines) == 6 and lines[-1].startswith("roadbench run: [6/6] ")


# ------------------------------------------------------------------ 12. physical sense
@pytest.mark.parametrize("argv, needle", [
    (["simulate", "--speed", "1e-9"], "the drive needs about"),
    (["simulate", "--dt", "1"], "beyond the Nyquist limit of the vehicle's highest natural "
                                "frequency (15.1 Hz, wheel hop)"),
    (["simulate", "--length", "1"], "must be longer than the wheelbase (3 m)"),
    (["simulate", "--speed", "1000"], "beyond any road vehicle"),
    (["run", "--scenario", "A-v1000-n10-u8-s0", "--estimator", "mve-nominal"],
     "speed 1000 m/s (3600 km/h) is beyond any road vehicle"),
])
def test_physically_meaningless_input_is_one_line_exit_2(argv, needle, capsys, tmp_path):
    """Old code: --speed 1e-9 ended in an ArrayMemoryError traceback; the rest ran."""
    code = main([*argv, "--out", str(tmp_path / ("d.npz" if argv[0] == "simulate" else "r"))])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and needle in err[0], err


def test_a_coarse_step_is_a_warning_not_an_error(capsys):
    assert main(["simulate", "--dt", "0.01", "--rigid", "--length", "30"]) == 0
    err = capsys.readouterr().err
    assert "warning: dt = 0.01 s samples the 15.1 Hz wheel hop only 6.6 times" in err


def test_nyquist_limit_is_the_highest_natural_frequency():
    """The limit is 1 / (2 f_max) of the undamped frequencies (second method: the
    eigenvalues of the state matrix, whose largest modulus is 2 pi f_max)."""
    from roadbench.physics.simulator import drive_checks

    car = HalfCar.nominal()
    f_max = np.sqrt(np.max(np.linalg.eigvals(car.stiffness_matrix() @ np.linalg.inv(
        car.mass_matrix())).real)) / (2 * np.pi)
    assert f_max == pytest.approx(15.08, abs=0.01)
    limit = 1 / (2 * f_max)
    assert drive_checks(car, 15.0, limit * 0.999, 140.0, 300)[0] == []
    assert drive_checks(car, 15.0, limit * 1.001, 140.0, 300)[0]


@pytest.mark.parametrize("length, speed", [(30.0, 25.0), (60.0, 10.0)])
def test_memory_estimate_bounds_the_traced_peak(length, speed):
    """The estimate made before allocating is an upper bound of the peak that
    tracemalloc measures, and not wildly above it (at most 3x)."""
    from roadbench.physics.pavement import Pavement
    from roadbench.physics.simulator import default_modes, drive_memory_bytes, simulate

    pav = Pavement(L=length)
    tracemalloc.start()
    try:
        drive = simulate(pavement=pav, speed=speed)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    est = drive_memory_bytes(drive.n_samples, default_modes(pav))
    assert peak <= est <= 3 * peak, (peak, est)


@pytest.mark.ci  # a few drives and estimates
@pytest.mark.parametrize("board, scenario, optimiser", [
    ("leaderboard/runs/standard", "w2-A-v25-n5-u8-car-mems-s0", None),
    ("leaderboard/runs/standard", "w2-C-v10-n0-u8-truck-lab-s1", "mve-cuckoo-w"),
    ("leaderboard/runs/standard-v1", "A-v15-n10-u8-s0", "mve-cuckoo"),
    ("leaderboard/runs/standard-v1", "C-v5-n5-u5-s1", None),
])
def test_committed_rows_reproduce(board, scenario, optimiser, tmp_path):
    """A public board is only reproducible if re-running a row gives its committed numbers:
    to the bit in the environment the row records (tests/reproducibility.py; the lock's
    versions on the same CPU class), elsewhere (and for rows that predate the record) to
    1e-8 relative, 1e-6 for an optimiser's row (tests/reproducibility.py says why). The
    reference is the committed store; re-run here through the runner (forked workers) for
    the fast baselines. It fails on a numerical change that kept the
    estimator's version: the paper world's `mve-nominal` rows differed in the 15th digit
    from a re-run until they were recomputed (the compiled MVE loop had not been
    versioned). One optimiser row per board too (their objective kernels are the ones most
    often rewritten for speed)."""
    import reproducibility as rep

    from roadbench._environment import parse
    from roadbench.bench.reporting.leaderboard import newest_per_place
    from roadbench.bench.running.plugins import get_estimator

    # the board's row of each place (a store resumed after a code change holds both)
    committed = newest_per_place(ResultsStore(ROOT / board).frame()
                                 ).set_index(["estimator", "scenario"])
    names = ["mve-nominal", "ekf-augmented"] + ([optimiser] if optimiser else [])
    # a row of an older version of an estimator is that version's: re-running the current
    # one gives a new row, not the old one (ekf-augmented version 1's rows are reproduced
    # by version 2's options in tests/test_ekf.py)
    names = [n for n in names
             if str(committed.loc[(n, scenario)]["version"]) == str(get_estimator(n).version)]
    assert "mve-nominal" in names
    again = run(names, [scenario], tmp_path, jobs=2, progress=False, reference=False,
                oracle=False).results.set_index(["estimator", "scenario"])
    worst = {}
    for name in names:
        new, old = again.loc[(name, scenario)], committed.loc[(name, scenario)]
        assert str(new["version"]) == str(old["version"])
        exact, _why = rep.bit_for_bit(parse(old.get("environment")))
        for col in ("nrmse", "rmse_m", "rmse_front_m", "rmse_rear_m", "param_error_pct",
                    "iri_est"):
            a, b = float(new[col]), float(old[col])
            if exact:
                assert a == b, (name, col)
            else:
                rtol = rep.RTOL_OPTIMISER if name == optimiser else rep.RTOL
                worst[name, col] = abs(a - b) / abs(b)
                assert a == pytest.approx(b, rel=rtol), (name, col)
    print("largest relative deviation from the committed rows:",
          max(worst.values(), default=0.0))
