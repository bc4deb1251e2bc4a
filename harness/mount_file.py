"""The mount file: the FMU's mount inputs as a JSON parameter file, written
and read here, validated against the FMU's own input ranges.

What ``tune`` writes and ``--mount FILE``, the campaign's ``[[mounts]] file``
and users' simulators read.  Layout (version 1)::

    {"header": {"format": "EnginePylonWing FMU mount inputs", "version": 1,
                "fmu": "EnginePylonWing.fmu (FMI 2.0 co-simulation): start values of its inputs",
                "units": {"outer.b_d1": "N/m", ...},
                "meta": {"scheme": "fig2", "quick": false, ...}},
     "start_values": {"outer.b_d1": 5e8, ..., "outer.H_p": 1.1e5, "inner.b_d1": ...}}

or a flat JSON object of the FMU's mount inputs (``{"outer.b_d1": 5e8, ...}``),
or an SSP 1.0 parameter set (``.ssv``, :func:`save_mount_ssv`): one ``Real``
parameter per FMU input with its unit, ``meta`` in an annotation.
``start_values`` is keyed by the FMU's variable names and can be given as it
is as start values of the FMU's inputs.

Reading (:func:`read_mount_file`) goes through the data-file door
(:mod:`epw_mmae.datafile`: a regular UTF-8 file of at most
``limits.MOUNT_FILE_MAX_BYTES``, nested at most ``limits.JSON_MAX_DEPTH``
deep, no key twice) and then checks every entry, collecting every problem
into one :class:`MountFileError` naming the file, the key, the value and the
allowed range.  The ranges are the FMU inputs' (:func:`epw_mmae.interface.mount_bounds`,
from :mod:`epw_mmae.limits`), so a file that reads here is one the FMU accepts.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from epw_mmae import interface, limits
from epw_mmae.aircraft import ENGINES_MAX
from epw_mmae.datafile import InputError, file_failer, parse_json, read_text
from epw_mmae.datafile import is_number as _is_number
from epw_mmae.datafile import show_json as _show
from epw_mmae.engines import EngineInputs

__all__ = ["MOUNT_FORMAT", "MOUNT_KEYS", "MOUNT_VERSION", "SSC_NS", "SSV_NS", "MountFile",
           "MountFileError", "load_mount", "mount_header", "mount_start_values", "mount_units",
           "parse_mount", "read_mount_file", "read_ssv_mount", "save_mount", "save_mount_ssv"]

MOUNT_FORMAT = "EnginePylonWing FMU mount inputs"
MOUNT_VERSION = 1
#: the 13 mount inputs of an engine, as the FMU names them after ``<engine>.``
MOUNT_KEYS = tuple([f"b_d{k}" for k in range(1, 7)] + [f"d_d{k}" for k in range(1, 7)]
                   + ["H_p"])
_HEADER_KEYS = ("format", "version", "fmu", "units", "meta")
_ENGINE_NAME_MAX = 64


class MountFileError(InputError):
    """Every problem found in a mount file, raised together (``problems``:
    one line each, naming the key, its value and what is allowed)."""


@dataclass(frozen=True)
class MountFile:
    """A mount file, read and validated.

    Attributes
    ----------
    path : Path
    inputs : dict
        Engine name -> EngineInputs: ``b_d`` [N/m (1..3), N m/rad (4..6)],
        ``d_d`` [N s/m, N m s/rad], ``H_p`` [N m s].
    header : dict
        The file's ``header`` ({} for a flat file).
    """

    path: Path
    inputs: dict
    header: dict = field(default_factory=dict)

    @property
    def meta(self) -> dict:
        """The header's ``meta`` object ({} without one)."""
        return self.header.get("meta", {})


def mount_units(k: int) -> tuple[str, str]:
    """Units of bond ``k`` (1..6): stiffness, damping (``epw_mmae.interface.bond_units``)."""
    return interface.bond_units(k)


