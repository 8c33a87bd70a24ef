"""The submission bundle: one uncompressed tar file a plugin author sends the maintainers.

Members (flat names, regular files only): ``manifest.json`` first, then the plugin's wheel
and any wheels of its own dependencies, sorted by name. The manifest (JSON object) names
the format (:data:`FORMAT`), the distribution and its version, the author, contact and
licence, the estimators (name, version, description), the roadbench version the plugin was
tested with, the local conformance and quick-suite results, and every other member with its
size and SHA-256. The tar headers are fixed (mtime 0, uid/gid 0, mode 0644, ustar), so the
same inputs give the same bytes, hence the same bundle SHA-256 (the content key of
``roadbench evaluate``).

:func:`read_bundle` is the trusted side's reader: it parses the tar from memory within size
caps, refuses links, directories, devices and any member name that is not a plain file
name, checks every member against the manifest and each wheel's own metadata, and never
extracts, builds or imports anything.
"""

from __future__ import annotations

import hashlib
import io
import json
import re
import tarfile
import zipfile
from dataclasses import dataclass
from email.parser import HeaderParser
from pathlib import Path
from typing import Any

__all__ = [
    "FORMAT",
    "MANIFEST",
    "MAX_BUNDLE_BYTES",
    "MAX_MEMBER_BYTES",
    "MAX_MEMBERS",
    "MAX_MANIFEST_BYTES",
    "REQUIRED",
    "Bundle",
    "BundleError",
    "bundle_name",
    "canonical_name",
    "read_bundle",
    "sha256_hex",
    "write_bundle",
]

#: The manifest's ``format`` field; a reader refuses any other.
FORMAT = "roadbench-submission/1"
#: The manifest's member name.
MANIFEST = "manifest.json"
#: Caps of the trusted reader (bytes, members).
MAX_BUNDLE_BYTES = 64 * 2**20
MAX_MEMBER_BYTES = 48 * 2**20
MAX_MANIFEST_BYTES = 2**20
MAX_MEMBERS = 16
#: Wheel entries and their total uncompressed size (a zip bomb is refused unread).
MAX_WHEEL_ENTRIES = 5000
MAX_WHEEL_UNPACKED = 256 * 2**20
#: Manifest fields that must be non-empty strings.
REQUIRED = ("distribution", "version", "author", "contact", "license", "roadbench_version",
            "wheel")

_MEMBER = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._+-]{0,99}$")
_EMAIL = re.compile(r"^[^@\s<>]+@[^@\s<>]+\.[^@\s<>]+$")


class BundleError(ValueError):
    """A bundle that is not a valid submission: the one-line reason."""


def sha256_hex(data: bytes) -> str:
    """SHA-256 of ``data``, 64 hex characters."""
    return hashlib.sha256(data).hexdigest()


def canonical_name(name: str) -> str:
    """A distribution name normalised as PEP 503 does (``Roadbench_My.X`` -> ``roadbench-my-x``)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def bundle_name(distribution: str, version: str) -> str:
    """The bundle's file name for ``distribution`` at ``version``."""
    return f"{canonical_name(distribution)}-{version}.submission.tar"


def _tarinfo(name: str, size: int) -> tarfile.TarInfo:
    info = tarfile.TarInfo(name)
    info.size, info.mtime, info.mode = size, 0, 0o644
    info.uid = info.gid = 0
    info.uname = info.gname = ""
    info.type = tarfile.REGTYPE
    return info


def _manifest_bytes(manifest: dict[str, Any]) -> bytes:
    return (json.dumps(manifest, indent=2, sort_keys=True, ensure_ascii=False) + "\n").encode()


