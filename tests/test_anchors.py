"""The score's anchors: every ``roadbench run`` computes both, so the score is never blank
for want of them."""

import types
from pathlib import Path

import numpy as np
import pytest

from roadbench import Scenario
from roadbench.bench.reporting.leaderboard import summary
from roadbench.bench.running.anchors import LOWER, UPPER, with_anchors
from roadbench.bench.running.runner import run
from roadbench.cli import main
from roadbench.scenarios.cache import DriveCache

HERE = Path(__file__).parent
TINY = Scenario("C", 25.0, 5.0, 2, 0, length=30.0, window=(10.0, 20.0))



def test_a_run_with_anchors_scores_an_estimator_run_alone(plugins, tmp_path):
    """Asked only for a flat-road estimator, the run adds the lower anchor's rows beside the
    reference's, and the flat road's score follows from its nRMSE of exactly 1."""
    s = run(["t-zero"], [TINY], tmp_path, cache=DriveCache(tmp_path / "cache"),
            progress=False, anchors=True)
    df = s.results
    assert set(df["estimator"]) == {"t-zero", LOWER, UPPER}
    row = summary(df).set_index("estimator").loc["t-zero"]
    n, r = (float(df.loc[df.estimator == e, "nrmse"].iloc[0]) for e in (LOWER, UPPER))
    assert row["score"] == pytest.approx(100 * (n - 1.0) / (n - r), rel=1e-9)
    assert np.isfinite(row["score"])


def test_with_anchors_adds_the_lower_anchor_once(plugins):
    assert with_anchors(["t-zero"]) == ["t-zero", LOWER]
    assert with_anchors([LOWER, "t-zero"]) == [LOWER, "t-zero"]


def test_roadbench_run_asks_for_the_anchors(plugins, monkeypatch, tmp_path):
    seen = {}

    def fake_run(estimators, scenarios, out, **kw):
        seen.update(kw)
        return types.SimpleNamespace(written=0, skipped=0, failed=0, elapsed_s=0.0)

    monkeypatch.setattr("roadbench.bench.running.runner.run", fake_run)
    assert main(["run", "--scenario", "A-v15-n10-u8-s0", "--estimator", "t-zero",
                 "--out", str(tmp_path), "--quiet"]) == 0
    assert seen["anchors"] is True
