"""Build dist/EnginePylonWing.fmu (FMI 2.0 co-simulation) with pythonfmu.

    python build_fmu.py                  # build and validate dist/EnginePylonWing.fmu
    python build_fmu.py --dest DIR       # build into DIR instead
    python build_fmu.py --aircraft FILE  # the FMU of that aircraft, the file embedded in it,
                                         # into dist/<FILE's stem>/ (or --dest DIR)
    python build_fmu.py --variables-md   # print the FMU variable table (Markdown; docs/reference/variables.md)
    python -m build_fmu                  # the same from an installed wheel: into ./dist
    python build_fmu.py --native [...]   # the native (no-Python) FMU instead: native_fmu.py

Where the sources are (:data:`SRC`): ``fmu_src/`` beside this file in a
checkout; in an installed wheel this file is the top-level module
``build_fmu`` and the sources are the package ``epw_fmu_src`` beside it (the
slave, ``guard/``, ``native/``), the model package the installed ``epw_mmae``.
The FMU records the model package's version (``epw_mmae.__version__``): its
modelDescription's ``version`` and the slave's ``FMU_VERSION``.

Steps: pythonfmu's FmuBuilder packs the slave script ``fmu_src/EnginePylonWing.py``
and the model package ``fmu_src/epw_mmae`` (with its data, without
``__pycache__``) into ``resources/``; then

* the modelDescription.xml is post-processed, because pythonfmu 0.7.0 writes
  no units, ranges, UnitDefinitions, InitialUnknowns or DefaultExperiment:
  a ``unit`` on every Real variable and ``min``/``max`` where the interface
  (``epw_mmae.interface``) declares them, the ``<UnitDefinitions>`` with SI
  base-unit exponents, ``<InitialUnknowns>`` (the outputs and the calculated
  parameters, as fmpy's validator requires) and ``<DefaultExperiment>``;
* the FMU's guard (``fmu_src/guard/epw_guard.c``, C99) is compiled for
  linux64 with the system C compiler, and for win64 when the mingw-w64 cross
  compiler ``x86_64-w64-mingw32-gcc`` is present (Debian:
  ``apt-get install gcc-mingw-w64-x86-64``).  It becomes the FMU's binary
  (``binaries/<platform>/EnginePylonWing``) in front of pythonfmu's, which is
  renamed ``EnginePylonWing_pythonfmu``: it returns the statuses the slave
  logs (pythonfmu cannot return fmi2Error), checks pointers and buffers, and
  never calls an instance again after a fatal error.  Without the cross
  compiler the win64 binary is pythonfmu's own, unguarded (the build says
  so).  The guard's messages name the oldest Python the package supports,
  passed to its compile (``-DEPW_PYTHON_MIN_MAJOR/MINOR``) from the
  distribution's ``requires-python`` (:func:`python_minimum`: pyproject.toml
  in a checkout, the installed distribution's metadata from a wheel), the one
  place that number is written;

and the result is validated with ``fmpy.validation.validate_fmu``: any
problem fails the build.  The output names and units are also checked
against the model's own (``epw_mmae.statespace``).

The FMU is reproducible (``reproducible_fmu``, beside this file): the same
commit, options and toolchain give the same bytes in any folder at any
time.  pythonfmu's GUID (a time-based UUID) and date are replaced: the GUID
is made from the model fingerprint of the start values
(``epw_mmae.component.start_fingerprint``), the version and the
modelDescription without its GUID and date (:func:`python_guid`), compiled
into the guard, which checks it at ``fmi2Instantiate`` (pythonfmu's own
library ignores the GUID it is given, and the slave's ``guid`` attribute is
only read by pythonfmu's builder); ``generationDateAndTime`` is
``SOURCE_DATE_EPOCH`` (default: HEAD's commit time; left out without
either).  Beside the FMU, ``EnginePylonWing.fmu.json`` is its manifest.

``--aircraft FILE`` (:func:`embedded_aircraft`): the FMU of a user's
aircraft file, self-contained.  The file is validated once here (the
reader's checks and the model built at the FMU's start values; every
problem in one error, exit status 2, nothing written to ``--dest``) and
embedded with the modal-data file its ``[airframe]`` table names, if any,
and nothing else, as ``resources/aircraft/<name>`` and
``resources/aircraft/<modal_file>`` (so that reference still resolves
relative to the embedded file; it must be a relative path without ``..``).
The slave's ``FMU_AIRCRAFT`` line names the embedded file; an empty
``aircraft`` parameter then means it (a host may still give another path),
the modelDescription's start values are that aircraft's
(``epw_mmae.interface.fmu_variables``), and the GUID also hashes the
embedded files' bytes.  Without ``--aircraft`` the build is the built-in
example's, byte for byte as before.
"""

from __future__ import annotations

import argparse
import ast
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import zipfile
from collections.abc import Sequence
from pathlib import Path, PurePosixPath
from xml.dom.minidom import parseString
from xml.etree import ElementTree as ET

