"""Campaign throughput: cases per second, serial against a local Dask cluster,
and the projected wall time of a large campaign.

``python -m benchmarks.bench_campaign [--gust N] [--turbulence N] [--workers N]
[--batch B ...] [--project N] [--json FILE]``

Cases are taken from the built-in default campaign (the first ``--gust``
gust cases and the first ``--turbulence`` turbulence cases, in campaign
order) and run through :func:`harness.campaign.execute_cases` exactly as a
campaign runs them (results written to a scratch folder, each case's record
fed to the envelope in campaign order as :func:`harness.campaign.run_campaign`
does, so the driver's CPU includes the envelope's update):

* serial, in this process: the gust cases from cold model caches, then the
  same again with the models built (warm), then the turbulence cases (cold);
* on a ``LocalCluster`` of ``--workers`` single-threaded processes (its
  start-up timed apart): the same three runs with one case per task, and the
  gust and the turbulence cases once more with each ``--batch`` (default 8
  and 16, the largest ``--batch auto`` takes) cases per task;
* Dask's round trip of a trivial task through the same path.

Wall-clock rates depend on what else the machine runs (the load average is
printed with them), so CPU time is measured too: of this process in the
serial runs; of the worker processes, and of this process (the driver, which
also hosts the local scheduler and the workers' nannies), on the cluster.
The driver burns CPU at a rate r_idle while the cluster idles (heartbeats,
the nannies' memory monitors: measured apart, CPU s per s); its CPU per
case is given as measured and net of that rate over the run's wall time
(c_d = (CPU − r_idle × wall) / n), which a loaded machine's long wall
times would otherwise inflate.

Projection for ``--project`` cases with the default campaign's mix of gust
and turbulence cases (and its 24 gust cases per model: flight point, fuel,
mount) on N dedicated worker cores, from the CPU times::

    T(N) = t_start + max(n c_w / N + G t_model min(N, k) / N,  n c_d / (1 - r_idle))

c_w the worker CPU per case of the mix (gust warm, turbulence cold, Dask's
share included), G = n_gust / 24 the models, t_model the CPU to build one
(cold minus warm serial gust runs, per model), k the tasks of one model
(24 / batch): the sliding window spreads a model's tasks over up to k
workers, each of which builds it; c_d the driver's net CPU per case (one
driver and scheduler serve every worker; r_idle as measured with the local
cluster's nannies in the driver, which a cluster of separate machines does
not have).  Serial: n c_serial + G t_model.  A projection: other machines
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


def _idle_rate(client, seconds: float = 3.0) -> float:
    """The driver's CPU seconds per second while the cluster idles."""
    time.sleep(0.5)
    c0, t0 = time.process_time(), time.perf_counter()
    time.sleep(seconds)
    return (time.process_time() - c0) / (time.perf_counter() - t0)


