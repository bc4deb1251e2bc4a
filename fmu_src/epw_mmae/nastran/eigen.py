"""Normal modes of a reduced Nastran model (numpy and scipy only).

As the beam builder's basic forms (:mod:`epw_mmae.structure.modes`), and
for the same reasons:

* **Rigid-body modes from the constraints, not from the spectrum.**  The six
  rigid motions of the whole model (translations, rotations about the basic
  origin) are built on the g-set from the geometry; the ones the model allows
  are the combinations that vanish on every SPC'd DOF and that no spring to
  ground or other element strains (``K R = 0``): the null space of a matrix
  with six columns, whose entries are the geometry (a rank decided by the
  geometry, not by a frequency).  They are reported first, with f = 0, in a
  canonical basis (translations before rotations, M-orthogonalised in order).
* **Elastic modes in the flexibility form.**  With a statically determinate
  support ``s`` (one f-set DOF per rigid mode, by pivoted QR of the rigid
  motions), the elastic modes solve ``Mt_ff y = mu K_ff y``, ``mu =
  1/omega^2``, ``Mt = M - M R (R^T M R)^-1 R^T M`` (inertia relief, as
  behind Nastran's SUPORT).  ``K_ff`` is positive definite (else the model
  is a mechanism: an error naming the grid and component), ``Mt`` only
  semi-definite: a massless DOF has ``mu = 0``, never among the largest, so
  the form is exactly the static condensation of the massless DOF without
  forming it.  The count of finite modes is the count of f-set DOF carrying
  mass, less the rigid modes (structural, no threshold).
* Dense LAPACK below :data:`DENSE_MAX` DOF, ARPACK (``eigsh``, mode 2, a fixed
  start vector) on a sparse LU of ``K_ff`` above; clusters of repeated
  eigenvalues get the canonical basis of
  :func:`epw_mmae.structure.modes.canonical_clusters`.

Normalisation as the basic forms: each mode's largest translation (basic
frame) is 1 (a rotation-only rigid mode: its rotation 1), the sum of its cubed
translations positive; the generalised masses are ``phi^T M phi``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..structure.modes import RCOND_MIN, canonical_clusters, flexibility_eigenpairs
from . import NastranInputError

__all__ = ["DENSE_MAX", "NormalModes", "normal_modes", "rigid_motions"]

#: f-set size up to which the dense solver is used
DENSE_MAX = 1500
#: relative singular value [1] below which a combination of the six (scaled)
#: rigid motions is allowed by the constraints: the motions' entries are the
#: geometry (coordinates / model size, 0, 1), the residuals of allowed ones
#: round-off of them
RIGID_RTOL = 1.0e-9
#: translations [m] at most this fraction of the largest rotation [rad] times
#: the model's size [m] are round-off of a rotation-only mode's (pure torsion),
#: which is then scaled by its largest rotation, not by noise
_ROUNDOFF_ARMS = 1.0e-10
DEFAULT_MODES = 20


@dataclass(frozen=True)
class NormalModes:
    """The modes of a deck, ascending (rigid first).

    Attributes
    ----------
    f_hz : ndarray (n,)
    rigid : ndarray (n,) of bool
    gen_mass, gen_stiffness : ndarray (n,)
        ``phi^T M phi``, ``phi^T K phi`` (from the eigenvalue: mass / mu).
    phi_f : ndarray (n_f, n)
    phi_g : ndarray (6 n_g, n)
        On the g-set (each grid's CD frame).
    phi_basic : ndarray (n_g, 6, n)
        Translations and rotations in the basic frame.
    n_rigid : int
    log : list of str
    """

    f_hz: np.ndarray
    rigid: np.ndarray
    gen_mass: np.ndarray
    gen_stiffness: np.ndarray
    phi_f: np.ndarray
    phi_g: np.ndarray
    phi_basic: np.ndarray
    n_rigid: int
    log: list


def rigid_motions(red) -> np.ndarray:
    """The six rigid motions on the g-set (CD frames): 1 along basic x, y, z,
    then 1 rad about basic x, y, z through the origin, the rotations scaled
    by the model's size (so all six are of order 1)."""
    xyz = red.xyz
    size = float(np.ptp(xyz, axis=0).max()) or 1.0
    n = len(xyz)
    Rb = np.zeros((n, 6, 6))
    for k in range(3):
        Rb[:, k, k] = 1.0
        e = np.zeros(3)
        e[k] = 1.0
        Rb[:, :3, 3 + k] = np.cross(e, xyz) / size
        Rb[:, 3 + k, 3 + k] = 1.0 / size
    lam = red.cd_frames                       # u_basic = lam u_cd
    Rg = np.zeros_like(Rb)
    Rg[:, :3] = np.einsum("nji,njk->nik", lam, Rb[:, :3])
    Rg[:, 3:] = np.einsum("nji,njk->nik", lam, Rb[:, 3:])
    return Rg.reshape(6 * n, 6)


def _rref(A, tol):
    """Reduced row echelon form (rows), column order fixed: canonical."""
    A = np.array(A, float)
    r = 0
    rows, cols = A.shape
    for c in range(cols):
        if r == rows:
            break
        p = r + int(np.argmax(np.abs(A[r:, c])))
        if abs(A[p, c]) <= tol:
            continue
        A[[r, p]] = A[[p, r]]
        A[r] /= A[r, c]
        for q in range(rows):
            if q != r:
                A[q] -= A[q, c] * A[r]
        r += 1
    return A[:r]


def _allowed_rigid(red, Rg):
    Rf = Rg[red.f_dofs]
    kscale = float(np.abs(red.K.diagonal()).max())
    # the SPCs hold the rigid motions, except those on DOF that restrain
    # nothing (no stiffness, no rigid element reaches them: deck.Reduced)
    held = np.setdiff1d(red.spc_dofs, getattr(red, "inert_spc_dofs", ()))
    blocks = [Rg[held], (red.K @ Rf) / kscale]
    # the springs and bushes to ground hold every motion that moves their
    # components, however soft they are against the stiffest element: rows of
    # the geometry, as the SPCs' (not of K, where kscale would drown them)
    Gr = getattr(red, "ground_restraint", None)
    if Gr is not None and Gr.shape[0]:
        blocks.append(np.asarray(Gr @ Rg))
    # motions the rigid elements do not carry (they all do: a check)
    resid = red.G @ Rf - Rg
    resid[red.spc_dofs] = 0.0
    resid[red.auto_spc_dofs] = 0.0
    blocks.append(resid)
    Q = np.vstack(blocks)
    if Q.shape[0] == 0:
        return np.eye(6)
    if Q.shape[0] > 6:          # the 6x6 triangle of a QR: the same singular values
        Q = la.qr(Q, mode="r")[0][:6]
    _, s, Vt = la.svd(Q, full_matrices=True)
    s = np.concatenate([s, np.zeros(6 - len(s))])
    null = Vt[s <= RIGID_RTOL * max(1.0, s[0])]
    if not len(null):
        return np.zeros((6, 0))
    # a motion that moves only held DOF (an inert SPC's: a grid held in y,
    # nothing reaching it) is no mode of the f-set: keep the combinations
    # with an f-set part (the f-set rows of the geometry, entries of order 1)
    F = Rf @ null.T
    _, sf, Wt = la.svd(F, full_matrices=True) if F.size else (None, np.zeros(0), None)
    sf = np.concatenate([sf, np.zeros(len(null) - len(sf))])
    moving = sf > RIGID_RTOL * max(1.0, float(np.abs(Rf).max(initial=0.0)))
    if not moving.all():
        if not moving.any():
            return np.zeros((6, 0))
        null = Wt[moving] @ null
    return _rref(null, 1e-12).T                # (6, n_r), canonical


def _orient(red, phi_g):
    n = len(red.grid_ids)
    lam = red.cd_frames
    P = phi_g.reshape(n, 6, -1)
    ub = np.einsum("nij,njk->nik", lam, P[:, :3])
    rb = np.einsum("nij,njk->nik", lam, P[:, 3:])
    u = ub.reshape(3 * n, -1)
    scale = np.abs(u).max(axis=0)
    r_max = np.abs(rb.reshape(3 * n, -1)).max(axis=0)
    # a rotation-only mode (pure torsion of a straight beam) has round-off
    # translations, not zeros: translations below the round-off of the
    # rotations' lever arms (the model's size) are not scaled up to 1, or the
    # scale would be noise (1e16)
    size = float(np.ptp(red.xyz, axis=0).max()) if n > 1 else 1.0
    rot_only = scale <= _ROUNDOFF_ARMS * r_max * max(size, 1.0)
    scale[rot_only] = r_max[rot_only]
    un = np.where(rot_only[None, :], rb.reshape(3 * n, -1), u) / scale
    c3 = (un ** 3).sum(axis=0)
    biggest = un[np.argmax(np.abs(un), axis=0), np.arange(un.shape[1])]
    sign = np.where(np.abs(c3) > 1e-8 * np.abs(un ** 3).sum(axis=0), np.sign(c3),
                    np.sign(biggest))
    return sign / scale


def normal_modes(red, n_modes: int | None = None) -> NormalModes:
    """The rigid modes and the ``n_modes`` lowest elastic modes of a
    :class:`~.deck.Reduced` model; fewer when the model has fewer
    mass-bearing DOF.

    Without ``n_modes``: the EIGRL of the case control's METHOD as Nastran
    reads it: ND roots in all (the rigid ones included); without ND, every
    elastic mode from V1 to V2 [Hz] (the rigid ones always listed); neither:
    :data:`DEFAULT_MODES` elastic modes.
    """
    if n_modes is not None:
        return _normal_modes(red, int(n_modes), None)
    if red.n_modes is not None:
        return _normal_modes(red, None, int(red.n_modes))
    v1, v2 = red.f_range
    if v2 is None:
        return _normal_modes(red, DEFAULT_MODES, None)
    want = DEFAULT_MODES
    while True:
        nm = _normal_modes(red, want, None)
        el = nm.f_hz[nm.n_rigid:]
        if not len(el) or el[-1] > float(v2) or len(el) < want:
            break
        want *= 2
    keep = nm.rigid | ((nm.f_hz >= float(v1 or 0.0)) & (nm.f_hz <= float(v2)))
    return NormalModes(f_hz=nm.f_hz[keep], rigid=nm.rigid[keep], gen_mass=nm.gen_mass[keep],
                       gen_stiffness=nm.gen_stiffness[keep], phi_f=nm.phi_f[:, keep],
                       phi_g=nm.phi_g[:, keep], phi_basic=nm.phi_basic[:, :, keep],
                       n_rigid=nm.n_rigid,
                       log=[*nm.log, f"EIGRL: the modes from {v1 or 0.0} to {v2} Hz"])


def _normal_modes(red, n_modes, n_roots) -> NormalModes:
    """``n_modes`` elastic modes, or ``n_roots`` roots in all."""
    log = []
    K, M = red.K.tocsr(), red.M.tocsr()
    n_f = K.shape[0]
    Rg = rigid_motions(red)
    C = _allowed_rigid(red, Rg)
    Rr = Rg[red.f_dofs] @ C
    n_r = Rr.shape[1]
    MR = np.asarray(M @ Rr)
    Mrr = Rr.T @ MR
    if n_r:
        try:
            Lr = la.cholesky(Mrr, lower=True)
        except la.LinAlgError:
            raise NastranInputError([("the model's rigid-body motions carry no mass (MAT1 "
                                      "RHO, CONM2: the model needs mass in every direction "
                                      "it can move freely)")], "Nastran deck") from None
        # M-orthonormal in order (Gram-Schmidt = the inverse Cholesky factor)
        Rr = la.solve_triangular(Lr, Rr.T, lower=True).T
        MR = np.asarray(M @ Rr)
    mass_rows = np.asarray(abs(M).sum(axis=1)).ravel() > 0.0
    n_max = int(mass_rows.sum()) - n_r
    want = n_modes if n_modes is not None else max(n_roots - n_r, 0)
    if want > n_max:
        log.append(f"modes: {want} asked for, the model has {n_max} finite elastic modes")
        want = n_max
    _, f = determinate_support(Rr, n_f)
    Kff = K[f][:, f].tocsc()
    kd = Kff.diagonal()
    bad = np.nonzero(~(kd > 0.0))[0]
    if bad.size:
        raise NastranInputError([f"{red.label(int(red.f_dofs[f[b]]))}: no stiffness (singular "
                                 "stiffness after the constraints: a mechanism)"
                                 for b in bad[:20]], "Nastran deck")
    d = 1.0 / np.sqrt(kd)
    Ks = sp.diags(d) @ Kff @ sp.diags(d)
    Mff = (sp.diags(d) @ M[f][:, f] @ sp.diags(d)).tocsr()
    MRf = MR[f] * d[:, None]

    def mt(x):
        y = Mff @ x
        return y - MRf @ (MRf.T @ x) if n_r else y

    if want > 0 and (len(f) <= DENSE_MAX or want >= len(f) - 1):
        mu, Y = _dense(Ks.toarray(), Mff.toarray() - MRf @ MRf.T, want, red, f)
    elif want > 0:
        mu, Y = _sparse(Ks.tocsc(), mt, want, red, f)
    else:
        mu, Y = np.zeros(0), np.zeros((len(f), 0))
    y = Y * d[:, None]
    w = 1.0 + red.f_dofs[f] / (1.0 + red.f_dofs.max())
    mu, y = canonical_clusters(mu, y, w)
    phi_s = np.zeros((n_f, len(mu)))
    phi_s[f] = y
    phi_el = phi_s - Rr @ (MR.T @ phi_s) if n_r else phi_s
    phi_f = np.hstack([Rr, phi_el])
    phi_g = np.asarray(red.G @ phi_f)
    scale = _orient(red, phi_g)
    phi_f, phi_g = phi_f * scale, phi_g * scale
    gm = np.einsum("ij,ij->j", phi_f, np.asarray(M @ phi_f))
    gk = np.concatenate([np.zeros(n_r), gm[n_r:] / mu])
    f_hz = np.sqrt(gk / gm) / (2 * np.pi)
    phi_b = basic_shapes(red, phi_g)
    rigid = np.arange(len(f_hz)) < n_r
    return NormalModes(f_hz=f_hz, rigid=rigid, gen_mass=gm, gen_stiffness=gk, phi_f=phi_f,
                       phi_g=phi_g, phi_basic=phi_b, n_rigid=n_r, log=log)


def determinate_support(Rr: np.ndarray, n_f: int) -> tuple[np.ndarray, np.ndarray]:
    """A statically determinate support of the rigid motions ``Rr`` (n_f x
    n_r): the f-set DOF held (one per rigid motion, the pivots of a QR of the
    motions, sorted) and the DOF left free (the rest, ascending)."""
    n_r = Rr.shape[1]
    if n_r:
        _, _, piv = la.qr(Rr.T, mode="economic", pivoting=True)
        s = np.sort(piv[:n_r])
    else:
        s = np.zeros(0, int)
    return s, np.setdiff1d(np.arange(n_f), s)


def basic_shapes(red, phi_g: np.ndarray) -> np.ndarray:
    """Mode shapes on the g-set (CD frames, columns) in the basic frame,
    ``(n_grids, 6, n_modes)``: translations and rotations each turned by the
    grid's CD frame."""
    P = phi_g.reshape(len(red.grid_ids), 6, -1)
    lam = red.cd_frames
    return np.concatenate([np.einsum("nij,njk->nik", lam, P[:, :3]),
                           np.einsum("nij,njk->nik", lam, P[:, 3:])], axis=1)


def _singular(red, f, dof):
    return NastranInputError([(f"{red.label(int(red.f_dofs[f[dof]]))}: singular stiffness "
                               "after the constraints (a mechanism, or a part not connected)")],
                             "Nastran deck")


def _dense(Ks, Mt, k, red, f):
    m = Ks.shape[0]
    U, info = la.lapack.dpotrf(Ks, lower=0, clean=1)
    if info > 0:
        raise _singular(red, f, info - 1)
    rcond, _ = la.lapack.dpocon(U, float(np.abs(Ks).sum(axis=0).max()))
    if not rcond >= RCOND_MIN:
        z = la.cho_solve((U, False), np.ones(m))
        raise _singular(red, f, int(np.argmax(np.abs(z))))
    mu, Z = flexibility_eigenpairs(U, Mt, k)
    y = la.solve_triangular(U, Z)
    return mu[:k], y[:, :k]


def _sparse(Ks, mt, k, red, f):
    m = Ks.shape[0]
    try:
        lu = spla.splu(Ks, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                       options={"SymmetricMode": True})
    except RuntimeError:
        raise _singular(red, f, 0) from None
    ud = np.abs(lu.U.diagonal())
    if not ud.min() > 1e-15 * ud.max():
        j = int(lu.perm_c[int(np.argmin(ud))])
        raise _singular(red, f, j)
    A = spla.LinearOperator((m, m), matvec=mt, dtype=float)
    Kinv = spla.LinearOperator((m, m), matvec=lu.solve, dtype=float)
    kk = min(k + max(4, k // 5), m - 1)
    ncv = min(m, max(2 * kk + 1, 20))
    while True:
        try:
            mu, Z = spla.eigsh(A, k=kk, M=Ks, Minv=Kinv, which="LA", v0=np.ones(m), tol=0.0,
                               ncv=ncv)
            break
        except spla.ArpackError:
            # ARPACK's "no shifts could be applied": a larger Krylov space (deterministic)
            if ncv >= m:
                raise
            ncv = min(m, 2 * ncv)
    order = np.argsort(-mu)
    mu, Z = mu[order], Z[:, order]
    # K-orthonormal vectors (the metric of the problem)
    nrm = np.sqrt(np.einsum("ij,ij->j", Z, Ks @ Z))
    return mu[:k], Z[:, :k] / nrm[:k]
