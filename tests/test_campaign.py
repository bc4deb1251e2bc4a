"""Load-case campaigns: the campaign file, the case runners, envelopes and
correlated loads, resume, the FMU spot-check (serial runs; the Dask runs are
in test_campaign_dask.py).

Known answers used:

- ISA density at 11 km and 20 km from the ICAO table's pressure and
  temperature (ρ = p / (R T)); EAS/TAS by √(ρ₀/ρ);
- CS-25 F_g, U_ref, U_ds, U_σ recomputed here from the physics-data formulas;
- a single gust: its envelope is its own peaks and the correlated loads are
  the station's components at the peak instant of its history; an up gust
  is the negative of the down gust (the model is linear);
- the gust runner against scipy's lsim with the exact continuous delayed gust;
- the turbulence case against a long simulated record (random phases,
  periodic von Kármán gust) through the same state space: RMS, correlation
  and the fraction of time inside the design ellipse (1 − e^(−1/2) for a
  Gaussian process).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from campaign_helpers import n_tiny_cases, tiny_campaign
from epw_mmae import inputs as epw_inputs
from epw_mmae.frequency import runway_response, turbulence_response

from harness import campaign as cmp
from harness.campaign.cases import (
    _system,
    convex_hull,
    design_ellipse,
    gust_history,
    run_case,
)
from harness.campaign.post import critical_cases, envelope
from harness.campaign.spec import (
    COMPONENTS,
    CampaignError,
    Case,
    eas_from_tas,
    expand_cases,
    isa_density,
    load_campaign,
    tas_from_eas,
)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tiny")
    camp = load_campaign(tiny_campaign(folder))
    return camp, expand_cases(camp)


# --------------------------------------------------------------------------
# atmosphere and CS-25 data
# --------------------------------------------------------------------------

def test_isa_density_against_the_icao_table():
    """ρ = p/(R T) with the ICAO standard atmosphere's p and T (geopotential)."""
    R = 287.05287
    assert isa_density(0.0) == pytest.approx(1.225, rel=1e-12)
    assert isa_density(11000.0) == pytest.approx(22632.06 / (R * 216.65), rel=2e-5)
    assert isa_density(20000.0) == pytest.approx(5474.89 / (R * 216.65), rel=2e-5)
    assert isa_density(5000.0) == pytest.approx(54019.9 / (R * 255.65), rel=2e-5)
    rho = isa_density(9144.0)
    V = tas_from_eas(140.0, rho)
    assert V == pytest.approx(140.0 * math.sqrt(1.225 / rho), rel=1e-14)
    assert eas_from_tas(V, rho) == pytest.approx(140.0, rel=1e-14)
    with pytest.raises(ValueError, match="altitude"):
        isa_density(-1.0)


def test_default_campaign_cs25_values():
    """The built-in campaign: its size is the product of its lists, and every
    case's CS-25 numbers follow physics-data sections 3 and 4."""
    camp = load_campaign()
    cases = expand_cases(camp)
    n_fuel = sum(len(f.fuel_fractions) for f in camp.flight_points)
    nm = len(camp.mounts)
    n_g = n_fuel * len(camp.gust.gradients) * len(camp.gust.directions) * nm
    n_t = n_fuel * nm
    n_x = len(camp.taxi.runways) * len(camp.taxi.speeds) * len(camp.taxi.fuel_fractions) * nm
    assert len(cases) == n_g + n_t + n_x
    assert len({c.id for c in cases}) == len(cases)
    m = camp.masses
    R1, R2 = m.MLW / m.MTOW, m.MZFW / m.MTOW
    Fg0 = 0.5 * ((1.0 - m.Z_mo / 76200.0) + math.sqrt(R2 * math.tan(math.pi * R1 / 4.0)))
    for c in cases:
        d = c.definition
        if c.type == "taxi":
            continue
        h = d["altitude_m"]
        Fg = Fg0 + (1.0 - Fg0) * h / m.Z_mo
        assert d["F_g"] == pytest.approx(Fg, rel=1e-12)
        half = 0.5 if d["at_VD"] else 1.0
        if c.type == "gust":
            U_ref = half * (np.interp(h, [0, 4572, 18288], [17.07, 13.41, 6.36]))
            assert d["U_ref_EAS"] == pytest.approx(U_ref, rel=1e-12)
            assert d["U_ds_EAS"] == pytest.approx(U_ref * Fg * (d["H"] / 107.0) ** (1 / 6),
                                                  rel=1e-12)
            assert d["U_ds_TAS"] == pytest.approx(d["U_ds_EAS"] * math.sqrt(1.225 / d["rho"]),
                                                  rel=1e-12)
            assert 9.0 <= d["H"] <= 107.0
        else:
            U_s = half * np.interp(h, [0, 7315, 18288], [27.43, 24.08, 24.08])
            assert d["U_sigma_TAS"] == pytest.approx(U_s * Fg, rel=1e-12)
    quick = expand_cases(load_campaign(quick=True))
    assert 0 < len(quick) < len(cases) / 4


