"""Load-case campaigns on Dask: the same results as a serial run, a worker
killed mid-campaign, a campaign interrupted (Ctrl-C) or killed and rerun.

Each test starts its own small cluster of 2 single-threaded worker
processes on this machine (or a subprocess), so they do not depend on each
other.  Counting: ``campaign_log.jsonl`` has one ``written`` line per result
file written by the driver.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

pytest.importorskip("distributed")

from campaign_helpers import n_tiny_cases, tiny_campaign
from distributed.diagnostics.plugin import SchedulerPlugin

from harness import campaign as cmp
from harness.campaign.spec import expand_cases, load_campaign

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _written(out):
    lines = [json.loads(ln) for ln in (out / cmp.LOG_NAME).read_text().splitlines() if ln]
    return [ln["id"] for ln in lines if ln["event"] == "written"]


def _numbers(x, path=""):
    """(path, value) of every number in a nested result, in a fixed order."""
    if isinstance(x, dict):
        for k in sorted(x):
            yield from _numbers(x[k], f"{path}/{k}")
    elif isinstance(x, list):
        for i, v in enumerate(x):
            yield from _numbers(v, f"{path}[{i}]")
    elif isinstance(x, (int, float)) and not isinstance(x, bool):
        yield path, float(x)


def _result(out, cid):
    return json.loads((out / "cases" / f"{cid}.json").read_text())


def test_local_cluster_equals_serial_case_by_case(tmp_path):
    f = tiny_campaign(tmp_path)
    cases = expand_cases(load_campaign(f))
    a = cmp.run_campaign(f, tmp_path / "serial", serial=True, progress=False,
                         fmu_check=False, plots=False)
    b = cmp.run_campaign(f, tmp_path / "dask", workers=2, progress=False, fmu_check=False,
                         plots=False)
    assert b["executor"].startswith("Dask local cluster, 2 workers")
    assert a["n_computed"] == b["n_computed"] == len(cases) == n_tiny_cases()
    pids = set()
    skip = ("/elapsed_s", "/pid")
    for c in cases:
        ra, rb = _result(tmp_path / "serial", c.id), _result(tmp_path / "dask", c.id)
        assert ra["definition"] == rb["definition"]
        na = [(p, v) for p, v in _numbers(ra) if p not in skip]
        nb = [(p, v) for p, v in _numbers(rb) if p not in skip]
        assert [p for p, _ in na] == [p for p, _ in nb], c.label
        va, vb = np.array([v for _, v in na]), np.array([v for _, v in nb])
        assert np.array_equal(va, vb), c.label          # same code, one BLAS thread: bitwise
        pids.add(rb["pid"])
    assert len(pids) == 2 and os.getpid() not in pids   # both workers ran cases
    assert a["envelope"] == b["envelope"]


def test_worker_killed_mid_campaign_loses_nothing(tmp_path):
    """SIGKILL one worker process while it runs a case: the campaign still
    writes every case exactly once, the killed worker's cases by another
    process.  Then the same campaign in batches of cases per task gives the
    same results."""
    from distributed import Client, LocalCluster

    f = tiny_campaign(tmp_path, gradients=(20.0, 40.0, 80.0), record_after=15.0)
    n = n_tiny_cases(3)
    out = tmp_path / "out"
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=logging.ERROR,
                           env=cmp.THREAD_ENV)
    client = Client(cluster)
    killed = {}

    def killer():
        t_end = time.monotonic() + 120.0
        while time.monotonic() < t_end:
            done = len(list((out / "cases").glob("*.json"))) if (out / "cases").is_dir() else 0
            if done >= 3:
                busy = {w: k for w, k in client.processing().items() if k}
                if busy:
                    addr = min(busy)
                    pid = client.run(os.getpid, workers=[addr])[addr]
                    killed.update(pid=pid, keys=list(busy[addr]), done=done)
                    os.kill(pid, signal.SIGKILL)
                    return
            time.sleep(0.01)

    th = threading.Thread(target=killer, daemon=True)
    try:
        th.start()
        res = cmp.run_campaign(f, out, client=client, progress=False, fmu_check=False,
                               plots=False)
        th.join(10.0)
        # the same campaign in batches of 4 cases per task, on the repaired cluster
        res_b = cmp.run_campaign(f, tmp_path / "batched", client=client, progress=False,
                                 fmu_check=False, plots=False, batch=4)
    finally:
        client.close()
        cluster.close()
    assert killed, "the campaign finished before a worker could be killed"
    assert 3 <= killed["done"] < n
    assert res["n_computed"] == n and not res["failed"]
    w = _written(out)
    assert len(w) == n and len(set(w)) == n             # every case written once
    cases = expand_cases(load_campaign(f))
    assert cmp.finished_cases(out, cases).keys() == {c.id for c in cases}
    # the cases that were running on the killed worker were finished elsewhere
    lost = [k.split("-")[2] for k in killed["keys"]]
    assert lost
    for cid in lost:
        assert _result(out, cid)["pid"] != killed["pid"]
    # batching changes nothing but the tasks
    assert res_b["n_computed"] == n and "4 cases per task" in res_b["executor"]
    for c in cases:
        ra, rb = _result(out, c.id), _result(tmp_path / "batched", c.id)
        for k in ("peaks", "correlated", "hulls", "cov"):
            assert ra.get(k) == rb.get(k), c.label


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["ctrl-c", "crash"])
def test_interrupted_campaign_reruns_only_the_missing_cases(tmp_path, sig):
    """A campaign run from the command line, stopped by Ctrl-C (SIGINT) or
    killed (SIGKILL) after a few cases: the rerun computes exactly the
    missing ones, and no case is written twice."""
    f = tiny_campaign(tmp_path, record_after=10.0)
    n = n_tiny_cases()
    out = tmp_path / "out"
    env = {**os.environ, **cmp.THREAD_ENV, "PYTHONPATH": ROOT}
    proc = subprocess.Popen([sys.executable, "-m", "harness", "campaign", str(f), "--out",
                             str(out), "--serial", "--no-fmu-check"], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        t_end = time.monotonic() + 120.0
        while time.monotonic() < t_end and proc.poll() is None:
            if (out / "cases").is_dir() and len(list((out / "cases").glob("*.json"))) >= 3:
                break
            time.sleep(0.01)
        assert proc.poll() is None, "the campaign ended before it could be interrupted"
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    if sig == signal.SIGINT:
        assert proc.returncode == 130 and "interrupted" in err
    else:
        assert proc.returncode == -signal.SIGKILL
    cases = expand_cases(load_campaign(f))
    n1 = len(cmp.finished_cases(out, cases))
    assert 3 <= n1 < n
    assert len(_written(out)) == n1
    r = cmp.run_campaign(f, out, serial=True, progress=False, fmu_check=False, plots=False)
    assert r["n_reused"] == n1 and r["n_computed"] == n - n1
    w = _written(out)
    assert len(w) == n and len(set(w)) == n
    assert not list((out / "cases").glob(".*.tmp-*"))


def test_a_case_that_raises_in_a_batch_is_reported_the_others_written(tmp_path):
    """A batch of 4 with a case that raises (a definition of an unknown
    type): that case runs again as a task of its own (the task key of a
    single case, ``epw-case-<id>-...``), then is reported failed; the
    batch's other cases are written; the workers wrote the files (they see
    the folder: the driver wrote none from a text)."""
    from distributed import Client, LocalCluster

    from harness.campaign.matrix import case_id
    from harness.campaign.schema import Case

    f = tiny_campaign(tmp_path)
    cases = [c for c in expand_cases(load_campaign(f)) if c.type == "gust"
             and c.definition["direction"] == "up"][:4]
    bogus = {**cases[1].definition, "type": "bogus"}
    bad = Case(case_id(bogus), bogus, "a bogus case")
    todo = [cases[0], bad, *cases[2:]]
    out = tmp_path / "out"
    (out / "cases").mkdir(parents=True)
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=logging.ERROR,
                           env=cmp.THREAD_ENV)
    client = Client(cluster)
    keys = []
    try:
        client.register_plugin(_Keys(), name="keys")
        r = cmp.execute_cases(todo, out, None, client=client, progress=False, batch=4)
        keys = client.run_on_scheduler(lambda dask_scheduler: dask_scheduler.plugins["keys"]
                                       .keys)
    finally:
        client.close()
        cluster.close()
    assert list(r["failed"]) == [bad.id] and "bogus" in r["failed"][bad.id]
    assert r["written"] == [c.id for c in todo if c is not bad]
    assert [k for k in keys if k.startswith("epw-case-")] == [f"epw-case-{bad.id}-"
                                                              + keys[0].rsplit("-", 1)[1]]
    assert len([k for k in keys if k.startswith("epw-cases-")]) == 1
    for c in todo:
        if c is not bad:
            assert cmp.read_result(out / "cases" / f"{c.id}.json", c.id)["pid"] != os.getpid()


class _Keys(SchedulerPlugin):
    """A scheduler plugin recording the keys of the tasks submitted."""

    name = "keys"

    def __init__(self):
        self.keys = []

    def update_graph(self, scheduler, *, keys, **kw):
        self.keys.extend(str(k) for k in keys)
