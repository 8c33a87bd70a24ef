"""The steady MVE's modal fast path (:class:`roadbench.estimation.engine.SteadyMVE`):
the refined start in closed form from the z-transforms of the start window at the
filter's poles, then one pass over the window of the modal recursions, compiled
(``roadbench.estimation._kernels``) or in numpy (:func:`modal_recursion`); the engine's
module docstring, steps 3 and 4."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from roadbench.estimation import _kernels

__all__ = ["modal_recursion"]

_STRIDE = 16  # block length of modal_recursion's strided scan


def _t(x: np.ndarray) -> np.ndarray:
    return np.swapaxes(x, -1, -2)


def modal_recursion(
    lam: np.ndarray, drive: np.ndarray, x0: np.ndarray, stride: int = 16
) -> np.ndarray:
    """States ``x_k`` (N, A) of ``x_{k+1} = lam * x_k + drive_k`` from ``x_0 = x0`` for A
    independent scalar (complex) recursions at once; ``drive`` (N, A) is time-major.

    A strided scan: a Python loop over blocks of ``stride`` samples carries the state
    with ``lam^stride``; the samples inside the blocks are then filled in vectorised
    over all blocks. Same arithmetic as the plain recursion up to round-off (stable for
    ``|lam| <= 1``); a few times faster than one ``lfilter`` call per recursion.
    """
    n, na = drive.shape
    T = max(1, int(stride))
    nb = -(-n // T)
    if nb * T != n:
        padded = np.zeros((nb * T, na), complex)
        padded[:n] = drive
        drive = padded
    blocks = drive.reshape(nb, T, na)
    agg = blocks[:, 0, :].copy()  # Horner: sum_j lam^(T-1-j) drive_(bT+j)
    for j in range(1, T):
        agg *= lam
        agg += blocks[:, j, :]
    lam_t = lam**T
    out = np.empty((nb, T, na), complex)
    c = np.array(x0, dtype=complex)
    first = out[:, 0, :]
    for b in range(nb):
        first[b] = c
        c = lam_t * c + agg[b]
    for t in range(1, T):
        np.multiply(out[:, t - 1, :], lam, out=out[:, t, :])
        out[:, t, :] += blocks[:, t - 1, :]
    return out.reshape(nb * T, na)[:n]


@dataclass(frozen=True)
class _Steady:
    """Per-candidate steady filter data (stacked over the batch)."""

    C: np.ndarray
    H: np.ndarray
    F: np.ndarray
    Bf: np.ndarray
    Out: np.ndarray  # (B, q, 8): outputs (set II, then road input if asked) from z_k
    Dout: np.ndarray  # (B, q, m): ... and from y_k
    Pi: np.ndarray  # (B, m, m): residual weight, Pi H = 0
    ok: np.ndarray  # (B,) bool


class ModalPath:
    """The modal fast path of :class:`~roadbench.estimation.engine.SteadyMVE` (its base:
    the methods read the engine's window, ``_y``, ``_y_pad``, ``_n1``, ``_block``,
    ``_ystart_T``, the target ``measured`` and ``weights``, and the prior ``x0``,
    ``_p0inv``)."""

    def _start_transforms(self, la: np.ndarray) -> np.ndarray:
        """``[Y(la), Yrev(la)]`` (A, 2m) of the start window (numpy path): powers la^k
        (k < n1) built by blocks, la^(T j + r) = (la^T)^j la^r, then one real product with
        ``[y, y reversed]``."""
        T, n1, na = self._block, self._n1, la.size
        lo = np.empty((T, na), complex)
        lo[0] = 1.0
        lo[1:] = la
        np.cumprod(lo, axis=0, out=lo)
        hi = np.empty((n1 // T, na), complex)
        hi[0] = 1.0
        hi[1:] = lo[-1] * la
        np.cumprod(hi, axis=0, out=hi)
        powers = (hi[:, None, :] * lo[None, :, :]).reshape(n1, na)  # time-major
        return (self._ystart_T @ powers.view(float)).view(complex).T

    def modal(
        self, st: _Steady, lam: np.ndarray, V: np.ndarray, idx: np.ndarray, store: bool = True,
        skip: int = 0, U: np.ndarray | None = None,
        wheelbase: tuple[int, float, np.ndarray, np.ndarray] | None = None,
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray, np.ndarray | None]:
        """The modal fast path for candidates ``idx`` (all with a stable, diagonalisable F):
        J1 (b,), the outputs (b, N, q - skip) if ``store`` (else None; the first ``skip``
        output columns left out), ``z0*`` (b, 8) and, with ``wheelbase`` (compiled path
        only; nothing stored then), the wheelbase energy (b,) in m² (else None).

        The pass over the window is compiled (``roadbench.estimation._kernels``) when
        numba is available, else numpy (a strided scan and real matrix products); the two
        agree to round-off (tests)."""
        n1 = self._n1
        nb = idx.size
        lam, V = lam[idx], V[idx]
        U = np.linalg.inv(V) if U is None else U[idx]  # U = V^-1 (given by run())
        ub = U @ st.Bf[idx]  # (b, 8, m): modal drive of y
        cm = st.C[idx] @ V  # (b, m, 8)
        om = st.Out[idx] @ V  # (b, q, 8)
        # Active modes: one of each complex pair (imag > 0, counted twice) and real ones.
        weight = np.where(lam.imag > 0, 2.0, 1.0)
        neg_b, neg_i = np.nonzero(lam.imag < 0)  # partner: neg_i - 1 (_pairs_adjacent)
        ab, ai = np.nonzero(lam.imag >= 0)
        la = lam[ab, ai]  # (A,)
        # z-transforms of the start window at the poles: Y(la) = sum_k la^k y_k and
        # Yrev(la) = sum_k la^(n1-1-k) y_k (k < n1).
        m = self._y.shape[1]
        compiled = _kernels.numba_enabled()
        if compiled:
            zf, zr = _kernels.horner_pair(self._y[:n1], la)
            zz = np.concatenate([zf, zr], axis=1)  # (A, 2m)
        else:
            zz = self._start_transforms(la)
        zy = np.zeros((nb, 8, m), complex)
        zy[ab, ai] = zz[:, :m]
        zy[neg_b, neg_i] = np.conj(zy[neg_b, neg_i - 1])
        xiN = np.zeros((nb, 8), complex)  # zero-start modal state at k = n1
        xiN[ab, ai] = np.einsum("am,am->a", ub[ab, ai], zz[:, m:])
        xiN[neg_b, neg_i] = np.conj(xiN[neg_b, neg_i - 1])
        # Closed forms (module docstring): X_ij = sum_{k<n1} lam_i^k xi0_{j,k},
        # W = U' (Omega o Gm) U, b = U' beta, z0* = (P0^-1 + W)^-1 (P0^-1 x0 + b).
        lil = lam[:, :, None] * lam[:, None, :]
        ubzy = np.einsum("bjm,bim->bij", ub, zy)  # (UBf)_j . Y(lam_i)
        lam_n = lam**n1
        one_lil = 1.0 - lil
        X = (lam[:, :, None] * ubzy - lam_n[:, :, None] * xiN[:, None, :]) / one_lil
        cpi = _t(cm) @ st.Pi[idx]  # (b, 8, m)
        omega = cpi @ cm  # (b, 8, 8)
        beta = np.einsum("bim,bim->bi", cpi, zy) - np.einsum("bij,bij->bi", omega, X)
        # (lam_i lam_j)^n1: compiled path from lam^n1 (the complex power of the (b, 8, 8)
        # products is the dearer op; the two differ by ~1e-16 relative); the numpy path
        # keeps its arithmetic
        lil_n = lam_n[:, :, None] * lam_n[:, None, :] if compiled else lil**n1
        gm = (1.0 - lil_n) / one_lil
        W = (_t(U) @ (omega * gm) @ U).real
        bvec = np.einsum("bji,bj->bi", U, beta).real
        rhs = (self._p0inv @ self.x0)[None, :] + bvec
        z0 = np.linalg.solve(self._p0inv[None] + 0.5 * (W + _t(W)), rhs[..., None])[..., 0]
        xi0 = np.einsum("bij,bj->bi", U, z0)
        # One pass over the window: the modal recursions xi_{k+1} = lam xi_k + rho_k from
        # xi0, rho_k = (U Bf) y_k, and the outputs Re(sum_modes c xi_k) + Dout y_k.
        coef = weight[ab, ai][:, None] * om[ab, :, ai]  # (A, q)
        ubA = ub[ab, ai]  # (A, m)
        bounds = np.searchsorted(ab, np.arange(nb + 1))
        energy = None
        if compiled:
            j1, pred, energy = self._pass_compiled(
                la, ubA, xi0[ab, ai], coef, st.Dout[idx], ab, bounds,
                store and wheelbase is None, skip, wheelbase)
        else:
            if wheelbase is not None:
                raise ValueError("the fused wheelbase energy needs the compiled kernels")
            j1, pred = self._pass_numpy(la, ubA, xi0[ab, ai], coef, st.Dout[idx], bounds)
            pred = pred[:, :, skip:] if store else None
        return j1, pred, z0, energy

    def _pass_compiled(
        self, la: np.ndarray, ubA: np.ndarray, x0A: np.ndarray, coef: np.ndarray,
        dout: np.ndarray, ab: np.ndarray, bounds: np.ndarray, store: bool, skip: int = 0,
        wheelbase: tuple[int, float, np.ndarray, np.ndarray] | None = None,
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """The pass by the compiled kernel: modes laid out in slots (S, b), zero-padded
        where a candidate has fewer active modes (padding contributes exactly 0). The
        stored outputs (from column ``skip`` on) are a (b, N, q - skip) view of the
        kernel's candidates-last array (N, q - skip, b)."""
        nb = bounds.size - 1
        slot = np.arange(la.size) - bounds[ab]
        S = int(np.max(np.diff(bounds)))
        m, q = ubA.shape[1], coef.shape[1]
        lr, li = np.zeros((S, nb)), np.zeros((S, nb))
        lr[slot, ab], li[slot, ab] = la.real, la.imag
        ur, ui = np.zeros((S, m, nb)), np.zeros((S, m, nb))
        ur[slot, :, ab], ui[slot, :, ab] = ubA.real, ubA.imag
        x0r, x0i = np.zeros((S, nb)), np.zeros((S, nb))
        x0r[slot, ab], x0i[slot, ab] = x0A.real, x0A.imag
        cr, ci = np.zeros((S, q, nb)), np.zeros((S, q, nb))
        cr[slot, :, ab], ci[slot, :, ab] = coef.real, coef.imag
        j1, out, energy = _kernels.modal_pass(
            self._y, lr, li, ur, ui, x0r, x0i, cr, ci, np.transpose(dout, (1, 2, 0)),
            self.measured, self.weights, store, skip, wheelbase,
        )
        return j1, (None if out is None else out.transpose(2, 0, 1)), energy

    def _pass_numpy(
        self, la: np.ndarray, ubA: np.ndarray, x0A: np.ndarray, coef: np.ndarray,
        dout: np.ndarray, bounds: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The pass in numpy: the strided scan :func:`modal_recursion` over the modal
        drives (one real product), the outputs as real products per candidate."""
        n_s = self._y.shape[0]
        nb = bounds.size - 1
        na, m = ubA.shape
        w_int = np.empty((m, na, 2))
        w_int[..., 0] = ubA.real.T
        w_int[..., 1] = ubA.imag.T
        drive = (self._y_pad @ w_int.reshape(m, 2 * na)).view(complex)  # (N', A): rho_k
        xi = modal_recursion(la, drive, x0A, _STRIDE)[:n_s]
        pred = np.matmul(self._y, _t(dout))  # (b, N, q): Dout y_k
        # Re(xi c) with xi viewed as interleaved (re, im) floats: one real product.
        q = coef.shape[1]
        c_int = np.empty((na, 2, q))
        c_int[:, 0] = coef.real
        c_int[:, 1] = -coef.imag
        xv = xi.view(float)  # (N, 2A)
        per = np.diff(bounds)
        if np.all(per == per[0]):  # the usual case: the same number of modes each
            k = 2 * int(per[0])
            pred += np.matmul(xv.reshape(n_s, nb, k).transpose(1, 0, 2), c_int.reshape(nb, k, q))
        else:
            for b in range(nb):
                r0, r1 = bounds[b], bounds[b + 1]
                pred[b] += xv[:, 2 * r0:2 * r1] @ c_int[r0:r1].reshape(-1, q)
        q2 = self.measured.shape[1]
        err = pred[:, :, :q2] - self.measured[None]
        j1 = np.einsum("bnq,bnq,q->b", err, err, self.weights)
        return j1, pred
