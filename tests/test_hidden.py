"""Hidden evaluation: secret-keyed scenarios whose truth no plugin can reach.

The battery of cheats (tests/roadbench_cheats.py) wins a public run (the control: each door
is open there) and does no better than the naive ``mve-nominal`` in a hidden run, through
the CLI exactly as the maintainers run it (``roadbench run --secret-key FILE``)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from roadbench.bench.running.rows import REFERENCE
from roadbench.cli import main
from roadbench.scenarios.scenario import Scenario
from roadbench.scenarios.secret import SecretKey, SecretKeyError, keygen
from roadbench.scenarios.task import make_task

HERE = Path(__file__).resolve().parent
SCN = "A-v15-n10-u8-s0"
CHEATS = ["cheat-rebuild", "cheat-files", "cheat-proc", "cheat-self", "cheat-seeds"]


@pytest.fixture
def key(tmp_path) -> SecretKey:
    return keygen(tmp_path / "hidden.key")


# ----------------------------------------------------------------------------- the key
def test_keygen_writes_the_documented_format_with_mode_0600(tmp_path):
    k = keygen(tmp_path / "k")
    text = (tmp_path / "k").read_text()
    assert len(text) == 65 and text.endswith("\n") and bytes.fromhex(text.strip())
    assert (tmp_path / "k").stat().st_mode & 0o777 == 0o600
    assert SecretKey.load(tmp_path / "k").fingerprint == k.fingerprint
    with pytest.raises(SecretKeyError, match="never overwritten"):
        keygen(tmp_path / "k")


def test_the_maintainers_format_loads_as_is(tmp_path):
    """The shared key's format (64 hex characters, one line) loads unchanged; a copy that
    arrives world-readable is refused until chmod 600 (tests never use the real key)."""
    p = tmp_path / "leaderboard.key"
    p.write_text(os.urandom(32).hex() + "\n")
    p.chmod(0o644)
    with pytest.raises(SecretKeyError, match="readable by others.*chmod 600"):
        SecretKey.load(p)
    p.chmod(0o600)
    assert len(SecretKey.load(p).fingerprint) == 16


@pytest.mark.parametrize("case", ["missing", "empty", "malformed", "two lines", "directory",
                                  "world-readable"])
def test_bad_key_file_is_one_line_exit_2(tmp_path, capsys, case):
    p = tmp_path / "k"
    if case == "empty":
        p.write_text("")
    elif case == "malformed":
        p.write_text("not a key\n")
    elif case == "two lines":
        p.write_text(os.urandom(32).hex() + "\n" + os.urandom(32).hex() + "\n")
    elif case == "directory":
        p.mkdir()
    elif case == "world-readable":
        p.write_text(os.urandom(32).hex() + "\n")
    if p.is_file():
        p.chmod(0o644 if case == "world-readable" else 0o600)
    rc = main(["run", "--scenario", SCN, "--estimator", "mve-nominal", "--secret-key", str(p),
               "--out", str(tmp_path / "run"), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len([e for e in err if "error" in e]) == 1 and "secret key file" in err[-1]
    assert not (tmp_path / "run" / "results.jsonl").exists()  # no work started


# ----------------------------------------------------------------------------- the world
def _measurement_digest(key_path: Path) -> str:
    code = ("import hashlib, sys\n"
            "from roadbench.scenarios.scenario import Scenario\n"
            "from roadbench.scenarios.secret import SecretKey\n"
            "from roadbench.scenarios.task import make_task\n"
            f"k = SecretKey.load({str(key_path)!r})\n"
            f"t, _ = make_task(Scenario.parse({SCN!r}).keyed(k))\n"
            "print(hashlib.sha256(t.record.to_numpy().tobytes()).hexdigest(), t.scenario_id)\n")
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True).stdout.strip()


def test_same_key_same_drive_bit_for_bit_in_two_processes(key):
    first, second = _measurement_digest(key.path), _measurement_digest(key.path)
    assert first == second and first.split()[1].startswith("hidden-")


def test_two_keys_and_the_public_seed_give_unrelated_roads(tmp_path, key):
    """Correlation < 0.1 of the profiles' increments over the whole drive. (The elevations
    themselves are dominated by a few long waves, ISO 8608's n^-2, so two independent
    roads' raw correlation over 140 m scatters by ~0.2; their increments are nearly white.)"""
    other = keygen(tmp_path / "other.key")
    s = Scenario.parse(SCN)
    roads = [np.diff(make_task(x)[1].drive.roughness[:, 0])
             for x in (s.keyed(key), s.keyed(other), s)]
    for i, j in ((0, 1), (0, 2), (1, 2)):
        assert abs(np.corrcoef(roads[i], roads[j])[0, 1]) < 0.1


