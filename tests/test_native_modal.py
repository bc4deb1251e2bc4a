"""The native core's modal step (issue 23, item 1).

At the export mount the core steps in the modal coordinates its blob
carries (``discretise.integrator_split_form``: A's real eigenbasis with the
pure integrators, the states whose column of A is exactly zero, split off
and integrated exactly).  The issue admits the form at 1e-8 of each
output's peak against the dense exact zero-order hold, over >= 10^4 steps
of random inputs and over the gust and mount-change scenarios, at 1 ms and
5 ms; the core checks it at every new step size and steps dense where it
misses.  A small mount change is corrected in the modal coordinates; an
exact re-discretisation at a new mount leaves the form for the dense one
(the form is the export mount's).  Compared here against the same core on the blob without
the form (the dense steps of ``test_native_core.py``, which match the
Python stepper).
"""

from __future__ import annotations

import dataclasses
import zlib

import numpy as np
import pytest
import test_native_core
from epw_mmae import discretise, native_blob
from test_native_core import (
    EPW_ERROR,
    EPW_OK,
    PHYS,
    Core,
    Model,
    gust,
    issue19_schedule,
    modal_blob,
    parse_status,
)

BAR = 1e-8     # issue 23: each output within this fraction of its peak

# the core library and the example's models: test_native_core's fixtures
lib = test_native_core.lib
flight = test_native_core.flight
ground = test_native_core.ground


@pytest.fixture(scope="module")
def form(flight):
    s = flight.system
    return discretise.integrator_split_form(s.A, s.B, s.C)


@pytest.fixture(scope="module")
def mblob(flight, form):
    return modal_blob(flight, form)


def _run(core, schedule):
    """Outputs after each (u, h[, mount]) of ``schedule``, and whether the
    core was modal after each step."""
    ys, modal = [], []
    for item in schedule:
        u, h = item[0], item[1]
        if len(item) > 2 and item[2] is not None:
            core.set_mount(item[2])
        assert core.step(u, h) == EPW_OK, core.message
        ys.append(core.outputs(u))
        modal.append(core.modal)
    return np.array(ys), np.array(modal)


def _worst(y, ref) -> float:
    """Largest |y - ref| over each output's peak |ref| (outputs that stay 0
    must be 0)."""
    peak = np.abs(ref).max(axis=0)
    err = np.abs(y - ref).max(axis=0)
    assert np.all(err[peak == 0.0] == 0.0)
    return float((err[peak > 0] / peak[peak > 0]).max())


# --------------------------------------------------------------------------
# the form itself
# --------------------------------------------------------------------------


def test_the_split_form_is_a_similarity_of_A(flight, form):
    """Pm and Pmi are inverses; Pmi A Pm is the real block diagonal of the
    roots with the integrators' rows [Rs | 0]; Bs = Pmi B and Cs = C Pm.
    The integrators are exactly the states whose column of A is zero (the
    example in flight: the plunge displacement alone)."""
    A, B, C = (np.asarray(getattr(flight.system, k)) for k in "ABC")
    n = A.shape[0]
    J = list(form.integrators)
    assert J == [j for j in range(n) if not np.any(A[:, j])] and len(J) == 1
    np.testing.assert_allclose(form.Pm @ form.Pmi, np.eye(n), atol=1e-9)
    S = form.Pmi @ A @ form.Pm
    np_, nr, ni = form.lam_c.size, form.lam_r.size, len(J)
    D = np.zeros((n, n))
    for i, lam in enumerate(form.lam_c):
        D[2 * i:2 * i + 2, 2 * i:2 * i + 2] = [[lam.real, -lam.imag], [lam.imag, lam.real]]
    D[range(2 * np_, 2 * np_ + nr), range(2 * np_, 2 * np_ + nr)] = form.lam_r
    D[n - ni:, :n - ni] = form.Rs
    scale = np.abs(A).max()
    assert np.abs(S - D).max() <= 1e-9 * scale
    np.testing.assert_allclose(form.Bs, form.Pmi @ B, atol=1e-9 * np.abs(form.Bs).max())
    np.testing.assert_allclose(form.Cs, C @ form.Pm, rtol=0, atol=1e-12 * np.abs(form.Cs).max())


