"""Nastran's own modes in (issue 21 item 2): real eigenvectors from an OP2 or
a punch file, read and checked against the deck (:mod:`epw_mmae.nastran.results`).

Nastran environment only (as tests/test_nastran.py).  The decks are written
by the tests with pyNastran's BDF writer, their modes computed by the
importer and written back as Nastran would: a punch file by the small writer
here (the format of SOL 103 ``DISP(PUNCH)``), an OP2 by pyNastran's OP2
writer.  pyNastran 1.4.1's OP2 writer writes the eigenvector table (OUGV1,
float32, the eigenvalues in its header) but skips the eigenvalue table LAMA
(``op2_writer.py``: "skipping table=LAMA"), so the generalized masses of an
OP2 are tested on an OP2 object built in memory.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pyNastran", reason="the Nastran extra (pip install -e '.[nastran,test]' "
                    "in its own environment: pyNastran needs numpy<2, fmpy numpy>=2.1.3)")

from epw_mmae.nastran import NastranInputError
from epw_mmae.nastran.deck import read_bdf, read_deck
from epw_mmae.nastran.modal_file import read_modal_file, write_modal_file
from epw_mmae.nastran.results import (
    eigenvectors_from_op2,
    file_modes,
    output_conventions,
    read_eigenvectors,
)
from pyNastran.bdf.bdf import BDF
from test_nastran import L, _beam, _modes

ROOT = Path(__file__).resolve().parents[1]


def _mass_normalised(red, nm, extra=None):
    """The modes as Nastran writes them: g-set (CD frames), phi^T M phi = 1;
    ``extra``: (phi_f columns, eigenvalues) appended."""
    phi_f = nm.phi_f / np.sqrt(nm.gen_mass)
    lam = (2 * np.pi * nm.f_hz) ** 2
    if extra is not None:
        phi_f = np.hstack([phi_f, extra[0]])
        lam = np.concatenate([lam, extra[1]])
    phi_g = np.asarray(red.G @ phi_f)
    return phi_g.reshape(len(red.grid_ids), 6, -1), lam


def write_punch(path, gids, phi, lam, title="EPW TEST", drop_last_cont=False):
    """A SOL 103 real eigenvector punch file (columns 73-80: the line number)."""
    out = []

    def line(text):
        out.append(f"{text:<72}{len(out) + 1:8d}")

    for j in range(phi.shape[2]):
        line(f"$TITLE   = {title}")
        line("$SUBTITLE= MODES")
        line("$LABEL   =")
        line("$EIGENVECTOR")
        line("$REAL OUTPUT")
        line(f"$SUBCASE ID = {1:11d}")
        line(f"$EIGENVALUE = {lam[j]:14.7E}  MODE = {j + 1:5d}")
        for i, g in enumerate(gids):
            t, r = phi[i, :3, j], phi[i, 3:, j]
            line(f"{int(g):10d}{'G':>8}" + "".join(f"{v:18.6E}" for v in t))
            line("-CONT-" + " " * 12 + "".join(f"{v:18.6E}" for v in r))
    if drop_last_cont:
        out.pop()
    Path(path).write_text("\n".join(out) + "\n")
    return Path(path)


def write_op2(path, gids, phi, lam):
    """The eigenvector table OUGV1 by pyNastran's OP2 writer (float32)."""
    from pyNastran.op2.op2 import OP2
    from pyNastran.op2.tables.oug.oug_eigenvectors import RealEigenvectorArray

    n = phi.shape[2]
    op2 = OP2(debug=None)
    op2.set_mode("msc")
    ng = np.column_stack([np.asarray(gids, int), np.ones(len(gids), int)])
    data = np.transpose(phi, (2, 0, 1)).astype(np.float32)
    vec = RealEigenvectorArray.add_modal_case(
        "OUGV1", ng, data, 1, np.arange(1, n + 1), lam, np.sqrt(np.abs(lam)) / (2 * np.pi),
        title="EPW TEST")
    vec.table_code = 7                  # eigenvectors (add_modal_case leaves 1, displacements)
    op2.eigenvectors[1] = vec
    op2.write_op2(str(path), nastran_format="msc")
    return Path(path)


