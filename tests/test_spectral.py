"""The accelerometer-only estimator (``whittle-rts``) and its likelihood
(``roadbench.estimation.spectral``), against independent references: the simulator's
time-domain response, closed-form expectations, and the truth of noise-free drives."""

import numpy as np
import pytest

from roadbench import make_task, simulate
from roadbench.bench.running.oracle import oracle_estimate
from roadbench.bench.running.plugins import get_estimator
from roadbench.bench.running.scoring import score
from roadbench.estimation.spectral import (
    expected_periodogram,
    one_road_response,
    periodogram,
)
from roadbench.physics.pavement import Pavement
from roadbench.physics.road import RoadProfile
from roadbench.physics.sensors import measure
from roadbench.physics.vehicle import HalfCar
from roadbench.scenarios.cache import DriveCache
from roadbench.testing import validate_estimate

ACC = ["acc_body", "acc_pitch", "acc_front", "acc_rear"]


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return DriveCache(tmp_path_factory.mktemp("spectral-cache"))


# 11 Hz (wheel hop), 4 Hz, 2.5 Hz; nearer the body modes (about 1 Hz) their start-up
# transient does not average out of 4 s (3 % at 0.9 Hz)
@pytest.mark.parametrize(("wavelength", "tol"), [(0.9, 5e-3), (2.5, 5e-3), (4.0, 5e-3)])
def test_one_road_response_is_the_simulators_steady_state(wavelength, tol):
    """A sinusoidal road of one wavelength driven by the simulator (rigid road, its own
    time integration): every channel's steady state is Re(h(f) e^{i 2 pi f t}) with
    f = v / wavelength, the rear wheel on the same road one wheelbase later."""
    v, speed = HalfCar.nominal(), 10.0
    length = 140.0
    x = np.arange(-v.wheelbase - 1.0, length + 1.0, 0.005)
    amp = 2e-3
    prof = RoadProfile(x, amp * np.sin(2 * np.pi * x / wavelength), label="sine")
    drive = simulate(prof, vehicle=v, pavement=Pavement(L=length), speed=speed,
                     coupled=False)
    channels = [*ACC, "disp_body", "disp_front"]
    df = measure(drive, channels)
    f = speed / wavelength
    h = one_road_response(v, channels, speed, np.array([f]))[0]
    # the front wheel's road is amp sin(phase), phase = 2 pi x_front / wavelength: a
    # channel's steady state amp Im(h e^{i phase}); its complex amplitude from the last
    # 4 s, a whole number of periods (what remains of the start-up transient, at the
    # vehicle's own frequencies, averages out)
    t = df["t"].to_numpy()
    phase = 2 * np.pi * drive.x_wheel[:, 0] / wavelength
    periods = np.floor(4.0 * f)
    late = t >= t[-1] - periods / f
    for j, c in enumerate(channels):
        got = df[c].to_numpy()[late]
        amplitude = 2 * np.mean(got * (np.sin(phase[late]) + 1j * np.cos(phase[late])))
        assert abs(amplitude / amp - h[j]) < tol * abs(h[j]), c


