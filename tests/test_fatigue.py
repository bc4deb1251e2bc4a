"""Tests of epw_mmae.fatigue: closed forms, quadrature, simulation, the `rainflow` package."""

from __future__ import annotations

import numpy as np
import pytest
import rainflow  # independent cross-check only; the model package does not use it
import scipy.integrate
from epw_mmae import fatigue, spectral
from epw_mmae.spectral import SpectralMoments, spectral_moments
from scipy.special import gamma

UNIT = fatigue.SNCurve(k=3.0, C=1.0, name="unit test curve")


# --------------------------------------------------------------------------------------------
# S-N curves
# --------------------------------------------------------------------------------------------


def test_sn_from_point_and_basquin():
    sn = fatigue.SNCurve.from_point(100e6, 1e6, 5.0)
    assert sn.C == pytest.approx(1e6 * (100e6) ** 5, rel=1e-12)
    assert sn.cycles_to_failure(100e6) == pytest.approx(1e6, rel=1e-12)
    assert sn.cycles_to_failure(200e6) == pytest.approx(1e6 / 32, rel=1e-12)
    # Basquin S_a = sigma_f (2N)^b: at N = 1e7, S_a = 900 MPa * (2e7)^-0.102
    b = fatigue.AL2024_T4_SMOOTH_BASQUIN
    assert b.k == pytest.approx(1 / 0.102)
    assert b.cycles_to_failure(900e6 * (2e7) ** -0.102) == pytest.approx(1e7, rel=1e-10)
    # panel curves pass through their 5e8-cycle strengths (physics-data section 7)
    assert fatigue.AL2024_T3_LOWER_PANEL.cycles_to_failure(138e6) == pytest.approx(5e8, rel=1e-12)
    assert fatigue.AL7075_T6_UPPER_PANEL.cycles_to_failure(159e6) == pytest.approx(5e8, rel=1e-12)
    assert fatigue.AL7075_T6_UPPER_PANEL.k == pytest.approx(1 / 0.143)
    assert fatigue.wing_panel_sn_curve("lower", k=4.0).k == 4.0
    with pytest.raises(ValueError, match="k must be.*C must be"):
        fatigue.SNCurve(k=-1.0, C=0.0)


def test_sn_damage_sum():
    sn = fatigue.SNCurve.from_point(1.0, 8.0, 3.0)  # C = 8
    assert sn.damage([1.0, 2.0], [4.0, 1.0]) == pytest.approx(4 / 8 + 1 * 8 / 8)


# --------------------------------------------------------------------------------------------
# Spectral damage: closed forms against quadrature of the amplitude densities
# --------------------------------------------------------------------------------------------


def _moments_rect(f1, f2, G0=1.0):
    """Moments of G = G0 on [f1, f2], closed form m_i = G0 (2 pi)^i (f2^(i+1) - f1^(i+1))/(i+1)."""
    m = {i: G0 * (2 * np.pi) ** i * (f2 ** (i + 1) - f1 ** (i + 1)) / (i + 1) for i in (0, 1, 2, 4)}
    return SpectralMoments.of(m[0], m[1], m[2], m[4])


def test_narrow_band_vs_rayleigh_quadrature():
    mom = _moments_rect(0.8, 1.2, G0=(40e6) ** 2 / 0.4)  # 40 MPa RMS
    sn = fatigue.AL2024_T3_LOWER_PANEL
    T = 3600.0
    s0 = np.sqrt(mom.m0)
    nu0 = np.sqrt(mom.m2 / mom.m0) / (2 * np.pi)
    # D = nu0 T int S^k p(S) dS / C, p Rayleigh of scale sqrt(m0); integrate in x = S/s0
    q, _ = scipy.integrate.quad(lambda x: x**sn.k * x * np.exp(-x * x / 2), 0, np.inf)
    expected = nu0 * T * s0**sn.k * q / sn.C
    assert fatigue.narrow_band_damage(mom, T, sn) == pytest.approx(expected, rel=1e-9)
    # closed form of the Rayleigh moment: 2^(k/2) Gamma(1 + k/2)
    assert q == pytest.approx(2 ** (sn.k / 2) * gamma(1 + sn.k / 2), rel=1e-9)


