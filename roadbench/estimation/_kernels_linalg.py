"""Batched dense linear algebra kernels (numba sources, compiled by
:mod:`roadbench.estimation._kernels` with IEEE semantics): the structure-preserving doubling
algorithm (SDA) for the steady prior covariance, and the scaling-and-squaring Pade (13, 13)
matrix exponential."""

from __future__ import annotations

import numpy as np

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
