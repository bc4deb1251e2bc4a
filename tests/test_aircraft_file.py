"""Aircraft files are user data: they never crash, hang or give silent nonsense.

- Reading: only a regular file is read (a FIFO, /dev/zero, a directory are
  refused without being opened for a blocking read), at most
  ``limits.AIRCRAFT_FILE_MAX_BYTES``, UTF-8 text, TOML nested at most
  ``limits.TOML_MAX_DEPTH`` deep.  Each of these loads runs in a subprocess
  that must answer within 5 s after its imports, so a hang fails the test
  instead of stalling the suite.
- Values: every vector and number finite, the mount values within
  :mod:`epw_mmae.limits`, engines on the starboard half within the span.
- Models: a validated aircraft whose model cannot be built gives one
  :class:`AircraftModelError` naming the cause, the numerical error chained.
- ``python -m harness modes``: problems on stderr, exit status 2, no traceback.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import os
import select
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as la
from epw_mmae import (
    AircraftError,
    build_structural_model,
    example_aircraft,
    limits,
    load_aircraft,
)
from epw_mmae.aircraft import B_D_MIN, AircraftModelError, example_path, with_overrides
from epw_mmae.statespace import build_model
from epw_mmae.structural import _flexibility
from epw_mmae.structure.model import build_structure
from epw_mmae.structure.modes import FlexibilityError, ModeCountError, basic_forms
from test_aircraft_fuzz import to_toml

try:
    import tomllib
except ModuleNotFoundError:     # Python 3.10: the backport
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
LOAD_TIMEOUT_S = 5.0     # for the load itself, after the child's imports
IMPORT_TIMEOUT_S = 120.0  # a loaded machine can be slow to import numpy and scipy

# The child imports, says "ready", then loads the file named on its command
# line and prints the outcome as one JSON line.  ``swap`` makes os.stat report
# a regular file, as if a FIFO had been swapped in after the check.
_CHILD = textwrap.dedent("""
    import json, os, stat, sys
    from epw_mmae import AircraftError, aircraft
    from epw_mmae.aircraft import files as aircraft_files
    path, swap = sys.argv[1], sys.argv[2] == "swap"
    if swap:
        real_stat = os.stat
        def fake_stat(p, *a, **k):
            s = real_stat(p, *a, **k)
            return os.stat_result((stat.S_IFREG | 0o644,) + tuple(s)[1:6] + (10,) + tuple(s)[7:])
        aircraft_files.os = type(os)("os_with_fake_stat")
        aircraft_files.os.__dict__.update(os.__dict__)
        aircraft_files.os.stat = fake_stat
    print("ready", flush=True)
    try:
        aircraft.load_aircraft(path)
        print(json.dumps({"outcome": "loaded"}), flush=True)
    except AircraftError as exc:
        print(json.dumps({"outcome": "AircraftError", "problems": exc.problems}), flush=True)
    except BaseException as exc:
        print(json.dumps({"outcome": type(exc).__name__, "message": str(exc)[:500]}), flush=True)
""")


class _Lines:
    """Lines of a child's stdout, each waited for at most a given time."""

    def __init__(self, stream):
        self.fd = stream.fileno()
        self.buf = b""

    def next(self, timeout: float) -> str:
        deadline = time.monotonic() + timeout
        while b"\n" not in self.buf:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self.fd], [], [], left)[0]:
                raise TimeoutError
            chunk = os.read(self.fd, 65536)
            if not chunk:
                raise EOFError(self.buf.decode(errors="replace"))
            self.buf += chunk
        line, self.buf = self.buf.split(b"\n", 1)
        return line.decode()


def load_in_child(path, swap: bool = False) -> dict:
    """Load ``path`` in a fresh interpreter; the load must finish within
    LOAD_TIMEOUT_S of the child's imports."""
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, "-c", _CHILD, str(path), "swap" if swap else "-"],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, cwd=ROOT, env=env)
    try:
        lines = _Lines(proc.stdout)
        try:
            assert lines.next(IMPORT_TIMEOUT_S) == "ready"
            line = lines.next(LOAD_TIMEOUT_S)
        except TimeoutError:
            pytest.fail(f"load_aircraft({str(path)!r}) did not return within "
                        f"{LOAD_TIMEOUT_S} s (it hangs)")
        except EOFError as exc:
            pytest.fail(f"the child loading {str(path)!r} died: {exc}")
        return json.loads(line)
    finally:
        proc.kill()
        proc.wait()
        proc.stdout.close()


