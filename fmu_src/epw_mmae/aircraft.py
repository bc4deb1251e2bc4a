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
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

__all__ = [
    "AircraftError",
    "Table",
    "PointMass",
    "Fuselage",
    "LiftingSurface",
    "Pylon",
    "Mount",
    "Engine",
    "GearLeg",
    "ReleasedScheme",
    "FatigueSection",
    "Aircraft",
    "load_aircraft",
    "example_aircraft",
    "example_path",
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

    def __init__(self, problems: Iterable[str], source: str = "aircraft description"):
        self.problems = list(problems)
        lines = "\n  - ".join(self.problems)
        super().__init__(f"{len(self.problems)} problem(s) in {source}:\n  - {lines}")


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


class _Reader:
    """Reads typed values out of nested dicts, recording problems by key path."""

    def __init__(self):
        self.problems: list[str] = []

    def problem(self, msg: str):
        self.problems.append(msg)

    def table(self, d: Mapping, key: str, path: str) -> dict:
        v = d.get(key)
        if v is None:
            self.problem(f"{path}{key}: missing (a table is required)")
            return {}
        if not isinstance(v, dict):
            self.problem(f"{path}{key}: {v!r} is not a table")
            return {}
        return v

    def unknown(self, d: Mapping, allowed: Iterable[str], path: str):
        allowed = set(allowed)
        for k in d:
            if k not in allowed:
                self.problem(f"{path}{k}: unknown key (allowed: {', '.join(sorted(allowed))})")

    def number(self, d: Mapping, key: str, path: str, *, default=None, lo=None, hi=None,
               lo_open=False, required=True) -> float:
        if key not in d:
            if default is not None or not required:
                return default
            self.problem(f"{path}{key}: missing (a number is required)")
            return float("nan")
        v = d[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.problem(f"{path}{key}: {v!r} is not a number")
            return float("nan")
        v = float(v)
        self._range(v, f"{path}{key}", lo, hi, lo_open)
        return v

    def integer(self, d: Mapping, key: str, path: str, *, default=None, lo=None, hi=None) -> int:
        if key not in d:
            if default is not None:
                return default
            self.problem(f"{path}{key}: missing (an integer is required)")
            return 0
        v = d[key]
        if isinstance(v, bool) or not isinstance(v, int):
            self.problem(f"{path}{key}: {v!r} is not an integer")
            return 0
        self._range(v, f"{path}{key}", lo, hi, False)
        return int(v)

    def string(self, d: Mapping, key: str, path: str, *, default=None) -> str:
        if key not in d:
            if default is not None:
                return default
            self.problem(f"{path}{key}: missing (a string is required)")
            return ""
        v = d[key]
        if not isinstance(v, str):
            self.problem(f"{path}{key}: {v!r} is not a string")
            return ""
        return v

    def vector(self, d: Mapping, key: str, path: str, n: int, *, lo=None, default=None):
        if key not in d:
            if default is not None:
                return tuple(default)
            self.problem(f"{path}{key}: missing (a list of {n} numbers is required)")
            return tuple([float("nan")] * n)
        v = d[key]
        if (not isinstance(v, list) or len(v) != n
                or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in v)):
            self.problem(f"{path}{key}: {v!r} is not a list of {n} numbers")
            return tuple([float("nan")] * n)
        out = tuple(float(x) for x in v)
        if lo is not None:
            for i, x in enumerate(out):
                self._range(x, f"{path}{key}[{i}]", lo, None, False)
        return out

    def tab(self, d: Mapping, key: str, path: str, s: tuple, *, lo=None, lo_open=False,
            default=None) -> Table:
        """A distribution: a number (constant) or a list matching the stations."""
        if key not in d:
            if default is not None:
                return Table(s, tuple([float(default)] * len(s)))
            self.problem(f"{path}{key}: missing (a number or a list of {len(s)} numbers)")
            return Table(s, tuple([float("nan")] * len(s)))
        v = d[key]
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            vals = tuple([float(v)] * len(s))
        elif (isinstance(v, list) and len(v) == len(s)
              and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)):
            vals = tuple(float(x) for x in v)
        else:
            self.problem(f"{path}{key}: {v!r} is neither a number nor a list of "
                         f"{len(s)} numbers (one per station)")
            return Table(s, tuple([float("nan")] * len(s)))
        for i, x in enumerate(vals):
            self._range(x, f"{path}{key}[{i}]", lo, None, lo_open)
        return Table(s, vals)

    def _range(self, v, name, lo, hi, lo_open):
        if not math.isfinite(v):
            self.problem(f"{name}: {v!r} is not finite")
            return
        if lo is not None and (v < lo or (lo_open and v == lo)):
            self.problem(f"{name}: {v!r} is out of range (allowed: {'>' if lo_open else '>='} {lo}"
                         + (f" and <= {hi})" if hi is not None else ")"))
        elif hi is not None and v > hi:
            self.problem(f"{name}: {v!r} is out of range (allowed: <= {hi})")

    def stations(self, d: Mapping, key: str, path: str, lo: float, hi: float) -> tuple:
        v = d.get(key)
        if (not isinstance(v, list) or len(v) < 2
                or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in v)):
            self.problem(f"{path}{key}: {v!r} must be a list of at least 2 increasing numbers")
            return (lo, hi)
        s = tuple(float(x) for x in v)
        if any(b <= a for a, b in zip(s, s[1:])):
            self.problem(f"{path}{key}: {list(s)} must be strictly increasing")
        if abs(s[0] - lo) > 1e-9 * max(1.0, abs(lo)) or abs(s[-1] - hi) > 1e-9 * max(1.0, abs(hi)):
            self.problem(f"{path}{key}: {list(s)} must run from {lo} to {hi}")
        return s


