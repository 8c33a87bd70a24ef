"""``roadbench assess`` on roadbench's own exports of drives over the measured profiles
(docs/assess.md).

Run: python docs/assess_study.py [--reference DIR] [--out DIR]

Every shipped measured profile (``roadbench profiles``) is driven by the paper's vehicle
and the fleet car at 10 and 25 m/s with unilateral tyre contact (wheels may leave the
road); the long road in four 140 m pieces, each patch laid in a flat road. Each drive is
exported as ``roadbench simulate --export-csv`` does (all eight channels, 5 % noise,
seed 0) and read back by ``roadbench.assess.read_measurements`` (a refusal of one of these
is a false refusal); the same file with accelerations in g, displacements in mm and time
in ms must be refused. Lift-off detected from the measurements is compared with the
drive's true contact, and ``assess`` (``mve-nominal``: the vehicle is known, so the
profile's error is the method's, not the parameters') reports per-segment IRI against
the IRI of the true profile.

``--reference DIR``: the ``python/`` folder of a checkout of michalsorel/iri (MIT; not
part of roadbench): its ``iri()`` gives the external IRI reference of the true profiles.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from roadbench.assess import assess, liftoff, read_measurements, task_from_measurements
from roadbench.bench.scoring import combined_profile
from roadbench.condition.iri import iri, iri_segments
from roadbench.physics.fleet import FLEET
from roadbench.physics.measured import (
    MEASURED,
    lay_in_flat,
    measured_names,
    measured_profile,
    road_for_drive,
)
from roadbench.physics.pavement import Pavement
from roadbench.physics.sensors import measure
from roadbench.physics.simulator import simulate
from roadbench.physics.vehicle import CHANNELS

L = 140.0
SPEEDS = (10.0, 25.0)
VEHICLES = ("paper", "car")
SEGMENT = 10.0


def reference_iri(folder: str | None):
    """michalsorel/iri's ``iri(Y, segment, start, step, box_filter, method)`` or None."""
    if folder is None:
        return None
    np.in1d = np.isin  # noqa: NPY201 (removed in numpy 2; the reference still calls it)
    sys.path.insert(0, str(folder))
    argv, sys.argv = sys.argv, ["iri.py", "-", "-"]  # it parses its arguments on import
    try:
        import contextlib
        import io

        with contextlib.redirect_stdout(io.StringIO()):
            mod = importlib.import_module("iri")
    finally:
        sys.argv = argv

    def run(x, z, segment, box=True):
        import contextlib
        import io

        with contextlib.redirect_stdout(io.StringIO()):
            out, _ = mod.iri(np.column_stack([np.round(x, 6), z]), segment, -1, 0, box, 2)
        return out[:, 2]

    return run


