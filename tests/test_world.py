"""World v2 (issue 16): versioned ids, independent roads, fleet, sensor grades, oracle."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings

import numpy as np
import pytest
import reproducibility as rep
import scipy.signal

from roadbench.physics.drive import Drive
from roadbench.physics.fleet import FLEET
from roadbench.physics.grades import SENSOR_GRADES, sensor_grade
from roadbench.physics.road import RoadProfile
from roadbench.physics.sensors import measure_sensor
from roadbench.physics.vehicle import HalfCar
from roadbench.scenarios.scenario import Scenario
from roadbench.scenarios.world import simulate_options, supported_options

# ---------------------------------------------------------------- the paper's world

# Task (measurements, record, x, prior, window, bounds, known) and truth (profile,
# states, forces, vehicle) of paper-world ids: their digests and 64-sample summaries are in
# tests/data/reproducibility.json (python tests/reproducibility.py --record). The code of
# f199aa3 (before world v2) gives the same digests as the current code in the recorded
# environment: the paper world has not moved since. Bits hold in that environment only;
# elsewhere the values must agree to 1e-8 relative (tests/reproducibility.py).


@pytest.mark.parametrize("sid", rep.TASKS)
def test_paper_world_ids_reproduce_bit_for_bit(sid):
    rec = rep.record()
    same, why = rep.bit_for_bit(rec["environment"])
    if not same:
        pytest.skip(f"bit-for-bit holds in the recorded environment only ({why}); "
                    "the agreement test still runs")
    arrays, scalars = rep.task_arrays(sid)
    assert rep.digest(arrays, scalars) == rec["tasks"][sid]["digest"]


@pytest.mark.parametrize("sid", rep.TASKS)
def test_paper_world_ids_agree_with_the_record(sid):
    arrays, scalars = rep.task_arrays(sid)
    assert scalars == rep.record()["tasks"][sid]["scalars"]
    rep.assert_agrees(arrays, rep.record()["tasks"][sid]["summary"])


def test_world_ids_never_collide_and_round_trip():
    v1 = Scenario.parse("A-v15-n10-u8-s0")
    assert v1.world == 1 and v1.id == "A-v15-n10-u8-s0"
    s = Scenario.parse("w2-B-v15-n5-u8-car-mems-s0")
    assert (s.world, s.vehicle, s.sensor, s.road_class, s.seed) == (2, "car", "mems", "B", 0)
    assert Scenario.parse(s.id) == s and s.id != v1.id
    # no world-2 id is a paper id and vice versa; the road of the same class and seed differs
    for sid in ("w2-A-v15-n10-u8-paper-ideal-s0",):
        w2 = Scenario.parse(sid)
        assert w2.id.startswith("w2-") and w2.streams()["road"].random() != \
            v1.streams()["road"].random()
    # the paper's world has only the ideal sensor
    with pytest.raises(ValueError, match="only the ideal sensor"):
        Scenario("A", 15, 10, 8, 0, sensor="mems")


def test_simulator_options_come_from_one_place():
    assert simulate_options(1) == {}
    assert simulate_options(2) == {"contact": "unilateral"}
    import inspect

    from roadbench.physics.simulator import simulate

    with warnings.catch_warnings(record=True):
        warnings.simplefilter("always")
        opts = supported_options(2)
    # passed only when this build's simulator has the option (issue 16 item 2 branch)
    assert ("contact" in opts) == ("contact" in inspect.signature(simulate).parameters)


def test_world2_passes_contact_once_the_simulator_has_it(monkeypatch):
    import roadbench.physics.simulator as sim

    def simulate(profile=None, *, contact="bilateral", **kw):  # the item-2 signature
        return contact

    monkeypatch.setattr(sim, "simulate", simulate)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning when the option exists
        assert supported_options(2) == {"contact": "unilateral"}
        assert supported_options(1) == {}


# ---------------------------------------------------------------- independent roads

def _road(sid: str) -> np.ndarray:
    s = Scenario.parse(sid)
    return RoadProfile.iso8608(s.road_class, 148.0, 0.005, s.streams()["road"], x_start=-8).z


def test_world2_roads_are_independent_between_classes():
    """Regression: in the paper's world A, B and C at one seed are one shape (r = 1).

    The correlation is that of the slopes dz/dx, the white part of a w = 2 road that
    drives the vehicle: the raw elevations of two independent roads over 148 m are
    dominated by the two or three longest wavelengths and correlate by chance up to
    |r| ~ 0.7 (seen here), so their mean over seeds is tested instead."""
    raw = []
    for seed in range(12):
        old = [RoadProfile.iso8608(c, 148.0, 0.005, Scenario.parse(f"{c}-v15-n0-u8-s{seed}")
                                   .streams()["road"]).z for c in "ABC"]
        assert np.corrcoef(np.diff(old[0]), np.diff(old[2]))[0, 1] > 0.999999
        new = np.array([_road(f"w2-{c}-v15-n0-u8-car-ideal-s{seed}") for c in "ABC"])
        r = np.corrcoef(np.diff(new, axis=1))
        assert np.max(np.abs(r[np.triu_indices(3, 1)])) < 0.2
        raw.append(np.corrcoef(new)[np.triu_indices(3, 1)])
    assert abs(np.mean(raw)) < 0.2
    # the same id is the same road, bit for bit ...
    assert np.array_equal(_road("w2-B-v15-n0-u8-car-ideal-s0"),
                          _road("w2-B-v15-n0-u8-car-ideal-s0"))


def test_world2_every_field_of_the_id_draws_its_own_road():
    """Each scenario is its own road (as in a hidden run, where each id has its own
    key-derived root): ids differing in one field only (speed, noise, vehicle, sensor)
    have independent roads, so a suite of n scenarios samples n roads, not one per
    (class, seed). Regression: before, these five were one road (r = 1)."""
    base = "w2-B-v15-n0-u8-car-ideal-s0"
    others = ["w2-B-v25-n0-u8-car-ideal-s0", "w2-B-v15-n5-u8-car-ideal-s0",
              "w2-B-v15-n0-u8-truck-ideal-s0", "w2-B-v15-n0-u8-car-phone-s0"]
    z = np.array([_road(s) for s in [base, *others]])
    r = np.corrcoef(np.diff(z, axis=1))
    assert np.max(np.abs(r[np.triu_indices(len(z), 1)])) < 0.2
    # and the wear too: the same vehicle's worn parameters differ between speeds
    w1 = Scenario.parse(base).wear_factors()
    w2 = Scenario.parse(others[0]).wear_factors()
    assert w1 != w2


# ---------------------------------------------------------------- the fleet

@pytest.mark.parametrize("name", ["paper", "car", "truck"])
def test_fleet_vehicle_is_physically_plausible(name):
    v = FLEET[name].vehicle
    f = v.natural_frequencies()
    bounce, hop = f[:2], f[2:]
    assert np.all((bounce > 0.9) & (bounce < 2.4)), f   # body bounce / pitch
    assert np.all((hop > 8.0) & (hop < 16.0)), f        # wheel hop
    deflection = v.static_axle_loads() / np.array([v.kt1, v.kt2])
    assert np.all((deflection > 0.01) & (deflection < 0.05)), deflection


@pytest.mark.xfail(strict=True, reason="Ikenaga et al.'s set: soft 101 kN/m tyres, 58 mm "
                   "static deflection, rear axle hop 4.7 Hz; kept as published (FLEET note)")
def test_suv_is_physically_plausible():
    test_fleet_vehicle_is_physically_plausible("suv")


def test_fleet_vehicles_are_halfcars_with_their_sources():
    for name, fv in FLEET.items():
        assert isinstance(fv.vehicle, HalfCar) and fv.name == name and fv.source
    assert FLEET["paper"].vehicle == HalfCar.nominal()


# ---------------------------------------------------------------- sensor grades

def _flat_drive(n: int, dt: float = 5e-4, signal: np.ndarray | None = None) -> Drive:
    z = np.zeros((n, 2))
    acc = np.zeros((n, 4)) if signal is None else np.tile(signal[:, None], (1, 4))
    return Drive(t=dt * np.arange(n), x_wheel=z.copy(), roughness=z.copy(),
                 deflection=z.copy(), force=z.copy(), states=np.zeros((n, 8)),
                 accelerations=acc, vehicle=HalfCar.nominal(), speed=10.0, dt=dt)


@pytest.mark.parametrize("grade", ["lab", "mems", "phone"])
def test_sensor_noise_psd_matches_the_stated_density(grade):
    """Welch PSD of the delivered noise = density² + the quantisation's lsb²/(6 fs)."""
    g = SENSOR_GRADES[grade]
    drive = _flat_drive(400_000)
    df = measure_sensor(drive, ["acc_body", "acc_front"], g, 0.0,
                        np.random.default_rng(1), np.random.default_rng(2))
    assert np.isclose(1.0 / np.diff(df["t"]).mean(), g.rate_hz)
    for ch in ("acc_body", "acc_front"):
        y = df[ch].to_numpy()
        f, p = scipy.signal.welch(y - y.mean(), fs=g.rate_hz, nperseg=256)
        band = (f > 0.05 * g.rate_hz) & (f < 0.45 * g.rate_hz)
        expected = g.acc_density**2 + g.acc_lsb**2 / (6.0 * g.rate_hz)
        assert np.mean(p[band]) == pytest.approx(expected, rel=0.03)
        assert np.var(y) == pytest.approx(g.white_std(ch) ** 2, rel=0.03)


