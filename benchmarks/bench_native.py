"""Benchmark of the native FMU against the Python FMU and a trivial C FMU
(prints figures; not a test).

    python -m benchmarks.bench_native [--steps N] [--rounds R] [--native FMU] [--python FMU]

Measured in one run, rounds interleaved so that every loop sees the same
machine load (medians over the rounds), each loop an fmpy ``FMU2Slave`` loop
of setReal (1 input) + doStep + getReal (4 outputs), h = 0.01 s:

* the native FMU (``EnginePylonWingNative.fmu``, the example at 100 m/s);
* the Python FMU (``EnginePylonWing.fmu``), same inputs and outputs;
* a trivial C FMU with 1 input and 4 outputs (it copies the input to an
  output), generated here and compiled the same way as the native FMU
  (``native_fmu.compile_command``, same flags): the cost of fmpy's calls;
* the native FMU with a mount input new every step (``outer.d_d4`` within
  ±5 %, the live-mount correction);
* the native core alone: step + 4 outputs in a C loop (no FMI, no host),
  compiled from the FMU's sources with its flags;
* the export of the example (``python build_fmu.py --native``, wall time of
  the command in a fresh process), compiling the binaries and with them from
  the cache.

Targets (issue 23, item 1): native step <= 1.5 x the trivial C FMU's, a mount input new
every step <= 2 x the plain step; export < 10 s.  Every loop is timed by the wall clock
and by processor time (see ``benchmarks.bench_fmu``).
The FMUs are built into a temporary folder unless given.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

TRIVIAL_C = r"""/* Trivial FMI 2.0 co-simulation FMU for the benchmark: 1 input, 4 outputs,
 * doStep copies the input to y0.  The cost of a step through a host is the
 * host's own. */
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

typedef struct { double u, y[4], t; } Trivial;

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean l, size_t n, const fmi2String k[])
{ (void)c; (void)l; (void)n; (void)k; return fmi2OK; }
fmi2Component fmi2Instantiate(fmi2String n, fmi2Type t, fmi2String g, fmi2String r,
                              const fmi2CallbackFunctions *f, fmi2Boolean v, fmi2Boolean l)
{ (void)n; (void)t; (void)g; (void)r; (void)f; (void)v; (void)l;
  return (fmi2Component)calloc(1, sizeof(Trivial)); }
void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean a, fmi2Real b, fmi2Real t0,
                               fmi2Boolean d, fmi2Real e)
{ (void)a; (void)b; (void)d; (void)e; ((Trivial *)c)->t = t0; return fmi2OK; }
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { memset(c, 0, sizeof(Trivial)); return fmi2OK; }
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{ Trivial *s = (Trivial *)c; size_t k;
  for (k = 0; k < n; k++) { if (vr[k] > 4) return fmi2Error; v[k] = vr[k] ? s->y[vr[k] - 1] : s->u; }
  return fmi2OK; }
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real v[])
{ size_t k; for (k = 0; k < n; k++) { if (vr[k] != 0) return fmi2Error; ((Trivial *)c)->u = v[k]; }
  return fmi2OK; }
#define NOPE(decl) decl { return fmi2Error; }
NOPE(fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference r[], size_t n, fmi2Integer v[]))
NOPE(fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference r[], size_t n, fmi2Boolean v[]))
NOPE(fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference r[], size_t n, fmi2String v[]))
NOPE(fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference r[], size_t n, const fmi2Integer v[]))
NOPE(fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference r[], size_t n, const fmi2Boolean v[]))
NOPE(fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference r[], size_t n, const fmi2String v[]))
NOPE(fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s))
NOPE(fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s))
NOPE(fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s))
NOPE(fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n))
NOPE(fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n))
NOPE(fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s))
NOPE(fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference a[], size_t n,
     const fmi2ValueReference b[], size_t m, const fmi2Real d[], fmi2Real e[]))
NOPE(fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference r[], size_t n,
     const fmi2Integer o[], const fmi2Real v[]))
NOPE(fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference r[], size_t n,
     const fmi2Integer o[], fmi2Real v[]))
