"""Minimum-variance unbiased joint input and state estimation (MVE) with direct feedthrough.

The filter of Gillijns and De Moor (2007), "Unbiased minimum-variance input and state
estimation for linear discrete-time systems with direct feedthrough", Automatica 43(5),
934–937 (doi:10.1016/j.automatica.2006.11.016), as summarised in section 3.5 of the paper
(docs/paper-notes.md; eqs. 20–32). For the time-invariant system

    x[k+1] = A x[k] + G d[k] + w[k],    y[k] = C x[k] + H d[k] + v[k],
    cov(w) = Q,  cov(v) = R,  rank H = p (the number of unknown inputs),

one step of the filter reads (``P`` is the prior ``P^x_{k|k-1}``):

    R~_k   = C P C' + R                                       (25)
    M_k    = (H' R~^-1 H)^-1 H' R~^-1                         (26)
    d_k    = M_k (y_k - C x_{k|k-1})                          (27)
    P^d_k  = (H' R~^-1 H)^-1                                  (28)
    K_k    = P C' R~^-1                                       (29)
    x_{k|k} = x_{k|k-1} + K_k (y_k - C x_{k|k-1} - H d_k)     (30)
    P^x_{k|k} = P - K_k (R~_k - H P^d_k H') K_k'              (31)
    P^xd_k = (P^dx_k)' = -K_k H P^d_k                         (32)
    x_{k+1|k} = A x_{k|k} + G d_k                             (23)
    P_{k+1|k} = [A G] [[P^x, P^xd], [P^dx, P^d]] [A G]' + Q   (24)

Checked by derivation (the innovation is ``e = C x~ + v`` with covariance ``R~``;
``M H = I`` makes ``d`` unbiased, ``L = K (I - H M)`` is the optimal state gain on the
residual ``(I - H M) e``, and eqs. 28, 31, 32 follow) and against public implementations
that cite Gillijns and De Moor (2007); the article itself was not at hand. The printed
eqs. 23–32 agree with both. Misprints in the paper's section 3.5:
below eq. (20) ``v_k`` is said to be in R^n (it is in R^m) and both covariances are
printed as ``E[w_k w^T] = Q_k`` (the second is ``E[v_k v_k^T] = R_k``); eq. (30) lacks its
closing parenthesis.

Conventions used here: ``x0``, ``P0`` are the prior of the first state *before* ``y[0]``
(``x_{0|-1}``, ``P^x_{0|-1}``); the paper's eqs. 21–22 call them ``x_0``, ``P_0``, and since
the time update (23) needs ``d_0``, which only exists once ``y_0`` has been used, the
recursion must start with the input estimate (25)–(28) at ``k = 0``. Outputs at step ``k``
are the filtered state ``x_{k|k}`` and the input ``d_k``, both using ``y[0..k]``.

Numerics: the covariances are propagated in a Joseph-like form that is positive
semi-definite by construction instead of the subtractive eq. (31): with the state gain
``L = K (I - H M)`` the joint error ``[x~_{k|k}; d~_k] = J x~_{k|k-1} - N v_k`` with
``J = [I - L C; -M C]`` and ``N = [L; M]``, so

    [[P^x, P^xd], [P^dx, P^d]] = J P J' + N R N'

which equals eqs. (28), (31), (32) exactly for the optimal gains (tested) and is a sum of
PSD terms for any gains. Every covariance is symmetrised, ``(P + P')/2``, after each update.

The covariance recursion does not depend on the data: :func:`mve_gains` returns the gain
sequence, :func:`steady_state_gains` iterates it to convergence, and
:func:`mve_filter_steady` runs the fixed-gain filter as a linear time-invariant system
without a Python loop over time (complex Schur form + ``scipy.signal.lfilter``).
:func:`mve_filter` (time-varying gains) and :func:`mve_filter_fixed` (fixed gains) are the
plain per-sample reference loops.

Units: whatever the model's are (SI in roadbench): ``x_hat`` in the state's units,
``d_hat`` in the input's (road displacement, m, for the half car), covariances in their
squares.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from roadbench.estimation._mve_input import _as_matrix, _check_data, _check_noise, _check_system

__all__ = [
    "MVEResult",
    "MVEGains",
    "SteadyGains",
    "FixedGainSystem",
    "mve_filter",
    "mve_gains",
    "mve_filter_fixed",
    "steady_state_gains",
    "fixed_gain_system",
    "mve_filter_steady",
]


# --------------------------------------------------------------------------- results
@dataclass(frozen=True)
class MVEResult:
    """Filter output for ``N`` samples.

    ``x_hat`` (N, n): filtered states ``x_{k|k}``; ``d_hat`` (N, p): inputs ``d_k``;
    ``Px`` (N, n, n), ``Pd`` (N, p, p), ``Pxd`` (N, n, p): their error covariances and
    cross covariance at each step, or ``None`` when not stored.
    """

    x_hat: np.ndarray
    d_hat: np.ndarray
    Px: np.ndarray | None = None
    Pd: np.ndarray | None = None
    Pxd: np.ndarray | None = None


@dataclass(frozen=True)
class MVEGains:
    """Data-independent gain sequence for ``N`` steps.

    ``M`` (N, p, m): input gains (eq. 26); ``K`` (N, n, m): state gains (eq. 29);
    ``P_prior`` (N, n, n): ``P^x_{k|k-1}``; ``Px``, ``Pd``, ``Pxd``: as in :class:`MVEResult`
    (the covariances are ``None`` unless stored).
    """

    M: np.ndarray
    K: np.ndarray
    P_prior: np.ndarray | None = None
    Px: np.ndarray | None = None
    Pd: np.ndarray | None = None
    Pxd: np.ndarray | None = None


@dataclass(frozen=True)
class SteadyGains:
    """Converged gains of the MVE recursion.

    ``M`` (p, m), ``K`` (n, m): the gains; ``P_prior``: ``P^x_{k|k-1}``; ``Px``, ``Pd``,
    ``Pxd``: the filtered covariances; ``n_iter``: iterations used; ``converged``: whether
    the relative gain change fell below the tolerance.
    """

    M: np.ndarray
    K: np.ndarray
    P_prior: np.ndarray
    Px: np.ndarray
    Pd: np.ndarray
    Pxd: np.ndarray
    n_iter: int
    converged: bool


@dataclass(frozen=True)
class FixedGainSystem:
    """The fixed-gain MVE as an LTI system from ``y`` to the estimates.

    With ``z_k = x_{k|k-1}``: ``z_{k+1} = F z_k + B y_k``,
    ``x_{k|k} = Cx z_k + Dx y_k``, ``d_k = Cd z_k + Dd y_k``.
    """

    F: np.ndarray
    B: np.ndarray
    Cx: np.ndarray
    Dx: np.ndarray
    Cd: np.ndarray
    Dd: np.ndarray


def _sym(P: np.ndarray) -> np.ndarray:
    return 0.5 * (P + P.T)


# --------------------------------------------------------------------------- one step
def _measurement_step(
    P: np.ndarray, C: np.ndarray, H: np.ndarray, R: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Eqs. (25)–(32) for a prior ``P``: returns ``M, K, Px, Pd, Pxd`` (Joseph-like form)."""
    n, p = P.shape[0], H.shape[1]
    PCt = P @ C.T
    r_tilde = _sym(C @ PCt + R)  # (25)
    try:
        chol = np.linalg.cholesky(r_tilde)  # R~ = Lc Lc'
    except np.linalg.LinAlgError:
        raise ValueError(
            "R~ = C P C' + R is not positive definite; R must be positive definite"
        ) from None
    # Whitened solves: w = Lc^-1 [H, C P], then R~^-1 [H, C P] = Lc^-T w.
    w = np.linalg.solve(chol, np.hstack([H, PCt.T]))
    rinv = np.linalg.solve(chol.T, w)
    hw = w[:, :p]
    pd_opt = _sym(np.linalg.inv(hw.T @ hw))  # (28): (H' R~^-1 H)^-1, used for M only
    M = pd_opt @ rinv[:, :p].T  # (26)
    K = rinv[:, p:].T  # (29): P C' R~^-1 (P symmetric)
    L = K - (K @ H) @ M  # state gain on the innovation, K (I - H M)
    # Joseph-like joint covariance of [x~_{k|k}; d~_k] = J x~_{k|k-1} - N v_k,
    # J = [I - L C; -M C], N = [L; M]; blocks written out.
    ilc = np.eye(n) - L @ C
    LR = L @ R
    Px = _sym(ilc @ P @ ilc.T + LR @ L.T)
    Pxd = LR @ M.T - ilc @ PCt @ M.T
    Pd = _sym(M @ r_tilde @ M.T)
    return M, K, Px, Pd, Pxd


