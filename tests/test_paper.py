"""roadbench paper --fast: every table and figure of the reproduction page is produced."""

import re

import numpy as np
import pytest

from roadbench.bench.running.runner import estimate_path
from roadbench.paper import MVE_COMBINATIONS, PROFILE_FIGURES, reproduce, table4
from roadbench.scenarios.cache import DriveCache


def test_table4_known_vehicle_displacements_help(tmp_path_factory):
    """With the true vehicle, adding the axle displacements (MVE VI) fixes the
    low-frequency road that accelerations alone (I-III) cannot: a property of
    observability, independent of the paper's misprinted numbers."""
    t4 = table4(n_samples=4, cache=DriveCache(tmp_path_factory.mktemp("t4")))
    assert list(t4["combination"]) == list(MVE_COMBINATIONS)
    r = t4.set_index("combination")["rmse_m"]
    assert r["MVE VI"] < 0.2 * min(r["MVE I"], r["MVE II"], r["MVE III"])
    assert r["MVE VI"] < 2.5e-4  # paper notes: ~1.2e-4 m at A-v15-n10 with R = noise variances


@pytest.mark.ci  # about two minutes of optimisation: .ci/run runs it (-m ci)
def test_fast_reproduction_writes_every_section(tmp_path, monkeypatch):
    monkeypatch.setenv("ROADBENCH_CACHE", str(tmp_path / "cache"))
    page = reproduce(tmp_path / "paper", jobs=2, fast=True, budget=300, progress=False)
    text = page.read_text()
    for heading in ("Table 4", "Table 5", "Table 5, all five unknown sets", "Table 6",
                    "Table 7", "Table 8", "Figs. 6 and 7", "Fig. 10", "Fig. 11", "Fig. 12",
                    "Why roadbench and the paper differ"):
        assert heading in text, heading
    for png in ("fig10_nrmse_by_class.png", "fig11_nrmse_by_speed.png",
                "fig12_param_errors_by_speed.png", "fig6_7_profiles.png",
                "fig10_profiles.png", "fig11_profiles.png"):
        assert (page.parent / png).stat().st_size > 10_000
    # the profile figures come from the run's saved estimates, not from a second estimate
    for _title, sid, est in PROFILE_FIGURES["fig11_profiles.png"]:
        assert estimate_path(page.parent / "runs-fast-budget300", est, sid).exists()
    # Table 5 as printed: 25 estimated cells over the five unknown sets, each with a value
    t5 = text.split("### Table 5, all five unknown sets")[1].split("###")[0]
    cells = re.findall(r"\| ([\d.]+) / ([\d.e+-]+)", t5)
    assert len(cells) == 25 and t5.count("known") >= 10
    # Figs. 6/7: each ratio is roadbench's median RMSE over the printed one
    fig67 = re.findall(r"^\| (Fig\. [67]\([ab]\)) \| [^|]+ \| ([\d.e+-]+) \| ([\d.e+-]+)"
                       r"[^|]*\| ([\d.e+-]+)", text, flags=re.M)
    assert len(fig67) == 4
    for _panel, printed, ours, ratio in fig67:
        assert float(ratio) == pytest.approx(float(ours) / float(printed), rel=2e-2)
    # every parameter row carries a number for roadbench and a ratio
    rows = re.findall(r"^\| (Mv|Iv|ks1|cs1|cs2|ks2|kt1|kt2) \| ([\d.]+) \| ([^|]+) \| ([^|]+) \|",
                      text, flags=re.M)
    assert len(rows) == 5 + 5 + 8 + 8 + 8 + 8
    assert all(r[2].strip() != "n/a" for r in rows)
    ratios = [float(r[3].split()[0]) for r in rows]
    assert np.all(np.isfinite(ratios))


pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")
