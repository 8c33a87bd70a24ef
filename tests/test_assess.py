"""roadbench assess: bad input as one clear message, and IRI recovered from an exported drive."""

import re

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from roadbench import make_task
from roadbench.assess import assess, read_measurements, task_from_measurements
from roadbench.bench.running.scoring import combined_profile
from roadbench.cli import main
from roadbench.condition.iri import iri
from roadbench.physics.sensors import measure
from roadbench.physics.vehicle import CHANNELS, HalfCar
from roadbench.scenarios.cache import DriveCache

SCN = "A-v15-n5-u8-s0"


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    d = tmp_path_factory.mktemp("assess")
    _, truth = make_task(SCN, DriveCache(d / "cache"))
    df = measure(truth.drive, list(CHANNELS), noise_pct=5.0, seed=0)
    path = d / "drive.csv"
    df.to_csv(path, index=False, float_format="%.10e")
    return path, truth, df


def _write(tmp_path, df, name="m.csv"):
    p = tmp_path / name
    df.to_csv(p, index=False)
    return p


def test_assess_recovers_the_iri_of_an_exported_drive_within_5pct(exported, tmp_path):
    path, truth, _ = exported
    df = read_measurements(path)
    task = task_from_measurements(df, HalfCar.nominal(), 15.0)
    result = assess(task, "mve-nominal")
    z_true, dx = combined_profile(truth.drive.roughness, task)
    iri_true = iri(z_true - z_true.mean(), dx)
    assert result.iri == pytest.approx(iri_true, rel=0.05)
    assert result.road_class == "A"
    # segments cover the drive and their step-weighted mean is the whole IRI
    seg = result.segments
    assert seg["start_m"].iloc[0] == pytest.approx(0.0) and len(seg) == 14
    # the lead-in's segments are at most low confidence, the rest here high
    from roadbench.assess import LEAD_IN_M

    early = seg["start_m"] < LEAD_IN_M
    assert (seg.loc[early, "confidence"] == "low").all() and early.sum() == 3
    assert (seg.loc[~early, "confidence"] == "high").all()


def test_cli_assess_writes_outputs(exported, tmp_path, capsys):
    path, *_ = exported
    out = tmp_path / "out"
    assert main(["assess", str(path), "--speed", "15", "--estimator", "mve-nominal",
                 "--out", str(out)]) == 0
    for f in ("profile.csv", "iri_segments.csv", "summary.csv", "report.png"):
        assert (out / f).stat().st_size > 0
    assert "ISO 8608 class A" in capsys.readouterr().out
    prof = pd.read_csv(out / "profile.csv")
    assert list(prof.columns) == ["x", "z"] and prof["x"].is_monotonic_increasing


