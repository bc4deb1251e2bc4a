"""The CS 25.335 design speeds (epw_mmae.speeds, issue 22 item 4) and the
campaign's speed range.

Known answers used:

- V_C and V_D at altitude: the smaller of the EAS and the Mach number's EAS,
  a √(ρ/ρ₀) M, with the ISA table's density and temperature;
- V_B of CS 25.335(d) in the rule's own units (knots, ft/s, lb/ft², slug/ft³,
  its constant 498), converted back to m/s: an independent evaluation of the
  SI form;
- the flight mass against the structural model's rigid-body mass;
- U_ref: 1 up to V_C, 1/2 at V_D, linear between (CS 25.341(a)(5)).
"""

from __future__ import annotations

import dataclasses
import math

import pytest
from epw_mmae import build_structural_model
from epw_mmae.aero.layout import wing_lift_slope
from epw_mmae.aircraft import (
    AircraftError,
    example_aircraft,
    example_path,
    parse_aircraft,
    with_overrides,
)
from epw_mmae.datafile import tomllib
from epw_mmae.speeds import (
    design_speed_eas,
    dive_speed_tas,
    flight_mass,
    gust_speed_vb,
    reference_gust_factor,
)

from harness.campaign.spec import CampaignError, expand_cases, load_campaign, parse_campaign

KT = 1852.0 / 3600.0          # [m/s] per knot
FT = 0.3048                   # [m]
LBF = 4.4482216152605         # [N]
SLUG_FT3 = 515.378818         # [kg/m3] per slug/ft3


def test_cruise_and_dive_speed_at_altitude():
    ac = example_aircraft()
    sp = ac.speeds
    R = 287.05287
    rho, T = 0.458312, 228.714        # ISA at 9144 m (30,000 ft), ICAO table
    a = math.sqrt(1.4 * R * T)
    assert design_speed_eas(ac, "VC", 9144.0) == pytest.approx(
        sp.M_C * a * math.sqrt(rho / 1.225), rel=5e-5)
    assert design_speed_eas(ac, "VD", 9144.0) == pytest.approx(
        sp.M_D * a * math.sqrt(rho / 1.225), rel=5e-5)
    assert design_speed_eas(ac, "VC", 0.0) == sp.V_C
    assert design_speed_eas(ac, "VD", 4572.0) == sp.V_D


def test_dive_speed_as_a_true_airspeed_at_a_density():
    """V_D as the TAS of the flutter margin (CS 25.629(b)(1), at constant
    altitude): the EAS at sea level, V_D,EAS √(ρ₀/ρ) where V_D rules, M_D a
    where M_D rules (9144 m); the tuning's V_D is this one."""
    from epw_mmae.atmosphere import isa

    from harness.studies.tune import DEFAULT_V_D, design_dive_speed

    ac = example_aircraft()
    sp = ac.speeds
    assert dive_speed_tas(ac, 1.225) == sp.V_D
    rho, a = isa(4572.0)
    assert dive_speed_tas(ac, rho) == pytest.approx(sp.V_D * math.sqrt(1.225 / rho), rel=1e-9)
    rho, a = isa(9144.0)
    assert dive_speed_tas(ac, rho) == pytest.approx(sp.M_D * a, rel=1e-9)
    v, src = design_dive_speed(ac, 1.225)
    assert v == sp.V_D and "[speeds]" in src
    assert design_dive_speed(ac, 1.225, 240.0) == (240.0, "given (--V-D)")
    bare = dataclasses.replace(ac, speeds=None)
    v, src = design_dive_speed(bare, 1.225)
    assert v == DEFAULT_V_D and "no [speeds]" in src


def test_vb_of_cs25_335d_in_the_rules_units():
    ac = with_overrides(example_aircraft(), fuel_fraction=0.5)
    sp = ac.speeds
    m = flight_mass(ac)
    sm = build_structural_model(ac)
    assert m == pytest.approx(sm.forms.mass, rel=1e-12)
    for h, rho_ratio in ((0.0, 1.0), (4572.0, 0.629235)):
        rho = 1.225 * rho_ratio
        V_C = design_speed_eas(ac, "VC", h)
        a_inf = math.sqrt(1.4 * 287.05287 * (288.15 - 0.0065 * h))
        a = wing_lift_slope(ac.wing, V_C / math.sqrt(rho_ratio) / a_inf)
        S = ac.wing.chord.integral(0.0, 1.0, n=401) * ac.wing.semi_span
        # the rule: w [lb/ft2], V_C [kt], U_ref [ft/s], rho [slug/ft3], c [ft], g [ft/s2]
        w = m * ac.gravity / LBF / (S / FT ** 2)
        c = S / ac.wing.semi_span / FT
        mu = 2.0 * w / (rho / SLUG_FT3 * c * a * ac.gravity / FT)
        K_g = 0.88 * mu / (5.3 + mu)
        U_ref = (17.07 + (13.41 - 17.07) * h / 4572.0) / FT
        rho0 = 1.225 / SLUG_FT3                                            # [slug/ft3]
        V_S1 = math.sqrt(2.0 * w / (rho0 * sp.CL_max)) * FT / KT           # [kt EAS]
        # the rule's 498 is 2 / (rho0 [slug/ft3] * 1.6878 ft/s per kt) = 498.5, rounded
        k498 = 2.0 / (rho0 * KT / FT)
        assert k498 == pytest.approx(498.0, abs=0.6)
        V_B = V_S1 * math.sqrt(1.0 + K_g * U_ref * (V_C / KT) * a / (k498 * w)) * KT
        assert gust_speed_vb(ac, sp, h, m) == pytest.approx(min(V_B, V_C), rel=1e-6)
        # with the rounded 498: 3e-4 apart
        V_B498 = V_S1 * math.sqrt(1.0 + K_g * U_ref * (V_C / KT) * a / (498.0 * w)) * KT
        assert gust_speed_vb(ac, sp, h, m) == pytest.approx(V_B498, rel=5e-4)
        assert design_speed_eas(ac, "VB", h, m) == gust_speed_vb(ac, sp, h, m)
    # heavier: a higher V_B (V_S1 grows faster than the gust term falls)
    light = with_overrides(ac, fuel_fraction=0.0)
    assert gust_speed_vb(light, sp, 0.0, flight_mass(light)) < gust_speed_vb(ac, sp, 0.0, m)


