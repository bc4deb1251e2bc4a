"""The base structure and its basic forms from an airframe's modal data.

With an ``[airframe]`` table (:mod:`epw_mmae.aircraft.airframe`) the modes of
the base structure are the modal data's, not the beam builder's; everything
above (engines on their bonds, strips, state space, section loads, FMUs) is
unchanged.  This module builds, from the data and the mapping, what the
rest reads of a :class:`~.model.Structure` and a :class:`~.modes.BasicForms`:

* the grids as nodes (positions in aircraft axes [m]), every DOF independent
  (``T`` the identity: the shapes are the g-set's);
* the wing and tail reference axes as segments (:class:`~.model.Element`,
  the frame of a beam element with e2 up), in which the strips interpolate
  the modes with the beam shape functions;
* the sections with their free bodies and the airframe's mass by pieces,
  the engines' mass cards taken out (the engines enter the loads with their
  own acceleration, :mod:`epw_mmae.loads`);
* the basic forms: in flight the rigid plunge and pitch (about the centre of
  mass) built exactly from the geometry and checked to lie in the span of
  the data's rigid modes (surge, the third rigid motion of the symmetric
  half, is left out as by the beam builder), then the ``n_modes`` lowest
  elastic modes of the data, normalised as the beam builder's (largest
  translation 1 m, sum of cubed translations positive); generalised masses
  from the data's mass matrix, stiffnesses from them and the data's
  frequencies;
* on the ground (:func:`ground_forms`), the basic forms of the airframe on
  its landing gear by component-mode synthesis: the free airframe's modes
  (exact plunge and pitch, every elastic mode of the file) and one vertical
  DOF per unsprung mass, the aircraft file's gear legs between the vertical
  motion of the grids the ``[airframe]`` table names and the runway.

Which modes are rigid is the data's flag, never a frequency threshold.  The
checks tie the data to the aircraft file: the engine's mass card against
its mass and inertia, the attach grid against ``engines.<e>.attach``, the
plane of symmetry, the modes' M-orthogonality under the data's own mass.
The modes are named after the parts their strain energy is in (the tone
names of :mod:`epw_mmae.coupled`) when the data carry the stiffness by
pieces: a piece (an element, an element-like DMIG, or a DMIG's part by grid pair)
wholly on the wing axis or on an engine's pylon is split, in the beam frame
at each of its grids (e1 along the axis, e2 up), into its axial, torsion and
two bending blocks, as the beam builder splits its elements (exactly, for
the elements of a straight axis); pieces wholly on the tail or fuselage axis
are ``tail`` and ``fuselage``; the rest, and what a piece couples across
those blocks, is ``airframe`` (tone ``AF<n>``).
Without stiffness in the data every base mode's energy is ``airframe``.
"""

from __future__ import annotations

import itertools

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
from scipy.linalg import lapack

from ..aircraft import Aircraft, AircraftModelError
from ..aircraft.airframe import piece_of
from ..aircraft.checks import SPAN_TOLERANCE
from .fe import NDOF, Triplets, element_frame, rigid_transport
from .model import UP, Element, MassPieces, Section, Structure, engine_mass_at_cm
from .modes import (
    RCOND_MIN,
    BasicForms,
    FlexibilityError,
    ModeCountError,
    _orient,
    canonical_clusters,
    flexibility_eigenpairs,
)

__all__ = ["ENGINE_MASS_RTOL", "GEAR_MISSING", "ORTHOGONALITY_TOL", "POSITION_RTOL", "RIGID_SPAN_TOL",
           "SYMMETRY_TOL", "airframe_forms", "build_airframe_structure", "ground_forms"]

#: [1] the engine's mass card may differ from the aircraft file's engine
#: (mass and inertia moved to the attach grid) by this fraction of its largest
#: term: the deck's printed digits, not a second engine
ENGINE_MASS_RTOL = 1.0e-6
#: [1] an engine's attach grid lies within this fraction of the semi-span of
#: the aircraft file's ``attach`` point
POSITION_RTOL = 1.0e-6
#: [1] relative residual of the exact plunge and pitch in the span of the
#: data's rigid modes
RIGID_SPAN_TOL = 1.0e-6
#: [1] |phi_i^T M phi_j| / sqrt(m_i m_j) allowed between retained modes
ORTHOGONALITY_TOL = 1.0e-6
#: [1] the antisymmetric motion (u_z, theta_x, theta_y) allowed on the plane of
#: symmetry, per metre of the mode's largest translation
SYMMETRY_TOL = 1.0e-9

#: the ground case of an [airframe] table without ``gear``
GEAR_MISSING = ("airframe.gear: missing (case 'ground' needs, for each [[gear]] leg, the grid "
                "where its oleo attaches: [airframe.gear.nose] grid = <id>, "
                "[airframe.gear.main] grid = <id>; allowed without it: case 'flight')")


