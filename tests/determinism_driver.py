"""Scenarios of ``tests/test_determinism.py``, run in a fresh ``python -I``
whose environment chooses the OpenBLAS kernel and thread count.

Each scenario also reports what OpenBLAS really runs (core name and thread
count of numpy's and scipy's libraries), so a kernel switch that did not
take effect fails the test instead of comparing a run with itself.
"""

from __future__ import annotations

import ctypes
import importlib.util
import sys
from pathlib import Path

import numpy as np
import scipy.linalg  # noqa: F401  (loads scipy's OpenBLAS before the report)


def _load(name):
    """A sibling driver, loaded from its file (``python -I`` puts no script
    folder on sys.path)."""
    spec = importlib.util.spec_from_file_location(
        f"_epw_{name}", Path(__file__).resolve().parent / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


_fd = _load("fmu_driver")
main, Instance, OK = _fd.main, _fd.Instance, _fd.OK
run = _load("native_driver").run
OUTPUTS = ("wing_root.M_x", "outer.pylon_root.M_x", "inner.wing_section.M_y", "outer.q_d4")


def blas():
    """{library file: [core name, threads]} of the OpenBLAS libraries loaded."""
    out = {}
    with open("/proc/self/maps") as f:
        libs = sorted({ln.split()[-1] for ln in f if "openblas" in ln.lower() and "/" in ln})
    for path in libs:
        lib = ctypes.CDLL(path)
        core = threads = None
        for suffix in ("64_", ""):
            try:
                fc = getattr(lib, f"scipy_openblas_get_corename{suffix}")
                fn = getattr(lib, f"scipy_openblas_get_num_threads{suffix}")
            except AttributeError:
                try:
                    fc = getattr(lib, f"openblas_get_corename{suffix}")
                    fn = getattr(lib, f"openblas_get_num_threads{suffix}")
                except AttributeError:
                    continue
            fc.restype = ctypes.c_char_p
            core, threads = fc().decode(), int(fn())
            break
        out[path.rsplit("/", 1)[-1]] = [core, threads]
    return out


def fmu_run(fmu, npz_in, npz_out, params=None):
    """``native_driver.run`` of the plan, with the BLAS report."""
    res = run(fmu, npz_in, npz_out, params=params)
    res["blas"] = blas()
    return res


def model_run(_fmu, npz_in, npz_out, params=None):
    """The same plan through the pure model, as the Python FMU builds it
    (``component.configure`` with the FMU's start values, ``params`` over
    them) and steps it (``DiscreteStepper``); the outputs at t0 and after
    each step."""
    from epw_mmae import component
    from epw_mmae import interface as iface
    from epw_mmae import statespace as ss

    comp = component.Component(lambda level, msg: None)
    vs = comp.variables
    start = {v.name: v.start for v in vs if v.causality == "parameter"}
    mount = [vs[comp.index[n]].start for n in ss.mount_parameter_names(iface.ENGINES)]
    cfg = component.configure({**start, **(params or {})}, mount, vs)
    plan = np.load(npz_in)
    names = [str(s) for s in plan["names"]]
    phys = list(iface.PHYSICAL_INPUTS)
    u = np.array([float(vs[comp.index[n]].start) for n in phys])
    stp = cfg.stepper(0.0)
    y = [stp.outputs(u).copy()]
    for h, row in zip(plan["h"], plan["values"]):
        for name, v in zip(names, row):
            if not np.isnan(v):
                u[phys.index(name)] = v
        stp.step(u, float(h))
        y.append(stp.outputs(u).copy())
    np.savez(npz_out, y=np.array(y), outputs=np.array([c.name for c in iface.fmu_outputs()]),
             fingerprint=np.array(cfg.fingerprint))
    return {"blas": blas(), "fingerprint": cfg.fingerprint, "kind": stp._base.kind}


def _gust_steps(inst, k0, n, h=0.005):
    """n steps of a 1-cos gust (0.3 s, 10 m/s) from step k0; the outputs after each."""
    out = []
    for k in range(k0, k0 + n):
        s = (k * h - 0.05) / 0.3
        inst.set(gust__w_y=float(5.0 * (1 - np.cos(2 * np.pi * s))) if 0 <= s <= 1 else 0.0)
        assert inst.step(h) == OK
        out.append(inst.get(*OUTPUTS)[1])
    return out


def state_save(fmu, path, n_before=40, n_after=60):
    """Step into the gust, serialise the FMU state to ``path``, step on."""
    unzipdir, md = _fd._open(fmu)
    inst = Instance(fmu, unzipdir, md)
    assert inst.init() == OK
    _gust_steps(inst, 0, n_before)
    st, s = inst.call("getFMUstate")
    _, blob = inst.call("serializeFMUstate", s)
    Path(path).write_bytes(bytes(blob))
    y = _gust_steps(inst, n_before, n_after)
    inst.free()
    return {"get": st, "y": y, "blas": blas()}


def state_restore(fmu, path, n_before=40, n_after=60):
    """A fresh instance takes the state of ``path`` (saved by another
    process, maybe on another kernel) and steps on as ``state_save`` did."""
    unzipdir, md = _fd._open(fmu)
    inst = Instance(fmu, unzipdir, md)
    assert inst.init() == OK
    st_de, s = inst.call("deSerializeFMUstate", Path(path).read_bytes())
    st_set, _ = inst.call("setFMUstate", s)
    inst.t = n_before * 0.005           # the state's time: the wrapper steps from there
    y = _gust_steps(inst, n_before, n_after)
    messages = inst.messages
    inst.free()
    return {"deser": st_de, "set": st_set, "y": y, "blas": blas(), "messages": messages}


if __name__ == "__main__":
    sys.exit(main({"fmu_run": fmu_run, "model_run": model_run, "state_save": state_save,
                   "state_restore": state_restore}))
