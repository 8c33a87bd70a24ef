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

__all__ = ["numba_enabled", "modal_pass", "horner_pair", "wheelbase_energy", "mve_loop"]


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


def _modal_pass_py(y, lr, li, ur, ui, x0r, x0i, cr, ci, dout, meas, weights, out, store):
    """One pass over the window for S modes x B candidates (time outer, candidates inner).

    ``y`` (N, m) data; ``lr``, ``li`` (S, B) poles; ``ur``, ``ui`` (S, m, B) modal drive
    of ``y``; ``x0r``, ``x0i`` (S, B) modal start; ``cr``, ``ci`` (S, Q, B) output
    coefficients (Re(c xi)); ``dout`` (Q, m, B) direct term; ``meas`` (N, q2) target with
    ``weights`` (q2,). Writes the outputs (N, Q, B) into ``out`` if ``store``; returns
    J1 (B,) of the first q2 outputs.
    """
    n, m = y.shape
    S, B = lr.shape
    Q = cr.shape[1]
    q2 = meas.shape[1]
    xr = x0r.copy()
    xi = x0i.copy()
    acc = np.empty((Q, B))
    nr = np.empty(B)
    ni = np.empty(B)
    j1 = np.zeros(B)
    for k in range(n):
        for q in range(Q):
            for b in range(B):
                acc[q, b] = 0.0
            for j in range(m):
                yj = y[k, j]
                for b in range(B):
                    acc[q, b] += dout[q, j, b] * yj
        for s in range(S):
            for q in range(Q):
                for b in range(B):
                    acc[q, b] += cr[s, q, b] * xr[s, b] - ci[s, q, b] * xi[s, b]
            for b in range(B):
                nr[b] = lr[s, b] * xr[s, b] - li[s, b] * xi[s, b]
                ni[b] = lr[s, b] * xi[s, b] + li[s, b] * xr[s, b]
            for j in range(m):
                yj = y[k, j]
                for b in range(B):
                    nr[b] += ur[s, j, b] * yj
                    ni[b] += ui[s, j, b] * yj
            for b in range(B):
                xr[s, b] = nr[b]
                xi[s, b] = ni[b]
        for q in range(q2):
            mk = meas[k, q]
            wq = weights[q]
            for b in range(B):
                e = acc[q, b] - mk
                j1[b] += wq * e * e
        if store:
            for q in range(Q):
                for b in range(B):
                    out[k, q, b] = acc[q, b]
    return j1


def _horner_pair_py(y, lr, li):
    """z-transforms of the rows of ``y`` (n, m) at poles ``lam = lr + i li`` (A,):
    ``Y = sum_k lam^k y_k`` and ``Yrev = sum_k lam^(n-1-k) y_k``, as real and imaginary
    parts (m, A) each, by Horner's scheme (backward and forward)."""
    n, m = y.shape
    na = lr.size
    fr = np.zeros((m, na))
    fi = np.zeros((m, na))
    rr = np.zeros((m, na))
    ri = np.zeros((m, na))
    for k in range(n):
        kb = n - 1 - k
        for j in range(m):
            yf = y[k, j]
            yb = y[kb, j]
            for a in range(na):
                # forward: Yrev <- Yrev * lam + y_k ; backward: Y <- Y * lam + y_(n-1-k)
                t = rr[j, a] * lr[a] - ri[j, a] * li[a] + yf
                ri[j, a] = rr[j, a] * li[a] + ri[j, a] * lr[a]
                rr[j, a] = t
                t = fr[j, a] * lr[a] - fi[j, a] * li[a] + yb
                fi[j, a] = fr[j, a] * li[a] + fi[j, a] * lr[a]
                fr[j, a] = t
    return fr, fi, rr, ri


