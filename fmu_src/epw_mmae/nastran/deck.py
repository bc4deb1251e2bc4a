"""Read a Nastran bulk-data deck (pyNastran) and assemble K and M as Nastran does.

DOF sets as in Nastran: the g-set (six DOF per GRID in its displacement
frame CD), the m-set (DOF made dependent by the rigid elements, eliminated
exactly: ``u_g = G u_n``, chains resolved in order), the s-set (SPC/SPC1 of
the case control's ``SPC = n``, or of the only set in the deck) and the
f-set that is left.  Elements are assembled in the basic frame and turned
into the grids' CD frames by the block-diagonal ``Lambda``.

Element formulations (the element frame x from end A to end B after the
offsets, y in the plane of x and the orientation vector v or ``G0 - GA``,
z = x × y; offsets in the grids' CD frames, OFFT ``GGG``):

* CBAR/PBAR(L), CBEAM/PBEAM (constant section): EA, GJ, E I1 (plane 1,
  deflection along y), E I2 (plane 2) with the shear flexibility of K1/K2
  (PBEAM default 1.0; PBAR blank or 0: rigid in shear); pin flags PA/PB by
  static condensation of the released end DOF (element frame); mass
  (RHO A + NSM) lumped half at each end (translations; a CBEAM also its
  torsional inertia (RHO (I1 + I2) + NSI) L / 2 about the axis) by default, with
  ``PARAM COUPMASS > 0`` the consistent (Hermite) matrix of
  :func:`epw_mmae.structure.fe.beam_element` with the torsional inertia
  RHO (I1 + I2) (+ NSI for PBEAM).
  The lumped default and the coupled torsional inertia are MSC Nastran's
  conventions as read here (``COUPMASS`` default -1); other Nastran flavours
  differ (NX/Autodesk: ``AUTO``, rotary terms in the diagonal mass), so a
  deck from them states ``PARAM COUPMASS`` explicitly.
* CROD/PROD: EA and GJ; mass lumped (coupled: consistent linear).
* CONM2: mass at the offset X (in CID; CID = -1: X the basic position of the
  centre of mass), inertia tensor in CID about the centre of mass; CONM1: the
  6x6 matrix in CID.
* CELAS1/PELAS, CELAS2: between grid components (CD frames) or to ground.
* CBUSH/PBUSH: K1..K6 in the element frame (CID, or GA->GB with v/G0) at
  the spring point S along GA-GB, rigid arms to the grids.
* RBE2, RBAR, RBE3 (no UM): exact linear MPC rows; PARAM WTMASS scales every
  mass.
* DMIG matrices selected by the case control's K2GG / M2GG are added to K, M.
"""

from __future__ import annotations

import contextlib
import math
import sys
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from ..structure.fe import BeamSection, beam_element, rigid_transport
from . import NastranInputError

__all__ = ["NOT_USED", "SUPPORTED", "Reduced", "read_deck"]

#: cards that change K, M or the constraints and are supported
SUPPORTED = frozenset((
    "GRID", "CORD2R", "CORD2C", "CORD1R", "CBAR", "PBAR", "PBARL", "CBEAM", "PBEAM",
    "CROD", "PROD", "CONM2", "CONM1", "CELAS1", "CELAS2", "PELAS", "CBUSH", "PBUSH",
    "RBE2", "RBAR", "RBE3", "SPC", "SPC1", "SPCADD", "MAT1", "DMIG"))
#: cards that carry no structure: read, listed once as "read, not used"
NOT_USED = frozenset((
    "SET1", "SET2", "CAERO1", "CAERO2", "CAERO3", "CAERO4", "CAERO5", "PAERO1", "PAERO2",
    "PAERO3", "PAERO4", "PAERO5", "SPLINE1", "SPLINE2", "SPLINE3", "SPLINE4", "SPLINE5",
    "SPLINE6", "SPLINE7", "AERO", "AEROS", "MKAERO1", "MKAERO2", "FLFACT", "FLUTTER",
    "TABDMP1", "GUST", "EIGRL", "EIGR", "PARAM", "ENDDATA", "TABLED1", "TABLED2", "TSTEP",
    "FREQ", "FREQ1", "MONPNT1", "AESTAT", "AESURF", "TRIM", "LOAD", "FORCE", "MOMENT",
    "GRAV", "DLOAD", "RLOAD1", "RLOAD2", "TLOAD1", "TLOAD2", "DAREA", "EIGC", "CORD2S"))

_PBAR_RIGID_SHEAR = 1.0e8     # pyNastran's value for a blank PBAR K1/K2 (infinite)


@dataclass
class Reduced:
    """The deck assembled and reduced.

    Attributes
    ----------
    grid_ids : ndarray (n_g,) of int
    xyz : ndarray (n_g, 3)
        Grid positions in the basic frame.
    cd_frames : ndarray (n_g, 3, 3)
        Columns: the axes of each grid's displacement frame at the grid (basic).
    K_gg, M_gg : scipy.sparse.csr_matrix (6 n_g, 6 n_g)
        g-set stiffness and mass (WTMASS applied).
    G : scipy.sparse.csr_matrix (6 n_g, n_f)
        ``u_g = G u_f``: the MPCs eliminated, the SPC'd and the auto-SPC'd
        DOF removed.
    f_dofs : ndarray (n_f,) of int
        The g-set DOF (``6 i + c``) of each f-set DOF.
    K, M : scipy.sparse.csr_matrix (n_f, n_f)
    spc_dofs, auto_spc_dofs : ndarray of int (g-set)
    ground_restraint : scipy.sparse.csr_matrix (n_r, 6 n_g)
        The motions the springs and bushes to ground restrain, one row per
        restrained component (g-set DOF): a rigid motion that moves one is
        not free, whatever the spring's stiffness (a tyre of 2.5e7 N/m in a
        model whose stiffest element is 1e15 still holds the aircraft up).
    inert_spc_dofs : ndarray of int (g-set)
        The SPC'd DOF no element stiffness and no rigid element reaches (a
        zero row of ``K_gg``, in no MPC row): they restrain nothing, so the
        rigid motions of the rest are not held by them (a landing gear's
        unsprung grid held in x: the airframe still surges freely).
    grounded : bool
        A spring or bush ties a DOF to ground (rigid motions are checked).
    n_modes : int or None
        EIGRL ND (or EIGR ND) of the case control's METHOD.
    f_range : (float or None, float or None)
        EIGRL V1, V2 [Hz].
    wtmass : float
    not_used : list of str
        The card types read, not used (sorted).
    log : list of str
    mass_pieces : tuple or None
        ``(rows, cols, vals, piece)``: the g-set mass in the basic frame by
        the card it comes from (see :func:`_pieces`).
    stiff_pieces : tuple or None
        ``(rows, cols, vals, piece, labels)``: the stiffness the same way, and
        the pieces' labels (of both).
    """

    grid_ids: np.ndarray
    xyz: np.ndarray
    cd_frames: np.ndarray
    K_gg: sp.csr_matrix
    M_gg: sp.csr_matrix
    G: sp.csr_matrix
    f_dofs: np.ndarray
    K: sp.csr_matrix
    M: sp.csr_matrix
    spc_dofs: np.ndarray
    auto_spc_dofs: np.ndarray
    grounded: bool
    n_modes: int | None
    f_range: tuple
    wtmass: float
    not_used: list = field(default_factory=list)
    log: list = field(default_factory=list)
    mass_pieces: tuple | None = None
    stiff_pieces: tuple | None = None
    inert_spc_dofs: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    ground_restraint: sp.csr_matrix | None = None

    def label(self, gdof: int) -> str:
        return f"GRID {int(self.grid_ids[gdof // 6])} component {gdof % 6 + 1}"


