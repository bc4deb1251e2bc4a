"""The FMI 2.0 co-simulation FMU as shipped (build_fmu.py, fmu_src/).

The FMU is built once per session into a temporary folder.  Everything that
loads it runs in a fresh ``python -I`` process started from a temporary
folder (``tests/fmu_host.py``, scenarios in ``tests/fmu_driver.py``): that
process has not imported the project, so the FMU runs the package shipped
inside it, and a crash of the host is a failed test, not a lost test run.

Reference for the numbers: the model's own exact zero-order-hold response,
``epw_mmae.stepping.DiscreteStepper`` on ``epw_mmae.statespace`` in dense
coordinates, computed here from the source tree.
"""

from __future__ import annotations

import importlib.util
import math
import os
import re
import zipfile
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]

fmpy = pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")

from epw_mmae import interface, limits
from epw_mmae.aircraft import example_aircraft, load_aircraft
from epw_mmae.statespace import build_model, mount_inputs, mount_vector
from epw_mmae.stepping import DiscreteStepper
from fmpy import read_model_description
from fmpy.validation import validate_fmu
from fmu_host import load_script, run_scenario

OK, WARNING, DISCARD, ERROR, FATAL = 0, 1, 2, 3, 4
PHYS = interface.PHYSICAL_INPUTS
# numbers compared with the reference come from a host with the reference's BLAS
# threading: the model build (modes, inverse mass matrix) is sensitive to the
# order of floating-point sums at ~5e-6 of the peak of the smallest load
# components, so one thread on both sides
SAME_BLAS = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
# the hosts of the behaviour tests (statuses, messages, states, life cycle) set
# one BLAS thread too, as docs/fmu/python-fmu.md tells a host whose other cores are busy:
# the suite runs on every core (pytest-xdist), and OpenBLAS's default two
# threads then slow each initialisation 10-50x (the state workflows: 54 s
# instead of 2.4 s), without changing what these tests check.  The FMU in a host
# with the libraries' default threads, and with 1 and 2: test_determinism.py
BUSY_HOST = SAME_BLAS
OUTPUTS = tuple(c.name for c in interface.fmu_outputs())


build_fmu = load_script("build_fmu", ROOT / "build_fmu.py")


@pytest.fixture(scope="session")
def fmu_path(fmu):
    """The session's FMU (tests/conftest.py: built once per test run)."""
    return str(fmu)


@pytest.fixture(scope="session")
def md(fmu_path):
    return read_model_description(fmu_path)


@pytest.fixture(scope="session")
def flight_model():
    return build_model(load_aircraft(None), case="flight", V=100.0, rho=1.225)


def one_minus_cosine(t, t0=0.1, length=0.6, amp=5.0):
    s = np.clip((t - t0) / length, 0.0, 1.0)
    return 0.5 * amp * (1.0 - np.cos(2 * np.pi * s))


