"""Spectra and statistics of sampled records: the Welch PSD of an FMU output,
what it should be (the analytic PSD seen through the Welch window) and its
statistical error, and the RMS and zero up-crossing rate both ways.

The ``taxi`` and ``turbulence`` studies check the FMU's responses with these
(:func:`welch_check`), and the fatigue study and the campaign use the
record helpers (:func:`settle_time`, :func:`periodic_at`).  The model's own
spectral moments are :mod:`epw_mmae.spectral`.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.linalg as la
import scipy.signal as sig
from epw_mmae import spectral
from epw_mmae.statespace import NEUTRAL_ROOT_TOL, LinearSystem

__all__ = [
    "WelchExpectation",
    "band_comparison",
    "expected_welch_psd",
    "input_hold",
    "periodic_at",
    "record_lengths",
    "rms_n0_errors",
    "sampled_crossing_rate",
    "series_statistics",
    "settle_steps",
    "settle_time",
    "spectrum_statistics",
    "welch_check",
    "welch_dof",
    "welch_psd",
    "welch_records",
]


# --------------------------------------------------------------------------
# records
# --------------------------------------------------------------------------

def settle_time(sys: LinearSystem, n_tau: float = 8.0, cap: float = 60.0,
                floor: float = 5.0) -> float:
    """Start-up transient to discard [s]: ``n_tau`` time constants 1/|Re λ|
    of the slowest decaying eigenvalue of ``sys`` (roots with |λ| <
    ``NEUTRAL_ROOT_TOL`` [1/s],
    the neutral rigid-body ones of the free aircraft, left out), within
    [floor, cap]."""
    lam = la.eigvals(sys.A)
    sel = (np.abs(lam) > NEUTRAL_ROOT_TOL) & (lam.real < 0.0)
    if not np.any(sel):
        return cap
    tau = 1.0 / np.min(-lam.real[sel])
    return float(min(cap, max(floor, n_tau * tau)))



def record_lengths(quick: bool, duration: float | None = None,
                   nperseg: int | None = None) -> tuple[float, int]:
    """The record of a spectral study: seconds of data after the transient
    (default 1800, quick 150) and the Welch segment in samples (default
    2048, quick 1024)."""
    return ((150.0 if quick else 1800.0) if duration is None else float(duration),
            (1024 if quick else 2048) if nperseg is None else int(nperseg))


def settle_steps(systems, step: float) -> int:
    """Communication steps of ``step`` [s] to discard: the longest
    :func:`settle_time` of ``systems``."""
    return math.ceil(max(settle_time(s) for s in systems) / step)


def input_hold(f: np.ndarray, step: float) -> np.ndarray:
    """|sinc(f h)|² [1]: the power factor of an input held by the FMU over each
    communication step h [s] (sampled at the step midpoints), at f [Hz]."""
    return np.sinc(np.asarray(f, float) * step) ** 2


def periodic_at(x: np.ndarray, z: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Values at stations s of the periodic band-limited signal sampled as z
    on the uniform grid x (period N dx): when s is the grid shifted by a
    constant δ, the exact shift by the phase e^{iΩδ} of each harmonic."""
    dx = x[1] - x[0]
    N = z.size
    delta = s[0] - x[0]
    n = np.arange(s.size)
    if np.allclose(s, s[0] + n * dx, rtol=0.0, atol=1e-9 * max(1.0, abs(s[-1]))):
        Om = 2.0 * np.pi * np.fft.rfftfreq(N, dx)
        zs = np.fft.irfft(np.fft.rfft(z) * np.exp(1j * Om * delta), n=N)
        return zs[n % N]
    return np.interp(s, x, z, period=N * dx)



# --------------------------------------------------------------------------
# Welch estimates and their expectation
# --------------------------------------------------------------------------

def welch_psd(y: np.ndarray, dt: float, nperseg: int) -> tuple[np.ndarray, np.ndarray]:
    """One-sided Welch PSD per Hz of the columns of ``y`` (Hann segments of
    ``nperseg`` samples, 50 % overlap, segment means removed).

    Returns f [Hz] (n_f,) and P [unit²/Hz] (n_f,) or (n_f, n_ch)."""
    y = np.asarray(y, float)
    f, P = sig.welch(y, fs=1.0 / dt, window="hann", nperseg=nperseg, noverlap=nperseg // 2,
                     detrend="constant", scaling="density", axis=0)
    return f, P


