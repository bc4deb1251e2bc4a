"""The FMU interface in one place: names, units, descriptions, ranges.

Everything that names a variable reads it from here: the state space's
output table (:mod:`epw_mmae.statespace`), the pythonfmu slave
(``fmu_src/EnginePylonWing.py``), the build (``build_fmu.py``: units and
min/max in the modelDescription), the native FMU's export and the harness.
Plain data and pure functions, no I/O.

Naming
------
* Section loads: ``<section>.<component>``, sections ``<engine>.pylon_root``,
  ``<engine>.wing_section`` (the wing cut just inboard of the pylon) and
  ``wing_root``; components ``F_x, F_y, F_z`` [N] and ``M_x, M_y, M_z`` [N m]
  in the section frame (see docs/model/axes.md, "Axes and units").
* Engine motion: ``<engine>.cm.y``, ``.cm.z`` [m], ``.cm.a_y`` [m/s2].
* Bonds: deflections ``<engine>.q_d1..6`` [m, rad], forces ``<engine>.F_d1..6``
  [N, N m], stiffness ``<engine>.b_d1..6``, damping ``<engine>.d_d1..6``, rotors'
  kinetic moment ``<engine>.H_p``.

Units are written the way FMI 2.0 unit names are (``N.m``, ``m/s2``).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from . import limits

__all__ = [
    "BOND_TEXT",
    "COMPONENTS",
    "DEFAULT_EXPERIMENT",
    "ENGINES",
    "MOUNT_UNITS",
    "N_MODES_OUT",
    "PHYSICAL_INPUTS",
    "UNIT_DEFINITIONS",
    "Channel",
    "Variable",
    "bond_units",
    "fmu_outputs",
    "fmu_variables",
    "mount_bounds",
    "output_channels",
    "physical_input_bounds",
    "section_names",
]

#: the engines of the FMU, outboard first (the aircraft file must have exactly these)
ENGINES = ("outer", "inner")
#: the physical inputs of the state space, in the stepper's order
PHYSICAL_INPUTS = ("gust.w_y", "runway.h_nose", "runway.h_main")
#: number of coupled modes the FMU reports as calculated parameters
N_MODES_OUT = 20

BOND_TEXT = ("translation along Ox1 (up)", "translation along Ox2 (forward, rotor axis)",
             "translation along Ox3", "rotation about Ox1",
             "rotation about the axis a-a (parallel to Ox2 through O_d)", "rotation about Ox3")

#: the FMUs' DefaultExperiment (both modelDescriptions) [s]
DEFAULT_EXPERIMENT = {"startTime": "0.0", "stopTime": "10.0", "stepSize": "0.01"}

#: every unit of the FMUs' variables -> exponents of the SI base units (the
#: FMI 2.0 BaseUnit attributes of both modelDescriptions' UnitDefinitions)
UNIT_DEFINITIONS = {
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "kg/m3": {"kg": 1, "m": -3},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N/m": {"kg": 1, "s": -2},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1},
    "N.s/m": {"kg": 1, "s": -1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "N.m.s": {"kg": 1, "m": 2, "s": -1},
    "Hz": {"s": -1},
    "rad": {"rad": 1},
    "1": {},
}

#: units of the mount inputs: bond k = 1..3 (translations), 4..6 (rotations); the rotors
MOUNT_UNITS = {"b_d": ("N/m", "N.m/rad"), "d_d": ("N.s/m", "N.m.s/rad"), "H_p": "N.m.s"}


def bond_units(k: int) -> tuple[str, str]:
    """FMI units of bond ``k`` (1..6): (stiffness, damping)."""
    return MOUNT_UNITS["b_d"][k >= 4], MOUNT_UNITS["d_d"][k >= 4]


#: section-load components in the order of :data:`epw_mmae.loads` rows
COMPONENTS = ("F_x", "F_y", "F_z", "M_x", "M_y", "M_z")
_COMPONENT_TEXT = {
    "F_x": "shear force F_x along x_s",
    "F_y": "shear force F_y along y_s (vertical)",
    "F_z": "axial force F_z along z_s (spanwise)",
    "M_x": "bending moment M_x in the vertical plane of the beam",
    "M_y": "bending moment M_y about y_s (in-plane)",
    "M_z": "torsion moment M_z about z_s",
}


@dataclass(frozen=True)
class Channel:
    """A named output channel of the state space.

    Attributes
    ----------
    name : str
    unit : str
        FMI unit name.
    description : str
    """

    name: str
    unit: str
    description: str


@dataclass(frozen=True)
class Variable:
    """One FMU variable.

    Attributes
    ----------
    name : str
    causality : {"parameter", "calculatedParameter", "input", "output"}
    type : {"Real", "Integer", "Boolean", "String"}
    unit : str or None
    description : str
    start : float, int, bool, str or None
        Start value (inputs and parameters).
    min, max : float or None
        Allowed range, declared in the modelDescription and checked at run
        time (inputs at every step, parameters at initialisation).
    variability : {"fixed", "continuous"}
    """

    name: str
    causality: str
    type: str
    unit: str | None
    description: str
    start: object = None
    min: float | None = None
    max: float | None = None
    variability: str = "continuous"


def section_names(engine_names: Iterable[str]) -> tuple[str, ...]:
    """The load sections: each engine's pylon root and wing section, then the
    wing root."""
    out = []
    for e in engine_names:
        out += [f"{e}.pylon_root", f"{e}.wing_section"]
    return tuple(out) + ("wing_root",)


def _section_text(section: str) -> str:
    if section == "wing_root":
        return "the wing root (side of body)"
    e, where = section.split(".")
    return (f"the root of the {e} pylon" if where == "pylon_root"
            else f"the wing section at the {e} engine station (just inboard of the pylon)")


def _load_channel(section: str, comp: str) -> Channel:
    unit = "N" if comp.startswith("F") else "N.m"
    return Channel(f"{section}.{comp}", unit,
                   f"{_COMPONENT_TEXT[comp]} increment at {_section_text(section)}, section frame")


def output_channels(engine_names: Iterable[str]) -> tuple[Channel, ...]:
    """Every output channel of the state space, in its order.

    First the bending moments ``M_x`` of every section, then each engine's CM
    motion, bond deflections and bond forces, then the other five load
    components of every section.
    """
    engine_names = tuple(engine_names)
    sections = section_names(engine_names)
    out = [_load_channel(s, "M_x") for s in sections]
    for e in engine_names:
        out += [Channel(f"{e}.cm.y", "m", f"{e} engine centre-of-mass vertical displacement "
                        "increment (aircraft y, up)"),
                Channel(f"{e}.cm.z", "m", f"{e} engine centre-of-mass lateral displacement "
                        "increment (aircraft z, starboard)"),
                Channel(f"{e}.cm.a_y", "m/s2", f"{e} engine centre-of-mass vertical "
                        "acceleration increment (aircraft y, up)")]
        for k in range(6):
            out.append(Channel(f"{e}.q_d{k + 1}", "m" if k < 3 else "rad",
                               f"{e} engine bond deflection q_d{k + 1}: {BOND_TEXT[k]}"))
        for k in range(6):
            out.append(Channel(f"{e}.F_d{k + 1}", "N" if k < 3 else "N.m",
                               f"{e} engine bond force F_d{k + 1} = b_d{k + 1} q_d{k + 1} + "
                               f"d_d{k + 1} dq_d{k + 1}/dt: {BOND_TEXT[k]}"))
    for s in sections:
        out += [_load_channel(s, c) for c in COMPONENTS if c != "M_x"]
    return tuple(out)


def fmu_outputs() -> tuple[Channel, ...]:
    """The FMU's outputs (every channel of the state space of its engines)."""
    return output_channels(ENGINES)


