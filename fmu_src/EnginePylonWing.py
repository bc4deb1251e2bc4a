"""EnginePylonWing: the FMI 2.0 co-simulation slave (pythonfmu) of the
aeroelastic engine-pylon-wing model.

A thin adapter: FMI variables <-> :mod:`epw_mmae` (the model package shipped
in ``resources/``).  No physics here; the variables come from
``epw_mmae.interface``.

* Parameters (fixed): the flight or taxi case, the aircraft file and the
  run-time settings that change the basic forms.  They cannot change after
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

import ctypes  # noqa: E402
import hashlib  # noqa: E402
import importlib.util  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import os  # noqa: E402
import pkgutil  # noqa: E402
import struct  # noqa: E402
import zlib  # noqa: E402

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Initial, Fmi2Status

__all__ = ["EnginePylonWing"]

FMU_VERSION = None  # the model package's __version__, written here by build_fmu.py
PACKAGE = "epw_mmae"
_PRIVATE_PREFIX = "_epw_mmae_fmu_"

# the serialised state: magic, version, JSON length, array count, total length
STATE_MAGIC = b"EPWFMUST"
STATE_VERSION = 1
_STATE_HEAD = struct.Struct("<8sIIIQ")
STATE_MAX_BYTES = 64 << 20
STATE_MAX_JSON = 1 << 20

_OK, _WARNING, _DISCARD, _ERROR = (Fmi2Status.ok, Fmi2Status.warning, Fmi2Status.discard,
                                   Fmi2Status.error)
_PHASES = ("instantiated", "initialisation", "run", "error", "terminated")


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


def _api(pkg):
    """The submodules the slave uses."""
    m = _sys.modules
    return tuple(m[f"{pkg.__name__}.{s}"] for s in
                 ("aircraft", "interface", "limits", "statespace", "stepping"))


# --------------------------------------------------------------------------
# the state format: a checked byte layout, never pickle
# --------------------------------------------------------------------------

def _flatten(obj, arrays, np):
    """JSON-able tree with the float arrays replaced by {"$array": k}."""
    if isinstance(obj, np.ndarray):
        arrays.append(np.ascontiguousarray(obj, dtype="<f8"))
        return {"$array": len(arrays) - 1}
    if isinstance(obj, dict):
        return {str(k): _flatten(v, arrays, np) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_flatten(v, arrays, np) for v in obj]
    if isinstance(obj, (float, np.floating)):
        obj = float(obj)
        return obj if math.isfinite(obj) else {"$float": repr(obj)}
    if isinstance(obj, (np.integer,)):
        return int(obj)
    return obj


def _unflatten(obj, arrays):
    if isinstance(obj, dict):
        if set(obj) == {"$array"}:
            k = obj["$array"]
            if not isinstance(k, int) or isinstance(k, bool) or not 0 <= k < len(arrays):
                raise ValueError(f"array reference {k!r} out of range")
            return arrays[k]
        if set(obj) == {"$float"}:
            if obj["$float"] not in ("nan", "inf", "-inf"):
                raise ValueError(f"float {obj['$float']!r}")
            return float(obj["$float"])
        return {k: _unflatten(v, arrays) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_unflatten(v, arrays) for v in obj]
    return obj


def encode_state(state: dict, np) -> bytes:
    """Bytes of a state tree (plain values and float64 arrays)."""
    arrays: list = []
    tree = _flatten(state, arrays, np)
    meta = {"format": "EnginePylonWing FMU state", "arrays": [list(a.shape) for a in arrays],
            "state": tree}
    js = json.dumps(meta, allow_nan=False, separators=(",", ":")).encode("utf-8")
    body = b"".join(a.tobytes() for a in arrays)
    total = _STATE_HEAD.size + len(js) + len(body) + 4
    head = _STATE_HEAD.pack(STATE_MAGIC, STATE_VERSION, len(js), len(arrays), total)
    blob = head + js + body
    return blob + struct.pack("<I", zlib.crc32(blob) & 0xFFFFFFFF)


def decode_state(data: bytes, np) -> dict:
    """The state tree of :func:`encode_state` bytes; ValueError says what is wrong."""
    if not isinstance(data, (bytes, bytearray)):
        raise ValueError("not bytes")
    n = len(data)
    if n < _STATE_HEAD.size + 4:
        raise ValueError(f"{n} bytes is too short for an EnginePylonWing state")
    if n > STATE_MAX_BYTES:
        raise ValueError(f"{n} bytes is larger than the limit of {STATE_MAX_BYTES} bytes")
    magic, version, njs, narr, total = _STATE_HEAD.unpack_from(data, 0)
    if magic != STATE_MAGIC:
        raise ValueError("not an EnginePylonWing FMU state (wrong magic bytes)")
    if version != STATE_VERSION:
        raise ValueError(f"state format version {version} (this FMU reads version "
                         f"{STATE_VERSION})")
    if total != n:
        raise ValueError(f"the state says it is {total} bytes long, it is {n} (truncated?)")
    crc = struct.unpack_from("<I", data, n - 4)[0]
    if zlib.crc32(bytes(data[:n - 4])) & 0xFFFFFFFF != crc:
        raise ValueError("checksum mismatch: the state bytes are corrupted")
    if njs > STATE_MAX_JSON or _STATE_HEAD.size + njs > n - 4:
        raise ValueError(f"header length {njs} is out of range")
    try:
        meta = json.loads(bytes(data[_STATE_HEAD.size:_STATE_HEAD.size + njs]).decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise ValueError(f"the header is not valid JSON ({type(exc).__name__})") from None
    if not isinstance(meta, dict) or meta.get("format") != "EnginePylonWing FMU state":
        raise ValueError("the header does not describe an EnginePylonWing FMU state")
    shapes = meta.get("arrays")
    if not isinstance(shapes, list) or len(shapes) != narr:
        raise ValueError("the array table does not match the header")
    off = _STATE_HEAD.size + njs
    arrays = []
    for shp in shapes:
        if (not isinstance(shp, list) or len(shp) > 2
                or not all(isinstance(d, int) and not isinstance(d, bool) and 0 <= d <= 1 << 24
                           for d in shp)):
            raise ValueError(f"array shape {shp!r} is not allowed")
        count = 1
        for d in shp:
            count *= d
        end = off + 8 * count
        if end > n - 4:
            raise ValueError("the arrays run past the end of the state")
        arrays.append(np.frombuffer(bytes(data[off:end]), dtype="<f8").reshape(shp).astype(float))
        off = end
    if off != n - 4:
        raise ValueError("the arrays do not fill the state")
    return _unflatten(meta.get("state"), arrays)


class _Snapshot:
    """An FMU state in memory (what fmi2GetFMUstate hands the host): a tree
    of plain values and copied arrays, or the reason it is invalid."""

    __slots__ = ("tree", "invalid")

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
        self._aircraft, self._iface, self._limits, self._ss, self._stepping = _api(pkg)
        import numpy as np
        self._np = np
        iface = self._iface
        example = self._aircraft.example_aircraft()
        self._vars = iface.fmu_variables(example)
        self._file_mount = None
        # values of every variable (value reference = position in self._vars)
        self._values = [v.start for v in self._vars]
        self._index = {v.name: i for i, v in enumerate(self._vars)}
        self._param_vr = [i for i, v in enumerate(self._vars) if v.causality == "parameter"]
        self._phys_vr = [self._index[n] for n in iface.PHYSICAL_INPUTS]
        self._mount_names = self._ss.mount_parameter_names(iface.ENGINES)
        self._mount_vr = [self._index[n] for n in self._mount_names]
        self._out_vr0 = self._index[iface.fmu_outputs()[0].name]
        self._n_out = len(iface.fmu_outputs())
        self._mode_vr0 = self._out_vr0 + self._n_out
        self._u = [0.0] * len(self._phys_vr)       # the physical inputs, stepper order
        self._phase = "instantiated"
        self._problems = []
        self._t0 = 0.0
        self._model = None
        self._stepper = None
        self._fingerprint = None
        self._time_warned = False
        # the mount inputs as the stepper's parameter vector, with their ranges
        self._pm = np.array([self._values[vr] for vr in self._mount_vr], float)
        self._pm_lo = [self._vars[vr].min for vr in self._mount_vr]
        self._pm_hi = [self._vars[vr].max for vr in self._mount_vr]
        self._pm_dirty = set()
        # value reference of an input -> k >= 0: physical input k; -1 - j: mount input j
        self._input_slot = {vr: k for k, vr in enumerate(self._phys_vr)}
        self._input_slot.update({vr: -1 - j for j, vr in enumerate(self._mount_vr)})
        self._ybuf = np.zeros(self._n_out)
        self._ydirty = True
        self._get_plans = {}
        self._set_plans = {}
        self._register()

    # ------------------------------------------------------------------ variables
    def _register(self):
        caus = {"parameter": Fmi2Causality.parameter, "input": Fmi2Causality.input,
                "output": Fmi2Causality.output,
                "calculatedParameter": Fmi2Causality.calculatedParameter}
        cls = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}
        for i, v in enumerate(self._vars):
            kw = dict(causality=caus[v.causality], description=v.description,
                      getter=lambda i=i: self._get_value(i))
            if v.variability == "fixed":
                kw["variability"] = Fmi2Variability.fixed
            if v.causality == "calculatedParameter":
                kw["initial"] = Fmi2Initial.calculated
            if v.causality in ("parameter", "input"):
                kw["setter"] = lambda value, i=i: self._set_values([i], [value])
            self.register_variable(cls[v.type](v.name, **kw))

    def _get_value(self, i):
        if self._out_vr0 <= i < self._mode_vr0:
            if self._ydirty:
                self._refresh_outputs()
            return float(self._ybuf[i - self._out_vr0])
        return self._values[i]

    # ------------------------------------------------------------------ logging
    def _log(self, status, msg):
        try:
            self.log(str(msg), status=status)
        except Exception:
            pass

    # ------------------------------------------------------------------ get/set
    def _bad_vr(self, vr, want) -> str | None:
        """Why ``vr`` is not a variable of type ``want`` (None: it is)."""
        n = len(self._vars)
        if not isinstance(vr, int) or isinstance(vr, bool):
            return f"value reference {vr!r} is not an integer"
        if vr < 0:
            return (f"value reference {vr & 0xFFFFFFFF} is not a variable of this FMU (value "
                    f"references 0 .. {n - 1})")
        if vr >= n:
            return f"value reference {vr} is not a variable of this FMU (value references 0 .. {n - 1})"
        v = self._vars[vr]
        if v.type != want:
            return f"value reference {vr} ({v.name}) is {v.type}, not {want}"
        return None

    def _get(self, vrs, want, convert, fill):
        try:
            vrs = list(vrs)
            bad = [m for m in (self._bad_vr(vr, want) for vr in vrs) if m]
            if bad:
                self._log(_ERROR, f"get{want}: " + "; ".join(bad[:10])
                          + (f" (and {len(bad) - 10} more)" if len(bad) > 10 else ""))
                return [fill] * len(vrs)
            return [convert(self._get_value(vr)) for vr in vrs]
        except Exception as exc:
            self._log(_ERROR, f"get{want} failed: {type(exc).__name__}: {exc}")
            return [fill] * len(list(vrs) if not isinstance(vrs, list) else vrs)

    def get_real(self, vrs):
        """Outputs are computed here, only those asked for; anything wrong is
        an error status with NaN values (never an exception)."""
        try:
            key = tuple(vrs)
            plan = self._get_plans.get(key)
            if plan is None:
                plan = self._get_plan(key)
            if plan is not True:
                return self._get(vrs, "Real", float, math.nan)
            # all outputs: compute the rows asked for
            rows = self._row_tuples[key]
            st = self._stepper
            if st is None:
                return [self._get_value(vr) for vr in key]
            buf = self._row_bufs[key]
            st.outputs(self._u, out=buf, rows=rows)
            return buf.tolist()
        except Exception as exc:
            self._log(_ERROR, f"getReal failed: {type(exc).__name__}: {exc}")
            return [math.nan] * len(vrs)

    def _get_plan(self, key):
        """True when ``key`` is a tuple of output value references (the fast
        path), else False; cached."""
        o0, o1 = self._out_vr0, self._mode_vr0
        ok = bool(key) and all(isinstance(v, int) and o0 <= v < o1 for v in key)
        if ok:
            if not hasattr(self, "_row_tuples"):
                self._row_tuples, self._row_bufs = {}, {}
            if len(self._row_tuples) > 64:
                self._row_tuples.clear()
                self._row_bufs.clear()
                self._get_plans.clear()
            self._row_tuples[key] = tuple(v - o0 for v in key)
            self._row_bufs[key] = self._np.empty(len(key))
        if len(self._get_plans) > 64:
            self._get_plans.clear()
        self._get_plans[key] = ok
        return ok

    def get_integer(self, vrs):
        return self._get(vrs, "Integer", int, 0)

    def get_boolean(self, vrs):
        return self._get(vrs, "Boolean", bool, False)

    def get_string(self, vrs):
        return self._get(vrs, "String", str, "")

    def _set(self, vrs, values, want):
        try:
            vrs, values = list(vrs), list(values)
            bad = [m for m in (self._bad_vr(vr, want) for vr in vrs) if m]
            if len(values) != len(vrs):
                bad.append(f"{len(vrs)} value references but {len(values)} values")
            if bad:
                self._log(_ERROR, f"set{want}: " + "; ".join(bad[:10])
                          + (f" (and {len(bad) - 10} more)" if len(bad) > 10 else "")
                          + "; nothing was set")
                return
            self._set_values(vrs, values)
        except Exception as exc:
            self._log(_ERROR, f"set{want} failed: {type(exc).__name__}: {exc}")

    def set_real(self, vrs, values):
        """Inputs (the fast path, value references seen before): stored, the
        step checks the values; anything else through the checked path."""
        try:
            plan = self._set_plans.get(tuple(vrs))
            if plan is not None and len(values) == len(plan):
                vals, u, pm, dirty = self._values, self._u, self._pm, self._pm_dirty
                for (vr, k), v in zip(plan, values):
                    vals[vr] = v
                    if k >= 0:
                        u[k] = v
                    else:
                        pm[-1 - k] = v
                        dirty.add(-1 - k)
                self._ydirty = True
                return
        except Exception:
            pass
        self._set(vrs, values, "Real")
        try:
            key = tuple(vrs)
            if all(isinstance(v, int) and 0 <= v < len(self._vars)
                   and self._vars[v].causality == "input" for v in key):
                if len(self._set_plans) > 64:
                    self._set_plans.clear()
                self._set_plans[key] = tuple((vr, self._input_slot[vr]) for vr in key)
        except Exception:
            pass

    def set_integer(self, vrs, values):
        self._set(vrs, values, "Integer")

    def set_boolean(self, vrs, values):
        self._set(vrs, values, "Boolean")

    def set_string(self, vrs, values):
        self._set(vrs, values, "String")

    def _set_values(self, vrs, values):
        """Set checked value references: parameters before the end of
        initialisation only, inputs any time; outputs and calculated
        parameters never.  All or nothing."""
        problems = []
        conv = []
        for vr, value in zip(vrs, values):
            v = self._vars[vr]
            if v.causality in ("output", "calculatedParameter"):
                problems.append(f"{v.name} is an {v.causality.replace('P', ' p')}: it cannot be "
                                "set")
                continue
            if v.causality == "parameter" and self._phase not in ("instantiated",
                                                                  "initialisation"):
                problems.append(f"{v.name} is a fixed parameter: it cannot change after "
                                f"initialisation (it is {self._values[vr]!r}; reset the "
                                "instance to run with another value)")
                continue
            try:
                value = {"Real": float, "Integer": int, "Boolean": bool, "String": str}[v.type](value)
            except (TypeError, ValueError, OverflowError):
                problems.append(f"{v.name}: {value!r} is not a {v.type}")
                continue
            conv.append((vr, value))
        if problems:
            self._log(_ERROR, "; ".join(problems) + "; nothing was set")
            return
        changed = []
        for vr, value in conv:
            self._values[vr] = value
            changed.append(vr)
        self._inputs_changed(changed)

    def _inputs_changed(self, vrs):
        for k, vr in enumerate(self._phys_vr):
            self._u[k] = self._values[vr]
        for vr in vrs:
            k = self._input_slot.get(vr, 0)
            if k < 0:
                self._pm[-1 - k] = self._values[vr]
                self._pm_dirty.add(-1 - k)
        self._ydirty = True

    # ------------------------------------------------------------------ FMI hooks
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        try:
            if self._phase != "instantiated":
                self._log(_ERROR, f"setupExperiment: not allowed now (the instance is "
                          f"{self._phase}; FMI 2.0 allows it only after instantiation)")
                return
            t0 = float(start_time)
            if not math.isfinite(t0):
                self._log(_ERROR, f"setupExperiment: startTime {start_time!r} is not finite")
                return
            self._t0 = t0
        except Exception as exc:
            self._log(_ERROR, f"setupExperiment failed: {type(exc).__name__}: {exc}")

    def enter_initialization_mode(self):
        try:
            if self._phase != "instantiated":
                self._log(_ERROR, f"enterInitializationMode: not allowed now (the instance is "
                          f"{self._phase})")
                return
            self._phase = "initialisation"
        except Exception as exc:
            self._log(_ERROR, f"enterInitializationMode failed: {type(exc).__name__}: {exc}")

    def exit_initialization_mode(self):
        try:
            if self._phase != "initialisation":
                self._log(_ERROR, f"exitInitializationMode: not allowed now (the instance is "
                          f"{self._phase}; call enterInitializationMode first)")
                return
            problems = self._initialise()
        except Exception as exc:
            problems = [f"initialisation failed: {type(exc).__name__}: {exc}"]
        if problems:
            self._fail(problems)
        else:
            self._phase = "run"

    def _fail(self, problems):
        self._problems = list(problems)
        self._phase = "error"
        self._stepper = None
        for p in self._problems:
            self._log(_ERROR, p)

    def do_step(self, current_time, step_size):
        try:
            st = self._stepper
            if self._phase != "run" or st is None:
                why = ("; ".join(self._problems) if self._problems else
                       f"the instance is {self._phase}, not initialised")
                self._log(_ERROR, f"doStep: the instance cannot step ({why})")
                return False
            h = step_size
            if not (h > 0.0 and math.isfinite(h)):
                self._log(_ERROR, f"doStep: communicationStepSize {h!r} is not allowed (allowed: "
                          "finite, > 0 s)")
                return False
            u = self._u
            lo, hi = self._phys_lo, self._phys_hi
            for k in range(3):
                if not (lo[k] <= u[k] <= hi[k]):
                    return self._discard_input(current_time)
            if self._pm_dirty:
                problem = self._apply_mount()
                if problem:
                    self._log(_DISCARD, f"step discarded at t = {current_time!r} s: {problem}")
                    return False
            if not self._time_warned and abs(current_time - st.t) > 1e-9 * max(1.0, abs(st.t)):
                self._time_warned = True
                self._log(_WARNING, f"currentCommunicationPoint {current_time!r} s is not the "
                          f"end of the previous step ({st.t!r} s); stepping on from the FMU's "
                          "own time")
            st.step(u, h)
            self._ydirty = True
            return True
        except self._stepping.StepDiverged as exc:
            self._log(_DISCARD, f"step discarded at t = {current_time!r} s: {exc}; the "
                      "configuration is unstable at this airspeed (flutter or divergence)")
            return False
        except Exception as exc:
            self._log(_ERROR, f"step failed at t = {current_time!r} s: {type(exc).__name__}: "
                      f"{exc}")
            return False

    def _discard_input(self, t):
        bad = []
        for k, vr in enumerate(self._phys_vr):
            v = self._u[k]
            if not (self._phys_lo[k] <= v <= self._phys_hi[k]):
                bad.append(f"{self._vars[vr].name} = {v!r} (allowed: {self._phys_lo[k]:g} .. "
                           f"{self._phys_hi[k]:g} {self._vars[vr].unit})")
        self._log(_DISCARD, f"step discarded at t = {t!r} s: input " + ", ".join(bad)
                  + " is out of range")
        return False

    def terminate(self):
        try:
            if self._phase not in ("run", "error"):
                self._log(_ERROR, f"terminate: not allowed now (the instance is {self._phase})")
                return
            self._phase = "terminated"
        except Exception:
            pass

    # ------------------------------------------------------------------ mount
    def _mount_vector(self):
        return [self._values[vr] for vr in self._mount_vr]

    def _check_mount(self, p) -> list[str]:
        problems = []
        for name, vr, v in zip(self._mount_names, self._mount_vr, p):
            var = self._vars[vr]
            if not (var.min <= v <= var.max):
                problems.append(f"{name} = {v!r} is out of range (allowed: {var.min:g} .. "
                                f"{var.max:g} {var.unit})")
        return problems

    def _apply_mount(self) -> str | None:
        """The changed mount inputs, checked, to the stepper."""
        pm, lo, hi = self._pm, self._pm_lo, self._pm_hi
        for j in self._pm_dirty:
            v = pm[j]
            if not (lo[j] <= v <= hi[j]):
                return "mount input " + "; ".join(self._check_mount(pm.tolist()))
        self._stepper.set_parameters(pm)
        self._pm_dirty.clear()
        self._ydirty = True
        return None

    # ------------------------------------------------------------------ model
    def _params(self) -> dict:
        return {self._vars[vr].name: self._values[vr] for vr in self._param_vr}

    def _build(self, params: dict):
        """Model and stepper for ``params`` and the current mount inputs:
        ``(model, stepper, notes, fingerprint)``, or a list of problems."""
        aircraft_mod, iface, limits = self._aircraft, self._iface, self._limits
        np = self._np
        problems = []
        case = "ground" if params["on_ground"] else "flight"
        problems += limits.check_flight_condition(case, params["V"], params["rho"],
                                                  v_min_flight=limits.V_MIN_FLIGHT)
        for name in ("fuel_fraction", "n_modes") + tuple(f"{e}.{k}" for e in iface.ENGINES
                                                         for k in ("l_x1", "l_x2")):
            var = self._vars[self._index[name]]
            v = params[name]
            ok = isinstance(v, (int, float)) and math.isfinite(v) and var.min <= v and (
                var.max is None or v <= var.max)
            if not ok:
                rng = f"{var.min:g} .. {var.max:g}" if var.max is not None else f">= {var.min:g}"
                problems.append(f"{name}: {v!r} is out of range (allowed: {rng}"
                                f"{' ' + var.unit if var.unit and var.unit != '1' else ''})")
        p = self._mount_vector()
        problems += ["mount input " + m for m in self._check_mount(p)]
        if problems:
            return problems
        path = params["aircraft"]
        try:
            ac = aircraft_mod.load_aircraft(path or None)
        except aircraft_mod.AircraftError as exc:
            return [f"aircraft {path!r}: {m}" for m in exc.problems]
        notes = []
        if set(ac.engine_names) != set(iface.ENGINES):
            return [f"aircraft {path!r}: engines {sorted(ac.engine_names)!r} (this FMU needs "
                    f"exactly the engines {list(iface.ENGINES)!r})"]
        if path:
            pairs = [("fuel_fraction", ac.fuel_fraction), ("n_modes", ac.n_modes)]
            pairs += [(f"{e}.{k}", getattr(ac.engine(e), k)) for e in iface.ENGINES
                      for k in ("l_x1", "l_x2")]
            notes += [f"parameter {n} = {params[n]!r} overrides {f!r} of the aircraft file "
                      f"{path!r}" for n, f in pairs if f != params[n]]
            file_p = self._ss.mount_vector(self._ss.preset_inputs(ac, "original"), iface.ENGINES)
            diff = [f"{n} = {v!r} (file: {f!r})" for n, v, f in zip(self._mount_names, p, file_p)
                    if v != f]
            if diff:
                notes.append(f"the mount inputs differ from the mount of the aircraft file "
                             f"{path!r}: " + ", ".join(diff[:6])
                             + (f" and {len(diff) - 6} more" if len(diff) > 6 else "")
                             + "; the inputs apply")
        try:
            ac = aircraft_mod.with_overrides(
                ac, fuel_fraction=float(params["fuel_fraction"]), n_modes=int(params["n_modes"]),
                engines={e: {k: float(params[f"{e}.{k}"]) for k in ("l_x1", "l_x2")}
                         for e in iface.ENGINES})
            model = self._ss.build_model(ac, case=case, V=float(params["V"]),
                                         rho=float(params["rho"]))
        except aircraft_mod.AircraftError as exc:
            return [f"aircraft {path!r}: {m}" if path else m for m in exc.problems]
        names = [c.name for c in iface.fmu_outputs()]
        missing = [n for n in names if n not in model.output_names]
        if missing:
            return [f"the model has no outputs {missing!r}"]
        engines = iface.ENGINES
        ref = self._ss.mount_inputs(p, engines)
        order = np.array([model.output_names.index(n) for n in names])
        ss = self._ss

        def rebuild(q):
            return _Selected(model.system(ss.mount_inputs(q, engines)), order)

        sys0 = _Selected(model.system(ref), order)
        t = model.mount_terms(ref)
        terms = _select_terms(t, order, engines, model.aircraft.engine_names, ss)
        stepper = self._stepping.DiscreteStepper(sys0, iface.PHYSICAL_INPUTS, t0=self._t0,
                                                 terms=terms, rebuild=rebuild)
        h = hashlib.sha256()
        for a in (sys0.A, sys0.B, sys0.C, sys0.D):
            h.update(np.ascontiguousarray(a).tobytes())
        return model, stepper, notes, h.hexdigest()

    def _initialise(self) -> list[str]:
        mismatch = _version_mismatch(self._pkg)
        if mismatch:
            self._log(_WARNING, mismatch)
        built = self._build(self._params())
        if isinstance(built, list):
            return built
        model, stepper, notes, fp = built
        for note in notes:
            self._log(_WARNING, note)
        self._model, self._stepper, self._fingerprint = model, stepper, fp
        iface = self._iface
        bounds = iface.physical_input_bounds()
        self._phys_lo = [bounds[n][0] for n in iface.PHYSICAL_INPUTS]
        self._phys_hi = [bounds[n][1] for n in iface.PHYSICAL_INPUTS]
        self._pm_dirty.clear()
        inputs = self._ss.mount_inputs(self._mount_vector(), iface.ENGINES)
        modes = model.modes(inputs, f_max_hz=None)
        for k in range(iface.N_MODES_OUT):
            f, z = (float(modes[k].f_hz), float(modes[k].zeta)) if k < len(modes) else (0.0, 0.0)
            self._values[self._mode_vr0 + 2 * k] = f
            self._values[self._mode_vr0 + 2 * k + 1] = z
        growth = model.max_growth_rate(inputs)
        if growth > 0.0:
            unstable = [m for m in modes if m.zeta < 0.0]
            names = ", ".join(f"{m.label} ({m.f_hz:.3g} Hz, zeta = {m.zeta:.3g})"
                              for m in unstable) or "a non-oscillatory root"
            V = self._values[self._index["V"]]
            self._log(_WARNING, f"unstable at V = {V!r} m/s: an eigenvalue has Re = {growth:.4g} "
                      f"1/s > 0 ({names}); the response grows without bound (flutter or "
                      "divergence)")
        self._ydirty = True
        return []

    def _refresh_outputs(self):
        """All outputs at the current time for the current inputs (for the
        slow getters); never raises."""
        try:
            st = self._stepper
            if st is None:
                self._ybuf[:] = 0.0
            else:
                st.outputs(self._u, out=self._ybuf)
            self._ydirty = False
        except Exception as exc:
            self._ybuf[:] = math.nan
            self._log(_ERROR, f"computing the outputs failed: {type(exc).__name__}: {exc}")

    # ------------------------------------------------------------------ state
    def _get_fmu_state(self):
        try:
            tree = {
                "fmu_version": FMU_VERSION, "phase": self._phase,
                "values": [None if i in range(self._out_vr0, self._mode_vr0) else v
                           for i, v in enumerate(self._values)],
                "t0": self._t0, "problems": list(self._problems),
                "time_warned": self._time_warned, "fingerprint": self._fingerprint,
                "stepper": self._stepper.get_state() if self._stepper is not None else None,
            }
            return _Snapshot(tree=tree)
        except Exception as exc:
            self._log(_ERROR, f"getFMUstate failed: {type(exc).__name__}: {exc}")
            return _Snapshot(invalid=f"getFMUstate failed ({exc})")

    def _check_tree(self, tree) -> list[str]:
        """Structural checks of a state tree against this FMU's variables."""
        if not isinstance(tree, dict):
            return ["the state is not a table"]
        problems = []
        if tree.get("phase") not in _PHASES:
            problems.append(f"phase {tree.get('phase')!r}")
        vals = tree.get("values")
        if not isinstance(vals, list) or len(vals) != len(self._vars):
            return problems + [f"{len(vals) if isinstance(vals, list) else '?'} variable values, "
                               f"this FMU has {len(self._vars)}"]
        types = {"Real": (float, int), "Integer": (int,), "Boolean": (bool,), "String": (str,)}
        for i, (v, var) in enumerate(zip(vals, self._vars)):
            if self._out_vr0 <= i < self._mode_vr0:
                if v is not None:
                    problems.append(f"{var.name}: an output value in the state")
                continue
            ok = isinstance(v, types[var.type]) and not (var.type in ("Real", "Integer")
                                                         and isinstance(v, bool))
            if ok and var.type == "Real" and not math.isfinite(v):
                ok = var.causality == "input"        # a NaN input is a stored input value
            if not ok:
                problems.append(f"{var.name}: {v!r} is not a {var.type}")
            elif var.type == "String" and len(v) > 4096:
                problems.append(f"{var.name}: a string of {len(v)} characters")
        t0 = tree.get("t0")
        if not isinstance(t0, float) or not math.isfinite(t0):
            problems.append(f"t0 = {t0!r}")
        pr = tree.get("problems")
        if not isinstance(pr, list) or not all(isinstance(p, str) for p in pr):
            problems.append("problems is not a list of text")
        if not isinstance(tree.get("time_warned"), bool):
            problems.append("time_warned is not a boolean")
        fp = tree.get("fingerprint")
        if fp is not None and not isinstance(fp, str):
            problems.append("fingerprint is not text")
        if tree.get("phase") == "run" and (tree.get("stepper") is None or fp is None):
            problems.append("a running state without its stepper")
        return problems

    def _set_fmu_state(self, state):
        try:
            if not isinstance(state, _Snapshot):
                raise ValueError("not a state of this FMU")
            if state.invalid is not None:
                raise ValueError(state.invalid)
            tree = state.tree
            problems = self._check_tree(tree)
            if problems:
                raise ValueError("; ".join(problems))
            values = list(tree["values"])
            for i in range(self._out_vr0, self._mode_vr0):
                values[i] = None
            params = {self._vars[vr].name: values[vr] for vr in self._param_vr}
            model, stepper, fp = self._model, self._stepper, self._fingerprint
            sst = tree["stepper"]
            if sst is not None:
                if model is None or params != self._params() or fp != tree["fingerprint"]:
                    # another configuration: build it (the aircraft file goes through the
                    # reader's checks) and make sure it is the model the state was saved with
                    keep = self._values
                    self._values = values
                    try:
                        built = self._build(params)
                    finally:
                        self._values = keep
                    if isinstance(built, list):
                        raise ValueError("its configuration cannot be built: " + "; ".join(built))
                    model, stepper, _, fp = built
                    if fp != tree["fingerprint"]:
                        raise ValueError("it was saved with another model (the aircraft file or "
                                         "the parameters changed since)")
                problems = stepper.check_state(sst)
                if problems:
                    raise ValueError("; ".join(problems))
                stepper.set_state(sst)
            else:
                stepper = None
            # commit
            self._values = values
            self._model, self._stepper, self._fingerprint = (model if sst is not None else None,
                                                            stepper, fp if sst else None)
            self._phase = tree["phase"]
            self._t0 = tree["t0"]
            self._problems = list(tree["problems"])
            self._time_warned = tree["time_warned"]
            iface = self._iface
            bounds = iface.physical_input_bounds()
            self._phys_lo = [bounds[n][0] for n in iface.PHYSICAL_INPUTS]
            self._phys_hi = [bounds[n][1] for n in iface.PHYSICAL_INPUTS]
            self._inputs_changed(self._mount_vr)
            self._get_plans.clear()
            if hasattr(self, "_row_tuples"):
                self._row_tuples.clear()
                self._row_bufs.clear()
        except Exception as exc:
            self._log(_ERROR, f"setFMUstate: the state is refused ({exc}); the instance is "
                      "unchanged")

    # The two hooks below run on the class (pythonfmu calls them on it, not on
    # the instance) and must not log: a message queued from them corrupts
    # pythonfmu 0.7.0's heap (seen as "corrupted double-linked list" at exit in
    # 7 of 8 runs of tests/fmu_driver.py state_refusals, 0 of 8 without).  An
    # invalid state serialises to no bytes; the guard sees the size 0 and
    # refuses it with a message of its own; setting it logs the reason.

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        import numpy as np
        try:
            if not isinstance(state, _Snapshot) or state.invalid is not None:
                return b""
            return encode_state(state.tree, np)
        except Exception:
            return b""

    @staticmethod
    def _fmu_state_from_bytes(data):
        """Decode the bytes (layout, lengths, checksum, JSON, arrays); a
        problem gives an invalid state that carries the reason.  What the
        state holds is checked against the instance when it is set."""
        import numpy as np
        try:
            return _Snapshot(tree=decode_state(bytes(data), np))
        except Exception as exc:
            return _Snapshot(invalid=f"the bytes are refused ({exc})")


class _Selected:
    """A LinearSystem with its outputs in the FMU's order (a view for the stepper)."""

    __slots__ = ("A", "B", "C", "D", "input_source", "input_delays")

    def __init__(self, sys, order):
        self.A, self.B = sys.A, sys.B
        self.C = sys.C[order]
        self.D = sys.D[order]
        self.input_source, self.input_delays = sys.input_source, sys.input_delays


def _select_terms(t, order, fmu_engines, model_engines, ss):
    """The model's mount terms with the outputs in the FMU's order and the
    parameters in the FMU's engine order."""
    import dataclasses
    import numpy as np
    names = ss.mount_parameter_names(fmu_engines)
    pos = {n: i for i, n in enumerate(t.names)}
    perm = np.array([pos[n] for n in names])          # FMU parameter k = model parameter perm[k]
    inv = np.empty_like(perm)
    inv[perm] = np.arange(perm.size)
    return dataclasses.replace(t, names=names, p_ref=t.p_ref[perm],
                               column_param=inv[t.column_param], Ec=t.Ec[order])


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
