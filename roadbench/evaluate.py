"""``roadbench evaluate``: the maintainers' side of a submission (``docs/submitting.md``).

``evaluate(bundle, key, board)``:

1. verifies the bundle in memory (:func:`roadbench.bundle.read_bundle`: caps, plain member
   names, wheels only, every SHA-256) and checks the board's season (its key fingerprint);
2. returns at once if the board already holds this bundle for this key and suite (the
   content key: the bundle's SHA-256, the key fingerprint, the suite);
3. builds a fresh virtual environment from the lock (``requirements/lock.txt`` or a given
   file; without one, the pins of roadbench's runtime dependencies in this environment)
   with ``pip install --no-index --only-binary :all:`` from a wheelhouse and the bundle's
   wheels: nothing is fetched, nothing is built, no ``setup.py`` runs, and the bundle's
   wheels may not change a pinned package;
4. discovers the plugin's estimators and runs the conformance kit in that environment
   (:func:`probe`), comparing names and versions with the manifest;
5. runs the hidden suite there (:func:`run_hidden_suite`) under the published limits;
6. only when every step succeeded: adds the new rows to the board's own files, writes the
   provenance record ``BOARD/submissions/<bundle sha256>.json`` and re-publishes the board.

Every failure returns an :class:`Evaluation` with a status and a one-line reason, and
leaves the board's files as they were (the work directory keeps the logs).

Code of the bundle runs only through :func:`run_untrusted` (discovery, conformance) and
:func:`run_hidden_suite` (the hidden run): these two calls are where the bubblewrap
sandbox of hidden runs plugs in.
"""

from __future__ import annotations

import json
import os
import platform
import re
import shutil
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import urlparse
from urllib.request import url2pathname

from roadbench._version import __version__
from roadbench.bench.running.sandbox import SANDBOX_PATH, system_binds
from roadbench.bundle import Bundle, BundleError, canonical_name, read_bundle, sha256_hex

__all__ = ["Limits", "Evaluation", "EvaluateError", "evaluate", "pinned_requirements",
           "probe", "run_untrusted", "run_hidden_suite", "SUBMISSIONS"]

#: The board's directory of provenance records, one per published bundle.
SUBMISSIONS = "submissions"
#: Bytes read from an untrusted process's standard output (more: the step fails).
MAX_PROBE_OUTPUT = 64 * 1024
#: The lock file of the evaluation environment, relative to the source tree.
LOCK = Path("requirements") / "lock.txt"


class EvaluateError(ValueError):
    """Bad input of ``roadbench evaluate`` (exit 2, before any work)."""


@dataclass(frozen=True)
class Limits:
    """The published limits of an official evaluation (``docs/submitting.md``)."""

    wall_s: float = 600.0  #: wall-clock seconds per estimate (``roadbench run --timeout``)
    memory_gib: float = 6.0  #: address space per estimate, GiB (``--memory-limit``)
    probe_s: float = 600.0  #: seconds for discovery and the conformance kit together
    install_s: float = 900.0  #: seconds for building the environment


@dataclass
class Evaluation:
    """The outcome: ``status`` (``published``, ``already-published``, ``invalid-bundle``,
    ``install-failed``, ``conformance-failed``, ``run-failed``), a one-line ``detail``,
    the provenance record when published, and the work directory (logs)."""

    status: str
    bundle_sha256: str
    detail: str
    record: dict[str, Any] | None = None
    work: Path | None = None
    counts: dict[str, dict[str, int]] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status in ("published", "already-published")


# --------------------------------------------------------------------------- environment
def _requirement_name(text: str) -> str | None:
    m = re.match(r"\s*([A-Za-z0-9][A-Za-z0-9._-]*)", text)
    return m.group(1) if m else None


def pinned_requirements() -> list[str]:
    """``name==version`` of every installed distribution roadbench needs at run time
    (its requirements without extras, transitively), sorted: the evaluation environment
    when there is no lock file."""
    import importlib.metadata as md

    seen: dict[str, str] = {}
    todo = ["roadbench"]
    while todo:
        name = todo.pop()
        try:
            dist = md.distribution(name)
        except md.PackageNotFoundError:
            continue  # a marker excluded it here (e.g. another platform)
        key = canonical_name(dist.metadata["Name"])
        if key in seen:
            continue
        seen[key] = dist.version
        for req in dist.requires or []:
            if "extra ==" in req.replace("extra==", "extra =="):
                continue
            dep = _requirement_name(req)
            if dep:
                todo.append(dep)
    seen.pop("roadbench", None)
    return sorted(f"{n}=={v}" for n, v in seen.items())