_SURFACE_KEYS = ("root", "sweep_deg", "dihedral_deg", "semi_span", "side_of_body", "n_elements",
                 "eta", "chord", "ea_chord_fraction", "EI_vertical", "EI_inplane", "GJ", "EA",
                 "mass_per_length", "mass_offset", "polar_inertia_per_length",
                 "fuel_mass_per_length", "lift_slope", "n_strips", "note")


def _read_surface(r: _Reader, d: Mapping, path: str, fuel: bool) -> LiftingSurface:
    r.unknown(d, _SURFACE_KEYS, path)
    eta = r.stations(d, "eta", path, 0.0, 1.0)
    return LiftingSurface(
        root=r.vector(d, "root", path, 3),
        sweep_deg=r.number(d, "sweep_deg", path, lo=-60.0, hi=60.0),
        dihedral_deg=r.number(d, "dihedral_deg", path, default=0.0, lo=-20.0, hi=20.0),
        semi_span=r.number(d, "semi_span", path, lo=0.0, lo_open=True),
        side_of_body=r.number(d, "side_of_body", path, default=0.0, lo=0.0),
        n_elements=r.integer(d, "n_elements", path, lo=2, hi=400),
        chord=r.tab(d, "chord", path, eta, lo=0.0, lo_open=True),
        ea_chord_fraction=r.tab(d, "ea_chord_fraction", path, eta, default=0.4, lo=0.0),
        EI_vertical=r.tab(d, "EI_vertical", path, eta, lo=0.0, lo_open=True),
        EI_inplane=r.tab(d, "EI_inplane", path, eta, lo=0.0, lo_open=True),
        GJ=r.tab(d, "GJ", path, eta, lo=0.0, lo_open=True),
        EA=r.tab(d, "EA", path, eta, lo=0.0, lo_open=True),
        mass_per_length=r.tab(d, "mass_per_length", path, eta, lo=0.0),
        mass_offset=r.tab(d, "mass_offset", path, eta, default=0.0),
        polar_inertia_per_length=r.tab(d, "polar_inertia_per_length", path, eta, lo=0.0),
        fuel_mass_per_length=(r.tab(d, "fuel_mass_per_length", path, eta, lo=0.0, default=0.0)
                              if fuel else Table(eta, tuple([0.0] * len(eta)))),
        lift_slope=r.number(d, "lift_slope", path, lo=0.0, lo_open=True, hi=10.0, required=False),
        n_strips=r.integer(d, "n_strips", path, default=16, lo=1, hi=200),
    )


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


