"""Reading a parsed TOML document into the dataclasses, every problem
(unknown key, missing value, wrong type, out of range) collected; the
generous physical bounds of every value."""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from .. import limits
from ..datafile import nesting_depth
from .airframe import read_airframe
from .schema import (
    Aircraft,
    DesignSpeeds,
    Engine,
    FatigueSection,
    Fuselage,
    GearLeg,
    LiftingSurface,
    Mount,
    PointMass,
    Pylon,
    ReleasedScheme,
    Table,
)

# --------------------------------------------------------------------------
# reading TOML with every problem collected
# --------------------------------------------------------------------------


# Generous physical bounds of the file's values (SI), far beyond any aircraft:
# they keep every number of the model finite and the finite-element eigen
# problem within double precision.  The mount values (b_d, d_d, H_p and the
# schemes' b, d) are bounded by :mod:`epw_mmae.limits`.
#: [m] every coordinate, span, chord, mass offset and nacelle size
LENGTH_MAX = 1000.0
#: [N/m, N m/rad] least stiffness of a bond of the file's mount and of a
#: released scheme's added spring: a bond of zero stiffness leaves the engine
#: free, a zero-frequency mechanism (the bound is about 1e-9 of a production
#: bond; the FMU's run-time inputs may still be 0)
B_D_MIN = 1.0
#: [N m^2] bending and torsional stiffness EI, GJ; [N] axial stiffness EA
STIFFNESS_MAX = 1.0e15
#: [kg/m] structural and fuel mass per unit length
MASS_PER_LENGTH_MAX = 1.0e6
#: [kg m] section mass moment of inertia per unit length
INERTIA_PER_LENGTH_MAX = 1.0e8
#: [kg] an engine, a point mass, an unsprung mass
MASS_MAX = 1.0e7
#: [kg m^2] pitch inertia of a point mass
INERTIA_MAX = 1.0e11
#: [1] an engine's radius of gyration about each axis is at least this
#: fraction of its smallest nacelle size (and at most its largest size)
GYRATION_MIN_FRACTION = 0.01
#: [m/s^2] acceleration of gravity
GRAVITY_MAX = 100.0
#: stations of a table (fuselage x, surface eta)
STATIONS_MAX = 100
#: engines of the half aircraft
ENGINES_MAX = 8
#: point masses on the fuselage
POINT_MASSES_MAX = 100
#: nodes of the finite-element model, as bounded by :func:`node_estimate`
#: (about 6 DOFs each; the example has 84 nodes, its estimate is 105): the
#: dense eigen-analysis of the largest allowed models took under 10 s and
#: 0.7 GB on the 2-core development machine
MODEL_MAX_NODES = 400

#: [N/m] least oleo and tyre stiffness of a gear leg: 1e4 N/m lets a 1 t light
#: aircraft sink 1 m on its gear; a transport's legs are 1e6 .. 1e7 N/m
GEAR_STIFFNESS_MIN = 1.0e4
#: [kg] least unsprung mass of a gear leg (a wheel and its axle)
UNSPRUNG_MASS_MIN = 1.0
# Fatigue data (physics-data section 7): plausible bounds, not design values.
#: [m^3] section modulus W of the fatigue section (a wing box is 1e-3 .. 1)
SECTION_MODULUS_RANGE = (1.0e-6, 10.0)
#: [Pa] fatigue strength amplitude S_a at N_ref (aluminium alloys about 1e8,
#: no structural metal above the 2 GPa strength of maraging steel)
FATIGUE_STRENGTH_RANGE = (1.0e6, 2.0e9)
#: [1] cycles of the S-N reference point (S-N data run from 1e3 to about 1e10)
N_REF_RANGE = (1.0e3, 1.0e12)
#: [h] hours of a regime per design life (a transport's design service goal
#: is 6e4 .. 1e5 flight hours; 1e6 h is 114 years without landing)
LIFE_HOURS_MAX = 1.0e6
#: [m] Houbolt runway roughness coefficient A (ISO 8608 class D is 6.4e-5,
#: the campaign file's bound is the same)
RUNWAY_ROUGHNESS_MAX = 1.0e-2