def _source_root() -> Path | None:
    import roadbench

    root = Path(roadbench.__file__).resolve().parent.parent
    return root if (root / "pyproject.toml").is_file() else None


def _pip_env() -> dict[str, str]:
    """The environment of every pip call: no user or site configuration, no index."""
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("PIP_", "PYTHON")) and k != "VIRTUAL_ENV"}
    env.update(PIP_CONFIG_FILE=os.devnull, PIP_NO_INDEX="1", PIP_DISABLE_PIP_VERSION_CHECK="1",
               PIP_NO_INPUT="1")
    return env


def _run_logged(cmd: list[str], log: Path, timeout: float, **kw: Any) -> int:
    """Run ``cmd`` (a trusted tool: venv, pip), appending its output to ``log``; returns
    its exit code (124 on timeout)."""
    with log.open("ab") as fh:
        fh.write(("$ " + " ".join(cmd) + "\n").encode())
        fh.flush()
        try:
            return subprocess.run(cmd, stdout=fh, stderr=subprocess.STDOUT, timeout=timeout,
                                  **kw).returncode
        except subprocess.TimeoutExpired:
            fh.write(f"timed out after {timeout:g} s\n".encode())
            return 124


def _last_error(log: Path) -> str:
    lines = [ln for ln in log.read_text(errors="replace").splitlines() if ln.strip()]
    err = [ln for ln in lines if "ERROR" in ln or "error" in ln.lower()]
    return " ".join((err or lines or ["(no output)"])[-1].split())[:300]


def build_environment(work: Path, bundle_dir: Path, bundle: Bundle, wheelhouse: Path,
                      requirements: list[str], roadbench_wheel: Path, limits: Limits
                      ) -> tuple[Path | None, str]:
    """A fresh venv in ``work/venv`` with the pinned ``requirements`` and roadbench from
    ``wheelhouse`` (the trusted environment), and the plugin's wheel from the bundle with
    the wheels it needs beyond that environment in ``work/plugin`` (the submission's
    directory), offline, wheels only; returns ``(its python, "")`` or ``(None, reason)``.

    The submission is resolved against the trusted environment (``pip install --dry-run``
    with that environment's versions as constraints) and then unpacked with ``--target``
    into its own directory, never into the trusted environment: a wheel's ``.pth`` file or
    a module shadowing a dependency cannot run in the trusted process, which does not have
    that directory on its path. Only the sandbox imports from it
    (:data:`roadbench.bench.running.sandbox.SANDBOX_PATH`)."""
    log = work / "install.log"
    venv = work / "venv"
    env = _pip_env()
    if _run_logged([sys.executable, "-m", "venv", str(venv)], log, limits.install_s) != 0:
        return None, f"could not create the environment: {_last_error(log)}"
    py = venv / "bin" / "python"
    reqs = work / "requirements.txt"
    reqs.write_text("\n".join(requirements) + "\n")
    hashed = any("--hash=" in r for r in requirements)
    offline = ["--no-index", "--only-binary", ":all:", "--no-cache-dir", "--find-links",
               str(wheelhouse)]
    steps = [
        [str(py), "-m", "pip", "install", "--quiet", *offline, "-r", str(reqs),
         *(["--require-hashes"] if hashed else [])],
        [str(py), "-m", "pip", "install", "--quiet", *offline, "--no-deps",
         str(roadbench_wheel)],
    ]
    for cmd in steps:
        if _run_logged(cmd, log, limits.install_s, env=env) != 0:
            return None, f"the locked environment did not install: {_last_error(log)}"
    frozen = subprocess.run([str(py), "-m", "pip", "freeze", "--all"], capture_output=True,
                            text=True, env=env, timeout=limits.install_s).stdout
    constraints = work / "constraints.txt"
    constraints.write_text(frozen)
    if _run_logged([str(py), "-m", "pip", "check"], log, limits.install_s, env=env) != 0:
        return None, f"the locked environment is inconsistent: {_last_error(log)}"
    # roadbench's kernels compiled once here, by trusted code alone, into the environment's
    # own cache: the sandboxes get verified copies (no sandboxed process writes it)
    warm = {k: v for k, v in env.items() if k != "NUMBA_CACHE_DIR"}
    if _run_logged([str(py), "-I", "-c", "from roadbench.estimation._kernels import "
                    "warm_up; warm_up()"], log, limits.install_s, env=warm) != 0:
        return None, f"roadbench's kernels did not compile: {_last_error(log)}"
    resolved = work / "resolve.json"
    cmd = [str(py), "-m", "pip", "install", "--quiet", "--dry-run", "--report",
           str(resolved), *offline, "--find-links", str(bundle_dir), "-c",
           str(constraints), str(bundle_dir / bundle.wheel_name)]
    if _run_logged(cmd, log, limits.install_s, env=env) != 0:
        return None, (f"the bundle did not install offline from its own wheels and the "
                      f"allowed ones: {_last_error(log)}")
    try:
        items = json.loads(resolved.read_text())["install"]
        wheels = [Path(url2pathname(urlparse(i["download_info"]["url"]).path))
                  for i in items]
    except (OSError, ValueError, KeyError, TypeError):
        return None, "the bundle's resolution could not be read"
    if not wheels or not all(w.suffix == ".whl" and w.is_file() for w in wheels):
        return None, "the bundle's resolution is not a set of local wheels"
    plugin = work / "plugin"
    cmd = [str(py), "-m", "pip", "install", "--quiet", *offline, "--no-deps",
           "--no-compile", "--target", str(plugin), *map(str, wheels)]
    if _run_logged(cmd, log, limits.install_s, env=env) != 0:
        return None, f"the bundle's wheels did not unpack: {_last_error(log)}"
    shadow = _shadowing(py, plugin, env)
    if shadow:
        return None, (f"the bundle's wheels hold top-level module(s) of the evaluation "
                      f"environment: {', '.join(shadow)} (a plugin may not replace them)")
    return py, ""