def _parse(data: Mapping[str, Any]) -> tuple[Aircraft | None, list[str]]:
    r = _Reader()
    r.unknown(data, _TOP_KEYS, "")

    st = r.table(data, "settings", "")
    r.unknown(st, _SETTINGS_KEYS, "settings.")
    fuel_fraction = r.number(st, "fuel_fraction", "settings.", default=0.0, lo=0.0, hi=1.0)
    n_modes = r.integer(st, "n_modes", "settings.", default=30, lo=1, hi=500)
    modal_damping = r.number(st, "modal_damping", "settings.", default=0.02, lo=0.0, hi=0.5)
    gravity = r.number(st, "gravity", "settings.", default=9.80665, lo=0.0)

    fu = r.table(data, "fuselage", "")
    r.unknown(fu, _FUSELAGE_KEYS, "fuselage.")
    x_nose = r.number(fu, "x_nose", "fuselage.")
    x_tail = r.number(fu, "x_tail", "fuselage.")
    if math.isfinite(x_nose) and math.isfinite(x_tail) and x_tail >= x_nose:
        r.problem(f"fuselage.x_tail: {x_tail} must be aft of (less than) x_nose = {x_nose} "
                  "(x points forward)")
    xs = r.stations(fu, "x", "fuselage.", min(x_nose, x_tail), max(x_nose, x_tail)) \
        if math.isfinite(x_nose) and math.isfinite(x_tail) else (0.0, 1.0)
    pms = []
    for i, pm in enumerate(fu.get("point_masses", [])):
        p = f"fuselage.point_masses[{i}]."
        if not isinstance(pm, dict):
            r.problem(f"{p[:-1]}: {pm!r} is not a table")
            continue
        r.unknown(pm, ("name", "x", "mass", "I_z", "note"), p)
        x = r.number(pm, "x", p)
        if math.isfinite(x) and not (min(x_nose, x_tail) <= x <= max(x_nose, x_tail)):
            r.problem(f"{p}x: {x} is outside the fuselage (allowed: {x_tail} .. {x_nose})")
        pms.append(PointMass(name=r.string(pm, "name", p, default=f"mass{i}"), x=x,
                             mass=r.number(pm, "mass", p, lo=0.0),
                             I_z=r.number(pm, "I_z", p, default=0.0, lo=0.0)))
    fuselage = Fuselage(
        x_nose=x_nose, x_tail=x_tail, y=r.number(fu, "y", "fuselage.", default=0.0),
        n_elements=r.integer(fu, "n_elements", "fuselage.", lo=2, hi=400),
        EI_vertical=r.tab(fu, "EI_vertical", "fuselage.", xs, lo=0.0, lo_open=True),
        EA=r.tab(fu, "EA", "fuselage.", xs, lo=0.0, lo_open=True),
        mass_per_length=r.tab(fu, "mass_per_length", "fuselage.", xs, lo=0.0),
        pitch_inertia_per_length=r.tab(fu, "pitch_inertia_per_length", "fuselage.", xs, lo=0.0,
                                       default=0.0),
        point_masses=tuple(pms),
    )

    wing = _read_surface(r, r.table(data, "wing", ""), "wing.", fuel=True)
    tail = _read_surface(r, r.table(data, "tail", ""), "tail.", fuel=False) if "tail" in data \
        else None
    support = r.string(st, "support", "settings.", default="free")
    if support not in ("free", "clamped"):
        r.problem(f"settings.support: {support!r} is not allowed (allowed: free, clamped)")

    engines = []
    eng_list = data.get("engines", [])
    if not isinstance(eng_list, list):
        r.problem(f"engines: {eng_list!r} must be an array of tables [[engines]]")
        eng_list = []
    for i, e in enumerate(eng_list):
        p = f"engines[{i}]."
        if not isinstance(e, dict):
            r.problem(f"{p[:-1]}: not a table")
            continue
        r.unknown(e, _ENGINE_KEYS, p)
        name = r.string(e, "name", p)
        if name:
            p = f"engines.{name}."
        m = r.table(e, "mount", p)
        r.unknown(m, _MOUNT_KEYS, p + "mount.")
        py = r.table(e, "pylon", p)
        r.unknown(py, _PYLON_KEYS, p + "pylon.")
        engines.append(Engine(
            name=name,
            attach=r.vector(e, "attach", p, 3),
            l_x1=r.number(e, "l_x1", p, lo=0.0),
            l_x2=r.number(e, "l_x2", p, lo=0.0),
            mass=r.number(e, "mass", p, lo=0.0, lo_open=True),
            inertia=r.vector(e, "inertia", p, 3, lo=0.0),
            H_p=r.number(e, "H_p", p, default=0.0),
            mount=Mount(b_d=r.vector(m, "b_d", p + "mount.", 6, lo=0.0),
                        d_d=r.vector(m, "d_d", p + "mount.", 6, lo=0.0)),
            nacelle_length=r.number(e, "nacelle_length", p, lo=0.0, lo_open=True),
            nacelle_diameter=r.number(e, "nacelle_diameter", p, lo=0.0, lo_open=True),
            pylon=Pylon(
                root=r.vector(py, "root", p + "pylon.", 3),
                n_elements=r.integer(py, "n_elements", p + "pylon.", default=4, lo=1, hi=100),
                EI_vertical=r.number(py, "EI_vertical", p + "pylon.", lo=0.0, lo_open=True),
                EI_lateral=r.number(py, "EI_lateral", p + "pylon.", lo=0.0, lo_open=True),
                GJ=r.number(py, "GJ", p + "pylon.", lo=0.0, lo_open=True),
                EA=r.number(py, "EA", p + "pylon.", lo=0.0, lo_open=True),
                mass_per_length=r.number(py, "mass_per_length", p + "pylon.", lo=0.0),
                polar_inertia_per_length=r.number(py, "polar_inertia_per_length", p + "pylon.",
                                                  lo=0.0, lo_open=True),
            ),
        ))

    gear = []
    for i, g in enumerate(data.get("gear", [])):
        p = f"gear[{i}]."
        if not isinstance(g, dict):
            r.problem(f"{p[:-1]}: not a table")
            continue
        r.unknown(g, _GEAR_KEYS, p)
        gear.append(GearLeg(
            name=r.string(g, "name", p),
            x=r.number(g, "x", p),
            oleo_stiffness=r.number(g, "oleo_stiffness", p, lo=0.0, lo_open=True),
            oleo_damping=r.number(g, "oleo_damping", p, lo=0.0),
            tyre_stiffness=r.number(g, "tyre_stiffness", p, lo=0.0, lo_open=True),
            unsprung_mass=r.number(g, "unsprung_mass", p, lo=0.0, lo_open=True),
        ))

    schemes = {}
    sc = data.get("schemes", {})
    if not isinstance(sc, dict):
        r.problem(f"schemes: {sc!r} is not a table")
        sc = {}
    for key, s in sc.items():
        p = f"schemes.{key}."
        if not isinstance(s, dict):
            r.problem(f"{p[:-1]}: not a table")
            continue
        r.unknown(s, ("bond", "b", "d", "note"), p)
        schemes[key] = ReleasedScheme(bond=r.integer(s, "bond", p, lo=1, hi=6),
                                      b=r.number(s, "b", p, lo=0.0),
                                      d=r.number(s, "d", p, lo=0.0))

    fatigue = None
    if "fatigue" in data:
        fd = r.table(data, "fatigue", "")
        r.unknown(fd, _FATIGUE_KEYS, "fatigue.")
        pos = dict(lo=0.0, lo_open=True)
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
    ac = Aircraft(
        name=r.string(data, "name", "", default="aircraft"),
        fuselage=fuselage, wing=wing, tail=tail, engines=tuple(engines), gear=tuple(gear),
        fuel_fraction=fuel_fraction, n_modes=n_modes, modal_damping=modal_damping,
        gravity=gravity, support=support, schemes=schemes, fatigue=fatigue, sources=r.string(data, "sources", "", default=""),
    )
    if r.problems:
        return None, r.problems
    return ac, []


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