@pytest.mark.parametrize("k", [3.0, 5.0, 9.8])
def test_dirlik_vs_quadrature_of_range_density(k):
    # Dirlik's original density of rainflow RANGES S, Z = S / (2 sqrt(m0)):
    # p(S) = [G1/Q e^(-Z/Q) + G2 Z/R^2 e^(-Z^2/(2R^2)) + G3 Z e^(-Z^2/2)] / (2 sqrt(m0)),
    # D = nu_p T int (S/2)^k p(S) dS / C.  Quadrature of it checks the amplitude closed form.
    mom = _moments_rect(0.5, 6.0)
    m0, m1, m2, m4 = mom.m0, mom.m1, mom.m2, mom.m4
    xm = m1 / m0 * np.sqrt(m2 / m4)
    g = m2 / np.sqrt(m0 * m4)
    G1 = 2 * (xm - g**2) / (1 + g**2)
    R = (g - xm - G1**2) / (1 - g - G1 + G1**2)
    G2 = (1 - g - G1 + G1**2) / (1 - R)
    G3 = 1 - G1 - G2
    Q = 1.25 * (g - G3 - G2 * R) / G1
    assert G1 > 0 and G2 > 0 and G3 > 0  # a genuinely mixed case
    def pdf_z(z):
        return (
            G1 / Q * np.exp(-z / Q)
            + G2 * z / R**2 * np.exp(-z * z / (2 * R * R))
            + G3 * z * np.exp(-z * z / 2)
        )

    # S/2 = Z sqrt(m0); p(S) dS = pdf_z(Z) dZ
    q, _ = scipy.integrate.quad(lambda z: (z * np.sqrt(m0)) ** k * pdf_z(z), 0, np.inf, limit=200)
    nu_p = np.sqrt(m4 / m2) / (2 * np.pi)
    sn = fatigue.SNCurve(k, 1.0)
    assert fatigue.dirlik_damage(mom, 10.0, sn) == pytest.approx(nu_p * 10.0 * q, rel=1e-8)
    # the density integrates to 1
    assert scipy.integrate.quad(pdf_z, 0, np.inf)[0] == pytest.approx(1.0, rel=1e-10)


@pytest.mark.parametrize("k", [3.0, 5.0, 9.8])
def test_dirlik_tends_to_narrow_band(k):
    # rectangular bands [1 - eps, 1 + eps] Hz: alpha_2 -> 1 as eps -> 0
    sn = fatigue.SNCurve(k, 1.0)
    prev = np.inf
    for eps in (0.3, 0.1, 0.03, 0.01, 1e-3, 1e-4):
        mom = _moments_rect(1 - eps, 1 + eps)
        one_minus_a2 = 1 - spectral.bandwidth_alpha2(mom)
        D_dk = fatigue.dirlik_damage(mom, 1.0, sn)
        gap = abs(D_dk / fatigue.narrow_band_damage(mom, 1.0, sn) - 1)
        # measured: the gap is about (k/4 .. k/2)(1 - alpha_2); bound it by k (1 - alpha_2)
        assert gap <= k * one_minus_a2
        assert gap < prev
        prev = gap
    assert prev < 1e-7  # at 1 - alpha_2 = 6.7e-9


def test_damage_per_channel_and_large_k_no_overflow():
    # two channels at once, S in Pa and k = 9.8: (2 m0)^(k/2) ~ 1e75 would overflow intermediate
    # products in linear form for larger k; the log-space evaluation equals the per-channel calls
    f = np.linspace(0.5, 3.0, 2001)
    G = np.column_stack([np.full_like(f, (50e6) ** 2 / 2.5), np.full_like(f, (80e6) ** 2 / 2.5)])
    mom2 = spectral_moments(f, G)
    sn = fatigue.AL2024_T3_LOWER_PANEL
    for fn in (fatigue.narrow_band_damage, fatigue.dirlik_damage):
        both = fn(mom2, 1e4, sn)
        for j in range(2):
            single = fn(spectral_moments(f, G[:, j]), 1e4, sn)
            assert both[j] == pytest.approx(single, rel=1e-12)
        # amplitude scaling: D ~ sigma^k
        assert both[1] / both[0] == pytest.approx((80 / 50) ** sn.k, rel=1e-9)


# --------------------------------------------------------------------------------------------
# Spectral damage against rainflow counting of simulated Gaussian processes
# --------------------------------------------------------------------------------------------


