"""The benchmark machinery (floor 4): the estimator contract and plugin API, the isolated
worker, the runner and its results store, scoring and the leaderboard.

Names are imported on first use (``roadbench._lazy``)."""

from roadbench._lazy import by_module, lazy_exports

_EXPORTS = by_module({
    ".running.estimator": ("Estimator", "Estimate", "InvalidEstimate", "validate_estimate"),
    ".running.hookspecs": ("hookimpl", "hookspec"),
    ".running.plugins": ("estimators", "get_estimator"),
    ".running.runner": ("run", "RunSummary", "load_saved_estimate"),
    ".running.store": ("ResultsStore",),
    ".running.scoring": ("score",),
    ".reporting.leaderboard": ("load_results", "render", "publish"),
    ".reporting.check": ("check",),
})

__getattr__, __dir__ = lazy_exports(__name__, globals(), _EXPORTS)

__all__ = sorted(_EXPORTS)
