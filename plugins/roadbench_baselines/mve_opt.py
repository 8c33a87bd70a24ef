"""``mve-cuckoo`` and ``mve-pso``: the paper's method, MVE + a population optimiser.

The unknown vehicle parameters are found by minimising the paper's objective (``J2`` by
default, eq. 34; ``J1``, eq. 33, selectable) over ``task.bounds`` with cuckoo search
(``mve-cuckoo``, the paper's choice) or particle swarm (``mve-pso``); then the exact
time-varying MVE is run with them (``roadbench.estimation.reconstruction.mve_reconstruct``) and
returns the road input under both wheels and the states. Only roadbench's public API is
used: ``roadbench.estimation`` (the J1/J2 objectives and their batched fast path, the
optimisers and the known-vehicle reconstruction).

Options (constructor keywords): ``budget`` (objective evaluations in all, at most;
default 5 000), ``seed`` (default 0: deterministic), ``objective`` (``"J2"``, ``"J1"``, or
``"J1W"``/``"J2W"`` with the wheelbase-consistency term, see
``roadbench.estimation.objectives.MVEObjective``), ``freq_weight`` and ``wheelbase_weight`` (the
terms' weights), ``population`` (nests or particles, default 25), ``polish``
(evaluations reserved, out of the budget, for a local L-BFGS-B refinement of the
optimiser's best point, ``roadbench.estimation.optimize.polish``; 0 turns it off; default 2 000,
capped at a quarter of the budget: the population methods find the basin quickly but crawl
along the objective's flat directions, and the objective is smooth), ``stall_tol`` and
``stall_evaluations`` (the population phase stops at convergence, when its best value
improved by less than ``stall_tol`` = 1e-3 relative over the last 1 000 evaluations;
None: run it to its budget). The local phase always runs to L-BFGS-B's own convergence
(or the budget).

Versions: 4 has version 3's method, settings and budget on the objective's generated
modal-pass kernels (``roadbench.estimation._lane_source``: the pass unrolled for the usual
shapes, 16 candidates per vectorised loop; equal to round-off, ~1e-15 relative, so again
only near-ties can move the path). 3 has version 2's method, settings and budget on the
faster objective kernels (compiled SDA and matrix exponential, the J1W wheelbase term
inside the modal pass; equal to round-off, so the optimiser's comparisons, and with them
its path, can differ from version 2's in rare near-ties). The budget (version 2; version 1
ran 13 000 population evaluations and 2 000 polish).
Section 5 of the paper fixes the optimiser (cuckoo search, 25 nests; docs/paper-notes.md: pa =
0.25, Lévy beta = 1.5) but prints no number of generations, evaluations or stopping rule,
and Yang's reference implementation stops at a tolerance or an iteration cap. So the
paper's method is kept (same objective, same population optimiser and settings, then
the same L-BFGS-B polish) with a stop at convergence instead of a fixed 15 000
evaluations: measured on A-v15-n10-u8-s0, J2, L-BFGS-B from the cuckoo's best after
1 000 or 3 000 evaluations ends at 4.69848e-4, the value PSO converges to (4.69848e-4
from 6 000 evaluations on), while 13 000 cuckoo evaluations plus the polish stop at
4.70127e-4; with J1W, from 1 000, 2 000, 3 000 or 5 000 cuckoo evaluations the polish ends
at 6.5910e-4 each time (13 000 + polish: 6.5913e-4). The population phase's job is the
basin; 3 750 evaluations (75 cuckoo generations, 150 PSO iterations) at most, usually fewer
by the stall stop, then the local method converges there.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np

import roadbench
from roadbench.estimation import (
    FREQ_WEIGHT,
    KINDS,
    WHEELBASE_WEIGHT,
    MVEObjective,
    OptimizeResult,
    cuckoo_search,
    mve_reconstruct,
    particle_swarm,
    polish,
)
from roadbench.scenarios import SET_I, SET_II

__all__ = ["MVECuckoo", "MVEPSO"]


class _MVEOptimiser(roadbench.Estimator):
    """Shared implementation: optimise J1/J2, then reconstruct with the exact MVE."""

    #: The MVE reads measurement set I, the objectives predict set II.
    requires = roadbench.Requirements(channels=SET_I + SET_II)

    defaults: ClassVar[dict[str, Any]] = {
        "budget": 5_000,
        "seed": 0,
        "objective": "J2",
        "freq_weight": FREQ_WEIGHT,
        "wheelbase_weight": WHEELBASE_WEIGHT,
        "population": 25,
        "polish": 2_000,
        "stall_tol": 1e-3,
        "stall_evaluations": 1_000,
    }

    def __init__(self, **options: Any) -> None:
        unknown = sorted(set(options) - set(self.defaults))
        if unknown:
            raise ValueError(f"{self.name}: unknown option(s) {', '.join(unknown)}")
        super().__init__(**{**self.defaults, **options})
        if self.options["objective"] not in KINDS:
            raise ValueError(f"{self.name}: objective must be one of {', '.join(KINDS)}")

    #: The population optimiser and the name of its population-size argument.
    optimiser: ClassVar[Callable[..., OptimizeResult]]
    population_arg: ClassVar[str]

    def _optimise(
        self, objective: MVEObjective, rng: np.random.Generator, budget: int
    ) -> OptimizeResult:
        tol = self.options["stall_tol"]
        total = int(self.options["budget"])
        return type(self).optimiser(
            objective, objective.lower, objective.upper, rng, budget=budget,
            callback=lambda n: self.report_progress(n, total),
            stall_tol=None if tol is None else float(tol),
            stall_evaluations=int(self.options["stall_evaluations"]),
            **{self.population_arg: int(self.options["population"])},
        )

    def estimate(self, task: roadbench.Task) -> roadbench.Estimate:
        opts = self.options
        t0 = time.perf_counter()
        info: dict[str, Any] = {"objective": opts["objective"]}
        if task.unknowns:
            objective = MVEObjective(
                task, opts["objective"], freq_weight=float(opts["freq_weight"]),
                wheelbase_weight=float(opts["wheelbase_weight"]),
            )
            rng = np.random.default_rng(int(opts["seed"]))
            budget = int(opts["budget"])
            reserve = min(int(opts["polish"]), budget // 4) if opts["polish"] else 0
            reserve = reserve if reserve >= 2 * len(objective.names) + 1 else 0
            result = self._optimise(objective, rng, budget - reserve)
            n_global = result.n_evaluations
            if budget - n_global >= 2 * len(objective.names) + 1:
                local = polish(objective, objective.lower, objective.upper, result.x,
                               budget=budget - n_global, f0=result.f,
                               callback=lambda n: self.report_progress(n_global + n, budget))
                result = OptimizeResult(
                    x=local.x, f=local.f, n_evaluations=n_global + local.n_evaluations,
                    history=result.history, n_generations=result.n_generations,
                )
            params = dict(zip(objective.names, map(float, result.x), strict=True))
            terms = objective.terms(result.x[None, :])
            info.update(
                f=float(result.f),
                **{f"term_{k}": float(v[0]) for k, v in terms.items()},
                n_evaluations=int(result.n_evaluations),
                n_population_evaluations=int(n_global),
                n_generations=int(result.n_generations),
                optimise_s=round(time.perf_counter() - t0, 3),
            )
            if objective.frequencies is not None:
                info["measured_frequencies_hz"] = [round(float(f), 4) for f in
                                                   objective.frequencies]
        else:
            params = {}
        vehicle = task.vehicle(params)
        profile, states = mve_reconstruct(task, vehicle)
        self.report_progress(1.0, 1.0)
        info["wall_s"] = round(time.perf_counter() - t0, 3)
        return roadbench.Estimate(profile=profile, parameters=params, states=states, info=info)


class MVECuckoo(_MVEOptimiser):
    """The paper's method: MVE + cuckoo search on J2 (or J1)."""

    name = "mve-cuckoo"
    version = "4"
    description = "paper's method: MVE profile, vehicle parameters by cuckoo search on J2/J1"
    optimiser = cuckoo_search
    population_arg = "n_nests"


class MVEPSO(_MVEOptimiser):
    """The paper's method with particle swarm instead of cuckoo search."""

    name = "mve-pso"
    version = "4"
    description = "MVE profile, vehicle parameters by particle swarm (constriction) on J2/J1"
    optimiser = particle_swarm
    population_arg = "n_particles"
