"""The command line every study shares.

Flags (:func:`add_study_arguments`): ``--out DIR``, ``--quick``,
``--aircraft FILE``, ``--processes N`` on every study, and on the studies
that compare mounts ``--mount tuned|default|FILE`` with ``--tuned-dir DIR``
(the policy: :mod:`harness.toolkit`).  Every study prints one JSON object
on stdout, its summary (:func:`print_summary`); progress and messages go to
stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Mapping

from .toolkit import json_default

__all__ = [
    "AIRCRAFT_HELP",
    "add_aircraft_argument",
    "add_atmosphere_arguments",
    "add_record_arguments",
    "add_study_arguments",
    "atmosphere",
    "print_summary",
    "record_kwargs",
    "scheme_list",
    "study_kwargs",
]

AIRCRAFT_HELP = "aircraft TOML file (default: built-in example)"
RELEASED_SCHEMES = ("fig1", "fig2", "fig2t")
MOUNT_HELP = ("mount of the released scheme: tuned (the tune study's tuned_<scheme>.json in "
              "--tuned-dir, tuned first when missing or tuned for other settings), default "
              "(the aircraft file's scheme defaults) or a mount file")


def add_aircraft_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--aircraft", default="", help=AIRCRAFT_HELP)


def add_atmosphere_arguments(p: argparse.ArgumentParser, rho: float = 1.225) -> None:
    """``--rho KG/M3`` or ``--altitude M`` (ISA ρ and speed of sound together,
    :mod:`epw_mmae.atmosphere`); read them back with :func:`atmosphere`."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--rho", type=float, default=None,
                   help=f"air density [kg/m3] (default {rho:g}; the speed of sound is then "
                        "ISA sea level's)")
    g.add_argument("--altitude", type=float, default=None, metavar="M",
                   help="ISA altitude [m], 0 .. 20000: density and speed of sound together")
    p.set_defaults(rho_default=rho)


def atmosphere(args: argparse.Namespace) -> tuple[float, float]:
    """(ρ [kg/m3], a_inf [m/s]) of :func:`add_atmosphere_arguments`'s flags.
    ValueError (a bad-input exit) for an altitude out of range."""
    from epw_mmae import atmosphere as isa
    from epw_mmae import limits

    if args.altitude is not None:
        return isa.isa(args.altitude)
    rho = args.rho_default if args.rho is None else float(args.rho)
    return rho, limits.A_INF_DEFAULT


def add_study_arguments(p: argparse.ArgumentParser, out: str, quick_help: str,
                        mounts: bool = True, processes: bool = True,
                        scheme: str | None = None) -> None:
    """``--out DIR`` (default ``out``), ``--quick``, ``--aircraft FILE``,
    ``--processes N`` (unless ``processes`` is False: the campaign has its
    own ``--workers``), with ``mounts`` ``--mount`` and ``--tuned-dir``, and
    with ``scheme`` (its default) ``--scheme``, the one released scheme of
    a study."""
    p.add_argument("--out", default=out, help=f"output folder (default: {out})")
    p.add_argument("--quick", action="store_true", help=quick_help)
    add_aircraft_argument(p)
    if processes:
        p.add_argument("--processes", type=int, default=None,
                       help="worker processes (default: the cores; 1 runs inline)")
    if mounts:
        p.add_argument("--mount", default="tuned", metavar="tuned|default|FILE",
                       help=MOUNT_HELP)
        p.add_argument("--tuned-dir", default="",
                       help="the tune study's folder (default: OUT/../tune)")
    if scheme is not None:
        p.add_argument("--scheme", choices=RELEASED_SCHEMES, default=scheme,
                       help=f"the released scheme compared with the original mount (default: "
                            f"{scheme}, the paper's)")


def study_kwargs(args: argparse.Namespace) -> dict:
    """The shared flags as keyword arguments of a study function: ``aircraft``,
    ``out``, ``quick``, ``processes`` and, where the command has them,
    ``mount`` and ``tuned_dir``."""
    kw = {"aircraft": args.aircraft or None, "out": args.out, "quick": args.quick,
          "processes": getattr(args, "processes", None)}
    if hasattr(args, "mount"):
        kw["mount"] = args.mount
        kw["tuned_dir"] = args.tuned_dir or None
    if isinstance(getattr(args, "scheme", None), str) and args.scheme in RELEASED_SCHEMES:
        kw["scheme"] = args.scheme
    return kw


def add_record_arguments(p: argparse.ArgumentParser, schemes: tuple[str, ...], V: float,
                         V_help: str, seed: int) -> None:
    """The flags of a study of FMU records (``taxi``, ``turbulence``):
    ``--schemes`` (released schemes besides the original mount),
    ``--duration`` [s], ``--V`` [m/s] and ``--seed``."""
    p.add_argument("--schemes", type=scheme_list, default=schemes,
                   help="released schemes compared with the original mount, comma-separated "
                        f"(default: {','.join(schemes)})")
    p.add_argument("--duration", type=float, default=None,
                   help="seconds of data after the transient (default 1800, quick 150)")
    p.add_argument("--V", type=float, default=V, help=V_help)
    p.add_argument("--seed", type=int, default=seed, help="seed of the random input")


def record_kwargs(args: argparse.Namespace) -> dict:
    """:func:`study_kwargs` with the flags of :func:`add_record_arguments`
    (the original mount always first) and no progress bars."""
    return {**study_kwargs(args), "schemes": ("original",) + tuple(args.schemes),
            "duration": args.duration, "V": args.V, "seed": args.seed, "progress": False}


def scheme_list(text: str) -> tuple[str, ...]:
    """``"fig1,fig2"`` -> ("fig1", "fig2")."""
    return tuple(s.strip() for s in text.split(",") if s.strip())


def print_summary(summary: Mapping) -> int:
    """Write a study's summary to stdout as one JSON object; exit code 0."""
    json.dump(summary, sys.stdout, indent=1, default=json_default)
    sys.stdout.write("\n")
    return 0
