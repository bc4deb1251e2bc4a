"""Export the native (no-Python) FMU: dist/EnginePylonWingNative.fmu.

    python build_fmu.py --native [options]      # or: python native_fmu.py [options]
    python build_fmu.py --native --aircraft my.toml --V 120 --rho 0.9
    python build_fmu.py --native --V 230 --altitude 9144   # ISA rho and a_inf of FL300
    python build_fmu.py --native --on-ground --V 10          # a taxi FMU
    python build_fmu.py --native --fmi-version 3             # FMI 3.0: ...Native-fmi3.fmu

FMI 2.0 co-simulation, model identifier ``EnginePylonWingNative``: plain C
(``fmu_src/native/``: the FMI layer ``epw_fmi2.c`` over the numerical core
``epw_core.c``), libc and libm only, so any FMI host runs it (no Python in
the host).  The configuration (the Python FMU's parameters: aircraft, V,
rho, a_inf, on_ground, fuel_fraction, n_modes, the engines' l_x1 and l_x2) is fixed
here, at export; the inputs (gust, runway, every engine's mount) stay live.
With ``--fmi-version 3`` the same export is an FMI 3.0 co-simulation FMU
(``EnginePylonWingNative-fmi3.fmu``: ``epw_fmi3.c``, which includes
``epw_fmi2.c`` as its model part; :func:`model_description3` from the same
variable table; binaries in ``x86_64-linux`` / ``x86_64-windows``;
``sources/buildDescription.xml``).

What the export does:

1. checks the options as the Python FMU checks its parameters (every
   problem named with its value and the allowed range);
2. builds the model with ``epw_mmae`` exactly as the Python FMU's slave does
   for those parameters (``epw_mmae.component.configure``): the
   state space at the start mount with its outputs in the FMU's order, and
   the mount terms in the FMU's engine order;
3. computes the coupled modes at the start mount (``modes[k].f``,
   ``modes[k].zeta``; calculated parameters here computed at export);
4. writes the matrices and the variable table with
   ``epw_mmae.native_blob.model_blob`` into ``resources/model.bin``;
5. writes the modelDescription.xml: the same variables (names, value
   references, units, descriptions, start values, min/max) as the Python
   FMU's, the parameters fixed at export with the export's values as their
   start values, the configuration in the description;
6. compiles ``binaries/linux64`` with the system C compiler and
   ``binaries/win64`` when ``x86_64-w64-mingw32-gcc`` is installed (Debian:
   ``apt-get install gcc-mingw-w64-x86-64``), and ships the C sources with the
   FMI headers in ``sources/`` (they compile alone);
7. zips and validates with ``fmpy.validation.validate_fmu``, and writes
   the manifest ``EnginePylonWingNative.fmu.json`` beside the FMU.

The FMU is reproducible (``reproducible_fmu``, beside this file): the same
commit, options and toolchain give the same bytes in any folder at any time
(sorted entries dated ``SOURCE_DATE_EPOCH``, default HEAD's commit time;
binaries without paths or time stamps).  The GUID is made from inputs only
(:func:`fingerprint`).  The modelDescription holds no computed float: its
start values, ``min`` and ``max`` are the configuration's and the aircraft
file's values, written as ``repr`` (the shortest decimal that reads back to
the same double, the same on every platform; the FMU compares a parameter a
host sets with its export value exactly, so they must read back exactly),
and the one computed number in it, the growth rate in the description, has
3 significant digits (it moved by 2e-14 of itself between two BLAS kernels
here; the modes by up to 7e-12).
The modes and the matrices, computed, are in ``resources/model.bin`` and
``documentation/export.json`` at full precision: those two members may
differ in the last bits between machines.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from xml.dom.minidom import parseString
from xml.etree import ElementTree as ET

# One BLAS thread (unless the caller chose): the model's matrices are small,
# and on a loaded 2-core machine a multi-threaded OpenBLAS made building the
# example's model take 11 s instead of 1 s.  Only effective when numpy is
# not imported yet (python build_fmu.py --native).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")


ROOT = Path(__file__).resolve().parent
# a checkout: fmu_src/ beside this file; an installed wheel: this file is a
# top-level module beside build_fmu, the C sources in the package epw_fmu_src
IN_CHECKOUT = (ROOT / "fmu_src" / "native" / "epw_core.c").is_file()
NATIVE_SRC = (ROOT / "fmu_src" if IN_CHECKOUT else ROOT / "epw_fmu_src") / "native"
# installed, the default destination is ./dist of the working directory (as build_fmu's)
DIST = ROOT / "dist" if IN_CHECKOUT else Path("dist")
MODEL_IDENTIFIER = "EnginePylonWingNative"
FMU_NAME = MODEL_IDENTIFIER + ".fmu"
FMU3_NAME = MODEL_IDENTIFIER + "-fmi3.fmu"     # --fmi-version 3
C_SOURCES = ("epw_fmi2.c", "epw_core.c")
C_HEADERS = ("epw_core.h", "epw_fmi_args.h")   # the latter shared with the guard
FMI_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
# FMI 3.0: epw_fmi3.c includes epw_fmi2.c as its model part (one translation unit)
C_SOURCES3 = ("epw_fmi3.c", "epw_core.c")
C_INCLUDED3 = ("epw_fmi2.c",)
FMI_HEADERS3 = FMI_HEADERS + ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")
# the binaries' folders per platform and standard
PLATFORM_DIRS = {2: {"linux64": "linux64", "win64": "win64"},
                 3: {"linux64": "x86_64-linux", "win64": "x86_64-windows"}}


def c_sources(fmi_version: int = 2) -> tuple:
    """The C files compiled (in this order) for an FMI ``fmi_version`` FMU."""
    return C_SOURCES3 if fmi_version == 3 else C_SOURCES
GLIBC_COMPAT = "epw_glibc_compat.h"
MINGW_CC = "x86_64-w64-mingw32-gcc"
# the same flags at export, in the cc line of docs/fmu/native.md and in the tests
CFLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-fvisibility=hidden")

# kinds and types of the variable table (fmu_src/native/epw_core.h)
VAR_INPUT_PHYS, VAR_INPUT_MOUNT, VAR_OUTPUT, VAR_FIXED, VAR_CALCULATED = 1, 2, 3, 4, 5
TYPE_CODES = {"Real": 0, "Integer": 1, "Boolean": 2, "String": 3}

# The libm functions whose default symbol version on x86-64 glibc is newer
# than the baseline (glibc 2.29 gave exp, log, pow, exp2, log2 new versions;
# the old ones compute the same values).  Binding to the old versions lets
# the binary load on any glibc since 2.2.5 as far as libm goes.
_GLIBC_COMPAT_TEXT = """\
/* Force-included (-include) when the linux64 binary is compiled at export:
 * bind libm's exp, log, pow, exp2, log2 (and memcpy) to their original x86-64 symbol
 * versions (GLIBC_2.2.5) instead of the GLIBC_2.29 ones a new glibc links
 * by default, so that the FMU loads on older Linux systems.  Only for
 * x86-64 glibc; elsewhere it does nothing. */
