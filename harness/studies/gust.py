"""Study 2 (``python -m harness gust``): the discrete-gust response through the
FMU, original mount against the tuned figure-1 scheme (the paper's figures 3
and 4).

The case is the paper's: V = 100 m/s, sea level (ρ = 1.225 kg/m³), no fuel,
a vertical "1 − cos" gust of 10 m/s (U_ds = 10 m/s for every gradient:
``amplitude="paper"``; ``amplitude="cs25"`` takes U_ds = U_ref F_g (H/107 m)^(1/6)
of CS-25.341(a) instead, with U_ref = 17.07 m/s at sea level and F_g = 1 by
default).  U_ref and so U_ds of CS-25 are equivalent airspeeds: the FMU gets
the true gust velocity U_ds √(ρ₀/ρ) (the same at sea level).  ``altitude``
sets ρ, the speed of sound and the default U_ref(h) of that ISA altitude.  The gust starts at the nose at t = ``t0`` and reaches every
aerodynamic strip x/V later (the FMU's gust-penetration delays).

Runs (in parallel): every gradient H of the CS-25.341(a) sweep (9 .. 107 m,
geometric, :func:`epw_mmae.inputs.cs25_gradients`), original and tuned mount.
The critical gradient is the one with the largest |ΔM_x| at the outer pylon
root for the original mount (unless ``H`` is given); its runs give the
oscillograms, normalised by the original's peak |ΔM_x| of each output.

The FMU holds the gust over each communication step; the gust is sampled at
the step midpoints t_k + h/2, so the held signal follows the continuous gust
to second order in h.

Decay after the gust: from the moment the gust has left the last strip
(t0 + 2H/V + max delay), the local maxima of |ΔM_x| are fitted with an
exponential envelope A e^{−σ t} (least squares on ln|peak|): σ [1/s], the
logarithmic decrement δ = σ / f (f from the zero crossings of the residual),
and the time for the envelope to fall to 10 % of the original's peak.  A
model-free figure goes with it: the time after the gust until |ΔM_x| stays
below 10 % of the original's peak.

Cross-check: for the critical gradient, both mounts, the model's own
response by ``scipy.signal.lsim`` of its state space with every delayed
input channel fed the exact continuous gust (u_j(t) = w(t − τ_j), linear
interpolation on a grid four times finer than the FMU step), compared with
the FMU's outputs: max |y_FMU − y_lsim| / max |y_lsim|.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np
from epw_mmae import atmosphere, limits
from epw_mmae.inputs import (
    cs25_design_gust_velocity,
    cs25_gradients,
    cs25_reference_gust_velocity,
    one_minus_cosine_gust,
)
from epw_mmae.statespace import build_model

from .. import fmu_run
from ..campaign.schema import gust_step
from ..cli import add_atmosphere_arguments, add_study_arguments, print_summary, study_kwargs
from ..cli import atmosphere as atmosphere_of
from ..mounts import mounts_as_dict, study_setup
from ..toolkit import case_parameters, write_csv, write_json

__all__ = ["OUTPUTS", "decay_metrics", "design_gust_tas", "gust", "register"]

OUTPUTS = ("outer.pylon_root.M_x", "outer.wing_section.M_x")
_RECORD = OUTPUTS + ("wing_root.M_x",)
_FIG = {"outer.pylon_root.M_x": ("fig3", "ΔM̄_x at the outer pylon root (figure 3)"),
        "outer.wing_section.M_x": ("fig4", ("ΔM̄_x at the wing section of the outer engine "
                                           "(figure 4)"))}


def _gust_signal(t, t0, V, H, U):
    """Gust at the nose [m/s] at times t: 1 − cos, starting at t0."""
    return one_minus_cosine_gust(V * (np.asarray(t, float) - t0), H, U)


def design_gust_tas(H: float, U_ref_eas: float, F_g: float, rho: float) -> float:
    """The CS-25.341(a) design gust velocity the FMU gets [m/s TAS]:
    U_ds = U_ref F_g (H/107 m)^(1/6) is an equivalent airspeed, so
    U_ds √(ρ₀/ρ) at density ``rho`` [kg/m³] (``H`` [m], ``U_ref_eas`` [m/s EAS])."""
    return (float(cs25_design_gust_velocity(H, U_ref_eas, F_g))
            * math.sqrt(atmosphere.RHO0 / float(rho)))


def _run_case(case) -> dict:
    """One FMU run (worker)."""
    n = round(case["T"] / case["step"])
    t = np.arange(n + 1) * case["step"]
    w = _gust_signal(t + 0.5 * case["step"], case["t0"], case["V"], case["H"], case["U"])
    r = fmu_run.simulate(case["T"], case["step"], list(_RECORD), inputs={"gust.w_y": (t, w)},
                         parameters=case["params"], mount=case["mount"], fmu=case["fmu"])
    return {"time": r["time"], "w": w, **{o: r[o] for o in _RECORD}}


def decay_metrics(t, y, t_after: float, reference_peak: float) -> dict:
    """How fast the residual oscillation ``y(t)``, ``t > t_after``, dies out.

    Returns σ [1/s] and δ [1] of an exponential envelope fit to the local
    maxima of |y|, the dominant frequency [Hz] from zero crossings, the time
    [s] after ``t_after`` for the fitted envelope to reach 10 % of
    ``reference_peak``, and the time [s] after ``t_after`` until |y| stays
    below 10 % of ``reference_peak`` (None if it does not within the record).
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    sel = t > t_after
    tr, yr = t[sel], y[sel]
    thr = 0.1 * reference_peak
    above = np.nonzero(np.abs(y) >= thr)[0]
    settle = None
    if above.size == 0 or t[above[-1]] <= t_after:
        settle = 0.0
    elif above[-1] < len(t) - 1 - max(5, len(t) // 50):
        settle = float(t[above[-1] + 1] - t_after)
    out = {"settle_10pct_s": settle, "sigma_per_s": None, "log_decrement": None,
           "f_residual_hz": None, "envelope_10pct_s": None, "n_peaks": 0,
           "residual_peak": float(np.abs(yr).max()) if yr.size else 0.0}
    if yr.size < 5:
        return out
    a = np.abs(yr)
    floor = 1e-4 * reference_peak
    pk = np.nonzero((a[1:-1] >= a[:-2]) & (a[1:-1] > a[2:]) & (a[1:-1] > floor))[0] + 1
    # dominant frequency: zero crossings (linearly interpolated times) of the
    # residual while it is above the noise floor
    live = np.nonzero(a > floor)[0]
    if live.size > 2:
        ys, ts = yr[:live[-1] + 1], tr[:live[-1] + 1]
        i = np.nonzero(np.sign(ys[1:]) * np.sign(ys[:-1]) < 0)[0]
        tz = ts[i] - ys[i] * (ts[i + 1] - ts[i]) / (ys[i + 1] - ys[i])
        if tz.size >= 3:
            out["f_residual_hz"] = float((tz.size - 1) / (2.0 * (tz[-1] - tz[0])))
    out["n_peaks"] = int(pk.size)
    if pk.size >= 3:
        slope, icept = np.polyfit(tr[pk], np.log(a[pk]), 1)
        sigma = -float(slope)
        out["sigma_per_s"] = sigma
        if out["f_residual_hz"]:
            out["log_decrement"] = sigma / out["f_residual_hz"]
        if sigma > 0.0:
            t10 = (icept - math.log(thr)) / sigma
            out["envelope_10pct_s"] = float(max(t10 - t_after, 0.0))
    return out


def _lsim_reference(model, mount, outputs, t_out, t0, V, H, U, refine: int = 4):
    """The model's response to the continuous gust (scipy.signal.lsim, linear
    interpolation of the exact delayed channel inputs on a grid ``refine``
    times finer than ``t_out``)."""
    from scipy import signal

    sys_ = model.system(mount)
    rows = [sys_.index("output", o) for o in outputs]
    h = t_out[1] - t_out[0]
    tf = np.arange((len(t_out) - 1) * refine + 1) * (h / refine)
    src = np.array([s == "gust.w_y" for s in sys_.input_source])
    U_ch = np.zeros((tf.size, len(sys_.input_source)))
    for j in np.nonzero(src)[0]:
        U_ch[:, j] = _gust_signal(tf - sys_.input_delays[j], t0, V, H, U)
    _, y, _ = signal.lsim((sys_.A, sys_.B, sys_.C[rows], sys_.D[rows]), U_ch, tf)
    return y[::refine].reshape(len(t_out), len(rows))


def _plot_oscillogram(path, t, orig, tuned, title, H, U):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.2))
    ax.plot(t, orig, "k-", lw=1.2, label="original mount")
    ax.plot(t, tuned, "k--", lw=1.2, label="tuned fig. 1 mount (released about Ox1)")
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("ΔM_x / max|ΔM_x,original| [1]")
    ax.set_title(f"{title}\nV = 100 m/s, 1-cos gust H = {H:.3g} m, U_ds = {U:.3g} m/s, "
                 "no fuel", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_sweep(path, sweep):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(OUTPUTS), figsize=(10, 4))
    Hs = [s["H"] for s in sweep]
    for ax, o in zip(axes, OUTPUTS):
        ax.plot(Hs, [s[o]["original"] / 1e3 for s in sweep], "ko-", label="original")
        ax.plot(Hs, [s[o]["tuned"] / 1e3 for s in sweep], "ks--", mfc="none", label="tuned fig. 1")
        ax.set_xscale("log")
        ax.set_xlabel("gust gradient H [m]")
        ax.set_ylabel("peak |ΔM_x| [kN m]")
        ax.set_title(o, fontsize=9)
        ax.grid(True, alpha=0.3, which="both")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def gust(*, quick: bool = False, out="results/gust", aircraft=None, mount="tuned",
         scheme: str = "fig1", V: float = 100.0, rho: float | None = None, U: float = 10.0,
         amplitude: str = "paper", U_ref: float | None = None, F_g: float = 1.0,
         altitude: float | None = None, a_inf: float | None = None,
         fuel_fraction: float | None = 0.0, gradients=None, H: float | None = None,
         step: float = 0.01, t0: float = 0.2, window: float | None = None, fmu=None,
         processes: int | None = None, tuned_dir=None, plot: bool = True) -> dict:
    """Discrete-gust study (see the module notes).

    Parameters
    ----------
    quick : bool
        3 gradients and a 6 s decay window (default 12 gradients, 10 s).
    out : path
        Output folder (PNG, CSV, JSON).
    aircraft : path, optional
        Aircraft file (default: built-in example).
    mount, tuned_dir : the fig1 mount (``tuned``, ``default`` or a file) and the tune
        study's folder (default ``out/../tune``), :func:`harness.mounts.resolve_mount`.
    scheme : str
        Released scheme of the tuned mount.
    V, rho : float
        True airspeed [m/s], density [kg/m^3] (default 1.225, or ISA of ``altitude``).
    U : float
        Gust amplitude U_ds [m/s TAS] (``amplitude="paper"``).
    amplitude : {"paper", "cs25"}
        U_ds = U for every H, or the CS-25 U_ds(H) with ``U_ref`` [m/s EAS]
        (default U_ref of ``altitude``, 17.07 at sea level) and ``F_g``,
        converted to TAS: U_ds √(ρ₀/ρ).
    altitude : float, optional
        ISA altitude [m]: ρ and a_inf together (not with ``rho`` or ``a_inf``).
    a_inf : float, optional
        Speed of sound [m/s] (default ISA sea level, or of ``altitude``).
    fuel_fraction : float or None
        0 = no fuel (the paper's case).
    gradients : sequence of float, optional
        Gust gradients H [m] (default :func:`cs25_gradients` (12), quick 3).
    H : float, optional
        Gradient of the oscillograms [m]; default: the critical one.
    step : float
        Largest FMU communication step [s]; a gradient whose gust (2H/V) would
        get fewer than 40 steps gets 2H/(40 V)
        (:func:`harness.campaign.schema.gust_step`).
    t0 : float
        Time the gust reaches the nose [s].
    window : float, optional
        Record after the gust has passed the aircraft [s] (10, quick 6).
    """
    t_start = time.perf_counter()
    timing = {}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if amplitude not in ("paper", "cs25"):
        raise ValueError(f"amplitude: {amplitude!r} (allowed: paper, cs25)")
    if altitude is not None:
        if rho is not None or a_inf is not None:
            raise ValueError("altitude gives rho and a_inf (ISA): not with rho or a_inf")
        rho, a_inf = atmosphere.isa(altitude)
    rho = 1.225 if rho is None else float(rho)
    a_inf = limits.A_INF_DEFAULT if a_inf is None else float(a_inf)
    if U_ref is None:
        U_ref = float(cs25_reference_gust_velocity(altitude or 0.0))
    eas_to_tas = math.sqrt(atmosphere.RHO0 / rho)       # U_ref, U_ds of CS-25 are EAS
    with fmu_run.single_blas_thread():
        ac, mounts = study_setup(aircraft, fuel_fraction, ("original", scheme), mount, tuned_dir,
                                 out, V=V, rho=rho, quick=quick, fmu=fmu, processes=processes)
        model = build_model(ac, "flight", V=V, rho=rho, a_inf=a_inf)
        original, mount = mounts["original"].inputs, mounts[scheme].inputs
        timing["setup"] = time.perf_counter() - t_start
        tau_max = float(model.system(original).input_delays.max())
        Hs = [float(h) for h in (gradients if gradients is not None
                                 else cs25_gradients(3 if quick else 12))]
        if H is not None and not any(abs(H - h) < 1e-9 for h in Hs):
            Hs = sorted(Hs + [float(H)])

        def U_of(h):
            if amplitude == "paper":
                return float(U)
            return design_gust_tas(h, U_ref, F_g, rho)

        window = float(window if window is not None else (6.0 if quick else 10.0))
        T = t0 + 2.0 * max(Hs) / V + tau_max + window
        # every gust resolved by at least MIN_STEPS_PER_GUST steps (the campaign's rule)
        steps = {h: gust_step(step, h, V) for h in Hs}
        T_of = {h: math.ceil(T / steps[h] - 1e-9) * steps[h] for h in Hs}
        T = math.ceil(T / step - 1e-9) * step
        params = case_parameters(ac, aircraft, V, rho, False, a_inf=a_inf)
        fmu_file = str(fmu) if fmu is not None else str(fmu_run.fmu_path())
        cases = [{"H": h, "U": U_of(h), "t0": t0, "V": V, "T": T_of[h], "step": steps[h],
                  "mount": m,
                  "params": params, "fmu": fmu_file, "label": lab}
                 for h in Hs for lab, m in (("original", original), ("tuned", mount))]
        t1 = time.perf_counter()
        runs = fmu_run.run_parallel(_run_case, cases, processes, desc="gust FMU runs")
        timing["fmu_runs"] = time.perf_counter() - t1
        res = {(c["H"], c["label"]): r for c, r in zip(cases, runs)}

        sweep = []
        for h in Hs:
            row = {"H": h, "U_ds": U_of(h)}
            for o in _RECORD:
                po = float(np.abs(res[(h, "original")][o]).max())
                pt = float(np.abs(res[(h, "tuned")][o]).max())
                row[o] = {"original": po, "tuned": pt, "reduction": po / pt if pt > 0 else None}
            sweep.append(row)
        crit_rule = ("gradient of the sweep with the largest |ΔM_x| at the outer pylon root, "
                     "original mount")
        if H is None:
            H_c = max(sweep, key=lambda r: r["outer.pylon_root.M_x"]["original"])["H"]
        else:
            H_c, crit_rule = float(H), "given"
        ro, rt = res[(H_c, "original")], res[(H_c, "tuned")]
        t = ro["time"]
        t_after = t0 + 2.0 * H_c / V + tau_max

        peaks, decay, norm = {}, {}, {}
        for o in _RECORD:
            po = float(np.abs(ro[o]).max())
            pt = float(np.abs(rt[o]).max())
            peaks[o] = {"original": po, "tuned": pt, "reduction": po / pt if pt > 0 else None,
                        "original_max": float(ro[o].max()), "original_min": float(ro[o].min()),
                        "tuned_max": float(rt[o].max()), "tuned_min": float(rt[o].min()),
                        "unit": "N.m"}
            norm[o] = (ro[o] / po, rt[o] / po)
            decay[o] = {"original": decay_metrics(t, ro[o], t_after, po),
                        "tuned": decay_metrics(t, rt[o], t_after, po)}
        sweep_max = {}
        for o in _RECORD:
            ko = max(sweep, key=lambda r: r[o]["original"])
            kt = max(sweep, key=lambda r: r[o]["tuned"])
            sweep_max[o] = {"original": ko[o]["original"], "H_original": ko["H"],
                            "tuned": kt[o]["tuned"], "H_tuned": kt["H"],
                            "reduction": ko[o]["original"] / kt[o]["tuned"]}

        # ---- cross-check against the model's own response
        t1 = time.perf_counter()
        cross = {"method": "scipy.signal.lsim of the model's state space, every delayed gust "
                           "channel fed the exact continuous 1-cos gust (linear interpolation, "
                           "grid h/4); error = max|y_FMU - y_lsim| / max|y_lsim|",
                 "H": H_c, "step": steps[H_c], "max_rel_error": {}}
        ref = {}
        for lab, m, r in (("original", original, ro), ("tuned", mount, rt)):
            y = _lsim_reference(model, m, list(OUTPUTS), t, t0, V, H_c, U_of(H_c))
            ref[lab] = y
            for k, o in enumerate(OUTPUTS):
                err = float(np.abs(r[o] - y[:, k]).max() / np.abs(y[:, k]).max())
                cross["max_rel_error"].setdefault(o, {})[lab] = err
        cross["max"] = max(v for d in cross["max_rel_error"].values() for v in d.values())
        timing["cross_check"] = time.perf_counter() - t1

        # ---- files
        files = {}
        osc = out / "gust_oscillograms.csv"
        cols = ["time [s]", "gust.w_y at the nose [m/s]"]
        data = [t, ro["w"]]
        for k, o in enumerate(OUTPUTS):
            cols += [f"{o} original [N.m]", f"{o} tuned [N.m]", f"{o} original normalised [1]",
                     f"{o} tuned normalised [1]", f"{o} original lsim [N.m]",
                     f"{o} tuned lsim [N.m]"]
            data += [ro[o], rt[o], norm[o][0], norm[o][1], ref["original"][:, k],
                     ref["tuned"][:, k]]
        files["oscillograms_csv"] = str(write_csv(osc, cols, np.column_stack(data)))
        swc = write_csv(out / "gust_sweep.csv",
                        ["H [m]", "U_ds [m/s]"] + [f"{o} {lab} peak [N.m]" for o in _RECORD
                                                   for lab in ("original", "tuned")],
                        [[r["H"], r["U_ds"]] + [r[o][lab] for o in _RECORD
                                                for lab in ("original", "tuned")]
                         for r in sweep])
        files["sweep_csv"] = str(swc)
        if plot:
            for o in OUTPUTS:
                tag, title = _FIG[o]
                p = out / f"gust_{tag}_{o.split('.')[1]}.png"
                _plot_oscillogram(p, t, norm[o][0], norm[o][1], title, H_c, U_of(H_c))
                files[f"{tag}_png"] = str(p)
            p = out / "gust_sweep.png"
            _plot_sweep(p, sweep)
            files["sweep_png"] = str(p)

    timing["total"] = time.perf_counter() - t_start
    result = {
        "study": "gust", "V": V, "rho": rho, "a_inf": a_inf, "M": V / a_inf,
        "altitude": altitude, "U_ref_EAS": U_ref if amplitude == "cs25" else None,
        "U_TAS_per_EAS": eas_to_tas, "fuel_fraction": fuel_fraction,
        "aircraft": str(Path(aircraft).resolve()) if aircraft else "built-in example",
        "amplitude": amplitude, "U_ds_critical": U_of(H_c), "step": step,
        "step_of_H": [{"H": h, "step": steps[h]} for h in Hs], "t0": t0,
        "duration": T, "scheme": scheme,
        "mount_file": str(mounts[scheme].path) if mounts[scheme].path else None,
        "tuned_engines": mounts[scheme].meta.get("engines"), "mounts": mounts_as_dict(mounts),
        "gradients": Hs, "critical_H": H_c, "critical_H_rule": crit_rule,
        "gust_end_s": t_after,
        "peaks": peaks, "peak_reduction_pylon_root": peaks["outer.pylon_root.M_x"]["reduction"],
        "peak_reduction_wing_section": peaks["outer.wing_section.M_x"]["reduction"],
        "sweep": sweep, "sweep_max": sweep_max, "decay": decay, "cross_check": cross,
        "files": files, "timing_s": timing,
    }
    write_json(out / "gust.json", result)
    files["results"] = str(out / "gust.json")
    return result


