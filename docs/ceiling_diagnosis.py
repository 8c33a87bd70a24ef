"""Why the one-road oracle (version 2) is beaten on world 3: each of world 3's features
switched off in turn, on the same scenario (same road, vehicle, noise draws).

For every scenario id given, the drive is simulated as world 3 makes it and then again
with one feature off: the tyre envelope (the raw road under the tyre), unilateral contact
(bilateral: the wheel never leaves the road) and the pavement (rigid: the oracle's
compliance set to 0 too). Printed per variant: the oracle's and the reference's nRMSE
(the board's scoring), the share of the oracle's error power at wavelengths above 5 m,
the share of window samples with a wheel in the air, and the
ratio best / oracle, best being the reference or, given ``--public STORE``, the best
built-in of that store's rows on the world-3 drive itself. Each scenario is its own
road, so the figures are per scenario (a study, not a test).

    python docs/ceiling_diagnosis.py --public leaderboard/runs/standard-w3 \\
        w3-A-v10-n0-u8-escort-ideal-s0 w3-C-v25-n5-u8-vbitruck-lab-s1 ...
    python docs/ceiling_diagnosis.py --public leaderboard/runs/standard-w3 --tabulate
    python docs/ceiling_diagnosis.py --public leaderboard/runs/standard-w3 --contact

``--contact``: on every drive of the store (or of the ids given) with a wheel off the road,
the oracle's nRMSE without and with the true contact state
(:func:`roadbench.estimation.liftoff.liftoff_smoother`), whether its solve converged, and
the counts of scenarios where the best built-in is more than 5 % below each.

``--pavement``: on every scenario of the store (or the ids given), the oracle's nRMSE
(version 2) and with the pavement's moving-load response and the true contact state at
the samples (:func:`roadbench.estimation.pavement_response.pavement_smoother`), against
the best built-in, and the counts beaten by more than 5 % by lift-off and grade.
"""

from __future__ import annotations

import argparse
from unittest import mock

import numpy as np
import scipy.signal

from roadbench.bench.running.estimator import Estimate
from roadbench.bench.running.oracle import oneroad_inputs
from roadbench.bench.running.rows import reference_estimate
from roadbench.bench.running.scoring import score
from roadbench.estimation.oneroad import oneroad_smoother
from roadbench.physics.pavement import Pavement
from roadbench.physics.simulator import simulate
from roadbench.scenarios import task as task_module
from roadbench.scenarios.scenario import Scenario
from roadbench.scenarios.world import supported_options

#: variant -> (enveloped road, simulator options overriding world 3's, oracle compliance 0)
VARIANTS = {
    "world 3": (True, {}, False),
    "no envelope": (False, {}, False),
    "bilateral contact": (True, {"contact": "bilateral"}, False),
    "rigid pavement": (True, {"coupled": False}, True),
}

#: Wavelength (m) above which an error counts as long-wave (a 2nd-order Butterworth).
LONG_WAVE = 5.0

BUILT_INS = ("ml-wheelbase", "whittle-rts", "mve-cuckoo-w", "mve-cuckoo-oneroad", "mve-nominal",
             "axle-displacement", "ekf-augmented", "mve-cuckoo", "mve-pso", "mve-cuckoo-j1")


def variant_task(scenario_id: str, enveloped: bool, options: dict):
    """``make_task`` of the scenario with its drive simulated with ``options`` (and the raw
    road under the tyre when not ``enveloped``); not cached."""
    def simulate_variant(scenario: Scenario, cache=None):
        vehicle = scenario.true_vehicle()
        pavement = Pavement(L=scenario.length)
        profile = task_module.road_profile(scenario, vehicle, pavement, enveloped=enveloped)
        kw = supported_options(scenario.world) | options
        return vehicle, simulate(profile, vehicle=vehicle, pavement=pavement,
                                 speed=scenario.speed, dt=scenario.dt,
                                 n_modes=scenario.n_modes, tol=scenario.tol, **kw)

    with mock.patch.object(task_module, "simulate_scenario", simulate_variant):
        return task_module.make_task(Scenario.parse(scenario_id), None)


def oracle_nrmse(task, truth, rigid: bool) -> tuple[float, float]:
    """The oracle's (version 2) nRMSE, with a rigid road's zero compliance if ``rigid``,
    and the share of its error's power at wavelengths above :data:`LONG_WAVE` m."""
    kw = oneroad_inputs(task, truth) | ({"compliance": 0.0} if rigid else {})
    res = oneroad_smoother(y=task.y(), **kw)
    est = Estimate(profile=res.profile, parameters=dict(truth.parameters))
    err = np.asarray(res.profile) - truth.profile
    err = err - err.mean(axis=0)
    sos = scipy.signal.butter(2, 1.0 / LONG_WAVE, fs=1.0 / (task.speed * task.dt),
                              output="sos")
    long = scipy.signal.sosfiltfilt(sos, err, axis=0)
    return float(score(task, truth, est)["nrmse"]), float((long**2).sum() / (err**2).sum())