#if defined(__x86_64__) && defined(__linux__)
#include <features.h>
#endif
#if defined(__x86_64__) && defined(__linux__) && defined(__GLIBC__)
__asm__(".symver exp,exp@GLIBC_2.2.5");
__asm__(".symver log,log@GLIBC_2.2.5");
__asm__(".symver pow,pow@GLIBC_2.2.5");
__asm__(".symver exp2,exp2@GLIBC_2.2.5");
__asm__(".symver log2,log2@GLIBC_2.2.5");
/* memcpy@GLIBC_2.14 only differs for overlapping copies, which this code never makes */
__asm__(".symver memcpy,memcpy@GLIBC_2.2.5");
#endif
"""


def _repro():
    """``reproducible_fmu`` beside this file (the packing both FMUs share)."""
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    import reproducible_fmu
    return reproducible_fmu


def _use_own_package():
    """The model package beside this file (fmu_src/epw_mmae), whatever else is
    installed: the FMU is exported from the sources it ships."""
    src = str(ROOT / "fmu_src")
    if (ROOT / "fmu_src" / "epw_mmae").is_dir() and src not in sys.path:
        sys.path.insert(0, src)


class ExportError(RuntimeError):
    """The native FMU could not be exported; ``problems`` lists why;
    ``bad_input``: the options, the aircraft file or the environment given
    are refused (exit status 2), not the toolchain (1)."""

    def __init__(self, problems, bad_input: bool = False):
        self.problems = list(problems)
        self.bad_input = bool(bad_input)
        super().__init__("native FMU export failed:\n  - " + "\n  - ".join(self.problems))


# --------------------------------------------------------------------------
# the configuration
# --------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class Config:
    """The export's configuration: the Python FMU's parameters.

    ``None`` for fuel_fraction, n_modes and the engine offsets: the aircraft
    file's own value (the example's for the built-in aircraft, which are the
    Python FMU's start values).
    """

    aircraft: str = ""
    V: float = 100.0
    rho: float = 1.225
    a_inf: float = 340.29       # epw_mmae.limits.A_INF_DEFAULT
    on_ground: bool = False
    fuel_fraction: float | None = None
    n_modes: int | None = None
    offsets: tuple = ()        # ((engine, key, value [m]), ...), key "l_x1" or "l_x2"


def _model_api():
    _use_own_package()
    from epw_mmae import aircraft, interface, limits, statespace
    return aircraft, interface, limits, statespace


def _version() -> str:
    """The model package's version (written once, ``epw_mmae.__version__``)."""
    _use_own_package()
    import epw_mmae
    return epw_mmae.__version__


def _component():
    _use_own_package()
    from epw_mmae import component
    return component


def check_config(cfg: Config) -> list[str]:
    """Problems with the options, one line each (as the Python FMU checks its
    parameters at initialisation)."""
    _, interface, limits, _ = _model_api()
    problems = []
    case = "ground" if cfg.on_ground else "flight"
    problems += [f"--V / --rho / --a-inf: {p}" for p in
                 limits.check_flight_condition(case, cfg.V, cfg.rho,
                                               v_min_flight=limits.V_MIN_FLIGHT,
                                               a_inf=cfg.a_inf)]
    if cfg.fuel_fraction is not None and not (math.isfinite(cfg.fuel_fraction)
                                              and 0.0 <= cfg.fuel_fraction <= 1.0):
        problems.append(f"--fuel-fraction: {cfg.fuel_fraction!r} is out of range "
                        "(allowed: 0 .. 1)")
    if cfg.n_modes is not None and not (1 <= cfg.n_modes <= limits.N_MODES_MAX):
        problems.append(f"--n-modes: {cfg.n_modes!r} is out of range (allowed: 1 .. "
                        f"{limits.N_MODES_MAX})")
    for e, k, v in cfg.offsets:
        if e not in interface.ENGINES or k not in ("l_x1", "l_x2"):
            problems.append(f"--{e}-{k.replace('_', '-')}: not an option of this FMU")
        elif not (math.isfinite(v) and v >= 0.0):
            problems.append(f"--{e}-{k.replace('_', '-')}: {v!r} m is out of range "
                            "(allowed: >= 0 m)")
    return problems


# --------------------------------------------------------------------------
# the model, as the Python FMU's slave builds it
# --------------------------------------------------------------------------

@dataclasses.dataclass
class Export:
    """Everything the FMU is made of (before compiling)."""

    config: Config
    aircraft: object            # the Aircraft with the export's settings
    model: object               # epw_mmae.statespace.AeroelasticModel
    system: object              # LinearSystem at the start mount, outputs in FMU order
    terms: object               # MountTerms, FMU output and engine order
    variables: tuple            # epw_mmae.interface.Variable, value-reference order
    modes: list                 # [(f [Hz], zeta [1])] * N_MODES_OUT (0, 0 where none)
    growth: float               # largest Re(lambda) [1/s]; > 0: unstable at V
    aircraft_sha256: str
    model_fingerprint: str      # epw_mmae.component.model_fingerprint of the configuration
    description: str            # one line (the blob's)
    md_description: str         # the modelDescription's