def summary(r: dict) -> dict:
    """The JSON summary of a :func:`gust` result (what the command prints):
    the critical gradient H [m] and U_ds [m/s]; per output the peaks |ΔM_x|
    [N m] original and tuned, their ratio and the decay; the FMU against
    lsim; the mounts; the files."""
    s = {"study": "gust", "critical_H_m": r["critical_H"], "U_ds_m_per_s": r["U_ds_critical"]}
    for o in OUTPUTS:
        p, d = r["peaks"][o], r["decay"][o]
        s[o] = {"peak_original_Nm": p["original"], "peak_tuned_Nm": p["tuned"],
                "peak_reduction": p["reduction"],
                "settle_10pct_s": {k: d[k]["settle_10pct_s"] for k in d},
                "sigma_per_s": {k: d[k]["sigma_per_s"] for k in d}}
    s["fmu_vs_lsim_max_rel_error"] = r["cross_check"]["max"]
    s["mounts"] = r["mounts"]
    s["files"] = r["files"]
    s["seconds"] = round(r["timing_s"]["total"], 2)
    return s


def _cmd(args) -> int:
    # --altitude: ISA rho, a and U_ref(h) together; else --rho (sea-level a and U_ref)
    air = ({"altitude": args.altitude} if args.altitude is not None else
           {"rho": atmosphere_of(args)[0]})
    return print_summary(summary(gust(**study_kwargs(args), H=args.H, amplitude=args.amplitude,
                                      V=args.V, **air)))


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``gust`` sub-command."""
    p = subparsers.add_parser(
        "gust", help="1-cos gust through the FMU: oscillograms original vs tuned (figs 3, 4)")
    add_study_arguments(p, "results/gust", "3 gradients, short record", scheme="fig1")
    p.add_argument("--H", type=float, default=None,
                   help="gust gradient of the oscillograms [m] (default: the critical one)")
    p.add_argument("--amplitude", choices=("paper", "cs25"), default="paper",
                   help="U_ds = 10 m/s (paper) or the CS-25 U_ds(H) with F_g = 1 (U_ref of the "
                        "altitude, EAS, converted to TAS)")
    p.add_argument("--V", type=float, default=100.0, help="true airspeed [m/s] (default 100)")
    add_atmosphere_arguments(p)
    p.set_defaults(func=_cmd)
    return p
