"""The shared FMU runner of the harness studies.

Every study that runs ``dist/EnginePylonWing.fmu`` goes through here:

- :func:`fmu_path`      the FMU: ``--fmu PATH`` (``EPW_FMU``), else ``dist/EnginePylonWing.fmu``
  (re)built by ``build_fmu`` when missing or stale (``dist/`` of the checkout, or
  ``./dist`` of the working directory when the harness is installed from a wheel);
- :func:`simulate`      one co-simulation run with fmpy, outputs as a structured array;
- :func:`run_parallel`  independent cases on the machine's cores, results in order;
- :func:`save_mount` / :func:`load_mount`  the JSON parameter file of the FMU's mount
  inputs (what ``tune`` writes and the other studies and users' simulators read).

Time grid and input hold
------------------------
fmpy's co-simulation loop (``fmpy.simulation.simulateCS``) sets the inputs at
``t_k``, calls ``doStep(t_k, h)`` and records the outputs at ``t_k + h``; the
communication step ``h`` is ``output_interval`` (fmpy ignores ``step_size`` for
co-simulation).  The FMU holds each input constant over ``[t_k, t_k + h)``
(zero-order hold, exact discretisation inside).  :func:`simulate` samples every
input signal at the communication points ``t_k = k h`` (linear interpolation of
the samples given) and passes fmpy one row per point, so the value a step holds
is exactly the sample at its start.  A caller that wants the hold to represent a
continuous signal to second order samples it at the step midpoints
``t_k + h/2`` (the studies do).

Parallel runs and BLAS threads
------------------------------
The model's matrices are small (a few hundred states): a multi-threaded
OpenBLAS is slower than one thread on them, and two processes on two cores each
with their own BLAS threads contend badly.  :func:`run_parallel` workers and
:func:`single_blas_thread` therefore pin the BLAS libraries already loaded to
one thread (the ``*_set_num_threads`` entry points of OpenBLAS, found through
``/proc/self/maps``; a no-op where that is not available).

Why one module of about 700 lines: it is the harness's one door to the FMU
(which FMU, built or found; its extraction, cached; a run, through the direct
co-simulation loop or fmpy's; the FMU's log; runs in worker processes with
their BLAS threads pinned), and the studies import nothing else to run it.
The mount file it once held is :mod:`harness.mount_file`.
"""

from __future__ import annotations

import atexit
import collections
import contextlib
import ctypes
import importlib.util
import math
import os
import shutil
import sys
import tempfile
import warnings
import zipfile
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import util as _mp_util
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

import numpy as np
from epw_mmae import __version__ as PACKAGE_VERSION
from epw_mmae.engines import EngineInputs

from .mount_file import (  # the mount file, read and written where it is defined
    MOUNT_FORMAT,
    load_mount,
    mount_header,
    mount_start_values,
    mount_units,
    save_mount,
)
from .progress import progress

__all__ = [
    "FMU_ENV",
    "FMU_NAME",
    "MOUNT_FORMAT",
    "ROOT",
    "FmuRunError",
    "FmuVersionWarning",
    "available_cpus",
    "fmu_parameters",
    "fmu_path",
    "fmu_version",
    "limit_blas_threads",
    "load_mount",
    "mount_header",
    "mount_start_values",
    "mount_units",
    "read_modes",
    "run_parallel",
    "save_mount",
    "simulate",
    "single_blas_thread",
]

ROOT = Path(__file__).resolve().parent.parent
FMU_NAME = "EnginePylonWing.fmu"
FMU_ENV = "EPW_FMU"    # the FMU to run instead of building one (``--fmu PATH`` sets it)
N_MODES_FMU = 20   # calculated parameters modes[1..20].f / .zeta of the FMU


# --------------------------------------------------------------------------
# the FMU file: build when missing or stale
# --------------------------------------------------------------------------

class FmuVersionWarning(UserWarning):
    """The FMU run was built by another version of the model package than
    the one installed."""


