"""Campaign throughput: cases per second, serial against a local Dask cluster,
and the projected wall time of a large campaign.

``python -m benchmarks.bench_campaign [--gust N] [--turbulence N] [--workers N] [--batch B]
[--project N] [--json FILE]``

Cases are taken from the built-in default campaign (the first ``--gust``
gust cases and the first ``--turbulence`` turbulence cases, in campaign
order) and run through :func:`harness.campaign.execute_cases` exactly as a
campaign runs them (results written to a scratch folder):

* serial, in this process: the gust cases from cold model caches, then the
  same again with the models built (warm), then the turbulence cases (cold);
* on a ``LocalCluster`` of ``--workers`` single-threaded processes (its
  start-up timed apart): the same three runs, and the gust cases once more
  with ``--batch`` cases per task;
* Dask's round trip of a trivial task through the same path.

Wall-clock rates depend on what else the machine runs (the load average is
printed with them), so CPU time is measured too: of this process in the
serial runs; of the worker processes, and of this process (the driver, which
also hosts the local scheduler and writes the results), on the cluster.

Projection for ``--project`` cases with the default campaign's mix of gust
and turbulence cases (and its 24 gust cases per model: flight point, fuel,
mount) on N dedicated worker cores, from the CPU times::

    T(N) = t_start + max(n c_w / N + G t_model min(N, k) / N,  n c_d)

c_w the worker CPU per case of the mix (gust warm, turbulence cold, Dask's
share included), G = n_gust / 24 the models, t_model the CPU to build one
(cold minus warm serial gust runs, per model), k the tasks of one model
(24 / batch): the sliding window spreads a model's tasks over up to k
workers, each of which builds it; c_d the driver's CPU per case (one driver
and scheduler serve every worker).  Serial: n c_serial + G t_model.  A
projection: other machines and networks differ.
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

from harness.campaign import THREAD_ENV, execute_cases
from harness.campaign.cases import clear_caches
from harness.campaign.spec import expand_cases, load_campaign

__all__ = ["bench", "main"]


def _noop(x):
    return {"id": x}


def _task_overhead(client, n: int = 400) -> float:
    """Wall seconds per trivial task through a sliding window like the campaign's."""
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


GUST_PER_MODEL = 24   # the default campaign: 12 gradients x 2 directions per model


