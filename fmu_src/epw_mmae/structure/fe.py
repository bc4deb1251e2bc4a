"""Finite elements of the base structure: 3-D Euler–Bernoulli beams, lumped
masses, springs, and the constraint transformation.

Every node carries six degrees of freedom in the aircraft axes, ordered
``(u_x, u_y, u_z, theta_x, theta_y, theta_z)`` [m, m, m, rad, rad, rad].

Beam element
------------
The element frame has ``e1`` along the axis from node a to node b, ``e2``
normal to it (in the plane of ``e1`` and a "reference up" vector) and
``e3 = e1 x e2``.  In that frame the interpolation is the classical one
(Przemieniecki, *Theory of Matrix Structural Analysis*, 1968, ch. 5):
linear for the axial displacement ``u1`` and the twist ``theta1``, cubic
Hermite for the deflections ``u2`` (with ``theta3 = u2'``) and ``u3`` (with
``theta2 = -u3'``).  The strain energy per unit length is

    U' = 1/2 [EA u1'^2 + GJ theta1'^2 + EI_2 (u2'')^2 + EI_3 (u3'')^2],

``EI_2`` resisting deflection along ``e2`` and ``EI_3`` along ``e3``.  The
kinetic energy per unit length is that of a mass line offset from the
elastic axis by ``(0, c2, c3)`` (section frame) plus the rotary inertia of
the section about the mass axis:

    T' = 1/2 m |u_dot + theta_dot x c|^2 + 1/2 theta_dotᵀ J theta_dot.

Both are integrated by Gauss quadrature of the same shape functions (exact
for the polynomial degrees involved), with the section properties varying
linearly along the element.  The four stiffness terms are kept apart
(``axial``, ``bend2``, ``bend3``, ``torsion``) so that modal strain energy
can be split by mechanism for naming the modes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

__all__ = [
    "BeamSection",
    "ConstraintSet",
    "Triplets",
    "beam_element",
    "element_frame",
    "rigid_transport",
    "shape_functions",
]

NDOF = 6
STIFFNESS_TERMS = ("axial", "bend2", "bend3", "torsion")

# Gauss–Legendre points on [0, 1]: 4 points integrate degree 7 exactly; the
# mass integrand (Hermite x Hermite x linear mass) is degree 7.
_GP, _GW = np.polynomial.legendre.leggauss(4)
_GP = 0.5 * (_GP + 1.0)
_GW = 0.5 * _GW


@dataclass(frozen=True)
class BeamSection:
    """Section properties at one end of a beam element (element frame).

    Attributes
    ----------
    EA : float
        Axial stiffness [N].
    EI_2 : float
        Bending stiffness against deflection along e2 [N m^2].
    EI_3 : float
        Bending stiffness against deflection along e3 [N m^2].
    GJ : float
        Torsional stiffness [N m^2].
    m : float
        Mass per unit length [kg/m].
    c2, c3 : float
        Mass-axis offset from the elastic axis along e2, e3 [m].
    J1 : float
        Mass moment of inertia per unit length about the mass axis (torsion)
        [kg m].
    J2, J3 : float
        Rotary inertia per unit length about e2, e3 [kg m] (usually small).
    """

    EA: float
    EI_2: float
    EI_3: float
    GJ: float
    m: float
    c2: float = 0.0
    c3: float = 0.0
    J1: float = 0.0
    J2: float = 0.0
    J3: float = 0.0

    def lerp(self, other: BeamSection, t: float) -> BeamSection:
        f = lambda a, b: (1.0 - t) * a + t * b
        return BeamSection(*(f(getattr(self, k), getattr(other, k))
                             for k in self.__dataclass_fields__))


def element_frame(pa: np.ndarray, pb: np.ndarray, up: np.ndarray) -> tuple[np.ndarray, float]:
    """Rotation matrix R (rows e1, e2, e3) and length L [m] of an element.

    ``e2`` is the component of ``up`` normal to the axis; ``up`` must not be
    parallel to the axis.
    """
    d = np.asarray(pb, float) - np.asarray(pa, float)
    L = float(np.linalg.norm(d))
    e1 = d / L
    up = np.asarray(up, float)
    e2 = up - np.dot(up, e1) * e1
    n2 = np.linalg.norm(e2)
    if n2 < 1e-8:
        raise ValueError("element_frame: the reference vector is parallel to the element axis")
    e2 /= n2
    e3 = np.cross(e1, e2)
    return np.vstack([e1, e2, e3]), L


def shape_functions(xi: float, L: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Displacement N_u (3x12), rotation N_t (3x12) and strain B (4x12)
    matrices at xi in [0, 1] along an element of length ``L`` [m], element
    frame, DOF order per node (u1, u2, u3, t1, t2, t3): linear axial and
    torsion, cubic Hermite bending (Przemieniecki, *Theory of Matrix
    Structural Analysis*, 1968, ch. 5).  Used by the element matrices and to
    interpolate the modes anywhere in an element (the aerodynamic strips)."""
    h1 = 1 - 3 * xi**2 + 2 * xi**3
    h2 = L * (xi - 2 * xi**2 + xi**3)
    h3 = 3 * xi**2 - 2 * xi**3
    h4 = L * (-xi**2 + xi**3)
    # first derivatives d/ds = (1/L) d/dxi
    d1 = (-6 * xi + 6 * xi**2) / L
    d2 = 1 - 4 * xi + 3 * xi**2
    d3 = (6 * xi - 6 * xi**2) / L
    d4 = -2 * xi + 3 * xi**2
    # second derivatives
    s1 = (-6 + 12 * xi) / L**2
    s2 = (-4 + 6 * xi) / L
    s3 = (6 - 12 * xi) / L**2
    s4 = (-2 + 6 * xi) / L
    Nu = np.zeros((3, 12))
    Nt = np.zeros((3, 12))
    B = np.zeros((4, 12))
    a, b = 0, 6
    # axial and torsion: linear
    Nu[0, a + 0], Nu[0, b + 0] = 1 - xi, xi
    Nt[0, a + 3], Nt[0, b + 3] = 1 - xi, xi
    B[0, a + 0], B[0, b + 0] = -1 / L, 1 / L          # u1'
    B[3, a + 3], B[3, b + 3] = -1 / L, 1 / L          # theta1'
    # u2 with theta3 = u2'
    Nu[1, [a + 1, a + 5, b + 1, b + 5]] = [h1, h2, h3, h4]
    Nt[2, [a + 1, a + 5, b + 1, b + 5]] = [d1, d2, d3, d4]
    B[1, [a + 1, a + 5, b + 1, b + 5]] = [s1, s2, s3, s4]    # u2''
    # u3 with theta2 = -u3'  (so u3 = h1 u3a - h2 t2a + h3 u3b - h4 t2b)
    Nu[2, [a + 2, a + 4, b + 2, b + 4]] = [h1, -h2, h3, -h4]
    Nt[1, [a + 2, a + 4, b + 2, b + 4]] = [-d1, d2, -d3, d4]
    B[2, [a + 2, a + 4, b + 2, b + 4]] = [s1, -s2, s3, -s4]  # u3''
    return Nu, Nt, B


