"""Submissions: the bundle format and its trusted reader, ``roadbench submit``'s refusals,
``roadbench check`` on estimators without a baseline row, the plugin's CI workflow.

The whole path (wheel, fresh environment, submit, evaluate, board) is
tests/test_submission_path.py (``-m ci``)."""

from __future__ import annotations

import hashlib
import io
import json
import tarfile
import tomllib
import zipfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

import roadbench
from roadbench import bundle as bundle_mod
from roadbench.bench.running.store import ResultsStore
from roadbench.bundle import BundleError, read_bundle, write_bundle
from roadbench.cli import main
from roadbench.scaffold import BASELINE, plugin_files
from roadbench.scenarios import OFFICIAL_QUICK_SUITE, OFFICIAL_SUITE
from roadbench.submit import SubmitError, conformance, quick_summary, read_metadata

ROOT = Path(__file__).resolve().parent.parent


def _wheel(dist="roadbench-my-smoother", version="0.1.0", extra: dict | None = None) -> tuple[
        str, bytes]:
    """A minimal wheel: ``(file name, bytes)``."""
    mod = dist.replace("-", "_")
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr(f"{mod}/__init__.py", "")
        zf.writestr(f"{mod}-{version}.dist-info/METADATA",
                    f"Metadata-Version: 2.4\nName: {dist}\nVersion: {version}\n")
        for name, text in (extra or {}).items():
            zf.writestr(name, text)
    return f"{mod}-{version}-py3-none-any.whl", buf.getvalue()


def _manifest(wheel: str, **over) -> dict:
    m = {"distribution": "roadbench-my-smoother", "version": "0.1.0", "author": "Ada L",
         "contact": "ada@example.org", "license": "MIT", "roadbench_version": "0.2.0",
         "wheel": wheel, "estimators": [{"name": "my-smoother", "version": "1"}]}
    m.update(over)
    return {k: v for k, v in m.items() if v is not None}


def _raw_tar(path: Path, members: list[tuple[tarfile.TarInfo, bytes]]) -> Path:
    with tarfile.open(path, "w") as tar:
        for info, data in members:
            info.size = len(data) if info.isreg() else 0
            tar.addfile(info, io.BytesIO(data) if info.isreg() else None)
    return path


# --------------------------------------------------------------------------- the bundle
def test_bundle_round_trip_and_its_sha256_recomputed_independently(tmp_path):
    name, whl = _wheel()
    a, b = tmp_path / "a.tar", tmp_path / "b.tar"
    sha = write_bundle(a, _manifest(name), {name: whl})
    assert sha == hashlib.sha256(a.read_bytes()).hexdigest()
    assert write_bundle(b, _manifest(name), {name: whl}) == sha  # same inputs, same bytes
    assert a.read_bytes() == b.read_bytes()
    got = read_bundle(a)
    assert got.sha256 == sha and got.files == {name: whl}
    assert got.manifest["files"][name] == {"sha256": hashlib.sha256(whl).hexdigest(),
                                           "size": len(whl)}
    with tarfile.open(a) as tar:  # fixed headers, manifest first
        infos = tar.getmembers()
    assert [i.name for i in infos] == ["manifest.json", name]
    assert {(i.mtime, i.uid, i.gid, i.mode, i.uname) for i in infos} == {(0, 0, 0, 0o644, "")}
    # any change of content changes the key
    assert write_bundle(b, _manifest(name, author="Ada M"), {name: whl}) != sha


def _valid_members(tmp_path) -> tuple[str, bytes, bytes]:
    name, whl = _wheel()
    path = tmp_path / "ok.tar"
    write_bundle(path, _manifest(name), {name: whl})
    with tarfile.open(path) as tar:
        manifest = tar.extractfile("manifest.json").read()
    return name, whl, manifest


def _info(name: str, kind=tarfile.REGTYPE, link: str = "") -> tarfile.TarInfo:
    i = tarfile.TarInfo(name)
    i.type, i.linkname = kind, link
    return i


