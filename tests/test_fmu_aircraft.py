"""The Python FMU of a user's aircraft file: ``python build_fmu.py --aircraft FILE``.

The file (and the modal data its ``[airframe]`` names) is validated once at
the build and embedded in the FMU's ``resources/aircraft/``; an empty
``aircraft`` parameter means it, the start values are its own.  Checked
here: the start values against the interface's table of that aircraft, a
gust run against the generic FMU handed the same file through its
``aircraft`` parameter (and the file's values), the modal-data twin of the
example (``python -m harness export-modal``) run after its sources and the
build folder are gone against the built-in FMU, the build's bad input (one
error, exit status 2, nothing written), and the example's build unchanged.
The FMUs run in processes of their own (``tests/fmu_host.py``).
"""

from __future__ import annotations

import hashlib
import json
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")

from epw_mmae import interface
from epw_mmae.aircraft import example_aircraft, example_path, load_aircraft
from fmpy import read_model_description
from fmu_host import load_script, run_scenario

ROOT = Path(__file__).resolve().parents[1]
OK, WARNING = 0, 1
# one BLAS thread in every host: the runs compared come from separate processes
SAME_BLAS = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}


build_fmu = load_script("build_fmu", ROOT / "build_fmu.py")


def _build(*args, cwd=ROOT):
    """``python build_fmu.py ARGS``: the completed process."""
    return subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), *map(str, args)],
                          cwd=cwd, capture_output=True, text=True, timeout=600)


def _gust(fmu, params=None):
    """A 1-cos gust at the FMU's defaults (V = 100 m/s): fmu_driver's run_inputs."""
    h, n = 0.01, 150
    t = np.arange(n + 1) * h
    s = np.clip((t - 0.1) / 0.6, 0.0, 1.0)
    g = 2.5 * (1.0 - np.cos(2 * np.pi * s))
    return run_scenario(fmu, "run_inputs", inputs={"gust.w_y": g.tolist()}, h=h, n=n,
                        params=params or {}, env=SAME_BLAS)


def _worst(a, b) -> float:
    """Largest difference of two runs' outputs, each relative to its own peak in ``b``."""
    a, b = np.asarray(a["y"], float), np.asarray(b["y"], float)
    peak = np.abs(b).max(axis=0)
    used = peak > 0.0
    return float((np.abs(a - b)[:, used] / peak[used]).max())


def _start(v):
    """A start value as fmpy reads it back from the modelDescription."""
    if v.type == "Real":
        return float(f"{float(v.start):.16g}")
    return v.start


_TYPED = {"Real": float, "Integer": int, "Boolean": lambda s: s in ("true", "1", True),
          "String": str}


def _starts(md) -> dict:
    """The start values of a modelDescription (fmpy keeps the text), typed."""
    return {v.name: _TYPED[v.type](v.start) for v in md.modelVariables if v.start is not None}


def _host_params(md) -> dict:
    """Every parameter and mount input start value of ``md`` but ``aircraft``,
    named for fmu_driver's Instance.set (``__`` for ``.``)."""
    return {n.replace(".", "__"): v for n, v in _starts(md).items()
            if n != "aircraft" and not n.startswith(("gust.", "runway."))}


# --------------------------------------------------------------------------
# (a) an aircraft file of the beam builder: another fuel fraction and mount
# --------------------------------------------------------------------------

@pytest.fixture(scope="module")
def modified(tmp_path_factory):
    """(the aircraft file, its FMU): the example with fuel_fraction 0.4, the
    inner engine's b_d1 3e8 N/m and the outer engine's l_x1 1.5 m."""
    d = tmp_path_factory.mktemp("fmu_aircraft")
    text = example_path().read_text(encoding="utf-8")
    text, n1 = re.subn(r"^fuel_fraction = 0\.0 ", "fuel_fraction = 0.4 ", text, count=1,
                       flags=re.MULTILINE)
    text, n2 = re.subn(r"^  b_d = \[5\.0e8,", "  b_d = [3.0e8,", text, count=1,
                       flags=re.MULTILINE)
    blocks = text.split("[[engines]]")
    outer = next(i for i, b in enumerate(blocks)
                 if re.search(r'^name = "outer"', b, flags=re.MULTILINE))
    blocks[outer], n3 = re.subn(r"^l_x1 = 1\.2", "l_x1 = 1.5", blocks[outer], count=1,
                                flags=re.MULTILINE)
    assert (n1, n2, n3) == (1, 1, 1)
    src = d / "mine.toml"
    src.write_text("[[engines]]".join(blocks), encoding="utf-8")
    r = _build("--aircraft", src, "--dest", d / "out")
    assert r.returncode == 0, r.stderr
    return src, d / "out" / build_fmu.FMU_NAME


