"""SSP 1.0 parameter sets and packages (issue 24, items 2-3): the tuned
mounts as ``.ssv`` files that validate against the SSP schemas fmpy ships,
read back bit for bit by fmpy and by the project's reader, usable wherever a
mount file is; the ``ssp`` package with one variant per scheme; bad
parameter sets refused with one message naming the file, the parameter and
the allowed range, without reading anything outside the file."""

from __future__ import annotations

import os
import zipfile

import numpy as np
import pytest
from epw_mmae.aircraft import example_aircraft
from epw_mmae.engines import preset_inputs

from harness import fmu_run
from harness.mount_file import (
    MountFileError,
    mount_start_values,
    read_mount_file,
    save_mount,
    save_mount_ssv,
)

lxml = pytest.importorskip("lxml.etree", reason="lxml (an fmpy dependency) validates the XML")
ssd = pytest.importorskip("fmpy.ssp.ssd")
SCHEMAS = os.path.join(os.path.dirname(ssd.__file__), "schema")


def _schema(name):
    return lxml.XMLSchema(file=os.path.join(SCHEMAS, name))


@pytest.fixture(scope="module")
def mount():
    # a value with all 17 significant digits, so "bit for bit" means something
    return preset_inputs(example_aircraft(), "fig1", b=1.2345678912345678e6, d=3.3e4 / 7)


def test_ssv_validates_and_reads_back_bit_for_bit(tmp_path, mount):
    p = save_mount_ssv(tmp_path / "tuned_fig1.ssv", mount, meta={"scheme": "fig1", "x": 2})
    schema = _schema("SystemStructureParameterValues.xsd")
    assert schema.validate(lxml.parse(str(p))), schema.error_log
    # fmpy's reader (it validates against the schema too)
    ps = ssd.read_ssv(str(p))
    got = {q.name: float(q.value) for q in ps.parameters}
    assert got == mount_start_values(mount)
    assert {q.unit for q in ps.parameters} == {"N/m", "N.m/rad", "N.s/m", "N.m.s/rad", "N.m.s"}
    # the project's reader: the same inputs and the meta
    mf = read_mount_file(p)
    assert mf.inputs == mount and mf.meta == {"scheme": "fig1", "x": 2}


def test_ssv_and_json_mount_give_the_same_run(tmp_path, mount, fmu):
    """A run with the .ssv mount equals the run with the JSON mount of the
    same values, bit for bit (the FMU gets the same start values)."""
    j = save_mount(tmp_path / "m.json", mount)
    s = save_mount_ssv(tmp_path / "m.ssv", mount)
    t = np.arange(0.0, 1.0, 0.005)
    gust = (t, np.where(t < 0.5, 5.0 * (1.0 - np.cos(2 * np.pi * t / 0.5)), 0.0))
    runs = [fmu_run.simulate(1.0, 0.01, ["outer.pylon_root.M_x", "outer.q_d4"],
                             inputs={"gust.w_y": gust}, mount=read_mount_file(p).inputs,
                             fmu=fmu) for p in (j, s)]
    for name in ("outer.pylon_root.M_x", "outer.q_d4"):
        assert np.array_equal(runs[0][name], runs[1][name])
        assert np.max(np.abs(runs[0][name])) > 0.0


def _bad(tmp_path, mount, name, change):
    p = save_mount_ssv(tmp_path / name, mount)
    p.write_text(change(p.read_text(encoding="utf-8")), encoding="utf-8")
    with pytest.raises(MountFileError) as exc:
        read_mount_file(p)
    msg = str(exc.value)
    assert f"mount file {str(p)!r}" in msg
    return msg


