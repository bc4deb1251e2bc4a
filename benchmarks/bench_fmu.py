"""Benchmark of the EnginePylonWing FMU (prints figures; not a test).

    python -m benchmarks.bench_fmu [--steps N] [--rounds R] [--fmu PATH] [--long N]

Measured in one run, on this machine, rounds interleaved so that every loop
sees the same machine load (the figures are medians over the rounds):

* a plain step in an fmpy ``FMU2Slave`` loop (set ``gust.w_y``, doStep, get
  4 outputs) against a trivial pythonfmu slave built the same way with the
  same 1 input and 4 outputs; the same with 35 outputs read;
* a step with a mount input new every step (``outer.d_d4`` following a
  semi-active schedule within ±5 %: the live-mount correction), against the
  plain step;
* the model alone: ``epw_mmae.stepping.DiscreteStepper`` step + 4 outputs,
  and ``scipy.signal.dlsim`` on the same discrete system;
* memory over ``--long`` steps (default 10⁶): resident set size after 10 %
  and at the end;
* instantiate + initialise.

Targets (issue 10): plain step <= 1.5 x the trivial slave's; mount input new
every step <= 3 x the plain step; memory flat.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

TRIVIAL_SOURCE = '''\
"""Trivial pythonfmu slave for the benchmark: 1 input, {n} outputs, no work."""
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class {name}(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self._y = [0.0] * {n}
        self.register_variable(Real("u", causality=Fmi2Causality.input,
                                    getter=lambda: self.u,
                                    setter=lambda v: setattr(self, "u", v)))
        for i in range({n}):
            self.register_variable(Real(f"y{{i}}", causality=Fmi2Causality.output,
                                        getter=lambda i=i: self._y[i]))

    def do_step(self, current_time, step_size):
        self._y[0] = self.u
        return True
'''

OUTPUTS_4 = ("outer.pylon_root.M_x", "outer.wing_section.M_x", "wing_root.M_x", "outer.cm.a_y")


def build_trivial(tmp: Path, n_out: int) -> Path:
    """A trivial slave FMU with 1 input and ``n_out`` outputs."""
    from pythonfmu import FmuBuilder
    name = f"EpwBenchTrivial{n_out}"
    src = tmp / f"trivial_src_{n_out}"
    src.mkdir()
    script = src / f"{name}.py"
    script.write_text(TRIVIAL_SOURCE.format(n=n_out, name=name))
    return Path(FmuBuilder.build_FMU(script, dest=tmp, canGetAndSetFMUstate=True,
                                     canSerializeFMUstate=True, needsExecutionTool=False))


class Loop:
    """An initialised FMU2Slave and the value references of one loop."""

    def __init__(self, path, input_name, output_names, name, mount=None):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.vin = [self.vr[input_name]]
        self.vout = [self.vr[n] for n in output_names]
        self.mount = None
        if mount is not None:
            name_m, base = mount
            self.mount = ([self.vr[input_name], self.vr[name_m]], base)
        self.t = 0.0
        self.k = 0

    def run(self, n, h=0.01):
        """Per-step cost [µs] of set input(s) + doStep + get outputs."""
        f, vin, vout = self.fmu, self.vin, self.vout
        t, k = self.t, self.k
        setReal, doStep, getReal = f.setReal, f.doStep, f.getReal
        sin = np.sin
        if self.mount is None:
            t0 = time.perf_counter()
            for _ in range(n):
                setReal(vin, [float(sin(0.05 * k))])
                doStep(t, h)
                t += h
                k += 1
                getReal(vout)
        else:
            vrs, base = self.mount
            t0 = time.perf_counter()
            for _ in range(n):
                # a semi-active schedule: the damper within +-5 % at 1.3 Hz
                setReal(vrs, [float(sin(0.05 * k)), base * (1.0 + 0.05 * float(sin(0.08 * k)))])
                doStep(t, h)
                t += h
                k += 1
                getReal(vout)
        dt = time.perf_counter() - t0
        self.t, self.k = t, k
        return dt / n * 1e6

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def per_step(loops: dict, n: int, rounds: int) -> dict:
    """Interleaved rounds: per-step cost [µs] of each loop, median and min."""
    for lp in loops.values():
        lp.run(200)                          # warm-up: first discretisation, caches
    samples = {k: [] for k in loops}
    for _ in range(rounds):
        for k, lp in loops.items():
            samples[k].append(lp.run(n))
    return {k: (statistics.median(v), min(v)) for k, v in samples.items()}


def model_alone(n: int = 3000) -> dict:
    """Per-step cost [µs] of the stepper alone and of dlsim, and their agreement."""
    import dataclasses

    from epw_mmae import interface
    from epw_mmae.aircraft import example_aircraft
    from epw_mmae.statespace import build_model
    from epw_mmae.stepping import DiscreteStepper, discretise_zoh
    from scipy import signal

    m = build_model(example_aircraft(), "flight", V=100.0)
    s = m.system()
    s0 = dataclasses.replace(s, input_delays=np.zeros_like(s.input_delays))   # dlsim: no delays
    h = 0.01
    rows = tuple(m.output_names.index(o) for o in OUTPUTS_4)
    st = DiscreteStepper(s0, interface.PHYSICAL_INPUTS)
    u = np.sin(0.05 * np.arange(n))
    ys = np.empty((n, len(rows)))
    st.step([0.0, 0, 0], h)
    st.reset()
    t0 = time.perf_counter()
    for k in range(n):
        ys[k] = st.outputs([u[k], 0, 0], rows=rows)
        st.step([u[k], 0, 0], h)
    t_st = (time.perf_counter() - t0) / n * 1e6
    Phi, Gam = discretise_zoh(s0.A, s0.B, h)
    E = s0.physical_input_matrix(interface.PHYSICAL_INPUTS)
    U = np.zeros((n, 3))
    U[:, 0] = u
    t0 = time.perf_counter()
    _, yd, _ = signal.dlsim((Phi, Gam @ E, s0.C[list(rows)], s0.D[list(rows)] @ E, h), U)
    t_dl = (time.perf_counter() - t0) / n * 1e6
    err = float(np.abs(ys - yd).max() / max(np.abs(yd).max(), 1e-300))
    return {"stepper_us": t_st, "dlsim_us": t_dl, "agreement": err, "n_states": s.A.shape[0],
            "kind": st.kind}


def rss_kb() -> int:
    """Current resident set size [kB] (Linux)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return -1


