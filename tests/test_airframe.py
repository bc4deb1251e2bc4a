"""An airframe from modal data (the aircraft file's ``[airframe]`` table, issue 21 phase B).

The beam builder's own airframe written as modal data (epw-modal/2:
shapes, mass pieces) and mapped back by an ``[airframe]`` table must give
the built-in coupled model: the state space to 1e-9 of each matrix's norm,
the same coupled frequencies, the same section loads.  The path is tested
independently of Nastran (no pyNastran here; the Nastran round trip is in
``tests/test_nastran.py``).  Then the units (an in-lbf-s file converted on
import), and bad input: each gives one error naming the key and value.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from epw_mmae import AircraftError, build_structural_model, example_aircraft, load_aircraft
from epw_mmae.aircraft import AircraftModelError, example_path, with_overrides
from epw_mmae.aircraft.airframe import IN_LBF_S
from epw_mmae.modal_data import ModalFileError, read_modal_data, write_modal_data
from epw_mmae.statespace import build_model
from epw_mmae.structure.beam_modal import airframe_table, beam_modal_data, table_toml

ROOT = Path(__file__).resolve().parents[1]


def _write(folder: Path, data: dict, table: dict, name: str = "ac.toml", text: str | None = None,
           npz: str = "beam.npz") -> Path:
    """The example aircraft file with an [airframe] table over modal data ``data``."""
    if data is not None:
        with open(folder / npz, "wb") as fh:
            np.savez(fh, **data)
    text = example_path().read_text(encoding="utf-8") if text is None else text
    p = folder / name
    p.write_text(text + "\n" + table_toml(table), encoding="utf-8")
    return p


@pytest.fixture(scope="module")
def beam(tmp_path_factory):
    """(folder, data, table, aircraft file) of the example as modal data."""
    folder = tmp_path_factory.mktemp("airframe")
    ac = example_aircraft()
    data = beam_modal_data(ac)
    write_modal_data(folder / "beam.npz", data)
    table = airframe_table(ac, "beam.npz")
    return folder, data, table, _write(folder, None, table)


@pytest.fixture(scope="module")
def models(beam):
    """The state-space models of the built-in aircraft and of its modal-data twin."""
    ac = example_aircraft()
    twin = load_aircraft(beam[3])
    return build_model(ac, V=150.0, rho=0.6), build_model(twin, V=150.0, rho=0.6)


def _rel(a, b) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(a))


def test_the_twin_has_the_built_in_state_space(models):
    ref, twin = models
    s1, s2 = ref.system(), twin.system()
    assert s1.state_names == s2.state_names
    assert s1.input_names == s2.input_names
    assert s1.output_names == s2.output_names
    for k in ("A", "B", "C", "D"):
        a, b = getattr(s1, k), getattr(s2, k)
        assert a.shape == b.shape
        # D of the flight case is zero: then exactly zero in both
        assert np.linalg.norm(a - b) <= 1e-9 * np.linalg.norm(a), k
    assert min(np.linalg.norm(getattr(s1, k)) for k in ("A", "B", "C")) > 0.0


def test_the_twin_has_the_built_in_coupled_frequencies(models):
    ref, twin = models
    f1 = np.array([m.f_hz for m in ref.structural.modes(f_max_hz=None)])
    f2 = np.array([m.f_hz for m in twin.structural.modes(f_max_hz=None)])
    assert f1.shape == f2.shape and f1.size > 30
    assert np.abs(f1 - f2).max() <= 1e-9 * f1.max()
    # and with the aerodynamics (the flight state matrix)
    e1 = np.sort_complex(np.linalg.eigvals(ref.system().A))
    e2 = np.sort_complex(np.linalg.eigvals(twin.system().A))
    assert np.abs(e1 - e2).max() <= 1e-8 * np.abs(e1).max()


def test_the_twin_has_the_built_in_section_loads(models):
    ref, twin = models
    l1, l2 = ref.structural.loads, twin.structural.loads
    assert l1.names == l2.names
    for n in l1.names:
        assert _rel(l1.L_qdd[n], l2.L_qdd[n]) < 1e-9, n
        assert _rel(l1.L_ext[n], l2.L_ext[n]) < 1e-12, n
        assert np.array_equal(l1.frames[n], l2.frames[n]), n
    g1, g2 = ref.structural.static_1g(), twin.structural.static_1g()
    for n in g1:
        assert _rel(g1[n], g2[n]) < 1e-12, n


def test_the_twin_weighs_what_the_beam_builder_weighs(models):
    """Mass and centre of mass from the data's mass pieces equal the built-in's
    (the sum of every element and lumped mass, engines included)."""
    ref, twin = models
    f1, f2 = ref.structural.forms, twin.structural.forms
    assert abs(f1.mass - f2.mass) <= 1e-12 * f1.mass
    assert np.abs(f1.cg - f2.cg).max() <= 1e-9
    assert list(f2.kind[:2]) == ["plunge", "pitch"]


def test_the_twin_names_its_tones_as_the_beam_builder(models):
    """The data's stiffness pieces cut by the segments' beam blocks give the
    beam builder's energy categories, so the coupled tones have its names."""
    ref, twin = models
    c1, c2 = ref.structural.forms.K_cat_hh, twin.structural.forms.K_cat_hh
    scale = np.abs(ref.structural.forms.K_hh).max()
    # what the pieces couple across the beam blocks: round-off of the frame change here
    assert set(c2) - {"airframe"} == set(c1)
    assert np.abs(c2.get("airframe", 0.0)).max() <= 1e-10 * scale
    for k in c1:
        assert np.abs(c1[k] - c2[k]).max() <= 1e-9 * scale, k
    m1, m2 = ref.structural.modes(f_max_hz=None), twin.structural.modes(f_max_hz=None)
    assert [(m.label, m.engine) for m in m1] == [(m.label, m.engine) for m in m2]
    assert {"SDV", "SB", "SK1", "SIFL"} <= {m.label for m in m2}