def _comps(c) -> list[int]:
    """Nastran component digits ('123456', 123, None) -> 0-based list."""
    if c is None or c == "" or c == 0:
        return []
    return sorted({int(ch) - 1 for ch in str(c) if ch in "123456"})


def _skew(c):
    return np.array([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]])


def _blk(L):
    B = np.zeros((6, 6))
    B[:3, :3] = L
    B[3:, 3:] = L
    return B


def _frame_at(coord, p_basic) -> np.ndarray:
    """Columns: the axes of a coordinate system at a point (basic)."""
    beta = np.asarray(coord.beta(), float)       # rows: the i, j, k axes
    if coord.type in ("CORD2R", "CORD1R") or coord.cid == 0:
        return beta.T
    if coord.type in ("CORD2C", "CORD1C"):
        loc = beta @ (np.asarray(p_basic, float) - np.asarray(coord.origin, float))
        th = math.atan2(loc[1], loc[0])
        c, s = math.cos(th), math.sin(th)
        return beta.T @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    raise NastranInputError([(f"{coord.type} {coord.cid}: not supported as a displacement "
                              "frame (allowed: CORD2R, CORD2C, CORD1R)")], "Nastran deck")


def _local_beam_K(L, EA, GJ, EI1, EI2, phi1, phi2):
    """12x12 stiffness in the element frame (u, v, w, tx, ty, tz per end),
    Timoshenko bending with the shear parameters ``phi = 12 EI / (k A G L^2)``."""
    K = np.zeros((12, 12))
    a = EA / L
    K[np.ix_([0, 6], [0, 6])] = a * np.array([[1, -1], [-1, 1]])
    t = GJ / L
    K[np.ix_([3, 9], [3, 9])] = t * np.array([[1, -1], [-1, 1]])
    for EI, ph, idx, s in ((EI1, phi1, [1, 5, 7, 11], 1.0), (EI2, phi2, [2, 4, 8, 10], -1.0)):
        c = EI / ((1.0 + ph) * L ** 3)
        k = c * np.array([
            [12, s * 6 * L, -12, s * 6 * L],
            [s * 6 * L, (4 + ph) * L * L, -s * 6 * L, (2 - ph) * L * L],
            [-12, -s * 6 * L, 12, -s * 6 * L],
            [s * 6 * L, (2 - ph) * L * L, -s * 6 * L, (4 + ph) * L * L]])
        K[np.ix_(idx, idx)] = k
    return K


def _condense(K, released):
    """Static condensation of the released DOF (their rows and columns zero)."""
    if not released:
        return K
    r = np.array(sorted(released))
    c = np.setdiff1d(np.arange(K.shape[0]), r)
    Krr = K[np.ix_(r, r)]
    Kc = K.copy()
    Kred = K[np.ix_(c, c)] - K[np.ix_(c, r)] @ np.linalg.pinv(Krr) @ K[np.ix_(r, c)]
    Kc[:, :] = 0.0
    Kc[np.ix_(c, c)] = Kred
    return Kc


class _Assembler:
    def __init__(self, model, problems):
        self.model = model
        self.problems = problems
        self.nids = np.array(sorted(model.nodes), dtype=int)
        self.index = {int(n): i for i, n in enumerate(self.nids)}
        n = len(self.nids)
        self.xyz = np.zeros((n, 3))
        self.lam = np.zeros((n, 3, 3))
        for i, nid in enumerate(self.nids):
            g = model.nodes[int(nid)]
            self.xyz[i] = g.get_position()
        for i, nid in enumerate(self.nids):
            g = model.nodes[int(nid)]
            try:
                self.lam[i] = _frame_at(model.coords[int(g.cd)], self.xyz[i])
            except NastranInputError as exc:
                problems.extend(f"GRID {nid} field CD: {p}" for p in exc.problems)
                self.lam[i] = np.eye(3)
        N = 6 * n
        self.N = N
        self.kb = ([], [], [])   # basic frame triplets
        self.mb = ([], [], [])
        self.kg = ([], [], [])   # g-set triplets
        self.mg = ([], [], [])
        self.used = np.zeros(n, bool)
        self.grounded = False
        #: the motions a spring or bush to ground restrains: (grid index, rows
        #: acting on the grid's six g-set DOF)
        self.ground_rows: list[tuple[int, np.ndarray]] = []
        #: the card each mass chunk comes from (``CBAR 12``, ``CONM2 95``, ``DMIG MCORR``)
        self.tag = ""
        self.mb_tags: list[str] = []
        self.mg_tags: list[str] = []
        self.kb_tags: list[str] = []
        self.kg_tags: list[str] = []

    def idx(self, nid, what) -> int:
        try:
            i = self.index[int(nid)]
        except (KeyError, TypeError):
            self.problems.append(f"{what}: GRID {nid} is not in the deck")
            return -1
        self.used[i] = True
        return i

    @staticmethod
    def _add(trip, dofs, A):
        dofs = np.asarray(dofs)
        I, J = np.meshgrid(dofs, dofs, indexing="ij")
        A = np.asarray(A, float)
        nz = A != 0.0
        trip[0].append(I[nz])
        trip[1].append(J[nz])
        trip[2].append(A[nz])

    def add_basic(self, which, nodes, A):
        dofs = np.concatenate([np.arange(6 * i, 6 * i + 6) for i in nodes])
        self._add(self.kb if which == "K" else self.mb, dofs, A)
        (self.kb_tags if which == "K" else self.mb_tags).append(self.tag)

    def add_g(self, which, dofs, A):
        self._add(self.kg if which == "K" else self.mg, dofs, A)
        (self.kg_tags if which == "K" else self.mg_tags).append(self.tag)

    def csr(self, trip):
        if not trip[0]:
            return sp.csr_matrix((self.N, self.N))
        return sp.csr_matrix((np.concatenate(trip[2]), (np.concatenate(trip[0]),
                                                       np.concatenate(trip[1]))),
                             shape=(self.N, self.N))

    def lam_g(self):
        """Block-diagonal Lambda: u_basic = Lambda u_g."""
        n = len(self.nids)
        blocks = np.zeros((2 * n, 3, 3))
        blocks[0::2] = self.lam
        blocks[1::2] = self.lam
        return sp.block_diag(list(blocks), format="csr")


