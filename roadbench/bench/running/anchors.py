"""The score's two anchors: 0 = the naive ``mve-nominal``, 100 = the ``oracle`` (world 2:
the minimum-variance smoother of the true model, computed by the runner) where the rows
have it, else the ``reference`` (the MVE with the true vehicle; the paper's world, where
there is no oracle row). :func:`upper_anchor` chooses, from the rows.

:func:`anchor_problems` says, from the result rows alone, why a score cannot be computed.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

__all__ = ["LOWER", "UPPER", "ORACLE", "UPPER_NAMES", "UPPER_DESCRIPTIONS", "upper_anchor",
           "with_anchors", "anchor_problems"]

#: Score 0: the MVE with the nominal (unworn) vehicle, a plugin estimator.
LOWER = "mve-nominal"
#: Score 100 where there is no oracle row: the runner's MVE with the true vehicle.
UPPER = "reference"
#: Score 100 where the rows have it (world 2): the runner's smoother of the true model.
ORACLE = "oracle"
#: The runner's own rows, never ranked.
UPPER_NAMES = (UPPER, ORACLE)

#: What each upper anchor is, for the pages.
UPPER_DESCRIPTIONS = {
    UPPER: "the MVE with the true vehicle",
    ORACLE: "the minimum-variance smoother of the true vehicle, pavement, road spectrum "
            "and noise",
}


def upper_anchor(df: pd.DataFrame) -> str:
    """The anchor of score 100 for the rows ``df``: :data:`ORACLE` when some oracle row
    succeeded, else :data:`UPPER`."""
    if len(df) and "estimator" in df and "status" in df:
        if ((df["estimator"] == ORACLE) & (df["status"] == "ok")).any():
            return ORACLE
    return UPPER


def with_anchors(estimators: Sequence[str]) -> list[str]:
    """``estimators`` plus the lower anchor when it is registered and not already there
    (the upper anchor is the runner's own row). Returns a new list."""
    from roadbench.bench.running.plugins import UnknownEstimatorError, get_estimator

    names = list(estimators)
    if LOWER not in names:
        try:
            get_estimator(LOWER)
        except UnknownEstimatorError:
            return names  # the page says why the score is blank
        names.append(LOWER)
    return names


def anchor_problems(df: pd.DataFrame, lower: str = LOWER, upper: str | None = None
                    ) -> list[str]:
    """Why the score cannot be computed from the rows ``df`` (empty if it can): an anchor
    with no rows, no ``ok`` row, or anchors whose median nRMSE do not order (the lower
    anchor not worse than the upper). Returns one sentence per problem."""
    upper = upper_anchor(df) if upper is None else upper
    problems = []
    medians = {}
    for name, role, hint in ((lower, "0", f"run it with --estimator {lower}"),
                             (upper, "100", "run without --no-reference")):
        rows = df[df["estimator"] == name] if "estimator" in df else df.iloc[:0]
        if rows.empty:
            problems.append(f"score blank: the anchor of score {role}, `{name}`, has no rows in "
                            f"these results ({hint})")
            continue
        ok = pd.to_numeric(rows.loc[rows["status"] == "ok", "nrmse"], errors="coerce")
        ok = ok[np.isfinite(ok)]
        if ok.empty:
            problems.append(f"score blank: the anchor of score {role}, `{name}`, has no "
                            f"successful row ({len(rows)} failed)")
            continue
        medians[name] = float(ok.median())
    if len(medians) == 2 and medians[lower] <= medians[upper]:
        problems.append(f"score blank: the anchors do not order (median nRMSE of `{lower}` "
                        f"{medians[lower]:.4g} is not above `{upper}`'s {medians[upper]:.4g})")
    return problems