def assert_rel(a, b, rtol, names=OUTPUTS):
    """Each column within rtol of its own peak."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    scale = np.maximum(np.abs(b).max(axis=0), 1e-300)
    err = (np.abs(a - b) / scale).max(axis=0)
    worst = int(np.argmax(err))
    assert err.max() <= rtol, f"max relative error {err.max():.3g} > {rtol:g} ({names[worst]})"


def reference_response(model, h, u_held, p_seq=None, names=OUTPUTS):
    """The exact ZOH response: u_held[k] (physical inputs) and p_seq[k] (mount
    vector, FMU engine order) held over step k; outputs at every point with
    the inputs of the step that starts there."""
    engines = interface.ENGINES
    idx = [model.output_names.index(n) for n in names]

    def system(p):
        return model.system(None if p is None else mount_inputs(p, engines))
    p0 = None if p_seq is None else p_seq[0]
    st = DiscreteStepper(system(p0), PHYS, modal=False)
    ys = [st.outputs(u_held[0])[idx]]
    last = p0
    for k in range(len(u_held) - 1):
        if p_seq is not None and not np.array_equal(p_seq[k], last):
            st.set_system(system(p_seq[k]), modal=False)
            last = p_seq[k]
        st.step(u_held[k], h)
        ys.append(st.outputs(u_held[k + 1])[idx])
    return np.array(ys)


# --------------------------------------------------------------------------
# the modelDescription (read, not loaded)
# --------------------------------------------------------------------------


def test_validate_fmu_finds_no_problems(fmu_path):
    assert validate_fmu(fmu_path) == []


def test_model_description_is_the_interface(md):
    """Names, order, causality, types, units, ranges and start values come
    from epw_mmae.interface."""
    table = interface.fmu_variables(example_aircraft())
    assert [v.name for v in md.modelVariables] == [v.name for v in table]
    for x, v in zip(md.modelVariables, table):
        assert x.causality == v.causality and x.type == v.type, v.name
        assert (x.unit or None) == v.unit, v.name
        assert x.description == v.description, v.name
        if v.min is not None:
            assert float(x.min) == v.min, v.name
        if v.max is not None:
            assert float(x.max) == v.max, v.name
        if v.causality in ("parameter", "input") and v.type == "Real":
            assert float(x.start) == v.start, v.name
    names = {v.name for v in md.modelVariables}
    # every section exports all six load components; the M_x names of old stay
    for sec in interface.section_names(interface.ENGINES):
        assert {f"{sec}.{c}" for c in interface.COMPONENTS} <= names
    by = {v.name: v for v in md.modelVariables}
    assert by["V"].variability == "fixed" and by["gust.w_y"].causality == "input"
    assert float(by["outer.b_d4"].max) == limits.B_D_MAX
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate


def test_binaries_guard_and_pythonfmu(fmu_path):
    """binaries/linux64 holds the guard (our C, no Python symbols needed) and
    pythonfmu's library renamed behind it."""
    with zipfile.ZipFile(fmu_path) as z:
        names = set(z.namelist())
    assert "binaries/linux64/EnginePylonWing.so" in names
    assert "binaries/linux64/EnginePylonWing_pythonfmu.so" in names
    assert not any("__pycache__" in n for n in names)


def test_variables_markdown_lists_every_variable(fmu_path, md):
    text = build_fmu.variables_markdown(fmu_path)
    for v in md.modelVariables:
        assert f"| `{v.name}` |" in text


def test_docs_variable_table_is_the_built_fmus(fmu_path):
    """The documentation site's variable table, generated at its build from
    ``epw_mmae.interface`` (``docs/hooks.py``), is, row for row, the table of
    the built FMU's modelDescription (``python build_fmu.py --variables-md``)."""

    spec = importlib.util.spec_from_file_location("epw_docs_hooks", ROOT / "docs" / "hooks.py")
    hooks = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hooks)
    page = (ROOT / "docs" / "reference" / "variables.md").read_text(encoding="utf-8")
    assert "<!-- epw:variables -->" in page
    table = [ln for ln in hooks.render(page).splitlines() if ln.startswith("|")]
    assert table == build_fmu.variables_markdown(fmu_path).splitlines()
    assert len(table) == 2 + len(build_fmu.fmu_variables())


# --------------------------------------------------------------------------
# loading: repeated simulate_fmu, the shipped package, many instances
# --------------------------------------------------------------------------


def test_five_simulate_fmu_calls_in_a_fresh_process(fmu_path):
    """What scripted regression tests do: simulate_fmu again and again (each
    a fresh extraction, deleted afterwards) in one process."""
    r = run_scenario(fmu_path, "simulate_repeatedly", n=5, env=BUSY_HOST)
    runs = r["runs"]
    assert len(runs) == 5
    peak = max(abs(v) for v in runs[0]["wing_root.M_x"])
    assert peak > 1e4
    for other in runs[1:]:
        assert other == runs[0]
    assert not r["epw_mmae_imported"]          # the FMU used its private copy only
    # and left the host's imports alone: no module of a deleted folder is
    # cached, and no FMU folder stays on sys.path
    assert not r["slave_module_cached"] and not r["pythonfmu_cached"]
    assert not r["sys_path_has_resources"]


