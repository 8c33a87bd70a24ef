"""Plugin registration through real entry points.

Each test installs fake distributions (a ``*.dist-info`` with METADATA and
``entry_points.txt``, next to the plugin module) into a fresh directory on ``sys.path``:
``importlib.metadata`` finds them exactly as it finds a pip-installed package.
"""

from __future__ import annotations

import importlib
import os
import sys
import textwrap
import types
from pathlib import Path

import pytest

import roadbench
from roadbench.bench.running import plugins
from roadbench.bench.running.plugins import DuplicateEstimatorError, UnknownEstimatorError
from roadbench_baselines.naive import MVENominal

PREFIX = "rbtest_"  # every test plugin module's name starts with this

ESTIMATOR = '''
import numpy as np
import roadbench


class Plugin(roadbench.Estimator):
    name = "{name}"
    version = "2"
    description = "a test plugin"

    def estimate(self, task):
        params = {{p: getattr(task.nominal, p) for p in task.unknowns}}
        return roadbench.Estimate(profile=np.zeros((task.n_samples, 2)), parameters=params)


@roadbench.hookimpl
def register_estimators(register):
    register(Plugin)
'''


class Site:
    """A directory on ``sys.path`` to install fake distributions into."""

    def __init__(self, root: Path, monkeypatch: pytest.MonkeyPatch) -> None:
        self.root = root
        self._monkeypatch = monkeypatch

    def install(self, dist: str, entry_points: dict[str, str], modules: dict[str, str],
                version: str = "1.0") -> None:
        """Write ``modules`` (name -> source) and a distribution ``dist`` whose group
        ``roadbench`` has ``entry_points`` (name -> module)."""
        for mod, source in modules.items():
            (self.root / f"{mod}.py").write_text(textwrap.dedent(source))
        info = self.root / f"{dist.replace('-', '_')}-{version}.dist-info"
        info.mkdir()
        (info / "METADATA").write_text(
            f"Metadata-Version: 2.1\nName: {dist}\nVersion: {version}\n"
        )
        eps = "".join(f"{name} = {mod}\n" for name, mod in entry_points.items())
        (info / "entry_points.txt").write_text(f"[roadbench]\n{eps}")
        # only the built-ins and what this site installs load, never the entry points of
        # whatever else is installed in the environment (tests/conftest.py)
        # (qualified by distribution: a user's own plugin of the same entry-point name stays
        # out)
        allowed = os.environ.get("ROADBENCH_PLUGINS", "roadbench:baselines").split(",")
        self._monkeypatch.setenv("ROADBENCH_PLUGINS",
                                 ",".join([*allowed, *(f"{dist}:{n}" for n in entry_points)]))
        importlib.invalidate_caches()  # drops importlib.metadata's directory cache too

    def plugin(self, ep: str, estimator: str, dist: str | None = None) -> str:
        """Install a distribution with one good estimator named ``estimator``; its origin."""
        dist = dist or f"roadbench-{ep}"
        self.install(dist, {ep: PREFIX + ep}, {PREFIX + ep: ESTIMATOR.format(name=estimator)})
        return f"entry point {ep!r} ({dist} 1.0)"


@pytest.fixture
def site(tmp_path, monkeypatch):
    """A fresh plugin site on sys.path; plugin state and test modules reset around the test."""
    root = tmp_path / "site"
    root.mkdir()
    monkeypatch.syspath_prepend(str(root))
    monkeypatch.setenv("ROADBENCH_PLUGINS", "roadbench:baselines")
    monkeypatch.delenv("ROADBENCH_PLUGIN_MODULES", raising=False)
    plugins.reset_plugins()
    yield Site(root, monkeypatch)
    plugins.reset_plugins()
    for name in [m for m in sys.modules if m.startswith(PREFIX)]:
        del sys.modules[name]
    importlib.invalidate_caches()


def _errors_of(origin_part: str) -> list[tuple[str, str]]:
    return [e for e in plugins.load_errors() if origin_part in e[0]]


def test_a_good_plugin_appears_with_its_origin(site):
    origin = site.plugin("good", "good-est")
    info = plugins.get_estimator("good-est")
    assert info.origin == origin == "entry point 'good' (roadbench-good 1.0)"
    assert (info.name, info.version, info.description) == ("good-est", "2", "a test plugin")
    assert info.cls.__module__ == "rbtest_good" and issubclass(info.cls, roadbench.Estimator)
    assert "mve-nominal" in plugins.estimators()  # the built-ins still load
    assert _errors_of("good") == []
    with pytest.raises(UnknownEstimatorError, match="good-est"):  # the message lists it
        plugins.get_estimator("no-such-estimator")


def test_the_builtins_come_through_the_baselines_entry_point(site):
    info = plugins.estimators()["mve-nominal"]
    assert info.cls is MVENominal
    assert info.origin.startswith("entry point 'baselines' (roadbench ")
    assert f"roadbench {roadbench.__version__}" in info.origin


