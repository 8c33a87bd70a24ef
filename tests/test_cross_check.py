"""The fast simulator against the independent Newmark reference on the default drive."""

import tracemalloc

import numpy as np
import pytest

from roadbench import HalfCar, Pavement, simulate
from roadbench.physics.reference import newmark_reference
from roadbench.physics.simulator import default_profile


@pytest.fixture(scope="module")
def pair():
    v, pav = HalfCar.nominal(), Pavement()
    prof = default_profile("A", 0, pav, v)
    fast = simulate(prof, vehicle=v, pavement=pav)
    ref = newmark_reference(v, pav, prof, 15.0, 5e-4, fast.meta["n_modes"], store_modal=False)
    return fast, ref


@pytest.mark.ci  # 20-30 s: run by .ci/run (-m ci), out of the default run
def test_wheel_forces_agree_to_1e_3(pair):
    fast, ref = pair
    np.testing.assert_array_equal(fast.t, ref.t)
    err = np.abs(fast.force - ref.force).max()
    assert err < 1e-3 * np.abs(ref.force).max()
    # and to 1e-3 of the *dynamic* part of the force as well (measured ~1.4e-4)
    assert err < 1e-3 * np.abs(ref.force - ref.force.mean(axis=0)).max()


@pytest.mark.ci  # 20-30 s: run by .ci/run (-m ci), out of the default run
def test_deflections_and_accelerations_agree(pair):
    fast, ref = pair
    # Newmark's period error (ω dt)²/12 ~ 2e-4 at the 15 Hz wheel hop bounds these
    assert np.abs(fast.deflection - ref.deflection).max() < 2e-3 * np.abs(ref.deflection).max()
    rel = np.abs(fast.accelerations - ref.qdd).max(axis=0) / np.abs(ref.qdd).max(axis=0)
    assert np.all(rel < 2e-3)


def test_memory_of_the_default_drive_is_under_1_gib():
    """Peak traced allocation (numpy reports its buffers to tracemalloc): deterministic."""
    tracemalloc.start()
    simulate()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert peak < 1 << 30
