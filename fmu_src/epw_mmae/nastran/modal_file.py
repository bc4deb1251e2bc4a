"""The neutral modal-data file: a deck's modes for the rest of the project.

An ``.npz`` archive of plain arrays (read with ``allow_pickle=False``:
numpy alone, no pyNastran), validated whole on reading:

==================  ==============  =============================================
key                 shape, dtype    meaning
==================  ==============  =============================================
``format``          () str          ``epw-modal/1``
``units``           () str          ``SI`` (kg, m, s, N), ``in-lbf-s`` or
                                    ``unstated`` (never guessed: phase B refuses it)
``wtmass``          () float        PARAM WTMASS applied to every mass
``source``          () str          the deck read
``grid_id``         (g,) int64      GRID ids, ascending
``xyz``             (g, 3) float    grid positions, basic frame
``cd_frame``        (g, 3, 3)       columns: each grid's displacement axes (basic)
``f_hz``            (n,) float      ascending; 0 for the rigid modes
``rigid``           (n,) bool       rigid-body modes first
``gen_mass``        (n,) float      ``phi^T M phi`` (> 0), the modes' M_hh diagonal
``gen_stiffness``   (n,) float      ``phi^T K phi`` (0 for the rigid modes)
``phi``             (g, 6, n)       shapes at every grid: T1 T2 T3 R1 R2 R3 in the
                                    basic frame (length, rad); largest translation 1
``not_used``        () str          card types read, not used (``; ``-separated)
==================  ==============  =============================================

The DOF map is the grid order times the six basic components; the shapes are
those of the g-set (dependent grids of rigid elements included), so any grid
an aircraft file names can be picked (phase B).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..datafile import InputError

__all__ = ["FORMAT", "ModalFileError", "read_modal_file", "write_modal_file"]

FORMAT = "epw-modal/1"
UNITS = ("SI", "in-lbf-s", "unstated")


class ModalFileError(InputError):
    """A modal-data file that is not one (every problem, together)."""


def write_modal_file(path, red, modes, units: str = "unstated", source: str = "") -> Path:
    """Write the modes of a :class:`~.deck.Reduced` model (a
    :class:`~.eigen.NormalModes`) to ``path`` (.npz)."""
    if units not in UNITS:
        raise ValueError(f"units: {units!r} is not allowed (allowed: {', '.join(UNITS)})")
    path = Path(path)
    data = {
        "format": np.array(FORMAT), "units": np.array(units),
        "wtmass": np.array(float(red.wtmass)), "source": np.array(str(source)),
        "grid_id": np.asarray(red.grid_ids, np.int64), "xyz": np.asarray(red.xyz, float),
        "cd_frame": np.asarray(red.cd_frames, float), "f_hz": np.asarray(modes.f_hz, float),
        "rigid": np.asarray(modes.rigid, bool), "gen_mass": np.asarray(modes.gen_mass, float),
        "gen_stiffness": np.asarray(modes.gen_stiffness, float),
        "phi": np.asarray(modes.phi_basic, float), "not_used": np.array("; ".join(red.not_used)),
    }
    with open(path, "wb") as fh:
        np.savez(fh, **data)
    read_modal_file(path)     # what is written is valid
    return path


def read_modal_file(path) -> dict:
    """The validated arrays of a modal-data file (a dict of the keys above).

    Raises
    ------
    ModalFileError
        Every problem found: a key missing, a shape, dtype or value wrong.
    """
    src = f"modal-data file '{path}'"
    try:
        with np.load(path, allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
    except (OSError, ValueError) as exc:
        raise ModalFileError([f"not readable as .npz: {exc}"], src) from exc
    probs = []
    need = ("format", "units", "wtmass", "source", "grid_id", "xyz", "cd_frame", "f_hz",
            "rigid", "gen_mass", "gen_stiffness", "phi", "not_used")
    miss = [k for k in need if k not in d]
    if miss:
        raise ModalFileError([f"key {k}: missing" for k in miss], src)
    if str(d["format"]) != FORMAT:
        probs.append(f"format: {str(d['format'])!r} is not allowed (allowed: {FORMAT!r})")
    if str(d["units"]) not in UNITS:
        probs.append(f"units: {str(d['units'])!r} is not allowed (allowed: {', '.join(UNITS)})")
    g = d["grid_id"]
    if g.ndim != 1 or g.dtype.kind != "i" or np.any(np.diff(g) <= 0):
        probs.append("grid_id: must be a 1-D integer array, strictly ascending")
    ng = len(g)
    f = d["f_hz"]
    n = f.shape[0] if f.ndim == 1 else -1
    shapes = {"xyz": (ng, 3), "cd_frame": (ng, 3, 3), "rigid": (n,), "gen_mass": (n,),
              "gen_stiffness": (n,), "phi": (ng, 6, n)}
    for k, shp in shapes.items():
        if d[k].shape != shp:
            probs.append(f"{k}: shape {d[k].shape} is not allowed (allowed: {shp})")
    for k in ("xyz", "cd_frame", "f_hz", "gen_mass", "gen_stiffness", "phi", "wtmass"):
        if d[k].dtype.kind != "f" or not np.all(np.isfinite(d[k])):
            probs.append(f"{k}: must be finite floats")
    if d["rigid"].dtype != bool:
        probs.append("rigid: must be booleans")
    if not any(p.split(":")[0] in ("xyz", "cd_frame", "f_hz", "gen_mass", "gen_stiffness",
                                   "phi", "rigid", "grid_id", "wtmass") for p in probs):
        r = d["rigid"]
        if np.any(np.diff(r.astype(int)) > 0):
            probs.append("rigid: the rigid modes must come first")
        if np.any(f[r] != 0.0) or np.any(f[~r] <= 0.0) or np.any(np.diff(f) < 0):
            probs.append("f_hz: must be 0 for the rigid modes, > 0 and ascending for the rest")
        if np.any(d["gen_mass"] <= 0.0):
            probs.append("gen_mass: must be > 0")
    if probs:
        raise ModalFileError(probs, src)
    return d
