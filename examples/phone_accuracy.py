"""``whittle-rts`` beside the oracle on the ``phone`` scenarios of ``standard-w3``.

    python examples/phone_accuracy.py OUT.csv [--limit N]      # measure (resumes OUT.csv)
    python examples/phone_accuracy.py OUT.csv --table          # print the table

One row per (scenario, estimator): nRMSE of the profile, mean |parameter error| (%), IRI
error (%) and the wall time. Scenarios in a fixed order (``phone_ids``), so a run cut
short has measured a balanced part of the grid. The oracle is the trusted smoother with the
true vehicle, road spectrum and noise (``roadbench.bench.running.oracle``).
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import numpy as np
import pandas as pd

from roadbench import make_task
from roadbench.bench.running.oracle import oracle_estimate
from roadbench.bench.running.plugins import get_estimator
from roadbench.bench.running.scoring import score
from roadbench.scenarios.cache import DriveCache
from roadbench.scenarios.suites import suite_ids

ESTIMATORS = ("oracle", "whittle-rts")


def phone_ids() -> list[str]:
    """The phone scenarios of standard-w3, seed 0 first; within a seed, rounds of one
    scenario per (noise, speed, class) condition, the vehicle rotating."""
    from roadbench.scenarios.suites import STANDARD_W3_AXES as ax

    ids = [s for s in suite_ids("standard-w3") if "-phone-" in s]
    vehicles = list(ax["vehicle"])

    def key(sid: str) -> tuple[int, int, int]:
        f = sid.split("-")  # w3 C v n u vehicle sensor s
        combo = (ax["noise_pct"].index(int(f[3][1:])) * 4
                 + ax["speed"].index(int(f[2][1:])) * 2 + ax["road_class"].index(f[1]))
        return int(f[7][1:]), (vehicles.index(f[5]) - combo) % len(vehicles), combo

    return sorted(ids, key=key)


def measure(out: Path, cache: DriveCache, limit: int | None) -> None:
    done = set()
    if out.exists():
        done = {(r["scenario"], r["estimator"]) for r in csv.DictReader(out.open())}
    new = not out.exists()
    with out.open("a", newline="") as f:
        w = csv.writer(f)
        if new:
            w.writerow(["scenario", "estimator", "nrmse", "param_error_pct", "iri_error_pct",
                        "wall_s"])
        for sid in phone_ids()[:limit]:
            if all((sid, e) in done for e in ESTIMATORS):
                continue
            task, truth = make_task(sid, cache)
            for name in ESTIMATORS:
                if (sid, name) in done:
                    continue
                t0 = time.perf_counter()
                est = (oracle_estimate(task, truth) if name == "oracle"
                       else get_estimator(name).cls().estimate(task))
                s = score(task, truth, est)
                w.writerow([sid, name, s["nrmse"], s["param_error_pct"], s["iri_error_pct"],
                            round(time.perf_counter() - t0, 1)])
                f.flush()


def table(out: Path) -> None:
    df = pd.read_csv(out)
    both = df.groupby("scenario")["estimator"].nunique()
    df = df[df["scenario"].isin(both[both == len(ESTIMATORS)].index)]
    wide = df.pivot(index="scenario", columns="estimator")
    print(f"{wide.shape[0]} scenarios with both rows\n")
    print("| scenario | nRMSE whittle-rts | nRMSE oracle | IRI error whittle-rts (%) | "
          "IRI error oracle (%) | parameters whittle-rts (%) |")
    print("|---|---|---|---|---|---|")
    for sid in [s for s in phone_ids() if s in wide.index]:
        r = wide.loc[sid]
        print(f"| {sid} | {r[('nrmse', 'whittle-rts')]:.3f} | {r[('nrmse', 'oracle')]:.3f} | "
              f"{r[('iri_error_pct', 'whittle-rts')]:+.1f} | "
              f"{r[('iri_error_pct', 'oracle')]:+.1f} | "
              f"{r[('param_error_pct', 'whittle-rts')]:.1f} |")
    ratio = wide[("nrmse", "whittle-rts")] / wide[("nrmse", "oracle")]
    print(f"\nmedian nRMSE whittle-rts {wide[('nrmse', 'whittle-rts')].median():.3f}, oracle "
          f"{wide[('nrmse', 'oracle')].median():.3f}; ratio median {ratio.median():.3f}, max "
          f"{ratio.max():.3f}; median |IRI error| whittle-rts "
          f"{np.abs(wide[('iri_error_pct', 'whittle-rts')]).median():.1f} %, oracle "
          f"{np.abs(wide[('iri_error_pct', 'oracle')]).median():.1f} %; median parameter "
          f"error whittle-rts {wide[('param_error_pct', 'whittle-rts')].median():.1f} %")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("out", type=Path)
    ap.add_argument("--table", action="store_true")
    ap.add_argument("--limit", type=int, default=None)
    ap.add_argument("--cache", default=None, help="drive cache directory")
    args = ap.parse_args()
    if args.table:
        table(args.out)
        return
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        measure(args.out, DriveCache(args.cache or tmp), args.limit)


if __name__ == "__main__":
    main()