def _mat1(prop, what, problems):
    mat = prop.mid_ref
    if mat is None or mat.type != "MAT1":
        problems.append(f"{what} field MID: material {prop.mid} is not a MAT1")
        return None
    return mat


def _bar_section(elem, prop, problems):
    """(EA, GJ, EI1, EI2, kAG1, kAG2, m_per_L, torsional inertia per L) or None."""
    what = f"{prop.type} {prop.pid}"
    mat = _mat1(prop, what, problems)
    if mat is None:
        return None
    E, G, rho = float(mat.e), float(mat.g), float(mat.rho or 0.0)
    if prop.type == "PBEAM":
        for attr in ("A", "i1", "i2", "i12", "j", "nsm"):
            v = np.asarray(getattr(prop, attr), float)
            if not np.allclose(v, v[0], rtol=0, atol=0):
                problems.append(f"{what} field {attr.upper()}: a tapered PBEAM is not "
                                "supported (allowed: a constant section)")
                return None
        for attr in ("cwa", "cwb", "m1a", "m2a", "m1b", "m2b", "n1a", "n2a", "n1b", "n2b"):
            v = getattr(prop, attr, 0.0)
            if v not in (None, 0.0):
                problems.append(f"{what} field {attr.upper()}: {v} is not supported "
                                "(allowed: 0 or blank)")
                return None
        A, I1, I2, I12, J, nsm = (float(np.asarray(getattr(prop, a))[0])
                                  for a in ("A", "i1", "i2", "i12", "j", "nsm"))
        k1, k2 = float(prop.k1 or 0.0), float(prop.k2 or 0.0)
        nsi = float(prop.nsia or 0.0)
    elif prop.type == "PBAR":
        A, I1, I2, I12, J, nsm = (float(getattr(prop, a) or 0.0)
                                  for a in ("A", "i1", "i2", "i12", "j", "nsm"))
        k1, k2 = (0.0 if (k is None or k >= _PBAR_RIGID_SHEAR) else float(k)
                  for k in (prop.k1, prop.k2))
        nsi = 0.0
    else:   # PBARL
        try:
            A, I1, I2, I12, J = (float(f()) for f in (prop.Area, prop.I11, prop.I22,
                                                       prop.I12, prop.J))
        except Exception as exc:  # noqa: BLE001 - pyNastran's section library
            problems.append(f"{what} field TYPE: section {prop.beam_type} is not supported "
                            f"({exc})")
            return None
        nsm = float(prop.nsm or 0.0)
        k1 = k2 = 0.0
        nsi = 0.0
    if I12 != 0.0:
        problems.append(f"{what} field I12: {I12} is not supported (allowed: 0, principal axes)")
        return None
    kag1 = k1 * A * G if k1 > 0 else math.inf
    kag2 = k2 * A * G if k2 > 0 else math.inf
    return E * A, G * J, E * I1, E * I2, kag1, kag2, rho * A + nsm, rho * (I1 + I2) + nsi


def _add_bar(asm: _Assembler, elem, coupled: bool):
    problems = asm.problems
    what = f"{elem.type} {elem.eid}"
    ga, gb = elem.node_ids[:2]
    ia, ib = asm.idx(ga, what + " field GA"), asm.idx(gb, what + " field GB")
    if ia < 0 or ib < 0:
        return
    offt = getattr(elem, "offt", "GGG") or "GGG"
    if offt != "GGG":
        problems.append(f"{what} field OFFT: {offt} is not supported (allowed: GGG)")
        return
    if getattr(elem, "bit", None) not in (None, 0.0) and elem.type == "CBEAM" \
            and (elem.sa or elem.sb):
        problems.append(f"{what} fields SA/SB: warping scalar points are not supported")
        return
    sec = _bar_section(elem, elem.pid_ref, problems)
    if sec is None:
        return
    EA, GJ, EI1, EI2, kag1, kag2, m, jt = sec
    la_, lb_ = asm.lam[ia], asm.lam[ib]
    wa = la_ @ np.asarray(elem.wa if elem.wa is not None else np.zeros(3), float)
    wb = lb_ @ np.asarray(elem.wb if elem.wb is not None else np.zeros(3), float)
    pa, pb = asm.xyz[ia] + wa, asm.xyz[ib] + wb
    if elem.g0 not in (None, 0):
        i0 = asm.idx(elem.g0, what + " field G0")
        if i0 < 0:
            return
        v = asm.xyz[i0] - asm.xyz[ia]
    elif elem.x is None:
        problems.append(f"{what} fields X1-X3/G0: no orientation vector")
        return
    else:
        v = la_ @ np.asarray(elem.x, float)
    d = pb - pa
    L = float(np.linalg.norm(d))
    if L == 0.0:
        problems.append(f"{what} fields GA/GB: the element has zero length")
        return
    e1 = d / L
    e2 = v - np.dot(v, e1) * e1
    if np.linalg.norm(e2) <= 1e-8 * np.linalg.norm(v):
        problems.append(f"{what} field X/G0: the orientation vector is parallel to the axis")
        return
    e2 /= np.linalg.norm(e2)
    e3 = np.cross(e1, e2)
    R = np.vstack([e1, e2, e3])
    phi1 = 0.0 if math.isinf(kag1) else 12.0 * EI1 / (kag1 * L * L)
    phi2 = 0.0 if math.isinf(kag2) else 12.0 * EI2 / (kag2 * L * L)
    Kl = _local_beam_K(L, EA, GJ, EI1, EI2, phi1, phi2)
    released = set(_comps(elem.pa)) | {6 + c for c in _comps(elem.pb)}
    Kl = _condense(Kl, released)
    T = np.kron(np.eye(4), R)
    Kb = T.T @ Kl @ T
    if coupled:
        s = BeamSection(EA=EA, EI_2=EI1, EI_3=EI2, GJ=GJ, m=m, J1=jt)
        _, Mb, _ = beam_element(pa, pb, e2, s, s)
    else:
        Mb = np.zeros((12, 12))
        h = 0.5 * m * L
        Mb[[0, 1, 2, 6, 7, 8], [0, 1, 2, 6, 7, 8]] = h
        if elem.type == "CBEAM":
            # the CBEAM's lumped mass holds its torsional inertia, half at each
            # end about the axis (a CBAR's does not): Simcenter Nastran 2019.2's
            # run of pyNastran's models/beam_modes gives all 10 modes to 8e-7
            # with it, its torsion mode 19 % off without
            Jx = 0.5 * jt * L * np.outer(e1, e1)
            Mb[3:6, 3:6] += Jx
            Mb[9:12, 9:12] += Jx
    S = np.zeros((12, 12))
    S[:6, :6] = rigid_transport(asm.xyz[ia], pa)
    S[6:, 6:] = rigid_transport(asm.xyz[ib], pb)
    asm.add_basic("K", [ia, ib], S.T @ Kb @ S)
    asm.add_basic("M", [ia, ib], S.T @ Mb @ S)


