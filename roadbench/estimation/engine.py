"""The fast MVE engine: the steady-gain MVE of many candidate vehicles at once.

The objectives (``roadbench.estimation.objectives``) score what this engine predicts;
the engine itself knows nothing of J1's channels' meaning, the frequencies or the
wheelbase, only the data, the covariances and the weighted target it is fitted to.

Fast path (:meth:`MVEObjective.__call__`, a whole population at once). The covariance
recursion of the MVE does not depend on the data, so per candidate it is solved once:

1. half-car matrices for all candidates at once (:func:`state_space_batch`), exact ZOH
   discretisation by one stacked matrix exponential;
2. the steady prior covariance by the structure-preserving doubling algorithm (SDA,
   quadratic convergence, ~20 stacked iterations; :func:`steady_prior_batch`) on the
   standard Kalman problem the MVE reduces to when rank H = p, then the steady gains
   (eqs. 25–29) and the fixed-gain filter as an LTI system (``mve.fixed_gain_system``);
3. the start: with steady gains from the task's prior mean, the initial-state error
   decays only with the filter's slowest pole (|λ| ≈ 0.998, ~600 samples) and triples
   the roughness error on a 40 m window. Instead the initial state is *refined* from the
   data: ``z0* = argmin (z0 - x0)' P0⁻¹ (z0 - x0) + Σ_k ν_k(z0)' Π ν_k(z0)`` with ``ν_k``
   the steady filter's innovations and ``Π`` the weight of their part not absorbed by the
   input estimate (``Π H = 0``). In the filter's modal coordinates every term is a
   closed form in the z-transforms of the data at the filter poles, so this costs no
   extra pass over the data;
4. one pass over the window: the filter's modal recursions (one per complex pole pair,
   all candidates at once, :func:`modal_recursion`) from the refined start, and the
   outputs as one real matrix product per candidate. With numba available this pass,
   the start window's z-transforms and the wheelbase term run as compiled kernels
   (``roadbench.estimation._kernels``: time outer, modes x candidates inner, J1 summed
   on the fly, nothing of size N x modes stored; for the objectives' usual shapes a
   generated version with every loop but the one over 16 candidates unrolled,
   ``roadbench.estimation._lane_source``); the numpy path above is the fallback
   (``ROADBENCH_NUMBA=0``) and the reference they are tested against.

The fast path is *exact* for the MVE with steady gains started at ``(z0*, P_ss)``: it
equals :meth:`MVEObjective.loop` with ``start="refined"`` (the per-sample loop of
``mve.mve_filter`` from that prior) to round-off. Against the plain loop from the task's
prior (``start="prior"``) it differs only in the start-up transient (tests measure it).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from roadbench.estimation import _kernels, mve
from roadbench.estimation.modal import _STRIDE, ModalPath, _Steady, _t, modal_recursion
from roadbench.physics.vehicle import CHANNELS, PARAMETER_NAMES, HalfCar, discretize

__all__ = [
    "START_WINDOW",
    "SteadyMVE",
    "state_space_batch",
    "measurement_batch",
    "discretize_batch",
    "steady_prior_batch",
    "modal_recursion",
    "damped_frequencies_batch",
]

#: Samples at the start of the window used to refine the initial state (rounded down to
#: a multiple of 64): ~4 time constants of the slowest filter pole at dt = 0.5 ms.
START_WINDOW = 2048


# --------------------------------------------------------------------------- batched model
def state_space_batch(params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Continuous half-car ``(A_c, G_c)`` for a stack of parameter vectors.

    ``params`` (B, 12) in ``PARAMETER_NAMES`` order (SI). Returns ``A_c`` (B, 8, 8) and
    ``G_c`` (B, 8, 2): the same matrices as ``HalfCar.state_space`` for each row.
    """
    p = np.atleast_2d(np.asarray(params, dtype=float))
    B = p.shape[0]
    Mv, Iv, m1, m2, ks1, cs1, ks2, cs2, kt1, kt2, a1, a2 = p.T

    def susp(k1: np.ndarray, k2: np.ndarray) -> np.ndarray:
        s = np.zeros((B, 4, 4))
        s[:, 0, 0] = k1 + k2
        s[:, 0, 1] = s[:, 1, 0] = k1 * a1 - k2 * a2
        s[:, 0, 2] = s[:, 2, 0] = -k1
        s[:, 0, 3] = s[:, 3, 0] = -k2
        s[:, 1, 1] = k1 * a1**2 + k2 * a2**2
        s[:, 1, 2] = s[:, 2, 1] = -k1 * a1
        s[:, 1, 3] = s[:, 3, 1] = k2 * a2
        s[:, 2, 2] = k1
        s[:, 3, 3] = k2
        return s

    stiff = susp(ks1, ks2)
    stiff[:, 2, 2] += kt1
    stiff[:, 3, 3] += kt2
    minv = 1.0 / np.column_stack([Mv, Iv, m1, m2])
    a = np.zeros((B, 8, 8))
    a[:, :4, :4] = -minv[:, :, None] * susp(cs1, cs2)
    a[:, :4, 4:] = -minv[:, :, None] * stiff
    a[:, 4:, :4] = np.eye(4)
    g = np.zeros((B, 8, 2))
    g[:, 2, 0] = minv[:, 2] * kt1  # as HalfCar: M^-1 F
    g[:, 3, 1] = minv[:, 3] * kt2
    return a, g


