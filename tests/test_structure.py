"""Base structure: beam elements against Euler–Bernoulli, matrix invariants,
rigid-body modes, mass properties, the aircraft file's validation."""

import dataclasses
import math
import re

import numpy as np
import pytest
import scipy.linalg as la
from epw_mmae import AircraftError, example_aircraft, load_aircraft
from epw_mmae.aircraft import example_path, with_overrides
from epw_mmae.structure.fe import BeamSection, beam_element
from epw_mmae.structure.model import build_structure
from epw_mmae.structure.modes import basic_forms, canonical_clusters, rigid_body_modes


# ---------------------------------------------------------------- beam element
def _cantilever(n_el, L, sec, up=(0.0, 1.0, 0.0), axis=(0.0, 0.0, 1.0)):
    """Assemble a straight cantilever along ``axis`` and return (K, M) with
    the root DOFs removed."""
    axis = np.asarray(axis, float)
    pts = [k * L / n_el * axis for k in range(n_el + 1)]
    N = 6 * (n_el + 1)
    K = np.zeros((N, N))
    M = np.zeros((N, N))
    for e in range(n_el):
        Ke, Me, _ = beam_element(pts[e], pts[e + 1], up, sec, sec)
        idx = np.r_[6 * e:6 * e + 12]
        K[np.ix_(idx, idx)] += sum(Ke.values())
        M[np.ix_(idx, idx)] += Me
    return K[6:, 6:], M[6:, 6:]


@pytest.mark.parametrize("axis", [(0.0, 0.0, 1.0), (0.6, 0.0, 0.8)])
def test_cantilever_frequencies_match_euler_bernoulli(axis):
    """First three bending frequencies in each plane, torsion and axial
    within 1 % of the closed forms (a skewed axis checks the transformation)."""
    L, m = 10.0, 50.0
    EI2, EI3, GJ, EA, J1 = 2.0e6, 8.0e6, 1.0e6, 1.0e9, 4.0
    sec = BeamSection(EA=EA, EI_2=EI2, EI_3=EI3, GJ=GJ, m=m, J1=J1)
    K, M = _cantilever(40, L, sec, axis=axis)
    f = np.sqrt(la.eigh(K, M, eigvals_only=True)) / (2 * np.pi)
    betaL = np.array([1.875104069, 4.694091133, 7.854757438])
    expected = []
    for EI in (EI2, EI3):
        expected += list(betaL**2 * np.sqrt(EI / (m * L**4)) / (2 * np.pi))
    expected += [(2 * k - 1) * np.pi / (2 * L) * np.sqrt(GJ / J1) / (2 * np.pi) for k in (1, 2)]
    expected.append(np.pi / (2 * L) * np.sqrt(EA / m) / (2 * np.pi))
    for fe_ in expected:
        nearest = f[np.argmin(np.abs(f - fe_))]
        assert abs(nearest - fe_) / fe_ < 0.01, (fe_, nearest)


def test_beam_element_rigid_body_and_symmetry():
    sec = BeamSection(EA=1e8, EI_2=1e6, EI_3=3e6, GJ=5e5, m=20.0, c2=0.1, c3=-0.2, J1=2.0)
    Ke, Me, _ = beam_element([0, 0, 0], [3.0, 1.0, 2.0], [0, 1, 0], sec, sec)
    K = sum(Ke.values())
    assert np.allclose(K, K.T, atol=1e-6 * np.abs(K).max())
    assert np.allclose(Me, Me.T, atol=1e-12 * np.abs(Me).max())
    assert np.linalg.eigvalsh(Me).min() > 0
    # the six rigid-body motions are strain-free
    from epw_mmae.structure.fe import rigid_transport
    pb = np.array([3.0, 1.0, 2.0])
    for k in range(6):
        u = np.zeros(6)
        u[k] = 1.0
        ue = np.concatenate([u, rigid_transport(np.zeros(3), pb) @ u])
        assert np.abs(K @ ue).max() < 1e-6 * np.abs(K).max()
    # the kinetic energy of a rigid translation is m L / 2 |v|^2
    L = np.linalg.norm(pb)
    v = np.concatenate([[1.0, 0, 0, 0, 0, 0]] * 2)
    assert v @ Me @ v == pytest.approx(sec.m * L, rel=1e-12)