def _add_rod(asm, elem, coupled):
    what = f"{elem.type} {elem.eid}"
    ga, gb = elem.node_ids[:2]
    ia, ib = asm.idx(ga, what + " field G1"), asm.idx(gb, what + " field G2")
    prop = elem.pid_ref
    mat = _mat1(prop, f"PROD {prop.pid}", asm.problems)
    if ia < 0 or ib < 0 or mat is None:
        return
    d = asm.xyz[ib] - asm.xyz[ia]
    L = float(np.linalg.norm(d))
    e = d / L
    EA, GJ = float(mat.e) * float(prop.A), float(mat.g) * float(prop.j or 0.0)
    K = np.zeros((12, 12))
    for off, k in ((0, EA / L), (3, GJ / L)):
        P = np.outer(e, e) * k
        K[off:off + 3, off:off + 3] += P
        K[6 + off:9 + off, 6 + off:9 + off] += P
        K[off:off + 3, 6 + off:9 + off] -= P
        K[6 + off:9 + off, off:off + 3] -= P
    m = (float(mat.rho or 0.0) * float(prop.A) + float(prop.nsm or 0.0)) * L
    M = np.zeros((12, 12))
    I3 = np.eye(3)
    if coupled:
        M[:3, :3] = M[6:9, 6:9] = m / 3 * I3
        M[:3, 6:9] = M[6:9, :3] = m / 6 * I3
    else:
        M[:3, :3] = M[6:9, 6:9] = m / 2 * I3
    asm.add_basic("K", [ia, ib], K)
    asm.add_basic("M", [ia, ib], M)


def _cid_frame(asm, cid, p):
    return _frame_at(asm.model.coords[int(cid)], p)


def _add_conm2(asm, elem):
    what = f"CONM2 {elem.eid}"
    i = asm.idx(elem.nid, what + " field G")
    if i < 0:
        return
    cid = int(elem.cid)
    X = np.asarray(elem.X, float)
    if cid == -1:
        cg, lam = X, np.eye(3)
    else:
        lam = _cid_frame(asm, cid, asm.xyz[i])
        cg = asm.xyz[i] + lam @ X
    I11, I21, I22, I31, I32, I33 = (float(v) for v in elem.I)
    Ic = np.array([[I11, -I21, -I31], [-I21, I22, -I32], [-I31, -I32, I33]])
    Mc = np.zeros((6, 6))
    Mc[:3, :3] = float(elem.mass) * np.eye(3)
    Mc[3:, 3:] = lam @ Ic @ lam.T
    S = rigid_transport(asm.xyz[i], cg)
    asm.add_basic("M", [i], S.T @ Mc @ S)


def _add_conm1(asm, elem):
    i = asm.idx(elem.nid, f"CONM1 {elem.eid} field G")
    if i < 0:
        return
    lam = _blk(_cid_frame(asm, elem.cid, asm.xyz[i]))
    Mm = np.asarray(elem.mass_matrix, float)
    Mm = np.tril(Mm) + np.tril(Mm, -1).T
    asm.add_basic("M", [i], lam @ Mm @ lam.T)


