"""The plugin author's whole path, from an empty directory with no repository on the path:
build roadbench's sdist and wheel (``twine check`` passes), install the wheel alone in a
fresh virtual environment, run the quick suite, ``new-plugin``, install it against the
wheel, its conformance test, ``roadbench submit`` (refused without a licence, then a
bundle whose SHA-256 is recomputed here), then ``roadbench evaluate`` with a test key on
the season's first 16 standard scenarios: the board (aggregates only) shows the new
estimator's hidden figures beside the built-in's, checked in Chromium; re-evaluating does
nothing; a bundle that needs a package outside the allow-list, one that tries the
network and one that exceeds the memory limit each get a report naming the cause and
leave the board's files and the season's store byte for byte as they were.

``-m ci``: 705 s here on a shared 2-core machine (three fresh environments, five
evaluations' worth of installs, three hidden runs). Needs ``build`` and ``twine``
(skipped without), bubblewrap, and pip's access to the index for the pinned wheels."""

from __future__ import annotations

import hashlib
import io
import json
import os
import re
import shutil
import socket
import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.ci


def _traversable(path: Path) -> None:
    """A hidden run as root drops its workers to 'nobody', who must reach the fresh
    environment's interpreter: o+x on every ancestor (what .ci/run does for its own)."""
    if os.geteuid() != 0:
        return
    for d in [path, *path.parents]:
        if d != Path("/") and not d.stat().st_mode & 0o001:
            d.chmod(d.stat().st_mode | 0o001)


def _board_files(board: Path) -> dict[str, str]:
    return {p.relative_to(board).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(board.rglob("*")) if p.is_file()}


def _bundle(base: Path, meta: dict, name: str, body: str,
            requires: tuple[str, ...] | list[str] = ()) -> Path:
    """A submission bundle of a one-module plugin ``roadbench-NAME`` whose estimator
    ``NAME`` runs ``body`` then returns a flat road (a real wheel: entry point, RECORD)."""
    import base64
    import textwrap

    from roadbench.bundle import write_bundle

    mod, dist = name.replace("-", "_"), f"roadbench_{name.replace('-', '_')}-0.1.0"
    code = "\n".join([
        "import numpy as np", "import roadbench", "",
        "class E(roadbench.Estimator):",
        f"    name, version, description = {name!r}, '1', 'a failing submission'",
        "    def estimate(self, task):",
        textwrap.indent(textwrap.dedent(body).strip("\n") or "pass", " " * 8),
        "        return roadbench.Estimate(profile=np.zeros((task.n_samples, 2)),",
        "            parameters={p: getattr(task.nominal, p) for p in task.unknowns})", "",
        "@roadbench.hookimpl", "def register_estimators(register):", "    register(E)", ""])
    files = {
        f"{mod}.py": code,
        f"{dist}.dist-info/METADATA": "Metadata-Version: 2.1\nName: roadbench-"
        f"{name}\nVersion: 0.1.0\n" + "".join(f"Requires-Dist: {r}\n" for r in requires),
        f"{dist}.dist-info/WHEEL": "Wheel-Version: 1.0\nGenerator: test\n"
        "Root-Is-Purelib: true\nTag: py3-none-any\n",
        f"{dist}.dist-info/entry_points.txt": f"[roadbench]\n{mod} = {mod}\n",
    }
    record = "".join(
        f"{n},sha256={base64.urlsafe_b64encode(hashlib.sha256(t.encode()).digest()).decode().rstrip('=')},{len(t.encode())}\n"  # noqa: E501
        for n, t in files.items()) + f"{dist}.dist-info/RECORD,,\n"
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for n, t in {**files, f"{dist}.dist-info/RECORD": record}.items():
            zf.writestr(n, t)
    wheel = f"roadbench_{mod}-0.1.0-py3-none-any.whl"
    out = base / f"{name}.submission.tar"
    write_bundle(out, {**meta, "distribution": f"roadbench-{name}", "version": "0.1.0",
                       "wheel": wheel, "estimators": [{"name": name, "version": "1"}]},
                 {wheel: buf.getvalue()})
    return out