def _shadowing(py: Path, plugin: Path, env: dict[str, str]) -> list[str]:
    """Top-level modules of the unpacked ``plugin`` directory that the trusted
    environment of ``py`` already provides (found with ``importlib.util.find_spec``,
    which imports nothing at the top level): on the sandbox's path they would replace
    roadbench or a dependency for the sandboxed code."""
    names = sorted({(f.stem if f.suffix in (".py", ".so", ".pyd") else f.name).split(".")[0]
                    for f in plugin.iterdir()
                    if not f.name.endswith((".dist-info", ".data")) and
                    f.name not in ("bin", "__pycache__")})
    if not names:
        return []
    out = subprocess.run([str(py), "-I", "-c", "import importlib.util, sys; print(' '.join("
                          "n for n in sys.argv[1:] if importlib.util.find_spec(n)))", *names],
                         capture_output=True, text=True, env=env, timeout=120)
    return out.stdout.split() if out.returncode == 0 else ["(the check failed)"]


# --------------------------------------------------------------------------- untrusted code
def offline_prefix() -> list[str]:
    """The command prefix that runs a process, and all it starts, with no network: a new,
    empty network namespace from bubblewrap (everything else as it is); ``EvaluateError``
    when bubblewrap is not installed. A plugin that connects anywhere fails: the
    namespace's loopback is its own (a listening socket of this host is not there) and
    every other address is unreachable."""
    bwrap = shutil.which("bwrap")
    if bwrap is None:
        raise EvaluateError("roadbench evaluate runs submissions with no network through "
                            "bubblewrap (bwrap), which is not installed: apt-get install "
                            "bubblewrap")
    return [bwrap, "--unshare-net", "--dev-bind", "/", "/", "--die-with-parent", "--"]


def confined_prefix(py: Path, read_only: list[Path], writable: Path) -> list[str]:
    """The command prefix of the probe: bubblewrap with new user, pid, network, IPC and
    UTS namespaces, a fresh ``/tmp``, and of the host's files only the system directories,
    the Python installation of ``py``, ``read_only`` and the one ``writable`` directory.
    The key, the board, the drive cache and every other path are not there."""
    bwrap = offline_prefix()[0]
    cmd = [bwrap, "--unshare-all", "--die-with-parent", "--new-session", "--ro-bind",
           "/usr", "/usr"]
    cmd += system_binds()
    cmd += ["--proc", "/proc", "--dev", "/dev", "--tmpfs", "/tmp"]
    base = Path(subprocess.run([str(py), "-I", "-c", "import sys; print(sys.base_prefix)"],
                               capture_output=True, text=True, timeout=60,
                               env=_pip_env()).stdout.strip() or "/usr")
    for p in [base, *read_only]:
        if not p.resolve().is_relative_to("/usr"):
            cmd += ["--ro-bind", str(p.resolve()), str(p.resolve())]
            if p.absolute() != p.resolve():
                cmd += ["--ro-bind", str(p.resolve()), str(p.absolute())]
    cmd += ["--bind", str(writable), str(writable), "--chdir", str(writable), "--"]
    return cmd