def test_the_start_values_are_the_files(modified, fmu):
    """The modelDescription's start values are the interface's table of the
    file's aircraft (not the example's), its ``aircraft`` start is "" and
    says it means the embedded file; the file is in the FMU byte for byte,
    nothing else under resources/aircraft/; the GUID is not the example's."""
    src, out = modified
    ac = load_aircraft(src)
    assert (ac.fuel_fraction, ac.engine("inner").mount.b_d[0], ac.engine("outer").l_x1) == \
        (0.4, 3.0e8, 1.5)
    md = read_model_description(str(out))
    got = _starts(md)
    want = {v.name: _start(v) for v in interface.fmu_variables(ac, "aircraft/mine.toml")
            if v.start is not None and v.causality in ("parameter", "input")}
    assert {n: got[n] for n in want} == want
    assert (got["fuel_fraction"], got["inner.b_d1"], got["outer.l_x1"]) == (0.4, 3.0e8, 1.5)
    example = {v.name: _start(v) for v in interface.fmu_variables(example_aircraft())
               if v.start is not None}
    assert example["fuel_fraction"] == 0.0 and example["inner.b_d1"] == 5.0e8
    desc = {v.name: v.description for v in md.modelVariables}["aircraft"]
    assert got["aircraft"] == "" and "resources/aircraft/mine.toml" in desc
    with zipfile.ZipFile(out) as z:
        names = [n for n in z.namelist() if n.startswith("resources/aircraft/")]
        assert names == ["resources/aircraft/mine.toml"]
        assert z.read(names[0]) == src.read_bytes()
        slave = z.read("resources/EnginePylonWing.py").decode()
    assert "\nFMU_AIRCRAFT = 'aircraft/mine.toml'\n" in slave
    assert md.guid != read_model_description(str(fmu)).guid
    manifest = json.loads(Path(str(out) + ".json").read_text())
    assert manifest["options"]["aircraft"]["embedded"] == {
        "aircraft/mine.toml": hashlib.sha256(src.read_bytes()).hexdigest()}


def test_a_gust_equals_the_generic_fmu_given_the_file(modified, fmu):
    """The FMU of the file, nothing set, answers a gust as the generic FMU
    handed the file (its ``aircraft`` parameter) and the file's values of
    the parameters and mount inputs that override it; the generic FMU at its
    own start values (the example) answers otherwise."""
    src, out = modified
    md = read_model_description(str(out))
    own = _gust(out)
    generic = _gust(fmu, {"aircraft": str(src.resolve()), **_host_params(md)})
    example = _gust(fmu)
    for r in (own, generic, example):
        assert r["init"] == OK and set(r["steps"]) == {OK}, r["messages"]
    # nothing overrides the file in either (the overrides are logged as warnings)
    assert not [m for s, m in own["messages"] + generic["messages"] if s >= WARNING]
    assert own["outputs"] == generic["outputs"]
    assert np.abs(np.asarray(own["y"])).max() > 1e5
    assert _worst(own, generic) <= 1e-12
    assert _worst(example, generic) > 1e-3


# --------------------------------------------------------------------------
# (b) the modal-data twin of the example: [airframe] and its .npz embedded
# --------------------------------------------------------------------------