# ---------------------------------------------------------------- base structure
@pytest.fixture(scope="module")
def example():
    return example_aircraft()


@pytest.fixture(scope="module", params=["flight", "ground"])
def structure(request, example):
    return build_structure(example, request.param)


def test_reduced_matrices_symmetric_and_definite(structure):
    K, M, C = structure.K, structure.M, structure.C
    for A in (K, M, C):
        assert np.array_equal(A, A.T)
    assert np.linalg.eigvalsh(M).min() > 0
    ev = la.eigh(K, M, eigvals_only=True)
    # positive semi-definite: only round-off below zero
    assert ev.min() > -1e-6 * ev.max()
    assert np.linalg.eigvalsh(C).min() > -1e-9 * max(1.0, np.abs(C).max())
    np.testing.assert_allclose(sum(structure.K_cat.values()), K, atol=1e-9 * np.abs(K).max())


def test_rigid_modes_are_exact_and_mass_properties(example):
    st = build_structure(example, "flight")
    bf = basic_forms(st)
    assert bf.kind[:2] == ("plunge", "pitch")
    for j in range(2):
        r = st.K @ bf.phi[:, j]
        assert np.abs(r).max() < 1e-6 * np.abs(st.K).max()
    # mass and centre of mass from the file, integrated independently of the FE model
    ac = example
    w, f = ac.wing, ac.fuselage
    axis_len = np.linalg.norm([math.tan(math.radians(w.sweep_deg)),
                               math.tan(math.radians(w.dihedral_deg)), 1.0])
    m_wing = w.mass_per_length.integral(0, 1) * w.semi_span * axis_len
    t = ac.tail
    t_len = np.linalg.norm([math.tan(math.radians(t.sweep_deg)), 0.0, 1.0])
    m_tail = t.mass_per_length.integral(0, 1) * t.semi_span * t_len
    m_fus = f.mass_per_length.integral(f.x_tail, f.x_nose)
    m_eng = sum(e.mass + e.pylon.mass_per_length
                * np.linalg.norm(np.subtract(e.attach, e.pylon.root)) for e in ac.engines)
    total = m_wing + m_tail + m_fus + m_eng + sum(p.mass for p in f.point_masses)
    assert bf.mass == pytest.approx(total, rel=1e-4)
    # plunge and pitch are mass-orthogonal (pitch about the centre of mass)
    assert abs(bf.phi[:, 0] @ st.M @ bf.phi[:, 1]) < 1e-9 * bf.M_hh[0, 0] * 10
    assert f.x_tail < bf.cg[0] < f.x_nose


def test_modal_matrices_diagonal(example):
    """M_hh and K_hh are diagonal by construction; the modes themselves must
    earn it: their mass products, computed here from the shapes, are
    diagonal to round-off and equal M_hh, and K_hh = omega^2 M_hh."""
    st = build_structure(example, "flight")
    bf = basic_forms(st)
    assert np.count_nonzero(bf.M_hh - np.diag(np.diag(bf.M_hh))) == 0
    P = bf.phi.T @ st.M @ bf.phi
    m = np.sqrt(np.outer(np.diag(P), np.diag(P)))
    off = (P - np.diag(np.diag(P))) / m
    assert np.abs(off).max() < 1e-11
    np.testing.assert_allclose(np.diag(P), np.diag(bf.M_hh), rtol=1e-12)
    el = [i for i, k in enumerate(bf.kind) if k == "elastic"]
    w = np.sqrt(np.diag(bf.K_hh)[el] / np.diag(bf.M_hh)[el])
    np.testing.assert_allclose(w, 2 * np.pi * bf.f_hz[el], rtol=1e-14)
    np.testing.assert_allclose(np.diag(bf.D_hh)[el],
                               2 * example.modal_damping * w * np.diag(bf.M_hh)[el], rtol=1e-12)