def test_without_stiffness_the_base_energy_is_one_category(beam, tmp_path):
    _, data, table, _ = beam
    bare = {k: v for k, v in data.items() if not k.startswith("stiff_")}
    twin = build_structural_model(load_aircraft(_write(tmp_path, bare, table)))
    assert set(twin.forms.K_cat_hh) == {"airframe"}
    labels = [m.label for m in twin.modes(f_max_hz=None)]
    assert labels[:4] == ["plunge", "pitch", "AF1", "AF2"]


def _in_lbf_s(data: dict) -> dict:
    """The SI arrays of ``data`` written in in-lbf-s: lengths in inches,
    masses in lbf s^2/in (translation), lbf s^2 (coupling), lbf s^2 in (rotation)."""
    L, F = IN_LBF_S
    out = dict(data)
    g = len(data["grid_id"])
    tr = np.tile([True] * 3 + [False] * 3, g)
    out["xyz"] = data["xyz"] / L
    out["phi"] = (data["phi"].reshape(6 * g, -1) / np.where(tr, L, 1.0)[:, None]).reshape(
        data["phi"].shape)
    r, c = data["mass_row"], data["mass_col"]
    kind = tr[r].astype(int) + tr[c].astype(int)        # 2: tt, 1: tr, 0: rr
    unit = np.choose(kind, [F * L, F, F / L])           # N s^2 m .. per unit of the file
    out["mass_val"] = data["mass_val"] / unit
    kind = tr[data["stiff_row"]].astype(int) + tr[data["stiff_col"]].astype(int)
    out["stiff_val"] = data["stiff_val"] / np.choose(kind, [F * L, F, F / L])
    out["units"] = np.array("in-lbf-s")
    return out


