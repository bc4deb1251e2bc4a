"""Load-case campaigns: the campaign file, read and validated.

A campaign file is TOML (read through :mod:`epw_mmae.datafile`, never
evaluated) that describes the certification matrix of a loads campaign:
flight points × fuel states × CS-25.341(a) discrete gusts (gradients, up and
down) × CS-25.341(b) continuous turbulence, taxi on runway classes, each for
every mount variant.  :func:`load_campaign` checks *every* key (the typed
reads of :class:`harness.campaign.values.Reader`) and collects every problem
into one :class:`CampaignError` that names the key, the value and what is
allowed (as :func:`epw_mmae.load_aircraft` does for the aircraft file).  The
campaign's data are the dataclasses of :mod:`harness.campaign.schema`;
:func:`harness.campaign.matrix.expand_cases` turns a valid campaign into a
list of :class:`Case` objects, each a plain JSON-able definition with a
stable identity (:func:`~harness.campaign.matrix.case_id`, a SHA-256 of its
canonical JSON: an edited campaign recomputes only the cases whose
definition changed).  The names of the four modules are re-exported here.

Atmosphere and speeds (SI throughout)
-------------------------------------
ISA (:mod:`epw_mmae.atmosphere`, the model's own): density and speed of
sound from the altitude, troposphere ρ = ρ₀ (T/T₀)^(g₀/(λR) − 1),
T = T₀ − λh up to 11 km, isothermal above; a = √(γ R T).  A flight point's
speed is given as EAS or TAS; V_TAS = V_EAS √(ρ₀/ρ).  The model runs on TAS,
the true density and the speed of sound of the altitude (M = V_TAS / a).

CS-25 data (physics-data sections 3 and 4)
------------------------------------------
U_ref (EAS) 17.07 m/s at sea level, linear to 13.41 m/s at 4572 m, then to
6.36 m/s at 18288 m (half at V_D); U_ds = U_ref F_g (H/107 m)^(1/6),
H = 9..107 m; the gust velocity the model gets is U_ds in TAS,
U_ds √(ρ₀/ρ) (the aerodynamic force goes with ρ V w = ρ₀ V_EAS w_EAS).
U_σ,ref (TAS) 27.43 m/s at sea level, linear to 24.08 m/s at 7315 m, then
constant (half at V_D); U_σ = U_σ,ref F_g; von Kármán scale L = 762 m.
F_g from Z_mo, MLW/MTOW, MZFW/MTOW, rising linearly to 1 at Z_mo
(:func:`epw_mmae.inputs.flight_profile_alleviation`).

Why one module of about 600 lines: it is the reader of one file, the
campaign file, table by table, collecting every problem into one error; the
data it makes and the typed reads are in :mod:`.schema` and :mod:`.values`,
the case matrix in :mod:`.matrix`.
"""

from __future__ import annotations

import hashlib
import math
import re
from collections.abc import Iterable, Mapping
from importlib import resources
from pathlib import Path
from typing import Any

from epw_mmae import inputs as epw_inputs
from epw_mmae import limits
from epw_mmae.aircraft import AircraftError, example_path, parse_aircraft, with_overrides
from epw_mmae.atmosphere import isa_density, isa_speed_of_sound
from epw_mmae.datafile import file_failer, parse_toml, read_text
from epw_mmae.engines import preset_inputs
from epw_mmae.speeds import SPEED_NAMES, design_speed_eas, flight_mass, reference_gust_factor

from ..mount_file import MountFileError, read_mount_file
from ..toolkit import mount_from_json, mount_to_json
from .matrix import canonical_json, case_id, count_cases, expand_cases
from .schema import (
    _DEFAULT_PAIRS,
    ALT_MAX,
    CASE_FORMAT,
    COMPONENT_UNITS,
    COMPONENTS,
    MAX_CASES,
    AircraftMasses,
    Campaign,
    CampaignError,
    Case,
    FlightPoint,
    FmuCheckSpec,
    GustSpec,
    MountVariant,
    TaxiSpec,
    TurbulenceSpec,
    eas_from_tas,
    gust_step,
    tas_from_eas,
)
from .values import Reader

