"""Scenarios of tests/test_native_fmi3.py, each run in a fresh ``python -I``
process (a crash is a failed test, the test process never loads an FMU).

    python -I tests/fmi3_driver.py SCENARIO ARGS.json OUT.json

Scenarios: ``simulate`` (fmpy.simulate_fmu with an input table; the outputs
into an .npz), ``state`` (FMU state round trips through fmpy's FMU3Slave),
``many`` (n instances in one process), ``bad_args`` (fmi3InstantiateCoSimulation
through ctypes with refused arguments: NULL and a message each).
"""

from __future__ import annotations

import ctypes
import json
import shutil
import sys
import tempfile

import numpy as np


def simulate(a):
    from fmpy import simulate_fmu
    d = np.load(a["npz_in"])
    names = [str(s) for s in d["names"]]
    sig = np.zeros(len(d["t"]), dtype=[("time", np.float64)] + [(n, np.float64) for n in names])
    sig["time"] = d["t"]
    for k, n in enumerate(names):
        sig[n] = d["values"][:, k]
    r = simulate_fmu(a["fmu"], stop_time=a["stop_time"], output_interval=a["h"], input=sig,
                     output=a["outputs"])
    np.savez(a["npz_out"], t=r["time"], y=np.column_stack([r[n] for n in a["outputs"]]))
    return {"n": len(r)}


class _Slave:
    """An initialised FMU3Slave of an unpacked FMU, with name lookups."""

    def __init__(self, unz, md, name="x"):
        from fmpy.fmi3 import FMU3Slave
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.out = [v.valueReference for v in md.modelVariables if v.causality == "output"]
        self.fmu = FMU3Slave(guid=md.instantiationToken, unzipDirectory=unz,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate()
        self.fmu.enterInitializationMode(startTime=0.0)
        self.fmu.exitInitializationMode()
        self.t = 0.0

    def steps(self, n, h=0.01, amp=1.0):
        ys = []
        for _ in range(n):
            g = amp * 5.0 * (1 - np.cos(2 * np.pi * min(self.t / 0.3, 1.0)))
            self.fmu.setFloat64([self.vr["gust.w_y"]], [g])
            self.fmu.doStep(self.t, h)
            self.t += h
            ys.append(self.fmu.getFloat64(self.out))
        return np.array(ys)


def _unpacked(fmu):
    from fmpy import extract, read_model_description
    return extract(fmu), read_model_description(fmu)


def state(a):
    unz, md = _unpacked(a["fmu"])
    s = _Slave(unz, md)
    s.steps(20)
    st = s.fmu.getFMUState()
    t0 = s.t
    y1 = s.steps(30)
    s.fmu.setFMUState(st)
    s.t = t0
    y2 = s.steps(30)
    blob = s.fmu.serializeFMUState(st)
    st2 = s.fmu.deserializeFMUState(blob)
    s.fmu.setFMUState(st2)
    s.t = t0
    y3 = s.steps(30)
    # into a fresh instance of the same FMU
    f = _Slave(unz, md, "fresh")
    st3 = f.fmu.deserializeFMUState(blob)
    f.fmu.setFMUState(st3)
    f.t = t0
    y4 = f.steps(30)
    res = {"same_set": y1.tobytes() == y2.tobytes(), "same_deser": y1.tobytes() == y3.tobytes(),
           "same_fresh": y1.tobytes() == y4.tobytes(), "nbytes": len(blob),
           "peak": float(np.max(np.abs(y1))), "magic": blob[:8].decode("latin-1")}
    for x, sts in ((s, (st, st2)), (f, (st3,))):
        for q in sts:
            x.fmu.freeFMUState(q)
        x.fmu.terminate()
        x.fmu.freeInstance()
    shutil.rmtree(unz, ignore_errors=True)
    return res


def many(a):
    unz, md = _unpacked(a["fmu"])
    n = a["n"]
    xs = [_Slave(unz, md, f"i{k}") for k in range(n)]
    ys = [[] for _ in range(n)]
    for _ in range(30):                     # interleaved: one step of each in turn
        for k, x in enumerate(xs):
            ys[k].append(x.steps(1, amp=1.0 + 0.1 * k)[0])
    equal = []
    for k in range(n):
        ref = _Slave(unz, md, f"ref{k}")
        r = ref.steps(30, amp=1.0 + 0.1 * k)
        equal.append(np.array(ys[k]).tobytes() == r.tobytes())
        ref.fmu.terminate()
        ref.fmu.freeInstance()
    distinct = len({np.array(y).tobytes() for y in ys})
    for x in xs:
        x.fmu.terminate()
        x.fmu.freeInstance()
    shutil.rmtree(unz, ignore_errors=True)
    return {"equal": equal, "distinct": distinct}


LOG = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p)


