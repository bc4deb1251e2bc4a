"""The native (no-Python) FMU, EnginePylonWingNative.fmu (issue 9).

Every FMU run happens in a process of its own (``tests/native_driver.py``
under ``python -I``, or the C host ``tests/native_host.c``), so a crash is a
failed test and this process never loads an FMU.  The FMUs are exported
into a temporary folder by the command users run
(``python build_fmu.py --native ...``; the example in flight is the session's
``native_fmu``, tests/conftest.py); the Python FMU they are compared with is
the session's ``fmu`` (``build_fmu.build``, what ``python build_fmu.py`` runs).

What is compared with what:

* outputs of the native FMU against the Python FMU's for the same inputs,
  step by step through fmpy (the example at V = 100 m/s: a gust, variable
  steps, mount inputs changed mid-run; a taxi FMU: runway bumps and a mount
  change): every output within 1e-9 of its own peak;
* the C host's CSV (``env -i``: no Python, no environment) against fmpy's run
  of the same binary: bit for bit (one binary, the same calls);
* the binary compiled from the FMU's ``sources/`` alone (the cc
  line, and fmpy's ``build_platform_binary`` when cmake is there) against the
  shipped binary: within 1e-12 of each output's peak;
* the state: round trip, into a fresh instance, after refusals: bit for bit.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import fmu_host
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
TESTS = ROOT / "tests"
DRIVER = TESTS / "native_driver.py"
HOST = TESTS / "native_host.c"
CC = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
MODEL_ID = "EnginePylonWingNative"
REL_TOL_PYTHON = 1e-9       # native against the Python FMU, of each output's peak
REL_TOL_REBUILD = 1e-12     # from sources/ alone against the shipped binary

pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler")


# --------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------

def driver(fmu, scenario, timeout=600, **args):
    """The JSON result of a native_driver scenario, run in a fresh ``python -I``
    (BLAS threads as conftest pins them: the native FMU uses no BLAS)."""
    pinned = {k: os.environ[k] for k in fmu_host.BLAS_THREADS if k in os.environ}
    return fmu_host.run_scenario(fmu, scenario, timeout=timeout, env=pinned, driver=DRIVER,
                                 **args)


def export(dest, *options, name=None):
    cmd = [sys.executable, str(ROOT / "build_fmu.py"), "--native", "--dest", str(dest)]
    if name:
        cmd += ["--name", name]
    r = subprocess.run(cmd + list(options), cwd=ROOT, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    return Path(dest) / (name or f"{MODEL_ID}.fmu"), r


def unzip(fmu, dest):
    with zipfile.ZipFile(fmu) as z:
        z.extractall(dest)
    return Path(dest)


def md_of(fmu):
    from fmpy import read_model_description
    return read_model_description(str(fmu))


def run_plan(fmu, plan, tmp, tag, params=None):
    """Outputs (t, y, names) of the FMU for a plan (see native_driver.run)."""
    pin, pout = tmp / f"{tag}_in.npz", tmp / f"{tag}_out.npz"
    np.savez(pin, **plan)
    res = driver(fmu, "run", npz_in=str(pin), npz_out=str(pout), params=params or {})
    assert res["init"] <= 1 and res["n_bad"] == 0, res
    d = np.load(pout)
    return d["t"], d["y"], [str(s) for s in d["outputs"]], res


def rel_err(y, ref):
    """max |y - ref| over time divided by each output's peak |ref|."""
    peak = np.max(np.abs(ref), axis=0)
    err = np.max(np.abs(y - ref), axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = np.where(peak > 0, err / peak, np.where(err > 0, np.inf, 0.0))
    return rel, peak


def one_cos(t, t0, length, amp):
    s = (t - t0) / length
    return np.where((s >= 0) & (s <= 1), 0.5 * amp * (1 - np.cos(2 * np.pi * s)), 0.0)


def flight_plan():
    """The example in flight: a 1-cos gust, variable steps, mount changes."""
    h = np.concatenate([np.full(120, 0.01), [0.005, 0.013, 0.0071, 0.02, 0.0029],
                        np.full(80, 0.004), np.full(120, 0.01)])
    t = np.concatenate([[0.0], np.cumsum(h)[:-1]])
    names = ["gust.w_y", "outer.d_d4", "outer.b_d4", "inner.H_p", "inner.d_d2"]
    v = np.full((len(h), len(names)), np.nan)
    v[:, 0] = one_cos(t, 0.05, 0.3, 10.0) - one_cos(t, 1.3, 0.2, 6.0)
    k1 = np.searchsorted(t, 0.9)        # a large change: re-discretised at once
    k2 = np.searchsorted(t, 1.25)       # small ones: the low-rank correction, then settled
    k3 = np.searchsorted(t, 1.6)
    return {"h": h, "names": np.array(names), "values": v}, (k1, k2, k3)


def taxi_plan():
    """Taxiing at 10 m/s: a bump under the nose gear, later under the main gear."""
    h = np.concatenate([np.full(150, 0.01), [0.007, 0.015, 0.003], np.full(150, 0.01)])
    t = np.concatenate([[0.0], np.cumsum(h)[:-1]])
    names = ["runway.h_nose", "runway.h_main", "outer.b_d1", "inner.d_d4"]
    v = np.full((len(h), len(names)), np.nan)
    v[:, 0] = one_cos(t, 0.1, 0.4, 0.03)
    v[:, 1] = one_cos(t, 1.1, 0.4, 0.03)
    return {"h": h, "names": np.array(names), "values": v}, (np.searchsorted(t, 1.5),
                                                        np.searchsorted(t, 2.2))


def _set_mount_changes(plan, fmu, changes):
    """Fill the plan's mount columns at the given steps with factors of the
    FMU's start values (read from its modelDescription)."""
    start = {v.name: float(v.start) for v in md_of(fmu).modelVariables if v.causality == "input"}
    names = [str(s) for s in plan["names"]]
    for k, name, factor in changes:
        plan["values"][k, names.index(name)] = start[name] * factor
    return plan


# --------------------------------------------------------------------------
# fixtures: the FMUs, exported by the users' commands
# --------------------------------------------------------------------------

@pytest.fixture(scope="module")
def fmus(native_fmu, fmu, tmp_path_factory):
    """The FMUs of these tests: the session's native and Python FMUs (made once
    per test run) and a taxi FMU exported here; ``dir`` is this module's
    folder for the files the tests leave."""
    d = tmp_path_factory.mktemp("native_fmus")
    taxi, r = export(d, "--on-ground", "--V", "10", name="Taxi.fmu")
    return {"flight": Path(native_fmu), "taxi": taxi, "python": Path(fmu), "dir": d,
            "export_log": r.stdout}


@pytest.fixture(scope="module")
def host_exe(tmp_path_factory, fmus):
    """tests/native_host.c, compiled warning-free against the FMU's own headers."""
    d = tmp_path_factory.mktemp("native_host")
    src = unzip(fmus["flight"], d / "fmu") / "sources"
    exe = d / "native_host"
    r = subprocess.run([CC, "-std=c99", "-O1", "-Wall", "-Wextra", "-Werror", f"-I{src}",
                        str(HOST), "-o", str(exe), "-ldl"], capture_output=True, text=True)
    assert r.returncode == 0 and not r.stderr.strip(), r.stderr
    return exe


def write_host_plan(path, library, unzipdir, md, plan, outputs, out_prefix, runs=1,
                    selftest=0, warmup=0):
    """A plan file for tests/native_host.c (inputs as in the fmpy runs: the
    host sets every input every step, so only plans without NaN columns)."""
    vr = {v.name: v.valueReference for v in md.modelVariables}
    names = [str(s) for s in plan["names"]]
    vals = plan["values"]
    assert not np.isnan(vals).any()
    lines = [f"library {library}", f"resources {(Path(unzipdir) / 'resources').as_uri()}",
             f"guid {md.guid}", f"runs {runs}", f"out {out_prefix}", f"steps {len(plan['h'])}",
             f"inputs {len(names)} " + " ".join(str(vr[n]) for n in names),
             f"outputs {len(outputs)} " + " ".join(str(vr[n]) for n in outputs),
             f"selftest {selftest}", f"warmup {warmup}", "data"]
    lines += [" ".join(repr(float(x)) for x in (h, *row)) for h, row in zip(plan["h"], vals)]
    Path(path).write_text("\n".join(lines) + "\n")


def gust_only_plan(n=400, h=0.01, mount_step=None):
    """gust.w_y (and outer.d_d4, every step) for the C host."""
    t = np.arange(n) * h
    names = ["gust.w_y", "outer.d_d4"]
    v = np.empty((n, 2))
    v[:, 0] = one_cos(t, 0.05, 0.3, 10.0)
    v[:, 1] = np.nan
    return {"h": np.full(n, h), "names": np.array(names), "values": v}


def _fill_d4(plan, fmu, change_at=None, factor=1.0):
    start = {v.name: float(v.start) for v in md_of(fmu).modelVariables if v.causality == "input"}
    v = plan["values"]
    v[:, 1] = start["outer.d_d4"]
    if change_at is not None:
        v[change_at:, 1] *= factor
    return plan


# --------------------------------------------------------------------------
# the same outputs as the Python FMU
# --------------------------------------------------------------------------

@pytest.mark.parametrize("case", ["flight", "taxi"])
def test_outputs_equal_python_fmu(fmus, tmp_path, case):
    if case == "flight":
        plan, (k1, k2, k3) = flight_plan()
        plan = _set_mount_changes(plan, fmus["flight"], [
            (k1, "outer.d_d4", 3.0), (k2, "outer.b_d4", 1.1), (k2, "inner.H_p", 0.9),
            (k3, "inner.d_d2", 1.2)])
        params = {}
    else:
        plan, (k1, k2) = taxi_plan()
        plan = _set_mount_changes(plan, fmus["taxi"], [(k1, "outer.b_d1", 0.5),
                                                       (k2, "inner.d_d4", 1.15)])
        params = {"on_ground": True, "V": 10.0}
    tn, yn, names_n, _ = run_plan(fmus[case], plan, tmp_path, "native")
    tp, yp, names_p, _ = run_plan(fmus["python"], plan, tmp_path, "python", params=params)
    assert names_n == names_p
    assert np.array_equal(tn, tp)
    assert np.all(np.isfinite(yn))
    rel, peak = rel_err(yn, yp)
    worst = int(np.argmax(rel))
    report = {"case": case, "steps": len(plan["h"]), "outputs": len(names_n),
              "max_rel_err": float(rel.max()), "worst_output": names_n[worst],
              "median_rel_err": float(np.median(rel))}
    (fmus["dir"] / f"agreement_{case}.json").write_text(json.dumps(report, indent=1))
    print(report)
    # the response is not trivially zero: the inputs move every output
    assert np.all(peak > 0.0), [n for n, p in zip(names_n, peak) if p == 0.0]
    bad = {n: float(r) for n, r in zip(names_n, rel) if not r <= REL_TOL_PYTHON}
    assert not bad, f"outputs off by more than {REL_TOL_PYTHON} of their peak: {bad}"


def test_export_options_equal_python_fmu_parameters(fmus, tmp_path):
    """--aircraft FILE (a copy of the example's file), --fuel-fraction and an
    engine offset fixed at export give the Python FMU's outputs with those
    parameters set: the options reach the model as the parameters do."""
    src = ROOT / "fmu_src" / "epw_mmae" / "data" / "an124.toml"
    ac = tmp_path / "my aircraft.toml"
    shutil.copy2(src, ac)
    fmu, _ = export(tmp_path, "--aircraft", str(ac), "--fuel-fraction", "0.5",
                    "--outer-l-x1", "1.4", "--V", "120", name="Options.fmu")
    md = md_of(fmu)
    v = {x.name: x for x in md.modelVariables}
    assert v["aircraft"].start == str(ac.resolve()) and _start(v["fuel_fraction"]) == 0.5
    assert _start(v["outer.l_x1"]) == 1.4 and _start(v["V"]) == 120.0
    assert "SHA-256" in md.description and str(ac.resolve()) in md.description
    h = np.full(150, 0.01)
    t = np.arange(150) * 0.01
    plan = {"h": h, "names": np.array(["gust.w_y"]), "values": one_cos(t, 0.05, 0.3, 8.0)[:, None]}
    _, yn, _names, _ = run_plan(fmu, plan, tmp_path, "opt_native")
    _, yp, _, _ = run_plan(fmus["python"], plan, tmp_path, "opt_python",
                           params={"aircraft": str(ac.resolve()), "fuel_fraction": 0.5,
                                   "outer.l_x1": 1.4, "V": 120.0})
    rel, peak = rel_err(yn, yp)
    assert np.all(peak > 0) and rel.max() <= REL_TOL_PYTHON, float(rel.max())
    # and not the example's response (the options changed the model)
    _, ye, _, _ = run_plan(fmus["flight"], plan, tmp_path, "opt_example")
    assert rel_err(ye, yp)[0].max() > 1e-3


def test_mount_change_changes_the_response(fmus, tmp_path):
    """The mount inputs are live: the same gust with and without the mount
    change differ after the change and agree before it (the comparison with
    the Python FMU would pass trivially if both ignored the mount)."""
    plan, (k1, _k2, _k3) = flight_plan()
    base = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in plan.items()}
    plan = _set_mount_changes(plan, fmus["flight"], [(k1, "outer.d_d4", 3.0)])
    _, y1, names, _ = run_plan(fmus["flight"], plan, tmp_path, "with")
    _, y0, _, _ = run_plan(fmus["flight"], base, tmp_path, "without")
    assert np.array_equal(y1[:k1 + 1], y0[:k1 + 1])
    i = names.index("outer.F_d4")
    assert np.max(np.abs(y1[k1 + 1:, i] - y0[k1 + 1:, i])) > 1e-3 * np.max(np.abs(y0[:, i]))