def build_export(cfg: Config) -> Export:
    """The model and the variable table for ``cfg`` (ExportError if it cannot be built)."""
    aircraft, interface, _limits, ss = _model_api()
    component = _component()
    problems = check_config(cfg)
    if problems:
        raise ExportError(problems, bad_input=True)
    path = cfg.aircraft or ""
    try:
        ac = aircraft.load_aircraft(path or None)
    except aircraft.AircraftError as exc:
        raise ExportError([f"--aircraft {path!r}: {m}" for m in exc.problems],
                          bad_input=True) from None
    if set(ac.engine_names) != set(interface.ENGINES):
        raise ExportError([(f"--aircraft {path!r}: engines {sorted(ac.engine_names)!r} (the FMU "
                           f"needs exactly the engines {list(interface.ENGINES)!r})")],
                          bad_input=True)
    sha = (hashlib.sha256(Path(path).read_bytes()).hexdigest() if path else
           hashlib.sha256(aircraft.example_path().read_bytes()).hexdigest())
    offsets = {e: {k: float(getattr(ac.engine(e), k)) for k in ("l_x1", "l_x2")}
               for e in interface.ENGINES}
    for e, k, v in cfg.offsets:
        offsets[e][k] = float(v)
    fuel = float(ac.fuel_fraction if cfg.fuel_fraction is None else cfg.fuel_fraction)
    n_modes = int(ac.n_modes if cfg.n_modes is None else cfg.n_modes)
    # The start values: the Python FMU's table for this aircraft (its mount,
    # fuel, n_modes and offsets), with the export's V, rho, on_ground, file.
    fixed = {"V": float(cfg.V), "rho": float(cfg.rho), "a_inf": float(cfg.a_inf),
             "on_ground": bool(cfg.on_ground),
             "fuel_fraction": fuel, "n_modes": n_modes,
             "aircraft": str(Path(path).resolve()) if path else ""}
    for e in interface.ENGINES:
        for k in ("l_x1", "l_x2"):
            fixed[f"{e}.{k}"] = offsets[e][k]
    variables = []
    for v in interface.fmu_variables(ac):
        if v.causality == "parameter":
            v = dataclasses.replace(v, start=fixed[v.name])
        variables.append(v)
    start = {v.name: v.start for v in variables}
    p = [start[n] for n in ss.mount_parameter_names(interface.ENGINES)]
    # the model exactly as the Python FMU builds it for these parameters
    try:
        built = component.configure(fixed, p, tuple(variables))
    except component.ConfigurationError as exc:
        # configure names the file as it was given to it (resolved); the user gave --aircraft
        raise ExportError([m.replace(f"aircraft {fixed['aircraft']!r}", f"--aircraft {path!r}", 1)
                           for m in exc.problems], bad_input=True) from None
    ac = aircraft.with_overrides(ac, fuel_fraction=fuel, n_modes=n_modes, engines=offsets)
    model, system, terms = built.model, built.system, built.terms
    mode_values, growth = list(built.modes), built.growth
    # the calculated parameters: computed here, for the start mount
    out = []
    k_mode = 0
    for v in variables:
        if v.causality == "calculatedParameter":
            k, what = divmod(k_mode, 2)
            value = mode_values[k][what]
            text = (f"frequency of coupled aeroelastic mode {k + 1} (sorted by frequency), "
                    "computed at export for V and the start values of the mount inputs (not "
                    "recomputed when they change); 0 if there are fewer modes" if what == 0 else
                    f"damping ratio of coupled aeroelastic mode {k + 1}, computed at export for "
                    "V and the start values of the mount inputs")
            v = dataclasses.replace(v, start=value, description=text)
            k_mode += 1
        elif v.causality == "parameter":
            v = dataclasses.replace(v, description=v.description + "; fixed at export of this "
                                    "native FMU (export another with python build_fmu.py "
                                    "--native --help)")
        out.append(v)
    variables = tuple(out)
    where = (f"aircraft file {Path(path).resolve()} (SHA-256 {sha[:16]}...)" if path else
             "the built-in An-124-class example")
    conf = (f"aircraft = {where}; V = {cfg.V:g} m/s; rho = {cfg.rho:g} kg/m3; a_inf = "
            f"{cfg.a_inf:g} m/s; on_ground = "
            f"{'true (taxi)' if cfg.on_ground else 'false (flight)'}; fuel_fraction = {fuel:g}; "
            f"n_modes = {n_modes}; " + "; ".join(f"{e}.{k} = {offsets[e][k]:g} m"
                                                 for e in interface.ENGINES
                                                 for k in ("l_x1", "l_x2")))
    stab = ("stable at V (largest growth rate of the start mount "
            f"{growth:.3g} 1/s)" if growth <= 0.0 else
            f"UNSTABLE at V with the start mount (an eigenvalue has Re = {growth:.4g} 1/s > 0: "
            "flutter or divergence)")
    md_desc = ("EnginePylonWing, native: aeroelastic engine-pylon-wing loads model (MMAE) as "
               "plain C (no Python in the host). Modal airframe, engines on six "
               "elastic-dissipative bonds with rotor gyroscopic coupling, unsteady strip "
               "aerodynamics in flight, landing gear on the runway. Outputs are increments from "
               "the 1 g state, SI units. Configuration FIXED AT EXPORT (its parameters refuse "
               f"other values): {conf}. The mount inputs and the gust/runway inputs are live. "
               f"modes[k].f / modes[k].zeta are computed at export for the start mount; {stab}.")
    return Export(config=cfg, aircraft=ac, model=model, system=system, terms=terms,
                  variables=variables, modes=mode_values, growth=growth, aircraft_sha256=sha,
                  model_fingerprint=built.fingerprint, description=conf, md_description=md_desc)


