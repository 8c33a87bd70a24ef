"""What crosses a hidden run's boundary (roadbench.bench.running.wire), parsed on the trusted side:
a task survives the trip field for field, and an answer is refused unless it is exactly
the float arrays and parameters the task implies (no pickle, no object arrays, no lying
header). The kernel cache a sandbox server loads is checked against its manifest."""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import pickle
import struct

import numpy as np
import pandas as pd
import pytest

from roadbench.bench.running import cell, wire
from roadbench.scenarios.cache import DriveCache
from roadbench.scenarios.task import make_task

SCN = "A-v15-n10-u2-s0"


@pytest.fixture(scope="module")
def task(tmp_path_factory):
    return make_task(SCN, DriveCache(tmp_path_factory.mktemp("wire")))[0]


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.shape == b.shape and np.array_equal(
            a, b, equal_nan=True)
    if isinstance(a, pd.DataFrame):
        return isinstance(b, pd.DataFrame) and list(a.columns) == list(b.columns) and \
            np.array_equal(a.to_numpy(float), b.to_numpy(float), equal_nan=True)
    if isinstance(a, tuple | list):
        return type(a) is type(b) and len(a) == len(b) and all(map(_same, a, b))
    if isinstance(a, dict):
        return set(a) == set(b) and all(_same(a[k], b[k]) for k in a)
    return a == b


def test_a_task_survives_the_trip_field_for_field(task):
    header, arrays = wire.unpack(wire.encode_task(task, {"op": "estimate"}), 1 << 31)
    back = wire.decode_task(header, arrays)
    for f in dataclasses.fields(task):
        assert _same(getattr(task, f.name), getattr(back, f.name)), f.name


def _answer(task, **over) -> bytes:
    profile = over.pop("profile", np.zeros((task.n_samples, 2)))
    params = over.pop("parameters", {p: 1.0 for p in task.unknowns})
    return wire.encode_answer(profile, params, over.pop("states", None))


def test_a_well_formed_answer_decodes(task):
    profile, params, states = wire.decode_answer(_answer(task), task.n_samples,
                                                 tuple(task.unknowns))
    assert profile.shape == (task.n_samples, 2) and states is None
    assert params == {p: 1.0 for p in task.unknowns}


class _Boom:
    def __reduce__(self):
        return (print, ("unpickled",))


def _npy_object() -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    return buf.getvalue()


def _header(obj: dict, body: bytes = b"") -> bytes:
    head = json.dumps(obj).encode()
    return struct.pack(">I", len(head)) + head + body


@pytest.mark.parametrize("case", ["pickle", "npy-object", "lying-shape", "trailing",
                                  "extra-field", "wrong-shape", "states-shape",
                                  "missing-parameter", "text-parameter", "huge-header",
                                  "not-json", "too-large"])
def test_a_bad_answer_is_refused(task, case, capsys):
    n = task.n_samples
    good = {"status": "ok", "parameters": {p: 1.0 for p in task.unknowns}}
    payload = {
        "pickle": lambda: pickle.dumps({"status": "ok", "profile": _Boom()}),
        "npy-object": _npy_object,
        "lying-shape": lambda: _header({**good, "arrays": [["profile", [1 << 30, 2]]]},
                                       b"\0" * 64),
        "trailing": lambda: _answer(task) + b"\0" * 8,
        "extra-field": lambda: _header({**good, "note": "x", "arrays": [
            ["profile", [n, 2]]]}, b"\0" * (16 * n)),
        "wrong-shape": lambda: _answer(task, profile=np.zeros((n + 1, 2))),
        "states-shape": lambda: _answer(task, states=np.zeros((n, 7))),
        "missing-parameter": lambda: _answer(task, parameters={}),
        "text-parameter": lambda: _header({"status": "ok", "parameters": {
            p: "1" for p in task.unknowns}, "arrays": [["profile", [n, 2]]]},
            b"\0" * (16 * n)),
        "huge-header": lambda: _header({**good, "pad": "x" * (wire.HEADER_CAP + 1)}),
        "not-json": lambda: b"\0\0\0\x10" + b"\xff" * 16,
        "too-large": lambda: b"\0" * (wire.answer_cap(n) + 1),
    }[case]()
    with pytest.raises(wire.WireError):
        wire.decode_answer(payload, n, tuple(task.unknowns))
    assert "unpickled" not in capsys.readouterr().out


def test_a_frame_over_its_cap_is_refused_before_it_is_read():
    import os

    r, w = os.pipe()
    try:
        os.write(w, struct.pack(">Q", 1 << 40))
        with pytest.raises(wire.WireError, match="cap"):
            wire.read_frame(r, 1 << 20)
    finally:
        os.close(r)
        os.close(w)


def test_a_tampered_kernel_cache_is_refused(tmp_path, monkeypatch):
    """The server copies the read-only kernel cache only if every file matches the
    SHA-256 the trusted side recorded; a swapped file stops it before numba reads it."""
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "k.nbi").write_bytes(b"swapped by a worker")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("ROADBENCH_KERNEL_MANIFEST", json.dumps(
        {"sub/k.nbi": hashlib.sha256(b"what the trusted side copied").hexdigest()}))
    with pytest.raises(SystemExit, match="does not match"):
        cell._verify_kernels()
