"""A short seeded fuzz of both FMUs' FMI 2.0 layers under ASan and UBSan
(issue 19, item 6).

``tests/fuzz_host.c`` (its header says what it calls and which invariants it
checks) is compiled here with ``-fsanitize=address,undefined
-fno-sanitize-recover=all`` and run in a process of its own with a timeout,
over fixed seeds; a failure names the seed and the sequence and prints the
command that replays it alone (``--first I --sequences 1 --verbose``).

* The native FMU: ``epw_fmi2.c`` and ``epw_core.c`` from the FMU's
  ``sources/`` compiled with the same sanitizers into a library the host
  loads, with the exported FMU's ``resources/``.  Two exports: a small taxi
  one (2 modes, 28 states: many sequences in seconds) and the session's
  flight FMU (180 states: under ASan each new step size costs a
  discretisation of ~0.1 s per instance, so fewer sequences).  Leaks are
  checked too.
* The Python FMU: the guard (``fmu_src/guard/epw_guard.c``) is compiled with
  the sanitizers (``build_fmu.compile_guard`` with extra flags) and put in
  place of the FMU's guard; pythonfmu's library behind it and the CPython
  interpreter are not rebuilt.  The host (sanitized, so ASan's runtime comes
  first) loads the Python library itself (``--preload``, ``RTLD_GLOBAL``,
  instead of ``LD_PRELOAD``, which would put libpython before ASan).  So
  every access the guard makes is checked, and ASan's allocator, which
  serves the whole process, still catches double and invalid frees and
  writes past a block's end that land in its red zones in pythonfmu and
  numpy; what uninstrumented code reads out of bounds is not seen.  Leak
  detection is off (the embedded interpreter keeps its memory by design).
  The instances are set to the cheap taxi configuration (``--param``:
  on_ground, V = 10 m/s, 2 modes): ~0.5 s per initialisation instead of
  ~1 s, and the guard's paths are the same.  With ``--stale`` freed
  instances are called too (the guard keeps a registry; the native FMU
  documents that it checks a magic number only, so it gets NULL and foreign
  pointers, not freed ones).

Budget on the idle 2-core machine: about a minute for the whole module
(compiles included), one xdist group so that it never runs beside itself.
What the fuzz found before it passed is listed in ``FINDINGS``; each one has
a regression test here.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import fmu_host
import pytest

ROOT = Path(__file__).resolve().parents[1]
TESTS = ROOT / "tests"
HOST = TESTS / "fuzz_host.c"
CC = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
SAN = ("-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer",
       "-g", "-O1")
ASAN_NATIVE = "detect_leaks=1:abort_on_error=0:exitcode=99"
ASAN_PYTHON = "detect_leaks=0:abort_on_error=0:exitcode=99"
UBSAN = "print_stacktrace=1:halt_on_error=1:exitcode=98"

# (seed, sequences, calls per sequence at most, instances at most) per run
TAXI_RUNS = ((1, 130, 60, 3), (2, 130, 60, 3))
FLIGHT_RUNS = ((3, 20, 40, 2),)
PYTHON_RUNS = ((4, 15, 40, 2),)
PYTHON_PARAMS = ("on_ground=true", "V=10", "n_modes=2")

# What the fuzz found before it passed (seed, sequence: the host as it was then).
FINDINGS = (
    ("native, taxi FMU, seed 7 sequence 1131: fmi2GetReal gave fmi2OK and -inf: a finite but "
     "huge state (x = -1.8e308 from a mutated, re-sealed state that the checks rightly take) "
     "overflows C x; an unstable run meets the same just before its step is discarded. Fix: "
     "getReal says fmi2Warning for an output that is not finite (epw_fmi2.c); "
     "test_native_fmu_output_overflow_is_a_warning"),
    ("Python FMU, seed 1 sequence 4: a calculated parameter (modes[k].f) read in initialization "
     "mode, as FMI 2.0 allows, gave fmi2Error 'float() argument must be ... NoneType'. Fix: "
     "the model is built for that get and kept for exitInitializationMode (component.py); "
     "test_calculated_parameters_read_in_initialisation"),
    ("Python FMU, seed 11 sequence 7: an instance name that is not UTF-8 crashed pythonfmu's "
     "fmi2Instantiate (SIGSEGV: a NULL read in PySlaveInstance's constructor). Fix: the shared "
     "instantiate rules refuse a name or a resource path that is not valid UTF-8 "
     "(epw_fmi_args.h), in both FMUs; test_instance_names_that_are_not_utf8_are_refused"),
    ("Python FMU, seed 21 sequence 14: a state saved after a mount input changed mid-run was "
     "refused after a reset ('saved with another model'): setFMUstate rebuilt the model for the "
     "mount inputs as they were at the save, not for the mount the model was built with. Fix: "
     "the state keeps that mount (config_mount, component.py); "
     "test_a_state_saved_after_a_mount_change_restores"),
)

pytestmark = [pytest.mark.xdist_group("fuzz"),
              pytest.mark.skipif(not sys.platform.startswith("linux"),
                                 reason="the fuzz host is a Linux program (dlopen)"),
              pytest.mark.skipif(CC is None, reason="no C compiler (cc/gcc)")]


# --------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------

def _fmi_include():
    from harness import fmu_run
    return fmu_run._build_module().fmi_include_dir()


def _compile(args, what):
    r = subprocess.run([CC, "-std=c99", "-Wall", "-Wextra", "-Werror", *args],
                       capture_output=True, text=True, timeout=300)
    if r.returncode != 0:
        raise AssertionError(f"compiling {what} failed:\n{r.stderr[-4000:]}")


def unzip(fmu, dest):
    with zipfile.ZipFile(fmu) as z:
        z.extractall(dest)
    return Path(dest)


def run_host(exe, fmu_dir, seed, sequences, calls, instances, lib=None, extra=(), env=None,
             asan=ASAN_NATIVE, timeout=300):
    """The host's summary: {"sequences", "calls", "status": {...}, "instantiate": {...},
    "state": {...}, "calls_by_fn": {fn: [ok, warning, discard, error, fatal]}} after
    checking that it exited 0 without a sanitizer report."""
    cmd = [str(exe), str(fmu_dir), "--seed", str(seed), "--sequences", str(sequences),
           "--calls", str(calls), "--instances", str(instances)]
    if lib:
        cmd += ["--lib", str(lib)]
    cmd += list(extra)
    full = {"PATH": "/usr/bin:/bin", "ASAN_OPTIONS": asan, "UBSAN_OPTIONS": UBSAN,
            "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", **(env or {})}
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=full)
    if "LeakSanitizer has encountered a fatal error" in r.stderr:
        # no ptrace here (a container): run again without the leak check
        full["ASAN_OPTIONS"] = asan.replace("detect_leaks=1", "detect_leaks=0")
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=full)
    tail = r.stderr[-6000:] + "\n--- stdout ---\n" + r.stdout[-1500:]
    assert r.returncode == 0, f"the fuzz host exited {r.returncode}:\n{tail}"
    for mark in ("AddressSanitizer", "LeakSanitizer", "runtime error:", "FUZZ FAIL",
                 "FUZZ DIED"):
        assert mark not in r.stderr, tail
    res = parse_summary(r.stdout)
    assert res["sequences"] == res["seq_lines"] == sequences, (res["sequences"], sequences)
    return res


def _fields(line):
    return {k: int(v) for k, v in re.findall(r"(\w+)=(-?\d+)", line)}


def parse_summary(out):
    lines = out.splitlines()
    done = [ln for ln in lines if ln.startswith("FUZZ DONE ")]
    assert len(done) == 1, out[-2000:]
    res = _fields(done[0])
    for key in ("STATUS", "INSTANTIATE", "STATE"):
        (ln,) = [x for x in lines if x.startswith(key + " ")]
        res[key.lower()] = _fields(ln)
    res["by_fn"] = {}
    for ln in lines:
        if ln.startswith("CALL "):
            parts = ln.split()
            res["by_fn"][parts[1]] = [int(x) for x in parts[2:7]]
    res["seq_lines"] = sum(1 for ln in lines if ln.startswith("SEQ "))
    return res


def add(total, res):
    """The sums of several runs' summaries."""
    if not total:
        return res
    out = {k: total[k] + res[k] for k in ("sequences", "legal", "hostile", "calls")}
    for key in ("status", "instantiate", "state"):
        out[key] = {k: total[key][k] + res[key][k] for k in total[key]}
    out["by_fn"] = {f: [a + b for a, b in zip(total["by_fn"][f], res["by_fn"][f])]
                    for f in total["by_fn"]}
    return out