_STIFF = {"lo": 0.0, "lo_open": True, "hi": STIFFNESS_MAX}
_MPL = {"lo": 0.0, "hi": MASS_PER_LENGTH_MAX}
_IPL = {"lo": 0.0, "hi": INERTIA_PER_LENGTH_MAX}


def _show(v: Any, limit: int = 60) -> str:
    """``repr(v)`` cut to about ``limit`` characters for a message."""
    try:
        r = repr(v)
    except (RecursionError, ValueError):   # nested too deep; an int of > 4300 digits
        return f"<a {type(v).__name__}>"
    return r if len(r) <= limit else f"{r[:limit - 20]}... ({len(r)} characters)"


def _key(k: Any) -> str:
    """A key for a message: as written, or cut and quoted when long or odd."""
    return k if isinstance(k, str) and len(k) <= 60 and k.isprintable() else _show(k)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _float(v: float) -> float:
    """float(v), infinite for an integer too large for a float."""
    try:
        return float(v)
    except OverflowError:
        return math.inf if v > 0 else -math.inf


class _Reader:
    """Reads typed values out of nested dicts, recording problems by key path.

    Every number read is checked finite; ``lo``/``hi`` bound it
    (``lo_open``: strictly above ``lo``).
    """

    def __init__(self):
        self.problems: list[str] = []
        #: a value was replaced by a placeholder (0, "", an empty table, ...):
        #: the checks across parts would report nonsense about it
        self.incomplete = False

    def problem(self, msg: str):
        self.problems.append(msg)

    def table(self, d: Mapping, key: str, path: str) -> dict:
        v = d.get(key)
        if v is None:
            self.problem(f"{path}{key}: missing (a table is required)")
            self.incomplete = True
            return {}
        if not isinstance(v, dict):
            self.problem(f"{path}{key}: {_show(v)} is not a table")
            self.incomplete = True
            return {}
        return v

    def array_of_tables(self, d: Mapping, key: str, path: str, max_count: int) -> list:
        """An optional array of tables ([[key]]) of at most ``max_count``
        entries; [] when absent or wrong."""
        v = d.get(key, [])
        if not isinstance(v, list):
            self.problem(f"{path}{key}: {_show(v)} must be an array of tables [[{path}{key}]]")
            self.incomplete = True
            return []
        if len(v) > max_count:
            self.problem(f"{path}{key}: {len(v)} entries are too many "
                         f"(allowed: up to {max_count})")
            self.incomplete = True
            return []
        return v

    def unknown(self, d: Mapping, allowed: Iterable[str], path: str):
        """Unknown keys of ``d``; a ``note`` (free text, never read) must be text."""
        allowed = set(allowed)
        for k in d:
            if k not in allowed:
                self.problem(f"{path}{_key(k)}: unknown key "
                             f"(allowed: {', '.join(sorted(allowed))})")
            elif k == "note" and not isinstance(d[k], str):
                self.problem(f"{path}note: {_show(d[k])} is not a string (a note is text)")

    def number(self, d: Mapping, key: str, path: str, *, default=None, lo=None, hi=None,
               lo_open=False, required=True) -> float:
        if key not in d:
            if default is not None or not required:
                return default
            self.problem(f"{path}{key}: missing (a number is required)")
            return float("nan")
        v = d[key]
        if not _is_number(v):
            self.problem(f"{path}{key}: {_show(v)} is not a number")
            return float("nan")
        self._range(v, f"{path}{key}", lo, hi, lo_open)
        return _float(v)

    def integer(self, d: Mapping, key: str, path: str, *, default=None, lo=None, hi=None) -> int:
        if key not in d:
            if default is not None:
                return default
            self.problem(f"{path}{key}: missing (an integer is required)")
            self.incomplete = True
            return 0
        v = d[key]
        if isinstance(v, bool) or not isinstance(v, int):
            self.problem(f"{path}{key}: {_show(v)} is not an integer")
            self.incomplete = True
            return 0
        self._range(v, f"{path}{key}", lo, hi, False)
        return int(v)

    def string(self, d: Mapping, key: str, path: str, *, default=None) -> str:
        if key not in d:
            if default is not None:
                return default
            self.problem(f"{path}{key}: missing (a string is required)")
            self.incomplete = True
            return ""
        v = d[key]
        if not isinstance(v, str):
            self.problem(f"{path}{key}: {_show(v)} is not a string")
            self.incomplete = True
            return ""
        return v

    def vector(self, d: Mapping, key: str, path: str, n: int, *, lo=None, hi=None,
               lo_open=False, default=None):
        """A list of exactly ``n`` finite numbers, each within lo .. hi."""
        if key not in d:
            if default is not None:
                return tuple(default)
            self.problem(f"{path}{key}: missing (a list of {n} numbers is required)")
            return tuple([float("nan")] * n)
        v = d[key]
        if not isinstance(v, list) or len(v) != n or not all(_is_number(x) for x in v):
            self.problem(f"{path}{key}: {_show(v)} is not a list of {n} numbers")
            return tuple([float("nan")] * n)
        for i, x in enumerate(v):
            self._range(x, f"{path}{key}[{i}]", lo, hi, lo_open)
        return tuple(_float(x) for x in v)

    def tab(self, d: Mapping, key: str, path: str, s: tuple, *, lo=None, hi=None,
            lo_open=False, default=None) -> Table:
        """A distribution: a number (constant) or a list matching the stations."""
        if key not in d:
            if default is not None:
                return Table(s, tuple([float(default)] * len(s)))
            self.problem(f"{path}{key}: missing (a number or a list of {len(s)} numbers)")
            return Table(s, tuple([float("nan")] * len(s)))
        v = d[key]
        if _is_number(v):
            self._range(v, f"{path}{key}", lo, hi, lo_open)
            return Table(s, tuple([_float(v)] * len(s)))
        if isinstance(v, list) and len(v) == len(s) and all(_is_number(x) for x in v):
            for i, x in enumerate(v):
                self._range(x, f"{path}{key}[{i}]", lo, hi, lo_open)
            return Table(s, tuple(_float(x) for x in v))
        self.problem(f"{path}{key}: {_show(v)} is neither a number nor a list of "
                     f"{len(s)} numbers (one per station)")
        return Table(s, tuple([float("nan")] * len(s)))

    def _range(self, v, name, lo, hi, lo_open) -> bool:
        """Record a problem unless ``v`` is finite and within the range;
        True when it is."""
        x = _float(v)
        if not math.isfinite(x):
            self.problem(f"{name}: {_show(v)} is " + ("not finite" if isinstance(v, float)
                                                      else "too large for a float"))
            return False
        if (lo is not None and (x < lo or (lo_open and x == lo))) or (hi is not None and x > hi):
            allowed = " and ".join(([f"{'>' if lo_open else '>='} {lo:g}"] if lo is not None
                                    else []) + ([f"<= {hi:g}"] if hi is not None else []))
            self.problem(f"{name}: {_show(v)} is out of range (allowed: {allowed})")
            return False
        return True

    def stations(self, d: Mapping, key: str, path: str, lo: float, hi: float) -> tuple:
        v = d.get(key)
        if not isinstance(v, list) or len(v) < 2 or not all(_is_number(x) for x in v):
            self.problem(f"{path}{key}: {_show(v)} must be a list of at least 2 increasing "
                         "numbers")
            self.incomplete = True
            return (lo, hi)
        if not all(math.isfinite(_float(x)) for x in v):
            self.problem(f"{path}{key}: {_show(v)} must be finite numbers")
            self.incomplete = True
            return (lo, hi)
        if len(v) > STATIONS_MAX:
            self.problem(f"{path}{key}: {len(v)} stations are too many (allowed: 2 .. "
                         f"{STATIONS_MAX})")
            self.incomplete = True
            return (lo, hi)
        s = tuple(float(x) for x in v)
        if any(b <= a for a, b in itertools.pairwise(s)):
            self.problem(f"{path}{key}: {_show(list(s))} must be strictly increasing")
        if abs(s[0] - lo) > 1e-9 * max(1.0, abs(lo)) or abs(s[-1] - hi) > 1e-9 * max(1.0, abs(hi)):
            self.problem(f"{path}{key}: {_show(list(s))} must run from {lo} to {hi}")
        return s


