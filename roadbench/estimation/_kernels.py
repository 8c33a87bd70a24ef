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

__all__ = [
    "numba_enabled", "modal_pass", "horner_pair", "wheelbase_energy", "mve_loop", "sda",
    "expm",
]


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


def _modal_pass_py(y, lr, li, ur, ui, x0r, x0i, cr, ci, dout, meas, weights, out, store,
                   skip, wb, i0, frac, sos, h, wout):
    """One pass over the window for S modes x B candidates (time outer, candidates inner).

    ``y`` (N, m) data; ``lr``, ``li`` (S, B) poles; ``ur``, ``ui`` (m, S, B) modal drive
    of ``y``; ``x0r``, ``x0i`` (S, B) modal start; ``cr``, ``ci`` (S, Q, B) output
    coefficients (Re(c xi)); ``dout`` (m, Q, B) direct term; ``meas`` (N, q2) target with
    ``weights`` (q2,). Writes the outputs from column ``skip`` on (N, Q - skip, B) into
    ``out`` if ``store``; returns
    J1 (B,) of the first q2 outputs. With ``wb`` it also writes into ``wout`` (B,) the
    wheelbase energy of ``_wheelbase_energy_py`` from outputs ``q2`` (front road input)
    and ``q2 + 1`` (rear), without storing them: ``e_k`` is formed as soon as the rear
    sample ``k + i0 + 1`` exists (the front ones wait in a ring buffer), ``e_k - e_0`` is
    filtered from rest, and the mean is removed afterwards by linearity: with ``h`` the
    filter's response to ones from ``zi`` (its steady step state) and
    ``mu' = mean(e) - e_0``, ``sum (g - mu' h)^2 = sum g^2 - 2 mu' sum g h + mu'^2 sum h^2``
    (shifted by ``e_0``, the expansion does not cancel the way it would about 0).
    The per-sample loops run over flattened (S B) and (Q B) rows wherever the sums allow
    it (few long loops, not many of length B), three channels or two modes per sweep
    with the partial sum in a register; the terms are added in the plain order (direct
    term over j, then the modes over s; the state's product, then its drive over j),
    fastmath may still contract or reorder them.
    """
    n, m = y.shape
    S, B = lr.shape
    Q = cr.shape[1]
    q2 = meas.shape[1]
    SB = S * B
    QB = Q * B
    lrf = lr.reshape(SB)
    lif = li.reshape(SB)
    urf = ur.reshape(m, SB)
    uif = ui.reshape(m, SB)
    df = dout.reshape(m, QB)
    xr = x0r.copy().reshape(SB)
    xi = x0i.copy().reshape(SB)
    acc = np.empty(QB)
    nr = np.empty(SB)
    ni = np.empty(SB)
    j1 = np.zeros(B)
    m3 = m - m % 3
    S2 = S - S % 2
    # wheelbase state: ring of front inputs, previous rear input, filter sections, sums
    n_ov = h.size
    ring = i0 + 2
    fbuf = np.zeros((ring if wb else 1, B))
    prev = np.zeros(B)
    e0 = np.zeros(B)
    ns = sos.shape[0]
    z0 = np.zeros((ns, B))
    z1 = np.zeros((ns, B))
    xw = np.empty(B)
    gg = np.zeros(B)
    gh = np.zeros(B)
    se = np.zeros(B)
    gw = 1.0 - frac
    fq = q2 * B
    rq = (q2 + 1) * B
    for k in range(n):
        if m3:
            y0, y1, y2 = y[k, 0], y[k, 1], y[k, 2]
            for i in range(QB):
                acc[i] = ((0.0 + df[0, i] * y0) + df[1, i] * y1) + df[2, i] * y2
        else:
            for i in range(QB):
                acc[i] = 0.0
        for j in range(3, m3, 3):
            y0, y1, y2 = y[k, j], y[k, j + 1], y[k, j + 2]
            for i in range(QB):
                acc[i] = ((acc[i] + df[j, i] * y0) + df[j + 1, i] * y1) + df[j + 2, i] * y2
        for j in range(m3, m):
            yj = y[k, j]
            for i in range(QB):
                acc[i] += df[j, i] * yj
        for q in range(Q):
            a0 = q * B
            for s in range(0, S2, 2):
                o0 = s * B
                o1 = o0 + B
                for b in range(B):
                    acc[a0 + b] = ((acc[a0 + b] + (cr[s, q, b] * xr[o0 + b]
                                                   - ci[s, q, b] * xi[o0 + b]))
                                   + (cr[s + 1, q, b] * xr[o1 + b]
                                      - ci[s + 1, q, b] * xi[o1 + b]))
            for s in range(S2, S):
                o = s * B
                for b in range(B):
                    acc[a0 + b] += cr[s, q, b] * xr[o + b] - ci[s, q, b] * xi[o + b]
        if m3:
            y0, y1, y2 = y[k, 0], y[k, 1], y[k, 2]
            for i in range(SB):
                nr[i] = (((lrf[i] * xr[i] - lif[i] * xi[i]) + urf[0, i] * y0)
                         + urf[1, i] * y1) + urf[2, i] * y2
                ni[i] = (((lrf[i] * xi[i] + lif[i] * xr[i]) + uif[0, i] * y0)
                         + uif[1, i] * y1) + uif[2, i] * y2
        else:
            for i in range(SB):
                nr[i] = lrf[i] * xr[i] - lif[i] * xi[i]
                ni[i] = lrf[i] * xi[i] + lif[i] * xr[i]
        for j in range(3, m3, 3):
            y0, y1, y2 = y[k, j], y[k, j + 1], y[k, j + 2]
            for i in range(SB):
                nr[i] = ((nr[i] + urf[j, i] * y0) + urf[j + 1, i] * y1) + urf[j + 2, i] * y2
                ni[i] = ((ni[i] + uif[j, i] * y0) + uif[j + 1, i] * y1) + uif[j + 2, i] * y2
        for j in range(m3, m):
            yj = y[k, j]
            for i in range(SB):
                nr[i] += urf[j, i] * yj
                ni[i] += uif[j, i] * yj
        for i in range(SB):
            xr[i] = nr[i]
            xi[i] = ni[i]
        for q in range(q2):
            mk = meas[k, q]
            wq = weights[q]
            a0 = q * B
            for b in range(B):
                e = acc[a0 + b] - mk
                j1[b] += wq * e * e
        if store:
            ok = out[k].reshape(QB - skip * B)
            for i in range(skip * B, QB):
                ok[i - skip * B] = acc[i]
        if wb:
            kk = k - i0 - 1  # the e index completed by this rear sample
            if kk >= 0 and kk < n_ov:
                slot = kk % ring
                for b in range(B):
                    xw[b] = fbuf[slot, b] - (gw * prev[b] + frac * acc[rq + b])
                if kk == 0:
                    for b in range(B):
                        e0[b] = xw[b]
                hk = h[kk]
                for b in range(B):
                    se[b] += xw[b]
                    xw[b] -= e0[b]
                for s in range(ns):
                    s0, s1, s2, s4, s5 = sos[s, 0], sos[s, 1], sos[s, 2], sos[s, 4], sos[s, 5]
                    for b in range(B):
                        xb = xw[b]
                        yv = s0 * xb + z0[s, b]
                        z0[s, b] = s1 * xb - s4 * yv + z1[s, b]
                        z1[s, b] = s2 * xb - s5 * yv
                        xw[b] = yv
                for b in range(B):
                    gg[b] += xw[b] * xw[b]
                    gh[b] += xw[b] * hk
            slot = k % ring
            for b in range(B):
                fbuf[slot, b] = acc[fq + b]
                prev[b] = acc[rq + b]
    if wb:
        hh = 0.0
        for kk in range(n_ov):
            hh += h[kk] * h[kk]
        for b in range(B):
            mu = se[b] / n_ov - e0[b]
            wout[b] = max(gg[b] - 2.0 * mu * gh[b] + mu * mu * hh, 0.0)
    return j1


