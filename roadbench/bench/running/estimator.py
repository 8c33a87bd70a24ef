"""The estimator contract: what a plugin implements and what it returns.

A plugin author subclasses :class:`Estimator`, names it with the class attributes
``name`` and ``version``, implements :meth:`Estimator.estimate` (a public
:class:`~roadbench.scenarios.task.Task` in, an :class:`Estimate` out), and registers the class
through the ``register_estimators`` hook (``roadbench.hookimpl``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from roadbench.bench.running.capabilities import Requirements

if TYPE_CHECKING:  # the contract's type only: `roadbench list` stays light
    from roadbench.scenarios.task import Task

__all__ = ["Estimator", "Estimate", "InvalidEstimate", "validate_estimate"]


class InvalidEstimate(ValueError):
    """An estimate that breaks the contract (shape, NaN, missing parameters, ...)."""


@dataclass
class Estimate:
    """An estimator's answer for one task (SI units).

    - ``profile`` (N, 2): the road elevation under the front and rear wheel at each of
      the task's window samples, m (up); only differences matter (scoring removes the
      mean difference from the truth);
    - ``parameters``: an estimate of every name in ``task.unknowns``;
    - ``states`` (N, 8), optional: ``[q_dot, q]`` over the window;
    - ``info``: free-form diagnostics (numbers, strings, short lists), e.g. evaluations.
    """

    profile: np.ndarray
    parameters: dict[str, float] = field(default_factory=dict)
    states: np.ndarray | None = None
    info: dict[str, Any] = field(default_factory=dict)


class Estimator:
    """Base class of an estimator plugin.

    Class attributes: ``name`` (unique, e.g. ``"mve-cuckoo"``), ``version`` (bump it when
    results change: it is part of every result's key), ``description`` (one line).
    Constructor keyword arguments are options (e.g. an evaluation budget); every
    estimator must work with none. Offline use: :meth:`estimate`. Online use through the
    environment (optional): :meth:`reset` then :meth:`step` per observation chunk.
    """

    name: ClassVar[str] = ""
    version: ClassVar[str] = "0"
    description: ClassVar[str] = ""
    #: Set on an instance by a host that shows progress (``roadbench assess``): called
    #: as ``progress(done, total)``. Estimators report through :meth:`report_progress`.
    progress: Callable[[float, float], None] | None = None
    #: What the estimator needs of a scenario (measured channels, sensor grades, unknown
    #: sets): a scenario without it is "not applicable", not run and not a failure.
    requires: ClassVar[Requirements] = Requirements()

    def __init__(self, **options: Any) -> None:
        self.options = options

    def report_progress(self, done: float, total: float) -> None:
        """Tell the host how far :meth:`estimate` has got: ``done`` of ``total`` (any
        unit, e.g. objective evaluations). A no-op unless the host set ``progress``."""
        if self.progress is not None:
            self.progress(float(done), float(total))

    def estimate(self, task: Task) -> Estimate:
        """Estimate the profile under both wheels and the unknown parameters of ``task``."""
        raise NotImplementedError

    def reset(self, task_info: dict[str, Any]) -> None:  # pragma: no cover - optional
        """Online use: start an episode with the env's ``info["task"]``."""
        raise NotImplementedError(f"{self.name} has no online mode")

    def step(self, observation: dict[str, np.ndarray]) -> np.ndarray:  # pragma: no cover
        """Online use: the profile estimate (chunk, 2) in m for one observation chunk."""
        raise NotImplementedError(f"{self.name} has no online mode")


def validate_estimate(estimate: Any, task: Task) -> Estimate:
    """``estimate`` if it keeps the contract for ``task``; else :class:`InvalidEstimate`
    with a one-line reason."""
    if not isinstance(estimate, Estimate):
        raise InvalidEstimate(
            f"estimate() returned {type(estimate).__name__}, not roadbench.Estimate"
        )
    try:
        profile = np.asarray(estimate.profile, dtype=float)
    except (TypeError, ValueError):
        raise InvalidEstimate("profile is not a numeric array") from None
    n = task.n_samples
    if profile.shape != (n, 2):
        raise InvalidEstimate(f"profile has shape {profile.shape}, expected ({n}, 2)")
    if not np.all(np.isfinite(profile)):
        bad = int(np.count_nonzero(~np.isfinite(profile)))
        raise InvalidEstimate(f"profile has {bad} NaN or infinite value(s)")
    params = estimate.parameters
    if not isinstance(params, dict):
        raise InvalidEstimate("parameters must be a dict {name: value}")
    missing = [p for p in task.unknowns if p not in params]
    extra = sorted(set(params) - set(task.unknowns))
    if missing:
        raise InvalidEstimate(f"missing parameter estimate(s): {', '.join(missing)}")
    if extra:
        raise InvalidEstimate(f"parameter(s) not asked for: {', '.join(extra)}")
    clean: dict[str, float] = {}
    for p in task.unknowns:
        try:
            v = float(params[p])
        except (TypeError, ValueError):
            raise InvalidEstimate(f"parameter {p} is not a number: {params[p]!r}") from None
        if not math.isfinite(v):
            raise InvalidEstimate(f"parameter {p} is {v}")
        clean[p] = v
    states = estimate.states
    if states is not None:
        states = np.asarray(states, dtype=float)
        if states.shape != (n, 8):
            raise InvalidEstimate(f"states have shape {states.shape}, expected ({n}, 8)")
    info = estimate.info if isinstance(estimate.info, dict) else {}
    return Estimate(profile=profile, parameters=clean, states=states, info=info)
