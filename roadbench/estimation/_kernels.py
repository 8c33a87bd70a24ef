"""Compiled inner loops of the MVE engine (numba), with a pure-numpy fallback elsewhere.

numba is imported on first use only (never at import of this module, so ``roadbench
--help`` and ``list`` stay light) and compiled functions are cached on disk
(``cache=True``): the JIT cost is paid once per machine, loading once per process. Set
``ROADBENCH_NUMBA=0`` to force the pure-numpy path (``roadbench.estimation.engine``); it
is also taken when numba cannot be imported.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable
from typing import Any

import numpy as np

from roadbench.estimation import _lane_kernels, _lane_source
from roadbench.estimation._kernels_filter import _mve_loop_py
from roadbench.estimation._kernels_linalg import _PADE13, _SDA_N, _expm_py, _sda_py
from roadbench.estimation._kernels_modal import (
    _horner_pair_py,
    _modal_pass_py,
    _wheelbase_energy_py,
)

__all__ = [
    "numba_enabled", "modal_pass", "horner_pair", "wheelbase_energy", "mve_loop", "sda",
    "expm", "CACHE_FILES",
]

#: Glob patterns of the compiled kernels' numba cache files in this package's
#: ``__pycache__`` (the sources: ``_kernels_modal``, ``_kernels_filter``, ``_kernels_linalg``
#: and the generated ``_lane_kernels``).
CACHE_FILES = ("_kernels_*.nb[ic]", "_lane_kernels.*.nb[ic]")


@functools.cache
def _numba() -> Any | None:
    if os.environ.get("ROADBENCH_NUMBA", "1").strip().lower() in ("0", "no", "false", "off"):
        return None
    try:
        import numba
    except Exception:  # not installed, or broken on this platform: numpy fallback
        return None
    return numba


def numba_enabled() -> bool:
    """True if the compiled kernels are used (numba importable, not disabled by
    ``ROADBENCH_NUMBA=0``)."""
    return _numba() is not None



@functools.cache
def _compiled(name: str) -> Callable[..., Any]:
    numba = _numba()
    if numba is None:
        raise RuntimeError("numba is not available (ROADBENCH_NUMBA=0 or not installed)")
    py = {"modal_pass": _modal_pass_py, "horner_pair": _horner_pair_py,
          "wheelbase_energy": _wheelbase_energy_py, "mve_loop": _mve_loop_py,
          "sda": _sda_py, "expm": _expm_py}.get(name)
    if py is None:  # a generated lane kernel (_lane_kernels.py)
        py = getattr(_lane_kernels, name)
    # fastmath (reassociation) for the vectorised loops; the MVE loop keeps IEEE
    # semantics, so its positive-definiteness check also sees a NaN, and so do the
    # SDA (the steady covariance stays as close as possible to the numpy iteration's)
    # and the exponential (pivoting sees NaNs; its rows need no reassociation)
    ieee = ("mve_loop", "sda", "expm")
    return numba.njit(cache=True, fastmath=name not in ieee, nogil=True)(py)


def modal_pass(
    y: np.ndarray, lr: np.ndarray, li: np.ndarray, ur: np.ndarray, ui: np.ndarray,
    x0r: np.ndarray, x0i: np.ndarray, cr: np.ndarray, ci: np.ndarray, dout: np.ndarray,
    meas: np.ndarray, weights: np.ndarray, store: bool, skip: int = 0,
    wheelbase: tuple[int, float, np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Compiled modal pass (see ``_modal_pass_py``; here ``ur``, ``ui`` (S, m, B) and
    ``dout`` (Q, m, B)): J1 (B,), with ``store`` the outputs from column ``skip`` on
    (N, Q - skip, B), and with ``wheelbase = (i0, frac, sos, h)`` the unnormalised
    wheelbase energy (B,) in m² of outputs q2, q2 + 1 (else None)."""
    n = y.shape[0]
    Q, B = cr.shape[1], cr.shape[2]
    out = np.empty((n if store else 1, Q - int(skip), B))
    c = np.ascontiguousarray
    if wheelbase is None:
        i0, frac, sos, h = 0, 0.0, np.zeros((1, 6)), np.zeros(1)
    else:
        i0, frac, sos, h = wheelbase
        if h.size < 2 or Q < meas.shape[1] + 2:
            raise ValueError("the wheelbase energy needs 2 overlapping samples and the "
                             "two road-input outputs")
    shape = (y.shape[1], Q, meas.shape[1], store, wheelbase)
    variant = slots = None
    if _lane_variant(0, *shape) is not None:  # a generated kernel of this shape exists
        slots = _lane_slots(lr, li, ur, ui, x0r, x0i, cr, ci)
        variant = _lane_variant(slots[2], *shape)
    if variant is not None:
        j1, wout = _lane_pass(variant, y, lr, li, ur, ui, x0r, x0i, cr, ci, dout, meas,
                              weights, wheelbase, slots)
        return j1, None, (None if wheelbase is None else wout)
    wout = np.zeros(B)
    j1 = _compiled("modal_pass")(
        c(y), c(lr), c(li), c(np.transpose(ur, (1, 0, 2))), c(np.transpose(ui, (1, 0, 2))),
        c(x0r), c(x0i), c(cr), c(ci), c(np.transpose(dout, (1, 0, 2))), c(meas),
        c(weights), out, bool(store), int(skip), wheelbase is not None, int(i0),
        float(frac), c(sos, dtype=float), c(h, dtype=float), wout,
    )
    return j1, (out if store else None), (None if wheelbase is None else wout)


