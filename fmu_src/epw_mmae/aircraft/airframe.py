"""The aircraft file's ``[airframe]`` table: the airframe's own modal data.

Instead of the beam builder's basic forms, the base structure's modes come
from a modal-data file (:mod:`epw_mmae.modal_data`, ``epw-modal/2``: the
shapes at every grid and the g-set mass as pieces), made for instance by the
Nastran importer.  The table maps the file's grids onto the paper's system:

===========================  ====================================================
key                          meaning
===========================  ====================================================
``modal_file``               the ``.npz``, relative to the aircraft file
``deck``                     not supported here (see :data:`DECK_REFUSAL`)
``units``                    ``SI`` or ``in-lbf-s`` (WTMASS already applied);
                             needed when the file says ``unstated``, else it
                             must agree with the file
``axes``                     the basic axes along the aircraft's x (forward),
                             y (up), z (starboard), e.g. ``["-x", "z", "y"]``
                             for x aft, y starboard, z up (default: the same)
``wing_axis``                grid ids of the wing reference axis, root to tip
``tail_axis``                grid ids of the tail reference axis (with a tail)
``fuselage_axis``            optional: grid ids of the fuselage axis (tone names)
``wing_root``                a section table (below)
``engines.<e>.grid``         the grid where the engine's six bonds tie it to its
                             pylon (the attach point O_d)
``engines.<e>.mass_element`` the id of the CONM2/CONM1 that holds the engine's
                             mass, rigidly, in the deck
``engines.<e>.wing_section`` a section table: the wing cut inboard of the pylon
``engines.<e>.pylon_root``   a section table: the pylon cut at the wing
``gear.<leg>.grid``          the grid where gear leg ``<leg>``'s oleo attaches
                             (its vertical motion drives the oleo; the ground
                             case needs one for each ``[[gear]]`` leg)
===========================  ====================================================

A section table has ``grid`` (the loads are about its position), ``toward``
(z_s of the section frame points from ``grid`` to it; default: the next
wing-axis grid outboard, for a pylon root the engine's grid) and
``free_body`` (the grids outboard of the cut: its mass is that of the pieces
wholly on these grids, as Nastran's MONPNT1 sums its grids).

Units are stated, never guessed: an ``in-lbf-s`` file is converted to SI
once, here (lengths x 0.0254, masses by the energy they carry).  The
convention is the beam builder's: aircraft axes (x forward, y up, z to
starboard), the starboard half aircraft, symmetric about ``z = 0``.
"""

from __future__ import annotations

import hashlib
import io
import itertools
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..modal_data import FORMAT, ModalFileError, read_modal_data

__all__ = ["DECK_REFUSAL", "IN_LBF_S", "Airframe", "AirframeEngine", "AirframeSection",
           "ModalData", "read_airframe"]

#: [m per in, N per lbf] the in-lbf-s set
IN_LBF_S = (0.0254, 4.4482216152605)

DECK_REFUSAL = ("reading a deck from the aircraft file is not supported (pyNastran needs "
                "numpy < 2, the FMUs numpy >= 2): make the modal file in the Nastran "
                "environment, `python -m harness modes --nastran DECK --units SI --out "
                "airframe.npz`, and name it as modal_file")

_KEYS = ("modal_file", "deck", "units", "axes", "wing_axis", "tail_axis", "fuselage_axis",
         "wing_root", "engines", "gear", "note")
_AXIS_NAMES = {"x": 0, "y": 1, "z": 2}
_ENGINE_KEYS = ("grid", "mass_element", "wing_section", "pylon_root", "note")
_SECTION_KEYS = ("grid", "toward", "free_body", "note")
_GEAR_KEYS = ("grid", "note")


