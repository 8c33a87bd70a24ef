"""World 3's fleet: every number from a source a reader can open.

- ``escort``, ``bmw320i``, ``vanagon``: the Ford Escort, BMW 320i and VW Vanagon parameter
  sets of the installable package ``commonroad-vehicle-models`` (``pip install
  commonroad-vehicle-models``; ``vehiclemodels/parameters/parameters_vehicle{1,2,3}.yaml``,
  from the US DOT vehicle dynamics data; Althoff & Würsching, "CommonRoad: Vehicle
  Models", 2020, Table 6), mapped to the pitch-plane half car by
  :func:`half_car_from_commonroad`.
- ``vbitruck``: the two-axle example vehicle of VBI-2D (D. Cantero, GPL-3.0),
  github.com/DanielCanteroNTNU/VBI-2D, ``E01_Example.m`` lines 48-55 at commit
  1d36c83c664d71dadaa2fd116142be25e74cc32c (model ``Vehicle_2``, whose equations,
  ``Vehicle_equations/Vehicle_2.m``, are this half car's: one body, two axles, per-axle
  springs, dampers and tyres). Only the numbers are used, no code.
- ``paper``: the paper's vehicle (``HalfCar.nominal()``, checked in paper/NOTES.md).

The mapping (:func:`half_car_from_commonroad`). roadbench's half car is the whole vehicle
seen in its pitch plane, both wheels of an axle lumped into one (as the paper's 17.7 t
vehicle and VBI-2D's ``Vehicle_2``). commonroad's multi-body model
(``vehiclemodels/vehicle_dynamics_mb.py``) has one sprung mass ``m_s`` with pitch inertia
``I_y_s``, one unsprung body per axle (``m_uf``, ``m_ur``: the whole axle, it rolls as one
body), one suspension spring and damper per *side* (``K_sf``, ``K_sdf`` front and
``K_sr``, ``K_sdr`` rear act at the left and at the right wheel: ``F_SLF`` and ``F_SRF``
each use ``K_sf``) and one vertical tyre spring per *tyre* (``K_zt``, all four).
So, per axle: ``Mv = m_s``, ``Iv = I_y_s``, ``m1 = m_uf``, ``m2 = m_ur``, ``ks1 = 2 K_sf``,
``cs1 = 2 K_sdf``, ``ks2 = 2 K_sr``, ``cs2 = 2 K_sdr``, ``kt1 = kt2 = 2 K_zt``, ``a1 = a``,
``a2 = b``. Left out: roll, the tyres' horizontal forces, the roll-axis joint (none of them
enters the pitch-plane vertical dynamics when both wheels of an axle see the same road).
``tests/test_fleet_w3.py`` checks that commonroad's own multi-body equations, linearised
at rest with the tyres' horizontal forces switched off, have exactly this half car's
``M⁻¹K`` and ``M⁻¹C`` (to 1e-10).

The values are frozen in :data:`COMMONROAD_SNAPSHOT` (the package's fields, printed from
the installed package by ``python -m roadbench.physics.fleet_w3``, never typed), so a
world-3 id means the same vehicle whatever version of the package is installed, and
roadbench runs without it; ``tests/test_fleet_w3.py`` (extra ``[world]``) checks the
snapshot against the installed package field by field, bit for bit.
"""

from __future__ import annotations

import functools

from roadbench.physics.vehicle import HalfCar

__all__ = [
    "COMMONROAD_FIELDS", "COMMONROAD_IDS", "COMMONROAD_SNAPSHOT", "COMMONROAD_VERSION",
    "VBI2D_TRUCK", "FLEET_W3_NAMES", "half_car_from_commonroad", "commonroad_parameters",
    "fleet_w3", "fleet_w3_vehicle",
]