def test_expected_periodogram_of_a_flat_spectrum_is_its_level():
    """White channels (a flat per-sample PSD s through a constant real gain g, plus white
    noise sigma): the taper-weighted expectation is |g|^2 s + sigma^2 at every bin, and
    the cross terms g_i conj(g_j) s (the taper is normalised to unit mean square)."""
    rng = np.random.default_rng(0)
    n, dt = 512, 0.01
    pg = periodogram(rng.standard_normal((n, 2)), dt, (0.5, 40.0))
    big_m = 16 * n
    gain = np.tile(np.array([1.5, -0.5]), (big_m // 2 + 1, 1))
    s = 3e-4
    sigma = np.array([0.01, 0.02])
    e = expected_periodogram(gain, sigma, pg, np.full(big_m // 2 + 1, s))
    expect = s * np.outer(gain[0], np.conj(gain[0])) + np.diag(sigma**2)
    assert np.allclose(e, expect[None], rtol=1e-9, atol=1e-15)


def test_expected_periodogram_matches_monte_carlo():
    """An AR(1) channel, y_t = a y_{t-1} + e_t: the debiased expectation (leakage and
    taper included) against the mean of 4000 simulated tapered periodograms."""
    rng = np.random.default_rng(1)
    n, dt, a = 128, 0.01, 0.9
    reps = 4000
    e = rng.standard_normal((reps, n + 200))
    y = np.zeros_like(e)
    for t in range(1, e.shape[1]):
        y[:, t] = a * y[:, t - 1] + e[:, t]
    y = y[:, 200:]
    pgs = [periodogram(y[r][:, None], dt, (0.0, 50.0)) for r in range(reps)]
    mc = np.mean([np.abs(p.d[:, 0]) ** 2 for p in pgs], axis=0) / n
    pg = pgs[0]
    big_m = 16 * n
    nu = np.arange(big_m // 2 + 1) / big_m
    psd = 1.0 / np.abs(1 - a * np.exp(-2j * np.pi * nu)) ** 2
    expect = expected_periodogram(np.ones((nu.size, 1)), np.zeros(1), pg, psd)[:, 0, 0].real
    # 4000 replicates of a chi-square(2)/2 variable: 1.6 % standard error per bin
    assert np.max(np.abs(mc / expect - 1)) < 0.07
    assert abs(np.mean(mc / expect) - 1) < 0.01


def test_phone_noise_free_recovers_the_road_like_the_oracle(cache):
    """Noise-free phone data (accelerations only, 100 Hz, the grade's own noise and
    offsets): the profile's error within 10 % of the oracle's (true vehicle, true road
    spectrum, true noise), the IRI within 5 % of the true profile's, the vehicle's
    parameters within 10 % on average."""
    sid = "w3-A-v10-n0-u8-paper-phone-s0"
    task, truth = make_task(sid, cache)
    assert set(task.channels) == set(ACC)
    est = validate_estimate(get_estimator("whittle-rts").cls().estimate(task), task)
    mine = score(task, truth, est)
    oracle = score(task, truth, oracle_estimate(task, truth))
    print(f"{sid}: whittle-rts nRMSE {mine['nrmse']:.3f}, IRI error "
          f"{mine['iri_error_pct']:+.1f} %, parameters {mine['param_error_pct']:.1f} %; "
          f"oracle nRMSE {oracle['nrmse']:.3f}, IRI {oracle['iri_error_pct']:+.1f} %")
    assert mine["nrmse"] <= 1.1 * oracle["nrmse"]
    assert abs(mine["iri_error_pct"]) < 5.0
    assert mine["param_error_pct"] < 10.0


def test_the_runner_schedules_it_on_the_phone_grade_only():
    """Its declaration (``requires``): usable on every phone scenario of standard-w3 and on
    none of the other grades', checked on the scenario ids alone."""
    from roadbench.bench.running.capabilities import unmet
    from roadbench.scenarios.scenario import Scenario
    from roadbench.scenarios.suites import suite_ids

    cls = get_estimator("whittle-rts").cls
    ids = suite_ids("standard-w3")
    usable = {i for i in ids if unmet(cls, Scenario.parse(i)) is None}
    assert usable == {i for i in ids if "-phone-" in i} and len(usable) == 80


@pytest.mark.ci  # about two minutes on a busy machine
@pytest.mark.parametrize("grade", ["lab"])
def test_runs_on_every_grade(cache, grade):
    """Called directly, on a grade that also measures displacements (the runner schedules
    it on the phone grade only, above; the cost of the others is in its module's
    docstring): a valid estimate, the IRI within 10 % of the true profile's."""
    task, truth = make_task(f"w3-A-v10-n5-u8-escort-{grade}-s0", cache)
    est = validate_estimate(get_estimator("whittle-rts").cls().estimate(task), task)
    s = score(task, truth, est)
    assert abs(s["iri_error_pct"]) < 10.0
