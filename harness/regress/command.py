"""``python -m harness regress FMU --suite DIR [--update] [--out DIR]``.

Runs every scenario of the suite's folder on the FMU and compares each
output with its reference in a tube (:mod:`harness.regress.tube`); writes
``OUT/junit.xml``, ``OUT/report.md`` and a PNG per failing signal into
``OUT/plots/``; prints a JSON summary on stdout.  Exit status: 0 every
output passed (skipped scenarios named with their reason), 1 any output
failed or the FMU refused a run, 2 the suite cannot run (a bad scenario
file, a missing or changed reference, an FMU that does not load, or one that
can run none of the scenarios: nothing written then).

``--update`` rewrites the references from the FMU instead (every scenario
must run on it) and records the FMU's SHA-256, version and the date in
``DIR/references.json``; its summary's ``changes`` give each output's
max |Δ| / peak against the references it replaced (the changelog's
Results).  Results that leave the old tubes need a new version: under the
references' own version nothing is written.
"""

from __future__ import annotations

import argparse
import sys

from ..cli import print_summary
from .report import write_reports
from .run import ScenarioResult, run_suite, update_suite
from .scenario import ScenarioError

__all__ = ["register"]


def _progress(r: ScenarioResult) -> None:
    c = r.counts()
    extra = f": {r.reason}" if r.status == "skipped" else ""
    print(f"regress: {r.scenario.name}: {r.status} ({c['passed']} passed, {c['failed']} failed, "
          f"{c['error']} errors, {c['skipped']} skipped; {r.seconds:.1f} s){extra}",
          file=sys.stderr, flush=True)


def _summary(res, files) -> dict:
    c = res.counts()
    return {
        "suite": str(res.suite), "fmu": str(res.fmu.path), "fmu_sha256": res.fmu.sha256,
        "fmu_version": res.fmu.version, "status": "passed" if res.ok else "failed", **c,
        "scenarios": {s.scenario.name: {
            "status": s.status, "seconds": round(s.seconds, 3),
            **({"reason": s.reason} if s.reason else {}),
            "outputs": {o.name: {"status": o.status,
                                 **({"max_abs_dev": o.comparison.max_abs_dev,
                                     "rel_dev": o.comparison.rel_dev,
                                     "half_width": o.comparison.half_width}
                                    if o.comparison else {})}
                        for o in s.outputs}}
            for s in res.scenarios},
        "files": files, "seconds": round(res.seconds, 2)}


def _cmd(args) -> int:
    if args.update:
        man = update_suite(args.fmu_file, args.suite, progress=lambda sc, dt: print(
            f"regress: {sc.name}: run ({dt:.1f} s)", file=sys.stderr, flush=True))
        # changes: max |Δ| / peak of each output against the references replaced
        return print_summary({"suite": args.suite, "updated": sorted(man["references"]),
                              "fmu": man["fmu"], "model_version": man["model_version"],
                              "date": man["date"], "changes": man["changes"]})
    res = run_suite(args.fmu_file, args.suite, progress=_progress)
    files = write_reports(res, args.out)
    c = res.counts()
    print_summary(_summary(res, files))
    if c["passed"] + c["failed"] + c["error"] == 0:
        # every scenario skipped by the FMU's own refusal (run_suite refuses the
        # ones it can tell beforehand): nothing was compared, not a pass
        raise ScenarioError([f"the FMU {res.fmu.path.name} ran none of the suite's "
                             f"{len(res.scenarios)} scenarios (" + "; ".join(
                                 f"{s.scenario.name}: {s.reason}" for s in res.scenarios) + ")"],
                            f"suite {args.suite!r}")
    return 0 if res.ok else 1


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``regress`` sub-command."""
    p = subparsers.add_parser(
        "regress", help="regression suite: every scenario's outputs against its reference "
                        "CSV in a tube (JUnit XML, markdown report, PNGs)",
        description="Run a suite of scenarios (a TOML file each, with its reference CSV and "
                    "the suite's references.json) on an FMU and compare every output with its "
                    "reference inside a tube of max(abs, rel x peak |y_ref|). Exit status 0: "
                    "all passed (skips named); 1: a failure; 2: the suite cannot run.")
    p.add_argument("fmu_file", metavar="FMU", help="the FMU to check (Python or native)")
    p.add_argument("--suite", required=True, metavar="DIR",
                   help="the suite's folder (the project's: harness/data/regression)")
    p.add_argument("--update", action="store_true",
                   help="rewrite the references from this FMU and record it in "
                        "DIR/references.json (instead of comparing)")
    p.add_argument("--out", default="results/regress",
                   help="folder of junit.xml, report.md and plots/ (default: results/regress)")
    # the FMU is the positional argument: no --fmu of the studies
    p.set_defaults(func=_cmd, fmu_positional=True)
    return p
