"""``roadbench new-plugin NAME``: write a complete, installable estimator plugin package.

The package has a ``pyproject.toml`` (name, version, build system, the ``roadbench``
entry point, the author, contact and licence ``roadbench submit`` requires), the
estimator module (a working skeleton: flat road, nominal parameters), a conformance test
that pytest discovers (:func:`roadbench.testing.check_estimator`), a GitHub Actions
workflow (conformance, the quick suite, ``roadbench check`` against the plugin's own
committed baseline) and a README saying how to make that baseline and submit. It
installs with ``pip install -e NAME`` and passes its test as written.
"""

from __future__ import annotations

import re
from pathlib import Path

from roadbench.scenarios import OFFICIAL_QUICK_SUITE

__all__ = ["new_plugin", "plugin_files"]

_NAME = re.compile(r"^[a-z][a-z0-9]*(?:-[a-z0-9]+)*$")


def _module(name: str) -> str:
    return name.replace("-", "_")


def _class(name: str) -> str:
    return "".join(part.capitalize() for part in name.split("-")) + "Estimator"


#: Where the generated CI workflow and README expect the plugin's committed baseline.
BASELINE = "benchmarks/baseline.csv"
#: How the generated CI installs roadbench until the package is on the index.
ROADBENCH_GIT = "git+https://github.com/roadbench/roadbench"


def _toml_str(value: str) -> str:
    """``value`` as a TOML basic string."""
    import json

    return json.dumps(value, ensure_ascii=False)