@pytest.mark.parametrize("case, reason", [
    ("traversal", "is not a plain file name"),
    ("absolute", "is not a plain file name"),
    ("symlink", "is not a regular file"),
    ("directory", "is not a regular file"),
    ("tampered", "differs from its size or SHA-256"),
    ("unlisted", "differ from the manifest's list"),
    ("duplicate", "appears twice"),
    ("no-manifest", "no manifest.json"),
])
def test_the_trusted_reader_refuses_a_malformed_archive(tmp_path, case, reason):
    name, whl, manifest = _valid_members(tmp_path)
    members = [(_info("manifest.json"), manifest), (_info(name), whl)]
    if case == "traversal":
        members.append((_info("../evil.whl"), whl))
    elif case == "absolute":
        members.append((_info("/tmp/evil.whl"), whl))
    elif case == "symlink":
        members.append((_info("key.whl", tarfile.SYMTYPE, "/root/.ssh/id_rsa"), b""))
    elif case == "directory":
        members.append((_info("sub", tarfile.DIRTYPE), b""))
    elif case == "tampered":
        members[1] = (_info(name), whl[:-1] + bytes([whl[-1] ^ 1]))
    elif case == "unlisted":
        members.append((_info("extra.whl"), whl))
    elif case == "duplicate":
        members.append((_info(name), whl))
    elif case == "no-manifest":
        members = members[1:]
    path = _raw_tar(tmp_path / f"{case}.tar", members)
    with pytest.raises(BundleError, match=reason):
        read_bundle(path)


@pytest.mark.parametrize("field", ["license", "contact", "author", "version"])
def test_a_manifest_missing_a_required_field_is_refused(tmp_path, field):
    name, whl = _wheel()
    path = tmp_path / "b.tar"
    write_bundle(path, _manifest(name, **{field: None}), {name: whl})
    with pytest.raises(BundleError, match=f"the manifest has no {field}"):
        read_bundle(path)


@pytest.mark.parametrize("what, reason", [
    ("pth", r"\.pth start-up hook"),
    ("sdist", "is not a wheel"),
    ("mismatch", "the plugin wheel is roadbench-other 0.1.0"),
    ("escape", "is not a relative path"),
])
def test_the_trusted_reader_refuses_a_bad_wheel(tmp_path, what, reason):
    if what == "pth":
        name, whl = _wheel(extra={"evil.pth": "import os; os.system('id')\n"})
    elif what == "escape":
        name, whl = _wheel(extra={"../../etc/cron.d/x": "x"})
    elif what == "mismatch":
        name, whl = _wheel("roadbench-other")
    else:
        name, whl = "roadbench-my-smoother-0.1.0.tar.gz", b"\x1f\x8b not a wheel"
    path = tmp_path / "b.tar"
    write_bundle(path, _manifest(name), {name: whl})
    with pytest.raises(BundleError, match=reason):
        read_bundle(path)


def test_the_size_cap_is_checked_before_the_bundle_is_read(tmp_path, monkeypatch):
    name, whl = _wheel()
    path = tmp_path / "b.tar"
    write_bundle(path, _manifest(name), {name: whl})
    monkeypatch.setattr(bundle_mod, "MAX_BUNDLE_BYTES", path.stat().st_size - 1)
    with pytest.raises(BundleError, match="bytes \\(at most"):
        read_bundle(path)


def test_evaluate_reports_an_invalid_bundle_and_leaves_the_board_alone(tmp_path, capsys,
                                                                       monkeypatch):
    """An invalid bundle: exit 2, one report line, no work directory, the board's files
    byte for byte as before."""
    from roadbench import evaluate
    from roadbench.scenarios.secret import keygen

    monkeypatch.setattr(evaluate, "offline_prefix", lambda: [])  # no bwrap needed here
    keygen(tmp_path / "key")
    board = tmp_path / "board"
    board.mkdir()
    (board / "index.html").write_text("<html>before</html>")
    name, whl = _wheel(extra={"evil.pth": "import os\n"})
    bad = tmp_path / "bad.tar"
    write_bundle(bad, _manifest(name), {name: whl})
    (tmp_path / "wh").mkdir()
    (tmp_path / "rb.whl").write_bytes(b"")
    (tmp_path / "store").mkdir()
    code = main(["evaluate", str(bad), "--secret-key", str(tmp_path / "key"), "--board",
                 str(board), "--store", str(tmp_path / "store"),
                 "--wheelhouse", str(tmp_path / "wh"), "--roadbench-wheel",
                 str(tmp_path / "rb.whl"), "--work", str(tmp_path / "work")])
    out = capsys.readouterr().out
    assert code == 2
    assert f"bundle {hashlib.sha256(bad.read_bytes()).hexdigest()}: invalid-bundle" in out
    assert ".pth start-up hook" in out
    assert sorted(p.name for p in board.iterdir()) == ["index.html"]
    assert (board / "index.html").read_text() == "<html>before</html>"
    assert not (tmp_path / "work").exists()