def test_slow_steps_are_said_once_on_both_fmus(fmus, tmp_path):
    """Issue 19, item 5: the step that discretises the model anew for a new
    step size, and the one that does for a mount change, are each said once
    through the FMI log (a note: status fmi2OK, the step's result is right),
    with the cost in ms, on both FMUs; the first step (at the
    DefaultExperiment's step size, discretised in the initialisation) and the
    repeats say nothing, and every step returns fmi2OK.  The native FMU also
    says once that its core left the modal form for the dense one (issue 23:
    a plain step costs more from then on)."""
    h = np.array([0.01] * 5 + [0.02] * 5 + [0.005] * 5 + [0.01] * 10 + [0.02] * 5)
    names = ["gust.w_y", "outer.b_d1", "inner.d_d3"]
    v = np.full((len(h), len(names)), np.nan)
    v[:, 0] = 2.0
    v[12, 1], v[18, 1], v[22, 2] = 1e12, 0.0, 1e10
    plan = {"h": h, "names": np.array(names), "values": v}
    for tag in ("flight", "python"):
        pin, pout = tmp_path / f"slow_{tag}_in.npz", tmp_path / f"slow_{tag}_out.npz"
        np.savez(pin, **plan)
        res = driver(fmus[tag], "run", npz_in=str(pin), npz_out=str(pout), logging=True)
        assert res["n_bad"] == 0 and not res["messages"], (tag, res)
        notes = res["notes"]
        assert len(notes) == 2, (tag, notes)
        assert "step size h = 0.02 s is new" in notes[0] and "t = 0.05 s" in notes[0], notes
        assert "the mount inputs changed" in notes[1], notes
        assert all(re.search(r"spent \d+\.\d ms", m) and "said once" in m for m in notes), notes
        # the native core leaves its modal form at the first mount change (step 12,
        # t = 0.16 s), said once; the Python FMU has no such form
        form = res["form_notes"]
        if tag == "flight":
            assert len(form) == 1 and "t = 0.16 s" in form[0] and "said once" in form[0], form
        else:
            assert not form, form


