"""The online track: estimators scored causally, one observation chunk at a time.

An online estimator implements :meth:`~roadbench.bench.running.estimator.Estimator.reset` (the
env's ``info["task"]``) and :meth:`~roadbench.bench.running.estimator.Estimator.step` (one
``RoadProfile-v0`` observation chunk in, the road under both wheels for that chunk out,
m). :func:`causal_estimate` feeds a task's window to it exactly as ``RoadProfile-v0``
does (chunk ``k`` holds samples ``[k·chunk, (k+1)·chunk)``, the last one zero-padded) and
keeps the valid part of every answer: sample ``i``'s estimate is produced before any
measurement after its chunk is shown. It runs in the worker process like an offline
estimate (:func:`roadbench.bench.running.worker.run_isolated` with ``online_chunk``), so the
truth never reaches the estimator; the parent scores the assembled profile with the
same :func:`~roadbench.bench.running.scoring.score` as the offline track.

:func:`run_online` writes rows into the same results store with ``track = "online"``
(part of the row key, so an online and an offline row of one estimator never collide)
and ``offline_counterpart``, the offline estimator whose figures it is compared with on
the leaderboard (:func:`render_online_track`). Hidden (secret-keyed) online runs are
refused for now.
"""

from __future__ import annotations

import concurrent.futures as cf
import os
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from roadbench.bench.running.causal import DEFAULT_CHUNK, causal_estimate, is_online
from roadbench.bench.running.forkserver import serving
from roadbench.bench.running.plugins import get_estimator
from roadbench.bench.running.store import ResultsStore, row_key
from roadbench.bench.running.worker import DEFAULT_MEMORY_LIMIT, WorkerResult, run_isolated
from roadbench.scenarios.cache import DriveCache
from roadbench.scenarios.scenario import Scenario

if TYPE_CHECKING:
    import pandas as pd

    from roadbench.bench.running.runner import RunSummary

__all__ = ["causal_estimate", "run_online", "is_online", "render_online_track",
           "ONLINE_TRACK", "DEFAULT_CHUNK"]

ONLINE_TRACK = "online"


def run_online(
    estimators: Sequence[str],
    scenarios: Iterable[Scenario | str],
    out_dir: str | Path,
    *,
    chunk: int = DEFAULT_CHUNK,
    jobs: int | None = None,
    timeout: float | None = None,
    memory_limit: int | None = DEFAULT_MEMORY_LIMIT,
    options: dict[str, dict[str, Any]] | None = None,
    cache: DriveCache | None = None,
    progress: bool = True,
    secret: Any = None,
) -> RunSummary:
    """Score ``estimators`` online on ``scenarios`` into ``out_dir`` (resumable, like
    :func:`roadbench.bench.running.runner.run`); returns a ``RunSummary``. Raises ``ValueError``
    for a hidden run (``secret``), an estimator without ``reset``/``step``, or a chunk < 1."""
    from roadbench.bench.running.preparation import _prepare
    from roadbench.bench.running.rows import _base_row, _finish
    from roadbench.bench.running.runner import RunSummary
    from roadbench.bench.running.store import fingerprint

    if secret is not None:
        raise ValueError("hidden (secret-keyed) online runs are not supported yet")
    if int(chunk) < 1:
        raise ValueError(f"--chunk must be >= 1, got {chunk}")
    t_start = time.perf_counter()
    infos = {name: get_estimator(name) for name in estimators}
    for name, info in infos.items():
        if not is_online(info.cls):
            raise ValueError(f"estimator {name!r} has no online mode (reset/step)")
    scenarios = [Scenario.coerce(s) for s in scenarios]
    cache = cache if cache is not None else DriveCache()
    store = ResultsStore(out_dir)
    store.repair()  # a torn last line: cut off (and said) before appending
    done = store.completed()
    options = options or {}

    def base(s: Scenario, name: str) -> dict[str, Any]:
        row = _base_row(s, name, infos[name].version, options.get(name, {}),
                        fingerprint(s.nominal_vehicle().as_dict()))
        row.update(track=ONLINE_TRACK, chunk=int(chunk), offline_counterpart=getattr(
            infos[name].cls, "offline_counterpart", name))
        return row

    # an estimator on a scenario it cannot use (its declared requires): a not-applicable
    # row, no drive simulated for it (roadbench.bench.running.capabilities)
    from roadbench.bench.running.capabilities import skip_not_applicable

    never = skip_not_applicable({n: infos[n].cls for n in estimators}, scenarios, (),
                                lambda s, n, _v: base(s, n),
                                {n: infos[n].version for n in estimators}, store,
                                report=progress)
    pending = [(s, n) for s in scenarios for n in estimators
               if (s, n) not in never and row_key(base(s, n)) not in done]
    skipped = len(scenarios) * len(estimators) - len(pending)
    written = failed = 0
    bar = None
    if progress and pending:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(pending), desc="roadbench run --online", unit="task")
    def record(row: dict[str, Any]) -> None:
        nonlocal written, failed
        store.append(row)
        written += 1
        failed += row["status"] != "ok"
        if bar is not None:
            bar.update(1)

    by_scenario: dict[Scenario, list[str]] = {}
    for s, n in pending:
        by_scenario.setdefault(s, []).append(n)
    with serving(), cf.ThreadPoolExecutor(max_workers=jobs or os.cpu_count() or 1) as pool:
        for s, names in by_scenario.items():
            try:
                task, truth, _ = _prepare(s, cache)
            except Exception as exc:  # noqa: BLE001 - a scenario that cannot be built
                for name in names:
                    row = base(s, name)
                    row.update(status="failed", error=f"scenario could not be prepared: {exc}")
                    record(row)
                continue
            futs = {name: pool.submit(run_isolated, task, name, options.get(name, {}),
                                      timeout, memory_limit, sandbox=False,
                                      online_chunk=int(chunk))
                    for name in names}
            for name, fut in futs.items():
                try:
                    res = fut.result()
                except Exception as exc:  # noqa: BLE001 - executor-level failure
                    res = WorkerResult("failed", error=f"executor error: {exc}")
                record(_finish(base(s, name), task, truth, res))
    if bar is not None:
        bar.close()
    return RunSummary(Path(out_dir), written, skipped, failed, time.perf_counter() - t_start,
                      store.frame())


