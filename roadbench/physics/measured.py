"""Measured longitudinal road profiles: readers and a registry of redistributable ones.

Readers (each returns a :class:`~roadbench.physics.road.RoadProfile`, ``x`` and ``z`` in m):

* :func:`read_xz` — a two-column text file (CSV with a header ``x,z``, or whitespace /
  comma separated numbers without a header, as profilers and IRI programs export them);
* :func:`read_crg` — a longitudinal cut of an ASAM OpenCRG ``.crg`` road surface (the
  formats OpenCRG supports: ``LRFI``, ``LDFI`` text and ``KRBI``, ``KDBI`` big-endian
  binary), at a lateral offset ``v`` from the reference line;
* :func:`read_profile` picks one by the file's suffix (``.crg``; anything else is x, z).

ProVAL's own project files and UMTRI's ERD files have no maintained Python reader and no
redistributable sample to validate one against; export them from ProVAL as text (x, z)
and read them with :func:`read_xz`.

Every reader removes nothing but what it says: :func:`read_xz` and :func:`read_crg` return
the elevations as stored; :func:`measured_profile` (the registry) returns roughness, the
stored elevations minus their least-squares line (grade and datum are not roughness:
IRI is exactly invariant to them, ``roadbench.condition.iri``), the line kept in ``meta``.

The registry (:data:`MEASURED`, :func:`measured_names`, :func:`measured_profile`) names
the profiles shipped in ``roadbench/data/profiles``: each data file is there unchanged
from its source, its provenance (repository, path, commit, licence, sha256) in a TOML
file beside it, checked on every load.
"""

from __future__ import annotations

import hashlib
import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from roadbench.physics.road import RoadProfile

__all__ = [
    "DATA_DIR",
    "MEASURED",
    "MeasuredSource",
    "measured_names",
    "measured_profile",
    "provenance",
    "read_profile",
    "read_xz",
    "read_crg",
    "lay_in_flat",
    "road_for_drive",
    "PATCH_AT",
]

#: Where a patch starts on a drive's pavement, m (``road_for_drive``): 60 m of flat road
#: first, so the vehicle is settled when it reaches it.
PATCH_AT = 60.0

#: Where the shipped profiles and their provenance files are.
DATA_DIR = Path(__file__).resolve().parent.parent / "data" / "profiles"


@dataclass(frozen=True)
class MeasuredSource:
    """A shipped profile: its data ``file`` (in :data:`DATA_DIR`), how to read it
    (``lateral`` offset, m, for a ``.crg`` cut) and a one-line ``description``."""

    file: str
    description: str
    kind: str  # "road" (a long surveyed road) or "patch" (a short surface scan)
    lateral: float = 0.0


#: name -> source of every shipped measured profile.
MEASURED: dict[str, MeasuredSource] = {
    "sorel-surveyed": MeasuredSource(
        "sorel_iri_profile_1.txt",
        "surveyed road, 544 m at 0.25 m (Sroubek, Sorel & Zak 2021, the example profile "
        "of their IRI code)",
        "road",
    ),
    "belgian-block": MeasuredSource(
        "opencrg_belgian_block.crg",
        "Belgian block (pave) test track, 10 m at 0.01 m, cut on the reference line "
        "(ASAM OpenCRG sample surface, Daimler 2005)",
        "patch",
        lateral=0.0,
    ),
    "belgian-block-right": MeasuredSource(
        "opencrg_belgian_block.crg",
        "the same Belgian block scan, cut 0.75 m right of the reference line (a wheel "
        "track)",
        "patch",
        lateral=-0.75,
    ),
}


def measured_names() -> list[str]:
    """Names of the shipped measured profiles, sorted."""
    return sorted(MEASURED)


def provenance(name: str) -> dict:
    """The provenance record of profile ``name`` (repository, path, commit, licence,
    sha256, ...), read from the TOML beside its data file."""
    src = _source(name)
    with open(DATA_DIR / f"{src.file}.toml", "rb") as fh:
        return tomllib.load(fh)


def _source(name: str) -> MeasuredSource:
    try:
        return MEASURED[name]
    except KeyError:
        raise ValueError(f"unknown measured profile {name!r}; known: "
                         f"{', '.join(measured_names())}") from None


