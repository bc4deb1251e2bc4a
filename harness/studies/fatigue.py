"""Study 6, ``fatigue``: the paper's spectral summation of fatigue damage for
the lower and upper wing panels at the outer engine station, and the
resource increase coefficients T̄_N (lower) and T̄_V (upper) against
l̄ = l_x1/l_x2 (figure 7 of the paper).

``python -m harness fatigue [--out DIR] [--quick] [--aircraft FILE] [--processes N]
[--mount tuned|default|FILE] [--tuned-dir DIR] [--schemes fig1,fig2] [--l-bars 0.2,0.4,...]
[--histories DIR] [--check-duration S] [--quick-tuning]``

Method (the aircraft file's ``[fatigue]`` table gives every number):

1. Stress.  σ = M_x / W at the section ``fatigue.section``
   (``outer.wing_section``), W = ``W_lower`` or ``W_upper`` [m³]; the
   stress PSD is G_σ(f) = G_M(f) / W², G_M the analytic one-sided PSD of the
   bending moment increment from the model (no mean stress: the 1 g stress
   is not in the increment and is not corrected for).
2. Regimes.  *Taxi*: ground, V = 10 m/s, runway of Houbolt coefficient
   ``runway_roughness`` over 0.1 .. 20 Hz (the taxi study's band), nose and
   main gear a wheelbase apart.  *Turbulence*: flight, V = 100 m/s, von
   Kármán, L = 762 m, σ_w = ``turbulence_sigma``, 0 .. 20 Hz.  No fuel (the
   paper's cases).
3. Damage per hour of each regime by Dirlik (:func:`epw_mmae.fatigue.dirlik_damage`)
   and by the narrow-band formula (:func:`epw_mmae.fatigue.narrow_band_damage`),
   with the panels' S-N curves N S_a^k = C through (S_a, N_ref)
   (:meth:`epw_mmae.fatigue.SNCurve.from_point`).
4. Service profile.  D = d_turb · turbulence_hours + d_taxi · taxi_hours
   (Miner, :func:`epw_mmae.fatigue.combine_damage`).  T̄ = D_original / D_modified
   (:func:`epw_mmae.fatigue.resource_ratio`): > 1 is a longer life.  The
   headline uses Dirlik.
5. Check against rainflow counting.  The stress histories of the FMU runs of
   the ``taxi`` and ``turbulence`` studies (``taxi_history.npz``,
   ``turbulence_history.npz`` in ``--histories``, default OUT/../taxi and
   OUT/../turbulence; run here into OUT/check when missing or made for other
   settings) are rainflow counted (:func:`epw_mmae.fatigue.rainflow_damage`,
   ASTM E1049; the ``rainflow`` package as a cross-check of the counting)
   and compared with Dirlik and narrow band from the PSD of the process the
   FMU was fed (with the input hold |sinc(fh)|²).  The sampling error of the
   rainflow damage is estimated by batch means over 8 blocks.  Expected:
   rainflow ≈ Dirlik; narrow band above rainflow (an upper bound for
   Gaussian loads, Rychlik 1993) by the Wirsching–Light factor
   λ(α₂, k) (J. Struct. Div. ASCE 106, 1980) for these broad-band spectra.
6. Figure 7.  For each l̄ (l_x1 = l̄·l_x2 of the outer engine, l_x2 kept, as
   ``tune`` varies it) both schemes are tuned afresh with
   :func:`harness.studies.tune.tune` at that l̄, each engine's bond for its own tones
   (an 11 × 11 map per engine and the full refinement, or the quick 7 × 7
   maps with ``--quick``; flutter margin checked) and T̄_N, T̄_V computed
   against the original mount at the same l̄; the points run in parallel.
   The production l̄ of the aircraft file is marked, and the headline T̄
   there uses the mounts of the harness's mount policy (:mod:`harness.toolkit`;
   ``--mount tuned``: the ``tune`` study's own tuned mounts in ``--tuned-dir``,
   default OUT/../tune, tuned first when missing); ``fatigue.json`` says which.

Files: ``fatigue_fig7.png``, ``fatigue_lbar.csv``, ``fatigue_damage.csv``,
``fatigue_rainflow.csv``, ``fatigue.json``, the tuned mounts of every l̄
point in ``mounts/``.

Why one module of about 800 lines: it is one study, the paper's figure 7
(the l̄ sweep with a tuning per point, the spectral damage of both panels over
the service profile, the rainflow check on FMU records, the figure and the
tables); the damage itself is the model's :mod:`epw_mmae.fatigue`.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import shutil
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from epw_mmae import fatigue as fat
from epw_mmae import inputs as epw_inputs
from epw_mmae import spectral
from epw_mmae.aircraft import Aircraft
from epw_mmae.engines import EngineInputs, preset_inputs
from epw_mmae.frequency import runway_psd_freq, runway_transfer, transfer
from epw_mmae.statespace import build_model

from ..cli import add_study_arguments, print_summary, scheme_list, study_kwargs
from ..fmu_run import run_parallel, save_mount
from ..mounts import mounts_as_dict, resolve_mounts
from ..toolkit import (
    aircraft_key,
    mount_from_json,
    mount_to_json,
    prepare_aircraft,
    write_csv,
    write_json,
)
from ..welch import input_hold
from .taxi import F_MAX as TAXI_F_MAX
from .taxi import F_MIN as TAXI_F_MIN
from .taxi import V_TAXI
from .turbulence import V_FLIGHT, gust_psd

# units of the rainflow-check columns (the others are names or [1])
RAINFLOW_UNITS = {"k": "1", "record_s": "s", "alpha2": "1", "rainflow_per_hour": "1/h",
                  "dirlik_per_hour": "1/h", "narrow_band_per_hour": "1/h",
                  "rainflow_over_dirlik": "1", "rainflow_over_narrow_band": "1",
                  "wirsching_light": "1", "rainflow_rel_error": "1",
                  "rainflow_package_over_epw": "1", "rms_stress_history": "Pa",
                  "rms_stress_psd": "Pa"}

__all__ = [
    "DEFAULT_L_BARS",
    "SECONDS_PER_HOUR",
    "fatigue_study",
    "panel_curves",
    "plot_fig7",
    "rainflow_check",
    "regime_damage",
    "register",
    "resource_coefficients",
    "service_damage",
    "stress_spectra",
    "summary",
    "sweep_l_bars",
    "sweep_tuning",
    "sweep_tuning_cases",
    "wirsching_light_factor",
]

SECONDS_PER_HOUR = 3600.0
DEFAULT_L_BARS = (0.2, 0.4, 0.6, 0.8, 1.0, 1.2, 1.4)
QUICK_L_BARS = (0.4, 0.8, 1.2)
PANELS = ("lower", "upper")
METHODS = ("dirlik", "narrow_band")


# --------------------------------------------------------------------------
# damage from spectra
# --------------------------------------------------------------------------

def panel_curves(fs) -> dict[str, fat.SNCurve]:
    """S-N curves of the lower and upper panels from the aircraft file's
    fatigue table (N S_a^k = C through (S_a, N_ref))."""
    return {"lower": fat.SNCurve.from_point(fs.S_a_lower, fs.N_ref, fs.k_lower,
                                            f"lower panel, k = {fs.k_lower:g}"),
            "upper": fat.SNCurve.from_point(fs.S_a_upper, fs.N_ref, fs.k_upper,
                                            f"upper panel, k = {fs.k_upper:g}")}


def _output(fs) -> str:
    """The bending-moment output of the fatigue section."""
    return f"{fs.section}.M_x"


def _moduli(fs) -> dict[str, float]:
    return {"lower": float(fs.W_lower), "upper": float(fs.W_upper)}


def stress_spectra(ac: Aircraft, mounts: Mapping[str, Mapping[str, EngineInputs]], *,
                   V_taxi: float = V_TAXI, V_flight: float = V_FLIGHT, rho: float = 1.225,
                   f_taxi=(TAXI_F_MIN, TAXI_F_MAX), f_turb_max: float = 20.0,
                   n_f: int = 4000, L: float = epw_inputs.CS25_TURBULENCE_SCALE_M,
                   ground=None, flight=None) -> dict:
    """Analytic one-sided PSDs per Hz of the bending moment at the fatigue
    section in the two regimes, per mount.

    Returns {regime: {"f": f [Hz], "M": {scheme: G_M [N²m²/Hz]}}} for the
    regimes ``taxi`` (runway A = fatigue.runway_roughness at V_taxi) and
    ``turbulence`` (von Kármán σ = fatigue.turbulence_sigma at V_flight).
    ``ground``/``flight`` are prebuilt models (``build_model``) to reuse."""
    fs = ac.fatigue
    sec = _output(fs)
    out = {}
    ground = ground or build_model(ac, "ground", V=V_taxi, rho=rho)
    f = np.linspace(f_taxi[0], f_taxi[1], n_f)
    G = runway_psd_freq(f, V_taxi, fs.runway_roughness)
    out["taxi"] = {"f": f, "M": {s: np.abs(runway_transfer(
        ground.system(m), f, [sec], ac.wheelbase, V_taxi)[:, 0]) ** 2 * G
        for s, m in mounts.items()}}
    flight = flight or build_model(ac, "flight", V=V_flight, rho=rho)
    f = np.linspace(0.0, f_turb_max, n_f + 1)[1:]
    G = epw_inputs.von_karman_psd_freq(f, V_flight, L, fs.turbulence_sigma)
    out["turbulence"] = {"f": f, "M": {s: np.abs(transfer(
        flight.system(m), f, [sec], "gust.w_y")[:, 0]) ** 2 * G for s, m in mounts.items()}}
    return out


def regime_damage(f: np.ndarray, G_M: np.ndarray, fs, T: float = SECONDS_PER_HOUR) -> dict:
    """Damage over T [s] (default one hour) of each panel by Dirlik and
    narrow band for a bending-moment PSD G_M [N²m²/Hz], with the stress
    statistics (RMS [Pa], N₀ [1/s], α₂ [1])."""
    curves = panel_curves(fs)
    W = _moduli(fs)
    out = {}
    for p in PANELS:
        m = spectral.spectral_moments(f, np.asarray(G_M, float) / W[p] ** 2)
        out[p] = {"dirlik": fat.dirlik_damage(m, T, curves[p]),
                  "narrow_band": fat.narrow_band_damage(m, T, curves[p]),
                  "rms_stress": float(spectral.rms(m)),
                  "N0": float(spectral.zero_crossing_rate(m)),
                  "alpha2": float(spectral.bandwidth_alpha2(m))}
    return out


def service_damage(per_hour: Mapping[str, Mapping], fs) -> dict:
    """Spectral summation over the service profile: per panel and method,
    D = Σ_regime d_regime · hours_regime, and the regime shares."""
    hours = {"turbulence": float(fs.turbulence_hours), "taxi": float(fs.taxi_hours)}
    out = {}
    for p in PANELS:
        out[p] = {}
        for meth in METHODS:
            regs = [fat.DamageRegime(per_hour[r][p][meth], hours[r], r) for r in hours]
            tot = fat.combine_damage(regs)
            out[p][meth] = {"total": tot,
                            "share": {r.name: r.total / tot if tot > 0 else float("nan")
                                      for r in regs}}
    return out


def resource_coefficients(service: Mapping[str, Mapping], method: str = "dirlik") -> dict:
    """T̄_N (lower) and T̄_V (upper) = D_original / D_scheme for each
    released scheme in ``service`` (scheme -> :func:`service_damage`)."""
    o = service["original"]
    return {s: {"T_N": fat.resource_ratio(o["lower"][method]["total"], v["lower"][method]["total"]),
                "T_V": fat.resource_ratio(o["upper"][method]["total"], v["upper"][method]["total"])}
            for s, v in service.items() if s != "original"}


def wirsching_light_factor(alpha2: float, k: float) -> float:
    """Wirsching–Light correction λ = a + (1 - a)(1 - ε)^b of the narrow-band
    damage for a broad-band Gaussian process, ε = √(1 - α₂²),
    a = 0.926 - 0.033 k, b = 1.587 k - 2.323 (Wirsching & Light, J. Struct.
    Div. ASCE 106 (1980) 1593): rainflow ≈ λ · narrow band."""
    eps = math.sqrt(max(0.0, 1.0 - alpha2 ** 2))
    a = 0.926 - 0.033 * k
    b = 1.587 * k - 2.323
    return a + (1.0 - a) * (1.0 - eps) ** b


def _all_damage(ac: Aircraft, mounts, **kw) -> dict:
    spectra = stress_spectra(ac, mounts, **kw)
    per_hour = {s: {r: regime_damage(spectra[r]["f"], spectra[r]["M"][s], ac.fatigue)
                    for r in spectra} for s in mounts}
    service = {s: service_damage(per_hour[s], ac.fatigue) for s in mounts}
    return {"per_hour": per_hour, "service": service,
            "T": resource_coefficients(service, "dirlik"),
            "T_narrow_band": resource_coefficients(service, "narrow_band"), "spectra": spectra}


# --------------------------------------------------------------------------
# rainflow check on FMU histories
# --------------------------------------------------------------------------

def _batch_rel_error(stress: np.ndarray, sn: fat.SNCurve, n_blocks: int = 8) -> float:
    """Relative standard error of the rainflow damage of a record by batch
    means: std of the block damages / √n_blocks / their mean."""
    blocks = np.array_split(stress, n_blocks)
    d = np.array([fat.rainflow_damage(b, sn) for b in blocks])
    if np.mean(d) <= 0.0:
        return float("nan")
    return float(np.std(d, ddof=1) / math.sqrt(n_blocks) / np.mean(d))


def _rainflow_package_damage(stress: np.ndarray, sn: fat.SNCurve) -> float | None:
    """Miner damage from the ``rainflow`` package's counting (cross-check)."""
    try:
        import rainflow
    except ImportError:
        return None
    rc = np.array([(r, c) for r, c in rainflow.count_cycles(stress)], float).reshape(-1, 2)
    return sn.damage(0.5 * rc[:, 0], rc[:, 1])