def _time_update(
    A: np.ndarray, G: np.ndarray, Q: np.ndarray, Px: np.ndarray, Pd: np.ndarray,
    Pxd: np.ndarray,
) -> np.ndarray:
    """Eq. (24): the next prior ``P^x_{k+1|k}``, blocks of ``[A G] P_joint [A G]'`` written out."""
    cross = A @ Pxd @ G.T
    return _sym(A @ Px @ A.T + cross + cross.T + G @ Pd @ G.T + Q)


# --------------------------------------------------------------------------- reference loop
def mve_filter(
    A: np.ndarray,
    G: np.ndarray,
    C: np.ndarray,
    H: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    y: np.ndarray,
    x0: np.ndarray,
    P0: np.ndarray,
    *,
    store_cov: bool = False,
    compiled: bool = False,
) -> MVEResult:
    """Reference per-sample MVE loop with the full time-varying gains (eqs. 23–32).

    ``y`` (N, m) are the measurements, ``x0`` (n,) and ``P0`` (n, n) the prior of the
    state before ``y[0]``. Returns an :class:`MVEResult` with ``x_hat`` = ``x_{k|k}``
    (N, n) and ``d_hat`` = ``d_k`` (N, p) in the model's units, plus ``Px``, ``Pd``, ``Pxd``
    at every step if ``store_cov`` (memory N·(n² + p² + n p) floats).
    Raises ``ValueError`` if rank H < p. ``compiled=True`` runs the same recursion as a
    numba kernel (``roadbench.estimation._kernels.mve_loop``, equal to round-off, ~30x
    faster) when numba is available and ``store_cov`` is off.
    """
    A, G, C, H = _check_system(A, G, C, H)
    n, p = G.shape
    m = C.shape[0]
    Q, R = _check_noise(Q, R, n, m)
    y, x = _check_data(y, x0, m, n)
    P = _sym(_as_matrix("P0", P0, (n, n)))
    if compiled and not store_cov:
        from roadbench.estimation import _kernels
        if _kernels.numba_enabled():
            return MVEResult(*_kernels.mve_loop(A, G, C, H, Q, R, y, x, P))
    n_steps = y.shape[0]
    x_hat = np.empty((n_steps, n))
    d_hat = np.empty((n_steps, p))
    if store_cov:
        Px_all = np.empty((n_steps, n, n))
        Pd_all = np.empty((n_steps, p, p))
        Pxd_all = np.empty((n_steps, n, p))
    for k in range(n_steps):
        M, K, Px, Pd, Pxd = _measurement_step(P, C, H, R)
        innov = y[k] - C @ x
        d = M @ innov  # (27)
        x = x + K @ (innov - H @ d)  # (30)
        x_hat[k] = x
        d_hat[k] = d
        if store_cov:
            Px_all[k], Pd_all[k], Pxd_all[k] = Px, Pd, Pxd
        x = A @ x + G @ d  # (23)
        P = _time_update(A, G, Q, Px, Pd, Pxd)  # (24)
    if store_cov:
        return MVEResult(x_hat, d_hat, Px_all, Pd_all, Pxd_all)
    return MVEResult(x_hat, d_hat)


