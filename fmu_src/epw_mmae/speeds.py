r"""The CS 25.335 design speeds at an altitude, and the gust velocity between them.

Everything in equivalent airspeed (EAS) [m/s] unless said otherwise; the
aircraft file's ``[speeds]`` table (:class:`~epw_mmae.aircraft.DesignSpeeds`)
gives V_C, V_D, optionally M_C, M_D, and V_B or CL_max.

- V_C(h) = min(V_C, M_C a(h) √(ρ(h)/ρ₀)), V_D(h) likewise with M_D
  (CS 25.335(a), (b): the speeds are limited by the Mach numbers at
  altitude), with the ISA of :mod:`epw_mmae.atmosphere`.
- V_B, CS 25.335(d)(1), in SI (the rule's 498 is 2/ρ₀ in its units, feet,
  knots and pounds):

      V_B = V_S1 √(1 + K_g ρ₀ U_ref V_C a / (2 W/S)),
      V_S1 = √(2 W / (ρ₀ S C_L,max)),   K_g = 0.88 μ / (5.3 + μ),
      μ = 2 (W/S) / (ρ c̄ a g),

  W the weight of the mass state, S the wing's gross area, c̄ = S / b its
  mean geometric chord, a the lift-curve slope [1/rad] (here the wing
  planform's Helmbold/DATCOM slope at the Mach number of V_C,
  :func:`epw_mmae.aero.layout.wing_lift_slope`: the rule asks for the
  aircraft's normal-force slope, which the model has no closer value of),
  ρ the density at the altitude, U_ref of CS 25.341(a)(5)(i) at V_C.  V_B
  need not exceed V_C (CS 25.335(d)(2)).  Half-aircraft weight and area give
  the same wing loading as the whole aircraft.
- U_ref: CS 25.341(a)(5)(i) from V_B to V_C, half of it at V_D
  ((a)(5)(ii)), linear between V_C and V_D; U_σ,ref the same
  (CS 25.341(b)(3)(ii), (iii)): :func:`reference_gust_factor`.
"""

from __future__ import annotations

import math

import numpy as np

from . import inputs
from .aero.layout import wing_lift_slope
from .aircraft import Aircraft, DesignSpeeds
from .atmosphere import RHO0, isa, isa_altitude_of_density
from .structure.model import build_structure
from .structure.modes import rigid_body_modes

__all__ = ["SPEED_NAMES", "design_speed_eas", "dive_speed_tas", "flight_mass",
           "gust_speed_vb", "reference_gust_factor"]

#: the design speeds a flight point may name
SPEED_NAMES = ("VB", "VC", "VD")


def _limited(V: float, M: float | None, altitude: float) -> float:
    """min(V, the EAS of the Mach number M at the altitude) [m/s EAS]."""
    if M is None:
        return float(V)
    rho, a = isa(altitude)
    return float(min(V, M * a * math.sqrt(rho / RHO0)))


def flight_mass(ac: Aircraft) -> float:
    """Mass of the (half) aircraft in flight [kg]: structure, fuel at its
    fuel fraction, engines and point masses (the plunge mode's generalised
    mass, p M p)."""
    st = build_structure(ac, "flight")
    R, names = rigid_body_modes(st)
    if "plunge" in names:
        p = R[:, names.index("plunge")]
    else:                                  # a clamped aircraft: every node up by 1 m
        up = np.zeros(6 * st.n_nodes)
        up[1::6] = 1.0
        p = up[st.full_index]
    return float(p @ (st.M @ p))


