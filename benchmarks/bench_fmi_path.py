"""Where the Python FMU's FMI path costs more than the trivial slave's (prints figures; not a test).

    python -m benchmarks.bench_fmi_path [--fmu PATH] [--steps N] [--rounds R]

``bench_fmu`` finds the C path (fmpy's ctypes calls, the guard, pythonfmu's
library) of the plain step some 5-8 µs dearer for this FMU than for the
trivial slave.  This benchmark tells apart the two explanations, on the
FMU's own Python instance inside the fmpy ``FMU2Slave`` (found by the
garbage collector: the one instance pythonfmu created), in one process,
rounds interleaved, processor time:

* the C path itself: doStep through fmpy with the instance's ``do_step``
  replaced by one that does nothing, against the trivial slave's doStep
  (its ``do_step`` does nothing either): the guard's registry lookup, lock
  and status bookkeeping, and anything else of ours in C, are the
  difference;
* the same Python work under the C path: doStep through fmpy against the
  instance's ``do_step`` called from Python, on the same instance;
* interference: the instance's ``do_step`` called from Python with the
  trivial slave's doStep (through fmpy and pythonfmu, no guard) between
  the calls, and with plain Python of about the same duration between
  them, each against the sum of its parts.

Run with ``OPENBLAS_NUM_THREADS=1`` to keep OpenBLAS's spinning threads
(after the instantiation's matrix work) out of processor time.
"""

from __future__ import annotations

import argparse
import gc
import statistics
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.bench_fmu import OUTPUTS_4, Loop, build_trivial, machine


def _instance(type_name: str):
    found = [o for o in gc.get_objects() if type(o).__name__ == type_name]
    if len(found) != 1:
        raise RuntimeError(f"{len(found)} Python instances of {type_name} (expected 1)")
    return found[0]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmu", default=None, help="FMU to measure (default: build dist/ if stale)")
    ap.add_argument("--steps", type=int, default=2000, help="calls per round")
    ap.add_argument("--rounds", type=int, default=9, help="interleaved rounds")
    args = ap.parse_args(argv)
    from harness.fmu_run import fmu_path
    path = Path(args.fmu) if args.fmu else fmu_path()
    with tempfile.TemporaryDirectory(prefix="epw_bench_path_") as tmp:
        fmu = Loop(path, "gust.w_y", OUTPUTS_4, "p")
        triv = Loop(build_trivial(Path(tmp), 4), "u", [f"y{i}" for i in range(4)], "pt")
        inst = _instance("EnginePylonWing")
        clock = {"t": 0.0}

        def c_step(n):
            ds, t = fmu.fmu.doStep, clock["t"]
            for _ in range(n):
                ds(t, 0.01)
                t += 0.01
            clock["t"] = t

        def py_step(n):
            ds, t = inst.do_step, clock["t"]
            for _ in range(n):
                ds(t, 0.01)
                t += 0.01
            clock["t"] = t

        def trivial_step(n):
            ds = triv.fmu.doStep
            for _ in range(n):
                ds(0.0, 0.01)

        def filler(n):
            for _ in range(n):
                x = 0
                for j in range(40):
                    x += j

        def py_step_trivial(n):
            ds, t, tds = inst.do_step, clock["t"], triv.fmu.doStep
            for _ in range(n):
                ds(t, 0.01)
                t += 0.01
                tds(0.0, 0.01)
            clock["t"] = t

        def py_step_filler(n):
            ds, t = inst.do_step, clock["t"]
            for _ in range(n):
                ds(t, 0.01)
                t += 0.01
                x = 0
                for j in range(40):
                    x += j
            clock["t"] = t

        def rounds(fs):
            for f in fs.values():
                f(200)
            s = {k: [] for k in fs}
            for _ in range(args.rounds):
                for k, f in fs.items():
                    c0 = time.process_time()
                    f(args.steps)
                    s[k].append((time.process_time() - c0) / args.steps * 1e6)
            return {k: statistics.median(v) for k, v in s.items()}

        r = rounds({"doStep through fmpy": c_step, "do_step from Python": py_step,
                    "trivial doStep": trivial_step, "filler": filler,
                    "do_step + trivial doStep": py_step_trivial,
                    "do_step + filler": py_step_filler})
        real = inst.do_step
        inst.do_step = lambda current_time, step_size: True
        try:
            r0 = rounds({"no-op doStep through fmpy": c_step, "trivial doStep": trivial_step})
        finally:
            inst.do_step = real
        fmu.close()
        triv.close()
    print(f"FMI path of {path}\n  {machine()}; medians of {args.rounds} interleaved rounds of "
          f"{args.steps} calls, processor time [µs per call]")
    print(f"  C path alone: no-op do_step through fmpy {r0['no-op doStep through fmpy']:.2f}, "
          f"the trivial slave's doStep {r0['trivial doStep']:.2f}")
    print(f"  the same do_step: through fmpy {r['doStep through fmpy']:.2f}, from Python "
          f"{r['do_step from Python']:.2f} (difference {r['doStep through fmpy'] - r['do_step from Python']:.2f}"
          f"; the C path alone {r0['no-op doStep through fmpy']:.2f})")
    print(f"  interference: do_step + the trivial slave's doStep {r['do_step + trivial doStep']:.2f} "
          f"against the sum {r['do_step from Python'] + r['trivial doStep']:.2f}; do_step + "
          f"plain Python {r['do_step + filler']:.2f} against the sum "
          f"{r['do_step from Python'] + r['filler']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
