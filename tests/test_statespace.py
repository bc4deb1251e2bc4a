"""The aeroelastic state space: aerodynamics on/off, stability of the
example, a classical wing-flutter case, time domain against the transfer
function, and Welch spectra against H S H*."""


import numpy as np
import pytest
from epw_mmae import build_structural_model, example_aircraft, load_aircraft
from epw_mmae.flutter import flutter_sweep
from epw_mmae.frequency import runway_response, transfer
from epw_mmae.inputs import runway_psd, synthesize_profile
from epw_mmae.statespace import build_model
from scipy import signal

DATA = __import__("pathlib").Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def ac():
    return example_aircraft()


@pytest.fixture(scope="module")
def flight_sm(ac):
    return build_structural_model(ac, "flight")


@pytest.fixture(scope="module")
def flight(ac, flight_sm):
    return build_model(ac, "flight", V=100.0, rho=1.225, structural=flight_sm)


def test_no_aerodynamics_at_zero_speed_and_linear_in_density(ac, flight_sm):
    m0 = build_model(ac, "flight", V=0.0, rho=1.225, structural=flight_sm)
    assert m0.aero is None and m0.physical_inputs == ()
    n = flight_sm.coupled.n
    s0 = m0.system()
    assert s0.A.shape == (2 * n, 2 * n)
    a1 = build_model(ac, "flight", V=80.0, rho=0.6, structural=flight_sm).aero
    a2 = build_model(ac, "flight", V=80.0, rho=1.2, structural=flight_sm).aero
    for name in ("M_a", "D_a", "K_a", "C_w", "C_g", "D_g"):
        A1, A2 = getattr(a1, name), getattr(a2, name)
        np.testing.assert_allclose(A2, 2.0 * A1, rtol=1e-12, atol=1e-12 * np.abs(A2).max())
    # the lag-state dynamics do not depend on density
    np.testing.assert_array_equal(a1.A_w, a2.A_w)


def test_named_channels(flight):
    s = flight.system()
    assert s.A.shape[0] == len(s.state_names)
    assert s.B.shape[1] == len(s.input_names) == len(s.input_delays)
    assert s.C.shape[0] == len(s.output_names) == len(s.output_units)
    assert set(s.input_source) == {"gust.w_y"}
    assert np.all(s.input_delays >= 0)
    # the gust reaches the outer wing after the inner wing and the tail last
    names = s.input_names
    d = dict(zip(names, s.input_delays))
    wing = [v for k, v in d.items() if "@wing.strip" in k]
    tail = [v for k, v in d.items() if "@tail.strip" in k]
    assert max(wing) < min(tail)
    for o in ("outer.pylon_root.M_x", "outer.wing_section.M_x", "wing_root.M_x",
              "outer.cm.a_y", "inner.q_d5", "outer.F_d4"):
        assert o in s.output_names
    assert s.output_units[s.index("output", "outer.cm.a_y")] == "m/s2"


def test_example_stable_at_100_mps_for_all_schemes(flight, flight_sm):
    for scheme in ("original", "fig1", "fig2"):
        assert flight.max_growth_rate(flight_sm.inputs(scheme)) < 0.0


def test_bond_force_output_is_b_q_plus_d_qdot(flight, flight_sm):
    inp = flight_sm.inputs("fig2")
    s = flight.system(inp)
    rng = np.random.default_rng(0)
    x = rng.normal(size=s.A.shape[0])
    y = s.C @ x
    cm = flight_sm.coupled
    sl = cm.idx_d["outer"]
    n = cm.n
    k = 4
    expect = inp["outer"].b_d[k] * x[sl.start + k] + inp["outer"].d_d[k] * x[n + sl.start + k]
    assert y[s.index("output", "outer.F_d5")] == pytest.approx(expect, rel=1e-12)
    assert y[s.index("output", "outer.q_d5")] == x[sl.start + k]


def test_goland_wing_flutter():
    """A user-described clean cantilever wing: the Goland wing with 2-D strip
    theory.  Goland's result with Theodorsen aerodynamics at sea level, as
    quoted throughout the literature (e.g. Patil, Hodges & Cesnik, J. Aircraft
    38(1), 2001): U_F = 137.2 m/s, omega_F = 70.7 rad/s.  Our FE beam with
    R. T. Jones' approximation of C(k) must land within 2 %."""
    gac = load_aircraft(DATA / "goland.toml")
    sm = build_structural_model(gac)
    # in-vacuo: the uncoupled bending frequency 1.8751^2 sqrt(EI/(m L^4))
    w_b = 1.8751**2 * np.sqrt(9.77e6 / (35.71 * 6.096**4))
    w = 2 * np.pi * sm.forms.f_hz[0]
    assert w < w_b and w == pytest.approx(w_b, rel=0.05)   # coupling lowers it a little
    r = flutter_sweep(sm, {}, V=np.arange(20.0, 200.0, 10.0), rho=1.225, f_max_hz=60.0)
    assert r.flutter_speed == pytest.approx(137.2, rel=0.02)
    assert 2 * np.pi * r.flutter_frequency_hz == pytest.approx(70.7, rel=0.03)
    assert r.flutter_mode.startswith("SK")