@pytest.mark.parametrize("case", ["flight", "ground"])
def test_basic_forms_are_natural_modes(example, case):
    """Each elastic mode solves K phi = omega^2 M phi (residual at round-off
    of |K| |phi|), is M-orthogonal to the rigid-body motions the support
    allows (built from the geometry, and in K's null space), and has the
    frequency of the plain generalized eigenproblem eigh(K, M) on the whole
    structure, whose eigenvalues are accurate (its eigenvectors are not)."""
    st = build_structure(example, case)
    bf = basic_forms(st)
    R, names = rigid_body_modes(st)
    assert names == (("surge", "plunge", "pitch0") if case == "flight" else ("surge",))
    assert np.abs(st.K @ R).max() <= 1e-12 * (np.abs(st.K) @ np.abs(R)).max()
    el = [i for i, k in enumerate(bf.kind) if k == "elastic"]
    phi = bf.phi[:, el]
    w2 = (2 * np.pi * bf.f_hz[el]) ** 2
    res = st.K @ phi - (st.M @ phi) * w2
    scale = (np.abs(st.K) @ np.abs(phi)).max(axis=0)
    assert (np.abs(res).max(axis=0) / scale).max() < 1e-12
    RM = R.T @ st.M @ phi
    assert np.abs(RM).max() <= 1e-12 * (np.abs(R.T) @ np.abs(st.M) @ np.abs(phi)).max()
    # eigh(K, M) on the whole structure: eigenvalues to eps lambda_max absolute
    # (3e-7 relative for the heave on the gear), eigenvectors far worse
    lam = la.eigh(st.K, st.M, eigvals_only=True)
    ref = np.sqrt(lam[len(names):len(names) + len(el)]) / (2 * np.pi)
    np.testing.assert_allclose(bf.f_hz[el], ref, rtol=1e-6)
    # the Rayleigh quotient of each shape in extended precision (80-bit on
    # x86-64 Linux): second order in the shape's error, so the exact
    # eigenvalue of K, M for practical purposes.  Measured: 2.7e-10 (first
    # wing bending in flight), 7.4e-9 (heave on the gear: an almost rigid
    # motion on soft springs, the hardest case for any factorisation of K)
    if np.finfo(np.longdouble).eps < 1e-18:
        Kl, Ml = st.K.astype(np.longdouble), st.M.astype(np.longdouble)
        p = phi.astype(np.longdouble)
        rq = np.einsum("ij,ij->j", p, Kl @ p) / np.einsum("ij,ij->j", p, Ml @ p)
        f_rq = np.sqrt(rq.astype(float)) / (2 * np.pi)
        np.testing.assert_allclose(bf.f_hz[el], f_rq, rtol=2e-8)
    # the sign rule: the sum of the cubed translations is positive
    u = np.asarray(st.T @ phi).reshape(st.n_nodes, 6, -1)[:, :3, :]
    assert np.all((u ** 3).sum(axis=(0, 1)) > 0)
    assert np.allclose(np.abs(u).max(axis=(0, 1)), 1.0, rtol=1e-14)


def test_ground_case_stands_on_the_gear(example):
    bf = basic_forms(build_structure(example, "ground"))
    assert "plunge" not in bf.kind
    # all modes elastic with a positive frequency, the lowest ones on the gear
    assert bf.f_hz.min() > 0.3
    assert np.abs(bf.D_hh - bf.D_hh.T).max() == 0


def test_fuel_adds_mass(example):
    full = with_overrides(example, fuel_fraction=1.0)
    m0 = basic_forms(build_structure(example)).mass
    m1 = basic_forms(build_structure(full)).mass
    w = example.wing
    axis_len = np.linalg.norm([math.tan(math.radians(w.sweep_deg)),
                               math.tan(math.radians(w.dihedral_deg)), 1.0])
    fuel = w.fuel_mass_per_length.integral(0, 1) * w.semi_span * axis_len
    assert m1 - m0 == pytest.approx(fuel, rel=1e-6)


# ---------------------------------------------------------------- aircraft file
def _example_text():
    return example_path().read_text()


