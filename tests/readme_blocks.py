"""The user documentation's command blocks, exactly as written: extracted, checked and run.

The documents are the README and the user guide's pages that show commands
(:data:`DOCUMENTS`), in that order.

- every fenced ``bash`` block is a list of commands (backslash-continued lines joined);
- a fenced block of any language whose first line is ``# NAME.ext`` is a file: it is
  written into the directory of the next ``bash`` block of the same document that starts
  with ``# in an empty directory`` (a fresh one), so the plugin author's path runs from an
  empty directory with only the files the README shows;
- every other ``bash`` block runs in the root of a fresh copy of the repository (its
  tracked files only: a fresh clone), one ``bash -euo pipefail`` script per block.

Commands in :data:`NOT_RUN` are documented but not run here, each with its reason (the
README says so too). ``.ci/run`` calls ``python tests/readme_blocks.py --run`` in its
fresh virtual environment; ``tests/test_readme.py`` checks that every command is either
run or listed with a reason.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
#: every document whose command blocks are checked and run, in order
DOCUMENTS = [README, *(ROOT / "docs" / f"{name}.md" for name in (
    "first-run", "writing-an-estimator", "environments", "results", "paper", "security",
    "ceiling", "development"))]
EMPTY_DIR = "# in an empty directory"

#: The official board's (world 3's) estimators, as its commands name them.
_BOARD = ("--estimator mve-nominal --estimator axle-displacement --estimator ekf-augmented "
          "--estimator mve-cuckoo --estimator mve-pso --estimator mve-cuckoo-w --estimator "
          "mve-cuckoo-j1 --estimator mve-cuckoo-oneroad --estimator ml-wheelbase --estimator "
          "whittle-rts")
#: Documented, too long for CI (or run by another step of .ci/run): command -> reason.
NOT_RUN: dict[str, str] = {
    "python -m pytest": "the default test run: .ci/run's test step runs it",
    "python -m pytest -m ci": "the long correctness tests: .ci/run's own step runs them",
    "python -m pytest -m slow": "the long validations: tens of minutes",
    "python -m pytest -m bench": "speed measurements: they need a quiet machine",
    "bash .ci/run": "it is what runs these blocks",
    "pytest -q -m ci tests/test_ml_wheelbase.py tests/test_oneroad.py":
        ".ci/run's long-correctness step (-m ci) runs them",
    "roadbench run --suite standard --estimator ml-wheelbase --estimator mve-cuckoo-w "
    "--no-reference --jobs 2 --out runs/ceiling":
        "the whole standard suite, two estimators: about an hour on two cores",
    "python docs/ceiling_figures.py runs/ceiling leaderboard/runs/standard":
        "it reads the standard-suite run above",
    "python docs/ceiling_figures.py runs/ceiling leaderboard/runs/standard --seeds 0,1":
        "it reads the standard-suite run above",
    'pip install -e ".[docs]" && mkdocs build --strict':
        ".ci/run's own docs step runs it (into its work directory)",
    "roadbench paper --fast": "minutes of optimisation (4 min 21 s on 2 cores)",
    "roadbench paper --jobs 2": "the whole reproduction: 2 min 20 s on 2 cores with drives "
                                "cached, plus simulating them on a fresh clone",
    "roadbench paper --fast --jobs 2": "minutes of optimisation and simulation",
    "roadbench run --suite standard --estimator mve-nominal --estimator axle-displacement "
    "--estimator ekf-augmented --estimator mve-cuckoo --estimator mve-pso --estimator "
    "mve-cuckoo-w --estimator mve-cuckoo-j1 --out leaderboard/runs/standard --jobs 2":
        "the official board's public run: its committed rows' estimates alone sum to 6 156 s "
        "of wall time (rows are keyed by the code, so later code computes them again)",
    "roadbench run --suite standard-v1 --estimator mve-nominal --estimator axle-displacement "
    "--estimator ekf-augmented --estimator mve-cuckoo --estimator mve-pso --estimator "
    "mve-cuckoo-w --estimator mve-cuckoo-j1 --out leaderboard/runs/standard-v1 --jobs 2":
        "the paper world's board run: its committed rows' estimates alone sum to 1 332 s of "
        "wall time, plus 108 drives",
    "roadbench run --online --suite standard-v1 --estimator mve-causal --estimator "
    "axle-displacement --out leaderboard/runs/online":
        "the online track of 108 scenarios: its committed rows' estimates sum to 708 s",
    "roadbench run --suite standard --estimator ekf-augmented --out leaderboard/runs/standard "
    "--jobs 2": "the standard suite's public rows of one estimator, with the oracle and the "
                "reference: 23 min on two cores",
    "roadbench leaderboard leaderboard/runs/standard --format csv --out "
    "leaderboard/world2/baseline.csv":
        "it re-makes the committed baseline from the run above",
    "roadbench run --suite standard-w3 " + _BOARD
    + " --out leaderboard/runs/standard-w3 --jobs 2":
        "the official board's public run (world 3, 320 scenarios, ten estimators): about an "
        "hour of two cores",
    "roadbench run --suite standard-w3 " + _BOARD
    + ' --secret-key "$KEY" --out "$HIDDEN" --jobs 2':
        "the official hidden run needs the maintainers' key, which never enters the project",
    'roadbench leaderboard "$HIDDEN" --secret-key "$KEY" --publish leaderboard --public '
    'leaderboard/runs/standard-w3': "it reads the maintainers' hidden run above",
    "roadbench run --suite real " + _BOARD + " --out leaderboard/runs/real --jobs 2":
        "the real suite's board run (120 scenarios, ten estimators): tens of minutes",
    "roadbench leaderboard leaderboard/runs/standard --publish leaderboard/world2":
        "it re-publishes world 2's committed board from its committed rows (a minute of "
        "bootstrap and figures)",
    "roadbench leaderboard leaderboard/runs/real --publish leaderboard/real":
        "it publishes the run above (the committed board is its output)",
}

_FENCE = re.compile(r"^```(\w*)\s*$")
_FILE = re.compile(r"^#\s*([\w.-]+\.(?:py|toml|txt|cfg|md))\s*$")


@dataclass
class Block:
    """One ``bash`` block: its logical commands, whether it runs in an empty directory,
    the files written there first, and its line in the README."""

    line: int
    commands: list[str]
    empty_dir: bool = False
    files: dict[str, str] = field(default_factory=dict)
    raw: list[str] = field(default_factory=list)  # each command's text as written
    source: str = "README.md"  # the document, relative to the repository

    @property
    def where(self) -> str:
        """``document line N``."""
        return f"{self.source} line {self.line}"


def _fences(text: str) -> list[tuple[int, str, list[str]]]:
    out, lang, start, body = [], None, 0, []
    for i, line in enumerate(text.splitlines(), 1):
        m = _FENCE.match(line)
        if lang is None and m:
            lang, start, body = m.group(1), i, []
        elif lang is not None and line.strip() == "```":
            out.append((start, lang, body))
            lang = None
        elif lang is not None:
            body.append(line)
    return out


def logical_commands(lines: list[str], raw: bool = False) -> list[str]:
    """Commands of a block: comment-only and blank lines dropped, trailing comments kept
    (bash ignores them); continuation lines joined and whitespace normalised, or with
    ``raw`` each command's lines exactly as written."""
    cmds, cur = [], []
    for line in lines:
        if not cur and (not line.strip() or line.lstrip().startswith("#")):
            continue
        cur.append(line)
        if line.rstrip().endswith("\\"):
            continue
        text = "\n".join(cur)
        cmds.append(text if raw else " ".join(text.replace("\\\n", " ").split()))
        cur = []
    return cmds


