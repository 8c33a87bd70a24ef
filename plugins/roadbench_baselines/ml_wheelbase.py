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
enough: it runs on every grade (on ``phone`` far from the oracle: the road is poorly
determined by 100 Hz accelerations alone, and the estimate with it).

What it cannot serve it declares in ``info["warnings"]`` (the estimate is still
returned): wheel lift-off (the model's contact is bilateral; the estimate's own tyre load
falling below :data:`LIFT_OFF_LOAD_RATIO` of the static load on some sample means the
drive is at or past lift-off, where the parameters can be far off: 25 % measured on a
car on class C at 25 m/s), and stated noise below the model's error (the likelihood's
noise is floored at ``1e-3`` of each channel's RMS, :func:`roadbench.estimation.whittle.
whittle_data`): then model error, not noise, sets the accuracy. ``info["min_load_ratio"]``
holds the smallest tyre load over static, front and rear.
"""

from __future__ import annotations

import numpy as np

from roadbench.bench.estimator import Estimate, Estimator
from roadbench.physics.grades import SIMULATION_RATE_HZ

#: Lower end of the road's spectrum assumed by the smoother's prior (cycles/m): the
#: ISO 8608 band's lower limit (0.011 cycles/m, a 90 m wave), longer than the window.
N_MIN = 0.011
#: Smallest tyre load (over the static load) of the estimate's own response below which
#: the drive is declared at or past lift-off (a linear fit of a drive that lifts off
#: keeps its predicted load just above zero: 0.6 % of static measured on one).
LIFT_OFF_LOAD_RATIO = 0.05
#: The likelihood's noise floor (fraction of each channel's RMS): ``whittle_data``'s.
NOISE_FLOOR = 1e-3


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
                            grade_decimation=gq, grade_fs=SIMULATION_RATE_HZ, n_min=N_MIN,
                            floor=NOISE_FLOOR)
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
        kt = np.array([vehicle.kt1, vehicle.kt2])
        load = vehicle.static_axle_loads()
        # the tyre's load: static plus the (pavement-softened) tyre spring's compression
        ratio = 1.0 + (kt / (1.0 + kt * compliance)) * (res.profile - res.states[:, 6:8]) / load
        min_ratio = [float(v) for v in ratio.min(axis=0)]
        warnings = []
        if min(min_ratio) < LIFT_OFF_LOAD_RATIO:
            warnings.append(f"lift-off: the estimate's tyre load falls to {min(min_ratio):.1%} "
                            "of static; the model's bilateral contact does not hold")
        rms = np.sqrt(np.mean(y_all**2, axis=0))
        if np.all(np.asarray(std) < NOISE_FLOOR * rms):
            warnings.append("noise below the model error: the likelihood's noise is floored "
                            f"at {NOISE_FLOOR:g} of each channel's RMS")
        return Estimate(profile=res.profile, parameters=dict(fit.values), states=res.states,
                        info={"warnings": warnings, "min_load_ratio": min_ratio,
                              "gd0": fit.gd0, "pavement_tau_s": fit.tau, "nll": fit.nll,
                              "iterations": fit.iterations, "evaluations": fit.evaluations,
                              "cg_iterations": res.iterations, "cg_residual": res.residual})