def test_the_shipped_package_is_what_runs(fmu_path):
    r = run_scenario(fmu_path, "where_the_package_is", env=BUSY_HOST)
    assert r["status"] == OK
    assert r["files"] and all(f.startswith(r["unzipdir"] + os.sep) for f in r["files"])
    assert not r["epw_mmae_imported"]


@pytest.mark.parametrize("batch", range(4))
def test_twenty_instances_in_a_process(fmu_path, batch):
    """20 instances created, stepped and freed, in 20 processes in all (this
    test is run 4 times; each run starts 5 processes): no abort at exit.
    One BLAS thread: what is tested is the instances' life cycle, and with
    OpenBLAS's default two threads 20 initialisations slow down 50-100x
    when the other core is busy (docs/fmu/python-fmu.md, "What a host needs")."""
    for _ in range(5):
        r = run_scenario(fmu_path, "many_instances", n=20, env=SAME_BLAS)
        assert set(r["statuses"]) == {OK}
        assert all(math.isfinite(v) for v in r["values"])


# --------------------------------------------------------------------------
# numbers: the FMU equals the exact zero-order-hold response
# --------------------------------------------------------------------------


def test_flight_gust_equals_exact_response(fmu_path, flight_model):
    h, n = 0.01, 150
    t = np.arange(n + 1) * h
    g = one_minus_cosine(t)
    r = run_scenario(fmu_path, "run_inputs", inputs={"gust.w_y": g.tolist()}, h=h, n=n,
                     env=SAME_BLAS)
    assert r["init"] == OK and set(r["steps"]) == {OK}
    held = np.zeros((n + 1, 3))
    held[:, 0] = g
    y_ref = reference_response(flight_model, h, held, names=tuple(r["outputs"]))
    assert np.abs(y_ref[:, r["outputs"].index("wing_root.M_x")]).max() > 1e5
    assert_rel(r["y"], y_ref, 1e-9, names=r["outputs"])


def test_taxi_equals_exact_response(fmu_path):
    model = build_model(load_aircraft(None), case="ground", V=10.0, rho=1.225)
    h, n = 0.01, 100
    t = np.arange(n + 1) * h
    hn, hm = one_minus_cosine(t, 0.05, 0.3, 0.03), one_minus_cosine(t, 0.4, 0.3, 0.03)
    r = run_scenario(fmu_path, "run_inputs", h=h, n=n, params={"on_ground": True, "V": 10.0},
                     inputs={"runway.h_nose": hn.tolist(), "runway.h_main": hm.tolist()},
                     env=SAME_BLAS)
    assert r["init"] == OK and set(r["steps"]) == {OK}
    held = np.zeros((n + 1, 3))
    held[:, 1], held[:, 2] = hn, hm
    y_ref = reference_response(model, h, held, names=tuple(r["outputs"]))
    assert np.abs(y_ref).max() > 0
    assert_rel(r["y"], y_ref, 1e-9, names=r["outputs"])


def test_mount_change_mid_run_follows_the_exact_system(fmu_path, flight_model):
    """outer.b_d5 released at step 30 (a jump: the FMU discretises exactly at
    once) and outer.d_d4 stepped up at step 60."""
    h, n = 0.01, 100
    t = np.arange(n + 1) * h
    g = one_minus_cosine(t, 0.0, 0.4)
    p0 = mount_vector(flight_model.original_inputs(), interface.ENGINES)
    i5 = interface.ENGINES.index("outer") * 13 + 4
    i4d = interface.ENGINES.index("outer") * 13 + 6 + 3
    P = np.tile(p0, (n + 1, 1))
    P[30:, i5] = 1.0e7
    P[60:, i4d] = 5 * p0[i4d]
    r = run_scenario(fmu_path, "run_inputs", h=h, n=n, env=SAME_BLAS, inputs={
        "gust.w_y": g.tolist(), "outer.b_d5": P[:, i5].tolist(), "outer.d_d4": P[:, i4d].tolist()})
    assert set(r["steps"]) == {OK}
    held = np.zeros((n + 1, 3))
    held[:, 0] = g
    y_ref = reference_response(flight_model, h, held, P, names=tuple(r["outputs"]))
    assert_rel(r["y"], y_ref, 1e-9, names=r["outputs"])


