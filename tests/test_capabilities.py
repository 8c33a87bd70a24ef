"""Capabilities before work: an estimator's declared needs (``requires``) are checked on
the scenario's declared fields before any drive is simulated; a pair it cannot do is a
``not applicable`` row, said once per estimator, and no failure on the board."""

import dataclasses
import itertools
import json

import pytest

import roadbench
from roadbench.bench.running import preparation
from roadbench.bench.running.capabilities import NOT_APPLICABLE, Requirements, unmet
from roadbench.bench.running.plugins import get_estimator
from roadbench.cli import main
from roadbench.physics.grades import SENSOR_GRADES
from roadbench.scenarios import SET_I, SET_II, Scenario
from roadbench.scenarios.suites import STANDARD_V2_AXES

PHONE = "w2-A-v10-n0-u8-car-phone-s0"


def _phone_standard() -> list[str]:
    """The standard suite's grid with every scenario on the phone grade (128 ids)."""
    ax = STANDARD_V2_AXES
    return [f"w2-{c}-v{v}-n{n}-u8-{veh}-phone-s{s}" for n, v, c, veh, s in itertools.product(
        ax["noise_pct"], ax["speed"], ax["road_class"], ax["vehicle"], ax["seed"])]


def test_the_phone_grade_has_no_displacement_and_the_mve_family_says_so():
    phone = Scenario.parse(PHONE)
    # independent of the check: the phone grade's datasheet figures have no displacement
    assert SENSOR_GRADES["phone"].disp_std is None
    assert not any(c.startswith("disp_") for c in phone.channels)
    for name in ("mve-cuckoo-w", "mve-cuckoo", "mve-pso", "mve-nominal", "mve-causal"):
        why = unmet(get_estimator(name).cls, phone)
        assert why is not None and "disp_front" in why and "phone" in why, name
        for grade in ("ideal", "lab", "mems"):
            assert unmet(get_estimator(name).cls, Scenario.parse(PHONE.replace(
                "phone", grade))) is None, (name, grade)
    assert unmet(get_estimator("ekf-augmented").cls, phone) is None  # uses what there is


def test_requirements_on_sensor_grades_and_unknown_sets():
    req = Requirements(sensors=("ideal", "lab"), unknowns=(5,))
    assert "not mems" in req.unmet(Scenario.parse("w2-A-v10-n0-u5-car-mems250-s0"))
    assert "not 8" in req.unmet(Scenario.parse("w2-A-v10-n0-u8-car-lab-s0"))
    assert req.unmet(Scenario.parse("w2-A-v10-n0-u5-car-lab-s0")) is None
    assert Requirements(channels=SET_I + SET_II).unmet(Scenario.parse("A-v15-n10-u8-s0")) is None
    with pytest.raises(ValueError, match="unknown channel"):
        Requirements(channels=("acc_roof",))
    with pytest.raises(ValueError, match="unknown sensor grade"):
        Requirements(sensors=("radar",))
    with pytest.raises(TypeError, match="tuple"):
        Requirements(channels="acc_body")
    assert roadbench.Requirements is Requirements


@pytest.fixture
def prepared(monkeypatch):
    """The scenarios the runner prepares (simulates): recorded, and not simulated here
    (preparing raises, so a prepared scenario's rows are 'failed')."""
    seen = []

    def fake(scenario, cache, anchors=()):
        seen.append(scenario.id)
        raise RuntimeError("not simulated in this test")

    monkeypatch.setattr(preparation, "_prepare", fake)  # what the runner's _prepared calls
    return seen


def _rows(out):
    return [json.loads(ln)["row"] for ln in (out / "results.jsonl").read_text().splitlines()]


