"""``axle-displacement``: the road under each wheel from each axle's own equation of motion.

The axle ``i`` of the half car (front ``i = 1``, rear ``i = 2``) obeys

    m_i ẍ_wi + F_si + kt_i (x_wi - u_i) = 0,    F_si = ks_i δ_i + cs_i δ̇_i,

with ``δ_1 = x_w1 - (x_v + a1 θ)`` and ``δ_2 = x_w2 - (x_v - a2 θ)`` the suspension
deflections and ``u_i`` the road input under the tyre. Solved for the road:

    u_i = x_wi + (m_i ẍ_wi + F_si) / kt_i.

Every term is measured (``disp_front``/``disp_rear``, ``acc_front``/``acc_rear``,
``disp_body``, ``disp_pitch``) and the vehicle is the nominal one (with the known values),
so no filter and no optimisation is needed: a deliberately simple estimator, exact on
noise-free data with the true vehicle. Without the body displacements the suspension force
is left out (the road then carries the suspension's share as an error); without the axle
displacements they are the double integral of the axle accelerations, with the drift
removed by a high-pass at ``drift_hz`` (which also loses the road's longest wavelengths).

Measurement noise is white, and ``ẍ_wi`` and ``δ̇_i`` amplify it, so the result is
low-passed at ``cutoff_hz``: by default twice the vehicle's highest natural frequency (the
wheel hop); above it the axle hardly follows the road and noise dominates. Offline, the
filter is zero-phase over the whole record; online (:meth:`step`), it is causal and lags.
The parameters returned are the nominal values.
"""

from __future__ import annotations

from typing import Any

import numpy as np

import roadbench

__all__ = ["AxleDisplacement", "road_input", "suspension_force"]

_AXLE_DISP = ("disp_front", "disp_rear")
_AXLE_ACC = ("acc_front", "acc_rear")
_BODY = ("disp_body", "disp_pitch")


def _axle_arrays(vehicle: roadbench.HalfCar) -> dict[str, np.ndarray]:
    """Per-axle ``[front, rear]`` constants of the axle equation."""
    v = vehicle
    return {
        "m": np.array([v.m1, v.m2]), "kt": np.array([v.kt1, v.kt2]),
        "ks": np.array([v.ks1, v.ks2]), "cs": np.array([v.cs1, v.cs2]),
        "arm": np.array([v.a1, -v.a2]),  # body point above axle i: x_v + arm_i θ
    }


def suspension_force(defl: np.ndarray, rate: np.ndarray, vehicle: roadbench.HalfCar) -> np.ndarray:
    """``F_s = ks δ + cs δ̇`` per axle (N, 2) in N, from the deflection and its rate."""
    c = _axle_arrays(vehicle)
    return c["ks"] * defl + c["cs"] * rate


def road_input(
    xw: np.ndarray, acc: np.ndarray, force: np.ndarray | float, vehicle: roadbench.HalfCar
) -> np.ndarray:
    """``u = x_w + (m ẍ_w + F_s) / kt`` per axle (N, 2) in m."""
    c = _axle_arrays(vehicle)
    return xw + (c["m"] * acc + force) / c["kt"]


