"""The beam builder's airframe as modal data and its ``[airframe]`` table.

The beam builder's base structure (flight case) written as an airframe from
modal data (:mod:`epw_mmae.modal_data`): its nodes as grids (id = node + 1,
as the Nastran export numbers them), its basic forms on every node (plunge
and pitch flagged rigid), its mass as pieces (each element's consistent
mass ``CBAR <k + 1>``, each lumped mass and each rigidly attached engine a
``CONM2``/``CONM1`` numbered after the elements, as in the export), and the
``[airframe]`` table that maps them back onto the aircraft (the gear legs
on the fuselage nodes at their stations, as the beam builder's ground case
has them).  An aircraft
file with both gives the beam builder's own coupled model through the
``[airframe]`` path: the test of that path independent of Nastran, and a
template of the mapping.
"""

from __future__ import annotations

import numpy as np

from ..aircraft import Aircraft
from ..modal_data import FORMAT
from .fe import NDOF, beam_element
from .model import _builder, build_structure
from .modes import basic_forms, rigid_body_modes

__all__ = ["airframe_table", "beam_modal_data", "table_toml"]


def _rigid_mass_card(Mn) -> str:
    """``CONM2`` for a rigid body's 6x6 mass (the export writes it so), else ``CONM1``."""
    m = float(Mn[0, 0])
    rigid = m > 0.0 and np.allclose(Mn[:3, :3], m * np.eye(3), rtol=1e-13, atol=0.0)
    return "CONM2" if rigid else "CONM1"


def _stiffness(st, bld, labels):
    """(rows, cols, vals, piece) of the full-DOF stiffness: each element's
    (the pieces ``CBAR <k + 1>`` of :func:`_pieces`, ``labels``)."""
    rows, cols, vals, piece = [], [], [], []
    coords = st.coords
    for k, (a, b, _comp, _cat, up, sa, sb) in enumerate(bld.elements):
        Ke, _, _ = beam_element(coords[a], coords[b], up, sa, sb)
        A = sum(Ke.values())
        A = 0.5 * (A + A.T)
        dofs = np.r_[NDOF * a:NDOF * a + 6, NDOF * b:NDOF * b + 6]
        I, J = np.meshgrid(dofs, dofs, indexing="ij")
        nz = A != 0.0
        rows.append(I[nz])
        cols.append(J[nz])
        vals.append(A[nz])
        piece.append(np.full(int(nz.sum()), labels.index(f"CBAR {k + 1}")))
    cat = np.concatenate
    return cat(rows), cat(cols), cat(vals), cat(piece)


def _pieces(st, bld):
    """(rows, cols, vals, piece, labels) of the full-DOF mass, engines included."""
    rows, cols, vals, piece, labels = [], [], [], [], []

    def add(dofs, A, label):
        A = 0.5 * (np.asarray(A, float) + np.asarray(A, float).T)
        I, J = np.meshgrid(dofs, dofs, indexing="ij")
        nz = A != 0.0
        rows.append(I[nz])
        cols.append(J[nz])
        vals.append(A[nz])
        piece.append(np.full(int(nz.sum()), len(labels)))
        labels.append(label)

    for k, el in enumerate(st.elements):
        add(np.r_[NDOF * el.a:NDOF * el.a + 6, NDOF * el.b:NDOF * el.b + 6],
            st.element_mass[k], f"CBAR {k + 1}")
    eid = len(st.elements)
    for nd, Mn in list(bld.lumped) + list(bld.engine_lumps):
        eid += 1
        add(np.r_[NDOF * nd:NDOF * nd + 6], Mn, f"{_rigid_mass_card(Mn)} {eid}")
    cat = np.concatenate
    return cat(rows), cat(cols), cat(vals), cat(piece), labels


