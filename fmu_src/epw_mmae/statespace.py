"""The aeroelastic model as a linear state space with named channels.

The paper's MMAE in flight at V (or on the runway while taxiing):

    (M + M_a) q̈ + (D + G + D_a) q̇ + (K + K_a) q = C_w x_w + C_g x_g + D_g w_g + B_r h
    ẋ_w = A_w x_w + B_wd q̇ + B_w q                    (Wagner lag states)
    ẋ_g = A_g x_g + B_g w_g                            (Küssner gust states)

``M, D, G, K`` are the coupled structural matrices (:mod:`epw_mmae.coupled`),
``M_a, D_a, K_a, C_w, ...`` the strip aerodynamics (:mod:`epw_mmae.aero.strips`)
of the wing, the horizontal tail and each nacelle's horizontal and vertical
thin lifting surface, ``w_g`` the vertical gust at each strip (the gust at the
nose delayed by the distance to the strip's leading edge / V, where the
Küssner function starts: one input channel per strip, with
its delay in :attr:`LinearSystem.input_delays`), ``h`` the runway elevation
under the nose and main gear acting through the tyre springs.  With
``x = [q, q̇, x_w, x_g]``:

    x' = A x + B u,     y = C x + D u.

Outputs (increments from the 1 g state, which is x = 0): the section bending
moments by force summation (:mod:`epw_mmae.loads`) with the aerodynamic
strip forces of the free body, the engine centre-of-mass displacement and
vertical acceleration, and the bond deflections and forces.

The mount parameters ``b_d``, ``d_d`` and ``H_p`` enter ``K`` and ``D``
linearly and not ``M``: :func:`build_model` does the heavy work once (finite
elements, modes, strips, the inverse mass matrix) and
:meth:`AeroelasticModel.system` assembles ``A, B, C, D`` for given mount
parameters in a few milliseconds.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.linalg as la

from . import interface, limits
from .aero.layout import StripSet, strip_set
from .aero.strips import StripAero, build_strip_aero
from .aircraft import Aircraft, AircraftError
from .coupled import Mode, label_modes, matrices, track
from .engines import EngineInputs, preset_inputs
from .loads import strip_section_operator
from .structural import StructuralModel, build_structural_model, model_errors
from .structure.fe import NDOF

__all__ = [
    "AeroelasticModel",
    "LinearSystem",
    "MountTerms",
    "build_model",
    "mount_inputs",
    "mount_parameter_names",
    "mount_vector",
    "root_participation",
]

# A root is structural (aeroelastic) when most of its participation lies in q and q̇
# (see root_participation); the aerodynamic lag and gust roots have little.
STRUCTURAL_SHARE = 0.5
NEUTRAL_ROOT_TOL = 1e-2  # [1/s] roots smaller than this are the neutral rigid-body ones


@dataclass(frozen=True)
class LinearSystem:
    """x' = A x + B u, y = C x + D u with named channels.

    Each input channel is a delayed copy of one physical input:
    ``u_j(t) = input_source[j](t - input_delays[j])``.

    Attributes
    ----------
    A, B, C, D : ndarray
    state_names, input_names, output_names : tuple of str
    output_units : tuple of str
    input_source : tuple of str
        Physical input of each channel (``gust.w_y`` [m/s],
        ``runway.h_nose``, ``runway.h_main`` [m]).
    input_delays : ndarray
        Delay of each channel [s].
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    output_units: tuple[str, ...]
    input_source: tuple[str, ...]
    input_delays: np.ndarray

    def index(self, kind: str, name: str) -> int:
        """Position of a named ``state``, ``input`` or ``output``."""
        names = {"state": self.state_names, "input": self.input_names,
                 "output": self.output_names}[kind]
        try:
            return names.index(name)
        except ValueError:
            raise KeyError(f"no {kind} named {name!r}") from None

    def select_outputs(self, names) -> LinearSystem:
        """The same system with only the outputs ``names``, in that order.

        Raises
        ------
        KeyError
            A name that is not an output (all missing names in one error).
        """
        pos = {n: i for i, n in enumerate(self.output_names)}
        missing = [n for n in names if n not in pos]
        if missing:
            raise KeyError(f"no outputs named {missing!r}")
        rows = np.array([pos[n] for n in names], dtype=np.intp)
        return replace(self, C=self.C[rows], D=self.D[rows], output_names=tuple(names),
                       output_units=tuple(self.output_units[i] for i in rows))

    def physical_input_matrix(self, physical: tuple[str, ...]) -> np.ndarray:
        """E (n_u x n_phys) with u = E p when all delays are ignored."""
        E = np.zeros((len(self.input_names), len(physical)))
        for j, s in enumerate(self.input_source):
            E[j, physical.index(s)] = 1.0
        return E


