"""The ``turbulence`` study (CS-25.341(b)) from the reduced report: the FMU's
RMS, N0 and Welch PSD of each section moment agree with the analytic model
within their statistical errors (|z| < 4.5 per 0.5 Hz band, RMS and N0
within 4 standard errors), with the tuned mounts of the tune study.
"""

from __future__ import annotations

import json
import math


def _json(path):
    return json.loads(path.read_text(encoding="utf-8"))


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
