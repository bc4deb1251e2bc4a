"""Running a suite: each scenario through the FMU, each output in its tube.

An FMU may not be able to run a scenario: the native FMU fixes its
configuration (V, rho, on_ground, the aircraft, fuel, n_modes, the engine
offsets) at export.  Its modelDescription declares those as FMI parameters
like the Python FMU's (``causality="parameter" variability="fixed"``: FMI 2.0
has no attribute for "only this value"), and the exporter (``native_fmu.py``)
marks each one in its description, "fixed at export of this native FMU",
with the exported value as its start value.  A scenario that needs another
value of such a parameter is *skipped* with the reason (which parameter,
the FMU's value, the scenario's, and the export command that would run it),
never run against the wrong configuration and never passed.  A refusal the
FMU itself gives for that reason at run time (an exporter that did not mark
the parameter) is a skip as well; any other refusal is an error.

Statuses of an output: ``passed``, ``failed`` (outside its tube, an output
the FMU no longer has, another unit), ``error`` (the FMU refused the run),
``skipped``.  A suite that cannot run at all (a bad scenario file, a missing
or changed reference, an FMU that does not load) raises
:class:`~harness.regress.scenario.ScenarioError` before anything runs.
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import sys
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..fmu_run import FmuRunError, FmuVersionWarning, simulate
from .scenario import (
    MANIFEST_FORMAT,
    MANIFEST_NAME,
    MANIFEST_VERSION,
    Reference,
    Scenario,
    ScenarioError,
    file_sha256,
    input_signals,
    read_manifest,
    read_reference,
    read_scenario,
    reference_text,
    run_digest,
    suite_scenarios,
)
from .tube import SignalComparison, compare

__all__ = ["FIXED_MARK", "FmuInfo", "OutputResult", "ScenarioResult", "SuiteResult",
           "fixed_parameters", "fmu_info", "run_scenario", "run_suite", "update_suite"]

#: how the native exporter marks a parameter fixed at export (in its description)
FIXED_MARK = "fixed at export"


# --------------------------------------------------------------------------
# the FMU
# --------------------------------------------------------------------------

#: the real and integer types of FMI 2.0 and FMI 3.0 (the FMUs use Real / Float64, Integer / Int32)
_REAL_TYPES = ("Real", "Float64", "Float32")
_INTEGER_TYPES = ("Integer", "Enumeration", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32",
                  "Int64", "UInt64")


def _start(v):
    """A modelDescription start value (fmpy gives text) as a Python value."""
    s = v.start
    if s is None:
        return None
    if v.type in _REAL_TYPES:
        return float(s)
    if v.type in _INTEGER_TYPES:
        return int(s)
    if v.type == "Boolean":
        return str(s).strip().lower() in ("true", "1")
    return str(s)


@dataclass(frozen=True)
class FmuInfo:
    """An FMU, loaded: what the regression kit needs of it.

    Attributes
    ----------
    path : Path
    sha256, version, model_identifier, guid, generation_tool, generation_date : str
    variables : dict
        Name -> fmpy ScalarVariable.
    fixed : dict
        Parameter -> the only value the FMU accepts (:func:`fixed_parameters`).
    """

    path: Path
    sha256: str
    version: str
    model_identifier: str
    guid: str
    generation_tool: str
    generation_date: str
    variables: dict
    fixed: dict

    def unit(self, name: str) -> str:
        v = self.variables.get(name)
        return (v.unit or "1") if v is not None and v.type in _REAL_TYPES else ""

    def start(self, name: str):
        v = self.variables.get(name)
        return None if v is None else _start(v)

    def as_dict(self) -> dict:
        return {"file": self.path.name, "sha256": self.sha256, "version": self.version,
                "model_identifier": self.model_identifier, "guid": self.guid,
                "generation_tool": self.generation_tool,
                "generation_date": self.generation_date}


def fixed_parameters(md) -> dict:
    """Parameter -> value of the parameters an FMU fixes (module notes): those
    whose description carries the native exporter's mark; their start value
    is the one value the FMU accepts."""
    return {v.name: _start(v) for v in md.modelVariables
            if v.causality == "parameter" and FIXED_MARK in (v.description or "")}


def fmu_info(path: str | os.PathLike) -> FmuInfo:
    """Load an FMU's modelDescription (validated by fmpy) and check that it
    runs here; ScenarioError (the suite cannot run) when it does not load."""
    from fmpy import platform as this_platform
    from fmpy import read_model_description, supported_platforms

    p = Path(path).expanduser()
    source = f"FMU {str(path)!r}"
    if not p.is_file():
        raise ScenarioError([(f"FMU {str(path)!r}: no such file (allowed: an FMU file built "
                              "by build_fmu.py, e.g. dist/EnginePylonWing.fmu)")], source)
    p = p.resolve()
    try:
        md = read_model_description(str(p), validate=True)
        plats = supported_platforms(str(p))
    except Exception as exc:      # a zip that is not an FMU, a modelDescription fmpy refuses
        raise ScenarioError([(f"FMU {str(path)!r} does not load: {type(exc).__name__}: "
                              f"{str(exc).strip()[:500]}")], source) from None
    if md.coSimulation is None:
        raise ScenarioError([f"FMU {str(path)!r} is not a co-simulation FMU"], source)
    if this_platform not in plats:
        raise ScenarioError([(f"FMU {str(path)!r} has no binary for this platform "
                              f"({this_platform}; it has {', '.join(plats) or 'none'})")], source)
    return FmuInfo(path=p, sha256=file_sha256(p), version=str(md.version or ""),
                   model_identifier=md.coSimulation.modelIdentifier, guid=md.guid,
                   generation_tool=str(md.generationTool or ""),
                   generation_date=str(md.generationDateAndTime or ""),
                   variables={v.name: v for v in md.modelVariables},
                   fixed=fixed_parameters(md))


def _same(a, b) -> bool:
    if isinstance(a, bool) or isinstance(b, bool):
        return bool(a) == bool(b) and isinstance(a, bool) == isinstance(b, bool)
    if isinstance(a, str) or isinstance(b, str):
        return str(a) == str(b)
    return float(a) == float(b)    # what the native FMU compares


def _show_value(name: str, value, unit: str) -> str:
    if isinstance(value, bool):
        return f"{name} = {'true' if value else 'false'}"
    if isinstance(value, str):
        return f"{name} = {value!r}"
    u = f" {unit}" if unit and unit != "1" else ""
    return f"{name} = {value:g}{u}"


def export_hint(sc: Scenario) -> str:
    """The native export command that fixes the scenario's parameters."""
    opts = []
    for name, v in sc.parameters.items():
        opt = "--" + name.replace(".", "-").replace("_", "-")
        if isinstance(v, bool):
            if v:
                opts.append(opt)
        elif name == "aircraft":
            if v:
                opts.append(f"--aircraft {v}")
        else:
            opts.append(f"{opt} {v:g}")
    return "python build_fmu.py --native " + " ".join(opts)