def test_run_on_the_standard_grid_on_the_phone_grade_simulates_nothing(
        tmp_path, capsys, prepared):
    ids = _phone_standard()
    assert len(ids) == 128
    out = tmp_path / "run"
    args = ["run", "--estimator", "mve-cuckoo-w", "--out", str(out), "--no-cache"]
    args += [a for i in ids for a in ("--scenario", i)]
    assert main(args) == 0
    assert prepared == []  # no drive simulated, not even for the anchors
    cap = capsys.readouterr()
    lines = [ln for ln in cap.err.splitlines() if "not applicable" in ln]
    # one line per estimator: the one asked for and the score's lower anchor
    assert [ln.split(":")[1].strip() for ln in lines] == ["mve-cuckoo-w", "mve-nominal"]
    assert all("not applicable on 128 of 128 scenario(s), skipped before simulating" in ln
               for ln in lines)
    rows = _rows(out)
    assert {r["estimator"] for r in rows} == {"mve-cuckoo-w", "mve-nominal"}
    assert len(rows) == 256 and {r["status"] for r in rows} == {NOT_APPLICABLE}
    assert "0 failed" in cap.out
    assert "not applicable (not run, not failed): mve-cuckoo-w on 128 scenario(s)" in cap.out
    # a rerun writes nothing new and still simulates nothing
    assert main(args) == 0
    assert len(_rows(out)) == 256 and prepared == []


def test_a_mixed_run_prepares_only_what_some_estimator_can_use(tmp_path, capsys, prepared):
    out = tmp_path / "run"
    ideal = PHONE.replace("phone", "ideal")
    assert main(["run", "--estimator", "mve-cuckoo-w", "--scenario", PHONE,
                 "--scenario", ideal, "--out", str(out), "--no-cache"]) == 0
    assert prepared == [ideal]
    capsys.readouterr()
    prepared.clear()
    out2 = tmp_path / "run2"
    assert main(["run", "--estimator", "mve-cuckoo-w", "--estimator", "ekf-augmented",
                 "--scenario", PHONE, "--out", str(out2), "--no-cache"]) == 0
    assert prepared == [PHONE]  # the EKF can use it
    status = {r["estimator"]: r["status"] for r in _rows(out2)}
    assert status == {"mve-cuckoo-w": NOT_APPLICABLE, "mve-nominal": NOT_APPLICABLE,
                      "ekf-augmented": "failed", "oracle": "failed"}  # reference: no channels
    board = capsys.readouterr().out
    assert "not applicable (not run, not failed): mve-cuckoo-w on 1 scenario(s)" in board


