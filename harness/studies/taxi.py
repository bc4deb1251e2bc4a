"""Study 4, ``taxi``: the wing bending moment at the outer engine station while
taxiing on a rough runway (figure 6 of the paper), through the FMU.

``python -m harness taxi [--out DIR] [--quick] [--aircraft FILE] [--processes N]
[--mount tuned|default|FILE] [--tuned-dir DIR] [--schemes fig2,...] [--roughness C|1.6e-5]
[--profile FILE] [--duration S] [--seed N] [--V M/S]``

The case of the paper: ground speed V = 10 m/s, no fuel.  The runway is

* a roughness PSD in the power-law (Houbolt) form Φ(Ω) = A/Ω² [m² per rad/m]:
  an ISO 8608 class letter (``A`` .. ``D``, :func:`epw_mmae.inputs.iso8608_roughness`)
  or the coefficient A [m] itself; default the aircraft file's
  ``fatigue.runway_roughness`` (ISO class C when the file has none); a random
  profile with that PSD is synthesised as a sum of harmonics with random
  phases and Rayleigh amplitudes, an exactly Gaussian process
  (:func:`epw_mmae.inputs.synthesize_profile`), between the wavelengths that
  the band ``f_min .. f_max`` [Hz] maps to at V (Ω = 2πf/V); or
* a measured profile file: two columns, distance [m] and elevation [m]
  (comma or white space separated; ``#`` comments and a header line are
  skipped), resampled to V·h and detrended (mean and slope removed).

The FMU is driven with ``on_ground = true``, ``V = 10`` and the two runway
inputs: the nose gear meets the profile first, the main gear ``ac.wheelbase``
metres (wheelbase / V seconds) later, h_nose(t) = z(x_wb + V t),
h_main(t) = z(V t).  Each input is sampled at the step midpoints (the FMU holds
it over the step; see :mod:`harness.fmu_run`).  After the start-up transient
(8 time constants of the slowest mode, see :func:`settle_time`) the one-sided
PSD of ``outer.wing_section.M_x`` is estimated by Welch's method (Hann
segments, 50 % overlap) and compared with the model's analytic PSD
|H_nose + H_main e^{-jω x_wb/V}|² G_h(f)
(:func:`epw_mmae.frequency.runway_transfer`, G_h = (2π/V) A/(2πf/V)² per Hz
over the synthesised band).  The analytic curve seen through the Welch window
(:func:`expected_welch_psd`) is what the estimate scatters about, with the
statistical error of :func:`welch_dof`: that comparison is exact up to the
input hold (|sinc(f h)|², above 0.97 up to 10 Hz at h = 0.01 s).  RMS and N₀
come both ways: from the analytic PSD (Rice's N₀ = √(m₂/m₀)/2π) and from the
FMU record (standard deviation, zero up-crossings counted on the samples;
counting misses double crossings within a step, so the record's N₀ is
compared with the sampled-process rate arccos(ρ_h)/(2πh),
:func:`sampled_crossing_rate`, which is 2-3 % below Rice's here).

Mounts: ``original`` (the aircraft file) and ``fig2`` (the engine released
about the axis a-a, figure 2 of the paper), by the harness's mount policy
(:mod:`harness.toolkit`: ``--mount tuned``, the ``tune`` study's
``tuned_fig2.json`` in ``--tuned-dir``, default ``OUT/../tune``, tuned first
when missing; ``default``; or a mount file); ``taxi.json`` says which.

Files written into ``out``: ``taxi_psd.png`` (figure 6, normalised by the
peak of the original mount's analytic PSD), ``taxi_psd.csv`` (Welch grid),
``taxi_psd_analytic.csv`` (fine grid), ``taxi_statistics.csv``, ``taxi.json``
and ``taxi_history.npz`` (the FMU time histories, reused by the fatigue
study's rainflow check).

The spectra and statistics of the records are :mod:`harness.welch`'s.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.signal as sig
from epw_mmae import inputs as epw_inputs
from epw_mmae.aircraft import Aircraft
from epw_mmae.frequency import runway_psd_freq, runway_transfer
from epw_mmae.statespace import LinearSystem, build_model

from ..cli import add_record_arguments, add_study_arguments, print_summary, record_kwargs
from ..fmu_run import fmu_path, run_parallel
from ..mounts import mounts_as_dict, study_setup
from ..toolkit import (
    case_parameters,
    json_default,
    mount_to_json,
    prepare_aircraft,
    run_fmu_case,
    write_csv,
    write_json,
)
from ..welch import (
    WelchExpectation,
    input_hold,
    periodic_at,
    record_lengths,
    sampled_crossing_rate,
    series_statistics,
    settle_steps,
    spectrum_statistics,
    welch_check,
    welch_dof,
    welch_psd,
    welch_records,
)

__all__ = [
    "F_MAX",
    "F_MIN",
    "OUTPUT",
    "V_TAXI",
    "RunwaySpec",
    "gear_elevations",
    "load_profile",
    "plot_taxi",
    "register",
    "runway_spec",
    "summary",
    "taxi_study",
]

#: the load of figure 6: wing bending moment at the outer engine station [N m]
OUTPUT = "outer.wing_section.M_x"
V_TAXI = 10.0          # [m/s] ground speed of the paper's taxi case
STEP = 0.01            # [s] communication step
F_MIN = 0.1            # [Hz] lowest frequency of the synthesised runway (100 m wavelength at 10 m/s)
F_MAX = 20.0           # [Hz] highest (0.5 m wavelength); the 30 retained modes reach ~35 Hz


# --------------------------------------------------------------------------
# the runway
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class RunwaySpec:
    """The runway of a taxi run.

    Attributes
    ----------
    A : float or None
        Houbolt roughness coefficient [m] (None for a measured profile).
    label : str
        Where it comes from.
    profile_file : str or None
        Measured profile (distance [m], elevation [m]).
    """

    A: float | None
    label: str
    profile_file: str | None = None


def runway_spec(ac: Aircraft, roughness: str | float | None = None,
                profile: str | Path | None = None) -> RunwaySpec:
    """The runway from the options: a measured ``profile`` file, else
    ``roughness`` (ISO 8608 class letter or Houbolt A [m]), else the
    aircraft file's ``fatigue.runway_roughness``, else ISO class C."""
    if profile:
        return RunwaySpec(None, f"measured profile {profile}", str(profile))
    if roughness is None or roughness == "":
        if ac.fatigue is not None:
            A = float(ac.fatigue.runway_roughness)
            return RunwaySpec(A, f"aircraft file fatigue.runway_roughness, A = {A:.4g} m")
        A = epw_inputs.iso8608_roughness("C")
        return RunwaySpec(A, f"ISO 8608 class C, A = {A:.4g} m")
    if isinstance(roughness, str) and roughness.strip().upper() in epw_inputs.ISO8608_GD_N0:
        cls = roughness.strip().upper()
        A = epw_inputs.iso8608_roughness(cls)
        return RunwaySpec(A, f"ISO 8608 class {cls}, A = {A:.4g} m")
    try:
        A = float(roughness)
    except (TypeError, ValueError):
        raise ValueError(f"roughness: {roughness!r} is neither an ISO 8608 class (A, B, C, D) "
                         "nor a Houbolt coefficient A [m]") from None
    if not (math.isfinite(A) and A > 0.0):
        raise ValueError(f"roughness: A = {A!r} m is not allowed (allowed: finite, > 0)")
    return RunwaySpec(A, f"Houbolt A = {A:.4g} m")


