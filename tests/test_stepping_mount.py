"""Live mount parameters in the stepper (epw_mmae.stepping with MountTerms).

Reference: the exact zero-order-hold response with the parameters held over
each step, re-discretised (scipy ``expm``) at every step where they change,
from the model's own ``system()``; the stepper's low-rank correction and
re-discretisations must follow it to 1e-4 of each output's peak.

The full set (5 s at 1 ms steps for every scenario) takes several minutes:
``EPW_SLOW_TESTS=1 python -m pytest tests/test_stepping_mount.py``; by default
the 1 ms runs of the scenarios that change every step cover the first 1.2 s
(the whole change happens within 2 s, the parts that test the correction).
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from epw_mmae import interface, stepping
from epw_mmae.aircraft import example_aircraft
from epw_mmae.statespace import build_model, mount_inputs
from epw_mmae.stepping import DiscreteStepper

SLOW = os.environ.get("EPW_SLOW_TESTS") == "1"
PHYS = interface.PHYSICAL_INPUTS


@pytest.fixture(scope="module")
def model():
    return build_model(example_aircraft(), "flight", V=100.0, rho=1.225)


def schedule(kind, names, p0):
    """p(t) of the issue's three scenarios."""
    def p_at(t):
        p = p0.copy()
        if kind == "d_d4 sine":        # outer d_d4 between its value and 10x over 2 s
            i = names.index("outer.d_d4")
            p[i] = p0[i] * (1.0 + 4.5 * (1.0 - np.cos(2 * np.pi * min(t, 2.0) / 2.0)))
        elif kind == "b_d4 drop":      # outer b_d4 /10 at t = 1 s
            i = names.index("outer.b_d4")
            p[i] = p0[i] / 10.0 if t >= 1.0 - 1e-12 else p0[i]
        elif kind == "H_p ramp":       # outer H_p from 0 to nominal over 2 s
            i = names.index("outer.H_p")
            p[i] = p0[i] * min(t / 2.0, 1.0)
        return p
    return p_at


def run_pair(model, kind, h, T):
    engines = model.aircraft.engine_names
    terms = model.mount_terms()
    names = list(terms.names)
    p_at = schedule(kind, names, terms.p_ref.copy())
    n = round(T / h)
    t = np.arange(n + 1) * h
    w = np.where(t < 0.5, 5.0 * (1 - np.cos(2 * np.pi * t / 0.5)), 0.0)   # 1-cos gust, 10 m/s

    def system(p):
        return model.system(mount_inputs(p, engines))

    st = DiscreteStepper(model.system(), PHYS, terms=terms, rebuild=system)
    ref = DiscreteStepper(system(p_at(0.0)), PHYS, modal=False)
    ya, yr = [st.outputs([w[0], 0, 0])], [ref.outputs([w[0], 0, 0])]
    last = p_at(0.0)
    for k in range(n):
        p = p_at(t[k])
        st.set_parameters(p)
        st.step([w[k], 0, 0], h)
        if not np.array_equal(p, last):
            ref.set_system(system(p), modal=False)
            last = p
        ref.step([w[k], 0, 0], h)
        ya.append(st.outputs([w[k + 1], 0, 0]))
        yr.append(ref.outputs([w[k + 1], 0, 0]))
    return np.array(ya), np.array(yr), st


CASES = [("d_d4 sine", 0.005, 5.0), ("b_d4 drop", 0.005, 5.0), ("H_p ramp", 0.005, 5.0),
         ("b_d4 drop", 0.001, 5.0),
         ("d_d4 sine", 0.001, 5.0 if SLOW else 1.2), ("H_p ramp", 0.001, 5.0 if SLOW else 1.2)]


@pytest.mark.parametrize("kind,h,T", CASES, ids=[f"{k}-{h * 1e3:g}ms-{T:g}s" for k, h, T in CASES])
def test_live_mount_follows_the_exact_response(model, kind, h, T):
    ya, yr, st = run_pair(model, kind, h, T)
    peak = np.maximum(np.abs(yr).max(axis=0), 1e-300)
    err = (np.abs(ya - yr) / peak).max(axis=0)
    worst = int(np.argmax(err))
    assert err.max() <= 1e-4, f"{err.max():.3g} of the peak of {model.output_names[worst]}"
    # the correction carried most steps: far fewer exact re-discretisations than steps
    assert st.n_rediscretisations < 0.1 * (T / h)