def mve_gains(
    A: np.ndarray,
    G: np.ndarray,
    C: np.ndarray,
    H: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    P0: np.ndarray,
    n_steps: int,
    *,
    store_cov: bool = False,
) -> MVEGains:
    """The data-independent gain sequence ``M_k`` (N, p, m) and ``K_k`` (N, n, m).

    Runs the covariance recursion of :func:`mve_filter` for ``n_steps`` steps from the
    prior ``P0``; with ``store_cov`` also returns ``P^x_{k|k-1}``, ``P^x_{k|k}``, ``P^d_k``
    and ``P^xd_k`` at every step.
    """
    A, G, C, H = _check_system(A, G, C, H)
    n, p = G.shape
    m = C.shape[0]
    Q, R = _check_noise(Q, R, n, m)
    P = _sym(_as_matrix("P0", P0, (n, n)))
    n_steps = int(n_steps)
    Ms = np.empty((n_steps, p, m))
    Ks = np.empty((n_steps, n, m))
    if store_cov:
        Pp_all = np.empty((n_steps, n, n))
        Px_all = np.empty((n_steps, n, n))
        Pd_all = np.empty((n_steps, p, p))
        Pxd_all = np.empty((n_steps, n, p))
    for k in range(n_steps):
        M, K, Px, Pd, Pxd = _measurement_step(P, C, H, R)
        Ms[k], Ks[k] = M, K
        if store_cov:
            Pp_all[k], Px_all[k], Pd_all[k], Pxd_all[k] = P, Px, Pd, Pxd
        P = _time_update(A, G, Q, Px, Pd, Pxd)
    if store_cov:
        return MVEGains(Ms, Ks, Pp_all, Px_all, Pd_all, Pxd_all)
    return MVEGains(Ms, Ks)


