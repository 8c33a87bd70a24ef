"""The online track: causal chunk-by-chunk scoring, its rows and leaderboard section, the
mve-causal baseline, and the command line."""

import json

import numpy as np
import pytest

from roadbench import make_task
from roadbench.bench.reporting.leaderboard import load_results, render, summary
from roadbench.bench.running.online import causal_estimate, is_online, run_online
from roadbench.bench.running.plugins import get_estimator
from roadbench.bench.running.store import row_key
from roadbench.cli import main
from roadbench.env import RoadProfileEnv, public_task_info
from roadbench.estimation import Q_DEFAULT, mve_filter
from roadbench.scenarios import SET_I
from roadbench.scenarios.cache import DriveCache

SCEN = "C-v25-n10-u8-s0"


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return DriveCache(tmp_path_factory.getbasetemp() / "onlinecache")


@pytest.fixture(scope="module")
def task_truth(cache):
    return make_task(SCEN, cache)


def _causal_mve():
    return get_estimator("mve-causal").cls()


def test_chunked_mve_equals_one_batch_filter(task_truth):
    """Carrying the prior across chunks is the same recursion as one run (second method:
    roadbench.estimation.mve_filter over the whole window with the same R)."""
    task, _ = task_truth
    est = causal_estimate(_causal_mve(), task, chunk=333)
    ref = _causal_mve()
    ref.reset(public_task_info(task))
    y = task.y(list(SET_I))
    R = ref._noise(y[:333])  # the first chunk's noise level, as the online filter sets it
    batch = mve_filter(ref._A, ref._G, ref._C, ref._H, np.eye(8) * Q_DEFAULT, R, y,
                       task.x0_mean, task.x0_cov)
    np.testing.assert_allclose(est.profile, batch.d_hat, rtol=0, atol=1e-12)


def test_online_estimate_is_causal(task_truth):
    """Changing the measurements after a chunk leaves every earlier estimate unchanged."""
    import dataclasses

    task, _ = task_truth
    chunk, cut = 400, 1200
    a = causal_estimate(_causal_mve(), task, chunk).profile
    m = task.measurements.copy()
    m.loc[cut:, list(task.channels)] *= -3.0
    b = causal_estimate(_causal_mve(), dataclasses.replace(task, measurements=m), chunk).profile
    np.testing.assert_array_equal(a[:cut], b[:cut])
    assert np.abs(a[cut:] - b[cut:]).max() > 1e-4


def test_causal_estimate_feeds_what_the_env_shows(task_truth, cache, example_plugin):
    """The online scorer's chunks are RoadProfile-v0's observations (same estimate)."""
    task, _ = task_truth
    est = get_estimator("axle-displacement").cls()
    env = RoadProfileEnv(SCEN, chunk=500, cache=cache)
    obs, info = env.reset(seed=0)
    est.reset(info["task"])
    done = False
    while not done:
        obs, _, done, _, _ = env.step(est.step(obs))
    np.testing.assert_allclose(
        causal_estimate(get_estimator("axle-displacement").cls(), task, 500).profile,
        env._estimate, rtol=0, atol=1e-15)


def test_run_online_rows_resume_and_leaderboard(tmp_path, cache, example_plugin):
    out = tmp_path / "run"
    s1 = run_online(["mve-causal", "axle-displacement"], [SCEN], out, chunk=500, jobs=2,
                    cache=cache, progress=False)
    assert s1.written == 2 and s1.failed == 0
    s2 = run_online(["mve-causal"], [SCEN], out, chunk=500, cache=cache, progress=False)
    assert s2.written == 0 and s2.skipped == 1  # resumable
    rows = [json.loads(line)["row"] for line in (out / "results.jsonl").read_text().splitlines()]
    assert {r["track"] for r in rows} == {"online"}
    # the online row of axle-displacement does not collide with its offline row's key
    offline = {k: v for k, v in rows[0].items() if k not in ("track", "chunk")}
    assert row_key(offline) != row_key(rows[0])
    df = load_results(out)
    md = render(df, "md")
    assert "Online track" in md and "mve-causal" in md
    assert summary(df[df["track"] != "online"]).empty
    # the CI check gates the offline track only: an online row is no offline regression
    from roadbench.bench.reporting.leaderboard import check

    base = df.assign(rmse_m=df["rmse_m"] / 10, track="")
    assert check(df, base).compared == 0 and check(base, base).compared == 2
    # the online score is the offline scorer applied to the causal estimate
    from roadbench.bench.running.scoring import score

    task, truth = make_task(SCEN, cache)
    ref = score(task, truth, causal_estimate(_causal_mve(), task, 500))
    row = df[(df["estimator"] == "mve-causal")].iloc[0]
    assert row["nrmse"] == pytest.approx(ref["nrmse"], rel=1e-12)


def test_only_online_estimators_and_no_hidden_online_runs(tmp_path, cache):
    assert is_online(get_estimator("mve-causal").cls)
    assert not is_online(get_estimator("mve-nominal").cls)
    with pytest.raises(ValueError, match="no online mode"):
        run_online(["mve-nominal"], [SCEN], tmp_path, cache=cache, progress=False)
    with pytest.raises(ValueError, match="hidden"):
        run_online(["mve-causal"], [SCEN], tmp_path, secret=object(), progress=False)


def test_cli_online_bad_usage_is_one_line_exit_2(tmp_path, capsys):
    code = main(["run", "--online", "--scenario", SCEN, "--estimator", "mve-nominal",
                 "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert code == 2 and "no online mode" in err and "Traceback" not in err
    key = tmp_path / "k.key"
    assert main(["keygen", str(key)]) == 0
    code = main(["run", "--online", "--scenario", SCEN, "--estimator", "mve-causal",
                 "--secret-key", str(key), "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert code == 2 and "hidden" in err and "Traceback" not in err


def test_mve_causal_conformance():
    from roadbench.testing import check_estimator

    check_estimator(get_estimator("mve-causal").cls)


def test_an_online_run_on_a_grade_the_estimator_cannot_use_simulates_nothing(
        tmp_path, cache, monkeypatch):
    """mve-causal reads displacements, which the phone grade does not measure. Old code:
    run_online ignored the declaration, simulated the drive and failed the row. Now the
    row is not applicable, written before any drive is made."""
    from roadbench.bench.running import online
    from roadbench.bench.running.capabilities import NOT_APPLICABLE

    def no_drive(*a, **k):
        raise AssertionError("a drive was simulated")

    monkeypatch.setattr("roadbench.bench.running.preparation._prepare", no_drive)
    phone = "w3-A-v10-n5-u8-paper-phone-s0"
    s = online.run_online(["mve-causal"], [phone], tmp_path, cache=cache, progress=False)
    assert s.written == 0 and s.failed == 0
    rows = [json.loads(line)["row"] for line in (tmp_path / "results.jsonl").read_text()
            .splitlines()]
    assert [r["status"] for r in rows] == [NOT_APPLICABLE] and rows[0]["track"] == "online"