def mount_start_values(mount: Mapping[str, EngineInputs]) -> dict[str, float]:
    """FMU variable name -> value of the 13 mount inputs of each engine
    (``outer.b_d1`` .. ``outer.d_d6``, ``outer.H_p``, ...)."""
    out = {}
    for e, inp in mount.items():
        for k in range(6):
            out[f"{e}.b_d{k + 1}"] = float(inp.b_d[k])
        for k in range(6):
            out[f"{e}.d_d{k + 1}"] = float(inp.d_d[k])
        out[f"{e}.H_p"] = float(inp.H_p)
    return out


def _unit_table(engines: Iterable[str]) -> dict[str, str]:
    u = {}
    for e in engines:
        for k in range(1, 7):
            u[f"{e}.b_d{k}"], u[f"{e}.d_d{k}"] = interface.bond_units(k)
        u[f"{e}.H_p"] = interface.MOUNT_UNITS["H_p"]
    return u


def _jsonable(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, Path):
        return str(x)
    raise TypeError(f"{type(x).__name__} is not JSON serialisable")


def save_mount(path: str | os.PathLike, mount: Mapping[str, EngineInputs],
               meta: Mapping[str, Any] | None = None) -> Path:
    """Write the FMU mount inputs of ``mount`` as a mount file (module
    notes), atomically; ``meta`` goes into ``header.meta``."""
    path = Path(path)
    doc = {"header": {"format": MOUNT_FORMAT, "version": MOUNT_VERSION,
                      "fmu": "EnginePylonWing.fmu (FMI 2.0 co-simulation): start values of "
                             "its inputs",
                      "units": _unit_table(mount),
                      "meta": dict(meta or {})},
           "start_values": mount_start_values(mount)}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    tmp.write_text(json.dumps(doc, indent=1, default=_jsonable) + "\n", encoding="utf-8")
    os.replace(tmp, path)
    return path


# --------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------

def _check_header(h: Any, problems: list[str]) -> dict:
    if not isinstance(h, dict):
        problems.append(f"header: {_show(h)} is not an object")
        return {}
    for k in h:
        if k not in _HEADER_KEYS:
            problems.append(f"header.{k}: unknown key (allowed: {', '.join(_HEADER_KEYS)})")
    if "format" in h and h["format"] != MOUNT_FORMAT:
        problems.append(f"header.format: {_show(h['format'])} is not this format (allowed: "
                        f"{MOUNT_FORMAT!r})")
    v = h.get("version", MOUNT_VERSION)
    if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= MOUNT_VERSION:
        problems.append(f"header.version: {_show(v)} is not a version this reader knows "
                        f"(allowed: 1 .. {MOUNT_VERSION})")
    if "fmu" in h and not isinstance(h["fmu"], str):
        problems.append(f"header.fmu: {_show(h['fmu'])} is not a string")
    units = h.get("units", {})
    if not isinstance(units, dict) or not all(isinstance(u, str) for u in units.values()):
        problems.append(f"header.units: {_show(units)} is not an object of unit strings "
                        "(variable name -> unit)")
    meta = h.get("meta", {})
    if not isinstance(meta, dict):
        problems.append(f"header.meta: {_show(meta)} is not an object")
    else:
        # the keys the harness reads out of meta (the tune study writes them)
        if meta.get("scheme") is not None and not isinstance(meta["scheme"], str):
            problems.append(f"header.meta.scheme: {_show(meta['scheme'])} is not a string")
        if "quick" in meta and not isinstance(meta["quick"], bool):
            problems.append(f"header.meta.quick: {_show(meta['quick'])} is not a boolean "
                            "(allowed: true, false)")
        eng = meta.get("engines", {})
        if not isinstance(eng, dict) or not all(
                isinstance(x, dict) and all(_is_number(x.get(k, 0.0)) for k in ("b", "d"))
                for x in eng.values()):
            problems.append(f"header.meta.engines: {_show(eng)} is not an object of "
                            "{\"b\": number, \"d\": number} per engine")
    return h