def test_the_board_leaves_not_applicable_rows_out_of_every_figure(tmp_path, capsys):
    from roadbench.bench.running.store import ResultsStore

    store = ResultsStore(tmp_path)
    ids = [f"w2-A-v10-n0-u8-car-lab-s{i}" for i in range(4)]
    for i, s in enumerate(ids):
        for name, v in (("oracle", 0.01), ("mve-nominal", 0.1), ("mine", 0.05)):
            store.append({"estimator": name, "version": "1", "scenario": s, "status": "ok",
                          "nrmse": v * (1 + 0.1 * i), "rmse_m": v / 100, "error": ""})
    store.append({"estimator": "mine", "version": "1", "scenario": PHONE,
                  "status": NOT_APPLICABLE, "error": "needs disp_front"})
    assert main(["leaderboard", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "on 4 scenarios" in out and "failures (" not in out
    assert out.count("not applicable (not run, not failed): mine on 1 scenario(s): "
                     "needs disp_front") == 1
    html = tmp_path / "lb.html"
    assert main(["leaderboard", str(tmp_path), "--format", "html", "--out", str(html)]) == 0
    assert "not applicable (not run, not failed): mine" in html.read_text()
    assert PHONE not in html.read_text().split('id="rows-data"')[1]
    csv = tmp_path / "lb.csv"
    assert main(["leaderboard", str(tmp_path), "--format", "csv", "--out", str(csv)]) == 0
    import pandas as pd

    rows = pd.read_csv(csv)
    assert len(rows) == 13 and (rows["status"] == NOT_APPLICABLE).sum() == 1


def test_the_example_plugin_needs_only_the_axle_accelerations(example_plugin):
    """The example integrates the axle accelerations where no displacement is measured:
    applicable on the phone grade; not on a scenario that measures no axle acceleration."""
    cls = get_estimator("axle-displacement").cls
    assert cls.requires.channels == ("acc_front", "acc_rear")
    assert unmet(cls, Scenario.parse(PHONE)) is None
    body_only = dataclasses.replace(Scenario.parse("A-v15-n10-u8-s0"),
                                    channels=("acc_body", "disp_body"))
    assert "acc_front, acc_rear" in unmet(cls, body_only)


def test_a_sandboxed_discovery_report_of_requires_is_validated_data():
    """In a hidden run the trusted side never sees the estimator class: its ``requires``
    arrives as plain data from the sandboxed discovery, and anything malformed is taken as
    no declaration (the estimator runs, and fails on its own, rather than hiding rows)."""
    from roadbench.bench.running.capabilities import Requirements
    from roadbench.bench.running.discovery import _requirements

    good = {"channels": ["disp_front", "acc_body"], "sensors": ["ideal"], "unknowns": [8]}
    assert _requirements(good) == Requirements(("disp_front", "acc_body"), ("ideal",), (8,))
    for bad in (None, "disp_front", {"channels": "disp_front"},
                {"channels": ["no_such_channel"]}, {"sensors": ["x" * 10]},
                {"unknowns": [True]}, {"unknowns": ["8"]}, {"channels": ["acc_body"] * 65},
                {"channels": [{"__reduce__": 1}]}):
        assert _requirements(bad) == Requirements(), bad


def test_an_estimator_of_one_grade_is_not_ranked_and_leaves_the_others_like_for_like(
        tmp_path):
    """A phone-only estimator beside full-suite ones (world 3's board: whittle-rts and
    the MVE family share no scenario). Old code: the shared set was empty, so positions
    fell back to the names' order (axle-displacement ranked above ml-wheelbase at 1/40 of
    its error). Now the others are ranked on the lower anchor's scenarios by their medians
    there, and the narrow one has no rank, with a note saying why."""
    import pandas as pd

    from roadbench.bench.reporting.leaderboard import board, load_results
    from roadbench.bench.running.store import ResultsStore

    rows = []
    lab = [f"w3-A-v10-n5-u8-paper-lab-s{i}" for i in range(6)]
    phone = [f"w3-A-v10-n5-u8-paper-phone-s{i}" for i in range(6)]
    for i, s in enumerate(lab + phone):
        on_phone = s in phone
        for name, v in (("oracle", 0.01), ("zz-best", 0.02), ("aa-worst", 0.3),
                        ("mve-nominal", 0.1), ("phone-only", 0.5)):
            if (name == "mve-nominal" and on_phone) or (name == "phone-only" and not on_phone):
                continue
            rows.append({"estimator": name, "version": "1", "scenario": s, "status": "ok",
                         "nrmse": v * (1 + 0.05 * (i % 6)), "rmse_m": v / 100, "error": ""})
    store = ResultsStore(tmp_path)
    for r in rows:
        store.append(r)
    b = board(load_results(tmp_path))
    pos = b.summary.set_index("estimator")["position"]  # six scenarios: ranks are shared
    assert pos["zz-best"] < pos["mve-nominal"] < pos["aa-worst"]
    assert pd.isna(pos["phone-only"]) and pd.isna(b.summary.set_index("estimator")["rank"][
        "phone-only"])
    shared = b.summary.set_index("estimator")["shared_scenarios"]
    assert set(shared) == {6}  # the lab scenarios: the phone-only one shrinks nothing
    assert any(n.startswith("not ranked: phone-only ran 6 scenario(s) and not 6 of the 6")
               for n in b.notes)
