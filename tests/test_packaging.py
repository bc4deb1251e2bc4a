"""Packaging: the wheel, the version the FMU records, and Python 3.10.

- The wheel is built by pip (with build isolation, as ``pip install .``
  does) from a copy of the working tree: the build backend prints no
  warning, and the wheel holds the model package with its data, the harness
  with its data, the FMU's build (``build_fmu`` and every file under
  ``fmu_src/``: the slave, the guard's and the native FMU's C sources) and
  nothing else (no tests, no caches).
- The FMU records ``epw_mmae.__version__`` (modelDescription ``version`` and
  the slave's ``FMU_VERSION``); the slave warns at initialisation when the
  package in its resources is another version, the harness when the FMU it
  runs was built by another version than the installed one.
- ``--fmu PATH`` / ``EPW_FMU``.
- Python 3.10: the wheel installed into a fresh 3.10 virtual environment
  builds the FMU from a temporary folder and simulates it, to the 3.11+
  result (skipped when no python3.10 is found).
"""

from __future__ import annotations

import glob
import json
import os
import re
import shutil
import subprocess
import sys
import warnings
import zipfile
from pathlib import Path

import epw_mmae
import pytest
from fmu_host import load_script

ROOT = Path(__file__).resolve().parents[1]
VERSION = epw_mmae.__version__
# what a copy of the working tree leaves out (ignored by git, or caches)
_NOT_SOURCES = (".git", ".venv", "build", "dist", "results", "*.egg-info", "__pycache__",
                ".pytest_cache", "*.pyc", "*.pyo")


build_fmu = load_script("_pkg_build_fmu", ROOT / "build_fmu.py")


def _sources(tree: Path) -> list[str]:
    """The files of ``tree`` relative to it (POSIX), as the copy holds them."""
    return sorted(p.relative_to(tree).as_posix() for p in tree.rglob("*") if p.is_file())


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    """(wheel path, pip's output, the copied tree) of a wheel built from a
    copy of the working tree (no build/ or egg-info left over to leak in)."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(*_NOT_SOURCES))
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--disable-pip-version-check",
                        "--no-deps", str(src), "-w", str(tmp / "out")],
                       capture_output=True, text=True, timeout=600)
    out = r.stdout + r.stderr
    assert r.returncode == 0, out[-4000:]
    wheels = list((tmp / "out").glob("*.whl"))
    assert len(wheels) == 1, wheels
    return wheels[0], out, src


def test_the_wheel_builds_without_a_warning(wheel):
    _, out, _ = wheel
    warned = [ln for ln in out.splitlines() if re.search(r"(?i)warn", ln)]
    assert warned == [], "\n".join(warned)


def test_the_wheel_holds_the_packages_their_data_and_the_fmu_sources(wheel):
    path, _, src = wheel
    names = set(zipfile.ZipFile(path).namelist())
    expected = {"build_fmu.py", "epw_fmu_src/__init__.py", "epw_fmu_src/EnginePylonWing.py",
                "epw_fmu_src/guard/epw_guard.c", "epw_mmae/data/an124.toml",
                "harness/data/campaign_default.toml"}
    # every file the FMU is built from, wherever the build finds it installed
    for rel in _sources(src / "fmu_src"):
        top, _, rest = rel.partition("/")
        expected.add(f"epw_mmae/{rest}" if top == "epw_mmae" else f"epw_fmu_src/{rel}")
    expected.update(f"harness/{rel}" for rel in _sources(src / "harness"))
    # the build's root modules (build_fmu.py, and native_fmu.py once it exists:
    # list it in pyproject's py-modules)
    expected.update(p.name for p in src.glob("*_fmu.py"))
    assert sorted(expected - names) == []
    assert sorted(n for n in names - expected if ".dist-info/" not in n) == []
    for n in names:
        assert not n.startswith(("tests/", "dist/", "results/", "epw_fmu_src/epw_mmae/")), n
        assert "__pycache__" not in n and not n.endswith((".pyc", ".pyo")), n


def test_the_wheel_metadata_has_the_one_version_and_python_310(wheel):
    path, _, _ = wheel
    with zipfile.ZipFile(path) as z:
        meta = z.read(next(n for n in z.namelist() if n.endswith(".dist-info/METADATA")))
    meta = meta.decode("utf-8")
    assert path.name.startswith(f"enginepylonwing-{VERSION}-")
    assert f"\nVersion: {VERSION}\n" in meta
    assert "\nRequires-Python: >=3.10\n" in meta
    assert re.search(r"""\nRequires-Dist: tomli>=[\d.]+; python_version < ["']3\.11["']\n""",
                     meta), meta[:2000]