#: What runs inside the evaluation environment to discover the plugin's estimators and run
#: the conformance kit: it prints one JSON object (names, versions, failures) and nothing
#: else on its standard output.
PROBE = r"""
import contextlib, io, json, sys
dist = sys.argv[1]
out = {"estimators": [], "errors": [], "failures": {}}
with contextlib.redirect_stdout(io.StringIO()):
    from roadbench.bench.running.plugins import estimators, load_errors
    from roadbench.testing import check_estimator
    import re
    canon = lambda s: re.sub(r"[-_.]+", "-", s).lower()
    out["errors"] = [f"{o}: {e}" for o, e in load_errors()]
    for info in sorted(estimators().values(), key=lambda i: i.name):
        if "(" not in info.origin:
            continue
        if canon(info.origin.rsplit("(", 1)[1].split()[0]) != canon(dist):
            continue
        out["estimators"].append({"name": info.name, "version": str(info.version)})
        try:
            check_estimator(info.cls)
        except BaseException as exc:
            out["failures"][info.name] = " ".join(str(exc).split())[:500]
sys.stdout.write(json.dumps(out))
"""


def run_untrusted(argv: list[str], cwd: Path, timeout: float, memory_bytes: int,
                  env: dict[str, str], prefix: list[str] | None = None
                  ) -> tuple[int, bytes]:
    """Run code of a bundle (``argv``, in its environment): returns ``(exit code, at most
    MAX_PROBE_OUTPUT + 1 bytes of its standard output)``; exit code 124 on timeout.

    This is the only place the discovery and the conformance kit of a bundle run: a child
    process under ``prefix`` (:func:`confined_prefix`; without one, :func:`offline_prefix`,
    no network), with an address-space limit, a timeout, a scrubbed environment and its
    own empty working directory."""
    import resource

    def limit() -> None:  # in the child, before exec
        resource.setrlimit(resource.RLIMIT_AS, (memory_bytes, memory_bytes))
        os.setsid()

    proc = subprocess.Popen([*(prefix or offline_prefix()), *argv], cwd=cwd, env=env,
                            stdin=subprocess.DEVNULL,
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                            preexec_fn=limit)
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, 9)
        proc.wait()
        return 124, b""
    return proc.returncode, out[:MAX_PROBE_OUTPUT + 1]


def _child_env(work: Path) -> dict[str, str]:
    home = work / "home"
    home.mkdir(exist_ok=True)
    # the drive cache holds the hidden truths: the trusted user's alone (a hidden run as
    # root drops its workers to another user, who must not read it)
    (work / "cache").mkdir(mode=0o700, exist_ok=True)
    keep = {k: os.environ[k] for k in ("LANG", "LC_ALL", "TZ") if k in os.environ}
    return {**keep, "PATH": "/usr/bin:/bin", "HOME": str(home), "TMPDIR": str(home),
            "ROADBENCH_CACHE": str(work / "cache"), "PYTHONNOUSERSITE": "1"}


def _copy_kernels(py: Path, dest: Path) -> None:
    """A copy of the trusted environment's compiled kernels in ``dest``, laid out as
    numba's ``NUMBA_CACHE_DIR`` locator expects (``<dir>_<sha1 of its path>``), so that
    the probe loads them instead of compiling; the probe may write the copy, never the
    environment's own cache."""
    import hashlib

    out = subprocess.run([str(py), "-I", "-c", "import os, roadbench.estimation as e; "
                          "print(os.path.dirname(os.path.realpath(e.__file__)))"],
                         capture_output=True, text=True, env=_pip_env(), timeout=120)
    src = Path(out.stdout.strip())
    if out.returncode != 0 or not src.is_dir():
        return
    sub = dest / f"{src.name}_{hashlib.sha1(str(src).encode()).hexdigest()}"
    sub.mkdir(parents=True, exist_ok=True)
    from roadbench.estimation._kernels import CACHE_FILES

    for pattern in CACHE_FILES:
        for f in (src / "__pycache__").glob(pattern):
            shutil.copyfile(f, sub / f.name)


