"""What an estimator needs of a scenario, checked before any drive is simulated.

An estimator declares its needs with the class attribute ``requires``, a
:class:`Requirements`: the measured ``channels`` it reads, the sensor grades it handles
(``sensors``; empty: any) and the sizes of the unknown-parameter sets it handles
(``unknowns``; empty: any). The check reads only the scenario's declared fields (its
channels, sensor grade and unknown set), never plugin code and never a simulated drive.

``roadbench run`` does not run an estimator on a scenario it cannot use: it writes a
``not applicable`` row (the reason in ``error``), says so in one line per estimator, and
simulates no drive that no requested estimator can use. The leaderboard leaves those rows
out of every figure (they are not failures) and says, once per estimator, where it was
not applicable."""

from __future__ import annotations

import re
import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # `roadbench list` and the estimator contract stay light
    import pandas as pd

__all__ = ["NOT_APPLICABLE", "Requirements", "requirements_of", "unmet",
           "skip_not_applicable", "split_not_applicable"]

#: The ``status`` of a row an estimator was not run on: it cannot use the scenario.
NOT_APPLICABLE = "not applicable"


@dataclass(frozen=True)
class Requirements:
    """What an estimator needs of a scenario (:class:`~roadbench.bench.running.estimator.Estimator`
    ``requires``): ``channels`` it reads (each must be measured), the sensor-grade names
    it handles (``sensors``, e.g. ``("ideal", "lab")``; a rate suffix such as ``mems250``
    counts as its grade; empty: any) and the unknown-set sizes it handles (``unknowns``,
    e.g. ``(0, 5, 8)``; empty: any)."""

    channels: tuple[str, ...] = ()
    sensors: tuple[str, ...] = ()
    unknowns: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        for field, values in (("channels", self.channels), ("sensors", self.sensors),
                              ("unknowns", self.unknowns)):
            if isinstance(values, str | int):
                raise TypeError(f"Requirements.{field} must be a tuple, got {values!r}")
            object.__setattr__(self, field, tuple(values))
        object.__setattr__(self, "unknowns", tuple(int(n) for n in self.unknowns))
        if not (self.channels or self.sensors):
            return
        from roadbench.physics.grades import SENSOR_GRADES
        from roadbench.physics.vehicle import CHANNELS

        bad = [c for c in self.channels if c not in CHANNELS]
        if bad:
            raise ValueError(f"unknown channel(s) {', '.join(map(str, bad))}; known: "
                             f"{', '.join(CHANNELS)}")
        bad = [g for g in self.sensors if g not in SENSOR_GRADES]
        if bad:
            raise ValueError(f"unknown sensor grade(s) {', '.join(map(str, bad))}; known: "
                             f"{', '.join(SENSOR_GRADES)}")

    def unmet(self, scenario: Any) -> str | None:
        """Why a scenario does not meet these requirements (one phrase), or None."""
        grade = re.match(r"[a-z]*", str(scenario.sensor))[0]
        missing = [c for c in self.channels if c not in scenario.channels]
        if missing:
            return (f"needs {', '.join(missing)}, which sensor grade {grade} does not "
                    "measure" if scenario.world != 1 else
                    f"needs {', '.join(missing)}, which the scenario does not measure")
        if self.sensors and grade not in self.sensors:
            return f"handles sensor grade {', '.join(self.sensors)} only, not {grade}"
        if self.unknowns and scenario.n_unknowns not in self.unknowns:
            return (f"handles {', '.join(map(str, self.unknowns))} unknowns only, not "
                    f"{scenario.n_unknowns}")
        return None


def requirements_of(cls: type) -> Requirements:
    """An estimator class's declared :class:`Requirements` (none declared: it can use any
    scenario). A ``requires`` that is not a :class:`Requirements` is a ``TypeError``."""
    req = getattr(cls, "requires", None)
    if req is None:
        return Requirements()
    if not isinstance(req, Requirements):
        raise TypeError(f"{getattr(cls, 'name', cls)}: requires must be a "
                        f"roadbench.Requirements, got {type(req).__name__}")
    return req


def unmet(cls: type, scenario: Any) -> str | None:
    """Why the estimator class ``cls`` cannot use ``scenario``, or None if it can."""
    return requirements_of(cls).unmet(scenario)


#: The runner's own anchors that need channels: the reference is the MVE with the true
#: vehicle (measurement set I); the oracle uses the truth only.
_ANCHOR_NEEDS = {"reference": Requirements(channels=("acc_body", "acc_pitch", "acc_front",
                                                     "acc_rear", "disp_front", "disp_rear"))}


def skip_not_applicable(
    classes: Mapping[str, type],
    scenarios: Sequence[Any],
    anchors: Iterable[str],
    base_row: Callable[[Any, str, str], dict[str, Any]],
    versions: Mapping[str, str],
    store: Any,
    report: bool = True,
) -> set[tuple[Any, str]]:
    """The (scenario, estimator) pairs a run must not start, before any drive is
    simulated: every estimator of ``classes`` (name → class) on every scenario it cannot
    use, and the ``anchors`` (reference, oracle) on a scenario none of them can use (or,
    for the reference, that lacks its channels). Each skipped competitor gets a
    ``not applicable`` row in ``store`` (from ``base_row(scenario, name, version)``; not
    rewritten when the latest row of its key already is one) and, with ``report``, one
    line per estimator on stderr."""
    from roadbench.bench.running.store import row_key

    latest = store.latest()
    skip: set[tuple[Any, str]] = set()
    reasons: dict[str, dict[str, int]] = {}
    for s in scenarios:
        usable = 0
        for name, cls in classes.items():
            why = unmet(cls, s)
            if why is None:
                usable += 1
                continue
            skip.add((s, name))
            reasons.setdefault(name, {}).setdefault(why, 0)
            reasons[name][why] += 1
            row = base_row(s, name, versions[name])
            row.update(status=NOT_APPLICABLE, error=why, wall_s=float("nan"),
                       cpu_s=float("nan"))
            old = latest.get(row_key(row))
            if not (old and old.get("status") == NOT_APPLICABLE and old.get("error") == why):
                store.append(row)
        for name in anchors:
            need = _ANCHOR_NEEDS.get(name)
            if (classes and not usable) or (need is not None and need.unmet(s)):
                skip.add((s, name))
    if report:
        for name, whys in reasons.items():
            n = sum(whys.values())
            detail = "; ".join(f"{why} ({k})" if len(whys) > 1 else why
                               for why, k in whys.items())
            print(f"roadbench run: {name}: not applicable on {n} of {len(scenarios)} "
                  f"scenario(s), skipped before simulating: {detail}", file=sys.stderr,
                  flush=True)
    return skip


def split_not_applicable(df: pd.DataFrame) -> tuple[pd.DataFrame, list[str]]:
    """The rows ``df`` without the ``not applicable`` ones, and one note per estimator
    that has some (how many, and why)."""
    if df.empty or "status" not in df.columns:
        return df, []
    na = df["status"] == NOT_APPLICABLE
    notes = []
    for name, g in df[na].groupby("estimator", sort=True):
        whys = g["error"].fillna("").astype(str).value_counts()
        detail = "; ".join(f"{why} ({k})" if len(whys) > 1 else why
                           for why, k in whys.items())
        notes.append(f"not applicable (not run, not failed): {name} on "
                     f"{g['scenario'].nunique()} scenario(s): {detail}")
    return df[~na].reset_index(drop=True), notes
