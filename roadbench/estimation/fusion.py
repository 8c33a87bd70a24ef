"""One road under both wheels: fusing two wheel tracks into one road.

The rear wheel runs over the front wheel's road one wheelbase ``L`` later, so an estimate
of the road under each wheel is two estimates of one road where both wheels have passed.
:func:`fuse_wheel_tracks` averages them there (the rear track shifted to the front's
level over the points both passed: elevations are relative, and the two tracks' levels
may differ) and keeps each track where only one wheel has been: the front track's last
``L`` and the rear track's first ``L`` of the window. The fractional delay
``L / (v dt)`` samples is handled by cubic-spline interpolation over the sample index.

With errors ``e_f``, ``e_r`` of the two tracks, the fused error on the overlap is
``(e_f + e_r) / 2``: its RMS is at most the mean of the two tracks' RMS (the triangle
inequality) and, for independent errors of equal RMS, ``1 / sqrt(2)`` of it.
"""

from __future__ import annotations

import numpy as np
import scipy.interpolate

__all__ = ["fuse_wheel_tracks"]


def _at(track: np.ndarray, where: np.ndarray) -> np.ndarray:
    """``track`` (one value per sample index) at fractional sample indices ``where``."""
    spline = scipy.interpolate.make_interp_spline(np.arange(len(track)), track, k=3)
    return spline(where)


def fuse_wheel_tracks(profile: np.ndarray, delay_samples: float) -> np.ndarray:
    """The road under the front and rear wheel (N, 2) (m) as one road.

    ``profile`` holds the two estimated tracks at the window's samples: ``[:, 0]`` the
    front wheel's road, ``[:, 1]`` the rear wheel's; ``delay_samples`` is the wheelbase
    over the distance per sample, ``L / (v dt)``. Returns the fused tracks (N, 2), m: each
    the average of both wheels' estimates of the same point of road where both passed it,
    the track's own estimate elsewhere. A delay of at least ``N - 1`` samples (no point of
    road seen by both) returns a copy of ``profile``."""
    profile = np.asarray(profile, dtype=float)
    if profile.ndim != 2 or profile.shape[1] != 2:
        raise ValueError(f"profile must be (N, 2), got shape {profile.shape}")
    n = profile.shape[0]
    if not np.isfinite(delay_samples) or delay_samples <= 0:
        raise ValueError(f"delay_samples must be positive, got {delay_samples}")
    out = profile.copy()
    if delay_samples >= n - 1 or n < 4:
        return out
    front, rear = profile[:, 0], profile[:, 1]
    i = np.arange(n, dtype=float)
    # the front track's points of road that the rear wheel reaches within the window
    both = i + delay_samples <= n - 1
    rear_there = _at(rear, i[both] + delay_samples)
    offset = float(np.mean(front[both] - rear_there))  # the tracks' level difference
    road = front.copy()
    road[both] = 0.5 * (front[both] + rear_there + offset)
    out[:, 0] = road
    # the rear wheel at sample i is on the front's road of sample i - delay
    seen = i - delay_samples >= 0
    out[seen, 1] = _at(road, i[seen] - delay_samples) - offset
    return out
