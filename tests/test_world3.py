"""World 3: new ids that never collide, its fleet per world, the noise reference."""

from __future__ import annotations

import numpy as np
import pytest

from roadbench.physics.sensors import NOISE_HIGHPASS_HZ, dynamic_rms
from roadbench.scenarios.scenario import Scenario
from roadbench.scenarios.suites import suite_ids
from roadbench.scenarios.world import CURRENT_WORLD, WORLDS, envelops, reference_noise


def test_world3_ids_parse_round_trip_and_never_collide():
    s = Scenario.parse("w3-A-v10-n5-u8-escort-phone-s0")
    assert (s.world, s.vehicle, s.sensor) == (3, "escort", "phone")
    assert Scenario.parse(s.id) == s
    w2 = Scenario.parse("w2-A-v10-n5-u8-paper-ideal-s0")
    w3 = Scenario.parse("w3-A-v10-n5-u8-paper-ideal-s0")
    assert w2.id != w3.id
    # every stream of a w3 id differs from the w2 id with the same fields
    for name, g2 in w2.streams().items():
        assert g2.random() != w3.streams()[name].random(), name
    assert CURRENT_WORLD == 3 and 3 in WORLDS
    assert envelops(3) and not envelops(2) and not envelops(1)
    assert reference_noise(3) and not reference_noise(2)


def test_each_world_names_only_its_own_fleet():
    with pytest.raises(ValueError, match="unknown vehicle 'car' in world 3"):
        Scenario.parse("w3-A-v10-n5-u8-car-mems-s0")
    with pytest.raises(ValueError, match="unknown vehicle 'escort' in world 2"):
        Scenario.parse("w2-A-v10-n5-u8-escort-mems-s0")
    # the paper's vehicle is in both, the same numbers
    assert (Scenario.parse("w3-A-v10-n5-u8-paper-ideal-s0").nominal_vehicle()
            == Scenario.parse("w2-A-v10-n5-u8-paper-ideal-s0").nominal_vehicle())


def test_world3_suites_cover_the_fleet_and_every_grade():
    ids = [Scenario.parse(i) for i in suite_ids("standard-w3")]
    assert len(ids) == 320 == len({s.id for s in ids})
    assert {s.vehicle for s in ids} == {"paper", "escort", "bmw320i", "vanagon", "vbitruck"}
    assert {s.sensor for s in ids} == {"ideal", "lab", "mems", "phone"}
    assert all(s.world == 3 for s in ids)
    quick = [Scenario.parse(i) for i in suite_ids("quick-w3")]
    assert {s.vehicle for s in quick} == {s.vehicle for s in ids}
    assert {s.sensor for s in quick} == {s.sensor for s in ids}
    # world 2's suites are unchanged: the committed board's and CI's baseline
    assert len(suite_ids("standard")) == 384
    assert all(i.startswith("w2-") for i in suite_ids("standard") + suite_ids("quick"))


def test_dynamic_rms_passes_the_vehicle_band_and_removes_long_waves():
    dt = 1e-3
    t = np.arange(0, 14.0, dt)
    # a 1.2 Hz body-mode tone (the fleet's lowest) passes: RMS a/sqrt(2) within 4 %
    # (2nd-order Butterworth forward and back: |H|^2 = 1/(1+(fc/f)^4) = 0.970 at 1.2 Hz)
    a = 0.01
    tone = a * np.sin(2 * np.pi * 1.2 * t)
    gain = 1 / (1 + (NOISE_HIGHPASS_HZ / 1.2) ** 4)
    assert dynamic_rms(tone, dt)[0] == pytest.approx(a / np.sqrt(2) * gain, rel=0.01)
    # a linear grade and an offset vanish; a 0.1 Hz wave (100 m at 10 m/s) nearly
    wave = 0.05 * np.sin(2 * np.pi * 0.1 * t + 0.3)
    assert dynamic_rms(3e-3 * t + 0.2, dt)[0] < 1e-12
    assert dynamic_rms(wave, dt)[0] < 0.05 * np.sqrt(np.mean(wave**2))


def test_reference_rms_is_what_simulated_class_a_drives_show():
    """The reference's closed form against the simulator (a second method): the mean
    square of 8 rigid-road class-A drives of the Escort, 170 m each, per channel."""
    from roadbench.physics.envelope import envelope
    from roadbench.physics.fleet_w3 import fleet_w3_vehicle
    from roadbench.physics.pavement import Pavement
    from roadbench.physics.road import RoadProfile
    from roadbench.physics.sensors import clean_channels, reference_rms
    from roadbench.physics.simulator import simulate
    from roadbench.scenarios.scenario import DEFAULT_CHANNELS

    vehicle, speed, channels = fleet_w3_vehicle("escort"), 10.0, list(DEFAULT_CHANNELS)
    ms = []
    for seed in range(8):
        road = envelope(RoadProfile.iso8608("A", 200.0, 0.005, seed, x_start=-10.125))
        d = simulate(road, vehicle=vehicle, pavement=Pavement(L=180.0), speed=speed,
                     dt=5e-4, coupled=False)
        ms.append(dynamic_rms(clean_channels(d, channels)[d.x_wheel[:, 1] >= 10.0], 5e-4) ** 2)
    ratio = np.sqrt(np.mean(ms, axis=0)) / reference_rms(vehicle, channels, speed, 2000.0)
    # measured 1.004-1.022; one record's spread is 1-2.3 %, the mean of 8 under 1 %: a
    # 4 % band is 4 of its standard errors. (Lightly damped vehicles, the paper's body at
    # 2 % of critical or VBI-2D's truck at 0.2 %, ring for longer than a 14 s record, so
    # their records scatter far more: not this test's reference.)
    np.testing.assert_allclose(ratio, 1.0, atol=0.04)