def _one_problem(result: dict) -> str:
    assert result["outcome"] == "AircraftError", result
    assert len(result["problems"]) == 1, result["problems"]
    return result["problems"][0]


# ---------------------------------------------------------------- the file itself
@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this system")
def test_fifo_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "aircraft.toml"
    os.mkfifo(fifo)
    msg = _one_problem(load_in_child(fifo))
    assert str(fifo) in msg and "is a FIFO, not a regular file" in msg


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this system")
def test_fifo_swapped_in_after_the_check_does_not_block(tmp_path):
    # os.stat is made to call the FIFO a regular file: the open must not
    # block and the descriptor's own fstat must refuse it
    fifo = tmp_path / "aircraft.toml"
    os.mkfifo(fifo)
    msg = _one_problem(load_in_child(fifo, swap=True))
    assert "is a FIFO, not a regular file" in msg


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="no /dev/zero")
def test_dev_zero_is_refused():
    msg = _one_problem(load_in_child("/dev/zero"))
    assert "'/dev/zero' is a character device, not a regular file" in msg


def test_directory_is_refused(tmp_path):
    msg = _one_problem(load_in_child(tmp_path))
    assert "is a directory, not a regular file" in msg


def test_binary_files_are_refused(tmp_path):
    png = tmp_path / "picture.toml"
    png.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(1, 256)) * 10)
    msg = _one_problem(load_in_child(png))
    assert "is not UTF-8 text (binary?)" in msg and "offset 0" in msg
    nul = tmp_path / "nul.toml"
    nul.write_bytes(b'name = "x"\n\x00\x00')
    msg = _one_problem(load_in_child(nul))
    assert "is not UTF-8 text (binary?)" in msg and "NUL" in msg


def test_deeply_nested_toml_is_refused(tmp_path):
    deep = tmp_path / "deep.toml"
    deep.write_text("a = " + "[" * 10_000 + "]" * 10_000 + "\n")
    msg = _one_problem(load_in_child(deep))
    assert f"nests 10000 levels deep (allowed: {limits.TOML_MAX_DEPTH})" in msg


def test_too_large_file_is_refused(tmp_path):
    big = tmp_path / "big.toml"
    big.write_text("# padding\n" * 500_000)          # 5 MB of comments: valid TOML
    msg = _one_problem(load_in_child(big))
    assert "is 5 MB (5000000 bytes), larger than the 1 MB limit (1000000 bytes)" in msg


def test_nesting_within_the_parser_reach_is_measured(tmp_path):
    # deep enough to break the aircraft format, shallow enough for tomllib:
    # the parsed data's own depth is reported; dotted keys nest tables too
    p = tmp_path / "deep.toml"
    p.write_text("a = " + "[" * 20 + "]" * 20 + "\n")
    with pytest.raises(AircraftError, match=r"nests 20 levels deep \(allowed: 8\)"):
        load_aircraft(p)
    p.write_text(".".join(["k"] * 12) + " = 1\n")
    with pytest.raises(AircraftError, match=r"nests 11 levels deep \(allowed: 8\)"):
        load_aircraft(p)


def test_integer_too_long_for_python_is_invalid_toml(tmp_path):
    p = tmp_path / "digits.toml"
    p.write_text("name = 1" + "0" * 5000 + "\n")
    with pytest.raises(AircraftError, match="is not valid TOML"):
        load_aircraft(p)


def test_byte_order_mark_is_named(tmp_path):
    p = tmp_path / "bom.toml"
    p.write_bytes(b"\xef\xbb\xbf" + example_path().read_bytes())
    with pytest.raises(AircraftError, match="starts with a byte-order mark"):
        load_aircraft(p)


def test_errors_survive_pickling():
    # e.g. raised in a worker process of a parallel study
    import pickle
    err = pickle.loads(pickle.dumps(AircraftModelError(["x: 1 is out of range"], "file.toml")))
    assert type(err) is AircraftModelError
    assert err.problems == ["x: 1 is out of range"] and err.source == "file.toml"


def test_example_file_reads_as_the_built_in_example():
    assert load_aircraft(example_path()) == example_aircraft()


# ---------------------------------------------------------------- values
def _data() -> dict:
    return tomllib.loads(example_path().read_text(encoding="utf-8"))


