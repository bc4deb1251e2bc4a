"""Without the Nastran extra (the main environment): the Nastran commands
say how to install it and exit with status 2 (bad input), never a traceback."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.skipif(importlib.util.find_spec("pyNastran") is not None,
                    reason="pyNastran installed: tests/test_nastran.py covers the commands")
@pytest.mark.parametrize("argv", [["modes", "--nastran", "deck.bdf", "--json"],
                                  ["export-nastran", "--out", "nastran"]])
def test_nastran_commands_without_pynastran(argv, tmp_path):
    r = subprocess.run([sys.executable, "-m", "harness", *argv], capture_output=True,
                       text=True, cwd=tmp_path, env=None)
    assert r.returncode == 2, r.stderr
    assert "pyNastran is not installed" in r.stderr and "[nastran,test]" in r.stderr
    assert "Traceback" not in r.stderr
