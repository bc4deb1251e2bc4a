"""The layers run one way: no module imports from a layer above its own
(read from the import statements, so it cannot drift from the code) in the
model package, in the harness, and between the two FMU builders; the model
package imports nothing outside numpy, scipy and the standard library (it
ships inside the FMU)."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "fmu_src" / "epw_mmae"
HARNESS = ROOT / "harness"

#: the layers, bottom first; a module may import only from its own layer or below
LAYERS = [
    {"limits", "atmosphere", "datafile", "modal_data", "inputs", "spectral", "discretise",
     "fmu_state",
     "structure.fe",
     "aero.unsteady", "aero.strips", "aero.typical_section"},
    {"input_history"},
    {"stepping"},
    {"interface", "aircraft.airframe", "aircraft.schema", "aircraft.reader", "aircraft.checks",
     "aircraft.files", "fatigue"},
    {"structure.model", "structure.modes"},
    # an airframe from modal data (issue 21, phase B), and the beam builder's as such data
    {"structure.airframe", "structure.beam_modal"},
    {"engines"},
    {"coupled"},
    {"loads"},
    {"structural"},
    {"aero.layout"},
    {"statespace"},
    {"flutter", "frequency", "trim", "speeds"},
    {"component", "native_blob"},
    # the Nastran importer and exporter (issue 21): on top, used by no module of the model
    {"nastran.deck", "nastran.eigen", "nastran.modal_file", "nastran.export",
     "nastran.results", "nastran.__main__"},
]
ALLOWED_OUTSIDE = {"numpy", "scipy", "tomllib", "tomli"}
#: outside modules some modules import lazily, in their own environment (never the FMU's):
#: pyNastran (the extra [nastran], numpy < 2) for reading and writing decks
OPTIONAL_OUTSIDE = {"nastran.deck": {"pyNastran"}, "nastran.export": {"pyNastran"},
                    "nastran.results": {"pyNastran"}}

#: the harness's layers, bottom first: the mount file, the FMU runner and the file tools,
#: the shared command line, the tuning (which the mount policy may run), the
#: mount policy, the studies, the campaign, the report of every study, the
#: command line of them all; the regression kit (tube, files, runs, reports,
#: its command) beside the studies, over the FMU runner and the shared command line
HARNESS_LAYERS = [
    {"mount_file", "progress", "regress.tube", "campaign.schema", "campaign.values"},
    {"fmu_run", "welch", "host_env", "regress.scenario"},
    {"toolkit", "regress.run"},
    {"cli", "regress.report", "campaign.matrix"},
    {"regress.command"},
    {"studies.tune", "studies.modes", "studies.flutter", "campaign.spec"},
    {"mounts", "campaign.cases"},
    {"studies.gust", "studies.afc", "studies.taxi", "studies.turbulence", "campaign.post",
     "ssp", "studies.trim"},
    {"studies.fatigue", "campaign.run"},
    {"studies.report"},
    {"__main__"},
]


def _modules(pkg_dir: Path = PKG):
    for f in sorted(pkg_dir.rglob("*.py")):
        if "__pycache__" in f.parts:
            continue
        rel = f.relative_to(pkg_dir).with_suffix("")
        parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
        yield ".".join(parts), f, f.name == "__init__.py"


def _imports(name: str, f: Path, is_pkg: bool, absolute: str | None = None):
    """(modules of the package imported, top-level outside modules imported);
    ``absolute``: the package's own name, whose absolute imports count as
    inside."""
    pkg = name.split(".") if is_pkg else name.split(".")[:-1]
    inside, outside = set(), set()
    for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = pkg[:len(pkg) - (node.level - 1)] if node.level > 1 else pkg
            target = ".".join(base + ([node.module] if node.module else []))
            if node.module is None:
                inside |= {f"{target}.{a.name}".strip(".") for a in node.names}
            else:
                inside.add(target)
        elif isinstance(node, ast.ImportFrom) and absolute and (
                node.module == absolute or node.module.startswith(absolute + ".")):
            inside.add(node.module[len(absolute) + 1:])
        elif isinstance(node, ast.ImportFrom):
            outside.add(node.module.split(".")[0])
        elif isinstance(node, ast.Import):
            outside |= {a.name.split(".")[0] for a in node.names}
    return inside, outside


def _layer(mod: str, layers=LAYERS) -> int | None:
    for k, layer in enumerate(layers):
        if mod in layer:
            return k
    return None


def test_every_module_has_a_layer():
    missing = [m for m, _, is_pkg in _modules() if not is_pkg and _layer(m) is None]
    assert not missing, f"modules without a layer in tests/test_layering.py: {missing}"


def test_no_module_imports_from_a_layer_above():
    bad = []
    for mod, f, is_pkg in _modules():
        if is_pkg:
            continue
        inside, _ = _imports(mod, f, is_pkg)
        for dep in inside:
            k_dep = _layer(dep)
            if k_dep is None:          # a package (its __init__ re-exports only)
                continue
            if k_dep > _layer(mod):
                bad.append(f"{mod} (layer {_layer(mod)}) imports {dep} (layer {k_dep})")
    assert not bad, "\n".join(bad)


def test_the_model_package_needs_only_numpy_and_scipy():
    stdlib = set(sys.stdlib_module_names)
    bad = {}
    for mod, f, is_pkg in _modules():
        _, outside = _imports(mod, f, is_pkg)
        extra = {m for m in outside if m not in stdlib and m not in ALLOWED_OUTSIDE
                 and m != "__future__" and m not in OPTIONAL_OUTSIDE.get(mod, ())}
        if extra:
            bad[mod] = sorted(extra)
    assert not bad, bad


def test_every_harness_module_has_a_layer():
    missing = [m for m, _, is_pkg in _modules(HARNESS)
               if not is_pkg and _layer(m, HARNESS_LAYERS) is None]
    assert not missing, f"harness modules without a layer in tests/test_layering.py: {missing}"


def test_no_harness_module_imports_from_a_layer_above():
    """The command-line helpers import no study, the mount policy no study
    but the tuning, no study the command line of them all."""
    bad = []
    for mod, f, is_pkg in _modules(HARNESS):
        if is_pkg:
            continue
        inside, _ = _imports(mod, f, is_pkg, absolute="harness")
        for dep in inside:
            k_dep = _layer(dep, HARNESS_LAYERS)
            if k_dep is None:          # a package's face (its __init__ re-exports only)
                continue
            if k_dep > _layer(mod, HARNESS_LAYERS):
                bad.append(f"harness.{mod} (layer {_layer(mod, HARNESS_LAYERS)}) imports "
                           f"harness.{dep} (layer {k_dep})")
    assert not bad, "\n".join(bad)


def test_the_builders_run_one_way():
    """build_fmu.py may call the native exporter; the exporter never imports
    the builder, the packing both share (reproducible_fmu.py) neither of
    them, and none imports the harness (they ship in the wheel beside the
    model package)."""
    found = {}
    for name in ("build_fmu", "native_fmu", "reproducible_fmu"):
        _, outside = _imports(name, ROOT / f"{name}.py", False)
        found[name] = outside
    assert "build_fmu" not in found["native_fmu"]
    assert not {"build_fmu", "native_fmu", "epw_mmae"} & found["reproducible_fmu"]
    assert not {"harness"} & (found["build_fmu"] | found["native_fmu"]
                              | found["reproducible_fmu"])


def test_a_long_harness_module_says_why_it_is_one():
    """Issue 18: a harness module over 600 lines says in its docstring why it
    is one module (``Why one module ...``)."""
    long = []
    for path in sorted(HARNESS.rglob("*.py")):
        text = path.read_text(encoding="utf-8")
        if len(text.splitlines()) > 600:
            doc = ast.get_docstring(ast.parse(text)) or ""
            if "Why one module" not in doc:
                long.append(f"{path.relative_to(ROOT)} ({len(text.splitlines())} lines)")
    assert not long, long