# --------------------------------------------------------------------------
# the version the FMU records
# --------------------------------------------------------------------------

def _rewrite(fmu: Path, out: Path, edits) -> Path:
    """A copy of ``fmu`` with member name -> function(text) -> text applied."""
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename in edits:
                data = edits[item.filename](data.decode("utf-8")).encode("utf-8")
            zout.writestr(item, data)
    return out


def _set_md_version(v):
    return lambda t: re.sub(r'(<fmiModelDescription[^>]*?\bversion=")[^"]*"', rf'\g<1>{v}"', t,
                            count=1)


@pytest.fixture(scope="module")
def built(fmu):
    """The session's FMU (tests/conftest.py: built once per test run)."""
    return Path(fmu)


def test_the_fmu_records_the_package_version(built):
    from fmpy import read_model_description

    assert build_fmu.package_version() == VERSION
    assert read_model_description(str(built)).version == VERSION
    with zipfile.ZipFile(built) as z:
        slave = z.read("resources/EnginePylonWing.py").decode("utf-8")
        shipped = z.read("resources/epw_mmae/__init__.py").decode("utf-8")
    assert re.findall(r"^FMU_VERSION = .*$", slave, re.MULTILINE) == [f"FMU_VERSION = {VERSION!r}"]
    assert f'__version__ = "{VERSION}"' in shipped


def test_the_slave_warns_when_its_package_is_another_version(built, tmp_path):
    from fmu_host import run_scenario

    # one BLAS thread in the host, as docs/fmu/python-fmu.md tells a host whose other cores are
    # busy (the suite runs on every core): the version check is what is tested
    one = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    good = run_scenario(built, "statuses", params={}, env=one)
    assert good["init"] == 0, good["messages"]
    assert not [m for _, m in good["messages"] if "built with version" in m]
    bad = _rewrite(built, tmp_path / "tampered.fmu", {
        "resources/epw_mmae/__init__.py":
            lambda t: t.replace(f'__version__ = "{VERSION}"', '__version__ = "9.9.9"')})
    r = run_scenario(bad, "statuses", params={}, env=one)
    assert r["init"] == 1, r["messages"]          # fmi2Warning, and the run goes on
    assert r["step"] == 0
    warned = [m for st, m in r["messages"] if st == 1 and "built with version" in m]
    assert len(warned) == 1, r["messages"]
    assert "'9.9.9'" in warned[0] and f"{VERSION!r}" in warned[0]


def test_the_harness_warns_about_an_fmu_of_another_version(built, tmp_path):
    from harness import fmu_run

    with warnings.catch_warnings():
        warnings.simplefilter("error", fmu_run.FmuVersionWarning)
        fmu_run._extracted(built)
    assert not fmu_run._is_stale(built)
    other = _rewrite(built, tmp_path / "other.fmu",
                     {"modelDescription.xml": _set_md_version("0.0.1")})
    assert fmu_run.fmu_version(other) == "0.0.1"
    with pytest.warns(fmu_run.FmuVersionWarning, match=r"'0\.0\.1'.*installed one is"):
        fmu_run._extracted(other)
    assert fmu_run._is_stale(other)        # the harness's own dist/ FMU would be rebuilt


def test_a_slave_without_its_version_line_does_not_build(tmp_path, monkeypatch):
    script = tmp_path / "EnginePylonWing.py"
    script.write_text("# no version line\n", encoding="utf-8")
    monkeypatch.setattr(build_fmu, "SCRIPT", script)
    with pytest.raises(build_fmu.BuildError, match=r"0 lines 'FMU_VERSION = \.\.\.'.*exactly 1"):
        build_fmu._stage_slave(tmp_path, VERSION)


# --------------------------------------------------------------------------
# --fmu PATH / EPW_FMU
# --------------------------------------------------------------------------

def test_epw_fmu_is_used_as_given_and_a_missing_one_is_an_error(built, tmp_path, monkeypatch):
    from harness import fmu_run

    monkeypatch.setenv(fmu_run.FMU_ENV, str(built))
    assert fmu_run.fmu_path() == built
    monkeypatch.setenv(fmu_run.FMU_ENV, str(tmp_path / "none.fmu"))
    with pytest.raises(FileNotFoundError, match=r"EPW_FMU=.*none\.fmu.*no such FMU file"):
        fmu_run.fmu_path()


