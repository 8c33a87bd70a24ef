"""Gymnasium environment ``roadbench/RoadProfile-v0``: estimate the road as you drive.

An episode is the drive over a scenario's identification window, ``chunk`` samples per
step. The observation is the measured channels of the chunk; the action is the
estimated roughness under the front and rear wheel for those samples (m); the reward is
minus the mean squared error of that action in mm². The public task is in ``info`` at
reset; the truth only if the env is made with ``reveal_truth=True`` (for training).

This is the raw, SI-unit environment (float64, metres in, m/s² out) that the online track
and ``roadbench.testing`` use; ``roadbench/RoadProfile-v1`` (:mod:`roadbench.env.learnable`)
is the normalised one for learners. Errors: ``step`` before ``reset`` or after the episode
ended raises ``RuntimeError``; an action of the wrong shape or with NaN raises
``ValueError``; values beyond ``ACTION_BOUND`` are clipped and counted in
``info["action_clipped"]``. ``info`` has fixed shapes on every step (``t`` always holds
``chunk`` times: past the last sample it continues the time grid by ``dt``; ``n_valid``
counts the real samples), so vector envs can stack it, and two steps from the same seed
and action give equal infos (``gymnasium.utils.env_checker.check_env``; NaN padding never
compares equal).

Random scenarios (``scenario=None``): each reset simulates a new drive (4–9 s on this
shared machine); the drives are kept in a memory LRU of ``memory_cache`` episodes and not
written to disk unless a :class:`DriveCache` is passed explicitly.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from roadbench.env.pools import TaskLRU
from roadbench.scenarios.cache import DriveCache
from roadbench.scenarios.scenario import Scenario
from roadbench.scenarios.task import Task, Truth, make_task

__all__ = ["RoadProfileEnv", "SCENARIO_DISTRIBUTION", "CHANNEL_BOUND", "ACTION_BOUND",
           "public_task_info", "check_action"]

#: Scenarios drawn by ``reset`` when the env has no fixed scenario (uniform over each).
SCENARIO_DISTRIBUTION: dict[str, tuple] = {
    "road_class": ("A", "B", "C"),
    "speed": (5.0, 10.0, 15.0, 20.0, 25.0),
    "noise_pct": (0.0, 5.0, 10.0),
    "n_unknowns": (5, 8),
    "seed": (0, 2**31 - 1),  # inclusive range of the scenario seed
}
#: Finite observation bounds per channel kind (values beyond are clipped, and counted in
#: ``info["clipped"]``): accelerations ±500 m/s² or rad/s², displacements ±1 m or rad.
CHANNEL_BOUND = {"acc": 500.0, "disp": 1.0}
#: Action bounds: roughness elevation ±1 m.
ACTION_BOUND = 1.0


class RoadProfileEnv(gym.Env):
    """Drive-by road profile estimation as a Gymnasium environment.

    Parameters: ``scenario`` (a :class:`Scenario` or id; None draws one from
    ``SCENARIO_DISTRIBUTION`` at every reset), ``chunk`` (samples per step; None = the
    whole window in one step, only with a fixed scenario), ``reveal_truth`` (put the
    true profile and parameters in ``info``), ``render_mode`` (``"rgb_array"``),
    ``cache`` (a :class:`DriveCache`, True for the default directory (fixed scenario
    only; random scenarios stay in memory), or None), ``memory_cache`` (episodes kept in
    memory, LRU).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        scenario: Scenario | str | None = None,
        chunk: int | None = None,
        reveal_truth: bool = False,
        render_mode: str | None = None,
        cache: DriveCache | bool | None = True,
        memory_cache: int = 8,
    ):
        self._fixed = Scenario.coerce(scenario) if scenario is not None else None
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        self.render_mode = render_mode
        self.reveal_truth = bool(reveal_truth)
        if cache is True:
            cache = DriveCache() if self._fixed is not None else None
        self.cache = cache or None
        self.memory = TaskLRU(memory_cache)
        self.action_clipped = 0
        self._done = False
        template = self._fixed or Scenario("A", 15.0, 0.0, 5, 0)
        if chunk is None:
            if self._fixed is None:
                raise ValueError("chunk=None (whole window) needs a fixed scenario")
            chunk = self._window_samples(self._fixed)
        if int(chunk) < 1:
            raise ValueError(f"chunk must be >= 1, got {chunk}")
        self.chunk = int(chunk)
        self.channels = template.channels
        from roadbench.physics.vehicle import CHANNELS

        self.observation_space = spaces.Dict({
            name: spaces.Box(
                -CHANNEL_BOUND[CHANNELS[name][0]], CHANNEL_BOUND[CHANNELS[name][0]],
                shape=(self.chunk,), dtype=np.float64,
            )
            for name in self.channels
        })
        self.action_space = spaces.Box(-ACTION_BOUND, ACTION_BOUND, shape=(self.chunk, 2),
                                       dtype=np.float64)
        self.task: Task | None = None
        self._truth: Truth | None = None
        self._pos = 0
        self._estimate: np.ndarray | None = None

    @staticmethod
    def _window_samples(s: Scenario) -> int:
        n = int(round(s.length / (s.speed * s.dt))) + 1
        x = s.speed * s.dt * np.arange(n)
        q = 1 if s.world == 1 else s.grade.decimation(1.0 / s.dt)  # world 2: sensor rate
        inside = (x >= s.window[0] - 1e-9) & (x < s.window[1] - 1e-9) & (np.arange(n) % q == 0)
        return int(np.count_nonzero(inside))

    # ------------------------------------------------------------------ gym API
    def _draw_scenario(self) -> Scenario:
        d, rng = SCENARIO_DISTRIBUTION, self.np_random
        lo, hi = d["seed"]
        return Scenario(
            str(rng.choice(d["road_class"])), float(rng.choice(d["speed"])),
            float(rng.choice(d["noise_pct"])), int(rng.choice(d["n_unknowns"])),
            int(rng.integers(lo, hi, endpoint=True)),
        )

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        scenario = (options or {}).get("scenario") or self._fixed or self._draw_scenario()
        scenario = Scenario.coerce(scenario)
        self.task, self._truth = self.memory.get_or_make(
            scenario, lambda: make_task(scenario, self.cache))
        self._pos = 0
        self._done = False
        self._estimate = np.full((self.task.n_samples, 2), np.nan)
        return self._get_obs(), self._get_info(reset=True)

    def step(self, action):
        if self.task is None:
            raise RuntimeError("call reset() before step()")
        if self._done:
            raise RuntimeError("the episode has ended (terminated); call reset() before step()")
        action, clipped = check_action(action, (self.chunk, 2), ACTION_BOUND)
        self.action_clipped += clipped
        i0, n_valid = self._pos, min(self.chunk, self.task.n_samples - self._pos)
        est = action[:n_valid]
        self._estimate[i0:i0 + n_valid] = est
        err = est - self._truth.profile[i0:i0 + n_valid]
        reward = -float(np.mean(err**2)) * 1e6  # mm²
        self._pos += n_valid
        terminated = self._pos >= self.task.n_samples
        self._done = terminated
        obs = self._get_obs() if not terminated else self._blank_obs()
        info = self._get_info(reset=False)
        info["n_valid"] = n_valid
        info["action_clipped"] = clipped
        return obs, reward, terminated, False, info

    def _slice(self) -> tuple[int, int]:
        i0 = self._pos
        return i0, min(i0 + self.chunk, self.task.n_samples)

    def _blank_obs(self) -> dict[str, np.ndarray]:
        return {c: np.zeros(self.chunk) for c in self.channels}

    def _get_obs(self) -> dict[str, np.ndarray]:
        i0, i1 = self._slice()
        obs = {}
        self._clipped = 0
        for c, space in self.observation_space.spaces.items():
            v = np.zeros(self.chunk)
            v[: i1 - i0] = self.task.measurements[c].to_numpy()[i0:i1]
            self._clipped += int(np.count_nonzero(np.abs(v) > space.high))
            obs[c] = np.clip(v, space.low, space.high)
        return obs

    def _get_info(self, reset: bool) -> dict[str, Any]:
        task = self.task
        i0, i1 = self._slice()
        info: dict[str, Any] = {
            "scenario_id": task.scenario_id,
            "t": _time_grid(task.measurements["t"].to_numpy(), task.dt, i0, self.chunk),
            "clipped": getattr(self, "_clipped", 0),
        }
        if reset:
            info["task"] = public_task_info(task)
            info["n_valid"] = i1 - i0
            info["action_clipped"] = 0
        if self.reveal_truth:
            info["truth"] = {
                "profile": _padded(self._truth.profile[i0:i1], self.chunk),
                "parameters": dict(self._truth.parameters),
            }
        return info

    def render(self):
        if self.render_mode != "rgb_array" or self.task is None:
            return None
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        fig, axes = plt.subplots(2, 1, figsize=(6.4, 4.8), sharex=True)
        FigureCanvasAgg(fig)
        n = max(self._pos, 1)
        x = self.task.x[:n]
        for c in ("acc_front", "acc_rear", "acc_body"):
            if c in self.task.measurements:
                axes[0].plot(x, self.task.measurements[c].to_numpy()[:n], lw=0.5, label=c)
        axes[0].set_ylabel("m/s²")
        axes[0].legend(fontsize=7, loc="upper right")
        axes[1].plot(x, self._estimate[:n, 0] * 1e3, lw=0.8, label="estimate, front")
        axes[1].plot(x, self._estimate[:n, 1] * 1e3, lw=0.8, label="estimate, rear")
        axes[1].set_ylabel("roughness (mm)")
        axes[1].set_xlabel("front wheel position (m)")
        axes[1].legend(fontsize=7, loc="upper right")
        axes[0].set_title(self.task.scenario_id, fontsize=9)
        fig.canvas.draw()
        img = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
        plt.close(fig)
        return img