ROOT = Path(__file__).resolve().parent
# a checkout: fmu_src/ beside this file; an installed wheel: this file is the
# top-level module build_fmu, the sources the package epw_fmu_src beside it
IN_CHECKOUT = (ROOT / "fmu_src" / "EnginePylonWing.py").is_file()
SRC = ROOT / "fmu_src" if IN_CHECKOUT else ROOT / "epw_fmu_src"
SCRIPT = SRC / "EnginePylonWing.py"
PACKAGE = SRC / "epw_mmae" if IN_CHECKOUT else ROOT / "epw_mmae"
GUARD_SOURCE = SRC / "guard" / "epw_guard.c"
NATIVE_SOURCES = SRC / "native"
# the rules for fmi2Instantiate's arguments, one header compiled into both FMUs
INSTANTIATE_RULES = NATIVE_SOURCES / "epw_fmi_args.h"
# the root modules of the build (a checkout's root, an install's site-packages)
BUILD_MODULES = ("build_fmu.py", "native_fmu.py", "reproducible_fmu.py")
# installed, the default destination is ./dist of the working directory
DIST = ROOT / "dist" if IN_CHECKOUT else Path("dist")
FMU_NAME = "EnginePylonWing.fmu"
MODEL_IDENTIFIER = "EnginePylonWing"
INNER_NAME = "EnginePylonWing_pythonfmu"   # pythonfmu's library behind the guard
MINGW_CC = "x86_64-w64-mingw32-gcc"
DISTRIBUTION = "enginepylonwing"       # pyproject.toml's [project] name
# pythonfmu's builder options (the capability flags), recorded in the manifest
BUILDER_OPTIONS = {"canGetAndSetFMUstate": True, "canSerializeFMUstate": True,
                   "needsExecutionTool": False, "canHandleVariableCommunicationStepSize": True}

# resources/aircraft/: the aircraft file of build --aircraft and its modal data
AIRCRAFT_DIR = "aircraft"

# FMI 2.0 order of the children of fmiModelDescription
_ORDER = ("ModelExchange", "CoSimulation", "UnitDefinitions", "TypeDefinitions", "LogCategories",
          "DefaultExperiment", "VendorAnnotations", "ModelVariables", "ModelStructure")


class BuildError(RuntimeError):
    """The FMU could not be built or does not validate; ``problems`` lists why;
    ``bad_input``: the options or the environment given are refused (exit
    status 2), not the sources or the toolchain (1)."""

    def __init__(self, problems, bad_input: bool = False):
        self.problems = list(problems)
        self.bad_input = bool(bad_input)
        super().__init__("FMU build failed:\n  - " + "\n  - ".join(self.problems))


def _repro():
    """``reproducible_fmu`` beside this file (the packing both FMUs share)."""
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    import reproducible_fmu
    return reproducible_fmu


def source_files() -> list[Path]:
    """Every file the FMU is built from: the sources (no caches), the model
    package and the build's own modules.  An FMU older than one of them is
    stale (``harness.fmu_run.fmu_path`` rebuilds it)."""
    def tree(d: Path):
        return [p for p in d.rglob("*") if p.is_file() and "__pycache__" not in p.parts
                and p.suffix not in (".pyc", ".pyo")]
    files = tree(SRC) + ([] if PACKAGE.is_relative_to(SRC) else tree(PACKAGE))
    files += [ROOT / m for m in BUILD_MODULES if (ROOT / m).is_file()]
    return sorted(set(files))


def check_sources() -> list[str]:
    """Problems with the sources: each missing file, named with where it was
    looked for."""
    where = ("fmu_src/ of the checkout" if IN_CHECKOUT else
             "the installed packages epw_fmu_src and epw_mmae (reinstall the wheel)")
    return [f"{p} is missing (looked in {where})"
            for p in (SCRIPT, PACKAGE / "__init__.py", PACKAGE / "data" / "an124.toml",
                      GUARD_SOURCE, INSTANTIATE_RULES) if not p.is_file()]


def package_version(package: Path = PACKAGE) -> str:
    """``__version__`` of the model package in ``package`` (its
    ``__init__.py`` read, not imported: the version of the files that ship)."""
    init = Path(package) / "__init__.py"
    try:
        tree = ast.parse(init.read_text(encoding="utf-8"), str(init))
    except (OSError, SyntaxError, UnicodeDecodeError) as exc:
        raise BuildError([f"{init}: cannot be read ({exc})"]) from None
    for node in tree.body:
        if (isinstance(node, ast.Assign) and len(node.targets) == 1
                and isinstance(node.targets[0], ast.Name) and node.targets[0].id == "__version__"
                and isinstance(node.value, ast.Constant) and isinstance(node.value.value, str)):
            return node.value.value
    raise BuildError([f"{init}: no __version__ = \"...\" (a string literal) at the top level"])


_SLAVE_VERSION_LINE = re.compile(r"^FMU_VERSION = .*$", re.MULTILINE)


_SLAVE_AIRCRAFT_LINE = re.compile(r"^FMU_AIRCRAFT = .*$", re.MULTILINE)