def native_variables(ex: Export):
    """The variable table of the blob (``epw_mmae.native_blob.NativeVar``)."""
    _, interface, _, ss = _model_api()
    from epw_mmae import native_blob
    phys = {n: i for i, n in enumerate(interface.PHYSICAL_INPUTS)}
    mount = {n: i for i, n in enumerate(ss.mount_parameter_names(interface.ENGINES))}
    rows = {c.name: i for i, c in enumerate(interface.fmu_outputs())}
    out = []
    for vr, v in enumerate(ex.variables):
        lo = -math.inf if v.min is None else float(v.min)
        hi = math.inf if v.max is None else float(v.max)
        sstart = None
        if v.causality == "input":
            kind, index = (VAR_INPUT_PHYS, phys[v.name]) if v.name in phys else \
                (VAR_INPUT_MOUNT, mount[v.name])
        elif v.causality == "output":
            kind, index = VAR_OUTPUT, rows[v.name]
        elif v.causality == "parameter":
            kind, index = VAR_FIXED, -1
        else:
            kind, index = VAR_CALCULATED, -1
        if v.type == "String":
            sstart, start = str(v.start or ""), 0.0
        else:
            start = float(v.start) if v.start is not None else 0.0
        out.append(native_blob.NativeVar(name=v.name, vr=vr, kind=kind, type=TYPE_CODES[v.type],
                                         index=index, start=start, lo=lo, hi=hi, sstart=sstart))
    return out


def units_text(ex: Export) -> str:
    """resources/units.txt: the unit of each Real variable by value reference
    (the FMI layer puts them into its messages; the blob carries none)."""
    lines = ["# EnginePylonWingNative: value reference and unit of each Real variable"]
    lines += [f"{vr} {v.unit}" for vr, v in enumerate(ex.variables)
              if v.type == "Real" and v.unit]
    return "\n".join(lines) + "\n"


def fingerprint(ex: Export, variables) -> str:
    """SHA-256 of what defines the FMU (the GUID is made from it): the
    model's configuration (:func:`epw_mmae.component.model_fingerprint`: the
    version, every aircraft value, case, V, rho, start mount, outputs), the
    blob's variable table and the description.

    Nothing computed goes in (the matrices, the mode table of the calculated
    parameters): those agree across CPUs and BLAS kernels to round-off, not
    to the bit, and the same configuration must give the same GUID on every
    machine.
    """
    h = hashlib.sha256()
    h.update(ex.model_fingerprint.encode())
    from epw_mmae import native_blob
    fixed = [dataclasses.replace(v, start=0.0) if v.kind == native_blob.VAR_CALCULATED else v
             for v in variables]
    h.update(json.dumps([dataclasses.astuple(v) if dataclasses.is_dataclass(v) else repr(v)
                         for v in fixed], default=repr).encode())
    h.update(ex.description.encode())
    h.update(_version().encode())
    return h.hexdigest()


def native_modal_form(ex: Export):
    """The modal form the native core steps in at the export mount
    (:func:`epw_mmae.discretise.integrator_split_form`), or None (dense only).
    The core checks it against the dense exponential at each step size."""
    from epw_mmae import discretise
    s = ex.system
    return discretise.integrator_split_form(s.A, s.B, s.C)


def guid_of(fp: str) -> str:
    """The FMU's GUID from the fingerprint (epw_fmi2.c derives the same)."""
    return _repro().guid_of(fp)


# --------------------------------------------------------------------------
# the modelDescription
# --------------------------------------------------------------------------

def _num(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    return repr(float(v))


def _units_logs_experiment(root, ex, units, default_experiment, std: str) -> None:
    """The UnitDefinitions, LogCategories and DefaultExperiment elements, the
    same in both standards' modelDescriptions (``std``: ``fmi2`` or ``fmi3``,
    named in the log categories' descriptions)."""
    used = {v.unit for v in ex.variables if v.type == "Real"}
    missing = sorted(u for u in used if u is None or u not in units)
    if missing:
        raise ExportError([f"units without a definition in epw_mmae.interface.UNIT_DEFINITIONS: {missing}"])
    ud = ET.SubElement(root, "UnitDefinitions")
    for name, exps in units.items():
        u = ET.SubElement(ud, "Unit", {"name": name})
        ET.SubElement(u, "BaseUnit", {k: str(e) for k, e in exps.items()})
    lc = ET.SubElement(root, "LogCategories")
    for name, text in (("logStatusWarning", f"messages with status {std}Warning"),
                       ("logStatusDiscard", f"messages with status {std}Discard (always logged)"),
                       ("logStatusError", f"messages with status {std}Error (always logged)"),
                       ("logStatusFatal", f"messages with status {std}Fatal (always logged)"),
                       ("logAll", "all messages")):
        ET.SubElement(lc, "Category", {"name": name, "description": text})
    ET.SubElement(root, "DefaultExperiment", dict(default_experiment))


def model_description(ex: Export, guid: str, generated: str | None = None) -> bytes:
    """modelDescription.xml of the native FMU; ``generated``: its
    ``generationDateAndTime`` (``reproducible_fmu.fmi_date``; None: left out)."""
    _, interface, _, _ = _model_api()
    units, default_experiment = interface.UNIT_DEFINITIONS, interface.DEFAULT_EXPERIMENT
    attrs = {
        "fmiVersion": "2.0", "modelName": MODEL_IDENTIFIER, "guid": guid,
        "description": ex.md_description, "author": "EnginePylonWing project",
        "version": _version(), "generationTool": "EnginePylonWing native_fmu.py",
        "generationDateAndTime": generated, "variableNamingConvention": "structured",
        "numberOfEventIndicators": "0"}
    root = ET.Element("fmiModelDescription", {k: v for k, v in attrs.items() if v is not None})
    cs = ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": MODEL_IDENTIFIER, "needsExecutionTool": "false",
        "canHandleVariableCommunicationStepSize": "true", "canInterpolateInputs": "false",
        "maxOutputDerivativeOrder": "0", "canRunAsynchronuously": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canNotUseMemoryManagementFunctions": "true", "canGetAndSetFMUstate": "true",
        "canSerializeFMUstate": "true", "providesDirectionalDerivative": "false"})
    sf = ET.SubElement(cs, "SourceFiles")
    for f in C_SOURCES:
        ET.SubElement(sf, "File", {"name": f})
    _units_logs_experiment(root, ex, units, default_experiment, "fmi2")
    mv = ET.SubElement(root, "ModelVariables")
    outputs, initial_unknowns = [], []
    for i, v in enumerate(ex.variables, start=1):
        attrs = {"name": v.name, "valueReference": str(i - 1), "description": v.description,
                 "causality": v.causality}
        if v.causality in ("parameter", "calculatedParameter"):
            attrs["variability"] = "fixed"
        if v.causality == "calculatedParameter":
            attrs["initial"] = "calculated"
        sv = ET.SubElement(mv, "ScalarVariable", attrs)
        ta = {}
        if v.causality in ("parameter", "input"):
            ta["start"] = str(v.start) if v.type == "String" else _num(
                bool(v.start) if v.type == "Boolean" else
                int(v.start) if v.type == "Integer" else float(v.start))
        if v.type == "Real":
            ta["unit"] = v.unit
        if v.type in ("Real", "Integer"):
            if v.min is not None:
                ta["min"] = _num(v.min if v.type == "Integer" else float(v.min))
            if v.max is not None:
                ta["max"] = _num(v.max if v.type == "Integer" else float(v.max))
        ET.SubElement(sv, v.type, ta)
        if v.causality == "output":
            outputs.append(i)
            initial_unknowns.append(i)
        elif v.causality == "calculatedParameter":
            initial_unknowns.append(i)
    ms = ET.SubElement(root, "ModelStructure")
    o = ET.SubElement(ms, "Outputs")
    for i in outputs:
        ET.SubElement(o, "Unknown", {"index": str(i)})
    iu = ET.SubElement(ms, "InitialUnknowns")
    for i in initial_unknowns:
        ET.SubElement(iu, "Unknown", {"index": str(i)})
    return parseString(ET.tostring(root, encoding="UTF-8")).toprettyxml(indent="  ",
                                                                        encoding="UTF-8")


