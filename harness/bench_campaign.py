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
* the gust cases once more on the cluster, ``--batch`` cases per task;
* Dask's own cost per task: trivial tasks through the same path.

Wall-clock rates depend on what else the machine runs (the load average is
printed with them), so CPU time is measured too: of this process in the
serial run; of the worker processes, and of this process (the driver, which
also hosts the local scheduler and writes the results), in the cluster run.
The projection for ``--project`` cases with the default campaign's mix of
gust and turbulence cases on N dedicated worker cores uses the CPU times:

    T(N) = t_start + n · max(c_worker / N, c_driver)

c_worker the worker CPU seconds per case of the mix (model work, model
building included as it happened on these sets, plus the worker's share of
Dask), c_driver the driver's CPU seconds per case (one scheduler and one
driver serve every worker: the ceiling of a single driver), for one case
per task and for the gust cases in batches.  A projection: other machines
and networks differ.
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


def _cpu(client) -> float:
    """Sum of the worker processes' CPU seconds."""
    return float(sum(client.run(time.process_time).values()))


def bench(n_gust: int = 80, n_turbulence: int = 12, workers: int = 2,
          n_project: int = 10_000, project_workers=(1, 2, 8, 32, 128),
          batch: int = 8) -> dict:
    """Measure and project (see the module notes).

    Returns
    -------
    dict
        ``serial``/``cluster`` wall rates [cases/s] per type, ``serial_cpu``
        [CPU s per case], ``cluster_worker_cpu``, ``cluster_driver_cpu`` [CPU s
        per case], ``cluster_start_s``, ``task_overhead_s``, ``projection``
        [(N, seconds)], ``load_average``.
    """
    from distributed import Client, LocalCluster

    camp = load_campaign()
    cases = expand_cases(camp)
    sets = {"gust": [c for c in cases if c.type == "gust"][:n_gust],
            "turbulence": [c for c in cases if c.type == "turbulence"][:n_turbulence]}
    mix = sum(c.type == "gust" for c in cases) / len(cases)
    tmp = Path(tempfile.mkdtemp(prefix="epw_bench_campaign_"))
    load0 = os.getloadavg()
    res: dict = {"n_gust": len(sets["gust"]), "n_turbulence": len(sets["turbulence"]),
                 "workers": workers, "gust_share_of_default_campaign": mix,
                 "serial": {}, "serial_cpu": {}, "cluster": {}, "cluster_worker_cpu": {},
                 "cluster_driver_cpu": {}}

    def run(name, todo, **kw):
        d = tmp / name
        (d / "cases").mkdir(parents=True)
        r = execute_cases(todo, d, None, progress=False, **kw)
        assert len(r["written"]) == len(todo), r["failed"]
        return r["elapsed_s"]

    try:
        os.environ.update(THREAD_ENV)
        for k, todo in sets.items():
            clear_caches()
            c0 = time.process_time()
            wall = run(f"s_{k}", todo, serial=True)
            res["serial"][k] = len(todo) / wall
            res["serial_cpu"][k] = (time.process_time() - c0) / len(todo)
        t0 = time.perf_counter()
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR,
                               env=THREAD_ENV)
        client = Client(cluster)
        client.wait_for_workers(workers)
        client.run(lambda: __import__("harness.campaign_cases"))   # imports, as a first task does
        res["cluster_start_s"] = time.perf_counter() - t0
        try:
            for k, todo in sets.items():
                client.run(clear_caches)
                w0, d0 = _cpu(client), time.process_time()
                wall = run(f"c_{k}", todo, client=client)
                res["cluster"][k] = len(todo) / wall
                res["cluster_worker_cpu"][k] = (_cpu(client) - w0) / len(todo)
                res["cluster_driver_cpu"][k] = (time.process_time() - d0) / len(todo)
            # the gust cases again, ``batch`` cases per task
            client.run(clear_caches)
            w0, d0 = _cpu(client), time.process_time()
            wall = run("c_gust_batch", sets["gust"], client=client, batch=batch)
            res["batch"] = batch
            res["cluster_batched_gust"] = len(sets["gust"]) / wall
            res["cluster_batched_gust_cpu"] = {
                "worker": (_cpu(client) - w0) / len(sets["gust"]),
                "driver": (time.process_time() - d0) / len(sets["gust"])}
            res["task_overhead_s"] = _task_overhead(client)
        finally:
            client.close()
            cluster.close()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    res["efficiency"] = {k: res["cluster"][k] / (workers * res["serial"][k]) for k in sets}

    def of_mix(d):
        return mix * d["gust"] + (1.0 - mix) * d["turbulence"]
    c_w, c_d = of_mix(res["cluster_worker_cpu"]), of_mix(res["cluster_driver_cpu"])
    res["mix_cpu_per_case"] = {"serial": of_mix(res["serial_cpu"]), "worker": c_w,
                               "driver": c_d}
    bg = res["cluster_batched_gust_cpu"]
    c_wb = mix * bg["worker"] + (1.0 - mix) * res["cluster_worker_cpu"]["turbulence"]
    c_db = mix * bg["driver"] + (1.0 - mix) * res["cluster_driver_cpu"]["turbulence"]
    res["mix_cpu_per_case_batched"] = {"worker": c_wb, "driver": c_db}
    res["n_project"] = n_project
    res["projection"] = [(N, res["cluster_start_s"] + n_project * max(c_w / N, c_d),
                          res["cluster_start_s"] + n_project * max(c_wb / N, c_db))
                         for N in project_workers]
    res["serial_projection_s"] = n_project * of_mix(res["serial_cpu"])
    res["load_average"] = [load0, os.getloadavg()]
    res["cpus"] = os.cpu_count()
    return res