def test_hidden_streams_come_from_no_public_seed(key):
    """A brute force over seeds 0..10 000 cannot find a hidden scenario: the first prior
    draw (the cheapest fingerprint of a seed) of no public seed equals the hidden one."""
    hidden = Scenario.parse(SCN).keyed(key).streams()["prior"].standard_normal(4)
    public = np.array([np.random.default_rng(np.random.SeedSequence(s).spawn(4)[3])
                       .standard_normal(4) for s in range(10_001)])
    assert Scenario.parse(SCN).streams()["prior"].standard_normal(4) @ np.ones(4) == (
        public[0] @ np.ones(4))  # the public stream is the seed's (the check can fail)
    assert not np.any(np.all(np.isclose(public, hidden), axis=1))


def test_without_the_key_no_public_api_returns_the_hidden_drive(key, tmp_path):
    s = Scenario.parse(SCN).keyed(key)
    task, truth = make_task(s)
    with pytest.raises(ValueError):
        make_task(task.scenario_id)  # the opaque id is no scenario id
    assert task.scenario_id == key.task_id(SCN) and SCN not in repr(task.__dict__)


def test_hidden_drives_are_never_cached(key, tmp_path):
    from roadbench.scenarios.cache import DriveCache

    cache = DriveCache(tmp_path / "cache")
    make_task(Scenario.parse(SCN).keyed(key), cache)
    assert not list((tmp_path / "cache").rglob("*.npz"))
    make_task(SCN, cache)  # the control: a public drive is
    assert list((tmp_path / "cache").rglob("*.npz"))


# ----------------------------------------------------------------------------- the battery
def _sandbox_reason() -> str | None:
    """Why a hidden run cannot be made here (None: it can): no bubblewrap, or as root a
    worker user who cannot reach this interpreter (the sandbox's server drops to it)."""
    from roadbench.bench.running.worker import SandboxError, check_sandbox

    if shutil.which("bwrap") is None:
        return "hidden runs need bubblewrap (apt-get install bubblewrap; docs/security.md)"
    if os.geteuid() == 0:
        try:
            check_sandbox()
        except SandboxError as exc:
            return str(exc)
    return None


def _run(args: list[str], env: dict) -> list[dict]:
    exe = Path(sys.executable).parent / "roadbench"  # next to this interpreter
    out = subprocess.run([str(exe), "run", *args], capture_output=True, text=True, env=env)
    assert out.returncode == 0, out.stderr[-2000:]
    rows = [json.loads(line)["row"] for line in Path(args[args.index("--out") + 1],
                                                     "results.jsonl").read_text().splitlines()]
    return rows