def _write(tmp_path, data: dict, name: str = "aircraft.toml") -> Path:
    p = tmp_path / name
    p.write_text(to_toml(data))
    return p


def _problems(tmp_path, data: dict) -> list[str]:
    with pytest.raises(AircraftError) as info:
        load_aircraft(_write(tmp_path, data))
    return info.value.problems


def _engine(data: dict, name: str) -> dict:
    return next(e for e in data["engines"] if e["name"] == name)


def test_nan_in_a_vector_names_the_key(tmp_path):
    d = _data()
    d["wing"]["root"][0] = math.nan
    _engine(d, "outer")["attach"][1] = math.nan
    _engine(d, "inner")["pylon"]["root"][2] = math.inf
    probs = _problems(tmp_path, d)
    assert "wing.root[0]: nan is not finite" in probs
    assert "engines.outer.attach[1]: nan is not finite" in probs
    assert "engines.inner.pylon.root[2]: inf is not finite" in probs


def test_engine_outside_the_span_names_the_key_and_distance(tmp_path):
    d = _data()
    semi_span = d["wing"]["semi_span"]
    e = _engine(d, "outer")
    e["attach"][2] = semi_span + 80.0
    e["pylon"]["root"][2] = semi_span + 80.0
    probs = _problems(tmp_path, d)
    msg = next(p for p in probs if p.startswith("engines.outer.attach:"))
    assert "80.00 m outboard of the wing tip" in msg and "outside the span" in msg
    assert any(p.startswith("engines.outer.pylon.root:") and "outboard of the wing tip" in p
               for p in probs)


def test_attachment_point_far_from_its_pylon_root(tmp_path):
    # the pylon root on the wing, the engine 80 m outboard of it: a pylon
    # 80 m long and beyond the tip
    d = _data()
    _engine(d, "inner")["attach"][2] += 80.0
    probs = _problems(tmp_path, d)
    assert any(p.startswith("engines.inner.attach:") and "outboard of the wing tip" in p
               for p in probs)
    d = _data()
    _engine(d, "inner")["attach"][0] += 40.0      # 40 m forward of the wing
    probs = _problems(tmp_path, d)
    assert any(p.startswith("engines.inner.attach:") and "a pylon longer than 2 local wing "
               "chords" in p for p in probs), probs


def test_engine_mirrored_to_the_port_side_names_the_key(tmp_path):
    d = _data()
    e = _engine(d, "outer")
    e["attach"][2] = -e["attach"][2]
    e["pylon"]["root"][2] = -e["pylon"]["root"][2]
    probs = _problems(tmp_path, d)
    for key in ("engines.outer.attach", "engines.outer.pylon.root"):
        msg = next(p for p in probs if p.startswith(key + ":"))
        assert "z = -19.79 m is on the port side" in msg and "z >= 0" in msg


def test_huge_bond_stiffness_names_the_key(tmp_path):
    d = _data()
    _engine(d, "inner")["mount"]["b_d"][0] = 1e300
    d["schemes"]["fig1"]["d"] = 1e300
    _engine(d, "outer")["H_p"] = -1e300
    probs = _problems(tmp_path, d)
    assert (f"engines.inner.mount.b_d[0]: 1e+300 is out of range (allowed: >= {B_D_MIN:g} and <= "
            f"{limits.B_D_MAX:g})") in probs
    assert any(p.startswith("schemes.fig1.d: 1e+300 is out of range") for p in probs)
    assert any(p.startswith("engines.outer.H_p: -1e+300 is out of range") for p in probs)


def test_every_mount_bound_is_inclusive(tmp_path):
    # the largest allowed values are accepted and give finite modes
    d = _data()
    for e in d["engines"]:
        e["mount"]["b_d"] = [limits.B_D_MAX] * 6
        e["mount"]["d_d"] = [limits.D_D_MAX] * 6
        e["H_p"] = limits.H_P_MAX
    ac = load_aircraft(_write(tmp_path, d))
    modes = build_structural_model(ac).modes()
    assert modes and all(np.isfinite(m.f_hz) and np.isfinite(m.zeta) for m in modes)