def rainflow_check(history: Mapping[str, np.ndarray], meta: Mapping, ac: Aircraft) -> list[dict]:
    """Rainflow damage of the FMU stress histories of one regime against
    Dirlik and narrow band of the PSD of the process that was fed.

    ``history``: ``time`` and ``<section>@<scheme>`` arrays as written by
    the taxi and turbulence studies; ``meta`` their settings (regime, speed,
    input PSD, step, the mount values of each scheme)."""
    fs = ac.fatigue
    curves = panel_curves(fs)
    W = _moduli(fs)
    step = float(meta["step"])
    if meta["regime"] == "taxi":
        model = build_model(ac, "ground", V=meta["V"], rho=meta["rho"])
        f = np.linspace(meta["f_min"], meta["f_max"], 4000)
        G = runway_psd_freq(f, meta["V"], meta["A"])
    else:
        model = build_model(ac, "flight", V=meta["V"], rho=meta["rho"])
        f = np.linspace(0.0, meta["f_max"], 4001)[1:]
        G = gust_psd(meta["method"], meta["V"], meta["sigma"], meta["L"],
                     f_lo=meta.get("f_lo_phases", 0.0), f_hi=0.5 / step)(f)
    sec = _output(fs)
    rows = []
    T_rec = None
    for key in history:
        if "@" not in key or key.split("@")[0] != sec:
            continue
        scheme = key.split("@")[1]
        mount = mount_from_json(meta["mount_values"][scheme])
        sysm = model.system(mount)
        if meta["regime"] == "taxi":
            H = runway_transfer(sysm, f, [sec], ac.wheelbase, meta["V"])[:, 0]
        else:
            H = transfer(sysm, f, [sec], "gust.w_y")[:, 0]
        G_M = np.abs(H) ** 2 * G * input_hold(f, step)
        y = np.asarray(history[key], float)
        y = y - np.mean(y)
        T_rec = len(y) * step
        for p in PANELS:
            stress = y / W[p]
            m = spectral.spectral_moments(f, G_M / W[p] ** 2)
            d_rf = fat.rainflow_damage(stress, curves[p]) * SECONDS_PER_HOUR / T_rec
            d_pkg = _rainflow_package_damage(stress, curves[p])
            d_dk = fat.dirlik_damage(m, SECONDS_PER_HOUR, curves[p])
            d_nb = fat.narrow_band_damage(m, SECONDS_PER_HOUR, curves[p])
            a2 = float(spectral.bandwidth_alpha2(m))
            rows.append({
                "regime": meta["regime"], "scheme": scheme, "panel": p, "k": curves[p].k,
                "record_s": T_rec, "alpha2": a2,
                "rainflow_per_hour": d_rf, "dirlik_per_hour": d_dk, "narrow_band_per_hour": d_nb,
                "rainflow_over_dirlik": d_rf / d_dk, "rainflow_over_narrow_band": d_rf / d_nb,
                "wirsching_light": wirsching_light_factor(a2, curves[p].k),
                "rainflow_rel_error": _batch_rel_error(stress, curves[p]),
                "rainflow_package_over_epw": (d_pkg * SECONDS_PER_HOUR / T_rec / d_rf
                                              if d_pkg is not None and d_rf > 0 else None),
                "rms_stress_history": float(np.std(stress)),
                "rms_stress_psd": float(spectral.rms(m)),
            })
    return rows


