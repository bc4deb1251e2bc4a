"""The worst step: what a step whose size or mount inputs changed costs
against a plain step, on both FMUs (prints figures; not a test).

    python -m benchmarks.bench_worst_step [--steps N] [--rounds R] [--native FMU] [--python FMU]
                                          [--extra LABEL=FMU ...]

Each loop is an fmpy ``FMU2Slave`` loop of setReal (``gust.w_y``, and a
mount input where the pattern changes one) + doStep + getReal (4 outputs),
every step timed on its own.  The patterns (the same schedule, from a fixed
seed, for both FMUs):

* ``plain``: h = 0.01 s (the DefaultExperiment's), no mount change;
* ``4 step sizes``: h drawn from 0.005, 0.01, 0.0123, 0.02 s each step;
* ``mount small``: h = 0.01 s, every tenth step one mount input set within
  ±20 % of its start value (the low-rank correction's range);
* ``mount extreme``: h = 0.01 s, every tenth step one stiffness or damping
  input set to an extreme allowed value (b_d 0 or 1e12, d_d 1e10), the
  previous one back to its start value;
* ``issue 19``: both of the last two: 4 step sizes and an extreme mount
  every tenth step (the case of issue 19, item 5);
* ``new h every step``: h = 0.01 s × (1 + U(0, 0.5)): no step size twice.

Every round runs every pattern on a new instance of each FMU (instantiate
and initialise are not timed; a new instance starts with cold caches),
rounds interleaved so that every loop sees the same machine load.  A step
that is costly by its work is costly in every round, a step slowed by the
machine (preemption, another process) in one: so the cost of step k is the
*minimum* over the rounds, and the worst step is the largest of those.  The
plain step is the median over the steps of the ``plain`` pattern.

``--extra`` adds FMUs to the same interleaved rounds (e.g. the FMUs of
another commit: before/after figures under the same machine load).  The
Python FMU's discretisations run on OpenBLAS: on a machine whose other core
is busy, run with ``OPENBLAS_NUM_THREADS=1`` (the README's advice to hosts).

Target (issue 19, item 5): every step <= 10 x a plain step, or the FMU says
once through the FMI log why a step is slow and what it cost.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUTPUTS_4 = ("outer.pylon_root.M_x", "outer.wing_section.M_x", "wing_root.M_x", "outer.cm.a_y")
SIZES = (0.005, 0.01, 0.0123, 0.02)          # [s] the step sizes of issue 19
TARGET = 10.0                                # a changed step: at most this times a plain step
PATTERNS = ("plain", "4 step sizes", "mount small", "mount extreme", "issue 19",
            "new h every step")


def schedule(pattern: str, n: int, mount_names, starts, seed: int = 19):
    """Per step: (h [s], gust [m/s], {mount input: value} to set before it)."""
    rng = np.random.default_rng(seed)
    sizes = pattern in ("4 step sizes", "issue 19")
    small = pattern == "mount small"
    extreme = pattern in ("mount extreme", "issue 19")
    bonds = [k for k in mount_names if ".b_d" in k or ".d_d" in k]
    out, last = [], None
    for k in range(n):
        if sizes:
            h = float(SIZES[rng.integers(len(SIZES))])
        elif pattern == "new h every step":
            h = 0.01 * (1.0 + 0.5 * float(rng.random()))
        else:
            h = 0.01
        mount = {}
        if (small or extreme) and k % 10 == 5:
            name = bonds[rng.integers(len(bonds))]
            if last is not None and last != name:
                mount[last] = starts[last]           # the previous one back to its start
            if small:
                mount[name] = starts[name] * (1.0 + 0.4 * (float(rng.random()) - 0.5))
            elif ".b_d" in name:
                mount[name] = float(rng.choice([0.0, 1e12]))
            else:
                mount[name] = 1e10
            last = name
        out.append((h, 5.0 * float(np.sin(0.05 * k)), mount))
    return out


class Instance:
    """One initialised FMU2Slave of an extracted FMU."""

    def __init__(self, unzipped: str, md, name: str):
        from fmpy.fmi2 import FMU2Slave
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def run(self, sched) -> np.ndarray:
        """Cost [µs] of every step of ``sched`` (set inputs + doStep + get outputs)."""
        f = self.fmu
        setReal, doStep, getReal = f.setReal, f.doStep, f.getReal
        vin, vout = [self.vr["gust.w_y"]], [self.vr[n] for n in OUTPUTS_4]
        plan = [(h, w, [self.vr[k] for k in m], list(m.values())) for h, w, m in sched]
        dt = np.empty(len(plan))
        clock = time.perf_counter_ns
        t = 0.0
        for k, (h, w, mvr, mval) in enumerate(plan):
            t0 = clock()
            if mvr:
                setReal(vin + mvr, [w] + mval)
            else:
                setReal(vin, [w])
            doStep(t, h)                     # fmpy raises on fmi2Discard and worse
            getReal(vout)
            dt[k] = (clock() - t0) * 1e-3
            t += h
        return dt

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


def measure(fmus: dict, n: int, rounds: int) -> dict:
    """{fmu: {pattern: per-step cost [µs], minimum over the rounds}}."""
    from fmpy import extract, read_model_description
    prepared = {}
    for label, path in fmus.items():
        md = read_model_description(str(path))
        starts = {v.name: float(v.start) for v in md.modelVariables if v.causality == "input"}
        mounts = [k for k in starts if k not in ("gust.w_y", "runway.h_nose", "runway.h_main")]
        prepared[label] = (extract(str(path)), md, {p: schedule(p, n, mounts, starts)
                                                     for p in PATTERNS})
    best = {label: {p: None for p in PATTERNS} for label in fmus}
    for r in range(rounds):
        for p in PATTERNS:
            for label, (unz, md, scheds) in prepared.items():
                inst = Instance(unz, md, f"{label[:2]}{r}{PATTERNS.index(p)}")
                dt = inst.run(scheds[p])
                inst.close()
                cur = best[label][p]
                best[label][p] = dt if cur is None else np.minimum(cur, dt)
    return best


def build(tmp: Path, native: bool) -> Path:
    """Build an FMU from this checkout into ``tmp`` (the users' command)."""
    cmd = [sys.executable, str(ROOT / "build_fmu.py"), "--dest", str(tmp)]
    r = subprocess.run(cmd + (["--native"] if native else []), cwd=ROOT, capture_output=True,
                       text=True)
    if r.returncode != 0:
        raise RuntimeError(r.stderr)
    return tmp / ("EnginePylonWingNative.fmu" if native else "EnginePylonWing.fmu")


def report(best: dict) -> list[str]:
    lines = []
    for label, res in best.items():
        plain = statistics.median(res["plain"][1:].tolist())
        lines.append(f"\n{label}: plain step {plain:.1f} µs (median of the plain pattern)")
        lines.append("| pattern | mean µs | worst step µs (at) | worst / plain | steps > "
                     f"{TARGET:g} x plain |")
        lines.append("|---|---|---|---|---|")
        for p in PATTERNS:
            dt = res[p]
            k = int(dt.argmax())
            over = int((dt > TARGET * plain).sum())
            lines.append(f"| {p} | {dt.mean():.1f} | {dt[k]:.0f} (step {k}) | "
                         f"{dt[k] / plain:.0f} | {over} of {dt.size} |")
        worst = max(PATTERNS, key=lambda p: res[p].max())
        lines.append(f"  worst case found: {res[worst].max() / 1e3:.2f} ms in '{worst}' = "
                     f"{res[worst].max() / plain:.0f} x the plain step of {plain:.1f} µs")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=600, help="steps per pattern and round")
    ap.add_argument("--rounds", type=int, default=3, help="interleaved rounds")
    ap.add_argument("--native", default=None, help="native FMU (default: export one now)")
    ap.add_argument("--python", default=None, help="Python FMU (default: build one now)")
    ap.add_argument("--extra", action="append", default=[], metavar="LABEL=FMU",
                    help="another FMU in the same rounds (repeatable)")
    args = ap.parse_args(argv)
    extra = dict(e.split("=", 1) for e in args.extra)
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="epw_bench_worst_") as tmp:
        tmp = Path(tmp)
        native = Path(args.native) if args.native else build(tmp / "native", True)
        python = Path(args.python) if args.python else build(tmp / "python", False)
        print("EnginePylonWing worst-step benchmark")
        print(f"  native FMU {native}\n  Python FMU {python}")
        for label, path in extra.items():
            print(f"  {label}: {path}")
        print(f"  python {sys.version.split()[0]}, {os.cpu_count()} cores, load average "
              f"{load:.2f}, OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}; "
              f"{args.rounds} interleaved rounds of {args.steps} steps per pattern, each step "
              "timed alone (set inputs + doStep + getReal of 4 outputs); the cost of a step is "
              "its minimum over the rounds")
        fmus = {"native FMU": native, "Python FMU": python}
        fmus.update({label: Path(path) for label, path in extra.items()})
        best = measure(fmus, args.steps, args.rounds)
    for line in report(best):
        print(line)
    print(f"\n  load average before/after {load:.2f} / {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
