"""The enveloping tyre of world 3 against its analytical reference (ASTM E1926's 250 mm
moving average): frequency response sinc(n B), a step's ramp, the rear = front delayed."""

from __future__ import annotations

import numpy as np
import pytest

from roadbench.physics.envelope import ENVELOPE_BASE, envelope, envelope_response
from roadbench.physics.road import RoadProfile


@pytest.mark.parametrize("wavelength", [0.1, 0.18, 0.25, 0.4, 1.0, 3.0, 10.0])
def test_frequency_response_is_the_analytical_sinc(wavelength):
    dx = 0.005
    x = np.arange(0.0, 60.0 + dx / 2, dx)
    p = RoadProfile(x, np.sin(2 * np.pi * x / wavelength))
    e = envelope(p).z
    inner = (x > 5.0) & (x < 55.0)  # away from the held ends
    # amplitude and sign of the response: project on the input sinusoid
    s, c = np.sin(2 * np.pi * x[inner] / wavelength), np.cos(2 * np.pi * x[inner] / wavelength)
    (gain, quad), *_ = np.linalg.lstsq(np.column_stack([s, c]), e[inner], rcond=None)
    expected = float(envelope_response(1.0 / wavelength))
    # the sinusoid is sampled and linearly interpolated every 5 mm: the moving average of
    # the interpolant differs from the continuous sinc by the interpolation's own gain,
    # sinc²(n dx) - 1 ~ (pi n dx)²/3 of the input: 8e-3 at the shortest, 0.1 m wave
    tol = (np.pi * dx / wavelength) ** 2 / 3 + 1e-9
    assert gain == pytest.approx(expected, abs=tol)
    assert abs(quad) < 1e-9  # centred: no delay, no phase
    if wavelength == ENVELOPE_BASE:
        assert abs(gain) < tol  # the first zero of the sinc: a 250 mm wave vanishes


def test_a_step_becomes_a_ramp_of_the_base_length():
    dx = 0.001
    x = np.arange(-2.0, 2.0 + dx / 2, dx)
    h = 0.02  # a 20 mm step edge at x = 0
    p = RoadProfile(x, np.where(x >= 0.0, h, 0.0))
    e = envelope(p).z
    b = ENVELOPE_BASE
    # the enveloped shape of an ideal step: a straight ramp over [-B/2, B/2]; the sampled
    # step rises over one dx, which moves the ramp by dx/2 at most
    ramp = h * np.clip((x + b / 2) / b, 0.0, 1.0)
    assert np.max(np.abs(e - ramp)) <= h * dx / b + 1e-15
    assert np.all(e[x <= -b / 2 - dx] == 0.0)
    assert np.allclose(e[x >= b / 2 + dx], h, rtol=1e-14, atol=0.0)
    assert np.all(np.diff(e) >= -1e-15)  # monotone


def test_envelope_keeps_a_linear_road_and_the_mean():
    dx = 0.005
    x = np.arange(0.0, 10.0 + dx / 2, dx)
    p = RoadProfile(x, 0.01 * x - 0.003)
    inner = (x > 0.2) & (x < 9.8)
    assert np.allclose(envelope(p).z[inner], p.z[inner], atol=1e-15)


def test_bad_base_is_refused():
    p = RoadProfile.flat(10.0, 0.005)
    with pytest.raises(ValueError, match="even number of samples"):
        envelope(p, base=0.2525)


def test_world3_rear_wheel_follows_the_front_one_wheelbase_later():
    """The wheelbase-constrained estimators rely on it: both wheels ride one enveloped
    profile, so the rear's road is the front's exactly one wheelbase later."""
    from roadbench.physics.pavement import Pavement
    from roadbench.physics.simulator import simulate
    from roadbench.scenarios.scenario import Scenario
    from roadbench.scenarios.task import road_profile

    s = Scenario.parse("w3-C-v25-n0-u8-vbitruck-ideal-s0")
    vehicle = s.true_vehicle()
    profile = road_profile(s, vehicle)
    assert "enveloped" in profile.label
    # the profile is the envelope of world 3's raw road, which has content under 250 mm
    raw = road_profile(s, vehicle, enveloped=False)
    inner = (profile.x > -7.0) & (profile.x < 139.0)
    assert np.array_equal(profile.z, envelope(raw).z)
    assert np.std(raw.z[inner] - profile.z[inner]) > 1e-5
    # a drive on a rigid 20 m road: the wheelbase (5 m) is 400 steps of 12.5 mm
    drive = simulate(profile, vehicle=vehicle, pavement=Pavement(L=20.0), speed=25.0,
                     dt=5e-4, coupled=False, contact="unilateral")
    lag = 400
    assert vehicle.wheelbase == pytest.approx(lag * 25.0 * 5e-4, abs=1e-12)
    np.testing.assert_allclose(drive.roughness[lag:, 1], drive.roughness[:-lag, 0],
                               rtol=0, atol=1e-15)
