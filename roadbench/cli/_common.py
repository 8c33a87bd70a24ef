"""What every command shares: the usage error, argument types and checks, warnings."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path


class UsageError(Exception):
    """Bad usage or bad input: reported in one line, exit code 2."""


def _positive(kind: type = float):
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not value > 0:
            raise argparse.ArgumentTypeError(f"must be positive, got {text}")
        return value

    return parse


def _writable(path: str | None, what: str) -> None:
    """UsageError naming ``path`` unless a file can be created there (checked before any
    work, so nothing computed is lost to a typo in an output path)."""
    if not path:
        return
    target = Path(path)
    parent = target.parent if str(target.parent) else Path(".")
    if target.is_dir():
        raise UsageError(f"{what} {path} is a directory; give a file name")
    if not parent.is_dir():
        raise UsageError(f"cannot write {what} {path}: directory {parent} does not exist")

    if not os.access(parent, os.W_OK | os.X_OK):
        raise UsageError(f"cannot write {what} {path}: directory {parent} is not writable")


_WARNED: set[str] = set()


def _warn(command: str, warnings: list[str]) -> None:
    """Print each warning once per process, on stderr."""
    for w in warnings:
        if w not in _WARNED:
            _WARNED.add(w)
            print(f"roadbench {command}: warning: {w}", file=sys.stderr)


def _physical_checks(command: str, vehicle, speed: float, dt: float, length: float,
                     n_modes: int | None, coupled: bool = True) -> None:
    """Errors of :func:`roadbench.physics.simulator.drive_checks` as a UsageError (exit 2),
    its warnings on stderr."""
    from roadbench.physics.pavement import Pavement
    from roadbench.physics.simulator import default_modes, drive_checks

    modes = n_modes if n_modes is not None else default_modes(Pavement(L=length))
    errors, warnings = drive_checks(vehicle, speed, dt, length, modes, coupled)
    if errors:
        raise UsageError("; ".join(errors))
    _warn(command, warnings)
