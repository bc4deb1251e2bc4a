"""The FMU builds' time (prints figures; not a test).

    python -m benchmarks.bench_build [--rounds R]

Each round runs the users' commands in fresh processes, interleaved:
``python build_fmu.py`` (the Python FMU), ``python build_fmu.py --native``
(the native FMU, its binaries from ``build/native-binaries/`` when cached)
and ``python build_fmu.py --native --no-cache`` (compiled), each into its own
temporary folder.  Wall and CPU seconds per command, the minimum over the
rounds (the machine's other load slows single rounds), with the load average
and the machine next to them.

Targets (issue 23, item 5): the Python FMU <= 10 s, the native export with
cached binaries <= 5 s, on an idle 2-core machine.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COMMANDS = {
    "python FMU": [],
    "native, cached binaries": ["--native"],
    "native, compiled": ["--native", "--no-cache"],
}


def _run(args: list[str]) -> tuple[float, float]:
    """(wall, CPU of the children) seconds of one build into a new folder."""
    with tempfile.TemporaryDirectory(prefix="epw_bench_build_") as d:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        r = subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), *args, "--dest", d],
                           cwd=ROOT, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != 0:
        raise SystemExit(f"build_fmu.py {' '.join(args)} failed:\n{r.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=3, help="interleaved rounds (default 3)")
    args = ap.parse_args(argv)
    print(f"machine: {platform.machine()} {platform.processor() or ''} {os.cpu_count()} CPUs; "
          f"Python {platform.python_version()}; load average before "
          f"{', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    _run(["--native"])          # the cache of compiled binaries filled once
    best = {k: (float("inf"), float("inf")) for k in COMMANDS}
    for _ in range(args.rounds):
        for k, a in COMMANDS.items():
            w, c = _run(a)
            best[k] = (min(best[k][0], w), min(best[k][1], c))
    print(f"{'build':28s} {'wall [s]':>9s} {'CPU [s]':>9s}  (minimum of {args.rounds} rounds)")
    for k, (w, c) in best.items():
        print(f"{k:28s} {w:9.2f} {c:9.2f}")
    print(f"load average after {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