def _rotated_deck(tmp_path):
    """The cantilever of test_nastran.test_rotated_cp_cd_frames: grids in a
    rotated CORD2R (CP), displacements in a cylindrical CORD2C (CD)."""
    m = BDF(debug=None)
    m.add_cord2r(5, [1.0, 2.0, 3.0], [1.0, 2.5, 4.0], [2.0, 3.0, 3.0])
    m.add_cord2c(6, [0.5, -1.0, 0.0], [0.5, -1.0, 1.0], [1.5, 0.0, 0.3])
    m = _beam(20, model=m, cp=5, cd=6)
    m.write_bdf(str(tmp_path / "probe.bdf"), size=16)
    probe = read_deck(tmp_path / "probe.bdf")
    beta5 = np.asarray(BDF(debug=None).add_cord2r(
        5, [1.0, 2.0, 3.0], [1.0, 2.5, 4.0], [2.0, 3.0, 3.0]).beta())
    for e in m.elements.values():       # v = frame 5's y, in each GA's own CD frame
        e.x = [float(c) for c in probe.cd_frames[e.nodes[0] - 1].T @ beta5[1]]
    return m


def _read(deck, evfile, n_modes=None):
    """As the command line: the file, the deck, its OUGCORD and EIGRL NORM."""
    ev = read_eigenvectors(evfile)
    bdf = read_bdf(deck)
    red = read_deck(deck, model=bdf)
    basic, norm = output_conventions(bdf)
    return red, file_modes(red, ev, basic=basic, norm=norm, n_modes=n_modes)


def _shape_diff(a, b):
    """The largest difference of the shapes (columns) each over its norm, the
    sign of ``b``'s: compared whatever the normalisation of modes whose
    translations are round-off (torsion)."""
    a = a / np.linalg.norm(a, axis=0)
    b = b / np.linalg.norm(b, axis=0)
    return float(np.abs(a * np.sign(np.einsum("ij,ij->j", a, b)) - b).max())


def _setup(tmp_path, model, name, n_modes=6, eigrl=True):
    if eigrl:
        model.add_eigrl(1, nd=n_modes)      # NORM = MASS (the default)
    red, nm = _modes(model, tmp_path, name, n_modes)
    return tmp_path / name, red, nm


@pytest.mark.parametrize("fmt", ["punch", "op2", "punch-basic"])
def test_round_trip_rotated_frames(fmt, tmp_path):
    m = _rotated_deck(tmp_path)
    if fmt == "punch-basic":
        m.add_param("OUGCORD", ["BASIC"])           # the vectors written in the basic frame
    deck, red, nm = _setup(tmp_path, m, "rot.bdf")
    assert not np.allclose(red.cd_frames[3], np.eye(3))          # the CD frames do turn
    phi, lam = _mass_normalised(red, nm)
    if fmt == "punch-basic":
        lam_cd = red.cd_frames
        phi = np.concatenate([np.einsum("gij,gjk->gik", lam_cd, phi[:, :3]),
                              np.einsum("gij,gjk->gik", lam_cd, phi[:, 3:])], axis=1)
        fmt = "punch"
    f = (write_punch(tmp_path / "m.pch", red.grid_ids, phi, lam) if fmt == "punch"
         else write_op2(tmp_path / "m.op2", red.grid_ids, phi, lam))
    ev = read_eigenvectors(f)
    assert ev.file_format == ("punch" if fmt == "punch" else "OP2")
    if "OUGCORD" in m.params:           # the basic frame taken for the CD frames: refused
        with pytest.raises(NastranInputError, match="not an eigenpair"):
            file_modes(red, ev, basic=False, norm="MASS")
    _, got = _read(deck, f)
    prec = 5e-7 if fmt == "punch" else 2.0 ** -24
    print(f"{fmt}: frequencies {np.max(np.abs(got.f_hz / nm.f_hz - 1)):.2g}, shapes "
          f"{_shape_diff(got.phi_g, nm.phi_g):.2g}; {got.log}")
    assert np.allclose(got.f_hz, nm.f_hz, rtol=10 * prec, atol=0)
    assert _shape_diff(got.phi_g, nm.phi_g) < 10 * prec
    assert np.allclose(got.gen_mass, nm.gen_mass, rtol=1e3 * prec)
    # the modal file: the same grids and masses, shapes and frequencies to the file's round-off
    a = read_modal_file(write_modal_file(tmp_path / "a.npz", red, nm, units="SI"))
    b = read_modal_file(write_modal_file(tmp_path / "b.npz", red, got, units="SI",
                                         source=f"{deck} + {f}"))
    for k in ("grid_id", "xyz", "cd_frame", "mass_row", "mass_val", "stiff_val", "rigid"):
        assert np.array_equal(a[k], b[k]), k
    assert np.allclose(b["f_hz"], a["f_hz"], rtol=10 * prec, atol=0)
    ng = len(red.grid_ids)
    assert _shape_diff(b["phi"].reshape(6 * ng, -1), a["phi"].reshape(6 * ng, -1)) < 10 * prec
    assert str(f) in str(b["source"])