def load_profile(path: str | Path, dx: float) -> epw_inputs.Profile:
    """A measured runway profile, resampled to ``dx`` [m] and detrended.

    The file has two columns, distance [m] (strictly increasing) and
    elevation [m], separated by commas or white space; lines starting with
    ``#`` and non-numeric lines (a header) are skipped.  Returns x from 0 in
    steps of dx and z with its mean and linear trend removed (a trend is a
    slope of the runway, not roughness)."""
    rows, problems = [], []
    for i, line in enumerate(Path(path).read_text(encoding="utf-8").splitlines(), 1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.replace(",", " ").replace(";", " ").split()
        try:
            vals = [float(p) for p in parts[:2]]
        except ValueError:
            if rows:
                problems.append(f"line {i}: {s!r} is not two numbers")
            continue        # a header line before the data
        if len(vals) < 2:
            problems.append(f"line {i}: expected two columns, got {s!r}")
            continue
        rows.append(vals)
    if len(rows) < 4 and not problems:
        problems.append(f"only {len(rows)} data lines (at least 4 needed)")
    a = np.asarray(rows, float).reshape(-1, 2)
    if a.size and not np.all(np.isfinite(a)):
        problems.append("values must be finite")
    elif a.shape[0] > 1 and np.any(np.diff(a[:, 0]) <= 0.0):
        problems.append("distance must increase strictly")
    if problems:
        raise ValueError(f"profile file {str(path)!r}: " + "; ".join(problems))
    x0 = a[:, 0] - a[0, 0]
    x = np.arange(0.0, x0[-1] + 1e-9, dx)
    z = np.interp(x, x0, a[:, 1])
    z = sig.detrend(z, type="linear")
    return epw_inputs.Profile(x, z)


def gear_elevations(profile: epw_inputs.Profile, V: float, dt: float, n_steps: int,
                    wheelbase: float, periodic: bool) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """FMU inputs ``runway.h_nose`` and ``runway.h_main`` for ``n_steps`` steps.

    The main gear rolls over the profile from x = 0, the nose gear a
    wheelbase ahead: h_main(t) = z(V t), h_nose(t) = z(x_wb + V t), sampled
    at the step midpoints t_k + h/2 and given at t_k (the value the FMU holds
    over [t_k, t_k + h))."""
    x, z = profile
    t = np.arange(n_steps + 1) * dt
    s = V * (t + 0.5 * dt)
    if periodic:
        # a synthesised profile is a finite Fourier series below the Nyquist
        # wavenumber: evaluate it exactly at the shifted stations (linear
        # interpolation between samples would low-pass it by cos²(πf h))
        return {"runway.h_nose": (t, periodic_at(x, z, s + wheelbase)),
                "runway.h_main": (t, periodic_at(x, z, s))}
    if s[-1] + wheelbase > x[-1]:
        raise ValueError(f"the profile is {x[-1]:.1f} m long; the run needs "
                         f"{s[-1] + wheelbase:.1f} m (shorten the duration)")
    return {"runway.h_nose": (t, np.interp(s + wheelbase, x, z)),
            "runway.h_main": (t, np.interp(s, x, z))}


def _analytic_psd(sys: LinearSystem, f: np.ndarray, wheelbase: float, V: float,
                  G_in: Callable[[np.ndarray], np.ndarray], outputs=(OUTPUT,)) -> np.ndarray:
    H = runway_transfer(sys, f, list(outputs), wheelbase, V)
    return np.abs(H) ** 2 * G_in(f)[:, None]

# --------------------------------------------------------------------------
# the study: run, statistics, files
# --------------------------------------------------------------------------

def _runway_inputs(ac: Aircraft, rw: RunwaySpec, V: float, step: float, n_settle: int,
                   n_data: int, nperseg: int, f_min: float, f_max: float, seed: int):
    """The FMU's runway inputs for the run: (inputs, n_steps, n_data) — a
    measured profile shorter than the run shortens the data."""
    n_steps = n_settle + n_data
    dx = V * step
    wb = ac.wheelbase
    if rw.A is not None:
        Om_lo, Om_hi = 2 * np.pi * f_min / V, 2 * np.pi * f_max / V
        A = rw.A

        def psd_band(Om):
            Om = np.asarray(Om, float)
            return np.where((Om >= Om_lo) & (Om <= Om_hi), epw_inputs.runway_psd(Om, A), 0.0)
        length = V * (n_steps + 1) * step + wb + 10 * dx
        prof = epw_inputs.synthesize_profile(psd_band, length, dx, np.random.default_rng(seed),
                                             omega_min=Om_lo, random_amplitude=True)
        periodic = True
    else:
        prof = load_profile(rw.profile_file, dx)
        periodic = False
        avail = int((prof.x[-1] - wb) / dx) - 2
        if avail < n_steps:
            if avail <= n_settle + 4 * nperseg:
                raise ValueError(f"profile {rw.profile_file}: {prof.x[-1]:.0f} m is too short "
                                 f"for a run at {V:g} m/s (need more than "
                                 f"{(n_settle + 4 * nperseg) * dx + wb:.0f} m)")
            n_steps = avail
            n_data = n_steps - n_settle
    return gear_elevations(prof, V, step, n_steps, wb, periodic), n_steps, n_data


def _input_psd(rw: RunwaySpec, h_nose: np.ndarray, V: float, step: float, nperseg: int,
               f_min: float, f_max: float) -> tuple[Callable, str]:
    """The one-sided elevation PSD per Hz [m²/Hz] of the analytic side and
    its label: the Houbolt PSD over the band, or the Welch PSD of the
    measured profile's nose-gear elevation ``h_nose`` (after the transient)."""
    if rw.A is not None:
        def G_in(f):
            f = np.asarray(f, float)
            g = np.zeros_like(f)
            m = (f >= f_min) & (f <= f_max)
            g[m] = runway_psd_freq(f[m], V, rw.A)
            return g
        return G_in, f"Houbolt A = {rw.A:.4g} m, {f_min:g}..{f_max:g} Hz"
    fi, Pi = welch_psd(h_nose, step, nperseg)

    def G_meas(f):
        f = np.asarray(f, float)
        g = np.interp(f, fi, Pi)
        return np.where((f >= f_min) & (f <= f_max), g, 0.0)
    return G_meas, "Welch PSD of the measured profile"


def _statistics(schemes, systems, records, mounts, G_in, wb: float, V: float, step: float,
                nperseg: int, n_data: int, f_min: float, f_max: float) -> dict:
    """The analytic PSD (fine grid, and seen through the Welch window with the
    input hold), the Welch PSD of each FMU record and their statistics."""
    we = WelchExpectation(step, nperseg, f_min, f_max, pad=max(8, 16384 // nperseg))
    f_fine = we.nu
    hold = input_hold(f_fine, step)
    S_fine = {s: _analytic_psd(systems[s], f_fine, wb, V, G_in)[:, 0] for s in schemes}
    nu = welch_dof(n_data, nperseg)
    welch, expected = welch_records(records, {s: S_fine[s] * hold for s in schemes}, we, step,
                                    nperseg)
    per = {}
    for s in schemes:
        fw, Pw = welch[s]
        ana = spectrum_statistics(f_fine, S_fine[s])
        ser = series_statistics(records[s], step)
        band = (fw >= f_min) & (fw <= f_max)
        wst = spectrum_statistics(fw[band], Pw[band])
        per[s] = {
            "mount_source": mounts[s].source,
            "rms_analytic": ana["rms"][0], "rms_fmu": ser["rms"], "rms_fmu_welch": wst["rms"][0],
            "N0_analytic": ana["N0"][0], "N0_fmu": ser["N0"], "N0_fmu_welch": wst["N0"][0],
            # what counting the FMU's samples should give (input hold included)
            "N0_analytic_sampled": float(sampled_crossing_rate(f_fine, S_fine[s] * hold,
                                                               step)[0]),
            "alpha2_analytic": ana["alpha2"][0],
            **welch_check(fw, Pw, we.f, expected[s], nu, nperseg, f_min, f_max),
        }
    ref = float(np.max(S_fine["original"])) if "original" in S_fine else float(
        np.max(next(iter(S_fine.values()))))
    return {"we": we, "f_fine": f_fine, "S_fine": S_fine, "nu": nu, "schemes": per,
            "welch": welch, "expected": expected, "S_ref": ref}


def _write_files(out: Path, schemes, st: dict, records, t0: float, u_data, meta: dict,
                 V: float, runway_label: str, mounts) -> list[Path]:
    """taxi_psd.csv, taxi_psd_analytic.csv, taxi_statistics.csv,
    taxi_history.npz, taxi_psd.png."""
    files = []
    S_fine, welch, expected, ref = st["S_fine"], st["welch"], st["expected"], st["S_ref"]
    fw = next(iter(welch.values()))[0]
    n_e = len(next(iter(expected.values())))
    hdr = ["f_hz"]
    cols = [fw[:n_e]]
    for s in schemes:
        hdr += [f"S_analytic_{s}", f"S_expected_welch_{s}", f"S_welch_fmu_{s}"]
        cols += [st["we"].at_bins(S_fine[s]), expected[s], welch[s][1][:n_e]]
    files.append(write_csv(out / "taxi_psd.csv", [h + " [N2m2/Hz]" if h != "f_hz" else h
                                                   for h in hdr], zip(*cols)))
    files.append(write_csv(out / "taxi_psd_analytic.csv",
                           ["f_hz"] + [f"S_analytic_{s} [N2m2/Hz]" for s in schemes]
                           + [f"S_bar_{s} [1]" for s in schemes],
                           zip(st["f_fine"], *[S_fine[s] for s in schemes],
                               *[S_fine[s] / ref for s in schemes])))
    stat_rows = [(s, r["rms_analytic"], r["rms_fmu"], r["rms_fmu_welch"], r["rms_rel_error"],
                  r["N0_analytic"], r["N0_analytic_sampled"], r["N0_fmu"], r["N0_fmu_welch"],
                  r["N0_rel_error"], mounts[s].kind, r["mount_source"])
                 for s, r in st["schemes"].items()]
    files.append(write_csv(out / "taxi_statistics.csv",
                           ["scheme", "rms_analytic [N m]", "rms_fmu [N m]",
                            "rms_fmu_welch [N m]", "rms_rel_error [1]", "N0_analytic [1/s]",
                            "N0_analytic_sampled [1/s]", "N0_fmu [1/s]", "N0_fmu_welch [1/s]",
                            "N0_rel_error [1]", "mount", "mount_source"], stat_rows))
    hist = {"t0": t0, "step": meta["step"],
            "h_nose": u_data["runway.h_nose"].astype(np.float32),
            "h_main": u_data["runway.h_main"].astype(np.float32)}
    for s in schemes:
        hist[f"{OUTPUT}@{s}"] = records[s].astype(np.float32)
    np.savez_compressed(out / "taxi_history.npz", meta=json.dumps(meta, default=json_default),
                        **hist)
    files.append(out / "taxi_history.npz")
    files.append(plot_taxi(out / "taxi_psd.png", st["f_fine"], S_fine, welch, ref, V,
                           runway_label, {s: mounts[s].source for s in schemes}))
    return files


def taxi_study(aircraft: str | Path | None = None, *, out: str | Path = "results/taxi",
               quick: bool = False, V: float = V_TAXI, rho: float = 1.225,
               fuel_fraction: float = 0.0, roughness: str | float | None = None,
               profile: str | Path | None = None, schemes: Sequence[str] = ("original", "fig2"),
               mount: str | Path = "tuned", tuned_dir: str | Path | None = None,
               duration: float | None = None, step: float = STEP, f_min: float = F_MIN,
               f_max: float = F_MAX, nperseg: int | None = None, seed: int = 2020,
               processes: int | None = None, fmu: str | Path | None = None,
               progress: bool = True) -> dict:
    """Taxi study: Welch PSD of ``outer.wing_section.M_x`` from the FMU against
    the analytic PSD, original mount against the released scheme(s).

    Parameters
    ----------
    aircraft : path, optional
        Aircraft file (default: the built-in example).
    out : path
        Folder for the files (created).
    quick : bool
        Short run (150 s of data, coarser Welch segments).
    V, rho : float
        Ground speed [m/s] and air density [kg/m³] (aerodynamics are off on
        the ground).
    fuel_fraction : float
        Wing fuel [1]; the paper's case has none.
    roughness : str or float, optional
        ISO 8608 class letter or Houbolt A [m] (default: see :func:`runway_spec`).
    profile : path, optional
        Measured profile file instead of a roughness PSD.
    schemes : sequence of str
        Mounts compared (``original``, ``fig1``, ``fig2``, ``fig2t``).
    mount, tuned_dir :
        The released schemes' mounts: ``tuned``, ``default`` or a mount file;
        the tune study's folder (default ``out/../tune``), see
        :func:`harness.mounts.resolve_mount`.
    duration : float, optional
        Seconds of data after the transient (default 1800, quick 150).
    step : float
        Communication step [s].
    f_min, f_max : float
        Band of the synthesised runway and of the analytic statistics [Hz].
    nperseg : int, optional
        Welch segment length (default 2048, quick 1024 samples).
    seed : int
        Seed of the random profile.
    processes : int, optional
        Parallel FMU runs (default: the cores).
    fmu : path, optional
        The FMU (default: ``dist/EnginePylonWing.fmu``, built when stale).

    Returns
    -------
    dict
        JSON-serialisable: the runway, the settings, per scheme the mount
        source, RMS [N m] and N₀ [1/s] analytic / FMU (series and Welch),
        the band comparison of the Welch estimate with its expectation,
        ``mounts`` and the files written.
    """
    t_start = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    duration, nperseg = record_lengths(quick, duration, nperseg)
    if not (math.isfinite(V) and V > 0.0):
        raise ValueError(f"taxi: V = {V!r} m/s (allowed: finite, > 0)")
    if prepare_aircraft(aircraft, fuel_fraction).wheelbase <= 0.0:
        raise ValueError("taxi: the aircraft has no nose and main gear (wheelbase 0)")
    ac, mounts = study_setup(aircraft, fuel_fraction, schemes, mount, tuned_dir, out,
                             quick=quick, fmu=fmu, processes=processes)
    rw = runway_spec(ac, roughness, profile)

    # ---- run: the runway and the FMU runs, in parallel
    model = build_model(ac, "ground", V=V, rho=rho)
    systems = {s: model.system(m.inputs) for s, m in mounts.items()}
    n_settle = settle_steps(systems.values(), step)
    u, n_steps, n_data = _runway_inputs(ac, rw, V, step, n_settle, round(duration / step),
                                        nperseg, f_min, f_max, seed)
    fmu = Path(fmu) if fmu else fmu_path()
    params = case_parameters(ac, aircraft, V, rho, True)
    cases = [{"stop_time": n_steps * step, "step": step, "outputs": [OUTPUT], "inputs": u,
              "parameters": params, "mount": mounts[s].inputs, "fmu": str(fmu)}
             for s in schemes]
    runs = run_parallel(run_fmu_case, cases, processes=processes,
                        desc="taxi FMU runs" if progress else "")
    sel = slice(n_settle + 1, None)      # rows after the transient (row k is t = k h)
    records = {s: run[OUTPUT][sel] for s, run in zip(schemes, runs)}
    u_data = {k: v[1][sel] for k, v in u.items()}

    # ---- statistics
    G_in, input_label = _input_psd(rw, u_data["runway.h_nose"], V, step, nperseg, f_min, f_max)
    st = _statistics(schemes, systems, records, mounts, G_in, ac.wheelbase, V, step, nperseg,
                     n_data, f_min, f_max)
    res_s, S_fine = st["schemes"], st["S_fine"]

    # ---- files
    meta = {"regime": "taxi", "V": V, "rho": rho, "fuel_fraction": fuel_fraction,
            "aircraft": str(aircraft or ""), "runway": rw.label, "A": rw.A,
            "f_min": f_min, "f_max": f_max, "step": step, "output": OUTPUT,
            "mounts": {s: mounts[s].source for s in schemes}, "input_psd": input_label,
            "mount_values": {s: mount_to_json(mounts[s].inputs) for s in schemes}}
    files = _write_files(out, schemes, st, records, runs[0]["time"][sel][0], u_data, meta, V,
                         rw.label, mounts)

    result = {
        "study": "taxi",
        "case": {"V": V, "rho": rho, "fuel_fraction": fuel_fraction, "on_ground": True,
                 "aircraft": str(aircraft or "built-in example"), "wheelbase": ac.wheelbase},
        "runway": {"label": rw.label, "A": rw.A, "profile_file": rw.profile_file,
                   "f_min_hz": f_min, "f_max_hz": f_max, "seed": seed,
                   "analytic_input_psd": input_label},
        "output": OUTPUT,
        "simulation": {"step": step, "settle_s": n_settle * step, "data_s": n_data * step,
                       "welch_nperseg": nperseg, "welch_dof": st["nu"],
                       "welch_bin_rel_error": math.sqrt(2.0 / st["nu"])},
        "normalisation": {"S_ref": st["S_ref"], "what": "peak of the original mount's analytic "
                                                        "PSD"},
        "schemes": res_s,
        "mounts": mounts_as_dict(mounts),
        "files": [str(p.name) for p in files],
    }
    if "original" in res_s:
        for s in schemes:
            if s == "original":
                continue
            o, m = res_s["original"], res_s[s]
            result[f"rms_ratio_{s}"] = {"analytic": m["rms_analytic"] / o["rms_analytic"],
                                        "fmu": m["rms_fmu"] / o["rms_fmu"]}
            result[f"peak_ratio_{s}"] = float(np.max(S_fine[s]) / np.max(S_fine["original"]))
    result["elapsed_s"] = time.perf_counter() - t_start
    write_json(out / "taxi.json", result)
    return result


def plot_taxi(path: Path, f_fine, S_fine: Mapping[str, np.ndarray],
              welch: Mapping[str, tuple], ref: float, V: float, runway: str,
              mounts: Mapping[str, str]) -> Path:
    """Figure 6: normalised PSD of M_x at the outer engine wing section,
    linear (as the paper) and logarithmic; analytic lines, FMU Welch
    estimates as thin lines."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    styles = {"original": ("C0", "-"), "fig1": ("C2", "-."), "fig2": ("C3", "--"),
              "fig2t": ("C1", ":")}
    fig, axes = plt.subplots(2, 1, figsize=(9, 8), sharex=True)
    for s, S in S_fine.items():
        c, ls = styles.get(s, ("k", ":"))
        fw, Pw = welch[s]
        for ax in axes:
            ax.plot(fw, Pw / ref, color=c, lw=0.7, alpha=0.55,
                    label=f"{s}: FMU, Welch")
            ax.plot(f_fine, S / ref, color=c, ls=ls, lw=1.8, label=f"{s}: analytic")
    axes[0].set_ylabel("normalised PSD  S_M / S_M,max  [1]")
    axes[1].set_ylabel("normalised PSD [1]")
    axes[1].set_yscale("log")
    axes[1].set_ylim(1e-6, 2.0)
    axes[1].set_xlabel("frequency f [Hz]")
    axes[0].set_xlim(0.0, 12.0)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    src = "; ".join(f"{s}: {m}" for s, m in mounts.items() if s != "original")
    axes[0].set_title(f"Taxi at {V:g} m/s, no fuel: M_x at the outer engine wing section\n"
                      f"runway {runway}", fontsize=10)
    fig.text(0.01, 0.005, src[:180], fontsize=7)
    fig.tight_layout(rect=(0, 0.02, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)

# --------------------------------------------------------------------------
# command line
# --------------------------------------------------------------------------

def summary(res: dict) -> dict:
    """The JSON summary of a :func:`taxi_study` result (what the command
    prints): per scheme RMS [N m] and N₀ [1/s] analytic and from the FMU
    record, with the record's relative standard error and the largest |z|
    of the 0.5 Hz bands; the RMS ratios; the mounts; the files."""
    keys = ("rms_analytic", "rms_fmu", "rms_rel_error", "N0_analytic", "N0_analytic_sampled",
            "N0_fmu", "N0_rel_error", "band_max_abs_z")
    s = {"study": "taxi", "output": res["output"], "V": res["case"]["V"],
         "runway": res["runway"]["label"], "data_s": res["simulation"]["data_s"],
         "units": {"V": "m/s", "data_s": "s", "rms_*": "N.m", "N0_*": "1/s",
                   "*_rel_error": "1", "band_max_abs_z": "1", "rms_ratio_*": "1"},
         "schemes": {k: {q: v[q] for q in keys} for k, v in res["schemes"].items()}}
    s.update({k: v for k, v in res.items() if k.startswith(("rms_ratio_", "peak_ratio_"))})
    s.update({"mounts": res["mounts"], "files": res["files"],
              "seconds": round(res["elapsed_s"], 2)})
    return s


def _cmd(args) -> int:
    res = taxi_study(**record_kwargs(args), roughness=args.roughness,
                     profile=args.profile or None)
    return print_summary(summary(res))


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``taxi`` sub-command."""
    p = subparsers.add_parser(
        "taxi", help="taxi on a rough runway: PSD of M_x at the outer engine (figure 6)",
        description="Taxi at 10 m/s without fuel on a runway of given roughness (or a measured "
                    "profile): Welch PSD of the wing bending moment at the outer engine station "
                    "from the FMU against the analytic PSD, original mount vs the figure-2 "
                    "scheme.")
    add_study_arguments(p, "results/taxi", "short run")
    add_record_arguments(p, ("fig2",), V_TAXI, "ground speed [m/s] (default 10)", 2020)
    p.add_argument("--roughness", default=None,
                   help="ISO 8608 class A..D or Houbolt coefficient A [m] (default: the "
                        "aircraft file's fatigue.runway_roughness)")
    p.add_argument("--profile", default="",
                   help="measured runway profile: two columns, distance [m], elevation [m]")
    p.set_defaults(func=_cmd)
    return p
