"""Tests of ``roadbench.estimation.objectives``: J1/J2 (eqs. 33, 34), the frequency
read-out, and the batched fast path.

References that share no code with the fast path: ``HalfCar``'s own matrices,
``roadbench.physics.lti.discretize``, scipy's DARE solver on the reduced Kalman problem written
out here, ``mve.steady_state_gains`` (plain iteration), ``scipy.signal.lfilter``, the
per-sample loop ``mve.mve_filter`` (``MVEObjective.loop``), analytic Gaussian and
oscillator properties, and the true vehicle of the scenario.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import scipy.linalg
import scipy.signal

import roadbench.estimation.mve as mve
from roadbench.estimation import _kernels
from roadbench.estimation.engine import (
    damped_frequencies_batch,
    discretize_batch,
    measurement_batch,
    modal_recursion,
    state_space_batch,
    steady_prior_batch,
)
from roadbench.estimation.objectives import (
    MVEObjective,
    fft_natural_frequencies,
    gaussian_prefilter,
    modal_channels,
)
from roadbench.estimation.reconstruction import Q_DEFAULT, noise_std
from roadbench.physics import lti
from roadbench.physics.vehicle import PARAMETER_NAMES, HalfCar
from roadbench.scenarios.cache import DriveCache
from roadbench.scenarios.scenario import SET_I, SET_II
from roadbench.scenarios.task import make_task

SCN = "A-v15-n10-u8-s0"
SCN_CLEAN = "A-v15-n0-u8-s0"  # same road and worn vehicle, no noise


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return DriveCache(tmp_path_factory.mktemp("objectives-cache"))


@pytest.fixture(scope="module")
def noisy(cache):
    task, truth = make_task(SCN, cache)
    return task, truth


@pytest.fixture(scope="module")
def clean(cache):
    task, truth = make_task(SCN_CLEAN, cache)
    return task, truth


def _truth_x(obj: MVEObjective, truth) -> np.ndarray:
    return np.array([truth.parameters[p] for p in obj.names])


def _rmse(profile: np.ndarray, true: np.ndarray) -> float:
    """DESIGN.md scoring: per-wheel RMSE after removing the mean difference, averaged."""
    e = profile - true
    e = e - e.mean(axis=0)
    return float(np.mean(np.sqrt(np.mean(e**2, axis=0))))


def _random_params(rng: np.random.Generator, n: int) -> np.ndarray:
    nominal = HalfCar.nominal().as_dict()
    base = np.array([nominal[p] for p in PARAMETER_NAMES])
    return base * rng.uniform(0.6, 1.4, (n, base.size))


# --------------------------------------------------------------------------- batched model
def test_batched_model_equals_halfcar_and_lti():
    """Stacked A_c, G_c, (C, H), ZOH and damped frequencies equal HalfCar's / lti's own.

    Measured: state space and measurement bit-identical; ZOH within 2e-15 relative.
    """
    params = _random_params(np.random.default_rng(0), 6)
    a, g = state_space_batch(params)
    chans = SET_I + SET_II
    c, h = measurement_batch(a, g, chans)
    ad, gd = discretize_batch(a, g, 5e-4)
    freqs = damped_frequencies_batch(a, 4)
    for b, p in enumerate(params):
        car = HalfCar.from_dict(dict(zip(PARAMETER_NAMES, p, strict=True)))
        a_ref, g_ref = car.state_space()
        np.testing.assert_array_equal(a[b], a_ref)
        np.testing.assert_array_equal(g[b], g_ref)
        c_ref, h_ref = car.measurement(chans)
        np.testing.assert_array_equal(c[b], c_ref)
        np.testing.assert_array_equal(h[b], h_ref)
        ad_ref, gd_ref = lti.discretize(a_ref, g_ref, 5e-4, hold="zoh")
        np.testing.assert_allclose(ad[b], ad_ref, rtol=0, atol=1e-13 * np.abs(ad_ref).max())
        np.testing.assert_allclose(gd[b], gd_ref, rtol=0, atol=1e-13 * np.abs(gd_ref).max())
        ref_f = car.natural_frequencies(damped=True)
        np.testing.assert_allclose(freqs[b, : ref_f.size], ref_f, rtol=1e-12)


def _reduced_dare(A, G, C, H, Q, R):
    """The MVE's steady prior via the equivalent standard Kalman problem (written with
    the null space T of H', as in tests/test_mve.py) solved by scipy."""
    rinv_h = np.linalg.solve(R, H)
    info_inv = np.linalg.inv(H.T @ rinv_h)
    hp = info_inv @ rinv_h.T
    T = scipy.linalg.null_space(H.T).T
    return scipy.linalg.solve_discrete_are(
        (A - G @ hp @ C).T, (T @ C).T, Q + G @ info_inv @ G.T, T @ R @ T.T
    )