def _load_history(path: Path) -> tuple[dict, dict] | None:
    if not path.is_file():
        return None
    with np.load(path) as z:
        meta = json.loads(str(z["meta"]))
        hist = {k: z[k] for k in z.files if k != "meta"}
    return hist, meta


def _history_ok(meta: Mapping, ac: Aircraft, aircraft, fuel_fraction) -> bool:
    """A stored history fits the fatigue regimes of this aircraft."""
    fs = ac.fatigue
    if meta.get("aircraft", "") != str(aircraft or "") or \
            meta.get("fuel_fraction") != fuel_fraction or "mount_values" not in meta:
        return False
    if meta["regime"] == "taxi":
        return (meta.get("A") is not None and math.isclose(meta["A"], fs.runway_roughness)
                and math.isclose(meta["V"], V_TAXI))
    return (math.isclose(meta["sigma"], fs.turbulence_sigma) and
            math.isclose(meta["V"], V_FLIGHT))


# --------------------------------------------------------------------------
# the l-bar sweep (one worker per point)
# --------------------------------------------------------------------------

SWEEP_GRID = 11   # grid points per axis of each engine's map at an l-bar point (full tuning)


SWEEP_ENGINES = ("outer",)   # the engines whose l_x1 the sweep varies


def sweep_l_bars(ac: Aircraft, quick: bool, l_bars: Sequence[float] | None = None) -> list[float]:
    """The l̄ points of the sweep: ``l_bars`` (default 0.2 .. 1.4 by 0.2,
    quick 0.4, 0.8, 1.2) and the production l̄ of the outer engine, sorted.

    An aircraft whose airframe is modal data (``[airframe]``) carries its
    engines in that data at their production place, so the sweep, which
    moves the outer engine, has the production point alone (an ``l_bars``
    with another point is refused, naming it)."""
    e_out = ac.engine("outer")
    l_prod = e_out.l_x1 / e_out.l_x2
    if getattr(ac, "airframe", None) is not None:
        other = [float(l) for l in (l_bars or ()) if not math.isclose(l, l_prod, abs_tol=1e-9)]
        if other:
            raise ValueError(f"l_bars: {other} (allowed with [airframe]: the production "
                             f"l-bar {l_prod:.6g} alone; the modal data hold the engine at "
                             "its place)")
        return [float(l_prod)]
    l_bars = list(QUICK_L_BARS if quick else DEFAULT_L_BARS) if l_bars is None else list(l_bars)
    if not any(math.isclose(l, l_prod, abs_tol=1e-9) for l in l_bars):
        l_bars.append(l_prod)
    return sorted(float(l) for l in l_bars)


