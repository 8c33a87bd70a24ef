"""The one-road smoother with the pavement's moving-load response, against the simulator.

The reference is an independent computation of the same physics: the simulator's coupled
drive (vehicle and beam iterated to a fixed point on the fine time grid, the drive's real
tyre forces) over a known road. On its noise-free channels the smoother's deflection under
the wheels must be the drive's and its road as close to the drive's as the same model
given the drive's own deflection: with both wheels on the road (there far closer than with
the static compliance) and with a wheel leaving it.
"""

from __future__ import annotations

import numpy as np
import pytest

from roadbench.estimation.liftoff import liftoff_model, liftoff_smoother
from roadbench.estimation.oneroad import oneroad_model, oneroad_smoother, posterior_mean
from roadbench.estimation.pavement_response import pavement_smoother
from roadbench.estimation.smoother import road_prior
from roadbench.physics.envelope import envelope
from roadbench.physics.fleet import fleet_vehicle
from roadbench.physics.pavement import Pavement
from roadbench.physics.road import RoadProfile
from roadbench.physics.sensors import clean_channels
from roadbench.physics.simulator import default_modes, simulate
from roadbench.scenarios.task import PRIOR_STD

CHANNELS = ["acc_body", "acc_pitch", "acc_front", "acc_rear", "disp_front", "disp_rear"]
I0, I1 = 2000, 5000  # the record: the front wheel from 10 to 25 m


def _coupled_drive(road_class: str, contact: str):
    """A coupled drive at 10 m/s over a 30 m viscoelastic pavement with its cubic
    foundation on an enveloped road (world 3's), the coupling converged to 1e-8 (the
    reference), and the smoother's keyword arguments for its record."""
    veh = fleet_vehicle("suv")  # 2.984 m: a fractional delay at 5 mm per sample
    pavement = Pavement(L=30.0)
    speed, dt = 10.0, 5e-4
    raw = RoadProfile.iso8608(road_class, 38.5, 0.005, 11, x_start=-8.25)
    drive = simulate(envelope(raw), vehicle=veh, pavement=pavement, speed=speed, dt=dt,
                     n_modes=default_modes(pavement), tol=1e-8, contact=contact)
    assert drive.converged
    y = clean_channels(drive, CHANNELS)[I0:I1]
    prior = road_prior(raw.meta["gd0"], raw.meta["n_min"])
    kw = dict(vehicle=veh, y=y, channels=CHANNELS, dt=dt, speed=speed,
              road_var=prior.variance, road_rho=float(np.exp(-prior.alpha * speed * dt)),
              noise_std=1e-6 * np.sqrt(np.mean(y**2, axis=0)),
              bias_std=np.zeros(len(CHANNELS)), x0_mean=drive.states[I0],
              x0_cov=np.diag(PRIOR_STD**2))
    return drive, pavement, kw


@pytest.fixture(scope="module")
def on_the_road():
    """Class A: both wheels on the road throughout."""
    return _coupled_drive("A", "bilateral")


@pytest.fixture(scope="module")
def lifting_off():
    """Class E, unilateral contact: the front wheel in the air on 16 % of the record."""
    drive, pavement, kw = _coupled_drive("E", "unilateral")
    air = drive.airborne[I0:I1]
    assert 0.1 < air[:, 0].mean() < 0.2, air.mean(axis=0)
    return drive, pavement, kw | {"airborne": air}


def _road_error(profile, true):
    err = (profile - true) - (profile - true).mean(axis=0)
    return float(np.sqrt(np.mean(err**2)) / np.std(true))