def _bad_cases(df):
    cases = {}
    cases["missing acc_front"] = (df.drop(columns=["acc_front"]), "missing channel(s) acc_front")
    cases["no t"] = (df.drop(columns=["t"]), "missing column 't'")
    nan = df.copy()
    nan.loc[100, "acc_rear"] = np.nan
    cases["nan"] = (nan, "NaN")
    dup = df.copy()
    dup.loc[50, "t"] = dup.loc[49, "t"]
    cases["duplicate t"] = (dup, "duplicate time")
    dec = df.copy()
    dec.loc[60, "t"] = dec.loc[58, "t"] - 1e-4
    cases["decreasing t"] = (dec, "time decreases")
    irr = df.copy()
    irr["t"] = irr["t"] * (1 + 0.3 * (np.arange(len(irr)) % 2) / len(irr))
    irr.loc[len(irr) // 2:, "t"] += 0.0002
    cases["irregular t"] = (irr, "irregular time")
    g = df.copy()
    for c in ("acc_front", "acc_rear", "acc_body"):
        g[c] = g[c] / 9.80665
    cases["g units"] = (g, "looks like g")
    grav = df.copy()
    grav["acc_body"] = grav["acc_body"] + 9.81
    cases["gravity"] = (grav, "remove gravity")
    mm = df.copy()
    mm["disp_front"] = mm["disp_front"] * 1000
    cases["mm"] = (mm, "mm given")
    ms = df.copy()
    ms["t"] = ms["t"] * 1000
    cases["ms"] = (ms, "t in ms")
    extra = df.copy()
    extra["speedometer"] = 1.0
    cases["unknown column"] = (extra, "unknown column")
    return cases


def test_each_bad_input_is_one_line_and_exit_2(exported, tmp_path, capsys):
    _, _, df = exported
    small = df.iloc[:4000].reset_index(drop=True)
    for label, (bad, needle) in _bad_cases(small).items():
        p = _write(tmp_path, bad, f"{label.replace(' ', '_')}.csv")
        with pytest.raises(ValueError, match=re.escape(needle)):
            read_measurements(p)
        assert main(["assess", str(p), "--speed", "15", "--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and needle in err, (label, err)


def test_not_a_file_and_empty(tmp_path):
    with pytest.raises(ValueError, match="not found"):
        read_measurements(tmp_path / "missing.csv")
    (tmp_path / "empty.csv").write_text("")
    with pytest.raises(ValueError, match="not a readable CSV"):
        read_measurements(tmp_path / "empty.csv")


@given(st.data())
@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_reader_never_crashes_on_corrupted_csv(exported, tmp_path_factory, data):
    """Any mangled file is either read or rejected with a one-line ValueError."""
    _, _, df = exported
    small = df.iloc[:600].copy()
    rows = data.draw(st.lists(st.integers(0, len(small) - 1), max_size=5))
    cols = data.draw(st.lists(st.sampled_from(list(small.columns)), max_size=3))
    values = data.draw(st.lists(st.sampled_from([np.nan, np.inf, -1e30, 0.0, "x", ""]),
                                min_size=1, max_size=3))
    for i, r in enumerate(rows):
        for c in cols:
            small[c] = small[c].astype(object)
            small.loc[r, c] = values[i % len(values)]
    p = tmp_path_factory.mktemp("hyp") / "m.csv"
    small.to_csv(p, index=False)
    try:
        read_measurements(p)
    except ValueError as exc:
        assert "\n" not in str(exc)


@pytest.fixture
def slow_plugin(monkeypatch):
    """The test plugins (t-slow: one second per estimate), in this process."""
    from pathlib import Path

    from roadbench.bench.running.plugins import reset_plugins

    here = Path(__file__).parent
    monkeypatch.setenv("ROADBENCH_PLUGIN_MODULES", "roadbench_testplugins")
    monkeypatch.syspath_prepend(str(here))
    reset_plugins()
    yield
    reset_plugins()


def test_assess_reports_progress_while_estimating(exported, tmp_path, capsys, monkeypatch,
                                                  slow_plugin):
    """Issue 13 item 11. Old code: nothing between 'estimating ...' and the result."""
    import roadbench.cli._drives

    monkeypatch.setattr(roadbench.cli._drives, "HEARTBEAT_S", 0.1)
    path, *_ = exported
    assert main(["assess", str(path), "--speed", "15", "--estimator", "t-slow",
                 "--out", str(tmp_path / "out")]) == 0
    cap = capsys.readouterr()
    beats = [float(m.group(1)) for m in re.finditer(
        r"^roadbench assess: estimating with t-slow: (\d+) s so far$", cap.err, re.M)]
    took = float(re.search(r"estimated in (\d+\.\d) s", cap.out).group(1))
    # the estimate sleeps 1 s: a line every 0.1 s, at least two however loaded the
    # machine is (no upper bound: a slower machine only adds lines), each one's
    # elapsed time within the estimate's
    assert len(beats) >= 2 and beats == sorted(beats) and beats[-1] <= took + 0.5
    assert took >= 1.0


def test_assess_names_the_scale_of_each_label(exported, tmp_path, capsys):
    """Issue 13 item 11. Old code: "poor" next to "class B" with no scale named."""
    from roadbench.condition.iri import iri_condition

    path, *_ = exported
    out = tmp_path / "out"
    assert main(["assess", str(path), "--speed", "15", "--estimator", "mve-nominal",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "condition (FHWA IRI band)" in text
    assert "FHWA IRI bands (23 CFR 490.313): good < 1.50, fair 1.50-2.68, poor > 2.68 m/km" in text
    assert "ISO 8608 roughness class, from the profile's displacement spectrum" in text
    summary = pd.read_csv(out / "summary.csv").iloc[0]
    # the whole-record label is the FHWA band of the whole IRI (thresholds in in/mi)
    assert summary["iri_condition"] == iri_condition(summary["iri_m_per_km"])
    in_per_mi = summary["iri_m_per_km"] * 1.609344 / 0.0254
    assert summary["iri_condition"] == ("good" if in_per_mi < 95 else
                                        "fair" if in_per_mi <= 170 else "poor")
    assert "FHWA" in summary["iri_condition_scale"] and "ISO 8608" in summary["iso8608_scale"]


def test_assess_shows_a_progress_bar_while_it_estimates(exported, capsys):
    """``assess(..., progress=True)`` (what the CLI uses) draws a bar on stderr from the
    estimator's progress reports, up to 100 %; without it nothing is drawn."""
    path, *_ = exported
    task = task_from_measurements(read_measurements(path), HalfCar.nominal(), 15.0,
                                  n_unknowns=5)
    assess(task, "mve-cuckoo", options={"budget": 400, "objective": "J1"}, progress=True)
    err = capsys.readouterr().err
    assert "estimating (mve-cuckoo)" in err and "100%" in err
    assess(task, "mve-nominal")
    assert capsys.readouterr().err == ""


# --------------------------------------------------------------------------- real roads
from roadbench.assess import (  # noqa: E402
    G_RATIO_BAND,
    _acc_disp_ratio,
    liftoff,
    on_bounds,
    tyre_load_fraction,
)
from roadbench.physics.fleet import FLEET  # noqa: E402
from roadbench.physics.measured import road_for_drive  # noqa: E402
from roadbench.physics.pavement import Pavement  # noqa: E402
from roadbench.physics.simulator import simulate  # noqa: E402

CAR = FLEET["car"].vehicle


def _old_ratio(acc, disp, dt):
    """The unit check as it was: an unwindowed FFT of the raw records (the reference
    showing the new check's test drive is one the old check refused)."""
    f = np.fft.rfftfreq(acc.size, dt)
    band = (f >= 1.0) & (f <= 5.0)
    a = np.abs(np.fft.rfft(acc - acc.mean()))[band]
    d = np.abs(np.fft.rfft(disp - disp.mean()))[band] * (2 * np.pi * f[band]) ** 2
    return float(np.median(a / d))


@pytest.fixture(scope="module")
def surveyed_drive(tmp_path_factory):
    """The car at 25 m/s over the first 140 m of the surveyed road (a sag vertical curve:
    the record does not return to its start), exported with 5 % noise."""
    road = road_for_drive("sorel-surveyed", 140.0, CAR.wheelbase)
    d = simulate(road, vehicle=CAR, pavement=Pavement(L=140.0), speed=25.0,
                 contact="unilateral")
    df = measure(d, list(CHANNELS), noise_pct=5.0, seed=0)
    path = tmp_path_factory.mktemp("real") / "surveyed.csv"
    df.to_csv(path, index=False, float_format="%.10e")
    return path, df, d


def test_a_real_road_export_is_accepted_and_its_g_mm_ms_versions_refused(surveyed_drive,
                                                                       tmp_path):
    path, df, _ = surveyed_drive
    dt = float(df["t"].diff().median())
    old = _old_ratio(df["acc_front"].to_numpy(), df["disp_front"].to_numpy(), dt)
    assert G_RATIO_BAND[0] < old < G_RATIO_BAND[1]  # the old check called it g
    read_measurements(path)  # accepted
    g = df.assign(**{c: df[c] / 9.80665 for c in ("acc_body", "acc_front", "acc_rear")})
    mm = df.assign(**{c: df[c] * 1000 for c in ("disp_body", "disp_front", "disp_rear")})
    ms = df.assign(t=df["t"] * 1000)
    for bad, needle in ((g, "looks like g"), (mm, "mm given"), (ms, "t in ms")):
        p = _write(tmp_path, bad)
        with pytest.raises(ValueError, match=re.escape(needle)):
            read_measurements(p)


def test_unit_gain_is_one_in_si_and_scales_with_the_units(surveyed_drive):
    """Where the check is made, the gain of consistent data is 1 within the noise
    (the coherent-bin rule), and it scales exactly as the units do."""
    _, df, d = surveyed_drive
    dt = float(df["t"].diff().median())
    clean_acc, clean_disp = d.accelerations[:, 2], d.states[:, 6]
    assert _acc_disp_ratio(clean_acc, clean_disp, dt) == pytest.approx(1.0, abs=0.02)
    r = _acc_disp_ratio(df["acc_front"].to_numpy(), df["disp_front"].to_numpy(), dt)
    assert 0.59 < r < 1.41
    r_g = _acc_disp_ratio(df["acc_front"].to_numpy() / 9.80665, df["disp_front"].to_numpy(), dt)
    assert r_g == pytest.approx(r / 9.80665, rel=1e-9)


def test_tyre_load_from_accelerations_is_the_simulators_contact_force():
    """The load each tyre puts on the road, from the four accelerations and the masses
    only, against the simulator's own contact force (a second computation)."""
    road = road_for_drive("sorel-surveyed", 140.0, CAR.wheelbase, start=135.0)
    d = simulate(road, vehicle=CAR, pavement=Pavement(L=140.0), speed=10.0)
    df = measure(d, list(CHANNELS), noise_pct=0.0)
    load = tyre_load_fraction(df, CAR)
    np.testing.assert_allclose(load, d.force / CAR.static_axle_loads(), atol=1e-6)
    assert tyre_load_fraction(df.drop(columns=["acc_pitch"]), CAR) is None


@pytest.fixture(scope="module")
def belgian_drive(tmp_path_factory):
    """The car at 25 m/s over the Belgian block laid at 60-70 m in a flat road, with
    unilateral contact: the wheels leave the road on the blocks."""
    road = road_for_drive("belgian-block", 140.0, CAR.wheelbase)
    d = simulate(road, vehicle=CAR, pavement=Pavement(L=140.0), speed=25.0,
                 contact="unilateral")
    df = measure(d, list(CHANNELS), noise_pct=5.0, seed=0)
    path = tmp_path_factory.mktemp("real") / "belgian.csv"
    df.to_csv(path, index=False, float_format="%.10e")
    return path, df, d


@pytest.mark.ci  # the drive with lift-off takes 10-30 s to simulate
def test_liftoff_detected_where_the_wheels_flew(belgian_drive):
    _, df, d = belgian_drive
    det = liftoff(read_measurements(belgian_drive[0]), CAR)
    air = d.airborne
    assert air.mean() > 0.01  # the drive has lift-off
    assert (air & ~det).sum() <= 0.01 * air.sum()  # >= 99 % of the flight found
    assert (det & ~air).sum() <= 0.15 * det.sum()  # the rest: the last ms before/after
    x_front = d.x_wheel[:, 0]
    assert np.all((x_front[det[:, 0]] > 59.0) & (x_front[det[:, 0]] < 72.0))


@pytest.mark.ci
def test_assess_flags_the_segments_with_liftoff(belgian_drive, capsys, tmp_path):
    path, _, d = belgian_drive
    task = task_from_measurements(read_measurements(path), CAR, 25.0)
    result = assess(task, "mve-nominal")
    seg = result.segments
    # the truth: segments where either wheel was off the road over that stretch
    dx = task.speed * task.dt
    lag = int(round(CAR.wheelbase / dx))
    n = result.profile.shape[0]
    either = d.airborne[:n, 0] | d.airborne[lag:lag + n, 1]
    xs = result.profile["x"].to_numpy()
    true_bad = {int(np.floor((x - xs[0]) / 10.0)) for x in xs[either]}
    flagged = set(np.flatnonzero(seg["confidence"].to_numpy() == "unreliable"))
    assert flagged == true_bad and {6} <= flagged  # the patch is at 60-70 m
    from roadbench.assess import LEAD_IN_M

    # mve-nominal: no bounds; low only in the lead-in
    assert set(seg.loc[seg["start_m"] >= LEAD_IN_M, "confidence"]) <= {"unreliable", "high"}
    assert any("IRI unreliable in" in w for w in result.info["warnings"])
    assert main(["assess", str(path), "--speed", "25", "--estimator", "mve-nominal",
                 "--vehicle", str(_toml(tmp_path)), "--out", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    assert "unreliable" in out and "wheels left the road" in out
    summary = pd.read_csv(tmp_path / "o" / "summary.csv").iloc[0]
    assert summary["unreliable_segments"] == len(flagged) and summary["liftoff_checked"]


def _toml(tmp_path):
    p = tmp_path / "car.toml"
    p.write_text(CAR.to_toml())
    return p


def test_parameters_on_their_bounds_are_flagged():
    bounds = {"ks1": (100.0, 200.0), "cs1": (10.0, 20.0), "m1": (1.0, 2.0)}
    params = {"ks1": 100.0 * (1 + 5e-4), "cs1": 20.0 * (1 - 9e-4), "m1": 1.0 * (1 + 2e-3)}
    assert on_bounds(params, bounds) == {"ks1": "lower", "cs1": "upper"}
