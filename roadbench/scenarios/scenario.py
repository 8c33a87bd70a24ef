"""Scenarios: the precise, reproducible definition of one benchmark task.

A scenario id reads ``{class}-v{speed m/s}-n{noise %}-u{unknowns}-s{seed}``, e.g.
``A-v15-n10-u8-s0`` (the paper's world, forever), or, in world 2
(:mod:`roadbench.scenarios.world`),
``w2-{class}-v{speed}-n{noise}-u{unknowns}-{vehicle}-{sensor}-s{seed}``, e.g.
``w2-B-v15-n5-u8-car-mems-s0``. Any such id is valid, not only suite members.

Everything random about a scenario comes from ``numpy.random.SeedSequence(seed)``,
spawned into independent streams (in this order): the road profile, the vehicle's wear,
the sensor noise, the initial-state prior. The road and the wear depend on the seed
only, so scenarios that differ in speed or noise share the same road and the same
worn vehicle. In world 2 (:meth:`Scenario.streams`) every stream depends on the whole
id: each scenario is its own road, worn vehicle, noise and prior.
"""

from __future__ import annotations

import dataclasses
import hashlib
import re
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from roadbench.physics.fleet import FLEET, fleet_vehicle
from roadbench.physics.grades import SensorGrade, sensor_grade
from roadbench.physics.road import ISO8608_CLASSES
from roadbench.physics.vehicle import CHANNELS, PARAMETER_NAMES, HalfCar

if TYPE_CHECKING:
    from roadbench.scenarios.secret import SecretKey

__all__ = [
    "Scenario",
    "UNKNOWN_ORDER",
    "unknown_set",
    "WEAR_RANGE",
    "BOUNDS_RANGE",
    "DEFAULT_CHANNELS",
    "SET_I",
    "SET_II",
]

#: The order in which parameters become unknown as ``u`` grows. ``u5`` is the paper's
#: J1 set (Table 6: Mv, Iv, ks1, cs1, cs2); ``u8`` adds ks2, kt1, kt2: all but the axle
#: masses (Table 7); ``u9``/``u10`` add the axle masses; ``u11``/``u12`` the geometry;
#: ``u0`` is the known vehicle (Table 4).
UNKNOWN_ORDER: tuple[str, ...] = (
    "Mv", "Iv", "ks1", "cs1", "cs2", "ks2", "kt1", "kt2", "m1", "m2", "a1", "a2",
)
#: Worn parameter = nominal × U(0.8, 1.2), for the unknown parameters only.
WEAR_RANGE = (0.8, 1.2)
#: Search bounds told to the estimator: [0.6, 1.4] × nominal.
BOUNDS_RANGE = (0.6, 1.4)
#: Measurement set I (MVE VI of the paper) and set II (the objective's), docs/paper-notes.md.
SET_I: tuple[str, ...] = (
    "acc_body", "acc_pitch", "acc_front", "acc_rear", "disp_front", "disp_rear",
)
SET_II: tuple[str, ...] = ("disp_body", "disp_pitch")
DEFAULT_CHANNELS: tuple[str, ...] = SET_I + SET_II

_ID = re.compile(
    r"^(?P<cls>[A-H])-v(?P<v>\d+(?:\.\d+)?)-n(?P<n>\d+(?:\.\d+)?)-u(?P<u>\d+)-s(?P<s>\d+)$"
)
_ID_W = re.compile(
    r"^w(?P<w>\d+)-(?P<cls>[A-H])-v(?P<v>\d+(?:\.\d+)?)-n(?P<n>\d+(?:\.\d+)?)-u(?P<u>\d+)"
    r"-(?P<veh>[a-z][a-z0-9]*)-(?P<sen>[a-z]+(?:\d+(?:\.\d+)?)?)-s(?P<s>\d+)$"
)
#: Tag mixed into every world-2 stream (so no world-2 stream equals a world-1 one).
_W2_TAG = 0x77326462


def unknown_set(count: int) -> tuple[str, ...]:
    """The names of the first ``count`` unknown parameters (see ``UNKNOWN_ORDER``)."""
    if not 0 <= count <= len(UNKNOWN_ORDER):
        raise ValueError(f"unknowns must be 0..{len(UNKNOWN_ORDER)}, got u{count}")
    return UNKNOWN_ORDER[:count]


