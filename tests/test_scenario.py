"""Scenario ids, hidden truth, suites and the drive cache."""

import dataclasses
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from roadbench import Scenario, make_task, suite
from roadbench.physics.vehicle import HalfCar
from roadbench.scenarios.cache import DriveCache
from roadbench.scenarios.scenario import UNKNOWN_ORDER, unknown_set

ids = st.builds(
    lambda c, v, n, u, s: f"{c}-v{v}-n{n}-u{u}-s{s}",
    st.sampled_from("ABCDEFGH"),
    st.one_of(st.integers(1, 60).map(str), st.sampled_from(["2.5", "12.25", "0.5"])),
    st.one_of(st.integers(0, 50).map(str), st.sampled_from(["2.5", "0.1"])),
    st.integers(0, 12),
    st.integers(0, 10**9),
)


@given(ids)
@settings(max_examples=200, deadline=None)
def test_id_round_trip(text):
    s = Scenario.parse(text)
    assert s.id == text
    assert Scenario.parse(s.id) == s and hash(Scenario.parse(s.id)) == hash(s)


@given(st.text(max_size=30))
@settings(max_examples=300, deadline=None)
def test_arbitrary_text_is_rejected_or_round_trips(text):
    try:
        s = Scenario.parse(text)
    except ValueError as exc:
        assert "\n" not in str(exc)
        return
    assert Scenario.parse(s.id) == s


@pytest.mark.parametrize(
    "bad, why",
    [
        ("A-v15-n10-u8", "malformed"),
        ("Z-v15-n10-u8-s0", "malformed"),
        ("a-v15-n10-u8-s0x", "malformed"),
        ("A-v0-n10-u8-s0", "speed must be positive"),
        ("A-v15-n10-u13-s0", "unknowns must be 0..12"),
        ("A-v-15-n10-u8-s0", "malformed"),
        ("", "malformed"),
    ],
)
def test_malformed_ids_name_the_problem(bad, why):
    with pytest.raises(ValueError, match=why):
        Scenario.parse(bad)


def test_unknown_sets_of_the_paper():
    assert set(unknown_set(5)) == {"Mv", "Iv", "ks1", "cs1", "cs2"}  # Table 6
    assert set(unknown_set(8)) == set(UNKNOWN_ORDER) - {"m1", "m2", "a1", "a2"}  # Table 7


def test_wear_is_within_range_only_for_unknowns_and_shared_across_noise_and_speed():
    s = Scenario.parse("A-v15-n10-u5-s3")
    f = s.wear_factors()
    for p, v in f.items():
        if p in s.unknowns:
            assert 0.8 <= v <= 1.2 and v != 1.0
        else:
            assert v == 1.0
    assert Scenario.parse("A-v25-n0-u8-s3").wear_factors()["Mv"] == f["Mv"]
    nominal, true = HalfCar.nominal(), s.true_vehicle()
    assert true.Mv == pytest.approx(nominal.Mv * f["Mv"])
    lo, hi = s.bounds()["Mv"]
    assert lo == pytest.approx(0.6 * nominal.Mv) and hi == pytest.approx(1.4 * nominal.Mv)


def test_suites():
    assert 4 <= len(suite("quick-v1")) <= 6
    assert {s.world for s in suite("quick")} == {2}
    new = suite("standard")
    # 2 x 2 x 2 x 4 x 3 conditions x 4 seeds; each id its own road (seeds 0-3)
    assert len(new) == 384 and len({s.id for s in new}) == 384 and {s.world for s in new} == {2}
    assert {s.seed for s in new} == {0, 1, 2, 3}
    assert {s.id for s in suite("quick")} <= {s.id for s in new}  # CI checks quick on it
    assert {s.vehicle for s in new} == {"paper", "car", "suv", "truck"}
    assert {s.sensor for s in new} == {"ideal", "lab", "mems"}
    # every grade of the standard suite has the displacement channels the MVE needs
    assert all("disp_front" in s.channels for s in new)
    std = suite("standard-v1")  # the paper's world, as at f199aa3
    assert len(std) == 108 and len({s.id for s in std}) == 108 and {s.world for s in std} == {1}
    assert {s.noise_pct for s in std} == {0, 5, 10} and {s.speed for s in std} == {5, 15, 25}
    assert {s.n_unknowns for s in std} == {5, 8} and {s.seed for s in std} == {0, 1}
    with pytest.raises(ValueError, match="unknown suite"):
        suite("huge")


