"""``roadbench submit``: the plugin author's side of a submission (``docs/submitting.md``).

From a plugin's directory (its ``pyproject.toml``, the package installed): read the
metadata the maintainers need (distribution, version, author, contact email, licence),
find the plugin's registered estimators, run the conformance kit on each, build the
plugin's wheel, run the quick suite locally, then write one bundle
(:mod:`roadbench.bundle`) and return its path and SHA-256. Bad metadata or a failed
conformance check raise :class:`SubmitError` before the wheel and the suite run.
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
import tempfile
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from roadbench._version import __version__
from roadbench.bundle import BundleError, bundle_name, check_manifest, write_bundle
from roadbench.scenarios import OFFICIAL_QUICK_SUITE

__all__ = ["SubmitError", "PluginMetadata", "read_metadata", "plugin_estimators",
           "conformance", "build_wheel", "quick_summary", "submit"]

#: The time stamp of every file of the built wheel (1980-01-01, the zip format's first
#: day), so the same sources give the same wheel bytes.
SOURCE_DATE_EPOCH = "315532800"


class SubmitError(ValueError):
    """A submission refused before any long work: the one-line reason."""


@dataclass(frozen=True)
class PluginMetadata:
    """What ``pyproject.toml`` says of the plugin (the manifest's identity fields)."""

    root: Path
    distribution: str
    version: str
    author: str
    contact: str
    license: str
    entry_points: dict[str, str]


def read_metadata(root: str | Path) -> PluginMetadata:
    """The plugin's metadata from ``root/pyproject.toml``; ``SubmitError`` naming every
    missing field (``[project]`` name, a static version, authors with a name and an email,
    a licence, a ``roadbench`` entry point)."""
    root = Path(root)
    path = root / "pyproject.toml"
    if not path.is_file():
        raise SubmitError(f"no pyproject.toml in {root}: run roadbench submit in the "
                          "plugin's directory (roadbench new-plugin writes one)")
    try:
        project = tomllib.loads(path.read_text()).get("project", {})
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise SubmitError(f"{path} is not valid TOML: {exc}") from None
    authors = [a for a in project.get("authors", []) if isinstance(a, dict)]
    name = next((str(a["name"]) for a in authors if a.get("name")), "")
    email = next((str(a["email"]) for a in authors if a.get("email")), "")
    lic = project.get("license", "")
    if isinstance(lic, dict):  # the older table form: {text = "..."} (or {file = ...})
        lic = lic.get("text", "")
    eps = project.get("entry-points", {}).get("roadbench", {})
    missing = [what for what, value in (
        ("[project] name", project.get("name")),
        ("[project] version (a static one)", project.get("version")),
        ("an author's name ([project] authors)", name),
        ("a contact email ([project] authors)", email),
        ("a licence ([project] license, an SPDX expression)", lic),
        ("a roadbench entry point ([project.entry-points.roadbench])", eps),
    ) if not value]
    if missing:
        raise SubmitError(f"{path} lacks " + "; ".join(missing) + ": nothing submitted")
    meta = PluginMetadata(root, str(project["name"]), str(project["version"]), name, email,
                          str(lic), {str(k): str(v) for k, v in eps.items()})
    try:
        check_manifest(_identity(meta) | {"roadbench_version": __version__, "wheel": "-",
                                          "estimators": [{"name": "-", "version": "-"}]})
    except BundleError as exc:
        raise SubmitError(f"{path}: {str(exc).replace('the manifest', 'the metadata')}"
                          ) from None
    return meta


def _identity(meta: PluginMetadata) -> dict[str, str]:
    return {"distribution": meta.distribution, "version": meta.version,
            "author": meta.author, "contact": meta.contact, "license": meta.license}


def plugin_estimators(meta: PluginMetadata) -> list[Any]:
    """The :class:`~roadbench.bench.running.plugins.EstimatorInfo` of every estimator the installed
    distribution registers, by name; ``SubmitError`` if it is not installed at this
    version or registers none."""
    import importlib.metadata as md

    from roadbench.bench.running.plugins import estimators, load_errors
    from roadbench.bundle import canonical_name

    try:
        installed = md.version(meta.distribution)
    except md.PackageNotFoundError:
        raise SubmitError(f"{meta.distribution} is not installed: pip install -e "
                          f"{meta.root} first") from None
    if installed != meta.version:
        raise SubmitError(f"{meta.distribution} {installed} is installed, pyproject.toml says "
                          f"{meta.version}: reinstall (pip install -e {meta.root})")
    for origin, err in load_errors():
        if meta.distribution in origin:
            raise SubmitError(f"the plugin failed to load: {origin}: {err}")
    dist = canonical_name(meta.distribution)
    found = [info for info in estimators().values()
             if "(" in info.origin and canonical_name(
                 info.origin.rsplit("(", 1)[1].split()[0]) == dist]
    if not found:
        raise SubmitError(f"{meta.distribution} registers no estimator (entry points "
                          f"{', '.join(meta.entry_points)})")
    return sorted(found, key=lambda i: i.name)


def conformance(infos: list[Any]) -> dict[str, list[str]]:
    """Run :func:`roadbench.testing.check_estimator` on every estimator; returns
    ``{estimator: names of the checks it passed}``, or ``SubmitError`` with the first
    failure."""
    from roadbench.testing import check_estimator, conformance_checks

    passed = {}
    for info in infos:
        try:
            check_estimator(info.cls)
            passed[info.name] = [str(c) for c in conformance_checks(info.cls)]
        except AssertionError as exc:
            lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
            raise SubmitError(f"{info.name} fails the conformance kit: "
                              + "; ".join(lines[:3])) from None
        except Exception as exc:  # an estimator that crashes the kit fails it too
            raise SubmitError(f"{info.name} fails the conformance kit: "
                              f"{type(exc).__name__}: {exc}") from None
    return passed


def build_wheel(root: Path, out: Path) -> Path:
    """Build the plugin's wheel from ``root`` into ``out`` with fixed file times (pip's
    build isolation fetches the declared build backend); returns its path."""
    env = {**os.environ, "SOURCE_DATE_EPOCH": SOURCE_DATE_EPOCH}
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet",
                        "--wheel-dir", str(out), str(root)], capture_output=True, text=True,
                       env=env)
    wheels = sorted(out.glob("*.whl"))
    if r.returncode != 0 or len(wheels) != 1:
        tail = " ".join((r.stderr or r.stdout).strip().splitlines()[-3:])
        raise SubmitError(f"building the wheel of {root} failed: {tail}")
    return wheels[0]


