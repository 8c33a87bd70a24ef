"""The one-road model with a known contact state: wheels that lift off the road.

With unilateral contact (:mod:`roadbench.physics.contact`) a wheel off the road has no
tyre force: its equation loses the tyre stiffness and the road input and carries its share
of the weight, ``-W_i / m_i``. Given *when* each wheel is off the road (the ``airborne``
mask of a drive, one flag per wheel and sample), the one-road model of
:mod:`roadbench.estimation.oneroad` becomes a switched linear system with a known affine
term, and its posterior mean is again the solution of one linear system:

- each step ``k -> k + 1`` is integrated exactly (first-order hold, the rear wheel's kink
  inside the step included) with the configuration of its first sample ``k`` (front
  off, rear off, both, neither). A lift-off or landing inside a step is thus placed at
  the sample before it: the model error is the response to at most one step of the
  wrong configuration per event;
- the measurement of sample ``k`` uses the configuration of sample ``k`` (an airborne
  wheel's acceleration has no road term and the constant ``-W_i / m_i``);
- the known constants (the weight shares) are the response to ``theta = 0``, which
  :meth:`LiftoffModel.constant` returns and the smoother subtracts from the data.

A mask with no flag set gives the plain one-road model's matrices, so its posterior mean
is the same to round-off. :func:`liftoff_smoother` solves it by the one-road
model's conjugate gradients (:func:`~roadbench.estimation.oneroad.posterior_mean`), its
circulant preconditioner scaled to each road node's share of wheels on the road
(:func:`contact_scaled`). With long stretches of road under neither wheel next to near
noise-free data the system is ill-conditioned beyond what that preconditioner bridges
(condition numbers up to 1e16 measured on world 3's truck, where the conjugate gradients
stop at a relative residual near 1e-5 and a meaningless solution); there the default
``solver="auto"`` builds the matrix and solves it by Cholesky (``OneRoadResult.solver`` is
then ``"dense"``; its residual is that of the solution returned).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import scipy.sparse

from roadbench.estimation.oneroad import (
    OneRoadModel,
    OneRoadResult,
    _normal_matvec,
    _preconditioner,
    _step_matrices,
    oneroad_model,
    oneroad_smoother,
    posterior_mean,
)
from roadbench.physics.contact import _Configurations
from roadbench.physics.lti import discretize
from roadbench.physics.vehicle import CHANNELS, HalfCar

__all__ = ["LiftoffModel", "liftoff_model", "liftoff_smoother", "configurations",
           "contact_scaled"]

#: the contact configurations, indexed by ``front_off + 2 * rear_off``
N_CONFIGS = 4


def configurations(vehicle: HalfCar) -> list[tuple[np.ndarray, np.ndarray]]:
    """``(A_c, G_c)`` of each contact configuration of ``vehicle`` (index
    ``front_off + 2 rear_off``), the simulator's law
    (:class:`roadbench.physics.contact._Configurations`): ``G_c`` has the columns
    ``[u_front, u_rear, 1]``, an airborne wheel has no tyre stiffness, no road input and
    its weight share ``-W_i / m_i`` on the constant column."""
    a, g = vehicle.state_space()
    kt = np.array([vehicle.kt1, vehicle.kt2])
    law = _Configurations(a, g, (2, 3), kt, vehicle.static_axle_loads(), 1.0)
    return [law.system((not c & 1, not c & 2)) for c in range(N_CONFIGS)]


@dataclass
class LiftoffModel(OneRoadModel):
    """:class:`~roadbench.estimation.oneroad.OneRoadModel` with a configuration per node
    (``cfg``, (n,) int) and each configuration's matrices stacked on a first axis of 4:
    ``Phis``, ``F0s`` .. ``R1s``, ``Cs``, ``Hfs``, ``Hrs``, and the constants ``Kw`` (4, 8)
    per step and ``Ky`` (4, m) per measurement."""

    cfg: np.ndarray | None = None
    Phis: np.ndarray | None = None
    F0s: np.ndarray | None = None
    F1s: np.ndarray | None = None
    R0s: np.ndarray | None = None
    Rms: np.ndarray | None = None
    R1s: np.ndarray | None = None
    Cs: np.ndarray | None = None
    Hfs: np.ndarray | None = None
    Hrs: np.ndarray | None = None
    Kw: np.ndarray | None = None
    Ky: np.ndarray | None = None
    rows: np.ndarray | None = None
    D: scipy.sparse.csr_matrix | None = None

    def sample_rows(self) -> np.ndarray:
        """The model steps of the measured samples (their own positions)."""
        return self.rows

    def _inputs(self, z):
        n = self.n
        u = self.B @ z
        return u[:n], u[n:2 * n], u[2 * n:]

    def drive(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The step inputs (N-1, 8) and direct terms (N, m) of the nodes ``z``, constants
        excluded."""
        return self.inputs_drive(*self._inputs(z))

    def inputs_drive(self, uf: np.ndarray, ur: np.ndarray, um: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`drive` of given tyre-base inputs (as
        :meth:`OneRoadModel.inputs_drive`), each step in its configuration."""
        c0, c = self.cfg[:-1], self.cfg
        w = (self.F0s[c0] * uf[:-1, None] + self.F1s[c0] * uf[1:, None]
             + self.R0s[c0] * ur[:-1, None] + self.Rms[c0] * um[:-1, None]
             + self.R1s[c0] * ur[1:, None])
        direct = self.Hfs[c] * uf[:, None] + self.Hrs[c] * ur[:, None]
        return w, direct

    def _measure(self, v, direct, extra=None):
        # each model step's output in its configuration (every step through the
        # measurement filter D, else the measured steps alone), plus ``extra`` per step
        idx = slice(None, None, self.step) if self.D is None else slice(None)
        c = self.cfg[idx]
        out = np.empty((c.size, self.m))
        vs, ds = v[idx], direct[idx]
        for k in range(N_CONFIGS):
            at = c == k
            if at.any():
                out[at] = vs[at] @ self.Cs[k].T + ds[at]
        if extra is not None:
            out += extra[idx]
        return out if self.D is None else self.D @ out

    def states(self, z: np.ndarray, v0: np.ndarray) -> np.ndarray:
        """Vehicle states (N, 8) of nodes ``z`` and first state ``v0``, constants
        excluded."""
        w, _ = self.drive(z)
        return _switched_recursion()(self.Phis, self.cfg, np.asarray(v0, float), w)

    def apply(self, z: np.ndarray, v0: np.ndarray, b: np.ndarray | None = None
              ) -> np.ndarray:
        """The linear part of the noise-free measurements (N, m): constants excluded
        (:meth:`constant`)."""
        w, direct = self.drive(z)
        v = _switched_recursion()(self.Phis, self.cfg, np.asarray(v0, float), w)
        out = self._measure(v, direct)
        return out if b is None else out + b

    def constant(self) -> tuple[np.ndarray, np.ndarray]:
        """The response to the weight shares alone (``theta = 0``): measurements (N, m)
        and states (N, 8)."""
        w = self.Kw[self.cfg[:-1]]
        v = _switched_recursion()(self.Phis, self.cfg, np.zeros(8), w)
        return self._measure(v, np.zeros((self.n, self.m)), self.Ky[self.cfg]), v[self.rows]

    def input_response(self, uf: np.ndarray, ur: np.ndarray, um: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
        """Measurements (N, m) and states at the samples (N, 8) of given tyre-base inputs
        from rest, constants excluded (:meth:`OneRoadModel.input_response`)."""
        w, direct = self.inputs_drive(uf, ur, um)
        v = _switched_recursion()(self.Phis, self.cfg, np.zeros(8), w)
        return self._measure(v, direct), v[self.rows]

    def states_at_samples(self, z: np.ndarray, v0: np.ndarray) -> np.ndarray:
        """Vehicle states (N, 8) at the measured samples, constants excluded."""
        return self.states(z, v0)[self.rows]

    def adjoint(self, r: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``A^T r`` of the linear part: on the nodes, the first state, the offsets."""
        n = self.n
        if self.D is not None:
            r = self.D.T @ r
        elif self.step > 1:  # without D the measured steps are every step-th
            full = np.zeros((n, r.shape[1]))
            full[self.rows] = r
            r = full
        c, c0 = self.cfg, self.cfg[:-1]
        g = np.empty((n, 8))
        for k in range(N_CONFIGS):
            at = c == k
            if at.any():
                g[at] = r[at] @ self.Cs[k]
        mu = _switched_adjoint()(self.Phis, self.cfg, g)
        nxt = mu[1:]
        du = np.zeros(3 * n)
        du[:n] = np.einsum("km,km->k", r, self.Hfs[c])
        du[n:2 * n] = np.einsum("km,km->k", r, self.Hrs[c])
        du[:n - 1] += np.einsum("ki,ki->k", nxt, self.F0s[c0])
        du[1:n] += np.einsum("ki,ki->k", nxt, self.F1s[c0])
        du[n:2 * n - 1] += np.einsum("ki,ki->k", nxt, self.R0s[c0])
        du[2 * n:3 * n - 1] += np.einsum("ki,ki->k", nxt, self.Rms[c0])
        du[n + 1:2 * n] += np.einsum("ki,ki->k", nxt, self.R1s[c0])
        return self.B.T @ du, mu[0], r.sum(axis=0)


def liftoff_model(vehicle: HalfCar, channels, dt: float, speed: float, n_samples: int,
                  airborne: np.ndarray, compliance: float = 0.0,
                  road_filter: np.ndarray | None = None, substeps: int = 1,
                  measure_filter: np.ndarray | None = None,
                  node_stride: int = 1) -> LiftoffModel:
    """The :class:`LiftoffModel` of ``vehicle`` (arguments as
    :func:`~roadbench.estimation.oneroad.oneroad_model`, linear interpolation of the rear
    road) with ``airborne`` bool: each wheel off the road at each sample ((n_samples, 2),
    each of a sample's ``substeps`` model steps in its configuration) or at each model
    step (``((n - 1) substeps + 1, 2)``, ``n`` the model's samples: events placed at the
    model step).

    ``measure_filter``: FIR taps (``2 h substeps + 1``, centred, on the model's steps) that
    act on every model step's output before the samples are taken (a decimating sensor's
    anti-aliasing filter, e.g. ``scipy.signal.decimate``'s): sample ``k`` is
    ``sum_t taps[t] out[(k + h) substeps + t - h substeps]``. The model then spans ``h``
    samples more at each end (``n = n_samples + 2 h``): its first state, whose prior the
    smoother takes, is ``h`` samples before the first measured one, and a step-wise
    ``airborne`` covers the whole span.

    ``node_stride``: model steps per road node (dividing ``substeps``; 1: a node per step),
    the road piecewise linear between nodes and each step integrated exactly (no road
    filter then)."""
    step = int(substeps)
    ext = 0
    if measure_filter is not None:
        taps = np.asarray(measure_filter, float)
        if taps.ndim != 1 or taps.size % (2 * step) != 1:
            raise ValueError(f"measure_filter must have 2 h substeps + 1 taps for a whole h, "
                             f"got {taps.size} taps for {step} substeps")
        ext = (taps.size - 1) // (2 * step)
    n_model = int(n_samples) + 2 * ext
    base = oneroad_model(vehicle, channels, dt, speed, n_model, compliance, road_filter,
                         substeps)
    air = np.zeros((base.n, 2), bool) if airborne is None else np.asarray(airborne, bool)
    per_sample = air.shape == (int(n_samples), 2) and ext == 0
    if air.shape != (base.n, 2) and not per_sample:
        want = f"({base.n}, 2)" if ext else f"({n_samples}, 2) or ({base.n}, 2)"
        raise ValueError(f"airborne must be {want}, got {air.shape}")
    cfg = air[:, 0].astype(np.int64) + 2 * air[:, 1].astype(np.int64)
    if air.shape != (base.n, 2):
        cfg = np.repeat(cfg, step)[:base.n]
    c = float(compliance)
    veh = vehicle.replace(kt1=vehicle.kt1 / (1.0 + vehicle.kt1 * c),
                          kt2=vehicle.kt2 / (1.0 + vehicle.kt2 * c))
    h = dt / step
    frac = base.delay - np.floor(base.delay + 1e-9)
    frac = 0.0 if frac < 1e-9 else frac
    cm, hm = veh.measurement(list(channels))
    mats = {k: [] for k in ("Phis", "F0s", "F1s", "R0s", "Rms", "R1s", "Cs", "Hfs", "Hrs",
                            "Kw", "Ky")}
    for ac, gc in configurations(veh):
        for key, val in zip(("Phis", "F0s", "F1s", "R0s", "Rms", "R1s"),
                            _step_matrices(ac, gc[:, :2], h, frac), strict=True):
            mats[key].append(val)
        _, k0, k1 = discretize(ac, gc[:, 2:], h, hold="foh")
        mats["Kw"].append((k0 + k1)[:, 0])
        cc, hh, ky = cm.copy(), hm.copy(), np.zeros(len(channels))
        for j, name in enumerate(channels):
            kind, idx = CHANNELS[name]
            if kind == "acc":
                cc[j], hh[j], ky[j] = ac[idx], gc[idx, :2], gc[idx, 2]
        mats["Cs"].append(cc)
        mats["Hfs"].append(hh[:, 0])
        mats["Hrs"].append(hh[:, 1])
        mats["Ky"].append(ky)
    rows = (np.arange(int(n_samples)) + ext) * step
    D = None
    if measure_filter is not None:
        lags = np.arange(taps.size) - ext * step
        D = scipy.sparse.csr_matrix(
            (np.tile(taps, rows.size),
             (np.repeat(np.arange(rows.size), taps.size), (rows[:, None] + lags).ravel())),
            shape=(rows.size, base.n))
    fields = {f: getattr(base, f) for f in OneRoadModel.__dataclass_fields__}
    r = int(node_stride)
    if r > 1:
        if road_filter is not None or step % r:
            raise ValueError(f"node_stride {r} must divide substeps {step} and needs no "
                             "road_filter")
        fields |= _coarse_nodes(base.n, base.delay, r)
    return LiftoffModel(**fields, cfg=cfg, rows=rows, D=D,
                        **{k: np.array(v) for k, v in mats.items()})


def liftoff_smoother(vehicle: HalfCar, y: np.ndarray, channels, dt: float, speed: float,
                     road_var: float, road_rho: float, noise_std: np.ndarray,
                     bias_std: np.ndarray, x0_mean: np.ndarray, x0_cov: np.ndarray,
                     airborne: np.ndarray | None = None, compliance: float = 0.0,
                     road_filter: np.ndarray | None = None, tol: float = 1e-11,
                     max_iter: int = 3000, x0: np.ndarray | None = None,
                     substeps: int = 1, solver: str = "auto",
                     measure_filter: np.ndarray | None = None,
                     node_stride: int = 1,
                     known: tuple[np.ndarray, np.ndarray] | None = None) -> OneRoadResult:
    """The posterior mean of the one-road model with the contact state ``airborne``
    (bool, each wheel off the road at each sample or model step, as
    :func:`liftoff_model`; None or no flag and no ``measure_filter``: the plain
    :func:`~roadbench.estimation.oneroad.oneroad_smoother`), arguments as that function's
    (linear interpolation of the rear road); ``measure_filter`` as
    :func:`liftoff_model`'s (then ``x0_mean``, ``x0_cov`` are the prior of the state ``h``
    samples before ``y``'s first), ``node_stride`` too; ``solver`` as
    :func:`~roadbench.estimation.oneroad.posterior_mean`'s (default ``"auto"``: the
    conjugate gradients, the dense solve where they do not converge); ``known``: a further
    known affine part (measurements, states at the samples), e.g. the response to a known
    pavement deflection (:meth:`LiftoffModel.input_response`): a
    :class:`~roadbench.estimation.oneroad.OneRoadResult`, its states with the weight
    shares' response (at the measured samples)."""
    y = np.asarray(y, float)
    kw = dict(road_var=road_var, road_rho=road_rho, noise_std=noise_std, bias_std=bias_std,
              x0_mean=x0_mean, x0_cov=x0_cov, tol=tol, max_iter=max_iter, x0=x0)
    if (measure_filter is None and node_stride == 1 and known is None
            and (airborne is None or not np.any(airborne))):
        return oneroad_smoother(vehicle, y, channels, dt, speed, compliance=compliance,
                                road_filter=road_filter, substeps=substeps, **kw)
    n = y.shape[0]
    model = liftoff_model(vehicle, channels, dt, speed, n, airborne, compliance, road_filter,
                          substeps, measure_filter, node_stride)
    # the always-on-road model (through the same measurement filter, on the same nodes)
    plain = (oneroad_model(vehicle, channels, dt, speed, n, compliance, road_filter, substeps)
             if measure_filter is None and node_stride == 1 else
             liftoff_model(vehicle, channels, dt, speed, n, None, compliance, road_filter,
                           substeps, measure_filter, node_stride))

    def precond(matvec, rinv, biased, lam_z, p0inv, binv, nz, dim):
        # the always-on-road model's, scaled to each node's share of wheels on the road
        on_road = _normal_matvec(plain, rinv, biased, lam_z, p0inv, binv)
        return contact_scaled(
            _preconditioner(plain, on_road, nz, dim, p0inv, binv, block_matvec=matvec),
            plain, on_road, model.cfg, lam_z, nz, dim)

    constant = model.constant()
    if known is not None:
        constant = (constant[0] + known[0], constant[1] + known[1])
    return posterior_mean(model, y, road_filter=road_filter, known=constant,
                          preconditioner=precond, solver=solver, **kw)


def _coarse_nodes(n: int, delay: float, r: int) -> dict:
    """``B``, ``offset``, ``n_nodes`` and ``node_stride`` of ``n`` model steps whose road
    is piecewise linear between nodes ``r`` steps apart (node ``j`` at step
    ``(j - offset) r``): each wheel's input at a step, and the rear's where it crosses a
    step (``delay`` steps behind the front), is the linear interpolation of two nodes."""
    di = int(np.floor(delay + 1e-9))
    frac = delay - di
    offset = int(np.ceil((delay + 1.0) / r))
    n_nodes = offset + (n - 1) // r + 2
    k = np.arange(n)
    rows, cols, vals = [], [], []

    def put(row, pos):
        p = pos / r + offset
        j = np.floor(p + 1e-9).astype(np.int64)
        w = np.clip(p - j, 0.0, 1.0)
        rows.extend([row, row])
        cols.extend([j, j + 1])
        vals.extend([1.0 - w, w])

    put(k, k.astype(float))
    put(n + k, k - delay)
    if frac >= 1e-9:
        put(2 * n + k, (k - di).astype(float))  # the step the rear crosses within step k
    B = scipy.sparse.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(3 * n, n_nodes))
    return {"B": B, "offset": offset, "n_nodes": n_nodes, "node_stride": r}