def test_anti_aliasing_filter_removes_what_would_alias():
    """A 400 Hz tone sampled at 500 Hz would alias to 100 Hz: the filter removes it
    (< 1e-3 of its amplitude left); a 50 Hz tone passes (within 0.5 %)."""
    g = sensor_grade("ideal500")
    n = 40_000
    t = 5e-4 * np.arange(n)
    for freq, lo, hi in ((400.0, 0.0, 1e-3), (50.0, 0.995, 1.005)):
        drive = _flat_drive(n, signal=np.sin(2 * np.pi * freq * t))
        y = measure_sensor(drive, ["acc_body"], g, 0.0, np.random.default_rng(0),
                           np.random.default_rng(0))["acc_body"].to_numpy()[200:-200]
        amp = np.sqrt(2.0 * np.mean(y**2))
        assert lo <= amp <= hi, (freq, amp)


def test_sensor_rate_must_divide_the_simulation_rate():
    with pytest.raises(ValueError, match="does not divide the simulation rate"):
        sensor_grade("mems300")
    assert sensor_grade("mems250").decimation() == 8


def test_world2_task_arrives_at_the_sensor_rate_and_states_its_noise():
    from roadbench.scenarios.task import make_task

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        task, truth = make_task("w2-A-v25-n5-u8-car-phone-s0")
    assert task.dt == pytest.approx(0.01) and task.channels == (
        "acc_body", "acc_pitch", "acc_front", "acc_rear")
    assert truth.profile.shape == (task.n_samples, 2)
    assert np.allclose(np.diff(task.measurements["t"]), 0.01)
    g = SENSOR_GRADES["phone"]
    assert task.meta["sensor_noise_std"]["acc_body"] == pytest.approx(g.white_std("acc_body"))
    assert "disp_front" not in task.measurements
    # every built-in's noise model adds the stated sensor noise
    from roadbench.estimation import mve_reconstruct, noise_std

    chans = list(task.channels)
    assert np.all(noise_std(task, chans) >= [g.white_std(c) for c in chans])
    with pytest.raises(ValueError, match="the MVE needs channel"):
        mve_reconstruct(task, truth.vehicle)


