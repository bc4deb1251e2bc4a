"""Aircraft description: a TOML file validated into frozen dataclasses.

The description holds everything the structural model needs: the fuselage,
wing and horizontal-tail beams, the pylons and engines with their mounts, the
landing gear and the global settings (fuel fraction, number of retained modes,
modal damping).  Axes are the aircraft axes used everywhere in the package:

* ``x`` forward, ``y`` up, ``z`` to starboard (right-handed, the GOST body
  axes); the half aircraft is the starboard half, the plane of symmetry is
  ``z = 0``.

Every value is SI (m, kg, N, s, rad unless a key ends in ``_deg``).

Validation happens once, here, at the boundary: :func:`load_aircraft` and
:func:`validate` collect *every* problem (unknown key, missing value, wrong
type, negative mass or stiffness, engine station outside the span, a pylon
that does not reach the wing, ...) and raise them together in one
:class:`AircraftError`.  The numerical code downstream trusts its input.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import os
import stat
import sys
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import limits

try:
    import tomllib
except ModuleNotFoundError:     # Python 3.10: the backport (a dependency there)
    try:
        import tomli as tomllib
    except ModuleNotFoundError:
        raise ModuleNotFoundError(
            f"epw_mmae reads TOML with tomllib (Python 3.11+) or, on Python "
            f"{sys.version_info[0]}.{sys.version_info[1]}, its backport tomli, which is not "
            "installed: pip install tomli", name="tomli") from None

__all__ = [
    "Aircraft",
    "AircraftError",
    "AircraftModelError",
    "Engine",
    "FatigueSection",
    "Fuselage",
    "GearLeg",
    "LiftingSurface",
    "Mount",
    "PointMass",
    "Pylon",
    "ReleasedScheme",
    "Table",
    "example_aircraft",
    "example_path",
    "load_aircraft",
    "validate",
    "with_overrides",
]


class AircraftError(ValueError):
    """Every problem found in an aircraft description, raised together.

    Attributes
    ----------
    problems : list of str
        One line per problem, each naming the key, its value and what is
        allowed.
    """

    #: at most this many problems are kept; the rest are counted in one last line
    MAX_PROBLEMS = 100

    def __init__(self, problems: Iterable[str], source: str = "aircraft description"):
        problems = list(problems)
        n = len(problems)
        if n > self.MAX_PROBLEMS:
            problems = problems[:self.MAX_PROBLEMS] + [
                f"... and {n - self.MAX_PROBLEMS} more problem(s), not listed"]
        self.problems = problems
        self.source = source
        lines = "\n  - ".join(self.problems)
        super().__init__(f"{n} problem(s) in {source}:\n  - {lines}")

    def __reduce__(self):
        # pickled whole (e.g. from a worker process), not rebuilt from the message
        return type(self), (self.problems, self.source)


class AircraftModelError(AircraftError):
    """A validated aircraft whose model cannot be built (or would be
    meaningless): a singular mass matrix, a structure with too many or too
    few rigid-body modes, more retained modes than the structure has, ...

    Raised by :func:`epw_mmae.build_structural_model` and
    :func:`epw_mmae.statespace.build_model` with the likely cause in words;
    the numerical exception behind it is chained (``__cause__``).
    """


# --------------------------------------------------------------------------
# dataclasses
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class Table:
    """A spanwise (or lengthwise) distribution, piecewise linear in ``s``.

    Parameters
    ----------
    s : tuple of float
        Stations, increasing: fraction of the semi-span for lifting surfaces
        [1], the x coordinate for the fuselage [m].
    values : tuple of float
        Value at each station, in the unit of the quantity it describes.
    """

    s: tuple[float, ...]
    values: tuple[float, ...]

    def __call__(self, s):
        return np.interp(s, self.s, self.values)

    def integral(self, a: float, b: float, weight=None, n: int = 2001) -> float:
        """Integral of the table (times ``weight(s)``) from ``a`` to ``b``, by
        the trapezoid rule on a fine grid (the table is piecewise linear)."""
        s = np.linspace(a, b, n)
        f = self(s) if weight is None else self(s) * weight(s)
        return float(np.trapezoid(f, s))


@dataclass(frozen=True)
class PointMass:
    """A concentrated mass on the fuselage axis: ``x`` [m], ``mass`` [kg],
    pitch inertia about its own centre ``I_z`` [kg m^2]."""

    name: str
    x: float
    mass: float
    I_z: float = 0.0


@dataclass(frozen=True)
class Fuselage:
    """Fuselage beam along x on the plane of symmetry (half-aircraft values).

    Attributes
    ----------
    x_nose, x_tail : float
        Ends of the beam [m].
    y : float
        Height of the beam axis [m].
    n_elements : int
        Number of finite elements (at least; nodes are added where other
        parts attach).
    EI_vertical : Table
        Bending stiffness in the vertical plane [N m^2] over x [m] (half
        aircraft: half the real fuselage value).
    EA : Table
        Axial stiffness [N] over x [m].
    mass_per_length : Table
        Structural and systems mass per unit length [kg/m] over x [m].
    pitch_inertia_per_length : Table
        Section mass moment of inertia about the lateral axis per unit length
        [kg m] over x [m] (rotary inertia of the cross-section).
    point_masses : tuple of PointMass
        Concentrated masses (payload, systems, crew) [kg].
    """

    x_nose: float
    x_tail: float
    y: float
    n_elements: int
    EI_vertical: Table
    EA: Table
    mass_per_length: Table
    pitch_inertia_per_length: Table
    point_masses: tuple[PointMass, ...] = ()


@dataclass(frozen=True)
class LiftingSurface:
    """A wing or a horizontal tail as a straight swept beam on its elastic axis.

    The elastic axis starts at ``root`` on the plane of symmetry and runs
    outboard with sweep ``sweep_deg`` (positive aft) and dihedral
    ``dihedral_deg`` (positive up): at the projected span station
    ``z = eta * semi_span`` it is at
    ``root + z * (-tan(sweep), tan(dihedral), 1)``.

    Attributes
    ----------
    root : tuple of float
        Elastic-axis point on the plane of symmetry [m].
    sweep_deg, dihedral_deg : float
        Elastic-axis sweep and dihedral [deg].
    semi_span : float
        Projected semi-span [m].
    side_of_body : float
        Spanwise station z of the root section where the surface leaves the
        fuselage [m]; loads are reported there.
    n_elements : int
        Number of finite elements (at least).
    chord : Table
        Streamwise chord [m] over eta [1].
    ea_chord_fraction : Table
        Elastic-axis position aft of the leading edge as a fraction of chord
        [1] over eta.
    EI_vertical, EI_inplane, GJ, EA : Table
        Bending stiffness out of / in the wing plane [N m^2], torsional
        stiffness [N m^2], axial stiffness [N] over eta.
    mass_per_length : Table
        Structural mass per unit length of the elastic axis [kg/m].
    mass_offset : Table
        Distance of the mass axis forward of the elastic axis [m]
        (normal to the elastic axis, in the wing plane).
    polar_inertia_per_length : Table
        Mass moment of inertia about the mass axis per unit length [kg m].
    fuel_mass_per_length : Table
        Fuel mass per unit length with full tanks [kg/m]; scaled by the
        aircraft's fuel fraction, carried on the mass axis.
    lift_slope : float or None
        Section lift-curve slope [1/rad]; None (the default) for the
        finite-span Helmbold/DATCOM value from the aspect ratio, Mach number
        and sweep.  2π gives classical 2-D strip theory.
    n_strips : int
        Aerodynamic strips from the side of body to the tip (a uniform
        spanwise grid, independent of the finite elements).
    """

    root: tuple[float, float, float]
    sweep_deg: float
    dihedral_deg: float
    semi_span: float
    side_of_body: float
    n_elements: int
    chord: Table
    ea_chord_fraction: Table
    EI_vertical: Table
    EI_inplane: Table
    GJ: Table
    EA: Table
    mass_per_length: Table
    mass_offset: Table
    polar_inertia_per_length: Table
    fuel_mass_per_length: Table
    lift_slope: float | None = None
    n_strips: int = 16

    def axis_point(self, eta):
        """Elastic-axis point(s) [m] at span fraction(s) ``eta`` [1]."""
        eta = np.asarray(eta, dtype=float)
        z = eta * self.semi_span
        d = np.array([-math.tan(math.radians(self.sweep_deg)),
                      math.tan(math.radians(self.dihedral_deg)), 1.0])
        return np.asarray(self.root) + z[..., None] * d

    def axis_direction(self):
        """Unit vector along the elastic axis, outboard [1]."""
        d = np.array([-math.tan(math.radians(self.sweep_deg)),
                      math.tan(math.radians(self.dihedral_deg)), 1.0])
        return d / np.linalg.norm(d)


@dataclass(frozen=True)
class Pylon:
    """Pylon beam from its root on the wing to the engine attachment point.

    Attributes
    ----------
    root : tuple of float
        Pylon root point [m]; rigidly linked to the wing elastic axis at the
        same spanwise station (it must lie within a chord of the axis).
    n_elements : int
        Number of finite elements.
    EI_vertical, EI_lateral : float
        Bending stiffness in the vertical plane through the pylon axis and
        normal to it [N m^2].
    GJ, EA : float
        Torsional [N m^2] and axial [N] stiffness.
    mass_per_length : float
        Pylon mass per unit length [kg/m].
    polar_inertia_per_length : float
        Mass moment of inertia about the pylon axis per unit length [kg m].
    """

    root: tuple[float, float, float]
    n_elements: int
    EI_vertical: float
    EI_lateral: float
    GJ: float
    EA: float
    mass_per_length: float
    polar_inertia_per_length: float


@dataclass(frozen=True)
class Mount:
    """The six elastic-dissipative bonds of an engine to its pylon.

    Attributes
    ----------
    b_d : tuple of 6 float
        Stiffness b_d1..b_d6: translations along Ox1, Ox2, Ox3 [N/m], then
        rotations about Ox1, a-a (parallel to Ox2), Ox3 [N m/rad].
    d_d : tuple of 6 float
        Damping d_d1..d_d6 [N s/m] and [N m s/rad], same order.
    """

    b_d: tuple[float, float, float, float, float, float]
    d_d: tuple[float, float, float, float, float, float]


@dataclass(frozen=True)
class Engine:
    """An engine (nacelle and rotors) as a rigid body on its pylon.

    Engine axes Ox1x2x3: Ox1 up, Ox2 forward along the rotor axis,
    Ox3 = Ox1 x Ox2 (right-handed: it points inboard on the starboard wing).
    The bond reference point O_d is the pylon attachment point; the axis a-a
    is the line through it parallel to Ox2.

    Attributes
    ----------
    name : str
        ``inner`` or ``outer`` in the example; any identifier in general.
    attach : tuple of float
        Attachment point O_d (pylon tip) [m].
    l_x1 : float
        Distance of the centre of mass below O_d, along -Ox1 [m].
    l_x2 : float
        Distance of the centre of mass forward of O_d, along Ox2 [m].
    mass : float
        Installed engine and nacelle mass [kg].
    inertia : tuple of 3 float
        Principal moments of inertia about the centre of mass about Ox1 (yaw),
        Ox2 (roll, rotor axis), Ox3 (pitch) [kg m^2].
    H_p : float
        Kinetic moment of the rotors about +Ox2 [N m s] (right-hand rule).
    mount : Mount
        The original (production) bonds.
    nacelle_length, nacelle_diameter : float
        Nacelle size for its lifting surfaces [m].
    pylon : Pylon
    """

    name: str
    attach: tuple[float, float, float]
    l_x1: float
    l_x2: float
    mass: float
    inertia: tuple[float, float, float]
    H_p: float
    mount: Mount
    nacelle_length: float
    nacelle_diameter: float
    pylon: Pylon

    @property
    def cm(self) -> np.ndarray:
        """Centre of mass [m]: l_x1 below and l_x2 forward of O_d."""
        return np.asarray(self.attach) + np.array([self.l_x2, -self.l_x1, 0.0])


@dataclass(frozen=True)
class GearLeg:
    """A landing-gear leg on the fuselage, linearised about the static point.

    Half-aircraft values: the nose leg on the plane of symmetry carries half
    its real stiffness.

    Attributes
    ----------
    name : str
        ``nose`` or ``main`` (the runway input each leg sees).
    x : float
        Axle station [m].
    oleo_stiffness : float
        Linearised shock-absorber stiffness [N/m].
    oleo_damping : float
        Linearised shock-absorber damping [N s/m].
    tyre_stiffness : float
        Radial stiffness of the tyres of the leg [N/m].
    unsprung_mass : float
        Wheels, axles and oleo piston [kg].
    """

    name: str
    x: float
    oleo_stiffness: float
    oleo_damping: float
    tyre_stiffness: float
    unsprung_mass: float


@dataclass(frozen=True)
class ReleasedScheme:
    """A released-mount scheme of the paper: one bond softened with an
    added spring and damper.

    Attributes
    ----------
    bond : int
        The released bond, 1..6 (4: about Ox1, figure 1; 5: about a-a,
        figure 2).
    b : float
        Default stiffness of the added spring [N m/rad] (the tune study
        finds the best one).
    d : float
        Default damping of the added damper [N m s/rad].
    """

    bond: int
    b: float
    d: float


@dataclass(frozen=True)
class FatigueSection:
    """Wing panels at a load section for the fatigue study.

    Panel stress from the section bending moment: σ = M_x / W (lower panel
    in tension under up-bending, upper in compression; the spectral method
    uses stress amplitudes, so the sign does not matter).

    Attributes
    ----------
    section : str
        Load section (e.g. ``outer.wing_section``).
    W_lower, W_upper : float
        Section moduli of the lower and upper panels about the neutral
        axis [m^3].
    k_lower, k_upper : float
        Basquin exponents of the panels' detail S-N curves [1].
    S_a_lower, S_a_upper : float
        Stress amplitude at ``N_ref`` cycles of those curves [Pa].
    N_ref : float
        Reference cycles of the S-N curves [1].
    turbulence_hours, taxi_hours : float
        Service profile: hours of flight in turbulence and of taxi per
        design life [h].
    turbulence_sigma : float
        RMS vertical gust velocity of the turbulence regime [m/s].
    runway_roughness : float
        Houbolt roughness coefficient A of the taxi regime [m].
    """

    section: str
    W_lower: float
    W_upper: float
    k_lower: float
    k_upper: float
    S_a_lower: float
    S_a_upper: float
    N_ref: float
    turbulence_hours: float
    taxi_hours: float
    turbulence_sigma: float
    runway_roughness: float


@dataclass(frozen=True)
class Aircraft:
    """A validated aircraft description (half aircraft, symmetric case).

    Attributes
    ----------
    name : str
    fuselage : Fuselage
    wing : LiftingSurface
    tail : LiftingSurface or None
        Horizontal tail (optional).
    engines : tuple of Engine
        May be empty (a clean wing).
    gear : tuple of GearLeg
    fuel_fraction : float
        Wing fuel as a fraction of full tanks [1], 0..1.
    n_modes : int
        Elastic base modes retained [1] (the rigid plunge and pitch modes in
        flight come on top).
    modal_damping : float
        Structural damping ratio of every elastic base mode [1].
    gravity : float
        Acceleration of gravity [m/s^2].
    support : str
        ``free`` (the free aircraft, the default) or ``clamped`` (the
        fuselage held fixed: a cantilevered wing, e.g. for validation
        against classical wing flutter cases).
    schemes : dict of str -> ReleasedScheme
        The named released-mount schemes (``fig1``, ``fig2``).
    fatigue : FatigueSection or None
        Panel data for the fatigue study.
    sources : str
        Free text: where the numbers come from.
    """

    name: str
    fuselage: Fuselage
    wing: LiftingSurface
    tail: LiftingSurface | None
    engines: tuple[Engine, ...]
    gear: tuple[GearLeg, ...]
    fuel_fraction: float
    n_modes: int
    modal_damping: float
    gravity: float
    support: str = "free"
    schemes: Mapping[str, ReleasedScheme] = field(default_factory=dict)
    fatigue: FatigueSection | None = None
    sources: str = ""

    def engine(self, name: str) -> Engine:
        """The engine called ``name``."""
        for e in self.engines:
            if e.name == name:
                return e
        raise KeyError(f"no engine {name!r}; engines are {[e.name for e in self.engines]}")

    @property
    def engine_names(self) -> tuple[str, ...]:
        return tuple(e.name for e in self.engines)

    @property
    def wheelbase(self) -> float:
        """Distance from the nose gear to the main gear [m] (0 without gear)."""
        x = {g.name: g.x for g in self.gear}
        return float(x["nose"] - x["main"]) if {"nose", "main"} <= set(x) else 0.0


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
        allowed = set(allowed)
        for k in d:
            if k not in allowed:
                self.problem(f"{path}{_key(k)}: unknown key "
                             f"(allowed: {', '.join(sorted(allowed))})")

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
             "schemes", "fatigue")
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
        l_x1=r.number(e, "l_x1", p, lo=0.0),
        l_x2=r.number(e, "l_x2", p, lo=0.0),
        mass=r.number(e, "mass", p, lo=0.0, lo_open=True, hi=MASS_MAX),
        inertia=r.vector(e, "inertia", p, 3, lo=0.0, lo_open=True),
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
        oleo_stiffness=r.number(g, "oleo_stiffness", p, lo=0.0, lo_open=True,
                                hi=limits.B_D_MAX),
        oleo_damping=r.number(g, "oleo_damping", p, lo=0.0, hi=limits.D_D_MAX),
        tyre_stiffness=r.number(g, "tyre_stiffness", p, lo=0.0, lo_open=True,
                                hi=limits.B_D_MAX),
        unsprung_mass=r.number(g, "unsprung_mass", p, lo=0.0, lo_open=True, hi=MASS_MAX),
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
        pos = {"lo": 0.0, "lo_open": True}
        fatigue = FatigueSection(
            section=r.string(fd, "section", "fatigue."),
            W_lower=r.number(fd, "W_lower", "fatigue.", **pos),
            W_upper=r.number(fd, "W_upper", "fatigue.", **pos),
            k_lower=r.number(fd, "k_lower", "fatigue.", lo=1.0, hi=20.0),
            k_upper=r.number(fd, "k_upper", "fatigue.", lo=1.0, hi=20.0),
            S_a_lower=r.number(fd, "S_a_lower", "fatigue.", **pos),
            S_a_upper=r.number(fd, "S_a_upper", "fatigue.", **pos),
            N_ref=r.number(fd, "N_ref", "fatigue.", **pos),
            turbulence_hours=r.number(fd, "turbulence_hours", "fatigue.", lo=0.0),
            taxi_hours=r.number(fd, "taxi_hours", "fatigue.", lo=0.0),
            turbulence_sigma=r.number(fd, "turbulence_sigma", "fatigue.", **pos),
            runway_roughness=r.number(fd, "runway_roughness", "fatigue.", **pos),
        )
    return fatigue


def _parse(data: Mapping[str, Any]) -> tuple[Aircraft, list[str], bool]:
    """(aircraft, problems, incomplete): the aircraft as read, with NaN or
    other placeholders where a value is missing or of the wrong type
    (``incomplete``)."""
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
    ac = Aircraft(
        name=r.string(data, "name", "", default="aircraft"),
        fuselage=fuselage, wing=wing, tail=tail, engines=tuple(engines), gear=tuple(gear),
        fuel_fraction=fuel_fraction, n_modes=n_modes, modal_damping=modal_damping,
        gravity=gravity, support=support, schemes=schemes, fatigue=fatigue,
        sources=r.string(data, "sources", "", default=""),
    )
    return ac, r.problems, r.incomplete


# --------------------------------------------------------------------------
# checks that span several parts (also run after overrides)
# --------------------------------------------------------------------------


def _distance_to_axis(surface: LiftingSurface, p: np.ndarray) -> tuple[float, float]:
    """(span fraction, distance [m]) of the elastic-axis point nearest to p."""
    r0 = np.asarray(surface.root)
    d = surface.axis_direction()
    L = surface.semi_span * np.linalg.norm(
        [math.tan(math.radians(surface.sweep_deg)), math.tan(math.radians(surface.dihedral_deg)), 1.0])
    t = float(np.dot(p - r0, d))
    eta = t / L
    dist = float(np.linalg.norm(p - (r0 + t * d)))
    return eta, dist


#: attachment points may lie this fraction of the semi-span outboard of the tip [1]
SPAN_TOLERANCE = 0.05
#: a pylon (root to attachment point) is at most this many local wing chords long [1]
PYLON_MAX_CHORDS = 2.0
#: a pylon is at least this long [m]
PYLON_MIN_LENGTH = 0.1


def _nonfinite(obj: Any, path: str = "") -> list[str]:
    """Problems for every number in ``obj`` (an Aircraft or a part of it) that
    is not finite, by key path; an explicit stack, no recursion."""
    problems = []
    stack = [(obj, path)]
    while stack:
        v, p = stack.pop()
        if isinstance(v, bool) or v is None or isinstance(v, str):
            continue
        if isinstance(v, int):
            continue                  # any size: Python integers are exact
        if isinstance(v, float):
            if not math.isfinite(v):
                problems.append(f"{p}: {v!r} is not finite")
        elif isinstance(v, Table):
            for k, x in enumerate(v.values):
                stack.append((x, f"{p}[{k}]"))
            for k, x in enumerate(v.s):
                stack.append((x, f"{p} stations[{k}]"))
        elif dataclasses.is_dataclass(v):
            for fld in dataclasses.fields(v):
                if fld.name not in ("name", "sources", "section"):
                    stack.append((getattr(v, fld.name), f"{p}.{fld.name}" if p else fld.name))
        elif isinstance(v, Mapping):
            for k, x in v.items():
                stack.append((x, f"{p}.{k}" if p else str(k)))
        elif isinstance(v, (tuple, list)):
            if p == "engines" or p == "gear":
                for x in v:
                    stack.append((x, f"{p}.{getattr(x, 'name', '?')}"))
            else:
                for k, x in enumerate(v):
                    stack.append((x, f"{p}[{k}]"))
    return problems[::-1]


def _surface_checks(s: LiftingSurface, nm: str, f: Fuselage) -> list[str]:
    """Problems of the wing or tail ``s`` (called ``nm``): its root on the
    fuselage and the plane of symmetry, the side of body within the span, the
    mass axis within the chord at every station."""
    problems = []
    if not f.x_tail <= s.root[0] <= f.x_nose:
        problems.append(f"{nm}.root: x = {s.root[0]} m is not on the fuselage "
                        f"(allowed: {f.x_tail} .. {f.x_nose} m)")
    if abs(s.root[2]) > 1e-9:
        problems.append(f"{nm}.root: z = {s.root[2]} m must be 0 (the plane of symmetry)")
    if not 0.0 <= s.side_of_body < s.semi_span:
        problems.append(f"{nm}.side_of_body: {s.side_of_body} m is out of range "
                        f"(allowed: 0 .. {s.semi_span} m, the semi-span)")
    # the mass axis lies within the chord: from the leading edge, a fraction
    # ea of the chord forward of the elastic axis, to the trailing edge
    for k, eta in enumerate(s.mass_offset.s):
        c, ea, off = float(s.chord(eta)), float(s.ea_chord_fraction(eta)), s.mass_offset.values[k]
        if not -(1.0 - ea) * c <= off <= ea * c:
            problems.append(f"{nm}.mass_offset[{k}]: {off} m at span fraction {eta:g} puts the "
                            f"mass axis outside the chord (allowed: {-(1.0 - ea) * c:.4g} .. "
                            f"{ea * c:.4g} m, trailing to leading edge of the {c:.4g} m chord)")
    return problems


def _engine_checks(e: Engine, w: LiftingSurface) -> list[str]:
    """Problems of engine ``e`` on the wing ``w``: the ranges overrides can
    change, the inertia against the nacelle's size, the mount bounds, and
    the geometry of its pylon (see :func:`check`)."""
    problems = []
    p = f"engines.{e.name}."
    for k, v in (("l_x1", e.l_x1), ("l_x2", e.l_x2)):
        if not 0.0 <= v <= 20.0:
            problems.append(f"{p}{k}: {v!r} is out of range (allowed: 0 .. 20 m)")
    if not e.mass > 0:
        problems.append(f"{p}mass: {e.mass!r} is out of range (allowed: > 0 kg)")
    # a rigid body's radius of gyration lies within its size, and is not
    # a vanishing part of it
    size = max(e.nacelle_length, e.nacelle_diameter)
    r_min = GYRATION_MIN_FRACTION * min(e.nacelle_length, e.nacelle_diameter)
    i_min, i_max = e.mass * r_min * r_min, e.mass * size * size
    for k, v in enumerate(e.inertia):
        if not i_min <= v <= i_max:
            problems.append(f"{p}inertia[{k}]: {v!r} is out of range (allowed: {i_min:.4g} .. "
                            f"{i_max:.4g} kg m2: a radius of gyration from "
                            f"{100 * GYRATION_MIN_FRACTION:g} % of the smallest nacelle size "
                            f"to the largest, {size:g} m)")
    if not abs(e.H_p) <= limits.H_P_MAX:
        problems.append(f"{p}H_p: {e.H_p!r} is out of range "
                        f"(allowed: -{limits.H_P_MAX:g} .. {limits.H_P_MAX:g} N m s)")
    for k in range(6):
        if not B_D_MIN <= e.mount.b_d[k] <= limits.B_D_MAX:
            problems.append(f"{p}mount.b_d[{k}] (b_d{k + 1}): {e.mount.b_d[k]!r} is out of "
                            f"range (allowed: {B_D_MIN:g} .. {limits.B_D_MAX:g})")
        if not 0.0 <= e.mount.d_d[k] <= limits.D_D_MAX:
            problems.append(f"{p}mount.d_d[{k}] (d_d{k + 1}): {e.mount.d_d[k]!r} is out of "
                            f"range (allowed: 0 .. {limits.D_D_MAX:g})")
    # where the pylon root and the attachment point are across the span
    z_max = w.semi_span * (1.0 + SPAN_TOLERANCE)
    off_span = False
    for key, pt in (("pylon.root", e.pylon.root), ("attach", e.attach)):
        z = pt[2]
        if z < 0.0:
            off_span = True
            problems.append(f"{p}{key}: z = {z:g} m is on the port side, {-z:.2f} m across the "
                            "plane of symmetry (allowed: z >= 0: the model is the starboard half)")
        elif z > z_max:
            off_span = True
            problems.append(f"{p}{key}: z = {z:g} m is {z - w.semi_span:.2f} m outboard of the "
                            f"wing tip at z = {w.semi_span:g} m, outside the span (allowed: "
                            f"0 .. {z_max:.2f} m, the semi-span plus {100 * SPAN_TOLERANCE:g} %)")
    root = np.asarray(e.pylon.root)
    eta, dist = _distance_to_axis(w, root)
    side = w.side_of_body / w.semi_span
    chord = None
    if not side < eta < 1.0:
        if not off_span:
            problems.append(f"{p}pylon.root: {list(e.pylon.root)} is at span fraction {eta:.3f} "
                            f"of the wing, outside the span (allowed: {side:.3f} .. 1, outboard "
                            "of the side of body)")
    else:
        chord = float(w.chord(eta))
        if dist > chord:
            problems.append(f"{p}pylon.root: {list(e.pylon.root)} is {dist:.2f} m from the "
                            f"wing elastic axis: the pylon does not reach the wing (allowed: "
                            f"within one local chord, {chord:.2f} m)")
    length = float(np.linalg.norm(np.asarray(e.attach) - root))
    if length < PYLON_MIN_LENGTH:
        problems.append(f"{p}attach: {list(e.attach)} is less than {PYLON_MIN_LENGTH} m from the "
                        f"pylon root {list(e.pylon.root)} (the pylon needs a length)")
    elif chord is not None and not off_span and length > PYLON_MAX_CHORDS * chord:
        problems.append(f"{p}attach: {list(e.attach)} is {length:.2f} m from the pylon root "
                        f"{list(e.pylon.root)}, a pylon longer than {PYLON_MAX_CHORDS:g} local "
                        f"wing chords (allowed: {PYLON_MIN_LENGTH} .. "
                        f"{PYLON_MAX_CHORDS * chord:.2f} m)")
    return problems


def node_estimate(ac: Aircraft) -> dict[str, int]:
    """Upper bound of the finite-element nodes of each part (the model
    merges coincident stations, so it may have fewer)."""
    f, w, t = ac.fuselage, ac.wing, ac.tail
    n = {"fuselage": f.n_elements + 1 + len(f.EI_vertical.s) + len(f.mass_per_length.s) + 2
         + len(ac.gear) + len(f.point_masses),
         "wing": w.n_elements + 1 + len(w.chord.s) + len(w.EI_vertical.s) + 1 + len(ac.engines)}
    if t is not None:
        n["tail"] = t.n_elements + 1 + len(t.chord.s) + len(t.EI_vertical.s) + 1
    if ac.engines:
        n["pylons"] = sum(e.pylon.n_elements + 1 for e in ac.engines)
    if ac.gear:
        n["gear"] = len(ac.gear)
    return n


def check(ac: Aircraft) -> list[str]:
    """Problems that involve several parts; empty when the aircraft is sound.

    Scalar ranges are checked when the file is read; this checks that every
    number is finite, geometry and consistency, and the values that
    overrides can change (so it also vets an Aircraft built in code).

    Geometry: the wing and tail roots on the plane of symmetry and on the
    fuselage; each surface's mass axis within its chord; each pylon root on
    the wing within a local chord of its elastic axis, outboard of the side
    of body; pylon roots and engine attachment points on the starboard side
    (z >= 0) and within the span (z up to the semi-span plus
    ``SPAN_TOLERANCE``); each pylon between ``PYLON_MIN_LENGTH`` [m] and
    ``PYLON_MAX_CHORDS`` local chords long.
    """
    problems = _nonfinite(ac)
    if problems:
        return problems      # the checks below compare numbers
    if not 0.0 <= ac.fuel_fraction <= 1.0:
        problems.append(f"fuel_fraction: {ac.fuel_fraction!r} is out of range (allowed: 0 .. 1)")
    if not (isinstance(ac.n_modes, int) and 1 <= ac.n_modes <= limits.N_MODES_MAX):
        problems.append(f"n_modes: {_show(ac.n_modes)} is out of range "
                        f"(allowed: integer 1 .. {limits.N_MODES_MAX})")
    if not 0.0 <= ac.modal_damping <= 0.5:
        problems.append(f"modal_damping: {ac.modal_damping!r} is out of range (allowed: 0 .. 0.5)")
    w, f = ac.wing, ac.fuselage
    for s, nm in ((w, "wing"), (ac.tail, "tail")):
        if s is not None:
            problems += _surface_checks(s, nm, f)
    nodes = node_estimate(ac)
    if sum(nodes.values()) > MODEL_MAX_NODES:
        parts = ", ".join(f"{k} {v}" for k, v in nodes.items())
        problems.append(f"n_elements: the model would have up to {sum(nodes.values())} "
                        f"finite-element nodes ({parts}), more than the {MODEL_MAX_NODES} "
                        "allowed (reduce the n_elements of the fuselage, wing, tail or pylons)")
    names = [e.name for e in ac.engines]
    for n in sorted(set(names)):
        if names.count(n) > 1:
            problems.append(f"engines.{n}.name: {n!r} is used by {names.count(n)} engines "
                            "(names must be unique)")
    if w.semi_span > 0:
        for e in ac.engines:
            problems += _engine_checks(e, w)
    legs = [g.name for g in ac.gear]
    for g in ac.gear:
        if not f.x_tail <= g.x <= f.x_nose:
            problems.append(f"gear.{g.name}.x: {g.x} m is outside the fuselage "
                            f"(allowed: {f.x_tail} .. {f.x_nose} m)")
        if g.name not in ("nose", "main"):
            problems.append(f"gear.{g.name}.name: {_show(g.name)} is not allowed "
                            "(allowed: nose, main)")
    for n in ("nose", "main"):
        if legs.count(n) > 1:
            problems.append(f"gear.{n}: {legs.count(n)} legs are named {n!r} (allowed: one nose "
                            "and one main leg; the main leg stands for all main struts of the "
                            "side)")
    if ac.fatigue is not None:
        allowed = (["wing_root"] + [f"{e.name}.wing_section" for e in ac.engines]
                   + [f"{e.name}.pylon_root" for e in ac.engines])
        if ac.fatigue.section not in allowed:
            problems.append(f"fatigue.section: {_show(ac.fatigue.section)} is not a load section "
                            f"(allowed: {', '.join(allowed)})")
    for k, s in ac.schemes.items():
        if not (B_D_MIN <= s.b <= limits.B_D_MAX and 0.0 <= s.d <= limits.D_D_MAX):
            problems.append(f"schemes.{k}: b = {s.b}, d = {s.d} are out of range (allowed: "
                            f"b {B_D_MIN:g} .. {limits.B_D_MAX:g}, d 0 .. {limits.D_D_MAX:g})")
    return problems


def validate(ac: Aircraft, source: str = "aircraft description") -> Aircraft:
    """Return ``ac`` if it is sound, else raise :class:`AircraftError` with
    every problem."""
    problems = check(ac)
    if problems:
        raise AircraftError(problems, source)
    return ac


def _problem_key(problem: str) -> str:
    return problem.split(":", 1)[0].split(" ", 1)[0]


def parse_aircraft(data: Mapping[str, Any], source: str = "aircraft description") -> Aircraft:
    """Validate a parsed TOML mapping into an :class:`Aircraft`.

    Raises
    ------
    AircraftError
        With every problem: those of the values as read and, unless a value
        is missing or unreadable, those of the checks across parts
        (:func:`check`) on the keys not already named.
    """
    depth = _nesting_depth(data)
    if depth > limits.TOML_MAX_DEPTH:
        raise AircraftError([(f"aircraft: nests {depth} levels deep "
                             f"(allowed: {limits.TOML_MAX_DEPTH})")], source)
    ac, problems, incomplete = _parse(data)
    if not incomplete and not _nonfinite(ac):
        named = [_problem_key(p) for p in problems]
        try:
            more = check(ac)
        except (ArithmeticError, ValueError):
            # values out of range (already reported) can break a check that
            # trusts them; the checks run in full once they are fixed
            if not problems:
                raise
            more = []
        problems += [p for p in more
                     if not any(k.startswith(_problem_key(p)) or _problem_key(p).startswith(k)
                                for k in named)]
    if problems:
        raise AircraftError(problems, source)
    return ac


# --------------------------------------------------------------------------
# reading the file: a bounded, non-blocking read of a regular UTF-8 file
# --------------------------------------------------------------------------

_FILE_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"),
               (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
               (stat.S_ISSOCK, "a socket"))


def _file_kind(mode: int) -> str:
    """What a non-regular file is, in words (``a FIFO``, ``a directory``, ...)."""
    for test, name in _FILE_KINDS:
        if test(mode):
            return name
    return "a special file"


def _size_words(n_bytes: int) -> str:
    """A size in words: ``5 MB``, ``20 kB``, ``312 bytes`` (decimal units)."""
    if n_bytes >= 1_000_000:
        return f"{n_bytes / 1e6:.3g} MB"
    if n_bytes >= 1000:
        return f"{n_bytes / 1e3:.3g} kB"
    return f"{n_bytes} bytes"


def _too_large(n_bytes: int | None) -> str:
    lim = limits.AIRCRAFT_FILE_MAX_BYTES
    size = (f"is {_size_words(n_bytes)} ({n_bytes} bytes)" if n_bytes is not None
            else f"is more than {lim} bytes")
    return f"{size}, larger than the {_size_words(lim)} limit ({lim} bytes)"


def _read_text(path: Path) -> str:
    """The text of an aircraft file, read safely.

    Only a regular file is opened (checked with ``stat`` before opening, and
    on the open descriptor, opened non-blocking so that a FIFO swapped in
    between cannot block); at most ``limits.AIRCRAFT_FILE_MAX_BYTES`` + 1
    bytes are read; the bytes must be UTF-8 text without NUL characters.

    Raises
    ------
    AircraftError
        One problem naming the file and the cause.
    """
    name = str(path)
    lim = limits.AIRCRAFT_FILE_MAX_BYTES

    def fail(cause: str) -> AircraftError:
        return AircraftError([f"aircraft: {name!r} {cause}"], name)

    try:
        st = os.stat(path)
    except (OSError, ValueError) as exc:      # ValueError: a NUL character in the path
        raise fail(f"cannot be read ({getattr(exc, 'strerror', None) or exc})") from None
    if not stat.S_ISREG(st.st_mode):
        raise fail(f"is {_file_kind(st.st_mode)}, not a regular file")
    if st.st_size > lim:
        raise fail(_too_large(st.st_size))
    flags = (os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
             | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_BINARY", 0))
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        raise fail(f"cannot be read ({exc.strerror or exc})") from None
    chunks = []
    try:
        st = os.fstat(fd)     # the file opened, which may not be the one checked above
        if not stat.S_ISREG(st.st_mode):
            raise fail(f"is {_file_kind(st.st_mode)}, not a regular file")
        if st.st_size > lim:
            raise fail(_too_large(st.st_size))
        remaining = lim + 1
        while remaining > 0:
            chunk = os.read(fd, min(remaining, 1 << 16))
            if not chunk:
                break
            chunks.append(chunk)
            remaining -= len(chunk)
    except OSError as exc:
        raise fail(f"cannot be read ({exc.strerror or exc})") from None
    finally:
        os.close(fd)
    raw = b"".join(chunks)
    if len(raw) > lim:
        raise fail(_too_large(None))
    nul = raw.find(b"\0")
    if nul >= 0:
        raise fail(f"is not UTF-8 text (binary?): a NUL byte at offset {nul}")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise fail(f"is not UTF-8 text (binary?): byte 0x{raw[exc.start]:02x} at offset "
                   f"{exc.start} is not valid UTF-8") from None


def _bracket_depth(text: str) -> int:
    """Deepest nesting of ``[`` and ``{`` in TOML text, outside strings and
    comments (used to put a number on a file too deep for the parser)."""
    depth = deepest = 0
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c == "#":
            j = text.find("\n", i)
            i = n if j < 0 else j
        elif c in "\"'":
            quote = c * 3 if text.startswith(c * 3, i) else c
            i += len(quote)
            while i < n and not text.startswith(quote, i):
                if c == '"' and text[i] == "\\":
                    i += 1              # an escape in a basic string
                elif len(quote) == 1 and text[i] == "\n":
                    break               # an unterminated one-line string
                i += 1
            i += len(quote) - 1
        elif c in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif c in "]}":
            depth = max(depth - 1, 0)
        i += 1
    return deepest


def _nesting_depth(data: Any) -> int:
    """Deepest nesting of tables and arrays in parsed TOML (the document
    itself is level 0, ``a = [[1]]`` is 2), with an explicit stack: any depth
    is measured without recursion."""
    deepest = 0
    stack = [(data, 0)]
    while stack:
        v, d = stack.pop()
        deepest = max(deepest, d)
        for x in (v.values() if isinstance(v, dict) else v):
            if isinstance(x, (dict, list)):
                stack.append((x, d + 1))
    return deepest


def _parse_toml(text: str, name: str) -> dict:
    """Parse TOML text, its nesting at most ``limits.TOML_MAX_DEPTH`` levels.

    Raises
    ------
    AircraftError
        One problem naming the file and the cause.
    """
    lim = limits.TOML_MAX_DEPTH

    def fail(cause: str) -> AircraftError:
        return AircraftError([f"aircraft: {name!r} {cause}"], name)

    try:
        data = tomllib.loads(text)
    except RecursionError:
        depth = _bracket_depth(text)
        raise fail(f"nests {depth} levels deep (allowed: {lim})" if depth > lim else
                   f"nests too deeply for the TOML reader (allowed: {lim} levels)") from None
    except MemoryError:
        raise fail("is too large or too deeply nested to read (out of memory)") from None
    except ValueError as exc:     # TOMLDecodeError, or an integer of more than 4300 digits
        bom = (": it starts with a byte-order mark (save it as UTF-8 without BOM)"
               if text.startswith("\ufeff") else "")
        raise fail(f"is not valid TOML ({exc}){bom}") from None
    depth = _nesting_depth(data)
    if depth > lim:
        raise fail(f"nests {depth} levels deep (allowed: {lim})")
    return data


def load_aircraft(path: str | Path | None = None) -> Aircraft:
    """Read and validate an aircraft file.

    Parameters
    ----------
    path : str or Path, optional
        A TOML file; ``None`` or ``""`` for the built-in example
        (An-124-class half aircraft).  It must be a regular file (not a
        directory, FIFO or device) of at most
        ``limits.AIRCRAFT_FILE_MAX_BYTES`` bytes of UTF-8 text, nested at
        most ``limits.TOML_MAX_DEPTH`` levels deep.

    Raises
    ------
    AircraftError
        With every problem found, including an unreadable file.
    """
    if path is None or str(path) == "":
        return example_aircraft()
    p = Path(path)
    data = _parse_toml(_read_text(p), str(p))
    return parse_aircraft(data, str(p))


def example_path() -> Path:
    """Path of the built-in example aircraft file."""
    # relative to this file, not importlib.resources by package name: the FMU
    # loads the package under a private name of its own (fmu_src/EnginePylonWing.py)
    return Path(__file__).resolve().parent / "data" / "an124.toml"


def example_aircraft() -> Aircraft:
    """The built-in An-124-class example (half aircraft, symmetric case)."""
    data = tomllib.loads(example_path().read_text(encoding="utf-8"))
    return parse_aircraft(data, "built-in example an124.toml")


def with_overrides(ac: Aircraft, *, fuel_fraction: float | None = None, n_modes: int | None = None,
                   engines: Mapping[str, Mapping[str, float]] | None = None) -> Aircraft:
    """A copy of ``ac`` with run-time settings changed, validated again.

    Parameters
    ----------
    fuel_fraction : float, optional
        Wing fuel fraction [1].
    n_modes : int, optional
        Retained elastic base modes.
    engines : mapping, optional
        ``{engine name: {"l_x1": ..., "l_x2": ..., "H_p": ..., "mass": ...}}``
        [m, m, N m s, kg].
    """
    changes = {}
    problems = []

    def number(name: str, v) -> float:
        try:
            return float(v)
        except (TypeError, ValueError, OverflowError):
            problems.append(f"{name}: {_show(v)} is not a number")
            return float("nan")

    if fuel_fraction is not None:
        changes["fuel_fraction"] = number("fuel_fraction", fuel_fraction)
    if n_modes is not None:
        changes["n_modes"] = n_modes
    if engines:
        new = []
        names = {e.name for e in ac.engines}
        for name in engines:
            if name not in names:
                problems.append(f"engines.{name}: no such engine (engines: {sorted(names)})")
        for e in ac.engines:
            ch = dict(engines.get(e.name, {}))
            bad = set(ch) - {"l_x1", "l_x2", "H_p", "mass"}
            for k in bad:
                problems.append(f"engines.{e.name}.{k}: cannot be overridden "
                                "(allowed: l_x1, l_x2, H_p, mass)")
                ch.pop(k)
            new.append(dataclasses.replace(
                e, **{k: number(f"engines.{e.name}.{k}", v) for k, v in ch.items()}))
        changes["engines"] = tuple(new)
    out = dataclasses.replace(ac, **changes)
    named = [_problem_key(p) for p in problems]
    problems += [p for p in check(out) if _problem_key(p) not in named]
    if problems:
        raise AircraftError(problems, "run-time settings")
    return out
