"""Bad input at the command line (issue 19, items 2-5): every command ends a
bad file or value with one message on stderr and exit status 2, never a
traceback; ``--debug`` shows the traceback; a run the FMU refuses is
reported the same way with the FMU's own log lines.

Each case runs the users' command, ``python -m harness ...``, in a
subprocess from a temporary folder, so what is tested is what a user sees.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from epw_mmae.aircraft import example_aircraft, example_path
from epw_mmae.engines import preset_inputs

from harness.campaign.spec import default_campaign_path
from harness.mount_file import save_mount


def _run(args, cwd, env=None, timeout=300):
    e = {**os.environ, **(env or {})}
    e.pop("EPW_DEBUG", None)
    if env and "EPW_DEBUG" in env:
        e["EPW_DEBUG"] = env["EPW_DEBUG"]
    return subprocess.run([sys.executable, "-m", "harness", *args], cwd=cwd, env=e,
                          capture_output=True, text=True, timeout=timeout)


def _assert_clean_refusal(r, *needles):
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    assert "Traceback" not in r.stderr, r.stderr[-2000:]
    assert r.stderr.startswith("error: "), r.stderr[:500]
    for n in needles:
        assert n in r.stderr, (n, r.stderr[-2000:])


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """The bad files of the issue's cases, each next to a good one."""
    d = tmp_path_factory.mktemp("bad_input")
    good = save_mount(d / "good.json", preset_inputs(example_aircraft(), "fig2"),
                      meta={"scheme": "fig2"})
    doc = json.loads(good.read_text())
    out = {"good": good}

    def mutant(name, change):
        x = json.loads(good.read_text())
        change(x)
        (d / name).write_text(json.dumps(x))
        out[name] = d / name

    mutant("missing_d3.json", lambda x: x["start_values"].pop("outer.d_d3"))
    mutant("units_list.json", lambda x: x["header"].__setitem__("units", ["N/m"]))
    mutant("huge_b.json", lambda x: x["start_values"].__setitem__("outer.b_d1", 2 ** 70))
    mutant("negative.json", lambda x: x["start_values"].__setitem__("inner.d_d2", -1.0))
    mutant("one_engine.json", lambda x: [x["start_values"].pop(k) for k in list(doc["start_values"])
                                         if k.startswith("inner.")])
    (d / "deep.json").write_text("[" * 100_000 + "]" * 100_000)
    out["deep.json"] = d / "deep.json"
    (d / "latin1.json").write_bytes(b'{"outer.b_d1": 1e8, "n\xe9": 1}')
    out["latin1.json"] = d / "latin1.json"
    (d / "not_json.json").write_text("{outer.b_d1 = 1e8}")
    out["not_json.json"] = d / "not_json.json"
    (d / "twice.json").write_text('{"outer.b_d1": 1e8, "outer.b_d1": 2e8}')
    out["twice.json"] = d / "twice.json"

    camp = default_campaign_path().read_text(encoding="utf-8")
    assert 'name = "original"' in camp
    (d / "camp_name_list.toml").write_text(camp.replace('name = "original"',
                                                        'name = ["original"]', 1))
    out["camp_name_list.toml"] = d / "camp_name_list.toml"
    (d / "camp_bad_mount.toml").write_text(
        camp.replace('name = "original"', f'name = "original"\nfile = "{out["huge_b.json"]}"', 1)
        .replace('scheme = "original"', 'scheme = "fig2"', 1))
    out["camp_bad_mount.toml"] = d / "camp_bad_mount.toml"

    ac = example_path().read_text(encoding="utf-8")
    for old, new in (("S_a_lower = 138.0e6", "S_a_lower = 1e300"),
                     ("taxi_hours = 6000.0", "taxi_hours = 1e300"),
                     ("turbulence_hours = 60000.0", "turbulence_hours = 1e20"),
                     ("N_ref = 5.0e8", "N_ref = 5e-324"),
                     ("oleo_stiffness = 1.5e6", "oleo_stiffness = 5e-324"),
                     ("[fatigue]\n", "[fatigue]\nnote = 3\n")):
        assert old in ac, old
        ac = ac.replace(old, new, 1)
    (d / "implausible.toml").write_text(ac)
    out["implausible.toml"] = d / "implausible.toml"
    return out


