"""EnginePylonWing: the FMI 2.0 co-simulation slave (pythonfmu) of the
aeroelastic engine-pylon-wing model.

A thin adapter: pythonfmu's hooks <-> :class:`epw_mmae.component.Component`
(the model package shipped in ``resources/``), which holds the variables,
the phases, the model and its stepper.  No physics and no checks of values
here: this file loads the package, registers the variables, maps the
component's log levels to FMI statuses, keeps exceptions out of pythonfmu
and turns FMU states into bytes (:mod:`epw_mmae.fmu_state`).

* Parameters (fixed): the flight or taxi case, the aircraft file and the
  run-time settings that change the basic forms.  An FMU built with
  ``build_fmu.py --aircraft FILE`` carries that file (and its modal data)
  in ``resources/aircraft/``; its name is written into ``FMU_AIRCRAFT``
  and an empty ``aircraft`` parameter means it.  They cannot change after
  initialisation (FMI 2.0: variability fixed); a ``setReal`` then is an error.
* Inputs: the gust at the nose, the runway elevations and the mount of each
  engine.  A mount input that changes enters the next step through the
  stepper's low-rank correction (``epw_mmae.stepping``).
* Outputs: load, motion and bond increments from the 1 g state, computed
  when read.
* Calculated parameters: the coupled modes at the end of initialisation.

How this file is loaded, and why it is written the way it is
------------------------------------------------------------
pythonfmu 0.7.0 (``findClass`` in its ``PySlaveInstance.cpp``) imports this
module by name and then executes its source a second time in the module's
globals with a separate locals dict; it releases one reference to those
globals that it never took.  With the module cached in ``sys.modules`` from
an earlier extraction (fmpy unpacks every ``simulate_fmu`` call into a new
temporary folder and deletes it afterwards), the second execution ran in
the globals of a deleted folder, and each instantiation drained one more
reference from a dict that stays in use: the second ``simulate_fmu`` in a
process segfaulted and many instances aborted the process at exit.
Therefore:

* module-level code does nothing that can fail (no file reads; everything
  is found from the instance's own ``resources`` folder);
* the second execution (``locals() is not globals()``) removes this module
  from ``sys.modules`` and gives the globals back the reference pythonfmu
  takes, so every instantiation imports a fresh copy from its own folder;
* the model package is loaded from ``resources/epw_mmae`` under a private
  name per folder (:func:`_model_package`), never from ``sys.modules``:
  the instance runs the package it was shipped with, whatever else the host
  has imported.

Failure handling
----------------
Any Python exception leaving a hook becomes ``fmi2Fatal`` in pythonfmu and
drops a reference to the instance, after which the host can crash: no hook
lets one out.  Problems are logged with the status they mean (error,
discard, warning); the FMU's own C wrapper around pythonfmu's library
(``fmu_src/guard/``) returns that status from the FMI call.  A step that is
discarded leaves the instance as it was.
"""

from __future__ import annotations

import sys as _sys

# True on pythonfmu's second execution of this source (see the docstring)
_REEXECUTED = locals() is not globals()

import ctypes
import hashlib
import importlib.util
import os
import pkgutil

from pythonfmu import (
    Boolean,
    Fmi2Causality,
    Fmi2Slave,
    Fmi2Variability,
    Integer,
    Real,
    String,
)
from pythonfmu.enums import Fmi2Initial, Fmi2Status

__all__ = ["EnginePylonWing"]

FMU_VERSION = None  # the model package's __version__, written here by build_fmu.py
# the aircraft file embedded in resources/ ("aircraft/<name>.toml", "/"-separated), written
# here by build_fmu.py --aircraft: an empty ``aircraft`` parameter means it; None: the example
FMU_AIRCRAFT = None
PACKAGE = "epw_mmae"
_PRIVATE_PREFIX = "_epw_mmae_fmu_"


# --------------------------------------------------------------------------
# the model package, privately per resources folder
# --------------------------------------------------------------------------

def _model_package(resources: str):
    """``resources/epw_mmae`` imported under a private name (cached per
    folder and file identity), with every submodule loaded now: fmpy deletes
    the folder after a run, and later lazy imports would not find it."""
    pkg_dir = os.path.join(os.path.realpath(resources), PACKAGE)
    init = os.path.join(pkg_dir, "__init__.py")
    st = os.stat(init)
    ident = f"{pkg_dir}|{st.st_ino}|{st.st_mtime_ns}|{st.st_size}"
    name = _PRIVATE_PREFIX + hashlib.sha1(ident.encode()).hexdigest()[:16]
    mod = _sys.modules.get(name)
    if mod is not None:
        return mod
    # forget the private copies of folders that are gone (live instances keep
    # their own references to the modules they use)
    for key in [k for k in _sys.modules if k.startswith(_PRIVATE_PREFIX)]:
        f = getattr(_sys.modules.get(key), "__file__", None)
        if f is None or not os.path.exists(f):
            del _sys.modules[key]
    spec = importlib.util.spec_from_file_location(name, init, submodule_search_locations=[pkg_dir])
    mod = importlib.util.module_from_spec(spec)
    _sys.modules[name] = mod
    try:
        spec.loader.exec_module(mod)
        for info in pkgutil.walk_packages([pkg_dir], prefix=name + "."):
            importlib.import_module(info.name)
    except BaseException:
        for key in [k for k in _sys.modules if k == name or k.startswith(name + ".")]:
            del _sys.modules[key]
        raise
    return mod