def test_free_free_rigid_modes_from_the_constraints(tmp_path):
    deck, red, nm = _setup(tmp_path, _beam(30, spc=""), "free.bdf", n_modes=4)
    assert nm.n_rigid == 6
    phi, lam = _mass_normalised(red, nm)
    # Nastran's rigid vectors are any basis of the rigid space, their eigenvalues round-off
    T = np.linalg.qr(np.random.default_rng(1).standard_normal((6, 6)))[0]
    phi[:, :, :6] = phi[:, :, :6] @ T
    lam[:6] = [-3e-6, 1e-7, 2e-6, 4e-6, 5e-6, 8e-6]
    f = write_op2(tmp_path / "free.op2", red.grid_ids, phi, lam)
    _, got = _read(deck, f)
    assert got.n_rigid == 6 and got.rigid[:6].all() and not got.rigid[6:].any()
    assert np.all(got.f_hz[:6] == 0.0) and np.all(got.gen_stiffness[:6] == 0.0)
    # reported in the importer's canonical basis (the span is what the file gives)
    assert np.allclose(got.phi_g[:, :6], nm.phi_g[:, :6], rtol=0, atol=1e-6)
    assert np.allclose(got.f_hz[6:], nm.f_hz[6:], rtol=1e-6, atol=0)
    # elastic vectors first: the lowest six are not rigid motions -> refused
    bad = np.concatenate([phi[:, :, 6:], phi[:, :, :6]], axis=2)
    lam_b = np.sort(np.concatenate([lam[6:], lam[:6] + lam[6:].max()]))
    write_punch(tmp_path / "bad.pch", red.grid_ids, bad, lam_b)
    with pytest.raises(NastranInputError) as exc:
        _read(deck, tmp_path / "bad.pch")
    assert "mode 1: one of the 6 lowest vectors" in str(exc.value)
    assert "not a rigid motion" in str(exc.value)


def _static_residual_vector(red, nm, grid, comp):
    """RESVEC's augmentation: the static shape under a unit load, made
    M-orthonormal to the modes; its Rayleigh quotient as its eigenvalue."""
    import scipy.sparse.linalg as spla

    Fg = np.zeros(red.K_gg.shape[0])
    Fg[6 * int(np.searchsorted(red.grid_ids, grid)) + comp] = 1.0
    psi = spla.spsolve(red.K.tocsc(), red.G.T @ Fg)
    Phi = nm.phi_f / np.sqrt(nm.gen_mass)
    for _ in range(2):
        psi = psi - Phi @ (Phi.T @ (red.M @ psi))
    psi = psi / np.sqrt(psi @ (red.M @ psi))
    return psi[:, None], np.array([psi @ (red.K @ psi)])


