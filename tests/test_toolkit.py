"""The harness toolkit (harness.toolkit): the one mount policy of the
studies, the aircraft of a study point and the CSV writer.

The policy (``--mount tuned|default|FILE``): ``tuned`` takes the tune
study's file when it was tuned for the study's settings, and otherwise says
so on stderr and tunes first — never a silent fallback; ``default`` is the
aircraft file's scheme defaults; a file is checked against the aircraft's
engines and the scheme it holds.
"""

from __future__ import annotations

import json
import shutil

import pytest
from epw_mmae import example_aircraft
from epw_mmae.engines import preset_inputs

from harness import fmu_run
from harness.mount_file import MountFileError
from harness.mounts import resolve_mount, resolve_mounts
from harness.toolkit import prepare_aircraft, tuned_mount_file, write_csv


@pytest.fixture(scope="module")
def ac():
    return prepare_aircraft(None, 0.0)


def test_original_and_default_mounts(ac):
    m = resolve_mount(ac, "original")
    assert m.kind == "original" and m.inputs == preset_inputs(ac, "original")
    assert m.as_dict() == {"scheme": "original", "kind": "original",
                           "source": "original mount of the aircraft file", "file": None}
    d = resolve_mount(ac, "fig2", "default")
    s = ac.schemes["fig2"]
    assert d.kind == "default" and d.inputs == preset_inputs(ac, "fig2") and d.bond == 5
    rec = d.as_dict()
    assert rec["engines"] == {e: {"b": s.b, "d": s.d} for e in ac.engine_names}
    assert (rec["b_unit"], rec["d_unit"]) == ("N.m/rad", "N.m.s/rad")
    assert "scheme default of the aircraft file" in rec["source"]
    with pytest.raises(ValueError, match="scheme"):
        resolve_mount(ac, "fig9", "default")


def test_tuned_mount_file_is_used_when_it_fits(ac, tuned, capsys):
    tune_dir, res = tuned
    m = resolve_mount(ac, "fig1", "tuned", tune_dir, quick=True)
    assert m.kind == "tuned" and m.path == tuned_mount_file(tune_dir, "fig1")
    assert m.inputs == fmu_run.load_mount(m.path)
    assert m.as_dict()["engines"] == {e: {"b": v["b"], "d": v["d"]}
                                      for e, v in res["fig1"]["optimum"]["engines"].items()}
    assert m.as_dict()["quick_tuning"] is True
    assert capsys.readouterr().err == ""           # nothing tuned


def test_tuned_mount_for_other_settings_is_tuned_again_and_says_so(ac, tuned, tmp_path, fmu,
                                                                    capsys):
    """A tuned file made for another fuel fraction is not used: the study
    says why and how to make one, tunes (quick) and uses the new file."""
    tune_dir, _ = tuned
    path = tuned_mount_file(tmp_path, "fig2")
    shutil.copy(tuned_mount_file(tune_dir, "fig2"), path)
    doc = json.loads(path.read_text())
    doc["header"]["meta"]["fuel_fraction"] = 0.5
    path.write_text(json.dumps(doc))
    m = resolve_mount(ac, "fig2", "tuned", tmp_path, quick=True, fmu=fmu, processes=1)
    err = capsys.readouterr().err
    assert "tuning fig2 first" in err and "fuel_fraction 0.5 (wanted 0.0)" in err
    assert "python -m harness tune --scheme fig2 --out" in err
    meta = fmu_run.mount_header(path)["meta"]
    assert meta["fuel_fraction"] == 0.0 and meta["quick"] is True
    assert m.kind == "tuned" and "tuned by this run" in m.source
    assert m.inputs == fmu_run.load_mount(path)


def test_quick_tuning_is_not_good_enough_for_a_full_study(ac, tuned, monkeypatch, capsys):
    """A full study does not take a quick tuning: it tunes (here stopped at
    the call, whose arguments are checked)."""
    tune_dir, _ = tuned
    calls = []

    def fake_tune(scheme, **kw):
        calls.append((scheme, kw))
        raise RuntimeError("stop")

    monkeypatch.setattr("harness.studies.tune.tune", fake_tune)
    with pytest.raises(RuntimeError, match="stop"):
        resolve_mount(ac, "fig1", "tuned", tune_dir, quick=False)
    assert "a quick tuning (wanted a full one)" in capsys.readouterr().err
    assert calls[0][0] == "fig1" and calls[0][1]["quick"] is False
    assert calls[0][1]["out"] == tune_dir and calls[0][1]["V"] == 100.0


def test_mount_file_checks(ac, tuned, tmp_path):
    tune_dir, _res = tuned
    f1 = tuned_mount_file(tune_dir, "fig1")
    m = resolve_mount(ac, "fig1", str(f1))
    assert m.kind == "file" and m.path == f1 and m.inputs == fmu_run.load_mount(f1)
    # the file holds a fig1 mount: not the fig2 scheme's
    with pytest.raises(ValueError, match="holds a fig1 mount, not fig2"):
        resolve_mount(ac, "fig2", str(f1))
    # it must name exactly the aircraft's engines
    one = tmp_path / "one.json"
    fmu_run.save_mount(one, {"outer": fmu_run.load_mount(f1)["outer"]})
    with pytest.raises(ValueError, match="engines"):
        resolve_mount(ac, "fig1", str(one))
    with pytest.raises(MountFileError, match="missing.json' cannot be read"):
        resolve_mount(ac, "fig1", str(tmp_path / "missing.json"))
    # a mount file is for one released scheme
    with pytest.raises(ValueError, match="one released scheme"):
        resolve_mounts(ac, ("original", "fig1", "fig2"), str(f1))
    got = resolve_mounts(ac, ("original", "fig1"), str(f1))
    assert [m.kind for m in got.values()] == ["original", "file"]


def test_prepare_aircraft_fuel_and_l_bar():
    ac0 = example_aircraft()
    assert prepare_aircraft(None, None).fuel_fraction == ac0.fuel_fraction
    assert prepare_aircraft(None, 0.25).fuel_fraction == 0.25
    ac = prepare_aircraft(None, 0.0, l_bar=0.6)
    assert ac.engine("outer").l_x1 == pytest.approx(0.6 * ac0.engine("outer").l_x2)
    assert ac.engine("inner").l_x1 == ac0.engine("inner").l_x1
    with pytest.raises(ValueError, match="l_bar"):
        prepare_aircraft(None, 0.0, l_bar=-1.0)


def test_write_csv_header_and_digits(tmp_path):
    p = write_csv(tmp_path / "x.csv", ["a [m]", "b", "c [1]"], [(1.0 / 3.0, "x", 7)])
    assert p.read_text().splitlines() == ["a [m],b,c [1]", "0.33333333,x,7"]