def _add_celas(asm, elem):
    what = f"{elem.type} {elem.eid}"
    k = float(elem.K())
    ends = []
    for nid, c, fld in ((elem.nodes[0], elem.c1, "G1"), (elem.nodes[1], elem.c2, "G2")):
        if nid in (None, 0):
            continue
        i = asm.idx(nid, f"{what} field {fld}")
        cc = _comps(c)
        if i < 0 or len(cc) != 1:
            if i >= 0:
                asm.problems.append(f"{what} field {fld.replace('G', 'C')}: one component "
                                    "1..6 needed")
            return
        ends.append(6 * i + cc[0])
    if len(ends) == 2:
        asm.add_g("K", ends, k * np.array([[1.0, -1.0], [-1.0, 1.0]]))
    elif len(ends) == 1:
        asm.add_g("K", ends, [[k]])
        asm.grounded = True
        if k != 0.0:
            row = np.zeros((1, 6))
            row[0, ends[0] % 6] = 1.0
            asm.ground_rows.append((ends[0] // 6, row))


def _add_cbush(asm, elem):
    what = f"CBUSH {elem.eid}"
    prop = elem.pid_ref
    kk = np.zeros(6)
    for var, vals in zip(prop.vars, [prop.Ki, prop.Bi, prop.GEi, getattr(prop, "Mi", [])]):
        if var == "K":
            kk[:len(vals)] = [float(v or 0.0) for v in vals]
    ga, gb = elem.nodes[0], elem.nodes[1] if len(elem.nodes) > 1 else None
    ia = asm.idx(ga, what + " field GA")
    ib = asm.idx(gb, what + " field GB") if gb not in (None, 0) else None
    if ia < 0 or (ib is not None and ib < 0):
        return
    pa = asm.xyz[ia]
    pb = asm.xyz[ib] if ib is not None else pa
    if elem.cid is not None and int(elem.cid) >= 0:
        lam = _cid_frame(asm, elem.cid, pa)
    else:
        d = pb - pa
        L = float(np.linalg.norm(d))
        if L == 0.0:
            asm.problems.append(f"{what} field CID: coincident grids need a CID")
            return
        e1 = d / L
        v = (asm.xyz[asm.idx(elem.g0, what + " field G0")] - pa) if elem.g0 not in (None, 0) \
            else asm.lam[ia] @ np.asarray(elem.x, float)
        e2 = v - np.dot(v, e1) * e1
        e2 /= np.linalg.norm(e2)
        lam = np.column_stack([e1, e2, np.cross(e1, e2)])
    s = 0.5 if elem.s is None else float(elem.s)
    p = pa + s * (pb - pa)
    Kl = _blk(lam) @ np.diag(kk) @ _blk(lam).T   # basic, at the spring point
    if ib is None:
        SA = rigid_transport(pa, p)
        asm.add_basic("K", [ia], SA.T @ Kl @ SA)
        asm.grounded = True
        # the bush's stiff components, on the grid's g-set DOF (its CD frame)
        D = (_blk(lam).T @ SA @ _blk(asm.lam[ia]))[kk != 0.0]
        if len(D):
            asm.ground_rows.append((ia, D))
        return
    Sab = np.hstack([-rigid_transport(pa, p), rigid_transport(pb, p)])
    asm.add_basic("K", [ia, ib], Sab.T @ Kl @ Sab)


def _rigid_rows(asm, elem, dep: dict, problems):
    """The MPC rows of a rigid element: dep[g-set dof] = (row dict, source)."""
    what = f"{elem.type} {elem.eid}"
    lam6 = lambda i: _blk(asm.lam[i])

    def put(d, row):
        if d in dep:
            problems.append(f"{what}: {_label(asm, d)} is already dependent in {dep[d][1]} "
                            "(a DOF may be in the m-set once)")
            return
        dep[d] = (row, what)

    if elem.type == "RBE2":
        im = asm.idx(elem.gn, what + " field GN")
        if im < 0:
            return
        for s in elem.Gmi_node_ids:
            i = asm.idx(s, what + " field GM")
            if i < 0:
                continue
            E = lam6(i).T @ rigid_transport(asm.xyz[im], asm.xyz[i]) @ lam6(im)
            for c in _comps(elem.cm):
                put(6 * i + c, {6 * im + k: E[c, k] for k in range(6) if E[c, k] != 0.0})
    elif elem.type == "RBAR":
        ia, ib = asm.idx(elem.ga, what + " field GA"), asm.idx(elem.gb, what + " field GB")
        if ia < 0 or ib < 0:
            return
        S = rigid_transport(asm.xyz[ia], asm.xyz[ib])
        Gm = np.hstack([-S @ lam6(ia), lam6(ib)])
        n = _comps(elem.cna) + [6 + c for c in _comps(elem.cnb)]
        m = _comps(elem.cma) + [6 + c for c in _comps(elem.cmb)]
        if not m:
            m = [j for j in range(12) if j not in n]
        if len(n) != 6 or len(m) != 6 or set(n) & set(m):
            problems.append(f"{what} fields CNA/CNB/CMA/CMB: six independent and six "
                            "dependent components needed")
            return
        Gmm = Gm[:, m]
        if abs(np.linalg.det(Gmm)) < 1e-12:
            problems.append(f"{what} fields CMA/CMB: the dependent components cannot be "
                            "solved for (not a statically determinate set)")
            return
        A = -np.linalg.solve(Gmm, Gm[:, n])
        g = lambda j: 6 * (ia if j < 6 else ib) + j % 6
        for r, j in enumerate(m):
            put(g(j), {g(k): A[r, q] for q, k in enumerate(n) if A[r, q] != 0.0})
    elif elem.type == "RBE3":
        if elem.Gmi:
            problems.append(f"{what} field UM: an alternate dependent set is not supported")
            return
        ir = asm.idx(elem.refgrid, what + " field REFGRID")
        if ir < 0:
            return
        rows, w, cols = [], [], []
        ind = []
        for wt, comp, gij in zip(elem.weights, elem.comps, elem.Gijs):
            for g in gij:
                i = asm.idx(g, what + " field G")
                if i >= 0:
                    ind.append((i, float(wt), _comps(comp)))
        if not ind:
            problems.append(f"{what}: no independent grids")
            return
        Lc = np.mean([np.linalg.norm(asm.xyz[i] - asm.xyz[ir]) for i, _, _ in ind]) or 1.0
        for i, wt, cc in ind:
            E = lam6(i).T @ rigid_transport(asm.xyz[ir], asm.xyz[i]) @ lam6(ir)
            for c in cc:
                rows.append(E[c])
                w.append(wt if c < 3 else wt * Lc * Lc)
                cols.append(6 * i + c)
        X, W = np.array(rows), np.array(w)
        XtWX = X.T @ (W[:, None] * X)
        if np.linalg.matrix_rank(XtWX) < 6:
            problems.append(f"{what}: the independent grids and components do not fix the "
                            "reference grid's six motions")
            return
        A = np.linalg.solve(XtWX, X.T * W[None, :])
        for c in _comps(elem.refc):
            put(6 * ir + c, {cols[q]: A[c, q] for q in range(len(cols)) if A[c, q] != 0.0})
        # the Nastran RBE3's row sums use the same weights: rigid motions carried exactly


def _label(asm, d):
    return f"GRID {int(asm.nids[d // 6])} component {d % 6 + 1}"


def _resolve(dep: dict, problems) -> dict:
    """Each dependent DOF in independent DOF only (chains resolved in order)."""
    out: dict[int, dict] = {}
    state: dict[int, int] = {}
    old = sys.getrecursionlimit()
    sys.setrecursionlimit(max(old, 10 * len(dep) + 1000))

    def expand(d):
        if d in out:
            return out[d]
        if state.get(d) == 1:
            raise RecursionError(d)
        state[d] = 1
        row: dict[int, float] = defaultdict(float)
        for j, a in dep[d][0].items():
            if j in dep:
                for k, b in expand(j).items():
                    row[k] += a * b
            else:
                row[j] += a
        out[d] = dict(row)
        state[d] = 2
        return out[d]

    try:
        for d in sorted(dep):
            try:
                expand(d)
            except RecursionError:
                problems.append(f"{dep[d][1]}: the rigid elements form a closed loop of "
                                "dependent DOF")
                return {}
    finally:
        sys.setrecursionlimit(old)
    return out


def _case_value(model, key):
    cc = model.case_control_deck
    if cc is None:
        return None
    for sc_id in sorted(cc.subcases):
        try:
            return cc.subcases[sc_id].get_parameter(key)[0]
        except KeyError:
            continue
    return None


def _ids_of(model, ctype):
    ids = []
    for attr in ("elements", "masses", "rigid_elements", "properties", "materials", "coords",
                 "nodes", "mpcs", "spoints", "dmig", "dmi", "dmij", "dmik"):
        d = getattr(model, attr, None)
        if not isinstance(d, dict):
            continue
        for k, v in d.items():
            vals = v if isinstance(v, list) else [v]
            if any(getattr(x, "type", None) == ctype for x in vals):
                ids.append(k)
    for card in getattr(model, "reject_cards", []):
        try:
            if str(card[0]).strip().upper().rstrip("*") == ctype:
                ids.append(card[1])
        except (IndexError, TypeError):
            pass
    return ids


def bdf_class():
    """pyNastran's BDF class, or an error saying how to install it."""
    try:
        from pyNastran.bdf.bdf import BDF
    except ImportError as exc:
        raise NastranInputError([(
            f"pyNastran is not installed ({exc}): the Nastran import and export run in their "
            "own environment, e.g. python3 -m venv .venv-nastran && .venv-nastran/bin/pip "
            "install -e '.[nastran,test]' (pyNastran 1.4.1 needs numpy<2, the fmu extra "
            "numpy>=2.1.3: never both)")], "the Nastran extra") from None
    return BDF


def read_bdf(path):
    """The pyNastran BDF object of a deck (INCLUDEs followed)."""
    BDF = bdf_class()

    path = Path(path)
    if not path.is_file():
        raise NastranInputError([f"{path}: no such file"], "Nastran deck")
    problems = _check_includes(path.resolve(), path.resolve().parent)
    if problems:
        raise NastranInputError(problems, f"Nastran deck '{path}'")
    model = BDF(debug=None)
    try:
        # pyNastran prints its INCLUDE search on stdout: to stderr (stdout is the JSON)
        with contextlib.redirect_stdout(sys.stderr):
            model.read_bdf(str(path), xref=True, punch=_is_punch(path), encoding="latin-1")
    except (FileNotFoundError, OSError) as exc:
        raise NastranInputError([f"INCLUDE: {exc}"], f"Nastran deck '{path}'") from exc
    except Exception as exc:
        raise NastranInputError([f"{type(exc).__name__}: {exc}"],
                                f"Nastran deck '{path}'") from exc
    return model


def _check_includes(path: Path, root: Path, seen=None) -> list[str]:
    """The INCLUDEs of a deck that name no file (recursively), checked before
    pyNastran reads it (which would leave a crash file in the working folder)."""
    seen = set() if seen is None else seen
    if path in seen:
        return []
    seen.add(path)
    problems = []
    with open(path, encoding="latin-1") as fh:
        lines = fh.read().splitlines()
    k = 0
    while k < len(lines):
        line, first = lines[k].split("$")[0], k + 1
        k += 1
        if line[:7].upper() != "INCLUDE":
            continue
        text = line[7:].strip()
        while text.count("'") == 1 and k < len(lines):     # a name continued
            text += lines[k].split("$")[0].strip()
            k += 1
        name = text.strip().strip("'").strip()
        cands = [Path(name)] if Path(name).is_absolute() else [root / name, path.parent / name]
        found = next((c for c in cands if c.is_file()), None)
        if found is None:
            problems.append(f"INCLUDE '{name}' ({path.name} line {first}): no such file "
                            f"(looked in {root})")
        else:
            problems += _check_includes(found.resolve(), root, seen)
    return problems


def _is_punch(path: Path) -> bool:
    """A deck without executive and case control (no BEGIN BULK line)."""
    with open(path, encoding="latin-1") as fh:
        for line in fh:
            u = line.strip().upper()
            if u.startswith("BEGIN") and "BULK" in u:
                return False
    return True


def read_deck(path, model=None) -> Reduced:
    """Read, assemble and reduce a deck (see the module docstring).

    Raises
    ------
    NastranInputError
        Unsupported cards (each type with its ids), a missing INCLUDE or
        grid, an unconnected grid, a mechanism, no mass; every problem once.
    """
    if model is None:
        model = read_bdf(path)
    src = f"Nastran deck '{path}'"
    problems: list[str] = []
    counts = dict(model.card_count)
    unsupported = sorted(t for t in counts if t not in SUPPORTED and t not in NOT_USED)
    for t in unsupported:
        ids = _ids_of(model, t)
        problems.append(f"{t}: not supported (changes K or M or the constraints; ids: "
                        f"{', '.join(str(i) for i in sorted(set(ids))[:20]) or '?'}"
                        f"{' ...' if len(set(ids)) > 20 else ''})")
    if problems:
        raise NastranInputError(problems, src)
    # listed once: the card types that carry no structure (EIGR/EIGRL give the mode count,
    # PARAM WTMASS and COUPMASS are read; other PARAMs by name)
    not_used = sorted(t for t in counts if t in NOT_USED
                      and t not in ("ENDDATA", "PARAM", "EIGRL", "EIGR"))
    not_used += [f"PARAM {k}" for k in sorted(model.params)
                 if k not in ("WTMASS", "COUPMASS", "CM2", "CK2")]
    if not model.nodes:
        raise NastranInputError(["GRID: the deck has no grids"], src)

    def param(name, default):
        p = model.params.get(name)
        return default if p is None else p.values[0]

    wtmass = float(param("WTMASS", 1.0))
    # the DMIG matrices of the case control: M2GG is not scaled by WTMASS but
    # by PARAM CM2, K2GG by PARAM CK2 (both default 1.0; the M2GG and K2GG
    # remarks of the Nastran Quick Reference Guide)
    dmig_scale = {"M2GG": float(param("CM2", 1.0)), "K2GG": float(param("CK2", 1.0))}
    coupled = float(param("COUPMASS", -1)) > 0
    asm = _Assembler(model, problems)
    for eid in sorted(model.elements):
        e = model.elements[eid]
        asm.tag = f"{e.type} {eid}"
        if e.type in ("CBAR", "CBEAM"):
            _add_bar(asm, e, coupled)
        elif e.type == "CROD":
            _add_rod(asm, e, coupled)
        elif e.type in ("CELAS1", "CELAS2"):
            _add_celas(asm, e)
        elif e.type == "CBUSH":
            _add_cbush(asm, e)
    for eid in sorted(model.masses):
        e = model.masses[eid]
        asm.tag = f"{e.type} {eid}"
        (_add_conm2 if e.type == "CONM2" else _add_conm1)(asm, e)
    dep: dict[int, tuple] = {}
    for eid in sorted(model.rigid_elements):
        _rigid_rows(asm, model.rigid_elements[eid], dep, problems)
    # DMIG K2GG / M2GG of the case control
    dmig_used = set()
    for key in ("K2GG", "M2GG"):
        sel = _case_value(model, key)
        if sel is None:
            continue
        if not isinstance(sel, list):       # pyNastran: [(scale, name), ...] or a name
            sel = [(1.0, sel)]
        trip = asm.kg if key == "K2GG" else asm.mg
        for scale, name in sel:
            name = str(name).strip().upper()
            if name not in model.dmig:
                problems.append(f"case control {key} = {name}: no DMIG {name} in the deck")
                continue
            dmig_used.add(name)
            d = model.dmig[name]
            if int(d.matrix_form) not in (1, 6) or d.is_complex:
                problems.append(f"DMIG {name} field IFO: {d.matrix_form} is not supported "
                                "(allowed: 1 square, 6 symmetric; real)")
                continue
            rows, cols, vals = [], [], []
            # pyNastran: GCj, GCi, Real per entry
            for (gj, cj), (gi, ci), v in zip(d.GCj, d.GCi, d.Real):
                i_, j_ = (asm.idx(gi, f"DMIG {name} field GI"),
                          asm.idx(gj, f"DMIG {name} field GJ"))
                if i_ < 0 or j_ < 0:
                    continue
                r, c = 6 * i_ + int(ci) - 1, 6 * j_ + int(cj) - 1
                rows.append(r)
                cols.append(c)
                vals.append(dmig_scale[key] * float(scale) * float(v))
                if int(d.matrix_form) == 6 and r != c:   # symmetric: one triangle given
                    rows.append(c)
                    cols.append(r)
                    vals.append(dmig_scale[key] * float(scale) * float(v))
            trip[0].append(np.array(rows, int))
            trip[1].append(np.array(cols, int))
            trip[2].append(np.array(vals))
            (asm.mg_tags if key == "M2GG" else asm.kg_tags).append(f"DMIG {name}")
    unused_dmig = sorted(set(model.dmig) - dmig_used)
    if unused_dmig:
        not_used.append(f"DMIG {', '.join(unused_dmig)} (not selected by K2GG/M2GG)")
    # SPCs of the case control's set
    spc_id = _case_value(model, "SPC")
    spc_sets = sorted(set(model.spcs) | set(model.spcadds))
    if spc_id is None and len(spc_sets) == 1:
        spc_id = spc_sets[0]
    elif spc_id is None and spc_sets:
        problems.append(f"SPC: the deck has the sets {spc_sets} and no case control "
                        "SPC = n selects one")
    spc = set()
    if spc_id is not None:
        spc_id = int(spc_id)
        if spc_id not in model.spcs and spc_id not in model.spcadds:
            problems.append(f"case control SPC = {spc_id}: no SPC, SPC1 or SPCADD {spc_id}")
        else:
            ids = [spc_id]
            if spc_id in model.spcadds:
                ids = [s for c in model.spcadds[spc_id] for s in c.sets]
            for sid in ids:
                for card in model.spcs.get(int(sid), []):
                    if card.type == "SPC1":
                        pairs = [(n, card.components) for n in card.node_ids]
                    else:
                        pairs = list(zip(card.node_ids, card.components))
                        if any(float(x or 0.0) != 0.0 for x in card.enforced):
                            problems.append(f"SPC {sid} field D: an enforced displacement is "
                                            "not a normal-modes constraint (allowed: 0)")
                    for n, c in pairs:
                        i = asm.idx(n, f"{card.type} {sid} field G")
                        if i >= 0:
                            spc.update(6 * i + k for k in _comps(c))
    for i in np.nonzero(~asm.used)[0]:
        problems.append(f"GRID {int(asm.nids[i])}: not connected to any element, mass or "
                        "rigid element")
    resolved = _resolve(dep, problems) if not problems else {}
    both = sorted(set(resolved) & spc)
    for d in both:
        problems.append(f"{dep[d][1]}: {_label(asm, d)} is dependent and also in the SPC set "
                        f"{spc_id}")
    if problems:
        raise NastranInputError(problems, src)

    lam_g = asm.lam_g()
    K_gg = (lam_g.T @ asm.csr(asm.kb) @ lam_g + asm.csr(asm.kg)).tocsr()
    # WTMASS scales the structural mass (elements, CONM1/CONM2), not M2GG
    M_gg = (lam_g.T @ asm.csr(asm.mb) @ lam_g * wtmass + asm.csr(asm.mg)).tocsr()
    K_gg = (0.5 * (K_gg + K_gg.T)).tocsr()
    M_gg = (0.5 * (M_gg + M_gg.T)).tocsr()
    N = asm.N
    indep = np.array([d for d in range(N) if d not in resolved and d not in spc], int)
    col = {int(d): j for j, d in enumerate(indep)}
    r_, c_, v_ = list(indep), list(range(len(indep))), [1.0] * len(indep)
    for d, row in resolved.items():
        for j, a in row.items():
            if j in col:
                r_.append(d)
                c_.append(col[j])
                v_.append(a)
    G = sp.csr_matrix((v_, (r_, c_)), shape=(N, len(indep)))
    K = (G.T @ K_gg @ G).tocsr()
    M = (G.T @ M_gg @ G).tocsr()
    # auto-SPC (as Nastran's AUTOSPC): f-set DOF with neither stiffness nor mass
    kabs = abs(K).sum(axis=1).A.ravel()
    mabs = abs(M).sum(axis=1).A.ravel()
    empty = (kabs == 0.0) & (mabs == 0.0)
    log = []
    if empty.any():
        log.append(f"auto-SPC: {int(empty.sum())} DOF with neither stiffness nor mass removed")
    keep = np.nonzero(~empty)[0]
    G = G[:, keep].tocsr()
    K = K[keep][:, keep].tocsr()
    M = M[keep][:, keep].tocsr()
    f_dofs = indep[keep]
    bad = np.nonzero(kabs[keep] == 0.0)[0]
    if bad.size:
        raise NastranInputError(
            [f"{_label(asm, int(f_dofs[b]))}: carries mass but no stiffness (a mechanism: "
             "singular stiffness after the constraints)" for b in bad[:20]], src)
    if M.nnz == 0 or not (mabs > 0).any():
        raise NastranInputError([("the model has no mass (MAT1 RHO, NSM, CONM1/CONM2 all "
                                  "zero or missing)")], src)
    method = _case_value(model, "METHOD")
    n_modes, f_range = None, (None, None)
    if method is not None:
        meth = model.methods.get(int(method))
        if meth is None:
            raise NastranInputError([f"case control METHOD = {method}: no EIGRL/EIGR {method}"],
                                    src)
        n_modes = getattr(meth, "nd", None)
        f_range = (getattr(meth, "v1", None), getattr(meth, "v2", None))
    elif len(model.methods) == 1:
        meth = next(iter(model.methods.values()))
        n_modes = getattr(meth, "nd", None)
        f_range = (getattr(meth, "v1", None), getattr(meth, "v2", None))
    spc_arr = np.array(sorted(spc), int)
    # SPC'd DOF that restrain nothing: no stiffness reaches them (an exactly
    # zero row of K_gg: no element touches the DOF) and no rigid element
    # names them (a structural fact, no tolerance)
    in_mpc = set(dep)
    for row, _src in dep.values():
        in_mpc.update(row)
    k_rows = np.asarray(abs(K_gg).sum(axis=1)).ravel()
    inert = np.array([d for d in spc_arr if k_rows[d] == 0.0 and d not in in_mpc], int)
    labels: list[str] = []          # the pieces' labels, of the mass and the stiffness
    return Reduced(grid_ids=asm.nids, xyz=asm.xyz, cd_frames=asm.lam, K_gg=K_gg, M_gg=M_gg,
                   G=G, f_dofs=f_dofs, K=K, M=M, spc_dofs=spc_arr,
                   auto_spc_dofs=indep[empty], grounded=asm.grounded,
                   n_modes=None if n_modes is None else int(n_modes), f_range=f_range,
                   wtmass=wtmass, not_used=not_used, log=log,
                   inert_spc_dofs=inert, ground_restraint=_ground_restraint(asm),
                   mass_pieces=_pieces(asm, lam_g, "M", wtmass, labels),
                   stiff_pieces=_pieces(asm, lam_g, "K", 1.0, labels) + (labels,))


def _ground_restraint(asm: _Assembler) -> sp.csr_matrix:
    """The rows of :attr:`Reduced.ground_restraint` (sparse, g-set columns)."""
    r_, c_, v_ = [], [], []
    n = 0
    for i, D in asm.ground_rows:
        rr, cc = np.nonzero(D)
        r_.extend((n + rr).tolist())
        c_.extend((6 * i + cc).tolist())
        v_.extend(D[rr, cc].tolist())
        n += len(D)
    return sp.csr_matrix((v_, (r_, c_)), shape=(n, asm.N))


def _pieces(asm: _Assembler, lam_g, which: str, scale: float, labels: list):
    """The g-set mass (``which = "M"``, WTMASS ``scale`` applied to the
    element and mass cards, not to the M2GG DMIGs, which carry CM2) or stiffness
    (``"K"``) in the basic frame as pieces: ``(rows, cols, vals, piece)``, the
    pieces indexing ``labels`` (shared by both, extended here).  A piece is an
    element or mass card (``CBAR 12``, ``CONM2 95``).  A DMIG whose entries
    couple each of its grids with every other (an element's matrix: the
    export's ``MC12`` on the two grids of CBAR 12) is one piece as well
    (``DMIG MC12``): a free body takes it only when wholly on its grids, as an
    element.  Any other DMIG (a sum over many elements) is split by the pair
    of grids each entry couples (``DMIG MCORR 12 13``), so that a free body
    takes the entries between its own grids, as Nastran's MONPNT1 sums its
    grids.  The pattern is the entries the card lists (a listed zero couples),
    never their values.  Each piece is written with both triangles, exactly
    symmetric."""
    index = {t: k for k, t in enumerate(labels)}

    def pid(tag: str) -> int:
        if tag not in index:
            index[tag] = len(labels)
            labels.append(tag)
        return index[tag]

    basic, btags, gset, gtags = ((asm.mb, asm.mb_tags, asm.mg, asm.mg_tags) if which == "M"
                                 else (asm.kb, asm.kb_tags, asm.kg, asm.kg_tags))
    R, C, V, P = [], [], [], []
    for I, J, A, tag in zip(*basic, btags):
        R.append(np.asarray(I, np.int64))
        C.append(np.asarray(J, np.int64))
        V.append(np.asarray(A, float) * scale)
        P.append(np.full(len(I), pid(tag), np.int64))
    N = asm.N
    for I, J, A, tag in zip(*gset, gtags):
        # u_basic = Lambda u_g: the basic-frame mass is Lambda M_g Lambda^T
        B = (lam_g @ sp.csr_matrix((np.asarray(A, float), (I, J)), shape=(N, N))
             @ lam_g.T).tocoo()
        R.append(B.row.astype(np.int64))
        C.append(B.col.astype(np.int64))
        V.append(B.data)        # DMIG: CM2/CK2 applied when read, never WTMASS
        # the grids the card's own entries couple (Lambda is block diagonal by
        # grid: it moves no entry to another pair of grids)
        I, J = np.asarray(I, np.int64), np.asarray(J, np.int64)
        grids = np.unique(np.concatenate([I, J]) // 6)
        off = np.unique(np.column_stack([np.minimum(I, J) // 6, np.maximum(I, J) // 6]),
                        axis=0)
        off = off[off[:, 0] != off[:, 1]]
        if len(off) == len(grids) * (len(grids) - 1) // 2:
            P.append(np.full(len(B.row), pid(tag), np.int64))
            continue
        gi, gj = np.minimum(B.row, B.col) // 6, np.maximum(B.row, B.col) // 6
        pairs, inv = np.unique(np.column_stack([gi, gj]), axis=0, return_inverse=True)
        ids = np.array([pid(f"{tag} {int(asm.nids[a])} {int(asm.nids[b])}") for a, b in pairs],
                       np.int64)
        P.append(ids[np.asarray(inv).ravel()])
    cat = np.concatenate
    if not R:
        z = np.zeros(0, np.int64)
        return z, z, np.zeros(0), z
    r, c, v, piece = cat(R), cat(C), cat(V), cat(P)
    return cat([r, c]), cat([c, r]), cat([0.5 * v, 0.5 * v]), cat([piece, piece])
