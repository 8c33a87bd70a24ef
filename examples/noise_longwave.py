"""World 3's noise rule, measured: does a long-wave road bias the parameters?

``mve-cuckoo-w`` at 10 m/s, 5 % noise, ideal sensor, on (1) a synthetic road with strong
long waves added (ISO 8608 class A plus waves of 20-150 m at 25 times class A's level
there), the stated noise n % of each channel's own RMS (world 2's rule); (2) the same
road and drive, n % of each channel's class-A reference RMS (world 3's rule,
``roadbench.physics.sensors.reference_rms``); (3) plain synthetic class A, world 3's rule.
Prints per run the mean |error| and the mean signed error of the eight parameters, %,
and how much the long waves inflate the displacement channels (their RMS over their
detrended, 0.5 Hz high-passed RMS, ``roadbench.physics.sensors.dynamic_rms``).

    python examples/noise_longwave.py [--seeds 0 1 2 3] [--vehicle paper]
    python examples/noise_longwave.py --road sorel-surveyed --seeds 0 1 2

``--road NAME`` drives a measured road of ``roadbench.physics.measured`` instead of the
synthetic long-wave one (a long road's seeds are its successive 148 m segments).

Every random draw is seeded (the scenario's streams; the long waves from
``SeedSequence([seed, 20, 150])``).
"""

from __future__ import annotations

import argparse
import tempfile

import numpy as np

import roadbench.scenarios.task as task_module
import roadbench.scenarios.world as world_module
from roadbench.physics.road import ISO8608_GD0, ISO8608_N0, RoadProfile
from roadbench.physics.sensors import dynamic_rms
from roadbench.scenarios.cache import DriveCache
from roadbench.scenarios.scenario import Scenario

LONG_MIN, LONG_MAX = 20.0, 150.0  # wavelengths of the added waves, m
LONG_LEVEL = 25.0  # their PSD over class A's G_d(n) = 16e-6 (n / 0.1)^-2 m^3


def long_waves(x: np.ndarray, seed: int) -> np.ndarray:
    """Waves of LONG_MIN..LONG_MAX m with PSD LONG_LEVEL x class A's, m (random phases)."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 20, 150]))
    span = LONG_MAX * 4
    n = np.arange(1, int(span / LONG_MIN) + 1) / span
    n = n[(n >= 1 / LONG_MAX) & (n <= 1 / LONG_MIN)]
    dn = 1 / span
    amp = np.sqrt(2 * LONG_LEVEL * ISO8608_GD0["A"] * (n / ISO8608_N0) ** -2 * dn)
    phase = rng.uniform(0, 2 * np.pi, n.size)
    return (amp[None, :] * np.sin(2 * np.pi * np.outer(x, n) + phase[None, :])).sum(axis=1)


def run(sid: str, long: bool, dynamic: bool, cache: DriveCache) -> dict:
    from roadbench_baselines.variants import MVECuckooW

    original_profile, original_dynamic = task_module.road_profile, world_module.reference_noise
    s = Scenario.parse(sid)

    def profile(scenario, vehicle=None, pavement=None, enveloped=True):
        p = original_profile(scenario, vehicle, pavement, enveloped)
        if not long:
            return p
        return RoadProfile(p.x, p.z + long_waves(p.x, scenario.seed), label=p.label + " + long")

    task_module.road_profile = profile
    world_module.reference_noise = lambda world: dynamic
    try:
        # the drive cache keys on the scenario: keep long-wave drives apart
        task, truth = task_module.make_task(s, cache if not long else DriveCache(
            cache.directory / "long"))
    finally:
        task_module.road_profile, world_module.reference_noise = original_profile, original_dynamic
    est = MVECuckooW().estimate(task)
    err = np.array([100 * (est.parameters[p] / v - 1) for p, v in truth.parameters.items()])
    disp = [c for c in ("disp_body", "disp_front") if c in task.channels]
    rec = task.record[disp].to_numpy()
    inflation = np.sqrt(np.mean(rec**2, axis=0)) / dynamic_rms(rec, task.dt)
    return {"mean_abs": float(np.mean(np.abs(err))), "mean_signed": float(np.mean(err)),
            "spread": float(np.std(err)), "inflation": inflation.round(1).tolist()}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    ap.add_argument("--vehicle", default="paper")
    ap.add_argument("--speed", default="10")
    ap.add_argument("--road", default="", help="a measured road instead of the synthetic one")
    ap.add_argument("--cases", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--cutoff", type=float, default=None,
                    help="the reference's high-pass, Hz (default NOISE_HIGHPASS_HZ)")
    ap.add_argument("--cache", default=None, help="a drive cache directory (default: temporary)")
    args = ap.parse_args()
    if args.cutoff is not None:
        import roadbench.physics.sensors as sensors

        sensors.NOISE_HIGHPASS_HZ = args.cutoff
    road = args.road or "A"
    cases = [(f"{args.road or 'long waves'}, n % of own RMS (world 2's rule)",
              not args.road, False, road),
             (f"{args.road or 'long waves'}, n % of class-A reference RMS (world 3's)",
              not args.road, True, road),
             ("class A, n % of class-A reference RMS (world 3's)", False, True, "A")]
    cases = [cases[i] for i in args.cases]
    with tempfile.TemporaryDirectory() as tmp:
        cache = DriveCache(args.cache or tmp)
        for label, long, dynamic, rd in cases:
            rows = []
            for seed in args.seeds:
                sid = f"w3-{rd}-v{args.speed}-n5-u8-{args.vehicle}-ideal-s{seed}"
                r = run(sid, long, dynamic, cache)
                rows.append(r)
                print(f"  {sid} {label}: mean |err| {r['mean_abs']:.2f} %, mean signed "
                      f"{r['mean_signed']:+.2f} %, spread {r['spread']:.2f} %, RMS / "
                      f"high-passed RMS of disp_body, disp_front {r['inflation']}", flush=True)
            m = np.mean([r["mean_abs"] for r in rows])
            sg = np.mean([r["mean_signed"] for r in rows])
            print(f"{label}: mean |err| {m:.2f} %, mean signed {sg:+.2f} % "
                  f"over seeds {args.seeds}", flush=True)


if __name__ == "__main__":
    main()