_SURFACE_KEYS = ("root", "sweep_deg", "dihedral_deg", "semi_span", "side_of_body", "n_elements",
                 "eta", "chord", "ea_chord_fraction", "EI_vertical", "EI_inplane", "GJ", "EA",
                 "mass_per_length", "mass_offset", "polar_inertia_per_length",
                 "fuel_mass_per_length", "lift_slope", "n_strips", "note")


def _read_surface(r: _Reader, d: Mapping, path: str, fuel: bool) -> LiftingSurface:
    r.unknown(d, _SURFACE_KEYS, path)
    eta = r.stations(d, "eta", path, 0.0, 1.0)
    return LiftingSurface(
        root=r.vector(d, "root", path, 3, lo=-LENGTH_MAX, hi=LENGTH_MAX),
        sweep_deg=r.number(d, "sweep_deg", path, lo=-60.0, hi=60.0),
        dihedral_deg=r.number(d, "dihedral_deg", path, default=0.0, lo=-20.0, hi=20.0),
        semi_span=r.number(d, "semi_span", path, lo=0.0, lo_open=True, hi=LENGTH_MAX),
        side_of_body=r.number(d, "side_of_body", path, default=0.0, lo=0.0, hi=LENGTH_MAX),
        n_elements=r.integer(d, "n_elements", path, lo=2, hi=400),
        chord=r.tab(d, "chord", path, eta, lo=0.0, lo_open=True, hi=LENGTH_MAX),
        ea_chord_fraction=r.tab(d, "ea_chord_fraction", path, eta, default=0.4, lo=0.0, hi=1.0),
        EI_vertical=r.tab(d, "EI_vertical", path, eta, **_STIFF),
        EI_inplane=r.tab(d, "EI_inplane", path, eta, **_STIFF),
        GJ=r.tab(d, "GJ", path, eta, **_STIFF),
        EA=r.tab(d, "EA", path, eta, **_STIFF),
        mass_per_length=r.tab(d, "mass_per_length", path, eta, **_MPL),
        mass_offset=r.tab(d, "mass_offset", path, eta, default=0.0, lo=-LENGTH_MAX,
                          hi=LENGTH_MAX),
        polar_inertia_per_length=r.tab(d, "polar_inertia_per_length", path, eta, **_IPL),
        fuel_mass_per_length=(r.tab(d, "fuel_mass_per_length", path, eta, default=0.0, **_MPL)
                              if fuel else Table(eta, tuple([0.0] * len(eta)))),
        lift_slope=r.number(d, "lift_slope", path, lo=0.0, lo_open=True, hi=10.0, required=False),
        n_strips=r.integer(d, "n_strips", path, default=16, lo=1, hi=200),
    )