def long_run(path, n: int) -> dict:
    lp = Loop(path, "gust.w_y", OUTPUTS_4, "long")
    lp.run(1000)
    marks = {}
    done = 0
    t0 = time.perf_counter()
    for frac in (0.1, 1.0):
        target = int(n * frac)
        while done < target:
            k = min(100_000, target - done)
            lp.run(k)
            done += k
        marks[frac] = rss_kb()
    dt = time.perf_counter() - t0
    lp.close()
    return {"steps": n, "rss_10pct_kb": marks[0.1], "rss_end_kb": marks[1.0],
            "us_per_step": dt / n * 1e6}


def init_times(path) -> dict:
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    md = read_model_description(str(path))
    d = extract(str(path))
    out = []
    for k in range(3):
        t0 = time.perf_counter()
        f = FMU2Slave(guid=md.guid, unzipDirectory=d,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=f"i{k}")
        f.instantiate()
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        f.exitInitializationMode()
        out.append(time.perf_counter() - t0)
        f.terminate()
        f.freeInstance()
    return {"first_s": out[0], "again_s": min(out[1:])}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=2000, help="steps per round")
    ap.add_argument("--rounds", type=int, default=9, help="interleaved rounds")
    ap.add_argument("--long", type=int, default=1_000_000, help="steps of the memory run")
    ap.add_argument("--fmu", default=None, help="FMU to measure (default: build dist/ if stale)")
    args = ap.parse_args(argv)
    import numpy
    import scipy

    from harness.fmu_run import fmu_path
    path = Path(args.fmu) if args.fmu else fmu_path()
    print(f"EnginePylonWing FMU benchmark: {path}")
    print(f"  python {sys.version.split()[0]}, numpy {numpy.__version__}, scipy "
          f"{scipy.__version__}, OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}, "
          f"{os.cpu_count()} cores; medians of {args.rounds} interleaved rounds of "
          f"{args.steps} steps (h = 0.01 s)")
    t = init_times(path)
    print(f"  instantiate + initialise: first {t['first_s']:.2f} s, again {t['again_s']:.2f} s")
    with tempfile.TemporaryDirectory(prefix="epw_bench_") as tmp:
        tmp = Path(tmp)
        triv4, triv35 = build_trivial(tmp, 4), build_trivial(tmp, 35)
        outs35 = _outputs35(path)
        from epw_mmae.aircraft import example_aircraft
        d4 = float(example_aircraft().engine("outer").mount.d_d[3])
        loops = {
            "FMU, 4 outputs": Loop(path, "gust.w_y", OUTPUTS_4, "b4"),
            "trivial, 4 outputs": Loop(triv4, "u", [f"y{i}" for i in range(4)], "t4"),
            "FMU, 35 outputs": Loop(path, "gust.w_y", outs35, "b35"),
            "trivial, 35 outputs": Loop(triv35, "u", [f"y{i}" for i in range(35)], "t35"),
            "FMU, mount input every step": Loop(path, "gust.w_y", OUTPUTS_4, "bm",
                                                mount=("outer.d_d4", d4)),
        }
        res = per_step(loops, args.steps, args.rounds)
        for lp in loops.values():
            lp.close()
    print("\n  per step (set inputs + doStep + getReal), µs: median (min)")
    for k, (med, mn) in res.items():
        print(f"    {k:34s} {med:8.2f} ({mn:6.2f})")
    p4 = res["FMU, 4 outputs"][0] / res["trivial, 4 outputs"][0]
    p35 = res["FMU, 35 outputs"][0] / res["trivial, 35 outputs"][0]
    pm = res["FMU, mount input every step"][0] / res["FMU, 4 outputs"][0]
    print(f"  plain step / trivial slave: {p4:.2f} x with 4 outputs (target <= 1.5), "
          f"{p35:.2f} x with 35")
    print(f"  mount input new every step / plain step: {pm:.2f} x (target <= 3)")
    m = model_alone()
    print(f"\n  the model alone ({m['n_states']} states, {m['kind']} coordinates): stepper "
          f"{m['stepper_us']:.2f} µs/step with 4 outputs, dlsim {m['dlsim_us']:.2f} µs/step; "
          f"agree to {m['agreement']:.1e} of the peak")
    if args.long:
        r = long_run(path, args.long)
        print(f"\n  {r['steps']:,} steps: RSS {r['rss_10pct_kb'] / 1024:.1f} MB after 10 %, "
              f"{r['rss_end_kb'] / 1024:.1f} MB at the end ({r['us_per_step']:.1f} µs/step)")
    return 0


def _outputs35(path):
    from fmpy import read_model_description
    md = read_model_description(str(path))
    return [v.name for v in md.modelVariables if v.causality == "output"][:35]


if __name__ == "__main__":
    sys.exit(main())
