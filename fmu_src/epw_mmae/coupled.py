"""The coupled engine–pylon–wing structure: matrices, modes, tone names, tracking.

Generalised coordinates ``q = [q_h, q_d(engine 1), q_d(engine 2), ...]``:
the base modal coordinates (:mod:`epw_mmae.structure.modes`, engines locked)
and the six relative coordinates of each engine in its bonds
(:mod:`epw_mmae.engines`).  The paper's MMAE without aerodynamics:

    M q̈ + (D + G) q̇ + K q = P,

    M = [[M_hh,   Σ S_hᵀ M_e S_d],        K = [[K_hh, 0  ],
         [S_dᵀ M_e S_h, S_dᵀ M_e S_d]],        [0,    B_d]],
    D = D_hh ⊕ D_d,   G = Σ_e F_aᵀ G_G F_a (H_p of each engine).

``M_hh`` already contains the engines (rigidly attached in the base
structure), so the engine mass couples ``q_h`` and ``q_d`` only through the
off-diagonal blocks.  ``M`` and the base blocks do not depend on the mount
parameters: :func:`matrices` adds the bond and gyroscopic terms to the
constant parts, cheaply, for any ``b_d``, ``d_d``, ``H_p``.

Tone names (the paper's, figure 5): a mode is named after the mechanism
holding the largest share of its strain energy —

======== ====================================================
SI<n>    wing vertical bending
SK<n>    wing torsion
SG1<n>   wing in-plane (horizontal) bending (SG11 the first)
SIFL     fuselage vertical bending (SIFL2, ... above)
SIGO<n>  horizontal-tail bending and torsion
SDV      engine vertical: pylon vertical bending, bonds 1, 6
SB       engine lateral: pylon lateral bending/torsion, bonds 3, 4, 5
SPR      engine fore-aft: bond 2
GEAR<n>  aircraft on its landing gear
AF<n>    an airframe from modal data (its strain energy is not split)
plunge, pitch  rigid-body modes in flight
======== ====================================================

A second mode of one family gets a number (``SDV2``, ``SIFL2``).  The engine
tones also record which engine holds most of their energy
(:attr:`Mode.engine`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as la

from .engines import (
    G_G_UNIT,
    EngineInputs,
    EngineKinematics,
    bond_matrices,
    engine_kinematics,
)
from .structure.model import engine_mass_at_cm
from .structure.modes import BasicForms

__all__ = [
    "CoupledModel",
    "Mode",
    "build_coupled",
    "coupled_modes",
    "engine_participation",
    "free_body_reduction",
    "label_modes",
    "mac_matrix",
    "matrices",
    "track",
]

@dataclass(frozen=True)
class CoupledModel:
    """Constant parts of the coupled structural model.

    Attributes
    ----------
    forms : BasicForms
    engines : tuple of str
    kin : dict of str -> EngineKinematics
    n_h, n : int
        Number of base modes, of generalised coordinates.
    idx_d : dict of str -> slice
        Position of each engine's q_d in q.
    M, K0, D0 : ndarray (n, n)
        Mass [kg...], base stiffness and base damping (no bonds, no
        rotors).
    G_unit : dict of str -> ndarray (n, n)
        Gyroscopic matrix of each engine per unit H_p [1/(N m s) * N m s].
    F_a : dict of str -> ndarray (3, n)
        Absolute engine rotations in engine axes per q.
    S_cm : dict of str -> ndarray (6, n)
        Absolute CM motion (aircraft axes) per q.
    categories : dict of str -> ndarray (n, n)
        Strain-energy matrices of the base structure by category.
    """

    forms: BasicForms
    engines: tuple[str, ...]
    kin: dict
    n_h: int
    n: int
    idx_d: dict
    M: np.ndarray
    K0: np.ndarray
    D0: np.ndarray
    G_unit: dict
    F_a: dict
    S_cm: dict
    categories: dict = field(default_factory=dict)

    def coordinate_names(self) -> list[str]:
        """Names of the generalised coordinates, e.g. ``h3`` or
        ``outer.q_d5``."""
        names = []
        for j, k in enumerate(self.forms.kind):
            names.append(k if k != "elastic" else f"h{j + 1}")
        for e in self.engines:
            names += [f"{e}.q_d{k + 1}" for k in range(6)]
        return names


def build_coupled(forms: BasicForms) -> CoupledModel:
    """Assemble the constant parts of the coupled model from the base modes."""
    st = forms.structure
    ac = st.aircraft
    n_h = forms.n_h
    names = ac.engine_names
    n = n_h + 6 * len(names)
    M = np.zeros((n, n))
    M[:n_h, :n_h] = forms.M_hh
    K0 = np.zeros((n, n))
    K0[:n_h, :n_h] = forms.K_hh
    D0 = np.zeros((n, n))
    D0[:n_h, :n_h] = forms.D_hh
    kin, idx_d, G_unit, F_a, S_cm = {}, {}, {}, {}, {}
    for i, name in enumerate(names):
        e = ac.engine(name)
        node = st.attach_node[name]
        phi_att = forms.phi_gh[6 * node:6 * node + 6]
        k: EngineKinematics = engine_kinematics(e, phi_att)
        sl = slice(n_h + 6 * i, n_h + 6 * i + 6)
        Me = engine_mass_at_cm(e)
        M[:n_h, sl] += k.S_h.T @ Me @ k.S_d
        M[sl, :n_h] += k.S_d.T @ Me @ k.S_h
        M[sl, sl] += k.S_d.T @ Me @ k.S_d
        Fa = np.zeros((3, n))
        Fa[:, :n_h] = k.F_a_h
        Fa[:, sl] = k.F_a_d
        S = np.zeros((6, n))
        S[:, :n_h] = k.S_h
        S[:, sl] = k.S_d
        Gu = Fa.T @ G_G_UNIT @ Fa
        G_unit[name] = 0.5 * (Gu - Gu.T)  # exactly skew-symmetric, not only to round-off
        kin[name], idx_d[name], F_a[name], S_cm[name] = k, sl, Fa, S
    M = 0.5 * (M + M.T)
    cats = {}
    for c, A in forms.K_cat_hh.items():
        B = np.zeros((n, n))
        B[:n_h, :n_h] = A
        cats[c] = B
    return CoupledModel(forms=forms, engines=names, kin=kin, n_h=n_h, n=n, idx_d=idx_d, M=M,
                        K0=K0, D0=D0, G_unit=G_unit, F_a=F_a, S_cm=S_cm, categories=cats)


def matrices(cm: CoupledModel, inputs: dict[str, EngineInputs]):
    """Mass, damping (with gyroscopic terms) and stiffness for mount inputs.

    Parameters
    ----------
    inputs : dict of engine name -> EngineInputs

    Returns
    -------
    M : ndarray (n, n)  [kg...]
    D : ndarray (n, n)  damping + gyroscopic, D_hh ⊕ D_d + G [N s/m...]
    K : ndarray (n, n)  stiffness K_hh ⊕ B_d [N/m...]
    G : ndarray (n, n)  the gyroscopic part of D alone (skew-symmetric)
    """
    D = cm.D0.copy()
    K = cm.K0.copy()
    G = np.zeros_like(D)
    for name in cm.engines:
        inp = inputs[name]
        sl = cm.idx_d[name]
        B, Dd = bond_matrices(inp.b_d, inp.d_d)
        K[sl, sl] += B
        D[sl, sl] += Dd
        G += inp.H_p * cm.G_unit[name]
    return cm.M, D + G, K, G


@dataclass(frozen=True)
class Mode:
    """A coupled mode.

    Attributes
    ----------
    label : str
        Tone name (see the module docstring).
    f_hz : float
        Natural frequency |λ|/2π [Hz].
    zeta : float
        Damping ratio −Re λ/|λ| [1].
    eigenvalue : complex
        λ [1/s], Im λ ≥ 0.
    q : ndarray (n,) complex
        Shape on the generalised coordinates.
    energy : dict of str -> float
        Strain-energy fraction by mechanism [1].
    engine : str or None
        For engine tones (SDV, SB, SPR): the engine whose pylon and bonds
        hold most of the energy.
    """

    label: str
    f_hz: float
    zeta: float
    eigenvalue: complex
    q: np.ndarray
    energy: dict
    engine: str | None = None

    def renamed(self, label: str) -> Mode:
        return Mode(label, self.f_hz, self.zeta, self.eigenvalue, self.q, self.energy,
                    self.engine)

    def as_dict(self) -> dict:
        return {"label": self.label, "f_hz": self.f_hz, "zeta": self.zeta,
                "re_lambda": self.eigenvalue.real, "im_lambda": self.eigenvalue.imag,
                "engine": self.engine}


def first_order(M, D, K):
    """State matrix of M q̈ + D q̇ + K q = 0 with x = [q, q̇]."""
    n = M.shape[0]
    Minv_K = la.solve(M, K, assume_a="pos")
    Minv_D = la.solve(M, D, assume_a="pos")
    return np.block([[np.zeros((n, n)), np.eye(n)], [-Minv_K, -Minv_D]])


def eigen(A: np.ndarray, n_q: int):
    """Eigenvalues with Im λ ≥ 0 (one of each conjugate pair; real ones kept)
    and their q-part of the eigenvectors, sorted by |λ|.

    LAPACK returns the eigenvalues of a real matrix as exact conjugate pairs
    and exactly real ones, so the sign of Im λ splits them without a
    tolerance."""
    lam, X = la.eig(A)
    keep = lam.imag >= 0.0
    lam, X = lam[keep], X[:, keep]
    order = np.argsort(np.abs(lam), kind="stable")
    return lam[order], X[:n_q, order]


def free_body_reduction(M, D, K, rigid):
    """The in-vacuo system without its rigid-body roots, exactly.

    The rigid base coordinates ``r`` carry no stiffness and no damping of
    their own (``K`` has zero rows and columns there, ``D_rr = 0``; the
    gyroscopic terms may couple them to the rest), so their momentum
    ``M_r. q̇ + D_r. q`` is conserved.  On its zero level set, and with the
    rigid positions (which nothing depends on) left out, the remaining
    coordinates ``e`` obey

        M̄ q̈_e + D̄ q̇_e + K̄ q_e = 0,
        M̄ = M_ee − M_er M_rr⁻¹ M_re,
        D̄ = D_ee − D_er M_rr⁻¹ M_re − M_er M_rr⁻¹ D_re,
        K̄ = K_ee − D_er M_rr⁻¹ D_re,

    whose 2 n_e roots are the full system's roots other than its 2 n_r zero
    ones (one position and one momentum each).  No root is told apart from
    zero by its size.

    Parameters
    ----------
    M, D, K : ndarray (n, n)
        Mass, damping with gyroscopic terms, stiffness.
    rigid : sequence of int
        The rigid coordinates.

    Returns
    -------
    Mb, Db, Kb : ndarray (n_e, n_e)
    back : callable
        ``back(lam, Q_e) -> Q``: the full coordinates of roots ``lam`` with
        shapes ``Q_e`` (columns), ``q_r = −M_rr⁻¹ (λ M_re + D_re) q_e / λ``.
    """
    n = M.shape[0]
    r = np.asarray(rigid, int)
    e = np.setdiff1d(np.arange(n), r)
    if not r.size:
        return M, D, K, lambda lam, Q: Q
    Mrr, Mre, Mer, Mee = M[np.ix_(r, r)], M[np.ix_(r, e)], M[np.ix_(e, r)], M[np.ix_(e, e)]
    Dre, Der, Dee = D[np.ix_(r, e)], D[np.ix_(e, r)], D[np.ix_(e, e)]
    XM = la.solve(Mrr, Mre, assume_a="pos")          # M_rr⁻¹ M_re
    XD = la.solve(Mrr, Dre, assume_a="pos")          # M_rr⁻¹ D_re
    Mb = Mee - Mer @ XM
    Db = Dee - Der @ XM - Mer @ XD
    Kb = K[np.ix_(e, e)] - Der @ XD
    Mb = 0.5 * (Mb + Mb.T)

    def back(lam, Q_e):
        Q = np.zeros((n, Q_e.shape[1]), dtype=complex)
        Q[e] = Q_e
        Q[r] = -(XM @ Q_e) - (XD @ Q_e) / lam[None, :]
        return Q

    return Mb, Db, Kb, back


def coupled_modes(cm: CoupledModel, inputs: dict[str, EngineInputs], f_max_hz: float | None = None,
                  A: np.ndarray | None = None, n_q: int | None = None) -> list[Mode]:
    """Coupled modes of the structure (or of a given state matrix ``A`` whose
    first ``n_q`` states are q), named after their energy.

    In vacuo the rigid-body roots are taken out exactly
    (:func:`free_body_reduction`) and reported once per rigid base
    coordinate with f = 0.

    Parameters
    ----------
    inputs : dict of engine name -> EngineInputs
    f_max_hz : float, optional
        Keep modes up to this frequency [Hz].
    A : ndarray, optional
        State matrix to use instead of the in-vacuo one (e.g. with
        aerodynamic states); its first n states must be q, the next n q̇.
    """
    if A is None:
        M, D, K, _ = matrices(cm, inputs)
        rigid = [i for i, k in enumerate(cm.forms.kind) if k != "elastic"]
        Mb, Db, Kb, back = free_body_reduction(M, D, K, rigid)
        lam, Q_e = eigen(first_order(Mb, Db, Kb), Mb.shape[0])
        modes = label_modes(cm, inputs, lam, back(lam, Q_e), rigid_modes=True)
    else:
        lam, Q = eigen(A, cm.n)
        modes = label_modes(cm, inputs, lam, Q)
    if f_max_hz is not None:
        modes = [m for m in modes if m.f_hz <= f_max_hz]
    return modes


def _energy_fractions(cm: CoupledModel, inputs, Q: np.ndarray) -> tuple[list, np.ndarray]:
    """(keys, F): F[c, j] is the fraction [1] of column j's strain energy in
    mechanism keys[c], 0 for a column without any: the categories' qᴴ K_c q
    and each bond's b_k |q_dk|², the negative parts dropped, over their sum
    (all columns at once: one product per category).
    The total is summed category by category in the order of ``keys``
    (:func:`_sequential_sum`), the order the fractions have always been
    summed in, so the names that depend on near ties do not move."""
    Qc = Q.conj()
    raw = {c: np.real(np.sum(Qc * (Kc @ Q), axis=0)) for c, Kc in cm.categories.items()}
    for name in cm.engines:
        b = np.asarray(inputs[name].b_d, float)
        Ad = np.abs(Q[cm.idx_d[name]]) ** 2
        for k in range(6):
            raw[f"bond.{name}.{k + 1}"] = b[k] * Ad[k]
    keys = list(raw)
    vals = np.maximum(np.array([raw[k] for k in keys]), 0.0)      # (categories, modes)
    tot = _sequential_sum(vals, range(len(keys)))
    F = np.zeros_like(vals)
    pos = tot > 0.0
    F[:, pos] = vals[:, pos] / tot[pos]
    return keys, F


def _sequential_sum(F: np.ndarray, rows) -> np.ndarray:
    """Σ F[r] over ``rows`` added one after the other, in their order (not
    numpy's pairwise summation): per column the sum a loop over the rows
    gives."""
    rows = list(rows)
    out = F[rows[0]].copy()
    for r in rows[1:]:
        out += F[r]
    return out


@functools.cache
def _groups(keys: tuple, by: str) -> tuple:
    """((name, rows), ...) of the categories ``keys`` grouped by family
    (``by`` "family") or by engine ("engine"; the categories of no engine
    left out), the groups in the order of their first category and each
    group's rows in the order of ``keys``."""
    of = _family if by == "family" else _engine_of
    groups: dict = {}
    for i, c in enumerate(keys):
        g = of(c)
        if g is not None:
            groups.setdefault(g, []).append(i)
    return tuple((g, tuple(r)) for g, r in groups.items())


def _largest_group(F: np.ndarray, groups: tuple) -> list:
    """Per column of F, the name of the group with the largest sum of its
    rows (the first of equal ones, as ``max`` over a dict in that order);
    None for every column when there is no group."""
    if not groups:
        return [None] * F.shape[1]
    G = np.array([_sequential_sum(F, rows) for _, rows in groups])
    names = [g for g, _ in groups]
    return [names[i] for i in np.argmax(G, axis=0).tolist()]


@functools.cache
def _family(cat: str) -> str:
    if cat == "wing.bending":
        return "SI"
    if cat == "wing.torsion":
        return "SK"
    if cat == "wing.inplane":
        return "SG1"
    if cat == "fuselage":
        return "SIFL"
    if cat == "tail":
        return "SIGO"
    if cat == "gear":
        return "GEAR"
    if cat == "airframe":       # an airframe from modal data: one category
        return "AF"
    parts = cat.split(".")
    if parts[0] == "pylon":
        return "SDV" if parts[2] == "vertical" else "SB"
    if parts[0] == "bond":
        return {1: "SDV", 6: "SDV", 3: "SB", 4: "SB", 5: "SB", 2: "SPR"}[int(parts[2])]
    return cat


@functools.cache
def _engine_of(c: str) -> str | None:
    """The engine of a pylon or bond category, else None."""
    parts = c.split(".")
    return parts[1] if parts[0] in ("pylon", "bond") else None


def engine_participation(energy: dict, engine: str, part: str = "all") -> float:
    """Share of a mode's strain energy in one engine's pylon and bonds [1].

    Parameters
    ----------
    energy : dict
        :attr:`Mode.energy` (strain-energy fractions by mechanism).
    engine : str
    part : {"all", "vertical", "lateral"}
        ``vertical``: pylon vertical bending and bonds 1 and 6 (the SDV
        family); ``lateral``: pylon lateral bending and torsion and bonds 3,
        4, 5 (SB); ``all``: every pylon and bond term of the engine.

    Notes
    -----
    A tone whose name is not an engine tone can still carry an engine's
    motion (in the example the outer engine pitches inside the wing-torsion
    tone SK1): this share says how much.
    """
    tot = 0.0
    for c in _part_keys(tuple(energy), engine, part):
        tot += energy[c]
    return tot


@functools.cache
def _part_keys(keys: tuple, engine: str, part: str) -> tuple:
    """The categories of ``keys`` that are pylon or bond terms of ``engine``
    in ``part``, in the order of ``keys``."""
    return tuple(c for c in keys if _engine_part(c, engine, part))


@functools.cache
def _engine_part(c: str, engine: str, part: str) -> bool:
    """Category ``c`` is a pylon or bond term of ``engine`` in ``part``."""
    fam = {"vertical": ("SDV",), "lateral": ("SB",), "all": ("SDV", "SB", "SPR")}[part]
    parts = c.split(".")
    return parts[0] in ("pylon", "bond") and len(parts) > 2 and parts[1] == engine \
        and _family(c) in fam


NUMBERED_FROM_ONE = ("SI", "SK", "SG1", "SIGO", "GEAR", "AF")
ENGINE_TONES = ("SDV", "SB", "SPR")


def label_modes(cm: CoupledModel, inputs, lam: np.ndarray, Q: np.ndarray,
                rigid_modes: bool = False) -> list[Mode]:
    """Name modes (eigenvalues ``lam``, shapes ``Q`` columns) by energy.

    ``rigid_modes``: put first one mode with f = 0, ζ = 0 per rigid base
    coordinate (in vacuo, where the rigid roots are λ = 0 and were taken out
    of ``lam``, see :func:`free_body_reduction`).
    """
    modes = []
    counts: dict[str, int] = {}
    kinds = cm.forms.kind
    rigid = [i for i, k in enumerate(kinds) if k != "elastic"]
    if rigid_modes:
        for i in rigid:
            q = np.zeros(cm.n, complex)
            q[i] = 1.0
            modes.append(Mode(label=kinds[i], f_hz=0.0, zeta=0.0, eigenvalue=0j, q=q,
                              energy={c: 0.0 for c in cm.categories}))
    M = cm.M
    if not len(lam):
        return modes
    # normalise: largest component real positive
    cols = np.arange(len(lam))
    Qn = Q / Q[np.argmax(np.abs(Q), axis=0), cols]
    keys, F = _energy_fractions(cm, inputs, Qn)
    key_t = tuple(keys)
    energies = [dict(zip(keys, col)) for col in F.T.tolist()]
    # the family of each mode by its strain energy, and the engine whose
    # pylon and bonds hold the most (both over every column at once)
    by_energy = _largest_group(F, _groups(key_t, "family"))
    dominant = _largest_group(F, _groups(key_t, "engine"))
    # kinetic-energy share of the rigid coordinates: a mode of the free
    # aircraft that moves mostly as a rigid body (short period, or the
    # plunge subsidence with aerodynamics) is named after them
    shares = np.zeros(len(lam))
    if rigid:
        Qr = np.zeros_like(Qn)
        Qr[rigid] = Qn[rigid]
        shares = (np.real(np.sum(Qr.conj() * (M @ Qr), axis=0))
                  / np.real(np.sum(Qn.conj() * (M @ Qn), axis=0)))
    for j in range(len(lam)):
        lj = complex(lam[j])
        q = Qn[:, j].copy()
        w = abs(lj)
        if float(shares[j]) > 0.5:
            amp = {kinds[i]: abs(q[i]) ** 2 * M[i, i] for i in rigid}
            fam = max(amp, key=amp.get)
        else:
            fam = by_energy[j]
        counts[fam] = counts.get(fam, 0) + 1
        c = counts[fam]
        if fam in NUMBERED_FROM_ONE:
            label = f"{fam}{c}"
        else:
            label = fam if c == 1 else f"{fam}{c}"
        modes.append(Mode(label=label, f_hz=w / (2 * np.pi), zeta=-lj.real / w, eigenvalue=lj,
                          q=q, energy=energies[j],
                          engine=dominant[j] if fam in ENGINE_TONES else None))
    return modes


def mac_matrix(Q1: np.ndarray, Q2: np.ndarray, W: np.ndarray | None = None) -> np.ndarray:
    """Modal assurance criterion between the columns of Q1 and Q2 (complex),
    optionally weighted by a positive matrix W (e.g. the mass matrix)."""
    if W is None:
        num = np.abs(Q1.conj().T @ Q2) ** 2
        d1 = np.real(np.sum(Q1.conj() * Q1, axis=0))
        d2 = np.real(np.sum(Q2.conj() * Q2, axis=0))
    else:
        num = np.abs(Q1.conj().T @ W @ Q2) ** 2
        d1 = np.real(np.sum(Q1.conj() * (W @ Q1), axis=0))
        d2 = np.real(np.sum(Q2.conj() * (W @ Q2), axis=0))
    return num / np.outer(d1, d2)


def track(reference: list[Mode], modes: list[Mode], W: np.ndarray | None = None,
          freq_weight: float = 0.5) -> list[Mode]:
    """Rename ``modes`` after the ``reference`` modes they continue.

    The assignment minimises Σ (1 − MAC) + freq_weight·|ln(f/f_ref)| over the
    pairs (Hungarian algorithm), so a tone keeps its name through a
    parameter sweep even where modes cross or exchange character.  Modes left
    unmatched keep their own energy-based names.

    Parameters
    ----------
    reference, modes : list of Mode
        Previous step of the sweep and the new one.
    W : ndarray, optional
        Weight for the MAC (the mass matrix M is a good one).
    """
    if not reference or not modes:
        return list(modes)
    # imported here: scipy.optimize costs ~0.15 s at start-up, and only tracking needs it
    from scipy.optimize import linear_sum_assignment
    Q1 = np.column_stack([m.q for m in reference])
    Q2 = np.column_stack([m.q for m in modes])
    mac = mac_matrix(Q1, Q2, W)
    f1 = np.array([max(m.f_hz, 1e-3) for m in reference])
    f2 = np.array([max(m.f_hz, 1e-3) for m in modes])
    df = np.abs(np.log(f2[None, :] / f1[:, None]))
    # a rigid-body reference (f = 0 in vacuo) has no frequency to compare
    df[np.array([m.f_hz == 0.0 for m in reference]), :] = 0.0
    cost = (1.0 - mac) + freq_weight * df
    r, c = linear_sum_assignment(cost)
    out = list(modes)
    taken = set()
    for i, j in zip(r, c):
        m = modes[j]
        out[j] = m.renamed(reference[i].label)
        taken.add(reference[i].label)
    # unmatched modes whose own name collides with a matched one get a suffix
    matched = set(c)
    for j, m in enumerate(modes):
        if j not in matched and m.label in taken:
            out[j] = m.renamed(m.label + "'")
    return out