def test_mach_above_08_is_warned_once_by_both_fmus(tmp_path, fmus):
    """Issue 22: at M = V / a_inf > 0.8 both FMUs warn once, at
    exitInitializationMode, through the FMI log; the native FMU exported with
    --altitude has the ISA rho and a_inf as its fixed parameters."""
    from epw_mmae import atmosphere
    rho, a = atmosphere.isa(11000.0)
    fmu, r = export(tmp_path, "--V", "250", "--altitude", "11000", name="Mach.fmu")
    assert "Mach number" in r.stderr
    v = {x.name: x for x in md_of(fmu).modelVariables}
    assert _start(v["a_inf"]) == a and _start(v["rho"]) == rho
    plan = {"h": np.full(5, 0.01), "names": np.array(["gust.w_y"]), "values": np.ones((5, 1))}
    for tag, f, params in (("native", fmu, {}),
                           ("python", fmus["python"], {"V": 250.0, "rho": rho, "a_inf": a})):
        pin, pout = tmp_path / f"mach_{tag}_in.npz", tmp_path / f"mach_{tag}_out.npz"
        np.savez(pin, **plan)
        res = driver(f, "run", npz_in=str(pin), npz_out=str(pout), params=params, logging=True)
        warned = [m for m in res["messages"] if "Mach number" in m[1]]
        assert res["n_bad"] == 0 and len(warned) == 1, (tag, res)
        assert "250 / 295.0" in warned[0][1] and "0.8" in warned[0][1], warned


