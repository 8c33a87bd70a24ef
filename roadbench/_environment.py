"""The numerical environment a result was computed in: what its last bits depend on.

A drive or a score is reproducible *bit for bit* only on the same interpreter, the same
versions of the numerical stack (numpy, scipy, numba and its llvmlite) and the same class
of CPU: numpy picks its SIMD kernels (``exp``, ``sin``, reductions) from the processor's
features at run time, and the last bits differ between, e.g., an AVX2 and an AVX-512
machine (measured: the paper world's drives agree to about 1e-10 relative, not to the
bit). Every result row and every published board records :func:`describe`'s text.
"""

from __future__ import annotations

import importlib.metadata
import os
import platform

__all__ = ["NUMERICAL_STACK", "numerical_environment", "describe", "parse", "simd_level"]

#: The distributions whose versions decide the bits of a result.
NUMERICAL_STACK = ("numpy", "scipy", "numba", "llvmlite")


def _version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "none"


def simd_level() -> str:
    """The widest SIMD family numpy dispatches to on this CPU: ``avx512``, ``avx2``,
    ``sse`` (x86-64), ``neon``/``sve`` (arm64), or the machine name elsewhere."""
    try:
        from numpy._core._multiarray_umath import __cpu_features__ as features
    except ImportError:  # numpy < 2
        from numpy.core._multiarray_umath import __cpu_features__ as features
    for level, needs in (("avx512", ("AVX512F", "AVX512CD", "AVX512VL")),
                         ("avx2", ("AVX2", "FMA3")), ("sse", ("SSE2",)),
                         ("sve", ("SVE",)), ("neon", ("ASIMD",))):
        if all(features.get(f) for f in needs):
            return level
    return platform.machine() or "unknown"


def numerical_environment() -> dict[str, str]:
    """``{"python", "numpy", "scipy", "numba", "llvmlite", "machine", "simd"}``: versions
    (``"none"`` if not installed; numba ``"off"`` with ``ROADBENCH_NUMBA=0``), the machine
    architecture and :func:`simd_level`."""
    env = {"python": platform.python_version()}
    env.update({dist: _version(dist) for dist in NUMERICAL_STACK})
    if os.environ.get("ROADBENCH_NUMBA", "1").strip().lower() in ("0", "no", "false", "off"):
        env["numba"] = "off"
    env["machine"] = platform.machine() or "unknown"
    env["simd"] = simd_level()
    return env


def describe(env: dict[str, str] | None = None) -> str:
    """One line, e.g. ``python 3.11.7, numpy 2.4.6, scipy 1.17.1, numba 0.68.1, llvmlite
    0.50.0, x86_64/avx2``: what a result row's ``environment`` column holds."""
    env = numerical_environment() if env is None else env
    parts = [f"{k} {env[k]}" for k in ("python", *NUMERICAL_STACK) if k in env]
    return ", ".join(parts + [f"{env.get('machine', '?')}/{env.get('simd', '?')}"])


def parse(text: str) -> dict[str, str]:
    """The environment dict back from :func:`describe`'s line (``{}`` for anything else,
    e.g. the NaN of a row that predates the record)."""
    if not isinstance(text, str) or "/" not in text:
        return {}
    *parts, arch = [p.strip() for p in text.split(",")]
    env = dict(p.split(" ", 1) for p in parts if " " in p)
    env["machine"], _, env["simd"] = arch.partition("/")
    return env
