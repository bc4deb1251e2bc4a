"""Command line of the harnesses: ``python -m harness <command> ...``.

Each study module registers its own sub-command through a
``register(subparsers)`` function that sets ``func`` to a callable taking
the parsed arguments and returning an exit code.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import sys
import traceback
from pathlib import Path

from epw_mmae.datafile import InputError

from .cli import add_aircraft_argument, add_atmosphere_arguments, atmosphere

# study modules with a register(subparsers) function, in the order of --help
STUDY_MODULES = ("studies.tune", "studies.gust", "studies.afc", "studies.taxi",
                 "studies.turbulence", "studies.fatigue", "studies.report", "campaign",
                 "regress", "ssp")


def _cmd_modes(args) -> int:
    if args.nastran:
        # the deck's in-vacuo modes: the Nastran environment (pyNastran), no FMU runner
        from epw_mmae.nastran.__main__ import run

        if args.aircraft:
            raise InputError([("--aircraft: not allowed with --nastran (--nastran prints the "
                               "deck's own modes; for the coupled modes write them with --out "
                               "FILE.npz and name that file in the aircraft file's [airframe] "
                               "table, modal_file = \"FILE.npz\", see docs/user/nastran.md)")],
                             "the command line")

        return run(args.nastran, args.json, args.modes, args.out, args.units, args.eigenvectors)
    if args.eigenvectors:
        raise InputError([("--eigenvectors: needs --nastran DECK (the deck gives the grids, "
                           "the constraints and the K and M the vectors are checked against)")],
                         "the command line")
    from .studies.modes import format_table, mode_table

    rows = mode_table(args.aircraft or None, f_max_hz=args.f_max, case=args.case)
    if args.json:
        json.dump(rows, sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        print(format_table(rows))
    return 0


def _cmd_export_nastran(args) -> int:
    from epw_mmae.nastran.export import export_aircraft

    path = export_aircraft(args.aircraft or None, args.out, case=args.case)
    json.dump({"deck": str(path)}, sys.stdout)
    sys.stdout.write("\n")
    return 0


def _cmd_export_modal(args) -> int:
    """The beam builder's airframe as modal data and an aircraft file naming it."""
    from epw_mmae.aircraft import example_path, load_aircraft
    from epw_mmae.modal_data import write_modal_data
    from epw_mmae.structure.beam_modal import airframe_table, beam_modal_data, table_toml

    src = Path(args.aircraft) if args.aircraft else example_path()
    ac = load_aircraft(args.aircraft or None)
    if ac.airframe is not None:
        raise InputError([(f"--aircraft: {str(src)!r} has an [airframe] table already "
                           "(allowed: an aircraft of the beam builder)")], "the command line")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    n_modes = None if args.modes is None else ("all" if args.modes == "all" else int(args.modes))
    npz = write_modal_data(out / "airframe.npz", beam_modal_data(ac, n_modes))
    toml = out / "aircraft.toml"
    toml.write_text(src.read_text(encoding="utf-8").rstrip() + "\n\n"
                    + table_toml(airframe_table(ac, npz.name)), encoding="utf-8")
    json.dump({"modal_file": str(npz), "aircraft": str(toml)}, sys.stdout)
    sys.stdout.write("\n")
    return 0


def _modes_count(v: str) -> str:
    """``--modes`` of export-modal: a count >= 1 or ``all``."""
    if v == "all" or (v.isdigit() and int(v) >= 1):
        return v
    raise argparse.ArgumentTypeError(f"{v!r} is not allowed (allowed: an integer >= 1, or all)")