@pytest.fixture(scope="module")
def twin(tmp_path_factory):
    """The FMU of ``export-modal``'s aircraft file, alone in a folder of its
    own: the aircraft file, its modal data and the build folder deleted."""
    d = tmp_path_factory.mktemp("fmu_twin")
    r = subprocess.run([sys.executable, "-m", "harness", "export-modal", "--out", "src"],
                       cwd=d, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    files = json.loads(r.stdout)
    src = d / files["aircraft"]
    modal = d / files["modal_file"]
    digests = {"aircraft/aircraft.toml": hashlib.sha256(src.read_bytes()).hexdigest(),
               "aircraft/airframe.npz": hashlib.sha256(modal.read_bytes()).hexdigest()}
    r = _build("--aircraft", src, "--dest", d / "build")
    assert r.returncode == 0, r.stderr
    alone = d / "alone"
    alone.mkdir()
    shutil.move(d / "build" / build_fmu.FMU_NAME, alone / build_fmu.FMU_NAME)
    shutil.rmtree(d / "build")
    shutil.rmtree(d / "src")
    assert not src.exists() and not modal.exists()
    return alone / build_fmu.FMU_NAME, digests


def test_the_twin_fmu_is_self_contained_and_the_built_in_fmu(twin, fmu):
    """Its sources gone, the twin's FMU (run from another folder) answers a
    gust as the built-in FMU: the twin is the example's airframe exactly."""
    out, digests = twin
    with zipfile.ZipFile(out) as z:
        members = {n[len("resources/"):]: hashlib.sha256(z.read(n)).hexdigest()
                   for n in z.namelist() if n.startswith("resources/aircraft/")}
    assert members == digests
    md, md_ref = read_model_description(str(out)), read_model_description(str(fmu))
    start, start_ref = _starts(md), _starts(md_ref)
    assert start == start_ref           # the twin's settings and mount are the example's
    assert md.guid != md_ref.guid       # ... but not its bytes
    got, ref = _gust(out), _gust(fmu)
    for r in (got, ref):
        assert r["init"] == OK and set(r["steps"]) == {OK}, r["messages"]
    assert not [m for s, m in got["messages"] if s >= WARNING]
    assert got["outputs"] == ref["outputs"]
    assert _worst(got, ref) <= 1e-10


def test_the_twin_fmu_saves_and_restores_its_state(twin):
    """FMU states of the twin's FMU (get, set, serialised into a fresh
    instance, which builds its model from the embedded file again): the runs
    after a restore are identical (fmu_driver's state_workflows)."""
    r = run_scenario(twin[0], "state_workflows", env=SAME_BLAS)
    assert r["get"] == OK and r["y1"] == r["y2"]
    assert r["deser"] == OK and r["set"] == OK and r["y3"] == r["y1"]
    assert r["reset"] == OK and r["yc_reset"] == r["yc"]


# --------------------------------------------------------------------------
# (c) bad input: one error, exit status 2, nothing written
# --------------------------------------------------------------------------

def _bad_files(d: Path) -> dict:
    """name -> (aircraft file, words its error must hold)."""
    from epw_mmae.modal_data import write_modal_data
    from epw_mmae.structure.beam_modal import airframe_table, beam_modal_data, table_toml

    text = example_path().read_text(encoding="utf-8")
    errors = d / "errors.toml"
    errors.write_text(re.sub(r"^n_modes = 30 ", "n_modes = 0 ",
                             re.sub(r"^fuel_fraction = 0\.0 ", "fuel_fraction = 1.5 ", text,
                                    flags=re.MULTILINE), flags=re.MULTILINE))
    ac = example_aircraft()

    def with_airframe(name, modal_file):
        p = d / "sub" / name
        p.parent.mkdir(exist_ok=True)
        p.write_text(text + "\n" + table_toml(airframe_table(ac, modal_file)), encoding="utf-8")
        return p
    # a valid modal file, named by paths the FMU cannot embed beside the aircraft file
    write_modal_data(d / "beam.npz", beam_modal_data(ac))
    return {"missing": (d / "nope.toml", ["nope.toml", "cannot be read"]),
            "errors": (errors, ["errors.toml", "settings.fuel_fraction", "1.5",
                                "settings.n_modes", "0"]),
            "no_modal": (with_airframe("no_modal.toml", "gone.npz"),
                         ["no_modal.toml", "airframe.modal_file", "gone.npz",
                          "not a regular file"]),
            "absolute": (with_airframe("absolute.toml", str(d / "beam.npz")),
                         ["absolute.toml", "airframe.modal_file", str(d / "beam.npz"),
                          "relative"]),
            "outside": (with_airframe("outside.toml", "../beam.npz"),
                        ["outside.toml", "airframe.modal_file", "../beam.npz", "'..'"])}


@pytest.mark.parametrize("case", ["missing", "errors", "no_modal", "absolute", "outside"])
def test_bad_aircraft_files_are_one_error_and_nothing_is_written(case, tmp_path):
    path, words = _bad_files(tmp_path)[case]
    dest = tmp_path / "dest"
    r = _build("--aircraft", path, "--dest", dest)
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("FMU build failed") == 1 and "Traceback" not in r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("  - ")]
    assert lines and all(f"--aircraft {str(path)!r}" in ln for ln in lines), r.stderr
    assert all(w in r.stderr for w in words), r.stderr
    if case in ("no_modal", "absolute", "outside"):
        assert len(lines) == 1, r.stderr       # the table is otherwise right
    assert not dest.exists()