def _wheelbase_energy_py(road, i0, frac, n_ov, sos, zi, out):
    """Energy of the low-passed wheelbase difference per candidate (``MVEObjective``'s
    ``W`` before normalisation): ``e_k = u_front(k) - u_rear(k + i0 + frac)`` (linear
    interpolation) over ``n_ov`` samples, mean removed, filtered by the second-order
    sections ``sos`` (scipy's ``sosfilt``, transposed direct form II) from the state
    ``zi * e_0`` (``sosfilt_zi``); ``road`` (B, N, 2). Writes ``sum e_f²`` into ``out``."""
    B = road.shape[0]
    ns = sos.shape[0]
    z = np.empty((ns, 2))
    for b in range(B):
        mean = 0.0
        for k in range(n_ov):
            mean += road[b, k, 0] - ((1.0 - frac) * road[b, k + i0, 1]
                                     + frac * road[b, k + i0 + 1, 1])
        mean /= n_ov
        first = road[b, 0, 0] - ((1.0 - frac) * road[b, i0, 1] + frac * road[b, i0 + 1, 1])
        first -= mean
        for s in range(ns):
            z[s, 0] = zi[s, 0] * first
            z[s, 1] = zi[s, 1] * first
        ee = 0.0
        for k in range(n_ov):
            x = road[b, k, 0] - ((1.0 - frac) * road[b, k + i0, 1]
                                 + frac * road[b, k + i0 + 1, 1]) - mean
            for s in range(ns):
                yv = sos[s, 0] * x + z[s, 0]
                z[s, 0] = sos[s, 1] * x - sos[s, 4] * yv + z[s, 1]
                z[s, 1] = sos[s, 2] * x - sos[s, 5] * yv
                x = yv
            ee += x * x
        out[b] = ee


