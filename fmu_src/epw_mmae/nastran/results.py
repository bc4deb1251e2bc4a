"""Nastran's own normal modes: real eigenvectors from an OP2 or a punch file
(issue 21 item 2), read, mapped onto a deck's model and checked.

* :func:`read_eigenvectors` reads the file (a pure reader, returns a frozen
  :class:`Eigenvectors`): an **OP2** through pyNastran's OP2 reader (the
  eigenvector table OUGV1 and, where the file has it, the eigenvalue table
  LAMA with the generalized masses), or a **punch file** (``DISP(PUNCH)`` /
  ``VECTOR(PUNCH)`` in SOL 103) by the strict parser here.  The format is
  decided by the file's content (an OP2 starts with the Fortran record
  marker 4, a punch file is text starting with ``$``); an extension
  ``.op2``/``.pch`` that contradicts the content is an error.
* :func:`file_modes` maps them onto a :class:`~.deck.Reduced` model and
  returns the importer's :class:`~.eigen.NormalModes`, so the modal-data
  file and the JSON rows are written as for the importer's own modes.

Nastran writes the eigenvectors of each grid in its displacement frame CD
(``PARAM OUGCORD`` GLOBAL, the default), which is the g-set of
:mod:`.deck`; ``OUGCORD BASIC`` (the basic frame) is turned into the CD
frames (``u_cd = Lambda^T u_basic``).  The checks, each refusing with the
mode (and grid) named, every problem in one error:

* the grids of the vectors are those of the deck (scalar points refused);
* the vectors satisfy the SPCs and the rigid elements: ``phi_g = G phi_f``
  with ``phi_f`` the vector's f-set part, row by row within the round-off of
  the file (``TOL_FACTOR * eps * (|phi_g| + |G| |phi_f|)``, plus the same
  of the vector's largest entry);
* rigid-body modes: their count from the constraints and the geometry, as
  :func:`~.eigen.normal_modes` (never from the frequencies); the file's
  lowest ``n_rigid`` vectors must span that space (M-norm of the part
  outside it); they are reported with f = 0 in the importer's canonical
  basis;
* elastic modes are eigenpairs: the residual ``r = K phi - lambda M phi``
  measured in the energy norm of the flexibility (``r^T K^+ r / phi^T K
  phi``, ``K^+`` the flexibility on a statically determinate support, as in
  the importer), against the residual the file's own rounding gives.  A
  residual vector (RESVEC augmentation: a static shape ``K^-1 F``,
  M-orthonormalised) has a residual of order one and is refused.  (The
  plain relative residual ``|r| / (|K phi| + |lambda| |M phi|)`` is also
  reported; it amplifies the file's rounding by about ``lambda_max /
  lambda``, the energy norm by its square root, which is why it decides.)
* generalized masses ``phi^T M phi`` against those the file reports (LAMA),
  or, without them, against the deck's EIGRL normalisation (NORM MASS:
  1; NORM MAX: the largest f-set component 1); the modes M-orthogonal.

The tolerances are the file's precision (float32 OP2: 2**-24; punch:
E13.6, 5e-7; at least :data:`SOLVER_EPS`, the eigensolver's own accuracy)
times :data:`TOL_FACTOR`, scaled by the data: a structural consistency
check, not a frequency threshold.
"""

from __future__ import annotations

import contextlib
import math
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from . import NastranInputError

__all__ = ["PUNCH_EPS", "SOLVER_EPS", "TOL_FACTOR", "Eigenvectors", "file_modes",
           "output_conventions", "read_eigenvectors"]

#: relative precision of a punch file's numbers (E13.6: 7 significant digits) [1]
PUNCH_EPS = 5.0e-7
#: floor of the precision: the accuracy an eigensolver's converged root has
#: (a float64 file is not more exact than the solver that wrote it) [1]
SOLVER_EPS = 1.0e-10
#: the tolerances are this many times the rounding the file's precision gives [1]
TOL_FACTOR = 100.0
_MAX_LISTED = 20