def gust_speed_vb(ac: Aircraft, speeds: DesignSpeeds, altitude: float, mass: float) -> float:
    """V_B of CS 25.335(d) at an altitude and mass [m/s EAS] (see the module notes).

    Parameters
    ----------
    ac : Aircraft
    speeds : DesignSpeeds
        ``CL_max`` must be given.
    altitude : float
        ISA pressure altitude [m], 0 .. 18288.
    mass : float
        Mass of the mass state [kg] (half aircraft, with the half wing).
    """
    if speeds.CL_max is None:
        raise ValueError("speeds.CL_max: missing (allowed: a number 0.1 .. 5, needed for V_B "
                         "from CS 25.335(d) when speeds.V_B is not given)")
    rho, a_inf = isa(altitude)
    w = ac.wing
    S = float(w.chord.integral(0.0, 1.0, n=401)) * w.semi_span       # gross half planform
    c_bar = S / w.semi_span
    V_C = _limited(speeds.V_C, speeds.M_C, altitude)
    mach = V_C * math.sqrt(RHO0 / rho) / a_inf
    a = wing_lift_slope(w, mach)
    W = mass * ac.gravity
    WS = W / S
    V_S1 = math.sqrt(2.0 * W / (RHO0 * S * speeds.CL_max))
    mu = 2.0 * WS / (rho * c_bar * a * ac.gravity)
    K_g = 0.88 * mu / (5.3 + mu)
    U_ref = float(inputs.cs25_reference_gust_velocity(altitude))
    V_B = V_S1 * math.sqrt(1.0 + K_g * RHO0 * U_ref * V_C * a / (2.0 * WS))
    return float(min(V_B, V_C))


def design_speed_eas(ac: Aircraft, which: str, altitude: float,
                     mass: float | None = None) -> float:
    """The design speed ``which`` (``VB``, ``VC``, ``VD``) at an altitude [m/s EAS].

    Parameters
    ----------
    ac : Aircraft
        With a ``[speeds]`` table.
    which : {"VB", "VC", "VD"}
    altitude : float
        ISA pressure altitude [m].
    mass : float, optional
        The mass state's mass [kg]: needed for V_B from CS 25.335(d).

    Raises
    ------
    ValueError
        No ``[speeds]`` table, an unknown name, or V_B to compute without
        ``CL_max`` or a mass.
    """
    sp = ac.speeds
    if sp is None:
        raise ValueError(f"speeds: the aircraft {ac.name!r} has no [speeds] table (allowed: "
                         "V_C, V_D [m/s EAS], M_C, M_D, V_B or CL_max), needed for "
                         f"{which!r}")
    if which == "VC":
        return _limited(sp.V_C, sp.M_C, altitude)
    if which == "VD":
        return _limited(sp.V_D, sp.M_D, altitude)
    if which == "VB":
        if sp.V_B is not None:
            return float(min(sp.V_B, _limited(sp.V_C, sp.M_C, altitude)))
        if mass is None:
            raise ValueError("V_B from CS 25.335(d) needs the mass of the mass state")
        return gust_speed_vb(ac, sp, altitude, mass)
    raise ValueError(f"speed: {which!r} is not allowed (allowed: {', '.join(SPEED_NAMES)})")


def dive_speed_tas(ac: Aircraft, rho: float) -> float:
    """V_D as a true airspeed [m/s] at the ISA altitude of the density
    ``rho`` [kg/m³]: V_D(h) of :func:`design_speed_eas` (limited by M_D at
    that altitude) times √(ρ₀/ρ).  The flutter margin of CS 25.629(b)(1),
    1.15 V_D at constant altitude, is a true airspeed at the scan's density.

    Raises
    ------
    ValueError
        No ``[speeds]`` table, or ``rho`` outside the ISA's range.
    """
    h = isa_altitude_of_density(rho)
    return design_speed_eas(ac, "VD", h) * math.sqrt(RHO0 / float(rho))


def reference_gust_factor(V_eas: float, V_C: float, V_D: float) -> float:
    """The factor on U_ref and U_σ,ref at ``V_eas`` [1]: 1 up to V_C, 1/2 at
    V_D, linear between (CS 25.341(a)(5), (b)(3)); speeds [m/s EAS]."""
    if V_eas <= V_C:
        return 1.0
    if V_eas >= V_D:
        return 0.5
    return float(1.0 - 0.5 * (V_eas - V_C) / (V_D - V_C))
