"""The ``afc`` study (figure 5) on a quick case through the session's FMU:
the FMU's multisine AFC equals the analytic |H| to 3 % where |H| is at least
5 % of its band peak (quick case: 25 s of settling, h = 5 ms, whose input
hold alone costs up to 0.4 % at 10 Hz), and to 1 % of the peak everywhere.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")

from harness.studies.afc import afc


def test_afc_quick(fmu, tuned, tmp_path):
    _out, res = tuned
    r = afc(quick=True, out=tmp_path, mount=res["fig2"]["files"]["mount"], fmu=fmu)
    assert r["mounts"]["fig2"]["kind"] == "file" and r["mounts"]["fig2"]["bond"] == 5
    assert r["mounts"]["fig2"]["engines"]["outer"]["b"] == res["fig2"]["optimum"]["engines"][
        "outer"]["b"]
    chk = r["fmu_vs_analytic"]
    for lab in ("original", "fig2"):
        assert chk[lab]["max_rel_diff_significant"] < 0.03, (lab, chk)
        assert chk[lab]["max_diff_rel_to_peak"] < 0.01, (lab, chk)
    # |a_y|/ω² and the analytic displacement transfer agree (one quantity)
    assert chk["y_vs_a_y_analytic"] < 1e-6
    assert r["afc_peak_reduction_fig2"] > 0.0 and math.isfinite(r["afc_peak_reduction_fig2"])
    assert r["afc_peak_reduction"] == r["afc_peak_reduction_fig2"]
    # the outer engine's tones in the band, each with its own reduction
    lo_, hi_ = r["torsion_engine_band_hz"]
    assert r["afc_tone_reductions"]
    for lab, t in r["outer_engine_tones"].items():
        assert lo_ <= t["f_hz"] <= hi_
        assert t["named_engine_tone"] or t["participation"] >= 0.25
        assert r["afc_tone_reductions"][lab] == pytest.approx(t["peak_original"] / t["peak_tuned"])
    lo, hi = r["torsion_engine_band_hz"]
    assert 1.0 <= lo < hi <= 10.0
    labels = [t["label"] for t in r["tones_original"]]
    assert "SK1" in labels and "SK2" in labels
    data = np.genfromtxt(r["files"]["csv"], delimiter=",", skip_header=1)
    assert data.shape[1] == 9 and data.shape[0] == r["excitation"]["n_lines"]
    assert (tmp_path / "afc_fig5.png").is_file()
    saved = json.loads((tmp_path / "afc.json").read_text(encoding="utf-8"))
    assert saved["afc_tone_reductions"] == r["afc_tone_reductions"]
    assert saved["fmu_vs_analytic"] == r["fmu_vs_analytic"]