#: The commonroad fields the half car uses (and ``m``, the total mass, for a check).
COMMONROAD_FIELDS: tuple[str, ...] = (
    "m", "m_s", "m_uf", "m_ur", "a", "b", "I_y_s", "K_sf", "K_sdf", "K_sr", "K_sdr", "K_zt",
)
#: World-3 name -> (commonroad ``vehicle_id``, the vehicle its parameter file names).
COMMONROAD_IDS: dict[str, tuple[int, str]] = {
    "escort": (1, "Ford Escort"),
    "bmw320i": (2, "BMW 320i"),
    "vanagon": (3, "VW Vanagon"),
}
#: The version of commonroad-vehicle-models the snapshot was printed from.
COMMONROAD_VERSION = "3.0.2"
#: ``setup_vehicle_parameters(vehicle_id)`` of commonroad-vehicle-models 3.0.2, the fields
#: of :data:`COMMONROAD_FIELDS` (SI: kg, m, kg m², N/m, N s/m), printed by
#: ``python -m roadbench.physics.fleet_w3``.
COMMONROAD_SNAPSHOT: dict[str, dict[str, float]] = {
    "escort": {"m": 1225.8878467253344, "m_s": 1094.542720290477, "m_uf": 65.67256321742863, "m_ur": 65.67256321742863, "a": 0.88392, "b": 1.50876, "I_y_s": 1342.2597688480864, "K_sf": 21898.332429625985, "K_sdf": 1459.3902937206362, "K_sr": 21898.332429625985, "K_sdr": 1459.3902937206362, "K_zt": 189785.5477234252},  # noqa: E501
    "bmw320i": {"m": 1093.2952334674046, "m_s": 965.7108098804363, "m_uf": 63.7921826056784, "m_ur": 63.7921826056784, "a": 1.1561957064, "b": 1.4227170936, "I_y_s": 1565.8178787125541, "K_sf": 24453.137879749014, "K_sdf": 1786.2441002440723, "K_sr": 19635.504745231297, "K_sdr": 1649.0833034887382, "K_zt": 158294.1398119115},  # noqa: E501
    "vanagon": {"m": 1478.8979637767998, "m_s": 1316.6086552490374, "m_uf": 81.14428941630796, "m_ur": 81.14428941630796, "a": 1.1507916024, "b": 1.3211363976000001, "I_y_s": 2204.322715845899, "K_sf": 33577.44305875984, "K_sdf": 2405.564099800005, "K_sr": 39125.020607598424, "K_sdr": 2769.727219182409, "K_zt": 212641.56722464017},  # noqa: E501
}

#: VBI-2D's two-axle example vehicle, E01_Example.m at commit
#: 1d36c83c664d71dadaa2fd116142be25e74cc32c, lines 48-55 (``Veh(1).Prop``): ``mBi = 10500``
#: (body mass, kg), ``IBi = 50000`` (kg m²), ``kSj = [1,1]*6e6`` (N/m), ``cSj = [1,1]*1e4``
#: (N s/m), ``mGj = [1,1]*900`` (axle masses, kg), ``kTk = [1,1]*1.75e6`` (N/m), ``cTk =
#: [1,1]*0`` (no tyre damping, as here), ``dj = [-2.5, 2.5]`` (axles to the centre of
#: gravity, m). Per axle, whole vehicle: no mapping.
VBI2D_TRUCK = HalfCar(Mv=10500.0, Iv=50000.0, m1=900.0, m2=900.0, ks1=6e6, cs1=1e4,
                      ks2=6e6, cs2=1e4, kt1=1.75e6, kt2=1.75e6, a1=2.5, a2=2.5)

#: World-3 vehicle names, in a fixed order (ids name one).
FLEET_W3_NAMES: tuple[str, ...] = ("paper", "escort", "bmw320i", "vanagon", "vbitruck")