__all__ = [
    "CASE_FORMAT",
    "COMPONENTS",
    "COMPONENT_UNITS",
    "AircraftMasses",
    "Campaign",
    "CampaignError",
    "Case",
    "FlightPoint",
    "FmuCheckSpec",
    "GustSpec",
    "MountVariant",
    "TaxiSpec",
    "TurbulenceSpec",
    "canonical_json",
    "case_id",
    "default_campaign_path",
    "eas_from_tas",
    "expand_cases",
    "gust_step",
    "isa_density",
    "isa_speed_of_sound",
    "load_campaign",
    "mount_from_json",
    "mount_to_json",
    "parse_campaign",
    "section_names",
    "tas_from_eas",
]

# --------------------------------------------------------------------------
# parsing
# --------------------------------------------------------------------------

_TOP = ("campaign", "aircraft_masses", "flight_points", "gust", "turbulence", "taxi", "mounts",
        "fmu_check", "quick")
_QUICK_KEYS = ("flight_points", "fuel_fractions", "gradients", "n_gradients", "directions",
               "mounts", "record_after", "taxi", "turbulence", "fmu_cases")


def section_names(engine_names: Iterable[str]) -> tuple[str, ...]:
    """The model's load sections (monitoring stations) of an aircraft with
    these engines: per engine its pylon root and wing section, and the wing root."""
    out = []
    for e in engine_names:
        out += [f"{e}.pylon_root", f"{e}.wing_section"]
    return tuple(out) + ("wing_root",)


def default_campaign_path() -> Path:
    """The built-in default campaign shipped with the harness."""
    return Path(str(resources.files("harness") / "data" / "campaign_default.toml"))


def _absolute_modal_file(text: str, ac, fail) -> str:
    """The aircraft text with its ``[airframe]`` modal file named by its
    absolute path, so that the campaign's workers, which get the text, read the
    same file (a worker on another machine needs it at the same path); checked
    by parsing the text again (the same data)."""
    lines = text.splitlines(keepends=True)
    pat = re.compile(r'^(\s*modal_file\s*=\s*)(["\'])([^"\'\\]*)\2(\s*(#.*)?)$')
    hits = [k for k, line in enumerate(lines) if pat.match(line.rstrip("\r\n"))]
    if len(hits) == 1:
        k = hits[0]
        m = pat.match(lines[k].rstrip("\r\n"))
        path = ac.airframe.modal_file.replace("\\", "/")
        lines[k] = f'{m.group(1)}"{path}"{m.group(4)}\n'
        new = "".join(lines)
        try:
            again = parse_aircraft(parse_toml(new, limits.TOML_MAX_DEPTH, fail), "campaign")
        except AircraftError:
            again = None
        if again is not None and again.airframe is not None \
                and again.airframe.sha256 == ac.airframe.sha256:
            return new
    raise fail("names its [airframe] modal file in a way the campaign cannot pass to its "
               "workers (allowed: one line modal_file = \"...\" without escapes)")


def _read_aircraft(r: Reader, path_value: str, base: Path | None, override: str | None):
    """(path, text, aircraft) of the campaign's aircraft; problems recorded."""
    chosen = override if override else path_value
    if not chosen:
        p = example_path()
        shown = ""
    else:
        p = Path(chosen)
        if not p.is_absolute() and base is not None and not override:
            p = base / p
        shown = str(p.resolve())
    def fail(cause: str) -> AircraftError:
        return AircraftError([f"campaign.aircraft: {chosen!r} {cause}"], "campaign.aircraft")

    try:
        # the aircraft file's own door: a bounded read of a regular UTF-8 file,
        # the TOML nesting bounded, then every key checked
        text = read_text(p, limits.AIRCRAFT_FILE_MAX_BYTES, fail)
        ac = parse_aircraft(parse_toml(text, limits.TOML_MAX_DEPTH, fail),
                            shown or "built-in example an124.toml", p.parent)
        if ac.airframe is not None:
            text = _absolute_modal_file(text, ac, fail)
    except AircraftError as exc:
        if exc.source == "campaign.aircraft":
            r.add(exc.problems[0])
        else:
            r.add(f"campaign.aircraft: {chosen!r} is not a valid aircraft file: "
                  + "; ".join(exc.problems))
        return shown, "", None
    return shown, text, ac


