"""The ``tune`` study (stage 1) on quick cases through the session's FMU.

The properties checked are the study's claims: the tuned mount damps each
engine's tones (the geometric mean of their gains) more than the original,
is at least as good as the best point of its map, keeps the flutter margin,
the FMU's calculated modes at the tuned mount inputs equal the model's, the
mount file holds exactly the optimum, and one tuning per l̄ moves only the
outer engine's offset.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")

from epw_mmae import build_structural_model, example_aircraft

from harness import fmu_run
from harness.studies.tune import result_mount, scheme_inputs, tune
from harness.toolkit import prepare_aircraft


@pytest.fixture(scope="module")
def structural():
    ac = example_aircraft()
    return ac, build_structural_model(ac, "flight")


@pytest.mark.parametrize("scheme", ["fig1", "fig2", "fig2t"])
def test_tune_quick(tuned, structural, scheme):
    out, res = tuned
    r = res[scheme]
    ac, _sm = structural
    engines = ac.engine_names
    opt = r["optimum"]["engines"]
    # every engine's own objective, the geometric mean of its tones' damping
    # gains, is better tuned than original (1 by definition), by more than 20 %
    # unless the flutter margin held it back: then the bond released alone damps
    # the tones by more (fig1's inner engine since 0.4.0: its soft optima flutter
    # 1-2 m/s below 1.15 V_D = 287.5 m/s, quick gain 1.16; 0.3.0's kept point
    # passed by 0.1 m/s, gain 4.07)
    rows = r["tone_table"]
    for e in engines:
        g = [row["gain"] for row in rows if row["engine"] == e]
        assert [row["label"] for row in rows if row["engine"] == e] == opt[e]["tones_of_engine"]
        assert opt[e]["objective_gain"] == pytest.approx(float(np.prod(g)) ** (1 / len(g)))
        assert opt[e]["objective_gain"] > 1.0, e
        if opt[e]["objective_gain"] <= 1.2:
            assert r["flutter"]["margin_limited"] and e in r["flutter"]["margin_fix"], e
            assert opt[e]["objective_alone"] > 1.2, e
    # the least-damped engine tone of all engines: gain as defined
    assert r["damping_gain"] == pytest.approx(r["optimum"]["min_re"] / r["original"]["min_re"])
    assert r["damping_gain"] > 1.0
    assert r["optimum"]["min_zeta"] > r["original"]["min_zeta"]
    # the robust gain is the worst over a box that contains the tuned mount
    assert 0.0 <= r["damping_gain_robust"] <= r["damping_gain"] + 1e-12
    assert r["robust"]["n_mounts"] == 3 ** (2 * len(engines))
    # per tone: gains as defined, every tone of an engine named for it or carrying
    # its share of the strain energy
    assert {row["engine"] for row in rows} == set(engines)
    for row in rows:
        assert row["named_engine_tone"] or row["participation_original"] >= 0.25, row
        assert row["gain"] == pytest.approx(row["abs_re_tuned"] / row["abs_re_original"])
        assert r["tone_damping_gains"][row["key"]] == row["gain"]
        assert row["gain_worst_in_box"] is None or row["gain_worst_in_box"] <= row["gain"] + 1e-12
        assert 0 <= row["n_lost_in_box"] < r["robust"]["n_mounts"]    # present at the tuned mount
    assert r["damping_gain_best_tone"] == max(row["gain"] for row in rows)
    # fig1 releases the yaw about Ox1: it reaches the purely vertical tones (all of
    # the engine's strain energy in pylon vertical bending and bonds 1, 6) only
    # through the rotors' gyroscopic coupling, so stopping the rotors (H_p = 0)
    # loses most of the damping it adds to them
    if scheme == "fig1":
        vertical = [row for row in rows if row["participation_vertical_original"]
                    >= 0.95 * row["participation_original"]]
        assert vertical
        for row in vertical:
            # an engine the flutter margin held back (above) is released little
            held = opt[row["engine"]]["objective_gain"] <= 1.2
            assert held or row["gain"] > 1.05, row
            assert row["gain"] > 1.0, row
            assert row["gain_without_rotors"] - 1.0 < 0.6 * (row["gain"] - 1.0), row
        assert any(row["gain"] > 1.05 for row in vertical)
    # each engine's refined optimum, released alone, is at least as good as every
    # stable point of its map (also released alone)
    data = np.genfromtxt(r["files"]["map_csv"], delimiter=",", skip_header=1, dtype=None,
                         encoding="utf-8")
    for e in engines:
        obj = np.array([row[3] for row in data if row[0] == e and row[8] == 1])
        assert obj.size > 0 and opt[e]["objective_alone"] >= obj.max() - 1e-12, e
    # flutter margin kept (no growing root below 1.15 V_D)
    assert r["flutter"]["optimum_ok"], r["flutter"]
    # V_D: the aircraft file's [speeds] V_D (EAS) as a TAS at sea level
    assert r["flutter"]["V_D"] == ac.speeds.V_D and "[speeds]" in r["flutter"]["V_D_source"]
    assert r["flutter"]["V_required"] == pytest.approx(1.15 * ac.speeds.V_D)
    # the FMU's calculated modes at the tuned mount inputs are the model's
    fc = r["fmu_check"]
    assert fc["match"], fc
    assert fc["tuned"]["n_compared"] >= 10
    assert fc["tuned"]["max_rel_diff_f"] < 1e-9 and fc["tuned"]["max_abs_diff_zeta"] < 1e-9
    # the saved mount is the optimum of every engine, as the FMU's mount inputs
    m = fmu_run.load_mount(r["files"]["mount"])
    assert m == scheme_inputs(ac, scheme, {e: (opt[e]["b"], opt[e]["d"]) for e in engines})
    assert m == result_mount(r)
    # and the same values, bit for bit, as an SSP parameter set beside it
    assert r["files"]["mount_ssv"].endswith(f"tuned_{scheme}.ssv")
    assert fmu_run.load_mount(r["files"]["mount_ssv"]) == m
    bond = r["bond"]
    assert bond == {"fig1": 4, "fig2": 5, "fig2t": 6}[scheme]
    for e in engines:
        assert m[e].b_d[bond - 1] == opt[e]["b"] and m[e].d_d[bond - 1] == opt[e]["d"]
        others = [k for k in range(6) if k != bond - 1]
        assert [m[e].b_d[k] for k in others] == [ac.engine(e).mount.b_d[k] for k in others]
    meta = fmu_run.mount_header(r["files"]["mount"])["meta"]
    assert meta["scheme"] == scheme
    assert meta["engines"] == {e: {"b": opt[e]["b"], "d": opt[e]["d"]} for e in engines}
    for k in ("map_png", "map_csv", "results"):
        assert (out / r["files"][k].split("/")[-1]).is_file()
    # the mount record and tune_<scheme>.json say what was tuned
    rec = r["mounts"][scheme]
    assert rec["kind"] == "tuned" and rec["file"] == r["files"]["mount"] and rec["bond"] == bond
    assert rec["engines"] == {e: {"b": opt[e]["b"], "d": opt[e]["d"]} for e in engines}
    saved = json.loads((out / f"tune_{scheme}.json").read_text(encoding="utf-8"))
    assert saved["damping_gain"] == r["damping_gain"]
    assert saved["tone_damping_gains"] == r["tone_damping_gains"]


def test_tune_l_bar(fmu, tmp_path):
    """One mount per l̄: the outer engine's l_x1 = l̄ l_x2, and the FMU (given
    the offsets as parameters) has the model's modes at that l̄."""
    ac0 = example_aircraft()
    ac = prepare_aircraft(l_bar=0.4)
    assert ac.engine("outer").l_x1 == pytest.approx(0.4 * ac0.engine("outer").l_x2)
    assert ac.engine("outer").l_x2 == ac0.engine("outer").l_x2
    assert ac.engine("inner").l_x1 == ac0.engine("inner").l_x1
    r = tune("fig1", quick=True, n_grid=3, l_bar=0.4, out=tmp_path, fmu=fmu, plot=False,
             robust=False)
    assert r["damping_gain"] > 1.0
    assert r["fmu_check"]["match"], r["fmu_check"]
    meta = fmu_run.mount_header(r["files"]["mount"])["meta"]
    assert meta["l_bar"] == 0.4
    assert meta["fmu_parameters"]["outer.l_x1"] == pytest.approx(0.4 * ac0.engine("outer").l_x2)


