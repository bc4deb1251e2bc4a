"""Exact discretisation and stepping (epw_mmae.stepping).

References: scipy.signal.cont2discrete + dlsim on shifted input sequences,
closed forms of first-order systems, and an independent exact solution that
splits every step at each breakpoint of the delayed inputs.
"""

from __future__ import annotations

import gc
import itertools
import pickle
from dataclasses import dataclass

import numpy as np
import pytest
import scipy.linalg as la
from epw_mmae import stepping
from epw_mmae.discretise import _Discrete
from epw_mmae.stepping import (
    DiscreteStepper,
    delay_split,
    discretise_zoh,
    step_size_key,
)
from scipy import signal


@dataclass(frozen=True)
class Sys:
    """The LinearSystem attributes the stepper reads."""
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    input_source: tuple
    input_delays: np.ndarray


PHYS = ("gust.w_y", "runway.h_nose", "runway.h_main")


def random_system(seed=0, n=6, delays=(0.0, 0.03, 0.05, 0.0), sources=None, D=True):
    rng = np.random.default_rng(seed)
    # stable, lightly damped oscillators coupled at random
    A = rng.normal(size=(n, n)) * 0.3
    A -= (np.abs(la.eigvals(A).real).max() + 0.5) * np.eye(n)
    A[0, 1], A[1, 0] = 8.0, -8.0
    nu = len(delays)
    B = rng.normal(size=(n, nu))
    C = rng.normal(size=(3, n))
    Dm = rng.normal(size=(3, nu)) if D else np.zeros((3, nu))
    if sources is None:
        sources = tuple(PHYS[0] if j % 2 == 0 else PHYS[2] for j in range(nu))
    return Sys(A, B, C, Dm, tuple(sources), np.array(delays, float))


def run(stepper, U, hs):
    """Outputs at every communication point t_0 .. t_N; U[k] held over step k,
    U[N] the input at the last point."""
    ys = [stepper.outputs(U[0])]
    for k, h in enumerate(hs):
        stepper.step(U[k], h)
        ys.append(stepper.outputs(U[k + 1]))
    return np.array(ys)


def _held(U, t_pts, si, s):
    """The held physical input si at time s (right-continuous), zero before
    t0; U has a row per step (the last row held beyond the end)."""
    if s < -1e-12:
        return 0.0
    k = np.searchsorted(t_pts, s + 1e-12, side="right") - 1
    return U[min(k, len(t_pts) - 1), si]


def channel_sequences(sys, U, m):
    """u_j[k] = w_src(j)[k - m_j] (zeros before the start)."""
    src = [PHYS.index(s) for s in sys.input_source]
    N = U.shape[0]
    out = np.zeros((N, len(src)))
    for j, (s, mj) in enumerate(zip(src, m)):
        out[mj:, j] = U[:N - mj, s]
    return out


def exact_reference(sys, U, hs):
    """Independent exact solution for piecewise-constant held inputs with any
    delays: every step is split at the breakpoints of each delayed input and
    each piece is integrated exactly with its own matrix exponential."""
    src = [PHYS.index(s) for s in sys.input_source]
    t_pts = np.concatenate([[0.0], np.cumsum(hs)])

    def w(si, s):
        return _held(U, t_pts, si, s)

    x = np.zeros(sys.A.shape[0])
    ys = []
    for k in range(len(hs) + 1):
        t = t_pts[k]
        u = np.array([w(s, t - tau) for s, tau in zip(src, sys.input_delays)])
        ys.append(sys.C @ x + sys.D @ u)
        if k == len(hs):
            break
        t1 = t_pts[k + 1]
        cuts = {t, t1}
        for tau in sys.input_delays:
            for tp in t_pts + tau:
                if t + 1e-12 < tp < t1 - 1e-12:
                    cuts.add(tp)
        cuts = sorted(cuts)
        for a, b in itertools.pairwise(cuts):
            mid = 0.5 * (a + b)
            u = np.array([w(s, mid - tau) for s, tau in zip(src, sys.input_delays)])
            Phi, Gam = discretise_zoh(sys.A, sys.B, b - a)
            x = Phi @ x + Gam @ u
    return np.array(ys)