def measured_profile(name: str) -> RoadProfile:
    """Shipped profile ``name`` as roughness: elevations (m) minus their least-squares
    line, on the file's own grid starting at x = 0 (m).

    ``meta`` holds the provenance, the removed line (``grade``, ``datum_m``), the source
    position of x = 0 (``x0_source_m``) and the lateral offset of a CRG cut. The data
    file's sha256 is checked against its provenance first (``ValueError`` if it differs).
    """
    src = _source(name)
    prov = provenance(name)
    path = DATA_DIR / src.file
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    if digest != prov["sha256"]:
        raise ValueError(f"{path}: sha256 {digest} differs from its provenance "
                         f"{prov['sha256']}")
    raw = read_profile(path, lateral=src.lateral)
    x = raw.x - raw.x[0]
    slope, intercept = np.polyfit(x, raw.z, 1)
    z = raw.z - (slope * x + intercept)
    meta = {**raw.meta, "name": name, "kind": src.kind, "description": src.description,
            "grade": float(slope), "datum_m": float(intercept),
            "x0_source_m": float(raw.x[0]), "provenance": prov}
    return RoadProfile(x, z, label=name, meta=meta)


def lay_in_flat(patch: RoadProfile, length: float, at: float,
                dx: float | None = None) -> RoadProfile:
    """``patch`` laid in a flat road of ``length`` (m), its first sample at ``at`` (m).

    The patch's elevations are shifted so that both of its ends meet the flat road
    without a step (its end-to-end line removed); sampled every ``dx`` (default the
    patch's) by linear interpolation. Returns a profile from x = 0 to ``length``.
    """
    dx = patch.dx if dx is None else float(dx)
    if not (0 <= at and at + patch.length <= length):
        raise ValueError(f"a patch of {patch.length:g} m at {at:g} m does not fit in "
                         f"{length:g} m")
    x = dx * np.arange(int(round(length / dx)) + 1)
    px = patch.x - patch.x[0]
    pz = patch.z - np.interp(px, [0.0, px[-1]], [patch.z[0], patch.z[-1]])
    inside = (x >= at) & (x <= at + px[-1])
    z = np.zeros_like(x)
    z[inside] = np.interp(x[inside] - at, px, pz)
    return RoadProfile(x, z, label=f"{patch.label} in a flat road",
                       meta={**patch.meta, "laid_at_m": float(at), "road_length_m": float(length)})


def road_for_drive(name: str, pavement_length: float, wheelbase: float, *,
                   start: float = 0.0, patch_at: float = PATCH_AT,
                   dx: float | None = None) -> RoadProfile:
    """The road of a drive over shipped profile ``name``: a profile covering
    ``[-wheelbase, pavement_length]`` (m), what :func:`roadbench.simulate` needs.

    A long road (kind ``road``) is cut from ``start`` m of the profile on (its own
    spacing unless ``dx``); a patch (kind ``patch``) is laid in a flat road at
    ``patch_at`` m (:func:`lay_in_flat`, spacing ``dx``, default 0.005 m, the simulator's
    ``PROFILE_DX``). ``ValueError`` if a road is too short from ``start``.
    """
    prof = measured_profile(name)
    total = pavement_length + wheelbase
    if MEASURED[name].kind == "patch":
        laid = lay_in_flat(prof, total, patch_at + wheelbase, 0.005 if dx is None else dx)
        return RoadProfile(laid.x - wheelbase, laid.z, label=name, meta=laid.meta)
    if start < 0 or start + total > prof.length + 1e-9:
        raise ValueError(f"{name} is {prof.length:g} m long: a drive of {total:g} m "
                         f"(pavement and one wheelbase) from {start:g} m does not fit")
    step = prof.dx if dx is None else float(dx)
    x = start + step * np.arange(int(np.floor(total / step + 1e-9)) + 1)
    if x[-1] < start + total - 1e-9:
        x = np.r_[x, x[-1] + step]
    z = prof.elevation(x)
    return RoadProfile(x - start - wheelbase, z, label=name,
                       meta={**prof.meta, "cut_from_m": float(start)})


# --------------------------------------------------------------------------- readers
def read_profile(path: str | Path, *, lateral: float = 0.0) -> RoadProfile:
    """A profile from ``path``: :func:`read_crg` for ``.crg`` (cut at ``lateral`` m),
    :func:`read_xz` for anything else."""
    path = Path(path)
    if path.suffix.lower() == ".crg":
        return read_crg(path, lateral=lateral)
    return read_xz(path)