def test_blob_carries_the_form(flight, form, mblob, lib):
    """parse_blob gives the form's arrays back to the bit; the C reader takes
    the blob, and refuses one whose sizes do not add up to n (named)."""
    d = native_blob.parse_blob(mblob)["modal"]
    np.testing.assert_array_equal(d["lam_re"], form.lam_c.real)
    np.testing.assert_array_equal(d["lam_im"], form.lam_c.imag)
    for k in ("lam_r", "Pm", "Pmi", "Bs", "Rs", "Cs"):
        np.testing.assert_array_equal(d[k], getattr(form, k))
    assert native_blob.parse_blob(flight.blob)["modal"] is None
    assert parse_status(lib, mblob)[0] == EPW_OK
    bad = dataclasses.replace(form, Rs=form.Rs[:, :-1])
    with pytest.raises(ValueError, match="modal.Rs: shape"):
        modal_blob(flight, bad)
    # the sizes at the end of the integer section: one pair fewer
    fb, ib = np.frombuffer(mblob[48:64], "<u8")
    b = bytearray(mblob)
    off = 128 + int(fb) + int(ib) - 12
    b[off:off + 4] = np.array([form.lam_c.size - 1], "<i4").tobytes()
    b[80:84] = np.array([zlib.crc32(bytes(b[128:]))], "<u4").tobytes()
    b[84:88] = np.array([zlib.crc32(bytes(b[:84]))], "<u4").tobytes()
    rc, msg, got = parse_status(lib, bytes(b))
    assert rc == EPW_ERROR and not got and "modal form of" in msg, msg


# --------------------------------------------------------------------------
# accuracy against the dense form
# --------------------------------------------------------------------------


@pytest.mark.parametrize("case", ["flight", "ground"])
@pytest.mark.parametrize("h", [0.001, 0.005])
def test_random_inputs_within_the_bar(flight, ground, mblob, lib, case, h):
    """10^4 steps of random physical inputs (in flight; and on the runway,
    the taxi case, whose form has no integrator): every output within 1e-8
    of its peak of the dense core's (measured 3e-11 to 4e-11 in flight), the
    core modal throughout, and its state x (in the system's coordinates)
    the dense one's to round-off."""
    fm = flight if case == "flight" else ground
    blob = mblob if case == "flight" else modal_blob(ground)
    rng = np.random.default_rng(23)
    sched = [(u, h) for u in rng.normal(size=(10_000, len(PHYS)))]
    dense, modal = Core(Model(lib, fm.blob)), Core(Model(lib, blob))
    yd, md = _run(dense, sched)
    ym, mm = _run(modal, sched)
    assert mm.all() and not md.any()
    worst = _worst(ym, yd)
    print(f"{case}, h = {h}: worst output error {worst:.2e} of its peak")
    assert worst <= BAR
    assert np.abs(modal.x - dense.x).max() <= 1e-9 * np.abs(dense.x).max()


@pytest.mark.parametrize("h", [0.001, 0.005])
def test_gust_within_the_bar(flight, mblob, lib, h):
    """A 1-cos gust and 4 s of free response after it."""
    sched = gust(int(4.5 / h), h)
    yd, _ = _run(Core(Model(lib, flight.blob)), sched)
    ym, mm = _run(Core(Model(lib, mblob)), sched)
    assert mm.all()
    worst = _worst(ym, yd)
    print(f"h = {h}: worst output error {worst:.2e} of its peak")
    assert worst <= BAR


def test_mount_jumps_leave_for_the_dense_form(flight, mblob, lib):
    """Issue 19's schedule (four step sizes, mount jumps to extreme values and
    small changes): modal up to the first jump (an exact re-discretisation at
    the new mount), dense from it on, every output within the bar of the
    dense core's; a reset starts modal again and repeats the run to the
    bit."""
    sched = issue19_schedule(flight, n=200)
    first = next(k for k, item in enumerate(sched) if item[2] is not None)
    yd, _ = _run(Core(Model(lib, flight.blob)), sched)
    core = Core(Model(lib, mblob))
    ym, mm = _run(core, sched)
    assert mm[:first].all() and not mm[first:].any()
    assert _worst(ym, yd) <= BAR
    core.reset(0.0)
    assert core.modal
    ym2, _ = _run(core, sched)
    np.testing.assert_array_equal(ym2, ym)