def test_wrong_shapes_and_types_are_problems_not_crashes(tmp_path):
    d = _data()
    d["fuselage"]["point_masses"] = {"a": 1}      # a table for an array of tables
    d["gear"] = 5
    d["engines"][0]["name"] = "in.ner"           # becomes part of output names
    d["wing"]["EI_vertical"] = 10**400           # an integer too large for a float
    probs = _problems(tmp_path, d)
    assert any(p.startswith("fuselage.point_masses:") for p in probs)
    assert any(p.startswith("gear: 5 must be an array of tables") for p in probs)
    assert any(p.startswith("engines[0].name: 'in.ner' is not allowed") for p in probs)
    assert any(p.startswith("wing.EI_vertical: 1000") and "too large for a float" in p
               and len(p) < 200 for p in probs)


def test_model_size_is_bounded(tmp_path):
    d = _data()
    d["fuselage"]["n_elements"] = 400
    d["wing"]["n_elements"] = 400
    probs = _problems(tmp_path, d)
    assert any(p.startswith("n_elements: the model would have up to") for p in probs)


def test_problems_across_parts_are_reported_with_the_others(tmp_path):
    d = _data()
    d["wing"]["root"][0] = 28.0          # forward of the nose
    d["wing"]["spanwise"] = 1.0          # an unknown key
    probs = _problems(tmp_path, d)
    assert any(p.startswith("wing.spanwise: unknown key") for p in probs)
    assert any(p.startswith("wing.root: x = 28.0 m is not on the fuselage") for p in probs)


@pytest.fixture(scope="module")
def example():
    return example_aircraft()


def test_overrides_of_the_wrong_type(example):
    with pytest.raises(AircraftError) as info:
        with_overrides(example, fuel_fraction="half", engines={"outer": {"l_x1": None}})
    assert info.value.problems == ["fuel_fraction: 'half' is not a number",
                                   "engines.outer.l_x1: None is not a number"]


# ---------------------------------------------------------------- models
def _massless_wing(d):
    w = d["wing"]
    w["mass_per_length"] = w["polar_inertia_per_length"] = w["fuel_mass_per_length"] = 0.0
    w["mass_offset"] = 0.0


def _floppy_outer_pylon(d):
    py = _engine(d, "outer")["pylon"]
    for k in ("EI_vertical", "EI_lateral", "GJ", "EA"):
        py[k] = 1e-6


def _model_error(tmp_path, mutate, builder=build_structural_model) -> AircraftModelError:
    d = _data()
    mutate(d)
    ac = load_aircraft(_write(tmp_path, d))      # a valid file ...
    with pytest.raises(AircraftModelError) as info:   # ... without a sound model
        builder(ac)
    assert len(info.value.problems) == 1
    return info.value


def test_singular_mass_matrix_is_named(tmp_path):
    err = _model_error(tmp_path, _massless_wing)
    msg = err.problems[0]
    assert "the mass matrix is not positive definite: a mass or inertia is zero" in msg
    assert "the wing node at" in msg
    assert isinstance(err.__cause__, la.LinAlgError)
    assert isinstance(err, AircraftError) and isinstance(err, ValueError)


def test_disconnected_part_is_named(example):
    """A mechanism: the outer pylon's elements carry no stiffness, so its
    nodes and the engine float free.  Refused with the place, whatever the
    CPU (the Cholesky pivot of the scaled stiffness, not a frequency)."""
    st = build_structure(example)
    K = sum(A for c, A in st.K_cat.items() if not c.startswith("pylon.outer"))
    loose = dataclasses.replace(st, K=K)
    with pytest.raises(FlexibilityError) as info:
        basic_forms(loose)
    msg = _flexibility(loose, info.value)
    assert "rigid-body motions (surge, plunge and pitch) held" in msg and "is not stiff" in msg
    assert "a part is not connected" in msg and "check pylon attach points and links" in msg
    assert "pylon.outer" in msg


def test_soft_pylon_is_a_low_mode_not_a_mechanism(tmp_path):
    """Pylon stiffnesses of 1e-6 (N m^2, N): once refused by a 0.05 Hz
    threshold, now a connected part with its own (very low) modes, the
    engine and pylon swinging below 1e-5 Hz, each moving the outer pylon
    most."""
    d = _data()
    _floppy_outer_pylon(d)
    forms = build_structural_model(load_aircraft(_write(tmp_path, d))).forms
    st = forms.structure
    f = forms.f_hz[2:]
    assert np.all(f[:4] < 1e-5) and np.all(f[:4] > 0)
    u = np.abs(forms.phi_gh[:, 2:6]).reshape(st.n_nodes, 6, 4)[:, :3].max(axis=1)
    assert {st.component[i] for i in np.argmax(u, axis=0)} == {"pylon.outer"}