# --------------------------------------------------------------------------
# (d) without --aircraft: the example's FMU as it always was
# --------------------------------------------------------------------------

def test_the_example_build_is_unchanged(fmu):
    """The session's FMU (no --aircraft): no embedded file, the slave's
    FMU_AIRCRAFT None, the ``aircraft`` variable as before, and the GUID by
    the formula of the builds before ``--aircraft`` existed: a SHA-256 of the
    start fingerprint, the version and the modelDescription without GUID
    and date, recomputed here."""
    from epw_mmae import __version__
    from epw_mmae.component import start_fingerprint

    with zipfile.ZipFile(fmu) as z:
        assert not [n for n in z.namelist() if n.startswith("resources/aircraft/")]
        slave = z.read("resources/EnginePylonWing.py").decode()
        xml = z.read("modelDescription.xml")
    assert "\nFMU_AIRCRAFT = None\n" in slave
    md = read_model_description(str(fmu))
    var = {v.name: v for v in md.modelVariables}["aircraft"]
    assert var.start == "" and var.description.endswith(
        "empty: the built-in An-124-class example")
    variables = build_fmu.fmu_variables()
    bare = build_fmu.postprocess_model_description(xml, variables, __version__, guid="",
                                                   generated=None)
    digest = hashlib.sha256(json.dumps([start_fingerprint(), __version__,
                                        hashlib.sha256(bare).hexdigest()]).encode()).hexdigest()
    assert md.guid == build_fmu._repro().guid_of(digest)
    # an aircraft's FMU goes beside the example's (which the studies run), never over it
    assert build_fmu.default_dest(None) == build_fmu.DIST
    assert build_fmu.default_dest("x/mine.toml") == build_fmu.DIST / "mine"


# --------------------------------------------------------------------------
# the component behind the slave, given the embedded file's path
# --------------------------------------------------------------------------

def test_the_component_takes_its_defaults_from_the_embedded_file(modified, tmp_path):
    """``Component(default_aircraft=...)``: the start values are the file's and
    an initialisation that changes nothing logs nothing; a default file that
    is gone (resources changed after the build) leaves the example's start
    values and fails the initialisation with an error naming the file."""
    from epw_mmae import component

    src, _ = modified
    log = []
    c = component.Component(lambda lv, m: log.append((lv, m)), default_aircraft=str(src),
                            embedded="aircraft/mine.toml")
    start = {v.name: v.start for v in c.variables}
    assert (start["fuel_fraction"], start["inner.b_d1"], start["outer.l_x1"]) == (0.4, 3e8, 1.5)
    c.enter_initialization()
    c.exit_initialization()
    assert c.phase == "run" and log == []
    gone = tmp_path / "gone.toml"
    log = []
    c = component.Component(lambda lv, m: log.append((lv, m)), default_aircraft=str(gone),
                            embedded="aircraft/gone.toml")
    assert {v.name: v.start for v in c.variables}["fuel_fraction"] == 0.0
    c.enter_initialization()
    c.exit_initialization()
    assert c.phase == "error"
    assert any(lv == component.ERROR and str(gone) in m for lv, m in log), log