class AxleDisplacement(roadbench.Estimator):
    """Road = axle displacement corrected by the tyre deflection (see the module doc).

    Options: ``cutoff_hz`` (low-pass of the result; None = twice the vehicle's highest
    natural frequency), ``drift_hz`` (high-pass of the double integration, used only when
    the axle displacements are not measured).
    """

    name = "axle-displacement"
    version = "1"
    description = "example plugin: road = axle displacement + tyre deflection from the axle"
    #: the axle accelerations; the displacements are used when measured (the phone has none)
    requires = roadbench.Requirements(channels=_AXLE_ACC)

    def __init__(self, cutoff_hz: float | None = None, drift_hz: float = 0.1) -> None:
        super().__init__(cutoff_hz=cutoff_hz, drift_hz=drift_hz)
        self.cutoff_hz = cutoff_hz
        self.drift_hz = float(drift_hz)

    def _cutoff(self, vehicle: roadbench.HalfCar, dt: float) -> float:
        fc = self.cutoff_hz or 2.0 * float(vehicle.natural_frequencies()[-1])
        return min(float(fc), 0.45 / dt)  # below Nyquist

    # ------------------------------------------------------------------ offline
    def estimate(self, task: roadbench.Task) -> roadbench.Estimate:
        from scipy import signal
        from scipy.integrate import cumulative_trapezoid
        missing = [c for c in _AXLE_ACC if c not in task.channels]
        if missing:
            raise ValueError(f"axle-displacement needs the channel(s) {', '.join(missing)}")
        vehicle = task.vehicle()  # the known values, nominal for the unknowns
        rec, dt = task.record, task.dt
        acc = rec[list(_AXLE_ACC)].to_numpy()
        if all(c in task.channels for c in _AXLE_DISP):
            xw = rec[list(_AXLE_DISP)].to_numpy()
        else:
            hp = signal.butter(2, self.drift_hz, btype="high", fs=1.0 / dt, output="sos")
            vel = signal.sosfiltfilt(hp, cumulative_trapezoid(acc, dx=dt, axis=0, initial=0),
                                     axis=0)
            xw = signal.sosfiltfilt(hp, cumulative_trapezoid(vel, dx=dt, axis=0, initial=0),
                                    axis=0)
        lp = signal.butter(4, self._cutoff(vehicle, dt), fs=1.0 / dt, output="sos")

        def smooth(x: np.ndarray) -> np.ndarray:
            return signal.sosfiltfilt(lp, x, axis=0)

        force: np.ndarray | float = 0.0
        with_body = all(c in task.channels for c in _BODY)
        if with_body:
            arm = _axle_arrays(vehicle)["arm"]
            body = rec[["disp_body"]].to_numpy() + arm * rec[["disp_pitch"]].to_numpy()
            defl = smooth(xw - body)
            force = suspension_force(defl, np.gradient(defl, dt, axis=0), vehicle)
        u = road_input(smooth(xw), smooth(acc), force, vehicle)
        i0, i1 = task.window
        params = {p: float(getattr(task.nominal, p)) for p in task.unknowns}
        return roadbench.Estimate(
            profile=u[i0:i1], parameters=params,
            info={"cutoff_hz": self._cutoff(vehicle, dt), "suspension_force": with_body},
        )

    # ------------------------------------------------------------------ online
    def reset(self, task_info: dict[str, Any]) -> None:
        """Start an episode from the env's ``info["task"]`` (needs the axle displacements)."""
        from scipy import signal
        missing = [c for c in _AXLE_DISP + _AXLE_ACC if c not in task_info["channels"]]
        if missing:
            raise ValueError(f"online axle-displacement needs the channel(s) {missing}")
        values = dict(task_info["nominal"])
        values.update(task_info["known"])
        self._vehicle = roadbench.HalfCar.from_dict(values)
        self._dt = float(task_info["dt"])
        self._body = all(c in task_info["channels"] for c in _BODY)
        self._sos = signal.butter(2, self._cutoff(self._vehicle, self._dt), fs=1.0 / self._dt,
                                  output="sos")
        self._zi: dict[str, np.ndarray] = {}
        self._last_defl: np.ndarray | None = None

    def _causal(self, key: str, x: np.ndarray) -> np.ndarray:
        """Causal low-pass of ``x`` (n, 2), carrying the filter state across chunks."""
        from scipy import signal
        if key not in self._zi:  # start in steady state at the first sample
            self._zi[key] = signal.sosfilt_zi(self._sos)[:, :, None] * x[0][None, None, :]
        y, self._zi[key] = signal.sosfilt(self._sos, x, axis=0, zi=self._zi[key])
        return y

    def step(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        """The road estimate (chunk, 2) in m for one observation chunk."""
        xw = np.column_stack([observation[c] for c in _AXLE_DISP])
        acc = np.column_stack([observation[c] for c in _AXLE_ACC])
        force: np.ndarray | float = 0.0
        if self._body:
            arm = _axle_arrays(self._vehicle)["arm"]
            body = observation["disp_body"][:, None] + arm * observation["disp_pitch"][:, None]
            defl = self._causal("defl", xw - body)
            prev = defl[:1] if self._last_defl is None else self._last_defl
            self._last_defl = defl[-1:]
            force = suspension_force(defl, np.diff(defl, axis=0, prepend=prev) / self._dt,
                                     self._vehicle)
        return road_input(self._causal("xw", xw), self._causal("acc", acc), force, self._vehicle)
