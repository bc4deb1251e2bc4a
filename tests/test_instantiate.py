"""fmi2Instantiate's arguments and the FMU state over the life cycle, on
both FMUs (the Python one behind its guard, and the native one).

* Bad arguments, in a tiny C host of the test's own (``tests/instantiate_host.c``,
  compiled here: fmpy cannot pass a NULL instance name or NULL callbacks)
  that loads the FMU's binary and calls fmi2Instantiate once, in a process
  per call (pythonfmu crashed its host on some of these): a NULL, empty or
  blank instance name, NULL callbacks, no logger, model exchange, a location
  that is not a file URI, a folder that does not exist, a file, a folder
  without the FMU's resources.  Each gives NULL, the process exits 0, and
  the two FMUs log the same text (the rules and the messages are one table,
  ``fmu_src/native/epw_fmi_args.h``, compiled into both); only the file a
  folder lacks is each FMU's own.  A good instantiate still works.
* The FMU state taken right after instantiation, after
  enterInitializationMode and after a few steps: get / set and serialise /
  deserialise into a fresh instance, each continuing exactly as the
  original (``tests/instantiate_driver.py`` through fmpy, in a process of
  its own).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmu_host import run_scenario

ROOT = Path(__file__).resolve().parents[1]
HOST = ROOT / "tests" / "instantiate_host.c"
DRIVER = ROOT / "tests" / "instantiate_driver.py"
CC = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
LINUX = sys.platform.startswith("linux")
OK, ERROR = 0, 3
NEED = "(FMI 2.0 requires a non-empty instance name)"
# what each FMU's resources folder must hold (the first it finds missing is named)
FIRST_NEEDED = {"python": "file EnginePylonWing.py", "native": "file model.bin"}


@pytest.fixture(scope="module")
def hosts(fmu, native_fmu, tmp_path_factory):
    """{"python"|"native": (library, guid, resources folder)}, the compiled
    host, and a folder with a file and an empty folder in it."""
    if CC is None:
        pytest.skip("no C compiler (cc/gcc)")
    if not LINUX:
        pytest.skip("the C host is a Linux program")
    from fmpy import read_model_description

    from harness import fmu_run

    d = tmp_path_factory.mktemp("instantiate")
    exe = d / "instantiate_host"
    inc = fmu_run._build_module().fmi_include_dir()
    r = subprocess.run([CC, "-std=c99", "-O1", "-Wall", "-Wextra", "-Werror", f"-I{inc}",
                        str(HOST), "-o", str(exe), "-ldl"], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0 and not r.stderr.strip(), r.stderr
    fmus = {}
    for kind, path, ident in (("python", fmu, "EnginePylonWing"),
                              ("native", native_fmu, "EnginePylonWingNative")):
        unz = d / kind
        with zipfile.ZipFile(path) as z:
            z.extractall(unz)
        fmus[kind] = (unz / "binaries" / "linux64" / f"{ident}.so",
                      read_model_description(str(path)).guid, (unz / "resources").resolve())
    (d / "a_file").write_text("not a folder\n")
    (d / "no_resources").mkdir()
    return exe, fmus, d


def call(hosts, kind, case, location, env=None, lib=None):
    """(exit status, [(status, category, name, message)], result, stderr) of
    one fmi2Instantiate in a process of its own (``lib``: the FMU's binary
    in another unzipped copy)."""
    exe, fmus, _ = hosts
    lib0, guid, _ = fmus[kind]
    lib = lib or lib0
    full = {"PATH": "/usr/bin:/bin", **(env or {})}
    r = subprocess.run([str(exe), str(lib), guid, case, location], capture_output=True,
                       text=True, timeout=120, env=full)
    logs, result = [], None
    for line in r.stdout.splitlines():
        if line.startswith("LOG "):
            st, cat, rest = line[4:].split(" ", 2)
            name, msg = rest[1:].split("] ", 1)
            logs.append((int(st), cat, name, msg))
        elif line.startswith("RESULT "):
            result = line[7:]
    return r.returncode, logs, result, r.stderr


def _bad_cases(hosts):
    """(tag, case, location, the expected message or None: nothing logged)."""
    _, _, d = hosts

    def good(kind):
        return hosts[1][kind][2].as_uri()

    nowhere = d / "nowhere"
    a_file, empty = d / "a_file", d / "no_resources"
    return [
        ("null_name", "null_name", good, f"fmi2Instantiate: instanceName is NULL {NEED}"),
        ("empty_name", "empty_name", good, f'fmi2Instantiate: instanceName "" is empty {NEED}'),
        ("blank_name", "blank_name", good,
         f'fmi2Instantiate: instanceName "   " is blank {NEED}'),
        ("null_functions", "null_functions", good, None),
        ("null_logger", "null_logger", good, None),
        ("model_exchange", "model_exchange", good,
         ("fmi2Instantiate: this FMU is for co-simulation only (fmuType = 0; "
         "fmi2CoSimulation = 1)")),
        ("http", "good", lambda k: "http://x/",
         "fmi2Instantiate: fmuResourceLocation http://x/ is not a file URI (file:///...)"),
        ("nonexistent", "good", lambda k: "file:///nonexistent/",
         ("fmi2Instantiate: fmuResourceLocation file:///nonexistent/: /nonexistent does not "
         "exist (the FMU needs its resources folder)")),
        ("missing", "good", lambda k: nowhere.as_uri(),
         (f"fmi2Instantiate: fmuResourceLocation {nowhere.as_uri()}: {nowhere} does not exist "
         "(the FMU needs its resources folder)")),
        ("a_file", "good", lambda k: a_file.as_uri(),
         (f"fmi2Instantiate: fmuResourceLocation {a_file.as_uri()}: {a_file} is not a folder "
         "(the FMU needs its resources folder)")),
        ("no_resources", "good", lambda k: empty.as_uri(),
         (f"fmi2Instantiate: fmuResourceLocation {empty.as_uri()}: the folder {empty} has no "
         "{NEEDED} (is it this FMU's resources folder?)")),
        ("no_location", "good", lambda k: "-",
         "fmi2Instantiate: no fmuResourceLocation (the FMU needs its resources folder)"),
        ("other_host", "good", lambda k: "file://otherhost/x",
         ("fmi2Instantiate: fmuResourceLocation file://otherhost/x names the host otherhost: "
         "only local files are supported")),
    ]


def test_bad_arguments_give_null_and_the_same_message_from_both_fmus(hosts):
    seen = {}
    for tag, case, loc, expected in _bad_cases(hosts):
        for kind in ("python", "native"):
            rc, logs, result, err = call(hosts, kind, case, loc(kind))
            assert rc == 0 and result == "NULL", (tag, kind, rc, result, err)
            if expected is None:
                assert logs == [], (tag, kind, logs)
                continue
            want = expected.replace("{NEEDED}", FIRST_NEEDED[kind])
            assert len(logs) == 1, (tag, kind, logs)
            st, cat, name, msg = logs[0]
            assert (st, cat) == (ERROR, "logStatusError"), (tag, kind, logs)
            assert msg == want, (tag, kind, msg)
            assert name == {"null_name": "", "empty_name": "", "blank_name": "   "}.get(
                case, "epw"), (tag, kind, name)
            seen.setdefault(tag, {})[kind] = msg.replace(FIRST_NEEDED[kind], "{NEEDED}")
    for tag, by_fmu in seen.items():
        assert by_fmu["python"] == by_fmu["native"], (tag, by_fmu)


def test_the_locations_hosts_pass_still_instantiate(hosts):
    """A good instantiate: file:///, file:/, file://localhost/, percent-encoded,
    a trailing slash, a plain path, no memory callbacks (the Python FMU with the host variables
    of ``python -m harness host-env``; the native one with nothing)."""
    from harness import host_env as he

    try:
        py_env = he.host_env()
    except he.HostEnvError as exc:
        py_env = None
        reason = str(exc)
    _, fmus, d = hosts
    for kind in ("python", "native"):
        if kind == "python" and py_env is None:
            pytest.skip(f"this interpreter cannot host the Python FMU in a C host: {reason}")
        lib, _, res = fmus[kind]
        # the whole unzipped FMU again, in a folder whose URI is percent-encoded
        odd = d / f"odd dir \u00fc {kind}"
        if not odd.exists():
            shutil.copytree(res.parent, odd)
        odd_lib = odd / lib.relative_to(res.parent)
        # an embedded Python decodes file names with the locale's encoding: ASCII
        # without one, and the non-ASCII folder would fail in Python, not in the guard
        env = ({**py_env, "OPENBLAS_NUM_THREADS": "1", "LC_ALL": "C.UTF-8"}
               if kind == "python" else {})
        # no allocateMemory / freeMemory: neither FMU uses them
        rc, logs, result, err = call(hosts, kind, "null_memory", res.as_uri(), env)
        assert rc == 0 and result == "INSTANCE", (kind, rc, logs, err)
        for loc, where in ((res.as_uri(), lib), ("file:" + str(res), lib),
                           ("file://localhost" + str(res), lib), (res.as_uri() + "/", lib),
                           (str(res), lib), ((odd / "resources").resolve().as_uri(), odd_lib)):
            rc, logs, result, err = call(hosts, kind, "good", loc, env, lib=where)
            assert rc == 0 and result == "INSTANCE", (kind, loc, rc, logs, err)
            assert not [m for m in logs if m[0] >= ERROR], (kind, loc, logs)


@pytest.mark.parametrize("kind", ["python", "native"])
def test_a_state_from_any_point_of_the_life_cycle_restores(kind, fmu, native_fmu):
    # one BLAS thread: quick on a loaded machine (the results are compared
    # within the process only)
    r = run_scenario(fmu if kind == "python" else native_fmu, "life_cycle_states",
                     driver=DRIVER, timeout=300,
                     env={"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"})
    assert set(r) == {"instantiated", "initialisation", "stepped"}
    for point, res in r.items():
        calls = {k: res[k] for k in ("get", "serialize", "set", "deserialize", "set_b")}
        assert set(calls.values()) == {OK}, (kind, point, calls, res["errors"])
        assert res["free"] == [OK, OK] and res["bytes"] > 0, (kind, point)
        assert res["statuses"] == [OK, OK, OK], (kind, point, res["errors"])
        assert res["errors"] == [], (kind, point)
        # the gust has reached the wing: the runs are not trivially equal
        assert max(abs(v) for row in res["y1"] for v in row) > 1.0, (kind, point)
        assert res["y2"] == res["y1"], (kind, point)   # set on the same instance
        assert res["y3"] == res["y1"], (kind, point)   # deserialised into a fresh one
