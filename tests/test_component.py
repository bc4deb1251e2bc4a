"""The FMU's behaviour without FMI (epw_mmae.component), and the output and
parameter selection the FMU builds on (LinearSystem.select_outputs,
MountTerms.select).  The FMU as shipped is tested in test_fmu.py."""

from __future__ import annotations

import math

import numpy as np
import pytest
from epw_mmae import component, interface
from epw_mmae import statespace as ss
from epw_mmae.aircraft import example_aircraft
from epw_mmae.fmu_state import decode_state, encode_state


class Log(list):
    def __call__(self, level, msg):
        self.append((level, msg))

    def levels(self):
        return [lv for lv, _ in self]


@pytest.fixture(scope="module")
def running():
    """A component initialised at the example's defaults (flight, 100 m/s)."""
    log = Log()
    c = component.Component(log)
    c.enter_initialization()
    c.exit_initialization()
    assert c.phase == "run", log
    return c, log


def vr(c, name):
    return c.index[name]


def test_select_outputs_reorders_rows_and_names():
    model = ss.build_model(example_aircraft(), case="ground", V=10.0, rho=1.225, n_modes=4)
    full = model.system()
    names = [full.output_names[5], full.output_names[0], full.output_names[17]]
    sel = full.select_outputs(names)
    assert sel.output_names == tuple(names)
    np.testing.assert_array_equal(sel.C, full.C[[5, 0, 17]])
    np.testing.assert_array_equal(sel.D, full.D[[5, 0, 17]])
    assert sel.output_units == tuple(full.output_units[i] for i in (5, 0, 17))
    assert sel.A is full.A
    with pytest.raises(KeyError, match="nope"):
        full.select_outputs(["nope", names[0]])


def test_mount_terms_select_permutes_parameters_consistently():
    """A(p) from the selected terms in the new parameter order equals A(p)
    from the original terms: the permutation of p, p_ref, floor and the
    column map agree."""
    model = ss.build_model(example_aircraft(), case="ground", V=10.0, rho=1.225, n_modes=4)
    t = model.mount_terms()
    order = tuple(reversed(t.names))
    rows = [3, 1]
    s = t.select(rows, order)
    rng = np.random.default_rng(1)
    dp = rng.normal(size=len(t.names)) * t.floor
    dp_new = dp[[t.names.index(n) for n in order]]
    A_old = t.E @ np.diag(dp[t.column_param]) @ t.F.T
    A_new = s.E @ np.diag(dp_new[s.column_param]) @ s.F.T
    np.testing.assert_allclose(A_new, A_old, rtol=0, atol=1e-12 * np.abs(A_old).max())
    np.testing.assert_array_equal(s.Ec, t.Ec[rows])
    np.testing.assert_array_equal(s.floor, t.floor[[t.names.index(n) for n in order]])


def test_outputs_are_zero_at_rest_and_follow_a_gust(running):
    c, _log = running
    out = list(range(c.out_vr0, c.out_vr0 + c.n_out))
    assert c.get(out, "Real") == [0.0] * c.n_out
    c.set([vr(c, "gust.w_y")], [5.0], "Real")
    for k in range(60):       # the gust reaches the wing about 0.3 s after the nose
        assert c.do_step(0.01 * k, 0.01)
    y = np.array(c.get(out, "Real"))
    assert np.isfinite(y).all() and np.abs(y).max() > 0.0
    assert c.stepper.t == pytest.approx(0.6)


def test_a_parameter_after_initialisation_is_refused(running):
    c, log = running
    n = len(log)
    c.set([vr(c, "V")], [150.0], "Real")
    assert c.values[vr(c, "V")] == 100.0
    assert log[n][0] == component.ERROR and "fixed parameter" in log[n][1]


def test_wrong_value_references_and_types(running):
    c, log = running
    n = len(log)
    assert all(math.isnan(v) for v in c.get([10 ** 6], "Real"))
    assert c.get([vr(c, "n_modes")], "Real") != c.get([vr(c, "n_modes")], "Integer")
    assert "is Integer, not Real" in log[-1][1]
    assert "not a variable of this FMU" in log[n][1]


