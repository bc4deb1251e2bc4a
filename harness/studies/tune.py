"""Study 1 (``python -m harness tune``): stage 1 of the paper, the tuning of a
released engine mount, one engine at a time.

For a released scheme — ``fig1``: bond 4 (rotation about Ox1) released and
replaced by a spring ``b = b_d4`` [N m/rad] and a damper ``d = d_d4``
[N m s/rad]; ``fig2``: bond 5 (rotation about the axis a-a, parallel to Ox2);
``fig2t``: bond 6 (about the transverse horizontal axis Ox3 through O_d, the
other reading of figure 2) — the paper takes as tuned "the parameters at
which the damping coefficients (the real part of the characteristic
equation roots) of the motor tones reached the maximum values on absolute
size", the tones of the released engine.  Here:

Tones of an engine
    at the original mount, the aeroelastic modes at V below ``f_max_hz``
    (10 Hz) that are that engine's engine tones by name (SDV*, SB*, SPR*:
    their largest share of strain energy in pylons and bonds, most of it in
    that engine's, :attr:`epw_mmae.coupled.Mode.engine`), or that carry at
    least ``ENGINE_PARTICIPATION`` (25 %) of their strain energy in that
    engine's pylon and bonds (engine participation,
    :func:`epw_mmae.coupled.engine_participation`: in the example the outer
    engine's vertical motion lives in the wing-torsion tones SK1 and SK2).
    At another mount the same tones are found by MAC tracking from the
    original mount (:func:`epw_mmae.coupled.track`, Hungarian assignment on
    1 − MAC + 0.5 |ln f/f_ref|).
Objective of an engine
    the paper's: the damping coefficients |Re λ| of the released engine's
    tones as large as possible — as one number, the geometric mean over
    its tones of the damping gain |Re λ| / |Re λ|_original (every tone's
    relative gain weighs the same; a mount that loses one of them or leaves
    one undamped does not count).  Unlike the damping of the least damped
    tone, it does not single out the tone the released bond cannot reach,
    and it has no knife edge where two tones coalesce (a symmetric function
    of the pair).  Each engine's released bond is tuned for its own
    objective, so the inner and outer engines may get different mounts.
Tuning
    pass 1: for each engine, its objective on a log grid of b × d with the
    other engines on the original mount (grid points in parallel), and
    Nelder–Mead on (log b, log d) from its best stable grid point; pass 2:
    each engine refined again by Nelder–Mead with the others at their
    tuned mounts (one Gauss–Seidel sweep: the engines couple through the
    wing).  Only mounts stable at V count.  The flutter margin — no root
    with Re λ > 0 at any speed up to ``margin × V_D`` (1.15 V_D, CS 25.629(b)(1); V_D
    the aircraft file's ``[speeds]`` V_D as a true airspeed at the tuning's density,
    200 m/s for the example at sea level; :data:`DEFAULT_V_D` without a table),
    scanned every ``dV`` m/s and refined by bisection — is checked on the
    tuned mount of all engines together and, for the map, on each engine's
    grid neighbours; if the tuned mount fails, each engine whose own tuned
    mount fails is moved to the best grid point that passes and then
    bisected back towards its tuned value (the constrained optimum lies on
    the margin's boundary).
Reported gains (tuned / original, at the tuned mount of all engines)
    ``damping_gain``: of the least damped engine tone over all engines
    (the objective of the earlier one-mount tuning, kept for comparison);
    per tone: ``tone_table`` lists every tone of each engine (as defined
    above) with f, ζ and |Re λ| original and tuned and the gain;
    ``engine_objective`` each engine's objective at the tuned mount of all
    engines; ``damping_gain_best_tone``
    the largest of those gains; ``damping_gain_robust``: the smallest
    ``damping_gain`` over the box b, d × (0.9, 1, 1.1) of every engine (3^(2
    n_engines) mounts), with the worst gain of each tone over the same box.

The map is evaluated at the paper's case (V = 100 m/s, ρ = 1.225 kg/m³,
flight, no fuel).  The tuning uses the model package directly (the package
inside the FMU).  The optimum is then checked through the FMU: its
calculated parameters ``modes[k].f`` / ``modes[k].zeta`` at the tuned mount
inputs against the model's modes.  The tuned mount of all engines is written
with :func:`harness.fmu_run.save_mount` as ``tuned_<scheme>.json``, the
FMU's start values of its mount inputs for the other studies and for users'
simulators, and the same values as an SSP 1.0 parameter set,
``tuned_<scheme>.ssv`` (:func:`harness.mount_file.save_mount_ssv`).

Why one module of about 1000 lines: it is one study, stage 1 of the paper
(each engine's damping map over its released bond, the search for the
optimum with the flutter margin, the per-tone and robustness tables, the
mount files and plots); its parts share the tuning's objective and its
settings.  The flutter search it uses is the model's :mod:`epw_mmae.flutter`,
the mount policy :mod:`harness.mounts`.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import math
import re
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from epw_mmae import build_structural_model
from epw_mmae.atmosphere import isa_altitude_of_density
from epw_mmae.coupled import ENGINE_TONES, engine_participation
from epw_mmae.engines import EngineInputs, mount_preset
from epw_mmae.flutter import first_unstable_speed, unstable_scan_speed
from epw_mmae.speeds import dive_speed_tas
from epw_mmae.statespace import NEUTRAL_ROOT_TOL, build_model

from .. import fmu_run
from ..cli import add_study_arguments, print_summary
from ..mount_file import save_mount_ssv
from ..toolkit import (
    aircraft_key,
    case_parameters,
    mount_from_start_values,
    prepare_aircraft,
    tuned_mount_file,
    write_csv,
    write_json,
)

__all__ = [
    "ENGINE_PARTICIPATION",
    "RELEASED_SCHEMES",
    "ROBUST_BOX",
    "TONE_F_MAX_HZ",
    "MarginNotMet",
    "design_dive_speed",
    "engine_tone_damping",
    "register",
    "result_mount",
    "scheme_inputs",
    "summary",
    "tone_damping",
    "tune",
]

TONE_F_MAX_HZ = 10.0
#: [m/s TAS] the flutter margin's V_D for an aircraft file without ``[speeds]``
#: (the tuning's constant before the design speeds were in the file)
DEFAULT_V_D = 250.0
ENGINE_PARTICIPATION = 0.25   # [1] share of strain energy in an engine's pylon and bonds
ROBUST_BOX = 0.10             # [1] relative half-width of the robustness box in b and d
RELEASED_SCHEMES = ("fig1", "fig2", "fig2t")
_TONE_RE = re.compile(r"^({})\d*'*$".format("|".join(ENGINE_TONES)))


# --------------------------------------------------------------------------
# the aircraft of a study point and its models (cached per process)
# --------------------------------------------------------------------------

def scheme_inputs(ac, scheme: str, released) -> dict[str, EngineInputs]:
    """Engine inputs with the engines of ``released`` ({engine: (b, d)} or
    pairs) on ``scheme`` with their own added spring ``b`` and damper ``d``;
    the other engines on the original mount."""
    rel = dict(released)
    return {e.name: EngineInputs.from_engine(
        e, mount_preset(ac, e.name, scheme, *rel[e.name]) if e.name in rel else e.mount)
        for e in ac.engines}


def result_mount(result: dict) -> dict[str, EngineInputs]:
    """The tuned mount (all engines) of a :func:`tune` result."""
    return mount_from_start_values(result["mount_start_values"])


def design_dive_speed(ac, rho: float, V_D: float | None = None) -> tuple[float, str]:
    """The V_D [m/s TAS] of the flutter margin at the density ``rho``
    [kg/m³] and where it comes from: ``V_D`` as given, else the aircraft
    file's ``[speeds]`` V_D at the ISA altitude of ``rho``, else
    :data:`DEFAULT_V_D`."""
    if V_D is not None:
        return float(V_D), "given (--V-D)"
    if ac.speeds is None:
        return DEFAULT_V_D, (f"the tuning's default {DEFAULT_V_D:g} m/s (the aircraft file has "
                             "no [speeds] table)")
    h = isa_altitude_of_density(rho)
    v = dive_speed_tas(ac, rho)
    return v, (f"the aircraft file's [speeds] V_D = {ac.speeds.V_D:g} m/s EAS"
               + (f", M_D = {ac.speeds.M_D:g}" if ac.speeds.M_D is not None else "")
               + f", at the ISA altitude {h:.0f} m of rho = {float(rho):g} kg/m3: "
               f"{v:.6g} m/s TAS")


class MarginNotMet(ValueError):
    """No mount the tuning may keep meets the flutter margin: a property of
    the aircraft file (its mounts, V_D and the margin factor), reported as a
    refused input (the command line's exit status 2), not as a bug."""


@dataclass(frozen=True)
class _Key:
    aircraft: str
    fuel_fraction: float | None
    l_bar: float | None
    l_bar_engines: tuple
    V: float
    rho: float


class _Context:
    def __init__(self, key: _Key):
        self.key = key
        self.ac = prepare_aircraft(key.aircraft or None, key.fuel_fraction, key.l_bar,
                                   key.l_bar_engines)
        self.sm = build_structural_model(self.ac, "flight")
        self.model = build_model(self.ac, "flight", V=key.V, rho=key.rho, structural=self.sm)
        self.engines = self.ac.engine_names
        self.original = self.sm.inputs("original")
        self.ref = self.model.modes(self.original, f_max_hz=1.5 * TONE_F_MAX_HZ)
        low = [m for m in self.ref if m.f_hz <= TONE_F_MAX_HZ]
        # the engine tones of each engine at the original mount
        self.named = {e: {m.label for m in low if _TONE_RE.match(m.label) and m.engine == e}
                      for e in self.engines}
        self.ref_engine = set().union(*self.named.values()) if self.named else set()
        # every tone of each engine: named, or by participation
        self.members = {e: [m.label for m in low if m.label in self.named[e] or
                            engine_participation(m.energy, e) >= ENGINE_PARTICIPATION]
                        for e in self.engines}
        self.orig_abs_re = {m.label: -float(m.eigenvalue.real) for m in self.ref}
        # the models of the flutter-margin scan speeds (epw_mmae.flutter.first_unstable_speed)
        self.speed_models: dict = {}

    def unstable_speed(self, inputs, V_max: float, dV: float) -> float | None:
        """Lowest airspeed [m/s] up to ``V_max`` with a growing root at this
        mount, or None (:func:`epw_mmae.flutter.first_unstable_speed`)."""
        return first_unstable_speed(self.sm, inputs, V_max, dV, rho=self.key.rho,
                                    cache=self.speed_models)

    def margin_fails(self, inputs, V_max: float, dV: float) -> float | None:
        """A scan speed [m/s] up to ``V_max`` with a growing root at this
        mount, or None: None exactly when :meth:`unstable_speed` is None
        (:func:`epw_mmae.flutter.unstable_scan_speed`, the speeds from the
        top down, no bisection)."""
        return unstable_scan_speed(self.sm, inputs, V_max, dV, rho=self.key.rho,
                                   cache=self.speed_models)


_CONTEXTS: dict = {}


def _context(key: _Key) -> _Context:
    c = _CONTEXTS.get(key)
    if c is None:
        c = _CONTEXTS[key] = _Context(key)
    return c


# --------------------------------------------------------------------------
# the objective and the margin
# --------------------------------------------------------------------------

def _row(m, ctx=None) -> dict:
    r = {"label": m.label, "f_hz": float(m.f_hz), "zeta": float(m.zeta),
         "re_lambda": float(m.eigenvalue.real), "engine": m.engine}
    if ctx is not None:
        r["participation"] = {e: float(engine_participation(m.energy, e)) for e in ctx.engines}
    return r


def engine_tone_damping(model, inputs, reference, reference_engine_labels,
                        f_max_hz: float = TONE_F_MAX_HZ) -> dict:
    """The engine tones of a mount (all engines together) and their damping.

    Returns
    -------
    dict
        ``tones``: list of {label, f_hz, zeta, re_lambda, engine};
        ``min_re``: min |Re λ| [1/s] (NaN without engine tones);
        ``least``: label of that tone; ``min_zeta``: min ζ [1];
        ``by_family``: family (SDV, SB, SPR; "other" for engine tones by
        energy tracked under another name) -> min |Re λ|.
    """
    modes = model.modes(inputs, f_max_hz=1.5 * f_max_hz, reference=reference)
    return _damping_of(modes, lambda m: m.label in reference_engine_labels or
                       m.engine is not None, f_max_hz)


def _damping_of(modes, select, f_max_hz) -> dict:
    tones = [m for m in modes if m.f_hz <= f_max_hz and select(m)]
    if not tones:
        return {"tones": [], "min_re": float("nan"), "least": None, "min_zeta": float("nan"),
                "by_family": {}}
    j = min(range(len(tones)), key=lambda i: -tones[i].eigenvalue.real)
    fam: dict = {}
    for m in tones:
        mt = _TONE_RE.match(m.label)
        f = mt.group(1) if mt else "other"   # an engine tone by energy under another name
        fam[f] = min(fam.get(f, math.inf), -m.eigenvalue.real)
    return {"tones": [_row(m) for m in tones], "min_re": float(-tones[j].eigenvalue.real),
            "least": tones[j].label, "min_zeta": float(min(m.zeta for m in tones)),
            "by_family": fam}


def tone_damping(ctx: _Context, inputs) -> dict:
    """Damping of the engine tones at a mount.

    Returns
    -------
    dict
        ``all``: the least damped engine tone over all engines (as
        :func:`engine_tone_damping`); ``engines``: per engine its tuning
        objective, the geometric mean over its tones (named, or by
        participation, at the original mount, tracked) of |Re λ| / |Re λ|
        at the original mount (NaN if a tone is lost or undamped), and its
        least damped tone; ``labels``: label -> {f_hz, zeta, re_lambda,
        participation} of every tracked mode below 1.5 f_max.
    """
    roots = ctx.model.roots(inputs)
    modes = ctx.model.modes(inputs, f_max_hz=1.5 * TONE_F_MAX_HZ, reference=ctx.ref,
                            roots=roots)
    lam = roots[0]
    lam = lam[np.abs(lam) > NEUTRAL_ROOT_TOL]
    named_all = ctx.ref_engine
    out = {"all": _damping_of(modes, lambda m: m.label in named_all or m.engine is not None,
                              TONE_F_MAX_HZ),
           "engines": {}, "labels": {m.label: _row(m, ctx) for m in modes},
           # the largest Re λ of the roots (the gust-state roots, always
           # decaying, and the neutral rigid-body ones left out): > 0 unstable
           "growth": float(lam.real.max()) if lam.size else 0.0}
    by = {m.label: m for m in modes}
    for e in ctx.engines:
        tones = [by.get(lab) for lab in ctx.members[e]]
        if any(m is None or m.eigenvalue.real >= 0.0 for m in tones) or not tones:
            out["engines"][e] = {"objective": float("nan"), "min_re": float("nan"),
                                 "least": None, "min_zeta": float("nan"), "tones": []}
            continue
        logs = [math.log(-m.eigenvalue.real / ctx.orig_abs_re[m.label]) for m in tones]
        j = min(range(len(tones)), key=lambda i: -tones[i].eigenvalue.real)
        out["engines"][e] = {"objective": math.exp(sum(logs) / len(logs)),
                             "min_re": float(-tones[j].eigenvalue.real), "least": tones[j].label,
                             "min_zeta": float(min(m.zeta for m in tones)),
                             "tones": [_row(m) for m in tones]}
    return out


def _point(ctx: _Context, scheme: str, engine: str, b: float, d: float, base=()) -> tuple:
    """(objective of ``engine`` (geometric mean of its tones' damping
    gains), its min ζ, its least damped tone, least damped engine tone over
    all engines |Re λ| [1/s], growth rate [1/s]) with ``engine``
    released (b, d) and the engines of ``base`` on their (b, d)."""
    rel = dict(base)
    rel[engine] = (b, d)
    inp = scheme_inputs(ctx.ac, scheme, rel)
    r = tone_damping(ctx, inp)
    re_ = r["engines"][engine]
    return re_["objective"], re_["min_zeta"], re_["least"], r["all"]["min_re"], r["growth"]


def _keep_margin(ctx, key, scheme, opt, maps, B, Dd, V_req, dV, processes, checked,
                 nm_evals: int = 40, bisections: int = 8):
    """The tuned mount flutters below the margin: move the engines whose own
    tuned mount fails (with the others original) to the best mount that
    keeps it, one engine at a time with the engines fixed so far: the best
    passing points of its stable grid ranking (checked in parallel batches;
    failing those, the stiffest spring of the grid), a bisection in (log b,
    log d) from that point towards its tuned value (the optimum under the
    constraint lies on the margin's boundary), then Nelder-Mead from the
    best of them, feasible points only."""
    engines = ctx.engines
    alone = fmu_run.run_parallel(_margin_case, [(key, scheme, ((e, opt[e]),), V_req, dV)
                                                for e in engines], processes,
                                 desc=f"tune {scheme} flutter margin (engines alone)")
    bad = [e for e, s in zip(engines, alone) if s is not None] or list(engines)
    fixed = {o: opt[o] for o in engines if o not in bad}
    notes = {}
    batch = max(2, 2 * fmu_run.available_cpus())
    for e in bad:
        mk = maps[e]["masked"]
        order = [np.unravel_index(f, mk.shape) for f in np.argsort(-mk, axis=None)]
        order = [(ii, jj) for ii, jj in order if maps[e]["stable"][ii, jj]][:2 * batch]
        x_pass = None
        for k in range(0, len(order), batch):
            cand = [(float(B[ii]), float(Dd[jj])) for ii, jj in order[k:k + batch]]
            sp = fmu_run.run_parallel(
                _margin_case, [(key, scheme, tuple({**fixed, e: c}.items()), V_req, dV)
                               for c in cand], processes, desc=f"tune {scheme} margin ({e})")
            for c, s_ in zip(cand, sp):
                checked[e].append((c[0], c[1], s_ is None))
            ok = [c for c, s_ in zip(cand, sp) if s_ is None]
            if ok:
                x_pass = ok[0]        # the best ranked that passes
                break
        if x_pass is None:
            # none of the best ranked: the stiffest spring of the grid with the
            # tuned damper, or with any damper of the grid (close to the
            # original, stiff mount); last, the released bond's own original
            # spring and damper, which is the original mount itself (it may lie
            # outside the grid: the example's bonds are 5e8 against the grid's
            # 3e8)
            bond = ctx.ac.schemes[scheme].bond - 1
            mount = ctx.ac.engine(e).mount
            original = (float(mount.b_d[bond]), float(mount.d_d[bond]))
            for c in [(float(B[-1]), dd) for dd in [opt[e][1]] + [float(v) for v in Dd]] \
                    + [original]:
                s_ = _margin_case((key, scheme, tuple({**fixed, e: c}.items()), V_req, dV))
                checked[e].append((c[0], c[1], s_ is None))
                if s_ is None:
                    x_pass = c
                    break
        if x_pass is None:
            raise MarginNotMet(f"{scheme}: no mount of the {e} engine keeps the flutter margin, "
                               f"not even its original one (a growing root below {V_req:g} m/s "
                               f"with the engines fixed so far: "
                               f"{', '.join(fixed) or 'none'}); the aircraft's original "
                               "mounts do not meet it either, or the others' tuned mounts "
                               "take it away")
        lo, hi = np.log10(x_pass), np.log10(opt[e])      # lo passes, hi fails
        for _ in range(bisections):
            mid = 0.5 * (lo + hi)
            c = (float(10 ** mid[0]), float(10 ** mid[1]))
            s_ = _margin_case((key, scheme, tuple({**fixed, e: c}.items()), V_req, dV))
            checked[e].append((c[0], c[1], s_ is None))
            lo, hi = (mid, hi) if s_ is None else (lo, mid)
        x_b = (float(10 ** lo[0]), float(10 ** lo[1]))
        base = tuple(fixed.items())

        def value(c):
            p = _point(ctx, scheme, e, *c, base)
            return p[0] if p[4] < 0.0 and np.isfinite(p[0]) else -np.inf

        j_pass, j_b = value(x_pass), value(x_b)
        best = [x_b, j_b] if j_b >= j_pass else [x_pass, j_pass]
        # Nelder-Mead along the boundary: a point is scanned for the margin
        # only when it would improve on the best feasible one
        from scipy.optimize import minimize

        # the search box: the grid's, widened to the passing point (the
        # original mount may lie outside the grid)
        lb_ = np.minimum(np.log10([B[0], Dd[0]]), np.log10(x_pass))
        ub_ = np.maximum(np.log10([B[-1], Dd[-1]]), np.log10(x_pass))

        def neg(x):
            c = tuple(float(v) for v in 10 ** np.clip(x, lb_, ub_))
            j = value(c)
            if not np.isfinite(j):
                return 1e3
            if j > best[1]:
                s_ = _margin_case((key, scheme, tuple({**fixed, e: c}.items()), V_req, dV))
                checked[e].append((c[0], c[1], s_ is None))
                if s_ is not None:
                    return 1e3
                best[0], best[1] = c, j
            return -j

        x0 = np.log10(best[0])
        minimize(neg, x0, method="Nelder-Mead",
                 options={"maxfev": nm_evals, "xatol": 0.01, "fatol": 1e-4,
                          "initial_simplex": np.array([x0, x0 + [-0.1, 0.0], x0 + [0.0, 0.1]])})
        fixed[e] = best[0]
        notes[e] = {"tuned_unconstrained": {"b": opt[e][0], "d": opt[e][1]},
                    "best_grid_point_passing": {"b": x_pass[0], "d": x_pass[1],
                                                "objective": j_pass},
                    "note": "objectives with the engines fixed so far (others original)",
                    "on_the_margin_line": {"b": x_b[0], "d": x_b[1], "objective": j_b},
                    "kept": {"b": best[0][0], "d": best[0][1], "objective": best[1]}}
    s_ = _margin_case((key, scheme, tuple(fixed.items()), V_req, dV))
    if s_ is not None:
        s_ = ctx.unstable_speed(scheme_inputs(ctx.ac, scheme, tuple(fixed.items())), V_req, dV)
        raise MarginNotMet(f"{scheme}: the engines' mounts that keep the flutter margin alone "
                           f"flutter together at {s_:.1f} m/s")
    return fixed, notes


def _grid_row(case) -> list:
    key, scheme, engine, b, ds = case
    ctx = _context(key)
    return [_point(ctx, scheme, engine, b, d) for d in ds]


def _margin_case(case):
    """None when the margin holds at the mount of ``case``, else a speed
    [m/s] with a growing root (:meth:`_Context.margin_fails`: not the
    lowest; the callers only ask whether it holds)."""
    key, scheme, released, V_max, dV = case
    ctx = _context(key)
    return ctx.margin_fails(scheme_inputs(ctx.ac, scheme, released), V_max, dV)


def _box_case(case):
    key, scheme, released = case
    ctx = _context(key)
    inp = scheme_inputs(ctx.ac, scheme, released)
    r = tone_damping(ctx, inp)
    return {"growth": r["growth"], "min_re": r["all"]["min_re"],
            "engines": {e: v["objective"] for e, v in r["engines"].items()},
            "labels": {k: v["re_lambda"] for k, v in r["labels"].items()}}


# --------------------------------------------------------------------------
# the study
# --------------------------------------------------------------------------

def _fmu_check(ctx: _Context, mount, fmu) -> dict:
    params = case_parameters(ctx.ac, ctx.key.aircraft, ctx.key.V, ctx.key.rho, False)
    fm = fmu_run.read_modes(parameters=params, mount=mount, fmu=fmu)
    mm = ctx.model.modes(mount, f_max_hz=None)[:fmu_run.N_MODES_FMU]
    n = min(len(fm), len(mm))
    rows = [{"label": m.label, "f_model_hz": float(m.f_hz), "f_fmu_hz": f,
             "zeta_model": float(m.zeta), "zeta_fmu": z}
            for m, (f, z) in zip(mm[:n], fm[:n])]
    df = max((abs(r["f_fmu_hz"] - r["f_model_hz"]) / r["f_model_hz"] for r in rows), default=0.0)
    dz = max((abs(r["zeta_fmu"] - r["zeta_model"]) for r in rows), default=0.0)
    return {"n_compared": n, "n_fmu": len(fm), "n_model": len(mm),
            "max_rel_diff_f": float(df), "max_abs_diff_zeta": float(dz),
            "match": bool(n == len(mm) and df < 1e-6 and dz < 1e-6), "modes": rows}


def _plot_map(path, scheme, bond, B, Dd, maps, opt, default_pt, checked):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    engines = list(maps)
    fig, axes = plt.subplots(1, len(engines), figsize=(7.0 * len(engines), 5.8), squeeze=False)
    X, Y = np.meshgrid(np.log10(Dd), np.log10(B))
    for ax, e in zip(axes[0], engines):
        mp = maps[e]
        Z = np.where(mp["stable"], mp["obj"], np.nan)
        levels = np.linspace(np.nanmin(Z), np.nanmax(Z), 21) if np.isfinite(Z).any() else 10
        cs = ax.contourf(X, Y, Z, levels=levels, cmap="viridis")
        cb = fig.colorbar(cs, ax=ax)
        cb.set_label(f"{e} engine: geometric mean of its tones' damping gains [1]")
        gl = ax.contour(X, Y, Z, levels=[1.0, 1.5, 2.0, 3.0, 5.0, 10.0, 20.0, 40.0],
                        colors="w", linewidths=0.6)
        ax.clabel(gl, fmt=lambda v: f"×{v:g}", fontsize=7)
        if (~mp["stable"]).any():
            ax.contourf(X, Y, (~mp["stable"]).astype(float), levels=[0.5, 1.5], colors="none",
                        hatches=["//"])
        for (b, d, ok) in checked.get(e, []):
            ax.plot(np.log10(d), np.log10(b), "o", ms=4, mfc="none", mec="w" if ok else "r")
        ax.plot(np.log10(default_pt[1]), np.log10(default_pt[0]), "x", color="w", ms=9,
                label="aircraft file default")
        b, d = opt[e]["b"], opt[e]["d"]
        ax.plot(np.log10(d), np.log10(b), "*", color="r", ms=14,
                label=f"tuned: b = {b:.3g}, d = {d:.3g}")
        ax.set_xlabel(f"log10 d_d{bond} [N m s/rad]")
        ax.set_ylabel(f"log10 b_d{bond} [N m/rad]")
        ax.set_title(f"{scheme}, {e} engine released alone (others original): geometric mean "
                     f"of the damping gains of its tones\n{', '.join(opt[e]['tones_of_engine'])} "
                     "(hatched: unstable; circles: flutter-margin checks, red: fails)\n"
                     f"tuned with the others tuned: ×{opt[e]['objective_gain']:.3g}, least-damped "
                     f"of its tones {opt[e]['least']}", fontsize=8)
        ax.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _maps(key: _Key, scheme: str, engines, B, Dd, processes) -> dict:
    """Pass 1: each engine's objective on the grid B × Dd, the other engines
    on the original mount (grid rows in parallel)."""
    n = len(B)
    cases = [(key, scheme, e, float(b), [float(d) for d in Dd]) for e in engines for b in B]
    rows = fmu_run.run_parallel(_grid_row, cases, processes, desc=f"tune {scheme} maps")
    maps = {}
    for k, e in enumerate(engines):
        rr = rows[k * n:(k + 1) * n]
        obj = np.array([[p[0] for p in r] for r in rr])
        growth = np.array([[p[4] for p in r] for r in rr])
        stable = (growth < 0.0) & np.isfinite(obj)
        if not stable.any():
            raise RuntimeError(f"{scheme}: no grid point is stable at V = {key.V} m/s "
                               f"({e} engine released)")
        masked = np.where(stable, obj, -np.inf)
        i, j = np.unravel_index(np.argmax(masked), masked.shape)
        maps[e] = {"obj": obj, "zeta": np.array([[p[1] for p in r] for r in rr]),
                   "least": [[p[2] for p in r] for r in rr],
                   "all": np.array([[p[3] for p in r] for r in rr]), "growth": growth,
                   "stable": stable, "masked": masked, "best": (int(i), int(j))}
    return maps


def _refine(ctx: _Context, scheme: str, maps, B, Dd, b_range, d_range, quick: bool):
    """Nelder–Mead on (log b, log d) of each engine from its best stable grid
    point (released alone), then pass 2: each engine again with the others at
    their tuned mounts.  Returns (released alone {e: (b, d)}, tuned {e: (b, d)},
    evaluations {e: n}); ``maps[e]["alone_objective"]`` is set."""
    from scipy.optimize import minimize

    lb = np.log10([b_range[0], d_range[0]])
    ub = np.log10([b_range[1], d_range[1]])

    def refine(e, x0, base, f0, maxfev):
        def neg(x):
            x = np.clip(x, lb, ub)
            r = _point(ctx, scheme, e, 10 ** x[0], 10 ** x[1], base)
            return -r[0] if (r[4] < 0.0 and np.isfinite(r[0])) else 1e3

        res = minimize(neg, x0, method="Nelder-Mead", bounds=list(zip(lb, ub)),
                       options={"xatol": 0.02 if quick else 0.005, "fatol": 1e-5,
                                "maxfev": maxfev,
                                "initial_simplex": np.array([x0, x0 + [0.15, 0.0],
                                                             x0 + [0.0, 0.15]])})
        better = res.fun < -f0 and res.fun < 1e3           # 1e3: no valid point found
        x = np.clip(res.x, lb, ub) if better else np.asarray(x0, float)
        return (float(10 ** x[0]), float(10 ** x[1])), int(res.nfev), \
            (-res.fun if better else f0)

    alone, nfev = {}, {}
    for e in ctx.engines:
        i, j = maps[e]["best"]
        x0 = np.log10([B[i], Dd[j]])
        alone[e], nfev[e], val = refine(e, x0, (), maps[e]["masked"][i, j],
                                        40 if quick else 120)
        maps[e]["alone_objective"] = val
    opt = dict(alone)
    for e in ctx.engines:
        base = tuple((o, bd) for o, bd in opt.items() if o != e)
        cur = _point(ctx, scheme, e, *opt[e], base)
        f0 = cur[0] if cur[4] < 0.0 and np.isfinite(cur[0]) else -np.inf
        opt[e], k2, _ = refine(e, np.log10(opt[e]), base, f0, 20 if quick else 60)
        nfev[e] += k2
    return alone, opt, nfev


def _margin(ctx: _Context, key: _Key, scheme: str, opt, maps, B, Dd, V_req: float, dV: float,
            processes, neighbours: bool, quick: bool):
    """The flutter margin of the tuned mount of all engines (and, with
    ``neighbours``, of each engine's grid neighbours, the map's circles);
    if the tuned mount fails, :func:`_keep_margin`.  Returns (opt, checked
    {e: [(b, d, ok)]}, margin_limited, margin_fix)."""
    engines = ctx.engines
    n = len(B)
    pts = [("tuned", None, tuple(opt.items()))]
    for e in (engines if neighbours else ()):
        i, j = maps[e]["best"]
        others = tuple((o, bd) for o, bd in opt.items() if o != e)
        for ii in range(max(i - 1, 0), min(i + 2, n)):
            for jj in range(max(j - 1, 0), min(j + 2, n)):
                if maps[e]["stable"][ii, jj]:
                    pts.append((e, (float(B[ii]), float(Dd[jj])),
                                others + ((e, (float(B[ii]), float(Dd[jj]))),)))
    speeds = fmu_run.run_parallel(_margin_case, [(key, scheme, rel, V_req, dV)
                                                 for _, _, rel in pts], processes,
                                  desc=f"tune {scheme} flutter margin")
    checked = {e: [] for e in engines}
    for (e, bd, _), s in zip(pts[1:], speeds[1:]):
        checked[e].append((bd[0], bd[1], s is None))
    if speeds[0] is None:
        return opt, checked, False, {}
    opt, fix = _keep_margin(ctx, key, scheme, opt, maps, B, Dd, V_req, dV, processes, checked,
                            8 if quick else 40, 4 if quick else 8)
    return opt, checked, True, fix


def _tone_table(ctx: _Context, orig: dict, best: dict) -> list[dict]:
    """Every tone of each engine, original and tuned, with its gain."""
    table = []
    for e in ctx.engines:
        for lab in ctx.members[e]:
            o = orig["labels"][lab]
            t = best["labels"].get(lab)
            table.append({
                "engine": e, "label": lab, "key": f"{lab} ({e})",
                "named_engine_tone": lab in ctx.named[e],
                "participation_original": o["participation"][e],
                "participation_vertical_original": float(engine_participation(
                    next(m.energy for m in ctx.ref if m.label == lab), e, "vertical")),
                "f_hz_original": o["f_hz"], "zeta_original": o["zeta"],
                "abs_re_original": -o["re_lambda"],
                "f_hz_tuned": t["f_hz"] if t else None, "zeta_tuned": t["zeta"] if t else None,
                "abs_re_tuned": -t["re_lambda"] if t else None,
                "participation_tuned": t["participation"][e] if t else None,
                "gain": (t["re_lambda"] / o["re_lambda"]) if t else None})
    return table


def _robustness(key: _Key, scheme: str, engines, opt, orig: dict, table, processes) -> dict:
    """The ±ROBUST_BOX box of b, d of every engine around the tuned mount
    (3^(2 n_engines) mounts in parallel): the worst damping gain, where, the
    worst gain of each engine's objective and of each tone (written into
    ``table`` too)."""
    facs = (1.0 - ROBUST_BOX, 1.0, 1.0 + ROBUST_BOX)
    combos = list(itertools.product(facs, repeat=2 * len(engines)))
    rel = [tuple((e, (opt[e][0] * c[2 * k], opt[e][1] * c[2 * k + 1]))
                 for k, e in enumerate(engines)) for c in combos]
    box = fmu_run.run_parallel(_box_case, [(key, scheme, r) for r in rel], processes,
                               desc=f"tune {scheme} robustness box")
    gains_box = [b_["min_re"] / orig["all"]["min_re"] if b_["growth"] < 0.0 else 0.0
                 for b_ in box]
    k_worst = int(np.argmin(gains_box))
    per_tone_worst, lost = {}, {}
    for r in table:
        o = -orig["labels"][r["label"]]["re_lambda"]
        # a tone missing at a mount has left the oscillatory roots
        # (overdamped: a real pair) or the tracking; it is counted,
        # not taken as a loss of damping
        vals = [(-b_["labels"][r["label"]] / o) if b_["growth"] < 0.0 else 0.0
                for b_ in box if r["label"] in b_["labels"]]
        lost[r["key"]] = len(box) - len(vals)
        per_tone_worst[r["key"]] = float(min(vals)) if vals else None
        r["gain_worst_in_box"] = per_tone_worst[r["key"]]
        r["n_lost_in_box"] = lost[r["key"]]
    return {"box": f"b and d of every engine x (1 - {ROBUST_BOX:g}, 1, 1 + {ROBUST_BOX:g})"
                   f", {len(combos)} mounts; unstable ones count as gain 0; a tone "
                   "missing at a mount (overdamped, or lost by the tracking) is left out "
                   "of its worst gain and counted",
            "n_mounts": len(combos), "n_unstable": int(sum(b_["growth"] >= 0.0 for b_ in box)),
            "damping_gain_worst": float(gains_box[k_worst]),
            "worst_at": {e: {"b_factor": combos[k_worst][2 * k],
                             "d_factor": combos[k_worst][2 * k + 1]}
                         for k, e in enumerate(engines)},
            "engine_objective_worst": {
                e: float(min((b_["engines"][e] if b_["growth"] < 0.0 else 0.0
                              for b_ in box if math.isfinite(b_["engines"][e])),
                             default=float("nan"))) for e in engines},
            "tone_gain_worst": per_tone_worst,
            "tone_lost_in_box": lost}


def _statistics(ctx: _Context, tuned, orig: dict, best: dict, table) -> dict:
    """The gains of the tuned mount: per tone (``tone_damping_gains``, the
    best tone), by family and by label of the least-damped set, and with
    the rotors stopped (H_p = 0; fig1 is meant to work as a gyroscopic
    damper, fig2 as an inertial one; ``gain_without_rotors`` written into
    ``table``); the tones that appear only at the tuned mount."""
    new_tones = [r for lab, r in best["labels"].items()
                 if lab not in orig["labels"] and r["f_hz"] <= TONE_F_MAX_HZ and
                 (r["engine"] is not None or
                  max(r["participation"].values()) >= ENGINE_PARTICIPATION)]
    tone_gains = {r["key"]: r["gain"] for r in table}
    finite = [g for g in tone_gains.values() if g is not None and math.isfinite(g)]
    best_tone = max(finite) if finite else None
    no_rotor = tone_damping(ctx, {k: dataclasses.replace(v, H_p=0.0) for k, v in tuned.items()})
    for r in table:
        t = no_rotor["labels"].get(r["label"])
        r["gain_without_rotors"] = (t["re_lambda"] / orig["labels"][r["label"]]["re_lambda"]
                                    if t else None)
    best_by = {t["label"]: t for t in best["all"]["tones"]}
    return {
        "new_tones": new_tones, "tone_gains": tone_gains, "best_tone": best_tone,
        "best_tone_key": next((k for k, g in tone_gains.items() if g == best_tone), None),
        "no_rotor": no_rotor,
        "gain_no_rotor": no_rotor["all"]["min_re"] / orig["all"]["min_re"],
        "fam_gain": {f: best["all"]["by_family"][f] / orig["all"]["by_family"][f]
                     for f in orig["all"]["by_family"] if f in best["all"]["by_family"]},
        "tone_gain": {t["label"]: best_by[t["label"]]["re_lambda"] / t["re_lambda"]
                      for t in orig["all"]["tones"] if t["label"] in best_by}}


def _per_engine(ctx: _Context, opt, alone, maps, B, Dd, best, no_rotor, nfev) -> dict:
    per_engine = {}
    for e in ctx.engines:
        be = best["engines"][e]
        per_engine[e] = {"b": opt[e][0], "d": opt[e][1],
                         "b_alone": alone[e][0], "d_alone": alone[e][1],
                         "objective_alone": maps[e]["alone_objective"],
                         "objective_gain": be["objective"],
                         "objective_without_rotors": no_rotor["engines"][e]["objective"],
                         "tones_of_engine": list(ctx.members[e]),
                         "min_re": be["min_re"], "min_zeta": be["min_zeta"],
                         "least": be["least"], "tones": be["tones"],
                         "grid_best": {"b": float(B[maps[e]["best"][0]]),
                                       "d": float(Dd[maps[e]["best"][1]]),
                                       "objective": float(maps[e]["masked"][maps[e]["best"]])},
                         "n_stable": int(maps[e]["stable"].sum()),
                         "refine_evaluations": nfev[e]}
    return per_engine


def _write_files(out: Path, scheme: str, bond: int, tuned, meta: dict, B, Dd, maps,
                 save: bool, plot: bool, per_engine, default_pt, checked) -> dict:
    """The tuned mount file, the maps' CSV and PNG; {what: path}."""
    files = {}
    if save:
        files["mount"] = str(fmu_run.save_mount(tuned_mount_file(out, scheme), tuned, meta))
        # the same values as an SSP 1.0 parameter set, for system simulators
        files["mount_ssv"] = str(save_mount_ssv(tuned_mount_file(out, scheme).with_suffix(".ssv"),
                                                tuned, meta, name=f"tuned_{scheme}"))
        b_unit, d_unit = fmu_run.mount_units(bond)
        rows = [(e, float(B[ii]), float(Dd[jj]), float(mp["obj"][ii, jj]),
                 float(mp["zeta"][ii, jj]), mp["least"][ii][jj], float(mp["all"][ii, jj]),
                 float(mp["growth"][ii, jj]), int(mp["stable"][ii, jj]))
                for e, mp in maps.items() for ii in range(len(B)) for jj in range(len(Dd))]
        files["map_csv"] = str(write_csv(
            out / f"tune_{scheme}_map.csv",
            ["engine", f"b_d{bond} [{b_unit}]", f"d_d{bond} [{d_unit}]", "objective [1]",
             "min_zeta [1]", "least_damped_tone", "min_re_all_engines [1/s]",
             "max_growth_rate [1/s]", "stable"], rows))
    if plot:
        png = out / f"tune_{scheme}_map.png"
        _plot_map(png, scheme, bond, B, Dd, maps, per_engine, default_pt, checked)
        files["map_png"] = str(png)
    return files


def tune(scheme: str = "fig1", *, quick: bool = False, out="results/tune", aircraft=None,
         l_bar: float | None = None, l_bar_engines=("outer",), fuel_fraction: float | None = 0.0,
         V: float = 100.0, rho: float = 1.225, V_D: float | None = None, margin: float = 1.15,
         n_grid: int | None = None, b_range=(1e5, 3e8), d_range=(1e3, 1e7),
         verify_fmu: bool = True, fmu=None, processes: int | None = None,
         plot: bool = True, save: bool = True, robust: bool = True) -> dict:
    """Tune the released bond of ``scheme``, engine by engine (see the module
    notes).

    Parameters
    ----------
    scheme : {"fig1", "fig2", "fig2t"}
    quick : bool
        7 × 7 grids, short refinement and a coarse margin scan.
    out : path or None
        Folder of the maps (PNG, CSV), the tuned mount (JSON) and the
        results; None writes nothing (the result dict still has the optimum
        and the mount; e.g. one tuning per l̄ point of a sweep).
    aircraft : path, optional
        Aircraft file (default: the built-in example).
    l_bar, l_bar_engines : see :func:`harness.toolkit.prepare_aircraft`.
    fuel_fraction : float or None
        0 = no fuel (the paper's case); None keeps the file's value.
    V, rho : float
        Airspeed [m/s] and density [kg/m^3] of the tuning case.
    V_D : float, optional
        Design dive speed [m/s TAS]; default: the aircraft file's ``[speeds]``
        V_D at the ISA altitude of ``rho`` (:func:`epw_mmae.speeds.dive_speed_tas`),
        or :data:`DEFAULT_V_D` for a file without that table (the result's
        ``flutter.V_D_source`` says which).
    margin : float
        No growing root allowed below margin · V_D [1] (1.15: CS 25.629(b)(1)).
    n_grid : int, optional
        Grid points per axis (default 21, quick 7).
    b_range, d_range : pair of float
        Grid ranges of the added spring [N m/rad] and damper [N m s/rad].
    verify_fmu : bool
        Check the FMU's modes at the tuned mount against the model's.
    fmu : path, optional
        FMU file (default: :func:`harness.fmu_run.fmu_path`).
    processes : int, optional
        Worker processes of the maps, margin and robustness checks (default:
        the cores; 1 runs inline, e.g. inside another pool's worker).
    plot, save : bool
        Write the PNG maps; write the mount file, CSV maps and JSON results.
    robust : bool
        Evaluate the ±10 % robustness box (3^(2 n_engines) mounts).

    Returns
    -------
    dict (JSON-serialisable)
        ``optimum`` {engines: {e: {b, d, min_re, ...}}, min_re, least, ...},
        ``damping_gain`` (least damped engine tone over all engines, tuned /
        original), ``tone_table``, ``tone_damping_gains``,
        ``damping_gain_best_tone``, ``damping_gain_robust``, ``original``,
        ``flutter``, ``fmu_check``, ``mount_start_values``, ``mounts``,
        ``files``, ``timing_s``.
    """
    t_start = time.perf_counter()
    timing = {}
    if out is None:
        save = plot = False
    else:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
    key = _Key(aircraft_key(aircraft), fuel_fraction, None if l_bar is None else float(l_bar),
               tuple(l_bar_engines), float(V), float(rho))
    with fmu_run.single_blas_thread():
        ctx = _context(key)
        ac = ctx.ac
        if scheme not in ac.schemes:
            raise ValueError(f"scheme: {scheme!r} (allowed: {', '.join(sorted(ac.schemes))})")
        engines = ctx.engines
        bond = ac.schemes[scheme].bond
        orig = tone_damping(ctx, ctx.original)
        if not orig["all"]["tones"]:
            raise ValueError(f"the original mount has no engine tone below {TONE_F_MAX_HZ} Hz")
        no_tone = [e for e in engines if not ctx.members[e]]
        if no_tone:
            raise ValueError(f"engines {no_tone} have no tone below {TONE_F_MAX_HZ} Hz at the "
                             "original mount")
        default_pt = (ac.schemes[scheme].b, ac.schemes[scheme].d)
        default = tone_damping(ctx, ctx.sm.inputs(scheme))
        V_D, V_D_source = design_dive_speed(ac, rho, V_D)
        timing["model"] = time.perf_counter() - t_start

        # ---- run: maps, refinement, flutter margin
        n = int(n_grid or (7 if quick else 21))
        B = np.geomspace(*b_range, n)
        Dd = np.geomspace(*d_range, n)
        t0 = time.perf_counter()
        maps = _maps(key, scheme, engines, B, Dd, processes)
        timing["map"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        alone, opt, nfev = _refine(ctx, scheme, maps, B, Dd, b_range, d_range, quick)
        timing["refine"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        V_req = margin * V_D
        dV = 25.0 if quick else 12.5
        opt, checked, margin_limited, margin_fix = _margin(
            ctx, key, scheme, opt, maps, B, Dd, V_req, dV, processes,
            neighbours=plot and not quick, quick=quick)
        timing["margin"] = time.perf_counter() - t0

        # ---- statistics of the tuned mount
        tuned = scheme_inputs(ac, scheme, opt)
        best = tone_damping(ctx, tuned)
        speed_opt = ctx.unstable_speed(tuned, V_req, dV)
        gain = best["all"]["min_re"] / orig["all"]["min_re"]
        table = _tone_table(ctx, orig, best)
        rob = None
        if robust:
            t0 = time.perf_counter()
            rob = _robustness(key, scheme, engines, opt, orig, table, processes)
            timing["robust"] = time.perf_counter() - t0
        st = _statistics(ctx, tuned, orig, best, table)
        per_engine = _per_engine(ctx, opt, alone, maps, B, Dd, best, st["no_rotor"], nfev)

        # ---- files
        meta = {"scheme": scheme, "bond": bond,
                "engines": {e: {"b": opt[e][0], "d": opt[e][1]} for e in engines},
                "b_unit": "N.m/rad", "d_unit": "N.m.s/rad",
                "study": "harness.studies.tune", "quick": quick, "V": V, "rho": rho,
                "case": "flight",
                "fuel_fraction": fuel_fraction, "aircraft": key.aircraft,
                "l_bar": l_bar, "l_bar_engines": list(l_bar_engines),
                "fmu_parameters": fmu_run.fmu_parameters(ac, key.aircraft or None),
                "objective": "each engine's bond tuned for the geometric mean of its tones' "
                             "damping gains",
                "engine_tone_damping_min_re": best["all"]["min_re"], "damping_gain": gain}
        files = _write_files(out, scheme, bond, tuned, meta, B, Dd, maps, save, plot,
                             per_engine, default_pt, checked) if out is not None else {}

        # ---- the optimum through the FMU
        fmu_check = None
        if verify_fmu:
            t0 = time.perf_counter()
            fmu_check = {"tuned": _fmu_check(ctx, tuned, fmu),
                         "original": _fmu_check(ctx, ctx.original, fmu)}
            fmu_check["match"] = fmu_check["tuned"]["match"] and fmu_check["original"]["match"]
            timing["fmu_check"] = time.perf_counter() - t0

    timing["total"] = time.perf_counter() - t_start
    result = {
        "study": "tune", "scheme": scheme, "bond": bond, "V": V, "rho": rho,
        "fuel_fraction": fuel_fraction, "aircraft": key.aircraft or "built-in example",
        "l_bar": l_bar, "l_bar_engines": list(l_bar_engines),
        **_definitions(margin),
        "original": _original_record(orig, engines),
        "aircraft_default": {"b": default_pt[0], "d": default_pt[1],
                             "min_re": default["all"]["min_re"], "least": default["all"]["least"],
                             "damping_gain": default["all"]["min_re"] / orig["all"]["min_re"]},
        "grid": {"n": n, "b": B.tolist(), "d": Dd.tolist()},
        "optimum": {"engines": per_engine, "min_re": best["all"]["min_re"],
                    "min_zeta": best["all"]["min_zeta"], "least": best["all"]["least"],
                    "tones": best["all"]["tones"]},
        "damping_gain": gain,
        "zeta_gain": best["all"]["min_zeta"] / orig["all"]["min_zeta"],
        "damping_gain_by_family": st["fam_gain"],
        "damping_gain_by_tone": st["tone_gain"],
        "tone_table": table,
        "new_tones_tuned": st["new_tones"],
        "tone_damping_gains": st["tone_gains"],
        "damping_gain_best_tone": st["best_tone"],
        "best_tone": st["best_tone_key"],
        "damping_gain_robust": rob["damping_gain_worst"] if rob else None,
        "robust": rob,
        "damping_gain_without_rotors": st["gain_no_rotor"],
        "least_damped_without_rotors": st["no_rotor"]["all"]["least"],
        "flutter": {"V_D": V_D, "V_D_source": V_D_source, "margin": margin, "V_required": V_req, "scan_step": dV,
                    "first_unstable_speed_optimum": speed_opt,
                    "optimum_ok": speed_opt is None, "margin_limited": margin_limited,
                    "margin_fix": margin_fix, "checked": _checked_record(checked)},
        "fmu_check": fmu_check,
        "mount_start_values": fmu_run.mount_start_values(tuned),
        "mounts": {scheme: _mount_record(scheme, bond, opt, files.get("mount"), quick)},
        "fmu_parameters": fmu_run.fmu_parameters(ac, key.aircraft or None),
        "files": files,
        "timing_s": timing,
    }
    if save and out is not None:
        files["results"] = str(write_json(out / f"tune_{scheme}.json", result))
    return result


def _definitions(margin: float) -> dict:
    """What a tune result's tones, objective and gains are."""
    return {
        "engine_tones": (f"tones of an engine: the aeroelastic modes below {TONE_F_MAX_HZ:g} Hz "
                         "at the original mount named SDV*/SB*/SPR* with that engine's pylon "
                         "and bonds dominant, or with at least "
                         f"{100 * ENGINE_PARTICIPATION:.0f} % of their strain energy in that "
                         "engine's pylon and bonds (engine participation), tracked by MAC"),
        "objective": ("each engine's released bond tuned separately (pass 1: others original; "
                      "pass 2: others tuned) for the damping of its tones: the geometric mean "
                      "over its tones of |Re lambda| tuned / original, stable at V and no "
                      f"growing root below {margin:g} V_D"),
        "gain_definition": ("damping_gain = min |Re lambda| of the engine tones of all engines, "
                            "tuned / original; per tone: |Re lambda| tuned / original of each "
                            "tone of each engine (named, or >= "
                            f"{100 * ENGINE_PARTICIPATION:.0f} % of the strain energy in the "
                            "engine's pylon and bonds); robust: worst damping_gain over the "
                            f"box b, d x (1 +- {ROBUST_BOX:g}) of every engine")}


def _original_record(orig: dict, engines) -> dict:
    """The original mount's engine tones: least damped |Re λ| [1/s], ζ [1]."""
    return {"min_re": orig["all"]["min_re"], "min_zeta": orig["all"]["min_zeta"],
            "least": orig["all"]["least"], "tones": orig["all"]["tones"],
            "engines": {e: {"min_re": orig["engines"][e]["min_re"],
                            "least": orig["engines"][e]["least"],
                            "tones": orig["engines"][e]["tones"]} for e in engines}}


def _checked_record(checked) -> dict:
    """The flutter-margin checks of each engine: b [N m/rad], d [N m s/rad], ok."""
    return {e: [{"b": b, "d": d, "ok": ok} for b, d, ok in v] for e, v in checked.items()}


def _mount_record(scheme: str, bond: int, opt, path, quick: bool) -> dict:
    """``mounts`` of a tune result, in the form of
    :meth:`harness.mounts.Mount.as_dict`: the mount this run tuned."""
    b_unit, d_unit = fmu_run.mount_units(bond)
    d = {"scheme": scheme, "kind": "tuned",
         "source": f"tuned by this run{f', written to {path}' if path else ''}",
         "file": path, "bond": bond, "b_unit": b_unit, "d_unit": d_unit,
         "engines": {e: {"b": bd[0], "d": bd[1]} for e, bd in opt.items()}}
    if quick:
        d["quick_tuning"] = True
    return d


# --------------------------------------------------------------------------
# command line
# --------------------------------------------------------------------------

def summary(r: dict) -> dict:
    """The JSON summary of a :func:`tune` result (what the command prints)."""
    s = {"study": "tune", "scheme": r["scheme"],
         "engines": {e: {"b": v["b"], "d": v["d"], "objective_gain": v["objective_gain"],
                         "least_damped": v["least"]}
                     for e, v in r["optimum"]["engines"].items()},
         "b_unit": r["mounts"][r["scheme"]]["b_unit"],
         "d_unit": r["mounts"][r["scheme"]]["d_unit"],
         "original_min_re_per_s": r["original"]["min_re"],
         "tuned_min_re_per_s": r["optimum"]["min_re"],
         "least_damped_tuned": r["optimum"]["least"], "damping_gain": r["damping_gain"],
         "damping_gain_robust": r["damping_gain_robust"],
         "damping_gain_best_tone": r["damping_gain_best_tone"], "best_tone": r["best_tone"],
         "tone_damping_gains": r["tone_damping_gains"],
         "damping_gain_without_rotors": r["damping_gain_without_rotors"],
         "zeta_gain": r["zeta_gain"], "flutter_margin_ok": r["flutter"]["optimum_ok"],
         "mount_file": r["files"].get("mount"), "mounts": r["mounts"], "files": r["files"],
         "seconds": round(r["timing_s"]["total"], 2)}
    if r["fmu_check"] is not None:
        s["fmu_modes_match"] = r["fmu_check"]["match"]
        s["fmu_max_rel_diff_f"] = r["fmu_check"]["tuned"]["max_rel_diff_f"]
    return s


def _cmd(args) -> int:
    schemes = {"both": ("fig1", "fig2"), "all": RELEASED_SCHEMES}.get(args.scheme, (args.scheme,))
    out = {}
    for s in schemes:
        r = tune(s, quick=args.quick, out=args.out, aircraft=args.aircraft or None,
                 l_bar=args.l_bar, V_D=args.V_D, verify_fmu=not args.no_fmu,
                 processes=args.processes)
        out[s] = summary(r)
    return print_summary(out)


def register(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "tune", help="stage 1: tune the released bond of each engine (damping maps, optimum, "
                     "per-tone gains, mount file)")
    add_study_arguments(p, "results/tune", "coarse 7 x 7 maps, short refinement", mounts=False)
    p.add_argument("--scheme", choices=RELEASED_SCHEMES + ("both", "all"), default="both",
                   help="released scheme; both: fig1 and fig2 (the paper's); all: with fig2t")
    p.add_argument("--l-bar", type=float, default=None,
                   help="l_x1/l_x2 of the outer engine (l_x2 kept)")
    p.add_argument("--V-D", type=float, default=None,
                   help="design dive speed [m/s TAS]: no growing root below 1.15 V_D "
                        "(default: the aircraft file's [speeds] V_D at sea level, "
                        f"{DEFAULT_V_D:g} m/s without that table)")
    p.add_argument("--no-fmu", action="store_true", help="skip the check through the FMU")
    p.set_defaults(func=_cmd)
    return p