def skip_reason(info: FmuInfo, sc: Scenario) -> str | None:
    """Why the FMU cannot run the scenario (None: it can)."""
    differ = [(n, v) for n, v in sc.parameters.items()
              if n in info.fixed and not _same(v, info.fixed[n])]
    if not differ:
        return None
    has = ", ".join(_show_value(n, info.fixed[n], info.unit(n)) for n, _ in differ)
    needs = ", ".join(_show_value(n, v, info.unit(n)) for n, v in differ)
    return (f"this FMU ({info.path.name}, {info.model_identifier}) fixes {has} at export; the "
            f"scenario needs {needs} (an FMU that runs it: {export_hint(sc)}, or the Python "
            "FMU)")


# --------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------

@dataclass
class OutputResult:
    """One output of one scenario.

    ``status``: passed, failed, error or skipped; ``message`` one line;
    ``comparison`` the tube's (when it was compared); ``t``, ``y``, ``y_ref``
    the signals (for the plots).
    """

    name: str
    status: str
    message: str
    unit: str = ""
    comparison: SignalComparison | None = None
    t: np.ndarray | None = None
    y: np.ndarray | None = None
    y_ref: np.ndarray | None = None
    plot: Path | None = None


@dataclass
class ScenarioResult:
    """A scenario's outcome: its outputs' results, the run time [s], the
    skip or error reason."""

    scenario: Scenario
    outputs: list
    seconds: float
    reason: str = ""
    reference: Reference | None = None

    @property
    def status(self) -> str:
        s = {o.status for o in self.outputs}
        for k in ("error", "failed", "skipped"):
            if k in s:
                return k
        return "passed"

    def counts(self) -> dict:
        c = {"passed": 0, "failed": 0, "error": 0, "skipped": 0}
        for o in self.outputs:
            c[o.status] += 1
        return c