def test_an_in_lbf_s_file_is_converted_once_to_the_same_model(beam, models, tmp_path):
    _, data, table, _ = beam
    table = dict(table, units="in-lbf-s")
    p = _write(tmp_path, _in_lbf_s(data), table)
    twin = build_model(load_aircraft(p), V=150.0, rho=0.6)
    s1, s2 = models[0].system(), twin.system()
    for k in ("A", "B", "C", "D"):
        a, b = getattr(s1, k), getattr(s2, k)
        assert np.linalg.norm(a - b) <= 1e-9 * np.linalg.norm(a), k
    assert abs(twin.structural.forms.mass - models[0].structural.forms.mass) \
        <= 1e-12 * models[0].structural.forms.mass


def _problems(excinfo) -> str:
    return "\n".join(excinfo.value.problems)


def test_a_grid_not_in_the_file_is_named(beam, tmp_path):
    _, data, table, _ = beam
    bad = json.loads(json.dumps(table))
    bad["wing_axis"] = bad["wing_axis"][:-1] + [99999]
    bad["engines"]["inner"]["grid"] = 88888
    with pytest.raises(AircraftError) as ei:
        load_aircraft(_write(tmp_path, data, bad))
    msg = _problems(ei)
    assert "airframe.wing_axis: GRID 99999 not in 'beam.npz'" in msg
    assert "airframe.engines.inner.grid: GRID 88888 not in 'beam.npz'" in msg


def test_units_are_stated_never_guessed(beam, tmp_path):
    _, data, table, _ = beam
    unstated = dict(data, units=np.array("unstated"))
    t = {k: v for k, v in table.items() if k != "units"}
    with pytest.raises(AircraftError, match=r"airframe.units: missing .*unstated"):
        load_aircraft(_write(tmp_path, unstated, t))
    # stated in the aircraft file: accepted
    assert load_aircraft(_write(tmp_path, unstated, dict(t, units="SI"))).airframe.units == "SI"
    with pytest.raises(AircraftError, match=r"airframe.units: 'in-lbf-s' contradicts"):
        load_aircraft(_write(tmp_path, data, dict(t, units="in-lbf-s")))
    with pytest.raises(AircraftError, match=r"airframe.units: 'mm-N-s' is not allowed"):
        load_aircraft(_write(tmp_path, data, dict(t, units="mm-N-s")))


def test_a_file_with_wrong_shapes_is_refused_with_every_problem(beam, tmp_path):
    _, data, table, _ = beam
    bad = dict(data, phi=data["phi"][:, :5, :], gen_mass=data["gen_mass"][:-1],
               mass_row=data["mass_row"][:-3])
    with pytest.raises(AircraftError) as ei:
        load_aircraft(_write(tmp_path, bad, table))
    msg = _problems(ei)
    assert "phi: shape" in msg and "gen_mass: shape" in msg
    with pytest.raises(ModalFileError, match="mass_row: must be a 1-D integer array"):
        read_modal_data(tmp_path / "beam.npz")


def test_a_pickled_object_is_refused_not_loaded(beam, tmp_path):
    _, data, table, _ = beam

    class Boom:
        def __reduce__(self):       # would run at unpickling
            return (Path(tmp_path / "pwned").touch, ())

    bad = dict(data, source=np.array([Boom()], dtype=object))
    with pytest.raises(AircraftError, match="not readable as an .npz of plain arrays"):
        load_aircraft(_write(tmp_path, bad, table))
    assert not (tmp_path / "pwned").exists()


def test_an_epw_modal_1_file_has_no_masses_and_is_refused(beam, tmp_path):
    _, data, table, _ = beam
    v1 = {k: v for k, v in data.items() if not k.startswith(("mass_", "piece_"))}
    v1["format"] = np.array("epw-modal/1")
    with pytest.raises(AircraftError, match="epw-modal/1.*no grid masses"):
        load_aircraft(_write(tmp_path, v1, table))


