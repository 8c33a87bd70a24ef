"""The ``oracle`` row: what a perfect estimator could reach (trusted side only).

Version 2 (:func:`oracle_estimate`): the posterior mean of the one-road model
(:func:`roadbench.estimation.oneroad.oneroad_smoother`): one road under both wheels, the
rear wheel on the front's road one wheelbase later (fractional delays exact), with the
truth's vehicle, pavement compliance, the road's true class spectrum (its first-order
fit, :func:`~roadbench.estimation.smoother.road_prior`) and the true noise statistics
(white noise of every source, offsets) of every channel. The anti-aliasing filter of a
decimating grade acts on all channels alike, so it is the same as filtering the road
(the model's road is then the filtered one, which is what the samples can resolve).

Version 1 (:func:`oracle_v1_estimate`, kept for history: the rows of committed stores
are version 1): the RTS smoother of the same truths with the two wheels' roads taken as
independent inputs. Both return the true parameters.
"""

from __future__ import annotations

import numpy as np

from roadbench.bench.running.estimator import Estimate
from roadbench.estimation.smoother import oracle_smoother, pavement_compliance, road_prior
from roadbench.physics.pavement import Burgers, Pavement
from roadbench.scenarios.task import Task, Truth

__all__ = ["oracle_estimate", "oracle_inputs", "oracle_v1_estimate", "oneroad_inputs",
           "liftoff_inputs", "pavement_inputs", "task_airborne"]


def oracle_inputs(task: Task, truth: Truth) -> dict:
    """The true model of a scenario as keyword arguments of ``oracle_smoother``
    (version 1)."""
    meta = truth.drive.meta.get("profile_meta", {})
    if "gd0" in meta:
        prior = road_prior(float(meta["gd0"]), float(meta["n_min"]))
    else:  # a measured road (world 3): its own ISO 8608 fit, over the front wheel's road
        from roadbench.condition.roadclass import iso8608_class

        dx = truth.scenario.speed * truth.scenario.dt
        road = truth.drive.roughness[truth.drive.x_wheel[:, 0] >= 0.0, 0]
        fit = iso8608_class(road, dx)
        prior = road_prior(float(fit.gd0), 1.0 / (road.size * dx))
    channels = list(task.channels)
    rms = np.sqrt(np.mean(task.record[channels].to_numpy() ** 2, axis=0))
    std = np.array([truth.noise["noise_std"][c] for c in channels])
    return {
        "vehicle": truth.vehicle, "channels": channels, "dt": task.dt, "speed": task.speed,
        "prior": prior, "noise_std": np.maximum(std, 1e-6 * rms),
        "bias_std": np.array([truth.noise["bias_std"][c] for c in channels]),
        "x0_mean": task.x0_mean, "x0_cov": task.x0_cov,
        "compliance": pavement_compliance(Pavement(L=truth.scenario.length)),
    }


def oneroad_inputs(task: Task, truth: Truth, contact: bool = False) -> dict:
    """The true model of a scenario as keyword arguments of ``oneroad_smoother``
    (version 2): the version-1 truths with the road prior as AR(1) on the nodes;
    ``contact``: with the drive's true contact state at the task's samples (``airborne``,
    None for a drive that never lifts off), the keyword arguments of
    :func:`roadbench.estimation.liftoff.liftoff_smoother`."""
    kw = oracle_inputs(task, truth)
    prior = kw.pop("prior")
    dx = task.speed * task.dt
    kw |= {"road_var": prior.variance, "road_rho": float(np.exp(-prior.alpha * dx))}
    if contact:
        kw["airborne"] = task_airborne(task, truth)
    return kw


def task_airborne(task: Task, truth: Truth) -> np.ndarray | None:
    """The drive's contact state on the task's samples, (N, 2) bool: each wheel off the
    road over most of the step that starts at the sample (a decimating grade's step holds
    several simulation steps), or None when no wheel ever leaves it."""
    air = truth.drive.airborne
    if air is None or not air.any():
        return None
    stride = int(round(task.dt / truth.drive.dt))
    r0, r1 = task.window
    fine = air[r0 * stride:r1 * stride]
    pad = (r1 - r0) * stride - fine.shape[0]  # the last step runs past the drive
    fine = np.concatenate([fine, np.repeat(fine[-1:], pad, axis=0)])
    return fine.reshape(r1 - r0, stride, 2).mean(axis=1) > 0.5