def welch_dof(n: int, nperseg: int, noverlap: int | None = None) -> float:
    """Equivalent degrees of freedom ν of a Welch estimate (Hann window) of
    ``n`` samples: ν P̂/E[P̂] is about χ²_ν, so one bin has the relative
    standard error √(2/ν).

    ν = 2 K / (1 + 2 Σ_{m=1}^{K-1} (1 - m/K) ρ_m²), ρ_m = Σ_t w_t w_{t+mS} / Σ_t w_t²
    (Percival & Walden, Spectral analysis for physical applications, 1993,
    eq. 292b), K segments of shift S.
    """
    noverlap = nperseg // 2 if noverlap is None else noverlap
    S = nperseg - noverlap
    K = 1 + (n - nperseg) // S
    if K < 1:
        raise ValueError(f"welch_dof: {n} samples are fewer than one segment of {nperseg}")
    w = sig.get_window("hann", nperseg)
    w2 = np.sum(w * w)
    acc = 0.0
    for m in range(1, K):
        if m * S >= nperseg:
            break
        rho = np.sum(w[:nperseg - m * S] * w[m * S:]) / w2
        acc += (1.0 - m / K) * rho * rho
    return 2.0 * K / (1.0 + 2.0 * acc)


def _window_bin_correlation(nperseg: int, m_max: int = 4) -> np.ndarray:
    """ρ_m = |Σ w_t² e^{-2πi m t/N}| / Σ w_t², m = 0..m_max: the correlation of
    periodogram bins m apart for a locally white spectrum (ρ_m² is the
    correlation coefficient of their powers)."""
    w2 = sig.get_window("hann", nperseg) ** 2
    t = np.arange(nperseg)
    return np.array([abs(np.sum(w2 * np.exp(-2j * np.pi * m * t / nperseg))) / np.sum(w2)
                     for m in range(m_max + 1)])