_NAME_MAX = 64


def _is_name(name: str) -> bool:
    """An engine name: an ASCII identifier (it becomes part of output names
    such as ``outer.pylon_root.M_x``)."""
    return len(name) <= _NAME_MAX and name.isascii() and name.isidentifier()


_MOUNT_KEYS = ("b_d", "d_d", "note")
_ENGINE_KEYS = ("name", "attach", "l_x1", "l_x2", "mass", "inertia", "H_p", "mount",
                "nacelle_length", "nacelle_diameter", "pylon", "note")
_PYLON_KEYS = ("root", "n_elements", "EI_vertical", "EI_lateral", "GJ", "EA", "mass_per_length",
               "polar_inertia_per_length", "note")
_GEAR_KEYS = ("name", "x", "oleo_stiffness", "oleo_damping", "tyre_stiffness", "unsprung_mass",
              "note")
_TOP_KEYS = ("name", "sources", "settings", "fuselage", "wing", "tail", "engines", "gear",
             "schemes", "fatigue", "speeds", "airframe")
_SPEEDS_KEYS = ("V_B", "V_C", "V_D", "M_C", "M_D", "CL_max", "note")
_FATIGUE_KEYS = ("section", "W_lower", "W_upper", "k_lower", "k_upper", "S_a_lower", "S_a_upper",
                 "N_ref", "turbulence_hours", "taxi_hours", "turbulence_sigma",
                 "runway_roughness", "note")
