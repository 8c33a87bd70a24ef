"""A quick CLI: `roadbench --help`, `roadbench list` and a bad-argument error against
`python -c "import numpy"` (pytest-benchmark, opt-in with -m bench; one group, so the table
shows each command's time as a ratio to the numpy import; target: at most 2x).

Each round is a fresh process, as a user's shell starts one. A companion test in the default
run checks the cause of slowness directly: none of these commands imports scipy, pandas or
matplotlib (tests/test_cli.py::test_quick_commands_import_no_heavy_library)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.bench

ROADBENCH = str(Path(sys.executable).parent / "roadbench")  # next to this interpreter:
# the tests run with the venv's python, activated or not
COMMANDS = {
    "import-numpy (reference)": [sys.executable, "-c", "import numpy"],
    "roadbench --help": [ROADBENCH, "--help"],
    "roadbench list": [ROADBENCH, "list"],
    "roadbench simulate --class Q (bad argument)": [ROADBENCH, "simulate", "--class", "Q"],
    "roadbench run --suite nope (bad argument)": [ROADBENCH, "run", "--suite", "nope"],
}


#: As a user's shell runs them: with bytecode caching (numpy's .pyc files were written at
#: install; with PYTHONDONTWRITEBYTECODE set, as in some sandboxes, roadbench's editable
#: sources would be recompiled on every start: 40-70 ms, measured, that no user pays).
ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


@pytest.mark.benchmark(group="cli-start-up")
@pytest.mark.parametrize("label", list(COMMANDS))
def test_cli_start_up(benchmark, label):
    cmd = COMMANDS[label]

    def once() -> int:
        return subprocess.run(cmd, capture_output=True, env=ENV).returncode

    rc = benchmark.pedantic(once, rounds=15, iterations=1, warmup_rounds=2)
    assert rc == (2 if "bad argument" in label else 0)
