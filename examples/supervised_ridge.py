"""A supervised learner on RoadProfile-v1: ridge regression on centred measurement windows.

Trained with ``reveal_truth=True`` on the ``train`` pool, its ridge parameter chosen on the
``validation`` seeds, evaluated once on the held-out ``test`` seeds against the zeros
policy and the ``axle-displacement`` estimator (offline, zero-phase: the stronger form).
Needs only roadbench (numpy); see ``examples/requirements.txt``.

    python examples/supervised_ridge.py            # prints the table of README "Examples"

The model: the road under each wheel at sample ``i`` is a linear function of the normalised
channels at the ``2 LAGS + 1`` samples ``i + k STRIDE``, ``k = -LAGS … LAGS`` (a centred,
non-causal window: the learner is offline, like the zero-phase ``axle-displacement``), one
model per noise level (``info["task"]["noise_pct"]`` is public), fitted by ridge regression
on each episode's mean-free channels and truth (the metric is mean-free). The physics says
why this can work: the road is ``x_w + (m ẍ_w + F_s) / kt`` per axle, a linear combination
of measured channels and derivatives (which the lags provide); the window after ``i`` as
well as before lets the filter smooth the noise without a lag.

Offline through the env: each episode is played once with the zeros action to read the
whole record (and, in training, the revealed truth), then the predicted profile is played
back chunk by chunk; the v1 return and the env's ``estimate`` are of that second pass.
"""

from __future__ import annotations

import sys
import time

import numpy as np

import roadbench  # noqa: F401  (registers the envs)
from roadbench.env import ACTION_SCALE, LearnableRoadEnv, ScenarioPool
from roadbench.scenarios.cache import DriveCache

LAGS, STRIDE = 11, 3              # 23 samples, ±33 (±0.17 s) around each
RIDGES = (1e-4, 1e-3, 1e-2, 1e-1)  # relative ridge parameters tried on the validation split
CHUNK = 200
SUBSAMPLE = 4                     # every 4th training sample (neighbours are near-copies)
FIELDS = {"classes": ("A", "B", "C"), "speeds": (15.0, 25.0), "noise_pct": (0.0, 5.0, 10.0)}
TRAIN = ScenarioPool.split("train", **FIELDS)  # all 16 train seeds: 16 vehicles (u8)
VALID = ScenarioPool.split("validation", n_seeds=4, **FIELDS)
TEST = ScenarioPool.split("test", n_seeds=4, **FIELDS)


def features(y: np.ndarray) -> np.ndarray:
    """Centred lagged windows of the mean-free record ``y`` (n, m), zero-padded at both
    ends: (n, (2 LAGS + 1) m + 1)."""
    y = y - y.mean(axis=0)
    n, m = y.shape
    pad = LAGS * STRIDE
    yp = np.zeros((n + 2 * pad, m))
    yp[pad:pad + n] = y
    cols = [yp[pad + k * STRIDE: pad + k * STRIDE + n] for k in range(-LAGS, LAGS + 1)]
    return np.hstack(cols + [np.ones((n, 1))])


def read(env: LearnableRoadEnv, scenario):
    """Play ``scenario`` with the zeros action; returns the whole record (n, m), the true
    profile (n, 2) in m (None without ``reveal_truth``) and the noise level."""
    obs, info = env.reset(options={"scenario": scenario})
    noise = info["task"]["noise_pct"]
    ys, zs, done = [], [], False
    while not done:
        valid = obs["mask"] > 0
        ys.append(obs["y"].reshape(len(valid), -1)[valid])
        if env.reveal_truth:
            zs.append(info["truth"]["profile"][valid])
        obs, _, done, _, info = env.step(np.zeros((env.chunk, 2), np.float32))
    return np.vstack(ys).astype(float), (np.vstack(zs) if zs else None), noise


def play(env: LearnableRoadEnv, scenario, profile: np.ndarray) -> float:
    """Play ``profile`` (n, 2) in action units back chunk by chunk; returns the return."""
    env.reset(options={"scenario": scenario})
    ret, done, i = 0.0, False, 0
    while not done:
        a = np.zeros((env.chunk, 2), np.float32)
        part = profile[i:i + env.chunk]
        a[: len(part)] = part
        _, r, done, _, _ = env.step(np.clip(a, -1, 1))
        ret += r
        i += env.chunk
    return ret


def mean_free_mse(estimate: np.ndarray, truth: np.ndarray) -> float:
    """Mean-free MSE of both wheels in mm² (the leaderboard's error, before the nRMSE)."""
    e = estimate - truth
    return float(np.mean((e - e.mean(axis=0)) ** 2)) * 1e6


