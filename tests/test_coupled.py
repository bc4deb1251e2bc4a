"""Coupled engine–pylon–wing model: invariants, closed forms, the example's
tones, section loads."""

import dataclasses
import itertools
import json
import math

import numpy as np
import pytest
import scipy.linalg as la
from epw_mmae import build_structural_model, example_aircraft
from epw_mmae.aircraft import Mount, Table
from epw_mmae.coupled import first_order, matrices
from epw_mmae.engines import gyroscopic_matrix


@pytest.fixture(scope="module")
def ac():
    return example_aircraft()


@pytest.fixture(scope="module")
def model(ac):
    return build_structural_model(ac, "flight")


def test_coupled_matrices_invariants(model):
    cm = model.coupled
    inp = model.inputs("fig1")
    M, D, K, G = matrices(cm, inp)
    assert np.array_equal(M, M.T)
    assert np.linalg.eigvalsh(M).min() > 0
    assert np.array_equal(K, K.T)
    ev = la.eigh(K, M, eigvals_only=True)
    assert ev.min() > -1e-6 * ev.max()              # PSD: the rigid modes at zero
    assert np.abs(G + G.T).max() == 0.0              # skew-symmetric
    assert np.abs(G).max() > 0
    Dd = D - G
    assert np.abs(Dd - Dd.T).max() <= 1e-12 * np.abs(Dd).max()
    # G is linear in H_p, and zero without it
    half = {k: dataclasses.replace(v, H_p=0.5 * v.H_p) for k, v in inp.items()}
    zero = {k: dataclasses.replace(v, H_p=0.0) for k, v in inp.items()}
    np.testing.assert_allclose(matrices(cm, half)[3], 0.5 * G, atol=1e-12 * np.abs(G).max())
    assert np.abs(matrices(cm, zero)[3]).max() == 0.0


def test_mount_changes_only_the_bond_blocks(model):
    cm = model.coupled
    M0, _D0, K0, _ = matrices(cm, model.inputs("original"))
    M1, _D1, K1, _ = matrices(cm, model.inputs("fig2"))
    assert np.array_equal(M0, M1)
    dK = K1 - K0
    mask = np.zeros_like(dK, bool)
    for sl in cm.idx_d.values():
        mask[sl, sl] = True
    assert np.abs(dK[~mask]).max() == 0.0
    # fig2 releases bond 5 of every engine
    for name, sl in cm.idx_d.items():
        k5 = sl.start + 4
        e = model.aircraft.engine(name)
        assert dK[k5, k5] == pytest.approx(model.aircraft.schemes["fig2"].b - e.mount.b_d[4])


def test_rigid_rotor_whirl_frequencies_closed_form():
    """I θ̈ + H ψ̇ + K θ = 0, I ψ̈ − H θ̇ + K ψ = 0 (physics-data §2)."""
    I, K, H = 1.6e4, 1.6e4 * (2 * np.pi * 2.5) ** 2, 1.0e5
    # absolute rotations (θ1, θ3) -> engine-axis vector (θ1, θ2, θ3)
    F_a = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])
    G = gyroscopic_matrix(F_a, H)
    assert np.allclose(G, -G.T)
    lam = la.eigvals(first_order(I * np.eye(2), G, K * np.eye(2)))
    w = np.sort(lam.imag[lam.imag > 0])
    w0, s = math.sqrt(K / I), H / (2 * I)
    np.testing.assert_allclose(w, [math.sqrt(w0**2 + s**2) - s, math.sqrt(w0**2 + s**2) + s],
                               rtol=1e-10)
    assert w[0] * w[1] == pytest.approx(w0**2, rel=1e-10)
    # unequal springs: (K_θ − Iω²)(K_ψ − Iω²) = H²ω²
    Kt, Kp = K, 2.0 * K
    lam = la.eigvals(first_order(I * np.eye(2), G, np.diag([Kt, Kp])))
    for om in lam.imag[lam.imag > 0]:
        assert (Kt - I * om**2) * (Kp - I * om**2) == pytest.approx(H**2 * om**2, rel=1e-8)


