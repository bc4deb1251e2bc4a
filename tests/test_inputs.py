"""Tests of epw_mmae.inputs against closed forms and independent numerical methods."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
import scipy.signal
from epw_mmae import inputs
from scipy.special import gamma

V = 100.0  # airspeed of the seed's case [m/s]
L = 762.0  # CS-25 scale length [m]


# --------------------------------------------------------------------------------------------
# Discrete gust
# --------------------------------------------------------------------------------------------


def test_one_minus_cosine_shape():
    H, U = 50.0, 12.0
    s = np.array([-1.0, 0.0, H / 2, H, 1.5 * H, 2 * H, 2 * H + 1e-9, 3 * H])
    u = inputs.one_minus_cosine_gust(s, H, U)
    # (U/2)(1 - cos(pi s/H)): 0 at 0 and 2H, U at H, U/2 at H/2 and 3H/2, 0 outside
    np.testing.assert_allclose(u, [0.0, 0.0, U / 2, U, U / 2, 0.0, 0.0, 0.0], atol=1e-12)
    # the area under the gust is U H (closed form of int (U/2)(1 - cos) over one period)
    ss = np.linspace(0.0, 2 * H, 20001)
    area = scipy.integrate.simpson(inputs.one_minus_cosine_gust(ss, H, U), x=ss)
    assert area == pytest.approx(U * H, rel=1e-10)


def test_reference_gust_velocity_spot_values():
    h = [0.0, 2286.0, 4572.0, 11430.0, 18288.0]
    expected = [17.07, (17.07 + 13.41) / 2, 13.41, (13.41 + 6.36) / 2, 6.36]
    np.testing.assert_allclose(inputs.cs25_reference_gust_velocity(h), expected, rtol=1e-12)
    assert inputs.cs25_reference_gust_velocity(0.0, at_VD=True) == pytest.approx(17.07 / 2)
    with pytest.raises(ValueError):
        inputs.cs25_reference_gust_velocity(-10.0)


def test_design_gust_velocity_spot_values():
    # (9/107)^(1/6) by hand: ln 9 - ln 107 = 2.197225 - 4.672829 = -2.475604, /6 = -0.412601,
    # exp(-0.412601) = 0.661927
    np.testing.assert_allclose(
        inputs.cs25_design_gust_velocity([107.0, 9.0], 17.07, 1.0),
        [17.07, 17.07 * 0.661927],
        rtol=2e-6,
    )
    assert inputs.cs25_design_gust_velocity(107.0, 17.07, 0.8) == pytest.approx(17.07 * 0.8)


def test_flight_profile_alleviation_spot_values():
    # R1 = R2 = 1, Z_mo -> 0: F_gm = sqrt(tan(pi/4)) = 1 and F_gz -> 1
    assert inputs.flight_profile_alleviation(1e-9, 1.0, 1.0, 1.0) == pytest.approx(1.0)
    # Hand values: R1 = 0.8, R2 = 0.6, Z_mo = 12000 m:
    # F_gz = 1 - 12000/76200 = 0.842520, tan(0.2 pi) = 0.726543,
    # F_gm = sqrt(0.6 * 0.726543) = 0.660247, F_g = 0.751383
    Fg = inputs.flight_profile_alleviation(12000.0, 0.8, 1.0, 0.6)
    assert Fg == pytest.approx(0.751383, abs=2e-6)
    # linear to 1.0 at Z_mo (CS 25.341(a)(6))
    Fg_half = inputs.flight_profile_alleviation(12000.0, 0.8, 1.0, 0.6, altitude_m=6000.0)
    assert Fg_half == pytest.approx(0.5 * (0.751383 + 1.0), abs=2e-6)
    assert inputs.flight_profile_alleviation(12000.0, 0.8, 1.0, 0.6, altitude_m=12000.0) == 1.0
    with pytest.raises(ValueError, match="MLW.*MZFW"):
        inputs.flight_profile_alleviation(12000.0, 2.0, 1.0, 3.0)


def test_gradients():
    H = inputs.cs25_gradients(12)
    assert H[0] == 9.0 and H[-1] == 107.0 and H.size == 12
    ratios = H[1:] / H[:-1]
    np.testing.assert_allclose(ratios, (107.0 / 9.0) ** (1 / 11), rtol=1e-12)


# --------------------------------------------------------------------------------------------
# Continuous turbulence
# --------------------------------------------------------------------------------------------


def _von_karman_integral_closed_form() -> float:
    # int_0^inf Phi dOmega = sqrt(pi)/2 (5/3) Gamma(1/3) / (1.339 pi Gamma(11/6))  (Beta integrals)
    return np.sqrt(np.pi) / 2 * (5 / 3) * gamma(1 / 3) / (1.339 * np.pi * gamma(11 / 6))


def test_von_karman_integrates_to_one():
    # log grid to Omega_max plus the analytic tail: for Omega L >> 1 the spectrum is
    # (L/pi)(8/3) u^(-5/3) (1 + O(u^-2)), u = 1.339 L Omega, whose tail integral is
    # (L/pi)(8/3)(3/2) u_max^(-2/3) / (1.339 L).
    Om = np.concatenate(([0.0], np.logspace(-8, 2, 20001)))
    body = scipy.integrate.simpson(inputs.von_karman_psd(Om, L), x=Om)
    u_max = 1.339 * L * Om[-1]
    tail = (L / np.pi) * (8 / 3) * 1.5 * u_max ** (-2 / 3) / (1.339 * L)
    total = body + tail
    # the tail's next term is O(u_max^-2) relative (~1e-10) and Simpson on 20,000 log points ~1e-9
    assert total == pytest.approx(_von_karman_integral_closed_form(), rel=1e-7)
    # 1.339 is a rounding of 1.338985: the integral is 1 to 1.1e-5
    assert total == pytest.approx(1.0, abs=2e-5)
    # independent: adaptive quadrature on [0, inf)
    q, _ = scipy.integrate.quad(lambda x: inputs.von_karman_psd(x, L), 0, np.inf, limit=400)
    assert q == pytest.approx(total, rel=1e-6)


def test_von_karman_frequency_form_integrates_to_sigma_squared():
    sigma = 2.5
    q, _ = scipy.integrate.quad(
        lambda f: inputs.von_karman_psd_freq(f, V, L, sigma), 0, np.inf, limit=400
    )
    assert q == pytest.approx(sigma**2 * _von_karman_integral_closed_form(), rel=1e-6)


def test_dryden_integrates_to_one_exactly():
    q, _ = scipy.integrate.quad(lambda x: inputs.dryden_psd(x, L), 0, np.inf, limit=400)
    assert q == pytest.approx(1.0, rel=1e-9)


def _filter_abs2(filt, omega):
    """|C (i w I - A)^-1 B + D|^2 by direct per-frequency solves (independent of spectral.py)."""
    A, B, C, D = filt
    eye = np.eye(A.shape[0])
    return np.array([abs((C @ np.linalg.solve(1j * w * eye - A, B) + D)[0, 0]) ** 2 for w in omega])


def test_von_karman_filter_matches_spectrum():
    tau = L / V
    x = np.logspace(-3, np.log10(20.0), 400)  # omega tau
    omega = x / tau
    H2 = _filter_abs2(inputs.von_karman_filter(V, L), omega)
    # temporal one-sided PSD per rad/s of unit-sigma von Karman turbulence: Phi(omega/V)/V
    target = inputs.von_karman_psd(omega / V, L) / V
    err = np.max(np.abs(H2 / target - 1))
    # physics-data says "about 4 %"; the measured maximum is 4.51 % at omega tau = 5.6
    assert err < 0.05
    # and the state space equals the MIL-HDBK-1797A polynomials, evaluated directly
    s = 1j * x
    poly = (L / (np.pi * V)) * np.abs(
        (1 + 2.7478 * s + 0.3398 * s**2) / (1 + 2.9958 * s + 1.9754 * s**2 + 0.1539 * s**3)
    ) ** 2
    np.testing.assert_allclose(H2, poly, rtol=1e-10)


def test_von_karman_filter_variance():
    sigma = 3.0
    A, B, C, D = inputs.von_karman_filter(V, L, sigma)
    W = inputs.FILTER_NOISE_INTENSITY
    # continuous Lyapunov: A P + P A^T + B W B^T = 0, var y = C P C^T
    P = scipy.linalg.solve_continuous_lyapunov(A, -W * B @ B.T)
    var_c = (C @ P @ C.T)[0, 0] / sigma**2
    # independent: (1/pi) int_0^inf |N/D|^2(ix) dx by adaptive quadrature
    nd2 = lambda x: abs(
        (1 + 2.7478j * x - 0.3398 * x**2) / (1 + 2.9958j * x - 1.9754 * x**2 - 0.1539j * x**3)
    ) ** 2
    q, _ = scipy.integrate.quad(nd2, 0, np.inf, limit=400)
    assert var_c == pytest.approx(q / np.pi, rel=1e-8)
    assert var_c == pytest.approx(0.96, abs=0.005)  # measured 0.9623
    # discrete driving as documented: ZOH noise of variance pi/dt.  Steady state of
    # x+ = Ad x + Bd w by the discrete Lyapunov equation; at dt = tau/100 the held-noise
    # (sinc^2) and aliasing errors are O(dt/tau) ~ 1e-4 relative, measured 7e-5.
    dt = (L / V) / 100
    Ad, Bd, *_ = scipy.signal.cont2discrete((A, B, C, D), dt, method="zoh")
    Pd = scipy.linalg.solve_discrete_lyapunov(Ad, inputs.filter_noise_variance(dt) * Bd @ Bd.T)
    var_d = (C @ Pd @ C.T)[0, 0] / sigma**2
    assert var_d == pytest.approx(var_c, rel=5e-4)


def test_dryden_filter_exact():
    sigma = 1.7
    filt = inputs.dryden_filter(V, L, sigma)
    A, B, C, _ = filt
    P = scipy.linalg.solve_continuous_lyapunov(A, -inputs.FILTER_NOISE_INTENSITY * B @ B.T)
    assert (C @ P @ C.T)[0, 0] == pytest.approx(sigma**2, rel=1e-12)
    omega = np.logspace(-3, 1, 50)
    np.testing.assert_allclose(
        _filter_abs2(filt, omega), inputs.dryden_psd(omega / V, L, sigma) / V, rtol=1e-10
    )


def test_turbulence_intensity():
    np.testing.assert_allclose(
        inputs.cs25_turbulence_intensity([0.0, 7315.0 / 2, 7315.0, 12000.0]),
        [27.43, (27.43 + 24.08) / 2, 24.08, 24.08],
        rtol=1e-12,
    )


# --------------------------------------------------------------------------------------------
# Runway
# --------------------------------------------------------------------------------------------


def test_iso8608_classes():
    # physics-data section 5 (rounded): 1.0e-6, 4.0e-6, 1.6e-5, 6.4e-5 m; exact 2 pi n0^2 G_d(n0)
    for cls, A_pd in zip("ABCD", (1.0e-6, 4.0e-6, 1.6e-5, 6.4e-5)):
        assert inputs.iso8608_roughness(cls) == pytest.approx(A_pd, rel=0.01)
    assert inputs.iso8608_roughness("b") / inputs.iso8608_roughness("A") == pytest.approx(4.0)
    with pytest.raises(ValueError):
        inputs.iso8608_roughness("Z")


def test_profile_mean_square_is_exact():
    # deterministic amplitudes: mean square = sum_k Phi(Omega_k) dOmega
    #   = (A / dOmega) sum_{k=k0}^{N/2-1} 1/k^2 for Phi = A / Omega^2
    A, dx, N = inputs.iso8608_roughness("C"), 0.1, 4096
    k0 = 8
    dOm = 2 * np.pi / (N * dx)
    x, z = inputs.synthesize_profile(
        lambda Om: inputs.runway_psd(Om, A), N * dx, dx, np.random.default_rng(3), k0 * dOm
    )
    k = np.arange(k0, N // 2)
    assert np.mean(z**2) == pytest.approx(A / dOm * np.sum(1.0 / k**2), rel=1e-10)
    assert abs(np.mean(z)) < 1e-15
    np.testing.assert_allclose(x[:3], [0.0, dx, 2 * dx])


def test_profile_welch_psd_matches_houbolt():
    A, dx, N = inputs.iso8608_roughness("C"), 0.05, 2**17
    rng = np.random.default_rng(20240601)
    _x, z = inputs.synthesize_profile(
        lambda Om: inputs.runway_psd(Om, A),
        N * dx,
        dx,
        rng,
        omega_min=2 * np.pi / 200.0,
        random_amplitude=True,  # exactly Gaussian, so Welch's chi-square statistics apply
    )
    nper = 2**12
    f, P = scipy.signal.welch(z, fs=1 / dx, nperseg=nper)  # one-sided per cycle/m
    Om, Phi = 2 * np.pi * f, P / (2 * np.pi)  # per rad/m
    # K = 63 Hann segments at 50 % overlap: per-bin relative variance xi/K, xi = 1 + 2 rho^2 with
    # rho = 0.167 the Hann 50 %-overlap correlation (Welch 1967) -> sd 0.129 per bin.
    K = 2 * N // nper - 1
    sd_bin = np.sqrt((1 + 2 * 0.167**2) / K)
    # band: from 16 segment bins (leakage bias of the Hann window on an Omega^-2 slope below
    # 1 %) to half the Nyquist frequency
    band = (f >= 16 / (nper * dx)) & (f <= 0.25 / dx)
    ratio = Phi[band] / inputs.runway_psd(Om[band], A)
    M = ratio.size
    # mean over M bins; adjacent Hann bins are correlated, so count at most M/2 independent
    sd_mean = sd_bin / np.sqrt(M / 2)
    assert abs(ratio.mean() - 1) < 4 * sd_mean  # 4 sd_mean = 0.023
    # octave bands, each within 4 of its own standard deviations
    edges = 16 / (nper * dx) * 2.0 ** np.arange(0, 12)
    for lo, hi in itertools.pairwise(edges):
        sel = (f[band] >= lo) & (f[band] < hi)
        if sel.sum() >= 8:
            assert abs(ratio[sel].mean() - 1) < 4 * sd_bin / np.sqrt(sel.sum() / 2)
    # 99.99 % of single bins within 5 sd (Gaussian approximation to chi-square with 2K dof)
    assert np.mean(np.abs(ratio - 1) < 5 * sd_bin) > 0.999