def test_an_asymmetric_or_unsymmetric_mass_is_refused(beam, tmp_path):
    _, data, table, _ = beam
    bad = dict(data)
    v = data["mass_val"].copy()
    k = int(np.nonzero(data["mass_row"] != data["mass_col"])[0][0])
    v[k] *= 2.0
    bad["mass_val"] = v
    with pytest.raises(AircraftError, match="the mass matrix is not symmetric"):
        load_aircraft(_write(tmp_path, bad, table))


def test_a_deck_in_the_aircraft_file_is_refused_with_the_command(beam, tmp_path):
    _, data, table, _ = beam
    t = {k: v for k, v in table.items() if k != "modal_file"}
    t["deck"] = "airframe.bdf"
    with pytest.raises(AircraftError, match=r"airframe.deck: .*harness modes --nastran DECK"):
        load_aircraft(_write(tmp_path, data, t))


def test_mapping_keys_are_checked(beam, tmp_path):
    _, data, table, _ = beam
    bad = json.loads(json.dumps(table))
    bad["wing_axis"] = bad["wing_axis"][::-1]
    bad["colour"] = "red"
    bad["engines"]["inner"]["mass_element"] = 1          # a CBAR, not a mass card
    bad["engines"]["spare"] = {"grid": 1}
    del bad["engines"]["outer"]["pylon_root"]["free_body"]
    with pytest.raises(AircraftError) as ei:
        load_aircraft(_write(tmp_path, data, bad))
    msg = _problems(ei)
    assert "airframe.colour: unknown key" in msg
    assert "airframe.engines.inner.mass_element: 1 is not a CONM2 or CONM1" in msg
    assert "airframe.engines.spare: no such engine" in msg
    assert "airframe.engines.outer.pylon_root.free_body: missing" in msg
    # the axis order is a model check (it needs the grids' positions)
    bad = json.loads(json.dumps(table))
    bad["wing_axis"] = bad["wing_axis"][::-1]
    ac = load_aircraft(_write(tmp_path, data, bad))
    with pytest.raises(AircraftModelError, match=r"airframe.wing_axis: GRID .* is not outboard"):
        build_structural_model(ac)


def test_fuel_is_refused_and_the_ground_case_needs_the_gear_grids(beam):
    """Wing fuel is the data's; the ground case (``tests/test_airframe_ground.py``)
    needs ``airframe.gear``: without it the table is flight only, as before."""
    folder, _, table, _ = beam
    ac = load_aircraft(beam[3])
    with pytest.raises(AircraftError, match=r"fuel_fraction: 0.5 is not allowed with \[airframe\]"):
        with_overrides(ac, fuel_fraction=0.5)
    bare = load_aircraft(_write(folder, None, {k: v for k, v in table.items() if k != "gear"},
                                name="nogear.toml"))
    assert bare.airframe.gear == {} and build_structural_model(bare).forms.n_h == 32
    with pytest.raises(AircraftModelError, match=r"airframe.gear: missing \(case 'ground' needs"):
        build_structural_model(bare, "ground")


def test_an_engine_that_is_not_the_decks_is_refused(beam):
    ac = load_aircraft(beam[3])
    heavier = with_overrides(ac, engines={"inner": {"mass": 1.1 * ac.engine("inner").mass}})
    with pytest.raises(AircraftModelError, match=r"airframe.engines.inner.mass_element: CONM2 "
                                                 r"\d+ .* is not the engine of engines.inner"):
        build_structural_model(heavier)
    moved = dataclasses.replace(ac, engines=tuple(
        dataclasses.replace(e, attach=(e.attach[0] + 0.1, *e.attach[1:])) if e.name == "outer"
        else e for e in ac.engines))
    with pytest.raises(AircraftModelError, match=r"airframe.engines.outer.grid: GRID \d+ .* is "
                                                 r"0.1 m from engines.outer.attach"):
        build_structural_model(moved)


