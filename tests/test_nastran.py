"""The Nastran importer and exporter (issue 21, phase A).

Runs in the Nastran environment only (``pip install -e ".[nastran,test]"``,
numpy < 2, no FMU runner: pyNastran 1.4.1 and fmpy cannot share one); the
main environment skips the module.  Every deck is written by the tests with
pyNastran's BDF writer.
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

from epw_mmae.datafile import InputError
from epw_mmae.nastran import NastranInputError
from epw_mmae.nastran.deck import read_deck
from epw_mmae.nastran.eigen import normal_modes
from epw_mmae.nastran.modal_file import (
    ModalFileError,
    read_modal_file,
    write_modal_file,
)
from pyNastran.bdf.bdf import BDF

ROOT = Path(__file__).resolve().parents[1]
E, NU, RHO = 7.0e10, 0.3, 2700.0
G_MOD = E / (2 * (1 + NU))
A, I1, I2, J = 1.0e-3, 2.0e-7, 5.0e-7, 3.0e-7
L = 2.0
BETA_CANT = (1.8751040687119611, 4.6940911329741745, 7.854757438237613)
BETA_FREE = (4.730040744862704, 7.853204624095838)


def _eb(beta, I_, length=L, m=RHO * A):
    return beta ** 2 / (2 * np.pi) * np.sqrt(E * I_ / (m * length ** 4))


def _beam(n=40, kind="CBAR", coupled=True, spc="123456", xyz0=(0.0, 0.0, 0.0),
          axis=(1.0, 0.0, 0.0), v=(0.0, 1.0, 0.0), cp=0, cd=0, model=None, pa=0, pb_first=0):
    """A straight beam of n elements from grid 1; returns the BDF."""
    m = BDF(debug=None) if model is None else model
    axis = np.asarray(axis, float)
    for i in range(n + 1):
        m.add_grid(i + 1, [float(c) for c in np.asarray(xyz0) + L * i / n * axis], cp=cp, cd=cd)
    m.add_mat1(1, E, G_MOD, None, RHO)
    if kind == "CBAR":
        m.add_pbar(1, 1, A, I1, I2, 0.0, J)
    else:
        m.add_pbeam(1, 1, [0.0], ["C"], [A], [I1], [I2], [0.0], [J], k1=0.0, k2=0.0)
    add = m.add_cbar if kind == "CBAR" else m.add_cbeam
    for i in range(n):
        add(i + 1, 1, [i + 1, i + 2], [float(c) for c in v], None,
            pa=pa if i == 0 else 0, pb=pb_first if i == 0 else 0)
    if spc:
        m.add_spc1(1, spc, [1])
    if coupled:
        m.add_param("COUPMASS", [1])
    return m


def _modes(m, tmp_path, name="deck.bdf", n_modes=None):
    p = tmp_path / name
    m.write_bdf(str(p), size=16)
    red = read_deck(p)
    return red, normal_modes(red, n_modes)


def _elastic(nm):
    return nm.f_hz[nm.n_rigid:]


@pytest.mark.parametrize("kind", ["CBAR", "CBEAM"])
def test_cantilever_against_euler_bernoulli(kind, tmp_path):
    _, nm = _modes(_beam(60, kind), tmp_path, n_modes=8)
    assert nm.n_rigid == 0
    want = sorted([_eb(b, I_) for b in BETA_CANT for I_ in (I1, I2)])
    got = _elastic(nm)
    # each bending tone (torsion interleaves): the nearest computed one
    err = np.array([np.min(np.abs(got / w - 1)) for w in want])
    print(f"{kind} cantilever, 60 elements: Euler-Bernoulli errors {err}")
    assert err.max() < 1e-6, err
    # torsion: f = (2k-1)/(4L) sqrt(GJ / (rho Ip)), Ip = I1 + I2 (coupled mass)
    ft = 1 / (4 * L) * np.sqrt(G_MOD * J / (RHO * (I1 + I2)))
    assert np.min(np.abs(_elastic(nm) / ft - 1)) < 1e-3


def test_lumped_mass_converges(tmp_path):
    _, nm = _modes(_beam(100, coupled=False), tmp_path, n_modes=2)
    assert abs(_elastic(nm)[0] / _eb(BETA_CANT[0], I1) - 1) < 1e-3


def test_lumped_cbeam_holds_its_torsional_inertia(tmp_path):
    """The lumped CBEAM's torsion tones converge to the rod's closed form
    f = (2k-1)/(4L) sqrt(GJ / (rho Ip)), Ip = I1 + I2; the lumped CBAR has
    no torsional inertia (its rotations are massless), so no torsion tone."""
    ft = 1 / (4 * L) * np.sqrt(G_MOD * J / (RHO * (I1 + I2)))
    _, nm = _modes(_beam(100, "CBEAM", coupled=False), tmp_path, "beam.bdf", n_modes=12)
    got = _elastic(nm)
    assert np.min(np.abs(got / ft - 1)) < 1e-4
    assert np.min(np.abs(got / (3 * ft) - 1)) < 1e-3
    # a pure torsion mode (round-off translations) is scaled by its largest
    # rotation, 1, not by its noise: generalized mass rho Ip L / 2 for the
    # first mode sin(pi x / 2L) of the rod, to the lumping's 1e-3
    j = nm.n_rigid + int(np.argmin(np.abs(got / ft - 1)))
    P = nm.phi_g[:, j].reshape(-1, 6)
    assert np.abs(P[:, 3:]).max() == pytest.approx(1.0, rel=1e-12)
    assert np.abs(P[:, :3]).max() < 1e-9
    assert nm.gen_mass[j] == pytest.approx(RHO * (I1 + I2) * L / 2, rel=2e-2)
    _, nb = _modes(_beam(100, "CBAR", coupled=False), tmp_path, "bar.bdf", n_modes=12)
    bend = sorted([_eb(b, I_) for b in BETA_CANT for I_ in (I1, I2)])
    assert np.min(np.abs(_elastic(nb) / ft - 1)) > 0.05
    assert np.min(np.abs(_elastic(nb)[:6] / np.array(bend) - 1)) < 1e-3


def test_free_free_six_rigid_modes_from_constraints(tmp_path):
    red, nm = _modes(_beam(60, spc=""), tmp_path, n_modes=4)
    assert nm.n_rigid == 6 and np.all(nm.f_hz[:6] == 0.0) and nm.rigid[:6].all()
    el = _elastic(nm)
    assert abs(el[0] / _eb(BETA_FREE[0], I1) - 1) < 1e-6
    assert abs(el[1] / _eb(BETA_FREE[0], I2) - 1) < 1e-6
    # rigid modes carry no strain energy and are M-orthogonal to the elastic ones
    K, M = red.K, red.M
    phi = nm.phi_f
    assert np.abs(K @ phi[:, :6]).max() < 1e-8 * abs(K).max()
    off = phi[:, :6].T @ (M @ phi[:, 6:])
    assert np.abs(off).max() < 1e-10 * nm.gen_mass.max()


def test_one_spc_component_leaves_five_rigid_modes(tmp_path):
    m = _beam(20, spc="")
    m.add_spc1(1, "2", [1])
    _, nm = _modes(m, tmp_path, n_modes=2)
    assert nm.n_rigid == 5


def test_offsets_equal_rigid_arms(tmp_path):
    h = np.array([0.0, 0.1, 0.05])
    n = 20
    a = _beam(n, xyz0=h, spc="")
    for e in a.elements.values():
        e.wa = -h
        e.wb = -h
    a.add_spc1(1, "123456", [1])
    b = _beam(n, spc="")
    for i in range(n + 1):
        b.add_grid(1000 + i, [float(c) for c in np.array([L * i / n, 0, 0]) + h])
        b.add_rbe2(2000 + i, 1000 + i, "123456", [i + 1])
    b.add_spc1(1, "123456", [1000])
    _, na = _modes(a, tmp_path, "a.bdf", 6)
    _, nb = _modes(b, tmp_path, "b.bdf", 6)
    assert np.allclose(na.f_hz, nb.f_hz, rtol=1e-10, atol=0)


def test_pin_flags_equal_a_pinned_end(tmp_path):
    # lumped mass: the released rotations carry none either way
    a = _beam(40, coupled=False, pa=56)
    b = _beam(40, coupled=False, spc="1234")
    for m in (a, b):
        m.add_spc1(1, "123456", [41])   # clamped at the far end
    _, na = _modes(a, tmp_path, "a.bdf", 4)
    _, nb = _modes(b, tmp_path, "b.bdf", 4)
    assert np.allclose(na.f_hz, nb.f_hz, rtol=1e-9, atol=0)
    # pinned-clamped: beta L = 3.9266
    assert abs(_elastic(na)[0] / _eb(3.926602312047919, I1) - 1) < 2e-3
    # pinned at grid 1 and nothing else: the beam turns about the pin as a rigid
    # body (grid 1's rotations, held, touch nothing: they hold nothing), two rigid
    # modes, then the pinned-free tones (beta L = 3.9266, as pinned-clamped)
    red, nm = _modes(_beam(10, pa=56), tmp_path, "mech.bdf", 2)
    assert nm.n_rigid == 2 and sorted(int(d) % 6 for d in red.inert_spc_dofs) == [4, 5]
    assert np.allclose(_elastic(nm), [_eb(3.926602312047919, I_) for I_ in (I1, I2)], rtol=2e-3)
    # the inert DOF free no more than they should: the free end held in y and in
    # rotation, the turns about the pin are held there, no rigid mode is left
    m = _beam(10, pa=56)
    m.add_spc1(1, "456", [11])
    m.add_spc1(1, "2", [11])
    _, nm2 = _modes(m, tmp_path, "held.bdf", 2)
    assert nm2.n_rigid == 0


def test_rotated_cp_cd_frames(tmp_path):
    ref = _modes(_beam(20), tmp_path, "ref.bdf", 6)[1]
    m = BDF(debug=None)
    m.add_cord2r(5, [1.0, 2.0, 3.0], [1.0, 2.5, 4.0], [2.0, 3.0, 3.0])
    m.add_cord2c(6, [0.5, -1.0, 0.0], [0.5, -1.0, 1.0], [1.5, 0.0, 0.3])
    # grids in frame 5 (CP) along its x axis, displacements in the cylindrical frame 6;
    # the orientation vector in GA's CD frame: v basic = frame 5's y
    m = _beam(20, model=m, cp=5, cd=6, v=(0.0, 1.0, 0.0))
    m.write_bdf(str(tmp_path / "tmp.bdf"), size=16)
    probe = read_deck(tmp_path / "tmp.bdf")
    beta5 = np.asarray(BDF(debug=None).add_cord2r(
        5, [1.0, 2.0, 3.0], [1.0, 2.5, 4.0], [2.0, 3.0, 3.0]).beta())
    for e in m.elements.values():
        # the cylindrical frame turns from grid to grid: v in each GA's own CD frame
        lam_a = probe.cd_frames[e.nodes[0] - 1]
        e.x = [float(c) for c in lam_a.T @ beta5[1]]
    _, nm = _modes(m, tmp_path, "rot.bdf", 6)
    assert np.allclose(nm.f_hz, ref.f_hz, rtol=1e-10, atol=0)


def _mass_block(red, gid):
    i = int(np.searchsorted(red.grid_ids, gid))
    return red.M_gg[6 * i:6 * i + 6, 6 * i:6 * i + 6].toarray()


def test_conm2_offset_inertia_and_cid(tmp_path):
    m = BDF(debug=None)
    m.add_grid(1, [1.0, 2.0, 3.0])
    m.add_grid(2, [2.0, 2.0, 3.0])
    m.add_cord2r(7, [0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0])   # x'=y, y'=-x
    mass, X = 3.0, np.array([0.2, -0.1, 0.3])
    Iv = [2.0, 0.1, 3.0, 0.2, 0.3, 4.0]
    m.add_conm2(10, 1, mass, cid=0, X=list(X), I=Iv)
    m.add_conm2(11, 2, mass, cid=7, X=list(X), I=Iv)
    m.add_celas2(20, 1.0e3, [1, 2], c1=1, c2=1)
    m.write_bdf(str(tmp_path / "m.bdf"), size=16)
    # the masses alone: the rest is not connected -> build the blocks directly
    from epw_mmae.nastran.deck import _add_conm2, _Assembler, read_bdf

    bdf = read_bdf(tmp_path / "m.bdf")
    Ic = np.array([[2.0, -0.1, -0.2], [-0.1, 3.0, -0.3], [-0.2, -0.3, 4.0]])
    for eid, lam in ((10, np.eye(3)), (11, np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]))):
        asm = _Assembler(bdf, [])
        _add_conm2(asm, bdf.masses[eid])
        Mb = asm.csr(asm.mb).toarray()
        i = bdf.masses[eid].nid - 1
        B = Mb[6 * i:6 * i + 6, 6 * i:6 * i + 6]
        c = lam @ X
        Ib = lam @ Ic @ lam.T
        I_grid = Ib + mass * (c @ c * np.eye(3) - np.outer(c, c))
        assert np.allclose(B[:3, :3], mass * np.eye(3))
        assert np.allclose(B[3:, 3:], I_grid, rtol=1e-13)
        # first moments: M_ut = -m skew(c)
        assert np.allclose(B[:3, 3:], -mass * np.array(
            [[0, -c[2], c[1]], [c[2], 0, -c[0]], [-c[1], c[0], 0]]))


def _tip_mass_models(tmp_path, chain):
    """A cantilever with a tip mass at an offset point P: held by a chain of
    rigid elements through massless grids (chain=True) or as a CONM2 offset."""
    n = 20
    P = np.array([L + 0.3, 0.2, -0.1])
    mass, Iv = 5.0, [0.02, 0.0, 0.03, 0.0, 0.0, 0.04]
    m = _beam(n)
    tip = n + 1
    if chain == "conm2":
        m.add_conm2(500, tip, mass, X=[float(c) for c in P - [L, 0, 0]], I=Iv)
    elif chain == "rbe2-rbar":
        mid = np.array([L + 0.1, 0.05, 0.0])
        m.add_grid(600, [float(c) for c in mid])
        m.add_grid(601, [float(c) for c in P])
        m.add_rbe2(700, tip, "123456", [600])
        m.add_rbar(701, [600, 601], "123456", "", "", "123456")
        m.add_conm2(500, 601, mass, I=Iv)
    elif chain == "rbe3":
        # four grids tied rigidly to the tip, the mass at the RBE3's reference grid
        for k, d in enumerate(([0, .2, 0], [0, -.2, 0], [0, 0, .2], [0, 0, -.2])):
            m.add_grid(610 + k, [float(c) for c in np.array([L, 0, 0]) + d])
        m.add_rbe2(710, tip, "123456", [610, 611, 612, 613])
        m.add_grid(601, [float(c) for c in P])
        m.add_rbe3(711, 601, "123456", [1.0], ["123"], [[610, 611, 612, 613]])
        m.add_conm2(500, 601, mass, I=Iv)
    return _modes(m, tmp_path, f"{chain}.bdf", 8)[1]


@pytest.mark.parametrize("chain", ["rbe2-rbar", "rbe3"])
def test_rigid_chains_to_massless_grids(chain, tmp_path):
    ref = _tip_mass_models(tmp_path, "conm2")
    got = _tip_mass_models(tmp_path, chain)
    assert np.allclose(got.f_hz, ref.f_hz, rtol=1e-9, atol=0)


def test_wtmass_scales_every_mass(tmp_path):
    a = _beam(20)
    a.add_conm2(500, 21, 1.0)
    b = _beam(20)
    b.materials[1].rho = RHO / 0.25
    b.add_conm2(500, 21, 4.0)
    b.add_param("WTMASS", [0.25])
    _, na = _modes(a, tmp_path, "a.bdf", 4)
    _, nb = _modes(b, tmp_path, "b.bdf", 4)
    assert np.allclose(na.f_hz, nb.f_hz, rtol=1e-12, atol=0)


def test_m2gg_takes_cm2_not_wtmass(tmp_path):
    """WTMASS scales the element and CONM2 masses, not an M2GG DMIG, which
    PARAM CM2 scales (and K2GG PARAM CK2): the tip mass as a DMIG on M2GG
    weighs the same with WTMASS 0.25, and CM2 = 2 doubles it."""
    from pyNastran.bdf.case_control_deck import CaseControlDeck

    def deck(name, wtmass=None, cm2=None, ck2=None):
        m = _beam(20)
        m.executive_control_lines = ["SOL 103", "CEND"]
        m.add_dmig("MTIP", 6, 1, 1, 0, None, [(21, 2)], [(21, 2)], [3.0])
        m.add_dmig("KTIP", 6, 1, 1, 0, None, [(21, 2)], [(21, 2)], [1.0e3])
        m.case_control_deck = CaseControlDeck(["SPC = 1", "M2GG = MTIP", "K2GG = KTIP",
                                               "BEGIN BULK"])
        for k, v in (("WTMASS", wtmass), ("CM2", cm2), ("CK2", ck2)):
            if v is not None:
                m.add_param(k, [v])
        if wtmass is not None:
            m.materials[1].rho = RHO / wtmass
        return read_deck(_write(m, tmp_path / name))

    def tip(red, which):
        A = (red.M_gg if which == "M" else red.K_gg).toarray()
        i = 6 * int(np.flatnonzero(red.grid_ids == 21)[0]) + 1
        return A, A[i, i]

    base, scaled, doubled = deck("a.bdf"), deck("b.bdf", wtmass=0.25), deck("c.bdf", cm2=2.0,
                                                                             ck2=0.5)
    Ma, _ = tip(base, "M")
    Mb, _ = tip(scaled, "M")
    assert np.allclose(Mb, Ma, rtol=1e-12, atol=0.0)
    Mc, _ = tip(doubled, "M")
    Kc, _ = tip(doubled, "K")
    Ka, _ = tip(base, "K")
    dM, dK = Mc - Ma, Kc - Ka
    i = 6 * int(np.flatnonzero(base.grid_ids == 21)[0]) + 1
    assert dM[i, i] == pytest.approx(3.0, rel=1e-12) and np.count_nonzero(dM) == 1
    assert dK[i, i] == pytest.approx(-500.0, rel=1e-12) and np.count_nonzero(dK) == 1
    assert not [x for x in doubled.not_used if "CM2" in x or "CK2" in x]


def test_springs_and_bush_two_masses(tmp_path):
    k1, k2, m1, m2 = 1.0e4, 2.0e4, 2.0, 3.0
    for kind in ("CELAS2", "CELAS1", "CBUSH"):
        m = BDF(debug=None)
        for g in (1, 2, 3):
            m.add_grid(g, [float(g), 0.0, 0.0])
        m.add_spc1(1, "123456", [1])
        m.add_spc1(1, "23456", [2, 3])
        m.add_conm2(10, 2, m1)
        m.add_conm2(11, 3, m2)
        if kind == "CELAS2":
            m.add_celas2(20, k1, [1, 2], 1, 1)
            m.add_celas2(21, k2, [2, 3], 1, 1)
        elif kind == "CELAS1":
            m.add_pelas(30, k1)
            m.add_pelas(31, k2)
            m.add_celas1(20, 30, [1, 2], 1, 1)
            m.add_celas1(21, 31, [2, 3], 1, 1)
        else:
            m.add_pbush(30, [k1, 1e3, 1e3, 1e3, 1e3, 1e3], [], [])
            m.add_pbush(31, [k2, 1e3, 1e3, 1e3, 1e3, 1e3], [], [])
            m.add_cbush(20, 30, [1, 2], [0.0, 1.0, 0.0], None)
            m.add_cbush(21, 31, [2, 3], [0.0, 1.0, 0.0], None)
        _, nm = _modes(m, tmp_path, f"{kind}.bdf", 2)
        Kc = np.array([[k1 + k2, -k2], [-k2, k2]])
        w2 = np.sort(np.linalg.eigvals(np.linalg.solve(np.diag([m1, m2]), Kc)).real)
        assert np.allclose(nm.f_hz, np.sqrt(w2) / (2 * np.pi), rtol=1e-12), kind


def test_crod_axial_closed_form(tmp_path):
    m = BDF(debug=None)
    n = 200
    for i in range(n + 1):
        m.add_grid(i + 1, [L * i / n, 0.0, 0.0])
    m.add_mat1(1, E, G_MOD, None, RHO)
    m.add_prod(1, 1, A, J)
    for i in range(n):
        m.add_crod(i + 1, 1, [i + 1, i + 2])
    m.add_spc1(1, "123456", [1])
    m.add_spc1(1, "23456", list(range(2, n + 2)))
    m.add_param("COUPMASS", [1])
    _, nm = _modes(m, tmp_path, n_modes=1)
    assert abs(nm.f_hz[0] / (np.sqrt(E / RHO) / (4 * L)) - 1) < 1e-4


def test_round_trip_of_the_built_in_airframe(tmp_path):
    from epw_mmae.aircraft import load_aircraft
    from epw_mmae.nastran.export import export_aircraft
    from epw_mmae.structure.model import build_structure
    from epw_mmae.structure.modes import basic_forms

    deck = export_aircraft(None, tmp_path / "exp")
    text = deck.read_text()
    for card in ("GRID", "CBAR", "PBAR", "CONM2", "RBE2", "SPC1", "MAT1", "EIGRL"):
        assert f"\n{card}" in text, card
    red = read_deck(deck)
    # a deck Nastran runs: DMIG names of at most 8 characters, each selected by
    # the case control's K2GG / M2GG (lines of at most 72 columns, continued
    # after a comma), one per CBAR and one for the rest
    case = text[text.index("CEND"):text.index("BEGIN BULK")].splitlines()
    assert max(len(line) for line in case) <= 72
    model = BDF(debug=None)
    model.read_bdf(str(deck))
    n_bar = sum(1 for e in model.elements.values() if e.type == "CBAR")
    assert all(len(name) <= 8 for name in model.dmig)
    for key, pre in (("K2GG", "KC"), ("M2GG", "MC")):
        sel = [n for _, n in model.case_control_deck.subcases[1].get_parameter(key)[0]]
        assert len(sel) == len(set(sel)) == n_bar + 1 and f"{pre}ORRL" in sel, key
        assert {f"{pre}{k + 1}" for k in range(n_bar)} <= set(sel), key
    assert set(model.dmig) == {n for key in ("K2GG", "M2GG") for _, n in
                               model.case_control_deck.subcases[1].get_parameter(key)[0]}
    assert not [x for x in red.not_used if x.startswith("DMIG")]
    nm = normal_modes(red)
    st = build_structure(load_aircraft(None))
    bf = basic_forms(st)
    assert nm.n_rigid == 3        # surge, plunge, pitch of the symmetric half aircraft
    ne = bf.n_h - 2
    f_b, f_i = bf.f_hz[2:], nm.f_hz[3:3 + ne]
    rel = np.abs(f_i / f_b - 1).max()
    Pa = bf.phi_gh[:, 2:]
    Pb = nm.phi_basic.reshape(6 * st.n_nodes, -1)[:, 3:3 + ne]
    mac = np.einsum("ij,ij->j", Pa, Pb) ** 2 / (np.einsum("ij,ij->j", Pa, Pa)
                                                * np.einsum("ij,ij->j", Pb, Pb))
    print(f"round trip: frequencies {rel:.2e} relative, min MAC {mac.min():.12f}")
    assert rel <= 1e-8 and mac.min() >= 0.999999
    # the rigid subspace: plunge and pitch of the builder lie in the deck's
    Rr = nm.phi_basic.reshape(6 * st.n_nodes, -1)[:, :3]
    Q, _ = np.linalg.qr(Rr)
    for j in range(2):
        r = bf.phi_gh[:, j]
        assert np.linalg.norm(r - Q @ (Q.T @ r)) < 1e-9 * np.linalg.norm(r)
    # the CBARs are the stick model: without the DMIG correction, close
    plain = read_deck(export_aircraft(None, tmp_path / "plain", correction=False))
    f0 = normal_modes(plain, 3).f_hz[3:]
    assert np.abs(f0 / f_b[:3] - 1).max() < 0.05


def _write(m, p):
    m.write_bdf(str(p), size=16)
    return p


def test_unsupported_cards_one_error(tmp_path):
    m = _beam(4)
    m.add_grid(90, [0.0, 1.0, 0.0])
    m.add_grid(91, [1.0, 1.0, 0.0])
    m.add_grid(92, [1.0, 2.0, 0.0])
    m.add_pshell(9, 1, 0.01)
    m.add_ctria3(77, 9, [90, 91, 92])
    m.add_ctria3(78, 9, [90, 92, 91])
    m.add_mpc(5, [1, 2], [1, 1], [1.0, -1.0])
    with pytest.raises(NastranInputError) as exc:
        read_deck(_write(m, tmp_path / "u.bdf"))
    msg = str(exc.value)
    assert "CTRIA3" in msg and "77, 78" in msg and "PSHELL" in msg and "MPC" in msg
    assert isinstance(exc.value, InputError)


def test_missing_include(tmp_path):
    p = tmp_path / "inc.bdf"
    p.write_text("SOL 103\nCEND\nBEGIN BULK\nINCLUDE 'nothere.bdf'\nENDDATA\n")
    with pytest.raises(NastranInputError, match=r"INCLUDE 'nothere.bdf' \(inc.bdf line 4\)"):
        read_deck(p)
    assert not (Path.cwd() / "pyNastran_crash.bdf").exists()


def test_include_is_followed(tmp_path):
    _write(_beam(20), tmp_path / "part.bdf")
    body = (tmp_path / "part.bdf").read_text()
    (tmp_path / "part.bdf").write_text(body.replace("ENDDATA", ""))
    p = tmp_path / "main.bdf"
    p.write_text("SOL 103\nCEND\nSPC = 1\nBEGIN BULK\nINCLUDE 'part.bdf'\nENDDATA\n")
    nm = normal_modes(read_deck(p), 2)
    assert abs(nm.f_hz[0] / _eb(BETA_CANT[0], I1) - 1) < 1e-5


def test_unconnected_grid_singular_and_massless(tmp_path):
    m = _beam(4)
    m.add_grid(99, [5.0, 5.0, 5.0])
    with pytest.raises(NastranInputError, match="GRID 99: not connected"):
        read_deck(_write(m, tmp_path / "a.bdf"))
    m = _beam(4)
    m.add_grid(99, [L + 1.0, 0.0, 0.0])
    m.add_prod(2, 1, A)
    m.add_crod(50, 2, [5, 99])
    m.add_conm2(51, 99, 1.0)
    with pytest.raises(NastranInputError, match="GRID 99 component 2: carries mass but no "
                                                 "stiffness"):
        read_deck(_write(m, tmp_path / "b.bdf"))
    m = _beam(4)
    m.materials[1].rho = 0.0
    with pytest.raises(NastranInputError, match="no mass"):
        read_deck(_write(m, tmp_path / "c.bdf"))


def test_not_used_cards_and_cli(tmp_path):
    m = _beam(20)
    m.add_eigrl(1, nd=3)
    m.add_aero(100.0, 1.0, 1.225)
    m.add_set1(3, [1, 2, 3])
    m.add_param("POST", [-1])
    p = _write(m, tmp_path / "cli.bdf")
    r = subprocess.run([sys.executable, "-m", "epw_mmae.nastran", str(p), "--json", "--out",
                        str(tmp_path / "m.npz"), "--units", "SI"], capture_output=True,
                       text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    rows = json.loads(r.stdout)
    assert len(rows) == 3 and [x["f_hz"] for x in rows] == sorted(x["f_hz"] for x in rows)
    assert rows[0]["max_grid"] == 21 and rows[0]["rigid"] is False
    assert set(rows[0]) >= {"f_hz", "rigid", "generalized_mass", "max_grid", "max_component"}
    assert r.stderr.count("read, not used: ") == 1 and "AERO" in r.stderr
    assert "PARAM POST" in r.stderr and "COUPMASS" not in r.stderr
    h = subprocess.run([sys.executable, "-m", "harness", "modes", "--nastran", str(p),
                        "--json"], capture_output=True, text=True, cwd=ROOT)
    assert h.returncode == 0, h.stderr
    assert json.loads(h.stdout) == rows
    d = read_modal_file(tmp_path / "m.npz")
    assert str(d["units"]) == "SI" and d["phi"].shape == (21, 6, 3)
    bad = subprocess.run([sys.executable, "-m", "harness", "modes", "--nastran",
                          str(tmp_path / "none.bdf"), "--json"], capture_output=True,
                         text=True, cwd=ROOT)
    assert bad.returncode == 2 and "no such file" in bad.stderr


def test_modal_file_validation(tmp_path):
    red, nm = _modes(_beam(10, spc=""), tmp_path, n_modes=2)
    p = write_modal_file(tmp_path / "ok.npz", red, nm, units="SI")
    d = read_modal_file(p)
    assert d["rigid"].sum() == 6 and np.all(d["f_hz"][:6] == 0)
    z = dict(d)
    z["f_hz"] = z["f_hz"][::-1].copy()
    z["units"] = np.array("furlongs")
    np.savez(tmp_path / "bad.npz", **z)
    with pytest.raises(ModalFileError) as exc:
        read_modal_file(tmp_path / "bad.npz")
    assert "units" in str(exc.value) and "f_hz" in str(exc.value)


def test_sparse_solver_matches_dense(tmp_path, monkeypatch):
    from epw_mmae.nastran import eigen

    m = _beam(30, spc="")
    m.add_conm2(500, 31, 3.0, X=[0.1, 0.2, 0.0], I=[0.1, 0.0, 0.2, 0.0, 0.0, 0.3])
    red, dense = _modes(m, tmp_path, n_modes=10)
    monkeypatch.setattr(eigen, "DENSE_MAX", 10)
    sparse = eigen.normal_modes(red, 10)
    assert sparse.n_rigid == dense.n_rigid == 6
    assert np.allclose(sparse.f_hz, dense.f_hz, rtol=1e-10, atol=0)
    a, b = dense.phi_f[:, 6:], sparse.phi_f[:, 6:]
    mac = np.einsum("ij,ij->j", a, b) ** 2 / (np.einsum("ij,ij->j", a, a)
                                              * np.einsum("ij,ij->j", b, b))
    assert mac.min() > 1 - 1e-10


def test_export_command(tmp_path):
    r = subprocess.run([sys.executable, "-m", "harness", "export-nastran", "--out",
                        str(tmp_path / "x")], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    deck = Path(json.loads(r.stdout)["deck"])
    assert deck.is_file()
    rows = json.loads(subprocess.run(
        [sys.executable, "-m", "harness", "modes", "--nastran", str(deck), "--json"],
        capture_output=True, text=True, cwd=ROOT, check=True).stdout)
    assert [x["rigid"] for x in rows[:4]] == [True, True, True, False]


def test_soft_springs_to_ground_and_inert_spcs_decide_the_rigid_modes(tmp_path):
    """A spring to ground holds every rigid motion that moves it, however
    soft against the stiffest element (a rigid motion is decided by the
    geometry, not by K / max K); an SPC on a DOF nothing reaches holds
    nothing."""
    m = _beam(20, spc="")
    for eid, g in ((900, 1), (903, 21)):                            # soft, to ground, in y
        m.add_celas2(eid, 1.0e-10 * E * A / L, [g, 0], c1=2, c2=0)
    m.add_grid(99, [L / 2, 0.0, 0.0])                               # an unsprung grid at 11
    m.add_conm2(901, 99, 5.0)
    m.add_celas2(902, 1.0e3, [11, 99], c1=3, c2=3)                  # z only, to grid 11
    m.add_spc1(1, "12456", [99])                                    # the rest of 99 held
    red, nm = _modes(m, tmp_path, n_modes=2)
    # free: the six minus those moving grids 1 and 21 in y (y, rz): x, z, rx, ry (grid 99
    # follows grid 11 in z); grid 99's SPCs restrain nothing
    assert red.grounded and red.ground_restraint.shape[0] == 2
    assert sorted(int(d) for d in red.inert_spc_dofs) == [6 * 21 + c for c in (0, 1, 3, 4, 5)]
    assert nm.n_rigid == 4
    K, phi = red.K, nm.phi_f
    assert np.abs(K @ phi[:, :4]).max() < 1e-8 * abs(K).max()


def test_ground_export_round_trip(tmp_path):
    """The beam builder's ground case as a deck (gear springs to ground, the
    unsprung grids held but in y) reads back with one rigid mode, the surge
    the vertical gear does not restrain, and the builder's ground forms."""
    from epw_mmae import build_structural_model, example_aircraft
    from epw_mmae.nastran.export import export_aircraft

    deck = export_aircraft(out_dir=tmp_path / "g", case="ground")
    deck = Path(deck["deck"] if isinstance(deck, dict) else deck)
    fb = np.asarray(build_structural_model(example_aircraft(), "ground").forms.f_hz)
    nm = normal_modes(read_deck(deck), len(fb))
    assert nm.n_rigid == 1
    el = nm.f_hz[1:1 + len(fb)]
    print(f"ground round trip: {len(fb)} forms, max rel. frequency error "
          f"{np.max(np.abs(el / fb - 1)):.2e}")
    assert np.max(np.abs(el / fb - 1)) < 1e-7


