"""``ml-wheelbase``: maximum likelihood with the wheelbase constraint.

The reference is the truth of a drive the estimator's model describes exactly: the
simulator's own drive over a rigid road (bilateral contact, no pavement), noise-free. The
estimator must recover every unknown of the true (worn) vehicle from the nominal start.
"""

from __future__ import annotations

import numpy as np
import pytest

from roadbench.physics.pavement import Pavement
from roadbench.physics.road import RoadProfile
from roadbench.physics.sensors import measure
from roadbench.physics.simulator import simulate
from roadbench.physics.vehicle import PARAMETER_NAMES, STATE_NAMES
from roadbench.scenarios.scenario import Scenario
from roadbench.scenarios.task import PRIOR_STD, Task
from roadbench_baselines.ml_wheelbase import MLWheelbase


def rigid_noise_free_task(scenario_id: str, seed: int = 5) -> tuple[Task, dict[str, float]]:
    """The scenario's true vehicle, grade-free channels at its 2 kHz, driven without noise
    over a rigid road (its own class, ``seed``): a :class:`Task` and the true unknowns."""
    s = Scenario.coerce(scenario_id)
    veh = s.true_vehicle()
    profile = RoadProfile.iso8608(s.road_class, 148.0, 0.005, seed, x_start=-8.0)
    drive = simulate(profile, vehicle=veh, pavement=Pavement(L=140.0), speed=s.speed,
                     dt=s.dt, coupled=False)
    record = measure(drive, s.channels, 0.0, 0)
    record.attrs = {}
    idx = np.flatnonzero(drive.window(*s.window))
    i0, i1 = int(idx[0]), int(idx[-1]) + 1
    task = Task(
        scenario_id="rigid", dt=s.dt, speed=s.speed, channels=s.channels,
        measurements=record.iloc[i0:i1].reset_index(drop=True), record=record,
        window=(i0, i1), x=drive.x_wheel[i0:i1, 0].copy(), nominal=s.nominal_vehicle(),
        unknowns=s.unknowns, bounds=s.bounds(),
        known={p: getattr(veh, p) for p in PARAMETER_NAMES if p not in s.unknowns},
        x0_mean=drive.states[i0], x0_cov=np.diag(PRIOR_STD**2), noise_pct=0.0,
        meta={"state_names": STATE_NAMES, "pavement_compliance": 0.0})
    return task, {p: getattr(veh, p) for p in s.unknowns}


@pytest.mark.ci
@pytest.mark.parametrize("scenario_id", [
    "w2-A-v10-n0-u8-car-ideal-s0",  # a worn car, 10 m/s
    "w2-C-v25-n0-u8-suv-ideal-s2",  # 2.984 m at 12.5 mm a sample: a fractional delay
])
def test_recovers_the_true_vehicle_on_noise_free_data(scenario_id):
    task, truth = rigid_noise_free_task(scenario_id)
    est = MLWheelbase().estimate(task)
    err = {p: abs(est.parameters[p] / truth[p] - 1.0) for p in truth}
    # every unknown to 0.1 % (the acceptance figure); measured 0.035 % and 0.076 %
    assert max(err.values()) <= 1e-3, err
    # and the start was far: the nominal vehicle is off by several percent
    start = {p: abs(getattr(task.nominal, p) / truth[p] - 1.0) for p in truth}
    assert max(start.values()) > 0.03, start
    # a rigid road, noise-free: the stated noise is below the model's floor, and said so
    assert any(w.startswith("noise below the model error") for w in est.info["warnings"])
    assert not any(w.startswith("lift-off") for w in est.info["warnings"])


@pytest.mark.ci
def test_declares_lift_off(tmp_path):
    """A car on class C at 25 m/s lifts off (the simulator's unilateral contact: airborne
    on 0.4-0.5 % of the drive's samples); the estimate says so."""
    from roadbench.scenarios.cache import DriveCache
    from roadbench.scenarios.task import make_task

    task, truth = make_task("w2-C-v25-n0-u8-car-ideal-s0", DriveCache(tmp_path))
    assert truth.drive.airborne.any()
    est = MLWheelbase().estimate(task)
    assert any(w.startswith("lift-off") for w in est.info["warnings"]), est.info
    assert min(est.info["min_load_ratio"]) < 0.05
