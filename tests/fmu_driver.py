"""Scenarios that run the built FMU as a host does, in a process of their own.

Run by ``tests/fmu_host.py`` as ``python -I tests/fmu_driver.py FMU SCENARIO
ARGS_JSON`` from a temporary folder: the process has not imported the
project (``-I``: no script folder, no PYTHONPATH on ``sys.path``), so the FMU
runs the package shipped inside it, and a crash is a failed test rather than
a lost test run.  Each scenario returns a JSON-able result, printed after a
marker line.
"""

from __future__ import annotations

import ctypes
import json
import math
import os
import sys
import time

import numpy as np
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

MARK = "@@EPW-RESULT@@"
OK, WARNING, DISCARD, ERROR, FATAL = 0, 1, 2, 3, 4

_libc = ctypes.CDLL(None)
_calloc = _libc.calloc
_calloc.restype, _calloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t, ctypes.c_size_t]
_free = _libc.free
_free.argtypes = [ctypes.c_void_p]


_LOGGER6 = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                            ctypes.c_char_p, ctypes.c_void_p)
# fmpy's FMU2Slave methods that return the FMI status of the call
_STATUS_RETURNING = {"enterInitializationMode", "exitInitializationMode", "fmi2DoStep",
                     "terminate", "reset"}


class Instance:
    """One FMU instance through fmpy's FMU2Slave; every call returns its FMI
    status instead of raising, messages are kept."""

    count = 0

    def __init__(self, fmu, unzipdir, md, logging=True):
        Instance.count += 1
        self.md = md
        self.vars = {v.name: v for v in md.modelVariables}
        self.messages = []
        self._cb = fmi2CallbackFunctions()
        # a logger of this instance's own (fmpy's proxy keeps one global Python
        # logger for all instances): the FMU's guard calls it as
        # logger(env, name, status, category, "%s", text), and on x86-64 the
        # sixth argument of a variadic call is read like a fixed one
        self._logger = _LOGGER6(self._log)
        self._cb.logger = ctypes.cast(self._logger, fmi2CallbackLoggerTYPE)
        self._cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(_calloc)
        self._cb.freeMemory = fmi2CallbackFreeMemoryTYPE(_free)
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                             modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName=f"epw{Instance.count}")
        self.fmu.instantiate(loggingOn=logging, callbacks=self._cb)
        self.t = 0.0

    def _log(self, env, name, status, category, message, arg):
        # the sixth argument is read only when the format says there is one
        text = ctypes.string_at(arg) if message == b"%s" and arg else message
        self.messages.append((int(status), (text or b"").decode("utf-8", "replace")))

    def call(self, name, *args, **kw):
        """(status, result) of an fmpy FMU2Slave method; where the method
        returns the FMI status itself (warnings), that is the status."""
        try:
            res = getattr(self.fmu, name)(*args, **kw)
        except FMICallException as exc:
            return int(getattr(exc, "status", ERROR)), None
        status = int(res) if isinstance(res, int) and name in _STATUS_RETURNING else OK
        return status, res

    def vr(self, name):
        return self.vars[name].valueReference

    def set(self, **values):
        """Status of setting each name (``__`` stands for ``.``)."""
        worst = OK
        for name, v in values.items():
            var = self.vars[name.replace("__", ".")]
            meth = {"Real": ("setReal", float), "Integer": ("setInteger", int),
                    "Boolean": ("setBoolean", bool), "String": ("setString", str)}[var.type]
            st, _ = self.call(meth[0], [var.valueReference], [meth[1](v)])
            worst = max(worst, st)
        return worst

    def get(self, *names):
        vrs = [self.vr(n) for n in names]
        st, vals = self.call("getReal", vrs)
        return st, vals

    def init(self, t0=0.0, **params):
        self.call("setupExperiment", startTime=t0)
        self.call("enterInitializationMode")
        s1 = self.set(**params)
        s2, _ = self.call("exitInitializationMode")
        self.t = t0
        return max(s1, s2)

    def step(self, h):
        st, _ = self.call("fmi2DoStep", self.fmu.component, self.t, h, 1)
        if st <= WARNING:
            self.t += h
        return st

    def free(self):
        self.fmu.freeInstance()

    def since(self, k):
        return self.messages[k:]


