"""Allowed ranges of the model's run-time quantities, in one place.

The aircraft file, the FMU inputs and parameters and the harness all check
against these numbers, so that an allowed value always gives finite,
meaningful numerics and the error messages agree everywhere.

The bounds are generous physical limits, not design values: they keep the
state space finite and its matrix exponential well scaled (checked in
``tests/test_limits.py``: the example at every bound is finite and its
discretisation has no eigenvalue above 1 + 1e-5).  SI units.
"""

from __future__ import annotations

__all__ = [
    "AIRCRAFT_FILE_MAX_BYTES",
    "A_INF_DEFAULT",
    "A_INF_MAX",
    "A_INF_MIN",
    "B_D_MAX",
    "CAMPAIGN_FILE_MAX_BYTES",
    "D_D_MAX",
    "GUST_MAX",
    "H_P_MAX",
    "JSON_MAX_DEPTH",
    "MACH_MAX",
    "MACH_WARN",
    "MOUNT_FILE_MAX_BYTES",
    "N_MODES_MAX",
    "RHO_MAX",
    "RUNWAY_MAX",
    "TOML_MAX_DEPTH",
    "V_MAX",
    "V_MIN_FLIGHT",
    "check_mach",
    "mach_warning",
]

#: [m/s] default speed of sound a_inf: ISA sea level, a₀ = √(γ R T₀) = 340.294
#: (:func:`epw_mmae.atmosphere.isa_speed_of_sound`), to the issue's 340.29
A_INF_DEFAULT = 340.29
#: [m/s] allowed speed of sound: A_INF_MIN <= a_inf <= A_INF_MAX (ISA from 0 to
#: 20 km spans 295.07 .. 340.29; the range leaves room for hot and cold days)
A_INF_MIN = 250.0
A_INF_MAX = 400.0
#: Mach number M = V / a_inf at and above which the model refuses a flight
#: condition (strip theory with the Prandtl-Glauert factor √(1 − M²) has no
#: meaning near M = 1)
MACH_MAX = 0.95
#: Mach number above which the FMUs warn (once, at initialisation): the lift
#: slopes' compressibility correction is a linear-theory estimate there
MACH_WARN = 0.8
#: [m/s] lowest airspeed in flight.  Far below any stall speed; it bounds the
#: gust-penetration delay (distance from the nose / V) and with it the input
#: history the stepper keeps.  On the ground V may be 0.
V_MIN_FLIGHT = 10.0
#: [m/s] airspeed or ground speed: V < V_MAX (the variable's range; in flight
#: the Mach limit V / a_inf < MACH_MAX is the one that binds)
V_MAX = 340.3
#: [kg/m3] air density, 0 <= rho <= RHO_MAX (sea level is 1.225)
RHO_MAX = 2.0
#: [N/m and N m/rad] bond stiffness b_d1..6: 0 <= b_d <= B_D_MAX (about 2000 times a
#: production mount's 5e8; a rigid bond needs no more)
B_D_MAX = 1.0e12
#: [N s/m and N m s/rad] bond damping d_d1..6: 0 <= d_d <= D_D_MAX
D_D_MAX = 1.0e10
#: [N m s] rotors' kinetic moment: |H_p| <= H_P_MAX (about 100 times a D-18T's)
H_P_MAX = 1.0e7
#: [m/s] vertical gust velocity: |w_y| <= GUST_MAX (design gusts are below 30)
GUST_MAX = 100.0
#: [m] runway elevation under a gear: |h| <= RUNWAY_MAX
RUNWAY_MAX = 10.0
#: elastic base modes retained: 1 .. N_MODES_MAX
N_MODES_MAX = 500
#: [bytes] largest aircraft file read (the example is about 20 kB)
AIRCRAFT_FILE_MAX_BYTES = 1_000_000
#: deepest nesting of tables and arrays accepted in an aircraft file
TOML_MAX_DEPTH = 8
#: [bytes] largest mount file read (one is about 2 kB)
MOUNT_FILE_MAX_BYTES = 1_000_000
#: [bytes] largest campaign file read (the default campaign is about 5 kB)
CAMPAIGN_FILE_MAX_BYTES = 1_000_000
#: deepest nesting of objects and arrays accepted in a JSON data file (a
#: mount file is 3 deep: header, meta, engines, then b and d)
JSON_MAX_DEPTH = 8


