"""The one-road model and its posterior-mean smoother (the oracle of version 2).

Against independent references: the dense Gaussian conditional mean of a small problem
whose road-to-measurement map is built by ``scipy.signal.lsim`` (not the model's own
recursion), and a simulated drive over a known road (the simulator's rear wheel reads the
profile one wheelbase behind the front).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from roadbench.estimation.oneroad import oneroad_model, oneroad_smoother
from roadbench.physics.fleet import fleet_vehicle
from roadbench.physics.pavement import Pavement
from roadbench.physics.road import RoadProfile
from roadbench.physics.simulator import simulate
from roadbench.physics.vehicle import HalfCar

CHANNELS = ("acc_body", "acc_front", "acc_rear", "disp_front", "disp_pitch")


def _lsim_map(vehicle: HalfCar, channels, dt, speed, n, compliance, frac_steps):
    """Dense map (n m, n_nodes + 8) from [nodes, v0] to the noise-free samples, by
    ``scipy.signal.lsim`` on a uniform grid of ``frac_steps`` points per sample (the
    kinks of both wheels' piecewise-linear inputs lie on it), one column at a time."""
    c = compliance
    veh = vehicle.replace(kt1=vehicle.kt1 / (1 + vehicle.kt1 * c),
                          kt2=vehicle.kt2 / (1 + vehicle.kt2 * c))
    a, g = veh.state_space()
    cm, h = veh.measurement(list(channels))
    sys = scipy.signal.StateSpace(a, g, cm, h)
    d = veh.wheelbase / (speed * dt)
    di = int(np.floor(d + 1e-9))
    offset = di + 1
    n_nodes = offset + n
    t = np.arange((n - 1) * frac_steps + 1) * dt / frac_steps
    pos = t / dt  # front position in node units (node k at sample k)
    node_x = np.arange(n_nodes) - offset
    cols = []
    for j in range(n_nodes + 8):
        if j < n_nodes:
            hat = np.zeros(n_nodes)
            hat[j] = 1.0
            u = np.column_stack([np.interp(pos, node_x, hat), np.interp(pos - d, node_x, hat)])
            x0 = np.zeros(8)
        else:
            u = np.zeros((t.size, 2))
            x0 = np.eye(8)[j - n_nodes]
        _, yout, _ = scipy.signal.lsim(sys, u, t, X0=x0, interp=True)
        cols.append(np.asarray(yout).reshape(t.size, -1)[::frac_steps].ravel())
    return np.column_stack(cols), offset, d


@pytest.mark.parametrize("wheelbase", [3.0, 2.95])  # 30 and 29.5 samples
def test_smoother_equals_dense_conditional_mean(wheelbase):
    rng = np.random.default_rng(4)
    veh = HalfCar.nominal()
    veh = veh.replace(a1=veh.a1 * wheelbase / veh.wheelbase, a2=veh.a2 * wheelbase / veh.wheelbase)
    dt, speed, n = 0.01, 10.0, 70
    comp = 4e-9
    G, offset, d = _lsim_map(veh, CHANNELS, dt, speed, n, comp, 2)
    m = len(CHANNELS)
    n_nodes = G.shape[1] - 8
    rho, var = 0.97, 2e-5
    lags = np.abs(np.arange(n_nodes)[:, None] - np.arange(n_nodes)[None, :])
    cov_z = var * rho**lags
    p0 = np.diag(np.array([0.01, 0.005, 0.02, 0.02, 1e-3, 5e-4, 1e-3, 1e-3]) ** 2)
    x0_mean = rng.standard_normal(8) * 1e-3
    bias_std = np.array([0.02, 0.0, 0.03, 0.0, 0.0])
    noise = np.array([0.05, 0.3, 0.4, 2e-4, 1e-4])
    # offsets as columns of the map
    biased = np.flatnonzero(bias_std > 0)
    E = np.zeros((n * m, biased.size))
    for i, c in enumerate(biased):
        E[c::m, i] = 1.0
    Gfull = np.hstack([G, E])
    mu = np.concatenate([np.zeros(n_nodes), x0_mean, np.zeros(biased.size)])
    cov = scipy.linalg.block_diag(cov_z, p0, np.diag(bias_std[biased] ** 2))
    theta = mu + np.linalg.cholesky(cov) @ rng.standard_normal(mu.size)
    y = (Gfull @ theta).reshape(n, m) + rng.standard_normal((n, m)) * noise
    # the dense Gaussian conditional mean, covariance form
    Ry = np.diag(np.tile(noise**2, n))
    S = Gfull @ cov @ Gfull.T + Ry
    post = mu + cov @ Gfull.T @ np.linalg.solve(S, y.ravel() - Gfull @ mu)
    z = post[:n_nodes]
    k = np.arange(n)
    front = z[k + offset]
    rear = np.interp(k - d, np.arange(n_nodes) - offset, z)
    res = oneroad_smoother(veh, y, CHANNELS, dt, speed, road_var=var, road_rho=rho,
                           noise_std=noise, bias_std=bias_std, x0_mean=x0_mean, x0_cov=p0,
                           compliance=comp, tol=1e-14)
    scale = np.abs(front).max()
    np.testing.assert_allclose(res.profile[:, 0], front, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(res.profile[:, 1], rear, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(res.nodes, z, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(res.offsets[biased], post[n_nodes + 8:], rtol=1e-7)
    # the forward map itself against lsim
    model = oneroad_model(veh, CHANNELS, dt, speed, n, comp)
    np.testing.assert_allclose(model.apply(theta[:n_nodes], theta[n_nodes:n_nodes + 8]).ravel(),
                               G @ theta[:n_nodes + 8], rtol=0,
                               atol=1e-10 * np.abs(G @ theta[:n_nodes + 8]).max())


def test_rear_wheel_reads_the_front_road_one_wheelbase_later():
    # a rigid road, bilateral contact: the simulator's own drive over a known profile
    veh = fleet_vehicle("suv")  # 2.984 m: 596.8 samples of 5 mm, a fractional delay
    speed, dt = 10.0, 5e-4
    profile = RoadProfile.iso8608("B", 38.0, 0.005, 3, x_start=-8.0)
    drive = simulate(profile, vehicle=veh, pavement=Pavement(L=30.0), speed=speed, dt=dt,
                     coupled=False)
    i0, n = 2000, 3000  # 1 s in (the states are the drive's own: no transient to wait for)
    # node j of the model is the profile at the front wheel's position of sample i0 + j
    model = oneroad_model(veh, ("acc_body", "acc_pitch", "acc_front", "acc_rear"), dt, speed,
                          n)
    x_front = drive.x_wheel[i0:i0 + n, 0]
    node_x = x_front[0] + (np.arange(model.n_nodes) - model.offset) * speed * dt
    z = profile.elevation(node_x)
    u = model.B @ z
    np.testing.assert_allclose(u[:n], drive.roughness[i0:i0 + n, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(u[n:2 * n], drive.roughness[i0:i0 + n, 1], rtol=0, atol=1e-12)
    # and the vehicle's response to that one road is the simulator's
    y = model.apply(z, drive.states[i0])
    acc = drive.accelerations[i0:i0 + n]
    rel = np.sqrt(np.mean((y - acc) ** 2, axis=0)) / np.sqrt(np.mean(acc**2, axis=0))
    print("rel", rel)
    assert rel.max() < 2e-3, rel
    # a delay one sample off is visibly wrong: the check above is sharp
    bad = oneroad_model(veh.replace(a2=veh.a2 + speed * dt), ("acc_rear",), dt, speed, n)
    zb = profile.elevation(x_front[0] + (np.arange(bad.n_nodes) - bad.offset) * speed * dt)
    yb = bad.apply(zb, drive.states[i0])[:, 0]
    relb = np.sqrt(np.mean((yb - acc[:, 3]) ** 2)) / np.sqrt(np.mean(acc[:, 3] ** 2))
    print("relb", relb)
    assert relb > 20 * rel[3]


@pytest.mark.ci
def test_smoother_recovers_a_known_road_from_a_noise_free_simulated_drive():
    # the simulator's drive over a rigid road (the truck: 5.5 m = 440 samples of 12.5 mm,
    # an integer delay), every channel noise-free: the posterior mean is the road itself
    from roadbench.estimation.smoother import road_prior
    from roadbench.physics.sensors import measure
    from roadbench.scenarios.scenario import Scenario
    from roadbench.scenarios.task import PRIOR_STD

    s = Scenario.coerce("w2-A-v25-n0-u8-truck-ideal-s0")
    veh = s.true_vehicle()
    profile = RoadProfile.iso8608(s.road_class, 148.0, 0.005, 5, x_start=-8.0)
    drive = simulate(profile, vehicle=veh, pavement=Pavement(L=140.0), speed=s.speed,
                     dt=s.dt, coupled=False)
    idx = np.flatnonzero(drive.window(*s.window))
    i0, i1 = int(idx[0]), int(idx[-1]) + 1
    y = measure(drive, s.channels, 0.0, 0)[list(s.channels)].to_numpy()[i0:i1]
    rms = np.sqrt(np.mean(y**2, axis=0))
    prior = road_prior(16e-6, 0.011)
    res = oneroad_smoother(veh, y, list(s.channels), s.dt, s.speed, road_var=prior.variance,
                           road_rho=float(np.exp(-prior.alpha * s.speed * s.dt)),
                           noise_std=1e-6 * rms, bias_std=np.zeros(len(s.channels)),
                           x0_mean=drive.states[i0], x0_cov=np.diag(PRIOR_STD**2))
    true = drive.roughness[i0:i1]
    err = (res.profile - true) - (res.profile - true).mean(axis=0)
    # measured 2.9e-11 of the road's RMS
    assert np.sqrt(np.mean(err**2)) < 1e-8 * np.std(true), np.sqrt(np.mean(err**2))