def sweep_tuning_cases(aircraft, fuel_fraction, l_bars, engines, schemes,
                       tune_quick: bool) -> list[dict]:
    """The tunings of the l̄ sweep, one case per l̄ point and scheme (each
    independent of the others: :func:`sweep_tuning` runs one anywhere, e.g.
    beside the other studies of a report)."""
    return [{"aircraft": aircraft, "fuel_fraction": fuel_fraction, "l_bar": float(lb),
             "l_bar_engines": tuple(engines), "scheme": s, "tune_quick": bool(tune_quick)}
            for lb in l_bars for s in schemes]


def sweep_tuning(case: Mapping) -> dict:
    """Tune one scheme at one l̄ point (a case of :func:`sweep_tuning_cases`)."""
    from .tune import tune

    t0 = time.perf_counter()
    tmp = Path(tempfile.mkdtemp(prefix="epw_fatigue_"))
    try:
        with contextlib.redirect_stderr(io.StringIO()):     # the tuner's own progress bars
            # each engine gets its own map: 11 x 11 (21 x 21 in the tune
            # study) with the full refinement keeps a point near 30 s
            r = tune(case["scheme"], quick=case["tune_quick"], out=tmp,
                     aircraft=case["aircraft"], l_bar=case["l_bar"],
                     l_bar_engines=case["l_bar_engines"], fuel_fraction=case["fuel_fraction"],
                     verify_fmu=False, processes=1, plot=False, save=False, robust=False,
                     n_grid=None if case["tune_quick"] else SWEEP_GRID)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    # each engine has its own tuned bond
    return {"l_bar": case["l_bar"], "scheme": case["scheme"],
            "tuned": {"engines": {e: {"b": v["b"], "d": v["d"]}
                                  for e, v in r["optimum"]["engines"].items()},
                      "damping_gain": r["damping_gain"],
                      "flutter_ok": r["flutter"]["optimum_ok"]},
            "mount_start_values": r["mount_start_values"],
            "seconds": time.perf_counter() - t0}


