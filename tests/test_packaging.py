"""The wheel holds every package: ``[tool.setuptools] packages`` against the source tree.

A ``pip install .`` (not editable) copies only the packages listed in ``pyproject.toml``;
with only the top-level names listed, the installed ``roadbench`` lacked ``bench``,
``physics`` and the other floors and failed on import (found when installing a snapshot
for a long run). The editable install the README uses does not show it.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_every_package_of_the_tree_is_in_the_wheel_list():
    conf = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(conf["packages"])
    dirs = conf["package-dir"]
    found = set()
    for top, where in dirs.items():
        base = ROOT / where
        for init in base.rglob("__init__.py"):
            if "__pycache__" in init.parts:
                continue
            rel = init.parent.relative_to(base).parts
            found.add(".".join((top, *rel)))
    assert found == listed, (f"missing from pyproject: {sorted(found - listed)}; "
                             f"listed but absent: {sorted(listed - found)}")