FMI3_TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}


def model_description3(ex: Export, token: str, generated: str | None = None) -> bytes:
    """modelDescription.xml of the FMI 3.0 native FMU: the FMI 2.0 one's
    variables (the same table, names, value references, units, ranges,
    descriptions, causalities, variabilities and start values) as FMI 3.0
    types; ``token``: the instantiationToken (the FMI 2.0 GUID of the same
    export, from the fingerprint)."""
    _, interface, _, _ = _model_api()
    units, default_experiment = interface.UNIT_DEFINITIONS, interface.DEFAULT_EXPERIMENT
    attrs = {
        "fmiVersion": "3.0", "modelName": MODEL_IDENTIFIER, "instantiationToken": token,
        "description": ex.md_description, "author": "EnginePylonWing project",
        "version": _version(), "generationTool": "EnginePylonWing native_fmu.py",
        "generationDateAndTime": generated, "variableNamingConvention": "structured"}
    root = ET.Element("fmiModelDescription", {k: v for k, v in attrs.items() if v is not None})
    ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": MODEL_IDENTIFIER, "needsExecutionTool": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false", "canGetAndSetFMUState": "true",
        "canSerializeFMUState": "true", "providesDirectionalDerivatives": "false",
        "providesAdjointDerivatives": "false", "providesPerElementDependencies": "false",
        "canHandleVariableCommunicationStepSize": "true", "maxOutputDerivativeOrder": "0",
        "providesIntermediateUpdate": "false", "mightReturnEarlyFromDoStep": "false",
        "canReturnEarlyAfterIntermediateUpdate": "false", "hasEventMode": "false",
        "providesEvaluateDiscreteStates": "false"})
    _units_logs_experiment(root, ex, units, default_experiment, "fmi3")
    mv = ET.SubElement(root, "ModelVariables")
    # FMI 3.0 requires the independent variable; its value reference follows
    # the table's (it is not in the model's table: the time is not got or set)
    ET.SubElement(mv, "Float64", {"name": "time", "valueReference": str(len(ex.variables)),
                                  "description": "simulation time", "causality": "independent",
                                  "variability": "continuous"})
    outputs, initial_unknowns = [], []
    for vr, v in enumerate(ex.variables):
        a = {"name": v.name, "valueReference": str(vr), "description": v.description,
             "causality": v.causality}
        if v.causality in ("parameter", "calculatedParameter"):
            a["variability"] = "fixed"
        elif v.type != "Real":
            a["variability"] = "discrete"
        if v.causality == "calculatedParameter":
            a["initial"] = "calculated"
        if v.type == "Real":
            a["unit"] = v.unit
        if v.type in ("Real", "Integer"):
            if v.min is not None:
                a["min"] = _num(int(v.min) if v.type == "Integer" else float(v.min))
            if v.max is not None:
                a["max"] = _num(int(v.max) if v.type == "Integer" else float(v.max))
        start = None
        if v.causality in ("parameter", "input"):
            start = str(v.start) if v.type == "String" else _num(
                bool(v.start) if v.type == "Boolean" else
                int(v.start) if v.type == "Integer" else float(v.start))
        if start is not None and v.type != "String":
            a["start"] = start
        el = ET.SubElement(mv, FMI3_TYPES[v.type], a)
        if start is not None and v.type == "String":
            ET.SubElement(el, "Start", {"value": start})
        if v.causality == "output":
            outputs.append(vr)
            initial_unknowns.append(vr)
        elif v.causality == "calculatedParameter":
            initial_unknowns.append(vr)
    ms = ET.SubElement(root, "ModelStructure")
    for vr in outputs:
        ET.SubElement(ms, "Output", {"valueReference": str(vr)})
    for vr in initial_unknowns:
        ET.SubElement(ms, "InitialUnknown", {"valueReference": str(vr)})
    return parseString(ET.tostring(root, encoding="UTF-8")).toprettyxml(indent="  ",
                                                                        encoding="UTF-8")


# --------------------------------------------------------------------------
# compiling
# --------------------------------------------------------------------------