#: [N/m or N m/rad, N s/m or N m s/rad, N m s] scales of the mount parameters
#: under which changes count absolutely (a stiffness of 1e5 is a hundredth of a
#: soft spring; a damping of 1e3 and a kinetic moment of 1e4 are negligible)
MOUNT_FLOORS = {"b_d": 1.0e5, "d_d": 1.0e3, "H_p": 1.0e4}

MOUNT_KEYS = tuple([f"b_d{k}" for k in range(1, 7)] + [f"d_d{k}" for k in range(1, 7)] + ["H_p"])


def mount_parameter_names(engine_names) -> tuple[str, ...]:
    """Names of the mount parameter vector ``p``: per engine ``b_d1..6``,
    ``d_d1..6``, ``H_p`` (13 values) [N/m, N m/rad; N s/m, N m s/rad; N m s]."""
    return tuple(f"{e}.{k}" for e in engine_names for k in MOUNT_KEYS)


def mount_vector(inputs: dict[str, EngineInputs], engine_names) -> np.ndarray:
    """The mount parameter vector ``p`` of :func:`mount_parameter_names`."""
    return np.array([v for e in engine_names
                     for v in (*inputs[e].b_d, *inputs[e].d_d, inputs[e].H_p)], float)


def mount_inputs(p, engine_names) -> dict[str, EngineInputs]:
    """Engine inputs from a mount parameter vector (inverse of :func:`mount_vector`)."""
    p = [float(v) for v in p]
    out = {}
    for i, e in enumerate(engine_names):
        q = p[13 * i:13 * i + 13]
        out[e] = EngineInputs(b_d=tuple(q[:6]), d_d=tuple(q[6:12]), H_p=q[12])
    return out


@dataclass(frozen=True)
class MountTerms:
    """How the mount parameters enter the state space: affinely, each through
    a term of rank one (a bond) or two (the rotors).

        A(p) = A(p_ref) + E diag(Δp[column_param]) Fᵀ
        C(p) = C(p_ref) + Ec diag(Δp[column_param]) Fᵀ,      Δp = p − p_ref

    (B and D do not depend on the mount.)

    Attributes
    ----------
    names : tuple of str
        Mount parameters (:func:`mount_parameter_names`).
    p_ref : ndarray (P,)
        Reference values [their units].
    column_param : ndarray (R,) of int
        Parameter of each rank-one column.
    order : ndarray (R,) of int
        2 where the column acts on a displacement (a stiffness: its effect
        over a step h scales with h²), 1 on a velocity (damping, rotors).
    E : ndarray (n_x, R)
    F : ndarray (n_x, R)
    Ec : ndarray (n_y, R)
    floor : ndarray (P,)
        Scale below which a parameter's change is measured absolutely
        (:data:`MOUNT_FLOORS`: a released bond's stiffness may be 0).
    """

    names: tuple[str, ...]
    p_ref: np.ndarray
    column_param: np.ndarray
    order: np.ndarray
    E: np.ndarray
    F: np.ndarray
    Ec: np.ndarray
    floor: np.ndarray

    def select(self, output_rows, names) -> MountTerms:
        """The terms for a system whose outputs are ``output_rows`` of this
        one's (see :meth:`LinearSystem.select_outputs`) and whose parameter
        vector is ordered as ``names`` (a permutation of :attr:`names`)."""
        pos = {n: i for i, n in enumerate(self.names)}
        perm = np.array([pos[n] for n in names], dtype=np.intp)   # new k = old perm[k]
        inv = np.empty_like(perm)
        inv[perm] = np.arange(perm.size)
        return replace(self, names=tuple(names), p_ref=self.p_ref[perm],
                       column_param=inv[self.column_param], Ec=self.Ec[np.asarray(output_rows)],
                       floor=self.floor[perm])


def _output_spec(ac: Aircraft):
    """Names, units and descriptions of the output channels (the interface
    module's table for this aircraft's engines)."""
    chans = interface.output_channels(ac.engine_names)
    return (tuple(c.name for c in chans), tuple(c.unit for c in chans),
            tuple(c.description for c in chans))


