"""The regression kit: a suite of scenarios run on an FMU, each output
compared with its reference CSV inside a tube.

- :mod:`.tube`      the comparison (the band, written out there)
- :mod:`.scenario`  the scenario file, its inputs, the reference CSV, the manifest
- :mod:`.run`       running a suite (skips when the FMU cannot run a scenario), ``--update``
- :mod:`.report`    JUnit XML, the markdown report, the PNGs
- :mod:`.command`   ``python -m harness regress FMU --suite DIR [--update] [--out DIR]``

From pytest, one scenario per test::

    from harness.regress import SHIPPED_SUITE, check

    def test_flight():
        check("dist/EnginePylonWing.fmu", SHIPPED_SUITE / "flight.toml")

:func:`check` raises :class:`RegressionFailure` (an AssertionError) with the
report of the scenario when an output leaves its tube, ``unittest.SkipTest``
(a skip in pytest) when the FMU cannot run the scenario, and
:class:`ScenarioError` when the scenario cannot run at all.
"""

from __future__ import annotations

import os
import unittest
from pathlib import Path

from .command import register
from .report import plot_signal
from .run import (
    FmuInfo,
    ScenarioResult,
    SuiteResult,
    fmu_info,
    run_scenario,
    run_suite,
    update_suite,
)
from .scenario import (
    Scenario,
    ScenarioError,
    read_manifest,
    read_reference,
    read_scenario,
    suite_scenarios,
)
from .tube import SignalComparison, Tolerance, compare, tube

__all__ = ["SHIPPED_SUITE", "FmuInfo", "RegressionFailure", "Scenario", "ScenarioError",
           "ScenarioResult", "SignalComparison", "SuiteResult", "Tolerance", "check", "compare",
           "fmu_info", "read_scenario", "register", "run_scenario", "run_suite", "scenarios",
           "tube", "update_suite"]

#: the project's own suite (package data): flight, taxi and mount-change scenarios
SHIPPED_SUITE = Path(__file__).resolve().parents[1] / "data" / "regression"


def scenarios(suite: str | os.PathLike = SHIPPED_SUITE) -> list[Path]:
    """The scenario files of a suite's folder, sorted (for ``pytest.mark.parametrize``)."""
    return suite_scenarios(suite)


class RegressionFailure(AssertionError):
    """A scenario whose outputs left their tube (or that the FMU refused);
    ``result`` is its :class:`ScenarioResult`, the message its report."""

    def __init__(self, result: ScenarioResult, text: str):
        self.result = result
        super().__init__(text)


def check(fmu: str | os.PathLike, scenario: str | os.PathLike,
          plots: str | os.PathLike | None = None) -> ScenarioResult:
    """Run one scenario (a TOML file of a suite's folder, with its reference
    and the folder's references.json) on the FMU; returns the result when
    every output is inside its tube.

    Raises
    ------
    RegressionFailure
        An output outside its tube, or the FMU refused the run: the message
        is the scenario's report (one line per output); ``plots``: a folder
        for a PNG per failing signal.
    unittest.SkipTest
        The FMU cannot run the scenario (a native FMU fixed for another
        configuration), with the reason.
    ScenarioError
        The scenario cannot run: a bad file, a missing or changed reference,
        an FMU that does not load.
    """
    sc = read_scenario(scenario)
    ref = read_reference(sc, read_manifest(sc.path.parent))
    r = run_scenario(fmu_info(fmu), sc, ref)
    if r.status == "skipped":
        raise unittest.SkipTest(f"regression scenario {sc.name}: {r.reason}")
    if r.status in ("failed", "error"):
        if plots is not None:
            for o in r.outputs:
                if o.status == "failed" and o.comparison is not None:
                    o.plot = plot_signal(o, r, Path(plots) / f"{sc.name}--{o.name}.png")
        lines = [f"regression scenario {sc.name} ({sc.path}) {r.status} on {Path(fmu).name}:"]
        if r.reason:
            lines += ["  the FMU refused the run: " + r.reason.replace("\n", "\n    ")]
        lines += [f"  {o.status.upper():7s} {o.message}" for o in r.outputs
                  if o.status != "error"]
        lines += [f"  plot: {o.plot}" for o in r.outputs if o.plot]
        raise RegressionFailure(r, "\n".join(lines))
    return r