def test_campaign_file_with_mistakes_lists_every_one(tmp_path):
    text = """
[campaign]
name = "bad"
stations = ["outer.pylon_root", "middle.pylon_root"]
potato_pairs = [["M_x", "M_x"]]
colour = "red"

[aircraft_masses]
MTOW = 392000.0
MLW = 400000.0
MZFW = -1.0
Z_mo = 12000.0

[[flight_points]]
name = "A"
altitude = 30000.0
V = 150.0
speed = "CAS"
fuel_fractions = [0.0, 1.5]

[[flight_points]]
name = "B"
altitude = 0.0
V = 500.0

[gust]
gradients = [5.0, 60.0]
directions = ["up", "sideways"]
step = "fast"

[taxi]
runways = ["Z"]

[[mounts]]
name = "m"
scheme = "fig9"

[[mounts]]
name = "m"
scheme = "original"
b = 1e7
"""
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(CampaignError) as exc:
        load_campaign(p)
    e = exc.value
    msg = str(e)
    expected = ["campaign.stations[1]: 'middle.pylon_root'", "campaign.potato_pairs[0]",
                "campaign.colour: unknown key", "aircraft_masses.MLW: 400000 kg exceeds MTOW",
                "aircraft_masses.MZFW: -1.0 kg is out of range",
                "flight_points[0].altitude: 30000.0 m is out of range",
                "flight_points[0].speed: 'CAS' is not allowed (allowed: EAS, TAS)",
                "flight_points[0].fuel_fractions[1]: 1.5 is out of range",
                "flight_points[1].V: 500.0 m/s is out of range",
                "gust.gradients[0]: 5.0 m is out of range (allowed: >= 9 m and <= 107 m)",
                "gust.directions[1]: 'sideways' is not allowed",
                "gust.step: 'fast' is not a finite number",
                "taxi.runways[0]: 'Z' is not allowed",
                "mounts[0].scheme: 'fig9' is not allowed (allowed: original, fig1, fig2, fig2t)",
                "mounts[1].b/d: given for scheme 'original'",
                "mounts[1].name: 'm' is used by another mount"]
    for s in expected:
        assert s in msg, s
    assert len(e.problems) == len(expected)
    assert msg.startswith(f"{len(expected)} problem(s) in campaign file")
    # not TOML at all: one clear problem too
    q = tmp_path / "broken.toml"
    q.write_text("[campaign\nname = 1")
    with pytest.raises(CampaignError, match="not valid TOML"):
        load_campaign(q)


def test_case_ids_follow_the_definitions(tmp_path):
    """The same file gives the same ids; an edited gradient changes exactly
    the ids of the cases with that gradient."""
    a = expand_cases(load_campaign(tiny_campaign(tmp_path, name="a.toml")))
    b = expand_cases(load_campaign(tiny_campaign(tmp_path, name="b.toml")))
    assert [c.id for c in a] == [c.id for c in b]
    e = expand_cases(load_campaign(tiny_campaign(tmp_path, gradients=(20.0, 70.0),
                                                 name="e.toml")))
    changed = {c.id for c in e} - {c.id for c in a}
    assert len(changed) == sum(1 for c in e if c.type == "gust" and c.definition["H"] == 70.0)
    assert len(changed) == 2 * 2 * 2       # 2 flight points x 2 directions x 2 mounts
    assert len(a) == n_tiny_cases()


# --------------------------------------------------------------------------
# geometry
# --------------------------------------------------------------------------

def test_convex_hull_and_design_ellipse():
    rng = np.random.default_rng(3)
    inner = rng.uniform(-0.9, 0.9, size=(200, 2))
    corners = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], float) * [1e6, 2e3]
    P = np.vstack([inner * [1e6, 2e3], corners])
    hx, hy = convex_hull(P[:, 0], P[:, 1])
    assert sorted(zip(hx.tolist(), hy.tolist())) == sorted(map(tuple, corners.tolist()))
    # collinear points (Qhull refuses them): the two ends
    x = np.linspace(-1, 2, 7)
    hx, hy = convex_hull(x, 3 * x)
    assert sorted(hx.tolist()) == [-1.0, 2.0]
    # the ellipse touches x = +s sx at y = s rho sy and solves its quadratic form
    sx, sy, rho, s = 3.0, 0.5, -0.6, 20.0
    ex, ey = design_ellipse(sx, sy, rho, s, n=3601)
    k = int(np.argmax(ex))
    assert ex[k] == pytest.approx(s * sx, rel=1e-12)
    assert ey[k] == pytest.approx(s * rho * sy, rel=1e-12)
    assert ey.max() == pytest.approx(s * sy, rel=1e-6)
    q = (ex / sx) ** 2 - 2 * rho * (ex / sx) * (ey / sy) + (ey / sy) ** 2
    assert np.allclose(q, s * s * (1 - rho * rho), rtol=1e-12)