def fmu_version(fmu: str | os.PathLike) -> str | None:
    """The ``version`` attribute of the FMU's modelDescription (the model
    package's version it was built with); None when it has none or is not an FMU."""
    try:
        with zipfile.ZipFile(fmu) as z:
            return ET.fromstring(z.read("modelDescription.xml")).get("version")
    except (OSError, KeyError, zipfile.BadZipFile, SyntaxError):
        return None


def _in_checkout() -> bool:
    return (ROOT / "fmu_src" / "EnginePylonWing.py").is_file()


def _dist_dir() -> Path:
    """Where the FMU is built: ``dist/`` of the checkout, else (installed
    from a wheel) ``./dist`` of the working directory."""
    return ROOT / "dist" if _in_checkout() else Path.cwd() / "dist"


def _is_stale(fmu: Path) -> bool:
    if not fmu.is_file():
        return True
    if fmu_version(fmu) != PACKAGE_VERSION:
        return True
    t = fmu.stat().st_mtime_ns
    return any(p.stat().st_mtime_ns > t for p in _build_module().source_files())


@contextlib.contextmanager
def _file_lock(path: Path):
    """An exclusive lock held on ``path`` (fcntl where available, else an
    O_EXCL lock file)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        import fcntl
    except ImportError:       # not POSIX: a lock file created exclusively
        import time
        while True:
            try:
                fd = os.open(str(path) + ".excl", os.O_CREAT | os.O_EXCL | os.O_WRONLY)
                break
            except FileExistsError:
                time.sleep(0.2)
        try:
            yield
        finally:
            os.close(fd)
            os.unlink(str(path) + ".excl")
        return
    with open(path, "a+") as fh:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)


def _build_module():
    """``build_fmu`` beside the ``harness`` package (the checkout's root, or
    site-packages of an installed wheel), loaded as a module."""
    path = ROOT / "build_fmu.py"
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing: cannot build the FMU (reinstall the "
                                "enginepylonwing wheel, or give an FMU with --fmu PATH)")
    spec = importlib.util.spec_from_file_location("_epw_build_fmu", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def fmu_path(build: bool = True) -> Path:
    """The FMU the studies run.

    The file named by the environment variable ``EPW_FMU`` (what ``python -m
    harness ... --fmu PATH`` sets) when given: used as it is, never rebuilt;
    a missing file is an error.  Otherwise ``dist/EnginePylonWing.fmu``: in
    a checkout under its root, installed from a wheel under the working
    directory (``./dist``).  With ``build`` (the default) that FMU is built
    first when it is missing, was built by another version of the model
    package, or is older than any file it is built from
    (``build_fmu.source_files``), by ``build_fmu.build``.  A lock file in
    ``dist/`` serialises builders, and the new FMU is built in a temporary
    folder and moved into place by an atomic rename, so a concurrent reader
    never sees a half-written file; its manifest (``EnginePylonWing.fmu.json``)
    is moved beside it just before.
    """
    given = os.environ.get(FMU_ENV)
    if given:
        fmu = Path(given)
        if not fmu.is_file():
            raise FileNotFoundError(f"{FMU_ENV}={given!r}: no such FMU file (give the path of "
                                    f"an FMU built by build_fmu.py, or leave {FMU_ENV} and "
                                    f"--fmu unset to build one into {_dist_dir()})")
        return fmu
    dist = _dist_dir()
    fmu = dist / FMU_NAME
    if not build or not _is_stale(fmu):
        return fmu
    with _file_lock(dist / f".{FMU_NAME}.lock"):
        if _is_stale(fmu):            # another process may have built it meanwhile
            tmp = Path(tempfile.mkdtemp(prefix=".build-", dir=dist))
            try:
                built = Path(_build_module().build(tmp))
                # the manifest first, so that the new FMU never stands beside an old one
                manifest = built.with_name(built.name + ".json")
                if manifest.is_file():
                    os.replace(manifest, fmu.with_name(fmu.name + ".json"))
                os.replace(built, fmu)
            finally:
                shutil.rmtree(tmp, ignore_errors=True)
    return fmu


def _warn_version(path: Path, built: str | None) -> None:
    if built != PACKAGE_VERSION:
        warnings.warn(FmuVersionWarning(
            f"{path} was built by version {built!r} of the model package epw_mmae, the "
            f"installed one is {PACKAGE_VERSION!r}: the FMU runs its own copy, so its results "
            "may differ from this harness's model (rebuild it: python build_fmu.py, or delete "
            "it to have the harness build it)"), stacklevel=3)


# --------------------------------------------------------------------------
# one extraction per FMU file and process
# --------------------------------------------------------------------------

_EXTRACTED: dict = {}


def _cleanup(d: str, pid: int) -> None:
    if os.getpid() == pid:            # not in forked children
        shutil.rmtree(d, ignore_errors=True)


def _extracted(path: Path):
    """(unzip folder, model description) of an FMU, extracted once per
    process and file version."""
    from fmpy import extract, read_model_description

    path = Path(path).resolve()
    st = path.stat()
    key = (str(path), st.st_mtime_ns, st.st_size)
    hit = _EXTRACTED.get(key)
    if hit is None:
        md = read_model_description(str(path), validate=True)
        _warn_version(path, md.version)
        d = tempfile.mkdtemp(prefix="epw_fmu_")
        extract(str(path), unzipdir=d)
        # removed at exit: atexit in the main process, a multiprocessing
        # finaliser in pool workers (they leave through os._exit, which skips
        # atexit but runs the finalisers first)
        atexit.register(_cleanup, d, os.getpid())
        _mp_util.Finalize(None, _cleanup, args=(d, os.getpid()), exitpriority=100)
        hit = _EXTRACTED[key] = (d, md)
    return hit


# --------------------------------------------------------------------------
# mount inputs and parameters <-> FMU variables
# --------------------------------------------------------------------------

def fmu_parameters(ac, aircraft: str | os.PathLike | None = None) -> dict[str, Any]:
    """The FMU parameters that reproduce aircraft ``ac`` (read from the file
    ``aircraft``, or the built-in example when None): the FMU's start values
    of ``fuel_fraction``, ``n_modes`` and the engine offsets come from the
    built-in example and override the file's, so they are all set here."""
    p: dict[str, Any] = {"aircraft": "" if not aircraft else str(Path(aircraft).resolve()),
                         "fuel_fraction": float(ac.fuel_fraction), "n_modes": int(ac.n_modes)}
    for e in ac.engines:
        p[f"{e.name}.l_x1"] = float(e.l_x1)
        p[f"{e.name}.l_x2"] = float(e.l_x2)
    return p


