"""Study 3 (``python -m harness afc``): the amplitude-frequency characteristic
of the outer engine's vertical oscillation, original mount against the
tuned figure-2 scheme (the paper's figure 5), from the FMU's time response.

Quantity
    A_y(f) = |a_y(f)| / (2πf)² per unit gust velocity [m per m/s]: the
    amplitude of the steady harmonic vertical displacement of the outer
    engine's centre of mass (aircraft y) per m/s of vertical gust at the
    nose, taken from the FMU output ``outer.cm.a_y``.  (The acceleration is
    used rather than ``outer.cm.y`` because the free aircraft is neutral in
    altitude: a gust transient leaves a slow drift in the displacement but
    none in the acceleration.)  The normalised characteristic is
    Ā_y = A_y / max A_y of the original mount in the torsion/engine band
    (below), the range of the paper's figure 5.
Excitation
    a multisine gust: every line f_k = k Δf in the band (1 .. 10 Hz), equal
    amplitudes (1 m/s RMS in all), Schroeder phases for a low crest factor,
    period T_p = 1/Δf.  The FMU runs ``settle`` seconds (transients decay:
    the least damped root of the original mount, |Re λ| ≈ 0.31 1/s, falls
    by e^-9 in 30 s) and then one period; the outputs of that period give
    each line by a DFT.  The gust is sampled at the step midpoints
    t_k + h/2, so the held input carries each line with the factor
    sinc(f h) = sin(π f h)/(π f h) (0.4 % at 10 Hz for h = 5 ms); it is not
    divided out: the comparison below shows the FMU's result as it is.
Check
    against the model's analytic H(jω) (:func:`epw_mmae.frequency.transfer`,
    with the gust-penetration delays) of ``outer.cm.a_y``: the largest
    relative difference |H_FMU − H|/|H| over the lines where |H| is at least
    5 % of the band's peak, and the largest difference over all lines
    relative to the peak (the accuracy of the normalised curve; near
    anti-resonances a relative difference of tiny numbers means nothing).
Peak reduction
    ``afc_peak_reduction_fig2`` = peak A_y original / peak A_y fig2 in the
    torsion/engine band [0.9 f(SK1), 1.1 f(SK2)] of the original mount
    (the tones SK1 .. SK2 the paper's figure 5 shows, with SDV, SB between),
    a peak being the largest interior local maximum of the curve in the band
    (the skirt of the heavily damped SI1 tone below the band rises to its
    lower edge and is not counted); per-tone reductions: the same ratio in
    the band around each tone of the original mount in the analysis band,
    bounded by the geometric means with its neighbouring tones;
    ``afc_tone_reductions``: those of the outer engine's tones in the
    torsion/engine band (named for it, or with at least
    ``ENGINE_PARTICIPATION`` of their strain energy in its pylon and bonds:
    in the example its vertical motion lives in SK1).  The
    pointwise ratio A_y original / A_y fig2 over the torsion/engine band is
    reported too (min, median, max, fraction of the band where it is >= 1.5).
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np
from epw_mmae.coupled import engine_participation
from epw_mmae.frequency import transfer
from epw_mmae.statespace import build_model

from .. import fmu_run
from ..cli import add_study_arguments, print_summary, study_kwargs
from ..mounts import mounts_as_dict, study_setup
from ..toolkit import case_parameters, write_csv, write_json
from .tune import ENGINE_PARTICIPATION

__all__ = ["OUTPUT", "afc", "multisine", "register"]

OUTPUT = "outer.cm.a_y"
ENGINE = "outer"
_RELEASE_TEXT = {"fig1": "released about Ox1", "fig2": "released about a-a (parallel to Ox2)",
                 "fig2t": "released about the transverse axis Ox3 through O_d"}


def multisine(band=(1.0, 10.0), df: float = 0.02, rms: float = 1.0):
    """Lines of a Schroeder-phased multisine: (f [Hz], amplitude [m/s], phase [rad])
    with f_k = k df in ``band`` and total RMS ``rms``."""
    k = np.arange(math.ceil(band[0] / df - 1e-9), math.floor(band[1] / df + 1e-9) + 1)
    if k.size < 1:
        raise ValueError(f"multisine: no line of spacing {df} Hz in the band {band}")
    N = k.size
    i = np.arange(1, N + 1)
    phase = -np.pi * i * (i - 1) / N
    amp = np.full(N, rms * math.sqrt(2.0 / N))
    return k * df, amp, phase


def _signal(t, f, amp, phase):
    w = np.zeros_like(t)
    for fk, ak, pk in zip(f, amp, phase):
        w += ak * np.cos(2 * np.pi * fk * t + pk)
    return w


def _run_case(case) -> dict:
    """One FMU run (worker): the multisine in, a_y out."""
    h = case["step"]
    n = round(case["T"] / h)
    t = np.arange(n + 1) * h
    w = _signal(t + 0.5 * h, case["f"], case["amp"], case["phase"])
    r = fmu_run.simulate(case["T"], h, [OUTPUT], inputs={"gust.w_y": (t, w)},
                         parameters=case["params"], mount=case["mount"], fmu=case["fmu"])
    return {"time": r["time"], "y": r[OUTPUT]}


def _lines(t, y, f, amp, phase, T_p, h):
    """Complex response per unit input at each line from the last period."""
    Np = round(T_p / h)
    ts, ys = t[-Np - 1:-1], y[-Np - 1:-1]
    df = 1.0 / T_p
    m = np.rint(f / df).astype(int)
    Y = 2.0 / Np * np.fft.rfft(ys)[m] * np.exp(-2j * np.pi * f * ts[0])
    return Y / (amp * np.exp(1j * phase))


def _band_max(f, A, lo, hi):
    """The largest resonance peak of A in [lo, hi]: the largest interior
    local maximum (a skirt of a tone outside the band rising to an edge is
    no peak of the band); the band maximum if there is no interior one."""
    idx = np.nonzero((f >= lo) & (f <= hi))[0]
    if idx.size == 0:
        return float("nan")
    a = A[idx]
    inner = np.nonzero((a[1:-1] > a[:-2]) & (a[1:-1] >= a[2:]))[0] + 1
    return float(a[inner].max()) if inner.size else float(a.max())


def _plot(path, f, A0, A1, An0, An1, tones0, tones1, band_te, norm, scheme):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(9, 8))
    for ax, log in zip(axes, (True, False)):
        ax.plot(f, A0 / norm, "k-", lw=1.3, label="original mount (FMU)")
        ax.plot(f, A1 / norm, "k--", lw=1.3,
                label=f"tuned {scheme} mount, {_RELEASE_TEXT.get(scheme, 'released')} (FMU)")
        ax.plot(f, An0 / norm, color="tab:red", lw=0.6, alpha=0.8,
                label="analytic H(jω), original")
        ax.plot(f, An1 / norm, color="tab:blue", lw=0.6, alpha=0.8, ls="--",
                label=f"analytic H(jω), {scheme}")
        ax.axvspan(*band_te, color="0.93", zorder=0, label="torsion/engine band")
        if log:
            ax.set_yscale("log")
            ax.set_xlim(f[0], f[-1])
        else:
            ax.set_xlim(*band_te)
            # the band's resonance peaks set the scale (the SI1 skirt at the
            # lower edge runs off it)
            ax.set_ylim(0.0, 1.5 * max(1.0, _band_max(f, A1, *band_te) / norm))
        for lab, fk in tones0:
            if ax.get_xlim()[0] <= fk <= ax.get_xlim()[1]:
                ax.axvline(fk, color="0.5", lw=0.6, ls=":")
                ax.text(fk, 0.97, lab, rotation=90, fontsize=7, ha="right", va="top",
                        transform=ax.get_xaxis_transform())
        for lab, fk in tones1:
            if ax.get_xlim()[0] <= fk <= ax.get_xlim()[1]:
                ax.axvline(fk, color="tab:blue", lw=0.5, ls=(0, (1, 3)))
        ax.set_xlabel("frequency f [Hz]")
        ax.set_ylabel("Ā_y = A_y / peak A_y,original in band [1]")
        ax.grid(True, alpha=0.3, which="both")
    axes[0].legend(fontsize=7, loc="lower left")
    axes[0].set_title("outer engine CM vertical oscillation amplitude per unit gust (V = 100 m/s, "
                      "no fuel)\nnormalised by the original's peak in the torsion/engine band; "
                      f"dotted: tones (grey original, blue {scheme})", fontsize=9)
    axes[1].set_title("torsion/engine band", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def afc(*, quick: bool = False, out="results/afc", aircraft=None, mount="tuned",
        scheme: str = "fig2", V: float = 100.0, rho: float = 1.225,
        fuel_fraction: float | None = 0.0, band=(1.0, 10.0), df: float | None = None,
        step: float | None = None, settle: float | None = None, fmu=None,
        processes: int | None = None, tuned_dir=None, plot: bool = True) -> dict:
    """The AFC study (see the module notes).

    Parameters
    ----------
    quick : bool
        Δf = 0.1 Hz and 25 s settling (default Δf = 0.02 Hz, 30 s); h = 5 ms.
    out : path
        Folder of ``afc.json``, ``afc.csv`` and ``afc_fig5.png``.
    aircraft : path, optional
        Aircraft file (default: built-in example).
    mount, tuned_dir : the fig2 mount (``tuned``, ``default`` or a file) and the tune
        study's folder (default ``out/../tune``), :func:`harness.mounts.resolve_mount`.
    band : (float, float)
        Analysis band [Hz].
    df, step, settle : float, optional
        Line spacing [Hz], FMU communication step [s], settling time [s].
    """
    t_start = time.perf_counter()
    timing = {}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    df = float(df if df is not None else (0.1 if quick else 0.02))
    h = float(step if step is not None else 0.005)
    settle = float(settle if settle is not None else (25.0 if quick else 30.0))
    T_p = 1.0 / df
    if abs(T_p / h - round(T_p / h)) > 1e-6:
        raise ValueError(f"afc: the period 1/df = {T_p} s is not a whole number of steps {h} s")
    with fmu_run.single_blas_thread():
        ac, mounts = study_setup(aircraft, fuel_fraction, ("original", scheme), mount, tuned_dir,
                                 out, V=V, rho=rho, quick=quick, fmu=fmu, processes=processes)
        timing["mount"] = time.perf_counter() - t_start
        model = build_model(ac, "flight", V=V, rho=rho)
        original, mount = mounts["original"].inputs, mounts[scheme].inputs
        f, amp, phase = multisine(band, df)
        T = math.ceil((settle + T_p) / h - 1e-9) * h
        params = case_parameters(ac, aircraft, V, rho, False)
        fmu_file = str(fmu) if fmu is not None else str(fmu_run.fmu_path())
        cases = [{"T": T, "step": h, "f": f, "amp": amp, "phase": phase, "params": params,
                  "mount": m, "fmu": fmu_file} for m in (original, mount)]
        t1 = time.perf_counter()
        runs = fmu_run.run_parallel(_run_case, cases, processes, desc="afc FMU runs")
        timing["fmu_runs"] = time.perf_counter() - t1

        w2 = (2 * np.pi * f) ** 2
        H_fmu = [_lines(r["time"], r["y"], f, amp, phase, T_p, h) for r in runs]
        H_an = [transfer(model.system(m), f, [OUTPUT], "gust.w_y")[:, 0]
                for m in (original, mount)]
        H_y = transfer(model.system(original), f, ["outer.cm.y"], "gust.w_y")[:, 0]
        A = [np.abs(H) / w2 for H in H_fmu]
        An = [np.abs(H) / w2 for H in H_an]

        check = {}
        for lab, Hf, Ha in zip(("original", scheme), H_fmu, H_an):
            mag = np.abs(Ha)
            sig = mag >= 0.05 * mag.max()
            rel = np.abs(Hf - Ha) / mag
            check[lab] = {
                "max_rel_diff_significant": float(rel[sig].max()),
                "max_rel_amplitude_diff_significant": float(
                    (np.abs(np.abs(Hf) - mag) / mag)[sig].max()),
                "max_diff_rel_to_peak": float(np.abs(Hf - Ha).max() / mag.max()),
                "max_rel_diff_all_lines": float(rel.max()),
                "f_of_max_rel_diff_all_lines": float(f[np.argmax(rel)]),
                "hold_factor_min": float(np.sinc(f * h).min()),
            }
        check["max_rel_diff_significant"] = max(c["max_rel_diff_significant"]
                                                for c in check.values())
        check["max_diff_rel_to_peak"] = max(c["max_diff_rel_to_peak"] for k, c in check.items()
                                            if isinstance(c, dict))
        check["y_vs_a_y_analytic"] = float(np.max(np.abs(np.abs(H_y) - An[0] ) / np.abs(H_y)))

        # ---- tones and reductions
        modes0 = model.modes(original, f_max_hz=1.5 * band[1])
        modes1 = model.modes(mount, f_max_hz=1.5 * band[1], reference=modes0)
        tones0 = [(m.label, float(m.f_hz)) for m in modes0 if band[0] <= m.f_hz <= band[1]]
        tones1 = [(m.label, float(m.f_hz)) for m in modes1 if band[0] <= m.f_hz <= band[1]]
        fd = {m.label: m.f_hz for m in modes0}
        if "SK1" in fd and "SK2" in fd:
            band_te = (max(band[0], 0.9 * fd["SK1"]), min(band[1], 1.1 * fd["SK2"]))
            band_rule = "[0.9 f(SK1), 1.1 f(SK2)] of the original mount"
        else:
            band_te = tuple(band)
            band_rule = "the whole analysis band (no SK1/SK2 tone found)"
        p0 = _band_max(f, A[0], *band_te)
        p1 = _band_max(f, A[1], *band_te)
        per_tone = {}
        fs = [fk for _, fk in tones0]
        for i, (lab, fk) in enumerate(tones0):
            lo = math.sqrt(fs[i - 1] * fk) if i > 0 else band[0]
            hi = math.sqrt(fs[i + 1] * fk) if i + 1 < len(fs) else band[1]
            a0, a1 = _band_max(f, A[0], lo, hi), _band_max(f, A[1], lo, hi)
            per_tone[lab] = {"f_hz": fk, "band_hz": [lo, hi], "peak_original": a0,
                             "peak_tuned": a1, "reduction": a0 / a1 if a1 > 0 else None}
        # the outer engine's tones in the torsion/engine band: named for it,
        # or carrying >= ENGINE_PARTICIPATION of their strain energy in its
        # pylon and bonds (its vertical motion may live in a torsion tone)
        engine_tones = {}
        for m in modes0:
            if not (band_te[0] <= m.f_hz <= band_te[1]) or m.label not in per_tone:
                continue
            share = engine_participation(m.energy, ENGINE)
            if m.engine == ENGINE or share >= ENGINE_PARTICIPATION:
                engine_tones[m.label] = {
                    **per_tone[m.label], "participation": float(share),
                    "participation_vertical": float(engine_participation(m.energy, ENGINE,
                                                                         "vertical")),
                    "named_engine_tone": m.engine == ENGINE}
        ratio = A[0] / A[1]
        sel = (f >= band_te[0]) & (f <= band_te[1])

        # ---- files
        files = {}
        peak = p0
        files["csv"] = str(write_csv(
            out / "afc.csv",
            ["f [Hz]", "A_y original FMU [m/(m/s)]", f"A_y {scheme} FMU [m/(m/s)]",
             "A_y original analytic [m/(m/s)]", f"A_y {scheme} analytic [m/(m/s)]",
             "normalised original FMU [1]", f"normalised {scheme} FMU [1]",
             "normalised original analytic [1]", f"normalised {scheme} analytic [1]"],
            np.column_stack([f, A[0], A[1], An[0], An[1], A[0] / peak, A[1] / peak,
                             An[0] / peak, An[1] / peak])))
        if plot:
            png = out / "afc_fig5.png"
            _plot(png, f, A[0], A[1], An[0], An[1], tones0, tones1, band_te, p0, scheme)
            files["png"] = str(png)

    timing["total"] = time.perf_counter() - t_start
    result = {
        "study": "afc", "V": V, "rho": rho, "fuel_fraction": fuel_fraction,
        "aircraft": str(Path(aircraft).resolve()) if aircraft else "built-in example",
        "quantity": ("A_y = |a_y| / (2 pi f)^2 of outer.cm.a_y per unit gust velocity at the "
                     "nose [m per m/s]: vertical displacement amplitude of the outer engine CM"),
        "scheme": scheme,
        "mount_file": str(mounts[scheme].path) if mounts[scheme].path else None,
        "tuned_engines": mounts[scheme].meta.get("engines"), "mounts": mounts_as_dict(mounts),
        "excitation": {"type": "Schroeder multisine", "band_hz": list(band), "df_hz": df,
                       "n_lines": int(f.size), "rms_m_per_s": 1.0, "step_s": h,
                       "settle_s": settle, "period_s": T_p, "duration_s": T},
        "normalised_by": "peak A_y of the original mount in the torsion/engine band",
        "peak_original": float(A[0].max()), "peak_tuned": float(A[1].max()),
        "peak_original_band": p0, "peak_tuned_band": p1,
        "f_peak_original_hz": float(f[np.argmax(A[0])]),
        "f_peak_tuned_hz": float(f[np.argmax(A[1])]),
        "torsion_engine_band_hz": list(band_te), "torsion_engine_band_rule": band_rule,
        "afc_peak_reduction": p0 / p1,
        f"afc_peak_reduction_{scheme}": p0 / p1,
        "afc_tone_reductions": {k: v["reduction"] for k, v in engine_tones.items()},
        "outer_engine_tones": engine_tones,
        "afc_peak_reduction_whole_band": float(A[0].max() / A[1].max()),
        "reduction_by_tone": per_tone,
        "pointwise_ratio_in_band": {"min": float(ratio[sel].min()), "max": float(ratio[sel].max()),
                                    "median": float(np.median(ratio[sel])),
                                    "fraction_ge_1_5": float(np.mean(ratio[sel] >= 1.5))},
        "tones_original": [{"label": l, "f_hz": v} for l, v in tones0],
        "tones_tuned": [{"label": l, "f_hz": v} for l, v in tones1],
        "fmu_vs_analytic": check,
        "files": files, "timing_s": timing,
    }
    write_json(out / "afc.json", result)
    files["results"] = str(out / "afc.json")
    return result


def summary(r: dict) -> dict:
    """The JSON summary of an :func:`afc` result (what the command prints):
    the peak reductions [1] in the torsion/engine band [Hz] and per tone,
    the FMU against the analytic H(jω), the mounts, the files."""
    return {"study": "afc", "scheme": r["scheme"], "afc_peak_reduction": r["afc_peak_reduction"],
            "afc_tone_reductions": r["afc_tone_reductions"],
            "torsion_engine_band_hz": r["torsion_engine_band_hz"],
            "reduction_by_tone": {k: v["reduction"] for k, v in r["reduction_by_tone"].items()},
            "fmu_vs_analytic_max_rel_diff": r["fmu_vs_analytic"]["max_rel_diff_significant"],
            "fmu_vs_analytic_max_diff_rel_to_peak": r["fmu_vs_analytic"]["max_diff_rel_to_peak"],
            "mounts": r["mounts"], "files": r["files"], "seconds": round(r["timing_s"]["total"], 2)}


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``afc`` sub-command (figure 5: fig2 by default)."""
    p = subparsers.add_parser(
        "afc", help="AFC of the outer engine's vertical oscillation through the FMU (fig 5)")
    add_study_arguments(p, "results/afc", "coarse lines, short record", scheme="fig2")
    p.set_defaults(func=lambda args: print_summary(summary(afc(**study_kwargs(args)))))
    return p
