"""One road under both wheels (roadbench.estimation.fusion): the fused tracks of a
simulated drive's true road are that road; independent errors of the two tracks average
to 1/sqrt(2) of one; the estimator is mve-cuckoo-w's search with its tracks fused."""

import dataclasses

import numpy as np
import pytest

import roadbench as rb
from roadbench.estimation.fusion import fuse_wheel_tracks


def _true_tracks(scenario: str):
    task, truth = rb.make_task(scenario)
    return task, truth, truth.vehicle.wheelbase / (task.speed * task.dt)


def test_the_true_road_of_a_simulated_drive_is_its_own_fusion():
    """A whole number of samples per wheelbase (paper vehicle, 10 m/s): the fused true
    tracks are the true tracks to round-off; a fractional one (Escort, 25 m/s: 95.7
    samples): to the cubic spline's interpolation error of the enveloped road, measured
    at 4.5e-4 of its RMS (bound 2e-3)."""
    for scenario, tol in (("w3-A-v10-n5-u8-paper-lab-s1", 1e-12),
                          ("w3-C-v25-n5-u8-escort-lab-s1", 2e-3)):
        _, truth, tau = _true_tracks(scenario)
        fused = fuse_wheel_tracks(truth.profile, tau)
        err = fused - truth.profile
        rms = np.sqrt(np.mean((truth.profile - truth.profile.mean(0)) ** 2))
        assert np.sqrt(np.mean((err - err.mean(0)) ** 2)) < tol * rms, scenario


def test_independent_errors_of_the_two_tracks_average_out():
    """Truth plus independent white errors of equal RMS on each track, and a level offset
    between them: on the road both wheels passed the fused error's RMS is sigma/sqrt(2)
    (the mean of two independent errors; 1 % at this many samples), elsewhere each track's
    own; the offset does not enter."""
    _, truth, tau = _true_tracks("w3-A-v10-n5-u8-paper-lab-s1")
    n = len(truth.profile)
    rng = np.random.default_rng(7)
    sigma = 1e-4
    noisy = truth.profile + sigma * rng.standard_normal((n, 2)) + [0.0, 0.03]
    fused = fuse_wheel_tracks(noisy, tau)
    k = int(tau)
    err = fused - truth.profile
    both_front = err[: n - k, 0]
    assert np.std(both_front) == pytest.approx(sigma / np.sqrt(2), rel=0.03)
    assert np.std(err[k:, 1]) == pytest.approx(sigma / np.sqrt(2), rel=0.03)
    np.testing.assert_array_equal(fused[n - k:, 0], noisy[n - k:, 0])  # front only
    np.testing.assert_array_equal(fused[:k, 1], noisy[:k, 1])  # rear only
    assert abs(np.mean(err[:, 1]) - 0.03) < 1e-5  # the rear keeps its level


def test_no_shared_road_and_bad_input():
    prof = np.arange(20.0).reshape(10, 2)
    np.testing.assert_array_equal(fuse_wheel_tracks(prof, 9.0), prof)
    with pytest.raises(ValueError, match="must be"):
        fuse_wheel_tracks(prof[:, 0], 3.0)
    with pytest.raises(ValueError, match="positive"):
        fuse_wheel_tracks(prof, 0.0)


def test_the_estimator_is_cuckoo_w_with_its_tracks_fused():
    """mve-cuckoo-oneroad's answer is mve-cuckoo-w's parameters and its profile fused
    (same seed, same search), and on this noisy drive the fused profile is closer to the
    true road (nRMSE 0.0150 against 0.0164, measured)."""
    from roadbench.bench.running.plugins import get_estimator

    task, truth, _ = _true_tracks("w3-A-v10-n5-u8-paper-lab-s1")
    w = get_estimator("mve-cuckoo-w").cls().estimate(task)
    one = get_estimator("mve-cuckoo-oneroad").cls().estimate(task)
    assert one.parameters == w.parameters
    tau = task.vehicle(w.parameters).wheelbase / (task.speed * task.dt)
    np.testing.assert_allclose(one.profile, fuse_wheel_tracks(w.profile, tau), rtol=0,
                               atol=1e-15)
    score_w = rb.bench.score(task, truth, w)["nrmse"]
    score_one = rb.bench.score(task, truth, dataclasses.replace(w, profile=one.profile))
    assert score_one["nrmse"] < 0.95 * score_w
