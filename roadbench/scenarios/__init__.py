"""The benchmark's world (floor 2): scenario ids, suites, the public task and its hidden
truth, and the drive cache.

Names are imported on first use (``roadbench._lazy``)."""

from roadbench._lazy import by_module, lazy_exports

_EXPORTS = by_module({
    ".scenario": ("Scenario", "UNKNOWN_ORDER", "unknown_set", "SET_I", "SET_II",
        "DEFAULT_CHANNELS"),
    ".suites": ("suite", "SUITES", "suite_ids"),
    ".task": ("Task", "Truth", "make_task", "PRIOR_STD"),
    ".cache": ("DriveCache", "default_cache_dir"),
    ".world": ("WORLDS", "simulate_options"),
})

__getattr__, __dir__ = lazy_exports(__name__, globals(), _EXPORTS)

#: The suite of the official (hidden) board's current season: ``roadbench evaluate``'s
#: default (docs/results.md).
OFFICIAL_SUITE = "standard-w3"
#: The official suite's quick counterpart (its world, every sensor grade): what a plugin
#: author runs locally (``roadbench submit``, the CI that ``roadbench new-plugin`` writes).
OFFICIAL_QUICK_SUITE = "quick-w3"

__all__ = sorted([*_EXPORTS, "OFFICIAL_SUITE", "OFFICIAL_QUICK_SUITE"])
