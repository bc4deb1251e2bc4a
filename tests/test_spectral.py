"""Tests of epw_mmae.spectral against closed forms, scipy.signal and simulation."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import scipy.signal
from epw_mmae import inputs, spectral


def _oscillator(m=2.0, c=0.6, k=50.0):
    """m q'' + c q' + k q = u, y = q: H = 1 / (k - m w^2 + i c w)."""
    A = np.array([[0.0, 1.0], [-k / m, -c / m]])
    B = np.array([[0.0], [1.0 / m]])
    C = np.array([[1.0, 0.0]])
    D = np.zeros((1, 1))
    return A, B, C, D


def _random_stable(n, ny, nu, seed):
    """Random stable MIMO system: eigenvalues shifted to real part <= -0.1."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + 0.1 + rng.uniform(0, 0.5)) * np.eye(n)
    B, C, D = (rng.standard_normal(shape) for shape in ((n, nu), (ny, n), (ny, nu)))
    return A, B, C, D


@pytest.mark.parametrize("method", ["auto", "eig", "schur"])
def test_oscillator_closed_form(method):
    m, c, k = 2.0, 0.6, 50.0
    w = np.linspace(0.0, 20.0, 801)
    H = spectral.freq_response(*_oscillator(m, c, k), w, method=method)
    assert H.shape == (w.size, 1, 1)
    np.testing.assert_allclose(H[:, 0, 0], 1.0 / (k - m * w**2 + 1j * c * w), rtol=1e-12)


@pytest.mark.parametrize("method", ["auto", "eig", "schur"])
def test_mimo_vs_scipy_freqresp(method):
    A, B, C, D = _random_stable(8, 3, 2, seed=11)
    w = np.logspace(-2, 2, 300)
    H = spectral.freq_response(A, B, C, D, w, method=method)
    assert H.shape == (300, 3, 2)
    for i in range(3):
        for j in range(2):
            sys = scipy.signal.StateSpace(A, B[:, [j]], C[[i], :], D[[i], [j]].reshape(1, 1))
            _, h = scipy.signal.freqresp(sys, w)
            # scipy goes through a transfer-function polynomial: agreement limited to ~1e-9
            np.testing.assert_allclose(H[:, i, j], h, rtol=1e-7, atol=1e-9)


def test_large_system_eig_and_schur_agree_with_direct_solve():
    # the size the model needs: 300 states, 2,000 frequencies (eig path), checked against
    # independent per-frequency dense solves at a few of them
    n, ny, nu = 300, 4, 3
    A, B, C, D = _random_stable(n, ny, nu, seed=5)
    w = np.linspace(0.0, 30.0, 2000)
    H_eig = spectral.freq_response(A, B, C, D, w, method="eig")
    check = np.arange(0, w.size, 250)
    H_sch = spectral.freq_response(A, B, C, D, w[check], method="schur")
    for j, k in enumerate(check):
        direct = C @ np.linalg.solve(1j * w[k] * np.eye(n) - A, B) + D
        scale = np.max(np.abs(direct))
        # eig: error ~ eps cond(V) (cond(V) = 240 here); Schur: backward stable, ~ eps n
        assert np.max(np.abs(H_eig[k] - direct)) < 1e-10 * scale
        assert np.max(np.abs(H_sch[j] - direct)) < 1e-11 * scale


def test_defective_matrix_falls_back_to_schur():
    # Jordan block: eigenvectors parallel, cond(V) ~ 1e16; H = 1 / (i w + a)^2 exactly
    a = 0.7
    A = np.array([[-a, 1.0], [0.0, -a]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[1.0, 0.0]])
    w = np.linspace(0.0, 10.0, 101)
    H = spectral.freq_response(A, B, C, None, w)
    np.testing.assert_allclose(H[:, 0, 0], 1.0 / (1j * w + a) ** 2, rtol=1e-12)


def test_sine_response_by_simulation():
    A, B, C, D = _random_stable(4, 2, 1, seed=3)
    sys = scipy.signal.StateSpace(A, B, C, D)
    decay = -np.max(np.linalg.eigvals(A).real)  # slowest transient rate [1/s]
    for w0 in (0.3, 1.0, 4.0):
        period = 2 * np.pi / w0
        t_settle = 40.0 / decay  # transients down by e^-40
        n_per = 400  # linear-interpolation error of the input ~ (2 pi / 400)^2 / 12 ~ 2e-5
        t = np.arange(0.0, t_settle + 5 * period, period / n_per)
        _, y, _ = scipy.signal.lsim(sys, np.sin(w0 * t), t)
        tail = t > t_settle
        # least-squares fit y = a sin + b cos on the last five periods: a = Re H, b = Im H
        M = np.column_stack([np.sin(w0 * t[tail]), np.cos(w0 * t[tail])])
        coef, *_ = np.linalg.lstsq(M, y[tail], rcond=None)
        H = spectral.freq_response(A, B, C, D, [w0])[0, :, 0]
        H_sim = coef[0] + 1j * coef[1]
        np.testing.assert_allclose(H_sim, H, rtol=1e-4, atol=1e-4 * np.abs(H).max())
        np.testing.assert_allclose(np.angle(H_sim), np.angle(H), atol=1e-4)


def test_welch_psd_of_white_noise_response():
    # damped oscillator f_n = 1 Hz, zeta = 0.1, driven by discrete white noise of variance s2
    # held over each step (zero-order hold); its one-sided PSD per Hz is 2 s2 / fs sinc^2(f/fs).
    m, k = 1.0, (2 * np.pi) ** 2
    c = 2 * 0.1 * np.sqrt(k * m)
    A, B, C, D = _oscillator(m, c, k)
    fs, s2, N = 50.0, 4.0, 2**19
    rng = np.random.default_rng(7)
    u = rng.normal(0.0, np.sqrt(s2), N)
    # exact ZOH discretisation, run as a recursive filter (scipy, independent of spectral.py)
    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete((A, B, C, D), 1 / fs, method="zoh")
    b, a = scipy.signal.ss2tf(Ad, Bd, Cd, Dd)
    y = scipy.signal.lfilter(b[0], a, u)[4096:]  # drop the start-up transient (~ 80 s)
    nper = 2**12
    f, P = scipy.signal.welch(y, fs=fs, nperseg=nper)
    band = (f > 0.1) & (f < 5.0)
    H = spectral.freq_response(A, B, C, D, 2 * np.pi * f[band])[:, 0, 0]
    G_u = 2 * s2 / fs * np.sinc(f[band] / fs) ** 2
    theory = spectral.siso_response_psd(H, G_u)
    ratio = P[band] / theory
    # Welch statistics (Gaussian process): K segments of 50 % overlapped Hann, per-bin relative
    # sd sqrt(1.056 / K); resolution bias at the peak ~ -(df/B)^2 with df = 0.012 Hz and
    # B = 2 zeta f_n = 0.2 Hz: 0.4 %.  Aliasing of |H|^2 from above fs/2 is < 1e-5 relative.
    K = 2 * y.size // nper - 1
    sd_bin = np.sqrt(1.056 / K)  # 0.045
    sd_mean = sd_bin / np.sqrt(ratio.size / 2)  # adjacent Hann bins correlated: count M/2
    assert abs(ratio.mean() - 1) < 4 * sd_mean + 0.004  # 0.010
    assert np.max(np.abs(ratio - 1)) < 5 * sd_bin
    # and the variance: m0 of the theoretical PSD against the sample variance.  For a Gaussian
    # process var(s^2)/sigma^4 = (4/T) int_0^inf rho^2 dt, and for the oscillator
    # rho ~ exp(-zeta w_n t) cos(w_d t), int rho^2 ~ 1/(4 zeta w_n): relative sd
    # sqrt(1/(zeta w_n T)) = 1.2 % for T = 10,400 s; allow 4 sd.
    f_all = np.linspace(0.0, fs / 2, 20001)
    H_all = spectral.freq_response(A, B, C, D, 2 * np.pi * f_all)[:, 0, 0]
    G_all = spectral.siso_response_psd(H_all, 2 * s2 / fs * np.sinc(f_all / fs) ** 2)
    m0 = spectral.spectral_moments(f_all, G_all, (0,)).m0
    assert np.var(y) == pytest.approx(m0, rel=0.05)


def test_delayed_input_response_closed_form():
    # first-order lag 1 / (1 + i w T) on two channels with gains g and delays tau
    T, g, tau = 0.5, np.array([1.0, 2.0]), np.array([0.0, 0.8])
    A = np.array([[-1.0 / T]])
    B = (g / T)[None, :]
    C = np.array([[1.0]])
    w = np.linspace(0.0, 20.0, 201)
    H = spectral.freq_response(A, B, C, None, w)
    Ht = spectral.delayed_input_response(H, tau, w)
    assert Ht.shape == (w.size, 1, 1)
    phasors = g[0] * np.exp(-1j * w * tau[0]) + g[1] * np.exp(-1j * w * tau[1])
    expected = phasors / (1 + 1j * w * T)
    np.testing.assert_allclose(Ht[:, 0, 0], expected, rtol=1e-12)
    # equal gains cancel at w = pi / (tau2 - tau1): the gust half-wave spans the two channels
    H2 = spectral.freq_response(A, np.array([[1.0, 1.0]]) / T, C, None, [np.pi / 0.8])
    assert abs(spectral.delayed_input_response(H2, tau, [np.pi / 0.8])[0, 0, 0]) < 1e-14


def test_response_psd_forms():
    rng = np.random.default_rng(2)
    H = rng.standard_normal((5, 3, 2)) + 1j * rng.standard_normal((5, 3, 2))
    # scalar: S_y = s H H^H, diagonal sum_j |H_yj|^2 s
    Sy = spectral.response_psd(H, 2.0)
    np.testing.assert_allclose(np.einsum("wyy->wy", Sy).real, 2.0 * np.sum(np.abs(H) ** 2, axis=2))
    np.testing.assert_allclose(Sy, np.conj(np.swapaxes(Sy, 1, 2)))  # Hermitian
    # uncorrelated inputs of different PSDs
    Su = np.diag([1.0, 3.0])
    np.testing.assert_allclose(
        spectral.output_auto_psd(H, Su), np.abs(H[:, :, 0]) ** 2 + 3 * np.abs(H[:, :, 1]) ** 2
    )
    # fully correlated equal inputs act as one input through H1 + H2
    Sc = np.ones((2, 2)) * 1.5
    np.testing.assert_allclose(
        spectral.output_auto_psd(H, Sc), 1.5 * np.abs(H[:, :, 0] + H[:, :, 1]) ** 2, rtol=1e-12
    )
    np.testing.assert_allclose(
        np.einsum("wyy->wy", spectral.response_psd(H, Sc)).real, spectral.output_auto_psd(H, Sc)
    )
    # per-frequency scalar
    s_w = np.arange(1.0, 6.0)
    np.testing.assert_allclose(
        spectral.output_auto_psd(H, s_w), np.sum(np.abs(H) ** 2, axis=2) * s_w[:, None]
    )
    np.testing.assert_allclose(
        spectral.siso_response_psd(H[:, :1, :1], s_w), np.abs(H[:, 0, 0]) ** 2 * s_w
    )
    with pytest.raises(ValueError, match="S_u has shape"):
        spectral.response_psd(H, np.ones((3, 3)))


def test_spectral_moments_rectangular_band():
    # G = G0 on [f1, f2]: m_i = G0 (2 pi)^i (f2^(i+1) - f1^(i+1)) / (i + 1)
    f1, f2, G0 = 2.0, 5.0, 0.3
    f = np.linspace(f1, f2, 30001)
    mom = spectral.spectral_moments(f, np.full_like(f, G0))
    for i in (0, 1, 2, 4):
        exact = G0 * (2 * np.pi) ** i * (f2 ** (i + 1) - f1 ** (i + 1)) / (i + 1)
        # trapezoid error (b - a) h^2 max|g''| / 12 relative ~ 1e-9
        assert mom[i] == pytest.approx(exact, rel=1e-8)
    assert spectral.rms(mom) == pytest.approx(np.sqrt(G0 * (f2 - f1)))
    # nu_0 = sqrt(m2/m0)/2pi = sqrt((f2^3 - f1^3) / (3 (f2 - f1)))
    nu0 = np.sqrt((f2**3 - f1**3) / (3 * (f2 - f1)))
    assert spectral.zero_crossing_rate(mom) == pytest.approx(nu0, rel=1e-8)
    assert spectral.peak_rate(mom) == pytest.approx(
        np.sqrt(3 * (f2**5 - f1**5) / (5 * (f2**3 - f1**3))), rel=1e-8
    )
    assert 0 < spectral.bandwidth_alpha2(mom) < 1
    with pytest.raises(KeyError):
        spectral.spectral_moments(f, np.ones_like(f), orders=(0,))[2]
    # per-channel moments
    G2 = np.column_stack([np.full_like(f, G0), np.full_like(f, 2 * G0)])
    np.testing.assert_allclose(spectral.spectral_moments(f, G2).m2, [mom.m2, 2 * mom.m2])


def test_oscillator_moments_vs_lyapunov():
    # m0 of the PSD of a white-noise-driven oscillator equals the Lyapunov variance, and m2 the
    # velocity variance.  White noise of one-sided PSD G_u per Hz = intensity W = G_u / 2.
    A, B, C, D = _oscillator(1.0, 2 * 0.05 * 2 * np.pi, (2 * np.pi) ** 2)
    G_u = 1.0
    f = np.linspace(0.0, 200.0, 400001)
    H = spectral.freq_response(A, B, C, D, 2 * np.pi * f)[:, 0, 0]
    mom = spectral.spectral_moments(f, spectral.siso_response_psd(H, G_u), (0, 2))
    P = scipy.linalg.solve_continuous_lyapunov(A, -(G_u / 2) * B @ B.T)
    # above F = 200 Hz, |H|^2 = (2 pi f)^-4 (1 + O((f_n/f)^2)): the m0 tail
    # G_u / (3 (2 pi)^4 F^3) is ~1e-10 relative, the m2 tail G_u / (4 pi^2 F) = 1.3e-4 (3e-4
    # relative) is added analytically; what remains is O(2 (f_n/F)^2) of it, ~2e-8 relative.
    F = f[-1]
    assert mom.m0 == pytest.approx(P[0, 0], rel=1e-6)
    assert mom.m2 + G_u / (4 * np.pi**2 * F) == pytest.approx(P[1, 1], rel=1e-6)
    # Rice: nu_0 = sqrt(m2/m0)/2pi = sqrt(k/m)/2pi = 1 Hz for the oscillator (var q'/var q = k/m)
    full = spectral.SpectralMoments.of(mom.m0, m2=mom.m2 + G_u / (4 * np.pi**2 * F))
    assert spectral.zero_crossing_rate(full) == pytest.approx(1.0, rel=1e-6)


def test_A_bar_dryden_through_lag_vs_lyapunov():
    # Unit-sigma Dryden turbulence through a first-order lag 1/(1 + s T_f): A_bar^2 is the
    # variance of the cascade, by a Lyapunov equation (independent of the quadrature).
    V, L, T_f = 100.0, 762.0, 0.4
    dA, dB, dC, _ = inputs.dryden_filter(V, L, 1.0)
    A = np.block([[dA, np.zeros((2, 1))], [dC / T_f, np.array([[-1.0 / T_f]])]])
    B = np.vstack([dB, [[0.0]]])
    P = scipy.linalg.solve_continuous_lyapunov(A, -inputs.FILTER_NOISE_INTENSITY * B @ B.T)
    f = np.concatenate(([0.0], np.logspace(-6, 3, 40001)))
    h = 1.0 / (1 + 2j * np.pi * f * T_f)
    G_unit = (2 * np.pi / V) * inputs.dryden_psd(2 * np.pi * f / V, L)
    # truncation above 1 kHz: G |h|^2 ~ f^-4, tail ~ 1e-12; log-grid trapezoid error ~ 1e-8
    assert spectral.A_bar(f, h, G_unit) == pytest.approx(np.sqrt(P[2, 2]), rel=1e-6)
    out = spectral.A_bar(f, np.column_stack([h, 2 * h]), G_unit)
    np.testing.assert_allclose(out, [np.sqrt(P[2, 2]), 2 * np.sqrt(P[2, 2])], rtol=1e-6)


def test_shape_errors_name_the_matrix():
    A, _B, C, _D = _oscillator()
    with pytest.raises(ValueError, match=r"B has shape \(3, 1\).*D has shape"):
        spectral.freq_response(A, np.ones((3, 1)), C, np.ones((2, 2)), [1.0])
