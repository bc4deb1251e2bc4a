"""What a suite's run leaves behind: JUnit XML (CI dashboards), a markdown
report, and a PNG per failing signal (the reference, its tube, the result,
and the deviation against the band).

JUnit layout: one ``<testsuite>`` per scenario (``name`` = the suite's folder
and the scenario), one ``<testcase>`` per output (``classname`` =
``regress.<suite>.<scenario>``, ``name`` = the output), with ``<failure>``
(outside the tube), ``<error>`` (the FMU refused the run) or ``<skipped>``
(the FMU cannot run the scenario, with the reason); the counts on every
``<testsuite>`` and on the ``<testsuites>`` root; the FMU and the
reference's FMU as properties.
"""

from __future__ import annotations

import re
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np

from .run import OutputResult, ScenarioResult, SuiteResult
from .tube import tube

__all__ = ["junit_xml", "markdown_report", "plot_signal", "scenario_text", "write_reports"]


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name)


def _counts_attrs(c: dict, seconds: float) -> dict:
    return {"tests": str(sum(c.values())), "failures": str(c["failed"]),
            "errors": str(c["error"]), "skipped": str(c["skipped"]), "time": f"{seconds:.3f}"}


def junit_xml(res: SuiteResult) -> bytes:
    """The suite's result as JUnit XML (module notes)."""
    suite = res.suite.name
    root = ET.Element("testsuites", {"name": f"regress {suite}",
                                     **_counts_attrs(res.counts(), res.seconds)})
    for s in res.scenarios:
        ts = ET.SubElement(root, "testsuite", {"name": f"{suite}.{s.scenario.name}",
                                               "timestamp": res.started,
                                               **_counts_attrs(s.counts(), s.seconds)})
        props = ET.SubElement(ts, "properties")
        for k, v in (("scenario", str(s.scenario.path)), ("fmu", str(res.fmu.path)),
                     ("fmu_sha256", res.fmu.sha256), ("fmu_version", res.fmu.version),
                     ("reference_fmu_sha256", res.manifest["fmu"].get("sha256", "")),
                     ("reference_model_version", res.manifest.get("model_version", ""))):
            ET.SubElement(props, "property", {"name": k, "value": v})
        per = s.seconds / max(1, len(s.outputs))
        for o in s.outputs:
            tc = ET.SubElement(ts, "testcase", {"classname": f"regress.{suite}.{s.scenario.name}",
                                                "name": o.name, "time": f"{per:.3f}"})
            first = o.message.splitlines()[0] if o.message else o.status
            if o.comparison is not None:
                first = o.comparison.short()
            if o.status == "failed":
                el = ET.SubElement(tc, "failure", {"message": first, "type": "OutsideTube"
                                                   if o.comparison else "InterfaceChanged"})
                el.text = o.message + (f"\nplot: {o.plot}" if o.plot else "")
            elif o.status == "error":
                el = ET.SubElement(tc, "error", {"message": first, "type": "FmuRunError"})
                el.text = o.message
            elif o.status == "skipped":
                ET.SubElement(tc, "skipped", {"message": o.message})
    ET.indent(root)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True) + b"\n"


def _g(x, fmt=".3g") -> str:
    return "" if x is None else format(x, fmt)


def scenario_text(s: ScenarioResult, plots: bool = True) -> str:
    """One scenario's section of the markdown report."""
    sc = s.scenario
    lines = [f"## {sc.name}: {s.status.upper()}", ""]
    if sc.description:
        lines += [sc.description, ""]
    lines += [(f"`{sc.path.name}` against `{sc.reference.name}`; {sc.stop_time:g} s in steps "
               f"of {sc.step:g} s; run {s.seconds:.2f} s."), ""]
    if s.status == "skipped":
        return "\n".join(lines + [f"Skipped: {s.reason}", ""])
    if s.status == "error" and s.reason:
        lines += ["The FMU refused the run:", "", "```", s.reason, "```", ""]
    lines += ["| output | status | max \\|Δ\\| | of peak | peak \\|y_ref\\| | band ± | tolerance "
              "| outside | first [s] |" + (" plot |" if plots else ""),
              "|---|---|---|---|---|---|---|---|---|" + ("---|" if plots else "")]
    for o in s.outputs:
        c = o.comparison
        u = f" {o.unit}" if o.unit and o.unit != "1" else ""
        if c is None:
            row = [f"`{o.name}`", o.status, "", "", "", "", "", "", ""]
        else:
            row = [f"`{o.name}`", o.status, f"{c.max_abs_dev:.3g}{u}", f"{c.rel_dev:.2e}",
                   f"{c.peak_ref:.4g}{u}", f"{c.half_width:.3g}{u}", c.tolerance.describe(),
                   f"{c.n_outside}/{c.n_samples}", _g(c.first_outside_time, "g")]
        if plots:
            row.append(f"[png]({o.plot.parent.name}/{o.plot.name})" if o.plot else "")
        lines.append("| " + " | ".join(row) + " |")
    notes = [o for o in s.outputs if o.status == "failed" and o.comparison is None]
    if notes:
        lines += [""] + [f"- {o.message}" for o in notes]
    return "\n".join(lines + [""])