@dataclass
class SuiteResult:
    """A suite's outcome against one FMU."""

    suite: Path
    fmu: FmuInfo
    manifest: dict
    scenarios: list
    seconds: float
    started: str = field(default_factory=lambda: _now())

    def counts(self) -> dict:
        c = {"passed": 0, "failed": 0, "error": 0, "skipped": 0}
        for s in self.scenarios:
            for k, v in s.counts().items():
                c[k] += v
        return c

    @property
    def ok(self) -> bool:
        c = self.counts()
        return c["failed"] == 0 and c["error"] == 0


# --------------------------------------------------------------------------
# running
# --------------------------------------------------------------------------

def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def _wheelbase(sc: Scenario) -> float:
    from epw_mmae.aircraft import example_aircraft, load_aircraft

    ac = load_aircraft(sc.parameters["aircraft"]) if sc.parameters.get("aircraft") else \
        example_aircraft()
    return float(ac.wheelbase)


def _check_names(info: FmuInfo, sc: Scenario, inputs: dict) -> None:
    """Parameters and inputs the FMU does not have: the suite cannot run on it."""
    problems = []
    for n in sc.parameters:
        v = info.variables.get(n)
        if v is None or v.causality != "parameter":
            problems.append(f"parameters.{n}: not a parameter of the FMU {info.path.name}")
    for n in inputs:
        v = info.variables.get(n)
        if v is None or v.causality != "input":
            problems.append(f"inputs: {n} is not an input of the FMU {info.path.name}")
    if problems:
        raise ScenarioError(problems, f"scenario file {str(sc.path)!r}")


def _simulate(info: FmuInfo, sc: Scenario, outputs: Sequence[str]):
    """(result array, inputs) of the scenario's run."""
    starts = {n: info.start(n) for n, v in info.variables.items() if v.causality == "input"}
    needs_wb = any(g["kind"] == "runway_bump" and g["wheelbase"] is None for g in sc.inputs)
    inputs = input_signals(sc, starts, _wheelbase(sc) if needs_wb else None)
    _check_names(info, sc, inputs)
    with warnings.catch_warnings():
        # another version than the harness's is what a regression suite runs on purpose
        warnings.simplefilter("ignore", FmuVersionWarning)
        res = simulate(sc.stop_time, sc.step, list(outputs), inputs=inputs or None,
                       parameters=sc.parameters, fmu=info.path)
    return res, inputs