def _cmd_flutter(args) -> int:
    from .studies.flutter import flutter_study, format_summary, plot_vg

    rho, a_inf = atmosphere(args)
    res = flutter_study(args.aircraft or None, v_max=args.v_max, dv=args.dv, rho=rho, a_inf=a_inf,
                        f_max_hz=args.f_max, progress=not args.json,
                        **({"schemes": ("original",)} if args.original_only else {}))
    if args.plot:
        plot_vg(res, args.plot)
    if args.json:
        json.dump({s: r.as_dict() for s, r in res.items()}, sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        print(format_summary(res, args.v_max))
    return 0


#: commands a module registers alone: ``python -m harness COMMAND`` builds only its
#: parser (the other studies' imports, scipy.signal among them, cost about a second)
_OWN_MODULE = {"campaign": "campaign"}


def _command_of(argv) -> str | None:
    """The command named on the command line (its first word not an option)."""
    args = sys.argv[1:] if argv is None else list(argv)
    return next((a for a in args if not a.startswith("-")), None)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The command line's parser: every command, or only ``command`` when a
    module registers it alone (:data:`_OWN_MODULE`)."""
    p = argparse.ArgumentParser(prog="python -m harness",
                                description="EnginePylonWing studies and tools")
    _add_debug_argument(p, top=True)
    sub = p.add_subparsers(dest="command", required=True)
    if command in _OWN_MODULE:
        _register(sub, _OWN_MODULE[command])
        for cmd in sub.choices.values():
            _add_debug_argument(cmd)
        return p
    m = sub.add_parser("modes", help="coupled-mode table: original mount and the released schemes")
    add_aircraft_argument(m)
    m.add_argument("--json", action="store_true", help="print a JSON list of modes")
    m.add_argument("--f-max", type=float, default=12.0, help="highest frequency listed [Hz]")
    m.add_argument("--case", choices=("flight", "ground"), default="flight")
    m.add_argument("--nastran", default="", metavar="DECK",
                   help="a Nastran bulk-data deck: its in-vacuo modes (pip extra [nastran])")
    from epw_mmae.nastran.__main__ import add_arguments as nastran_arguments
    nastran_arguments(m, deck_flag=True)
    m.set_defaults(func=_cmd_modes)
    x = sub.add_parser("export-nastran", help="the beam builder's airframe as a Nastran stick "
                       "deck (pip extra [nastran])")
    add_aircraft_argument(x)
    x.add_argument("--out", default="nastran", help="output folder (default: nastran)")
    x.add_argument("--case", choices=("flight", "ground"), default="flight")
    x.set_defaults(func=_cmd_export_nastran)
    e = sub.add_parser("export-modal", help="the beam builder's airframe as modal data "
                       "(airframe.npz) and an aircraft file whose [airframe] names it")
    add_aircraft_argument(e)
    e.add_argument("--out", default="airframe", help="output folder (default: airframe)")
    e.add_argument("--modes", default=None, metavar="N|all", type=_modes_count,
                   help="elastic modes written (default: the aircraft's n_modes; all: every "
                        "mode of the independent DOFs, the complete basis)")
    e.set_defaults(func=_cmd_export_modal)
    f = sub.add_parser("flutter", help="V-g/V-f sweep: flutter and divergence speed per scheme "
                       "(constant altitude: rho and the speed of sound fixed, M = V / a)")
    add_aircraft_argument(f)
    f.add_argument("--v-max", type=float, default=250.0, help="highest airspeed [m/s]")
    f.add_argument("--dv", type=float, default=5.0, help="speed step [m/s]")
    add_atmosphere_arguments(f)
    f.add_argument("--f-max", type=float, default=12.0, help="highest tone tracked [Hz]")
    f.add_argument("--original-only", action="store_true",
                   help="only the aircraft file's mount (e.g. a clean wing)")
    f.add_argument("--json", action="store_true", help="print the results as JSON")
    f.add_argument("--plot", default="", help="write V-g/V-f diagrams to this PNG")
    f.set_defaults(func=_cmd_flutter)
    # runs no FMU: registered here, without --fmu
    from . import host_env
    from .studies import trim as trim_study
    host_env.register(sub)
    trim_study.register(sub)
    for name in STUDY_MODULES:
        _register(sub, name)
    for cmd in sub.choices.values():
        _add_debug_argument(cmd)
    return p


def _register(sub, name: str) -> None:
    """The commands of ``harness.<name>`` (a study module not written yet: none)."""
    try:
        mod = importlib.import_module(f"harness.{name}")
    except ModuleNotFoundError as exc:
        if exc.name == f"harness.{name}":
            return  # not written yet
        raise
    before = set(sub.choices)
    mod.register(sub)
    for cmd in set(sub.choices) - before:
        if not sub.choices[cmd].get_default("fmu_positional"):   # its FMU is an argument
            _add_fmu_argument(sub.choices[cmd])


def _add_fmu_argument(p: argparse.ArgumentParser) -> None:
    """``--fmu PATH`` on a command that runs the FMU (unless it has its own)."""
    try:
        p.add_argument("--fmu", default=None, metavar="PATH",
                       help="the FMU to run (default: dist/EnginePylonWing.fmu, built when "
                            "missing or stale: dist/ of the checkout, ./dist when installed)")
    except argparse.ArgumentError:
        pass


#: exit statuses: bad input (an argument, a file, a value the FMU refuses) and a bug
EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 1
DEBUG_ENV = "EPW_DEBUG"   # EPW_DEBUG=1: as --debug


def _add_debug_argument(p: argparse.ArgumentParser, top: bool = False) -> None:
    # on the top parser and on every command, so it may come before or after
    # the command's name; SUPPRESS keeps a command's default from hiding the top's
    p.add_argument("--debug", action="store_true",
                   default=False if top else argparse.SUPPRESS,
                   help="show the traceback of an error (default: one message)")


def _report(exc: BaseException, debug: bool) -> int:
    """One message on stderr for an exception that ends a command, and the
    exit status: 2 for bad input (a file or an argument refused, a run the
    FMU refused), 1 for anything else (a bug)."""
    from .fmu_run import FmuRunError

    if debug:
        traceback.print_exception(exc)
    bad_input = isinstance(exc, (InputError, FmuRunError, ValueError, OSError))
    if bad_input:
        text = str(exc) or type(exc).__name__
        if isinstance(exc, OSError) and not isinstance(exc, FileNotFoundError) \
                and exc.filename is not None:
            text = f"{exc.filename}: {exc.strerror or exc}"
        print(f"error: {text}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(f"internal error: {type(exc).__name__}: {exc} (a bug: please report it with the "
          f"command; --debug or {DEBUG_ENV}=1 shows the traceback)", file=sys.stderr)
    return EXIT_INTERNAL


def main(argv=None) -> int:
    """Run one command; returns its exit status (0, 1 internal error, 2 bad
    input: one message on stderr, never a traceback unless ``--debug``)."""
    from .fmu_run import FMU_ENV

    args = build_parser(_command_of(argv)).parse_args(argv)
    debug = bool(getattr(args, "debug", False)) or os.environ.get(DEBUG_ENV, "") not in ("", "0")
    before = os.environ.get(FMU_ENV)
    if getattr(args, "fmu", None):
        # the FMU of every run of this command, inherited by worker processes
        fmu = Path(args.fmu).expanduser().resolve()
        if not fmu.is_file():
            print(f"error: --fmu {args.fmu}: no such file (allowed: an FMU file built by "
                  "build_fmu.py; without --fmu the FMU is built into dist/)", file=sys.stderr)
            return EXIT_BAD_INPUT
        os.environ[FMU_ENV] = str(fmu)
    try:
        return args.func(args)
    except BrokenPipeError:
        return 0
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as exc:    # the command line's boundary: one message, an exit status
        return _report(exc, debug)
    finally:
        if before is None:
            os.environ.pop(FMU_ENV, None)
        else:
            os.environ[FMU_ENV] = before


if __name__ == "__main__":
    sys.exit(main())