def test_doubling_solves_the_dare_and_matches_the_iteration(noisy):
    """SDA (stacked) vs scipy's DARE and vs ``mve.steady_state_gains``'s plain iteration.

    On the true vehicle of the scenario with the task's R and Q (slowest filter pole
    |lambda| ~ 0.998, so the plain iteration needs ~5000 steps, SDA ~15 doublings).
    Measured: 1.4e-13 against scipy, 1.6e-11 against the iteration (which stops at a
    relative gain change of 1e-13 per step).
    """
    task, truth = noisy
    car = truth.vehicle
    A, G = lti.discretize(*car.state_space(), task.dt)
    C, H = car.measurement(SET_I)
    R = np.diag(noise_std(task, SET_I) ** 2)
    Q = np.eye(8) * Q_DEFAULT
    P, ok = steady_prior_batch(A[None], G[None], C[None], H[None], Q, R)
    assert ok.all()
    ref = _reduced_dare(A, G, C, H, Q, R)
    assert np.linalg.norm(P[0] - ref) < 1e-9 * np.linalg.norm(ref)
    it = mve.steady_state_gains(A, G, C, H, Q, R, task.x0_cov, tol=1e-13)
    assert np.linalg.norm(P[0] - it.P_prior) < 1e-9 * np.linalg.norm(it.P_prior)


# --------------------------------------------------------------------------- pieces
def test_modal_recursion_equals_lfilter():
    """Strided scan vs one ``scipy.signal.lfilter`` per recursion (fast, slow, real poles,
    N not a multiple of the stride). Measured: 4e-15 relative."""
    rng = np.random.default_rng(3)
    lam = np.array([0.998 * np.exp(0.004j), 0.9 * np.exp(0.5j), 0.1 + 0j, -0.7 + 0j, 0.5j])
    n = 1237
    drive = rng.standard_normal((n, lam.size)) + 1j * rng.standard_normal((n, lam.size))
    x0 = rng.standard_normal(lam.size) + 1j * rng.standard_normal(lam.size)
    for stride in (1, 7, 16):
        got = modal_recursion(lam, drive, x0, stride)
        for a in range(lam.size):
            ref = scipy.signal.lfilter([0.0, 1.0], [1.0, -lam[a]], drive[:, a], zi=[x0[a]])[0]
            assert np.max(np.abs(got[:, a] - ref)) < 1e-12 * np.max(np.abs(ref))


def test_gaussian_prefilter_properties():
    """Window 50 (sigma = 10 samples, kernel truncated at +-25 = 2.5 sigma): constants
    pass exactly, zero phase, a 1.2 Hz sinusoid at dt = 0.5 ms passes within the
    Gaussian's analytic gain exp(-(2 pi f sigma dt)^2 / 2) = 0.9993, and white noise
    variance drops to sum w^2 of the truncated Gaussian,
    erf(a/sigma) / (2 sqrt(pi) sigma erf(a/(sigma sqrt 2))^2) = 0.02892 (measured 0.0288).
    """
    n = 400_000
    assert np.allclose(gaussian_prefilter(np.full((n, 2), 3.5)), 3.5, rtol=1e-14)
    t = np.arange(n) * 5e-4
    s = np.sin(2 * np.pi * 1.2 * t)
    out = gaussian_prefilter(s[:, None])[:, 0]
    mid = slice(100, n - 100)
    gain = np.exp(-0.5 * (2 * np.pi * 1.2 * 10 * 5e-4) ** 2)
    np.testing.assert_allclose(out[mid], gain * s[mid], atol=2e-4)
    noise = np.random.default_rng(0).standard_normal((n, 1))
    var = np.var(gaussian_prefilter(noise)[mid])
    from math import erf, pi, sqrt

    sigma, a = 10.0, 25.0
    expected = erf(a / sigma) / (2 * sqrt(pi) * sigma * erf(a / (sigma * sqrt(2))) ** 2)
    assert abs(var / expected - 1) < 0.03