def probe(py: Path, bundle: Bundle, work: Path, limits: Limits) -> str:
    """Discovery and the conformance kit in the evaluation environment: ``""`` when the
    estimators found are exactly the manifest's (names and versions) and all pass, else
    the reason."""
    cwd = work / "probe"
    cwd.mkdir(exist_ok=True)
    plugin = work / "plugin"
    venv = py.parent.parent
    _copy_kernels(py, cwd / "numba")
    env = {"PATH": "/usr/bin:/bin", "HOME": "/tmp", "TMPDIR": "/tmp", "LANG": "C.UTF-8",
           "ROADBENCH_CACHE": "/tmp/cache", "NUMBA_CACHE_DIR": str(cwd / "numba"),
           "PYTHONNOUSERSITE": "1", "VIRTUAL_ENV": str(venv), "PYTHONPATH": str(plugin)}
    code, out = run_untrusted([str(py), "-s", "-c", PROBE, bundle.manifest["distribution"]],
                              cwd, limits.probe_s, int(limits.memory_gib * 2**30), env,
                              confined_prefix(py, [venv, plugin], cwd))
    if code == 124:
        return f"discovery and the conformance kit took more than {limits.probe_s:g} s"
    if code != 0:
        return f"discovery and the conformance kit crashed (exit {code})"
    if len(out) > MAX_PROBE_OUTPUT:
        return f"the discovery step wrote more than {MAX_PROBE_OUTPUT} bytes"
    try:
        found = json.loads(out.decode("utf-8"))
        names = {str(e["name"])[:100]: str(e["version"])[:100] for e in found["estimators"]}
        failures = {str(k)[:100]: str(v)[:500] for k, v in dict(found["failures"]).items()}
    except (UnicodeDecodeError, ValueError, KeyError, TypeError) as exc:
        return f"the discovery step's answer is malformed ({type(exc).__name__})"
    declared = {e["name"]: e["version"] for e in bundle.manifest["estimators"]}
    if names != declared:
        return (f"the installed plugin registers {sorted(names.items()) or 'no estimator'}, "
                f"the manifest declares {sorted(declared.items())}")
    if failures:
        name, why = sorted(failures.items())[0]
        return f"{name} fails the conformance kit: {why[:300]}{_hint(why, limits)}"
    return ""


_NETWORK = re.compile(r"raised (Connection\w*Error|gaierror|socket\.\w+|URLError|"
                      r"\w*(Timeout|Connect)\w*Error)|Errno (101|111|113|-2|-3)\b")


def _hint(why: str, limits: Limits) -> str:
    """What a failure of the conformance kit most likely met, in the author's terms."""
    if _NETWORK.search(why):
        return " (an evaluation has no network: docs/submitting.md, 'What is evaluated')"
    if "raised MemoryError" in why:
        return (f" (the memory limit is {limits.memory_gib:g} GiB of address space per "
                "estimate: docs/submitting.md, 'What is evaluated')")
    return ""


def run_hidden_suite(py: Path, names: list[str], key: Path, suite: str, out: Path,
                     work: Path, limits: Limits, jobs: int | None = None,
                     scenarios: list[str] | None = None) -> tuple[int, str]:
    """The official hidden run of ``names`` on ``suite`` in the evaluation environment
    (``roadbench run --secret-key``), rows in ``out``; returns ``(exit code, reason)``.

    The trusted run has the trusted environment alone on its path; the submission's
    directory is on the sandbox's (:data:`~roadbench.bench.running.sandbox.SANDBOX_PATH`), where
    discovery and every estimate run. The whole run has no network
    (:func:`offline_prefix`)."""
    cmd = [*offline_prefix(), str(py.parent / "roadbench"), "run", "--secret-key", str(key),
           *(["--suite", suite] if scenarios is None else
             [a for i in scenarios for a in ("--scenario", i)]),
           *[a for n in names for a in ("--estimator", n)], "--no-reference", "--no-oracle",
           "--timeout", f"{limits.wall_s:g}", "--memory-limit", f"{limits.memory_gib:g}",
           "--out", str(out), "--quiet"]
    if jobs:
        cmd += ["--jobs", str(jobs)]
    log = work / "run.log"
    env = {**_child_env(work), "VIRTUAL_ENV": str(py.parent.parent),
           SANDBOX_PATH: str(work / "plugin")}
    budget = limits.wall_s * 4 * 1000  # the run's own timeouts end every estimate first
    code = _run_logged(cmd, log, budget, env=env, cwd=work, stdin=subprocess.DEVNULL)
    return code, "" if code == 0 else f"the hidden run exited {code}: {_last_error(log)}"


