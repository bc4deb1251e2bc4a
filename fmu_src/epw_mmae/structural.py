"""One call from an aircraft to the coupled structural model.

:func:`build_structural_model` runs the heavy steps once (finite elements,
basic forms, constant coupled matrices, load operators); everything that
depends on the mount parameters is then cheap (:meth:`StructuralModel.modes`,
:func:`epw_mmae.coupled.matrices`).

A validated aircraft can still describe a structure without a sound model: a
mass or inertia of zero leaves the mass matrix singular, a stiffness many
orders of magnitude too small turns a part into a mechanism.  Every such failure leaves
:func:`build_structural_model` (and :func:`epw_mmae.statespace.build_model`,
through :func:`model_errors`) as one
:class:`~epw_mmae.aircraft.AircraftModelError` naming the likely cause in
words, with the numerical exception chained.
"""

from __future__ import annotations

import functools
import inspect
from dataclasses import dataclass

import numpy as np
import scipy.linalg as la

from .aircraft import Aircraft, AircraftError, AircraftModelError
from .coupled import CoupledModel, Mode, build_coupled, coupled_modes, track
from .engines import BOND_NAMES, EngineInputs, preset_inputs
from .loads import SectionLoads, section_loads, static_1g
from .structure.airframe import airframe_forms, build_airframe_structure
from .structure.model import Structure, build_structure
from .structure.modes import (
    RCOND_MIN,
    BasicForms,
    FlexibilityError,
    ModeCountError,
    basic_forms,
)

__all__ = ["CASES", "StructuralModel", "build_structural_model", "model_errors"]

CASES = ("flight", "ground")
_DOF_NAMES = ("translation along x", "translation along y", "translation along z",
              "rotation about x", "rotation about y", "rotation about z")


@dataclass(frozen=True)
class StructuralModel:
    """The structure of one aircraft in one case, ready for any mount.

    Attributes
    ----------
    aircraft : Aircraft
    case : str
        ``flight`` or ``ground``.
    structure : Structure
    forms : BasicForms
    coupled : CoupledModel
    loads : SectionLoads
    """

    aircraft: Aircraft
    case: str
    structure: Structure
    forms: BasicForms
    coupled: CoupledModel
    loads: SectionLoads

    def inputs(self, scheme: str = "original", b: float | None = None,
               d: float | None = None) -> dict[str, EngineInputs]:
        """Engine inputs of a named mount scheme (see
        :func:`epw_mmae.engines.preset_inputs`)."""
        return preset_inputs(self.aircraft, scheme, b, d)

    def modes(self, inputs: dict[str, EngineInputs] | None = None,
              f_max_hz: float | None = 12.0, reference: list[Mode] | None = None) -> list[Mode]:
        """Coupled in-vacuo modes for mount inputs (default: original mount),
        renamed after ``reference`` modes when given (tracking by MAC)."""
        inputs = self.inputs() if inputs is None else inputs
        modes = coupled_modes(self.coupled, inputs, f_max_hz=f_max_hz)
        if reference is not None:
            modes = track(reference, modes, W=self.coupled.M)
        return modes

    def static_1g(self):
        """Section loads of the weight outboard of each section [N, N m]."""
        return static_1g(self.coupled, self.loads)


# --------------------------------------------------------------------------
# failures in words
# --------------------------------------------------------------------------


class _ArgumentError(ValueError):
    """A bad argument of a call (not a problem of the aircraft): passed on
    as it is by :func:`model_errors`."""


def _source(ac: Aircraft, case: str | None = None) -> str:
    what = f"aircraft {ac.name!r}" if isinstance(ac, Aircraft) else "aircraft"
    return f"the model of {what}" + (f" ({case})" if case else "")