def beam_modal_data(ac: Aircraft, n_modes: int | str | None = None) -> dict:
    """The arrays of a modal-data file (epw-modal/2, SI) of the beam
    builder's airframe of ``ac`` in flight (for
    :func:`epw_mmae.modal_data.write_modal_data`).

    Parameters
    ----------
    ac : Aircraft
    n_modes : int or "all", optional
        Elastic modes written (default: the aircraft's ``n_modes``); ``"all"``:
        every elastic mode of the independent DOFs, the complete basis (with
        the rigid plunge and pitch, all but surge, which the basic forms
        leave out).
    """
    st = build_structure(ac, "flight")
    bld, _ = _builder(ac, "flight")
    if n_modes == "all":
        n_modes = len(st.full_index) - rigid_body_modes(st)[0].shape[1]
    forms = basic_forms(st, n_modes)
    if bld.springs:
        raise ValueError("beam_modal_data: the flight case has no springs (a bug)")
    r, c, v, piece, labels = _pieces(st, bld)
    kr, kc, kv, kp = _stiffness(st, bld, labels)
    n = st.n_nodes
    return {
        "format": np.array(FORMAT), "units": np.array("SI"), "wtmass": np.array(1.0),
        "source": np.array(f"epw_mmae beam builder, aircraft {ac.name!r}"),
        "grid_id": np.arange(1, n + 1, dtype=np.int64), "xyz": np.asarray(st.coords, float),
        "cd_frame": np.tile(np.eye(3), (n, 1, 1)),
        "f_hz": np.asarray(forms.f_hz, float),
        "rigid": np.array([k != "elastic" for k in forms.kind]),
        "gen_mass": np.diag(forms.M_hh).copy(), "gen_stiffness": np.diag(forms.K_hh).copy(),
        "phi": forms.phi_gh.reshape(n, 6, forms.n_h), "not_used": np.array(""),
        "mass_row": r.astype(np.int64), "mass_col": c.astype(np.int64), "mass_val": v,
        "mass_piece": piece.astype(np.int64), "piece_label": np.array(labels),
        "stiff_row": kr.astype(np.int64), "stiff_col": kc.astype(np.int64), "stiff_val": kv,
        "stiff_piece": kp.astype(np.int64),
    }


def airframe_table(ac: Aircraft, modal_file: str) -> dict:
    """The ``[airframe]`` table (a dict) mapping :func:`beam_modal_data` of
    ``ac`` back onto it: the reference axes, the engines' attach grids and
    mass cards, every section with its free body."""
    st = build_structure(ac, "flight")
    bld, _ = _builder(ac, "flight")
    eng_card = {}
    eid = len(st.elements) + len(bld.lumped)
    for nd, _Mn in bld.engine_lumps:
        eid += 1
        eng_card[nd] = eid
    wing = [int(i) for i in st.spans["wing"]]

    def section(name):
        sec = st.sections[name]
        if name.endswith("pylon_root"):
            toward = st.attach_node[name.split(".")[0]]
        else:
            j = wing.index(sec.node)
            toward = wing[min(j + 1, len(wing) - 1)]
        return {"grid": sec.node + 1, "toward": int(toward) + 1,
                "free_body": [int(i) + 1 for i in sec.outboard_nodes]}

    table = {"modal_file": modal_file, "units": "SI", "wing_axis": [i + 1 for i in wing]}
    if "tail" in st.spans:
        table["tail_axis"] = [int(i) + 1 for i in st.spans["tail"]]
    table["fuselage_axis"] = [int(i) + 1 for i in st.fuselage_nodes]
    table["wing_root"] = section("wing_root")
    table["engines"] = {
        e: {"grid": st.attach_node[e] + 1, "mass_element": eng_card[st.attach_node[e]],
            "wing_section": section(f"{e}.wing_section"),
            "pylon_root": section(f"{e}.pylon_root")}
        for e in ac.engine_names}
    if ac.gear:
        # each leg's oleo on the fuselage node at its station, as add_gear puts it
        table["gear"] = {g.name: {"grid": bld.fus_node(g.x) + 1} for g in ac.gear}
    return table


def _value(v) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    return repr(v)


def table_toml(table: dict, name: str = "airframe") -> str:
    """A nested dict of strings, integers and lists as TOML text (tables
    after the plain keys)."""
    plain = [f"{k} = {_value(v)}" for k, v in table.items() if not isinstance(v, dict)]
    out = [f"[{name}]", *plain, ""]
    for k, v in table.items():
        if isinstance(v, dict):
            out.append(table_toml(v, f"{name}.{k}"))
    return "\n".join(out)