def check_exercised(total, asked, what, discarded_steps=True):
    """The runs did what was asked and went through the error paths."""
    print(what, {k: total[k] for k in ("sequences", "legal", "hostile", "calls")},
          total["status"], total["instantiate"], total["state"])
    assert total["sequences"] == asked, (what, total["sequences"], asked)
    assert total["legal"] > 0 and total["hostile"] > 0, (what, total)
    st, inst, state, fn = total["status"], total["instantiate"], total["state"], total["by_fn"]
    # every kind of status but fmi2Fatal (both FMUs turn every failure into an error)
    assert st["ok"] > 0 and st["warning"] > 0 and st["discard"] > 0 and st["error"] > 0, st
    assert st["fatal"] == 0, st
    # instantiate: good ones, refusals with a message, and the silent ones (no logger)
    assert inst["good"] > 0 and inst["refused"] > 0 and inst["silent"] > 0, inst
    # state bytes: taken back whole, refused truncated / bit-flipped, re-sealed both ways
    assert state["deserialized"] > 0 and state["cut_refused"] > 0, state
    assert state["flip_refused"] > 0 and state["sealed_refused"] > 0, state
    # steps that ran and steps that were refused; gets and sets refused
    for name in ("fmi2DoStep", "fmi2GetReal", "fmi2SetReal", "fmi2DeSerializeFMUstate",
                 "fmi2SetupExperiment", "fmi2ExitInitializationMode"):
        ok, _, _, err, _ = fn[name]
        assert ok > 0 and err > 0, (name, fn[name])
    if discarded_steps:
        assert fn["fmi2DoStep"][2] > 0, fn["fmi2DoStep"]


