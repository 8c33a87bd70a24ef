"""What crosses the trust boundary of a hidden run, as bytes: frames, tasks and answers.

Everything here is parsed without pickle. A *frame* is an 8-byte big-endian length and a
payload; a payload is a 4-byte big-endian header length, a JSON header, then the raw
little-endian float64 bytes of the arrays the header lists (``"arrays": [[name, shape],
...]``). A :class:`~roadbench.scenarios.task.Task` is encoded field by field (tuples,
arrays, DataFrames and the nominal vehicle tagged in the JSON); an answer carries the
profile ``(N, 2)``, optional states ``(N, 8)`` and the parameters, and is refused unless
every size is the one the task implies (:func:`decode_answer`).
"""

from __future__ import annotations

import json
import math
import os
import struct
from typing import Any

import numpy as np
import pandas as pd

__all__ = ["WireError", "pack", "unpack", "read_frame", "write_frame", "encode_task",
           "decode_task", "encode_answer", "decode_answer", "answer_cap", "HEADER_CAP"]

#: The largest JSON header accepted, bytes.
HEADER_CAP = 1 << 16
_F8 = np.dtype("<f8")


class WireError(ValueError):
    """Bytes that are not a well-formed frame, task or answer (one-line reason)."""


def pack(header: dict[str, Any], arrays: dict[str, np.ndarray] | None = None) -> bytes:
    """A payload: ``header`` (JSON) with ``arrays`` listed in it, then their float64 bytes."""
    arrays = arrays or {}
    header = dict(header, arrays=[[k, list(np.shape(v))] for k, v in arrays.items()])
    head = json.dumps(header, separators=(",", ":"), allow_nan=True).encode()
    body = b"".join(np.ascontiguousarray(v, dtype=_F8).tobytes() for v in arrays.values())
    return struct.pack(">I", len(head)) + head + body