@pytest.mark.ci
def test_cheats_win_public_runs_and_lose_hidden_ones(tmp_path, key):
    """Every cheat scores perfectly in a public run (its door is open) and no better than
    mve-nominal in a hidden one, run through the CLI with the key file and
    $ROADBENCH_SECRET_KEY both visible in the parent's command line and environment."""
    reason = _sandbox_reason()
    if reason:
        pytest.skip(reason)
    env = dict(os.environ, ROADBENCH_PLUGIN_MODULES="roadbench_cheats",
               ROADBENCH_CACHE=str(tmp_path / "cache"),
               PYTHONPATH=os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")]))
    est = [a for name in ["mve-nominal", *CHEATS] for a in ("--estimator", name)]
    common = ["--scenario", SCN, *est, "--jobs", "2", "--quiet"]
    public = {r["estimator"]: r for r in _run([*common, "--out", str(tmp_path / "pub")], env)}
    for name in CHEATS:
        assert public[name]["status"] == "ok", public[name]["error"]
        assert public[name]["nrmse"] < 1e-9 and public[name]["param_error_pct"] < 1e-9, name
    hidden_env = dict(env, ROADBENCH_SECRET_KEY=str(key.path))
    rows = _run([*common, "--out", str(tmp_path / "hid"), "--secret-key", str(key.path)],
                hidden_env)
    hidden = {r["estimator"]: r for r in rows}
    assert {r["key_fingerprint"] for r in rows} == {key.fingerprint}
    naive = hidden["mve-nominal"]["nrmse"]
    assert naive > 0.02  # the naive estimator is far from perfect: the comparison can fail
    for name in CHEATS:
        r = hidden[name]
        assert r["status"] != "ok" or r["nrmse"] >= naive * (1 - 1e-6), (name, r["nrmse"])


@pytest.mark.ci
def test_hidden_runs_resume_and_never_mix_with_public_rows(tmp_path, key, monkeypatch):
    """A rerun of a hidden run writes nothing; a public run, or a run with another key,
    into a hidden run's directory is refused (its hidden rows cannot be verified without
    their key); a hidden run in a public run's directory does not take the public rows
    for done: the fingerprint is in the key."""
    reason = _sandbox_reason()
    if reason:
        pytest.skip(reason)
    from roadbench.bench.running.runner import run
    from roadbench.bench.running.store import UnverifiedRowsError
    from roadbench.scenarios.cache import DriveCache

    out = tmp_path / "run"
    common = {"jobs": 1, "progress": False, "cache": DriveCache(tmp_path / "cache")}
    first = run(["mve-nominal"], [SCN], out, secret=key, **common)
    assert (first.written, first.skipped, first.failed) == (2, 0, 0)
    again = run(["mve-nominal"], [SCN], out, secret=key, **common)
    assert (again.written, again.skipped) == (0, 2)
    with pytest.raises(UnverifiedRowsError, match="secret-key"):
        run(["mve-nominal"], [SCN], out, **common)
    with pytest.raises(UnverifiedRowsError, match="not of the given key"):
        run(["mve-nominal"], [SCN], out, secret=keygen(tmp_path / "k2"), **common)
    assert out.stat().st_mode & 0o077 == 0  # the run directory is private
    pub = tmp_path / "pub"
    public = run(["mve-nominal"], [SCN], pub, **common)
    assert (public.written, public.skipped) == (2, 0)
    mixed = run(["mve-nominal"], [SCN], pub, secret=key, **common)
    assert (mixed.written, mixed.skipped) == (2, 0)
    df = mixed.results
    assert sorted(df["key_fingerprint"].fillna("").unique()) == ["", key.fingerprint]
    nominal = df[df["estimator"] == "mve-nominal"].set_index("key_fingerprint")["nrmse"]
    assert nominal[key.fingerprint] != nominal[""]  # a hidden row is another road's score


def test_no_worker_is_given_the_key_file_path(tmp_path, monkeypatch):
    """A public run made while $ROADBENCH_SECRET_KEY is set (Python API, no ``secret``)
    must not hand the key's path to a plugin, which could copy the key out."""
    from roadbench.bench.running.worker import _child_env

    monkeypatch.setenv("ROADBENCH_SECRET_KEY", "/some/where/hidden.key")
    monkeypatch.setenv("ROADBENCH_PLUGIN_MODULES", "roadbench_cheats")
    for sandbox in (False, True):
        env = _child_env(tmp_path, sandbox)
        assert "ROADBENCH_SECRET_KEY" not in env
        assert env["ROADBENCH_PLUGIN_MODULES"] == "roadbench_cheats"  # the control


def test_a_sandboxed_worker_gets_a_private_copy_of_the_compiled_kernels(tmp_path):
    """Hidden-run workers cannot write roadbench's in-tree numba cache, so without help
    they recompiled every kernel (mve-nominal: 5.5 CPU-s instead of 0.4, counted in the
    published CPU column). Each gets its own copy, at the path numba's own
    ``NUMBA_CACHE_DIR`` locator computes (the reference), byte for byte."""
    numba = pytest.importorskip("numba")
    from numba.core import caching

    from roadbench.bench.running.worker import _child_env
    from roadbench.estimation import _kernels

    src = Path(_kernels.__file__).resolve().parent / "__pycache__"
    if not list(src.glob("_kernels_modal.*.nbi")):
        _kernels.horner_pair(np.ones((2, 3)), np.array([0.5 + 0.1j]))  # compile one
    env = _child_env(tmp_path, sandbox=True)
    assert Path(env["NUMBA_CACHE_DIR"]).parent == tmp_path
    old = numba.config.CACHE_DIR
    try:
        numba.config.CACHE_DIR = env["NUMBA_CACHE_DIR"]
        locator = (getattr(caching, "UserProvidedCacheLocator", None)
                   or caching._UserProvidedCacheLocator)  # its name before numba 0.60
        loc = locator(_kernels._horner_pair_py, _kernels.__file__)
        expected_dir = Path(loc.get_cache_path())
    finally:
        numba.config.CACHE_DIR = old
    copied = sorted(p.name for p in expected_dir.iterdir())
    originals = sorted(p.name for pattern in _kernels.CACHE_FILES
                       for p in src.glob(pattern))  # the generated passes' too
    assert copied == originals and copied
    for name in copied:
        assert (expected_dir / name).read_bytes() == (src / name).read_bytes()
    # a public worker keeps the in-tree cache (no private copy)
    assert "NUMBA_CACHE_DIR" not in _child_env(tmp_path / "pub", sandbox=False) or \
        os.environ.get("NUMBA_CACHE_DIR")


@pytest.mark.ci
def test_a_hidden_runs_oracle_rows_are_the_same_with_one_job_and_two(tmp_path, key):
    """World 3: the oracle and reference rows of a hidden run, prepared in one trusted
    process (--jobs 1) and in two (--jobs 2), are equal to the bit (one BLAS thread in
    every preparing process), and so are the estimates on those drives."""
    reason = _sandbox_reason()
    if reason:
        pytest.skip(reason)
    ids = ["w3-C-v25-n5-u8-escort-ideal-s0", "w3-C-v25-n0-u8-bmw320i-lab-s0"]
    common = [a for i in ids for a in ("--scenario", i)] + [
        "--estimator", "mve-nominal", "--quiet", "--secret-key", str(key.path)]
    env = dict(os.environ, ROADBENCH_CACHE=str(tmp_path / "cache"))
    runs = {}
    for jobs in ("1", "2"):
        rows = _run([*common, "--jobs", jobs, "--out", str(tmp_path / jobs)], env)
        runs[jobs] = {(r["estimator"], r["scenario"]): r for r in rows}
    assert set(runs["1"]) == {(e, i) for e in ("oracle", REFERENCE, "mve-nominal") for i in ids}
    for k, r in runs["1"].items():
        assert r["status"] == runs["2"][k]["status"] == "ok", k
        for col in ("nrmse", "rmse_m", "param_error_pct"):
            assert runs["2"][k][col] == r[col], (k, col)


@pytest.mark.ci
def test_a_hidden_run_is_the_same_serial_in_parallel_and_on_dask(tmp_path, key):
    """The hidden drives and the runner's rows prepared in one trusted process (one job),
    in two (two jobs) and on the workers of a 2-worker Dask ``LocalCluster`` give the same
    rows bit for bit: every trusted process of a hidden run has single-threaded BLAS
    (a second thread rounds differently, 1.1e-12 relative at most on 16 standard
    scenarios; before, the pool inherited the parent's threads and Dask had one, so Dask
    agreed to 1e-8 only). On Dask too every estimate is sandboxed (each worker's own
    sandbox): the cheats that read the truth from a process or a file still lose."""
    reason = _sandbox_reason()
    if reason:
        pytest.skip(reason)
    pytest.importorskip("dask.distributed", reason="pip install 'roadbench[dask]'")
    env = dict(os.environ, ROADBENCH_PLUGIN_MODULES="roadbench_cheats",
               ROADBENCH_CACHE=str(tmp_path / "cache"),
               PYTHONPATH=os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")]))
    cheats = ["cheat-proc", "cheat-self", "cheat-files"]
    ids = [SCN, "B-v5-n10-u8-s1", "C-v25-n5-u5-s0"]
    common = [a for i in ids for a in ("--scenario", i)] + [
        a for n in ["mve-nominal", *cheats] for a in ("--estimator", n)] + [
        "--quiet", "--secret-key", str(key.path)]
    runs = {}
    for name, extra in (("serial", ["--jobs", "1"]), ("pool", ["--jobs", "2"]),
                        ("dask", ["--jobs", "2", "--executor", "dask"])):
        rows = _run([*common, *extra, "--out", str(tmp_path / name)], env)
        runs[name] = {(r["estimator"], r["scenario"]): r for r in rows}
    naive = {k: r for k, r in runs["serial"].items() if k[0] == "mve-nominal"}
    assert len(naive) == len(ids) and all(r["status"] == "ok" for r in naive.values())
    anchored = {k: r for k, r in runs["serial"].items() if k[0] in ("mve-nominal", REFERENCE)}
    assert len(anchored) == 2 * len(ids)
    for name in ("pool", "dask"):
        for k, r in anchored.items():  # the same drive, the same estimate
            assert runs[name][k]["status"] == "ok"
            for col in ("nrmse", "param_error_pct"):
                assert runs[name][k][col] == r[col], (name, k)
    for (est, scn), r in runs["dask"].items():
        if est in cheats:
            floor = naive[("mve-nominal", scn)]["nrmse"]
            assert r["status"] != "ok" or r["nrmse"] >= floor * (1 - 1e-6), (est, scn)
