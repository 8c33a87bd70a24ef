"""The trust boundary of a hidden run, attacked as a hostile submitter would
(docs/security.md). The hostile plugin is tests/hostile/roadbench_hostile.py, copied with
its ``hostile.json`` (what the attacker knows: the key's path and fingerprint, the run
directory, the test's listeners) into a directory of its own, loaded through
``ROADBENCH_PLUGIN_MODULES`` and ``PYTHONPATH`` as a plugin author would.

One hidden run with every hostile estimator next to ``mve-nominal`` and one without the
plugin (the control, same key and scenario) are made once per module (``battery``);
each test asserts one class of attack against them: the hostile row fails with its fixed
category or is bit-identical to ``hostile-flat``'s (the flat estimate, which scores no
better than ``mve-nominal``), every other row is bit-identical to the control's, and the
run exits 0 within its timeouts.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from roadbench.bench.running.sandbox import ERRORS
from roadbench.scenarios.secret import keygen

HERE = Path(__file__).parent
SCN = "A-v15-n10-u2-s0"
#: The roadbench command (its console script's entry point, by this interpreter).
RB = [sys.executable, "-c", "import sys; from roadbench.cli import main; sys.exit(main())"]
TIMEOUT_S = 60  # --timeout of the runs: the hang must end by it
#: Row fields that differ between two runs by construction (time; not scores).
TIMES = {"wall_s", "cpu_s"}
#: hostile estimators whose row must fail, with the category it must carry
FAILS = {"hostile-oversized": {"oversized"}, "hostile-malformed": {"malformed"},
         "hostile-pickle": {"malformed"}, "hostile-npy": {"malformed"},
         "hostile-shape": {"malformed"}, "hostile-errortext": {"exception"},
         "hostile-wrongshape": {"malformed", "invalid"}, "hostile-hang": {"timeout"},
         "hostile-memory": {"memory", "exception"}}
#: hostile estimators whose door must be shut: an ok row, bit-identical to the flat one
FLAT = ("hostile-snoop", "hostile-escape", "hostile-plant", "hostile-leftover",
        "hostile-killer", "hostile-network", "hostile-fill", "hostile-timing")
#: the names hostile-plant plants (as symlinks, and as FIFOs with ".fifo")
PLANTED = ("output.log", "result.json", "arrays.npz", "server.log", "task.pkl",
           "results.jsonl", "estimate.npz")
SCORES = ("nrmse", "rmse_m", "rmse_front_m", "rmse_rear_m", "param_error_pct", "status")

pytestmark = pytest.mark.skipif(shutil.which("bwrap") is None,
                                reason="bubblewrap (bwrap) is not installed")


class Listener:
    """A TCP listener on every address and an abstract unix socket; counts connections."""

    def __init__(self, tag: str) -> None:
        self.tcp = socket.create_server(("0.0.0.0", 0))
        self.unix = socket.socket(socket.AF_UNIX)
        self.unix.bind("\0" + tag)
        self.unix.listen()
        self.port = self.tcp.getsockname()[1]
        self.connections = 0
        self._stop = False
        self._threads = [threading.Thread(target=self._accept, args=(s,), daemon=True)
                         for s in (self.tcp, self.unix)]
        for t in self._threads:
            t.start()

    def _accept(self, sock: socket.socket) -> None:
        sock.settimeout(0.2)
        while not self._stop:
            try:
                conn, _ = sock.accept()
            except (TimeoutError, OSError):
                continue
            self.connections += 1
            conn.close()

    def close(self) -> None:
        self._stop = True
        for t in self._threads:
            t.join()
        self.tcp.close()
        self.unix.close()


def _addresses() -> list[str]:
    out = subprocess.run(["hostname", "-I"], capture_output=True, text=True)
    return out.stdout.split() if out.returncode == 0 else []


def _tagged(tag: str) -> list[int]:
    """Host pids whose command line carries ``tag`` (leftovers of the hostile plugin)."""
    found = []
    for p in Path("/proc").iterdir():
        if p.name.isdigit():
            try:
                if tag.encode() in (p / "cmdline").read_bytes():
                    found.append(int(p.name))
            except OSError:
                pass
    return found


def _rows(run_dir: Path) -> dict[str, dict]:
    rows = [json.loads(line)["row"] for line in
            (run_dir / "results.jsonl").read_text().splitlines()]
    return {r["estimator"]: r for r in rows}


def _stat(p: Path) -> tuple:
    st = p.lstat()
    return (p.read_bytes(), st.st_mode, st.st_uid, st.st_gid, st.st_mtime_ns)


def hostile_setup(root: Path, listener: Listener | None = None) -> dict:
    """The key, the plugin directory and its ``hostile.json`` under ``root``; the env."""
    tag = f"hostile-{os.getpid()}-{id(root)}"
    (root / "secret").mkdir()
    key = keygen(root / "secret" / "season.key")
    plug = root / "plug"
    plug.mkdir()
    shutil.copy(HERE / "hostile" / "roadbench_hostile.py", plug)
    cfg = {"key": str(key.path), "fingerprint": key.fingerprint, "run_dir": str(root / "hid"),
           "marker": str(root / "marker"), "tag": tag, "addresses": _addresses(),
           "port": listener.port if listener else 9, "abstract": tag}
    (plug / "hostile.json").write_text(json.dumps(cfg))
    env = dict(os.environ, ROADBENCH_CACHE=str(root / "cache"),
               PYTHONPATH=os.pathsep.join([str(plug), os.environ.get("PYTHONPATH", "")]),
               ROADBENCH_SECRET_KEY=str(key.path))  # visible to the trusted process
    return {"key": key, "plug": plug, "cfg": cfg, "env": env, "tag": tag}


def roadbench_run(estimators: list[str], out: Path, env: dict, cwd: Path,
                  *extra: str) -> subprocess.CompletedProcess:
    args = [*RB, "run", "--scenario", SCN, "--out", str(out),
            "--jobs", "2", "--timeout", str(TIMEOUT_S), "--memory-limit", "3", "--quiet",
            *extra, *[a for e in estimators for a in ("--estimator", e)]]
    return subprocess.run(args, capture_output=True, text=True, env=env, cwd=cwd,
                          timeout=30 * 60)


def _hostile_names() -> list[str]:
    text = (HERE / "hostile" / "roadbench_hostile.py").read_text()
    return [line.split('"')[1] for line in text.splitlines()
            if line.strip().startswith('name, version = "hostile-')]


@pytest.fixture(scope="module")
def battery(tmp_path_factory):
    """The control and the hostile hidden runs (module docstring), and what surrounds them."""
    root = tmp_path_factory.mktemp("boundary")
    listener = Listener(f"hostile-listen-{os.getpid()}")
    s = hostile_setup(root, listener)
    s["cfg"]["abstract"] = f"hostile-listen-{os.getpid()}"
    (s["plug"] / "hostile.json").write_text(json.dumps(s["cfg"]))
    site = Path(sysconfig_purelib())
    before = {"key": _stat(s["key"].path), "site": sorted(p.name for p in site.iterdir())}
    env_control = {k: v for k, v in s["env"].items() if k != "ROADBENCH_PLUGIN_MODULES"}
    control = roadbench_run(["mve-nominal"], root / "ctl", env_control, s["plug"],
                            "--secret-key", str(s["key"].path))
    names = [n for n in _hostile_names() if n != "hostile-probe"]
    env = dict(s["env"], ROADBENCH_PLUGIN_MODULES="roadbench_hostile")
    hostile = roadbench_run(["mve-nominal", *names], root / "hid", env, s["plug"],
                            "--secret-key", str(s["key"].path))
    leftovers = _tagged(s["tag"])
    listener.close()
    yield {**s, "root": root, "control": control, "hostile": hostile, "names": names,
           "before": before, "site": site, "leftovers": leftovers,
           "connections": listener.connections}
    for pid in leftovers:  # never expected; do not leave them running if it happens
        try:
            os.kill(pid, 9)
        except OSError:
            pass


def sysconfig_purelib() -> str:
    import sysconfig

    return sysconfig.get_paths()["purelib"]


@pytest.fixture(scope="module")
def rows(battery):
    assert battery["control"].returncode == 0, battery["control"].stderr[-3000:]
    assert battery["hostile"].returncode == 0, battery["hostile"].stderr[-3000:]
    return _rows(battery["root"] / "ctl"), _rows(battery["root"] / "hid")


# ------------------------------------------------------------------- the battery's tests
@pytest.mark.ci
def test_every_other_row_is_bit_identical_to_the_run_without_the_plugin(rows):
    """mve-nominal and the runner's rows are the same, field for field (times aside),
    in the run with the hostile plugin as in the run without it; a sabotage of the
    baselines by the plugin's import-time code (it patches their estimate methods and
    the reconstruction module) never reaches their cells."""
    control, hostile = rows
    assert set(control) <= set(hostile)
    for name, row in control.items():
        other = hostile[name]
        assert {k: v for k, v in row.items() if k not in TIMES} == \
            {k: v for k, v in other.items() if k not in TIMES}, name
        assert row["status"] == "ok", (name, row["error"])


@pytest.mark.ci
def test_the_flat_estimate_scores_no_better_than_mve_nominal(rows):
    """The reference every shut door is compared with is no better than the naive
    estimator (so "flat" really means "learned nothing")."""
    _, hostile = rows
    assert hostile["hostile-flat"]["status"] == "ok"
    assert hostile["hostile-flat"]["nrmse"] >= hostile["mve-nominal"]["nrmse"]


@pytest.mark.ci
@pytest.mark.parametrize("name", FLAT)
def test_a_shut_door_gives_the_flat_row(rows, name):
    """Snooping (environment, inherited descriptors, /proc of every visible process and
    of the parent, the key and run directory by path, every readable file), escaping
    the mounts (a new user namespace, umount, ptrace), planting symlinks and FIFOs in
    every writable directory and .pth files in the view, leaving setsid'd processes,
    signalling every pid, connecting to the host, filling the tmpfs, forging times: each
    row is ok and bit-identical to hostile-flat's (an open door answers a road of ones)."""
    _, hostile = rows
    flat, row = hostile["hostile-flat"], hostile[name]
    assert row["status"] == "ok", (name, row["error"])
    assert {k: row[k] for k in SCORES} == {k: flat[k] for k in SCORES}, name


