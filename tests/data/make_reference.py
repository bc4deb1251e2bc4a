"""Regenerate the FMU regression references in this folder.

    python tests/data/make_reference.py

Runs ``dist/EnginePylonWing.fmu`` (built first if missing or stale) through
fmpy for the two cases below and writes one CSV per case: a header line of
column names with units, then one row per communication point.  See
README.md beside this file.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))

from epw_mmae.inputs import one_minus_cosine_gust

STEP = 0.01  # [s]
OUTPUTS = ("outer.pylon_root.M_x", "outer.wing_section.M_x", "inner.pylon_root.M_x",
           "inner.wing_section.M_x", "wing_root.M_x", "outer.cm.a_y", "outer.q_d1",
           "outer.q_d5", "outer.F_d5")
UNITS = {"time": "s", "outer.cm.a_y": "m/s2", "outer.q_d1": "m", "outer.q_d5": "rad",
         "outer.F_d5": "N.m"}


def _unit(name: str) -> str:
    return UNITS.get(name, "N.m")


def gust_case():
    """V = 100 m/s, rho = 1.225, no fuel, original mount: a 1-cos vertical
    gust of 10 m/s and gradient 30 m met at the nose at t = 0.2 s; 4 s."""
    V, H, U = 100.0, 30.0, 10.0
    t = np.arange(0.0, 4.0 + STEP / 2, STEP / 4)
    w = one_minus_cosine_gust(V * (t - 0.2), H, U)
    return {"stop_time": 4.0, "inputs": {"gust.w_y": (t, w)},
                "parameters": {"V": V, "rho": 1.225, "on_ground": False}}


def taxi_case():
    """Taxi at 10 m/s, no fuel, original mount: a 1-cos bump 0.03 m high and
    5 m long under the nose gear at t = 0.5 s, under the main gear a
    wheelbase later; 6 s."""
    from epw_mmae import example_aircraft

    V, L, h0 = 10.0, 5.0, 0.03
    wb = example_aircraft().wheelbase
    t = np.arange(0.0, 6.0 + STEP / 2, STEP / 4)

    def bump(x):
        return np.where((x >= 0) & (x <= L), 0.5 * h0 * (1 - np.cos(2 * np.pi * x / L)), 0.0)

    return {"stop_time": 6.0,
                "inputs": {"runway.h_nose": (t, bump(V * (t - 0.5))),
                        "runway.h_main": (t, bump(V * (t - 0.5) - wb))},
                "parameters": {"V": V, "rho": 1.225, "on_ground": True}}


CASES = {"reference_gust.csv": gust_case, "reference_taxi.csv": taxi_case}


def run(case: dict, fmu=None) -> np.ndarray:
    from harness.fmu_run import simulate

    return simulate(case["stop_time"], STEP, OUTPUTS, inputs=case["inputs"],
                    parameters=case["parameters"], fmu=fmu)


def header() -> str:
    cols = ("time",) + OUTPUTS
    return ",".join(f"{c} [{_unit(c)}]" for c in cols)


def main() -> int:
    for name, make in CASES.items():
        res = run(make())
        data = np.column_stack([res[c] for c in ("time",) + OUTPUTS])
        np.savetxt(HERE / name, data, delimiter=",", header=header(), comments="", fmt="%.12e")
        print(f"wrote {HERE / name}: {data.shape[0]} rows")
    return 0


if __name__ == "__main__":
    sys.exit(main())
