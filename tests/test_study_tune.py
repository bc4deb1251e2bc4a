"""Harness studies 1-3 (tune, gust, afc) and the shared FMU runner.

The FMU is built once per session into a temporary folder (not dist/) from
the current sources and every study runs on a quick case through it.  The
properties checked are the studies' claims:

- tune: the tuned mount damps the least-damped engine tone more than the
  original one, is the best point of its map, keeps the flutter margin, and
  the FMU's calculated modes at the tuned mount inputs equal the model's;
- gust: the FMU's response equals the model's own (lsim of the state space
  with the exact delayed gust channels) to 3e-3 of the peak at h = 10 ms
  (the gust is sampled at the step midpoints: second-order agreement);
- afc: the FMU's multisine AFC equals the analytic |H| to 3 % where |H| is
  at least 5 % of its band peak (quick case: 25 s of settling, h = 5 ms,
  whose input hold alone costs up to 0.4 % at 10 Hz), and to 1 % of the
  peak everywhere;
- the mount file round-trips, and the runner holds inputs over each step
  exactly as the model's own discrete stepper does.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")

from epw_mmae import build_structural_model, example_aircraft  # noqa: E402
from epw_mmae.engines import EngineInputs  # noqa: E402
from epw_mmae.statespace import build_model  # noqa: E402
from epw_mmae.stepping import DiscreteStepper  # noqa: E402

from harness import fmu_run  # noqa: E402
from harness.afc import afc  # noqa: E402
from harness.gust import decay_metrics, gust  # noqa: E402
from harness.tune import prepare_aircraft, result_mount, scheme_inputs, tune  # noqa: E402


def _square(x):
    return x * x


@pytest.fixture(scope="session")
def fmu(tmp_path_factory):
    """The FMU of the current sources, built once for this session."""
    return fmu_run._build_module().build(tmp_path_factory.mktemp("fmu"))


@pytest.fixture(scope="session")
def tuned(fmu, tmp_path_factory):
    out = tmp_path_factory.mktemp("tune")
    return out, {s: tune(s, quick=True, out=out, fmu=fmu) for s in ("fig1", "fig2", "fig2t")}


@pytest.fixture(scope="session")
def structural():
    ac = example_aircraft()
    return ac, build_structural_model(ac, "flight")


# --------------------------------------------------------------------------
# the runner
# --------------------------------------------------------------------------

def test_mount_file_round_trip(tmp_path, structural):
    _, sm = structural
    mount = sm.inputs("fig2", b=1.234567891e6, d=2.5e4)
    p = fmu_run.save_mount(tmp_path / "m.json", mount, meta={"note": "test", "x": np.float64(2)})
    assert fmu_run.load_mount(p) == mount
    doc = json.loads(p.read_text())
    # keyed by the FMU's variable names, units in the header
    assert doc["start_values"]["outer.b_d5"] == 1.234567891e6
    assert doc["start_values"]["inner.d_d5"] == 2.5e4
    assert doc["header"]["units"]["outer.b_d5"] == "N.m/rad"
    assert doc["header"]["units"]["outer.b_d1"] == "N/m"
    assert doc["header"]["units"]["outer.H_p"] == "N.m.s"
    assert fmu_run.mount_header(p)["meta"] == {"note": "test", "x": 2.0}
    assert len(doc["start_values"]) == 26
    # a flat object of FMU names is accepted too
    flat = tmp_path / "flat.json"
    flat.write_text(json.dumps(doc["start_values"]))
    assert fmu_run.load_mount(flat) == mount
    # every problem reported at once
    bad = dict(doc["start_values"])
    bad["outer.b_d4"] = -1.0
    del bad["inner.H_p"]
    bad["outer.x_d1"] = 3.0
    (tmp_path / "bad.json").write_text(json.dumps({"start_values": bad}))
    with pytest.raises(ValueError) as exc:
        fmu_run.load_mount(tmp_path / "bad.json")
    msg = str(exc.value)
    assert "outer.b_d4" in msg and "inner.H_p" in msg and "outer.x_d1" in msg


def test_run_parallel_keeps_order():
    cases = list(range(9))
    assert fmu_run.run_parallel(_square, cases, processes=2) == [c * c for c in cases]
    assert fmu_run.run_parallel(_square, cases, processes=1) == [c * c for c in cases]
    assert fmu_run.run_parallel(_square, []) == []


def test_simulate_holds_inputs_like_the_model_stepper(fmu, structural):
    """fmu_run.simulate: the input sampled at t_k is held over [t_k, t_k + h]
    (the model's own DiscreteStepper fed the same sequence), with the mount
    and the parameters applied."""
    ac, sm = structural
    mount = sm.inputs("fig1", b=2e6, d=5e4)
    V, h, n = 120.0, 0.02, 150
    rng = np.random.default_rng(5)
    t = np.arange(n + 1) * h
    w = np.convolve(rng.normal(size=n + 1), np.ones(5) / 5, mode="same")
    outs = ["outer.pylon_root.M_x", "outer.wing_section.M_x", "outer.cm.a_y", "outer.q_d4"]
    r = fmu_run.simulate(n * h, h, outs, inputs={"gust.w_y": (t, w)},
                         parameters={**fmu_run.fmu_parameters(ac), "V": V}, mount=mount, fmu=fmu)
    assert np.allclose(r["time"], t)
    sys_ = build_model(ac, "flight", V=V, structural=sm).system(mount)
    st = DiscreteStepper(sys_, ("gust.w_y", "runway.h_nose", "runway.h_main"))
    rows = [sys_.index("output", o) for o in outs]
    y = np.zeros((n + 1, len(outs)))
    y[0] = st.outputs([w[0], 0.0, 0.0])[rows]
    for k in range(n):
        st.step([w[k], 0.0, 0.0], h)
        y[k + 1] = st.outputs([w[k], 0.0, 0.0])[rows]
    for j, o in enumerate(outs):
        scale = np.abs(y[:, j]).max()
        assert scale > 0.0
        assert np.abs(r[o] - y[:, j]).max() <= 1e-9 * scale, o


def test_simulate_rejects_unknown_names(fmu):
    with pytest.raises(ValueError, match="not variables"):
        fmu_run.simulate(0.1, 0.01, ["no.such.output"], fmu=fmu)
    with pytest.raises(ValueError, match="not an input"):
        fmu_run.simulate(0.1, 0.01, ["wing_root.M_x"], inputs={"gust.w": ([0, 1], [0, 1])},
                         fmu=fmu)
    with pytest.raises(ValueError, match="whole number"):
        fmu_run.simulate(0.105, 0.01, ["wing_root.M_x"], fmu=fmu)


# --------------------------------------------------------------------------
# study 1: tune
# --------------------------------------------------------------------------

@pytest.mark.parametrize("scheme", ["fig1", "fig2", "fig2t"])
def test_tune_quick(tuned, structural, scheme):
    out, res = tuned
    r = res[scheme]
    ac, sm = structural
    engines = ac.engine_names
    opt = r["optimum"]["engines"]
    # every engine's own objective, the geometric mean of its tones' damping
    # gains, is better tuned than original (1 by definition)
    rows = r["tone_table"]
    for e in engines:
        g = [row["gain"] for row in rows if row["engine"] == e]
        assert [row["label"] for row in rows if row["engine"] == e] == opt[e]["tones_of_engine"]
        assert opt[e]["objective_gain"] == pytest.approx(float(np.prod(g)) ** (1 / len(g)))
        assert opt[e]["objective_gain"] > 1.2, e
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
            assert row["gain"] > 1.05, row
            assert row["gain_without_rotors"] - 1.0 < 0.6 * (row["gain"] - 1.0), row
    # each engine's refined optimum, released alone, is at least as good as every
    # stable point of its map (also released alone)
    data = np.genfromtxt(r["files"]["map_csv"], delimiter=",", skip_header=1, dtype=None,
                         encoding="utf-8")
    for e in engines:
        obj = np.array([row[3] for row in data if row[0] == e and row[8] == 1])
        assert obj.size > 0 and opt[e]["objective_alone"] >= obj.max() - 1e-12, e
    # flutter margin kept (no growing root below 1.15 V_D)
    assert r["flutter"]["optimum_ok"], r["flutter"]
    assert r["flutter"]["V_required"] == pytest.approx(287.5)
    # the FMU's calculated modes at the tuned mount inputs are the model's
    fc = r["fmu_check"]
    assert fc["match"], fc
    assert fc["tuned"]["n_compared"] >= 10
    assert fc["tuned"]["max_rel_diff_f"] < 1e-9 and fc["tuned"]["max_abs_diff_zeta"] < 1e-9
    # the saved mount is the optimum of every engine, as the FMU's mount inputs
    m = fmu_run.load_mount(r["files"]["mount"])
    assert m == scheme_inputs(ac, scheme, {e: (opt[e]["b"], opt[e]["d"]) for e in engines})
    assert m == result_mount(r)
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
    json.dumps(r)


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


# --------------------------------------------------------------------------
# study 2: gust
# --------------------------------------------------------------------------

def test_gust_quick(fmu, tuned, tmp_path):
    out, res = tuned
    r = gust(quick=True, out=tmp_path, mount_file=res["fig1"]["files"]["mount"], fmu=fmu,
             gradients=[15.0, 60.0], window=3.0)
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
    json.dumps(r)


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


# --------------------------------------------------------------------------
# study 3: afc
# --------------------------------------------------------------------------

def test_afc_quick(fmu, tuned, tmp_path):
    out, res = tuned
    r = afc(quick=True, out=tmp_path, mount_file=res["fig2"]["files"]["mount"], fmu=fmu)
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
    json.dumps(r)


def test_mount_inputs_of_engine_inputs():
    sv = fmu_run.mount_start_values({"outer": EngineInputs((1, 2, 3, 4, 5, 6),
                                                           (7, 8, 9, 10, 11, 12), 13.0)})
    assert sv["outer.b_d1"] == 1 and sv["outer.d_d6"] == 12 and sv["outer.H_p"] == 13.0
    assert len(sv) == 13