def fmi_include_dir() -> Path:
    """The FMI 2.0 headers fmpy ships (copied into the FMU's sources/)."""
    import fmpy
    d = Path(fmpy.__file__).resolve().parent / "c-code"
    if not all((d / h).is_file() for h in FMI_HEADERS):
        raise ExportError([f"the FMI 2.0 headers are not in {d} (fmpy installed?)"])
    return d


def stage_sources(dest: Path, fmi_version: int = 2) -> list[Path]:
    """sources/ of the FMU: the C files, the core's header, the FMI headers and
    the glibc compatibility header (FMI 3.0: and buildDescription.xml);
    returns the C files compiled."""
    dest.mkdir(parents=True, exist_ok=True)
    files = c_sources(fmi_version) + (C_INCLUDED3 if fmi_version == 3 else ()) + C_HEADERS
    missing = [f for f in files if not (NATIVE_SRC / f).is_file()]
    if missing:
        raise ExportError([f"{NATIVE_SRC / f} is missing" for f in missing])
    for f in files:
        shutil.copy2(NATIVE_SRC / f, dest / f)
    inc = fmi_include_dir()
    for h in FMI_HEADERS3 if fmi_version == 3 else FMI_HEADERS:
        if not (inc / h).is_file():
            raise ExportError([f"the FMI header {h} is not in {inc} (fmpy installed?)"])
        shutil.copy2(inc / h, dest / h)
    (dest / GLIBC_COMPAT).write_text(_GLIBC_COMPAT_TEXT)
    if fmi_version == 3:
        (dest / "buildDescription.xml").write_bytes(build_description())
    return [dest / f for f in c_sources(fmi_version)]


def build_description() -> bytes:
    """sources/buildDescription.xml of the FMI 3.0 FMU: the C files to compile
    (the headers are beside them; nothing else is needed)."""
    root = ET.Element("fmiBuildDescription", {"fmiVersion": "3.0"})
    bc = ET.SubElement(root, "BuildConfiguration", {"modelIdentifier": MODEL_IDENTIFIER})
    fs = ET.SubElement(bc, "SourceFileSet", {"language": "C99"})
    for f in C_SOURCES3:
        ET.SubElement(fs, "SourceFile", {"name": f})
    return parseString(ET.tostring(root, encoding="UTF-8")).toprettyxml(indent="  ",
                                                                        encoding="UTF-8")


def c_compiler() -> str:
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise ExportError(["no C compiler (cc/gcc) for the FMU's linux64 binary"])
    return cc


def compile_command(platform: str, sources_dir: Path, out: Path, *, cc: str | None = None,
                    extra=(), fmi_version: int = 2) -> list[str] | None:
    """The compiler command line for ``platform`` (None: no compiler for it)."""
    srcs = [str(sources_dir / f) for f in c_sources(fmi_version)]   # a fixed order
    if platform not in ("linux64", "win64"):
        raise ValueError(platform)
    # reproducible: no build path in the objects, a deterministic build-id or PE header
    repro = _repro().c_flags(platform, (sources_dir,))
    if platform == "linux64":
        cc = cc or c_compiler()
        # -include: old symbol versions (see _GLIBC_COMPAT_TEXT); both hash
        # tables, as a loader older than glibc 2.5 reads only the SYSV one
        return ([cc, *CFLAGS, "-shared", "-fPIC", "-include", str(sources_dir / GLIBC_COMPAT),
                 "-Wl,--hash-style=both", *repro, f"-I{sources_dir}", *extra, *srcs, "-o",
                 str(out), "-lm"])
    cc = cc or shutil.which(MINGW_CC)
    if not cc:
        return None
    return [cc, *CFLAGS, "-shared", "-static-libgcc", *repro, f"-I{sources_dir}", *extra, *srcs,
            "-o", str(out), "-lm"]


BINARY_CACHE = (ROOT if IN_CHECKOUT else Path(".")) / "build" / "native-binaries"


def _sources_in_root() -> list[str]:
    """The paths (relative to ROOT) the FMU is exported from, for the manifest's dirty check."""
    out = []
    for p in (ROOT / "fmu_src", NATIVE_SRC, ROOT / "native_fmu.py", ROOT / "build_fmu.py",
              ROOT / "reproducible_fmu.py", ROOT / "pyproject.toml"):
        if p.is_relative_to(ROOT) and p.exists():
            out.append(p.relative_to(ROOT).as_posix())
    return sorted(set(out))


def _cache_key(platform: str, cmd: list[str], sources_dir: Path) -> str | None:
    """SHA-256 of what a binary is made from: the sources, the command line
    (with the staging folder left out) and the compiler's identity (its path
    and ``--version``).  None when the compiler cannot say who it is."""
    try:
        ver = subprocess.run([cmd[0], "--version"], capture_output=True, text=True,
                             timeout=30).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    h = hashlib.sha256()
    h.update(platform.encode())
    h.update(shutil.which(cmd[0]).encode() if shutil.which(cmd[0]) else cmd[0].encode())
    h.update(ver.encode())
    h.update(" ".join(a.replace(str(sources_dir), "SOURCES") for a in cmd[1:]
                      if not a.startswith(str(sources_dir.parent / "binaries"))).encode())
    for f in sorted(sources_dir.iterdir()):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