# --------------------------------------------------------------------------
# fixtures
# --------------------------------------------------------------------------

@pytest.fixture(scope="module")
def host(tmp_path_factory):
    """tests/fuzz_host.c under ASan and UBSan (skipped without the runtime)."""
    d = tmp_path_factory.mktemp("fuzz_host")
    probe = d / "probe.c"
    probe.write_text("int main(void) { return 0; }\n")
    r = subprocess.run([CC, *SAN, str(probe), "-o", str(d / "probe")], capture_output=True,
                       text=True, timeout=120)
    if r.returncode != 0:
        pytest.skip(f"the compiler has no ASan/UBSan runtime: {r.stderr.strip()[-300:]}")
    exe = d / "fuzz_host"
    _compile([*SAN, f"-I{_fmi_include()}", str(HOST), "-o", str(exe), "-ldl", "-lm"],
             "tests/fuzz_host.c")
    return exe


def sanitized_native(fmu, d):
    """The FMU unzipped into d, and its sources/ compiled with the sanitizers."""
    u = unzip(fmu, d / "fmu")
    src = u / "sources"
    lib = d / "native_asan.so"
    _compile([*SAN, "-shared", "-fPIC", f"-I{src}", str(src / "epw_fmi2.c"),
              str(src / "epw_core.c"), "-o", str(lib), "-lm"], "the native FMU's sources/")
    return u, lib


@pytest.fixture(scope="module")
def taxi(tmp_path_factory):
    """A small native taxi export (2 modes), unzipped, and its sanitized library."""
    d = tmp_path_factory.mktemp("fuzz_taxi")
    r = subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--native", "--dest", str(d),
                        "--name", "FuzzTaxi.fmu", "--on-ground", "--V", "10", "--n-modes", "2"],
                       cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    return sanitized_native(d / "FuzzTaxi.fmu", d)


@pytest.fixture(scope="module")
def python_guard(fmu, tmp_path_factory):
    """The Python FMU unzipped with a sanitized guard in place of its own, and
    the environment and Python library a C host needs for it."""
    from fmpy import read_model_description

    import build_fmu
    from harness import host_env as he

    try:
        env = he.host_env()
    except he.HostEnvError as exc:
        pytest.skip(f"this interpreter cannot host the Python FMU in a C host: {exc}")
    d = tmp_path_factory.mktemp("fuzz_python")
    u = unzip(fmu, d / "fmu")
    guard = u / "binaries" / "linux64" / "EnginePylonWing.so"
    assert (guard.parent / f"{build_fmu.INNER_NAME}.so").is_file()
    assert build_fmu.compile_guard("linux64", guard, read_model_description(str(fmu)).guid,
                                   extra_flags=SAN)
    libpython = env.pop("LD_PRELOAD")
    return u, libpython, env


# --------------------------------------------------------------------------
# the fuzz
# --------------------------------------------------------------------------

def test_native_fmu_fuzz_taxi(host, taxi):
    u, lib = taxi
    total = {}
    for seed, n, calls, inst in TAXI_RUNS:
        total = add(total, run_host(host, u, seed, n, calls, inst, lib=lib))
    check_exercised(total, sum(r[1] for r in TAXI_RUNS), "native taxi")
    # a state that is accepted after a mutation and a re-seal (what the checks behind
    # the checksums see)
    assert total["state"]["sealed_accepted"] > 0, total["state"]


