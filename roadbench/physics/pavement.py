"""The pavement: a two-layer Euler–Bernoulli beam on a nonlinear Pasternak foundation.

Paper sections 3.2–3.3 (eqs. 5–19) with the corrections of ``docs/paper-notes.md``:

    rhoA w_tt + D_x w_xxxx + V_x ∫_0^t E'(t-τ) w_xxxx(τ) dτ
        + k1 w + k3 w³ + mu w_t - Gp w_xx = Σ_i P_i(t) δ(x - x_i(t))

``w`` is the deflection, positive **downward** (the direction of the wheel loads
``P_i``); ``E(t) = A1 e^(-αt) + B1 e^(-βt)`` is the Burgers relaxation modulus of the
asphalt layer. The beam is simply supported on ``[0, L]``; Galerkin trial functions are
``phi_k(x) = sin(k π x / L)``, orthogonal for every linear term, so each mode obeys

    rhoA q_k'' + mu q_k' + s_k q_k - V_x b_k⁴ (α A1 za_k + β B1 zb_k) = f_k(t)
    za_k' = q_k - α za_k,       zb_k' = q_k - β zb_k

with ``b_k = kπ/L``, ``s_k = D_x b_k⁴ + Gp b_k² + k1`` and the modal load
``f_k = (2/L) [Σ_i P_i sin(b_k x_i) - ∫ k3 w³ sin(b_k x) dx]``. The two internal
variables per mode carry the hereditary integral exactly (docs/paper-notes.md): with
``E'(s) = -α A1 e^(-αs) - β B1 e^(-βs)``, ``∫ E'(t-τ) q(τ) dτ = -(α A1 za + β B1 zb)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

__all__ = ["Pavement", "Burgers"]


@dataclass(frozen=True)
class Burgers:
    """Burgers model of the asphalt layer (Table 2; Pa and Pa s)."""

    EV1: float = 23172e6
    EV2: float = 10730e6
    eta1: float = 4313e6
    eta2: float = 2457e6

    @property
    def p1(self) -> float:
        """s (eq. 8)."""
        return (self.eta1 + self.eta2) / self.EV2 + self.eta1 / self.EV1

    @property
    def p2(self) -> float:
        """s² (eq. 8)."""
        return self.eta1 * self.eta2 / (self.EV1 * self.EV2)

    @property
    def q1(self) -> float:
        """Pa s (eq. 8)."""
        return self.eta1

    @property
    def q2(self) -> float:
        """Pa s² (eq. 8)."""
        return self.eta1 * self.eta2 / self.EV2

    def _disc(self) -> float:
        return math.sqrt(self.p1**2 - 4.0 * self.p2)

    @property
    def alpha(self) -> float:
        """Fast relaxation rate, 1/s (eq. 10, the larger root)."""
        return (self.p1 + self._disc()) / (2.0 * self.p2)

    @property
    def beta(self) -> float:
        """Slow relaxation rate, 1/s (eq. 10)."""
        return (self.p1 - self._disc()) / (2.0 * self.p2)

    @property
    def A1(self) -> float:
        """Pa (eq. 10)."""
        return (self.alpha * self.q2 - self.q1) / self._disc()

    @property
    def B1(self) -> float:
        """Pa; paper notes correction: (q1 - β q2)/sqrt(p1² - 4 p2), not the printed (q1 - β q1)."""
        return (self.q1 - self.beta * self.q2) / self._disc()

    def relaxation_modulus(self, t: np.ndarray | float) -> np.ndarray:
        """E(t) = A1 e^(-αt) + B1 e^(-βt), Pa."""
        t = np.asarray(t, float)
        return self.A1 * np.exp(-self.alpha * t) + self.B1 * np.exp(-self.beta * t)

    def relaxation_rate(self, t: np.ndarray | float) -> np.ndarray:
        """dE/dt (Pa/s)."""
        t = np.asarray(t, float)
        return -self.alpha * self.A1 * np.exp(-self.alpha * t) - self.beta * self.B1 * np.exp(
            -self.beta * t
        )


@dataclass(frozen=True)
class Pavement:
    """Pavement and foundation parameters (Tables 1–2, SI units).

    Defaults are the paper's; densities are not printed there (docs/paper-notes.md: 2400 and
    2000 kg/m³ assumed). Switches ``viscoelastic`` and the coefficients allow the
    reduced models used for validation (e.g. ``k3=0, mu=0``).
    """

    k1: float = 100e6  # N/m², Winkler stiffness per metre of beam
    k3: float = 100e6  # N/m⁴, cubic stiffness (docs/paper-notes.md units)
    mu: float = 0.3e6  # N s/m², viscous foundation damping
    Gp: float = 6.66e7  # N, Pasternak shear parameter
    E1: float = 21237e6  # Pa, asphalt stiffness modulus
    E2: float = 400e6  # Pa, base course modulus
    h1: float = 0.2  # m
    h2: float = 0.2  # m
    B: float = 1.0  # m, width
    L: float = 140.0  # m, length
    rho1: float = 2400.0  # kg/m³, asphalt (assumed, docs/paper-notes.md)
    rho2: float = 2000.0  # kg/m³, base (assumed, docs/paper-notes.md)
    burgers: Burgers = Burgers()
    viscoelastic: bool = True

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool | Burgers):
                continue
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"pavement parameter {f.name} must be finite and >= 0, got {v}")
        for name in ("E1", "h1", "B", "L"):
            if getattr(self, name) <= 0:
                raise ValueError(f"pavement parameter {name} must be positive")

    def static_compliance(self) -> float:
        """Static deflection per unit point load of the beam on its Pasternak foundation
        (infinite beam, elastic layers), ``1 / (2 sqrt(k1) sqrt(Gp + 2 sqrt(Dx k1)))``,
        m/N (0 for a rigid road, ``k1 = 0``)."""
        if self.k1 <= 0:
            return 0.0
        return 1.0 / (2.0 * math.sqrt(self.k1) * math.sqrt(self.Gp
                                                           + 2.0 * math.sqrt(self.Dx * self.k1)))

    # ------------------------------------------------------------- section properties
    @property
    def h0(self) -> float:
        """Depth of the neutral axis below the surface, m (eq. 6)."""
        e1, e2, h1, h2 = self.E1, self.E2, self.h1, self.h2
        return (e1 * h1**2 + e2 * (2 * h1 + h2) * h2) / (2 * e1 * h1 + 2 * e2 * h2)

    @property
    def Dx(self) -> float:
        """Flexural rigidity, N m² (eq. 13)."""
        h0, h1, h2, b = self.h0, self.h1, self.h2, self.B
        return (
            self.E1 * b * (h0**3 - (h0 - h1) ** 3) / 3.0
            + self.E2 * b * ((h0 - h1) ** 3 - (h0 - h1 - h2) ** 3) / 3.0
        )

    @property
    def Vx(self) -> float:
        """Viscoelastic section factor, m³ (eq. 14)."""
        h0, h1 = self.h0, self.h1
        return self.B * (h0**3 - (h0 - h1) ** 3) / 3.0

    @property
    def rhoA(self) -> float:
        """Mass per unit length, kg/m."""
        return self.B * (self.rho1 * self.h1 + self.rho2 * self.h2)

    # ------------------------------------------------------------- modal data
    def wavenumbers(self, n_modes: int) -> np.ndarray:
        """b_k = k π / L for k = 1..n_modes, 1/m."""
        return np.arange(1, n_modes + 1) * np.pi / self.L

    def modal_stiffness(self, n_modes: int) -> np.ndarray:
        """Elastic modal stiffness per unit length s_k = D b⁴ + Gp b² + k1, N/m²."""
        b = self.wavenumbers(n_modes)
        return self.Dx * b**4 + self.Gp * b**2 + self.k1

    def modal_system(self, n_modes: int) -> tuple[np.ndarray, np.ndarray]:
        """Per-mode continuous systems ``(A, g)``: ``A`` (n, 4, 4), ``g`` (n, 4).

        State ``[q, q_dot, za, zb]`` of mode k, input the modal load ``f_k`` (N/m):
        ``d/dt state = A state + g f_k``.
        """
        b4 = self.wavenumbers(n_modes) ** 4
        s = self.modal_stiffness(n_modes)
        m = self.rhoA
        a = np.zeros((n_modes, 4, 4))
        a[:, 0, 1] = 1.0
        a[:, 1, 0] = -s / m
        a[:, 1, 1] = -self.mu / m
        if self.viscoelastic:
            bg = self.burgers
            a[:, 1, 2] = self.Vx * b4 * bg.alpha * bg.A1 / m
            a[:, 1, 3] = self.Vx * b4 * bg.beta * bg.B1 / m
            a[:, 2, 0] = 1.0
            a[:, 2, 2] = -bg.alpha
            a[:, 3, 0] = 1.0
            a[:, 3, 3] = -bg.beta
        else:
            a[:, 2, 2] = -1.0  # decoupled, decaying dummies
            a[:, 3, 3] = -1.0
        g = np.zeros((n_modes, 4))
        g[:, 1] = 1.0 / m
        return a, g

    def natural_frequencies(self, n_modes: int) -> np.ndarray:
        """Undamped elastic modal frequencies sqrt(s_k / rhoA) / 2π, Hz."""
        return np.sqrt(self.modal_stiffness(n_modes) / self.rhoA) / (2 * np.pi)

    @property
    def characteristic_length(self) -> float:
        """1/λ with λ = (k1 / 4 D_x)^(1/4), m: the length scale of the deflection basin.

        ``inf`` without a Winkler foundation (``k1 = 0``); see :attr:`basin_length`.
        """
        if self.k1 == 0.0:
            return math.inf
        return (4.0 * self.Dx / self.k1) ** 0.25

    @property
    def basin_length(self) -> float:
        """Length scale of the deflection basin under a point load, m (finite).

        :attr:`characteristic_length` on a Winkler foundation (``k1 > 0``); without one,
        the length ``sqrt(D_x / Gp)`` over which the Pasternak layer rounds the basin's
        kink, or ``L / π`` (the first mode's) on a bare beam.
        """
        if self.k1 > 0.0:
            return self.characteristic_length
        if self.Gp > 0.0:
            return math.sqrt(self.Dx / self.Gp)
        return self.L / math.pi
