"""On-disk cache of simulated drives, keyed by everything that determines them.

The key hashes the simulator version, the true vehicle, the pavement, the road (class,
seed, sample spacing), the speed, the time step, the modes and the coupling tolerance:
noise and channels are applied after the cache, so scenarios that differ only in noise
share one drive. Writes are atomic (a unique temporary file renamed into place), so
concurrent writers are safe: the last complete file wins and readers never see half of
one. The directory is ``$ROADBENCH_CACHE`` or ``~/.cache/roadbench``.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from roadbench.physics.drive import Drive

__all__ = ["DriveCache", "default_cache_dir"]


def default_cache_dir() -> Path:
    """``$ROADBENCH_CACHE`` if set, else ``~/.cache/roadbench``."""
    env = os.environ.get("ROADBENCH_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "roadbench"


class DriveCache:
    """A directory of ``<key>.npz`` drives. ``enabled=False`` makes every lookup a miss."""

    def __init__(self, directory: str | Path | None = None, enabled: bool = True):
        self.directory = Path(directory) if directory is not None else default_cache_dir()
        self.enabled = enabled
        self.hits = 0
        self.misses = 0

    @staticmethod
    def key(description: dict) -> str:
        """SHA-256 (hex, 24 chars) of the canonical JSON of ``description``."""
        text = json.dumps(description, sort_keys=True, separators=(",", ":"), default=repr)
        return hashlib.sha256(text.encode()).hexdigest()[:24]

    def path(self, description: dict) -> Path:
        """Where the drive of ``description`` is stored."""
        return self.directory / f"{self.key(description)}.npz"

    def get(self, description: dict) -> Drive | None:
        """The cached drive, or None (a missing or unreadable file is a miss)."""
        if not self.enabled:
            return None
        p = self.path(description)
        if p.exists():
            try:
                drive = Drive.load(p)
            except ValueError:
                return None
            self.hits += 1
            return drive
        return None

    def put(self, description: dict, drive: Drive) -> None:
        """Store ``drive`` atomically (no-op when disabled)."""
        if not self.enabled:
            return
        self.directory.mkdir(parents=True, exist_ok=True)
        drive.save(self.path(description))

    def get_or_make(self, description: dict, make) -> Drive:
        """The cached drive, or ``make()`` stored and returned."""
        drive = self.get(description)
        if drive is None:
            self.misses += 1
            drive = make()
            self.put(description, drive)
        return drive

    def usage(self) -> tuple[int, int]:
        """``(number of cached drives, their total size in bytes)``; reads only."""
        if not self.directory.is_dir():
            return 0, 0
        sizes = [p.stat().st_size for p in self.directory.glob("*.npz") if p.is_file()]
        return len(sizes), sum(sizes)

    def clear(self) -> int:
        """Delete every cached drive; returns how many files were removed."""
        n = 0
        if self.directory.exists():
            for p in self.directory.glob("*.npz"):
                p.unlink(missing_ok=True)
                n += 1
        return n