def _gaussian_process(f, G, rng):
    """Stationary Gaussian sample path with one-sided PSD G per Hz on the FFT grid f = k df.

    Complex-normal Fourier coefficients c_k, E|c_k|^2 = 2 G_k df, give z = Re sum c_k e^(i w_k t)
    with variance sum G_k df (the same construction as inputs.synthesize_profile, written out
    independently here).
    """
    df = f[1] - f[0]
    N = 2 * (f.size - 1)
    c = np.sqrt(G * df) * (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size))
    c[0] = c[-1] = 0.0
    return np.fft.irfft(0.5 * N * c, n=N)


def test_narrow_band_vs_rainflow_oscillator():
    # Stress = response of a lightly damped oscillator (f_n = 1 Hz, zeta = 0.02) to white
    # noise: PSD |H|^2, band-limited to 3 f_n (the tail holds 1e-4 of the variance), sampled at
    # 32 Hz (peak-sampling bias on the damage < 0.5 % for k = 3), 2^21 samples = 65,536 s,
    # about 65,000 cycles.
    fs, N, fn, zeta = 32.0, 2**21, 1.0, 0.02
    f = np.fft.rfftfreq(N, 1 / fs)
    wn, w = 2 * np.pi * fn, 2 * np.pi * f
    G = 1.0 / np.abs(wn**2 - w**2 + 2j * zeta * wn * w) ** 2
    G[f > 3 * fn] = 0.0
    G *= (100e6) ** 2 / spectral_moments(f, G, (0,)).m0  # 100 MPa RMS
    mom = spectral_moments(f, G)
    s = _gaussian_process(f, G, np.random.default_rng(12345))
    sn = fatigue.SNCurve.from_point(100e6, 1e6, 3.0)
    T = N / fs
    ratio = fatigue.rainflow_damage(s, sn) / fatigue.narrow_band_damage(mom, T, sn)
    # Expected: alpha_2 = 0.964 here, for which narrow band over-predicts rainflow by ~1.5 %
    # (Dirlik predicts 0.983; 20 seeds gave 0.986).  Statistical sd of the ratio over seeds
    # at this length: 1.1 %.  Tolerance: 1.5 % bias + 4 sd.
    assert spectral.bandwidth_alpha2(mom) > 0.95
    assert ratio == pytest.approx(1.0, abs=0.06)
    D_nb = fatigue.narrow_band_damage(mom, T, sn)
    assert ratio == pytest.approx(fatigue.dirlik_damage(mom, T, sn) / D_nb, abs=0.045)


def test_dirlik_vs_rainflow_two_modes():
    # Broad band: two oscillator modes, 1 Hz and 8 Hz (zeta = 0.05, comparable variances),
    # band-limited to 16 Hz, sampled at 64 Hz, 2^20 samples.  alpha_2 = 0.75.
    fs, N = 64.0, 2**20
    f = np.fft.rfftfreq(N, 1 / fs)
    w = 2 * np.pi * f

    def mode(fn, zeta=0.05):
        g = 1.0 / np.abs((2 * np.pi * fn) ** 2 - w**2 + 2j * zeta * 2 * np.pi * fn * w) ** 2
        return g / g.max()

    G = mode(1.0) + 0.2 * mode(8.0)
    G[f > 16.0] = 0.0
    G *= (60e6) ** 2 / spectral_moments(f, G, (0,)).m0
    mom = spectral_moments(f, G)
    s = _gaussian_process(f, G, np.random.default_rng(777))
    sn = fatigue.SNCurve.from_point(100e6, 1e6, 3.0)
    T = N / fs
    D_rf = fatigue.rainflow_damage(s, sn)
    # Dirlik's model error for such spectra is a few %, the statistical sd 0.6 % (20 seeds gave
    # rainflow/Dirlik = 1.007 +- 0.006); the brief asks for 15-20 %, we hold it to 10 %.
    assert D_rf / fatigue.dirlik_damage(mom, T, sn) == pytest.approx(1.0, abs=0.10)
    # and the case is genuinely broad band: narrow band over-predicts by > 25 % (measured 40 %)
    assert D_rf / fatigue.narrow_band_damage(mom, T, sn) < 0.8
    assert spectral.bandwidth_alpha2(mom) < 0.8


# --------------------------------------------------------------------------------------------
# Rainflow counting
# --------------------------------------------------------------------------------------------