def _bare(command: str) -> str:
    """A command without its trailing comment, whitespace normalised."""
    return " ".join(re.sub(r"\s+#.*$", "", command).split())


def blocks(text: str | None = None, source: str = "README.md") -> list[Block]:
    """The ``bash`` blocks of every document (or of ``text`` alone) in order, with the
    files each one gets."""
    if text is None:
        return [b for doc in DOCUMENTS
                for b in blocks(doc.read_text(), str(doc.relative_to(ROOT)))]
    result, pending = [], {}
    for start, lang, body in _fences(text):
        if body and (m := _FILE.match(body[0].strip())) and lang != "bash":
            pending[m.group(1)] = "\n".join(body) + "\n"
            continue
        if lang != "bash":
            continue
        empty = bool(body) and body[0].strip().startswith(EMPTY_DIR)
        result.append(Block(start, logical_commands(body), empty, pending if empty else {},
                            logical_commands(body, raw=True), source))
        if empty:
            pending = {}
    return result


def file_blocks(text: str | None = None) -> dict[str, str]:
    """Every file the documents show (``# NAME.ext`` blocks): name -> text as written."""
    if text is None:
        return {k: v for doc in DOCUMENTS for k, v in file_blocks(doc.read_text()).items()}
    return {m.group(1): "\n".join(body) + "\n" for _, lang, body in _fences(text)
            if body and lang != "bash" and (m := _FILE.match(body[0].strip()))}


