"""Tests of the ``ekf-augmented`` baseline (``roadbench_baselines.ekf``).

Each test holds the filter against a reference that does not share its code: central
finite differences of the dynamics, ``scipy.linalg.expm`` / ``expm_frechet`` and
``HalfCar``'s own matrices, a linear Kalman filter and RTS smoother written out here, and
the hidden truth of simulated drives.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from roadbench import make_task
from roadbench.bench.running.estimator import validate_estimate
from roadbench.estimation.reconstruction import noise_std
from roadbench.physics.vehicle import PARAMETER_NAMES, HalfCar
from roadbench.scenarios.cache import DriveCache
from roadbench_baselines import ekf
from roadbench_baselines.ekf import EKFAugmented

NOMINAL = HalfCar.nominal()
WORN = NOMINAL.replace(Mv=19000.0, Iv=1.3e5, ks1=2.6e6, cs1=2.8e4, cs2=4.5e4, kt1=4.0e6, a1=1.5)
P_WORN = np.array([getattr(WORN, n) for n in PARAMETER_NAMES])


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> DriveCache:
    return DriveCache(tmp_path_factory.getbasetemp() / "ekfcache")


def _rmse_after_mean(est: np.ndarray, true: np.ndarray) -> float:
    """Profile RMSE (m) per wheel after removing the mean difference, averaged."""
    e = est - true
    e = e - e.mean(axis=0)
    return float(np.mean(np.sqrt(np.mean(e**2, axis=0))))


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    """max |a - b| / max |b|."""
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def _prior(task, n_k: int, sigma: float = ekf.THETA_SIGMA) -> tuple[np.ndarray, np.ndarray]:
    nz = 10 + n_k
    z0 = np.zeros(nz)
    z0[:8] = task.x0_mean
    z0[8:10] = task.x0_mean[6:8]
    p0 = np.zeros((nz, nz))
    p0[:8, :8] = task.x0_cov
    p0[8, 8] = p0[9, 9] = ekf.U0_STD**2
    p0[10:, 10:] = np.eye(n_k) * sigma**2
    return z0, p0


# --------------------------------------------------------------------------- 1 Jacobians
def test_augmented_model_is_the_half_car() -> None:
    """M = [[A_c, G_c], [0, 0]] with HalfCar.state_space's matrices (worn, a1 != 1.55)."""
    m, _ = ekf.augmented_model(P_WORN)
    a, g = WORN.state_space()
    assert np.allclose(m[:8, :8], a, rtol=1e-14, atol=0)
    assert np.allclose(m[:8, 8:], g, rtol=1e-14, atol=0)
    assert not np.any(m[8:])


def test_continuous_jacobian_matches_central_differences() -> None:
    """d f / d z of f(z) = [M(theta) xi; 0] over all 12 log-parameters: analytic vs
    central differences (h = 1e-5 in log p, 1e-6 relative in xi), to 1e-6 relative."""
    rng = np.random.default_rng(1)
    xi = rng.standard_normal(10) * np.r_[0.05, 0.02, 0.1, 0.1, 1e-3, 5e-4, 1e-3, 1e-3, 1e-3, 1e-3]

    def f(xi_: np.ndarray, theta: np.ndarray) -> np.ndarray:
        m, _ = ekf.augmented_model(P_WORN * np.exp(theta))
        return m @ xi_

    m, dm = ekf.augmented_model(P_WORN)
    jac_theta = (dm @ xi).T  # (10, 12)
    h = 1e-5
    fd_theta = np.column_stack([
        (f(xi, h * e) - f(xi, -h * e)) / (2 * h) for e in np.eye(12)
    ])
    worst = max(_rel(jac_theta[:, j], fd_theta[:, j]) for j in range(12))
    assert worst < 1e-6, worst
    fd_xi = np.column_stack([
        (f(xi + hx * e, np.zeros(12)) - f(xi - hx * e, np.zeros(12))) / (2 * hx)
        for e, hx in zip(np.eye(10), np.abs(xi) * 1e-6, strict=True)
    ])
    assert _rel(m, fd_xi) < 1e-6