@pytest.mark.ci  # four coupled drives
def test_world3_noise_does_not_depend_on_the_road_driven():
    """The property the world-3 rule is for: a rougher road (or one with long waves)
    moves world 2's noise with the channels' RMS, world 3's not at all."""
    from roadbench.scenarios.cache import DriveCache
    from roadbench.scenarios.task import make_task

    cache = DriveCache(enabled=False)
    std = {}
    for world in (2, 3):
        for cls in ("A", "C"):
            _, truth = make_task(f"w{world}-{cls}-v25-n5-u8-paper-ideal-s0", cache)
            std[world, cls] = np.array(list(truth.noise["noise_std"].values()))
    # class C is 4x class A's amplitude: world 2's noise follows it (about 4x, by draw)
    assert np.all(std[2, "C"] / std[2, "A"] > 2.5)
    # world 3's: the same level on both roads, exactly
    np.testing.assert_array_equal(std[3, "C"], std[3, "A"])


def test_world3_task_states_its_noise_and_estimators_use_it():
    from roadbench.estimation.reconstruction import noise_std
    from roadbench.physics.sensors import reference_rms
    from roadbench.scenarios.cache import DriveCache
    from roadbench.scenarios.task import make_task

    sid = "w3-A-v25-n5-u8-escort-mems-s0"
    task, truth = make_task(sid, DriveCache(enabled=False))
    ref = task.meta["noise_reference"]
    assert ref["highpass_hz"] == NOISE_HIGHPASS_HZ and ref["gd0"] == 16e-6
    # of the nominal vehicle, which the estimator is told: nothing of the truth
    nominal = reference_rms(task.nominal, task.channels, 25.0, 500.0)
    np.testing.assert_array_equal([ref["rms"][c] for c in task.channels], nominal)
    stated = noise_std(task, task.channels)
    true = np.array([truth.noise["noise_std"][c] for c in task.channels])
    np.testing.assert_allclose(stated, true, rtol=1e-12)


# ---------------------------------------------------------------- measured roads


def _measured():
    return pytest.importorskip("roadbench.physics.measured")


@pytest.mark.ci  # reads every shipped profile (tens of seconds on a busy machine)
def test_world3_ids_name_a_measured_road_only_in_world3():
    measured = _measured()
    roads = [n for n in measured.measured_names() if measured.MEASURED[n].kind == "road"]
    patches = [n for n in measured.measured_names() if measured.MEASURED[n].kind == "patch"]
    for name in roads + patches:
        s = Scenario.parse(f"w3-{name}-v10-n5-u8-escort-mems-s0")
        assert s.measured and s.road_class == name and Scenario.parse(s.id) == s
        with pytest.raises(ValueError, match="unknown road class"):
            Scenario.parse(f"w2-{name}-v10-n5-u8-paper-mems-s0")
    assert not Scenario.parse("w3-A-v10-n5-u8-escort-mems-s0").measured
    ids = suite_ids("real")
    assert len(ids) == len(measured.measured_names()) * 40 == len(set(ids))


@pytest.mark.ci
def test_measured_road_segments_and_patches_are_the_shipped_profiles():
    from roadbench.scenarios.task import road_profile

    measured = _measured()
    for name in measured.measured_names():
        src = measured.measured_profile(name)
        s0 = Scenario.parse(f"w3-{name}-v10-n5-u8-escort-mems-s0")
        raw = road_profile(s0, enveloped=False)
        assert raw.dx == pytest.approx(0.005) and raw.x[0] < -8.0 and raw.x[-1] > 140.0
        assert raw.meta["sha256"] == measured.provenance(name)["sha256"]
        if measured.MEASURED[name].kind == "patch":
            # laid centred at 80 m: the scan's own elevations there (end-to-end line
            # removed, as lay_in_flat does), flat elsewhere
            at = raw.meta["laid_at_m"]
            assert at + src.length / 2 == pytest.approx(80.0)
            inside = (raw.x >= at) & (raw.x <= at + src.length)
            assert np.all(raw.z[~inside] == 0.0) and np.std(raw.z[inside]) > 1e-4
        else:
            # seed k: the k-th 148.25 m segment, less its own line
            s1 = Scenario.parse(f"w3-{name}-v10-n5-u8-escort-mems-s1")
            raw1 = road_profile(s1, enveloped=False)
            assert raw1.meta["offset_m"] == pytest.approx(raw.x[-1] - raw.x[0])
            xs = src.x - src.x[0]
            seg = np.interp(raw.x - raw.x[0], xs, src.z)
            resid = seg - raw.z
            # the difference is a straight line (the segment's grade and datum)
            line = np.polyval(np.polyfit(raw.x, resid, 1), raw.x)
            assert np.max(np.abs(resid - line)) < 1e-12
            assert abs(np.polyfit(raw.x, raw.z, 1)[0]) < 1e-12