# --------------------------------------------------------------------------
# simulation
# --------------------------------------------------------------------------

def _input_array(md, n: int, step: float, inputs: Mapping[str, tuple]):
    """The input table of a run: ``time`` and a column per input given,
    in the modelDescription's order.  The inputs not given are not in it:
    they keep their start values (set once, as fmpy does with a table
    that lacks them), so a step sets only what moves: the same results to
    the bit, and a turbulence step of 47 us instead of 55 us with a table
    of every input (the 26 constant mount inputs set again each step)."""
    names = [v.name for v in md.modelVariables if v.causality == "input"]
    problems = [f"inputs: {k!r} is not an input of the FMU (inputs: {names})"
                for k in inputs if k not in names]
    cols = [nm for nm in names if nm in inputs]
    t = np.arange(n + 1) * step
    arr = np.zeros(n + 1, dtype=[("time", float)] + [(nm, float) for nm in cols])
    arr["time"] = t
    for nm in cols:
        try:
            ti, vi = inputs[nm]
            ti = np.asarray(ti, float).reshape(-1)
            vi = np.asarray(vi, float).reshape(-1)
        except (TypeError, ValueError):
            problems.append(f"inputs[{nm!r}]: expected a pair (t, values) of 1-D arrays")
            continue
        if ti.shape != vi.shape or ti.size == 0:
            problems.append(f"inputs[{nm!r}]: t and values differ in length or are empty")
        elif not (np.all(np.isfinite(ti)) and np.all(np.isfinite(vi))):
            problems.append(f"inputs[{nm!r}]: t or values are not finite")
        elif ti.size > 1 and np.any(np.diff(ti) <= 0.0):
            problems.append(f"inputs[{nm!r}]: t must increase strictly")
        else:
            arr[nm] = np.interp(t, ti, vi)   # held beyond the ends
    if problems:
        raise ValueError("simulate:\n  - " + "\n  - ".join(problems))
    return arr