def check(ac: Aircraft) -> list[str]:
    """Problems that involve several parts; empty when the aircraft is sound.

    Scalar ranges are checked when the file is read; this checks geometry and
    consistency, and the values that overrides can change.
    """
    problems = []
    if not 0.0 <= ac.fuel_fraction <= 1.0 or not math.isfinite(ac.fuel_fraction):
        problems.append(f"fuel_fraction: {ac.fuel_fraction!r} is out of range (allowed: 0 .. 1)")
    if not (isinstance(ac.n_modes, int) and 1 <= ac.n_modes <= 500):
        problems.append(f"n_modes: {ac.n_modes!r} is out of range (allowed: integer 1 .. 500)")
    if not 0.0 <= ac.modal_damping <= 0.5:
        problems.append(f"modal_damping: {ac.modal_damping!r} is out of range (allowed: 0 .. 0.5)")
    w, f = ac.wing, ac.fuselage
    if not f.x_tail <= w.root[0] <= f.x_nose:
        problems.append(f"wing.root: x = {w.root[0]} is not on the fuselage "
                        f"(allowed: {f.x_tail} .. {f.x_nose})")
    if ac.tail is not None and not f.x_tail <= ac.tail.root[0] <= f.x_nose:
        problems.append(f"tail.root: x = {ac.tail.root[0]} is not on the fuselage "
                        f"(allowed: {f.x_tail} .. {f.x_nose})")
    for s, nm in ((w, "wing"), (ac.tail, "tail")):
        if s is None:
            continue
        if abs(s.root[2]) > 1e-9:
            problems.append(f"{nm}.root: z = {s.root[2]} must be 0 (the plane of symmetry)")
        if not 0.0 <= s.side_of_body < s.semi_span:
            problems.append(f"{nm}.side_of_body: {s.side_of_body} is out of range "
                            f"(allowed: 0 .. {s.semi_span})")
    names = [e.name for e in ac.engines]
    for n in set(names):
        if names.count(n) > 1:
            problems.append(f"engines.{n}.name: {n!r} is used by {names.count(n)} engines "
                            "(names must be unique)")
    for e in ac.engines:
        p = f"engines.{e.name}."
        for k, v in (("l_x1", e.l_x1), ("l_x2", e.l_x2)):
            if not (math.isfinite(v) and 0.0 <= v <= 20.0):
                problems.append(f"{p}{k}: {v!r} is out of range (allowed: 0 .. 20 m)")
        for k, v in (("mass", e.mass),):
            if not (math.isfinite(v) and v > 0):
                problems.append(f"{p}{k}: {v!r} is out of range (allowed: > 0 kg)")
        if not math.isfinite(e.H_p):
            problems.append(f"{p}H_p: {e.H_p!r} is not finite")
        for k in range(6):
            if not (math.isfinite(e.mount.b_d[k]) and e.mount.b_d[k] >= 0):
                problems.append(f"{p}mount.b_d[{k}] (b_d{k + 1}): {e.mount.b_d[k]!r} is out of "
                                "range (allowed: >= 0)")
            if not (math.isfinite(e.mount.d_d[k]) and e.mount.d_d[k] >= 0):
                problems.append(f"{p}mount.d_d[{k}] (d_d{k + 1}): {e.mount.d_d[k]!r} is out of "
                                "range (allowed: >= 0)")
        root = np.asarray(e.pylon.root)
        eta, dist = _distance_to_axis(w, root)
        side = w.side_of_body / w.semi_span
        if not side < eta < 1.0:
            problems.append(f"{p}pylon.root: {list(e.pylon.root)} is at span fraction {eta:.3f} of "
                            f"the wing, outside the span (allowed: {side:.3f} .. 1, outboard of "
                            "the side of body)")
        else:
            chord = float(w.chord(eta))
            if dist > chord:
                problems.append(f"{p}pylon.root: {list(e.pylon.root)} is {dist:.2f} m from the "
                                f"wing elastic axis: the pylon does not reach the wing (allowed: "
                                f"within one local chord, {chord:.2f} m)")
        if np.linalg.norm(np.asarray(e.attach) - root) < 0.1:
            problems.append(f"{p}attach: {list(e.attach)} is less than 0.1 m from the pylon root "
                            f"{list(e.pylon.root)} (the pylon needs a length)")
    for g in ac.gear:
        if not f.x_tail <= g.x <= f.x_nose:
            problems.append(f"gear.{g.name}.x: {g.x} is outside the fuselage "
                            f"(allowed: {f.x_tail} .. {f.x_nose})")
        if g.name not in ("nose", "main"):
            problems.append(f"gear.{g.name}.name: {g.name!r} is not allowed (allowed: nose, main)")
    if ac.fatigue is not None:
        allowed = (["wing_root"] + [f"{e.name}.wing_section" for e in ac.engines]
                   + [f"{e.name}.pylon_root" for e in ac.engines])
        if ac.fatigue.section not in allowed:
            problems.append(f"fatigue.section: {ac.fatigue.section!r} is not a load section "
                            f"(allowed: {', '.join(allowed)})")
    for k, s in ac.schemes.items():
        if s.b < 0 or s.d < 0:
            problems.append(f"schemes.{k}: b = {s.b}, d = {s.d} must be >= 0")
    return problems


