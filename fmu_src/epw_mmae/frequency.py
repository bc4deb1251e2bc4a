"""Frequency domain of the aeroelastic state space: transfer functions from
a *physical* input (with its fan-out into delayed channels) and response
spectra for turbulence and runway roughness.

For a physical input p fanned out into channels u_j(t) = p(t − τ_j)
(gust penetration), the transfer function is

    H_p(jω) = Σ_j H_j(jω) e^{−jωτ_j},     H(jω) = C (jωI − A)⁻¹ B + D,

and for the runway, the main gear meets the nose gear's profile a
wheelbase later: h_main(t) = h_nose(t − x_wb / V), so the single runway
profile input has H = H_nose + H_main e^{−jω x_wb / V}.

Spectra are one-sided per Hz (``f`` in Hz, ω = 2πf).  A runway PSD Φ(Ω)
per rad/m seen at ground speed V is G(f) = (2π / V) Φ(2πf / V) per Hz.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import spectral
from .inputs import runway_psd, von_karman_psd_freq
from .statespace import LinearSystem

__all__ = [
    "ResponseStatistics",
    "response_statistics",
    "runway_psd_freq",
    "runway_response",
    "runway_transfer",
    "transfer",
    "turbulence_response",
]


def _rows(sys: LinearSystem, outputs) -> list[int]:
    if isinstance(outputs, str):
        outputs = [outputs]
    return [sys.index("output", o) for o in outputs]


def transfer(sys: LinearSystem, f_hz, outputs, physical_input: str, check: int = 6,
             rtol: float = 1e-6) -> np.ndarray:
    """H(j2πf) from a physical input to outputs.

    Parameters
    ----------
    sys : LinearSystem
    f_hz : array_like (n_f,)
        Frequencies [Hz].
    outputs : str or list of str
        Output names.
    physical_input : str
        ``gust.w_y``, ``runway.h_nose`` or ``runway.h_main``.
    check, rtol : int, float
        The response is computed from one eigen-decomposition of A (fast);
        at ``check`` frequencies it is compared with a direct solve of
        (jωI − A) X = B, and if any differs by more than ``rtol`` of the
        output's peak |H| the backward-stable Schur path is used instead.
        (The eigenvectors of the free aircraft are ill-conditioned, about
        1e6, because of its neutral rigid-body roots; the eigen path is
        still accurate to about 1e-8, which the check confirms.)

    Returns
    -------
    ndarray (n_f, n_out) complex
        Output unit per input unit (e.g. N m per m/s).
    """
    f = np.asarray(f_hz, float)
    omega = 2 * np.pi * f
    rows = _rows(sys, outputs)
    cols = [j for j, s in enumerate(sys.input_source) if s == physical_input]
    if not cols:
        raise KeyError(f"physical_input: {physical_input!r} is not an input of this system "
                       f"(inputs: {sorted(set(sys.input_source))})")
    A, B, C, D = sys.A, sys.B[:, cols], sys.C[rows], sys.D[np.ix_(rows, cols)]
    H = spectral.freq_response(A, B, C, D, omega, method="eig")
    if check and f.size:
        idx = np.unique(np.linspace(0, f.size - 1, check).round().astype(int))
        n = A.shape[0]
        ref = np.array([C @ np.linalg.solve(1j * w * np.eye(n) - A, B) + D for w in omega[idx]])
        scale = np.abs(H).max(axis=0) + 1e-300
        if np.any(np.abs(H[idx] - ref) > rtol * scale):
            H = spectral.freq_response(A, B, C, D, omega, method="schur")
    return spectral.delayed_input_response(H, sys.input_delays[cols], omega)[..., 0]


def runway_transfer(sys: LinearSystem, f_hz, outputs, wheelbase: float, V: float) -> np.ndarray:
    """H from the runway profile under the nose gear to outputs, the main gear
    meeting it ``wheelbase`` [m] later at ground speed ``V`` [m/s]."""
    f = np.asarray(f_hz, float)
    Hn = transfer(sys, f, outputs, "runway.h_nose")
    Hm = transfer(sys, f, outputs, "runway.h_main")
    return Hn + Hm * np.exp(-2j * np.pi * f * wheelbase / V)[:, None]


def runway_psd_freq(f_hz, V: float, A: float) -> np.ndarray:
    """Runway elevation PSD per Hz at ground speed V [m²/Hz] from the
    Houbolt form Φ(Ω) = A/Ω² per rad/m."""
    f = np.asarray(f_hz, float)
    return (2 * np.pi / V) * runway_psd(2 * np.pi * f / V, A)


@dataclass(frozen=True)
class ResponseStatistics:
    """Statistics of a stationary Gaussian response.

    Attributes
    ----------
    f_hz : ndarray (n_f,)
    psd : ndarray (n_f, n_out)
        One-sided PSD per Hz [unit²/Hz].
    rms : ndarray (n_out,)
        [unit]
    N0 : ndarray (n_out,)
        Zero up-crossing rate [1/s].
    A_bar : ndarray (n_out,) or None
        RMS per unit RMS input (turbulence) [unit per m/s].
    moments : spectral.SpectralMoments
    outputs : tuple of str
    """

    f_hz: np.ndarray
    psd: np.ndarray
    rms: np.ndarray
    N0: np.ndarray
    A_bar: np.ndarray | None
    moments: spectral.SpectralMoments
    outputs: tuple


def response_statistics(f_hz, H: np.ndarray, G_in: np.ndarray, outputs,
                        unit_input: bool = False) -> ResponseStatistics:
    """PSD |H|² G, RMS and N₀ of each output; Ā when ``G_in`` is the PSD of a
    unit-RMS input."""
    f = np.asarray(f_hz, float)
    psd = np.abs(H) ** 2 * np.asarray(G_in, float)[:, None]
    mom = spectral.spectral_moments(f, psd)
    rms = np.atleast_1d(spectral.rms(mom))
    n0 = np.atleast_1d(spectral.zero_crossing_rate(mom))
    return ResponseStatistics(f_hz=f, psd=psd, rms=rms, N0=n0, A_bar=rms if unit_input else None,
                              moments=mom, outputs=tuple([outputs] if isinstance(outputs, str)
                                                         else outputs))


def turbulence_response(sys: LinearSystem, V: float, outputs, f_hz=None, L: float = 762.0,
                        sigma: float = 1.0) -> ResponseStatistics:
    """Response to von Kármán vertical turbulence (CS-25.341(b)).

    With ``sigma = 1`` [m/s] the RMS values are Ā [unit per m/s]; the design
    load increment is U_σ Ā.
    """
    f = np.linspace(0.0, 20.0, 4001)[1:] if f_hz is None else np.asarray(f_hz, float)
    H = transfer(sys, f, outputs, "gust.w_y")
    G = von_karman_psd_freq(f, V, L, sigma)
    return response_statistics(f, H, G, outputs, unit_input=(sigma == 1.0))


def runway_response(sys: LinearSystem, V: float, outputs, A: float, wheelbase: float,
                    f_hz=None) -> ResponseStatistics:
    """Response to a runway of roughness coefficient ``A`` [m] (Houbolt form)
    taxied at ``V`` [m/s]."""
    f = np.linspace(0.0, 20.0, 4001)[1:] if f_hz is None else np.asarray(f_hz, float)
    H = runway_transfer(sys, f, outputs, wheelbase, V)
    return response_statistics(f, H, runway_psd_freq(f, V, A), outputs)
