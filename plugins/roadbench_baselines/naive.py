"""``mve-nominal``: the naive baseline, the MVE run with the nominal vehicle.

It ignores the wear entirely and returns the nominal parameters: the floor every real
estimator must beat (an estimator that returns the nominal vehicle scores visibly badly).
"""

from __future__ import annotations

import roadbench
from roadbench.estimation import mve_reconstruct
from roadbench.scenarios import SET_I


class MVENominal(roadbench.Estimator):
    """MVE with the nominal vehicle; parameters = nominal values."""

    name = "mve-nominal"
    version = "1"
    description = "naive baseline: MVE profile with the nominal (unworn) vehicle"
    requires = roadbench.Requirements(channels=SET_I)  # the MVE reads measurement set I

    def estimate(self, task: roadbench.Task) -> roadbench.Estimate:
        vehicle = task.vehicle()  # known values + nominal for the unknowns
        profile, states = mve_reconstruct(task, vehicle)
        params = {p: getattr(task.nominal, p) for p in task.unknowns}
        return roadbench.Estimate(profile=profile, parameters=params, states=states)