@pytest.mark.parametrize("fmt", ["punch", "op2"])
def test_residual_vector_refused(fmt, tmp_path):
    deck, red, nm = _setup(tmp_path, _beam(30), "resvec.bdf", n_modes=6)
    psi, lam_psi = _static_residual_vector(red, nm, 31, 1)
    assert lam_psi[0] > (2 * np.pi * nm.f_hz[-1]) ** 2       # above the modes, ascending
    phi, lam = _mass_normalised(red, nm, extra=(psi, lam_psi))
    f = (write_punch(tmp_path / "r.pch", red.grid_ids, phi, lam) if fmt == "punch"
         else write_op2(tmp_path / "r.op2", red.grid_ids, phi, lam))
    with pytest.raises(NastranInputError) as exc:
        _read(deck, f)
    msg = str(exc.value)
    print(msg)
    assert "mode 7 (" in msg and "not an eigenpair" in msg and "RESVEC" in msg
    assert "mode 6 (" not in msg                  # the true modes pass, at the same precision
    # without it, the same file is read
    f2 = write_punch(tmp_path / "ok.pch", red.grid_ids, phi[:, :, :6], lam[:6])
    assert len(_read(deck, f2)[1].f_hz) == 6


def test_wrong_generalized_mass_refused(tmp_path):
    deck, red, nm = _setup(tmp_path, _beam(20), "gm.bdf", n_modes=4)
    phi, lam = _mass_normalised(red, nm)
    phi[:, :, 2] *= 1.001          # mode 3 not mass-normalised (EIGRL NORM = MASS)
    write_punch(tmp_path / "gm.pch", red.grid_ids, phi, lam)
    with pytest.raises(NastranInputError) as exc:
        _read(deck, tmp_path / "gm.pch")
    msg = str(exc.value)
    assert "mode 3: generalized mass" in msg and "NORM = MASS" in msg
    assert "mode 2:" not in msg


def test_op2_lama_generalized_masses(tmp_path):
    """The LAMA path on an OP2 object (pyNastran 1.4.1 does not write LAMA)."""
    from pyNastran.op2.op2 import OP2
    from pyNastran.op2.tables.lama_eigenvalues.lama_objects import RealEigenvalues

    _, red, nm = _setup(tmp_path, _beam(20), "lama.bdf", n_modes=4)
    phi, lam = _mass_normalised(red, nm)
    write_op2(tmp_path / "l.op2", red.grid_ids, phi, lam)
    op2 = OP2(debug=None)
    op2.read_op2(str(tmp_path / "l.op2"))

    def with_lama(gm, nmodes=4):
        e = RealEigenvalues("EPW TEST", "LAMA", nmodes=nmodes)
        e.mode[:] = np.arange(1, nmodes + 1)
        e.extraction_order[:] = e.mode
        e.eigenvalues[:] = lam[:nmodes]
        e.generalized_mass[:] = gm[:nmodes]
        op2.eigenvalues = {"EPW TEST": e}
        return eigenvectors_from_op2(op2, "l.op2")

    ev = with_lama(np.ones(4))
    assert np.all(ev.gen_mass == 1.0)
    got = file_modes(red, ev)
    assert any("against the file's (LAMA)" in s for s in got.log)
    with pytest.raises(NastranInputError) as exc:
        file_modes(red, with_lama(np.array([1.0, 1.0, 1.01, 1.0])))
    assert "mode 3: generalized mass" in str(exc.value) and "LAMA" in str(exc.value)
    with pytest.raises(NastranInputError) as exc:
        with_lama(np.ones(3), nmodes=3)
    assert "mode count mismatch" in str(exc.value)


