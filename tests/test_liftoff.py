"""The one-road model with a known contact state (roadbench.estimation.liftoff).

Against independent references: the switched forward map against ``scipy.signal.lsim``
run configuration by configuration (its own discretisation, chained through the states),
the posterior mean against the dense Gaussian conditional mean of that map, the adjoint
against the forward map (dot products), and a simulated unilateral drive whose wheels lift
off (the simulator locates each event inside its step; the model places it at a sample).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from roadbench.estimation.liftoff import configurations, liftoff_model, liftoff_smoother
from roadbench.estimation.oneroad import oneroad_model, oneroad_smoother
from roadbench.physics.vehicle import CHANNELS as KINDS
from roadbench.physics.vehicle import HalfCar

CHANNELS = ("acc_body", "acc_front", "acc_rear", "disp_front", "disp_pitch")
DT, SPEED, N = 0.01, 10.0, 70


def _vehicle(wheelbase: float = 2.95) -> HalfCar:
    veh = HalfCar.nominal()
    return veh.replace(a1=veh.a1 * wheelbase / veh.wheelbase,
                       a2=veh.a2 * wheelbase / veh.wheelbase)


def _mask(n: int) -> np.ndarray:
    air = np.zeros((n, 2), bool)
    air[20:31, 0] = True  # the front off, then both, then the rear alone
    air[27:36, 1] = True
    air[50:53, 1] = True
    return air


def _lsim_switched(vehicle, channels, dt, speed, n, compliance, air, z, v0, constant):
    """Noise-free samples (n, m) of nodes ``z`` and first state ``v0`` (``constant``: with
    the weight shares), by ``scipy.signal.lsim`` over each run of samples of one contact
    configuration on a grid of two points per sample (the rear input's kink at half a
    sample lies on it); the state is carried from one run to the next."""
    c = compliance
    veh = vehicle.replace(kt1=vehicle.kt1 / (1 + vehicle.kt1 * c),
                          kt2=vehicle.kt2 / (1 + vehicle.kt2 * c))
    systems = configurations(veh)
    d = veh.wheelbase / (speed * dt)
    offset = int(np.floor(d + 1e-9)) + 1
    node_x = np.arange(z.size) - offset
    cfg = air[:, 0].astype(int) + 2 * air[:, 1].astype(int)
    fine = np.arange(2 * (n - 1) + 1) / 2.0  # positions in samples
    u = np.column_stack([np.interp(fine, node_x, z), np.interp(fine - d, node_x, z),
                         np.full(fine.size, 1.0 if constant else 0.0)])
    x = np.empty((n, 8))
    x[0] = v0
    k = 0
    while k < n - 1:  # a run of steps k .. e - 1 in the configuration of sample k
        e = k + 1
        while e < n - 1 and cfg[e] == cfg[k]:
            e += 1
        a, g = systems[cfg[k]]
        sys = scipy.signal.StateSpace(a, g, np.eye(8), np.zeros((8, 3)))
        seg = slice(2 * k, 2 * e + 1)
        _, _, xs = scipy.signal.lsim(sys, u[seg], fine[seg] * dt - k * dt, X0=x[k],
                                     interp=True)
        x[k + 1:e + 1] = xs[2::2]
        k = e
    y = np.empty((n, len(channels)))
    for i in range(n):
        a, g = systems[cfg[i]]
        for j, name in enumerate(channels):
            kind, idx = KINDS[name]
            y[i, j] = (a[idx] @ x[i] + g[idx] @ u[2 * i]) if kind == "acc" else x[i, 4 + idx]
    return y


def test_the_switched_map_equals_lsim_configuration_by_configuration():
    rng = np.random.default_rng(1)
    veh, comp = _vehicle(), 4e-9
    air = _mask(N)
    model = liftoff_model(veh, CHANNELS, DT, SPEED, N, air, comp)
    z = rng.standard_normal(model.n_nodes) * 1e-3
    v0 = rng.standard_normal(8) * 1e-3
    ref = _lsim_switched(veh, CHANNELS, DT, SPEED, N, comp, air, z, v0, constant=False)
    got = model.apply(z, v0)
    # per channel, relative to its peak
    assert np.all(np.abs(got - ref).max(axis=0) <= 1e-9 * np.abs(ref).max(axis=0))
    const = _lsim_switched(veh, CHANNELS, DT, SPEED, N, comp, air, np.zeros_like(z),
                           np.zeros(8), constant=True)
    assert np.all(np.abs(model.constant()[0] - const).max(axis=0)
                  <= 1e-9 * np.abs(const).max(axis=0))
    assert np.abs(const[22]).max() > 1.0  # the weight share moves the airborne wheel


def test_without_lift_off_the_switched_map_is_the_one_road_map():
    rng = np.random.default_rng(2)
    veh = _vehicle()
    plain = oneroad_model(veh, CHANNELS, DT, SPEED, N, 4e-9)
    model = liftoff_model(veh, CHANNELS, DT, SPEED, N, np.zeros((N, 2), bool), 4e-9)
    z = rng.standard_normal(plain.n_nodes)
    v0 = rng.standard_normal(8)
    ref = plain.apply(z, v0)
    np.testing.assert_allclose(model.apply(z, v0), ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    r = rng.standard_normal((N, len(CHANNELS)))
    for got, want in zip(model.adjoint(r), plain.adjoint(r), strict=True):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.abs(want).max())


@pytest.mark.parametrize(("substeps", "filtered"), [(1, False), (2, False), (2, True)])
def test_the_adjoint_is_the_transpose_of_the_map(substeps, filtered):
    rng = np.random.default_rng(3)
    taps = scipy.signal.firwin(20 * substeps + 1, 1 / substeps) if filtered else None
    air = _mask(N) if not filtered else np.repeat(_mask(N + 20), substeps, axis=0)[
        :(N + 19) * substeps + 1]
    model = liftoff_model(_vehicle(), CHANNELS, DT, SPEED, N, air, 4e-9,
                          substeps=substeps, measure_filter=taps)
    z = rng.standard_normal(model.n_nodes)
    v0 = rng.standard_normal(8)
    b = rng.standard_normal(len(CHANNELS))
    r = rng.standard_normal((N, len(CHANNELS)))
    gz, gv, gb = model.adjoint(r)
    lhs = float(np.sum(model.apply(z, v0, b) * r))
    rhs = float(z @ gz + v0 @ gv + b @ gb)
    assert abs(lhs - rhs) <= 1e-10 * abs(lhs)


@pytest.mark.parametrize(("solver", "max_iter", "used"), [
    ("cg", 3000, "cg"), ("dense", 3000, "dense"),
    ("auto", 2, "dense"),  # the conjugate gradients stopped far from tol: the dense solve
])
def test_the_smoother_with_lift_off_equals_the_dense_conditional_mean(solver, max_iter, used):
    rng = np.random.default_rng(4)
    veh, comp = _vehicle(), 4e-9
    air = _mask(N)
    model = liftoff_model(veh, CHANNELS, DT, SPEED, N, air, comp)
    nz, m = model.n_nodes, len(CHANNELS)
    cols = []
    for j in range(nz + 8):  # the dense map, column by column, from lsim
        e = np.zeros(nz + 8)
        e[j] = 1.0
        cols.append(_lsim_switched(veh, CHANNELS, DT, SPEED, N, comp, air, e[:nz], e[nz:],
                                   constant=False).ravel())
    G = np.column_stack(cols)
    const = _lsim_switched(veh, CHANNELS, DT, SPEED, N, comp, air, np.zeros(nz), np.zeros(8),
                           constant=True).ravel()
    rho, var = 0.97, 2e-5
    lags = np.abs(np.arange(nz)[:, None] - np.arange(nz)[None, :])
    p0 = np.diag(np.array([0.01, 0.005, 0.02, 0.02, 1e-3, 5e-4, 1e-3, 1e-3]) ** 2)
    x0_mean = rng.standard_normal(8) * 1e-3
    bias_std = np.array([0.02, 0.0, 0.03, 0.0, 0.0])
    noise = np.array([0.05, 0.3, 0.4, 2e-4, 1e-4])
    biased = np.flatnonzero(bias_std > 0)
    E = np.zeros((N * m, biased.size))
    for i, c in enumerate(biased):
        E[c::m, i] = 1.0
    Gfull = np.hstack([G, E])
    mu = np.concatenate([np.zeros(nz), x0_mean, np.zeros(biased.size)])
    cov = scipy.linalg.block_diag(var * rho**lags, p0, np.diag(bias_std[biased] ** 2))
    theta = mu + np.linalg.cholesky(cov) @ rng.standard_normal(mu.size)
    y = (Gfull @ theta + const).reshape(N, m) + rng.standard_normal((N, m)) * noise
    S = Gfull @ cov @ Gfull.T + np.diag(np.tile(noise**2, N))
    post = mu + cov @ Gfull.T @ np.linalg.solve(S, y.ravel() - const - Gfull @ mu)
    res = liftoff_smoother(veh, y, CHANNELS, DT, SPEED, road_var=var, road_rho=rho,
                           noise_std=noise, bias_std=bias_std, x0_mean=x0_mean, x0_cov=p0,
                           compliance=comp, tol=1e-14, airborne=air, solver=solver,
                           max_iter=max_iter)
    assert res.solver == used
    scale = np.abs(post[:nz]).max()
    np.testing.assert_allclose(res.nodes, post[:nz], rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(res.offsets[biased], post[nz + 8:], rtol=1e-7)
    # the states include the weight shares' response: the model's own states of the mean
    want = model.states(post[:nz], post[nz:nz + 8]) + model.constant()[1]
    np.testing.assert_allclose(res.states, want, rtol=0, atol=1e-9 * np.abs(want).max())
    # ignoring the contact state is a different (wrong) posterior mean
    plain = oneroad_smoother(veh, y, CHANNELS, DT, SPEED, road_var=var, road_rho=rho,
                             noise_std=noise, bias_std=bias_std, x0_mean=x0_mean, x0_cov=p0,
                             compliance=comp, tol=1e-14)
    assert np.abs(plain.nodes - post[:nz]).max() > 100 * np.abs(res.nodes - post[:nz]).max()


@pytest.mark.ci
def test_the_known_contact_state_recovers_the_road_of_a_drive_that_lifts_off():
    # the simulator's unilateral drive over a rigid class-C road at 25 m/s (both wheels
    # off the road 0.4-0.5 % of the time, each event located inside its step), every
    # channel noise-free: with the contact state the posterior mean is the road to the
    # events' placement at a sample (measured 9.2e-5 of the road's std against 5.0e-3
    # for the one-road model without it)
    from roadbench.estimation.smoother import road_prior
    from roadbench.physics.sensors import measure
    from roadbench.physics.simulator import simulate
    from roadbench.scenarios.task import PRIOR_STD

    drive = simulate(road_class="C", speed=25.0, seed=4, contact="unilateral", coupled=False)
    assert drive.airborne[400:].any(axis=0).all()
    ch = ["acc_body", "acc_pitch", "acc_front", "acc_rear", "disp_front", "disp_rear"]
    i0 = 400
    y = measure(drive, ch, 0.0, 0)[ch].to_numpy()[i0:]
    prior = road_prior(256e-6, 0.011)
    kw = dict(road_var=prior.variance, road_rho=float(np.exp(-prior.alpha * 25.0 * drive.dt)),
              noise_std=1e-6 * np.sqrt(np.mean(y**2, axis=0)), bias_std=np.zeros(len(ch)),
              x0_mean=drive.states[i0], x0_cov=np.diag(PRIOR_STD**2))
    true = drive.roughness[i0:]

    def nrmse(profile):
        err = (profile - true) - (profile - true).mean(axis=0)
        return float(np.sqrt(np.mean(err**2)) / np.std(true))

    known = nrmse(liftoff_smoother(drive.vehicle, y, ch, drive.dt, 25.0,
                                   airborne=drive.airborne[i0:], **kw).profile)
    plain = nrmse(oneroad_smoother(drive.vehicle, y, ch, drive.dt, 25.0, **kw).profile)
    assert known < 5e-4 and known < 0.05 * plain, (known, plain)


def test_a_decimated_steps_contact_state_is_that_of_most_of_its_simulation_steps():
    from types import SimpleNamespace

    from roadbench.bench.running.oracle import task_airborne

    rng = np.random.default_rng(5)
    air = rng.random((203, 2)) < 0.3
    truth = SimpleNamespace(drive=SimpleNamespace(airborne=air, dt=0.0005))
    task = SimpleNamespace(dt=0.002, window=(3, 51))  # stride 4; the last step runs past
    got = task_airborne(task, truth)
    want = np.zeros((48, 2), bool)
    for k in range(48):
        for w in range(2):
            steps = [air[min(i, air.shape[0] - 1), w] for i in range(4 * (3 + k), 4 * (4 + k))]
            want[k, w] = sum(steps) > 2
    np.testing.assert_array_equal(got, want)
    assert task_airborne(task, SimpleNamespace(drive=SimpleNamespace(airborne=None))) is None


@pytest.mark.ci
@pytest.mark.parametrize("q", [2, 20])
def test_a_decimating_sensors_samples_are_the_filtered_model_steps(q):
    # the simulator's unilateral drive, its clean channels decimated by
    # scipy.signal.decimate (zero-phase FIR, as the sensor grades do); the model on the
    # simulation steps, each in the drive's contact state at its first sample, through the
    # same FIR, from the true road and state:
    # - before the first lift-off the decimated samples to round-off (1e-11 of the peak);
    # - with the events, to their placement at a simulation step (the simulator locates
    #   them inside it): measured 2.7e-3 of a channel's peak at most, for q = 2 and 20;
    # - the contact state of each decimated sample (most of its steps) instead: 13x (q = 2)
    #   and 61x (q = 20) further off (measured 3.6e-2 and 1.7e-1)
    from roadbench.physics.sensors import clean_channels, decimation_taps
    from roadbench.physics.simulator import simulate

    drive = simulate(road_class="C", speed=25.0, seed=4, contact="unilateral", coupled=False)
    ch = ["acc_body", "acc_pitch", "acc_front", "acc_rear", "disp_front", "disp_rear"]
    y_all = scipy.signal.decimate(clean_channels(drive, ch), q, ftype="fir",
                                  zero_phase=True, axis=0)
    taps = decimation_taps(q)  # the FIR of scipy.signal.decimate, checked here
    k0, K, h = 7600 // q, 2800 // q, 10  # simulation steps 7600-10400
    y = y_all[k0:k0 + K]
    j0 = (k0 - h) * q  # the model's first step: h samples before the first measured one
    n_steps = (K - 1 + 2 * h) * q + 1
    air = drive.airborne[j0:j0 + n_steps]
    assert air.any(axis=0).all()  # both wheels lift off
    model = liftoff_model(drive.vehicle, ch, drive.dt * q, 25.0, K, air, substeps=q,
                          measure_filter=taps)
    z = drive.roughness[np.arange(model.n_nodes) - model.offset + j0, 0]
    pred = model.apply(z, drive.states[j0]) + model.constant()[0]
    peak = np.abs(y).max(axis=0)
    first = int(np.flatnonzero(air.any(axis=1))[0])  # model step of the first lift-off
    before = (np.arange(K) + 2 * h) * q < first  # samples whose FIR ends before it
    assert before.sum() > 10
    np.testing.assert_array_less(np.abs(pred - y)[before].max(axis=0), 1e-11 * peak)
    fine = (np.abs(pred - y).max(axis=0) / peak).max()
    assert fine < 5e-3
    coarse_air = air[:-1].reshape(-1, q, 2).mean(axis=1) > 0.5
    coarse_air = np.repeat(np.vstack([coarse_air, coarse_air[-1:]]), q, axis=0)[:n_steps]
    coarse = liftoff_model(drive.vehicle, ch, drive.dt * q, 25.0, K, coarse_air,
                           substeps=q, measure_filter=taps)
    off = coarse.apply(z, drive.states[j0]) + coarse.constant()[0]
    assert (np.abs(off - y).max(axis=0) / peak).max() > 5 * fine


@pytest.mark.parametrize("wheelbase", [2.95, 2.953])  # a whole / a fractional delay
def test_nodes_every_few_steps_are_their_linear_interpolation_on_every_step(wheelbase):
    # node_stride q: the road piecewise linear between nodes q steps apart; the model is
    # the one with a node on every step, given those nodes' linear interpolation
    # (measured 4e-15 of the peak), through the measurement filter and lift-off; its
    # adjoint is its transpose
    rng = np.random.default_rng(5)
    q, n = 4, 60
    taps = scipy.signal.firwin(20 * q + 1, 1.0 / q)
    n_steps = (n - 1 + 20) * q + 1
    air = np.zeros((n_steps, 2), bool)
    air[100:140, 0] = True
    air[170:200, 1] = True
    veh = _vehicle(wheelbase)
    kw = dict(substeps=q, measure_filter=taps)
    every = liftoff_model(veh, CHANNELS, DT, SPEED, n, air, 4e-9, **kw)
    coarse = liftoff_model(veh, CHANNELS, DT, SPEED, n, air, 4e-9, node_stride=q, **kw)
    assert coarse.n_nodes < every.n_nodes / 3
    zc = rng.standard_normal(coarse.n_nodes)
    zf = np.interp(np.arange(every.n_nodes) - every.offset,
                   (np.arange(coarse.n_nodes) - coarse.offset) * q, zc)
    v0 = rng.standard_normal(8)
    got, want = coarse.apply(zc, v0), every.apply(zf, v0)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-13 * np.abs(want).max())
    r = rng.standard_normal(got.shape)
    gz, gv, _ = coarse.adjoint(r)
    assert abs(np.sum(got * r) - (zc @ gz + v0 @ gv)) <= 1e-12 * abs(np.sum(got * r))