EXTRA_COMPONENTS = tuple(c for c in interface.COMPONENTS if c != "M_x")
_COMPONENT_INDEX = {c: i for i, c in enumerate(interface.COMPONENTS)}


def _section_names(ac: Aircraft) -> tuple[str, ...]:
    return interface.section_names(ac.engine_names)


@dataclass(frozen=True, eq=False)
class AeroelasticModel:
    """Everything that does not depend on the mount parameters.

    Build with :func:`build_model`; :meth:`system` gives the state space for
    any mount parameters cheaply.

    Attributes
    ----------
    structural : StructuralModel
    V : float
        Airspeed (flight) or ground speed (taxi) [m/s].
    rho : float
        Air density [kg/m^3].
    a_inf : float
        Speed of sound [m/s]; the lift slopes' Mach number is V / a_inf.
    case : str
    aero_on : bool
    aero : StripAero or None
    strips : StripSet
    physical_inputs : tuple of str
    output_names, output_units, output_descriptions : tuple of str
    """

    structural: StructuralModel
    V: float
    rho: float
    a_inf: float
    case: str
    aero_on: bool
    aero: StripAero | None
    strips: StripSet
    physical_inputs: tuple[str, ...]
    output_names: tuple[str, ...]
    output_units: tuple[str, ...]
    output_descriptions: tuple[str, ...]
    _M_inv: np.ndarray = field(repr=False)
    _B_runway: np.ndarray = field(repr=False)     # (n, 2) generalised force per m of h
    _L_strip: dict = field(repr=False)            # section -> (6, n_s) per lift, per moment
    _state_names: tuple = field(repr=False)
    _input_names: tuple = field(repr=False)
    _input_source: tuple = field(repr=False)
    _input_delays: np.ndarray = field(repr=False)
    _cache: dict = field(default_factory=dict, repr=False, compare=False)   # per-model results

    @property
    def aircraft(self) -> Aircraft:
        return self.structural.aircraft

    def original_inputs(self) -> dict[str, EngineInputs]:
        """Engine inputs of the aircraft file's original mount."""
        return preset_inputs(self.aircraft, "original")

    # ------------------------------------------------------------------
    def system(self, inputs: dict[str, EngineInputs] | None = None) -> LinearSystem:
        """State space for the mount parameters ``inputs`` (default: the
        original mount)."""
        inputs = self.original_inputs() if inputs is None else inputs
        A, B, Aq, Bq, n_gust = self._state_equations(inputs)
        nx, nu = B.shape
        C, D = self._outputs(inputs, Aq, Bq, nx, nu, n_gust)
        return LinearSystem(A=A, B=B, C=C, D=D, state_names=self._state_names,
                            input_names=self._input_names, output_names=self.output_names,
                            output_units=self.output_units, input_source=self._input_source,
                            input_delays=self._input_delays)

    def state_matrix(self, inputs: dict[str, EngineInputs] | None = None) -> np.ndarray:
        """A of :meth:`system` alone (the same array, without the outputs'
        rows C, D that a stability check does not need)."""
        inputs = self.original_inputs() if inputs is None else inputs
        return self._state_equations(inputs)[0]

    def _state_equations(self, inputs):
        """(A, B, Aq, Bq, n_gust): the state equations and the rows
        q̈ = Aq x + Bq u the outputs are built from."""
        cm = self.structural.coupled
        n = cm.n
        _M, Dm, K, _ = matrices(cm, inputs)
        a = self.aero
        n_s = self.strips.strips.n_s
        n_w = a.n_w if a is not None else 0
        n_g = a.n_g if a is not None else 0
        nx = 2 * n + n_w + n_g
        n_gust = n_s if "gust.w_y" in self.physical_inputs else 0
        n_run = 2 if self.case == "ground" else 0
        nu = n_gust + n_run
        Mi = self._M_inv
        K_t = K + (a.K_a if a is not None else 0.0)
        D_t = Dm + (a.D_a if a is not None else 0.0)
        # q̈ = Aq x + Bq u
        Aq = np.zeros((n, nx))
        Aq[:, :n] = -Mi @ K_t
        Aq[:, n:2 * n] = -Mi @ D_t
        Bq = np.zeros((n, nu))
        if a is not None:
            Aq[:, 2 * n:2 * n + n_w] = Mi @ a.C_w
            Aq[:, 2 * n + n_w:] = Mi @ a.C_g
            if n_gust:
                Bq[:, :n_gust] = Mi @ a.D_g
        if n_run:
            Bq[:, n_gust:] = Mi @ self._B_runway
        A = np.zeros((nx, nx))
        B = np.zeros((nx, nu))
        A[:n, n:2 * n] = np.eye(n)
        A[n:2 * n] = Aq
        B[n:2 * n] = Bq
        if a is not None:
            sw = slice(2 * n, 2 * n + n_w)
            sg = slice(2 * n + n_w, nx)
            A[sw, :n] = a.B_w
            A[sw, n:2 * n] = a.B_wd
            A[sw, sw] = a.A_w
            A[sg, sg] = a.A_g
            if n_gust:
                B[sg, :n_gust] = a.B_g
        return A, B, Aq, Bq, n_gust

    def _strip_force_rows(self, Aq, Bq, nx, nu, n_gust):
        """Strip lift and moment (per strip, times width) as rows over x, u."""
        a = self.aero
        n = self.structural.coupled.n
        n_w = a.n_w
        out = []
        for lm in (a.lift, a.moment):
            Cx = np.zeros((lm.q.shape[0], nx))
            Cx[:, :n] = lm.q
            Cx[:, n:2 * n] = lm.qd
            Cx[:, 2 * n:2 * n + n_w] = lm.x_w
            Cx[:, 2 * n + n_w:] = lm.x_g
            Cx += lm.qdd @ Aq
            Du = lm.qdd @ Bq
            if n_gust:
                Du[:, :n_gust] += lm.w_g
            w = a.width[:, None]
            out.append((w * Cx, w * Du))
        return out

    def _outputs(self, inputs, Aq, Bq, nx, nu, n_gust):
        sm = self.structural
        cm = sm.coupled
        n = cm.n
        rows_C, rows_D = [], []
        strip_rows = self._strip_force_rows(Aq, Bq, nx, nu, n_gust) if self.aero else None

        def load_row(section: str, comp: int):
            Lq = sm.loads.L_qdd[section][comp]
            c = Lq @ Aq
            d = Lq @ Bq
            if strip_rows is not None:
                Ls = self._L_strip[section]
                for (Cx, Du), Lk in zip(strip_rows, Ls):
                    c = c + Lk[comp] @ Cx
                    d = d + Lk[comp] @ Du
            return c, d

        for e in self.aircraft.engine_names:
            for sec in (f"{e}.pylon_root", f"{e}.wing_section"):
                c, d = load_row(sec, 3)
                rows_C.append(c)
                rows_D.append(d)
        c, d = load_row("wing_root", 3)
        rows_C.append(c)
        rows_D.append(d)
        for e in self.aircraft.engine_names:
            S = cm.S_cm[e]
            for row, acc in ((S[1], False), (S[2], False), (S[1], True)):
                c = np.zeros(nx)
                if acc:
                    c = row @ Aq
                    d = row @ Bq
                else:
                    c[:n] = row
                    d = np.zeros(nu)
                rows_C.append(c)
                rows_D.append(d)
            sl = cm.idx_d[e]
            for k in range(6):
                c = np.zeros(nx)
                c[sl.start + k] = 1.0
                rows_C.append(c)
                rows_D.append(np.zeros(nu))
            b, dd = inputs[e].b_d, inputs[e].d_d
            for k in range(6):
                c = np.zeros(nx)
                c[sl.start + k] = b[k]
                c[n + sl.start + k] = dd[k]
                rows_C.append(c)
                rows_D.append(np.zeros(nu))
        for sec in _section_names(self.aircraft):
            for comp in EXTRA_COMPONENTS:
                c, d = load_row(sec, _COMPONENT_INDEX[comp])
                rows_C.append(c)
                rows_D.append(d)
        return np.array(rows_C), np.array(rows_D).reshape(len(rows_C), nu)

    def _acceleration_output_map(self) -> np.ndarray:
        """Λ (n_y, n): the part of each output row that is Λ q̈ (section loads
        by force summation, engine CM acceleration), as ``_outputs`` builds
        them from the q̈ rows ``Aq``."""
        sm = self.structural
        cm = sm.coupled
        n = cm.n
        a = self.aero
        strip_qdd = None
        if a is not None:
            strip_qdd = [a.width[:, None] * lm.qdd for lm in (a.lift, a.moment)]

        def load_row(section, comp):
            r = sm.loads.L_qdd[section][comp].copy()
            if strip_qdd is not None:
                for Sq, Lk in zip(strip_qdd, self._L_strip[section]):
                    r = r + Lk[comp] @ Sq
            return r

        rows = {}
        for sec in _section_names(self.aircraft):
            for comp, i in _COMPONENT_INDEX.items():
                rows[f"{sec}.{comp}"] = load_row(sec, i)
        for e in self.aircraft.engine_names:
            rows[f"{e}.cm.a_y"] = cm.S_cm[e][1]
        zero = np.zeros(n)
        return np.array([rows.get(name, zero) for name in self.output_names])

    def mount_terms(self, inputs: dict[str, EngineInputs] | None = None) -> MountTerms:
        """The affine mount structure of :meth:`system` about ``inputs``
        (default: the original mount); see :class:`MountTerms`."""
        inputs = self.original_inputs() if inputs is None else inputs
        cm = self.structural.coupled
        n = cm.n
        a = self.aero
        nx = 2 * n + (a.n_w + a.n_g if a is not None else 0)
        engines = self.aircraft.engine_names
        names = mount_parameter_names(engines)
        Mi = self._M_inv
        Lam = self._acceleration_output_map()
        out_index = {nm: i for i, nm in enumerate(self.output_names)}
        E_q, F_cols, col_param, order, direct = [], [], [], [], []
        for ie, e in enumerate(engines):
            base = 13 * ie
            sl = cm.idx_d[e]
            for k in range(6):
                s_vec = np.zeros(n)
                s_vec[sl.start + k] = 1.0
                for j, block in ((k, 0), (6 + k, 1)):     # b_d: on q; d_d: on q̇
                    f = np.zeros(nx)
                    f[block * n:(block + 1) * n] = s_vec
                    E_q.append(-Mi @ s_vec)
                    F_cols.append(f)
                    col_param.append(base + j)
                    order.append(2 if block == 0 else 1)
                    direct.append(out_index.get(f"{e}.F_d{k + 1}"))
            # rotors: G_unit = a3 a1ᵀ − a1 a3ᵀ (F_aᵀ G_G F_a with G_G's pattern)
            a1, a3 = cm.F_a[e][0], cm.F_a[e][2]
            for e_vec, f_vec in ((-Mi @ a3, a1), (Mi @ a1, a3)):
                f = np.zeros(nx)
                f[n:2 * n] = f_vec
                E_q.append(e_vec)
                F_cols.append(f)
                col_param.append(base + 12)
                order.append(1)
                direct.append(None)
        E_q = np.array(E_q).T                       # (n, R)
        R = E_q.shape[1]
        E = np.zeros((nx, R))
        E[n:2 * n] = E_q
        Ec = Lam @ E_q
        for c, row in enumerate(direct):
            if row is not None:                     # F_dk = b_k q_dk + d_k dq_dk/dt
                Ec[row, c] += 1.0
        floor = np.array([MOUNT_FLOORS[k[:3] if k != "H_p" else "H_p"]
                          for _ in engines for k in MOUNT_KEYS])
        return MountTerms(names=names, p_ref=mount_vector(inputs, engines),
                          column_param=np.array(col_param, np.intp),
                          order=np.array(order, np.intp), E=E, F=np.array(F_cols).T, Ec=Ec,
                          floor=floor)

    # ------------------------------------------------------------------
    def eigenvalues(self, inputs=None) -> np.ndarray:
        """All eigenvalues of A [1/s]."""
        return la.eigvals(self.state_matrix(inputs))

    def _n_coupled_states(self) -> int:
        """Number of leading states that drive each other: q, q̇ and the
        Wagner lag states.  The Küssner gust states come last and only the
        gust input drives them, so A is block triangular: their roots are
        those of A_g (−β_j V/b, always decaying) and the other roots, with
        their eigenvectors (zero in x_g), are those of the leading block."""
        n = self.structural.coupled.n
        return 2 * n + (self.aero.n_w if self.aero is not None else 0)

    def roots(self, inputs=None, A: np.ndarray | None = None):
        """Eigenvalues λ [1/s] and right eigenvectors of A, and each root's
        structural share: its participation in the structural states q, q̇
        (:func:`root_participation`), which does not depend on the units or
        scaling of the lag states.  Aerodynamic lag roots have a small share.

        The roots of the gust states (−β_j V/b: nothing but the gust input
        drives them) are left out: the decomposition is that of the leading
        block of A (:meth:`_n_coupled_states`), exact for every other root,
        and the eigenvectors are padded with the zeros of the gust states.

        Parameters
        ----------
        inputs : dict, optional
            Mount parameters (default: original mount).
        A : ndarray, optional
            The state matrix of ``inputs`` if already assembled.
        """
        # the state matrix alone (the same array as system(inputs).A, without the
        # output rows, a twentieth of a tuning's time)
        A = self.state_matrix(inputs) if A is None else A
        k = self._n_coupled_states()
        n2 = 2 * self.structural.coupled.n
        if k == A.shape[0] or np.any(A[k:, :k]):
            return root_participation(A, n2)
        lam, X1, share = root_participation(A[:k, :k], n2)
        X = np.zeros((A.shape[0], k), dtype=complex)
        X[:k] = X1
        return lam, X, share

    def modes(self, inputs=None, f_max_hz: float | None = 15.0,
              reference: list[Mode] | None = None, roots=None) -> list[Mode]:
        """Aeroelastic modes at V: the oscillatory eigenvalues whose shapes
        live in the structural coordinates (structural share above
        ``STRUCTURAL_SHARE``), named by energy (or after the ``reference``
        modes by MAC), sorted by frequency.

        The aerodynamic lag and gust states give real eigenvalues; they are
        left out here (see :meth:`eigenvalues`).  ``roots``: the result of
        :meth:`roots` for the same ``inputs``, if already computed."""
        inputs = self.original_inputs() if inputs is None else inputs
        cm = self.structural.coupled
        lam, X, share = self.roots(inputs) if roots is None else roots
        Q = X[:cm.n]
        keep = (lam.imag > 2 * np.pi * 0.02) & (share > STRUCTURAL_SHARE)
        lam, Q = lam[keep], Q[:, keep]
        order = np.argsort(np.abs(lam))
        lam, Q = lam[order], Q[:, order]
        modes = label_modes(cm, inputs, lam, Q)
        if reference is not None:
            modes = track(reference, modes, W=cm.M)
        if f_max_hz is not None:
            modes = [m for m in modes if m.f_hz <= f_max_hz]
        return modes

    def max_growth_rate(self, inputs=None) -> float:
        """Largest real part of the eigenvalues [1/s], the neutral rigid-body
        roots left out: > 0 means the configuration is unstable at V (flutter
        or divergence).

        Every root counts, whatever its eigenvector: a pure lag or gust root
        decays at its own rate (−b_j V/b), so a growing root is an aeroelastic
        instability; filtering by structural share would only risk hiding one
        (the divergence root of a wing, whose eigenvector grows in the lag
        states with V, was hidden by an earlier share measure)."""
        A = self.state_matrix(inputs)
        k = self._n_coupled_states()
        if k < A.shape[0] and not np.any(A[k:, :k]):        # block triangular: see roots()
            lam = np.concatenate([la.eigvals(A[:k, :k]), self._trailing_roots(A[k:, k:])])
        else:
            lam = la.eigvals(A)
        # Without gravity the free aircraft is neutral in altitude and in
        # flight-path angle (pitch and climb together at zero incidence): a
        # Jordan block at λ = 0 that round-off splits into roots of about
        # 1e-4 1/s.  They are not instabilities.
        sel = np.abs(lam) > NEUTRAL_ROOT_TOL
        return float(lam.real[sel].max()) if sel.any() else 0.0

    def _trailing_roots(self, A_gg: np.ndarray) -> np.ndarray:
        """Eigenvalues of the gust states' block of A (the same for every
        mount: nothing of the mount enters it), computed once per model."""
        hit = self._cache.get("gust_roots")
        if hit is None or hit[0].shape != A_gg.shape or not np.array_equal(hit[0], A_gg):
            hit = self._cache["gust_roots"] = (A_gg.copy(), la.eigvals(A_gg))
        return hit[1]


