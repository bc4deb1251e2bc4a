"""What a C host needs to run the Python FMU: ``python -m harness host-env``.

pythonfmu's library (behind the FMU's guard) embeds Python without linking
it, so a C host (fmusim, FMUChecker, a simulator's own FMU loader) runs the
Python FMU only with three settings for one Python installation, the one
whose environment has numpy and scipy:

``LD_PRELOAD``
    that interpreter's shared Python library (``libpython3.X.so.1.0``);
``PYTHONHOME``
    its installation (``sys.base_prefix``): without it Python takes the
    standard library beside the first ``python3`` on ``PATH``, often another
    installation's ("No module named '_struct'");
``PYTHONPATH``
    the site-packages folders that hold numpy and scipy (on Python 3.10 also
    ``tomli``).  The FMU brings pythonfmu and the model package itself.

:func:`host_env` finds them for the interpreter running it (a venv or not);
the command prints them as shell ``export`` lines, so that::

    ( eval "$(python -m harness host-env)" && fmusim ... EnginePylonWing.fmu )

runs a host with them (in a subshell: ``LD_PRELOAD`` applies to every
program started with it), or as a JSON object with ``--json``.  Linux only:
on Windows the equivalent is the folder of ``python3.dll`` on ``PATH`` and
``PYTHONPATH``, which the command states instead (pythonfmu ships no macOS
binary).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import shlex
import sys
import sysconfig
from collections.abc import Mapping, Sequence
from pathlib import Path

__all__ = ["DEPENDENCIES", "HostEnvError", "format_exports", "host_env", "register",
           "shared_libpython"]

# what the FMU imports from the host's environment (the rest ships in the FMU)
DEPENDENCIES = ("numpy", "scipy") + (("tomli",) if sys.version_info < (3, 11) else ())
# the variables, in the order printed
VARIABLES = ("LD_PRELOAD", "PYTHONHOME", "PYTHONPATH")
HINT = "run it with the Python of the venv that has the FMU's dependencies"


class HostEnvError(RuntimeError):
    """This interpreter cannot give a C host the Python FMU's settings; the
    message says why and what to do."""


def _python() -> str:
    return f"{sys.executable} (Python {sys.version.split()[0]})"


def shared_libpython(config: Mapping | None = None) -> Path:
    """The shared Python library of the running interpreter.

    Parameters
    ----------
    config : mapping, optional
        sysconfig's configuration variables (default: the interpreter's own,
        ``sysconfig.get_config_vars()``); used: ``Py_ENABLE_SHARED``,
        ``INSTSONAME``, ``LDLIBRARY``, ``LIBDIR``, ``MULTIARCH``.

    Returns
    -------
    pathlib.Path
        The absolute path of ``libpython3.X.so.1.0`` (its ``INSTSONAME``, or
        the ``LDLIBRARY``), looked for in ``LIBDIR`` (with ``MULTIARCH``)
        and in ``sys.base_prefix/lib`` (an installation moved after its
        build).

    Raises
    ------
    HostEnvError
        The interpreter is linked statically (no shared library to preload),
        or its shared library is not installed; the message names the
        folders looked in and how to get one.
    """
    cfg = sysconfig.get_config_vars() if config is None else config
    if not cfg.get("Py_ENABLE_SHARED"):
        raise HostEnvError(
            f"{_python()} is linked statically (sysconfig: Py_ENABLE_SHARED = "
            f"{cfg.get('Py_ENABLE_SHARED')!r}): it has no shared Python library for a C host to "
            "preload.  Make the venv from a Python built with --enable-shared (pyenv: "
            "PYTHON_CONFIGURE_OPTS=--enable-shared pyenv install 3.X.Y; from source: "
            "./configure --enable-shared; Debian/Ubuntu: the system python3 with its "
            "libpython3.X package), install the FMU's dependencies there and run "
            "host-env with it")
    names = []
    for key in ("INSTSONAME", "LDLIBRARY"):
        name = str(cfg.get(key) or "")
        if ".so" in name and name not in names:
            names.append(name)
    dirs = []
    libdir = str(cfg.get("LIBDIR") or "")
    if libdir:
        dirs.append(Path(libdir))
        if cfg.get("MULTIARCH"):
            dirs.append(Path(libdir) / str(cfg["MULTIARCH"]))
    dirs.append(Path(sys.base_prefix) / "lib")
    for d in dirs:
        for name in names:
            if (d / name).is_file():
                return (d / name).absolute()
    looked = ", ".join(str(d / n) for d in dirs for n in names) or "(sysconfig names none)"
    raise HostEnvError(
        f"the shared Python library of {_python()} is not installed: looked for {looked}.  "
        "Debian/Ubuntu: apt-get install libpython3.X (X of this Python); otherwise make the "
        "venv from a Python built with --enable-shared")


def _site_dirs(modules: Sequence[str]) -> list[str]:
    """The folders the running interpreter imports ``modules`` from, in that
    order, each once."""
    dirs, missing = [], []
    for name in modules:
        spec = importlib.util.find_spec(name)
        if spec is None:
            missing.append(name)
            continue
        if spec.submodule_search_locations:
            where = Path(next(iter(spec.submodule_search_locations))).parent
        else:
            where = Path(spec.origin).parent
        if str(where) not in dirs:
            dirs.append(str(where))
    if missing:
        raise HostEnvError(
            f"{', '.join(missing)} {'is' if len(missing) == 1 else 'are'} not installed for "
            f"{_python()}: the FMU imports {', '.join(DEPENDENCIES)} from the host's Python.  "
            f"Install them there (python -m pip install {' '.join(missing)}), or {HINT}")
    return dirs


def host_env(modules: Sequence[str] = DEPENDENCIES,
             config: Mapping | None = None) -> dict[str, str]:
    """The settings a C host needs to run the Python FMU with the running
    interpreter.

    Parameters
    ----------
    modules : sequence of str
        The packages the FMU imports from the host's environment (default
        :data:`DEPENDENCIES`: numpy, scipy, and tomli on Python 3.10).
    config : mapping, optional
        sysconfig's variables (default: the interpreter's own); see
        :func:`shared_libpython`.

    Returns
    -------
    dict
        ``LD_PRELOAD``: the interpreter's shared Python library (absolute
        path); ``PYTHONHOME``: its installation, ``sys.base_prefix`` (with
        ``:sys.base_exec_prefix`` where that differs); ``PYTHONPATH``: the
        folders that hold ``modules``, joined with ``:``.

    Raises
    ------
    HostEnvError
        Not on Linux (the message gives the Windows equivalent), no shared
        Python library, or a package of ``modules`` not installed.
    """
    if sys.platform == "win32":
        try:
            path = ";".join(_site_dirs(modules))
        except HostEnvError:
            path = "the Lib\\site-packages folder that has numpy and scipy"
        raise HostEnvError(
            "host-env prints the settings of a Linux C host; on Windows a C host needs the "
            f"folder of python3.dll of this Python on PATH ({sys.base_prefix}) and "
            f"PYTHONPATH={path}: set them for the host yourself")
    if not sys.platform.startswith("linux"):
        raise HostEnvError(f"the Python FMU has no binary for {sys.platform} (pythonfmu 0.7.0 "
                           "ships linux64 and win64): a C host there cannot run it")
    home = sys.base_prefix
    if sys.base_exec_prefix != sys.base_prefix:
        home = f"{sys.base_prefix}:{sys.base_exec_prefix}"
    return {"LD_PRELOAD": str(shared_libpython(config)), "PYTHONHOME": home,
            "PYTHONPATH": ":".join(_site_dirs(modules))}


def format_exports(env: Mapping[str, str]) -> str:
    """``env`` as shell ``export NAME=value`` lines (quoted), for ``eval``."""
    return "\n".join(f"export {k}={shlex.quote(str(env[k]))}" for k in VARIABLES if k in env)


def _cmd(args) -> int:
    try:
        env = host_env()
    except HostEnvError as exc:
        print(f"error: host-env: {exc}", file=sys.stderr)
        return 1
    if args.json:
        json.dump(env, sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        print(f"# the Python FMU in a C host, with {_python()}")
        print(format_exports(env))
    return 0


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``host-env`` sub-command."""
    p = subparsers.add_parser(
        "host-env", help="LD_PRELOAD, PYTHONHOME and PYTHONPATH a C host needs to run the "
                         "Python FMU with this interpreter",
        description="Print the settings a C host (fmusim, FMUChecker, ...) needs to run the "
                    "Python FMU with this interpreter, as shell export lines: "
                    "( eval \"$(python -m harness host-env)\" && HOST ... ).  Exit status 1, "
                    "with the reason, when this interpreter cannot (statically linked, numpy "
                    "or scipy not installed, not Linux).")
    p.add_argument("--json", action="store_true",
                   help="print a JSON object with LD_PRELOAD, PYTHONHOME and PYTHONPATH")
    p.set_defaults(func=_cmd)
    return p