def _errors(drive, pavement, kw):
    """The smoother's result and the road errors: with the beam, with the rigid-tyre model
    given the drive's own deflection (what the beam can reach), with the static
    compliance."""
    res = pavement_smoother(pavement=pavement, n_modes=default_modes(pavement),
                            first_sample=I0, **kw)
    true = drive.roughness[I0:I1]
    n = I1 - I0
    air = kw.get("airborne")
    rigid = (oneroad_model(kw["vehicle"], CHANNELS, kw["dt"], kw["speed"], n) if air is None
             else liftoff_model(kw["vehicle"], CHANNELS, kw["dt"], kw["speed"], n, air))
    frac = rigid.delay - np.floor(rigid.delay + 1e-9)
    w = drive.deflection
    w_cross = np.interp(I0 + np.arange(n) + frac, np.arange(w.shape[0]), w[:, 1])
    known = rigid.input_response(-w[I0:I1, 0], -w[I0:I1, 1], -w_cross)
    c = pavement.static_compliance()
    if air is None:
        args = [kw[k] for k in ("road_var", "road_rho", "noise_std", "bias_std", "x0_mean",
                                "x0_cov")]
        given = posterior_mean(rigid, kw["y"], *args, known=known).profile
        static = oneroad_smoother(compliance=c, **kw).profile
    else:
        given = liftoff_smoother(known=known, **kw).profile
        static = liftoff_smoother(compliance=c, **kw).profile
    errors = [_road_error(p, true) for p in (res.profile, given, static)]
    print("road error: with the beam, given the drive's deflection, static compliance",
          errors, res.info["passes"])
    return res, errors


def _deflection_error(res, drive) -> np.ndarray:
    """RMS error of the smoother's deflection's dynamic part under each wheel over the
    drive's dynamic deflection (std)."""
    true_w = drive.deflection[I0:I1]
    gap = res.info["deflection"] - true_w
    rel = np.sqrt(np.mean((gap - gap.mean(axis=0)) ** 2, axis=0)) / np.std(true_w, axis=0)
    print("deflection: dynamic part's relative error", rel, "mean gap", gap.mean(axis=0))
    return rel


def test_the_deflection_and_the_road_are_the_coupled_drives(on_the_road):
    drive, pavement, kw = on_the_road
    res, (with_beam, given, static) = _errors(drive, pavement, kw)
    assert res.info["change"] < 1e-3 and res.info["passes"] <= 8, res.info
    assert _deflection_error(res, drive).max() < 0.01  # measured 7e-4, 2.7e-3
    # measured: 3.68e-6 with the beam, 3.60e-6 given the drive's deflection, 2.6e-4
    assert with_beam < 1.1 * given, (with_beam, given)
    assert with_beam < static / 10, (with_beam, static)


@pytest.mark.ci  # 8-19 s: the contact-state smoother at every pass
def test_a_wheel_in_the_air_has_no_force_on_the_pavement(lifting_off):
    drive, pavement, kw = lifting_off
    res, (with_beam, given, static) = _errors(drive, pavement, kw)
    assert res.info["change"] < 1e-3, res.info
    # measured 7e-4, 2.7e-3; 0.036, 0.10 with the contact state left out (an airborne
    # wheel's force taken as if it were on the road)
    assert _deflection_error(res, drive).max() < 0.01
    # measured: 0.01029 with the beam, 0.01029 given the drive's deflection (the contact
    # state placed at the sample before each event is what remains; the static compliance
    # happens to give 0.0081 there)
    assert with_beam < 1.05 * given, (with_beam, given)


def test_no_wheel_in_the_air_is_the_plain_model(on_the_road):
    drive, pavement, kw = on_the_road
    args = dict(pavement=pavement, n_modes=default_modes(pavement), first_sample=I0, **kw)
    plain = pavement_smoother(**args)
    switched = pavement_smoother(airborne=np.zeros((I1 - I0, 2), bool), **args)
    scale = np.abs(plain.profile).max()
    np.testing.assert_allclose(switched.profile, plain.profile, rtol=0, atol=1e-9 * scale)


def test_a_record_off_the_pavement_is_refused(on_the_road):
    _, pavement, kw = on_the_road
    with pytest.raises(ValueError, match="must lie on the drive"):
        pavement_smoother(pavement=pavement, n_modes=10, first_sample=4000, **kw)
    with pytest.raises(ValueError, match="airborne must be"):
        pavement_smoother(pavement=pavement, n_modes=10, first_sample=I0,
                          airborne=np.zeros((I1 - I0 + 1, 2), bool), **kw)
