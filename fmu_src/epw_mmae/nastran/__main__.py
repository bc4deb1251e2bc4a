"""``python -m epw_mmae.nastran DECK.bdf [--eigenvectors FILE.op2|FILE.pch] [--json]
[--modes N] [--out FILE.npz]``: the deck's in-vacuo modes, computed by the
importer or, with ``--eigenvectors``, Nastran's own read from its OP2 or punch
file and checked against the deck (:mod:`.results`); the same as ``python -m
harness modes --nastran``, for the Nastran environment (no FMU runner needed)."""

from __future__ import annotations

import argparse
import json
import sys

from ..datafile import InputError

__all__ = ["add_arguments", "main", "mode_rows", "run"]


def mode_rows(red, modes) -> list[dict]:
    """One object per mode, ascending: ``mode``, ``f_hz``, ``rigid``,
    ``generalized_mass``, and the grid and component (1..6, the grid's CD
    frame) of the largest motion (translations first; a rotation-only mode:
    its largest rotation)."""
    import numpy as np

    rows = []
    n = len(red.grid_ids)
    for j in range(len(modes.f_hz)):
        P = modes.phi_g[:, j].reshape(n, 6)
        t = np.abs(P[:, :3])
        if t.max() > 0.0:
            i, c = np.unravel_index(int(np.argmax(t)), t.shape)
        else:
            i, c = np.unravel_index(int(np.argmax(np.abs(P[:, 3:]))), (n, 3))
            c += 3
        rows.append({"mode": j + 1, "f_hz": float(modes.f_hz[j]), "rigid": bool(modes.rigid[j]),
                     "generalized_mass": float(modes.gen_mass[j]),
                     "max_grid": int(red.grid_ids[i]), "max_component": int(c) + 1})
    return rows


def add_arguments(p: argparse.ArgumentParser, deck_flag: bool = False) -> None:
    if not deck_flag:
        p.add_argument("deck", help="Nastran bulk-data deck (.bdf/.dat; INCLUDEs followed)")
    p.add_argument("--modes", type=int, default=None,
                   help="elastic modes (default: the EIGRL of METHOD: ND roots with the rigid "
                        "ones, or V1..V2 Hz; else 20)")
    p.add_argument("--out", default="", help="write the neutral modal-data file (.npz) here")
    p.add_argument("--eigenvectors", default="", metavar="FILE",
                   help="Nastran's own real eigenvectors of the deck (SOL 103): an OP2 or a "
                        "punch file (DISP(PUNCH)), the format by the file's content; checked "
                        "against the deck's K and M (residual vectors refused)")
    p.add_argument("--units", choices=("SI", "in-lbf-s", "unstated"), default="unstated",
                   help="the deck's units, recorded in --out (never guessed)")


def run(deck, json_out: bool, n_modes=None, out="", units="unstated", eigenvectors="") -> int:
    from .deck import read_bdf, read_deck
    from .eigen import normal_modes

    source = str(deck)
    if eigenvectors:
        from .results import file_modes, output_conventions, read_eigenvectors

        ev = read_eigenvectors(eigenvectors)       # the file first: its errors are cheap
        bdf = read_bdf(deck)
        red = read_deck(deck, model=bdf)
        basic, norm = output_conventions(bdf)
        modes = file_modes(red, ev, basic=basic, norm=norm, n_modes=n_modes)
        source = f"{deck} + eigenvectors {eigenvectors} ({ev.file_format})"
    else:
        red = read_deck(deck)
        modes = normal_modes(red, n_modes)
    rows = mode_rows(red, modes)
    notes = list(red.log) + list(modes.log)
    if red.not_used:
        notes.append("read, not used: " + ", ".join(red.not_used))
    if out:
        from .modal_file import write_modal_file

        write_modal_file(out, red, modes, units=units, source=source)
        notes.append(f"modal-data file: {out}")
    if json_out:
        json.dump(rows, sys.stdout, indent=1)
        sys.stdout.write("\n")
        for line in notes:
            print(line, file=sys.stderr)
    else:
        print(f"{'mode':>4} {'f [Hz]':>12} {'rigid':>5} {'gen. mass':>12}  largest motion")
        for r in rows:
            print(f"{r['mode']:4d} {r['f_hz']:12.6g} {'yes' if r['rigid'] else 'no':>5} "
                  f"{r['generalized_mass']:12.6g}  GRID {r['max_grid']} "
                  f"component {r['max_component']}")
        for line in notes:
            print(line)
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m epw_mmae.nastran",
                                description="in-vacuo normal modes of a Nastran deck")
    add_arguments(p)
    p.add_argument("--json", action="store_true", help="print a JSON list of modes")
    args = p.parse_args(argv)
    try:
        return run(args.deck, args.json, args.modes, args.out, args.units, args.eigenvectors)
    except (InputError, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
