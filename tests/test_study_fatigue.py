"""Harness studies 4-7 (taxi, turbulence, fatigue, report) on short cases.

One reduced report (quick settings, a single l-bar point) runs once for the
module; the tests check the properties each study claims:

* the Welch PSD of the FMU's taxi and turbulence responses agrees with the
  model's analytic PSD (seen through the Welch window) within its
  statistical error, band by band and in RMS and N0;
* rainflow counting of the FMU's stress histories agrees with the spectral
  methods within justified bounds (narrow band an upper bound, Dirlik close);
* the report writes summary.json with every required key, finite.

Statistical tolerances: the runs are seeded (deterministic), but the bounds
are those a random run would meet: |z| < 4.5 for every 0.5 Hz band (about
30 bands: a Gaussian exceeds 4.5 sigma with probability 7e-6 each), RMS
within 4 standard errors.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from epw_mmae import example_aircraft, with_overrides
from epw_mmae import inputs as epw_inputs
from epw_mmae.spectral import SpectralMoments
from harness import fatigue_study as fs_mod
from harness.report import REQUIRED_KEYS, TONE_KEYS, results_table, run_report
from harness.taxi import (WelchExpectation, load_profile, runway_spec, taxi_study, welch_dof)


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    summary = run_report(None, out=out, quick=True, progress=False, study_options={
        "turbulence": {"outputs": ("outer.wing_section.M_x", "outer.pylon_root.M_x")},
        "fatigue": {"l_bars": [0.8]},
    })
    return out, summary


def _json(path):
    return json.loads(path.read_text(encoding="utf-8"))


# --------------------------------------------------------------------------
# closed forms of the helpers
# --------------------------------------------------------------------------

def test_welch_expectation_of_white_noise_is_flat():
    """A flat PSD S0 on [f_lo, f_hi] seen through the Hann window is S0 in the
    interior bins (the kernel integrates to one)."""
    we = WelchExpectation(0.01, 512, 1.0, 30.0)
    E = we(np.full(we.nu.size, 2.5))
    interior = (we.f > 2.0) & (we.f < 29.0)
    assert np.allclose(E[interior], 2.5, rtol=2e-3)
    assert np.all(E[we.f < 0.5] < 1e-3)


def test_welch_dof():
    assert welch_dof(512, 512) == pytest.approx(2.0)
    # many Hann segments at 50 % overlap: nu / K -> 2 / (1 + 2 rho_1^2), rho_1 = 1/6
    K = 1 + (512 * 400 - 512) // 256
    assert welch_dof(512 * 400, 512) / K == pytest.approx(2.0 / (1.0 + 2.0 / 36.0), rel=2e-3)


def test_runway_spec_options():
    ac = example_aircraft()
    assert runway_spec(ac, "c").A == pytest.approx(epw_inputs.iso8608_roughness("C"))
    assert runway_spec(ac, 2e-5).A == pytest.approx(2e-5)
    assert runway_spec(ac, None).A == pytest.approx(ac.fatigue.runway_roughness)
    with pytest.raises(ValueError):
        runway_spec(ac, "Z")


def test_profile_file_rejects_bad_data(tmp_path):
    p = tmp_path / "bad.txt"
    p.write_text("distance elevation\n0 0\n1 0.001\n1 0.002\n3 0\n4 0\n")
    with pytest.raises(ValueError, match="increase"):
        load_profile(p, 0.1)


def test_damage_closed_forms():
    """Dirlik tends to the narrow-band damage for a narrow-band stress;
    T = 1 for the same mount; T does not depend on the section modulus."""
    ac = with_overrides(example_aircraft(), fuel_fraction=0.0)
    f = np.linspace(0.01, 20.0, 8000)
    G = np.exp(-0.5 * ((f - 3.0) / 0.01) ** 2) * 1e9          # [N^2 m^2 / Hz]
    d = fs_mod.regime_damage(f, G, ac.fatigue)
    for p in ("lower", "upper"):
        assert d[p]["alpha2"] > 0.999
        assert d[p]["dirlik"] == pytest.approx(d[p]["narrow_band"], rel=0.02)
    per_hour = {"turbulence": d, "taxi": fs_mod.regime_damage(f, 2 * G, ac.fatigue)}
    sv = fs_mod.service_damage(per_hour, ac.fatigue)
    tot = (d["lower"]["dirlik"] * ac.fatigue.turbulence_hours
           + per_hour["taxi"]["lower"]["dirlik"] * ac.fatigue.taxi_hours)
    assert sv["lower"]["dirlik"]["total"] == pytest.approx(tot)
    T = fs_mod.resource_coefficients({"original": sv, "fig1": sv})
    assert T["fig1"]["T_N"] == pytest.approx(1.0) and T["fig1"]["T_V"] == pytest.approx(1.0)
    # a 20 % lower stress PSD: T_N = 1.2^(k/2) whatever the moduli
    sv2 = fs_mod.service_damage({r: fs_mod.regime_damage(f, G_ / 1.2, ac.fatigue) for r, G_ in
                                 (("turbulence", G), ("taxi", 2 * G))}, ac.fatigue)
    T = fs_mod.resource_coefficients({"original": sv, "fig1": sv2})
    assert T["fig1"]["T_N"] == pytest.approx(1.2 ** (ac.fatigue.k_lower / 2), rel=1e-9)
    assert T["fig1"]["T_V"] == pytest.approx(1.2 ** (ac.fatigue.k_upper / 2), rel=1e-9)


def test_wirsching_light_limits():
    assert fs_mod.wirsching_light_factor(1.0, 4.0) == pytest.approx(1.0)
    assert fs_mod.wirsching_light_factor(0.0, 4.0) == pytest.approx(0.926 - 0.033 * 4)
    assert isinstance(SpectralMoments.of(1.0, 1.0, 1.0, 1.0), SpectralMoments)


# --------------------------------------------------------------------------
# the studies, from the reduced report
# --------------------------------------------------------------------------

def test_taxi_welch_psd_agrees_with_analytic(report):
    out, _ = report
    res = _json(out / "taxi" / "taxi.json")
    assert res["case"]["V"] == 10.0 and res["case"]["fuel_fraction"] == 0.0
    for s, r in res["schemes"].items():
        z = np.array([b["z"] for b in r["bands"]])
        assert z.size >= 15, s
        assert np.max(np.abs(z)) < 4.5, (s, r["bands"])
        assert 0.2 < np.mean(z ** 2) < 2.5, s
        assert abs(r["rms_fmu"] / r["rms_analytic"] - 1.0) < 4.0 * r["rms_rel_error"], s
        # crossings counted on the samples: against the sampled-process rate
        assert abs(r["N0_fmu"] / r["N0_analytic_sampled"] - 1.0) < 4.0 * r["N0_rel_error"], s
        assert r["N0_analytic_sampled"] < r["N0_analytic"]
    assert res["schemes"]["fig2"]["mount_source"].startswith("tuned mount file")
    for name in ("taxi_psd.png", "taxi_psd.csv", "taxi_statistics.csv", "taxi_history.npz"):
        assert (out / "taxi" / name).is_file()
    head = (out / "taxi" / "taxi_psd.csv").read_text().splitlines()[0]
    assert "S_welch_fmu_original" in head and "S_analytic_fig2" in head


def test_turbulence_statistics_agree_with_analytic(report):
    out, _ = report
    res = _json(out / "turbulence" / "turbulence.json")
    assert set(res["schemes"]) == {"original", "fig1", "fig2"}
    for s, r in res["schemes"].items():
        if s != "original":
            assert r["mount_source"].startswith("tuned mount file"), s
        for o, v in r["outputs"].items():
            assert v["A_bar"] > 0.0
            assert abs(v["A_bar_fmu"] / v["rms_analytic_input"] - 1.0) < 4.0 * v["rms_rel_error"]
            assert abs(v["N0_fmu"] / v["N0_analytic_sampled"] - 1.0) < 4.0 * v["N0_rel_error"]
            assert v["band_max_abs_z"] < 4.5, (s, o)
    for s, ratios in res["ratios_to_original"].items():
        for o, q in ratios.items():
            assert math.isfinite(q["A_bar"]) and q["A_bar"] > 0.0


def test_rainflow_against_spectral_damage(report):
    """On the FMU's stress histories: the narrow-band damage is an upper bound
    of the rainflow damage of a Gaussian load (Rychlik 1993) and exceeds it
    about by the Wirsching-Light factor; Dirlik is close to rainflow (its
    documented scatter against rainflow simulations is of the order of 10-20 %).
    Each bound widened by 3 standard errors of the rainflow damage (batch
    means of the record)."""
    out, _ = report
    res = _json(out / "fatigue" / "fatigue.json")
    rows = res["rainflow_check"]
    assert {r["regime"] for r in rows} == {"taxi", "turbulence"}
    assert res["rainflow_histories"]["taxi"].endswith("taxi/taxi_history.npz")
    for r in rows:
        e = r["rainflow_rel_error"]
        assert 0.0 < e < 0.5
        nb = r["rainflow_over_narrow_band"]
        assert nb <= 1.0 + 3.0 * e, r
        assert nb >= r["wirsching_light"] * (1.0 - 3.0 * e) - 0.1, r
        assert abs(r["rainflow_over_dirlik"] - 1.0) <= 3.0 * e + 0.2, r
        # the rainflow package counts the same cycles as the model's own counter
        assert r["rainflow_package_over_epw"] == pytest.approx(1.0, rel=1e-6)
        # the record's stress RMS and the PSD's agree
        assert r["rms_stress_history"] == pytest.approx(r["rms_stress_psd"], rel=0.15)


def test_fatigue_resource_coefficients(report):
    out, _ = report
    res = _json(out / "fatigue" / "fatigue.json")
    pts = res["lbar_sweep"]["points"]
    assert [p["l_bar"] for p in pts] == [pytest.approx(0.8)]
    for s in ("fig1", "fig2"):
        for key in ("T_N", "T_V"):
            assert math.isfinite(pts[0]["T"][s][key]) and pts[0]["T"][s][key] > 0.0
        # the lower panel has the flatter S-N curve (k = 4 < 5): for a load
        # reduction the upper panel gains more
        h = res["production"]["headline"]["T"][s]
        if h["T_N"] > 1.0:
            assert h["T_V"] > h["T_N"]
        assert (out / "fatigue" / "mounts" / f"tuned_{s}_lbar0.800.json").is_file()
    assert (out / "fatigue" / "fatigue_fig7.png").is_file()
    lines = (out / "fatigue" / "fatigue_lbar.csv").read_text().splitlines()
    assert lines[0].startswith("l_bar") and len(lines) == 2


def test_report_summary(report):
    out, summary = report
    s = _json(out / "summary.json")
    for k in REQUIRED_KEYS:
        assert k in s, k
        assert isinstance(s[k], float) and math.isfinite(s[k]), k
        assert s[k] == pytest.approx(summary[k])
    assert s["damping_gain_fig1"] > 1.0 and s["damping_gain_fig2"] > 1.0
    # per tone of each engine, the best tone and the robust (worst in the box) gain
    for sch in ("fig1", "fig2", "fig2t"):
        gains = s[f"tone_damping_gains_{sch}"]
        assert gains and all(k.endswith(("(inner)", "(outer)")) for k in gains)
        assert s[f"damping_gain_best_tone_{sch}"] == pytest.approx(max(gains.values()))
        assert s[f"damping_gain_robust_{sch}"] <= s.get(f"damping_gain_{sch}", math.inf) + 1e-12
    for k in TONE_KEYS:
        assert k in s, k
    assert s["afc_tone_reductions_fig2"] and s["afc_tone_reductions_fig2t"]
    assert math.isfinite(s["afc_peak_reduction_fig2t"])
    assert s["resource_gain_lower_fig2t"] > 0.0 and s["resource_gain_upper_fig2t"] > 0.0
    # the README's table is made of summary.json's numbers
    table = results_table(s)
    for sch in ("fig1", "fig2", "fig2t"):
        assert f"×{s[f'damping_gain_{sch}']:.3g}" in table
        assert f"×{s[f'damping_gain_robust_{sch}']:.3g}" in table
    assert f"×{s['afc_peak_reduction_fig2']:.3g}" in table
    md = (out / "report.md").read_text(encoding="utf-8")
    assert "×10 or more" in md and "1.5 ... 5" in md and "+30 %" in md
    assert "Where ours differ" in md and "Two readings of figure 2" in md
    assert "Which reading reproduces which claim" in md
    for sub in ("tune", "gust", "afc", "afc_fig2t", "taxi", "turbulence", "fatigue"):
        assert any((out / sub).glob("*.png")), sub
        assert any((out / sub).glob("*.json")), sub


# --------------------------------------------------------------------------
# a measured runway profile
# --------------------------------------------------------------------------

def test_taxi_with_measured_profile(tmp_path):
    """A profile file (here a synthetic one) drives the FMU; the analytic side
    uses the profile's own PSD, and the RMS agrees within its error."""
    A = epw_inputs.iso8608_roughness("C")
    rng = np.random.default_rng(5)
    prof = epw_inputs.synthesize_profile(lambda Om: epw_inputs.runway_psd(Om, A), 1600.0, 0.05,
                                         rng, omega_min=2 * np.pi * 0.1 / 10.0,
                                         random_amplitude=True)
    path = tmp_path / "runway.csv"
    rows = "\n".join(f"{x:.3f},{z:.6e}" for x, z in zip(prof.x, prof.z + 0.001 * prof.x))
    path.write_text("# synthetic runway\ndistance_m,elevation_m\n" + rows + "\n")
    res = taxi_study(None, out=tmp_path / "taxi", quick=True, profile=path,
                     schemes=("original",), duration=120.0, progress=False)
    assert res["runway"]["profile_file"] == str(path)
    assert res["runway"]["analytic_input_psd"].startswith("Welch PSD of the measured profile")
    r = res["schemes"]["original"]
    # the input PSD is itself an estimate from the same record: a looser bound
    assert abs(r["rms_fmu"] / r["rms_analytic"] - 1.0) < 0.15
