"""Stability against airspeed: V-g and V-f data, flutter and divergence.

The aeroelastic state matrix is evaluated over a speed range; the
oscillatory structural roots are named (energy) at the first speed and
tracked from speed to speed by MAC (:func:`epw_mmae.coupled.track`).  The
flutter speed is where a tracked mode's damping ratio first crosses zero,
refined by bisection on that mode's Re λ; divergence is a real root
crossing zero.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import limits
from .engines import EngineInputs
from .statespace import NEUTRAL_ROOT_TOL, build_model
from .structural import StructuralModel

__all__ = ["FlutterResult", "first_unstable_speed", "flutter_sweep", "unstable_scan_speed"]


@dataclass(frozen=True)
class FlutterResult:
    """V-g and V-f data and the critical speeds.

    Attributes
    ----------
    V : ndarray (n_V,)
        Speeds [m/s].
    labels : tuple of str
        Tracked tones.
    f_hz, zeta : ndarray (n_V, n_labels)
        Frequency [Hz] and damping ratio [1] of each tone (NaN where it
        was not found).
    flutter_speed : float or None
        Lowest speed with a tone's damping at zero [m/s]; None if none
        below the last speed; the first speed of the sweep if a tone is
        undamped there already.
    flutter_frequency_hz : float or None
    flutter_mode : str or None
    divergence_speed : float or None
        Lowest speed with a real root crossing zero [m/s].
    rho : float
        Air density [kg/m^3].
    a_inf : float
        Speed of sound [m/s]: a sweep at constant altitude (ρ and a fixed,
        the Mach number V / a_inf growing with V: V and M consistent).
    """

    V: np.ndarray
    labels: tuple[str, ...]
    f_hz: np.ndarray
    zeta: np.ndarray
    flutter_speed: float | None
    flutter_frequency_hz: float | None
    flutter_mode: str | None
    divergence_speed: float | None
    rho: float
    a_inf: float = limits.A_INF_DEFAULT

    def as_dict(self) -> dict:
        return {
            "rho": self.rho,
            "a_inf": self.a_inf,
            "flutter_speed": self.flutter_speed,
            "flutter_frequency_hz": self.flutter_frequency_hz,
            "flutter_mode": self.flutter_mode,
            "divergence_speed": self.divergence_speed,
            "V": self.V.tolist(),
            "modes": {lab: {"f_hz": _nan_to_none(self.f_hz[:, j]),
                            "zeta": _nan_to_none(self.zeta[:, j])}
                      for j, lab in enumerate(self.labels)},
        }


def _nan_to_none(a):
    return [None if not np.isfinite(x) else float(x) for x in a]


def _real_root_max(model, inputs) -> float:
    """Largest real root [1/s] (−inf if none), the neutral rigid-body roots
    left out.

    A real root through zero is static divergence whatever its eigenvector:
    A x = 0 means q̇ = 0, the lag states at their steady values
    x_w = −A_w⁻¹ B_w q, and (K + K_a_steady) q = 0.  So no root is filtered
    by its structural share here (the wing's divergence root has a large
    lag-state part that grows with V)."""
    lam = np.linalg.eigvals(model.state_matrix(inputs))
    sel = (np.abs(lam.imag) < 1e-9 * np.maximum(1.0, np.abs(lam))) & \
        (np.abs(lam) > NEUTRAL_ROOT_TOL)
    return float(lam.real[sel].max()) if sel.any() else -np.inf


def flutter_sweep(structural: StructuralModel, inputs: dict[str, EngineInputs] | None = None,
                  V: np.ndarray | None = None, rho: float = 1.225, f_max_hz: float = 12.0,
                  refine: bool = True, a_inf: float = limits.A_INF_DEFAULT) -> FlutterResult:
    """Aeroelastic roots over a speed range.

    Parameters
    ----------
    structural : StructuralModel
        Flight case.
    inputs : dict, optional
        Mount parameters (default: original mount).
    V : array_like, optional
        Increasing speeds [m/s] (default 5 to 250 m/s in 5 m/s steps).
    rho : float
        Air density [kg/m^3].
    f_max_hz : float
        Tones above this at the first speed are not tracked [Hz].
    refine : bool
        Refine the critical speeds by bisection (to 0.1 m/s).
    a_inf : float
        Speed of sound [m/s] (constant altitude: M = V / a_inf at each speed).
    """
    inputs = structural.inputs() if inputs is None else inputs
    V = np.arange(5.0, 250.0 + 1e-9, 5.0) if V is None else np.asarray(V, float)
    models = {}

    def model_at(v):
        if v not in models:
            models[v] = build_model(structural.aircraft, "flight", V=float(v), rho=rho,
                                    structural=structural, a_inf=a_inf)
        return models[v]

    ref = None
    labels: list[str] = []
    F = np.full((len(V), 0), np.nan)
    Z = np.full((len(V), 0), np.nan)
    rows_f, rows_z, tracked = [], [], []
    for i, v in enumerate(V):
        modes = model_at(v).modes(inputs, f_max_hz=1.5 * f_max_hz, reference=ref)
        if ref is None:
            modes = [m for m in modes if m.f_hz <= f_max_hz]
            labels = [m.label for m in modes]
        ref = [m for m in modes if m.label in labels] or ref
        tracked.append(modes)
        by = {m.label: m for m in modes}
        rows_f.append([by[lab].f_hz if lab in by else np.nan for lab in labels])
        rows_z.append([by[lab].zeta if lab in by else np.nan for lab in labels])
    F = np.array(rows_f)
    Z = np.array(rows_z)

    # flutter: first sign change of a tone's damping; a tone already
    # undamped at the first speed is reported at that speed (unrefined)
    flutter_speed = flutter_f = flutter_mode = None
    bad0 = [j for j in range(len(labels)) if np.isfinite(Z[0, j]) and Z[0, j] <= 0.0]
    if bad0:
        j = min(bad0, key=lambda j: Z[0, j])
        flutter_speed, flutter_f, flutter_mode = float(V[0]), float(F[0, j]), labels[j]
    for i in range(1, len(V) if flutter_speed is None else 0):
        crossed = [j for j in range(len(labels))
                   if np.isfinite(Z[i - 1, j]) and np.isfinite(Z[i, j])
                   and Z[i - 1, j] > 0.0 >= Z[i, j]]
        if crossed:
            j = min(crossed, key=lambda j: Z[i, j])
            flutter_mode = labels[j]
            lo, hi = float(V[i - 1]), float(V[i])
            flutter_f = float(F[i, j])
            ref_lo = tracked[i - 1]
            while refine and hi - lo > 0.1:
                mid = 0.5 * (lo + hi)
                ms = model_at(mid).modes(inputs, f_max_hz=1.5 * f_max_hz, reference=ref_lo)
                m = next((mm for mm in ms if mm.label == flutter_mode), None)
                if m is None:
                    break
                if m.zeta > 0.0:
                    lo, ref_lo = mid, ms
                else:
                    hi, flutter_f = mid, m.f_hz
            flutter_speed = hi if not refine else 0.5 * (lo + hi)
            break

    # divergence: a real root through zero
    divergence = None
    g = [_real_root_max(model_at(v), inputs) for v in V]
    for i in range(1, len(V)):
        if g[i - 1] < 0.0 <= g[i]:
            lo, hi = float(V[i - 1]), float(V[i])
            while refine and hi - lo > 0.1:
                mid = 0.5 * (lo + hi)
                gm = _real_root_max(model_at(mid), inputs)
                lo, hi = (mid, hi) if gm < 0 else (lo, mid)
            divergence = 0.5 * (lo + hi)
            break
    return FlutterResult(V=V, labels=tuple(labels), f_hz=F, zeta=Z, flutter_speed=flutter_speed,
                         flutter_frequency_hz=flutter_f, flutter_mode=flutter_mode,
                         divergence_speed=divergence, rho=float(rho), a_inf=float(a_inf))


def _scan_speeds(V_max: float, dV: float) -> list[float]:
    """The scan speeds of :func:`first_unstable_speed`: dV, 2 dV, ... below
    V_max, and V_max."""
    return [float(x) for x in np.arange(dV, V_max, dV)] + [float(V_max)]


def _scan_model(structural, v: float, rho: float, cache: dict):
    m = cache.get(v)
    if m is None:
        m = cache[v] = build_model(structural.aircraft, "flight", V=v, rho=rho,
                                   structural=structural)
    return m


def unstable_scan_speed(structural: StructuralModel, inputs: dict[str, EngineInputs],
                        V_max: float, dV: float = 12.5, rho: float = 1.225,
                        cache: dict | None = None) -> float | None:
    """A scan speed of :func:`first_unstable_speed` [m/s] with a growing root,
    or None when there is none: None exactly when ``first_unstable_speed``
    gives None (the same speeds, the same test), found faster for a check
    that only asks whether the margin holds.

    The speeds are tried from ``V_max`` down (a margin that fails usually
    fails at the top), and the first unstable one is returned without the
    bisection, so it need not be the lowest.  ``cache`` as in
    :func:`first_unstable_speed` (the same keys: the two share it).
    """
    cache = {} if cache is None else cache
    for v in reversed(_scan_speeds(V_max, dV)):
        if _scan_model(structural, v, rho, cache).max_growth_rate(inputs) > 0.0:
            return v
    return None


def first_unstable_speed(structural: StructuralModel, inputs: dict[str, EngineInputs],
                         V_max: float, dV: float = 12.5, tol: float = 0.5, rho: float = 1.225,
                         cache: dict | None = None) -> float | None:
    """Lowest airspeed [m/s] up to ``V_max`` with a growing root (flutter or
    divergence: :meth:`AeroelasticModel.max_growth_rate` > 0, the neutral
    rigid-body roots left out), or None if stable throughout.

    The speeds dV, 2 dV, ... below V_max and V_max itself are scanned in
    turn; the first unstable one is bisected against the last stable one
    (0 m/s before the first) to ``tol`` [m/s], returning the unstable end.
    ``cache`` (speed [m/s] -> model) keeps the models of the scan speeds for
    the next call (e.g. over many mounts); the bisection's are not kept.
    """
    cache = {} if cache is None else cache
    lo = 0.0
    for v in _scan_speeds(V_max, dV):
        if _scan_model(structural, v, rho, cache).max_growth_rate(inputs) > 0.0:
            hi = v
            while hi - lo > tol:
                mid = 0.5 * (lo + hi)
                m = build_model(structural.aircraft, "flight", V=mid, rho=rho,
                                structural=structural)
                if m.max_growth_rate(inputs) > 0.0:
                    hi = mid
                else:
                    lo = mid
            return hi
        lo = v
    return None