def root_participation(A: np.ndarray, n_struct: int):
    """Eigen-decomposition of a state matrix with each root's participation
    in its first ``n_struct`` states.

    The participation factor of state k in root i is p_ki = |ψ_ki φ_ki| with
    φ_i, ψ_i the right and left eigenvectors (A φ = λ φ, ψᴴ A = λ ψᴴ); the
    structural share of root i is Σ_{k < n_struct} p_ki / Σ_k p_ki [1], in
    [0, 1].  It does not depend on the normalisation of the eigenvectors,
    and a diagonal scaling of the states x → T x (e.g. the lag states in
    other units) changes φ to T φ and ψ to T⁻¹ψ, so the product is invariant
    (Pérez-Arriaga, Verghese & Schweppe, IEEE Trans. PAS-101, 1982).

    Parameters
    ----------
    A : ndarray (n_x, n_x)
        State matrix [1/s].
    n_struct : int
        Number of leading structural states (q and q̇: 2 n).

    Returns
    -------
    lam : ndarray (n_x,) complex
        Eigenvalues [1/s].
    X : ndarray (n_x, n_x) complex
        Right eigenvectors (columns).
    share : ndarray (n_x,)
        Structural share of each root [1].
    """
    # the left eigenvectors as the rows of X⁻¹ (ψᵢᴴ = (X⁻¹)ᵢ, scaled so that
    # ψᵢᴴ φᵢ = 1): the share does not depend on their scaling, and the
    # inverse costs a fraction of LAPACK's left vectors; λ and X are
    # LAPACK's right-only results, the same bits as with the left ones
    lam, X = la.eig(A, left=False, right=True)
    return lam, X, _structural_share(lam, X, n_struct)


