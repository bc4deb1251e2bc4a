"""Campaign throughput: cases per second, serial against a local Dask cluster,
and the projected wall time of a large campaign.

``python -m harness.bench_campaign [--gust N] [--turbulence N] [--workers N] [--json FILE]``

Cases are taken from the built-in default campaign (the first ``--gust``
gust cases and the first ``--turbulence`` turbulence cases, in campaign
order), run through :func:`harness.campaign.execute_cases` exactly as a
campaign runs them (results written to a scratch folder), each measurement
from cold model caches:

* serial: in this process, one case after the other;
* cluster: a ``LocalCluster`` of ``--workers`` single-threaded processes
  (its start-up timed apart), the same cases;
* Dask's own cost per task: trivial tasks through the same path, which
  bounds the rate any cluster reaches with one scheduler.

Projection for a campaign of ``--project`` cases with the default campaign's
mix of gust and turbulence cases on N workers::

    T(N) = t_start + max(n / (N η r_mix), n t_task)

with r_mix the serial rate of the mix (per worker), η the parallel
efficiency measured here (cluster rate / (workers × serial rate)) and t_task
the scheduler's cost per task.  A projection: other machines, other
networks, other clusters differ; η is that of this machine's workers, which
share two cores with the driver and the scheduler.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

from .campaign import THREAD_ENV, execute_cases
from .campaign_cases import clear_caches
from .campaign_spec import expand_cases, load_campaign

__all__ = ["bench", "main"]


def _noop(x):
    return {"id": x}


def _task_overhead(client, n: int = 400) -> float:
    """Seconds per trivial task through a sliding window like the campaign's."""
    from distributed import as_completed

    t0 = time.perf_counter()
    window = 4 * max(1, sum(client.nthreads().values()))
    it = iter(range(n))
    ac = as_completed()
    for _ in range(window):
        ac.add(client.submit(_noop, next(it), pure=False))
    for f in ac:
        f.result()
        f.release()
        k = next(it, None)
        if k is not None:
            ac.add(client.submit(_noop, k, pure=False))
    return (time.perf_counter() - t0) / n


def bench(n_gust: int = 80, n_turbulence: int = 12, workers: int = 2,
          n_project: int = 10_000, project_workers=(1, 2, 8, 32, 128)) -> dict:
    """Measure and project (see the module notes).

    Returns
    -------
    dict
        ``serial``/``cluster`` rates [cases/s] per type, ``cluster_start_s``,
        ``task_overhead_s``, ``efficiency``, ``mix`` (gust share of the
        default campaign), ``projection`` [(N, seconds)], ``load_average``.
    """
    import numpy as np
    from distributed import Client, LocalCluster

    camp = load_campaign()
    cases = expand_cases(camp)
    gust = [c for c in cases if c.type == "gust"][:n_gust]
    turb = [c for c in cases if c.type == "turbulence"][:n_turbulence]
    mix = sum(c.type == "gust" for c in cases) / len(cases)
    tmp = Path(tempfile.mkdtemp(prefix="epw_bench_campaign_"))
    load0 = os.getloadavg()
    res: dict = {"n_gust": len(gust), "n_turbulence": len(turb), "workers": workers,
                 "gust_share_of_default_campaign": mix}
    try:
        def run(name, todo, **kw):
            d = tmp / name
            (d / "cases").mkdir(parents=True)
            r = execute_cases(todo, d, None, progress=False, **kw)
            assert len(r["written"]) == len(todo), r["failed"]
            return len(todo) / r["elapsed_s"]

        os.environ.update(THREAD_ENV)
        clear_caches()
        res["serial"] = {"gust": run("s_gust", gust, serial=True)}
        clear_caches()
        res["serial"]["turbulence"] = run("s_turb", turb, serial=True)
        t0 = time.perf_counter()
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR,
                               env=THREAD_ENV)
        client = Client(cluster)
        client.wait_for_workers(workers)
        client.run(lambda: __import__("harness.campaign_cases"))   # imports, as a campaign's first task
        res["cluster_start_s"] = time.perf_counter() - t0
        try:
            res["cluster"] = {"gust": run("c_gust", gust, client=client)}
            client.run(clear_caches)
            res["cluster"]["turbulence"] = run("c_turb", turb, client=client)
            res["task_overhead_s"] = _task_overhead(client)
        finally:
            client.close()
            cluster.close()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    eff = {k: res["cluster"][k] / (workers * res["serial"][k]) for k in ("gust", "turbulence")}
    res["efficiency"] = eff
    # per-worker time of one case of the default mix, and the efficiency of that mix
    t_mix = mix / res["serial"]["gust"] + (1.0 - mix) / res["serial"]["turbulence"]
    t_mix_cl = mix / (eff["gust"] * res["serial"]["gust"]) + \
        (1.0 - mix) / (eff["turbulence"] * res["serial"]["turbulence"])
    res["serial_mix_s_per_case"] = t_mix
    res["efficiency_mix"] = t_mix / t_mix_cl
    proj = []
    for N in project_workers:
        compute = n_project * t_mix / (N * res["efficiency_mix"])
        sched = n_project * res["task_overhead_s"]
        proj.append((N, res["cluster_start_s"] + max(compute, sched)))
    res["n_project"] = n_project
    res["projection"] = proj
    res["serial_projection_s"] = n_project * t_mix
    res["load_average"] = [load0, os.getloadavg()]
    res["cpus"] = os.cpu_count()
    return res


def _print(res: dict) -> None:
    print(f"cases from the built-in default campaign: {res['n_gust']} gust, "
          f"{res['n_turbulence']} turbulence; local cluster of {res['workers']} workers "
          f"(1 thread each) on {res['cpus']} cores")
    print(f"load average before/after: {res['load_average'][0][0]:.2f} / "
          f"{res['load_average'][1][0]:.2f}")
    print(f"{'':14s}{'serial [cases/s]':>18s}{'cluster [cases/s]':>19s}{'efficiency':>12s}")
    for k in ("gust", "turbulence"):
        print(f"{k:14s}{res['serial'][k]:18.1f}{res['cluster'][k]:19.1f}"
              f"{res['efficiency'][k]:12.2f}")
    print(f"cluster start-up {res['cluster_start_s']:.1f} s; Dask cost per task "
          f"{1e3 * res['task_overhead_s']:.2f} ms (ceiling {1 / res['task_overhead_s']:.0f} "
          "cases/s for one scheduler)")
    print(f"projected wall time of {res['n_project']} cases (default mix: "
          f"{100 * res['gust_share_of_default_campaign']:.0f} % gust, the rest turbulence; "
          f"{res['serial_mix_s_per_case'] * 1e3:.1f} ms per case serial, mix efficiency "
          f"{res['efficiency_mix']:.2f}):")
    print(f"  serial (this process): {res['serial_projection_s']:.0f} s")
    for N, T in res["projection"]:
        print(f"  {N:4d} workers: {T:8.0f} s  ({T / 60:.1f} min)")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m harness.bench_campaign",
                                description="campaign throughput: serial vs local Dask cluster")
    p.add_argument("--gust", type=int, default=80, help="gust cases measured")
    p.add_argument("--turbulence", type=int, default=12, help="turbulence cases measured")
    p.add_argument("--workers", type=int, default=2, help="local cluster workers")
    p.add_argument("--project", type=int, default=10_000, help="cases of the projection")
    p.add_argument("--json", default="", help="also write the numbers to this JSON file")
    a = p.parse_args(argv)
    res = bench(a.gust, a.turbulence, a.workers, a.project)
    _print(res)
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
