"""The Python FMU in a C host: ``python -m harness host-env`` and the guard's
messages (issue 17, part 4).

* ``host-env`` for the running interpreter: the shared libpython, its
  installation and the folders of numpy and scipy, as ``export`` lines and
  as JSON; a statically linked interpreter, a missing library file and a
  missing package are refused with the reason.
* The C host ``tests/native_host.c`` (compiled here, against the FMI headers
  fmpy ships) runs the session's Python FMU in a subprocess of its own (a
  host can crash) with exactly the variables host-env prints, and PATH
  pointing at ``/usr/bin`` first: the run succeeds.
* Each piece left out gives the guard's message naming it, ending with the
  hint to run host-env: no libpython (LD_PRELOAD); a Python that takes
  another installation's standard library ("No module named '_struct'":
  PYTHONHOME); a PYTHONHOME without a standard library; Python exiting the
  process while starting (its message on stderr from the guard's exit
  handler); numpy and scipy not found (PYTHONPATH); a Python older than the
  package supports.
* The oldest Python in the guard's messages comes from pyproject.toml's
  ``requires-python``: both guards (linux64, and win64 when mingw-w64 built
  it) name it.
"""

from __future__ import annotations

import glob
import importlib
import json
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

from harness import host_env as he
from harness.__main__ import main as harness_main

ROOT = Path(__file__).resolve().parents[1]
HOST = ROOT / "tests" / "native_host.c"
CC = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
HINT = "run `python -m harness host-env` in the venv that has the FMU's dependencies"
LINUX = sys.platform.startswith("linux")
VERSION = f"{sys.version_info.major}.{sys.version_info.minor}"


def _build_fmu_module():
    from harness import fmu_run
    return fmu_run._build_module()


def _this_env():
    """host_env() of this interpreter, or a skip when it cannot give one."""
    if not LINUX:
        pytest.skip("host-env gives the settings of a Linux C host")
    try:
        return he.host_env()
    except he.HostEnvError as exc:
        pytest.skip(f"this interpreter cannot host the FMU in a C host: {exc}")


# --------------------------------------------------------------------------
# host-env
# --------------------------------------------------------------------------

def test_host_env_names_this_interpreters_library_home_and_packages():
    env = _this_env()
    assert set(env) == {"LD_PRELOAD", "PYTHONHOME", "PYTHONPATH"}
    lib = Path(env["LD_PRELOAD"])
    assert lib.is_absolute() and lib.is_file(), lib
    assert lib.name.startswith(f"libpython{VERSION}") and ".so" in lib.name, lib
    assert env["PYTHONHOME"].split(":")[0] == sys.base_prefix
    assert (Path(sys.base_prefix) / "lib" / f"python{VERSION}" / "os.py").is_file()
    dirs = env["PYTHONPATH"].split(":")
    assert all(Path(d).is_dir() for d in dirs), dirs
    for pkg in he.DEPENDENCIES:
        assert any((Path(d) / pkg / "__init__.py").is_file() for d in dirs), (pkg, dirs)


