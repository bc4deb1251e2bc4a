"""Reproducible builds (issue 20, item 1): both FMUs, byte for byte.

The same sources, options and toolchain give the same ``.fmu`` and the
same manifest (``<name>.fmu.json``), built from two copies of the sources
in folders of different depth, into different output folders, seconds
apart, with the same ``SOURCE_DATE_EPOCH``.  The copies hold only what a
build reads (no ``.git``: no commit in their manifests) and run without
``PYTHONPATH``, so an absolute path of either copy, a build time or a
temporary folder that reached a file would show.

Also checked: the layout of the zip (sorted entries, one time, one mode, no
bytecode); the GUID is the model's, not the build's (the session's FMUs,
built from the working tree at another time, have the same GUIDs, and the
guard carries the Python FMU's); the native modelDescription is the same
on two OpenBLAS kernels (what another CPU would compute), although the
computed model differs in its last bits; and the rules of
``reproducible_fmu`` on their own.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest
from fmu_host import load_script

pytestmark = pytest.mark.xdist_group("reproducible")

ROOT = Path(__file__).resolve().parents[1]
EPOCH = 1700000000                       # 2023-11-14 22:13:20 UTC
EPOCH_FMI = "2023-11-14T22:13:20Z"
EPOCH_ZIP = (2023, 11, 14, 22, 13, 20)
# what a build reads: the build's modules, pyproject (requires-python) and fmu_src/
BUILD_INPUTS = ("build_fmu.py", "native_fmu.py", "reproducible_fmu.py", "pyproject.toml",
                "fmu_src")
KINDS = {"python": ([], "EnginePylonWing.fmu"),
         "native": (["--native", "--no-cache"], "EnginePylonWingNative.fmu")}


repro = load_script("_repro_reproducible_fmu", ROOT / "reproducible_fmu.py")


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _env(**extra) -> dict:
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", repro.EPOCH_ENV, "OPENBLAS_CORETYPE")}
    env.update(OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", **extra)
    return env


def _copy_sources(dest: Path) -> Path:
    dest.mkdir(parents=True)
    for name in BUILD_INPUTS:
        src = ROOT / name
        if src.is_dir():
            shutil.copytree(src, dest / name,
                            ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "*.pyo"))
        else:
            shutil.copy2(src, dest / name)
    return dest


@pytest.fixture(scope="module")
def builds(tmp_path_factory):
    """{(copy, kind): FMU path} for copies 0 and 1 of the sources, each FMU
    built by the users' command with SOURCE_DATE_EPOCH = EPOCH; and the two
    copies' folders.  The builds run one after the other (each takes
    seconds: copy 1's are built at other times than copy 0's)."""
    pytest.importorskip("fmpy")
    pytest.importorskip("pythonfmu")
    if not (os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")):
        pytest.skip("no C compiler")
    tmp = tmp_path_factory.mktemp("reproducible")
    roots = [_copy_sources(tmp / "a"), _copy_sources(tmp / "second copy" / "of the" / "sources")]
    out = {}
    for i, root in enumerate(roots):
        for kind, (args, name) in KINDS.items():
            dest = tmp / f"out-{i}-{kind}" / ("deeper" * i)
            r = subprocess.run([sys.executable, str(root / "build_fmu.py"), *args, "--dest",
                                str(dest)], cwd=root, env=_env(SOURCE_DATE_EPOCH=str(EPOCH)),
                               capture_output=True, text=True, timeout=900)
            assert r.returncode == 0, r.stdout + r.stderr
            out[(i, kind)] = dest / name
    return out, roots, tmp


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_two_builds_are_byte_identical_and_so_are_their_manifests(builds, kind):
    out, _, _ = builds
    a, b = out[(0, kind)], out[(1, kind)]
    assert a.parent != b.parent
    assert _sha(a.read_bytes()) == _sha(b.read_bytes())
    ma, mb = repro.manifest_path(a), repro.manifest_path(b)
    assert ma.read_bytes() == mb.read_bytes()
    m = json.loads(ma.read_text())
    # the manifest describes the file it stands beside
    assert m["sha256"] == _sha(a.read_bytes()) and m["size"] == a.stat().st_size
    members = repro.read_members(a)
    assert m["members"] == {n: _sha(d) for n, d in members.items()}
    assert m["kind"] == kind and m["file"] == a.name
    assert m["source_date_epoch"] == EPOCH and m["source_date_epoch_from"] == "environment"
    assert m["generation_date_and_time"] == EPOCH_FMI
    assert m["commit"] is None and m["dirty"] is None       # the copies are not git trees
    md = ET.fromstring(members["modelDescription.xml"])
    assert m["guid"] == md.get("guid") and m["version"] == md.get("version")
    assert len(m["model_fingerprint"]) == 64
    tc = m["toolchain"]
    assert tc["gcc"] and tc["python"].endswith(sys.version.split()[0]) and tc["numpy"]
    if shutil.which("x86_64-w64-mingw32-gcc"):
        assert tc["mingw_gcc"]


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_the_zip_is_sorted_dated_and_holds_no_path_or_bytecode(builds, kind):
    out, roots, tmp = builds
    fmu = out[(0, kind)]
    with zipfile.ZipFile(fmu) as z:
        infos = z.infolist()
        names = [i.filename for i in infos]
        assert names == sorted(names)
        for i in infos:
            assert i.date_time == EPOCH_ZIP, i.filename
            assert i.external_attr >> 16 == repro.FILE_MODE and i.create_system == 3, i.filename
            assert i.compress_type == zipfile.ZIP_DEFLATED and not i.extra and not i.comment
            assert not i.filename.endswith((".pyc", ".pyo")) and "__pycache__" not in i.filename
        members = {n: z.read(n) for n in names}
    md = ET.fromstring(members["modelDescription.xml"])
    assert md.get("generationDateAndTime") == EPOCH_FMI
    # no path of the copies, the output folders or the build's temporary folders
    needles = [str(r).encode() for r in roots] + [str(tmp).encode(), b"epw_fmu_build_",
                                                  b"epw_native_"]
    found = [(n, s) for n, d in members.items() for s in needles if s in d]
    assert found == []


def test_the_guid_is_the_model_s_not_the_build_s(builds, fmu, native_fmu):
    """The session's FMUs, built from the working tree (another folder, time
    and date), have the GUIDs of the copies' builds; the Python FMU's guard
    carries it (it refuses another at fmi2Instantiate)."""
    out, _, _ = builds

    def guid(path):
        return ET.fromstring(repro.read_members(path)["modelDescription.xml"]).get("guid")

    for kind, session in (("python", Path(fmu)), ("native", Path(native_fmu))):
        g = guid(out[(0, kind)])
        assert g == guid(session), kind
        assert g.startswith("{") and len(g) == 38
        m = json.loads(repro.manifest_path(session).read_text())
        assert m["guid"] == g and m["sha256"] == _sha(session.read_bytes())
        head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"],
                              capture_output=True, text=True)
        if head.returncode == 0 and repro.git_state(ROOT)["commit"] is not None:
            assert m["commit"] == head.stdout.strip() and isinstance(m["dirty"], bool)
    members = repro.read_members(out[(0, "python")])
    assert guid(out[(0, "python")]).encode() in members["binaries/linux64/EnginePylonWing.so"]


_KERNEL_SCRIPT = r"""
import hashlib, importlib.util, json, sys
root, tests = sys.argv[1], sys.argv[2]
sys.path.insert(0, root)
import native_fmu as n
from epw_mmae import native_blob
ex = n.build_export(n.Config())
nv = n.native_variables(ex)
fp = n.fingerprint(ex, nv)
md = n.model_description(ex, n.guid_of(fp), "2023-11-14T22:13:20Z")
blob = native_blob.model_blob(ex.system, ex.terms, nv, description=ex.description, fingerprint=fp)
spec = importlib.util.spec_from_file_location("_dd", tests + "/determinism_driver.py")
dd = importlib.util.module_from_spec(spec)
spec.loader.exec_module(dd)
print(json.dumps({"md": md.decode(), "blob": hashlib.sha256(blob).hexdigest(),
                  "modes": ex.modes, "blas": dd.blas()}))