def _lbar_point(case: Mapping) -> dict:
    """The damages at one l̄ with the tunings of its schemes (``case``:
    the sweep's settings and ``tunings``, :func:`sweep_tuning` results)."""
    from .tune import result_mount

    t0 = time.perf_counter()
    tuned, tuned_mounts = {}, {}
    for s in case["schemes"]:
        t = case["tunings"][s]
        tuned[s] = t["tuned"]
        tuned_mounts[s] = result_mount(t)
    ac = prepare_aircraft(case["aircraft"], case["fuel_fraction"], case["l_bar"],
                          case["l_bar_engines"])
    mounts = {"original": preset_inputs(ac, "original")}
    mounts.update(tuned_mounts)
    dm = _all_damage(ac, mounts)
    return {"l_bar": case["l_bar"], "tuned": tuned,
            "mounts": {s: mount_to_json(mm) for s, mm in mounts.items()},
            "T": dm["T"], "T_narrow_band": dm["T_narrow_band"],
            "service": dm["service"],
            "seconds": time.perf_counter() - t0 + sum(case["tunings"][s]["seconds"]
                                                       for s in case["schemes"])}


# --------------------------------------------------------------------------
# the study: run, statistics, files
# --------------------------------------------------------------------------

def _sweep(aircraft, fuel_fraction, l_bars, engines, schemes, tune_quick, processes, progress,
           mount_dir: Path, tunings=None) -> tuple[list[dict], list[Path]]:
    """The l̄ points, each tuned afresh (every point and scheme in parallel,
    or ``tunings``: the :func:`sweep_tuning` results of
    :func:`sweep_tuning_cases`, made elsewhere); their tuned mounts written
    into ``mount_dir``."""
    t_cases = sweep_tuning_cases(aircraft, fuel_fraction, l_bars, engines, schemes, tune_quick)
    if tunings is None:
        tunings = run_parallel(sweep_tuning, t_cases, processes=processes,
                               desc="fatigue l-bar points (tuning each)" if progress else "")
    by = {(t["l_bar"], t["scheme"]): t for t in tunings}
    missing = [(c["l_bar"], c["scheme"]) for c in t_cases if (c["l_bar"], c["scheme"]) not in by]
    if missing:
        raise ValueError(f"fatigue: the sweep's tunings lack the points (l-bar, scheme) {missing}")
    cases = [{"aircraft": aircraft, "fuel_fraction": fuel_fraction, "l_bar": float(lb),
              "l_bar_engines": tuple(engines), "schemes": tuple(schemes),
              "tunings": {s: by[(float(lb), s)] for s in schemes}}
             for lb in l_bars]
    sweep = run_parallel(_lbar_point, cases, processes=processes,
                         desc="fatigue l-bar points (damage)" if progress else "")
    files = []
    for pt in sweep:
        for s in schemes:
            files.append(save_mount(
                mount_dir / f"tuned_{s}_lbar{pt['l_bar']:.3f}.json",
                mount_from_json(pt["mounts"][s]),
                {"scheme": s, "l_bar": pt["l_bar"], "l_bar_engines": list(engines),
                 "engines": pt["tuned"][s]["engines"], "quick": tune_quick,
                 "study": "harness.studies.fatigue", "aircraft": aircraft_key(aircraft),
                 "fuel_fraction": fuel_fraction}))
    return sweep, files


def _rainflow(ac: Aircraft, aircraft, fuel_fraction, schemes, histories_dir: Path, out: Path,
              quick: bool, check_duration, mount, tuned_dir, processes, fmu, progress):
    """The rainflow check on the FMU histories of the taxi and turbulence
    studies (run here into ``out/check`` when missing or made for other
    settings), and the resource ratio of each regime from them.  Returns
    (rows, {regime: history file}, ratio rows)."""
    fs = ac.fatigue
    checks: list[dict] = []
    check_src = {}
    for regime in ("taxi", "turbulence"):
        path = histories_dir / regime / f"{regime}_history.npz"
        got = _load_history(path)
        if got is None or not _history_ok(got[1], ac, aircraft, fuel_fraction):
            check_out = out / "check" / regime
            dur = check_duration if check_duration is not None else (150.0 if quick else 600.0)
            kw = {"out": check_out, "quick": quick, "duration": dur, "processes": processes, "fmu": fmu,
                      "progress": progress, "fuel_fraction": fuel_fraction,
                      "schemes": ("original",) + tuple(schemes), "mount": mount, "tuned_dir": tuned_dir}
            if regime == "taxi":
                from .taxi import taxi_study
                taxi_study(aircraft, roughness=fs.runway_roughness, **kw)
            else:
                from .turbulence import turbulence_study
                turbulence_study(aircraft, sigma=fs.turbulence_sigma, outputs=(_output(fs),),
                                 **kw)
            path = check_out / f"{regime}_history.npz"
            got = _load_history(path)
        check_src[regime] = str(path)
        checks += rainflow_check(got[0], got[1], ac)
    # resource ratios per regime from rainflow counting of the FMU histories
    # (both mounts see the same input realisation, so the ratio is much more
    # precise than either damage) against the spectral ratios of the same runs
    ratio_check = []
    by = {(c["regime"], c["scheme"], c["panel"]): c for c in checks}
    for (regime, scheme, panel), c in by.items():
        o = by.get((regime, "original", panel))
        if scheme == "original" or o is None:
            continue
        ratio_check.append({
            "regime": regime, "scheme": scheme, "panel": panel,
            "T_rainflow": o["rainflow_per_hour"] / c["rainflow_per_hour"],
            "T_dirlik": o["dirlik_per_hour"] / c["dirlik_per_hour"],
            "T_narrow_band": o["narrow_band_per_hour"] / c["narrow_band_per_hour"]})
    return checks, check_src, ratio_check


