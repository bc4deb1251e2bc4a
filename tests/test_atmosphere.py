"""Flight at altitude (issue 22, items 1 and 5): the ISA atmosphere against its
tables, the Mach number of the lift slopes from the speed of sound a_inf, the
Mach limits, and the gust delays measured to each strip's leading edge."""

import math
import re
from pathlib import Path

import numpy as np
import pytest
from epw_mmae import atmosphere, build_structural_model, example_aircraft, limits
from epw_mmae.aero.layout import half_chord_sweep
from epw_mmae.aircraft import AircraftError
from epw_mmae.statespace import build_model

ROOT = Path(__file__).resolve().parents[1]

# ICAO Doc 7488 / US Standard Atmosphere 1976, geopotential altitude [m]:
# T [K], rho [kg/m3], a [m/s] as tabulated (5 significant figures)
ISA_TABLE = {0.0: (288.15, 1.2250, 340.29), 5000.0: (255.65, 0.73612, 320.53),
             11000.0: (216.65, 0.36392, 295.07), 15000.0: (216.65, 0.19367, 295.07)}


@pytest.mark.parametrize("h", sorted(ISA_TABLE))
def test_isa_against_the_tables(h):
    T, rho, a = ISA_TABLE[h]
    assert atmosphere.isa_temperature(h) == pytest.approx(T, abs=0.005)
    assert atmosphere.isa_density(h) == pytest.approx(rho, rel=5e-5)
    assert atmosphere.isa_speed_of_sound(h) == pytest.approx(a, abs=0.005)
    assert atmosphere.isa(h) == (atmosphere.isa_density(h), atmosphere.isa_speed_of_sound(h))


def test_isa_refuses_altitudes_out_of_range():
    for h in (-1.0, 20001.0, math.nan):
        with pytest.raises(ValueError, match="altitude"):
            atmosphere.isa(h)


def test_default_speed_of_sound_is_isa_sea_level():
    assert limits.A_INF_DEFAULT == pytest.approx(atmosphere.isa_speed_of_sound(0.0), abs=0.005)


def test_campaign_uses_the_model_atmosphere():
    from harness.campaign import spec
    assert spec.isa_density is atmosphere.isa_density
    assert spec.isa_speed_of_sound is atmosphere.isa_speed_of_sound


@pytest.fixture(scope="module")
def ac():
    return example_aircraft()


@pytest.fixture(scope="module")
def sm(ac):
    return build_structural_model(ac, "flight")


def _helmbold_pg(A, M, sweep_half):
    """The closed form, written out here: a = 2πA / [2 + √(4 + A²β²(1 + tan²Λ/β²))],
    β = √(1 − M²) (Prandtl-Glauert), section slope 2π."""
    beta2 = 1.0 - M * M
    t2 = math.tan(sweep_half) ** 2
    return 2.0 * math.pi * A / (2.0 + math.sqrt(4.0 + A * A * beta2 * (1.0 + t2 / beta2)))


def test_fl300_lift_slope_is_helmbold_prandtl_glauert_at_its_mach(ac, sm):
    """Done-criterion of issue 22: the campaign's FL300 point (9144 m, V_C =
    140 m/s EAS) is M 0.755 with the ISA speed of sound, and the wing strips'
    lift slope is Helmbold with Prandtl-Glauert there to 1e-12."""
    h = 9144.0
    rho, a = atmosphere.isa(h)
    V = 140.0 * math.sqrt(atmosphere.RHO0 / rho)          # EAS -> TAS
    M = V / a
    assert round(M, 3) == 0.755
    model = build_model(ac, "flight", V=V, rho=rho, a_inf=a, structural=sm)
    assert model.a_inf == a
    w = ac.wing
    A = 2 * w.semi_span ** 2 / w.chord.integral(0.0, 1.0, n=401) / w.semi_span
    expected = _helmbold_pg(A, M, half_chord_sweep(w))
    st = model.strips.strips
    wing = np.array([n.startswith("wing.") for n in model.strips.names])
    slope3d = st.cla[wing] * st.cos_sweep[wing]       # the strips' 3-D slope (section / cos Λ)
    assert np.all(np.abs(slope3d - expected) <= 1e-12 * expected)
    # the sea-level speed of sound at the same V (the old model) is M 0.673 and 5 % less
    sea = build_model(ac, "flight", V=V, rho=rho, structural=sm).strips.strips
    old = float(sea.cla[wing][0] * sea.cos_sweep[wing][0])
    assert old == pytest.approx(_helmbold_pg(A, V / limits.A_INF_DEFAULT, half_chord_sweep(w)),
                                rel=1e-12)
    assert 0.04 < 1.0 - old / expected < 0.07


def test_mach_limit_refused_with_v_a_and_m(ac, sm):
    a = atmosphere.isa_speed_of_sound(11000.0)
    with pytest.raises(AircraftError) as exc:
        build_model(ac, "flight", V=330.0, rho=0.36, a_inf=a, structural=sm)
    text = "; ".join(exc.value.problems)
    assert "330" in text and f"{a:g}" in text and "M = V / a_inf" in text and "0.95" in text
    assert limits.check_mach(0.949 * a, a) == []
    assert limits.check_mach(0.95 * a, a) != []
    assert "a_inf" in limits.check_mach(100.0, 100.0)[0]          # below A_INF_MIN
    assert limits.mach_warning(0.8 * 300.0, 300.0) is None
    assert "0.8" in limits.mach_warning(0.81 * 300.0, 300.0)


