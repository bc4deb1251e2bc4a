"""Shared test settings.

One BLAS thread: the suite's matrices are small, and on a loaded 2-core
machine a multi-threaded OpenBLAS spends most of its time contending.
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")


import pytest

# --------------------------------------------------------------------------
# the harness studies' shared runs (each built once per session, on demand)
# --------------------------------------------------------------------------

@pytest.fixture(scope="session")
def fmu(tmp_path_factory):
    """The FMU of the current sources, built once for this session into a
    temporary folder (not dist/)."""
    pytest.importorskip("fmpy")
    pytest.importorskip("pythonfmu")
    from harness import fmu_run

    return fmu_run._build_module().build(tmp_path_factory.mktemp("fmu"))


@pytest.fixture(scope="session")
def native_fmu(tmp_path_factory):
    """The native FMU of the current sources (the example in flight, the
    exporter's defaults), exported once for this session by the users'
    command into a temporary folder."""
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    if not (os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")):
        pytest.skip("no C compiler")
    d = tmp_path_factory.mktemp("native_fmu")
    root = Path(__file__).resolve().parents[1]
    r = subprocess.run([sys.executable, str(root / "build_fmu.py"), "--native", "--dest", str(d)],
                       cwd=root, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    return d / "EnginePylonWingNative.fmu"


@pytest.fixture(scope="session")
def tuned(fmu, tmp_path_factory):
    """Quick tunings of fig1, fig2 and fig2t into one folder, through the
    session's FMU: (folder, {scheme: tune result})."""
    from harness.studies.tune import tune

    out = tmp_path_factory.mktemp("tune")
    return out, {s: tune(s, quick=True, out=out, fmu=fmu) for s in ("fig1", "fig2", "fig2t")}


@pytest.fixture(scope="session")
def report(tmp_path_factory):
    """One reduced report (quick settings, two turbulence outputs, a single
    l-bar point): (folder, summary)."""
    pytest.importorskip("fmpy")
    pytest.importorskip("pythonfmu")
    from harness.studies.report import run_report

    out = tmp_path_factory.mktemp("report")
    summary = run_report(None, out=out, quick=True, progress=False, study_options={
        "turbulence": {"outputs": ("outer.wing_section.M_x", "outer.pylon_root.M_x")},
        "fatigue": {"l_bars": [0.8]},
    })
    return out, summary
