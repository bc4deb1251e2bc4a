"""The ISA standard atmosphere (ICAO Doc 7488), 0 .. 20 km: density,
temperature, speed of sound.

Troposphere (h <= 11 km): T = T₀ − λh, ρ = ρ₀ (T/T₀)^(g₀/(λR) − 1);
isothermal above (T₁₁ = 216.65 K, ρ = ρ₁₁ exp(−g₀ (h − 11 km)/(R T₁₁)));
speed of sound a = √(γ R T).  Constants: T₀ = 288.15 K, λ = 0.0065 K/m,
ρ₀ = 1.225 kg/m³, R = 287.05287 J/(kg K), g₀ = 9.80665 m/s², γ = 1.4
(standard textbook values [L]; ``physics-data.md`` has no ISA table, the
tests compare with the tabulated ICAO values at 0, 5, 11 and 15 km).
h is the geopotential altitude [m].  Pure functions, no I/O.
"""

from __future__ import annotations

import math

__all__ = [
    "ALT_MAX",
    "G0",
    "GAMMA",
    "H_TROPOPAUSE",
    "LAPSE",
    "RHO0",
    "R_AIR",
    "T0",
    "isa",
    "isa_altitude_of_density",
    "isa_density",
    "isa_speed_of_sound",
    "isa_temperature",
]

RHO0 = 1.225          # [kg/m3] sea level
T0 = 288.15           # [K] sea level
LAPSE = 0.0065        # [K/m] troposphere
R_AIR = 287.05287     # [J/(kg K)]
G0 = 9.80665          # [m/s2]
GAMMA = 1.4           # [1] ratio of specific heats of air
H_TROPOPAUSE = 11000.0  # [m]
#: [m] highest altitude these functions accept
ALT_MAX = 20000.0


def _altitude(altitude_m: float, what: str) -> float:
    h = float(altitude_m)
    if not (math.isfinite(h) and 0.0 <= h <= ALT_MAX):
        raise ValueError(f"{what}: altitude {altitude_m!r} m (allowed: 0 .. {ALT_MAX:g} m)")
    return h


def isa_temperature(altitude_m: float) -> float:
    """ISA temperature [K] at ``altitude_m`` [m] (0 .. 20 000)."""
    h = _altitude(altitude_m, "isa_temperature")
    return T0 - LAPSE * min(h, H_TROPOPAUSE)


def isa_density(altitude_m: float) -> float:
    """ISA air density [kg/m³] at ``altitude_m`` [m], 0 <= h <= 20 000
    (troposphere formula to 11 km, isothermal above)."""
    h = _altitude(altitude_m, "isa_density")
    expo = G0 / (LAPSE * R_AIR) - 1.0
    if h <= H_TROPOPAUSE:
        return RHO0 * ((T0 - LAPSE * h) / T0) ** expo
    T11 = T0 - LAPSE * H_TROPOPAUSE
    rho11 = RHO0 * (T11 / T0) ** expo
    return rho11 * math.exp(-G0 * (h - H_TROPOPAUSE) / (R_AIR * T11))


def isa_altitude_of_density(rho: float) -> float:
    """The ISA altitude [m] of the air density ``rho`` [kg/m³]: the inverse of
    :func:`isa_density` in closed form (sea level for ρ₀ exactly), between
    the densities of 0 and :data:`ALT_MAX` m.

    Raises
    ------
    ValueError
        ``rho`` not finite or outside [ρ(ALT_MAX), ρ₀].
    """
    r = float(rho)
    lo = isa_density(ALT_MAX)
    if not (math.isfinite(r) and lo <= r <= RHO0):
        raise ValueError(f"isa_altitude_of_density: rho {rho!r} kg/m3 (allowed: {lo:.6g} .. "
                         f"{RHO0:g} kg/m3, the ISA from {ALT_MAX:g} m to sea level)")
    expo = G0 / (LAPSE * R_AIR) - 1.0
    T11 = T0 - LAPSE * H_TROPOPAUSE
    rho11 = RHO0 * (T11 / T0) ** expo
    if r >= rho11:
        return T0 / LAPSE * (1.0 - (r / RHO0) ** (1.0 / expo))
    return H_TROPOPAUSE - R_AIR * T11 / G0 * math.log(r / rho11)


def isa_speed_of_sound(altitude_m: float) -> float:
    """ISA speed of sound a = √(γ R T) [m/s] at ``altitude_m`` [m]
    (340.294 m/s at sea level, 295.070 m/s from 11 km up)."""
    _altitude(altitude_m, "isa_speed_of_sound")
    return math.sqrt(GAMMA * R_AIR * isa_temperature(altitude_m))


def isa(altitude_m: float) -> tuple[float, float]:
    """(ρ [kg/m³], a [m/s]) at ``altitude_m`` [m]: what a flight condition needs."""
    return isa_density(altitude_m), isa_speed_of_sound(altitude_m)