@pytest.mark.parametrize(("name", "needles"), [
    ("missing_d3.json", ["missing outer.d_d3"]),
    ("units_list.json", ["header.units: ['N/m'] is not an object"]),
    ("huge_b.json", ["outer.b_d1: 1180591620717411303424 N/m is out of range",
                     "<= 1e+12 N/m, the FMU input's range"]),
    ("negative.json", ["inner.d_d2: -1.0 N.s/m is out of range"]),
    ("one_engine.json", ["engines ['outer'], but the aircraft has ['inner', 'outer']"]),
    ("deep.json", ["nests 99999 levels deep (allowed: 8)"]),
    ("latin1.json", ["is not UTF-8 text", "byte 0xe9 at offset 22"]),
    ("not_json.json", ["is not valid JSON"]),
    ("twice.json", ["the key 'outer.b_d1' is given twice"]),
    ("nonexistent.json", ["cannot be read (No such file or directory)"]),
])
def test_mount_file_refused_cleanly(files, tmp_path, name, needles):
    path = files.get(name, tmp_path / name)
    r = _run(["gust", "--quick", "--scheme", "fig2", "--mount", str(path), "--out",
              str(tmp_path / "gust")], cwd=tmp_path)
    _assert_clean_refusal(r, f"mount file {str(path)!r}", *needles)
    assert not (tmp_path / "gust" / "gust.json").exists()


def test_debug_shows_the_traceback(files, tmp_path):
    args = ["gust", "--quick", "--scheme", "fig2", "--mount", str(files["huge_b.json"]),
            "--out", str(tmp_path / "gust")]
    for r in (_run([*args, "--debug"], cwd=tmp_path), _run(["--debug", *args], cwd=tmp_path),
              _run(args, cwd=tmp_path, env={"EPW_DEBUG": "1"})):
        assert r.returncode == 2
        assert "Traceback" in r.stderr and "MountFileError" in r.stderr
        assert "error: 1 problem(s) in mount file" in r.stderr


def test_campaign_file_refused_cleanly(files, tmp_path):
    r = _run(["campaign", str(files["camp_name_list.toml"]), "--check", "--out",
              str(tmp_path / "c")], cwd=tmp_path)
    _assert_clean_refusal(r, "mounts[0].name: ['original'] is not a string")
    # a mount file named by the campaign: its problems, through the same reader
    r = _run(["campaign", str(files["camp_bad_mount.toml"]), "--check", "--out",
              str(tmp_path / "c")], cwd=tmp_path)
    _assert_clean_refusal(r, "mounts[0].file:", "outer.b_d1: 1180591620717411303424 N/m is "
                          "out of range")


def test_implausible_aircraft_refused_whatever_runs(files, tmp_path):
    """Values no aircraft has are refused when the file is read, by every
    command (not only by the study that uses them)."""
    want = ["gear[0].oleo_stiffness: 5e-324 is out of range (allowed: >= 10000",
            "fatigue.S_a_lower: 1e+300 is out of range",
            "fatigue.taxi_hours: 1e+300 is out of range (allowed: >= 0 and <= 1e+06)",
            "fatigue.turbulence_hours: 1e+20 is out of range",
            "fatigue.N_ref: 5e-324 is out of range (allowed: >= 1000",
            "fatigue.note: 3 is not a string"]
    for args in (["modes"], ["flutter", "--v-max", "20"]):
        r = _run([*args, "--aircraft", str(files["implausible.toml"])], cwd=tmp_path)
        _assert_clean_refusal(r, "6 problem(s)", *want)


def test_fmu_refusal_reported_with_its_log(tmp_path, fmu):
    """A value the harness passes on and the FMU refuses at initialisation
    (an airspeed below the FMU's least flight speed): one message with the
    FMU's own log line, exit 2, and nothing on stdout but what a study writes."""
    r = _run(["turbulence", "--quick", "--duration", "10", "--schemes", "fig2", "--mount",
              "default", "--V", "5", "--fmu", str(fmu), "--out", str(tmp_path / "t")],
             cwd=tmp_path)
    _assert_clean_refusal(r, "refused the run: fmi2ExitInitializationMode failed with status 3",
                          "FMU log:", "[ERROR] V: 5.0 is out of range")
    assert "[ERROR]" not in r.stdout


def test_an_internal_error_is_one_message_exit_1(tmp_path):
    """Anything that is not bad input (a bug) ends with one line naming it,
    exit status 1, and the hint to --debug."""
    code = ("import sys, harness.__main__ as m, harness.studies.modes as s\n"
            "def boom(*a, **k):\n    raise ZeroDivisionError('a bug')\n"
            "s.mode_table = boom\nsys.exit(m.main(['modes']))\n")
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr
    assert r.stderr.startswith("internal error: ZeroDivisionError: a bug")
    assert "--debug" in r.stderr
