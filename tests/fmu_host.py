"""Run ``tests/fmu_driver.py`` scenarios on the built FMU in a fresh process.

The process is ``python -I`` started from a temporary folder, so it has not
imported the project; a crash, a hang (timeout) or a non-zero exit is a test
failure with the process's stderr in the message.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

DRIVER = Path(__file__).resolve().parent / "fmu_driver.py"
MARK = "@@EPW-RESULT@@"


BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")


def load_script(name: str, path: str | Path):
    """The project's script at ``path`` (``build_fmu.py``,
    ``reproducible_fmu.py``: top-level files, not in a package) imported as a
    module of its own under ``name``."""
    import importlib.util
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def run_scenario(fmu: str | Path, name: str, timeout: float = 300.0, env: dict | None = None,
                 driver: Path = DRIVER, **args):
    """The JSON result of scenario ``name`` of ``driver`` (default
    ``tests/fmu_driver.py``) with keyword ``args``."""
    with tempfile.TemporaryDirectory(prefix="epw_host_") as cwd:
        # a host's environment: no PYTHONPATH, and BLAS threading left at the
        # libraries' default (tests/conftest.py pins it to 1 for this process)
        e = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", *BLAS_THREADS)}
        if env:
            e.update(env)
        r = subprocess.run([sys.executable, "-I", str(driver), str(Path(fmu).resolve()), name,
                            json.dumps(args)],
                           cwd=cwd, capture_output=True, text=True, timeout=timeout, env=e)
    if r.returncode != 0 or MARK not in r.stdout:
        raise AssertionError(f"scenario {name} exited with {r.returncode}\n--- stderr ---\n"
                             f"{r.stderr[-4000:]}\n--- stdout ---\n{r.stdout[-2000:]}")
    return json.loads(r.stdout.split(MARK, 1)[1])
