"""Plugin discovery and the estimator registry.

Plugins are modules registered under the entry-point group ``roadbench`` (the built-in
baselines go through exactly the same mechanism as third-party packages). They are
loaded lazily, on the first call that needs them. A plugin that fails to import or to
register is recorded in :func:`load_errors` and skipped; two estimators with the same
name raise :class:`DuplicateEstimatorError` naming both origins.

``ROADBENCH_PLUGINS`` restricts what loads: a comma-separated list of entry-point names
(``baselines,example``), each optionally qualified by its distribution
(``roadbench:baselines`` loads the entry point ``baselines`` of the distribution
``roadbench`` only, not another package's of the same name); ``none`` loads no entry
points at all.
``ROADBENCH_PLUGIN_MODULES`` adds plugin modules by import name (comma-separated), e.g. a
module of your own under development, without packaging it. A module that ``sys.path``
does not find is looked for in the current directory (so ``my_estimator.py`` next to you
works, as for ``python -m``); worker processes inherit the variable and get the absolute
directories where the modules were found (:func:`plugin_module_paths`).
"""

from __future__ import annotations

import difflib
import importlib
import importlib.metadata
import importlib.util
import os
import re
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pluggy

from roadbench.bench.running import hookspecs
from roadbench.bench.running.estimator import Estimator

__all__ = [
    "EstimatorInfo",
    "DuplicateEstimatorError",
    "UnknownEstimatorError",
    "get_plugin_manager",
    "estimators",
    "get_estimator",
    "plugin_suites",
    "load_errors",
    "plugin_module_paths",
    "reset_plugins",
    "ENTRY_POINT_GROUP",
]

ENTRY_POINT_GROUP = "roadbench"
#: Names no plugin may take: the runner's own rows.
RESERVED_NAMES = frozenset({"reference"})


class DuplicateEstimatorError(RuntimeError):
    """Two plugins registered estimators with the same name."""


class UnknownEstimatorError(KeyError):
    """No registered estimator has this name."""

    def __str__(self) -> str:
        return str(self.args[0])


@dataclass(frozen=True)
class EstimatorInfo:
    """A registered estimator: its class and where it came from."""

    name: str
    version: str
    cls: type
    origin: str  # "entry point NAME (distribution VERSION)" or "module NAME"
    description: str


_pm: pluggy.PluginManager | None = None
_errors: list[tuple[str, str]] = []  # entry points / modules that failed to load
# failures of the register_* hooks, by hook: rebuilt with the registry, so a failure is
# reported once however often the registry is rebuilt (register_module, a duplicate)
_hook_errors: dict[str, list[tuple[str, str]]] = {"estimators": [], "suites": []}
_registry: dict[str, EstimatorInfo] | None = None
_suites: dict[str, tuple[Callable[[], list[str]], str, str]] | None = None
_module_paths: list[str] = []  # absolute sys.path roots of the ROADBENCH_PLUGIN_MODULES


def _origin(ep: importlib.metadata.EntryPoint) -> str:
    dist = getattr(ep, "dist", None)
    if dist is not None:
        return f"entry point {ep.name!r} ({dist.metadata['Name']} {dist.version})"
    return f"entry point {ep.name!r}"