def test_task_window_and_prior(tmp_path):
    task, truth = make_task("A-v15-n10-u8-s0", DriveCache(tmp_path))
    # the paper's window: front wheel from 60 to 100 m, 15 m/s, dt 0.0005 s
    assert task.n_samples == 5334 and task.x[0] == pytest.approx(60.0)
    assert truth.profile.shape == (5334, 2)
    # the prior mean is the true state plus a draw with the stated covariance
    z = (task.x0_mean - truth.states[0]) / np.sqrt(np.diag(task.x0_cov))
    assert np.all(np.abs(z) < 5) and np.any(z != 0)
    # the noise is p % of the channel RMS
    clean = truth.drive.accelerations[task.window[0]:task.window[1], 0]
    noisy = task.measurements["acc_body"].to_numpy()
    full_rms = np.sqrt(np.mean(truth.drive.accelerations[:, 0] ** 2))
    assert np.std(noisy - clean) == pytest.approx(0.1 * full_rms, rel=0.05)


def _measure_in_subprocess(cache_dir):
    code = (
        "import sys, hashlib; from roadbench import make_task;"
        "from roadbench.scenarios.cache import DriveCache;"
        f"t,_ = make_task('B-v25-n5-u5-s1', DriveCache({str(cache_dir)!r}, enabled=False));"
        "sys.stdout.write(hashlib.sha256(t.record.to_numpy().tobytes()).hexdigest())"
    )
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True).stdout


def test_bit_identical_measurements_in_two_processes(tmp_path):
    a = _measure_in_subprocess(tmp_path)
    b = _measure_in_subprocess(tmp_path)
    assert len(a) == 64 and a == b


def test_cache_hits_on_second_run_and_clears(tmp_path):
    cache = DriveCache(tmp_path)
    t1, _ = make_task("C-v25-n0-u5-s0", cache)
    assert (cache.hits, cache.misses) == (0, 1)
    t2, _ = make_task("C-v25-n10-u5-s0", cache)  # noise differs: the same drive
    assert (cache.hits, cache.misses) == (1, 1)
    t3, _ = make_task("C-v25-n0-u5-s0", cache)
    np.testing.assert_array_equal(t1.record.to_numpy(), t3.record.to_numpy())
    assert cache.clear() == 1 and not list(tmp_path.glob("*.npz"))


def test_corrupt_cache_file_is_a_miss(tmp_path):
    cache = DriveCache(tmp_path)
    make_task("C-v25-n0-u5-s0", cache)
    (f,) = tmp_path.glob("*.npz")
    f.write_bytes(f.read_bytes()[:1000])
    make_task("C-v25-n0-u5-s0", cache)
    assert cache.misses == 2


def test_cache_is_safe_against_concurrent_writers(tmp_path):
    """Writers racing on one key (processes, via the atomic rename) never leave a file a
    reader cannot load, and never a half-written one."""
    import multiprocessing as mp

    cache = DriveCache(tmp_path)
    _, truth = make_task("C-v25-n0-u5-s0", cache)
    description = {"race": 1}
    ctx = mp.get_context("fork")
    procs = [ctx.Process(target=_hammer, args=(tmp_path, description, truth.drive))
             for _ in range(3)]
    for p in procs:
        p.start()
    reads = 0
    while any(p.is_alive() for p in procs):
        got = cache.get(description)
        if got is not None:
            np.testing.assert_array_equal(got.force, truth.drive.force)
            reads += 1
    for p in procs:
        p.join()
        assert p.exitcode == 0
    assert reads > 0 and not list(tmp_path.glob(".*.tmp"))


def _hammer(directory, description, drive):
    cache = DriveCache(directory)
    for _ in range(15):
        cache.put(description, drive)


def test_explicit_unknown_set_wears_only_those_and_keeps_each_factor():
    """A chosen set (Table 5's second column) wears exactly those parameters, each by the
    same factor as in the default sets (one draw per parameter in a fixed order)."""
    chosen = ("Mv", "Iv", "cs1", "ks2", "cs2")
    s = Scenario("A", 15.0, 0.0, 5, 3, unknowns=chosen)
    full = Scenario.parse("A-v15-n0-u12-s3").wear_factors()
    f = s.wear_factors()
    assert s.unknowns == chosen and s.id == "A-v15-n0-u5-s3"
    assert s != Scenario.parse("A-v15-n0-u5-s3")  # different problem, same id
    for p, v in f.items():
        assert v == (full[p] if p in chosen else 1.0)
    # a default set carried over by dataclasses.replace follows the new count
    assert dataclasses.replace(Scenario.parse("A-v15-n0-u5-s3"), n_unknowns=2).unknowns == (
        "Mv", "Iv")
    for bad in (("Iv", "Mv"), ("Mv", "Mv", "Iv", "ks1", "cs1"), ("Mv", "Iv", "m1", "ks1", "x")):
        with pytest.raises(ValueError, match="unknowns must be 5 distinct names"):
            Scenario("A", 15.0, 0.0, 5, 3, unknowns=bad)
