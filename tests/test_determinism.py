"""The same model on any x86-64 machine (issue 17).

The model build (finite elements, basic forms, coupled and aerodynamic
matrices, the discretisation) runs on OpenBLAS, whose results depend in the
last bits on the kernel the CPU selects and on the thread count.  A
well-conditioned build keeps those bits where they are: every output of the
example's gust response agrees to ``REL_TOL`` of its own peak across

* OpenBLAS with 1 and 2 threads,
* two kernels, chosen with ``OPENBLAS_CORETYPE`` in a fresh process (the
  CPU of CI cannot be chosen; a kernel switch stands in for the machine we
  do not have: Haswell (AVX2/FMA, what an AMD EPYC or a recent Intel runs)
  against Nehalem (SSE only)),

for the pure model (``component.configure`` + ``DiscreteStepper``) and the
Python FMU; and the native FMU agrees with the Python FMU run with the
host's default BLAS threads.  Each run reports the core and thread count
its OpenBLAS libraries really use; the test fails if a switch did not take.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import fmu_host
import numpy as np
import pytest

DRIVER = Path(__file__).resolve().parent / "determinism_driver.py"
REL_TOL = 1e-10          # of each output's peak
H, T_END = 0.005, 3.0     # step [s], duration [s]


def _cpu_flags() -> set[str]:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


def _kernels() -> tuple[str, str]:
    """Two OpenBLAS kernels this CPU can run: the widest it has, and Nehalem."""
    flags = _cpu_flags()
    if {"avx2", "fma"} <= flags:
        return "Haswell", "Nehalem"
    if "avx" in flags:
        return "Sandybridge", "Nehalem"
    return "Prescott", "Nehalem"


def gust_plan():
    """A 1-cos vertical gust of 10 m/s over 0.3 s after 0.05 s, 3 s at 5 ms."""
    n = round(T_END / H)
    t = np.arange(n) * H
    s = (t - 0.05) / 0.3
    w = np.where((s >= 0) & (s <= 1), 5.0 * (1 - np.cos(2 * np.pi * s)), 0.0)
    return {"h": np.full(n, H), "names": np.array(["gust.w_y"]), "values": w[:, None]}


def taxi_plan():
    """Taxiing at 10 m/s: a 3 cm 1-cos bump (0.4 s) under the nose gear, then
    under the main gear, 3 s at 5 ms (the model steps in modal form here)."""
    n = round(T_END / H)
    t = np.arange(n) * H

    def bump(t0):
        s = (t - t0) / 0.4
        return np.where((s >= 0) & (s <= 1), 0.015 * (1 - np.cos(2 * np.pi * s)), 0.0)
    return {"h": np.full(n, H), "names": np.array(["runway.h_nose", "runway.h_main"]),
            "values": np.column_stack([bump(0.1), bump(1.1)])}


def _rel(y, ref):
    peak = np.abs(ref).max(axis=0)
    assert np.all(peak > 0)
    return np.abs(y - ref).max(axis=0) / peak


@pytest.fixture(scope="module")
def runs(fmu, native_fmu, tmp_path_factory):
    """Every run of the plan: {(what, threads, kernel): (y, report)}."""
    tmp = tmp_path_factory.mktemp("determinism")
    plan = tmp / "plan.npz"
    np.savez(plan, **gust_plan())
    wide, narrow = _kernels()
    cases = [(what, threads, kernel) for what in ("model", "python")
             for threads, kernel in (("1", wide), ("2", wide), ("1", narrow))]
    cases += [("python", None, None), ("native", None, None)]

    def one(case):
        what, threads, kernel = case
        env = {}
        if threads:
            env["OPENBLAS_NUM_THREADS"] = env["OMP_NUM_THREADS"] = threads
        if kernel:
            env["OPENBLAS_CORETYPE"] = kernel
        out = tmp / f"{what}_{threads}_{kernel}.npz"
        scenario = "model_run" if what == "model" else "fmu_run"
        path = {"model": fmu, "python": fmu, "native": native_fmu}[what]
        rep = fmu_host.run_scenario(path, scenario, env=env, driver=DRIVER, npz_in=str(plan),
                                    npz_out=str(out))
        return case, (np.load(out)["y"], rep)

    with ThreadPoolExecutor(2) as pool:
        return dict(pool.map(one, cases))


def _check_blas(rep, threads, kernel):
    for lib, (core, n) in rep["blas"].items():
        if kernel:
            assert core == kernel, (lib, core, kernel)
        if threads:
            assert n == int(threads), (lib, n, threads)


@pytest.mark.parametrize("what", ["model", "python"])
def test_gust_response_is_the_same_on_every_kernel_and_thread_count(runs, what):
    wide, narrow = _kernels()
    ref_y, ref_rep = runs[(what, "1", wide)]
    _check_blas(ref_rep, "1", wide)
    assert np.abs(ref_y).max() > 0
    for threads, kernel in (("2", wide), ("1", narrow)):
        y, rep = runs[(what, threads, kernel)]
        _check_blas(rep, threads, kernel)
        rel = _rel(y, ref_y)
        print(f"{what}: {threads} thread(s), {kernel} vs 1, {wide}: {rel.max():.2e}")
        assert rel.max() <= REL_TOL, (threads, kernel, float(rel.max()), int(rel.argmax()))


def test_fingerprint_is_the_same_on_every_kernel(runs):
    wide, narrow = _kernels()
    fps = {runs[("model", t, k)][1]["fingerprint"] for t, k in (("1", wide), ("2", wide),
                                                                 ("1", narrow))}
    assert len(fps) == 1


def test_native_fmu_equals_python_fmu_with_default_threads(runs):
    """The host sets no BLAS threads (OpenBLAS's default: one per core)."""
    y_py, _ = runs[("python", None, None)]
    y_nat, _ = runs[("native", None, None)]
    assert y_py.shape == y_nat.shape
    rel = _rel(y_nat, y_py)
    print(f"native vs python (default threads): {rel.max():.2e}")
    assert rel.max() <= REL_TOL, (float(rel.max()), int(rel.argmax()))


@pytest.mark.parametrize("which", ["python", "native"])
def test_state_saved_on_one_kernel_restores_on_another(fmu, native_fmu, tmp_path, which):
    """A serialised FMU state from a process on one OpenBLAS kernel and
    thread count restores in a process on another (the fingerprint is the
    configuration's, the modal basis canonical) and steps on as the saving
    process did, to REL_TOL of each output's peak."""
    path = {"python": fmu, "native": native_fmu}[which]
    wide, narrow = _kernels()
    blob = tmp_path / "state.bin"
    saved = fmu_host.run_scenario(path, "state_save", driver=DRIVER, path=str(blob),
                                  env={"OPENBLAS_CORETYPE": wide, "OPENBLAS_NUM_THREADS": "2"})
    restored = fmu_host.run_scenario(path, "state_restore", driver=DRIVER, path=str(blob),
                                     env={"OPENBLAS_CORETYPE": narrow,
                                          "OPENBLAS_NUM_THREADS": "1"})
    if which == "python":
        _check_blas(saved, "2", wide)
        _check_blas(restored, "1", narrow)
    assert saved["get"] == 0 and restored["deser"] == 0 and restored["set"] == 0, restored
    y0, y1 = np.array(saved["y"]), np.array(restored["y"])
    rel = _rel(y1, y0)
    print(f"{which}: state of {wide}/2 threads restored on {narrow}/1 thread: {rel.max():.2e}")
    assert rel.max() <= REL_TOL


def test_taxi_response_is_the_same_on_every_kernel_and_thread_count(tmp_path):
    """On the gear the model steps in its modal form (eigenvectors of A):
    that path too agrees to REL_TOL across threads and kernels."""
    plan = tmp_path / "taxi.npz"
    np.savez(plan, **taxi_plan())
    wide, narrow = _kernels()

    def one(case):
        threads, kernel = case
        out = tmp_path / f"taxi_{threads}_{kernel}.npz"
        rep = fmu_host.run_scenario("-", "model_run", driver=DRIVER, npz_in=str(plan),
                                    npz_out=str(out), params={"on_ground": True, "V": 10.0},
                                    env={"OPENBLAS_NUM_THREADS": threads,
                                         "OMP_NUM_THREADS": threads,
                                         "OPENBLAS_CORETYPE": kernel})
        _check_blas(rep, threads, kernel)
        return np.load(out)["y"], rep

    cases = [("1", wide), ("2", wide), ("1", narrow)]
    with ThreadPoolExecutor(2) as pool:
        (ref, rep0), *others = list(pool.map(one, cases))
    assert rep0["kind"] == "modal"
    for (threads, kernel), (y, rep) in zip(cases[1:], others):
        assert rep["kind"] == "modal"
        rel = _rel(y, ref)
        print(f"taxi: {threads} thread(s), {kernel} vs 1, {wide}: {rel.max():.2e}")
        assert rel.max() <= REL_TOL, (threads, kernel, float(rel.max()), int(rel.argmax()))