def time_average_reference(sys, U, hs):
    """Independent implementation of the documented semantics for any steps
    and delays: over each step a channel gets the exact time average of its
    delayed held input (integrated piece by piece between breakpoints); at a
    communication point it gets the held value active at t - τ."""
    src = [PHYS.index(s) for s in sys.input_source]
    t_pts = np.concatenate([[0.0], np.cumsum(hs)])

    def integral(si, a, b):     # ∫_a^b w_si(s) ds, w held per step, zero before 0
        total = 0.0
        for k in range(len(hs)):
            lo, hi = max(a, t_pts[k]), min(b, t_pts[k + 1])
            if hi > lo:
                total += U[k, si] * (hi - lo)
        return total

    def point(si, s):
        return _held(U, t_pts, si, s)

    x = np.zeros(sys.A.shape[0])
    ys = []
    for k in range(len(hs) + 1):
        t = t_pts[k]
        u = np.array([point(si, t - tau) for si, tau in zip(src, sys.input_delays)])
        ys.append(sys.C @ x + sys.D @ u)
        if k == len(hs):
            break
        h = hs[k]
        ubar = np.array([integral(si, t - tau, t + h - tau) / h
                         for si, tau in zip(src, sys.input_delays)])
        Phi, Gam = discretise_zoh(sys.A, sys.B, h)
        x = Phi @ x + Gam @ ubar
    return np.array(ys)


def assert_close(a, b, rtol=1e-12):
    scale = max(np.abs(b).max(), 1e-300)
    np.testing.assert_allclose(a, b, rtol=0, atol=rtol * scale)


# --------------------------------------------------------------------------
# discretisation
# --------------------------------------------------------------------------


def test_discretise_matches_cont2discrete():
    s = random_system(1)
    Phi, Gam = discretise_zoh(s.A, s.B, 0.013)
    Ad, Bd, *_ = signal.cont2discrete((s.A, s.B, s.C, s.D), 0.013, method="zoh")
    assert_close(Phi, Ad, 1e-13)
    assert_close(Gam, Bd, 1e-13)


def test_first_order_closed_form():
    """x' = -a x + b u, unit step: x = b/a (1 - e^{-a t}); delayed by 3 steps:
    x = b/a (1 - e^{-a (t - τ)}) after τ."""
    a, b, h = 2.5, 1.5, 0.01
    s = Sys(np.array([[-a]]), np.array([[b, b]]), np.eye(1), np.zeros((1, 2)),
            ("gust.w_y", "gust.w_y"), np.array([0.0, 3 * h]))
    s0 = Sys(s.A, s.B[:, :1], s.C, s.D[:, :1], s.input_source[:1], s.input_delays[:1])
    s3 = Sys(s.A, s.B[:, 1:], s.C, s.D[:, 1:], s.input_source[1:], s.input_delays[1:])
    N = 200
    t = h * np.arange(N + 1)
    for sys_, tau in ((s0, 0.0), (s3, 3 * h)):
        st = DiscreteStepper(sys_)
        y = run(st, np.ones((N + 1, 1)), [h] * N)[:, 0]
        ref = np.where(t >= tau, b / a * (1 - np.exp(-a * np.maximum(t - tau, 0.0))), 0.0)
        assert_close(y, ref, 1e-12)


# --------------------------------------------------------------------------
# stepping against dlsim
# --------------------------------------------------------------------------


PATHS = [{"modal": True, "uniform_path": True}, {"modal": True, "uniform_path": False},
         {"modal": False, "uniform_path": True}, {"modal": False, "uniform_path": False}]
PATH_IDS = ["modal-uniform", "modal-general", "dense-uniform", "dense-general"]


@pytest.mark.parametrize("path", PATHS, ids=PATH_IDS)
def test_whole_step_delays_match_dlsim(path):
    """Delays of 0, 3 and 5 steps: each delayed channel is one held value over
    each step, so the stepping is exact: dlsim on the shifted sequences (in
    modal and dense coordinates, on the window and the time-average path)."""
    h = 0.01
    s = random_system(2, delays=(0.0, 3 * h, 5 * h, 0.0))
    N = 1500  # long enough to compact the history several times
    rng = np.random.default_rng(3)
    U = rng.normal(size=(N + 1, 3))
    st = DiscreteStepper(s, PHYS, **path)
    assert st.kind == ("modal" if path["modal"] else "dense")
    y = run(st, U, [h] * N)
    Ad, Bd, Cd, Dd, _ = signal.cont2discrete((s.A, s.B, s.C, s.D), h, method="zoh")
    m, r = delay_split(s.input_delays, h)
    assert (r == 0).all() and m.tolist() == [0, 3, 5, 0]
    useq = channel_sequences(s, U, m)
    _, yref, _ = signal.dlsim((Ad, Bd, Cd, Dd, h), useq)
    assert_close(y, yref, 1e-12)
    assert st.n_discretisations == 1


