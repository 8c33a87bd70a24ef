"""Shared fixtures: simulated drives are expensive, so they are computed once per session."""

import os
from pathlib import Path

import pytest

from roadbench import simulate
from roadbench.bench.running.plugins import reset_plugins

HERE = Path(__file__).parent
#: The example third-party plugin package (plugins/roadbench-example), used by tests from
#: the source tree: the README's install does not install it.
EXAMPLE_PLUGIN = HERE.parent / "plugins" / "roadbench-example"

# Tests select the plugins they use. Only roadbench's own entry point ("baselines") loads,
# whatever else a user installed into this environment: a plugin of their own (a duplicate
# name, a broken import) must not change a test's outcome. Set before any test imports the
# registry; worker and CLI subprocesses inherit it. Tests of entry-point discovery itself
# (tests/test_plugins.py) set their own list.
os.environ["ROADBENCH_PLUGINS"] = "roadbench:baselines"


@pytest.fixture(scope="session")
def default_drive():
    """The default coupled drive: class A, 140 m, 15 m/s, dt = 0.0005 s, seed 0."""
    return simulate()


def _add_plugin_modules(monkeypatch, directory: Path, module: str) -> None:
    """Load plugin ``module`` from ``directory`` here and in worker processes."""
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(
        [str(directory), *filter(None, os.environ.get("PYTHONPATH", "").split(os.pathsep))]))
    mods = [m for m in os.environ.get("ROADBENCH_PLUGIN_MODULES", "").split(",") if m]
    monkeypatch.setenv("ROADBENCH_PLUGIN_MODULES", ",".join([*mods, module]))
    monkeypatch.syspath_prepend(str(directory))


@pytest.fixture
def plugins(monkeypatch):
    """The test plugins (tests/roadbench_testplugins.py), here and in worker processes."""
    _add_plugin_modules(monkeypatch, HERE, "roadbench_testplugins")
    reset_plugins()
    yield
    reset_plugins()


@pytest.fixture
def example_plugin(monkeypatch):
    """The example third-party plugin (``axle-displacement``) from the source tree, here
    and in worker processes, without installing it."""
    _add_plugin_modules(monkeypatch, EXAMPLE_PLUGIN, "roadbench_example")
    reset_plugins()
    yield
    reset_plugins()
