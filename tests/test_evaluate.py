"""``roadbench evaluate``'s control flow on a small board: what is published, the content
key, and that every failure leaves the board's files byte for byte as they were.

The environment, the probe and the hidden run are replaced here by stand-ins (the real
ones, with pip, a fresh venv and a hidden run, are exercised by
tests/test_submission_path.py, ``-m ci``); the stand-in run writes real result rows (the
committed board's rows of mve-nominal under the new estimator's name) into a real store.
"""

from __future__ import annotations

import hashlib
import io
import json
import sys
import zipfile
from pathlib import Path

import pandas as pd
import pytest

from roadbench import evaluate as ev
from roadbench.bench.running.store import ResultsStore
from roadbench.bundle import write_bundle
from roadbench.scenarios.secret import SecretKey, keygen

ROOT = Path(__file__).resolve().parent.parent
N = 16  # scenarios of the small board


def _board_files(board: Path) -> dict[str, str]:
    return {p.relative_to(board).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(board.rglob("*")) if p.is_file()}


def _store(directory: Path, rows: pd.DataFrame, key) -> None:
    """``rows`` written as a hidden run's store of ``key`` (HMAC'd)."""
    store = ResultsStore(directory, secret=key)
    for _, r in rows.iterrows():
        store.append({k: (None if isinstance(v, float) and v != v else v)
                      for k, v in r.to_dict().items()})


@pytest.fixture(scope="module")
def base_board(tmp_path_factory):
    """The committed public rows of mve-nominal and ekf-augmented on N scenarios of world
    2's board, keyed to a test key as if hidden, as the season's private store, and a board
    standing in for the published files (evaluate reads none of them): (key, board, store,
    its rows)."""
    tmp = tmp_path_factory.mktemp("base")
    key = keygen(tmp / "key")
    hidden = pd.read_csv(ROOT / "leaderboard" / "world2" / "baseline.csv")
    ids = sorted(hidden["scenario"].unique())[:N]
    rows = hidden[hidden["estimator"].isin(["mve-nominal", "ekf-augmented"])
                  & hidden["scenario"].isin(ids)].copy()
    rows["key_fingerprint"] = key.fingerprint
    _store(tmp / "store", rows, key)
    board = tmp / "board"
    board.mkdir()
    (board / "index.html").write_text("<html>the board as published before</html>")
    (board / "plots").mkdir()
    (board / "plots" / "a.png").write_bytes(b"png before")
    return key, board, tmp / "store", rows


@pytest.fixture
def setup(tmp_path, base_board):
    """(key, board, bundle, wheelhouse, roadbench wheel, rows): a copy of the base board
    and of its store (``tmp_path/"store"``), a bundle of a stand-in wheel, an empty
    wheelhouse."""
    import shutil

    key, base, base_store, rows = base_board
    board = tmp_path / "board"
    shutil.copytree(base, board)
    shutil.copytree(base_store, tmp_path / "store")
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr("my_smoother/__init__.py", "")
        zf.writestr("roadbench_my_smoother-0.1.0.dist-info/METADATA",
                    "Metadata-Version: 2.4\nName: roadbench-my-smoother\nVersion: 0.1.0\n")
    wheel = "roadbench_my_smoother-0.1.0-py3-none-any.whl"
    bundle = tmp_path / "b.submission.tar"
    write_bundle(bundle, {
        "distribution": "roadbench-my-smoother", "version": "0.1.0", "author": "Ada L",
        "contact": "ada.secret@example.org", "license": "MIT", "roadbench_version": "0.2.0",
        "wheel": wheel, "estimators": [{"name": "my-smoother", "version": "1"}]},
        {wheel: buf.getvalue()})
    (tmp_path / "wh").mkdir()
    (tmp_path / "rb.whl").write_bytes(b"stand-in")
    return key, board, bundle, tmp_path / "wh", tmp_path / "rb.whl", rows


