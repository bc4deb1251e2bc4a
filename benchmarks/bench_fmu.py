"""Benchmark of the EnginePylonWing FMU (prints figures; not a test).

    python -m benchmarks.bench_fmu [--steps N] [--rounds R] [--fmu PATH] [--long N]

Measured in one run, on this machine, rounds interleaved so that every loop
sees the same machine load (medians over the rounds, and the spread):

* a plain step in an fmpy ``FMU2Slave`` loop (set ``gust.w_y``, doStep, get
  the issue's 4 outputs) against a trivial pythonfmu slave built the same way
  with the same 1 input and 4 outputs; the same with 35 outputs read;
* where the plain step's time goes: the same loop on the slave's hooks
  called from Python (``set_real``, ``do_step``, ``get_real`` of the FMU's own
  ``EnginePylonWing.py`` and model package, instantiated from its
  ``resources/``; the same for the trivial slave), on the model's
  ``Component`` alone (set, do_step, get: no FMI, no pythonfmu, no fmpy) and
  on its ``DiscreteStepper`` alone (step + 4 outputs).  The FMU loop minus
  the hooks loop is the C path (fmpy's ctypes calls, the guard, pythonfmu's
  library), to compare with the trivial slave's C path; the hooks minus
  the Component is the slave adapter's own cost;
* a step with a mount input new every step, with the gust: ``outer.d_d4``
  within ±5 % at 1.3 Hz (the live-mount correction only), and on a slow
  sine, ±30 % at 0.1 Hz (the correction, and an exact re-discretisation each
  time the value has moved 25 % from the reference), against the plain step;
* ``scipy.signal.dlsim`` on the same discrete system;
* memory over ``--long`` steps (default 10⁶): resident set size after 10 %
  and at the end;
* instantiate + initialise.

Every loop is timed by the wall clock and by the process's processor time
(``time.process_time``).  On a quiet machine the two agree; on a shared one
(other processes on the cores) the wall clock adds the time the process
waited, unevenly between loops, and processor time is what a quiet host
would see.  That is why this benchmark once printed 2.37 x for the plain
step (one wall-clock run in which the trivial slave took 16.7 µs instead of
its usual 11.7–12) while a host measured 3.2–3.4 x: both figures are printed
now, with the load average before and after the rounds and the BLAS thread
setting; the ratio to quote is the processor-time one when the load average
exceeds the number of cores.  The loop is a host's: the FMU and the trivial
slave are both instances in one process, each round runs each loop for
``--steps`` steps.

Targets (issue 23, item 2): plain step <= 2.0 x the trivial slave's; mount
input new every step <= 3 x the plain step; memory flat.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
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

# the 4 outputs, in its order
OUTPUTS_4 = ("outer.pylon_root.M_x", "outer.wing_section.M_x", "outer.cm.a_y", "wing_root.M_x")
# [s] the pause before each loop of the slow-sine group (see per_step_both)
SETTLE_S = 0.3
# the mount schedules: (amplitude [1], frequency [Hz]) of outer.d_d4 around its start value
MOUNT_FAST = (0.05, 1.3)
MOUNT_SLOW = (0.30, 0.1)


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
    """An initialised FMU2Slave and the value references of one loop.

    ``mount``: ``(name, start value, amplitude, frequency [Hz])``: that input
    set every step to ``start (1 + amplitude sin(2 pi f t))`` with the gust.
    """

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
            name_m, base, amp, freq = mount
            self.mount = ([self.vr[input_name], self.vr[name_m]], base, amp, freq)
        self.t = 0.0
        self.k = 0

    def run(self, n, h=0.01):
        """Per-step cost [µs] of set input(s) + doStep + get outputs: (wall
        clock, processor time)."""
        f, vin, vout = self.fmu, self.vin, self.vout
        t, k = self.t, self.k
        setReal, doStep, getReal = f.setReal, f.doStep, f.getReal
        sin = math.sin
        if self.mount is None:
            t0, c0 = time.perf_counter(), time.process_time()
            for _ in range(n):
                setReal(vin, [sin(0.05 * k)])
                doStep(t, h)
                t += h
                k += 1
                getReal(vout)
        else:
            vrs, base, amp, w = self.mount
            w *= 2.0 * math.pi
            t0, c0 = time.perf_counter(), time.process_time()
            for _ in range(n):
                setReal(vrs, [sin(0.05 * k), base * (1.0 + amp * sin(w * t))])
                doStep(t, h)
                t += h
                k += 1
                getReal(vout)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        self.t, self.k = t, k
        return wall / n * 1e6, cpu / n * 1e6

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


class HooksLoop:
    """The same loop on a slave's Python hooks (``set_real``, ``do_step``,
    ``get_real``) called from Python: the slave class of the FMU at ``path``,
    instantiated from its own ``resources/`` folder (no fmpy, no C), with
    lists for the value references and values as pythonfmu passes them."""

    def __init__(self, path, input_name, output_names, name):
        import importlib.util
        import zipfile

        from fmpy import read_model_description
        md = read_model_description(str(path))
        vr = {v.name: v.valueReference for v in md.modelVariables}
        self._dir = tempfile.TemporaryDirectory(prefix="epw_bench_hooks_")
        with zipfile.ZipFile(path) as z:
            z.extractall(self._dir.name)
        res = os.path.join(self._dir.name, "resources")
        ident = md.coSimulation.modelIdentifier
        spec = importlib.util.spec_from_file_location(f"_bench_hooks_{name}",
                                                      os.path.join(res, ident + ".py"))
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)     # pythonfmu from this environment
        self.slave = s = getattr(mod, ident)(instance_name=name, resources=res)
        s.setup_experiment(0.0, None, None)
        s.enter_initialization_mode()
        s.exit_initialization_mode()
        self.vin = [vr[input_name]]
        self.vout = [vr[n] for n in output_names]
        self.t = 0.0
        self.k = 0

    def run(self, n, h=0.01):
        s, vin, vout = self.slave, self.vin, self.vout
        t, k = self.t, self.k
        set_real, do_step, get_real = s.set_real, s.do_step, s.get_real
        sin = math.sin
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(n):
            set_real(list(vin), [sin(0.05 * k)])
            do_step(t, h)
            t += h
            k += 1
            get_real(list(vout))
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        self.t, self.k = t, k
        return wall / n * 1e6, cpu / n * 1e6

    def close(self):
        self.slave.terminate()


class ComponentLoop:
    """The same loop on the model's :class:`epw_mmae.component.Component`
    alone (set, do_step, get, as the slave calls them; no FMI), or with
    ``stepper_only`` on its :class:`~epw_mmae.stepping.DiscreteStepper`
    alone (step + the 4 outputs)."""

    def __init__(self, output_names, stepper_only=False):
        from epw_mmae import component
        c = component.Component(lambda level, msg: None)
        c.enter_initialization()
        c.exit_initialization()
        self.c = c
        self.vin = [c.index["gust.w_y"]]
        self.vout = [c.index[n] for n in output_names]
        self.rows = tuple(v - c.out_vr0 for v in self.vout)
        self.stepper_only = stepper_only
        self.t = 0.0
        self.k = 0

    def run(self, n, h=0.01):
        c, vin, vout = self.c, self.vin, self.vout
        t, k = self.t, self.k
        sin = math.sin
        t0, c0 = time.perf_counter(), time.process_time()
        if self.stepper_only:
            st, rows, u, y = c.stepper, self.rows, [0.0, 0.0, 0.0], np.empty(len(vout))
            for _ in range(n):
                u[0] = sin(0.05 * k)
                st.step(u, h)
                k += 1
                st.outputs(u, out=y, rows=rows)
        else:
            cset, step, get = c.set, c.do_step, c.get
            for _ in range(n):
                cset(vin, [sin(0.05 * k)], "Real")
                step(t, h)
                t += h
                k += 1
                get(vout, "Real")
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        self.t, self.k = t, k
        return wall / n * 1e6, cpu / n * 1e6

    def close(self):
        pass


def per_step(loops: dict, n: int, rounds: int) -> dict:
    """Interleaved rounds: per-step wall-clock cost [µs] of each loop,
    (median, min)."""
    r = per_step_both(loops, n, rounds)
    return {k: (v["wall"][0], v["wall"][1]) for k, v in r["loops"].items()}


def per_step_both(loops: dict, n: int, rounds: int, settle: float = 0.0) -> dict:
    """Interleaved rounds: per-step cost [µs] of each loop by the wall clock
    and by processor time, each as (median, min, max); and the load average
    (1 min) before and after the rounds.

    ``settle`` [s]: a pause before each loop is timed.  OpenBLAS's threads
    spin for a while after a threaded product (a re-discretisation) before
    they sleep, and processor time counts every thread of the process: without
    the pause, the spinning after one loop's products falls into the next
    loop's figure (it did: the plain step measured 63 µs after the slow-sine
    loop against 38 µs in the other group).
    """
    for lp in loops.values():
        lp.run(200)                          # warm-up: first discretisation, caches
    load0 = os.getloadavg()[0]
    samples = {k: ([], []) for k in loops}
    for _ in range(rounds):
        for k, lp in loops.items():
            if settle:
                time.sleep(settle)
            w, c = lp.run(n)
            samples[k][0].append(w)
            samples[k][1].append(c)

    def stats(v):
        return statistics.median(v), min(v), max(v)

    return {"loops": {k: {"wall": stats(w), "cpu": stats(c)} for k, (w, c) in samples.items()},
            "load": (load0, os.getloadavg()[0])}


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


# the BLAS thread setting this process started with (OpenBLAS reads it when it is
# loaded; native_fmu, imported later by bench_native, sets a default of its own
# for the processes it starts)
BLAS_THREADS_AT_START = os.environ.get("OPENBLAS_NUM_THREADS")


def machine() -> str:
    """The machine and the BLAS thread setting, for every printed figure."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    threads = BLAS_THREADS_AT_START or "(unset: all cores)"
    return f"{cpu}, {os.cpu_count()} cores, OPENBLAS_NUM_THREADS={threads}"