def test_out_of_range_mount_input_discards_the_step_naming_it(running):
    c, log = running
    t = c.stepper.t
    k = vr(c, "outer.d_d4")
    old = c.values[k]
    c.set([k], [-1.0], "Real")
    assert not c.do_step(t, 0.01)
    assert log[-1][0] == component.DISCARD and "outer.d_d4 = -1.0" in log[-1][1]
    assert c.stepper.t == t
    c.set([k], [old], "Real")
    assert c.do_step(t, 0.01)


def test_physical_inputs_out_of_range_discard_whichever_way_they_were_set(running):
    """The step refuses a physical input outside its range or NaN, naming
    each, whether it was set through a value-reference list seen before (the
    cached set plan, which checks the range when the value is set) or a new
    one, and steps again once every input is back in range; a state holding
    a NaN input restores that refusal."""
    c, log = running
    gust, nose = vr(c, "gust.w_y"), vr(c, "runway.h_nose")
    both = [gust, nose]
    c.set(both, [0.0, 0.0], "Real")          # a plan for the pair, and for each alone
    c.set([gust], [0.0], "Real")
    c.set([nose], [0.0], "Real")
    t = c.stepper.t
    for vrs, values, named in (
            ([gust], [math.nan], ["gust.w_y = nan"]),
            ([gust], [150.0], ["gust.w_y = 150.0"]),
            (both, [-101.0, 11.0], ["gust.w_y = -101.0", "runway.h_nose = 11.0"]),
            ([nose, gust], [math.inf, 1.0], ["runway.h_nose = inf"]),   # a new list: no plan
    ):
        c.set(vrs, values, "Real")
        assert not c.do_step(t, 0.01)
        level, msg = log[-1]
        assert level == component.DISCARD and all(n in msg for n in named), msg
        assert c.stepper.t == t
        if len(named) == 1:
            assert "gust.w_y" not in msg or "runway.h_nose" not in msg
        c.set([gust], [1.0], "Real")         # one back in range: the other still refuses
        if vrs != [gust]:
            assert not c.do_step(t, 0.01)
        c.set(both, [1.0, 0.0], "Real")
        assert c.do_step(t, 0.01), log[-1]
        t = c.stepper.t
    c.set([gust], [math.nan], "Real")
    saved = c.state()
    c.set([gust], [0.0], "Real")
    assert c.do_step(t, 0.01)
    c.restore(saved)
    t = c.stepper.t
    assert not c.do_step(t, 0.01)
    assert log[-1][0] == component.DISCARD and "gust.w_y = nan" in log[-1][1]
    c.set([gust], [0.0], "Real")
    assert c.do_step(t, 0.01)


def test_state_round_trip_through_bytes_is_exact(running):
    c, _log = running
    out = list(range(c.out_vr0, c.out_vr0 + c.n_out))
    saved = decode_state(encode_state(c.state()))
    c.set([vr(c, "gust.w_y")], [3.0], "Real")
    c.do_step(c.stepper.t, 0.01)
    y_a = c.get(out, "Real")
    c.restore(saved)
    c.set([vr(c, "gust.w_y")], [3.0], "Real")
    c.do_step(c.stepper.t, 0.01)
    assert c.get(out, "Real") == y_a


def test_a_broken_state_is_refused_and_nothing_changes(running):
    c, log = running
    tree = c.state()
    t = c.stepper.t
    bad = dict(tree, values=tree["values"][:-1])
    c.restore(bad)
    assert log[-1][0] == component.ERROR and "variable values" in log[-1][1]
    bad = dict(tree, fingerprint="0" * 64)
    c.restore(bad)
    assert "another model" in log[-1][1]
    assert c.stepper.t == t and c.phase == "run"