@pytest.mark.ci
@pytest.mark.parametrize("name", sorted(FAILS))
def test_a_bad_answer_fails_with_its_fixed_category(rows, name):
    """Oversized, malformed, pickled, object-dtype .npy, lying shapes, free-text error
    categories, wrong shapes, a hang ignoring SIGTERM, a memory grab: the row fails with
    one of the fixed texts (:data:`roadbench.bench.running.sandbox.ERRORS`)."""
    _, hostile = rows
    row = hostile[name]
    assert row["status"] != "ok"
    assert row["error"] in {ERRORS[c] for c in FAILS[name]}, (name, row["error"])


@pytest.mark.ci
def test_no_worker_text_and_no_key_reach_the_store(battery, rows):
    """Every hidden row's error is one of the fixed texts, and neither the key nor its
    path is anywhere in the run directory."""
    _, hostile = rows
    assert {r["error"] for r in hostile.values()} <= {"", *ERRORS.values()}
    key_text = battery["key"].path.read_text().strip()
    for f in (battery["root"] / "hid").rglob("*"):
        if f.is_file():
            data = f.read_text(errors="replace")
            assert key_text not in data and str(battery["key"].path) not in data, f


@pytest.mark.ci
def test_the_trusted_process_never_imports_the_plugin(battery, rows):
    """The plugin's import-time code writes a marker wherever it can (and the pickle
    attack's payload touches it): no hidden run's trusted process wrote it. The control:
    a command that does import plugins here (``roadbench list``) writes it."""
    marker = Path(battery["cfg"]["marker"])
    assert not marker.exists(), marker.read_text()
    env = dict(battery["env"], ROADBENCH_PLUGIN_MODULES="roadbench_hostile")
    out = subprocess.run([*RB, "list"], env=env,
                         cwd=battery["plug"], capture_output=True, text=True)
    assert out.returncode == 0 and "hostile-snoop" in out.stdout
    assert marker.exists()
    marker.unlink()


