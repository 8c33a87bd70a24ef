"""How often the exact posterior mean is beaten on its own model: the spread of one drive.

For each scenario id, the one-road model of the oracle (version 2: the scenario's vehicle,
channels, rate, speed, pavement compliance, AR(1) road prior, noise and offsets, the
task's initial-state prior) is taken as the world itself: ``--draws`` roads, initial
states, offsets and noise are drawn from that model's prior (seeds 0, 1, ...) and the data
from its linear map. There the posterior mean (:func:`roadbench.estimation.oneroad.
posterior_mean`) is the exact minimum-mean-square-error estimate. Beside it, the same
smoother with a wrong road variance (x 1/4 and x 4) and the zero profile. Each draw is
scored as the board scores (nRMSE of the mean-removed profiles under both wheels,
divided by the draw's own mean-removed RMS). Printed per scenario: the posterior mean's
median nRMSE, each competitor's mean squared error relative to the posterior mean's (at
least 1 in expectation) and the share of draws on which it is more than 5 % below the
posterior mean, as the board's ceiling count asks.

    python docs/ceiling_spread.py --draws 200 w3-A-v10-n5-u8-bmw320i-phone-s0 \\
        w3-A-v10-n5-u8-bmw320i-lab-s0

A study, not a test: the scenario's task and truth come from the drive cache (a missing
drive is simulated into it); nothing else is written.
"""

from __future__ import annotations

import argparse

import numpy as np

from roadbench.bench.running.oracle import oneroad_inputs
from roadbench.estimation import oneroad
from roadbench.scenarios import task as task_module
from roadbench.scenarios.cache import DriveCache
from roadbench.scenarios.scenario import Scenario

#: Competitors: name -> factor on the road prior's variance (None: the zero profile).
COMPETITORS = {"road variance x 1/4": 0.25, "road variance x 4": 4.0, "zero profile": None}


def board_nrmse(est: np.ndarray, true: np.ndarray) -> float:
    """The board's nRMSE (``roadbench.bench.running.scoring.score``) of ``est`` against
    ``true``, both (N, 2) m: the mean of the wheels' mean-removed RMS errors over the mean
    of their mean-removed RMS."""
    err = est - true
    err = err - err.mean(axis=0)
    t = true - true.mean(axis=0)
    return float(np.sqrt((err**2).mean(axis=0)).mean() / np.sqrt((t**2).mean(axis=0)).mean())


def ar1_draw(rng: np.random.Generator, n: int, rho: float, var: float) -> np.ndarray:
    """A stationary AR(1) sequence of ``n`` values, variance ``var``, lag-one ``rho``."""
    e = rng.standard_normal(n) * np.sqrt(var * (1.0 - rho**2))
    z = np.empty(n)
    z[0] = rng.standard_normal() * np.sqrt(var)
    for j in range(1, n):
        z[j] = rho * z[j - 1] + e[j]
    return z


def spread(sid: str, draws: int, cache: DriveCache) -> dict:
    """The posterior mean and its competitors on ``draws`` draws of ``sid``'s own model:
    ``{"median": median nRMSE of the posterior mean, name: (MSE ratio, share beaten)}``."""
    task, truth = task_module.make_task(Scenario.parse(sid), cache)
    kw = oneroad_inputs(task, truth)
    n = task.y().shape[0]
    model = oneroad.oneroad_model(kw["vehicle"], kw["channels"], kw["dt"], kw["speed"], n,
                                  kw["compliance"])
    noise, bias = np.asarray(kw["noise_std"]), np.asarray(kw["bias_std"])
    x0_mean, x0_cov = np.asarray(kw["x0_mean"], float), np.asarray(kw["x0_cov"], float)
    chol = np.linalg.cholesky(x0_cov)
    args = (kw["road_rho"], noise, bias, x0_mean, x0_cov)
    mmse, other = [], {name: [] for name in COMPETITORS}
    mse_m, mse_o = [], {name: [] for name in COMPETITORS}
    for seed in range(draws):
        rng = np.random.default_rng(seed)
        z = ar1_draw(rng, model.n_nodes, kw["road_rho"], kw["road_var"])
        v0 = x0_mean + chol @ rng.standard_normal(8)
        b = rng.standard_normal(bias.size) * bias
        y = model.apply(z, v0, b) + rng.standard_normal((n, bias.size)) * noise
        true = oneroad._rear_profile(model, z, None)
        est = oneroad.posterior_mean(model, y, kw["road_var"], *args, solver="auto").profile
        mmse.append(board_nrmse(est, true))
        mse_m.append(np.mean((est - true) ** 2))
        for name, factor in COMPETITORS.items():
            alt = (np.zeros_like(true) if factor is None else oneroad.posterior_mean(
                model, y, factor * kw["road_var"], *args, solver="auto").profile)
            other[name].append(board_nrmse(alt, true))
            mse_o[name].append(np.mean((alt - true) ** 2))
    mmse = np.asarray(mmse)
    out = {"median": float(np.median(mmse))}
    for name in COMPETITORS:
        beaten = float(np.mean(np.asarray(other[name]) < mmse / 1.05))
        out[name] = (float(np.mean(mse_o[name]) / np.mean(mse_m)), beaten)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="+", help="scenario ids")
    ap.add_argument("--draws", type=int, default=100, help="draws per scenario (default 100)")
    args = ap.parse_args()
    if args.draws < 2:
        ap.error("--draws must be at least 2")
    cache = DriveCache()
    names = list(COMPETITORS)
    print("| scenario | posterior mean: median nRMSE | "
          + " | ".join(f"{n}: MSE ratio, share > 5 % below" for n in names) + " |")
    print("|---|---|" + "---|" * len(names))
    for sid in args.scenarios:
        r = spread(sid, args.draws, cache)
        cells = " | ".join(f"{r[n][0]:.3g}, {r[n][1]:.0%}" for n in names)
        print(f"| `{sid}` | {r['median']:.3g} | {cells} |", flush=True)


if __name__ == "__main__":
    main()