def _aircraft_sha256(text: str, ac) -> str:
    """SHA-256 of the aircraft text, and of its [airframe] modal data when it has
    one (a rerun after the modal file changed computes every case again)."""
    h = hashlib.sha256(text.encode())
    if ac is not None and ac.airframe is not None:
        h.update(("\nairframe " + ac.airframe.sha256).encode())
    return h.hexdigest()


def _read_mount(r: Reader, m: Mapping, i: int, ac, base: Path | None,
                tuned_dir: Path | None) -> MountVariant | None:
    path = f"mounts[{i}]."
    n0 = len(r.problems)
    r.unknown(m, ("name", "scheme", "b", "d", "file", "tuned", "note"), path)
    name = r.string(m, "name", path)
    schemes = ("original",) + (tuple(ac.schemes) if ac is not None else ("fig1", "fig2"))
    scheme = r.string(m, "scheme", path, default="original", choices=schemes)
    has_bd = "b" in m or "d" in m
    b = r.number(m, "b", path, default=-1.0, lo=0.0, hi=limits.B_D_MAX) if "b" in m else None
    d = r.number(m, "d", path, default=-1.0, lo=0.0, hi=limits.D_D_MAX) if "d" in m else None
    tuned = r.boolean(m, "tuned", path, False)
    file = r.string(m, "file", path, default="") if "file" in m else ""
    if has_bd and scheme == "original":
        r.add(f"{path}b/d: given for scheme 'original' (allowed only with a released scheme: "
              f"{', '.join(schemes[1:])})")
    if file and (has_bd or tuned):
        r.add(f"{path}file: {file!r} together with b/d or tuned (allowed: one source of values)")
    if tuned and scheme == "original":
        r.add(f"{path}tuned: true for scheme 'original' (allowed only with a released scheme)")
    if ac is None or len(r.problems) > n0:
        return None
    if file:
        p = Path(file)
        if not p.is_absolute() and base is not None:
            p = base / p
        try:
            mount = read_mount_file(p).inputs
        except MountFileError as exc:
            r.add(f"{path}file: {file!r}: " + "; ".join(exc.problems))
            return None
        if set(mount) != set(ac.engine_names):
            r.add(f"{path}file: {file!r} has engines {sorted(mount)} (the aircraft has "
                  f"{sorted(ac.engine_names)})")
            return None
        return MountVariant(name, mount, f"mount file {p.resolve()}")
    if scheme not in schemes:
        return None
    if tuned:
        p = (tuned_dir / f"tuned_{scheme}.json") if tuned_dir is not None else None
        if p is not None and p.is_file():
            try:
                mount = read_mount_file(p).inputs
            except MountFileError as exc:
                r.add(f"{path}tuned: {str(p)!r}: " + "; ".join(exc.problems))
                return None
            if set(mount) == set(ac.engine_names):
                return MountVariant(name, mount, f"tuned mount file {p.resolve()}")
            r.add(f"{path}tuned: {str(p)!r} has engines {sorted(mount)} (the aircraft has "
                  f"{sorted(ac.engine_names)})")
            return None
        s = ac.schemes[scheme]
        why = f"no {p}" if p is not None else "no tuned-mount folder given"
        return MountVariant(name, preset_inputs(ac, scheme),
                            f"{scheme} scheme defaults of the aircraft file (bond {s.bond}: "
                            f"b = {s.b:g}, d = {s.d:g}; {why})")
    mount = preset_inputs(ac, scheme, b, d)
    if scheme == "original":
        return MountVariant(name, mount, "original mount of the aircraft file")
    s = ac.schemes[scheme]
    bb = s.b if b is None else b
    dd = s.d if d is None else d
    return MountVariant(name, mount, f"{scheme} scheme, bond {s.bond}: b = {bb:g}, d = {dd:g}"
                        + ("" if has_bd else " (aircraft file defaults)"))