def test_native_fmu_fuzz_flight(host, native_fmu, tmp_path):
    u, lib = sanitized_native(native_fmu, tmp_path)
    total = {}
    for seed, n, calls, inst in FLIGHT_RUNS:
        total = add(total, run_host(host, u, seed, n, calls, inst, lib=lib))
    check_exercised(total, sum(r[1] for r in FLIGHT_RUNS), "native flight")


def test_python_fmu_fuzz_guard(host, python_guard):
    u, libpython, env = python_guard
    extra = ["--preload", libpython, "--stale"]
    for p in PYTHON_PARAMS:
        extra += ["--param", p]
    total = {}
    for seed, n, calls, inst in PYTHON_RUNS:
        total = add(total, run_host(host, u, seed, n, calls, inst, extra=extra, env=env,
                                    asan=ASAN_PYTHON, timeout=600))
    # (fewer sequences: a discarded step is not certain among them)
    check_exercised(total, sum(r[1] for r in PYTHON_RUNS), "python", discarded_steps=False)


def test_a_broken_invariant_names_the_seed_and_the_sequence(host, taxi, tmp_path):
    """The failure path itself: an FMU whose getReal says fmi2OK with a NaN
    (a copy of the native one edited to give NaN outputs, and with the check
    of FINDINGS[0] taken out) fails the run with the seed, the sequence and
    the command that replays it, and the replay fails the same way."""
    u, _ = taxi
    src = u / "sources"
    lib = tmp_path / "broken.so"
    code = (src / "epw_fmi2.c").read_text()
    marker = "/* a finite state can still give an output past what a double holds"
    assert marker in code
    # getReal of an output in this broken copy: always NaN, always fmi2OK
    broken = code.replace("static void flush_outputs(Instance *in, size_t nrow, fmi2Real value[])"
                          "\n{\n    size_t i;\n    epw_core_outputs(in->core, in->u, in->rows, "
                          "nrow, in->ybuf);\n    for (i = 0; i < nrow; i++) value[in->pos[i]] = "
                          "in->ybuf[i];",
                          "static void flush_outputs(Instance *in, size_t nrow, fmi2Real value[])"
                          "\n{\n    size_t i;\n    epw_core_outputs(in->core, in->u, in->rows, "
                          "nrow, in->ybuf);\n    for (i = 0; i < nrow; i++) value[in->pos[i]] = "
                          "NAN;")
    assert broken != code
    broken = broken.replace("if (!isfinite(value[k])) {\n                const epw_var *v",
                            "if (0) {\n                const epw_var *v")
    (tmp_path / "epw_fmi2.c").write_text(broken)
    _compile(["-shared", "-fPIC", "-O1", f"-I{src}", str(tmp_path / "epw_fmi2.c"),
              str(src / "epw_core.c"), "-o", str(lib), "-lm"], "the broken copy")
    r = subprocess.run([str(host), str(u), "--lib", str(lib), "--seed", "5", "--sequences",
                        "40"], capture_output=True, text=True, timeout=300,
                       env={"PATH": "/usr/bin:/bin", "ASAN_OPTIONS": ASAN_PYTHON})
    assert r.returncode == 1, r.stderr[-2000:]
    m = re.search(r"FUZZ FAIL seed=5 sequence=(\d+) call=\d+ \(fmi2GetReal\): fmi2GetReal "
                  r"returned fmi2OK and nan", r.stderr)
    assert m, r.stderr[-2000:]
    replay = re.search(r"FUZZ replay: (.*)", r.stderr).group(1).split()
    assert replay[-8:] == ["--seed", "5", "--first", m.group(1), "--sequences", "1",
                           "--verbose", "--no-unload"], replay
    r2 = subprocess.run(replay, capture_output=True, text=True, timeout=300,
                        env={"PATH": "/usr/bin:/bin", "ASAN_OPTIONS": ASAN_PYTHON})
    assert r2.returncode == 1 and f"sequence={m.group(1)} " in r2.stderr, r2.stderr[-2000:]


# --------------------------------------------------------------------------
# regressions: what the fuzz found
# --------------------------------------------------------------------------

def test_native_fmu_output_overflow_is_a_warning(native_fmu):
    """FINDINGS[0]: outputs from a finite state too large for them."""
    pinned = {k: os.environ[k] for k in fmu_host.BLAS_THREADS if k in os.environ}
    r = fmu_host.run_scenario(native_fmu, "huge_state", driver=TESTS / "native_driver.py",
                              env=pinned, timeout=300)
    assert r["deserialize"] == 0 and r["set"] == 0, r
    assert r["n_not_finite"] > 0, r                     # the overflow is there
    assert r["get"] == 1, r                             # fmi2Warning, not fmi2OK
    assert any("is not finite" in m for m in r["messages"]), r["messages"]


