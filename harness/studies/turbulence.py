"""Study 5, ``turbulence``: continuous von Kármán turbulence in flight
(CS-25.341(b)) through the FMU: load PSDs, RMS, Ā and N₀ of the section
bending moments, original mount against the tuned released mounts.

``python -m harness turbulence [--out DIR] [--quick] [--aircraft FILE] [--processes N]
[--mount tuned|default|FILE] [--tuned-dir DIR] [--schemes fig1,fig2] [--method filter|phases]
[--sigma M/S] [--duration S] [--seed N] [--V M/S]``

Case: V = 100 m/s, ρ = 1.225 kg/m³, no fuel, vertical turbulence of scale
L = 762 m and RMS σ (default the aircraft file's ``fatigue.turbulence_sigma``,
1 m/s without a fatigue table; with σ = 1 m/s the RMS values are Ā).

The gust at the nose, the FMU input ``gust.w_y``, is synthesised either

* ``phases`` (default): a sum of harmonics with random phases and Rayleigh
  amplitudes (:func:`epw_mmae.inputs.synthesize_profile`) of the von Kármán
  PSD itself, over the wavelengths of the run (a Gaussian process); or
* ``filter``: white noise of variance π/Δt through the rational
  MIL-HDBK-1797A filter (:func:`epw_mmae.inputs.von_karman_filter`),
  discretised exactly (zero-order hold) at half the communication step and
  run well past its own transient; its one-sided PSD per Hz is
  2π|H_f(j2πf)|².  The filter matches von Kármán within 4.6 % only up to
  ωτ = 20, τ = L/V: at 100 m/s and L = 762 m that is 0.42 Hz, below every
  elastic tone; at 1 Hz its PSD is 20 % low and at 5 Hz 52 % low (it falls as
  ω⁻² instead of ω⁻⁵ᐟ³), so the loads come out ≈ 5 % low in RMS and ≈ 12 %
  low in N₀.  Hence not the default; the FMU is always checked against the
  PSD actually fed.

Each value is sampled at the step midpoints and held by the FMU over the
step.  After the start-up transient, Welch PSDs of the section moments are
compared with the analytic ones of the model (the transfer of
:func:`epw_mmae.frequency.turbulence_response`): the design statistics Ā and
N₀ use the von Kármán PSD (CS-25.341(b)); the check of the FMU against the
model uses the PSD actually fed (and the input hold, |sinc(fh)|²), seen
through the Welch window (:class:`harness.welch.WelchExpectation`), and the
N₀ counted on the record's samples with the sampled-process rate
(:func:`harness.welch.sampled_crossing_rate`).

Mounts: ``original`` and the ``fig1`` and ``fig2`` mounts by the harness's
mount policy (:mod:`harness.toolkit`: ``--mount tuned``, the ``tune``
study's ``tuned_<scheme>.json`` in ``--tuned-dir``, default ``OUT/../tune``,
tuned first when missing; ``default``; or a mount file for one scheme);
``turbulence.json`` says which.

Files: ``turbulence_psd.png``, ``turbulence_psd.csv`` (Welch grid),
``turbulence_psd_analytic.csv`` (fine grid), ``turbulence_statistics.csv``,
``turbulence.json``, ``turbulence_history.npz`` (gust and
``outer.wing_section.M_x`` per mount, for the fatigue study's rainflow check).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import scipy.signal as sig
from epw_mmae import inputs as epw_inputs
from epw_mmae import spectral
from epw_mmae.frequency import transfer
from epw_mmae.statespace import LinearSystem, build_model
from epw_mmae.stepping import discretise_zoh

from ..cli import add_record_arguments, add_study_arguments, print_summary, record_kwargs
from ..fmu_run import fmu_path, run_parallel
from ..mounts import mounts_as_dict, study_setup
from ..toolkit import (
    case_parameters,
    json_default,
    mount_to_json,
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
    welch_records,
)

__all__ = [
    "OUTPUTS",
    "V_FLIGHT",
    "GustSignal",
    "gust_psd",
    "gust_signal",
    "plot_turbulence",
    "register",
    "summary",
    "turbulence_study",
]

#: the section bending moments of the study [N m]
OUTPUTS = ("outer.pylon_root.M_x", "outer.wing_section.M_x", "inner.pylon_root.M_x",
           "inner.wing_section.M_x", "wing_root.M_x")
V_FLIGHT = 100.0       # [m/s] the paper's flight case
STEP = 0.01            # [s]
F_MAX = 20.0           # [Hz] top of the analytic grid and of the statistics


class GustSignal:
    """A synthesised gust history and the PSD it was drawn from.

    Attributes
    ----------
    t, w : ndarray
        Communication points t_k [s] and the held values w_k [m/s] (the
        gust at t_k + h/2).
    psd : callable
        One-sided PSD per Hz of the process, f [Hz] -> [(m/s)²/Hz].
    label : str
    """

    def __init__(self, t, w, psd, label):
        self.t, self.w, self.psd, self.label = t, w, psd, label


def gust_psd(method: str, V: float, sigma: float = 1.0,
             L: float = epw_inputs.CS25_TURBULENCE_SCALE_M, f_lo: float = 0.0,
             f_hi: float = np.inf):
    """The one-sided PSD per Hz [(m/s)²/Hz] of the gust process that
    :func:`gust_signal` draws: ``filter`` 2π|H_f(j2πf)|² (white noise of
    intensity π through the rational filter), ``phases`` the von Kármán PSD on
    [f_lo, f_hi) (the harmonics of the record)."""
    if method == "filter":
        tau = L / V
        num = np.array([0.3398 * tau ** 2, 2.7478 * tau, 1.0])
        den = np.array([0.1539 * tau ** 3, 1.9754 * tau ** 2, 2.9958 * tau, 1.0])
        gain = sigma * math.sqrt(L / (math.pi * V))

        def psd(f):
            s = 2j * np.pi * np.asarray(f, float)
            H = gain * np.polyval(num, s) / np.polyval(den, s)
            return 2.0 * np.pi * np.abs(H) ** 2     # per rad/s -> per Hz
        return psd
    if method == "phases":
        def psd(f):
            f = np.asarray(f, float)
            g = epw_inputs.von_karman_psd_freq(np.maximum(f, 0.0), V, L, sigma)
            return np.where((f >= f_lo) & (f < f_hi), g, 0.0)
        return psd
    raise ValueError(f"method: {method!r} is not allowed (allowed: filter, phases)")


def gust_signal(V: float, n_steps: int, step: float, rng: np.random.Generator,
                method: str = "phases", sigma: float = 1.0,
                L: float = epw_inputs.CS25_TURBULENCE_SCALE_M) -> GustSignal:
    """Vertical turbulence at the nose for ``n_steps`` communication steps.

    ``filter``: the rational von Kármán filter run at h/2 (noise samples of
    variance π/(h/2), :func:`epw_mmae.inputs.filter_noise_variance`) from
    rest for 40 τ = 40 L/V (its slowest pole has time constant ≈ 2.1 τ, so the
    start-up is gone), then every odd sample (t_k + h/2).
    ``phases``: random phases and Rayleigh amplitudes of the von Kármán PSD on
    a periodic record of length V (n_steps + 1) h, read at t_k + h/2.
    """
    t = np.arange(n_steps + 1) * step
    if method == "filter":
        filt = epw_inputs.von_karman_filter(V, L, sigma)
        hh = 0.5 * step
        Phi, Gam = discretise_zoh(filt.A, filt.B, hh)
        n_burn = math.ceil(40.0 * (L / V) / hh)
        n_half = 2 * (n_steps + 1) + n_burn
        noise = rng.standard_normal(n_half) * math.sqrt(epw_inputs.filter_noise_variance(hh))
        y = _run_discrete(Phi, Gam[:, 0], filt.C[0], noise)
        w = y[n_burn:][1::2][: n_steps + 1]
        psd = gust_psd("filter", V, sigma, L)
        label = (f"rational von Karman filter (MIL-HDBK-1797A), L = {L:g} m, sigma = "
                 f"{sigma:g} m/s")
    elif method == "phases":
        dx = V * step
        length = V * (n_steps + 1) * step

        def phi(Om):
            return epw_inputs.von_karman_psd(Om, L, sigma)
        prof = epw_inputs.synthesize_profile(phi, length, dx, rng, random_amplitude=True)
        w = periodic_at(prof.x, prof.z, V * (t + 0.5 * step))
        psd = gust_psd("phases", V, sigma, L, f_lo=V / (prof.x.size * dx), f_hi=0.5 / step)
        label = f"von Karman PSD by random phases, L = {L:g} m, sigma = {sigma:g} m/s"
    else:
        raise ValueError(f"method: {method!r} is not allowed (allowed: filter, phases)")
    return GustSignal(t, w, psd, label)


def _run_discrete(Phi: np.ndarray, gam: np.ndarray, c: np.ndarray, u: np.ndarray) -> np.ndarray:
    """y_k = c·x_k of x_{k+1} = Φ x_k + γ u_k from rest, in modal form:
    Φ = W Λ W⁻¹ (distinct eigenvalues), each modal coordinate a first-order
    recursion z_{k+1} = λ z_k + g u_k run by ``lfilter`` (in C).  A direct
    transfer-function form would put the poles, all within 1e-3 of z = 1, in
    one polynomial: badly conditioned."""
    lam, W = np.linalg.eig(Phi)
    g = np.linalg.solve(W, gam.astype(complex))
    cw = c @ W
    y = np.zeros(u.size, dtype=complex)
    for i in range(lam.size):
        y += cw[i] * sig.lfilter([0.0, g[i]], [1.0, -lam[i]], u.astype(complex))
    return y.real


def _gain2(sys: LinearSystem, f: np.ndarray, outputs=OUTPUTS) -> np.ndarray:
    """|H(j2πf)|² from the gust at the nose to the outputs [(N m)² per (m/s)²]."""
    return np.abs(transfer(sys, f, list(outputs), "gust.w_y")) ** 2


def _statistics(schemes, systems, records, mounts, gust: GustSignal, outputs, V: float, L: float,
                sigma: float, step: float, nperseg: int, n_data: int, f_max: float) -> dict:
    """The analytic PSDs (von Kármán for the design statistics, the PSD fed
    for the check, with the input hold, seen through the Welch window), the
    Welch PSD of each FMU record and their statistics."""
    # one frequency grid for everything: the fine grid of the Welch expectation
    we = WelchExpectation(step, nperseg, 0.0, f_max, pad=max(8, 16384 // nperseg))
    f_fine = we.nu
    H2 = {s: _gain2(systems[s], f_fine, outputs) for s in schemes}
    G_vk = epw_inputs.von_karman_psd_freq(f_fine, V, L, 1.0)[:, None]
    G_fed = gust.psd(f_fine)[:, None]
    S_vk = {s: H2[s] * G_vk for s in schemes}      # per (m/s)² of RMS gust: Ā² density
    S_fed = {s: H2[s] * G_fed for s in schemes}
    hold = input_hold(f_fine, step)[:, None]        # the FMU holds each input over a step

    nu = welch_dof(n_data, nperseg)
    welch, expect = welch_records(records, {s: S_fed[s] * hold for s in schemes}, we, step,
                                  nperseg)
    res: dict[str, dict] = {}
    for s in schemes:
        Y, (fw, Pw), E = records[s], welch[s], expect[s]
        st_vk = spectrum_statistics(f_fine, S_vk[s])
        st_fed = spectrum_statistics(f_fine, S_fed[s])
        per = {}
        for j, o in enumerate(outputs):
            ser = series_statistics(Y[:, j], step)
            per[o] = {
                "A_bar": st_vk["rms"][j],                   # von Karman, per m/s (CS-25)
                "N0": st_vk["N0"][j],
                "alpha2": st_vk["alpha2"][j],
                "rms_analytic_input": st_fed["rms"][j],
                "N0_analytic_input": st_fed["N0"][j],
                "N0_analytic_sampled": float(sampled_crossing_rate(
                    f_fine, S_fed[s][:, j] * hold[:, 0], step)[0]),
                "rms_fmu": ser["rms"],
                "N0_fmu": ser["N0"],
                "A_bar_fmu": ser["rms"] / sigma,
                **welch_check(fw, Pw[:, j], we.f, E[:, j], nu, nperseg, 0.0, f_max),
            }
        res[s] = {"mount_source": mounts[s].source, "outputs": per}
    ratios = {}
    if "original" in res:
        for s in schemes:
            if s == "original":
                continue
            ratios[s] = {o: {"A_bar": res[s]["outputs"][o]["A_bar"]
                             / res["original"]["outputs"][o]["A_bar"],
                             "N0": res[s]["outputs"][o]["N0"] / res["original"]["outputs"][o]["N0"],
                             "rms_fmu": res[s]["outputs"][o]["rms_fmu"]
                             / res["original"]["outputs"][o]["rms_fmu"]}
                         for o in outputs}
    return {"we": we, "f_fine": f_fine, "S_vk": S_vk, "S_fed": S_fed, "nu": nu, "schemes": res,
            "ratios": ratios, "welch": welch, "expected": expect}


def _write_files(out: Path, schemes, outputs, st: dict, records, t0: float, w_data, meta: dict,
                 sigma: float, V: float, label: str) -> list[Path]:
    """turbulence_psd.csv, turbulence_psd_analytic.csv, turbulence_statistics.csv,
    turbulence_history.npz, turbulence_psd.png."""
    files = []
    welch, expect, S_vk, res = st["welch"], st["expected"], st["S_vk"], st["schemes"]
    n_e = next(iter(expect.values())).shape[0]
    fw = next(iter(welch.values()))[0][:n_e]
    hdr, cols = ["f_hz"], [fw]
    for s in schemes:
        A_w = st["we"].at_bins(st["S_fed"][s])
        for j, o in enumerate(outputs):
            hdr += [f"S_analytic_input_{s}_{o} [N2m2/Hz]", f"S_expected_welch_{s}_{o} [N2m2/Hz]",
                    f"S_welch_fmu_{s}_{o} [N2m2/Hz]"]
            cols += [A_w[:, j], expect[s][:, j], welch[s][1][:n_e, j]]
    files.append(write_csv(out / "turbulence_psd.csv", hdr, zip(*cols)))
    hdr = ["f_hz"] + [f"S_vonKarman_unit_{s}_{o} [N2m2/Hz per (m/s)2]" for s in schemes
                      for o in outputs]
    cols = [st["f_fine"]] + [S_vk[s][:, j] for s in schemes for j in range(len(outputs))]
    files.append(write_csv(out / "turbulence_psd_analytic.csv", hdr, zip(*cols)))
    rows = []
    for s in schemes:
        for o in outputs:
            r = res[s]["outputs"][o]
            rows.append((s, o, r["A_bar"], r["rms_analytic_input"], r["rms_fmu"],
                         r["rms_rel_error"], r["N0"], r["N0_analytic_input"],
                         r["N0_analytic_sampled"], r["N0_fmu"], r["N0_rel_error"], r["alpha2"],
                         res[s]["mount_source"]))
    files.append(write_csv(out / "turbulence_statistics.csv",
                           ["scheme", "output", "A_bar [N m per m/s]",
                            "rms_analytic_input [N m]", "rms_fmu [N m]", "rms_rel_error [1]",
                            "N0 [1/s]", "N0_analytic_input [1/s]", "N0_analytic_sampled [1/s]",
                            "N0_fmu [1/s]", "N0_rel_error [1]", "alpha2 [1]", "mount_source"],
                           rows))
    key = meta["output"]
    hist = {"t0": t0, "step": meta["step"], "gust.w_y": w_data.astype(np.float32)}
    for s in schemes:
        for j, o in enumerate(outputs):
            if o == key:
                hist[f"{o}@{s}"] = records[s][:, j].astype(np.float32)
    np.savez_compressed(out / "turbulence_history.npz",
                        meta=json.dumps(meta, default=json_default), **hist)
    files.append(out / "turbulence_history.npz")
    files.append(plot_turbulence(out / "turbulence_psd.png", st["f_fine"], S_vk, welch, sigma, V,
                                 outputs, label))
    return files


def turbulence_study(aircraft: str | Path | None = None, *, out: str | Path = "results/turbulence",
                     quick: bool = False, V: float = V_FLIGHT, rho: float = 1.225,
                     fuel_fraction: float = 0.0, sigma: float | None = None,
                     L: float = epw_inputs.CS25_TURBULENCE_SCALE_M, method: str = "phases",
                     schemes: Sequence[str] = ("original", "fig1", "fig2"),
                     mount: str | Path = "tuned", tuned_dir: str | Path | None = None,
                     duration: float | None = None, step: float = STEP, f_max: float = F_MAX,
                     nperseg: int | None = None, seed: int = 341,
                     outputs: Sequence[str] = OUTPUTS, processes: int | None = None,
                     fmu: str | Path | None = None, progress: bool = True) -> dict:
    """Turbulence study: FMU runs in von Kármán turbulence, Welch PSDs and
    statistics of the section moments against the analytic model.

    Parameters
    ----------
    aircraft : path, optional
        Aircraft file (default: the built-in example).
    out : path
        Folder for the files.
    quick : bool
        Short run (150 s of data).
    V, rho : float
        Airspeed [m/s] and density [kg/m³].
    fuel_fraction : float
        Wing fuel [1] (the paper's case: none).
    sigma : float, optional
        RMS gust velocity [m/s] (default: the aircraft file's
        ``fatigue.turbulence_sigma``, else 1).
    L : float
        Turbulence scale [m].
    method : {"phases", "filter"}
        Gust synthesis (see :func:`gust_signal`; the module docstring says
        why ``phases`` is the default).
    schemes : sequence of str
        Mounts compared.
    mount, tuned_dir :
        The released schemes' mounts: ``tuned``, ``default`` or a mount file
        (one released scheme); the tune study's folder (default
        ``out/../tune``), see :func:`harness.mounts.resolve_mount`.
    duration : float, optional
        Seconds of data after the transient (default 1800, quick 150).
    step : float
        Communication step [s].
    f_max : float
        Top of the analytic grid [Hz].
    nperseg : int, optional
        Welch segment (default 2048, quick 1024 samples).
    seed : int
        Seed of the gust.
    outputs : sequence of str
        FMU outputs analysed.
    processes : int, optional
        Parallel FMU runs.
    fmu : path, optional
        The FMU file.

    Returns
    -------
    dict
        JSON-serialisable: case, gust, per scheme and output Ā [N m per m/s]
        (von Kármán), the as-fed analytic RMS [N m], the FMU RMS with its
        standard error, N₀ [1/s] both ways, the band comparison summary; the
        tuned/original ratios of Ā; ``mounts``; the files written.
    """
    t_start = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    duration, nperseg = record_lengths(quick, duration, nperseg)
    outputs = tuple(outputs)
    ac, mounts = study_setup(aircraft, fuel_fraction, schemes, mount, tuned_dir, out,
                             quick=quick, fmu=fmu, processes=processes)
    if sigma is None:
        sigma = float(ac.fatigue.turbulence_sigma) if ac.fatigue is not None else 1.0

    # ---- run: the gust and the FMU runs, in parallel
    model = build_model(ac, "flight", V=V, rho=rho)
    systems = {s: model.system(m.inputs) for s, m in mounts.items()}
    n_settle = settle_steps(systems.values(), step)
    n_data = round(duration / step)
    n_steps = n_settle + n_data
    gust = gust_signal(V, n_steps, step, np.random.default_rng(seed), method, sigma, L)
    fmu = Path(fmu) if fmu else fmu_path()
    params = case_parameters(ac, aircraft, V, rho, False)
    cases = [{"stop_time": n_steps * step, "step": step, "outputs": list(outputs),
              "inputs": {"gust.w_y": (gust.t, gust.w)}, "parameters": params,
              "mount": mounts[s].inputs, "fmu": str(fmu)} for s in schemes]
    runs = run_parallel(run_fmu_case, cases, processes=processes,
                        desc="turbulence FMU runs" if progress else "")
    sel = slice(n_settle + 1, None)
    records = {s: np.column_stack([run[o][sel] for o in outputs])
               for s, run in zip(schemes, runs)}

    # ---- statistics
    st = _statistics(schemes, systems, records, mounts, gust, outputs, V, L, sigma, step,
                     nperseg, n_data, f_max)

    # ---- files
    key = "outer.wing_section.M_x"
    meta = {"regime": "turbulence", "V": V, "rho": rho, "fuel_fraction": fuel_fraction,
            "aircraft": str(aircraft or ""), "sigma": sigma, "L": L, "method": method,
            "step": step, "f_max": f_max, "seed": seed, "output": key,
            "f_lo_phases": V / (V * (n_steps + 1) * step) if method == "phases" else 0.0,
            "mounts": {s: mounts[s].source for s in schemes}, "input_psd": gust.label,
            "mount_values": {s: mount_to_json(mounts[s].inputs) for s in schemes}}
    files = _write_files(out, schemes, outputs, st, records, runs[0]["time"][sel][0],
                         gust.w[sel], meta, sigma, V, gust.label)

    result = {
        "study": "turbulence",
        "case": {"V": V, "rho": rho, "fuel_fraction": fuel_fraction, "on_ground": False,
                 "aircraft": str(aircraft or "built-in example"), "L": L, "sigma": sigma},
        "gust": {"method": method, "label": gust.label, "seed": seed,
                 "rms_sample": float(np.std(gust.w[sel])),
                 "rms_input_psd": _psd_rms(gust.psd, 0.5 / step)},
        "simulation": {"step": step, "settle_s": n_settle * step, "data_s": n_data * step,
                       "welch_nperseg": nperseg, "welch_dof": st["nu"],
                       "welch_bin_rel_error": math.sqrt(2.0 / st["nu"])},
        "outputs": list(outputs),
        "schemes": st["schemes"],
        "ratios_to_original": st["ratios"],
        "mounts": mounts_as_dict(mounts),
        "files": [p.name for p in files],
    }
    result["elapsed_s"] = time.perf_counter() - t_start
    write_json(out / "turbulence.json", result)
    return result


def _psd_rms(psd, f_hi: float) -> float:
    """√∫ psd df from 1e-6 Hz to f_hi on a log grid (the gust PSD is flat below
    V/(2πL) and carries much of its variance there)."""
    f = np.geomspace(1e-6, f_hi, 20001)
    return float(math.sqrt(spectral.trapezoid(psd(f), f)))


def plot_turbulence(path: Path, f, S_vk, welch, sigma, V, outputs, label) -> Path:
    """Load PSDs per output: analytic von Kármán (σ²-scaled) lines and FMU
    Welch estimates, normalised by the peak of the original mount's curve."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    styles = {"original": ("C0", "-"), "fig1": ("C2", "-."), "fig2": ("C3", "--")}
    n = len(outputs)
    ncol = 2
    nrow = math.ceil(n / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(11, 3.2 * nrow), squeeze=False)
    first = next(iter(S_vk))
    for j, o in enumerate(outputs):
        ax = axes[j // ncol, j % ncol]
        ref = float(np.max(S_vk[first][:, j])) * sigma ** 2
        for s in S_vk:
            c, ls = styles.get(s, ("k", ":"))
            fw, Pw = welch[s]
            ax.semilogy(fw, Pw[:, j] / ref, color=c, lw=0.6, alpha=0.5)
            ax.semilogy(f, S_vk[s][:, j] * sigma ** 2 / ref, color=c, ls=ls, lw=1.5,
                        label=f"{s}")
        ax.set_xlim(0.0, 12.0)
        ax.set_ylim(1e-6, 2.0)
        ax.set_title(o, fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.set_xlabel("f [Hz]")
        ax.set_ylabel("S / S_max,original [1]")
    for k in range(n, nrow * ncol):
        axes[k // ncol, k % ncol].axis("off")
    axes[0, 0].legend(fontsize=8, title="thick: analytic (von Karman)\nthin: FMU, Welch",
                      title_fontsize=7)
    fig.suptitle(f"Continuous turbulence at V = {V:g} m/s, no fuel; gust: {label}", fontsize=9)
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.07, top=0.93, hspace=0.45, wspace=0.25)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return Path(path)


def summary(res: dict) -> dict:
    """The JSON summary of a :func:`turbulence_study` result (what the
    command prints): per scheme and output Ā [N m per m/s] and N₀ [1/s]
    (von Kármán), the FMU's RMS/σ with its relative standard error and the
    largest |z| of its 0.5 Hz bands; the Ā ratios to the original; the
    mounts; the files."""
    keys = ("A_bar", "A_bar_fmu", "rms_rel_error", "N0", "N0_fmu", "band_max_abs_z")
    return {"study": "turbulence", "V": res["case"]["V"], "sigma": res["case"]["sigma"],
            "gust": res["gust"]["label"], "data_s": res["simulation"]["data_s"],
            "units": {"V": "m/s", "sigma": "m/s", "data_s": "s", "A_bar*": "N.m per m/s",
                      "N0*": "1/s", "rms_rel_error": "1", "band_max_abs_z": "1",
                      "A_bar_ratio": "1"},
            "schemes": {s: {o: {k: v[k] for k in keys} for o, v in r["outputs"].items()}
                        for s, r in res["schemes"].items()},
            "A_bar_ratio": {s: {o: q["A_bar"] for o, q in r.items()}
                            for s, r in res["ratios_to_original"].items()},
            "mounts": res["mounts"], "files": res["files"],
            "seconds": round(res["elapsed_s"], 2)}


def _cmd(args) -> int:
    return print_summary(summary(turbulence_study(**record_kwargs(args), method=args.method,
                                                  sigma=args.sigma)))


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``turbulence`` sub-command."""
    p = subparsers.add_parser(
        "turbulence", help="continuous von Karman turbulence: load PSDs, RMS, A-bar, N0",
        description="Continuous turbulence (CS-25.341(b)) at 100 m/s without fuel: load PSDs "
                    "of the section bending moments from the FMU (Welch) against the analytic "
                    "model; RMS, A-bar and N0, original mount vs the tuned schemes.")
    add_study_arguments(p, "results/turbulence", "short run")
    add_record_arguments(p, ("fig1", "fig2"), V_FLIGHT, "airspeed [m/s] (default 100)", 341)
    p.add_argument("--method", choices=("filter", "phases"), default="phases",
                   help="gust synthesis: rational filter or random phases")
    p.add_argument("--sigma", type=float, default=None,
                   help="RMS gust velocity [m/s] (default: the aircraft file's, else 1)")
    p.set_defaults(func=_cmd)
    return p