def test_more_modes_than_the_file_has(beam):
    ac = load_aircraft(beam[3])
    with pytest.raises(AircraftModelError, match=r"n_modes: 31 is out of range \(allowed: 1 .. "
                                                 r"30, the elastic modes of the airframe"):
        build_structural_model(ac, n_modes=31)
    # fewer modes than the file has: the lowest ones
    sm = build_structural_model(ac, n_modes=10)
    ref = build_structural_model(example_aircraft(), n_modes=30)
    assert np.allclose(sm.forms.f_hz, ref.forms.f_hz[:12], rtol=1e-12, atol=0)


def test_modes_that_are_not_of_the_mass_are_refused(beam, tmp_path):
    _, data, table, _ = beam
    bad = dict(data)
    phi = data["phi"].copy()
    phi[:, :, 5] += 0.3 * phi[:, :, 6]           # no longer M-orthogonal to mode 7
    bad["phi"] = phi
    ac = load_aircraft(_write(tmp_path, bad, table))
    with pytest.raises(AircraftModelError, match="are not orthogonal in the data's mass"):
        build_structural_model(ac)


def test_export_modal_and_modes_on_the_command_line(tmp_path):
    """``python -m harness export-modal`` writes the beam builder's airframe as
    modal data and an aircraft file naming it; ``modes --aircraft`` of that
    file prints the built-in's coupled modes, with the built-in's names."""
    env = dict(os.environ)

    def run(*args):
        r = subprocess.run([sys.executable, "-m", "harness", *args], capture_output=True,
                           text=True, env=env, cwd=tmp_path, timeout=600)
        assert r.returncode == 0, r.stderr
        return json.loads(r.stdout)

    files = run("export-modal", "--out", "af")
    assert Path(tmp_path / files["aircraft"]).is_file()
    rows = run("modes", "--aircraft", files["aircraft"], "--json")
    rows_ref = run("modes", "--json")
    assert len(rows) == len(rows_ref) > 10
    for a, b in zip(rows, rows_ref):
        assert a["scheme"] == b["scheme"]
        assert abs(a["f_hz"] - b["f_hz"]) <= 1e-9 * max(1.0, b["f_hz"])
        assert (a["label"], a["engine"]) == (b["label"], b["engine"])
    # an aircraft that has its [airframe] already is refused
    r = subprocess.run([sys.executable, "-m", "harness", "export-modal", "--aircraft",
                        files["aircraft"], "--out", "again"], capture_output=True, text=True,
                       env=env, cwd=tmp_path, timeout=600)
    assert r.returncode == 2 and "has an [airframe] table already" in r.stderr
    assert "Traceback" not in r.stderr


def test_both_fmus_run_the_twin(beam, fmu, tmp_path):
    """The Python FMU given the twin's aircraft file (its ``aircraft``
    parameter) and the native FMU exported with ``--aircraft`` of it answer a
    gust as the Python FMU of the built-in aircraft does."""
    from epw_mmae.interface import fmu_outputs

    from harness.fmu_run import simulate

    outs = [c.name for c in fmu_outputs()]
    t = np.arange(0.0, 2.0 + 1e-9, 0.01)
    w = np.where((t >= 0.2) & (t <= 0.5), 5.0 * (1.0 - np.cos(2 * np.pi * (t - 0.2) / 0.3)), 0.0)
    gust = {"gust.w_y": (t, w)}
    ref = simulate(2.0, 0.01, outs, inputs=gust, parameters={"V": 100.0}, fmu=fmu)
    py = simulate(2.0, 0.01, outs, inputs=gust, parameters={"V": 100.0, "aircraft": str(beam[3])},
                  fmu=fmu)
    r = subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--native", "--dest",
                        str(tmp_path), "--aircraft", str(beam[3]), "--V", "100"], cwd=ROOT,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    native = simulate(2.0, 0.01, outs, inputs=gust, fmu=tmp_path / "EnginePylonWingNative.fmu")
    worst = {}
    for name, got in (("python", py), ("native", native)):
        worst[name] = max(float(np.abs(got[n] - ref[n]).max() / np.abs(ref[n]).max())
                          for n in outs if np.abs(ref[n]).max() > 0.0)
    assert min(np.abs(ref[n]).max() for n in ("wing_root.M_x", "outer.pylon_root.M_x")) > 0.0
    assert max(worst.values()) < 1e-9, worst