def _num(x: float) -> str:
    """Shortest decimal text of a number: 15.0 -> '15', 2.5 -> '2.5'."""
    return f"{x:.6f}".rstrip("0").rstrip(".")


@dataclass(frozen=True)
class Scenario:
    """One benchmark task. Frozen and hashable; ``Scenario.parse(s.id) == s`` for the
    default configuration fields.

    The id fields: ``road_class`` (ISO 8608 A–H), ``speed`` (m/s), ``noise_pct`` (% of
    each channel's RMS), ``n_unknowns`` (see :func:`unknown_set`), ``seed``. The rest are
    configuration with the paper's values as defaults (not part of the id): ``vehicle``
    (``"nominal"`` or a TOML path), ``length`` (m), the identification ``window`` of the
    front wheel (m), ``dt`` (s), the measured ``channels``, the simulator's ``n_modes``
    (None: converged default) and coupling ``tol``, and ``unknowns``: by default the
    first ``n_unknowns`` of ``UNKNOWN_ORDER``; an explicit set of that size (e.g. the
    other columns of the paper's Table 5) is configuration, not part of the id, so keep
    such scenarios out of a run directory shared with the default ones.
    """

    road_class: str
    speed: float
    noise_pct: float
    n_unknowns: int
    seed: int
    vehicle: str = "nominal"
    length: float = 140.0
    window: tuple[float, float] = (60.0, 100.0)
    dt: float = 5e-4
    channels: tuple[str, ...] = DEFAULT_CHANNELS
    n_modes: int | None = None
    tol: float = 0.01
    unknowns: tuple[str, ...] = field(default=(), repr=False)
    #: Hidden runs only (:meth:`keyed`): the 256-bit seed of every stream, from the key.
    entropy: int | None = field(default=None, repr=False)
    #: Hidden runs only: the opaque name of the task an estimator sees.
    task_name: str | None = field(default=None, repr=False)
    #: World version (:mod:`roadbench.scenarios.world`): 1 the paper's, 2 the fleet's.
    world: int = 1
    #: Sensor grade (world 2; :data:`roadbench.physics.sensors.SENSOR_GRADES`).
    sensor: str = "ideal"

    def __post_init__(self) -> None:
        cls = str(self.road_class).upper()
        if cls not in ISO8608_CLASSES:
            raise ValueError(f"unknown road class {self.road_class!r}; expected one of A–H")
        object.__setattr__(self, "road_class", cls)
        for name in ("speed", "dt", "length"):
            v = float(getattr(self, name))
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
            object.__setattr__(self, name, v)
        noise = float(self.noise_pct)
        if not np.isfinite(noise) or noise < 0:
            raise ValueError(f"noise must be >= 0 %, got {self.noise_pct}")
        object.__setattr__(self, "noise_pct", noise)
        if int(self.seed) != self.seed or self.seed < 0:
            raise ValueError(f"seed must be a whole number >= 0, got {self.seed}")
        object.__setattr__(self, "seed", int(self.seed))
        object.__setattr__(self, "n_unknowns", int(self.n_unknowns))
        chosen = tuple(self.unknowns)
        # an explicit set (configuration, not part of the id); a default set carried over
        # by dataclasses.replace(..., n_unknowns=k) is derived again from the count
        if chosen and chosen != UNKNOWN_ORDER[:len(chosen)]:
            bad = [u for u in chosen if u not in UNKNOWN_ORDER]
            if bad or len(set(chosen)) != len(chosen) or len(chosen) != self.n_unknowns:
                raise ValueError(
                    f"unknowns must be {self.n_unknowns} distinct names of "
                    f"{', '.join(UNKNOWN_ORDER)}; got {', '.join(map(str, chosen))}"
                )
            object.__setattr__(self, "unknowns", chosen)
        else:
            object.__setattr__(self, "unknowns", unknown_set(self.n_unknowns))
        w0, w1 = (float(w) for w in self.window)
        if not 0 <= w0 < w1 <= self.length:
            raise ValueError(f"window must satisfy 0 <= start < stop <= length, got {self.window}")
        object.__setattr__(self, "window", (w0, w1))
        from roadbench.scenarios.world import WORLDS

        if self.world not in WORLDS:
            raise ValueError(f"unknown world version {self.world!r}; known: "
                             f"{', '.join(map(str, WORLDS))}")
        object.__setattr__(self, "world", int(self.world))
        chans = tuple(self.channels)
        if self.world != 1:
            if self.vehicle == "nominal":
                object.__setattr__(self, "vehicle", "paper")
            if self.vehicle not in FLEET and not str(self.vehicle).endswith(".toml"):
                raise ValueError(f"unknown vehicle {self.vehicle!r}; known: {', '.join(FLEET)} "
                                 "(or a .toml file)")
            grade = sensor_grade(self.sensor)  # unknown names, bad rates raise here
            grade.decimation(1.0 / self.dt)
            if chans == DEFAULT_CHANNELS:
                chans = tuple(c for c in DEFAULT_CHANNELS if c in grade.channels)
            missing = [c for c in chans if c not in grade.channels]
            if missing:
                raise ValueError(f"sensor grade {self.sensor!r} has no channel(s) "
                                 f"{', '.join(missing)}")
        elif self.sensor != "ideal":
            raise ValueError("the paper's world (world 1) has only the ideal sensor; "
                             f"got sensor {self.sensor!r} (use a w2- id)")
        bad = [c for c in chans if c not in CHANNELS]
        if bad or not chans:
            raise ValueError(f"unknown channel(s) {bad}; known: {', '.join(CHANNELS)}")
        object.__setattr__(self, "channels", chans)
        if not 0 < self.tol < 1:
            raise ValueError(f"tol must be in (0, 1), got {self.tol}")

    # ------------------------------------------------------------------ ids
    @property
    def id(self) -> str:
        """The stable id ``{class}-v{speed}-n{noise}-u{unknowns}-s{seed}`` (world 1) or
        ``w2-{class}-v{speed}-n{noise}-u{unknowns}-{vehicle}-{sensor}-s{seed}``."""
        core = (f"{self.road_class}-v{_num(self.speed)}-n{_num(self.noise_pct)}"
                f"-u{self.n_unknowns}")
        if self.world == 1:
            return f"{core}-s{self.seed}"
        vehicle = self.vehicle if self.vehicle in FLEET else "custom"
        return f"w{self.world}-{core}-{vehicle}-{self.sensor}-s{self.seed}"

    @property
    def grade(self) -> SensorGrade:
        """The sensor grade of the scenario (world 1: the ideal sensor)."""
        return sensor_grade(self.sensor)

    def __str__(self) -> str:
        return self.id

    @classmethod
    def parse(cls, text: str, **config) -> Scenario:
        """A scenario from its id (configuration fields as keyword arguments).

        Raises ``ValueError`` naming what is wrong with a malformed id.
        """
        if not isinstance(text, str):
            raise ValueError(f"a scenario id is a string, got {type(text).__name__}")
        text = text.strip()
        if text.startswith("w"):
            m = _ID_W.match(text)
            if not m:
                raise ValueError(
                    f"malformed scenario id {text!r}: expected w2-{{class A-H}}-v{{speed m/s}}-"
                    "n{noise %}-u{unknowns}-{vehicle}-{sensor}-s{seed}, "
                    "e.g. w2-B-v15-n5-u8-car-mems-s0"
                )
            speed = float(m["v"])
            if speed <= 0:
                raise ValueError(f"malformed scenario id {text!r}: speed must be positive")
            config.setdefault("vehicle", m["veh"])
            if config["vehicle"] != m["veh"] and m["veh"] != "custom":
                raise ValueError(f"scenario id {text!r} names vehicle {m['veh']!r}, "
                                 f"the configuration {config['vehicle']!r}")
            if m["veh"] == "custom" and config["vehicle"] == "custom":
                raise ValueError(f"scenario id {text!r}: a custom vehicle needs --vehicle FILE")
            return cls(m["cls"], speed, float(m["n"]), int(m["u"]), int(m["s"]),
                       world=int(m["w"]), sensor=m["sen"], **config)
        m = _ID.match(text)
        if not m:
            raise ValueError(
                f"malformed scenario id {text!r}: expected "
                "{class A-H}-v{speed m/s}-n{noise %}-u{unknowns}-s{seed}, e.g. A-v15-n10-u8-s0"
            )
        speed = float(m["v"])
        if speed <= 0:
            raise ValueError(f"malformed scenario id {text!r}: speed must be positive")
        return cls(m["cls"], speed, float(m["n"]), int(m["u"]), int(m["s"]), **config)

    @classmethod
    def coerce(cls, value: Scenario | str) -> Scenario:
        """A scenario from a scenario or an id."""
        return value if isinstance(value, Scenario) else cls.parse(value)

    # ------------------------------------------------------------------ vehicles
    def nominal_vehicle(self) -> HalfCar:
        """The vehicle the estimator is told about (nominal preset or the TOML file)."""
        if self.vehicle == "nominal":
            return HalfCar.nominal()
        if self.vehicle in FLEET:
            return fleet_vehicle(self.vehicle)
        return HalfCar.from_toml(self.vehicle)

    def streams(self) -> dict[str, np.random.Generator]:
        """Independent generators ``road``, ``wear``, ``noise``, ``prior`` from the seed
        (or, in a hidden run, from the key-derived :attr:`entropy`).

        World 2 adds ``sensor`` (the offsets) and derives every stream from the root and
        a 128-bit digest of the whole id (:meth:`stream_entropy`): two scenarios that
        differ in any field are independent draws (road, wear, noise, offsets, prior),
        exactly as in a hidden run, where each id gets its own key-derived root. A suite
        of n scenarios thus samples n roads, and a hidden run the same distribution."""
        if self.world == 1:
            root = self.seed if self.entropy is None else self.entropy
            names = ("road", "wear", "noise", "prior")
            children = np.random.SeedSequence(root).spawn(len(names))
            return {n: np.random.default_rng(c) for n, c in zip(names, children, strict=True)}
        return {n: np.random.default_rng(np.random.SeedSequence(e))
                for n, e in self.stream_entropy().items()}

    def stream_entropy(self) -> dict[str, list[int]]:
        """World 2: the ``SeedSequence`` entropy of each stream of :meth:`streams` (a
        content key: the drive cache records the road's)."""
        if self.world == 1:
            raise ValueError("world-1 streams are spawned from the seed alone")
        root = self.seed if self.entropy is None else self.entropy
        sid = int.from_bytes(hashlib.sha256(self.id.encode()).digest()[:16], "big")
        names = ("road", "wear", "noise", "prior", "sensor")
        return {n: [root, _W2_TAG, self.world, k, sid] for k, n in enumerate(names)}

    @property
    def hidden(self) -> bool:
        """True for a secret-keyed scenario (:meth:`keyed`)."""
        return self.entropy is not None

    def keyed(self, key: SecretKey, nonce: bytes = b"") -> Scenario:
        """The same scenario in the hidden world of ``key``: every random stream from
        ``key.scenario_entropy(self.id)``, the task named ``key.task_id(self.id, nonce)``
        (the run's nonce changes the name only, never the drive)."""
        return dataclasses.replace(self, entropy=key.scenario_entropy(self.id),
                                   task_name=key.task_id(self.id, nonce))

    def wear_factors(self) -> dict[str, float]:
        """True / nominal for every parameter: U(0.8, 1.2) for unknowns, exactly 1 otherwise.

        The draws for all parameters come in a fixed order from the ``wear`` stream, so a
        parameter's factor does not depend on how many others are unknown.
        """
        draws = self.streams()["wear"].uniform(*WEAR_RANGE, size=len(UNKNOWN_ORDER))
        factor = dict(zip(UNKNOWN_ORDER, draws, strict=True))
        return {p: (float(factor[p]) if p in self.unknowns else 1.0) for p in PARAMETER_NAMES}

    def true_vehicle(self) -> HalfCar:
        """The worn vehicle that is actually driven (hidden from estimators)."""
        nominal = self.nominal_vehicle()
        f = self.wear_factors()
        return HalfCar.from_dict({p: getattr(nominal, p) * f[p] for p in PARAMETER_NAMES})

    def bounds(self) -> dict[str, tuple[float, float]]:
        """Search bounds of each unknown: [0.6, 1.4] × nominal."""
        nominal = self.nominal_vehicle()
        lo, hi = BOUNDS_RANGE
        return {p: (getattr(nominal, p) * lo, getattr(nominal, p) * hi) for p in self.unknowns}
