"""Named variants of the baselines, so that results of different settings never share a key.

``mve-cuckoo-j1``: the paper's method with objective J1 (eq. 33, Tables 5 and 6).
``mve-cuckoo-w``: objective J1W, J1 plus the rear-follows-front consistency term.
``mve-cuckoo-oneroad``: ``mve-cuckoo-w`` with its two wheel tracks fused into one road.
"""

from __future__ import annotations

import dataclasses

from roadbench_baselines.mve_opt import MVECuckoo


class MVECuckooJ1(MVECuckoo):
    """The paper's method with objective J1 (no frequency term)."""

    name = "mve-cuckoo-j1"
    description = "MVE + cuckoo search with objective J1 (eq. 33): the paper's Tables 5-6"
    defaults = {**MVECuckoo.defaults, "objective": "J1"}


class MVECuckooW(MVECuckoo):
    """MVE + cuckoo search with J1W: J1 plus the wheelbase-consistency term (the rear wheel
    runs over the front wheel's road one wheelbase later). Not in the paper; see
    ``roadbench.estimation.objectives``."""

    name = "mve-cuckoo-w"
    description = ("MVE + cuckoo search with J1W (J1 + rear-follows-front consistency): "
                   "fixes J1's blind directions (common scale, tyre stiffness)")
    defaults = {**MVECuckoo.defaults, "objective": "J1W"}


class MVECuckooOneRoad(MVECuckooW):
    """``mve-cuckoo-w`` with both wheels on one road in its output too: its two MVE wheel
    tracks are fused into one road where both wheels passed it
    (:func:`roadbench.estimation.fusion.fuse_wheel_tracks`), so the constraint that J1W
    puts on the parameter search also shapes the profile. Same search, same cost."""

    name = "mve-cuckoo-oneroad"
    version = "1"
    description = ("mve-cuckoo-w, its two wheel tracks fused into one road one wheelbase "
                   "apart (the rear wheel on the front's road)")

    def estimate(self, task):
        from roadbench.estimation.fusion import fuse_wheel_tracks

        est = super().estimate(task)
        wheelbase = task.vehicle(est.parameters).wheelbase
        profile = fuse_wheel_tracks(est.profile, wheelbase / (task.speed * task.dt))
        return dataclasses.replace(est, profile=profile,
                                   info={**est.info, "fused_wheelbase_m": wheelbase})