def test_cli_fmu_option_names_a_missing_file(tmp_path, capsys):
    from harness import fmu_run
    from harness.__main__ import main

    before = os.environ.get(fmu_run.FMU_ENV)
    assert main(["taxi", "--quick", "--out", str(tmp_path / "t"),
                 "--fmu", str(tmp_path / "missing.fmu")]) == 2
    err = capsys.readouterr().err
    assert "--fmu" in err and "missing.fmu" in err and "no such file" in err
    assert not (tmp_path / "t").exists()
    assert os.environ.get(fmu_run.FMU_ENV) == before


# --------------------------------------------------------------------------
# Python 3.10
# --------------------------------------------------------------------------

def _python310() -> str | None:
    cands = [os.environ.get("EPW_PYTHON310"), shutil.which("python3.10")]
    cands += sorted(glob.glob(str(Path.home() / ".pyenv/versions/3.10*/bin/python3.10")))
    for c in cands:
        if not c:
            continue
        try:
            r = subprocess.run([c, "-c", "import sys; print(sys.version_info[:2] == (3, 10))"],
                               capture_output=True, text=True, timeout=60)
        except (OSError, subprocess.TimeoutExpired):
            continue
        if r.returncode == 0 and r.stdout.strip() == "True":
            return c
    return None


# a 1-cos gust through the FMU with fmpy; prints the outputs as JSON
_SIMULATE = """
import json, sys
import numpy as np
from fmpy import simulate_fmu
t = np.arange(0.0, 1.0 + 1e-9, 0.01)
u = np.zeros(len(t), dtype=[("time", float), ("gust.w_y", float)])
u["time"], u["gust.w_y"] = t, np.where(t < 0.5, 5.0 * (1.0 - np.cos(4.0 * np.pi * t)), 0.0)
msgs = []
r = simulate_fmu(sys.argv[1], stop_time=1.0, output_interval=0.01, input=u,
                 output=["wing_root.M_x", "outer.pylon_root.M_x"],
                 logger=lambda *a: msgs.append(a))
# (fmpy prints its notes on stdout: the result is the last line)
print(json.dumps({"python": sys.version.split()[0], "y": r["wing_root.M_x"].tolist(),
                  "y2": r["outer.pylon_root.M_x"].tolist()}))
"""


def test_the_wheel_on_python_310_builds_and_runs_the_fmu(wheel, tmp_path):
    py310 = _python310()
    if py310 is None:
        pytest.skip("no python3.10 found (PATH, ~/.pyenv/versions, or EPW_PYTHON310)")
    pytest.importorskip("fmpy")
    path, _, _ = wheel
    venv = tmp_path / "venv310"
    subprocess.run([py310, "-m", "venv", str(venv)], check=True, timeout=300)
    py = str(venv / "bin" / "python")
    # --no-compile: no bytecode written at install (half of pip's time, ~10 s of CPU);
    # the runs below import the same sources (compiled as they are imported)
    r = subprocess.run([py, "-m", "pip", "install", "-q", "--no-compile", f"{path}[fmu,harness]"],
                       capture_output=True, text=True, timeout=1200)
    assert r.returncode == 0, (r.stdout + r.stderr)[-4000:]
    work = tmp_path / "work"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "EPW_FMU")}

    def run(*args):
        r = subprocess.run([py, "-I", *args], cwd=work, capture_output=True, text=True,
                           timeout=600, env=env)
        assert r.returncode == 0, f"{args}\n{r.stderr[-4000:]}"
        return r.stdout

    assert run("-c", "import sys; print(sys.version_info[:2])").strip() == "(3, 10)"
    modes = json.loads(run("-m", "harness", "modes", "--json"))
    assert {m["scheme"] for m in modes} >= {"original", "fig1", "fig2"}
    run("-m", "build_fmu")                       # installed: into ./dist of the working folder
    fmu = work / "dist" / "EnginePylonWing.fmu"
    assert fmu.is_file()
    (work / "sim.py").write_text(_SIMULATE, encoding="utf-8")
    y310 = json.loads(run("sim.py", str(fmu)).splitlines()[-1])
    assert y310["python"].startswith("3.10.")
    # the same FMU in this interpreter (3.11+)
    r = subprocess.run([sys.executable, "-I", "sim.py", str(fmu)], cwd=work, capture_output=True,
                       text=True, timeout=600, env=env)
    assert r.returncode == 0, r.stderr[-4000:]
    yref = json.loads(r.stdout.splitlines()[-1])
    for key in ("y", "y2"):
        a, b = y310[key], yref[key]
        peak = max(abs(v) for v in b)
        assert len(a) == len(b) == 101 and peak > 0.0
        # different numpy/scipy builds: agreement to round-off of the model build
        assert max(abs(p - q) for p, q in zip(a, b)) <= 1e-6 * peak
