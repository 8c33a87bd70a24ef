"""Hidden and public rows in one leaderboard: split, redaction, hidden-versus-public
ratios, and a CI check that never compares across worlds. (What a hidden run publishes,
aggregates only: tests/test_boundary.py::test_the_publication_holds_no_per_scenario_value.)"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from roadbench.bench.reporting.evaluations import redact, side_by_side, split
from roadbench.bench.reporting.leaderboard import check, load_results
from roadbench.bench.running.store import ResultsStore
from roadbench.scenarios.secret import keygen

pytestmark = pytest.mark.ci

SCN = ["A-v15-n10-u8-s0", "B-v5-n0-u5-s1", "C-v25-n5-u8-s0"]


def _rows(fingerprint: str, scale: float) -> list[dict]:
    rows = []
    for i, scn in enumerate(SCN):
        for name, nrmse in (("reference", 0.02), ("mve-nominal", 0.10), ("good", 0.03)):
            rows.append({
                "estimator": name, "version": "1", "scenario": scn, "status": "ok",
                "key_fingerprint": fingerprint, "rmse_m": nrmse * 1e-2 * scale,
                "nrmse": nrmse * scale * (1 + 0.01 * i), "param_error_pct": 10 * nrmse,
                "err_Mv_pct": -7.5 + i, "iri_true": 2.0 + i, "iri_est": 2.1 + i,
                "class_true": "A", "class_est": "A", "iri_error_pct": 5.0, "wall_s": 1.0,
                "error": "", "speed": 15.0, "road_class": scn[0], "noise_pct": 10.0,
            })
    return rows


@pytest.fixture
def key(tmp_path):
    """A key of this test (hidden rows are stored under an HMAC of a key derived from it)."""
    return keygen(tmp_path / "test.key")


@pytest.fixture
def mixed(tmp_path, key) -> pd.DataFrame:
    store = ResultsStore(tmp_path / "run", secret=key)
    for r in _rows("", 1.0) + _rows(key.fingerprint, 1.1):
        store.append(r)
    return load_results(tmp_path / "run", key)


def test_split_and_redact(mixed, key):
    public, hidden = split(mixed)
    assert len(public) == len(hidden) == 9
    assert set(hidden["key_fingerprint"]) == {key.fingerprint}
    red = redact(hidden)
    assert red["err_Mv_pct"].isna().all() and red["iri_true"].isna().all()
    assert (red["class_true"] == "").all()
    np.testing.assert_array_equal(red["nrmse"], hidden["nrmse"])  # the scores stay
    assert public["err_Mv_pct"].notna().all()  # public rows are never touched


def test_two_keys_are_never_ranked_together(mixed, key):
    other = mixed[mixed["key_fingerprint"] == key.fingerprint].assign(
        key_fingerprint="fedcba9876543210")
    with pytest.raises(ValueError, match="2 secret keys"):
        split(pd.concat([mixed, other]))


def test_side_by_side_is_the_ratio_of_medians_on_shared_ids(mixed):
    public, hidden = split(mixed)
    t = side_by_side(hidden, public).set_index("estimator")
    np.testing.assert_allclose(t["hidden_over_public"], 1.1, rtol=1e-12)
    assert (t["scenarios"] == 3).all()
    # every resample has the same ratio 1.1 (hidden = 1.1 x public row by row)
    np.testing.assert_allclose(t["ratio_lo"], 1.1, rtol=1e-12)
    np.testing.assert_allclose(t["ratio_hi"], 1.1, rtol=1e-12)


def test_the_ratio_interval_covers_the_truth_of_two_samples_of_one_distribution():
    """Hidden and public nRMSE drawn from one log-normal (the hidden world is the same
    world): the 95 % interval of the ratio of medians covers 1 in about 95 % of 200
    repetitions (binomial: 95 % +- 3.1 % at 2 sigma; the bootstrap percentile interval
    of a median is known to be a little narrow at n = 60, so 85 % is the floor)."""
    rng = np.random.default_rng(1)
    ids = [f"w2-A-v10-n0-u8-car-ideal-s{i}" for i in range(60)]
    cover = 0
    for _ in range(200):
        mk = lambda: pd.DataFrame({"estimator": "e", "status": "ok", "scenario": ids,  # noqa: E731
                                   "nrmse": np.exp(rng.normal(-4, 0.5, len(ids)))})
        t = side_by_side(mk(), mk(), n_boot=400).iloc[0]
        cover += t["ratio_lo"] <= 1.0 <= t["ratio_hi"]
    assert cover >= 170


def test_check_compares_hidden_with_hidden_and_public_with_public(mixed):
    public, hidden = split(mixed)
    assert check(public, mixed).compared == 9 and check(public, mixed).ok
    assert check(hidden, mixed).compared == 9 and check(hidden, mixed).ok
    worse = public.assign(rmse_m=public["rmse_m"] * 1.5)
    assert not check(worse, mixed).ok  # the check can fail
    assert check(worse, hidden).compared == 0  # a public run never meets hidden rows