def test_fft_readout_recovers_synthetic_modes_within_resolution():
    """Free vibrations e^(-zeta w t) sin(w_d t) (zeta = 0.01) at the nominal damped
    frequencies, each on the channel of its mode, plus 1 % white noise, 60 s at 2 kHz:
    every read-out within one FFT bin (1/60 Hz) of w_d / 2 pi. (The nominal vehicle's
    lowest mode, 1.16 Hz, is pitch: 98 % of its kinetic energy.)"""
    car = HalfCar.nominal()
    f_true = car.natural_frequencies(damped=True)
    chans = modal_channels(car)
    assert chans == ["acc_pitch", "acc_body", "acc_front", "acc_rear"]
    dt, n = 5e-4, 120_000
    t = np.arange(n) * dt
    rng = np.random.default_rng(1)
    cols = {}
    for f, ch in zip(f_true, chans, strict=True):
        wd = 2 * np.pi * f
        x = np.exp(-0.01 * wd / np.sqrt(1 - 0.01**2) * t) * np.sin(wd * t)
        cols[ch] = x + 0.01 * np.std(x) * rng.standard_normal(n)
    got = fft_natural_frequencies(pd.DataFrame(cols), dt, car)
    assert np.all(np.abs(got - f_true) < 1 / (n * dt))


def test_fft_readout_on_a_simulated_drive(clean):
    """The paper's read-out (section 5.2) on the simulated drive, no noise, 140 m at
    15 m/s (9.3 s, resolution 0.107 Hz), against the true vehicle's damped frequencies
    [1.259, 2.287, 10.35, 15.24] Hz.

    Measured read-out [1.226, 2.208, 9.757, 15.57] Hz: heave within one bin (-2.6 %);
    pitch -3.5 %, front wheel hop -5.7 %, rear +2.1 %. The spectral peaks of a single
    9 s record of a broad-band response are shaped by the random road and the
    wheelbase filter (heave nulls at odd multiples of v / 2L = 2.5 Hz, pitch nulls at
    multiples of 5 Hz) and scatter by a few percent between seeds (2-13 % for the
    wheel-hop peaks over seeds 0-4): enough to bias kt by ~10-30 % through J2.
    """
    task, truth = clean
    f_true = truth.vehicle.natural_frequencies(damped=True)
    got = fft_natural_frequencies(task.record, task.dt, task.nominal)
    res = 1.0 / (len(task.record) * task.dt)
    assert abs(got[0] - f_true[0]) < res
    assert np.all(np.abs(got / f_true - 1) < 0.08)


# --------------------------------------------------------------------------- objective
def test_fast_path_equals_the_refined_reference_loop(noisy):
    """Fast batched path vs the per-sample loop ``mve.mve_filter`` started from
    ``(z0*, P_ss)`` with P_ss by plain iteration and z0* by explicit sums: set II
    prediction, road input and J (J1W) within 1e-9 relative, for the true vehicle and
    two random candidates; each value independent of the rest of the batch.
    Measured: 2e-13 (truth), 6e-11 and 3e-10 (random candidates; the reference's
    iterated P_ss is itself only converged to ~1e-11).
    """
    task, truth = noisy
    obj = MVEObjective(task, "J1W")
    rng = np.random.default_rng(5)
    X = np.vstack([_truth_x(obj, truth),
                   obj.lower + rng.random((2, len(obj.names))) * (obj.upper - obj.lower)])
    values = obj(X)
    set2, road, _ = obj.predict(X)
    for b in range(X.shape[0]):
        ref2, ref_road = obj.loop_outputs(X[b], start="refined")
        assert np.max(np.abs(set2[b] - ref2)) < 1e-9 * np.max(np.abs(ref2))
        assert np.max(np.abs(road[b] - ref_road)) < 1e-9 * np.max(np.abs(ref_road))
        assert abs(values[b] / obj.loop(X[b], start="refined") - 1) < 1e-9
        assert obj(X[b:b + 1])[0] == pytest.approx(values[b], rel=1e-12)
    assert obj.n_fallback == 0


