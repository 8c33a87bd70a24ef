"""An RL agent on RoadProfile-v1: stable-baselines3 PPO, evaluated on held-out seeds.

    pip install -r examples/requirements.txt
    python examples/rl_ppo.py --minutes 30        # writes examples/rl_ppo_curve.{csv,png}

The agent sees ``chunk`` samples of the eight normalised channels (and ``history`` samples
before them) and answers the road under both wheels for those samples (``RoadProfile-v1``).
Its return is ``1 − S/Z``: 0 for the zeros policy, 1 for the truth, so "halving the zeros
policy's error" is a return of 0.5. ``gamma = 0``: a chunk's action decides that chunk's
reward (the later rewards depend on it only through the running mean the metric removes),
so each step is a contextual bandit problem.

The configuration that meets the target here (issue 18): ``chunk`` 1 and ``history`` 0 (a
2-number action from 9 observed numbers: the 8 channels and the mask), a *linear* Gaussian
policy (``net_arch=[]``: the mean is a learned affine map of the observation, its weights
start near 0 as SB3 initialises them), a small exploration noise (``log_std_init``
−3.5: std 0.03 in action units, i.e. 3 mm, the size of the roads; the default 0 would be
100 mm of noise on a few-mm signal) and 8 environments. Nothing of the answer is built in:
no estimator's output, no truth, no hand-set weight; the policy learns from the reward.

The learning curve is the mean deterministic return on the validation seeds (all their
episodes played in lock-step, one batched ``predict`` per sample); the final figures are
on the test seeds, next to ``axle-displacement`` (offline, its profile fed through the same
env) and the zeros policy. ``--no-test`` stops after the validation curve (for tuning).
"""

from __future__ import annotations

import argparse
import os
import time
import warnings

import numpy as np

import roadbench  # noqa: F401  (registers the envs)
from roadbench.env import ACTION_SCALE, LearnableRoadEnv, ScenarioPool
from roadbench.scenarios.cache import DriveCache

FIELDS = {"classes": ("A", "B", "C"), "speeds": (25.0,), "noise_pct": (0.0, 5.0, 10.0)}
TRAIN = ScenarioPool.split("train", **FIELDS)          # 16 seeds: 16 vehicles (u8), 144
VALID = ScenarioPool.split("validation", n_seeds=2, **FIELDS)   # 18 scenarios
TEST = ScenarioPool.split("test", n_seeds=4, **FIELDS)          # 36 scenarios


def make_env(pool: ScenarioPool, cache: DriveCache, chunk: int, history: int) -> LearnableRoadEnv:
    return LearnableRoadEnv(pool=pool, chunk=chunk, history=history, cache=cache)


def play(env: LearnableRoadEnv, scenario, act) -> float:
    """Return of one episode on ``scenario`` with ``act(obs) -> action``."""
    obs, _ = env.reset(options={"scenario": scenario})
    ret, done = 0.0, False
    while not done:
        obs, r, done, _, _ = env.step(act(obs))
        ret += r
    return ret