def test_python_fmu_configuration_warns_above_mach_08():
    from epw_mmae import component, interface
    from epw_mmae.statespace import mount_parameter_names
    vs = interface.fmu_variables(example_aircraft())
    start = {v.name: v.start for v in vs}
    params = {v.name: v.start for v in vs if v.causality == "parameter"}
    a_inf = next(v for v in vs if v.name == "a_inf")
    assert (a_inf.unit, a_inf.start, a_inf.min, a_inf.max) == \
        ("m/s", limits.A_INF_DEFAULT, limits.A_INF_MIN, limits.A_INF_MAX)
    mount = [start[n] for n in mount_parameter_names(interface.ENGINES)]
    with pytest.raises(component.ConfigurationError) as exc:
        component.configure({**params, "V": 290.0, "a_inf": 295.07}, mount, vs)
    assert any("290 / 295.07" in p for p in exc.value.problems)
    cfg = component.configure({**params, "V": 250.0, "a_inf": 295.07, "rho": 0.36}, mount, vs)
    assert sum("Mach number" in n for n in cfg.notes) == 1


def test_native_fmu_warns_at_the_same_mach():
    text = (ROOT / "fmu_src" / "native" / "epw_fmi2.c").read_text()
    m = re.search(r"#define MACH_WARN ([0-9.]+)", text)
    assert m and float(m.group(1)) == limits.MACH_WARN


def test_gust_delay_measured_to_the_leading_edge(ac, sm):
    """Each strip's delay is the nose-to-leading-edge distance / V: a wing
    strip's leading edge is f_ea c ahead of its elastic-axis point, a
    nacelle's L/2 ahead of its centre of mass."""
    V = 150.0
    model = build_model(ac, "flight", V=V, rho=1.225, structural=sm)
    s = model.system()
    d = dict(zip(s.input_names, s.input_delays))
    st, names = model.strips.strips, model.strips.names
    w = ac.wing
    eta0 = w.side_of_body / w.semi_span
    d_eta = (1.0 - eta0) / w.n_strips
    for i, n in enumerate(names):
        if n.startswith("wing.strip"):
            k = int(n[len("wing.strip"):])
            eta = eta0 + (k + 0.5) * d_eta
            x_le = model.strips.points[i][0] + float(w.ea_chord_fraction(eta)) * float(w.chord(eta))
            assert d[f"gust.w_y@{n}"] == pytest.approx(max(-x_le, 0.0) / V, rel=1e-12, abs=1e-15)
            # a quarter chord (streamwise) earlier than the old quarter-chord delay
            x_qc = x_le - 0.25 * float(w.chord(eta))
            assert -x_qc / V - d[f"gust.w_y@{n}"] == pytest.approx(0.25 * float(w.chord(eta)) / V,
                                                                    rel=1e-9)
        elif n.endswith("nacelle.horizontal"):
            e = ac.engine(n.split(".")[0])
            x_le = e.cm[0] + 0.5 * e.nacelle_length
            assert d[f"gust.w_y@{n}"] == pytest.approx(max(-x_le, 0.0) / V, rel=1e-12)
    assert np.all(st.x_gust > 0.0)


def test_cs25_gust_of_the_gust_study_is_tas():
    """Issue 22, item 5: ``harness gust --amplitude cs25`` feeds U_ds (EAS)
    as TAS, U_ref F_g (H/107)^(1/6) √(ρ₀/ρ): equal at sea level, 1/√σ larger
    at FL300."""
    from harness.studies.gust import design_gust_tas
    rho = atmosphere.isa_density(9144.0)
    U_ref = 13.41 + (6.36 - 13.41) * (9144.0 - 4572.0) / (18288.0 - 4572.0)
    for H in (9.0, 50.0, 107.0):
        eas = U_ref * 0.9 * (H / 107.0) ** (1.0 / 6.0)
        assert design_gust_tas(H, U_ref, 0.9, rho) == pytest.approx(
            eas * math.sqrt(1.225 / rho), rel=1e-12)
        assert design_gust_tas(H, 17.07, 1.0, 1.225) == pytest.approx(
            17.07 * (H / 107.0) ** (1.0 / 6.0), rel=1e-12)


@pytest.mark.parametrize("h", [0.0, 3000.0, 9144.0, 11000.0, 15000.0, 20000.0])
def test_altitude_of_density_inverts_the_isa(h):
    rho = atmosphere.isa_density(h)
    assert atmosphere.isa_altitude_of_density(rho) == pytest.approx(h, abs=1e-6)
    assert atmosphere.isa_altitude_of_density(atmosphere.RHO0) == 0.0
    for bad in (1.3, 0.05, math.nan):
        with pytest.raises(ValueError, match="rho"):
            atmosphere.isa_altitude_of_density(bad)