@dataclass(frozen=True, eq=False)
class ModalData:
    """The validated modal data in SI (aircraft axes).

    Attributes
    ----------
    grid_id : ndarray (g,) of int
    xyz : ndarray (g, 3)
        Grid positions [m].
    f_hz : ndarray (n,)
        Frequencies [Hz], ascending, 0 for the rigid modes.
    rigid : ndarray (n,) of bool
    phi : ndarray (6 g, n)
        Shapes, six DOFs per grid [m, rad] (not normalised).
    mass_row, mass_col : ndarray (e,) of int
    mass_val : ndarray (e,)
        The g-set mass as triplets [kg, kg m, kg m^2].
    mass_piece : ndarray (e,) of int
        The piece of each entry.
    piece_label : tuple of str
        ``<card> <id>`` of each piece.
    stiff_row, stiff_col, stiff_val, stiff_piece : ndarray or None
        The g-set stiffness the same way [N/m, N, N m/rad] (None: not in the file).
    """

    grid_id: np.ndarray
    xyz: np.ndarray
    f_hz: np.ndarray
    rigid: np.ndarray
    phi: np.ndarray
    mass_row: np.ndarray
    mass_col: np.ndarray
    mass_val: np.ndarray
    mass_piece: np.ndarray
    piece_label: tuple[str, ...]
    stiff_row: np.ndarray | None = None
    stiff_col: np.ndarray | None = None
    stiff_val: np.ndarray | None = None
    stiff_piece: np.ndarray | None = None

    def index(self, grid: int) -> int:
        """The position of GRID ``grid`` (KeyError when it is not in the file)."""
        i = int(np.searchsorted(self.grid_id, grid))
        if i >= len(self.grid_id) or int(self.grid_id[i]) != grid:
            raise KeyError(grid)
        return i


@dataclass(frozen=True)
class AirframeSection:
    """A section-load station: its grid, the grid z_s points to, the free body's grids."""

    grid: int
    toward: int
    free_body: tuple[int, ...]


@dataclass(frozen=True)
class AirframeEngine:
    """An engine's attach grid, its mass card's id and its two sections."""

    grid: int
    mass_element: int
    wing_section: AirframeSection
    pylon_root: AirframeSection


@dataclass(frozen=True)
class Airframe:
    """The ``[airframe]`` table, read and its modal data loaded.

    Attributes
    ----------
    modal_file : str
        The file, resolved (not in ``repr`` or comparisons: the data are the
        same wherever the file is).
    sha256 : str
        Of the file's bytes (so the model's fingerprint follows the data).
    units : str
        The units the file was in (``SI`` or ``in-lbf-s``).
    axes : tuple of str
        The basic axes along the aircraft's x, y, z (``axes``).
    wing_axis, tail_axis : tuple of int
        Grid ids, root to tip.
    fuselage_axis : tuple of int
        Grid ids of the fuselage (optional: the tone names).
    wing_root : AirframeSection
    engines : dict of str -> AirframeEngine
    data : ModalData
        In SI (not in ``repr`` or comparisons: the hash stands for it).
    gear : dict of str -> int
        The grid where each landing-gear leg's oleo attaches (``gear.<leg>.grid``),
        by leg name; empty when the table has no ``gear`` (then flight only).
    """

    modal_file: str = field(repr=False, compare=False)
    sha256: str
    units: str
    axes: tuple[str, ...]
    wing_axis: tuple[int, ...]
    tail_axis: tuple[int, ...]
    fuselage_axis: tuple[int, ...]
    wing_root: AirframeSection
    engines: Mapping[str, AirframeEngine]
    data: ModalData = field(repr=False, compare=False)
    gear: Mapping[str, int] = field(default_factory=dict)