def _why_rows(rows: Any, name: str) -> str:
    """``name: 5 × failed: the estimator exceeded its memory limit`` (the hidden rows'
    fixed error texts, :data:`roadbench.bench.running.sandbox.ERRORS`, counted)."""
    mine = rows[rows["estimator"] == name]
    errors = mine["error"].fillna("").astype(str) if "error" in mine else None
    if errors is None:
        return f"{name}: {len(mine)} row(s) without a result"
    parts = [f"{c} × {e or s}" for (s, e), c in
             mine.assign(error=errors).groupby(["status", "error"]).size().items()]
    return f"{name}: {', '.join(parts)}"


# --------------------------------------------------------------------------- the board
def _board_frames(board: Path, store: Path, key: Any):
    """The rows the board is published from: its public rows (``baseline.csv``) and the
    season's hidden rows, read from the private ``store`` (verified under ``key``)."""
    import pandas as pd

    from roadbench.bench.reporting.leaderboard import load_results
    from roadbench.bench.running.store import RESULTS_FILE

    frames = [load_results(board / "baseline.csv")] if (board / "baseline.csv").is_file() \
        else []
    if (store / RESULTS_FILE).is_file():
        frames.append(load_results(store, secret=key))
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def _board_fingerprints(df) -> list[str]:
    from roadbench.bench.reporting.evaluations import fingerprints

    return fingerprints(df) if len(df) else []


def _publish_or_restore(board: Path, df: Any, backup: Path, publish: Any) -> None:
    """``publish(df, board)``; if it raises, the board's top-level files and plots are
    put back as they were (copied to ``backup`` first) and the error re-raised."""
    backup.mkdir()
    saved = [f for f in board.iterdir() if f.is_file()]
    for f in saved:
        shutil.copy2(f, backup / f.name)
    if (board / "plots").is_dir():
        shutil.copytree(board / "plots", backup / "plots")
    try:
        publish(df, board)
    except BaseException:
        for f in board.iterdir():
            if f.is_file() and not (backup / f.name).exists():
                f.unlink()
        for f in saved:
            shutil.copy2(backup / f.name, f)
        if (backup / "plots").is_dir():
            shutil.rmtree(board / "plots", ignore_errors=True)
            shutil.copytree(backup / "plots", board / "plots")
        raise


def _add_to_store(store: Path, rows: list[dict], key: Any, board: Path, backup: Path
                  ) -> None:
    """Append the new hidden ``rows`` to the season's store and read it back verified;
    if that fails, the store and the board (from ``backup``) are put back as they were
    and the error re-raised."""
    from roadbench.bench.running.store import RESULTS_FILE, ResultsStore

    path = store / RESULTS_FILE
    before = path.read_bytes() if path.is_file() else None
    try:
        out = ResultsStore(store, secret=key)
        for row in rows:
            out.append(row)
        ResultsStore(store, secret=key).read()
    except BaseException:
        if before is None:
            path.unlink(missing_ok=True)
        else:
            path.write_bytes(before)
        for f in board.iterdir():
            if f.is_file() and not (backup / f.name).exists():
                f.unlink()
        for f in backup.iterdir():
            if f.is_file():
                shutil.copy2(f, board / f.name)
        if (backup / "plots").is_dir():
            shutil.rmtree(board / "plots", ignore_errors=True)
            shutil.copytree(backup / "plots", board / "plots")
        raise


def _record_path(board: Path, sha: str) -> Path:
    return board / SUBMISSIONS / f"{sha}.json"


def _find_record(board: Path, sha: str, fingerprint: str, suite: str) -> dict | None:
    p = _record_path(board, sha)
    if not p.is_file():
        return None
    rec = json.loads(p.read_text())
    same = rec.get("key_fingerprint") == fingerprint and rec.get("suite") == suite
    return rec if same else None


