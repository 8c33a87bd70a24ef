"""``ml-wheelbase``: maximum likelihood under the wheelbase constraint, then the one-road
smoother at the estimate.

Both wheels run over one road, the rear one wheelbase after the front. The unknown
parameters, the road's ISO 8608 level and the pavement's loss are fitted by the debiased
Whittle likelihood of the whole record (:mod:`roadbench.estimation.whittle`: the
wheelbase delay an exact phase factor, the finite record's leakage exact in expectation,
analytic gradient, L-BFGS-B); the profile is then the posterior
mean of the one-road model at the estimate (:func:`roadbench.estimation.oneroad.
oneroad_smoother`, the oracle's smoother with the estimated vehicle and road level and
the stated noise). It uses only the task: the stated noise (``noise_pct`` and the grade's
floor), the stated offsets' std, the nominal vehicle and bounds, the initial-state prior
and the pavement's static compliance. Accelerometers alone (the ``phone`` grade) are
enough: it runs on every grade.
"""

from __future__ import annotations

import numpy as np

from roadbench.bench.estimator import Estimate, Estimator
from roadbench.physics.grades import SIMULATION_RATE_HZ

#: Lower end of the road's spectrum assumed by the smoother's prior (cycles/m): the
#: ISO 8608 band's lower limit (0.011 cycles/m, a 90 m wave), longer than the window.
N_MIN = 0.011


class MLWheelbase(Estimator):
    """Whittle maximum likelihood with the wheelbase constraint + the one-road smoother."""

    name = "ml-wheelbase"
    version = "1"
    description = ("maximum likelihood (Whittle) with the rear wheel on the front's road one "
                   "wheelbase later, then the one-road posterior-mean smoother; every grade")
    defaults = {"f_max": 40.0, "f_min": 0.5}

    def estimate(self, task) -> Estimate:
        from roadbench.estimation.oneroad import oneroad_smoother
        from roadbench.estimation.reconstruction import noise_std
        from roadbench.estimation.smoother import road_prior
        from roadbench.estimation.whittle import whittle_data, whittle_fit

        opts = {**self.defaults, **self.options}
        channels = list(task.channels)
        std = noise_std(task, channels)
        compliance = float(task.meta.get("pavement_compliance", 0.0))
        y_all = task.record[channels].to_numpy()
        sensor = task.meta.get("sensor") or {}
        # a decimating grade's anti-aliasing filter (scipy.signal.decimate's FIR, from the
        # simulation rate: sensors.measure_sensor) shapes the road's part of the spectrum
        gq = int(round(SIMULATION_RATE_HZ / float(sensor["rate_hz"]))) if sensor else 1
        data = whittle_data(y_all, 1.0 / task.dt, channels, task.speed, std,
                            f_min=float(opts["f_min"]), f_max=float(opts["f_max"]),
                            grade_decimation=gq, grade_fs=SIMULATION_RATE_HZ, n_min=N_MIN)
        fit = whittle_fit(task.nominal, tuple(task.unknowns), task.bounds, data, compliance)
        vehicle = task.vehicle(fit.values)
        prior = road_prior(fit.gd0, N_MIN)
        dx = task.speed * task.dt
        bias = task.meta.get("bias_std") or {}
        res = oneroad_smoother(
            vehicle=vehicle, y=task.y(channels), channels=channels, dt=task.dt,
            speed=task.speed, road_var=prior.variance, road_rho=float(np.exp(-prior.alpha * dx)),
            noise_std=std, bias_std=np.array([float(bias.get(c, 0.0)) for c in channels]),
            x0_mean=task.x0_mean, x0_cov=task.x0_cov, compliance=compliance)
        return Estimate(profile=res.profile, parameters=dict(fit.values), states=res.states,
                        info={"gd0": fit.gd0, "pavement_tau_s": fit.tau, "nll": fit.nll,
                              "iterations": fit.iterations, "evaluations": fit.evaluations,
                              "cg_iterations": res.iterations, "cg_residual": res.residual})