def _read_axes(r, d: Mapping) -> np.ndarray | None:
    """``axes``: Q (aircraft <- basic), a signed permutation with det +1; None on a problem."""
    v = d.get("axes", ["x", "y", "z"])
    ok = isinstance(v, list) and len(v) == 3 and all(isinstance(a, str) for a in v)
    Q = np.zeros((3, 3))
    if ok:
        for k, a in enumerate(v):
            sign = -1.0 if a.startswith("-") else 1.0
            name = a.lstrip("+-")
            if name not in _AXIS_NAMES or len(a) - len(name) > 1:
                ok = False
                break
            Q[k, _AXIS_NAMES[name]] = sign
    if not ok or sorted(np.nonzero(Q)[1].tolist()) != [0, 1, 2]:
        r.problem(f"airframe.axes: {_show(v)} is not allowed (allowed: three of 'x', 'y', 'z', "
                  "each once, signed, e.g. ['-x', 'z', 'y']: the basic axes along the "
                  "aircraft's x forward, y up, z starboard)")
        return None
    if np.linalg.det(Q) < 0.0:
        r.problem(f"airframe.axes: {_show(v)} is a reflection (allowed: a rotation, "
                  "determinant +1: mirror the half model in the deck, not here)")
        return None
    return Q


def _rotated(data: ModalData, Q: np.ndarray) -> ModalData:
    """The data in aircraft axes: positions, translations and rotations by the
    rotation Q (a signed permutation), matrix entries ``A' = Q_b A Q_b^T``."""
    if np.array_equal(Q, np.eye(3)):
        return data
    g = len(data.grid_id)
    comp = np.argmax(np.abs(Q), axis=0)               # basic axis j -> aircraft axis
    sign = Q[comp, np.arange(3)]
    new6 = np.r_[comp, comp + 3]
    sign6 = np.r_[sign, sign]
    phi = np.empty_like(data.phi)
    rows = (6 * np.arange(g)[:, None] + new6[None, :]).ravel()
    phi[rows] = data.phi * np.tile(sign6, g)[:, None]

    def entries(r, c, v):
        return (6 * (r // 6) + new6[r % 6], 6 * (c // 6) + new6[c % 6],
                v * sign6[r % 6] * sign6[c % 6])

    mr, mc, mv = entries(data.mass_row, data.mass_col, data.mass_val)
    stiff = {}
    if data.stiff_val is not None:
        kr, kc, kv = entries(data.stiff_row, data.stiff_col, data.stiff_val)
        stiff = {"stiff_row": kr, "stiff_col": kc, "stiff_val": kv,
                 "stiff_piece": data.stiff_piece}
    return ModalData(grid_id=data.grid_id, xyz=data.xyz @ Q.T, f_hz=data.f_hz,
                     rigid=data.rigid, phi=phi, mass_row=mr, mass_col=mc, mass_val=mv,
                     mass_piece=data.mass_piece, piece_label=data.piece_label, **stiff)


def _si(d: dict, units: str) -> ModalData:
    """The file's arrays in SI: lengths [in -> m], masses by the energy they
    carry (``M_SI = F L D^-1 M D^-1``, D = L for translations, 1 for rotations)."""
    g = len(d["grid_id"])
    n = len(d["f_hz"])
    phi = np.asarray(d["phi"], float).reshape(6 * g, n)
    xyz = np.asarray(d["xyz"], float)
    r, c = np.asarray(d["mass_row"], np.int64), np.asarray(d["mass_col"], np.int64)
    v = np.asarray(d["mass_val"], float)
    has_k = "stiff_val" in d
    if has_k:
        kr, kc = np.asarray(d["stiff_row"], np.int64), np.asarray(d["stiff_col"], np.int64)
        kv = np.asarray(d["stiff_val"], float)
    if units == "in-lbf-s":
        # the energy 1/2 u^T A u [lbf in] of a mass or stiffness entry: A_SI = F L D^-1 A D^-1
        L, F = IN_LBF_S
        tr = np.tile(np.r_[np.ones(3), np.zeros(3)], g).astype(bool)
        dscale = np.where(tr, L, 1.0)
        xyz = xyz * L
        phi = phi * dscale[:, None]
        v = v * (F * L) / (dscale[r] * dscale[c])
        if has_k:
            kv = kv * (F * L) / (dscale[kr] * dscale[kc])
    stiff = {"stiff_row": kr, "stiff_col": kc, "stiff_val": kv,
             "stiff_piece": np.asarray(d["stiff_piece"], np.int64)} if has_k else {}
    return ModalData(grid_id=np.asarray(d["grid_id"], np.int64), xyz=xyz,
                     f_hz=np.asarray(d["f_hz"], float), rigid=np.asarray(d["rigid"], bool),
                     phi=phi, mass_row=r, mass_col=c, mass_val=v,
                     mass_piece=np.asarray(d["mass_piece"], np.int64),
                     piece_label=tuple(str(s) for s in d["piece_label"]), **stiff)


def _ids(r, d: Mapping, key: str, path: str, *, required=True) -> tuple[int, ...]:
    v = d.get(key)
    if v is None:
        if required:
            r.problem(f"{path}{key}: missing (a list of grid ids is required)")
        return ()
    if not isinstance(v, list) or not v or not all(isinstance(x, int) and not isinstance(x, bool)
                                                   for x in v):
        r.problem(f"{path}{key}: {_show(v)} is not a list of grid ids (integers)")
        return ()
    if len(set(v)) != len(v):
        r.problem(f"{path}{key}: {_show(v)} names a grid more than once")
    return tuple(int(x) for x in v)


def _id(r, d: Mapping, key: str, path: str, *, required=True) -> int | None:
    v = d.get(key)
    if v is None:
        if required:
            r.problem(f"{path}{key}: missing (a grid id is required)")
        return None
    if isinstance(v, bool) or not isinstance(v, int):
        r.problem(f"{path}{key}: {_show(v)} is not an id (an integer)")
        return None
    return int(v)


def _show(v: Any) -> str:
    s = repr(v)
    return s if len(s) <= 60 else s[:40] + f"... ({len(s)} characters)"


def _next(next_on_axis: dict, d: Any) -> int | None:
    """The wing-axis grid after a section table's grid (None when there is none)."""
    g = d.get("grid") if isinstance(d, dict) else None
    return next_on_axis.get(g) if isinstance(g, int) and not isinstance(g, bool) else None


def _section(r, d: Any, path: str, default_toward: int | None) -> AirframeSection | None:
    if not isinstance(d, dict):
        r.problem(f"{path[:-1]}: missing (a table with grid, free_body and optionally toward)"
                  if d is None else f"{path[:-1]}: {_show(d)} is not a table")
        return None
    r.unknown(d, _SECTION_KEYS, path)
    grid = _id(r, d, "grid", path)
    toward = _id(r, d, "toward", path, required=default_toward is None)
    free = _ids(r, d, "free_body", path)
    if grid is None or not free:
        return None
    toward = default_toward if toward is None else toward
    if toward is None:
        return None
    if grid not in free:
        r.problem(f"{path}free_body: must contain the section's grid {grid} (the cut lies "
                  "inboard of it)")
    return AirframeSection(grid, toward, free)


def _gear(r, d: Mapping, gear_names: tuple[str, ...]) -> tuple[dict[str, int], bool]:
    """``gear``: the oleo's attach grid of each leg of the aircraft file's
    ``[[gear]]`` (every leg, each grid once), and whether it is without
    problems (the grids read are looked up in the file either way); {} when
    the key is absent."""
    if "gear" not in d:
        return {}, True
    gd = d["gear"]
    if not isinstance(gd, dict):
        r.problem(f"airframe.gear: {_show(gd)} is not a table (allowed: a table per gear leg, "
                  "[airframe.gear.<leg>] with grid)")
        return {}, False
    ok = True
    for k in gd:
        if k not in gear_names:
            ok = False
            r.problem(f"airframe.gear.{k}: no such gear leg (the aircraft file's [[gear]] legs: "
                      f"{list(gear_names)})")
    out, first = {}, {}
    for name in gear_names:
        gp = f"airframe.gear.{name}."
        g = gd.get(name)
        if not isinstance(g, dict):
            ok = False
            r.problem(f"{gp[:-1]}: missing (a table with grid, the grid where the leg's oleo "
                      "attaches; every [[gear]] leg needs one)" if g is None
                      else f"{gp[:-1]}: {_show(g)} is not a table (allowed: a table with grid)")
            continue
        r.unknown(g, _GEAR_KEYS, gp)
        grid = _id(r, g, "grid", gp)
        if grid is None:
            ok = False
            continue
        if grid in first:
            ok = False
            r.problem(f"{gp}grid: GRID {grid} is also airframe.gear.{first[grid]}.grid "
                      "(allowed: a grid of its own for each leg)")
            continue
        first[grid] = name
        out[name] = grid
    return out, ok


def read_airframe(r, d: Any, engine_names: tuple[str, ...], has_tail: bool,
                  base_dir: Path | None, gear_names: tuple[str, ...] = ()) -> Airframe | None:
    """The ``[airframe]`` table ``d`` read with the aircraft reader ``r``
    (problems recorded there, by key); its modal file loaded and every grid
    it names looked up.  None when it cannot be built (the problems say why).
    ``gear_names``: the legs of the aircraft file's ``[[gear]]``.
    """
    p = "airframe."
    if not isinstance(d, dict):
        r.problem(f"airframe: {_show(d)} is not a table")
        return None
    r.unknown(d, _KEYS, p)
    if "deck" in d:
        r.problem(f"airframe.deck: {DECK_REFUSAL}")
    if "modal_file" not in d:
        if "deck" not in d:
            r.problem("airframe.modal_file: missing (the .npz of the airframe's modes, "
                      "relative to the aircraft file)")
        return None
    mf = d["modal_file"]
    if not isinstance(mf, str) or not mf:
        r.problem(f"airframe.modal_file: {_show(mf)} is not a file name")
        return None
    units = d.get("units")
    if units is not None and units not in ("SI", "in-lbf-s"):
        r.problem(f"airframe.units: {_show(units)} is not allowed (allowed: 'SI', 'in-lbf-s')")
        units = None
    Q = _read_axes(r, d)
    wing_axis = _ids(r, d, "wing_axis", p)
    tail_axis = _ids(r, d, "tail_axis", p, required=has_tail)
    fuselage_axis = _ids(r, d, "fuselage_axis", p, required=False)
    if tail_axis and not has_tail:
        r.problem("airframe.tail_axis: not allowed without a [tail] table")
    for key, ax in (("wing_axis", wing_axis), ("tail_axis", tail_axis)):
        if ax and len(ax) < 2:
            r.problem(f"airframe.{key}: {list(ax)} needs at least 2 grids (root and tip)")
    wr = d.get("wing_root")
    next_on_axis = dict(itertools.pairwise(wing_axis))
    wing_root = _section(r, wr, p + "wing_root.",
                         _next(next_on_axis, wr))
    engines = {}
    ed = d.get("engines", {})
    if not isinstance(ed, dict):
        r.problem(f"airframe.engines: {_show(ed)} is not a table")
        ed = {}
    for k in ed:
        if k not in engine_names:
            r.problem(f"airframe.engines.{k}: no such engine (engines: {list(engine_names)})")
    for name in engine_names:
        ep = f"airframe.engines.{name}."
        e = ed.get(name)
        if not isinstance(e, dict):
            r.problem(f"{ep[:-1]}: missing (a table with grid, mass_element, wing_section and "
                      "pylon_root)")
            continue
        r.unknown(e, _ENGINE_KEYS, ep)
        grid = _id(r, e, "grid", ep)
        mel = _id(r, e, "mass_element", ep)
        ws = e.get("wing_section")
        wsec = _section(r, ws, ep + "wing_section.",
                        _next(next_on_axis, ws))
        prt = _section(r, e.get("pylon_root"), ep + "pylon_root.", grid)
        if None not in (grid, mel, wsec, prt):
            engines[name] = AirframeEngine(grid, mel, wsec, prt)
    gear, gear_ok = _gear(r, d, gear_names)
    path = Path(mf)
    if not path.is_absolute():
        path = (base_dir or Path.cwd()) / path
    # read once: the bytes validated are the bytes hashed; a regular file only
    # (a FIFO or a device would block or never end)
    if not path.is_file():
        r.problem(f"airframe.modal_file: '{mf}' is not a regular file ({path})")
        return None
    try:
        blob = path.read_bytes()
    except OSError as exc:
        r.problem(f"airframe.modal_file: '{mf}' cannot be read: {exc}")
        return None
    try:
        raw = read_modal_data(io.BytesIO(blob), name=str(path))
    except ModalFileError as exc:
        for m in exc.problems:
            r.problem(f"airframe.modal_file: '{mf}': {m}")
        return None
    if str(raw["format"]) != FORMAT:
        r.problem(f"airframe.modal_file: '{mf}' is {str(raw['format'])!r}, which has no grid "
                  f"masses (section loads need them; allowed: {FORMAT!r}, written by this "
                  "version's importer)")
        return None
    file_units = str(raw["units"])
    if file_units == "unstated" and units is None:
        r.problem(f"airframe.units: missing ('{mf}' says its units are unstated; allowed: "
                  "'SI', 'in-lbf-s': units are stated, never guessed)")
        return None
    if file_units != "unstated" and units is not None and units != file_units:
        r.problem(f"airframe.units: {units!r} contradicts '{mf}', which is in {file_units!r}")
        return None
    units = units or file_units
    if Q is None:
        return None
    data = _rotated(_si(raw, units), Q)
    ok = True
    named = [("wing_axis", wing_axis), ("tail_axis", tail_axis),
             ("fuselage_axis", fuselage_axis)]
    for key, sec in [("wing_root", wing_root)] + [
            (f"engines.{n}.{s}", getattr(e, s)) for n, e in engines.items()
            for s in ("wing_section", "pylon_root")]:
        if sec is not None:
            named += [(f"{key}.grid", (sec.grid,)), (f"{key}.toward", (sec.toward,)),
                      (f"{key}.free_body", sec.free_body)]
    named += [(f"engines.{n}.grid", (e.grid,)) for n, e in engines.items()]
    named += [(f"gear.{n}.grid", (g,)) for n, g in gear.items()]
    known = set(data.grid_id.tolist())
    for key, ids in named:
        missing = [g for g in ids if g not in known]
        if missing:
            ok = False
            r.problem(f"airframe.{key}: GRID {', '.join(str(g) for g in missing[:10])}"
                      f"{' ...' if len(missing) > 10 else ''} not in '{mf}'")
    labels = {}
    for j, lab in enumerate(data.piece_label):
        card, _, eid = lab.partition(" ")
        if card in ("CONM2", "CONM1") and eid.isdigit():
            labels[int(eid)] = j
    for n, e in engines.items():
        if e.mass_element not in labels:
            ok = False
            r.problem(f"airframe.engines.{n}.mass_element: {e.mass_element} is not a CONM2 or "
                      f"CONM1 of '{mf}' (the card that holds the engine's mass)")
    if not ok or wing_root is None or len(engines) != len(engine_names) or not wing_axis \
            or (has_tail and not tail_axis) or not gear_ok:
        return None
    sha = hashlib.sha256(blob).hexdigest()
    return Airframe(modal_file=str(path.resolve()), sha256=sha, units=units,
                    axes=tuple(d.get("axes", ["x", "y", "z"])),
                    wing_axis=wing_axis, tail_axis=tail_axis, fuselage_axis=fuselage_axis,
                    wing_root=wing_root,
                    engines=engines, data=data, gear=gear)


def piece_of(data: ModalData, card_id: int) -> int:
    """The piece index of CONM2/CONM1 ``card_id``."""
    for j, lab in enumerate(data.piece_label):
        card, _, eid = lab.partition(" ")
        if card in ("CONM2", "CONM1") and eid == str(card_id):
            return j
    raise KeyError(card_id)
