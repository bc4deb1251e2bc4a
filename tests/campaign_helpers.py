"""A small campaign file for the campaign tests (a few seconds of work)."""

from __future__ import annotations

from pathlib import Path

TINY = """
[campaign]
name = "tiny test campaign"
potato_pairs = [["M_x", "M_z"], ["M_x", "F_y"]]
n_critical = 5

[aircraft_masses]
MTOW = 392000.0
MLW = 330000.0
MZFW = 300000.0
Z_mo = 12000.0

[[flight_points]]
name = "SL"
altitude = 0.0
V = 120.0
speed = "EAS"
fuel_fractions = [0.0]

[[flight_points]]
name = "FL200"
altitude = 6096.0
V = 130.0
speed = "EAS"
fuel_fractions = [0.0]

[gust]
gradients = {gradients}
directions = ["up", "down"]
step = 0.01
record_after = {record_after}

[turbulence]
f_max = 15.0
n_f = 1500

[taxi]
runways = ["C"]
speeds = [10.0]
fuel_fractions = [0.0]
n_f = 1000

[[mounts]]
name = "original"
scheme = "original"

{extra_mounts}

[fmu_check]
n_cases = {fmu_cases}
"""

FIG1 = """
[[mounts]]
name = "fig1"
scheme = "fig1"
b = 2.0e6
d = 5.0e4
"""


def tiny_campaign(folder: Path, *, gradients=(20.0, 60.0), record_after: float = 1.0,
                  two_mounts: bool = True, fmu_cases: int = 0, name: str = "tiny.toml") -> Path:
    """Write the tiny campaign into ``folder``; its path."""
    text = TINY.format(gradients="[" + ", ".join(f"{g!r}" for g in gradients) + "]",
                       record_after=record_after, extra_mounts=FIG1 if two_mounts else "",
                       fmu_cases=fmu_cases)
    p = Path(folder) / name
    p.write_text(text, encoding="utf-8")
    return p


def n_tiny_cases(n_gradients: int = 2, n_mounts: int = 2) -> int:
    """Cases of :func:`tiny_campaign`: 2 flight points x (gradients x 2 directions
    + 1 turbulence) + 1 taxi, each per mount."""
    return n_mounts * (2 * (2 * n_gradients + 1) + 1)