def mve_filter_fixed(
    A: np.ndarray,
    G: np.ndarray,
    C: np.ndarray,
    H: np.ndarray,
    M: np.ndarray,
    K: np.ndarray,
    y: np.ndarray,
    x0: np.ndarray,
) -> MVEResult:
    """Reference per-sample loop of eqs. (23), (27), (30) with fixed gains ``M``, ``K``.

    Returns ``x_hat`` (N, n) = ``x_{k|k}`` and ``d_hat`` (N, p) = ``d_k``; no covariances.
    """
    A, G, C, H = _check_system(A, G, C, H)
    n, p = G.shape
    m = C.shape[0]
    M = _as_matrix("M", M, (p, m))
    K = _as_matrix("K", K, (n, m))
    y, x = _check_data(y, x0, m, n)
    x_hat = np.empty((y.shape[0], n))
    d_hat = np.empty((y.shape[0], p))
    for k in range(y.shape[0]):
        innov = y[k] - C @ x
        d = M @ innov
        x = x + K @ (innov - H @ d)
        x_hat[k] = x
        d_hat[k] = d
        x = A @ x + G @ d
    return MVEResult(x_hat, d_hat)


# --------------------------------------------------------------------------- steady state
def steady_state_gains(
    A: np.ndarray,
    G: np.ndarray,
    C: np.ndarray,
    H: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    P0: np.ndarray | None = None,
    tol: float = 1e-12,
    max_iter: int = 1_000_000,
) -> SteadyGains:
    """Iterate the covariance recursion (eqs. 24–32) until the gains settle.

    Starts from the prior ``P0`` (default: ``Q``, or the identity if ``Q`` is zero) and
    stops when both relative gain changes, ``||M_k - M_{k-1}||_F / ||M_k||_F`` and the same
    for ``K``, are below ``tol`` (``||K||_F = 0`` counts as settled when ``K`` stops
    changing). Returns a :class:`SteadyGains` with the gains, the converged covariances and
    the number of iterations; ``converged`` is ``False`` if ``max_iter`` was reached.
    """
    A, G, C, H = _check_system(A, G, C, H)
    n, _ = G.shape
    m = C.shape[0]
    Q, R = _check_noise(Q, R, n, m)
    if int(max_iter) < 1:
        raise ValueError(f"max_iter must be at least 1, got {max_iter}")
    if P0 is None:
        P0 = Q if np.any(Q) else np.eye(n)
    P = _sym(_as_matrix("P0", P0, (n, n)))
    M_prev = K_prev = None
    converged = False
    n_iter = 0
    while n_iter < max_iter:
        n_iter += 1
        M, K, Px, Pd, Pxd = _measurement_step(P, C, H, R)
        if M_prev is not None:
            dm = np.linalg.norm(M - M_prev)
            dk = np.linalg.norm(K - K_prev)
            if dm <= tol * np.linalg.norm(M) and dk <= tol * max(np.linalg.norm(K), 1e-300):
                converged = True
                break
        M_prev, K_prev = M, K
        P = _time_update(A, G, Q, Px, Pd, Pxd)
    return SteadyGains(M, K, P, Px, Pd, Pxd, n_iter, converged)


