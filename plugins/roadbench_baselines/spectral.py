"""``whittle-rts``: vehicle and road level by likelihood, profile by the RTS smoother.

The built-in for accelerations alone: it declares the ``phone`` grade (``requires``), the
grade no other built-in but ``ml-wheelbase`` and ``ekf-augmented`` serves; nothing in it
integrates an acceleration. Called directly it runs on any channel set, but on the four
quick-w3 scenarios whose grade also measures displacements it cost 9.6-38.7 CPU-s per
estimate against ``ml-wheelbase``'s 1.3-7.9 s, with a higher nRMSE on each (0.008-0.834
against 0.000-0.774; ``roadbench run --suite quick-w3 --estimator whittle-rts --estimator
ml-wheelbase``), so ``roadbench run`` does not schedule it on them.

1. **Parameters and road level**: the maximum of the debiased Whittle likelihood of all
   the task's channels (:func:`roadbench.estimation.spectral.whittle_fit`): the half car's
   response to one road, the rear wheel following the front one wheelbase later, an
   ISO 8608 road (waviness 2) of unknown level, the stated white noise of each channel.
   Channels above 200 Hz are first decimated (zero-phase FIR) to 200 Hz or less, their
   stated noise std scaled by ``1 / sqrt(q)`` (white noise, in band); the likelihood's band
   is 0.3-40 Hz (the fleet's body and wheel modes), so the accelerometers' offsets (DC)
   and the long waves they cannot see carry no weight.
2. **Profile**: the fixed-interval Kalman (RTS) smoother of that vehicle
   (:func:`roadbench.estimation.oracle_smoother`: the oracle's smoother, here with the
   *estimated* vehicle and level, the stated noise and offsets, a rigid road) with the
   road's first-order prior cut at 0.01 cycles/m (the lowest spatial frequency of
   roadbench's synthetic roads). The smoother's road states anchor what double
   integration would let drift: road waves longer than the accelerations resolve are
   returned at their prior mean, 0.
"""

from __future__ import annotations

import numpy as np

import roadbench

#: Sample rate (Hz) the likelihood works at, at most.
FIT_RATE_HZ = 200.0
#: Lowest spatial frequency of the smoother's road prior, cycles/m.
ROAD_N_MIN = 0.01


class WhittleRTS(roadbench.Estimator):
    """Whittle-likelihood vehicle and road level, RTS-smoothed profile; any channels."""

    name = "whittle-rts"
    version = "1"
    #: accelerations alone: the phone grade (see the module docstring)
    requires = roadbench.Requirements(sensors=("phone",))
    description = ("accelerometers alone (the phone grade): vehicle parameters and "
                   "road level by the debiased Whittle likelihood of one road under both "
                   "wheels, profile by the RTS smoother of that vehicle")

    def estimate(self, task: roadbench.Task) -> roadbench.Estimate:
        import scipy.signal  # here, not at import: `roadbench list` stays light

        from roadbench.estimation import noise_std, oracle_smoother, road_prior
        from roadbench.estimation.spectral import whittle_fit

        channels = list(task.channels)
        y = task.y(channels)
        std = noise_std(task, channels)
        envelope = float(task.meta.get("noise_reference", {}).get("envelope_base_m", 0.0))
        q = max(1, int(np.floor(1.0 / (task.dt * FIT_RATE_HZ))))
        y_fit = scipy.signal.decimate(y, q, ftype="fir", axis=0, zero_phase=True) if q > 1 else y
        fit = whittle_fit(task.vehicle(), task.unknowns, task.bounds,
                          channels, y_fit, task.dt * q, task.speed, std / np.sqrt(q),
                          envelope_base=envelope)
        vehicle = task.vehicle(fit.parameters)
        bias = task.meta.get("bias_std", {})
        profile, states, _ = oracle_smoother(
            vehicle, y, channels, task.dt, task.speed, road_prior(fit.gd0, ROAD_N_MIN),
            std, np.array([float(bias.get(c, 0.0)) for c in channels]),
            task.x0_mean, task.x0_cov)
        return roadbench.Estimate(profile=profile, parameters=fit.parameters, states=states)
