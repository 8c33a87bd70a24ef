"""``mve-causal``: the online track's baseline, the MVE with the nominal vehicle run step by step.

The Gillijns–De Moor filter (``roadbench.estimation.mve_filter``) is causal already: its
input estimate at sample ``k`` uses ``y[0..k]`` only. Online, it is run over each
observation chunk from the prior carried over from the previous chunk (the state
``x_{k+1|k} = A x_{k|k} + G d_k`` and covariance ``P_{k+1|k}``, eq. 24), so the chunked run
equals one run over the whole window with the same noise covariance (tested). The only
difference from the offline ``mve-nominal``: the measurement-noise covariance ``R`` is set
from the first chunk's RMS (the stated noise level p %: std = p·RMS/√(1 + p²)), not from
the whole record, which an online estimator has not seen yet. Parameters: nominal.
"""

from __future__ import annotations

from typing import Any

import numpy as np

import roadbench
from roadbench.estimation import Q_DEFAULT, mve_filter
from roadbench.physics import discretize
from roadbench.scenarios import SET_I


class MVECausal(roadbench.Estimator):
    """MVE with the nominal vehicle, online (``reset``/``step``); parameters = nominal."""

    name = "mve-causal"
    version = "1"
    description = "online baseline: MVE with the nominal vehicle, chunk by chunk"
    #: the offline estimator it is compared with on the leaderboard's online track
    offline_counterpart = "mve-nominal"
    requires = roadbench.Requirements(channels=SET_I)  # the MVE reads measurement set I

    # ------------------------------------------------------------------ online
    def reset(self, task_info: dict[str, Any]) -> None:
        """Start an episode from the env's ``info["task"]`` (needs measurement set I)."""
        missing = [c for c in SET_I if c not in task_info["channels"]]
        if missing:
            raise ValueError(f"mve-causal needs the channel(s) {', '.join(missing)}")
        values = dict(task_info["nominal"])
        values.update(task_info["known"])
        vehicle = roadbench.HalfCar.from_dict(values)
        a, g = vehicle.state_space()
        self._A, self._G = discretize(a, g, float(task_info["dt"]), hold="zoh")
        self._C, self._H = vehicle.measurement(list(SET_I))
        self._Q = np.eye(8) * Q_DEFAULT
        self._R: np.ndarray | None = None
        self._p = float(task_info["noise_pct"]) / 100.0
        self._x = np.asarray(task_info["x0_mean"], float).copy()
        self._P = np.asarray(task_info["x0_cov"], float).copy()
        self._nominal = {p: float(task_info["nominal"][p]) for p in task_info["unknowns"]}

    def _noise(self, y: np.ndarray) -> np.ndarray:
        rms = np.sqrt(np.mean(y**2, axis=0))
        return np.diag(np.maximum(self._p * rms / np.sqrt(1 + self._p**2), 1e-6 * rms) ** 2)

    def step(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        """The road input estimate (chunk, 2) in m for one observation chunk."""
        y = np.column_stack([np.asarray(observation[c], float) for c in SET_I])
        if self._R is None:
            self._R = self._noise(y)
        res = mve_filter(self._A, self._G, self._C, self._H, self._Q, self._R, y, self._x,
                         self._P, store_cov=True)
        A, G = self._A, self._G
        self._x = A @ res.x_hat[-1] + G @ res.d_hat[-1]
        cross = A @ res.Pxd[-1] @ G.T
        P = A @ res.Px[-1] @ A.T + cross + cross.T + G @ res.Pd[-1] @ G.T + self._Q
        self._P = 0.5 * (P + P.T)
        return res.d_hat

    def online_parameters(self) -> dict[str, float]:
        """The parameter estimates of the episode: the nominal values."""
        return dict(self._nominal)

    # ------------------------------------------------------------------ offline
    def estimate(self, task: roadbench.Task) -> roadbench.Estimate:
        """The same filter over the whole window in one chunk (``R`` from the window)."""
        from roadbench.env import public_task_info

        self.reset(public_task_info(task))
        profile = self.step({c: task.measurements[c].to_numpy() for c in SET_I})
        return roadbench.Estimate(profile=profile, parameters=self.online_parameters())