def _print(res: dict) -> None:
    print(f"cases from the built-in default campaign: {res['n_gust']} gust, "
          f"{res['n_turbulence']} turbulence; local cluster of {res['workers']} workers "
          f"(1 thread each) on {res['cpus']} cores; load average before/after "
          f"{res['load_average'][0][0]:.2f} / {res['load_average'][1][0]:.2f}")
    print(f"{'':12s}{'serial':>10s}{'cluster':>10s}{'efficiency':>12s}{'serial':>10s}"
          f"{'workers':>10s}{'driver':>10s}")
    print(f"{'':12s}{'[case/s]':>10s}{'[case/s]':>10s}{'[1]':>12s}"
          f"{'[CPU ms/case]':>30s}")
    for k in ("gust", "turbulence"):
        print(f"{k:12s}{res['serial'][k]:10.1f}{res['cluster'][k]:10.1f}"
              f"{res['efficiency'][k]:12.2f}{1e3 * res['serial_cpu'][k]:10.1f}"
              f"{1e3 * res['cluster_worker_cpu'][k]:10.1f}{1e3 * res['cluster_driver_cpu'][k]:10.1f}")
    b = res["cluster_batched_gust_cpu"]
    print(f"{'gust, ' + str(res['batch']) + '/task':12s}{'':10s}{res['cluster_batched_gust']:10.1f}"
          f"{res['cluster_batched_gust'] / (res['workers'] * res['serial']['gust']):12.2f}"
          f"{'':10s}{1e3 * b['worker']:10.1f}{1e3 * b['driver']:10.1f}")
    print(f"cluster start-up {res['cluster_start_s']:.1f} s; Dask round trip of a trivial "
          f"task {1e3 * res['task_overhead_s']:.2f} ms (wall)")
    m = res["mix_cpu_per_case"]
    print(f"projected wall time of {res['n_project']} cases of the default mix "
          f"({100 * res['gust_share_of_default_campaign']:.0f} % gust, the rest turbulence; CPU "
          f"per case: serial {1e3 * m['serial']:.1f} ms, worker {1e3 * m['worker']:.1f} ms, "
          f"driver {1e3 * m['driver']:.1f} ms) on dedicated cores:")
    mb = res["mix_cpu_per_case_batched"]
    print(f"  (gust cases {res['batch']} per task: worker {1e3 * mb['worker']:.1f} ms, driver "
          f"{1e3 * mb['driver']:.1f} ms per case of the mix)")
    print(f"  serial (this process): {res['serial_projection_s']:8.0f} s")
    print(f"  {'':22s}{'1 case/task':>14s}{str(res['batch']) + ' gust cases/task':>22s}")
    for N, T, Tb in res["projection"]:
        print(f"  {N:4d} workers:         {T:8.0f} s ({T / 60:4.1f} min)"
              f"{Tb:10.0f} s ({Tb / 60:4.1f} min)")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m harness.bench_campaign",
                                description="campaign throughput: serial vs local Dask cluster")
    p.add_argument("--gust", type=int, default=80, help="gust cases measured")
    p.add_argument("--turbulence", type=int, default=12, help="turbulence cases measured")
    p.add_argument("--workers", type=int, default=2, help="local cluster workers")
    p.add_argument("--project", type=int, default=10_000, help="cases of the projection")
    p.add_argument("--batch", type=int, default=8, help="cases per task of the batched run")
    p.add_argument("--json", default="", help="also write the numbers to this JSON file")
    a = p.parse_args(argv)
    res = bench(a.gust, a.turbulence, a.workers, a.project, batch=a.batch)
    _print(res)
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