def test_fast_path_against_the_paper_loop_differs_only_at_start_up(noisy):
    """Fast path (steady gains, refined start) vs the exact time-varying MVE from the
    task's prior, both with the true vehicle.

    Roughness RMSE (DESIGN.md scoring against the true roughness): measured 1.177e-4 m
    fast against 1.219e-4 m loop, ratio 0.965: the refined start removes part of the
    loop's own start-up error, so the fast path is not worse by more than 1 %
    (asserted) and not better by more than 10 %. Differences in the road input are a
    start-up transient: after N0 = 2000 samples (3.4 time constants of the slowest
    filter pole) the largest is below 1e-3 of the road's RMS (measured 2.4e-6) and below
    2 % of the largest difference before N0 (measured < 0.1 %).
    """
    task, truth = noisy
    obj = MVEObjective(task, "J1")
    x = _truth_x(obj, truth)
    _, road_fast, _ = obj.predict(x[None])
    _, road_loop = obj.loop_outputs(x, start="prior")
    r_fast = _rmse(road_fast[0], truth.profile)
    r_loop = _rmse(road_loop, truth.profile)
    assert r_fast <= 1.01 * r_loop
    assert r_fast >= 0.90 * r_loop
    diff = np.max(np.abs(road_fast[0] - road_loop), axis=1)
    rms = np.sqrt(np.mean(truth.road_input**2))
    n0 = 2000
    assert diff[n0:].max() < 1e-3 * rms
    assert diff[n0:].max() < 0.02 * diff[:n0].max()


def test_j1_and_wheelbase_term_at_the_true_vehicle_on_noise_free_data(clean):
    """Noise free, true vehicle: which directions J1 and W see (J1W objective).

    J1(truth) = 2.6e-5 (not 0: the MVE's ZOH model of a road input the simulator holds
    first-order, and the pavement). Moving Mv, Iv, ks1, cs1, cs2 or ks2 alone by +-5 %
    raises J1 (smallest rise 3.8e-6, cs2). J1 is blind to the tyre stiffnesses and to a
    common scale of Mv, Iv and the suspension (set I fixes only ratios; the MVE absorbs
    kt into the road input): there +-5 % changes J1 by at most 1.4e-6, below half the
    smallest rise, and kt1, kt2 at -5 % even lower it slightly.

    The wheelbase term W sees exactly those: the road input follows from the axle
    equations with the suspension forces given by the measured body accelerations
    through Mv and Iv, so W hardly depends on ks, cs (measured change 4e-5 of W)
    and rises by 1.6x to 14x for Mv, Iv, kt1, kt2 or the common scale at +-5 %.
    """
    task, truth = clean
    obj = MVEObjective(task, "J1W")
    x = _truth_x(obj, truth)
    t0 = obj.terms(x[None])
    j0, w0 = t0["j1"][0], t0["wheelbase"][0]
    assert j0 < 1e-4

    def moved(names, f):
        xi = x.copy()
        xi[[obj.names.index(p) for p in names]] *= f
        t = obj.terms(xi[None])
        return t["j1"][0] - j0, t["wheelbase"][0]

    suspension = ("ks1", "cs1", "cs2", "ks2")
    rises, flat = [], []
    for f in (0.95, 1.05):
        for p in ("Mv", "Iv") + suspension:
            rises.append(moved([p], f)[0])
        for names in (["kt1"], ["kt2"], ["Mv", "Iv", "ks1", "cs1", "cs2", "ks2"]):
            dj, w = moved(names, f)
            flat.append(abs(dj))
            assert w > 1.5 * w0
        for p in suspension:
            assert abs(moved([p], f)[1] - w0) < 1e-3 * w0
        for p in ("Mv", "Iv"):
            assert moved([p], f)[1] > 1.5 * w0
    assert min(rises) > 0
    assert max(flat) < 0.5 * min(rises)


def test_j2_frequency_term(noisy):
    """With the frequencies given exactly (the true vehicle's damped frequencies), the
    frequency term is 0 at the truth and, at another candidate, equals
    sum ((f - f_hat) / f)^2 computed from ``HalfCar.natural_frequencies``; J2 = J1 + w F."""
    task, truth = noisy
    f_true = truth.vehicle.natural_frequencies(damped=True)
    obj = MVEObjective(task, "J2", frequencies=f_true, freq_weight=2.0)
    x = _truth_x(obj, truth)
    assert obj.frequency_term(x[None])[0] == pytest.approx(0.0, abs=1e-24)
    x2 = x * 1.1
    f2 = obj.vehicle(x2).natural_frequencies(damped=True)
    expected = np.sum(((f_true - f2) / f_true) ** 2)
    t = obj.terms(x2[None])
    assert t["freq"][0] == pytest.approx(expected, rel=1e-10)
    assert obj(x2[None])[0] == pytest.approx(t["j1"][0] + 2.0 * expected, rel=1e-12)


