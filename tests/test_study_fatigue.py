"""The ``fatigue`` study (figure 7): closed forms of the spectral damage and
the resource coefficients, and from the reduced report, rainflow counting of
the FMU's stress histories against the spectral methods within justified
bounds (narrow band an upper bound, Dirlik close) and the l-bar sweep.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from epw_mmae import example_aircraft, spectral, with_overrides
from epw_mmae.spectral import SpectralMoments

from harness.studies import fatigue as fs_mod


def _json(path):
    return json.loads(path.read_text(encoding="utf-8"))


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
    # from spectral moments: alpha2 = m2 / sqrt(m0 m4), eps = sqrt(1 - alpha2^2)
    m = SpectralMoments.of(1.0, None, 2.0, 5.0)
    a2 = spectral.bandwidth_alpha2(m)
    assert a2 == pytest.approx(2.0 / math.sqrt(5.0))
    a, b = 0.926 - 0.033 * 5.0, 1.587 * 5.0 - 2.323
    assert fs_mod.wirsching_light_factor(a2, 5.0) == pytest.approx(
        a + (1.0 - a) * (1.0 - math.sqrt(1.0 - 0.8)) ** b)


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