_SETTINGS_KEYS = ("fuel_fraction", "n_modes", "modal_damping", "gravity", "support", "note")
_FUSELAGE_KEYS = ("x_nose", "x_tail", "y", "n_elements", "x", "EI_vertical", "EA",
                  "mass_per_length", "pitch_inertia_per_length", "point_masses", "note")


def _read_fuselage(r: _Reader, fu: Mapping) -> Fuselage:
    """The ``[fuselage]`` table: stations, stiffness and mass tables, point masses."""
    r.unknown(fu, _FUSELAGE_KEYS, "fuselage.")
    x_nose = r.number(fu, "x_nose", "fuselage.", lo=-LENGTH_MAX, hi=LENGTH_MAX)
    x_tail = r.number(fu, "x_tail", "fuselage.", lo=-LENGTH_MAX, hi=LENGTH_MAX)
    if math.isfinite(x_nose) and math.isfinite(x_tail) and x_tail >= x_nose:
        r.problem(f"fuselage.x_tail: {x_tail} must be aft of (less than) x_nose = {x_nose} "
                  "(x points forward)")
    xs = r.stations(fu, "x", "fuselage.", min(x_nose, x_tail), max(x_nose, x_tail)) \
        if math.isfinite(x_nose) and math.isfinite(x_tail) else (0.0, 1.0)
    pms = []
    for i, pm in enumerate(r.array_of_tables(fu, "point_masses", "fuselage.", POINT_MASSES_MAX)):
        p = f"fuselage.point_masses[{i}]."
        if not isinstance(pm, dict):
            r.problem(f"{p[:-1]}: {_show(pm)} is not a table")
            continue
        r.unknown(pm, ("name", "x", "mass", "I_z", "note"), p)
        x = r.number(pm, "x", p, lo=-LENGTH_MAX, hi=LENGTH_MAX)
        if math.isfinite(x) and not (min(x_nose, x_tail) <= x <= max(x_nose, x_tail)):
            r.problem(f"{p}x: {x} is outside the fuselage (allowed: {x_tail} .. {x_nose})")
        pms.append(PointMass(name=r.string(pm, "name", p, default=f"mass{i}"), x=x,
                             mass=r.number(pm, "mass", p, lo=0.0, hi=MASS_MAX),
                             I_z=r.number(pm, "I_z", p, default=0.0, lo=0.0, hi=INERTIA_MAX)))
    return Fuselage(
        x_nose=x_nose, x_tail=x_tail,
        y=r.number(fu, "y", "fuselage.", default=0.0, lo=-LENGTH_MAX, hi=LENGTH_MAX),
        n_elements=r.integer(fu, "n_elements", "fuselage.", lo=2, hi=400),
        EI_vertical=r.tab(fu, "EI_vertical", "fuselage.", xs, **_STIFF),
        EA=r.tab(fu, "EA", "fuselage.", xs, **_STIFF),
        mass_per_length=r.tab(fu, "mass_per_length", "fuselage.", xs, **_MPL),
        pitch_inertia_per_length=r.tab(fu, "pitch_inertia_per_length", "fuselage.", xs, **_IPL,
                                       default=0.0),
        point_masses=tuple(pms),
    )