#: flight masses [kg] of (aircraft sha256, fuel fraction), for V_B of CS 25.335(d)
_MASSES: dict = {}


def _named_speed_points(r: Reader, f: Mapping, p: str, named: str, alt: float, fuel,
                        ac) -> list[tuple[float, tuple[float, ...]]]:
    """[(V_EAS, fuel fractions)] of a flight point at a design speed of the
    aircraft file (``V = "VB" | "VC" | "VD"``, :mod:`epw_mmae.speeds`): one
    entry, or one per fuel fraction for V_B from CS 25.335(d) (it depends on
    the mass).  Problems recorded."""
    if named not in SPEED_NAMES:
        r.add(f"{p}V: {named!r} is not allowed (allowed: a speed [m/s], or one of the aircraft "
              f"file's design speeds {', '.join(SPEED_NAMES)})")
        return []
    if "speed" in f and f["speed"] != "EAS":
        r.add(f"{p}speed: {f['speed']!r} with V = {named!r} (allowed: EAS, or no speed key: "
              "the design speeds are equivalent airspeeds)")
    if "at_VD" in f:
        r.add(f"{p}at_VD: given with V = {named!r} (allowed: only with a speed given as a "
              "number; V = 'VD' is at V_D)")
    if ac is None:
        return []
    if ac.speeds is None:
        r.add(f"{p}V: {named!r} needs the aircraft file's [speeds] table (V_C, V_D [m/s EAS], "
              "M_C, M_D, V_B or CL_max); the aircraft has none")
        return []
    if not (math.isfinite(alt) and 0.0 <= alt <= ALT_MAX):
        return []
    if named != "VB" or ac.speeds.V_B is not None:
        return [(design_speed_eas(ac, named, alt), tuple(fuel))]
    out = []
    for ff in fuel:
        if not (isinstance(ff, float) and 0.0 <= ff <= 1.0):
            continue                # already reported
        key = (repr(ac), repr(ac.speeds), float(ff))
        if key not in _MASSES:
            _MASSES[key] = flight_mass(with_overrides(ac, fuel_fraction=ff))
        out.append((design_speed_eas(ac, "VB", alt, _MASSES[key]), (ff,)))
    return out


def _runway(r: Reader, v, name: str) -> tuple[str, float] | None:
    if isinstance(v, str):
        key = v.strip().upper()
        if key in epw_inputs.ISO8608_GD_N0:
            return f"ISO 8608 class {key}", float(epw_inputs.iso8608_roughness(key))
        r.add(f"{name}: {v!r} is not allowed (allowed: ISO 8608 class "
              f"{', '.join(sorted(epw_inputs.ISO8608_GD_N0))} or a Houbolt coefficient A > 0 m)")
        return None
    A = r.check_number(v, name, lo=0.0, lo_open=True, hi=1e-2, unit="m")
    return (f"Houbolt A = {A:.4g} m", A) if math.isfinite(A) else None