#: the beam blocks of a grid's local DOFs (u1 u2 u3 t1 t2 t3), as
#: :func:`~.fe.beam_element` splits its stiffness: u2 bends with t3, u3 with t2
_TERMS = {"axial": [0], "bend2": [1, 5], "bend3": [2, 4], "torsion": [3]}


def _term_category(part: str, term: str) -> str:
    """The energy category of a beam block on a part (as the beam builder's)."""
    if part == "wing":
        return {"bend2": "wing.bending", "torsion": "wing.torsion"}.get(term, "wing.inplane")
    return part + (".vertical" if term in ("bend2", "axial") else ".lateral")


def _part_frames(st: Structure, af) -> dict[str, dict[int, np.ndarray]]:
    """The beam frame (rows e1 along the axis, e2 up, e3) at each grid of the
    wing axis (its segment outboard; the tip's inboard) and of each engine's
    pylon (root grid to attach grid)."""
    d = af.data
    frames: dict[str, dict[int, np.ndarray]] = {"wing": {}}
    wing = [d.index(g) for g in af.wing_axis]
    for k, g in enumerate(wing):
        a, b = (g, wing[k + 1]) if k + 1 < len(wing) else (wing[k - 1], g)
        frames["wing"][g] = element_frame(st.coords[a], st.coords[b], UP)[0]
    for e, m in af.engines.items():
        R = element_frame(st.coords[d.index(m.pylon_root.grid)], st.coords[d.index(m.grid)],
                          UP)[0]
        frames[f"pylon.{e}"] = {d.index(g): R for g in m.pylon_root.free_body}
    return frames