def _read_engine(r: _Reader, e, i: int) -> Engine | None:
    """One ``[[engines]]`` table (None if it is not a table)."""
    p = f"engines[{i}]."
    if not isinstance(e, dict):
        r.problem(f"{p[:-1]}: not a table")
        return None
    r.unknown(e, _ENGINE_KEYS, p)
    name = r.string(e, "name", p)
    if name and not _is_name(name):
        r.problem(f"{p}name: {_show(name)} is not allowed (allowed: an identifier of at most "
                  f"{_NAME_MAX} letters, digits and underscores, not starting with a digit)")
        name = ""
        r.incomplete = True
    if name:
        p = f"engines.{name}."
    m = r.table(e, "mount", p)
    r.unknown(m, _MOUNT_KEYS, p + "mount.")
    py = r.table(e, "pylon", p)
    r.unknown(py, _PYLON_KEYS, p + "pylon.")
    return Engine(
        name=name,
        attach=r.vector(e, "attach", p, 3, lo=-LENGTH_MAX, hi=LENGTH_MAX),
        l_x1=r.number(e, "l_x1", p, lo=0.0, hi=LENGTH_MAX),
        l_x2=r.number(e, "l_x2", p, lo=0.0, hi=LENGTH_MAX),
        mass=r.number(e, "mass", p, lo=0.0, lo_open=True, hi=MASS_MAX),
        inertia=r.vector(e, "inertia", p, 3, lo=0.0, lo_open=True, hi=INERTIA_MAX),
        H_p=r.number(e, "H_p", p, default=0.0, lo=-limits.H_P_MAX, hi=limits.H_P_MAX),
        mount=Mount(b_d=r.vector(m, "b_d", p + "mount.", 6, lo=B_D_MIN, hi=limits.B_D_MAX),
                    d_d=r.vector(m, "d_d", p + "mount.", 6, lo=0.0, hi=limits.D_D_MAX)),
        nacelle_length=r.number(e, "nacelle_length", p, lo=0.0, lo_open=True,
                                hi=LENGTH_MAX),
        nacelle_diameter=r.number(e, "nacelle_diameter", p, lo=0.0, lo_open=True,
                                  hi=LENGTH_MAX),
        pylon=Pylon(
            root=r.vector(py, "root", p + "pylon.", 3, lo=-LENGTH_MAX, hi=LENGTH_MAX),
            n_elements=r.integer(py, "n_elements", p + "pylon.", default=4, lo=1, hi=100),
            EI_vertical=r.number(py, "EI_vertical", p + "pylon.", **_STIFF),
            EI_lateral=r.number(py, "EI_lateral", p + "pylon.", **_STIFF),
            GJ=r.number(py, "GJ", p + "pylon.", **_STIFF),
            EA=r.number(py, "EA", p + "pylon.", **_STIFF),
            mass_per_length=r.number(py, "mass_per_length", p + "pylon.", **_MPL),
            polar_inertia_per_length=r.number(py, "polar_inertia_per_length", p + "pylon.",
                                              lo=0.0, lo_open=True,
                                              hi=INERTIA_PER_LENGTH_MAX),
        ),
    )


def _read_gear_leg(r: _Reader, g, i: int) -> GearLeg | None:
    """One ``[[gear]]`` table (None if it is not a table)."""
    p = f"gear[{i}]."
    if not isinstance(g, dict):
        r.problem(f"{p[:-1]}: not a table")
        return None
    r.unknown(g, _GEAR_KEYS, p)
    return GearLeg(
        name=r.string(g, "name", p),
        x=r.number(g, "x", p, lo=-LENGTH_MAX, hi=LENGTH_MAX),
        oleo_stiffness=r.number(g, "oleo_stiffness", p, lo=GEAR_STIFFNESS_MIN,
                                hi=limits.B_D_MAX),
        oleo_damping=r.number(g, "oleo_damping", p, lo=0.0, hi=limits.D_D_MAX),
        tyre_stiffness=r.number(g, "tyre_stiffness", p, lo=GEAR_STIFFNESS_MIN,
                                hi=limits.B_D_MAX),
        unsprung_mass=r.number(g, "unsprung_mass", p, lo=UNSPRUNG_MASS_MIN, hi=MASS_MAX),
    )


