"""Study 4, ``taxi``: the wing bending moment at the outer engine station while
taxiing on a rough runway (figure 6 of the paper), through the FMU.

``python -m harness taxi [--out DIR] [--quick] [--aircraft FILE] [--roughness C|1.6e-5]
[--profile FILE] [--tuned-dir DIR] [--mount FILE] [--duration S] [--seed N]``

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
about the axis a-a, figure 2 of the paper): the tuned mount file
``tuned_fig2.json`` of the ``tune`` study when one is found (``--mount`` or
``--tuned-dir``, default ``OUT/../tune``, where ``tune`` writes) when one
is found that was tuned for this aircraft and fuel, else the scheme default
of the aircraft file; the result says which.

Files written into ``out``: ``taxi_psd.png`` (figure 6, normalised by the
peak of the original mount's analytic PSD), ``taxi_psd.csv`` (Welch grid),
``taxi_psd_analytic.csv`` (fine grid), ``taxi_statistics.csv``, ``taxi.json``
and ``taxi_history.npz`` (the FMU time histories, reused by the fatigue
study's rainflow check).

The helpers for spectra of time series here (:func:`welch_psd`,
:func:`expected_welch_psd`, :func:`welch_dof`, :func:`band_comparison`,
:func:`series_statistics`, :func:`settle_time`, :func:`resolve_mount`) are
shared with the ``turbulence`` and ``fatigue`` studies.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import scipy.linalg as la
import scipy.signal as sig

from epw_mmae import inputs as epw_inputs
from epw_mmae import load_aircraft, spectral, with_overrides
from epw_mmae.aircraft import Aircraft
from epw_mmae.engines import EngineInputs, preset_inputs
from epw_mmae.frequency import runway_psd_freq, runway_transfer
from epw_mmae.statespace import LinearSystem, build_model

from .fmu_run import _jsonable as _json_default
from .fmu_run import fmu_parameters, fmu_path, load_mount, mount_header, run_parallel, simulate
from .cli import add_study_arguments

__all__ = [
    "OUTPUT", "RunwaySpec", "runway_spec", "load_profile", "study_aircraft", "resolve_mount",
    "settle_time", "welch_psd", "welch_dof", "WelchExpectation", "expected_welch_psd",
    "band_comparison",
    "series_statistics", "spectrum_statistics", "sampled_crossing_rate", "run_fmu_case",
    "gear_elevations",
    "mount_to_json", "mount_from_json",
    "taxi_study", "register",
]

#: the load of figure 6: wing bending moment at the outer engine station [N m]
OUTPUT = "outer.wing_section.M_x"
V_TAXI = 10.0          # [m/s] ground speed of the paper's taxi case
STEP = 0.01            # [s] communication step
F_MIN = 0.1            # [Hz] lowest frequency of the synthesised runway (100 m wavelength at 10 m/s)
F_MAX = 20.0           # [Hz] highest (0.5 m wavelength); the 30 retained modes reach ~35 Hz


# --------------------------------------------------------------------------
# shared helpers: aircraft, mounts, transients
# --------------------------------------------------------------------------

def study_aircraft(aircraft: str | Path | None = None, fuel_fraction: float | None = 0.0,
                   engines: Mapping[str, Mapping[str, float]] | None = None) -> Aircraft:
    """The aircraft of a study: the file (default the built-in example) with
    the study's fuel fraction (the paper's cases: no fuel) and engine
    overrides (``l_x1``, ``l_x2``)."""
    ac = load_aircraft(aircraft)
    return with_overrides(ac, fuel_fraction=fuel_fraction, engines=engines)


def resolve_mount(ac: Aircraft, scheme: str, tuned_dir: str | Path | None = None,
                  mount_file: str | Path | None = None, *, aircraft: str | Path | None = None,
                  fuel_fraction: float | None = 0.0) -> tuple[dict[str, EngineInputs], str]:
    """The engine inputs of a mount scheme and a sentence saying where they
    come from.

    ``original``: the aircraft file's mount.  ``fig1``/``fig2``/``fig2t``: the file
    ``mount_file`` when given, else ``<tuned_dir>/tuned_<scheme>.json`` (the
    ``tune`` study's optimum) when it exists and was tuned for this aircraft
    (``aircraft``), fuel fraction and the file's own l̄, else the scheme
    default of the aircraft file.  A mount file must name exactly the
    aircraft's engines.
    """
    if scheme == "original":
        return preset_inputs(ac, "original"), "original mount of the aircraft file"
    path = Path(mount_file) if mount_file else (
        Path(tuned_dir) / f"tuned_{scheme}.json" if tuned_dir else None)
    why = ""
    if path is not None and path.is_file():
        mount = load_mount(path)
        if set(mount) != set(ac.engine_names):
            raise ValueError(f"mount file {str(path)!r}: engines {sorted(mount)} but the aircraft "
                             f"has {sorted(ac.engine_names)}")
        meta = mount_header(path).get("meta", {})
        meta = meta if isinstance(meta, dict) else {}
        want = {"aircraft": str(Path(aircraft).resolve()) if aircraft else "",
                "fuel_fraction": fuel_fraction, "l_bar": None, "scheme": scheme}
        bad = [k for k, v in want.items() if k in meta and meta[k] != v]
        if mount_file or not bad:
            eng = meta.get("engines") if isinstance(meta.get("engines"), dict) else {}
            extra = "; ".join(f"{e}: b = {v['b']:.4g}, d = {v['d']:.4g}" for e, v in eng.items()
                              if isinstance(v, dict) and {"b", "d"} <= set(v))
            extra += ", quick tuning" if meta.get("quick") else ""
            return mount, f"tuned mount file {path}" + (f" ({extra})" if extra else "")
        why = f"; {path} was tuned for other {', '.join(bad)}"
    elif mount_file:
        raise FileNotFoundError(f"mount file {str(mount_file)!r} does not exist")
    elif path is not None:
        why = f"; no {path}"
    s = ac.schemes[scheme]
    return (preset_inputs(ac, scheme),
            f"scheme default of the aircraft file (bond {s.bond}: b = {s.b:g}, d = {s.d:g})"
            f"{why}")


def mount_to_json(mount: Mapping[str, EngineInputs]) -> dict:
    """Engine inputs as plain JSON (engine -> b_d, d_d, H_p)."""
    return {e: {"b_d": [float(v) for v in m.b_d], "d_d": [float(v) for v in m.d_d],
                "H_p": float(m.H_p)} for e, m in mount.items()}


def mount_from_json(d: Mapping) -> dict[str, EngineInputs]:
    """Inverse of :func:`mount_to_json`."""
    return {e: EngineInputs(tuple(v["b_d"]), tuple(v["d_d"]), float(v["H_p"]))
            for e, v in d.items()}


def settle_time(sys: LinearSystem, n_tau: float = 8.0, cap: float = 60.0,
                floor: float = 5.0) -> float:
    """Start-up transient to discard [s]: ``n_tau`` time constants 1/|Re λ|
    of the slowest decaying eigenvalue of ``sys`` (roots with |λ| < 1e-2 1/s,
    the neutral rigid-body ones of the free aircraft, left out), within
    [floor, cap]."""
    lam = la.eigvals(sys.A)
    sel = (np.abs(lam) > 1e-2) & (lam.real < 0.0)
    if not np.any(sel):
        return cap
    tau = 1.0 / np.min(-lam.real[sel])
    return float(min(cap, max(floor, n_tau * tau)))


# --------------------------------------------------------------------------
# shared helpers: spectra and statistics of sampled series
# --------------------------------------------------------------------------

def welch_psd(y: np.ndarray, dt: float, nperseg: int) -> tuple[np.ndarray, np.ndarray]:
    """One-sided Welch PSD per Hz of the columns of ``y`` (Hann segments of
    ``nperseg`` samples, 50 % overlap, segment means removed).

    Returns f [Hz] (n_f,) and P [unit²/Hz] (n_f,) or (n_f, n_ch)."""
    y = np.asarray(y, float)
    f, P = sig.welch(y, fs=1.0 / dt, window="hann", nperseg=nperseg, noverlap=nperseg // 2,
                     detrend="constant", scaling="density", axis=0)
    return f, P


def welch_dof(n: int, nperseg: int, noverlap: int | None = None) -> float:
    """Equivalent degrees of freedom ν of a Welch estimate (Hann window) of
    ``n`` samples: ν P̂/E[P̂] is about χ²_ν, so one bin has the relative
    standard error √(2/ν).

    ν = 2 K / (1 + 2 Σ_{m=1}^{K-1} (1 - m/K) ρ_m²), ρ_m = Σ_t w_t w_{t+mS} / Σ_t w_t²
    (Percival & Walden, Spectral analysis for physical applications, 1993,
    eq. 292b), K segments of shift S.
    """
    noverlap = nperseg // 2 if noverlap is None else noverlap
    S = nperseg - noverlap
    K = 1 + (n - nperseg) // S
    if K < 1:
        raise ValueError(f"welch_dof: {n} samples are fewer than one segment of {nperseg}")
    w = sig.get_window("hann", nperseg)
    w2 = np.sum(w * w)
    acc = 0.0
    for m in range(1, K):
        if m * S >= nperseg:
            break
        rho = np.sum(w[:nperseg - m * S] * w[m * S:]) / w2
        acc += (1.0 - m / K) * rho * rho
    return 2.0 * K / (1.0 + 2.0 * acc)


def _window_bin_correlation(nperseg: int, m_max: int = 4) -> np.ndarray:
    """ρ_m = |Σ w_t² e^{-2πi m t/N}| / Σ w_t², m = 0..m_max: the correlation of
    periodogram bins m apart for a locally white spectrum (ρ_m² is the
    correlation coefficient of their powers)."""
    w2 = sig.get_window("hann", nperseg) ** 2
    t = np.arange(nperseg)
    return np.array([abs(np.sum(w2 * np.exp(-2j * np.pi * m * t / nperseg))) / np.sum(w2)
                     for m in range(m_max + 1)])


class WelchExpectation:
    """E[P̂(f_k)] of a Welch estimate (Hann segments of ``nperseg``, any
    overlap) of a process whose one-sided PSD S vanishes outside
    [f_lo, f_hi]:

        E[P̂(f_k)] = ∫_0^∞ S(ν) [K(f_k - ν) + K(f_k + ν)] dν,
        K(ν) = |Σ_t w_t e^{-2πiνtΔt}|² Δt / Σ_t w_t²    (∫ K = 1 over one period),

    the PSD smeared by the window's spectral kernel (the bias of Welch's
    method near sharp resonance peaks).  S is sampled on the grid
    ``nu`` = j δ, δ = f_s/(nperseg·pad), on which K is an exact zero-padded
    FFT; the Welch bins f_k = k f_s/nperseg are every ``pad``-th point of it.

    Use: ``we = WelchExpectation(dt, nperseg, f_lo, f_hi)``; evaluate S on
    ``we.nu`` (n_ν,) or (n_ν, n_ch); ``we(S)`` gives E on ``we.f`` (bins up
    to f_hi + 4).
    """

    def __init__(self, dt: float, nperseg: int, f_lo: float, f_hi: float, pad: int = 8):
        fs = 1.0 / dt
        M = nperseg * pad
        self.delta = fs / M
        w = sig.get_window("hann", nperseg)
        Kc = np.abs(np.fft.fft(w, n=M)) ** 2 / (fs * np.sum(w * w))   # K(m δ), period M
        j = np.arange(max(1, int(math.ceil(f_lo / self.delta - 1e-9))),
                      int(math.floor(f_hi / self.delta + 1e-9)) + 1)
        self.j = j
        self.nu = j * self.delta
        n_k = min(nperseg // 2, int(math.ceil(f_hi * nperseg / fs)) + 4)
        k = np.arange(n_k + 1)
        self.f = k * fs / nperseg
        kp = (k * pad)[:, None]
        self._K = Kc[(kp - j[None, :]) % M] + Kc[(kp + j[None, :]) % M]
        self.pad = pad

    def __call__(self, S: np.ndarray) -> np.ndarray:
        E = (self._K @ np.asarray(S, float)) * self.delta
        E[0] *= 0.5     # the one-sided estimate does not double the zero-frequency bin
        return E

    def at_bins(self, S: np.ndarray) -> np.ndarray:
        """S on the grid ``nu`` picked at the Welch bins f_k (0 where a bin is
        outside the grid)."""
        S = np.asarray(S, float)
        out = np.zeros((self.f.size,) + S.shape[1:])
        idx = np.arange(self.f.size) * self.pad - self.j[0]
        ok = (idx >= 0) & (idx < self.j.size)
        out[ok] = S[idx[ok]]
        return out


def expected_welch_psd(psd: Callable[[np.ndarray], np.ndarray], dt: float, nperseg: int,
                       f_lo: float, f_hi: float, pad: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """(f_k, E[P̂(f_k)]) for a PSD given as a function of f [Hz] (see
    :class:`WelchExpectation`)."""
    we = WelchExpectation(dt, nperseg, f_lo, f_hi, pad)
    return we.f, we(psd(we.nu))


def _sum_variance(e: np.ndarray, rho2: np.ndarray, nu: float) -> float:
    """var Σ_i P̂_i ≈ (2/ν) Σ_i Σ_l E_i E_l ρ²_{|i-l|} for consecutive bins."""
    var = float(np.sum(e * e))
    for m in range(1, len(rho2)):
        if e.size > m:
            var += 2.0 * rho2[m] * float(np.sum(e[:-m] * e[m:]))
    return var * 2.0 / nu


def band_comparison(f: np.ndarray, P: np.ndarray, E: np.ndarray, nu: float, nperseg: int,
                    band_hz: float = 0.5, f_lo: float = 0.0, f_hi: float = np.inf,
                    rel_floor: float = 1e-3) -> list[dict]:
    """Welch estimate ``P`` against its expectation ``E`` (same grid f, one
    channel), summed over bands of ``band_hz``: ratio Σ P / Σ E, its
    standard error from ν (:func:`welch_dof`) and the bin correlation of the
    Hann window,

        var Σ_i P̂_i ≈ (2/ν) Σ_i Σ_l E_i E_l ρ²_{|i-l|},

    and z = (ratio - 1)/σ.  Bands whose expected power is below ``rel_floor``
    of the largest band are skipped (they carry no information).
    """
    P = np.asarray(P, float).reshape(-1)
    E = np.asarray(E, float).reshape(-1)
    n = min(P.size, E.size)
    f, P, E = f[:n], P[:n], E[:n]
    rho2 = _window_bin_correlation(nperseg) ** 2
    edges = np.arange(max(f_lo, f[1]), min(f_hi, f[-1]) + 1e-12, band_hz)
    rows = []
    for a, b in zip(edges[:-1], edges[1:]):
        sel = np.where((f >= a) & (f < b))[0]
        if sel.size == 0:
            continue
        e = E[sel]
        var = _sum_variance(e, rho2, nu)
        se = float(np.sum(e))
        rows.append({"f_lo": float(a), "f_hi": float(b), "expected": se,
                     "estimate": float(np.sum(P[sel])),
                     "ratio": float(np.sum(P[sel]) / se) if se > 0 else float("nan"),
                     "sigma": float(math.sqrt(var) / se) if se > 0 else float("nan")})
    if not rows:
        return rows
    top = max(r["expected"] for r in rows)
    rows = [r for r in rows if r["expected"] >= rel_floor * top]
    for r in rows:
        r["z"] = (r["ratio"] - 1.0) / r["sigma"]
    return rows


def series_statistics(y: np.ndarray, dt: float) -> dict[str, float]:
    """Mean, RMS about the mean and zero up-crossing rate N₀ [1/s] (of the
    mean-removed series, counted on the samples) of a sampled series."""
    y = np.asarray(y, float)
    mean = float(np.mean(y))
    x = y - mean
    up = int(np.count_nonzero((x[:-1] < 0.0) & (x[1:] >= 0.0)))
    return {"mean": mean, "rms": float(np.sqrt(np.mean(x * x))),
            "N0": up / ((y.size - 1) * dt)}


def sampled_crossing_rate(f: np.ndarray, psd: np.ndarray, dt: float) -> np.ndarray:
    """Zero up-crossing rate [1/s] of a stationary Gaussian process of
    one-sided PSD ``psd`` (columns) *counted on samples* Δt apart:
    P(x_k < 0 ≤ x_{k+1}) = arccos(ρ)/(2π) per step, ρ = R(Δt)/R(0) the
    correlation of neighbouring samples, R(τ) = ∫ S(f) cos(2πfτ) df.  Below
    Rice's √(m₂/m₀)/2π: two crossings within one step count as none."""
    S = np.asarray(psd, float)
    S = S.reshape(S.shape[0], -1)
    c = np.cos(2.0 * np.pi * np.asarray(f, float) * dt)[:, None]
    rho = np.trapezoid(S * c, f, axis=0) / np.trapezoid(S, f, axis=0)
    return np.arccos(np.clip(rho, -1.0, 1.0)) / (2.0 * np.pi * dt)