def test_configurable_partition_and_rank_guard(noisy):
    """Another valid partition runs (and its fast path equals its loop); a set I without
    both axle accelerations (rank H = 1) is refused, as by the MVE itself."""
    task, truth = noisy
    part = MVEObjective(task, "J1", mve_channels=("acc_body", "acc_front", "acc_rear",
                                                  "disp_front", "disp_rear"),
                        objective_channels=("disp_body", "disp_pitch", "acc_pitch"))
    x = _truth_x(part, truth)
    assert part(x[None])[0] == pytest.approx(part.loop(x, start="refined"), rel=1e-9)
    with pytest.raises(ValueError, match="rank H = p = 2"):
        MVEObjective(task, "J1", mve_channels=("acc_body", "acc_front", "disp_front"))
    with pytest.raises(ValueError, match="objective kind"):
        MVEObjective(task, "J3")


# --------------------------------------------------------------------------- compiled path
needs_numba = pytest.mark.skipif(not _kernels.numba_enabled(), reason="numba not available")


@needs_numba
@pytest.mark.parametrize("kind", ["J2", "J1W"])
def test_compiled_and_numpy_paths_agree(noisy, monkeypatch, kind):
    """The numba kernels (``roadbench.estimation._kernels``) against the pure-numpy path
    (strided scan, block powers, ``scipy.signal.sosfilt``), which share no loop code:
    objective values, set II, road input and ``z0*`` of the truth and 7 random candidates
    within 1e-10 relative (measured 1e-14..1.2e-13 with the numpy SDA; with the compiled
    SDA, whose fixed point differs by 5e-14 relative, up to 1.7e-11 on the values)."""
    task, truth = noisy
    obj = MVEObjective(task, kind)
    rng = np.random.default_rng(11)
    X = np.vstack([_truth_x(obj, truth),
                   obj.lower + rng.random((7, len(obj.names))) * (obj.upper - obj.lower)])
    fast = obj(X), *obj.predict(X)
    monkeypatch.setattr(_kernels, "numba_enabled", lambda: False)
    ref = obj(X), *obj.predict(X)
    for got, want in zip(fast, ref, strict=True):
        assert np.all(np.isfinite(want))
        scale = np.max(np.abs(want), axis=tuple(range(1, want.ndim)), keepdims=True)
        assert np.max(np.abs(got - want) / scale) < 1e-10


@needs_numba
def test_compiled_sda_equals_the_numpy_iteration(noisy):
    """``_kernels.sda`` (batch-last, vectorised over the systems) vs the numpy SDA loop
    of ``steady_prior_batch`` on the true vehicle and 24 random ones: the same
    convergence flags and the same fixed point within 1e-12 relative (measured 5e-14:
    the LU and the products round differently from LAPACK and BLAS)."""
    task, truth = noisy
    rng = np.random.default_rng(8)
    car = truth.vehicle
    params = np.vstack([[getattr(car, p) for p in PARAMETER_NAMES], _random_params(rng, 24)])
    ac, gc = state_space_batch(params)
    A, G = discretize_batch(ac, gc, task.dt)
    C, H = measurement_batch(ac, gc, SET_I)
    R = np.diag(noise_std(task, SET_I) ** 2)
    Q = np.eye(8) * Q_DEFAULT
    got, ok = steady_prior_batch(A, G, C, H, Q, R, compiled=True)
    want, ok_ref = steady_prior_batch(A, G, C, H, Q, R, compiled=False)
    assert ok.all() and ok_ref.all()
    scale = np.max(np.abs(want), axis=(1, 2))
    assert np.max(np.max(np.abs(got - want), axis=(1, 2)) / scale) < 1e-12
    np.testing.assert_array_equal(got, np.swapaxes(got, 1, 2))  # symmetric, as numpy's
    few, ok_few = steady_prior_batch(A, G, C, H, Q, R, max_iter=3, compiled=True)
    few_ref, _ = steady_prior_batch(A, G, C, H, Q, R, max_iter=3, compiled=False)
    assert not ok_few.any()  # the same iterate after 3 doublings, not converged
    assert np.max(np.abs(few - few_ref)) < 1e-12 * np.max(np.abs(few_ref))


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "numpy"])
def test_engine_road_only_outputs_are_the_road_columns(noisy, monkeypatch, compiled):
    """``SteadyMVE.run(road_only=True)`` (what J1W's wheelbase term reads, set II not
    stored) returns exactly the road and tyre-force columns of the full outputs, with
    the same J1, on the compiled and the numpy path."""
    if compiled and not _kernels.numba_enabled():
        pytest.skip("numba not available")
    if not compiled:
        monkeypatch.setattr(_kernels, "numba_enabled", lambda: False)
    task, truth = noisy
    obj = MVEObjective(task, "J1W")
    rng = np.random.default_rng(3)
    params = obj.parameters(obj.lower + rng.random((5, len(obj.names))) * (obj.upper - obj.lower))
    q2 = len(obj.objective_channels)
    for force in (False, True):
        j1, full, _ = obj.engine.run(params, road=True, keep=False, force=force)
        j1_r, road, _ = obj.engine.run(params, road=True, keep=False, force=force, road_only=True)
        np.testing.assert_array_equal(j1_r, j1)
        np.testing.assert_array_equal(road, full[:, :, q2:])