def _energy_categories(st: Structure, phi: np.ndarray, rigid: list[int]) -> dict | None:
    """The generalised stiffness of each energy category, ``phi^T K_c phi``
    (n_h x n_h, the rigid rows and columns zero), from the data's stiffness
    pieces; None when the data have none (see the module docstring)."""
    ac = st.aircraft
    af, d = ac.airframe, ac.airframe.data
    if d.stiff_val is None:
        return None
    try:
        frames = _part_frames(st, af)
    except ValueError:          # an axis straight up: no beam frame, no split
        frames = {}
    parts = [(name, set(fr)) for name, fr in frames.items()]
    parts += [("tail", {d.index(g) for g in af.tail_axis}),
              ("fuselage", {d.index(g) for g in af.fuselage_axis})]
    order = np.argsort(d.stiff_piece, kind="stable")
    r, c, v, pc = (d.stiff_row[order], d.stiff_col[order], d.stiff_val[order],
                   d.stiff_piece[order])
    starts = np.r_[np.nonzero(np.diff(pc))[0] + 1, len(pc)] if len(pc) else np.zeros(0, int)
    trip: dict[str, list] = {}
    loc = np.full(NDOF * st.n_nodes, -1)        # a piece's DOF -> its local index

    def add(cat, rows, cols, vals):
        trip.setdefault(cat, []).append((rows, cols, vals))

    lo = 0
    for hi in starts:
        rows, cols, vals = r[lo:hi], c[lo:hi], v[lo:hi]
        lo = hi
        grids = np.unique(np.r_[rows // NDOF, cols // NDOF])
        part = next((name for name, members in parts if members
                     and all(int(g) in members for g in grids)), None)
        if part is None:
            add("airframe", rows, cols, vals)
            continue
        if part in ("tail", "fuselage"):
            add(part, rows, cols, vals)
            continue
        # the piece's DOFs in the beam frame at each of its grids, cut into the
        # beam blocks (an element of the straight axis: exactly its own terms)
        ng = len(grids)
        dofs = (NDOF * grids[:, None] + np.arange(NDOF)[None, :]).ravel()
        loc[dofs] = np.arange(len(dofs))
        K = np.zeros((len(dofs), len(dofs)))
        np.add.at(K, (loc[rows], loc[cols]), vals)
        T = np.zeros_like(K)
        for k, g in enumerate(grids):
            R = frames[part][int(g)]
            T[6 * k:6 * k + 3, 6 * k:6 * k + 3] = R
            T[6 * k + 3:6 * k + 6, 6 * k + 3:6 * k + 6] = R
        Kl = T @ K @ T.T
        rest = K.copy()
        I, J = np.meshgrid(dofs, dofs, indexing="ij")
        for term, idx in _TERMS.items():
            sel = (np.asarray([q for q in idx if q < 6])[None, :] + 6 * np.arange(ng)[:, None]
                   ).ravel()
            B = np.zeros_like(K)
            B[np.ix_(sel, sel)] = Kl[np.ix_(sel, sel)]
            Bg = T.T @ B @ T
            rest -= Bg
            add(_term_category(part, term), I.ravel(), J.ravel(), Bg.ravel())
        add("airframe", I.ravel(), J.ravel(), rest.ravel())
    n = NDOF * st.n_nodes
    out = {}
    for cat, chunks in trip.items():
        A = sp.csr_matrix((np.concatenate([x[2] for x in chunks]),
                           (np.concatenate([x[0] for x in chunks]),
                            np.concatenate([x[1] for x in chunks]))), shape=(n, n))
        # on the DOFs the category's pieces touch (a part of the airframe: the
        # products cost that part, not the whole g-set)
        nz = np.unique(np.concatenate([x[0] for x in chunks]))
        P = phi[nz]
        Kc = P.T @ (A[nz][:, nz] @ P)
        Kc = 0.5 * (Kc + Kc.T)
        Kc[rigid, :] = 0.0
        Kc[:, rigid] = 0.0
        out[cat] = Kc
    return out


def _source(ac: Aircraft) -> str:
    return f"the model of aircraft {ac.name!r} (airframe {ac.airframe.modal_file})"


def _section(name, sec, idx, coords, axis_segments, attach_idx) -> tuple[Section | None, str]:
    node = idx(sec.grid)
    z = coords[idx(sec.toward)] - coords[node]
    nz = float(np.linalg.norm(z))
    ys = UP - np.dot(UP, z / nz) * (z / nz) if nz > 0 else UP
    if nz == 0.0 or float(np.linalg.norm(ys)) == 0.0:
        return None, (f"airframe.{name}.toward: GRID {sec.toward} gives no section axis from "
                      f"GRID {sec.grid} (it must lie off the grid, not straight above it)")
    zs = z / nz
    ys = ys / np.linalg.norm(ys)
    xs = np.cross(ys, zs)
    inside = {idx(g) for g in sec.free_body}
    outb = np.array(sorted(inside))
    els = tuple(k for k, el in enumerate(axis_segments) if el.a in inside and el.b in inside)
    engines = tuple(e for e, i in attach_idx.items() if i in inside)
    return Section(name.split(".", 1)[-1] if name.startswith("engines.") else name, node,
                   np.vstack([xs, ys, zs]), outb, els, engines), ""


def build_airframe_structure(ac: Aircraft, case: str = "flight") -> Structure:
    """The base structure of an aircraft whose ``[airframe]`` names modal data.

    Parameters
    ----------
    ac : Aircraft
    case : {"flight", "ground"}
        ``ground``: one node per landing-gear leg is appended after the
        grids, the leg's unsprung mass (vertical only), at the position of
        the grid its oleo attaches to (``airframe.gear.<leg>.grid``), as the
        beam builder puts it at its fuselage node; ``gear_nodes`` maps each
        leg to (that grid's index, the unsprung node).

    Raises
    ------
    AircraftModelError
        Every problem of the mapping against the data and the aircraft file.
    ValueError
        ``case`` is not allowed.
    """
    if case not in ("flight", "ground"):
        raise ValueError(f"case: {case!r} is not allowed (allowed: 'flight', 'ground')")
    af = ac.airframe
    d = af.data
    coords = d.xyz
    n = len(coords)
    probs = []
    comp = ["airframe"] * n
    elements, spans = [], {}
    for name, ids, surf in (("wing", af.wing_axis, ac.wing), ("tail", af.tail_axis, ac.tail)):
        if surf is None:
            continue
        nodes = [d.index(g) for g in ids]
        z = coords[nodes, 2]
        for i, (a, b) in enumerate(itertools.pairwise(nodes)):
            if not z[i + 1] > z[i]:
                probs.append(f"airframe.{name}_axis: GRID {ids[i + 1]} (z = {z[i + 1]:.6g} m) is "
                             f"not outboard of GRID {ids[i]} (z = {z[i]:.6g} m): the grids run "
                             "root to tip, z increasing")
                continue
            R, _ = element_frame(coords[a], coords[b], UP)
            elements.append(Element(a, b, name, R))
        if z[0] > surf.side_of_body or z[-1] < surf.semi_span * (1.0 - SPAN_TOLERANCE):
            probs.append(f"airframe.{name}_axis: runs from z = {z[0]:.6g} to {z[-1]:.6g} m "
                         f"(allowed: from the side of body, {surf.side_of_body:g} m, or inboard, "
                         f"to the tip, {surf.semi_span:g} m, within {100 * SPAN_TOLERANCE:g} %)")
        for i in nodes:
            comp[i] = name
        spans[name] = np.array(nodes)
    attach_idx = {e: d.index(m.grid) for e, m in af.engines.items()}
    drop = np.zeros(len(d.piece_label), bool)
    for e, m in af.engines.items():
        eng = ac.engine(e)
        i = attach_idx[e]
        comp[i] = f"pylon.{e}"
        dist = float(np.linalg.norm(coords[i] - np.asarray(eng.attach)))
        if dist > POSITION_RTOL * ac.wing.semi_span:
            probs.append(f"airframe.engines.{e}.grid: GRID {m.grid} at {coords[i].tolist()} m is "
                         f"{dist:.3g} m from engines.{e}.attach {list(eng.attach)} (allowed: "
                         f"{POSITION_RTOL:g} of the semi-span)")
        j = piece_of(d, m.mass_element)
        drop[j] = True
        sel = d.mass_piece == j
        rows, cols = d.mass_row[sel], d.mass_col[sel]
        if np.any(rows // NDOF != i) or np.any(cols // NDOF != i):
            probs.append(f"airframe.engines.{e}.mass_element: {d.piece_label[j]} is not on the "
                         f"engine's GRID {m.grid} alone (allowed: a mass card on that grid)")
            continue
        P = np.zeros((6, 6))
        np.add.at(P, (rows % NDOF, cols % NDOF), d.mass_val[sel])
        S = rigid_transport(eng.attach, eng.cm)
        E = S.T @ engine_mass_at_cm(eng) @ S
        if np.abs(P - E).max() > ENGINE_MASS_RTOL * np.abs(E).max():
            probs.append(f"airframe.engines.{e}.mass_element: {d.piece_label[j]} (mass "
                         f"{P[0, 0]:.6g} kg) is not the engine of engines.{e} (mass "
                         f"{eng.mass:.6g} kg, inertia and centre of mass as given) at its attach "
                         f"grid (allowed: equal to {ENGINE_MASS_RTOL:g} of its largest term; the "
                         "base structure carries the engine rigidly)")
    sections = {}
    specs = [("wing_root", af.wing_root)]
    for e, m in af.engines.items():
        specs += [(f"engines.{e}.wing_section", m.wing_section),
                  (f"engines.{e}.pylon_root", m.pylon_root)]
    for key, spec in specs:
        sec, problem = _section(key, spec, d.index, coords, elements, attach_idx)
        if problem:
            probs.append(problem)
        else:
            sections[sec.name] = sec
    legs = ac.gear if case == "ground" else ()
    if case == "ground" and not af.gear:
        probs.append(GEAR_MISSING)
        legs = ()
    gear_nodes = {}
    for k, g in enumerate(legs):
        i = d.index(af.gear[g.name])            # every leg named, each in the file: read_airframe
        gear_nodes[g.name] = (i, n + k)
        comp.append(f"gear.{g.name}")
        dx = float(coords[i, 0] - g.x)
        if abs(dx) > POSITION_RTOL * ac.wing.semi_span:
            probs.append(f"airframe.gear.{g.name}.grid: GRID {af.gear[g.name]} at x = "
                         f"{coords[i, 0]:.6g} m is {abs(dx):.3g} m from the {g.name} leg's x = "
                         f"{g.x:.6g} m (allowed: {POSITION_RTOL:g} of the semi-span: the runway "
                         "reaches each leg at its x, the wheelbase)")
    if probs:
        raise AircraftModelError(probs, _source(ac))
    keep = ~drop[d.mass_piece]
    rows, cols, vals, pieces = (d.mass_row[keep], d.mass_col[keep], d.mass_val[keep],
                                d.mass_piece[keep])
    if legs:
        # the unsprung masses: one piece each, on their node's vertical DOF
        u = np.array([NDOF * gear_nodes[g.name][1] + 1 for g in legs], np.int64)
        rows, cols = np.r_[rows, u], np.r_[cols, u]
        vals = np.r_[vals, [g.unsprung_mass for g in legs]]
        pieces = np.r_[pieces, len(d.piece_label) + np.arange(len(legs))]
        coords = np.vstack([coords, [coords[gear_nodes[g.name][0]] for g in legs]])
    n_all = len(coords)
    air = MassPieces(NDOF * n_all, rows, cols, vals, pieces)
    eye = sp.identity(NDOF * n_all, format="csr")
    return Structure(
        aircraft=ac, case=case, coords=coords, component=tuple(comp), elements=tuple(elements),
        T=eye, full_index=np.arange(NDOF * n_all), K=None, M=None, C=None, K_cat={},
        M_airframe_full=air.matrix(), element_mass=tuple(np.zeros((12, 12)) for _ in elements),
        node_mass={}, attach_node=attach_idx, sections=sections, spans=spans,
        fuselage_nodes=np.zeros(0, int), gear_nodes=gear_nodes, airframe_mass=air,
    )


def _rigid_motions(xyz: np.ndarray, M) -> tuple:
    """The exact rigid motions of the symmetric half aircraft from the grid
    positions ``xyz`` [m] and its mass ``M`` (6 per grid): surge (1 m along
    x), plunge (1 m along y), pitch (1 rad about z through the centre of
    mass, M-orthogonal to both), the mass [kg] and the centre's x, y [m]."""
    n = len(xyz)
    surge, plunge, pitch0 = np.zeros((n, 6)), np.zeros((n, 6)), np.zeros((n, 6))
    surge[:, 0] = 1.0
    plunge[:, 1] = 1.0
    pitch0[:, 0], pitch0[:, 1], pitch0[:, 5] = -xyz[:, 1], xyz[:, 0], 1.0
    s, p, r0 = surge.ravel(), plunge.ravel(), pitch0.ravel()
    mass_total = float(p @ (M @ p))
    x_cg = float(p @ (M @ r0)) / mass_total
    y_cg = -float(s @ (M @ r0)) / float(s @ (M @ s))
    pitch = r0 - x_cg * p + y_cg * s
    return s, p, pitch, mass_total, x_cg, y_cg


def _rigid_span_problems(d, motions) -> list[str]:
    """The exact rigid ``motions`` ((name, vector) pairs) that are not in the
    span of the data's rigid modes."""
    probs = []
    R = d.phi[:, d.rigid]
    if not R.shape[1]:
        return [("airframe.modal_file: the data have no rigid modes (allowed: the free "
                 "airframe's, with settings.support = 'free'; a clamped one needs "
                 "settings.support = 'clamped')")]
    for name, v in motions:
        c, *_ = np.linalg.lstsq(R, v, rcond=None)
        res = float(np.linalg.norm(R @ c - v) / np.linalg.norm(v))
        if not res <= RIGID_SPAN_TOL:
            probs.append(f"airframe.modal_file: the rigid {name} of the half aircraft is "
                         f"not a combination of the data's {R.shape[1]} rigid modes "
                         f"(relative residual {res:.3g}, allowed: {RIGID_SPAN_TOL:g}): "
                         "the airframe must be free in its plane of symmetry")
    return probs


def _shape_problems(xyz: np.ndarray, phi: np.ndarray, kinds, M,
                    what: str = "the retained set", Mphi: np.ndarray | None = None) -> list[str]:
    """The shapes ``phi`` (6 per grid, columns named by ``kinds``) that move
    the plane of symmetry out of it, or are not M-orthogonal (``Mphi``:
    ``M @ phi`` when the caller has it)."""
    probs = []
    n = len(xyz)
    on_plane = np.nonzero(np.abs(xyz[:, 2]) < 1e-9)[0]
    if on_plane.size:
        anti = np.abs(phi.reshape(n, 6, -1)[on_plane][:, 2:5, :]).max(axis=(0, 1))
        u = np.abs(phi.reshape(n, 6, -1)[:, :3, :]).max(axis=(0, 1))
        bad = np.nonzero(anti > SYMMETRY_TOL * u)[0]
        if bad.size:
            probs.append(f"airframe.modal_file: {bad.size} retained modes (the first: "
                         f"{kinds[bad[0]]} {int(bad[0]) + 1}) move grids on the plane of "
                         "symmetry z = 0 out of it (u_z, theta_x or theta_y; allowed: the "
                         "symmetric half aircraft, T3 R1 R2 fixed there)")
    G = phi.T @ (M @ phi if Mphi is None else Mphi)
    dg = np.sqrt(np.abs(np.diag(G)))
    off = np.abs(G - np.diag(np.diag(G))) / np.outer(dg, dg)
    if off.size and not off.max() <= ORTHOGONALITY_TOL:
        i, j = np.unravel_index(int(np.argmax(off)), off.shape)
        probs.append(f"airframe.modal_file: modes {i + 1} and {j + 1} of {what} are "
                     f"not orthogonal in the data's mass (|phi_i^T M phi_j| / sqrt(m_i m_j) = "
                     f"{off[i, j]:.3g}, allowed: {ORTHOGONALITY_TOL:g}): the shapes and the "
                     "masses are not of one model")
    return probs


def airframe_forms(st: Structure, n_modes: int | None = None) -> BasicForms:
    """The basic forms of an airframe from modal data (see the module docstring).

    Parameters
    ----------
    st : Structure
        From :func:`build_airframe_structure`.
    n_modes : int, optional
        Elastic modes retained (default: the aircraft's ``n_modes``); on the
        ground, the lowest modes of the airframe on its gear
        (:func:`ground_forms`).

    Raises
    ------
    ModeCountError
        More elastic modes asked for than the data has.
    AircraftModelError
        The data's rigid modes or shapes do not fit the aircraft (every problem).
    """
    if st.case == "ground":
        return ground_forms(st, n_modes)
    ac = st.aircraft
    d = ac.airframe.data
    n_modes = ac.n_modes if n_modes is None else int(n_modes)
    elastic = np.nonzero(~d.rigid)[0]
    if n_modes > len(elastic):
        raise ModeCountError(n_modes, len(elastic))
    keep = elastic[:n_modes]
    # C order: the products with the (6, 6 g) section maps stay on the fast path
    phi_el = np.ascontiguousarray(d.phi[:, keep])
    phi_el = phi_el * _orient(st, phi_el)
    # the base structure's mass: the data's whole g-set mass, engines included
    M = MassPieces(NDOF * st.n_nodes, d.mass_row, d.mass_col, d.mass_val, d.mass_piece).matrix()
    m_el = np.einsum("ij,ij->j", phi_el, M @ phi_el)
    omega_el = 2.0 * np.pi * d.f_hz[keep]
    k_el = m_el * omega_el ** 2
    probs = []
    n = st.n_nodes
    xyz = st.coords
    if ac.support == "free":
        _, p, pitch, mass_total, x_cg, y_cg = _rigid_motions(xyz, M)
        probs += _rigid_span_problems(d, (("plunge", p), ("pitch", pitch)))
        phi = np.ascontiguousarray(np.column_stack([p, pitch, phi_el]))
        kinds = ("plunge", "pitch") + ("elastic",) * n_modes
        m_diag = np.concatenate([[mass_total, float(pitch @ (M @ pitch))], m_el])
        k_diag = np.concatenate([[0.0, 0.0], k_el])
        cg = np.array([x_cg, y_cg, 0.0])
    else:
        if d.rigid.any():
            probs.append(f"airframe.modal_file: the data have {int(d.rigid.sum())} rigid modes "
                         "(allowed: none with settings.support = 'clamped')")
        p = np.zeros(n * 6)
        p[1::6] = 1.0
        mass_total = float(p @ (M @ p))
        r0 = np.zeros((n, 6))
        r0[:, 1] = xyz[:, 0]
        x_cg = float(p @ (M @ r0.ravel())) / mass_total
        phi, kinds, m_diag, k_diag = phi_el, ("elastic",) * n_modes, m_el, k_el
        cg = np.array([x_cg, np.nan, 0.0])
    probs += _shape_problems(xyz, phi, kinds, M)
    if probs:
        raise AircraftModelError(probs, _source(ac))
    M_hh, K_hh = np.diag(m_diag), np.diag(k_diag)
    omega = np.sqrt(k_diag / m_diag)
    zeta = np.array([0.0 if k != "elastic" else ac.modal_damping for k in kinds])
    D_hh = np.diag(2.0 * zeta * omega * m_diag)
    rigid = [j for j, k in enumerate(kinds) if k != "elastic"]
    K_cat = _energy_categories(st, phi, rigid)
    return BasicForms(structure=st, phi=phi, phi_gh=phi, kind=kinds, f_hz=omega / (2 * np.pi),
                      M_hh=M_hh, K_hh=K_hh, D_hh=D_hh,
                      K_cat_hh={"airframe": K_hh.copy()} if K_cat is None else K_cat,
                      cg=cg, mass=mass_total)


def _gear_matrices(st: Structure) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """The landing gear's stiffness and damping on the structure's DOFs
    [N/m, N s/m]: each leg's oleo spring and damper between the vertical
    DOF of its attach grid and its unsprung mass, its tyre from the unsprung
    mass to the runway (vertical only, as :meth:`~.model._Builder.add_gear`)."""
    N = NDOF * st.n_nodes
    K, C = Triplets(N), Triplets(N)
    for g in st.aircraft.gear:
        a, u = st.gear_nodes[g.name]
        K.add_spring(NDOF * a + 1, NDOF * u + 1, g.oleo_stiffness)
        K.add_spring(NDOF * u + 1, None, g.tyre_stiffness)
        C.add_spring(NDOF * a + 1, NDOF * u + 1, g.oleo_damping)
    return K.csr(), C.csr()


def ground_forms(st: Structure, n_modes: int | None = None) -> BasicForms:
    """The basic forms of an airframe from modal data standing on its gear,
    by component-mode synthesis.

    The coordinates are the free airframe's modes and one vertical DOF per
    unsprung mass: ``u_g = B c + sum_l e_l z_l`` with ``B = [plunge, pitch,
    phi_1 .. phi_N]`` (the exact rigid plunge and pitch about the centre of
    mass, as in flight, then **every** elastic mode of the file), ``z_l``
    the vertical motion of leg ``l``'s unsprung mass.  Leg ``l`` couples
    them through the vertical motion of its attach grid ``a_l``, the row
    ``v_l = B[6 a_l + 1]`` (aircraft axes), as the beam builder's gear does
    (:meth:`~.model._Builder.add_gear`): the energies

        V = 1/2 c^T diag(k_B) c + sum_l 1/2 k_o,l (v_l c - z_l)^2 + 1/2 k_t,l z_l^2
        T = 1/2 c_dot^T diag(m_B) c_dot + sum_l 1/2 m_u,l z_l_dot^2
        R = sum_l 1/2 c_o,l (v_l c_dot - z_l_dot)^2      (the oleo dampers)

    with ``m_B = B^T M B`` from the data's mass and ``k_B = m_B omega^2``
    from its frequencies (0 for plunge and pitch).  The in-vacuo eigenproblem
    of (K, M) is solved as the beam builder solves its own (the flexibility
    form of the diagonally scaled stiffness, :func:`~.modes.flexibility_eigenpairs`);
    its ``n_modes`` lowest modes, on every grid ``B y_c`` and on the unsprung
    nodes ``y_z``, are the basic forms, normalised as the beam builder's.

    Rigid motions, by structure: the gear is vertical only, so it restrains
    exactly the rigid motions that move an attach grid vertically, plunge and
    pitch (two legs at different x); surge moves no grid vertically
    (its vertical rows are zero by construction), stays a free rigid motion
    and is left out, as the beam builder leaves it out on the ground
    (:func:`~.modes.rigid_body_modes`: surge only).  Every ground mode is
    therefore elastic (kind ``elastic``): the modal damping ``zeta`` applies
    to all of them, and the oleo dampers add ``phi^T C phi`` to ``D_hh``
    (the beam builder's damping, term for term).  The file's own rigid
    modes are not coordinates: they are checked to span plunge and pitch
    (as in flight) and replaced by the exact ones; the basis (surge
    included) is checked M-orthogonal.

    With the file's complete basis (every mode of the independent DOFs) the
    synthesis is an exact change of coordinates and the forms are the beam
    builder's own ground forms; a truncated file gives the Rayleigh-Ritz
    approximation from its modes (each frequency from above).

    Nearly repeated frequencies: the canonical basis of a cluster is taken
    on the physical shapes (:func:`~.modes.canonical_clusters` with a weight
    per DOF of the structure), so it does not depend on the file's modes.

    Parameters
    ----------
    st : Structure
        From :func:`build_airframe_structure` with ``case = "ground"``.
    n_modes : int, optional
        Ground modes retained (default: the aircraft's ``n_modes``), at most
        2 + the file's elastic modes + the legs.

    Raises
    ------
    ModeCountError
        More modes asked for than the synthesis has.
    FlexibilityError
        The airframe on its gear is not stiff (the legs restrain no pitch).
    AircraftModelError
        The data's rigid modes or shapes do not fit the aircraft (every problem).
    """
    ac = st.aircraft
    d = ac.airframe.data
    n_modes = ac.n_modes if n_modes is None else int(n_modes)
    g = len(d.grid_id)
    legs = ac.gear
    elastic = np.nonzero(~d.rigid)[0]
    n_b = 2 + len(elastic)
    n_c = n_b + len(legs)
    if n_modes > n_c:
        raise ModeCountError(n_modes, n_c)
    xyz = d.xyz
    M = MassPieces(NDOF * g, d.mass_row, d.mass_col, d.mass_val, d.mass_piece).matrix()
    s, p, pitch, _, _, _ = _rigid_motions(xyz, M)
    probs = _rigid_span_problems(d, (("plunge", p), ("pitch", pitch)))
    phi_el = d.phi[:, elastic]
    # each elastic shape to a largest entry of 1 (the scale of the coordinates
    # only, never 0: gen_mass > 0; the forms are normalised after the solution)
    B = np.column_stack([p, pitch, phi_el / np.abs(phi_el).max(axis=0)])
    del phi_el
    MB = M @ B
    what = "the basis on the gear (plunge, pitch, the file's elastic modes)"
    probs += _shape_problems(xyz, B, ("plunge", "pitch") + ("elastic",) * len(elastic), M,
                             what, MB)
    m_b = np.einsum("ij,ij->j", B, MB)
    # surge, the free rigid motion left out, must not be in the basis either
    off = np.abs(s @ MB) / np.sqrt(float(s @ (M @ s)) * m_b)
    if not off.max() <= ORTHOGONALITY_TOL:
        j = int(np.argmax(off))
        probs.append(f"airframe.modal_file: mode {j + 1} of {what} is not orthogonal to the "
                     f"rigid surge in the data's mass (|s^T M phi| / sqrt(m_s m) = "
                     f"{off[j]:.3g}, allowed: {ORTHOGONALITY_TOL:g}): the file's modes are not "
                     "the free airframe's")
    del MB
    if probs:
        raise AircraftModelError(probs, _source(ac))
    k_b = np.r_[0.0, 0.0, m_b[2:] * (2.0 * np.pi * d.f_hz[elastic]) ** 2]
    Ks = np.diag(np.r_[k_b, [gl.tyre_stiffness for gl in legs]])
    Ms = np.diag(np.r_[m_b, [gl.unsprung_mass for gl in legs]])
    for k, gl in enumerate(legs):
        e = np.zeros(n_c)
        e[:n_b] = B[NDOF * st.gear_nodes[gl.name][0] + 1]
        e[n_b + k] = -1.0
        Ks += gl.oleo_stiffness * np.outer(e, e)
    # kd > 0: every coordinate is elastic (k_B > 0) or on a spring (plunge and
    # pitch on the oleos, the unsprung masses on the tyres)
    sc = 1.0 / np.sqrt(np.diag(Ks))
    Kss = Ks * sc[:, None] * sc[None, :]
    U, info = lapack.dpotrf(Kss, lower=0, clean=1)
    if info > 0:
        raise FlexibilityError("ground", info - 1, 0.0)
    rcond, _ = lapack.dpocon(U, float(np.abs(Kss).sum(axis=0).max()))
    if not rcond >= RCOND_MIN:
        # the softest direction: the deflection under a uniform load
        z = la.cho_solve((U, False), np.ones(n_c))
        raise FlexibilityError("ground", int(np.argmax(np.abs(z))), float(rcond))
    mu, Z = flexibility_eigenpairs(U, Ms * sc[:, None] * sc[None, :], n_modes)
    y = sc[:, None] * la.solve_triangular(U, Z)
    # the shapes on every DOF of the structure: the grids, then the unsprung masses
    shapes = np.zeros((NDOF * st.n_nodes, y.shape[1]))
    shapes[:NDOF * g] = B @ y[:n_b]
    for k, gl in enumerate(legs):
        shapes[NDOF * st.gear_nodes[gl.name][1] + 1] = y[n_b + k]
    del B
    w = 1.0 + np.arange(NDOF * st.n_nodes) / (NDOF * st.n_nodes)
    mu, shapes = canonical_clusters(mu, shapes, w)
    mu, phi = mu[:n_modes], np.ascontiguousarray(shapes[:, :n_modes])
    del shapes
    phi *= _orient(st, phi)
    # the structure's mass: the data's whole g-set mass and the unsprung masses
    Mg = sp.csr_matrix((np.r_[d.mass_val, [gl.unsprung_mass for gl in legs]],
                        (np.r_[d.mass_row, [NDOF * st.gear_nodes[gl.name][1] + 1 for gl in legs]],
                         np.r_[d.mass_col, [NDOF * st.gear_nodes[gl.name][1] + 1 for gl in legs]])),
                       shape=(NDOF * st.n_nodes,) * 2)
    # generalised masses from M, stiffnesses from them and the eigenvalues (as
    # the beam builder: round-off relative to each mode)
    m_el = np.einsum("ij,ij->j", phi, Mg @ phi)
    k_el = m_el / mu
    K_gear, C_gear = _gear_matrices(st)
    Kg_hh = phi.T @ (K_gear @ phi)
    Kg_hh = 0.5 * (Kg_hh + Kg_hh.T)
    M_hh, K_hh = np.diag(m_el), np.diag(k_el)
    omega = np.sqrt(k_el / m_el)
    D_hh = np.diag(2.0 * ac.modal_damping * omega * m_el) + phi.T @ (C_gear @ phi)
    D_hh = 0.5 * (D_hh + D_hh.T)
    K_cat = _energy_categories(st, phi, [])
    if K_cat is None:
        K_cat = {"airframe": K_hh - Kg_hh}
    K_cat["gear"] = Kg_hh
    # mass and centre of mass of the half aircraft on its gear (unsprung
    # masses included), as the beam builder's ground case
    pl = np.zeros(NDOF * st.n_nodes)
    pl[1::NDOF] = 1.0
    mass_total = float(pl @ (Mg @ pl))
    r0 = np.zeros((st.n_nodes, NDOF))
    r0[:, 1] = st.coords[:, 0]
    x_cg = float(pl @ (Mg @ r0.ravel())) / mass_total
    return BasicForms(structure=st, phi=phi, phi_gh=phi, kind=("elastic",) * n_modes,
                      f_hz=omega / (2 * np.pi), M_hh=M_hh, K_hh=K_hh, D_hh=D_hh,
                      K_cat_hh=K_cat, cg=np.array([x_cg, np.nan, 0.0]), mass=mass_total)