def _explain(exc: BaseException) -> str:
    """A numerical failure in words (the fall-back when no stage-specific
    diagnosis applies)."""
    msg = str(exc)
    if isinstance(exc, MemoryError):
        return ("the model does not fit in memory (reduce the n_elements of the fuselage, "
                "wing, tail or pylons, or n_modes)")
    if isinstance(exc, (FloatingPointError, OverflowError, ZeroDivisionError)) or (
            isinstance(exc, ValueError) and "infs or NaNs" in msg):
        return ("the matrices contain infinite or NaN numbers: values overflowed (check "
                f"masses, stiffnesses or lengths many orders of magnitude too large) ({msg})")
    if isinstance(exc, la.LinAlgError):
        return (f"a linear-algebra step failed ({msg}): mass or stiffness values far outside "
                "their usual range")
    return f"{type(exc).__name__}: {msg} (an unexpected failure; the error behind it is chained)"


def _where(st: Structure, j: int) -> str:
    """Reduced DOF ``j`` of the structure in words: component, node position
    [m], DOF."""
    full = int(st.full_index[j])
    node, dof = divmod(full, 6)
    x, y, z = st.coords[node]
    return (f"the {st.component[node]} node at ({x:.2f}, {y:.2f}, {z:.2f}) m, "
            f"{_DOF_NAMES[dof]}")


def _singular_mass(st: Structure) -> str | None:
    """Where the mass matrix of the base structure is not positive definite,
    in words; None when it is."""
    M = st.M
    try:
        la.cholesky(M, lower=True)
        return None
    except (la.LinAlgError, ValueError):
        pass
    if not np.all(np.isfinite(M)):
        return ("the mass matrix contains infinite or NaN numbers (check masses and inertias "
                "many orders of magnitude too large)")
    lam, V = la.eigh(M)
    j = int(np.argmax(np.abs(V[:, 0])))
    hint = ("a mass" if st.full_index[j] % 6 < 3 else
            "an inertia (polar_inertia_per_length, pitch_inertia_per_length, or a mass offset)")
    return (f"the mass matrix is not positive definite: a mass or inertia is zero or negative "
            f"({_where(st, j)} has no inertia (smallest eigenvalue {lam[0]:.3g}); check {hint} "
            f"of that part)")


def _flexibility(st: Structure, exc: FlexibilityError) -> str:
    """A structure that is not stiff once its rigid-body motions are held, in
    words: where, and the likely causes."""
    what = {"flight": "surge, plunge and pitch", "ground": "surge on the landing gear"}
    held = (f"its rigid-body motions ({what[exc.case]}) held at one fuselage node"
            if st.aircraft.support == "free" else "clamped at the fuselage")
    how = ("is not positive definite" if exc.rcond == 0.0 else
           f"is nearly singular (reciprocal condition number {exc.rcond:.2g} of the scaled "
           f"stiffness, allowed: down to {RCOND_MIN:g})")
    return (f"the base structure, {held}, is not stiff: its stiffness {how}, softest at "
            f"{_where(st, exc.dof)}: a part is not connected or far too flexible for its "
            "neighbours (check pylon attach points and links, stiffnesses far too small, or "
            "masses and stiffnesses spanning too many orders of magnitude)")


#: the coupled mass matrix must have a condition number below this [1] (the
#: example's is about 4e6): above it the solves of the coupled modes lose
#: all but a few digits
COUPLED_MASS_COND_MAX = 1.0e12


def _coupled_mass(cm: CoupledModel) -> str | None:
    """Where the coupled mass matrix (base modes and engine bonds) is not
    positive definite or nearly singular, in words; None when it is sound."""
    if not np.all(np.isfinite(cm.M)):
        return ("the coupled mass matrix contains infinite or NaN numbers (check engine masses "
                "and inertias many orders of magnitude too large)")
    lam, V = la.eigh(cm.M)
    if lam[0] > lam[-1] / COUPLED_MASS_COND_MAX:
        return None
    what = ("is not positive definite" if lam[0] <= 0 else
            f"is nearly singular (condition number {lam[-1] / lam[0]:.2g}, allowed: up to "
            f"{COUPLED_MASS_COND_MAX:g})")
    j = int(np.argmax(np.abs(V[:, 0])))
    for name, sl in cm.idx_d.items():
        if sl.start <= j < sl.stop:
            k = j - sl.start
            return (f"the coupled mass matrix {what}: engine {name} has almost no inertia for "
                    f"its bond {k + 1} motion ({BOND_NAMES[k]}) (check engines.{name}.mass, "
                    "inertia, l_x1 and l_x2)")
    return (f"the coupled mass matrix {what}: base mode {cm.coordinate_names()[j]} has almost "
            f"no inertia (smallest eigenvalue {lam[0]:.3g})")


