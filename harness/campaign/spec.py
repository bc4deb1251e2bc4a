"""Load-case campaigns, part 1: the campaign file, validated, and its cases.

A campaign file is TOML (read with :mod:`tomllib`, never evaluated) that
describes the certification matrix of a loads campaign: flight points ×
fuel states × CS-25.341(a) discrete gusts (gradients, up and down) ×
CS-25.341(b) continuous turbulence, taxi on runway classes, each for every
mount variant.  :func:`load_campaign` checks *every* key and collects every
problem into one :class:`CampaignError` that names the key, the value and
what is allowed (as :func:`epw_mmae.load_aircraft` does for the aircraft
file); :func:`expand_cases` turns a valid campaign into a list of
:class:`Case` objects, each a plain JSON-able definition with a stable
identity (:func:`case_id`, a SHA-256 of its canonical JSON: an edited
campaign recomputes only the cases whose definition changed).

Atmosphere and speeds (SI throughout)
-------------------------------------
ISA (:mod:`epw_mmae.atmosphere`, the model's own): density and speed of
sound from the altitude, troposphere ρ = ρ₀ (T/T₀)^(g₀/(λR) − 1),
T = T₀ − λh up to 11 km, isothermal above; a = √(γ R T).  A flight point's
speed is given as EAS or TAS; V_TAS = V_EAS √(ρ₀/ρ).  The model runs on TAS,
the true density and the speed of sound of the altitude (M = V_TAS / a).

CS-25 data (physics-data sections 3 and 4)
------------------------------------------
U_ref (EAS) 17.07 m/s at sea level, linear to 13.41 m/s at 4572 m, then to
6.36 m/s at 18288 m (half at V_D); U_ds = U_ref F_g (H/107 m)^(1/6),
H = 9..107 m; the gust velocity the model gets is U_ds in TAS,
U_ds √(ρ₀/ρ) (the aerodynamic force goes with ρ V w = ρ₀ V_EAS w_EAS).
U_σ,ref (TAS) 27.43 m/s at sea level, linear to 24.08 m/s at 7315 m, then
constant (half at V_D); U_σ = U_σ,ref F_g; von Kármán scale L = 762 m.
F_g from Z_mo, MLW/MTOW, MZFW/MTOW, rising linearly to 1 at Z_mo
(:func:`epw_mmae.inputs.flight_profile_alleviation`).
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from epw_mmae import inputs as epw_inputs
from epw_mmae import limits
from epw_mmae.aircraft import AircraftError, example_path, parse_aircraft
from epw_mmae.atmosphere import RHO0, isa_density, isa_speed_of_sound
from epw_mmae.datafile import InputError, file_failer, parse_toml, read_text
from epw_mmae.engines import EngineInputs, preset_inputs

from ..mount_file import MountFileError, read_mount_file
from ..toolkit import mount_from_json, mount_to_json

__all__ = [
    "CASE_FORMAT",
    "COMPONENTS",
    "COMPONENT_UNITS",
    "AircraftMasses",
    "Campaign",
    "CampaignError",
    "Case",
    "FlightPoint",
    "FmuCheckSpec",
    "GustSpec",
    "MountVariant",
    "TaxiSpec",
    "TurbulenceSpec",
    "canonical_json",
    "case_id",
    "default_campaign_path",
    "eas_from_tas",
    "expand_cases",
    "gust_step",
    "isa_density",
    "isa_speed_of_sound",
    "load_campaign",
    "mount_from_json",
    "mount_to_json",
    "parse_campaign",
    "section_names",
    "tas_from_eas",
]

#: version of the case definition and result layout; part of every case's identity
CASE_FORMAT = 2
#: the six section-load components, in the order of the stored vectors
COMPONENTS = ("F_x", "F_y", "F_z", "M_x", "M_y", "M_z")
COMPONENT_UNITS = {"F_x": "N", "F_y": "N", "F_z": "N", "M_x": "N.m", "M_y": "N.m", "M_z": "N.m"}
#: largest campaign file read [bytes] (``epw_mmae.limits``) and largest number of cases expanded
CAMPAIGN_FILE_MAX_BYTES = limits.CAMPAIGN_FILE_MAX_BYTES
MAX_CASES = 1_000_000

# ISA (ICAO Doc 7488): the model's atmosphere (epw_mmae.atmosphere), re-exported here
ALT_MAX = 18288.0     # [m] top of the CS-25.341(a)(5) gust table (60,000 ft)

_DEFAULT_PAIRS = (("M_x", "M_z"), ("M_x", "F_y"))


class CampaignError(InputError):
    """Every problem found in a campaign file, raised together.

    Attributes
    ----------
    problems : list of str
        One line per problem, each naming the key, its value and what is allowed.
    source : str
        The campaign file, in words.
    """

    def __init__(self, problems: Iterable[str], source: str = "campaign"):
        super().__init__(problems, source)


# --------------------------------------------------------------------------
# atmosphere
# --------------------------------------------------------------------------

#: every discrete gust is resolved by at least this many steps (issue 22, item 3)
MIN_STEPS_PER_GUST = 40


def gust_step(step_max: float, H: float, V_tas: float) -> float:
    """The time step [s] of a gust of gradient ``H`` [m] at ``V_tas`` [m/s]:
    ``step_max`` unless the gust (2H/V long) would get fewer than
    :data:`MIN_STEPS_PER_GUST` steps, then exactly that many
    (2H / (V MIN_STEPS_PER_GUST))."""
    duration = 2.0 * float(H) / float(V_tas)
    return float(min(float(step_max), duration / MIN_STEPS_PER_GUST))


def tas_from_eas(V_eas: float, rho: float) -> float:
    """True airspeed [m/s] of the equivalent airspeed ``V_eas`` [m/s] at density ``rho``."""
    return float(V_eas) * math.sqrt(RHO0 / float(rho))


def eas_from_tas(V_tas: float, rho: float) -> float:
    """Equivalent airspeed [m/s] of the true airspeed ``V_tas`` [m/s] at density ``rho``."""
    return float(V_tas) * math.sqrt(float(rho) / RHO0)


# --------------------------------------------------------------------------
# the campaign, as validated dataclasses
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class AircraftMasses:
    """Masses and ceiling for the flight-profile alleviation factor F_g.

    Attributes
    ----------
    MTOW, MLW, MZFW : float
        Maximum take-off, landing and zero-fuel mass [kg].
    Z_mo : float
        Maximum operating altitude [m].
    """

    MTOW: float
    MLW: float
    MZFW: float
    Z_mo: float

    def F_g(self, altitude_m: float) -> float:
        """F_g [1] at ``altitude_m`` [m] (CS-25.341(a)(6))."""
        return float(epw_inputs.flight_profile_alleviation(
            self.Z_mo, self.MLW, self.MTOW, self.MZFW, altitude_m=altitude_m))


@dataclass(frozen=True)
class FlightPoint:
    """One flight point.

    Attributes
    ----------
    name : str
    altitude : float
        [m], ISA density from it.
    V_EAS, V_TAS : float
        Equivalent and true airspeed [m/s].
    rho : float
        ISA density [kg/m³].
    a : float
        ISA speed of sound [m/s]; the Mach number is ``V_TAS / a``.
    fuel_fractions : tuple of float
        Wing fuel states [1] run at this point.
    at_VD : bool
        The point is at V_D: U_ref and U_σ,ref halved (CS-25.341(a)(5)(ii), (b)(3)(ii)).
    """

    name: str
    altitude: float
    V_EAS: float
    V_TAS: float
    rho: float
    a: float
    fuel_fractions: tuple[float, ...]
    at_VD: bool = False

    @property
    def mach(self) -> float:
        """Mach number V_TAS / a [1]."""
        return self.V_TAS / self.a


@dataclass(frozen=True)
class GustSpec:
    """CS-25.341(a) discrete gusts.

    Attributes
    ----------
    enabled : bool
    gradients : tuple of float
        Gust gradients H [m], 9 .. 107.
    directions : tuple of str
        ``up`` and/or ``down``.
    step : float
        Largest time step [s] (the input is held over each step, sampled at its
        midpoint); a gust shorter than MIN_STEPS_PER_GUST steps gets a step
        of its duration / MIN_STEPS_PER_GUST (:func:`gust_step`).
    t0 : float
        Time the gust reaches the nose [s].
    record_after : float
        Record after the gust has left the last aerodynamic strip [s].
    """

    enabled: bool
    gradients: tuple[float, ...]
    directions: tuple[str, ...]
    step: float
    t0: float
    record_after: float


@dataclass(frozen=True)
class TurbulenceSpec:
    """CS-25.341(b) continuous turbulence (frequency domain).

    Attributes
    ----------
    enabled : bool
    scale : float
        Von Kármán scale L [m].
    f_max : float
        Top of the frequency grid [Hz].
    n_f : int
        Points of the uniform grid f_max/n_f .. f_max.
    """

    enabled: bool
    scale: float
    f_max: float
    n_f: int


@dataclass(frozen=True)
class TaxiSpec:
    """Taxi on rough runways (frequency domain, power-law roughness).

    Attributes
    ----------
    enabled : bool
    runways : tuple of (str, float)
        (label, Houbolt coefficient A [m]) per runway.
    speeds : tuple of float
        Ground speeds [m/s].
    fuel_fractions : tuple of float
    f_min, f_max : float
        Band of the roughness [Hz] (the Houbolt PSD diverges at 0).
    n_f : int
        Grid points.
    k_sigma : float
        Design value = ± k_sigma × RMS [1] (an engineering choice of the
        campaign; CS-25.491 gives no statistical factor).
    """

    enabled: bool
    runways: tuple[tuple[str, float], ...]
    speeds: tuple[float, ...]
    fuel_fractions: tuple[float, ...]
    f_min: float
    f_max: float
    n_f: int
    k_sigma: float


@dataclass(frozen=True)
class MountVariant:
    """A mount variant: the engine inputs of every engine and where they come from.

    Attributes
    ----------
    name : str
    mount : dict of str -> EngineInputs
    source : str
        Sentence: scheme defaults, a tuned file, explicit b and d.
    """

    name: str
    mount: Mapping[str, EngineInputs]
    source: str


@dataclass(frozen=True)
class FmuCheckSpec:
    """Gust cases re-run through the FMU (fmpy) and compared with the model.

    Attributes
    ----------
    n_cases : int
        The gust cases that set the most envelope values, in that order (0: none).
    tolerance : float
        Largest max|y_FMU − y_model| / max|y_model| accepted per output [1].
    """

    n_cases: int
    tolerance: float


@dataclass(frozen=True)
class Campaign:
    """A validated campaign.

    Attributes
    ----------
    name : str
    source : str
        The file (or "built-in default"), with "(quick)" when reduced.
    aircraft_path : str
        Aircraft file ("" for the built-in example).
    aircraft_text : str
        Its content (the workers parse it; its hash is part of every case's identity).
    aircraft_sha256 : str
    engines : tuple of str
    stations : tuple of str
        Monitoring stations (sections), e.g. ``outer.pylon_root``.
    potato_pairs : tuple of (str, str)
        Component pairs of the potato plots, e.g. (M_x, M_z).
    n_critical : int
        Rows of the critical-case table.
    masses : AircraftMasses
    flight_points : tuple of FlightPoint
    gust, turbulence, taxi : GustSpec, TurbulenceSpec, TaxiSpec
    mounts : tuple of MountVariant
    fmu_check : FmuCheckSpec
    has_gear : bool
    """

    name: str
    source: str
    aircraft_path: str
    aircraft_text: str
    aircraft_sha256: str
    engines: tuple[str, ...]
    stations: tuple[str, ...]
    potato_pairs: tuple[tuple[str, str], ...]
    n_critical: int
    masses: AircraftMasses
    flight_points: tuple[FlightPoint, ...]
    gust: GustSpec
    turbulence: TurbulenceSpec
    taxi: TaxiSpec
    mounts: tuple[MountVariant, ...]
    fmu_check: FmuCheckSpec
    has_gear: bool = True
    notes: str = ""

    @property
    def outputs(self) -> tuple[str, ...]:
        """Model outputs of every case: the six components of every station."""
        return tuple(f"{s}.{c}" for s in self.stations for c in COMPONENTS)


@dataclass(frozen=True)
class Case:
    """One load case: a plain definition and its identity.

    Attributes
    ----------
    id : str
        16 hex digits of the SHA-256 of the canonical JSON of ``definition``.
    definition : dict
        JSON-able: type (gust, turbulence, taxi), every physical and numerical
        setting, the mount values and the aircraft hash.
    label : str
        Short human-readable description.
    """

    id: str
    definition: Mapping[str, Any]
    label: str

    @property
    def type(self) -> str:
        return str(self.definition["type"])

    @property
    def mount(self) -> str:
        return str(self.definition["mount"])


# --------------------------------------------------------------------------
# reading values with every problem collected
# --------------------------------------------------------------------------

def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _short(v: Any, limit: int = 60) -> str:
    """``repr(v)`` cut to about ``limit`` characters for a message."""
    r = repr(v)
    return r if len(r) <= limit else f"{r[:limit - 20]}... ({len(r)} characters)"


class _Reader:
    """Typed values out of nested tables, problems recorded by key path."""

    def __init__(self):
        self.problems: list[str] = []

    def add(self, msg: str) -> None:
        self.problems.append(msg)

    def unknown(self, d: Mapping, allowed: Iterable[str], path: str) -> None:
        """Unknown keys of ``d``; a ``note`` (free text) must be text."""
        allowed = sorted(set(allowed))
        for k in d:
            if k not in allowed:
                self.add(f"{path}{k}: unknown key (allowed: {', '.join(allowed)})")
            elif k == "note" and not isinstance(d[k], str):
                self.add(f"{path}{k}: {_short(d[k])} is not a string (a note is text)")

    def table(self, d: Mapping, key: str, path: str, required: bool = False) -> dict:
        if key not in d:
            if required:
                self.add(f"{path}{key}: missing (a table is required)")
            return {}
        v = d[key]
        if not isinstance(v, dict):
            self.add(f"{path}{key}: {v!r} is not a table")
            return {}
        return v

    def number(self, d: Mapping, key: str, path: str, *, default=None, lo=None, hi=None,
               lo_open=False, hi_open=False, unit: str = "") -> float:
        if key not in d:
            if default is None:
                self.add(f"{path}{key}: missing (a number is required)")
                return float("nan")
            return float(default)
        return self.check_number(d[key], f"{path}{key}", lo, hi, lo_open, hi_open, unit)

    def check_number(self, v, name, lo=None, hi=None, lo_open=False, hi_open=False,
                     unit: str = "") -> float:
        u = f" {unit}" if unit else ""
        if not _is_number(v) or not math.isfinite(float(v)):
            self.add(f"{name}: {v!r} is not a finite number{_allowed(lo, hi, lo_open, hi_open, u)}")
            return float("nan")
        v = float(v)
        bad = ((lo is not None and (v < lo or (lo_open and v == lo)))
               or (hi is not None and (v > hi or (hi_open and v == hi))))
        if bad:
            self.add(f"{name}: {v!r}{u} is out of range{_allowed(lo, hi, lo_open, hi_open, u)}")
        return v

    def integer(self, d: Mapping, key: str, path: str, *, default=None, lo=None,
                hi=None) -> int:
        if key not in d:
            if default is None:
                self.add(f"{path}{key}: missing (an integer is required)")
                return 0
            return int(default)
        v = d[key]
        if isinstance(v, bool) or not isinstance(v, int):
            self.add(f"{path}{key}: {v!r} is not an integer{_allowed(lo, hi, False, False, '')}")
            return 0
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            self.add(f"{path}{key}: {v!r} is out of range{_allowed(lo, hi, False, False, '')}")
        return int(v)

    def boolean(self, d: Mapping, key: str, path: str, default: bool) -> bool:
        if key not in d:
            return default
        v = d[key]
        if not isinstance(v, bool):
            self.add(f"{path}{key}: {v!r} is not a boolean (allowed: true, false)")
            return default
        return v

    def string(self, d: Mapping, key: str, path: str, *, default=None, choices=None) -> str:
        if key not in d:
            if default is None:
                self.add(f"{path}{key}: missing (a string is required)")
                return ""
            return default
        v = d[key]
        if not isinstance(v, str):
            self.add(f"{path}{key}: {v!r} is not a string")
            return default or ""
        if choices is not None and v not in choices:
            self.add(f"{path}{key}: {v!r} is not allowed (allowed: {', '.join(choices)})")
        return v

    def number_list(self, d: Mapping, key: str, path: str, *, default=None, lo=None, hi=None,
                    lo_open=False, hi_open=False, unit="", min_len: int = 1) -> tuple:
        if key not in d:
            if default is None:
                self.add(f"{path}{key}: missing (a list of numbers is required)")
                return ()
            return tuple(default)
        v = d[key]
        if not isinstance(v, list):
            self.add(f"{path}{key}: {v!r} is not a list of numbers")
            return ()
        if len(v) < min_len:
            self.add(f"{path}{key}: {v!r} has fewer than {min_len} entries")
        out = [self.check_number(x, f"{path}{key}[{i}]", lo, hi, lo_open, hi_open, unit)
               for i, x in enumerate(v)]
        if len({x for x in out if math.isfinite(x)}) < len([x for x in out if math.isfinite(x)]):
            self.add(f"{path}{key}: {v!r} has repeated values")
        return tuple(out)

    def string_list(self, d: Mapping, key: str, path: str, *, default=None, choices=None,
                    min_len: int = 1) -> tuple:
        if key not in d:
            if default is None:
                self.add(f"{path}{key}: missing (a list of strings is required)")
                return ()
            return tuple(default)
        v = d[key]
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            self.add(f"{path}{key}: {v!r} is not a list of strings")
            return ()
        if len(v) < min_len:
            self.add(f"{path}{key}: {v!r} has fewer than {min_len} entries")
        if choices is not None:
            for i, x in enumerate(v):
                if x not in choices:
                    self.add(f"{path}{key}[{i}]: {x!r} is not allowed (allowed: "
                             f"{', '.join(choices)})")
        if len(set(v)) < len(v):
            self.add(f"{path}{key}: {v!r} has repeated entries")
        return tuple(v)


def _allowed(lo, hi, lo_open, hi_open, u) -> str:
    if lo is None and hi is None:
        return ""
    parts = []
    if lo is not None:
        parts.append(f"{'>' if lo_open else '>='} {lo:g}{u}")
    if hi is not None:
        parts.append(f"{'<' if hi_open else '<='} {hi:g}{u}")
    return f" (allowed: {' and '.join(parts)})"


# --------------------------------------------------------------------------
# parsing
# --------------------------------------------------------------------------

_TOP = ("campaign", "aircraft_masses", "flight_points", "gust", "turbulence", "taxi", "mounts",
        "fmu_check", "quick")
_QUICK_KEYS = ("flight_points", "fuel_fractions", "gradients", "n_gradients", "directions",
               "mounts", "record_after", "taxi", "turbulence", "fmu_cases")


def section_names(engine_names: Iterable[str]) -> tuple[str, ...]:
    """The model's load sections (monitoring stations) of an aircraft with
    these engines: per engine its pylon root and wing section, and the wing root."""
    out = []
    for e in engine_names:
        out += [f"{e}.pylon_root", f"{e}.wing_section"]
    return tuple(out) + ("wing_root",)


def default_campaign_path() -> Path:
    """The built-in default campaign shipped with the harness."""
    return Path(str(resources.files("harness") / "data" / "campaign_default.toml"))


def _read_aircraft(r: _Reader, path_value: str, base: Path | None, override: str | None):
    """(path, text, aircraft) of the campaign's aircraft; problems recorded."""
    chosen = override if override else path_value
    if not chosen:
        p = example_path()
        shown = ""
    else:
        p = Path(chosen)
        if not p.is_absolute() and base is not None and not override:
            p = base / p
        shown = str(p.resolve())
    def fail(cause: str) -> AircraftError:
        return AircraftError([f"campaign.aircraft: {chosen!r} {cause}"], "campaign.aircraft")

    try:
        # the aircraft file's own door: a bounded read of a regular UTF-8 file,
        # the TOML nesting bounded, then every key checked
        text = read_text(p, limits.AIRCRAFT_FILE_MAX_BYTES, fail)
        ac = parse_aircraft(parse_toml(text, limits.TOML_MAX_DEPTH, fail),
                            shown or "built-in example an124.toml")
    except AircraftError as exc:
        if exc.source == "campaign.aircraft":
            r.add(exc.problems[0])
        else:
            r.add(f"campaign.aircraft: {chosen!r} is not a valid aircraft file: "
                  + "; ".join(exc.problems))
        return shown, "", None
    return shown, text, ac


def _read_mount(r: _Reader, m: Mapping, i: int, ac, base: Path | None,
                tuned_dir: Path | None) -> MountVariant | None:
    path = f"mounts[{i}]."
    n0 = len(r.problems)
    r.unknown(m, ("name", "scheme", "b", "d", "file", "tuned", "note"), path)
    name = r.string(m, "name", path)
    schemes = ("original",) + (tuple(ac.schemes) if ac is not None else ("fig1", "fig2"))
    scheme = r.string(m, "scheme", path, default="original", choices=schemes)
    has_bd = "b" in m or "d" in m
    b = r.number(m, "b", path, default=-1.0, lo=0.0, hi=limits.B_D_MAX) if "b" in m else None
    d = r.number(m, "d", path, default=-1.0, lo=0.0, hi=limits.D_D_MAX) if "d" in m else None
    tuned = r.boolean(m, "tuned", path, False)
    file = r.string(m, "file", path, default="") if "file" in m else ""
    if has_bd and scheme == "original":
        r.add(f"{path}b/d: given for scheme 'original' (allowed only with a released scheme: "
              f"{', '.join(schemes[1:])})")
    if file and (has_bd or tuned):
        r.add(f"{path}file: {file!r} together with b/d or tuned (allowed: one source of values)")
    if tuned and scheme == "original":
        r.add(f"{path}tuned: true for scheme 'original' (allowed only with a released scheme)")
    if ac is None or len(r.problems) > n0:
        return None
    if file:
        p = Path(file)
        if not p.is_absolute() and base is not None:
            p = base / p
        try:
            mount = read_mount_file(p).inputs
        except MountFileError as exc:
            r.add(f"{path}file: {file!r}: " + "; ".join(exc.problems))
            return None
        if set(mount) != set(ac.engine_names):
            r.add(f"{path}file: {file!r} has engines {sorted(mount)} (the aircraft has "
                  f"{sorted(ac.engine_names)})")
            return None
        return MountVariant(name, mount, f"mount file {p.resolve()}")
    if scheme not in schemes:
        return None
    if tuned:
        p = (tuned_dir / f"tuned_{scheme}.json") if tuned_dir is not None else None
        if p is not None and p.is_file():
            try:
                mount = read_mount_file(p).inputs
            except MountFileError as exc:
                r.add(f"{path}tuned: {str(p)!r}: " + "; ".join(exc.problems))
                return None
            if set(mount) == set(ac.engine_names):
                return MountVariant(name, mount, f"tuned mount file {p.resolve()}")
            r.add(f"{path}tuned: {str(p)!r} has engines {sorted(mount)} (the aircraft has "
                  f"{sorted(ac.engine_names)})")
            return None
        s = ac.schemes[scheme]
        why = f"no {p}" if p is not None else "no tuned-mount folder given"
        return MountVariant(name, preset_inputs(ac, scheme),
                            f"{scheme} scheme defaults of the aircraft file (bond {s.bond}: "
                            f"b = {s.b:g}, d = {s.d:g}; {why})")
    mount = preset_inputs(ac, scheme, b, d)
    if scheme == "original":
        return MountVariant(name, mount, "original mount of the aircraft file")
    s = ac.schemes[scheme]
    bb = s.b if b is None else b
    dd = s.d if d is None else d
    return MountVariant(name, mount, f"{scheme} scheme, bond {s.bond}: b = {bb:g}, d = {dd:g}"
                        + ("" if has_bd else " (aircraft file defaults)"))


def _runway(r: _Reader, v, name: str) -> tuple[str, float] | None:
    if isinstance(v, str):
        key = v.strip().upper()
        if key in epw_inputs.ISO8608_GD_N0:
            return f"ISO 8608 class {key}", float(epw_inputs.iso8608_roughness(key))
        r.add(f"{name}: {v!r} is not allowed (allowed: ISO 8608 class "
              f"{', '.join(sorted(epw_inputs.ISO8608_GD_N0))} or a Houbolt coefficient A > 0 m)")
        return None
    A = r.check_number(v, name, lo=0.0, lo_open=True, hi=1e-2, unit="m")
    return (f"Houbolt A = {A:.4g} m", A) if math.isfinite(A) else None


def parse_campaign(data: Mapping[str, Any], source: str = "campaign", *,
                   base: Path | None = None, quick: bool = False, aircraft: str | None = None,
                   tuned_dir: str | Path | None = None) -> Campaign:
    """Validate a parsed campaign mapping into a :class:`Campaign`.

    Parameters
    ----------
    data : mapping
        The TOML tables.
    source : str
        Named in the error message.
    base : Path, optional
        Folder relative paths (aircraft, mount files) are resolved from.
    quick : bool
        Apply the file's ``[quick]`` reductions.
    aircraft : str, optional
        Aircraft file overriding ``campaign.aircraft``.
    tuned_dir : path, optional
        Folder of ``tuned_<scheme>.json`` for mounts with ``tuned = true``.

    Raises
    ------
    CampaignError
        Every problem found.
    """
    r = _Reader()
    r.unknown(data, _TOP, "")
    c = r.table(data, "campaign", "", required=True)
    r.unknown(c, ("name", "aircraft", "stations", "potato_pairs", "n_critical", "notes"),
              "campaign.")
    name = r.string(c, "name", "campaign.", default="campaign")
    ac_path, ac_text, ac = _read_aircraft(r, r.string(c, "aircraft", "campaign.", default=""),
                                          base, aircraft)
    engines = tuple(ac.engine_names) if ac is not None else ()
    all_sections = section_names(engines)
    stations = r.string_list(c, "stations", "campaign.", default=(), min_len=0,
                             choices=all_sections if ac is not None else None)
    stations = tuple(stations) or all_sections
    pairs = []
    pv = c.get("potato_pairs", [list(p) for p in _DEFAULT_PAIRS])
    if not isinstance(pv, list) or not pv:
        r.add(f"campaign.potato_pairs: {pv!r} is not a non-empty list of component pairs "
              f"(allowed components: {', '.join(COMPONENTS)})")
    else:
        for i, p in enumerate(pv):
            if (not isinstance(p, list) or len(p) != 2 or not all(x in COMPONENTS for x in p)
                    or p[0] == p[1]):
                r.add(f"campaign.potato_pairs[{i}]: {p!r} is not a pair of two different "
                      f"components (allowed: {', '.join(COMPONENTS)})")
            else:
                pairs.append((p[0], p[1]))
    n_critical = r.integer(c, "n_critical", "campaign.", default=20, lo=1, hi=1000)
    notes = r.string(c, "notes", "campaign.", default="")

    # masses for F_g
    mp = "aircraft_masses."
    m = r.table(data, "aircraft_masses", "", required=True)
    r.unknown(m, ("MTOW", "MLW", "MZFW", "Z_mo", "note"), mp)
    MTOW = r.number(m, "MTOW", mp, lo=0.0, lo_open=True, hi=1e7, unit="kg")
    MLW = r.number(m, "MLW", mp, lo=0.0, lo_open=True, hi=1e7, unit="kg")
    MZFW = r.number(m, "MZFW", mp, lo=0.0, lo_open=True, hi=1e7, unit="kg")
    Z_mo = r.number(m, "Z_mo", mp, lo=0.0, lo_open=True, hi=ALT_MAX, unit="m")
    if all(math.isfinite(x) for x in (MTOW, MLW, MZFW)):
        if MLW > MTOW:
            r.add(f"aircraft_masses.MLW: {MLW:g} kg exceeds MTOW = {MTOW:g} kg (allowed: <= MTOW)")
        if MZFW > MTOW:
            r.add(f"aircraft_masses.MZFW: {MZFW:g} kg exceeds MTOW = {MTOW:g} kg "
                  "(allowed: <= MTOW)")
    masses = AircraftMasses(MTOW, MLW, MZFW, Z_mo)

    q = r.table(data, "quick", "") if quick else {}
    if quick:
        if "quick" not in data:
            r.add(f"quick: --quick given but {source} has no [quick] table")
        r.unknown(q, _QUICK_KEYS, "quick.")

    # flight points
    fps = []
    fl = data.get("flight_points", [])
    if not isinstance(fl, list) or not all(isinstance(x, dict) for x in fl):
        r.add(f"flight_points: {fl!r} is not an array of tables ([[flight_points]])")
        fl = []
    q_fuel = r.number_list(q, "fuel_fractions", "quick.", lo=0.0, hi=1.0) \
        if "fuel_fractions" in q else None
    names_seen = set()
    for i, f in enumerate(fl):
        p = f"flight_points[{i}]."
        r.unknown(f, ("name", "altitude", "V", "speed", "fuel_fractions", "at_VD", "note"), p)
        fname = r.string(f, "name", p)
        if fname in names_seen:
            r.add(f"{p}name: {fname!r} is used by another flight point (allowed: unique names)")
        names_seen.add(fname)
        alt = r.number(f, "altitude", p, lo=0.0, hi=ALT_MAX, unit="m")
        speed = r.string(f, "speed", p, default="EAS", choices=("EAS", "TAS"))
        V = r.number(f, "V", p, lo=0.0, lo_open=True, hi=limits.V_MAX, hi_open=True, unit="m/s")
        fuel = r.number_list(f, "fuel_fractions", p, lo=0.0, hi=1.0, default=(0.0,))
        at_VD = r.boolean(f, "at_VD", p, False)
        if not (math.isfinite(alt) and 0.0 <= alt <= ALT_MAX and math.isfinite(V)
                and 0.0 < V < limits.V_MAX):
            continue            # already reported
        rho, a = isa_density(alt), isa_speed_of_sound(alt)
        V_tas = tas_from_eas(V, rho) if speed == "EAS" else V
        V_eas = V if speed == "EAS" else eas_from_tas(V, rho)
        if not (limits.V_MIN_FLIGHT <= V_tas < limits.V_MAX):
            r.add(f"{p}V: {V:g} m/s {speed} is {V_tas:.1f} m/s TAS at {alt:g} m (allowed: "
                  f"{limits.V_MIN_FLIGHT:g} <= V_TAS < {limits.V_MAX:g} m/s, the model is "
                  "subsonic)")
        else:
            r.problems += [f"{p}V: {V:g} m/s {speed} at {alt:g} m (ISA a = {a:.2f} m/s): {m}"
                           for m in limits.check_mach(V_tas, a)]
        if math.isfinite(Z_mo) and alt > Z_mo:
            r.add(f"{p}altitude: {alt:g} m is above aircraft_masses.Z_mo = {Z_mo:g} m "
                  "(allowed: <= Z_mo)")
        fps.append(FlightPoint(fname, alt, V_eas, V_tas, rho, a,
                               q_fuel if q_fuel is not None else fuel, at_VD))
    if not fl:
        r.add("flight_points: missing (at least one [[flight_points]] is required)")
    if "flight_points" in q:
        keep = r.string_list(q, "flight_points", "quick.",
                             choices=tuple(f.name for f in fps) or None)
        fps = [f for f in fps if f.name in keep]

    # gusts
    g = r.table(data, "gust", "")
    gp = "gust."
    r.unknown(g, ("enabled", "gradients", "n_gradients", "directions", "step", "t0",
                  "record_after", "note"), gp)
    g_on = r.boolean(g, "enabled", gp, True)
    Hmin, Hmax = epw_inputs.CS25_GRADIENT_MIN_M, epw_inputs.CS25_GRADIENT_MAX_M

    def gradients_of(t: Mapping, path: str, default):
        if "gradients" in t and "n_gradients" in t:
            r.add(f"{path}gradients and {path}n_gradients: both given (allowed: one of them)")
        if "gradients" in t:
            return r.number_list(t, "gradients", path, lo=Hmin, hi=Hmax, unit="m")
        if "n_gradients" in t:
            n = r.integer(t, "n_gradients", path, lo=2, hi=200)
            return tuple(float(h) for h in epw_inputs.cs25_gradients(max(n, 2)))
        return default

    grads = gradients_of(g, gp, tuple(float(h) for h in epw_inputs.cs25_gradients(12)))
    grads = gradients_of(q, "quick.", grads)
    dirs = r.string_list(g, "directions", gp, default=("up", "down"), choices=("up", "down"))
    if "directions" in q:
        dirs = r.string_list(q, "directions", "quick.", choices=("up", "down"))
    step = r.number(g, "step", gp, default=0.01, lo=1e-4, hi=0.05, unit="s")
    t0 = r.number(g, "t0", gp, default=0.1, lo=0.0, hi=10.0, unit="s")
    rec = r.number(g, "record_after", gp, default=3.0, lo=0.0, hi=120.0, unit="s")
    if "record_after" in q:
        rec = r.number(q, "record_after", "quick.", lo=0.0, hi=120.0, unit="s")
    gust = GustSpec(g_on, tuple(sorted(grads)), dirs, step, t0, rec)

    # turbulence
    t = r.table(data, "turbulence", "")
    tp = "turbulence."
    r.unknown(t, ("enabled", "scale", "f_max", "n_f", "note"), tp)
    t_on = r.boolean(t, "enabled", tp, True)
    if "turbulence" in q:
        t_on = t_on and r.boolean(q, "turbulence", "quick.", True)
    turb = TurbulenceSpec(t_on, r.number(t, "scale", tp, default=epw_inputs.CS25_TURBULENCE_SCALE_M,
                                         lo=1.0, hi=1e5, unit="m"),
                          r.number(t, "f_max", tp, default=20.0, lo=0.1, hi=200.0, unit="Hz"),
                          r.integer(t, "n_f", tp, default=4000, lo=100, hi=200000))

    # taxi
    x = r.table(data, "taxi", "")
    xp = "taxi."
    r.unknown(x, ("enabled", "runways", "speeds", "fuel_fractions", "f_min", "f_max", "n_f",
                  "k_sigma", "note"), xp)
    x_on = r.boolean(x, "enabled", xp, True)
    if "taxi" in q:
        x_on = x_on and r.boolean(q, "taxi", "quick.", True)
    runways = []
    rv = x.get("runways", ["C"])
    if not isinstance(rv, list) or not rv:
        r.add(f"taxi.runways: {rv!r} is not a non-empty list (ISO 8608 classes or Houbolt A [m])")
    else:
        for i, v in enumerate(rv):
            rw = _runway(r, v, f"taxi.runways[{i}]")
            if rw is not None:
                runways.append(rw)
    speeds = r.number_list(x, "speeds", xp, default=(10.0,), lo=0.0, lo_open=True,
                           hi=limits.V_MAX, hi_open=True, unit="m/s")
    x_fuel = r.number_list(x, "fuel_fractions", xp, default=(0.0,), lo=0.0, hi=1.0)
    if q_fuel is not None:
        x_fuel = q_fuel
    f_min = r.number(x, "f_min", xp, default=0.1, lo=0.0, lo_open=True, hi=100.0, unit="Hz")
    f_max = r.number(x, "f_max", xp, default=20.0, lo=0.0, lo_open=True, hi=200.0, unit="Hz")
    if math.isfinite(f_min) and math.isfinite(f_max) and f_min >= f_max:
        r.add(f"taxi.f_min: {f_min:g} Hz is not below taxi.f_max = {f_max:g} Hz")
    taxi = TaxiSpec(x_on, tuple(runways), speeds, x_fuel, f_min, f_max,
                    r.integer(x, "n_f", xp, default=4000, lo=100, hi=200000),
                    r.number(x, "k_sigma", xp, default=3.0, lo=0.0, lo_open=True, hi=10.0))
    has_gear = ac is None or ac.wheelbase > 0.0
    if x_on and not has_gear:
        r.add("taxi.enabled: true but the aircraft has no nose and main gear (wheelbase 0); "
              "set taxi.enabled = false")

    # mounts
    mounts = []
    ml = data.get("mounts", [{"name": "original", "scheme": "original"}])
    if not isinstance(ml, list) or not ml or not all(isinstance(v, dict) for v in ml):
        r.add(f"mounts: {ml!r} is not a non-empty array of tables ([[mounts]])")
        ml = []
    seen = set()
    td = Path(tuned_dir) if tuned_dir else None
    for i, mm in enumerate(ml):
        n0 = len(r.problems)
        mv = _read_mount(r, mm, i, ac, base, td)
        nm = mm.get("name")
        if isinstance(nm, str):     # any other type is reported by _read_mount
            if nm in seen:
                r.add(f"mounts[{i}].name: {nm!r} is used by another mount (allowed: unique "
                      "names)")
            seen.add(nm)
        if mv is not None and len(r.problems) == n0:
            mounts.append(mv)
    if "mounts" in q:
        keep = r.string_list(q, "mounts", "quick.", choices=tuple(m.name for m in mounts) or None)
        mounts = [m for m in mounts if m.name in keep]

    fc = r.table(data, "fmu_check", "")
    r.unknown(fc, ("n_cases", "tolerance", "note"), "fmu_check.")
    n_fmu = r.integer(fc, "n_cases", "fmu_check.", default=2, lo=0, hi=10000)
    if "fmu_cases" in q:
        n_fmu = r.integer(q, "fmu_cases", "quick.", lo=0, hi=10000)
    fmu = FmuCheckSpec(n_fmu, r.number(fc, "tolerance", "fmu_check.", default=1e-6,
                                       lo=0.0, lo_open=True, hi=1.0))
    if not (gust.enabled or turb.enabled or taxi.enabled):
        r.add("gust.enabled, turbulence.enabled, taxi.enabled: all false (allowed: at least one)")
    if r.problems:
        raise CampaignError(r.problems, source)
    camp = Campaign(
        name=name, source=source + (" (quick)" if quick else ""), aircraft_path=ac_path,
        aircraft_text=ac_text, aircraft_sha256=hashlib.sha256(ac_text.encode()).hexdigest(),
        engines=engines, stations=stations, potato_pairs=tuple(pairs), n_critical=n_critical,
        masses=masses, flight_points=tuple(fps), gust=gust, turbulence=turb, taxi=taxi,
        mounts=tuple(mounts), fmu_check=fmu, has_gear=has_gear, notes=notes)
    n = _count_cases(camp)
    if n > MAX_CASES:
        raise CampaignError([f"the campaign expands to {n} cases (allowed: <= {MAX_CASES})"],
                            source)
    if n == 0:
        raise CampaignError([("the campaign expands to no case (check the flight points, fuel "
                             "fractions, gradients and mounts)")], source)
    return camp


def load_campaign(path: str | Path | None = None, *, quick: bool = False,
                  aircraft: str | None = None, tuned_dir: str | Path | None = None) -> Campaign:
    """Read and validate a campaign file (default: the built-in one).

    Relative paths in the file (aircraft, mount files) are taken from the
    file's folder; ``aircraft`` (a path from the command line) overrides the
    file's aircraft.  Raises :class:`CampaignError` listing every problem,
    including an unreadable file or invalid TOML.
    """
    p = Path(path) if path else default_campaign_path()
    source = f"campaign file {str(p)!r}" if path else "built-in default campaign"
    fail = file_failer("campaign file", p, CampaignError) if path else (
        lambda cause: CampaignError([f"the built-in campaign {cause}"], source))
    data = parse_toml(read_text(p, limits.CAMPAIGN_FILE_MAX_BYTES, fail), limits.TOML_MAX_DEPTH,
                      fail)
    return parse_campaign(data, source, base=p.resolve().parent, quick=quick, aircraft=aircraft,
                          tuned_dir=tuned_dir)


# --------------------------------------------------------------------------
# cases
# --------------------------------------------------------------------------

def _num(x: float) -> float:
    """A float as stored in a definition: the shortest repr round-trips, so
    the hash sees exactly the value used."""
    return float(x)


def canonical_json(obj: Any) -> str:
    """Canonical JSON (sorted keys, no spaces, shortest float repr) of a definition."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def case_id(definition: Mapping[str, Any]) -> str:
    """Stable identity of a case: 16 hex digits of the SHA-256 of its canonical JSON."""
    return hashlib.sha256(canonical_json(definition).encode()).hexdigest()[:16]


def _count_cases(c: Campaign) -> int:
    nm = len(c.mounts)
    n = 0
    for f in c.flight_points:
        nf = len(f.fuel_fractions)
        if c.gust.enabled:
            n += nf * len(c.gust.gradients) * len(c.gust.directions) * nm
        if c.turbulence.enabled:
            n += nf * nm
    if c.taxi.enabled:
        n += len(c.taxi.runways) * len(c.taxi.speeds) * len(c.taxi.fuel_fractions) * nm
    return n


def expand_cases(c: Campaign) -> list[Case]:
    """Every case of the campaign, in an order that keeps cases of the same
    model (aircraft, fuel, speed, density, mount) together.

    Gust case: U_ds = U_ref(h) F_g(h) (H/107)^(1/6) [m/s EAS] (U_ref halved at
    V_D), fed to the model in TAS.  Turbulence case: U_σ = U_σ,ref(h) F_g(h)
    [m/s TAS].  Taxi case: the runway's Houbolt A over [f_min, f_max].
    """
    base = {"format": CASE_FORMAT, "aircraft_sha256": c.aircraft_sha256,
            "stations": list(c.stations)}
    cases: list[Case] = []

    def add(defn: dict, label: str):
        d = {**base, **defn}
        cases.append(Case(case_id(d), d, label))

    for f in c.flight_points:
        F_g = c.masses.F_g(f.altitude)
        U_ref = float(epw_inputs.cs25_reference_gust_velocity(f.altitude, at_VD=f.at_VD))
        U_sig_ref = float(epw_inputs.cs25_turbulence_intensity(f.altitude, at_VD=f.at_VD))
        fp = {"flight_point": f.name, "altitude_m": _num(f.altitude), "V_EAS": _num(f.V_EAS),
              "V_TAS": _num(f.V_TAS), "rho": _num(f.rho), "a_inf": _num(f.a),
              "M": _num(f.mach), "at_VD": bool(f.at_VD),
              "F_g": _num(F_g)}
        for ff in f.fuel_fractions:
            for mv in c.mounts:
                mj = mount_to_json(mv.mount)
                common = {**fp, "fuel_fraction": _num(ff), "mount": mv.name, "mount_values": mj}
                if c.gust.enabled:
                    for H in c.gust.gradients:
                        U_eas = float(epw_inputs.cs25_design_gust_velocity(H, U_ref, F_g))
                        for dr in c.gust.directions:
                            add({"type": "gust", **common, "H": _num(H), "direction": dr,
                                 "U_ref_EAS": _num(U_ref), "U_ds_EAS": _num(U_eas),
                                 "U_ds_TAS": _num(U_eas * math.sqrt(RHO0 / f.rho)),
                                 "step": _num(gust_step(c.gust.step, H, f.V_TAS)),
                                 "t0": _num(c.gust.t0),
                                 "record_after": _num(c.gust.record_after),
                                 "pairs": [list(p) for p in c.potato_pairs]},
                                f"gust {f.name} fuel {ff:g} H {H:.4g} m {dr} [{mv.name}]")
                if c.turbulence.enabled:
                    add({"type": "turbulence", **common, "U_sigma_ref_TAS": _num(U_sig_ref),
                         "U_sigma_TAS": _num(U_sig_ref * F_g), "scale": _num(c.turbulence.scale),
                         "f_max": _num(c.turbulence.f_max), "n_f": int(c.turbulence.n_f)},
                        f"turbulence {f.name} fuel {ff:g} [{mv.name}]")
    if c.taxi.enabled:
        for label, A in c.taxi.runways:
            for V in c.taxi.speeds:
                for ff in c.taxi.fuel_fractions:
                    for mv in c.mounts:
                        add({"type": "taxi", "runway": label, "A": _num(A), "V": _num(V),
                             "rho": RHO0, "fuel_fraction": _num(ff), "mount": mv.name,
                             "mount_values": mount_to_json(mv.mount),
                             "f_min": _num(c.taxi.f_min), "f_max": _num(c.taxi.f_max),
                             "n_f": int(c.taxi.n_f), "k_sigma": _num(c.taxi.k_sigma)},
                            f"taxi {label} {V:g} m/s fuel {ff:g} [{mv.name}]")
    ids = [k.id for k in cases]
    if len(set(ids)) != len(ids):       # two identical definitions (cannot happen with
        seen, dup = set(), []            # unique names, but a duplicate would be run once)
        for k in cases:
            if k.id in seen:
                dup.append(k.label)
            seen.add(k.id)
        raise CampaignError([f"cases defined twice: {', '.join(dup[:5])}"], c.source)
    return cases


def campaign_summary(c: Campaign) -> dict:
    """A JSON-able record of the validated campaign (without the aircraft text)."""
    return {
        "name": c.name, "source": c.source, "aircraft": c.aircraft_path or "built-in example",
        "aircraft_sha256": c.aircraft_sha256, "stations": list(c.stations),
        "potato_pairs": [list(p) for p in c.potato_pairs], "n_critical": c.n_critical,
        "masses": {"MTOW_kg": c.masses.MTOW, "MLW_kg": c.masses.MLW, "MZFW_kg": c.masses.MZFW,
                   "Z_mo_m": c.masses.Z_mo},
        "flight_points": [{"name": f.name, "altitude_m": f.altitude, "V_EAS_m_s": f.V_EAS,
                           "V_TAS_m_s": f.V_TAS, "rho_kg_m3": f.rho, "a_m_s": f.a,
                           "M": f.mach,
                           "fuel_fractions": list(f.fuel_fractions), "at_VD": f.at_VD,
                           "F_g": c.masses.F_g(f.altitude)} for f in c.flight_points],
        "gust": {"enabled": c.gust.enabled, "gradients_m": list(c.gust.gradients),
                 "directions": list(c.gust.directions), "step_s": c.gust.step,
                 "t0_s": c.gust.t0, "record_after_s": c.gust.record_after},
        "turbulence": {"enabled": c.turbulence.enabled, "scale_m": c.turbulence.scale,
                       "f_max_hz": c.turbulence.f_max, "n_f": c.turbulence.n_f},
        "taxi": {"enabled": c.taxi.enabled, "runways": [list(x) for x in c.taxi.runways],
                 "speeds_m_s": list(c.taxi.speeds), "fuel_fractions": list(c.taxi.fuel_fractions),
                 "f_min_hz": c.taxi.f_min, "f_max_hz": c.taxi.f_max, "n_f": c.taxi.n_f,
                 "k_sigma": c.taxi.k_sigma},
        "mounts": [{"name": m.name, "source": m.source, "values": mount_to_json(m.mount)}
                   for m in c.mounts],
        "fmu_check": {"n_cases": c.fmu_check.n_cases, "tolerance": c.fmu_check.tolerance},
    }
