"""What a sandboxed discovery reports, as the trusted side accepts it: plain, capped,
validated values (:class:`DiscoveredEstimator`), never an object of the plugin's. The
listing comes back over the sandbox's pipe (:mod:`roadbench.bench.running.sandbox`) and is
parsed without pickle (:mod:`roadbench.bench.running.wire`)."""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

from roadbench.bench.running import wire

__all__ = ["DiscoveredEstimator", "parse_listing"]

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._+-]{0,63}$")
_VERSION = re.compile(r"^[A-Za-z0-9._+-]{1,32}$")


@dataclass(frozen=True)
class DiscoveredEstimator:
    """An estimator as the sandboxed discovery reported it (validated plain values);
    ``source`` is the plugin it came from, ``(kind, name)`` with kind ``entry_point`` or
    ``module``, as this process enumerated it (:func:`plugin_sources`), not as reported."""

    name: str
    version: str
    description: str
    origin: str
    source: tuple[str, str] = ("", "")
    #: what it needs of a scenario (:mod:`roadbench.bench.running.capabilities`), as reported and
    #: validated; none when the report was missing or invalid
    requires: Any = None


def _requirements(reported: Any) -> Any:
    """A discovery report's ``requires`` as a validated
    :class:`~roadbench.bench.running.capabilities.Requirements`: lists of at most 64 known channel
    names, sensor-grade names and unknown-set sizes; anything else is no declaration."""
    from roadbench.bench.running.capabilities import Requirements

    if not isinstance(reported, dict):
        return Requirements()
    try:
        fields = {k: reported.get(k, []) for k in ("channels", "sensors", "unknowns")}
        if not all(isinstance(v, list) and len(v) <= 64 for v in fields.values()):
            return Requirements()
        if not (all(isinstance(c, str) for c in fields["channels"] + fields["sensors"])
                and all(type(n) is int for n in fields["unknowns"])):
            return Requirements()
        return Requirements(**{k: tuple(v) for k, v in fields.items()})
    except (TypeError, ValueError):
        return Requirements()


def _printable(value: Any, cap: int) -> str:
    text = value if isinstance(value, str) else ""
    return "".join(c for c in text[:cap] if c.isprintable())


def parse_listing(out: str, answer: bytes | None, source: tuple[str, str]
                  ) -> list[DiscoveredEstimator]:
    """The estimators of the listing ``answer`` (a frame of the cell that imported the
    plugin ``source``; ``out`` the server's outcome): at most 1 000, each with a valid
    name and version, printable text capped; nothing if the frame is not a valid listing."""
    listed: list[DiscoveredEstimator] = []
    try:
        if out != "answer":
            raise wire.WireError(out)
        header, arrays = wire.unpack(answer)
        if header.get("status") != "ok" or arrays or not isinstance(
                header.get("estimators"), list):
            raise wire.WireError("status")
        for e in header["estimators"][:1000]:
            name, version = e.get("name"), e.get("version")
            if not (isinstance(name, str) and _NAME.match(name) and isinstance(
                    version, str) and _VERSION.match(version)) or any(
                    d.name == name for d in listed):
                continue  # an unlistable name cannot be run
            listed.append(DiscoveredEstimator(
                name, version, _printable(e.get("description"), 500),
                _printable(e.get("origin"), 200), source,
                _requirements(e.get("requires"))))
    except (wire.WireError, AttributeError, TypeError):
        return []
    return listed