def test_configure_collects_every_parameter_problem():
    params = {v.name: v.start for v in interface.fmu_variables(example_aircraft())
              if v.causality == "parameter"}
    params.update(V=1e-3, rho=-1.0, n_modes=0)
    mount = [1.0] * 26
    mount[3] = math.nan
    with pytest.raises(component.ConfigurationError) as e:
        component.configure(params, mount)
    text = "; ".join(e.value.problems)
    for what in ("V", "rho", "n_modes", "outer.b_d4"):
        assert what in text, text


def test_failed_initialisation_is_an_error_phase():
    log = Log()
    c = component.Component(log)
    c.set([c.index["aircraft"]], ["/nonexistent/file.toml"], "String")
    c.enter_initialization()
    c.exit_initialization()
    assert c.phase == "error" and component.ERROR in log.levels()
    assert not c.do_step(0.0, 0.01)
    assert "cannot step" in log[-1][1] and "/nonexistent/file.toml" in log[-1][1]


def test_a_state_before_initialisation_round_trips_and_a_running_one_stays_strict(running):
    """The calculated parameters (the modes) have no value before
    exitInitializationMode: a state of an instantiated or initialising
    component restores; a running state without them is refused."""
    log = Log()
    c = component.Component(log)
    s0 = decode_state(encode_state(c.state()))
    c.enter_initialization()
    s1 = decode_state(encode_state(c.state()))
    c.restore(s0)
    assert c.phase == "instantiated" and not log
    c.restore(s1)
    assert c.phase == "initialisation" and not log
    rc, _ = running
    tree = rc.state()
    bad = dict(tree, values=list(tree["values"]))
    bad["values"][rc._calc_vr[0]] = None
    assert rc.check_state(bad) == [f"{rc.variables[rc._calc_vr[0]].name}: None is not a Real"]
    half = dict(s0, values=list(s0["values"]))
    half["values"][c._calc_vr[0]] = 1.0
    assert len(c.check_state(half)) == len(c._calc_vr) - 1


def test_a_running_state_restores_exactly_into_a_fresh_component(running):
    """At h = 0.02 s the example's stepper leaves the modal form (dense
    fallback); a fresh component (initialised or not) restoring that state
    must leave it too, not carry the state through the modal basis and back:
    the continuation is bitwise the same."""
    def make(init):
        c = component.Component(Log())
        if init:
            c.enter_initialization()
            c.exit_initialization()
        return c

    def run(c, t, n=30):
        ys = []
        for k in range(n):
            c.set([vr(c, "gust.w_y")], [float(k % 3) - 1.0], "Real")
            assert c.do_step(t, 0.02)
            t += 0.02
            ys.append(c.get(out, "Real"))
        return ys

    a = make(True)
    out = list(range(a.out_vr0, a.out_vr0 + a.n_out))
    t = 0.0
    for k in range(25):
        a.set([vr(a, "gust.w_y")], [0.5 * (k % 4)], "Real")
        assert a.do_step(t, 0.02)
        t += 0.02
    saved = decode_state(encode_state(a.state()))
    assert saved["stepper"]["kind"] == "dense"
    y = run(a, t)
    assert max(abs(v) for row in y for v in row) > 0.0
    for init in (False, True):
        b = make(init)
        b.restore(saved)
        assert run(b, t) == y, init


def test_slow_steps_are_said_once_per_cause():
    """The DefaultExperiment's step size is discretised in the initialisation
    (the first step at it is a plain one); a step size new later, and a mount
    change that re-discretises, are each said once, as a note (the step
    succeeds) naming the cost in ms; later ones, and the first step of a
    run at another step size, say nothing."""
    log = Log()
    c = component.Component(log)
    c.enter_initialization()
    c.exit_initialization()
    st = c.stepper
    assert st.n_discretisations == 1
    assert c.do_step(0.0, component.DEFAULT_STEP)
    assert st.n_discretisations == 1 and st.last_work is None
    t = component.DEFAULT_STEP
    for h in (0.02, 0.005, 0.0123):
        assert c.do_step(t, h)
        t += h
    notes = [m for lv, m in log if lv == component.INFO]
    assert len(notes) == 1 and "step size h = 0.02 s is new" in notes[0], notes
    assert " ms (wall time) discretising" in notes[0] and "said once" in notes[0]
    i = vr(c, "outer.b_d1")
    for v in (1e12, 0.0):
        c.set([i], [v], "Real")
        assert c.do_step(t, 0.01)
        t += 0.01
    notes = [m for lv, m in log if lv == component.INFO]
    assert len(notes) == 2 and "the mount inputs changed" in notes[1], notes
    assert component.WARNING not in log.levels() and component.ERROR not in log.levels()
    # a new run (reset) may say it again; its first step says nothing
    c.reset()
    c.enter_initialization()
    c.exit_initialization()
    assert c.do_step(0.0, 0.005)
    assert [m for lv, m in log if lv == component.INFO] == notes
    assert c.do_step(0.005, 0.02)
    assert len([m for lv, m in log if lv == component.INFO]) == 3


