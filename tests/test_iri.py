"""IRI (ASTM E1926) against independent references.

References, none of which uses ``roadbench.condition.iri``'s own machinery:

* the ST/PR matrices for dx = 0.25 m tabulated in World Bank Technical Paper 46 /
  ASTM E1926 (as reproduced in public IRI programs, e.g. the comments of Sroubek et
  al.'s reference code and several vendor implementations);
* the golden car's complex frequency response written out here from its two equations
  of motion (Sayers 1995, TRR 1501: the IRI of a sinusoid is its slope amplitude times
  the response gain, times 2/pi for the mean of a rectified sine);
* a time-domain integration (scipy ``solve_ivp``, DOP853) of the same car in
  displacement form, driven by the elevation rather than the slope;
* random-vibration theory: for a Gaussian profile the mean rectified output is
  sqrt(2/pi) times its RMS, which is the integral of the response gain squared times
  the slope PSD.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp, trapezoid  # np.trapezoid needs numpy >= 2

from roadbench.condition.iri import (
    IRI_FAIR_MAX,
    IRI_GOOD_MAX,
    baselength_samples,
    golden_car_matrices,
    iri,
    iri_condition,
    iri_segments,
    rectified_slope,
)
from roadbench.physics.road import ISO8608_GD0, RoadProfile

# The golden car of ASTM E1926 written out again, per unit sprung mass.
K1, K2, C, MU = 653.0, 63.3, 6.0, 0.15
V = 80.0 / 3.6

# TP 46 / ASTM E1926 state-transition matrices for dx = 0.25 m (7 significant digits).
ST_025 = np.array(
    [
        [0.9966071, 0.01091514, -0.002083274, 0.0003190145],
        [-0.5563044, 0.9438768, -0.8324718, 0.05064701],
        [0.02153176, 0.002126763, 0.7508714, 0.008221888],
        [3.335013, 0.3376467, -39.12762, 0.4347564],
    ]
)
PR_025 = np.array([0.005476107, 1.388776, 0.2275968, 35.79262])


def stroke_gain(wavelength: np.ndarray | float) -> np.ndarray:
    """|suspension stroke / road input| of the golden car at 80 km/h, from its equations.

    Sprung:   zs'' = -K2 (zs - zu) - C (zs' - zu')
    Unsprung: MU zu'' = K2 (zs - zu) + C (zs' - zu') - K1 (zu - y)
    With s = i omega: Zs = T Zu, T = (C s + K2) / (s² + C s + K2), and
    Zu / Y = K1 / (MU s² + C s + K2 + K1 - (C s + K2) T); the stroke is (T - 1) Zu. The
    system is linear, so the same ratio holds between stroke slope and input slope.
    """
    s = 1j * 2.0 * np.pi * V / np.asarray(wavelength, float)
    t = (C * s + K2) / (s * s + C * s + K2)
    zu = K1 / (MU * s * s + C * s + K2 + K1 - (C * s + K2) * t)
    return np.abs((t - 1.0) * zu)


def sinusoid_iri(amplitude: float, wavelength: float, dx: float) -> float:
    """Steady-state IRI (m/km) of ``amplitude * sin(2 pi x / wavelength)`` sampled at ``dx``.

    Slope amplitude ``a k`` (k = 2 pi / wavelength). The moving average over a base B
    multiplies a sinusoid by (1/B) ∫_{-B}^{0} e^{i k s} ds, of modulus
    sin(k B / 2) / (k B / 2) = np.sinc(B / wavelength). Holding each step's input
    constant over dx (zero-order hold) multiplies the fundamental by np.sinc(dx /
    wavelength) (the images near multiples of 1/dx are filtered out by the car, < 1e-5
    here). The mean of a rectified sine is 2/pi of its amplitude.
    """
    base = baselength_samples(dx) * dx
    k = 2.0 * np.pi / wavelength
    slope = amplitude * k * abs(np.sinc(base / wavelength)) * abs(np.sinc(dx / wavelength))
    return float(1000.0 * (2.0 / np.pi) * slope * stroke_gain(wavelength))


def sine(amplitude: float, wavelength: float, length: float, dx: float) -> np.ndarray:
    x = dx * np.arange(int(round(length / dx)) + 1)
    return amplitude * np.sin(2.0 * np.pi * x / wavelength + 0.3)


# ------------------------------------------------------------------ published matrices
def test_matrices_match_published_025m_values():
    """ST and 3 of 4 PR entries match the tabulated values to their 7 printed digits.

    Measured: max relative difference 3.8e-7 over ST and PR[1:]. PR[0] differs by
    1.8e-5 relative: the tabulated 0.005476107 against 0.005476206 from both the matrix
    exponential and a 40-term Taylor series here. PR[0] is O(dt³) and results from a
    cancellation, so the table most likely carries a single-precision error there
    (float32 arithmetic gives errors of that size); we keep the exact value and allow
    3e-5 for that one entry. The IRI effect is ~1e-7 (next test).
    """
    st, pr = golden_car_matrices(0.25)
    np.testing.assert_allclose(st, ST_025, rtol=1e-6, atol=0)
    np.testing.assert_allclose(pr[1:], PR_025[1:], rtol=1e-6, atol=0)
    assert abs(pr[0] / PR_025[0] - 1) < 3e-5

    # independent exactness check: Taylor series of expm and of its integral
    a = np.array(
        [[0, 1, 0, 0], [-K2, -C, K2, C], [0, 0, 0, 1], [K2 / MU, C / MU, -(K1 + K2) / MU, -C / MU]]
    )
    b = np.array([0, 0, 0, K1 / MU])
    dt = 0.25 / V
    st_series, pr_series, term = np.eye(4), np.zeros(4), np.eye(4)
    for n in range(1, 41):
        pr_series += term @ b * dt / n  # term = (A dt)^(n-1) / (n-1)!
        term = term @ a * dt / n
        st_series += term
    np.testing.assert_allclose(st, st_series, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(pr, pr_series, rtol=1e-12, atol=0)


def _standard_loop_025(z: np.ndarray, i_init: int) -> float:
    """The E1926 program's loop at dx = 0.25 m with the tabulated ST/PR matrices:
    Z1 = Z3 = slope over the first ``i_init`` samples, Z2 = Z4 = 0, IRI = mean |Z1 - Z3|."""
    dx = 0.25
    state = np.array([1.0, 0.0, 1.0, 0.0]) * (z[i_init] - z[0]) / (i_init * dx)
    total = 0.0
    for i in range(1, z.size):
        state = ST_025 @ state + PR_025 * (z[i] - z[i - 1]) / dx
        total += abs(state[0] - state[2])
    return 1000.0 * total / (z.size - 1)


def test_standard_loop_with_published_matrices_gives_same_iri():
    """The E1926 program's loop with the tabulated 0.25 m matrices vs iri().

    Written as in the standard: base of 1 sample at 0.25 m, Z1 = Z3 = slope over 11 m,
    Z2 = Z4 = 0, IRI = mean |Z1 - Z3|. Measured: agreement to 1.3e-7 relative (the
    difference comes from the table's PR[0]); asserted 1e-6.
    """
    dx = 0.25
    for seed in (0, 1):
        z = RoadProfile.iso8608("C", 200.0, dx, seed).z
        assert iri(z, dx) == pytest.approx(_standard_loop_025(z, 44), rel=1e-6)


@pytest.mark.parametrize("length", [5.0, 8.0, 11.25, 30.0])
def test_short_profiles_against_the_standards_loop_with_published_matrices(length):
    """Profiles from 5 m: the E1926 loop with the tabulated 0.25 m ST/PR matrices,
    initialised with the slope over the first min(11 m, length - one base), against
    iri(). Measured: < 3e-7 relative (the table's PR[0]); asserted 1e-6."""
    dx = 0.25
    for seed in (0, 1, 2):
        z = RoadProfile.iso8608("C", length, dx, seed).z
        reference = _standard_loop_025(z, min(44, z.size - 2))
        assert iri(z, dx) == pytest.approx(reference, rel=1e-6)


# ------------------------------------------------------------------ sinusoids
@pytest.mark.parametrize("wavelength", [1.0, 2.5, 5.0, 10.0, 20.0])
@pytest.mark.parametrize("dx", [0.01, 0.05])
def test_sinusoid_segments_match_frequency_response(wavelength, dx):
    """Steady-state 20 m segments (past 200 m, where the start-up transient has decayed by
    e^-23) equal the analytical IRI of the sinusoid. Asserted 1e-3 relative.

    Measured worst case: 4.9e-5 (dx 0.01, 1 m) and 6.0e-4 (dx 0.05, 1 m: the output is
    sampled only 20 times a period, and mean |sampled sine| differs from 2/pi by O(1/N²)).
    """
    amplitude = 1e-3
    z = sine(amplitude, wavelength, 300.0, dx)
    df = iri_segments(z, dx, segment=20.0)
    steady = df[df.start_m >= 200.0].iri_m_per_km.to_numpy()
    assert steady.size == 5
    np.testing.assert_allclose(steady, sinusoid_iri(amplitude, wavelength, dx), rtol=1e-3)


@pytest.mark.parametrize("wavelength", [1.0, 2.5, 5.0, 10.0, 20.0])
def test_long_sinusoid_whole_window_matches_frequency_response(wavelength):
    """iri() of a 20 km sinusoid at dx = 0.01 m, start-up transient included, within 1e-3.

    The transient (sprung mode decaying over ~8.6 m) is diluted by the length; measured
    worst case 3.0e-4 (20 m wavelength).
    """
    amplitude = 5e-4
    z = sine(amplitude, wavelength, 20000.0, 0.01)
    assert iri(z, 0.01) == pytest.approx(sinusoid_iri(amplitude, wavelength, 0.01), rel=1e-3)


# ------------------------------------------------------------------ second formulation
@pytest.mark.parametrize("seed", [0, 1])
def test_matches_time_domain_integration(seed):
    """Exact discrete method vs solve_ivp of the displacement-form quarter car.

    The ODE states are displacements and velocities (not the standard's slopes), driven
    by the elevation of the linearly interpolated k-point moving average of the profile
    (whose slope over each step is the standard's input), starting at rest on the 11 m
    grade: zs = zu = y, zs' = zu' = V * grade. Output (zs' - zu') / V at each sample.
    Measured: IRI agrees to 2.4e-14, pointwise to 5e-13 of the mean; asserted 1e-8 / 1e-7
    (the integrator's error where the input's slope jumps is what could grow).
    """
    profile = RoadProfile.iso8608("C", 100.0, 0.05, seed)
    z, dx = profile.z, profile.dx
    k = baselength_samples(dx)
    i11 = int(round(11.0 / dx))
    grade = (z[i11] - z[0]) / (i11 * dx)
    smooth = np.convolve(z, np.ones(k) / k, mode="valid")  # node n = j + k - 1
    nodes = dx * np.arange(k - 1, z.size)

    def rhs(t, q):
        y = np.interp(nodes[0] + V * t, nodes, smooth)
        zs, vs, zu, vu = q
        f = K2 * (zs - zu) + C * (vs - vu)
        return [vs, -f, vu, (f - K1 * (zu - y)) / MU]

    t_out = (nodes[1:] - nodes[0]) / V
    sol = solve_ivp(
        rhs, (0.0, t_out[-1]), [smooth[0], V * grade, smooth[0], V * grade],
        method="DOP853", rtol=1e-10, atol=1e-14, t_eval=t_out, max_step=dx / V,
    )
    assert sol.success
    ode = np.abs(sol.y[1] - sol.y[3]) / V
    x, exact = rectified_slope(z, dx)
    np.testing.assert_allclose(x, nodes[1:] - nodes[0] + (k - 1) * dx)
    assert np.max(np.abs(ode - exact)) < 1e-7 * exact.mean()
    assert iri(z, dx) == pytest.approx(1000.0 * ode.mean(), rel=1e-8)


def test_fast_recursion_equals_the_standards_loop():
    """The modal lfilter recursion equals the plain 4x4 loop of the standard's program.

    Same ST/PR, so this checks only the fast path. Measured: largest difference 2e-15 m/m,
    2e-12 of the mean output (rounding, largest relative near zero crossings); asserted
    1e-10 of the mean.
    """
    z, dx = RoadProfile.iso8608("D", 60.0, 0.05, 7).z, 0.05
    st, pr = golden_car_matrices(dx)
    k, i11 = baselength_samples(dx), 220
    state = np.array([1.0, 0.0, 1.0, 0.0]) * (z[i11] - z[0]) / (i11 * dx)
    out = []
    for i in range(k, z.size):
        state = st @ state + pr * (z[i] - z[i - k]) / (k * dx)
        out.append(abs(state[0] - state[2]))
    fast = rectified_slope(z, dx)[1]
    assert np.max(np.abs(fast - out)) < 1e-10 * np.mean(out)


def test_iso_profile_matches_random_vibration_theory():
    """Mean IRI of 20 ISO 8608 class C profiles (1 km, dx 0.05) vs theory.

    With waviness 2 the slope PSD is flat, (2 pi n0)² G_d(n0), from the generator's 0.01
    cycles/m to Nyquist. The output variance is ∫ |gain|² sinc²(0.25 n) sinc²(dx n) G_s dn
    and a Gaussian output's mean rectified value is sqrt(2/pi) times its RMS.
    Measured: 8.700 m/km vs 8.683 m/km theory (+0.19 %, standard error 0.12 %);
    asserted 1 % (the profiles are sums of many random-phase harmonics, close to but not
    exactly Gaussian).
    """
    dx = 0.05
    n = np.linspace(0.01, 0.5 / dx, 200001)
    gain2 = stroke_gain(1.0 / n) ** 2 * np.sinc(0.25 * n) ** 2 * np.sinc(dx * n) ** 2
    slope_psd = (2.0 * np.pi * 0.1) ** 2 * ISO8608_GD0["C"]
    theory = 1000.0 * math.sqrt(2.0 / math.pi) * math.sqrt(trapezoid(gain2, n) * slope_psd)
    values = [iri(RoadProfile.iso8608("C", 1000.0, dx, s).z, dx) for s in range(20)]
    assert np.mean(values) == pytest.approx(theory, rel=0.01)


# ------------------------------------------------------------------ invariances
@pytest.mark.parametrize("dx", [0.05, 0.3])
def test_offset_and_grade_leave_iri_unchanged(dx):
    """A constant offset and a linear grade change nothing, even where 11/dx is not an
    integer (dx = 0.3 m), because the initial slope is divided by the true distance and
    a grade g adds exactly the car's equilibrium state g (1, 0, 1, 0) to every step.
    Measured ~1e-13 relative (rounding of the 100 m offset); asserted 1e-9. A pure 5 %
    grade gives 1e-12 m/km (rounding, 2e-14 of the grade); asserted below 1e-9 m/km.
    """
    x = dx * np.arange(int(round(120.0 / dx)) + 1)
    z = RoadProfile.iso8608("B", 120.0, dx, 3).z
    base = iri(z, dx)
    assert iri(z + 100.0, dx) == pytest.approx(base, rel=1e-9)
    assert iri(z + 100.0 + 0.03 * x, dx) == pytest.approx(base, rel=1e-9)
    assert iri(-0.05 * x, dx) == pytest.approx(0.0, abs=1e-9)


def test_flat_road_is_zero():
    assert iri(np.zeros(2001), 0.05) == 0.0
    assert (iri_segments(np.zeros(2001), 0.05).iri_m_per_km == 0.0).all()


def test_iri_scales_linearly_with_amplitude():
    z = RoadProfile.iso8608("C", 50.0, 0.05, 11).z
    assert iri(3.7 * z, 0.05) == pytest.approx(3.7 * iri(z, 0.05), rel=1e-12)
    assert iri(-z, 0.05) == pytest.approx(iri(z, 0.05), rel=1e-12)


def test_sample_spacing_independence():
    """A smooth profile (30 sinusoids, wavelengths 1.5–40 m) at dx = 0.01 and 0.05 m.

    Both spacings use the same 0.25 m base (25 and 5 samples); what differs is the hold
    over a step, a gain sinc(dx / wavelength), at most 1 - sinc(0.05/1.5) = 1.8e-3 for the
    shortest wave. Asserted 2e-3; measured 2.0e-4.
    """
    rng = np.random.default_rng(0)
    lams = np.geomspace(1.5, 40.0, 30)
    phase = rng.uniform(0.0, 2.0 * np.pi, lams.size)
    amp = 2e-5 * lams

    def sampled(dx: float) -> np.ndarray:
        x = dx * np.arange(int(round(200.0 / dx)) + 1)
        return (amp[:, None] * np.sin(2 * np.pi * x / lams[:, None] + phase[:, None])).sum(0)

    assert iri(sampled(0.05), 0.05) == pytest.approx(iri(sampled(0.01), 0.01), rel=2e-3)


# ------------------------------------------------------------------ segments
def test_segments_layout_and_whole_window():
    """Boundaries every 10 m from 0; the whole-window value is the step-weighted mean."""
    z, dx = RoadProfile.iso8608("C", 95.0, 0.05, 5).z, 0.05
    df = iri_segments(z, dx)
    assert list(df.columns) == ["start_m", "end_m", "iri_m_per_km"]
    np.testing.assert_allclose(df.start_m, 10.0 * np.arange(10))
    np.testing.assert_allclose(df.end_m, [*(10.0 * np.arange(1, 10)), 95.0])
    whole = iri(z, dx)
    assert df.attrs["iri_m_per_km"] == pytest.approx(whole, rel=1e-14)
    k = baselength_samples(dx)
    steps = np.array([200 - (k - 1)] + [200] * 8 + [100])  # first segment starts at step k
    assert np.average(df.iri_m_per_km, weights=steps) == pytest.approx(whole, rel=1e-12)
    one = iri_segments(z, dx, segment=1000.0)
    assert one.iri_m_per_km.iloc[0] == pytest.approx(whole, rel=1e-14)


def test_segments_do_not_depend_on_where_the_profile_ends():
    """The car is run once and is causal: cutting the profile at 60 m leaves the first six
    segments unchanged (exactly, up to rounding), and x_start only relabels."""
    z, dx = RoadProfile.iso8608("C", 100.0, 0.05, 9).z, 0.05
    full = iri_segments(z, dx)
    cut = iri_segments(z[:1201], dx)
    np.testing.assert_allclose(cut.iri_m_per_km, full.iri_m_per_km[:6], rtol=1e-12)
    shifted = iri_segments(z, dx, x_start=500.0)
    np.testing.assert_allclose(shifted.start_m, full.start_m + 500.0)
    np.testing.assert_allclose(shifted.iri_m_per_km, full.iri_m_per_km)


# ------------------------------------------------------------------ errors and bands
@pytest.mark.parametrize(
    "z, dx, match",
    [
        (np.r_[np.zeros(300), np.nan, np.zeros(300)], 0.05, "NaN"),
        (np.r_[np.zeros(300), np.inf, np.zeros(300)], 0.05, "NaN or infinite"),
        (np.zeros(601), 0.0, "positive"),
        (np.zeros(601), -0.05, "positive"),
        (np.zeros(601), float("nan"), "finite"),
        (np.zeros(99), 0.05, "too short"),  # 4.9 m < 5 m
        (np.zeros((2, 600)), 0.05, "1-D"),
    ],
)
def test_bad_input_raises_one_line_value_error(z, dx, match):
    with pytest.raises(ValueError, match=match) as info:
        iri(z, dx)
    assert "\n" not in str(info.value)
    with pytest.raises(ValueError, match=match):
        iri_segments(z, dx)


def test_shortest_accepted_profile():
    assert iri(np.zeros(101), 0.05) == 0.0  # 5 m
    with pytest.raises(ValueError, match="segment"):
        iri_segments(np.zeros(601), 0.05, segment=0.0)


def test_condition_bands_follow_23_cfr_490():
    """Good < 95 in/mi, fair 95–170 in/mi, poor > 170 in/mi (23 CFR 490.313(b)(1))."""
    assert IRI_GOOD_MAX == pytest.approx(95 * 25.4e-3 / 1609.344 * 1000, rel=1e-12)
    assert IRI_FAIR_MAX == pytest.approx(170 * 25.4e-3 / 1609.344 * 1000, rel=1e-12)
    assert iri_condition(0.0) == "good"
    assert iri_condition(1.499) == "good"
    assert iri_condition(1.5) == "fair"
    assert iri_condition(IRI_FAIR_MAX) == "fair"
    assert iri_condition(2.69) == "poor"
    for bad in (float("nan"), -0.1):
        with pytest.raises(ValueError, match="IRI"):
            iri_condition(bad)
