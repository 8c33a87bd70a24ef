"""What "reproduces" means here: bit for bit in the recorded environment, to 1e-8 elsewhere.

A drive or a score is the same *to the bit* only on the same versions of the numerical
stack and the same class of CPU (:mod:`roadbench._environment`: numpy dispatches its SIMD
kernels at run time; the paper world's drives agree to 1.1e-10 relative between an
AVX-512 and an AVX2 machine with the same versions). So every bit-for-bit test here has
two halves:

- ``bit_for_bit(recorded_env)`` says whether this process runs in the environment a
  value was recorded in (the lock's versions, ``requirements/lock.txt``, on the same
  CPU class); the exact comparison runs only then and is skipped with that reason
  otherwise;
- the agreement to :data:`RTOL` (relative to the array's largest magnitude) runs always.

``python tests/reproducibility.py --record`` rewrites ``tests/data/reproducibility.json``
(the digests and 64-sample summaries of the recorded cases) in the current environment;
it refuses unless the installed numerical stack is the lock's.
"""

from __future__ import annotations

import functools
import hashlib
import json
import re
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
LOCK = ROOT / "requirements" / "lock.txt"
RECORD = Path(__file__).resolve().parent / "data" / "reproducibility.json"
#: Agreement outside the recorded environment, relative to the largest magnitude of each
#: array. Measured between an AVX-512 and an AVX2 machine (same versions): 1.1e-10 on the
#: paper world's drives, 1e-11 on the committed scores of the fast baselines; 1e-8 leaves
#: two orders of margin and still catches any change of the model (those move results by
#: 1e-4 or more).
RTOL = 1e-8
#: The same for the scores of a stochastic optimiser (cuckoo search, PSO): its path depends
#: on every bit of its objective, so round-off changes which candidates it tries, and on
#: another CPU class it is another run of the same method, not the same numbers. Measured
#: on all 384 `mve-cuckoo-w` rows of world 2's public standard suite, AVX2 (the committed
#: store) against AVX-512 (leaderboard/runs/ceiling), same versions: nRMSE median 1.5e-8,
#: above 1e-6 on 59 rows, max 0.05 (one row); parameter error median 1.5e-7, above 1e-6
#: on 110 rows, max 7.9e-3. A first bound of 1e-6, from two rows, failed on
#: w2-C-v10-n0-u8-truck-lab-s1 (1.3e-6). 0.1 bounds every row measured; a change of method
#: moves an optimiser's rows by more, and the fast baselines keep RTOL.
RTOL_OPTIMISER = 0.1
N_SAMPLES = 64


def lock_pins(lock: Path = LOCK) -> dict[str, str]:
    """``{distribution: version}`` pinned by the lock file (lower-case names)."""
    pins = {}
    for line in lock.read_text().splitlines():
        m = re.match(r"^([A-Za-z0-9_.-]+)==([^\s;\\]+)", line)
        if m:
            pins[m[1].lower().replace("_", "-")] = m[2]
    return pins


def environment() -> dict[str, str]:
    """This process's numerical environment (versions, machine, SIMD level)."""
    from roadbench._environment import numerical_environment

    return numerical_environment()


def locked() -> tuple[bool, str]:
    """Whether the installed numerical stack is the lock's; the reason when not."""
    from roadbench._environment import NUMERICAL_STACK

    pins, env = lock_pins(), environment()
    diff = [f"{d} {env[d]} (lock: {pins.get(d, 'absent')})" for d in NUMERICAL_STACK
            if env[d] != pins.get(d)]
    return (not diff, "; ".join(diff))


def bit_for_bit(recorded: dict[str, str]) -> tuple[bool, str]:
    """Whether values recorded in environment ``recorded`` must reproduce to the bit here:
    the same numerical stack (as the lock pins it), Python minor version, machine and SIMD
    level. Returns ``(yes, why not)``."""
    env = environment()
    ok, why = locked()
    reasons = [why] if not ok else []
    for k in ("numpy", "scipy", "numba", "llvmlite", "machine", "simd"):
        if env.get(k) != recorded.get(k):
            reasons.append(f"{k} {env.get(k)} here, {recorded.get(k)} recorded")
    if env["python"].rsplit(".", 1)[0] != str(recorded.get("python", "")).rsplit(".", 1)[0]:
        reasons.append(f"python {env['python']} here, {recorded.get('python')} recorded")
    return (not reasons, "; ".join(dict.fromkeys(reasons)))


def digest(arrays: dict[str, np.ndarray], extra: str = "") -> str:
    """SHA-256 (32 hex) of the arrays' float64 bytes in order, then ``extra``."""
    h = hashlib.sha256()
    for a in arrays.values():
        h.update(np.ascontiguousarray(a, float).tobytes())
    h.update(extra.encode())
    return h.hexdigest()[:32]


