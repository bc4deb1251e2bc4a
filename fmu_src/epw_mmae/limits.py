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
    "B_D_MAX",
    "CAMPAIGN_FILE_MAX_BYTES",
    "D_D_MAX",
    "GUST_MAX",
    "H_P_MAX",
    "JSON_MAX_DEPTH",
    "MOUNT_FILE_MAX_BYTES",
    "N_MODES_MAX",
    "RHO_MAX",
    "RUNWAY_MAX",
    "SPEED_OF_SOUND",
    "TOML_MAX_DEPTH",
    "V_MAX",
    "V_MIN_FLIGHT",
]

#: [m/s] sea level ISA; the model is subsonic (Mach of the lift slope < 1)
SPEED_OF_SOUND = 340.3
#: [m/s] lowest airspeed in flight.  Far below any stall speed; it bounds the
#: gust-penetration delay (distance from the nose / V) and with it the input
#: history the stepper keeps.  On the ground V may be 0.
V_MIN_FLIGHT = 10.0
#: [m/s] airspeed or ground speed: V < V_MAX (subsonic)
V_MAX = SPEED_OF_SOUND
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


def check_flight_condition(case: str, V: float, rho: float,
                           v_min_flight: float = 0.0, subsonic: bool = True) -> list[str]:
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
        V < :data:`V_MAX` (where the Mach number enters the lift slopes);
        otherwise any finite V >= 0.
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
    return problems
