"""A result is keyed by the code that computed it (roadbench._code), not by a release
number: the fingerprint covers every module a row's computation loads, ignores
docstrings and comments, changes with any change of code, and a row of fingerprinted
code never takes the key of a row of another code (or of a row from before the record)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from roadbench._code import PRESENTATION, code_fingerprint, fingerprint_of, installed_sources
from roadbench.bench.running.store import row_key

ROOT = Path(__file__).resolve().parent.parent

# One row computed as roadbench run computes it, in a fresh interpreter: the runner in
# this process (world, task, scoring, store), and what its estimate server loads
# (bench.forkserver._preload) with the estimator run in-process; then every roadbench
# module that process holds.
_ONE_ROW = r"""
import json, sys, tempfile
from roadbench.bench.running.runner import run
from roadbench.bench.running import forkserver
from roadbench.scenarios.cache import DriveCache
from roadbench.scenarios.suites import suite
from roadbench.bench.running.plugins import get_estimator
from roadbench.bench.running.preparation import _prepare
out = tempfile.mkdtemp()
s = suite("quick")[0]
cache = DriveCache(tempfile.mkdtemp())
summary = run(["mve-nominal"], [s], out_dir=out, jobs=1, cache=cache, progress=False,
              reference=False, oracle=False)
forkserver._preload(False)
task, truth, _ = _prepare(s, cache)
get_estimator("mve-nominal").cls().estimate(task)
files = sorted({m.__file__ for n, m in list(sys.modules.items())
                if n.split(".")[0] in ("roadbench", "roadbench_baselines")
                and getattr(m, "__file__", None)})
print(json.dumps({"written": summary.written, "files": files}))
"""


def _relative(path: str) -> str:
    p = Path(path).resolve()
    for root in (ROOT, ROOT / "plugins"):
        if p.is_relative_to(root / "roadbench") or p.is_relative_to(
                root / "roadbench_baselines"):
            return p.relative_to(root).as_posix()
    raise AssertionError(f"{path} is not a module of this tree")


@pytest.mark.slow  # one quick-suite drive and estimate in a fresh interpreter
def test_every_module_a_row_is_computed_with_is_fingerprinted(tmp_path):
    r = subprocess.run([sys.executable, "-c", _ONE_ROW], capture_output=True, text=True,
                       cwd=tmp_path, timeout=1800)
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["written"] == 1
    loaded = {_relative(f) for f in out["files"]}
    assert "roadbench/physics/simulator.py" in loaded  # the control: the world ran here
    assert "roadbench_baselines/__init__.py" in loaded or any(
        f.startswith("roadbench_baselines/") for f in loaded)
    assert not loaded & PRESENTATION, sorted(loaded & PRESENTATION)
    assert loaded <= set(installed_sources())


def test_docstrings_and_comments_do_not_change_the_fingerprint_and_code_does():
    src = installed_sources()
    base = fingerprint_of(src)
    assert base == code_fingerprint()
    road = "roadbench/physics/road.py"
    text = src[road].decode()
    documented = text.replace('"""', '"""An edited docstring. ', 1) + "\n# a comment\n"
    assert fingerprint_of({**src, road: documented.encode()}) == base
    # one number of the world changed (the ISO 8608 reference spatial frequency):
    # a different fingerprint
    assert "ISO8608_N0 = 0.1 " in text
    changed = text.replace("ISO8608_N0 = 0.1 ", "ISO8608_N0 = 0.10000001 ")
    assert fingerprint_of({**src, road: changed.encode()}) != base
    # a presentation module's code does not count; a new counted module does
    page = "roadbench/bench/reporting/page.py"
    assert fingerprint_of({**src, page: src[page] + b"\nx = 1\n"}) == base
    assert fingerprint_of({**src, "roadbench/physics/new.py": b"x = 1\n"}) != base


def test_a_row_is_keyed_by_its_code_never_by_its_release():
    row = {"scenario": "A-v15-n10-u8-s0", "estimator": "mve-nominal", "version": "1",
           "options": "{}", "vehicle_sha256": "x", "code": "a" * 16,
           "roadbench_version": "0.2.0"}
    # the same code under another release number: the same result, the same key
    assert row_key({**row, "roadbench_version": "0.3.0"}) == row_key(row)
    # other code under the same release number: another key
    assert row_key({**row, "code": "b" * 16}) != row_key(row)
    # a row from before the record (a release number, no code) never matches one
    old = {k: v for k, v in row.items() if k != "code"}
    assert row_key(old) != row_key(row)
    assert row_key({**old, "roadbench_version": "0.1.0"}) != row_key(row)


def test_every_presentation_module_exists():
    """A moved module left in PRESENTATION under its old path would leave its new path
    fingerprinted and the list naming nothing."""
    assert PRESENTATION <= set(installed_sources()), sorted(
        PRESENTATION - set(installed_sources()))