def _write_files(out: Path, ac: Aircraft, schemes, sweep, prod, mounts, checks, l_prod,
                 headline_T, headline_label) -> list[Path]:
    """fatigue_lbar.csv, fatigue_damage.csv, fatigue_rainflow.csv, fatigue_fig7.png."""
    files = []
    rows = []
    for pt in sweep:
        r = [pt["l_bar"]]
        for s in schemes:
            r += [pt["T"][s]["T_N"], pt["T"][s]["T_V"], pt["T_narrow_band"][s]["T_N"],
                  pt["T_narrow_band"][s]["T_V"]]
            for e in ac.engine_names:
                r += [pt["tuned"][s]["engines"][e]["b"], pt["tuned"][s]["engines"][e]["d"]]
            r += [pt["tuned"][s]["damping_gain"]]
        rows.append(r)
    hdr = ["l_bar [1]"]
    for s in schemes:
        hdr += [f"T_N_{s} [1]", f"T_V_{s} [1]", f"T_N_{s}_narrow_band [1]",
                f"T_V_{s}_narrow_band [1]"]
        for e in ac.engine_names:
            hdr += [f"b_{s}_{e} [N.m/rad]", f"d_{s}_{e} [N.m.s/rad]"]
        hdr += [f"damping_gain_{s} [1]"]
    files.append(write_csv(out / "fatigue_lbar.csv", hdr, rows))
    drows = []
    for s in mounts:
        for r in ("turbulence", "taxi"):
            for p in PANELS:
                d = prod["per_hour"][s][r][p]
                drows.append((s, r, p, d["dirlik"], d["narrow_band"], d["rms_stress"], d["N0"],
                              d["alpha2"], mounts[s].source))
        for p in PANELS:
            t = prod["service"][s][p]
            drows.append((s, "service", p, t["dirlik"]["total"], t["narrow_band"]["total"], "",
                          "", "", mounts[s].source))
    files.append(write_csv(out / "fatigue_damage.csv",
                           ["scheme", "regime", "panel",
                            "damage_dirlik [1 per h; service: total]",
                            "damage_narrow_band [1 per h; service: total]",
                            "rms_stress [Pa]", "N0 [1/s]", "alpha2 [1]", "mount_source"], drows))
    if checks:
        keys = list(checks[0].keys())
        files.append(write_csv(out / "fatigue_rainflow.csv",
                               [f"{k} [{RAINFLOW_UNITS[k]}]" if k in RAINFLOW_UNITS else k
                                for k in keys],
                               [[c[k] if c[k] is not None else "" for k in keys]
                                for c in checks]))
    files.append(plot_fig7(out / "fatigue_fig7.png", sweep, schemes, l_prod, headline_T,
                           headline_label))
    return files


_HEADLINE_LABEL = {"tuned": "tune-study mount", "default": "aircraft-file default",
                   "file": "mount file"}


