"""Load-case campaigns on Dask (``python -m harness campaign``): CS-25.341 gust
and turbulence envelopes, taxi, correlated loads and potato plots, resumable.

``python -m harness campaign [CAMPAIGN.toml] [--out DIR] [--quick] [--aircraft FILE]
[--scheduler tcp://HOST:PORT] [--workers N] [--serial] [--batch N] [--tuned-dir DIR]
[--no-fmu-check] [--check]``

The parts:

- :mod:`harness.campaign.spec`   the campaign file, validated (:mod:`~harness.campaign.schema`,
  :mod:`~harness.campaign.values`), and its cases with stable ids (:mod:`~harness.campaign.matrix`);
- :mod:`harness.campaign.cases`  one case (gust in the time domain, turbulence and taxi in
  the frequency domain): what a worker runs;
- :mod:`harness.campaign.post`   envelopes, correlated loads, critical cases, potato plots;
- here: running the cases (Dask or serially), resuming, the FMU spot-check and the report.

Execution
---------
A task runs a batch of consecutive cases (``--batch N``; by default
:func:`auto_batch`: one case per task for a small campaign, up to 16 for a
large one, so that Dask's cost per task, about 5 ms of the driver's CPU
with the local scheduler, is spread over them).  By default an embedded
``distributed.LocalCluster`` with one single-threaded worker process per
core (BLAS and OpenMP pinned to one thread); ``scheduler="tcp://HOST:PORT"``
sends the same tasks to an existing Dask cluster whose workers can import
``harness`` and ``epw_mmae``.  At most a few tasks per worker thread are in
flight (a sliding window), so a campaign of any size keeps the scheduler's
memory small.

A worker writes each result itself, with the down gusts mirrored from it,
to ``DIR/cases/<id>.json``, atomically (a temporary name, then a rename),
when it sees the driver's folder (it reads the driver's probe file there,
``cases/.probe.tmp-<run>``); a worker that does not (no shared file
system) sends the file's text, and the driver writes it.  Either way the
task returns each case's record (:func:`harness.campaign.post.case_record`:
its peaks, correlated loads, 1-g loads, hulls or covariances as arrays, a
third of the file's size), which the driver feeds to the envelope in
campaign order as it arrives, and one log line per result, a task's lines
in one write.  So a crash or Ctrl-C loses only the cases in flight and
never leaves a half-written file that a rerun would take as done (the
last results of an interrupted run may have their files but not their log
lines: the files are what a rerun counts).  A rerun reads the finished
files (a file counts when it parses and its definition hashes to its name)
and submits only the missing cases; an edited campaign recomputes only the
cases whose definitions changed.  A worker lost mid-run costs only its
tasks a retry: the scheduler reschedules them on the others (and the nanny
restarts a local worker).  A case that raises is retried twice (in a batch:
run again as a task of its own), then reported as failed while the others
go on.

``DIR/campaign_log.jsonl`` records every run and every result written.

FMU spot-check
--------------
The gust cases run through the model package (the exact zero-order-hold
stepper the FMU itself uses).  The ``fmu_check.n_cases`` gust cases that set
the most envelope values are run again through the built FMU with fmpy (the
same held gust samples) and compared output by output, for every load
output that the FMU exports (the names are intersected, so the check covers
all six components once the FMU exports them).

Why one module of about 950 lines: it is the campaign's driver, one loop
and the state it keeps (the cases to run, their retries and the Ctrl-C
safety, the files and the log line written for each result, the reuse of
earlier results), plus the FMU spot check that runs on the driver's results.
The spot check is the piece that could move out (``fmu_check.py``) if it grows;
the rest would share the loop's state across modules.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as _dt
import json
import math
import os
import signal
import sys
import threading
import time
import uuid
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..cli import add_study_arguments
from ..fmu_run import single_blas_thread
from ..progress import progress as progress_display
from ..toolkit import json_default as _jsonable
from ..toolkit import mount_from_json
from .cases import gust_history, gust_twin, mirror_gust_result, run_case, run_cases
from .matrix import campaign_summary, case_id, expand_cases
from .post import Accumulator, case_record, one_g_report, postprocess, write_csv
from .schema import CASE_FORMAT, COMPONENT_UNITS, COMPONENTS, Campaign, CampaignError, Case
from .spec import load_campaign

__all__ = [
    "THREAD_ENV",
    "execute_cases",
    "finished_cases",
    "fmu_spot_check",
    "read_result",
    "register",
    "run_campaign",
]

#: environment of every worker process: one thread for BLAS and OpenMP
THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
              "NUMEXPR_NUM_THREADS": "1"}
CASES_DIR = "cases"
LOG_NAME = "campaign_log.jsonl"
#: the driver's probe file in ``cases/`` (a temporary's name: a crash leaves it to be cleaned)
PROBE_PREFIX = ".probe.tmp-"


# --------------------------------------------------------------------------
# result files
# --------------------------------------------------------------------------

@contextlib.contextmanager
def _interrupt_deferred():
    """Hold back Ctrl-C (SIGINT) over the block and raise it after: the
    block runs whole.  Only in the main thread with Python's own handler
    (elsewhere the block simply runs)."""
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler):
        yield
        return
    got: list[int] = []
    signal.signal(signal.SIGINT, lambda signum, frame: got.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
        if got:
            raise KeyboardInterrupt


def _atomic_write_text(path: Path, text: str) -> None:
    """Write to a temporary name in the same folder, then rename over ``path``
    (atomic on POSIX and Windows): a reader sees the old file or the whole new
    one.  No fsync: against a power loss, which could leave a renamed file
    empty, :func:`read_result` checks every file (JSON, format, hash of its
    definition) and a damaged one is simply computed again."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}")
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write(text)
    os.replace(tmp, path)


def _result_path(out: Path, cid: str) -> Path:
    return out / CASES_DIR / f"{cid}.json"


def read_result(path: Path, cid: str | None = None) -> dict | None:
    """A finished case's result, or None when the file is missing, not valid
    JSON, of another format, or its definition does not hash to ``cid``."""
    try:
        res = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(res, dict) or res.get("format") != CASE_FORMAT:
        return None
    defn = res.get("definition")
    if not isinstance(defn, dict) or "peaks" not in res:
        return None
    h = case_id(defn)
    if res.get("id") != h or (cid is not None and h != cid):
        return None
    return res