def _time_grid(t: np.ndarray, dt: float, i0: int, n: int) -> np.ndarray:
    """The ``n`` times from sample ``i0`` on, s: the samples' own times, continued past the
    last one on the grid of step ``dt``."""
    k = np.arange(i0, i0 + n)
    last = len(t) - 1
    return np.where(k <= last, t[np.minimum(k, last)], t[last] + (k - last) * dt)


def _padded(a: np.ndarray, n: int) -> np.ndarray:
    """``a`` (k, ...) NaN-padded to ``n`` rows (a fixed shape for vector envs)."""
    out = np.full((n, *a.shape[1:]), np.nan)
    out[: len(a)] = a
    return out


def check_action(action: Any, shape: tuple[int, ...], bound: float) -> tuple[np.ndarray, int]:
    """``action`` as a float64 array of ``shape`` clipped to ``[-bound, bound]``, and how
    many values were clipped. Raises ``ValueError`` for a wrong shape, a non-numeric
    action or any NaN."""
    try:
        a = np.asarray(action, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"the action must be numeric, got {type(action).__name__}") from None
    if a.size != int(np.prod(shape)):
        raise ValueError(f"the action has shape {a.shape}, expected {shape}")
    a = a.reshape(shape)
    if np.isnan(a).any():
        raise ValueError(f"the action has {int(np.isnan(a).sum())} NaN value(s)")
    clipped = int(np.count_nonzero(np.abs(a) > bound))
    return np.clip(a, -bound, bound), clipped


def public_task_info(task: Task) -> dict[str, Any]:
    """The public task as a plain dict (what ``info["task"]`` carries at reset)."""
    return {
        "scenario_id": task.scenario_id,
        "dt": task.dt,
        "speed": task.speed,
        "channels": task.channels,
        "n_samples": task.n_samples,
        "nominal": task.nominal.as_dict(),
        "unknowns": task.unknowns,
        "bounds": dict(task.bounds),
        "known": dict(task.known),
        "x0_mean": task.x0_mean.copy(),
        "x0_cov": task.x0_cov.copy(),
        "noise_pct": task.noise_pct,
    }