def test_default_step_is_the_default_experiments():
    """The native FMI layer discretises its DEFAULT_STEP in the initialisation,
    the Python FMU interface.DEFAULT_EXPERIMENT's stepSize: the same value."""
    from epw_mmae import interface
    text = (ROOT / "fmu_src" / "native" / "epw_fmi2.c").read_text()
    m = re.search(r"#define DEFAULT_STEP (\S+)", text)
    assert m and float(m.group(1)) == float(interface.DEFAULT_EXPERIMENT["stepSize"])


# --------------------------------------------------------------------------
# the modelDescription
# --------------------------------------------------------------------------

def _start(v):
    """A start value as a number, bool or text (fmpy gives the XML text)."""
    if v.type in ("Real", "Integer"):
        return float(v.start)
    if v.type == "Boolean":
        return str(v.start).lower() in ("true", "1")
    return v.start


def test_variables_match_python_fmu(fmus):
    from fmpy.validation import validate_fmu
    for case in ("flight", "taxi"):
        assert validate_fmu(str(fmus[case])) == []
    mn, mp = md_of(fmus["flight"]), md_of(fmus["python"])
    assert mn.coSimulation.modelIdentifier == MODEL_ID != mp.coSimulation.modelIdentifier
    cs = mn.coSimulation
    assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate
    assert cs.canHandleVariableCommunicationStepSize and not cs.needsExecutionTool
    assert sorted(mn.buildConfigurations[0].sourceFileSets[0].sourceFiles) == \
        ["epw_core.c", "epw_fmi2.c"]
    vn = {v.name: v for v in mn.modelVariables}
    vp = {v.name: v for v in mp.modelVariables}
    assert list(vn) == list(vp)
    for name, a in vn.items():
        b = vp[name]
        assert (a.valueReference, a.causality, a.type, a.unit) == \
            (b.valueReference, b.causality, b.type, b.unit), name
        assert (a.min, a.max) == (b.min, b.max), name
        if a.causality in ("input", "output"):
            assert a.description == b.description, name
        if a.causality == "parameter":
            assert a.description.startswith(b.description) and "fixed at export" in \
                a.description, name
        if a.causality == "calculatedParameter":
            assert "computed at export" in a.description, name
        if a.causality in ("input", "parameter"):
            # the example's export values are the Python FMU's start values
            assert _start(a) == _start(b), (name, a.start, b.start)
    assert "FIXED AT EXPORT" in mn.description and "V = 100 m/s" in mn.description


def test_taxi_configuration_is_visible(fmus):
    md = md_of(fmus["taxi"])
    v = {x.name: x for x in md.modelVariables}
    assert _start(v["on_ground"]) is True and _start(v["V"]) == 10.0
    assert "on_ground = true (taxi)" in md.description and "V = 10 m/s" in md.description


def test_modes_computed_at_export_equal_python_fmu_at_init(fmus):
    """modes[k].f / .zeta: the native FMU's (computed at export for the start
    mount) are the Python FMU's (computed at initialisation for the same
    mount) — this checks their plumbing, not the eigen-solver."""
    native = driver(fmus["flight"], "modes")["modes"]
    with zipfile.ZipFile(fmus["flight"]) as z:
        exported = json.loads(z.read("documentation/export.json"))["modes"]
    assert native == [x for m in exported for x in (m["f_hz"], m["zeta"])]
    py = driver(fmus["python"], "modes")["modes"]
    assert np.allclose(native, py, rtol=1e-9, atol=0.0)
    assert 0.1 < native[0] < native[2]          # sorted by frequency, in Hz


# --------------------------------------------------------------------------
# FMI behaviour
# --------------------------------------------------------------------------