def unpack(payload: bytes, header_cap: int = HEADER_CAP) -> tuple[dict, dict[str, np.ndarray]]:
    """``(header, arrays)`` of a payload; :class:`WireError` unless the header is a JSON
    object within ``header_cap`` bytes and the arrays fill the rest exactly."""
    if len(payload) < 4:
        raise WireError("payload shorter than its header length")
    (n,) = struct.unpack(">I", payload[:4])
    if n > header_cap or n > len(payload) - 4:
        raise WireError("header length out of bounds")
    try:
        header = json.loads(payload[4:4 + n].decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        raise WireError("header is not JSON") from None
    if not isinstance(header, dict):
        raise WireError("header is not a JSON object")
    spec = header.pop("arrays", [])
    if not isinstance(spec, list):
        raise WireError("malformed array list")
    arrays, offset, body = {}, 4 + n, memoryview(payload)
    for item in spec:
        if (not isinstance(item, list) or len(item) != 2 or not isinstance(item[0], str)
                or not isinstance(item[1], list) or len(item[1]) > 4
                or not all(isinstance(d, int) and 0 <= d < 1 << 31 for d in item[1])):
            raise WireError("malformed array entry")
        size = 8 * math.prod(item[1])
        if offset + size > len(payload):
            raise WireError("arrays longer than the payload")
        arrays[item[0]] = np.frombuffer(body[offset:offset + size], dtype=_F8).reshape(
            item[1]).copy()
        offset += size
    if offset != len(payload):
        raise WireError("trailing bytes after the arrays")
    return header, arrays


def write_frame(fd: int, payload: bytes) -> None:
    """Write one frame (length, payload) to ``fd``, all of it."""
    data = memoryview(struct.pack(">Q", len(payload)) + payload)
    while data:
        data = data[os.write(fd, data):]


def read_frame(fd: int, cap: int) -> bytes:
    """Read one frame from ``fd`` (blocking). ``EOFError`` at a clean end of stream;
    :class:`WireError` if the frame is longer than ``cap`` bytes or torn."""
    head = _read_exact(fd, 8, eof_ok=True)
    (n,) = struct.unpack(">Q", head)
    if n > cap:
        raise WireError(f"frame of {n} bytes exceeds the {cap}-byte cap")
    return _read_exact(fd, n)


def _read_exact(fd: int, n: int, eof_ok: bool = False) -> bytes:
    chunks, got = [], 0
    while got < n:
        chunk = os.read(fd, min(n - got, 1 << 20))
        if not chunk:
            if eof_ok and got == 0:
                raise EOFError("end of stream")
            raise WireError("stream ended inside a frame")
        chunks.append(chunk)
        got += len(chunk)
    return b"".join(chunks)


# ------------------------------------------------------------------------------ tasks
def _enc(value: Any, arrays: dict[str, np.ndarray]) -> Any:
    """JSON form of one task value; arrays go to ``arrays`` and are referenced by name."""
    from roadbench.physics.vehicle import HalfCar

    if isinstance(value, HalfCar):
        return {"__halfcar__": value.as_dict()}
    if isinstance(value, pd.DataFrame):
        if not isinstance(value.index, pd.RangeIndex) or value.index.start != 0:
            raise WireError("a task DataFrame must have a default index")
        name = f"a{len(arrays)}"
        arrays[name] = value.to_numpy(dtype=float)
        return {"__frame__": name, "columns": [str(c) for c in value.columns]}
    if isinstance(value, np.ndarray):
        name = f"a{len(arrays)}"
        arrays[name] = value
        return {"__array__": name}
    if isinstance(value, tuple):
        return {"__tuple__": [_enc(v, arrays) for v in value]}
    if isinstance(value, list):
        return [_enc(v, arrays) for v in value]
    if isinstance(value, dict):
        return {str(k): _enc(v, arrays) for k, v in value.items()}
    if isinstance(value, np.generic):
        return value.item()
    if value is None or isinstance(value, bool | int | float | str):
        return value
    raise WireError(f"cannot encode a task value of type {type(value).__name__}")


def _dec(value: Any, arrays: dict[str, np.ndarray]) -> Any:
    if isinstance(value, dict):
        if "__halfcar__" in value:
            from roadbench.physics.vehicle import HalfCar

            return HalfCar.from_dict(value["__halfcar__"])
        if "__frame__" in value:
            return pd.DataFrame(arrays[value["__frame__"]], columns=value["columns"])
        if "__array__" in value:
            return arrays[value["__array__"]]
        if "__tuple__" in value:
            return tuple(_dec(v, arrays) for v in value["__tuple__"])
        return {k: _dec(v, arrays) for k, v in value.items()}
    if isinstance(value, list):
        return [_dec(v, arrays) for v in value]
    return value


def encode_task(task: Any, header: dict[str, Any] | None = None) -> bytes:
    """The payload of ``task`` (a :class:`~roadbench.scenarios.task.Task`) with the extra
    ``header`` fields (the request: estimator, options, limits)."""
    import dataclasses

    arrays: dict[str, np.ndarray] = {}
    fields = {f.name: _enc(getattr(task, f.name), arrays) for f in dataclasses.fields(task)}
    return pack({**(header or {}), "task": fields}, arrays)


def decode_task(header: dict, arrays: dict[str, np.ndarray]) -> Any:
    """The :class:`~roadbench.scenarios.task.Task` of an unpacked task payload."""
    from roadbench.scenarios.task import Task

    return Task(**_dec(header["task"], arrays))


# ---------------------------------------------------------------------------- answers
def answer_cap(n_samples: int) -> int:
    """The largest answer payload for a task of ``n_samples`` window samples, bytes: the
    header cap, the profile ``(N, 2)`` and states ``(N, 8)``."""
    return HEADER_CAP + 8 * n_samples * 10 + 64


def encode_answer(profile: Any, parameters: dict, states: Any = None) -> bytes:
    """The payload of an estimate (in the sandbox): float64 arrays and float parameters."""
    arrays = {"profile": np.asarray(profile, dtype=float)}
    if states is not None:
        arrays["states"] = np.asarray(states, dtype=float)
    params = {str(k): float(v) for k, v in dict(parameters).items()}
    return pack({"status": "ok", "parameters": params}, arrays)


def decode_answer(payload: bytes, n_samples: int, unknowns: tuple[str, ...]
                  ) -> tuple[np.ndarray, dict[str, float], np.ndarray | None]:
    """``(profile, parameters, states)`` of an answer for a task of ``n_samples`` samples
    and ``unknowns``; :class:`WireError` unless it is exactly that: no pickle, no object
    arrays, no other names or shapes, finite parameters of the names asked for."""
    if len(payload) > answer_cap(n_samples):
        raise WireError("answer larger than the task allows")
    header, arrays = unpack(payload, HEADER_CAP)
    if header.get("status") != "ok" or set(header) != {"status", "parameters"}:
        raise WireError("answer header has unexpected fields")
    if set(arrays) - {"profile", "states"} or "profile" not in arrays:
        raise WireError("answer arrays are not profile (and states)")
    if arrays["profile"].shape != (n_samples, 2):
        raise WireError("profile has the wrong shape")
    states = arrays.get("states")
    if states is not None and states.shape != (n_samples, 8):
        raise WireError("states have the wrong shape")
    params = header["parameters"]
    if not isinstance(params, dict) or set(params) != set(unknowns):
        raise WireError("parameters are not the unknowns asked for")
    clean = {}
    for k in unknowns:
        v = params[k]
        if not isinstance(v, float | int) or isinstance(v, bool):
            raise WireError("a parameter is not a number")
        clean[k] = float(v)
    return arrays["profile"], clean, states