def _open(fmu):
    unzipdir = extract(fmu)
    md = read_model_description(fmu)
    return unzipdir, md


def gust(t, amplitude=5.0, length=0.5):
    return np.where(t < length, amplitude * (1 - np.cos(2 * np.pi * t / length)), 0.0)


# --------------------------------------------------------------------------
# scenarios
# --------------------------------------------------------------------------

def simulate_repeatedly(fmu, n=5, outputs=("wing_root.M_x", "outer.pylon_root.M_x")):
    """n simulate_fmu calls (fmpy unpacks each into a new folder and deletes
    it); the shipped package is the one that runs."""
    res = []
    t = np.arange(0.0, 0.5 + 1e-9, 0.01)
    sig = np.zeros(len(t), dtype=[("time", float), ("gust.w_y", float)])
    sig["time"], sig["gust.w_y"] = t, gust(t)
    for _ in range(n):
        r = simulate_fmu(fmu, stop_time=0.5, output_interval=0.01, input=sig,
                         output=list(outputs))
        res.append({k: r[k].tolist() for k in outputs})
    # the private copies of the model package the FMU loaded, and where from
    private = {k: getattr(m, "__file__", None) for k, m in sys.modules.items()
               if k.startswith("_epw_mmae_fmu_") and "." not in k}
    return {"runs": res, "private": private,
            "epw_mmae_imported": "epw_mmae" in sys.modules,
            "slave_module_cached": "EnginePylonWing" in sys.modules,
            "pythonfmu_cached": "pythonfmu" in sys.modules,
            "sys_path_has_resources": any(p.rstrip("/").endswith("resources") for p in sys.path)}


def where_the_package_is(fmu):
    """Instantiate from a kept extraction and report the package's file."""
    unzipdir, md = _open(fmu)
    inst = Instance(fmu, unzipdir, md)
    st = inst.init()
    private = [getattr(m, "__file__", "") for k, m in sys.modules.items()
               if k.startswith("_epw_mmae_fmu_") and "." not in k]
    inst.free()
    return {"status": st, "unzipdir": os.path.realpath(unzipdir), "files": private,
            "epw_mmae_imported": "epw_mmae" in sys.modules}


def run_inputs(fmu, inputs, h, n, params=None, outputs=None, logging=True):
    """Step with a table of inputs: inputs = {name: [value per step]} (values
    held over each step); outputs read at every communication point."""
    unzipdir, md = _open(fmu)
    inst = Instance(fmu, unzipdir, md, logging=logging)
    st0 = inst.init(**(params or {}))
    outputs = outputs or [v.name for v in md.modelVariables if v.causality == "output"]
    ys, statuses = [], []
    for k in range(n + 1):
        vals = {name: seq[min(k, len(seq) - 1)] for name, seq in inputs.items()}
        inst.set(**{n_.replace(".", "__"): v for n_, v in vals.items()})
        _st, y = inst.get(*outputs)
        ys.append(y)
        if k < n:
            statuses.append(inst.step(h))
    inst.free()
    return {"init": st0, "outputs": outputs, "y": ys, "steps": statuses,
            "messages": inst.messages}


