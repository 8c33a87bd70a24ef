"""The plugin author's import path of :mod:`roadbench.bench.running.plugins`: the same
objects."""

from roadbench.bench.running.plugins import (  # noqa: F401
    ENTRY_POINT_GROUP,
    DuplicateEstimatorError,
    EstimatorInfo,
    UnknownEstimatorError,
    estimators,
    get_estimator,
    get_plugin_manager,
    load_errors,
    plugin_module_paths,
    plugin_suites,
    reset_plugins,
)
from roadbench.bench.running.plugins import __all__ as __all__  # noqa: F401