#: [rad/m] largest rotation of a base mode normalised to a largest
#: translation of 1 m (the example's modes turn at most about 5 rad, the
#: Goland wing's 14): above it the mode's translations are round-off and the
#: normalisation, with every generalised mass, meaningless
ROTATION_PER_TRANSLATION_MAX = 1.0e6


def _normalisation(forms: BasicForms) -> str | None:
    """A base mode that rotates with (almost) no translation, in words; None
    when every mode has a meaningful largest translation."""
    st = forms.structure
    u = forms.phi_gh.reshape(st.n_nodes, 6, forms.n_h)
    translation = np.abs(u[:, :3, :]).max(axis=(0, 1))
    rotation = np.abs(u[:, 3:, :]).max(axis=(0, 1))
    with np.errstate(all="ignore"):
        ratio = np.where(translation > 0, rotation / translation, np.inf)
    bad = [j for j in range(forms.n_h) if forms.kind[j] == "elastic"
           and not ratio[j] <= ROTATION_PER_TRANSLATION_MAX]
    if not bad:
        return None
    j = bad[0]
    node = int(np.argmax(np.abs(u[:, 3:, j]).max(axis=1)))
    return (f"the base mode h{j + 1} ({forms.f_hz[j]:.3g} Hz) turns the {st.component[node]} "
            f"{ratio[j]:.3g} rad per metre of its largest translation (allowed: up to "
            f"{ROTATION_PER_TRANSLATION_MAX:g}): a rotation with no translation, whose "
            "normalisation to a 1 m translation is meaningless (typically torsion of a part "
            "whose mass axis lies on its elastic axis, mass_offset = 0, held by a clamped "
            "support: give it a mass offset, or leave it out)")


def _not_finite(forms: BasicForms) -> bool:
    return not all(np.all(np.isfinite(a)) for a in
                   (forms.phi, forms.f_hz, forms.M_hh, forms.K_hh, forms.D_hh))


def _check_arguments(ac: Aircraft, case: str, n_modes) -> None:
    _check_call({"case": case, "n_modes": n_modes})
    if case == "ground" and ac.support != "free":
        raise AircraftModelError(
            [(f"settings.support: {ac.support!r} cannot stand on the landing gear (allowed: "
             "case 'flight' only; case 'ground' needs support = 'free')")], _source(ac, case))
    legs = sorted(g.name for g in ac.gear)
    if case == "ground" and legs != ["main", "nose"]:
        raise AircraftModelError(
            [(f"gear: legs {legs} cannot hold the aircraft on the ground (allowed: a nose and a "
             "main leg, [[gear]] tables with name = 'nose' and 'main')")], _source(ac, case))


def _check_call(arguments: dict) -> None:
    """Bad arguments of a model-building call (not problems of the aircraft):
    ``case`` and ``n_modes``, and the airspeed ``V`` [m/s] and density
    ``rho`` [kg/m^3], finite and >= 0."""
    if "case" in arguments and arguments["case"] not in CASES:
        raise _ArgumentError(f"case: {arguments['case']!r} is not allowed "
                             "(allowed: 'flight', 'ground')")
    n_modes = arguments.get("n_modes")
    if n_modes is not None and (isinstance(n_modes, bool) or not isinstance(n_modes, int)
                                or not 1 <= n_modes <= 500):
        raise _ArgumentError(f"n_modes: {n_modes!r} is out of range (allowed: integer 1 .. 500)")
    for key in ("V", "rho"):
        if key in arguments:
            v = arguments[key]
            try:
                ok = bool(np.isfinite(v)) and v >= 0.0
            except TypeError:
                ok = False
            if not ok:
                raise _ArgumentError(f"{key}: {v!r} is out of range (allowed: finite, >= 0)")