def contact_scaled(precond, plain, on_road, cfg, lam_z, nz, dim):
    """``precond`` (of the always-on-road model) scaled on the node block as
    ``S^-1 P S^-1``, ``S_j^2`` the ratio of node ``j``'s approximate diagonal with and
    without lift-off: its prior plus the data's share of the wheels on the road when
    they read it (each wheel half the always-on-road data diagonal)."""
    n = plain.n
    on_f = (cfg & 1) == 0
    on_r = (cfg & 2) == 0
    bf, br = plain.B[:n], plain.B[n:2 * n]
    seen = 0.5 * (bf.T @ on_f.astype(float) + br.T @ on_r.astype(float))
    every = 0.5 * (bf.T @ np.ones(n) + br.T @ np.ones(n))
    c = nz // 2
    e = np.zeros(dim)
    e[c] = 1.0
    prior = lam_z.diagonal()
    data = max(float(on_road(e)[c]) - prior[c], 0.0)
    s_inv = np.ones(dim)
    s_inv[:nz] = np.sqrt((prior + data * every) / (prior + data * seen))

    def apply(r):
        return s_inv * precond(s_inv * r)

    return apply


# --------------------------------------------------------------------------- kernels
def _rec_sw(Phis, cfg, v0, w):
    n = w.shape[0] + 1
    s = v0.size
    v = np.empty((n, s))
    for i in range(s):
        v[0, i] = v0[i]
    for k in range(n - 1):
        c = cfg[k]
        for i in range(s):
            acc = w[k, i]
            for j in range(s):
                acc += Phis[c, i, j] * v[k, j]
            v[k + 1, i] = acc
    return v


def _adj_sw(Phis, cfg, g):
    n, s = g.shape
    mu = np.empty((n, s))
    for i in range(s):
        mu[n - 1, i] = g[n - 1, i]
    for k in range(n - 2, -1, -1):
        c = cfg[k]
        for i in range(s):
            acc = g[k, i]
            for j in range(s):
                acc += Phis[c, j, i] * mu[k + 1, j]
            mu[k, i] = acc
    return mu


@functools.cache
def _switched_recursion():
    from roadbench.estimation._kernels import _numba

    nb = _numba()
    return _rec_sw if nb is None else nb.njit(cache=True)(_rec_sw)


@functools.cache
def _switched_adjoint():
    from roadbench.estimation._kernels import _numba

    nb = _numba()
    return _adj_sw if nb is None else nb.njit(cache=True)(_adj_sw)