def _finite_number(x) -> bool:
    import math

    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def check_mach(V: float, a_inf: float) -> list[str]:
    """Problems with the speed of sound ``a_inf`` [m/s] and the Mach number
    V / a_inf of the airspeed ``V`` [m/s] (one line each; empty: sound)."""
    if not (_finite_number(a_inf) and A_INF_MIN <= a_inf <= A_INF_MAX):
        return [(f"a_inf: {a_inf!r} is out of range (allowed: {A_INF_MIN:g} <= a_inf <= "
                f"{A_INF_MAX:g} m/s)")]
    if not _finite_number(V):
        return []                       # V's own check reports it
    M = V / a_inf
    if M >= MACH_MAX:
        return [(f"Mach number M = V / a_inf = {V:g} / {a_inf:g} = {M:.4g} (allowed: M < "
                f"{MACH_MAX:g}: strip theory with the Prandtl-Glauert correction has no "
                "meaning there)")]
    return []


def mach_warning(V: float, a_inf: float) -> str | None:
    """The warning for a Mach number above :data:`MACH_WARN` (None below)."""
    M = float(V) / float(a_inf)
    if M <= MACH_WARN:
        return None
    return (f"Mach number M = V / a_inf = {V:g} / {a_inf:g} = {M:.4g} is above {MACH_WARN:g}: "
            "the lift slopes' Prandtl-Glauert correction is a linear-theory estimate there "
            "(transonic effects not modelled)")


def check_flight_condition(case: str, V: float, rho: float,
                           v_min_flight: float = 0.0, subsonic: bool = True,
                           a_inf: float = A_INF_DEFAULT) -> list[str]:
    """Problems with a flight or taxi condition, one line each (empty: sound).

    Parameters
    ----------
    case : {"flight", "ground"}
    V : float
        Airspeed in flight, ground speed on the runway [m/s].
    rho : float
        Air density [kg/m3].
    v_min_flight : float
        Lowest airspeed allowed in flight [m/s]; V = 0 (in vacuo, no
        aerodynamic forces) is always allowed.  The model accepts any speed,
        the FMU asks for :data:`V_MIN_FLIGHT`.
    subsonic : bool
        V < :data:`V_MAX` and, in flight, M = V / a_inf < :data:`MACH_MAX`
        (where the Mach number enters the lift slopes); otherwise any finite
        V >= 0.
    a_inf : float
        Speed of sound [m/s], :data:`A_INF_MIN` .. :data:`A_INF_MAX`.
    """
    import math

    problems = []
    if case not in ("flight", "ground"):
        problems.append(f"case: {case!r} is not allowed (allowed: 'flight', 'ground')")
        return problems
    lo = v_min_flight if case == "flight" else 0.0
    hi = V_MAX if subsonic else math.inf
    number = isinstance(V, (int, float)) and not isinstance(V, bool) and math.isfinite(V)
    if not (number and (V == 0.0 or lo <= V) and 0.0 <= V < hi):
        where = "in flight" if case == "flight" else "on the ground"
        top = f" < {V_MAX:g} m/s" if subsonic else " m/s"
        allowed = (f"V = 0 (in vacuo) or {lo:g} <= V{top}" if lo > 0.0 else f"0 <= V{top}")
        problems.append(f"V: {V!r} is out of range (allowed: {allowed} {where}"
                        f"{', subsonic' if subsonic else ''})")
    if not (isinstance(rho, (int, float)) and not isinstance(rho, bool) and math.isfinite(rho) and 0.0 <= rho <= RHO_MAX):
        problems.append(f"rho: {rho!r} is out of range (allowed: 0 <= rho <= {RHO_MAX:g} kg/m3)")
    if subsonic and case == "flight":
        problems += check_mach(V, a_inf)
    elif not (_finite_number(a_inf) and A_INF_MIN <= a_inf <= A_INF_MAX):
        problems += check_mach(0.0, a_inf)
    return problems