@pytest.mark.parametrize("big", [1e3, 1e6])
def test_engine_whirl_in_the_full_model(ac, big):
    """The outer engine on a rigid-ish airframe (stiffnesses x1e3, and x1e6,
    which a rigid-mode count from the spectrum once refused depending on the
    CPU), CM at O_d, soft isotropic yaw/pitch bonds: its two tones follow
    the whirl formula."""

    def stiff(t: Table):
        return Table(t.s, tuple(v * big for v in t.values))

    w = dataclasses.replace(ac.wing, EI_vertical=stiff(ac.wing.EI_vertical),
                            EI_inplane=stiff(ac.wing.EI_inplane), GJ=stiff(ac.wing.GJ))
    I, f0, H = 1.6e4, 2.5, 1.0e5
    Kr = I * (2 * np.pi * f0) ** 2
    engines = []
    for e in ac.engines:
        py = dataclasses.replace(e.pylon, EI_vertical=e.pylon.EI_vertical * big,
                                 EI_lateral=e.pylon.EI_lateral * big, GJ=e.pylon.GJ * big)
        b = list(e.mount.b_d)
        b[3] = b[5] = Kr
        engines.append(dataclasses.replace(e, pylon=py, l_x1=0.0, l_x2=0.0,
                                           inertia=(I, 4.0e3, I), H_p=H,
                                           mount=Mount(tuple(b), (0.0,) * 6)))
    f = dataclasses.replace(ac.fuselage, EI_vertical=stiff(ac.fuselage.EI_vertical))
    stiff_ac = dataclasses.replace(ac, wing=w, fuselage=f, engines=tuple(engines), modal_damping=0.0)
    m = build_structural_model(stiff_ac)
    modes = m.modes(f_max_hz=5.0)
    eng = sorted(md.f_hz for md in modes if md.engine == "outer")
    w0, s = 2 * np.pi * f0, H / (2 * I)
    expected = np.array([math.sqrt(w0**2 + s**2) - s, math.sqrt(w0**2 + s**2) + s]) / (2 * np.pi)
    assert len(eng) == 2
    np.testing.assert_allclose(eng, expected, rtol=0.01)


def test_energy_conserved_without_damping(ac):
    """All damping zero, rotors running: E = ½ q̇ᵀMq̇ + ½ qᵀKq stays constant
    over a long free response (the gyroscopic terms do no work)."""
    ac0 = dataclasses.replace(ac, modal_damping=0.0)
    m = build_structural_model(ac0, n_modes=12)
    inp = {k: dataclasses.replace(v, d_d=(0.0,) * 6, b_d=tuple(v.b_d[:3]) + (2e6, 2e6, 2e6))
           for k, v in m.inputs().items()}
    M, D, K, G = matrices(m.coupled, inp)
    assert np.abs(D - G).max() == 0.0
    A = first_order(M, D, K)
    n = M.shape[0]
    rng = np.random.default_rng(3)
    x = rng.normal(size=2 * n) * 1e-3
    x[:2] = 0.0                                      # no rigid-body drift
    x[n:n + 2] = 0.0

    def energy(x):
        q, v = x[:n], x[n:]
        return 0.5 * v @ M @ v + 0.5 * q @ K @ q

    E0 = energy(x)
    Phi = la.expm(A * 0.01)
    Es = []
    for _ in range(3000):                            # 30 s, many periods of every tone
        x = Phi @ x
        Es.append(energy(x))
    assert max(abs(e - E0) for e in Es) < 1e-8 * E0
    # with the bond dampers back, energy decays
    inp_d = {k: dataclasses.replace(v, d_d=(1e5,) * 6) for k, v in inp.items()}
    Md, Dd, Kd, _ = matrices(m.coupled, inp_d)
    Phi_d = la.expm(first_order(Md, Dd, Kd) * 0.01)
    y = x.copy()
    for _ in range(300):
        y = Phi_d @ y
    assert energy(y) < 0.9 * energy(x)


def test_engine_tones_converge_with_modes(ac):
    """Rayleigh–Ritz: each undamped coupled frequency is non-increasing as
    base modes are added, and the engine and torsion tones settle."""
    ac0 = dataclasses.replace(ac, modal_damping=0.0)
    freqs = []
    for n_modes in (10, 20, 30, 45, 60):
        m = build_structural_model(ac0, n_modes=n_modes)
        inp = {k: dataclasses.replace(v, d_d=(0.0,) * 6, H_p=0.0) for k, v in m.inputs().items()}
        M, _, K, _ = matrices(m.coupled, inp)
        w2 = la.eigh(K, M, eigvals_only=True)
        freqs.append(np.sqrt(np.clip(w2[2:14], 0, None)) / (2 * np.pi))
    F = np.array(freqs)
    assert np.all(np.diff(F, axis=0) <= 1e-9 * F[1:])
    # the tones of the paper's band (SK1 .. SIFL) move by less than 0.5 %
    # from 45 to 60 modes
    rel = np.abs(F[-1] - F[-2]) / F[-1]
    assert rel.max() < 5e-3, rel


def test_example_tone_order(model):
    """Figure 5 of the paper: SK1 < SDV < SB < SK2 < SG11 < SIFL within
    1..10 Hz, wing first bending below the torsion band."""
    modes = model.modes(f_max_hz=12.0)
    f = {m.label: m.f_hz for m in modes}
    order = ["SK1", "SDV", "SB", "SK2", "SG11", "SIFL"]
    seq = [f[k] for k in order]
    assert all(a < b for a, b in itertools.pairwise(seq)), f
    assert all(1.0 < x < 10.0 for x in seq)
    assert f["SI1"] < f["SK1"]
    # labels are unique
    labels = [m.label for m in modes]
    assert len(labels) == len(set(labels))


