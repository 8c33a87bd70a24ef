"""The wheelbase-consistency term ``W`` of the objectives ``J1W``, ``J2W``
(:class:`roadbench.estimation.objectives.MVEObjective`, its base): the rear wheel runs
over the front wheel's road ``tau = (a1 + a2) / speed`` later, so the MVE's road inputs
under the two wheels, one delayed by ``tau``, must agree; ``W`` is the energy of their
low-passed difference over a normalising energy, fused into the compiled pass where it
can be (:func:`roadbench.estimation._kernels.modal_pass`)."""

from __future__ import annotations

import numpy as np

from roadbench.estimation import _kernels
from roadbench.physics.vehicle import PARAMETER_NAMES

__all__ = ["WheelbaseTerm"]


class WheelbaseTerm:
    """``W`` of :class:`~roadbench.estimation.objectives.MVEObjective` (its base: the
    methods read the objective's ``task``, ``engine``, the low-pass ``_wb_sos``,
    ``_wb_zi``, ``_wb_compliance``, the cache ``_wb_fused`` and ``_road_norm``)."""

    def _fused_wheelbase(
        self, params: np.ndarray
    ) -> tuple[int, float, np.ndarray, np.ndarray] | None:
        """``(i0, frac, sos, h)`` for the compiled pass's wheelbase energy, or None where
        it does not apply (numpy path, compliance profiled out, no low-pass, a wheelbase
        that differs between the candidates, fewer than 2 overlapping samples); ``h`` is
        the low-pass's response to ones from its steady step state (~1)."""
        if (self._wb_compliance or self._wb_sos is None or not _kernels.numba_enabled()):
            return None
        ia1, ia2 = PARAMETER_NAMES.index("a1"), PARAMETER_NAMES.index("a2")
        tau = (params[:, ia1] + params[:, ia2]) / (self.task.speed * self.task.dt)
        if not np.all(tau == tau[0]):
            return None
        tau = float(tau[0])
        i0 = int(np.floor(tau))
        n_ov = self.engine._y.shape[0] - i0 - 1
        if n_ov < 2:
            return None
        cached = self._wb_fused.get(tau)
        if cached is None:
            import scipy.signal
            h = scipy.signal.sosfilt(self._wb_sos, np.ones(n_ov), zi=self._wb_zi)[0]
            cached = self._wb_fused[tau] = (i0, tau - i0, self._wb_sos, h)
        return cached

    def _wheelbase_term(
        self, params: np.ndarray, road: np.ndarray, force: np.ndarray | None
    ) -> np.ndarray:
        """``W`` (B,) from road inputs (B, N, 2) and tyre forces (B, N, 2) (needed only
        with ``wheelbase_compliance``)."""
        ia1, ia2 = PARAMETER_NAMES.index("a1"), PARAMETER_NAMES.index("a2")
        tau = (params[:, ia1] + params[:, ia2]) / (self.task.speed * self.task.dt)
        if np.all(tau == tau[0]):  # the usual case (a1, a2 known): no copies
            return self._mismatch(road, force, float(tau[0]))
        out = np.empty(params.shape[0])
        for t in np.unique(tau):
            sel = np.flatnonzero(tau == t)
            out[sel] = self._mismatch(road[sel], None if force is None else force[sel], float(t))
        return out

    def _mismatch(self, road: np.ndarray, force: np.ndarray | None, tau: float) -> np.ndarray:
        """``W`` (b,) of road inputs and tyre forces (b, N, 2), rear delayed ``tau`` samples.

        ``e = u_front(t) - u_rear(t + tau)``, mean removed, low-passed; returns
        ``|e|²`` over the normalising energy. With ``wheelbase_compliance`` the same
        difference ``g`` of the tyre forces is formed too and the pavement compliance
        ``c`` minimising ``|e + c g|²`` is profiled out in closed form.
        """
        i0 = int(np.floor(tau))
        frac = tau - i0
        n_ov = road.shape[1] - i0 - 1
        if n_ov < 2:
            return np.zeros(road.shape[0])
        k = 2 if self._wb_compliance else 1
        if k == 1 and self._wb_sos is not None and _kernels.numba_enabled():
            ee = _kernels.wheelbase_energy(road, i0, frac, n_ov, self._wb_sos, self._wb_zi)
            return ee / self._road_norm
        front = road[:, :n_ov, 0]
        rear = road[:, i0:i0 + n_ov, 1]
        if frac:
            rear = (1.0 - frac) * rear + frac * road[:, i0 + 1:i0 + 1 + n_ov, 1]
        diff = np.empty((road.shape[0], k, n_ov))
        np.subtract(front, rear, out=diff[:, 0])
        if k == 2:
            rear_f = force[:, i0:i0 + n_ov, 1]
            if frac:
                rear_f = (1.0 - frac) * rear_f + frac * force[:, i0 + 1:i0 + 1 + n_ov, 1]
            np.subtract(force[:, :n_ov, 0], rear_f, out=diff[:, 1])
        diff -= diff.mean(axis=2, keepdims=True)
        if self._wb_sos is not None:
            import scipy.signal
            zi = self._wb_zi[:, None, None, :] * diff[None, :, :, :1]
            diff = scipy.signal.sosfilt(self._wb_sos, diff, axis=2, zi=zi)[0]
        e = diff[:, 0]
        ee = np.einsum("bn,bn->b", e, e)
        if k == 2:  # profile out a pavement compliance c: min_c |e + c g|^2
            g = diff[:, 1]
            eg = np.einsum("bn,bn->b", e, g)
            gg = np.einsum("bn,bn->b", g, g)
            ee = np.maximum(ee - np.where(gg > 0, eg**2 / np.where(gg > 0, gg, 1.0), 0.0), 0.0)
        return ee / self._road_norm

    def wheelbase_mismatch(self, road: np.ndarray, force: np.ndarray, wheelbase: float) -> float:
        """``W`` of one road-input estimate (N, 2) with tyre forces (N, 2), for a vehicle
        of ``wheelbase`` (m)."""
        tau = wheelbase / (self.task.speed * self.task.dt)
        return float(self._mismatch(road[None], force[None], tau)[0])