def _stage_slave(tmp: Path, version: str, aircraft: str | None = None) -> Path:
    """A copy of the slave with the model package's version written into its
    ``FMU_VERSION = ...`` line (exactly one), and the embedded aircraft
    file's name (``"aircraft/<name>"``) into its ``FMU_AIRCRAFT = ...`` line
    when ``aircraft`` is given (without, that line is left as it is: None)."""
    text = SCRIPT.read_text(encoding="utf-8")
    text, n = _SLAVE_VERSION_LINE.subn(f"FMU_VERSION = {version!r}", text)
    if n != 1:
        raise BuildError([(f"{SCRIPT}: {n} lines 'FMU_VERSION = ...' at the start of a line "
                          "(allowed: exactly 1, where the build writes the version)")])
    if aircraft is not None:
        text, n = _SLAVE_AIRCRAFT_LINE.subn(f"FMU_AIRCRAFT = {aircraft!r}", text)
        if n != 1:
            raise BuildError([(f"{SCRIPT}: {n} lines 'FMU_AIRCRAFT = ...' at the start of a "
                              "line (allowed: exactly 1, where the build names the embedded "
                              "aircraft file)")])
    dest = tmp / "slave" / SCRIPT.name
    dest.parent.mkdir()
    dest.write_text(text, encoding="utf-8")
    return dest


def _model_modules():
    """The model package's interface and aircraft modules (from PACKAGE)."""
    if str(PACKAGE.parent) not in sys.path:
        sys.path.insert(0, str(PACKAGE.parent))
    from epw_mmae import aircraft, interface
    return interface, aircraft


def fmu_variables(embedded: EmbeddedAircraft | None = None):
    """The FMU's variables (``epw_mmae.interface.fmu_variables`` of the
    example, or of the ``embedded`` aircraft)."""
    interface, aircraft = _model_modules()
    if embedded is None:
        return interface.fmu_variables(aircraft.example_aircraft())
    return interface.fmu_variables(embedded.aircraft, embedded.name)


class EmbeddedAircraft:
    """An aircraft file validated for ``build --aircraft``, and what of it the
    FMU carries.

    Attributes
    ----------
    source : Path
        The file given.
    name : str
        The aircraft file's name in the FMU's resources, ``"aircraft/<name>"``.
    members : dict of str -> bytes
        Every file embedded, by its name under ``resources/`` (the aircraft
        file; the modal-data file its ``[airframe]`` names, at the same path
        relative to it): the bytes that were validated.
    aircraft : Aircraft
        The aircraft read from them.
    """

    # a plain class, not a dataclass: this module is also loaded by file path
    # without an entry in sys.modules (tests, harness.fmu_run), where
    # dataclasses cannot resolve the module's annotations

    def __init__(self, source: Path, name: str, members: dict, aircraft):
        self.source, self.name, self.members, self.aircraft = source, name, members, aircraft

    def sha256(self) -> dict:
        """SHA-256 (hex) of each embedded file's bytes, by name."""
        return {n: hashlib.sha256(b).hexdigest() for n, b in sorted(self.members.items())}

    def stage(self, tmp: Path) -> Path:
        """Write the embedded files under ``tmp`` (``tmp/aircraft/...``, a
        project folder of the FmuBuilder); the staged aircraft file is read
        again and must be the aircraft validated."""
        _, aircraft = _model_modules()
        for name, data in self.members.items():
            out = tmp.joinpath(*PurePosixPath(name).parts)
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_bytes(data)
        staged = tmp.joinpath(*PurePosixPath(self.name).parts)
        try:
            again = aircraft.load_aircraft(staged)
        except aircraft.AircraftError as exc:
            raise BuildError([f"the embedded copy of {self.source}: {m}"
                              for m in exc.problems]) from None
        if repr(again) != repr(self.aircraft):
            raise BuildError([(f"the embedded copy of {self.source} is not the aircraft "
                               "validated (a file changed during the build?)")])
        return tmp / AIRCRAFT_DIR


def _start_params(variables):
    """(parameters by name, mount inputs in order) at the variables' start values."""
    from epw_mmae import interface, statespace
    start = {v.name: v.start for v in variables}
    params = {v.name: v.start for v in variables if v.causality == "parameter"}
    return params, [float(start[n]) for n in statespace.mount_parameter_names(interface.ENGINES)]


def embedded_aircraft(path: str | Path) -> EmbeddedAircraft:
    """Validate the aircraft file ``path`` for ``build --aircraft`` and read
    what the FMU will carry of it.

    Checked once, here: the aircraft reader's checks (every problem of the
    file and of the modal data its ``[airframe]`` names), the FMU's engines,
    a modal file named by a relative path inside the file's folder (it is
    embedded at that path), and the FMU's model built at its start values
    (what the FMU does at initialisation when the host changes nothing).

    Raises
    ------
    BuildError
        ``bad_input``, every problem in one error, each naming the file.
    """
    interface, aircraft = _model_modules()
    from epw_mmae import component

    src = Path(path)
    where = f"--aircraft {str(path)!r}"
    try:
        ac = aircraft.load_aircraft(src)
    except aircraft.AircraftError as exc:
        raise BuildError([f"{where}: {m}" for m in exc.problems], bad_input=True) from None
    problems = []
    if set(ac.engine_names) != set(interface.ENGINES):
        problems.append(f"{where}: engines {sorted(ac.engine_names)!r} (the FMU needs exactly "
                        f"the engines {list(interface.ENGINES)!r})")
    try:
        name, members = _aircraft_members(src, ac, where, problems)
    except (OSError, UnicodeDecodeError, aircraft.AircraftError) as exc:
        # the file was read a moment ago: changed or removed since
        raise BuildError([f"{where}: cannot be read again ({exc})"], bad_input=True) from None
    if problems:
        raise BuildError(problems, bad_input=True)
    emb = EmbeddedAircraft(source=src, name=name, members=members, aircraft=ac)
    params, mount = _start_params(fmu_variables(emb))
    try:
        component.configure(params, mount, fmu_variables(emb), default_aircraft=str(src))
    except component.ConfigurationError as exc:
        raise BuildError([f"{where}: the FMU's model at its start values: {m}"
                          for m in exc.problems], bad_input=True) from None
    return emb