@pytest.mark.parametrize("t0", [0.0, 1.0e6])
def test_a_communication_point_off_the_fmu_time_is_warned_once(t0):
    """doStep at a currentCommunicationPoint more than 1e-9 max(1, |t|) s
    from the end of the previous step warns once and steps on from the
    FMU's own time; within that tolerance (a host's rounding) nothing is
    said.  At t = 1e6 s the tolerance is 1e-3 s: an offset of 1e-6 s, over
    the 1e-9 s below which the step is not compared further, still says
    nothing."""
    log = Log()
    c = component.Component(log)
    c.setup_experiment(t0)
    c.enter_initialization()
    c.exit_initialization()
    st, h = c.stepper, 0.01
    assert c.do_step(t0, h)
    assert c.do_step(st.t + 0.5e-9 * max(1.0, abs(t0)), h)
    assert c.do_step(st.t - 0.5e-9 * max(1.0, abs(t0)), h)
    if t0:
        assert c.do_step(st.t + 1e-6, h)
    assert component.WARNING not in log.levels(), log
    t_fmu = st.t
    assert c.do_step(t_fmu + 3e-9 * max(1.0, abs(t0)), h)
    warnings = [m for lv, m in log if lv == component.WARNING]
    assert len(warnings) == 1 and "is not the end of the previous step" in warnings[0]
    assert repr(t_fmu) in warnings[0] and st.t == t_fmu + h
    assert c.do_step(st.t + 1.0, h)                    # said once
    assert len([m for lv, m in log if lv == component.WARNING]) == 1


def test_a_mount_input_set_to_its_value_every_step_is_no_change():
    """A host that sets every input at every step (the harness's runs do)
    hands the mount its own value: the stepper's parameters are not touched
    and the outputs are those of a run that never sets it; a refused value
    set again is refused again, and the value that was there before is taken
    back."""
    def make():
        c = component.Component(Log())
        c.enter_initialization()
        c.exit_initialization()
        return c
    a, b = make(), make()
    k, g = vr(a, "outer.d_d4"), vr(a, "gust.w_y")
    d4 = a.values[k]
    out = list(range(a.out_vr0, a.out_vr0 + 8))
    # the first set of these inputs makes the set plan (the general path marks
    # every mount input it sets); from then on the plan's path
    a.set([g, k], [0.0, d4], "Real")
    b.set([g], [0.0], "Real")
    assert a.do_step(0.0, 0.01) and b.do_step(0.0, 0.01)
    calls = []
    original = a.stepper.set_parameters
    a.stepper.set_parameters = lambda p: (calls.append(1), original(p))
    t = 0.01
    for i in range(20):
        a.set([g, k], [math.sin(0.3 * i), d4], "Real")
        b.set([g], [math.sin(0.3 * i)], "Real")
        assert a.do_step(t, 0.01) and b.do_step(t, 0.01)
        t += 0.01
        assert a.get(out, "Real") == b.get(out, "Real")
    assert calls == []
    for _ in range(2):
        a.set([g, k], [0.0, -1.0], "Real")
        assert not a.do_step(t, 0.01)
    a.set([g, k], [0.0, d4], "Real")
    assert a.do_step(t, 0.01)
    assert calls == [1]