def finished_cases(out: Path, cases: Sequence[Case]) -> dict[str, dict]:
    """Case id -> result of the cases whose result files are valid."""
    done = {}
    for c in cases:
        r = read_result(_result_path(out, c.id), c.id)
        if r is not None:
            done[c.id] = r
    return done


def _finished_records(out: Path, cases: Sequence[Case]) -> dict[str, dict]:
    """Case id -> record (:func:`harness.campaign.post.case_record`) of the
    cases whose result files are valid (:func:`read_result`): what a rerun
    reuses, read once."""
    done = {}
    for c in cases:
        r = read_result(_result_path(out, c.id), c.id)
        if r is not None:
            done[c.id] = case_record(r)
    return done


class _InOrder:
    """Feeds the case records to an :class:`~harness.campaign.post.Accumulator`
    in campaign order, as they arrive (ties of the envelope go to the first
    case in campaign order, as when the files are read after the run): a
    record that comes early waits for those before it.  ``reused``: the
    records of the cases finished before this run (taken, not copied)."""

    def __init__(self, cases: Sequence[Case], acc: Accumulator, reused: dict[str, dict]):
        self.cases, self.acc, self.reused = cases, acc, reused
        self.waiting: dict[str, dict] = {}
        self.i = self.n = 0

    def put(self, cid: str, record: dict) -> None:
        self.waiting[cid] = record
        while self.i < len(self.cases):
            c = self.cases[self.i]
            rec = self.waiting.pop(c.id, None) or self.reused.pop(c.id, None)
            if rec is None:
                return
            self.acc.add(c, rec)
            self.n += 1
            self.i += 1

    def finish(self, load) -> tuple[Accumulator, int]:
        """Every case not yet taken: its record, or ``load(case)`` (its file:
        a case that failed has none), in order; (accumulator, cases taken)."""
        for c in self.cases[self.i:]:
            rec = self.waiting.pop(c.id, None) or self.reused.pop(c.id, None)
            if rec is None:
                r = load(c)
                rec = case_record(r) if r is not None else None
            if rec is not None:
                self.acc.add(c, rec)
                self.n += 1
        self.i = len(self.cases)
        return self.acc, self.n


def _clean_temporaries(folder: Path) -> int:
    n = 0
    for p in folder.glob(".*.tmp-*"):
        try:
            p.unlink()
            n += 1
        except OSError:
            pass
    return n


class _Log:
    """Append-only JSON-lines log of a campaign folder."""

    def __init__(self, path: Path, run: str):
        self.path, self.run = path, run

    def __call__(self, event: str, **kw) -> None:
        rec = {"event": event, "run": self.run,
               "time": _dt.datetime.now(_dt.UTC).isoformat(timespec="milliseconds"), **kw}
        with open(self.path, "a", encoding="utf-8") as fh:
            fh.write(json.dumps(rec) + "\n")

    def many(self, event: str, records: Sequence[dict]) -> None:
        """Several lines of one event (a task's results) in one write."""
        if not records:
            return
        t = _dt.datetime.now(_dt.UTC).isoformat(timespec="milliseconds")
        with open(self.path, "a", encoding="utf-8") as fh:
            fh.write("".join(json.dumps({"event": event, "run": self.run, "time": t, **kw})
                             + "\n" for kw in records))


# --------------------------------------------------------------------------
# running the cases
# --------------------------------------------------------------------------

_SHARED: dict[tuple[str, str], bool] = {}   # (folder, token) -> this worker sees the folder


def _sees_folder(folder: str, token: str) -> bool:
    """Whether this process shares the driver's campaign folder: it reads the
    driver's probe file there (:data:`PROBE_PREFIX`) with this run's token.
    A worker on another machine (no shared file system) does not, even where
    the same path exists.  Asked once per run and process."""
    key = (folder, token)
    if key not in _SHARED:
        try:
            text = (Path(folder) / f"{PROBE_PREFIX}{token}").read_text(encoding="utf-8")
        except OSError:
            text = ""
        _SHARED[key] = text == token
    return _SHARED[key]


def _finished(res: dict, folder: str | None) -> dict:
    """What a worker sends back for one finished case: its record
    (:func:`harness.campaign.post.case_record`, the arrays the envelope
    needs), the fields of its log line and, when ``folder`` (the driver's
    ``cases`` folder, which this worker sees) is None, its file's text; else
    the file is written here, atomically, before the driver hears of it."""
    text = json.dumps(res)
    out = {"id": res["id"], "record": case_record(res), "pid": res.get("pid"),
           "host": res.get("host"), "elapsed_s": res.get("elapsed_s", 0.0)}
    if "mirrored_from" in res:
        out["mirrored_from"] = res["mirrored_from"]
    if folder is None:
        out["text"] = text
    else:
        _atomic_write_text(Path(folder) / f"{res['id']}.json", text)
        out["file"] = True
    return out


@dataclass(frozen=True)
class _Task:
    """A task's arguments, in one object: Dask does not walk it looking for
    futures (it walks lists and dicts: a cost per task in the driver).
    ``folder``: the driver's ``cases`` folder (None: return the texts),
    ``token``: its probe's (:func:`_sees_folder`)."""

    definitions: list
    aircraft_text: str | None
    mirror_definitions: list
    single: bool
    folder: str | None
    token: str


def run_task(task: _Task) -> list[dict]:
    """A task of the Dask path: its cases run (:func:`run_cases`), each result
    with the down gusts mirrored from it (``mirror_definitions``: a list of
    definitions per case) written to the driver's folder here when this
    worker sees it (:func:`_sees_folder`; else returned as text), and
    returned as its record and log fields (:func:`_finished`), one flat
    list.  In a batch a case that raised stays ``{"id", "error"}``; a
    ``single`` case's exception is raised (the scheduler retries the task)."""
    folder = task.folder if task.folder and _sees_folder(task.folder, task.token) else None
    defs = task.definitions
    mirror_definitions = list(task.mirror_definitions) or [()] * len(defs)
    results = ([run_case(defs[0], task.aircraft_text)] if task.single
               else run_cases(defs, task.aircraft_text))
    items = []
    for r, mdefs in zip(results, mirror_definitions):
        if "error" in r:
            items.append(r)
            continue
        items.append(_finished(r, folder))
        items.extend(_finished(mirror_gust_result(r, d), folder) for d in mdefs)
    return items


