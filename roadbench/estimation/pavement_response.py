"""The pavement's moving-load response in the one-road smoother.

World 3's pavement is a viscoelastic beam on a Pasternak foundation
(:mod:`roadbench.physics.pavement`). Under the moving wheels it deflects by
``w(t) = G[F](t)``: a causal functional of the tyre forces ``F``, linear but for the
foundation's small cubic term. The one-road model (:mod:`~roadbench.estimation.oneroad`)
approximates it by the static point compliance, ``w = c F``, in series with each tyre.
That is exact for a load at rest; under a moving, fluctuating load the beam's inertia,
damping and hereditary (Burgers) terms give another deflection, and on noise-free data it
is the largest error left.

:func:`pavement_smoother` uses the beam itself, by a fixed point between

1. the one-road posterior mean with rigid tyres and the deflection under each wheel a
   known input (the tyre-base input is ``u = r - w``), and
2. the deflection the simulator's Galerkin beam
   (:class:`roadbench.physics.simulator.MovingLoadBeam`: the same modes, its exact
   first-order hold per mode, the cubic foundation load of the previous pass) gives under
   the tyre forces of that estimate, ``F = W + kt (u - x_wheel)``, from the drive's start.
   Before the record the data hold no forces: there they are the static axle loads ``W``
   plus the record's first dynamic force faded in exponentially over ``lead_in`` (default
   50 ms, longer than the beam's modal damping time ``2 rhoA / mu`` = 5.9 ms), so that
   the beam does not see a force step at the record's start (a step leaves a transient of
   the size of the whole dynamic deflection over the first 0.1 s).

It starts from the static-compliance estimate and stops when the deflection under the
wheels changes by less than ``tol`` of its largest value (the simulator's own rule for
its coupling). Each pass is a linear solve whose known part is the previous pass's
deflection, so the fixed point is the posterior mean of the one-road model with the
deflection the beam's response to the estimate's forces. It differs from the posterior
mean of the coupled linear model only in the gain's sensitivity to the deflection, of the
order of the pavement's share of the tyre's compliance, ``kt c`` (on world 3's pavement,
``c`` = 4.1e-9 m/N: 4e-4 for the SUV's tyre to 1.3e-2 for the paper's vehicle's).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from roadbench.estimation.liftoff import liftoff_model, liftoff_smoother
from roadbench.estimation.oneroad import OneRoadResult, oneroad_model, posterior_mean
from roadbench.physics.pavement import Pavement
from roadbench.physics.simulator import MovingLoadBeam
from roadbench.physics.vehicle import HalfCar

__all__ = ["pavement_smoother"]


def pavement_smoother(vehicle: HalfCar, y: np.ndarray, channels: list[str] | tuple[str, ...],
                      dt: float, speed: float, road_var: float, road_rho: float,
                      noise_std: np.ndarray, bias_std: np.ndarray, x0_mean: np.ndarray,
                      x0_cov: np.ndarray, pavement: Pavement, n_modes: int, first_sample: int,
                      tol: float = 1e-3, max_passes: int = 8, solver: str = "auto",
                      lead_in: float = 0.05, airborne: np.ndarray | None = None
                      ) -> OneRoadResult:
    """The one-road posterior mean of ``y`` (N, m) with the pavement's moving-load response
    (module docstring): a :class:`OneRoadResult` whose ``info`` holds ``passes``, the
    deflection's last relative ``change`` and the ``deflection`` (N, 2) m under the wheels
    at the samples. ``first_sample``: the record's first sample counted from the drive's
    start (front wheel at the pavement's start) in steps of ``dt``; ``pavement``,
    ``n_modes``: the beam; the other arguments as :func:`~roadbench.estimation.oneroad.
    oneroad_smoother` (the compliance is the pavement's own); ``lead_in`` (s): the fade-in
    of the forces before the record (0: the static loads alone); ``airborne``: the contact
    state at the samples ((N, 2) bool, :func:`~roadbench.estimation.liftoff.
    liftoff_smoother`'s), an airborne wheel without tyre force."""
    y = np.asarray(y, float)
    n = y.shape[0]
    n_total = int(round(pavement.L / (speed * dt))) + 1
    if first_sample < 0 or first_sample + n > n_total:
        raise ValueError(f"the record (samples {first_sample} to {first_sample + n - 1}) "
                         f"must lie on the drive over the pavement (0 to {n_total - 1})")
    if not lead_in >= 0:
        raise ValueError(f"lead_in must be >= 0 s, got {lead_in}")
    if airborne is not None and np.shape(airborne) != (n, 2):
        raise ValueError(f"airborne must be ({n}, 2), one flag per wheel and sample, got "
                         f"{np.shape(airborne)}")
    if max_passes < 1:
        raise ValueError(f"max_passes must be at least 1, got {max_passes}")
    prior = dict(road_var=road_var, road_rho=road_rho, noise_std=noise_std,
                 bias_std=bias_std, x0_mean=x0_mean, x0_cov=x0_cov)
    c = pavement.static_compliance()
    kt = np.array([vehicle.kt1, vehicle.kt2])
    loads = vehicle.static_axle_loads()
    on_road = np.ones((n, 2)) if airborne is None else ~np.asarray(airborne, bool)

    def solve(compliance, known=None):
        if airborne is None:
            model = oneroad_model(vehicle, channels, dt, speed, n, compliance)
            return posterior_mean(model, y, **prior, known=known, solver=solver)
        return liftoff_smoother(vehicle, y, channels, dt, speed, **prior, airborne=airborne,
                                compliance=compliance, solver=solver, known=known)

    # start: the static compliance, tyres in series with it
    res = solve(c)
    rigid = (oneroad_model(vehicle, channels, dt, speed, n, 0.0) if airborne is None
             else liftoff_model(vehicle, channels, dt, speed, n, airborne))
    frac = rigid.delay - np.floor(rigid.delay + 1e-9)
    force = on_road * (loads + kt / (1.0 + kt * c) * (res.profile - res.states[:, 6:8]))
    window = slice(first_sample, first_sample + n)
    steps = first_sample + np.arange(n)
    # the beam under both wheels from the drive's start (front wheel at the pavement's
    # start, the beam at rest), built once: each pass only filters new forces through it
    t = dt * np.arange(n_total)
    beam = MovingLoadBeam(pavement, n_modes, dt,
                          np.column_stack([speed * t, speed * t - vehicle.wheelbase]))
    cubic = pavement.k3 > 0
    w_prev, extra, change = None, None, np.inf
    for passes in range(1, max_passes + 1):  # noqa: B007 (passes is reported)
        forces = np.tile(loads, (n_total, 1))
        forces[window] = force
        if lead_in > 0:  # before the record: the first force's dynamic part, faded in
            k = np.arange(first_sample)
            fade = np.exp(-(first_sample - k)[:, None] * dt / lead_in)
            forces[:first_sample] += fade * (force[0] - loads)
        # deflection (n_total, 2) m, positive down; the cubic foundation's modal load is
        # that of the previous pass's deflection, as in the simulator's coupling
        w, q = beam.solve(forces, extra, keep_modal=cubic)
        extra = beam.cubic_load(q) if cubic else None
        # the rear wheel's deflection where it crosses a node inside each step
        w_cross = np.interp(steps + frac, np.arange(n_total), w[:, 1])
        res = solve(0.0, rigid.input_response(-w[window, 0], -w[window, 1], -w_cross))
        force = on_road * (loads + kt * (res.profile - w[window] - res.states[:, 6:8]))
        if w_prev is not None:
            change = float(np.max(np.abs(w[window] - w_prev))
                           / max(np.max(np.abs(w[window])), 1e-300))
        w_prev = w[window]
        if change < tol:
            break
    return replace(res, info={"passes": passes, "change": change, "deflection": w_prev})