def _aircraft_members(src: Path, ac, where: str, problems: list) -> tuple[str, dict]:
    """(the aircraft file's name in resources/, every file to embed by name):
    the file given and the modal-data file its ``[airframe]`` names; the
    problems found are appended to ``problems``."""
    _, aircraft = _model_modules()
    toml_bytes = src.read_bytes()
    name = f"{AIRCRAFT_DIR}/{src.name}"
    members = {name: toml_bytes}
    if ac.airframe is not None:
        # the reference as the file writes it (the reader resolved it against the file's folder)
        from epw_mmae import limits
        from epw_mmae.datafile import file_failer, parse_toml
        mf = parse_toml(toml_bytes.decode("utf-8"), limits.TOML_MAX_DEPTH,
                        file_failer("--aircraft", src, aircraft.AircraftError))
        mf = mf["airframe"]["modal_file"]
        rel = PurePosixPath(*Path(mf).parts) if not Path(mf).is_absolute() else None
        if rel is None or ".." in rel.parts or not rel.parts:
            problems.append(f"{where}: airframe.modal_file: {mf!r} is not a path relative to the "
                            "aircraft file's folder (the FMU embeds the modal data at that path "
                            "beside the embedded aircraft file; allowed: a relative path "
                            "without '..')")
        else:
            blob = (src.parent / Path(mf)).read_bytes()
            if hashlib.sha256(blob).hexdigest() != ac.airframe.sha256:
                problems.append(f"{where}: airframe.modal_file: {mf!r} changed while it was read")
            modal_name = f"{AIRCRAFT_DIR}/{rel.as_posix()}"
            if modal_name == name:
                problems.append(f"{where}: airframe.modal_file: {mf!r} is the aircraft file")
            members[modal_name] = blob
    return name, members


def _stage_package(tmp: Path) -> Path:
    """A copy of the model package without caches (the FMU's resources/epw_mmae),
    and without the Nastran importer (``epw_mmae.nastran``: a tool of its own
    environment, never needed by the FMU at run time)."""
    dest = tmp / PACKAGE.name

    def ignore(folder, names):
        skip = set(shutil.ignore_patterns("__pycache__", "*.pyc", "*.pyo")(folder, names))
        if Path(folder).resolve() == PACKAGE.resolve():
            skip |= {"nastran"} & set(names)
        return skip

    shutil.copytree(PACKAGE, dest, ignore=ignore)
    if not (dest / "data" / "an124.toml").is_file():
        raise BuildError([f"{PACKAGE}/data/an124.toml is missing"])
    return dest


def _fmi_number(v) -> str:
    return repr(float(v)) if not isinstance(v, int) or isinstance(v, bool) else str(v)


_KEEP = object()


