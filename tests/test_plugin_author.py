"""Issue 13, the plugin author's path: the README's unpackaged module works from the
current directory (and in the workers), a plugin that failed to load is named with its
error, typos get suggestions, and ``roadbench new-plugin`` writes a package that installs
and passes its conformance test as written.

The regression tests failed on commit 03014d2 (the failure each saw is in its docstring)."""

import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from roadbench.bench.running.plugins import reset_plugins
from roadbench.cli import main

HERE = Path(__file__).parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
from readme_blocks import file_blocks  # noqa: E402

EXE = Path(sys.executable).parent / "roadbench"
SID = "C-v25-n5-u2-s0"


def _env(tmp_path_factory, **extra) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "ROADBENCH_PLUGIN_MODULES")}
    env["ROADBENCH_CACHE"] = str(tmp_path_factory.getbasetemp() / "authorcache")
    env.update(extra)
    return env


@pytest.fixture
def readme_module(tmp_path):
    """An empty directory holding only the README's my_estimator.py, as written."""
    (tmp_path / "my_estimator.py").write_text(file_blocks()["my_estimator.py"])
    return tmp_path


@pytest.fixture
def fresh_plugins():
    reset_plugins()
    yield
    reset_plugins()


def test_unpackaged_module_in_the_current_directory_is_listed(readme_module,
                                                              tmp_path_factory):
    """Old code: ModuleNotFoundError: No module named 'my_estimator'."""
    r = subprocess.run([str(EXE), "list"], cwd=readme_module, capture_output=True, text=True,
                       env=_env(tmp_path_factory, ROADBENCH_PLUGIN_MODULES="my_estimator"))
    assert r.returncode == 0, r.stderr
    line = next(ln for ln in r.stdout.splitlines() if "my-flat" in ln)
    assert "module 'my_estimator' (ROADBENCH_PLUGIN_MODULES)" in line
    assert "failed to load" not in r.stdout


@pytest.mark.parametrize("pythonpath", [None, "."])
def test_unpackaged_module_runs_in_the_workers(readme_module, tmp_path_factory, pythonpath):
    """Old code, PYTHONPATH=.: the worker (in its private temporary directory) could not
    import my_estimator, so every row failed."""
    from roadbench.bench.running.store import ResultsStore

    extra = {"ROADBENCH_PLUGIN_MODULES": "my_estimator"}
    if pythonpath:
        extra["PYTHONPATH"] = pythonpath
    r = subprocess.run([str(EXE), "run", "--scenario", SID, "--estimator", "my-flat",
                        "--no-reference", "--out", "runs/mine", "--quiet"], cwd=readme_module,
                       capture_output=True, text=True, env=_env(tmp_path_factory, **extra))
    assert r.returncode == 0, r.stderr
    rows = [x for x in ResultsStore(readme_module / "runs/mine").read()
            if x["estimator"] != "mve-nominal"]  # the score's lower anchor, added by run
    assert [(x["estimator"], x["status"], x["error"]) for x in rows] == [("my-flat", "ok", "")]
    # a flat estimate: nRMSE exactly 1 (the mean-removed truth over its own RMS)
    assert rows[0]["nrmse"] == pytest.approx(1.0, rel=1e-12)


def test_a_plugin_that_failed_to_load_is_named_with_its_error(tmp_path, monkeypatch, capsys,
                                                            fresh_plugins):
    """Old code: only "unknown estimator 'my-flat'; registered: ..."."""
    (tmp_path / "my_estimator.py").write_text(
        "import roadbench\nimport torch_that_is_not_installed\n")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("ROADBENCH_PLUGIN_MODULES", "my_estimator")
    reset_plugins()
    code = main(["run", "--scenario", SID, "--estimator", "my-flat", "--out", "r"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert ("plugin(s) that failed to load: module 'my_estimator' (ROADBENCH_PLUGIN_MODULES): "
            "ModuleNotFoundError: No module named 'torch_that_is_not_installed'") in err[0]
    assert not (tmp_path / "r").exists()
    sys.modules.pop("my_estimator", None)


@pytest.mark.parametrize("typo, suggestion", [
    ("mve-nominl", "did you mean 'mve-nominal'?"),
    ("ekf-augmneted", "did you mean 'ekf-augmented'?"),
])
def test_a_typo_gets_a_suggestion(typo, suggestion, capsys, fresh_plugins):
    """Old code: no suggestion."""
    assert main(["run", "--scenario", SID, "--estimator", typo]) == 2
    err = capsys.readouterr().err
    assert f"unknown estimator {typo!r}; {suggestion}" in err


def _new_plugin(tmp_path) -> Path:
    assert main(["new-plugin", "my-smoother", "--dir", str(tmp_path / "my-smoother")]) == 0
    return tmp_path / "my-smoother"


def test_new_plugin_writes_a_package_whose_conformance_test_passes(tmp_path, capsys):
    """Old code: no such command. The generated test, run by pytest as a user would (its
    own directory, its own config), passes roadbench.testing.check_estimator."""
    root = _new_plugin(tmp_path)
    assert {p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file()} == {
        "pyproject.toml", "my_smoother/__init__.py", "tests/test_conformance.py", "README.md",
        ".github/workflows/benchmark.yml", ".gitignore"}
    import tomllib

    meta = tomllib.loads((root / "pyproject.toml").read_text())
    assert meta["project"]["name"] == "roadbench-my-smoother" and meta["project"]["version"]
    assert meta["project"]["entry-points"]["roadbench"] == {"my_smoother": "my_smoother"}
    assert meta["build-system"]["build-backend"] == "setuptools.build_meta"
    env = {**os.environ, "PYTHONPATH": str(root)}
    r = subprocess.run([sys.executable, "-m", "pytest", str(root), "-q", "-p",
                        "no:cacheprovider"], capture_output=True, text=True, env=env,
                       cwd=tmp_path)
    assert r.returncode == 0 and "1 passed" in r.stdout, r.stdout + r.stderr
    assert main(["new-plugin", "my-smoother", "--dir", str(root)]) == 2  # never overwrites
    assert "already exists and is not empty" in capsys.readouterr().err


@pytest.mark.slow
def test_new_plugin_installs_with_pip_and_registers_its_entry_point(tmp_path):
    """pip install -e of the generated package into a fresh virtual environment (which
    sees this environment's packages through a .pth file, so this one is untouched; pip
    fetches only the build backend); then roadbench lists it and its test passes."""
    root = _new_plugin(tmp_path)
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = venv / "bin" / "python"
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()"
                           "['purelib'])"], capture_output=True, text=True, check=True)
    parent = sysconfig.get_paths()["purelib"]  # with its own .pth files (editable installs)
    Path(site.stdout.strip(), "parent-env.pth").write_text(
        f"import site; site.addsitedir({parent!r})\n")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    r = subprocess.run([str(py), "-m", "pip", "install", "-q", "-e", str(root)],
                       capture_output=True, text=True, env=env, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    r = subprocess.run([str(py), "-m", "roadbench.cli", "list"], capture_output=True,
                       text=True, env=env, cwd=tmp_path)
    line = next(ln for ln in r.stdout.splitlines() if "my-smoother" in ln)
    assert "entry point 'my_smoother' (roadbench-my-smoother 0.1.0)" in line
    r = subprocess.run([str(py), "-m", "pytest", str(root), "-q", "-p", "no:cacheprovider"],
                       capture_output=True, text=True, env=env, cwd=tmp_path)
    assert r.returncode == 0 and "1 passed" in r.stdout, r.stdout + r.stderr
