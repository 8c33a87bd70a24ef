"""Solvers of the symmetric positive-definite systems of the posterior-mean smoothers
(:mod:`roadbench.estimation.oneroad`, :mod:`roadbench.estimation.liftoff`), each given
the matrix as a function ``matvec``: preconditioned conjugate gradients (:func:`pcg`) and a
dense Cholesky solve (:func:`dense_solve`) for systems the conjugate gradients do not
bring to their tolerance.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

__all__ = ["DENSE_LIMIT", "dense_solve", "pcg"]

#: Unknowns up to which ``solver="auto"`` falls back on the dense solve (its matrix:
#: 8 dim^2 bytes, 1.2 GB at the limit, twice that at the peak while it is symmetrised;
#: its cost: dim products and a Cholesky factorisation).
DENSE_LIMIT = 12_000


def dense_solve(matvec, rhs: np.ndarray, dim: int) -> np.ndarray:
    """The solution of ``M theta = rhs``, ``M`` symmetric positive definite given by
    ``matvec``: built column by column, symmetrised, Cholesky-factorised (LAPACK), one
    step of iterative refinement."""
    mat = np.empty((dim, dim))
    e = np.zeros(dim)
    for i in range(dim):
        e[i] = 1.0
        mat[:, i] = matvec(e)
        e[i] = 0.0
    mat += mat.T  # symmetrised in place (numpy buffers the overlapping transpose)
    mat *= 0.5
    factor = scipy.linalg.cho_factor(mat, overwrite_a=True, check_finite=False)
    theta = scipy.linalg.cho_solve(factor, rhs, check_finite=False)
    return theta + scipy.linalg.cho_solve(factor, rhs - matvec(theta), check_finite=False)


def pcg(matvec, b: np.ndarray, precond, tol: float, max_iter: int,
        x0: np.ndarray | None) -> tuple[np.ndarray, int, float]:
    """Preconditioned conjugate gradients for ``M x = b`` (``matvec``, ``precond``:
    functions of a vector): the solution, the iterations taken and the final relative
    residual; stops at ``tol`` or ``max_iter``, the residual recomputed every 50
    iterations (rounding drift)."""
    x = np.zeros_like(b) if x0 is None else np.asarray(x0, float).copy()
    r = b - matvec(x) if x0 is not None else b.copy()
    bnorm = float(np.linalg.norm(b)) or 1.0
    z = precond(r)
    p = z.copy()
    rz = float(r @ z)
    res = float(np.linalg.norm(r)) / bnorm
    it = 0
    while res > tol and it < max_iter:
        ap = matvec(p)
        alpha = rz / float(p @ ap)
        x += alpha * p
        r -= alpha * ap
        it += 1
        if it % 50 == 0:  # refresh the residual (rounding drift)
            r = b - matvec(x)
        res = float(np.linalg.norm(r)) / bnorm
        z = precond(r)
        rz_new = float(r @ z)
        p = z + (rz_new / rz) * p
        rz = rz_new
    return x, it, res