def postprocess_model_description(xml_bytes: bytes, variables,
                                  version: str | None = None, *, guid: str | None = None,
                                  generated=_KEEP) -> bytes:
    """Units, ranges, UnitDefinitions, InitialUnknowns and DefaultExperiment
    (and the ``version`` and ``guid`` attributes, when given).

    ``variables``: the interface's table, in value-reference order; the
    modelDescription must list exactly these.  ``generated``: the
    ``generationDateAndTime`` (None: the attribute left out; not given:
    pythonfmu's kept).
    """
    interface, _ = _model_modules()
    root = ET.fromstring(xml_bytes)
    if version is not None:
        root.set("version", version)
    if guid is not None:
        root.set("guid", guid)
    if generated is None:
        root.attrib.pop("generationDateAndTime", None)
    elif generated is not _KEEP:
        root.set("generationDateAndTime", generated)
    for el in root.iter():      # drop pythonfmu's pretty-print whitespace before re-indenting
        if el.text is not None and not el.text.strip():
            el.text = None
        if el.tail is not None and not el.tail.strip():
            el.tail = None
    problems = []
    mv = root.find("ModelVariables")
    xml_vars = list(mv)
    if [v.get("name") for v in xml_vars] != [v.name for v in variables]:
        problems.append("the modelDescription's variables are not the interface's (names or "
                        "order differ)")
        raise BuildError(problems)
    used = set()
    initial_unknowns = []
    for i, (x, var) in enumerate(zip(xml_vars, variables), start=1):
        name = var.name
        if not x.get("description"):
            problems.append(f"{name}: no description")
        el = x.find(var.type)
        if el is None:
            problems.append(f"{name}: not a {var.type} in the modelDescription")
            continue
        if var.type == "Real":
            if var.unit is None:
                problems.append(f"{name}: no unit in epw_mmae.interface")
            elif var.unit not in interface.UNIT_DEFINITIONS:
                problems.append(f"{name}: unit {var.unit!r} has no definition in "
                                "epw_mmae.interface.UNIT_DEFINITIONS")
            else:
                el.set("unit", var.unit)
                used.add(var.unit)
        if var.type in ("Real", "Integer"):
            if var.min is not None:
                el.set("min", _fmi_number(var.min))
            if var.max is not None:
                el.set("max", _fmi_number(var.max))
        caus = x.get("causality")
        if caus == "calculatedParameter" or (caus == "output" and x.get("initial") != "exact"):
            initial_unknowns.append(i)
    if problems:
        raise BuildError(problems)

    for tag in ("UnitDefinitions", "DefaultExperiment"):
        for old in root.findall(tag):
            root.remove(old)
    ud = ET.Element("UnitDefinitions")
    for name, exps in interface.UNIT_DEFINITIONS.items():
        u = ET.SubElement(ud, "Unit", {"name": name})
        ET.SubElement(u, "BaseUnit", {k: str(e) for k, e in exps.items()})
    de = ET.Element("DefaultExperiment", interface.DEFAULT_EXPERIMENT)

    ms = root.find("ModelStructure")
    for old in ms.findall("InitialUnknowns"):
        ms.remove(old)
    iu = ET.Element("InitialUnknowns")
    for i in initial_unknowns:
        ET.SubElement(iu, "Unknown", {"index": str(i)})
    # ModelStructure children order: Outputs, Derivatives, InitialUnknowns
    ms.append(iu)

    children = list(root) + [ud, de]
    for c in list(root):
        root.remove(c)
    for c in sorted(children, key=lambda c: _ORDER.index(c.tag)):
        root.append(c)
    text = ET.tostring(root, encoding="UTF-8")
    return parseString(text).toprettyxml(indent="  ", encoding="UTF-8")


def _rewrite_zip(src: Path, dest: Path, md: bytes, binaries=None, renames=None,
                 epoch: int | None = None) -> None:
    """The FMU with the new modelDescription, the guard binaries in place of
    pythonfmu's (renamed), and no caches or bytecode; written atomically and
    reproducibly (``reproducible_fmu.write_zip``: sorted, entries dated
    ``epoch``)."""
    binaries, renames = binaries or {}, renames or {}
    members = {}
    for name, data in _repro().read_members(src).items():
        if name == "modelDescription.xml":
            continue
        if "__pycache__" in name.split("/") or name.endswith((".pyc", ".pyo")):
            continue
        if name in renames:
            members[renames[name]] = data
            data = Path(binaries[name]).read_bytes()
        members[name] = data
    members["modelDescription.xml"] = md
    _repro().write_zip(dest, members, epoch)


def python_guid(md_without_guid: bytes, fingerprint: str, version: str,
                embedded: dict | None = None) -> str:
    """The Python FMU's GUID: a SHA-256 of the model fingerprint of the start
    values, the version and the modelDescription written without GUID and
    date, and (``build --aircraft``) ``embedded``, the SHA-256 of each
    embedded aircraft file by name (:meth:`EmbeddedAircraft.sha256`).  The
    same sources give the same GUID on every machine, at every build;
    another model, version, variable table or embedded file another."""
    parts = [fingerprint, version, hashlib.sha256(md_without_guid).hexdigest()]
    if embedded is not None:        # none: the example's GUID, as it always was
        parts.append(dict(sorted(embedded.items())))
    h = hashlib.sha256(json.dumps(parts).encode())
    return _repro().guid_of(h.hexdigest())


def _start_problems(md: bytes, variables) -> list[str]:
    """Where the modelDescription's start values (the slave's, as pythonfmu
    wrote them) are not the variables' (a slave that did not read the
    embedded aircraft would write the example's)."""
    want = {v.name: v for v in variables}
    problems = []
    for x in ET.fromstring(md).find("ModelVariables"):
        v = want.get(x.get("name"))
        el = x.find(v.type) if v is not None else None
        if el is None or el.get("start") is None or v.start is None:
            continue
        got = el.get("start")
        if v.type == "Real":
            ok = float(got) == float(f"{float(v.start):.16g}")
        elif v.type == "Integer":
            ok = int(got) == int(v.start)
        elif v.type == "Boolean":
            ok = got == ("true" if v.start else "false")
        else:
            ok = got == str(v.start)
        if not ok:
            problems.append(f"{v.name}: start {got!r} in the modelDescription, {v.start!r} in "
                            "the interface")
    return problems