def test_host_env_prints_export_lines_and_json(tmp_path):
    env = _this_env()
    run = [sys.executable, "-m", "harness", "host-env"]
    r = subprocess.run(run, capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    exports = [ln for ln in r.stdout.splitlines() if not ln.startswith("#")]
    assert [ln.split("=")[0] for ln in exports] == [f"export {k}" for k in he.VARIABLES]
    # the shell reads back exactly the values
    sh = shutil.which("sh")
    if sh:
        r2 = subprocess.run([sh, "-c", r.stdout + '\nprintf "%s\\n" "$LD_PRELOAD" '
                             '"$PYTHONHOME" "$PYTHONPATH"'],
                            capture_output=True, text=True, timeout=60, env={})
        assert r2.stdout.splitlines() == [env[k] for k in he.VARIABLES], r2.stderr
    r = subprocess.run(run + ["--json"], capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout) == env


def test_a_statically_linked_interpreter_is_refused_with_the_reason(monkeypatch, capsys):
    with pytest.raises(he.HostEnvError, match=r"linked statically .*--enable-shared"):
        he.shared_libpython({"Py_ENABLE_SHARED": 0, "LDLIBRARY": "libpython3.11.a"})
    if LINUX:
        cfg = dict(sysconfig.get_config_vars(), Py_ENABLE_SHARED=0)
        monkeypatch.setattr(sysconfig, "get_config_vars", lambda *a: cfg)
        assert harness_main(["host-env"]) == 1
        out = capsys.readouterr()
        assert out.out == ""
        assert "error: host-env:" in out.err and "linked statically" in out.err


def test_a_missing_library_file_and_a_missing_package_are_named(tmp_path):
    cfg = {"Py_ENABLE_SHARED": 1, "INSTSONAME": "libpython9.99.so.1.0",
           "LDLIBRARY": "libpython9.99.so", "LIBDIR": str(tmp_path)}
    with pytest.raises(he.HostEnvError, match=r"not installed: looked for .*libpython9\.99"):
        he.shared_libpython(cfg)
    if LINUX:
        with pytest.raises(he.HostEnvError, match=r"no_such_package_17 is not installed .*pip "
                                                   r"install no_such_package_17"):
            he.host_env(modules=("numpy", "no_such_package_17"))


# --------------------------------------------------------------------------
# the C host
# --------------------------------------------------------------------------

@pytest.fixture(scope="module")
def c_host(fmu, tmp_path_factory):
    """(host executable, plan file, unzipped FMU) for the session's Python FMU."""
    if CC is None:
        pytest.skip("no C compiler (cc/gcc)")
    if not LINUX:
        pytest.skip("the C host is a Linux program")
    from fmpy import read_model_description

    d = tmp_path_factory.mktemp("c_host")
    exe = d / "native_host"
    r = subprocess.run([CC, "-std=c99", "-O1", "-Wall", "-Wextra", "-Werror",
                        f"-I{_build_fmu_module().fmi_include_dir()}", str(HOST), "-o", str(exe),
                        "-ldl"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and not r.stderr.strip(), r.stderr
    unz = d / "fmu"
    with zipfile.ZipFile(fmu) as z:
        z.extractall(unz)
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    lines = [f"library {unz / 'binaries' / 'linux64' / 'EnginePylonWing.so'}",
             f"resources {(unz / 'resources').as_uri()}", f"guid {md.guid}", "runs 1",
             f"out {d / 'run'}", "steps 5", f"inputs 1 {vr['gust.w_y']}",
             f"outputs 1 {vr['outer.pylon_root.M_x']}", "data"]
    lines += [f"0.01 {u}" for u in (0.0, 1.0, 2.0, 1.0, 0.0)]
    plan = d / "plan.txt"
    plan.write_text("\n".join(lines) + "\n")
    return exe, plan, unz


def _run_host(c_host, env, path="/usr/bin:/bin", timeout=120):
    """The C host in a process of its own, with ``env`` and PATH only."""
    exe, plan, _ = c_host
    full = {"PATH": path, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", **env}
    return subprocess.run([str(exe), str(plan)], capture_output=True, text=True,
                          timeout=timeout, env=full)


def _guard_message(r) -> str:
    """The guard's message about the host's Python (fmi2Instantiate's)."""
    lines = [ln for ln in r.stderr.splitlines() if ln.endswith(HINT)]
    assert len(lines) == 1, f"exit {r.returncode}\n{r.stdout}\n{r.stderr}"
    return lines[0]


def test_the_c_host_runs_the_fmu_with_the_three_variables(c_host):
    env = _this_env()
    r = _run_host(c_host, env)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "run 1: 5 steps" in r.stdout
    assert HINT not in r.stderr


def test_no_libpython_is_named(c_host):
    r = _run_host(c_host, {})
    assert r.returncode != 0
    msg = _guard_message(r)
    assert "undefined symbol" in msg and "no Python library is loaded in this process" in msg
    assert "LD_PRELOAD" in msg and "PYTHONHOME" in msg and "PYTHONPATH" in msg


def test_numpy_and_scipy_not_found_is_named(c_host):
    env = _this_env()
    r = _run_host(c_host, {k: env[k] for k in ("LD_PRELOAD", "PYTHONHOME")})
    assert r.returncode != 0
    msg = _guard_message(r)
    assert "No module named 'numpy'" in msg and "PYTHONPATH is not set" in msg
    assert env["LD_PRELOAD"] in msg


def _other_installation(root: Path, with_stdlib: bool) -> Path:
    """A Python installation of this version whose extension modules are
    missing (with_stdlib: the standard library's Python files, an empty
    lib-dynload) or with no standard library at all (only the landmark
    os.py), found through ``root/bin/python3``: what Python takes without
    PYTHONHOME when another installation's python3 comes first on PATH."""
    (root / "bin").mkdir(parents=True)
    (root / "bin" / "python3").write_text("#!/bin/sh\n")
    (root / "bin" / "python3").chmod(0o755)
    lib = root / "lib" / f"python{VERSION}"
    lib.mkdir(parents=True)
    if with_stdlib:
        stdlib = Path(sysconfig.get_paths()["stdlib"])
        for entry in stdlib.iterdir():
            if entry.name not in ("lib-dynload", "site-packages", "__pycache__"):
                (lib / entry.name).symlink_to(entry)
        (lib / "lib-dynload").mkdir()
    else:
        (lib / "os.py").write_text("")
    return root / "bin"


def test_another_installations_standard_library_names_pythonhome(c_host, tmp_path):
    env = _this_env()
    shared = [m for m in ("_struct", "_ctypes", "math")
              if getattr(importlib.import_module(m), "__file__", None)]
    if not shared:
        pytest.skip("this Python has its extension modules built in: another installation's "
                    "standard library does not fail in the same way")
    bindir = _other_installation(tmp_path / "other", with_stdlib=True)
    r = _run_host(c_host, {k: env[k] for k in ("LD_PRELOAD", "PYTHONPATH")},
                  path=f"{bindir}:/usr/bin:/bin")
    assert r.returncode != 0
    msg = _guard_message(r)
    # the first extension module the slave imports (_struct or _ctypes here)
    assert re.search(r"did not find its own standard library \(No module named '_\w+'\)", msg)
    assert f"it took the one of {tmp_path / 'other'} (sys.base_prefix)" in msg
    assert "PYTHONHOME is not set" in msg and str(bindir / "python3") in msg
    home = env["PYTHONHOME"].split(":")[0]
    assert f"set PYTHONHOME={home};" in msg


def test_a_pythonhome_without_a_standard_library_is_refused_before_python_starts(c_host,
                                                                                 tmp_path):
    env = _this_env()
    r = _run_host(c_host, {**env, "PYTHONHOME": str(tmp_path)})
    assert r.returncode != 0
    msg = _guard_message(r)
    assert f"PYTHONHOME is '{tmp_path}', which has no standard library of Python {VERSION}" in msg
    assert f"PYTHONHOME={env['PYTHONHOME'].split(':')[0]};" in msg
    assert "Fatal Python error" not in r.stderr      # Python was not started


def test_python_exiting_at_start_is_explained_on_stderr(c_host, tmp_path):
    env = _this_env()
    bindir = _other_installation(tmp_path / "broken", with_stdlib=False)
    r = _run_host(c_host, {k: env[k] for k in ("LD_PRELOAD", "PYTHONPATH")},
                  path=f"{bindir}:/usr/bin:/bin")
    assert r.returncode != 0
    assert "No module named 'encodings'" in r.stderr     # Python's own message
    msg = _guard_message(r)
    assert msg.startswith("EnginePylonWing FMU: fmi2Instantiate: ")
    assert "exited the process while starting" in msg and "PYTHONHOME is not set" in msg
    assert str(bindir / "python3") in msg


def test_a_python_older_than_the_package_supports_is_named(c_host):
    build_fmu = _build_fmu_module()
    major, minor = build_fmu.python_minimum()
    old = []
    for lib in sorted(glob.glob(str(Path.home() / ".pyenv/versions/3.*/lib/libpython3.*.so.1.0"))):
        m = re.search(r"libpython(\d+)\.(\d+)\.so", lib)
        if m and (int(m.group(1)), int(m.group(2))) < (major, minor):
            old.append(lib)
    if not old:
        pytest.skip(f"no shared libpython older than {major}.{minor} in ~/.pyenv/versions")
    r = _run_host(c_host, {"LD_PRELOAD": old[-1]})
    assert r.returncode != 0
    msg = _guard_message(r)
    assert f"is older than the Python {major}.{minor}+ this FMU needs" in msg
    assert old[-1] in msg


# --------------------------------------------------------------------------
# one source of the oldest Python
# --------------------------------------------------------------------------

def test_the_oldest_python_comes_from_requires_python(fmu, monkeypatch):
    build_fmu = _build_fmu_module()
    text = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    m = re.search(r'^requires-python\s*=\s*">=\s*(\d+)\.(\d+)"', text, re.MULTILINE)
    assert m, "pyproject.toml: requires-python = \">=X.Y\""
    want = (int(m.group(1)), int(m.group(2)))
    assert build_fmu.python_minimum() == want
    # installed from the wheel: the distribution's metadata (here the editable install's)
    from importlib import metadata
    try:
        metadata.metadata(build_fmu.DISTRIBUTION)
    except metadata.PackageNotFoundError:
        pass
    else:
        monkeypatch.setattr(build_fmu, "IN_CHECKOUT", False)
        assert build_fmu.python_minimum() == want
        monkeypatch.setattr(build_fmu, "IN_CHECKOUT", True)
    assert build_fmu.python_minimum(">=3.9, <4") == (3, 9)
    with pytest.raises(build_fmu.BuildError, match="no \">=X.Y\" clause"):
        build_fmu.python_minimum("~=3.10")
    names = {"linux64": "EnginePylonWing.so", "win64": "EnginePylonWing.dll"}
    with zipfile.ZipFile(fmu) as z:
        members = set(z.namelist())
        for platform, name in names.items():
            # the guard is in front where pythonfmu's library was renamed
            if f"binaries/{platform}/EnginePylonWing_pythonfmu{Path(name).suffix}" not in members:
                continue
            data = z.read(f"binaries/{platform}/{name}")
            assert f"Python {want[0]}.{want[1]}+".encode() in data, platform
            assert re.search(rb"Python 3\.\d+\+", data.replace(
                f"Python {want[0]}.{want[1]}+".encode(), b"")) is None, platform
