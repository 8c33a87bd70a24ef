"""Write the API reference pages (docs/reference/*.md) from the packages' ``__all__``.

Every public name of every public package gets an entry that mkdocstrings renders from its
docstring, addressed at the module that defines it (the packages export lazily, so a
static reader sees the names only there). ``python docs/reference_pages.py`` rewrites the
pages; ``--check`` exits 1 if a committed page differs from what it would write (the docs
test and ``.ci/run`` use it, so a new public name without a reference entry fails).
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "docs" / "reference"

#: (package, page title, one-line summary) in the order of the site's navigation
PACKAGES = [
    ("roadbench", "roadbench", "The names most users need, re-exported from the floors "
     "below."),
    ("roadbench.physics", "roadbench.physics", "The half car, the pavement, roads, sensors "
     "and the simulator."),
    ("roadbench.scenarios", "roadbench.scenarios", "Scenario ids, worlds, suites, tasks and "
     "the drive cache."),
    ("roadbench.condition", "roadbench.condition", "IRI (ASTM E1926) and the ISO 8608 "
     "class fit."),
    ("roadbench.estimation", "roadbench.estimation", "The estimation building blocks: MVE "
     "filter, smoothers, objectives, optimisers."),
    ("roadbench.bench", "roadbench.bench", "Estimator plugins, runs, the results store and "
     "the leaderboard."),
    ("roadbench.env", "roadbench.env", "The Gymnasium environments and scenario pools."),
    ("roadbench.testing", "roadbench.testing", "The conformance kit for estimator authors."),
    ("roadbench.assess", "roadbench.assess", "Assessing a measured drive."),
    ("roadbench.paper", "roadbench.paper", "The paper's tables, reproduced."),
]


def _defining_module(package: str, name: str, obj: object) -> str:
    """The module where ``name`` is defined: a class's or function's ``__module__``, else
    the package module whose source assigns it at top level."""
    if inspect.ismodule(obj) and hasattr(obj, name):  # a function named as its module
        obj = getattr(obj, name)
    module = getattr(obj, "__module__", None)
    if (inspect.isclass(obj) or inspect.isfunction(obj)) and module:
        return module
    pkg = importlib.import_module(package)
    source = Path(pkg.__file__)
    candidates = {package: source}
    if source.name == "__init__.py":  # a package: its modules too, shallowest first
        root = source.parent
        for f in sorted(root.rglob("*.py"), key=lambda f: (len(f.parts), str(f))):
            rel = f.relative_to(root).with_suffix("").parts
            rel = rel[:-1] if rel[-1] == "__init__" else rel
            if rel:
                candidates[".".join((package, *rel))] = f
    pattern = re.compile(rf"^{re.escape(name)}\s*(:[^=]*)?=", re.M)
    for where, f in candidates.items():
        if pattern.search(f.read_text()):
            return where
    raise LookupError(f"{package}.{name}: no module of the package defines it")


def page(package: str, title: str, summary: str) -> str:
    """The markdown of one package's reference page."""
    pkg = importlib.import_module(package)
    lines = [f"# {title}", "", summary, ""]
    for name in sorted(pkg.__all__, key=lambda n: (n.startswith("_"), n.lower())):
        obj = getattr(pkg, name)
        where = _defining_module(package, name, obj)
        lines += [f"::: {where}.{name}", "    options:", "      show_root_heading: true",
                  "      show_root_full_path: false", ""]
    return "\n".join(lines)


def pages() -> dict[Path, str]:
    """Every reference page, path -> text."""
    out = {OUT / f"{p.replace('.', '-')}.md": page(p, t, s) for p, t, s in PACKAGES}
    index = ["# API reference", "", "Generated from the docstrings; one page per package.",
             ""]
    index += [f"- [{t}]({p.replace('.', '-')}.md): {s}" for p, t, s in PACKAGES]
    out[OUT / "index.md"] = "\n".join(index) + "\n"
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true",
                        help="exit 1 if a committed page differs (writes nothing)")
    args = parser.parse_args(argv)
    stale = []
    for path, text in pages().items():
        if args.check:
            if not path.exists() or path.read_text() != text:
                stale.append(path.relative_to(ROOT))
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
    if stale:
        print("stale API reference pages (run python docs/reference_pages.py): "
              + ", ".join(map(str, stale)), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