def _start_client(scheduler: str | None, workers: int | None):
    """(client, cluster or None): an existing cluster's client, or a new local one."""
    import logging

    from distributed import Client, LocalCluster

    from ..fmu_run import available_cpus

    if scheduler:
        return Client(scheduler, timeout="30s"), None
    n = int(workers) if workers else available_cpus()
    os.environ.update(THREAD_ENV)          # inherited by the spawned workers too
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=logging.ERROR, env=THREAD_ENV)
    return Client(cluster), cluster


#: the largest batch ``auto_batch`` chooses, and the tasks per worker thread it keeps
AUTO_BATCH_MAX = 16
AUTO_TASKS_PER_THREAD = 8


def auto_batch(n_cases: int, n_threads: int) -> int:
    """Cases per task when none is asked for: as many as keep at least
    :data:`AUTO_TASKS_PER_THREAD` tasks for each worker thread (the last
    tasks balance the load), at most :data:`AUTO_BATCH_MAX`.  A small
    campaign gets one case per task; 10⁴ cases on 32 workers get 16."""
    return max(1, min(AUTO_BATCH_MAX, n_cases // (AUTO_TASKS_PER_THREAD * max(1, n_threads))))


def execute_cases(todo: Sequence[Case], out: Path, aircraft_text: str | None, *,
                  serial: bool = False, client=None, scheduler: str | None = None,
                  workers: int | None = None, progress: bool = True, log=None,
                  window_per_thread: int = 4, batch: int | None = None,
                  on_record=None) -> dict:
    """Run ``todo`` and write each result to ``out/cases/<id>.json`` as it arrives.

    Parameters
    ----------
    todo : sequence of Case
    out : Path
        Campaign folder.
    aircraft_text : str or None
        The aircraft file's text (None: the built-in example).
    serial : bool
        Run in this process, one case after the other (no Dask).
    client : distributed.Client, optional
        Use this client (not closed here); else ``scheduler`` or a new local cluster.
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://HOST:PORT``).
    workers : int, optional
        Worker processes of the local cluster (default: the cores available).
    window_per_thread : int
        Tasks in flight per worker thread.
    batch : int or None
        Cases per Dask task (consecutive in campaign order, so they mostly
        share a model).  1: each case its own task.  Larger batches spread
        Dask's cost per task (about 5 ms of the driver's CPU with the local
        scheduler) over several cases, at the price of a whole batch's work
        lost with a worker; a case that raises inside a batch runs again on
        its own (with a single case's retries).  None (the default):
        :func:`auto_batch`.

    Returns
    -------
    dict
        ``written`` (ids in the order written), ``failed`` (id -> error
        text), ``executor`` (description), ``n_workers``, ``elapsed_s``.
    """
    t0 = time.perf_counter()
    log = log or (lambda *a, **k: None)
    written: list[str] = []
    failed: dict[str, str] = {}
    bar = progress_display(total=len(todo), desc="campaign cases", unit="case",
                           disable=not progress or not todo, smoothing=0.05)

    # down gusts: the mirror of their up twin (the model is linear), not run
    mirrors: dict[str, list[Case]] = {}
    ids = {c.id for c in todo}
    run_todo = []
    for c in todo:
        twin = gust_twin(c.definition)
        tid = case_id(twin) if twin is not None else None
        if tid is not None and (tid in ids or read_result(_result_path(out, tid), tid)):
            mirrors.setdefault(tid, []).append(c)
        else:
            run_todo.append(c)

    def log_line(item: dict) -> dict:
        return {"id": item["id"], "pid": item.get("pid"), "host": item.get("host"),
                "elapsed_s": round(float(item.get("elapsed_s") or 0.0), 4),
                **({"mirrored_from": item["mirrored_from"]} if "mirrored_from" in item
                   else {})}

    def write(res: dict) -> None:
        # a case's file and its log line are written together or not at all:
        # a Ctrl-C between them would leave a result the log does not know
        with _interrupt_deferred():
            _atomic_write_text(_result_path(out, res["id"]), json.dumps(res))
            written.append(res["id"])
            log("written", **log_line(res))
        bar.update()
        if on_record is not None:
            on_record(res["id"], case_record(res))
        for c in mirrors.pop(res["id"], []):
            write(mirror_gust_result(res, c.definition))

    def write_finished(items: list[dict]) -> None:
        # a task's results (run_task): each file written by the worker (or
        # here, from the text it sent), their log lines in one write
        with _interrupt_deferred():
            for item in items:
                if "text" in item:
                    _atomic_write_text(_result_path(out, item["id"]), item["text"])
                written.append(item["id"])
            if hasattr(log, "many"):
                log.many("written", [log_line(item) for item in items])
            else:
                for item in items:
                    log("written", **log_line(item))
        bar.update(len(items))
        done_ids = {item["id"] for item in items}
        for item in items:
            if on_record is not None:
                on_record(item["id"], item["record"])
            # down gusts the worker was not asked for (none as submitted): here, as before
            left = [c for c in mirrors.pop(item["id"], []) if c.id not in done_ids]
            if left:
                up = read_result(_result_path(out, item["id"]), item["id"])
                for c in left:
                    write(mirror_gust_result(up, c.definition))

    def mirror_finished() -> None:
        """Mirror the down gusts whose up twin was finished before this run."""
        for tid in [t for t in mirrors if t not in ids]:
            up = read_result(_result_path(out, tid), tid)
            for c in mirrors.pop(tid):
                write(mirror_gust_result(up, c.definition))

    def mirror_failed() -> None:
        """The down gusts of an up twin that failed fail with it."""
        for tid in list(mirrors):
            for c in mirrors.pop(tid):
                failed[c.id] = f"its up-gust twin {tid} failed: {failed.get(tid, 'not run')}"
                log("failed", id=c.id, error=failed[c.id])

    mirror_finished()
    todo = run_todo
    if not todo:
        bar.close()
        return {"written": written, "failed": failed,
                "executor": "none (every case mirrored from a finished one)", "n_workers": 0,
                "elapsed_s": time.perf_counter() - t0}

    if serial:
        try:
            with single_blas_thread():
                for c in todo:
                    try:
                        res = run_case(c.definition, aircraft_text)
                    except Exception as exc:       # report, go on with the others
                        failed[c.id] = f"{type(exc).__name__}: {exc}"
                        log("failed", id=c.id, error=failed[c.id])
                        continue
                    write(res)
            mirror_failed()
        finally:
            bar.close()
        return {"written": written, "failed": failed, "executor": "serial (this process)",
                "n_workers": 1, "elapsed_s": time.perf_counter() - t0}

    from distributed import as_completed

    own_client, cluster = None, None
    if client is None:
        client, cluster = _start_client(scheduler, workers)
        own_client = client
    run = uuid.uuid4().hex[:8]
    futures = {}
    # the workers that see this file share the folder and write the results themselves
    probe = out / CASES_DIR / f"{PROBE_PREFIX}{run}"
    try:
        _atomic_write_text(probe, run)
        folder = str((out / CASES_DIR).resolve())
    except OSError:
        folder = None
    try:
        nthreads = max(1, sum(client.nthreads().values()))
        desc = (f"Dask scheduler {scheduler}" if scheduler else
                "Dask local cluster" if cluster is not None else "Dask client given")
        desc += f", {len(client.nthreads())} workers, {nthreads} threads"
        batch = auto_batch(len(todo), nthreads) if batch is None else max(1, int(batch))
        if batch > 1:
            desc += f", {batch} cases per task"
        log("executor", what=desc)
        text = aircraft_text or None
        by_id = {c.id: c for c in todo}
        # (cases, single): pop() takes them in campaign order
        pending = [(list(todo[i:i + batch]), batch == 1)
                   for i in reversed(range(0, len(todo), batch))]

        def submit_next(ac):
            # the worker runs the cases, mirrors the down gusts, writes the files
            # (when it sees the folder) and returns their records: the driver
            # writes log lines and feeds the envelope
            g, single = pending.pop()
            mirror_defs = [[m.definition for m in mirrors.get(c.id, [])] for c in g]
            key = (f"epw-case-{g[0].id}-{run}" if single
                   else f"epw-cases-{g[0].id}-{len(g)}-{run}")
            task = _Task([c.definition for c in g], text, mirror_defs, single, folder, run)
            f = client.submit(run_task, task, key=key, pure=False, retries=2)
            futures[f.key] = (f, g)
            ac.add(f)

        ac = as_completed()
        window = max(2, window_per_thread * nthreads)
        t_window = time.monotonic() + 2.0
        while pending and len(futures) < window:
            submit_next(ac)
        for f in ac:
            _, g = futures.pop(f.key)
            try:
                res = f.result()
            except Exception as exc:            # the task failed after its retries
                for c in g:
                    failed[c.id] = f"{type(exc).__name__}: {exc}"
                    log("failed", id=c.id, error=failed[c.id])
            else:
                for r in res:
                    if "error" in r and len(g) > 1 and r["id"] in by_id:
                        # a case that raised in a batch: again on its own, with the
                        # retries of a single case
                        pending.append(([by_id[r["id"]]], True))
                    elif "error" in r:
                        failed[r["id"]] = r["error"]
                        log("failed", id=r["id"], error=r["error"])
                write_finished([r for r in res if "error" not in r])
            f.release()
            if time.monotonic() > t_window:         # workers may come and go
                window = max(2, window_per_thread * max(1, sum(client.nthreads().values())))
                t_window = time.monotonic() + 2.0
            while pending and len(futures) < window:
                submit_next(ac)
        n_workers = len(client.nthreads())
        mirror_failed()
    finally:
        bar.close()
        with contextlib.suppress(OSError):
            probe.unlink()
        if futures:
            try:
                client.cancel([fut for fut, _ in futures.values()])
            except Exception:
                pass
        if own_client is not None:
            try:
                own_client.close()
            finally:
                if cluster is not None:
                    cluster.close()
    return {"written": written, "failed": failed, "executor": desc, "n_workers": n_workers,
            "elapsed_s": time.perf_counter() - t0}


# --------------------------------------------------------------------------
# FMU spot-check
# --------------------------------------------------------------------------

def fmu_spot_check(camp: Campaign, cases: Sequence[Case], fmu=None) -> list[dict]:
    """Re-run gust cases through the FMU (fmpy) and compare with the model.

    For each case: the model's history (:func:`harness.campaign.cases.gust_history`)
    and the FMU's, driven with the same held gust samples, for every load
    output the FMU exports (``stations × components`` ∩ the FMU's outputs);
    per output max|y_FMU − y_model| / max|y_model|.

    Returns
    -------
    list of dict
        Per case: ``case``, ``label``, ``outputs`` compared, ``max_rel_error``
        per output, ``worst`` [1], ``passed`` (worst <= the campaign's
        tolerance), ``fmu`` path, ``seconds``.
    """
    from epw_mmae.aircraft import example_aircraft, parse_aircraft, with_overrides
    from epw_mmae.datafile import tomllib  # tomllib, or tomli on Python 3.10
    from fmpy import read_model_description

    from .. import fmu_run

    fmu = Path(fmu) if fmu is not None else fmu_run.fmu_path()
    md = read_model_description(str(fmu))
    fmu_outputs = {v.name for v in md.modelVariables if v.causality == "output"}
    ac0 = (parse_aircraft(tomllib.loads(camp.aircraft_text), camp.aircraft_path)
           if camp.aircraft_path else example_aircraft())
    fmu_engines = sorted(v.name[:-len(".l_x1")] for v in md.modelVariables
                         if v.causality == "parameter" and v.name.endswith(".l_x1"))
    if fmu_engines != sorted(ac0.engine_names):
        raise RuntimeError(f"the FMU has the engines {fmu_engines}, the aircraft "
                           f"{sorted(ac0.engine_names)}: it cannot run this aircraft")
    rows = []
    for c in cases:
        t_start = time.perf_counter()
        d = c.definition
        t, w, Y, _ = gust_history(d, camp.aircraft_text if camp.aircraft_path else None)
        names = [f"{s}.{k}" for s in d["stations"] for k in COMPONENTS]
        common = [o for o in names if o in fmu_outputs]
        ac = with_overrides(ac0, fuel_fraction=float(d["fuel_fraction"]))
        params = {**fmu_run.fmu_parameters(ac, camp.aircraft_path or None),
                  "V": float(d["V_TAS"]), "rho": float(d["rho"]), "a_inf": float(d["a_inf"]),
                  "on_ground": False}
        h = float(d["step"])
        r = fmu_run.simulate((t.size - 1) * h, h, common, inputs={"gust.w_y": (t, w)},
                             parameters=params, mount=mount_from_json(d["mount_values"]),
                             fmu=fmu)     # a run cut short raises FmuRunError with the FMU's log
        errs = {}
        for o in common:
            y = Y[:, names.index(o)]
            scale = float(np.max(np.abs(y)))
            errs[o] = float(np.max(np.abs(np.asarray(r[o]) - y)) / scale) if scale > 0 else 0.0
        worst = max(errs.values()) if errs else float("nan")
        rows.append({"case": c.id, "label": c.label, "outputs": common, "max_rel_error": errs,
                     "worst": worst, "passed": bool(errs) and worst <= camp.fmu_check.tolerance,
                     "n_not_exported": len(names) - len(common), "fmu": str(fmu),
                     "seconds": time.perf_counter() - t_start})
    return rows


SPOT_CHECK_NAME = "fmu_check.json"


def _spot_check_key(camp: Campaign, cases: Sequence[Case], fmu) -> dict:
    """What a spot check's result depends on: the FMU file's bytes, the model
    package's version (the model side of the comparison), the aircraft text,
    the cases (their ids hash their definitions) and the tolerance."""
    import hashlib

    from epw_mmae import __version__

    from .. import fmu_run

    path = Path(fmu) if fmu is not None else fmu_run.fmu_path()
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return {"fmu_sha256": h.hexdigest(), "epw_mmae": __version__,
            "aircraft_sha256": hashlib.sha256((camp.aircraft_text or "").encode()).hexdigest()
            if camp.aircraft_path else None,
            "cases": [c.id for c in cases], "tolerance": float(camp.fmu_check.tolerance)}


def _reused_spot_check(out: Path, key: dict) -> list[dict] | None:
    """The rows of the spot check of an earlier run into ``out`` with the same
    key (:func:`_spot_check_key`), or None."""
    try:
        prev = json.loads((out / SPOT_CHECK_NAME).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(prev, dict) or prev.get("key") != key or not isinstance(
            prev.get("rows"), list):
        return None
    return prev["rows"]


# --------------------------------------------------------------------------
# the report
# --------------------------------------------------------------------------

def _fmt(v, unit: str) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return f"{v / 1e3:.4g}"


def _unit_k(unit: str) -> str:
    return "kN" if unit == "N" else "kN m"


def _report_md(out: Path, camp: Campaign, cases: Sequence[Case], post: dict, run: dict,
               spot: list[dict] | None, spot_note: str) -> Path:
    L = []
    counts = {t: sum(1 for c in cases if c.type == t) for t in ("gust", "turbulence", "taxi")}
    L.append(f"# Load-case campaign: {camp.name}\n")
    L.append(f"Campaign: {camp.source}; aircraft: {camp.aircraft_path or 'built-in example'} "
             f"(sha256 {camp.aircraft_sha256[:12]}).  "
             f"{len(cases)} cases: {counts['gust']} gust, {counts['turbulence']} turbulence, "
             f"{counts['taxi']} taxi; {run['n_computed']} computed in this run, "
             f"{run['n_reused']} reused from earlier runs"
             + (f", **{len(run['failed'])} failed**" if run["failed"] else "") + ".  "
             f"Executor: {run['executor']}; cases {run['cases_s']:.1f} s, whole run "
             f"{run['total_s']:.1f} s.\n")
    L.append("All loads are totals, the 1-g level-flight load of the case's flight point, "
             "mass state and mount plus the case's increment (CS 25.341: P = P_1g + ΔP; "
             "see *The 1-g state*), in the section frames of the "
             "model (`M_x` bending in the vertical plane, `M_y` in-plane bending, `M_z` "
             "torsion, `F_y` vertical shear); tables in kN and kN m, the CSV files in N and "
             "N m.\n")
    if camp.notes:
        L.append(camp.notes + "\n")
    L.append("## Method\n")
    L.append("- Gusts, CS-25.341(a): 1-cos gusts of gradient H, U_ds = U_ref F_g (H/107 m)^(1/6) "
             "(EAS, fed to the model in TAS), up and down, through the model's exact "
             "zero-order-hold stepper (the FMU's own discretisation; gust sampled at the step "
             f"midpoints, h = min({camp.gust.step:g} s, 2H/(40 V)): every gust at least 40 "
             f"steps), recorded until {camp.gust.record_after:g} s "
             "after the gust has left the last strip (each strip's gust delay from the nose to "
             "its leading edge, where the Küssner function starts).  The model is linear about "
             "the 1-g state: each down gust's increment is the mirror image of its up gust's "
             "(computed once, negated), both added to the same 1-g loads.  Correlated loads: "
             "the station's other components at the instant of each peak.")
    L.append("- Flight at altitude: ISA density and speed of sound a of each flight point; "
             "the lift slopes' Mach number M = V_TAS / a (Prandtl-Glauert in Helmbold/DATCOM).")
    L.append(f"- Continuous turbulence, CS-25.341(b): von Kármán, L = {camp.turbulence.scale:g} m, "
             f"frequency domain to {camp.turbulence.f_max:g} Hz; Ā and ρ from the cross-spectra; "
             "design loads ± U_σ Ā, correlated ± U_σ ρ_xy Ā_y; the AMC 25.341 design ellipses "
             "(Ā_x U_σ, Ā_y U_σ, ρ_xy) on the potato plots.")
    if camp.taxi.enabled:
        L.append(f"- Taxi: Houbolt roughness over {camp.taxi.f_min:g}–{camp.taxi.f_max:g} Hz, "
                 f"design value ± {camp.taxi.k_sigma:g} σ (a campaign choice; CS-25.491 gives "
                 "no statistical factor).")
    L.append("- Envelope per mount variant over its stable cases; critical cases ranked by the "
             "number of envelope values they set, then by their largest peak/envelope ratio.\n")
    L.append("## Flight points\n")
    L.append("| name | altitude [m] | V_EAS [m/s] | V_TAS [m/s] | ρ [kg/m³] | a [m/s] | M | "
             "F_g [1] | U_ref [m/s EAS] | U_σ [m/s TAS] | speed, U_ref factor | "
             "fuel fractions |")
    L.append("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for f in camp.flight_points:
        Fg = camp.masses.F_g(f.altitude)
        Ur, Us = f.U_ref, f.U_sigma_ref * Fg
        sp = f.speed or ("V_D" if f.at_VD else "–")
        L.append(f"| {f.name} | {f.altitude:g} | {f.V_EAS:.1f} | {f.V_TAS:.1f} | {f.rho:.4f} | "
                 f"{f.a:.2f} | {f.mach:.3f} | {Fg:.3f} | {Ur:.2f} | {Us:.2f} | "
                 f"{sp}, {f.gust_factor:.3g} | "
                 f"{', '.join(f'{x:g}' for x in f.fuel_fractions)} |")
    m = camp.masses
    L.append(f"\nF_g from MTOW {m.MTOW:g} kg, MLW {m.MLW:g} kg, MZFW {m.MZFW:g} kg, "
             f"Z_mo {m.Z_mo:g} m.  Gust gradients [m]: "
             f"{', '.join(f'{h:.3g}' for h in camp.gust.gradients)}.\n")
    L.append("## Mount variants\n")
    for mv in camp.mounts:
        L.append(f"- **{mv.name}**: {mv.source}")
    L.append("")
    mounts = [mv.name for mv in camp.mounts]
    L.append("## Envelopes\n")
    L.append("Per station and component: the largest total load and the smallest, "
             + ("with the ratio of the largest magnitudes " + f"{mounts[1]} / {mounts[0]}"
                if len(mounts) > 1 else "") + ".  `envelope.csv` has the critical case and the "
             "correlated loads of every value.\n")
    env = post["envelope"]
    hdr = "| station | comp. | unit |" + "".join(f" {mname} max | {mname} min |"
                                               for mname in mounts)
    hdr += " ratio |" if len(mounts) > 1 else ""
    L.append(hdr)
    L.append("|---|---|---|" + "---|---|" * len(mounts) + ("---|" if len(mounts) > 1 else ""))
    idx = {mname: {(e["station"], e["component"], e["bound"]): e for e in env[mname]}
           for mname in mounts}
    for s in camp.stations:
        for comp in COMPONENTS:
            u = COMPONENT_UNITS[comp]
            row = f"| {s} | {comp} | {_unit_k(u)} |"
            mags = []
            for mname in mounts:
                ma, mi = idx[mname][(s, comp, "max")], idx[mname][(s, comp, "min")]
                row += f" {_fmt(ma['value'], u)} | {_fmt(mi['value'], u)} |"
                if ma["value"] is not None:
                    mags.append(max(abs(ma["value"]), abs(mi["value"])))
            if len(mounts) > 1:
                row += (f" {mags[1] / mags[0]:.3f} |" if len(mags) > 1 and mags[0] > 0
                        else " – |")
            L.append(row)
    L.append("")
    L += one_g_report(camp, post)
    L.append("## Correlated loads at the peaks\n")
    L.append("The station's six components at the instant of the largest M_x and of the "
             "largest M_z (gust: the time of the peak; turbulence and taxi: the correlated "
             "design values); every value of the envelope has its row in `envelope.csv`.\n")
    L.append("| mount | station | peak of | critical case | time [s] | "
             + " | ".join(f"{k} [{_unit_k(COMPONENT_UNITS[k])}]" for k in COMPONENTS) + " |")
    L.append("|---|---|---|---|---|" + "---|" * len(COMPONENTS))
    for mname in mounts:
        for s in camp.stations:
            for comp in ("M_x", "M_z"):
                e = idx[mname][(s, comp, "max")]
                if e["case"] is None:
                    continue
                tt = f"{e['time']:.2f}" if e["time"] is not None else "–"
                L.append(f"| {mname} | {s} | {comp} max | {e['label']} | {tt} | "
                         + " | ".join(f"{v / 1e3:.4g}" for v in e["correlated"]) + " |")
    L.append("")
    L.append("## Potato plots\n")
    L.append("Convex hull of the correlated pairs of all gust cases (solid), the turbulence "
             "design ellipses and their hull (dashed), taxi (dotted); every mount variant on "
             "one figure; circles: the envelope values of the two components with their "
             "correlated partner.\n")
    for s, pair, png, pcsv in post["potatoes"]:
        if png:
            L.append(f"- {s}, {pair[0]}–{pair[1]}: [{png}]({png}) (hull vertices: [{pcsv}]({pcsv}))")
        else:
            L.append(f"- {s}, {pair[0]}–{pair[1]}: [{pcsv}]({pcsv})")
    first = next((p for p in post["potatoes"] if p[2]), None)
    if first:
        L.append(f"\n![potato {first[0]} {first[1][0]}-{first[1][1]}]({first[2]})\n")
    L.append("## Critical cases\n")
    for mname in mounts:
        lst = post["critical"][mname]
        L.append(f"### {mname}\n")
        L.append("| rank | case | id | envelope values set | criticality [1] | sets |")
        L.append("|---|---|---|---|---|---|")
        for d in lst:
            sets = "; ".join(d["sets"][:4]) + (f"; … (+{len(d['sets']) - 4})"
                                              if len(d["sets"]) > 4 else "")
            L.append(f"| {d['rank']} | {d['label']} | `{d['case']}` | {d['n_set']} | "
                     f"{d['criticality']:.3f} | {sets or '–'} |")
        L.append("")
    L.append("## FMU spot-check\n")
    if spot:
        L.append(spot_note + "\n")
        L.append("| case | outputs compared | not exported by the FMU | max rel. error [1] | "
                 "passed |")
        L.append("|---|---|---|---|---|")
        for r in spot:
            L.append(f"| {r['label']} | {len(r['outputs'])} | {r['n_not_exported']} | "
                     f"{r['worst']:.2e} | {'yes' if r['passed'] else '**no**'} |")
    else:
        L.append(spot_note)
    L.append("")
    if post["unstable"]:
        L.append("## Unstable cases (left out of the envelopes)\n")
        for lab in post["unstable"]:
            L.append(f"- {lab}")
        L.append("")
    if run["failed"]:
        L.append("## Failed cases (rerun to retry)\n")
        for cid, err in run["failed"].items():
            L.append(f"- `{cid}`: {err}")
        L.append("")
    L.append("## Files\n")
    L.append("- `cases/<id>.json`: one result per case (definition, peaks and their times, "
             "correlated loads, gust hulls, turbulence/taxi covariances); `cases.csv` lists "
             "every case with its id")
    L.append("- `envelope.csv`, `critical_cases.csv`, `fmu_check.csv`, `potato/*.png|csv`")
    L.append("- `campaign.json`: the validated campaign and this run's summary; "
             "`campaign_log.jsonl`: every run and every result written\n")
    p = out / "campaign.md"
    _atomic_write_text(p, "\n".join(L) + "\n")
    return p


# --------------------------------------------------------------------------
# the campaign
# --------------------------------------------------------------------------

def _manifest(out: Path, cases: Sequence[Case]) -> Path:
    keys = ("type", "flight_point", "speed", "altitude_m", "V_EAS", "V_TAS", "rho", "a_inf",
            "M", "fuel_fraction", "mount", "H", "direction", "U_ref_factor", "U_ds_EAS",
            "U_ds_TAS", "U_sigma_TAS", "runway", "A", "V")
    units = {"altitude_m": "m", "V_EAS": "m/s", "V_TAS": "m/s", "rho": "kg/m3", "a_inf": "m/s",
             "fuel_fraction": "1", "H": "m", "U_ref_factor": "1", "U_ds_EAS": "m/s",
             "U_ds_TAS": "m/s", "U_sigma_TAS": "m/s", "A": "m", "V": "m/s"}
    label = {"a_inf": "a"}          # the column names the issue asks for: a [m/s], M
    header = ["case_id", "label"] + [f"{label.get(k, k)} [{units[k]}]" if k in units else k
                                     for k in keys]
    rows = [[c.id, c.label] + [c.definition.get(k) for k in keys] for c in cases]
    return write_csv(out / "cases.csv", header, rows)


def run_campaign(campaign: Campaign | str | Path | None = None,
                 out: str | Path = "results/campaign",
                 *, quick: bool = False, aircraft: str | None = None,
                 tuned_dir: str | Path | None = None, scheduler: str | None = None,
                 workers: int | None = None, serial: bool = False, client=None,
                 progress: bool = True, fmu_check: bool = True, plots: bool = True,
                 fmu: str | Path | None = None, batch: int | None = None) -> dict:
    """Run a load-case campaign into ``out`` (see the module notes).

    Parameters
    ----------
    campaign : Campaign, path or None
        A validated campaign, a campaign file, or None for the built-in default.
    out : path
        Campaign folder (created); finished cases there are reused.
    quick : bool
        The file's ``[quick]`` reduction.
    aircraft : str, optional
        Aircraft file overriding the campaign's.
    tuned_dir : path, optional
        Folder of ``tuned_<scheme>.json`` for mounts with ``tuned = true``
        (default ``out/../tune``, where the ``tune`` study writes).
    scheduler : str, optional
        Existing Dask scheduler, ``tcp://HOST:PORT``.
    workers : int, optional
        Local cluster size (default: the cores).
    serial : bool
        No Dask: every case in this process.
    client : distributed.Client, optional
        An existing client (tests).
    progress : bool
        progress on stderr (:func:`harness.progress.progress`: a bar on a
        terminal, a line in a log).
    fmu_check : bool
        Run the FMU spot-check.
    plots : bool
        Write the potato PNGs.
    fmu : path, optional
        The FMU of the spot-check (default ``dist/EnginePylonWing.fmu``, built when stale).
    batch : int or None
        Cases per Dask task (default None: :func:`auto_batch`; see :func:`execute_cases`).

    Returns
    -------
    dict
        ``n_cases``, ``n_computed``, ``n_reused``, ``failed``, ``written``,
        ``executor``, ``envelope``/``critical`` per mount, ``fmu_check``,
        ``files``, ``timing_s``.
    """
    t_start = time.perf_counter()
    out = Path(out)
    if isinstance(campaign, Campaign):
        camp = campaign
    else:
        td = tuned_dir if tuned_dir is not None else out.parent / "tune"
        camp = load_campaign(campaign, quick=quick, aircraft=aircraft, tuned_dir=td)
    cases = expand_cases(camp)
    out.mkdir(parents=True, exist_ok=True)
    (out / CASES_DIR).mkdir(exist_ok=True)
    _clean_temporaries(out / CASES_DIR)
    run_id = uuid.uuid4().hex[:8]
    log = _Log(out / LOG_NAME, run_id)
    done = _finished_records(out, cases)
    todo = [c for c in cases if c.id not in done]
    log("start", campaign=camp.source, n_cases=len(cases), n_finished=len(done), n_todo=len(todo))
    _manifest(out, cases)
    text = camp.aircraft_text if camp.aircraft_path else None
    feed = _InOrder(cases, Accumulator(camp.stations, camp.potato_pairs,
                                       [m.name for m in camp.mounts]), done)
    n_reused = len(done)
    try:
        ex = execute_cases(todo, out, text, serial=serial, client=client, scheduler=scheduler,
                           workers=workers, progress=progress, log=log,
                           batch=batch, on_record=feed.put) if todo else \
            {"written": [], "failed": {}, "executor": "none (every case was finished)",
             "n_workers": 0, "elapsed_s": 0.0}
    except KeyboardInterrupt:
        n_now = len(finished_cases(out, cases))
        log("interrupted", n_finished=n_now)
        raise
    t_cases = time.perf_counter()
    with single_blas_thread():
        post = postprocess(camp, cases, None, out, plots=plots, accumulated=feed.finish(
            lambda c: read_result(_result_path(out, c.id), c.id)))
    t_post = time.perf_counter()

    spot, spot_note = None, ""
    n_spot = camp.fmu_check.n_cases if fmu_check else 0
    if n_spot > 0:
        by_id = {c.id: c for c in cases}
        # the gust cases that set the most envelope values, alternating between the mounts
        crit = post["critical"]
        order: list[str] = []
        lists = [[d["case"] for d in crit[m.name] if d["type"] == "gust"] for m in camp.mounts]
        for k in range(max((len(x) for x in lists), default=0)):
            for lst in lists:
                if k < len(lst) and lst[k] not in order:
                    order.append(lst[k])
        chosen = [by_id[i] for i in order[:n_spot]]
        try:
            key = _spot_check_key(camp, chosen, fmu)
            spot = _reused_spot_check(out, key)
            reused = spot is not None
            if not reused:
                # one BLAS thread: the FMU steps small matrices in this process, where a
                # multi-threaded OpenBLAS contends (20x slower on a loaded 2-core machine)
                with single_blas_thread():
                    spot = fmu_spot_check(camp, chosen, fmu=fmu)
                _atomic_write_text(out / SPOT_CHECK_NAME, json.dumps(
                    {"key": key, "rows": spot}, default=_jsonable))
            spot_note = (f"{len(spot)} gust cases (those that set the most envelope values, "
                         "alternating between the mount variants) re-run through the FMU with "
                         "fmpy and the same held gust samples; error = max|y_FMU − y_model| / "
                         f"max|y_model| per output, tolerance {camp.fmu_check.tolerance:g}.")
            if reused:
                spot_note += (f" Taken from {SPOT_CHECK_NAME} of an earlier run: the same FMU "
                              "file (sha256), model package version, cases and tolerance.")
            write_csv(out / "fmu_check.csv",
                      ["case_id", "case_label", "output", "max_rel_error [1]", "passed"],
                      [[r["case"], r["label"], o, e, e <= camp.fmu_check.tolerance]
                       for r in spot for o, e in r["max_rel_error"].items()])
        except Exception as exc:      # no fmpy, no FMU: the campaign itself still stands
            spot, spot_note = None, f"not run: {type(exc).__name__}: {exc}"
    else:
        spot_note = "not run (fmu_check.n_cases = 0 or --no-fmu-check)."
    t_fmu = time.perf_counter()
    run = {"n_cases": len(cases), "n_computed": len(ex["written"]), "n_reused": n_reused,
           "failed": ex["failed"], "executor": ex["executor"], "cases_s": ex["elapsed_s"],
           "total_s": time.perf_counter() - t_start}
    report = _report_md(out, camp, cases, post, run, spot, spot_note)
    summary = {
        "campaign": campaign_summary(camp), **run, "written": ex["written"],
        "n_workers": ex["n_workers"],
        "envelope": post["envelope"], "critical": post["critical"],
        "unstable": post["unstable"], "fmu_check": spot, "fmu_check_note": spot_note,
        "potatoes": [{"station": s, "pair": list(p), "png": png, "csv": pc}
                     for s, p, png, pc in post["potatoes"]],
        "files": {**post["files"], "report": report.name, "cases": "cases.csv",
                  "log": LOG_NAME},
        "timing_s": {"cases": ex["elapsed_s"], "postprocess": t_post - t_cases,
                     "fmu_check": t_fmu - t_post, "total": time.perf_counter() - t_start},
    }
    _atomic_write_text(out / "campaign.json", json.dumps(summary, indent=1, default=_jsonable))
    log("done", n_computed=run["n_computed"], n_reused=run["n_reused"],
        n_failed=len(run["failed"]), total_s=round(summary["timing_s"]["total"], 3))
    return summary


# --------------------------------------------------------------------------
# command line
# --------------------------------------------------------------------------

def _cmd(args) -> int:
    try:
        if args.check:
            td = args.tuned_dir or Path(args.out).parent / "tune"
            camp = load_campaign(args.campaign or None, quick=args.quick,
                                 aircraft=args.aircraft or None, tuned_dir=td)
            cases = expand_cases(camp)
            counts = {t: sum(1 for c in cases if c.type == t)
                      for t in ("gust", "turbulence", "taxi")}
            print(json.dumps({"campaign": camp.source, "n_cases": len(cases), **counts,
                              "mounts": {m.name: m.source for m in camp.mounts}}, indent=1))
            return 0
        res = run_campaign(args.campaign or None, args.out, quick=args.quick,
                           aircraft=args.aircraft or None, tuned_dir=args.tuned_dir or None,
                           scheduler=args.scheduler or None, workers=args.workers,
                           serial=args.serial, fmu_check=not args.no_fmu_check,
                           batch=args.batch)
    except CampaignError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("\ninterrupted: the finished cases are saved; run the same command again to "
              "compute only the missing ones", file=sys.stderr)
        return 130
    spot = res["fmu_check"] or []
    print(json.dumps({
        "campaign": res["campaign"]["source"], "n_cases": res["n_cases"],
        "n_computed": res["n_computed"], "n_reused": res["n_reused"],
        "n_failed": len(res["failed"]), "executor": res["executor"],
        "report": str(Path(args.out) / "campaign.md"),
        "fmu_check_worst_rel_error": max((r["worst"] for r in spot), default=None),
        "seconds": round(res["timing_s"]["total"], 1)}, indent=1))
    return 1 if res["failed"] or any(not r["passed"] for r in spot) else 0


def _batch_arg(text: str) -> int | None:
    if text == "auto":
        return None
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"{text!r} (allowed: auto or an integer >= 1)")
    return n


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``campaign`` sub-command."""
    p = subparsers.add_parser(
        "campaign", help="load-case campaign on Dask: CS-25 gust/turbulence/taxi envelopes, "
                         "correlated loads, potato plots (resumable)",
        description="Run a load-case campaign (a TOML file, default: the built-in one) on an "
                    "embedded Dask cluster (or --scheduler), writing each case as it finishes; "
                    "a rerun computes only the missing cases.")
    p.add_argument("campaign", nargs="?", default="",
                   help="campaign TOML file (default: the built-in campaign)")
    add_study_arguments(p, "results/campaign", "the campaign's [quick] reduction", mounts=False,
                        processes=False)
    p.add_argument("--scheduler", default="",
                   help="address of an existing Dask scheduler, e.g. tcp://10.0.0.5:8786")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes of the local cluster (default: the cores)")
    p.add_argument("--serial", action="store_true", help="no Dask: run the cases in this process")
    p.add_argument("--batch", type=_batch_arg, default=None, metavar="N|auto",
                   help="cases per Dask task (default auto: up to 16, keeping 8 tasks per "
                        "worker thread; 1: each case a task)")
    p.add_argument("--tuned-dir", default="",
                   help="folder with tuned_<scheme>.json for mounts with tuned = true "
                        "(default: OUT/../tune)")
    p.add_argument("--no-fmu-check", action="store_true", help="skip the FMU spot-check")
    p.add_argument("--check", action="store_true",
                   help="validate the campaign file and print its size; run nothing")
    p.set_defaults(func=_cmd)
    return p