def reference_nrmse(task, truth) -> float:
    """The reference's nRMSE (NaN on a grade without displacements)."""
    if not {"disp_front", "disp_rear"} <= set(task.channels):
        return float("nan")
    return float(score(task, truth, reference_estimate(task, truth))["nrmse"])


def airborne_share(truth) -> float:
    """Share of the window's drive samples with a wheel off the road."""
    air = truth.drive.airborne
    if air is None:
        return 0.0
    i0, i1 = truth.window
    return float(np.any(np.reshape(air[i0:i1], (i1 - i0, -1)), axis=1).mean())


def best_public(store: str | None) -> dict[str, tuple[str, float]]:
    """``{scenario: (estimator, nrmse)}`` of the best built-in in ``store``'s ok rows."""
    if not store:
        return {}
    from roadbench.bench.reporting.leaderboard import load_results

    df = load_results(store)
    df = df[(df["status"] == "ok") & df["estimator"].isin(BUILT_INS)].dropna(subset=["nrmse"])
    best = df.loc[df.groupby("scenario")["nrmse"].idxmin()]
    return {r.scenario: (r.estimator, float(r.nrmse)) for r in best.itertuples()}


def tabulate(store: str) -> None:
    """The scenarios of ``store`` where the best built-in is more than 5 % below the oracle
    (nRMSE < oracle / 1.05, as docs/ceiling_figures.py counts), counted by sensor grade,
    noise and lift-off in the window (the drives from the drive cache, simulated when
    missing)."""
    import pandas as pd

    from roadbench.bench.reporting.leaderboard import load_results
    from roadbench.scenarios.cache import DriveCache

    df = load_results(store)
    df = df[df["status"] == "ok"]
    nr = df.pivot_table(index="scenario", columns="estimator", values="nrmse", aggfunc="last")
    others = nr[[c for c in nr.columns if c in BUILT_INS]].min(axis=1)
    beaten = others < nr["oracle"] / 1.05
    cache = DriveCache()
    rows = []
    for sid in nr.index:
        sc = Scenario.parse(sid)
        _, truth = task_module.make_task(sc, cache)
        rows.append({"grade": sc.sensor, "noise": f"{sc.noise_pct:g} %",
                     "lift-off": airborne_share(truth) > 0, "beaten": bool(beaten[sid])})
    t = pd.DataFrame(rows)
    print(f"{int(t['beaten'].sum())} of {len(t)} scenarios beaten by more than 5 %")
    table = t.groupby(["lift-off", "grade", "noise"])["beaten"].agg(["sum", "size"])
    print("| lift-off | grade | noise | beaten | scenarios |\n|---|---|---|---|---|")
    for (lift, grade, noise), (n, size) in table.iterrows():
        print(f"| {'yes' if lift else 'no'} | {grade} | {noise} | {n} | {size} |")


def contact(store: str, ids: list[str]) -> None:
    """The oracle without and with the contact state on the lift-off drives of ``ids``
    (default: every scenario of ``store``), against the store's best built-in: with the
    state at the task's samples (``oneroad_inputs(contact=True)``) and on the simulation
    steps (``liftoff_inputs``: on a decimating grade the model through its FIR)."""
    from roadbench.bench.reporting.leaderboard import load_results
    from roadbench.bench.running.oracle import liftoff_inputs, task_airborne
    from roadbench.estimation.liftoff import liftoff_smoother
    from roadbench.scenarios.cache import DriveCache

    best = best_public(store)
    df = load_results(store)
    ids = ids or sorted(df["scenario"].unique())
    cache = DriveCache()
    print("| scenario | airborne | oracle nRMSE | with the contact state at the samples | "
          "on the simulation steps | converged | best |")
    print("|---|---|---|---|---|---|---|")
    names = ("without", "at the samples", "on the steps")
    counts = dict.fromkeys(names, 0)
    n_drives = 0
    for sid in ids:
        task, truth = task_module.make_task(Scenario.parse(sid), cache)
        if task_airborne(task, truth) is None:
            continue
        runs = [(oneroad_smoother, oneroad_inputs(task, truth)),
                (liftoff_smoother, oneroad_inputs(task, truth, contact=True))]
        if truth.stride > 1:
            runs.append((liftoff_smoother, liftoff_inputs(task, truth)))
        nr, ok = [], True
        for smoother, kw in runs:
            res = smoother(y=task.y(), **kw)
            ok &= res.residual < 1e-9
            est = Estimate(profile=res.profile, parameters=dict(truth.parameters))
            nr.append(float(score(task, truth, est)["nrmse"]))
        if len(nr) == 2:  # one simulation step per sample: the same model
            nr.append(nr[1])
        b = best.get(sid, ("", float("nan")))[1]
        n_drives += 1
        for name, value in zip(names, nr, strict=True):
            counts[name] += b < value / 1.05
        print(f"| `{sid}` | {airborne_share(truth):.3f} | {nr[0]:.3g} | {nr[1]:.3g} | "
              f"{nr[2]:.3g} | {'yes' if ok else 'no'} | {b:.3g} |", flush=True)
    print(f"{n_drives} drives with a wheel off the road; a built-in > 5 % below the oracle "
          + ", ".join(f"{name} the contact state: {n}" if name == "without" else
                      f"with it {name}: {n}" for name, n in counts.items()))