def check_against_model(variables) -> list[str]:
    """The FMU output names and units exist in the model, in flight and on the ground."""
    interface, aircraft = _model_modules()
    from epw_mmae.statespace import build_model

    ac = aircraft.load_aircraft(None)
    problems = []
    outputs = {v.name: v.unit for v in variables if v.causality == "output"}
    for case in ("flight", "ground"):
        model = build_model(ac, case=case, V=100.0 if case == "flight" else 10.0)
        units = dict(zip(model.output_names, model.output_units))
        for name, unit in outputs.items():
            if name not in units:
                problems.append(f"{case}: the model has no output {name!r}")
            elif units[name] != unit:
                problems.append(f"{case}: output {name!r} has unit {units[name]!r} in the model, "
                                f"{unit!r} in the FMU")
        extra = set(model.physical_inputs) - set(interface.PHYSICAL_INPUTS)
        if extra:
            problems.append(f"{case}: model inputs {sorted(extra)} are not FMU inputs")
    return problems


def fmi_include_dir() -> Path:
    """The FMI 2.0 headers (fmpy ships the standard's headers)."""
    import fmpy
    d = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (d / "fmi2Functions.h").is_file():
        raise BuildError([f"the FMI 2.0 headers are not in {d} (fmpy installed?)"])
    return d


_REQUIRES_MIN = re.compile(r"^\s*>=\s*(\d+)\.(\d+)(?:\.\d+)*\s*$")


def python_minimum(requires_python: str | None = None) -> tuple[int, int]:
    """The oldest Python the package supports, (major, minor).

    Parameters
    ----------
    requires_python : str, optional
        A ``requires-python`` specifier such as ``">=3.10"`` (or
        ``">=3.10, <4"``).  By default the distribution's own, the one place
        the number is written: ``requires-python`` of ``pyproject.toml`` in a
        checkout, the ``Requires-Python`` of the installed distribution's
        metadata when this module comes from the wheel.

    Returns
    -------
    tuple of int
        ``(3, 10)`` for ``">=3.10"``.

    Raises
    ------
    BuildError
        When the specifier cannot be found, or has no ``>=X.Y`` clause.
    """
    where = "the argument"
    if requires_python is None:
        if IN_CHECKOUT:
            where = str(ROOT / "pyproject.toml")
            try:
                import tomllib
            except ModuleNotFoundError:     # Python 3.10: the backport (a dependency there)
                import tomli as tomllib
            try:
                project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
            except (OSError, ValueError) as exc:
                raise BuildError([f"{where}: cannot be read ({exc})"]) from None
            requires_python = project.get("project", {}).get("requires-python")
        else:
            from importlib import metadata
            where = f"the metadata of the installed distribution {DISTRIBUTION!r}"
            try:
                requires_python = metadata.metadata(DISTRIBUTION).get("Requires-Python")
            except metadata.PackageNotFoundError:
                raise BuildError([(f"{where}: not installed (reinstall the wheel: pip install "
                                   f"{DISTRIBUTION})")]) from None
        if not requires_python:
            raise BuildError([f"{where}: no requires-python (allowed: \">=X.Y\")"])
    for clause in str(requires_python).split(","):
        m = _REQUIRES_MIN.match(clause)
        if m:
            return int(m.group(1)), int(m.group(2))
    raise BuildError([(f"{where}: requires-python {requires_python!r} has no \">=X.Y\" clause "
                       "(the guard's messages name the oldest Python from it)")])


def compile_guard(platform: str, out: Path, guid: str,
                  python_min: tuple[int, int] | None = None,
                  extra_flags: Sequence[str] = ()) -> bool:
    """Compile the guard for ``platform`` ("linux64" or "win64") into ``out``;
    False when the compiler for it is not installed (win64 only).
    ``python_min``: the oldest Python its messages name (default
    :func:`python_minimum`); ``extra_flags``: more compiler options (the
    fuzz test's sanitizers, tests/test_fuzz.py)."""
    major, minor = python_min or python_minimum()
    if platform == "linux64":
        cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
        if not cc:
            raise BuildError(["no C compiler (cc/gcc) for the FMU's guard"])
        cmd = [cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-shared", "-fPIC",
               "-fvisibility=hidden"]
        tail = ["-ldl", "-lpthread"]
    else:
        cc = shutil.which(MINGW_CC)
        if not cc:
            return False
        cmd = [cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-shared",
               "-static-libgcc"]
        tail = []
    # reproducible: no build path in the object, a deterministic build-id or PE header
    cmd += _repro().c_flags(platform, (SRC, fmi_include_dir()))
    # -I native/: the shared rules for fmi2Instantiate's arguments (epw_fmi_args.h);
    # the names of what resources/ holds, which the guard checks before pythonfmu runs
    cmd += [f"-I{fmi_include_dir()}", f"-I{NATIVE_SOURCES}", f'-DEPW_GUID="{guid}"',
            f'-DEPW_INNER_NAME="{INNER_NAME}"', f'-DEPW_SLAVE_SCRIPT="{SCRIPT.name}"',
            f'-DEPW_MODEL_PACKAGE="{PACKAGE.name}"',
            f"-DEPW_PYTHON_MIN_MAJOR={major}", f"-DEPW_PYTHON_MIN_MINOR={minor}",
            *extra_flags, str(GUARD_SOURCE), "-o", str(out)] + tail
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise BuildError([f"compiling the guard for {platform} failed:\n{r.stderr}"])
    return True


