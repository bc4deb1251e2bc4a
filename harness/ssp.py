"""The FMU and its mount variants as an SSP 1.0 package
(``python -m harness ssp --out DIR``).

SSP (System Structure and Parameterization, Modelica Association) is how
system simulators exchange a model with its parameter sets.  The package
(``EnginePylonWing.ssp``, a zip) holds:

``SystemStructure.ssd``
    the default variant: one system with one component, the FMU
    (``resources/EnginePylonWing.fmu``), its connectors (every input and
    output of the FMU, with its unit) and one parameter binding, the
    original mount's parameter set;
``<scheme>.ssd``
    one variant per released scheme (``fig1``, ``fig2``, ``fig2t``): the
    same system bound to that scheme's parameter set (SSP 1.0: the further
    ``.ssd`` files of a package are its variants);
``resources/<mount>.ssv``
    the parameter sets (:func:`harness.mount_file.save_mount_ssv`): the 13
    mount inputs of each engine, named as the FMU's inputs, with units.

The released schemes' values come from the mount policy
(:mod:`harness.mounts`): ``--mount tuned`` (the tune study's optima, tuned
first when missing) or ``default`` (the aircraft file's scheme defaults).
The files validate against the SSP 1.0 schemas (the tests use those fmpy
ships).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from . import fmu_run
from .cli import RELEASED_SCHEMES, add_aircraft_argument, print_summary
from .mount_file import SSC_NS, save_mount_ssv
from .mounts import MOUNT_KINDS, study_setup

__all__ = ["SSD_NS", "write_ssp"]

SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
PACKAGE_NAME = "EnginePylonWing.ssp"


def _connectors(md) -> list[tuple[str, str, str | None]]:
    """(name, kind, unit) of the FMU's inputs and outputs, in its order."""
    out = []
    for v in md.modelVariables:
        if v.causality in ("input", "output") and v.type == "Real":
            unit = v.declaredType.unit if v.unit is None and v.declaredType else v.unit
            out.append((v.name, v.causality, unit))
    return out