def test_modes_cli_json(capsys):
    from harness.__main__ import main
    assert main(["modes", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    schemes = {r["scheme"] for r in rows}
    assert schemes == {"original", "fig1", "fig2", "fig2t"}
    for r in rows:
        assert {"label", "f_hz", "zeta"} <= set(r)
    orig = {r["label"]: r["f_hz"] for r in rows if r["scheme"] == "original"}
    assert orig["SK1"] < orig["SDV"] < orig["SB"] < orig["SK2"] < orig["SG11"] < orig["SIFL"]


def test_tracking_keeps_names_through_a_sweep(model):
    """Softening bond 4 step by step from the original to the fig1 value:
    every step has unique names, and the tracked set stays the same."""
    ref = model.modes(f_max_hz=12.0)
    names0 = {m.label for m in ref}
    for b4 in np.geomspace(5e8, 1e7, 8):
        inp = model.inputs("fig1", b=b4)
        new = model.modes(inp, f_max_hz=None, reference=ref)
        labels = [m.label for m in new]
        assert len(labels) == len(set(labels))
        assert names0 <= set(labels)
        ref = [m for m in new if m.label in names0]


def test_static_1g_wing_root_moment_equals_weight_outboard(model, ac):
    """M_x at the wing root under gravity equals minus the moment of the
    weight of everything outboard about the section's x axis, computed here
    from the aircraft file by direct integration."""
    loads = model.static_1g()
    sec = model.structure.sections["wing_root"]
    xs, ys, _zs = sec.frame
    r_s = model.structure.coords[sec.node]
    g = ac.gravity
    w = ac.wing
    e1 = w.axis_direction()
    e2 = np.array([0.0, 1.0, 0.0]) - e1[1] * e1
    e2 /= np.linalg.norm(e2)
    e3 = np.cross(e1, e2)
    axis_len = w.semi_span / e1[2]
    eta0 = w.side_of_body / w.semi_span
    eta = np.linspace(eta0, 1.0, 20001)
    m = w.mass_per_length(eta) + ac.fuel_fraction * w.fuel_mass_per_length(eta)
    pts = w.axis_point(eta) - w.mass_offset(eta)[:, None] * e3   # mass axis, forward of the EA
    dm = m * axis_len
    moment = np.zeros(3)
    weight = 0.0
    for k in range(3):
        f_ = np.cross(pts - r_s, np.array([0.0, -g, 0.0]))[:, k] * dm
        moment[k] = np.trapezoid(f_, eta)
    weight += np.trapezoid(dm, eta) * g
    for e in ac.engines:
        moment += np.cross(e.cm - r_s, [0.0, -g * e.mass, 0.0])
        a, b = np.asarray(e.pylon.root), np.asarray(e.attach)
        mp = e.pylon.mass_per_length * np.linalg.norm(b - a)
        moment += np.cross(0.5 * (a + b) - r_s, [0.0, -g * mp, 0.0])
        weight += g * (e.mass + mp)
    L = loads["wing_root"]
    # the section load balances the weight: F_y = +W (section frame y up), M = -moment
    assert L[1] == pytest.approx(weight * ys[1], rel=1e-6)
    assert L[3] == pytest.approx(-(xs @ moment), rel=1e-6)
    assert L[3] < 0  # the weight bends the wing down


def test_static_1g_pylon_root(model, ac):
    loads = model.static_1g()
    for e in ac.engines:
        sec = model.structure.sections[f"{e.name}.pylon_root"]
        r_s = model.structure.coords[sec.node]
        a, b = np.asarray(e.pylon.root), np.asarray(e.attach)
        mp = e.pylon.mass_per_length * np.linalg.norm(b - a)
        g = ac.gravity
        moment = np.cross(e.cm - r_s, [0, -g * e.mass, 0]) + np.cross(0.5 * (a + b) - r_s,
                                                                      [0, -g * mp, 0])
        L = loads[f"{e.name}.pylon_root"]
        assert L[3] == pytest.approx(-(sec.frame[0] @ moment), rel=1e-9)
        assert np.linalg.norm(L[:3]) == pytest.approx(g * (e.mass + mp), rel=1e-9)


def test_dynamic_loads_balance_inertia(model):
    """Force summation: a uniform upward acceleration a of the free aircraft
    (the plunge mode) loads each section with the inertia of its free body."""
    cm = model.coupled
    qdd = np.zeros(cm.n)
    qdd[0] = 1.0                                     # plunge, 1 m/s^2
    static = model.static_1g()
    g = model.aircraft.gravity
    for name, L in model.loads.L_qdd.items():
        # accelerating up at 1 m/s^2 loads the free body like 1/g of its
        # weight (d'Alembert: the inertia force points down, as gravity does)
        np.testing.assert_allclose(L @ qdd, static[name] / g, rtol=1e-6,
                                   atol=1e-6 * np.abs(static[name]).max())
