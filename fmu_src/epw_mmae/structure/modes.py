"""Predetermined basic forms: the in-vacuo natural modes of the base structure.

"Method of predetermined basic forms" (the paper's MMAE): the deformation
of the structure is expanded in its own natural modes,
``u_g = phi_gh q_h``.  In flight the structure is free-free and the rigid
plunge and pitch modes (about the centre of mass) are built exactly and put
first; the rigid surge mode of the symmetric half aircraft carries no
vertical dynamics and is left out.  On the ground the aircraft stands on its
gear, so heave and pitch are ordinary (low-frequency) modes.

Normalisation: each elastic mode has its largest translation equal to 1 m,
the plunge mode 1 m, the pitch mode 1 rad, so ``q_h`` is in metres (radians
for pitch) and the generalised masses ``M_hh`` are in kg (kg m^2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as la

from .model import Structure

__all__ = ["BasicForms", "ModeCountError", "RigidModeCountError", "basic_forms"]

RIGID_FREQ_TOL_HZ = 0.05  # round-off puts the rigid modes at a few mHz


class RigidModeCountError(RuntimeError):
    """The base structure has more or fewer rigid-body modes than its support
    allows (a part not connected, or round-off swamping the lowest modes).

    Attributes
    ----------
    case : str
        ``flight`` or ``ground``.
    n_rigid, expected : int
        Modes found below ``RIGID_FREQ_TOL_HZ`` and the number the support
        allows (3 free in flight: surge, plunge, pitch; 1 on the gear: surge;
        0 clamped).
    f_hz : ndarray
        The lowest natural frequencies [Hz] (up to 8).
    shapes : ndarray (n_dof, n_rigid)
        The modes found below ``RIGID_FREQ_TOL_HZ`` (reduced DOFs).
    """

    def __init__(self, case: str, n_rigid: int, expected: int, f_hz, shapes):
        self.case, self.n_rigid, self.expected = case, n_rigid, expected
        self.f_hz = np.asarray(f_hz)
        self.shapes = shapes
        super().__init__(f"base structure ({case}) has {n_rigid} rigid-body modes, "
                         f"expected {expected}: a part is not connected or over-constrained")


class ModeCountError(ValueError):
    """More elastic modes requested than the base structure has.

    Attributes
    ----------
    n_modes, available : int
    """

    def __init__(self, n_modes: int, available: int):
        self.n_modes, self.available = n_modes, available
        super().__init__(f"n_modes: {n_modes} is out of range (allowed: 1 .. {available}"
                         " for this structure)")


@dataclass(frozen=True)
class BasicForms:
    """The retained base modes and the modal matrices.

    Attributes
    ----------
    structure : Structure
    phi : ndarray (n_dof, n_h)
        Mode shapes on the reduced DOFs.
    phi_gh : ndarray (6 n_nodes, n_h)
        Mode shapes on every node's six DOFs (aircraft axes).
    kind : tuple of str
        ``plunge``, ``pitch`` or ``elastic`` for each mode.
    f_hz : ndarray (n_h,)
        In-vacuo natural frequencies [Hz] (0 for rigid modes).
    M_hh, K_hh, D_hh : ndarray (n_h, n_h)
        Generalised mass [kg], stiffness [N/m] and damping [N s/m]: modal
        structural damping plus the projected oleo dampers.
    K_cat_hh : dict of str -> ndarray (n_h, n_h)
        Generalised stiffness by energy category (sums to K_hh).
    cg : ndarray (3,)
        Centre of mass of the half aircraft [m].
    mass : float
        Mass of the half aircraft [kg].
    """

    structure: Structure
    phi: np.ndarray
    phi_gh: np.ndarray
    kind: tuple[str, ...]
    f_hz: np.ndarray
    M_hh: np.ndarray
    K_hh: np.ndarray
    D_hh: np.ndarray
    K_cat_hh: dict
    cg: np.ndarray
    mass: float

    @property
    def n_h(self) -> int:
        return self.phi.shape[1]


def _rigid_vectors(st: Structure, full_index: np.ndarray):
    """Surge, plunge and pitch-about-origin vectors on the full DOFs."""
    n = st.n_nodes
    xyz = st.coords
    surge = np.zeros((n, 6))
    plunge = np.zeros((n, 6))
    pitch0 = np.zeros((n, 6))
    surge[:, 0] = 1.0
    plunge[:, 1] = 1.0
    # rotation theta about z through the origin: u = theta e_z x r
    pitch0[:, 0] = -xyz[:, 1]
    pitch0[:, 1] = xyz[:, 0]
    pitch0[:, 5] = 1.0
    return surge.ravel(), plunge.ravel(), pitch0.ravel()


def basic_forms(st: Structure, n_modes: int | None = None) -> BasicForms:
    """Natural modes of the base structure in vacuo.

    Parameters
    ----------
    st : Structure
    n_modes : int, optional
        Elastic modes to retain (default: the aircraft's ``n_modes``).

    Returns
    -------
    BasicForms
    """
    ac = st.aircraft
    n_modes = ac.n_modes if n_modes is None else int(n_modes)
    T = st.T
    K, M = st.K, st.M
    w2, V = la.eigh(K, M)
    f = np.sqrt(np.clip(w2, 0.0, None)) / (2 * np.pi)
    rigid = f < RIGID_FREQ_TOL_HZ
    n_rigid = int(rigid.sum())
    free = st.aircraft.support == "free"
    expected = (3 if st.case == "flight" else 1) if free else 0
    if n_rigid != expected:
        raise RigidModeCountError(st.case, n_rigid, expected, f[:8], V[:, rigid])
    elastic = np.where(~rigid)[0][:n_modes]
    if len(elastic) < n_modes:
        raise ModeCountError(n_modes, int((~rigid).sum()))
    phis, kinds = [], []
    # independent-DOF representation of full-DOF rigid vectors: the reduced
    # coordinates are a subset of the full ones, T selects them back.
    full_index = st.full_index
    mass_total = cg = None
    if st.case == "flight" and free:
        s_full, p_full, r0_full = _rigid_vectors(st, full_index)
        s, p, r0 = (v[full_index] for v in (s_full, p_full, r0_full))
        mass_total = float(p @ M @ p)
        x_cg = float(p @ M @ r0) / mass_total
        y_cg = -float(s @ M @ r0) / float(s @ M @ s)
        pitch = r0 - x_cg * p + y_cg * s
        phis += [p, pitch]
        kinds += ["plunge", "pitch"]
        cg = np.array([x_cg, y_cg, 0.0])
    for j in elastic:
        v = V[:, j]
        u = (T @ v).reshape(-1, 6)[:, :3]
        v = v / np.abs(u).max()
        # a sign convention so that shapes are reproducible: the largest
        # translation positive
        if u.ravel()[np.argmax(np.abs(u))] < 0:
            v = -v
        phis.append(v)
        kinds.append("elastic")
    phi = np.column_stack(phis)
    M_hh = phi.T @ M @ phi
    K_hh = phi.T @ K @ phi
    K_cat = {c: phi.T @ A @ phi for c, A in st.K_cat.items()}
    # cleanup of round-off: the modes are M- and K-orthogonal
    M_hh = np.diag(np.diag(M_hh)) if _nearly_diag(M_hh) else 0.5 * (M_hh + M_hh.T)
    K_hh = np.diag(np.diag(K_hh)) if _nearly_diag(K_hh) else 0.5 * (K_hh + K_hh.T)
    if st.case == "flight" and free:
        K_hh[:2, :] = 0.0
        K_hh[:, :2] = 0.0
        for K_c in K_cat.values():
            K_c[:2, :] = 0.0
            K_c[:, :2] = 0.0
    omega = np.sqrt(np.clip(np.diag(K_hh) / np.diag(M_hh), 0.0, None))
    zeta = np.array([0.0 if k != "elastic" else ac.modal_damping for k in kinds])
    D_hh = np.diag(2.0 * zeta * omega * np.diag(M_hh)) + phi.T @ st.C @ phi
    D_hh = 0.5 * (D_hh + D_hh.T)
    if mass_total is None:
        p = np.zeros(st.n_nodes * 6)
        p[1::6] = 1.0
        p = p[full_index]
        mass_total = float(p @ M @ p)
        r0 = np.zeros((st.n_nodes, 6))
        r0[:, 1] = st.coords[:, 0]
        x_cg = float(p @ M @ r0.ravel()[full_index]) / mass_total
        cg = np.array([x_cg, np.nan, 0.0])
    return BasicForms(
        structure=st, phi=phi, phi_gh=np.asarray(T @ phi), kind=tuple(kinds),
        f_hz=omega / (2 * np.pi), M_hh=M_hh, K_hh=K_hh, D_hh=D_hh, K_cat_hh=K_cat,
        cg=cg, mass=mass_total,
    )


def _nearly_diag(A: np.ndarray, tol: float = 1e-8) -> bool:
    d = np.sqrt(np.abs(np.outer(np.diag(A), np.diag(A)))) + 1e-300
    off = A - np.diag(np.diag(A))
    return bool(np.all(np.abs(off) <= tol * d + 1e-12 * np.abs(A).max()))