# --------------------------------------------------------------------------
# gust cases
# --------------------------------------------------------------------------

def _gust(cases, direction="up", H=60.0, fp="SL", mount="original"):
    return next(c for c in cases if c.type == "gust" and c.definition["direction"] == direction
                and c.definition["H"] == H and c.definition["flight_point"] == fp
                and c.mount == mount)


def test_single_gust_envelope_is_its_peaks(tiny):
    """One case: its envelope equals its own peaks, the correlated loads equal
    the station's components at the peak instants of its time history."""
    camp, cases = tiny
    c = _gust(cases)
    res = run_case(c.definition)
    t, _w, Y, info = gust_history(c.definition)
    assert info["stable"]
    env = envelope([c], {c.id: res}, camp.stations)
    assert len(env) == len(camp.stations) * 6 * 2
    one = res["one_g"]
    for e in env:
        s, comp = e["station"], e["component"]
        j = 6 * camp.stations.index(s) + COMPONENTS.index(comp)
        i = int(np.argmax(Y[:, j]) if e["bound"] == "max" else np.argmin(Y[:, j]))
        assert e["case"] == c.id
        # the total: the 1-g load plus the increment (CS 25.341(a))
        inc = Y[:, j].max() if e["bound"] == "max" else Y[:, j].min()
        assert e["increment"] == inc and e["one_g"] == one[f"{s}.{comp}"]
        assert e["value"] == one[f"{s}.{comp}"] + inc
        assert e["time"] == pytest.approx(t[i], abs=1e-12)
        sl = slice(6 * camp.stations.index(s), 6 * camp.stations.index(s) + 6)
        assert e["correlated"] == [one[f"{s}.{k}"] + y for k, y in zip(COMPONENTS, Y[i, sl])]
        assert e["correlated"][COMPONENTS.index(comp)] == e["value"]
    # the history is a response to the gust: nothing before it reaches the
    # nose, and an up gust bends the wing up first (the root's M_x peaks up
    # before it rebounds; the rebound is within 0.1 % of the peak at this
    # point, so which of them is larger is not a property of the physics)
    j = 6 * camp.stations.index("wing_root") + COMPONENTS.index("M_x")
    assert np.all(Y[t <= c.definition["t0"] - c.definition["step"]] == 0.0)
    assert Y[:, j].max() > 0.0 > Y[:, j].min()
    assert t[np.argmax(Y[:, j])] < t[np.argmin(Y[:, j])]
    # the hull of the pair contains every point of the trajectory
    hx, hy = np.array(res["hulls"]["wing_root"]["M_x|M_z"])
    jz = 6 * camp.stations.index("wing_root") + COMPONENTS.index("M_z")
    assert hx.max() == Y[:, j].max() and hx.min() == Y[:, j].min()
    assert hy.max() == Y[:, jz].max() and hy.min() == Y[:, jz].min()


def test_one_g_loads_are_the_trim_of_the_case(tiny):
    """Issue 22 item 2: each result carries the 1-g loads of its flight point,
    mass state and mount (the level-flight trim of the case's own model;
    taxi: the weight at rest on the gear), and a potato plot's gust hull
    lies around the 1-g point."""
    from epw_mmae.trim import trim_level_flight

    from harness.campaign.post import potato_data
    from harness.toolkit import mount_from_json
    _, cases = tiny
    c = _gust(cases, "up", 20.0, "FL200", "fig1")
    res = run_case(c.definition)
    _, model = _system(c.definition, None, "flight")
    tr = trim_level_flight(model, mount_from_json(c.definition["mount_values"]))
    assert res["one_g"] == {o: tr.loads[o] for o in res["outputs"]}
    assert res["one_g_trim"]["lift_N"] == pytest.approx(res["one_g_trim"]["weight_N"], rel=1e-12)
    assert res["one_g"]["wing_root.M_x"] > 0.0          # the lift bends the wing up
    taxi = next(k for k in cases if k.type == "taxi")
    rt = run_case(taxi.definition)
    _, gm = _system(taxi.definition, None, "ground")
    w = gm.structural.static_1g()["wing_root"]
    assert rt["one_g"]["wing_root.M_x"] == w[COMPONENTS.index("M_x")] < 0.0   # hanging
    d = potato_data([c], {c.id: res}, "wing_root", ("M_x", "M_z"), c.mount)
    x0, y0 = res["one_g"]["wing_root.M_x"], res["one_g"]["wing_root.M_z"]
    assert d["one_g"] == [(x0, y0)]
    hx, hy = res["hulls"]["wing_root"]["M_x|M_z"]
    gx, gy = d["gust"]
    assert max(gx) == pytest.approx(x0 + max(hx), rel=1e-12)
    assert min(gy) == pytest.approx(y0 + min(hy), rel=1e-12)