def parse_campaign(data: Mapping[str, Any], source: str = "campaign", *,
                   base: Path | None = None, quick: bool = False, aircraft: str | None = None,
                   tuned_dir: str | Path | None = None) -> Campaign:
    """Validate a parsed campaign mapping into a :class:`Campaign`.

    Parameters
    ----------
    data : mapping
        The TOML tables.
    source : str
        Named in the error message.
    base : Path, optional
        Folder relative paths (aircraft, mount files) are resolved from.
    quick : bool
        Apply the file's ``[quick]`` reductions.
    aircraft : str, optional
        Aircraft file overriding ``campaign.aircraft``.
    tuned_dir : path, optional
        Folder of ``tuned_<scheme>.json`` for mounts with ``tuned = true``.

    Raises
    ------
    CampaignError
        Every problem found.
    """
    r = Reader()
    r.unknown(data, _TOP, "")
    c = r.table(data, "campaign", "", required=True)
    r.unknown(c, ("name", "aircraft", "stations", "potato_pairs", "n_critical", "notes"),
              "campaign.")
    name = r.string(c, "name", "campaign.", default="campaign")
    ac_path, ac_text, ac = _read_aircraft(r, r.string(c, "aircraft", "campaign.", default=""),
                                          base, aircraft)
    engines = tuple(ac.engine_names) if ac is not None else ()
    all_sections = section_names(engines)
    stations = r.string_list(c, "stations", "campaign.", default=(), min_len=0,
                             choices=all_sections if ac is not None else None)
    stations = tuple(stations) or all_sections
    pairs = []
    pv = c.get("potato_pairs", [list(p) for p in _DEFAULT_PAIRS])
    if not isinstance(pv, list) or not pv:
        r.add(f"campaign.potato_pairs: {pv!r} is not a non-empty list of component pairs "
              f"(allowed components: {', '.join(COMPONENTS)})")
    else:
        for i, p in enumerate(pv):
            if (not isinstance(p, list) or len(p) != 2 or not all(x in COMPONENTS for x in p)
                    or p[0] == p[1]):
                r.add(f"campaign.potato_pairs[{i}]: {p!r} is not a pair of two different "
                      f"components (allowed: {', '.join(COMPONENTS)})")
            else:
                pairs.append((p[0], p[1]))
    n_critical = r.integer(c, "n_critical", "campaign.", default=20, lo=1, hi=1000)
    notes = r.string(c, "notes", "campaign.", default="")

    # masses for F_g
    mp = "aircraft_masses."
    m = r.table(data, "aircraft_masses", "", required=True)
    r.unknown(m, ("MTOW", "MLW", "MZFW", "Z_mo", "note"), mp)
    MTOW = r.number(m, "MTOW", mp, lo=0.0, lo_open=True, hi=1e7, unit="kg")
    MLW = r.number(m, "MLW", mp, lo=0.0, lo_open=True, hi=1e7, unit="kg")
    MZFW = r.number(m, "MZFW", mp, lo=0.0, lo_open=True, hi=1e7, unit="kg")
    Z_mo = r.number(m, "Z_mo", mp, lo=0.0, lo_open=True, hi=ALT_MAX, unit="m")
    if all(math.isfinite(x) for x in (MTOW, MLW, MZFW)):
        if MLW > MTOW:
            r.add(f"aircraft_masses.MLW: {MLW:g} kg exceeds MTOW = {MTOW:g} kg (allowed: <= MTOW)")
        if MZFW > MTOW:
            r.add(f"aircraft_masses.MZFW: {MZFW:g} kg exceeds MTOW = {MTOW:g} kg "
                  "(allowed: <= MTOW)")
    masses = AircraftMasses(MTOW, MLW, MZFW, Z_mo)

    q = r.table(data, "quick", "") if quick else {}
    if quick:
        if "quick" not in data:
            r.add(f"quick: --quick given but {source} has no [quick] table")
        r.unknown(q, _QUICK_KEYS, "quick.")

    # flight points
    fps = []
    fl = data.get("flight_points", [])
    if not isinstance(fl, list) or not all(isinstance(x, dict) for x in fl):
        r.add(f"flight_points: {fl!r} is not an array of tables ([[flight_points]])")
        fl = []
    q_fuel = r.number_list(q, "fuel_fractions", "quick.", lo=0.0, hi=1.0) \
        if "fuel_fractions" in q else None
    names_seen = set()
    for i, f in enumerate(fl):
        p = f"flight_points[{i}]."
        r.unknown(f, ("name", "altitude", "V", "speed", "fuel_fractions", "at_VD", "note"), p)
        fname = r.string(f, "name", p)
        if fname in names_seen:
            r.add(f"{p}name: {fname!r} is used by another flight point (allowed: unique names)")
        names_seen.add(fname)
        alt = r.number(f, "altitude", p, lo=0.0, hi=ALT_MAX, unit="m")
        fuel = r.number_list(f, "fuel_fractions", p, lo=0.0, hi=1.0, default=(0.0,))
        fuel = q_fuel if q_fuel is not None else fuel
        named = f.get("V") if isinstance(f.get("V"), str) else ""
        if named:
            pts = _named_speed_points(r, f, p, named, alt, fuel, ac)
            speed = "EAS"
        else:
            speed = r.string(f, "speed", p, default="EAS", choices=("EAS", "TAS"))
            V = r.number(f, "V", p, lo=0.0, lo_open=True, hi=limits.V_MAX, hi_open=True,
                         unit="m/s")
            pts = [(V, tuple(fuel))]
        at_VD = r.boolean(f, "at_VD", p, False) or named == "VD"
        if not (math.isfinite(alt) and 0.0 <= alt <= ALT_MAX):
            continue            # already reported
        rho, a = isa_density(alt), isa_speed_of_sound(alt)
        for V, fuels in pts:
            if not (math.isfinite(V) and 0.0 < V < limits.V_MAX):
                continue            # already reported
            V_tas = tas_from_eas(V, rho) if speed == "EAS" else V
            V_eas = V if speed == "EAS" else eas_from_tas(V, rho)
            shown = f"{named} = {V:.4g} m/s" if named else f"{V:g} m/s"
            if not (limits.V_MIN_FLIGHT <= V_tas < limits.V_MAX):
                r.add(f"{p}V: {shown} {speed} is {V_tas:.1f} m/s TAS at {alt:g} m (allowed: "
                      f"{limits.V_MIN_FLIGHT:g} <= V_TAS < {limits.V_MAX:g} m/s, the model is "
                      "subsonic)")
            else:
                r.problems += [f"{p}V: {shown} {speed} at {alt:g} m (ISA a = {a:.2f} m/s): {m}"
                               for m in limits.check_mach(V_tas, a)]
            factor = 0.5 if at_VD else 1.0
            if not at_VD and ac is not None and ac.speeds is not None:
                factor = reference_gust_factor(V_eas, design_speed_eas(ac, "VC", alt),
                                               design_speed_eas(ac, "VD", alt))
            fps.append(FlightPoint(fname, alt, V_eas, V_tas, rho, a, fuels, at_VD,
                                   named, factor))
        if math.isfinite(Z_mo) and alt > Z_mo:
            r.add(f"{p}altitude: {alt:g} m is above aircraft_masses.Z_mo = {Z_mo:g} m "
                  "(allowed: <= Z_mo)")
    if not fl:
        r.add("flight_points: missing (at least one [[flight_points]] is required)")
    if "flight_points" in q:
        keep = r.string_list(q, "flight_points", "quick.",
                             choices=tuple(f.name for f in fps) or None)
        fps = [f for f in fps if f.name in keep]

    # gusts
    g = r.table(data, "gust", "")
    gp = "gust."
    r.unknown(g, ("enabled", "gradients", "n_gradients", "directions", "step", "t0",
                  "record_after", "note"), gp)
    g_on = r.boolean(g, "enabled", gp, True)
    Hmin, Hmax = epw_inputs.CS25_GRADIENT_MIN_M, epw_inputs.CS25_GRADIENT_MAX_M

    def gradients_of(t: Mapping, path: str, default):
        if "gradients" in t and "n_gradients" in t:
            r.add(f"{path}gradients and {path}n_gradients: both given (allowed: one of them)")
        if "gradients" in t:
            return r.number_list(t, "gradients", path, lo=Hmin, hi=Hmax, unit="m")
        if "n_gradients" in t:
            n = r.integer(t, "n_gradients", path, lo=2, hi=200)
            return tuple(float(h) for h in epw_inputs.cs25_gradients(max(n, 2)))
        return default

    grads = gradients_of(g, gp, tuple(float(h) for h in epw_inputs.cs25_gradients(12)))
    grads = gradients_of(q, "quick.", grads)
    dirs = r.string_list(g, "directions", gp, default=("up", "down"), choices=("up", "down"))
    if "directions" in q:
        dirs = r.string_list(q, "directions", "quick.", choices=("up", "down"))
    step = r.number(g, "step", gp, default=0.01, lo=1e-4, hi=0.05, unit="s")
    t0 = r.number(g, "t0", gp, default=0.1, lo=0.0, hi=10.0, unit="s")
    rec = r.number(g, "record_after", gp, default=3.0, lo=0.0, hi=120.0, unit="s")
    if "record_after" in q:
        rec = r.number(q, "record_after", "quick.", lo=0.0, hi=120.0, unit="s")
    gust = GustSpec(g_on, tuple(sorted(grads)), dirs, step, t0, rec)

    # turbulence
    t = r.table(data, "turbulence", "")
    tp = "turbulence."
    r.unknown(t, ("enabled", "scale", "f_max", "n_f", "note"), tp)
    t_on = r.boolean(t, "enabled", tp, True)
    if "turbulence" in q:
        t_on = t_on and r.boolean(q, "turbulence", "quick.", True)
    turb = TurbulenceSpec(t_on, r.number(t, "scale", tp, default=epw_inputs.CS25_TURBULENCE_SCALE_M,
                                         lo=1.0, hi=1e5, unit="m"),
                          r.number(t, "f_max", tp, default=20.0, lo=0.1, hi=200.0, unit="Hz"),
                          r.integer(t, "n_f", tp, default=4000, lo=100, hi=200000))

    # taxi
    x = r.table(data, "taxi", "")
    xp = "taxi."
    r.unknown(x, ("enabled", "runways", "speeds", "fuel_fractions", "f_min", "f_max", "n_f",
                  "k_sigma", "note"), xp)
    x_on = r.boolean(x, "enabled", xp, True)
    if "taxi" in q:
        x_on = x_on and r.boolean(q, "taxi", "quick.", True)
    runways = []
    rv = x.get("runways", ["C"])
    if not isinstance(rv, list) or not rv:
        r.add(f"taxi.runways: {rv!r} is not a non-empty list (ISO 8608 classes or Houbolt A [m])")
    else:
        for i, v in enumerate(rv):
            rw = _runway(r, v, f"taxi.runways[{i}]")
            if rw is not None:
                runways.append(rw)
    speeds = r.number_list(x, "speeds", xp, default=(10.0,), lo=0.0, lo_open=True,
                           hi=limits.V_MAX, hi_open=True, unit="m/s")
    x_fuel = r.number_list(x, "fuel_fractions", xp, default=(0.0,), lo=0.0, hi=1.0)
    if q_fuel is not None:
        x_fuel = q_fuel
    f_min = r.number(x, "f_min", xp, default=0.1, lo=0.0, lo_open=True, hi=100.0, unit="Hz")
    f_max = r.number(x, "f_max", xp, default=20.0, lo=0.0, lo_open=True, hi=200.0, unit="Hz")
    if math.isfinite(f_min) and math.isfinite(f_max) and f_min >= f_max:
        r.add(f"taxi.f_min: {f_min:g} Hz is not below taxi.f_max = {f_max:g} Hz")
    taxi = TaxiSpec(x_on, tuple(runways), speeds, x_fuel, f_min, f_max,
                    r.integer(x, "n_f", xp, default=4000, lo=100, hi=200000),
                    r.number(x, "k_sigma", xp, default=3.0, lo=0.0, lo_open=True, hi=10.0))
    has_gear = ac is None or ac.wheelbase > 0.0
    if x_on and not has_gear:
        r.add("taxi.enabled: true but the aircraft has no nose and main gear (wheelbase 0); "
              "set taxi.enabled = false")
    if ac is not None and ac.airframe is not None:
        # an airframe from modal data: its mass and fuel are the data's; on the
        # ground its landing gear needs the legs' grids (airframe.gear)
        if x_on and not ac.airframe.gear:
            r.add("taxi.enabled: true but the aircraft's airframe is modal data ([airframe]) "
                  "that maps no landing gear (allowed: false, or the grid of each leg's oleo, "
                  "[airframe.gear.<leg>] grid = <id>)")
        if x_on and any(f != 0.0 for f in x_fuel):
            r.add(f"taxi.fuel_fractions: {list(x_fuel)} (allowed: [0.0] with [airframe]: the "
                  "fuel is in the modal data's mass)")
        for fp in fps:
            if any(f != 0.0 for f in fp.fuel_fractions):
                r.add(f"flight_points.{fp.name}.fuel_fractions: {list(fp.fuel_fractions)} "
                      "(allowed: [0.0] with [airframe]: the fuel is in the modal data's mass)")

    # mounts
    mounts = []
    ml = data.get("mounts", [{"name": "original", "scheme": "original"}])
    if not isinstance(ml, list) or not ml or not all(isinstance(v, dict) for v in ml):
        r.add(f"mounts: {ml!r} is not a non-empty array of tables ([[mounts]])")
        ml = []
    seen = set()
    td = Path(tuned_dir) if tuned_dir else None
    for i, mm in enumerate(ml):
        n0 = len(r.problems)
        mv = _read_mount(r, mm, i, ac, base, td)
        nm = mm.get("name")
        if isinstance(nm, str):     # any other type is reported by _read_mount
            if nm in seen:
                r.add(f"mounts[{i}].name: {nm!r} is used by another mount (allowed: unique "
                      "names)")
            seen.add(nm)
        if mv is not None and len(r.problems) == n0:
            mounts.append(mv)
    if "mounts" in q:
        keep = r.string_list(q, "mounts", "quick.", choices=tuple(m.name for m in mounts) or None)
        mounts = [m for m in mounts if m.name in keep]

    fc = r.table(data, "fmu_check", "")
    r.unknown(fc, ("n_cases", "tolerance", "note"), "fmu_check.")
    n_fmu = r.integer(fc, "n_cases", "fmu_check.", default=2, lo=0, hi=10000)
    if "fmu_cases" in q:
        n_fmu = r.integer(q, "fmu_cases", "quick.", lo=0, hi=10000)
    fmu = FmuCheckSpec(n_fmu, r.number(fc, "tolerance", "fmu_check.", default=1e-6,
                                       lo=0.0, lo_open=True, hi=1.0))
    if not (gust.enabled or turb.enabled or taxi.enabled):
        r.add("gust.enabled, turbulence.enabled, taxi.enabled: all false (allowed: at least one)")
    if r.problems:
        raise CampaignError(r.problems, source)
    camp = Campaign(
        name=name, source=source + (" (quick)" if quick else ""), aircraft_path=ac_path,
        aircraft_text=ac_text, aircraft_sha256=_aircraft_sha256(ac_text, ac),
        engines=engines, stations=stations, potato_pairs=tuple(pairs), n_critical=n_critical,
        masses=masses, flight_points=tuple(fps), gust=gust, turbulence=turb, taxi=taxi,
        mounts=tuple(mounts), fmu_check=fmu, has_gear=has_gear, notes=notes)
    n = count_cases(camp)
    if n > MAX_CASES:
        raise CampaignError([f"the campaign expands to {n} cases (allowed: <= {MAX_CASES})"],
                            source)
    if n == 0:
        raise CampaignError([("the campaign expands to no case (check the flight points, fuel "
                             "fractions, gradients and mounts)")], source)
    return camp


def load_campaign(path: str | Path | None = None, *, quick: bool = False,
                  aircraft: str | None = None, tuned_dir: str | Path | None = None) -> Campaign:
    """Read and validate a campaign file (default: the built-in one).

    Relative paths in the file (aircraft, mount files) are taken from the
    file's folder; ``aircraft`` (a path from the command line) overrides the
    file's aircraft.  Raises :class:`CampaignError` listing every problem,
    including an unreadable file or invalid TOML.
    """
    p = Path(path) if path else default_campaign_path()
    source = f"campaign file {str(p)!r}" if path else "built-in default campaign"
    fail = file_failer("campaign file", p, CampaignError) if path else (
        lambda cause: CampaignError([f"the built-in campaign {cause}"], source))
    data = parse_toml(read_text(p, limits.CAMPAIGN_FILE_MAX_BYTES, fail), limits.TOML_MAX_DEPTH,
                      fail)
    return parse_campaign(data, source, base=p.resolve().parent, quick=quick, aircraft=aircraft,
                          tuned_dir=tuned_dir)


