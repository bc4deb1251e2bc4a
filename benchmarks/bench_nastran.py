"""Nastran import: a generated 5000-DOF stick model to 50 elastic modes.

``python -m benchmarks.bench_nastran [--grids N] [--modes K]`` (the Nastran
environment: ``pip install -e ".[nastran,test]"``)

The model (written with pyNastran's BDF writer into a scratch folder): a
free-free fuselage of CBARs along x, a swept wing of CBARs, a pylon per
wing station carrying an engine CONM2 (offset centre of mass, inertia
tensor) on an RBE2, lumped masses (CONM2) at every grid, coupled mass off;
834 grids = 5004 DOF by default.  Printed: the seconds to read and assemble,
to solve (6 rigid + K elastic modes), and their sum (issue 21: at most 10 s
on a 2-core machine).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np


def stick_model(n_grids: int):
    from pyNastran.bdf.bdf import BDF

    m = BDF(debug=None)
    m.add_mat1(1, 7.0e10, 2.7e10, None, rho=2700.0)
    m.add_pbar(1, 1, 0.05, 2.0e-3, 4.0e-3, 0.0, 3.0e-3)    # fuselage
    m.add_pbar(2, 1, 0.02, 4.0e-4, 6.0e-3, 0.0, 5.0e-4)    # wing
    n_f = n_grids // 3
    n_w = n_grids - n_f - 2 * (n_grids // 60)
    gid = 0
    for i in range(n_f):
        gid += 1
        m.add_grid(gid, [40.0 * i / (n_f - 1), 0.0, 0.0])
        if i:
            m.add_cbar(gid, 1, [gid - 1, gid], [0.0, 0.0, 1.0], None)
    root = n_f // 2
    wing = []
    for i in range(n_w):
        gid += 1
        eta = (i + 1) / n_w
        m.add_grid(gid, [20.0 + 6.0 * eta, 0.3 * eta, 2.0 + 28.0 * eta])
        m.add_cbar(gid, 2, [root if i == 0 else gid - 1, gid], [0.0, 1.0, 0.0], None)
        m.add_conm2(100000 + gid, gid, 50.0 * (1.0 - 0.5 * eta),
                    X=[0.3, 0.0, 0.0], I=[5.0, 0.0, 2.0, 0.0, 0.0, 6.0])
        wing.append(gid)
    eid = 200000
    n_p = (n_grids - gid) // 2
    for k in range(n_p):
        w = wing[int((k + 0.5) * len(wing) / n_p)]
        x, y, z = m.nodes[w].xyz
        gid += 1
        m.add_grid(gid, [x - 2.0, y - 1.5, z])
        eid += 1
        m.add_cbar(eid, 2, [w, gid], [0.0, 0.0, 1.0], None)
        gid += 1
        m.add_grid(gid, [x - 3.0, y - 1.5, z])
        eid += 1
        m.add_rbe2(eid, gid - 1, "123456", [gid])
        m.add_conm2(100000 + gid, gid, 2000.0, X=[-1.0, 0.0, 0.0],
                    I=[800.0, 10.0, 1500.0, 5.0, 0.0, 1500.0])
    for i in range(1, n_f + 1):
        m.add_conm2(100000 + i, i, 400.0, I=[50.0, 0.0, 50.0, 0.0, 0.0, 50.0])
    m.add_eigrl(1, nd=56)
    return m


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.bench_nastran")
    p.add_argument("--grids", type=int, default=834)
    p.add_argument("--modes", type=int, default=50)
    args = p.parse_args(argv)
    from epw_mmae.nastran.deck import read_deck
    from epw_mmae.nastran.eigen import normal_modes

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "stick.bdf"
        t0 = time.perf_counter()
        stick_model(args.grids).write_bdf(str(path), size=16)
        t1 = time.perf_counter()
        red = read_deck(path)
        t2 = time.perf_counter()
        nm = normal_modes(red, args.modes)
        t3 = time.perf_counter()
    out = {"grids": len(red.grid_ids), "dof_g": 6 * len(red.grid_ids), "dof_f": red.K.shape[0],
           "rigid": nm.n_rigid, "elastic": int(len(nm.f_hz) - nm.n_rigid),
           "f_hz_first_last": [float(nm.f_hz[nm.n_rigid]), float(nm.f_hz[-1])],
           "write_s": round(t1 - t0, 2), "read_assemble_s": round(t2 - t1, 2),
           "solve_s": round(t3 - t2, 2), "import_s": round(t3 - t1, 2)}
    print(json.dumps(out))
    assert np.all(np.diff(nm.f_hz) >= 0)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
