"""The ``taxi`` study (figure 6): the runway options, a measured profile, and
the reduced report's taxi run, whose Welch PSD of the FMU response agrees
with the model's analytic PSD (seen through the Welch window) within its
statistical error, band by band and in RMS and N0.

Statistical tolerances: the runs are seeded (deterministic), but the bounds
are those a random run would meet: |z| < 4.5 for every 0.5 Hz band (about
30 bands: a Gaussian exceeds 4.5 sigma with probability 7e-6 each), RMS
within 4 standard errors.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from epw_mmae import example_aircraft
from epw_mmae import inputs as epw_inputs

from harness.studies.taxi import load_profile, runway_spec, taxi_study


def _json(path):
    return json.loads(path.read_text(encoding="utf-8"))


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