@needs_numba
def test_compiled_start_transforms_equal_direct_sums():
    """``horner_pair`` vs explicit power sums ``sum_k lam^k y_k`` and
    ``sum_k lam^(n-1-k) y_k`` (numpy, complex powers), poles inside the unit circle,
    real and complex. Measured: 1e-15 relative."""
    rng = np.random.default_rng(4)
    y = rng.standard_normal((700, 3))
    lam = np.array([0.998 * np.exp(0.004j), 0.9 * np.exp(-0.5j), 0.3 + 0j, -0.7 + 0j])
    got_f, got_r = _kernels.horner_pair(y, lam)
    k = np.arange(y.shape[0])
    pw = lam[:, None] ** k[None, :]  # (A, n)
    ref_f, ref_r = pw @ y, pw[:, ::-1] @ y
    for got, ref in ((got_f, ref_f), (got_r, ref_r)):
        assert np.max(np.abs(got - ref)) < 1e-12 * np.max(np.abs(ref))


def test_pairs_adjacent_equals_the_isclose_definition():
    """``engine._pairs_adjacent`` (written out) vs its definition with ``np.roll`` and
    ``np.isclose(rtol=1e-12, atol=0)``: conjugate pairs in LAPACK order, swapped pairs,
    partners off by 1e-13 and 1e-11 relative, a pair split by a real eigenvalue, a
    negative imaginary part first. Bit-identical flags."""
    from roadbench.estimation.engine import _pairs_adjacent

    def ref(lam):
        neg = lam.imag < 0
        prev = np.roll(lam, 1, axis=1)
        ok = ~neg | (np.isclose(lam, np.conj(prev), rtol=1e-12, atol=0) & (prev.imag > 0))
        ok[:, 0] &= ~neg[:, 0]
        return ok.all(axis=1)

    rng = np.random.default_rng(6)
    z = 0.99 * np.exp(1j * rng.uniform(0.01, 3.0, (12, 4)))
    lam = np.empty((12, 8), complex)
    lam[:, 0::2], lam[:, 1::2] = z, np.conj(z)
    lam[1, [0, 1]] = lam[1, [1, 0]]  # negative first
    lam[2, 3] *= 1 + 1e-13
    lam[3, 3] *= 1 + 1e-11
    lam[4, 2:5] = [lam[4, 2], 0.5, lam[4, 3]]  # split by a real one
    lam[5, 1] = lam[5, 0]  # partner with positive imaginary part
    lam[6] = lam[6].real + 0j  # all real
    got = _pairs_adjacent(lam)
    np.testing.assert_array_equal(got, ref(lam))
    assert got[0] and not got[1] and got[2] and not got[3] and not got[4] and got[6]


