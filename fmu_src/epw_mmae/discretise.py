"""Exact zero-order-hold discretisation of a continuous linear system, dense
and in modal form (the stepping of :mod:`epw_mmae.stepping`).

Zero-order hold
---------------
The physical inputs ``w`` are held constant over each communication step
``[t, t+h]``.  For a channel held constant over the step the solution is
exact:

    x(t+h) = Φ x(t) + Γ u,    Φ = e^{A h},    Γ = ∫_0^h e^{A s} ds B,

from one matrix exponential of the augmented matrix (the method of
``scipy.signal.cont2discrete(..., method="zoh")``):

    expm( [[A, B], [0, 0]] h ) = [[Φ, Γ], [0, I]].

Modal form
----------
Stepping runs in coordinates ξ with x = P ξ in which Φ is block diagonal:
the eigenvectors of A (a complex-conjugate pair as the real and imaginary
parts of one complex coordinate, a real root as one real coordinate) and,
for eigenvalues whose eigenvectors are nearly parallel (the neutral
altitude/flight-path pair of the free aircraft, a Jordan block split by
round-off), a small real block from the real Schur form decoupled from the
rest by a Sylvester equation.  Then

    Φ_ξ = diag(e^{λ h}) ⊕ e^{T_11 h},   Γ_ξ = diag(h φ1(λ h)) B_ξ ⊕ ...,
    φ1(z) = (e^z − 1)/z,

so a new step size costs O(n n_u), and a step costs O(n) for the
propagation plus the input products.  The form is used only where it is
exact to round-off: when P is not well conditioned (:data:`COND_MAX`), or
when, at the first step of a new size, 256 steps of a random input through
the modal form differ from the dense Φ and Γ by more than
:data:`MODAL_STEP_TOL` of an output's peak (the eigenvectors of a badly
scaled A carry round-off that couples the modes a little every step), the
dense Φ and Γ of the system's own coordinates are used instead
(``kind == "dense"``; the example in flight, with its stiff bonds, is dense;
on the ground it is modal).

"""

from __future__ import annotations

import math
from collections.abc import Hashable
from dataclasses import dataclass

import numpy as np
import scipy.linalg as la

KEY_REL = 1e-9      # step sizes that agree to this relative precision share a cache entry
SNAP_TOL = 1e-9     # time alignments within this fraction of a step are snapped to it
HISTORY_ROWS = 1 << 14   # held input rows kept at most (memory: 5 floats per row and input)
COND_MAX = 1e7      # largest condition number of the modal transformation P
MODAL_STEP_TOL = 1e-10  # the modal form must match the dense one to this of each output's peak
PSI_KEEP = 4        # hold integrals kept per discretisation (column sets of changed parameters)


class StepDiverged(ArithmeticError):
    """A step would have made the state non-finite (it was not taken)."""


# --------------------------------------------------------------------------
# discretisation formulas
# --------------------------------------------------------------------------


def discretise_zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation ``(Φ, Γ)`` of ``x' = A x + B u`` over ``h``.

    Φ = e^{A h}, Γ = ∫_0^h e^{A s} ds B, from the exponential of the augmented
    matrix [[A, B], [0, 0]] h (as in ``scipy.signal.cont2discrete``, method
    "zoh").
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    n, nu = A.shape[0], B.shape[1]
    em = np.zeros((n + nu, n + nu))
    em[:n, :n] = A * h
    em[:n, n:] = B * h
    ms = la.expm(em)
    return np.ascontiguousarray(ms[:n, :n]), np.ascontiguousarray(ms[:n, n:])


def _hold_integrals(A: np.ndarray, B: np.ndarray, E: np.ndarray, h: float):
    """Φ, Γ = Ψ0 B (zero-order hold) and Ψ0 E, Ψ1 E (first-order hold) from
    one exponential (the triangle-hold augmentation of cont2discrete 'foh'):

        expm([[A h, B h, E h, 0], [0, 0, 0, 0], [0, 0, 0, I], [0, 0, 0, 0]])
          = [[Φ, Γ, Ψ0 E, Ψ1 E], ...].
    """
    n, nu, r = A.shape[0], B.shape[1], E.shape[1]
    m = n + nu + 2 * r
    em = np.zeros((m, m))
    em[:n, :n] = A * h
    em[:n, n:n + nu] = B * h
    em[:n, n + nu:n + nu + r] = E * h
    em[n + nu:n + nu + r, n + nu + r:] = np.eye(r)
    ms = la.expm(em)
    c = np.ascontiguousarray
    return (c(ms[:n, :n]), c(ms[:n, n:n + nu]), c(ms[:n, n + nu:n + nu + r]),
            c(ms[:n, n + nu + r:]))