def test_bad_input_and_bad_calls(fmus):
    r = driver(fmus["flight"], "bad_calls")
    OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3
    assert r["doStep_before_init"][0] == ERROR
    assert r["exit_before_enter"][0] == ERROR
    assert r["setupExperiment_in_init"][0] == ERROR
    assert r["V_same_in_init"][0] == OK
    st, msg = r["V_other_in_init"]
    assert st == ERROR and "V = 120" in msg and "fixed at export (100 m/s)" in msg \
        and "--native --V" in msg
    assert r["n_modes_other"][0] == ERROR and "--n-modes" in r["n_modes_other"][1]
    assert r["on_ground_other"][0] == ERROR and "--on-ground" in r["on_ground_other"][1]
    assert r["aircraft_other"][0] == ERROR and "--aircraft" in r["aircraft_other"][1]
    assert r["exit_status"] == OK
    assert r["V_after_init"][0] == ERROR
    assert r["set_output"][0] == ERROR and "output" in r["set_output"][1]
    assert r["set_calculated"][0] == ERROR and "calculated" in r["set_calculated"][1]
    for k in ("get_unknown_vr", "get_vr_2_32", "get_wrong_type"):
        assert r[k][0] == ERROR and "value reference" in r[k][1], k
    for key, value in r.items():
        if not key.startswith("step_"):
            continue
        st, msg = value
        if key.startswith("step_with_"):
            name = key[len("step_with_"):].split("=")[0]
            assert st == DISCARD and name in msg and "allowed:" in msg, (key, msg)
        if key.startswith("step_after_"):
            assert st == OK, key           # the instance steps on once the input is good
    assert "gust.w_y = nan (allowed: -100 .. 100 m/s)" in r["step_with_gust.w_y=nan"][1]
    assert "0 .. 1e+12 N.m/rad" in r["step_with_outer.b_d4=-1.0"][1]
    for k in ("h_zero", "h_negative", "h_nan"):
        assert r[k][0] == ERROR and "communicationStepSize" in r[k][1], k
    assert r["wrong_communication_point"][0] == WARNING
    assert r["debug_logging_unknown_category"][0] == ERROR
    assert r["debug_logging_known"][0] == OK
    assert r["terminate"] == OK and r["doStep_after_terminate"][0] == ERROR
    assert r["reset"] == OK and r["after_reset_init"] == OK and r["doStep_after_reset"][0] == OK


def test_states(fmus):
    r = driver(fmus["flight"], "states", other_fmu=str(fmus["taxi"]))
    assert r["set_status"] == 0 and r["round_trip_bitwise"], r["round_trip_maxdiff"]
    assert r["fresh_set_status"] == 0 and r["fresh_bitwise"] and r["fresh_mount_input"]
    for name, (st, msg) in r["refusals"].items():
        assert st == 3 and "refused" in msg, (name, st, msg)
    assert "another model" in r["refusals"]["other_fmu"][1]
    assert r["after_refusals_bitwise"]
    assert r["foreign_pointer"][0] == 3
    assert r["interleaved_bitwise"] and r["interleaved_differ"]


def test_simulate_fmu_repeatedly(fmus):
    r = driver(fmus["flight"], "simulate", n_calls=3)
    assert r["same"] and r["n"] == 101 and r["peak"] > 0


def test_many_instances(fmus):
    r = driver(fmus["flight"], "many_instances", n=25)
    assert r["all_equal"], r["equal"]


def test_guid_mismatch_is_refused(fmus):
    r = driver(fmus["flight"], "guid_mismatch")
    assert r["refused"]


# --------------------------------------------------------------------------
# no Python: the binary, the C host under env -i
# --------------------------------------------------------------------------

def _dynamic_symbols(so):
    out = subprocess.run(["objdump", "-T", str(so)], capture_output=True, text=True,
                         check=True).stdout
    defined, needed = [], []
    for line in out.splitlines():
        parts = line.split()
        if len(parts) < 4 or not re.fullmatch(r"[0-9a-f]{16}", parts[0]):
            continue
        name = parts[-1]
        (needed if "*UND*" in line else defined).append((name, line))
    return defined, needed


@pytest.mark.skipif(shutil.which("objdump") is None or shutil.which("ldd") is None,
                    reason="objdump/ldd not installed")
def test_binary_links_no_python(fmus, tmp_path):
    d = unzip(fmus["flight"], tmp_path / "u")
    so = d / "binaries" / "linux64" / f"{MODEL_ID}.so"
    ldd = subprocess.run(["ldd", str(so)], capture_output=True, text=True, check=True).stdout
    libs = [ln.split()[0] for ln in ldd.splitlines() if ln.strip()]
    assert not [x for x in libs if "python" in x.lower()], ldd
    allowed = ("linux-vdso", "libc.so", "libm.so", "ld-linux", "/lib64/ld-linux")
    assert all(any(a in x for a in allowed) for x in libs), libs
    defined, needed = _dynamic_symbols(so)
    assert not [n for n, _ in needed if n.startswith(("Py", "_Py"))]
    exported = sorted(n for n, _ in defined)
    assert exported and all(n.startswith("fmi2") for n in exported), exported
    versions = sorted({tuple(int(x) for x in m.group(1).split("."))
                       for _, line in needed for m in [re.search(r"GLIBC_([0-9.]+)", line)]
                       if m})
    newest = ".".join(map(str, versions[-1]))
    (fmus["dir"] / "glibc.txt").write_text(newest)
    print("newest GLIBC symbol version needed:", newest)
    # the baseline the export binds to (native_fmu._GLIBC_COMPAT_TEXT): glibc 2.17 at most
    assert versions[-1] <= (2, 17), newest


