"""Classical unsteady thin-aerofoil functions (incompressible, 2-D) and a finite-span lift slope.

Everything here is a pure function of its arguments; nothing is cached and nothing is validated
(inner code trusts its input).  Reduced quantities use the semichord ``b`` [m] and the airspeed
seen by the section ``V`` [m/s]:

* reduced frequency ``k = omega b / V`` [-],
* reduced time ``s = V t / b`` [-] (semichords travelled).

Sources
-------
[T]  T. Theodorsen, "General theory of aerodynamic instability and the mechanism of flutter",
     NACA Report 496, 1935 -- the lift-deficiency function C(k).
[J]  R. T. Jones, "The unsteady lift of a wing of finite aspect ratio", NACA Report 681, 1940 --
     the two-exponential fit of Wagner's indicial function and the matching C(k).
[SS] W. R. Sears and B. O. Sparks, "On the reaction of an elastic wing to vertical gusts",
     J. Aeronautical Sciences 9 (1941) -- the two-term fit of Kussner's function.  The
     three-term fit is the one recorded in the project's physics-data.md sec. 6 (marked
     read in a public source); for the indicial functions in general see Bisplinghoff,
     Ashley & Halfman, "Aeroelasticity" (Addison-Wesley 1955, ch. 5) and Leishman,
     "Principles of Helicopter Aerodynamics" (2nd ed., CUP 2006, ch. 8).
[D]  USAF Stability and Control DATCOM, sec. 4.1.3.2 -- Helmbold/Polhamus lift-curve slope.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.special import hankel2

__all__ = [
    "KUSSNER_2TERM_BETA",
    "KUSSNER_2TERM_C",
    "KUSSNER_3TERM_BETA",
    "KUSSNER_3TERM_C",
    "WAGNER_JONES_A",
    "WAGNER_JONES_B",
    "helmbold_lift_slope",
    "jones_theodorsen",
    "kussner",
    "kussner_coefficients",
    "theodorsen",
    "wagner_jones",
]

# --------------------------------------------------------------------------------------------
# Indicial-function coefficients.  Each function is written  f(s) = 1 - sum_i c_i exp(-e_i s),
# so the lag states elsewhere in the package use exactly these numbers.
# --------------------------------------------------------------------------------------------

#: Wagner function, R. T. Jones fit [J]:  phi(s) = 1 - sum A_i exp(-b_i s).
WAGNER_JONES_A: tuple[float, float] = (0.165, 0.335)
#: Exponents b_i of the Jones fit [1 per semichord travelled].
WAGNER_JONES_B: tuple[float, float] = (0.0455, 0.3)

#: Kussner function, Sears-Sparks two-term fit [SS]:  psi(s) = 1 - sum C_i exp(-beta_i s).
#: sum C_i = 1, so psi(0) = 0 as in the exact function.
KUSSNER_2TERM_C: tuple[float, float] = (0.5, 0.5)
KUSSNER_2TERM_BETA: tuple[float, float] = (0.13, 1.0)

#: Kussner function, three-term fit [SS]/Bisplinghoff-Ashley-Halfman.  sum C_i = 0.92, so the fit
#: starts at psi(0) = 0.08 (a small direct feed-through of the gust velocity).
KUSSNER_3TERM_C: tuple[float, float, float] = (0.236, 0.513, 0.171)
KUSSNER_3TERM_BETA: tuple[float, float, float] = (0.058, 0.364, 2.42)


def kussner_coefficients(terms: int = 2) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Return ``(C_i, beta_i)`` of the Kussner fit with ``terms`` = 2 or 3 exponentials."""
    if terms == 2:
        return KUSSNER_2TERM_C, KUSSNER_2TERM_BETA
    if terms == 3:
        return KUSSNER_3TERM_C, KUSSNER_3TERM_BETA
    raise ValueError(f"Kussner fit: terms must be 2 or 3, got {terms!r}")


def _indicial(s: ArrayLike, coeffs: tuple[float, ...], exponents: tuple[float, ...]) -> np.ndarray | float:
    """1 - sum_i coeffs_i exp(-exponents_i s) for s >= 0, and 0 for s < 0 (the motion starts at s = 0)."""
    s = np.asarray(s, dtype=float)
    s_pos = np.maximum(s, 0.0)  # keep exp() bounded for negative s; those entries are zeroed below
    value = 1.0 - sum(c * np.exp(-e * s_pos) for c, e in zip(coeffs, exponents))
    value = np.where(s >= 0.0, value, 0.0)
    return value[()] if value.ndim == 0 else value


