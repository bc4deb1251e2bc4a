"""The shared FMU runner of the harness (harness.fmu_run): the mount file
round-trips with every problem reported at once, the parallel runner keeps
the order of the cases, and the runner holds inputs over each step exactly
as the model's own discrete stepper does.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")

from epw_mmae import build_structural_model, example_aircraft
from epw_mmae.engines import EngineInputs
from epw_mmae.statespace import build_model
from epw_mmae.stepping import DiscreteStepper

from harness import fmu_run


def _square(x):
    return x * x


@pytest.fixture(scope="module")
def structural():
    ac = example_aircraft()
    return ac, build_structural_model(ac, "flight")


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


def test_simulate_direct_loop_is_fmpys_to_the_bit(fmu, structural, monkeypatch):
    """``fmu_run.simulate`` steps the FMU with its own copy of fmpy's
    co-simulation loop (``_simulate_cs``); with that loop switched off it runs
    fmpy's ``simulate_fmu``: both give the same record, bit for bit (two
    inputs, a mount, parameters and a calculated parameter read), so an fmpy
    upgrade that changes its loop shows here."""
    ac, sm = structural
    mount = sm.inputs("fig2", b=3e6, d=2e4)
    h, n = 0.01, 120
    rng = np.random.default_rng(11)
    t = np.arange(n + 1) * h
    w = np.convolve(rng.normal(size=n + 1), np.ones(4) / 4, mode="same")
    d4 = 2.0e4 * (1.0 + 0.2 * np.sin(2 * np.pi * 1.3 * t))
    outs = ["outer.pylon_root.M_x", "wing_root.M_x", "outer.cm.a_y", "modes[1].f"]
    kw = {"inputs": {"gust.w_y": (t, w), "outer.d_d4": (t, d4)},
          "parameters": {**fmu_run.fmu_parameters(ac), "V": 110.0}, "mount": mount, "fmu": fmu}
    direct = fmu_run.simulate(n * h, h, outs, **kw)
    calls = []
    real = fmu_run._simulate_cs

    def counted(*a, **k):
        calls.append(1)
        return real(*a, **k)

    monkeypatch.setattr(fmu_run, "_simulate_cs", counted)
    again = fmu_run.simulate(n * h, h, outs, **kw)
    assert calls and again.tobytes() == direct.tobytes()     # the direct loop ran, repeatably
    monkeypatch.setattr(fmu_run, "_simulate_cs", lambda *a, **k: None)
    fmpy_own = fmu_run.simulate(n * h, h, outs, **kw)
    assert fmpy_own.dtype.names == direct.dtype.names
    assert np.abs(direct["wing_root.M_x"]).max() > 0.0
    for name in direct.dtype.names:
        assert np.array_equal(direct[name], fmpy_own[name]), name


def test_simulate_sets_only_the_inputs_given(fmu, structural, monkeypatch):
    """The input table of a run holds the inputs given and nothing else (the
    mount and the other inputs are start values, set once): each step sets
    one value, not every input of the FMU.  The record is the same, to the
    bit, as a run whose table repeats every mount input at every step."""
    _ac, sm = structural
    mount = sm.inputs("fig2", b=3e6, d=2e4)
    h, n = 0.01, 80
    t = np.arange(n + 1) * h
    w = np.sin(2 * np.pi * 1.7 * t)
    outs = ["outer.pylon_root.M_x", "wing_root.M_x"]
    tables = []
    real = fmu_run._simulate_cs

    def seen(unzipdir, md, n_, step, sv, arr, *a):
        tables.append(arr.dtype.names)
        return real(unzipdir, md, n_, step, sv, arr, *a)

    monkeypatch.setattr(fmu_run, "_simulate_cs", seen)
    one = fmu_run.simulate(n * h, h, outs, inputs={"gust.w_y": (t, w)}, mount=mount, fmu=fmu)
    assert tables[-1] == ("time", "gust.w_y")
    held = {k: (t, np.full(t.shape, v)) for k, v in fmu_run.mount_start_values(mount).items()}
    every = fmu_run.simulate(n * h, h, outs, inputs={"gust.w_y": (t, w), **held}, mount=mount,
                             fmu=fmu)
    assert len(tables[-1]) == 2 + len(held) and len(held) == 26
    assert np.abs(one["wing_root.M_x"]).max() > 0.0
    assert one.tobytes() == every.tobytes()


def test_simulate_rejects_unknown_names(fmu):
    with pytest.raises(ValueError, match="not variables"):
        fmu_run.simulate(0.1, 0.01, ["no.such.output"], fmu=fmu)
    with pytest.raises(ValueError, match="not an input"):
        fmu_run.simulate(0.1, 0.01, ["wing_root.M_x"], inputs={"gust.w": ([0, 1], [0, 1])},
                         fmu=fmu)
    with pytest.raises(ValueError, match="whole number"):
        fmu_run.simulate(0.105, 0.01, ["wing_root.M_x"], fmu=fmu)


def test_mount_inputs_of_engine_inputs():
    sv = fmu_run.mount_start_values({"outer": EngineInputs((1, 2, 3, 4, 5, 6),
                                                           (7, 8, 9, 10, 11, 12), 13.0)})
    assert sv["outer.b_d1"] == 1 and sv["outer.d_d6"] == 12 and sv["outer.H_p"] == 13.0
    assert len(sv) == 13
