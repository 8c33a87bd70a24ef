"""The generated modal-pass kernels (``roadbench.estimation._lane_source``) against the
generic compiled pass (``_kernels._modal_pass_py``, itself tested against the numpy path
and the per-sample loop in ``test_objectives.py``): J1 and the fused wheelbase energy for
every generated shape, with fewer active modes than the variant's (zero-padded) and
populations that are not a multiple of the 16-candidate block. And the committed
``_lane_kernels.py`` is what the generator writes. Measured: J1 within 8e-16, the energy
within 6e-14 relative of the generic kernel's (the same sums; fastmath contracts them
differently once they stay in registers)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.signal

from roadbench.estimation import _kernels, _lane_kernels, _lane_source

needs_numba = pytest.mark.skipif(not _kernels.numba_enabled(), reason="numba not available")


def test_committed_kernels_are_what_the_generator_writes():
    assert Path(_lane_kernels.__file__).read_text() == _lane_source.render(), (
        "run: python -m roadbench.estimation._lane_source")
    assert _lane_kernels.VARIANTS == _lane_source.VARIANTS


def test_dispatch_takes_a_generated_kernel_only_where_one_fits():
    wb = (40, 0.3, np.zeros((2, 6)), np.ones(10))
    v = _kernels._lane_variant
    assert v(4, 6, 2, 2, False, None) == (4, 6, 2, 2, 0)
    assert v(3, 6, 2, 2, False, None) == (4, 6, 2, 2, 0)  # padded up
    assert v(4, 6, 4, 2, False, wb) == (4, 6, 4, 2, 2)
    assert v(5, 6, 2, 2, False, None) is None  # more slots than any variant
    assert v(4, 6, 2, 2, True, None) is None  # outputs stored: the generic kernel
    assert v(4, 5, 2, 2, False, None) is None  # other channels
    assert v(4, 6, 4, 2, False, None) is None  # road outputs without the fused energy
    assert v(4, 6, 4, 2, False, (40, 0.3, np.zeros((3, 6)), np.ones(10))) is None


def _pass_inputs(rng, kinds, m, Q, q2, n):
    """Stable random modal data in ``modal_pass``'s layout (its docstring) as the engine
    lays it out: ``kinds`` (S, B) of "c" (a complex mode: one of a pair), "r" (a real
    mode: real pole, drive, start and output coefficient) or "-" (zero padding)."""
    kinds = np.asarray(kinds)
    S, B = kinds.shape
    cplx, real = kinds == "c", kinds == "r"
    used = cplx | real
    r = rng.uniform(0.9, 0.999, (S, B))
    th = rng.uniform(0.01, 0.3, (S, B))
    lr = np.where(cplx, r * np.cos(th), np.where(real, rng.uniform(-0.5, 0.999, (S, B)), 0.0))
    li = np.where(cplx, r * np.sin(th), 0.0)
    ur = rng.standard_normal((S, m, B)) * 0.05 * used[:, None, :]
    ui = rng.standard_normal((S, m, B)) * 0.05 * cplx[:, None, :]
    x0r = rng.standard_normal((S, B)) * used
    x0i = rng.standard_normal((S, B)) * cplx
    cr = rng.standard_normal((S, Q, B)) * used[:, None, :]
    ci = rng.standard_normal((S, Q, B)) * cplx[:, None, :]
    dout = rng.standard_normal((Q, m, B))
    y = rng.standard_normal((n, m))
    meas = rng.standard_normal((n, q2))
    weights = rng.uniform(0.5, 2.0, q2)
    return y, lr, li, ur, ui, x0r, x0i, cr, ci, dout, meas, weights


#: Candidates' modes as the steady filters of 8 states give them (a complex mode stands
#: for its pair): all complex; two pairs and four real poles (the ideal sensors'
#: filters); eight real; a pair fewer than the layout's slots (zero padding).
KINDS = ["cccc----", "ccrrrr--", "rrrrrrrr", "ccc-----", "crrrrrr-"]


def _population(B):
    return np.array([list(KINDS[b % len(KINDS)]) for b in range(B)]).T


def test_slots_pack_every_8_state_filter_into_four():
    rng = np.random.default_rng(1)
    args = _pass_inputs(rng, _population(5), 6, 2, 2, 10)
    slot, part, need = _kernels._lane_slots(*args[1:9])
    assert need == 4
    for b, kinds in enumerate(KINDS):
        n_c = kinds.count("c")
        for s, kind in enumerate(kinds):
            if kind == "c":
                assert (slot[s, b], part[s, b]) == (s, 2)
            elif kind == "r":
                rank = kinds[:s].count("r")
                assert (slot[s, b], part[s, b]) == (n_c + rank // 2, rank % 2)
            else:
                assert part[s, b] == -1
    # a real mode with an imaginary output coefficient is not the engine's: no packing
    args[8][4, 0, 1] = 1.0
    assert _kernels._lane_slots(*args[1:9])[2] > 4


@needs_numba
@pytest.mark.parametrize("variant", _lane_source.VARIANTS,
                         ids=lambda v: "s{}-m{}-q{}-j{}-w{}".format(*v))
@pytest.mark.parametrize("B", [1, 25, 33])
def test_generated_pass_equals_the_generic_kernel(variant, B, monkeypatch):
    S, m, Q, q2, ns = variant
    rng = np.random.default_rng(S * 100 + Q * 10 + B)
    n = 700
    args = _pass_inputs(rng, _population(B), m, Q, q2, n)
    wheelbase = None
    if ns:
        sos = scipy.signal.butter(2 * ns, 15.0, fs=2000.0, output="sos")
        tau = 40.37
        i0 = int(np.floor(tau))
        h = scipy.signal.sosfilt(sos, np.ones(n - i0 - 1), zi=scipy.signal.sosfilt_zi(sos))[0]
        wheelbase = (i0, tau - i0, sos, h)
    slots = _kernels._lane_slots(*args[1:9])
    assert _kernels._lane_variant(slots[2], m, Q, q2, False, wheelbase) == variant
    j1, out, energy = _kernels.modal_pass(*args, False, 0, wheelbase)
    assert out is None
    monkeypatch.setattr(_kernels, "_lane_variant", lambda *a: None)
    j1_ref, _, energy_ref = _kernels.modal_pass(*args, False, 0, wheelbase)
    assert np.all(j1_ref > 0)
    np.testing.assert_allclose(j1, j1_ref, rtol=1e-12)
    if ns:
        assert np.all(energy_ref > 0)
        np.testing.assert_allclose(energy, energy_ref, rtol=1e-11)
    else:
        assert energy is None and energy_ref is None