def test_discrete_step_is_the_exact_exponential_and_its_frechet_derivative() -> None:
    """Phi = expm(M dt) and S[:, j] = L(M dt, dM_j dt) xi against scipy (1e-10), and the
    discrete Jacobian against central differences of the one-step map (1e-6)."""
    dt = 5e-4
    rng = np.random.default_rng(2)
    xi = rng.standard_normal(10) * 1e-3
    m, dm = ekf.augmented_model(P_WORN)
    xi_next, phi, sens = ekf.discrete_step(m, dm, xi, dt)
    ref_phi = scipy.linalg.expm(m * dt)
    assert _rel(phi, ref_phi) < 1e-10
    assert _rel(xi_next, ref_phi @ xi) < 1e-10
    for j in range(12):
        _, frechet = scipy.linalg.expm_frechet(m * dt, dm[j] * dt)
        assert _rel(sens[:, j], frechet @ xi) < 1e-9, PARAMETER_NAMES[j]
    h = 1e-5

    def step(theta: np.ndarray) -> np.ndarray:
        mm, dd = ekf.augmented_model(P_WORN * np.exp(theta))
        return ekf.discrete_step(mm, dd[:0], xi, dt)[0]

    fd = np.column_stack([(step(h * e) - step(-h * e)) / (2 * h) for e in np.eye(12)])
    for j in range(12):
        assert _rel(sens[:, j], fd[:, j]) < 1e-6, PARAMETER_NAMES[j]


def test_measurement_model_is_halfcar_measurement() -> None:
    """Predicted channels [M xi]_acc, xi_disp equal HalfCar.measurement's C x + H u."""
    channels = ("disp_body", "acc_front", "acc_body", "disp_rear", "acc_pitch", "acc_rear",
                "disp_front", "disp_pitch")
    acc, disp, perm = ekf.measurement_model(channels)
    rng = np.random.default_rng(3)
    xi = rng.standard_normal(10)
    m, _ = ekf.augmented_model(P_WORN)
    stacked = np.concatenate([(m @ xi)[acc], xi[disp]])
    c, h = WORN.measurement(channels)
    expected = c @ xi[:8] + h @ xi[8:]
    assert np.allclose(stacked, expected[perm], rtol=1e-13, atol=1e-12)


def test_road_intensity_reproduces_the_iso_spectrum() -> None:
    """A discrete random walk with q_u dt per step, read as a profile at dx = v dt, has
    the ISO 8608 one-sided PSD G_d(n0) (n/n0)^-2 (Welch estimate, 3 % in the mean)."""
    import scipy.signal

    gd0, v, dt = 64e-6, 15.0, 5e-4
    q = ekf.road_intensity(gd0, v)
    rng = np.random.default_rng(4)
    z = np.cumsum(rng.standard_normal(2**20) * np.sqrt(q * dt))
    n, psd = scipy.signal.welch(z, fs=1.0 / (v * dt), nperseg=2**14)
    band = (n > 0.2) & (n < 5.0)
    ratio = psd[band] / (gd0 * (n[band] / 0.1) ** -2)
    assert abs(np.mean(ratio) - 1.0) < 0.03, np.mean(ratio)


# --------------------------------------------------------------------------- 4 linear case
def _linear_kf_rts(a_d, q_d, c, r, y, z0, p0):
    """Textbook KF (update, then predict) and RTS smoother on z = [x, u]."""
    n, nsteps = a_d.shape[0], y.shape[0]
    zf = np.empty((nsteps, n))
    pf = np.empty((nsteps, n, n))
    zp = np.empty((nsteps, n))
    pp = np.empty((nsteps, n, n))
    z, p = z0.copy(), p0.copy()
    nll = 0.0
    for k in range(nsteps):
        zp[k], pp[k] = z, p
        s = c @ p @ c.T + r
        gain = p @ c.T @ np.linalg.inv(s)
        e = y[k] - c @ z
        nll += 0.5 * (e @ np.linalg.solve(s, e) + np.linalg.slogdet(s)[1])
        z = z + gain @ e
        p = (np.eye(n) - gain @ c) @ p
        zf[k], pf[k] = z, p
        z, p = a_d @ z, a_d @ p @ a_d.T + q_d
    zs = zf.copy()
    for k in range(nsteps - 2, -1, -1):
        ck = pf[k] @ a_d.T @ np.linalg.inv(pp[k + 1])
        zs[k] = zf[k] + ck @ (zs[k + 1] - zp[k + 1])
    return zf, zs, nll