def fatigue_study(aircraft: str | Path | None = None, *, out: str | Path = "results/fatigue",
                  quick: bool = False, fuel_fraction: float = 0.0,
                  l_bars: Sequence[float] | None = None, schemes: Sequence[str] = ("fig1", "fig2"),
                  production_schemes: Sequence[str] = (), mount: str | Path = "tuned",
                  tuned_dir: str | Path | None = None, histories_dir: str | Path | None = None,
                  tune_quick: bool | None = None, rainflow: bool = True,
                  check_duration: float | None = None, processes: int | None = None,
                  fmu: str | Path | None = None, progress: bool = True,
                  sweep_tunings: Sequence[Mapping] | None = None) -> dict:
    """The fatigue study (see the module notes).

    Parameters
    ----------
    aircraft : path, optional
        Aircraft file with a ``[fatigue]`` table (default: the built-in example).
    out : path
        Output folder.
    quick : bool
        Three l̄ points and short check runs.
    fuel_fraction : float
        Wing fuel [1] (the paper's cases: none).
    l_bars : sequence of float, optional
        l̄ points of figure 7 (default 0.2 .. 1.4 by 0.2, quick 0.4, 0.8,
        1.2); the production l̄ of the file is always added.
    schemes : sequence of str
        Released schemes (the l̄ sweep and the production l̄).
    production_schemes : sequence of str
        Further released schemes evaluated at the production l̄ only, with
        the tune study's mounts (e.g. ``fig2t``, the other reading of
        figure 2), without a sweep.
    mount, tuned_dir :
        The mounts of the headline at the production l̄ (and of the check
        runs made here): ``tuned``, ``default`` or a mount file (one
        released scheme); the tune study's folder (default ``out/../tune``),
        see :func:`harness.mounts.resolve_mount`.
    histories_dir : path, optional
        Folder holding ``taxi/taxi_history.npz`` and
        ``turbulence/turbulence_history.npz`` (default ``out/..``).
    tune_quick : bool, optional
        Quick tuning (7 × 7 map) at each l̄ point; default: as ``quick``
        (a full tuning, as the ``tune`` study's, costs ~10 s per scheme and
        point on one core).
    rainflow : bool
        Do the rainflow check.
    check_duration : float, optional
        Seconds of data of the check runs made here when no history fits
        (default 600, quick 150).
    processes : int, optional
        Parallel workers.
    fmu : path, optional
        FMU for the check runs.
    sweep_tunings : sequence of dict, optional
        The l̄ sweep's tunings made already (:func:`sweep_tuning` of each
        case of :func:`sweep_tuning_cases` with this study's l̄ points,
        schemes and ``tune_quick``): what a report runs beside the other
        studies' tunings.

    Returns
    -------
    dict (JSON-serialisable)
        ``production``: damages per regime and panel, service totals and
        T̄ at the production l̄ (``headline``: with the mounts of ``mount``);
        ``lbar_sweep``: T̄_N, T̄_V per scheme and l̄ with the tuned mounts;
        ``rainflow_check``: rows per regime, scheme and panel; ``mounts``;
        ``files``.
    """
    t_start = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tuned_dir = out.parent / "tune" if tuned_dir is None else Path(tuned_dir)   # check runs too
    histories_dir = out.parent if histories_dir is None else Path(histories_dir)
    tune_quick = quick if tune_quick is None else bool(tune_quick)
    ac = prepare_aircraft(aircraft, fuel_fraction)
    if ac.fatigue is None:
        raise ValueError("fatigue: the aircraft file has no [fatigue] table")
    fs = ac.fatigue
    engines = SWEEP_ENGINES
    e_out = ac.engine("outer")
    l_prod = e_out.l_x1 / e_out.l_x2
    l_bars = sweep_l_bars(ac, quick, l_bars)

    # ---- run and statistics: the production l-bar with the study's mounts
    # (the headline), the l-bar sweep, the rainflow check
    extra = tuple(s for s in production_schemes if s not in schemes)
    all_schemes = tuple(schemes) + extra
    mounts = resolve_mounts(ac, ("original",) + all_schemes, mount, tuned_dir,
                            aircraft=aircraft, fuel_fraction=fuel_fraction, quick=quick, fmu=fmu,
                            processes=processes)
    prod = _all_damage(ac, {s: m.inputs for s, m in mounts.items()})
    sweep, mount_files = _sweep(aircraft, fuel_fraction, l_bars, engines, schemes, tune_quick,
                                processes, progress, out / "mounts", sweep_tunings)
    prod_sweep = min(sweep, key=lambda p: abs(p["l_bar"] - l_prod))
    headline_src = "; ".join(f"{s}: {mounts[s].source}" for s in all_schemes)
    kinds = {mounts[s].kind for s in all_schemes}
    headline_label = _HEADLINE_LABEL[kinds.pop()] if len(kinds) == 1 else "study mounts"
    checks, check_src, ratio_check = ([], {}, [])
    if rainflow:
        checks, check_src, ratio_check = _rainflow(
            ac, aircraft, fuel_fraction, schemes, histories_dir, out, quick, check_duration,
            mount, tuned_dir, processes, fmu, progress)

    # ---- files
    files = mount_files + _write_files(out, ac, schemes, sweep, prod, mounts, checks, l_prod,
                                       prod["T"], headline_label)

    def _per_hour(s):
        return {r: {p: {k: v for k, v in prod["per_hour"][s][r][p].items()}
                    for p in PANELS} for r in ("turbulence", "taxi")}
    result = {
        "study": "fatigue",
        "aircraft": str(aircraft or "built-in example"), "fuel_fraction": fuel_fraction,
        "section": fs.section,
        "panels": {"lower": {"W": fs.W_lower, "k": fs.k_lower, "S_a": fs.S_a_lower},
                   "upper": {"W": fs.W_upper, "k": fs.k_upper, "S_a": fs.S_a_upper},
                   "N_ref": fs.N_ref},
        "service_profile": {"turbulence_hours": fs.turbulence_hours,
                            "taxi_hours": fs.taxi_hours,
                            "turbulence_sigma": fs.turbulence_sigma,
                            "runway_roughness": fs.runway_roughness},
        "regimes": {"taxi": {"V": V_TAXI, "band_hz": [TAXI_F_MIN, TAXI_F_MAX]},
                    "turbulence": {"V": V_FLIGHT, "band_hz": [0.0, 20.0], "L": 762.0}},
        "definition": ("T_N (lower panel), T_V (upper) = D_original / D_modified of the service "
                       "profile (Dirlik damage, spectral summation over turbulence and taxi)"),
        "production": {
            "l_bar": l_prod, "mount_sources": {s: m.source for s, m in mounts.items()},
            "per_hour": {s: _per_hour(s) for s in mounts},
            "service": prod["service"], "T": prod["T"], "T_narrow_band": prod["T_narrow_band"],
            "headline": {"T": prod["T"], "source": headline_src},
            "sweep_T_at_production": prod_sweep["T"]},
        "lbar_sweep": {"l_bar_engines": list(engines), "tune_quick": tune_quick,
                       "points": [{k: v for k, v in pt.items() if k != "mounts"}
                                  for pt in sweep]},
        "rainflow_check": checks, "rainflow_histories": check_src,
        "regime_ratio_check": ratio_check,
        "mounts": mounts_as_dict(mounts),
        "files": [str(Path(p).relative_to(out)) for p in files],
    }
    for s in all_schemes:
        result[f"resource_gain_lower_{s}"] = prod["T"][s]["T_N"]
        result[f"resource_gain_upper_{s}"] = prod["T"][s]["T_V"]
    result["elapsed_s"] = time.perf_counter() - t_start
    write_json(out / "fatigue.json", result)
    return result