def split_tracks(df: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """``(offline rows, online rows)`` of a results frame (rows without ``track`` are
    offline)."""
    if "track" not in df.columns:
        return df, df.iloc[0:0]
    online = df["track"].fillna("").astype(str) == ONLINE_TRACK
    return df[~online].reset_index(drop=True), df[online].reset_index(drop=True)


def online_summary(df: pd.DataFrame) -> pd.DataFrame:
    """One row per online estimator: scenarios, failures, median nRMSE and rmse_m, and
    the same medians of its offline counterpart on the same scenarios (NaN if absent)."""
    import pandas as pd

    offline, online = split_tracks(df)
    rows = []
    for name, g in online.groupby("estimator"):
        ok = g[g["status"] == "ok"]
        counterpart = str(g["offline_counterpart"].dropna().iloc[0]) if (
            "offline_counterpart" in g and g["offline_counterpart"].notna().any()) else name
        off = offline[(offline["estimator"] == counterpart) & (offline["status"] == "ok")
                      & offline["scenario"].isin(ok["scenario"])]
        rows.append({
            "estimator": name, "version": ",".join(sorted(map(str, g["version"].unique()))),
            "scenarios": len(g), "failures": int((g["status"] != "ok").sum()),
            "nrmse_median": pd.to_numeric(ok["nrmse"], errors="coerce").median(),
            "rmse_m_median": pd.to_numeric(ok["rmse_m"], errors="coerce").median(),
            "offline": counterpart, "offline_scenarios": len(off),
            "offline_nrmse_median": pd.to_numeric(off["nrmse"], errors="coerce").median(),
            "offline_rmse_m_median": pd.to_numeric(off["rmse_m"], errors="coerce").median(),
        })
    out = pd.DataFrame(rows)
    return out.sort_values("nrmse_median").reset_index(drop=True) if len(out) else out


def render_online_track(df: pd.DataFrame, fmt: str = "md") -> str:
    """The online track's section of the leaderboard (``md`` or ``html``; empty if the
    results have no online rows)."""
    summ = online_summary(df)
    if summ.empty:
        return ""
    title = "Online track (causal, scored through RoadProfile-v0 chunks)"
    note = ("Each online estimator next to its offline counterpart on the same scenarios "
            "(medians over the scenarios both have).")
    text = summ.copy()
    for c in text.columns:
        if text[c].dtype.kind == "f":
            text[c] = text[c].map(lambda v: "" if not np.isfinite(v) else f"{v:.4g}")
    if fmt == "html":
        return f"<h2>{title}</h2><p>{note}</p>" + text.to_html(index=False, border=0)
    head = "| " + " | ".join(text.columns) + " |"
    sep = "|" + "---|" * len(text.columns)
    body = ["| " + " | ".join(map(str, r)) + " |" for r in text.itertuples(index=False)]
    return "\n".join([f"## {title}", "", note, "", head, sep, *body, ""])