@needs_numba
def test_compiled_expm_equals_scipy():
    """``_kernels.expm`` (Pade 13, scaling and squaring, batch-last) vs
    ``scipy.linalg.expm``: the half-car's augmented ZOH matrices of 40 random vehicles
    at dt = 0.5, 2 and 10 ms (1-norms 2.4 to 174, 0 to 5 squarings) through
    ``discretize_batch``, and random 6 x 6 matrices of 1-norm 0.5, 3 and 8. Measured:
    7.5e-15 (ZOH, largest at 10 ms), 2.2e-14 (random, norm 8) of the largest entry."""
    rng = np.random.default_rng(5)
    a, g = state_space_batch(_random_params(rng, 40))
    for dt in (5e-4, 2e-3, 1e-2):
        got = discretize_batch(a, g, dt, compiled=True)
        want = discretize_batch(a, g, dt, compiled=False)
        for x, ref in zip(got, want, strict=True):
            err = np.max(np.abs(x - ref), axis=(1, 2)) / np.max(np.abs(ref), axis=(1, 2))
            assert err.max() < 1e-13
    for norm in (0.5, 3.0, 8.0):
        x = rng.standard_normal((20, 6, 6))
        x *= norm / np.max(np.sum(np.abs(x), axis=1), axis=1)[:, None, None]
        ref = scipy.linalg.expm(x)
        err = np.max(np.abs(_kernels.expm(x) - ref), axis=(1, 2)) / np.max(np.abs(ref), axis=(1, 2))
        assert err.max() < 5e-13


@needs_numba
def test_compiled_wheelbase_energy_equals_sosfilt():
    """``wheelbase_energy`` vs ``scipy.signal.sosfilt`` with ``sosfilt_zi`` on the
    difference built by numpy (integer and fractional delays). Measured: 1e-15."""
    rng = np.random.default_rng(8)
    road = np.cumsum(rng.standard_normal((3, 900, 2)), axis=1)
    sos = scipy.signal.butter(4, 15.0, fs=2000.0, output="sos")
    zi = scipy.signal.sosfilt_zi(sos)
    for tau in (40.0, 40.37):
        i0 = int(np.floor(tau))
        frac = tau - i0
        n_ov = road.shape[1] - i0 - 1
        rear = (1 - frac) * road[:, i0:i0 + n_ov, 1] + frac * road[:, i0 + 1:i0 + 1 + n_ov, 1]
        diff = road[:, :n_ov, 0] - rear
        diff -= diff.mean(axis=1, keepdims=True)
        want = np.array([np.sum(scipy.signal.sosfilt(sos, d, zi=zi * d[0])[0] ** 2)
                         for d in diff])
        got = _kernels.wheelbase_energy(road, i0, frac, n_ov, sos, zi)
        np.testing.assert_allclose(got, want, rtol=1e-12)