# --------------------------------------------------------------------------
# states
# --------------------------------------------------------------------------


def test_state_round_trips(fmu_path):
    r = run_scenario(fmu_path, "state_workflows", env=BUSY_HOST)
    assert r["get"] == OK
    assert r["y1"] == r["y2"]                  # get / run / set / run: identical
    assert r["deser"] == OK and r["set"] == OK
    assert r["y3"] == r["y1"]                  # serialised into a fresh instance
    assert r["reset"] == OK and r["yc_reset"] == r["yc"]   # independent of d; reset starts over
    assert r["free1"] == OK
    assert r["free2"] == ERROR                 # freed twice: an error, not a crash
    assert r["fake_state"] == ERROR


def test_state_bytes_cannot_run_code_and_bad_bytes_are_refused(fmu_path, tmp_path):
    r = run_scenario(fmu_path, "state_refusals", tmpdir=str(tmp_path), env=BUSY_HOST)
    assert r["get"] == OK and r["serialize"] == OK and r["size"] > 100
    assert not r["marker_exists"]              # the pickle payload did not run
    for kind, res in r["refused"].items():
        status = res.get("set", res["status"])
        assert status == ERROR, (kind, res)
        assert any("refused" in m for m in res["messages"]), (kind, res)
    assert set(r["after"]) == {OK} and r["replay_equal"] and r["finite"]


def test_parameters_are_fixed_after_initialisation(fmu_path):
    r = run_scenario(fmu_path, "parameters_after_init", env=BUSY_HOST)
    assert r["status"] == ERROR
    assert any("V is a fixed parameter" in m for m in r["messages"])
    assert r["V"] == 100.0
    assert r["ys"] == r["ys2"]


# --------------------------------------------------------------------------
# bad calls and bad input: statuses, never a crash
# --------------------------------------------------------------------------


def test_hundred_bad_calls_of_each_kind(fmu_path):
    r = run_scenario(fmu_path, "bad_calls", n=100, env=BUSY_HOST)
    for kind in ("get_out_of_range", "get_2_31", "get_wrong_type", "set_out_of_range",
                 "set_output", "set_wrong_type", "bad_state"):
        assert r[kind] == [ERROR] * 100, kind
    assert r["step_after"] == OK and r["value_after"][0] == OK


def test_huge_inputs_are_discarded_and_the_run_recovers(fmu_path):
    r = run_scenario(fmu_path, "huge_then_good", env=BUSY_HOST)
    for key, res in r["huge"].items():
        name = key.split("=")[0]
        assert res["status"] == DISCARD, (key, res)
        assert any(name in m and "allowed" in m for m in res["messages"]), (key, res)
    np.testing.assert_array_equal(np.array(r["ya"]), np.array(r["yb"]))
    assert np.isfinite(np.array(r["ya"])).all()


INVALID_PARAMETERS = [
    ({"outer.b_d4": -1.0e6}, ["outer.b_d4", "-1000000.0", "allowed"]),
    ({"inner.d_d2": 1e300}, ["inner.d_d2", "1e+300", "allowed"]),
    ({"fuel_fraction": 1.5}, ["fuel_fraction", "1.5", "0 .. 1"]),
    ({"aircraft": "/nonexistent/aircraft.toml"}, ["aircraft", "/nonexistent/aircraft.toml"]),
    ({"V": 400.0}, ["V", "400.0", "V <"]),
    ({"V": 1e-6}, ["V", "1e-06", "10 <= V"]),
    ({"n_modes": 0}, ["n_modes", "0", "1 .. 500"]),
]