def _sig(x: float) -> float | None:
    """``x`` to 6 significant digits (None for NaN): the summary's figures."""
    return None if x != x else float(f"{x:.6g}")


def quick_summary(run_dir: Path, names: list[str]) -> dict[str, Any]:
    """Per estimator of ``names``: scenarios, ok, not applicable (a sensor grade it does
    not serve: its ``requires``), failed, median nRMSE and median parameter error (%) of
    its rows in ``run_dir`` (accuracy only: no timing, so the summary of deterministic
    estimators is reproducible)."""
    import pandas as pd

    from roadbench.bench.reporting.leaderboard import load_results

    df = load_results(run_dir)
    out: dict[str, Any] = {}
    for name in names:
        rows = df[df["estimator"] == name]
        ok = rows[rows["status"] == "ok"]
        na = int((rows["status"] == "not applicable").sum())
        out[name] = {
            "scenarios": int(len(rows)), "ok": int(len(ok)), "not_applicable": na,
            "failed": int(len(rows) - len(ok) - na),
            "nrmse_median": _sig(float(pd.to_numeric(ok["nrmse"]).median())) if len(ok)
            else None,
            "param_error_pct_median": _sig(float(pd.to_numeric(
                ok["param_error_pct"], errors="coerce").median())) if len(ok) else None,
        }
    return out


def submit(root: str | Path = ".", out: str | Path | None = None,
           suite: str = OFFICIAL_QUICK_SUITE,
           jobs: int | None = None, progress: bool = True) -> tuple[Path, str, dict[str, Any]]:
    """Check, build and bundle the plugin in ``root``; returns ``(bundle path, bundle
    SHA-256, manifest)``. The bundle goes to ``out`` (a file, or a directory for the
    default name; default ``root/dist``)."""
    meta = read_metadata(root)
    infos = plugin_estimators(meta)
    names = [i.name for i in infos]
    target = Path(out) if out is not None else Path(root) / "dist"
    if target.is_dir() or out is None:
        target = target / bundle_name(meta.distribution, meta.version)
    if out is not None and not target.parent.is_dir():
        raise SubmitError(f"cannot write the bundle {target}: directory {target.parent} "
                          "does not exist")
    if progress:
        print(f"conformance: {', '.join(names)} ...", flush=True)
    checks = conformance(infos)
    with tempfile.TemporaryDirectory(prefix="roadbench-submit-") as tmp:
        if progress:
            print("building the wheel ...", flush=True)
        wheel = build_wheel(Path(meta.root), Path(tmp) / "wheel")
        if progress:
            print(f"the {suite} suite ...", flush=True)
        run_dir = Path(tmp) / "run"
        cmd = [sys.executable, "-m", "roadbench.cli", "run", "--suite", suite,
               *[a for n in names for a in ("--estimator", n)], "--no-reference",
               "--no-oracle", "--out", str(run_dir), "--quiet"]
        if jobs:
            cmd += ["--jobs", str(jobs)]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            tail = " ".join(r.stderr.strip().splitlines()[-2:])
            raise SubmitError(f"the {suite} suite did not run: {tail}")
        summary = quick_summary(run_dir, names)
        failed = [n for n, s in summary.items() if s["ok"] == 0]
        if failed:
            raise SubmitError(f"no estimate of {', '.join(failed)} succeeded on the {suite} "
                              f"suite (roadbench run --suite {suite} shows why): nothing "
                              "submitted")
        manifest = {
            **_identity(meta),
            "estimators": [{"name": i.name, "version": str(i.version),
                            "description": i.description} for i in infos],
            "roadbench_version": __version__,
            "python": platform.python_version(),
            "wheel": wheel.name,
            "wheel_sha256": None,  # filled below, from the wheel's bytes
            "conformance": {"passed": True, "checks": checks},
            "local_run": {"suite": suite, "estimators": summary},
        }
        data = wheel.read_bytes()
        from roadbench.bundle import sha256_hex

        manifest["wheel_sha256"] = sha256_hex(data)
        target.parent.mkdir(parents=True, exist_ok=True)  # the default DIR/dist
        sha = write_bundle(target, manifest, {wheel.name: data})
    return target, sha, manifest