def fit(gram: dict, ridge: float) -> dict:
    """Per-noise weights from the accumulated normal equations, ridge relative to each
    feature's energy (the bias column unpenalised)."""
    weights = {}
    for noise, (A, B) in gram.items():
        d = np.diag(A).copy()
        d[-1] = 0.0
        weights[noise] = np.linalg.solve(A + ridge * np.diag(np.maximum(d, 1e-12)), B)
    return weights


def main() -> int:
    cache = DriveCache()
    t0 = time.perf_counter()
    env = LearnableRoadEnv(pool=TRAIN, chunk=CHUNK, reveal_truth=True, cache=cache)
    gram: dict[float, tuple[np.ndarray, np.ndarray]] = {}
    n_rows = 0
    for s in TRAIN.scenarios():
        y, z, noise = read(env, s)
        X = features(y)[::SUBSAMPLE]
        Z = (z - z.mean(axis=0))[::SUBSAMPLE] / ACTION_SCALE
        A, B = gram.get(noise, (0.0, 0.0))
        gram[noise] = (A + X.T @ X, B + X.T @ Z)
        n_rows += len(X)
    print(f"trained on {len(TRAIN.scenarios())} episodes, {n_rows} samples, "
          f"{(2 * LAGS + 1) * y.shape[1] + 1} features, {len(gram)} noise levels, "
          f"{time.perf_counter() - t0:.0f} s", file=sys.stderr)

    # the ridge parameter: the best mean mean-free MSE on the validation seeds
    val = [read(env, s) for s in VALID.scenarios()]
    scores = {}
    for ridge in RIDGES:
        W = fit(gram, ridge)
        scores[ridge] = np.mean([mean_free_mse(features(y) @ W[nz] * ACTION_SCALE, z)
                                 for y, z, nz in val])
        print(f"validation: ridge {ridge:g}, mean mean-free MSE {scores[ridge]:.4f} mm²",
              file=sys.stderr)
    ridge = min(scores, key=scores.get)
    W = fit(gram, ridge)
    print(f"chosen ridge {ridge:g}", file=sys.stderr)

    from roadbench.bench.running.plugins import get_estimator
    from roadbench.bench.running.scoring import score
    from roadbench.scenarios.task import make_task

    axle = get_estimator("axle-displacement").cls()
    test_env = LearnableRoadEnv(pool=TEST, chunk=CHUNK, cache=cache)
    rows = []
    for s in TEST.scenarios():
        y, _, noise = read(test_env, s)  # the test truth is not revealed
        r_ridge = play(test_env, s, features(y) @ W[noise])
        ridge_profile = test_env.estimate.copy()
        r_zero = play(test_env, s, np.zeros((len(y), 2)))
        task, truth = make_task(s, cache)
        est_axle = axle.estimate(task)
        mse = {name: mean_free_mse(prof, truth.profile) for name, prof in
               (("zeros", np.zeros_like(truth.profile)), ("ridge", ridge_profile),
                ("axle-displacement", est_axle.profile))}
        rows.append({"scenario": s.id, "noise_pct": noise, "ret_ridge": r_ridge,
                     "ret_zero": r_zero, "axle_nrmse": score(task, truth, est_axle)["nrmse"],
                     **mse})
    import pandas as pd

    df = pd.DataFrame(rows)
    out = {
        "held-out scenarios": len(df),
        "ridge parameter (chosen on validation)": f"{ridge:g}",
        "median mean-free MSE, mm²: zeros": df["zeros"].median(),
        "median mean-free MSE, mm²: axle-displacement": df["axle-displacement"].median(),
        "median mean-free MSE, mm²: ridge": df["ridge"].median(),
        "mean mean-free MSE, mm²: zeros": df["zeros"].mean(),
        "mean mean-free MSE, mm²: axle-displacement": df["axle-displacement"].mean(),
        "mean mean-free MSE, mm²: ridge": df["ridge"].mean(),
        "scenarios where ridge beats axle-displacement":
            int((df["ridge"] < df["axle-displacement"]).sum()),
        "mean v1 return (1 - S/Z): ridge": df["ret_ridge"].mean(),
        "mean v1 return: zeros": df["ret_zero"].mean(),
    }
    for k, v in out.items():
        print(f"| {k} | {v:.4g} |" if isinstance(v, float) else f"| {k} | {v} |")
    for noise, g in df.groupby("noise_pct"):
        print(f"| noise {noise:g} %: median / mean, axle-displacement | "
              f"{g['axle-displacement'].median():.4g} / {g['axle-displacement'].mean():.4g} |")
        print(f"| noise {noise:g} %: median / mean, ridge | "
              f"{g['ridge'].median():.4g} / {g['ridge'].mean():.4g} |")
    df.to_csv("examples/supervised_ridge_results.csv", index=False)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