def markdown_report(res: SuiteResult) -> str:
    """The suite's result as a markdown report."""
    c = res.counts()
    man = res.manifest
    verdict = "PASSED" if res.ok else "FAILED"
    lines = [f"# Regression suite `{res.suite.name}`: {verdict}", "",
             (f"- FMU: `{res.fmu.path}` ({res.fmu.model_identifier}, version "
              f"{res.fmu.version}, SHA-256 `{res.fmu.sha256[:16]}…`)"),
             (f"- references: made by {man['fmu'].get('model_identifier', '?')} version "
              f"{man.get('model_version', '?')} (SHA-256 "
              f"`{man['fmu'].get('sha256', '')[:16]}…`) on {man.get('date', '?')}"),
             (f"- outputs: {c['passed']} passed, {c['failed']} failed, {c['error']} errors, "
              f"{c['skipped']} skipped, in {len(res.scenarios)} scenarios; {res.seconds:.1f} s "
              f"({res.started})"),
             ("- tube: each sample within max(abs, rel × peak |y_ref|) of the reference's "
              "running min/max over ±samples (`harness.regress.tube`)"), ""]
    for s in res.scenarios:
        lines.append(scenario_text(s))
    return "\n".join(lines)


def plot_signal(o: OutputResult, s: ScenarioResult, path: Path) -> Path:
    """A PNG of one signal: the reference, its tube and the result above,
    the deviation against the band below."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    c = o.comparison
    lower, upper, _ = tube(o.y_ref, c.tolerance)
    u = f" [{o.unit}]" if o.unit else ""
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True,
                                 gridspec_kw={"height_ratios": [3, 2]})
    a1.fill_between(o.t, lower, upper, color="tab:green", alpha=0.25, lw=0, label="tube")
    a1.plot(o.t, o.y_ref, color="tab:green", lw=1.0, label="reference")
    a1.plot(o.t, o.y, color="tab:red", lw=1.0, ls="--", label="result")
    out = (o.y < lower) | (o.y > upper) | np.isnan(o.y)
    if out.any():
        a1.plot(o.t[out], o.y[out], "x", color="tab:red", ms=3, label="outside")
    a1.set_ylabel(o.name + u)
    a1.legend(loc="best", fontsize=8)
    a1.set_title(f"{s.scenario.name}: {o.name}: {c.n_outside} of {c.n_samples} samples outside "
                 f"(max |Δ| {c.rel_dev:.3g} of the peak)", fontsize=10)
    a2.fill_between(o.t, lower - o.y_ref, upper - o.y_ref, color="tab:green", alpha=0.25, lw=0,
                    label="band")
    a2.plot(o.t, o.y - o.y_ref, color="tab:red", lw=1.0, label="result − reference")
    a2.set_xlabel("t [s]")
    a2.set_ylabel("Δ" + u)
    a2.legend(loc="best", fontsize=8)
    for a in (a1, a2):
        a.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def write_reports(res: SuiteResult, out: str | Path) -> dict:
    """``out/junit.xml``, ``out/report.md`` and ``out/plots/<scenario>--<output>.png``
    for every failing signal; returns {kind: path}."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for old in (out / "plots").glob("*--*.png"):    # a previous run's: not this one's failures
        old.unlink()
    plots = []
    for s in res.scenarios:
        for o in s.outputs:
            if o.status == "failed" and o.comparison is not None:
                o.plot = plot_signal(o, s, out / "plots" /
                                     f"{_safe(s.scenario.name)}--{_safe(o.name)}.png")
                plots.append(o.plot)
    junit = out / "junit.xml"
    junit.write_bytes(junit_xml(res))
    md = out / "report.md"
    md.write_text(markdown_report(res), encoding="utf-8")
    return {"junit": str(junit), "report": str(md), "plots": [str(p) for p in plots]}
