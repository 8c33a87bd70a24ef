"""Versioned worlds: what a scenario id means.

- **World 1, the paper's** (ids ``A-v15-n10-u8-s0``): the paper's vehicle, the paper's
  ideal sensor at 2 kHz, bilateral tyre contact, one road shape per seed (classes are
  rescalings). These ids mean this forever; results reproduce bit for bit.
- **World 2** (ids ``w2-{class}-v{speed}-n{noise}-u{unknowns}-{vehicle}-{sensor}-s{seed}``,
  e.g. ``w2-B-v15-n5-u8-car-mems-s0``): a vehicle of the fleet
  (:mod:`roadbench.physics.fleet`), a sensor grade (:mod:`roadbench.physics.sensors`,
  optionally with a rate, ``mems250``), unilateral tyre contact, and a road that depends
  on its class *and* seed. The ``w2-`` prefix never parses as a world-1 id.
- **World 3** (ids ``w3-...``, the same fields, e.g. ``w3-A-v10-n5-u8-escort-phone-s0``):
  world 2's contact, sensors and independent roads, with a fleet every number of which
  comes from a source a reader can open (:mod:`roadbench.physics.fleet_w3`), a tyre that
  envelops the road (:mod:`roadbench.physics.envelope`, ASTM E1926's 250 mm moving
  average), and noise that does not depend on the road driven: ``n`` % of the RMS each
  channel of the *nominal* vehicle has on an ISO 8608 class-A road at the scenario's
  speed, above 0.5 Hz (:func:`roadbench.physics.sensors.reference_rms`), an absolute
  level per channel that long road waves, or a rougher road, do not change. Its streams
  carry the world number, so no ``w3-`` draw equals a ``w2-`` one.

Every world-dependent simulator option comes from :func:`simulate_options`.
"""

from __future__ import annotations

import inspect
import warnings

__all__ = ["WORLDS", "PAPER_WORLD", "CURRENT_WORLD", "simulate_options", "supported_options",
           "world_name", "envelops", "reference_noise"]

#: World version -> one-line description.
WORLDS: dict[int, str] = {
    1: "the paper's world: paper vehicle, ideal 2 kHz sensor, bilateral contact, one road "
       "shape per seed",
    2: "fleet vehicle, sensor grade, unilateral contact, an independent road per scenario",
    3: "world 2 with a checkable fleet (commonroad-vehicle-models, VBI-2D), an enveloping "
       "tyre (250 mm moving average) and noise of a class-A reference RMS per channel",
}
PAPER_WORLD = 1
#: The newest world (the one a new suite should use); world 2's suite names ``quick`` and
#: ``standard`` keep meaning world 2 (the committed board's), world 3's are ``quick-w3``,
#: ``standard-w3`` and ``real``.
CURRENT_WORLD = 3

_warned: set[str] = set()


def world_name(world: int) -> str:
    """``"paper"`` for world 1, ``"w2"`` etc. for the others."""
    return "paper" if world == PAPER_WORLD else f"w{world}"


def simulate_options(world: int) -> dict:
    """Keyword options for :func:`roadbench.physics.simulator.simulate` in ``world``:
    ``{}`` for the paper's world, ``{"contact": "unilateral"}`` for world 2."""
    if world not in WORLDS:
        raise ValueError(f"unknown world version {world!r}; known: {', '.join(map(str, WORLDS))}")
    if world == PAPER_WORLD:
        return {}
    return {"contact": "unilateral"}


def envelops(world: int) -> bool:
    """True where the tyre envelops the road (world 3 on); the point follower otherwise."""
    return world >= 3


def reference_noise(world: int) -> bool:
    """True where ``n`` % is of each channel's class-A reference RMS, an absolute level
    (world 3 on: :func:`roadbench.physics.sensors.reference_rms`); of the channel's own
    RMS otherwise."""
    return world >= 3


def supported_options(world: int) -> dict:
    """:func:`simulate_options` restricted to what this build's simulator accepts; an
    option it lacks is dropped with a one-time warning (the wheel then never lifts off)."""
    from roadbench.physics.simulator import simulate

    params = inspect.signature(simulate).parameters
    out = {}
    for name, value in simulate_options(world).items():
        if name in params:
            out[name] = value
        elif name not in _warned:
            _warned.add(name)
            warnings.warn(
                f"this simulator has no option {name}={value!r} (world {world} asks for it); "
                "simulating without it", RuntimeWarning, stacklevel=2,
            )
    return out