def _mve_loop_py(A, G, C, H, Q, R, y, x0, P0, x_hat, d_hat):
    """The time-varying MVE (``mve.mve_filter``'s eqs. 23-32, same formulas and order)
    with the small matrix products written out. Fills ``x_hat`` (N, n), ``d_hat`` (N, p);
    returns the first step whose R~ was not positive definite, or -1."""
    n, p = G.shape
    m = C.shape[0]
    x = x0.copy()
    P = 0.5 * (P0 + P0.T)
    PCt = np.empty((n, m))
    rt = np.empty((m, m))
    L_c = np.zeros((m, m))
    rhs = np.empty((m, p + n))
    w = np.empty((m, p + n))
    rinv = np.empty((m, p + n))
    hth = np.empty((p, p))
    pd_opt = np.empty((p, p))
    M = np.empty((p, m))
    K = np.empty((n, m))
    KH = np.empty((n, p))
    Lg = np.empty((n, m))
    ilc = np.empty((n, n))
    LR = np.empty((n, m))
    T1 = np.empty((n, n))
    Px = np.empty((n, n))
    Pxd = np.empty((n, p))
    MR = np.empty((p, m))
    Pd = np.empty((p, p))
    AP = np.empty((n, n))
    Pn = np.empty((n, n))
    cross = np.empty((n, n))
    AX = np.empty((n, p))
    GP = np.empty((n, p))
    innov = np.empty(m)
    d = np.empty(p)
    r2 = np.empty(m)
    xn = np.empty(n)
    for k in range(y.shape[0]):
        # (25) R~ = C P C' + R, symmetrised
        for i in range(n):
            for j in range(m):
                s = 0.0
                for q in range(n):
                    s += P[i, q] * C[j, q]
                PCt[i, j] = s
        for i in range(m):
            for j in range(m):
                s = 0.0
                for q in range(n):
                    s += C[i, q] * PCt[q, j]
                rt[i, j] = s + R[i, j]
        for i in range(m):
            for j in range(i):
                v = 0.5 * (rt[i, j] + rt[j, i])
                rt[i, j] = v
                rt[j, i] = v
        # Cholesky R~ = Lc Lc'
        for j in range(m):
            s = rt[j, j]
            for q in range(j):
                s -= L_c[j, q] * L_c[j, q]
            if not s > 0.0:
                return k
            L_c[j, j] = np.sqrt(s)
            for i in range(j + 1, m):
                s = rt[i, j]
                for q in range(j):
                    s -= L_c[i, q] * L_c[j, q]
                L_c[i, j] = s / L_c[j, j]
        # w = Lc^-1 [H, C P], rinv = Lc^-T w
        for i in range(m):
            for j in range(p):
                rhs[i, j] = H[i, j]
            for j in range(n):
                rhs[i, p + j] = PCt[j, i]
        for c in range(p + n):
            for i in range(m):
                s = rhs[i, c]
                for q in range(i):
                    s -= L_c[i, q] * w[q, c]
                w[i, c] = s / L_c[i, i]
            for i in range(m - 1, -1, -1):
                s = w[i, c]
                for q in range(i + 1, m):
                    s -= L_c[q, i] * rinv[q, c]
                rinv[i, c] = s / L_c[i, i]
        # (28) (H' R~^-1 H)^-1 = (hw' hw)^-1 by Gauss-Jordan, symmetrised
        for i in range(p):
            for j in range(p):
                s = 0.0
                for q in range(m):
                    s += w[q, i] * w[q, j]
                hth[i, j] = s
        for i in range(p):
            for j in range(p):
                pd_opt[i, j] = 1.0 if i == j else 0.0
        for c in range(p):
            piv = c
            for i in range(c + 1, p):
                if abs(hth[i, c]) > abs(hth[piv, c]):
                    piv = i
            if piv != c:
                for j in range(p):
                    t = hth[c, j]
                    hth[c, j] = hth[piv, j]
                    hth[piv, j] = t
                    t = pd_opt[c, j]
                    pd_opt[c, j] = pd_opt[piv, j]
                    pd_opt[piv, j] = t
            inv_p = 1.0 / hth[c, c]
            for j in range(p):
                hth[c, j] *= inv_p
                pd_opt[c, j] *= inv_p
            for i in range(p):
                if i != c:
                    f = hth[i, c]
                    for j in range(p):
                        hth[i, j] -= f * hth[c, j]
                        pd_opt[i, j] -= f * pd_opt[c, j]
        for i in range(p):
            for j in range(i):
                v = 0.5 * (pd_opt[i, j] + pd_opt[j, i])
                pd_opt[i, j] = v
                pd_opt[j, i] = v
        # (26) M = pd_opt rinv[:, :p]'; (29) K = rinv[:, p:]'; L = K - (K H) M
        for i in range(p):
            for j in range(m):
                s = 0.0
                for q in range(p):
                    s += pd_opt[i, q] * rinv[j, q]
                M[i, j] = s
        for i in range(n):
            for j in range(m):
                K[i, j] = rinv[j, p + i]
        for i in range(n):
            for j in range(p):
                s = 0.0
                for q in range(m):
                    s += K[i, q] * H[q, j]
                KH[i, j] = s
        for i in range(n):
            for j in range(m):
                s = 0.0
                for q in range(p):
                    s += KH[i, q] * M[q, j]
                Lg[i, j] = K[i, j] - s
        # ilc = I - L C; LR = L R
        for i in range(n):
            for j in range(n):
                s = 0.0
                for q in range(m):
                    s += Lg[i, q] * C[q, j]
                ilc[i, j] = (1.0 if i == j else 0.0) - s
            for j in range(m):
                s = 0.0
                for q in range(m):
                    s += Lg[i, q] * R[q, j]
                LR[i, j] = s
        # Px = sym(ilc P ilc' + LR L')
        for i in range(n):
            for j in range(n):
                s = 0.0
                for q in range(n):
                    s += ilc[i, q] * P[q, j]
                T1[i, j] = s
        for i in range(n):
            for j in range(n):
                s = 0.0
                for q in range(n):
                    s += T1[i, q] * ilc[j, q]
                t = 0.0
                for q in range(m):
                    t += LR[i, q] * Lg[j, q]
                Px[i, j] = s + t
        for i in range(n):
            for j in range(i):
                v = 0.5 * (Px[i, j] + Px[j, i])
                Px[i, j] = v
                Px[j, i] = v
        # Pxd = LR M' - ilc PCt M'
        for i in range(n):
            for j in range(m):
                s = 0.0
                for q in range(n):
                    s += ilc[i, q] * PCt[q, j]
                r2[j] = LR[i, j] - s
            for j in range(p):
                s = 0.0
                for q in range(m):
                    s += r2[q] * M[j, q]
                Pxd[i, j] = s
        # Pd = sym(M R~ M')
        for i in range(p):
            for j in range(m):
                s = 0.0
                for q in range(m):
                    s += M[i, q] * rt[q, j]
                MR[i, j] = s
        for i in range(p):
            for j in range(p):
                s = 0.0
                for q in range(m):
                    s += MR[i, q] * M[j, q]
                Pd[i, j] = s
        for i in range(p):
            for j in range(i):
                v = 0.5 * (Pd[i, j] + Pd[j, i])
                Pd[i, j] = v
                Pd[j, i] = v
        # (27), (30): d = M (y - C x), x = x + K (innov - H d)
        for i in range(m):
            s = y[k, i]
            for q in range(n):
                s -= C[i, q] * x[q]
            innov[i] = s
        for i in range(p):
            s = 0.0
            for q in range(m):
                s += M[i, q] * innov[q]
            d[i] = s
        for i in range(m):
            s = innov[i]
            for q in range(p):
                s -= H[i, q] * d[q]
            r2[i] = s
        for i in range(n):
            s = 0.0
            for q in range(m):
                s += K[i, q] * r2[q]
            x[i] += s
            x_hat[k, i] = x[i]
        for i in range(p):
            d_hat[k, i] = d[i]
        # (23) x = A x + G d
        for i in range(n):
            s = 0.0
            for q in range(n):
                s += A[i, q] * x[q]
            for q in range(p):
                s += G[i, q] * d[q]
            xn[i] = s
        for i in range(n):
            x[i] = xn[i]
        # (24) P = sym(A Px A' + cross + cross' + G Pd G' + Q), cross = A Pxd G'
        for i in range(n):
            for j in range(n):
                s = 0.0
                for q in range(n):
                    s += A[i, q] * Px[q, j]
                AP[i, j] = s
            for j in range(p):
                t = 0.0
                for q in range(n):
                    t += A[i, q] * Pxd[q, j]
                AX[i, j] = t
            for j in range(p):
                s = 0.0
                for q in range(p):
                    s += G[i, q] * Pd[q, j]
                GP[i, j] = s
        for i in range(n):
            for j in range(n):
                s = 0.0
                for q in range(n):
                    s += AP[i, q] * A[j, q]
                c1 = 0.0
                g1 = 0.0
                for q in range(p):
                    c1 += AX[i, q] * G[j, q]
                    g1 += GP[i, q] * G[j, q]
                cross[i, j] = c1
                Pn[i, j] = s + g1 + Q[i, j]
        for i in range(n):
            for j in range(n):
                P[i, j] = Pn[i, j] + cross[i, j] + cross[j, i]
        for i in range(n):
            for j in range(i):
                v = 0.5 * (P[i, j] + P[j, i])
                P[i, j] = v
                P[j, i] = v
    return -1