def test_bad_ssv_refused_with_the_parameter_and_range(tmp_path, mount):
    m = _bad(tmp_path, mount, "unknown.ssv",
             lambda x: x.replace('name="outer.b_d1"', 'name="outer.x_d1"'))
    assert '"outer.x_d1": not a mount input' in m and "missing outer.b_d1" in m
    m = _bad(tmp_path, mount, "range.ssv",
             lambda x: x.replace('value="500000000.0" unit="N/m"', 'value="2e13" unit="N/m"', 1))
    assert "20000000000000.0 N/m is out of range (allowed: 0 <=" in m and "<= 1e+12 N/m" in m
    m = _bad(tmp_path, mount, "unit.ssv",
             lambda x: x.replace('unit="N.m.s" />', 'unit="lbf.ft.s" />', 1))
    assert 'the unit of inner.H_p: "lbf.ft.s", the FMU\'s unit is \'N.m.s\'' in m
    m = _bad(tmp_path, mount, "type.ssv",
             lambda x: x.replace('<ssv:Real value="500000000.0" unit="N/m" />',
                                 '<ssv:Integer value="5" />', 1))
    assert "Integer (allowed: one Real" in m
    m = _bad(tmp_path, mount, "nan.ssv",
             lambda x: x.replace('value="500000000.0"', 'value="NaN"', 1))
    assert "nan N/m is out of range" in m
    m = _bad(tmp_path, mount, "malformed.ssv", lambda x: x[: len(x) // 2])
    assert "is not well-formed XML" in m
    m = _bad(tmp_path, mount, "root.ssv",
             lambda x: x.replace("ssv:ParameterSet", "ssv:ParameterSets"))
    assert "is not an SSP 1.0 ParameterSet" in m


def test_ssv_with_entities_is_refused_before_parsing(tmp_path, mount):
    """A document type declaration is refused outright: no entity is
    expanded (billion laughs) and no external entity is read."""
    secret = tmp_path / "secret.txt"
    secret.write_text("do not read me")
    laughs = ('<!DOCTYPE lolz [<!ENTITY lol "lol">' + "".join(
        f'<!ENTITY lol{i} "{("&lol" + (str(i - 1) if i > 1 else "") + ";") * 10}">'
        for i in range(1, 9)) + ']>')
    for name, dtd in (("laughs.ssv", laughs),
                      ("external.ssv", f'<!DOCTYPE x [<!ENTITY s SYSTEM "{secret.as_uri()}">]>')):
        m = _bad(tmp_path, mount, name,
                 lambda x, dtd=dtd: x.replace("?>\n", "?>\n" + dtd + "\n", 1))
        assert "has a document type declaration" in m
        assert "do not read me" not in m


def test_ssv_mount_file_at_the_command_line(tmp_path, mount):
    """--mount FILE.ssv is read by the same policy as a JSON mount file."""
    from harness.mounts import resolve_mount

    ac = example_aircraft()
    p = save_mount_ssv(tmp_path / "fig1.ssv", mount, meta={"scheme": "fig1"})
    m = resolve_mount(ac, "fig1", str(p))
    assert m.kind == "file" and m.inputs == mount
    with pytest.raises(MountFileError, match="holds a fig1 mount, not fig2"):
        resolve_mount(ac, "fig2", str(p))


def test_ssp_package(tmp_path, fmu):
    from harness.ssp import write_ssp

    r = write_ssp(tmp_path / "ssp", fmu=fmu, mount="default")
    pkg = r["package"]
    schema = _schema("SystemStructureDescription.xsd")
    with zipfile.ZipFile(pkg) as z:
        names = set(z.namelist())
        assert {"SystemStructure.ssd", "fig1.ssd", "fig2.ssd", "fig2t.ssd",
                "resources/EnginePylonWing.fmu"} <= names
        for n in sorted(x for x in names if x.endswith(".ssd")):
            assert schema.validate(lxml.fromstring(z.read(n))), (n, schema.error_log)
        for n in sorted(x for x in names if x.endswith(".ssv")):
            assert _schema("SystemStructureParameterValues.xsd").validate(
                lxml.fromstring(z.read(n))), n
        assert z.read("resources/EnginePylonWing.fmu") == fmu.read_bytes()
    # fmpy reads the default variant: one component, the FMU, bound to the original mount
    s = ssd.read_ssd(pkg)
    comp = s.system.elements[0]
    assert comp.source == "resources/EnginePylonWing.fmu"
    assert [b.source for b in comp.parameterBindings] == ["resources/original.ssv"]
    # each variant's parameter set holds that scheme's values
    ac = example_aircraft()
    for scheme in ("fig1", "fig2", "fig2t"):
        assert read_mount_file(r["ssv"][scheme]).inputs == preset_inputs(ac, scheme)
    assert read_mount_file(r["ssv"]["original"]).inputs == preset_inputs(ac, "original")