def is_run(command: str) -> bool:
    """Whether the runner executes ``command`` (not listed in :data:`NOT_RUN`)."""
    return _bare(command) not in NOT_RUN


def fresh_clone(dest: Path) -> Path:
    """Copy the repository's tracked files (as in the working tree) to ``dest``."""
    files = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True,
                           check=True).stdout.decode().split("\0")
    for rel in filter(None, files):
        src = ROOT / rel
        if src.is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)
    return dest


def run_all(work: Path, timeout: float = 3600.0) -> int:
    """Run every block as written (commands in :data:`NOT_RUN` skipped, and said so)
    in a fresh clone under ``work``; returns the number of commands run."""
    clone = fresh_clone(work / "clone")
    n = 0
    for i, block in enumerate(blocks()):
        where = clone
        if block.empty_dir:
            where = work / f"empty-{i}"
            where.mkdir()
            for name, text in block.files.items():
                (where / name).write_text(text)
        script = []
        for cmd, raw in zip(block.commands, block.raw, strict=True):
            if is_run(cmd):
                script.append(raw)
                n += 1
            else:
                print(f"== {block.where}: not run ({NOT_RUN[_bare(cmd)]}): {cmd}")
        if not script:
            continue
        print(f"== {block.where}, in {where}:\n" + "\n".join(script), flush=True)
        t0 = time.monotonic()
        r = subprocess.run(["bash", "-euo", "pipefail", "-c", "\n".join(script)], cwd=where,
                           timeout=timeout)
        if r.returncode != 0:
            raise SystemExit(f"the block at {block.where} failed with exit {r.returncode}")
        print(f"== ok in {time.monotonic() - t0:.0f} s", flush=True)
    return n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", action="store_true", help="run the blocks (else list them)")
    parser.add_argument("--work", help="work directory (default: a new temporary one)")
    args = parser.parse_args()
    if not args.run:
        for b in blocks():
            for c in b.commands:
                print(f"{b.where:36s} {'run ' if is_run(c) else 'skip'} {c}")
        return
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="roadbench-readme-"))
    work.mkdir(parents=True, exist_ok=True)
    os.environ.pop("ROADBENCH_PLUGIN_MODULES", None)
    n = run_all(work)
    skipped = sum(not is_run(c) for b in blocks() for c in b.commands)
    print(f"== documentation: {n} command(s) run as written, {skipped} documented only")
    sys.exit(0)


if __name__ == "__main__":
    main()