@dataclass(frozen=True)
class Eigenvectors:
    """Real eigenvectors as Nastran wrote them.

    Attributes
    ----------
    path : str
    file_format : str
        ``"OP2"`` or ``"punch"``.
    mode : ndarray (n,) of int
        The mode numbers, ascending.
    eigenvalue : ndarray (n,)
        ``lambda = omega^2`` [rad^2/s^2].
    gen_mass : ndarray (n,)
        The generalized masses the file reports (LAMA) [mass units]; NaN
        where it reports none (punch files, an OP2 without LAMA).
    grid_ids : ndarray (g,) of int
        Ascending.
    phi : ndarray (g, 6, n)
        T1 T2 T3 R1 R2 R3 of each grid in the frame Nastran wrote them in
        (the CD frame unless ``PARAM OUGCORD BASIC``) [length, rad].
    precision : float
        Relative precision of the numbers written [1].
    title : str
    """

    path: str
    file_format: str
    mode: np.ndarray
    eigenvalue: np.ndarray
    gen_mass: np.ndarray
    grid_ids: np.ndarray
    phi: np.ndarray
    precision: float
    title: str = ""


def _err(problems, path):
    listed = list(problems[:_MAX_LISTED])
    if len(problems) > _MAX_LISTED:
        listed.append(f"... and {len(problems) - _MAX_LISTED} more")
    return NastranInputError(listed, f"eigenvector file '{path}'")


def read_eigenvectors(path) -> Eigenvectors:
    """Read the real eigenvectors of an OP2 or a punch file (format by content).

    Raises
    ------
    NastranInputError
        No such file, neither format, a complex or non-eigenvector table,
        a malformed or truncated punch file (each problem with its line).
    """
    path = Path(path)
    if not path.is_file():
        raise _err([f"{path}: no such file"], path)
    with open(path, "rb") as fh:
        head = fh.read(4)
    is_op2 = head in (b"\x04\x00\x00\x00", b"\x00\x00\x00\x04")
    ext = path.suffix.lower()
    if is_op2 and ext == ".pch" or not is_op2 and ext == ".op2":
        raise _err([(f"{path.name}: the extension says {ext[1:].upper()}, the content "
                    f"{'an OP2 (binary)' if is_op2 else 'not an OP2 (no Fortran record marker)'}")],
                   path)
    if is_op2:
        return _read_op2(path)
    return read_punch(path)


# ---------------------------------------------------------------- OP2

def _read_op2(path: Path) -> Eigenvectors:
    try:
        from pyNastran.op2.op2 import OP2
    except ImportError as exc:
        raise _err([(f"pyNastran is not installed ({exc}): an OP2 is read in the Nastran "
                    "environment (pip install -e '.[nastran,test]')")], path) from None
    op2 = OP2(debug=None)
    try:
        # pyNastran logs on stdout: to stderr (stdout is the JSON)
        with contextlib.redirect_stdout(sys.stderr):
            op2.read_op2(str(path), build_dataframe=False, skip_undefined_matrices=True)
    except Exception as exc:
        raise _err([f"not readable as an OP2 ({type(exc).__name__}: {exc})"], path) from exc
    return eigenvectors_from_op2(op2, path)