def run_scenario(info: FmuInfo, sc: Scenario, ref: Reference) -> ScenarioResult:
    """Run one scenario on the FMU and compare every output with the reference."""
    t0 = time.perf_counter()
    reason = skip_reason(info, sc)
    if reason:
        return ScenarioResult(sc, [OutputResult(o, "skipped", reason, info.unit(o))
                                   for o in sc.outputs], time.perf_counter() - t0, reason, ref)
    results: dict[str, OutputResult] = {}
    present = []
    for o in sc.outputs:
        v = info.variables.get(o)
        if v is None or v.causality != "output":
            results[o] = OutputResult(o, "failed", f"{o} is not an output of the FMU "
                                      f"{info.path.name} (the reference has it)")
        elif info.unit(o) != ref.units[o] and ref.units[o] is not None:
            results[o] = OutputResult(o, "failed", f"{o}: the FMU's unit is "
                                      f"{info.unit(o)!r}, the reference's {ref.units[o]!r}")
        else:
            present.append(o)
    if present:
        try:
            res, _ = _simulate(info, sc, present)
        except FmuRunError as exc:
            text = "\n".join([exc.reason, *exc.log])
            dt = time.perf_counter() - t0
            if FIXED_MARK in text:
                why = next((ln for ln in exc.log if FIXED_MARK in ln), exc.reason)
                return ScenarioResult(sc, [OutputResult(o, "skipped", why, info.unit(o))
                                           for o in sc.outputs], dt, why, ref)
            msg = str(exc)
            for o in present:
                results[o] = OutputResult(o, "error", msg, info.unit(o))
            return ScenarioResult(sc, [results[o] for o in sc.outputs], dt, msg, ref)
        t = np.asarray(res["time"], float)
        for o in present:
            y = np.asarray(res[o], float)
            c = compare(t, y, ref.columns[o], sc.tolerances[o], name=o, unit=info.unit(o))
            results[o] = OutputResult(o, "passed" if c.passed else "failed", c.summary(),
                                      info.unit(o), c, t, y, ref.columns[o])
    return ScenarioResult(sc, [results[o] for o in sc.outputs], time.perf_counter() - t0, "",
                          ref)


def load_suite(suite: str | os.PathLike, manifest: bool = True):
    """(scenarios, manifest, references) of a suite's folder, every file
    read and checked before anything runs (ScenarioError: it cannot run)."""
    files = suite_scenarios(suite)
    source, scenarios, errors = f"suite {str(suite)!r}", [], []
    for f in files:
        try:
            scenarios.append(read_scenario(f))
        except ScenarioError as exc:
            errors.append((f, exc))
    if len(errors) == 1:
        raise errors[0][1]
    if errors:
        raise ScenarioError([f"{f.name}: {p}" for f, exc in errors for p in exc.problems], source)
    problems = []
    if not manifest:
        return scenarios, None, {}
    man = read_manifest(suite)
    refs = {}
    for sc in scenarios:
        try:
            refs[sc.name] = read_reference(sc, man)
        except ScenarioError as exc:
            problems += exc.problems
    if problems:
        raise ScenarioError(problems, source)
    return scenarios, man, refs


def run_suite(fmu: str | os.PathLike, suite: str | os.PathLike,
              progress=None) -> SuiteResult:
    """Every scenario of the suite's folder on the FMU (module notes).

    ``progress``: called with each ScenarioResult as it is done."""
    t0, started = time.perf_counter(), _now()
    scenarios, man, refs = load_suite(suite)
    info = fmu_info(fmu)
    reasons = [skip_reason(info, sc) for sc in scenarios]
    if all(reasons):
        # nothing would be compared: not a pass
        raise ScenarioError([f"the FMU {info.path.name} can run none of the suite's "
                             f"{len(scenarios)} scenarios (" + "; ".join(
                                 f"{sc.name}: {r}" for sc, r in zip(scenarios, reasons)) + ")"],
                            f"suite {str(suite)!r}")
    out = []
    for sc in scenarios:
        r = run_scenario(info, sc, refs[sc.name])
        out.append(r)
        if progress:
            progress(r)
    return SuiteResult(Path(suite).resolve(), info, man, out, time.perf_counter() - t0, started)


def _old_references(suite: Path, scenarios) -> tuple[dict | None, dict]:
    """(manifest, {scenario: Reference}) of the references an update replaces:
    those still valid for their scenario's run (none for a new or changed
    scenario, or without a readable manifest)."""
    try:
        man = read_manifest(suite)
    except ScenarioError:
        return None, {}
    refs = {}
    for sc in scenarios:
        try:
            refs[sc.name] = read_reference(sc, man)
        except ScenarioError:
            pass
    return man, refs