def _version_mismatch(pkg) -> str | None:
    """The warning when the model package found in ``resources/`` is not the
    version this FMU was built with (None when it is, or unbuilt)."""
    found = getattr(pkg, "__version__", None)
    if FMU_VERSION is None or found == FMU_VERSION:
        return None
    return (f"the model package in resources/{PACKAGE} is version {found!r}, but this FMU was "
            f"built with version {FMU_VERSION!r} (its modelDescription's version): the "
            "resources were changed after the build; rebuild the FMU (build_fmu.py)")


def _submodule(pkg, name: str):
    return _sys.modules[f"{pkg.__name__}.{name}"]


class _Snapshot:
    """An FMU state in memory (what fmi2GetFMUstate hands the host): the
    component's state tree (arrays copied), or the reason it is invalid."""

    __slots__ = ("invalid", "tree")

    def __init__(self, tree=None, invalid=None):
        self.tree = tree
        self.invalid = invalid


# --------------------------------------------------------------------------
# the slave
# --------------------------------------------------------------------------

class EnginePylonWing(Fmi2Slave):
    """Engine-pylon-wing aeroelastic loads (MMAE), FMI 2.0 co-simulation."""

    author = "EnginePylonWing project"
    description = ("Aeroelastic engine-pylon-wing loads model (MMAE): modal airframe, engines "
                   "on six elastic-dissipative bonds with rotor gyroscopic coupling, unsteady "
                   "strip aerodynamics in flight, landing gear on the runway. Outputs are "
                   "increments from the 1 g state, SI units.")
    version = FMU_VERSION

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        # the folder pythonfmu unpacked the FMU's resources to (at build time: fmu_src/)
        resources = self.resources or os.path.dirname(os.path.abspath(__file__))
        self._pkg = pkg = _model_package(resources)
        component = _submodule(pkg, "component")
        # the state hooks run on the class, without an instance: they find the codec here
        type(self)._codec = _submodule(pkg, "fmu_state")
        self._status = {component.INFO: Fmi2Status.ok, component.WARNING: Fmi2Status.warning,
                        component.DISCARD: Fmi2Status.discard, component.ERROR: Fmi2Status.error}
        # the embedded aircraft: found in this instance's own resources, never the CWD
        default = (os.path.join(os.path.realpath(resources), *FMU_AIRCRAFT.split("/"))
                   if FMU_AIRCRAFT else None)
        self._c = component.Component(self._log, default_aircraft=default, embedded=FMU_AIRCRAFT)
        self._register()

    def _register(self):
        caus = {"parameter": Fmi2Causality.parameter, "input": Fmi2Causality.input,
                "output": Fmi2Causality.output,
                "calculatedParameter": Fmi2Causality.calculatedParameter}
        cls = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}
        c = self._c
        for i, v in enumerate(c.variables):
            kw = {"causality": caus[v.causality], "description": v.description,
                      "getter": lambda i=i: c.value(i)}
            if v.variability == "fixed":
                kw["variability"] = Fmi2Variability.fixed
            if v.causality == "calculatedParameter":
                kw["initial"] = Fmi2Initial.calculated
            if v.causality in ("parameter", "input"):
                kw["setter"] = lambda value, i=i: c.set_values([i], [value])
            self.register_variable(cls[v.type](v.name, **kw))

    def _log(self, level, msg):
        """Log with the status ``level`` means (the guard returns it from the FMI call)."""
        try:
            self.log(str(msg), status=self._status.get(level, Fmi2Status.error))
        except Exception:
            pass

    def _failed(self, call, exc):
        self._log("error", f"{call} failed: {type(exc).__name__}: {exc}")

    # Every hook catches everything: an exception leaving a hook is fmi2Fatal
    # in pythonfmu, after which the host can crash (see the docstring).

    def _get(self, call, vrs, want, fill):
        try:
            return self._c.get(vrs, want)
        except Exception as exc:
            self._failed(call, exc)
            return [fill] * len(vrs)

    def _set(self, call, vrs, values, want):
        try:
            self._c.set(vrs, values, want)
        except Exception as exc:
            self._failed(call, exc)

    # getReal and setReal are the per-step calls: the component directly (one
    # call level less than _get/_set; the same catch-everything)
    def get_real(self, vrs):
        try:
            return self._c.get(vrs, "Real")
        except Exception as exc:
            self._failed("getReal", exc)
            return [float("nan")] * len(vrs)

    def get_integer(self, vrs):
        return self._get("getInteger", vrs, "Integer", 0)

    def get_boolean(self, vrs):
        return self._get("getBoolean", vrs, "Boolean", False)

    def get_string(self, vrs):
        return self._get("getString", vrs, "String", "")

    def set_real(self, vrs, values):
        try:
            self._c.set(vrs, values, "Real")
        except Exception as exc:
            self._failed("setReal", exc)

    def set_integer(self, vrs, values):
        self._set("setInteger", vrs, values, "Integer")

    def set_boolean(self, vrs, values):
        self._set("setBoolean", vrs, values, "Boolean")

    def set_string(self, vrs, values):
        self._set("setString", vrs, values, "String")

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        try:
            self._c.setup_experiment(start_time)
        except Exception as exc:
            self._failed("setupExperiment", exc)

    def enter_initialization_mode(self):
        try:
            self._c.enter_initialization()
        except Exception as exc:
            self._failed("enterInitializationMode", exc)

    def exit_initialization_mode(self):
        try:
            mismatch = _version_mismatch(self._pkg)
            if mismatch:
                self._log("warning", mismatch)
            self._c.exit_initialization()
        except Exception as exc:
            self._failed("exitInitializationMode", exc)

    def do_step(self, current_time, step_size):
        try:
            return self._c.do_step(current_time, step_size)
        except Exception as exc:
            self._log("error", f"step failed at t = {current_time!r} s: {type(exc).__name__}: "
                      f"{exc}")
            return False

    def terminate(self):
        try:
            self._c.terminate()
        except Exception as exc:
            self._failed("terminate", exc)

    # ------------------------------------------------------------------ state
    def _get_fmu_state(self):
        try:
            return _Snapshot(tree=self._c.state())
        except Exception as exc:
            self._failed("getFMUstate", exc)
            return _Snapshot(invalid=f"getFMUstate failed ({exc})")

    def _set_fmu_state(self, state):
        try:
            if not isinstance(state, _Snapshot):
                self._log("error", "setFMUstate: not a state of this FMU; the instance is "
                          "unchanged")
            elif state.invalid is not None:
                self._log("error", f"setFMUstate: the state is refused ({state.invalid}); the "
                          "instance is unchanged")
            else:
                self._c.restore(state.tree)
        except Exception as exc:
            self._failed("setFMUstate", exc)

    # The two hooks below run on the class (pythonfmu calls them on it, not on
    # the instance) and must not log: a message queued from them corrupts
    # pythonfmu 0.7.0's heap (seen as "corrupted double-linked list" at exit in
    # 7 of 8 runs of tests/fmu_driver.py state_refusals, 0 of 8 without).  An
    # invalid state serialises to no bytes; the guard sees the size 0 and
    # refuses it with a message of its own; setting it logs the reason.

    _codec = None

    @classmethod
    def _fmu_state_to_bytes(cls, state) -> bytes:
        try:
            if not isinstance(state, _Snapshot) or state.invalid is not None:
                return b""
            return cls._codec.encode_state(state.tree)
        except Exception:
            return b""

    @classmethod
    def _fmu_state_from_bytes(cls, data):
        """Decode the bytes (layout, lengths, checksum, JSON, arrays); a
        problem gives an invalid state that carries the reason.  What the
        state holds is checked by the component when it is set."""
        try:
            return _Snapshot(tree=cls._codec.decode_state(bytes(data)))
        except Exception as exc:
            return _Snapshot(invalid=f"the bytes are refused ({exc})")


def _forget_this_module():
    """pythonfmu's second execution: drop the module from sys.modules, so that
    the next instantiation imports a fresh copy from its own folder, and give
    back the reference to the globals that pythonfmu releases.  Also leave
    the host's imports as they were: the FMU's folder off ``sys.path``
    (pythonfmu puts it first) and the copy of pythonfmu it ships out of
    ``sys.modules`` (this instance keeps what it uses)."""
    g = globals()
    name = g.get("__name__")
    mod = _sys.modules.get(name)
    if mod is not None and getattr(mod, "__dict__", None) is g:
        del _sys.modules[name]
    try:
        ctypes.pythonapi.Py_IncRef(ctypes.py_object(g))
    except Exception:
        pass
    try:
        here = os.path.realpath(os.path.dirname(g["__file__"]))
        _sys.path[:] = [p for p in _sys.path
                        if not (p and os.path.realpath(p) == here)]
        for key in [k for k in _sys.modules if k == "pythonfmu" or k.startswith("pythonfmu.")]:
            f = getattr(_sys.modules[key], "__file__", None) or ""
            if os.path.realpath(f).startswith(here + os.sep):
                del _sys.modules[key]
    except Exception:
        pass


if _REEXECUTED:
    _forget_this_module()