def simulate(stop_time: float, step: float, outputs: Sequence[str],
             inputs: Mapping[str, tuple] | None = None, parameters: Mapping[str, Any] | None = None,
             mount: Mapping[str, EngineInputs] | None = None,
             fmu: str | os.PathLike | None = None) -> np.ndarray:
    """One co-simulation run of the FMU with fmpy.

    Parameters
    ----------
    stop_time : float
        End time [s], a whole number of steps (start time 0).
    step : float
        Communication step h [s] (fmpy's ``output_interval``); the outputs
        are recorded at ``k h``.
    outputs : sequence of str
        FMU variables to record (outputs, or calculated parameters such as
        ``modes[1].f``).
    inputs : mapping, optional
        Input name -> ``(t, values)``: sampled at ``t_k = k h`` (linear
        interpolation, held beyond the ends) and held by the FMU over each
        step.  Inputs not given stay at their start values (``mount`` for
        the mount inputs).
    parameters : mapping, optional
        Start values of parameters (``V``, ``rho``, ``on_ground``,
        ``fuel_fraction``, ``n_modes``, ``aircraft``, ``outer.l_x1``, ...),
        see :func:`fmu_parameters`.
    mount : mapping, optional
        Engine name -> EngineInputs: the 13 mount inputs of each engine as
        constant start values.
    fmu : path, optional
        The FMU file (default: :func:`fmu_path`).

    Returns
    -------
    numpy structured array
        Fields ``time`` [s] and the outputs, one row per communication
        point (``stop_time / step + 1`` rows).
    """
    from fmpy import simulate_fmu

    problems = []
    if not (math.isfinite(step) and step > 0.0):
        problems.append(f"step: {step!r} (allowed: finite, > 0 s)")
    if not (math.isfinite(stop_time) and stop_time > 0.0):
        problems.append(f"stop_time: {stop_time!r} (allowed: finite, > 0 s)")
    if problems:
        raise ValueError("simulate:\n  - " + "\n  - ".join(problems))
    n = round(stop_time / step)
    if n < 1 or abs(n * step - stop_time) > 1e-9 * max(1.0, stop_time):
        raise ValueError(f"simulate: stop_time {stop_time!r} s is not a whole number of steps "
                         f"{step!r} s")
    path = Path(fmu) if fmu is not None else fmu_path()
    unzipdir, md = _extracted(path)
    known = {v.name: v for v in md.modelVariables}
    outputs = list(outputs)
    bad = [o for o in outputs if o not in known]
    params = dict(parameters or {})
    bad_p = [k for k in params if k not in known or known[k].causality != "parameter"]
    if bad or bad_p:
        msg = []
        if bad:
            msg.append(f"outputs {bad!r} are not variables of the FMU")
        if bad_p:
            msg.append(f"parameters {bad_p!r} are not parameters of the FMU")
        raise ValueError("simulate: " + "; ".join(msg))
    mount_sv = mount_start_values(mount) if mount else {}
    bad_m = [k for k in mount_sv if k not in known]
    if bad_m:
        raise ValueError(f"simulate: mount inputs {bad_m!r} are not inputs of the FMU")
    start_values = {**params, **mount_sv}
    arr = _input_array(md, n, step, inputs) if inputs else None
    log = _FmuLog(path)
    try:
        res = _simulate_cs(unzipdir, md, n, step, start_values, arr, outputs, log)
        if res is None:          # not a run the direct loop takes: fmpy's own
            res = simulate_fmu(str(unzipdir), model_description=md, fmi_type="CoSimulation",
                               start_time=0.0, stop_time=n * step, output_interval=step,
                               start_values=start_values, input=arr, output=outputs,
                               logger=log)
    except Exception as exc:
        if type(exc).__name__ != "FMICallException":
            raise
        raise FmuRunError(str(exc), path, log.lines) from None
    res = np.asarray(res)
    if len(res) < n + 1:
        # fmpy ends the run quietly when a step returns fmi2Discard
        t_end = float(res["time"][-1]) if len(res) else 0.0
        raise FmuRunError(f"the FMU stopped at t = {t_end:g} s of {n * step:g} s (a step "
                          "returned fmi2Discard)", path, log.lines)
    return res