def test_sine_response_matches_transfer_function(flight):
    """Simulate x' = Ax + Bu with every gust channel driven by the delayed
    sine, after the transients: amplitude and phase equal H(jω)."""
    s = flight.system()
    outs = ["outer.wing_section.M_x", "outer.cm.a_y", "outer.q_d1"]
    rows = [s.index("output", o) for o in outs]
    C, D = s.C[rows], s.D[rows]
    for f0 in (0.8, 2.7, 6.5):
        w = 2 * np.pi * f0
        dt = 1.0 / (f0 * 64)
        t = np.arange(0.0, 40.0, dt)
        U = np.sin(w * (t[:, None] - s.input_delays[None, :])) * (t[:, None] >= s.input_delays)
        sysc = signal.StateSpace(s.A, s.B, C, D)
        _, y, _ = signal.lsim(sysc, U, t)
        H = transfer(s, [f0], outs, "gust.w_y")[0]
        # least-squares fit of a sin + b cos over the last 10 s
        sel = t > 30.0
        X = np.column_stack([np.sin(w * t[sel]), np.cos(w * t[sel])])
        for k in range(len(outs)):
            (a, b), *_ = np.linalg.lstsq(X, y[sel, k], rcond=None)
            amp, ph = np.hypot(a, b), np.arctan2(b, a)
            assert amp == pytest.approx(abs(H[k]), rel=2e-3)
            assert np.angle(np.exp(1j * (ph - np.angle(H[k])))) == pytest.approx(0.0, abs=3e-3)


def test_welch_spectrum_of_taxi_response_matches_h_s_h(ac):
    """Taxi at 10 m/s on a random runway (nose and main gear on the same
    profile, a wheelbase apart): the Welch PSD of the wing bending moment
    equals |H|² G within its statistical error."""
    V, A = 10.0, 1.6e-5
    gm = build_model(ac, "ground", V=V, rho=1.225)
    s = gm.system()
    out = "outer.wing_section.M_x"
    row = s.index("output", out)
    rng = np.random.default_rng(7)
    dx = 0.1
    prof = synthesize_profile(lambda Om: runway_psd(Om, A), 9000.0, dx, rng,
                              omega_min=2 * np.pi * 0.05 / V)
    fs = V / dx                                          # 100 Hz
    t = np.arange(0.0, 800.0, 1.0 / fs)
    wb = ac.wheelbase
    x_n = V * t + wb                                     # the nose gear is ahead
    h_n = np.interp(x_n, prof.x, prof.z)
    h_m = np.interp(V * t, prof.x, prof.z)
    sysc = signal.StateSpace(s.A, s.B, s.C[[row]], s.D[[row]])
    _, y, _ = signal.lsim(sysc, np.column_stack([h_n, h_m]), t)
    y = y[t > 60.0]
    f, P = signal.welch(y, fs=fs, nperseg=4096)
    band = (f > 0.5) & (f < 9.0)
    stats = runway_response(s, V, out, A, wb, f_hz=f[band])
    ratio = np.trapezoid(P[band], f[band]) / np.trapezoid(stats.psd[:, 0], f[band])
    # ~ 26 averaged segments x 1000 bins: the band-integrated error is ~1 %
    assert ratio == pytest.approx(1.0, abs=0.06)
    # bin by bin within the chi-square scatter of the average
    r = P[band] / stats.psd[:, 0]
    assert np.median(r) == pytest.approx(1.0, abs=0.1)


def test_free_aircraft_without_engines(ac):
    """A clean wing on the free aircraft builds, has its rigid modes and one
    load output, and is stable at 100 m/s."""
    import dataclasses

    clean = dataclasses.replace(ac, engines=())
    sm = build_structural_model(clean)
    labels = [m.label for m in sm.modes({})]
    assert labels[:2] == ["plunge", "pitch"] and "SI1" in labels and "SK1" in labels
    assert not any(lab.startswith(("SDV", "SB")) for lab in labels)
    m = build_model(clean, "flight", V=100.0, structural=sm)
    names = m.system({}).output_names
    assert names[0] == "wing_root.M_x" and all(n.startswith("wing_root.") for n in names)
    assert len(names) == 6
    assert m.max_growth_rate({}) < 0.0


def test_flutter_reported_when_unstable_from_the_first_speed():
    """The Goland wing swept from above its flutter speed: the sweep says so
    at its first speed rather than reporting no flutter."""
    sm = build_structural_model(load_aircraft(DATA / "goland.toml"))
    r = flutter_sweep(sm, {}, V=np.arange(150.0, 180.0, 10.0), rho=1.225, f_max_hz=60.0)
    assert r.flutter_speed == 150.0
    assert r.flutter_mode.startswith("SK")


def test_all_six_load_components_are_outputs(flight, flight_sm):
    """Every section carries F_x..M_z, and without aerodynamics each output
    row is the force-summation operator applied to q̈ (here a state with one
    modal velocity, so q̈ comes from the damping alone)."""
    s = flight.system()
    for sec in ("outer.pylon_root", "inner.wing_section", "wing_root"):
        for comp in ("F_x", "F_y", "F_z", "M_x", "M_y", "M_z"):
            assert f"{sec}.{comp}" in s.output_names
    assert s.output_units[s.index("output", "wing_root.F_y")] == "N"
    n = flight_sm.coupled.n
    L = flight_sm.loads.L_qdd["wing_root"]
    m0 = build_model(flight.aircraft, "flight", V=0.0, structural=flight_sm)
    s0 = m0.system()
    x = np.zeros(s0.A.shape[0])
    x[n + 3] = 1.0                                     # a velocity of the first elastic mode
    qdd = s0.A[n:2 * n] @ x                            # q̈ from the damping
    y = s0.C @ x
    for k, comp in enumerate(("F_x", "F_y", "F_z", "M_x", "M_y", "M_z")):
        assert y[s0.index("output", f"wing_root.{comp}")] == pytest.approx(
            L[k] @ qdd, rel=1e-9, abs=1e-9 * np.abs(L @ qdd).max())
