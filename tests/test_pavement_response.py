"""The one-road smoother with the pavement's moving-load response, against the simulator.

The reference is an independent computation of the same physics: the simulator's coupled
drive (vehicle and beam iterated to a fixed point on the fine time grid, the drive's real
tyre forces) over a known road. On its noise-free channels the smoother's deflection under
the wheels must be the drive's, and its road must be far closer to the drive's than the
static compliance's.
"""

from __future__ import annotations

import numpy as np
import pytest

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


@pytest.fixture(scope="module")
def coupled_drive():
    """A coupled drive over a 30 m viscoelastic pavement with its cubic foundation on an
    enveloped road (world 3's), the coupling converged to 1e-8 (the reference), and its
    record from 10 to 25 m."""
    veh = fleet_vehicle("suv")  # 2.984 m: a fractional delay at 5 mm per sample
    pavement = Pavement(L=30.0)
    speed, dt = 10.0, 5e-4
    raw = RoadProfile.iso8608("A", 38.5, 0.005, 11, x_start=-8.25)
    profile = envelope(raw)  # the road world 3's tyre follows: smooth between 10 mm nodes
    drive = simulate(profile, vehicle=veh, pavement=pavement, speed=speed, dt=dt,
                     n_modes=default_modes(pavement), tol=1e-8)
    assert drive.converged
    i0, i1 = 2000, 5000
    y = clean_channels(drive, CHANNELS)[i0:i1]
    prior = road_prior(raw.meta["gd0"], raw.meta["n_min"])
    kw = dict(vehicle=veh, y=y, channels=CHANNELS, dt=dt, speed=speed,
              road_var=prior.variance, road_rho=float(np.exp(-prior.alpha * speed * dt)),
              noise_std=1e-6 * np.sqrt(np.mean(y**2, axis=0)),
              bias_std=np.zeros(len(CHANNELS)), x0_mean=drive.states[i0],
              x0_cov=np.diag(PRIOR_STD**2))
    return drive, pavement, (i0, i1), kw


def _road_error(profile, true):
    err = (profile - true) - (profile - true).mean(axis=0)
    return float(np.sqrt(np.mean(err**2)) / np.std(true))


def test_the_deflection_and_the_road_are_the_coupled_drives(coupled_drive):
    drive, pavement, (i0, i1), kw = coupled_drive
    res = pavement_smoother(pavement=pavement, n_modes=default_modes(pavement),
                            first_sample=i0, **kw)
    assert res.info["change"] < 1e-3 and res.info["passes"] <= 8, res.info
    true_w = drive.deflection[i0:i1]
    w = res.info["deflection"]
    # the record's first 0.1 s: after forces assumed before it (no data there)
    settled = slice(200, None)
    dyn = true_w[settled] - true_w[settled].mean(axis=0)
    gap = (w - true_w)[settled]
    rel = np.sqrt(np.mean((gap - gap.mean(axis=0)) ** 2, axis=0)) / np.std(dyn, axis=0)
    print("deflection: dynamic part's relative error", rel, "mean gap", gap.mean(axis=0))
    assert rel.max() < 0.05, rel
    true = drive.roughness[i0:i1]
    with_beam = _road_error(res.profile, true)
    # the same rigid-tyre model given the drive's own deflection: what the beam can reach
    rigid = oneroad_model(kw["vehicle"], CHANNELS, kw["dt"], kw["speed"],
                                             i1 - i0)
    frac = rigid.delay - np.floor(rigid.delay + 1e-9)
    w_cross = np.interp(i0 + np.arange(i1 - i0) + frac, np.arange(drive.deflection.shape[0]),
                        drive.deflection[:, 1])
    known = rigid.input_response(-true_w[:, 0], -true_w[:, 1], -w_cross)
    args = [kw[k] for k in ("road_var", "road_rho", "noise_std", "bias_std", "x0_mean",
                            "x0_cov")]
    given = _road_error(posterior_mean(rigid, kw["y"], *args, known=known).profile, true)
    static = oneroad_smoother(compliance=pavement.static_compliance(), **kw)
    with_compliance = _road_error(static.profile, true)
    print("road error: with the beam", with_beam, "given the drive's deflection", given,
          "with the static compliance", with_compliance)
    # measured: 3.68e-6 against 3.60e-6 given the drive's deflection, 2.6e-4
    assert with_beam < 1.1 * given, (with_beam, given)
    assert with_beam < with_compliance / 10, (with_beam, with_compliance)


def test_a_record_off_the_pavement_is_refused(coupled_drive):
    _, pavement, _, kw = coupled_drive
    with pytest.raises(ValueError, match="must lie on the drive"):
        pavement_smoother(pavement=pavement, n_modes=10, first_sample=4000, **kw)