def _zip_text(fmu, name: str) -> str:
    """The text of member ``name`` of the zip file ``fmu``."""
    with zipfile.ZipFile(fmu) as z:
        return z.read(name).decode("utf-8")


def build_date() -> tuple[int | None, str]:
    """(the build date [s since 1970 UTC] or None, where from):
    ``SOURCE_DATE_EPOCH``, else the commit time of HEAD (a checkout), else none."""
    repro = _repro()
    try:
        return repro.source_date_epoch(ROOT)
    except repro.ReproducibilityError as exc:
        raise BuildError(exc.problems, bad_input=True) from None


def _sources_in_root() -> list[str]:
    """The paths (relative to ROOT) the FMU is built from, for the manifest's dirty check."""
    out = []
    for p in (SRC, PACKAGE, *(ROOT / m for m in BUILD_MODULES), ROOT / "pyproject.toml"):
        if p.is_relative_to(ROOT) and p.exists():
            out.append(p.relative_to(ROOT).as_posix())
    return sorted(set(out))


def default_dest(aircraft: str | Path | None = None) -> Path:
    """Where the FMU goes without ``--dest``: :data:`DIST` for the example;
    ``DIST/<the aircraft file's stem>/`` for ``--aircraft FILE``, so that it
    never replaces the example's FMU, which the studies run
    (``harness.fmu_run.fmu_path``)."""
    return DIST / Path(aircraft).stem if aircraft else DIST


def build(dest_dir: str | Path | None = None, *, check_model: bool = True, quiet: bool = False,
          aircraft: str | Path | None = None) -> Path:
    """Build, post-process and validate the FMU; returns its path (its
    manifest, ``<path>.json``, beside it).  ``dest_dir``: the folder
    (default :func:`default_dest`).  ``aircraft``: an aircraft file to embed
    as the FMU's default (:func:`embedded_aircraft`); None or "": the
    built-in example."""
    from fmpy.validation import validate_fmu
    from pythonfmu import FmuBuilder

    dest_dir = Path(dest_dir) if dest_dir is not None else default_dest(aircraft)
    problems = check_sources()
    if problems:
        raise BuildError(problems)
    version = package_version()
    epoch, epoch_from = build_date()
    # validated before anything is written to dest_dir
    embedded = embedded_aircraft(aircraft) if aircraft else None
    try:
        dest_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BuildError([(f"--dest {str(dest_dir)!r}: cannot be created "
                          f"({exc.strerror or exc})")], bad_input=True) from None
    variables = fmu_variables(embedded)
    if check_model:
        problems = check_against_model(variables)
        if problems:
            raise BuildError(problems)
    with tempfile.TemporaryDirectory(prefix="epw_fmu_build_") as tmp:
        tmp = Path(tmp)
        pkg = _stage_package(tmp)
        project = [pkg]
        if embedded is not None:
            project.append(embedded.stage(tmp / "embedded"))
        raw = FmuBuilder.build_FMU(
            _stage_slave(tmp, version, embedded.name if embedded else None), dest=tmp / "raw",
            project_files=project, **BUILDER_OPTIONS)
        with zipfile.ZipFile(raw) as z:
            md = z.read("modelDescription.xml")
            names = z.namelist()
            for name, data in (embedded.members.items() if embedded else ()):
                if f"resources/{name}" not in names or z.read(f"resources/{name}") != data:
                    raise BuildError([f"resources/{name} in the FMU is not the file validated"])
        for required in ("resources/EnginePylonWing.py", "resources/epw_mmae/__init__.py",
                         "resources/epw_mmae/stepping.py", "resources/epw_mmae/interface.py",
                         "resources/epw_mmae/data/an124.toml",
                         "binaries/linux64/EnginePylonWing.so"):
            if required not in names:
                raise BuildError([f"{required} is missing from the FMU"])
        problems = _start_problems(md, variables)
        if problems:
            raise BuildError(problems)
        slave = _zip_text(raw, f"resources/{SCRIPT.name}")
        if f"\nFMU_VERSION = {version!r}" not in slave:
            raise BuildError([(f"resources/{SCRIPT.name} in the FMU does not record the version "
                              f"{version!r} (FMU_VERSION)")])
        # the GUID from what defines the FMU (not pythonfmu's time-based one), then
        # the modelDescription with it and the build date
        _model_modules()
        from epw_mmae.component import start_fingerprint
        fingerprint = start_fingerprint(
            variables, str(embedded.source) if embedded is not None else None)
        guid = python_guid(postprocess_model_description(md, variables, version, guid="",
                                                         generated=None),
                           fingerprint, version, embedded.sha256() if embedded else None)
        md = postprocess_model_description(md, variables, version, guid=guid,
                                           generated=_repro().fmi_date(epoch))
        binaries = {}          # zip name -> file to put there (replacing pythonfmu's)
        renames = {}           # pythonfmu's binary -> its new name behind the guard
        python_min = python_minimum()
        for platform, ext in (("linux64", ".so"), ("win64", ".dll")):
            original = f"binaries/{platform}/{MODEL_IDENTIFIER}{ext}"
            if original not in names:
                continue
            out = tmp / f"guard_{platform}{ext}"
            if compile_guard(platform, out, guid, python_min):
                binaries[original] = out
                renames[original] = f"binaries/{platform}/{INNER_NAME}{ext}"
            elif not quiet:
                print(f"note: {MINGW_CC} not found: the win64 binary is pythonfmu's own, without "
                      "the guard (apt-get install gcc-mingw-w64-x86-64)", file=sys.stderr)
        out = dest_dir / FMU_NAME
        _repro().manifest_path(out).unlink(missing_ok=True)    # an earlier build's
        _rewrite_zip(Path(raw), out, md, binaries, renames, epoch)
    problems = validate_fmu(str(out))
    if problems:
        raise BuildError(["validate_fmu: " + p for p in problems])
    repro = _repro()
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    guarded = sorted(p for p in ("linux64", "win64")
                     if any(n.startswith(f"binaries/{p}/") for n in binaries))
    repro.write_manifest(
        out, kind="python", fmi_version="2.0", model_identifier=MODEL_IDENTIFIER,
        version=version, **repro.git_state(ROOT, _sources_in_root()),
        source_date_epoch=epoch, source_date_epoch_from=epoch_from,
        generation_date_and_time=repro.fmi_date(epoch),
        options={"builder": dict(BUILDER_OPTIONS), "guard": guarded,
                 "python_minimum": ".".join(map(str, python_min)),
                 **({"aircraft": {"source": str(embedded.source.resolve()),
                                  "embedded": embedded.sha256()}} if embedded else {})},
        model_fingerprint=fingerprint, guid=guid,
        toolchain=repro.toolchain(cc, shutil.which(MINGW_CC) if "win64" in guarded else None))
    return out