def test_a_plugin_that_fails_to_import_is_reported_and_skipped(site):
    site.plugin("good", "good-est")
    site.install("roadbench-broken", {"broken": PREFIX + "broken"},
                 {PREFIX + "broken": "raise RuntimeError('cannot import me')\n"})
    site.install("roadbench-nodep", {"nodep": PREFIX + "nodep"},
                 {PREFIX + "nodep": "import rbtest_missing_dependency\n"})
    found = plugins.estimators()
    assert {"good-est", "mve-nominal"} <= set(found)
    assert _errors_of("broken") == [
        ("entry point 'broken' (roadbench-broken 1.0)", "RuntimeError: cannot import me")
    ]
    assert _errors_of("nodep") == [(
        "entry point 'nodep' (roadbench-nodep 1.0)",
        "ModuleNotFoundError: No module named 'rbtest_missing_dependency'",
    )]


def test_a_plugin_whose_hook_fails_or_registers_junk_is_reported(site):
    site.plugin("good", "good-est")
    site.install("roadbench-hookfail", {"hookfail": PREFIX + "hookfail"}, {PREFIX + "hookfail": '''
        import roadbench

        @roadbench.hookimpl
        def register_estimators(register):
            raise ValueError("no estimators today")

        @roadbench.hookimpl
        def register_suites(register):
            raise KeyError("no suites either")
    '''})
    site.install("roadbench-junk", {"junk": PREFIX + "junk"}, {PREFIX + "junk": '''
        import roadbench

        class Nameless(roadbench.Estimator):
            pass

        @roadbench.hookimpl
        def register_estimators(register):
            register(dict)
            register(Nameless)
    '''})
    assert "good-est" in plugins.estimators()
    plugins.plugin_suites()  # runs the register_suites hooks
    assert [e for _, e in _errors_of("hookfail")] == [
        "register_estimators failed: ValueError: no estimators today",
        "register_suites failed: KeyError: 'no suites either'",
    ]
    junk = _errors_of("junk")
    assert len(junk) == 2 and all("is not a named roadbench.Estimator" in e for _, e in junk)
    # each failure is reported once, however often the registry is rebuilt
    plugins.register_module(types.ModuleType(PREFIX + "empty"))
    plugins.plugin_suites()
    assert len(_errors_of("hookfail")) == 2 and len(_errors_of("junk")) == 2


def test_duplicate_names_raise_naming_both_origins(site):
    first = site.plugin("dupa", "same-name")
    second = site.plugin("dupb", "same-name")
    with pytest.raises(DuplicateEstimatorError) as exc:
        plugins.estimators()
    text = str(exc.value)
    assert "'same-name'" in text and first in text and second in text


def test_a_plugin_cannot_shadow_a_builtin(site):
    mine = site.plugin("shadow", "mve-nominal")
    with pytest.raises(DuplicateEstimatorError, match="entry point 'baselines'") as exc:
        plugins.estimators()
    assert mine in str(exc.value)


def test_roadbench_plugins_restricts_what_loads(site, monkeypatch):
    site.plugin("good", "good-est")
    site.plugin("other", "other-est")
    site.install("roadbench-broken", {"broken": PREFIX + "broken"},
                 {PREFIX + "broken": "raise RuntimeError('cannot import me')\n"})
    builtins = {n for n, i in plugins.estimators().items() if "'baselines'" in i.origin}
    assert "mve-nominal" in builtins and _errors_of("broken")

    def load(value: str) -> set[str]:
        monkeypatch.setenv("ROADBENCH_PLUGINS", value)
        plugins.reset_plugins()
        for name in [m for m in sys.modules if m.startswith(PREFIX)]:
            del sys.modules[name]
        return set(plugins.estimators())

    assert load("good") == {"good-est"}
    assert PREFIX + "other" not in sys.modules and PREFIX + "broken" not in sys.modules
    assert plugins.load_errors() == []  # the broken one was not even imported
    assert load(" good , baselines ") == {"good-est"} | builtins
    assert load("baselines") == builtins
    # qualified by distribution (as packaging compares names): only that package's entry
    # point of that name, not another package's
    assert load("roadbench:baselines") == builtins
    assert load("Roadbench_Good:good") == {"good-est"}
    assert load("roadbench-other:good") == set()
    assert load("none") == set() and plugins.load_errors() == []
    assert load("no-such-plugin") == set()


def test_register_module_adds_a_plugin_without_an_entry_point(site, monkeypatch):
    monkeypatch.setenv("ROADBENCH_PLUGINS", "none")
    site.install("roadbench-direct", {}, {PREFIX + "direct": ESTIMATOR.format(name="direct")})
    module = importlib.import_module(PREFIX + "direct")
    plugins.register_module(module)
    info = plugins.get_estimator("direct")
    assert info.origin == "module 'rbtest_direct'" and set(plugins.estimators()) == {"direct"}


def test_reserved_reference_name_is_refused():
    import roadbench
    from roadbench.bench.running.plugins import (
        estimators,
        load_errors,
        register_module,
        reset_plugins,
    )

    class Impostor(roadbench.Estimator):
        name, version = "reference", "1"

    class Module:
        @staticmethod
        @roadbench.hookimpl
        def register_estimators(register):
            register(Impostor)

    reset_plugins()
    try:
        register_module(Module, name="impostor")
        assert "reference" not in estimators()
        assert any("reserved" in err for _, err in load_errors())
    finally:
        reset_plugins()
