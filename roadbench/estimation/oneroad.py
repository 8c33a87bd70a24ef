"""One road under both wheels: the linear model and its exact posterior-mean smoother.

The rear wheel runs over the front wheel's road one wheelbase ``L`` later. The model
(all SI):

- **road**: elevations ``z_j`` at the nodes ``x_j = x_0 + j dx`` of the front wheel's
  sample positions (``dx = speed dt``), piecewise linear between nodes, with a Gaussian
  first-order (AR(1), the exact sampling of :class:`~roadbench.estimation.smoother.
  RoadPrior`'s Ornstein-Uhlenbeck road) prior; optionally passed through a known linear
  filter on the node grid (``road_filter``: FIR taps, e.g. an enveloping tyre);
- **inputs**: the front wheel at sample ``k`` is on node ``k``; the rear on position
  ``k - d`` with ``d = L / dx`` (any real ``d``: between two nodes it reads their linear
  interpolation). Within a step the front input is linear; the rear input has one kink,
  where it crosses a node at the fraction ``f = d - floor(d)`` of the step, and each of the
  two pieces is integrated exactly (first-order hold over ``f dt`` and ``(1 - f) dt``), so
  the vehicle's response to the piecewise-linear road is exact, fractional delays
  included;
- **vehicle**: the half car (each tyre in series with the pavement's static point
  compliance), state ``[q_dot, q]`` with the prior ``N(x0_mean, x0_cov)`` at the first
  sample, deterministic given the road;
- **measurements**: ``y_k = C v_k + H u_k + b + e_k``, white noise ``e`` of std
  ``noise_std`` per channel and constant offsets ``b ~ N(0, bias_std^2)``.

The unknowns ``theta = [z, v_0, b]`` are jointly Gaussian with the data, so the
minimum-mean-square-error estimate is the posterior mean: the solution of
``(Lambda + A^T R^-1 A) theta = Lambda mu + A^T R^-1 y`` (``A`` the linear map from
``theta`` to the noise-free data, ``Lambda``, ``mu`` the prior's precision and mean).
:func:`oneroad_smoother` solves it by preconditioned conjugate gradients, with ``A`` and
``A^T`` applied by one forward and one backward pass over the samples (O(N) each) and a
circulant preconditioner (the stationary interior of the matrix, by FFT), to a relative
residual of ``tol`` (default 1e-11). The solution is the exact posterior mean to that
residual; ``tests/test_oneroad.py`` checks it against the dense Gaussian conditional mean.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse

from roadbench.estimation.linear_solve import DENSE_LIMIT, dense_solve, pcg
from roadbench.physics.lti import discretize
from roadbench.physics.vehicle import HalfCar

__all__ = ["OneRoadModel", "oneroad_model", "oneroad_smoother", "OneRoadResult"]


@dataclass
class OneRoadModel:
    """The discretised one-road model (see the module docstring). ``B`` maps the node
    vector (``n_nodes``) to the input sequences stacked as ``[uf (N), ur (N), um (N)]``
    (front, rear, the rear's mid-step node); ``Phi``, ``F0``, ``F1``, ``R0``, ``Rm``,
    ``R1`` the step's matrices; ``C``, ``Hf``, ``Hr`` the measurement's; ``offset`` the
    array index of node 0 (the front's first sample)."""

    n: int
    m: int
    n_nodes: int
    offset: int
    B: scipy.sparse.csr_matrix
    Phi: np.ndarray
    F0: np.ndarray
    F1: np.ndarray
    R0: np.ndarray
    Rm: np.ndarray
    R1: np.ndarray
    C: np.ndarray
    Hf: np.ndarray
    Hr: np.ndarray
    delay: float
    step: int = 1
    info: dict = field(default_factory=dict)
    node_stride: int = 1  # model steps per road node (``step`` a multiple of it)

    # ------------------------------------------------------------------ forward map
    def drive(self, z: np.ndarray) -> np.ndarray:
        """The step inputs ``w_k`` (N-1, 8) of ``v_{k+1} = Phi v_k + w_k`` and the
        direct terms (N, m) from the node vector ``z``."""
        u = self.B @ z
        n = self.n
        return self.inputs_drive(u[:n], u[n:2 * n], u[2 * n:])

    def inputs_drive(self, uf: np.ndarray, ur: np.ndarray, um: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`drive` of given tyre-base inputs (each (N,), m): the front's and the
        rear's at the model steps and the rear's where it crosses a node within each step
        (``um``, read at the step's start for a whole-node delay)."""
        w = (np.outer(uf[:-1], self.F0) + np.outer(uf[1:], self.F1)
             + np.outer(ur[:-1], self.R0) + np.outer(um[:-1], self.Rm)
             + np.outer(ur[1:], self.R1))
        direct = np.outer(uf, self.Hf) + np.outer(ur, self.Hr)
        return w, direct

    def states(self, z: np.ndarray, v0: np.ndarray) -> np.ndarray:
        """Vehicle states (N, 8) from the nodes ``z`` and the first state ``v0``."""
        w, _ = self.drive(z)
        return _recursion()(self.Phi, np.asarray(v0, float), w)

    def apply(self, z: np.ndarray, v0: np.ndarray, b: np.ndarray | None = None
              ) -> np.ndarray:
        """Noise-free measurements (N, m) of road nodes ``z``, first state ``v0`` and
        offsets ``b`` (m,)."""
        w, direct = self.drive(z)
        v = _recursion()(self.Phi, np.asarray(v0, float), w)
        s = self.step
        out = v[::s] @ self.C.T + direct[::s]
        return out if b is None else out + b

    def adjoint(self, r: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``A^T r`` for residual weights ``r`` (N, m): the parts on the nodes, on the
        first state and on the offsets."""
        n = self.n
        if self.step > 1:  # the measured rows are every step-th node
            full = np.zeros((n, r.shape[1]))
            full[::self.step] = r
            r = full
        g = r @ self.C  # (N, 8): y_k's sensitivity to v_k
        mu = _adjoint_recursion()(self.Phi, g)  # mu_k = g_k + Phi^T mu_{k+1}
        nxt = mu[1:]  # d/dw_k = mu_{k+1}
        du = np.zeros(3 * n)
        du[:n] = r @ self.Hf
        du[n:2 * n] = r @ self.Hr
        du[:n - 1] += nxt @ self.F0
        du[1:n] += nxt @ self.F1
        du[n:2 * n - 1] += nxt @ self.R0
        du[2 * n:3 * n - 1] += nxt @ self.Rm
        du[n + 1:2 * n] += nxt @ self.R1
        return self.B.T @ du, mu[0], r.sum(axis=0)

    def input_response(self, uf: np.ndarray, ur: np.ndarray, um: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
        """Noise-free measurements (N, m) and states at the samples (N, 8) of the
        tyre-base inputs ``uf``, ``ur``, ``um`` (:meth:`inputs_drive`) from rest: a known
        affine part (``posterior_mean(known=...)``)."""
        w, direct = self.inputs_drive(uf, ur, um)
        v = _recursion()(self.Phi, np.zeros(self.Phi.shape[0]), w)
        s = self.step
        return v[::s] @ self.C.T + direct[::s], v[::s]

    def states_at_samples(self, z: np.ndarray, v0: np.ndarray) -> np.ndarray:
        """Vehicle states (N, 8) at the measured samples."""
        return self.states(z, v0)[::self.step]

    def sample_rows(self) -> np.ndarray:
        """The model steps of the measured samples (every ``step``-th)."""
        return np.arange(0, self.n, self.step)


def _step_matrices(a: np.ndarray, g: np.ndarray, dt: float, frac: float):
    ad, g0, g1 = discretize(a, g, dt, hold="foh")
    f0, f1 = g0[:, 0], g1[:, 0]
    if frac <= 0.0:
        return ad, f0, f1, g0[:, 1], np.zeros(8), g1[:, 1]
    ad_a, g0_a, g1_a = discretize(a, g, frac * dt, hold="foh")
    ad_b, g0_b, g1_b = discretize(a, g, (1.0 - frac) * dt, hold="foh")
    r0 = ad_b @ g0_a[:, 1]
    rm = ad_b @ g1_a[:, 1] + g0_b[:, 1]
    r1 = g1_b[:, 1]
    return ad, f0, f1, r0, rm, r1


def oneroad_model(vehicle: HalfCar, channels: list[str] | tuple[str, ...], dt: float,
                  speed: float, n_samples: int, compliance: float = 0.0,
                  road_filter: np.ndarray | None = None, substeps: int = 1,
                  interpolation: str = "linear") -> OneRoadModel:
    """The :class:`OneRoadModel` of ``vehicle`` measured on ``channels`` every ``dt`` s at
    ``speed`` m/s over ``n_samples`` samples; tyres in series with the pavement's static
    ``compliance`` (m/N); ``road_filter``: FIR taps (odd length, centred, on the node
    grid) applied to the nodes before the wheels read them (None: none); ``substeps``:
    road nodes (and integration steps) per sample (the measurements are on every
    ``substeps``-th node); ``interpolation``: ``"linear"`` (the road is piecewise linear
    between nodes: the rear input has a kink where it crosses a node, integrated exactly)
    or ``"cubic"`` (a band-limited road, e.g. after a grade's anti-aliasing filter: the
    rear's samples are the cubic-convolution interpolation (Keys, a = -1/2) of the four
    nearest nodes, and both inputs are linear between their samples)."""
    if interpolation not in ("linear", "cubic"):
        raise ValueError(f"interpolation must be 'linear' or 'cubic', got {interpolation!r}")
    c = float(compliance)
    veh = vehicle.replace(kt1=vehicle.kt1 / (1.0 + vehicle.kt1 * c),
                          kt2=vehicle.kt2 / (1.0 + vehicle.kt2 * c))
    a, g = veh.state_space()
    cm, h = veh.measurement(list(channels))
    step = int(substeps)
    n = (int(n_samples) - 1) * step + 1
    dt = dt / step
    dx = speed * dt
    d = veh.wheelbase / dx
    di = int(np.floor(d + 1e-9))
    frac = d - di
    if frac < 1e-9:
        frac = 0.0
    cubic = interpolation == "cubic" and frac > 0
    half = 0 if road_filter is None else (len(road_filter) - 1) // 2
    offset = di + 1 + half + (1 if cubic else 0)  # array index of node 0
    n_nodes = offset + n + half
    k = np.arange(n)
    rows, cols, vals = [], [], []

    def put(row, node, weight):
        # the input read at `node` (may be fractional-free integer) through the filter
        if road_filter is None:
            rows.append(row)
            cols.append(node + offset)
            vals.append(weight)
            return
        for t, tap in enumerate(road_filter):
            rows.append(row)
            cols.append(node + t - half + offset)
            vals.append(weight * tap)

    put(k, k, np.ones(n))  # front: node k
    if cubic:  # rear at k - di - frac from nodes k - di - 2 .. k - di + 1
        for node, wgt in zip((k - di + 1, k - di, k - di - 1, k - di - 2),
                             _keys_weights(frac), strict=True):
            put(n + k, node, np.full(n, wgt))
    else:  # rear at position k - d: nodes k - di - 1 (weight frac) and k - di (1 - frac)
        put(n + k, k - di, np.full(n, 1.0 - frac))
    if frac > 0 and not cubic:
        put(n + k, k - di - 1, np.full(n, frac))
        put(2 * n + k, k - di, np.ones(n))  # the node the rear crosses within step k
    B = scipy.sparse.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(3 * n, n_nodes))
    Phi, F0, F1, R0, Rm, R1 = _step_matrices(a, g, dt, 0.0 if cubic else frac)
    return OneRoadModel(n=n, m=len(channels), n_nodes=n_nodes, offset=offset, B=B,
                        Phi=Phi, F0=F0, F1=F1, R0=R0, Rm=Rm, R1=R1, C=cm, Hf=h[:, 0],
                        Hr=h[:, 1], delay=d, step=step, info={"delay_nodes": d})


def _keys_weights(frac: float) -> tuple[float, float, float, float]:
    """Cubic-convolution weights (Keys 1981, a = -1/2) of the nodes at offsets
    ``+1, 0, -1, -2`` for a point ``frac`` (0..1) behind node 0."""
    def w(x):
        x = abs(x)
        if x <= 1:
            return 1.5 * x**3 - 2.5 * x**2 + 1.0
        if x < 2:
            return -0.5 * x**3 + 2.5 * x**2 - 4.0 * x + 2.0
        return 0.0

    return w(1 + frac), w(frac), w(1 - frac), w(2 - frac)


# --------------------------------------------------------------------------- kernels
def _recursion_py(Phi, v0, w):
    n = w.shape[0] + 1
    v = np.empty((n, v0.size))
    v[0] = v0
    for k in range(n - 1):
        v[k + 1] = Phi @ v[k] + w[k]
    return v


def _adjoint_py(Phi, g):
    n = g.shape[0]
    mu = np.empty_like(g)
    mu[n - 1] = g[n - 1]
    PhiT = Phi.T
    for k in range(n - 2, -1, -1):
        mu[k] = g[k] + PhiT @ mu[k + 1]
    return mu


def _rec_nb(Phi, v0, w):
    n = w.shape[0] + 1
    s = v0.size
    v = np.empty((n, s))
    for i in range(s):
        v[0, i] = v0[i]
    for k in range(n - 1):
        for i in range(s):
            acc = w[k, i]
            for j in range(s):
                acc += Phi[i, j] * v[k, j]
            v[k + 1, i] = acc
    return v


def _adj_nb(Phi, g):
    n, s = g.shape
    mu = np.empty((n, s))
    for i in range(s):
        mu[n - 1, i] = g[n - 1, i]
    for k in range(n - 2, -1, -1):
        for i in range(s):
            acc = g[k, i]
            for j in range(s):
                acc += Phi[j, i] * mu[k + 1, j]
            mu[k, i] = acc
    return mu


@functools.cache
def _recursion():
    from roadbench.estimation._kernels import _numba

    nb = _numba()
    return _recursion_py if nb is None else nb.njit(cache=True)(_rec_nb)


@functools.cache
def _adjoint_recursion():
    from roadbench.estimation._kernels import _numba

    nb = _numba()
    return _adjoint_py if nb is None else nb.njit(cache=True)(_adj_nb)


# --------------------------------------------------------------------------- smoother
def ar1_precision(n_nodes: int, rho: float, var: float) -> scipy.sparse.csr_matrix:
    """Precision (n, n) of a stationary AR(1) sequence ``z_{j+1} = rho z_j + e_j`` of
    variance ``var``: tridiagonal, ``1/(var (1 - rho^2))`` times
    ``[1, 1 + rho^2, ..., 1 + rho^2, 1]`` on the diagonal and ``-rho`` beside it."""
    s = 1.0 / (var * (1.0 - rho**2))
    diag = np.full(n_nodes, (1.0 + rho**2) * s)
    diag[0] = diag[-1] = s
    off = np.full(n_nodes - 1, -rho * s)
    return scipy.sparse.diags([off, diag, off], [-1, 0, 1], format="csr")


@dataclass
class OneRoadResult:
    """The posterior mean: ``profile`` (N, 2) roughness under the front and rear wheel
    (m), ``states`` (N, 8), ``nodes`` (n_nodes,) m, ``offsets`` (m,) in the channels'
    units; ``iterations`` of the conjugate gradients and ``residual`` (relative) of the
    solution returned; ``solver``: ``"cg"`` or ``"dense"`` (the Cholesky factorisation of
    the whole matrix, :func:`posterior_mean`'s ``solver``); ``info``: what a smoother
    built on it adds (e.g. :func:`~roadbench.estimation.pavement_response.
    pavement_smoother`'s passes)."""

    profile: np.ndarray
    states: np.ndarray
    nodes: np.ndarray
    offsets: np.ndarray
    iterations: int
    residual: float
    solver: str = "cg"
    info: dict = field(default_factory=dict)


def _rear_profile(model: OneRoadModel, z: np.ndarray, road_filter) -> np.ndarray:
    n = model.n
    k = model.sample_rows()
    u = model.B @ z
    if road_filter is None:
        return np.column_stack([u[:n][k], u[n:2 * n][k]])
    # the roughness itself (unfiltered) at the wheels: read the nodes directly
    d = model.delay
    pos = k - d + model.offset
    return np.column_stack([z[k + model.offset], np.interp(pos, np.arange(z.size), z)])


def oneroad_smoother(
    vehicle: HalfCar,
    y: np.ndarray,
    channels: list[str] | tuple[str, ...],
    dt: float,
    speed: float,
    road_var: float,
    road_rho: float,
    noise_std: np.ndarray,
    bias_std: np.ndarray,
    x0_mean: np.ndarray,
    x0_cov: np.ndarray,
    compliance: float = 0.0,
    road_filter: np.ndarray | None = None,
    tol: float = 1e-11,
    max_iter: int = 3000,
    x0: np.ndarray | None = None,
    substeps: int = 1,
    interpolation: str = "linear",
) -> OneRoadResult:
    """The posterior mean of the one-road model (module docstring) given ``y`` (N, m):
    a :class:`OneRoadResult`. ``road_var`` (m^2) and ``road_rho`` (per node) are the AR(1)
    road prior's variance and lag-one correlation; ``noise_std``, ``bias_std`` (m,) the
    channels' white-noise and offset std (SI); ``x0_mean``, ``x0_cov`` the first state's
    prior. ``tol``: relative residual at which the conjugate gradients stop; ``x0``: a
    starting guess of ``theta`` (e.g. a previous solution); ``substeps``: road nodes per
    sample (1: the nodes are the samples' positions); ``interpolation``: of the rear
    wheel's road between nodes (:func:`oneroad_model`). A known contact state (wheels off
    the road): :func:`roadbench.estimation.liftoff.liftoff_smoother`."""
    y = np.asarray(y, float)
    model = oneroad_model(vehicle, channels, dt, speed, y.shape[0], compliance, road_filter,
                          substeps, interpolation)
    return posterior_mean(model, y, road_var, road_rho, noise_std, bias_std, x0_mean, x0_cov,
                          road_filter=road_filter, tol=tol, max_iter=max_iter, x0=x0)


def posterior_mean(model: OneRoadModel, y: np.ndarray, road_var: float, road_rho: float,
                   noise_std: np.ndarray, bias_std: np.ndarray, x0_mean: np.ndarray,
                   x0_cov: np.ndarray, road_filter: np.ndarray | None = None,
                   tol: float = 1e-11, max_iter: int = 3000, x0: np.ndarray | None = None,
                   known: tuple[np.ndarray, np.ndarray] | None = None,
                   preconditioner=None, solver: str = "cg",
                   dense_limit: int = DENSE_LIMIT) -> OneRoadResult:
    """The posterior mean of ``model`` (a :class:`OneRoadModel` or one with the same
    ``apply``/``adjoint``/``states_at_samples``) given ``y`` (N, m); arguments as
    :func:`oneroad_smoother`. ``known``: the model's known affine part (data (N, m),
    states (N, 8)), subtracted from ``y`` and added to the states; ``preconditioner``:
    ``f(matvec, rinv, biased, lam_z, p0inv, binv, nz, dim) -> apply`` (None: the
    circulant of :func:`_preconditioner`); ``solver``: ``"cg"`` (preconditioned conjugate
    gradients to ``tol``), ``"dense"`` (the matrix built column by column, ``dim``
    products, and solved by Cholesky: exact to round-off whatever its conditioning) or
    ``"auto"`` (the conjugate gradients, then the dense solve where they stop above ``tol``
    and the system has at most ``dense_limit`` unknowns)."""
    if solver not in ("cg", "dense", "auto"):
        raise ValueError(f"solver must be 'cg', 'dense' or 'auto', got {solver!r}")
    y = np.asarray(y, float)
    m = y.shape[1]
    if known is not None:
        y = y - known[0]
    road_rho = road_rho ** (model.node_stride / model.step)  # the prior's per node
    rinv = 1.0 / np.asarray(noise_std, float) ** 2
    bias_std = np.asarray(bias_std, float)
    biased = np.flatnonzero(bias_std > 0)
    nz = model.n_nodes
    lam_z = ar1_precision(nz, road_rho, road_var)
    p0inv = np.linalg.inv(np.asarray(x0_cov, float))
    binv = 1.0 / bias_std[biased] ** 2
    dim = nz + 8 + biased.size
    matvec = _normal_matvec(model, rinv, biased, lam_z, p0inv, binv)
    # right-hand side: A^T R^-1 y + Lambda mu (road prior mean 0, offsets mean 0)
    gz, gv, gb = model.adjoint(y * rinv)
    rhs = np.concatenate([gz, gv + p0inv @ np.asarray(x0_mean, float), gb[biased]])
    iters, used = 0, "dense"
    if solver != "dense":
        if preconditioner is None:
            precond = _preconditioner(model, matvec, nz, dim, p0inv, binv)
        else:
            precond = preconditioner(matvec, rinv, biased, lam_z, p0inv, binv, nz, dim)
        theta, iters, res = pcg(matvec, rhs, precond, tol, max_iter, x0)
        used = "cg"
    if solver == "dense" or (solver == "auto" and res > tol and dim <= dense_limit):
        theta = dense_solve(matvec, rhs, dim)
        res = float(np.linalg.norm(rhs - matvec(theta)) / (np.linalg.norm(rhs) or 1.0))
        used = "dense"
    z, v0, bb = theta[:nz], theta[nz:nz + 8], theta[nz + 8:]
    b = np.zeros(m)
    b[biased] = bb
    states = model.states_at_samples(z, v0)
    if known is not None:
        states = states + known[1]
    return OneRoadResult(profile=_rear_profile(model, z, road_filter), states=states,
                         nodes=z, offsets=b, iterations=iters, residual=res, solver=used)


def _normal_matvec(model, rinv, biased, lam_z, p0inv, binv):
    """``theta -> (Lambda + A^T R^-1 A) theta`` of ``model`` (theta = [nodes, v0,
    offsets of the biased channels])."""
    nz, m = model.n_nodes, model.m

    def matvec(theta):
        z, v0, bb = theta[:nz], theta[nz:nz + 8], theta[nz + 8:]
        b = np.zeros(m)
        b[biased] = bb
        gz, gv, gb = model.adjoint(model.apply(z, v0, b) * rinv)
        return np.concatenate([gz + lam_z @ z, gv + p0inv @ v0, gb[biased] + binv * bb])

    return matvec


def _preconditioner(model, matvec, nz, dim, p0inv, binv, block_matvec=None):
    """Block-diagonal: a (block-)circulant of the node block and the exact diagonal blocks
    of ``v_0`` and offsets (those of ``block_matvec`` if given). The node block is
    shift-invariant in its interior with the period ``M = model.step`` (one measured node
    in M): its kernels, the columns of M
    consecutive middle nodes, give an M x M matrix per frequency of the polyphase
    components (M = 1: a plain circulant), inverted by FFT."""
    M = model.step // model.node_stride
    P = nz // M  # polyphase length; nodes beyond P M get the diagonal only
    c = (P // 2) * M
    kern = np.zeros((M, M, P))  # kern[i, j, l]: node (p M + i) from node ((p - l) M + j)
    diag = np.zeros(nz)
    for j in range(M):
        e = np.zeros(dim)
        e[c + j] = 1.0
        col = matvec(e)[:nz]
        diag[c + j] = col[c + j]
        idx = np.arange(P * M)
        p_, i_ = np.divmod(idx, M)
        lag = (p_ - c // M) % P
        kern[i_, j, lag] = col[:P * M]
    # symmetrise: K_ij(l) = K_ji(-l)
    kern = 0.5 * (kern + np.transpose(np.roll(kern[:, :, ::-1], 1, axis=2), (1, 0, 2)))
    khat = np.fft.fft(kern, axis=2)  # (M, M, P)
    khat = np.transpose(khat, (2, 0, 1))  # (P, M, M) Hermitian per frequency
    khat = 0.5 * (khat + np.conj(np.transpose(khat, (0, 2, 1))))
    lam, vec = np.linalg.eigh(khat)
    floor = 1e-3 * float(np.median(np.abs(lam)))
    lam = np.maximum(lam, floor)
    kinv = np.einsum("fij,fj,fkj->fik", vec, 1.0 / lam, np.conj(vec))
    tail_diag = np.full(nz - P * M, float(np.median(diag[c:c + M])))
    blocks = []
    for start, size in ((nz, 8), (nz + 8, dim - nz - 8)):
        if size == 0:
            blocks.append(None)
            continue
        mat = np.empty((size, size))
        for i in range(size):
            ei = np.zeros(dim)
            ei[start + i] = 1.0
            mat[:, i] = (block_matvec or matvec)(ei)[start:start + size]
        blocks.append(np.linalg.inv(0.5 * (mat + mat.T)))

    def apply(r):
        out = np.empty_like(r)
        poly = r[:P * M].reshape(P, M)  # poly[p, i] = node p M + i
        rh = np.fft.fft(poly, axis=0)
        sol = np.einsum("fik,fk->fi", kinv, rh)
        out[:P * M] = np.fft.ifft(sol, axis=0).real.ravel()
        out[P * M:nz] = r[P * M:nz] / tail_diag
        out[nz:nz + 8] = blocks[0] @ r[nz:nz + 8]
        if blocks[1] is not None:
            out[nz + 8:] = blocks[1] @ r[nz + 8:]
        return out

    return apply