def test_mount_terms_are_the_affine_structure_of_system(model):
    """A(p) and C(p) from the terms equal system(p) for a random mount; B
    and D do not depend on it."""
    engines = model.aircraft.engine_names
    t = model.mount_terms()
    s0 = model.system()
    p = t.p_ref * np.random.default_rng(0).uniform(0.1, 3.0, t.p_ref.size)
    s1 = model.system(mount_inputs(p, engines))
    dp = (p - t.p_ref)[t.column_param]
    np.testing.assert_allclose(s0.A + (t.E * dp) @ t.F.T, s1.A, rtol=0,
                               atol=1e-12 * np.abs(s1.A).max())
    np.testing.assert_allclose(s0.C + (t.Ec * dp) @ t.F.T, s1.C, rtol=0,
                               atol=1e-12 * np.abs(s1.C).max())
    np.testing.assert_array_equal(s0.B, s1.B)
    np.testing.assert_array_equal(s0.D, s1.D)


@pytest.mark.parametrize("factor", [100.0, 0.01])
def test_a_jump_of_a_hundred_times_is_stable_and_exact(model, factor):
    """Every bond's stiffness and damping ×100 (or /100) in one step: the
    stepper discretises exactly at once (no spurious growth), equal to the
    exact response."""
    engines = model.aircraft.engine_names
    terms = model.mount_terms()

    def system(p):
        return model.system(mount_inputs(p, engines))
    st = DiscreteStepper(model.system(), PHYS, terms=terms, rebuild=system)
    p1 = terms.p_ref.copy()
    for e in range(len(engines)):
        p1[13 * e:13 * e + 12] *= factor
    ref = DiscreteStepper(model.system(), PHYS, modal=False)
    h = 0.01
    ya, yr = [], []
    for k in range(200):
        if k == 20:
            st.set_parameters(p1)
            ref.set_system(system(p1), modal=False)
        u = [3.0 if k < 40 else 0.0, 0.0, 0.0]
        st.step(u, h)
        ref.step(u, h)
        ya.append(st.outputs(u))
        yr.append(ref.outputs(u))
    ya, yr = np.array(ya), np.array(yr)
    assert np.isfinite(ya).all()
    peak = np.maximum(np.abs(yr).max(axis=0), 1e-300)
    assert (np.abs(ya - yr) / peak).max() <= 1e-9
    assert st.n_rediscretisations == 1


def test_small_changes_are_corrected_without_rediscretising(model):
    """A mount input with a new value every step, within a few per cent:
    carried by the correction alone (no matrix exponential per step), and
    close to the exact response."""
    ya, yr, st = run_small(model)
    peak = np.maximum(np.abs(yr).max(axis=0), 1e-300)
    assert (np.abs(ya - yr) / peak).max() <= 1e-4
    assert st.n_rediscretisations <= 2


def run_small(model, n=300, h=0.01):
    engines = model.aircraft.engine_names
    terms = model.mount_terms()
    names = list(terms.names)
    i = names.index("outer.d_d4")

    def system(p):
        return model.system(mount_inputs(p, engines))
    st = DiscreteStepper(model.system(), PHYS, terms=terms, rebuild=system)
    ref = DiscreteStepper(model.system(), PHYS, modal=False)
    ya, yr = [], []
    for k in range(n):
        p = terms.p_ref.copy()
        p[i] *= 1.0 + 0.02 * np.sin(2 * np.pi * 1.5 * k * h)
        st.set_parameters(p)
        ref.set_system(system(p), modal=False)
        u = [2.0 if k < 50 else 0.0, 0.0, 0.0]
        st.step(u, h)
        ref.step(u, h)
        ya.append(st.outputs(u))
        yr.append(ref.outputs(u))
    return np.array(ya), np.array(yr), st


def test_state_round_trip_with_live_parameters(model):
    engines = model.aircraft.engine_names
    terms = model.mount_terms()

    def system(p):
        return model.system(mount_inputs(p, engines))
    st = DiscreteStepper(model.system(), PHYS, terms=terms, rebuild=system)
    p = terms.p_ref.copy()
    for k in range(30):
        p[9] = terms.p_ref[9] * (1 + 0.01 * k)
        st.set_parameters(p)
        st.step([1.0, 0, 0], 0.01)
    saved = st.get_state()
    ya = []
    for k in range(30):
        st.set_parameters(p * (1 + 0.001 * k))
        st.step([0.5, 0, 0], 0.01)
        ya.append(st.outputs([0.5, 0, 0]))
    st.set_state(saved)
    yb = []
    for k in range(30):
        st.set_parameters(p * (1 + 0.001 * k))
        st.step([0.5, 0, 0], 0.01)
        yb.append(st.outputs([0.5, 0, 0]))
    np.testing.assert_array_equal(np.array(ya), np.array(yb))
    assert stepping.STATE_VERSION == saved["version"]