def bench(n_gust: int = 80, n_turbulence: int = 12, workers: int = 2,
          n_project: int = 10_000, project_workers=(1, 2, 8, 32, 128),
          batches=(8, 16)) -> dict:
    """Measure and project (see the module notes).

    Returns
    -------
    dict
        Wall rates [cases/s] (``serial``, ``cluster``), CPU per case [s]
        (``cpu``: ``serial_*``, ``worker_*``, ``driver_*`` as measured and
        ``driver_net_*`` net of the idle rate), ``driver_idle_rate``
        [CPU s/s], ``t_model_s``, ``cluster_start_s``, ``task_roundtrip_s``,
        ``projection`` [(N, T one case per task, T for each batch)],
        ``serial_projection_s``, ``load_average``.
    """
    from distributed import Client, LocalCluster

    from harness.campaign.post import Accumulator
    from harness.campaign.run import _InOrder

    camp = load_campaign()
    cases = expand_cases(camp)
    gust = [c for c in cases if c.type == "gust"][:n_gust]
    turb = [c for c in cases if c.type == "turbulence"][:n_turbulence]
    n_models = len({(c.definition["flight_point"], c.definition["fuel_fraction"], c.mount)
                    for c in gust})
    mix = sum(c.type == "gust" for c in cases) / len(cases)
    tmp = Path(tempfile.mkdtemp(prefix="epw_bench_campaign_"))
    load0 = os.getloadavg()
    batches = tuple(int(b) for b in batches)
    res: dict = {"n_gust": len(gust), "n_turbulence": len(turb), "workers": workers,
                 "batches": list(batches), "gust_share_of_default_campaign": mix,
                 "models_in_gust_set": n_models, "serial": {}, "cluster": {}, "cpu": {},
                 "wall": {}}
    runs = [0]

    def run(todo, **kw):
        runs[0] += 1
        d = tmp / f"run{runs[0]}"
        (d / "cases").mkdir(parents=True)
        feed = _InOrder(todo, Accumulator(camp.stations, camp.potato_pairs,
                                          [m.name for m in camp.mounts]), {})
        r = execute_cases(todo, d, None, progress=False, on_record=feed.put, **kw)
        assert len(r["written"]) == len(todo), r["failed"]
        assert feed.n == len(todo)
        return r["elapsed_s"]

    def serial(name, todo, cold):
        if cold:
            clear_caches()
        c0 = time.process_time()
        wall = run(todo, serial=True)
        res["serial"][name] = len(todo) / wall
        res["cpu"][f"serial_{name}"] = (time.process_time() - c0) / len(todo)

    def on_cluster(client, name, todo, cold, batch=1):
        if cold:
            client.run(clear_caches)
        w0, d0, t0 = _cpu(client), time.process_time(), time.perf_counter()
        wall = run(todo, client=client, batch=batch)
        d = time.process_time() - d0
        res["cluster"][name] = len(todo) / wall
        res["wall"][name] = time.perf_counter() - t0
        res["cpu"][f"worker_{name}"] = (_cpu(client) - w0) / len(todo)
        res["cpu"][f"driver_{name}"] = d / len(todo)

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
            idle = [_idle_rate(client)]
            # the gust runs one after the other (the models stay built), each
            # turbulence run from cold models as the first
            on_cluster(client, "gust_cold", gust, True)
            on_cluster(client, "gust_warm", gust, False)
            for b in batches:
                on_cluster(client, f"gust_warm_b{b}", gust, False, batch=b)
            on_cluster(client, "turbulence", turb, True)
            for b in batches:
                on_cluster(client, f"turbulence_b{b}", turb, True, batch=b)
            res["task_roundtrip_s"] = _task_overhead(client)
            idle.append(_idle_rate(client))
            res["driver_idle_rates"] = idle
            res["driver_idle_rate"] = sum(idle) / len(idle)
            for name, wall in res["wall"].items():
                n_run = len(gust) if name.startswith("gust") else len(turb)
                res["cpu"][f"driver_net_{name}"] = max(
                    0.0, res["cpu"][f"driver_{name}"] - res["driver_idle_rate"] * wall / n_run)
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
    r_idle = min(res["driver_idle_rate"], 0.5)
    tags = [("", 1)] + [(f"_b{b}", b) for b in batches]
    res["driver_net_per_case_mix"] = {
        b: mix * cpu[f"driver_net_gust_warm{t}"] + (1.0 - mix) * cpu[f"driver_net_turbulence{t}"]
        for t, b in tags}
    proj = []
    for N in project_workers:
        Ts = []
        for t, b in tags:
            c_w = mix * cpu[f"worker_gust_warm{t}"] + (1.0 - mix) * cpu[f"worker_turbulence{t}"]
            c_d = res["driver_net_per_case_mix"][b]
            k = max(1, GUST_PER_MODEL // b)
            Ts.append(res["cluster_start_s"] + max(n * c_w / N + G * res["t_model_s"]
                                                   * min(N, k) / N, n * c_d / (1.0 - r_idle)))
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
    print(f"{'':28s}{'serial':>9s}{'cluster':>9s}{'effic.':>8s}{'serial':>9s}{'workers':>9s}"
          f"{'driver':>8s}{'net':>7s}")
    print(f"{'':28s}{'[case/s]':>9s}{'[case/s]':>9s}{'[1]':>8s}{'[CPU ms per case]':>33s}")
    rows = [("gust, cold models", "gust_cold", "gust_cold"),
            ("gust, models built", "gust_warm", "gust_warm"),
            ("turbulence, cold models", "turbulence", "turbulence")]
    for b in res["batches"]:
        rows += [(f"gust, built, {b} per task", None, f"gust_warm_b{b}"),
                 (f"turbulence, {b} per task", None, f"turbulence_b{b}")]
    for label, ks, kc in rows:
        sr = f"{res['serial'][ks]:9.1f}" if ks else f"{'':9s}"
        sc = f"{1e3 * c['serial_' + ks]:9.1f}" if ks else f"{'':9s}"
        ref = ks or ("turbulence" if kc.startswith("turbulence") else "gust_warm")
        eff = res["cluster"][kc] / (res["workers"] * res["serial"][ref])
        print(f"{label:28s}{sr}{res['cluster'][kc]:9.1f}{eff:8.2f}{sc}"
              f"{1e3 * c['worker_' + kc]:9.1f}{1e3 * c['driver_' + kc]:8.2f}"
              f"{1e3 * c['driver_net_' + kc]:7.2f}")
    r0, r1 = res["driver_idle_rates"]
    print(f"driver CPU while the cluster idles: {1e3 * r0:.0f} ms/s before the runs, "
          f"{1e3 * r1:.0f} after; net: the driver CPU less their mean over each run's wall time")
    mixd = res["driver_net_per_case_mix"]
    print("driver net CPU per case of the default mix: "
          + ", ".join(f"{1e3 * v:.2f} ms ({b} per task)" for b, v in mixd.items()))
    print(f"building one model (flight point, fuel, mount): {res['t_model_s']:.2f} CPU s; "
          f"cluster start-up {res['cluster_start_s']:.1f} s; round trip of a trivial task "
          f"{1e3 * res['task_roundtrip_s']:.1f} ms")
    print(f"projected wall time of {res['n_project']} cases of the default mix "
          f"({100 * res['gust_share_of_default_campaign']:.0f} % gust, "
          f"{res['models_projected']:.0f} models) on dedicated cores:")
    print(f"  serial (one process): {res['serial_projection_s']:7.0f} s "
          f"({res['serial_projection_s'] / 60:.1f} min)")
    heads = ["1 case per task"] + [f"{b} per task" for b in res["batches"]]
    print("  " + f"{'':17s}" + "".join(f"{h:>20s}" for h in heads))
    for N, *Ts in res["projection"]:
        print(f"  {N:4d} workers:    " + "".join(f"{T:11.0f} s ({T / 60:4.1f} min)" for T in Ts))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.bench_campaign",
                                description="campaign throughput: serial vs local Dask cluster")
    p.add_argument("--gust", type=int, default=80, help="gust cases measured")
    p.add_argument("--turbulence", type=int, default=12, help="turbulence cases measured")
    p.add_argument("--workers", type=int, default=2, help="local cluster workers")
    p.add_argument("--project", type=int, default=10_000, help="cases of the projection")
    p.add_argument("--batch", type=int, nargs="+", default=[8, 16],
                   help="cases per task of the batched runs (default 8 16)")
    p.add_argument("--json", default="", help="also write the numbers to this JSON file")
    a = p.parse_args(argv)
    res = bench(a.gust, a.turbulence, a.workers, a.project, batches=a.batch)
    _print(res)
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