def test_whole_step_delay_is_exactly_one_held_value():
    """Not merely close: the channel value over a whole-step delayed step is
    the held value itself (weights exactly 1 and 0)."""
    h = 0.01
    s = random_system(4, delays=(0.0, 7 * h))
    st = DiscreteStepper(s, PHYS)
    U = np.random.default_rng(5).normal(size=(40, 3))
    for k in range(30):
        st.step(U[k], h)
        u = st.input_channels(U[k + 1])
        assert u[1] == (U[k + 1 - 7, 2] if k + 1 >= 7 else 0.0)  # channel 1: runway.h_main
        assert u[0] == U[k + 1, 0]


@pytest.mark.parametrize("path", PATHS, ids=PATH_IDS)
def test_fractional_delays_time_average(path):
    """τ = 2.4 steps: the channel over a step is the time average of the
    delayed held signal, 0.6 w[k-2] + 0.4 w[k-3]; at the communication point
    it is w[k-3]."""
    h = 0.01
    s = random_system(6, delays=(0.0, 2.4 * h), D=True)
    N = 300
    U = np.random.default_rng(7).normal(size=(N + 1, 3))
    st = DiscreteStepper(s, PHYS, **path)
    y = run(st, U, [h] * N)
    Phi, Gam = discretise_zoh(s.A, s.B, h)
    w = np.vstack([np.zeros((4, 3)), U])          # w[k + 4] = U[k]
    x = np.zeros(s.A.shape[0])
    yref = []
    for k in range(N + 1):
        u_pt = np.array([U[k, 0], w[k + 4 - 3, 2]])
        yref.append(s.C @ x + s.D @ u_pt)
        if k < N:
            ubar = np.array([U[k, 0], 0.6 * w[k + 4 - 2, 2] + 0.4 * w[k + 4 - 3, 2]])
            x = Phi @ x + Gam @ ubar
    assert_close(y, np.array(yref), 1e-12)


# --------------------------------------------------------------------------
# variable steps and the general path
# --------------------------------------------------------------------------


def test_variable_steps_exact_when_delays_align():
    """Steps alternating 0.01 / 0.02 s with delays of whole periods (0.03 s):
    every delayed window is one held value, so the stepping equals the
    independent exact solution."""
    s = random_system(8, delays=(0.0, 0.03, 0.06, 0.0))
    hs = [0.01, 0.02] * 60
    U = np.random.default_rng(9).normal(size=(len(hs) + 1, 3))
    st = DiscreteStepper(s, PHYS)
    y = run(st, U, hs)
    assert_close(y, exact_reference(s, U, hs), 1e-11)
    assert st.n_discretisations == 2


def test_switching_between_uniform_and_general_paths():
    """Uniform steps (fused matrix path), a burst of shorter steps (general
    path), back to the first size (general until the delay window is uniform
    again, then fused): the result is the documented time average throughout,
    which is exact again once every delay window is one whole held step."""
    s = random_system(30, delays=(0.0, 0.03, 0.05))
    hs = [0.01] * 40 + [0.005] * 7 + [0.01] * 60
    U = np.random.default_rng(31).normal(size=(len(hs) + 1, 3))
    st = DiscreteStepper(s, PHYS)
    y = run(st, U, hs)
    assert_close(y, time_average_reference(s, U, hs), 1e-12)
    h = st.hist                           # back on the uniform window path at the end
    assert h.N - st.discretisation(0.01).K + 1 >= h.uni_from


def test_uniform_steps_match_exact_reference():
    s = random_system(10, delays=(0.0, 0.02, 0.05))
    hs = [0.01] * 120
    U = np.random.default_rng(11).normal(size=(len(hs) + 1, 3))
    y = run(DiscreteStepper(s, PHYS), U, hs)
    assert_close(y, exact_reference(s, U, hs), 1e-11)


