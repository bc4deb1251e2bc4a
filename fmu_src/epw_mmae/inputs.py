"""External inputs of the engine-pylon-wing model: gusts, continuous turbulence, runway roughness.

Everything here is a pure function of its arguments (no I/O, no module state).  Public
functions validate their arguments, collect every problem and raise one ``ValueError``.

Conventions
-----------
* ``s`` [m]        distance penetrated into a discrete gust.
* ``Omega`` [rad/m] spatial circular frequency; ``omega = Omega V`` [rad/s] for airspeed ``V``.
* ``f_hz`` [Hz]     temporal frequency, ``omega = 2 pi f``.
* One-sided spectra throughout: the variance is the integral from 0 to infinity.  Conversions
  (a spectrum ``Phi`` of a quantity ``q`` is defined by ``var q = int Phi dOmega``)::

      Phi_t(omega) = Phi(Omega = omega / V) / V          [q^2 per rad/s]
      G(f)         = 2 pi Phi_t(2 pi f) = (2 pi / V) Phi(2 pi f / V)   [q^2 per Hz]

Sources
-------
[CS25]  EASA CS-25 Amendment 27, CS 25.341(a) discrete gust and (b) continuous turbulence,
        as summarised in the project's ``reference/physics-data.md`` sections 3 and 4.
[MIL]   MIL-HDBK-1797A (1997), section 4.9.1 / appendix: von Karman and Dryden forms and the
        rational (3rd-order) approximation of the von Karman vertical spectrum
        (physics-data section 4).
[HOU]   J. C. Houbolt, "Runway roughness studies in the aeronautical field", J. Air Transport
        Div. ASCE 87 (1961): power-law runway elevation spectrum A / Omega^2 (form only).
[ISO]   ISO 8608:1995/2016 road classes, expressed in the Houbolt form (physics-data section 5).
[SHI]   M. Shinozuka and C.-M. Jan, "Digital simulation of random processes and its
        applications", J. Sound Vib. 25 (1972): sum of harmonics with random phases.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "CS25_GRADIENT_MAX_M",
    "CS25_GRADIENT_MIN_M",
    "CS25_TURBULENCE_SCALE_M",
    "FILTER_NOISE_INTENSITY",
    "ISO8608_GD_N0",
    "ISO8608_N0",
    "VON_KARMAN_SCALE_FACTOR",
    "FilterStateSpace",
    "Profile",
    "cs25_design_gust_velocity",
    "cs25_gradients",
    "cs25_reference_gust_velocity",
    "cs25_turbulence_intensity",
    "dryden_filter",
    "dryden_psd",
    "filter_noise_variance",
    "flight_profile_alleviation",
    "iso8608_roughness",
    "one_minus_cosine_gust",
    "runway_psd",
    "synthesize_profile",
    "von_karman_filter",
    "von_karman_psd",
    "von_karman_psd_freq",
]

# --------------------------------------------------------------------------------------------
# Constants (immutable).  Marks as in physics-data.md: [S] public source, [L] textbook,
# [E] estimate.
# --------------------------------------------------------------------------------------------

#: Turbulence scale length L of CS 25.341(b) [m] (2,500 ft) [S].
CS25_TURBULENCE_SCALE_M: float = 762.0
#: Shortest / longest discrete-gust gradient distance H of CS 25.341(a) [m] (30 / 350 ft) [S].
CS25_GRADIENT_MIN_M: float = 9.0
CS25_GRADIENT_MAX_M: float = 107.0
#: The 1.339 of the von Karman spectrum [S].  With it the unit-variance spectrum integrates to
#: 0.999989; the exact value making the integral 1 is sqrt(pi)/2 * (5/3) Gamma(1/3) /
#: (pi Gamma(11/6)) = 1.338985 (see ``von_karman_psd``).
VON_KARMAN_SCALE_FACTOR: float = 1.339
#: Intensity W of the white noise that drives the turbulence filters:
#: E[w(t) w(t + t')] = W delta(t'), i.e. one-sided PSD 1 per rad/s (two-sided 1/2 per rad/s,
#: two-sided pi per Hz).  With this input |H(i omega)|^2 is the one-sided output PSD per rad/s.
FILTER_NOISE_INTENSITY: float = float(np.pi)
#: ISO 8608 reference spatial frequency n0 [cycle/m] [L].
ISO8608_N0: float = 0.1
#: ISO 8608 class means of G_d(n0) [m^3] (displacement PSD per cycle/m at n0) [L/E].
ISO8608_GD_N0: Mapping[str, float] = MappingProxyType(
    {"A": 16e-6, "B": 64e-6, "C": 256e-6, "D": 1024e-6}
)


class FilterStateSpace(NamedTuple):
    """Continuous state space x' = A x + B w, y = C x + D w of a turbulence shaping filter.

    Unpacks as ``A, B, C, D = filt``.  ``w`` is white noise of intensity
    ``FILTER_NOISE_INTENSITY`` (= pi), see ``von_karman_filter``; ``y`` is the gust velocity [m/s].
    """

    A: np.ndarray  #: (n, n) [1/s]
    B: np.ndarray  #: (n, 1)
    C: np.ndarray  #: (1, n) [m/s per state unit]
    D: np.ndarray  #: (1, 1)


class Profile(NamedTuple):
    """A sampled elevation profile; unpacks as ``x, z = profile``."""

    x: np.ndarray  #: stations [m], x_n = n dx
    z: np.ndarray  #: elevation [m], zero mean


def _raise_if(problems: list[str], where: str) -> None:
    """Raise one ValueError listing every collected problem (FMPy-validator style)."""
    if problems:
        raise ValueError(f"{where}: " + "; ".join(problems))


def _positive(name: str, value: float, problems: list[str]) -> None:
    if not (np.isfinite(value) and value > 0.0):
        problems.append(f"{name} must be finite and > 0, got {value!r}")


# --------------------------------------------------------------------------------------------
# Discrete gust, CS 25.341(a)
# --------------------------------------------------------------------------------------------


def one_minus_cosine_gust(s: ArrayLike, gradient_H: float, U_ds: float) -> np.ndarray:
    """Gust velocity of the CS 25.341(a) "1 - cosine" discrete gust.

    U(s) = (U_ds / 2) [1 - cos(pi s / H)] for 0 <= s <= 2 H, and 0 elsewhere [CS25].

    Parameters
    ----------
    s : array_like
        Distance penetrated into the gust [m].  A strip at x_strip behind the reference point
        sees ``s = V t - x_strip``.
    gradient_H : float
        Gust gradient distance H [m] (half the gust length); the peak is at s = H.
    U_ds : float
        Design gust velocity [m/s] (EAS or TAS, whatever the caller uses consistently).

    Returns
    -------
    numpy.ndarray
        Gust velocity U(s) [m/s], same shape as ``s``.
    """
    problems: list[str] = []
    _positive("gradient_H", gradient_H, problems)
    if not np.isfinite(U_ds):
        problems.append(f"U_ds must be finite, got {U_ds!r}")
    _raise_if(problems, "one_minus_cosine_gust")
    s = np.asarray(s, dtype=float)
    inside = (s >= 0.0) & (s <= 2.0 * gradient_H)
    return np.where(inside, 0.5 * U_ds * (1.0 - np.cos(np.pi * s / gradient_H)), 0.0)


def cs25_reference_gust_velocity(altitude_m: ArrayLike, *, at_VD: bool = False) -> np.ndarray:
    """Reference gust velocity U_ref (EAS) of CS 25.341(a)(5).

    17.07 m/s at sea level, linear to 13.41 m/s at 4,572 m (15,000 ft), then linear to 6.36 m/s
    at 18,288 m (60,000 ft); these apply from V_B to V_C.  At V_D half of the value [CS25].

    Parameters
    ----------
    altitude_m : array_like
        Pressure altitude [m], 0 <= h <= 18,288.
    at_VD : bool, optional
        Return the V_D value (half), default False.

    Returns
    -------
    numpy.ndarray
        U_ref [m/s EAS].
    """
    h = np.asarray(altitude_m, dtype=float)
    if not np.all(np.isfinite(h)) or np.any(h < 0.0) or np.any(h > 18288.0):
        raise ValueError(
            "cs25_reference_gust_velocity: altitude_m must lie in [0, 18288] m (CS 25.341(a)(5))"
        )
    u = np.interp(h, [0.0, 4572.0, 18288.0], [17.07, 13.41, 6.36])
    return 0.5 * u if at_VD else u


def cs25_design_gust_velocity(gradient_H: ArrayLike, U_ref: float, F_g: float) -> np.ndarray:
    """Design gust velocity U_ds = U_ref F_g (H / 107 m)^(1/6) of CS 25.341(a)(4) [CS25].

    Parameters
    ----------
    gradient_H : array_like
        Gust gradient distance H [m], 9 <= H <= 107 for certification gusts (not enforced, only
        H > 0 is required).
    U_ref : float
        Reference gust velocity [m/s], see ``cs25_reference_gust_velocity``.
    F_g : float
        Flight profile alleviation factor [-], see ``flight_profile_alleviation``.

    Returns
    -------
    numpy.ndarray
        U_ds [m/s] (same velocity basis as U_ref).
    """
    H = np.asarray(gradient_H, dtype=float)
    problems: list[str] = []
    if not np.all(np.isfinite(H)) or np.any(H <= 0.0):
        problems.append("gradient_H must be finite and > 0")
    _positive("U_ref", U_ref, problems)
    if not (np.isfinite(F_g) and 0.0 < F_g <= 1.0):
        problems.append(f"F_g must lie in (0, 1], got {F_g!r}")
    _raise_if(problems, "cs25_design_gust_velocity")
    return U_ref * F_g * (H / CS25_GRADIENT_MAX_M) ** (1.0 / 6.0)


def flight_profile_alleviation(
    Z_mo: float, MLW: float, MTOW: float, MZFW: float, *, altitude_m: float = 0.0
) -> float:
    """Flight profile alleviation factor F_g of CS 25.341(a)(6).

    Sea-level value [CS25 / physics-data section 3]::

        F_g  = (F_gz + F_gm) / 2
        F_gz = 1 - Z_mo / 76,200 m
        F_gm = sqrt(R2 tan(pi R1 / 4)),   R1 = MLW / MTOW,  R2 = MZFW / MTOW

    CS 25.341(a)(6) then increases F_g linearly from the sea-level value to 1.0 at Z_mo; that is
    applied for ``altitude_m`` > 0.

    Parameters
    ----------
    Z_mo : float
        Maximum operating altitude [m].
    MLW, MTOW, MZFW : float
        Maximum landing, take-off and zero-fuel masses [kg] (any common unit).
    altitude_m : float, optional
        Altitude [m] at which F_g is wanted, 0 <= altitude_m; default 0 (sea level).

    Returns
    -------
    float
        F_g [-].
    """
    problems: list[str] = []
    _positive("Z_mo", Z_mo, problems)
    for name, m in (("MLW", MLW), ("MTOW", MTOW), ("MZFW", MZFW)):
        _positive(name, m, problems)
    if not problems:
        if MLW > MTOW:
            problems.append(f"MLW ({MLW}) must not exceed MTOW ({MTOW})")
        if MZFW > MTOW:
            problems.append(f"MZFW ({MZFW}) must not exceed MTOW ({MTOW})")
        if Z_mo >= 76200.0:
            problems.append(f"Z_mo ({Z_mo} m) must be below 76,200 m")
    if not (np.isfinite(altitude_m) and altitude_m >= 0.0):
        problems.append(f"altitude_m must be finite and >= 0, got {altitude_m!r}")
    _raise_if(problems, "flight_profile_alleviation")
    R1 = MLW / MTOW
    R2 = MZFW / MTOW
    F_gz = 1.0 - Z_mo / 76200.0
    F_gm = np.sqrt(R2 * np.tan(np.pi * R1 / 4.0))
    F_g0 = 0.5 * (F_gz + F_gm)
    if altitude_m >= Z_mo:
        return 1.0
    return float(F_g0 + (1.0 - F_g0) * altitude_m / Z_mo)


def cs25_gradients(n: int = 12) -> np.ndarray:
    """A set of ``n`` gust gradient distances H from 9 m to 107 m, geometrically spaced.

    A load tuned to a mode of frequency f peaks near H ~ V / (2 f) (the gust's half-wave),
    so equal ratios between successive H give the same resolution to every mode; 12 values
    step by (107/9)^(1/11) = 1.25 (about 12 % in frequency either side of each value).

    Parameters
    ----------
    n : int, optional
        Number of gradients, n >= 2; default 12.

    Returns
    -------
    numpy.ndarray
        H [m], ascending, first 9.0 and last 107.0 exactly.
    """
    if int(n) != n or n < 2:
        raise ValueError(f"cs25_gradients: n must be an integer >= 2, got {n!r}")
    H = np.geomspace(CS25_GRADIENT_MIN_M, CS25_GRADIENT_MAX_M, int(n))
    H[0], H[-1] = CS25_GRADIENT_MIN_M, CS25_GRADIENT_MAX_M
    return H


# --------------------------------------------------------------------------------------------
# Continuous turbulence, CS 25.341(b)
# --------------------------------------------------------------------------------------------


def _check_turbulence(where: str, L: float, sigma: float, V: float | None = None) -> None:
    problems: list[str] = []
    _positive("L", L, problems)
    if not (np.isfinite(sigma) and sigma >= 0.0):
        problems.append(f"sigma must be finite and >= 0, got {sigma!r}")
    if V is not None:
        _positive("V", V, problems)
    _raise_if(problems, where)


def von_karman_psd(
    Omega: ArrayLike, L: float = CS25_TURBULENCE_SCALE_M, sigma: float = 1.0
) -> np.ndarray:
    """One-sided von Karman spectrum of vertical gust velocity, spatial form.

    Phi(Omega) = sigma^2 (L / pi) [1 + (8/3)(1.339 L Omega)^2] / [1 + (1.339 L Omega)^2]^(11/6)
    [CS25, physics-data section 4].

    Its integral over 0 <= Omega < inf is sigma^2 (to 1.1e-5, the rounding of 1.339): with
    u = 1.339 L Omega and the Beta integrals int_0^inf (1+u^2)^-(11/6) du = (sqrt(pi)/2)
    Gamma(4/3)/Gamma(11/6), int_0^inf u^2 (1+u^2)^-(11/6) du = (sqrt(pi)/4) Gamma(1/3)/Gamma(11/6),
    the integral is sqrt(pi)/2 (5/3) Gamma(1/3) / (1.339 pi Gamma(11/6)) = 0.999989.

    Parameters
    ----------
    Omega : array_like
        Spatial circular frequency [rad/m], >= 0.
    L : float, optional
        Scale length [m]; default 762 m.
    sigma : float, optional
        RMS gust velocity [m/s]; default 1 (unit variance).

    Returns
    -------
    numpy.ndarray
        Phi [(m/s)^2 per rad/m].
    """
    _check_turbulence("von_karman_psd", L, sigma)
    Om = np.asarray(Omega, dtype=float)
    u2 = (VON_KARMAN_SCALE_FACTOR * L * Om) ** 2
    return sigma**2 * (L / np.pi) * (1.0 + (8.0 / 3.0) * u2) / (1.0 + u2) ** (11.0 / 6.0)


def von_karman_psd_freq(
    f_hz: ArrayLike, V: float, L: float = CS25_TURBULENCE_SCALE_M, sigma: float = 1.0
) -> np.ndarray:
    """One-sided von Karman vertical gust spectrum per Hz seen at airspeed V.

    G(f) = (2 pi / V) Phi(2 pi f / V), so that int_0^inf G df = int_0^inf Phi dOmega = sigma^2
    (frozen turbulence, Omega = omega / V; module docstring).

    Parameters
    ----------
    f_hz : array_like
        Frequency [Hz], >= 0.
    V : float
        True airspeed [m/s].
    L : float, optional
        Scale length [m]; default 762 m.
    sigma : float, optional
        RMS gust velocity [m/s]; default 1.

    Returns
    -------
    numpy.ndarray
        G [(m/s)^2 per Hz].
    """
    _check_turbulence("von_karman_psd_freq", L, sigma, V)
    f = np.asarray(f_hz, dtype=float)
    return (2.0 * np.pi / V) * von_karman_psd(2.0 * np.pi * f / V, L, sigma)


def dryden_psd(
    Omega: ArrayLike, L: float = CS25_TURBULENCE_SCALE_M, sigma: float = 1.0
) -> np.ndarray:
    """One-sided Dryden spectrum of vertical gust velocity, spatial form.

    Phi(Omega) = sigma^2 (L / pi) [1 + 3 (L Omega)^2] / [1 + (L Omega)^2]^2 [MIL]; it is
    |H_Dryden(i omega)|^2 V of ``dryden_filter`` and integrates exactly to sigma^2
    (int (1+3u^2)/(1+u^2)^2 du = pi/4 + 3 pi/4 = pi).

    Parameters
    ----------
    Omega : array_like
        Spatial circular frequency [rad/m].
    L : float, optional
        Scale length [m]; default 762 m.
    sigma : float, optional
        RMS gust velocity [m/s]; default 1.

    Returns
    -------
    numpy.ndarray
        Phi [(m/s)^2 per rad/m].
    """
    _check_turbulence("dryden_psd", L, sigma)
    u2 = (L * np.asarray(Omega, dtype=float)) ** 2
    return sigma**2 * (L / np.pi) * (1.0 + 3.0 * u2) / (1.0 + u2) ** 2


def cs25_turbulence_intensity(altitude_m: ArrayLike, *, at_VD: bool = False) -> np.ndarray:
    """Reference turbulence intensity U_sigma,ref (TAS) of CS 25.341(b)(3).

    27.43 m/s at sea level, linear to 24.08 m/s at 7,315 m (24,000 ft), then constant to
    18,288 m [CS25, physics-data section 4].  At V_D half of it (CS 25.341(b)(3)(ii); not in
    physics-data).  The design value is U_sigma = U_sigma,ref F_g.

    Parameters
    ----------
    altitude_m : array_like
        Pressure altitude [m], 0 <= h <= 18,288.
    at_VD : bool, optional
        Return the V_D value (half); default False.

    Returns
    -------
    numpy.ndarray
        U_sigma,ref [m/s TAS].
    """
    h = np.asarray(altitude_m, dtype=float)
    if not np.all(np.isfinite(h)) or np.any(h < 0.0) or np.any(h > 18288.0):
        raise ValueError("cs25_turbulence_intensity: altitude_m must lie in [0, 18288] m")
    u = np.interp(h, [0.0, 7315.0, 18288.0], [27.43, 24.08, 24.08])
    return 0.5 * u if at_VD else u


def _filter_from_polynomials(
    num: tuple[float, ...], den: tuple[float, ...], tau: float, gain: float
) -> FilterStateSpace:
    """Controllable-canonical realisation of gain * N(tau s) / D(tau s), D(0) = 1, deg N < deg D.

    The states are scaled derivatives z_i = tau^i q^(i) of the partial state q with
    D(tau d/dt) q = w, so every matrix entry is O(1/tau) and the realisation stays well
    conditioned for any tau:  z_i' = z_{i+1} / tau (i < n-1),
    z_{n-1}' = (w - sum_i d_i z_i) / (d_n tau),  y = gain * sum_i n_i z_i.
    """
    n = len(den) - 1
    d = np.asarray(den, dtype=float)
    A = np.zeros((n, n))
    A[np.arange(n - 1), np.arange(1, n)] = 1.0 / tau
    A[n - 1, :] = -d[:n] / (d[n] * tau)
    B = np.zeros((n, 1))
    B[n - 1, 0] = 1.0 / (d[n] * tau)
    C = np.zeros((1, n))
    C[0, : len(num)] = gain * np.asarray(num, dtype=float)
    return FilterStateSpace(A, B, C, np.zeros((1, 1)))


def von_karman_filter(
    V: float, L: float = CS25_TURBULENCE_SCALE_M, sigma: float = 1.0
) -> FilterStateSpace:
    """Rational (3rd-order) shaping filter of the von Karman vertical gust spectrum.

    Mind its range: it follows the von Karman spectrum only up to omega tau ~ 20, i.e.
    f ~ 20 V / (2 pi L) = 0.42 Hz at V = 100 m/s and L = 762 m; above, it falls off
    faster (20 % low at 1 Hz, 52 % low at 5 Hz), so structural loads driven through it
    come out about 5 % low in RMS and 12 % low in N0.  For aeroelastic loads synthesise
    the gust from the spectrum itself (random phases, ``synthesize_profile``) instead.

    H(s) = sigma sqrt(L / (pi V)) (1 + 2.7478 tau s + 0.3398 tau^2 s^2)
           / (1 + 2.9958 tau s + 1.9754 tau^2 s^2 + 0.1539 tau^3 s^3),   tau = L / V  [MIL].

    Normalisation.  The input w is white noise of intensity W = pi (``FILTER_NOISE_INTENSITY``):
    E[w(t) w(t+t')] = pi delta(t'), i.e. its one-sided PSD is 1 per rad/s.  Then the one-sided
    output PSD per rad/s is |H(i omega)|^2 = sigma^2 (L/(pi V)) |N/D|^2(i omega tau), which is
    Phi_vK(omega / V) / V to within 4.6 % for omega tau <= 20 (largest gap 4.51 % at
    omega tau = 5.6), and the output variance is
    int_0^inf |H|^2 d omega = (sigma^2 / pi) int_0^inf |N/D|^2(i x) dx = 0.9623 sigma^2
    (the filter rolls off as omega^-2 instead of omega^-5/3, losing ~4 % of the variance).

    Driving it in discrete time.  Hold w constant over each step Delta t (zero-order hold) and
    draw it as independent normal samples of variance W / Delta t = pi / Delta t
    (``filter_noise_variance``); for Delta t << tau the sampled output variance tends to
    0.962 sigma^2.

    Parameters
    ----------
    V : float
        True airspeed [m/s].
    L : float, optional
        Scale length [m]; default 762 m.
    sigma : float, optional
        RMS gust velocity of the von Karman process [m/s]; default 1.

    Returns
    -------
    FilterStateSpace
        (A, B, C, D) with 3 states; output the vertical gust velocity [m/s].
    """
    _check_turbulence("von_karman_filter", L, sigma, V)
    tau = L / V
    return _filter_from_polynomials(
        (1.0, 2.7478, 0.3398), (1.0, 2.9958, 1.9754, 0.1539), tau, sigma * np.sqrt(L / (np.pi * V))
    )


def dryden_filter(
    V: float, L: float = CS25_TURBULENCE_SCALE_M, sigma: float = 1.0
) -> FilterStateSpace:
    """Dryden shaping filter H(s) = sigma sqrt(L/(pi V)) (1 + sqrt(3) tau s) / (1 + tau s)^2 [MIL].

    Same input normalisation as ``von_karman_filter`` (white noise of intensity pi, discrete
    variance pi / Delta t).  Its |H(i omega)|^2 V is exactly ``dryden_psd(omega / V)``, so the
    output variance is exactly sigma^2.

    Parameters
    ----------
    V : float
        True airspeed [m/s].
    L : float, optional
        Scale length [m]; default 762 m.
    sigma : float, optional
        RMS gust velocity [m/s]; default 1.

    Returns
    -------
    FilterStateSpace
        (A, B, C, D) with 2 states; output the vertical gust velocity [m/s].
    """
    _check_turbulence("dryden_filter", L, sigma, V)
    tau = L / V
    return _filter_from_polynomials(
        (1.0, np.sqrt(3.0)), (1.0, 2.0, 1.0), tau, sigma * np.sqrt(L / (np.pi * V))
    )


def filter_noise_variance(dt: float) -> float:
    """Variance of the zero-order-hold white-noise samples that drive the turbulence filters.

    pi / Delta t: a held sample of variance W / Delta t has the same low-frequency PSD as
    continuous white noise of intensity W = pi (``FILTER_NOISE_INTENSITY``).

    Parameters
    ----------
    dt : float
        Time step [s].

    Returns
    -------
    float
        Variance of each noise sample [1/s].
    """
    problems: list[str] = []
    _positive("dt", dt, problems)
    _raise_if(problems, "filter_noise_variance")
    return FILTER_NOISE_INTENSITY / dt


# --------------------------------------------------------------------------------------------
# Runway roughness
# --------------------------------------------------------------------------------------------


def runway_psd(Omega: ArrayLike, A: float) -> np.ndarray:
    """Houbolt power-law runway elevation spectrum Phi(Omega) = A / Omega^2 [HOU].

    Parameters
    ----------
    Omega : array_like
        Spatial circular frequency [rad/m], > 0 (the spectrum diverges at 0; a synthesis or
        an integral needs a lower cut-off).
    A : float
        Roughness coefficient [m] (e.g. ``iso8608_roughness``).

    Returns
    -------
    numpy.ndarray
        Phi [m^2 per rad/m]; inf at Omega = 0.
    """
    if not (np.isfinite(A) and A >= 0.0):
        raise ValueError(f"runway_psd: A must be finite and >= 0, got {A!r}")
    Om = np.asarray(Omega, dtype=float)
    with np.errstate(divide="ignore"):
        return A / Om**2


def iso8608_roughness(cls: str) -> float:
    """Houbolt coefficient A [m] of an ISO 8608 roughness class 'A'..'D'.

    ISO 8608 gives G_d(n) = G_d(n0) (n / n0)^-2 per cycle/m, n0 = 0.1 cycle/m [ISO].  With
    Omega = 2 pi n and Phi(Omega) dOmega = G_d(n) dn:
    Phi(Omega) = G_d(n)/(2 pi) = 2 pi n0^2 G_d(n0) / Omega^2, so A = 2 pi n0^2 G_d(n0):
    A = 1.005e-6, 4.02e-6, 1.608e-5, 6.434e-5 m for classes A, B, C, D (physics-data section 5
    rounds to 1.0e-6, 4.0e-6, 1.6e-5, 6.4e-5) [L/E].

    Parameters
    ----------
    cls : str
        Class letter, 'A' (smoothest) .. 'D' (case-insensitive).

    Returns
    -------
    float
        A [m].
    """
    key = str(cls).strip().upper()
    if key not in ISO8608_GD_N0:
        raise ValueError(
            f"iso8608_roughness: class must be one of {sorted(ISO8608_GD_N0)}, got {cls!r}"
        )
    return 2.0 * np.pi * ISO8608_N0**2 * ISO8608_GD_N0[key]


def synthesize_profile(
    psd: Callable[[np.ndarray], ArrayLike],
    length: float,
    dx: float,
    rng: np.random.Generator,
    omega_min: float | None = None,
    *,
    random_amplitude: bool = False,
) -> Profile:
    """Random stationary profile with a given one-sided spatial PSD (sum of harmonics).

    z(x) = sum_k a_k cos(Omega_k x + phi_k),  Omega_k = k dOmega,  dOmega = 2 pi / (N dx),
    a_k = sqrt(2 Phi(Omega_k) dOmega),  phi_k uniform on [0, 2 pi)   [SHI],

    for omega_min <= Omega_k < pi / dx (the Nyquist harmonic is left out), evaluated with one
    inverse real FFT (``irfft`` with coefficients N a_k e^(i phi_k) / 2).  The profile is periodic
    over N dx; its mean square is exactly sum_k Phi(Omega_k) dOmega, and its sample spectrum
    matches Phi at every harmonic.  With deterministic amplitudes it is Gaussian only through
    the central-limit theorem; ``random_amplitude=True`` draws complex-normal coefficients
    (E a_k^2 unchanged) for an exactly Gaussian process.

    Parameters
    ----------
    psd : callable
        Phi(Omega) [m^2 per rad/m] for an array Omega [rad/m], e.g.
        ``lambda Om: runway_psd(Om, iso8608_roughness('C'))``.
    length : float
        Profile length [m]; N = round(length / dx) >= 4 samples.
    dx : float
        Sample spacing [m].
    rng : numpy.random.Generator
        Source of the random phases (and amplitudes).
    omega_min : float, optional
        Lowest harmonic kept [rad/m]; default dOmega = 2 pi / (N dx) (all harmonics).  Needed
        for spectra that diverge at 0 such as A / Omega^2.
    random_amplitude : bool, optional
        Complex-normal instead of deterministic amplitudes; default False.

    Returns
    -------
    Profile
        (x [m], z [m]), each of length N.
    """
    problems: list[str] = []
    _positive("length", length, problems)
    _positive("dx", dx, problems)
    if not isinstance(rng, np.random.Generator):
        problems.append(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    if omega_min is not None and not (np.isfinite(omega_min) and omega_min > 0.0):
        problems.append(f"omega_min must be finite and > 0, got {omega_min!r}")
    if not callable(psd):
        problems.append("psd must be callable")
    _raise_if(problems, "synthesize_profile")
    N = round(length / dx)
    if N < 4:
        raise ValueError(f"synthesize_profile: length / dx must give at least 4 samples, got {N}")
    dOmega = 2.0 * np.pi / (N * dx)
    k = np.arange(1, (N - 1) // 2 + 1)  # harmonics strictly below Nyquist
    Omega_k = k * dOmega
    lo = dOmega if omega_min is None else omega_min
    keep = Omega_k >= lo * (1.0 - 1e-12)
    phi = np.zeros_like(Omega_k)
    phi[keep] = np.asarray(psd(Omega_k[keep]), dtype=float)
    if not np.all(np.isfinite(phi)) or np.any(phi < 0.0):
        raise ValueError("synthesize_profile: psd returned negative or non-finite values")
    if random_amplitude:
        # complex normal c_k with E|c_k|^2 = 2 Phi dOmega = a_k^2
        g = rng.standard_normal(k.size) + 1j * rng.standard_normal(k.size)
        coeff = np.sqrt(phi * dOmega) * g
    else:
        coeff = np.sqrt(2.0 * phi * dOmega) * np.exp(1j * rng.uniform(0.0, 2.0 * np.pi, k.size))
    Y = np.zeros(N // 2 + 1, dtype=complex)
    Y[k] = 0.5 * N * coeff  # irfft(Y)_n = (2/N) Re sum_k Y_k e^(2 pi i k n / N)
    z = np.fft.irfft(Y, n=N)
    return Profile(np.arange(N) * dx, z)