def play_batch(envs: list[LearnableRoadEnv], scenarios, predict) -> np.ndarray:
    """Returns of ``scenarios`` played in lock-step, one env each, with one batched
    ``predict(obs_dict_of_stacked_arrays) -> actions`` per step (the deterministic policy)."""
    obs = [env.reset(options={"scenario": s})[0] for env, s in zip(envs, scenarios, strict=True)]
    ret = np.zeros(len(envs))
    live = list(range(len(envs)))
    while live:
        batch = {k: np.stack([obs[i][k] for i in live]) for k in obs[live[0]]}
        actions = predict(batch)
        still = []
        for a, i in zip(actions, live, strict=True):
            obs[i], r, done, _, _ = envs[i].step(a)
            ret[i] += r
            if not done:
                still.append(i)
        live = still
    return ret


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=30.0,
                    help="wall-time budget of the training (evaluations included)")
    ap.add_argument("--eval-every", type=int, default=500_000, help="steps between evaluations")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--chunk", type=int, default=1)
    ap.add_argument("--history", type=int, default=0)
    ap.add_argument("--n-envs", type=int, default=8)
    ap.add_argument("--n-steps", type=int, default=256, help="rollout steps per env")
    ap.add_argument("--batch-size", type=int, default=512)
    ap.add_argument("--n-epochs", type=int, default=5)
    ap.add_argument("--lr", type=float, default=3e-3,
                    help="initial learning rate, decayed linearly in wall time to 0 at --minutes")
    ap.add_argument("--log-std-init", type=float, default=-3.5)
    ap.add_argument("--net-arch", type=str, default="", help="hidden sizes, e.g. '64,64'")
    ap.add_argument("--no-test", action="store_true", help="validation curve only (tuning)")
    ap.add_argument("--out", default="examples/rl_ppo_curve", help="curve file stem")
    args = ap.parse_args()

    import gymnasium
    import torch
    from gymnasium.utils.env_checker import check_env as gym_check_env
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_checker import check_env
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv

    torch.set_num_threads(1)
    cache = DriveCache()
    for s in TRAIN.scenarios() + VALID.scenarios() + TEST.scenarios():
        roadbench.make_task(s, cache)  # simulate the pools' drives once (disk cache)

    def env_of(pool):
        return make_env(pool, cache, args.chunk, args.history)

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env_of(TRAIN))
        n_sb3 = len(caught)
        gym_check_env(gymnasium.make("roadbench/RoadProfile-v1", pool=TRAIN, chunk=args.chunk,
                                     history=args.history, cache=cache).unwrapped)
    print(f"SB3 check_env: {n_sb3} warning(s); Gymnasium check_env: "
          f"{len(caught) - n_sb3} warning(s)", [str(w.message) for w in caught], flush=True)

    venv = make_vec_env(lambda: env_of(TRAIN), n_envs=args.n_envs, seed=args.seed,
                        vec_env_cls=DummyVecEnv)
    t_start = time.perf_counter()

    def learning_rate(_progress_remaining: float) -> float:  # SB3 calls it once per update
        return args.lr * max(0.0, 1.0 - (time.perf_counter() - t_start) / (60 * args.minutes))

    arch = [int(x) for x in args.net_arch.split(",") if x.strip()]
    model = PPO("MultiInputPolicy", venv, n_steps=args.n_steps, batch_size=args.batch_size,
                n_epochs=args.n_epochs, learning_rate=learning_rate, gamma=0.0, gae_lambda=1.0,
                ent_coef=0.0, policy_kwargs={"net_arch": arch, "log_std_init": args.log_std_init},
                seed=args.seed, verbose=0, device="cpu")
    val_envs = [env_of(VALID) for _ in VALID.scenarios()]
    curve: list[tuple[int, float, float, float]] = []

    def predict(batch):
        return model.predict(batch, deterministic=True)[0]

    def evaluate() -> float:
        return float(np.mean(play_batch(val_envs, VALID.scenarios(), predict)))

    def record():
        ret = evaluate()
        el = time.perf_counter() - t_start
        std = float(torch.exp(model.policy.log_std.detach()).mean())
        curve.append((model.num_timesteps, el, ret, std))
        print(f"steps {model.num_timesteps:>8}  {el / 60:5.1f} min  validation return "
              f"{ret:+.3f}  policy std {std:.4f}  load {os.getloadavg()[0]:.1f}", flush=True)

    class Curve(BaseCallback):
        def __init__(self):
            super().__init__()
            self.next = 0

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next:
                self.next += args.eval_every
                record()
            return time.perf_counter() - t_start < 60 * args.minutes

    model.learn(total_timesteps=10**10, callback=Curve())
    if curve[-1][0] != model.num_timesteps:
        record()
    print(f"| training | {model.num_timesteps} steps, {curve[-1][1] / 60:.1f} min, "
          f"{model.num_timesteps / curve[-1][1]:.0f} steps/s, load {os.getloadavg()} |")
    c = np.array(curve)
    np.savetxt(f"{args.out}.csv", c, delimiter=",",
               header="steps,seconds,validation_return,policy_std", comments="")
    if args.no_test:
        return 0

    # held-out test seeds: PPO, zeros, axle-displacement through the same env
    from roadbench.bench.running.plugins import get_estimator

    axle = get_estimator("axle-displacement").cls()
    test_envs = [env_of(TEST) for _ in TEST.scenarios()]
    r_ppo = play_batch(test_envs, TEST.scenarios(), predict)
    test_env = test_envs[0]
    rows = []
    for s, rp in zip(TEST.scenarios(), r_ppo, strict=True):
        task, _ = roadbench.make_task(s, cache)
        prof = axle.estimate(task).profile / ACTION_SCALE

        def replay(o, prof=prof):
            a = np.zeros((args.chunk, 2), np.float32)
            part = prof[test_env._pos:test_env._pos + args.chunk]
            a[: len(part)] = part
            return a
        rows.append((s.id, rp, play(test_env, s, replay),
                     play(test_env, s, lambda o: np.zeros((args.chunk, 2), np.float32))))
    ppo, ax, zero = (np.mean([r[i] for r in rows]) for i in (1, 2, 3))
    print(f"| held-out scenarios | {len(rows)} |")
    print(f"| mean test return: PPO | {ppo:.3f} (median {np.median(r_ppo):.3f}, "
          f"min {np.min(r_ppo):.3f}) |")
    print(f"| mean test return: axle-displacement | {ax:.3f} |")
    print(f"| mean test return: zeros | {zero:.3f} |")
    print(f"| PPO's error relative to the zeros policy's | {100 * (1 - ppo):.0f} % |")
    with open(f"{args.out}_test.csv", "w") as f:
        f.write("scenario,ret_ppo,ret_axle,ret_zeros\n")
        f.writelines(f"{r[0]},{r[1]:.6f},{r[2]:.6f},{r[3]:.6f}\n" for r in rows)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax1 = plt.subplots(figsize=(6, 3.5))
    ax1.plot(c[:, 0], c[:, 2], "o-", label="PPO (validation seeds)")
    ax1.axhline(0, color="k", lw=0.8, label="zeros policy")
    ax1.axhline(0.5, color="g", ls="--", lw=0.8, label="half the zeros' error")
    ax1.axhline(ax, color="r", ls=":", lw=1, label="axle-displacement (test seeds)")
    ax1.axhline(ppo, color="C0", ls="-.", lw=1, label=f"PPO, final (test seeds): {ppo:.3f}")
    ax1.set_xlabel("training steps")
    ax1.set_ylabel("return 1 − S/Z")
    ax1.set_ylim(min(-0.2, float(np.min(c[:, 2])) - 0.05), 1.05)
    ax1.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(f"{args.out}.png", dpi=110)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