def _check_value(name: str, key: str, v: Any, problems: list[str]) -> float | None:
    lo, hi = interface.mount_bounds(key)
    k = int(key[3]) if key != "H_p" else 0
    unit = (interface.MOUNT_UNITS["H_p"] if key == "H_p"
            else interface.bond_units(k)[key.startswith("d_d")])
    allowed = f"(allowed: {lo:g} <= {name} <= {hi:g} {unit}, the FMU input's range)"
    if not _is_number(v):
        problems.append(f"{name}: {_show(v)} is not a number {allowed}")
        return None
    try:
        x = float(v)
    except OverflowError:           # an integer beyond any float
        x = math.inf
    if not (math.isfinite(x) and lo <= x <= hi):
        problems.append(f"{name}: {_show(v)} {unit} is out of range {allowed}")
        return None
    return x


def parse_mount(doc: Any, source: str = "mount file", *,
                units_where: str = "header.units.") -> tuple[dict[str, EngineInputs], dict]:
    """(inputs, header) of a parsed mount file (module notes), every entry
    checked; ``units_where`` prefixes a variable's name in a message about
    its unit.

    Raises
    ------
    MountFileError
        Every problem found.
    """
    problems: list[str] = []
    if not isinstance(doc, dict):
        raise MountFileError([(f"{_show(doc)} is not a JSON object (allowed: a mount file "
                               "with header and start_values, or an object of the FMU's "
                               "mount inputs)")], source)
    header: dict = {}
    if "header" in doc or "start_values" in doc:
        for k in doc:
            if k not in ("header", "start_values"):
                problems.append(f"{k}: unknown key (allowed: header, start_values)")
        header = _check_header(doc.get("header", {}), problems)
        values = doc.get("start_values")
        if not isinstance(values, dict):
            problems.append(f"start_values: {_show(values)} is not an object of the FMU's "
                            "mount inputs (<engine>.b_d1 .. <engine>.H_p -> number)")
            values = {}
    else:
        values = doc
    engines: dict[str, dict[str, float]] = {}
    for name, v in values.items():
        e, _, key = name.rpartition(".")
        if not e or key not in MOUNT_KEYS:
            problems.append(f"{_show(name)}: not a mount input (allowed: <engine>.b_d1..6, "
                            "<engine>.d_d1..6, <engine>.H_p)")
            continue
        if not (len(e) <= _ENGINE_NAME_MAX and e.isascii() and e.isidentifier()):
            problems.append(f"{_show(name)}: {_show(e)} is not an engine name (allowed: an "
                            f"identifier of at most {_ENGINE_NAME_MAX} characters)")
            continue
        if e not in engines and len(engines) >= ENGINES_MAX:
            problems.append(f"{name}: more than {ENGINES_MAX} engines (allowed: up to "
                            f"{ENGINES_MAX}, as in an aircraft file)")
            continue
        x = _check_value(name, key, v, problems)
        d = engines.setdefault(e, {})
        if x is not None:
            d[key] = x
    units = header.get("units", {})
    if isinstance(units, dict):
        expected = _unit_table(engines)
        for name, u in units.items():
            if name in expected and u != expected[name]:
                problems.append(f"{units_where}{name}: {_show(u)}, the FMU's unit is "
                                f"{expected[name]!r}")
    reported = {p.split(":", 1)[0] for p in problems}
    for e, d in engines.items():
        missing = [f"{e}.{k}" for k in MOUNT_KEYS if k not in d and f"{e}.{k}" not in reported]
        if missing:
            problems.append(f"engine {e!r}: missing {', '.join(missing)} (a mount file gives "
                            "all 13 inputs of each engine)")
    if not values and not problems:
        problems.append("no mount inputs (allowed: <engine>.b_d1 .. <engine>.H_p of each "
                        "engine)")
    if problems:
        raise MountFileError(problems, source)
    inputs = {e: EngineInputs(b_d=tuple(d[f"b_d{k}"] for k in range(1, 7)),
                              d_d=tuple(d[f"d_d{k}"] for k in range(1, 7)), H_p=d["H_p"])
              for e, d in engines.items()}
    return inputs, header