def bad_args(a):
    unz, md = _unpacked(a["fmu"])
    import os
    lib = ctypes.CDLL(os.path.join(unz, "binaries", "x86_64-linux",
                                   md.coSimulation.modelIdentifier + ".so"))
    f = lib.fmi3InstantiateCoSimulation
    f.restype = ctypes.c_void_p
    f.argtypes = [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_bool,
                  ctypes.c_bool, ctypes.c_bool, ctypes.c_bool, ctypes.c_void_p, ctypes.c_size_t,
                  ctypes.c_void_p, LOG, ctypes.c_void_p]
    lib.fmi3FreeInstance.argtypes = [ctypes.c_void_p]
    msgs = []
    logger = LOG(lambda env, st, cat, msg: msgs.append((st, cat.decode(), msg.decode())))
    res_dir = os.path.join(unz, "resources")
    tok = md.instantiationToken
    empty = tempfile.mkdtemp()
    cases = {
        "ok": ("x", tok, res_dir, False),
        "name_null": (None, tok, res_dir, False),
        "name_blank": ("  ", tok, res_dir, False),
        "name_bad_utf8": (b"\xff\xfe", tok, res_dir, False),
        "token_wrong": ("x", "{00000000-0000-0000-0000-000000000000}", res_dir, False),
        "token_null": ("x", None, res_dir, False),
        "path_null": ("x", tok, None, False),
        "path_missing": ("x", tok, res_dir + "-missing", False),
        "path_no_model": ("x", tok, empty, False),
        "path_uri": ("x", tok, "file://" + res_dir, False),
        "event_mode": ("x", tok, res_dir, True),
    }
    out = {}
    for key, (name, token, path, ev) in cases.items():
        msgs.clear()
        enc = (lambda s: s if s is None or isinstance(s, bytes) else s.encode())
        inst = f(enc(name), enc(token), enc(path), False, False, ev, False, None, 0, None,
                 logger, None)
        out[key] = {"null": not inst, "messages": list(msgs)}
        if inst:
            lib.fmi3FreeInstance(inst)
    # the refusals of a live instance: other types, events, ME functions
    inst = f(b"x", tok.encode(), res_dir.encode(), False, False, False, False, None, 0, None,
             logger, None)
    checks = {}
    vr = (ctypes.c_uint32 * 1)(0)
    buf = (ctypes.c_float * 1)()
    msgs.clear()
    checks["GetFloat32"] = (lib.fmi3GetFloat32(ctypes.c_void_p(inst), vr, ctypes.c_size_t(1),
                                               buf, ctypes.c_size_t(1)), list(msgs))
    for fn in ("fmi3EnterEventMode", "fmi3EnterConfigurationMode", "fmi3EnterContinuousTimeMode",
               "fmi3EvaluateDiscreteStates"):
        msgs.clear()
        checks[fn] = (getattr(lib, fn)(ctypes.c_void_p(inst)), list(msgs))
    msgs.clear()
    nd = ctypes.c_size_t()
    checks["fmi3GetNumberOfContinuousStates"] = (lib.fmi3GetNumberOfContinuousStates(
        ctypes.c_void_p(inst), ctypes.byref(nd)), list(msgs))
    lib.fmi3FreeInstance(inst)
    out["refusals"] = checks
    shutil.rmtree(unz, ignore_errors=True)
    shutil.rmtree(empty, ignore_errors=True)
    return out


if __name__ == "__main__":
    scenario, args_file, out_file = sys.argv[1:4]
    with open(args_file) as fh:
        args = json.load(fh)
    res = {"simulate": simulate, "state": state, "many": many, "bad_args": bad_args}[scenario](args)
    with open(out_file, "w") as fh:
        json.dump(res, fh)