def write_bundle(path: str | Path, manifest: dict[str, Any], files: dict[str, bytes]) -> str:
    """Write the bundle of ``manifest`` (its ``files`` field is filled in here) and
    ``files`` (``{member name: bytes}``) to ``path`` atomically; returns the bundle's
    SHA-256 (hex). The bytes depend on the inputs only."""
    manifest = dict(manifest, format=FORMAT, files={
        n: {"sha256": sha256_hex(b), "size": len(b)} for n, b in sorted(files.items())})
    for name in files:
        if name == MANIFEST or not _MEMBER.match(name):
            raise BundleError(f"bundle member name {name!r} is not a plain file name")
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w", format=tarfile.USTAR_FORMAT) as tar:
        for name, data in [(MANIFEST, _manifest_bytes(manifest)), *sorted(files.items())]:
            tar.addfile(_tarinfo(name, len(data)), io.BytesIO(data))
    data = buf.getvalue()
    target = Path(path)
    tmp = target.with_name(target.name + ".part")
    tmp.write_bytes(data)
    tmp.replace(target)
    return sha256_hex(data)


@dataclass(frozen=True)
class Bundle:
    """A verified bundle: its SHA-256, manifest and members (``{name: bytes}``)."""

    sha256: str
    manifest: dict[str, Any]
    files: dict[str, bytes]

    @property
    def wheel_name(self) -> str:
        """The plugin's wheel's member name."""
        return str(self.manifest["wheel"])

    @property
    def estimator_names(self) -> list[str]:
        """The estimators the manifest declares, in its order."""
        return [str(e["name"]) for e in self.manifest["estimators"]]


def check_manifest(manifest: Any) -> None:
    """``BundleError`` naming the first field of ``manifest`` that is missing or malformed
    (the fields of :data:`REQUIRED`, a contact email, at least one estimator with a name
    and a version)."""
    if not isinstance(manifest, dict):
        raise BundleError("the manifest is not a JSON object")
    for field in REQUIRED:
        value = manifest.get(field)
        if not isinstance(value, str) or not value.strip():
            raise BundleError(f"the manifest has no {field}")
    if not _EMAIL.match(manifest["contact"]):
        raise BundleError(f"the manifest's contact {manifest['contact']!r} is not an email "
                          "address")
    est = manifest.get("estimators")
    if not isinstance(est, list) or not est or not all(
            isinstance(e, dict) and isinstance(e.get("name"), str) and e["name"]
            and isinstance(e.get("version"), str) and e["version"] for e in est):
        raise BundleError("the manifest names no estimator (each needs a name and a version)")
    names = [e["name"] for e in est]
    if len(set(names)) != len(names):
        raise BundleError("the manifest names an estimator twice")


def _check_wheel(name: str, data: bytes) -> tuple[str, str]:
    """``(distribution, version)`` from a wheel's own METADATA, after checking its entries
    (plain relative paths, no ``.pth`` start-up hook, within the size caps)."""
    try:
        zf = zipfile.ZipFile(io.BytesIO(data))
        infos = zf.infolist()
    except (zipfile.BadZipFile, ValueError) as exc:
        raise BundleError(f"{name} is not a wheel (zip): {exc}") from None
    if len(infos) > MAX_WHEEL_ENTRIES:
        raise BundleError(f"{name} has {len(infos)} entries (at most {MAX_WHEEL_ENTRIES})")
    if sum(i.file_size for i in infos) > MAX_WHEEL_UNPACKED:
        raise BundleError(f"{name} unpacks to more than {MAX_WHEEL_UNPACKED >> 20} MiB")
    metadata = []
    for info in infos:
        parts = info.filename.split("/")
        if (info.filename.startswith("/") or "\\" in info.filename or ".." in parts
                or ":" in parts[0]):
            raise BundleError(f"{name}: entry {info.filename!r} is not a relative path")
        if info.filename.endswith(".pth"):
            raise BundleError(f"{name}: entry {info.filename!r} is a .pth start-up hook "
                              "(code run by every interpreter of the environment)")
        if len(parts) == 2 and parts[0].endswith(".dist-info") and parts[1] == "METADATA":
            metadata.append(info.filename)
    if len(metadata) != 1:
        raise BundleError(f"{name} has {len(metadata)} .dist-info/METADATA files, not one")
    meta = HeaderParser().parsestr(zf.read(metadata[0]).decode("utf-8", "replace"))
    dist, version = meta.get("Name", ""), meta.get("Version", "")
    stem = name[:-len(".whl")].split("-")
    if len(stem) < 5 or canonical_name(stem[0]) != canonical_name(dist) or stem[1] != version:
        raise BundleError(f"{name}: its file name does not match its metadata "
                          f"({dist} {version})")
    return dist, version