def test_down_gust_is_the_negative_of_the_up_gust(tiny):
    _, cases = tiny
    up = run_case(_gust(cases, "up", 20.0, "FL200", "fig1").definition)
    dn = run_case(_gust(cases, "down", 20.0, "FL200", "fig1").definition)
    for o, p in up["peaks"].items():
        q = dn["peaks"][o]
        scale = max(abs(p["max"]), abs(p["min"]))
        assert q["max"] == pytest.approx(-p["min"], abs=1e-12 * scale)
        assert q["min"] == pytest.approx(-p["max"], abs=1e-12 * scale)
        assert q["t_max"] == p["t_min"]


def test_mirrored_down_gust_equals_the_computed_one(tiny):
    """Issue 22 item 7: the campaign mirrors the up gust instead of running
    the down gust; the mirror equals the computed down gust exactly."""
    from harness.campaign.cases import gust_twin, mirror_gust_result
    _, cases = tiny
    upc = _gust(cases, "up", 20.0, "FL200", "fig1")
    dnc = _gust(cases, "down", 20.0, "FL200", "fig1")
    assert gust_twin(dnc.definition) == upc.definition and gust_twin(upc.definition) is None
    up, dn = run_case(upc.definition), run_case(dnc.definition)
    mi = mirror_gust_result(up, dnc.definition)
    assert mi["id"] == dn["id"] == dnc.id and mi["definition"] == dn["definition"]
    for o in dn["peaks"]:
        assert {k: v + 0.0 for k, v in mi["peaks"][o].items() if v is not None} == \
            {k: v + 0.0 for k, v in dn["peaks"][o].items() if v is not None}
        assert mi["correlated"][o] == dn["correlated"][o]
    for st, hs in dn["hulls"].items():
        for pair, (hx, hy) in hs.items():
            mx, my = mi["hulls"][st][pair]
            assert sorted(zip(mx, my)) == sorted(zip(hx, hy))
    with pytest.raises(ValueError):
        mirror_gust_result(dn, dnc.definition)


def test_cases_csv_lists_speed_of_sound_and_mach(tiny):
    from epw_mmae.atmosphere import isa_speed_of_sound
    _, cases = tiny
    for c in cases:
        d = c.definition
        if d["type"] in ("gust", "turbulence"):
            assert d["a_inf"] == isa_speed_of_sound(d["altitude_m"])
            assert d["M"] == pytest.approx(d["V_TAS"] / d["a_inf"], rel=1e-15)


def test_gust_history_against_lsim_of_the_continuous_gust(tiny):
    """The stepped response (held midpoint samples) against scipy's lsim with
    every delayed strip channel fed the exact continuous 1-cos gust (0.5 ms
    grid): within 1 % of each output's peak at h = 10 ms, and the error is of
    second order in h (halving h divides it by about 4; more than 2.5 asked,
    which a first-order error, 2, cannot meet).
    The holding of midpoint samples is the only approximation."""
    from scipy import signal

    _camp, cases = tiny
    c = _gust(cases, "up", 20.0)
    d = {**c.definition, "step": 0.01}      # the order of the error, at the steps named
    sys_ = _system(d, None, "flight")[0]["sys"]
    names = [f"{s}.{k}" for s in d["stations"] for k in COMPONENTS]
    check = ["outer.pylon_root.M_x", "outer.pylon_root.M_z", "outer.pylon_root.F_y",
             "wing_root.M_x", "wing_root.M_z", "inner.wing_section.M_y"]
    rows = [sys_.index("output", o) for o in check]
    t10, _, Y10, _ = gust_history(d)
    Y5 = gust_history({**d, "step": 0.005})[2]
    tf = np.arange(round(t10[-1] / 5e-4) + 1) * 5e-4
    U = np.zeros((tf.size, len(sys_.input_source)))
    for j in range(len(sys_.input_source)):
        U[:, j] = epw_inputs.one_minus_cosine_gust(
            d["V_TAS"] * (tf - sys_.input_delays[j] - d["t0"]), d["H"], d["U_ds_TAS"])
    _, y, _ = signal.lsim((sys_.A, sys_.B, sys_.C[rows], sys_.D[rows]), U, tf)
    for k, o in enumerate(check):
        ref10, ref5 = y[::20, k], y[::10, k]
        peak = np.abs(ref10).max()
        e10 = np.abs(Y10[:, names.index(o)] - ref10).max()
        e5 = np.abs(Y5[:ref5.size, names.index(o)] - ref5).max()
        assert e10 <= 1e-2 * peak, o
        assert e10 / e5 > 2.5, o


