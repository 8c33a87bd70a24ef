"""The README's command blocks: each command is run as written by ``.ci/run`` (through
``tests/readme_blocks.py``) or listed, with its reason, as documented only; what they
need exists on a fresh clone."""

import re
import sys
import tomllib
from pathlib import Path

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))
import readme_blocks  # noqa: E402
from readme_blocks import NOT_RUN, README, blocks, file_blocks, is_run  # noqa: E402

ROOT = HERE.parent


def _commands():
    return [(b, c) for b in blocks() for c in b.commands]


def test_every_command_is_run_or_documented_only_with_a_reason():
    cmds = _commands()
    assert len(cmds) >= 25
    listed = {readme_blocks._bare(c) for _, c in cmds if not is_run(c)}
    # no stale entry: every command of the allow-list is in the README
    assert listed == set(NOT_RUN), set(NOT_RUN) - listed
    assert all(reason.strip() for reason in NOT_RUN.values())
    text = README.read_text()
    assert "tests/readme_blocks.py --run" in text and "`NOT_RUN`" in text
    # the README's first two commands stay: install + quick run, then the tests
    first = blocks()[0].commands
    assert first[0].startswith('pip install -e ".[test]" && roadbench run --suite quick')
    assert first[1] == "python -m pytest"


def test_ci_runs_the_readme_blocks():
    ci = (ROOT / ".ci/run").read_text()
    assert "python tests/readme_blocks.py --run" in ci


def test_no_command_holds_placeholders():
    """Old README: `--format md|csv|html [--out F]` (a pipe into a command `csv`)."""
    for b, c in _commands():
        bare = readme_blocks._bare(c)
        assert not re.search(r"\w\|\w|\[--|\bF\b|DIR\b|NAME\b", bare), (b.line, c)


def test_the_readme_pyproject_is_a_whole_installable_project():
    """Old README: one line, `[project.entry-points.roadbench] my = "my_estimator"`."""
    files = file_blocks()
    assert set(files) >= {"my_estimator.py", "pyproject.toml"}
    meta = tomllib.loads(files["pyproject.toml"])
    assert meta["build-system"]["build-backend"] == "setuptools.build_meta"
    assert meta["project"]["name"] and meta["project"]["version"]
    assert meta["project"]["entry-points"]["roadbench"] == {"my": "my_estimator"}
    assert meta["tool"]["setuptools"]["py-modules"] == ["my_estimator"]
    author = [b for b in blocks() if b.empty_dir and b.files]
    assert len(author) == 1 and set(author[0].files) == {"my_estimator.py", "pyproject.toml"}


def _builtin_estimators() -> set[str]:
    import roadbench_baselines

    found: list = []
    roadbench_baselines.register_estimators(register=found.append)
    return {cls.name for cls in found}


def test_every_estimator_a_command_names_exists_by_then_on_a_fresh_clone(
        example_plugin):
    """Old README: the standard suite's command named axle-displacement, which a fresh
    install (pip install -e ".[test]") does not have: it is the example plugin's."""
    import roadbench_example

    example: list = []
    roadbench_example.register_estimators(register=example.append)
    provided_by = {  # estimator -> the README command that makes it available
        **{cls.name: "pip install -e plugins/roadbench-example" for cls in example},
        "my-smoother": "roadbench new-plugin my-smoother",
        "my-flat": "ROADBENCH_PLUGIN_MODULES=my_estimator",
    }
    builtin = _builtin_estimators()
    assert "axle-displacement" not in builtin
    seen: list[str] = []
    for b, c in _commands():
        for name in re.findall(r"--estimator\s+(\S+)", c):
            if name in builtin:
                continue
            assert name in provided_by, (b.line, name)
            assert any(provided_by[name] in s for s in seen + [c]), (b.line, name)
        seen.append(c)


def test_the_reliability_section_counts_the_commands():
    text = " ".join(README.read_text().split())
    cmds = _commands()
    run, skipped = sum(is_run(c) for _, c in cmds), sum(not is_run(c) for _, c in cmds)
    assert (f"its {len(cmds)} commands are checked (`tests/test_readme.py`); {run} are run "
            "by `.ci/run`") in text
    assert f"{skipped} are documented only" in text