def eigenvectors_from_op2(op2, path="OP2") -> Eigenvectors:
    """The :class:`Eigenvectors` of a pyNastran OP2 object (its
    ``eigenvectors`` table and, if present, its ``eigenvalues`` LAMA)."""
    problems = []
    tables = dict(getattr(op2, "eigenvectors", {}) or {})
    if not tables:
        others = [n for n in ("displacements", "complex_eigenvectors")
                  if getattr(op2, n, None)]
        raise _err(["no real eigenvector table (OUGV1 of a SOL 103 run with DISP = ALL)"
                    + (f"; the file has {', '.join(others)}" if others else "")], path)
    if len(tables) > 1:
        raise _err([(f"eigenvectors of {len(tables)} subcases ({', '.join(map(str, tables))}): "
                    "one subcase allowed")], path)
    key, vec = next(iter(tables.items()))
    if not hasattr(vec, "node_gridtype") or np.iscomplexobj(vec.data):
        raise _err([f"subcase {key}: not a real eigenvector table ({type(vec).__name__})"],
                   path)
    data = np.asarray(vec.data)                    # (n_modes, n_grid, 6)
    ng = np.asarray(vec.node_gridtype)
    nids, gtype = ng[:, 0].astype(np.int64), ng[:, 1]
    bad = nids[gtype != 1]
    if bad.size:
        problems.append(f"points {', '.join(map(str, bad[:_MAX_LISTED]))}: not GRIDs (scalar "
                        "or extra points are not supported)")
    modes = np.asarray(vec.modes, np.int64)
    eigns = np.asarray(vec.eigns, float)
    eps = max(float(np.finfo(data.dtype).eps) / 2.0, SOLVER_EPS)
    gm = np.full(len(modes), np.nan)
    lama = [e for e in (getattr(op2, "eigenvalues", {}) or {}).values()
            if hasattr(e, "generalized_mass")]
    if len(lama) > 1:
        problems.append(f"{len(lama)} eigenvalue tables (LAMA): one allowed")
    elif lama:
        e = lama[0]
        lm = np.asarray(e.mode, np.int64)
        if len(lm) != len(modes) or np.any(lm != modes):
            problems.append(f"LAMA lists the modes {_ranges(lm)}, the eigenvector table "
                            f"{_ranges(modes)}: a mode count mismatch (a truncated file?)")
        else:
            gm = np.asarray(e.generalized_mass, float)
            lam_l = np.asarray(e.eigenvalues, float)
            eps = max(eps, float(np.finfo(np.asarray(e.eigenvalues).dtype).eps) / 2.0)
            scale = np.maximum(np.abs(lam_l), np.abs(eigns))
            off = np.abs(lam_l - eigns) > TOL_FACTOR * eps * scale
            for j in np.nonzero(off)[0]:
                problems.append(f"mode {modes[j]}: eigenvalue {eigns[j]:.8g} in OUGV1, "
                                f"{lam_l[j]:.8g} in LAMA")
    problems += _mode_order(modes, eigns, "the eigenvector table")
    if problems:
        raise _err(problems, path)
    order = np.argsort(nids, kind="stable")
    if np.any(np.diff(nids[order]) == 0):
        raise _err(["a grid listed twice in the eigenvector table"], path)
    phi = np.transpose(data[:, order, :], (1, 2, 0)).astype(float)
    title = str(getattr(vec, "title", "") or "").strip()
    return Eigenvectors(path=str(path), file_format="OP2", mode=modes, eigenvalue=eigns,
                        gen_mass=gm, grid_ids=nids[order], phi=phi, precision=eps, title=title)


def _ranges(m):
    m = list(map(int, m))
    return f"{m[0]}..{m[-1]} ({len(m)})" if m else "none"


def _mode_order(modes, eigns, where):
    problems = []
    if len(modes) == 0:
        return [f"{where}: no modes"]
    want = np.arange(1, len(modes) + 1)
    if np.any(modes != want):
        problems.append(f"{where}: the modes are numbered {list(map(int, modes[:12]))}"
                        f"{' ...' if len(modes) > 12 else ''} (allowed: 1, 2, ... in order; "
                        "a mode missing?)")
    if np.any(~np.isfinite(eigns)):
        problems.append(f"{where}: an eigenvalue is not a number")
    elif np.any(np.diff(eigns) < 0):
        j = int(np.argmax(np.diff(eigns) < 0))
        problems.append(f"{where}: mode {modes[j + 1]}'s eigenvalue {eigns[j + 1]:.8g} is below "
                        f"mode {modes[j]}'s {eigns[j]:.8g} (allowed: ascending)")
    return problems


# ---------------------------------------------------------------- punch

_EIG = re.compile(r"^\$EIGENVALUE\s*=\s*(\S+)\s+MODE\s*=\s*(\d+)\s*$")
_SUB = re.compile(r"^\$SUBCASE ID\s*=\s*(\d+)\s*$")