def _ssd(name: str, fmu_name: str, connectors, ssv: str, stop_time: float) -> bytes:
    ET.register_namespace("ssd", SSD_NS)
    ET.register_namespace("ssc", SSC_NS)
    root = ET.Element(f"{{{SSD_NS}}}SystemStructureDescription",
                      {"version": "1.0", "name": name})
    system = ET.SubElement(root, f"{{{SSD_NS}}}System", {"name": "aircraft"})
    elements = ET.SubElement(system, f"{{{SSD_NS}}}Elements")
    comp = ET.SubElement(elements, f"{{{SSD_NS}}}Component",
                         {"name": "EnginePylonWing", "type": "application/x-fmu-sharedlibrary",
                          "source": f"resources/{fmu_name}"})
    cons = ET.SubElement(comp, f"{{{SSD_NS}}}Connectors")
    for n, kind, unit in connectors:
        c = ET.SubElement(cons, f"{{{SSD_NS}}}Connector", {"name": n, "kind": kind})
        ET.SubElement(c, f"{{{SSC_NS}}}Real", {"unit": unit} if unit else {})
    binds = ET.SubElement(comp, f"{{{SSD_NS}}}ParameterBindings")
    ET.SubElement(binds, f"{{{SSD_NS}}}ParameterBinding",
                  {"type": "application/x-ssp-parameter-set", "source": f"resources/{ssv}"})
    ET.SubElement(root, f"{{{SSD_NS}}}DefaultExperiment",
                  {"startTime": "0.0", "stopTime": repr(float(stop_time))})
    ET.indent(root, space=" ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def write_ssp(out="results/ssp", *, fmu=None, aircraft=None, mount="tuned", tuned_dir=None,
              schemes=RELEASED_SCHEMES, quick: bool = False) -> dict:
    """Write ``OUT/EnginePylonWing.ssp`` (module notes) and its parameter
    sets beside it (``OUT/<mount>.ssv``).

    Parameters
    ----------
    out : path
        Output folder.
    fmu : path, optional
        The FMU packaged (default: :func:`harness.fmu_run.fmu_path`).
    aircraft : path, optional
        The aircraft file whose schemes are packaged (default: the example).
    mount : {"tuned", "default"}
        Where the released schemes' values come from (:mod:`harness.mounts`).
    tuned_dir : path, optional
        The tune study's folder (default ``OUT/../tune``).
    schemes : sequence of str
        Released schemes packaged as variants besides the original mount.
    quick : bool
        A quick tuning is good enough (``mount = "tuned"``).

    Returns
    -------
    dict
        ``package`` (path), ``variants`` (ssd name -> parameter set), ``ssv``
        (mount -> path), ``mounts`` (where each scheme's values come from).
    """
    from fmpy import read_model_description

    if mount not in MOUNT_KINDS:
        raise ValueError(f"mount: {mount!r} (allowed: {', '.join(MOUNT_KINDS)}; a package "
                         "holds every scheme, a mount file holds one)")
    out = Path(out)
    fmu = Path(fmu) if fmu is not None else fmu_run.fmu_path()
    md = read_model_description(str(fmu))
    ac, mounts = study_setup(aircraft, 0.0, ("original", *schemes), mount, tuned_dir, out,
                             quick=quick, fmu=fmu)
    out.mkdir(parents=True, exist_ok=True)
    ssv = {}
    for s, m in mounts.items():
        name = "original" if s == "original" else f"{m.kind}_{s}"
        ssv[s] = save_mount_ssv(out / f"{name}.ssv", m.inputs,
                                meta={"scheme": s, "kind": m.kind, "source": m.source},
                                name=name)
    connectors = _connectors(md)
    stop = float(md.defaultExperiment.stopTime) if md.defaultExperiment else 10.0
    variants = {"SystemStructure.ssd": ssv["original"].name}
    variants.update({f"{s}.ssd": ssv[s].name for s in schemes})
    package = out / PACKAGE_NAME
    with tempfile.NamedTemporaryFile(dir=out, suffix=".tmp", delete=False) as fh:
        tmp = Path(fh.name)
    try:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
            for ssd_name, ssv_name in variants.items():
                label = ("original mount" if ssd_name == "SystemStructure.ssd"
                         else ssd_name.removesuffix(".ssd"))
                z.writestr(ssd_name, _ssd(f"EnginePylonWing, {label}", fmu.name, connectors,
                                          ssv_name, stop))
            z.write(fmu, f"resources/{fmu.name}")
            for p in ssv.values():
                z.write(p, f"resources/{p.name}")
        os.replace(tmp, package)
    finally:
        if tmp.exists():
            tmp.unlink()
    return {"package": str(package), "variants": variants,
            "ssv": {s: str(p) for s, p in ssv.items()},
            "mounts": {s: m.as_dict() for s, m in mounts.items()}, "fmu": str(fmu),
            "aircraft": ac.name}


def _cmd(args) -> int:
    return print_summary(write_ssp(args.out, fmu=args.fmu, aircraft=args.aircraft or None,
                                   mount=args.mount, tuned_dir=args.tuned_dir or None,
                                   quick=args.quick))


def register(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("ssp", help="the FMU and its mount variants as an SSP 1.0 "
                                          "package (.ssd variants, .ssv parameter sets)")
    p.add_argument("--out", default="results/ssp", help="output folder (default: results/ssp)")
    add_aircraft_argument(p)
    p.add_argument("--mount", choices=MOUNT_KINDS, default="tuned",
                   help="the released schemes' values: tuned (the tune study's, tuned first "
                        "when missing) or default (the aircraft file's scheme defaults)")
    p.add_argument("--tuned-dir", default="", help="the tune study's folder (default: "
                                                   "OUT/../tune)")
    p.add_argument("--quick", action="store_true", help="a quick tuning is good enough")
    p.set_defaults(func=_cmd)
    return p