def validate(ac: Aircraft, source: str = "aircraft description") -> Aircraft:
    """Return ``ac`` if it is sound, else raise :class:`AircraftError` with
    every problem."""
    problems = check(ac)
    if problems:
        raise AircraftError(problems, source)
    return ac


def parse_aircraft(data: Mapping[str, Any], source: str = "aircraft description") -> Aircraft:
    """Validate a parsed TOML mapping into an :class:`Aircraft`."""
    ac, problems = _parse(data)
    if problems:
        raise AircraftError(problems, source)
    return validate(ac, source)


def load_aircraft(path: str | Path | None = None) -> Aircraft:
    """Read and validate an aircraft file.

    Parameters
    ----------
    path : str or Path, optional
        A TOML file; ``None`` or ``""`` for the built-in example
        (An-124-class half aircraft).

    Raises
    ------
    AircraftError
        With every problem found, including an unreadable file.
    """
    if path is None or str(path) == "":
        return example_aircraft()
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise AircraftError([f"aircraft: {str(p)!r} cannot be read ({exc.strerror or exc})"],
                            str(p)) from None
    except tomllib.TOMLDecodeError as exc:
        raise AircraftError([f"aircraft: {str(p)!r} is not valid TOML ({exc})"], str(p)) from None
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
    if fuel_fraction is not None:
        changes["fuel_fraction"] = float(fuel_fraction)
    if n_modes is not None:
        changes["n_modes"] = n_modes
    problems = []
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
            new.append(dataclasses.replace(e, **{k: float(v) for k, v in ch.items()}))
        changes["engines"] = tuple(new)
    out = dataclasses.replace(ac, **changes)
    problems += check(out)
    if problems:
        raise AircraftError(problems, "run-time settings")
    return out