def _horner_pair_py(y, lr, li):
    """z-transforms of the rows of ``y`` (n, m) at poles ``lam = lr + i li`` (A,):
    ``Y = sum_k lam^k y_k`` and ``Yrev = sum_k lam^(n-1-k) y_k``, as real and imaginary
    parts (m, A) each, by Horner's scheme (backward and forward). Four time steps per
    sweep over the poles, the accumulators in registers (the same operations in the
    same order as one step per sweep)."""
    n, m = y.shape
    na = lr.size
    fr = np.zeros((m, na))
    fi = np.zeros((m, na))
    rr = np.zeros((m, na))
    ri = np.zeros((m, na))
    n4 = n - n % 4
    for j in range(m):
        for k in range(0, n4, 4):
            # forward: Yrev <- Yrev * lam + y_k ; backward: Y <- Y * lam + y_(n-1-k)
            f0, f1, f2, f3 = y[k, j], y[k + 1, j], y[k + 2, j], y[k + 3, j]
            kb = n - 1 - k
            b0, b1, b2, b3 = y[kb, j], y[kb - 1, j], y[kb - 2, j], y[kb - 3, j]
            for a in range(na):
                L = lr[a]
                Im = li[a]
                r = rr[j, a]
                i = ri[j, a]
                t = r * L - i * Im + f0
                i = r * Im + i * L
                r = t
                t = r * L - i * Im + f1
                i = r * Im + i * L
                r = t
                t = r * L - i * Im + f2
                i = r * Im + i * L
                r = t
                t = r * L - i * Im + f3
                i = r * Im + i * L
                rr[j, a] = t
                ri[j, a] = i
                r = fr[j, a]
                i = fi[j, a]
                t = r * L - i * Im + b0
                i = r * Im + i * L
                r = t
                t = r * L - i * Im + b1
                i = r * Im + i * L
                r = t
                t = r * L - i * Im + b2
                i = r * Im + i * L
                r = t
                t = r * L - i * Im + b3
                i = r * Im + i * L
                fr[j, a] = t
                fi[j, a] = i
        for k in range(n4, n):
            yf = y[k, j]
            yb = y[n - 1 - k, j]
            for a in range(na):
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
    ``zi * e_0`` (``sosfilt_zi``); ``road`` (N, 2, B), candidates last. Writes
    ``sum e_f²`` into ``out``. Time is the outer loop and the candidates the inner one
    (each candidate's sums in time order), so the filter's dependency chain runs on all
    candidates at once."""
    B = road.shape[2]
    ns = sos.shape[0]
    z0 = np.empty((ns, B))
    z1 = np.empty((ns, B))
    mean = np.zeros(B)
    first = np.empty(B)
    x = np.empty(B)
    ee = np.zeros(B)
    g = 1.0 - frac
    for k in range(n_ov):
        for b in range(B):
            mean[b] += road[k, 0, b] - (g * road[k + i0, 1, b] + frac * road[k + i0 + 1, 1, b])
    for b in range(B):
        mean[b] /= n_ov
        first[b] = road[0, 0, b] - (g * road[i0, 1, b] + frac * road[i0 + 1, 1, b])
        first[b] -= mean[b]
    for s in range(ns):
        for b in range(B):
            z0[s, b] = zi[s, 0] * first[b]
            z1[s, b] = zi[s, 1] * first[b]
    for k in range(n_ov):
        for b in range(B):
            x[b] = road[k, 0, b] - (g * road[k + i0, 1, b]
                                    + frac * road[k + i0 + 1, 1, b]) - mean[b]
        for s in range(ns):
            s0, s1, s2, s4, s5 = sos[s, 0], sos[s, 1], sos[s, 2], sos[s, 4], sos[s, 5]
            for b in range(B):
                xb = x[b]
                yv = s0 * xb + z0[s, b]
                z0[s, b] = s1 * xb - s4 * yv + z1[s, b]
                z1[s, b] = s2 * xb - s5 * yv
                x[b] = yv
        for b in range(B):
            ee[b] += x[b] * x[b]
    for b in range(B):
        out[b] = ee[b]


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


#: State dimension the SDA kernel is specialised for (the half-car's 8 states).
_SDA_N = 8


def _sda_py(a, g, h, tol, max_iter, conv):
    """The structure-preserving doubling iteration of ``engine.steady_prior_batch`` on a
    stack of B systems laid out batch-last: ``a``, ``g``, ``h`` (n, n, B), updated in
    place (``h`` ends as the steady prior covariance). Same formulas and association
    order as the numpy loop (``w = I + g h``, ``[wa, wg] = w⁻¹ [a, g]`` by LU with
    partial pivoting, ``h += (a' h) wa``, ``g += (a wg) a'``, ``a = a wa``, symmetrised;
    all systems iterate until all have converged); the systems are the inner loop (rows
    of length B), so the products vectorise across them. Writes ``conv`` (B,) and
    returns the number of iterations."""
    n = _SDA_N  # a compile-time constant: the k-loops unroll, the b-loops vectorise
    B = a.shape[2]
    w = np.empty((n, n, B))
    x = np.empty((n, 2 * n, B))  # [wa, wg]
    t = np.empty((n, n, B))
    u = np.empty((n, n, B))
    at = np.empty((n, n, B))
    dn = np.empty(B)
    hh = np.empty(B)
    it = 0
    while it < max_iter:
        it += 1
        for i in range(n):
            for j in range(n):
                at[i, j] = a[j, i]
        # w = I + g h; rhs [a, g]
        for i in range(n):
            for j in range(n):
                for b in range(B):
                    v = 0.0
                    for k in range(_SDA_N):
                        v += g[i, k, b] * h[k, j, b]
                    w[i, j, b] = v
                x[i, j] = a[i, j]
                x[i, n + j] = g[i, j]
            r = w[i, i]
            for b in range(B):
                r[b] += 1.0
        # LU with partial pivoting per system (rows of w and x swapped together)
        for b in range(B):
            for c in range(n):
                piv = c
                big = abs(w[c, c, b])
                for r_ in range(c + 1, n):
                    v = abs(w[r_, c, b])
                    if v > big:
                        big = v
                        piv = r_
                if piv != c:
                    for j in range(n):
                        v = w[c, j, b]
                        w[c, j, b] = w[piv, j, b]
                        w[piv, j, b] = v
                    for j in range(2 * n):
                        v = x[c, j, b]
                        x[c, j, b] = x[piv, j, b]
                        x[piv, j, b] = v
                inv = 1.0 / w[c, c, b]
                for r_ in range(c + 1, n):
                    f = w[r_, c, b] * inv
                    w[r_, c, b] = f
                    for j in range(c + 1, n):
                        w[r_, j, b] -= f * w[c, j, b]
        # forward (unit lower) and back substitution, vectorised over the systems
        for i in range(n):
            for q_ in range(i):
                p = w[i, q_]
                for j in range(2 * n):
                    r = x[i, j]
                    s = x[q_, j]
                    for b in range(B):
                        r[b] -= p[b] * s[b]
        for i in range(n - 1, -1, -1):
            for q_ in range(i + 1, n):
                p = w[i, q_]
                for j in range(2 * n):
                    r = x[i, j]
                    s = x[q_, j]
                    for b in range(B):
                        r[b] -= p[b] * s[b]
            p = w[i, i]
            for j in range(2 * n):
                r = x[i, j]
                for b in range(B):
                    r[b] /= p[b]
        # t = a' h; u = h + t wa
        for i in range(n):
            for j in range(n):
                for b in range(B):
                    v = 0.0
                    for k in range(_SDA_N):
                        v += at[i, k, b] * h[k, j, b]
                    t[i, j, b] = v
        for i in range(n):
            for j in range(n):
                for b in range(B):
                    v = 0.0
                    for k in range(_SDA_N):
                        v += t[i, k, b] * x[k, j, b]
                    u[i, j, b] = h[i, j, b] + v
        # t = a wg; w = g + t a'
        for i in range(n):
            for j in range(n):
                for b in range(B):
                    v = 0.0
                    for k in range(_SDA_N):
                        v += a[i, k, b] * x[k, _SDA_N + j, b]
                    t[i, j, b] = v
        for i in range(n):
            for j in range(n):
                for b in range(B):
                    v = 0.0
                    for k in range(_SDA_N):
                        v += t[i, k, b] * at[k, j, b]
                    w[i, j, b] = g[i, j, b] + v
        # a = a wa (into t)
        for i in range(n):
            for j in range(n):
                for b in range(B):
                    v = 0.0
                    for k in range(_SDA_N):
                        v += a[i, k, b] * x[k, j, b]
                    t[i, j, b] = v
        dn[:] = 0.0
        hh[:] = 0.0
        for i in range(n):
            for j in range(n):
                for b in range(B):
                    v = 0.5 * (u[i, j, b] + u[j, i, b])
                    d = v - h[i, j, b]
                    dn[b] += d * d
                    hh[b] += v * v
                    x[i, j, b] = v  # new h (x is free now)
                    x[i, n + j, b] = 0.5 * (w[i, j, b] + w[j, i, b])  # new g
        for i in range(n):
            for j in range(n):
                h[i, j] = x[i, j]
                g[i, j] = x[i, n + j]
                a[i, j] = t[i, j]
        done = True
        for b in range(B):
            conv[b] = np.sqrt(dn[b]) <= tol * np.sqrt(hh[b])
            done = done and conv[b]
        if done:
            break
    return it


#: Pade (13, 13) coefficients ``b_0 .. b_13`` and the 1-norm bound theta_13 below which
#: the approximant needs no scaling (Higham 2005, "The scaling and squaring method for
#: the matrix exponential revisited", table 2.3 and eq. 2.3).
_PADE13 = np.array([64764752532480000.0, 32382376266240000.0, 7771770303897600.0,
                    1187353796428800.0, 129060195264000.0, 10559470521600.0,
                    670442572800.0, 33522128640.0, 1323241920.0, 40840800.0, 960960.0,
                    16380.0, 182.0, 1.0])
_THETA13 = 5.371920351148152


def _expm_py(x, out, c):
    """``exp`` of each matrix of the stack ``x`` (n, n, B), batch-last, into ``out`` (same
    layout): scaling and squaring with the (13, 13) Pade approximant (Higham 2005),
    ``x / 2^s`` with the smallest ``s >= 0`` that brings its 1-norm to ``<= theta_13``
    (per system; no lower degrees, no norm-estimate refinement of ``s`` as scipy's
    Al-Mohy-Higham variant), ``(V - U) R = V + U`` by LU with partial pivoting per
    system, then ``s`` squarings. ``c`` = ``_PADE13``. The products and substitutions
    are rows over the systems (vectorised)."""
    n = x.shape[0]
    B = x.shape[2]

    def mm(p, q, r):  # r = p q for every system
        for i in range(n):
            for j in range(n):
                rr = r[i, j]
                for b in range(B):
                    rr[b] = 0.0
                for k in range(n):
                    pp = p[i, k]
                    qq = q[k, j]
                    for b in range(B):
                        rr[b] += pp[b] * qq[b]

    s = np.zeros(B, np.int64)
    scale = np.ones(B)
    smax = 0
    for b in range(B):
        nrm = 0.0
        for j in range(n):
            cs = 0.0
            for i in range(n):
                cs += abs(x[i, j, b])
            nrm = max(nrm, cs)
        if nrm > _THETA13:
            sb = int(np.ceil(np.log2(nrm / _THETA13)))
            s[b] = sb
            scale[b] = 2.0 ** (-sb)
            smax = max(smax, sb)
    a1 = np.empty((n, n, B))
    for i in range(n):
        for j in range(n):
            for b in range(B):
                a1[i, j, b] = x[i, j, b] * scale[b]
    a2 = np.empty((n, n, B))
    a4 = np.empty((n, n, B))
    a6 = np.empty((n, n, B))
    mm(a1, a1, a2)
    mm(a2, a2, a4)
    mm(a4, a2, a6)
    t = np.empty((n, n, B))
    u = np.empty((n, n, B))
    v = np.empty((n, n, B))
    w = np.empty((n, n, B))
    # U = a1 (a6 (b13 a6 + b11 a4 + b9 a2) + b7 a6 + b5 a4 + b3 a2 + b1 I),
    # V = a6 (b12 a6 + b10 a4 + b8 a2) + b6 a6 + b4 a4 + b2 a2 + b0 I
    for i in range(n):
        for j in range(n):
            for b in range(B):
                t[i, j, b] = c[13] * a6[i, j, b] + c[11] * a4[i, j, b] + c[9] * a2[i, j, b]
                w[i, j, b] = c[12] * a6[i, j, b] + c[10] * a4[i, j, b] + c[8] * a2[i, j, b]
    mm(a6, t, u)
    mm(a6, w, v)
    for i in range(n):
        for j in range(n):
            d1 = c[1] if i == j else 0.0
            d0 = c[0] if i == j else 0.0
            for b in range(B):
                u[i, j, b] += c[7] * a6[i, j, b] + c[5] * a4[i, j, b] + c[3] * a2[i, j, b] + d1
                v[i, j, b] += c[6] * a6[i, j, b] + c[4] * a4[i, j, b] + c[2] * a2[i, j, b] + d0
    mm(a1, u, t)  # t = U
    for i in range(n):
        for j in range(n):
            for b in range(B):
                w[i, j, b] = v[i, j, b] - t[i, j, b]
                u[i, j, b] = v[i, j, b] + t[i, j, b]
    # (V - U) R = V + U: LU with partial pivoting per system (w), R into u
    for b in range(B):
        for col in range(n):
            piv = col
            big = abs(w[col, col, b])
            for r_ in range(col + 1, n):
                val = abs(w[r_, col, b])
                if val > big:
                    big = val
                    piv = r_
            if piv != col:
                for j in range(n):
                    tmp = w[col, j, b]
                    w[col, j, b] = w[piv, j, b]
                    w[piv, j, b] = tmp
                    tmp = u[col, j, b]
                    u[col, j, b] = u[piv, j, b]
                    u[piv, j, b] = tmp
            inv = 1.0 / w[col, col, b]
            for r_ in range(col + 1, n):
                f = w[r_, col, b] * inv
                w[r_, col, b] = f
                for j in range(col + 1, n):
                    w[r_, j, b] -= f * w[col, j, b]
    for i in range(n):
        for q_ in range(i):
            p = w[i, q_]
            for j in range(n):
                r = u[i, j]
                sq = u[q_, j]
                for b in range(B):
                    r[b] -= p[b] * sq[b]
    for i in range(n - 1, -1, -1):
        for q_ in range(i + 1, n):
            p = w[i, q_]
            for j in range(n):
                r = u[i, j]
                sq = u[q_, j]
                for b in range(B):
                    r[b] -= p[b] * sq[b]
        p = w[i, i]
        for j in range(n):
            r = u[i, j]
            for b in range(B):
                r[b] /= p[b]
    for it in range(smax):  # squarings, each system as many as its scaling
        mm(u, u, t)
        for i in range(n):
            for j in range(n):
                for b in range(B):
                    if it < s[b]:
                        u[i, j, b] = t[i, j, b]
    for i in range(n):
        for j in range(n):
            for b in range(B):
                out[i, j, b] = u[i, j, b]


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