# --------------------------------------------------------------------------
# envelope logic on synthetic results
# --------------------------------------------------------------------------

def _fake(case_ids_values, stations=("s",)):
    """Results where every component of case k peaks at +v_k and -v_k/2."""
    cases, results = [], {}
    for cid, v in case_ids_values:
        defn = {"type": "gust", "mount": "m"}
        cases.append(Case(cid, defn, f"case {cid}"))
        peaks, corr = {}, {}
        for s in stations:
            for i, comp in enumerate(COMPONENTS):
                o = f"{s}.{comp}"
                peaks[o] = {"max": v * (i + 1), "t_max": 1.0, "min": -0.5 * v * (i + 1),
                            "t_min": 2.0}
                corr[o] = {"station": s, "max": [v * 10 + i] * 6, "min": [-v] * 6}
        results[cid] = {"peaks": peaks, "correlated": corr, "stable": True}
    return cases, results


def test_envelope_and_critical_cases_on_known_results():
    cases, results = _fake([("a", 1.0), ("b", 3.0), ("c", 2.0), ("u", 9.0)])
    results["u"]["stable"] = False          # an unstable case is left out
    env = envelope(cases, results, ["s"], "m")
    for e in env:
        i = COMPONENTS.index(e["component"])
        assert e["case"] == "b"
        assert e["value"] == (3.0 * (i + 1) if e["bound"] == "max" else -1.5 * (i + 1))
        assert e["correlated"] == ([30.0 + i] * 6 if e["bound"] == "max" else [-3.0] * 6)
    crit = critical_cases(cases, results, env, 10, "m")
    assert [d["case"] for d in crit] == ["b", "c", "a"]
    assert crit[0]["n_set"] == 12 and crit[1]["n_set"] == 0
    assert crit[1]["criticality"] == pytest.approx(2.0 / 3.0)
    assert crit[2]["criticality"] == pytest.approx(1.0 / 3.0)


# --------------------------------------------------------------------------
# turbulence and taxi cases
# --------------------------------------------------------------------------

def test_turbulence_case_against_a_long_simulated_record(tiny):
    """Ā, ρ and the design ellipse of a turbulence case against a simulated
    record: a periodic von Kármán gust (random phases, deterministic
    amplitudes, one period of 200 s, unit RMS) through the same state space,
    the second period used.  Over a whole period of the steady state the
    sample covariance is the harmonic sum of Re(H_x H_y*) Φ ΔΩ, so the only
    differences left are the grid (the campaign's 0.01 Hz trapezoid against
    the 0.005 Hz harmonics) and the input hold at h = 5 ms (|sinc(f h)|² > 0.99
    below 6 Hz): 1.5 % on the RMS, 0.01 on ρ.  The time fraction inside the
    1-σ ellipse is 1 − e^(−1/2) = 0.393 for a Gaussian process; the record's
    estimate has a standard error of about 0.025 (200 s, correlation time
    ~0.5 s): within 0.05."""
    from epw_mmae.stepping import DiscreteStepper

    from harness.welch import periodic_at as _periodic_at

    _camp, cases = tiny
    c = next(k for k in cases if k.type == "turbulence" and k.mount == "original"
             and k.definition["flight_point"] == "SL")
    d = c.definition
    res = run_case(d)
    sys_ = _system(d, None, "flight")[0]["sys"]
    st, a, b = "outer.pylon_root", "M_x", "M_z"
    ia, ib = COMPONENTS.index(a), COMPONENTS.index(b)
    C = np.array(res["cov"][st])
    Ax, Ay = math.sqrt(C[ia, ia]), math.sqrt(C[ib, ib])
    rho = C[ia, ib] / (Ax * Ay)
    assert res["rms"][f"{st}.{a}"] == pytest.approx(Ax, rel=1e-12)
    V, h, Tp = d["V_TAS"], 0.005, 200.0
    N = round(Tp / h)
    prof = epw_inputs.synthesize_profile(lambda Om: epw_inputs.von_karman_psd(Om, d["scale"], 1.0),
                                         V * Tp, V * h, np.random.default_rng(11))
    t = np.arange(2 * N) * h
    w = _periodic_at(prof.x, prof.z, V * (t + 0.5 * h))
    stp = DiscreteStepper(sys_, ("gust.w_y",))
    rows = [sys_.index("output", f"{st}.{a}"), sys_.index("output", f"{st}.{b}")]
    Y = np.empty((2 * N, 2))
    u = [0.0]
    for k in range(2 * N):
        u[0] = float(w[k])
        stp.step(u, h)
        Y[k] = stp.outputs(u)[rows]
    Ys = Y[N:]
    sx, sy = Ys.std(axis=0)
    r_rec = float(np.corrcoef(Ys.T)[0, 1])
    # the von Karman PSD of unit RMS above 1/Tp: the harmonics below it, missing
    # from the record, carry 1 % of the gust variance but load nothing
    assert sx == pytest.approx(Ax, rel=0.015)
    assert sy == pytest.approx(Ay, rel=0.015)
    assert r_rec == pytest.approx(rho, abs=0.01)
    # the design ellipse for U_sigma = 1 m/s (the record's) and the record
    ex, _ey = design_ellipse(Ax, Ay, rho, 1.0)
    assert ex.max() == pytest.approx(sx, rel=0.015)
    X, Z = Ys[:, 0] / Ax, Ys[:, 1] / Ay
    inside = np.mean((X * X - 2 * rho * X * Z + Z * Z) / (1 - rho * rho) <= 1.0)
    assert inside == pytest.approx(1.0 - math.exp(-0.5), abs=0.05)
    # the design values of the case: U_sigma A-bar and the correlated U_sigma rho A_y
    p = res["peaks"][f"{st}.{a}"]
    assert p["max"] == pytest.approx(d["U_sigma_TAS"] * Ax, rel=1e-12)
    assert res["correlated"][f"{st}.{a}"]["max"][ib] == pytest.approx(
        d["U_sigma_TAS"] * rho * Ay, rel=1e-12)