def _stand_ins(monkeypatch, rows, status="ok", install="", probe=""):
    calls = []

    def build(work, *a, **k):
        calls.append("build")
        return (None, install) if install else (Path(sys.executable), "")

    def fake_probe(*a, **k):
        calls.append("probe")
        return probe

    def run(py, names, key, suite, out, work, limits, jobs=None, scenarios=None):
        calls.append("run")
        store = ResultsStore(out, secret=SecretKey.load(key))
        for _, r in rows[rows["estimator"] == "mve-nominal"].iterrows():
            row = {k: (None if isinstance(v, float) and v != v else v)
                   for k, v in r.to_dict().items()}
            row.update(estimator="my-smoother", version="1", status=status,
                       error="" if status == "ok" else "timeout: exceeded the run's --timeout")
            store.append(row)
        return 0, ""

    monkeypatch.setattr(ev, "offline_prefix", lambda: [])  # no bwrap needed here
    monkeypatch.setattr(ev, "build_environment", build)
    monkeypatch.setattr(ev, "probe", fake_probe)
    monkeypatch.setattr(ev, "run_hidden_suite", run)
    return calls


def _evaluate(setup, tmp_path):
    key, board, bundle, wh, rb, _ = setup
    return ev.evaluate(bundle, key.path, board, store=tmp_path / "store",
                       work=tmp_path / "work", wheelhouse=wh, roadbench_wheel=rb,
                       lock=tmp_path / "no-lock.txt")


def _store_sha(tmp_path: Path) -> str:
    return hashlib.sha256((tmp_path / "store" / "results.jsonl").read_bytes()).hexdigest()


@pytest.mark.ci  # one publication of the board: 14 s
def test_a_good_bundle_is_published_with_its_provenance_then_never_rerun(
        setup, tmp_path, monkeypatch):
    key, board, bundle, *_, rows = setup
    calls = _stand_ins(monkeypatch, rows)
    result = _evaluate(setup, tmp_path)
    assert result.status == "published", result.detail
    assert calls == ["build", "probe", "run"]
    sha = hashlib.sha256(bundle.read_bytes()).hexdigest()
    record = json.loads((board / "submissions" / f"{sha}.json").read_text())
    assert record["bundle_sha256"] == sha and record["key_fingerprint"] == key.fingerprint
    assert record["rows"] == {"my-smoother": {"ok": N}}
    assert record["estimators"] == [{"name": "my-smoother", "version": "1"}]
    assert record["environment"]["lock"] is None and "numpy" in " ".join(
        record["environment"]["pinned"])
    # the store holds the new rows (verified under the key), the board aggregates only
    from roadbench.bench.reporting.leaderboard import load_results

    stored = load_results(tmp_path / "store", secret=key)
    assert (stored["estimator"] == "my-smoother").sum() == N
    assert set(stored["key_fingerprint"]) == {key.fingerprint}
    assert not (board / "hidden.csv").exists()
    summary = pd.read_csv(board / "summary.csv")
    assert set(summary["estimator"]) == {"mve-nominal", "ekf-augmented", "my-smoother"}
    # the stand-in's rows are mve-nominal's: the same aggregates under the new name
    same = summary.set_index("estimator").loc[["mve-nominal", "my-smoother"],
                                               "nrmse_median"]
    assert same.iloc[0] == same.iloc[1]
    board_md = (board / "LEADERBOARD.md").read_text()
    assert "| my-smoother |" in board_md and "| mve-nominal |" in board_md
    # the author's email is not published anywhere on the board
    assert not any("ada.secret" in p.read_text(errors="replace")
                   for p in board.rglob("*") if p.suffix in (".md", ".csv", ".html", ".json"))
    # the same bundle again: nothing runs, nothing changes
    before, store = _board_files(board), _store_sha(tmp_path)
    calls.clear()
    again = _evaluate(setup, tmp_path)
    assert again.status == "already-published" and calls == []
    assert _board_files(board) == before and _store_sha(tmp_path) == store


