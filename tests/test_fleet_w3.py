"""World 3's fleet against its sources: the installed commonroad-vehicle-models package
(extra ``[world]``) and the quoted VBI-2D file."""

from __future__ import annotations

import os
import re
import subprocess
from importlib.metadata import version

import numpy as np
import pytest

from roadbench.physics.fleet_w3 import (
    COMMONROAD_FIELDS,
    COMMONROAD_IDS,
    COMMONROAD_SNAPSHOT,
    VBI2D_TRUCK,
    commonroad_parameters,
    fleet_w3,
    half_car_from_commonroad,
)

vehiclemodels = pytest.importorskip("vehiclemodels")


def test_installed_package_is_the_tested_one_or_later():
    major, minor, patch = (int(p) for p in version("commonroad-vehicle-models").split(".")[:3])
    assert (major, minor, patch) >= (3, 0, 2)


@pytest.mark.parametrize("name", sorted(COMMONROAD_IDS))
def test_snapshot_is_the_installed_package_bit_for_bit(name):
    installed = commonroad_parameters(name)
    assert set(installed) == set(COMMONROAD_FIELDS)
    for f in COMMONROAD_FIELDS:
        assert installed[f] == COMMONROAD_SNAPSHOT[name][f], f
    # the package's own total is sprung + both unsprung masses (its files round the
    # converted DOT figures: the sums fall 5e-8 (BMW) and 5e-7 (Vanagon) below m): m_uf is the
    # whole axle, not one wheel
    s = COMMONROAD_SNAPSHOT[name]
    assert s["m_s"] + s["m_uf"] + s["m_ur"] == pytest.approx(s["m"], rel=1e-6)
    # and the fleet holds the mapping of exactly these numbers
    assert fleet_w3()[name].vehicle == half_car_from_commonroad(installed)


def _mb_vertical_jacobians(name: str, monkeypatch) -> tuple[np.ndarray, np.ndarray]:
    """d(vertical accelerations)/d(vertical positions) and /d(velocities) of commonroad's
    multi-body model at rest on its static tyre load, tyres' horizontal forces off, in
    roadbench's coordinates [heave up, pitch nose up, front axle up, rear axle up]."""
    import vehiclemodels.utils.tire_model as tire_model
    from vehiclemodels.vehicle_dynamics_mb import vehicle_dynamics_mb
    from vehiclemodels.vehicle_parameters import setup_vehicle_parameters

    # the pitch-plane half car has no longitudinal or lateral tyre force
    monkeypatch.setattr(tire_model, "formula_longitudinal_comb", lambda *a: 0.0)
    monkeypatch.setattr(tire_model, "formula_lateral_comb", lambda *a: 0.0)
    p = setup_vehicle_parameters(vehicle_id=COMMONROAD_IDS[name][0])
    g = 9.81  # the model's own
    x0 = np.zeros(29)
    # tyres compressed by their static loads (the tyre model needs F_z > 0)
    x0[16] = (p.m_s * p.b / (p.a + p.b) + p.m_uf) * g / (2 * p.K_zt)
    x0[21] = (p.m_s * p.a / (p.a + p.b) + p.m_ur) * g / (2 * p.K_zt)
    # states (0-based, vehicle_dynamics_mb's list): z 11 / vz 12 (sprung, down), pitch 8 /
    # rate 9, front axle z 16 / vz 17, rear axle z 21 / vz 22
    pos, vel = [11, 8, 16, 21], [12, 9, 17, 22]

    def acc(x):
        return np.array(vehicle_dynamics_mb(list(x), [0.0, 0.0], p))[vel]

    h = 1e-6
    jk, jc = np.zeros((4, 4)), np.zeros((4, 4))
    for j, (ip, iv) in enumerate(zip(pos, vel, strict=True)):
        for jac, i in ((jk, ip), (jc, iv)):
            xp, xm = x0.copy(), x0.copy()
            xp[i] += h
            xm[i] -= h
            jac[:, j] = (acc(xp) - acc(xm)) / (2 * h)
    # commonroad: z down, pitch positive nose up; roadbench: z up, pitch nose up
    t = np.diag([-1.0, 1.0, -1.0, -1.0])
    return t @ jk @ t, t @ jc @ t


@pytest.mark.parametrize("name", sorted(COMMONROAD_IDS))
def test_mapping_reproduces_commonroads_multibody_vertical_dynamics(name, monkeypatch):
    """The mapping is not assumed: commonroad's own equations, linearised, give the half
    car's -M⁻¹K and -M⁻¹C (which fixes per side -> per axle and per tyre -> per axle)."""
    jk, jc = _mb_vertical_jacobians(name, monkeypatch)
    a, _ = fleet_w3()[name].vehicle.state_space()
    minv_k, minv_c = a[:4, 4:], a[:4, :4]
    assert np.abs(jk - minv_k).max() < 1e-9 * np.abs(minv_k).max()
    assert np.abs(jc - minv_c).max() < 1e-9 * np.abs(minv_c).max()
    # the factor 2 matters: a per-side mapping (no doubling) is rejected by the same check
    p = dict(COMMONROAD_SNAPSHOT[name])
    for f in ("K_sf", "K_sdf", "K_sr", "K_sdr", "K_zt"):
        p[f] /= 2.0
    a_wrong, _ = half_car_from_commonroad(p).state_space()
    assert np.abs(jk - a_wrong[:4, 4:]).max() > 0.1 * np.abs(minv_k).max()


_VBI2D_GIT = os.environ.get("ROADBENCH_VBI2D_GIT", "/work/.mirror/DanielCanteroNTNU+VBI-2D/repo")
_VBI2D_COMMIT = "1d36c83c664d71dadaa2fd116142be25e74cc32c"


def _matlab_number(expr: str) -> list[float]:
    """``10500`` -> [10500]; ``[1,1]*6e6`` -> [6e6, 6e6]; ``[-2.5, 2.5]`` -> [-2.5, 2.5]."""
    m = re.fullmatch(r"\s*\[([^\]]*)\]\s*(?:\*\s*([0-9.eE+-]+))?\s*", expr)
    if m:
        scale = float(m[2]) if m[2] else 1.0
        return [float(v) * scale for v in m[1].replace(",", " ").split()]
    return [float(expr)]


@pytest.mark.skipif(not os.path.isdir(_VBI2D_GIT),
                    reason="set ROADBENCH_VBI2D_GIT to a clone of DanielCanteroNTNU/VBI-2D")
def test_vbi2d_truck_is_the_quoted_lines():
    text = subprocess.run(["git", "--git-dir", _VBI2D_GIT, "show",
                           f"{_VBI2D_COMMIT}:E01_Example.m"], capture_output=True, text=True,
                          check=True).stdout.splitlines()
    props = {}
    for line in text[47:55]:  # lines 48-55
        m = re.match(r"\s*Veh\(veh_num\)\.Prop\.(\w+)\s*=\s*([^;]+);", line)
        assert m, line
        props[m[1]] = _matlab_number(m[2])
    assert set(props) == {"mBi", "IBi", "kSj", "cSj", "mGj", "kTk", "cTk", "dj"}
    v = VBI2D_TRUCK
    assert [v.Mv] == props["mBi"] and [v.Iv] == props["IBi"]
    assert [v.ks1, v.ks2] == props["kSj"] and [v.cs1, v.cs2] == props["cSj"]
    assert [v.m1, v.m2] == props["mGj"] and [v.kt1, v.kt2] == props["kTk"]
    assert props["cTk"] == [0.0, 0.0]  # no tyre damping, as roadbench's half car
    assert sorted([-v.a2, v.a1]) == props["dj"]