"""


def test_the_native_model_description_is_the_same_on_two_blas_kernels():
    """What another CPU computes (an OpenBLAS kernel switch stands in for
    it): the modes and matrices move in their last bits, the
    modelDescription does not (no computed float in it but the growth rate,
    at 3 significant digits)."""
    from test_determinism import _kernels

    runs = {}
    for kernel in _kernels():
        r = subprocess.run([sys.executable, "-c", _KERNEL_SCRIPT, str(ROOT), str(ROOT / "tests")],
                           env=_env(OPENBLAS_CORETYPE=kernel), capture_output=True, text=True,
                           timeout=600)
        assert r.returncode == 0, r.stderr[-4000:]
        runs[kernel] = json.loads(r.stdout.strip().splitlines()[-1])
    (ka, a), (kb, b) = runs.items()
    cores = [{c for c, _ in run["blas"].values()} for run in (a, b)]
    assert cores[0] != cores[1], f"the kernel switch did not take: {cores}"
    assert a["md"] == b["md"]
    df = max(abs(x - y) / max(abs(y), 1e-300) for ma, mb in zip(a["modes"], b["modes"])
             for x, y in zip(ma, mb))
    print(f"{ka} / {kb}: modes differ by up to {df:.2g} relative; model.bin "
          f"{'differs' if a['blob'] != b['blob'] else 'is the same'}; modelDescription the same")


# --------------------------------------------------------------------------
# the rules on their own
# --------------------------------------------------------------------------

def test_the_build_date_comes_from_source_date_epoch_or_git_or_nowhere(tmp_path):
    assert repro.source_date_epoch(tmp_path, {"SOURCE_DATE_EPOCH": "1700000000"}) == (
        EPOCH, "environment")
    for bad in ("-1", "1.5", "yesterday", "1e9"):
        with pytest.raises(repro.ReproducibilityError, match="SOURCE_DATE_EPOCH"):
            repro.source_date_epoch(tmp_path, {"SOURCE_DATE_EPOCH": bad})
    # not a git work tree, nothing set (or set empty): no date
    assert repro.source_date_epoch(tmp_path, {}) == (None, "none")
    assert repro.source_date_epoch(tmp_path, {"SOURCE_DATE_EPOCH": ""}) == (None, "none")
    assert repro.git_state(tmp_path) == {"commit": None, "dirty": None, "dirty_sources": None}
    if repro.git_state(ROOT)["commit"] is not None:
        epoch, where = repro.source_date_epoch(ROOT, {})
        assert where == "git" and epoch > EPOCH - 10**9


def test_dates_in_the_model_description_and_the_zip():
    assert repro.fmi_date(EPOCH) == EPOCH_FMI and repro.fmi_date(None) is None
    assert repro.fmi_date(0) == "1970-01-01T00:00:00Z"
    assert repro.zip_date_time(EPOCH) == EPOCH_ZIP
    assert repro.zip_date_time(0) == repro.zip_date_time(None) == (1980, 1, 1, 0, 0, 0)
    assert repro.zip_date_time(2**36) == repro.ZIP_MAX


def test_write_zip_depends_on_the_members_only(tmp_path):
    members = {"b/x.txt": b"x" * 1000, "a.txt": b"a", "modelDescription.xml": b"<m/>"}
    (tmp_path / "sub").mkdir()
    a = repro.write_zip(tmp_path / "a.zip", members, EPOCH)
    b = repro.write_zip(tmp_path / "sub" / "b.zip", dict(reversed(list(members.items()))), EPOCH)
    assert a.read_bytes() == b.read_bytes()
    assert repro.read_members(a) == members
    with pytest.raises(repro.ReproducibilityError, match="bytecode"):
        repro.write_zip(tmp_path / "c.zip", {"resources/__pycache__/m.cpython-311.pyc": b""},
                        EPOCH)
    assert not (tmp_path / "c.zip").exists()


def test_guid_of_a_digest():
    h = _sha(b"model")
    assert repro.guid_of(h) == "{" + "-".join((h[:8], h[8:12], h[12:16], h[16:20], h[20:32])) + "}"
    with pytest.raises(ValueError):
        repro.guid_of("not hex")