def _simulate_cs(unzipdir, md, n: int, step: float, start_values, arr, outputs, log):
    """fmpy's co-simulation loop (``fmpy.simulation.simulateCS``) for the
    runs the studies make, without its per-step interpolation, event search
    and recorder: the same FMI calls with the same arguments, so the same
    results to the bit.

    What fmpy does and this repeats: set-up and start values as
    ``simulate_fmu``; at t_k = k h (``0.0 + k * h``) one ``fmi2SetReal`` of
    every input with row k of ``arr`` (fmpy's linear interpolation at a
    sample time is that row exactly: weights 0 and 1), ``fmi2DoStep(t_k,
    t_(k+1) - t_k)``, then ``fmi2GetReal`` of the outputs at t_(k+1).
    Returns None, for fmpy's own loop, when the run has more than that:
    inputs or outputs that are not continuous Reals, or input events
    (repeated sample times); a step that returns fmi2Discard ends the
    record there, as in fmpy.
    """
    from fmpy import instantiate_fmu
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import fmi2Real, fmi2True, fmi2ValueReference
    from fmpy.simulation import (
        apply_start_values,
        settable_in_initialization_mode,
        settable_in_instantiated,
    )

    var = {v.name: v for v in md.modelVariables}
    # the recorded columns as fmpy's Recorder orders them: each variable once,
    # in the order of the modelDescription
    wanted = set(outputs)
    outputs = [v.name for v in md.modelVariables if v.name in wanted and v.name != "time"]
    if md.fmiVersion != "2.0" or any(var[o].type != "Real" for o in outputs):
        return None
    in_vars = []
    if arr is not None:
        in_vars = [v for v in md.modelVariables if v.causality == "input"
                   and v.name in arr.dtype.names]
        if any(v.type != "Real" or v.variability in ("discrete", "tunable") for v in in_vars):
            return None
        if len(arr) > 1 and np.any(np.diff(arr["time"]) == 0.0):
            return None
        if len(in_vars) != len(arr.dtype.names) - 1:
            return None
    fmu = instantiate_fmu(unzipdir, md, "CoSimulation", False, False, log, None, None, False,
                          False, None, True)
    fn = getattr(fmu, "_functions", None)
    if not fn or "fmi2DoStep" not in fn:           # another fmpy: its own loop
        fmu.freeInstance()
        return None
    # no try/finally: after a failed call the instance is left as fmpy leaves
    # it (an FMU that returned fmi2Fatal may not even be freed)
    experiment = md.defaultExperiment
    tol = (float(experiment.tolerance) if experiment is not None and
           experiment.tolerance is not None else None)
    stop = float(n * step)
    fmu.setupExperiment(tolerance=tol, startTime=0.0, stopTime=stop)
    sv = dict(start_values)
    sv = apply_start_values(fmu, md, sv, settable=settable_in_instantiated)
    fmu.enterInitializationMode()
    sv = apply_start_values(fmu, md, sv, settable=settable_in_initialization_mode)
    if sv:
        raise ValueError("The start values for the following variables could not be set: "
                         + ", ".join(sv.keys()))
    comp = fmu.component
    set_real, do_step, get_real = (fn["fmi2SetReal"], fn["fmi2DoStep"], fn["fmi2GetReal"])
    n_in = len(in_vars)
    vr_in = (fmi2ValueReference * n_in)(*[v.valueReference for v in in_vars])
    val_in = (fmi2Real * n_in)()
    table = (np.column_stack([np.asarray(arr[v.name], float) for v in in_vars])
             if n_in else None)
    n_out = len(outputs)
    vr_out = (fmi2ValueReference * n_out)(*[var[o].valueReference for o in outputs])
    val_out = (fmi2Real * n_out)()
    rec = np.empty((n + 1, n_out))
    times = np.empty(n + 1)

    def check(name, status):
        if status > 1:
            raise FMICallException(function=name, status=status)

    if n_in:
        val_in[:] = table[0].tolist()
        check("fmi2SetReal", set_real(comp, vr_in, n_in, val_in))
    fmu.exitInitializationMode()
    check("fmi2GetReal", get_real(comp, vr_out, n_out, val_out))
    rec[0] = val_out[:]
    times[0] = 0.0
    t = 0.0
    k_end = n
    rows = table.tolist() if n_in else None
    for k in range(n):
        t_next = 0.0 + (k + 1) * step
        if n_in:
            val_in[:] = rows[k]
            check("fmi2SetReal", set_real(comp, vr_in, n_in, val_in))
        st = do_step(comp, t, t_next - t, fmi2True)
        if st == 2:                           # fmi2Discard: the record ends here
            k_end = k
            break
        check("fmi2DoStep", st)
        t = t_next
        check("fmi2GetReal", get_real(comp, vr_out, n_out, val_out))
        rec[k + 1] = val_out[:]
        times[k + 1] = t
    fmu.terminate()
    fmu.freeInstance()
    res = np.zeros(k_end + 1, dtype=[("time", float)] + [(o, float) for o in outputs])
    res["time"] = times[:k_end + 1]
    for j, o in enumerate(outputs):
        res[o] = rec[:k_end + 1, j]
    return res