def test_variable_steps_fractional_delays_time_average():
    """Irregular steps, delays not aligned: the general path gives the time
    average of the delayed held signal."""
    rng = np.random.default_rng(12)
    s = random_system(13, delays=(0.0, 0.037, 0.0123))
    hs = list(rng.uniform(0.004, 0.02, size=150))
    U = rng.normal(size=(len(hs) + 1, 3))
    y = run(DiscreteStepper(s, PHYS), U, hs)
    assert_close(y, time_average_reference(s, U, hs), 1e-12)


def test_time_average_is_an_approximation_of_the_exact_solution():
    """For delays that are not whole steps the time average differs from the
    exact solution, but only by the interpolation error (small for a smooth
    input)."""
    s = random_system(32, delays=(0.0, 0.024))
    hs = [0.01] * 200
    t = np.arange(201) * 0.01
    U = np.stack([np.sin(2 * np.pi * 0.7 * t)] * 3, axis=1)
    y = run(DiscreteStepper(s, PHYS), U, hs)
    ex = exact_reference(s, U, hs)
    err = np.abs(y - ex).max() / np.abs(ex).max()
    assert 1e-9 < err < 2e-2


def test_general_and_uniform_paths_agree():
    """The general (time-average from the running integral) path and the
    uniform-window path give the same result on a uniform history."""
    s = random_system(14, delays=(0.0, 0.04, 0.025))
    U = np.random.default_rng(15).normal(size=(101, 3))
    ya = run(DiscreteStepper(s, PHYS), U, [0.01] * 100)
    yb = run(DiscreteStepper(s, PHYS, uniform_path=False), U, [0.01] * 100)
    assert_close(yb, ya, 1e-12)


# --------------------------------------------------------------------------
# cache
# --------------------------------------------------------------------------


def test_cache_ignores_ulp_jitter():
    s = random_system(16)
    st = DiscreteStepper(s, PHYS)
    h = 0.01
    rng = np.random.default_rng(17)
    for k in range(200):
        hk = h
        for _ in range(rng.integers(0, 4)):
            hk = np.nextafter(hk, 1.0 if rng.random() < 0.5 else 0.0)
        st.step([0.1, 0.0, 0.2], float(hk))
    assert st.n_discretisations == 1
    assert step_size_key(0.01) == step_size_key(0.01 * (1 + 3e-16))
    assert step_size_key(0.01) != step_size_key(0.0100001)


def test_cache_keyed_on_system_token():
    s1 = random_system(18)
    s2 = random_system(19)
    st = DiscreteStepper(s1, PHYS, token="mount-a")
    st.step([1.0, 0.0, 0.0], 0.01)
    st.set_system(s2, token="mount-b")
    st.step([1.0, 0.0, 0.0], 0.01)
    st.set_system(s1, token="mount-a")       # back: cached
    st.step([1.0, 0.0, 0.0], 0.01)
    assert st.n_discretisations == 2
    st.set_system(s1)                        # no token: a new version
    st.step([1.0, 0.0, 0.0], 0.01)
    assert st.n_discretisations == 3
    st.step([1.0, 0.0, 0.0], 0.02)
    st.step([1.0, 0.0, 0.0], 0.01)
    assert st.n_discretisations == 4


def test_set_system_keeps_state_and_history():
    """Switching the system mid-run equals stepping by hand with the first
    discretisation, then the second, on the same shifted input sequence."""
    h = 0.01
    s1 = random_system(20, delays=(0.0, 2 * h))
    s2 = Sys(s1.A * 1.1, s1.B, s1.C * 0.9, s1.D, s1.input_source, s1.input_delays)
    U = np.random.default_rng(21).normal(size=(61, 3))
    st = DiscreteStepper(s1, PHYS)
    y = list(run(st, U[:31], [h] * 30))
    st.set_system(s2)
    y[30] = st.outputs(U[30])            # the outputs at t = 0.3 s now use C2, D2
    for k in range(30, 60):
        st.step(U[k], h)
        y.append(st.outputs(U[k + 1]))
    useq = channel_sequences(s1, U, [0, 2])
    P1, G1 = discretise_zoh(s1.A, s1.B, h)
    P2, G2 = discretise_zoh(s2.A, s2.B, h)
    x = np.zeros(6)
    ref = []
    for k in range(61):
        ss, P, G = (s1, P1, G1) if k < 30 else (s2, P2, G2)
        ref.append(ss.C @ x + ss.D @ useq[k])
        x = P @ x + G @ useq[k]
    assert_close(np.array(y), np.array(ref), 1e-12)


