"""``roadbench assess`` on roadbench's own exports of drives over the measured profiles
(docs/assess.md).

Run: python docs/assess_study.py [--reference DIR] [--out DIR] [--only A,B]
     python docs/assess_study.py --tables DIR [DIR ...]   (the tables of earlier runs)

Every shipped measured profile (``roadbench profiles``) is driven by the paper's vehicle
and the fleet car at 10 and 25 m/s with unilateral tyre contact (wheels may leave the
road); the long road in four 140 m pieces, each patch laid in a flat road. Each drive
goes through the command line as a user's would: the road written as an x, z CSV and the
vehicle as TOML, ``roadbench simulate --profile ROAD --vehicle V --contact unilateral
--noise-pct 5 --seed 0 --export-csv DRIVE.csv --out DRIVE.npz`` (all eight channels), then
``roadbench assess DRIVE.csv --speed S --vehicle V --estimator mve-nominal`` (a refusal of
one of these is a false refusal; ``mve-nominal``: the vehicle is known, so the profile's
error is the method's, not the parameters'); the same file with accelerations in g,
displacements in mm and time in ms must be refused (exit code 2, one line). Lift-off
detected from the measurements is compared with the drive's true contact (in the .npz),
and the per-segment IRI that ``assess`` reports with the IRI of the true profile, by
``roadbench.condition.iri`` and by the external reference.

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

from roadbench.assess import liftoff, read_measurements, task_from_measurements
from roadbench.bench.running.scoring import combined_profile
from roadbench.condition.iri import iri, iri_segments
from roadbench.physics.drive import Drive
from roadbench.physics.fleet import FLEET
from roadbench.physics.measured import (
    MEASURED,
    lay_in_flat,
    measured_names,
    measured_profile,
    road_for_drive,
)

L = 140.0
SPEEDS = (10.0, 25.0)
VEHICLES = ("paper", "car")
SEGMENT = 10.0
#: Segments whose true IRI is below this (m/km) are flat: relative errors are not taken.
FLAT_IRI = 0.5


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


def roadbench_cli(argv: list[str]) -> tuple[int, str]:
    """``roadbench ARGV`` in this process: (exit code, what it wrote to stderr)."""
    import contextlib
    import io

    from roadbench.cli import main as cli_main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), \
            warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rc = cli_main(argv)
    return rc, err.getvalue()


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
    ap.add_argument("--only", default="",
                    help="only the drives whose label contains one of these (comma-separated)")
    ap.add_argument("--tables", nargs="+", default=None,
                    help="print the tables of the CSVs earlier runs wrote with --out")
    ap.add_argument("--no-profiles", action="store_true",
                    help="leave out the table of the shipped profiles' IRI")
    args = ap.parse_args()
    if args.tables:
        runs = pd.concat([pd.read_csv(Path(d) / "assess_runs.csv") for d in args.tables])
        seg = pd.concat([pd.read_csv(Path(d) / "assess_segments.csv") for d in args.tables])
        report(runs.reset_index(drop=True), seg.reset_index(drop=True),
               seg["iri_reference"].notna().any())
        return
    ref = reference_iri(args.reference)
    tmp = Path(tempfile.mkdtemp(prefix="assess_study_"))

    only = [o for o in args.only.split(",") if o]
    if not args.no_profiles:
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
        if only and not any(o in label for o in only):
            continue
        v = FLEET[veh].vehicle
        road_csv, veh_toml = tmp / "road.csv", tmp / "vehicle.toml"
        export, saved = tmp / "drive.csv", tmp / "drive.npz"
        road.to_csv(road_csv)
        veh_toml.write_text(v.to_toml())
        common = ["--speed", f"{speed:g}", "--vehicle", str(veh_toml)]
        rc, _ = roadbench_cli(["simulate", "--profile", str(road_csv), "--length", f"{L:g}",
                               "--contact", "unilateral", "--noise-pct", "5", "--seed", "0",
                               "--export-csv", str(export), "--out", str(saved), *common])
        if rc != 0:
            raise SystemExit(f"{label}: roadbench simulate failed ({rc})")
        d = Drive.load(saved)
        df = pd.read_csv(export)
        row = {"drive": label, "true_airborne_pct": 100 * d.liftoff_fraction}
        out = tmp / "assessed"
        rc, err = roadbench_cli(["assess", str(export), "--estimator", "mve-nominal",
                                 "--segment", f"{SEGMENT:g}", "--out", str(out), *common])
        row["accepted"] = rc == 0
        if rc != 0:
            row["refusal"] = err.strip()
        for kind, change in (("g", lambda f: f.assign(**{c: f[c] / 9.80665 for c in
                                                         ("acc_body", "acc_front",
                                                          "acc_rear")})),
                             ("mm", lambda f: f.assign(**{c: f[c] * 1000 for c in
                                                          ("disp_body", "disp_front",
                                                           "disp_rear")})),
                             ("ms", lambda f: f.assign(t=f["t"] * 1000))):
            bad = tmp / f"bad_{kind}.csv"
            change(df).to_csv(bad, index=False, float_format="%.10e")
            rc_bad, err_bad = roadbench_cli(["assess", str(bad), "--estimator", "mve-nominal",
                                             "--out", str(tmp / "bad"), *common])
            row[f"refused_{kind}"] = rc_bad == 2 and err_bad.count("\n") == 1
        if row["accepted"]:
            meas = read_measurements(export)
            det = liftoff(meas, v)
            air = d.airborne
            row["detected_airborne_pct"] = 100 * det.mean()
            row["missed_pct_of_true"] = (100 * (air & ~det).sum() / air.sum()
                                         if air.any() else 0.0)
            res = pd.read_csv(out / "iri_segments.csv")
            summary = pd.read_csv(out / "summary.csv").iloc[0]
            task = task_from_measurements(meas, v, speed)
            zt, dx = combined_profile(d.roughness, task)
            zt = zt - zt.mean()
            true = iri_segments(zt, dx, SEGMENT, x_start=float(task.x[0]))
            refs = ref(dx * np.arange(zt.size), zt, SEGMENT) if ref is not None else None
            # the segments where a wheel truly left the road: the road positions under a
            # wheel in flight, the front's at task.x, the rear's one wheelbase behind
            x_true = float(task.x[0]) + dx * np.arange(zt.size)
            air_x = ((np.interp(x_true, task.x, air[:, 0].astype(float)) > 0)
                     | (np.interp(x_true, task.x - v.wheelbase, air[:, 1].astype(float),
                                  left=0.0, right=0.0) > 0))
            for j, r in res.iterrows():
                inside = (x_true >= r["start_m"]) & (x_true < r["end_m"])
                segs.append({
                    "drive": label, "start_m": r["start_m"], "end_m": r["end_m"],
                    "iri_true": true["iri_m_per_km"].iloc[j],
                    "iri_reference": (refs[j] if refs is not None and j < refs.size
                                      else np.nan),
                    "iri_assessed": r["iri_m_per_km"],
                    "airborne_pct": r["airborne_pct"], "confidence": r["confidence"],
                    "truly_airborne": bool(air_x[inside].any()),
                })
            row["iri_true"], row["iri_assessed"] = iri(zt, dx), float(summary["iri_m_per_km"])
        rows.append(row)
        print(f"{label}: {row}", file=sys.stderr, flush=True)
        if args.out:  # after every drive: a run cut short keeps what it measured
            Path(args.out).mkdir(parents=True, exist_ok=True)
            pd.DataFrame(rows).to_csv(Path(args.out) / "assess_runs.csv", index=False)
            pd.DataFrame(segs).to_csv(Path(args.out) / "assess_segments.csv", index=False)
    report(pd.DataFrame(rows), pd.DataFrame(segs), ref is not None)


def report(runs: pd.DataFrame, seg: pd.DataFrame, has_reference: bool) -> None:
    """Print the tables of the drives ``runs`` and their segments ``seg``."""
    from roadbench.assess import LEAD_IN_M

    ref = True if has_reference else None
    seg = seg.copy()
    # the lead-in rule (segments from the record's start up to LEAD_IN_M at most low),
    # also for tables written before it
    early = (seg["start_m"] < LEAD_IN_M) & (seg["confidence"] == "high")
    seg.loc[early, "confidence"] = "low"
    # relative errors on rough segments only; flat ones (the flat road around a patch)
    # are reported by the IRI assessed there, m/km
    flat = seg["iri_reference"].fillna(seg["iri_true"]) < FLAT_IRI
    seg["error_pct"] = 100 * (seg["iri_assessed"] / seg["iri_true"] - 1)
    seg["error_ref_pct"] = 100 * (seg["iri_assessed"] / seg["iri_reference"] - 1)
    seg.loc[flat, ["error_pct", "error_ref_pct"]] = np.nan
    print(f"\n## Unit checks and lift-off on {len(runs)} exported drives\n")
    print(f"- exports accepted by `roadbench assess`: {int(runs['accepted'].sum())} of "
          f"{len(runs)}")
    for k in ("g", "mm", "ms"):
        print(f"- the same files in {k} refused (exit 2, one line): "
              f"{int(runs[f'refused_{k}'].sum())} of {len(runs)}")
    flew = seg["truly_airborne"]
    flagged = seg["confidence"] == "unreliable"
    print(f"- segments where a wheel truly left the road: {int(flew.sum())}, flagged "
          f"unreliable: {int((flew & flagged).sum())}; flagged without true lift-off: "
          f"{int((~flew & flagged).sum())} of {int((~flew).sum())}")
    print("\n| drive | wheels off the road, true (%) | detected (%) | true flight missed (%) "
          "| IRI true (m/km) | IRI assessed |")
    print("|---|---|---|---|---|---|")
    for _, r in runs.iterrows():
        print(f"| {r['drive']} | {r['true_airborne_pct']:.2f} | "
              f"{r.get('detected_airborne_pct', np.nan):.2f} | "
              f"{r.get('missed_pct_of_true', np.nan):.1f} | {r.get('iri_true', np.nan):.3f} | "
              f"{r.get('iri_assessed', np.nan):.3f} |")
    if ref is not None:
        dev = (seg["iri_true"] / seg["iri_reference"] - 1).abs()[~flat]
        print(f"\nroadbench.condition.iri against the reference on the {dev.notna().sum()} "
              f"true-profile segments with IRI >= {FLAT_IRI:g} m/km: max |difference| "
              f"{100 * dev.max():.2g} %, median {100 * dev.median():.2g} %")
    fl = seg[flat]
    if len(fl):
        print(f"\n{len(fl)} flat segments (true IRI < {FLAT_IRI:g} m/km, median "
              f"{fl['iri_true'].median():.3f}): IRI assessed median "
              f"{fl['iri_assessed'].median():.3f}, max {fl['iri_assessed'].max():.3f} m/km; "
              f"by confidence: " + ", ".join(
                  f"{c} {len(g)} (max {g['iri_assessed'].max():.3f})"
                  for c, g in fl.groupby("confidence")))
    col = "error_ref_pct" if ref is not None else "error_pct"
    print(f"\n## Per-segment IRI error by confidence (assessed against the IRI of the true "
          f"profile by {'the reference' if ref is not None else 'roadbench'})\n")
    print("| confidence | segments | median abs. error (%) | 90th percentile (%) | "
          "max (%) |")
    print("|---|---|---|---|---|")
    for c, g in seg[~flat].groupby("confidence"):
        e = g[col].abs()
        print(f"| {c} | {len(g)} | {e.median():.1f} | {e.quantile(0.9):.1f} | {e.max():.1f} |")
    print("\n## Per-segment IRI error by drive (high-confidence segments)\n")
    print("| drive | segments | IRI reference, median (m/km) | median abs. error (%) | "
          "max (%) |")
    print("|---|---|---|---|---|")
    for d, g in seg[(seg["confidence"] == "high") & ~flat].groupby("drive", sort=False):
        e = g[col].abs()
        print(f"| {d} | {len(g)} | {g['iri_reference'].median():.2f} | {e.median():.1f} | "
              f"{e.max():.1f} |")
    print("\n## Segments flagged or with lift-off\n")
    print("| drive | segment (m) | IRI true | reference | assessed | error (%) | "
          "airborne, detected (%) | confidence |")
    print("|---|---|---|---|---|---|---|---|")
    for _, r in seg[flagged | flew].iterrows():
        print(f"| {r['drive']} | {r['start_m']:.0f}-{r['end_m']:.0f} | {r['iri_true']:.2f} | "
              f"{r['iri_reference']:.2f} | {r['iri_assessed']:.2f} | {r[col]:+.0f} | "
              f"{r['airborne_pct']:.1f} | {r['confidence']} |")


if __name__ == "__main__":
    main()