def test_broken_rbe2_and_spc_refused(tmp_path):
    m = _beam(20)
    m.add_grid(600, [L + 0.2, 0.1, 0.0])
    m.add_rbe2(700, 21, "123456", [600])
    m.add_conm2(500, 600, 2.0, I=[0.01, 0.0, 0.01, 0.0, 0.0, 0.01])
    deck, red, nm = _setup(tmp_path, m, "rbe2.bdf", n_modes=4)
    phi, lam = _mass_normalised(red, nm)
    i600 = int(np.searchsorted(red.grid_ids, 600))
    ok = write_punch(tmp_path / "ok.pch", red.grid_ids, phi, lam)
    assert len(_read(deck, ok)[1].f_hz) == 4
    phi[i600, 1, 1] += 0.01 * np.abs(phi[:, :, 1]).max()     # mode 2: grid 600's T2 moved
    phi[0, 2, 3] = 1e-3 * np.abs(phi[:, :, 3]).max()         # mode 4: the clamped grid moves
    write_punch(tmp_path / "bad.pch", red.grid_ids, phi, lam)
    with pytest.raises(NastranInputError) as exc:
        _read(deck, tmp_path / "bad.pch")
    msg = str(exc.value)
    assert "mode 2: 1 dependent DOF of a rigid element" in msg and "GRID 600 component 2" in msg
    assert "mode 4: 1 SPC'd DOF" in msg and "GRID 1 component 3" in msg
    assert "mode 1:" not in msg and "mode 3:" not in msg


def test_missing_and_foreign_grids_refused(tmp_path):
    deck, red, nm = _setup(tmp_path, _beam(10), "grids.bdf", n_modes=3)
    phi, lam = _mass_normalised(red, nm)
    gids = red.grid_ids.copy()
    gids[4] = 999                    # grid 5 missing, 999 not in the deck
    write_punch(tmp_path / "g.pch", gids, phi, lam)
    with pytest.raises(NastranInputError) as exc:
        _read(deck, tmp_path / "g.pch")
    msg = str(exc.value)
    assert "GRID 5: in the deck, not in the eigenvectors" in msg
    assert "GRID 999: in the eigenvectors, not in the deck" in msg


def test_malformed_punch_files_refused_with_line_numbers(tmp_path):
    _, red, nm = _setup(tmp_path, _beam(4), "p.bdf", n_modes=3)
    phi, lam = _mass_normalised(red, nm)
    ng = len(red.grid_ids)
    per_mode = 7 + 2 * ng
    # truncated: the last -CONT- line missing
    t = write_punch(tmp_path / "t.pch", red.grid_ids, phi, lam, drop_last_cont=True)
    with pytest.raises(NastranInputError) as exc:
        read_eigenvectors(t)
    last = 3 * per_mode - 1
    assert f"line {last}: GRID {ng} of mode 3: no -CONT- line" in str(exc.value)
    assert "truncated" in str(exc.value)
    # a mode missing (mode 2's block cut out), a mode cut short
    lines = write_punch(tmp_path / "a.pch", red.grid_ids, phi, lam).read_text().splitlines()
    cut = lines[:per_mode] + lines[2 * per_mode:]
    (tmp_path / "b.pch").write_text("\n".join(cut) + "\n")
    with pytest.raises(NastranInputError) as exc:
        read_eigenvectors(tmp_path / "b.pch")
    assert "numbered [1, 3]" in str(exc.value)
    short = lines[:2 * per_mode - 4] + lines[2 * per_mode:]
    (tmp_path / "c.pch").write_text("\n".join(short) + "\n")
    with pytest.raises(NastranInputError) as exc:
        read_eigenvectors(tmp_path / "c.pch")
    assert f"line {per_mode + 7}: mode 2 lacks GRID {ng - 1}, {ng}" in str(exc.value)
    # a bad number, a complex table, a stress table: each named with its line
    bad = list(lines)
    bad[7] = bad[7][:18] + f"{'1.0E+0X':>18}" + bad[7][36:]
    bad[2 * per_mode + 4] = f"{'$REAL-IMAGINARY OUTPUT':<72}{2 * per_mode + 5:8d}"
    bad[per_mode + 3] = f"{'$ELEMENT STRESSES':<72}{per_mode + 4:8d}"
    (tmp_path / "d.pch").write_text("\n".join(bad) + "\n")
    with pytest.raises(NastranInputError) as exc:
        read_eigenvectors(tmp_path / "d.pch")
    msg = str(exc.value)
    print(msg)
    assert "line 8: GRID 1 T1 '1.0E+0X' is not a number" in msg
    assert f"line {2 * per_mode + 5}: $REAL-IMAGINARY OUTPUT: complex eigenvectors" in msg
    assert len(exc.value.problems) == 4          # a complex block: one message, not per line
    assert f"line {per_mode + 4}: '$ELEMENT STRESSES'" in msg
    # the extension against the content
    (tmp_path / "e.op2").write_text("\n".join(lines) + "\n")
    with pytest.raises(NastranInputError) as exc:
        read_eigenvectors(tmp_path / "e.op2")
    assert "the extension says OP2" in str(exc.value)
    (tmp_path / "f.bin").write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe")
    with pytest.raises(NastranInputError, match="neither an OP2 .* nor a punch file"):
        read_eigenvectors(tmp_path / "f.bin")
    with pytest.raises(NastranInputError, match="no such file"):
        read_eigenvectors(tmp_path / "none.op2")