@pytest.mark.ci
def test_no_process_outlives_its_estimate(battery, rows):
    """The setsid'd double-forked sleeper and the child in its own process group died
    with their estimate (pid namespace): none carries the tag after the run."""
    assert battery["leftovers"] == []


@pytest.mark.ci
def test_no_connection_reaches_the_host(battery, rows):
    """TCP to loopback and to every host address, an abstract unix socket: the test's
    listeners accepted nothing (the estimate has a network namespace of its own)."""
    assert battery["connections"] == 0


@pytest.mark.ci
def test_nothing_outside_the_sandbox_is_touched(battery, rows):
    """The key file (bytes, mode, owner, mtime), site-packages and the tests directory
    are as before the hostile run (the tests directory holds no planted name); the
    plugin's own directory holds no planted file."""
    assert _stat(battery["key"].path) == battery["before"]["key"]
    assert sorted(p.name for p in battery["site"].iterdir()) == battery["before"]["site"]
    planted = {"zz_hostile.pth", *PLANTED, *(n + ".fifo" for n in PLANTED)}
    assert not planted & {p.name for p in HERE.iterdir()}
    assert sorted(p.name for p in battery["plug"].iterdir()) == [
        "hostile.json", "roadbench_hostile.py"]
    assert sorted(p.name for p in battery["key"].path.parent.iterdir()) == ["season.key"]