def evaluate(bundle_path: str | Path, key_path: str | Path, board: str | Path, *,
             store: str | Path | None = None, first: int | None = None,
             work: str | Path | None = None, suite: str = "standard",
             wheelhouse: str | Path | None = None, lock: str | Path | None = None,
             roadbench_wheel: str | Path | None = None, limits: Limits | None = None,
             jobs: int | None = None, season: str | None = None) -> Evaluation:
    """Evaluate a submission bundle and publish it on ``board`` (module docstring).

    ``store`` is the season's hidden results (a run directory of ``roadbench run
    --secret-key``, kept private: the board publishes aggregates only); the new rows are
    added to it once the board is published. ``first`` evaluates the first ``first``
    scenarios of ``suite`` only (a trial evaluation; the official one is the whole suite).
    ``EvaluateError`` for bad input (before any work); every other failure is the
    returned :class:`Evaluation`'s status."""
    from roadbench.scenarios.secret import SecretKey

    offline_prefix()  # bubblewrap is there, before any work
    limits = limits or Limits()
    board = Path(board)
    if not board.is_dir():
        raise EvaluateError(f"--board {board} is not a directory")
    key = SecretKey.load(key_path)
    if wheelhouse is None or not Path(wheelhouse).is_dir():
        raise EvaluateError(f"--wheelhouse {wheelhouse} is not a directory of wheels (the "
                            "allow-list of docs/submitting.md)")
    wheelhouse = Path(wheelhouse).resolve()
    lock = Path(lock) if lock else (_source_root() / LOCK if _source_root() else None)
    if lock is not None and lock.is_file():
        requirements = [ln.strip() for ln in lock.read_text().replace("\\\n", " ").splitlines()
                        if ln.strip() and not ln.lstrip().startswith("#")]
        lock_desc = {"lock": str(lock), "lock_sha256": sha256_hex(lock.read_bytes())}
    else:
        requirements = pinned_requirements()
        lock_desc = {"lock": None, "pinned": requirements}
    if roadbench_wheel is None or not Path(roadbench_wheel).is_file():
        raise EvaluateError(f"--roadbench-wheel {roadbench_wheel} is not a file (python -m "
                            "build gives one)")
    roadbench_wheel = Path(roadbench_wheel).resolve()
    from roadbench.scenarios.suites import SUITES, suite_ids

    if suite not in SUITES:
        raise EvaluateError(f"unknown suite {suite!r}; known: {', '.join(SUITES)}")
    if store is None or not Path(store).is_dir():
        raise EvaluateError(f"--store {store} is not a directory (the season's hidden "
                            "results: roadbench run --secret-key KEY --out DIR)")
    store = Path(store).resolve()
    ids = suite_ids(suite)
    if first is not None:
        if not 1 <= first <= len(ids):
            raise EvaluateError(f"--first {first}: the suite {suite!r} has {len(ids)} "
                                "scenarios")
        ids = ids[:first]
    scope = suite if first is None else f"{suite}[:{first}]"
    try:
        df = _board_frames(board, store, key)
    except (ValueError, OSError) as exc:
        raise EvaluateError(f"the board or its store cannot be read: {exc}") from None
    prints = _board_fingerprints(df)
    if prints and prints != [key.fingerprint]:
        raise EvaluateError(f"the board {board} is the season of key {prints[0]}; this key "
                            f"is {key.fingerprint}")
    try:
        bundle = read_bundle(bundle_path)
    except BundleError as exc:
        sha = sha256_hex(Path(bundle_path).read_bytes()) if Path(bundle_path).is_file() and \
            Path(bundle_path).stat().st_size < 2**30 else ""
        return Evaluation("invalid-bundle", sha, str(exc))
    done = _find_record(board, bundle.sha256, key.fingerprint, scope)
    if done is not None:
        return Evaluation("already-published", bundle.sha256,
                          f"published on {done.get('evaluated_utc', '?')}: nothing done",
                          done)
    names = bundle.estimator_names
    on_board = set(df["estimator"].astype(str)) if len(df) else set()
    taken = sorted(set(names) & on_board)
    if taken:
        return Evaluation("invalid-bundle", bundle.sha256,
                          f"estimator name(s) {', '.join(taken)} already on the board "
                          "(withdraw the earlier submission first)")
    work = Path(work) if work else Path("evaluations")
    work = (work / bundle.sha256[:16]).resolve()
    if work.exists():
        shutil.rmtree(work)  # an earlier, unfinished evaluation of this bundle: ours
    work.mkdir(parents=True)
    work.chmod(0o711)  # a hidden run as root drops its workers to 'nobody': they traverse it
    bundle_dir = work / "bundle"
    bundle_dir.mkdir()
    for name, blob in bundle.files.items():  # names checked: plain file names
        (bundle_dir / name).write_bytes(blob)
    report = {"bundle_sha256": bundle.sha256, "contact": bundle.manifest["contact"]}

    def fail(status: str, detail: str, **extra: Any) -> Evaluation:
        (work / "report.json").write_text(json.dumps(
            {**report, "status": status, "detail": detail, **extra}, indent=2) + "\n")
        return Evaluation(status, bundle.sha256, detail, work=work, **extra)

    t0 = time.time()
    py, why = build_environment(work, bundle_dir, bundle, wheelhouse, requirements,
                                roadbench_wheel, limits)
    if py is None:
        return fail("install-failed", why)
    why = probe(py, bundle, work, limits)
    if why:
        return fail("conformance-failed", why)
    run_dir = work / "run"
    code, why = run_hidden_suite(py, names, Path(key_path).resolve(), suite, run_dir, work,
                                 limits, jobs, None if first is None else ids)
    if code != 0:
        return fail("run-failed", why)
    import pandas as pd

    from roadbench.bench.reporting.leaderboard import load_results, publish
    from roadbench.bench.running.store import ResultsStore, UnverifiedRowsError

    try:
        rows = load_results(run_dir, secret=key)
        raw = [r for r in ResultsStore(run_dir, secret=key).latest().values()
               if r.get("estimator") in names]
    except (ValueError, OSError, UnverifiedRowsError) as exc:
        return fail("run-failed", f"the hidden run's rows do not verify: {exc}")
    new = rows[rows["estimator"].isin(names)].reset_index(drop=True)
    counts = {n: {str(s): int(c) for s, c in new[new["estimator"] == n]["status"]
                  .value_counts().items()} for n in names}
    wrong = set(new.get("key_fingerprint", pd.Series(dtype=str)).astype(str)) - {
        key.fingerprint}
    if wrong or not len(new):
        return fail("run-failed", "the hidden run wrote no rows of this key", counts=counts)
    dead = [n for n in names if counts[n].get("ok", 0) == 0]
    if dead:
        return fail("run-failed", f"no estimate of {', '.join(dead)} succeeded "
                    f"({'; '.join(_why_rows(new, n) for n in dead)})", counts=counts)
    freeze, mine = (subprocess.run([str(py), "-m", "pip", "list", "--format=freeze", *args],
                                   capture_output=True, text=True, env=_pip_env()
                                   ).stdout.splitlines()
                    for args in ([], ["--path", str(work / "plugin")]))
    record = {
        "bundle_sha256": bundle.sha256,
        "distribution": bundle.manifest["distribution"],
        "version": bundle.manifest["version"],
        "author": bundle.manifest["author"],
        "license": bundle.manifest["license"],
        "estimators": bundle.manifest["estimators"],
        "wheel_sha256": sha256_hex(bundle.files[bundle.wheel_name]),
        "key_fingerprint": key.fingerprint,
        "season": season or key.fingerprint,
        "suite": scope,
        "scenarios": len(ids),
        "rows": counts,
        "limits": asdict(limits),
        "environment": {"roadbench": __version__, "python": platform.python_version(),
                        "platform": platform.platform(), "packages": sorted(freeze),
                        "submission_packages": sorted(mine),
                        **lock_desc},
        "evaluated_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "evaluation_s": round(time.time() - t0, 1),
    }
    _publish_or_restore(board, pd.concat([df, new], ignore_index=True), work / "board-before",
                        publish)
    _add_to_store(store, raw, key, board, work / "board-before")
    p = _record_path(board, bundle.sha256)
    p.parent.mkdir(exist_ok=True)
    tmp = p.with_name(p.name + ".part")
    tmp.write_text(json.dumps(record, indent=2, sort_keys=True) + "\n")
    tmp.replace(p)
    (work / "report.json").write_text(json.dumps(
        {**report, "status": "published", "record": str(p)}, indent=2) + "\n")
    return Evaluation("published", bundle.sha256, f"{len(new)} hidden row(s) of "
                      f"{', '.join(names)} published on {board}", record, work, counts)