def print_table(res: dict, baseline_of: dict) -> None:
    """One line per loop: wall and processor time, median (min–max) [µs],
    each with its baseline's figure and the ratio to it."""
    L = res["loops"]
    print(f"    load average (1 min) {res['load'][0]:.2f} before, {res['load'][1]:.2f} after the "
          "rounds")
    print("    | loop | wall µs median (min–max) | CPU µs median (min–max) | against | ratio "
          "wall | ratio CPU |")
    print("    |---|---|---|---|---|---|")
    for k, v in L.items():
        w, c = v["wall"], v["cpu"]
        base = baseline_of.get(k)
        if base is None:
            against, rw, rc = "", "", ""
        else:
            bw, bc = L[base]["wall"][0], L[base]["cpu"][0]
            against = f"{base} ({bw:.2f} / {bc:.2f})"
            rw, rc = f"{w[0] / bw:.2f}", f"{c[0] / bc:.2f}"
        print(f"    | {k} | {w[0]:.2f} ({w[1]:.2f}–{w[2]:.2f}) | {c[0]:.2f} ({c[1]:.2f}–{c[2]:.2f}) "
              f"| {against} | {rw} | {rc} |")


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
    print(f"  {machine()}; load average {os.getloadavg()[0]:.2f}")
    print(f"  python {sys.version.split()[0]}, numpy {numpy.__version__}, scipy "
          f"{scipy.__version__}; medians of {args.rounds} interleaved rounds of "
          f"{args.steps} steps (h = 0.01 s)")
    t = init_times(path)
    print(f"  instantiate + initialise: first {t['first_s']:.2f} s, again {t['again_s']:.2f} s")
    from epw_mmae.aircraft import example_aircraft
    d4 = float(example_aircraft().engine("outer").mount.d_d[3])
    with tempfile.TemporaryDirectory(prefix="epw_bench_") as tmp:
        tmp = Path(tmp)
        triv4, triv35 = build_trivial(tmp, 4), build_trivial(tmp, 35)
        outs35 = _outputs35(path)
        fast = f"±{MOUNT_FAST[0]:.0%} at {MOUNT_FAST[1]:g} Hz"
        slow = f"±{MOUNT_SLOW[0]:.0%} at {MOUNT_SLOW[1]:g} Hz"
        loops = {
            "FMU, 4 outputs": Loop(path, "gust.w_y", OUTPUTS_4, "b4"),
            "trivial, 4 outputs": Loop(triv4, "u", [f"y{i}" for i in range(4)], "t4"),
            "slave hooks alone, 4 outputs": HooksLoop(path, "gust.w_y", OUTPUTS_4, "h4"),
            "trivial hooks alone, 4 outputs": HooksLoop(triv4, "u", [f"y{i}" for i in range(4)],
                                                        "th4"),
            "Component alone, 4 outputs": ComponentLoop(OUTPUTS_4),
            "DiscreteStepper alone, 4 outputs": ComponentLoop(OUTPUTS_4, stepper_only=True),
            "FMU, 35 outputs": Loop(path, "gust.w_y", outs35, "b35"),
            "trivial, 35 outputs": Loop(triv35, "u", [f"y{i}" for i in range(35)], "t35"),
            f"FMU, outer.d_d4 every step {fast}": Loop(path, "gust.w_y", OUTPUTS_4, "bm",
                                                      mount=("outer.d_d4", d4) + MOUNT_FAST),
        }
        res = per_step_both(loops, args.steps, args.rounds)
        # the slow sine re-discretises (matrix exponentials, on OpenBLAS's threads): a
        # group of its own, so that BLAS threads still spinning after its products
        # (processor time of the process) do not fall into the other loops' figures
        slow_loops = {
            "FMU, 4 outputs": loops["FMU, 4 outputs"],
            "trivial, 4 outputs": loops["trivial, 4 outputs"],
            f"FMU, outer.d_d4 every step {slow}": Loop(path, "gust.w_y", OUTPUTS_4, "bs",
                                                      mount=("outer.d_d4", d4) + MOUNT_SLOW),
        }
        res_slow = per_step_both(slow_loops, args.steps, args.rounds, settle=SETTLE_S)
        for lp in list(loops.values()) + [slow_loops[f"FMU, outer.d_d4 every step {slow}"]]:
            lp.close()
    base = {"FMU, 4 outputs": "trivial, 4 outputs",
            "slave hooks alone, 4 outputs": "trivial hooks alone, 4 outputs",
            "Component alone, 4 outputs": "trivial, 4 outputs",
            "DiscreteStepper alone, 4 outputs": "trivial, 4 outputs",
            "FMU, 35 outputs": "trivial, 35 outputs",
            f"FMU, outer.d_d4 every step {fast}": "FMU, 4 outputs",
            f"FMU, outer.d_d4 every step {slow}": "FMU, 4 outputs"}
    print("\n  per step (set inputs + doStep + getReal), µs:")
    print_table(res, base)
    print("\n  the mount on a slow sine (its own rounds, with the plain step and the trivial slave "
          "again), µs:")
    print_table(res_slow, base)
    L = res["loops"]
    S = res_slow["loops"]

    for clock in ("cpu", "wall"):
        name = "processor time" if clock == "cpu" else "wall clock"
        p4 = L["FMU, 4 outputs"][clock][0] / L["trivial, 4 outputs"][clock][0]
        p35 = L["FMU, 35 outputs"][clock][0] / L["trivial, 35 outputs"][clock][0]
        pf = L[f"FMU, outer.d_d4 every step {fast}"][clock][0] / L["FMU, 4 outputs"][clock][0]
        ps = S[f"FMU, outer.d_d4 every step {slow}"][clock][0] / S["FMU, 4 outputs"][clock][0]
        print(f"  {name}: plain step / trivial slave {p4:.2f} x with 4 outputs (target <= 2.0: "
              f"{'met' if p4 <= 2.0 else 'NOT met'}), {p35:.2f} x with 35; mount input new every "
              f"step / plain step {pf:.2f} x ({fast}), {ps:.2f} x ({slow}) (target <= 3)")
    cpu = {k: v["cpu"][0] for k, v in L.items()}
    c_path = cpu["FMU, 4 outputs"] - cpu["slave hooks alone, 4 outputs"]
    c_path_t = cpu["trivial, 4 outputs"] - cpu["trivial hooks alone, 4 outputs"]
    adapter = cpu["slave hooks alone, 4 outputs"] - cpu["Component alone, 4 outputs"]
    print(f"  where the plain step's processor time goes: the C path (fmpy's ctypes calls, the "
          f"guard, pythonfmu's library) {c_path:.2f} µs (the trivial slave's: {c_path_t:.2f}), "
          f"the slave's hooks over the Component {adapter:.2f} µs, the Component "
          f"{cpu['Component alone, 4 outputs']:.2f} µs, of which the stepper "
          f"{cpu['DiscreteStepper alone, 4 outputs']:.2f} µs (the trivial slave's hooks: "
          f"{cpu['trivial hooks alone, 4 outputs']:.2f})")
    m = model_alone()
    print(f"\n  the model alone ({m['n_states']} states, {m['kind']} coordinates): stepper "
          f"{m['stepper_us']:.2f} µs/step with 4 outputs, dlsim {m['dlsim_us']:.2f} µs/step; "
          f"agree to {m['agreement']:.1e} of the peak (wall clock; load average "
          f"{os.getloadavg()[0]:.2f})")
    if args.long:
        r = long_run(path, args.long)
        print(f"\n  {r['steps']:,} steps: RSS {r['rss_10pct_kb'] / 1024:.1f} MB after 10 %, "
              f"{r['rss_end_kb'] / 1024:.1f} MB at the end ({r['us_per_step']:.1f} µs/step, "
              f"wall clock; load average {os.getloadavg()[0]:.2f})")
    return 0


def _outputs35(path):
    from fmpy import read_model_description
    md = read_model_description(str(path))
    return [v.name for v in md.modelVariables if v.causality == "output"][:35]


if __name__ == "__main__":
    sys.exit(main())
