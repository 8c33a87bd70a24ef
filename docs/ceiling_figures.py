"""The ceiling's figures (docs/ceiling.md) from a run with the one-road oracle.

    python docs/ceiling_figures.py RUN_DIR [BOARD_DIR] [--seeds 0,1]

RUN_DIR holds rows of ``oracle`` (version 2, the one-road posterior mean),
``ml-wheelbase`` and ``mve-cuckoo-w``; BOARD_DIR (default ``leaderboard/runs/standard``)
a store of the same ids with the other built-ins (and, world 2's, ``oracle`` version 1;
RUN_DIR itself where one store holds every row, as world 3's board does). On the
scenarios where the oracle and ``ml-wheelbase`` both have an ok row: each estimator's
median nRMSE over the oracle's, the share within 1.2x and 1.5x; the median mean parameter
error and the share within 0.5 % and 2 %; the median CPU seconds per estimate; the share
of scenarios on which each built-in (and the reference) is more than 5 % below the
oracle; the one-road oracle against the two-road one, noise-free and noisy apart.
``--seeds``: only the scenarios of those seeds.
"""

from __future__ import annotations

import sys

import numpy as np
import pandas as pd

from roadbench.bench.reporting.leaderboard import newest_per_place
from roadbench.bench.running.store import ResultsStore


def _ok(run_dir: str) -> pd.DataFrame:
    df = newest_per_place(ResultsStore(run_dir).frame())  # the board's row of each place
    df = df[df["status"] == "ok"]
    if "key_fingerprint" in df:
        df = df[df["key_fingerprint"].fillna("") == ""]  # public rows only
    return df


def _wide(df: pd.DataFrame, col: str) -> pd.DataFrame:
    return df.pivot_table(index="scenario", columns="estimator", values=col, aggfunc="first")


def main(argv: list[str]) -> int:
    seeds = None
    if "--seeds" in argv:
        i = argv.index("--seeds")
        try:
            seeds = {int(v) for v in argv[i + 1].split(",")}
        except (IndexError, ValueError):
            print("--seeds takes a comma-separated list of integers", file=sys.stderr)
            return 2
        argv = argv[:i] + argv[i + 2:]
    if not argv or len(argv) > 2:
        print("usage: python docs/ceiling_figures.py RUN_DIR [BOARD_DIR] [--seeds 0,1]",
              file=sys.stderr)
        return 2
    run = _ok(argv[0])
    board = _ok(argv[1] if len(argv) > 1 else "leaderboard/runs/standard")
    run = run[(run["estimator"] != "oracle") | (run["version"].astype(str) == "2")]
    nr, pe, cpu = _wide(run, "nrmse"), _wide(run, "param_error_pct"), _wide(run, "cpu_s")
    ids = nr.dropna(subset=["oracle", "ml-wheelbase"]).index
    if seeds is not None:
        ids = ids[[int(i.rsplit("-s", 1)[1]) in seeds for i in ids]]
    oracle = nr.loc[ids, "oracle"]
    noise_free = ids.str.contains("-n0-")
    print(f"{len(ids)} scenarios ({int(noise_free.sum())} noise-free); ids: "
          + " ".join(sorted(ids)))
    print(f"oracle (one road) median nRMSE {oracle.median():.5f}")
    print("\nestimator      median nRMSE  /oracle  <=1.2x  <=1.5x | param % median  <=0.5%"
          "  <=2%   max | CPU s median")
    for name in ("ml-wheelbase", "mve-cuckoo-w"):
        r = nr.loc[ids, name] / oracle
        p = pe.loc[ids, name]
        print(f"{name:14s} {nr.loc[ids, name].median():12.5f} {r.median():8.3f} "
              f"{np.mean(r <= 1.2):7.3f} {np.mean(r <= 1.5):7.3f} | {p.median():14.3f} "
              f"{np.mean(p <= 0.5):7.3f} {np.mean(p <= 2):5.3f} {p.max():5.1f} | "
              f"{cpu.loc[ids, name].median():.2f}")
    for label, mask in (("noise-free", noise_free), ("noisy", ~noise_free)):
        r = nr.loc[ids[mask], "ml-wheelbase"] / oracle[mask]
        print(f"  ml-wheelbase / oracle, {label}: median {r.median():.3f}, <=1.5x "
              f"{np.mean(r <= 1.5):.3f}, worst {r.max():.2f} ({r.idxmax()})")
    others = _wide(board[board["estimator"] != "oracle"], "nrmse").reindex(ids)
    rows = {n: nr.loc[ids, n] for n in ("ml-wheelbase", "mve-cuckoo-w")}
    rows |= {n: others[n] for n in others if n not in rows}
    print("\nbeats the one-road oracle by > 5 % (nRMSE < oracle / 1.05):")
    for name, v in rows.items():
        r = (v / oracle).dropna()
        below = r[r < 1 / 1.05]
        share = 100 * len(below) / max(len(r), 1)
        where = f"  [{', '.join(below.index)}]" if len(below) else ""
        print(f"  {name:18s} on {len(below):2d} of {len(r)} ({share:4.1f} %)"
              f"  lowest ratio {r.min():.3f}{where}")
    if "mve-cuckoo-w" in others:
        d = (nr.loc[ids, "mve-cuckoo-w"] / others["mve-cuckoo-w"] - 1).abs()
        print(f"  (this run's mve-cuckoo-w against BOARD_DIR's: largest relative difference "
              f"{d.max():.1e})")
    old = board[(board["estimator"] == "oracle") & (board["version"].astype(str) == "1")]
    if old.empty:  # BOARD_DIR holds no version-1 oracle (world 3's board): nothing to compare
        return 0
    v1 = _wide(old, "nrmse").reindex(ids)["oracle"]
    q = oracle / v1
    print("\none-road oracle / two-road oracle (version 1, BOARD_DIR):")
    for label, mask in (("all", np.ones(len(ids), bool)), ("noise-free", noise_free),
                        ("noisy", ~noise_free)):
        print(f"  {label:10s} median {q[mask].median():.3f}  share > 1.05: "
              f"{np.mean(q[mask] > 1.05):.3f}  worst {q[mask].max():.2f} ({q[mask].idxmax()})")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