def model_errors(func):
    """Decorator for functions ``func(aircraft, ...)`` that build a model from
    a validated aircraft: any failure other than an :class:`AircraftError` or
    a bad argument (``case``, ``n_modes``, ``V``, ``rho``: ValueError) becomes
    one :class:`AircraftModelError` (the original exception chained)."""
    sig = inspect.signature(func)

    @functools.wraps(func)
    def wrapper(aircraft, *args, **kwargs):
        bound = sig.bind(aircraft, *args, **kwargs)
        bound.apply_defaults()
        _check_call(bound.arguments)
        try:
            return func(aircraft, *args, **kwargs)
        except (AircraftError, _ArgumentError):
            raise
        except Exception as exc:
            raise AircraftModelError([_explain(exc)], _source(aircraft)) from exc

    return wrapper


def build_structural_model(ac: Aircraft, case: str = "flight",
                           n_modes: int | None = None) -> StructuralModel:
    """Build the structural model of a validated aircraft.

    Parameters
    ----------
    ac : Aircraft
    case : {"flight", "ground"}
    n_modes : int, optional
        Elastic base modes retained, 1 .. 500 (default: the aircraft's
        setting).

    Raises
    ------
    AircraftModelError
        The aircraft has no sound model (a singular mass matrix, a part not
        connected or far too flexible, values spanning too many orders of
        magnitude, more modes than the structure has, ...): one problem with
        the likely cause in words, the numerical exception chained.
    ValueError
        ``case`` or ``n_modes`` is not allowed.
    """
    _check_arguments(ac, case, n_modes)
    src = _source(ac, case)

    def fail(problem: str) -> AircraftModelError:
        return AircraftModelError([problem], src)

    if ac.airframe is not None:
        st, forms = _airframe_model(ac, case, n_modes, fail)
    else:
        st, forms = _beam_model(ac, case, n_modes, fail)
    if _not_finite(forms):
        raise fail("the basic forms contain infinite or NaN numbers: values overflowed (check "
                   "masses, stiffnesses or lengths many orders of magnitude too large)")
    problem = _normalisation(forms)
    if problem:
        raise fail(problem)
    try:
        cm = build_coupled(forms)
        problem = _coupled_mass(cm)
        if problem:
            raise fail(problem)
        loads = section_loads(cm)
    except AircraftError:
        raise
    except Exception as exc:
        raise fail(_explain(exc)) from exc
    return StructuralModel(ac, case, st, forms, cm, loads)


def _airframe_model(ac: Aircraft, case: str, n_modes, fail):
    """The base structure and basic forms from the ``[airframe]`` modal data."""
    try:
        st = build_airframe_structure(ac, case)
        forms = airframe_forms(st, n_modes)
    except AircraftError:
        raise
    except ModeCountError as exc:
        key = "n_modes" if n_modes is not None else "settings.n_modes"
        what = ("the modes of the airframe's modal data on its landing gear: its rigid plunge "
                "and pitch, its elastic modes and the unsprung masses" if case == "ground"
                else "the elastic modes of the airframe's modal data")
        raise fail(f"{key}: {exc.n_modes} is out of range (allowed: 1 .. {exc.available}, "
                   f"{what} {ac.airframe.modal_file})") from exc
    except Exception as exc:
        raise fail(_explain(exc)) from exc
    return st, forms


def _beam_model(ac: Aircraft, case: str, n_modes, fail):
    """The beam builder's base structure and basic forms."""
    try:
        st = build_structure(ac, case)
    except Exception as exc:
        raise fail(f"the base structure cannot be assembled: {_explain(exc)}") from exc
    try:
        forms = basic_forms(st, n_modes)
    except FlexibilityError as exc:
        raise fail(_flexibility(st, exc)) from exc
    except ModeCountError as exc:
        key = "n_modes" if n_modes is not None else "settings.n_modes"
        raise fail(f"{key}: {exc.n_modes} is out of range (allowed: 1 .. {exc.available} for "
                   f"this structure, which has {exc.available} elastic modes; add elements "
                   "(n_elements) or retain fewer modes)") from exc
    except MemoryError as exc:
        raise fail(_explain(exc)) from exc
    except Exception as exc:
        raise fail(_singular_mass(st) or _explain(exc)) from exc
    return st, forms
