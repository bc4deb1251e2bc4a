"""Exact discretisation and stepping of a continuous linear system.

The system (:class:`epw_mmae.statespace.LinearSystem`)

    x' = A x + B u,        y = C x + D u,

has input channels that are *delayed copies* of a few physical inputs:
channel ``j`` is the physical input ``input_source[j]`` delayed by
``input_delays[j]`` seconds (gust penetration: the vertical gust at the nose
reaches each aerodynamic strip x/V later).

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

Delayed channels and the input history
--------------------------------------
Over a step ``[t, t+h]`` channel ``j`` sees ``w(s − τ_j)``, the *delayed held
signal*; it gets the time average of it over the step,

    ū_j = (1/h) ∫_t^{t+h} w_src(j)(s − τ_j) ds,

exact when ``τ_j`` is a whole number of equal steps (the delayed signal is
one held value), a linear interpolation between the two held values the
window overlaps otherwise.  :class:`InputHistory` keeps the held values with
their start times and lengths and the running integral of each input, so
that any window costs O(log N).  Its length is bounded
(:data:`HISTORY_ROWS`): rows no delay reaches any more are dropped, and when
the steps are so short that the longest delay spans more rows than that, the
oldest rows are merged pairwise into their time averages (a smoothing of
the delayed input over at most ``2 τ_max / HISTORY_ROWS``).  Before the
start time the system is at rest with zero input.  With uniform steps the
delayed channels are a fixed linear map ``S`` of a window of the last held
values: ``G = Γ_ξ S`` is cached and the input enters as one product with a
slice of the history.

Outputs at a communication point are ``y(t) = C x(t) + D u(t)`` with
``u_j(t) = w_src(j)(t − τ_j)`` (right-continuous); they are computed only
when asked for, and only the rows asked for.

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
system version; nothing is allocated per step on the uniform path.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Callable, Hashable, Mapping, Sequence
from typing import Any

import numpy as np
import scipy.linalg as la

__all__ = [
    "COND_MAX",
    "HISTORY_ROWS",
    "KEY_REL",
    "REL_CHANGE_MAX",
    "SETTLE_STEPS",
    "SNAP_TOL",
    "DiscreteStepper",
    "InputHistory",
    "StepDiverged",
    "delay_split",
    "discretise_zoh",
    "step_size_key",
]

KEY_REL = 1e-9      # step sizes that agree to this relative precision share a cache entry
SNAP_TOL = 1e-9     # time alignments within this fraction of a step are snapped to it
HISTORY_ROWS = 1 << 14   # held input rows kept at most (memory: 5 floats per row and input)
REL_CHANGE_MAX = 0.25  # largest relative parameter change stepped by the low-rank correction
SETTLE_STEPS = 32   # a parameter change held this many steps is discretised exactly
COND_MAX = 1e7      # largest condition number of the modal transformation P
MODAL_STEP_TOL = 1e-10  # the modal form must match the dense one to this of each output's peak
STATE_VERSION = 2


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
        "delayed",
        "delays",
        "n",
        "nu",
        "ny",
        "sources_used",
        "src",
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
        self.sources_used = tuple(sorted(set(self.src.tolist())))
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
        sysd, terms, n = self.sysd, self.terms, self.sysd.n
        if self.kind == "dense":
            P = np.eye(n)
            Pinv = np.eye(n)
        self.P, self.Pinv = P, Pinv
        self.B = np.ascontiguousarray(Pinv @ sysd.B)
        self.C = np.ascontiguousarray(sysd.C @ P)
        if terms is not None:
            self.E = np.ascontiguousarray(Pinv @ terms.E)
            self.F = np.ascontiguousarray(terms.F.T @ P)          # (R, n)
            self.Ec = np.ascontiguousarray(terms.Ec)

    def to_xi(self, x: np.ndarray) -> np.ndarray:
        return self.Pinv @ x

    def to_x(self, xi: np.ndarray) -> np.ndarray:
        return self.P @ xi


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

    def __init__(self, base: _Base, h: float):
        self.h = h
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
        else:
            self.Phi, self.Gamma = discretise_zoh(sysd.A, sysd.B, h)
        self._psi = None
        # delays as whole steps m and fractions r
        m, r = delay_split(sysd.delays, h)
        self.m, self.r = m, r
        self.K = int(m.max()) + 2 if m.size else 2
        p = np.where(r > 0.0, m + 1, m)
        self.p = p
        self.K_out = int(p.max()) + 1 if p.size else 1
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

    def psi(self):
        """(Ψ0 − Ψ1) E and Ψ1 E in ξ (n, R), computed on first use."""
        if self._psi is None:
            base, h = self.base, self.h
            if base.kind == "modal":
                zc = base.lam_c * h
                zr = base.lam_r * h
                E = base.E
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
                _, _, P0, P1 = _hold_integrals(base.sysd.A, np.zeros((base.n, 0)), base.E, h)
            self._psi = (np.ascontiguousarray(P0 - P1), np.ascontiguousarray(P1))
        return self._psi


# --------------------------------------------------------------------------
# the input history
# --------------------------------------------------------------------------


class InputHistory:
    """The held physical inputs over time, bounded in length.

    Row ``k`` holds ``W[:, k]`` over ``[T[k], T[k] + H[k])``; ``S[:, k]`` is the
    integral of each input from the first row's start to ``T[k]``; ``Hk[k]``
    is the step size the row was taken with as a cache key (NaN for merged
    rows), so a run of equal steps is recognised exactly.

    Parameters
    ----------
    n_src : int
        Number of physical inputs.
    max_rows : int
        Rows kept at most (see the module docstring).
    """

    def __init__(self, n_src: int, max_rows: int = HISTORY_ROWS):
        self.n_src = int(n_src)
        self.max_rows = int(max_rows)
        self.clear()

    def clear(self) -> None:
        self._alloc(64)
        self.N = 0
        self.uni_from = 0

    def _alloc(self, cap: int) -> None:
        self.cap = cap
        self.W = np.zeros((self.n_src, cap))
        self.S = np.zeros((self.n_src, cap))
        self.T = np.zeros(cap)
        self.H = np.zeros(cap)
        self.Hk = np.full(cap, np.nan)

    def lay_zero_rows(self, t0: float, h: float, count: int) -> None:
        """``count`` zero rows of length ``h`` ending at ``t0`` (the state of rest
        before the start, laid out for the uniform path)."""
        count = min(int(count), self.max_rows // 4)
        if count + 16 > self.cap:
            self._alloc(min(self.max_rows, 1 << math.ceil(math.log2(count + 64))))
        self.T[:count] = t0 - h * np.arange(count, 0, -1)
        self.H[:count] = h
        self.Hk[:count] = h
        self.W[:, :count] = 0.0
        self.S[:, :count] = 0.0
        self.N = count
        self.uni_from = 0

    def push(self, w, t: float, h: float, hkey: float, keep_time: float, keep_rows: int) -> int:
        """Append the row held over ``[t, t+h)``; returns its index.

        ``keep_time``: rows ending before it may be dropped; ``keep_rows``: the
        newest rows always kept (the uniform window).
        """
        N = self.N
        if N >= self.cap:
            self._make_room(keep_time, keep_rows)
            N = self.N
        W, S = self.W, self.S
        for i in range(self.n_src):
            W[i, N] = w[i]
        if N:
            k = N - 1
            for i in range(self.n_src):
                S[i, N] = S[i, k] + W[i, k] * self.H[k]
            if self.Hk[k] != hkey:
                self._prev_uni = self.uni_from
                self.uni_from = N
            else:
                self._prev_uni = self.uni_from
        else:
            S[:, 0] = 0.0
            self._prev_uni = self.uni_from
            self.uni_from = 0
        self.T[N] = t
        self.H[N] = h
        self.Hk[N] = hkey
        self.N = N + 1
        return N

    def pop(self) -> None:
        """Undo the last :meth:`push` (a step that was not taken)."""
        self.N -= 1
        self.uni_from = self._prev_uni

    def _make_room(self, keep_time: float, keep_rows: int) -> None:
        N, cap = self.N, self.cap
        ends = self.T[:N] + self.H[:N]
        k = int(np.searchsorted(ends, keep_time, side="right"))
        k = max(0, min(k, N - max(keep_rows, 2)))
        if k >= cap // 4:
            self._shift(k)
            return
        if cap < self.max_rows:
            new = min(2 * cap, self.max_rows)
            for name in ("W", "S"):
                a = np.zeros((self.n_src, new))
                a[:, :cap] = getattr(self, name)
                setattr(self, name, a)
            for name, fill in (("T", 0.0), ("H", 0.0), ("Hk", np.nan)):
                a = np.full(new, fill)
                a[:cap] = getattr(self, name)
                setattr(self, name, a)
            self.cap = new
            if k:
                self._shift(k)
            return
        if k:
            self._shift(k)
            if self.N < self.cap - self.cap // 8:
                return
        # dense history (steps much shorter than the delays): merge the older
        # rows pairwise into their time averages
        N = self.N
        keep = min(max(keep_rows, 2), N // 2)
        m = (N - keep) // 2 * 2            # rows to merge, an even number
        a, b = slice(0, m, 2), slice(1, m, 2)
        Ha, Hb = self.H[a], self.H[b]
        Wm = (self.W[:, a] * Ha + self.W[:, b] * Hb) / (Ha + Hb)
        h2 = m // 2
        self.W[:, :h2] = Wm
        self.S[:, :h2] = self.S[:, a]
        self.T[:h2] = self.T[a]
        self.H[:h2] = Ha + Hb
        self.Hk[:h2] = np.nan
        rest = slice(m, N)
        L = N - m
        self.W[:, h2:h2 + L] = self.W[:, rest]
        self.S[:, h2:h2 + L] = self.S[:, rest]
        self.T[h2:h2 + L] = self.T[rest]
        self.H[h2:h2 + L] = self.H[rest]
        self.Hk[h2:h2 + L] = self.Hk[rest]
        self.N = h2 + L
        self.uni_from = max(self.uni_from - (m - h2), h2)

    def _shift(self, k: int) -> None:
        N = self.N
        L = N - k
        for name in ("W", "S"):
            a = getattr(self, name)
            a[:, :L] = a[:, k:N]
        self.S[:, :L] -= self.S[:, :1].copy()      # rebase the running integral
        for name in ("T", "H", "Hk"):
            a = getattr(self, name)
            a[:L] = a[k:N]
        self.Hk[L:] = np.nan
        self.N = L
        self.uni_from = max(self.uni_from - k, 0)

    def averages(self, a: np.ndarray, h: float, src: np.ndarray) -> np.ndarray:
        """Time average of each source ``src[j]`` over ``[a_j, a_j + h)`` (zero
        input before the first row)."""
        return (self._integral(a + h, src) - self._integral(a, src)) / h

    def _integral(self, x: np.ndarray, src: np.ndarray) -> np.ndarray:
        N = self.N
        k = np.searchsorted(self.T[:N], x, side="right") - 1
        k = np.maximum(k, 0)
        return self.S[src, k] + self.W[src, k] * np.maximum(x - self.T[k], 0.0)

    def values_at(self, tq: np.ndarray, src: np.ndarray) -> np.ndarray:
        """The held value of ``src[j]`` active at ``tq[j]`` (right-continuous;
        zero before the first row)."""
        k = np.searchsorted(self.T[:self.N], tq, side="right") - 1
        return np.where(k >= 0, self.W[src, np.maximum(k, 0)], 0.0)

    # the state, as plain arrays
    def get_state(self) -> dict[str, Any]:
        N = self.N
        return {"W": self.W[:, :N].copy(), "S": self.S[:, :N].copy(), "T": self.T[:N].copy(),
                "H": self.H[:N].copy(), "Hk": self.Hk[:N].copy(), "uni_from": int(self.uni_from)}

    def check_state(self, st: Mapping) -> list[str]:
        """Problems with a history state (empty: it can be restored)."""
        problems = []
        try:
            T, H, Hk = (np.asarray(st[k], float) for k in ("T", "H", "Hk"))
            W, S = np.asarray(st["W"], float), np.asarray(st["S"], float)
        except (KeyError, TypeError, ValueError) as exc:
            return [f"history: {exc}"]
        N = T.shape[0] if T.ndim == 1 else -1
        if N < 0 or N > self.max_rows:
            return [f"history: {T.shape} rows (allowed: 0 .. {self.max_rows})"]
        for name, a, shape in (("H", H, (N,)), ("Hk", Hk, (N,)), ("W", W, (self.n_src, N)),
                               ("S", S, (self.n_src, N))):
            if a.shape != shape:
                problems.append(f"history.{name}: shape {a.shape}, expected {shape}")
        if problems:
            return problems
        if not (np.isfinite(T).all() and np.isfinite(H).all() and np.isfinite(W).all()
                and np.isfinite(S).all()):
            problems.append("history: NaN or inf in T, H, W or S")
        elif N and (np.any(H <= 0.0) or np.any(np.abs(T[1:] - (T[:-1] + H[:-1]))
                                               > 1e-9 * np.maximum(1.0, np.abs(T[1:])))):
            problems.append("history: rows are not contiguous steps of positive length")
        elif N and np.any(np.abs(S[:, 1:] - (S[:, :-1] + W[:, :-1] * H[:-1]))
                          > 1e-9 * (1.0 + np.abs(S[:, 1:]))):
            problems.append("history: running integral S does not match W and H")
        u = st.get("uni_from")
        if not isinstance(u, int) or not 0 <= u <= max(N, 0):
            problems.append(f"history.uni_from: {u!r} (allowed: 0 .. {N})")
        return problems

    def set_state(self, st: Mapping) -> None:
        N = len(st["T"])
        cap = 64
        while cap < N + 16:
            cap *= 2
        self._alloc(min(max(cap, 64), max(self.max_rows, N + 16)))
        self.W[:, :N] = st["W"]
        self.S[:, :N] = st["S"]
        self.T[:N] = st["T"]
        self.H[:N] = st["H"]
        self.Hk[:N] = st["Hk"]
        self.N = N
        self.uni_from = int(st["uni_from"])
        self._prev_uni = self.uni_from


# --------------------------------------------------------------------------
# the stepper
# --------------------------------------------------------------------------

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
        Number of (system, step size) discretisations kept.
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
    """

    def __init__(self, system, physical_inputs: Sequence[str] | None = None, *, t0: float = 0.0,
                 token: Hashable | None = None, cache_size: int = 16, terms=None,
                 rebuild: Callable | None = None, modal: bool = True, uniform_path: bool = True):
        if physical_inputs is None:
            physical_inputs = tuple(dict.fromkeys(system.input_source))
        self.physical_inputs = tuple(physical_inputs)
        self.n_phys = len(self.physical_inputs)
        self.cache_size = int(cache_size)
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
        self._base = None
        self._xi = None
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
        d = self._exact.get(h)        # the few jittered floats of one step size
        if d is not None:
            self._last_h, self._last_d = h, d
            return d
        base = self._base
        hk = step_size_key(h)
        if base.kind == "modal" and hk not in base.verified and not _modal_holds(base, h):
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
            d = _Discrete(self._base, float(h))
            self.n_discretisations += 1
            self._cache[key] = d
            while len(self._cache) > self.cache_size:
                self._cache.popitem(last=False)
        else:
            self._cache.move_to_end(key)
        if len(self._exact) > 64:
            self._exact.clear()
        self._exact[h] = d
        self._last_h, self._last_d = h, d
        return d

    # ------------------------------------------------------------------ parameters
    @property
    def parameters(self) -> np.ndarray:
        """The live parameter vector ``p`` (a copy)."""
        return self._p.copy()

    def set_parameters(self, p) -> None:
        """Parameters for the next steps (held over each step, like the inputs)."""
        if self._terms is None:
            raise ValueError("set_parameters: this stepper has no parameter terms")
        p = np.asarray(p, float)
        if p.shape != self._p.shape or not math.isfinite(float(p.sum())):
            raise ValueError(f"set_parameters: expected {self._p.shape[0]} finite values")
        if (p != self._p).any():
            self._p[:] = p
            self._dp_changed()

    def _dp_changed(self) -> None:
        """Prepare the correction for p − p_ref (the per-column matrices are
        kept while the set of changed columns stays the same)."""
        t = self._terms
        dp = (self._p - self._p_ref)[t.column_param]
        act = np.nonzero(dp)[0]
        key = tuple(act.tolist())
        if key != getattr(self, "_act_key", None):
            self._act_key = key
            self._corr = None
            self._out_cache = None
        self._act = act
        self._dp_col = dp
        self._dp_a = np.ascontiguousarray(dp[act])
        self._settle = 0
        self._minv = None                # (I − diag(dp) N0)⁻¹ diag(dp) for the current step
        self._rel = (float(np.max(np.abs(self._p - self._p_ref) / self._p_scale))
                     if act.size else 0.0)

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
            P0a, P1 = d.psi()
            Fa = np.ascontiguousarray(self._base.F[act])
            Psa = np.ascontiguousarray(P0a[:, act])
            Psb = np.ascontiguousarray(P1[:, act])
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
        """Make the current parameters the exact reference."""
        p = self._p.copy()
        system = self._rebuild(p)
        self._p_ref = p
        self._p_scale = np.maximum(np.abs(p), self._floor)
        self.n_rediscretisations += 1
        # the same model: where the modal form did not hold it will not now
        self.set_system(system, token=("p", tuple(p.tolist())),
                        modal=self.modal and self._base.kind == "modal")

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
        if not (h > 0.0 and math.isfinite(h)):
            raise ValueError(f"step size h: {h!r} is not allowed (allowed: finite, > 0 s)")
        for i in range(self.n_phys):
            if not math.isfinite(u_phys[i]):
                raise ValueError(f"physical input {self.physical_inputs[i]}: {u_phys[i]!r} is "
                                 "not allowed (allowed: finite)")
        if self._terms is not None and self._act.size:
            self._settle += 1
            if self._settle > SETTLE_STEPS or self._rel_change() > REL_CHANGE_MAX:
                self._rediscretise()
        d = self._last_d if h == self._last_h else self.discretisation(h)
        base = self._base
        sysd = base.sysd
        hist = self.hist
        if not self._started:
            hist.lay_zero_rows(self._t0, d.h, max(d.K, d.K_out))
            self._started = True
        keep_time = self._t - sysd.tau_max - 2.0 * h
        N = hist.push(u_phys, self._t, h, d.h, keep_time, max(d.K, d.K_out) + 1)

        xi, xn, tmp = self._xi, self._xn, self._tmp
        n = base.n
        lo = N - d.K + 1
        uniform = sysd.nu and d.windows and self.uniform_path and lo >= hist.uni_from and lo >= 0
        if uniform and d.M is not None:
            # dense: one product [Φ | G] @ [x; windows]
            z = self._z
            need = d.M.shape[1]
            if z.shape[0] < need:
                self._alloc_work(xi.copy(), need - n)
                xi, xn, tmp, z = self._xi, self._xn, self._tmp, self._z
            W, Kw, c = hist.W, d.Kw, n
            for s_ in d.srcs:
                z[c:c + Kw] = W[s_, lo:lo + Kw]
                c += Kw
            np.dot(d.M, z[:need], out=xn)
        else:
            d.propagate(xi, xn)
            if uniform:
                W, Kw = hist.W, d.Kw
                for s_, G in d.windows:
                    np.dot(G, W[s_, lo:lo + Kw], out=tmp)
                    np.add(xn, tmp, out=xn)
            elif sysd.nu:
                self._ubuf[:] = hist.averages(self._t - sysd.delays, h, sysd.src)
                np.dot(d.Gamma, self._ubuf, out=tmp)
                np.add(xn, tmp, out=xn)
        if self._terms is not None and self._act.size:
            _, Fa, Psa, Psb, _ = self._correction(d)
            minv = self._minv
            if minv is False:        # the implicit system is singular: be exact instead
                hist.pop()
                self._rediscretise()
                return self.step(u_phys, h)
            g, f = self._gbuf, self._fbuf
            np.dot(Fa, xi, out=g)                       # f_k = dp F_a x_k
            np.multiply(self._dp_a, g, out=f)
            np.dot(Psa, f, out=tmp)
            np.add(xn, tmp, out=xn)                     # r = Φ x_k + Γ ū + (Ψ0 − Ψ1) E_a f_k
            np.dot(Fa, xn, out=g)
            np.dot(minv, g, out=f)                      # f_{k+1}
            np.dot(Psb, f, out=tmp)
            np.add(xn, tmp, out=xn)
        if not math.isfinite(float(np.dot(xn, xn))):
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
        Ec_a = None
        if self._terms is not None and self._act.size:
            Ec_a = np.ascontiguousarray(base.Ec[sel][:, self._act])
        k = Cs.shape[0]
        c = (rows, Cs, Ds, bool(np.any(Ds)), np.empty(k), np.empty(k), Ec_a)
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
        _, Cs, Ds, d_nonzero, ybuf, ytmp, Ec_a = self._output_maps(rows)
        y = ybuf if out is None else out
        xi = self._xi
        np.dot(Cs, xi, out=y)
        if Ec_a is not None and self._act.size:
            # C(p) = C(p_ref) + Ec diag(dp) Fᵀ
            g = self._base.F[self._act] @ xi
            y += Ec_a @ (self._dp_a * g)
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
        cur = np.array([float(u_phys[i]) for i in range(self.n_phys)])
        u = self._ubuf
        if not self._started or not sysd.delayed.any():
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
