"""One result row: its fields (what the row's key is made of), the runner's own rows (the
``reference``, the MVE with the true vehicle, and the ``oracle``), scoring what a worker
returned into the row, and the estimates a run keeps (``save_estimates``)."""

from __future__ import annotations

import functools
import json
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from roadbench._code import code_fingerprint
from roadbench._environment import describe as describe_environment
from roadbench._version import __version__
from roadbench.bench.running.estimator import Estimate, InvalidEstimate, validate_estimate
from roadbench.bench.running.scoring import score
from roadbench.bench.running.store import ResultsStore, canonical_options
from roadbench.bench.running.worker import WorkerResult
from roadbench.physics.road import ISO8608_GD0
from roadbench.scenarios.scenario import Scenario
from roadbench.scenarios.task import Task, Truth

__all__ = ["REFERENCE", "REFERENCE_VERSION", "ORACLE", "ORACLE_VERSION", "reference_estimate",
           "oracle_estimate", "check_world", "scenario_config", "estimate_path",
           "load_saved_estimate"]

REFERENCE = "reference"
REFERENCE_VERSION = "1"
#: The oracle row (world 2): the one-road posterior mean of the true model
#: (roadbench.bench.running.oracle; version 1, in older stores: the two-road RTS smoother).
ORACLE = "oracle"
ORACLE_VERSION = "2"


def reference_estimate(task: Task, truth: Truth) -> Estimate:
    """The MVE with the true vehicle (trusted side only): the benchmark's floor."""
    from roadbench.estimation.reconstruction import mve_reconstruct

    profile, states = mve_reconstruct(task, truth.vehicle)
    return Estimate(profile=profile, parameters=dict(truth.parameters), states=states)


def oracle_estimate(task: Task, truth: Truth) -> Estimate:
    """The oracle (trusted side only): :func:`roadbench.bench.running.oracle.oracle_estimate`."""
    from roadbench.bench.running.oracle import oracle_estimate as _oracle

    return _oracle(task, truth)


def check_world(store: ResultsStore, scenarios: Sequence[Scenario]) -> None:
    """``ValueError`` if ``store`` holds rows of another world than ``scenarios`` (rows
    written before worlds existed are world 1)."""
    have = {int(r.get("world") or 1) for r in store.read()}
    want = {s.world for s in scenarios}
    if have and want and have != want:
        raise ValueError(
            f"results store {store.directory} holds world {'/'.join(map(str, sorted(have)))} "
            f"rows; this run is world {'/'.join(map(str, sorted(want)))}: use another --out"
        )


#: Scenario fields that are configuration, not part of the id (``vehicle`` has its own).
_CONFIG_FIELDS = ("length", "window", "dt", "channels", "n_modes", "tol", "unknowns")


def scenario_config(scenario: Scenario) -> str | None:
    """Canonical JSON of the configuration fields that differ from the defaults of a
    scenario with the same id, or None if there are none (part of a row's key)."""
    if str(scenario.road_class) in ISO8608_GD0:
        default = Scenario(scenario.road_class, scenario.speed, scenario.noise_pct,
                           scenario.n_unknowns, scenario.seed)
    else:  # a measured road exists in world 3 only: the defaults of its own id
        default = Scenario.parse(scenario.id)
    diff = {f: getattr(scenario, f) for f in _CONFIG_FIELDS
            if getattr(scenario, f) != getattr(default, f)}
    return json.dumps(diff, sort_keys=True, separators=(",", ":")) if diff else None


@functools.lru_cache(maxsize=1)
def _environment() -> str:
    """The numerical environment of this process (:mod:`roadbench._environment`): recorded
    in every row, not part of its key (a result is the same result on another machine, to
    the agreement the README states)."""
    return describe_environment()


def _base_row(scenario: Scenario, name: str, version: str, options: dict[str, Any],
              vehicle_sha: str, key_fingerprint: str = "") -> dict[str, Any]:
    row = {
        **({} if scenario.world == 1 else {"world": scenario.world,
                                           "sensor": scenario.sensor}),
        "estimator": name, "version": version, "scenario": scenario.id,
        "key_fingerprint": key_fingerprint,
        "options": canonical_options(options),
        "roadbench_version": __version__, "code": code_fingerprint(),
        "environment": _environment(),
        "vehicle": scenario.vehicle,
        "vehicle_sha256": vehicle_sha,
        "road_class": scenario.road_class, "speed": scenario.speed,
        "noise_pct": scenario.noise_pct, "n_unknowns": scenario.n_unknowns,
        "seed": scenario.seed,
    }
    config = scenario_config(scenario)
    if config is not None:
        row["scenario_config"] = config
    return row


def estimate_path(out_dir: str | Path, estimator: str, scenario: str) -> Path:
    """Where ``run(..., save_estimates=True)`` keeps an estimate: ``out_dir/estimates/
    <estimator>/<scenario>.npz``."""
    return Path(out_dir) / "estimates" / estimator / f"{scenario}.npz"


def _save_estimate(path: Path, task: Task, est: Estimate, version: str) -> None:
    """Atomically write an estimate: ``x`` (m), ``profile`` (N, 2) m, ``states`` if any,
    and the parameters and version as JSON (no pickles)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {"version": version, "scenario": task.scenario_id,
            "parameters": {k: float(v) for k, v in est.parameters.items()}}
    arrays = {"x": np.asarray(task.x), "profile": np.asarray(est.profile, float),
              "meta": np.array(json.dumps(meta))}
    if est.states is not None:
        arrays["states"] = np.asarray(est.states, float)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez_compressed(fh, **arrays)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def load_saved_estimate(out_dir: str | Path, estimator: str, scenario: str
                        ) -> tuple[np.ndarray, Estimate] | None:
    """``(x, estimate)`` saved by a run with ``save_estimates=True``, or None if absent or
    unreadable."""
    path = estimate_path(out_dir, estimator, scenario)
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            states = z["states"] if "states" in z.files else None
            return z["x"], Estimate(profile=z["profile"], parameters=meta["parameters"],
                                    states=states)
    except (OSError, KeyError, ValueError):
        return None


def _finish(row: dict[str, Any], task: Task, truth: Truth, res: WorkerResult,
            estimates_dir: Path | None = None) -> dict[str, Any]:
    row.update(wall_s=res.wall_s, cpu_s=res.cpu_s, error=res.error, status=res.status)
    if res.status == "ok":
        try:
            est = validate_estimate(res.estimate, task)
        except InvalidEstimate as exc:
            from roadbench.bench.running.sandbox import ERRORS

            row.update(status="invalid", error=ERRORS["invalid"] if row.get(
                "key_fingerprint") else f"invalid estimate: {exc}")
            return row
        row.update(score(task, truth, est))
        row["error"] = ""
        if estimates_dir is not None and row["estimator"] not in (REFERENCE, ORACLE):
            _save_estimate(estimate_path(estimates_dir, row["estimator"], row["scenario"]),
                           task, est, row["version"])
    return row