def plot_fig7(path: Path, sweep, schemes, l_prod: float, headline,
              headline_label: str = "tune-study mount") -> Path:
    """Figure 7: T̄_N and T̄_V against l̄, fig1 solid, fig2 dashed, the
    production l̄ marked."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lb = [p["l_bar"] for p in sweep]
    styles = {"fig1": ("k", "-", "o"), "fig2": ("C3", "--", "s"), "fig2t": ("C1", ":", "^")}
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5), sharex=True)
    for ax, key, name in ((axes[0], "T_N", "lower panel  T_N"), (axes[1], "T_V",
                                                                   "upper panel  T_V")):
        for s in schemes:
            c, ls, mk = styles.get(s, ("C0", ":", "^"))
            ax.plot(lb, [p["T"][s][key] for p in sweep], color=c, ls=ls, marker=mk, ms=4,
                    label=f"{s} (tuned at each l-bar)")
            ax.plot([l_prod], [headline[s][key]], marker="*", color=c, ms=12, ls="none",
                    label=f"{s} at the production l-bar, {headline_label}")
        for s in headline:
            if s not in schemes:          # production-only schemes (no sweep)
                ax.plot([l_prod], [headline[s][key]], marker="P", color="C1", ms=9, ls="none",
                        label=f"{s} at the production l-bar (no sweep)")
        ax.axvline(l_prod, color="0.4", ls=":", lw=1.2)
        ax.text(l_prod, ax.get_ylim()[0], " production l-bar", fontsize=7, va="bottom",
                color="0.3")
        ax.axhline(1.0, color="0.6", lw=0.8)
        ax.set_xlabel("l-bar = l_x1 / l_x2 of the outer engine [1]")
        ax.set_ylabel(f"resource increase coefficient {key} [1]")
        ax.set_title(name, fontsize=10)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle("Resource increase of the wing panels at the outer engine station "
                 "(Dirlik, service profile of the aircraft file)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def summary(res: dict) -> dict:
    """The JSON summary of a :func:`fatigue_study` result (what the command
    prints): the resource coefficients T̄_N, T̄_V [1] at the production l̄
    (Dirlik, the study's mounts) and over the l̄ sweep, the rainflow check
    (rainflow / Dirlik, rainflow / narrow band [1] per regime, scheme and
    panel), the mounts, the files."""
    pr = res["production"]
    return {
        "study": "fatigue", "section": res["section"], "l_bar_production": pr["l_bar"],
        "units": {"T_*": "1 (D_original / D_modified)", "l_bar*": "1",
                  "rainflow_over_*": "1"},
        **{k: v for k, v in res.items() if k.startswith("resource_gain_")},
        "T_production": pr["headline"]["T"], "T_production_source": pr["headline"]["source"],
        "T_sweep": {f"{p['l_bar']:.3f}": p["T"] for p in res["lbar_sweep"]["points"]},
        "rainflow_check": {f"{c['regime']}/{c['scheme']}/{c['panel']}":
                           {"rainflow_over_dirlik": c["rainflow_over_dirlik"],
                            "rainflow_over_narrow_band": c["rainflow_over_narrow_band"]}
                           for c in res["rainflow_check"]},
        "mounts": res["mounts"], "files": res["files"], "seconds": round(res["elapsed_s"], 2)}


def _cmd(args) -> int:
    l_bars = [float(v) for v in args.l_bars.split(",")] if args.l_bars else None
    res = fatigue_study(**study_kwargs(args), l_bars=l_bars, schemes=args.schemes,
                        histories_dir=args.histories or None,
                        check_duration=args.check_duration,
                        tune_quick=True if args.quick_tuning else None, progress=False)
    return print_summary(summary(res))


_DESCRIPTION = ("Spectral summation of fatigue damage (Dirlik, narrow band; rainflow check on "
                "FMU histories) for the lower and upper wing panels at the outer engine, and "
                "the resource increase coefficients T_N, T_V against l_x1/l_x2 with a tuned "
                "mount at each point.")


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``fatigue`` sub-command."""
    p = subparsers.add_parser("fatigue", description=_DESCRIPTION,
                              help="spectral fatigue of the wing panels; resource coefficients "
                                   "vs l-bar (figure 7)")
    add_study_arguments(p, "results/fatigue", "three l-bar points, short checks")
    p.add_argument("--schemes", type=scheme_list, default=("fig1", "fig2"),
                   help="released schemes, comma-separated (default: fig1,fig2)")
    p.add_argument("--l-bars", default="", help="comma-separated l-bar points")
    p.add_argument("--histories", default="",
                   help="folder with taxi/ and turbulence/ histories (default OUT/..)")
    p.add_argument("--check-duration", type=float, default=None,
                   help="seconds of data of the check runs made here when no history fits "
                        "(default 600, quick 150)")
    p.add_argument("--quick-tuning", action="store_true",
                   help="quick (7 x 7) tuning at every l-bar point (default: as --quick)")
    p.set_defaults(func=_cmd)
    return p
