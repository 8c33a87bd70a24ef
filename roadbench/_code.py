"""The fingerprint of the code that computes a result: what a result's key holds.

A result row is determined by the world (``physics``, ``scenarios``), the estimation
library and the built-in estimators, the scoring and the row's assembly (``bench``), not
by a release number: two commits of one unreleased version can compute different rows,
and a release that changes nothing computes the same ones. :func:`code_fingerprint` is a
SHA-256 over every module of ``roadbench`` and of the built-in plugin
``roadbench_baselines`` except :data:`PRESENTATION` (modules that only show, package or
hand over results and never run while a row is computed; ``tests/test_code_fingerprint.py``
checks that against the modules a row's computation actually loads). Each module counts by
its syntax tree without docstrings, so a comment or a docstring does not change the
fingerprint and any change of code does.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import zipfile
from collections.abc import Mapping
from pathlib import Path

__all__ = ["PRESENTATION", "PACKAGES", "code_fingerprint", "installed_sources",
           "wheel_sources", "fingerprint_of"]

#: The top-level packages whose modules compute results.
PACKAGES = ("roadbench", "roadbench_baselines")
#: Modules (paths inside the distribution) that never run while a row is computed.
PRESENTATION = frozenset({
    *(f"roadbench/cli/{m}.py" for m in ("__init__", "__main__", "_board", "_common",
                                         "_drives")),
    "roadbench/submit.py", "roadbench/evaluate/__init__.py",
    "roadbench/evaluate/environment.py",
    "roadbench/bundle.py", "roadbench/scaffold.py", "roadbench/assess.py",
    "roadbench/testing.py",
    *(f"roadbench/bench/reporting/{m}.py" for m in (
        "__init__", "axes", "check", "evaluations", "figures", "leaderboard", "markdown", "page",
        "profiles", "season", "statistics", "terminal")),
    "roadbench/physics/plotting.py",
})


def _counts(path: str) -> bool:
    return (path.endswith(".py") and path.split("/", 1)[0] in PACKAGES
            and path not in PRESENTATION and not path.startswith("roadbench/paper/"))


def _strip_docstrings(tree: ast.AST) -> None:
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef
                      | ast.AsyncFunctionDef):
            body = node.body
            if (body and isinstance(body[0], ast.Expr)
                    and isinstance(body[0].value, ast.Constant)
                    and isinstance(body[0].value.value, str)):
                node.body = body[1:] or [ast.Pass()]


def _dump(node: object) -> str:
    """A canonical text of a syntax tree: node types and their non-empty fields only (so
    a field a newer Python adds with an empty default does not change it)."""
    if isinstance(node, ast.AST):
        parts = []
        for name in node._fields:
            value = getattr(node, name, None)
            if value is None or value == []:
                continue
            parts.append(f"{name}={_dump(value)}")
        return f"{type(node).__name__}({','.join(parts)})"
    if isinstance(node, list):
        return "[" + ",".join(_dump(v) for v in node) + "]"
    return f"{type(node).__name__}:{node!r}"


def fingerprint_of(sources: Mapping[str, bytes]) -> str:
    """SHA-256 (hex, 16 chars) of the modules of ``sources`` (path inside the
    distribution, e.g. ``roadbench/physics/road.py``: its bytes) that count
    (:data:`PACKAGES`, not :data:`PRESENTATION`), each by its docstring-free syntax tree."""
    h = hashlib.sha256()
    for path in sorted(p for p in sources if _counts(p)):
        tree = ast.parse(sources[path], filename=path)
        _strip_docstrings(tree)
        h.update(path.encode() + b"\0" + _dump(tree).encode() + b"\0")
    return h.hexdigest()[:16]


def installed_sources() -> dict[str, bytes]:
    """The modules of :data:`PACKAGES` as this process imports them (source tree or
    installed wheel), by their path inside the distribution."""
    import importlib.util

    out: dict[str, bytes] = {}
    for pkg in PACKAGES:
        spec = importlib.util.find_spec(pkg)
        if spec is None or not spec.submodule_search_locations:
            continue
        root = Path(next(iter(spec.submodule_search_locations)))
        for f in root.rglob("*.py"):
            rel = f.relative_to(root).as_posix()
            if "__pycache__" not in rel:
                out[f"{pkg}/{rel}"] = f.read_bytes()
    return out


def wheel_sources(wheel: str | Path) -> dict[str, bytes]:
    """The modules of :data:`PACKAGES` in a roadbench wheel (read, never imported)."""
    with zipfile.ZipFile(wheel) as zf:
        return {n: zf.read(n) for n in zf.namelist()
                if n.endswith(".py") and n.split("/", 1)[0] in PACKAGES}


@functools.cache
def code_fingerprint() -> str:
    """:func:`fingerprint_of` the code this process runs (computed once)."""
    return fingerprint_of(installed_sources())