@pytest.mark.parametrize("failure, status, detail", [
    ("install", "install-failed", "no matching distribution for torch"),
    ("probe", "conformance-failed", "my-smoother fails the conformance kit"),
    ("timeout", "run-failed", "no estimate of my-smoother succeeded"),
])
def test_a_failing_bundle_gets_a_report_and_the_board_is_unchanged(
        setup, tmp_path, monkeypatch, failure, status, detail):
    *_, board, _, _, _, rows = (None, *setup)
    before, store = _board_files(board), _store_sha(tmp_path)
    _stand_ins(monkeypatch, rows, status="timeout" if failure == "timeout" else "ok",
               install=detail if failure == "install" else "",
               probe=detail if failure == "probe" else "")
    result = _evaluate(setup, tmp_path)
    assert result.status == status and detail in result.detail
    if failure == "timeout":
        assert result.counts == {"my-smoother": {"timeout": N}}
        assert f"my-smoother: {N} × timeout: exceeded the run's --timeout" in result.detail
    assert _board_files(board) == before and _store_sha(tmp_path) == store
    report = json.loads((result.work / "report.json").read_text())
    assert report["status"] == status and detail in report["detail"]


def test_a_publication_that_fails_midway_restores_the_board(setup, tmp_path, monkeypatch):
    *_, board, _, _, _, rows = (None, *setup)
    before, store = _board_files(board), _store_sha(tmp_path)
    _stand_ins(monkeypatch, rows)
    from roadbench.bench.reporting import leaderboard

    real = leaderboard.publish

    def broken(df, directory, **kw):
        (Path(directory) / "LEADERBOARD.md").write_text("half written")
        (Path(directory) / "stray.csv").write_text("x")
        raise OSError("disk full")

    monkeypatch.setattr(leaderboard, "publish", broken)
    with pytest.raises(OSError, match="disk full"):
        _evaluate(setup, tmp_path)
    assert _board_files(board) == before and _store_sha(tmp_path) == store
    monkeypatch.setattr(leaderboard, "publish", real)


def test_a_store_that_fails_to_take_the_rows_restores_board_and_store(
        setup, tmp_path, monkeypatch):
    *_, board, _, _, _, rows = (None, *setup)
    before, store = _board_files(board), _store_sha(tmp_path)
    _stand_ins(monkeypatch, rows)
    real = ResultsStore.append
    seen = []

    def failing(self, row):
        if Path(self.directory).resolve() == (tmp_path / "store").resolve():
            seen.append(row)
            if len(seen) > 3:  # part of the rows are in when it fails
                raise OSError("disk full")
        real(self, row)

    monkeypatch.setattr(ResultsStore, "append", failing)
    with pytest.raises(OSError, match="disk full"):
        _evaluate(setup, tmp_path)
    assert _board_files(board) == before and _store_sha(tmp_path) == store


def test_a_key_of_another_season_is_refused_before_any_work(setup, tmp_path, monkeypatch):
    key, board, bundle, wh, rb, rows = setup
    calls = _stand_ins(monkeypatch, rows)
    other = keygen(tmp_path / "other")
    with pytest.raises(ev.EvaluateError, match=f"of key {key.fingerprint}, not of the "
                       f"given key {other.fingerprint}"):
        ev.evaluate(bundle, other.path, board, store=tmp_path / "store",
                    work=tmp_path / "work", wheelhouse=wh, roadbench_wheel=rb)
    assert calls == [] and not (tmp_path / "work").exists()


def test_an_estimator_name_already_on_the_board_is_refused(setup, tmp_path, monkeypatch):
    key, board, bundle, wh, rb, rows = setup
    _stand_ins(monkeypatch, rows)
    clash = rows[rows["estimator"] == "ekf-augmented"].head(1).assign(
        estimator="my-smoother")
    _store(tmp_path / "store", clash, key)
    result = _evaluate(setup, tmp_path)
    assert result.status == "invalid-bundle" and "already on the board" in result.detail