# ---------------------------------------------------------------- bad input

def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "roadbench.cli", *args], capture_output=True,
                          text=True, cwd=cwd)


@pytest.mark.parametrize("sid, message", [
    ("w2-A-v10-n0-u8-bike-mems-s0", "unknown vehicle 'bike'"),
    ("w2-A-v10-n0-u8-car-gopro-s0", "unknown sensor grade 'gopro'"),
    ("w2-A-v10-n0-u8-car-mems300-s0", "does not divide the simulation rate"),
])
def test_bad_world2_ids_are_one_line_exit_2(sid, message, tmp_path):
    r = _cli("simulate", "--scenario", sid, "--out", str(tmp_path / "d.npz"))
    assert r.returncode == 2 and message in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr


def test_results_store_of_another_world_is_refused(tmp_path):
    from roadbench.bench.running.store import ResultsStore

    ResultsStore(tmp_path).append({"estimator": "mve-nominal", "version": "1",
                                   "scenario": "A-v15-n10-u8-s0", "status": "ok"})
    before = (tmp_path / "results.jsonl").read_bytes()
    r = _cli("run", "--scenario", "w2-A-v25-n5-u8-car-mems-s0", "--estimator", "mve-nominal",
             "--out", str(tmp_path))
    assert r.returncode == 2 and "holds world 1 rows; this run is world 2" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert (tmp_path / "results.jsonl").read_bytes() == before  # nothing lost


# ---------------------------------------------------------------- the oracle

def _linear_gaussian(seed: int, n_t: int = 400):
    """Data drawn from the oracle's own model (car, class B prior, phone-like noise)."""
    from roadbench.estimation.smoother import _van_loan, road_prior

    v = FLEET["car"].vehicle
    prior = road_prior(64e-6, 0.01)
    dt, speed = 0.01, 20.0
    a, g = v.state_space()
    chans = ["acc_body", "acc_pitch", "acc_front", "acc_rear"]
    cm, h = v.measurement(chans)
    F = np.zeros((10, 10))
    F[:8, :8], F[:8, 8:] = a, g
    F[8:, 8:] = -prior.alpha * speed * np.eye(2)
    Qc = np.zeros((10, 10))
    Qc[8:, 8:] = prior.sigma2 * speed * np.eye(2)
    Phi, Qd = _van_loan(F, Qc, dt)
    Cm = np.hstack([cm, h])
    std = np.array([0.02, 0.01, 0.05, 0.05])
    rng = np.random.default_rng(seed)
    P0 = np.diag(np.r_[np.full(8, 1e-6), np.full(2, prior.variance)])
    x = rng.multivariate_normal(np.zeros(10), P0)
    xs, ys = [], []
    lq = np.linalg.cholesky(Qd + 1e-30 * np.eye(10))
    for _ in range(n_t):
        xs.append(x)
        ys.append(Cm @ x + rng.standard_normal(4) * std)
        x = Phi @ x + lq @ rng.standard_normal(10)
    return Phi, Qd, Cm, np.diag(std**2), np.array(ys), np.array(xs), P0


