"""The time-varying MVE filter's kernel (numba source, compiled by
:mod:`roadbench.estimation._kernels` with IEEE semantics): ``mve.mve_filter``'s recursion
with the small matrix products written out."""

from __future__ import annotations

import numpy as np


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
