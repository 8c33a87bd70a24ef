"""The plugin author's import path of :mod:`roadbench.bench.running.hookspecs`: the same
objects."""

from roadbench.bench.running.hookspecs import __all__ as __all__  # noqa: F401
from roadbench.bench.running.hookspecs import (  # noqa: F401
    hookimpl,
    hookspec,
    register_estimators,
    register_suites,
)