def test_turbulence_and_taxi_cases_agree_with_the_model_statistics(tiny):
    """The campaign's own integrals against epw_mmae.frequency's statistics
    on the same grids (turbulence_response, runway_response)."""
    _, cases = tiny
    c = next(k for k in cases if k.type == "turbulence")
    res = run_case(c.definition)
    sys_ = _system(c.definition, None, "flight")[0]["sys"]
    f = np.linspace(0.0, c.definition["f_max"], c.definition["n_f"] + 1)
    outs = ["outer.pylon_root.M_x", "wing_root.M_z", "inner.wing_section.F_y"]
    st = turbulence_response(sys_, c.definition["V_TAS"], outs, f_hz=f[1:])
    for o, A in zip(outs, st.A_bar):
        assert res["rms"][o] == pytest.approx(A, rel=2e-3)      # [0, f_1] interval: < 0.2 %
    x = next(k for k in cases if k.type == "taxi")
    rx = run_case(x.definition)
    entry, model = _system(x.definition, None, "ground")
    fg = np.linspace(x.definition["f_min"], x.definition["f_max"], x.definition["n_f"])
    sr = runway_response(entry["sys"], x.definition["V"], outs, x.definition["A"],
                         model.aircraft.wheelbase, f_hz=fg)
    for o, s in zip(outs, sr.rms):
        assert rx["rms"][o] == pytest.approx(s, rel=1e-9)
        assert rx["peaks"][o]["max"] == pytest.approx(x.definition["k_sigma"] * s, rel=1e-9)


# --------------------------------------------------------------------------
# a serial campaign: files, resume, edits, a damaged file
# --------------------------------------------------------------------------

def _written(out):
    lines = [json.loads(ln) for ln in (out / cmp.LOG_NAME).read_text().splitlines()]
    return [ln["id"] for ln in lines if ln["event"] == "written"]


