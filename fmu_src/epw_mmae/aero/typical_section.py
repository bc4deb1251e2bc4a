r"""Classical two-degree-of-freedom typical section: flutter in the time and frequency domains.

A rigid aerofoil of semichord b on a plunge spring k_h and a pitch spring k_alpha at the
elastic axis (a semichords aft of mid-chord); the centre of mass lies x_alpha semichords aft of
the elastic axis.  Nondimensional parameters (Bisplinghoff, Ashley & Halfman, "Aeroelasticity",
1955, ch. 9; Hodges & Pierce, "Introduction to Structural Dynamics and Aeroelasticity", 2nd ed.,
CUP 2011, ch. 5):

    mu = m / (pi rho b^2),  r_alpha^2 = I_alpha / (m b^2),  sigma = omega_h / omega_alpha,
    U = V / (b omega_alpha)  (reduced speed),   omega / omega_alpha  (frequency ratio).

The results depend only on these, so both solvers below work with b = rho = omega_alpha = 1
(then m = mu pi) and the generalised coordinates q = (h / b, alpha), h positive in the lift
direction, alpha nose up.  Kinetic energy (1/2) m (h' - x_alpha b alpha')^2 + (1/2) I_cg alpha'^2
gives the structural mass matrix

    M_s = m b^2 [[1, -x_alpha], [-x_alpha, r_alpha^2]],   K_s = m b^2 omega_alpha^2 diag(sigma^2, r_alpha^2).

Two independent solutions:

* ``typical_section_flutter`` -- time domain.  One strip (width 1) from
  :func:`epw_mmae.aero.strips.build_strip_aero` (R. T. Jones lag states), assembled into the
  first-order system z' = A(U) z, z = (q, q', x_w); flutter is where the largest real part of
  the oscillatory eigenvalues crosses zero (bracketing over U, then brentq).
* ``theodorsen_flutter`` -- frequency domain, the k-method (V-g method) with the exact Theodorsen
  function C(k).  For harmonic motion q = q^ exp(i omega t) with artificial structural damping
  (1 + i g) K_s, Theodorsen's loads (NACA Report 496) give, after division by m b^2 omega^2,

      [ Z Kbar - Mbar - A(k) / mu ] q^ = 0,     Z = (1 + i g) (omega_alpha / omega)^2,

  Mbar = [[1, -x_alpha], [-x_alpha, r^2]], Kbar = diag(sigma^2, r^2) and the aerodynamic matrix
  (h positive up; Theodorsen's h is positive down)

      A11 = 1 - 2 i C / k
      A12 = a + i / k + 2 C / k^2 + 2 i C (1/2 - a) / k
      A21 = a - 2 i C (1/2 + a) / k
      A22 = 1/8 + a^2 - i (1/2 - a) / k + 2 C (1/2 + a) / k^2 + 2 i C (1/4 - a^2) / k.

  At each k the two eigenvalues Z give omega / omega_alpha = 1 / sqrt(Re Z) and
  g = Im Z / Re Z; flutter is where g of a branch crosses zero (the k-method is exact there),
  at U = (omega / omega_alpha) / k.  This code does not share a line with strips.py.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from .strips import Strips, build_strip_aero
from .unsteady import theodorsen

__all__ = [
    "FlutterPoint",
    "TypicalSection",
    "aeroelastic_eigenvalues",
    "divergence_speed",
    "state_matrix",
    "structural_matrices",
    "theodorsen_flutter",
    "typical_section_flutter",
]

# Oscillatory eigenvalues: |Im p| / omega_alpha above this; the lag-state roots are real.
_OSCILLATORY_TOL = 1e-6


@dataclass(frozen=True)
class TypicalSection:
    """Nondimensional parameters of the 2-DOF typical section.

    Attributes
    ----------
    mu : mass ratio m / (pi rho b^2) [-].
    a : elastic axis, semichords aft of mid-chord [-].
    x_alpha : centre of mass, semichords aft of the elastic axis [-].
    r_alpha2 : squared radius of gyration about the elastic axis, I_alpha / (m b^2) [-].
    omega_ratio : uncoupled frequency ratio sigma = omega_h / omega_alpha [-].
    cla : section lift slope [1/rad], 2 pi for thin-aerofoil theory (time domain only; the
        Theodorsen solution is the exact thin-aerofoil theory and requires cla = 2 pi).
    """

    mu: float
    a: float
    x_alpha: float
    r_alpha2: float
    omega_ratio: float
    cla: float = 2.0 * np.pi

    def __post_init__(self):
        problems = []
        if not self.mu > 0.0:
            problems.append(f"mu must be > 0, got {self.mu}")
        if not self.r_alpha2 > self.x_alpha**2:
            problems.append(f"r_alpha2 = {self.r_alpha2} must exceed x_alpha^2 = {self.x_alpha**2} "
                            "(positive inertia about the centre of mass)")
        if not self.omega_ratio > 0.0:
            problems.append(f"omega_ratio must be > 0, got {self.omega_ratio}")
        if not self.cla > 0.0:
            problems.append(f"cla must be > 0, got {self.cla}")
        if problems:
            raise ValueError("TypicalSection: " + "; ".join(problems))


@dataclass(frozen=True)
class FlutterPoint:
    """A flutter point in reduced units.

    speed : U_F / (b omega_alpha) [-]; frequency_ratio : omega_F / omega_alpha [-];
    reduced_frequency : k_F = omega_F b / U_F [-].
    """

    speed: float
    frequency_ratio: float

    @property
    def reduced_frequency(self) -> float:
        return self.frequency_ratio / self.speed


def structural_matrices(section: TypicalSection) -> tuple[np.ndarray, np.ndarray]:
    """M_s, K_s of the module docstring with b = rho = omega_alpha = 1, q = (h/b, alpha)."""
    m = section.mu * np.pi
    xa, r2 = section.x_alpha, section.r_alpha2
    M_s = m * np.array([[1.0, -xa], [-xa, r2]])
    K_s = m * np.diag([section.omega_ratio**2, r2])
    return M_s, K_s


def _strip(section: TypicalSection) -> Strips:
    one = np.ones(1)
    return Strips(b=one, a=section.a * one, width=one, cla=section.cla * one,
                  cos_sweep=one, x_gust=np.zeros(1), gust_gain=one)


def state_matrix(section: TypicalSection, speed: float) -> np.ndarray:
    """First-order system matrix A at reduced speed U = V / (b omega_alpha).

    z = (q, q', x_w) with q = (h/b, alpha) and the two Wagner lag states of the strip:

        (M_s + M_a) q'' = -(D_a) q' - (K_s + K_a) q + C_w x_w,
        x_w' = A_w x_w + B_wd q' + B_w q.

    Time is in units of 1/omega_alpha, so eigenvalues are p / omega_alpha.
    """
    M_s, K_s = structural_matrices(section)
    aero = build_strip_aero(_strip(section), T_h=[[1.0, 0.0]], T_a=[[0.0, 1.0]], V=speed, rho=1.0)
    n_q, n_w = 2, aero.n_w
    M_inv = np.linalg.inv(M_s + aero.M_a)
    A = np.zeros((2 * n_q + n_w, 2 * n_q + n_w))
    A[:n_q, n_q:2 * n_q] = np.eye(n_q)
    A[n_q:2 * n_q, :n_q] = -M_inv @ (K_s + aero.K_a)
    A[n_q:2 * n_q, n_q:2 * n_q] = -M_inv @ aero.D_a
    A[n_q:2 * n_q, 2 * n_q:] = M_inv @ aero.C_w
    A[2 * n_q:, :n_q] = aero.B_w
    A[2 * n_q:, n_q:2 * n_q] = aero.B_wd
    A[2 * n_q:, 2 * n_q:] = aero.A_w
    return A


def aeroelastic_eigenvalues(section: TypicalSection, speeds) -> np.ndarray:
    """Eigenvalues p / omega_alpha of ``state_matrix`` at each reduced speed, shape (n_U, 6)."""
    return np.array([np.linalg.eigvals(state_matrix(section, u)) for u in np.atleast_1d(speeds)])


def _max_oscillatory_real(section: TypicalSection, speed: float) -> tuple[float, float]:
    """(largest Re p, its Im p) over the eigenvalues with Im p > 0; (nan, nan) if there are none."""
    p = np.linalg.eigvals(state_matrix(section, speed))
    p = p[p.imag > _OSCILLATORY_TOL]
    if p.size == 0:
        return np.nan, np.nan
    i = np.argmax(p.real)
    return p.real[i], p.imag[i]


def typical_section_flutter(section: TypicalSection, speed_max: float = 10.0,
                            n_scan: int = 400) -> FlutterPoint | None:
    """Flutter point of the time-domain (Jones lag-state) typical section.

    Scans U = V / (b omega_alpha) over (0, speed_max] on ``n_scan`` points for the first sign
    change of the largest real part of the oscillatory eigenvalues, then refines with brentq
    (xtol 1e-10).  Returns None if no crossing is found below ``speed_max``.
    """
    def growth(u):
        return _max_oscillatory_real(section, u)[0]

    speeds = np.linspace(speed_max / n_scan, speed_max, n_scan)
    g = np.array([growth(u) for u in speeds])
    crossing = np.flatnonzero((g[:-1] < 0.0) & (g[1:] >= 0.0))
    if crossing.size == 0:
        return None
    i = crossing[0]
    u_f = brentq(growth, speeds[i], speeds[i + 1], xtol=1e-10, rtol=1e-12)
    return FlutterPoint(speed=u_f, frequency_ratio=_max_oscillatory_real(section, u_f)[1])


def _k_method_matrix(section: TypicalSection, k: float) -> np.ndarray:
    """Kbar^-1 (Mbar + A(k) / mu) of the module docstring; its eigenvalues are Z."""
    a, xa, r2, mu = section.a, section.x_alpha, section.r_alpha2, section.mu
    C = theodorsen(k)
    A = np.array([
        [1.0 - 2j * C / k,
         a + 1j / k + 2.0 * C / k**2 + 2j * C * (0.5 - a) / k],
        [a - 2j * C * (0.5 + a) / k,
         0.125 + a**2 - 1j * (0.5 - a) / k + 2.0 * C * (0.5 + a) / k**2
         + 2j * C * (0.25 - a**2) / k],
    ])
    M_bar = np.array([[1.0, -xa], [-xa, r2]])
    K_bar = np.diag([section.omega_ratio**2, r2])
    return np.linalg.solve(K_bar, M_bar + A / mu)


def _k_method_roots(section: TypicalSection, k: float) -> np.ndarray:
    """The two Z = (1 + i g)(omega_alpha/omega)^2 at reduced frequency k."""
    return np.linalg.eigvals(_k_method_matrix(section, k))


def theodorsen_flutter(section: TypicalSection, k_max: float = 5.0, k_min: float = 0.01,
                       n_scan: int = 2000) -> FlutterPoint | None:
    """Flutter point by the k-method with the exact Theodorsen function.

    Scans k from ``k_max`` down to ``k_min`` (logarithmically, ``n_scan`` points), tracks the two
    roots Z by nearest neighbour, and for every branch whose g = Im Z / Re Z changes sign
    refines the crossing with brentq.  Returns the crossing with the lowest speed, or None.
    """
    if not np.isclose(section.cla, 2.0 * np.pi):
        raise ValueError("theodorsen_flutter is exact thin-aerofoil theory: needs cla = 2 pi")
    ks = np.geomspace(k_max, k_min, n_scan)
    branches = np.empty((n_scan, 2), dtype=complex)
    branches[0] = np.sort_complex(_k_method_roots(section, ks[0]))
    for n in range(1, n_scan):
        z = _k_method_roots(section, ks[n])
        prev = branches[n - 1]
        # Nearest-neighbour assignment of the two roots to the two branches.
        if abs(z[0] - prev[0]) + abs(z[1] - prev[1]) <= abs(z[1] - prev[0]) + abs(z[0] - prev[1]):
            branches[n] = z
        else:
            branches[n] = z[::-1]

    candidates = []
    for j in range(2):
        zj = branches[:, j]
        valid = zj.real > 0.0
        for n in np.flatnonzero(valid[:-1] & valid[1:] & (np.sign(zj.imag[:-1]) != np.sign(zj.imag[1:]))):
            ref = 0.5 * (zj[n] + zj[n + 1])

            def im_z(k, ref=ref):
                z = _k_method_roots(section, k)
                return z[np.argmin(abs(z - ref))].imag

            k_f = brentq(im_z, ks[n + 1], ks[n], xtol=1e-12, rtol=1e-12)
            z = _k_method_roots(section, k_f)
            z_f = z[np.argmin(abs(z - ref))]
            freq = 1.0 / np.sqrt(z_f.real)
            candidates.append(FlutterPoint(speed=freq / k_f, frequency_ratio=freq))
    return min(candidates, key=lambda fp: fp.speed) if candidates else None


def divergence_speed(section: TypicalSection, speed_max: float = 20.0) -> float | None:
    """Reduced divergence speed U_D / (b omega_alpha) of the time-domain model.

    Divergence is the static instability det(K_s + K_a_steady(U)) = 0, K_a_steady the
    zero-frequency aerodynamic stiffness with the lag states at their steady values (a real
    eigenvalue of ``state_matrix`` through zero; at zero frequency the Jones model is steady
    theory, C(0) = 1).  Found by bracketing and brentq; None if det keeps its sign up to
    ``speed_max``.
    """
    _, K_s = structural_matrices(section)
    strip = _strip(section)

    def det(u):
        aero = build_strip_aero(strip, T_h=[[1.0, 0.0]], T_a=[[0.0, 1.0]], V=u, rho=1.0)
        return np.linalg.det(K_s + aero.K_a_steady)

    speeds = np.linspace(0.0, speed_max, 401)
    d = np.array([det(u) for u in speeds])
    crossing = np.flatnonzero(np.sign(d[:-1]) != np.sign(d[1:]))
    if crossing.size == 0:
        return None
    i = crossing[0]
    return brentq(det, speeds[i], speeds[i + 1], xtol=1e-12)
