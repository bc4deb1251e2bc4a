"""Engine bonds and rotor gyroscopic coupling.

Each engine is a rigid body tied to its pylon tip by six elastic-dissipative
bonds (the paper's figures 1 and 2).  Its generalised coordinates are the six
*relative* displacements ``q_d`` of the engine with respect to the pylon at
the bond reference point O_d (the attachment point), in engine axes:

=====  ==============================================================
q_d1   translation along Ox1 (up) [m]
q_d2   translation along Ox2 (forward, the rotor axis) [m]
q_d3   translation along Ox3 = Ox1 x Ox2 [m]
q_d4   rotation about Ox1 through O_d (figure 1) [rad]
q_d5   rotation about the axis a-a, parallel to Ox2 through O_d (figure 2) [rad]
q_d6   rotation about Ox3 through O_d [rad]
=====  ==============================================================

The absolute motion of the engine centre of mass is the rigid transport of
the attachment node's motion (from the base modes) plus the relative motion:

    u_cm = S_h q_h + S_d q_d.

Bond matrices (paper, MMAE):  B_d = F_dᵀ diag(b_d) F_d,
D_d = F_dᵀ diag(d_d) F_d, with F_d selecting q_d from the generalised
coordinates (the bonds deform exactly by q_d).

Gyroscopic coupling (paper, MMAE): the rotors' kinetic moment H_p about +Ox2
gives the moment H_p (θ̇ × e2) on the engine, in engine axes
G_G = H_p [[0, 0, -1], [0, 0, 0], [1, 0, 0]] acting on the *absolute*
engine rotations θ = (θ1, θ2, θ3) = F_a q — so wing and pylon rotation
count, not only the rotation inside the bonds — and G = F_aᵀ G_G F_a,
skew-symmetric and linear in H_p.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .aircraft import Aircraft, Engine, Mount
from .structure.fe import rigid_transport
from .structure.model import engine_axes

__all__ = [
    "BOND_NAMES",
    "G_G_UNIT",
    "SCHEMES",
    "EngineInputs",
    "EngineKinematics",
    "bond_matrices",
    "engine_kinematics",
    "gyroscopic_matrix",
    "mount_preset",
    "preset_inputs",
]

BOND_NAMES = ("along Ox1", "along Ox2", "along Ox3", "about Ox1", "about a-a", "about Ox3")
# paper: [G_d0] = [[0, 0, -1], [0, 0, 0], [1, 0, 0]]
G_G_UNIT = np.array([[0.0, 0.0, -1.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
SCHEMES = ("original", "fig1", "fig2", "fig2t")


@dataclass(frozen=True)
class EngineInputs:
    """Run-time parameters of one engine: the bonds and the rotors.

    Attributes
    ----------
    b_d : tuple of 6 float
        Bond stiffness [N/m] x3, [N m/rad] x3.
    d_d : tuple of 6 float
        Bond damping [N s/m] x3, [N m s/rad] x3.
    H_p : float
        Rotors' kinetic moment about +Ox2 [N m s].
    """

    b_d: tuple
    d_d: tuple
    H_p: float

    @classmethod
    def from_engine(cls, e: Engine, mount: Mount | None = None) -> EngineInputs:
        m = e.mount if mount is None else mount
        return cls(tuple(m.b_d), tuple(m.d_d), float(e.H_p))


@dataclass(frozen=True)
class EngineKinematics:
    """Linear maps from the generalised coordinates to engine motion.

    Attributes
    ----------
    S_h : ndarray (6, n_h)
        CM translation [m] and rotation [rad] (aircraft axes) per base
        modal coordinate, engine locked in its bonds.
    S_d : ndarray (6, 6)
        CM translation and rotation (aircraft axes) per relative coordinate
        q_d.
    F_a_h, F_a_d : ndarray (3, n_h), (3, 6)
        Absolute engine rotations in engine axes (θ1, θ2, θ3) per q_h and
        per q_d.
    P : ndarray (3, 3)
        Columns Ox1, Ox2, Ox3 in aircraft axes.
    """

    S_h: np.ndarray
    S_d: np.ndarray
    F_a_h: np.ndarray
    F_a_d: np.ndarray
    P: np.ndarray


def engine_kinematics(e: Engine, phi_att: np.ndarray) -> EngineKinematics:
    """Kinematics of engine ``e`` from the base-mode motion ``phi_att``
    (6 x n_h) of its attachment node."""
    P = engine_axes()
    S_att_cm = rigid_transport(e.attach, e.cm)
    S_h = S_att_cm @ phi_att
    # relative motion at O_d in engine axes -> aircraft axes, then to the CM
    E = np.zeros((6, 6))
    E[0:3, 0:3] = P
    E[3:6, 3:6] = P
    S_d = S_att_cm @ E
    F_a_h = P.T @ S_h[3:6]
    F_a_d = P.T @ S_d[3:6]
    return EngineKinematics(S_h=S_h, S_d=S_d, F_a_h=F_a_h, F_a_d=F_a_d, P=P)


def bond_matrices(b_d, d_d) -> tuple[np.ndarray, np.ndarray]:
    """diag(b_d), diag(d_d): the bond stiffness and damping on q_d
    (F_d is the selection of q_d, so B_d = F_dᵀ diag(b_d) F_d is assembled
    by placing these blocks)."""
    return np.diag(np.asarray(b_d, float)), np.diag(np.asarray(d_d, float))


def gyroscopic_matrix(F_a: np.ndarray, H_p: float) -> np.ndarray:
    """G = F_aᵀ G_G F_a [N m s] for absolute engine rotations θ = F_a q."""
    return H_p * (F_a.T @ G_G_UNIT @ F_a)


def mount_preset(ac: Aircraft, engine: str, scheme: str = "original", b: float | None = None,
                 d: float | None = None) -> Mount:
    """The bonds of one engine for a named scheme.

    Parameters
    ----------
    scheme : {"original", "fig1", "fig2", "fig2t"} or a scheme of the file
        ``original``: the production mount of the aircraft file; ``fig1``:
        released about Ox1 (bond 4) with an added spring ``b`` [N m/rad]
        and damper ``d`` [N m s/rad]; ``fig2``: released about a-a (bond 5,
        parallel to Ox2, the paper's coordinate q_d5); ``fig2t``: released
        about the transverse horizontal axis Ox3 through O_d (bond 6, the
        other reading of figure 2).  The schemes and their bonds are those
        of the aircraft file's ``[schemes]`` table.  The other bonds keep
        their original values.
    b, d : float, optional
        Added spring and damper; default: the scheme's values in the file.
    """
    e = ac.engine(engine)
    if scheme == "original":
        return e.mount
    if scheme not in ac.schemes:
        raise ValueError(f"scheme: {scheme!r} is not allowed (allowed: original, "
                         f"{', '.join(sorted(ac.schemes))})")
    s = ac.schemes[scheme]
    k = s.bond - 1
    bd, dd = list(e.mount.b_d), list(e.mount.d_d)
    bd[k] = s.b if b is None else float(b)
    dd[k] = s.d if d is None else float(d)
    return Mount(tuple(bd), tuple(dd))


def preset_inputs(ac: Aircraft, scheme: str = "original", b: float | None = None,
                  d: float | None = None, engines=None) -> dict[str, EngineInputs]:
    """Engine inputs of every engine for a scheme (``engines``: the engines
    that get the scheme, default all; the others keep the original mount)."""
    sel = ac.engine_names if engines is None else tuple(engines)
    return {e.name: EngineInputs.from_engine(
        e, mount_preset(ac, e.name, scheme if e.name in sel else "original", b, d))
        for e in ac.engines}