def read_mount_file(path: str | os.PathLike) -> MountFile:
    """Read and validate a mount file (module notes): JSON, or an SSP 1.0
    parameter set when its name ends in ``.ssv`` (:func:`read_ssv_mount`).

    Raises
    ------
    MountFileError
        Every problem found, each naming the file, the key, the value and the
        allowed range; an unreadable, oversized, binary or too deeply nested
        file, or invalid JSON, as its one problem.
    """
    p = Path(path)
    if p.suffix.lower() == ".ssv":
        return read_ssv_mount(p)
    fail = file_failer("mount file", p, MountFileError)
    doc = parse_json(read_text(p, limits.MOUNT_FILE_MAX_BYTES, fail), limits.JSON_MAX_DEPTH,
                     fail)
    inputs, header = parse_mount(doc, f"mount file {str(p)!r}")
    return MountFile(p, inputs, header)


# --------------------------------------------------------------------------
# SSP 1.0 parameter sets (.ssv)
# --------------------------------------------------------------------------

#: the SSP 1.0 namespaces of a parameter set
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
#: the annotation that carries the mount file's ``header.meta`` (JSON text)
SSV_META_ANNOTATION = "org.enginepylonwing.mount-meta"
_EPW_NS = "urn:enginepylonwing:mount-meta"