def measurement_batch(
    a: np.ndarray, g: np.ndarray, channels: Sequence[str]
) -> tuple[np.ndarray, np.ndarray]:
    """``(C, H)`` stacks (B, m, 8) and (B, m, 2) of the named channels (as
    ``HalfCar.measurement``) from continuous ``a`` (B, 8, 8), ``g`` (B, 8, 2)."""
    B = a.shape[0]
    c = np.zeros((B, len(channels), 8))
    h = np.zeros((B, len(channels), 2))
    for row, name in enumerate(channels):
        if name not in CHANNELS:
            raise ValueError(f"unknown channel {name!r}; known: {', '.join(CHANNELS)}")
        kind, idx = CHANNELS[name]
        if kind == "acc":
            c[:, row] = a[:, idx]
            h[:, row] = g[:, idx]
        else:
            c[:, row, 4 + idx] = 1.0
    return c, h


def discretize_batch(
    a: np.ndarray, g: np.ndarray, dt: float, compiled: bool | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold ``(A_d, G_d)`` stacks from ``a`` (B, n, n), ``g`` (B, n, p):
    one stacked matrix exponential of the augmented matrix (as
    ``roadbench.physics.lti.discretize``). ``compiled`` (default: numba available) takes
    the kernel ``_kernels.expm`` instead of ``scipy.linalg.expm`` (equal to round-off,
    tests)."""
    B, n, p = g.shape
    aug = np.zeros((B, n + p, n + p))
    aug[:, :n, :n] = a * dt
    aug[:, :n, n:] = g * dt
    if compiled is None:
        compiled = _kernels.numba_enabled()
    if compiled:
        e = _kernels.expm(aug)
    else:
        import scipy.linalg
        e = scipy.linalg.expm(aug)
    return e[:, :n, :n], e[:, :n, n:]


def damped_frequencies_batch(a: np.ndarray, count: int) -> np.ndarray:
    """The ``count`` lowest damped natural frequencies (Hz) of each ``a`` (B, n, n):
    imaginary parts of the eigenvalues above zero, ascending; missing ones (overdamped
    modes) are 0."""
    lam = np.linalg.eigvals(a)
    f = np.where(lam.imag > 1e-9, lam.imag / (2 * np.pi), np.inf)
    f = np.sort(f, axis=1)[:, :count]
    return np.where(np.isfinite(f), f, 0.0)


def _pairs_adjacent(lam: np.ndarray) -> np.ndarray:
    """(B,) bool: every eigenvalue with negative imaginary part directly follows its
    conjugate (LAPACK's order for real matrices), which the modal path relies on."""
    neg = lam.imag < 0
    prev = np.empty_like(lam)  # np.roll(lam, 1, axis=1)
    prev[:, 1:] = lam[:, :-1]
    prev[:, 0] = lam[:, -1]
    cp = np.conj(prev)
    # np.isclose(lam, cp, rtol=1e-12, atol=0) for finite values, without its overhead
    ok = ~neg | ((np.abs(lam - cp) <= 1e-12 * np.abs(cp)) & (prev.imag > 0))
    ok[:, 0] &= ~neg[:, 0]
    return ok.all(axis=1)


def _sym(x: np.ndarray) -> np.ndarray:
    return 0.5 * (x + _t(x))


def steady_prior_batch(
    A: np.ndarray, G: np.ndarray, C: np.ndarray, H: np.ndarray, Q: np.ndarray, R: np.ndarray,
    tol: float = 1e-14, max_iter: int = 60, compiled: bool | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Steady prior covariance ``P^x_{k|k-1}`` (B, n, n) of the MVE for stacked systems.

    With rank H = p the MVE is the Kalman filter of the reduced system
    ``Ā = A - G Hp C``, ``Q̄ = Q + G (H'R⁻¹H)⁻¹ G'`` with measurement information
    ``C' Π_R C``, ``Π_R = R⁻¹ - R⁻¹H (H'R⁻¹H)⁻¹ H'R⁻¹`` (``Hp`` the R-weighted
    pseudo-inverse of H). Its DARE ``P = Ā (P⁻¹ + C'Π_R C)⁻¹ Ā' + Q̄`` is solved by the
    structure-preserving doubling algorithm (Chu, Fan, Lin 2005), whose ``k``-th iterate
    equals the Riccati recursion from zero after ``2^k`` steps. Returns ``(P, converged)``
    with ``converged`` (B,) bool: relative change of the iterate below ``tol``.
    ``compiled`` (default: numba available) runs the iteration as the kernel
    ``_kernels.sda`` (same formulas and order; equal to round-off, tests).
    """
    n = A.shape[-1]
    rinv = np.linalg.inv(R)
    rih = rinv @ H  # (B, m, p)
    info_inv = np.linalg.inv(_t(H) @ rih)
    hp = info_inv @ _t(rih)
    abar = A - G @ (hp @ C)
    qbar = _sym(Q + G @ info_inv @ _t(G))
    pir = rinv - rih @ info_inv @ _t(rih)
    gs = _sym(_t(C) @ pir @ C)
    a, g, h = _t(abar), gs, qbar
    if compiled is None:
        compiled = _kernels.numba_enabled() and n == _kernels._SDA_N
    if compiled:  # the same iteration, batch-last and vectorised over the systems
        return _kernels.sda(a, g, h, tol, max_iter)
    eye = np.eye(n)
    converged = np.zeros(A.shape[0], dtype=bool)
    for _ in range(int(max_iter)):
        w = eye + g @ h
        sol = np.linalg.solve(w, np.concatenate([a, g], axis=-1))
        wa, wg = sol[..., :n], sol[..., n:]
        h_new = _sym(h + _t(a) @ h @ wa)
        g = _sym(g + a @ wg @ _t(a))
        a = a @ wa
        change = np.linalg.norm(h_new - h, axis=(1, 2))
        h = h_new
        converged = change <= tol * np.linalg.norm(h, axis=(1, 2))
        if converged.all():
            break
    return h, converged


class SteadyMVE(ModalPath):
    """The steady-gain MVE of one data set for a batch of candidate vehicles.

    ``y`` (N, m): the MVE's channels (set I) in SI units, ``dt`` (s) their step;
    ``target`` (N, q2): what the first q2 outputs are fitted to (the pre-filtered set
    II), with per-channel ``weights`` (q2,); ``Q``, ``R``: process and measurement
    noise covariances; ``x0``, ``P0``: the prior of the initial state; ``start_window``:
    samples used to refine the start (module docstring, step 3).

    :meth:`run` is the fast path for a batch of full parameter rows (B, 12);
    :meth:`loop_all` the per-sample reference for one. ``n_fallback`` counts the
    candidates whose filter was too close to defective for the modal path (they are
    computed by the exact loop instead).
    """

    def __init__(
        self,
        y: np.ndarray,
        dt: float,
        mve_channels: Sequence[str],
        objective_channels: Sequence[str],
        Q: np.ndarray,
        R: np.ndarray,
        x0: np.ndarray,
        P0: np.ndarray,
        target: np.ndarray,
        weights: np.ndarray,
        start_window: int = START_WINDOW,
    ) -> None:
        self.dt = float(dt)
        self.mve_channels = tuple(mve_channels)
        self.objective_channels = tuple(objective_channels)
        self._y = np.ascontiguousarray(y, dtype=float)
        n_pad = -(-self._y.shape[0] // _STRIDE) * _STRIDE
        self._y_pad = np.zeros((n_pad, self._y.shape[1]))
        self._y_pad[: self._y.shape[0]] = self._y
        n1 = max(1, min(int(start_window), self._y.shape[0]))
        self._block = min(64, n1)
        self._n1 = n1 - n1 % self._block
        ys = self._y[: self._n1]
        self._ystart_T = np.ascontiguousarray(np.hstack([ys, ys[::-1]]).T)
        self.measured = np.asarray(target, dtype=float)
        self.weights = np.asarray(weights, dtype=float)
        self.Q = np.asarray(Q, dtype=float)
        self.R = np.asarray(R, dtype=float)
        self.x0 = np.asarray(x0, dtype=float)
        self.P0 = np.asarray(P0, dtype=float)
        self._p0inv = np.linalg.inv(self.P0)
        self.n_fallback = 0

    def score(self, pred: np.ndarray) -> float:
        """Weighted squared error (J1) of one prediction (N, q2) against the target."""
        return float(np.sum(self.weights * np.sum((self.measured - pred) ** 2, axis=0)))

    def loop_all(
        self, params: np.ndarray, start: str
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Set II (N, q), road input (N, 2) in m, tyre forces (N, 2) in N of one candidate
        (full parameters (12,), ``PARAMETER_NAMES`` order) by the per-sample loop of
        ``mve.mve_filter``: ``start="prior"`` from ``(x0, P0)``, ``"refined"`` from
        ``(z0*, P_ss)`` by explicit sums over time (the reference for the fast path)."""
        values = map(float, np.ravel(params))
        veh = HalfCar.from_dict(dict(zip(PARAMETER_NAMES, values, strict=True)))
        A, G = discretize(*veh.state_space(), self.dt, hold="zoh")
        C, H = veh.measurement(list(self.mve_channels))
        if start == "prior":
            x0, P0 = self.x0, self.P0
        elif start == "refined":
            sg = mve.steady_state_gains(A, G, C, H, self.Q, self.R, self.P0, tol=1e-13)
            x0, P0 = self.refined_start_loop(A, G, C, H, sg), sg.P_prior
        else:
            raise ValueError(f"start must be 'prior' or 'refined', got {start!r}")
        res = mve.mve_filter(A, G, C, H, self.Q, self.R, self._y, x0, P0)
        C2, H2 = veh.measurement(list(self.objective_channels))
        force = np.array([veh.kt1, veh.kt2]) * (res.d_hat - res.x_hat[:, 6:8])
        return res.x_hat @ C2.T + res.d_hat @ H2.T, res.d_hat, force

    def refined_start_loop(self, A, G, C, H, sg: mve.SteadyGains) -> np.ndarray:
        """``z0*`` by explicit per-sample sums (reference for the closed forms)."""
        fg = mve.fixed_gain_system(A, G, C, H, sg.M, sg.K)
        zero = mve.mve_filter_fixed(A, G, C, H, sg.M, sg.K, self._y, np.zeros(8))
        n = self._y.shape[0]
        z = np.zeros((n, 8))
        z[1:] = zero.x_hat[:-1] @ A.T + zero.d_hat[:-1] @ G.T
        innov = self._y - z @ C.T
        rt = C @ sg.P_prior @ C.T + self.R
        rti = np.linalg.inv(rt)
        pi = rti - rti @ H @ np.linalg.inv(H.T @ rti @ H) @ H.T @ rti
        W = np.zeros((8, 8))
        b = np.zeros(8)
        cf = C.copy()
        for k in range(self._n1):
            W += cf.T @ pi @ cf
            b += cf.T @ (pi @ innov[k])
            cf = cf @ fg.F
        return np.linalg.solve(self._p0inv + W, self._p0inv @ self.x0 + b)

    def steady(self, params: np.ndarray, road: bool, force: bool) -> _Steady:
        ac, gc = state_space_batch(params)
        A, G = discretize_batch(ac, gc, self.dt)
        C, H = measurement_batch(ac, gc, self.mve_channels)
        C2, H2 = measurement_batch(ac, gc, self.objective_channels)
        P, ok = steady_prior_batch(A, G, C, H, self.Q, self.R)
        rt = _sym(C @ P @ _t(C) + self.R)
        rti = np.linalg.inv(rt)
        rtih = rti @ H
        pd = np.linalg.inv(_t(H) @ rtih)
        M = pd @ _t(rtih)  # (26)
        K = P @ _t(C) @ rti  # (29)
        L = K - (K @ H) @ M
        Bf = A @ L + G @ M
        F = A - Bf @ C
        cx, cd = np.eye(8) - L @ C, -M @ C
        out = C2 @ cx + H2 @ cd  # set II = C2 x_{k|k} + H2 d_k
        dout = C2 @ L + H2 @ M
        if road:  # d_k = -M C z_k + M y_k
            out = np.concatenate([out, cd], axis=1)
            dout = np.concatenate([dout, M], axis=1)
        if road and force:  # tyre forces kt_i (d_i - x_wi), x_{k|k} rows 6, 7
            kt = params[:, [PARAMETER_NAMES.index("kt1"), PARAMETER_NAMES.index("kt2")]]
            out = np.concatenate([out, kt[:, :, None] * (cd - cx[:, 6:8])], axis=1)
            dout = np.concatenate([dout, kt[:, :, None] * (M - L[:, 6:8])], axis=1)
        pi = rti - rtih @ pd @ _t(rtih)
        ok = ok & np.all(np.isfinite(F), axis=(1, 2))
        return _Steady(C, H, F, Bf, out, dout, pi, ok)

    def run(
        self, params: np.ndarray, road: bool, keep: bool, force: bool = True,
        road_only: bool = False,
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """J1 (B,); with ``road`` also the outputs (B, N, q + 2 [+ 2]): set II, the road
        input under both wheels (m) and, with ``force``, the tyre forces kt_i (d_i - x_wi)
        (N); with ``keep`` also ``z0*`` (B, 8). ``road_only`` leaves set II out of the
        outputs (B, N, 2 [+ 2]), which then need not be stored (J1 is summed anyway)."""
        return self._run(params, road, keep, force, road_only, None)[:3]

    def run_wheelbase(
        self, params: np.ndarray, wheelbase: tuple[int, float, np.ndarray, np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """J1 (B,) and the unnormalised wheelbase energy (B,) in m² of the road inputs
        (compiled kernel, ``wheelbase = (i0, frac, sos, h)``, see
        ``_kernels._modal_pass_py``), the road inputs not stored; the energy is NaN for
        candidates the exact loop took, whose road inputs (B, N, 2) are returned instead
        (None if there are none)."""
        j1, outs, _, energy = self._run(params, True, False, False, True, wheelbase)
        return j1, energy, outs

    def _run(
        self, params: np.ndarray, road: bool, keep: bool, force: bool, road_only: bool,
        wheelbase: tuple[int, float, np.ndarray, np.ndarray] | None,
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None, np.ndarray]:
        st = self.steady(params, road=road, force=force)
        q2 = len(self.objective_channels)
        skip = q2 if road and road_only else 0  # output columns not returned
        n_out = q2 + (2 + 2 * force if road else 0) - skip
        B = params.shape[0]
        n_s = self._y.shape[0]
        j1 = np.full(B, np.inf)
        outs = None
        z0 = np.full((B, 8), np.nan) if keep else None
        lam, V = np.linalg.eig(np.where(st.ok[:, None, None], st.F, 0.0))
        lam = lam.astype(complex)
        V = V.astype(complex)
        good = st.ok & (np.max(np.abs(lam), axis=1) < 1.0)
        # condition of the eigenvectors in the 1-norm, ||V||_1 ||V^-1||_1 (within a factor
        # 8 of the 2-norm's; the inverse is the modal path's U anyway, no SVD needed)
        cond = np.full(B, np.inf)
        U = np.full(V.shape, np.nan, dtype=complex)
        if np.any(good):
            Ug = np.linalg.inv(V[good])
            U[good] = Ug
            cond[good] = (np.max(np.sum(np.abs(V[good]), axis=1), axis=1)
                          * np.max(np.sum(np.abs(Ug), axis=1), axis=1))
        modal = good & (cond < 1e8) & _pairs_adjacent(lam)
        for b in np.flatnonzero(good & ~modal):  # defective or nearly so: exact loop
            self.n_fallback += 1
            set2, rd, tyre = self.loop_all(params[b], start="refined")
            j1[b] = self.score(set2)
            if road:
                if outs is None:
                    outs = np.full((B, n_s, n_out), np.nan)
                outs[b] = np.hstack([set2, rd, tyre] if force else [set2, rd])[:, skip:]
        energy = np.full(B, np.nan)
        idx = np.flatnonzero(modal)
        if idx.size:
            j1_m, outs_m, z0_m, e_m = self.modal(st, lam, V, idx, store=road, skip=skip, U=U,
                                                 wheelbase=wheelbase)
            j1[idx] = j1_m
            if e_m is not None:
                energy[idx] = e_m
            if road and wheelbase is None:
                if idx.size == B:
                    outs = outs_m
                else:
                    if outs is None:
                        outs = np.full((B, n_s, n_out), np.nan)
                    outs[idx] = outs_m
            if keep:
                z0[idx] = z0_m
        if road and outs is None and wheelbase is None:
            outs = np.full((B, n_s, n_out), np.nan)
        return j1, outs, z0, energy

