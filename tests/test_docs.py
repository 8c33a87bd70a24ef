"""The user documentation: a short README, an API reference in step with the code, a
docstring on every public name, and no development chronology in what users read."""

import importlib
import inspect
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "docs"))
import reference_pages  # noqa: E402

#: what users read: the README and every page of the site (docs/*.md, the generated
#: reference included); CHANGELOG.md and git hold the history
USER_DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]

#: phrases that narrate how or when the project was developed
CHRONOLOGY = re.compile(
    r"\bissues? ?#?\d+|\bstops? \d+|\bthis stop\b|\bsessions?\b|\bload average\b|"
    r"\bat a load\b|\bprevious(ly)? (version|release|session)|\bduring development\b|"
    r"\bwe (now|have now)\b|\bis now\b|\bare now\b",
    re.IGNORECASE)


def test_the_readme_is_short_and_starts_with_the_two_commands():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= 200
    assert lines[:3] == ["# roadbench", "", "```bash"]
    assert lines[3].startswith('pip install -e ".[test]" && roadbench run ')
    assert lines[4] == "python -m pytest"


def test_no_user_document_narrates_the_projects_development():
    found = [f"{doc.relative_to(ROOT)}:{n}: {m.group(0)!r}"
             for doc in USER_DOCS
             for n, line in enumerate(doc.read_text().splitlines(), 1)
             for m in CHRONOLOGY.finditer(line)]
    assert not found, "\n".join(found)


def test_the_chronology_pattern_finds_what_it_is_for():
    """The pattern is not vacuous: the old README's lines are caught."""
    for line in ("as measured in stops 21 and 22", "re-run this stop", "issue 15 says",
                 "another session's training", "at a load near 20"):
        assert CHRONOLOGY.search(line), line
    for line in ("the pavement's static compliance", "IRI of the road, m/km",
                 "the issue of units"):
        assert not CHRONOLOGY.search(line), line


def test_the_api_reference_pages_match_the_public_names():
    """``docs/reference/*.md`` are what ``docs/reference_pages.py`` writes today."""
    done = subprocess.run([sys.executable, str(ROOT / "docs" / "reference_pages.py"),
                           "--check"], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr


@pytest.mark.parametrize("package", [p for p, _, _ in reference_pages.PACKAGES])
def test_every_public_name_has_a_docstring(package):
    module = importlib.import_module(package)
    missing = []
    for name in module.__all__:
        obj = getattr(module, name)
        if (inspect.isclass(obj) or inspect.isfunction(obj)) and not inspect.getdoc(obj):
            missing.append(name)
    assert not missing, f"{package}: {missing}"


def test_every_page_of_the_site_is_reachable():
    """Every docs/*.md page is in mkdocs.yml's nav (or declared not_in_nav)."""
    config = (ROOT / "mkdocs.yml").read_text()
    pages = {p.relative_to(ROOT / "docs").as_posix()
             for p in (ROOT / "docs").rglob("*.md")}
    listed = set(re.findall(r"([\w/-]+\.md)", config))
    assert pages <= listed, sorted(pages - listed)


def test_the_citation_file_names_this_version():
    import yaml  # installed with the test extra (dask requires pyyaml); CITATION.cff is YAML

    import roadbench

    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert cff["cff-version"] == "1.2.0"
    assert str(cff["version"]) == roadbench.__version__
    assert cff["title"] and cff["authors"] and cff["license"] == "MIT"


def test_the_readme_example_runs_and_prints_what_it_says(capsys, tmp_path, monkeypatch):
    """The ten-line example, executed as written: an IRI in m/km inside ISO 8608 class B's
    usual range for a simulated class-B road, and the axle-displacement guess's nRMSE
    scored against the truth (positive and finite; a guess, so not near 0)."""
    monkeypatch.setenv("ROADBENCH_CACHE", str(tmp_path))
    text = (ROOT / "README.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.DOTALL).group(1)
    assert len(code.strip().splitlines()) <= 10
    exec(compile(code, "README.md", "exec"), {})
    iri, nrmse = (float(v) for v in capsys.readouterr().out.split())
    assert 1.0 < iri < 8.0
    assert 0.05 < nrmse < 2.0
