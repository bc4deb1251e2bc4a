"""Frequency domain of a linear state space x' = A x + B u, y = C x + D u.

Pure functions, no I/O, no module state.  Public functions check shapes, name the offending
matrix, collect every problem and raise one ``ValueError``.

Conventions
-----------
* ``omega`` [rad/s] circular frequency; ``f_hz`` [Hz], omega = 2 pi f.
* H(omega) = C (i omega I - A)^-1 B + D, so a steady input u = Re(U e^(i omega t)) gives
  y = Re(H U e^(i omega t)).  Arrays of frequency responses have shape (n_omega, ny, nu).
* Spectra are one-sided (variance = integral over f from 0 to infinity).  A PSD matrix S_u of
  the inputs maps to the outputs as S_y = H S_u H^H at each frequency, whatever the frequency
  unit, as long as S_u and S_y use the same one.
* Spectral moments follow physics-data section 7: m_i = int_0^inf (2 pi f)^i G(f) df, with G
  one-sided per Hz.

Sources
-------
[LAUB]  A. J. Laub, "Efficient multivariable frequency response computations", IEEE Trans.
        Automatic Control 26 (1981): reduce A once, then solve cheaply per frequency.
[GVL]   G. H. Golub and C. F. Van Loan, "Matrix Computations", 4th ed., sec. 7.1 (eigenvector
        conditioning) and 7.6 (complex Schur form).
[RICE]  S. O. Rice, "Mathematical analysis of random noise", Bell Syst. Tech. J. 23-24 (1944-45):
        zero up-crossing and peak rates from spectral moments.
[CS25]  CS 25.341(b): A-bar, the RMS response to unit-RMS turbulence.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

#: The trapezoid rule, ``trapezoid(y, x, axis=-1)``: numpy >= 2.0 has
#: ``np.trapezoid``, numpy 1.x ``np.trapz`` (the Nastran environment's numpy
#: 1.26); the harness uses this one name so that it runs on both.
trapezoid = getattr(np, "trapezoid", None) or np.trapz

__all__ = [
    "A_bar",
    "SpectralMoments",
    "bandwidth_alpha2",
    "delayed_input_response",
    "freq_response",
    "output_auto_psd",
    "peak_rate",
    "response_psd",
    "rms",
    "siso_response_psd",
    "spectral_moments",
    "trapezoid",
    "zero_crossing_rate",
]


#: Largest number of complex entries (n x frequencies x inputs) of one block of the Schur path
#: (64 MB); a tuning constant, not state.
_SCHUR_BLOCK_ENTRIES = 4_000_000


def _raise_if(problems: list[str], where: str) -> None:
    """Raise one ValueError listing every collected problem."""
    if problems:
        raise ValueError(f"{where}: " + "; ".join(problems))


def _check_shape(M: np.ndarray, shape: tuple[int, int], name: str, problems: list[str]) -> None:
    """python-control style shape check that names the matrix."""
    if M.shape != shape:
        problems.append(f"{name} has shape {M.shape}, expected {shape}")


def _as_frequencies(omega: ArrayLike, name: str, problems: list[str]) -> np.ndarray:
    w = np.asarray(omega, dtype=float)
    if w.ndim != 1:
        problems.append(f"{name} must be 1-D, got shape {w.shape}")
    elif not np.all(np.isfinite(w)):
        problems.append(f"{name} must be finite")
    return w


# --------------------------------------------------------------------------------------------
# Frequency response
# --------------------------------------------------------------------------------------------


def freq_response(
    A: ArrayLike,
    B: ArrayLike,
    C: ArrayLike,
    D: ArrayLike | None,
    omega: ArrayLike,
    *,
    method: Literal["auto", "eig", "schur"] = "auto",
    cond_max: float = 1e6,
) -> np.ndarray:
    """Frequency response H(omega) = C (i omega I - A)^-1 B + D of a state space.

    Algorithm (reduce A once, then each frequency is cheap [LAUB]):

    * ``"eig"``: A = V diag(lambda) V^-1, so
      H(omega)_yu = sum_n (C V)_yn (V^-1 B)_nu / (i omega - lambda_n) + D_yu.  With
      K[n, (y,u)] = (C V)_yn (V^-1 B)_nu this is one matrix product R @ K,
      R[w, n] = 1 / (i omega_w - lambda_n): cost n_omega n ny nu, no per-frequency solve.
      Its rounding error grows like eps cond(V) [GVL 7.1].
    * ``"schur"``: complex Schur form A = Z T Z^H (T upper triangular, Z unitary; backward
      stable [GVL 7.6]), then per frequency the triangular system (i omega I - T) X = Z^H B
      (solved for blocks of frequencies at once by back substitution) and H = (C Z) X + D:
      cost n_omega n^2 nu / 2.
    * ``"auto"`` (default): ``"eig"`` when cond(V) <= ``cond_max`` (relative error then
      ~ 1e-16 * 1e6 = 1e-10), else ``"schur"`` (defective or nearly defective A, e.g. repeated
      rigid-body or lag poles).

    For n = 300 states and 2,000 frequencies either path takes a fraction of a second to a
    few seconds.  Where i omega is an eigenvalue of A (an undamped pole on the axis) the
    result is inf/nan.

    Parameters
    ----------
    A : array_like, (n, n)
        State matrix [1/s].
    B : array_like, (n, nu)
        Input matrix.
    C : array_like, (ny, n)
        Output matrix.
    D : array_like, (ny, nu), or None
        Feed-through (None for zero).
    omega : array_like, (n_omega,)
        Circular frequencies [rad/s].
    method : {"auto", "eig", "schur"}, optional
        See above; default "auto".
    cond_max : float, optional
        Largest eigenvector condition number accepted by "auto"; default 1e6.

    Returns
    -------
    numpy.ndarray, complex, (n_omega, ny, nu)
        H [output unit per input unit].
    """
    A = np.atleast_2d(np.asarray(A))
    B = np.asarray(B)
    C = np.asarray(C)
    problems: list[str] = []
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        problems.append(f"A must be square, got shape {A.shape}")
    n = A.shape[0]
    if B.ndim != 2:
        problems.append(f"B must be 2-D (n, nu), got shape {B.shape}")
    if C.ndim != 2:
        problems.append(f"C must be 2-D (ny, n), got shape {C.shape}")
    if problems:
        _raise_if(problems, "freq_response")
    nu, ny = B.shape[1], C.shape[0]
    _check_shape(B, (n, nu), "B", problems)
    _check_shape(C, (ny, n), "C", problems)
    Dm = np.zeros((ny, nu)) if D is None else np.asarray(D)
    if Dm.ndim != 2:
        problems.append(f"D must be 2-D (ny, nu), got shape {Dm.shape}")
    else:
        _check_shape(Dm, (ny, nu), "D", problems)
    w = _as_frequencies(omega, "omega", problems)
    for name, M in (("A", A), ("B", B), ("C", C), ("D", Dm)):
        if M.size and not np.all(np.isfinite(M)):
            problems.append(f"{name} has non-finite entries")
    if method not in ("auto", "eig", "schur"):
        problems.append(f"method must be 'auto', 'eig' or 'schur', got {method!r}")
    _raise_if(problems, "freq_response")

    H = np.empty((w.size, ny, nu), dtype=complex)
    H[...] = Dm
    if n == 0 or w.size == 0:
        return H
    s = 1j * w

    if method in ("auto", "eig"):
        lam, V = np.linalg.eig(A)
        cond = np.linalg.cond(V)
        if method == "eig" or (np.isfinite(cond) and cond <= cond_max):
            Bt = np.linalg.solve(V, B)  # V^-1 B, (n, nu)
            Ct = C @ V  # (ny, n)
            # K[n, y*nu + u] = Ct[y, n] Bt[n, u]
            K = (Ct.T[:, :, None] * Bt[:, None, :]).reshape(n, ny * nu)
            with np.errstate(divide="ignore", invalid="ignore"):
                R = 1.0 / (s[:, None] - lam[None, :])  # (n_omega, n)
            H += (R @ K).reshape(w.size, ny, nu)
            return H

    # Complex Schur path: A = Z T Z^H; (s I - A)^-1 B = Z (s I - T)^-1 Z^H B.  The triangular
    # systems of a block of frequencies are solved together by row-oriented back substitution
    # [GVL 3.1], X[i] = (b[i] + T[i, i+1:] X[i+1:]) / (s - T[i, i]), with the columns of X
    # running over (frequency, input) pairs: n matrix-vector products per block instead of one
    # triangular solve per frequency.
    T, Z = scipy.linalg.schur(A.astype(complex), output="complex")
    Bs = Z.conj().T @ B  # (n, nu)
    Cs = C @ Z  # (ny, n)
    diag_T = np.diag(T)
    block = max(1, int(_SCHUR_BLOCK_ENTRIES // max(1, n * nu)))
    with np.errstate(divide="ignore", invalid="ignore"):
        for k0 in range(0, w.size, block):
            sc = s[k0 : k0 + block]
            nc = sc.size
            rhs = np.tile(Bs, (1, nc))  # column index = frequency * nu + input
            s_col = np.repeat(sc, nu)
            X = np.empty((n, nc * nu), dtype=complex)
            for i in range(n - 1, -1, -1):
                acc = rhs[i] + T[i, i + 1 :] @ X[i + 1 :] if i < n - 1 else rhs[i]
                X[i] = acc / (s_col - diag_T[i])
            H[k0 : k0 + nc] += (Cs @ X).reshape(ny, nc, nu).transpose(1, 0, 2)
    return H


def delayed_input_response(H: ArrayLike, delays: ArrayLike, omega: ArrayLike) -> np.ndarray:
    """Response to one physical input fanned out to several input channels with time delays.

    H_total(omega) = sum_j H[:, :, j] e^(-i omega tau_j): channel j sees the input u(t - tau_j)
    (e.g. a gust reaching strip j after x_j / V), and a delay tau multiplies a phasor by
    e^(-i omega tau).

    Parameters
    ----------
    H : array_like, complex, (n_omega, ny, nu)
        Frequency response of the fanned-out channels (``freq_response``).
    delays : array_like, (nu,)
        Delay tau_j of each channel [s].
    omega : array_like, (n_omega,)
        Circular frequencies of H [rad/s].

    Returns
    -------
    numpy.ndarray, complex, (n_omega, ny, 1)
        Response to the single physical input; the trailing axis of length 1 keeps the
        (n_omega, ny, nu) layout so the result feeds ``response_psd`` directly.
    """
    Hm = np.asarray(H)
    tau = np.asarray(delays, dtype=float)
    problems: list[str] = []
    w = _as_frequencies(omega, "omega", problems)
    if Hm.ndim != 3:
        problems.append(f"H must have shape (n_omega, ny, nu), got {Hm.shape}")
    else:
        if w.ndim == 1 and Hm.shape[0] != w.size:
            problems.append(f"H has {Hm.shape[0]} frequencies but omega has {w.size}")
        if tau.shape != (Hm.shape[2],):
            problems.append(f"delays has shape {tau.shape}, expected ({Hm.shape[2]},)")
    if not np.all(np.isfinite(tau)):
        problems.append("delays must be finite")
    _raise_if(problems, "delayed_input_response")
    phase = np.exp(-1j * w[:, None] * tau[None, :])  # (n_omega, nu)
    return np.einsum("wyj,wj->wy", Hm, phase)[:, :, None]


def _input_psd_matrix(S_u: ArrayLike, n_omega: int, nu: int, where: str) -> np.ndarray:
    """Broadcast S_u (scalar, (n_omega,), (nu, nu) or (n_omega, nu, nu)) to (n_omega, nu, nu)."""
    S = np.asarray(S_u)
    if S.ndim == 0:
        out = S * np.eye(nu)[None, :, :] * np.ones((n_omega, 1, 1))
    elif S.ndim == 1 and S.shape == (n_omega,):
        out = S[:, None, None] * np.eye(nu)[None, :, :]
    elif S.ndim == 2 and S.shape == (nu, nu):
        out = np.broadcast_to(S, (n_omega, nu, nu))
    elif S.ndim == 3 and S.shape == (n_omega, nu, nu):
        out = S
    else:
        raise ValueError(
            f"{where}: S_u has shape {S.shape}; expected a scalar, ({n_omega},), ({nu}, {nu}) "
            f"or ({n_omega}, {nu}, {nu})"
        )
    if not np.all(np.isfinite(out)):
        raise ValueError(f"{where}: S_u must be finite")
    return out


def response_psd(H: ArrayLike, S_u: ArrayLike) -> np.ndarray:
    """Output PSD matrix S_y = H S_u H^H at each frequency.

    For y = H u with stationary inputs of (cross-)spectral matrix S_u,
    E[Y Y^H] = H E[U U^H] H^H (standard linear-system result).

    Parameters
    ----------
    H : array_like, complex, (n_omega, ny, nu)
        Frequency response.
    S_u : array_like
        Input PSD: a scalar or (n_omega,) array (the same PSD on every input, inputs
        uncorrelated), a (nu, nu) matrix, or an (n_omega, nu, nu) array.  One-sided, any unit
        [input unit^2 per Hz or per rad/s].

    Returns
    -------
    numpy.ndarray, complex, (n_omega, ny, ny)
        S_y [output unit^2 per the same frequency unit]; Hermitian, real non-negative diagonal.
    """
    Hm = np.asarray(H)
    if Hm.ndim != 3:
        raise ValueError(f"response_psd: H must have shape (n_omega, ny, nu), got {Hm.shape}")
    S = _input_psd_matrix(S_u, Hm.shape[0], Hm.shape[2], "response_psd")
    return Hm @ S @ np.conj(np.swapaxes(Hm, 1, 2))


def output_auto_psd(H: ArrayLike, S_u: ArrayLike) -> np.ndarray:
    """Diagonal of ``response_psd`` (the output auto-spectra) without forming S_y.

    G_y[w, y] = sum_ij H[w, y, i] S_u[w, i, j] conj(H[w, y, j]).

    Parameters
    ----------
    H : array_like, complex, (n_omega, ny, nu)
        Frequency response.
    S_u : array_like
        As in ``response_psd``.

    Returns
    -------
    numpy.ndarray, float, (n_omega, ny)
        Output auto-PSDs [output unit^2 per frequency unit].
    """
    Hm = np.asarray(H)
    if Hm.ndim != 3:
        raise ValueError(f"output_auto_psd: H must have shape (n_omega, ny, nu), got {Hm.shape}")
    S = np.asarray(S_u)
    if S.ndim == 0 or (S.ndim == 1 and S.shape == (Hm.shape[0],)):
        Sw = np.broadcast_to(S, (Hm.shape[0],))
        if not np.all(np.isfinite(Sw)):
            raise ValueError("output_auto_psd: S_u must be finite")
        return np.sum(np.abs(Hm) ** 2, axis=2) * Sw[:, None]
    Sm = _input_psd_matrix(S_u, Hm.shape[0], Hm.shape[2], "output_auto_psd")
    return np.einsum("wyi,wij,wyj->wy", Hm, Sm, np.conj(Hm)).real


def siso_response_psd(h: ArrayLike, S_u: ArrayLike) -> np.ndarray:
    """Single-input single-output PSD G_y = |h|^2 S_u.

    Parameters
    ----------
    h : array_like, complex, (n_omega,) or (n_omega, 1, 1)
        Frequency response.
    S_u : array_like, scalar or (n_omega,)
        Input PSD (one-sided) [input unit^2 per frequency unit].

    Returns
    -------
    numpy.ndarray, float, (n_omega,)
        G_y [output unit^2 per frequency unit].
    """
    hv = np.asarray(h)
    if hv.ndim == 3 and hv.shape[1:] == (1, 1):
        hv = hv[:, 0, 0]
    if hv.ndim != 1:
        raise ValueError(
            f"siso_response_psd: h must be (n_omega,) or (n_omega, 1, 1), got {hv.shape}"
        )
    S = np.asarray(S_u, dtype=float)
    if S.ndim not in (0, 1) or (S.ndim == 1 and S.shape != hv.shape):
        raise ValueError(f"siso_response_psd: S_u has shape {S.shape}, expected () or {hv.shape}")
    return np.abs(hv) ** 2 * S


# --------------------------------------------------------------------------------------------
# Spectral moments and the quantities built on them
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class SpectralMoments:
    """Spectral moments m_i = int_0^inf (2 pi f)^i G(f) df of a one-sided PSD per Hz.

    Units: for G in [q^2/Hz], m_i is in [q^2 (rad/s)^i].  Each value is a float, or an array
    when the PSD had trailing channel axes (one moment per channel).

    Attributes
    ----------
    orders : tuple of float
        The orders i held.
    values : tuple of float or numpy.ndarray
        m_i in the same order.
    """

    orders: tuple[float, ...]
    values: tuple[float | np.ndarray, ...]

    def __post_init__(self) -> None:
        if len(self.orders) != len(self.values):
            raise ValueError(
                f"SpectralMoments: {len(self.orders)} orders but {len(self.values)} values"
            )

    @classmethod
    def of(
        cls,
        m0: float | np.ndarray,
        m1: float | np.ndarray | None = None,
        m2: float | np.ndarray | None = None,
        m4: float | np.ndarray | None = None,
    ) -> SpectralMoments:
        """Build from known moments.

        m0 [q^2], m1 [q^2 rad/s], m2 [q^2 (rad/s)^2], m4 [q^2 (rad/s)^4]; omitted ones are
        absent (``KeyError`` on access).
        """
        pairs = [(i, m) for i, m in ((0, m0), (1, m1), (2, m2), (4, m4)) if m is not None]
        return cls(tuple(float(i) for i, _ in pairs), tuple(m for _, m in pairs))

    def __getitem__(self, order: float) -> float | np.ndarray:
        """m_order; KeyError naming the available orders if it was not computed."""
        for i, m in zip(self.orders, self.values):
            if i == order:
                return m
        raise KeyError(f"spectral moment of order {order} not computed (have {self.orders})")

    @property
    def m0(self) -> float | np.ndarray:
        """Variance [q^2]."""
        return self[0]

    @property
    def m1(self) -> float | np.ndarray:
        """First moment [q^2 rad/s]."""
        return self[1]

    @property
    def m2(self) -> float | np.ndarray:
        """Second moment, variance of the derivative [q^2 (rad/s)^2]."""
        return self[2]

    @property
    def m4(self) -> float | np.ndarray:
        """Fourth moment, variance of the second derivative [q^2 (rad/s)^4]."""
        return self[4]


def spectral_moments(
    f_hz: ArrayLike, G: ArrayLike, orders: tuple[float, ...] = (0, 1, 2, 4)
) -> SpectralMoments:
    """Spectral moments m_i = int (2 pi f)^i G(f) df by the trapezoid rule (physics-data 7).

    The integral covers the given grid only: the caller's grid must reach far enough for the
    highest order wanted (m4 of a spectrum falling as f^-4 grows with the upper limit).

    Parameters
    ----------
    f_hz : array_like, (n_f,)
        Frequencies [Hz], ascending, >= 0.
    G : array_like, (n_f,) or (n_f, ...)
        One-sided PSD [q^2/Hz]; trailing axes are independent channels.
    orders : tuple of float, optional
        Moment orders; default (0, 1, 2, 4).

    Returns
    -------
    SpectralMoments
        m_i [q^2 (rad/s)^i].
    """
    f = np.asarray(f_hz, dtype=float)
    Gm = np.asarray(G)
    problems: list[str] = []
    if f.ndim != 1 or f.size < 2:
        problems.append(f"f_hz must be 1-D with >= 2 points, got shape {f.shape}")
    elif not (np.all(np.isfinite(f)) and np.all(np.diff(f) > 0.0) and f[0] >= 0.0):
        problems.append("f_hz must be finite, strictly ascending and >= 0")
    if np.iscomplexobj(Gm):
        problems.append("G must be real (take .real of an auto-spectrum)")
    elif f.ndim == 1 and (Gm.ndim < 1 or Gm.shape[0] != f.size):
        problems.append(f"G has shape {Gm.shape}; its first axis must match f_hz ({f.size})")
    elif not np.all(np.isfinite(Gm)) or np.any(Gm < 0.0):
        problems.append("G must be finite and >= 0")
    if len(orders) == 0:
        problems.append("orders must not be empty")
    _raise_if(problems, "spectral_moments")
    Gm = Gm.astype(float)
    w = (2.0 * np.pi * f).reshape((-1,) + (1,) * (Gm.ndim - 1))
    vals = []
    for i in orders:
        m = trapezoid(w ** float(i) * Gm, f, axis=0)
        vals.append(float(m) if np.ndim(m) == 0 else m)
    return SpectralMoments(tuple(float(i) for i in orders), tuple(vals))


def rms(moments: SpectralMoments) -> float | np.ndarray:
    """RMS sqrt(m0) [q]."""
    return np.sqrt(moments.m0)


def zero_crossing_rate(moments: SpectralMoments) -> float | np.ndarray:
    """Zero up-crossing rate nu_0 = N_0 = sqrt(m2 / m0) / (2 pi) [1/s], after Rice [RICE]."""
    return np.sqrt(moments.m2 / moments.m0) / (2.0 * np.pi)


def peak_rate(moments: SpectralMoments) -> float | np.ndarray:
    """Rate of peaks (maxima) nu_p = sqrt(m4 / m2) / (2 pi) [1/s], after Rice [RICE]."""
    return np.sqrt(moments.m4 / moments.m2) / (2.0 * np.pi)


def bandwidth_alpha2(moments: SpectralMoments) -> float | np.ndarray:
    """Irregularity factor alpha_2 = m2 / sqrt(m0 m4) = nu_0 / nu_p [-] (1 for narrow band)."""
    return moments.m2 / np.sqrt(moments.m0 * moments.m4)


def A_bar(f_hz: ArrayLike, h: ArrayLike, G_unit: ArrayLike) -> float | np.ndarray:
    """CS-25 A-bar: RMS response to turbulence of unit RMS velocity [CS25].

    A_bar = [int_0^inf |h(2 pi f)|^2 G_unit(f) df]^(1/2) by the trapezoid rule, with G_unit the
    one-sided per-Hz spectrum of unit-RMS turbulence, e.g.
    ``inputs.von_karman_psd_freq(f_hz, V, L, sigma=1.0)`` (for which
    int G_unit df = 1 when the grid covers the spectrum).  The design load is
    P = P_1g +/- U_sigma A_bar.

    Parameters
    ----------
    f_hz : array_like, (n_f,)
        Frequencies [Hz], ascending.
    h : array_like, complex, (n_f,) or (n_f, ny) or (n_f, ny, 1)
        Response per unit gust velocity at omega = 2 pi f [output unit per m/s], e.g. from
        ``delayed_input_response``.
    G_unit : array_like, (n_f,)
        Unit-variance input PSD [1/Hz per (m/s)^2, i.e. (m/s)^2/Hz for sigma = 1 m/s].

    Returns
    -------
    float or numpy.ndarray, (ny,)
        A_bar [output unit per m/s].
    """
    f = np.asarray(f_hz, dtype=float)
    hv = np.asarray(h)
    Gu = np.asarray(G_unit, dtype=float)
    problems: list[str] = []
    if f.ndim != 1 or f.size < 2 or not np.all(np.diff(f) > 0.0):
        problems.append("f_hz must be 1-D, ascending, with >= 2 points")
    if hv.ndim == 3:
        if hv.shape[2] != 1:
            problems.append(f"h with 3 axes must be (n_f, ny, 1), got {hv.shape}")
        hv = hv[..., 0]
    if hv.ndim < 1 or hv.shape[0] != f.size:
        problems.append(f"h has shape {hv.shape}; its first axis must match f_hz ({f.size})")
    if Gu.shape != f.shape or np.any(Gu < 0.0):
        problems.append(f"G_unit must be >= 0 with shape {f.shape}, got {Gu.shape}")
    _raise_if(problems, "A_bar")
    g = np.abs(hv) ** 2 * Gu.reshape((-1,) + (1,) * (hv.ndim - 1))
    out = np.sqrt(trapezoid(g, f, axis=0))
    return float(out) if np.ndim(out) == 0 else out
