"""The tyre's envelope of the road (world 3): the 250 mm moving average of ASTM E1926.

A tyre does not follow a road point by point: its contact patch bridges features
shorter than itself. ASTM E1926 (and the World Bank Technical Paper 46, Sayers,
Gillespie & Paterson 1986, that it follows) models this by a moving average of the
profile over a 250 mm base before the quarter car; :mod:`roadbench.condition.iri` applies
the same base to the IRI. :func:`envelope` takes the average of the *linearly
interpolated* profile over ``[x - B/2, x + B/2]`` (the continuous moving average of what
:meth:`RoadProfile.elevation` returns, trapezoidal weights, exact), centred so that it
adds no delay, with the profile held at its end values beyond its ends (as
:meth:`RoadProfile.elevation` does).

Its frequency response on a sinusoid of wavenumber ``n`` (cycles/m) is the analytical
``sinc(n B) = sin(pi n B) / (pi n B)`` (first zero at the 250 mm wavelength), and a step
becomes a straight ramp of length ``B`` centred on the edge
(``tests/test_envelope.py`` checks both). Both wheels follow the same enveloped profile,
so the rear wheel's enveloped road is the front's one wheelbase later, exactly.
"""

from __future__ import annotations

import numpy as np

from roadbench.physics.road import RoadProfile

__all__ = ["ENVELOPE_BASE", "envelope", "envelope_response"]

#: The base length of the moving average, m (ASTM E1926, the same as the IRI's).
ENVELOPE_BASE = 0.25


def envelope(profile: RoadProfile, base: float = ENVELOPE_BASE) -> RoadProfile:
    """The profile the tyre follows: the centred ``base``-m (default 250 mm) moving average
    of ``profile`` on the same grid, m. ``base`` must be a whole even number of samples
    (the 250 mm base on any grid of 1, 2.5, 5 or 12.5 mm); ``ValueError`` otherwise."""
    dx = profile.dx
    k = base / dx
    if not np.isfinite(k) or k < 2 or abs(k - round(k)) > 1e-6 * k or round(k) % 2:
        raise ValueError(f"the envelope's base ({base:g} m) must be an even number of samples "
                         f"of the profile's spacing ({dx:g} m)")
    k = int(round(k))
    # trapezoidal weights: the exact mean of the piecewise-linear profile over k intervals
    w = np.ones(k + 1)
    w[0] = w[-1] = 0.5
    w /= k
    half = k // 2
    z = np.pad(profile.z, half, mode="edge")
    out = np.convolve(z, w, mode="valid")
    meta = dict(profile.meta) | {"envelope": f"moving average {base:g} m (ASTM E1926)"}
    return RoadProfile(profile.x, out, label=f"{profile.label}, enveloped ({base:g} m)",
                       meta=meta)


def envelope_response(wavenumber: np.ndarray | float, base: float = ENVELOPE_BASE) -> np.ndarray:
    """The analytical amplitude response of the moving average, ``sinc(n base)``, at
    wavenumbers ``n`` (cycles/m); dimensionless."""
    return np.sinc(np.asarray(wavenumber, float) * base)