def drives():
    """(label, profile name, vehicle name, speed, road) of every drive."""
    for name in measured_names():
        for veh in VEHICLES:
            wb = FLEET[veh].vehicle.wheelbase
            starts = (0.0, 135.0, 270.0, 400.0) if MEASURED[name].kind == "road" else (None,)
            for start in starts:
                road = road_for_drive(name, L, wb, start=start or 0.0)
                for speed in SPEEDS:
                    piece = "" if start is None else f"@{start:g}"
                    yield f"{name}{piece} {veh} {speed:g}", name, veh, speed, road


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--reference", default=None)
    ap.add_argument("--out", default=None, help="write the tables as CSV here")
    args = ap.parse_args()
    ref = reference_iri(args.reference)
    tmp = Path(tempfile.mkdtemp(prefix="assess_study_"))

    print("## IRI of the shipped profiles: roadbench against the reference\n")
    print("| profile | roadbench (m/km) | reference | difference | 25-sample average "
          "applied first, reference |")
    print("|---|---|---|---|---|")
    for name in measured_names():
        p = measured_profile(name)
        if p.length < 20:
            p = lay_in_flat(p, 50.0, 20.0)
            name = f"{name} (in 50 m of flat road)"
        ours = iri(p.z, p.dx)
        if ref is None:
            print(f"| {name} | {ours:.4f} | | | |")
            continue
        theirs = ref(p.x, p.z, round(p.length, 6))[0]
        k = max(1, int(round(0.25 / p.dx))) if p.dx < 1 / 6 else 1
        zf = np.convolve(p.z, np.ones(k) / k, mode="valid")
        xf = p.x[: zf.size]
        same = ref(xf - xf[0], zf, round(xf[-1] - xf[0], 6), box=False)[0]
        print(f"| {name} | {ours:.4f} | {theirs:.4f} | {100 * (ours / theirs - 1):+.2f} % "
              f"| {same:.4f} ({100 * (ours / same - 1):+.1e} %) |")

    rows, segs = [], []
    for label, _name, veh, speed, road in drives():
        v = FLEET[veh].vehicle
        d = simulate(road, vehicle=v, pavement=Pavement(L=L), speed=speed,
                     contact="unilateral")
        df = measure(d, list(CHANNELS), noise_pct=5.0, seed=0)
        path = tmp / "drive.csv"
        df.to_csv(path, index=False, float_format="%.10e")
        row = {"drive": label, "true_airborne_pct": 100 * d.liftoff_fraction}
        try:
            meas = read_measurements(path)
            row["accepted"] = True
        except ValueError as exc:
            row["accepted"], meas = False, None
            row["refusal"] = str(exc)
        refused = {}
        for kind, change in (("g", lambda f: f.assign(**{c: f[c] / 9.80665 for c in
                                                         ("acc_body", "acc_front",
                                                          "acc_rear")})),
                             ("mm", lambda f: f.assign(**{c: f[c] * 1000 for c in
                                                          ("disp_body", "disp_front",
                                                           "disp_rear")})),
                             ("ms", lambda f: f.assign(t=f["t"] * 1000))):
            bad = tmp / f"bad_{kind}.csv"
            change(df).to_csv(bad, index=False, float_format="%.10e")
            try:
                read_measurements(bad)
                refused[kind] = False
            except ValueError:
                refused[kind] = True
        row.update({f"refused_{k}": r for k, r in refused.items()})
        if meas is not None:
            det = liftoff(meas, v)
            air = d.airborne
            row["detected_airborne_pct"] = 100 * det.mean()
            row["missed_pct_of_true"] = (100 * (air & ~det).sum() / air.sum()
                                         if air.any() else 0.0)
            task = task_from_measurements(meas, v, speed)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = assess(task, "mve-nominal", segment=SEGMENT)
            zt, dx = combined_profile(d.roughness, task)
            zt = zt - zt.mean()
            true = iri_segments(zt, dx, SEGMENT, x_start=float(task.x[0]))
            refs = ref(dx * np.arange(zt.size), zt, SEGMENT) if ref is not None else None
            for j, r in res.segments.iterrows():
                segs.append({
                    "drive": label, "start_m": r["start_m"], "end_m": r["end_m"],
                    "iri_true": true["iri_m_per_km"].iloc[j],
                    "iri_reference": (refs[j] if refs is not None and j < refs.size
                                      else np.nan),
                    "iri_assessed": r["iri_m_per_km"],
                    "airborne_pct": r["airborne_pct"], "confidence": r["confidence"],
                })
            row["iri_true"], row["iri_assessed"] = iri(zt, dx), res.iri
        rows.append(row)
        print(f"{label}: {row}", file=sys.stderr, flush=True)

    runs = pd.DataFrame(rows)
    seg = pd.DataFrame(segs)
    seg["error_pct"] = 100 * (seg["iri_assessed"] / seg["iri_true"] - 1)
    if args.out:
        Path(args.out).mkdir(parents=True, exist_ok=True)
        runs.to_csv(Path(args.out) / "assess_runs.csv", index=False)
        seg.to_csv(Path(args.out) / "assess_segments.csv", index=False)
    print(f"\n## Unit checks and lift-off on {len(runs)} exported drives\n")
    print(f"- exports accepted: {int(runs['accepted'].sum())} of {len(runs)}")
    for k in ("g", "mm", "ms"):
        print(f"- the same files in {k} refused: {int(runs[f'refused_{k}'].sum())} of "
              f"{len(runs)}")
    print("\n| drive | wheels off the road, true (%) | detected (%) | true flight missed (%) "
          "| IRI true (m/km) | IRI assessed |")
    print("|---|---|---|---|---|---|")
    for _, r in runs.iterrows():
        print(f"| {r['drive']} | {r['true_airborne_pct']:.2f} | "
              f"{r.get('detected_airborne_pct', np.nan):.2f} | "
              f"{r.get('missed_pct_of_true', np.nan):.1f} | {r.get('iri_true', np.nan):.3f} | "
              f"{r.get('iri_assessed', np.nan):.3f} |")
    print("\n## Per-segment IRI error by confidence\n")
    print("| confidence | segments | median abs. error (%) | 90th percentile (%) | "
          "max (%) |")
    print("|---|---|---|---|---|")
    for c, g in seg.groupby("confidence"):
        e = g["error_pct"].abs()
        print(f"| {c} | {len(g)} | {e.median():.1f} | {e.quantile(0.9):.1f} | {e.max():.1f} |")
    if ref is not None:
        dev = (seg["iri_true"] / seg["iri_reference"] - 1).abs()
        print(f"\nroadbench.condition.iri against the reference on the {dev.notna().sum()} "
              f"true-profile segments: max |difference| {100 * dev.max():.2f} %, median "
              f"{100 * dev.median():.3f} %")
    print("\n## Segments with lift-off\n")
    print("| drive | segment (m) | IRI true | reference | assessed | error (%) | "
          "airborne (%) |")
    print("|---|---|---|---|---|---|---|")
    for _, r in seg[seg["confidence"] == "unreliable"].iterrows():
        print(f"| {r['drive']} | {r['start_m']:.0f}-{r['end_m']:.0f} | {r['iri_true']:.2f} | "
              f"{r['iri_reference']:.2f} | {r['iri_assessed']:.2f} | {r['error_pct']:+.0f} | "
              f"{r['airborne_pct']:.1f} |")


if __name__ == "__main__":
    main()