def state_refusals(fmu, tmpdir):
    """A pickle payload, truncated, random, flipped-byte and NaN-carrying
    states: each refused with fmi2Error; the instance steps on correctly."""
    import pickle
    import struct
    import zlib
    unzipdir, md = _open(fmu)
    a = Instance(fmu, unzipdir, md)
    a.init()
    for _ in range(10):
        a.set(gust__w_y=3.0)
        a.step(0.01)
    st, s = a.call("getFMUstate")
    st2, blob = a.call("serializeFMUstate", s)
    good = bytes(blob)
    out = {"get": st, "serialize": st2, "size": len(good)}
    marker = os.path.join(tmpdir, "pwned")

    class Payload:
        def __reduce__(self):
            return (open, (marker, "w"))

    bad = {
        "pickle": pickle.dumps(Payload()),
        "empty": b"",
        "truncated": good[: len(good) // 2],
        "random": bytes(np.random.default_rng(0).integers(0, 256, len(good), dtype=np.uint8)),
        "flipped": good[:100] + bytes([good[100] ^ 0x40]) + good[101:],
    }
    # a well-formed blob (correct checksum) whose state holds a NaN
    head = struct.Struct("<8sIIIQ")
    magic, ver, njs, narr, total = head.unpack_from(good, 0)
    meta = json.loads(good[head.size:head.size + njs])
    meta["state"]["t0"] = {"$float": "nan"}
    js = json.dumps(meta, separators=(",", ":")).encode()
    body = good[head.size + njs:len(good) - 4]
    blob2 = head.pack(magic, ver, len(js), narr, head.size + len(js) + len(body) + 4) + js + body
    bad["nan_in_state"] = blob2 + struct.pack("<I", zlib.crc32(blob2) & 0xFFFFFFFF)
    # NaN inside the stepper's arrays, checksum valid
    arr = np.frombuffer(body, dtype="<f8").copy()
    arr[len(arr) // 3] = np.nan
    body2 = arr.tobytes()
    blob3 = head.pack(magic, ver, njs, narr, total) + good[head.size:head.size + njs] + body2
    bad["nan_in_arrays"] = blob3 + struct.pack("<I", zlib.crc32(blob3) & 0xFFFFFFFF)
    results = {}
    for k, b in bad.items():
        n = len(a.messages)
        st, s_bad = a.call("deSerializeFMUstate", b)
        msgs = [m for _, m in a.since(n)]
        results[k] = {"status": st, "messages": msgs}
        if st <= WARNING and s_bad is not None:
            st_set, _ = a.call("setFMUstate", s_bad)
            results[k]["set"] = st_set
            results[k]["messages"] = [m for _, m in a.since(n)]
    out["refused"] = results
    out["marker_exists"] = os.path.exists(marker)
    # the instance still steps correctly: from the saved state, against a
    # second run from the same state
    a.call("setFMUstate", s)
    y1 = []
    for _ in range(20):
        a.set(gust__w_y=1.0)
        out.setdefault("after", []).append(a.step(0.01))
        y1.append(a.get("wing_root.M_x")[1][0])
    a.call("setFMUstate", s)
    y2 = []
    for _ in range(20):
        a.set(gust__w_y=1.0)
        a.step(0.01)
        y2.append(a.get("wing_root.M_x")[1][0])
    out["replay_equal"] = y1 == y2
    out["finite"] = all(math.isfinite(v) for v in y1)
    a.free()
    return out


def bad_calls(fmu, n=100):
    """n bad value references of each kind and n bad state blobs in a row."""
    unzipdir, md = _open(fmu)
    a = Instance(fmu, unzipdir, md)
    a.init()
    nvars = len(md.modelVariables)
    kinds = {
        "get_out_of_range": lambda: a.call("getReal", [nvars + 7]),
        "get_2_31": lambda: a.call("getReal", [2 ** 31 + 5]),
        "get_wrong_type": lambda: a.call("getInteger", [a.vr("wing_root.M_x")]),
        "set_out_of_range": lambda: a.call("setReal", [nvars + 1], [1.0]),
        "set_output": lambda: a.call("setReal", [a.vr("wing_root.M_x")], [1.0]),
        "set_wrong_type": lambda: a.call("setBoolean", [a.vr("gust.w_y")], [True]),
        "bad_state": lambda: a.call("deSerializeFMUstate", b"\x00garbage" * 8),
    }
    out = {}
    for k, f in kinds.items():
        sts = [f()[0] for _ in range(n)]
        out[k] = sts
    out["last_messages"] = [m for _, m in a.messages[-7:]]
    a.set(gust__w_y=2.0)
    out["step_after"] = a.step(0.01)
    out["value_after"] = a.get("wing_root.M_x")
    a.free()
    return out


def huge_then_good(fmu):
    """Huge inputs (discarded), then good ones: equal to a clean run."""
    unzipdir, md = _open(fmu)
    a = Instance(fmu, unzipdir, md)
    b = Instance(fmu, unzipdir, md)
    a.init()
    b.init()
    out = {"huge": {}}
    for _ in range(5):
        a.set(gust__w_y=2.0)
        b.set(gust__w_y=2.0)
        a.step(0.01)
        b.step(0.01)
    trials = [("gust.w_y", 1e308), ("gust.w_y", float("nan")), ("gust.w_y", -1e4),
              ("outer.b_d4", 1e50), ("outer.d_d2", 1e300), ("inner.b_d1", -1.0),
              ("outer.H_p", float("inf"))]
    for name, v in trials:
        start = {n: a.get(n)[1][0] for n in ("outer.b_d4", "outer.d_d2", "inner.b_d1",
                                              "outer.H_p")}
        n0 = len(a.messages)
        a.set(**{name.replace(".", "__"): v})
        st = a.step(0.01)
        out["huge"][f"{name}={v!r}"] = {"status": st, "messages": [m for _, m in a.since(n0)]}
        # back to the good value
        if name == "gust.w_y":
            a.set(gust__w_y=2.0)
        else:
            a.set(**{name.replace(".", "__"): start[name]})
    ya, yb = [], []
    for _ in range(30):
        a.set(gust__w_y=2.0)
        b.set(gust__w_y=2.0)
        a.step(0.01)
        b.step(0.01)
        ya.append(a.get("wing_root.M_x", "outer.cm.a_y")[1])
        yb.append(b.get("wing_root.M_x", "outer.cm.a_y")[1])
    out["ya"], out["yb"] = ya, yb
    a.free()
    b.free()
    return out


def aircraft_files(fmu, paths):
    """exitInitializationMode with ``aircraft`` set to each path: status,
    messages and seconds."""
    unzipdir, md = _open(fmu)
    out = {}
    for p in paths:
        a = Instance(fmu, unzipdir, md)
        t = time.perf_counter()
        st = a.init(aircraft=p)
        out[p] = {"status": st, "seconds": time.perf_counter() - t,
                  "messages": [m for _, m in a.messages],
                  "step": a.step(0.01)}
        a.free()
    return out


def many_instances(fmu, n=20):
    """n instances created, stepped and freed."""
    unzipdir, md = _open(fmu)
    insts = [Instance(fmu, unzipdir, md, logging=False) for _ in range(n)]
    sts = []
    for i, a in enumerate(insts):
        sts.append(a.init())
        for _ in range(3):
            a.set(gust__w_y=0.1 * i)
            sts.append(a.step(0.01))
    vals = [a.get("wing_root.M_x")[1][0] for a in insts]
    for a in insts:
        a.free()
    return {"statuses": sts, "values": vals}


def parameters_after_init(fmu):
    """A fixed parameter set after initialisation is refused; the run and a
    state restore keep the value the instance was initialised with."""
    unzipdir, md = _open(fmu)
    a = Instance(fmu, unzipdir, md)
    a.init(V=100.0)
    _st, s = a.call("getFMUstate")
    n0 = len(a.messages)
    status = a.set(V=150.0)
    msgs = [m for _, m in a.since(n0)]
    v_after = a.call("getReal", [a.vr("V")])[1][0]
    ys = []
    for _ in range(10):
        a.set(gust__w_y=3.0)
        a.step(0.01)
        ys.append(a.get("wing_root.M_x")[1][0])
    a.call("setFMUstate", s)
    ys2 = []
    for _ in range(10):
        a.set(gust__w_y=3.0)
        a.step(0.01)
        ys2.append(a.get("wing_root.M_x")[1][0])
    a.free()
    return {"status": status, "messages": msgs, "V": v_after, "ys": ys, "ys2": ys2}


def state_workflows(fmu):
    """get/run/set/run identical; serialised state into a fresh instance;
    two instances independent; reset starts over."""
    unzipdir, md = _open(fmu)
    a = Instance(fmu, unzipdir, md)
    a.init()
    for k in range(15):
        a.set(gust__w_y=float(np.sin(k)))
        a.step(0.01)
    st, s = a.call("getFMUstate")
    _, blob = a.call("serializeFMUstate", s)
    blob = bytes(blob)

    def run(inst, n=25):
        out = []
        for k in range(n):
            inst.set(gust__w_y=float(np.cos(k)), outer__d_d4=2.8e5 * (1 + 0.1 * k))
            inst.step(0.01)
            out.append(inst.get("wing_root.M_x", "outer.q_d4", "outer.F_d4")[1])
        return out
    y1 = run(a)
    a.call("setFMUstate", s)
    y2 = run(a)
    b = Instance(fmu, unzipdir, md)
    b.init()
    st_de, s_b = b.call("deSerializeFMUstate", blob)
    st_set, _ = b.call("setFMUstate", s_b)
    y3 = run(b)
    # independence: a third instance stepping interleaved with the others
    c = Instance(fmu, unzipdir, md)
    c.init()
    yc_alone = []
    d = Instance(fmu, unzipdir, md)
    d.init()
    for k in range(10):
        c.set(gust__w_y=1.0)
        d.set(gust__w_y=-3.0)
        c.step(0.01)
        d.step(0.01)
        yc_alone.append(c.get("wing_root.M_x")[1][0])
    st_reset, _ = c.call("reset")
    c.init()
    yc_reset = []
    for k in range(10):
        c.set(gust__w_y=1.0)
        c.step(0.01)
        yc_reset.append(c.get("wing_root.M_x")[1][0])
    # the same state freed twice: the second is an error, not a crash
    raw = s.value
    st_f1, _ = a.call("freeFMUstate", s)
    again = ctypes.c_void_p(raw)
    st_f2 = int(a.fmu.dll.fmi2FreeFMUstate(a.fmu.component, ctypes.byref(again)))
    # a state pointer that was never made
    fake = ctypes.c_void_p(12345)
    st_fake = int(a.fmu.dll.fmi2SetFMUstate(a.fmu.component, fake))
    for x in (a, b, c, d):
        x.free()
    return {"get": st, "y1": y1, "y2": y2, "y3": y3, "deser": st_de, "set": st_set,
            "yc": yc_alone, "yc_reset": yc_reset, "reset": st_reset, "free1": st_f1,
            "free2": st_f2, "fake_state": st_fake}


def statuses(fmu, params):
    """Initialise with ``params``: the status, the messages and a step's status."""
    unzipdir, md = _open(fmu)
    a = Instance(fmu, unzipdir, md)
    st = a.init(**params)
    st_step = a.step(0.01)
    st_step2 = a.step(0.01)
    msgs = list(a.messages)
    a.free()
    return {"init": st, "step": st_step, "step2": st_step2, "messages": msgs}


def small_steps(fmu, h_first, n_first, h_then, n_then):
    """Peak memory with tiny steps: the input history is bounded."""
    import resource
    unzipdir, md = _open(fmu)
    a = Instance(fmu, unzipdir, md, logging=False)
    a.init()
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    sts = []
    t_first = time.perf_counter()
    for k in range(n_first):
        a.set(gust__w_y=1.0)
        sts.append(a.step(h_first))
    t_first = time.perf_counter() - t_first
    times = []
    for k in range(n_then):
        a.set(gust__w_y=1.0)
        t = time.perf_counter()
        sts.append(a.step(h_then))
        times.append(time.perf_counter() - t)
    y = a.get("wing_root.M_x")[1][0]
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    a.free()
    q = len(times) // 10
    return {"statuses": sorted(set(sts)), "rss_growth_kb": rss1 - rss0, "y": y,
            "first_block_s": float(np.median(times[:q])) if q else None,
            "last_block_s": float(np.median(times[-q:])) if q else None}


SCENARIOS = {f.__name__: f for f in (simulate_repeatedly, where_the_package_is, run_inputs,
                                     state_refusals, bad_calls, huge_then_good, aircraft_files,
                                     many_instances, parameters_after_init, state_workflows,
                                     statuses, small_steps)}


def several(fmu, runs):
    """Scenarios one after another in this process: ``runs`` = [[name,
    kwargs], ...], the results in that order (for tests whose point is not a
    process of their own)."""
    return [SCENARIOS[name](fmu, **kw) for name, kw in runs]


SCENARIOS["several"] = several


def main(scenarios=None):
    """Run scenario argv[2] on FMU argv[1] with the JSON keyword arguments
    argv[3]; print its JSON result after MARK (also the native driver's)."""
    fmu, name, args = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
    result = (SCENARIOS if scenarios is None else scenarios)[name](fmu, **args)
    sys.stdout.write("\n" + MARK + "\n" + json.dumps(result, default=float) + "\n")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
