"""The rooms' sizes (docs/architecture.md, "Rooms"): no module of roadbench over ~500
lines and no class over ~250, counted from the source (the ~ is 5 %)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent / "roadbench"
MAX_MODULE = 525  # lines: ~500
MAX_CLASS = 262  # lines, decorators and docstring included: ~250


def _sources() -> list[Path]:
    return sorted(ROOT.rglob("*.py"))


def test_the_tree_is_read():  # the control: the walk finds the modules it judges
    names = {p.relative_to(ROOT).as_posix() for p in _sources()}
    assert {"cli/__init__.py", "bench/running/runner.py", "estimation/engine.py"} <= names


def test_no_module_is_over_about_500_lines():
    long = {}
    for p in _sources():
        n = p.read_text().count("\n")
        if n > MAX_MODULE:
            long[p.relative_to(ROOT).as_posix()] = n
    assert not long, long


def test_no_class_is_over_about_250_lines():
    long = {}
    for p in _sources():
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.ClassDef):
                start = min([node.lineno, *(d.lineno for d in node.decorator_list)])
                n = node.end_lineno - start + 1
                if n > MAX_CLASS:
                    long[f"{p.relative_to(ROOT).as_posix()}:{node.name}"] = n
    assert not long, long