def _skew(c: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]])


def beam_element(pa, pb, up, sec_a: BeamSection, sec_b: BeamSection):
    """Stiffness terms and mass matrix of a beam element in aircraft axes.

    Parameters
    ----------
    pa, pb : array_like (3,)
        Node positions [m].
    up : array_like (3,)
        Reference vector fixing e2 (the "vertical" of the section).
    sec_a, sec_b : BeamSection
        Section properties at the two ends (linear in between).

    Returns
    -------
    K : dict of str -> ndarray (12, 12)
        Stiffness matrix split into the terms ``axial``, ``bend2``,
        ``bend3``, ``torsion`` [N/m, N, N m/rad].
    M : ndarray (12, 12)
        Consistent mass matrix [kg, kg m, kg m^2].
    R : ndarray (3, 3)
        Element frame (rows e1, e2, e3).
    """
    R, L = element_frame(pa, pb, up)
    Kl = {k: np.zeros((12, 12)) for k in STIFFNESS_TERMS}
    Ml = np.zeros((12, 12))
    for xi, w in zip(_GP, _GW):
        s = sec_a.lerp(sec_b, xi)
        Nu, Nt, B = shape_functions(xi, L)
        wl = w * L
        for i, (k, stiff) in enumerate(zip(STIFFNESS_TERMS, (s.EA, s.EI_2, s.EI_3, s.GJ))):
            Kl[k] += wl * stiff * np.outer(B[i], B[i])
        # velocity of the mass axis: u + theta x c = u - c x theta
        Nc = Nu - _skew(np.array([0.0, s.c2, s.c3])) @ Nt
        J = np.diag([s.J1, s.J2, s.J3])
        Ml += wl * (s.m * Nc.T @ Nc + Nt.T @ J @ Nt)
    T = np.kron(np.eye(4), R)  # global -> element frame, per 3-vector block
    K = {k: T.T @ v @ T for k, v in Kl.items()}
    return K, T.T @ Ml @ T, R


