"""The beam builder's airframe as a Nastran stick deck (pyNastran's writer).

The deck (SI: kg, m, s, N; ``PARAM WTMASS 1.0``) has one GRID per node
(id = node + 1, basic frame), one CBAR/PBAR per beam element (its mean
section: ``A = EA/E``, ``I1 = EI_2/E`` (the vertical), ``I2 = EI_3/E``,
``J = GJ/G`` on MAT1 ``E``, ``G``, ``RHO = 0``, the mass per length as NSM,
orientation vector the element's e2), ``PARAM COUPMASS 1``, a CONM2 per
lumped mass (the engines rigidly attached: mass at the offset of the centre
of mass, the inertia tensor; CONM1 where the mass is not a rigid body's),
CELAS2 for the gear springs (ground case), RBE2 (123456) for the rigid
links, SPC1 for the fixed DOF (the plane of symmetry, a clamped fuselage)
and EIGRL.

What the stick CBARs cannot say exactly, the beam builder's sections varying
linearly along an element, the mass axis offset from the elastic axis, the
sections' rotary and torsional inertia, is a DMIG correction of the g-set,
one per element on its two grids (``KC<eid>``, ``MC<eid>``, the builder's
element minus the deck's CBAR), and one more for the rest (``KCORRL``,
``MCORRL``: the CONM2 printing and what the elements' DMIG printing left
out), selected by the case control (``K2GG = KC1, KC2, ...``, continued
lines of at most 72 columns).  The deck's K and M are then the builder's to
round-off: the round trip gives the same basic forms, and a free body (a
wing section's grids) takes each element's correction with the element, as
the beam builder cuts: the importer keeps such a DMIG as one piece
(:func:`~.deck._pieces`).  ``correction=False`` writes the plain stick model
(a model of the same airframe, not the same matrices).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import scipy.sparse as sp

__all__ = ["E_REF", "export_aircraft", "export_structure"]

E_REF = 7.0e10          # [Pa] the MAT1 the properties are expressed in (aluminium)
G_REF = E_REF / 2.6


def _rigid_mass(Mn):
    """(m, offset c, inertia about the centre of mass) of a 6x6 rigid-body
    mass matrix, or None when it is not one."""
    m = float(Mn[0, 0])
    if m <= 0.0 or not np.allclose(Mn[:3, :3], m * np.eye(3), rtol=1e-13, atol=0.0):
        return None
    Sc = -Mn[:3, 3:] / m                       # skew(c)
    c = np.array([Sc[2, 1], Sc[0, 2], Sc[1, 0]])
    if not np.allclose(Sc, -Sc.T, rtol=0.0, atol=1e-13 * max(1.0, np.abs(Sc).max())):
        return None
    Ic = Mn[3:, 3:] + m * Sc @ Sc
    return m, c, 0.5 * (Ic + Ic.T)


def _bdf(st, bld, n_modes):
    from .deck import bdf_class

    model = bdf_class()(debug=None)
    model.sol = 103
    model.executive_control_lines = ["SOL 103", "CEND"]
    coords = st.coords
    n = st.n_nodes
    for i in range(n):
        model.add_grid(i + 1, [float(v) for v in coords[i]])
    model.add_mat1(1, E_REF, G_REF, None, rho=0.0)
    model.add_param("COUPMASS", [1])
    model.add_param("WTMASS", [1.0])
    for k, (a, b, _comp, _cat, up, sa, sb) in enumerate(bld.elements):
        s = sa.lerp(sb, 0.5)
        eid = k + 1
        model.add_pbar(eid, 1, A=s.EA / E_REF, i1=s.EI_2 / E_REF, i2=s.EI_3 / E_REF,
                       j=s.GJ / G_REF, nsm=s.m, comment="")
        R = st.elements[k].R
        model.add_cbar(eid, eid, [a + 1, b + 1], [float(v) for v in R[1]], None)
    eid = len(bld.elements)
    for nd, Mn in list(bld.lumped) + list(bld.engine_lumps):
        eid += 1
        rb = _rigid_mass(Mn)
        if rb is None:
            model.add_conm1(eid, nd + 1, np.asarray(Mn, float))
        else:
            m, c, Ic = rb
            model.add_conm2(eid, nd + 1, m, cid=0, X=[float(v) for v in c],
                            I=[float(Ic[0, 0]), float(-Ic[1, 0]), float(Ic[1, 1]),
                               float(-Ic[2, 0]), float(-Ic[2, 1]), float(Ic[2, 2])])
    for a, b, dof, k_, _cat in bld.springs:
        eid += 1
        model.add_celas2(eid, float(k_), [a + 1, 0 if b is None else b + 1], c1=dof + 1,
                         c2=0 if b is None else dof + 1)
    # constraints from the builder's reduction T: a node all of whose rows are
    # zero is fixed; a node none of whose DOF is independent follows its
    # (root) master; the zero rows of an independent node are fixed DOF
    T = st.T.tocsr()
    indep = {int(d) for d in st.full_index}
    spc: dict[str, list[int]] = {}
    for i in range(n):
        rows = [T.getrow(6 * i + c) for c in range(6)]
        own = [6 * i + c in indep for c in range(6)]
        if not any(own) and any(r.nnz for r in rows):
            masters = {int(st.full_index[j]) // 6 for r in rows for j in r.indices}
            (m_,) = masters
            eid += 1
            model.add_rbe2(eid, m_ + 1, "123456", [i + 1])
            continue
        fixed = "".join(str(c + 1) for c in range(6) if rows[c].nnz == 0)
        if fixed:
            spc.setdefault(fixed, []).append(i + 1)
    for comps, nodes in sorted(spc.items()):
        model.add_spc1(1, comps, nodes)
    n_rigid = 3 if st.aircraft.support == "free" and st.case == "flight" else \
        (1 if st.aircraft.support == "free" else 0)
    model.add_eigrl(1, nd=n_modes + n_rigid, norm="MAX")
    return model


def _case_control(model):
    from pyNastran.bdf.case_control_deck import CaseControlDeck

    lines = ["TITLE = EnginePylonWing airframe (epw_mmae beam builder)", "SPC = 1",
             "METHOD = 1", "DISPLACEMENT(PLOT) = ALL",
             "SUBCASE 1", "  LABEL = normal modes", "BEGIN BULK"]
    model.case_control_deck = CaseControlDeck(lines)


def _selection(key: str, names: list[str]) -> list[str]:
    """``K2GG = A, B, ...`` as case control lines of at most 72 characters
    (a line ending in a comma continues on the next, as Nastran reads it)."""
    lines, cur = [], f"{key} = "
    for k, name in enumerate(names):
        item = name + ("," if k < len(names) - 1 else "")
        if len(cur) + len(item) + 1 > 72:
            lines.append(cur.rstrip())
            cur = "    "
        cur += item + " "
    lines.append(cur.rstrip())
    return lines


def _write(model, path: Path, selections: dict | None = None):
    """The deck, with the DMIG selections (``{"K2GG": [names]}``) written into
    its case control by hand: pyNastran prints a name list as one line, which
    Nastran's 72-column case control would cut."""
    model.write_bdf(str(path), size=16, is_double=False, enddata=True)
    if not selections:
        return
    text = path.read_text(encoding="utf-8")
    at = text.index("\nSUBCASE 1\n") + 1
    add = "".join(line + "\n" for key, names in selections.items() if names
                  for line in _selection(key, names))
    path.write_text(text[:at] + add + text[at:], encoding="utf-8")