@functools.cache
def _compiled(name: str) -> Callable[..., Any]:
    numba = _numba()
    if numba is None:
        raise RuntimeError("numba is not available (ROADBENCH_NUMBA=0 or not installed)")
    py = {"modal_pass": _modal_pass_py, "horner_pair": _horner_pair_py,
          "wheelbase_energy": _wheelbase_energy_py, "mve_loop": _mve_loop_py}[name]
    # fastmath (reassociation) for the vectorised loops; the MVE loop keeps IEEE
    # semantics, so its positive-definiteness check also sees a NaN
    return numba.njit(cache=True, fastmath=name != "mve_loop", nogil=True)(py)


def modal_pass(
    y: np.ndarray, lr: np.ndarray, li: np.ndarray, ur: np.ndarray, ui: np.ndarray,
    x0r: np.ndarray, x0i: np.ndarray, cr: np.ndarray, ci: np.ndarray, dout: np.ndarray,
    meas: np.ndarray, weights: np.ndarray, store: bool,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Compiled modal pass (see ``_modal_pass_py``): J1 (B,) and, with ``store``, the
    outputs (N, Q, B)."""
    n = y.shape[0]
    Q, B = cr.shape[1], cr.shape[2]
    out = np.empty((n, Q, B)) if store else np.empty((1, Q, B))
    c = np.ascontiguousarray
    j1 = _compiled("modal_pass")(
        c(y), c(lr), c(li), c(ur), c(ui), c(x0r), c(x0i), c(cr), c(ci), c(dout), c(meas),
        c(weights), out, bool(store),
    )
    return j1, (out if store else None)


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
    _compiled("wheelbase_energy")(road, int(i0), float(frac), int(n_ov),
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


_NAMES = ("modal_pass", "horner_pair", "wheelbase_energy", "mve_loop")


def preload(freeze: bool = False) -> int:
    """Load every compiled overload of the kernels that numba's cache index holds (no
    compilation when the cache is current), e.g. in a worker server before it forks.
    ``freeze``: afterwards the kernels neither read nor write cache files (a new
    signature compiles in memory only). Returns how many overloads were loaded; 0
    without numba. Uses numba's cache internals, and does nothing if they differ."""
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
        if freeze:
            disp._cache = NullCache()
    return n
