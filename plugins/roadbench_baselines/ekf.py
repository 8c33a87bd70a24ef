"""``ekf-augmented``: the conventional baseline, an EKF over an augmented state.

The approach the paper argues against (its introduction: Fauriat et al. 2016 for the road,
Hoshiya and Maruyama 1987 for the parameters): put the unknown road input and the unknown
parameters into the state vector and run an extended Kalman filter.

State (``10 + n_p`` entries): ``z = [x, u, theta]`` with ``x = [q_dot, q]`` the half car's
8 states, ``u`` the road input under the front and rear wheel (m, roughness minus pavement
deflection, as in ``HalfCar.state_space``), and ``theta_j = log(p_j / nominal_j)`` for each
unknown parameter (so every parameter stays positive).

Continuous model, with ``xi = [x, u]``::

    xi_dot = M(theta) xi + w_xi,   M = [[A_c, G_c], [0, 0]],    theta_dot = w_theta

- Road: an independent random walk per wheel, ``u_dot = w_u``. Not an arbitrary choice:
  ISO 8608 with waviness 2, ``G_d(n) = G_d(n0) (n/n0)^-2``, *is* the spectrum of a spatial
  random walk, whose slope is white with intensity ``2 pi² G_d(n0) n0²`` (m²/m); at speed
  ``v`` the temporal intensity is ``q_u = 2 pi² G_d(n0) n0² v`` (m²/s). An integrated
  random walk would imply ``n^-4``, which no ISO class has. The rear wheel's road is the
  front's, delayed by wheelbase / speed; the conventional model ignores that (a delay
  line of ~400 states), and so does this one.
- Road level: the estimator is not told the class. ``G_d(n0)`` is the maximum of the
  innovations' likelihood of the linear Kalman filter with the nominal vehicle
  (:func:`ml_road_level`, searched within classes A–E), times ``road_margin`` = 4 (one
  ISO class) for the EKF: while the parameters are still wrong, the road state must also
  absorb the model error. The margin was chosen on held-out seeds (s3–s5, classes A–C,
  5–25 m/s), not on the reported ones: on seven u8 cases there it cut the mean absolute
  parameter error from 8–34 % (mean 18 %) to 3–26 % (mean 9 %) and left u5 unchanged; on
  A-v15-n10-u8-s0..s2 the two are about equal (9 % and 8 %; the tyre stiffnesses err to
  opposite sides, the margin-1 profile is better, 4.0e-4 against 6.9e-4 m). ``gd0`` fixes
  the level instead.
- Non-stationary roads (version 2): one level for the whole record is wrong where the
  roughness changes along the road (a rough patch in a smooth road: the level fitted to
  the mean lets the flat part absorb model error as invented road, and the patch starves).
  An adaptive pass follows: the road's intensity along the record is estimated from the
  smoothed road input of the nominal vehicle's linear smoother (:func:`local_road_intensity`:
  its mean square increment over 1 m, times the margin, within the A–E range;
  ``adapt_source="ekf"`` takes the first EKF pass's instead), and the EKF is run again
  from the nominal prior with that time-varying intensity (the Van Loan integral is
  linear in it). The levels adapt from the data in both directions; nothing about the
  class is told. Where the local level's 95 % quantile exceeds 4 × its 5 % one (a patch
  in a smooth road: 7.7 on the Belgian block below; 1.5 on A-v15-n10-u8-s0, 2.4 on
  C-v25-n5-u8-s1) the
  parameters' prior std is cut to 0.07 (a third): there the road state and the tyre
  stiffnesses trade against each other in the rough part, and the wide prior let them run
  to their bounds. Last, a guard: the nominal vehicle's smoother under
  the same road model is kept instead if its innovations' likelihood is at least as high.
  Measured on the Belgian-block patch (``tests/test_ekf.py``, 30 m road, 10 m/s, 5 %,
  worn vehicle of A-v10-n5-u8-s0): nRMSE 0.44 (version 1), 0.26 (EKF-sourced levels),
  0.19 (nominal-sourced), 0.10 (with the cut prior) against ``mve-nominal``'s 0.13.
- Parameters: a random walk on ``theta`` with intensity ``q_theta`` = 1.5e-4 /s: a 2 % drift
  over the 2.7 s window at 15 m/s. The parameters are constant in truth; the drift only
  keeps the covariance from collapsing (0 moved the estimates by < 0.3 % on a test). Prior:
  ``theta ~ N(0, sigma²)`` with the task's bounds ``[0.6, 1.4] x nominal`` read as ±2 sigma
  in log space, ``sigma = log(1.4/0.6) / 4 = 0.21``; ``theta`` is projected onto the
  bounds after each update.
- Vehicle: the simulated vehicle is linear and noise-free, so ``w_x`` is tiny (``1e-14``
  (m/s)²/s on the velocities, conditioning only).

Measurements: every channel of the task (sets I and II), ``y = h(z) + v`` with the
accelerations the rows of ``M(theta) xi`` and the displacements entries of ``x``;
``R = diag(noise_std²)`` from the stated noise level (``roadbench.estimation.reconstruction``).

Discretisation (exact for the continuous model with ``theta`` held over a step, which is
the EKF's linearisation point): the conditional mean of a random walk is constant, so the
mean of ``xi`` propagates exactly by ``Phi = expm(M dt)``; the Jacobian with respect to
``xi`` is ``Phi`` and with respect to ``theta_j`` the Fréchet derivative
``L(M dt, dM_j dt) xi`` of the matrix exponential, both from one eigen-decomposition of
``M`` per step (divided differences of ``exp``; the tests check them against
``scipy.linalg.expm`` / ``expm_frechet`` and central differences). The process noise of
``xi`` is the exact Van Loan integral ``∫ Phi(s) Q_c Phi(s)' ds`` at the pass's starting
parameters (it depends on them only weakly).

Passes: one forward EKF (Joseph-form update) from the nominal prior, then an extended
Rauch–Tung–Striebel smoother over the window. ``passes > 1`` repeats the filter as in
Hoshiya and Maruyama's weighted global iteration (the parameter prior re-centred on the
previous pass's final estimate, same width); on two held-out u8 seeds at four road
levels it made all eight cases worse (it walks along the weakly identified directions
below, away from the nominal prior), so it is off.
Returned: the smoothed road input (N, 2) in m as the profile, the smoothed states (N, 8),
and the final filtered parameters (= the smoothed ones at the window end).

Known limits (measured, see the tests and the report): with sets I + II, scaling
(Mv, Iv, ks1, ks2, cs1, cs2) together leaves the body equations unchanged, and in the axle
equations a changed road input absorbs any change of that scale and of kt1, kt2 exactly.
These are identified only through the road's statistics: the common scale is a
likelihood-flat direction (±10 % moves the exact log-likelihood by ~1–20 nats), kt1 and
kt2 a weak one. The EKF's kt1, kt2 then err by 5–40 % with a claimed std of ~2 %, which is
the EKF's own fault, not the data's (most likely the known bias of the EKF as a parameter
estimator, which ignores how its gain depends on ``theta``, Ljung 1979): maximising the
exact likelihood of the same model (prediction-error method, ~700 filter runs) gave
kt1 -3 %, kt2 -8 % on A-v15-n10-u8-s0 and -4 %, -7 % on s1, where the EKF gives -24 %,
-2 % and -37 %, -16 %.
With u5 (kt known, scale fixed by ks2) every parameter is within ~1 %.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass

import numpy as np

import roadbench
from roadbench.estimation import noise_std
from roadbench.physics import CHANNELS, ISO8608_GD0, ISO8608_N0, PARAMETER_NAMES

__all__ = [
    "EKFAugmented",
    "EKFResult",
    "augmented_model",
    "discrete_step",
    "measurement_model",
    "road_intensity",
    "van_loan_q",
    "ekf_pass",
    "ml_road_level",
]

_NX = 8  # vehicle states
_NXI = 10  # vehicle states + road input under both wheels
_IDX = {p: i for i, p in enumerate(PARAMETER_NAMES)}
#: Default prior width of theta = log(p / nominal): bounds [0.6, 1.4] as ±2 sigma.
THETA_SIGMA = float(np.log(1.4 / 0.6) / 4.0)
#: Default random-walk intensity of theta, 1/s (a 2 % drift over 2.7 s).
Q_THETA = 1.5e-4
#: Process-noise intensity on the vehicle's velocities, (m/s)²/s: conditioning only.
Q_X = 1e-14
#: Prior std of the road input at the window start around the axle displacement, m.
U0_STD = 2e-3
#: Search range of the road level G_d(n0) (m³): below class A's geometric mean / 8 up to
#: class E's upper limit (8192e-6, ``ISO8608_BOUNDS["E"]``; version 1 stopped at C's).
GD0_MIN, GD0_MAX = 2e-6, 8192e-6
#: Adaptive passes (version 2): the road's intensity re-estimated along the record.
ADAPT_PASSES = 1
#: Distance (m) over which the local road intensity is averaged in an adaptive pass.
ADAPT_WINDOW_M = 1.0
#: Factor on the maximum-likelihood road level used for the road's process noise.
ROAD_MARGIN = 4.0
#: A road is non-stationary when the 95 % quantile of its local level (adaptive pass) is
#: above this many times the 5 % one.
NONSTATIONARY_RATIO = 4.0
#: Prior std of log(p/nominal) on a non-stationary road (a third of ``THETA_SIGMA``).
THETA_SIGMA_NONSTATIONARY = 0.07


# ----------------------------------------------------------------------------- model
@functools.lru_cache(maxsize=64)
def _patterns(a1: float, a2: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit force patterns of the axle-side matrices for lever arms ``a1``, ``a2``.

    Returns ``(b, db1, db2)``: ``b`` (12, 4, 10) with ``b[j]`` the contribution per unit
    of parameter ``j`` to ``[-C, -K, F]`` (zero for the masses and lever arms), and
    ``db1``, ``db2`` (2, 4, 10): the derivatives of the front/rear damper and spring
    patterns with respect to ``a1`` and ``a2``.
    """
    s1 = np.array([[1.0, a1, -1.0, 0.0], [a1, a1 * a1, -a1, 0.0],
                   [-1.0, -a1, 1.0, 0.0], [0.0, 0.0, 0.0, 0.0]])
    s2 = np.array([[1.0, -a2, 0.0, -1.0], [-a2, a2 * a2, 0.0, a2],
                   [0.0, 0.0, 0.0, 0.0], [-1.0, a2, 0.0, 1.0]])
    ds1 = np.array([[0.0, 1.0, 0.0, 0.0], [1.0, 2 * a1, -1.0, 0.0],
                    [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]])
    ds2 = np.array([[0.0, -1.0, 0.0, 0.0], [-1.0, 2 * a2, 0.0, 1.0],
                    [0.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])
    b = np.zeros((12, 4, _NXI))
    b[_IDX["cs1"], :, :4] = -s1
    b[_IDX["cs2"], :, :4] = -s2
    b[_IDX["ks1"], :, 4:8] = -s1
    b[_IDX["ks2"], :, 4:8] = -s2
    b[_IDX["kt1"], 2, 6] = -1.0
    b[_IDX["kt1"], 2, 8] = 1.0
    b[_IDX["kt2"], 3, 7] = -1.0
    b[_IDX["kt2"], 3, 9] = 1.0
    db1 = np.zeros((2, 4, _NXI))  # [damper, spring] patterns differentiated by a1
    db1[0, :, :4] = -ds1
    db1[1, :, 4:8] = -ds1
    db2 = np.zeros((2, 4, _NXI))
    db2[0, :, :4] = -ds2
    db2[1, :, 4:8] = -ds2
    for arr in (b, db1, db2):
        arr.setflags(write=False)
    return b, db1, db2


def augmented_model(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Continuous augmented matrix and its log-parameter derivatives.

    ``p``: the 12 parameters in ``PARAMETER_NAMES`` order (SI). Returns ``M`` (10, 10)
    with ``xi_dot = M xi`` for ``xi = [q_dot, q, u]`` (``M = [[A_c, G_c], [0, 0]]``, the
    same matrices as ``HalfCar.state_space``) and ``dM`` (12, 10, 10) with
    ``dM[j] = p_j dM/dp_j = dM/dlog(p_j)``.

    The axle-side rows are ``[-C, -K, F] / m_row`` with ``C``, ``K``, ``F`` linear in the
    dampers, springs and tyres, so ``dM/dlog p_j = p_j (pattern_j) / m_row`` for those,
    ``-row`` for the mass of that row, and the lever-arm derivatives from the patterns'
    derivatives.
    """
    p = np.asarray(p, float)
    b, db1, db2 = _patterns(float(p[_IDX["a1"]]), float(p[_IDX["a2"]]))
    inv_m = 1.0 / p[:4, None]  # rows of Mv, Iv, m1, m2
    scaled = p[:, None, None] * b * inv_m  # (12, 4, 10): p_j b_j / m
    m = np.zeros((_NXI, _NXI))
    m[:4] = scaled.sum(axis=0)
    m[4:8, :4] = np.eye(4)
    dm = np.zeros((12, _NXI, _NXI))
    dm[:, :4] = scaled
    for j in range(4):  # masses: the row scales with 1/m_j
        dm[j, j] = -m[j]
    i1, i2 = _IDX["a1"], _IDX["a2"]
    dm[i1, :4] = p[i1] * (p[_IDX["cs1"]] * db1[0] + p[_IDX["ks1"]] * db1[1]) * inv_m
    dm[i2, :4] = p[i2] * (p[_IDX["cs2"]] * db2[0] + p[_IDX["ks2"]] * db2[1]) * inv_m
    return m, dm


def _exp_divided_differences(lam: np.ndarray, dt: float) -> np.ndarray:
    """``D[a, b] = (exp(lam_a dt) - exp(lam_b dt)) / (lam_a - lam_b)`` (``dt exp`` on ties)."""
    z = (lam[:, None] - lam[None, :]) * dt
    small = np.abs(z) < 1e-6
    zs = np.where(small, 1.0, z)
    ratio = np.where(small, 1.0 + z / 2.0 + z * z / 6.0, np.expm1(zs) / zs)
    return dt * np.exp(lam[None, :] * dt) * ratio


def discrete_step(
    m: np.ndarray, dm: np.ndarray, xi: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact one-step map of ``xi_dot = M xi`` with its Jacobians.

    Returns ``(xi_next, Phi, S)``: ``xi_next = expm(M dt) xi`` (10,), ``Phi = expm(M dt)``
    (10, 10) and ``S`` (10, k) with ``S[:, j] = d xi_next / d theta_j`` for the ``k``
    derivative matrices ``dm`` (k, 10, 10) (Fréchet derivatives of the exponential from
    the eigen-decomposition of ``M``).
    """
    lam, v = np.linalg.eig(m)
    vinv = np.linalg.inv(v)
    e = np.exp(lam * dt)
    eta = vinv @ xi
    phi = ((v * e) @ vinv).real
    xi_next = (v @ (e * eta)).real
    if dm.shape[0] == 0:
        return xi_next, phi, np.zeros((_NXI, 0))
    d = _exp_divided_differences(lam, dt)
    mt = vinv @ dm @ v  # (k, 10, 10) in eigen-coordinates
    s = v @ ((mt * d) @ eta).T  # (10, k)
    return xi_next, phi, s.real


def measurement_model(
    channels: tuple[str, ...] | list[str],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Selection of the measured quantities from ``[M xi ; xi]``.

    Returns ``(acc_rows, disp_rows, perm)``: indices into ``M xi`` of the acceleration
    channels, indices into ``xi`` of the displacement channels, and ``perm``, the index in
    ``channels`` of each row of the stacked prediction ``[acc..., disp...]``.
    """
    acc, disp, kinds = [], [], []
    for name in channels:
        if name not in CHANNELS:
            raise ValueError(f"unknown channel {name!r}; known: {', '.join(CHANNELS)}")
        kind, idx = CHANNELS[name]
        kinds.append(kind)
        (acc if kind == "acc" else disp).append(idx if kind == "acc" else 4 + idx)
    perm = [i for i, k in enumerate(kinds) if k == "acc"] + [
        i for i, k in enumerate(kinds) if k != "acc"
    ]
    return np.array(acc, int), np.array(disp, int), np.array(perm, int)


def road_intensity(gd0: float, speed: float) -> float:
    """Temporal random-walk intensity ``q_u`` (m²/s) of an ISO 8608 road.

    ``G_d(n) = G_d(n0) (n/n0)^-2`` (one-sided, m³) is a spatial random walk with slope
    intensity ``2 pi² G_d(n0) n0²`` (m²/m); driven at ``speed`` (m/s) it accrues
    ``q_u = 2 pi² G_d(n0) n0² speed`` m² per second.
    """
    return 2.0 * np.pi**2 * gd0 * ISO8608_N0**2 * speed


def van_loan_q(m: np.ndarray, qc: np.ndarray, dt: float) -> np.ndarray:
    """Exact discrete process noise ``∫_0^dt expm(M s) Qc expm(M s)' ds`` (Van Loan)."""
    import scipy.linalg
    n = m.shape[0]
    big = np.zeros((2 * n, 2 * n))
    big[:n, :n] = -m
    big[:n, n:] = qc
    big[n:, n:] = m.T
    e = scipy.linalg.expm(big * dt)
    phi = e[n:, n:].T
    q = phi @ e[:n, n:]
    return 0.5 * (q + q.T)


# ----------------------------------------------------------------------------- filter
@dataclass
class EKFResult:
    """One EKF pass: filtered (and optionally smoothed) augmented states.

    ``z_filt`` (N, 10 + k): ``[q_dot, q, u, theta]`` after each update; ``z_smooth``: the
    RTS-smoothed states (None without smoothing); ``p_final``: the final covariance;
    ``nll``: the innovations' negative log-likelihood (nats).
    """

    z_filt: np.ndarray
    z_smooth: np.ndarray | None
    p_final: np.ndarray
    nll: float


def ekf_pass(
    y: np.ndarray,
    dt: float,
    channels: tuple[str, ...] | list[str],
    p_fixed: np.ndarray,
    unknown_idx: np.ndarray,
    z0: np.ndarray,
    p0: np.ndarray,
    r: np.ndarray,
    q_u: float | np.ndarray,
    q_theta: float,
    q_x: float = Q_X,
    theta_bounds: tuple[np.ndarray, np.ndarray] | None = None,
    smooth: bool = False,
    learn: np.ndarray | None = None,
) -> EKFResult:
    """One forward EKF pass over ``y`` (N, m) (and an extended RTS smoother if ``smooth``).

    ``p_fixed``: the 12 parameters at ``theta = 0`` (nominal for the unknowns, the known
    values otherwise); ``unknown_idx``: positions of the unknowns in ``PARAMETER_NAMES``;
    ``z0``, ``p0``: prior of ``z`` before ``y[0]``; ``r``: measurement covariance (m, m);
    ``q_u`` (m²/s), ``q_theta`` (1/s), ``q_x`` ((m/s)²/s): process-noise intensities;
    ``q_u`` may vary along the record, an array (N,) or (N, 2) [front, rear], the
    intensity of step ``k -> k + 1`` (the Van Loan integral is linear in the intensities:
    one integral per noise source at the pass's starting parameters, combined per step).
    ``learn`` (N,) bool: where False the parameters are not updated by ``y[k]`` (their
    gain rows are zero, a Schmidt "consider" update; the Joseph form keeps the covariance
    that of the gain used).
    """
    import scipy.linalg
    y = np.asarray(y, float)
    n_k = unknown_idx.size
    nz = _NXI + n_k
    nsteps = y.shape[0]
    acc_rows, disp_rows, perm = measurement_model(channels)
    n_acc = acc_rows.size
    n_meas = n_acc + disp_rows.size

    def params(theta: np.ndarray) -> np.ndarray:
        p = p_fixed.copy()
        p[unknown_idx] = p_fixed[unknown_idx] * np.exp(theta)
        return p

    def model(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        m, dm = augmented_model(params(theta))
        return m, dm[unknown_idx]

    z = np.array(z0, float)
    p = np.array(p0, float)
    m, dm = model(z[_NXI:])
    q_u = np.asarray(q_u, float)
    varying = q_u.ndim > 0
    if varying:
        q_u = np.broadcast_to(q_u.reshape(nsteps, -1), (nsteps, 2))
    qc = np.zeros((_NXI, _NXI))
    qc[:4, :4] = np.eye(4) * q_x
    q = np.zeros((nz, nz))
    q[_NXI:, _NXI:] = np.eye(n_k) * q_theta * dt
    if varying:
        q_vehicle = van_loan_q(m, qc, dt)
        unit = []
        for j in (8, 9):
            qj = np.zeros((_NXI, _NXI))
            qj[j, j] = 1.0
            unit.append(van_loan_q(m, qj, dt))
    else:
        qc[8, 8] = qc[9, 9] = q_u
        q[:_NXI, :_NXI] = van_loan_q(m, qc, dt)
    eye = np.eye(nz)
    f = np.eye(nz)
    h = np.zeros((n_meas, nz))
    h[n_acc + np.arange(disp_rows.size), disp_rows] = 1.0
    yk_all = y[:, perm]  # columns in the stacked order [acc..., disp...]
    r = np.asarray(r, float)[np.ix_(perm, perm)]
    lo, hi = theta_bounds if theta_bounds is not None else (None, None)

    z_filt = np.empty((nsteps, nz))
    if smooth:  # RTS gains C_k = P_f F' P_p^-1 and the predictions, from the forward pass
        gains = np.empty((nsteps, nz, nz))
        z_pred = np.empty((nsteps, nz))
    nll = 0.0
    for k in range(nsteps):
        # ---- measurement update with y[k]; M, dM are at the current theta
        xi = z[:_NXI]
        h[:n_acc, :_NXI] = m[acc_rows]
        if n_k:
            h[:n_acc, _NXI:] = (dm[:, acc_rows, :] @ xi).T
        innov = yk_all[k] - np.concatenate([m[acc_rows] @ xi, xi[disp_rows]])
        pht = p @ h.T
        s = h @ pht + r
        chol = np.linalg.cholesky(s)  # raises LinAlgError if S is not positive definite
        s_inv = np.linalg.inv(s)
        gain = pht @ s_inv
        if learn is not None and n_k and not learn[k]:
            gain[_NXI:] = 0.0
        z = z + gain @ innov
        ikh = eye - gain @ h
        p = ikh @ p @ ikh.T + gain @ r @ gain.T
        p = 0.5 * (p + p.T)
        nll += 0.5 * (innov @ s_inv @ innov) + np.sum(np.log(np.diag(chol)))
        if lo is not None and n_k:
            z[_NXI:] = np.clip(z[_NXI:], lo, hi)
        z_filt[k] = z
        if k == nsteps - 1:
            break
        # ---- time update to k + 1 (theta held over the step)
        if n_k:
            m, dm = model(z[_NXI:])
            xi_next, phi, sens = discrete_step(m, dm, z[:_NXI], dt)
            f[:_NXI, :_NXI] = phi
            f[:_NXI, _NXI:] = sens
        else:  # a linear time-invariant model: one exponential for the whole pass
            if k == 0:
                f[:] = scipy.linalg.expm(m * dt)
            xi_next = f @ z
        z = np.concatenate([xi_next, z[_NXI:]])
        if varying:
            q[:_NXI, :_NXI] = q_vehicle + q_u[k, 0] * unit[0] + q_u[k, 1] * unit[1]
        fp = f @ p
        p_next = fp @ f.T + q
        p = 0.5 * (p_next + p_next.T)
        if smooth:
            z_pred[k + 1] = z
            gains[k] = np.linalg.solve(p, fp).T  # P_p symmetric: (P_p^-1 F P_f)'

    z_smooth = None
    if smooth:
        z_smooth = np.empty_like(z_filt)
        z_smooth[-1] = z_filt[-1]
        for k in range(nsteps - 2, -1, -1):
            z_smooth[k] = z_filt[k] + gains[k] @ (z_smooth[k + 1] - z_pred[k + 1])
    return EKFResult(z_filt=z_filt, z_smooth=z_smooth, p_final=p, nll=float(nll))


# ----------------------------------------------------------------------------- road level
def ml_road_level(
    y: np.ndarray,
    dt: float,
    speed: float,
    channels: tuple[str, ...] | list[str],
    params: np.ndarray,
    z0: np.ndarray,
    p0: np.ndarray,
    r: np.ndarray,
    bounds: tuple[float, float] = (GD0_MIN, GD0_MAX),
) -> tuple[float, int]:
    """Maximum-likelihood road level ``G_d(n0)`` (m³) for a fixed vehicle ``params``.

    Maximises the innovations' likelihood of the linear Kalman filter (states +
    random-walk road, no unknown parameters) over ``log G_d(n0)`` within ``bounds``: a walk
    in factor-2 steps from class B's level to the best grid point, refined by a parabola
    in the log through it and its neighbours. Returns ``(gd0, evaluations)``.
    """
    no_unknowns = np.array([], int)
    lo, hi = (float(np.log2(b / ISO8608_GD0["B"])) for b in bounds)
    cache: dict[float, float] = {}

    def nll(j: float) -> float:
        j = float(np.clip(j, lo, hi))
        if j not in cache:
            q_u = road_intensity(ISO8608_GD0["B"] * 2.0**j, speed)
            cache[j] = ekf_pass(y, dt, channels, params, no_unknowns, z0, p0, r, q_u, 0.0).nll
        return cache[j]

    j = float(np.clip(0.0, lo, hi))
    step = 1.0 if nll(j + 1) < nll(j) else -1.0
    while lo < j + step < hi and nll(j + step) < nll(j):
        j += step
    a, b, c = nll(j - 1), nll(j), nll(j + 1)
    curv = a - 2 * b + c
    offset = 0.5 * (a - c) / curv if curv > 0 else 0.0
    j = float(np.clip(j + np.clip(offset, -1.0, 1.0), lo, hi))
    return float(ISO8608_GD0["B"] * 2.0**j), len(cache)


def local_road_intensity(u: np.ndarray, dt: float, speed: float, window_m: float,
                         margin: float, gd0_max: float = GD0_MAX) -> np.ndarray:
    """Random-walk intensity of the road input along the record, (N, 2) m²/s.

    From a smoothed road input ``u`` (N, 2) m: the mean square increment per second,
    ``(u[k+1] - u[k])² / dt``, averaged over ``window_m`` metres centred on each step (the
    road's local level; a stationary ISO road gives its ``road_intensity`` in
    expectation), times ``margin`` (the smoother shrinks the increments, and while the
    parameters are wrong the road must absorb the model error), kept within the
    intensities of ``GD0_MIN`` and ``gd0_max``. The last step repeats the one before.
    """
    import scipy.ndimage

    inc = np.diff(np.asarray(u, float), axis=0) ** 2 / dt
    n = max(1, int(round(window_m / (speed * dt))))
    local = scipy.ndimage.uniform_filter1d(inc, size=n, axis=0, mode="nearest")
    local = np.vstack([local, local[-1:]]) * margin
    return np.clip(local, road_intensity(GD0_MIN, speed), road_intensity(gd0_max, speed))


def _quantiles(q: np.ndarray, speed: float) -> list[float]:
    """5 %, 50 % and 95 % quantiles of a local intensity as G_d(n0) levels (m³)."""
    unit = road_intensity(1.0, speed)
    return [float(v) for v in np.quantile(q, [0.05, 0.5, 0.95]) / unit]


# ----------------------------------------------------------------------------- estimator
class EKFAugmented(roadbench.Estimator):
    """Augmented-state EKF (states + random-walk road + log-parameters) with an
    RTS-smoothed profile.

    Options (all optional): ``gd0`` (road level G_d(n0) in m³ for the road's process noise;
    default: the maximum-likelihood level times ``road_margin``), ``road_margin`` (default
    4, one ISO class), ``passes`` (EKF passes, global iterations; default 1),
    ``q_theta`` (1/s), ``theta_sigma`` (prior std of log(p/nominal)), ``smooth`` (RTS
    smoother on the last pass, default True), ``adapt`` (adaptive passes, default 1;
    0 keeps one road level for the whole record), ``adapt_window_m`` (default 1 m),
    ``adapt_source`` (``"nominal"`` or ``"ekf"``), ``nonstationary_ratio`` (4),
    ``theta_sigma_nonstationary`` (0.07), ``guard`` (default: with ``adapt``),
    ``learn_gate`` (0: off; learn the parameters only where the local level is at most
    this many times its median),
    ``gd0_max`` (top of the road-level search, m³; default class E's upper limit;
    ``adapt=0, gd0_max=512e-6`` is version 1 exactly).
    """

    name = "ekf-augmented"
    #: "2": road level searched over classes A-E (was A-C) and one adaptive pass with the
    #: road's intensity estimated along the record (``local_road_intensity``).
    version = "2"
    description = (
        "conventional baseline: EKF on states + random-walk road + log-parameters "
        "(exact Jacobians), RTS-smoothed profile"
    )

    def estimate(self, task: roadbench.Task) -> roadbench.Estimate:
        """Profile (N, 2) m (smoothed road input), final parameters, smoothed states."""
        t_start = time.perf_counter()
        opts = self.options
        passes = int(opts.get("passes", 1))
        gd0 = opts.get("gd0")
        margin = float(opts.get("road_margin", ROAD_MARGIN))
        q_theta = float(opts.get("q_theta", Q_THETA))
        sigma = float(opts.get("theta_sigma", THETA_SIGMA))
        smooth = bool(opts.get("smooth", True))
        adapt = int(opts.get("adapt", ADAPT_PASSES))
        window_m = float(opts.get("adapt_window_m", ADAPT_WINDOW_M))
        gd0_max = float(opts.get("gd0_max", GD0_MAX))
        adapt_margin = float(opts.get("adapt_margin", margin))
        adapt_max = float(opts.get("adapt_gd0_max", gd0_max))
        if adapt < 0:
            raise ValueError(f"adapt must be >= 0, got {adapt}")
        if passes < 1:
            raise ValueError(f"passes must be >= 1, got {passes}")

        channels = tuple(task.channels)
        y = task.y(channels)
        r = np.diag(noise_std(task, channels) ** 2)
        unknowns = tuple(task.unknowns)
        unknown_idx = np.array([_IDX[n] for n in unknowns], int)
        start = task.vehicle()  # known values, nominal for the unknowns
        p_fixed = np.array([getattr(start, n) for n in PARAMETER_NAMES])
        nominal = np.array([getattr(task.nominal, n) for n in unknowns])
        lo = np.log(np.array([task.bounds[n][0] for n in unknowns]) / nominal)
        hi = np.log(np.array([task.bounds[n][1] for n in unknowns]) / nominal)

        n_k = unknown_idx.size
        nz = _NXI + n_k
        z0 = np.zeros(nz)
        z0[:_NX] = task.x0_mean
        z0[8:10] = task.x0_mean[6:8]  # quasi-static: the road input under the axle
        p0 = np.zeros((nz, nz))
        p0[:_NX, :_NX] = task.x0_cov
        p0[8, 8] = p0[9, 9] = U0_STD**2
        p0[_NXI:, _NXI:] = np.eye(n_k) * sigma**2

        evaluations = 0
        if gd0 is None:
            gd0_ml, evaluations = ml_road_level(
                y, task.dt, task.speed, channels, p_fixed, z0[:_NXI], p0[:_NXI, :_NXI], r,
                bounds=(GD0_MIN, gd0_max),
            )
            gd0 = gd0_ml * margin
        q_u = road_intensity(float(gd0), task.speed)

        theta = np.zeros(n_k)
        history, nll, levels = [], [], []
        for i in range(passes):
            z0[_NXI:] = theta  # global iteration: re-centre the parameter prior
            res = ekf_pass(
                y, task.dt, channels, p_fixed, unknown_idx, z0, p0, r, q_u=q_u,
                q_theta=q_theta, theta_bounds=(lo, hi),
                smooth=i == passes - 1 and (smooth or adapt > 0),
            )
            theta = res.z_filt[-1, _NXI:].copy()
            history.append([float(v) for v in np.exp(theta)])
            nll.append(res.nll)
        source = str(opts.get("adapt_source", "nominal"))
        if source not in ("nominal", "ekf"):
            raise ValueError(f"adapt_source must be 'nominal' or 'ekf', got {source!r}")
        gate = float(opts.get("learn_gate", 0.0))
        ratio = float(opts.get("nonstationary_ratio", NONSTATIONARY_RATIO))
        sigma_ns = float(opts.get("theta_sigma_nonstationary", THETA_SIGMA_NONSTATIONARY))
        u_src = res.z_smooth[:, 8:10] if adapt else None
        if adapt and source == "nominal":
            u_src = ekf_pass(y, task.dt, channels, p_fixed, np.array([], int), z0[:_NXI],
                             p0[:_NXI, :_NXI], r, q_u, 0.0, smooth=True).z_smooth[:, 8:10]
        nonstationary = False
        for _ in range(adapt):  # the road's intensity where it is, from the nominal prior
            q_local = local_road_intensity(u_src, task.dt, task.speed,
                                           window_m, adapt_margin, adapt_max)
            levels.append(_quantiles(q_local, task.speed))
            if levels[-1][2] > ratio * levels[-1][0]:  # rough here, smooth there
                nonstationary = True
                p0[_NXI:, _NXI:] = np.eye(n_k) * min(sigma, sigma_ns) ** 2
            learn = None
            if gate > 0:
                qm = q_local.max(axis=1)
                learn = qm <= gate * np.median(qm)
            z0[_NXI:] = 0.0
            res = ekf_pass(
                y, task.dt, channels, p_fixed, unknown_idx, z0, p0, r, q_u=q_local,
                q_theta=q_theta, theta_bounds=(lo, hi), smooth=True, learn=learn,
            )
            u_src = res.z_smooth[:, 8:10]
            theta = res.z_filt[-1, _NXI:].copy()
            history.append([float(v) for v in np.exp(theta)])
            nll.append(res.nll)
        guard = bool(opts.get("guard", adapt > 0))
        kept = "ekf"
        if guard:  # the nominal vehicle under the same road model, by the same likelihood
            q_g = q_local if adapt else q_u
            nom = ekf_pass(y, task.dt, channels, p_fixed, np.array([], int), z0[:_NXI],
                           p0[:_NXI, :_NXI], r, q_g, 0.0, smooth=True)
            nll.append(nom.nll)
            if nom.nll <= res.nll:
                kept = "nominal"
                theta = np.zeros(n_k)
                res = nom
        z_out = res.z_smooth if res.z_smooth is not None else res.z_filt
        values = {n: float(nominal[j] * np.exp(theta[j])) for j, n in enumerate(unknowns)}
        info = {
            "passes": passes,
            "gd0": float(gd0),
            "gd0_evaluations": evaluations,
            "q_u": q_u,
            "adapt": adapt,
            "kept": kept,
            "nonstationary": nonstationary,
            "local_gd0_quantiles": levels,
            "q_theta": q_theta,
            "nll": nll,
            "factor_history": history,
            "theta_std": [float(v) for v in np.sqrt(np.diag(res.p_final)[_NXI:])],
            "wall_s": time.perf_counter() - t_start,
        }
        return roadbench.Estimate(
            profile=z_out[:, 8:10].copy(), parameters=values, states=z_out[:, :_NX].copy(),
            info=info,
        )