@pytest.mark.parametrize("kind", ["python", "native"])
def test_calculated_parameters_read_in_initialisation(kind, fmu, native_fmu):
    """FINDINGS[1]: modes[k].f / .zeta read in initialization mode are the
    values the instance has after exitInitializationMode (the Python FMU
    builds its model for the read and keeps it; the native one has them from
    its export)."""
    r = fmu_host.run_scenario(fmu if kind == "python" else native_fmu,
                              "calculated_in_initialisation",
                              driver=TESTS / "instantiate_driver.py", timeout=300,
                              env={"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"})
    assert (r["init"], r["run"]) == (0, 0) and r["exit"] <= 1, r
    assert r["errors"] == [], r["errors"]
    assert r["values_init"] == r["values_run"], r
    assert r["values_init"][0] > 0.0, r                 # modes[1].f [Hz]


@pytest.mark.parametrize("kind", ["python", "native"])
def test_a_state_saved_after_a_mount_change_restores(kind, fmu, native_fmu):
    """FINDINGS[3]: after a reset and a new initialisation, and in a fresh
    instance, the state continues exactly as the original."""
    r = fmu_host.run_scenario(fmu if kind == "python" else native_fmu,
                              "state_after_mount_change",
                              driver=TESTS / "instantiate_driver.py", timeout=300,
                              env={"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"})
    calls = {k: r[k] for k in ("get", "serialize", "reset", "set", "deserialize", "set_b")}
    assert set(calls.values()) == {0}, (calls, r["errors"])
    assert r["init"] <= 1 and r["statuses"] == [0, 0], r
    assert r["errors"] == [], r["errors"]
    assert max(abs(v) for row in r["y1"] for v in row) > 0.0
    assert r["y2"] == r["y1"] and r["y3"] == r["y1"]


@pytest.fixture(scope="module")
def instantiate_host(tmp_path_factory):
    exe = tmp_path_factory.mktemp("instantiate_host") / "instantiate_host"
    _compile(["-O1", f"-I{_fmi_include()}", str(TESTS / "instantiate_host.c"), "-o", str(exe),
              "-ldl"], "tests/instantiate_host.c")
    return exe


@pytest.mark.parametrize("kind", ["python", "native"])
def test_instance_names_that_are_not_utf8_are_refused(kind, fmu, native_fmu, instantiate_host,
                                                      tmp_path):
    """FINDINGS[2]: an instance name or a resource path that is not UTF-8 is
    refused by the shared rules with one message, before pythonfmu sees it;
    a UTF-8 name still instantiates (the Python FMU in a C host with the
    host variables of ``python -m harness host-env``)."""
    from fmpy import read_model_description

    from harness import host_env as he

    path, ident = (fmu, "EnginePylonWing") if kind == "python" else (native_fmu,
                                                                       "EnginePylonWingNative")
    u = unzip(path, tmp_path / "u")
    lib = u / "binaries" / "linux64" / f"{ident}.so"
    guid = read_model_description(str(path)).guid
    res = (u / "resources").resolve()
    odd = tmp_path / "res-\udcff"                        # the byte 0xFF in a file name
    os.symlink(res, odd)
    env = {"PATH": "/usr/bin:/bin"}
    if kind == "python":
        try:
            env.update(he.host_env(), OPENBLAS_NUM_THREADS="1", LC_ALL="C.UTF-8")
        except he.HostEnvError as exc:
            pytest.skip(f"this interpreter cannot host the Python FMU in a C host: {exc}")
    cases = [("not_utf8_name", res.as_uri(), ("fmi2Instantiate: instanceName is not valid UTF-8 "
                                               "(FMI 2.0 strings are UTF-8)")),
             ("good", "file://" + str(tmp_path) + "/res-%FF",
              (f"fmi2Instantiate: fmuResourceLocation file://{tmp_path}/res-%FF names a path "
               "that is not valid UTF-8")),
             ("utf8_name", res.as_uri(), None)]
    for case, loc, want in cases:
        r = subprocess.run([os.fsencode(str(instantiate_host)), os.fsencode(str(lib)),
                            guid.encode(), case.encode(), os.fsencode(loc)],
                           capture_output=True, timeout=120, env=env)
        out = r.stdout.decode("utf-8", "replace")
        assert r.returncode == 0, (case, r.returncode, r.stderr.decode()[-2000:])
        if want is None:
            assert "RESULT INSTANCE" in out, (case, out, r.stderr.decode()[-2000:])
        else:
            assert "RESULT NULL" in out and want in out, (case, out)