def update_suite(fmu: str | os.PathLike, suite: str | os.PathLike, progress=None) -> dict:
    """Rewrite every reference of the suite from the FMU and the manifest
    (``references.json``: the FMU's SHA-256, version and the date; each
    reference's SHA-256 and run digest); returns the manifest, with
    ``changes`` (scenario -> output -> max |Δ| / peak against the references
    it replaces, for the changelog's Results; not written to the file).

    Every scenario is run before anything is written, and nothing is written
    when an FMU cannot run one of them (a native FMU fixed for another case),
    nor when the results leave the old references' tubes while the FMU's
    version is the one the references were made by: changed results need a
    new version (``epw_mmae.__version__``) and its CHANGELOG.md entry.
    """
    import fmpy
    from epw_mmae import __version__ as harness_version

    suite = Path(suite).resolve()
    source = f"suite {str(suite)!r}"
    scenarios, _, _ = load_suite(suite, manifest=False)
    info = fmu_info(fmu)
    problems, texts = [], {}
    for sc in scenarios:               # before anything runs
        reason = skip_reason(info, sc)
        if reason:
            problems.append(f"scenario {sc.name!r}: {reason}")
        missing = [o for o in sc.outputs if info.variables.get(o) is None
                   or info.variables[o].causality != "output"]
        if missing:
            problems.append(f"scenario {sc.name!r}: {', '.join(missing)} not outputs of the FMU")
    if problems:
        raise ScenarioError(problems + [("nothing was written: --update needs an FMU that "
                                         "runs every scenario (the Python FMU does)")], source)
    old_man, old = _old_references(suite, scenarios)
    changes: dict[str, dict[str, float]] = {}
    moved = []
    for sc in scenarios:
        t0 = time.perf_counter()
        res, _ = _simulate(info, sc, sc.outputs)
        texts[sc.name] = reference_text(res["time"], {o: res[o] for o in sc.outputs},
                                        {o: info.unit(o) for o in sc.outputs})
        if sc.name in old:
            for o in sc.outputs:
                c = compare(res["time"], res[o], old[sc.name].columns[o], sc.tolerances[o], o,
                            info.unit(o))
                changes.setdefault(sc.name, {})[o] = c.rel_dev
                if not c.passed:
                    moved.append(f"{sc.name}: {o} by {c.rel_dev:.3g} of its peak")
        if progress:
            progress(sc, time.perf_counter() - t0)
    if moved and old_man is not None and old_man["model_version"] == info.version:
        raise ScenarioError(
            [(f"the results changed beyond the references' tubes ({'; '.join(moved)}), but the "
              f"FMU's version {info.version} is the one the references were made by: a change of "
              "results needs a new version (epw_mmae.__version__) and its CHANGELOG.md entry "
              "saying which outputs change, by how much and why; nothing was written")], source)
    refs = {}
    for sc in scenarios:
        _write(sc.reference, texts[sc.name])
        refs[sc.name] = {"scenario": sc.path.name, "file": sc.reference.name,
                         "sha256": file_sha256(sc.reference), "run_sha256": run_digest(sc),
                         "rows": sc.n_steps + 1, "outputs": list(sc.outputs)}
    manifest = {
        "format": MANIFEST_FORMAT, "format_version": MANIFEST_VERSION,
        "model_version": info.version,
        "date": _now(),
        "fmu": info.as_dict(),
        "tools": {"harness": harness_version, "fmpy": fmpy.__version__,
                  "python": platform.python_version(), "platform": sys.platform},
        "references": refs,
    }
    _write(suite / MANIFEST_NAME, json.dumps(manifest, indent=1) + "\n")
    return {**manifest, "changes": changes}


def _write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(text)
    os.replace(tmp, path)
