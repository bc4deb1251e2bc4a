"""What the study harnesses share: the aircraft of a study, the FMU
parameters of a case, mount files and the files a study writes.

The mount policy (which mount a study runs) is :mod:`harness.mounts`.

Files
-----
:func:`write_json` (numpy scalars and arrays, paths converted) and
:func:`write_csv` (header with units, floats to 8 significant digits) write
every study's JSON and CSV files.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from epw_mmae import load_aircraft, with_overrides
from epw_mmae.aircraft import Aircraft
from epw_mmae.engines import EngineInputs

from . import fmu_run
from .mount_file import _jsonable as json_default

__all__ = [
    "TUNING_RHO",
    "TUNING_V",
    "aircraft_key",
    "case_parameters",
    "json_default",
    "mount_from_json",
    "mount_from_start_values",
    "mount_to_json",
    "prepare_aircraft",
    "run_fmu_case",
    "tuned_mount_file",
    "write_csv",
    "write_json",
]

#: the tuning case of the ``tune`` study (the paper's): airspeed [m/s], density [kg/m^3]
TUNING_V = 100.0
TUNING_RHO = 1.225


# --------------------------------------------------------------------------
# the aircraft of a study
# --------------------------------------------------------------------------

def prepare_aircraft(aircraft=None, fuel_fraction: float | None = 0.0, l_bar: float | None = None,
                     l_bar_engines: Sequence[str] = ("outer",)) -> Aircraft:
    """The aircraft of a study point.

    Parameters
    ----------
    aircraft : path, optional
        Aircraft file (default: the built-in example).
    fuel_fraction : float or None
        Wing fuel fraction [1]; 0 = no fuel (the paper's cases); None keeps
        the file's value.
    l_bar : float, optional
        l̄ = l_x1 / l_x2 [1] of the engines ``l_bar_engines``: l_x1 is set to
        l̄ · l_x2, the forward offset l_x2 is kept.
    """
    ac = load_aircraft(aircraft or None)
    engines = None
    if l_bar is not None:
        if not (math.isfinite(l_bar) and l_bar >= 0.0):
            raise ValueError(f"l_bar: {l_bar!r} (allowed: finite, >= 0)")
        engines = {e: {"l_x1": float(l_bar) * ac.engine(e).l_x2, "l_x2": ac.engine(e).l_x2}
                   for e in l_bar_engines}
    return with_overrides(ac, fuel_fraction=fuel_fraction, engines=engines)


def aircraft_key(aircraft) -> str:
    """How result and mount files name the aircraft file: its absolute path,
    "" for the built-in example."""
    return str(Path(aircraft).resolve()) if aircraft else ""


def case_parameters(ac: Aircraft, aircraft, V: float, rho: float, on_ground: bool,
                    a_inf: float | None = None) -> dict:
    """FMU start values of a study case: the aircraft's (see
    :func:`harness.fmu_run.fmu_parameters`) with airspeed ``V`` [m/s],
    density ``rho`` [kg/m^3], ``on_ground`` and, when given, the speed of
    sound ``a_inf`` [m/s] (else the FMU's default, ISA sea level)."""
    p = {**fmu_run.fmu_parameters(ac, aircraft or None), "V": float(V), "rho": float(rho),
         "on_ground": bool(on_ground)}
    if a_inf is not None:
        p["a_inf"] = float(a_inf)
    return p


def run_fmu_case(case: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """One FMU run for :func:`harness.fmu_run.run_parallel`: ``case`` holds the
    keyword arguments of :func:`harness.fmu_run.simulate` (``stop_time``,
    ``step``, ``outputs``, ``inputs``, ``parameters``, ``mount``, ``fmu``).
    Returns ``time`` [s] and each output as plain arrays."""
    kw = {k: case[k] for k in ("stop_time", "step", "outputs", "inputs", "parameters", "mount",
                               "fmu") if k in case}
    res = fmu_run.simulate(**kw)
    out = {"time": np.asarray(res["time"], float)}
    for o in case["outputs"]:
        out[o] = np.asarray(res[o], float)
    return out


# --------------------------------------------------------------------------
# mounts
# --------------------------------------------------------------------------

def mount_to_json(mount: Mapping[str, EngineInputs]) -> dict:
    """Engine inputs as plain JSON: engine -> {b_d, d_d, H_p} (the FMU's units,
    :func:`harness.fmu_run.mount_units`; H_p [N m s])."""
    return {e: {"b_d": [float(v) for v in m.b_d], "d_d": [float(v) for v in m.d_d],
                "H_p": float(m.H_p)} for e, m in sorted(mount.items())}


def mount_from_json(d: Mapping) -> dict[str, EngineInputs]:
    """Inverse of :func:`mount_to_json`."""
    return {e: EngineInputs(tuple(float(x) for x in v["b_d"]),
                            tuple(float(x) for x in v["d_d"]), float(v["H_p"]))
            for e, v in d.items()}


def mount_from_start_values(sv: Mapping[str, float]) -> dict[str, EngineInputs]:
    """Engine inputs from the FMU's mount start values (``outer.b_d1`` ..
    ``outer.H_p``, as :func:`harness.fmu_run.mount_start_values` gives them)."""
    engines = sorted({k.rpartition(".")[0] for k in sv})
    return {e: EngineInputs(tuple(sv[f"{e}.b_d{k}"] for k in range(1, 7)),
                            tuple(sv[f"{e}.d_d{k}"] for k in range(1, 7)), sv[f"{e}.H_p"])
            for e in engines}


def tuned_mount_file(tuned_dir, scheme: str) -> Path:
    """Where :func:`harness.studies.tune.tune` writes the tuned mount of ``scheme``."""
    return Path(tuned_dir) / f"tuned_{scheme}.json"


# --------------------------------------------------------------------------
# files
# --------------------------------------------------------------------------

def write_json(path, data: Mapping) -> Path:
    """``data`` as indented JSON (numpy scalars and arrays, paths converted)."""
    Path(path).write_text(json.dumps(data, indent=1, default=json_default) + "\n",
                          encoding="utf-8")
    return Path(path)


def write_csv(path, header: Sequence[str], rows: Iterable[Iterable]) -> Path:
    """A CSV file: the header (each column naming its unit), then the rows;
    floats to 8 significant digits, other values as they are."""
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for r in rows:
            w.writerow([f"{v:.8g}" if isinstance(v, (float, np.floating)) else v for v in r])
    return Path(path)
