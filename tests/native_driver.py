"""Scenarios that run an FMU (the native one, or the Python one for
comparison) through fmpy in a process of their own.

Run by ``tests/test_native_fmu.py`` as ``python -I tests/native_driver.py FMU
SCENARIO ARGS_JSON`` from a temporary folder: the process has imported
neither the project nor ``fmu_src`` before it loads the FMU, and a crash is
a failed test, not a lost test run.  Each scenario prints a JSON result
after a marker line; bulky results go to an .npz file named in the args.

The ``Instance`` wrapper (statuses instead of exceptions, the messages kept)
is the one of ``tests/fmu_driver.py``, loaded from its file.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description

_spec = importlib.util.spec_from_file_location(
    "_epw_fmu_driver", Path(__file__).resolve().parent / "fmu_driver.py")
_fd = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_fd)
Instance = _fd.Instance
OK, WARNING, DISCARD, ERROR = _fd.OK, _fd.WARNING, _fd.DISCARD, _fd.ERROR


def _open(fmu):
    return extract(fmu), read_model_description(fmu)


def _outputs(md, names=None):
    return names or [v.name for v in md.modelVariables if v.causality == "output"]


def run(fmu, npz_in, npz_out, params=None, outputs=None, logging=False):
    """Step the FMU with the plan of ``npz_in``: ``h`` (n,) step sizes [s],
    ``names`` (k,) input names, ``values`` (n, k) the inputs set before each
    step (NaN: not set at that step).  Saves ``t`` (n+1,) and ``y`` (n+1, m)
    (the outputs at t0 and after each step) to ``npz_out``."""
    unzipdir, md = _open(fmu)
    plan = np.load(npz_in)
    h, names, values = plan["h"], [str(s) for s in plan["names"]], plan["values"]
    inst = Instance(fmu, unzipdir, md, logging=logging)
    st_init = inst.init(**(params or {}))
    outs = _outputs(md, outputs)
    vout = [inst.vr(n) for n in outs]
    vin = [inst.vr(n) for n in names]
    f = inst.fmu
    y = np.empty((len(h) + 1, len(outs)))
    t = np.empty(len(h) + 1)
    t[0] = inst.t
    y[0] = f.getReal(vout)
    statuses = []
    for k in range(len(h)):
        row = values[k]
        sel = [i for i in range(len(vin)) if not np.isnan(row[i])]
        if sel:
            f.setReal([vin[i] for i in sel], [float(row[i]) for i in sel])
        statuses.append(inst.step(float(h[k])))
        t[k + 1] = inst.t
        y[k + 1] = f.getReal(vout)
    f.terminate()
    inst.free()
    np.savez(npz_out, t=t, y=y, outputs=np.array(outs))
    bad = [(k, s) for k, s in enumerate(statuses) if s != OK]
    return {"init": st_init, "bad_steps": bad[:10], "n_bad": len(bad),
            "messages": [m for m in inst.messages if m[0] >= WARNING][:20],
            # information messages (status fmi2OK) of the steps, e.g. why one was slow
            "notes": [m[1] for m in inst.messages if m[0] == OK and "discretising" in m[1]][:20],
            # the native core leaving its modal form (a step's cost changes)
            "form_notes": [m[1] for m in inst.messages
                           if m[0] == OK and "steps in its dense form" in m[1]][:20]}


def _steps(inst, vin, u, h, n):
    f = inst.fmu
    out = []
    for k in range(n):
        f.setReal(vin, [float(u(inst.t))])
        st = inst.step(h)
        if st != OK:
            raise AssertionError(f"step {k} returned {st}: {inst.messages[-3:]}")
        out.append(f.getReal(inst._vout))
    return np.array(out)


def _gust(t):
    return float(5.0 * (1.0 - np.cos(2 * np.pi * min(t, 0.5) / 0.5))) if t < 0.5 else 0.0


def states(fmu, other_fmu=None, h=0.01, input_name="gust.w_y"):
    """FMU state: round trip, serialised into a fresh instance, refusals of
    corrupted bytes, a state of another FMU, interleaved instances."""
    unzipdir, md = _open(fmu)
    outs = _outputs(md)
    res = {}
    a = Instance(fmu, unzipdir, md)
    a.init()
    a._vout = [a.vr(n) for n in outs]
    vin = [a.vr(input_name)]
    _steps(a, vin, _gust, h, 30)
    # a mount input changed but not yet stepped: part of the state too
    mount = [a.vr("outer.d_d4")]
    d4 = a.fmu.getReal(mount)[0]
    a.fmu.setReal(mount, [d4 * 1.5])
    s = a.fmu.getFMUstate()
    t_s = a.t
    ya = _steps(a, vin, _gust, h, 40)
    st, _ = a.call("setFMUstate", s)
    res["set_status"] = st
    a.t = t_s
    yb = _steps(a, vin, _gust, h, 40)
    res["round_trip_bitwise"] = bool(np.array_equal(ya, yb))
    res["round_trip_maxdiff"] = float(np.max(np.abs(ya - yb)))
    blob = a.fmu.serializeFMUstate(s)
    res["state_bytes"] = len(blob)
    # into a fresh instance
    b = Instance(fmu, unzipdir, md)
    b.init()
    b._vout = a._vout
    s2 = b.fmu.deSerializeFMUstate(blob)
    st, _ = b.call("setFMUstate", s2)
    res["fresh_set_status"] = st
    b.t = t_s
    yc = _steps(b, vin, _gust, h, 40)
    res["fresh_bitwise"] = bool(np.array_equal(ya, yc))
    res["fresh_mount_input"] = b.fmu.getReal(mount)[0] == d4 * 1.5
    # refusals: each must be fmi2Error and leave the instance as it was
    refusals = {}
    rng = np.random.default_rng(7)
    cases = {"empty": b"", "truncated": blob[:-1], "half": blob[:len(blob) // 2],
             "random": bytes(rng.integers(0, 256, len(blob), dtype=np.uint8)),
             "pickle": b"\x80\x04\x95" + blob[3:], "longer": blob + b"\0"}
    for pos in (0, 9, 13, 40, 100, len(blob) // 2, len(blob) - 5, len(blob) - 1):
        bb = bytearray(blob)
        bb[pos] ^= 0x01
        cases[f"flip@{pos}"] = bytes(bb)
    if other_fmu:
        ou, omd = _open(other_fmu)
        o = Instance(other_fmu, ou, omd)
        o.init()
        cases["other_fmu"] = o.fmu.serializeFMUstate(o.fmu.getFMUstate())
        o.free()
    for name, data in cases.items():
        k = len(b.messages)
        st, _ = b.call("deSerializeFMUstate", data)
        refusals[name] = [st, b.messages[k][1] if len(b.messages) > k else ""]
    res["refusals"] = refusals
    # still usable and unchanged after the refusals: it continues as `a` does from s
    st, _ = b.call("setFMUstate", s2)
    b.t = t_s
    yd = _steps(b, vin, _gust, h, 40)
    res["after_refusals_bitwise"] = bool(np.array_equal(ya, yd))
    # a state of another instance
    k = len(b.messages)
    st, _ = b.call("setFMUstate", s)
    res["foreign_pointer"] = [st, b.messages[k][1] if len(b.messages) > k else ""]
    a.fmu.freeFMUstate(s)
    b.fmu.freeFMUstate(s2)
    a.free()
    b.free()
    # interleaved instances against each alone
    def alone(amp):
        i = Instance(fmu, unzipdir, md)
        i.init()
        i._vout = [i.vr(n) for n in outs]
        y = _steps(i, [i.vr(input_name)], lambda t: amp * _gust(t), h, 60)
        i.free()
        return y
    y1, y2 = alone(1.0), alone(-2.0)
    p = Instance(fmu, unzipdir, md)
    q = Instance(fmu, unzipdir, md)
    for i in (p, q):
        i.init()
        i._vout = [i.vr(n) for n in outs]
    yp, yq = [], []
    for k in range(60):
        yp.append(_steps(p, [p.vr(input_name)], _gust, h, 1)[0])
        yq.append(_steps(q, [q.vr(input_name)], lambda t: -2.0 * _gust(t), h, 1)[0])
    p.free()
    q.free()
    res["interleaved_bitwise"] = bool(np.array_equal(np.array(yp), y1)
                                      and np.array_equal(np.array(yq), y2))
    res["interleaved_differ"] = bool(not np.array_equal(y1, y2))
    return res


def bad_calls(fmu):
    """Status and message of each misuse (the table of docs/fmu/native.md)."""
    unzipdir, md = _open(fmu)
    out = {}
    i = Instance(fmu, unzipdir, md)

    def rec(name, st, k):
        out[name] = [st, i.messages[k][1] if len(i.messages) > k else ""]

    k = len(i.messages)
    rec("doStep_before_init", i.step(0.01), k)
    k = len(i.messages)
    rec("exit_before_enter", i.call("exitInitializationMode")[0], k)
    i.call("setupExperiment", startTime=0.0)
    i.call("enterInitializationMode")
    k = len(i.messages)
    rec("setupExperiment_in_init", i.call("setupExperiment", startTime=0.0)[0], k)
    V = i.fmu.getReal([i.vr("V")])[0]
    k = len(i.messages)
    rec("V_same_in_init", i.set(V=V), k)
    k = len(i.messages)
    rec("V_other_in_init", i.set(V=V + 20.0), k)
    k = len(i.messages)
    rec("n_modes_other", i.set(n_modes=7), k)
    k = len(i.messages)
    on = i.fmu.getBoolean([i.vr("on_ground")])[0]
    rec("on_ground_other", i.set(on_ground=not on), k)
    k = len(i.messages)
    rec("aircraft_other", i.set(aircraft="/tmp/other.toml"), k)
    st, _ = i.call("exitInitializationMode")
    out["exit_status"] = st
    k = len(i.messages)
    rec("V_after_init", i.set(V=V), k)
    k = len(i.messages)
    rec("set_output", i.set(wing_root__M_x=1.0), k)
    k = len(i.messages)
    rec("set_calculated", i.set(**{"modes[1]__f": 1.0}), k)
    k = len(i.messages)
    st, vals = i.call("getReal", [123456])
    rec("get_unknown_vr", st, k)
    k = len(i.messages)
    st, _ = i.call("getReal", [0xFFFFFFFF])
    rec("get_vr_2_32", st, k)
    k = len(i.messages)
    st, _ = i.call("getInteger", [i.vr("V")])
    rec("get_wrong_type", st, k)
    st, vals = i.call("getReal", [i.vr(f"modes[{j}].{w}") for j in range(1, 21)
                                  for w in ("f", "zeta")])
    out["modes"] = vals
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    phys = [n for n in inputs if n.startswith(("gust.", "runway."))]
    for name, value in ((phys[0], float("nan")), (phys[0], float("inf")), (phys[0], 1e6),
                        ("outer.b_d4", -1.0), ("outer.d_d2", float("nan")),
                        ("inner.H_p", 1e9)):
        keep = i.fmu.getReal([i.vr(name)])[0]
        i.fmu.setReal([i.vr(name)], [value])
        k = len(i.messages)
        rec(f"step_with_{name}={value!r}", i.step(0.01), k)
        i.fmu.setReal([i.vr(name)], [keep])
        rec(f"step_after_{name}", i.step(0.01), len(i.messages))
    k = len(i.messages)
    rec("h_zero", i.step(0.0), k)
    k = len(i.messages)
    rec("h_negative", i.step(-0.01), k)
    k = len(i.messages)
    rec("h_nan", i.step(float("nan")), k)
    k = len(i.messages)
    st, _ = i.call("fmi2DoStep", i.fmu.component, i.t + 1.0, 0.01, 1)
    rec("wrong_communication_point", st, k)
    i.t += 0.01
    k = len(i.messages)
    rec("debug_logging_unknown_category",
        i.call("setDebugLogging", True, ["logNoSuchThing"])[0], k)
    rec("debug_logging_known", i.call("setDebugLogging", True, ["logStatusError"])[0],
        len(i.messages))
    st, _ = i.call("terminate")
    out["terminate"] = st
    k = len(i.messages)
    rec("doStep_after_terminate", i.step(0.01), k)
    st, _ = i.call("reset")
    out["reset"] = st
    out["after_reset_init"] = i.init()
    rec("doStep_after_reset", i.step(0.01), len(i.messages))
    i.free()
    return out


def guid_mismatch(fmu):
    """Instantiating with another GUID is refused (NULL) with a message."""
    unzipdir, md = _open(fmu)
    from fmpy.fmi2 import FMU2Slave
    seen = []
    f = FMU2Slave(guid="{00000000-0000-0000-0000-000000000000}", unzipDirectory=unzipdir,
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="g")
    try:
        f.instantiate(loggingOn=True)
        return {"refused": False}
    except Exception as exc:          # fmpy raises when fmi2Instantiate returns NULL
        seen.append(str(exc))
    return {"refused": True, "exception": seen[0]}


def many_instances(fmu, n=25, steps=30, h=0.01, input_name="gust.w_y"):
    """n instances alive at once, stepped round robin with their own gust
    amplitudes, freed in a shuffled order; each against a run of its own."""
    unzipdir, md = _open(fmu)
    outs = _outputs(md)
    insts = []
    for i in range(n):
        x = Instance(fmu, unzipdir, md, logging=False)
        x.init()
        x._vout = [x.vr(nm) for nm in outs]
        insts.append(x)
    ys = [[] for _ in range(n)]
    for _ in range(steps):
        for i, x in enumerate(insts):
            ys[i].append(_steps(x, [x.vr(input_name)], lambda t, a=1.0 + 0.1 * i: a * _gust(t), h, 1)[0])
    for i in np.random.default_rng(3).permutation(n):
        insts[i].free()
    same = []
    for i in range(n):
        x = Instance(fmu, unzipdir, md, logging=False)
        x.init()
        x._vout = [x.vr(nm) for nm in outs]
        ref = _steps(x, [x.vr(input_name)], lambda t, a=1.0 + 0.1 * i: a * _gust(t), h, steps)
        x.free()
        same.append(bool(np.array_equal(np.array(ys[i]), ref)))
    return {"n": n, "all_equal": all(same), "equal": same}


def simulate(fmu, n_calls=3):
    """fmpy.simulate_fmu as users call it (it unpacks the FMU into a new folder
    each time), several times in one process, with a gust input."""
    from fmpy import simulate_fmu
    t = np.arange(0, 1.0001, 0.01)
    sig = np.zeros(len(t), dtype=[("time", float), ("gust.w_y", float)])
    sig["time"] = t
    sig["gust.w_y"] = [_gust(x) for x in t]
    runs = [simulate_fmu(fmu, stop_time=1.0, output_interval=0.01, input=sig,
                         output=["wing_root.M_x", "outer.F_d4"]) for _ in range(n_calls)]
    same = all(np.array_equal(r["wing_root.M_x"], runs[0]["wing_root.M_x"]) for r in runs)
    return {"same": bool(same), "n": len(runs[0]),
            "peak": float(np.max(np.abs(runs[0]["wing_root.M_x"])))}


def modes(fmu, params=None):
    """modes[k].f / .zeta after initialisation."""
    unzipdir, md = _open(fmu)
    i = Instance(fmu, unzipdir, md)
    st = i.init(**(params or {}))
    vals = i.fmu.getReal([i.vr(f"modes[{j}].{w}") for j in range(1, 21) for w in ("f", "zeta")])
    i.free()
    return {"init": st, "modes": vals}


def huge_state(fmu, value=1.7e308, steps=5, h=0.01):
    """A finite state too large for the outputs: a state's x set to
    ``value`` and both CRC-32s of the bytes recomputed (fmi2Instantiate's
    layout in epw_fmi2.c around epw_core.c's), deserialised and set.  The
    statuses, the raw fmi2GetReal status of every output (fmpy's getReal
    hides fmi2Warning) and how many outputs are not finite.  The case
    tests/fuzz_host.c found (seed 7, sequence 1131 of the taxi FMU): fmi2OK
    and -inf."""
    import ctypes
    import struct
    import zlib

    unzipdir, md = _open(fmu)
    i = Instance(fmu, unzipdir, md, logging=True)      # warnings are logged with logging on
    i.init()
    for _ in range(steps):
        i.step(h)
    f = i.fmu
    _, s = i.call("getFMUstate")
    _, blob = i.call("serializeFMUstate", s)
    b = bytearray(blob)
    n_phys, n_mount = struct.unpack_from("<II", b, 20)
    off = 104 + 8 * n_phys + 9 * n_mount
    (core_len,) = struct.unpack_from("<Q", b, off)
    core = off + 8
    (n_states,) = struct.unpack_from("<I", b, core + 80)
    for j in range(n_states):                                    # x: finite, huge
        struct.pack_into("<d", b, core + 160 + 8 * j, value)
    struct.pack_into("<I", b, core + core_len - 4, zlib.crc32(bytes(b[core:core + core_len - 4])))
    struct.pack_into("<I", b, len(b) - 4, zlib.crc32(bytes(b[:-4])))
    st_de, s2 = i.call("deSerializeFMUstate", bytes(b))
    st_set, _ = i.call("setFMUstate", s2) if s2 is not None else (ERROR, None)
    outs = [i.vr(n) for n in _outputs(md)]
    vr = (ctypes.c_uint * len(outs))(*outs)
    val = (ctypes.c_double * len(outs))()
    k = len(i.messages)
    try:
        st_get = int(f.fmi2GetReal(f.component, vr, len(outs), val))
    except Exception as exc:        # fmpy raises for fmi2Error and worse
        st_get = int(getattr(exc, "status", ERROR))
    n_bad = sum(1 for v in val if not np.isfinite(v))
    msgs = [m for _, m in i.since(k)]
    i.free()
    return {"deserialize": st_de, "set": st_set, "get": st_get, "n_not_finite": n_bad,
            "messages": msgs}


SCENARIOS = {f.__name__: f for f in (run, states, bad_calls, guid_mismatch, modes,
                                     many_instances, simulate, huge_state)}


if __name__ == "__main__":
    _fd.main(SCENARIOS)
