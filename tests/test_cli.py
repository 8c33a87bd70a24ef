"""The command line: outputs that load back, and bad input as one line with exit code 2."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from roadbench import Drive, HalfCar
from roadbench.cli import main


def test_simulate_writes_a_drive_and_a_plot(tmp_path, capsys):
    out, png = tmp_path / "d.npz", tmp_path / "d.png"
    assert main(["simulate", "--class", "C", "--speed", "25", "--seed", "2",
                 "--out", str(out), "--plot", str(png)]) == 0
    d = Drive.load(out)
    assert d.speed == 25.0 and d.meta["profile"] == "ISO 8608 class C" and d.passes >= 2
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 50_000
    assert "converged" in capsys.readouterr().out


def test_simulate_unilateral_reports_and_saves_liftoff(tmp_path, capsys):
    """Rigid road (one vehicle pass, fast): class C at 25 m/s, seed 4 lifts the wheels."""
    out = tmp_path / "u.npz"
    assert main(["simulate", "--class", "C", "--speed", "25", "--seed", "4", "--rigid",
                 "--contact", "unilateral", "--out", str(out)]) == 0
    d = Drive.load(out)
    assert d.contact == "unilateral" and d.airborne is not None and d.airborne.any()
    assert np.all(d.force >= 0) and np.all(d.force[d.airborne] == 0)
    assert d.meta["liftoff_fraction"] == pytest.approx(list(d.airborne.mean(axis=0)))
    assert f"{d.liftoff_fraction:.2%} of wheel-samples" in capsys.readouterr().out


def test_simulate_scenario_uses_the_worn_vehicle(tmp_path, monkeypatch):
    monkeypatch.setenv("ROADBENCH_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "s.npz"
    assert main(["simulate", "--scenario", "C-v25-n0-u8-s0", "--out", str(out)]) == 0
    d = Drive.load(out)
    assert d.vehicle != HalfCar.nominal() and d.speed == 25.0


def test_csv_export_matches_the_drive(tmp_path):
    out = tmp_path / "d.csv"
    assert main(["simulate", "--speed", "25", "--rigid", "--out", str(out)]) == 0
    import pandas as pd

    df = pd.read_csv(out)
    assert len(df) == 11201  # 140 m at 25 m/s, dt 0.0005 s
    assert np.all(df["deflection_front"] == 0)


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["simulate", "--class", "Q"], "unknown ISO 8608 class"),
        (["simulate", "--speed", "-1"], "must be positive"),
        (["simulate", "--speed", "fast"], "expected a number"),
        (["simulate", "--scenario", "A-v15-n10"], "malformed scenario id"),
        (["simulate", "--vehicle", "/no/such.toml"], "not found"),
        (["simulate", "--profile", "/no/such.csv"], "not found"),
        (["frobnicate"], "invalid choice"),
        (["simulate", "--contact", "sticky"], "invalid choice"),
        (["simulate", "--scenario", "A-v15-n10-u8-s0", "--contact", "unilateral"],
         "--contact applies to generated drives"),
    ],
)
def test_bad_input_one_line_exit_2(argv, needle, capsys):
    with pytest.raises(SystemExit) as exc:
        sys.exit(main(argv))
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert any(needle in line for line in err) and "Traceback" not in "\n".join(err)


def test_bad_vehicle_toml(tmp_path, capsys):
    p = tmp_path / "car.toml"
    p.write_text(HalfCar.nominal().to_toml().replace("kt1 = 3740000.0", "kt1 = -1.0"))
    assert main(["simulate", "--vehicle", str(p)]) == 2
    err = capsys.readouterr().err
    assert "kt1 must be positive" in err and len(err.strip().splitlines()) == 1


def test_console_script_runs():
    exe = Path(sys.executable).parent / "roadbench"  # installed next to this interpreter
    r = subprocess.run([str(exe), "--version"], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.startswith("roadbench ")


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["run", "--scenario", "A-v0-n10-u8-s0", "--estimator", "mve-nominal"],
         "speed must be positive"),
        (["run", "--scenario", "A-v15-n-1-u8-s0", "--estimator", "mve-nominal"], "malformed"),
        (["run", "--scenario", "Q-v15-n10-u8-s0", "--estimator", "mve-nominal"], "malformed"),
        (["run", "--scenario", "A-v15-n10-u99-s0", "--estimator", "mve-nominal"],
         "unknowns must be"),
        (["run", "--suite", "quick", "--estimator", "nope"], "unknown estimator 'nope'"),
        (["run", "--suite", "nope", "--estimator", "mve-nominal"], "unknown suite 'nope'"),
        (["run", "--estimator", "mve-nominal"], "nothing to run"),
        (["run", "--suite", "quick"], "at least one --estimator"),
        (["run", "--suite", "quick", "--estimator", "mve-nominal", "--scheduler", "tcp://x:1"],
         "--scheduler goes with --executor dask"),
        (["run", "--suite", "quick", "--estimator", "mve-nominal", "--timeout", "0"],
         "must be positive"),
        (["leaderboard", "/no/such/dir"], "no such run directory"),
        (["leaderboard", "/tmp"], "not a roadbench run directory"),
        (["check", "/no/such/dir", "--baseline", "/no/b.csv"], "no such run directory"),
        (["assess", "/no/such.csv", "--speed", "15"], "not found"),
        (["assess", "/no/such.csv", "--speed", "0"], "must be positive"),
    ],
)
def test_bad_run_inputs_one_line_exit_2(argv, needle, capsys):
    with pytest.raises(SystemExit) as exc:
        sys.exit(main(argv))
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert any(needle in line for line in err), err
    assert "Traceback" not in "\n".join(err)


def test_vehicle_toml_with_unknown_parameter(tmp_path, capsys):
    p = tmp_path / "car.toml"
    p.write_text(HalfCar.nominal().to_toml() + "wheel_colour = 3.0\n")
    assert main(["simulate", "--vehicle", str(p)]) == 2
    assert "unknown vehicle parameter(s): wheel_colour" in capsys.readouterr().err


def test_corrupt_results_are_refused_by_leaderboard(tmp_path, capsys):
    from roadbench.bench.running.store import ResultsStore

    store = ResultsStore(tmp_path)
    store.append({"estimator": "e", "version": "1", "scenario": "A-v15-n0-u5-s0", "status": "ok"})
    store.append({"estimator": "e", "version": "1", "scenario": "A-v15-n0-u5-s1", "status": "ok"})
    lines = store.path.read_text().splitlines()
    store.path.write_text(lines[0].replace('"ok"', '"OK"') + "\n" + lines[1] + "\n")
    assert main(["leaderboard", str(tmp_path)]) == 2
    assert "line 1 is corrupted" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["--help"], ["list"], ["simulate", "--class", "Q"],
                                  ["run", "--suite", "nope"]])
def test_quick_commands_import_no_heavy_library(argv):
    """`roadbench --help`, `list` and a bad-argument error import neither scipy, pandas nor
    matplotlib (the cause of a slow start; the timing itself is in tests/test_bench_cli.py)."""
    probe = (
        "import sys\n"
        f"sys.argv = ['roadbench', *{argv!r}]\n"
        "from roadbench.cli import main\n"
        "try:\n"
        "    rc = main()\n"
        "except SystemExit as e:\n"
        "    rc = e.code\n"
        "heavy = sorted(m for m in ('scipy', 'pandas', 'matplotlib', 'numba')\n"
        "               if m in sys.modules)\n"
        "print('HEAVY=' + ','.join(heavy))\n"
        "sys.exit(rc)\n"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    line = [s for s in out.stdout.splitlines() if s.startswith("HEAVY=")]
    assert line == ["HEAVY="], (out.stdout[-500:], out.stderr[-500:])
    assert out.returncode == (0 if argv in (["--help"], ["list"]) else 2)


def test_a_closed_pipe_ends_the_command_quietly():
    """`roadbench list | true`: the reader is gone before the first write (true reads
    nothing), so every write meets a closed pipe; the old code printed "error: [Errno 32]
    Broken pipe" and exited 2."""
    exe = Path(sys.executable).parent / "roadbench"  # installed next to this interpreter
    out = subprocess.run(f"'{exe}' list | true; exit ${{PIPESTATUS[0]}}", shell=True,
                         executable="/bin/bash", capture_output=True, text=True)
    assert out.returncode == 0 and "Broken pipe" not in out.stderr, out.stderr