def _canonical_dist(name: str) -> str:
    """A distribution name compared as packaging does (PEP 503: case, ``-_.`` alike)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def _allowed(ep: importlib.metadata.EntryPoint, allow: set[str]) -> bool:
    """True if ``ep`` is named in ``allow`` as ``NAME`` or as ``DISTRIBUTION:NAME``."""
    if ep.name in allow:
        return True
    dist = getattr(ep, "dist", None)
    if dist is None:
        return False
    qualified = f"{_canonical_dist(dist.metadata['Name'])}:{ep.name}"
    return any(":" in a and f"{_canonical_dist(a.split(':', 1)[0])}:{a.split(':', 1)[1]}"
               == qualified for a in allow)


def get_plugin_manager() -> pluggy.PluginManager:
    """The plugin manager with every loadable entry-point plugin registered."""
    global _pm
    if _pm is not None:
        return _pm
    pm = pluggy.PluginManager("roadbench")
    pm.add_hookspecs(hookspecs)
    wanted = os.environ.get("ROADBENCH_PLUGINS")
    allow = None
    if wanted is not None:
        allow = {w.strip() for w in wanted.split(",") if w.strip()}
        if allow == {"none"}:
            allow = set()
    for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        if allow is not None and not _allowed(ep, allow):
            continue
        try:
            module = ep.load()
            pm.register(module, name=_origin(ep))
        except Exception as exc:  # noqa: BLE001 - a broken plugin must not take us down
            _errors.append((_origin(ep), f"{type(exc).__name__}: {exc}"))
    extra = os.environ.get("ROADBENCH_PLUGIN_MODULES", "")
    for modname in (m.strip() for m in extra.split(",") if m.strip()):
        origin = f"module {modname!r} (ROADBENCH_PLUGIN_MODULES)"
        try:
            module = _import_plugin_module(modname)
            pm.register(module, name=origin)
        except Exception as exc:  # noqa: BLE001
            _errors.append((origin, f"{type(exc).__name__}: {exc}"))
    _pm = pm
    return pm


def _import_plugin_module(modname: str) -> object:
    """Import ``modname``; if ``sys.path`` does not find it, from the current directory.
    Records the absolute root it came from for the worker processes."""
    top = modname.split(".")[0]
    try:
        found = importlib.util.find_spec(top) is not None
    except (ImportError, ValueError):
        found = False
    cwd = os.getcwd()
    if not found and cwd not in sys.path:
        sys.path.append(cwd)  # appended: never shadows an installed module
    module = importlib.import_module(modname)
    root = getattr(module, "__file__", None)
    if root:
        root = Path(root).resolve().parent
        for _ in range(modname.count(".") + (1 if Path(module.__file__).name == "__init__.py"
                                             else 0)):
            root = root.parent
        if str(root) not in _module_paths:
            _module_paths.append(str(root))
    return module


def plugin_module_paths() -> list[str]:
    """Absolute directories from which the ``ROADBENCH_PLUGIN_MODULES`` were imported
    (what a worker process needs on its ``PYTHONPATH``)."""
    if os.environ.get("ROADBENCH_PLUGIN_MODULES", "").strip():
        get_plugin_manager()
    return list(_module_paths)


def register_module(module: object, name: str | None = None) -> None:
    """Register a plugin module or object directly (tests, notebooks); resets the registry."""
    global _registry, _suites
    label = name or f"module {getattr(module, '__name__', module)!r}"
    get_plugin_manager().register(module, name=label)
    _registry = None
    _suites = None


def _collect() -> dict[str, EstimatorInfo]:
    pm = get_plugin_manager()
    found: dict[str, EstimatorInfo] = {}
    errors = _hook_errors["estimators"]
    errors.clear()
    for impl in pm.hook.register_estimators.get_hookimpls():
        origin = impl.plugin_name
        registered: list[type] = []
        try:
            impl.function(register=registered.append)
        except Exception as exc:  # noqa: BLE001
            errors.append((origin, f"register_estimators failed: {type(exc).__name__}: {exc}"))
            continue
        for cls in registered:
            if not (isinstance(cls, type) and issubclass(cls, Estimator)) or not cls.name:
                errors.append((origin, f"{cls!r} is not a named roadbench.Estimator subclass"))
                continue
            if cls.name in RESERVED_NAMES:
                errors.append((origin, f"estimator name {cls.name!r} is reserved; skipped"))
                continue
            if cls.name in found:
                raise DuplicateEstimatorError(
                    f"estimator name {cls.name!r} is registered twice: by {found[cls.name].origin}"
                    f" and by {origin}"
                )
            found[cls.name] = EstimatorInfo(
                cls.name, str(cls.version), cls, origin, cls.description or ""
            )
    return found


def estimators() -> dict[str, EstimatorInfo]:
    """Every registered estimator, by name (loads the plugins on first use)."""
    global _registry
    if _registry is None:
        _registry = _collect()
    return _registry


def get_estimator(name: str) -> EstimatorInfo:
    """The registered estimator ``name``. Otherwise :class:`UnknownEstimatorError`, whose
    one-line message suggests close names, lists the registered ones and names every
    plugin that failed to load, with why."""
    reg = estimators()
    if name not in reg:
        parts = [f"unknown estimator {name!r}"]
        close = difflib.get_close_matches(name, list(reg), n=3, cutoff=0.6)
        if close:
            parts.append("did you mean " + " or ".join(repr(c) for c in close) + "?")
        parts.append(f"registered: {', '.join(sorted(reg)) or 'none'}")
        errors = load_errors()
        if errors:
            parts.append("plugin(s) that failed to load: " + "; ".join(
                f"{origin}: {err}" for origin, err in errors))
        raise UnknownEstimatorError("; ".join(parts))
    return reg[name]


def plugin_suites() -> dict[str, tuple[Callable[[], list[str]], str, str]]:
    """Suites registered by plugins: ``{name: (ids, description, origin)}``."""
    global _suites
    if _suites is None:
        pm = get_plugin_manager()
        _suites = {}
        _hook_errors["suites"].clear()
        for impl in pm.hook.register_suites.get_hookimpls():
            def reg(name, ids, description="", origin=impl.plugin_name):
                _suites[name] = (ids, description, origin)
            try:
                impl.function(register=reg)
            except Exception as exc:  # noqa: BLE001
                _hook_errors["suites"].append(
                    (impl.plugin_name, f"register_suites failed: {type(exc).__name__}: {exc}")
                )
    return _suites


def load_errors() -> list[tuple[str, str]]:
    """``(origin, error)`` of every plugin that failed to load or register."""
    estimators()
    return [*_errors, *_hook_errors["estimators"], *_hook_errors["suites"]]


def reset_plugins() -> None:
    """Forget loaded plugins (the next call rediscovers them; for tests)."""
    global _pm, _registry, _suites
    _pm, _registry, _suites = None, None, None
    _errors.clear()
    _module_paths.clear()
    for errors in _hook_errors.values():
        errors.clear()