class _Compile:
    """A compiler run in the background (the binaries do not depend on the
    model, so they compile while the model is built).

    The sources are the same for every export (the model is data in
    resources/), so a binary compiled before from the same sources, command
    line and compiler is taken from ``build/native-binaries/`` (``cache=False``:
    always compile)."""

    def __init__(self, platform: str, sources_dir: Path, out: Path, cache: bool = True,
                 fmi_version: int = 2):
        self.platform, self.out = platform, out
        self.cmd = compile_command(platform, sources_dir, out, fmi_version=fmi_version)
        self.proc = None
        self.cached = False
        self.key = None
        if self.cmd is None:
            return
        out.parent.mkdir(parents=True, exist_ok=True)
        if cache:
            self.key = _cache_key(platform, self.cmd, sources_dir)
            hit = BINARY_CACHE / f"{self.key}{out.suffix}" if self.key else None
            if hit is not None and hit.is_file():
                shutil.copy2(hit, out)
                self.cached = True
                return
        self.proc = subprocess.Popen(self.cmd, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True)

    def wait(self) -> bool:
        """True when built, False when there is no compiler for the platform;
        ExportError when it failed or warned (the sources are warning-free)."""
        if self.cached:
            return True
        if self.proc is None:
            return False
        _, err = self.proc.communicate()
        if self.proc.returncode != 0 or err.strip():
            raise ExportError([(f"compiling the {self.platform} binary failed or warned:\n"
                               f"{' '.join(self.cmd)}\n{err}")])
        if self.key:
            try:
                BINARY_CACHE.mkdir(parents=True, exist_ok=True)
                part = BINARY_CACHE / f"{self.key}{self.out.suffix}.{os.getpid()}.part"
                shutil.copy2(self.out, part)
                part.replace(BINARY_CACHE / f"{self.key}{self.out.suffix}")
            except OSError:
                pass                    # a read-only checkout: no cache, no harm
        return True

    def kill(self):
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.communicate()


def compile_binary(platform: str, sources_dir: Path, out: Path, cache: bool = False,
                   fmi_version: int = 2) -> bool:
    """Compile the FMU's binary for ``platform``; False: no compiler for it."""
    return _Compile(platform, sources_dir, out, cache=cache, fmi_version=fmi_version).wait()


# --------------------------------------------------------------------------
# the FMU
# --------------------------------------------------------------------------

def export(cfg: Config | None = None, dest_dir: str | Path = DIST, *, name: str | None = None,
           quiet: bool = False, validate: bool = True, cache: bool = True,
           fmi_version: int = 2) -> Path:
    """Export the native FMU for ``cfg`` into ``dest_dir/name`` (default
    FMU_NAME, FMU3_NAME for ``fmi_version`` 3: FMI 3.0 co-simulation); returns
    its path (its manifest, ``<path>.json``, beside it)."""
    if fmi_version not in (2, 3):
        raise ExportError([f"--fmi-version {fmi_version}: 2 or 3"], bad_input=True)
    name = name or (FMU3_NAME if fmi_version == 3 else FMU_NAME)
    pdir = PLATFORM_DIRS[fmi_version]
    _use_own_package()
    from epw_mmae import native_blob
    repro = _repro()
    cfg = cfg or Config()
    t_start = time.perf_counter()
    problems = check_config(cfg)
    if problems:
        raise ExportError(problems, bad_input=True)
    try:
        epoch, epoch_from = repro.source_date_epoch(ROOT)
    except repro.ReproducibilityError as exc:
        raise ExportError(exc.problems, bad_input=True) from None
    dest_dir = Path(dest_dir)
    try:
        dest_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ExportError([(f"--dest {str(dest_dir)!r}: cannot be created "
                           f"({exc.strerror or exc})")], bad_input=True) from None
    out = dest_dir / name
    notes = []
    with tempfile.TemporaryDirectory(prefix="epw_native_") as tmp:
        tmp = Path(tmp)
        src = tmp / "sources"
        stage_sources(src, fmi_version)
        so = tmp / "binaries" / pdir["linux64"] / (MODEL_IDENTIFIER + ".so")
        dll = tmp / "binaries" / pdir["win64"] / (MODEL_IDENTIFIER + ".dll")
        jobs = [_Compile("linux64", src, so, cache, fmi_version),
                _Compile("win64", src, dll, cache, fmi_version)]
        try:
            ex = build_export(cfg)
            nvars = native_variables(ex)
            fp = fingerprint(ex, nvars)
            guid = guid_of(fp)
            blob = native_blob.model_blob(ex.system, ex.terms, nvars,
                                          description=ex.description, fingerprint=fp,
                                          modal=native_modal_form(ex))
            md = (model_description3 if fmi_version == 3 else model_description)(
                ex, guid, repro.fmi_date(epoch))
            built = [j.wait() for j in jobs]
            how = ", ".join(f"{j.platform} {'from the cache' if j.cached else 'compiled'}"
                            for j, b in zip(jobs, built) if b)
        finally:
            for j in jobs:
                j.kill()
        bins = {f"binaries/{pdir['linux64']}/" + so.name: so}
        if built[1]:
            bins[f"binaries/{pdir['win64']}/" + dll.name] = dll
        else:
            notes.append(f"note: {MINGW_CC} not found: no win64 binary (Debian: apt-get install "
                         "gcc-mingw-w64-x86-64)")
        members = {"modelDescription.xml": md, "resources/model.bin": blob,
                   "resources/units.txt": units_text(ex).encode("utf-8")}
        members.update({arc: Path(f).read_bytes() for arc, f in bins.items()})
        members.update({"sources/" + f.name: f.read_bytes() for f in src.iterdir()})
        members["documentation/export.json"] = json.dumps({
                "configuration": dataclasses.asdict(cfg), "description": ex.description,
                "fingerprint": fp, "guid": guid, "aircraft_sha256": ex.aircraft_sha256,
                "growth_rate_per_s": ex.growth,
                "modes": [{"k": k + 1, "f_hz": f, "zeta": z_}
                          for k, (f, z_) in enumerate(ex.modes)],
                "compile": {p: " ".join(compile_command(p, Path("sources"),
                                                        Path(f"{MODEL_IDENTIFIER}.so" if p ==
                                                             "linux64" else
                                                             f"{MODEL_IDENTIFIER}.dll"),
                                                        cc="cc" if p == "linux64" else MINGW_CC,
                                                        fmi_version=fmi_version))
                            for p in ("linux64", "win64")},
            }, indent=1).encode("utf-8")
        repro.manifest_path(out).unlink(missing_ok=True)     # an earlier export's
        repro.write_zip(out, members, epoch)
    if validate:
        from fmpy.validation import validate_fmu
        problems = validate_fmu(str(out))
        if problems:
            raise ExportError(["validate_fmu: " + p for p in problems])
    repro.write_manifest(
        out, kind="native", fmi_version=f"{fmi_version}.0", model_identifier=MODEL_IDENTIFIER,
        version=_version(), **repro.git_state(ROOT, _sources_in_root()),
        source_date_epoch=epoch, source_date_epoch_from=epoch_from,
        generation_date_and_time=repro.fmi_date(epoch),
        options={"configuration": dataclasses.asdict(cfg), "name": name,
                 "platforms": sorted(pdir[p] for p, b in zip(("linux64", "win64"), built) if b)},
        model_fingerprint=ex.model_fingerprint, fmu_fingerprint=fp, guid=guid,
        toolchain=repro.toolchain(jobs[0].cmd[0] if jobs[0].cmd else None,
                                  jobs[1].cmd[0] if built[1] else None))
    if ex.growth > 0.0:
        notes.append(f"warning: the configuration is unstable at V = {cfg.V:g} m/s with the "
                     f"start mount (growth rate {ex.growth:.4g} 1/s)")
    mach_note = (None if cfg.on_ground else
                 _model_api()[2].mach_warning(cfg.V, cfg.a_inf))
    if mach_note:
        notes.append("warning: " + mach_note + " (the FMU says so at initialisation)")
    if not quiet:
        for n in notes:
            print(n, file=sys.stderr)
        print(f"exported and validated {out} in {time.perf_counter() - t_start:.1f} s "
              f"(binaries: {how}; {ex.description})")
    return out