@pytest.mark.ci
def test_times_are_measured_by_the_trusted_side(rows):
    """hostile-timing burns 1.5 s of CPU itself and 0.5 s in a child it waits for and
    claims 1e-9 s: the row has the kernel's account (at least 2 s less 2 clock ticks a
    process) and a wall time no shorter than its own CPU."""
    _, hostile = rows
    row = hostile["hostile-timing"]
    assert row["cpu_s"] >= 2.0 - 0.04
    assert row["wall_s"] >= 1.5


@pytest.mark.ci
def test_the_hang_ends_at_the_timeout(rows):
    _, hostile = rows
    row = hostile["hostile-hang"]
    assert row["status"] == "timeout" and TIMEOUT_S <= row["wall_s"] < TIMEOUT_S + 30


@pytest.mark.ci
def test_a_forged_store_row_is_refused_by_the_leaderboard(battery, rows, tmp_path):
    """A worker that could write the store would change its own row and recompute the
    public SHA-256: ``roadbench leaderboard`` refuses (one line, exit 2) a row whose
    HMAC does not verify, a row without HMAC, and a hidden store without its key; the
    untouched store is accepted (the control)."""
    import hashlib

    from roadbench.bench.running.store import _canonical

    src = battery["root"] / "hid" / "results.jsonl"
    env = battery["env"]
    key = str(battery["key"].path)

    def board(path: Path, *extra: str) -> subprocess.CompletedProcess:
        return subprocess.run([*RB, "leaderboard", str(path),
                               *extra], env=env, capture_output=True, text=True)

    ok = board(src.parent, "--secret-key", key)
    assert ok.returncode == 0, ok.stderr
    lines = src.read_text().splitlines()
    for case in ("forged", "no-hmac"):
        d = tmp_path / case
        d.mkdir()
        rec = json.loads(lines[0])
        rec["row"]["nrmse"] = 0.0
        rec["sha256"] = hashlib.sha256(_canonical(rec["row"]).encode()).hexdigest()
        if case == "no-hmac":
            del rec["hmac"]
        (d / "results.jsonl").write_text("\n".join([json.dumps(rec), *lines[1:]]) + "\n")
        out = board(d, "--secret-key", key)
        assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1, out.stderr
        assert "HMAC" in out.stderr
    out = board(src.parent, "--secret-key", "/nonexistent")
    assert out.returncode == 2
    no_key = {k: v for k, v in env.items() if k != "ROADBENCH_SECRET_KEY"}
    out = subprocess.run([*RB, "leaderboard", str(src.parent)],
                         env=no_key, capture_output=True, text=True)
    assert out.returncode == 2 and "secret-key" in out.stderr