def read_bundle(path: str | Path) -> Bundle:
    """The verified bundle at ``path``; ``BundleError`` with a one-line reason for any
    breach: size caps, a member that is not a regular file with a plain name, a duplicate
    or unlisted member, a size or SHA-256 that differs from the manifest, a member other
    than wheels, a plugin wheel whose metadata differs from the manifest."""
    p = Path(path)
    if not p.is_file():
        raise BundleError(f"{p} is not a file")
    size = p.stat().st_size
    if size > MAX_BUNDLE_BYTES:
        raise BundleError(f"{p} is {size} bytes (at most {MAX_BUNDLE_BYTES})")
    data = p.read_bytes()[:MAX_BUNDLE_BYTES + 1]
    if len(data) > MAX_BUNDLE_BYTES:
        raise BundleError(f"{p} grew beyond {MAX_BUNDLE_BYTES} bytes while read")
    files: dict[str, bytes] = {}
    try:
        with tarfile.open(fileobj=io.BytesIO(data), mode="r:") as tar:
            for n, member in enumerate(tar):
                if n >= MAX_MEMBERS:
                    raise BundleError(f"more than {MAX_MEMBERS} members")
                if not member.isreg():
                    raise BundleError(f"member {member.name!r} is not a regular file")
                if not _MEMBER.match(member.name):
                    raise BundleError(f"member name {member.name!r} is not a plain file name")
                if member.name in files:
                    raise BundleError(f"member {member.name!r} appears twice")
                cap = MAX_MANIFEST_BYTES if member.name == MANIFEST else MAX_MEMBER_BYTES
                if member.size > cap:
                    raise BundleError(f"member {member.name!r} is {member.size} bytes "
                                      f"(at most {cap})")
                fh = tar.extractfile(member)
                files[member.name] = fh.read(cap + 1) if fh is not None else b""
    except tarfile.TarError as exc:
        raise BundleError(f"{p} is not a tar file: {exc}") from None
    if MANIFEST not in files:
        raise BundleError(f"no {MANIFEST} in the bundle")
    try:
        manifest = json.loads(files.pop(MANIFEST).decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise BundleError(f"{MANIFEST} is not JSON: {exc}") from None
    check_manifest(manifest)
    if manifest.get("format") != FORMAT:
        raise BundleError(f"the manifest's format is {manifest.get('format')!r}, not {FORMAT!r}")
    listed = manifest.get("files")
    if not isinstance(listed, dict) or set(listed) != set(files):
        raise BundleError("the members differ from the manifest's list of files")
    for name, blob in files.items():
        entry = listed[name]
        if not isinstance(entry, dict) or entry.get("size") != len(blob) or entry.get(
                "sha256") != sha256_hex(blob):
            raise BundleError(f"member {name!r} differs from its size or SHA-256 in the "
                              "manifest")
        if not name.endswith(".whl"):
            raise BundleError(f"member {name!r} is not a wheel (a bundle holds wheels only)")
        dist, version = _check_wheel(name, blob)
        if name == manifest["wheel"] and (canonical_name(dist) != canonical_name(
                manifest["distribution"]) or version != manifest["version"]):
            raise BundleError(f"the plugin wheel is {dist} {version}, the manifest says "
                              f"{manifest['distribution']} {manifest['version']}")
    if manifest["wheel"] not in files:
        raise BundleError(f"the manifest's wheel {manifest['wheel']!r} is not in the bundle")
    return Bundle(sha256_hex(data), manifest, files)