def _structural_share(lam: np.ndarray, X: np.ndarray, n_struct: int) -> np.ndarray:
    """The structural share of each root (see :func:`root_participation`)
    from the magnitudes |(X⁻¹)ᵢₖ| |Xₖᵢ|, by a real inverse.

    LAPACK's real eigenvectors V (X's columns of a complex pair λ, λ̄ are
    Vᵢ ± i Vᵢ₊₁) give X = V T with T's 2 × 2 blocks [[1, 1], [i, −i]], so
    X⁻¹ = T⁻¹ V⁻¹: the pair's rows of X⁻¹ are (Rᵢ ∓ i Rᵢ₊₁) / 2 with
    R = V⁻¹, of magnitude hypot(Rᵢ, Rᵢ₊₁) / 2 for both.  The real inverse
    has a quarter of the complex one's arithmetic (measured 0.6–0.8 against
    1.4 ms for the 136-state block).  Where the columns are not in LAPACK's
    pair order
    (a conjugate right after each root of positive imaginary part), the
    complex inverse is taken."""
    lead = np.flatnonzero(lam.imag > 0.0)
    nxt = lead + 1
    paired = (nxt.size == 0 or (nxt[-1] < lam.size and np.array_equal(lam[nxt], lam[lead].conj())
              and np.array_equal(X[:, nxt], X[:, lead].conj())))
    if paired and np.count_nonzero(lam.imag) == 2 * lead.size:
        V = X.real.copy()
        V[:, nxt] = X[:, lead].imag
        R = la.inv(V)
        psi = np.abs(R)
        psi[lead] = psi[nxt] = 0.5 * np.hypot(R[lead], R[nxt])
        P = psi.T * np.abs(X)
    else:
        P = np.abs(la.inv(X).T * X)
    tot = P.sum(axis=0)
    return P[:n_struct].sum(axis=0) / np.where(tot > 0.0, tot, 1.0)