def test_reference_gust_factor_between_vc_and_vd():
    assert reference_gust_factor(120.0, 160.0, 200.0) == 1.0
    assert reference_gust_factor(160.0, 160.0, 200.0) == 1.0
    assert reference_gust_factor(180.0, 160.0, 200.0) == 0.75
    assert reference_gust_factor(200.0, 160.0, 200.0) == 0.5


def _speeds_file(**speeds):
    d = tomllib.loads(example_path().read_text(encoding="utf-8"))
    d["speeds"] = speeds
    return d


def test_bad_speeds_table_gives_one_error_naming_each_problem():
    with pytest.raises(AircraftError) as e:
        parse_aircraft(_speeds_file(V_C=160.0, V_D=150.0, M_C=0.8, M_D=0.96), "t")
    text = str(e.value)
    assert "speeds.M_D: 0.96 is out of range" in text
    with pytest.raises(AircraftError) as e:
        parse_aircraft(_speeds_file(V_C=160.0, V_D=150.0, M_C=0.8), "t")
    text = str(e.value)
    assert "speeds.V_D: 150 m/s is not above speeds.V_C = 160 m/s" in text
    assert "speeds.M_C, speeds.M_D: only one given" in text
    assert "speeds.V_B: missing and no speeds.CL_max" in text
    with pytest.raises(AircraftError, match="speeds.V_B: 170 m/s is above speeds.V_C"):
        parse_aircraft(_speeds_file(V_C=160.0, V_D=200.0, V_B=170.0), "t")
    ac = parse_aircraft(_speeds_file(V_C=160.0, V_D=200.0, V_B=120.0), "t")
    assert design_speed_eas(ac, "VB", 0.0) == 120.0
    # the design speeds are no part of the model: its fingerprint ignores them
    assert repr(ac) == repr(example_aircraft())


def test_default_campaign_covers_vb_vc_vd_at_every_altitude():
    camp = load_campaign()
    ac = example_aircraft()
    by_alt = {}
    for f in camp.flight_points:
        by_alt.setdefault(f.altitude, set()).add(f.speed)
        V_C, V_D = design_speed_eas(ac, "VC", f.altitude), design_speed_eas(ac, "VD", f.altitude)
        if f.speed == "VB":
            assert len(f.fuel_fractions) == 1          # one per mass state
            m = flight_mass(with_overrides(ac, fuel_fraction=f.fuel_fractions[0]))
            assert f.V_EAS == design_speed_eas(ac, "VB", f.altitude, m) <= V_C
        assert f.V_EAS == {"VC": V_C, "VD": V_D}.get(f.speed, f.V_EAS)
        assert f.gust_factor == (0.5 if f.speed == "VD" else 1.0)
        assert f.at_VD == (f.speed == "VD")
        assert f.mach < 0.95
    assert by_alt == {0.0: {"VB", "VC", "VD"}, 4572.0: {"VB", "VC", "VD"},
                      9144.0: {"VB", "VC", "VD"}}
    quick = load_campaign(quick=True)
    assert {f.speed for f in quick.flight_points} == {"VB", "VC", "VD"}
    for c in expand_cases(quick):
        d = c.definition
        if c.type == "gust":
            assert d["U_ref_EAS"] == pytest.approx(
                d["U_ref_factor"] * (17.07 + (13.41 - 17.07) * min(d["altitude_m"], 4572) / 4572
                                     if d["altitude_m"] <= 4572 else
                                     13.41 + (6.36 - 13.41) * (d["altitude_m"] - 4572) / 13716),
                rel=1e-12)


def _campaign(V, aircraft_speeds=True, **extra):
    text = (example_path().read_text(encoding="utf-8") if aircraft_speeds else
            example_path().read_text(encoding="utf-8").split("\n[speeds]")[0])
    return text, {"campaign": {"name": "t"},
                  "aircraft_masses": {"MTOW": 392000.0, "MLW": 330000.0, "MZFW": 300000.0,
                                      "Z_mo": 12000.0},
                  "flight_points": [{"name": "p", "altitude": 0.0, "V": V, **extra}]}


def test_campaign_speed_names_and_their_errors(tmp_path):
    text, data = _campaign("VX")
    with pytest.raises(CampaignError, match=r"flight_points\[0\].V: 'VX' is not allowed"):
        parse_campaign(data)
    text, data = _campaign("VD", at_VD=True)
    with pytest.raises(CampaignError, match=r"flight_points\[0\].at_VD: given with V = 'VD'"):
        parse_campaign(data)
    text, data = _campaign("VC", aircraft_speeds=False)
    (tmp_path / "a.toml").write_text(text, encoding="utf-8")
    data["campaign"]["aircraft"] = "a.toml"
    with pytest.raises(CampaignError, match=r"needs the aircraft file's \[speeds\] table"):
        parse_campaign(data, base=tmp_path)
    # a speed between V_C and V_D: U_ref interpolated (CS 25.341(a)(5))
    text, data = _campaign(180.0)
    f = parse_campaign(data).flight_points[0]
    assert f.gust_factor == 0.75 and f.speed == "" and not f.at_VD