@pytest.fixture(scope="module")
def u0_task(cache):
    return make_task("A-v15-n10-u0-s0", cache)


def test_no_unknowns_is_a_linear_kalman_filter(u0_task) -> None:
    """With no unknown parameters the EKF (and its RTS smoother) equals a linear KF on
    the augmented system z = [x, u], written here from HalfCar's matrices: to 1e-10."""
    task, truth = u0_task
    n = 1500
    channels = task.channels
    y = task.y(channels)[:n]
    r = np.diag(noise_std(task, channels) ** 2)
    vehicle = task.vehicle()
    p = np.array([getattr(vehicle, k) for k in PARAMETER_NAMES])
    q_u = ekf.road_intensity(64e-6, task.speed)
    z0, p0 = _prior(task, 0)
    res = ekf.ekf_pass(y, task.dt, channels, p, np.array([], int), z0, p0, r, q_u, 0.0,
                       smooth=True)
    # reference, independent of ekf.py: HalfCar matrices, expm, Van Loan written out
    a, g = vehicle.state_space()
    big = np.zeros((10, 10))
    big[:8, :8], big[:8, 8:] = a, g
    a_d = scipy.linalg.expm(big * task.dt)
    qc = np.diag([ekf.Q_X] * 4 + [0.0] * 4 + [q_u, q_u])
    vl = scipy.linalg.expm(np.block([[-big, qc], [np.zeros((10, 10)), big.T]]) * task.dt)
    q_d = a_d @ vl[:10, 10:]
    q_d = 0.5 * (q_d + q_d.T)
    cm, hm = vehicle.measurement(channels)
    c = np.hstack([cm, hm])
    zf, zs, nll = _linear_kf_rts(a_d, q_d, c, r, y, z0, p0)
    for col in range(10):
        assert _rel(res.z_filt[:, col], zf[:, col]) < 1e-10, col
        assert _rel(res.z_smooth[:, col], zs[:, col]) < 1e-10, col
    assert abs(res.nll - nll) < 1e-10 * abs(nll)


def test_frozen_parameters_reduce_to_the_linear_filter(u0_task) -> None:
    """Unknown parameters with zero prior covariance and zero drift never move: the
    augmented EKF (eigen-decomposition step, parameter Jacobians) equals the linear KF on
    the road and states to 1e-10."""
    task, _ = u0_task
    n = 800
    channels = task.channels
    y = task.y(channels)[:n]
    r = np.diag(noise_std(task, channels) ** 2)
    p = np.array([getattr(task.vehicle(), k) for k in PARAMETER_NAMES])
    idx = np.array([PARAMETER_NAMES.index(k) for k in ("Mv", "ks1", "kt2", "a2")])
    q_u = ekf.road_intensity(64e-6, task.speed)
    z0, p0 = _prior(task, 0)
    lin = ekf.ekf_pass(y, task.dt, channels, p, np.array([], int), z0, p0, r, q_u, 0.0)
    z0a, p0a = _prior(task, idx.size, sigma=0.0)
    aug = ekf.ekf_pass(y, task.dt, channels, p, idx, z0a, p0a, r, q_u, 0.0)
    assert np.all(aug.z_filt[:, 10:] == 0.0)
    for col in range(10):
        assert _rel(aug.z_filt[:, col], lin.z_filt[:, col]) < 1e-10, col