NOPE(fmi2Status fmi2CancelStep(fmi2Component c))
NOPE(fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v))
NOPE(fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v))
NOPE(fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v))
NOPE(fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v))
NOPE(fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v))
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean b)
{ Trivial *s = (Trivial *)c; (void)t; (void)b; s->y[0] = s->u; s->t += h; return fmi2OK; }
"""

TRIVIAL_MD = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="EpwTrivialC" guid="{{0b1e5c1a-0000-4000-8000-000000000001}}" variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="EpwTrivialC" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canNotUseMemoryManagementFunctions="true"/>
  <ModelVariables>
    <ScalarVariable name="u" valueReference="0" causality="input"><Real start="0"/></ScalarVariable>
{outputs}
  </ModelVariables>
  <ModelStructure>
    <Outputs>
{unknowns}
    </Outputs>
    <InitialUnknowns>
{unknowns}
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""

CORE_LOOP_C = r"""/* The native core alone: step + 4 outputs in a C loop (no FMI, no host). */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "epw_core.h"
int main(int argc, char **argv)
{
    FILE *f;
    long n;
    void *b;
    epw_model *m;
    epw_core *c;
    char msg[256];
    double u[3] = {0, 0, 0}, y[4];
    int rows[4] = {ROWS}, k, N = argc > 2 ? atoi(argv[2]) : 20000;
    struct timespec t0, t1;
    if (argc < 2 || !(f = fopen(argv[1], "rb"))) return 2;
    fseek(f, 0, SEEK_END); n = ftell(f); fseek(f, 0, SEEK_SET);
    b = malloc((size_t)n);
    if (fread(b, 1, (size_t)n, f) != (size_t)n) return 2;
    fclose(f);
    if (epw_model_parse(b, (size_t)n, &m, msg, sizeof msg) != EPW_OK) { puts(msg); return 3; }
    c = epw_core_new(m, 0.0);
    for (k = 0; k < 500; k++) { u[0] = sin(0.05 * k); epw_core_step(c, u, 0.01, msg, sizeof msg); }
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (k = 0; k < N; k++) {
        u[0] = sin(0.05 * k);
        epw_core_step(c, u, 0.01, msg, sizeof msg);
        epw_core_outputs(c, u, rows, 4, y);
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    printf("%.4f %lu\n", ((t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec)) / N / 1e3,
           (unsigned long)epw_model_n_states(m));
    return 0;
}
"""


def core_alone(native: Path, tmp: Path, runs: int = 9) -> tuple[tuple[float, float], int]:
    """µs per step + 4 outputs of the core in a C loop, compiled from the FMU's
    sources with its flags, as (median, min) of ``runs`` processes, and the
    number of states.  The minimum is the steadier figure on a shared VM:
    the same binary measured 4.4 or 7 µs from one process to the next
    (issue 23), and noise only adds."""
    import statistics
    import zipfile as zf
    sys.path.insert(0, str(ROOT))
    from fmpy import read_model_description

    import native_fmu
    d = tmp / "core_alone"
    with zf.ZipFile(native) as z:
        z.extractall(d)
    md = read_model_description(str(native))
    outs = [v.name for v in md.modelVariables if v.causality == "output"]
    rows = ", ".join(str(outs.index(n)) for n in OUTPUTS_4)
    (d / "loop.c").write_text(CORE_LOOP_C.replace("ROWS", rows))
    exe = d / "loop"
    flags = [f for f in native_fmu.CFLAGS if f != "-Werror"]
    r = subprocess.run([native_fmu.c_compiler(), *flags, f"-I{d / 'sources'}", str(d / "loop.c"),
                        str(d / "sources" / "epw_core.c"), "-o", str(exe), "-lm"],
                       capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(r.stderr)
    out = [subprocess.run([str(exe), str(d / "resources" / "model.bin")], capture_output=True,
                          text=True, check=True).stdout.split() for _ in range(runs)]
    us = [float(o[0]) for o in out]
    return (statistics.median(us), min(us)), int(out[0][1])


OUTPUTS_4 = ("outer.pylon_root.M_x", "outer.wing_section.M_x", "outer.cm.a_y", "wing_root.M_x")


def build_trivial_c(tmp: Path) -> Path:
    """The trivial C FMU, compiled with the native FMU's compiler command."""
    sys.path.insert(0, str(ROOT))
    import native_fmu
    src = tmp / "trivial" / "sources"
    src.mkdir(parents=True)
    inc = native_fmu.fmi_include_dir()
    for h in native_fmu.FMI_HEADERS:
        (src / h).write_bytes((inc / h).read_bytes())
    (src / native_fmu.GLIBC_COMPAT).write_text(native_fmu._GLIBC_COMPAT_TEXT)
    (src / "trivial.c").write_text(TRIVIAL_C)
    so = tmp / "trivial" / "EpwTrivialC.so"
    cmd = native_fmu.compile_command("linux64", src, so)
    # the same command with the trivial source in place of the native FMU's
    cmd = [a for a in cmd if not a.endswith(native_fmu.C_SOURCES)]
    cmd.insert(cmd.index("-o"), str(src / "trivial.c"))
    cmd = [a for a in cmd if a != "-Werror"] + ["-Wno-unused-parameter"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"compiling the trivial C FMU failed:\n{r.stderr}")
    outs = "\n".join(f'    <ScalarVariable name="y{i}" valueReference="{i + 1}" '
                     f'causality="output"><Real/></ScalarVariable>' for i in range(4))
    unk = "\n".join(f'      <Unknown index="{i + 2}"/>' for i in range(4))
    fmu = tmp / "EpwTrivialC.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", TRIVIAL_MD.format(outputs=outs, unknowns=unk))
        z.write(so, "binaries/linux64/EpwTrivialC.so")
        z.write(src / "trivial.c", "sources/trivial.c")
    return fmu