def test_incremental_parameter_bookkeeping_equals_the_full_one(model):
    """set_parameters updates p − p_ref for the parameters that changed
    alone; after any sequence of changes (one, several, back to the
    reference, across a re-discretisation) the correction's inputs are the
    ones a full recomputation gives: the changed columns, their Δp, whether
    a correction is live, and the largest relative change."""
    engines = model.aircraft.engine_names
    terms = model.mount_terms()

    def system(p):
        return model.system(mount_inputs(p, engines))
    st = DiscreteStepper(model.system(), PHYS, terms=terms, rebuild=system)
    rng = np.random.default_rng(7)
    p = terms.p_ref.copy()
    P = p.size
    checked = 0
    for k in range(120):
        if k % 17 == 16:
            p = terms.p_ref.copy()                       # all back to the reference
        else:
            for i in rng.choice(P, size=int(rng.integers(1, 4)), replace=False):
                p[i] = terms.p_ref[i] * (1.0 + 0.4 * rng.uniform(-1.0, 1.0))
        st.set_parameters(p)
        got = (st._act_key, st._dp_a.tolist(), st._live, st._rel)
        st._dp_changed()                                  # the full recomputation
        want = (st._act_key, st._dp_a.tolist(), st._live, st._rel)
        assert got == want, k
        checked += st._live
        if k % 5 == 4:
            st.step([0.5, 0.0, 0.0], 0.01)               # a change > 25 % re-discretises
    assert checked > 50 and st.n_rediscretisations > 0


def slow_sine(model):
    """outer.d_d4 on a sine of ±30 % (0.5 Hz) with a gust, at h = 0.01 s:
    every few hundred steps the value has moved 25 % from its reference and
    is re-discretised.  Returns a new stepper of the mount's terms and
    ``at(k) -> (p, u)``, the mount and the physical inputs of step k."""
    engines = model.aircraft.engine_names
    terms = model.mount_terms()
    i = list(terms.names).index("outer.d_d4")

    def system(p):
        return model.system(mount_inputs(p, engines))

    def at(k):
        p = terms.p_ref.copy()
        p[i] *= 1.0 + 0.3 * np.sin(2 * np.pi * 0.5 * k * 0.01)
        return p, [2.0 * np.sin(2 * np.pi * 1.7 * k * 0.01), 0.0, 0.0]
    return DiscreteStepper(model.system(), PHYS, terms=terms, rebuild=system), at


def run_from(st, at, k0, n):
    """Steps k0 .. n-1 of ``at`` on ``st``: the outputs after each."""
    y = []
    for k in range(k0, n):
        p, u = at(k)
        st.set_parameters(p)
        st.step(u, 0.01)
        y.append(st.outputs(u))
    return np.array(y)


def test_moved_parameters_hold_integrals_come_with_the_discretisation(model):
    """At a re-discretised mount the hold integrals of the parameters that
    moved from the start are computed with Φ and Γ, in one exponential: the
    slow sine computes no exponential of its own for them after the first,
    and steps as the separate exponentials do (the hold integrals each in an
    exponential of their own, as before) to round-off (1e-12 of each
    output's peak)."""
    st, at = slow_sine(model)
    y = run_from(st, at, 0, 800)
    st_sep, _ = slow_sine(model)
    st_sep._moved_columns = lambda: ()
    y_sep = run_from(st_sep, at, 0, 800)
    assert st.n_rediscretisations >= 3
    assert st.n_rediscretisations == st_sep.n_rediscretisations
    assert st.n_hold_integrals == 1                       # the start's, before any move
    assert st_sep.n_hold_integrals == st_sep.n_rediscretisations + 1
    peak = np.maximum(np.abs(y_sep).max(axis=0), 1e-300)
    assert np.abs(y_sep).max() > 0.0
    assert (np.abs(y - y_sep) / peak).max() <= 1e-12


def test_a_fresh_stepper_continues_a_re_discretised_state_to_the_bit(model):
    """A state saved after re-discretisations (its reference mount moved,
    the discretisation and its hold integrals made together), restored
    into a new stepper, continues with the same bits: which hold integrals
    come with a discretisation depends on the reference mount alone."""
    n, k0 = 800, 500
    st, at = slow_sine(model)
    run_from(st, at, 0, k0)
    saved = st.get_state()
    y = run_from(st, at, k0, n)
    assert st.n_rediscretisations >= 3
    assert not np.array_equal(saved["p_ref"], model.mount_terms().p_ref)
    fresh, _ = slow_sine(model)
    fresh.set_state(saved)
    np.testing.assert_array_equal(run_from(fresh, at, k0, n), y)