def save_mount_ssv(path: str | os.PathLike, mount: Mapping[str, EngineInputs],
                   meta: Mapping[str, Any] | None = None, name: str | None = None) -> Path:
    """Write the FMU mount inputs of ``mount`` as an SSP 1.0 parameter set
    (``.ssv``): one ``Real`` parameter per FMU input, named as the FMU's
    input, with its unit and the unit's SI base-unit exponents; ``meta`` as
    JSON in an annotation.  Values are written as the shortest decimal that
    reads back to the same double.  Written atomically."""
    import xml.etree.ElementTree as ET

    path = Path(path)
    ET.register_namespace("ssv", SSV_NS)
    ET.register_namespace("ssc", SSC_NS)
    ET.register_namespace("epw", _EPW_NS)
    root = ET.Element(f"{{{SSV_NS}}}ParameterSet",
                      {"version": "1.0", "name": name or path.stem})
    params = ET.SubElement(root, f"{{{SSV_NS}}}Parameters")
    units = _unit_table(mount)
    for n, v in mount_start_values(mount).items():
        p = ET.SubElement(params, f"{{{SSV_NS}}}Parameter", {"name": n})
        ET.SubElement(p, f"{{{SSV_NS}}}Real", {"value": repr(float(v)), "unit": units[n]})
    ut = ET.SubElement(root, f"{{{SSV_NS}}}Units")
    for u in sorted(set(units.values())):
        el = ET.SubElement(ut, f"{{{SSC_NS}}}Unit", {"name": u})
        ET.SubElement(el, f"{{{SSC_NS}}}BaseUnit",
                      {k: str(x) for k, x in interface.UNIT_DEFINITIONS[u].items()})
    if meta:
        # the container is the parameter set's element, its entries the common ones
        ann = ET.SubElement(ET.SubElement(root, f"{{{SSV_NS}}}Annotations"),
                            f"{{{SSC_NS}}}Annotation", {"type": SSV_META_ANNOTATION})
        ET.SubElement(ann, f"{{{_EPW_NS}}}meta").text = json.dumps(dict(meta),
                                                                  default=_jsonable)
    ET.indent(root, space=" ")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    tmp.write_bytes(ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n")
    os.replace(tmp, path)
    return path


def read_ssv_mount(path: str | os.PathLike) -> MountFile:
    """Read and validate an SSP 1.0 parameter set of the FMU's mount inputs.

    The XML is read through the data-file door (a regular UTF-8 file of at
    most ``limits.MOUNT_FILE_MAX_BYTES``) and must carry no document type
    declaration (so no entity can be declared, expanded or fetched: nothing
    outside the file is read); every parameter must be a ``Real`` named as an
    FMU mount input, with the FMU's unit where a unit is given, and the set
    is then checked as a JSON mount file is (ranges, all 13 inputs of each
    engine).

    Raises
    ------
    MountFileError
        Every problem found, naming the file, the parameter, the value and
        the allowed range.
    """
    import xml.etree.ElementTree as ET

    p = Path(path)
    source = f"mount file {str(p)!r}"
    fail = file_failer("mount file", p, MountFileError)
    text = read_text(p, limits.MOUNT_FILE_MAX_BYTES, fail)
    if "<!doctype" in text.lower() or "<!entity" in text.lower():
        raise fail("has a document type declaration (<!DOCTYPE or <!ENTITY; allowed: none, an "
                   "SSP parameter set needs no DTD and no entities)")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise fail(f"is not well-formed XML ({exc})") from None
    problems: list[str] = []
    if root.tag != f"{{{SSV_NS}}}ParameterSet":
        raise MountFileError([(f"root element {root.tag!r} is not an SSP 1.0 ParameterSet "
                              f"(allowed: {{{SSV_NS}}}ParameterSet)")], source)
    if root.get("version") != "1.0":
        problems.append(f"ParameterSet.version: {root.get('version')!r} (allowed: '1.0')")
    values: dict[str, Any] = {}
    units: dict[str, str] = {}
    params = root.findall(f"{{{SSV_NS}}}Parameters/{{{SSV_NS}}}Parameter")
    for i, el in enumerate(params):
        name = el.get("name")
        where = f"Parameter[{i}]" + (f" {name!r}" if name else "")
        if not name:
            problems.append(f"{where}: no name (allowed: the FMU's input names, "
                            "e.g. outer.b_d1)")
            continue
        if name in values:
            problems.append(f"{where}: given twice")
            continue
        real = el.find(f"{{{SSV_NS}}}Real")
        kinds = [c.tag.rpartition("}")[2] for c in el
                 if c.tag.rpartition("}")[2] != "Annotations"]
        if real is None or kinds != ["Real"]:
            problems.append(f"{where}: {'/'.join(kinds) or 'no value'} (allowed: one Real, the "
                            "FMU's mount inputs are Real)")
            continue
        try:
            x = float(real.get("value", ""))
        except ValueError:
            problems.append(f"{where}: value {_show(real.get('value'))} is not a number")
            continue
        values[name] = x
        if real.get("unit") is not None:
            units[name] = real.get("unit")
    if not params:
        problems.append("no Parameters/Parameter (allowed: the FMU's mount inputs)")
    meta: Any = {}
    for ann in root.findall(f"{{{SSV_NS}}}Annotations/{{{SSC_NS}}}Annotation"):
        if ann.get("type") == SSV_META_ANNOTATION:
            el = ann.find(f"{{{_EPW_NS}}}meta")
            try:
                meta = parse_json((el.text or "{}") if el is not None else "{}",
                                  limits.JSON_MAX_DEPTH, fail)
            except MountFileError as exc:
                problems.append(f"Annotation {SSV_META_ANNOTATION}: {exc.problems[0]}")
    header: dict[str, Any] = {"units": units, "meta": meta}
    try:
        inputs, header = parse_mount({"header": header, "start_values": values}, source,
                                     units_where="the unit of ")
    except MountFileError as exc:
        problems += exc.problems
    if problems:
        raise MountFileError(problems, source)
    return MountFile(p, inputs, header)


def load_mount(path: str | os.PathLike) -> dict[str, EngineInputs]:
    """The inputs of a mount file (:func:`read_mount_file`): engine name -> EngineInputs."""
    return read_mount_file(path).inputs


def mount_header(path: str | os.PathLike) -> dict:
    """The ``header`` of a mount file (:func:`read_mount_file`; {} for a flat file)."""
    return read_mount_file(path).header
