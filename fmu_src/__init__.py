"""The FMU's sources, installed with the wheel as the package ``epw_fmu_src``.

This folder (``fmu_src/`` of the repository) holds what ``build_fmu.py``
builds the FMU from: the slave ``EnginePylonWing.py``, the model package
``epw_mmae/`` (installed as its own top-level package), the guard's C source
``guard/epw_guard.c`` and the native FMU's C sources ``native/``.  Nothing
here is imported at run time: ``build_fmu`` finds the files through
:data:`HERE` (``build_fmu.SRC``), in a checkout and in an installed wheel
alike.
"""

from pathlib import Path

HERE = Path(__file__).resolve().parent