def test_c_host_without_python(fmus, host_exe, tmp_path):
    """The project's C host runs the FMU under env -i (no Python, no
    environment), twice in one process; its CSV equals fmpy's run."""
    d = unzip(fmus["flight"], tmp_path / "u")
    md = md_of(fmus["flight"])
    plan = _fill_d4(gust_only_plan(), fmus["flight"], change_at=250, factor=2.0)
    outs = ["outer.pylon_root.M_x", "outer.wing_section.M_x", "wing_root.M_x", "outer.cm.a_y",
            "outer.F_d4"]
    pf = tmp_path / "plan.txt"
    write_host_plan(pf, d / "binaries" / "linux64" / f"{MODEL_ID}.so", d, md, plan, outs,
                    tmp_path / "host", runs=2)
    r = subprocess.run(["env", "-i", str(host_exe), str(pf)], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    y1 = np.loadtxt(tmp_path / "host1.csv", delimiter=",")
    y2 = np.loadtxt(tmp_path / "host2.csv", delimiter=",")
    assert np.array_equal(y1, y2)
    t, y, names, _ = run_plan(fmus["flight"], plan, tmp_path, "fmpy")
    ref = y[:, [names.index(n) for n in outs]]
    assert np.array_equal(y1[:, 0], t)
    assert np.array_equal(y1[:, 1:], ref), np.max(np.abs(y1[:, 1:] - ref))


def test_resource_locations(fmus, host_exe, tmp_path):
    """fmuResourceLocation as hosts pass it: a percent-encoded file URI (a
    folder with a space and a non-ASCII letter), file:/, file://localhost/,
    a trailing slash, a plain path; and one that is refused with a message."""
    md = md_of(fmus["flight"])
    odd = (unzip(fmus["flight"], tmp_path / "dir with space \u00fc") / "resources").resolve()
    plain = unzip(fmus["flight"], tmp_path / "plain").resolve()
    lib = plain / "binaries" / "linux64" / f"{MODEL_ID}.so"
    plan = _fill_d4(gust_only_plan(n=5), fmus["flight"])
    # the plan reader splits on whitespace: no raw spaces in the locations
    cases = {"uri": odd.as_uri(), "file_one_slash": "file:" + str(odd).replace(" ", "%20"),
             "localhost": "file://localhost" + str(odd).replace(" ", "%20"),
             "trailing_slash": odd.as_uri() + "/", "plain_path": str(plain / "resources")}
    ref = None
    for tag, loc in cases.items():
        pf = tmp_path / f"plan_{tag}.txt"
        write_host_plan(pf, lib, plain, md, plan, ["wing_root.M_x"], tmp_path / f"loc_{tag}")
        text = pf.read_text().splitlines()
        text[1] = f"resources {loc}"
        pf.write_text("\n".join(text) + "\n")
        r = subprocess.run([str(host_exe), str(pf)], capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, (tag, loc, r.stderr)
        y = np.loadtxt(tmp_path / f"loc_{tag}1.csv", delimiter=",")
        ref = y if ref is None else ref
        assert np.array_equal(y, ref), tag
    for tag, loc, words in (("http", "http://example.com/resources", "not a file URI"),
                            ("host", "file://otherhost/resources", "only local files"),
                            ("missing", (tmp_path / "nowhere").as_uri(), "does not exist")):
        pf = tmp_path / f"plan_{tag}.txt"
        write_host_plan(pf, lib, plain, md, plan, ["wing_root.M_x"], tmp_path / f"loc_{tag}")
        text = pf.read_text().splitlines()
        text[1] = f"resources {loc}"
        pf.write_text("\n".join(text) + "\n")
        r = subprocess.run([str(host_exe), str(pf)], capture_output=True, text=True,
                           timeout=120)
        assert r.returncode != 0 and words in r.stderr, (tag, r.stderr)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc malloc interposition")
def test_nothing_allocated_per_step(fmus, tmp_path):
    """Heap allocations in the FMU while stepping (malloc interposed in the C
    host): none over uniform steps with a gust and a mount input set every
    step to its value; with the mount input changed once (a correction, then
    a re-discretisation at the new mount), a fixed number that does not grow
    with the number of steps."""
    d = unzip(fmus["flight"], tmp_path / "u")
    exe = tmp_path / "host_count"
    r = subprocess.run([CC, "-std=c99", "-O1", "-Wall", "-Wextra", "-Werror", "-DEPW_COUNT_ALLOC",
                        f"-I{d / 'sources'}", str(HOST), "-o", str(exe), "-ldl"],
                       capture_output=True, text=True)
    assert r.returncode == 0 and not r.stderr.strip(), r.stderr
    md = md_of(fmus["flight"])

    def allocations(n, change_at=None):
        plan = _fill_d4(gust_only_plan(n=n), fmus["flight"], change_at=change_at, factor=1.05)
        pf = tmp_path / f"plan{n}_{change_at}.txt"
        write_host_plan(pf, d / "binaries" / "linux64" / f"{MODEL_ID}.so", d, md, plan,
                        ["wing_root.M_x", "outer.F_d4"], tmp_path / "cnt", warmup=50)
        r = subprocess.run([str(exe), str(pf)], capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        m = re.search(r"allocations during steps \d+\.\.\d+: (-?\d+)", r.stdout)
        assert m, r.stdout
        return int(m.group(1))

    assert allocations(600) == 0
    with_change = allocations(600, change_at=300), allocations(1200, change_at=300)
    print("allocations after a mount change (600, 1200 steps):", with_change)
    assert with_change[0] == with_change[1], with_change


def test_sanitizers(fmus, tmp_path):
    """The C code (FMI layer and core, built from the FMU's sources/) under
    -fsanitize=address,undefined: a run with a gust, a mount change and the
    host's state and error paths, with no report."""
    d = unzip(fmus["flight"], tmp_path / "u")
    src = d / "sources"
    so = tmp_path / "asan" / f"{MODEL_ID}.so"
    so.parent.mkdir()
    san = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer",
           "-g", "-O1"]
    r = subprocess.run([CC, "-std=c99", "-Wall", "-Wextra", "-Werror", *san, "-shared", "-fPIC",
                        f"-I{src}", str(src / "epw_fmi2.c"), str(src / "epw_core.c"), "-o",
                        str(so), "-lm"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    exe = tmp_path / "host_asan"
    r = subprocess.run([CC, "-std=c99", "-Wall", "-Wextra", "-Werror", *san, f"-I{src}",
                        str(HOST), "-o", str(exe), "-ldl"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    md = md_of(fmus["flight"])
    plan = _fill_d4(gust_only_plan(n=300), fmus["flight"], change_at=150, factor=3.0)
    pf = tmp_path / "plan.txt"
    write_host_plan(pf, so, d, md, plan, ["wing_root.M_x", "outer.F_d4", "outer.cm.a_y"],
                    tmp_path / "asan", runs=2, selftest=1)
    env = dict(os.environ, ASAN_OPTIONS="detect_leaks=1:abort_on_error=0:exitcode=99",
               UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1:exitcode=98")
    r = subprocess.run([str(exe), str(pf)], capture_output=True, text=True, timeout=900,
                       env=env)
    if "LeakSanitizer has encountered a fatal error" in r.stderr:
        env["ASAN_OPTIONS"] = "detect_leaks=0:exitcode=99"      # no ptrace here
        r = subprocess.run([str(exe), str(pf)], capture_output=True, text=True, timeout=900,
                           env=env)
    assert r.returncode == 0, r.stderr[-4000:]
    assert "runtime error" not in r.stderr and "AddressSanitizer" not in r.stderr, r.stderr


# --------------------------------------------------------------------------
# sources/ alone
# --------------------------------------------------------------------------

def _readme_cc_line():
    text = (ROOT / "docs" / "fmu" / "native.md").read_text()
    m = re.search(r"^(cc -std=c99 [^\n]*sources/\*\.c[^\n]*)$", text, re.MULTILINE)
    assert m, "docs/fmu/native.md has no plain cc line for sources/"
    return m.group(1)


def _compare_binaries(fmus, tmp_path, unzipdir, tag):
    """Outputs of the FMU in unzipdir (re-zipped) against the shipped one."""
    rebuilt = tmp_path / f"{tag}.fmu"
    with zipfile.ZipFile(rebuilt, "w") as z:
        for f in sorted(Path(unzipdir).rglob("*")):
            if f.is_file():
                z.write(f, f.relative_to(unzipdir).as_posix())
    plan, (k1, _, _) = flight_plan()
    plan = _set_mount_changes(plan, fmus["flight"], [(k1, "outer.d_d4", 3.0)])
    _, ya, _, _ = run_plan(fmus["flight"], plan, tmp_path, f"{tag}_shipped")
    _, yb, _, _ = run_plan(rebuilt, plan, tmp_path, f"{tag}_rebuilt")
    rel, _ = rel_err(yb, ya)
    print(tag, "max rel. difference to the shipped binary:", float(rel.max()))
    assert rel.max() <= REL_TOL_REBUILD, float(rel.max())


def test_sources_compile_alone_with_the_readme_cc_line(fmus, tmp_path):
    line = _readme_cc_line()
    d = unzip(fmus["flight"], tmp_path / "u")
    only = tmp_path / "only"
    shutil.copytree(d / "sources", only / "sources")       # nothing but sources/
    r = subprocess.run(line + " -Werror", shell=True, cwd=only, capture_output=True, text=True)
    assert r.returncode == 0 and not r.stderr.strip(), (line, r.stderr)
    out = only / f"{MODEL_ID}.so"
    assert out.is_file(), line
    shutil.copy2(out, d / "binaries" / "linux64" / out.name)
    _compare_binaries(fmus, tmp_path, d, "cc_line")


@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake not installed")
def test_sources_compile_alone_with_fmpy_build_platform_binary(fmus, tmp_path):
    from fmpy.build import build_platform_binary
    d = unzip(fmus["flight"], tmp_path / "u")
    shutil.rmtree(d / "binaries")
    # libm at the end of the link line (fmpy's CMakeLists links no libraries)
    (tmp_path / "b").mkdir()
    build_platform_binary(d, build_dir=tmp_path / "b",
                          cmake_options={"CMAKE_C_STANDARD_LIBRARIES:STRING": "-lm"})
    assert (d / "binaries" / "linux64" / f"{MODEL_ID}.so").is_file()
    _compare_binaries(fmus, tmp_path, d, "cmake")


@pytest.mark.skipif(shutil.which("x86_64-w64-mingw32-gcc") is None, reason="no mingw-w64")
def test_win64_binary(fmus, tmp_path):
    d = unzip(fmus["flight"], tmp_path / "u")
    dll = d / "binaries" / "win64" / f"{MODEL_ID}.dll"
    data = dll.read_bytes()
    assert data[:2] == b"MZ"
    pe = int.from_bytes(data[0x3C:0x40], "little")
    assert data[pe:pe + 4] == b"PE\0\0" and int.from_bytes(data[pe + 4:pe + 6], "little") == 0x8664
    od = shutil.which("x86_64-w64-mingw32-objdump") or shutil.which("objdump")
    p = subprocess.run([od, "-p", str(dll)], capture_output=True, text=True).stdout
    dlls = sorted(set(re.findall(r"DLL Name: (\S+)", p)))
    assert dlls and not [x for x in dlls if "python" in x.lower()], dlls
    assert {x.lower() for x in dlls} <= {"kernel32.dll", "msvcrt.dll"}, dlls
    table = p.split("[Ordinal/Name Pointer] Table", 1)[1].split("\n\n", 1)[0]
    exports = re.findall(r"^\s*\[\s*\d+\]\s+(\S+)\s*$", table, re.MULTILINE)
    assert len(exports) >= 30 and all(e.startswith("fmi2") for e in exports), exports


@pytest.mark.skipif(shutil.which("x86_64-w64-mingw32-gcc") is None or shutil.which("wine") is None,
                    reason="needs mingw-w64 and Wine (apt-get install gcc-mingw-w64-x86-64 "
                           "wine64): the win64 binary is run under Wine")
def test_win64_binary_under_wine(fmus, host_exe, tmp_path):
    """The win64 DLL, loaded by tests/native_host.c cross-compiled for win64
    and run under Wine (twice in one process), gives the linux64 binary's CSV
    for the same plan (a gust and a mount change), bit for bit."""
    d = unzip(fmus["flight"], tmp_path / "u").resolve()
    md = md_of(fmus["flight"])
    exe = tmp_path / "native_host.exe"
    r = subprocess.run([shutil.which("x86_64-w64-mingw32-gcc"), "-std=c99", "-O1", "-Wall",
                        "-Wextra", "-Werror", f"-I{d / 'sources'}", str(HOST), "-o", str(exe)],
                       capture_output=True, text=True)
    assert r.returncode == 0 and not r.stderr.strip(), r.stderr
    plan = _fill_d4(gust_only_plan(n=200), fmus["flight"], change_at=100, factor=2.0)
    outs = ["outer.pylon_root.M_x", "outer.wing_section.M_x", "wing_root.M_x", "outer.cm.a_y",
            "outer.F_d4"]

    def win(q):      # Wine's Z: drive is the Unix root
        return "Z:" + str(q).replace("/", "\\")

    lin_plan, win_plan = tmp_path / "plan_linux.txt", tmp_path / "plan_win64.txt"
    write_host_plan(lin_plan, d / "binaries" / "linux64" / f"{MODEL_ID}.so", d, md, plan, outs,
                    tmp_path / "linux", runs=1)
    write_host_plan(win_plan, win(d / "binaries" / "win64" / f"{MODEL_ID}.dll"), d, md, plan,
                    outs, win(tmp_path / "win64_"), runs=2)
    text = win_plan.read_text().splitlines()
    text[1] = "resources file:///Z:" + str(d / "resources")
    win_plan.write_text("\n".join(text) + "\n")
    r = subprocess.run(["env", "-i", str(host_exe), str(lin_plan)], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path), "WINEDEBUG": "-all",
           "WINEPREFIX": str(tmp_path / "wine")}
    r = subprocess.run([shutil.which("wine"), str(exe), win(win_plan)], capture_output=True,
                       text=True, timeout=600, env=env)
    assert r.returncode == 0, (r.stdout[-2000:], r.stderr[-2000:])
    y = np.loadtxt(tmp_path / "linux1.csv", delimiter=",")
    w1 = np.loadtxt(tmp_path / "win64_1.csv", delimiter=",")
    w2 = np.loadtxt(tmp_path / "win64_2.csv", delimiter=",")
    assert y.shape == (201, 1 + len(outs)) and np.max(np.abs(y[:, 1:])) > 0   # t = 0 and 200 steps
    assert np.array_equal(w1, w2)
    assert np.array_equal(w1, y), np.max(np.abs(w1 - y))


# --------------------------------------------------------------------------
# the exporter
# --------------------------------------------------------------------------

@pytest.mark.parametrize("options, words", [
    (["--V", "-5"], ["--V", "-5"]),
    (["--V", "5"], ["--V", "10"]),
    (["--rho", "3"], ["--rho", "3"]),
    (["--fuel-fraction", "1.5"], ["--fuel-fraction", "1.5", "0 .. 1"]),
    (["--n-modes", "0"], ["--n-modes", "0"]),
    (["--outer-l-x1", "-1"], ["--outer-l-x1", "-1", ">= 0"]),
    (["--aircraft", "/nonexistent/aircraft.toml"], ["--aircraft", "nonexistent"]),
    # issue 22: the Mach limit names V, a and M; --altitude gives rho and a together
    (["--V", "300", "--altitude", "11000"], ["300", "295.069", "M = V / a_inf", "0.95"]),
    (["--V", "320", "--a-inf", "330"], ["320 / 330", "M = V / a_inf"]),
    (["--a-inf", "200"], ["a_inf", "200", "250"]),
    (["--altitude", "11000", "--rho", "0.3"], ["--altitude", "--rho"]),
    (["--altitude", "30000"], ["--altitude", "30000"]),
])
def test_exporter_refuses_bad_options(tmp_path, options, words):
    r = subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--native", "--dest",
                        str(tmp_path), *options], cwd=ROOT, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 2, r.stdout     # bad input: exit status 2
    for w in words:
        assert w in r.stderr, (w, r.stderr)
    assert not list(tmp_path.glob("*.fmu"))
