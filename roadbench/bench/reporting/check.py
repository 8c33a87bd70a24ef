"""``roadbench check``: a run compared with the committed baseline, pair by pair
(estimator, scenario); accuracy regressions fail it, timing is reported only."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

__all__ = ["CheckReport", "check"]


@dataclass
class CheckReport:
    """Outcome of :func:`check`: regressions (fail the check), estimators of the run with
    no baseline row (``new``: fail it unless allowed), notes (timing, versions)."""

    regressions: pd.DataFrame
    compared: int
    notes: list[str]
    new: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """No regression (new estimators are judged by the caller: ``--allow-new``)."""
        return self.regressions.empty

    def text(self) -> str:
        lines = [f"compared {self.compared} (estimator, scenario) pairs"]
        if self.ok:
            lines.append("no accuracy regression on the pairs compared")
        else:
            lines.append(f"{len(self.regressions)} regression(s):")
            lines.append(self.regressions.to_string(index=False))
        for name in self.new:
            lines.append(f"new: {name} has no row in the baseline (not compared)")
        lines += self.notes
        return "\n".join(lines)


def check(current: pd.DataFrame, baseline: pd.DataFrame, tolerance: float = 0.10,
          param_tolerance_pp: float = 1.0) -> CheckReport:
    """Compare a run with the committed baseline on the (estimator, scenario) pairs both
    contain. A regression: an ``ok`` baseline row that now failed; ``rmse_m`` above
    baseline × (1 + ``tolerance``); ``param_error_pct`` above baseline by more than
    ``max(param_tolerance_pp, tolerance × baseline)`` points. Timing is reported only.
    Estimators of ``current`` with no row at all in ``baseline`` are listed in ``new``."""
    from roadbench.bench.running.online import split_tracks

    current, baseline = split_tracks(current)[0], split_tracks(baseline)[0]  # offline only
    key = ["estimator", "scenario", "key_fingerprint"]  # hidden rows only meet hidden rows
    current, baseline = (d.assign(key_fingerprint=d.get("key_fingerprint", pd.Series(
        "", index=d.index)).astype(object).fillna("").astype(str)) for d in (current, baseline))
    merged = current.merge(baseline, on=key, suffixes=("", "_base"))
    regs = []
    notes: list[str] = []
    for _, r in merged.iterrows():
        if r["status_base"] != "ok":
            continue
        if r["status"] != "ok":
            regs.append({**{k: r[k] for k in key}, "metric": "status",
                         "baseline": "ok", "now": f"{r['status']}: {r['error']}"[:80]})
            continue
        b, n = float(r["rmse_m_base"]), float(r["rmse_m"])
        if n > b * (1 + tolerance) + 1e-12:
            regs.append({**{k: r[k] for k in key}, "metric": "rmse_m",
                         "baseline": f"{b:.4g}", "now": f"{n:.4g} (+{100 * (n / b - 1):.1f} %)"})
        pb, pn = float(r["param_error_pct_base"]), float(r["param_error_pct"])
        if np.isfinite(pb) and np.isfinite(pn) and pn > pb + max(param_tolerance_pp,
                                                                   tolerance * pb):
            regs.append({**{k: r[k] for k in key}, "metric": "param_error_pct",
                         "baseline": f"{pb:.3g}", "now": f"{pn:.3g}"})
    if len(merged):
        versions = merged[merged["version"].astype(str) != merged["version_base"].astype(str)]
        for name in sorted(versions["estimator"].unique()):
            notes.append(f"note: {name} version differs from the baseline's")
        w, wb = (pd.to_numeric(merged[c], errors="coerce") for c in ("wall_s", "wall_s_base"))
        for name, g in merged.assign(w=w, wb=wb).groupby("estimator"):
            if g["wb"].median() > 0:
                notes.append(f"timing (not gated): {name} median wall {g['w'].median():.3g} s"
                             f" vs baseline {g['wb'].median():.3g} s")
    regressions = pd.DataFrame(regs, columns=["estimator", "scenario", "metric", "baseline",
                                              "now"])
    new = sorted(set(current["estimator"].astype(str)) - set(baseline["estimator"].astype(str))
                 ) if len(current) else []
    return CheckReport(regressions, len(merged), notes, new)
