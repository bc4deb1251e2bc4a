"""The FMU's behaviour without FMI: variables, phases, the model and its stepper.

:class:`Component` is what the pythonfmu slave (``fmu_src/EnginePylonWing.py``)
adapts to FMI 2.0, usable and testable on its own.  It holds the value of
every variable of :func:`epw_mmae.interface.fmu_variables` (the value
reference of a variable is its position), builds the model at the end of
initialisation (:func:`configure`), steps it and computes the outputs when
they are read.

Problems are never raised to the caller: each is reported through the
``log(level, message)`` callback with the level it means, ``"info"`` (a
note, e.g. why a step was slow; the call succeeded), ``"warning"``,
``"discard"`` (the step was refused, nothing changed) or ``"error"`` (the
call was refused, nothing changed; after a failed initialisation the
component is in the ``error`` phase).  The FMU maps the levels to FMI
statuses.

Phases: ``instantiated`` → (``enter_initialization``) ``initialisation``
→ (``exit_initialization``) ``run`` → (``terminate``) ``terminated``;
``error`` after a failed initialisation; :meth:`Component.reset` back to
``instantiated`` with the start values.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from . import aircraft as aircraft_mod
from . import interface as iface
from . import limits, stepping
from . import statespace as ss

__all__ = [
    "DISCARD",
    "ERROR",
    "INFO",
    "PHASES",
    "WARNING",
    "Component",
    "Configuration",
    "ConfigurationError",
    "configure",
]

INFO, WARNING, DISCARD, ERROR = "info", "warning", "discard", "error"
PHASES = ("instantiated", "initialisation", "run", "error", "terminated")
_CONVERT = {"Real": float, "Integer": int, "Boolean": bool, "String": str}
_FILL = {"Real": math.nan, "Integer": 0, "Boolean": False, "String": ""}
_PLANS_MAX = 64          # cached get/set plans (distinct value-reference lists) per instance
_STRING_MAX = 4096       # longest String value a saved state may carry [characters]
#: [s] the DefaultExperiment's step size: discretised during the initialisation,
#: so that a host stepping at it has no costly first step
DEFAULT_STEP = float(iface.DEFAULT_EXPERIMENT["stepSize"])


class ConfigurationError(ValueError):
    """Parameters that do not make a model; ``problems`` holds one line each."""

    def __init__(self, problems: Sequence[str]):
        self.problems = list(problems)
        super().__init__("; ".join(self.problems))


@dataclass(frozen=True)
class Configuration:
    """What the FMU builds from its parameters and start mount.

    Attributes
    ----------
    model : AeroelasticModel
    system : LinearSystem
        The state space at the start mount with the FMU's outputs
        (:func:`epw_mmae.interface.fmu_outputs`), in their order.
    terms : MountTerms
        Its mount terms, parameters in the FMU's order
        (``mount_parameter_names(interface.ENGINES)``).
    notes : tuple of str
        Warnings for the user (parameters that override the aircraft file, a
        mount that differs from the file's).
    fingerprint : str
        :func:`model_fingerprint` of the configuration: which model a saved
        state belongs to (the same on every machine).
    modes : tuple of (float, float)
        ``(f [Hz], zeta [1])`` of the first :data:`interface.N_MODES_OUT`
        coupled modes at the start mount, (0, 0) past the last.
    growth : float
        Largest real part of the eigenvalues at the start mount [1/s]
        (the neutral rigid-body roots excluded); > 0: unstable.
    unstable : str or None
        Why the configuration is unstable (flutter or divergence), if it is.
    """

    model: object
    system: ss.LinearSystem
    terms: ss.MountTerms
    notes: tuple
    fingerprint: str
    modes: tuple
    growth: float
    unstable: str | None

    def stepper(self, t0: float = 0.0) -> stepping.DiscreteStepper:
        """A stepper at rest at ``t0`` [s] at the start mount, with the mount
        live, its discretisation at :data:`DEFAULT_STEP` already computed."""
        model, engines, names = self.model, iface.ENGINES, self.system.output_names

        def rebuild(q):
            return model.system(ss.mount_inputs(q, engines)).select_outputs(names)

        st = stepping.DiscreteStepper(self.system, iface.PHYSICAL_INPUTS, t0=t0,
                                      terms=self.terms, rebuild=rebuild)
        # the matrix exponential of the first step, done here in the initialisation
        # (the native FMU does the same): the same numbers as at the first step
        st.discretisation(DEFAULT_STEP)
        return st


def _range_text(var) -> str:
    rng = f"{var.min:g} .. {var.max:g}" if var.max is not None else f">= {var.min:g}"
    return rng + (f" {var.unit}" if var.unit and var.unit != "1" else "")


def _mount_out_of_range(variables, mount: Sequence[float]) -> list[str]:
    """``"<name> = <value> is out of range (allowed: ...)"`` for each mount
    input (``mount_parameter_names(interface.ENGINES)`` order) outside its range."""
    by_name = {v.name: v for v in variables}
    return [f"{name} = {v!r} is out of range (allowed: {_range_text(by_name[name])})"
            for name, v in zip(ss.mount_parameter_names(iface.ENGINES), mount)
            if not (by_name[name].min <= v <= by_name[name].max)]


def check_parameters(params: Mapping, mount: Sequence[float], variables) -> list[str]:
    """Problems with the FMU's parameters and start mount (one line each)."""
    by_name = {v.name: v for v in variables}
    case = "ground" if params["on_ground"] else "flight"
    problems = limits.check_flight_condition(case, params["V"], params["rho"],
                                             v_min_flight=limits.V_MIN_FLIGHT,
                                             a_inf=params["a_inf"])
    for name in ("fuel_fraction", "n_modes") + tuple(f"{e}.{k}" for e in iface.ENGINES
                                                     for k in ("l_x1", "l_x2")):
        var, v = by_name[name], params[name]
        ok = (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
              and var.min <= v and (var.max is None or v <= var.max))
        if not ok:
            problems.append(f"{name}: {v!r} is out of range (allowed: {_range_text(var)})")
    problems += ["mount input " + m for m in _mount_out_of_range(variables, mount)]
    return problems


def configure(params: Mapping, mount: Sequence[float], variables=None,
              default_aircraft: str | None = None) -> Configuration:
    """Build the FMU's model for its parameters and start mount.

    Parameters
    ----------
    params : mapping
        The FMU's parameters by name (``V`` [m/s], ``rho`` [kg/m3],
        ``a_inf`` [m/s], ``on_ground``, ``fuel_fraction`` [1], ``n_modes``, ``aircraft`` (a
        path or ""), ``<engine>.l_x1``, ``<engine>.l_x2`` [m]).
    mount : sequence of float
        The mount inputs in the order of ``mount_parameter_names(interface.ENGINES)``
        [N/m, N m/rad; N s/m, N m s/rad; N m s].
    variables : tuple of Variable, optional
        The FMU's variables (their ranges); default those of the built-in example.
    default_aircraft : str, optional
        The aircraft file an empty ``aircraft`` parameter means (the file
        embedded in the FMU's resources, ``build_fmu.py --aircraft``); None:
        the built-in example.

    Raises
    ------
    ConfigurationError
        Every problem found, one line each (the aircraft file's problems
        prefixed by its path).
    """
    if variables is None:
        variables = iface.fmu_variables(aircraft_mod.example_aircraft())
    p = [float(v) for v in mount]
    problems = check_parameters(params, p, variables)
    if problems:
        raise ConfigurationError(problems)
    path = params["aircraft"] or default_aircraft or ""
    try:
        ac = aircraft_mod.load_aircraft(path or None)
    except aircraft_mod.AircraftError as exc:
        raise ConfigurationError([f"aircraft {path!r}: {m}" for m in exc.problems]) from None
    if set(ac.engine_names) != set(iface.ENGINES):
        raise ConfigurationError([(f"aircraft {path!r}: engines {sorted(ac.engine_names)!r} (this "
                                  f"FMU needs exactly the engines {list(iface.ENGINES)!r})")])
    notes = _file_notes(params, p, ac, path) if path else []
    case = "ground" if params["on_ground"] else "flight"
    a_inf = float(params["a_inf"])
    mach_note = limits.mach_warning(params["V"], a_inf) if case == "flight" else None
    if mach_note:
        notes.append(mach_note)
    try:
        ac = _with_parameters(ac, params)
        model = ss.build_model(ac, case=case, V=float(params["V"]), rho=float(params["rho"]),
                               a_inf=a_inf)
    except aircraft_mod.AircraftError as exc:
        raise ConfigurationError([f"aircraft {path!r}: {m}" if path else m
                                  for m in exc.problems]) from None
    names = [c.name for c in iface.fmu_outputs()]
    start = ss.mount_inputs(p, iface.ENGINES)
    full = model.system(start)
    try:
        system = full.select_outputs(names)
    except KeyError as exc:
        raise ConfigurationError([f"the model has {exc.args[0]}"]) from None
    rows = [full.output_names.index(n) for n in names]
    terms = model.mount_terms(start).select(rows, ss.mount_parameter_names(iface.ENGINES))
    fingerprint = model_fingerprint(ac, case, float(params["V"]), float(params["rho"]), p, names,
                                    a_inf=a_inf)
    modes = model.modes(start, f_max_hz=None)
    table = tuple((float(modes[k].f_hz), float(modes[k].zeta)) if k < len(modes) else (0.0, 0.0)
                  for k in range(iface.N_MODES_OUT))
    unstable = None
    growth = float(model.max_growth_rate(start))
    if growth > 0.0:
        which = ", ".join(f"{m.label} ({m.f_hz:.3g} Hz, zeta = {m.zeta:.3g})"
                          for m in modes if m.zeta < 0.0) or "a non-oscillatory root"
        unstable = (f"unstable at V = {params['V']!r} m/s: an eigenvalue has Re = {growth:.4g} "
                    f"1/s > 0 ({which}); the response grows without bound (flutter or "
                    "divergence)")
    return Configuration(model, system, terms, tuple(notes), fingerprint, table, growth,
                         unstable)


def _with_parameters(ac, params: Mapping):
    """The aircraft with the FMU's parameters over its file's values."""
    return aircraft_mod.with_overrides(
        ac, fuel_fraction=float(params["fuel_fraction"]), n_modes=int(params["n_modes"]),
        engines={e: {k: float(params[f"{e}.{k}"]) for k in ("l_x1", "l_x2")}
                 for e in iface.ENGINES})


def start_fingerprint(variables=None, default_aircraft: str | None = None) -> str:
    """:func:`model_fingerprint` of the model the FMU builds from its start
    values (a host that changes nothing), without building it: what the
    Python FMU's GUID is made from.

    ``variables``: the FMU's variables (default those of the built-in
    example, whose ``aircraft`` start is "": the example).
    ``default_aircraft``: the file an empty ``aircraft`` means (see
    :func:`configure`).
    """
    if variables is None:
        variables = iface.fmu_variables(aircraft_mod.example_aircraft())
    start = {v.name: v.start for v in variables}
    params = {v.name: v.start for v in variables if v.causality == "parameter"}
    mount = [float(start[n]) for n in ss.mount_parameter_names(iface.ENGINES)]
    ac = _with_parameters(
        aircraft_mod.load_aircraft(params["aircraft"] or default_aircraft or None), params)
    case = "ground" if params["on_ground"] else "flight"
    return model_fingerprint(ac, case, float(params["V"]), float(params["rho"]), mount,
                             [c.name for c in iface.fmu_outputs()],
                             a_inf=float(params["a_inf"]))


def model_fingerprint(ac, case: str, V: float, rho: float, mount: Sequence[float],
                      outputs: Sequence[str], a_inf: float = limits.A_INF_DEFAULT) -> str:
    """SHA-256 (hex) of what defines the FMU's model: the model package's
    version, every value of the aircraft (after the parameter overrides), the
    case, ``V`` [m/s], ``rho`` [kg/m^3], ``a_inf`` [m/s], the start mount and
    the outputs.

    Made from the inputs, not from the matrices: the matrices of one
    configuration agree across CPUs, BLAS kernels and thread counts to
    round-off (``tests/test_determinism.py``), not to the bit, so a
    fingerprint of their bytes would tell one model apart from itself on
    another machine.  ``repr`` of the frozen aircraft dataclass and of floats
    is the same on every platform.
    """
    from . import __version__

    h = hashlib.sha256()
    h.update(json.dumps([__version__, repr(ac), case, repr(float(V)), repr(float(rho)),
                         repr(float(a_inf)), [repr(float(x)) for x in mount],
                         list(outputs)]).encode())
    return h.hexdigest()


def _file_notes(params, p, ac, path) -> list[str]:
    """Where the parameters and the mount inputs differ from the aircraft file's."""
    pairs = [("fuel_fraction", ac.fuel_fraction), ("n_modes", ac.n_modes)]
    pairs += [(f"{e}.{k}", getattr(ac.engine(e), k)) for e in iface.ENGINES
              for k in ("l_x1", "l_x2")]
    notes = [f"parameter {n} = {params[n]!r} overrides {f!r} of the aircraft file {path!r}"
             for n, f in pairs if f != params[n]]
    names = ss.mount_parameter_names(iface.ENGINES)
    file_p = ss.mount_vector(ss.preset_inputs(ac, "original"), iface.ENGINES)
    diff = [f"{n} = {v!r} (file: {f!r})" for n, v, f in zip(names, p, file_p) if v != f]
    if diff:
        notes.append(f"the mount inputs differ from the mount of the aircraft file {path!r}: "
                     + ", ".join(diff[:6])
                     + (f" and {len(diff) - 6} more" if len(diff) > 6 else "") + "; the inputs apply")
    return notes


class Component:
    """The FMU's variables and behaviour (see the module docstring).

    Parameters
    ----------
    log : callable
        ``log(level, message)``, level ``"info"``, ``"warning"``, ``"discard"`` or
        ``"error"``.
    default_aircraft : str, optional
        The aircraft file an empty ``aircraft`` parameter means, whose
        settings and mount are the start values: the file embedded in the
        FMU (its absolute path in the unpacked resources; the FMU built
        with ``build_fmu.py --aircraft``).  None: the built-in example.
    embedded : str, optional
        That file's name in the FMU (``"aircraft/<name>.toml"``), for the
        ``aircraft`` parameter's description.

    Notes
    -----
    A default aircraft that cannot be read (the FMU's resources changed
    after the build, which validated it) leaves the example's start values;
    initialisation with an empty ``aircraft`` then fails with the file's
    problems.
    """

    def __init__(self, log: Callable[[str, str], None], default_aircraft: str | None = None,
                 embedded: str | None = None):
        self._log = log
        self.default_aircraft = default_aircraft or None
        defaults = None
        if self.default_aircraft is not None:
            try:
                defaults = aircraft_mod.load_aircraft(self.default_aircraft)
            except aircraft_mod.AircraftError:
                defaults = None          # reported by configure at initialisation
        if defaults is None:
            defaults = aircraft_mod.example_aircraft()
        self.variables = vs = iface.fmu_variables(defaults, embedded if self.default_aircraft
                                                  else None)
        self.index = {v.name: i for i, v in enumerate(vs)}
        self._param_vr = [i for i, v in enumerate(vs) if v.causality == "parameter"]
        self._calc_vr = [i for i, v in enumerate(vs) if v.causality == "calculatedParameter"]
        self._phys_vr = [self.index[n] for n in iface.PHYSICAL_INPUTS]
        self._mount_vr = [self.index[n] for n in ss.mount_parameter_names(iface.ENGINES)]
        self.out_vr0 = self.index[iface.fmu_outputs()[0].name]
        self.n_out = len(iface.fmu_outputs())
        self._mode_vr0 = self.out_vr0 + self.n_out
        bounds = iface.physical_input_bounds()
        self._phys_lo = [bounds[n][0] for n in iface.PHYSICAL_INPUTS]
        self._phys_hi = [bounds[n][1] for n in iface.PHYSICAL_INPUTS]
        self._pm_lo = np.array([vs[vr].min for vr in self._mount_vr], float)
        self._pm_hi = np.array([vs[vr].max for vr in self._mount_vr], float)
        # value reference of an input -> k >= 0: physical input k; -1 - j: mount input j
        self._slot = {vr: k for k, vr in enumerate(self._phys_vr)}
        self._slot.update({vr: -1 - j for j, vr in enumerate(self._mount_vr)})
        self._ybuf = np.zeros(self.n_out)
        self.reset()

    def reset(self) -> None:
        """Back to ``instantiated`` with every variable at its start value."""
        self.values = [v.start for v in self.variables]
        self.phase = "instantiated"
        self.problems: list[str] = []
        self.t0 = 0.0
        self.stepper = None
        self.config: Configuration | None = None
        self._time_warned = False
        self._slow_said: set[str] = set()     # why a step was slow, said once each
        self._u = [float(self.values[vr]) for vr in self._phys_vr]   # stepper order
        self._u_bad = self._bad_inputs()
        self._pm = np.array([self.values[vr] for vr in self._mount_vr], float)
        self._pm_dirty: set[int] = set()
        self._ydirty = True
        self._get_plans: dict = {}
        self._set_plans: dict = {}
        # the model built in initialisation for a get of a calculated parameter:
        # (the parameters and mount it was built for, the Configuration)
        self._early: tuple | None = None
        # the mount the configuration was built with (the inputs may have moved on)
        self._config_mount: list | None = None

    # ------------------------------------------------------------------ variables
    def bad_vr(self, vr, want: str) -> str | None:
        """Why ``vr`` is not the value reference of a ``want`` variable (None: it is)."""
        n = len(self.variables)
        if not isinstance(vr, int) or isinstance(vr, bool):
            return f"value reference {vr!r} is not an integer"
        if not 0 <= vr < n:
            return (f"value reference {vr & 0xFFFFFFFF} is not a variable of this FMU (value "
                    f"references 0 .. {n - 1})")
        v = self.variables[vr]
        if v.type != want:
            return f"value reference {vr} ({v.name}) is {v.type}, not {want}"
        return None

    def value(self, vr: int):
        """The value of variable ``vr`` (outputs computed now if needed)."""
        if self.out_vr0 <= vr < self._mode_vr0:
            if self._ydirty:
                self._refresh_outputs()
            return float(self._ybuf[vr - self.out_vr0])
        v = self.values[vr]
        if v is None:               # a calculated parameter before the model is built
            return self._calculated_value(vr)
        return v

    def _config_key(self) -> tuple:
        return tuple(sorted(self.params().items())), tuple(self._pm.tolist())

    def _calculated_value(self, vr: int) -> float:
        """A calculated parameter (modes[k].f / .zeta) before
        exitInitializationMode.  FMI 2.0 lets a host read calculated
        parameters in initialization mode: the model is built then for the
        parameters and the mount set so far, and kept for
        exitInitializationMode while they stay the same.  In another phase
        (instantiated, or an initialisation that failed): NaN and an error."""
        name = self.variables[vr].name
        if self.phase != "initialisation":
            self._log(ERROR, f"get: {name} is computed when the model is built "
                      f"(exitInitializationMode); the instance is {self.phase}")
            return math.nan
        key = self._config_key()
        if self._early is None or self._early[0] != key:
            try:
                cfg = configure(self.params(), self._pm.tolist(), self.variables,
                                self.default_aircraft)
            except ConfigurationError as exc:
                self._log(ERROR, f"get: {name} cannot be computed: " + "; ".join(exc.problems))
                return math.nan
            except Exception as exc:
                self._log(ERROR, f"get: {name} cannot be computed: building the model failed: "
                          f"{type(exc).__name__}: {exc}")
                return math.nan
            self._early = (key, cfg)
        k, which = divmod(vr - self._mode_vr0, 2)
        return float(self._early[1].modes[k][which])

    def _refresh_outputs(self) -> None:
        try:
            if self.stepper is None:
                self._ybuf[:] = 0.0
            else:
                self.stepper.outputs(self._u, out=self._ybuf)
            self._ydirty = False
        except Exception as exc:       # reported, never raised: the host gets NaN and an error
            self._ybuf[:] = math.nan
            self._log(ERROR, f"computing the outputs failed: {type(exc).__name__}: {exc}")

    def get(self, vrs, want: str) -> list:
        """Values of ``vrs`` (type ``want``); an error and fill values
        (NaN, 0, false, "") if any value reference is wrong."""
        if want == "Real":
            plan = self._get_plans.get(vrs if type(vrs) is tuple else tuple(vrs))
            if plan is not None:
                rows, buf, pvrs = plan
                st = self.stepper
                if st is None:
                    return [self.value(vr) for vr in pvrs]
                st.outputs(self._u, out=buf, rows=rows)
                return buf.tolist()
        fill = _FILL[want]
        vrs = list(vrs)
        bad = [m for m in (self.bad_vr(vr, want) for vr in vrs) if m]
        if bad:
            self._log(ERROR, f"get{want}: " + "; ".join(bad[:10])
                      + (f" (and {len(bad) - 10} more)" if len(bad) > 10 else ""))
            return [fill] * len(vrs)
        if want == "Real" and vrs and all(self.out_vr0 <= v < self._mode_vr0 for v in vrs):
            # outputs only: remember the rows, compute only those, from now on directly
            if len(self._get_plans) >= _PLANS_MAX:
                self._get_plans.clear()
            plan = (tuple(v - self.out_vr0 for v in vrs), np.empty(len(vrs)), vrs)
            self._get_plans[tuple(vrs)] = plan
            return self._read_outputs(plan)
        conv = _CONVERT[want]
        return [conv(self.value(vr)) for vr in vrs]

    def _read_outputs(self, plan) -> list:
        rows, buf, vrs = plan
        if self.stepper is None:
            return [self.value(vr) for vr in vrs]
        self.stepper.outputs(self._u, out=buf, rows=rows)
        return buf.tolist()

    def set(self, vrs, values, want: str) -> None:
        """Set variables of type ``want``: all or nothing, an error naming
        every problem.  Inputs are stored here and checked by the step."""
        plan = self._set_plans.get(vrs if type(vrs) is tuple else tuple(vrs))
        if plan is not None and len(values) == len(plan):
            vals, u, bad = self.values, self._u, self._u_bad
            for (vr, k, lo, hi), v in zip(plan, values):
                vals[vr] = v
                if k >= 0:
                    u[k] = v
                    # the step's range check, here once per value set (see _bad_inputs)
                    try:
                        ok = lo <= v <= hi
                    except TypeError:
                        ok = False
                    if not ok:
                        bad.add(k)
                    elif bad:
                        bad.discard(k)
                elif v != self._pm[-1 - k]:
                    # a mount input set to the value it has (a host that sets every
                    # input at every step) is no change: the stepper has it already
                    # (or it was refused and is still marked), and the step skips
                    # the mount's bookkeeping
                    self._pm[-1 - k] = v
                    self._pm_dirty.add(-1 - k)
            self._ydirty = True
            return
        vrs, values = list(vrs), list(values)
        bad = [m for m in (self.bad_vr(vr, want) for vr in vrs) if m]
        if len(values) != len(vrs):
            bad.append(f"{len(vrs)} value references but {len(values)} values")
        if bad:
            self._log(ERROR, f"set{want}: " + "; ".join(bad[:10])
                      + (f" (and {len(bad) - 10} more)" if len(bad) > 10 else "")
                      + "; nothing was set")
            return
        if self.set_values(vrs, values) and want == "Real" and all(
                self.variables[vr].causality == "input" for vr in vrs):
            if len(self._set_plans) >= _PLANS_MAX:
                self._set_plans.clear()
            plan = []                 # (value reference, slot, range of a physical input)
            for vr in vrs:
                k = self._slot[vr]
                lo, hi = (self._phys_lo[k], self._phys_hi[k]) if k >= 0 else (None, None)
                plan.append((vr, k, lo, hi))
            self._set_plans[tuple(vrs)] = tuple(plan)

    def set_values(self, vrs, values) -> bool:
        """Set checked value references: parameters before the end of
        initialisation only, inputs any time, outputs and calculated
        parameters never.  All or nothing; False (and an error) if refused."""
        problems, conv = [], []
        for vr, value in zip(vrs, values):
            v = self.variables[vr]
            if v.causality in ("output", "calculatedParameter"):
                problems.append(f"{v.name} is an {v.causality.replace('P', ' p')}: it cannot be "
                                "set")
                continue
            if v.causality == "parameter" and self.phase not in ("instantiated", "initialisation"):
                problems.append(f"{v.name} is a fixed parameter: it cannot change after "
                                f"initialisation (it is {self.values[vr]!r}; reset the instance "
                                "to run with another value)")
                continue
            try:
                conv.append((vr, _CONVERT[v.type](value)))
            except (TypeError, ValueError, OverflowError):
                problems.append(f"{v.name}: {value!r} is not a {v.type}")
        if problems:
            self._log(ERROR, "; ".join(problems) + "; nothing was set")
            return False
        for vr, value in conv:
            self.values[vr] = value
        self._inputs_changed([vr for vr, _ in conv])
        return True

    def _inputs_changed(self, vrs) -> None:
        for k, vr in enumerate(self._phys_vr):
            self._u[k] = self.values[vr]
        self._u_bad = self._bad_inputs()
        for vr in vrs:
            k = self._slot.get(vr, 0)
            if k < 0:
                self._pm[-1 - k] = self.values[vr]
                self._pm_dirty.add(-1 - k)
        self._ydirty = True

    # ------------------------------------------------------------------ phases
    def _refuse(self, call: str, allowed: str) -> bool:
        if self.phase == allowed:
            return False
        self._log(ERROR, f"{call}: not allowed now (the instance is {self.phase})")
        return True

    def setup_experiment(self, start_time) -> None:
        """The start time [s] (instantiated phase only)."""
        if self._refuse("setupExperiment", "instantiated"):
            return
        t0 = float(start_time)
        if not math.isfinite(t0):
            self._log(ERROR, f"setupExperiment: startTime {start_time!r} is not finite")
            return
        self.t0 = t0

    def enter_initialization(self) -> None:
        if not self._refuse("enterInitializationMode", "instantiated"):
            self.phase = "initialisation"

    def exit_initialization(self) -> None:
        """Build the model for the parameters and the start mount (the heavy
        part); a failure puts the component into the ``error`` phase."""
        if self._refuse("exitInitializationMode", "initialisation"):
            return
        try:
            early, self._early = self._early, None
            mount = self._pm.tolist()
            cfg = (early[1] if early is not None and early[0] == self._config_key() else
                   configure(self.params(), mount, self.variables,
                             self.default_aircraft))
            stepper = cfg.stepper(self.t0)
        except ConfigurationError as exc:
            return self._fail(exc.problems)
        except Exception as exc:
            return self._fail([f"initialisation failed: {type(exc).__name__}: {exc}"])
        for note in cfg.notes:
            self._log(WARNING, note)
        if cfg.unstable:
            self._log(WARNING, cfg.unstable)
        self.config, self.stepper = cfg, stepper
        self._config_mount = mount
        for k, (f, z) in enumerate(cfg.modes):
            self.values[self._mode_vr0 + 2 * k] = f
            self.values[self._mode_vr0 + 2 * k + 1] = z
        self._pm_dirty.clear()
        self._ydirty = True
        self.phase = "run"

    def _fail(self, problems) -> None:
        self.problems = list(problems)
        self.phase = "error"
        self.stepper = self.config = None
        for p in self.problems:
            self._log(ERROR, p)

    def params(self) -> dict:
        """The parameters by name."""
        return {self.variables[vr].name: self.values[vr] for vr in self._param_vr}

    def terminate(self) -> None:
        if self.phase in ("run", "error"):
            self.phase = "terminated"
        else:
            self._log(ERROR, f"terminate: not allowed now (the instance is {self.phase})")

    # ------------------------------------------------------------------ stepping
    def do_step(self, current_time: float, h: float) -> bool:
        """One communication step of ``h`` [s]; False if refused (logged)."""
        st = self.stepper
        if self.phase != "run" or st is None:
            why = "; ".join(self.problems) if self.problems else (
                f"the instance is {self.phase}, not initialised")
            self._log(ERROR, f"doStep: the instance cannot step ({why})")
            return False
        if not (h > 0.0 and math.isfinite(h)):
            self._log(ERROR, f"doStep: communicationStepSize {h!r} is not allowed (allowed: "
                      "finite, > 0 s)")
            return False
        if self._u_bad:
            return self._discard_input(current_time)
        if self._pm_dirty:
            problem = self._apply_mount()
            if problem:
                self._log(DISCARD, f"step discarded at t = {current_time!r} s: {problem}")
                return False
        if not self._time_warned:
            ts = st.t
            d = current_time - ts
            # the tolerance is 1e-9 max(1, |t|) >= 1e-9: the usual step (|d| <= 1e-9) is
            # settled by the first test alone, without abs and max
            if (d > 1e-9 or d < -1e-9) and abs(d) > 1e-9 * max(1.0, abs(ts)):
                self._time_warned = True
                self._log(WARNING, f"currentCommunicationPoint {current_time!r} s is not the end "
                          f"of the previous step ({ts!r} s); stepping on from the FMU's own time")
        try:
            st.step(self._u, h)
        except stepping.StepDiverged as exc:
            self._log(DISCARD, f"step discarded at t = {current_time!r} s: {exc}; the "
                      "configuration is unstable at this airspeed (flutter or divergence)")
            return False
        self._ydirty = True
        work = st.last_work
        # the first step of a run says nothing: n_steps is 1 after it (a step adds one)
        if work is not None and st.n_steps != 1:
            self._say_slow(work, current_time, h)
        return True

    def _say_slow(self, work: stepping.StepWork, t: float, h: float) -> None:
        """Say once per cause (a new step size, a mount change) that a step
        discretised the model anew, what that cost and what is kept (issue 19:
        a real-time host misses its deadline there and should know why).  A
        note (``INFO``: the step succeeded, its result is right); the first
        step is the start of the run and says nothing."""
        why = "mount" if work.mount else "step size"
        if why in self._slow_said:
            return
        self._slow_said.add(why)
        st = self.stepper
        n = st.system.A.shape[0]
        cost = (f"a matrix exponential of the {n}-state model, O(n^3), against a product with "
                "cached matrices in a plain step")
        kept = (f"the last {st.cache_size} discretisations (step size and mount pairs) are kept "
                "and a step at one of them costs a plain step again")
        spent = f"doStep at t = {t!r} s spent {work.seconds * 1e3:.1f} ms (wall time) discretising"
        if why == "step size":
            text = (f"{spent}: the step size h = {h!r} s is new for the current mount, so the "
                    f"step discretised the model for it ({cost}); {kept}; a host with a deadline "
                    "per step should use few distinct step sizes or allow for this (said once)")
        else:
            text = (f"{spent}: the mount inputs changed, so the step discretised the model anew, "
                    f"exactly at the new mount (a value more than {stepping.REL_CHANGE_MAX:.0%} "
                    f"from the reference, or a change held {stepping.SETTLE_STEPS} steps) or, for "
                    "a smaller change, the hold integrals of the mount correction at this step "
                    f"size ({cost}); {kept}; a host with a deadline per step should allow for "
                    "this after a mount change (said once)")
        self._log(INFO, text)

    def _bad_inputs(self) -> set:
        """The physical inputs (their positions in ``_u``) outside their
        ranges, NaN included: kept up to date wherever ``_u`` changes, so that
        a step checks one set instead of every input (a value that does not
        compare counts as out of range; the step's message then says why)."""
        bad = set()
        for k, v in enumerate(self._u):
            try:
                ok = self._phys_lo[k] <= v <= self._phys_hi[k]
            except TypeError:
                ok = False
            if not ok:
                bad.add(k)
        return bad

    def _discard_input(self, t) -> bool:
        bad = []
        for k, vr in enumerate(self._phys_vr):
            v, var = self._u[k], self.variables[vr]
            if not (self._phys_lo[k] <= v <= self._phys_hi[k]):
                bad.append(f"{var.name} = {v!r} (allowed: {self._phys_lo[k]:g} .. "
                           f"{self._phys_hi[k]:g} {var.unit})")
        self._log(DISCARD, f"step discarded at t = {t!r} s: input " + ", ".join(bad)
                  + " is out of range")
        return False

    def _apply_mount(self) -> str | None:
        """The changed mount inputs, checked, to the stepper; why not, if not."""
        pm, lo, hi = self._pm, self._pm_lo, self._pm_hi
        for j in self._pm_dirty:
            if not (lo[j] <= pm[j] <= hi[j]):
                return "mount input " + "; ".join(_mount_out_of_range(self.variables,
                                                                      pm.tolist()))
        self.stepper.set_parameters(pm)
        self._pm_dirty.clear()
        self._ydirty = True
        return None

    # ------------------------------------------------------------------ state
    def state(self) -> dict:
        """Everything needed to come back here, as plain values and arrays."""
        return {
            "phase": self.phase,
            "values": [None if self.out_vr0 <= i < self._mode_vr0 else v
                       for i, v in enumerate(self.values)],
            "t0": self.t0, "problems": list(self.problems), "time_warned": self._time_warned,
            "fingerprint": self.config.fingerprint if self.config is not None else None,
            "config_mount": (list(self._config_mount) if self.config is not None and
                             self._config_mount is not None else None),
            "stepper": self.stepper.get_state() if self.stepper is not None else None,
        }

    def check_state(self, tree) -> list[str]:
        """Problems with a state tree's structure against these variables."""
        if not isinstance(tree, dict):
            return ["the state is not a table"]
        problems = []
        if tree.get("phase") not in PHASES:
            problems.append(f"phase {tree.get('phase')!r}")
        vals = tree.get("values")
        if not isinstance(vals, list) or len(vals) != len(self.variables):
            return problems + [(f"{len(vals) if isinstance(vals, list) else '?'} variable values, "
                               f"this FMU has {len(self.variables)}")]
        types = {"Real": (float, int), "Integer": (int,), "Boolean": (bool,), "String": (str,)}
        # the calculated parameters (the modes) have a value once the model is
        # built (exitInitializationMode): before that, and in a state whose
        # initialisation failed, they are all None; with a stepper, all values
        unset = tree.get("stepper") is None and all(vals[i] is None for i in self._calc_vr)
        for i, (v, var) in enumerate(zip(vals, self.variables)):
            if self.out_vr0 <= i < self._mode_vr0:
                if v is not None:
                    problems.append(f"{var.name}: an output value in the state")
                continue
            if unset and var.causality == "calculatedParameter":
                continue
            ok = isinstance(v, types[var.type]) and not (var.type in ("Real", "Integer")
                                                         and isinstance(v, bool))
            if ok and var.type == "Real" and not math.isfinite(v):
                ok = var.causality == "input"        # a NaN input is a stored input value
            if not ok:
                problems.append(f"{var.name}: {v!r} is not a {var.type}")
            elif var.type == "String" and len(v) > _STRING_MAX:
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
        cm = tree.get("config_mount")         # absent in states saved before it was kept
        if cm is not None and not (isinstance(cm, list) and len(cm) == len(self._mount_vr) and
                                   all(isinstance(x, float) and math.isfinite(x) for x in cm)):
            problems.append("config_mount is not the mount of a configuration")
        return problems

    def restore(self, tree) -> None:
        """Come back to a :meth:`state`, checked first: on any problem an
        error is logged and nothing changes.  Another configuration than the
        current one is built (the aircraft file through the reader's checks)
        and must be the model the state was saved with."""
        try:
            problems = self.check_state(tree)
            if problems:
                raise ValueError("; ".join(problems))
            values = list(tree["values"])
            params = {self.variables[vr].name: values[vr] for vr in self._param_vr}
            cfg, stepper, sst = self.config, self.stepper, tree["stepper"]
            if sst is not None:
                if cfg is None or params != self.params() or cfg.fingerprint != tree["fingerprint"]:
                    # the mount its configuration was built with, not the mount
                    # inputs as they were when it was saved (they may have moved on)
                    mount = tree.get("config_mount") or [values[vr] for vr in self._mount_vr]
                    try:
                        cfg = configure(params, mount, self.variables, self.default_aircraft)
                    except ConfigurationError as exc:
                        raise ValueError("its configuration cannot be built: " + exc.args[0]) \
                            from None
                    if cfg.fingerprint != tree["fingerprint"]:
                        raise ValueError("it was saved with another model (the aircraft file or "
                                         "the parameters changed since)")
                    stepper = cfg.stepper(tree["t0"])
                problems = stepper.check_state(sst)
                if problems:
                    raise ValueError("; ".join(problems))
                stepper.set_state(sst)
                config_mount = mount if cfg is not self.config else self._config_mount
            else:
                cfg = stepper = config_mount = None
        except Exception as exc:
            self._log(ERROR, f"setFMUstate: the state is refused ({exc}); the instance is "
                      "unchanged")
            return
        self.values = values
        self.config, self.stepper = cfg, stepper
        self._config_mount = config_mount
        self.phase, self.t0 = tree["phase"], tree["t0"]
        self.problems = list(tree["problems"])
        self._time_warned = tree["time_warned"]
        self._u = [float(self.values[vr]) for vr in self._phys_vr]
        self._pm = np.array([self.values[vr] for vr in self._mount_vr], float)
        self._pm_dirty = set()
        self._early = None
        self._inputs_changed(self._mount_vr)
        self._get_plans.clear()