def test_a_campaign_runs_the_twin(beam, tmp_path):
    """The campaign takes the twin's aircraft file (its workers get the text,
    the modal file named by its absolute path): every case's peaks equal the
    built-in's; wing fuel is refused with [airframe], taxi without its gear grids."""
    from campaign_helpers import tiny_campaign

    from harness.campaign.cases import run_case
    from harness.campaign.spec import CampaignError, expand_cases, load_campaign

    p = tiny_campaign(tmp_path, two_mounts=False, gradients=(20.0,))
    text = p.read_text(encoding="utf-8").replace("[taxi]\n", "[taxi]\nenabled = false\n")
    p.write_text(text, encoding="utf-8")
    twin = tmp_path / "twin.toml"
    twin.write_text(text.replace("[campaign]\n", f"[campaign]\naircraft = {str(beam[3])!r}\n"),
                    encoding="utf-8")
    c1, c2 = load_campaign(p), load_campaign(twin)
    assert c1.aircraft_sha256 != c2.aircraft_sha256
    assert f'modal_file = "{(beam[0] / "beam.npz").resolve()}"' in c2.aircraft_text
    k1, k2 = expand_cases(c1), expand_cases(c2)
    assert len(k1) == len(k2) == 6
    for a, b in zip(k1, k2):
        r1, r2 = run_case(a.definition, None), run_case(b.definition, c2.aircraft_text)
        assert r1["peaks"].keys() == r2["peaks"].keys()
        for n, pk in r1["peaks"].items():
            scale = max(abs(pk["max"]), abs(pk["min"]))
            for k in ("max", "min"):
                assert abs(r2["peaks"][n][k] - pk[k]) <= 1e-9 * scale, (a.name, n, k)
    bad = tmp_path / "bad.toml"
    taxi_on = twin.read_text(encoding="utf-8").replace("[taxi]\nenabled = false\n", "[taxi]\n")
    bad.write_text(taxi_on.replace("fuel_fractions = [0.0]", "fuel_fractions = [0.0, 0.5]", 1)
                   .replace("fuel_fractions = [0.0]\nn_f", "fuel_fractions = [0.5]\nn_f"),
                   encoding="utf-8")
    with pytest.raises(CampaignError) as ei:
        load_campaign(bad)
    msg = "\n".join(ei.value.problems)
    assert "flight_points.SL.fuel_fractions: [0.0, 0.5]" in msg
    assert "taxi.fuel_fractions: [0.5]" in msg
    assert "taxi.enabled" not in msg
    taxi = tmp_path / "taxi.toml"
    taxi.write_text(taxi_on, encoding="utf-8")
    assert len(expand_cases(load_campaign(taxi))) == 7      # the twin maps its gear: taxi allowed
    # an [airframe] without the gear grids: taxi is refused, naming the key
    folder, _, table, _ = beam
    nogear = _write(folder, None, {k: v for k, v in table.items() if k != "gear"},
                    name="nogear.toml")
    bad.write_text(taxi_on.replace(str(beam[3]), str(nogear)), encoding="utf-8")
    with pytest.raises(CampaignError, match=r"taxi.enabled: true but the aircraft's airframe is "
                                            r"modal data \(\[airframe\]\) that maps no landing "
                                            r"gear"):
        load_campaign(bad)


def test_the_modal_file_is_a_regular_file_and_the_model_follows_its_data(beam, tmp_path):
    _, data, table, _ = beam
    fifo = tmp_path / "fifo.npz"
    os.mkfifo(fifo)
    with pytest.raises(AircraftError, match="airframe.modal_file: 'fifo.npz' is not a regular "
                                            "file"):
        load_aircraft(_write(tmp_path, None, dict(table, modal_file="fifo.npz")))
    # the same data elsewhere: the same aircraft (its repr, the FMU's fingerprint, has the
    # data's hash, not the path)
    (tmp_path / "sub").mkdir()
    a = load_aircraft(beam[3])
    b = load_aircraft(_write(tmp_path / "sub", data, table))
    assert a.airframe.modal_file != b.airframe.modal_file
    assert repr(a) == repr(b) and a.airframe.sha256 in repr(a)