def test_serial_campaign_resumes_and_recomputes_only_what_changed(tmp_path):
    f = tiny_campaign(tmp_path)
    out = tmp_path / "out"
    r1 = cmp.run_campaign(f, out, serial=True, progress=False, fmu_check=False, plots=False)
    n = n_tiny_cases()
    assert r1["n_cases"] == n and r1["n_computed"] == n and r1["n_reused"] == 0
    assert len(list((out / "cases").glob("*.json"))) == n
    for name in ("campaign.md", "envelope.csv", "critical_cases.csv", "cases.csv",
                 "campaign.json"):
        assert (out / name).is_file(), name
    header = (out / "cases.csv").read_text().splitlines()[0].split(",")
    assert "a [m/s]" in header and "M" in header
    # the down gusts were mirrored from their up twins, not run
    res = [json.loads(p.read_text()) for p in (out / "cases").glob("*.json")]
    downs = [r for r in res if r["definition"].get("direction") == "down"]
    assert downs and all("mirrored_from" in r for r in downs)
    md = (out / "campaign.md").read_text()
    assert "potato/potato_outer.pylon_root_M_x-M_z.csv" in md
    assert "## The 1-g state" in md and "## Envelopes: 1 g + increment" in md
    # envelope.csv: the total load, its 1-g part and its increment (issue 22 item 2)
    import csv
    rows = list(csv.DictReader((out / "envelope.csv").open(encoding="utf-8")))
    assert rows and {"value", "one_g", "increment"} <= set(rows[0])
    for row in rows:            # each written to 10 digits
        g, inc = float(row["one_g"]), float(row["increment"])
        assert abs(float(row["value"]) - (g + inc)) <= 2e-9 * (abs(g) + abs(inc)) + 1e-9
    wr = {(row["bound"], row["component"]): row for row in rows
          if row["station"] == "wing_root" and row["mount"] == "original"}
    assert float(wr[("max", "M_x")]["one_g"]) > 0.0      # the lift bends the wing up
    # a rerun computes nothing
    r2 = cmp.run_campaign(f, out, serial=True, progress=False, fmu_check=False, plots=False)
    assert r2["n_computed"] == 0 and r2["n_reused"] == n
    assert r2["envelope"] == r1["envelope"]
    # a damaged result (as a crash mid-write would leave without the atomic
    # rename) and a stray temporary file: only that case is computed again
    victim = next((out / "cases").glob("*.json"))
    victim.write_text(victim.read_text()[:100])
    (out / "cases" / ".x.json.tmp-1-abc").write_text("{")
    r3 = cmp.run_campaign(f, out, serial=True, progress=False, fmu_check=False, plots=False)
    assert r3["written"] == [victim.stem]
    assert not list((out / "cases").glob(".*.tmp-*"))
    # an edited campaign: only the cases of the new gradient
    g = tiny_campaign(tmp_path, gradients=(20.0, 45.0), name="edited.toml")
    r4 = cmp.run_campaign(g, out, serial=True, progress=False, fmu_check=False, plots=False)
    assert r4["n_computed"] == 8 and r4["n_reused"] == n - 8
    w = _written(out)
    assert len(w) == n + 1 + 8 and len(set(w)) == n + 8