def test_fine_mesh_is_no_longer_refused(tmp_path):
    """200 tail elements of about 8 cm: the stiffest DOF is 1e6 times stiffer
    than with the default mesh, which once hid the rigid-body modes in
    round-off (the modes were solved on the whole structure).  Solved in the
    rigid motions' complement, the fine tail converges to the coarse one."""
    d = _data()
    coarse = build_structural_model(load_aircraft(_write(tmp_path, d)))
    d["tail"]["n_elements"] = 200
    fine = build_structural_model(load_aircraft(_write(tmp_path, d)))
    f_c, f_f = coarse.forms.f_hz[2:8], fine.forms.f_hz[2:8]
    # the lowest modes of the aircraft barely involve the tail's mesh
    np.testing.assert_allclose(f_f, f_c, rtol=2e-3)
    assert fine.forms.kind[:2] == ("plunge", "pitch")


def test_rotation_without_translation_is_named(tmp_path):
    # clamped at the fuselage, the tail (mass axis on its elastic axis) has
    # a torsion mode with round-off translations: no 1 m normalisation
    err = _model_error(tmp_path, lambda d: d["settings"].update(support="clamped"))
    assert "turns the tail" in err.problems[0] and "a rotation with no translation" in \
        err.problems[0]
    d = _data()
    d["settings"]["support"] = "clamped"
    d["tail"]["mass_offset"] = [-0.3, -0.1]
    modes = build_structural_model(load_aircraft(_write(tmp_path, d))).modes()
    assert modes and all(np.isfinite(m.f_hz) and m.f_hz > 0 for m in modes)


def test_more_modes_than_the_structure_has(tmp_path):
    err = _model_error(tmp_path, lambda d: d["settings"].update(n_modes=500))
    assert err.problems[0].startswith("settings.n_modes: 500 is out of range (allowed: 1 .. ")
    assert isinstance(err.__cause__, ModeCountError)


def test_state_space_model_fails_the_same_way(tmp_path):
    err = _model_error(tmp_path, _massless_wing, lambda ac: build_model(ac, "flight", V=100.0))
    assert "the mass matrix is not positive definite" in err.problems[0]


def test_bad_arguments_are_not_aircraft_errors(example):
    for call in (lambda: build_structural_model(example, "air"),
                 lambda: build_structural_model(example, n_modes=0),
                 lambda: build_model(example, V=-1.0),
                 lambda: build_model(example, rho=math.nan)):
        with pytest.raises(ValueError) as info:
            call()
        assert not isinstance(info.value, AircraftError)


def test_ground_case_needs_both_gear_legs(tmp_path):
    d = _data()
    d["gear"] = [g for g in d["gear"] if g["name"] == "main"]
    ac = load_aircraft(_write(tmp_path, d))
    assert build_structural_model(ac, "flight").modes()
    with pytest.raises(AircraftModelError, match="a nose and a main leg"):
        build_structural_model(ac, "ground")


# ---------------------------------------------------------------- the CLI
def _cli(*args) -> subprocess.CompletedProcess:
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "harness", "modes", *args], capture_output=True,
                          text=True, cwd=ROOT, env=env, timeout=300)


def test_modes_cli_reports_problems_with_status_2(tmp_path):
    bad = copy.deepcopy(_data())
    _engine(bad, "outer")["attach"][2] = -19.79
    res = _cli("--aircraft", str(_write(tmp_path, bad)))
    assert res.returncode == 2, res
    assert "Traceback" not in res.stderr and res.stdout == ""
    assert "engines.outer.attach: z = -19.79 m is on the port side" in res.stderr
    d = _data()
    _massless_wing(d)
    res = _cli("--aircraft", str(_write(tmp_path, d, "massless.toml")), "--json")
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "the mass matrix is not positive definite" in res.stderr


def test_modes_cli_needs_the_schemes_it_lists(tmp_path):
    d = _data()
    del d["schemes"]
    res = _cli("--aircraft", str(_write(tmp_path, d)))
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "schemes.fig1: missing" in res.stderr and "schemes.fig2: missing" in res.stderr
