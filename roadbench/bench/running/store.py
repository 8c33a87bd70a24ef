"""The results store: one JSON line per finished task, append-only, checksummed.

Each line is ``{"key": ..., "row": {...}, "sha256": ...}`` with the checksum of the
row's canonical JSON. Rows are appended, flushed and fsynced one at a time, so a killed
run loses at most the tasks in flight. Reading never writes: a torn last line (a run
killed while writing it) is reported and skipped, and left in the file; only a writer
(:meth:`ResultsStore.repair`, called by ``roadbench run`` before it appends) cuts it off,
and says so. Any other unreadable or mismatching line is a :class:`CorruptResultsError` —
never silently read.

Rows of a hidden run (a ``key_fingerprint``) also carry ``hmac``, HMAC-SHA256 of the row
under a key derived from the secret (:meth:`SecretKey.store_key
<roadbench.scenarios.secret.SecretKey.store_key>`): they are read only with that key, and
a row that does not verify is a :class:`UnverifiedRowsError` (the checksum alone is
public, so anyone could recompute it).

A row's key is a hash of everything that determines it, by content (:func:`key_fields`):
scenario id, estimator name, version and options, the fingerprint of the code that
computed it (:mod:`roadbench._code`; not the release number), the nominal
vehicle's parameters (not its file's name) and any non-default scenario configuration.
A rerun skips keys whose latest row has ``status == "ok"``; failures are recorded but
never reused as results. Rows written before the key was by content (no
``vehicle_sha256`` column) read as the nominal vehicle with no options when their
``vehicle`` is ``"nominal"``; any other legacy vehicle never matches a new row.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import math
import os
import sys
from pathlib import Path
from typing import Any

import pandas as pd

__all__ = ["ResultsStore", "CorruptResultsError", "UnverifiedRowsError", "row_key",
           "key_fields", "RESULTS_FILE", "fingerprint", "canonical_options"]

RESULTS_FILE = "results.jsonl"


class CorruptResultsError(ValueError):
    """A results file line is damaged (not a torn last line)."""


class UnverifiedRowsError(CorruptResultsError):
    """Hidden rows whose HMAC does not verify under the given key, or no key to verify
    them with (one-line message)."""


def _is_hidden(row: dict[str, Any]) -> bool:
    fp = row.get("key_fingerprint")
    return isinstance(fp, str) and fp != ""


def fingerprint(values: Any) -> str:
    """SHA-256 (hex, 16 chars) of the canonical JSON of ``values`` (floats by ``repr``,
    so two parameter sets share a fingerprint only if every value is bit-identical)."""
    return hashlib.sha256(_canonical(values).encode()).hexdigest()[:16]


def canonical_options(options: Any) -> str:
    """The canonical JSON text of an estimator's options (``"{}"`` for none): what a row
    shows in its ``options`` column and what its key hashes."""
    if options is None or options == "":
        return "{}"
    if isinstance(options, str):
        options = json.loads(options)
    if not isinstance(options, dict):
        raise ValueError(f"estimator options must be a dict, got {type(options).__name__}")
    return json.dumps(options, sort_keys=True, separators=(",", ":"), default=repr)


_NOMINAL_SHA: str | None = None


def _nominal_sha() -> str:
    global _NOMINAL_SHA
    if _NOMINAL_SHA is None:
        from roadbench.physics.vehicle import HalfCar

        _NOMINAL_SHA = fingerprint(HalfCar.nominal().as_dict())
    return _NOMINAL_SHA


def _online(row: dict[str, Any], field: str) -> str | None:
    """``track`` / ``chunk`` of an online-track row as text; None for offline rows."""
    track = row.get("track")
    if not isinstance(track, str) or track in ("", "offline"):
        return None
    value = row.get(field)
    if field == "chunk":
        return str(int(value)) if isinstance(value, int | float) and value == value else ""
    return str(value)


def key_fields(row: dict[str, Any]) -> dict[str, str]:
    """The named fields a row's key hashes: ``scenario``, ``estimator``, ``version``,
    ``options`` (canonical JSON), ``code`` (:func:`roadbench._code.code_fingerprint` of
    the code that computed it; rows from before it have ``roadbench_version`` instead),
    ``vehicle`` (fingerprint of the nominal vehicle's parameters) and, when present,
    ``scenario_config`` and (hidden runs) ``key_fingerprint``.

    To extend the key, add a field here that is omitted (``None``) for the rows that
    existed before it: their keys, hence resumed runs and old stores, stay the same."""
    vehicle = row.get("vehicle_sha256")
    if not vehicle:  # a row from before content keys
        name = str(row.get("vehicle", "nominal") or "nominal")
        vehicle = _nominal_sha() if name == "nominal" else f"legacy-file:{name}"
    fields: dict[str, str | None] = {
        "scenario": str(row.get("scenario", "")),
        "estimator": str(row.get("estimator", "")),
        "version": str(row.get("version", "")),
        "options": canonical_options(row.get("options")),
        # the code that computed it, by content; a row from before that record keeps
        # its release number (so it never matches a row of fingerprinted code)
        "code": str(row["code"]) if isinstance(row.get("code"), str) and row["code"]
        else None,
        "roadbench_version": None if isinstance(row.get("code"), str) and row["code"]
        else str(row.get("roadbench_version", "")),
        "vehicle": str(vehicle),
        "scenario_config": row.get("scenario_config") or None,
        # hidden runs: the secret key's fingerprint (never the key); NaN/"" for public rows
        "key_fingerprint": (row.get("key_fingerprint") or None)
        if isinstance(row.get("key_fingerprint"), str) else None,
        # the online track (roadbench.bench.running.online): its track and chunk length
        "track": _online(row, "track"),
        "chunk": _online(row, "chunk"),
    }
    return {k: v for k, v in fields.items() if v is not None}


def row_key(row: dict[str, Any]) -> str:
    """The identity of a result: SHA-256 (hex, 32 chars) of its :func:`key_fields`."""
    return hashlib.sha256(_canonical(key_fields(row)).encode()).hexdigest()[:32]


def _clean(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None  # JSON has no NaN; None reads back as NaN in pandas
    if hasattr(value, "item"):
        return _clean(value.item())
    return value


def _canonical(row: Any) -> str:
    return json.dumps(row, sort_keys=True, separators=(",", ":"))


class ResultsStore:
    """The rows of one run directory (``DIR/results.jsonl``)."""

    def __init__(self, directory: str | Path, secret: Any = None):
        self.directory = Path(directory)
        self.path = self.directory / RESULTS_FILE
        self.repaired: str | None = None  # what repair() cut off
        self.torn: int | None = None  # a torn last line read() skipped
        #: a :class:`~roadbench.scenarios.secret.SecretKey`: hidden rows are written with,
        #: and read only if they verify under, an HMAC of a key derived from it
        self.secret = secret

    def _mac(self, text: str) -> str:
        return hmac.new(self.secret.store_key(), text.encode(), hashlib.sha256).hexdigest()

    def _verify(self, rec: dict, row: dict, line: int) -> None:
        """:class:`UnverifiedRowsError` unless hidden ``row`` is authenticated by this
        store's key."""
        where = f"{self.path} line {line}"
        if self.secret is None:
            raise UnverifiedRowsError(f"{where} is a hidden row: give the run's --secret-key "
                                      "to verify the store")
        if row["key_fingerprint"] != self.secret.fingerprint:
            raise UnverifiedRowsError(f"{where} is a hidden row of key {row['key_fingerprint']}"
                                      f", not of the given key {self.secret.fingerprint}")
        mac = rec.get("hmac")
        if not isinstance(mac, str) or not hmac.compare_digest(mac, self._mac(_canonical(row))):
            raise UnverifiedRowsError(f"{where}: the hidden row's HMAC does not verify (a "
                                      "forged or altered row); the store is refused")

    def read(self) -> list[dict[str, Any]]:
        """All rows in file order. Never writes: a torn last line is skipped (reported in
        ``torn`` and once on stderr; :meth:`repair` cuts it off); any other damage raises
        :class:`CorruptResultsError`."""
        rows, _good, torn = self._scan()
        if torn is not None and self.torn != torn:
            self.torn = torn
            print(f"roadbench: warning: {self.path}: torn last line {torn} skipped (a run "
                  "killed mid-write; the next roadbench run cuts it off)", file=sys.stderr)
        return rows

    def _scan(self) -> tuple[list[dict[str, Any]], int, int | None]:
        """``(rows, bytes of the good lines, number of a torn last line or None)``."""
        if not self.path.exists():
            return [], 0, None
        data = self.path.read_bytes()
        lines = data.split(b"\n")
        rows = []
        good_bytes = 0
        for i, raw in enumerate(lines):
            if not raw.strip():
                good_bytes += len(raw) + 1
                continue
            last = i == len(lines) - 1 or all(not x.strip() for x in lines[i + 1:])
            try:
                rec = json.loads(raw)
                row = rec["row"]
                ok = hashlib.sha256(_canonical(row).encode()).hexdigest() == rec["sha256"]
            except (ValueError, KeyError, TypeError):
                ok = False
            if not ok:
                if last and not data.endswith(b"\n"):
                    return rows, min(good_bytes, len(data)), i + 1
                raise CorruptResultsError(
                    f"{self.path} line {i + 1} is corrupted (bad JSON or checksum); "
                    "move the file away or delete that line to continue"
                )
            if _is_hidden(row):
                self._verify(rec, row, i + 1)
            rows.append(row)
            good_bytes += len(raw) + 1
        return rows, len(data), None

    def repair(self) -> str | None:
        """Cut off a torn last line so the next :meth:`append` starts a fresh line (what
        ``roadbench run`` does before writing). Returns the message it printed, or None
        when there was nothing to repair; :class:`CorruptResultsError` for other damage."""
        _rows, good, torn = self._scan()
        if torn is None:
            return None
        with open(self.path, "r+b") as fh:
            fh.truncate(good)
        self.repaired = (f"{self.path}: cut off a torn last line {torn} (a run killed "
                         "mid-write)")
        self.torn = None
        print(f"roadbench: warning: {self.repaired}", file=sys.stderr)
        return self.repaired

    def append(self, row: dict[str, Any]) -> None:
        """Append one row durably (flush + fsync)."""
        self.directory.mkdir(parents=True, exist_ok=True)
        row = {k: _clean(v) for k, v in row.items()}
        text = _canonical(row)
        rec = {"key": row_key(row), "row": row,
               "sha256": hashlib.sha256(text.encode()).hexdigest()}
        if _is_hidden(row):
            if self.secret is None or row["key_fingerprint"] != self.secret.fingerprint:
                raise UnverifiedRowsError("a hidden row is written only with its key")
            rec["hmac"] = self._mac(text)
        line = json.dumps(rec, sort_keys=True, separators=(",", ":")) + "\n"
        with open(self.path, "a", encoding="utf-8") as fh:
            fh.write(line)
            fh.flush()
            os.fsync(fh.fileno())

    def latest(self) -> dict[str, dict[str, Any]]:
        """The latest row of every key, an ``ok`` row winning over later failures."""
        best: dict[str, dict[str, Any]] = {}
        for row in self.read():
            k = row_key(row)
            if k in best and best[k].get("status") == "ok" and row.get("status") != "ok":
                continue
            best[k] = row
        return best

    def completed(self) -> set[str]:
        """Keys that have an ``ok`` row (skipped by a rerun)."""
        return {k for k, r in self.latest().items() if r.get("status") == "ok"}

    def frame(self) -> pd.DataFrame:
        """The latest rows as a DataFrame (one per key)."""
        return pd.DataFrame(list(self.latest().values()))
