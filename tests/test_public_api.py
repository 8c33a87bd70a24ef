"""The public API after the house moved into floors: every name the README's snippets or the
design contract (docs/design.md) use imports from ``roadbench``, every subpackage's ``__all__``
resolves, and the user guide's Python snippets run as written."""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import numpy as np
import pytest

import roadbench

DOCS = Path(__file__).resolve().parents[1] / "docs"

#: The contract of docs/design.md ("Contract (stable names ...)").
CONTRACT = ["HalfCar", "RoadProfile", "simulate", "Scenario", "suite", "iri", "Estimator",
            "Task", "Estimate", "hookimpl", "make_task", "measure", "Drive", "Pavement",
            "Burgers", "CHANNELS", "ENV_ID", "__version__"]
PACKAGES = ["roadbench", "roadbench.physics", "roadbench.scenarios", "roadbench.condition",
            "roadbench.estimation", "roadbench.bench"]


def python_blocks(text: str) -> list[str]:
    """A document's ```python blocks, in order."""
    return re.findall(r"^```python\n(.*?)^```", text, flags=re.S | re.M)


@pytest.mark.parametrize("name", CONTRACT)
def test_contract_names_import_from_roadbench(name):
    assert name in roadbench.__all__
    assert getattr(roadbench, name) is not None


@pytest.mark.parametrize("package", PACKAGES)
def test_every_exported_name_resolves_to_its_module(package):
    """A stale entry in a lazy export table would only fail on first use: resolve them all,
    and check each object is the one its defining module holds."""
    mod = importlib.import_module(package)
    assert mod.__all__, package
    for name in mod.__all__:
        value = getattr(mod, name)
        defining = getattr(value, "__module__", None)
        if defining and defining.startswith("roadbench."):
            assert getattr(importlib.import_module(defining), name, value) is value, name
    assert set(mod.__all__) <= set(dir(mod))


def test_contract_semantics():
    """The contract's promises: the nominal vehicle of docs/paper-notes.md and its damped
    natural frequencies [1.164, 2.281, 10.17, 14.67] Hz, ascending."""
    car = roadbench.HalfCar.nominal()
    assert (car.Mv, car.kt1, car.a1, car.a2) == (17735.0, 3.74e6, 1.55, 1.45)
    f = car.natural_frequencies(damped=True)
    assert np.all(np.diff(f) > 0)
    np.testing.assert_allclose(f, [1.164, 2.281, 10.17, 14.67], rtol=2e-3)
    assert roadbench.Scenario.parse("A-v15-n10-u8-s0").id == "A-v15-n10-u8-s0"
    assert roadbench.ENV_ID == "roadbench/RoadProfile-v0"


def test_testing_kit_stays_where_plugin_authors_import_it():
    from roadbench.testing import check_estimator, conformance_checks

    assert callable(check_estimator) and callable(conformance_checks)


def test_unknown_attribute_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
        roadbench.no_such_name  # noqa: B018


def test_readme_usage_snippet_runs_as_written():
    """docs/first-run.md "Using it": its Python block, exactly as written (a fresh drive, a
    task, the env). Its values are checked where the snippet leaves them: the Task holds no
    truth."""
    code = python_blocks((DOCS / "first-run.md").read_text())[0]
    ns: dict = {}
    exec(compile(code, "first-run.md[python 1]", "exec"), ns)  # noqa: S102
    assert ns["drive"].speed == 20.0
    assert {"acc_body", "acc_front"} <= set(ns["meas"].columns)
    assert not hasattr(ns["task"], "truth") and not hasattr(ns["task"], "profile")
    assert "task" in ns["info"]
    ns["env"].close()


def test_readme_plugin_snippet_passes_the_conformance_kit(tmp_path, monkeypatch):
    """docs/writing-an-estimator.md: the plugin file as written (saved as my_estimator.py)
    defines an estimator that passes roadbench.testing.check_estimator (its own test)."""
    text = (DOCS / "writing-an-estimator.md").read_text()
    (tmp_path / "my_estimator.py").write_text(python_blocks(text)[0])
    monkeypatch.syspath_prepend(str(tmp_path))
    mod = importlib.import_module("my_estimator")
    try:
        assert mod.Flat.name == "my-flat"
        mod.test_conformance()
    finally:
        import sys

        sys.modules.pop("my_estimator", None)


@pytest.mark.parametrize("order", ["roadbench first", "gymnasium first"])
def test_env_is_registered_whichever_is_imported_first(order):
    """`import roadbench` registers roadbench/RoadProfile-v0 without importing Gymnasium
    itself (a quick CLI); the id is there as soon as Gymnasium is, in either order."""
    import subprocess
    import sys

    first, second = ("roadbench", "gymnasium") if order == "roadbench first" else (
        "gymnasium", "roadbench")
    code = (f"import sys, {first}\n"
            "lazy = 'gymnasium' not in sys.modules\n"
            f"import {second}\n"
            "import gymnasium, roadbench\n"
            "print(lazy, roadbench.ENV_ID in gymnasium.registry)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == (["True", "True"] if order == "roadbench first"
                                  else ["False", "True"])