class FmuRunError(RuntimeError):
    """The FMU refused a run: an FMI call returned an error (or a step was
    discarded), with the FMU's own log lines.

    Attributes
    ----------
    reason : str
        The FMI call and its status, in words.
    fmu : Path
    log : list of str
        The FMU's log messages of the run, ``[STATUS] message``.
    """

    def __init__(self, reason: str, fmu, log=()):
        self.reason, self.fmu, self.log = reason, Path(fmu), list(log)
        text = f"the FMU {self.fmu.name} refused the run: {reason}"
        if self.log:
            text += "\n  FMU log:\n    " + "\n    ".join(self.log[-20:])
        super().__init__(text)

    def __reduce__(self):
        return type(self), (self.reason, str(self.fmu), self.log)


class _FmuLog:
    """The logger given to the FMU: keeps its messages (the last 200) and
    shows warnings on stderr as they come (fmpy's own logger prints to stdout,
    where a study writes its JSON summary); errors and discards end the run
    and come with :class:`FmuRunError`."""

    _LABELS = ("OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING")

    def __init__(self, fmu: Path):
        self.fmu = fmu
        self.lines: collections.deque[str] = collections.deque(maxlen=200)

    def __call__(self, component, instance_name, status, category, message):
        label = self._LABELS[status] if 0 <= status < len(self._LABELS) else str(status)
        text = message.decode("utf-8", "replace") if isinstance(message, bytes) else str(message)
        line = f"[{label}] {text}"
        self.lines.append(line)
        if status == 1:
            print(f"{self.fmu.name}: {line}", file=sys.stderr, flush=True)


def read_modes(parameters: Mapping[str, Any] | None = None,
               mount: Mapping[str, EngineInputs] | None = None,
               fmu: str | os.PathLike | None = None) -> list[tuple[float, float]]:
    """The FMU's calculated parameters ``modes[k].f`` [Hz], ``modes[k].zeta``
    [1] (k = 1..20, sorted by frequency; the FMU reports 0 past its last
    mode, those are dropped), from a one-step run."""
    names = [f"modes[{k}].{q}" for k in range(1, N_MODES_FMU + 1) for q in ("f", "zeta")]
    r = simulate(0.01, 0.01, names, parameters=parameters, mount=mount, fmu=fmu)
    out = []
    for k in range(1, N_MODES_FMU + 1):
        f = float(r[f"modes[{k}].f"][0])
        if f > 0.0:
            out.append((f, float(r[f"modes[{k}].zeta"][0])))
    return out