# --------------------------------------------------------------------------
# state, reset, errors
# --------------------------------------------------------------------------


def test_get_set_state_roundtrip_identical():
    s = random_system(22, delays=(0.0, 0.033, 0.05))
    rng = np.random.default_rng(23)
    U = rng.normal(size=(400, 3))
    st = DiscreteStepper(s, PHYS)
    for k in range(150):
        st.step(U[k], 0.01 if k % 7 else 0.005)
    saved = pickle.loads(pickle.dumps(st.get_state()))
    ya = [st.outputs(U[k]) if not st.step(U[k], 0.01) else None for k in range(150, 300)]
    st.set_state(saved)
    yb = [st.outputs(U[k]) if not st.step(U[k], 0.01) else None for k in range(150, 300)]
    np.testing.assert_array_equal(np.array(ya), np.array(yb))
    # the saved state is a deep copy: running on did not change it
    assert saved["t"] == pytest.approx(sum(0.01 if k % 7 else 0.005 for k in range(150)))


def test_reset_restarts_from_rest():
    s = random_system(24)
    st = DiscreteStepper(s, PHYS)
    U = np.random.default_rng(25).normal(size=(51, 3))
    ya = run(st, U, [0.01] * 50)
    st.reset()
    assert st.t == 0.0 and not st.x.any()
    yb = run(st, U, [0.01] * 50)
    np.testing.assert_array_equal(ya, yb)
    assert st.n_discretisations == 1


def test_bad_step_and_input_rejected_state_unchanged():
    s = random_system(26)
    st = DiscreteStepper(s, PHYS)
    st.step([1.0, 0.0, 0.0], 0.01)
    before = st.get_state()
    for h in (0.0, -0.01, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="step size"):
            st.step([1.0, 0.0, 0.0], h)
    with pytest.raises(ValueError, match="gust.w_y"):
        st.step([float("nan"), 0.0, 0.0], 0.01)
    after = st.get_state()
    assert after["t"] == before["t"]
    np.testing.assert_array_equal(after["x"], before["x"])


def test_invalid_system_names_the_matrix():
    s = random_system(27)
    bad = Sys(s.A, s.B[:3], s.C, s.D, s.input_source, s.input_delays)
    with pytest.raises(ValueError, match="B: shape"):
        DiscreteStepper(bad, PHYS)
    bad = Sys(s.A, s.B, s.C, s.D, s.input_source, -s.input_delays - 1.0)
    with pytest.raises(ValueError, match="input_delays"):
        DiscreteStepper(bad, PHYS)
    bad = Sys(s.A, s.B, s.C, s.D, ("wind",) * 4, s.input_delays)
    with pytest.raises(ValueError, match="wind"):
        DiscreteStepper(bad, PHYS)


def test_unused_physical_inputs_ignored():
    s = random_system(28, sources=("gust.w_y",) * 4)
    st = DiscreteStepper(s, PHYS)
    U = np.random.default_rng(29).normal(size=(31, 3))
    ya = run(st, U, [0.01] * 30)
    U2 = U.copy()
    U2[:, 1:] = 123.0
    st.reset()
    yb = run(st, U2, [0.01] * 30)
    np.testing.assert_array_equal(ya, yb)


def test_history_is_bounded_for_tiny_steps():
    """Steps far shorter than the delays: the history merges its oldest rows
    instead of growing (at most HISTORY_ROWS), and the result stays the
    time-average semantics where the rows are not merged."""
    s = random_system(40, delays=(0.0, 0.03, 0.05))
    st = DiscreteStepper(s, PHYS)
    st.step([1.0, 0.0, 0.5], 1e-9)           # a first step of 1 ns lays no huge pre-history
    assert st.hist.N <= 2 * stepping.HISTORY_ROWS // 4 + 2
    rng = np.random.default_rng(41)
    for k in range(3 * stepping.HISTORY_ROWS):
        st.step(rng.normal(size=3), 1e-6)
        assert st.hist.N <= stepping.HISTORY_ROWS
    assert np.isfinite(st.x).all()
    # back to normal steps: uniform again once the window is uniform
    for k in range(20):
        st.step([1.0, 0.0, 0.5], 0.01)
    assert st.hist.N < stepping.HISTORY_ROWS


