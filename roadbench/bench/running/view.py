"""What a hidden run's sandbox sees of the host, decided by the trusted side without
importing a plugin: the read-only view (the Python installation, the import roots of
roadbench and of every plugin, ``PYTHONPATH`` and :data:`SANDBOX_PATH`), the system binds,
the plugins a run may load, and the check that the key and the run directory lie outside
it. :mod:`roadbench.bench.running.sandbox` builds the bubblewrap command from these."""

from __future__ import annotations

import importlib.metadata
import importlib.util
import os
import shutil
import sys
from pathlib import Path

__all__ = ["INSTALL_HINT", "SANDBOX_PATH", "require_bwrap", "sandbox_path", "view",
           "check_outside_view", "system_binds", "plugin_sources"]

INSTALL_HINT = ("a hidden run sandboxes every estimate with bubblewrap (bwrap), which is "
                "not installed: apt-get install bubblewrap")


def require_bwrap() -> str:
    """The path of ``bwrap``; :class:`~roadbench.bench.running.worker.SandboxError` with the
    install hint when it is not on ``PATH``."""
    from roadbench.bench.running.worker import SandboxError

    path = shutil.which("bwrap")
    if path is None:
        raise SandboxError(INSTALL_HINT)
    return path


def _top_level_roots() -> set[str]:
    """Import roots of roadbench and of every plugin, found without importing a plugin
    (``importlib.util.find_spec`` of top-level names; a ``ROADBENCH_PLUGIN_MODULES``
    module not on ``sys.path`` is looked for in the current directory, as at import)."""
    import roadbench

    roots = {str(Path(roadbench.__file__).resolve().parent)}
    names = {ep.module.split(".")[0]
             for ep in importlib.metadata.entry_points(group="roadbench")}
    extra = [m.strip().split(".")[0] for m in
             os.environ.get("ROADBENCH_PLUGIN_MODULES", "").split(",") if m.strip()]
    for name in [*names, *extra]:
        try:
            spec = importlib.util.find_spec(name)
        except (ImportError, ValueError):
            spec = None
        if spec is None:
            if name in extra:
                roots.add(os.getcwd())
            continue
        locs = list(spec.submodule_search_locations or []) or (
            [str(Path(spec.origin).parent)] if spec.origin else [])
        roots.update(str(Path(loc).resolve()) for loc in locs)
    return roots


#: Directories of plugins that only a sandbox imports from (``os.pathsep``-separated; a
#: submission's installed wheels, ``roadbench evaluate``): bound read-only and put first
#: on the sandbox's import path, never on the trusted process's.
SANDBOX_PATH = "ROADBENCH_SANDBOX_PATH"


def sandbox_path() -> list[str]:
    """The absolute directories of :data:`SANDBOX_PATH` that exist."""
    return [os.path.realpath(e) for e in os.environ.get(SANDBOX_PATH, "").split(os.pathsep)
            if e and os.path.isdir(e)]


def view() -> list[str]:
    """The host directories a sandbox sees read-only (besides ``/usr`` and the kernel
    copy): the Python installation and virtual environment, the import roots of roadbench
    and of the plugins, every absolute ``PYTHONPATH`` entry and the :data:`SANDBOX_PATH`
    directories; nested ones dropped."""
    paths = {os.path.realpath(sys.base_prefix), os.path.realpath(sys.prefix),
             str(Path(sys.prefix).absolute())}
    paths |= _top_level_roots()
    paths |= set(sandbox_path())
    paths |= {os.path.realpath(e) for e in os.environ.get("PYTHONPATH", "").split(
        os.pathsep) if e and os.path.isdir(e)}
    paths = {p for p in paths if os.path.isdir(p) and not p.startswith("/usr/")}
    keep: list[str] = []
    for p in sorted(paths, key=len):
        if not any(Path(p).is_relative_to(k) for k in keep):
            keep.append(p)
    return sorted(keep)


def check_outside_view(paths: dict[str, Path | str | None]) -> None:
    """:class:`~roadbench.bench.running.worker.SandboxError` if any of ``paths`` (what: path; the
    key file, the run directory) lies inside the sandbox's view."""
    from roadbench.bench.running.worker import SandboxError

    shown = [Path(p) for p in [*view(), "/usr"]]
    for what, p in paths.items():
        if p is None:
            continue
        real = Path(os.path.realpath(p))
        for v in shown:
            if real.is_relative_to(v):
                raise SandboxError(f"{what} {p} is inside {v}, which every sandboxed "
                                   "estimate can read: move it elsewhere")


def system_binds() -> list[str]:
    """bwrap arguments showing the host's system directories read-only (``/bin``, ``/lib``
    ... as binds, or as the symlinks they are) and the few ``/etc`` files a Python needs."""
    cmd: list[str] = []
    for d in ("/bin", "/sbin", "/lib", "/lib32", "/lib64", "/libx32"):
        if os.path.islink(d):
            cmd += ["--symlink", os.readlink(d), d]
        elif os.path.isdir(d):
            cmd += ["--ro-bind", d, d]
    for f in ("/etc/ld.so.cache", "/etc/localtime", "/etc/passwd", "/etc/group"):
        cmd += ["--ro-bind-try", f, f]
    return cmd


def plugin_sources() -> list[tuple[str, str]]:
    """Every plugin a run may load, without importing one: the ``roadbench`` entry points
    (``DISTRIBUTION:NAME`` from distribution metadata, this environment's and the
    :data:`SANDBOX_PATH` directories', filtered by ``ROADBENCH_PLUGINS`` as at load) and the
    ``ROADBENCH_PLUGIN_MODULES``, as ``(kind, name)``."""
    from roadbench.bench.running.plugins import _allowed, _canonical_dist

    wanted = os.environ.get("ROADBENCH_PLUGINS")
    allow = None if wanted is None else {w.strip() for w in wanted.split(",") if w.strip()}
    points = list(importlib.metadata.entry_points(group="roadbench"))
    for dist in importlib.metadata.distributions(path=sandbox_path()):  # metadata only
        points += [ep for ep in dist.entry_points if ep.group == "roadbench"]
    out = []
    for ep in points:
        if allow is not None and not _allowed(ep, allow):
            continue
        dist = getattr(ep, "dist", None)  # qualified, so a cell loads this one entry point
        name = ep.name if dist is None else f"{_canonical_dist(dist.metadata['Name'])}:{ep.name}"
        out.append(("entry_point", name))
    out += [("module", m.strip()) for m in os.environ.get("ROADBENCH_PLUGIN_MODULES", ""
                                                          ).split(",") if m.strip()]
    return list(dict.fromkeys(out))
