"""roadbench's built-in estimators, registered through the public plugin API.

They use only roadbench's public API and are found through the ``roadbench`` entry-point
group like any third-party plugin (entry point ``baselines`` in roadbench's own
pyproject.toml).
"""

from __future__ import annotations

import roadbench


@roadbench.hookimpl
def register_estimators(register):
    from roadbench_baselines.naive import MVENominal

    register(MVENominal)
    from roadbench_baselines.causal import MVECausal

    register(MVECausal)
    try:
        from roadbench_baselines.mve_opt import MVEPSO, MVECuckoo
    except ImportError:  # not written yet
        pass
    else:
        from roadbench_baselines.variants import MVECuckooJ1, MVECuckooOneRoad, MVECuckooW

        register(MVECuckoo)
        register(MVECuckooJ1)
        register(MVECuckooW)
        register(MVECuckooOneRoad)
        register(MVEPSO)
    from roadbench_baselines.ml_wheelbase import MLWheelbase

    register(MLWheelbase)
    try:
        from roadbench_baselines.ekf import EKFAugmented
    except ImportError:
        pass
    else:
        register(EKFAugmented)
    from roadbench_baselines.spectral import WhittleRTS

    register(WhittleRTS)
