"""The tube: how a result signal is compared with its reference.

A result ``y`` passes against its reference ``y_ref`` (both sampled at the
same communication points ``t_i = i h``) when every sample lies inside the
band::

    w        = max(abs, rel * max_i |y_ref_i|)                 half-width [output unit]
    lower_i  = min(y_ref_j : |j - i| <= k) - w
    upper_i  = max(y_ref_j : |j - i| <= k) + w                 k = samples (time tolerance)

    pass  <=>  lower_i <= y_i <= upper_i  for every i          (a NaN is never inside)

``rel`` scales with the reference's peak, not with the local value, so a
signal crossing zero gets the same band there as at its peak; ``abs`` is the
floor that lets a reference that is zero throughout (or tiny) pass round-off.
The time tolerance widens the band by running minimum and maximum filters
of half-width ``k`` samples over the reference (the edges are held): a
result shifted by up to ``k`` samples passes wherever it stays between the
reference's extremes of that window.

Why ``k = 0`` by default: both FMUs compute the outputs at exactly
``t_i = i h`` (time is ``i h``, never accumulated), so there is no time jitter
to absorb, and a one-sample widening at h = 0.01 s accepts a change of about
``2 pi f h`` of the peak for a tone of f Hz (6 % at 1 Hz), four orders above
what the same model gives across builds (1e-10 of the peak): the outer engine
0.2 m lower, which puts 240 of the flight scenario's 301 samples outside the
tube, leaves 20-90 outside with k = 1 and 9-30 with k = 10.  Use ``k > 0`` for
references recorded by another tool on another time base.

This is the idea of fmi-cross-check's comparison (``fmpy.util.validate_signal``),
written out with the band set by tolerances instead of 10 % of the range,
without interpolation (the grids are the same), and without changing its
arguments (``validate_signal`` writes into the arrays it is given).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["DEFAULT_ABS", "DEFAULT_REL", "DEFAULT_SAMPLES", "SignalComparison", "Tolerance",
           "compare", "tube"]

#: relative tolerance: a fraction of the reference's peak |y_ref|.  The same
#: model across builds, threads and CPUs agrees to ~1e-10 of the peak, the
#: Python and the native FMU to ~3e-11: 1e-6 leaves four orders of margin
#: and still catches a change of the model: the outer engine 0.2 m lower
#: (``outer.l_x1`` 1.2 -> 1.4 m) moves the shipped suite's gust loads by 1-9 % of
#: their peak, the round-off-level changes of the basic forms (0.2.0) by <= 2.5e-7.
DEFAULT_REL = 1e-6
#: absolute floor of the half-width, in the output's own (SI) unit: far below
#: any physical value of the FMU's outputs (loads ~1e5 N.m, displacements
#: ~1e-3 m, rotations ~1e-4 rad), only there so that a reference that is
#: zero throughout accepts round-off
DEFAULT_ABS = 1e-12
#: time tolerance [samples] (module notes: why none by default)
DEFAULT_SAMPLES = 0


@dataclass(frozen=True)
class Tolerance:
    """The band of one output: ``rel`` (fraction of the reference's peak
    |y_ref|), ``abs`` (floor of the half-width, output unit), ``samples``
    (time tolerance, communication steps)."""

    rel: float = DEFAULT_REL
    abs: float = DEFAULT_ABS
    samples: int = DEFAULT_SAMPLES

    def __post_init__(self):
        problems = []
        for name in ("rel", "abs"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (
                    math.isfinite(v) and v >= 0.0):
                problems.append(f"{name}: {v!r} (allowed: a finite number >= 0)")
        if isinstance(self.samples, bool) or not isinstance(self.samples, int) or \
                not 0 <= self.samples <= 1000:
            problems.append(f"samples: {self.samples!r} (allowed: an integer 0 .. 1000)")
        if problems:
            raise ValueError("Tolerance: " + "; ".join(problems))

    def describe(self) -> str:
        return (f"rel {self.rel:g} of the peak, abs {self.abs:g}"
                + (f", ±{self.samples} samples" if self.samples else ""))


def _running(y: np.ndarray, k: int, reduce) -> np.ndarray:
    """``reduce`` (np.min or np.max) over the window ``i - k .. i + k`` of
    every sample, the edges held (a new array; ``y`` is not changed)."""
    if k == 0 or y.size == 0:
        return y.copy()
    padded = np.pad(y, k, mode="edge")
    return reduce(np.lib.stride_tricks.sliding_window_view(padded, 2 * k + 1), axis=1)


def tube(y_ref, tol: Tolerance = Tolerance()) -> tuple[np.ndarray, np.ndarray, float]:
    """(lower, upper, w): the band around ``y_ref`` (module notes) and its
    half-width ``w``.  ``y_ref`` is not changed."""
    y_ref = np.asarray(y_ref, dtype=float)
    peak = float(np.max(np.abs(y_ref))) if y_ref.size else 0.0
    w = max(float(tol.abs), float(tol.rel) * peak)
    return _running(y_ref, tol.samples, np.min) - w, _running(y_ref, tol.samples, np.max) + w, w


@dataclass(frozen=True)
class SignalComparison:
    """One output against its reference.

    Attributes
    ----------
    name, unit : str
    passed : bool
    tolerance : Tolerance
    peak_ref : float
        max |y_ref| [unit].
    half_width : float
        w of the band [unit].
    max_abs_dev : float
        max |y - y_ref| [unit] (inf where y is NaN).
    max_dev_time : float
        Where it is [s].
    n_outside : int
        Samples outside the band.
    first_outside_time : float or None
        [s]
    worst_excess : float
        Largest distance of a sample beyond the band [unit] (0 when inside).
    """

    name: str
    unit: str
    passed: bool
    tolerance: Tolerance
    peak_ref: float
    half_width: float
    max_abs_dev: float
    max_dev_time: float
    n_outside: int
    first_outside_time: float | None
    worst_excess: float
    n_samples: int

    @property
    def rel_dev(self) -> float:
        """max |y - y_ref| / max |y_ref| (inf for a zero reference with a deviation)."""
        if self.peak_ref > 0.0:
            return self.max_abs_dev / self.peak_ref
        return 0.0 if self.max_abs_dev == 0.0 else math.inf

    def short(self) -> str:
        """A few words (a JUnit failure's message)."""
        return (f"{self.n_outside}/{self.n_samples} samples outside ±{self.half_width:.3g} "
                f"{self.unit}; max |Δ| {self.rel_dev:.3g} of the peak")

    def summary(self) -> str:
        """One line in words."""
        dev = (f"max |Δ| = {self.max_abs_dev:.4g} {self.unit} at t = {self.max_dev_time:g} s "
               f"({self.rel_dev:.3g} of the peak {self.peak_ref:.4g} {self.unit})")
        if self.passed:
            return f"{self.name}: inside the band ±{self.half_width:.3g} {self.unit}; {dev}"
        return (f"{self.name}: {self.n_outside} of {self.n_samples} samples outside the band "
                f"±{self.half_width:.3g} {self.unit} ({self.tolerance.describe()}), first at "
                f"t = {self.first_outside_time:g} s, at most {self.worst_excess:.4g} "
                f"{self.unit} beyond it; {dev}")


def compare(t, y, y_ref, tol: Tolerance = Tolerance(), name: str = "y",
            unit: str = "") -> SignalComparison:
    """Compare ``y`` with ``y_ref`` (same time points ``t``) in the tube of
    ``tol`` (module notes).  No argument is changed."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    y_ref = np.asarray(y_ref, dtype=float)
    if not (t.shape == y.shape == y_ref.shape and t.ndim == 1 and t.size > 0):
        raise ValueError(f"compare {name}: t, y and y_ref must be 1-D of one length > 0, got "
                         f"{t.shape}, {y.shape}, {y_ref.shape}")
    lower, upper, w = tube(y_ref, tol)
    with np.errstate(invalid="ignore"):
        inside = (y >= lower) & (y <= upper)
        excess = np.where(inside, 0.0, np.maximum(lower - y, y - upper))
    excess = np.where(np.isnan(y), math.inf, excess)
    dev = np.abs(y - y_ref)
    dev = np.where(np.isnan(dev), math.inf, dev)
    i_dev = int(np.argmax(dev))
    outside = np.flatnonzero(~inside)
    return SignalComparison(
        name=name, unit=unit, passed=outside.size == 0, tolerance=tol,
        peak_ref=float(np.max(np.abs(y_ref))), half_width=w, max_abs_dev=float(dev[i_dev]),
        max_dev_time=float(t[i_dev]), n_outside=int(outside.size),
        first_outside_time=float(t[outside[0]]) if outside.size else None,
        worst_excess=float(excess.max()), n_samples=int(t.size))