def plugin_files(name: str, author: str | None = None, email: str | None = None,
                 license: str | None = None) -> dict[str, str]:
    """``{relative path: text}`` of the plugin package for estimator ``name`` (lowercase
    words joined by dashes, e.g. ``my-smoother``); ``ValueError`` for any other name.

    ``author``, ``email`` and ``license`` (an SPDX expression, e.g. ``MIT``) fill the
    metadata ``roadbench submit`` requires; left out, the pyproject holds them as comments
    to fill in (and ``roadbench submit`` refuses until they are)."""
    if not isinstance(name, str) or not _NAME.match(name) or name == "reference":
        raise ValueError(
            f"plugin name {name!r}: use lowercase words joined by dashes, starting with a "
            "letter (e.g. my-smoother); 'reference' is reserved"
        )
    from roadbench._version import __version__

    mod, cls = _module(name), _class(name)
    if author or email:
        who = ", ".join(f"{k} = {_toml_str(v)}" for k, v in (("name", author), ("email", email))
                        if v)
        authors = f"authors = [{{ {who} }}]"
    else:
        authors = ('# required by roadbench submit: who answers for the estimator\n'
                   '# authors = [{ name = "Your Name", email = "you@example.org" }]')
    lic = (f"license = {_toml_str(license)}" if license else
           '# required by roadbench submit: an SPDX licence expression\n# license = "MIT"')
    pyproject = f'''[build-system]
requires = ["setuptools>=77", "wheel"]
build-backend = "setuptools.build_meta"

[project]
name = "roadbench-{name}"
version = "0.1.0"
description = "The {name} estimator for roadbench."
readme = "README.md"
requires-python = ">=3.11"
{authors}
{lic}
dependencies = ["roadbench>={__version__}", "numpy>=1.26"]

[project.optional-dependencies]
test = ["pytest>=8"]

# what makes this a roadbench plugin: an entry point in the group `roadbench`
[project.entry-points.roadbench]
{mod} = "{mod}"

[tool.setuptools]
packages = ["{mod}"]

[tool.pytest.ini_options]
testpaths = ["tests"]
'''
    module = f'''"""The {name} estimator (a roadbench plugin).

Replace the body of ``estimate`` with your method; bump ``version`` whenever its
results change (the version is part of every result's key).
"""

from __future__ import annotations

import numpy as np
import roadbench


class {cls}(roadbench.Estimator):
    """Flat road, nominal parameters: the skeleton to start from."""

    name = "{name}"
    version = "1"
    description = "a flat road and the nominal vehicle (skeleton)"
    #: what a scenario must offer, checked before any drive is simulated: on another
    #: scenario the run skips this estimator ("not applicable"); also sensors=, unknowns=
    requires = roadbench.Requirements(channels=("acc_front", "acc_rear"))

    def estimate(self, task: roadbench.Task) -> roadbench.Estimate:
        """The road under the front and rear wheel (task.n_samples, 2), m, and an
        estimate of every parameter in ``task.unknowns`` (SI units)."""
        y = task.y(["acc_front", "acc_rear"])  # (n_samples, 2) noisy axle accelerations, m/s²
        profile = np.zeros_like(y)  # your estimate of the road under each wheel, m
        return roadbench.Estimate(
            profile=profile,
            parameters={{p: getattr(task.nominal, p) for p in task.unknowns}},
        )


@roadbench.hookimpl
def register_estimators(register):
    """Register the estimator with roadbench (found through the entry point)."""
    register({cls})
'''
    test = f'''"""The plugin keeps roadbench's estimator contract (the conformance kit)."""

from roadbench.testing import check_estimator

from {mod} import {cls}


def test_conformance():
    check_estimator({cls})
'''
    quick = (f"roadbench run --suite {OFFICIAL_QUICK_SUITE} --estimator {name} --no-reference "
             "--no-oracle --out runs/quick --jobs 2 --quiet")
    readme = f'''# roadbench-{name}

The `{name}` estimator for [roadbench](https://github.com/roadbench/roadbench).

```bash
pip install -e .                  # registers the estimator through its entry point
python -m pytest                  # the conformance test (roadbench.testing.check_estimator)
roadbench list                    # {name} is listed, with this package as its origin
roadbench run --suite {OFFICIAL_QUICK_SUITE} --estimator {name} --out runs/{name}
roadbench leaderboard runs/{name}
```

Edit `{mod}/__init__.py`: `estimate(task)` gets the public task (measurements, dt, speed,
nominal vehicle, bounds, unknown names) and returns the road under both wheels and the
unknown parameters. Bump `version` whenever the results change.

## Benchmark CI

`.github/workflows/benchmark.yml` runs, on every push and pull request, the conformance
test, the quick suite and `roadbench check` against this repository's own committed
baseline, `{BASELINE}`: it fails when an estimate got worse than the baseline (by more
than 10 % in RMSE or 1 point in parameter error) or when the run holds an estimator the
baseline does not. Make the baseline once, and again whenever a change of results is
intended (bump `version` then):

```bash
{quick}
roadbench leaderboard runs/quick --format csv --out {BASELINE}
git add {BASELINE}
```

## Submitting to the official board

Fill in `authors` (name and email) and `license` in `pyproject.toml`, then, from this
directory, with the package installed:

```bash
roadbench submit                  # conformance, the quick suite, then one bundle file
```

It prints the bundle's path and SHA-256; send both to the maintainers (roadbench's
`docs/submitting.md` says what is evaluated, what is published and how to withdraw).
'''
    workflow = f'''# Benchmark CI of the {name} estimator (written by roadbench new-plugin).
name: benchmark
on:
  push:
  pull_request:
jobs:
  benchmark:
    runs-on: ubuntu-latest
    env:
      # roadbench from its repository until the package is on the index; then "roadbench"
      ROADBENCH: "roadbench @ {ROADBENCH_GIT}"
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - name: install
        run: |
          python -m pip install --upgrade pip
          python -m pip install "$ROADBENCH"
          python -m pip install -e ".[test]"
      - name: conformance
        run: python -m pytest -q
      - name: quick suite
        run: {quick}
      - name: roadbench check against the committed baseline
        run: |
          test -f {BASELINE} || {{ echo "no {BASELINE}: see README, Benchmark CI"; exit 1; }}
          roadbench check runs/quick --baseline {BASELINE}
'''
    gitignore = "runs/\ndist/\nbuild/\n*.egg-info/\n__pycache__/\n"
    return {
        "pyproject.toml": pyproject,
        f"{mod}/__init__.py": module,
        "tests/test_conformance.py": test,
        "README.md": readme,
        ".github/workflows/benchmark.yml": workflow,
        ".gitignore": gitignore,
    }


def new_plugin(name: str, directory: str | Path | None = None, author: str | None = None,
               email: str | None = None, license: str | None = None) -> list[Path]:
    """Write the plugin package of :func:`plugin_files` into ``directory`` (default
    ``./NAME``), which must not exist or be empty. Returns the paths written."""
    files = plugin_files(name, author=author, email=email, license=license)
    root = Path(directory) if directory is not None else Path(name)
    if root.exists() and (not root.is_dir() or any(root.iterdir())):
        raise ValueError(f"{root} already exists and is not empty: nothing written")
    if not root.parent.is_dir():
        raise ValueError(f"cannot write {root}: directory {root.parent} does not exist")
    written = []
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
        written.append(path)
    return written