def test_the_whole_path_from_an_empty_directory(tmp_path_factory):
    pytest.importorskip("build", reason="pip install build")
    if shutil.which("twine", path=str(Path(sys.executable).parent)) is None:
        pytest.skip("pip install twine")
    base = tmp_path_factory.mktemp("path")
    _traversable(base)
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "VIRTUAL_ENV", "ROADBENCH_PLUGIN_MODULES",
                        "ROADBENCH_PLUGINS", "ROADBENCH_SECRET_KEY")}
    env["ROADBENCH_CACHE"] = str(base / "cache")

    def run(cmd, cwd, ok=True, **kw):
        r = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True,
                           text=True, **kw)
        if ok:
            assert r.returncode == 0, f"{cmd}\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
        return r

    # 1. sdist and wheel, twine check, what the wheel holds
    dist = base / "dist"
    run([sys.executable, "-m", "build", "--outdir", dist, ROOT], base)
    wheel = next(dist.glob("roadbench-*.whl"))
    sdist = next(dist.glob("roadbench-*.tar.gz"))
    r = run([Path(sys.executable).parent / "twine", "check", "--strict", wheel, sdist], base)
    assert r.stdout.count("PASSED") == 2
    import roadbench

    assert wheel.name == f"roadbench-{roadbench.__version__}-py3-none-any.whl"
    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
        meta = zf.read(f"roadbench-{roadbench.__version__}.dist-info/METADATA").decode()
    tracked = run(["git", "ls-files", "roadbench", "plugins/roadbench_baselines"], ROOT)
    for path in tracked.stdout.split():  # every tracked module and data file is shipped
        shipped = path.replace("plugins/", "", 1)
        assert shipped in names, f"{path} is not in the wheel"
    assert not any(n.startswith(("tests/", "leaderboard/")) for n in names)
    for field in ("License-Expression: MIT", "Requires-Python: >=3.11",
                  "Description-Content-Type: text/markdown", "Project-URL: Source",
                  "Classifier: Programming Language :: Python :: 3.11"):
        assert field in meta
    with tarfile.open(sdist) as tar:
        assert {f"roadbench-{roadbench.__version__}/{f}" for f in (
            "LICENSE", "CHANGELOG.md", "README.md", "pyproject.toml")} <= set(tar.getnames())

    # 2. the wheel alone in a fresh environment, its dependencies from a wheelhouse of
    # roadbench's pinned runtime set (the versions of this session, fetched once: also
    # the evaluation's allow-list below); the quick suite from an empty directory
    from roadbench.evaluate import pinned_requirements

    wheelhouse = base / "wheelhouse"
    run([sys.executable, "-m", "pip", "download", "-q", "--only-binary", ":all:", "-d",
         wheelhouse, *pinned_requirements()], base)
    venv = base / "venv"
    run([sys.executable, "-m", "venv", venv], base)
    py, rb = venv / "bin" / "python", venv / "bin" / "roadbench"
    run([py, "-m", "pip", "install", "-q", "--no-index", "--find-links", wheelhouse, wheel],
        base)
    empty = base / "empty"
    empty.mkdir()
    r = run([py, "-c", "import roadbench, sys; print(roadbench.__file__); print(sys.path)"],
            empty)
    assert r.stdout.splitlines()[0].startswith(str(venv))
    assert str(ROOT) not in r.stdout
    run([rb, "run", "--suite", "quick", "--estimator", "mve-nominal", "--no-reference",
         "--no-oracle", "--out", "runs/q", "--quiet", "--jobs", "2"], empty)
    rows = pd.read_json(empty / "runs/q/results.jsonl", lines=True)
    assert len(rows) == 5  # the quick suite's 5 scenarios

    # 3. new-plugin, installed against the wheel, its conformance test
    run([rb, "new-plugin", "my-smoother"], empty)
    plugin = empty / "my-smoother"
    run([py, "-m", "pip", "install", "-q", "--find-links", dist, f"{plugin}[test]"], empty)
    r = run([rb, "list"], empty)
    assert "entry point 'my_smoother' (roadbench-my-smoother 0.1.0)" in r.stdout
    r = run([py, "-m", "pytest", plugin, "-q", "-p", "no:cacheprovider"], empty)
    assert "1 passed" in r.stdout

    # 4. submit: refused without a licence (one line, exit 2, no bundle), then a bundle
    r = run([rb, "submit"], plugin, ok=False)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "a licence" in r.stderr and not (plugin / "dist").exists()
    text = (plugin / "pyproject.toml").read_text()
    text = text.replace('# authors = [{ name = "Your Name", email = "you@example.org" }]',
                        'authors = [{ name = "Ada L", email = "ada@example.org" }]')
    text = text.replace('# license = "MIT"', 'license = "MIT"')
    (plugin / "pyproject.toml").write_text(text)
    r = run([rb, "submit", "--jobs", "2"], plugin)
    path = Path(plugin, re.search(r"^wrote (.+)$", r.stdout, re.M).group(1))
    sha = re.search(r"^sha256 ([0-9a-f]{64})$", r.stdout, re.M).group(1)
    assert hashlib.sha256(path.read_bytes()).hexdigest() == sha
    with tarfile.open(path) as tar:
        manifest = json.loads(tar.extractfile("manifest.json").read())
        whl = tar.extractfile(manifest["wheel"]).read()
    assert manifest["wheel_sha256"] == hashlib.sha256(whl).hexdigest()
    assert (manifest["license"], manifest["contact"]) == ("MIT", "ada@example.org")
    assert manifest["estimators"] == [{"name": "my-smoother", "version": "1", "description":
                                       "a flat road and the nominal vehicle (skeleton)"}]
    assert manifest["roadbench_version"] == roadbench.__version__
    from roadbench.scenarios import OFFICIAL_QUICK_SUITE
    from roadbench.scenarios.suites import suite_ids

    local = manifest["local_run"]["estimators"]["my-smoother"]
    # a flat estimate: nRMSE exactly 1 (the mean-removed truth over its own RMS)
    # the skeleton serves every grade: all of the official quick suite's scenarios are ok
    assert local["ok"] == len(suite_ids(OFFICIAL_QUICK_SUITE)) == 6
    assert local["nrmse_median"] == pytest.approx(1.0, rel=1e-6)

    # 5. a board: the built-in's hidden run of the season's first 16 scenarios (enough
    # for the board to publish its aggregates: season.MIN_CELL) with a test key; the
    # per-row results stay in the private store, the board holds aggregates only
    from roadbench.bench.reporting.season import MIN_CELL

    ids = suite_ids("standard")[:MIN_CELL]
    key = base / "test.key"
    fp = re.search(r"fingerprint ([0-9a-f]{16})", run([rb, "keygen", key], empty).stdout
                   ).group(1)
    store = base / "season"
    run([rb, "run", "--secret-key", key, *[a for i in ids for a in ("--scenario", i)],
         "--estimator", "mve-nominal", "--no-reference", "--no-oracle", "--out", store,
         "--quiet", "--jobs", "2"], empty)
    board = base / "board"
    run([rb, "leaderboard", store, "--secret-key", key, "--publish", board], empty)

    # 6. the allow-list: the wheelhouse holds the fresh environment's whole pinned set
    pins = run([py, "-c", "from roadbench.evaluate import pinned_requirements as p; "
                "print(chr(10).join(p()))"], empty).stdout.split()
    assert sorted(pins) == sorted(pinned_requirements())

    def evaluate(bundle, first=MIN_CELL):
        return run([rb, "evaluate", bundle, "--secret-key", key, "--board", board,
                    "--store", store, "--wheelhouse", wheelhouse, "--roadbench-wheel", wheel,
                    "--suite", "standard", "--first", first, "--work", base / "evaluations",
                    "--jobs", "2"], empty, ok=False)

    # 7. evaluate: published beside the built-in, with provenance
    r = evaluate(path)
    assert r.returncode == 0 and f"bundle {sha}: published" in r.stdout, r.stdout + r.stderr
    record = json.loads((board / "submissions" / f"{sha}.json").read_text())
    assert record["key_fingerprint"] == fp
    assert record["rows"] == {"my-smoother": {"ok": MIN_CELL}}
    assert record["suite"] == f"standard[:{MIN_CELL}]" and record["scenarios"] == MIN_CELL
    # the trusted environment holds roadbench and the lock; the plugin is apart from it
    env_ = record["environment"]
    assert env_["submission_packages"] == [f"roadbench-my-smoother=={manifest['version']}"]
    assert not any("my-smoother" in p or "my_smoother" in p for p in env_["packages"])
    assert f"roadbench=={roadbench.__version__}" in env_["packages"]
    from roadbench.bench.reporting.leaderboard import load_results
    from roadbench.scenarios.secret import SecretKey

    rows = load_results(store, secret=SecretKey.load(key))  # the store verifies
    assert rows.groupby("estimator")["scenario"].nunique().to_dict() == {
        "mve-nominal": MIN_CELL, "my-smoother": MIN_CELL}
    assert not (board / "hidden.csv").exists()  # aggregates only
    summary = pd.read_csv(board / "summary.csv").set_index("estimator")
    assert set(summary.index) == {"mve-nominal", "my-smoother"}
    # a flat estimate's nRMSE is exactly 1 on every scenario (the mean-removed truth over
    # its own RMS), so its median and both bounds of its interval are 1
    assert summary.loc["my-smoother", ["nrmse_median", "nrmse_median_lo",
                                       "nrmse_median_hi"]].tolist() == [1, 1, 1]
    builtin = float(summary.loc["mve-nominal", "nrmse_median"])
    assert 0 < builtin < 10 and builtin != 1
    md = (board / "LEADERBOARD.md").read_text()
    assert "| my-smoother |" in md and "| mve-nominal |" in md

    # 8. the same bundle again: nothing done, the board unchanged
    before = _board_files(board)
    stored = hashlib.sha256((store / "results.jsonl").read_bytes()).hexdigest()
    r = evaluate(path)
    assert r.returncode == 0 and "already-published" in r.stdout
    assert _board_files(board) == before

    # 9. bundles that fail: each a report naming the cause, the board byte for byte as it
    # was (the SHA-256 of every file), no row of theirs anywhere on it
    def refused(bundle, status, *words):
        r = evaluate(bundle, first=2)
        assert r.returncode == 1, r.stdout + r.stderr
        line = r.stdout.splitlines()[0]
        assert f": {status}: " in line, r.stdout
        for w in words:
            assert w in line, r.stdout
        report = json.loads(Path(re.search(r"^report: (.+)$", r.stdout, re.M).group(1))
                            .read_text())
        assert report["status"] == status and report["detail"] in line
        assert _board_files(board) == before
        assert hashlib.sha256((store / "results.jsonl").read_bytes()).hexdigest() == stored
        return line

    meta = {k: manifest[k] for k in ("author", "contact", "license", "roadbench_version")}
    # a dependency outside the allow-list: it does not install
    refused(_bundle(base, meta, "other", "", requires=["not-on-the-allow-list>=1"]),
            "install-failed", "not-on-the-allow-list")
    # the network: a listener on this host sees no connection, the report says why
    with socket.create_server(("127.0.0.1", 0)) as listener:
        listener.settimeout(0)
        port = listener.getsockname()[1]
        refused(_bundle(base, meta, "phone-home", f"""
        import socket
        socket.create_connection(("127.0.0.1", {port}), timeout=5).sendall(b"truth?")
        """), "conformance-failed", "phone-home fails the conformance kit",
                "ConnectionRefusedError", "no network")
        with pytest.raises(BlockingIOError):
            listener.accept()
    # memory: within the limit on the conformance kit's 800-sample drive, beyond it (an
    # address space of 7 GiB, over the default 6 GiB) on every hidden drive
    line = refused(_bundle(base, meta, "memory-hog", """
        if task.n_samples > 1000:
            np.empty(7 * 2**30, dtype=np.uint8)
        """), "run-failed", "no estimate of memory-hog succeeded",
                   "2 × failed: the estimator exceeded its memory limit")
    assert "ok" not in line

    # 10. the published page, in a browser: the new estimator and its hidden figures
    # beside the built-in's, and no per-scenario value
    sync = pytest.importorskip("playwright.sync_api", reason="pip install playwright")
    exe = next((shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome")
                if shutil.which(n)), None)
    if exe is None:
        pytest.skip("no chromium on PATH: the page was not checked in a browser")
    with sync.sync_playwright() as p:
        b = p.chromium.launch(executable_path=exe, args=["--no-sandbox"])
        pg = b.new_page(viewport={"width": 1280, "height": 900})
        errors = []
        pg.on("pageerror", lambda e: errors.append(str(e)))
        pg.goto((board / "index.html").resolve().as_uri())
        table = pg.eval_on_selector(
            "table", "t => [...t.rows].map(r => [...r.cells].map(c => c.innerText.trim()))")
        text = pg.inner_text("body")
        b.close()
    assert not errors
    # the summary's heads carry their units and an interval line; a cell's figure is its
    # first line (the interval below it)
    head = [h.split("\n")[0] for h in table[0]]
    body = {r[head.index("estimator")]: dict(zip(head, (c.split("\n")[0] for c in r),
                                                 strict=True)) for r in table[1:]}
    assert set(body) == {"mve-nominal", "my-smoother"}
    assert body["my-smoother"]["median nRMSE"] == "1"
    assert float(body["mve-nominal"]["median nRMSE"]) == pytest.approx(builtin, rel=1e-2)
    assert body["my-smoother"]["scenarios"] == str(MIN_CELL)
    assert fp in text and not any(i in text for i in ids)
