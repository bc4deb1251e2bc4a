"""The ``gust`` study (figures 3, 4) on a quick case through the session's
FMU: the FMU's response equals the model's own (lsim of the state space with
the exact delayed gust channels) to 3e-3 of the peak at h = 10 ms (the gust
is sampled at the step midpoints: second-order agreement), the oscillograms
are normalised by the original's peak, and the decay metrics of a damped
sine are its own.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")

from harness.studies.gust import decay_metrics, gust


def test_gust_quick(fmu, tuned, tmp_path):
    _out, res = tuned
    r = gust(quick=True, out=tmp_path, mount=res["fig1"]["files"]["mount"], fmu=fmu,
             gradients=[15.0, 60.0], window=3.0)
    # the mount it ran: the file given, holding the tuned optimum of bond 4
    m = r["mounts"]["fig1"]
    assert m["kind"] == "file" and m["file"] == res["fig1"]["files"]["mount"] and m["bond"] == 4
    assert m["engines"] == {e: {"b": v["b"], "d": v["d"]}
                            for e, v in res["fig1"]["optimum"]["engines"].items()}
    assert r["mounts"]["original"]["kind"] == "original"
    assert r["critical_H"] in (15.0, 60.0)
    # the FMU's response is the model's own (lsim with the exact delayed channels)
    for o, d in r["cross_check"]["max_rel_error"].items():
        assert d["original"] < 3e-3 and d["tuned"] < 3e-3, o
    for o in ("outer.pylon_root.M_x", "outer.wing_section.M_x"):
        p = r["peaks"][o]
        assert p["original"] > 0.0 and p["tuned"] > 0.0
        assert p["reduction"] == pytest.approx(p["original"] / p["tuned"])
        assert r["decay"][o]["original"]["n_peaks"] >= 3
    # the oscillograms are normalised by the original's peak
    osc = np.genfromtxt(r["files"]["oscillograms_csv"], delimiter=",", skip_header=1)
    assert np.abs(osc[:, 4]).max() == pytest.approx(1.0)
    # the gust at the nose: 1-cos of 10 m/s, sampled at the step midpoints
    assert osc[:, 1].max() == pytest.approx(10.0, rel=5e-3)
    for k in ("fig3_png", "fig4_png", "sweep_csv", "sweep_png"):
        assert (tmp_path / r["files"][k].split("/")[-1]).is_file()
    # gust.json holds the result
    saved = json.loads((tmp_path / "gust.json").read_text(encoding="utf-8"))
    assert saved["peaks"] == r["peaks"] and saved["mounts"] == r["mounts"]


def test_decay_metrics_of_a_damped_sine():
    t = np.arange(0.0, 12.0, 0.005)
    sigma, f = 0.7, 2.0
    y = np.where(t > 1.0, np.exp(-sigma * (t - 1.0)) * np.sin(2 * np.pi * f * (t - 1.0)), 0.0)
    d = decay_metrics(t, y, 1.0, 1.0)
    assert d["sigma_per_s"] == pytest.approx(sigma, rel=0.02)
    assert d["f_residual_hz"] == pytest.approx(f, rel=0.02)
    assert d["log_decrement"] == pytest.approx(sigma / f, rel=0.03)
    assert d["envelope_10pct_s"] == pytest.approx(math.log(10) / sigma, rel=0.05)
    assert 0.0 < d["settle_10pct_s"] <= math.log(10) / sigma + 0.3