def _table(rows) -> str:
    """The variable table (Markdown) of ``(name, causality, type, unit, start,
    description)`` rows, parameters first, then inputs and outputs."""
    order = {"parameter": 0, "calculatedParameter": 1, "input": 2, "output": 3}
    rows = [r for _, r in sorted(enumerate(rows), key=lambda ir: (order.get(ir[1][1], 9), ir[0]))]
    lines = ["| name | causality | type | unit | start | description |",
             "|---|---|---|---|---|---|"]
    for name, causality, typ, unit, start, desc in rows:
        desc = (desc or "").replace("|", "\\|")
        lines.append(f"| `{name}` | {causality} | {typ} | {unit or ''} | {start} | {desc} |")
    return "\n".join(lines)


def variables_markdown(fmu: str | Path) -> str:
    """The variable table (Markdown), generated from a built FMU's modelDescription."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu))
    rows = []
    for v in md.modelVariables:
        start = "" if v.start is None else str(v.start)
        if v.type == "String" and v.start is not None:
            start = f'"{v.start}"'
        rows.append((v.name, v.causality, v.type, v.unit, start, v.description))
    return _table(rows)


def variables_table(variables=None) -> str:
    """The same table generated from ``epw_mmae.interface`` without building
    the FMU (the documentation site's FMU reference): the start values as the
    modelDescription writes them (pythonfmu: a Real with 16 significant digits)."""
    def start(v):
        if v.start is None or v.causality in ("calculatedParameter", "output"):
            return ""
        if v.type == "Real":
            return f"{float(v.start):.16g}"
        if v.type == "Boolean":
            return "true" if v.start else "false"
        if v.type == "String":
            return f'"{v.start}"'
        return str(int(v.start))

    variables = fmu_variables() if variables is None else variables
    return _table([(v.name, v.causality, v.type, v.unit, start(v), v.description)
                   for v in variables])


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if "--native" in argv:
        # the native FMU has an exporter of its own (native_fmu.py, beside this file)
        if str(ROOT) not in sys.path:
            sys.path.insert(0, str(ROOT))
        import native_fmu
        return native_fmu.main([a for a in argv if a != "--native"])
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--native", action="store_true",
                    help="export the native (no-Python) FMU instead; its options: "
                         "python build_fmu.py --native --help")
    ap.add_argument("--dest", default=None,
                    help="output folder (default: dist/; with --aircraft FILE: dist/<FILE's "
                         "stem>/, beside the example's FMU, never over it)")
    ap.add_argument("--aircraft", default="", metavar="FILE",
                    help="an aircraft TOML file (with the modal data its [airframe] names) "
                         "to embed as the FMU's default aircraft: validated now, the FMU "
                         "self-contained (default: the built-in An-124-class example)")
    ap.add_argument("--variables-md", action="store_true",
                    help="print the variable table (Markdown) of the FMU in --dest, building "
                         "it first if it is not there")
    args = ap.parse_args(argv)
    try:
        if args.dest is None:
            args.dest = str(default_dest(args.aircraft))
        if args.variables_md:
            fmu = Path(args.dest) / FMU_NAME
            if args.aircraft or not fmu.is_file():
                fmu = build(args.dest, aircraft=args.aircraft)
            print(variables_markdown(fmu))
            return 0
        out = build(args.dest, aircraft=args.aircraft)
    except BuildError as exc:
        print(exc, file=sys.stderr)
        return 2 if exc.bad_input else 1
    print(f"built and validated {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