def fixed_gain_system(
    A: np.ndarray, G: np.ndarray, C: np.ndarray, H: np.ndarray, M: np.ndarray, K: np.ndarray
) -> FixedGainSystem:
    """The fixed-gain filter as the LTI system of :class:`FixedGainSystem`.

    With ``L = K (I - H M)``: ``F = A - (A L + G M) C``, ``B = A L + G M``,
    ``Cx = I - L C``, ``Dx = L``, ``Cd = -M C``, ``Dd = M`` (eqs. 23, 27, 30 eliminated).
    The eigenvalues of ``F`` are the filter's poles.
    """
    A, G, C, H = _check_system(A, G, C, H)
    n, p = G.shape
    m = C.shape[0]
    M = _as_matrix("M", M, (p, m))
    K = _as_matrix("K", K, (n, m))
    L = K - (K @ H) @ M
    B = A @ L + G @ M
    return FixedGainSystem(
        F=A - B @ C, B=B, Cx=np.eye(n) - L @ C, Dx=L, Cd=-M @ C, Dd=M,
    )


def _lti_states(F: np.ndarray, B: np.ndarray, u: np.ndarray, z0: np.ndarray) -> np.ndarray:
    """States ``z_k`` (N, n) of ``z_{k+1} = F z_k + B u_k`` from ``z_0``, without a time loop.

    Complex Schur form ``F = U T U^H`` (unitary, so no ill-conditioned eigenvector basis):
    ``xi = U^H z`` obeys the triangular system ``xi_{k+1} = T xi_k + U^H B u_k``, solved
    from the last component up, each one a first-order recursion run by
    ``scipy.signal.lfilter`` (compiled) driven by the components already computed.
    """
    import scipy.linalg
    import scipy.signal
    n_steps = u.shape[0]
    if n_steps == 0:
        return np.empty((0, F.shape[0]))
    T, U = scipy.linalg.schur(F.astype(complex), output="complex")
    drive = u @ (U.conj().T @ B).T  # (N, n) complex
    xi0 = U.conj().T @ z0
    xi = np.empty((n_steps, F.shape[0]), dtype=complex)
    for i in range(F.shape[0] - 1, -1, -1):  # loop over modes, not time
        r = drive[:, i]
        if i + 1 < F.shape[0]:
            r = r + xi[:, i + 1:] @ T[i, i + 1:]
        # xi_i[k] = T_ii xi_i[k-1] + r[k-1], xi_i[0] = xi0_i: filter [xi0, r_0, ..., r_{N-2}]
        seq = np.concatenate([[xi0[i]], r[:-1]])
        xi[:, i] = scipy.signal.lfilter([1.0], [1.0, -T[i, i]], seq)
    return (xi @ U.T).real


def mve_filter_steady(
    A: np.ndarray,
    G: np.ndarray,
    C: np.ndarray,
    H: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    y: np.ndarray,
    x0: np.ndarray,
    P0: np.ndarray | None = None,
    *,
    gains: SteadyGains | None = None,
    tol: float = 1e-12,
    store_cov: bool = False,
) -> MVEResult:
    """MVE with fixed steady-state gains, vectorised over time (no Python time loop).

    Uses ``gains`` if given, else :func:`steady_state_gains` (``Q``, ``R``, ``P0``,
    ``tol``). Gives the same numbers as :func:`mve_filter_fixed` with those gains (to
    round-off). Returns ``x_hat`` (N, n) and ``d_hat`` (N, p); with ``store_cov`` the
    constant steady covariances, broadcast read-only to (N, ...).
    """
    A, G, C, H = _check_system(A, G, C, H)
    n, p = G.shape
    m = C.shape[0]
    y, x = _check_data(y, x0, m, n)
    if gains is None:
        gains = steady_state_gains(A, G, C, H, Q, R, P0, tol=tol)
    lti = fixed_gain_system(A, G, C, H, gains.M, gains.K)
    z = _lti_states(lti.F, lti.B, y, x)
    x_hat = z @ lti.Cx.T + y @ lti.Dx.T
    d_hat = z @ lti.Cd.T + y @ lti.Dd.T
    if not store_cov:
        return MVEResult(x_hat, d_hat)
    N = y.shape[0]
    return MVEResult(
        x_hat,
        d_hat,
        np.broadcast_to(gains.Px, (N, n, n)),
        np.broadcast_to(gains.Pd, (N, p, p)),
        np.broadcast_to(gains.Pxd, (N, n, p)),
    )
