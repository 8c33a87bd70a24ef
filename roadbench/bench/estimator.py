"""The plugin author's import path of :mod:`roadbench.bench.running.estimator`: the same
objects."""

from roadbench.bench.running.estimator import (  # noqa: F401
    Estimate,
    Estimator,
    InvalidEstimate,
    validate_estimate,
)
from roadbench.bench.running.estimator import __all__ as __all__  # noqa: F401