def test_every_problem_reported_at_once(tmp_path):
    text = _example_text()
    text = text.replace("semi_span = 36.65", "semi_span = 36.65\nwingspan = 73.3")     # unknown key
    text = text.replace("mass = 5500.0", "mass = -5500.0", 1)                       # negative mass
    text = text.replace("  EI_vertical = 9.4e7", "  EI_vertical = -9.4e7")            # negative stiffness
    text = re.sub(r"^x_tail = .*$", "", text, count=1, flags=re.MULTILINE)                # missing value
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(AircraftError) as info:
        load_aircraft(p)
    msg = str(info.value)
    probs = info.value.problems
    assert len(probs) >= 4, probs
    assert "wing.wingspan: unknown key" in msg
    assert "engines.inner.mass: -5500.0 is out of range" in msg
    assert "engines.inner.pylon.EI_vertical: -94000000.0 is out of range" in msg
    assert "fuselage.x_tail: missing" in msg


def test_geometry_problems(tmp_path):
    text = _example_text()
    # the outer pylon far below the wing, the inner one outside the span
    text = text.replace("root = [-37.94, 1.16, 19.79]", "root = [-37.94, -9.0, 19.79]")
    text = text.replace("root = [-32.64, 1.64, 10.63]", "root = [-52.0, 1.64, 45.0]")
    p = tmp_path / "geo.toml"
    p.write_text(text)
    with pytest.raises(AircraftError) as info:
        load_aircraft(p)
    msg = str(info.value)
    assert "engines.outer.pylon.root" in msg and "does not reach the wing" in msg
    assert "engines.inner.pylon.root" in msg and "outside the span" in msg


def test_unreadable_file_and_overrides(tmp_path, example):
    with pytest.raises(AircraftError, match="cannot be read"):
        load_aircraft(tmp_path / "nope.toml")
    (tmp_path / "x.toml").write_text("this is = = not toml")
    with pytest.raises(AircraftError, match="not valid TOML"):
        load_aircraft(tmp_path / "x.toml")
    with pytest.raises(AircraftError) as info:
        with_overrides(example, fuel_fraction=1.5, engines={"outer": {"l_x1": -1.0}})
    msg = str(info.value)
    assert "fuel_fraction: 1.5 is out of range (allowed: 0 .. 1)" in msg
    assert "engines.outer.l_x1: -1.0 is out of range" in msg
    ac = with_overrides(example, engines={"outer": {"l_x1": 2.0, "l_x2": 1.0}})
    e = ac.engine("outer")
    np.testing.assert_allclose(e.cm - np.asarray(e.attach), [1.0, -2.0, 0.0])
    assert dataclasses.replace(example) == example


def test_repeated_frequencies_get_one_basis_whatever_round_off_hands_over():
    """A cluster of (nearly) repeated eigenvalues: any rotation of its
    eigenvectors within their subspace (what another BLAS kernel or thread
    count gives) comes out as the same canonical basis, up to signs; the
    other modes are left as they are."""
    rng = np.random.default_rng(7)
    n = 24
    Y, _ = np.linalg.qr(rng.normal(size=(n, 6)))
    mu = np.array([5.0, 3.0 * (1 + 4e-9), 3.0 * (1 + 2e-9), 3.0, 2.0, 2.0 * (1 - 1e-3)])
    w = 1.0 + np.arange(n) / n
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    Y2 = Y.copy()
    Y2[:, 1:4] = Y[:, 1:4] @ Q
    mu_a, Y_a = canonical_clusters(mu, Y, w)
    mu_b, Y_b = canonical_clusters(mu, Y2, w)
    signs = np.sign(np.einsum("ij,ij->j", Y_a, Y_b))
    np.testing.assert_allclose(Y_a, Y_b * signs, atol=1e-12)
    np.testing.assert_array_equal(mu_a, mu)
    np.testing.assert_array_equal(mu_b, mu)
    # the cluster's subspace is kept, the rest untouched
    np.testing.assert_allclose(Y_a[:, 1:4] @ Y_a[:, 1:4].T, Y[:, 1:4] @ Y[:, 1:4].T, atol=1e-12)
    np.testing.assert_array_equal(Y_a[:, [0, 4, 5]], Y[:, [0, 4, 5]])
    A = Y_a[:, 1:4].T @ (w[:, None] * Y_a[:, 1:4])
    assert np.abs(A - np.diag(np.diag(A))).max() < 1e-12
