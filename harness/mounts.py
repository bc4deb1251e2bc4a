"""Which mount a study runs: the mount policy, one for every study.

A study compares the aircraft file's original mount with one or more
released schemes (``fig1``, ``fig2``, ``fig2t``).  Where the released
scheme's mount comes from is one choice, ``--mount`` on the command line
(``mount=`` in Python), the same for every study that takes mounts:

``tuned`` (the default)
    ``<tuned-dir>/tuned_<scheme>.json``, the ``tune`` study's optimum
    (``--tuned-dir``, default ``OUT/../tune``, where ``tune`` writes), when
    it exists and was tuned for this aircraft file, fuel fraction and l̄, at
    the tuning case's airspeed and density, and is not a quick tuning used
    by a full study.  Otherwise the study says why on stderr and runs the
    tuning first (:func:`harness.studies.tune.tune`, into the tuned-dir), then uses
    its file.  There is no silent fallback to another mount.
``default``
    the scheme's defaults of the aircraft file (``[schemes.<scheme>]`` b, d).
any other value
    a mount file (:mod:`harness.mount_file`: what its ``save_mount``
    writes, or a flat JSON object of the FMU's mount inputs) for the study's one released
    scheme; it must name exactly the aircraft's engines, and when its header
    names a scheme, the study's.

Every study's result (its JSON file) and its JSON summary on stdout carry
``mounts``: per scheme the kind (``original``, ``tuned``, ``default``,
``file``), a sentence saying where the values come from, the file and the
released bond's values (:meth:`Mount.as_dict`).

The tuning that ``tuned`` may run is the ``tune`` study's
(:func:`harness.studies.tune.tune`), imported where it runs: this module is
above the toolkit and below the studies.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from epw_mmae.aircraft import Aircraft
from epw_mmae.engines import preset_inputs

from . import fmu_run
from .mount_file import MountFileError, read_mount_file
from .toolkit import TUNING_RHO, TUNING_V, aircraft_key, prepare_aircraft, tuned_mount_file

__all__ = ["MOUNT_KINDS", "Mount", "mounts_as_dict", "resolve_mount", "resolve_mounts",
           "study_setup"]

#: the named choices of ``--mount`` (anything else is a mount file)
MOUNT_KINDS = ("tuned", "default")


@dataclass(frozen=True)
class Mount:
    """The engine inputs of one scheme of a study and where they come from.

    Attributes
    ----------
    scheme : str
        ``original`` or a released scheme.
    inputs : dict
        Engine name -> EngineInputs (the FMU's 13 mount inputs per engine).
    kind : str
        ``original``, ``tuned`` (the tune study's file), ``default`` (the
        scheme defaults of the aircraft file) or ``file`` (a mount file given).
    source : str
        A sentence saying where the values come from.
    path : Path or None
        The mount file, if any.
    meta : dict
        The mount file's ``header.meta`` ({} without one).
    bond : int or None
        The released bond (1..6) of the scheme.
    """

    scheme: str
    inputs: dict
    kind: str
    source: str
    path: Path | None = None
    meta: dict = field(default_factory=dict)
    bond: int | None = None

    def as_dict(self) -> dict:
        """JSON form: scheme, kind, source, file, and for a released scheme
        the bond with each engine's b and d and their units."""
        d: dict[str, Any] = {"scheme": self.scheme, "kind": self.kind, "source": self.source,
                             "file": str(self.path) if self.path is not None else None}
        if self.bond is not None:
            k = self.bond
            units = fmu_run.mount_units(k)
            d["bond"] = k
            d["b_unit"], d["d_unit"] = units
            d["engines"] = {e: {"b": float(m.b_d[k - 1]), "d": float(m.d_d[k - 1])}
                            for e, m in self.inputs.items()}
        if self.meta.get("quick"):
            d["quick_tuning"] = True
        return d


def _meta_mismatch(meta: Mapping, want: Mapping, quick: bool) -> list[str]:
    bad = [f"{k} {meta.get(k)!r} (wanted {v!r})" for k, v in want.items() if meta.get(k) != v]
    if meta.get("quick", False) and not quick:
        bad.append("a quick tuning (wanted a full one)")
    return bad


def _check_engines(ac: Aircraft, mount: Mapping, path: Path) -> None:
    if set(mount) != set(ac.engine_names):
        raise MountFileError([(f"start_values: engines {sorted(mount)}, but the aircraft has "
                              f"{sorted(ac.engine_names)} (allowed: exactly the aircraft's "
                              "engines)")], f"mount file {str(path)!r}")


def _bd_text(meta: Mapping) -> str:
    eng = meta.get("engines") if isinstance(meta.get("engines"), dict) else {}
    text = "; ".join(f"{e}: b = {v['b']:.4g}, d = {v['d']:.4g}" for e, v in eng.items()
                     if isinstance(v, dict) and {"b", "d"} <= set(v))
    text += ", quick tuning" if meta.get("quick") else ""
    return f" ({text.lstrip(', ')})" if text else ""


def resolve_mount(ac: Aircraft, scheme: str, mount: str | os.PathLike = "tuned",
                  tuned_dir=None, *, aircraft=None, fuel_fraction: float | None = 0.0,
                  V: float = TUNING_V, rho: float = TUNING_RHO, quick: bool = False,
                  fmu=None, processes: int | None = None) -> Mount:
    """The mount of ``scheme`` under the mount policy (module notes).

    Parameters
    ----------
    ac : Aircraft
        The study's aircraft (for the original mount, the scheme defaults and
        the engines a mount file must name).
    scheme : str
        ``original`` or a released scheme of the aircraft file.
    mount : {"tuned", "default"} or path
        Where a released scheme's values come from.
    tuned_dir : path
        The tune study's folder (needed for ``tuned``).
    aircraft, fuel_fraction : the study's aircraft file and fuel fraction [1]
        (what a tuned file must have been tuned for, and what a tuning run
        here uses).
    V, rho : float
        The tuning case: airspeed [m/s] and density [kg/m^3] (the tune
        study's 100 m/s at sea level).
    quick : bool
        The study is quick: a quick tuning is good enough, and a tuning run
        here is quick.
    fmu, processes : passed to a tuning run.
    """
    if scheme == "original":
        return Mount("original", preset_inputs(ac, "original"), "original",
                     "original mount of the aircraft file")
    if scheme not in ac.schemes:
        raise ValueError(f"scheme: {scheme!r} (allowed: original, "
                         f"{', '.join(sorted(ac.schemes))})")
    bond = ac.schemes[scheme].bond
    if mount == "default":
        s = ac.schemes[scheme]
        return Mount(scheme, preset_inputs(ac, scheme), "default",
                     f"scheme default of the aircraft file (bond {s.bond}: b = {s.b:g}, "
                     f"d = {s.d:g})", bond=bond)
    if mount != "tuned":
        mf = read_mount_file(mount)
        _check_engines(ac, mf.inputs, mf.path)
        if mf.meta.get("scheme") not in (None, scheme):
            raise MountFileError([(f"header.meta.scheme: the file holds a {mf.meta['scheme']} "
                                   f"mount, not {scheme} (allowed: a {scheme} mount file)")],
                                 f"mount file {str(mf.path)!r}")
        return Mount(scheme, mf.inputs, "file", f"mount file {mf.path}{_bd_text(mf.meta)}",
                     mf.path, mf.meta, bond)
    if tuned_dir is None:
        raise ValueError("resolve_mount: mount 'tuned' needs the tune study's folder "
                         "(tuned_dir)")
    path = tuned_mount_file(tuned_dir, scheme)
    want = {"scheme": scheme, "aircraft": aircraft_key(aircraft),
            "fuel_fraction": fuel_fraction, "V": V, "rho": rho, "l_bar": None}
    why = f"no {path}"
    if path.is_file():
        try:
            mf = read_mount_file(path)
            bad = _meta_mismatch(mf.meta, want, quick)
            if not bad:
                _check_engines(ac, mf.inputs, path)
                return Mount(scheme, mf.inputs, "tuned",
                             f"tuned mount file {path}{_bd_text(mf.meta)}", path, mf.meta, bond)
            why = f"{path} was tuned for other settings: {', '.join(bad)}"
        except MountFileError as exc:
            why = f"{path} cannot be used ({exc})"
    from .studies.tune import tune

    command = ""
    if fuel_fraction == 0.0 and (V, rho) == (TUNING_V, TUNING_RHO):
        command = (f" (the same as: python -m harness tune --scheme {scheme} --out {tuned_dir}"
                   f"{' --quick' if quick else ''}{f' --aircraft {aircraft}' if aircraft else ''})")
    print(f"tuning {scheme} first: {why}{command}", file=sys.stderr, flush=True)
    tune(scheme, quick=quick, out=tuned_dir, aircraft=aircraft, fuel_fraction=fuel_fraction,
         V=V, rho=rho, fmu=fmu, processes=processes, verify_fmu=False)
    mf = read_mount_file(path)
    return Mount(scheme, mf.inputs, "tuned",
                 f"tuned mount file {path}{_bd_text(mf.meta)}, tuned by this run", path, mf.meta,
                 bond)


def resolve_mounts(ac: Aircraft, schemes: Sequence[str], mount: str | os.PathLike = "tuned",
                   tuned_dir=None, **kw) -> dict[str, Mount]:
    """:func:`resolve_mount` of each scheme (``original`` included where
    listed); a mount file is for one released scheme only."""
    released = [s for s in schemes if s != "original"]
    if mount not in MOUNT_KINDS and len(released) != 1:
        raise ValueError(f"mount file {str(mount)!r}: a mount file is for one released scheme, "
                         f"the study compares {', '.join(released) or 'none'} (choose one "
                         "with --scheme/--schemes)")
    return {s: resolve_mount(ac, s, mount, tuned_dir, **kw) for s in schemes}


def study_setup(aircraft, fuel_fraction: float | None, schemes: Sequence[str],
                mount: str | os.PathLike = "tuned", tuned_dir=None, out=None, *,
                quick: bool = False, fmu=None, processes: int | None = None,
                V: float = TUNING_V, rho: float = TUNING_RHO) -> tuple[Aircraft, dict]:
    """The aircraft of a study (:func:`prepare_aircraft`) and the mounts of
    its schemes (:func:`resolve_mounts`); the tune study's folder defaults to
    ``out/../tune``, where ``tune`` writes next to the study's folder.
    ``V``, ``rho``: the tuning case a tuned file must match [m/s, kg/m^3]."""
    ac = prepare_aircraft(aircraft, fuel_fraction)
    if tuned_dir is None and out is not None:
        tuned_dir = Path(out).parent / "tune"
    return ac, resolve_mounts(ac, schemes, mount, tuned_dir, aircraft=aircraft,
                              fuel_fraction=fuel_fraction, V=V, rho=rho, quick=quick, fmu=fmu,
                              processes=processes)


def mounts_as_dict(mounts: Mapping[str, Mount]) -> dict:
    """``mounts`` of a result: scheme -> :meth:`Mount.as_dict`."""
    return {s: m.as_dict() for s, m in mounts.items()}