def _mount_sine(fm, n, h, amp=0.05, f_hz=1.3, name="outer.d_d4", seed=4):
    """(u, h, mount) with ``name`` on a sine of ±amp about its export value
    [1] at f_hz, new every step, and a random gust."""
    rng = np.random.default_rng(seed)
    j = list(fm.mount_names).index(name)
    p0 = np.array(fm.terms.p_ref, float)
    out = []
    for k in range(n):
        p = p0.copy()
        p[j] *= 1.0 + amp * np.sin(2 * np.pi * f_hz * k * h)
        out.append(([rng.normal(), 0.0, 0.0], h, p))
    return out


@pytest.mark.parametrize("h", [0.001, 0.005])
def test_a_mount_input_every_step_stays_modal(flight, mblob, lib, h):
    """A damper on a ±5 % sine, new every step, with a random gust: the
    mount correction runs in the modal coordinates (F^T Pm, Pmi E and the
    hold integrals block by block), the core never leaves the form, and
    every output is within the bar of the dense core's (measured about
    3e-11)."""
    sched = _mount_sine(flight, 4000, h)
    dense, modal = Core(Model(lib, flight.blob)), Core(Model(lib, mblob))
    yd, _ = _run(dense, sched)
    ym, mm = _run(modal, sched)
    assert mm.all() and modal.count("rediscretisations") == 0
    assert modal.count("hold_integrals") >= 1
    worst = _worst(ym, yd)
    print(f"h = {h}: worst output error {worst:.2e} of its peak")
    assert worst <= BAR


def test_a_form_that_misses_the_check_gives_the_dense_bits(flight, form, lib):
    """A modal form off by 1e-6 in its roots fails the check at the first
    step size: the core leaves it before its first step and steps to the
    dense core's bits (the check can fail, and the fallback is exact)."""
    off = dataclasses.replace(form, lam_c=form.lam_c * (1 + 1e-6), lam_r=form.lam_r * (1 + 1e-6))
    core = Core(Model(lib, modal_blob(flight, off)))
    assert core.modal
    sched = gust(400, 0.002)
    ym, mm = _run(core, sched)
    yd, _ = _run(Core(Model(lib, flight.blob)), sched)
    assert not mm.any()
    np.testing.assert_array_equal(ym, yd)


# --------------------------------------------------------------------------
# the state
# --------------------------------------------------------------------------


def test_modal_state_round_trip_is_bit_exact(flight, form, mblob, lib):
    """A state saved while modal holds the modal coordinates: a fresh core
    continues it to the bit, modal.  A core of the blob without the form,
    or of a form that differs in one bit (another machine's export of the
    same model), refuses it with a message and is unchanged."""
    sched = gust(600, 0.002)
    a = Core(Model(lib, mblob))
    _run(a, sched[:300])
    assert a.modal
    st = a.save()
    ya, _ = _run(a, sched[300:])
    b = Core(Model(lib, mblob))
    assert b.load(st) == (EPW_OK, "ok")
    assert b.modal
    yb, mb = _run(b, sched[300:])
    np.testing.assert_array_equal(yb, ya)
    assert mb.all()
    dense = Core(Model(lib, flight.blob))
    rc, msg = dense.load(st)
    assert rc == EPW_ERROR and "no modal form" in msg, msg
    Pm = form.Pm.copy()
    Pm[0, 0] = np.nextafter(Pm[0, 0], np.inf)
    other = Core(Model(lib, modal_blob(flight, dataclasses.replace(form, Pm=Pm))))
    rc, msg = other.load(st)
    assert rc == EPW_ERROR and "another export" in msg, msg
    assert other.t == 0.0 and other.modal


def test_state_saved_in_a_mount_correction_continues_modal(flight, mblob, lib):
    """A state saved while the mount correction runs in the modal
    coordinates (p away from the export mount, p_ref at it) continues to
    the bit in a fresh core, still modal."""
    sched = _mount_sine(flight, 600, 0.005)
    a = Core(Model(lib, mblob))
    _run(a, sched[:300])
    st = a.save()
    ya, ma = _run(a, sched[300:])
    b = Core(Model(lib, mblob))
    assert b.load(st) == (EPW_OK, "ok")
    yb, mb = _run(b, sched[300:])
    np.testing.assert_array_equal(yb, ya)
    assert ma.all() and mb.all()