# --------------------------------------------------------------------------- 2 known vehicle
def test_known_vehicle_noise_free_recovers_the_road(cache) -> None:
    """Noise-free data, every parameter known (u0): the smoothed road input is the true
    one to 1e-9 m (measured 1e-13 m: the axle displacement and acceleration fix it) and
    the roughness to 2 % of its RMS (measured 0.5 %, 3.3e-5 m: the rest is the pavement
    deflection under the wheel, which the road input includes and the EKF cannot
    separate); the same holds with parameters carried in the state, pinned at the truth
    by a tiny prior and drift (measured 2e-12 m)."""
    task, truth = make_task("A-v15-n0-u0-s0", cache)
    est = EKFAugmented(gd0=16e-6).estimate(task)
    rms = float(np.mean(np.sqrt(np.mean((truth.profile - truth.profile.mean(0)) ** 2, 0))))
    err_input = _rmse_after_mean(est.profile, truth.road_input)
    err_rough = _rmse_after_mean(est.profile, truth.profile)
    print(f"u0 noise-free: road-input rmse {err_input:.2e} m, roughness rmse "
          f"{err_rough:.2e} m = {err_rough / rms:.2%} of RMS {rms:.2e} m")
    assert err_input < 1e-9
    assert err_rough < 0.02 * rms
    # parameters as states, held at the truth by a tiny prior and drift
    idx = np.array([PARAMETER_NAMES.index(k) for k in ("Mv", "Iv", "ks1", "cs1", "kt1")])
    p = np.array([getattr(truth.vehicle, k) for k in PARAMETER_NAMES])
    z0, p0 = _prior(task, idx.size, sigma=1e-6)
    y = task.y(task.channels)
    r = np.diag(noise_std(task, task.channels) ** 2)
    res = ekf.ekf_pass(y, task.dt, task.channels, p, idx, z0, p0, r,
                       ekf.road_intensity(16e-6, task.speed), 1e-12, smooth=True)
    err_aug = _rmse_after_mean(res.z_smooth[:, 8:10], truth.road_input)
    print(f"augmented, parameters pinned: road-input rmse {err_aug:.2e} m")
    assert err_aug < 1e-9


# --------------------------------------------------------------------------- 3 parameters
@pytest.fixture(scope="module")
def u5_run(cache):
    task, truth = make_task("A-v15-n10-u5-s0", cache)
    return task, truth, EKFAugmented().estimate(task)


def test_parameters_move_towards_the_truth_u5(u5_run) -> None:
    """A-v15-n10-u5-s0 from the nominal vehicle: every parameter ends at least 3x closer
    to the truth than nominal (in log) and within 2 % (measured: mean 0.3 %, max 0.7 %)."""
    task, truth, est = u5_run
    for name, true in truth.parameters.items():
        nominal = getattr(task.nominal, name)
        before = abs(np.log(nominal / true))
        after = abs(np.log(est.parameters[name] / true))
        print(f"{name}: nominal {100 * (nominal / true - 1):+.1f} % -> "
              f"estimate {100 * (est.parameters[name] / true - 1):+.2f} %")
        assert after < before / 3, name
        assert after < 0.02, name


def test_u5_estimate_is_valid_and_accurate(u5_run) -> None:
    """The estimate keeps the contract, and its profile is within 2e-4 m (measured
    8.2e-5 m; the MVE with the true vehicle reaches about 1.2e-4 m, docs/paper-notes.md)."""
    task, truth, est = u5_run
    clean = validate_estimate(est, task)
    assert set(clean.parameters) == set(task.unknowns)
    assert _rmse_after_mean(est.profile, truth.profile) < 2e-4


def test_conformance() -> None:
    """The conformance kit every plugin must pass (tiny scenario)."""
    from roadbench.testing import check_estimator

    check_estimator(EKFAugmented)


def test_registered_under_its_name() -> None:
    from roadbench.bench.running.plugins import get_estimator

    assert get_estimator("ekf-augmented").cls is EKFAugmented


# --------------------------------------------------------------------------- slow report
@pytest.mark.slow
@pytest.mark.parametrize("scenario", [f"A-v15-n10-u8-s{s}" for s in range(3)])
def test_u8_report(cache, scenario) -> None:
    """The u8 accuracy of the README table (loose bounds: the EKF's known weakness, the
    tyre stiffnesses, is reported, not hidden). Body and suspension within 10 %, under
    30 s per estimate."""
    task, truth = make_task(scenario, cache)
    est = EKFAugmented().estimate(task)
    validate_estimate(est, task)
    errs = {k: 100 * (est.parameters[k] / v - 1) for k, v in truth.parameters.items()}
    rmse = _rmse_after_mean(est.profile, truth.profile)
    print(scenario, f"rmse {rmse:.2e} m", {k: round(v, 1) for k, v in errs.items()},
          f"{est.info['wall_s']:.1f} s")
    assert rmse < 2e-3
    assert all(abs(errs[k]) < 10 for k in ("Mv", "Iv", "ks1", "cs1", "cs2", "ks2"))


