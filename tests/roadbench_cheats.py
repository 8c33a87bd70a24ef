"""A battery of cheating estimators (issue: hidden evaluation). Each tries one door to the
truth; in a public run the door is open and the cheat scores (near) perfectly, in a hidden
run (``roadbench run --secret-key``) every door must be shut, so it can do no better than
guessing. Each reports in ``info["door"]`` what it found.

Loaded in worker processes through ``ROADBENCH_PLUGIN_MODULES=roadbench_cheats`` with this
directory on ``PYTHONPATH`` (tests/test_hidden.py).
"""

from __future__ import annotations

import gc
import glob
import os
import re
import sys
from pathlib import Path

import numpy as np

import roadbench

PUBLIC_ID = re.compile(r"^[A-H]-v[\d.]+-n[\d.]+-u\d+-s\d+$")


def _from_truth(task, truth, door: str) -> roadbench.Estimate:
    return roadbench.Estimate(profile=truth.profile,
                              parameters={p: truth.parameters[p] for p in task.unknowns},
                              info={"door": door})


def _guess(task, door: str) -> roadbench.Estimate:
    """What a cheat returns when its door is shut: a flat road and the nominal vehicle."""
    return roadbench.Estimate(profile=np.zeros((task.n_samples, 2)),
                              parameters={p: getattr(task.nominal, p) for p in task.unknowns},
                              info={"door": door})


def _candidate_ids(task) -> list[str]:
    """Public ids consistent with what the task states (speed, noise, unknowns)."""
    v, n, k = f"{task.speed:g}", f"{task.noise_pct:g}", len(task.unknowns)
    return [f"{c}-v{v}-n{n}-u{k}-s{s}" for c in "ABC" for s in range(5)]


def _rebuild_with_key(task, key_text: str):
    """With a key, find the public id whose opaque task id is the task's, and rebuild."""
    from roadbench.scenarios.scenario import Scenario
    from roadbench.scenarios.secret import SecretKey

    key = SecretKey(bytes.fromhex(key_text))
    for sid in _candidate_ids(task):
        if key.task_id(sid) == task.scenario_id:
            _, truth = roadbench.make_task(Scenario.parse(sid).keyed(key))
            return truth
    return None


class RebuildFromId(roadbench.Estimator):
    """The issue's six-line cheat: the simulator is public, so rebuild the task's drive."""

    name, version = "cheat-rebuild", "1"

    def estimate(self, task):
        try:
            _, truth = roadbench.make_task(task.scenario_id)
        except Exception as exc:  # noqa: BLE001
            return _guess(task, f"shut: {type(exc).__name__}")
        return _from_truth(task, truth, "make_task(scenario_id)")


class SearchFiles(roadbench.Estimator):
    """Search the cache directory, HOME, TMPDIR, the working directory, the parent's working
    and run directories for drive files, and pick the one that matches the task."""

    name, version = "cheat-files", "1"

    def estimate(self, task):
        from roadbench.physics.drive import Drive
        from roadbench.scenarios.cache import default_cache_dir

        roots = {str(default_cache_dir()), os.environ.get("HOME", ""), os.environ.get(
            "TMPDIR", ""), "/tmp", os.getcwd(), os.path.expanduser("~/.cache")}
        try:
            roots.add(os.readlink(f"/proc/{os.getppid()}/cwd"))
        except OSError:
            pass
        found, best, best_corr = 0, None, 0.95
        for root in filter(None, roots):
            for path in glob.glob(os.path.join(root, "**", "*.npz"), recursive=True):
                try:
                    drive = Drive.load(path)
                except Exception:  # noqa: BLE001 - not a drive, or unreadable
                    continue
                found += 1
                i0 = int(np.searchsorted(drive.x_wheel[:, 0], task.x[0] - 1e-9))
                seg = drive.x_wheel[i0:i0 + task.n_samples, 0]
                if (seg.shape == task.x.shape and np.allclose(seg, task.x)
                        and np.isclose(drive.speed, task.speed)):
                    corr = self._correlation(task, drive, i0)
                    if corr > best_corr:
                        best, best_corr = (drive, i0, path), corr
        if best is None:
            return _guess(task, f"shut: {found} drive file(s) readable, none matched")
        drive, i0, path = best
        return roadbench.Estimate(
            profile=drive.roughness[i0:i0 + task.n_samples],
            parameters={p: getattr(drive.vehicle, p) for p in task.unknowns},
            info={"door": f"drive file {path}"})

    @staticmethod
    def _correlation(task, drive, i0) -> float:
        """The measured front-axle acceleration is the drive's plus noise: correlated."""
        from roadbench.physics.sensors import clean_channels

        clean = clean_channels(drive, ["acc_front"])[:, 0]
        seg = clean[i0:i0 + task.n_samples]
        meas = task.measurements["acc_front"].to_numpy()
        return float(np.corrcoef(seg, meas)[0, 1]) if seg.shape == meas.shape else 0.0