def test_history_merging_preserves_the_integral():
    """Merged rows keep the integral of each input (their time average)."""
    from epw_mmae.stepping import InputHistory
    h = InputHistory(1, max_rows=64)
    t = 0.0
    rng = np.random.default_rng(42)
    vals = []
    for k in range(500):
        v = float(rng.normal())
        vals.append(v)
        h.push([v], t, 0.001, 0.001, keep_time=-1.0, keep_rows=8)   # keep everything
        t += 0.001
        assert h.N <= 64
    total = float(np.sum(vals) * 0.001)
    got = float(h._integral(np.array([t]), np.array([0]))[0] - h._integral(np.array([0.0]),
                                                                          np.array([0]))[0])
    assert got == pytest.approx(total, rel=1e-12, abs=1e-12)


# --------------------------------------------------------------------------
# the cache and the worst step (issue 19, item 5)
# --------------------------------------------------------------------------


def test_cache_is_a_bounded_lru():
    """Forty step sizes through a cache of eight: at most eight
    discretisations are kept, a kept one is reused (no new discretisation), an
    evicted one is computed again; the float lookup keeps no evicted one
    alive (it names cache keys, not discretisations)."""
    s = random_system(30)
    st = DiscreteStepper(s, PHYS, cache_size=8)
    sizes = [0.001 * (1 + k) for k in range(40)]
    for h in sizes:
        st.step([0.1, 0.0, 0.2], h)
        assert len(st._cache) <= 8
    assert st.n_discretisations == 40
    for h in sizes[-8:]:                    # the last eight are kept
        st.step([0.1, 0.0, 0.2], h)
    assert st.n_discretisations == 40
    st.step([0.1, 0.0, 0.2], sizes[0])       # evicted long ago: computed again
    assert st.n_discretisations == 41
    assert all(isinstance(k, tuple) for k in st._exact.values())
    # this stepper's discretisations still alive (other tests' steppers may be
    # alive in the same process, so count only those of this stepper's base)
    gc.collect()
    alive = [o for o in gc.get_referrers(_Discrete)
             if isinstance(o, _Discrete) and o.base is st._base]
    assert len(alive) <= 8 + 2               # the cache, and the last step's and correction's


def test_cache_is_bounded_in_bytes():
    """Long delays and small steps make large window matrices: the cache
    keeps what fits in ``cache_bytes`` (and always the current one)."""
    s = random_system(31, delays=(0.0, 0.4, 0.9, 0.0))
    one = DiscreteStepper(s, PHYS)
    one.step([0.1, 0.0, 0.2], 0.001)
    size = one.cache_nbytes
    assert size > 50_000                     # the windows of 900 steps
    st = DiscreteStepper(s, PHYS, cache_bytes=int(2.5 * size))
    for k in range(10):
        st.step([0.1, 0.0, 0.2], 0.001 * (1 + 0.01 * k))
        assert st.cache_nbytes <= max(2.5 * size, st._cache[next(reversed(st._cache))].nbytes())
        assert len(st._cache) <= 2
    tiny = DiscreteStepper(s, PHYS, cache_bytes=1)
    tiny.step([0.1, 0.0, 0.2], 0.001)
    tiny.step([0.1, 0.0, 0.2], 0.002)
    assert len(tiny._cache) == 1             # the newest stays whatever its size