def summary(arrays: dict[str, np.ndarray]) -> dict[str, dict]:
    """Per array: shape, sum, Euclidean norm and :data:`N_SAMPLES` evenly spaced values."""
    out = {}
    for name, a in arrays.items():
        flat = np.ascontiguousarray(a, float).ravel()
        idx = np.linspace(0, flat.size - 1, min(N_SAMPLES, flat.size)).round().astype(int)
        out[name] = {"shape": list(np.shape(a)), "sum": float(flat.sum()),
                     "norm": float(np.linalg.norm(flat)), "samples": flat[idx].tolist()}
    return out


def assert_agrees(arrays: dict[str, np.ndarray], recorded: dict[str, dict],
                  rtol: float = RTOL) -> float:
    """Assert ``arrays`` match a recorded :func:`summary` to ``rtol`` (relative to each
    array's largest recorded magnitude); returns the largest relative deviation seen."""
    now = summary(arrays)
    assert list(now) == list(recorded)
    worst = 0.0
    for name, rec in recorded.items():
        cur = now[name]
        assert cur["shape"] == rec["shape"], name
        scale = max(max(abs(v) for v in rec["samples"]), rec["norm"] / np.sqrt(
            max(1, int(np.prod(rec["shape"])))), np.finfo(float).tiny)
        dev = max(abs(cur["sum"] - rec["sum"]) / (scale * max(1, int(np.prod(rec["shape"])))),
                  abs(cur["norm"] - rec["norm"]) / max(rec["norm"], np.finfo(float).tiny),
                  max(abs(a - b) for a, b in zip(cur["samples"], rec["samples"], strict=True))
                  / scale)
        assert dev <= rtol, f"{name}: relative deviation {dev:.3g} > {rtol:g}"
        worst = max(worst, dev)
    return worst


# ------------------------------------------------------------------ the recorded cases
#: Paper-world drives (tests/test_drive_identity.py) and tasks (tests/test_world.py).
DRIVES = ("A-v15-n10-u8-s0", "C-v25-n0-u8-s0")
TASKS = ("A-v15-n10-u8-s0", "C-v25-n5-u5-s0", "B-v5-n10-u8-s1", "A-v15-n10-u0-s3")
DRIVE_ARRAYS = ("t", "x_wheel", "roughness", "deflection", "force", "states", "accelerations")


@functools.cache
def drive_arrays(scenario_id: str) -> dict[str, np.ndarray]:
    """The scenario's simulated drive (not cached on disk), its arrays by name."""
    from roadbench.scenarios.scenario import Scenario
    from roadbench.scenarios.task import simulate_scenario

    drive = simulate_scenario(Scenario.parse(scenario_id), cache=None)[1]
    return {n: getattr(drive, n) for n in DRIVE_ARRAYS}


@functools.cache
def task_arrays(scenario_id: str) -> tuple[dict[str, np.ndarray], str]:
    """The task's and truth's arrays (measurements, record, x, prior, profile, states,
    forces, vehicle) and the repr of its scalar fields."""
    from roadbench.scenarios.cache import DriveCache
    from roadbench.scenarios.task import make_task

    task, truth = make_task(scenario_id, DriveCache(enabled=False))
    arrays = {
        "measurements": task.measurements.to_numpy(), "record": task.record.to_numpy(),
        "x": task.x, "x0_mean": task.x0_mean, "x0_cov": task.x0_cov,
        "profile": truth.profile, "states": truth.states, "force": truth.drive.force,
        "vehicle": np.array([getattr(truth.vehicle, p) for p in sorted(truth.vehicle.as_dict())]),
    }
    scalars = repr((task.scenario_id, task.dt, task.speed, task.channels, task.window,
                    task.unknowns, sorted(task.bounds.items()), sorted(task.known.items()),
                    task.noise_pct))
    return arrays, scalars


@functools.lru_cache(maxsize=1)
def record() -> dict:
    """The committed record (tests/data/reproducibility.json)."""
    return json.loads(RECORD.read_text())


def _record_now() -> dict:
    rec: dict = {"environment": environment(), "drives": {}, "tasks": {}}
    for sid in DRIVES:
        arrays = drive_arrays(sid)
        rec["drives"][sid] = {"digest": digest(arrays), "summary": summary(arrays)}
    for sid in TASKS:
        arrays, scalars = task_arrays(sid)
        rec["tasks"][sid] = {"digest": digest(arrays, scalars), "scalars": scalars,
                             "summary": summary(arrays)}
    return rec


if __name__ == "__main__":
    if sys.argv[1:] != ["--record"]:
        sys.exit("usage: python tests/reproducibility.py --record")
    ok, why = locked()
    if not ok:
        sys.exit(f"not the locked environment ({why}): install requirements/lock.txt first")
    RECORD.parent.mkdir(exist_ok=True)
    RECORD.write_text(json.dumps(_record_now(), indent=1) + "\n")
    print(f"wrote {RECORD}")
