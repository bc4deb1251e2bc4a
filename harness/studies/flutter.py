"""Stability against airspeed for the original mount and the released
schemes: V-g / V-f data, flutter and divergence speeds.

``python -m harness flutter [--aircraft FILE] [--v-max M/S] [--dv M/S] [--rho KG/M3 | --altitude M] [--json] [--plot PNG]``

The sweep is at constant altitude: ρ and the speed of sound a fixed (sea
level by default, ISA of ``--altitude``), the Mach number V / a growing with
V, so each speed is a matched point (V and M consistent at that altitude).
"""

from __future__ import annotations

import numpy as np
from epw_mmae import build_structural_model, limits, load_aircraft
from epw_mmae.engines import SCHEMES
from epw_mmae.flutter import FlutterResult, flutter_sweep

__all__ = ["flutter_study", "format_summary", "plot_vg"]


def flutter_study(aircraft: str | None = None, schemes=SCHEMES, v_max: float = 250.0,
                  dv: float = 5.0, rho: float = 1.225, f_max_hz: float = 12.0,
                  progress: bool = False, a_inf: float = limits.A_INF_DEFAULT
                  ) -> dict[str, FlutterResult]:
    """Flutter sweep of each mount scheme.

    Parameters
    ----------
    aircraft : str, optional
        Aircraft file (default: the built-in example).
    schemes : sequence of str
        Mount schemes (``original``, ``fig1``, ``fig2``, ``fig2t``; those
        the aircraft file does not define are skipped; a clean wing has only
        ``original``).
    v_max, dv : float
        Highest speed and step of the sweep [m/s].
    rho : float
        Air density [kg/m^3].
    f_max_hz : float
        Tones tracked: those up to this frequency at the first speed [Hz].
    a_inf : float
        Speed of sound [m/s] of the sweep's altitude (M = V / a_inf).
    """
    from ..fmu_run import single_blas_thread

    problems = limits.check_mach(float(v_max), a_inf)
    if problems:
        raise ValueError(f"--v-max {v_max:g} m/s: " + "; ".join(problems))
    ac = load_aircraft(aircraft)
    sm = build_structural_model(ac, "flight")
    V = np.arange(dv, v_max + 1e-9, dv)
    out = {}
    it = schemes
    if progress:
        from ..progress import progress as progress_display
        it = progress_display(schemes, desc="flutter", unit="scheme")
    # the matrices are small: one BLAS thread is much faster than several
    # fighting over two cores
    with single_blas_thread():
        for s in it:
            if ac.engines and s != "original" and s not in ac.schemes:
                continue                 # a scheme the aircraft file does not define
            inp = sm.inputs(s) if ac.engines else {}
            out[s] = flutter_sweep(sm, inp, V=V, rho=rho, f_max_hz=f_max_hz, a_inf=a_inf)
    return out


def format_summary(results: dict[str, FlutterResult], v_max: float) -> str:
    lines = [(f"{'scheme':<10} {'flutter speed':>16} {'frequency':>10} {'mode':>6} "
             f"{'divergence':>14}")]
    for s, r in results.items():
        fs = (f"{r.flutter_speed:11.1f} m/s" if r.flutter_speed is not None
              else f"none below {v_max:g} m/s".rjust(16))
        ff = f"{r.flutter_frequency_hz:6.2f} Hz" if r.flutter_frequency_hz is not None else ""
        dv = (f"{r.divergence_speed:9.1f} m/s" if r.divergence_speed is not None
              else "none".rjust(14))
        lines.append(f"{s:<10} {fs:>16} {ff:>10} {r.flutter_mode or '':>6} {dv:>14}")
    r0 = next(iter(results.values()), None)
    if r0 is not None:
        lines.append(f"constant altitude: rho = {r0.rho:.4g} kg/m3, a = {r0.a_inf:.2f} m/s "
                     f"(M = V / a, {float(r0.V[0]) / r0.a_inf:.3f} .. "
                     f"{float(r0.V[-1]) / r0.a_inf:.3f})")
    return "\n".join(lines)


def plot_vg(results: dict[str, FlutterResult], path: str) -> str:
    """V-g and V-f diagrams, one column per scheme, written as a PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(results), figsize=(5 * len(results), 7), sharex=True,
                             squeeze=False)
    for k, (s, r) in enumerate(results.items()):
        styles = [(c, ls) for ls in ("-", "--", ":") for c in plt.rcParams["axes.prop_cycle"].by_key()["color"]]
        for j, lab in enumerate(r.labels):
            c, ls = styles[j % len(styles)]
            axes[0, k].plot(r.V, r.f_hz[:, j], color=c, ls=ls, label=lab)
            axes[1, k].plot(r.V, r.zeta[:, j], color=c, ls=ls, label=lab)
        axes[1, k].axhline(0.0, color="k", lw=0.8)
        if r.flutter_speed is not None:
            for ax in axes[:, k]:
                ax.axvline(r.flutter_speed, color="r", ls="--", lw=0.8)
        axes[0, k].set_title(f"{s}, rho = {r.rho:g} kg/m3")
        axes[0, k].set_ylabel("frequency f [Hz]")
        axes[1, k].set_ylabel("damping ratio zeta [1]")
        axes[1, k].set_xlabel("airspeed V [m/s]")
        axes[0, k].grid(True, alpha=0.3)
        axes[1, k].grid(True, alpha=0.3)
        # the tracked tones differ between schemes: a legend per column
        axes[1, k].legend(fontsize=7, ncol=2, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
