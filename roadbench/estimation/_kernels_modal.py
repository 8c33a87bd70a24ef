"""The steady MVE engine's kernels (numba sources, compiled by
:mod:`roadbench.estimation._kernels`): the modal pass over a window for a batch of
candidates, the z-transform pair of the data at the candidates' poles, and the energy of
the filtered wheelbase difference.

Pure Python on numpy arrays: :func:`roadbench.estimation._kernels._compiled` compiles each
one with ``numba.njit(cache=True)``; the numba cache is kept beside this file."""

from __future__ import annotations

import numpy as np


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
