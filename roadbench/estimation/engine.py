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
from dataclasses import dataclass

import numpy as np

from roadbench.estimation import _kernels, mve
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

_STRIDE = 16  # block length of modal_recursion's strided scan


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


def _t(x: np.ndarray) -> np.ndarray:
    return np.swapaxes(x, -1, -2)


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

class SteadyMVE:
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