def _without_dead_gust_states(aero: StripAero) -> StripAero:
    """Drop the Küssner states of strips a vertical gust does not load (the
    nacelles' vertical surfaces, gust_gain = 0): nothing drives them, they
    stay zero for ever, and they would only cost time in every step."""
    keep = np.abs(aero.B_g).sum(axis=1) > 0.0
    if keep.all():
        return aero
    sl = lambda lm: dataclasses.replace(lm, x_g=lm.x_g[:, keep])
    return dataclasses.replace(
        aero, A_g=aero.A_g[np.ix_(keep, keep)], B_g=aero.B_g[keep], C_g=aero.C_g[:, keep],
        lift=sl(aero.lift), moment=sl(aero.moment),
        x_g_names=tuple(n for n, k in zip(aero.x_g_names, keep) if k))


@model_errors
def build_model(aircraft: Aircraft, case: str = "flight", V: float = 100.0, rho: float = 1.225,
                n_modes: int | None = None, aero_on_ground: bool = False,
                structural: StructuralModel | None = None, gust_terms: int = 2,
                a_inf: float = limits.A_INF_DEFAULT) -> AeroelasticModel:
    """Build the aeroelastic model (the heavy part, once).

    Parameters
    ----------
    aircraft : Aircraft
        A validated aircraft.
    case : {"flight", "ground"}
    V : float
        Airspeed in flight, ground speed on the runway [m/s]
        (:func:`epw_mmae.limits.check_flight_condition` gives the ranges).
    rho : float
        Air density [kg/m^3], 0 .. ``limits.RHO_MAX``.
    n_modes : int, optional
        Elastic base modes (default: the aircraft's setting).
    aero_on_ground : bool
        Unsteady aerodynamics on the runway too (off by default: at taxi
        speed the aerodynamic forces are negligible).
    structural : StructuralModel, optional
        Reuse a structural model already built for this aircraft and case
        (speed sweeps).
    gust_terms : {2, 3}
        Küssner approximation.
    a_inf : float
        Speed of sound [m/s] (default ISA sea level): the Mach number
        M = V / a_inf of the lift slopes' Prandtl-Glauert factor.  In flight
        M < ``limits.MACH_MAX`` (:func:`epw_mmae.atmosphere.isa` gives ρ and a
        of an altitude).

    Raises
    ------
    AircraftError
        A flight condition out of range (every problem in one error).
    """
    # the Mach number enters the Helmbold lift slopes (nacelles, and surfaces
    # without an explicit lift_slope): only then must the flight be subsonic
    subsonic = bool(aircraft.engines) or any(
        s is not None and s.lift_slope is None for s in (aircraft.wing, aircraft.tail))
    problems = limits.check_flight_condition(case, V, rho, subsonic=subsonic, a_inf=a_inf)
    if problems:
        raise AircraftError(problems, "flight condition")
    V, rho, a_inf = float(V), float(rho), float(a_inf)
    if structural is None:
        structural = build_structural_model(aircraft, case, n_modes)
    sm = structural
    cm = sm.coupled
    n = cm.n
    mach = V / a_inf
    sset = strip_set(sm, mach)
    aero_on = (case == "flight" or aero_on_ground) and V > 0.0 and rho > 0.0
    aero = (build_strip_aero(sset.strips, sset.T_h, sset.T_a, V, rho, gust_terms, T_r=sset.T_r)
            if aero_on else None)
    if aero is not None:
        aero = _without_dead_gust_states(aero)
    M_tot = cm.M + (aero.M_a if aero is not None else 0.0)
    M_inv = la.inv(M_tot)

    # runway: tyre force k_t h on the unsprung mass of each leg, upward
    B_run = np.zeros((n, 2))
    if case == "ground":
        phi = sm.forms.phi_gh
        for j, leg in enumerate(("nose", "main")):
            g = [g for g in sm.aircraft.gear if g.name == leg]
            if not g:
                continue
            _, gn = sm.structure.gear_nodes[leg]
            B_run[:sm.forms.n_h, j] = g[0].tyre_stiffness * phi[NDOF * gn + 1]

    st = sm.structure
    L_strip = {name: strip_section_operator(st, sec, sset.points, sset.lift_dir, sset.pitch_axis,
                                            sset.element, sset.engine)
               for name, sec in st.sections.items()}

    state_names = tuple(cm.coordinate_names()) + tuple(f"d/dt {s}" for s in cm.coordinate_names())
    if aero is not None:
        state_names += tuple(f"{sset.names[int(s.split('.')[0][5:])]}.{s.split('.')[1]}"
                             for s in aero.x_w_names)
        state_names += tuple(f"{sset.names[int(s.split('.')[0][5:])]}.{s.split('.')[1]}"
                             for s in aero.x_g_names)
    physical = []
    input_names, input_source, delays = [], [], []
    if aero is not None:
        physical.append("gust.w_y")
        for i, nm in enumerate(sset.names):
            input_names.append(f"gust.w_y@{nm}")
            input_source.append("gust.w_y")
            delays.append(max(sset.strips.x_gust[i], 0.0) / V)
    if case == "ground":
        physical += ["runway.h_nose", "runway.h_main"]
        input_names += ["runway.h_nose", "runway.h_main"]
        input_source += ["runway.h_nose", "runway.h_main"]
        delays += [0.0, 0.0]
    names, units, desc = _output_spec(sm.aircraft)
    return AeroelasticModel(
        structural=sm, V=float(V), rho=float(rho), a_inf=a_inf, case=case, aero_on=aero_on, aero=aero,
        strips=sset, physical_inputs=tuple(physical), output_names=names, output_units=units,
        output_descriptions=desc, _M_inv=M_inv, _B_runway=B_run, _L_strip=L_strip,
        _state_names=state_names, _input_names=tuple(input_names),
        _input_source=tuple(input_source), _input_delays=np.array(delays, float))
