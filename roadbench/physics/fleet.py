"""World 2's fleet: named half-car parameter sets, kept exactly as they are for ``w2-`` ids.

What is and is not verified. ``paper`` is the paper's 17.7 t vehicle
(``HalfCar.nominal()``, checked against the paper in paper/NOTES.md). ``car``, ``suv`` and
``truck`` were typed from memory, not copied from the works their ``source`` names, and
none of those citations has been confirmed: a search of public material found that the
``car`` citation is wrong (Sun, Gao & Kaynak 2011 is a quarter-car paper) and its numbers
only in an uncited student repository; the ``suv`` numbers only in uncited scripts (one
with 140.14 kg, not 140.4); the ``truck``'s body mass, pitch inertia and 5.5 m axle spacing
nowhere. Their numbers are not changed (every ``w2-`` id keeps its meaning); do not cite
them as the named papers'. World 3 (:mod:`roadbench.physics.fleet_w3`) has a fleet whose
every number comes from a source a reader can open.

Each entry is a :class:`~roadbench.physics.vehicle.HalfCar` (SI units); ``suv`` halves the
body mass and pitch inertia of a full-vehicle set and keeps its per-axle values as given.
"""

from __future__ import annotations

from dataclasses import dataclass

from roadbench.physics.vehicle import HalfCar

__all__ = ["FleetVehicle", "FLEET", "fleet_vehicle", "fleet_names"]


@dataclass(frozen=True)
class FleetVehicle:
    """A named vehicle of the fleet: ``kind`` (car, SUV, truck...), the parameters and
    the published ``source`` (author, year, title, table) they come from, and a ``note``
    saying what of it has been verified (for car, suv and truck: not the citations)."""

    name: str
    kind: str
    vehicle: HalfCar
    source: str
    note: str = ""


def _half(full_body_mass: float, full_pitch_inertia: float, **per_axle: float) -> HalfCar:
    """A half car from a two-track vehicle: half the body mass and pitch inertia."""
    return HalfCar(Mv=full_body_mass / 2.0, Iv=full_pitch_inertia / 2.0, **per_axle)


FLEET: dict[str, FleetVehicle] = {
    "paper": FleetVehicle(
        "paper", "heavy two-axle vehicle (17.7 t)", HalfCar.nominal(),
        "Wu & Law (2011) as used in the paper's Table 3, with docs/paper-notes.md's corrections",
    ),
    "car": FleetVehicle(
        "car", "passenger car (half car)",
        HalfCar(Mv=690.0, Iv=1222.0, m1=40.0, m2=45.0, ks1=18000.0, cs1=1000.0,
                ks2=22000.0, cs2=1000.0, kt1=200000.0, kt2=200000.0, a1=1.3, a2=1.5),
        "Sun, Gao & Kaynak (2011), Finite frequency H-infinity control for vehicle active "
        "suspension systems, IEEE Trans. Control Systems Technology 19(2) 416-422, "
        "half-car parameter table (a half car as published: no halving) "
        "[citation WRONG (a quarter-car paper), numbers UNVERIFIED, see note]",
        note="unverified: typed from memory; the attribution to Sun, Gao & Kaynak (2011) is "
             "wrong (that paper is about a quarter car); the set (690 kg, 1222 kg m^2, "
             "40/45 kg, 18/22 kN/m, 200 kN/m, 1.3/1.5 m) appears in public material only in "
             "an uncited student repository",
    ),
    "suv": FleetVehicle(
        "suv", "sport utility vehicle / heavy sedan, solid rear axle",
        _half(1794.4, 3443.05, m1=87.15, m2=140.4, ks1=66824.2, cs1=1190.0,
              ks2=18615.0, cs2=1000.0, kt1=101115.0, kt2=101115.0, a1=1.271, a2=1.713),
        "Ikenaga, Lewis, Campos & Davis (2000), Active suspension control of ground "
        "vehicle based on a full-vehicle model, Proc. American Control Conference, "
        "Table 1 (full vehicle; body mass and pitch inertia halved here) "
        "[citation UNVERIFIED; numbers corroborated by one uncited transcription, see note]",
        note="its heavy rear axle on a soft tyre hops at 4.7 Hz, below the usual 8-15 Hz. "
             "Verification (branch `fleet`): the set exists as a set in public code, an uncited "
             "MATLAB half-car script that rounds it (1794 kg, 3443 kg m^2, 87/140 kg, "
             "66824/18615 N/m, 1190/1000 N s/m, 101115 N/m, a = 1.271 m) but gives "
             "b = 1.716 m (here 1.713) and halves the body and wheel masses but not the "
             "inertia, so neither b nor whether 87.15/140.4 kg are per-wheel or per-axle "
             "is settled. No source was found that ties the set to Ikenaga et al. (2000), "
             "and no copy of that paper's Table 1 was found: the citation is unverified",
    ),
    "truck": FleetVehicle(
        "truck", "two-axle rigid truck",
        HalfCar(Mv=16200.0, Iv=93000.0, m1=700.0, m2=1100.0, ks1=4.0e5, cs1=1.0e4,
                ks2=1.0e6, cs2=1.0e4, kt1=1.75e6, kt2=3.5e6, a1=3.67, a2=1.83),
        "Harris, OBrien & Gonzalez (2007), Reduction of bridge dynamic amplification "
        "through adjustment of vehicle suspension damping, J. Sound and Vibration 302 "
        "471-485, two-axle truck table (axle spacing 5.5 m) "
        "[citation and numbers UNVERIFIED, see note]",
        note="the split of the 5.5 m axle spacing into a1, a2 (2:1, rear axle carrying "
             "two thirds of the body) is roadbench's. Verification (branch `fleet`): no copy of "
             "the cited table was found, and 16200 kg, 93000 kg m^2, 1100 kg and "
             "1.0e6 N/m were not found in public code. Only the family is typical of "
             "such bridge-interaction trucks: public VBI inputs by D. Cantero use 700 kg "
             "axles, 4e5 N/m and 1e4 N s/m suspensions and 1.75e6/3.5e6 N/m steer/drive "
             "tyres, but they cite no paper. Unverified",
    ),
}


def fleet_names() -> tuple[str, ...]:
    """Names of the fleet's vehicles, in a fixed order."""
    return tuple(FLEET)


def fleet_vehicle(name: str) -> HalfCar:
    """The nominal :class:`HalfCar` of fleet vehicle ``name``; ``ValueError`` naming the
    known vehicles otherwise."""
    if name not in FLEET:
        raise ValueError(f"unknown vehicle {name!r}; known: {', '.join(FLEET)}")
    return FLEET[name].vehicle
