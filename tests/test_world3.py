"""World 3: new ids that never collide, its fleet per world, the noise reference."""

from __future__ import annotations

import numpy as np
import pytest

from roadbench.physics.sensors import NOISE_HIGHPASS_HZ, add_noise, dynamic_rms
from roadbench.scenarios.scenario import Scenario
from roadbench.scenarios.suites import suite_ids
from roadbench.scenarios.world import CURRENT_WORLD, WORLDS, dynamic_noise, envelops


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
    assert dynamic_noise(3) and not dynamic_noise(2)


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


def test_world3_noise_does_not_scale_with_long_waves():
    """The property the world-3 rule is for: adding a long road wave to a channel moves its
    plain RMS (and world 2's noise) by a large factor, its world-3 noise level barely."""
    dt = 2e-3
    t = np.arange(0, 14.0, dt)
    rng = np.random.default_rng(0)
    dynamic = 1e-3 * np.sin(2 * np.pi * 1.4 * t) + 3e-4 * np.sin(2 * np.pi * 11 * t)
    long = 2e-2 * np.sin(2 * np.pi * 0.12 * t + 1.0)  # a 80 m wave at 10 m/s
    for rule in ("plain", "dynamic"):
        std = []
        for signal in (dynamic, dynamic + long):
            ref = dynamic_rms(signal, dt) if rule == "dynamic" else None
            _, s = add_noise(signal[:, None], 5.0, rng, ref)
            std.append(s[0])
        ratio = std[1] / std[0]
        if rule == "plain":
            assert ratio > 10  # world 2: the long wave sets the noise
        else:
            assert ratio == pytest.approx(1.0, abs=0.03)


def test_world3_task_states_its_noise_reference_and_estimators_recover_it():
    from roadbench.estimation.reconstruction import noise_std
    from roadbench.scenarios.cache import DriveCache
    from roadbench.scenarios.task import make_task

    task, truth = make_task("w3-A-v25-n5-u8-escort-mems-s0", DriveCache(enabled=False))
    assert task.meta["noise_reference"] == {"detrend": "linear",
                                            "highpass_hz": NOISE_HIGHPASS_HZ}
    stated = noise_std(task, task.channels)
    true = np.array([truth.noise["noise_std"][c] for c in task.channels])
    # estimated from the noisy record alone (no truth): within 2 % of the drawn std
    np.testing.assert_allclose(stated, true, rtol=0.02)
