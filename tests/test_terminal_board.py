"""The terminal leaderboard (``roadbench leaderboard DIR``, the board after ``roadbench
run``): at most 120 columns, a one-line legend, and ranks only where the suite can
separate a pair (checked against the exact null distribution of the signed-rank sum)."""

import itertools
import math

import numpy as np
import pandas as pd
import pytest

from roadbench.bench.reporting.statistics import can_separate, pairwise, smallest_p
from roadbench.bench.reporting.terminal import interval_text
from roadbench.bench.running.store import ResultsStore
from roadbench.cli import main
from roadbench.scenarios.suites import suite_ids

LONG = "a-plugin-with-a-rather-long-estimator-name"


def _exact_smallest_p(n: int) -> float:
    """The smallest two-sided exact Wilcoxon signed-rank p on ``n`` untied pairs, from
    the null distribution of T+ enumerated over all 2**n sign patterns."""
    sums = [sum(r for r, s in zip(range(1, n + 1), signs, strict=True) if s)
            for signs in itertools.product((0, 1), repeat=n)]
    top = max(sums)
    return min(1.0, 2 * sum(t >= top for t in sums) / len(sums))


@pytest.mark.parametrize("n", [3, 5, 6, 8, 10])
def test_smallest_p_is_the_exact_tail_of_the_most_extreme_signs(n):
    assert smallest_p(n) == pytest.approx(_exact_smallest_p(n), rel=1e-12)
    assert smallest_p(5) > 0.05  # the quick suite: no pair can ever separate


def _row(name, scn, nrmse, i):
    vehicle, sensor = scn.split("-")[5:7]
    return {"estimator": name, "version": "1", "scenario": scn, "status": "ok",
            "nrmse": nrmse, "rmse_m": nrmse * 1e-3, "param_error_pct": 0.0 if name in (
                "reference", "oracle") else 50 * nrmse, "iri_error_pct": 30 * nrmse,
            "wall_s": 1.0 + i, "cpu_s": 1.0, "error": "", "vehicle": vehicle,
            "sensor": sensor, "road_class": scn.split("-")[1], "speed": 10.0,
            "noise_pct": 0.0, "n_unknowns": 8}


def _run(tmp_path, scenarios, estimators):
    """A run directory of synthetic rows: ``estimators`` name → nRMSE per scenario."""
    store = ResultsStore(tmp_path)
    for i, scn in enumerate(scenarios):
        for name, f in estimators.items():
            store.append(_row(name, scn, f(i), i))
    return tmp_path


def _board(tmp_path, capsys, *extra):
    assert main(["leaderboard", str(tmp_path), *extra]) == 0
    return capsys.readouterr().out


QUICKISH = {
    "oracle": lambda i: 0.01 * (1 + 0.1 * i),
    "reference": lambda i: 0.02 * (1 + 0.1 * i),
    "ekf-augmented": lambda i: 0.03 * (1 + 0.13 * i),
    "mve-nominal": lambda i: 0.10 * (1 + 0.07 * i),
    LONG: lambda i: 0.05 * (1 + 0.2 * i),
    "zero": lambda i: 1.0,  # the zero profile: last on every scenario
}


def test_the_quick_board_fits_120_columns_has_a_legend_and_no_ranks(tmp_path, capsys):
    from scipy import stats

    ids = suite_ids("quick")
    assert len(ids) == 5
    # independently of the board: no pair of these estimators separates, not even the
    # zero profile from the best (scipy's exact two-sided Wilcoxon on the log ratios)
    comp = [k for k in QUICKISH if k not in ("oracle", "reference")]
    for a, b in itertools.combinations(comp, 2):
        d = [math.log(QUICKISH[a](i) / QUICKISH[b](i)) for i in range(5)]
        assert stats.wilcoxon(d).pvalue >= 0.0625 > 0.05
    out = _board(_run(tmp_path, ids, QUICKISH), capsys)
    lines = out.splitlines()
    assert max(map(len, lines)) <= 120
    legend = [ln for ln in lines if ln.startswith("score: 0 = mve-nominal, 100 = oracle")]
    assert len(legend) == 1
    assert all(w in legend[0] for w in ("reference: ", "oracle: ", "95 % interval"))
    # no rank anywhere: no rank column, and the reason said once
    head = next(ln for ln in lines if ln.lstrip().startswith("estimator"))
    assert "rank" not in head.split()
    assert out.count("no ranks: with 5 scenarios") == 1
    assert "0.0625" in out  # the smallest possible p, computed
    # still best first: the zero profile is the last competitor, the anchors below
    names = [ln.split()[0] for ln in lines[lines.index(head) + 2:] if ln.strip()]
    comp = names[:names.index("oracle")]
    assert comp[-1] == "zero" and comp[0] == "ekf-augmented"
    assert any(n.startswith(LONG[:10]) for n in comp)
    # intervals as value [low, high], never "(a–b)"
    assert "–" not in out and "[" in out
    wide = _board(tmp_path, capsys, "--wide")
    assert LONG in wide and "RMSE (mm)" in wide and "version" in wide


def test_a_large_enough_suite_ranks_a_clearly_worse_estimator_last(tmp_path, capsys):
    ids = [f"w2-A-v10-n0-u8-car-lab-s{i}" for i in range(12)]
    est = {k: QUICKISH[k] for k in ("reference", "ekf-augmented", "mve-nominal", "zero")}
    run = _run(tmp_path, ids, est)
    # the same Holm family the board tests: 6 pairs of 12 scenarios can separate
    errors = pd.DataFrame({k: [f(i) for i in range(12)] for k, f in est.items()})
    tests = pairwise(errors)
    assert can_separate(tests) and smallest_p(12) * len(tests) < 0.05
    out = _board(run, capsys)
    lines = out.splitlines()
    assert max(map(len, lines)) <= 120 and "no ranks" not in out
    head = next(ln for ln in lines if ln.lstrip().startswith("rank"))
    body = [ln.split() for ln in lines[lines.index(head) + 2:] if ln.strip()]
    ranks = {r[1]: int(r[0]) for r in body if r[0].isdigit()}
    assert ranks == {"ekf-augmented": 1, "mve-nominal": 2, "zero": 3}
    assert "reference" in [r[0] for r in body]  # the anchor row, unranked
    assert np.all(np.isfinite([t.p_holm for t in tests]))


def test_the_board_after_run_is_the_terminal_one(tmp_path, capsys):
    from roadbench.cli._board import _run_summary

    text = _run_summary(_run(tmp_path, suite_ids("quick"), QUICKISH))
    assert text == _board(tmp_path, capsys)[:-1]  # print adds the newline


@pytest.mark.parametrize("args, shown", [
    ((5.048, -119.3, 93.4), "5.0 [-119.3, 93.4]"),
    ((0.04952, 0.0264, 0.0784), "0.050 [0.026, 0.078]"),
    ((2.151, 0.781, 27.3), "2.2 [0.8, 27.3]"),
    ((15.89, -0.00145, 31.8), "16 [0, 32]"),  # never "-0"
    ((100.0, 100.0, 100.0), "100"),  # an anchor against itself: no interval
    ((0.1284, math.nan, math.nan), "0.128"),
    ((math.nan, 1.0, 2.0), ""),
])
def test_intervals_are_shown_at_the_precision_their_width_supports(args, shown):
    assert interval_text(*args) == shown


def test_a_score_interval_is_in_whole_points_when_it_is_wide():
    assert interval_text(5.048, -119.3, 93.4, least=1) == "5 [-119, 93]"