def spectrum_statistics(f: np.ndarray, psd: np.ndarray) -> dict[str, Any]:
    """RMS, N₀ [1/s], peak rate and bandwidth α₂ of one-sided PSDs per Hz
    (columns) from their spectral moments (trapezoid rule over the grid)."""
    m = spectral.spectral_moments(f, psd)
    as_list = (lambda v: np.atleast_1d(v).astype(float).tolist())
    return {"rms": as_list(spectral.rms(m)), "N0": as_list(spectral.zero_crossing_rate(m)),
            "peak_rate": as_list(spectral.peak_rate(m)),
            "alpha2": as_list(spectral.bandwidth_alpha2(m))}


def run_fmu_case(case: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """One FMU run for :func:`harness.fmu_run.run_parallel`: ``case`` holds the
    keyword arguments of :func:`harness.fmu_run.simulate` (``stop_time``,
    ``step``, ``outputs``, ``inputs``, ``parameters``, ``mount``, ``fmu``).
    Returns ``time`` and each output as plain arrays."""
    kw = {k: case[k] for k in ("stop_time", "step", "outputs", "inputs", "parameters", "mount",
                               "fmu") if k in case}
    res = simulate(**kw)
    out = {"time": np.asarray(res["time"], float)}
    for o in case["outputs"]:
        out[o] = np.asarray(res[o], float)
    return out


def _write_csv(path: Path, header: Sequence[str], rows) -> Path:
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for r in rows:
            w.writerow([f"{v:.8g}" if isinstance(v, (float, np.floating)) else v for v in r])
    return path


def write_json(path: Path, data: Mapping) -> Path:
    """JSON with numpy scalars and paths converted."""
    Path(path).write_text(json.dumps(data, indent=1, default=_json_default) + "\n",
                          encoding="utf-8")
    return Path(path)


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
        return {"runway.h_nose": (t, _periodic_at(x, z, s + wheelbase)),
                "runway.h_main": (t, _periodic_at(x, z, s))}
    if s[-1] + wheelbase > x[-1]:
        raise ValueError(f"the profile is {x[-1]:.1f} m long; the run needs "
                         f"{s[-1] + wheelbase:.1f} m (shorten the duration)")
    return {"runway.h_nose": (t, np.interp(s + wheelbase, x, z)),
            "runway.h_main": (t, np.interp(s, x, z))}


def _periodic_at(x: np.ndarray, z: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Values at stations s of the periodic band-limited signal sampled as z
    on the uniform grid x (period N dx): when s is the grid shifted by a
    constant δ, the exact shift by the phase e^{iΩδ} of each harmonic."""
    dx = x[1] - x[0]
    N = z.size
    delta = s[0] - x[0]
    n = np.arange(s.size)
    if np.allclose(s, s[0] + n * dx, rtol=0.0, atol=1e-9 * max(1.0, abs(s[-1]))):
        Om = 2.0 * np.pi * np.fft.rfftfreq(N, dx)
        zs = np.fft.irfft(np.fft.rfft(z) * np.exp(1j * Om * delta), n=N)
        return zs[n % N]
    return np.interp(s, x, z, period=N * dx)


# --------------------------------------------------------------------------
# the study
# --------------------------------------------------------------------------

def _analytic_psd(sys: LinearSystem, f: np.ndarray, wheelbase: float, V: float,
                  G_in: Callable[[np.ndarray], np.ndarray], outputs=(OUTPUT,)) -> np.ndarray:
    H = runway_transfer(sys, f, list(outputs), wheelbase, V)
    return np.abs(H) ** 2 * G_in(f)[:, None]


def taxi_study(aircraft: str | Path | None = None, *, out: str | Path = "results/taxi",
               quick: bool = False, V: float = V_TAXI, rho: float = 1.225,
               fuel_fraction: float = 0.0, roughness: str | float | None = None,
               profile: str | Path | None = None, schemes: Sequence[str] = ("original", "fig2"),
               tuned_dir: str | Path | None = None, mount_file: str | Path | None = None,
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
        Mounts compared (``original``, ``fig1``, ``fig2``).
    tuned_dir, mount_file : path, optional
        Where the tuned mount files are (default: ``out/../tune``, where the
        ``tune`` study writes them), or one mount file for the released
        scheme (see :func:`resolve_mount`).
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
        source, RMS and N₀ analytic / FMU (series and Welch), the band
        comparison of the Welch estimate with its expectation, and the
        files written.
    """
    t_start = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tuned_dir = out.parent / "tune" if tuned_dir is None else Path(tuned_dir)
    duration = (150.0 if quick else 1800.0) if duration is None else float(duration)
    nperseg = (1024 if quick else 2048) if nperseg is None else int(nperseg)
    if not (math.isfinite(V) and V > 0.0):
        raise ValueError(f"taxi: V = {V!r} m/s (allowed: finite, > 0)")
    ac = study_aircraft(aircraft, fuel_fraction)
    if ac.wheelbase <= 0.0:
        raise ValueError("taxi: the aircraft has no nose and main gear (wheelbase 0)")
    rw = runway_spec(ac, roughness, profile)
    model = build_model(ac, "ground", V=V, rho=rho)
    mounts = {s: resolve_mount(ac, s, tuned_dir, mount_file if s != "original" else None,
                               aircraft=aircraft, fuel_fraction=fuel_fraction) for s in schemes}
    systems = {s: model.system(m) for s, (m, _) in mounts.items()}
    t_settle = max(settle_time(sysm) for sysm in systems.values())
    n_settle = int(math.ceil(t_settle / step))
    n_data = int(round(duration / step))
    n_steps = n_settle + n_data
    dx = V * step
    wb = ac.wheelbase

    # the runway profile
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
    u = gear_elevations(prof, V, step, n_steps, wb, periodic)
    T = n_steps * step

    # the FMU runs, in parallel
    fmu = Path(fmu) if fmu else fmu_path()
    params = {**fmu_parameters(ac, aircraft), "V": float(V), "rho": float(rho),
              "on_ground": True}
    outputs = [OUTPUT]
    cases = [{"stop_time": T, "step": step, "outputs": outputs, "inputs": u,
              "parameters": params, "mount": mounts[s][0], "fmu": str(fmu)} for s in schemes]
    runs = run_parallel(run_fmu_case, cases, processes=processes,
                        desc="taxi FMU runs" if progress else "")
    sel = slice(n_settle + 1, None)      # rows after the transient (row k is t = k h)

    # input PSD of the analytic side
    if rw.A is not None:
        def G_in(f):
            f = np.asarray(f, float)
            g = np.zeros_like(f)
            m = (f >= f_min) & (f <= f_max)
            g[m] = runway_psd_freq(f[m], V, rw.A)
            return g
        input_label = f"Houbolt A = {rw.A:.4g} m, {f_min:g}..{f_max:g} Hz"
    else:
        # measured profile: its own PSD (Welch of the nose-gear elevation)
        fi, Pi = welch_psd(u["runway.h_nose"][1][sel], step, nperseg)

        def G_in(f):
            f = np.asarray(f, float)
            g = np.interp(f, fi, Pi)
            return np.where((f >= f_min) & (f <= f_max), g, 0.0)
        input_label = "Welch PSD of the measured profile"

    # analytic PSD: fine grid for the plot and statistics, and seen through
    # Welch; the estimate's expectation has the input hold |sinc(f h)|² too
    def hold(f):
        return np.sinc(np.asarray(f, float) * step) ** 2

    we = WelchExpectation(step, nperseg, f_min, f_max, pad=max(8, 16384 // nperseg))
    f_fine = we.nu
    S_fine = {s: _analytic_psd(systems[s], f_fine, wb, V, G_in)[:, 0] for s in schemes}
    nu = welch_dof(n_data, nperseg)
    res_s: dict[str, dict] = {}
    welch = {}
    expected = {}
    for s, run in zip(schemes, runs):
        y = run[OUTPUT][sel]
        fw, Pw = welch_psd(y, step, nperseg)
        fe, E = we.f, we(S_fine[s] * hold(f_fine))
        welch[s] = (fw, Pw)
        expected[s] = E
        bands = band_comparison(fw, Pw, E, nu, nperseg, band_hz=0.5, f_lo=f_min, f_hi=f_max)
        ana = spectrum_statistics(f_fine, S_fine[s])
        ser = series_statistics(y, step)
        band = (fw >= f_min) & (fw <= f_max)
        wst = spectrum_statistics(fw[band], Pw[band])
        zs = np.array([b["z"] for b in bands])
        res_s[s] = {
            "mount_source": mounts[s][1],
            "rms_analytic": ana["rms"][0], "rms_fmu": ser["rms"], "rms_fmu_welch": wst["rms"][0],
            "N0_analytic": ana["N0"][0], "N0_fmu": ser["N0"], "N0_fmu_welch": wst["N0"][0],
            # what counting the FMU's samples should give (input hold included)
            "N0_analytic_sampled": float(sampled_crossing_rate(
                f_fine, S_fine[s] * hold(f_fine), step)[0]),
            "alpha2_analytic": ana["alpha2"][0],
            **rms_n0_errors(E, fe, nu, nperseg, f_min, f_max),
            "band_max_abs_z": float(np.max(np.abs(zs))) if zs.size else float("nan"),
            "band_chi2_per_band": float(np.mean(zs ** 2)) if zs.size else float("nan"),
            "bands": bands,
        }

    # files
    files = []
    ref = float(np.max(S_fine["original"])) if "original" in S_fine else float(
        np.max(next(iter(S_fine.values()))))
    fw = next(iter(welch.values()))[0]
    n_e = len(next(iter(expected.values())))
    hdr = ["f_hz"]
    cols = [fw[:n_e]]
    for s in schemes:
        hdr += [f"S_analytic_{s}", f"S_expected_welch_{s}", f"S_welch_fmu_{s}"]
        cols += [we.at_bins(S_fine[s]), expected[s], welch[s][1][:n_e]]
    files.append(_write_csv(out / "taxi_psd.csv", [h + " [N2m2/Hz]" if h != "f_hz" else h
                                                    for h in hdr], zip(*cols)))
    files.append(_write_csv(out / "taxi_psd_analytic.csv",
                            ["f_hz"] + [f"S_analytic_{s} [N2m2/Hz]" for s in schemes]
                            + [f"S_bar_{s} [1]" for s in schemes],
                            zip(f_fine, *[S_fine[s] for s in schemes],
                                *[S_fine[s] / ref for s in schemes])))
    stat_rows = [(s, r["rms_analytic"], r["rms_fmu"], r["rms_fmu_welch"], r["rms_rel_error"],
                  r["N0_analytic"], r["N0_analytic_sampled"], r["N0_fmu"], r["N0_fmu_welch"],
                  r["N0_rel_error"], r["mount_source"]) for s, r in res_s.items()]
    files.append(_write_csv(out / "taxi_statistics.csv",
                            ["scheme", "rms_analytic [N m]", "rms_fmu [N m]",
                             "rms_fmu_welch [N m]", "rms_rel_error [1]", "N0_analytic [1/s]",
                             "N0_analytic_sampled [1/s]", "N0_fmu [1/s]", "N0_fmu_welch [1/s]",
                             "N0_rel_error [1]", "mount_source"], stat_rows))
    hist = {"t0": runs[0]["time"][sel][0], "step": step,
            "h_nose": u["runway.h_nose"][1][sel].astype(np.float32),
            "h_main": u["runway.h_main"][1][sel].astype(np.float32)}
    for s, run in zip(schemes, runs):
        hist[f"{OUTPUT}@{s}"] = run[OUTPUT][sel].astype(np.float32)
    meta = {"regime": "taxi", "V": V, "rho": rho, "fuel_fraction": fuel_fraction,
            "aircraft": str(aircraft or ""), "runway": rw.label, "A": rw.A,
            "f_min": f_min, "f_max": f_max, "step": step, "output": OUTPUT,
            "mounts": {s: mounts[s][1] for s in schemes}, "input_psd": input_label,
            "mount_values": {s: mount_to_json(mounts[s][0]) for s in schemes}}
    np.savez_compressed(out / "taxi_history.npz", meta=json.dumps(meta, default=_json_default),
                        **hist)
    files.append(out / "taxi_history.npz")
    files.append(plot_taxi(out / "taxi_psd.png", f_fine, S_fine, welch, ref, V, rw.label,
                           {s: mounts[s][1] for s in schemes}))

    result = {
        "study": "taxi",
        "case": {"V": V, "rho": rho, "fuel_fraction": fuel_fraction, "on_ground": True,
                 "aircraft": str(aircraft or "built-in example"), "wheelbase": wb},
        "runway": {"label": rw.label, "A": rw.A, "profile_file": rw.profile_file,
                   "f_min_hz": f_min, "f_max_hz": f_max, "seed": seed,
                   "analytic_input_psd": input_label},
        "output": OUTPUT,
        "simulation": {"step": step, "settle_s": n_settle * step, "data_s": n_data * step,
                       "welch_nperseg": nperseg, "welch_dof": nu,
                       "welch_bin_rel_error": math.sqrt(2.0 / nu)},
        "normalisation": {"S_ref": ref, "what": "peak of the original mount's analytic PSD"},
        "schemes": res_s,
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


def rms_n0_errors(E, fe, nu, nperseg, f_lo, f_hi) -> dict[str, float]:
    """Relative standard errors of the RMS and of N₀ = √(m₂/m₀)/2π estimated
    from a record whose Welch estimate has ν degrees of freedom: half the
    relative error of m₀ (resp. of √(e₀² + e₂²), m₂ weighting by (2πf)², the
    covariance of m₀ and m₂ left out, which overstates the error)."""
    e0 = _total_rel_error(E, fe, nu, nperseg, f_lo, f_hi)
    w = (2.0 * np.pi * fe) ** 2
    w = w.reshape((-1,) + (1,) * (np.ndim(E) - 1))
    e2 = _total_rel_error(np.asarray(E) * w, fe, nu, nperseg, f_lo, f_hi)
    return {"rms_rel_error": 0.5 * e0, "N0_rel_error": 0.5 * math.sqrt(e0 ** 2 + e2 ** 2)}


def _total_rel_error(E, fe, nu, nperseg, f_lo, f_hi) -> float:
    """Relative standard error of Σ P̂ over [f_lo, f_hi] (see band_comparison)."""
    e = np.asarray(E, float).reshape(-1)[(fe >= f_lo) & (fe <= f_hi)]
    rho2 = _window_bin_correlation(nperseg) ** 2
    return math.sqrt(_sum_variance(e, rho2, nu)) / float(np.sum(e))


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

def _print_summary(res: dict) -> None:
    print(f"taxi at {res['case']['V']:g} m/s, runway {res['runway']['label']}, "
          f"{res['simulation']['data_s']:.0f} s of data (Welch ν = "
          f"{res['simulation']['welch_dof']:.0f})")
    print(f"{'scheme':<9} {'RMS analytic':>13} {'RMS FMU':>12} {'± (1σ)':>7} "
          f"{'N0 analytic':>11} {'N0 FMU':>8}  max|z| of 0.5 Hz bands")
    for s, r in res["schemes"].items():
        print(f"{s:<9} {r['rms_analytic']:13.4g} {r['rms_fmu']:12.4g} "
              f"{100 * r['rms_rel_error']:6.1f}% {r['N0_analytic']:11.3f} {r['N0_fmu']:8.3f}"
              f"  {r['band_max_abs_z']:.2f}")
        if s != "original":
            print(f"          mount: {r['mount_source']}")
    print("files:", ", ".join(res["files"]))


def _cmd(args) -> int:
    res = taxi_study(args.aircraft or None, out=args.out, quick=args.quick,
                     roughness=args.roughness, profile=args.profile or None,
                     tuned_dir=args.tuned_dir or None, mount_file=args.mount or None,
                     duration=args.duration, seed=args.seed, V=args.V)
    _print_summary(res)
    return 0


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``taxi`` sub-command."""
    p = subparsers.add_parser(
        "taxi", help="taxi on a rough runway: PSD of M_x at the outer engine (figure 6)",
        description="Taxi at 10 m/s without fuel on a runway of given roughness (or a measured "
                    "profile): Welch PSD of the wing bending moment at the outer engine station "
                    "from the FMU against the analytic PSD, original mount vs the figure-2 "
                    "scheme.")
    add_study_arguments(p, "results/taxi", "short run")
    p.add_argument("--roughness", default=None,
                   help="ISO 8608 class A..D or Houbolt coefficient A [m] (default: the "
                        "aircraft file's fatigue.runway_roughness)")
    p.add_argument("--profile", default="",
                   help="measured runway profile: two columns, distance [m], elevation [m]")
    p.add_argument("--tuned-dir", default="",
                   help="folder with tuned_fig2.json (default: OUT/../tune)")
    p.add_argument("--mount", default="", help="mount file for the released scheme")
    p.add_argument("--duration", type=float, default=None,
                   help="seconds of data after the transient (default 1800, quick 150)")
    p.add_argument("--V", type=float, default=V_TAXI, help="ground speed [m/s] (default 10)")
    p.add_argument("--seed", type=int, default=2020, help="seed of the random runway")
    p.set_defaults(func=_cmd)
    return p