def read_xz(path: str | Path) -> RoadProfile:
    """A profile from a text file of two columns, distance ``x`` and elevation ``z`` (m).

    Accepted: a CSV with a header naming columns ``x`` and ``z`` (other columns ignored),
    or rows of two numbers separated by commas, semicolons, tabs or spaces with no header
    (lines starting with ``#`` or ``%`` are comments). The spacing must be uniform
    (within 1e-6 relative). Raises ``ValueError`` with a one-line reason.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="strict")
    except FileNotFoundError:
        raise ValueError(f"profile file not found: {path}") from None
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a text file") from None
    lines = [ln.strip() for ln in text.splitlines()]
    lines = [ln for ln in lines if ln and ln[0] not in "#%"]
    if not lines:
        raise ValueError(f"{path}: no data")
    first = re.split(r"[,;\s]+", lines[0])
    if not _is_number(first[0]):
        names = [c.strip().lower() for c in first]
        if "x" not in names or "z" not in names:
            raise ValueError(f"{path}: header {lines[0]!r} names no columns x and z")
        cols = (names.index("x"), names.index("z"))
        lines = lines[1:]
    else:
        cols = (0, 1)
    rows = []
    for i, ln in enumerate(lines):
        parts = re.split(r"[,;\s]+", ln)
        try:
            rows.append((float(parts[cols[0]]), float(parts[cols[1]])))
        except (ValueError, IndexError):
            raise ValueError(f"{path}: row {i + 1} of data ({ln[:40]!r}) is not two "
                             "numbers") from None
    a = np.asarray(rows, float)
    try:
        return RoadProfile(a[:, 0], a[:, 1], label=path.name, meta={"source_file": path.name})
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


_CRG_FORMATS = {  # name -> (bytes or characters per number, numbers per 80-byte record)
    "LRFI": (10, 8), "LDFI": (20, 4), "KRBI": (4, 20), "KDBI": (8, 10),
}


def read_crg(path: str | Path, *, lateral: float = 0.0) -> RoadProfile:
    """The longitudinal cut of an OpenCRG surface at ``lateral`` m (left positive) from
    its reference line: elevations (m) against the reference line's ``u`` (m).

    Between the surface's long sections the elevation is interpolated linearly in v.
    Rows where the cut is undefined (NaN) at the start or end are dropped; NaN inside is
    a ``ValueError``. ``meta`` records the format, the u-range kept and the cut's v.
    Reference-line modifiers (slope, banking, z offsets) are not applied: they are
    grade, not roughness.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ValueError(f"profile file not found: {path}") from None
    sep = re.search(rb"^\$\$\$\$[^\n]*\n", raw, re.M)
    if sep is None:
        raise ValueError(f"{path}: no '$$$$' line before the data: not an OpenCRG file")
    header = raw[:sep.start()].decode("latin-1")
    data = raw[sep.end():]
    keys, fmt, channels = _crg_header(header, path)
    width, per_record = _CRG_FORMATS[fmt]
    u0, u1, du = (keys.get(k) for k in ("reference_line_start_u", "reference_line_end_u",
                                        "reference_line_increment"))
    if None in (u0, u1, du) or not du > 0:
        raise ValueError(f"{path}: reference_line_start_u, _end_u and _increment are needed")
    n_rows = int(round((u1 - u0) / du)) + 1
    n_col = len(channels)
    if fmt.startswith("K"):
        dtype = ">f4" if fmt == "KRBI" else ">f8"
        need = n_rows * n_col
        values = np.frombuffer(data[: (len(data) // width) * width], dtype=dtype)
        if values.size < need or len(data) % 80:
            raise ValueError(f"{path}: {len(data)} bytes of {fmt} data, expected "
                             f"{math.ceil(need / per_record) * 80} ({n_rows} rows x "
                             f"{n_col} channels in 80-byte records)")
        table = values[:need].astype(float).reshape(n_rows, n_col)
    else:
        table = _crg_text_table(data.decode("latin-1"), n_rows, n_col, width, per_record,
                                path)
    v_of = _crg_lateral(keys, channels, path)
    sections = [i for i, c in enumerate(channels) if c.startswith("long section")]
    v = np.array([v_of[i] for i in sections])
    order = np.argsort(v)
    v, cols = v[order], table[:, np.array(sections)[order]]
    if not v[0] - 1e-9 <= lateral <= v[-1] + 1e-9:
        raise ValueError(f"{path}: lateral offset {lateral:g} m outside the surface "
                         f"({v[0]:g} to {v[-1]:g} m)")
    j = int(np.clip(np.searchsorted(v, lateral) - 1, 0, v.size - 2)) if v.size > 1 else 0
    if v.size == 1 or abs(lateral - v[j]) < 1e-9:
        z = cols[:, j]
    elif abs(lateral - v[j + 1]) < 1e-9:
        z = cols[:, j + 1]
    else:
        w = (lateral - v[j]) / (v[j + 1] - v[j])
        z = (1 - w) * cols[:, j] + w * cols[:, j + 1]
    u = u0 + du * np.arange(n_rows)
    ok = np.isfinite(z)
    if not ok.any():
        raise ValueError(f"{path}: the cut at {lateral:g} m is undefined everywhere")
    first, last = int(np.argmax(ok)), int(ok.size - 1 - np.argmax(ok[::-1]))
    if not ok[first:last + 1].all():
        raise ValueError(f"{path}: the cut at {lateral:g} m has "
                         f"{int((~ok[first:last + 1]).sum())} undefined sample(s) inside")
    return RoadProfile(u[first:last + 1], z[first:last + 1], label=path.name,
                       meta={"source_file": path.name, "crg_format": fmt,
                             "lateral_m": float(lateral),
                             "u_range_m": (float(u[first]), float(u[last]))})


def _crg_header(header: str, path: Path) -> tuple[dict[str, float], str, list[str]]:
    """Keys of the ``$ROAD_CRG`` block (lower case, floats), the data format, and the
    names of the data columns (``D:`` channels, and ``U:`` ones without a start and
    increment, which are virtual)."""
    keys: dict[str, float] = {}
    fmt, channels, block = None, [], ""
    for line in header.splitlines():
        if not line or line[0] in "*%":
            continue
        line = line.split("!", 1)[0].rstrip()
        if line.startswith("$"):
            block = line[1:].strip().upper()
            continue
        if block == "ROAD_CRG" and "=" in line:
            k, val = (s.strip() for s in line.split("=", 1))
            try:
                keys[k.lower()] = float(val)
            except ValueError:
                pass
        elif block == "KD_DEFINITION":
            s = line.strip()
            if s.startswith("#:"):
                fmt = s[2:].strip().upper()
            elif s[:2] in ("D:", "U:"):
                fields = [f.strip() for f in s[2:].split(",")]
                if s[0] == "U" and len(fields) >= 4:
                    continue
                channels.append(fields[0].lower())
    if fmt not in _CRG_FORMATS:
        raise ValueError(f"{path}: data format {fmt!r} is not one of OpenCRG's "
                         f"{', '.join(_CRG_FORMATS)}")
    if not any(c.startswith("long section") for c in channels):
        raise ValueError(f"{path}: no 'long section' channel in $KD_DEFINITION")
    return keys, fmt, channels


def _crg_lateral(keys: dict[str, float], channels: list[str], path: Path) -> dict[int, float]:
    """v (m) of each long-section column: from ``long section N at v = ...`` in its name,
    else from the ``long_section_v_right/left/increment`` grid."""
    sections = [i for i, c in enumerate(channels) if c.startswith("long section")]
    out: dict[int, float] = {}
    for i in sections:
        m = re.search(r"at\s+v\s*=\s*([-+0-9.eE]+)", channels[i])
        if m:
            out[i] = float(m.group(1))
    if len(out) == len(sections):
        return out
    right, left = keys.get("long_section_v_right"), keys.get("long_section_v_left")
    inc = keys.get("long_section_v_increment")
    if right is None or inc is None:
        raise ValueError(f"{path}: lateral positions of the long sections are not defined")
    n = len(sections)
    if left is not None and abs((left - right) / inc + 1 - n) > 1e-6:
        raise ValueError(f"{path}: {n} long sections, but the v grid {right:g}..{left:g} "
                         f"by {inc:g} m has {int(round((left - right) / inc)) + 1}")
    return {i: right + inc * k for k, i in enumerate(sections)}


def _crg_text_table(text: str, n_rows: int, n_col: int, width: int, per_record: int,
                    path: Path) -> np.ndarray:
    """The data of a long formatted format: each row starts a record (line); numbers are
    fixed-width fields; a field starting with ``*`` is NaN."""
    lines = [ln.rstrip("\r") for ln in text.split("\n")]
    lines = [ln for ln in lines if ln.strip()]
    per_row = math.ceil(n_col / per_record)
    if len(lines) < n_rows * per_row:
        raise ValueError(f"{path}: {len(lines)} data records, expected {n_rows * per_row}")
    table = np.empty((n_rows, n_col))
    for r in range(n_rows):
        fields = []
        for ln in lines[r * per_row:(r + 1) * per_row]:
            fields += [ln[k:k + width] for k in range(0, len(ln), width)][:per_record]
        for c in range(n_col):
            f = fields[c].strip() if c < len(fields) else ""
            if f.startswith("*"):
                table[r, c] = np.nan
                continue
            try:
                table[r, c] = float(f)
            except ValueError:
                raise ValueError(f"{path}: data row {r + 1}, column {c + 1}: {f!r} is not "
                                 "a number") from None
    return table
