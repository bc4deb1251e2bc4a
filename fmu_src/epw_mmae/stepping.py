"""Exact discretisation and stepping of a continuous linear system.

The system (:class:`epw_mmae.statespace.LinearSystem`)

    x' = A x + B u,        y = C x + D u,

has input channels that are *delayed copies* of a few physical inputs:
channel ``j`` is the physical input ``input_source[j]`` delayed by
``input_delays[j]`` seconds (gust penetration: the vertical gust at the nose
reaches each aerodynamic strip x/V later).

The zero-order hold and its modal form are :mod:`epw_mmae.discretise`, the
held inputs and their delayed copies :mod:`epw_mmae.input_history`.

Live parameters (the mount)
---------------------------
With :class:`epw_mmae.statespace.MountTerms` the stepper takes a parameter
vector ``p`` at run time.  The parameters enter A and C affinely through
low-rank terms, ``A(p) = A(p_ref) + E ΔP Fᵀ``; over a step the term
``f = ΔP Fᵀ x`` acts as an input to the reference system, taken linear in
time over the step and solved implicitly (a trapezoid-type exponential
integrator: the reference part stays exact):

    x_{k+1} = Φ x_k + Γ ū + (Ψ0 − Ψ1) E f_k + Ψ1 E f_{k+1},
    Ψ0 = ∫_0^h e^{A(h−s)} ds = h φ1(A h),   Ψ1 = ∫_0^h e^{A(h−s)} s/h ds = h φ2(A h),

with φ2(z) = (e^z − 1 − z)/z²; ``f_{k+1}`` comes from a system of the size of
the *changed* parameters.  The scheme is exact when f is linear in time over
the step; its local error is the curvature term ``≈ (h²/12) Ψ0 E f''``, i.e.
about ``(ω h)²/12`` of the correction's own effect for a bond whose motion
has frequency ω, and the correction's effect is itself about ``|Δp|/p`` of
the parameter's.  So the change is bounded in relative terms: when a
parameter has moved more than :data:`REL_CHANGE_MAX` from its reference
value (``|Δp| / max(|p_ref|, floor)``, ``floor`` per parameter in
:class:`~epw_mmae.statespace.MountTerms`), or a change has been held for
:data:`SETTLE_STEPS` steps, the system is discretised exactly at the new
``p``, which becomes the reference (``n_rediscretisations`` counts them).
So a large jump is stepped exactly from the step it happens in, a held
change is exact again after a few steps, and a small change every step
(a controller) costs a correction, not a matrix exponential.  Measured
against the exact response (``tests/test_stepping_mount.py``): every
output within 1e-4 of its peak for a damping swept ×10, a stiffness cut
/10 and the rotors spun up, at 1 and 5 ms steps.

Step sizes and the cache
------------------------
Variable steps work: the history is time-stamped.  Discretisations are
cached, keyed on the step size rounded to 1e-9 relative (fmpy's
``communicationStepSize`` jitters by a few ULPs from step to step) and on the
system version (the reference mount); nothing is allocated per step on the
uniform path.  The cache is a bounded LRU: at most ``cache_size``
discretisations and :data:`CACHE_BYTES` of their arrays (one with long delays
and small steps holds large window matrices), the most recent always kept.

The worst step (issue 19, item 5)
---------------------------------
A plain step is a product with the cached matrices.  A step costs a matrix
exponential of the (n + n_u)-square augmented matrix, O(n³), when it needs a
discretisation the cache does not hold: a step size not used with the
current reference mount among the last ``cache_size``, an exact
re-discretisation at a new mount (a change of more than
:data:`REL_CHANGE_MAX`, or one held :data:`SETTLE_STEPS` steps), or the
correction's hold integrals at a step size (the first corrected step there
with a set of changed parameters: one exponential of size n + 2a, a the
number of their columns in E, 1 for one damper).  Nothing cheaper is exact: Φ = e^{A h} is a
new n × n matrix for every h and A, and the mount's low-rank structure does
not carry through the exponential (the rank grows with every squaring).
For the example (180 states) that is about 10 ms with scipy against a plain
step of about 15 µs, and at most two of them fall on one step (a new step
size and the first correction of a mount change at it; three in the rare
step whose correction is singular and re-discretises instead).  The cost
is bounded for any allowed values: the squarings grow only with
log ‖A h‖ (2–3 times the export mount's cost at the stiffest allowed
damping).  A mount
re-discretisation is stepped in the system's own coordinates (one
exponential; the modal form would add an eigen-decomposition and its
check).  :attr:`DiscreteStepper.last_work` says what the last step computed
and how long it took, so that the FMUs can say once why a step was slow.
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .discretise import (
    COND_MAX,
    HISTORY_ROWS,
    KEY_REL,
    SNAP_TOL,
    StepDiverged,
    _Base,
    _Discrete,
    _modal_holds,
    _SystemData,
    delay_split,
    discretise_zoh,
    step_size_key,
)
from .input_history import InputHistory

REL_CHANGE_MAX = 0.25  # largest relative parameter change stepped by the low-rank correction
SETTLE_STEPS = 32   # a parameter change held this many steps is discretised exactly
CACHE_BYTES = 64 << 20   # the cached discretisations' arrays at most [bytes] (the newest kept)
STATE_VERSION = 2

__all__ = [
    "CACHE_BYTES",
    "COND_MAX",
    "HISTORY_ROWS",
    "KEY_REL",
    "REL_CHANGE_MAX",
    "SETTLE_STEPS",
    "SNAP_TOL",
    "DiscreteStepper",
    "InputHistory",
    "StepDiverged",
    "StepWork",
    "delay_split",
    "discretise_zoh",
    "step_size_key",
]

# --------------------------------------------------------------------------
# the stepper
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class StepWork:
    """What a step computed beyond a plain step (a cache miss).

    Attributes
    ----------
    step_size : bool
        A discretisation at a step size new for the current reference mount.
    mount : bool
        Work caused by a mount change: an exact re-discretisation at the new
        mount (its discretisation at this step size included), or the hold
        integrals of the correction at this step size.
    seconds : float
        Wall time spent on it [s] (``time.perf_counter``).
    """

    step_size: bool
    mount: bool
    seconds: float


class DiscreteStepper:
    """Exact zero-order-hold stepping of a :class:`LinearSystem` with delayed
    input channels, and optionally live parameters.

    Parameters
    ----------
    system : LinearSystem
        ``A, B, C, D, input_source, input_delays`` are used; with ``terms``
        it is the system at ``terms.p_ref``.
    physical_inputs : sequence of str, optional
        Names and order of the physical input vector ``u_phys`` passed to
        :meth:`step` and :meth:`outputs`; default: the distinct
        ``input_source`` names in order of appearance.  Inputs that no
        channel uses are ignored.
    t0 : float
        Start time [s].
    token : hashable, optional
        Version token of ``system`` for the cache (see :meth:`set_system`).
    cache_size : int
        Number of (system, step size) discretisations kept (and of systems).
    cache_bytes : int
        Most memory the kept discretisations' arrays may take [bytes]; the
        least recently used go first, the current one always stays.
    terms : MountTerms, optional
        The affine parameter structure; enables :meth:`set_parameters`.
    rebuild : callable, optional
        ``rebuild(p) -> LinearSystem``: the exact system at parameters ``p``
        (needed with ``terms`` for the exact re-discretisations).
    modal : bool
        Step in modal coordinates where they are well conditioned.
    uniform_path : bool
        Take the window product of uniform steps where it applies (the
        general time-average path otherwise; both give the same numbers, the
        first is faster).

    Attributes
    ----------
    n_discretisations : int
        Discretisations computed so far (cache misses).
    n_rediscretisations : int
        Exact re-discretisations caused by parameter changes.
    n_hold_integrals : int
        Hold integrals of the correction computed (one per reference mount
        and step size at most).
    last_work : StepWork or None
        What the last step computed beyond a plain step (None: nothing).
    """

    def __init__(self, system, physical_inputs: Sequence[str] | None = None, *, t0: float = 0.0,
                 token: Hashable | None = None, cache_size: int = 16,
                 cache_bytes: int = CACHE_BYTES, terms=None, rebuild: Callable | None = None,
                 modal: bool = True, uniform_path: bool = True):
        if physical_inputs is None:
            physical_inputs = tuple(dict.fromkeys(system.input_source))
        self.physical_inputs = tuple(physical_inputs)
        self.n_phys = len(self.physical_inputs)
        self.cache_size = max(1, int(cache_size))
        self.cache_bytes = int(cache_bytes)
        self.modal = bool(modal)
        self.uniform_path = bool(uniform_path)
        self._terms = terms
        self._rebuild = rebuild
        if terms is not None and rebuild is None:
            raise ValueError("DiscreteStepper: terms need rebuild(p) for the exact "
                             "re-discretisations")
        self._cache: OrderedDict = OrderedDict()      # (token, step key) -> _Discrete
        self._bases: OrderedDict = OrderedDict()      # token -> _Base
        self._next_token = 0
        self.n_discretisations = 0
        self.n_rediscretisations = 0
        self.n_hold_integrals = 0
        self.last_work: StepWork | None = None
        self._work_s = 0.0             # this step's cache-miss work: seconds, and why
        self._work_size = self._work_mount = False
        self._base = None
        self._xi = None
        self._live = False
        self._act_key = None             # the changed columns of the correction (a tuple)
        self._ref_lists = None           # p_ref, its scale and the column map as lists
        self.hist = InputHistory(self.n_phys)
        if terms is not None:
            self._p = np.array(terms.p_ref, float)
            self._p_ref = self._p.copy()
            self._floor = np.asarray(terms.floor, float)
            self._p_scale = np.maximum(np.abs(self._p_ref), self._floor)
            if token is None:
                token = ("p", tuple(self._p_ref.tolist()))
        self.set_system(system, token)
        self.reset(t0)

    # ------------------------------------------------------------------ system
    @property
    def system(self):
        """The current reference :class:`LinearSystem`."""
        return self._base.sysd.system

    @property
    def token(self):
        """Version token of the current reference system."""
        return self._base.sysd.token

    @property
    def kind(self) -> str:
        """``"modal"`` or ``"dense"``: the coordinates the stepper runs in."""
        return self._base.kind

    def set_system(self, system, token: Hashable | None = None, *, modal: bool | None = None) -> None:
        """Switch to another system with the same states (the same model with
        other parameters): the state and the input history carry over.

        ``token`` identifies the system in the cache: pass the same token for
        the same system to reuse its discretisations; by default every call
        gets a new token.
        """
        if token is None:
            token = ("auto", self._next_token)
            self._next_token += 1
        base = self._bases.get(token)
        if base is None or base.sysd.system is not system:
            sysd = _SystemData(system, self.physical_inputs, token)
            if self._base is not None and sysd.n != self._base.n:
                raise ValueError(f"set_system: the new system has {sysd.n} states, the stepper "
                                 f"{self._base.n}; build a new DiscreteStepper instead")
            base = _Base(sysd, self._terms, self.modal if modal is None else modal)
            self._bases[token] = base
            while len(self._bases) > self.cache_size:
                self._bases.popitem(last=False)
        else:
            self._bases.move_to_end(token)
        x = None if self._xi is None else self._base.to_x(self._xi)
        self._base = base
        self._last_h = None
        self._last_d = None
        self._exact = {}
        self._out_cache = None
        if x is not None:
            self._alloc_work(base.to_xi(x))
        if self._terms is not None:
            self._dp_changed()

    def _alloc_work(self, xi: np.ndarray, extra: int = 0) -> None:
        """Buffers: the state ξ is the head of z = [ξ; input windows] (the fused
        product of dense coordinates), and the next state the head of zn."""
        n = self._base.n
        self._z = np.zeros(n + extra)
        self._zn = np.zeros(n + extra)
        self._z[:n] = xi
        self._xi = self._z[:n]
        self._xn = self._zn[:n]
        self._tmp = np.empty(n)
        self._ubuf = np.empty(self._base.sysd.nu)
        self._out_cache = None

    def discretisation(self, h: float) -> _Discrete:
        """The cached discretisation for the step ``h`` (computed on a miss)."""
        if h == self._last_h:
            return self._last_d
        key = self._exact.get(h)      # the few jittered floats of one step size
        d = self._cache.get(key) if key is not None else None
        if d is not None and d.base is self._base:
            self._cache.move_to_end(key)
            self._last_h, self._last_d = h, d
            return d
        t0 = time.perf_counter()
        base = self._base
        hk = step_size_key(h)
        miss = False
        if base.kind == "modal" and hk not in base.verified:
            miss = True                   # the check costs a dense discretisation
            if not _modal_holds(base, h):
                # the modal form is not exact to round-off at this step size
                x = base.to_x(self._xi)
                base.dense_fallback()
                self._alloc_work(base.to_xi(x))
                for k in [k for k, v in self._cache.items() if v.base is base]:
                    del self._cache[k]
                self._exact = {}
                if self._terms is not None:
                    self._dp_changed()
        if self._base.kind == "modal":
            self._base.verified.add(hk)
        key = (self._base.sysd.token, hk)
        d = self._cache.get(key)
        if d is None or d.base is not self._base:
            d = _Discrete(self._base, float(h), self._moved_columns())
            self.n_discretisations += 1
            miss = True
            self._cache[key] = d
            self._trim_cache()
        else:
            self._cache.move_to_end(key)
        if len(self._exact) > 64:
            self._exact.clear()
        self._exact[h] = key
        self._last_h, self._last_d = h, d
        if miss:
            self._note_work(t0, mount=False)
        return d

    def _moved_columns(self) -> tuple:
        """The columns of the parameters whose reference p_ref differs from
        the stepper's own (terms.p_ref): at a re-discretised mount, those
        that a host moves, whose hold integrals the discretisation computes
        with Φ and Γ (:meth:`_Discrete._combined`).  Empty at the start's
        reference, so an unchanged mount discretises as before."""
        if self._terms is None:
            return ()
        p0 = self._terms.p_ref
        moved = {i for i, (a, b) in enumerate(zip(self._p_ref.tolist(), p0.tolist())) if a != b}
        if not moved:
            return ()
        return tuple(k for k, i in enumerate(self._terms.column_param.tolist()) if i in moved)

    def _trim_cache(self) -> None:
        """Drop the least recently used discretisations beyond ``cache_size``
        entries or ``cache_bytes`` of arrays (the newest always stays)."""
        cache = self._cache
        while len(cache) > 1 and (len(cache) > self.cache_size
                                  or self.cache_nbytes > self.cache_bytes):
            cache.popitem(last=False)

    @property
    def cache_nbytes(self) -> int:
        """Memory of the cached discretisations' arrays [bytes]."""
        return sum(d.nbytes() for d in self._cache.values())

    def _note_work(self, t0: float, mount: bool) -> None:
        """Add the work since ``t0`` (perf_counter) to this step's account:
        caused by a mount change, or by the step size (unless a mount
        re-discretisation in this step made it necessary)."""
        self._work_s += time.perf_counter() - t0
        if mount:
            self._work_mount = True
        elif not self._work_mount:
            self._work_size = True

    # ------------------------------------------------------------------ parameters
    @property
    def parameters(self) -> np.ndarray:
        """The live parameter vector ``p`` (a copy)."""
        return self._p.copy()

    def set_parameters(self, p) -> None:
        """Parameters for the next steps (held over each step, like the inputs)."""
        if self._terms is None:
            raise ValueError("set_parameters: this stepper has no parameter terms")
        # Python lists, not numpy reductions: a numpy reduction of a few values costs
        # several µs, and this runs every step of a host that moves the mount
        p = np.asarray(p, float)
        pl = p.tolist() if p.shape == self._p.shape else None
        if pl is None or not all(map(math.isfinite, pl)):
            raise ValueError(f"set_parameters: expected {self._p.shape[0]} finite values")
        old = self._p.tolist()
        if pl != old:
            self._p[:] = p
            self._dp_changed([i for i, (a, b) in enumerate(zip(pl, old)) if a != b])

    def _set_active(self, act: list) -> None:
        """The changed columns of the correction (its matrices are kept
        while they stay the same)."""
        key = tuple(act)
        if key != self._act_key:
            self._act_key = key
            self._act = np.array(act, dtype=np.intp)
            self._corr = None
            self._out_cache = None

    def _dp_changed(self, changed: list | None = None) -> None:
        """Prepare the correction for p − p_ref (the per-column matrices are
        kept while the set of changed columns stays the same).

        ``changed``: the parameters that moved since the last call, when
        only they did (:meth:`set_parameters`); then p − p_ref is updated for
        them alone.  Without it, or after p_ref has changed, everything is
        recomputed.  In Python floats, not numpy: this runs every step of a
        host that moves the mount, and on a few tens of values each numpy
        operation costs more than the arithmetic (the same IEEE operations
        either way)."""
        rc = self._ref_lists
        if changed is None or rc is None or rc[0] is not self._p_ref \
                or rc[1] is not self._p_scale:
            colp = self._terms.column_param.tolist()
            cols_of = [[] for _ in range(self._p.shape[0])]
            for k, i in enumerate(colp):
                cols_of[i].append(k)
            pref, scale = self._p_ref.tolist(), self._p_scale.tolist()
            diff = [a - b for a, b in zip(self._p.tolist(), pref)]
            relv = [abs(d) / c for d, c in zip(diff, scale)]
            nz = {i for i, d in enumerate(diff) if d != 0.0}
            # p − p_ref per parameter, its relative size and the moved parameters,
            # kept with what they were computed from for the next change of a few
            self._ref_lists = rc = (self._p_ref, self._p_scale, pref, scale, colp, cols_of,
                                    diff, relv, nz)
            moved = True
        else:
            _, _, pref, scale, colp, cols_of, diff, relv, nz = rc
            p = self._p
            moved = False
            for i in changed:
                d = float(p[i]) - pref[i]
                diff[i] = d
                relv[i] = abs(d) / scale[i]
                if (d != 0.0) != (i in nz):
                    moved = True
                    if d != 0.0:
                        nz.add(i)
                    else:
                        nz.discard(i)
        if moved:
            # the columns of the moved parameters, ascending (each column is one
            # parameter's)
            self._set_active(sorted(c for i in nz for c in cols_of[i]))
        act = self._act_key
        self._live = bool(act)      # a correction is stepped (some column changed)
        self._dp_a = np.array([diff[colp[k]] for k in act], dtype=float)
        self._settle = 0
        self._minv = None                # (I − diag(dp) N0)⁻¹ diag(dp) for the current step
        self._rel = max(relv) if act else 0.0

    def _rel_change(self) -> float:
        """Largest |p − p_ref| / max(|p_ref|, floor) over the parameters."""
        return self._rel

    def _correction(self, d: _Discrete):
        """Matrices of the implicit correction for the changed columns and
        the step of ``d``: F_a (a, n), (Ψ0 − Ψ1) E_a, Ψ1 E_a (n, a) and
        N0 = F_a Ψ1 E_a (a, a); kept while the columns and the step stay."""
        c = self._corr
        if c is None or c[0] is not d:
            act = self._act
            if not d.has_psi(act):     # the hold integrals: an exponential of size n + 2a
                t0 = time.perf_counter()
                d.psi(act)
                self.n_hold_integrals += 1
                self._note_work(t0, mount=True)
                self._trim_cache()
            Psa, Psb = d.psi(act)
            Fa = np.ascontiguousarray(self._base.F[act])
            c = (d, Fa, Psa, Psb, Fa @ Psb)
            self._corr = c
            self._minv = None
            self._gbuf = np.empty(act.size)
            self._fbuf = np.empty(act.size)
        if self._minv is None:
            # f_{k+1} = diag(dp) F_a x_{k+1},  x_{k+1} = r + Ψ1 E_a f_{k+1}
            #   =>  f_{k+1} = (I − diag(dp) N0)⁻¹ diag(dp) F_a r
            dp_a = self._dp_a
            if dp_a.size == 1:       # one parameter changed: a scalar
                m = 1.0 - dp_a[0] * c[4][0, 0]
                ok = abs(m) > 1e-12 * (1.0 + abs(dp_a[0] * c[4][0, 0]))
                self._minv = np.array([[dp_a[0] / m]]) if ok else False
            else:
                Mi = np.eye(dp_a.size) - dp_a[:, None] * c[4]
                try:
                    minv = np.linalg.inv(Mi)
                except np.linalg.LinAlgError:
                    minv = None
                # a cheap condition estimate (1-norms) instead of an SVD per change
                if (minv is None or not np.isfinite(minv).all()
                        or np.abs(Mi).sum(0).max() * np.abs(minv).sum(0).max() > 1e12):
                    self._minv = False
                else:
                    self._minv = np.ascontiguousarray(minv * dp_a[None, :])
        return c

    def _rediscretise(self) -> None:
        """Make the current parameters the exact reference.

        In the system's own coordinates: the bounded path (one matrix
        exponential at each step size; the modal form would add an
        eigen-decomposition and, at every step size, its check against the
        dense discretisation, for steps that agree to 1e-10 of each output's
        peak either way)."""
        t0 = time.perf_counter()
        self._work_mount = True        # the discretisation at the new mount is its work
        p = self._p.copy()
        system = self._rebuild(p)
        self._p_ref = p
        self._p_scale = np.maximum(np.abs(p), self._floor)
        self.n_rediscretisations += 1
        self.set_system(system, token=("p", tuple(p.tolist())), modal=False)
        self._note_work(t0, mount=True)

    # ------------------------------------------------------------------ state
    def reset(self, t0: float = 0.0) -> None:
        """Back to rest (x = 0, no input history) at time ``t0``; the cache stays."""
        self._t0 = float(t0)
        self._t = float(t0)
        self._alloc_work(np.zeros(self._base.n))
        self.hist.clear()
        self._started = False
        self._n_steps = 0

    @property
    def t(self) -> float:
        """Current time [s]."""
        return self._t

    @property
    def x(self) -> np.ndarray:
        """Current state in the system's own coordinates (a copy)."""
        return self._base.to_x(self._xi)

    @property
    def n_steps(self) -> int:
        """Steps taken since the last reset."""
        return self._n_steps

    def get_state(self) -> dict[str, Any]:
        """The whole stepping state as plain values and float arrays (copies)."""
        st = {
            "version": STATE_VERSION, "n_states": self._base.n,
            "physical_inputs": list(self.physical_inputs), "kind": self._base.kind,
            "t0": self._t0, "t": self._t, "started": self._started, "n_steps": self._n_steps,
            "xi": self._xi.copy(), "x": self.x,
            "history": self.hist.get_state(),
        }
        if self._terms is not None:
            st["p"] = self._p.copy()
            st["p_ref"] = self._p_ref.copy()
            st["settle"] = int(self._settle)
        return st

    def check_state(self, state: Mapping) -> list[str]:
        """Problems with ``state`` (empty: :meth:`set_state` will take it)."""
        if not isinstance(state, Mapping):
            return ["stepper state: not a mapping"]
        if state.get("version") != STATE_VERSION:
            return [(f"stepper state: version {state.get('version')!r} (expected "
                    f"{STATE_VERSION})")]
        problems = []
        n = self._base.n
        if state.get("n_states") != n:
            problems.append(f"stepper state: {state.get('n_states')!r} states, this model has {n}")
        if list(state.get("physical_inputs", [])) != list(self.physical_inputs):
            problems.append(f"stepper state: inputs {state.get('physical_inputs')!r}, this model "
                            f"has {list(self.physical_inputs)!r}")
        for k in ("t0", "t"):
            v = state.get(k)
            if not isinstance(v, float) or not math.isfinite(v):
                problems.append(f"stepper state: {k} = {v!r} (allowed: finite float)")
        if not isinstance(state.get("started"), bool):
            problems.append("stepper state: 'started' is not a boolean")
        ns = state.get("n_steps")
        if not isinstance(ns, int) or isinstance(ns, bool) or ns < 0:
            problems.append(f"stepper state: n_steps = {ns!r} (allowed: integer >= 0)")
        for k in ("xi", "x"):
            a = state.get(k)
            if not isinstance(a, np.ndarray) or a.shape != (n,) or not np.isfinite(a).all():
                problems.append(f"stepper state: {k} is not {n} finite values")
        if state.get("kind") not in ("modal", "dense"):
            problems.append(f"stepper state: kind {state.get('kind')!r}")
        if self._terms is not None:
            P = self._p.shape[0]
            for k in ("p", "p_ref"):
                a = state.get(k)
                if not isinstance(a, np.ndarray) or a.shape != (P,) or not np.isfinite(a).all():
                    problems.append(f"stepper state: {k} is not {P} finite values")
            s = state.get("settle")
            if not isinstance(s, int) or isinstance(s, bool) or s < 0:
                problems.append(f"stepper state: settle = {s!r}")

        elif "p" in state:
            problems.append("stepper state: has parameters, this stepper has none")
        h = state.get("history")
        if not isinstance(h, Mapping):
            problems.append("stepper state: no history")
        else:
            problems += self.hist.check_state(h)
        return problems

    def set_state(self, state: Mapping) -> None:
        """Restore a state from :meth:`get_state` (checked first; copied).

        Raises
        ------
        ValueError
            Every problem with ``state``; nothing is changed then.
        """
        problems = self.check_state(state)
        if problems:
            raise ValueError("set_state: " + "; ".join(problems))
        if self._terms is not None:
            p_ref = np.array(state["p_ref"], float)
            if not np.array_equal(p_ref, self._p_ref):
                self._p_ref = p_ref
                self._p_scale = np.maximum(np.abs(p_ref), self._floor)
                self.set_system(self._rebuild(p_ref), token=("p", tuple(p_ref.tolist())))
        if state["kind"] == "dense" and self._base.kind == "modal":
            # the state's stepper had left the modal form (a step size where it is
            # not exact): leave it here too, as discretisation() does, rather than
            # carry the state through the modal basis and back (round-off)
            base = self._base
            base.dense_fallback()
            for k in [k for k, v in self._cache.items() if v.base is base]:
                del self._cache[k]
            self._exact = {}
            self._out_cache = None
        if self._terms is not None:
            self._p[:] = state["p"]
            self._dp_changed()
            self._settle = int(state["settle"])
        if state["kind"] == self._base.kind:
            xi = np.array(state["xi"], float)
        else:
            xi = self._base.to_xi(np.array(state["x"], float))
        self._alloc_work(xi)
        self.hist.set_state(state["history"])
        self._t0 = float(state["t0"])
        self._t = float(state["t"])
        self._started = bool(state["started"])
        self._n_steps = int(state["n_steps"])
        self._last_h = None
        self._last_d = None

    # ------------------------------------------------------------------ stepping
    def step(self, u_phys, h: float) -> None:
        """Advance over ``[t, t+h]`` with the physical inputs ``u_phys`` held.

        Parameters
        ----------
        u_phys : sequence of float
            Physical inputs in the order of :attr:`physical_inputs` [their units].
        h : float
            Step size [s], > 0.

        Raises
        ------
        ValueError
            A step size or an input that is not finite (the state is unchanged).
        StepDiverged
            The step would make the state non-finite (the state is unchanged).
        """
        self._work_s = 0.0
        self._work_size = self._work_mount = False
        try:
            self._step(u_phys, h)
        finally:
            self.last_work = (StepWork(self._work_size, self._work_mount, self._work_s)
                              if self._work_size or self._work_mount else None)

    def _step(self, u_phys, h: float) -> None:
        if not (h > 0.0 and math.isfinite(h)):
            raise ValueError(f"step size h: {h!r} is not allowed (allowed: finite, > 0 s)")
        isfinite = math.isfinite
        for i in range(self.n_phys):
            if not isfinite(u_phys[i]):
                raise ValueError(f"physical input {self.physical_inputs[i]}: {u_phys[i]!r} is "
                                 "not allowed (allowed: finite)")
        if self._live:
            self._settle += 1
            if self._settle > SETTLE_STEPS or self._rel_change() > REL_CHANGE_MAX:
                self._rediscretise()
        d = self._last_d if h == self._last_h else self.discretisation(h)
        live = self._live
        base = self._base
        sysd = base.sysd
        hist = self.hist
        t = self._t
        if not self._started:
            hist.lay_zero_rows(self._t0, d.h, d.keep_rows - 1)
            self._started = True
        N = hist.push(u_phys, t, h, d.h, t - sysd.tau_max - 2.0 * h, d.keep_rows)

        xi, xn = self._xi, self._xn
        lo = N - d.K + 1
        uniform = sysd.nu and d.windows and self.uniform_path and lo >= hist.uni_from and lo >= 0
        if uniform and d.M is not None:
            # dense: one product [Φ | G] @ [x; windows]
            z = self._z
            need = d.M.shape[1]
            if z.shape[0] < need:
                self._alloc_work(xi.copy(), need - base.n)
                xi, xn, z = self._xi, self._xn, self._z
            W, Kw, c = hist.W, d.Kw, base.n
            for s_ in d.srcs:
                z[c:c + Kw] = W[s_, lo:lo + Kw]
                c += Kw
            np.dot(d.M, z[:need], out=xn)
        else:
            tmp = self._tmp
            d.propagate(xi, xn)
            if uniform:
                W, Kw = hist.W, d.Kw
                for s_, G in d.windows:
                    np.dot(G, W[s_, lo:lo + Kw], out=tmp)
                    np.add(xn, tmp, out=xn)
            elif sysd.nu:
                self._ubuf[:] = hist.averages(t - sysd.delays, h, sysd.src)
                np.dot(d.Gamma, self._ubuf, out=tmp)
                np.add(xn, tmp, out=xn)
        if live:
            tmp = self._tmp
            _, Fa, Psa, Psb, _ = self._correction(d)
            minv = self._minv
            if minv is False:        # the implicit system is singular: be exact instead
                hist.pop()
                self._rediscretise()
                return self._step(u_phys, h)
            g, f = self._gbuf, self._fbuf
            np.dot(Fa, xi, out=g)                       # f_k = dp F_a x_k
            np.multiply(self._dp_a, g, out=f)
            np.dot(Psa, f, out=tmp)
            np.add(xn, tmp, out=xn)                     # r = Φ x_k + Γ ū + (Ψ0 − Ψ1) E_a f_k
            np.dot(Fa, xn, out=g)
            np.dot(minv, g, out=f)                      # f_{k+1}
            np.dot(Psb, f, out=tmp)
            np.add(xn, tmp, out=xn)
        if not isfinite(float(np.dot(xn, xn))):
            hist.pop()
            raise StepDiverged(f"the step at t = {self._t!r} s would make the state "
                               "non-finite (the response grows without bound)")
        # swap the buffers: the new state is the head of the other z
        self._z, self._zn = self._zn, self._z
        self._xi, self._xn = xn, xi
        self._t += h
        self._n_steps += 1

    # ------------------------------------------------------------------ outputs
    def _output_maps(self, rows):
        """C, D and the parameter part (Ec of the changed columns) of the
        selected output rows in ξ (cached per selection)."""
        c = self._out_cache
        if c is not None and c[0] is rows:
            return c
        base = self._base
        sel = slice(None) if rows is None else np.asarray(rows, np.intp)
        Cs = np.ascontiguousarray(base.C[sel])
        Ds = np.ascontiguousarray(base.sysd.D[sel])
        Ec_a = Fa = None
        if self._live:
            Ec_a = np.ascontiguousarray(base.Ec[sel][:, self._act])
            Fa = np.ascontiguousarray(base.F[self._act])
        k = Cs.shape[0]
        c = (rows, Cs, Ds, bool(np.any(Ds)), np.empty(k), np.empty(k), Ec_a, Fa,
             None if Fa is None else np.empty(Fa.shape[0]))
        self._out_cache = c
        return c

    def outputs(self, u_phys, out: np.ndarray | None = None, rows=None) -> np.ndarray:
        """``y(t) = C x(t) + D u(t)`` with ``u_phys`` the physical inputs at ``t``.

        Parameters
        ----------
        u_phys : sequence of float
        out : ndarray, optional
            Filled and returned (shape (n_y,) or (len(rows),)).
        rows : tuple of int, optional
            Only these output rows (pass the same tuple object every time:
            its maps are cached by identity).
        """
        _, Cs, Ds, d_nonzero, ybuf, ytmp, Ec_a, Fa, gbuf = self._output_maps(rows)
        y = ybuf if out is None else out
        xi = self._xi
        np.dot(Cs, xi, out=y)
        if Ec_a is not None:
            # C(p) = C(p_ref) + Ec diag(dp) Fᵀ (F's changed rows kept with the maps:
            # the same contiguous copy of them as F[act] makes)
            np.dot(Fa, xi, out=gbuf)
            np.multiply(self._dp_a, gbuf, out=gbuf)
            np.dot(Ec_a, gbuf, out=ytmp)
            np.add(y, ytmp, out=y)
        if d_nonzero:
            u = self._channels_at_t(u_phys)
            np.dot(Ds, u, out=ytmp)
            np.add(y, ytmp, out=y)
        return y.copy() if out is None else y

    def input_channels(self, u_phys) -> np.ndarray:
        """``u(t)``: every channel's value at the current time [input units]."""
        return self._channels_at_t(u_phys).copy()

    def _channels_at_t(self, u_phys) -> np.ndarray:
        sysd = self._base.sysd
        if not sysd.any_delayed:
            # every channel is a physical input now (the gear on the runway): the
            # same values as below, without the arrays a step's output read
            # would otherwise build
            u = self._ubuf
            for j, s in enumerate(sysd.src_list):
                u[j] = float(u_phys[s])
            return u
        cur = np.array([float(u_phys[i]) for i in range(self.n_phys)])
        u = self._ubuf
        if not self._started:
            u[:] = np.where(sysd.delayed, 0.0, cur[sysd.src])
            return u
        hist = self.hist
        snap = SNAP_TOL * hist.H[hist.N - 1]
        tq = self._t - sysd.delays + snap
        vals = hist.values_at(tq, sysd.src)
        # a delay shorter than the snap tolerance reads the current input
        now = tq >= self._t
        u[:] = np.where(sysd.delayed & ~now, vals, cur[sysd.src])
        return u