def rigid_transport(r_from: np.ndarray, r_to: np.ndarray) -> np.ndarray:
    """6x6 matrix giving the motion of point ``r_to`` of a rigid body from the
    motion (translation, small rotation) of its point ``r_from``:
    u_to = u_from + theta x (r_to - r_from), theta_to = theta_from."""
    S = np.eye(6)
    S[0:3, 3:6] = -_skew(np.asarray(r_to, float) - np.asarray(r_from, float))
    return S


class ConstraintSet:
    """Fixed DOFs and rigid links, reduced to u_full = T u_independent.

    A rigid link makes every DOF of a slave node follow a master node as a
    rigid body (:func:`rigid_transport`).  Chains of links are resolved.
    Fixed DOFs (e.g. the antisymmetric DOFs on the plane of symmetry) are
    removed; a slave's DOFs follow its master's constraints automatically.
    """

    def __init__(self, n_nodes: int):
        self.n_nodes = n_nodes
        self.master: dict[int, int] = {}
        self.fixed: set[tuple[int, int]] = set()

    def link(self, slave: int, master: int):
        if slave in self.master:
            raise ValueError(f"node {slave} is linked twice")
        self.master[slave] = master

    def fix(self, node: int, dofs):
        for d in dofs:
            self.fixed.add((node, d))

    def root(self, n: int) -> int:
        seen = set()
        while n in self.master:
            if n in seen:
                raise ValueError("circular rigid links")
            seen.add(n)
            n = self.master[n]
        return n

    def transform(self, coords: np.ndarray) -> tuple[sp.csr_matrix, np.ndarray]:
        """Sparse T (6 n_nodes x n_indep) and the full-DOF index of each
        independent DOF."""
        n = self.n_nodes
        indep = [(i, d) for i in range(n) if i not in self.master
                 for d in range(NDOF) if (i, d) not in self.fixed]
        col = {key: j for j, key in enumerate(indep)}
        rows, cols, vals = [], [], []
        for i in range(n):
            m = self.root(i)
            S = rigid_transport(coords[m], coords[i]) if m != i else np.eye(6)
            for a in range(NDOF):
                for b in range(NDOF):
                    if S[a, b] != 0.0 and (m, b) in col:
                        rows.append(NDOF * i + a)
                        cols.append(col[(m, b)])
                        vals.append(S[a, b])
        T = sp.csr_matrix((vals, (rows, cols)), shape=(NDOF * n, len(indep)))
        full_index = np.array([NDOF * i + d for i, d in indep])
        return T, full_index


class Triplets:
    """Sparse assembly by (row, column, value) triplets, summed at the end
    (much faster than item assignment into a LIL matrix)."""

    def __init__(self, n: int):
        self.n = n
        self.rows: list[np.ndarray] = []
        self.cols: list[np.ndarray] = []
        self.vals: list[np.ndarray] = []

    def add_block(self, idx: np.ndarray, A: np.ndarray):
        """Add the square block ``A`` at the DOFs ``idx``."""
        I, J = np.meshgrid(idx, idx, indexing="ij")
        self.rows.append(I.ravel())
        self.cols.append(J.ravel())
        self.vals.append(np.asarray(A, float).ravel())

    def add_spring(self, ia: int, ib: int | None, k: float):
        """A two-node spring (or damper) of constant ``k`` between DOFs ``ia``
        and ``ib``; to ground when ``ib`` is None."""
        if ib is None:
            self.add_block(np.array([ia]), np.array([[k]]))
        else:
            self.add_block(np.array([ia, ib]), np.array([[k, -k], [-k, k]]))

    def csr(self) -> sp.csr_matrix:
        if not self.rows:
            return sp.csr_matrix((self.n, self.n))
        return sp.csr_matrix((np.concatenate(self.vals),
                              (np.concatenate(self.rows), np.concatenate(self.cols))),
                             shape=(self.n, self.n))