# --------------------------------------------------------------------------- submit
def _plugin(tmp_path, **meta) -> Path:
    root = tmp_path / "my-smoother"
    assert main(["new-plugin", "my-smoother", "--dir", str(root),
                 *[a for k, v in meta.items() for a in (f"--{k}", v)]]) == 0
    return root


@pytest.mark.parametrize("missing, named", [
    ("license", "a licence"), ("email", "a contact email"), ("author", "an author's name")])
def test_submit_refuses_missing_metadata_in_one_line_and_writes_nothing(
        tmp_path, capsys, missing, named):
    meta = {"author": "Ada L", "email": "ada@example.org", "license": "MIT"}
    meta.pop(missing)
    root = _plugin(tmp_path, **meta)
    capsys.readouterr()
    before = sorted(p.relative_to(root) for p in root.rglob("*"))
    assert main(["submit", str(root)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and named in err[0] and "nothing submitted" in err[0]
    assert sorted(p.relative_to(root) for p in root.rglob("*")) == before  # no dist/
    if missing == "author":  # the email alone is not an author
        assert "contact email" not in err[0]


def test_submit_refuses_a_contact_that_is_not_an_email(tmp_path):
    root = _plugin(tmp_path, author="Ada L", email="ada at example", license="MIT")
    with pytest.raises(SubmitError, match="is not an email address"):
        read_metadata(root)


def test_the_generated_metadata_is_what_the_manifest_carries(tmp_path):
    root = _plugin(tmp_path, author="Ada L", email="ada@example.org", license="MIT")
    meta = read_metadata(root)
    assert (meta.distribution, meta.version, meta.author, meta.contact, meta.license) == (
        "roadbench-my-smoother", "0.1.0", "Ada L", "ada@example.org", "MIT")
    assert meta.entry_points == {"my_smoother": "my_smoother"}


class _Shapeless(roadbench.Estimator):
    """Returns one wheel's profile instead of two (a conformance failure)."""

    name, version = "shapeless", "1"

    def estimate(self, task):
        return roadbench.Estimate(profile=np.zeros(task.n_samples),
                                  parameters={p: getattr(task.nominal, p)
                                              for p in task.unknowns})


def test_submit_refuses_an_estimator_that_fails_the_conformance_kit():
    with pytest.raises(SubmitError, match="shapeless fails the conformance kit"):
        conformance([SimpleNamespace(name="shapeless", cls=_Shapeless)])


# --------------------------------------------------------------------------- check
def _rows(name: str, n: int = 3) -> pd.DataFrame:
    base = pd.read_csv(ROOT / "leaderboard" / "world2" / "baseline.csv")
    rows = base[base["estimator"] == "mve-nominal"].head(n).copy()
    rows["estimator"] = name
    return rows


def test_check_names_an_estimator_without_baseline_rows_and_fails(tmp_path, capsys):
    """Old code: the new estimator's rows were skipped in silence, exit 0."""
    base, run = tmp_path / "base.csv", tmp_path / "run.csv"
    _rows("mve-nominal").to_csv(base, index=False)
    pd.concat([_rows("mve-nominal"), _rows("my-smoother")]).to_csv(run, index=False)
    assert main(["check", str(run), "--baseline", str(base)]) == 1
    out, err = capsys.readouterr()
    assert "compared 3 (estimator, scenario) pairs" in out
    assert "new: my-smoother has no row in the baseline" in out
    assert "my-smoother" in err and "--allow-new" in err
    assert main(["check", str(run), "--baseline", str(base), "--allow-new"]) == 0
    assert "new: my-smoother" in capsys.readouterr().out  # still named


def test_check_passes_when_every_estimator_has_a_baseline(tmp_path, capsys):
    base = tmp_path / "base.csv"
    pd.concat([_rows("mve-nominal"), _rows("my-smoother")]).to_csv(base, index=False)
    assert main(["check", str(base), "--baseline", str(base)]) == 0
    assert "new:" not in capsys.readouterr().out


def test_the_local_summary_counts_not_applicable_rows_apart_from_failures(tmp_path):
    """A grade the estimator does not serve gives "not applicable" rows (its declared
    requires); they are neither ok nor failed in the manifest's local summary."""
    store = ResultsStore(tmp_path)
    for i, status in enumerate(["ok", "ok", "not applicable", "failed"]):
        store.append({"estimator": "e", "version": "1", "scenario": f"w3-A-v10-n0-u8-paper-"
                      f"ideal-s{i}", "status": status,
                      "nrmse": 0.1 * (i + 1) if status == "ok" else None,
                      "param_error_pct": 1.0 if status == "ok" else None})
    got = quick_summary(tmp_path, ["e"])["e"]
    assert (got["scenarios"], got["ok"], got["not_applicable"], got["failed"]) == (4, 2, 1, 1)
    assert got["nrmse_median"] == pytest.approx(0.15)  # the median of the two ok rows


# --------------------------------------------------------------------------- scaffold
def test_the_plugin_ci_runs_conformance_the_quick_suite_and_checks_its_own_baseline():
    files = plugin_files("my-smoother", "Ada L", "ada@example.org", "MIT")
    flow = files[".github/workflows/benchmark.yml"]
    yaml = pytest.importorskip("yaml")
    steps = yaml.safe_load(flow)["jobs"]["benchmark"]["steps"]
    runs = [s.get("run", "") for s in steps]
    assert any("python -m pytest" in r for r in runs)
    quick = next(r for r in runs if r.startswith("roadbench run --suite "))
    # the official board's world: its quick suite (every sensor grade, phone included)
    assert quick.startswith(f"roadbench run --suite {OFFICIAL_QUICK_SUITE} ")
    assert OFFICIAL_QUICK_SUITE == "quick-w3" and OFFICIAL_SUITE.endswith("-w3")
    assert "--estimator my-smoother" in quick and "--out runs/quick" in quick
    assert any(f"roadbench check runs/quick --baseline {BASELINE}" in r for r in runs)
    # the README makes that baseline with the very same run
    readme = files["README.md"]
    assert quick in readme
    assert f"roadbench leaderboard runs/quick --format csv --out {BASELINE}" in readme
    assert "roadbench submit" in readme
    meta = tomllib.loads(files["pyproject.toml"])["project"]
    assert meta["license"] == "MIT"
    assert meta["authors"] == [{"name": "Ada L", "email": "ada@example.org"}]
    assert meta["dependencies"][0] == f"roadbench>={roadbench.__version__}"


# --------------------------------------------------------------------------- packaging
def test_package_metadata_is_complete():
    """What twine check and the index need, in pyproject.toml; the version in one place."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["readme"] == {"file": "README.md", "content-type": "text/markdown"}
    assert project["license"] == "MIT" and project["license-files"] == ["LICENSE"]
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")
    assert {"Homepage", "Source", "Issues", "Changelog"} <= set(project["urls"])
    assert "Programming Language :: Python :: 3.11" in project["classifiers"]
    assert project["requires-python"] == ">=3.11"
    assert roadbench.__version__ == "0.2.0"
    changelog = (ROOT / "CHANGELOG.md").read_text()
    assert "## [Unreleased]" in changelog and f"## [{roadbench.__version__}]" in changelog


def test_pinned_requirements_are_the_installed_runtime_closure():
    import importlib.metadata as md

    from roadbench.evaluate import pinned_requirements

    pins = dict(p.split("==") for p in pinned_requirements())
    for name in ("numpy", "scipy", "pandas", "gymnasium", "pluggy", "pyarrow"):
        assert pins[name] == md.version(name)
    assert "pytest" not in pins and "roadbench" not in pins  # test extras, itself
    # transitive: pandas needs python-dateutil, which needs nothing in the test extras
    assert "python-dateutil" in pins


def test_the_manifest_json_is_canonical(tmp_path):
    name, whl = _wheel()
    write_bundle(tmp_path / "b.tar", _manifest(name), {name: whl})
    with tarfile.open(tmp_path / "b.tar") as tar:
        text = tar.extractfile("manifest.json").read().decode()
    assert text == json.dumps(json.loads(text), indent=2, sort_keys=True) + "\n"