@pytest.fixture(scope="module")
def init_statuses(fmu_path, tmp_path_factory):
    """The initialisations of the parameter tests below ({case: fmu_driver's
    ``statuses`` result}), one after another in one host process (the
    driver's ``several``): each is an instance of its own, created,
    initialised, stepped and freed; what the tests check is its status and
    messages, not a process of its own (one process instead of nine).  The
    tests are one xdist group (tests/conftest.py), so this runs once."""
    d = tmp_path_factory.mktemp("init_statuses")
    text = (ROOT / "fmu_src/epw_mmae/data/an124.toml").read_text()
    gj = re.search(r"^GJ = \[([^\]]*)\]", text, flags=re.MULTILINE)
    soft = ", ".join(f"{0.05 * float(x):g}" for x in gj.group(1).split(","))
    soft_wing = d / "soft_wing.toml"
    soft_wing.write_text(text[:gj.start()] + f"GJ = [{soft}]" + text[gj.end():])
    half_fuel = d / "half_fuel.toml"
    half_fuel.write_text(re.sub(r"^fuel_fraction = 0\.0", "fuel_fraction = 0.5", text, count=1,
                                flags=re.MULTILINE))
    cases = {i: params for i, (params, _) in enumerate(INVALID_PARAMETERS)}
    cases["unstable"] = {"aircraft": str(soft_wing), "V": 150.0}
    cases["overriding"] = {"aircraft": str(half_fuel), "outer.b_d4": 2e8}
    res = run_scenario(fmu_path, "several", env=BUSY_HOST,
                       runs=[["statuses", {"params": p}] for p in cases.values()])
    return dict(zip(cases, res))


@pytest.mark.parametrize("case", range(len(INVALID_PARAMETERS)),
                         ids=[",".join(f"{k}={v}" for k, v in p.items())
                              for p, _ in INVALID_PARAMETERS])
def test_invalid_parameter_is_an_error_at_initialisation(init_statuses, case):
    _params, words = INVALID_PARAMETERS[case]
    r = init_statuses[case]
    assert r["init"] == ERROR
    errors = [m for s, m in r["messages"] if s == ERROR]
    assert any(all(w in m for w in words) for m in errors), r["messages"]
    assert r["step"] == ERROR and r["step2"] == ERROR     # it refuses to step, with the reason


def test_aircraft_special_files_give_a_clear_error_quickly(fmu_path, tmp_path):
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    binary = tmp_path / "binary.toml"
    binary.write_bytes(bytes(range(256)) * 40)
    nested = tmp_path / "nested.toml"
    nested.write_text("a = " + "[" * 10000 + "]" * 10000 + "\n")
    paths = [str(fifo), "/dev/zero", str(tmp_path), str(binary), str(nested)]
    r = run_scenario(fmu_path, "aircraft_files", paths=paths, timeout=120,
                     env=BUSY_HOST)
    for p in paths:
        res = r[p]
        assert res["status"] == ERROR, (p, res)
        assert res["seconds"] < 5.0, (p, res["seconds"])
        assert any(p in m for m in res["messages"]), (p, res["messages"])
        assert res["step"] == ERROR


def test_unstable_configuration_warns(init_statuses):
    """GJ of the wing x 0.05 at V = 150 m/s."""
    r = init_statuses["unstable"]
    assert r["init"] == WARNING
    assert any(s == WARNING and "unstable" in m and "Re =" in m for s, m in r["messages"])
    assert r["step"] in (OK, DISCARD)          # a warning, not a refusal


def test_parameters_overriding_a_user_file_are_logged(init_statuses):
    """A user file with fuel_fraction = 0.5, and outer.b_d4 = 2e8 set."""
    r = init_statuses["overriding"]
    warnings = [m for s, m in r["messages"] if s == WARNING]
    assert r["init"] == WARNING
    assert any("fuel_fraction = 0.0 overrides 0.5" in m for m in warnings), r["messages"]
    assert any("mount inputs differ" in m and "outer.b_d4" in m for m in warnings)
    assert not any("n_modes" in m for m in warnings)
    assert r["step"] == OK


def test_tiny_steps_keep_memory_bounded(fmu_path):
    """A first step of 1e-9 s, then many 1e-5 s steps: the gust-delay history
    is bounded (it merges rows instead of growing; see test_stepping for the
    row count)."""
    r = run_scenario(fmu_path, "small_steps", h_first=1e-9, n_first=3, h_then=1e-5,
                     n_then=4000, env=BUSY_HOST)
    assert r["statuses"] == [OK]
    assert r["rss_growth_kb"] < 200_000, r
    assert math.isfinite(r["y"])
