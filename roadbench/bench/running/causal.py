"""Feeding an online estimator: one observation chunk at a time, as ``RoadProfile-v0`` does.

An online estimator implements :meth:`~roadbench.bench.running.estimator.Estimator.reset` (the
env's ``info["task"]``) and :meth:`~roadbench.bench.running.estimator.Estimator.step` (one
observation chunk in, the road under both wheels for that chunk out, m).
:func:`causal_estimate` runs in the worker process (:mod:`roadbench.bench.running.child`, the
sandbox's :mod:`roadbench.bench.running.cell`); :mod:`roadbench.bench.running.online` runs the
track.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from roadbench.bench.running.estimator import Estimate, Estimator

if TYPE_CHECKING:
    from roadbench.scenarios.task import Task

__all__ = ["causal_estimate", "is_online", "DEFAULT_CHUNK"]

#: Samples per step of an online run (0.25 s at dt = 0.0005 s).
DEFAULT_CHUNK = 500


def is_online(cls: type) -> bool:
    """True if the estimator class implements both ``reset`` and ``step``."""
    return all(getattr(cls, m, None) is not getattr(Estimator, m) for m in ("reset", "step"))


def causal_estimate(estimator: Estimator, task: Task, chunk: int = DEFAULT_CHUNK) -> Estimate:
    """Run ``estimator`` online over ``task``'s window in chunks of ``chunk`` samples;
    returns the :class:`Estimate` (profile (N, 2) m; parameters: the estimator's
    ``online_parameters()`` if it has one, else the nominal values)."""
    from roadbench.env.road_profile import public_task_info

    n, chunk = task.n_samples, int(chunk)
    estimator.reset(public_task_info(task))
    data = {c: task.measurements[c].to_numpy() for c in task.channels}
    profile = np.empty((n, 2))
    for i0 in range(0, n, chunk):
        i1 = min(i0 + chunk, n)
        obs = {}
        for c, v in data.items():
            o = np.zeros(chunk)
            o[: i1 - i0] = v[i0:i1]
            obs[c] = o
        out = np.asarray(estimator.step(obs), dtype=float)
        if out.shape != (chunk, 2):
            raise ValueError(f"step() returned shape {out.shape}, expected ({chunk}, 2)")
        profile[i0:i1] = out[: i1 - i0]
    get = getattr(estimator, "online_parameters", None)
    params = dict(get()) if callable(get) else {
        p: float(getattr(task.nominal, p)) for p in task.unknowns}
    return Estimate(profile=profile, parameters=params, info={"chunk": chunk})