def test_numba_is_not_imported_by_light_paths():
    """``roadbench list`` and building an objective module import no numba (it is
    loaded on first use of a kernel only)."""
    import subprocess
    import sys
    code = ("import sys, roadbench, roadbench.estimation.objectives, roadbench.cli;"
            "print('numba' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"


@needs_numba
def test_compiled_mve_loop_equals_the_numpy_loop(noisy):
    """``mve.mve_filter(compiled=True)`` (the kernel used by ``mve_reconstruct``) vs the
    numpy reference loop, same prior, for the nominal and a perturbed vehicle: states and
    input within 1e-10 of their largest value (measured 1e-14)."""
    task, _ = noisy
    rng = np.random.default_rng(2)
    y = task.y(list(SET_I))
    R = np.diag(noise_std(task, SET_I) ** 2)
    Q = np.eye(8) * Q_DEFAULT
    for veh in (task.nominal, HalfCar.from_dict(
            {p: v * rng.uniform(0.7, 1.3) for p, v in task.nominal.as_dict().items()})):
        A, G = lti.discretize(*veh.state_space(), task.dt, hold="zoh")
        C, H = veh.measurement(list(SET_I))
        ref = mve.mve_filter(A, G, C, H, Q, R, y, task.x0_mean, task.x0_cov)
        got = mve.mve_filter(A, G, C, H, Q, R, y, task.x0_mean, task.x0_cov, compiled=True)
        for a, b in ((got.x_hat, ref.x_hat), (got.d_hat, ref.d_hat)):
            assert np.max(np.abs(a - b)) < 1e-10 * np.max(np.abs(b))


@needs_numba
@pytest.mark.parametrize("offset", [0.0, 1e3], ids=["zero-mean", "offset"])
def test_fused_wheelbase_energy_in_the_modal_pass_equals_sosfilt(offset):
    """The wheelbase energy formed inside ``modal_pass`` (road inputs never stored: a
    ring buffer for the front, the mean removed afterwards by linearity) vs
    ``scipy.signal.sosfilt`` on the stored difference, as ``wheelbase_energy`` computes
    it. The pass is driven with one zero mode, so its outputs are the direct term
    ``D' y_k``: outputs 1 and 2 (after one set-II output) are the two channels of ``y``,
    the front and rear road input. Integer and fractional delays; with a DC offset 1000
    times the fluctuation on the front input (mean / std of the difference 33-207; the
    expansion about ``e_0``, not 0, keeps its cancellation small). Measured: 3e-14 (zero
    mean), 1e-13 (offset) relative."""
    rng = np.random.default_rng(9)
    n, B = 900, 3
    road = np.cumsum(rng.standard_normal((B, n, 2)), axis=1) * 1e-3
    road[:, :, 0] += offset * 1e-3 * np.arange(1, B + 1)[:, None]
    sos = scipy.signal.butter(4, 15.0, fs=2000.0, output="sos")
    zi = scipy.signal.sosfilt_zi(sos)
    for tau in (40.0, 40.37):
        i0 = int(np.floor(tau))
        frac = tau - i0
        n_ov = n - i0 - 1
        want = _kernels.wheelbase_energy(road, i0, frac, n_ov, sos, zi)
        h = scipy.signal.sosfilt(sos, np.ones(n_ov), zi=zi)[0]
        got = np.empty(B)
        for b in range(B):  # one candidate per pass: y is shared by the candidates
            y = road[b]  # (n, 2)
            dout = np.zeros((3, 2, 1))  # (Q, m, B): output 0 (set II) 0, 1 = y0, 2 = y1
            dout[1, 0, 0] = dout[2, 1, 0] = 1.0
            z = np.zeros((1, 1))
            j1, _, energy = _kernels.modal_pass(
                y, z, z, np.zeros((1, 2, 1)), np.zeros((1, 2, 1)), z, z,
                np.zeros((1, 3, 1)), np.zeros((1, 3, 1)), dout, np.zeros((n, 1)),
                np.ones(1), False, 0, (i0, frac, sos, h))
            assert j1[0] == 0.0  # set II is 0 and so is its target
            got[b] = energy[0]
        np.testing.assert_allclose(got, want, rtol=1e-12)


@needs_numba
def test_fused_and_stored_wheelbase_agree_on_every_kind_of_candidate(noisy, monkeypatch):
    """J1W's terms with the wheelbase energy fused into the modal pass equal those from
    the stored road inputs (``wheelbase_energy``) for the truth, random candidates, one
    the exact loop must take (as for a near-defective filter; forced here by declaring
    its poles unpaired) and one whose model is not finite (NaN parameters: J1 = inf,
    W = NaN, in both)."""
    import roadbench.estimation.engine as engine_mod

    paired = engine_mod._pairs_adjacent

    def one_unpaired(lam):
        flags = paired(lam)
        if flags.size == 6:  # the population below (not the nominal one of __init__)
            flags[1] = False  # candidate 1: the exact loop
        return flags

    monkeypatch.setattr(engine_mod, "_pairs_adjacent", one_unpaired)
    task, truth = noisy
    obj = MVEObjective(task, "J1W")
    rng = np.random.default_rng(5)
    X = np.vstack([_truth_x(obj, truth),
                   obj.lower + rng.random((5, len(obj.names))) * (obj.upper - obj.lower)])
    X[-1, 0] = np.nan
    fused = obj.terms(X)
    stored_obj = MVEObjective(task, "J1W")
    stored_obj._fused_wheelbase = lambda params: None
    stored = stored_obj.terms(X)
    assert obj.n_fallback == stored_obj.n_fallback == 1
    for name in ("j1", "wheelbase"):
        np.testing.assert_allclose(fused[name][:-1], stored[name][:-1], rtol=1e-12)
    assert fused["j1"][-1] == stored["j1"][-1] == np.inf
    assert np.isnan(fused["wheelbase"][-1]) and np.isnan(stored["wheelbase"][-1])

