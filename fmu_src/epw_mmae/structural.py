"""One call from an aircraft to the coupled structural model.

:func:`build_structural_model` runs the heavy steps once (finite elements,
basic forms, constant coupled matrices, load operators); everything that
depends on the mount parameters is then cheap (:meth:`StructuralModel.modes`,
:func:`epw_mmae.coupled.matrices`).

A validated aircraft can still describe a structure without a sound model: a
mass or inertia of zero leaves the mass matrix singular, a stiffness many
orders of magnitude too small turns a part into a mechanism, one far too
large swamps the rigid-body modes in round-off.  Every such failure leaves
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
from .structure.model import Structure, build_structure
from .structure.modes import (
    RIGID_FREQ_TOL_HZ,
    BasicForms,
    ModeCountError,
    RigidModeCountError,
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


def _rigid_motion_basis(st: Structure) -> np.ndarray:
    """The rigid-body motions the support allows, on the reduced DOFs
    (columns): surge, plunge, pitch in flight; surge on the gear; none
    clamped."""
    if st.aircraft.support != "free":
        return np.zeros((len(st.full_index), 0))
    n = st.n_nodes
    xyz = st.coords
    surge, plunge, pitch = np.zeros((n, 6)), np.zeros((n, 6)), np.zeros((n, 6))
    surge[:, 0] = 1.0
    plunge[:, 1] = 1.0
    pitch[:, 0], pitch[:, 1], pitch[:, 5] = -xyz[:, 1], xyz[:, 0], 1.0
    vecs = (surge, plunge, pitch) if st.case == "flight" else (surge,)
    return np.column_stack([v.ravel()[st.full_index] for v in vecs])


def _mechanism_part(st: Structure, shapes: np.ndarray) -> str | None:
    """The component that moves most in the near-zero modes once the allowed
    rigid-body motions are taken out of them (None if nothing is left)."""
    R = _rigid_motion_basis(st)
    V = np.asarray(shapes, float)
    M = st.M
    if R.shape[1]:
        V = V - R @ la.lstsq(R.T @ M @ R, R.T @ M @ V)[0]
    if not V.size:
        return None
    norms = np.sqrt(np.abs(np.einsum("ij,ij->j", V, M @ V)))
    if not norms.size or norms.max() == 0.0:
        return None
    v = V[:, int(np.argmax(norms))]
    u = np.abs(np.asarray(st.T @ v)).reshape(-1, 6)
    amp = u.max(axis=1)
    return st.component[int(np.argmax(amp))]


def _round_off(st: Structure) -> tuple[float, str]:
    """The round-off level of the base structure's eigen-analysis: the
    frequency [Hz] below which double precision cannot tell a mode from a
    rigid-body one, about sqrt(eps max K_ii/M_ii) / 2 pi (max K_ii/M_ii is a
    lower bound of the largest eigenvalue), and where that stiffest DOF is,
    in words, with the shortest element there."""
    dK, dM = np.diag(st.K), np.diag(st.M)
    with np.errstate(all="ignore"):
        r = np.where(dM > 0, dK / dM, 0.0)
    if not r.size:
        return float("inf"), "nowhere: the structure has no DOF"
    if not np.all(np.isfinite(r)):
        j = int(np.argmin(np.where(np.isfinite(r), np.inf, dM)))
        return float("inf"), f"{_where(st, j)}, with a mass of {dM[j]:.3g} (almost none)"
    j = int(np.argmax(r))
    node = int(st.full_index[j]) // 6
    lengths = [float(np.linalg.norm(st.coords[el.a] - st.coords[el.b]))
               for el in st.elements if node in (el.a, el.b)]
    short = f", where the elements are {min(lengths):.3g} m long" if lengths else ""
    return float(np.sqrt(np.finfo(float).eps * r[j]) / (2 * np.pi)), _where(st, j) + short


def _rigid_count(st: Structure, exc: RigidModeCountError) -> str:
    """Too many or too few rigid-body modes, in words: round-off when the
    eigen-analysis is too stiff, else a mechanism (the part it moves) or a
    restrained rigid-body motion."""
    what = {"flight": "surge, plunge and pitch", "ground": "surge on the landing gear"}
    allowed = what[exc.case] if st.aircraft.support == "free" else "none: the fuselage is clamped"
    f = ", ".join(f"{x:.3g}" for x in exc.f_hz[:max(exc.expected, exc.n_rigid) + 1])
    head = (f"the base structure has {exc.n_rigid} rigid-body modes instead of {exc.expected} "
            f"({allowed}; lowest natural frequencies {f} Hz, rigid below {RIGID_FREQ_TOL_HZ} Hz)")
    f_round, where = _round_off(st)
    if f_round > 0.2 * RIGID_FREQ_TOL_HZ:
        return (f"{head}: the eigen-analysis is too stiff for double precision, its round-off "
                f"reaches about {f_round:.2g} Hz: the stiffest point is {where} (check for "
                "elements too short for their stiffness (fewer n_elements, or a station "
                "almost on another: a gear leg, point mass or table station close to a node), "
                "a stiffness far too large, or a mass or inertia far too small)")
    if exc.n_rigid > exc.expected:
        part = _mechanism_part(st, exc.shapes)
        moved = f"; the extra mode moves the {part} most" if part else ""
        return (f"{head}: a part is not connected or far too flexible (check pylon attach "
                f"points and links, and stiffnesses far too small){moved}")
    return (f"{head}: a rigid-body motion is restrained (check the support and the landing "
            "gear)")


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

    try:
        st = build_structure(ac, case)
    except Exception as exc:
        raise fail(f"the base structure cannot be assembled: {_explain(exc)}") from exc
    try:
        forms = basic_forms(st, n_modes)
    except RigidModeCountError as exc:
        raise fail(_rigid_count(st, exc)) from exc
    except ModeCountError as exc:
        key = "n_modes" if n_modes is not None else "settings.n_modes"
        raise fail(f"{key}: {exc.n_modes} is out of range (allowed: 1 .. {exc.available} for "
                   f"this structure, which has {exc.available} elastic modes; add elements "
                   "(n_elements) or retain fewer modes)") from exc
    except MemoryError as exc:
        raise fail(_explain(exc)) from exc
    except Exception as exc:
        raise fail(_singular_mass(st) or _explain(exc)) from exc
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