# --------------------------------------------------------------------------
# parallel cases
# --------------------------------------------------------------------------

def available_cpus() -> int:
    """Cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _blas_libraries():
    """(library, set, get) of the OpenBLAS builds loaded in this process."""
    libs = []
    try:
        with open("/proc/self/maps") as fh:
            paths = sorted({ln.split()[-1] for ln in fh if "openblas" in ln.lower()
                            and ln.split()[-1].startswith("/")})
    except OSError:
        return libs
    for p in paths:
        try:
            lib = ctypes.CDLL(p)
        except OSError:
            continue
        for sfx in ("", "64_", "_64_"):
            for base in ("openblas", "scipy_openblas"):
                s = getattr(lib, f"{base}_set_num_threads{sfx}", None)
                g = getattr(lib, f"{base}_get_num_threads{sfx}", None)
                if s is not None and g is not None:
                    s.argtypes, g.restype = [ctypes.c_int], ctypes.c_int
                    libs.append((p, s, g))
                    break
            else:
                continue
            break
    return libs


def limit_blas_threads(n: int = 1) -> dict:
    """Set the loaded OpenBLAS libraries to ``n`` threads; returns the
    previous counts (library path -> threads) for restoring."""
    prev = {}
    for p, s, g in _blas_libraries():
        try:
            prev[p] = int(g())
            s(int(n))
        except Exception:   # best effort: thread control is an optimisation
            pass
    os.environ["OPENBLAS_NUM_THREADS"] = str(n)   # for processes started from here
    return prev


@contextlib.contextmanager
def single_blas_thread():
    """Run the block with one BLAS thread (restored afterwards)."""
    env = os.environ.get("OPENBLAS_NUM_THREADS")
    prev = limit_blas_threads(1)
    try:
        yield
    finally:
        for p, s, _ in _blas_libraries():
            if p in prev:
                try:
                    s(prev[p])
                except Exception:
                    pass
        if env is None:
            os.environ.pop("OPENBLAS_NUM_THREADS", None)
        else:
            os.environ["OPENBLAS_NUM_THREADS"] = env


def _worker_init():
    limit_blas_threads(1)


def run_parallel(fn: Callable[[Any], Any], cases: Iterable[Any], processes: int | None = None,
                 desc: str = "") -> list:
    """``[fn(c) for c in cases]`` on a process pool, results in the order of
    ``cases``.

    Parameters
    ----------
    fn : callable
        A module-level function (it is pickled to the workers).
    cases : iterable
        Arguments, one call each (picklable).
    processes : int, optional
        Worker processes (default: the cores available); 1 runs inline.
    desc : str
        Label of the progress display (:func:`harness.progress.progress` on stderr, shown for more than 4
        cases).

    The first exception raised by a case cancels the pending ones and is
    raised here.
    """
    cases = list(cases)
    if not cases:
        return []
    processes = available_cpus() if processes is None else int(processes)
    processes = max(1, min(processes, len(cases)))
    show = len(cases) > 4
    if processes == 1:
        out = []
        for c in progress(cases, desc=desc, disable=not show, leave=False, unit="case"):
            out.append(fn(c))
        return out
    results: list = [None] * len(cases)
    ex = ProcessPoolExecutor(max_workers=processes, initializer=_worker_init)
    try:
        futs = {ex.submit(fn, c): i for i, c in enumerate(cases)}
        with progress(total=len(cases), desc=desc, disable=not show, leave=False,
                      unit="case") as bar:
            for f in as_completed(futs):
                results[futs[f]] = f.result()
                bar.update()
    except BaseException:
        ex.shutdown(wait=False, cancel_futures=True)
        raise
    ex.shutdown(wait=True)
    return results