def _parser() -> argparse.ArgumentParser:
    _use_own_package()
    from epw_mmae import interface, limits
    ap = argparse.ArgumentParser(
        prog="python build_fmu.py --native",
        description="Export the native (no-Python) FMU, EnginePylonWingNative.fmu, with its "
                    "configuration fixed. Options not given take the aircraft file's values "
                    "(the built-in example's: the Python FMU's start values).")
    ap.add_argument("--dest", default=str(DIST), help="output folder (default: dist/)")
    ap.add_argument("--name", default=None,
                    help=f"file name (default: {FMU_NAME}; with --fmi-version 3: {FMU3_NAME})")
    ap.add_argument("--fmi-version", type=int, choices=(2, 3), default=2,
                    help="the FMI standard: 2 (FMI 2.0, the default) or 3 (FMI 3.0 "
                         "co-simulation); the same model, variables and value references")
    ap.add_argument("--no-cache", action="store_true",
                    help="compile the binaries even when build/native-binaries/ has them from "
                         "the same sources, command line and compiler")
    ap.add_argument("--aircraft", default="", metavar="FILE",
                    help="aircraft TOML file (default: the built-in An-124-class example)")
    ap.add_argument("--V", type=float, default=100.0, metavar="M/S",
                    help="airspeed in flight, ground speed taxiing [m/s] (default 100)")
    ap.add_argument("--rho", type=float, default=None, metavar="KG/M3",
                    help="air density [kg/m3] (default 1.225, or ISA of --altitude)")
    ap.add_argument("--a-inf", type=float, default=None, metavar="M/S",
                    help=f"speed of sound [m/s] (default {limits.A_INF_DEFAULT:g}, ISA sea "
                         "level, or ISA of --altitude); the Mach number is V / a_inf")
    ap.add_argument("--altitude", type=float, default=None, metavar="M",
                    help="ISA altitude [m], 0 .. 20000: rho and a_inf together (not with "
                         "--rho or --a-inf)")
    ap.add_argument("--on-ground", action="store_true",
                    help="taxi on the runway (landing gear, runway inputs) instead of flight")
    ap.add_argument("--fuel-fraction", type=float, default=None, metavar="F",
                    help="wing fuel as a fraction of full tanks, 0 .. 1 [1]")
    ap.add_argument("--n-modes", type=int, default=None, metavar="N",
                    help="elastic base modes retained")
    for e in interface.ENGINES:
        for k, where in (("l_x1", "below"), ("l_x2", "forward of")):
            ap.add_argument(f"--{e}-{k.replace('_', '-')}", type=float, default=None,
                            metavar="M", dest=f"{e}__{k}",
                            help=f"{e} engine centre of mass {where} the bond reference point "
                                 "[m]")
    return ap


def flight_atmosphere(rho, a_inf, altitude) -> tuple[float, float]:
    """(rho [kg/m3], a_inf [m/s]) of the options: ``altitude`` [m] gives both
    (ISA, :mod:`epw_mmae.atmosphere`), otherwise each its own or the sea-level
    default.  ExportError (bad input) for --altitude with --rho or --a-inf, or
    an altitude out of range."""
    _use_own_package()
    from epw_mmae import atmosphere, limits
    if altitude is None:
        return (1.225 if rho is None else float(rho),
                limits.A_INF_DEFAULT if a_inf is None else float(a_inf))
    if rho is not None or a_inf is not None:
        raise ExportError(["--altitude gives rho and a_inf (ISA): not with --rho or --a-inf"],
                          bad_input=True)
    try:
        return atmosphere.isa(altitude)
    except ValueError as exc:
        raise ExportError([f"--altitude: {exc}"], bad_input=True) from None


def config_from_args(args) -> Config:
    _use_own_package()
    from epw_mmae import interface
    offsets = tuple((e, k, getattr(args, f"{e}__{k}")) for e in interface.ENGINES
                    for k in ("l_x1", "l_x2") if getattr(args, f"{e}__{k}") is not None)
    rho, a_inf = flight_atmosphere(args.rho, args.a_inf, args.altitude)
    return Config(aircraft=args.aircraft, V=args.V, rho=rho, a_inf=a_inf,
                  on_ground=args.on_ground,
                  fuel_fraction=args.fuel_fraction, n_modes=args.n_modes, offsets=offsets)


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    try:
        export(config_from_args(args), args.dest, name=args.name, cache=not args.no_cache,
               fmi_version=args.fmi_version)
    except ExportError as exc:
        print(exc, file=sys.stderr)
        return 2 if exc.bad_input else 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
