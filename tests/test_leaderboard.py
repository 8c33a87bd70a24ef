"""Leaderboard summaries and the CI check, on synthetic rows with known answers."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from roadbench.bench.reporting.leaderboard import check, comparisons, load_results, render, summary
from roadbench.bench.running.scoring import SCORE_COLUMNS
from roadbench.bench.running.store import ResultsStore
from roadbench.cli import main

REQUIRED = ["estimator", "version", "scenario", "status", "rmse_m", "nrmse", "param_error_pct",
            "iri_error_pct", "wall_s", "error"]


def _rows():
    rows = []
    for i, scn in enumerate(["A-v15-n10-u8-s0", "B-v5-n0-u5-s1", "C-v25-n5-u8-s0"]):
        speed = [15.0, 5.0, 25.0][i]
        for name, nrmse in (("reference", 0.02), ("mve-nominal", 0.10), ("good", 0.02),
                            ("half", 0.06), ("broken", 0.5)):
            rows.append({
                "estimator": name, "version": "1", "scenario": scn, "status": "ok",
                "rmse_m": nrmse * 1e-2, "nrmse": nrmse, "param_error_pct": 10 * nrmse,
                "iri_error_pct": -100 * nrmse, "wall_s": 1.0, "error": "", "speed": speed,
                "road_class": scn[0], "noise_pct": float(scn.split("-n")[1].split("-")[0]),
            })
    rows[-1].update(status="failed", error="boom", rmse_m=None, nrmse=None)
    return rows


def _store(tmp_path, rows):
    store = ResultsStore(tmp_path)
    for r in rows:
        store.append(r)
    return tmp_path


def test_the_oracle_is_the_upper_anchor_where_the_rows_have_it(tmp_path):
    """Issue 16 item 6: with oracle rows, 100 = oracle (hand-computed: nominal 0.10,
    oracle 0.01, 'half' 0.06 -> 100 (0.10 - 0.06) / (0.10 - 0.01) = 44.44; against the
    reference 0.02 it would be 50); the reference stays an unranked row."""
    rows = _rows()
    for r in [r for r in rows if r["estimator"] == "reference"]:
        rows.append(r | {"estimator": "oracle", "nrmse": 0.01, "rmse_m": 1e-4})
    df = load_results(_store(tmp_path, rows))
    s = summary(df).set_index("estimator")
    assert s.loc["half", "score"] == pytest.approx(100 * 0.04 / 0.09)
    assert s.loc["oracle", "score"] == pytest.approx(100.0)
    assert s.loc["reference", "score"] == pytest.approx(100 * 0.08 / 0.09)
    assert np.isnan(s.loc["oracle", "rank"]) and np.isnan(s.loc["reference", "rank"])
    assert "100 = as good as the `oracle`" in render(df, "md")
    # a failed oracle everywhere: the reference is the anchor again
    for r in rows:
        if r["estimator"] == "oracle":
            r.update(status="failed", nrmse=None)
    s2 = summary(load_results(_store(tmp_path / "b", rows))).set_index("estimator")
    assert s2.loc["half", "score"] == pytest.approx(50.0)


def test_score_is_100_at_reference_and_0_at_naive(tmp_path):
    s = summary(load_results(_store(tmp_path, _rows()))).set_index("estimator")
    assert s.loc["good", "score"] == pytest.approx(100.0)
    assert s.loc["mve-nominal", "score"] == pytest.approx(0.0)
    assert s.loc["half", "score"] == pytest.approx(50.0)
    assert s.loc["broken", "failures"] == 1
    assert np.isnan(s.loc["reference", "rank"]) and np.isnan(s.loc["reference", "position"])
    # position: failures last, then by median nRMSE
    order = s.dropna(subset=["position"]).sort_values("position").index.tolist()
    assert order == ["good", "half", "mve-nominal", "broken"]
    # three scenarios cannot make any difference significant (the smallest two-sided
    # Wilcoxon p with n = 3 is 0.25), so all four share the first rank
    assert set(s["rank"].dropna()) == {1.0}
    assert s.loc["half", "iri_error_pct_median"] == pytest.approx(6.0)  # absolute


def test_rank_is_on_the_scenarios_every_estimator_ran(tmp_path):
    """An estimator run only on one scenario is not ranked above the others on its own
    (easier) median: it did not run every scenario of the lower anchor, so it has no rank,
    and the others are ranked on all the scenarios they share."""
    rows = [r for r in _rows() if r["estimator"] in ("reference", "mve-nominal", "good")]
    good = [r for r in rows if r["estimator"] == "good"]
    for r, v in zip(good, (0.01, 0.05, 0.05), strict=True):
        r["nrmse"] = v  # own median 0.05, but 0.01 on the first scenario
    rows.append(dict(rows[0], estimator="cherry", nrmse=0.02))  # first scenario only
    s = summary(load_results(_store(tmp_path, rows))).set_index("estimator")
    assert s.loc["good", "nrmse_median"] == pytest.approx(0.05)
    assert s.loc["cherry", "nrmse_median"] == pytest.approx(0.02)  # would rank first
    assert s.loc["good", "position"] == 1 and np.isnan(s.loc["cherry", "position"])
    assert set(s["shared_scenarios"]) == {3}
    md = render(load_results(tmp_path), "md")
    assert "on the 3 scenarios every estimator ran" in md
    assert "not ranked: cherry ran 1 scenario(s) and not 2 of the 3" in md


@pytest.mark.parametrize(("world", "suite"), [(None, "standard-v1"), (2, "standard"),
                                             (3, "standard-w3")])
def test_a_board_too_small_to_rank_points_to_its_worlds_standard_suite(tmp_path, world,
                                                                          suite):
    """Three scenarios cannot separate any pair; the note names the standard suite of the
    rows' world (rows without a world are world 1's), the suite that would rank them."""
    rows = _rows()
    if world is not None:
        for r in rows:
            r["world"] = world
    md = render(load_results(_store(tmp_path, rows)), "md")
    assert f"A larger suite (e.g. {suite}) ranks them." in md


def test_formats(tmp_path):
    df = load_results(_store(tmp_path, _rows()))
    md = render(df, "md")
    # three scenarios cannot separate any pair: no rank, said once
    assert "|  | good |" in md and md.count("no ranks: with 3 scenarios") == 1
    assert "## Median nRMSE by speed" in md and "boom" in md
    csv = render(df, "csv")
    assert csv.splitlines()[0].split(",")[: len(REQUIRED)] == REQUIRED
    html = render(df, "html")
    # three breakdowns, the performance profile, accuracy against CPU time
    assert html.startswith("<!doctype html>") and html.count("data:image/png;base64,") == 5
    assert "http" not in html.replace("http-equiv", "")  # opens without a server
    assert list(df.columns[: len(SCORE_COLUMNS)]) == list(SCORE_COLUMNS)


def test_check_passes_identical_and_fails_doctored(tmp_path):
    base = load_results(_store(tmp_path / "base", _rows()))
    assert check(base, base).ok
    worse = base.copy()
    i = worse.index[(worse.estimator == "good") & (worse.scenario == "B-v5-n0-u5-s1")][0]
    worse.loc[i, "rmse_m"] *= 1.5
    rep = check(worse, base)
    assert not rep.ok and list(rep.regressions["metric"]) == ["rmse_m"]
    assert "+50.0 %" in rep.text()
    within = base.copy()
    within.loc[i, "rmse_m"] *= 1.05
    assert check(within, base).ok  # inside the 10 % tolerance
    failed = base.copy()
    failed.loc[i, ["status", "error"]] = ["timeout", "exceeded"]
    assert list(check(failed, base).regressions["metric"]) == ["status"]


def test_cli_check_exit_codes(tmp_path, capsys):
    run_dir = _store(tmp_path / "run", _rows())
    base = tmp_path / "baseline.csv"
    assert main(["leaderboard", str(run_dir), "--format", "csv", "--out", str(base)]) == 0
    assert main(["check", str(run_dir), "--baseline", str(base)]) == 0
    doctored = pd.read_csv(base)
    doctored.loc[doctored.estimator == "good", "rmse_m"] /= 2  # the baseline was better
    doctored.to_csv(base, index=False)
    assert main(["check", str(run_dir), "--baseline", str(base)]) == 1
    assert "regression" in capsys.readouterr().out
    assert main(["check", str(run_dir), "--baseline", str(tmp_path / "nope.csv")]) == 2


def test_publish_writes_the_leaderboard_files(tmp_path):
    run_dir = _store(tmp_path / "run", _rows())
    assert main(["leaderboard", str(run_dir), "--publish", str(tmp_path / "lb")]) == 0
    names = {p.name for p in (tmp_path / "lb").rglob("*") if p.is_file()}
    assert {"baseline.csv", "LEADERBOARD.md", "index.html", "nrmse_vs_speed.png"} <= names


def test_class_agreement(tmp_path):
    rows = _rows()
    for r in rows:
        r["class_true"] = r["scenario"][0]
        r["class_est"] = r["scenario"][0] if r["estimator"] != "half" else "H"
    s = summary(load_results(_store(tmp_path, rows))).set_index("estimator")
    assert s.loc["good", "class_agreement_pct"] == 100.0
    assert s.loc["half", "class_agreement_pct"] == 0.0


# ------------------------------------------------------------------ issue 17: statistics
STANDARD = Path(__file__).parent.parent / "leaderboard" / "runs" / "standard-v1"


@pytest.fixture(scope="module")
def standard():
    if not (STANDARD / "results.jsonl").exists():
        pytest.skip("the committed standard results are not in this checkout")
    return load_results(STANDARD)


def _pair(tests, a, b):
    return next(t for t in tests if {t.a, t.b} == {a, b})


def test_standard_results_cuckoo_ties_pso_and_the_weighted_objective_wins(standard):
    """On the committed standard results: mve-cuckoo and mve-pso reach the same minimum
    (no significant difference, one shared rank); mve-cuckoo-w is significantly better
    than mve-cuckoo. Both verdicts, with their p-values, are on the page."""
    tests = comparisons(standard)
    same = _pair(tests, "mve-cuckoo", "mve-pso")
    assert not same.significant() and same.p_holm >= 0.05
    better = _pair(tests, "mve-cuckoo-w", "mve-cuckoo")
    assert better.significant() and better.verdict() == "mve-cuckoo-w better"
    s = summary(standard, tests=tests).set_index("estimator")
    assert s.loc["mve-cuckoo", "rank"] == s.loc["mve-pso", "rank"]
    assert s.loc["mve-cuckoo-w", "rank"] < s.loc["mve-cuckoo", "rank"]
    # every competitor's headline interval holds its median
    for f in ("nrmse_median", "score", "param_error_pct_median", "iri_error_pct_median"):
        fin = s.dropna(subset=[f"{f}_lo"])
        assert len(fin) >= 7
        assert np.all(fin[f"{f}_lo"] <= fin[f] + 1e-12)
        assert np.all(fin[f] <= fin[f"{f}_hi"] + 1e-12)
    html = render(standard, "html")
    for t, verdict in ((same, "not significant"), (better, "mve-cuckoo-w better")):
        a, b = sorted((t.a, t.b), key=lambda n: s.loc[n, "position"])
        row = html.split(f'data-pair="{a}|{b}"')[1].split("</tr>")[0]
        assert verdict in row and f'data-v="{t.p_holm!r}"' in row


def test_csv_keeps_every_column_and_adds_the_new_ones(tmp_path):
    df = load_results(_store(tmp_path / "run", _rows()))
    out = tmp_path / "board.csv"
    out.write_text(render(df, "csv"))
    back = pd.read_csv(out)
    assert list(back.columns[: len(df.columns)]) == list(df.columns)
    for c in ("condition", "perf_ratio", "rank", "score_lo", "score_hi", "nrmse_median_lo"):
        assert c in back.columns
    # per-row ratio to the scenario's best competitor (Dolan–Moré): good is the best
    assert np.allclose(back.loc[back.estimator == "good", "perf_ratio"], 1.0)
    assert np.allclose(back.loc[back.estimator == "half", "perf_ratio"], 3.0)
    # the CSV reads back as results: rendering it again neither duplicates nor renames
    again = render(load_results(out), "csv").splitlines()[0].split(",")
    assert sorted(again) == sorted(back.columns)
    assert check(load_results(out), df).ok


@pytest.mark.parametrize("case", ["one-estimator", "one-scenario", "all-failed", "nan"])
def test_odd_results_render_a_page_with_the_reason(tmp_path, case, capsys):
    rows = _rows()
    if case == "one-estimator":
        rows = [r for r in rows if r["estimator"] == "half"]
        reason = "a single estimator"
    elif case == "one-scenario":
        rows = [r for r in rows if r["scenario"] == "A-v15-n10-u8-s0"]
        reason = "fewer than two scenarios"
    elif case == "all-failed":
        for r in rows:
            r.update(status="failed", error="deliberate", rmse_m=None, nrmse=None)
        reason = "every estimate failed"
    else:
        for r in rows:
            r.update(nrmse=float("nan"), rmse_m=float("nan"), param_error_pct=float("nan"),
                     iri_error_pct=float("nan"), wall_s=float("nan"))
        reason = "no finite nRMSE"
    run_dir = _store(tmp_path / "run", rows)
    for fmt in ("md", "csv", "html"):
        assert main(["leaderboard", str(run_dir), "--format", fmt,
                     "--out", str(tmp_path / f"lb.{fmt}")]) == 0
    html = (tmp_path / "lb.html").read_text()
    assert reason in html and reason in (tmp_path / "lb.md").read_text()
    assert html.rstrip().endswith("</html>")


def test_a_blank_score_says_why(tmp_path):
    rows = [r for r in _rows() if r["estimator"] != "mve-nominal"]
    df = load_results(_store(tmp_path, rows))
    assert summary(df)["score"].isna().all()
    why = "the anchor of score 0, `mve-nominal`, has no rows"
    assert why in render(df, "md") and why in render(df, "html")
    rows = [r for r in _rows() if r["estimator"] != "reference"]
    df = load_results(_store(tmp_path / "noref", rows))
    assert "the anchor of score 100, `reference`, has no rows" in render(df, "md")


def test_a_store_resumed_after_a_code_change_shows_the_newest_row_of_each_place(tmp_path):
    """Rows of the same estimator and scenario computed by two versions of the code have
    two keys (the code is part of a row's key): the board shows the later-written one,
    one row per place, whatever its version or status."""
    old = [{**r, "code": "c0de0ld"} for r in _rows()]
    new = [{**r, "code": "c0de2ew", "version": "2", "nrmse": 0.07, "status": "ok",
            "error": ""} for r in _rows() if r["estimator"] == "half"]
    df = load_results(_store(tmp_path, old + new))
    assert len(ResultsStore(tmp_path).frame()) == len(old) + len(new)  # both kept
    assert len(df) == len(old)  # one per (estimator, scenario)
    half = df[df["estimator"] == "half"]
    assert set(half["version"]) == {"2"} and list(half["nrmse"]) == [0.07] * 3
    broken = df[(df["estimator"] == "broken") & (df["status"] == "failed")]
    assert len(broken) == 1  # untouched places keep their row