def timed_export(dest: Path, runs: int = 3) -> tuple[Path, list[float]]:
    """Export the example with the users' command; wall times [s] of each run,
    the first compiling the binaries (--no-cache), the others taking them from
    build/native-binaries/."""
    times = []
    for k in range(runs):
        t0 = time.perf_counter()
        r = subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--native", "--dest",
                            str(dest)] + (["--no-cache"] if k == 0 else []), cwd=ROOT,
                           capture_output=True, text=True)
        times.append(time.perf_counter() - t0)
        if r.returncode != 0:
            raise RuntimeError(r.stderr)
    return dest / "EnginePylonWingNative.fmu", times


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=2000, help="steps per round")
    ap.add_argument("--rounds", type=int, default=9, help="interleaved rounds")
    ap.add_argument("--native", default=None, help="native FMU (default: export one now)")
    ap.add_argument("--python", default=None, help="Python FMU (default: build one now)")
    args = ap.parse_args(argv)
    from fmpy import read_model_description

    from benchmarks.bench_fmu import Loop, machine, per_step_both, print_table
    load = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="epw_bench_native_") as tmp:
        tmp = Path(tmp)
        export_times = None
        if args.native:
            native = Path(args.native)
        else:
            native, export_times = timed_export(tmp / "native")
        if args.python:
            py = Path(args.python)
        else:
            r = subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--dest",
                                str(tmp / "py")], cwd=ROOT, capture_output=True, text=True)
            if r.returncode != 0:
                raise RuntimeError(r.stderr)
            py = tmp / "py" / "EnginePylonWing.fmu"
        trivial = build_trivial_c(tmp)
        d4 = float(next(v.start for v in read_model_description(str(native)).modelVariables
                        if v.name == "outer.d_d4"))
        print(f"EnginePylonWing native FMU benchmark: {native}")
        print(f"  {machine()}; python {sys.version.split()[0]}, load average "
              f"{os.getloadavg()[0]:.2f}; medians of {args.rounds} interleaved rounds of "
              f"{args.steps} steps (h = 0.01 s), each an fmpy FMU2Slave loop of setReal (1 input) "
              "+ doStep + getReal (4 outputs)")
        triv_name = "trivial C FMU (same I/O, same build)"
        loops = {
            "native FMU": Loop(native, "gust.w_y", OUTPUTS_4, "n4"),
            triv_name: Loop(trivial, "u", [f"y{i}" for i in range(4)], "t4"),
            "Python FMU": Loop(py, "gust.w_y", OUTPUTS_4, "p4"),
            "native FMU, mount input every step": Loop(native, "gust.w_y", OUTPUTS_4, "nm",
                                                       mount=("outer.d_d4", d4, 0.05, 1.3)),
        }
        res = per_step_both(loops, args.steps, args.rounds)
        for lp in loops.values():
            lp.close()
        core_us, n_states = core_alone(native, tmp)
    L = res["loops"]
    print("\n  per step, µs (wall clock and processor time; processor time is what a quiet host "
          "sees when the load average exceeds the cores):")
    print_table(res, {"native FMU": triv_name, "Python FMU": triv_name,
                      "native FMU, mount input every step": "native FMU"})
    for clock, name in (("cpu", "processor time"), ("wall", "wall clock")):
        triv, nat = L[triv_name][clock][0], L["native FMU"][clock][0]
        mnt = L["native FMU, mount input every step"][clock][0]
        print(f"  {name}: native step / trivial C FMU step {nat / triv:.2f} x (target <= 1.5: "
              f"{'met' if nat / triv <= 1.5 else 'NOT met'}); the model's share {nat - triv:.2f} µs "
              f"of {nat:.2f}; mount input new every step / plain step {mnt / nat:.2f} x (target "
              f"<= 2); Python FMU / native {L['Python FMU'][clock][0] / nat:.2f} x")
    print(f"  the native core alone ({n_states} states; step + 4 outputs in a C loop, no host): "
          f"{core_us[0]:.2f} µs per step, median of 9 processes (min {core_us[1]:.2f}; wall "
          f"clock; load average {os.getloadavg()[0]:.2f}); the "
          f"fmpy loop around the trivial C FMU: {L[triv_name]['wall'][0]:.2f} µs wall, "
          f"{L[triv_name]['cpu'][0]:.2f} µs processor time")
    if export_times:
        cold, warm = export_times[0], min(export_times[1:])
        print(f"  export of the example (python build_fmu.py --native, wall time of the "
              f"command): {cold:.2f} s compiling the binaries (--no-cache), {warm:.2f} s with "
              f"them from build/native-binaries/; target < 10 s: "
              f"{'met' if cold < 10 else 'NOT met'} cold, {'met' if warm < 10 else 'NOT met'} "
              f"warm; load average before/after {load[0]:.2f} / {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