def theodorsen(k: ArrayLike) -> np.ndarray | complex:
    """Exact Theodorsen lift-deficiency function C(k) = F(k) + i G(k) [T].

    C(k) = H1(k) / (H1(k) + i H0(k)),  H_n = H_n^(2) the Hankel function of the second kind,
    for harmonic motion ~ exp(+i omega t).  Evaluated as 1 / (1 + i H0/H1), which tends to 1
    smoothly as k -> 0 (H1 ~ 2i/(pi k) dominates); k = 0 returns exactly 1.

    Parameters
    ----------
    k : array_like
        Reduced frequency omega b / V [-].  Negative k returns conj(C(|k|)), the value that
        keeps the time-domain kernel real.

    Returns
    -------
    complex or ndarray of complex
        C(k), same shape as ``k``.  C(0) = 1, C(inf) = 1/2; F decreases monotonically, G < 0.
    """
    k = np.asarray(k, dtype=float)
    k_abs = np.abs(k)
    c = np.ones(k.shape, dtype=complex)
    positive = k_abs > 0.0
    kp = k_abs[positive]
    c[positive] = 1.0 / (1.0 + 1j * hankel2(0, kp) / hankel2(1, kp))
    c = np.where(k < 0.0, np.conj(c), c)
    return c[()] if c.ndim == 0 else c


def jones_theodorsen(k: ArrayLike) -> np.ndarray | complex:
    """R. T. Jones approximation of Theodorsen's function [J].

    C(k) ~= 1 - 0.165 k / (k - 0.0455 i) - 0.335 k / (k - 0.3 i),

    i.e. the Fourier image of the Jones fit of the Wagner function (``wagner_jones``);
    coefficients from ``WAGNER_JONES_A`` / ``WAGNER_JONES_B``.

    Parameters
    ----------
    k : array_like
        Reduced frequency omega b / V [-].

    Returns
    -------
    complex or ndarray of complex
        Approximate C(k), same shape as ``k``.  Exact at k = 0 (C = 1) and k -> inf (C = 1/2).
    """
    k = np.asarray(k, dtype=float)
    c = 1.0 - sum(A * k / (k - 1j * b) for A, b in zip(WAGNER_JONES_A, WAGNER_JONES_B))
    c = np.asarray(c, dtype=complex)
    return c[()] if c.ndim == 0 else c


def wagner_jones(s: ArrayLike) -> np.ndarray | float:
    """Wagner indicial lift function, R. T. Jones fit [J].

    phi(s) = 1 - 0.165 exp(-0.0455 s) - 0.335 exp(-0.3 s)   for s >= 0, 0 for s < 0.

    The circulatory lift per unit span after a step in the 3/4-chord downwash w0 at s = 0 is
    L_c(s) = 2 pi rho V b w0 phi(s).

    Parameters
    ----------
    s : array_like
        Reduced time V t / b [-].

    Returns
    -------
    float or ndarray
        phi(s) [-], same shape as ``s``; phi(0) = 0.5, phi(inf) = 1.
    """
    return _indicial(s, WAGNER_JONES_A, WAGNER_JONES_B)


def kussner(s: ArrayLike, terms: int = 2) -> np.ndarray | float:
    """Kussner sharp-edged-gust lift function, exponential fits [SS].

    ``terms=2`` (Sears-Sparks):  psi(s) = 1 - 0.5 exp(-0.13 s) - 0.5 exp(-s).
    ``terms=3``:                 psi(s) = 1 - 0.236 exp(-0.058 s) - 0.513 exp(-0.364 s)
                                          - 0.171 exp(-2.42 s).

    The lift per unit span on a section entering a sharp-edged gust w_g0 at s = 0 (leading edge
    reaches the gust front) is L_g(s) = 2 pi rho V b w_g0 psi(s).

    Parameters
    ----------
    s : array_like
        Reduced time V t / b [-] since the gust front reached the leading edge.
    terms : {2, 3}
        Which fit.

    Returns
    -------
    float or ndarray
        psi(s) [-], same shape as ``s``; 0 for s < 0, psi(inf) = 1.
    """
    c, beta = kussner_coefficients(terms)
    return _indicial(s, c, beta)


def helmbold_lift_slope(aspect_ratio, mach=0.0, sweep_half_chord=0.0, kappa=1.0):
    """Finite-wing lift-curve slope, Helmbold/Polhamus formula in the DATCOM form [D].

    a = 2 pi A / [2 + sqrt(4 + (A beta / kappa)^2 (1 + tan^2(Lambda_c/2) / beta^2))],
    beta = sqrt(1 - M^2),  kappa = (section lift slope) / (2 pi).

    Valid for subsonic attached flow (M below the critical Mach number).  Works element-wise on
    numpy arrays; inputs are not checked.

    Parameters
    ----------
    aspect_ratio : float or array_like
        Wing aspect ratio A = span^2 / area [-].
    mach : float or array_like
        Free-stream Mach number M [-], |M| < 1.
    sweep_half_chord : float or array_like
        Sweep of the half-chord line Lambda_c/2 [rad].
    kappa : float or array_like
        Ratio of the section lift slope to 2 pi [-] (1 for thin-aerofoil theory).

    Returns
    -------
    float or ndarray
        Lift-curve slope of the wing [1/rad], per unit angle of attack in the free stream.
        About 5.3 /rad for A = 8.6, M = 0.7, Lambda_c/2 = 30 deg.
    """
    beta = np.sqrt(1.0 - np.square(mach))
    tan2 = np.square(np.tan(sweep_half_chord))
    root = np.sqrt(4.0 + (aspect_ratio * beta / kappa) ** 2 * (1.0 + tan2 / beta**2))
    return 2.0 * np.pi * aspect_ratio / (2.0 + root)