def half_car_from_commonroad(p) -> HalfCar:
    """The pitch-plane half car (per axle, whole vehicle) of a commonroad parameter set
    ``p`` (attributes or a mapping with :data:`COMMONROAD_FIELDS`): per-side suspension
    and per-tyre vertical rates doubled, masses, inertia and distances as they are."""
    get = p.__getitem__ if isinstance(p, dict) else functools.partial(getattr, p)
    return HalfCar(
        Mv=get("m_s"), Iv=get("I_y_s"), m1=get("m_uf"), m2=get("m_ur"),
        ks1=2.0 * get("K_sf"), cs1=2.0 * get("K_sdf"),
        ks2=2.0 * get("K_sr"), cs2=2.0 * get("K_sdr"),
        kt1=2.0 * get("K_zt"), kt2=2.0 * get("K_zt"),
        a1=get("a"), a2=get("b"),
    )


def commonroad_parameters(name: str) -> dict[str, float]:
    """The :data:`COMMONROAD_FIELDS` of world-3 vehicle ``name`` from the *installed*
    commonroad-vehicle-models (``ImportError`` naming the extra if it is missing)."""
    try:
        from vehiclemodels.vehicle_parameters import setup_vehicle_parameters
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("commonroad-vehicle-models is not installed "
                          "(pip install 'roadbench[world]')") from exc
    p = setup_vehicle_parameters(vehicle_id=COMMONROAD_IDS[name][0])
    return {f: float(getattr(p, f)) for f in COMMONROAD_FIELDS}


@functools.cache
def fleet_w3() -> dict:
    """World 3's fleet: name -> :class:`~roadbench.physics.fleet.FleetVehicle`."""
    from roadbench.physics.fleet import FleetVehicle

    out = {"paper": FleetVehicle(
        "paper", "heavy two-axle vehicle (17.7 t)", HalfCar.nominal(),
        "Wu & Law (2011) as used in the paper's Table 3, with paper/NOTES.md's corrections")}
    for name, (vid, label) in COMMONROAD_IDS.items():
        out[name] = FleetVehicle(
            name, f"passenger vehicle ({label})",
            half_car_from_commonroad(COMMONROAD_SNAPSHOT[name]),
            f"commonroad-vehicle-models {COMMONROAD_VERSION}, "
            f"vehiclemodels/parameters/parameters_vehicle{vid}.yaml ({label}, US DOT vehicle "
            "dynamics data; Althoff & Wuersching 2020, Table 6); per-side suspension and "
            "per-tyre rates doubled to per axle (roadbench.physics.fleet_w3)",
            note="checked against the installed package by tests/test_fleet_w3.py")
    out["vbitruck"] = FleetVehicle(
        "vbitruck", "two-axle truck (VBI-2D example vehicle, 12.3 t)", VBI2D_TRUCK,
        "VBI-2D (D. Cantero), github.com/DanielCanteroNTNU/VBI-2D, E01_Example.m lines "
        "48-55 at commit 1d36c83c664d71dadaa2fd116142be25e74cc32c (Vehicle_2: per axle)",
        note="numbers quoted from the cited file and lines (tests/test_fleet_w3.py)")
    assert tuple(out) == FLEET_W3_NAMES
    return out


def fleet_w3_vehicle(name: str) -> HalfCar:
    """The nominal :class:`HalfCar` of world-3 vehicle ``name``; ``ValueError`` naming the
    known ones otherwise."""
    if name not in FLEET_W3_NAMES:
        raise ValueError(f"unknown world-3 vehicle {name!r}; known: {', '.join(FLEET_W3_NAMES)}")
    return fleet_w3()[name].vehicle


if __name__ == "__main__":  # print the snapshot from the installed package
    import importlib.metadata

    print("# commonroad-vehicle-models", importlib.metadata.version("commonroad-vehicle-models"))
    for _name in COMMONROAD_IDS:
        _p = commonroad_parameters(_name)
        print(f'    "{_name}": {{' + ", ".join(f'"{f}": {_p[f]!r}' for f in COMMONROAD_FIELDS)
              + "},")
