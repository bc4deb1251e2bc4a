"""The coupled-mode table of an aircraft for the original mount and the
paper's two released schemes.

``python -m harness modes [--aircraft FILE] [--json] [--f-max HZ]``
"""

from __future__ import annotations

from epw_mmae import build_structural_model, load_aircraft
from epw_mmae.aircraft import AircraftError
from epw_mmae.engines import SCHEMES

__all__ = ["format_table", "mode_table"]


def mode_table(aircraft: str | None = None, schemes=SCHEMES, f_max_hz: float = 12.0,
               case: str = "flight", track_from_original: bool = True) -> list[dict]:
    """Coupled in-vacuo modes for each mount scheme.

    Parameters
    ----------
    aircraft : str, optional
        Aircraft file; ``None`` for the built-in example.
    schemes : sequence of str
        Mount schemes (``original``, ``fig1``, ``fig2``).
    f_max_hz : float
        Highest frequency listed [Hz].
    track_from_original : bool
        Name the modes of the released schemes after the original mount's
        tones they continue (MAC tracking), rather than by their own energy.

    Returns
    -------
    list of dict
        One record per mode: ``scheme``, ``label``, ``f_hz`` [Hz], ``zeta``
        [1], ``re_lambda``, ``im_lambda`` [1/s], ``engine``.

    Raises
    ------
    AircraftError
        The file cannot be read or is not a sound aircraft, its model cannot
        be built, or it has engines but not the released schemes asked for
        (``python -m harness modes`` prints the problems and exits with
        status 2).
    """
    ac = load_aircraft(aircraft)
    missing = [s for s in schemes if s != "original" and s not in ac.schemes]
    if ac.engines and missing:
        raise AircraftError([f"schemes.{s}: missing (the mode table lists the released-mount "
                             f"scheme {s!r}; add a [schemes.{s}] table with bond, b and d)"
                             for s in missing], aircraft or "built-in example")
    model = build_structural_model(ac, case)
    rows = []
    ref = None
    for scheme in schemes:
        # list a little beyond f_max so that tracking sees the neighbours
        modes = model.modes(model.inputs(scheme), f_max_hz=1.5 * f_max_hz,
                            reference=ref if track_from_original else None)
        if scheme == "original":
            ref = modes
        for m in modes:
            if m.f_hz <= f_max_hz:
                rows.append({"scheme": scheme, **m.as_dict()})
    return rows


def format_table(rows: list[dict]) -> str:
    """Plain-text table, one block per scheme."""
    out = []
    scheme = None
    for r in rows:
        if r["scheme"] != scheme:
            scheme = r["scheme"]
            out.append(f"\n{scheme}\n{'label':<10} {'f [Hz]':>8} {'zeta [1]':>9}  engine")
        eng = r["engine"] or ""
        out.append(f"{r['label']:<10} {r['f_hz']:8.3f} {r['zeta']:9.4f}  {eng}")
    return "\n".join(out).lstrip("\n")