def physical_input_bounds() -> dict[str, tuple[float, float]]:
    """Allowed range of each physical input [m/s, m]."""
    return {"gust.w_y": (-limits.GUST_MAX, limits.GUST_MAX),
            "runway.h_nose": (-limits.RUNWAY_MAX, limits.RUNWAY_MAX),
            "runway.h_main": (-limits.RUNWAY_MAX, limits.RUNWAY_MAX)}


def mount_bounds(key: str) -> tuple[float, float]:
    """Allowed range of a mount input ``b_d<k>``, ``d_d<k>`` or ``H_p``."""
    if key.startswith("b_d"):
        return 0.0, limits.B_D_MAX
    if key.startswith("d_d"):
        return 0.0, limits.D_D_MAX
    if key == "H_p":
        return -limits.H_P_MAX, limits.H_P_MAX
    raise KeyError(key)


_PHYSICAL_TEXT = {
    "gust.w_y": ("m/s", ("vertical gust velocity at the aircraft nose, positive up (flight); "
                 "it reaches each aerodynamic strip x/V later")),
    "runway.h_nose": ("m", "runway elevation under the nose gear (taxi, on_ground = true)"),
    "runway.h_main": ("m", "runway elevation under the main gear (taxi, on_ground = true)"),
}


def fmu_variables(defaults, embedded: str | None = None) -> tuple[Variable, ...]:
    """The FMU's variables in value-reference order.

    Parameters
    ----------
    defaults : Aircraft
        The aircraft whose settings and mount give the start values (the
        built-in example, or the aircraft embedded in the FMU).
    embedded : str, optional
        The name of the aircraft file embedded in the FMU's resources (e.g.
        ``"aircraft/my.toml"``, ``build_fmu.py --aircraft``): the ``aircraft``
        parameter's empty start value then means that file, and its
        description says so.  None: empty means the built-in example.
    """
    ac = defaults
    default_text = (f"the aircraft embedded in this FMU, resources/{embedded} (built with "
                    "build_fmu.py --aircraft)" if embedded else "the built-in An-124-class example")
    P, C = "parameter", "calculatedParameter"
    v = [
        Variable("V", P, "Real", "m/s",
                 f"airspeed in flight ({limits.V_MIN_FLIGHT:g} <= V < {limits.V_MAX:g}), ground "
                 f"speed when taxiing (0 <= V < {limits.V_MAX:g})", 100.0, 0.0, limits.V_MAX,
                 "fixed"),
        Variable("rho", P, "Real", "kg/m3", f"air density (0 .. {limits.RHO_MAX:g})", 1.225, 0.0,
                 limits.RHO_MAX, "fixed"),
        Variable("a_inf", P, "Real", "m/s", "speed of sound: the lift slopes' Mach number is "
                 f"M = V / a_inf, in flight M < {limits.MACH_MAX:g} (a warning above "
                 f"{limits.MACH_WARN:g}); default ISA sea level, "
                 f"{limits.A_INF_MIN:g} .. {limits.A_INF_MAX:g}", limits.A_INF_DEFAULT,
                 limits.A_INF_MIN, limits.A_INF_MAX, "fixed"),
        Variable("on_ground", P, "Boolean", None, "true: taxi on the runway (landing gear, "
                 "runway inputs); false: flight (unsteady aerodynamics, gust input)", False,
                 variability="fixed"),
        Variable("fuel_fraction", P, "Real", "1", "wing fuel as a fraction of full tanks, "
                 "0 .. 1 (overrides the aircraft file)", float(ac.fuel_fraction), 0.0, 1.0,
                 "fixed"),
        Variable("n_modes", P, "Integer", None, f"elastic base modes retained, "
                 f"1 .. {limits.N_MODES_MAX} (overrides the aircraft file)", int(ac.n_modes), 1,
                 limits.N_MODES_MAX, "fixed"),
        Variable("aircraft", P, "String", None, "path of an aircraft TOML file (a regular file "
                 f"of at most {limits.AIRCRAFT_FILE_MAX_BYTES // 1000} kB); empty: {default_text}",
                 "", variability="fixed"),
    ]
    for e in ENGINES:
        eng = ac.engine(e)
        for k, where in (("l_x1", "below"), ("l_x2", "forward of")):
            v.append(Variable(f"{e}.{k}", P, "Real", "m", f"{e} engine centre of mass {where} "
                              "the bond reference point O_d (>= 0; overrides the aircraft file)",
                              float(getattr(eng, k)), 0.0, None, "fixed"))
    for name, (unit, text) in _PHYSICAL_TEXT.items():
        lo, hi = physical_input_bounds()[name]
        v.append(Variable(name, "input", "Real", unit, f"{text} ({lo:g} .. {hi:g})", 0.0, lo, hi))
    for e in ENGINES:
        m = ac.engine(e).mount
        for arr, what in (("b_d", "stiffness"), ("d_d", "damping")):
            units = MOUNT_UNITS[arr]
            values = m.b_d if arr == "b_d" else m.d_d
            for k in range(6):
                lo, hi = mount_bounds(f"{arr}{k + 1}")
                v.append(Variable(f"{e}.{arr}{k + 1}", "input", "Real", units[k >= 3],
                                  f"{e} engine bond {what} {arr}{k + 1}: {BOND_TEXT[k]} "
                                  f"({lo:g} .. {hi:g})", float(values[k]), lo, hi))
        lo, hi = mount_bounds("H_p")
        v.append(Variable(f"{e}.H_p", "input", "Real", MOUNT_UNITS["H_p"],
                          f"{e} engine rotors' kinetic moment about +Ox2 (right-hand rule; "
                          f"{lo:g} .. {hi:g})", float(ac.engine(e).H_p), lo, hi))
    for ch in fmu_outputs():
        v.append(Variable(ch.name, "output", "Real", ch.unit, ch.description))
    for k in range(1, N_MODES_OUT + 1):
        v.append(Variable(f"modes[{k}].f", C, "Real", "Hz",
                          f"frequency of coupled aeroelastic mode {k} (sorted by frequency) at V "
                          "and the mount inputs at the end of initialisation; 0 if there are "
                          "fewer modes", variability="fixed"))
        v.append(Variable(f"modes[{k}].zeta", C, "Real", "1",
                          f"damping ratio of coupled aeroelastic mode {k}", variability="fixed"))
    return tuple(v)