def _fake_margin(original_b: float, passes_at_original: bool):
    """A margin check that fails every mount with a released spring softer
    than ``original_b`` (and, unless ``passes_at_original``, every mount)."""
    def case(c):
        _key, _scheme, released, _V, _dV = c
        if not passes_at_original:
            return 1.0
        return None if all(b >= original_b for _e, (b, _d) in released) else 1.0
    return case


def test_margin_limited_engine_falls_back_to_its_original_mount(monkeypatch):
    """When no released mount of the grid keeps the margin, the tuner keeps
    each engine on its original bond (the released bond's own spring and
    damper, outside the grid) rather than failing; when not even that keeps
    it, the error is MarginNotMet (a refused configuration), not a bug."""
    import harness.studies.tune as tune_mod

    ac = example_aircraft()
    bond = ac.schemes["fig2"].bond - 1
    orig = {e.name: (e.mount.b_d[bond], e.mount.d_d[bond]) for e in ac.engines}
    assert all(b > 3e8 for b, _ in orig.values())       # outside the grid's b range
    monkeypatch.setattr(tune_mod, "_margin_case", _fake_margin(min(b for b, _ in orig.values()),
                                                               True))
    r = tune("fig2", quick=True, n_grid=3, out=None, verify_fmu=False, processes=1,
             robust=False)
    fl = r["flutter"]
    assert fl["margin_limited"]
    for e, (b, d) in orig.items():
        assert fl["margin_fix"][e]["kept"]["b"] == b and fl["margin_fix"][e]["kept"]["d"] == d
        assert r["optimum"]["engines"][e]["b"] == b and r["optimum"]["engines"][e]["d"] == d
    monkeypatch.setattr(tune_mod, "_margin_case", _fake_margin(0.0, False))
    with pytest.raises(tune_mod.MarginNotMet, match="not even its original"):
        tune("fig2", quick=True, n_grid=3, out=None, verify_fmu=False, processes=1,
             robust=False)
