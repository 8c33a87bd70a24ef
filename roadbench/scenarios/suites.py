"""Scenario suites. World 3 (:mod:`roadbench.scenarios.world`): ``quick-w3``,
``standard-w3``, ``real`` (measured profiles). World 2: ``quick``, ``standard`` (the
suites of the committed ``leaderboard/`` and CI's baseline). The paper's world:
``quick-v1``, ``standard-v1`` and ``paper``."""

from __future__ import annotations

import itertools

from roadbench.scenarios.scenario import Scenario

__all__ = ["suite", "SUITES", "suite_ids", "describe_suites"]


def _quick_v1() -> list[str]:
    # classes A-C, speeds 5-25 m/s, noise 0-10 %, both unknown sets: 5 scenarios
    return [
        "A-v15-n10-u8-s0",
        "A-v15-n0-u5-s0",
        "B-v5-n10-u8-s1",
        "C-v25-n5-u5-s0",
        "B-v15-n5-u8-s0",
    ]


def _standard_v1() -> list[str]:
    ids = []
    for noise, speed, cls, unk, seed in itertools.product(
        (0, 5, 10), (5, 15, 25), ("A", "B", "C"), (5, 8), (0, 1)
    ):
        ids.append(f"{cls}-v{speed}-n{noise}-u{unk}-s{seed}")
    return ids


#: World-2 standard grid (docs/world.md): each axis chosen to carry information. The
#: sensor axis has the grades with displacement channels, which the paper's MVE needs:
#: on ``phone`` (accelerations only) every MVE-based built-in fails by design, so a third
#: of the suite would rank nothing but that (any id can still name ``phone``). Every
#: world-2 scenario is its own road, worn vehicle and noise, so the 384 scenarios are 384
#: independent draws. Four seeds per condition: with two (192 draws) the medians of the
#: estimators whose nRMSE spreads widest still moved by 10-15 % from one draw of the
#: roads to another (hidden against public, README "Results"); four halve that variance.
STANDARD_V2_AXES: dict[str, tuple] = {
    "noise_pct": (0, 5),
    "speed": (10, 25),
    "road_class": ("A", "C"),
    "vehicle": ("paper", "car", "suv", "truck"),
    "sensor": ("ideal", "lab", "mems"),
    "seed": (0, 1, 2, 3),
}


def _standard() -> list[str]:
    ax = STANDARD_V2_AXES
    return [
        f"w2-{cls}-v{speed}-n{noise}-u8-{veh}-{sen}-s{seed}"
        for noise, speed, cls, veh, sen, seed in itertools.product(
            ax["noise_pct"], ax["speed"], ax["road_class"], ax["vehicle"], ax["sensor"],
            ax["seed"])
    ]


def _quick() -> list[str]:
    # world 2: every vehicle, every grade, both classes, once
    return [
        "w2-A-v25-n5-u8-car-mems-s0",
        "w2-C-v10-n0-u8-truck-lab-s0",
        "w2-A-v10-n5-u8-paper-ideal-s0",
        "w2-C-v25-n0-u8-suv-mems-s0",
        "w2-A-v25-n5-u8-truck-ideal-s0",
    ]


#: World-3 standard grid (docs/world.md): every vehicle of world 3's fleet and every
#: sensor grade, ``phone`` included (accelerations only: the MVE-based built-ins fail on
#: it, an accelerometer-only estimator is ranked there). Two seeds per condition: 320
#: scenarios, each its own road; sized for about ten estimators within an hour on two
#: cores (docs/world.md, "World 3").
STANDARD_W3_AXES: dict[str, tuple] = {
    "noise_pct": (0, 5),
    "speed": (10, 25),
    "road_class": ("A", "C"),
    "vehicle": ("paper", "escort", "bmw320i", "vanagon", "vbitruck"),
    "sensor": ("ideal", "lab", "mems", "phone"),
    "seed": (0, 1),
}


def _standard_w3() -> list[str]:
    ax = STANDARD_W3_AXES
    return [
        f"w3-{cls}-v{speed}-n{noise}-u8-{veh}-{sen}-s{seed}"
        for noise, speed, cls, veh, sen, seed in itertools.product(
            ax["noise_pct"], ax["speed"], ax["road_class"], ax["vehicle"], ax["sensor"],
            ax["seed"])
    ]


def _quick_w3() -> list[str]:
    # world 3: every vehicle, every grade (phone twice), both classes and speeds, once
    return [
        "w3-A-v10-n5-u8-escort-mems-s0",
        "w3-C-v25-n0-u8-bmw320i-lab-s0",
        "w3-A-v25-n5-u8-vanagon-phone-s0",
        "w3-C-v10-n5-u8-vbitruck-ideal-s0",
        "w3-A-v10-n0-u8-paper-phone-s0",
        "w3-C-v25-n5-u8-escort-ideal-s0",
    ]


