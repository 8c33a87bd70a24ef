"""Scoring against the truth: invariances with known answers."""

import numpy as np
import pytest

from roadbench import Estimate, Scenario, make_task
from roadbench.bench.running.estimator import InvalidEstimate, validate_estimate
from roadbench.bench.running.scoring import combined_profile, score
from roadbench.scenarios.cache import DriveCache


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    return make_task("C-v25-n5-u5-s0", DriveCache(tmp_path_factory.mktemp("scorecache")))


def test_perfect_estimate_scores_zero_and_offset_is_ignored(pair):
    task, truth = pair
    est = Estimate(profile=truth.profile + 0.01, parameters=dict(truth.parameters))
    row = score(task, truth, est)
    assert row["rmse_m"] == pytest.approx(0, abs=1e-15)
    assert row["rmse_raw_m"] == pytest.approx(0.01)
    assert row["param_error_pct"] == 0 and row["iri_error_pct"] == pytest.approx(0, abs=1e-9)
    assert row["class_true"] == row["class_est"] == "C"


def test_known_error_sizes(pair):
    task, truth = pair
    n = task.n_samples
    wiggle = 1e-4 * np.sin(np.arange(n) / 7.0)
    p = dict(truth.parameters)
    first = task.unknowns[0]
    p[first] *= 1.10
    row = score(task, truth, Estimate(profile=truth.profile + wiggle[:, None], parameters=p))
    expected = np.std(wiggle)  # RMS of the mean-removed error
    assert row["rmse_m"] == pytest.approx(expected, rel=1e-9)
    assert row[f"err_{first}_pct"] == pytest.approx(10.0)
    assert row["param_error_pct"] == pytest.approx(10.0 / len(task.unknowns))


def test_combined_profile_aligns_the_rear_wheel_by_the_wheelbase(pair):
    task, truth = pair
    z, dx = combined_profile(truth.profile, task)
    lag = int(round(task.vehicle().wheelbase / dx))
    assert dx == pytest.approx(25 * 5e-4)
    # the rear wheel passes the same road one wheelbase later: average = front itself
    np.testing.assert_allclose(z, truth.profile[: task.n_samples - lag, 0], atol=1e-12)


def test_validation_reasons(pair):
    task, _ = pair
    ok = {p: 1.0 for p in task.unknowns}
    with pytest.raises(InvalidEstimate, match="shape"):
        validate_estimate(Estimate(np.zeros((3, 2)), ok), task)
    with pytest.raises(InvalidEstimate, match="missing"):
        validate_estimate(Estimate(np.zeros((task.n_samples, 2)), {}), task)
    with pytest.raises(InvalidEstimate, match="not roadbench.Estimate"):
        validate_estimate({"profile": 1}, task)
    bad = np.zeros((task.n_samples, 2))
    bad[0, 0] = np.inf
    with pytest.raises(InvalidEstimate, match="NaN or infinite"):
        validate_estimate(Estimate(bad, ok), task)


def test_scenario_with_no_unknowns_has_no_parameter_error(tmp_path):
    s = Scenario("C", 25.0, 0.0, 0, 0, length=30.0, window=(10.0, 20.0))
    task, truth = make_task(s, DriveCache(tmp_path))
    row = score(task, truth, Estimate(profile=truth.profile))
    assert np.isnan(row["param_error_pct"]) and task.unknowns == ()