def _tree_digest(root: Path) -> dict[str, str]:
    import hashlib

    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def test_read_only_commands_leave_a_torn_store_byte_identical(tmp_path, capsys):
    """leaderboard, check and list never write: the store, torn last line included, is
    byte-identical afterwards (sha256 of every file); each says it skipped the line."""
    root = Path(__file__).resolve().parent.parent
    lines = (root / "leaderboard/runs/standard/results.jsonl").read_bytes().split(b"\n")
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "results.jsonl").write_bytes(b"\n".join(lines[:40]) + b"\n" + lines[40][:-30])
    before = _tree_digest(tmp_path)
    assert main(["leaderboard", str(run_dir)]) == 0
    assert main(["leaderboard", str(run_dir), "--format", "csv"]) == 0
    assert main(["check", str(run_dir), "--baseline",
                 str(root / "leaderboard/world2/baseline.csv")]) in (0, 1)
    assert main(["list"]) == 0
    assert _tree_digest(tmp_path) == before
    err = capsys.readouterr().err
    assert err.count("torn last line 41 skipped") >= 3


def test_cache_shows_the_drive_cache_and_clears_only_when_asked(tmp_path, monkeypatch, capsys):
    """``roadbench cache`` reports the directory, the number of drives and their size (the
    sizes of the files the simulator wrote there, by os.stat), and writes nothing;
    ``--clear`` removes exactly those files."""
    cache = tmp_path / "cache"
    monkeypatch.setenv("ROADBENCH_CACHE", str(cache))
    assert main(["simulate", "--scenario", "A-v15-n10-u8-s0"]) == 0
    files = sorted(cache.glob("*.npz"))
    assert len(files) == 1
    size = sum(f.stat().st_size for f in files)
    capsys.readouterr()
    before = _tree_digest(tmp_path)
    assert main(["cache"]) == 0
    out = capsys.readouterr().out
    assert f"{cache} ($ROADBENCH_CACHE): 1 drive(s), {size / 1e6:.1f} MB" in out
    assert _tree_digest(tmp_path) == before
    assert main(["cache", "--clear"]) == 0
    assert "removed 1 drive(s)" in capsys.readouterr().out
    assert list(cache.glob("*.npz")) == []