def test_rainflow_astm_example():
    # ASTM E1049-85 fig. 6 / table 4: -2, 1, -3, 5, -1, 3, -4, 4, -2 gives
    # range 3: 0.5, 4: 1.5, 6: 0.5, 8: 1.0, 9: 0.5 (checked by hand step by step)
    ranges, counts = fatigue.rainflow_cycles([-2, 1, -3, 5, -1, 3, -4, 4, -2])
    table = {}
    for r, c in zip(ranges, counts):
        table[r] = table.get(r, 0.0) + c
    assert table == {3.0: 0.5, 4.0: 1.5, 6.0: 0.5, 8.0: 1.0, 9.0: 0.5}
    # Miner by hand with amplitude = range/2, k = 3, C = 1:
    # 0.5*1.5^3 + 1.5*2^3 + 0.5*3^3 + 1*4^3 + 0.5*4.5^3 = 1.6875 + 12 + 13.5 + 64 + 45.5625
    assert fatigue.rainflow_damage([-2, 1, -3, 5, -1, 3, -4, 4, -2], UNIT) == pytest.approx(136.75)


def _package_cycles(x):
    return np.array([(r, c) for r, _mean, c, _i, _j in rainflow.extract_cycles(x)]).reshape(-1, 2)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rainflow_matches_package_on_random_signals(seed):
    rng = np.random.default_rng(seed)
    signals = [
        rng.standard_normal(5000),  # white: a reversal nearly every other sample
        np.cumsum(rng.standard_normal(5000)),  # random walk: nested cycles, long stack
        rng.integers(-3, 4, 3000).astype(float),  # integers: plateaus and equal ranges
        np.repeat(rng.standard_normal(300), rng.integers(1, 4, 300)),  # plateaus everywhere
    ]
    for x in signals:
        ranges, counts = fatigue.rainflow_cycles(x)
        ref = _package_cycles(x)
        np.testing.assert_array_equal(ranges, ref[:, 0])
        np.testing.assert_array_equal(counts, ref[:, 1])


def test_rainflow_sine():
    # n full periods of a sampled sine starting and ending at 0 (peaks on samples):
    # n - 1 full cycles of range 2a from the interior, plus half cycles at the ends
    a, n = 2.0, 50
    t = np.arange(0, n * 40 + 1) / 40
    x = a * np.sin(2 * np.pi * t)
    ranges, counts = fatigue.rainflow_cycles(x)
    full = np.isclose(ranges, 2 * a)
    assert np.sum(counts[full]) == pytest.approx(n - 0.5)  # 2n - 1 half-cycle equivalents
    assert np.sum(counts[~full] * ranges[~full]) == pytest.approx(a)  # two end halves of range a
    # damage ~ (n - 0.5) a^k / C + 2 * 0.5 (a/2)^k / C
    assert fatigue.rainflow_damage(x, UNIT) == pytest.approx((n - 0.5) * a**3 + (a / 2) ** 3)


def test_rainflow_degenerate():
    assert fatigue.rainflow_cycles([]).ranges.size == 0
    assert fatigue.rainflow_cycles([1.0, 1.0, 1.0]).ranges.size == 0
    r, c = fatigue.rainflow_cycles([0.0, 2.0])  # one half cycle
    assert list(r) == [2.0] and list(c) == [0.5]
    np.testing.assert_array_equal(fatigue.rainflow_reversals([0, 1, 1, 2, 0, 0, 3]), [0, 2, 0, 3])


# --------------------------------------------------------------------------------------------
# Service profile
# --------------------------------------------------------------------------------------------


def test_combine_damage_and_resource_ratio():
    regimes = [
        fatigue.DamageRegime(2e-9, 3600.0 * 1e4, "flight in turbulence"),  # per second
        (1e-6, 5000.0),  # per taxi run, 5000 runs
    ]
    assert fatigue.combine_damage(regimes) == pytest.approx(2e-9 * 3.6e7 + 1e-6 * 5000)
    assert fatigue.combine_damage([]) == 0.0
    assert fatigue.resource_ratio(0.13, 0.1) == pytest.approx(1.3)
    with pytest.raises(ValueError, match="regime 0.*regime 1"):
        fatigue.combine_damage([(-1.0, 1.0), ("x",)])
    with pytest.raises(ValueError):
        fatigue.resource_ratio(1.0, 0.0)