def test_smoother_covariance_matches_its_monte_carlo_error_and_beats_the_filter():
    from roadbench.estimation.smoother import kalman_smoother

    k_idx = np.array([50, 150, 250, 350])
    z_s, z_f, mse_s, mse_f = [], [], [], []
    for seed in range(40):
        Phi, Qd, Cm, R, y, x, P0 = _linear_gaussian(seed)
        res = kalman_smoother(Phi, Qd, Cm, R, y, np.zeros(10), P0)
        es = res.x_smooth[:, 8:] - x[:, 8:]
        ef = res.x_filt[:, 8:] - x[:, 8:]
        var_s = res.P_smooth[:, [8, 9], [8, 9]]
        z_s.append(es[k_idx] ** 2 / var_s[k_idx])
        z_f.append(ef[k_idx] ** 2 / res.P_filt[:, [8, 9], [8, 9]][k_idx])
        mse_s.append(np.mean(es[20:-20] ** 2))
        mse_f.append(np.mean(ef[20:-20] ** 2))
    z_s, z_f = np.concatenate(z_s).ravel(), np.concatenate(z_f).ravel()
    # normalised squared errors: chi²(1) each, mean 1, std of the mean sqrt(2/K)
    tol = 4.0 * np.sqrt(2.0 / z_s.size)
    assert abs(z_s.mean() - 1.0) < tol and abs(z_f.mean() - 1.0) < tol
    assert np.mean(mse_s) < 0.8 * np.mean(mse_f)


def test_oracle_beats_the_reference_on_a_paper_scenario():
    from roadbench.bench.running.oracle import oracle_estimate
    from roadbench.bench.running.runner import reference_estimate
    from roadbench.bench.running.scoring import score
    from roadbench.scenarios.task import make_task

    task, truth = make_task("A-v15-n10-u8-s0")
    ref = score(task, truth, reference_estimate(task, truth))["nrmse"]
    orc = score(task, truth, oracle_estimate(task, truth))["nrmse"]
    assert orc < ref


def test_suite_rows_of_world2_carry_the_world(tmp_path):
    from roadbench.bench.running.rows import _base_row

    row = _base_row(Scenario.parse("w2-A-v25-n5-u8-car-mems-s0"), "x", "1", {}, "sha")
    assert row["world"] == 2 and row["sensor"] == "mems"
    assert "world" not in _base_row(Scenario.parse("A-v15-n10-u8-s0"), "x", "1", {}, "sha")
    assert json.dumps(row)


def test_check_refuses_a_baseline_of_another_world(tmp_path):
    from roadbench.bench.running.store import ResultsStore

    run_dir = tmp_path / "run"
    ResultsStore(run_dir).append({"estimator": "mve-nominal", "version": "1", "world": 2,
                                  "scenario": "w2-A-v25-n5-u8-car-mems-s0", "status": "ok",
                                  "nrmse": 0.1})
    r = _cli("check", str(run_dir), "--baseline", "leaderboard/paper-world/baseline.csv",
             cwd=str(__import__("pathlib").Path(__file__).resolve().parents[1]))
    assert r.returncode == 2 and "compare like with like" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_world2_hidden_scenario_draws_every_stream_from_the_key():
    from roadbench.scenarios.secret import SecretKey

    s = Scenario.parse("w2-B-v15-n5-u8-car-mems-s0")
    k1, k2 = SecretKey(b"a" * 32), SecretKey(b"b" * 32)
    h1, h1b, h2 = s.keyed(k1), s.keyed(k1), s.keyed(k2)
    assert h1.world == 2 and h1.sensor == "mems" and h1.id == s.id
    for name in ("road", "wear", "noise", "prior", "sensor"):
        a, b, c, p = (x.streams()[name].random() for x in (h1, h1b, h2, s))
        assert a == b and a != c and a != p


def test_env_window_matches_the_world2_task():
    from roadbench.env import RoadProfileEnv
    from roadbench.scenarios.task import make_task

    sid = "w2-A-v25-n5-u8-car-mems-s0"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        task, _ = make_task(sid)
    assert RoadProfileEnv._window_samples(Scenario.parse(sid)) == task.n_samples