def test_cli_check_and_errors(tmp_path, capsys):
    from harness.__main__ import main

    f = tiny_campaign(tmp_path)
    assert main(["campaign", str(f), "--check", "--out", str(tmp_path / "o")]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["n_cases"] == n_tiny_cases() and out["gust"] == 16
    bad = tmp_path / "bad.toml"
    bad.write_text(f.read_text().replace('speed = "EAS"', 'speed = "Mach"', 1)
                   .replace("n_f = 1500", "n_f = 5"))
    assert main(["campaign", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "2 problem(s)" in err and "flight_points[0].speed: 'Mach'" in err \
        and "turbulence.n_f: 5 is out of range" in err


# --------------------------------------------------------------------------
# the FMU spot-check
# --------------------------------------------------------------------------

def test_fmu_spot_check_of_gust_cases(tiny, tmp_path_factory):
    """Gust cases through the built FMU (fmpy) equal the model's runs for
    every load output the FMU exports."""
    pytest.importorskip("fmpy")
    pytest.importorskip("pythonfmu")
    from harness import fmu_run

    camp, cases = tiny
    fmu = fmu_run._build_module().build(tmp_path_factory.mktemp("fmu_campaign"))
    chosen = [_gust(cases, "up", 60.0, "FL200", "fig1"), _gust(cases, "down", 20.0)]
    rows = cmp.fmu_spot_check(camp, chosen, fmu=fmu)
    from fmpy import read_model_description
    exported = {v.name for v in read_model_description(str(fmu)).modelVariables
                if v.causality == "output"}
    for r in rows:
        want = [f"{s}.{k}" for s in camp.stations for k in COMPONENTS
                if f"{s}.{k}" in exported]
        assert r["outputs"] == want and len(want) >= len(camp.stations)   # M_x at least
        assert r["worst"] < 1e-6 and r["passed"]


def test_short_gust_resolved_by_40_steps():
    """Issue 22, item 3: the campaign's step gives the shortest gust (H = 9 m
    at FL300, 2H/V = 0.079 s) at least 40 steps, and its pylon-root peaks are
    within 0.5 % of those of a 10x finer step (the campaign's old 0.01 s step
    was 11 % low on the inner pylon's M_z)."""
    from harness.campaign.schema import MIN_STEPS_PER_GUST, gust_step
    from harness.campaign.spec import default_campaign_path
    camp = load_campaign(default_campaign_path())
    cases = expand_cases(camp)
    for c in cases:
        if c.type == "gust":
            d = c.definition
            assert 2.0 * d["H"] / d["V_TAS"] / d["step"] >= MIN_STEPS_PER_GUST * (1 - 1e-12)
            assert d["step"] <= camp.gust.step
    assert gust_step(0.01, 107.0, 150.0) == 0.01
    c = next(c for c in cases if c.type == "gust" and c.definition["flight_point"] == "FL300-VC"
             and c.definition["H"] == min(camp.gust.gradients) == 9.0
             and c.definition["direction"] == "up" and c.definition["fuel_fraction"] == 0.0
             and c.mount == "original")
    d = {**c.definition, "record_after": 1.0}

    def pylon_peaks(step):
        _, _, Y, _ = gust_history({**d, "step": step})
        names = [f"{s}.{k}" for s in d["stations"] for k in COMPONENTS]
        return {n: float(np.abs(Y[:, j]).max()) for j, n in enumerate(names) if "pylon" in n}
    fine, got = pylon_peaks(d["step"] / 10.0), pylon_peaks(d["step"])
    assert len(got) == 12
    for n in fine:
        assert got[n] == pytest.approx(fine[n], rel=5e-3), n


# --------------------------------------------------------------------------
# what a worker writes and returns, the envelope fed from records, plots kept
# --------------------------------------------------------------------------

def test_worker_writes_its_results_where_it_sees_the_folder(tiny, tmp_path):
    """A task (the Dask path's function, run here in-process) writes each
    result file, its down-gust mirror's too, when it reads the driver's probe
    in the folder; else it returns the files' texts (no shared file system).
    Either way it returns each case's record, the numbers of its file."""
    from harness.campaign import run as run_mod
    from harness.campaign.post import case_record

    _, cases = tiny
    up, down = _gust(cases, "up", 20.0), _gust(cases, "down", 20.0)
    folder = tmp_path / "cases"
    folder.mkdir()
    args = ([up.definition], None, [[down.definition]], True, str(folder))
    items = run_mod.run_task(run_mod._Task(*args, "tok-no-probe"))      # no probe: texts
    assert [i["id"] for i in items] == [up.id, down.id]
    assert all("text" in i and "file" not in i for i in items)
    assert not list(folder.glob("*.json"))
    (folder / f"{run_mod.PROBE_PREFIX}tok1").write_text("tok1", encoding="utf-8")
    items2 = run_mod.run_task(run_mod._Task(*args, "tok1"))
    assert all(i.get("file") and "text" not in i for i in items2)
    for it, old in zip(items2, items):
        res = cmp.read_result(folder / f"{it['id']}.json", it["id"])
        assert res is not None
        ref = json.loads(old["text"])
        for k in ("peaks", "correlated", "hulls", "one_g"):
            assert res[k] == ref[k], k
        rec = case_record(res)
        for k in ("P", "corr", "one_g"):
            assert np.array_equal(it["record"][k], rec[k], equal_nan=True), k
        assert it["record"]["hulls"].keys() == rec["hulls"].keys()
        assert all(np.array_equal(it["record"]["hulls"][h], rec["hulls"][h])
                   for h in rec["hulls"])
    assert items2[1]["mirrored_from"] == up.id
    assert not list(folder.glob(".*.json.tmp-*"))


def test_potato_plots_drawn_only_when_their_content_changes(tmp_path, monkeypatch):
    from harness.campaign import post

    f = tiny_campaign(tmp_path, gradients=(20.0,), two_mounts=False)
    out = tmp_path / "out"
    drawn = []
    real = post.plot_potato
    monkeypatch.setattr(post, "plot_potato", lambda p, *a, **k: drawn.append(p.name)
                        or real(p, *a, **k))
    r1 = cmp.run_campaign(f, out, serial=True, progress=False, fmu_check=False)
    pngs = sorted(p["png"] for p in r1["potatoes"])
    assert len(drawn) == len(pngs) > 0 and all((out / p).is_file() for p in pngs)
    drawn.clear()
    cmp.run_campaign(f, out, serial=True, progress=False, fmu_check=False)
    assert drawn == []                                  # nothing changed: none drawn
    victim = out / pngs[0]
    victim.unlink()                                     # a figure gone: that one drawn
    cmp.run_campaign(f, out, serial=True, progress=False, fmu_check=False)
    assert drawn == [victim.name]
    drawn.clear()
    csvs = {p.name: p.read_text() for p in (out / "potato").glob("*.csv")}
    g = tiny_campaign(tmp_path, gradients=(20.0, 60.0), two_mounts=False, name="more.toml")
    cmp.run_campaign(g, out, serial=True, progress=False, fmu_check=False)
    assert drawn                                        # more gusts: hulls changed
    for png in pngs:                    # a figure kept shows the same hulls as before
        name = png.split("/")[-1]
        if name not in drawn:
            csv_name = name[:-len(".png")] + ".csv"
            assert (out / "potato" / csv_name).read_text() == csvs[csv_name], name
