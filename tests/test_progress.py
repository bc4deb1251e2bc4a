"""Progress of a stage (issue 23, item 6): a bar on a terminal, one line per
stage with its time in a log or a pipe, never carriage-return redraws there."""

from __future__ import annotations

import io
import subprocess
import sys

from harness.progress import PROGRESS_ENV, progress


class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_a_log_gets_one_line_per_stage(monkeypatch):
    monkeypatch.delenv(PROGRESS_ENV, raising=False)
    log = io.StringIO()
    assert [x for x in progress(range(5), desc="grid", unit="point", file=log)] == list(range(5))
    with progress(total=3, desc="cases", unit="case", file=log) as bar:
        for _ in range(3):
            bar.update()
    lines = log.getvalue().splitlines()
    assert len(lines) == 2 and "\r" not in log.getvalue()
    assert lines[0].startswith("grid: 5/5 points in ") and lines[0].endswith(" s")
    assert lines[1].startswith("cases: 3/3 cases in ")


def test_a_terminal_gets_the_bar_and_the_variable_chooses(monkeypatch):
    monkeypatch.delenv(PROGRESS_ENV, raising=False)
    tty = _Tty()
    list(progress(range(3), desc="grid", file=tty, mininterval=0))
    assert "\r" in tty.getvalue()                    # tqdm's redraws
    monkeypatch.setenv(PROGRESS_ENV, "lines")
    tty = _Tty()
    list(progress(range(3), desc="grid", file=tty))
    assert tty.getvalue().count("\n") == 1 and "\r" not in tty.getvalue()
    monkeypatch.setenv(PROGRESS_ENV, "off")
    log = io.StringIO()
    list(progress(range(3), desc="grid", file=log))
    assert log.getvalue() == ""
    # disabled (a stage too short to show) says nothing either way
    monkeypatch.delenv(PROGRESS_ENV)
    log = io.StringIO()
    list(progress(range(3), desc="grid", file=log, disable=True))
    assert log.getvalue() == ""


def test_the_harness_log_has_no_bar_redraws(tmp_path):
    """A command whose stderr is a file: its stage lines, no carriage returns."""
    r = subprocess.run([sys.executable, "-m", "harness", "flutter", "--v-max", "40", "--dv",
                        "20", "--original-only"], capture_output=True, text=True, timeout=600,
                       cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "\r" not in r.stderr
    assert any(ln.startswith("flutter: 1/1 schemes in ") for ln in r.stderr.splitlines()), r.stderr
