"""The plugin hooks. A plugin module implements one or both with ``@roadbench.hookimpl``.

.. code-block:: python

    import roadbench

    @roadbench.hookimpl
    def register_estimators(register):
        register(MyEstimator)
"""

from __future__ import annotations

from collections.abc import Callable

import pluggy

__all__ = ["hookspec", "hookimpl", "register_estimators", "register_suites"]

hookspec = pluggy.HookspecMarker("roadbench")
hookimpl = pluggy.HookimplMarker("roadbench")


@hookspec
def register_estimators(register: Callable[[type], None]) -> None:
    """Call ``register(cls)`` for each :class:`roadbench.Estimator` subclass provided."""


@hookspec
def register_suites(register: Callable[[str, Callable[[], list[str]], str], None]) -> None:
    """Call ``register(name, ids, description)`` for each scenario suite provided, where
    ``ids()`` returns the suite's scenario ids."""
