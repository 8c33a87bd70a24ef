"""The evaluation environment of ``roadbench evaluate``: a fresh virtual environment from
the lock and the bundle's wheels, installed offline (:func:`build_environment`), and the
two places the submission's code runs, always confined: discovery and the conformance kit
(:func:`probe`, through :func:`run_untrusted`) and the hidden run
(:func:`run_hidden_suite`)."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import urlparse
from urllib.request import url2pathname

from roadbench.bench.running.view import SANDBOX_PATH, system_binds
from roadbench.bundle import Bundle, canonical_name

__all__ = ["EvaluateError", "Limits", "LOCK", "MAX_PROBE_OUTPUT", "pinned_requirements",
           "build_environment", "offline_prefix", "confined_prefix", "probe", "run_untrusted",
           "run_hidden_suite"]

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