def _phi1(z: np.ndarray) -> np.ndarray:
    """(e^z − 1)/z, accurate near 0 (series below |z| = 0.05)."""
    z = np.asarray(z)
    small = np.abs(z) < 0.05
    zs = np.where(small, 0.0, z)
    out = np.where(small, 0.0, np.expm1(zs) / np.where(small, 1.0, zs))
    if small.any():
        w = z[small]
        out[small] = 1 + w / 2 * (1 + w / 3 * (1 + w / 4 * (1 + w / 5 * (1 + w / 6 * (1 + w / 7)))))
    return out


def _phi2(z: np.ndarray) -> np.ndarray:
    """(e^z − 1 − z)/z², accurate near 0 (series below |z| = 0.05)."""
    z = np.asarray(z)
    small = np.abs(z) < 0.05
    zs = np.where(small, 1.0, z)
    out = np.where(small, 0.0, (np.expm1(zs) - zs) / (zs * zs))
    if small.any():
        w = z[small]
        out[small] = 0.5 * (1 + w / 3 * (1 + w / 4 * (1 + w / 5 * (1 + w / 6 * (1 + w / 7 * (
            1 + w / 8))))))
    return out


def step_size_key(h: float) -> tuple[int, int]:
    """Cache key of a step size: ``h`` rounded to ~1e-9 relative."""
    m, e = math.frexp(h)
    return e, round(m * (1.0 / KEY_REL))


