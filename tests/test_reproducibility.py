"""The reproducibility record itself: the environment it names, the lock it trusts, and an
agreement check that tells round-off from a change."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import reproducibility as rep
from packaging.requirements import Requirement

from roadbench._environment import describe, numerical_environment, parse, simd_level

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.skipif(not Path("/proc/cpuinfo").exists(), reason="needs Linux /proc/cpuinfo")
def test_simd_level_matches_the_kernel_s_cpu_flags():
    flags = set(re.search(r"^flags\s*:(.*)$", Path("/proc/cpuinfo").read_text(),
                          re.M).group(1).split())
    expected = ("avx512" if {"avx512f", "avx512cd", "avx512vl"} <= flags else
                "avx2" if {"avx2", "fma"} <= flags else "sse")
    assert simd_level() == expected


def test_environment_line_round_trips_and_names_installed_versions(monkeypatch):
    import importlib.metadata as md

    env = numerical_environment()
    assert env["numpy"] == md.version("numpy") == np.__version__
    assert env["scipy"] == md.version("scipy")
    assert parse(describe(env)) == env
    assert parse(float("nan")) == {}
    monkeypatch.setenv("ROADBENCH_NUMBA", "0")
    assert numerical_environment()["numba"] == "off"


def test_every_locked_version_satisfies_the_declared_bounds():
    """The lock is a point inside pyproject's bounds, not beside them."""
    import tomllib

    pins = rep.lock_pins()
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    reqs = [*meta["dependencies"], *meta["optional-dependencies"]["test"]]
    checked = 0
    for text in reqs:
        req = Requirement(text)
        if req.marker is not None and not req.marker.evaluate():
            continue
        name = req.name.lower().replace("_", "-")
        assert name in pins, f"{name} is not in the lock"
        assert req.specifier.contains(pins[name], prereleases=True), (name, pins[name])
        checked += 1
    assert checked >= 10


def test_agreement_tells_round_off_from_a_change():
    rng = np.random.default_rng(0)
    arrays = {"a": rng.normal(size=(500, 3)), "b": 1e-3 * rng.normal(size=700)}
    rec = rep.summary(arrays)
    off = {k: v * (1 + 1e-10 * rng.normal(size=v.shape)) for k, v in arrays.items()}
    assert rep.assert_agrees(off, rec) < 1e-9  # round-off between CPUs passes
    changed = dict(arrays, b=arrays["b"] * (1 + 1e-6))
    with pytest.raises(AssertionError, match="b: relative deviation"):
        rep.assert_agrees(changed, rec)
