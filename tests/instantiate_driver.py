"""The FMU state at every point of the life cycle, for either FMU (the
Python one or the native one), in a process of its own.

Run by ``tests/test_instantiate.py`` through ``tests/fmu_host.run_scenario``
as ``python -I tests/instantiate_driver.py FMU SCENARIO ARGS_JSON`` from a
temporary folder (a crash is a failed test, not a lost test run).  The
``Instance`` wrapper (statuses instead of exceptions, the messages kept) is
the one of ``tests/fmu_driver.py``, loaded from its file.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

from fmpy import extract, read_model_description

_spec = importlib.util.spec_from_file_location(
    "_epw_fmu_driver", Path(__file__).resolve().parent / "fmu_driver.py")
_fd = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_fd)
Instance = _fd.Instance

POINTS = ("instantiated", "initialisation", "stepped")
H = 0.02
# the gust reaches the wing some 0.35 s after the nose: enough steps to see it
N_BEFORE, N_AFTER = 25, 30
OUTPUTS = ("wing_root.M_x", "outer.pylon_root.M_x")


def _to(inst, point):
    """From instantiation to ``point``."""
    if point == "instantiated":
        return
    inst.call("setupExperiment", startTime=0.0)
    inst.call("enterInitializationMode")
    if point == "initialisation":
        return
    inst.call("exitInitializationMode")
    for k in range(N_BEFORE):
        inst.set(gust__w_y=0.5 * (k % 4))
        inst.step(H)


def _finish(inst, point, n=N_AFTER):
    """From ``point`` on: the rest of the initialisation, then ``n`` steps;
    the statuses and the outputs after each step."""
    statuses = []
    if point == "instantiated":
        statuses.append(inst.call("setupExperiment", startTime=0.0)[0])
        statuses.append(inst.call("enterInitializationMode")[0])
    if point in ("instantiated", "initialisation"):
        statuses.append(inst.call("exitInitializationMode")[0])
    y = []
    for k in range(n):
        statuses.append(inst.set(gust__w_y=float(k % 3) - 1.0))
        statuses.append(inst.step(H))
        st, vals = inst.get(*OUTPUTS)
        statuses.append(st)
        y.append(list(vals) if vals is not None else None)
    return statuses, y


def life_cycle_states(fmu):
    """For each point (right after instantiation, after
    enterInitializationMode, after a few steps): get the state, serialise it,
    run on; set the state, run on again; a fresh instance deserialises and
    sets it, runs on.  The statuses of every call and the three runs."""
    unzipdir, md = extract(fmu), read_model_description(fmu)
    out = {}
    for point in POINTS:
        a = Instance(fmu, unzipdir, md, logging=False)
        _to(a, point)
        t_saved = a.t
        st_get, s = a.call("getFMUstate")
        st_ser, blob = a.call("serializeFMUstate", s)
        blob = bytes(blob) if blob is not None else b""
        st1, y1 = _finish(a, point)
        st_set, _ = a.call("setFMUstate", s)
        a.t = t_saved
        st2, y2 = _finish(a, point)
        b = Instance(fmu, unzipdir, md, logging=False)
        st_de, s_b = b.call("deSerializeFMUstate", blob)
        st_set_b, _ = b.call("setFMUstate", s_b)
        b.t = t_saved
        st3, y3 = _finish(b, point)
        st_free = [a.call("freeFMUstate", s)[0], b.call("freeFMUstate", s_b)[0]]
        out[point] = {"get": st_get, "serialize": st_ser, "bytes": len(blob), "set": st_set,
                      "deserialize": st_de, "set_b": st_set_b, "free": st_free,
                      "statuses": [max(st1), max(st2), max(st3)], "y1": y1, "y2": y2, "y3": y3,
                      "errors": [m for m in a.messages + b.messages if m[0] >= _fd.WARNING]}
        a.free()
        b.free()
    return out


def calculated_in_initialisation(fmu, n=3):
    """The calculated parameters (modes[k].f / .zeta) read in initialization
    mode, as FMI 2.0 allows, and after exitInitializationMode: the statuses,
    the values and the messages.  The Python FMU gave fmi2Error ("float()
    argument must be ... not 'NoneType'") before the model was built (found
    by tests/fuzz_host.c, seed 1, sequence 4)."""
    unzipdir, md = extract(fmu), read_model_description(fmu)
    names = [f"modes[{k}].{w}" for k in range(1, n + 1) for w in ("f", "zeta")]
    a = Instance(fmu, unzipdir, md, logging=False)
    a.call("setupExperiment", startTime=0.0)
    a.call("enterInitializationMode")
    st_init, v_init = a.get(*names)
    st_exit, _ = a.call("exitInitializationMode")
    st_run, v_run = a.get(*names)
    out = {"init": st_init, "exit": st_exit, "run": st_run,
           "values_init": list(v_init) if v_init is not None else None,
           "values_run": list(v_run) if v_run is not None else None,
           "errors": [m for m in a.messages if m[0] >= _fd.ERROR]}
    a.free()
    return out


def state_after_mount_change(fmu, factor=3.0, n=10):
    """A state saved after a mount input changed mid-run (the model was built
    at another mount), set after a reset and a new initialisation (at the
    start mount), and deserialised into a fresh
    instance: the statuses and the runs from it (each must continue as the
    original).  The Python FMU refused it ("saved with another model": it
    rebuilt the model for the mount inputs as they were when it was saved,
    not the mount it was built with; found by tests/fuzz_host.c, seed 21,
    sequence 14)."""
    unzipdir, md = extract(fmu), read_model_description(fmu)
    start = float(md.modelVariables[[v.name for v in md.modelVariables].index(
        "outer.d_d4")].start)
    a = Instance(fmu, unzipdir, md, logging=False)
    a.init(outer__d_d4=start * 2.0)                  # built at a mount of its own
    for k in range(n):
        a.set(gust__w_y=0.5 * (k % 4))
        a.step(H)
    a.set(outer__d_d4=start * factor)
    for k in range(n):
        a.step(H)
    t_saved = a.t
    st_get, s = a.call("getFMUstate")
    st_ser, blob = a.call("serializeFMUstate", s)
    blob = bytes(blob) if blob is not None else b""
    _, y1 = _finish(a, "stepped", n)
    st_reset, _ = a.call("reset")
    st_init = a.init()
    st_set, _ = a.call("setFMUstate", s)
    a.t = t_saved
    st2, y2 = _finish(a, "stepped", n)
    b = Instance(fmu, unzipdir, md, logging=False)
    st_de, s_b = b.call("deSerializeFMUstate", blob)
    st_set_b, _ = b.call("setFMUstate", s_b)
    b.t = t_saved
    st3, y3 = _finish(b, "stepped", n)
    out = {"get": st_get, "serialize": st_ser, "reset": st_reset, "init": st_init,
           "set": st_set, "deserialize": st_de, "set_b": st_set_b,
           "statuses": [max(st2), max(st3)], "y1": y1, "y2": y2, "y3": y3,
           "errors": [m for m in a.messages + b.messages if m[0] >= _fd.ERROR]}
    a.free()
    b.free()
    return out


SCENARIOS = {f.__name__: f for f in (life_cycle_states, calculated_in_initialisation,
                                     state_after_mount_change)}


if __name__ == "__main__":
    _fd.main(SCENARIOS)