def pavement(store: str, ids: list[str]) -> None:
    """The oracle (version 2) and the one-road posterior mean with the pavement's
    moving-load response and the contact state at the samples, on ``ids`` (default: every
    scenario of ``store``), against the store's best built-in."""
    import collections

    from roadbench.bench.reporting.leaderboard import load_results
    from roadbench.bench.running.oracle import pavement_inputs, task_airborne
    from roadbench.estimation.pavement_response import pavement_smoother
    from roadbench.scenarios.cache import DriveCache

    best = best_public(store)
    df = load_results(store)
    ids = ids or sorted(df["scenario"].unique())
    cache = DriveCache()
    counts: dict = collections.defaultdict(lambda: [0, 0, 0])
    print("| scenario | lift-off | oracle nRMSE | with the pavement's response | best |")
    print("|---|---|---|---|---|")
    for sid in ids:
        task, truth = task_module.make_task(Scenario.parse(sid), cache)
        lift = task_airborne(task, truth) is not None
        v2 = oracle_nrmse(task, truth, False)[0]
        res = pavement_smoother(y=task.y(), **pavement_inputs(task, truth, contact=lift))
        est = Estimate(profile=res.profile, parameters=dict(truth.parameters))
        new = float(score(task, truth, est)["nrmse"])
        b = best.get(sid, ("", float("nan")))[1]
        cell = counts[(lift, Scenario.parse(sid).sensor)]
        cell[0] += 1
        cell[1] += b < v2 / 1.05
        cell[2] += b < new / 1.05
        print(f"| `{sid}` | {'yes' if lift else 'no'} | {v2:.3g} | {new:.3g} | {b:.3g} |",
              flush=True)
    print("\n| lift-off | grade | scenarios | beaten: version 2 | with the pavement's response |")
    print("|---|---|---|---|---|")
    for (lift, grade), (n, old, new) in sorted(counts.items()):
        print(f"| {'yes' if lift else 'no'} | {grade} | {n} | {old} | {new} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="*", help="world-3 scenario ids")
    ap.add_argument("--public", metavar="STORE", help="a public results store of the ids")
    ap.add_argument("--tabulate", action="store_true",
                    help="count the beaten scenarios of --public by grade, noise, lift-off")
    ap.add_argument("--contact", action="store_true",
                    help="the oracle with and without the contact state on lift-off drives")
    ap.add_argument("--pavement", action="store_true",
                    help="the oracle with the pavement's moving-load response (and the "
                         "contact state)")
    args = ap.parse_args()
    if args.pavement:
        if not args.public:
            ap.error("--pavement needs --public STORE")
        pavement(args.public, args.scenarios)
        return
    if args.contact:
        if not args.public:
            ap.error("--contact needs --public STORE")
        contact(args.public, args.scenarios)
        return
    if args.tabulate:
        if not args.public:
            ap.error("--tabulate needs --public STORE")
        tabulate(args.public)
        return
    if not args.scenarios:
        ap.error("give scenario ids, or --tabulate")
    best = best_public(args.public)
    print("| scenario | variant | airborne | oracle nRMSE | oracle error > 5 m | "
          "reference nRMSE | best / oracle |")
    print("|---|---|---|---|---|---|---|")
    for sid in args.scenarios:
        for name, (enveloped, options, rigid) in VARIANTS.items():
            task, truth = variant_task(sid, enveloped, options)
            o, long = oracle_nrmse(task, truth, rigid)
            r = reference_nrmse(task, truth)
            cands = {"reference": r} if np.isfinite(r) else {}
            if name == "world 3" and sid in best:
                cands[best[sid][0]] = best[sid][1]
            who = min(cands, key=cands.get) if cands else ""
            ratio = f"{cands[who] / o:.3g} ({who})" if cands else ""
            print(f"| `{sid}` | {name} | {airborne_share(truth):.3f} | {o:.3g} | "
                  f"{long:.0%} | {r:.3g} | {ratio} |", flush=True)


if __name__ == "__main__":
    main()