class WelchExpectation:
    """E[P̂(f_k)] of a Welch estimate (Hann segments of ``nperseg``, any
    overlap) of a process whose one-sided PSD S vanishes outside
    [f_lo, f_hi]:

        E[P̂(f_k)] = ∫_0^∞ S(ν) [K(f_k - ν) + K(f_k + ν)] dν,
        K(ν) = |Σ_t w_t e^{-2πiνtΔt}|² Δt / Σ_t w_t²    (∫ K = 1 over one period),

    the PSD smeared by the window's spectral kernel (the bias of Welch's
    method near sharp resonance peaks).  S is sampled on the grid
    ``nu`` = j δ, δ = f_s/(nperseg·pad), on which K is an exact zero-padded
    FFT; the Welch bins f_k = k f_s/nperseg are every ``pad``-th point of it.

    Use: ``we = WelchExpectation(dt, nperseg, f_lo, f_hi)``; evaluate S on
    ``we.nu`` (n_ν,) or (n_ν, n_ch); ``we(S)`` gives E on ``we.f`` (bins up
    to f_hi + 4).
    """

    def __init__(self, dt: float, nperseg: int, f_lo: float, f_hi: float, pad: int = 8):
        fs = 1.0 / dt
        M = nperseg * pad
        self.delta = fs / M
        w = sig.get_window("hann", nperseg)
        Kc = np.abs(np.fft.fft(w, n=M)) ** 2 / (fs * np.sum(w * w))   # K(m δ), period M
        j = np.arange(max(1, math.ceil(f_lo / self.delta - 1e-9)),
                      math.floor(f_hi / self.delta + 1e-9) + 1)
        self.j = j
        self.nu = j * self.delta
        n_k = min(nperseg // 2, math.ceil(f_hi * nperseg / fs) + 4)
        k = np.arange(n_k + 1)
        self.f = k * fs / nperseg
        kp = (k * pad)[:, None]
        self._K = Kc[(kp - j[None, :]) % M] + Kc[(kp + j[None, :]) % M]
        self.pad = pad

    def __call__(self, S: np.ndarray) -> np.ndarray:
        E = (self._K @ np.asarray(S, float)) * self.delta
        E[0] *= 0.5     # the one-sided estimate does not double the zero-frequency bin
        return E

    def at_bins(self, S: np.ndarray) -> np.ndarray:
        """S on the grid ``nu`` picked at the Welch bins f_k (0 where a bin is
        outside the grid)."""
        S = np.asarray(S, float)
        out = np.zeros((self.f.size,) + S.shape[1:])
        idx = np.arange(self.f.size) * self.pad - self.j[0]
        ok = (idx >= 0) & (idx < self.j.size)
        out[ok] = S[idx[ok]]
        return out


def expected_welch_psd(psd: Callable[[np.ndarray], np.ndarray], dt: float, nperseg: int,
                       f_lo: float, f_hi: float, pad: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """(f_k, E[P̂(f_k)]) for a PSD given as a function of f [Hz] (see
    :class:`WelchExpectation`)."""
    we = WelchExpectation(dt, nperseg, f_lo, f_hi, pad)
    return we.f, we(psd(we.nu))


def _sum_variance(e: np.ndarray, rho2: np.ndarray, nu: float) -> float:
    """var Σ_i P̂_i ≈ (2/ν) Σ_i Σ_l E_i E_l ρ²_{|i-l|} for consecutive bins."""
    var = float(np.sum(e * e))
    for m in range(1, len(rho2)):
        if e.size > m:
            var += 2.0 * rho2[m] * float(np.sum(e[:-m] * e[m:]))
    return var * 2.0 / nu


def band_comparison(f: np.ndarray, P: np.ndarray, E: np.ndarray, nu: float, nperseg: int,
                    band_hz: float = 0.5, f_lo: float = 0.0, f_hi: float = np.inf,
                    rel_floor: float = 1e-3) -> list[dict]:
    """Welch estimate ``P`` against its expectation ``E`` (same grid f, one
    channel), summed over bands of ``band_hz``: ratio Σ P / Σ E, its
    standard error from ν (:func:`welch_dof`) and the bin correlation of the
    Hann window,

        var Σ_i P̂_i ≈ (2/ν) Σ_i Σ_l E_i E_l ρ²_{|i-l|},

    and z = (ratio - 1)/σ.  Bands whose expected power is below ``rel_floor``
    of the largest band are skipped (they carry no information).
    """
    P = np.asarray(P, float).reshape(-1)
    E = np.asarray(E, float).reshape(-1)
    n = min(P.size, E.size)
    f, P, E = f[:n], P[:n], E[:n]
    rho2 = _window_bin_correlation(nperseg) ** 2
    edges = np.arange(max(f_lo, f[1]), min(f_hi, f[-1]) + 1e-12, band_hz)
    rows = []
    for a, b in itertools.pairwise(edges):
        sel = np.where((f >= a) & (f < b))[0]
        if sel.size == 0:
            continue
        e = E[sel]
        var = _sum_variance(e, rho2, nu)
        se = float(np.sum(e))
        rows.append({"f_lo": float(a), "f_hi": float(b), "expected": se,
                     "estimate": float(np.sum(P[sel])),
                     "ratio": float(np.sum(P[sel]) / se) if se > 0 else float("nan"),
                     "sigma": float(math.sqrt(var) / se) if se > 0 else float("nan")})
    if not rows:
        return rows
    top = max(r["expected"] for r in rows)
    rows = [r for r in rows if r["expected"] >= rel_floor * top]
    for r in rows:
        r["z"] = (r["ratio"] - 1.0) / r["sigma"]
    return rows


def series_statistics(y: np.ndarray, dt: float) -> dict[str, float]:
    """Mean, RMS about the mean and zero up-crossing rate N₀ [1/s] (of the
    mean-removed series, counted on the samples) of a sampled series."""
    y = np.asarray(y, float)
    mean = float(np.mean(y))
    x = y - mean
    up = int(np.count_nonzero((x[:-1] < 0.0) & (x[1:] >= 0.0)))
    return {"mean": mean, "rms": float(np.sqrt(np.mean(x * x))),
            "N0": up / ((y.size - 1) * dt)}


def sampled_crossing_rate(f: np.ndarray, psd: np.ndarray, dt: float) -> np.ndarray:
    """Zero up-crossing rate [1/s] of a stationary Gaussian process of
    one-sided PSD ``psd`` (columns) *counted on samples* Δt apart:
    P(x_k < 0 ≤ x_{k+1}) = arccos(ρ)/(2π) per step, ρ = R(Δt)/R(0) the
    correlation of neighbouring samples, R(τ) = ∫ S(f) cos(2πfτ) df.  Below
    Rice's √(m₂/m₀)/2π: two crossings within one step count as none."""
    S = np.asarray(psd, float)
    S = S.reshape(S.shape[0], -1)
    c = np.cos(2.0 * np.pi * np.asarray(f, float) * dt)[:, None]
    rho = spectral.trapezoid(S * c, f, axis=0) / spectral.trapezoid(S, f, axis=0)
    return np.arccos(np.clip(rho, -1.0, 1.0)) / (2.0 * np.pi * dt)


def spectrum_statistics(f: np.ndarray, psd: np.ndarray) -> dict[str, Any]:
    """RMS, N₀ [1/s], peak rate and bandwidth α₂ of one-sided PSDs per Hz
    (columns) from their spectral moments (trapezoid rule over the grid)."""
    m = spectral.spectral_moments(f, psd)
    as_list = (lambda v: np.atleast_1d(v).astype(float).tolist())
    return {"rms": as_list(spectral.rms(m)), "N0": as_list(spectral.zero_crossing_rate(m)),
            "peak_rate": as_list(spectral.peak_rate(m)),
            "alpha2": as_list(spectral.bandwidth_alpha2(m))}


def rms_n0_errors(E, fe, nu, nperseg, f_lo, f_hi) -> dict[str, float]:
    """Relative standard errors of the RMS and of N₀ = √(m₂/m₀)/2π estimated
    from a record whose Welch estimate has ν degrees of freedom: half the
    relative error of m₀ (resp. of √(e₀² + e₂²), m₂ weighting by (2πf)², the
    covariance of m₀ and m₂ left out, which overstates the error)."""
    e0 = _total_rel_error(E, fe, nu, nperseg, f_lo, f_hi)
    w = (2.0 * np.pi * fe) ** 2
    w = w.reshape((-1,) + (1,) * (np.ndim(E) - 1))
    e2 = _total_rel_error(np.asarray(E) * w, fe, nu, nperseg, f_lo, f_hi)
    return {"rms_rel_error": 0.5 * e0, "N0_rel_error": 0.5 * math.sqrt(e0 ** 2 + e2 ** 2)}


def _total_rel_error(E, fe, nu, nperseg, f_lo, f_hi) -> float:
    """Relative standard error of Σ P̂ over [f_lo, f_hi] (see band_comparison)."""
    e = np.asarray(E, float).reshape(-1)[(fe >= f_lo) & (fe <= f_hi)]
    rho2 = _window_bin_correlation(nperseg) ** 2
    return math.sqrt(_sum_variance(e, rho2, nu)) / float(np.sum(e))


def welch_records(records, S, we: WelchExpectation, step: float,
                  nperseg: int) -> tuple[dict, dict]:
    """The Welch PSD of each record (``records``: key -> samples, 1-D or
    columns) and the expectation ``we(S[key])`` of its analytic PSD ``S[key]``
    (sampled on ``we.nu``): ({key: (f, P)}, {key: E on we.f})."""
    welch = {k: welch_psd(y, step, nperseg) for k, y in records.items()}
    return welch, {k: we(S[k]) for k in records}


def welch_check(fw: np.ndarray, Pw: np.ndarray, fe: np.ndarray, E: np.ndarray, nu: float,
                nperseg: int, f_lo: float, f_hi: float, band_hz: float = 0.5) -> dict:
    """A Welch estimate ``Pw`` (one channel, grid ``fw``) against its expectation
    ``E`` (grid ``fe``, :class:`WelchExpectation`) over [f_lo, f_hi] [Hz]:
    the relative standard errors of the RMS and N₀ of the record
    (:func:`rms_n0_errors`), and the band comparison (:func:`band_comparison`,
    bands of ``band_hz``) with its largest |z| and mean z²."""
    bands = band_comparison(fw, Pw, E, nu, nperseg, band_hz=band_hz, f_lo=f_lo, f_hi=f_hi)
    zs = np.array([b["z"] for b in bands])
    return {**rms_n0_errors(E, fe, nu, nperseg, f_lo, f_hi),
            "band_max_abs_z": float(np.max(np.abs(zs))) if zs.size else float("nan"),
            "band_chi2_per_band": float(np.mean(zs ** 2)) if zs.size else float("nan"),
            "n_bands": int(zs.size), "bands": bands}