_CONNECT = """
import socket, sys
s = socket.socket()
s.settimeout(5)
try:
    s.connect(("127.0.0.1", int(sys.argv[1])))
    print("connected")
except OSError as exc:
    print("blocked", exc.errno)
"""


def test_code_of_a_bundle_runs_with_no_network(tmp_path):
    """A listening socket on this host: reached by a plain child process (the control),
    unreachable from run_untrusted (a new network namespace)."""
    import socket
    import subprocess

    if not __import__("shutil").which("bwrap"):
        pytest.skip("no bubblewrap")
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(4)
    port = str(srv.getsockname()[1])
    try:
        plain = subprocess.run([sys.executable, "-c", _CONNECT, port], capture_output=True,
                               text=True, timeout=60)
        assert plain.stdout.strip() == "connected"  # the control: the listener is there
        code, out = ev.run_untrusted([sys.executable, "-c", _CONNECT, port], tmp_path, 60.0,
                                     4 * 2**30, {"PATH": "/usr/bin:/bin"})
    finally:
        srv.close()
    import errno

    # the namespace's own loopback refuses; any other address is unreachable
    word, number = out.decode().split()
    assert code == 0 and word == "blocked"
    assert int(number) in (errno.ECONNREFUSED, errno.ENETUNREACH)


def test_an_untrusted_process_that_hangs_is_killed_at_its_timeout(tmp_path):
    import threading

    done = threading.Event()
    result = []
    t = threading.Thread(target=lambda: (result.append(ev.run_untrusted(
        [sys.executable, "-c", "import time; time.sleep(600)"], tmp_path, 1.0, 2**30,
        {"PATH": "/usr/bin:/bin"})), done.set()))
    t.start()
    assert done.wait(120)  # an event with a generous bound, not a timed assert
    assert result == [(124, b"")]


def test_a_plugin_module_that_would_replace_a_trusted_one_is_found(tmp_path):
    """Unpacked wheels holding a top-level ``numpy`` or ``roadbench`` (which would come
    first on the sandbox's path) are named; the plugin's own modules are not."""
    import os

    for name in ("numpy", "my_plugin", "roadbench"):
        (tmp_path / name).mkdir()
    (tmp_path / "my_helper.py").write_text("")
    (tmp_path / "roadbench_my_plugin-0.1.0.dist-info").mkdir()
    (tmp_path / "bin").mkdir()
    assert ev.environment._shadowing(Path(sys.executable), tmp_path, dict(os.environ)) == [
        "numpy", "roadbench"]


def test_a_submission_outside_the_environment_is_listed_for_the_sandbox_alone(
        tmp_path, monkeypatch):
    """The entry point of a plugin unpacked into a ROADBENCH_SANDBOX_PATH directory is a
    plugin source of the run (read from its metadata) and that directory is in the
    sandbox's view, while this process cannot import the plugin's module."""
    import importlib.util

    from roadbench.bench.running import sandbox

    dist = tmp_path / "roadbench_outside-0.1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: roadbench-outside\n"
                                   "Version: 0.1.0\n")
    (dist / "entry_points.txt").write_text("[roadbench]\noutside_plugin = outside_plugin\n")
    (tmp_path / "outside_plugin.py").write_text("raise SystemExit('imported')\n")
    monkeypatch.delenv("ROADBENCH_PLUGINS", raising=False)
    # named with its distribution, so a cell loads that one entry point
    source = ("entry_point", "roadbench-outside:outside_plugin")
    assert source not in sandbox.plugin_sources()  # the control
    monkeypatch.setenv(sandbox.SANDBOX_PATH, str(tmp_path))
    assert source in sandbox.plugin_sources()
    assert str(tmp_path.resolve()) in sandbox.view()
    assert importlib.util.find_spec("outside_plugin") is None