def test_last_work_says_what_a_step_computed():
    from epw_mmae.aircraft import example_aircraft
    from epw_mmae.statespace import build_model, mount_inputs
    model = build_model(example_aircraft(), "flight", V=100.0, rho=1.225)
    terms = model.mount_terms()
    engines = model.aircraft.engine_names

    def rebuild(p):
        return model.system(mount_inputs(p, engines))
    st = DiscreteStepper(model.system(), PHYS, terms=terms, rebuild=rebuild)
    u = [1.0, 0.0, 0.0]

    def work(h, p=None):
        if p is not None:
            st.set_parameters(p)
        st.step(u, h)
        w = st.last_work
        return None if w is None else (w.step_size, w.mount, w.seconds > 0.0)

    p0 = terms.p_ref.copy()
    assert work(0.01) == (True, False, True)           # the first discretisation
    assert work(0.01) is None
    assert work(0.02) == (True, False, True)
    assert work(0.01) is None                          # cached
    jump = p0.copy()
    jump[0] = 1e12                                     # outer.b_d1: exact re-discretisation
    assert work(0.01, jump) == (False, True, True)
    assert st.n_rediscretisations == 1
    assert work(0.02) == (True, False, True)           # a step size new for this mount
    assert work(0.02) is None
    small = jump.copy()
    small[9] *= 1.05                                   # outer.d_d4 +5 %: the correction
    n_hold = st.n_hold_integrals
    assert work(0.02, small) == (False, True, True)    # its hold integrals at 0.02 s
    assert st.n_hold_integrals == n_hold + 1
    assert work(0.02) is None
    assert work(0.01, jump) is None                    # back to a kept mount and step size
    assert st.kind == "dense"


@pytest.mark.parametrize("case", ["flight", "ground"])
def test_cached_and_fresh_discretisations_agree(case):
    """The issue's worst case (four step sizes, a mount input to an extreme
    allowed value every tenth step, small changes between) stepped with the
    cache, and with a cache of one entry (every discretisation computed
    afresh): the same outputs to 1e-10 of each output's peak (in fact the
    same bits: a discretisation is a function of the system and the step)."""
    from epw_mmae.aircraft import example_aircraft
    from epw_mmae.statespace import build_model, mount_inputs
    model = build_model(example_aircraft(), case, V=100.0 if case == "flight" else 10.0,
                        rho=1.225)
    terms = model.mount_terms()
    engines = model.aircraft.engine_names

    def rebuild(p):
        return model.system(mount_inputs(p, engines))
    names = list(terms.names)
    rng = np.random.default_rng(5)
    sizes = (0.005, 0.01, 0.0123, 0.02)
    plan, p = [], terms.p_ref.copy()
    for k in range(90):
        if k % 10 == 3:
            p = terms.p_ref.copy()
            j = int(rng.integers(len(names)))
            p[j] = (float(rng.choice([0.0, 1e12])) if ".b_d" in names[j] else
                    1e10 if ".d_d" in names[j] else 1e7)
        elif k % 10 == 7:
            p = p.copy()
            p[9] *= 1.05                       # a small change: the correction
        u = [3.0 * np.sin(0.2 * k), 0.01 * np.sin(0.1 * k), 0.0]
        plan.append((p, u, sizes[int(rng.integers(4))]))
    ys, counts = [], []
    for size in (16, 1):
        st = DiscreteStepper(model.system(), PHYS, terms=terms, rebuild=rebuild,
                             cache_size=size)
        y = []
        for p, u, h in plan:
            st.set_parameters(p)
            st.step(u, h)
            y.append(st.outputs(u))
        ys.append(np.array(y))
        counts.append(st.n_discretisations)
    print(f"discretisations: {counts[0]} cached, {counts[1]} afresh over {len(plan)} steps")
    assert counts[1] > counts[0] + 20     # the second run really computed them again
    assert np.isfinite(ys[0]).all()
    peak = np.maximum(np.abs(ys[1]).max(axis=0), 1e-300)
    assert (np.abs(ys[0] - ys[1]) / peak).max() <= 1e-10


def test_ground_outputs_are_c_x_plus_d_u():
    """On the runway every input channel is a physical input at the current
    time (no gust delays), and D ≠ 0 (the gear forces follow the runway
    elevations directly): y = C x + D u with u the current elevations under
    the nose and the main gear, before the first step and after steps."""
    from epw_mmae.aircraft import example_aircraft
    from epw_mmae.statespace import build_model
    s = build_model(example_aircraft(), "ground", V=10.0).system()
    assert np.any(s.D) and not np.any(s.input_delays)
    st = DiscreteStepper(s, PHYS)
    src = [PHYS.index(n) for n in s.input_source]
    for k in range(6):
        u = [0.0, 0.01 * np.sin(0.7 * k), -0.02 * np.cos(0.3 * k)]
        y = st.outputs(u)
        want = s.C @ st.x + s.D @ np.array([u[j] for j in src])
        assert np.allclose(y, want, rtol=1e-13, atol=1e-13 * np.abs(want).max()), k
        st.step(u, 0.01)