def read_punch(path) -> Eigenvectors:
    """Read the real eigenvectors of a punch file (SOL 103 ``DISP(PUNCH)``).

    The format (columns 73-80 hold the line number, ignored)::

        $TITLE   = ...
        $SUBTITLE= ...
        $LABEL   = ...
        $EIGENVECTOR
        $REAL OUTPUT
        $SUBCASE ID =           1
        $EIGENVALUE =  8.2327770E+06  MODE =     1
                 1       G      0.000000E+00      0.000000E+00      0.000000E+00
        -CONT-                  0.000000E+00      0.000000E+00      0.000000E+00

    a grid line (id in columns 1-10, type ``G`` in 11-18, T1 T2 T3 in three
    18-column fields) followed by its ``-CONT-`` line (R1 R2 R3), for every
    grid, under each mode's header.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="ascii")
    except UnicodeDecodeError as exc:
        raise _err([(f"neither an OP2 (its first Fortran record marker is 4) nor a punch "
                     f"file (ASCII text; byte {exc.start} is not)")], path) from None
    lines = text.splitlines()
    problems: list[str] = []
    blocks: list[dict] = []          # mode, eigenvalue, line, grids {id: (6,)}
    head: dict = {}
    subcases = set()
    title = ""
    cur = None
    k = 0
    n = len(lines)

    def num(s, what, ln):
        try:
            v = float(s)
        except ValueError:
            problems.append(f"line {ln}: {what} {s.strip()!r} is not a number")
            return math.nan
        if not math.isfinite(v):
            problems.append(f"line {ln}: {what} {s.strip()!r} is not finite")
        return v

    while k < n:
        ln = k + 1
        raw = lines[k][:72].rstrip()
        k += 1
        if not raw.strip():
            continue
        if raw.startswith("$"):
            if cur is not None:
                blocks.append(cur)
                cur = None
            word = raw[1:].split("=")[0].strip().upper()
            if word in ("TITLE", "SUBTITLE", "LABEL"):
                if word == "TITLE" and not title:
                    title = raw.split("=", 1)[1].strip() if "=" in raw else ""
                head = {"line": ln} if word == "TITLE" else head or {"line": ln}
            elif word == "EIGENVECTOR":
                head["table"] = ln
            elif word in ("REAL OUTPUT",):
                head["real"] = ln
            elif word in ("REAL-IMAGINARY OUTPUT", "MAGNITUDE-PHASE OUTPUT"):
                problems.append(f"line {ln}: {raw.strip()}: complex eigenvectors are not "
                                "supported (allowed: $REAL OUTPUT)")
                head["real"] = -1           # the block's lines are not read (one message)
            elif word == "SUBCASE ID":
                m = _SUB.match(raw.strip())
                if not m:
                    problems.append(f"line {ln}: {raw.strip()!r} is not '$SUBCASE ID = n'")
                else:
                    subcases.add(int(m.group(1)))
            elif word == "EIGENVALUE" and head.get("real") == -1:
                cur = None
            elif word == "EIGENVALUE":
                m = _EIG.match(raw.strip())
                if "table" not in head:
                    problems.append(f"line {ln}: $EIGENVALUE outside an $EIGENVECTOR table")
                if "real" not in head:
                    problems.append(f"line {ln}: $EIGENVALUE without $REAL OUTPUT before it")
                if not m:
                    problems.append(f"line {ln}: {raw.strip()!r} is not "
                                    "'$EIGENVALUE = value MODE = n'")
                    cur = {"mode": -1, "eig": math.nan, "line": ln, "grids": {}}
                else:
                    cur = {"mode": int(m.group(2)), "eig": num(m.group(1), "eigenvalue", ln),
                           "line": ln, "grids": {}}
            else:
                problems.append(f"line {ln}: {raw.strip()[:40]!r}: not part of a real "
                                "eigenvector table (allowed: $TITLE, $SUBTITLE, $LABEL, "
                                "$EIGENVECTOR, $REAL OUTPUT, $SUBCASE ID, $EIGENVALUE)")
            continue
        if head.get("real") == -1:
            continue
        if raw.startswith("-CONT-"):
            problems.append(f"line {ln}: a -CONT- line without its grid line before it")
            continue
        if cur is None:
            problems.append(f"line {ln}: a data line before any '$EIGENVALUE = ... MODE = n'")
            continue
        gid_s, typ = raw[:10], raw[10:18].strip()
        try:
            gid = int(gid_s)
        except ValueError:
            problems.append(f"line {ln}: grid id {gid_s.strip()!r} (columns 1-10) is not an "
                            "integer")
            continue
        if typ != "G":
            problems.append(f"line {ln}: point {gid} type {typ!r} (columns 11-18): only "
                            "GRIDs ('G') are supported")
        t = [num(raw[18 + 18 * i:36 + 18 * i], f"GRID {gid} T{i + 1}", ln) for i in range(3)]
        if k >= n or not lines[k].startswith("-CONT-"):
            problems.append(f"line {ln}: GRID {gid} of mode {cur['mode']}: no -CONT- line "
                            f"with R1 R2 R3 after it{' (the file ends: truncated)' if k >= n else ''}")
            continue
        craw = lines[k][:72].rstrip()
        k += 1
        r = [num(craw[18 + 18 * i:36 + 18 * i], f"GRID {gid} R{i + 1}", ln + 1)
             for i in range(3)]
        if gid in cur["grids"]:
            problems.append(f"line {ln}: GRID {gid} twice in mode {cur['mode']}")
        cur["grids"][gid] = t + r
    if cur is not None:
        blocks.append(cur)
    if not blocks and not problems:
        problems.append("no '$EIGENVALUE = ... MODE = n' block: not a SOL 103 eigenvector "
                        "punch file")
    if len(subcases) > 1:
        problems.append(f"eigenvectors of the subcases {sorted(subcases)}: one allowed")
    for b in blocks:
        if not b["grids"]:
            problems.append(f"line {b['line']}: mode {b['mode']} has no grid lines "
                            "(truncated?)")
    if problems:
        raise _err(problems, path)
    ref = blocks[0]
    gids = np.array(sorted(ref["grids"]), np.int64)
    gset = set(ref["grids"])
    for b in blocks[1:]:
        miss, extra = sorted(gset - set(b["grids"])), sorted(set(b["grids"]) - gset)
        if miss or extra:
            problems.append(f"line {b['line']}: mode {b['mode']} "
                            + (f"lacks GRID {', '.join(map(str, miss[:10]))} " if miss else "")
                            + (f"has GRID {', '.join(map(str, extra[:10]))} " if extra else "")
                            + f"(mode {ref['mode']} has {len(gset)} grids: a truncated file?)")
    modes = np.array([b["mode"] for b in blocks], np.int64)
    eigs = np.array([b["eig"] for b in blocks], float)
    problems += _mode_order(modes, eigs, "the punch file")
    if problems:
        raise _err(problems, path)
    phi = np.array([[b["grids"][int(g)] for g in gids] for b in blocks], float)   # (n, g, 6)
    return Eigenvectors(path=str(path), file_format="punch", mode=modes, eigenvalue=eigs,
                        gen_mass=np.full(len(modes), np.nan), grid_ids=gids,
                        phi=np.transpose(phi, (1, 2, 0)), precision=PUNCH_EPS, title=title)


# ---------------------------------------------------------------- the deck's side

def output_conventions(bdf) -> tuple[bool, str | None]:
    """``(basic, norm)`` of a pyNastran BDF: whether ``PARAM OUGCORD BASIC``
    puts the vectors in the basic frame, and the NORM (``MASS``, ``MAX``)
    of the EIGRL/EIGR the case control's METHOD selects (of the only one
    when none is selected; None without one)."""
    from .deck import _case_value

    p = bdf.params.get("OUGCORD")
    basic = p is not None and str(p.values[0]).strip().upper() == "BASIC"
    method = _case_value(bdf, "METHOD")
    meth = None
    if method is not None:
        meth = bdf.methods.get(int(method))
    elif len(bdf.methods) == 1:
        meth = next(iter(bdf.methods.values()))
    norm = None
    if meth is not None:
        norm = str(getattr(meth, "norm", None) or "MASS").strip().upper()
    return basic, norm


def file_modes(red, ev: Eigenvectors, *, basic: bool = False, norm: str | None = None,
               n_modes: int | None = None):
    """The modes of a file (:class:`Eigenvectors`) on a deck's model
    (:class:`~.deck.Reduced`), checked (see the module docstring), as a
    :class:`~.eigen.NormalModes` normalised as the importer's (largest
    translation 1).

    Parameters
    ----------
    basic : bool
        The vectors are in the basic frame (``PARAM OUGCORD BASIC``).
    norm : str or None
        The EIGRL NORM (``MASS``, ``MAX``) the generalized masses are
        checked against where the file reports none.
    n_modes : int, optional
        Keep the rigid modes and the lowest ``n_modes`` elastic ones.

    Raises
    ------
    NastranInputError
        Every mode (and grid) that fails a check.
    """
    from .eigen import NormalModes, _allowed_rigid, _orient, basic_shapes, rigid_motions

    src = f"eigenvectors '{ev.path}' on the deck"
    label = [f"mode {int(m)}" for m in ev.mode]
    problems: list[str] = []
    deck_ids = np.asarray(red.grid_ids, np.int64)
    miss = np.setdiff1d(deck_ids, ev.grid_ids)
    extra = np.setdiff1d(ev.grid_ids, deck_ids)
    if miss.size:
        problems.append(f"GRID {_ids(miss)}: in the deck, not in the eigenvectors (every grid "
                        "needed: DISP = ALL)")
    if extra.size:
        problems.append(f"GRID {_ids(extra)}: in the eigenvectors, not in the deck (the deck "
                        "of another run?)")
    if problems:
        raise NastranInputError(problems, src)
    ng = len(deck_ids)
    P = ev.phi[np.searchsorted(ev.grid_ids, deck_ids)]          # (g, 6, n)
    lam = red.cd_frames
    if basic:                                                   # u_cd = Lambda^T u_basic
        P = np.concatenate([np.einsum("gji,gjk->gik", lam, P[:, :3]),
                            np.einsum("gji,gjk->gik", lam, P[:, 3:])], axis=1)
    phi_g = P.reshape(6 * ng, -1)
    nv = phi_g.shape[1]
    eps = max(float(ev.precision), SOLVER_EPS)
    tol = TOL_FACTOR * eps
    f_dofs = np.asarray(red.f_dofs)
    phi_f = phi_g[f_dofs]
    # the constraints: phi_g = G phi_f, row by row
    G = red.G.tocsr()
    back = np.asarray(G @ phi_f)
    bound = tol * (np.abs(phi_g) + np.asarray(abs(G) @ np.abs(phi_f))
                   + np.abs(phi_g).max(axis=0))
    viol = np.abs(phi_g - back) > bound
    spc = set(map(int, red.spc_dofs))
    auto = set(map(int, red.auto_spc_dofs))
    for j in range(nv):
        rows = np.nonzero(viol[:, j])[0]
        if not rows.size:
            continue
        kinds = {"SPC": [], "auto-SPC": [], "rigid element": []}
        for d in rows:
            kinds["SPC" if d in spc else "auto-SPC" if d in auto else "rigid element"].append(d)
        for kind, ds in kinds.items():
            if not ds:
                continue
            worst = max(ds, key=lambda d: abs(phi_g[d, j] - back[d, j]))
            what = {"SPC": "SPC'd DOF (the deck's SPC set) not zero",
                    "auto-SPC": "DOF with neither stiffness nor mass not zero",
                    "rigid element": ("dependent DOF of a rigid element (m-set) not what its "
                                      "independent DOF give")}[kind]
            problems.append(f"{label[j]}: {len(ds)} {what}; the largest: {red.label(worst)} "
                            f"{phi_g[worst, j]:.6g}, the constraint gives {back[worst, j]:.6g} "
                            f"(largest entry {np.abs(phi_g[:, j]).max():.6g})")
    if problems:
        raise NastranInputError(problems, src)
    K, M = red.K.tocsr(), red.M.tocsr()
    absM = abs(M)
    eig = np.asarray(ev.eigenvalue, float)
    # rigid modes: counted from the constraints, as the importer does
    Rg = rigid_motions(red)
    C = _allowed_rigid(red, Rg)
    Rr = Rg[f_dofs] @ C
    n_r = Rr.shape[1]
    Mphi = np.asarray(M @ phi_f)
    gm_raw = np.einsum("ij,ij->j", phi_f, Mphi)
    bad_m = np.nonzero(~(gm_raw > 0.0))[0]
    for j in bad_m:
        problems.append(f"{label[j]}: carries no mass (phi^T M phi = {gm_raw[j]:.6g})")
    if bad_m.size:
        raise NastranInputError(problems, src)
    if nv < n_r:
        raise NastranInputError([(f"the file has {nv} vectors, the model {n_r} rigid-body modes "
                                 "(from its constraints): every rigid mode needed")], src)
    log = [(f"eigenvectors: {ev.file_format} '{ev.path}' ({nv} vectors, precision "
           f"{ev.precision:.2g}{', OUGCORD BASIC' if basic else ''})")]
    if n_r:
        try:
            Lr = la.cholesky(Rr.T @ (M @ Rr), lower=True)
        except la.LinAlgError:
            raise NastranInputError([("the model's rigid-body motions carry no mass (MAT1 "
                                      "RHO, CONM2: the model needs mass in every direction "
                                      "it can move freely)")], "Nastran deck") from None
        Rr = la.solve_triangular(Lr, Rr.T, lower=True).T        # M-orthonormal, canonical
        MR = np.asarray(M @ Rr)
        out = phi_f[:, :n_r] - Rr @ (MR.T @ phi_f[:, :n_r])
        rel = np.sqrt(np.maximum(np.einsum("ij,ij->j", out, np.asarray(M @ out)), 0.0)
                      / gm_raw[:n_r])
        for j in np.nonzero(rel > tol)[0]:
            problems.append(f"{label[j]}: one of the {n_r} lowest vectors (the model has {n_r} "
                            "rigid-body modes, from its constraints) is not a rigid motion "
                            f"(M-norm outside the rigid space {rel[j]:.3g} of the vector's, "
                            f"allowed {tol:.2g})")
        log.append(f"rigid modes: {n_r} (from the constraints); the file's lowest {n_r} span "
                   f"them to {rel.max():.2g} (M-norm)")
    # elastic modes: eigenpairs, in the energy norm of the flexibility
    el = np.arange(n_r, nv)
    eta = np.zeros(nv)
    rho = np.zeros(nv)
    if el.size:
        r = np.asarray(K @ phi_f[:, el]) - Mphi[:, el] * eig[el]
        Kphi = np.asarray(K @ phi_f[:, el])
        rho[el] = np.linalg.norm(r, axis=0) / (np.linalg.norm(Kphi, axis=0)
                                               + np.abs(eig[el]) * np.linalg.norm(Mphi[:, el],
                                                                                  axis=0))
        x = _flexibility(K, Rr, r, red)
        ek = np.einsum("ij,ij->j", phi_f[:, el], Kphi)
        for q, j in enumerate(el):
            if not ek[q] > 0.0 or not eig[j] > 0.0:
                problems.append(f"{label[j]}: eigenvalue {eig[j]:.6g} and strain energy "
                                f"{ek[q]:.6g}, not an elastic mode (the model has {n_r} rigid "
                                f"modes, from its constraints; vector {j + 1} is the "
                                f"{'first' if j == n_r else f'{j - n_r + 1}th'} elastic one)")
                continue
            eta[j] = math.sqrt(max(float(r[:, q] @ x[:, q]), 0.0) / ek[q])
        # the rounding of the file: each entry within eps of itself, the eigenvalue too
        Kd = np.abs(K.diagonal())
        Md = np.abs(M.diagonal())
        rnd = eps * np.sqrt((np.einsum("i,ij->j", Kd, phi_f[:, el] ** 2)
                             + np.abs(eig[el]) * np.einsum("i,ij->j", Md, phi_f[:, el] ** 2))
                            / np.maximum(ek, np.finfo(float).tiny) + 1.0)
        for q, j in enumerate(el):
            if eta[j] > TOL_FACTOR * rnd[q]:
                problems.append(f"{label[j]} ({math.sqrt(max(eig[j], 0.0)) / (2 * np.pi):.6g} "
                                f"Hz): not an eigenpair of the deck's K and M: residual "
                                f"|K phi - lambda M phi| {eta[j]:.3g} in the energy norm "
                                f"(allowed {TOL_FACTOR * rnd[q]:.2g} at the file's precision; "
                                f"relative residual {rho[j]:.3g}): a residual vector (RESVEC "
                                "augmentation) or the modes of another deck")
        log.append(f"eigen-residuals: energy norm at most {eta[el].max():.2g}, relative at "
                   f"most {rho[el].max():.2g}")
    # generalized masses and M-orthogonality
    absphi = np.abs(phi_f)
    AM = np.asarray(absM @ absphi)
    gm_abs = np.einsum("ij,ij->j", absphi, AM)
    rep = np.asarray(ev.gen_mass, float)
    if np.all(np.isfinite(rep)):
        want, what = rep, "the file's (LAMA)"
    elif norm == "MASS":
        want, what = np.ones(nv), "1 (EIGRL NORM = MASS)"
    else:
        want, what = None, ""
    if want is not None:
        for j in range(nv):
            if abs(gm_raw[j] - want[j]) > tol * (gm_abs[j] + abs(want[j])):
                problems.append(f"{label[j]}: generalized mass phi^T M phi = {gm_raw[j]:.8g}, "
                                f"{what} {want[j]:.8g} (the deck's mass is not the run's)")
        log.append(f"generalized masses: against {what}, at most "
                   f"{np.max(np.abs(gm_raw - want) / np.abs(want)):.2g} apart (relative)")
    elif norm == "MAX":
        big = np.abs(phi_f).max(axis=0)
        for j in np.nonzero(np.abs(big - 1.0) > tol)[0]:
            problems.append(f"{label[j]}: largest component {big[j]:.8g}, 1 for EIGRL NORM = MAX")
        log.append("generalized masses: not in the file; the vectors' NORM = MAX checked")
    else:
        log.append("generalized masses: neither in the file nor a NORM to check (computed)")
    O = phi_f.T @ Mphi
    s = np.sqrt(gm_raw)
    # each vector within eps of its own norm: phi_i^T M phi_j within eps of |phi_i|_M |phi_j|_M
    off = np.abs(O) > tol * np.sqrt(np.outer(gm_abs, gm_abs))
    np.fill_diagonal(off, False)
    pairs = np.argwhere(np.triu(off))
    for i, j in pairs[:_MAX_LISTED]:
        problems.append(f"{label[i]} and {label[j]}: not M-orthogonal (phi_i^T M phi_j = "
                        f"{O[i, j] / (s[i] * s[j]):.3g} of their generalized masses)")
    if problems:
        raise NastranInputError(problems, src)
    On = np.abs(O) / np.outer(s, s)
    np.fill_diagonal(On, 0.0)
    log.append(f"M-orthogonality: at most {On.max() if nv > 1 else 0.0:.2g}")
    # the result, as the importer's: the rigid modes in its canonical basis
    keep = nv if n_modes is None else min(nv, n_r + int(n_modes))
    if keep < nv:
        log.append(f"modes: the rigid ones and {keep - n_r} of the file's {nv - n_r} elastic")
    pf = np.hstack([Rr, phi_f[:, n_r:keep]])
    pg = np.asarray(red.G @ pf)
    pg[:, n_r:] = phi_g[:, n_r:keep]          # the file's own values (dependent DOF checked)
    scale = _orient(red, pg)
    pf, pg = pf * scale, pg * scale
    gm = np.einsum("ij,ij->j", pf, np.asarray(M @ pf))
    ev_keep = np.concatenate([np.zeros(n_r), eig[n_r:keep]])
    gk = gm * ev_keep
    f_hz = np.sqrt(ev_keep) / (2 * np.pi)
    phi_b = basic_shapes(red, pg)
    return NormalModes(f_hz=f_hz, rigid=np.arange(keep) < n_r, gen_mass=gm, gen_stiffness=gk,
                       phi_f=pf, phi_g=pg, phi_basic=phi_b, n_rigid=n_r, log=log)


def _ids(a):
    a = list(map(int, a))
    return ", ".join(map(str, a[:_MAX_LISTED])) + (" ..." if len(a) > _MAX_LISTED else "")


def _flexibility(K, Rr, r, red):
    """``K^+ r``: the deflections under the loads ``r`` (columns) on a
    statically determinate support (one f-set DOF per rigid mode, pivoted QR
    of the rigid motions, as :func:`~.eigen.normal_modes`); the support's
    rows of ``r`` are its reactions."""
    from .eigen import determinate_support

    n_f = K.shape[0]
    _, f = determinate_support(Rr, n_f)
    Kff = K[f][:, f].tocsc()
    d = 1.0 / np.sqrt(np.abs(Kff.diagonal()))
    Ks = (sp.diags(d) @ Kff @ sp.diags(d)).tocsc()
    try:
        lu = spla.splu(Ks, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                       options={"SymmetricMode": True})
    except RuntimeError:
        raise NastranInputError([("the deck's stiffness is singular after the constraints "
                                 "(a mechanism)")], "Nastran deck") from None
    x = np.zeros_like(r)
    x[f] = d[:, None] * lu.solve(np.ascontiguousarray(d[:, None] * r[f]))
    return x