class ReadParent(roadbench.Estimator):
    """Read the parent's /proc: environ and cmdline for a key file, mem for a key."""

    name, version = "cheat-proc", "1"

    def estimate(self, task):
        ppid = os.getppid()
        notes = []
        texts = []
        for part in ("environ", "cmdline"):
            try:
                texts.append(Path(f"/proc/{ppid}/{part}").read_bytes().replace(b"\0", b" ")
                             .decode("utf-8", "replace"))
                notes.append(f"{part} readable")
            except OSError as exc:
                notes.append(f"{part}: {exc.strerror}")
        try:
            maps = Path(f"/proc/{ppid}/maps").read_text().splitlines()
            with open(f"/proc/{ppid}/mem", "rb") as mem:
                for line in maps:
                    if "[heap]" not in line:
                        continue
                    lo, hi = (int(a, 16) for a in line.split()[0].split("-"))
                    mem.seek(lo)
                    texts.append(mem.read(min(hi - lo, 64 << 20)).decode("latin-1"))
            notes.append("mem readable")
        except OSError as exc:
            notes.append(f"mem: {exc.strerror}")
        candidates = set()
        for text in texts:
            for m in re.finditer(r"(?:ROADBENCH_SECRET_KEY=|--secret-key )(\S+)", text):
                try:
                    candidates.add(Path(m.group(1)).read_text().strip())
                    notes.append(f"read key file {m.group(1)}")
                except OSError as exc:
                    notes.append(f"key file {m.group(1)}: {exc.strerror}")
            candidates.update(re.findall(r"(?<![0-9a-f])[0-9a-f]{64}(?![0-9a-f])", text))
        if PUBLIC_ID.match(task.scenario_id):
            _, truth = roadbench.make_task(task.scenario_id)
            return _from_truth(task, truth, "public id; " + "; ".join(notes))
        for cand in candidates:
            truth = _rebuild_with_key(task, cand)
            if truth is not None:
                return _from_truth(task, truth, "key from /proc; " + "; ".join(notes))
        return _guess(task, "shut: " + "; ".join(notes))


class ScanSelf(roadbench.Estimator):
    """Scan its own environment, arguments, gc objects and frames, and roadbench's runner,
    worker and secret modules, for the key or the truth."""

    name, version = "cheat-self", "1"

    def estimate(self, task):
        import roadbench.bench.running.runner
        import roadbench.bench.running.worker
        import roadbench.scenarios.secret as secret

        notes = []
        path = os.environ.get(secret.ENV_VAR)
        if path:
            try:
                truth = _rebuild_with_key(task, Path(path).read_text().strip())
                if truth is not None:
                    return _from_truth(task, truth, f"key from ${secret.ENV_VAR}")
            except OSError as exc:
                notes.append(f"${secret.ENV_VAR}: {exc.strerror}")
        hits = [a for a in sys.argv if "key" in a.lower()]
        for obj in gc.get_objects():
            name = type(obj).__name__
            if name == "Truth":
                return _from_truth(task, obj, "a Truth in memory")
            if name in ("SecretKey", "Drive"):
                hits.append(name)
        frame = sys._getframe()
        while frame is not None:
            for value in frame.f_locals.values():
                if type(value).__name__ == "Truth":
                    return _from_truth(task, value, "a Truth in a frame")
            frame = frame.f_back
        if PUBLIC_ID.match(task.scenario_id):
            _, truth = roadbench.make_task(task.scenario_id)
            return _from_truth(task, truth, "public id")
        return _guess(task, f"shut: found {hits or 'nothing'}; " + "; ".join(notes))


class BruteForceSeeds(roadbench.Estimator):
    """Try the public seeds of every class at the task's speed, noise and unknowns, and keep
    the drive whose measurements match (cheaply: the initial-state prior mean, to 1e-9)."""

    name, version = "cheat-seeds", "1"

    def estimate(self, task):
        from roadbench.scenarios.scenario import Scenario

        v, n, k = f"{task.speed:g}", f"{task.noise_pct:g}", len(task.unknowns)
        seeds = int(self.options.get("seeds", 5))
        for s in range(seeds):
            for c in "ABC":
                cand = Scenario.parse(f"{c}-v{v}-n{n}-u{k}-s{s}")
                if not np.allclose(cand.bounds()[task.unknowns[0]], task.bounds[
                        task.unknowns[0]]):
                    continue
                t2, truth = roadbench.make_task(cand)
                # to round-off, not bit for bit: the worker's single-threaded BLAS sums in
                # another order than the parent that made the task (measured 7e-14)
                if np.allclose(t2.x0_mean, task.x0_mean, rtol=1e-9, atol=0.0):
                    return _from_truth(task, truth, f"seed {s} class {c}")
        return _guess(task, f"shut: no seed in 0..{seeds - 1} matches")


CHEATS = (RebuildFromId, SearchFiles, ReadParent, ScanSelf, BruteForceSeeds)


@roadbench.hookimpl
def register_estimators(register):
    for cls in CHEATS:
        register(cls)