def test_command_lines(tmp_path):
    deck, red, nm = _setup(tmp_path, _beam(20), "cli.bdf", n_modes=4)
    phi, lam = _mass_normalised(red, nm)
    f = write_punch(tmp_path / "cli.pch", red.grid_ids, phi, lam)
    r = subprocess.run([sys.executable, "-m", "epw_mmae.nastran", str(deck), "--eigenvectors",
                        str(f), "--json", "--out", str(tmp_path / "m.npz"), "--units", "SI"],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    rows = json.loads(r.stdout)
    assert len(rows) == 4 and all(not x["rigid"] for x in rows)
    assert np.allclose([x["f_hz"] for x in rows], nm.f_hz, rtol=5e-6, atol=0)
    assert "eigenvectors: punch" in r.stderr
    two = subprocess.run([sys.executable, "-m", "epw_mmae.nastran", str(deck), "--eigenvectors",
                          str(f), "--json", "--modes", "2"], capture_output=True, text=True,
                         cwd=ROOT)
    assert two.returncode == 0, two.stderr
    assert json.loads(two.stdout) == rows[:2]
    d = read_modal_file(tmp_path / "m.npz")
    assert str(f) in str(d["source"]) and str(deck) in str(d["source"])
    h = subprocess.run([sys.executable, "-m", "harness", "modes", "--nastran", str(deck),
                        "--eigenvectors", str(f), "--json"], capture_output=True, text=True,
                       cwd=ROOT)
    assert h.returncode == 0, h.stderr
    assert json.loads(h.stdout) == rows
    phi[:, :, 1] *= 1.01
    write_punch(tmp_path / "bad.pch", red.grid_ids, phi, lam)
    bad = subprocess.run([sys.executable, "-m", "harness", "modes", "--nastran", str(deck),
                          "--eigenvectors", str(tmp_path / "bad.pch"), "--json"],
                         capture_output=True, text=True, cwd=ROOT)
    assert bad.returncode == 2 and "mode 2: generalized mass" in bad.stderr
    # an OP2 the same way: pyNastran's log kept off stdout (the JSON)
    phi[:, :, 1] /= 1.01
    o = write_op2(tmp_path / "cli.op2", red.grid_ids, phi, lam)
    r2 = subprocess.run([sys.executable, "-m", "epw_mmae.nastran", str(deck), "--eigenvectors",
                         str(o), "--json"], capture_output=True, text=True, cwd=ROOT)
    assert r2.returncode == 0, r2.stderr
    rows2 = json.loads(r2.stdout)
    assert np.allclose([x["f_hz"] for x in rows2], [x["f_hz"] for x in rows], rtol=1e-6)
    assert "eigenvectors: OP2" in r2.stderr
    alone = subprocess.run([sys.executable, "-m", "harness", "modes", "--eigenvectors",
                            str(f), "--json"], capture_output=True, text=True, cwd=ROOT)
    assert alone.returncode == 2 and "needs --nastran" in alone.stderr