def _lane_variant(
    S: int, m: int, Q: int, q2: int, store: bool,
    wheelbase: tuple[int, float, np.ndarray, np.ndarray] | None,
) -> tuple[int, int, int, int, int] | None:
    """The generated kernel (``_lane_source.VARIANTS``) for a pass that stores nothing
    with ``S`` slots (see :func:`_lane_slots`) and the rest of the shape equal, else None."""
    if store:
        return None
    ns = 0 if wheelbase is None else int(np.shape(wheelbase[2])[0])
    if ns == 0 and Q != q2:
        return None
    fits = [v for v in _lane_source.VARIANTS if v[0] >= S and v[1:] == (m, Q, q2, ns)]
    return min(fits) if fits else None


def _lane_slots(
    lr: np.ndarray, li: np.ndarray, ur: np.ndarray, ui: np.ndarray, x0r: np.ndarray,
    x0i: np.ndarray, cr: np.ndarray, ci: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Where each mode of ``modal_pass``'s layout (S, B) goes in the generated kernels':
    complex modes (``li != 0``) a slot each, first; real modes (``li == 0``) two to a
    slot, the first in its real part (``part`` 0), the second in its imaginary part (1;
    a real mode's own imaginary part has a zero output coefficient, so it is dropped);
    unused modes (the zero padding: every coefficient 0, ``part`` -1) nowhere. Returns
    ``(slot, part, slots needed)``; ``part`` is 2 for a complex mode; a real mode with a
    nonzero imaginary output coefficient (not the engine's) makes the need unmeetable."""
    used = ((lr != 0.0) | (li != 0.0) | (x0r != 0.0) | (x0i != 0.0)
            | np.any(ur != 0.0, axis=1) | np.any(ui != 0.0, axis=1)
            | np.any(cr != 0.0, axis=1) | np.any(ci != 0.0, axis=1))
    cplx = used & (li != 0.0)
    real = used & ~cplx
    c_rank = np.cumsum(cplx, axis=0) - 1
    r_rank = np.cumsum(real, axis=0) - 1
    n_c = c_rank[-1] + 1
    slot = np.where(cplx, c_rank, n_c[None, :] + r_rank // 2)
    part = np.where(cplx, 2, np.where(real, r_rank % 2, -1))
    need = int(np.max(n_c + (r_rank[-1] + 2) // 2)) if li.size else 0
    if np.any(real[:, None, :] & (ci != 0.0)):  # not the engine's modes: no packing
        need = np.iinfo(np.int32).max
    return slot, part, need


def _lane_pass(
    variant: tuple[int, int, int, int, int], y: np.ndarray, lr: np.ndarray, li: np.ndarray,
    ur: np.ndarray, ui: np.ndarray, x0r: np.ndarray, x0i: np.ndarray, cr: np.ndarray,
    ci: np.ndarray, dout: np.ndarray, meas: np.ndarray, weights: np.ndarray,
    wheelbase: tuple[int, float, np.ndarray, np.ndarray] | None,
    slots: tuple[np.ndarray, np.ndarray, int],
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`modal_pass` (no outputs stored) by a generated kernel: the modes packed
    into slots (:func:`_lane_slots`), the candidates in blocks of ``LANES`` (zero-padded:
    padding contributes nothing to the real ones). Returns J1 (B,) and the wheelbase
    energy (B,) in m² (zeros without ``wheelbase``)."""
    _, m, Q, q2, ns = variant
    lay = _lane_source.layout(*variant)
    L = _lane_source.LANES
    B = lr.shape[1]
    nb = -(-B // L)
    slot, part, _ = slots
    co = np.zeros((lay["NCO"], nb * L))
    st = np.zeros((lay["NST"], nb * L))
    co[lay["DF"]:lay["DF"] + m * Q, :B] = np.transpose(dout, (1, 0, 2)).reshape(m * Q, B)
    # the real part of each slot: a complex mode's or a first real mode
    s_i, b_i = np.nonzero((part == 0) | (part == 2))
    t = slot[s_i, b_i]
    co[lay["LR"] + t, b_i] = lr[s_i, b_i]
    co[lay["LI"] + t, b_i] = li[s_i, b_i]
    co[lay["UR"] + t[:, None] * m + np.arange(m), b_i[:, None]] = ur[s_i, :, b_i]
    co[lay["CR"] + t[:, None] * Q + np.arange(Q), b_i[:, None]] = cr[s_i, :, b_i]
    st[lay["XR"] + t, b_i] = x0r[s_i, b_i]
    c_i = part[s_i, b_i] == 2  # complex modes: their imaginary part too
    sc, bc, tc = s_i[c_i], b_i[c_i], t[c_i]
    co[lay["LD"] + tc, bc] = lr[sc, bc]
    co[lay["UI"] + tc[:, None] * m + np.arange(m), bc[:, None]] = ui[sc, :, bc]
    co[lay["CI"] + tc[:, None] * Q + np.arange(Q), bc[:, None]] = ci[sc, :, bc]
    st[lay["XI"] + tc, bc] = x0i[sc, bc]
    s2, b2 = np.nonzero(part == 1)  # second real modes: the imaginary part of a slot
    t2 = slot[s2, b2]
    co[lay["LD"] + t2, b2] = lr[s2, b2]
    co[lay["UI"] + t2[:, None] * m + np.arange(m), b2[:, None]] = ur[s2, :, b2]
    co[lay["CI"] + t2[:, None] * Q + np.arange(Q), b2[:, None]] = -cr[s2, :, b2]
    st[lay["XI"] + t2, b2] = x0r[s2, b2]

    def blocked(a: np.ndarray) -> np.ndarray:  # (rows, nb L) -> flat (nb, rows, L)
        return np.ascontiguousarray(a.reshape(a.shape[0], nb, L).transpose(1, 0, 2)).ravel()

    co_b, st_b = blocked(co), blocked(st)
    wst = np.zeros(nb * lay["NW"] * L)
    if wheelbase is None:
        i0, frac, sos, h = 0, 0.0, np.zeros((1, 6)), np.zeros(1)
    else:
        i0, frac, sos, h = wheelbase
    fbuf = np.zeros((int(i0) + 2) * nb * L if ns else 1)
    _compiled(_lane_source.kernel_name(*variant))(
        np.ascontiguousarray(y, dtype=float), co_b, st_b, np.ascontiguousarray(meas),
        np.ascontiguousarray(weights, dtype=float), nb, int(i0), float(frac),
        np.ascontiguousarray(sos, dtype=float), np.ascontiguousarray(h, dtype=float), wst, fbuf)
    j1 = st_b.reshape(nb, lay["NST"], L)[:, lay["JJ"]].ravel()[:B]
    if not ns:
        return j1, np.zeros(B)
    w = wst.reshape(nb, lay["NW"], L)
    n_ov = h.size
    mu = w[:, lay["SE"]] / n_ov - w[:, lay["E0"]]
    energy = w[:, lay["GG"]] - 2.0 * mu * w[:, lay["GH"]] + mu * mu * float(np.dot(h, h))
    return j1, np.maximum(energy, 0.0).ravel()[:B]


def horner_pair(y: np.ndarray, lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Compiled ``(Y(lam), Yrev(lam))`` (A, m) complex each (see ``_horner_pair_py``)."""
    fr, fi, rr, ri = _compiled("horner_pair")(
        np.ascontiguousarray(y, dtype=float), np.ascontiguousarray(lam.real),
        np.ascontiguousarray(lam.imag),
    )
    return (fr + 1j * fi).T, (rr + 1j * ri).T


def wheelbase_energy(
    road: np.ndarray, i0: int, frac: float, n_ov: int, sos: np.ndarray, zi: np.ndarray
) -> np.ndarray:
    """Compiled energy (B,) of the filtered wheelbase difference (see
    ``_wheelbase_energy_py``); ``road`` (B, N, 2) in m, result in m²."""
    out = np.empty(road.shape[0])
    # (N, 2, B); no copy when road is a view of modal_pass's candidates-last outputs
    lay = np.ascontiguousarray(np.transpose(road, (1, 2, 0)), dtype=float)
    _compiled("wheelbase_energy")(lay, int(i0), float(frac), int(n_ov),
                                  np.ascontiguousarray(sos, dtype=float),
                                  np.ascontiguousarray(zi, dtype=float), out)
    return out



def mve_loop(
    A: np.ndarray, G: np.ndarray, C: np.ndarray, H: np.ndarray, Q: np.ndarray,
    R: np.ndarray, y: np.ndarray, x0: np.ndarray, P0: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Compiled time-varying MVE (see ``_mve_loop_py``): ``x_{k|k}`` (N, n) and ``d_k``
    (N, p). Raises ``ValueError`` if R~ is not positive definite."""
    c = np.ascontiguousarray
    n, p = G.shape
    x_hat = np.empty((y.shape[0], n))
    d_hat = np.empty((y.shape[0], p))
    bad = _compiled("mve_loop")(c(A, dtype=float), c(G, dtype=float), c(C, dtype=float),
                                c(H, dtype=float), c(Q, dtype=float), c(R, dtype=float),
                                c(y, dtype=float), c(x0, dtype=float), c(P0, dtype=float),
                                x_hat, d_hat)
    if bad >= 0:
        raise ValueError("R~ = C P C' + R is not positive definite; R must be positive definite")
    return x_hat, d_hat


def sda(
    a: np.ndarray, g: np.ndarray, h: np.ndarray, tol: float, max_iter: int
) -> tuple[np.ndarray, np.ndarray]:
    """Compiled SDA (see ``_sda_py``) from stacks ``a``, ``g``, ``h`` (B, n, n), n = 8:
    the steady prior covariance (B, n, n) and ``converged`` (B,) bool."""
    if a.shape[1:] != (_SDA_N, _SDA_N):
        raise ValueError(f"the SDA kernel is for n = {_SDA_N} states, got {a.shape[1:]}")
    lay = [np.ascontiguousarray(np.transpose(v, (1, 2, 0)), dtype=float) for v in (a, g, h)]
    conv = np.zeros(a.shape[0], dtype=np.bool_)
    _compiled("sda")(lay[0], lay[1], lay[2], float(tol), int(max_iter), conv)
    return np.ascontiguousarray(np.transpose(lay[2], (2, 0, 1))), conv


def expm(x: np.ndarray) -> np.ndarray:
    """Compiled matrix exponential (B, n, n) of a stack ``x`` (B, n, n) (see
    ``_expm_py``; equal to ``scipy.linalg.expm`` to round-off, tests)."""
    lay = np.ascontiguousarray(np.transpose(x, (1, 2, 0)), dtype=float)
    out = np.empty_like(lay)
    _compiled("expm")(lay, out, _PADE13)
    return np.transpose(out, (2, 0, 1))


_NAMES = ("modal_pass", "horner_pair", "wheelbase_energy", "mve_loop", "sda", "expm",
          *(_lane_source.kernel_name(*v) for v in _lane_source.VARIANTS))


def warm_up() -> int:
    """Compile every kernel for the argument types the engine passes it (or load them
    from the cache), by one call each on tiny inputs, so that processes forked
    afterwards compile nothing. Returns how many kernels were called; 0 without numba."""
    if _numba() is None:
        return 0
    y = np.linspace(0.0, 1.0, 16).reshape(8, 2)
    one = np.full((1, 1), 0.5)
    sos = np.array([[1.0, 0.0, 0.0, 1.0, 0.0, 0.0]])
    modal_pass(y, one, one, np.zeros((1, 2, 1)), np.zeros((1, 2, 1)), one, one,
               np.zeros((1, 3, 1)), np.zeros((1, 3, 1)), np.ones((3, 2, 1)), np.zeros((8, 1)),
               np.ones(1), True, 0, (1, 0.5, sos, np.ones(6)))
    horner_pair(y, np.array([0.5 + 0.1j]))
    for S, m, Q, q2, ns in _lane_source.VARIANTS:  # the generated passes, each shape
        yl = np.linspace(0.0, 1.0, 8 * m).reshape(8, m)
        z = np.zeros((S, 1))
        wb = (1, 0.5, np.repeat(sos, ns, axis=0), np.ones(6)) if ns else None
        modal_pass(yl, z + 0.5, z, np.zeros((S, m, 1)), np.zeros((S, m, 1)), z, z,
                   np.zeros((S, Q, 1)), np.zeros((S, Q, 1)), np.zeros((Q, m, 1)),
                   np.zeros((8, q2)), np.ones(q2), False, 0, wb)
    wheelbase_energy(np.ones((1, 8, 2)), 1, 0.5, 6, sos, np.zeros((1, 2)))
    eye = np.eye(2)
    mve_loop(0.5 * eye, np.ones((2, 1)), np.array([[1.0, 0.0]]), np.ones((1, 1)), eye,
             np.eye(1), y[:, :1], np.zeros(2), eye)
    e8 = np.eye(_SDA_N)[None]
    sda(0.5 * e8, e8, e8, 1e-14, 2)
    expm(np.zeros((1, 3, 3)))
    return len(_NAMES)


def preload(freeze: bool = False, warm: bool = True) -> int:
    """Load every compiled overload of the kernels that numba's cache index holds (no
    compilation when the cache is current), e.g. in a worker server before it forks;
    with ``warm`` then :func:`warm_up` (compiles, once, what the cache lacked: a fresh
    install's first run). ``freeze``: afterwards the kernels neither read nor write
    cache files (a new signature compiles in memory only). Returns how many overloads
    were loaded from the cache; 0 without numba. Uses numba's cache internals, and
    loads nothing if they differ."""
    if _numba() is None:
        return 0
    from numba.core.caching import NullCache

    n = 0
    for name in _NAMES:
        disp = _compiled(name)
        try:
            magic = disp.targetctx.codegen().magic_tuple()
            for key in disp._cache._cache_file._load_index():
                if key[1] == magic:
                    disp.compile(key[0])
                    n += 1
        except Exception:  # noqa: BLE001 - another numba's internals: a fresh load later
            pass
    if warm:
        warm_up()
    if freeze:
        for name in _NAMES:
            _compiled(name)._cache = NullCache()
    return n
