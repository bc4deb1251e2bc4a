"""Aeroelastic physics against closed forms: static divergence of the Goland
wing, the classification of aeroelastic roots, and the lift slope of the
swept example wing integrated from its strips."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from epw_mmae import build_structural_model, example_aircraft, load_aircraft
from epw_mmae.aero.layout import section_lift_slope
from epw_mmae.aero.strips import Strips, build_strip_aero
from epw_mmae.aero.unsteady import helmbold_lift_slope
from epw_mmae.flutter import flutter_sweep
from epw_mmae.limits import A_INF_DEFAULT
from epw_mmae.statespace import (
    STRUCTURAL_SHARE,
    _structural_share,
    build_model,
    root_participation,
)

DATA = __import__("pathlib").Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def goland():
    ac = load_aircraft(DATA / "goland.toml")
    return ac, build_structural_model(ac)


def goland_divergence_speed(rho: float) -> float:
    """Uniform cantilever, strip theory, steady lift at the quarter chord:
    GJ θ'' + q c e a θ = 0, θ(0) = θ'(L) = 0 diverges at λ L = π/2, i.e.
    q_D = π² GJ / (4 L² c e a), V_D = √(2 q_D / ρ) (Bisplinghoff, Ashley &
    Halfman, Aeroelasticity, sec. 8-2).  e = (0.33 − 0.25) c from the
    quarter chord to the elastic axis, a = 2π."""
    GJ, L, c = 0.987e6, 6.096, 1.8288
    q_D = math.pi ** 2 * GJ / (4 * L ** 2 * c * 0.08 * c * 2 * math.pi)
    return math.sqrt(2 * q_D / rho)


@pytest.mark.parametrize("rho", [1.225, 0.7])
def test_goland_divergence_speed_closed_form(goland, rho):
    """The sweep finds divergence within 1 % of the closed form (252.3 m/s at
    sea level, 333.7 m/s at 0.7 kg/m³), the real root there is classified as
    aeroelastic (structural share above STRUCTURAL_SHARE), and
    det(K + K_a_steady) changes sign across it (a zero root of A is static
    divergence)."""
    ac, sm = goland
    V_D = goland_divergence_speed(rho)
    r = flutter_sweep(sm, {}, V=np.arange(0.8 * V_D, 1.1 * V_D, 10.0), rho=rho, f_max_hz=60.0)
    assert r.divergence_speed == pytest.approx(V_D, rel=0.01)
    m = build_model(ac, "flight", V=r.divergence_speed, rho=rho, structural=sm)
    lam, _, share = m.roots({})
    real = np.abs(lam.imag) < 1e-9
    i = np.argmin(np.where(real, np.abs(lam), np.inf))
    assert abs(lam[i]) < 0.2                                # the root at zero ...
    assert share[i] > STRUCTURAL_SHARE                       # ... is aeroelastic

    def det_sign(V):
        mm = build_model(ac, "flight", V=V, rho=rho, structural=sm)
        return np.sign(np.linalg.det(sm.coupled.K0 + mm.aero.K_a_steady))

    assert det_sign(0.98 * V_D) > 0 > det_sign(1.02 * V_D)


def test_root_share_does_not_depend_on_lag_state_scaling(goland):
    """Scaling the lag states (x_w in other units: x → T x, A → T A T⁻¹)
    leaves every root's structural share unchanged; the lag and gust roots
    keep a small share and the flutter and divergence roots a large one."""
    ac, sm = goland
    m = build_model(ac, "flight", V=260.0, rho=1.225, structural=sm)
    A = m.system({}).A
    n2 = 2 * sm.coupled.n
    lam, _, share = root_participation(A, n2)
    t = np.ones(A.shape[0])
    t[n2:] = np.geomspace(1e-3, 1e3, A.shape[0] - n2)       # any diagonal scaling
    lam2, _, share2 = root_participation(t[:, None] * A / t[None, :], n2)
    # pair the roots of the two decompositions
    j = [int(np.argmin(np.abs(lam2 - x))) for x in lam]
    np.testing.assert_allclose(lam2[j], lam, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(share2[j], share, atol=1e-6)
    growing = lam.real > 0.1
    assert growing.sum() == 3                          # the flutter pair and divergence
    assert np.all(share[growing] > STRUCTURAL_SHARE)
    lag = np.abs(lam - (-0.0455 * 260.0 / (0.5 * 1.8288))) < 0.5   # near the slow Wagner pole
    assert lag.any() and np.all(share[lag] < STRUCTURAL_SHARE)


def test_root_share_by_the_real_inverse_is_the_complex_one():
    """The structural share is computed from LAPACK's real eigenvectors and a
    real inverse (a quarter of the complex inverse's work); it equals the
    definition Σ_{k<n} |(X⁻¹)ᵢₖ Xₖᵢ| / Σ_k |(X⁻¹)ᵢₖ Xₖᵢ| from the complex
    inverse, for a matrix with complex pairs and real roots, and the
    columns out of LAPACK's pair order take the complex inverse."""
    import scipy.linalg as la

    rng = np.random.default_rng(5)
    A = rng.normal(size=(40, 40))
    lam, X = la.eig(A)
    assert np.count_nonzero(lam.imag > 0) >= 5 and np.count_nonzero(lam.imag == 0) >= 2
    P = np.abs(la.inv(X).T * X)
    want = P[:24].sum(axis=0) / P.sum(axis=0)
    np.testing.assert_allclose(_structural_share(lam, X, 24), want, rtol=1e-12, atol=1e-14)
    order = rng.permutation(40)                  # pairs no longer side by side
    np.testing.assert_allclose(_structural_share(lam[order], X[:, order], 24), want[order],
                               rtol=1e-12, atol=1e-14)


def test_swept_wing_lift_slope_from_strips_equals_3d_formula():
    """The rigid example wing's C_Lα integrated from its strips (steady lift
    of the wing strips for a unit rigid pitch, referred to the area the
    strips cover) equals the Helmbold/DATCOM slope of its planform within
    2 %, at two speeds; with the sweep counted twice it came out cos Λ
    (13 %) low."""
    ac = example_aircraft()
    sm = build_structural_model(ac, "flight")
    w = ac.wing
    kinds = list(sm.forms.kind)
    i_plunge, i_pitch = kinds.index("plunge"), kinds.index("pitch")
    # the planform, from the aircraft file (not from the strips)
    S_half = w.chord.integral(0.0, 1.0, n=2001) * w.semi_span
    AR = (2 * w.semi_span) ** 2 / (2 * S_half)
    eta0 = w.side_of_body / w.semi_span
    S_strips = w.chord.integral(eta0, 1.0, n=2001) * w.semi_span
    x_half = [w.axis_point(e)[0] - (0.5 - w.ea_chord_fraction(e)) * w.chord(e) for e in (0.0, 1.0)]
    sweep_half = math.atan((x_half[0] - x_half[1]) / w.semi_span)
    assert math.degrees(sweep_half) == pytest.approx(28.7, abs=0.1)
    for V in (100.0, 200.0):
        rho = 1.225
        m = build_model(ac, "flight", V=V, rho=rho, structural=sm)
        ss = m.strips
        wing = np.array([n.startswith("wing.") for n in ss.names])
        st = ss.strips
        sub = Strips(**{f: getattr(st, f)[wing] for f in
                        ("b", "a", "width", "cla", "cos_sweep", "x_gust", "gust_gain")})
        aero = build_strip_aero(sub, ss.T_h[wing], ss.T_a[wing], V, rho, T_r=ss.T_r[wing])
        # vertical force = generalised force on the plunge mode (1 m up everywhere)
        lift = -aero.K_a_steady[i_plunge, i_pitch]
        CLa = lift / (0.5 * rho * V ** 2 * S_strips)
        expected = helmbold_lift_slope(AR, V / A_INF_DEFAULT, sweep_half)
        assert CLa == pytest.approx(expected, rel=0.02), (V, CLa, expected)
        assert st.cla[wing][0] * math.cos(math.radians(w.sweep_deg)) == pytest.approx(
            expected, rel=1e-12)


def test_strip_moments_work_on_the_structural_rotation():
    """The strips' generalised forces are the virtual work of their loads on the
    structure's displacements (NACA Report 1014): on the rigid plunge (1 m up) the
    vertical force, on the rigid pitch (1 rad nose up about the spanwise axis
    through the centre of mass) the pitching moment about the centre of mass of
    the strip forces at their points and of the strip moments about their axes,
    M · (e1 · e_z), for any strip loads: the rotation row T_r is e1 · e_z, the
    incidence row T_a is not (1 / cos Λ on a flat swept strip).  The model's
    aerodynamic generalised force is that projection of its own strip forces."""
    ac = example_aircraft()
    m = build_model(ac, "flight", V=120.0, rho=0.9)
    ss = m.strips
    kinds = list(m.structural.forms.kind)
    i_plunge, i_pitch = kinds.index("plunge"), kinds.index("pitch")
    cg = m.structural.forms.cg
    np.testing.assert_allclose(ss.T_r[:, i_pitch], ss.pitch_axis[:, 2], rtol=0, atol=1e-14)
    assert np.all(ss.T_r[:, i_plunge] == 0.0) and np.all(ss.T_a[:, i_plunge] == 0.0)
    wing = np.array([n.startswith("wing.") for n in ss.names])
    assert np.all(ss.T_a[wing, i_pitch] > 1.1 * ss.T_r[wing, i_pitch])   # 30° sweep
    rng = np.random.default_rng(4)
    aero = m.aero
    n = m.structural.coupled.n
    args = (rng.normal(size=n), rng.normal(size=n), rng.normal(size=n),
            rng.normal(size=aero.n_w), rng.normal(size=aero.n_g), rng.normal(size=ss.strips.n_s))
    lift, moment = aero.strip_forces(*args)
    Q = aero.generalised_force(*args)
    F = ss.lift_dir * lift[:, None]
    M_cg = np.cross(ss.points - cg, F)[:, 2] + ss.pitch_axis[:, 2] * moment
    scale = np.abs(ss.T_h).max() * np.abs(lift).sum() + np.abs(moment).sum()
    assert abs(Q[i_pitch] - M_cg.sum()) < 1e-12 * scale
    assert abs(Q[i_plunge] - F[:, 1].sum()) < 1e-12 * scale
    np.testing.assert_allclose(Q, ss.T_h.T @ lift + ss.T_r.T @ moment, rtol=1e-10,
                               atol=1e-12 * scale)


def test_unswept_surfaces_rotation_is_incidence(goland):
    """Unswept strips (the Goland wing) and the nacelles: rotation and incidence
    rows are the same numbers, so their aerodynamics are those of the sections
    without a rotation row, bit for bit."""
    ac, sm = goland
    m = build_model(ac, "flight", V=100.0, structural=sm)
    np.testing.assert_array_equal(m.strips.T_r, m.strips.T_a)
    ref = build_strip_aero(m.strips.strips, m.strips.T_h, m.strips.T_a, 100.0, 1.225)
    for name in ("M_a", "D_a", "K_a", "K_a_steady", "C_w", "C_g", "D_g", "B_wd", "B_w"):
        np.testing.assert_array_equal(getattr(m.aero, name), getattr(ref, name), err_msg=name)
    ex = build_model(example_aircraft(), "flight", V=100.0)
    nac = np.array([".nacelle." in nm for nm in ex.strips.names])
    np.testing.assert_array_equal(ex.strips.T_r[nac], ex.strips.T_a[nac])


def test_explicit_section_lift_slope_is_used_as_given(goland):
    """A lift_slope in the aircraft file is the section slope (Goland: 2π,
    unswept) and is not rescaled; a swept surface with one keeps it too."""
    ac, sm = goland
    m = build_model(ac, "flight", V=100.0, structural=sm)
    assert np.all(m.strips.strips.cla == 2 * math.pi)
    swept = dataclasses.replace(example_aircraft().wing, lift_slope=5.0)
    assert section_lift_slope(swept, 0.3) == 5.0


def _scaled_example(gj: float, outer_pylon_ei: float):
    import copy

    from epw_mmae.aircraft import (
        example_path,
        parse_aircraft,
        tomllib,  # tomllib, or tomli on Python 3.10
    )

    d = copy.deepcopy(tomllib.loads(example_path().read_text(encoding="utf-8")))
    d["wing"]["GJ"] = [gj * v for v in d["wing"]["GJ"]]
    for e in d["engines"]:
        if e["name"] == "outer":
            e["pylon"]["EI_vertical"] *= outer_pylon_ei
    return parse_aircraft(d)


def test_outer_engine_vertical_tone_lives_in_the_torsion_tones():
    """The example's outer engine has no vertical tone of its own: with the
    file's data its pylon and bonds hold ≥ 25 % of the strain energy of the
    wing-torsion tone SK1 (all of it vertical) and no tone below 10 Hz has
    half.  Scaling the wing GJ (×1..3) and the outer pylon's vertical
    stiffness (×0.5..3) does not separate it above SK1: wherever a tone has
    ≥ 50 % of its strain energy in the outer pylon's vertical bending and
    bonds 1, 6, it lies below SK1 (the order of figure 5, SK1 < SDV, fails).
    The engine's pitch inertia about the wing's elastic axis dominates the
    torsion tone (see the aircraft file's note)."""
    from epw_mmae.coupled import engine_participation

    sm = build_structural_model(example_aircraft(), "flight")
    modes = [m for m in sm.modes(f_max_hz=10.0) if m.f_hz > 0.0]
    sk1 = next(m for m in modes if m.label == "SK1")
    assert engine_participation(sk1.energy, "outer", "vertical") >= 0.25
    assert engine_participation(sk1.energy, "outer", "vertical") == pytest.approx(
        engine_participation(sk1.energy, "outer"), abs=0.02)
    assert max(engine_participation(m.energy, "outer", "vertical") for m in modes) < 0.5
    separated = 0
    for gj in (1.0, 2.0, 3.0):
        for ei in (0.5, 1.0, 3.0):
            sm = build_structural_model(_scaled_example(gj, ei), "flight")
            modes = [m for m in sm.modes(f_max_hz=10.0) if m.f_hz > 0.0]
            f_sk1 = next((m.f_hz for m in modes if m.label == "SK1"), math.inf)
            for m in modes:
                if engine_participation(m.energy, "outer", "vertical") >= 0.5:
                    separated += 1
                    assert m.f_hz < f_sk1, (gj, ei, m.label, m.f_hz, f_sk1)
    assert separated >= 3          # it does separate, below SK1, for soft pylons or stiff wings


def test_fig2t_scheme_releases_bond_6_only():
    """fig2t, the transverse reading of figure 2: the aircraft file's scheme
    releases bond 6 (rotation about Ox3 through O_d) and keeps the others;
    fig2 stays the paper's coordinate q_d5 (bond 5)."""
    from epw_mmae.engines import SCHEMES, preset_inputs

    ac = example_aircraft()
    assert "fig2t" in SCHEMES and ac.schemes["fig2t"].bond == 6 and ac.schemes["fig2"].bond == 5
    for e, inp in preset_inputs(ac, "fig2t", b=3e6, d=4e4).items():
        orig = ac.engine(e).mount
        assert inp.b_d[5] == 3e6 and inp.d_d[5] == 4e4
        assert inp.b_d[:5] == tuple(orig.b_d[:5]) and inp.d_d[:5] == tuple(orig.d_d[:5])
