"""roadbench: the open benchmark for drive-by road-profile and vehicle-parameter estimation.

The simulator of a half car on a two-layer viscoelastic pavement on a nonlinear
Pasternak foundation (``simulate``), its parts (``HalfCar``, ``Pavement``,
``RoadProfile``) and its result (``Drive``); scenarios and suites (``Scenario``,
``suite``); the public task an estimator sees (``Task``); and the Gymnasium environment
``roadbench/RoadProfile-v0``, registered on import; the plugin contract
(``Estimator``, ``Estimate``, ``hookimpl``) and IRI (``iri``).

The package is built in floors that import only downward (``docs/architecture.md``):
``physics`` < ``scenarios``, ``condition`` < ``estimation``, ``env`` < ``bench`` <
``assess``, ``paper``, ``testing`` < ``cli``. Names are imported on first use.
"""

from roadbench._lazy import after_import, lazy_exports
from roadbench._version import __version__

ENV_ID = "roadbench/RoadProfile-v0"
#: The normalised environment for learners (``roadbench.env.learnable``).
ENV_ID_LEARNABLE = "roadbench/RoadProfile-v1"

_EXPORTS = {
    "Drive": ".physics.drive",
    "Burgers": ".physics.pavement",
    "Pavement": ".physics.pavement",
    "RoadProfile": ".physics.road",
    "measure": ".physics.sensors",
    "simulate": ".physics.simulator",
    "CHANNELS": ".physics.vehicle",
    "HalfCar": ".physics.vehicle",
    "iri": ".condition.iri",
    "Scenario": ".scenarios.scenario",
    "suite": ".scenarios.suites",
    "Task": ".scenarios.task",
    "make_task": ".scenarios.task",
    "Estimate": ".bench.running.estimator",
    "Estimator": ".bench.running.estimator",
    "Requirements": ".bench.running.capabilities",
    "hookimpl": ".bench.running.hookspecs",
}

__getattr__, __dir__ = lazy_exports(__name__, globals(), _EXPORTS)


def _register_env() -> None:
    """Register ``ENV_ID`` and ``ENV_ID_LEARNABLE`` with Gymnasium: now if Gymnasium is
    imported, else the moment it
    is (``roadbench._lazy.after_import``), so that ``import roadbench`` (and the CLI) does
    not pay for importing Gymnasium. Idempotent."""

    def register(gymnasium) -> None:
        if ENV_ID not in gymnasium.registry:
            gymnasium.register(id=ENV_ID, entry_point="roadbench.env:RoadProfileEnv")
        if ENV_ID_LEARNABLE not in gymnasium.registry:
            gymnasium.register(id=ENV_ID_LEARNABLE, entry_point="roadbench.env:LearnableRoadEnv")

    after_import("gymnasium", register)


_register_env()

__all__ = ["__version__", "ENV_ID", "ENV_ID_LEARNABLE", *sorted(_EXPORTS)]