def bench(n_gust: int = 80, n_turbulence: int = 12, workers: int = 2,
          n_project: int = 10_000, project_workers=(1, 2, 8, 32, 128),
          batch: int = 8) -> dict:
    """Measure and project (see the module notes).

    Returns
    -------
    dict
        Wall rates [cases/s] (``serial``, ``cluster``, ``cluster_batched_gust``),
        CPU per case [s] (``cpu``), ``t_model_s``, ``cluster_start_s``,
        ``task_roundtrip_s``, ``projection`` [(N, T one case per task, T batched)],
        ``serial_projection_s``, ``load_average``.
    """
    from distributed import Client, LocalCluster

    camp = load_campaign()
    cases = expand_cases(camp)
    gust = [c for c in cases if c.type == "gust"][:n_gust]
    turb = [c for c in cases if c.type == "turbulence"][:n_turbulence]
    n_models = len({(c.definition["flight_point"], c.definition["fuel_fraction"], c.mount)
                    for c in gust})
    mix = sum(c.type == "gust" for c in cases) / len(cases)
    tmp = Path(tempfile.mkdtemp(prefix="epw_bench_campaign_"))
    load0 = os.getloadavg()
    res: dict = {"n_gust": len(gust), "n_turbulence": len(turb), "workers": workers,
                 "batch": batch, "gust_share_of_default_campaign": mix,
                 "models_in_gust_set": n_models, "serial": {}, "cluster": {}, "cpu": {}}
    runs = [0]

    def run(todo, **kw):
        runs[0] += 1
        d = tmp / f"run{runs[0]}"
        (d / "cases").mkdir(parents=True)
        r = execute_cases(todo, d, None, progress=False, **kw)
        assert len(r["written"]) == len(todo), r["failed"]
        return r["elapsed_s"]

    def serial(name, todo, cold):
        if cold:
            clear_caches()
        c0 = time.process_time()
        wall = run(todo, serial=True)
        res["serial"][name] = len(todo) / wall
        res["cpu"][f"serial_{name}"] = (time.process_time() - c0) / len(todo)

    def on_cluster(client, name, todo, cold, **kw):
        if cold:
            client.run(clear_caches)
        w0, d0 = _cpu(client), time.process_time()
        wall = run(todo, client=client, **kw)
        res["cluster"][name] = len(todo) / wall
        res["cpu"][f"worker_{name}"] = (_cpu(client) - w0) / len(todo)
        res["cpu"][f"driver_{name}"] = (time.process_time() - d0) / len(todo)

    try:
        os.environ.update(THREAD_ENV)
        serial("gust_cold", gust, True)
        serial("gust_warm", gust, False)
        serial("turbulence", turb, True)
        t0 = time.perf_counter()
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR,
                               env=THREAD_ENV)
        client = Client(cluster)
        client.wait_for_workers(workers)
        client.run(lambda: __import__("harness.campaign.cases"))   # imports, as a first task does
        res["cluster_start_s"] = time.perf_counter() - t0
        try:
            on_cluster(client, "gust_cold", gust, True)
            on_cluster(client, "gust_warm", gust, False)
            on_cluster(client, "turbulence", turb, True)
            on_cluster(client, "gust_warm_batched", gust, False, batch=batch)
            res["task_roundtrip_s"] = _task_overhead(client)
        finally:
            client.close()
            cluster.close()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    cpu = res["cpu"]
    res["t_model_s"] = max(0.0, (cpu["serial_gust_cold"] - cpu["serial_gust_warm"])
                           * len(gust) / n_models)
    res["efficiency"] = {k: res["cluster"][k] / (workers * res["serial"][k])
                         for k in ("gust_cold", "gust_warm", "turbulence")}
    n = n_project
    G = n * mix / GUST_PER_MODEL
    c_s = mix * cpu["serial_gust_warm"] + (1.0 - mix) * cpu["serial_turbulence"]
    res["serial_projection_s"] = n * c_s + G * res["t_model_s"]
    proj = []
    for N in project_workers:
        Ts = []
        for tag, k in (("gust_warm", GUST_PER_MODEL), ("gust_warm_batched",
                                                        max(1, GUST_PER_MODEL // batch))):
            c_w = mix * cpu[f"worker_{tag}"] + (1.0 - mix) * cpu["worker_turbulence"]
            c_d = mix * cpu[f"driver_{tag}"] + (1.0 - mix) * cpu["driver_turbulence"]
            Ts.append(res["cluster_start_s"] + max(n * c_w / N + G * res["t_model_s"]
                                                   * min(N, k) / N, n * c_d))
        proj.append((N, *Ts))
    res["n_project"] = n
    res["models_projected"] = G
    res["projection"] = proj
    res["load_average"] = [load0, os.getloadavg()]
    res["cpus"] = os.cpu_count()
    return res


def _print(res: dict) -> None:
    c = res["cpu"]
    print(f"cases from the built-in default campaign: {res['n_gust']} gust "
          f"({res['models_in_gust_set']} models), {res['n_turbulence']} turbulence; local "
          f"cluster of {res['workers']} workers (1 thread each) on {res['cpus']} cores; load "
          f"average before/after {res['load_average'][0][0]:.2f} / "
          f"{res['load_average'][1][0]:.2f}")
    print(f"{'':26s}{'serial':>9s}{'cluster':>9s}{'effic.':>8s}{'serial':>9s}{'workers':>9s}"
          f"{'driver':>8s}")
    print(f"{'':26s}{'[case/s]':>9s}{'[case/s]':>9s}{'[1]':>8s}{'[CPU ms per case]':>26s}")
    rows = [("gust, cold models", "gust_cold", "gust_cold"),
            ("gust, models built", "gust_warm", "gust_warm"),
            ("turbulence, cold models", "turbulence", "turbulence"),
            (f"gust, built, {res['batch']} per task", None, "gust_warm_batched")]
    for label, ks, kc in rows:
        sr = f"{res['serial'][ks]:9.1f}" if ks else f"{'':9s}"
        sc = f"{1e3 * c['serial_' + ks]:9.1f}" if ks else f"{'':9s}"
        eff = res["cluster"][kc] / (res["workers"] * res["serial"][ks or "gust_warm"])
        print(f"{label:26s}{sr}{res['cluster'][kc]:9.1f}{eff:8.2f}{sc}"
              f"{1e3 * c['worker_' + kc]:9.1f}{1e3 * c['driver_' + kc]:8.1f}")
    print(f"building one model (flight point, fuel, mount): {res['t_model_s']:.2f} CPU s; "
          f"cluster start-up {res['cluster_start_s']:.1f} s; round trip of a trivial task "
          f"{1e3 * res['task_roundtrip_s']:.1f} ms")
    print(f"projected wall time of {res['n_project']} cases of the default mix "
          f"({100 * res['gust_share_of_default_campaign']:.0f} % gust, "
          f"{res['models_projected']:.0f} models) on dedicated cores:")
    print(f"  serial (one process): {res['serial_projection_s']:7.0f} s "
          f"({res['serial_projection_s'] / 60:.1f} min)")
    print(f"  {'':20s}{'1 case per task':>18s}{str(res['batch']) + ' gust cases per task':>26s}")
    for N, T, Tb in res["projection"]:
        print(f"  {N:4d} workers:       {T:8.0f} s ({T / 60:5.1f} min)"
              f"{Tb:12.0f} s ({Tb / 60:5.1f} min)")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.bench_campaign",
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