def test_dmig_pieces_an_elements_matrix_whole_a_sum_by_grid_pair(tmp_path):
    """A DMIG whose grids all couple (an element's matrix) is one mass piece,
    taken by a free body only when wholly on its grids, as an element; a DMIG
    summed over a chain (grid 1 does not couple grid 3) or with uncoupled grids
    is split by grid pair, as before (decks written by the old export read the
    same)."""
    from epw_mmae.structure.model import MassPieces
    from pyNastran.bdf.case_control_deck import CaseControlDeck

    m = _beam(3)
    m.executive_control_lines = ["SOL 103", "CEND"]

    def dmig(name, entries):   # (grid_j, c_j, grid_i, c_i, value), lower triangle
        m.add_dmig(name, 6, 1, 1, 0, None, [(g, c) for g, c, *_ in entries],
                   [(g, c) for _, _, g, c, _ in entries], [v for *_, v in entries])

    dmig("MEL", [(2, 2, 2, 2, 1.0), (2, 2, 3, 2, 0.25), (3, 2, 3, 2, 2.0)])
    dmig("MSUM", [(1, 2, 1, 2, 4.0), (1, 2, 2, 2, 0.5), (2, 2, 2, 2, 8.0), (2, 2, 3, 2, 0.125),
                  (3, 2, 3, 2, 16.0)])
    dmig("MLUMP", [(3, 2, 3, 2, 32.0), (4, 2, 4, 2, 64.0)])
    m.case_control_deck = CaseControlDeck(["SPC = 1", "M2GG = MEL, MSUM,", "  MLUMP",
                                           "BEGIN BULK"])
    red = read_deck(_write(m, tmp_path / "dmig.bdf"))
    r, c, v, piece = red.mass_pieces
    labels = red.stiff_pieces[4]
    dm = sorted(lab for lab in labels if lab.startswith("DMIG"))
    assert dm == ["DMIG MEL", "DMIG MLUMP 3 3", "DMIG MLUMP 4 4", "DMIG MSUM 1 1",
                  "DMIG MSUM 1 2", "DMIG MSUM 2 2", "DMIG MSUM 2 3", "DMIG MSUM 3 3"]
    sel = piece == labels.index("DMIG MEL")
    assert set((r[sel] // 6).tolist()) == {1, 2}          # grids 2 and 3 (indices 1, 2)
    # the free body on grids 3, 4: CBAR 3, MSUM's (3, 3), MLUMP whole, nothing of MEL
    pieces = MassPieces(6 * 4, r, c, v, piece)
    fb = pieces.matrix([2, 3]).toarray()
    s_ = piece == labels.index("CBAR 3")
    want = np.zeros((24, 24))
    np.add.at(want, (r[s_], c[s_]), v[s_])
    want[6 * 2 + 1, 6 * 2 + 1] += 16.0 + 32.0
    want[6 * 3 + 1, 6 * 3 + 1] += 64.0
    assert np.allclose(fb, want, rtol=1e-15, atol=0.0)
    # with grid 2 in the free body, MEL is in it whole
    fb2 = pieces.matrix([1, 2, 3]).toarray()
    assert fb2[6 * 1 + 1, 6 * 2 + 1] == pytest.approx(_beam_mass_12(red, labels, 1, 2)
                                                      + 0.25 + 0.125, rel=1e-14)
    assert fb2[6 * 1 + 1, 6 * 1 + 1] == pytest.approx(
        _beam_mass_12(red, labels, 1, 1) + 1.0 + 8.0, rel=1e-14)


def _beam_mass_12(red, labels, i, j, cbars=(2, 3)):
    """CBARs ``cbars``' (T2 of grid index i, T2 of index j) mass entry."""
    r, c, v, piece = red.mass_pieces
    cb = np.isin(piece, [labels.index(f"CBAR {k}") for k in cbars])
    s_ = cb & (r == 6 * i + 1) & (c == 6 * j + 1)
    return v[s_].sum()


def test_eigrl_nd_counts_every_root_and_v1_v2(tmp_path):
    m = _beam(20, spc="")
    m.add_eigrl(1, nd=9)
    _, nm = _modes(m, tmp_path, "nd.bdf")
    assert len(nm.f_hz) == 9 and nm.n_rigid == 6
    m = _beam(30)
    m.add_eigrl(1, v1=0.0, v2=100.0)
    _, nm = _modes(m, tmp_path, "v.bdf")
    f = nm.f_hz
    assert f.max() <= 100.0 and len(f) == 4    # 10.07, 15.93, 63.13, 99.82 Hz


def test_pbeam_shear_flexibility_tip_deflection(tmp_path):
    """A PBEAM's K1: the tip deflection under an end load is Timoshenko's,
    P L^3 / (3 E I1) + P L / (K1 A G), exactly (the element is exact for it)."""
    n, k1 = 5, 0.6
    m = BDF(debug=None)
    for i in range(n + 1):
        m.add_grid(i + 1, [L * i / n, 0.0, 0.0])
    m.add_mat1(1, E, G_MOD, None, RHO)
    m.add_pbeam(1, 1, [0.0], ["C"], [A], [I1], [I2], [0.0], [J], k1=k1, k2=1.0)
    for i in range(n):
        m.add_cbeam(i + 1, 1, [i + 1, i + 2], [0.0, 1.0, 0.0], None)
    m.add_spc1(1, "123456", [1])
    red, _ = _modes(m, tmp_path, n_modes=1)
    import scipy.sparse.linalg as spla

    F = np.zeros(red.K.shape[0])
    tip_y = int(np.nonzero(red.f_dofs == 6 * n + 1)[0][0])
    F[tip_y] = 1.0
    u = spla.spsolve(red.K.tocsc(), F)
    want = L ** 3 / (3 * E * I1) + L / (k1 * A * G_MOD)
    assert abs(u[tip_y] / want - 1) < 1e-12


def test_cord1r_conm1_pbarl(tmp_path):
    # CORD1R on three grids: the frame of the CORD2R through the same points
    m = _beam(10)
    m.add_grid(201, [1.0, 2.0, 3.0])
    m.add_grid(202, [1.0, 2.5, 4.0])
    m.add_grid(203, [2.0, 3.0, 3.0])
    m.add_cord1r(8, 201, 202, 203)
    m.add_cord2r(9, [1.0, 2.0, 3.0], [1.0, 2.5, 4.0], [2.0, 3.0, 3.0])
    m.add_grid(204, [0.5, 0.5, 0.5], cd=8)
    m.add_grid(205, [0.5, 0.5, 0.5], cd=9)
    for g in (201, 202, 203, 204, 205):
        m.add_rbe2(300 + g, 11, "123456", [g])
    red, _ = _modes(m, tmp_path, "c1.bdf", 2)
    i4, i5 = (int(np.searchsorted(red.grid_ids, g)) for g in (204, 205))
    assert np.allclose(red.cd_frames[i4], red.cd_frames[i5], atol=1e-14)
    # CONM1: the 6x6 matrix as given (here a CONM2's, in basic)
    a, b = _beam(10), _beam(10)
    a.add_conm2(500, 11, 2.0, X=[0.1, 0.0, 0.2], I=[0.3, 0.0, 0.4, 0.0, 0.0, 0.5])
    ra, na = _modes(a, tmp_path, "a.bdf", 4)
    Mb = _mass_block(ra, 11) - _mass_block(_modes(_beam(10), tmp_path, "0.bdf", 1)[0], 11)
    b.add_conm1(500, 11, Mb)
    _, nb = _modes(b, tmp_path, "b.bdf", 4)
    assert np.allclose(na.f_hz, nb.f_hz, rtol=1e-12, atol=0)
    # PBARL ROD: the PBAR of a solid circle
    r = 0.02
    c = _beam(10)
    c.properties.pop(1)
    c.add_pbarl(1, 1, "ROD", [r])
    d = _beam(10)
    d.properties.pop(1)
    d.add_pbar(1, 1, np.pi * r * r, np.pi * r ** 4 / 4, np.pi * r ** 4 / 4, 0.0,
               np.pi * r ** 4 / 2)
    _, nc = _modes(c, tmp_path, "c.bdf", 4)
    _, nd = _modes(d, tmp_path, "d.bdf", 4)
    assert np.allclose(nc.f_hz, nd.f_hz, rtol=1e-12, atol=0)


def test_round_trip_through_an_aircraft_file(tmp_path):
    """Phase B: export-nastran -> deck -> ``harness modes --nastran --out`` ->
    an aircraft file whose [airframe] names the modal file -> the built-in
    coupled model.

    The structural dynamics are the same: the state matrix A to 1e-8 of its
    norm (measured 3.5e-9: its stiffness part goes with f^2, and the deck's
    frequencies are the builder's to 2e-9; not the deck's printing, which
    written in double-precision fields agrees no better), the input matrix B and the
    whole output matrix C to 1e-8, the coupled frequencies to 1e-8, the tones'
    names exactly.  The loads too: every section's load operators (wing root,
    each engine's wing section and pylon root) and its 1 g loads, at rest
    (``static_1g``) and trimmed in level flight, to 1e-8 of their norms.  The
    export writes each element's DMIG correction (taper, mass offset, rotary
    inertia that a mean-section CBAR cannot hold) as a DMIG of its own, which
    the importer keeps as one piece, so a wing section's free body takes the
    correction of each element wholly on its grids, as the beam builder cuts
    (docs/user/nastran.md).
    """
    from epw_mmae.aircraft import example_aircraft, example_path, load_aircraft
    from epw_mmae.statespace import build_model
    from epw_mmae.structure.beam_modal import airframe_table, table_toml
    from epw_mmae.trim import trim_level_flight

    x = subprocess.run([sys.executable, "-m", "harness", "export-nastran", "--out",
                        str(tmp_path)], capture_output=True, text=True, cwd=ROOT)
    assert x.returncode == 0, x.stderr
    deck = json.loads(x.stdout)["deck"]
    r = subprocess.run([sys.executable, "-m", "harness", "modes", "--nastran", deck, "--units",
                        "SI", "--modes", "30", "--out", str(tmp_path / "airframe.npz"),
                        "--json"], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    d = read_modal_file(tmp_path / "airframe.npz")
    assert str(d["format"]) == "epw-modal/2" and int(d["rigid"].sum()) == 3
    ac = example_aircraft()
    (tmp_path / "ac.toml").write_text(example_path().read_text(encoding="utf-8") + "\n"
                                      + table_toml(airframe_table(ac, "airframe.npz")),
                                      encoding="utf-8")
    twin = load_aircraft(tmp_path / "ac.toml")
    m1, m2 = build_model(ac, V=150.0, rho=0.6), build_model(twin, V=150.0, rho=0.6)
    s1, s2 = m1.system(), m2.system()
    assert s1.output_names == s2.output_names and s1.state_names == s2.state_names

    def rel(a, b):
        return float(np.linalg.norm(a - b) / np.linalg.norm(a))

    motion = [i for i, n in enumerate(s1.output_names)
              if n.rsplit(".", 1)[-1] not in ("F_x", "F_y", "F_z", "M_x", "M_y", "M_z")]
    assert 30 <= len(motion) < len(s1.output_names)
    errs = {"A": rel(s1.A, s2.A), "B": rel(s1.B, s2.B),
            "C (motion)": rel(s1.C[motion], s2.C[motion]), "C": rel(s1.C, s2.C)}
    # every output row of C, the section loads' with their aerodynamic part (before
    # the per-element DMIG: 38 % in outer.wing_section.M_z)
    errs["C (worst row)"] = max(rel(s1.C[i], s2.C[i]) for i in range(len(s1.output_names))
                                if np.any(s1.C[i]))
    print("round trip through [airframe]:", errs)
    assert max(errs.values()) < 1e-8, errs
    f1 = np.array([m.f_hz for m in m1.structural.modes(f_max_hz=None)])
    f2 = np.array([m.f_hz for m in m2.structural.modes(f_max_hz=None)])
    assert f1.shape == f2.shape
    assert np.all(f1[:2] == 0.0) and np.all(f2[:2] == 0.0)
    assert np.max(np.abs(f1[2:] - f2[2:]) / f1[2:]) < 1e-8
    # the whole mass (with the DMIG correction) is the builder's
    assert abs(m1.structural.forms.mass - m2.structural.forms.mass) < 1e-9 * m1.structural.forms.mass
    # the tones' names: the deck's stiffness by card, cut into the beam blocks
    assert [(m.label, m.engine) for m in m1.structural.modes()] == \
        [(m.label, m.engine) for m in m2.structural.modes()]
    # the sections' loads: each element's DMIG correction goes with the element,
    # so every free body's mass is the builder's (a wing section's cut element
    # stays wholly inboard; a pylon's cut is its massless rigid link)
    l1, l2 = m1.structural.loads, m2.structural.loads
    names = ["wing_root"] + [f"{e}.{s}" for e in ac.engine_names
                             for s in ("wing_section", "pylon_root")]
    assert sorted(l1.names) == sorted(l2.names) == sorted(names)
    g1, g2 = m1.structural.static_1g(), m2.structural.static_1g()
    t1, t2 = trim_level_flight(m1), trim_level_flight(m2)
    loads = {}
    for n in names:
        worst_row = max(rel(l1.L_qdd[n][i], l2.L_qdd[n][i]) for i in range(6)
                        if np.any(l1.L_qdd[n][i]))
        loads[n] = {"L_qdd": rel(l1.L_qdd[n], l2.L_qdd[n]), "worst row": worst_row,
                    "L_ext": rel(l1.L_ext[n], l2.L_ext[n]), "1 g": rel(g1[n], g2[n])}
        # the grids as the deck prints them (14 digits in the large field)
        assert np.abs(l1.frames[n] - l2.frames[n]).max() < 1e-10, n
    keys = sorted(t1.loads)
    assert keys == sorted(t2.loads) and len(keys) == 6 * len(names)
    trim = rel(np.array([t1.loads[k] for k in keys]), np.array([t2.loads[k] for k in keys]))
    print("round trip, section loads:", loads, "trimmed 1 g loads:", trim)
    for n, e in loads.items():
        # every row too (before the per-element DMIG: 1.5 % in wing_root's F_x)
        assert e["L_qdd"] < 1e-8 and e["worst row"] < 1e-8, (n, e)
        assert e["L_ext"] < 1e-8 and e["1 g"] < 1e-8, (n, e)
    assert trim < 1e-8