def _read_schemes(r: _Reader, data: Mapping) -> dict[str, ReleasedScheme]:
    """The ``[schemes.<name>]`` tables: the released-bond mount variants."""
    schemes = {}
    sc = data.get("schemes", {})
    if not isinstance(sc, dict):
        r.problem(f"schemes: {_show(sc)} is not a table")
        sc = {}
    for key, s in sc.items():
        p = f"schemes.{key}."
        if not isinstance(s, dict):
            r.problem(f"{p[:-1]}: not a table")
            continue
        r.unknown(s, ("bond", "b", "d", "note"), p)
        if key == "original":
            r.problem(f"{p[:-1]}: the name 'original' is reserved for the file's own mount "
                      "(allowed: any other name)")
        schemes[key] = ReleasedScheme(bond=r.integer(s, "bond", p, lo=1, hi=6),
                                      b=r.number(s, "b", p, lo=B_D_MIN, hi=limits.B_D_MAX),
                                      d=r.number(s, "d", p, lo=0.0, hi=limits.D_D_MAX))

    return schemes


def _read_fatigue(r: _Reader, data: Mapping) -> FatigueSection | None:
    """The optional ``[fatigue]`` table."""
    fatigue = None
    if "fatigue" in data:
        fd = r.table(data, "fatigue", "")
        r.unknown(fd, _FATIGUE_KEYS, "fatigue.")
        W = dict(zip(("lo", "hi"), SECTION_MODULUS_RANGE))
        S = dict(zip(("lo", "hi"), FATIGUE_STRENGTH_RANGE))
        fatigue = FatigueSection(
            section=r.string(fd, "section", "fatigue."),
            W_lower=r.number(fd, "W_lower", "fatigue.", **W),
            W_upper=r.number(fd, "W_upper", "fatigue.", **W),
            k_lower=r.number(fd, "k_lower", "fatigue.", lo=1.0, hi=20.0),
            k_upper=r.number(fd, "k_upper", "fatigue.", lo=1.0, hi=20.0),
            S_a_lower=r.number(fd, "S_a_lower", "fatigue.", **S),
            S_a_upper=r.number(fd, "S_a_upper", "fatigue.", **S),
            N_ref=r.number(fd, "N_ref", "fatigue.", lo=N_REF_RANGE[0], hi=N_REF_RANGE[1]),
            turbulence_hours=r.number(fd, "turbulence_hours", "fatigue.", lo=0.0,
                                      hi=LIFE_HOURS_MAX),
            taxi_hours=r.number(fd, "taxi_hours", "fatigue.", lo=0.0, hi=LIFE_HOURS_MAX),
            turbulence_sigma=r.number(fd, "turbulence_sigma", "fatigue.", lo=0.0, lo_open=True,
                                      hi=limits.GUST_MAX),
            runway_roughness=r.number(fd, "runway_roughness", "fatigue.", lo=0.0, lo_open=True,
                                      hi=RUNWAY_ROUGHNESS_MAX),
        )
    return fatigue


def _read_speeds(r: _Reader, data: Mapping) -> DesignSpeeds | None:
    """The optional ``[speeds]`` table: the CS 25.335 design speeds [m/s EAS]
    and Mach numbers of the load campaign."""
    if "speeds" not in data:
        return None
    d = r.table(data, "speeds", "")
    p = "speeds."
    r.unknown(d, _SPEEDS_KEYS, p)
    n0 = len(r.problems)
    V = {"lo": 0.0, "lo_open": True, "hi": limits.V_MAX}
    M = {"lo": 0.0, "lo_open": True, "hi": limits.MACH_MAX}
    V_C = r.number(d, "V_C", p, **V)
    V_D = r.number(d, "V_D", p, **V)
    M_C = r.number(d, "M_C", p, required=False, **M)
    M_D = r.number(d, "M_D", p, required=False, **M)
    V_B = r.number(d, "V_B", p, required=False, **V)
    CL_max = r.number(d, "CL_max", p, required=False, lo=0.1, hi=5.0)
    if len(r.problems) > n0:
        return None
    for key, m in (("M_C", M_C), ("M_D", M_D)):
        if m is not None and m >= limits.MACH_MAX:
            r.problem(f"speeds.{key}: {m:g} is out of range (allowed: 0 < {key} < "
                      f"{limits.MACH_MAX:g}: the model refuses M >= {limits.MACH_MAX:g})")
    if not V_D > V_C:
        r.problem(f"speeds.V_D: {V_D:g} m/s is not above speeds.V_C = {V_C:g} m/s "
                  "(allowed: V_D > V_C, CS 25.335(b))")
    if (M_C is None) != (M_D is None):
        r.problem("speeds.M_C, speeds.M_D: only one given (allowed: both or neither)")
    elif M_C is not None and not M_D > M_C:
        r.problem(f"speeds.M_D: {M_D:g} is not above speeds.M_C = {M_C:g} (allowed: M_D > M_C, "
                  "CS 25.335(b))")
    if V_B is not None and not V_B <= V_C:
        r.problem(f"speeds.V_B: {V_B:g} m/s is above speeds.V_C = {V_C:g} m/s (allowed: "
                  "0 < V_B <= V_C, CS 25.335(d)(2))")
    if V_B is None and CL_max is None:
        r.problem("speeds.V_B: missing and no speeds.CL_max (allowed: V_B [m/s EAS], or CL_max "
                  "[1] for V_B from CS 25.335(d))")
    return DesignSpeeds(V_C=V_C, V_D=V_D, M_C=M_C, M_D=M_D, V_B=V_B, CL_max=CL_max)