def delay_split(delays: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """``τ / h = m + r`` with integer ``m >= 0`` and ``0 <= r < 1``, alignments
    within :data:`SNAP_TOL` snapped to whole steps."""
    q = np.asarray(delays, float) / h
    m = np.floor(q + SNAP_TOL)
    r = q - m
    r[r < SNAP_TOL] = 0.0
    up = r > 1.0 - SNAP_TOL
    m[up] += 1.0
    r[up] = 0.0
    return m.astype(np.intp), r


def _cmul_rows(c: np.ndarray, M: np.ndarray) -> np.ndarray:
    """Rows 2k, 2k+1 of M are the real and imaginary parts of a complex row;
    multiply each complex row by c[k]."""
    re, im = M[0::2], M[1::2]
    out = np.empty_like(M)
    cr, ci = c.real[:, None], c.imag[:, None]
    out[0::2] = cr * re - ci * im
    out[1::2] = ci * re + cr * im
    return out


# --------------------------------------------------------------------------
# the system, validated
# --------------------------------------------------------------------------


class _SystemData:
    """A validated system mapped onto the stepper's physical inputs."""

    __slots__ = (
        "A",
        "B",
        "C",
        "D",
        "D_nonzero",
        "any_delayed",
        "delayed",
        "delays",
        "n",
        "nu",
        "ny",
        "sources_used",
        "src",
        "src_list",
        "system",
        "tau_max",
        "token",
    )

    def __init__(self, system, physical_inputs: tuple[str, ...], token: Hashable):
        A = np.asarray(system.A, float)
        B = np.asarray(system.B, float)
        C = np.asarray(system.C, float)
        D = np.asarray(system.D, float)
        problems = []
        if A.ndim != 2 or A.shape[0] != A.shape[1]:
            problems.append(f"A: shape {A.shape} is not square")
        n = A.shape[0] if A.ndim == 2 else 0
        if B.ndim != 2 or B.shape[0] != n:
            problems.append(f"B: shape {B.shape}, expected ({n}, n_u)")
        nu = B.shape[1] if B.ndim == 2 else 0
        if C.ndim != 2 or C.shape[1] != n:
            problems.append(f"C: shape {C.shape}, expected (n_y, {n})")
        ny = C.shape[0] if C.ndim == 2 else 0
        if D.shape != (ny, nu):
            problems.append(f"D: shape {D.shape}, expected ({ny}, {nu})")
        delays = np.asarray(system.input_delays, float).reshape(-1)
        sources = tuple(system.input_source)
        if len(sources) != nu:
            problems.append(f"input_source: {len(sources)} entries, expected n_u = {nu}")
        if delays.shape != (nu,):
            problems.append(f"input_delays: shape {delays.shape}, expected ({nu},)")
        elif not np.all(np.isfinite(delays)) or np.any(delays < 0.0):
            problems.append(f"input_delays: {delays.tolist()!r} (allowed: finite, >= 0 s)")
        for name, M in (("A", A), ("B", B), ("C", C), ("D", D)):
            if M.size and not np.all(np.isfinite(M)):
                problems.append(f"{name}: contains NaN or inf")
        unknown = sorted(set(sources) - set(physical_inputs))
        if unknown:
            problems.append(f"input_source: {unknown!r} are not physical inputs of the stepper "
                            f"(allowed: {list(physical_inputs)!r})")
        if problems:
            raise ValueError("invalid linear system:\n  - " + "\n  - ".join(problems))
        self.system = system
        self.token = token
        self.A, self.B = A, B
        self.C, self.D = np.ascontiguousarray(C), np.ascontiguousarray(D)
        self.delays = delays
        self.delayed = delays > 0.0
        self.src = np.array([physical_inputs.index(s) for s in sources], dtype=np.intp)
        self.src_list = self.src.tolist()
        self.any_delayed = bool(self.delayed.any())
        self.sources_used = tuple(sorted(set(self.src_list)))
        self.n, self.nu, self.ny = n, nu, ny
        self.tau_max = float(delays.max()) if nu else 0.0
        self.D_nonzero = bool(np.any(D))


# --------------------------------------------------------------------------
# modal coordinates
# --------------------------------------------------------------------------


class _Base:
    """One system version in stepping coordinates ξ (x = P ξ).

    ``kind`` "modal": ξ = [pairs (re, im interleaved) | real roots | block];
    "dense": ξ = x.  Everything here is independent of the step size.
    """

    def __init__(self, sysd: _SystemData, terms, modal: bool = True):
        self.sysd = sysd
        self.terms = terms
        n = sysd.n
        self.n = n
        self.verified = set()        # step-size keys at which the modal form was checked
        self.kind = "dense"
        self.n_pairs = self.n_real = self.n_block = 0
        P = Pinv = None
        if modal and n:
            try:
                P, Pinv, parts = _modal_basis(sysd.A)
            except (la.LinAlgError, ValueError):
                parts = None
            if parts is not None:
                self.kind = "modal"
                self.lam_c, self.lam_r, self.T11 = parts
                self.n_pairs, self.n_real, self.n_block = (len(self.lam_c), len(self.lam_r),
                                                           self.T11.shape[0])
        self._set_basis(P, Pinv)

    def dense_fallback(self) -> None:
        """Step in the system's own coordinates from now on."""
        self.kind = "dense"
        self.n_pairs = self.n_real = self.n_block = 0
        self._set_basis(None, None)

    def _set_basis(self, P, Pinv) -> None:
        sysd, terms = self.sysd, self.terms
        self.P, self.Pinv = P, Pinv
        if self.kind == "dense":
            # ξ = x: the system's own matrices (a product with the identity
            # would give the same values, and cost an exact re-discretisation
            # at a new mount more than the rest of its set-up)
            self.B = np.ascontiguousarray(sysd.B)
            self.C = np.ascontiguousarray(sysd.C)
            if terms is not None:
                self.E = np.ascontiguousarray(terms.E)
                self.F = np.ascontiguousarray(terms.F.T)           # (R, n)
                self.Ec = np.ascontiguousarray(terms.Ec)
            return
        self.B = np.ascontiguousarray(Pinv @ sysd.B)
        self.C = np.ascontiguousarray(sysd.C @ P)
        if terms is not None:
            self.E = np.ascontiguousarray(Pinv @ terms.E)
            self.F = np.ascontiguousarray(terms.F.T @ P)          # (R, n)
            self.Ec = np.ascontiguousarray(terms.Ec)

    def to_xi(self, x: np.ndarray) -> np.ndarray:
        return np.array(x, float) if self.Pinv is None else self.Pinv @ x

    def to_x(self, xi: np.ndarray) -> np.ndarray:
        return np.array(xi, float) if self.P is None else self.P @ xi


def _modal_basis(A: np.ndarray):
    """Real block-diagonalising basis of A, or ``(None, None, None)`` when it
    is not well conditioned.

    Returns P, P⁻¹ and (λ of the complex pairs with Im > 0, real λ, T_11):
    ξ = [Re z_1, Im z_1, ..., real roots, block] with x = P ξ.
    """
    n = A.shape[0]
    lam, V = la.eig(A)
    V = V / np.linalg.norm(V, axis=0)
    try:
        Vi = la.inv(V)
    except la.LinAlgError:
        Vi = None
    # eigenvalue condition numbers (normalised right vectors): ‖left vector‖
    kap = np.linalg.norm(Vi, axis=1) if Vi is not None else np.full(n, np.inf)
    bad = kap > 1e4
    T11 = np.zeros((0, 0))
    if bad.any():
        scale = max(1.0, float(np.abs(lam).max()))
        mu = lam[bad]
        tol = 1e-6 * scale + 1e-3 * np.abs(mu).max()
        # every eigenvalue close to a badly conditioned one joins the block
        near = (np.abs(lam[:, None] - mu[None, :]) < tol).any(axis=1)
        near |= (np.abs(lam[:, None] - mu.conj()[None, :]) < tol).any(axis=1)
        sel_mu = lam[near]

        def select(x, y):
            z = complex(x, y)
            return bool(np.any(np.abs(sel_mu - z) < tol) or np.any(np.abs(sel_mu.conj() - z) < tol))

        T, Z, sdim = la.schur(A, output="real", sort=select)
        s = int(sdim)
        if s == 0 or s == n:
            return None, None, None
        T11, T12, T22 = T[:s, :s], T[:s, s:], T[s:, s:]
        # [[I, X], [0, I]]⁻¹ T [[I, X], [0, I]] = T11 ⊕ T22 when T11 X − X T22 = −T12
        X = la.solve_sylvester(T11, -T22, -T12)
        lam2, W = la.eig(T22)
        W = W / np.linalg.norm(W, axis=0)
        Q1 = Z[:, :s]
        Q2 = Z[:, :s] @ X + Z[:, s:]
        Vrest = Q2 @ W                                   # eigenvectors of the rest
        lam_rest = lam2
        # left part for the rest: rows of W⁻¹ [ -X ; I ]ᵀ-ish through Zᵀ
        Wi = la.inv(W)
        Lrest = Wi @ Z[:, s:].T                          # z_rest = Lrest x
        L1 = Z[:, :s].T - X @ Z[:, s:].T                 # z_1 = L1 x
        block_basis, block_left = Q1, L1
    else:
        lam_rest, Vrest, Lrest = lam, V, Vi
        block_basis = np.zeros((n, 0))
        block_left = np.zeros((0, n))
    # pairs and real roots of the rest
    im = lam_rest.imag
    scale = np.maximum(np.abs(lam_rest), 1.0)
    real = np.abs(im) <= 1e-12 * scale
    pos = (im > 0) & ~real
    neg = (im < 0) & ~real
    if pos.sum() != neg.sum():
        return None, None, None
    ip = np.nonzero(pos)[0]
    ir = np.nonzero(real)[0]
    cols, rows = [], []
    for i in ip:
        v, w = Vrest[:, i], Lrest[i]
        cols += [2 * v.real, -2 * v.imag]
        rows += [w.real, w.imag]
    for i in ir:
        v, w = Vrest[:, i], Lrest[i]
        # a real root: v and w real up to round-off (normalise their phase)
        ph = v[np.argmax(np.abs(v))]
        ph = ph / abs(ph)
        cols.append((v / ph).real)
        rows.append((w * ph).real)
    P = np.column_stack(cols + [block_basis[:, k] for k in range(block_basis.shape[1])])
    Pinv = np.vstack(rows + [block_left[k] for k in range(block_left.shape[0])])
    if P.shape != (n, n):
        return None, None, None
    cond = np.linalg.cond(P)
    resid = np.abs(Pinv @ P - np.eye(n)).max()
    if not np.isfinite(cond) or cond > COND_MAX or resid > 1e-8:
        return None, None, None
    Pinv = la.inv(P)                 # consistent to round-off
    lam_c = lam_rest[ip]
    lam_r = lam_rest[ir].real
    return P, Pinv, (lam_c, lam_r, T11)


@dataclass(frozen=True)
class IntegratorSplitForm:
    """The modal form of a state matrix with its pure integrators split off:
    the native core's (``epw_core.c``, ``disc_modal``), exported in its blob.

    The integrators J are the states whose column of A is exactly zero (the
    plunge displacement of the free aircraft: nothing depends on it), a
    structure, not a small value.  The other states evolve on their own;
    they are put in A's real eigenbasis (:func:`_modal_basis`), and each
    integrator integrates them exactly: ẋ_J = R ξ + B_J u.  Kept in the
    eigenbasis, the integrator would share a badly conditioned Schur block
    with the near-zero root of the altitude/flight-path mode, whose round-off
    puts up to 3e-8 of the peak into the ``cm.y`` outputs; split off it is
    exact to about 4e-11 (issue 23).

    Attributes (s = [pairs (Re z, Im z) | real roots | integrators], x = Pm s)
    ----------
    lam_c : ndarray (n_pair,) complex
        The pairs' roots with Im > 0 [1/s].
    lam_r : ndarray (n_real,)
        The real roots [1/s].
    Pm, Pmi : ndarray (n, n)
        x = Pm s and s = Pmi x.
    Bs : ndarray (n, n_u)
        The input matrix of s: P⁻¹ B of the rest, then B_J.
    Rs : ndarray (n_int, n − n_int)
        ẋ_J = Rs ξ + B_J u: A[J, rest] P.
    Cs : ndarray (n_y, n)
        C Pm.
    integrators : tuple of int
        The states J.
    """

    lam_c: np.ndarray
    lam_r: np.ndarray
    Pm: np.ndarray
    Pmi: np.ndarray
    Bs: np.ndarray
    Rs: np.ndarray
    Cs: np.ndarray
    integrators: tuple


def integrator_split_form(A: np.ndarray, B: np.ndarray, C: np.ndarray):
    """The modal form of (A, B, C) with the pure integrators split off.

    Parameters
    ----------
    A : ndarray (n, n)
        State matrix [1/s, mixed per state].
    B : ndarray (n, n_u)
        Input matrix.
    C : ndarray (n_y, n)
        Output matrix.

    Returns
    -------
    IntegratorSplitForm or None
        None where the rest has no well-conditioned real eigenbasis without
        a Schur block (:func:`_modal_basis`); the native core then steps in
        the dense form only.
    """
    A, B, C = (np.asarray(M, float) for M in (A, B, C))
    n = A.shape[0]
    J = np.flatnonzero(~(A != 0.0).any(axis=0))
    rest = np.setdiff1d(np.arange(n), J)
    if not rest.size:
        return None
    try:
        P, Pinv, parts = _modal_basis(A[np.ix_(rest, rest)])
    except (la.LinAlgError, ValueError):
        return None
    if P is None or parts[2].shape[0]:
        return None
    nr, nj = rest.size, J.size
    Pm = np.zeros((n, n))
    Pm[np.ix_(rest, np.arange(nr))] = P
    Pm[J, nr + np.arange(nj)] = 1.0
    Pmi = np.zeros((n, n))
    Pmi[np.ix_(np.arange(nr), rest)] = Pinv
    Pmi[nr + np.arange(nj), J] = 1.0
    return IntegratorSplitForm(
        lam_c=np.asarray(parts[0], complex), lam_r=np.asarray(parts[1], float), Pm=Pm, Pmi=Pmi,
        Bs=np.vstack([Pinv @ B[rest], B[J]]), Rs=A[np.ix_(J, rest)] @ P, Cs=C @ Pm,
        integrators=tuple(int(j) for j in J))


def _modal_holds(base: _Base, h: float, n_steps: int = 256) -> bool:
    """Whether the modal discretisation at step ``h`` reproduces the dense
    one (``discretise_zoh``, exact to round-off) to :data:`MODAL_STEP_TOL` of
    each output's peak over ``n_steps`` steps of a random input.  The
    eigenvectors of a badly scaled A carry round-off that couples the modes
    a little every step; this measures what it does to the outputs."""
    sysd = base.sysd
    d = _Discrete(base, h)
    Phi, Gam = discretise_zoh(sysd.A, sysd.B, h)
    U = np.random.default_rng(12345).normal(size=(n_steps, sysd.nu))
    x = np.zeros(sysd.n)
    xi = np.zeros(sysd.n)
    xn = np.empty(sysd.n)
    Ym, Yd = [], []
    for k in range(n_steps):
        x = Phi @ x + Gam @ U[k]
        d.propagate(xi, xn)
        xn += d.Gamma @ U[k]
        xi, xn = xn, xi
        Yd.append(sysd.C @ x)
        Ym.append(base.C @ xi)
    Yd, Ym = np.array(Yd), np.array(Ym)
    peak = np.maximum(np.abs(Yd).max(axis=0), 1e-300)
    return bool(np.isfinite(Ym).all() and (np.abs(Ym - Yd) / peak).max() <= MODAL_STEP_TOL)


class _Discrete:
    """Everything cached for one (base, step size)."""

    def __init__(self, base: _Base, h: float, psi_cols: tuple = ()):
        self.h = h
        self._psi = None
        # the columns whose hold integrals come with Φ and Γ (see _combined)
        self.psi_cols = tuple(int(c) for c in psi_cols) if base.kind == "dense" else ()
        self.hkey = step_size_key(h)
        self.base = base
        sysd = base.sysd
        n, nu = sysd.n, sysd.nu
        if base.kind == "modal":
            npair, nr, nb = base.n_pairs, base.n_real, base.n_block
            zc = base.lam_c * h
            zr = base.lam_r * h
            self.ec = np.exp(zc)
            self.er = np.exp(zr)
            self.c_sl = slice(0, 2 * npair)
            self.r_sl = slice(2 * npair, 2 * npair + nr)
            self.b_sl = slice(2 * npair + nr, n)
            Bx = base.B
            G = np.empty((n, nu))
            G[self.c_sl] = _cmul_rows(h * _phi1(zc), Bx[self.c_sl])
            G[self.r_sl] = (h * _phi1(zr))[:, None] * Bx[self.r_sl]
            if nb:
                Eb, Gb = discretise_zoh(base.T11, Bx[self.b_sl], h)
                G[self.b_sl] = Gb
                self.Eb = Eb
            else:
                self.Eb = None
            self.Phi = None
            self.Gamma = G
        elif self.psi_cols:
            self.Phi, self.Gamma = self._combined()
        else:
            self.Phi, self.Gamma = discretise_zoh(sysd.A, sysd.B, h)
        # delays as whole steps m and fractions r
        m, r = delay_split(sysd.delays, h)
        self.m, self.r = m, r
        self.K = int(m.max()) + 2 if m.size else 2
        p = np.where(r > 0.0, m + 1, m)
        self.p = p
        self.K_out = int(p.max()) + 1 if p.size else 1
        self.keep_rows = max(self.K, self.K_out) + 1     # history rows a step keeps
        self.Kw = self.K - (int(m.min()) if m.size else 0)
        self.srcs = sysd.sources_used
        # ū_j = (1 − r_j) w[N − m_j] + r_j w[N − m_j − 1]; window of source s:
        # rows N−K+1 .. N−K+Kw (oldest first)
        self.windows = []
        if self.K <= HISTORY_ROWS // 4:
            for s in self.srcs:
                j = np.nonzero(sysd.src == s)[0]
                S = np.zeros((nu, self.K))
                S[j, self.K - 1 - m[j]] += 1.0 - r[j]
                jr = j[r[j] > 0.0]
                S[jr, self.K - 2 - m[jr]] += r[jr]
                self.windows.append((s, np.ascontiguousarray(self.Gamma @ S[:, :self.Kw])))
        self.uniform_ok = bool(self.windows) or nu == 0
        # dense coordinates: [Φ | G_1 | G_2 ...] @ [x; window_1; window_2 ...] in one product
        self.M = None
        if self.Phi is not None and self.windows:
            self.M = np.ascontiguousarray(np.hstack([self.Phi] + [G for _, G in self.windows]))

    def nbytes(self) -> int:
        """Memory held by this discretisation [bytes] (its arrays; the hold
        integrals once computed): what the stepper's cache budget counts."""
        arrays = [self.Phi, self.Gamma, self.M] + [getattr(self, k, None) for k in ("Eb", "ec", "er")]
        arrays += [G for _, G in self.windows]
        if self._psi is not None:
            arrays += [a for pair in self._psi.values() for a in pair]
        return sum(a.nbytes for a in arrays if a is not None)

    def propagate(self, xi: np.ndarray, out: np.ndarray) -> None:
        """out = Φ_ξ ξ."""
        if self.Phi is not None:
            np.dot(self.Phi, xi, out=out)
            return
        c, r, b = self.c_sl, self.r_sl, self.b_sl
        if c.stop:
            np.multiply(self.ec, xi[c].view(np.complex128), out=out[c].view(np.complex128))
        if r.stop > r.start:
            np.multiply(self.er, xi[r], out=out[r])
        if self.Eb is not None:
            np.dot(self.Eb, xi[b], out=out[b])

    def psi(self, cols):
        """(Ψ0 − Ψ1) E_a and Ψ1 E_a in ξ (n, a) for the columns ``cols`` of E
        (the changed parameters' columns), computed on first use and kept
        per column set (the last :data:`PSI_KEEP`).

        Only the changed columns: in the system's own coordinates the hold
        integrals are one exponential of size n + 2a, so a mount input that
        moves one damper (a = 1) costs an exponential of about the
        discretisation's own size, not of n + 2R with all R columns (2.5
        times more at the example's R = 28).  Each column set is computed the
        same way whatever was computed before (on its own, or the
        ``psi_cols`` with Φ and Γ: :meth:`_combined`), so a restored state
        steps with the same values as the run it was saved from."""
        key = tuple(int(c) for c in cols)
        hit = self._psi.get(key) if self._psi is not None else None
        if hit is not None:
            return hit
        if key == self.psi_cols:
            self._combined()
            return self._psi[key]
        base, h = self.base, self.h
        E = np.ascontiguousarray(base.E[:, list(key)])
        if base.kind == "modal":
            zc = base.lam_c * h
            zr = base.lam_r * h
            P0 = np.empty_like(E)
            P1 = np.empty_like(E)
            c, r, b = self.c_sl, self.r_sl, self.b_sl
            P0[c] = _cmul_rows(h * _phi1(zc), E[c])
            P1[c] = _cmul_rows(h * _phi2(zc), E[c])
            P0[r] = (h * _phi1(zr))[:, None] * E[r]
            P1[r] = (h * _phi2(zr))[:, None] * E[r]
            if base.n_block:
                _, _, p0, p1 = _hold_integrals(base.T11, np.zeros((base.n_block, 0)), E[b], h)
                P0[b], P1[b] = p0, p1
        else:
            _, _, P0, P1 = _hold_integrals(base.sysd.A, np.zeros((base.n, 0)), E, h)
        return self._keep_psi(key, P0, P1)

    def _keep_psi(self, key: tuple, P0: np.ndarray, P1: np.ndarray):
        if self._psi is None:
            self._psi = {}
        while len(self._psi) >= PSI_KEEP:
            self._psi.pop(next(iter(self._psi)))
        hit = self._psi[key] = (np.ascontiguousarray(P0 - P1), np.ascontiguousarray(P1))
        return hit

    def _combined(self):
        """Φ, Γ and the hold integrals of the columns ``psi_cols`` from one
        exponential of size n + n_u + 2a (:func:`_hold_integrals`), the hold
        integrals kept: at a re-discretised mount the parameters that moved
        from the start are the ones that move on (a mount input on a slow
        sine), and their hold integrals, needed at the next step, come for
        the cost of 2a more rows of the discretisation's own exponential
        instead of an exponential of n + 2a of their own (13.7 -> 8.3 ms
        for the example's n = 180, n_u = 24, a = 1, one thread).  The
        columns are a function of the reference mount alone (those of the
        parameters that differ from the stepper's own reference), and a
        column set is computed the same way whenever it is computed, so a
        restored state steps with the same bits as the run it came from."""
        sysd, h = self.base.sysd, self.h
        E = np.ascontiguousarray(self.base.E[:, list(self.psi_cols)])
        Phi, Gam, P0, P1 = _hold_integrals(sysd.A, sysd.B, E, h)
        self._keep_psi(self.psi_cols, P0, P1)
        return Phi, Gam

    def has_psi(self, cols) -> bool:
        """Whether :meth:`psi` of these columns is already computed."""
        return self._psi is not None and tuple(int(c) for c in cols) in self._psi


# --------------------------------------------------------------------------
