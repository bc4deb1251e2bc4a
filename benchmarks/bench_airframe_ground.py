"""A large airframe from modal data in flight and on its gear: build time and
memory (prints figures; not a test).

    python -m benchmarks.bench_airframe_ground [--grids N] [--rounds R]

The example's airframe as modal data (``beam_modal_data``, its 30 elastic
modes) with N massless grids added, each riding rigidly on one of the
example's grids (its shapes the rigid transport of that grid's motion), and
the example's ``[airframe]`` table with its gear grids.  Each round builds the
state-space model in flight (150 m/s) and on the ground (10 m/s, the
component-mode synthesis of ``structure.airframe.ground_forms``) in fresh
processes, interleaved: wall seconds of the model build and the process's
peak resident memory, the minimum over the rounds, with the load average.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_CHILD = r"""
import resource, sys, time
from epw_mmae import load_aircraft
from epw_mmae.statespace import build_model
ac = load_aircraft(sys.argv[1])
t0 = time.perf_counter()
build_model(ac, sys.argv[2], V=10.0 if sys.argv[2] == "ground" else 150.0)
print(time.perf_counter() - t0, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
"""


def write_large(folder: Path, n_extra: int) -> Path:
    """The example as modal data with ``n_extra`` massless grids; its aircraft file."""
    import numpy as np
    from epw_mmae import example_aircraft
    from epw_mmae.aircraft import example_path
    from epw_mmae.modal_data import write_modal_data
    from epw_mmae.structure.beam_modal import airframe_table, beam_modal_data, table_toml
    from epw_mmae.structure.fe import rigid_transport

    ac = example_aircraft()
    d = beam_modal_data(ac)
    g = len(d["grid_id"])
    host = np.arange(n_extra) % g
    off = np.random.default_rng(0).uniform(-0.3, 0.3, (n_extra, 3))
    off[:, 2] = np.abs(off[:, 2]) + 0.01            # off the plane of symmetry
    xyz = d["xyz"][host] + off
    phi = np.empty((n_extra, 6, d["phi"].shape[2]))
    for i in range(n_extra):
        phi[i] = rigid_transport(d["xyz"][host[i]], xyz[i]) @ d["phi"][host[i]]
    n = g + n_extra
    d = dict(d, grid_id=np.arange(1, n + 1, dtype=np.int64), xyz=np.vstack([d["xyz"], xyz]),
             cd_frame=np.tile(np.eye(3), (n, 1, 1)), phi=np.concatenate([d["phi"], phi]))
    write_modal_data(folder / "large.npz", d)
    p = folder / "large.toml"
    p.write_text(example_path().read_text(encoding="utf-8") + "\n"
                 + table_toml(airframe_table(ac, "large.npz")), encoding="utf-8")
    return p


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--grids", type=int, default=100_000, help="massless grids added")
    ap.add_argument("--rounds", type=int, default=2, help="interleaved rounds (default 2)")
    args = ap.parse_args(argv)
    print(f"machine: {platform.machine()} {os.cpu_count()} CPUs; Python "
          f"{platform.python_version()}; load average before "
          f"{', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    with tempfile.TemporaryDirectory(prefix="epw_bench_ground_") as tmp:
        p = write_large(Path(tmp), args.grids)
        best = {c: (float("inf"), float("inf")) for c in ("flight", "ground")}
        for _ in range(args.rounds):
            for case in best:
                r = subprocess.run([sys.executable, "-c", _CHILD, str(p), case], cwd=ROOT,
                                   capture_output=True, text=True)
                if r.returncode != 0:
                    raise SystemExit(f"{case} failed:\n{r.stderr[-2000:]}")
                w, rss = (float(x) for x in r.stdout.split())
                best[case] = (min(best[case][0], w), min(best[case][1], rss))
    print(f"{84 + args.grids} grids; {'case':8s} {'build [s]':>10s} {'peak RSS [MB]':>14s}  "
          f"(minimum of {args.rounds} rounds)")
    for case, (w, rss) in best.items():
        print(f"{'':>{len(str(84 + args.grids)) + 7}} {case:8s} {w:10.2f} {rss:14.0f}")
    print(f"load average after {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