def _nastran_axes(data: dict) -> dict:
    """``data`` (aircraft axes: x forward, y up, z starboard) in a deck's usual
    axes: X aft, Y starboard, Z up, written out component by component."""
    out = dict(data)
    x, y, z = data["xyz"].T
    out["xyz"] = np.column_stack([-x, z, y])
    # aircraft component -> (basic component, sign), for translations and rotations
    to = {0: (0, -1.0), 1: (2, 1.0), 2: (1, 1.0), 3: (3, -1.0), 4: (5, 1.0), 5: (4, 1.0)}
    phi = np.empty_like(data["phi"])
    for a, (b, s) in to.items():
        phi[:, b, :] = s * data["phi"][:, a, :]
    out["phi"] = phi
    for what in ("mass", "stiff"):
        r, c, v = data[f"{what}_row"], data[f"{what}_col"], data[f"{what}_val"]
        rb = np.array([6 * (i // 6) + to[i % 6][0] for i in r])
        cb = np.array([6 * (j // 6) + to[j % 6][0] for j in c])
        sg = np.array([to[i % 6][1] * to[j % 6][1] for i, j in zip(r, c)])
        out[f"{what}_row"], out[f"{what}_col"], out[f"{what}_val"] = rb, cb, v * sg
    return out


def test_a_deck_in_x_aft_z_up_axes_comes_in_by_its_axes(beam, models, tmp_path):
    _, data, table, _ = beam
    p = _write(tmp_path, _nastran_axes(data), dict(table, axes=["-x", "z", "y"]))
    twin = build_model(load_aircraft(p), V=150.0, rho=0.6)
    s1, s2 = models[0].system(), twin.system()
    for k in ("A", "B", "C", "D"):
        a, b = getattr(s1, k), getattr(s2, k)
        assert np.linalg.norm(a - b) <= 1e-9 * np.linalg.norm(a), k
    assert [m.label for m in twin.structural.modes()] == \
        [m.label for m in models[0].structural.modes()]
    with pytest.raises(AircraftError, match=r"airframe.axes: \['-x', 'y', 'z'\] is a reflection"):
        load_aircraft(_write(tmp_path, None, dict(table, axes=["-x", "y", "z"])))
    with pytest.raises(AircraftError, match=r"airframe.axes: \['x', 'x', 'z'\] is not allowed"):
        load_aircraft(_write(tmp_path, None, dict(table, axes=["x", "x", "z"])))
    # without the axes the same file is not the symmetric half aircraft of these axes
    ac = load_aircraft(_write(tmp_path, _nastran_axes(data), table))
    with pytest.raises(AircraftModelError):
        build_structural_model(ac)


def test_the_fatigue_sweep_of_a_modal_airframe_is_its_production_point(beam):
    """The modal data hold the engines at their place, so the fatigue study's
    l-bar sweep (which moves the outer engine) has the production point alone,
    and another point asked for is refused, named."""
    from harness.studies.fatigue import sweep_l_bars

    twin = load_aircraft(beam[3])
    e = twin.engine("outer")
    assert sweep_l_bars(twin, quick=False) == [e.l_x1 / e.l_x2]
    assert sweep_l_bars(twin, quick=True, l_bars=[e.l_x1 / e.l_x2]) == [e.l_x1 / e.l_x2]
    with pytest.raises(ValueError, match=r"l_bars: \[0.4\].*\[airframe\]"):
        sweep_l_bars(twin, quick=True, l_bars=[0.4])
    assert len(sweep_l_bars(example_aircraft(), quick=True)) >= 3
