"""``_kernels.warm_up`` compiles the kernels for exactly the argument types the engine
passes: after it, the J1, J2 and J1W objectives, their predictions and the exact MVE
reconstruction of a real task compile nothing more (the number of compiled signatures of
every kernel is unchanged). A worker server calls it before forking (``preload``), so on
a fresh install's first run, and in a hidden run whose file cache is off, no forked
estimate compiles the kernels itself (it used to: about 20 s per estimate, measured).
Run in a subprocess with an empty numba cache directory (``-m ci``: it compiles them all).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from roadbench.estimation import _kernels

pytestmark = [pytest.mark.ci,
              pytest.mark.skipif(not _kernels.numba_enabled(), reason="numba not available")]

SCRIPT = r"""
import json, sys
import numpy as np
from roadbench.estimation import _kernels
from roadbench.estimation.objectives import MVEObjective
from roadbench.estimation.reconstruction import mve_reconstruct
from roadbench.scenarios.cache import DriveCache
from roadbench.scenarios.task import make_task

def counts():
    return {n: len(_kernels._compiled(n).signatures) for n in _kernels._NAMES}

before = counts()
_kernels.warm_up()
warm = counts()
task, truth = make_task(sys.argv[1], DriveCache(sys.argv[2]))
for kind in ("J1", "J2", "J1W"):
    obj = MVEObjective(task, kind)
    X = obj.lower + np.random.default_rng(0).random((5, len(obj.names))) * (obj.upper - obj.lower)
    obj(X)
    obj.predict(X[:2])
mve_reconstruct(task, task.nominal)
print(json.dumps({"before": before, "warm": warm, "after": counts()}))
"""


def test_after_warm_up_real_evaluations_compile_nothing(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT, "A-v15-n10-u8-s0", str(tmp_path / "drives")],
        env=env, capture_output=True, text=True, timeout=600,
        cwd=Path(__file__).resolve().parent.parent)
    assert out.returncode == 0, out.stderr[-2000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert set(got["before"].values()) == {0}  # a fresh process, an empty cache
    assert all(v >= 1 for v in got["warm"].values()), got["warm"]
    assert got["after"] == got["warm"]