#: Samples of the decimating sensors' FIR on each side (``decimation_taps``: 10 q taps).
_FIR_HALF = 10


def liftoff_inputs(task: Task, truth: Truth) -> dict:
    """The true model of a scenario with its contact state on the simulation steps, as
    keyword arguments of :func:`roadbench.estimation.liftoff.liftoff_smoother`: the
    version-2 truths with the drive's ``airborne`` per simulation step; on a decimating
    grade (``truth.stride = q > 1``) the model on the simulation steps through the grade's
    FIR (``measure_filter``, :func:`roadbench.physics.sensors.decimation_taps`), its road
    nodes at the samples (``node_stride = q``) and its first state 10 samples before the
    record's, with the task's prior error carried there (the prior's mean the true state
    there plus the task's prior mean's own error)."""
    from roadbench.physics.sensors import decimation_taps

    kw = oneroad_inputs(task, truth)
    q = int(truth.stride)
    air = truth.drive.airborne
    if q == 1:
        kw["airborne"] = task_airborne(task, truth)
        return kw
    i0 = truth.window[0]
    j0 = i0 - _FIR_HALF * q
    n_steps = (task.y().shape[0] - 1 + 2 * _FIR_HALF) * q + 1
    states = truth.drive.states
    if j0 < 0 or j0 + n_steps > states.shape[0]:
        raise ValueError(f"the drive does not hold the FIR's {_FIR_HALF} samples around "
                         "the task's record")
    kw |= {"substeps": q, "node_stride": q, "measure_filter": decimation_taps(q),
           "airborne": (np.zeros((n_steps, 2), bool) if air is None
                        else air[j0:j0 + n_steps]),
           "x0_mean": states[j0] + (np.asarray(task.x0_mean) - states[i0])}
    return kw


def pavement_inputs(task: Task, truth: Truth, contact: bool = False) -> dict:
    """The true model of a scenario with the pavement's moving-load response, as keyword
    arguments of :func:`roadbench.estimation.pavement_response.pavement_smoother`: the
    version-2 truths (the contact state aside) with the drive's beam (its pavement and
    Galerkin modes) in place of the static compliance, and the record's first sample on
    the drive's time axis at the task's rate; ``contact``: with the drive's contact state
    at the task's samples (``airborne``, as :func:`oneroad_inputs`)."""
    kw = oneroad_inputs(task, truth, contact=contact)
    kw.pop("compliance")
    first, rem = divmod(truth.window[0], int(truth.stride))
    if rem:
        raise ValueError("the task's first sample is not on its own rate's grid")
    return kw | {"pavement": Pavement(**{k: v for k, v in
                                         truth.drive.meta["pavement"].items()
                                         if k != "burgers"},
                                      burgers=Burgers(**truth.drive.meta["pavement"]["burgers"])),
                 "n_modes": int(truth.drive.meta["n_modes"]), "first_sample": int(first)}


def oracle_estimate(task: Task, truth: Truth) -> Estimate:
    """The oracle's :class:`Estimate` (version 2): the one-road posterior mean, (N, 2) m,
    its states, the true parameters."""
    from roadbench.estimation.oneroad import oneroad_smoother

    res = oneroad_smoother(y=task.y(), **oneroad_inputs(task, truth))
    return Estimate(profile=res.profile, parameters=dict(truth.parameters), states=res.states,
                    info={"cg_iterations": res.iterations, "cg_residual": res.residual})


def oracle_v1_estimate(task: Task, truth: Truth) -> Estimate:
    """Version 1: the two-road RTS smoother's :class:`Estimate`."""
    profile, states, _ = oracle_smoother(y=task.y(), **oracle_inputs(task, truth))
    return Estimate(profile=profile, parameters=dict(truth.parameters), states=states)