#: World-3 ``real`` grid: every measured profile shipped (``roadbench.physics.measured``:
#: long surveyed roads, a segment per seed, and surface patches laid in a flat road),
#: every vehicle, the two speeds, an instrumented (``mems``) and a ``phone`` grade, 5 %.
REAL_W3_AXES: dict[str, tuple] = {
    "noise_pct": (5,),
    "speed": (10, 25),
    "vehicle": ("paper", "escort", "bmw320i", "vanagon", "vbitruck"),
    "sensor": ("mems", "phone"),
    "seed": (0, 1),
}


def _real() -> list[str]:
    from roadbench.scenarios.scenario import measured_road_names

    ax = REAL_W3_AXES
    return [
        f"w3-{road}-v{speed}-n{noise}-u8-{veh}-{sen}-s{seed}"
        for road, noise, speed, veh, sen, seed in itertools.product(
            measured_road_names(), ax["noise_pct"], ax["speed"], ax["vehicle"], ax["sensor"],
            ax["seed"])
    ]


def _paper() -> list[str]:
    seeds = range(5)
    ids = []
    ids += [f"A-v15-n10-u0-s{s}" for s in seeds]  # Table 4: known vehicle, MVE only
    ids += [f"A-v15-n0-u5-s{s}" for s in seeds]  # Table 5 (first column): J1, no noise
    ids += [f"A-v15-n10-u5-s{s}" for s in seeds]  # Table 6: J1, 10 % noise
    ids += [f"A-v15-n{n}-u8-s{s}" for n in (0, 10) for s in seeds]  # Table 7: J2
    ids += [f"{c}-v5-n10-u8-s{s}" for c in "ABC" for s in seeds]  # Table 8, Fig. 10
    ids += [f"A-v{v}-n10-u8-s{s}" for v in (5, 10, 20, 25) for s in seeds]  # Figs. 11-12
    return list(dict.fromkeys(ids))


SUITES = {
    "quick": (_quick, "world 2: 5 scenarios over the fleet, the sensor grades, classes A/C"),
    "standard": (_standard, "world 2: noise {0,5} % x speed {10,25} m/s x class {A,C} x "
                 "vehicle {paper,car,suv,truck} x sensor {ideal,lab,mems} x seeds {0,1,2,3}, u8: "
                 "384 scenarios, each its own road"),
    "quick-v1": (_quick_v1, "the paper's world: 5 scenarios over classes A-C, 5-25 m/s, "
                 "0-10 % noise, u5/u8 (CI baseline)"),
    "standard-v1": (_standard_v1, "the paper's world: noise {0,5,10} % x speed {5,15,25} m/s "
                    "x class {A,B,C} x unknowns {u5,u8} x seeds {0,1}: 108 scenarios "
                    "(the paper world's board)"),
    "paper": (_paper, "the cases of the paper's Tables 4-8 and Figs. 10-12, 5 seeds each"),
    "quick-w3": (_quick_w3, "world 3: 6 scenarios over its fleet, every sensor grade "
                 "(phone included), classes A/C, 10/25 m/s"),
    "standard-w3": (_standard_w3, "world 3: noise {0,5} % x speed {10,25} m/s x class {A,C} x "
                    "vehicle {paper,escort,bmw320i,vanagon,vbitruck} x sensor "
                    "{ideal,lab,mems,phone} x seeds {0,1}, u8: 320 scenarios, each its own road"),
    "real": (_real, "world 3 on measured profiles: every shipped profile x speed {10,25} m/s x "
             "vehicle {paper,escort,bmw320i,vanagon,vbitruck} x sensor {mems,phone} x "
             "seeds {0,1} (a long road's segment), 5 %, u8"),
}

#: The standard suite of each world (a board too small to rank points to its world's).
STANDARD_SUITES = {1: "standard-v1", 2: "standard", 3: "standard-w3"}


def suite_ids(name: str) -> list[str]:
    """Scenario ids of a suite, in a fixed order."""
    if name not in SUITES:
        raise ValueError(f"unknown suite {name!r}; known: {', '.join(SUITES)}")
    return SUITES[name][0]()


def suite(name: str) -> list[Scenario]:
    """The scenarios of a suite (``quick-w3``, ``standard-w3``, ``quick``, ``standard``,
    ``quick-v1``, ``standard-v1``, ``paper``)."""
    return [Scenario.parse(i) for i in suite_ids(name)]


def describe_suites() -> dict[str, str]:
    """``{name: one-line description}`` of every suite."""
    return {name: desc for name, (_, desc) in SUITES.items()}