def _parse(data: Mapping[str, Any], base_dir: Path | None = None) -> tuple[Aircraft, list[str], bool]:
    """(aircraft, problems, incomplete): the aircraft as read, with NaN or
    other placeholders where a value is missing or of the wrong type
    (``incomplete``).  ``base_dir``: the folder the ``[airframe]`` table's
    modal file is relative to (the aircraft file's; default the current one)."""
    r = _Reader()
    r.unknown(data, _TOP_KEYS, "")

    st = r.table(data, "settings", "")
    r.unknown(st, _SETTINGS_KEYS, "settings.")
    fuel_fraction = r.number(st, "fuel_fraction", "settings.", default=0.0, lo=0.0, hi=1.0)
    n_modes = r.integer(st, "n_modes", "settings.", default=30, lo=1, hi=500)
    modal_damping = r.number(st, "modal_damping", "settings.", default=0.02, lo=0.0, hi=0.5)
    gravity = r.number(st, "gravity", "settings.", default=9.80665, lo=0.0, hi=GRAVITY_MAX)

    fuselage = _read_fuselage(r, r.table(data, "fuselage", ""))
    wing = _read_surface(r, r.table(data, "wing", ""), "wing.", fuel=True)
    tail = _read_surface(r, r.table(data, "tail", ""), "tail.", fuel=False) if "tail" in data \
        else None
    support = r.string(st, "support", "settings.", default="free")
    if support not in ("free", "clamped"):
        r.problem(f"settings.support: {_show(support)} is not allowed (allowed: free, clamped)")

    engines = [e for i, d in enumerate(r.array_of_tables(data, "engines", "", ENGINES_MAX))
               if (e := _read_engine(r, d, i)) is not None]

    gear = [g for i, d in enumerate(r.array_of_tables(data, "gear", "", 2))
            if (g := _read_gear_leg(r, d, i)) is not None]

    schemes = _read_schemes(r, data)
    fatigue = _read_fatigue(r, data)
    speeds = _read_speeds(r, data)
    airframe = None
    if "airframe" in data:
        airframe = read_airframe(r, data["airframe"], tuple(e.name for e in engines),
                                 "tail" in data, base_dir, tuple(g.name for g in gear))
        if airframe is None:
            r.incomplete = True
    ac = Aircraft(
        name=r.string(data, "name", "", default="aircraft"),
        fuselage=fuselage, wing=wing, tail=tail, engines=tuple(engines), gear=tuple(gear),
        fuel_fraction=fuel_fraction, n_modes=n_modes, modal_damping=modal_damping,
        gravity=gravity, support=support, schemes=schemes, fatigue=fatigue,
        sources=r.string(data, "sources", "", default=""), speeds=speeds, airframe=airframe,
    )
    return ac, r.problems, r.incomplete


def _nesting_depth(data: Any) -> int:
    """Deepest nesting of tables and arrays in parsed TOML
    (:func:`epw_mmae.datafile.nesting_depth`)."""
    return nesting_depth(data)
