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


def test_the_modal_file_reads_with_numpy_alone(tmp_path):
    """The neutral file the deck's modes come in: written from any model
    and modes with the attributes named, read and validated with numpy only
    (the main environment; phase B reads it there)."""
    from types import SimpleNamespace

    import numpy as np
    from epw_mmae.datafile import InputError
    from epw_mmae.nastran.modal_file import read_modal_file, write_modal_file

    g, n = 3, 2
    red = SimpleNamespace(wtmass=1.0, grid_ids=np.array([1, 5, 9]), xyz=np.zeros((g, 3)),
                          cd_frames=np.tile(np.eye(3), (g, 1, 1)), not_used=["AERO"])
    modes = SimpleNamespace(f_hz=np.array([0.0, 2.5]), rigid=np.array([True, False]),
                            gen_mass=np.array([10.0, 3.0]), gen_stiffness=np.array([0.0, 7.4]),
                            phi_basic=np.ones((g, 6, n)))
    p = write_modal_file(tmp_path / "m.npz", red, modes, units="SI", source="x.bdf")
    d = read_modal_file(p)
    assert list(d["grid_id"]) == [1, 5, 9] and str(d["units"]) == "SI"
    with pytest.raises(ValueError, match="units"):
        write_modal_file(tmp_path / "u.npz", red, modes, units="imperial")
    modes.f_hz = np.array([2.5, 0.0])
    with pytest.raises(InputError, match="f_hz"):
        write_modal_file(tmp_path / "b.npz", red, modes, units="SI")