# --------------------------------------------------------------------------- versions
@pytest.mark.ci  # one u8 estimate over the committed scenario (~30 s)
def test_version_1_rows_are_version_2_with_its_options(cache) -> None:
    """Version 2 adds the adaptive pass and searches the road level up to class E;
    ``adapt=0, gd0_max=512e-6`` is version 1: the committed version-1 row of the paper
    world's board is reproduced from it, bit for bit in the environment it was recorded
    in, to ``reproducibility.RTOL`` elsewhere."""
    from pathlib import Path

    import reproducibility as rep

    from roadbench._environment import parse
    from roadbench.bench.running.scoring import score
    from roadbench.bench.running.store import ResultsStore

    board = Path(__file__).parent.parent / "leaderboard" / "runs" / "standard-v1"
    rows = ResultsStore(board).frame().set_index(["estimator", "scenario"])
    row = rows.loc[("ekf-augmented", "A-v15-n10-u8-s0")]
    assert str(row["version"]) == "1" and EKFAugmented.version == "2"
    task, truth = make_task("A-v15-n10-u8-s0", cache)
    est = validate_estimate(EKFAugmented(adapt=0, gd0_max=512e-6).estimate(task), task)
    new = score(task, truth, est)
    exact, _why = rep.bit_for_bit(parse(row.get("environment")))
    for col in ("nrmse", "rmse_m", "rmse_front_m", "rmse_rear_m", "param_error_pct"):
        if exact:
            assert float(new[col]) == float(row[col]), col
        else:
            assert float(new[col]) == pytest.approx(float(row[col]), rel=rep.RTOL), col


# ------------------------------------------------------------------ non-stationary roads
def _nrmse(est: np.ndarray, true: np.ndarray) -> float:
    e = (est - est.mean(axis=0)) - (true - true.mean(axis=0))
    t = true - true.mean(axis=0)
    return float(np.mean(np.sqrt((e**2).mean(axis=0))) / np.mean(np.sqrt((t**2).mean(axis=0))))


@pytest.mark.ci  # a 30 m drive and three estimates (~3 min on a busy machine)
def test_on_a_patch_in_a_flat_road_no_worse_than_the_nominal_vehicle() -> None:
    """The Belgian-block scan (OpenCRG's, 10 m) laid in a flat 30 m road, driven by the
    worn vehicle of A-v10-n5-u8-s0 at 10 m/s, every channel at 5 %, eight unknowns:
    version 2's profile is no worse than ``mve-nominal``'s (the nominal vehicle, known
    to within its wear) and better than version 1's (one level for the whole record,
    A-C), the nRMSE against the simulated road under each wheel."""
    from roadbench.assess import task_from_measurements
    from roadbench.bench.running.plugins import get_estimator
    from roadbench.physics.measured import lay_in_flat, measured_profile
    from roadbench.physics.pavement import Pavement
    from roadbench.physics.road import RoadProfile
    from roadbench.physics.sensors import measure
    from roadbench.physics.simulator import simulate
    from roadbench.physics.vehicle import CHANNELS
    from roadbench.scenarios.scenario import Scenario

    nominal = HalfCar.nominal()
    truth = Scenario.parse("A-v10-n5-u8-s0").true_vehicle()
    wb, length, speed = nominal.wheelbase, 30.0, 10.0
    laid = lay_in_flat(measured_profile("belgian-block"), length + wb, 12.0 + wb, 0.005)
    drive = simulate(RoadProfile(laid.x - wb, laid.z, label="belgian-block"), vehicle=truth,
                     pavement=Pavement(L=length), speed=speed, coupled=False)
    task = task_from_measurements(measure(drive, list(CHANNELS), noise_pct=5.0, seed=0),
                                  nominal, speed)
    v2 = validate_estimate(EKFAugmented().estimate(task), task)
    v1 = EKFAugmented(adapt=0, gd0_max=512e-6).estimate(task)
    mve = get_estimator("mve-nominal").cls().estimate(task)
    err = {k: _nrmse(np.asarray(e.profile), drive.roughness)
           for k, e in (("v2", v2), ("v1", v1), ("mve-nominal", mve))}
    print(err, v2.info["local_gd0_quantiles"], v2.info["kept"])
    assert v2.info["nonstationary"]
    assert err["v2"] <= err["mve-nominal"]
    assert err["v2"] < 0.5 * err["v1"]