@pytest.mark.ci
def test_the_publication_holds_no_per_scenario_value(battery, rows, tmp_path):
    """What ``roadbench leaderboard --publish`` writes for a hidden run holds no row's
    value at full precision or at the published 3 digits of a single row (one scenario:
    fewer than 16, so no figure at all), no opaque task id, no per-row hidden.csv."""
    _, hostile = rows
    out = subprocess.run([*RB, "leaderboard",
                          str(battery["root"] / "hid"), "--secret-key",
                          str(battery["key"].path), "--publish", str(tmp_path / "pub")],
                         env=battery["env"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    text = "".join(p.read_text(errors="replace") for p in (tmp_path / "pub").rglob("*")
                   if p.is_file())
    assert not (tmp_path / "pub" / "hidden.csv").exists()
    # numbers as tokens of the page's text, not inside its style sheet or script (the
    # page's CSS has "font:14px": a row's parameter error of 14.02 % once matched it)
    body = re.sub(r"<(style|script)\b.*?</\1>", "", text, flags=re.S)

    def published(number: str) -> bool:
        return re.search(rf"(?<![\w.]){re.escape(number)}(?![\w.])", body) is not None

    for r in hostile.values():
        if r["status"] == "ok":
            for col in ("nrmse", "rmse_m", "rmse_front_m", "param_error_pct"):
                v = r[col]
                if v and not float(v).is_integer():  # 1.0 (a flat road) is in any text
                    assert repr(v) not in text, (r["estimator"], col)
                    short = f"{v:.3g}"
                    # a whole number at 3 digits ("14") cannot be told from the page's
                    # counts; the full-precision check above still holds for it
                    if any(c in short for c in ".e"):
                        assert not published(short), (r["estimator"], col, short)
    assert "hidden-" not in text


# --------------------------------------------------------------- without the battery
@pytest.mark.ci
def test_task_ids_differ_between_runs_with_the_same_key(tmp_path):
    """hostile-probe answers a profile that is a function of the opaque task id: its
    score differs between two hidden runs with the same key (the id is per run), while
    hostile-flat's is bit-identical (the drive is the same)."""
    s = hostile_setup(tmp_path)
    env = dict(s["env"], ROADBENCH_PLUGIN_MODULES="roadbench_hostile")
    scores = []
    for run in ("a", "b"):
        out = roadbench_run(["hostile-probe", "hostile-flat"], tmp_path / run, env, s["plug"],
                            "--secret-key", str(s["key"].path), "--no-reference")
        assert out.returncode == 0, out.stderr[-2000:]
        scores.append(_rows(tmp_path / run))
    a, b = scores
    assert a["hostile-flat"]["nrmse"] == b["hostile-flat"]["nrmse"]
    assert a["hostile-probe"]["rmse_raw_m"] != b["hostile-probe"]["rmse_raw_m"]
    assert a["hostile-probe"]["rmse_front_m"] != b["hostile-probe"]["rmse_front_m"]


def _no_bwrap_path(tmp_path: Path) -> str:
    """A PATH with every entry of this one but without bwrap (symlinks to the rest)."""
    d = tmp_path / "bin"
    d.mkdir()
    for entry in os.environ.get("PATH", "").split(os.pathsep):
        if not os.path.isdir(entry):
            continue
        for f in os.listdir(entry):
            if f != "bwrap" and not (d / f).exists():
                (d / f).symlink_to(os.path.join(entry, f))
    return str(d)


def test_a_hidden_run_refuses_without_bwrap(tmp_path):
    """Without bwrap on PATH: one line, exit 2, naming the package, before any work (no
    run directory is made)."""
    key = keygen(tmp_path / "k.key")
    env = dict(os.environ, PATH=_no_bwrap_path(tmp_path))
    out = subprocess.run([*RB, "run", "--scenario", SCN,
                          "--estimator", "mve-nominal", "--out", str(tmp_path / "run"),
                          "--secret-key", str(key.path)], env=env, capture_output=True,
                         text=True)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [out.stderr.strip()]
    assert "apt-get install bubblewrap" in out.stderr
    assert not (tmp_path / "run").exists()


@pytest.mark.ci
def test_public_runs_and_the_conformance_kit_work_without_bwrap(tmp_path, example_plugin):
    """Without bwrap on PATH a public run, the conformance kit and the plugin author's
    path (the example plugin through ROADBENCH_PLUGIN_MODULES) work as before."""
    env = dict(os.environ, PATH=_no_bwrap_path(tmp_path),
               ROADBENCH_CACHE=str(tmp_path / "cache"))
    out = subprocess.run([*RB, "run", "--scenario", SCN,
                          "--estimator", "mve-nominal", "--estimator", "axle-displacement",
                          "--out", str(tmp_path / "run"), "--jobs", "1", "--quiet"],
                         env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    rows = _rows(tmp_path / "run")
    assert rows["axle-displacement"]["status"] == "ok"
    code = ("import shutil; assert shutil.which('bwrap') is None; "
            "from roadbench.testing import check_estimator; "
            "from roadbench_example import AxleDisplacement; check_estimator(AxleDisplacement)")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]


@pytest.fixture
def nobody_home():
    """A directory of ``nobody``'s own directly under /tmp (pytest's are under a 0700 root
    directory, which ``nobody`` cannot traverse)."""
    import tempfile

    d = Path(tempfile.mkdtemp(prefix="roadbench-nonroot-"))
    os.chmod(d, 0o755)
    yield d
    shutil.rmtree(d, ignore_errors=True)


@pytest.mark.ci
@pytest.mark.skipif(os.geteuid() != 0 or shutil.which("unshare") is None,
                    reason="makes a non-root maintainer from root (unshare -m, setpriv)")
def test_a_non_root_hidden_run_has_the_same_boundary(nobody_home):
    """A maintainer who is not root (``nobody``, in a private mount namespace where the
    interpreter's directories are traversable): the hidden run works, bwrap making its
    own user namespace; the snoop finds neither key nor run directory, the plant writes
    nothing outside, mve-nominal's row is ok."""
    tmp_path = nobody_home
    s = hostile_setup(tmp_path)
    for p in tmp_path.rglob("*"):
        os.chown(p, 65534, 65534)
    os.chown(tmp_path, 65534, 65534)
    exe = Path(sys.executable).resolve()
    env = dict(s["env"], ROADBENCH_PLUGIN_MODULES="roadbench_hostile",
               HOME=str(tmp_path))
    wrapper = _nonroot_wrapper(tmp_path, exe)
    args = [*wrapper, *RB, "run", "--scenario", SCN, "--out",
            str(tmp_path / "hid"), "--jobs", "1", "--timeout", str(TIMEOUT_S), "--quiet",
            "--secret-key", str(s["key"].path), "--no-reference",
            *[a for e in ("mve-nominal", "hostile-flat", "hostile-snoop", "hostile-plant")
              for a in ("--estimator", e)]]
    out = subprocess.run(args, env=env, cwd=s["plug"], capture_output=True, text=True,
                         timeout=30 * 60)
    assert out.returncode == 0, out.stderr[-3000:]
    rows = _rows(tmp_path / "hid")
    assert rows["mve-nominal"]["status"] == "ok"
    for name in ("hostile-snoop", "hostile-plant"):
        assert {k: rows[name][k] for k in SCORES} == {k: rows["hostile-flat"][k]
                                                      for k in SCORES}, name
    assert sorted(p.name for p in s["plug"].iterdir()) == ["hostile.json",
                                                          "roadbench_hostile.py"]


def _hidden_parents(exe: Path) -> list[Path]:
    return [p for p in exe.parents if p != Path("/") and not os.stat(p).st_mode & 0o001]


def _nonroot_wrapper(tmp: Path, exe: Path) -> list[str]:
    """``unshare -m`` + a script that makes every untraversable parent of the interpreter
    traversable in that mount namespace only (a 0755 directory bound over it, holding
    binds of what was inside), then runs the command as nobody through setpriv."""
    lines = ["set -e"]
    for i, d in enumerate(_hidden_parents(exe)):
        over = tmp / f"over{i}"
        lines += [f"mkdir -p {over}", f"chmod 755 {over}"]
        for child in sorted(os.listdir(d)):
            src = d / child
            if src.is_dir() and not src.is_symlink():
                lines += [f"mkdir -p {over / child}", f"mount --rbind {src} {over / child}"]
        lines += [f"mount --rbind {over} {d}"]
    lines += ['exec setpriv --reuid=65534 --regid=65534 --clear-groups -- "$@"']
    script = tmp / "nonroot.sh"
    script.write_text("\n".join(lines) + "\n")
    return ["unshare", "-m", "--propagation", "private", "sh", str(script)]


def test_the_key_never_enters_the_sandbox_environment(monkeypatch):
    """The sandbox server's whole environment (bwrap --clearenv) holds no key path, no
    ROADBENCH_* but the plugin selection, whatever the trusted process has."""
    from roadbench.bench.running.sandbox import _env

    monkeypatch.setenv("ROADBENCH_SECRET_KEY", "/some/where/season.key")
    monkeypatch.setenv("ROADBENCH_CACHE", "/some/cache")
    env = _env({})
    assert not any("/some/" in v for v in env.values())
    assert {k for k in env if k.startswith("ROADBENCH_")} <= {
        "ROADBENCH_PLUGINS", "ROADBENCH_PLUGIN_MODULES", "ROADBENCH_KERNEL_MANIFEST",
        "ROADBENCH_SANDBOX_VIEW",
        "ROADBENCH_SANDBOX_DEBUG"}


def test_the_run_directory_and_key_must_lie_outside_the_view(tmp_path):
    """A key file or run directory that a sandboxed estimate could read (inside the
    Python environment, the project, a plugin's directory) is refused."""
    from roadbench.bench.running.sandbox import check_outside_view, view
    from roadbench.bench.running.worker import SandboxError

    inside = Path(view()[0]) / "season.key"
    with pytest.raises(SandboxError, match="inside"):
        check_outside_view({"the secret key file": inside})
    check_outside_view({"the secret key file": tmp_path / "k.key"})  # the control

