"""Compare the scores of the same suite run sequentially, on worker processes and on Dask.

    roadbench run --suite standard --estimator mve-nominal --estimator axle-displacement \
        --out runs/seq --jobs 1
    roadbench run --suite standard --estimator mve-nominal --estimator axle-displacement \
        --out runs/dask --jobs 4 --executor dask
    python docs/load_check.py runs/seq leaderboard/runs/standard-v1 runs/dask
"""

import sys

import numpy as np

from roadbench.bench.reporting.leaderboard import load_results

KEY = ["estimator", "scenario"]
COLS = ["rmse_m", "nrmse", "rmse_raw_m", "param_error_pct", "iri_true", "iri_est"]


def main(reference: str, *others: str) -> int:
    base = load_results(reference)
    names = set(base["estimator"])
    base = base.sort_values(KEY).reset_index(drop=True)
    ok = True
    for path in others:
        df = load_results(path)
        df = df[df["estimator"].isin(names)].sort_values(KEY).reset_index(drop=True)
        same = df[KEY].equals(base[KEY]) and np.array_equal(
            df[COLS].to_numpy(float), base[COLS].to_numpy(float), equal_nan=True)
        print(f"{path}: {len(df)} rows, {int((df['status'] != 'ok').sum())} failed, "
              f"identical to {reference}: {same}")
        ok &= same
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