def _printed(dmigs):
    """The values of each DMIG ``(name, gc_j, gc_i, vals)`` as its large-field
    card prints them (written and read back, all in one deck)."""
    from pyNastran.bdf.bdf import BDF

    m = BDF(debug=None)
    for name, gc_j, gc_i, vals in dmigs:
        m.add_dmig(name, 6, 2, 2, 0, None, gc_j, gc_i, [float(v) for v in vals])
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "dmig.bdf"
        m.write_bdf(str(p), size=16, enddata=True)
        back = BDF(debug=None)
        back.read_bdf(str(p), punch=True)
    out = []
    for name, gc_j, gc_i, _ in dmigs:
        d = back.dmig[name]
        got = {(tuple(map(int, a)), tuple(map(int, b))): float(v)
               for a, b, v in zip(d.GCj, d.GCi, d.Real)}
        out.append(np.array([got[(tuple(a), tuple(b))] for a, b in zip(gc_j, gc_i)]))
    return out


def _lower(D: sp.spmatrix):
    """The lower triangle of a symmetric g-set matrix as DMIG columns:
    ``(gc_j, gc_i, vals)`` (grid = node + 1, component 1-6)."""
    D = sp.tril(D.tocoo()).tocoo()
    keep = D.data != 0.0
    r, c, v = D.row[keep], D.col[keep], D.data[keep]
    order = np.lexsort((r, c))
    r, c, v = r[order], c[order], v[order]
    gc_j = [(int(j) // 6 + 1, int(j) % 6 + 1) for j in c]
    gc_i = [(int(i) // 6 + 1, int(i) % 6 + 1) for i in r]
    return gc_j, gc_i, v


def _card_matrices(pieces, labels, N: int) -> dict:
    """The deck's g-set matrix of each card, ``{label: csr}``, from a
    :class:`~.deck.Reduced`'s pieces (both triangles, halves)."""
    r, c, v, piece = pieces[:4]
    out = {}
    order = np.argsort(piece, kind="stable")
    bounds = np.searchsorted(piece[order], np.arange(len(labels) + 1))
    for j, lab in enumerate(labels):
        s = order[bounds[j]:bounds[j + 1]]
        out[lab] = sp.csr_matrix((v[s], (r[s], c[s])), shape=(N, N))
    return out


def export_structure(st, bld, out_dir, correction: bool = True, n_modes: int | None = None):
    """Write ``airframe.bdf`` for a built structure and its builder
    (:func:`epw_mmae.structure.model._builder`); returns its path."""
    from ..structure.fe import beam_element
    from ..structure.model import _assemble
    from .deck import read_deck

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    n_modes = st.aircraft.n_modes if n_modes is None else n_modes
    model = _bdf(st, bld, n_modes)
    _case_control(model)
    path = out / "airframe.bdf"
    if not correction:
        _write(model, path)
        return path
    with tempfile.TemporaryDirectory() as tmp:
        plain = Path(tmp) / "plain.bdf"
        _write(model, plain)
        red = read_deck(plain)
    pos = {int(d): j for j, d in enumerate(red.f_dofs)}
    if sorted(pos) != sorted(int(d) for d in st.full_index):
        raise RuntimeError("export: the deck's independent DOF are not the builder's (a bug)")
    if not np.array_equal(red.grid_ids, np.arange(1, st.n_nodes + 1)):
        raise RuntimeError("export: the deck's grids are not the builder's nodes (a bug)")
    if np.any(red.cd_frames != np.eye(3)):
        raise RuntimeError("export: the deck's grids are not in the basic frame (a bug)")
    full = _assemble(bld, st.coords, st.T)
    N = 6 * st.n_nodes
    labels = red.stiff_pieces[4]
    cards = {"K": _card_matrices(red.stiff_pieces, labels, N),
             "M": _card_matrices(red.mass_pieces, labels, N)}
    # each element's correction (the builder's element minus the deck's CBAR) as
    # a DMIG of its own, KC<eid> and MC<eid>, on the element's two grids: the
    # importer keeps a DMIG whose grids all couple as one piece, as an element, so
    # a free body takes an element's correction with the element (the beam
    # builder's cut: the element cut by a section stays wholly inboard).  What
    # is left, the other cards' printing (CONM2) and what the elements' DMIG
    # printing (10-11 digits in the large field) left out, is one more DMIG,
    # KCORRL and MCORRL: the deck's K and M are the builder's to round-off
    dmigs = {"K": [], "M": []}
    if len(bld.elements) > 999999:
        raise ValueError(f"export-nastran: {len(bld.elements)} beam elements (allowed: at most "
                         "999999, the DMIG names KC<eid>, MC<eid> have at most 8 characters)")
    for k, (a, b, _comp, _cat, up, sa, sb) in enumerate(bld.elements):
        eid = k + 1
        Ke, Me, _ = beam_element(st.coords[a], st.coords[b], up, sa, sb)
        idx = np.r_[6 * a:6 * a + 6, 6 * b:6 * b + 6]
        for which, E in (("K", sum(Ke.values())), ("M", Me)):
            deck = cards[which][f"CBAR {eid}"][idx][:, idx].toarray()
            D = E - deck
            D = 0.5 * (D + D.T)
            rr, cc = np.meshgrid(idx, idx, indexing="ij")
            gc_j, gc_i, vals = _lower(sp.coo_matrix((D.ravel(), (rr.ravel(), cc.ravel())),
                                                    shape=(N, N)))
            if len(vals):
                dmigs[which].append((f"{which}C{eid}", gc_j, gc_i, vals))
    selections = {}
    for which, A, B in (("K", full["K_full"], red.K_gg), ("M", full["M_full"], red.M_gg)):
        printed = _printed(dmigs[which])
        rest = sp.csr_matrix(A) - B
        for (name, gc_j, gc_i, _), vals in zip(dmigs[which], printed):
            model.add_dmig(name, 6, 2, 2, 0, None, gc_j, gc_i, [float(v) for v in vals])
            rows = [6 * (g - 1) + c - 1 for g, c in gc_i]
            cols = [6 * (g - 1) + c - 1 for g, c in gc_j]
            P = sp.coo_matrix((vals, (rows, cols)), shape=(N, N))
            rest = rest - (P + sp.triu(P.T, 1))
        rest = 0.5 * (rest + rest.T)
        names = [d[0] for d in dmigs[which]]
        gc_j, gc_i, vals = _lower(rest)
        if len(vals):
            name = f"{which}CORRL"
            model.add_dmig(name, 6, 2, 2, 0, None, gc_j, gc_i, [float(v) for v in vals])
            names.append(name)
        selections[f"{which}2GG"] = names
    _write(model, path, selections)
    return path


def export_aircraft(aircraft=None, out_dir="nastran", case="flight", correction=True):
    """The aircraft file's (default: the built-in example's) airframe as a deck."""
    from ..aircraft import load_aircraft
    from ..structure.model import _builder, build_structure

    ac = load_aircraft(aircraft)
    st = build_structure(ac, case)
    bld, _ = _builder(ac, case)
    return export_structure(st, bld, out_dir, correction=correction)
