"""The native core (fmu_src/native/epw_core.c) against epw_mmae.stepping.

The core is compiled at test time (C99, -Wall -Wextra -Werror -pedantic, the
project's flags) and called through ctypes.  Reference: the slave's
DiscreteStepper (fmu_src/EnginePylonWing.py builds it) of the *same*
exported matrices: the model blob is written from the system and mount terms
the slave steps, and the Python side's exact re-discretisations assemble
A(p) = A + E diag(dp) F^T and C(p) from them as the core does.  So the two
differ only by round-off (scipy's expm and BLAS against the core's own), and
every case asserts, per output row over the whole run,

    max |y_c - y_py| <= 1e-9 * peak |y_py|      (exactly equal where the peak is 0).

Run with ``-s`` to see the measured figures (lines starting "AGREE").
"""

from __future__ import annotations

import ctypes
import dataclasses
import hashlib
import math
import os
import shutil
import struct
import subprocess
import zlib
from pathlib import Path

import numpy as np
import pytest
from epw_mmae import component, discretise, interface, native_blob, stepping
from epw_mmae import statespace as ss
from epw_mmae.aircraft import example_aircraft

ROOT = Path(__file__).resolve().parents[1]
NATIVE = ROOT / "fmu_src" / "native"
CFLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-fPIC"]
EPW_OK, EPW_WARNING, EPW_DISCARD, EPW_ERROR = 0, 1, 2, 3
EPW_WORK_STEP_SIZE, EPW_WORK_MOUNT = 1, 2
REL_TOL = 1e-9
PHYS = interface.PHYSICAL_INPUTS


# --------------------------------------------------------------------------
# compiling and calling the core
# --------------------------------------------------------------------------


def _compiler() -> str | None:
    for cc in (os.environ.get("CC"), "gcc", "cc"):
        if cc and shutil.which(cc):
            return cc
    return None


def _compile(out: Path, sources, extra=(), shared=True) -> Path:
    cmd = [_compiler(), *CFLAGS, *extra, *(["-shared"] if shared else []), "-I", str(NATIVE),
           "-o", str(out), *[str(s) for s in sources], "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode:
        raise AssertionError(f"compiling failed:\n{' '.join(cmd)}\n{res.stderr}")
    return out


class Var(ctypes.Structure):
    _fields_ = [("name", ctypes.c_char_p), ("vr", ctypes.c_uint), ("kind", ctypes.c_int),
                ("type", ctypes.c_int), ("index", ctypes.c_int), ("start", ctypes.c_double),
                ("lo", ctypes.c_double), ("hi", ctypes.c_double), ("sstart", ctypes.c_char_p)]


def _load(path: Path) -> ctypes.CDLL:
    L = ctypes.CDLL(str(path))
    vp, sz, cp = ctypes.c_void_p, ctypes.c_size_t, ctypes.c_char_p
    dp = ctypes.POINTER(ctypes.c_double)
    proto = {
        "epw_model_parse": (ctypes.c_int, [cp, sz, ctypes.POINTER(vp), cp, sz]),
        "epw_model_free": (None, [vp]),
        "epw_model_n_states": (sz, [vp]), "epw_model_n_phys": (sz, [vp]),
        "epw_model_n_mount": (sz, [vp]), "epw_model_n_outputs": (sz, [vp]),
        "epw_model_n_vars": (sz, [vp]),
        "epw_model_var": (ctypes.POINTER(Var), [vp, sz]),
        "epw_model_find": (ctypes.POINTER(Var), [vp, ctypes.c_int, ctypes.c_uint]),
        "epw_model_description": (cp, [vp]), "epw_model_fingerprint": (cp, [vp]),
        "epw_model_physical_input": (cp, [vp, sz]), "epw_model_mount_name": (cp, [vp, sz]),
        "epw_core_new": (vp, [vp, ctypes.c_double]), "epw_core_free": (None, [vp]),
        "epw_core_reset": (None, [vp, ctypes.c_double]),
        "epw_core_set_mount": (None, [vp, dp]),
        "epw_core_step": (ctypes.c_int, [vp, dp, ctypes.c_double, cp, sz]),
        "epw_core_outputs": (None, [vp, dp, ctypes.POINTER(ctypes.c_int), sz, dp]),
        "epw_core_time": (ctypes.c_double, [vp]), "epw_core_n_steps": (sz, [vp]),
        "epw_core_n_rediscretisations": (sz, [vp]),
        "epw_core_n_discretisations": (sz, [vp]),
        "epw_core_n_hold_integrals": (sz, [vp]),
        "epw_core_last_work": (ctypes.c_int, [vp, dp]),
        "epw_core_prepare": (ctypes.c_int, [vp, ctypes.c_double, cp, sz]),
        "epw_core_get_x": (None, [vp, dp]),
        "epw_core_modal": (ctypes.c_int, [vp]),
        "epw_core_state_size": (sz, [vp]),
        "epw_core_state_save": (ctypes.c_int, [vp, cp, sz]),
        "epw_core_state_load": (ctypes.c_int, [vp, cp, sz, cp, sz]),
    }
    for name, (res, args) in proto.items():
        f = getattr(L, name)
        f.restype, f.argtypes = res, args
    return L


def _dptr(a: np.ndarray):
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


class Model:
    """A parsed model blob (epw_model)."""

    def __init__(self, L, blob: bytes):
        self.L = L
        self.ptr = ctypes.c_void_p()
        msg = ctypes.create_string_buffer(512)
        rc = L.epw_model_parse(blob, len(blob), ctypes.byref(self.ptr), msg, 512)
        if rc != EPW_OK:
            self.ptr = None
            raise ValueError(msg.value.decode())

    def __del__(self):
        if getattr(self, "ptr", None):
            self.L.epw_model_free(self.ptr)
            self.ptr = None


def parse_status(L, blob: bytes) -> tuple[int, str, bool]:
    """(status, message, output pointer set) of epw_model_parse."""
    ptr = ctypes.c_void_p()
    msg = ctypes.create_string_buffer(512)
    rc = L.epw_model_parse(blob, len(blob), ctypes.byref(ptr), msg, 512)
    got = bool(ptr)
    if ptr:
        L.epw_model_free(ptr)
    return rc, msg.value.decode(), got


class Core:
    """One epw_core over a Model."""

    def __init__(self, model: Model, t0: float = 0.0):
        self.model = model
        self.L = L = model.L
        self.ptr = L.epw_core_new(model.ptr, t0)
        assert self.ptr
        self.n = L.epw_model_n_states(model.ptr)
        self.ny = L.epw_model_n_outputs(model.ptr)
        self.n_phys = L.epw_model_n_phys(model.ptr)
        self._rows = (ctypes.c_int * self.ny)(*range(self.ny))
        self._u = np.zeros(self.n_phys)
        self._y = np.empty(self.ny)
        self._msg = ctypes.create_string_buffer(512)
        self.message = ""

    def __del__(self):
        if getattr(self, "ptr", None):
            self.L.epw_core_free(self.ptr)
            self.ptr = None

    def step(self, u, h: float) -> int:
        self._u[:] = u
        rc = self.L.epw_core_step(self.ptr, _dptr(self._u), float(h), self._msg, 512)
        self.message = self._msg.value.decode() if rc else ""
        return rc

    def outputs(self, u, rows=None) -> np.ndarray:
        self._u[:] = u
        if rows is None:
            self.L.epw_core_outputs(self.ptr, _dptr(self._u), self._rows, self.ny, _dptr(self._y))
            return self._y.copy()
        r = (ctypes.c_int * len(rows))(*rows)
        y = np.empty(len(rows))
        self.L.epw_core_outputs(self.ptr, _dptr(self._u), r, len(rows), _dptr(y))
        return y

    def set_mount(self, p) -> None:
        p = np.ascontiguousarray(p, float)
        self.L.epw_core_set_mount(self.ptr, _dptr(p))

    def work(self) -> tuple[int, float]:
        """(EPW_WORK_* bits, processor seconds) of the last step."""
        secs = ctypes.c_double(-1.0)
        bits = self.L.epw_core_last_work(self.ptr, ctypes.byref(secs))
        return bits, secs.value

    def prepare(self, h: float) -> int:
        rc = self.L.epw_core_prepare(self.ptr, float(h), self._msg, 512)
        self.message = self._msg.value.decode() if rc else ""
        return rc

    def reset(self, t0: float) -> None:
        self.L.epw_core_reset(self.ptr, t0)

    @property
    def x(self) -> np.ndarray:
        x = np.empty(self.n)
        self.L.epw_core_get_x(self.ptr, _dptr(x))
        return x

    @property
    def t(self) -> float:
        return self.L.epw_core_time(self.ptr)

    @property
    def modal(self) -> bool:
        """Whether the core steps in its blob's modal coordinates."""
        return bool(self.L.epw_core_modal(self.ptr))

    def count(self, what: str) -> int:
        return getattr(self.L, f"epw_core_n_{what}")(self.ptr)

    def save(self) -> bytes:
        k = self.L.epw_core_state_size(self.ptr)
        buf = ctypes.create_string_buffer(k)
        assert self.L.epw_core_state_save(self.ptr, buf, k) == EPW_OK
        assert self.L.epw_core_state_save(self.ptr, buf, k - 1) == EPW_ERROR
        return buf.raw

    def load(self, data: bytes) -> tuple[int, str]:
        rc = self.L.epw_core_state_load(self.ptr, data, len(data), self._msg, 512)
        return rc, self._msg.value.decode()


# --------------------------------------------------------------------------
# the state layout (epw_core.c, "the state"), for tests that edit states
# --------------------------------------------------------------------------

STATE_HEADER = 160


def state_fields(data: bytes) -> dict:
    n, n_phys, P, N = struct.unpack_from("<IIII", data, 80)
    off = STATE_HEADER
    out = {"n": n, "n_phys": n_phys, "P": P, "N": N}
    for name, k in (("x", n), ("p", P), ("p_ref", P), ("T", N), ("H", N), ("Hk", N),
                    ("W", n_phys * N), ("S", n_phys * N)):
        out[name] = (off, k)
        off += 8 * k
    assert off + 4 == len(data)
    return out


def with_crc(data: bytes) -> bytes:
    return data[:-4] + struct.pack("<I", zlib.crc32(data[:-4]))


def edit_state(data: bytes, field: str, i: int, value: float) -> bytes:
    off, k = state_fields(data)[field]
    assert 0 <= i < k
    b = bytearray(data)
    struct.pack_into("<d", b, off + 8 * i, value)
    return with_crc(bytes(b))


# --------------------------------------------------------------------------
# the model as the slave builds it
# --------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Sys:
    """The LinearSystem attributes the stepper and the exporter read."""
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    input_source: tuple
    input_delays: np.ndarray


@dataclasses.dataclass(frozen=True)
class FmuModel:
    system: Sys
    terms: object
    variables: tuple
    blob: bytes
    mount_names: tuple


def fmu_variables(defaults, mount_names) -> tuple:
    """The FMU's variables (epw_mmae.interface) as the native table, value
    references in table order."""
    nb = native_blob
    outs = [c.name for c in interface.fmu_outputs()]
    types = {"Real": nb.TYPE_REAL, "Integer": nb.TYPE_INTEGER, "Boolean": nb.TYPE_BOOLEAN,
             "String": nb.TYPE_STRING}
    out = []
    for vr, v in enumerate(interface.fmu_variables(defaults)):
        lo = -math.inf if v.min is None else float(v.min)
        hi = math.inf if v.max is None else float(v.max)
        t = types[v.type]
        if v.causality == "input" and v.name in PHYS:
            kind, index = nb.VAR_INPUT_PHYS, PHYS.index(v.name)
        elif v.causality == "input":
            kind, index = nb.VAR_INPUT_MOUNT, list(mount_names).index(v.name)
        elif v.causality == "output":
            kind, index = nb.VAR_OUTPUT, outs.index(v.name)
        elif v.causality == "calculatedParameter":
            kind, index = nb.VAR_CALCULATED, -1
        else:
            kind, index = nb.VAR_FIXED, -1
        start = 0.0 if v.start is None or t == nb.TYPE_STRING else float(v.start)
        sstart = str(v.start) if t == nb.TYPE_STRING else None
        out.append(nb.NativeVar(v.name, vr, kind, t, index, start, lo, hi, sstart))
    return tuple(out)


def fingerprint(system) -> str:
    h = hashlib.sha256()
    for a in (system.A, system.B, system.C, system.D):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def fmu_model(case: str = "flight", V: float = 100.0, rho: float = 1.225) -> FmuModel:
    """System (FMU output order), mount terms (FMU parameter order), variables
    and blob of the example aircraft, built as the Python FMU builds them
    (``epw_mmae.component.configure``)."""
    ac = example_aircraft()
    mnames = ss.mount_parameter_names(interface.ENGINES)
    variables = fmu_variables(ac, mnames)
    p = [v.start for v in variables if v.kind == native_blob.VAR_INPUT_MOUNT]
    params = {v.name: v.start for v in interface.fmu_variables(ac) if v.causality == "parameter"}
    params.update(V=V, rho=rho, on_ground=(case == "ground"))
    cfg = component.configure(params, p)
    sys0, terms = cfg.system, cfg.terms
    blob = native_blob.model_blob(sys0, terms, variables, fingerprint=fingerprint(sys0),
                                  description=f"example aircraft, {case}, V = {V} m/s")
    return FmuModel(sys0, terms, variables, blob, tuple(mnames))


def affine_rebuild(system, terms):
    """rebuild(p): the system at p assembled from the exported matrices (as
    the core assembles its new reference)."""
    def rebuild(p):
        dp = (np.asarray(p, float) - terms.p_ref)[terms.column_param]
        A = system.A + (terms.E * dp) @ terms.F.T
        C = system.C + (terms.Ec * dp) @ terms.F.T
        return Sys(A, system.B, C, system.D, system.input_source, system.input_delays)
    return rebuild


def python_stepper(fm: FmuModel, **kw) -> stepping.DiscreteStepper:
    """The slave's DiscreteStepper of the same system and terms."""
    return stepping.DiscreteStepper(fm.system, PHYS, terms=fm.terms,
                                    rebuild=affine_rebuild(fm.system, fm.terms), **kw)


def small_system(seed=0, n=6, delays=(0.0, 0.03, 0.05, 0.0)) -> Sys:
    """A stable random system with delayed channels (as tests/test_stepping.py)."""
    import scipy.linalg as la
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n)) * 0.3
    A -= (np.abs(la.eigvals(A).real).max() + 0.5) * np.eye(n)
    A[0, 1], A[1, 0] = 8.0, -8.0
    nu = len(delays)
    sources = tuple(PHYS[0] if j % 2 == 0 else PHYS[2] for j in range(nu))
    return Sys(A, rng.normal(size=(n, nu)), rng.normal(size=(3, n)), rng.normal(size=(3, nu)),
               sources, np.array(delays, float))


def modal_blob(fm: FmuModel, modal=None) -> bytes:
    """The blob of ``fm`` with its modal form (as native_fmu exports it), or
    with the ``modal`` form given."""
    s = fm.system
    form = discretise.integrator_split_form(s.A, s.B, s.C) if modal is None else modal
    assert form is not None
    return native_blob.model_blob(s, fm.terms, fm.variables, fingerprint=fingerprint(s),
                                  description="the example with its modal form", modal=form)


def small_blob(system, terms=None) -> bytes:
    return native_blob.model_blob(system, terms, (), description="a small test system",
                                  fingerprint=fingerprint(system), physical_inputs=PHYS)


# --------------------------------------------------------------------------
# fixtures and comparisons
# --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    if _compiler() is None:
        pytest.skip("no C compiler (gcc or cc, or $CC) to build fmu_src/native/epw_core.c")
    return _load(_compile(tmp_path_factory.mktemp("core") / "libepw_core.so",
                          [NATIVE / "epw_core.c"]))


@pytest.fixture(scope="module")
def flight():
    return fmu_model("flight", V=100.0)


@pytest.fixture(scope="module")
def ground():
    return fmu_model("ground", V=30.0)


def agree(name: str, yc, yp, tol: float = REL_TOL) -> float:
    """Assert max |yc - yp| <= tol * peak |yp| per output row; the largest
    relative error."""
    yc, yp = np.asarray(yc), np.asarray(yp)
    assert yc.shape == yp.shape
    assert np.isfinite(yc).all()
    peak = np.abs(yp).max(axis=0)
    err = np.abs(yc - yp).max(axis=0)
    bad = np.nonzero(err > tol * peak)[0]
    rel = float((err / np.where(peak > 0, peak, 1.0)).max())
    print(f"AGREE {name}: max relative error {rel:.3g} over {yc.shape[0]} points")
    assert bad.size == 0, (f"{name}: rows {bad.tolist()[:8]} differ by "
                           f"{(err[bad] / np.maximum(peak[bad], 1e-300)).max():.3g} of their peak")
    return rel


def lockstep(core: Core, py, schedule, mount=None):
    """Step both with ``schedule``: a list of (u_phys, h); ``mount(k)``: the
    mount vector before step k, or None.  Outputs at every communication
    point."""
    yc, yp = [core.outputs(schedule[0][0])], [py.outputs(schedule[0][0])]
    for k, (u, h) in enumerate(schedule):
        if mount is not None:
            p = mount(k)
            if p is not None:
                core.set_mount(p)
                py.set_parameters(p)
        rc = core.step(u, h)
        assert rc == EPW_OK, core.message
        py.step(u, h)
        u1 = schedule[k + 1][0] if k + 1 < len(schedule) else u
        yc.append(core.outputs(u1))
        yp.append(py.outputs(u1))
    assert core.t == py.t
    return np.array(yc), np.array(yp)


def gust(n, h, amp=5.0, length=0.5):
    """A 1-cos gust of 2 amp [m/s] over ``length`` seconds from t = 0."""
    t = np.arange(n) * h
    w = np.where(t < length, amp * (1.0 - np.cos(2 * np.pi * t / length)), 0.0)
    return [([wk, 0.0, 0.0], h) for wk in w]


# --------------------------------------------------------------------------
# the blob
# --------------------------------------------------------------------------


def test_blob_round_trip(flight, lib):
    d = native_blob.parse_blob(flight.blob)
    s, t = flight.system, flight.terms
    for k, ref in (("A", s.A), ("B", s.B), ("C", s.C), ("D", s.D), ("delays", s.input_delays),
                   ("E", t.E), ("F", t.F), ("Ec", t.Ec), ("p_ref", t.p_ref),
                   ("floor", t.floor), ("column_param", t.column_param)):
        np.testing.assert_array_equal(d[k], ref, err_msg=k)
    assert d["variables"] == flight.variables
    assert d["physical_inputs"] == PHYS and d["mount_names"] == flight.mount_names
    m = Model(lib, flight.blob)
    L = lib
    assert (L.epw_model_n_states(m.ptr), L.epw_model_n_phys(m.ptr), L.epw_model_n_mount(m.ptr),
            L.epw_model_n_outputs(m.ptr), L.epw_model_n_vars(m.ptr)) == (
        s.A.shape[0], 3, t.p_ref.size, s.C.shape[0], len(flight.variables))
    assert L.epw_model_fingerprint(m.ptr).decode() == d["fingerprint"]
    assert L.epw_model_description(m.ptr).decode() == d["description"]
    assert [L.epw_model_physical_input(m.ptr, i).decode() for i in range(3)] == list(PHYS)
    assert L.epw_model_mount_name(m.ptr, 25).decode() == flight.mount_names[25]
    assert not L.epw_model_physical_input(m.ptr, 3)
    for i, v in enumerate(flight.variables):
        c = L.epw_model_var(m.ptr, i).contents
        f = L.epw_model_find(m.ptr, v.type, v.vr).contents
        for got in (c, f):
            assert (got.name.decode(), got.vr, got.kind, got.type, got.index) == (
                v.name, v.vr, v.kind, v.type, v.index)
            assert (got.start, got.lo, got.hi) == (v.start, v.lo, v.hi)
            assert (None if got.sstart is None else got.sstart.decode()) == v.sstart
    assert not L.epw_model_find(m.ptr, native_blob.TYPE_REAL, 2 ** 31)
    assert not L.epw_model_var(m.ptr, len(flight.variables))


def _reheader(b: bytearray) -> bytes:
    """Fix both checksums after an edit (to reach the checks behind them)."""
    struct.pack_into("<I", b, 80, zlib.crc32(bytes(b[128:])))
    struct.pack_into("<I", b, 84, zlib.crc32(bytes(b[:84])))
    return bytes(b)


def _bad_blobs(blob: bytes):
    """(what, corrupted blob, words the messages must contain)."""
    n = struct.unpack_from("<I", blob, 16)[0]
    out = [("empty", b"", "header"), ("truncated header", blob[:100], "header"),
           ("truncated payload", blob[:-1], "truncated"),
           ("trailing byte", blob + b"\0", "trailing"),
           ("magic", b"XPWMODEL" + blob[8:], "magic")]
    b = bytearray(blob)
    b[128 + 8 * 5] ^= 0x10                                 # a bit of A[0, 5]
    out.append(("flipped payload bit", bytes(b), "checksum"))
    b = bytearray(blob)
    b[17] ^= 1                                             # n
    out.append(("flipped header bit", bytes(b), "header checksum"))
    b = bytearray(blob)
    struct.pack_into("<I", b, 8, 2)
    out.append(("version", _reheader(b), "version"))
    b = bytearray(blob)
    struct.pack_into("<I", b, 16, 5000)
    out.append(("too many states", _reheader(b), "n (states)"))
    b = bytearray(blob)
    struct.pack_into("<I", b, 16, n - 1)
    out.append(("dimension against sections", _reheader(b), "sections"))
    b = bytearray(blob)
    struct.pack_into("<d", b, 128 + 8 * 3, math.nan)        # A[0, 3]
    out.append(("NaN in A", _reheader(b), "A[3]"))
    i = blob.index(b"outer.b_d1")                          # a mount name: invalid UTF-8
    b = bytearray(blob)
    b[i + 5] = 0xC0
    out.append(("invalid UTF-8", _reheader(b), "UTF-8"))
    return out


def test_corrupted_blobs_are_refused_with_a_message(flight, lib):
    for what, bad, word in _bad_blobs(flight.blob):
        rc, msg, got = parse_status(lib, bad)
        assert rc == EPW_ERROR and not got, what
        assert word in msg, f"{what}: {msg!r}"
        with pytest.raises(ValueError, match="parse_blob"):
            native_blob.parse_blob(bad)
    # an index out of range behind valid checksums: src of channel 0
    d = native_blob.parse_blob(flight.blob)
    fb = struct.unpack_from("<Q", flight.blob, 48)[0]
    b = bytearray(flight.blob)
    struct.pack_into("<i", b, 128 + fb, 7)
    rc, msg, _ = parse_status(lib, _reheader(b))
    assert rc == EPW_ERROR and "src[0]" in msg, msg
    with pytest.raises(ValueError, match="src"):
        native_blob.parse_blob(_reheader(b))
    assert d["n"] == 180


def test_non_ascii_names_round_trip(lib):
    s = small_system()
    vs = (native_blob.NativeVar("Böe.w_y", 3, native_blob.VAR_INPUT_PHYS, native_blob.TYPE_REAL,
                                0, 0.0, -100.0, 100.0),
          native_blob.NativeVar("Ψ", 4, native_blob.VAR_OUTPUT, native_blob.TYPE_REAL, 2),
          native_blob.NativeVar("note", 0, native_blob.VAR_FIXED, native_blob.TYPE_STRING, -1,
                                sstart="λ ≥ 0"))
    blob = native_blob.model_blob(s, None, vs, description="Schrägströmung", fingerprint="a" * 64,
                                  physical_inputs=PHYS)
    assert native_blob.parse_blob(blob)["variables"] == vs
    m = Model(lib, blob)
    assert lib.epw_model_description(m.ptr).decode() == "Schrägströmung"
    assert lib.epw_model_find(m.ptr, native_blob.TYPE_REAL, 4).contents.name.decode() == "Ψ"
    v = lib.epw_model_find(m.ptr, native_blob.TYPE_STRING, 0).contents
    assert v.sstart.decode() == "λ ≥ 0"
    assert lib.epw_model_n_mount(m.ptr) == 0


def test_model_blob_names_every_problem(flight):
    s = flight.system
    bad = Sys(s.A.copy(), s.B, s.C, s.D[:, :3], s.input_source, s.input_delays)
    bad.A[0, 0] = np.inf
    with pytest.raises(ValueError) as e:
        native_blob.model_blob(bad, flight.terms, flight.variables, description="x",
                               fingerprint="0" * 64)
    assert "D: shape" in str(e.value)
    bad = Sys(s.A.copy(), s.B, s.C, s.D, s.input_source, s.input_delays)
    bad.A[0, 0] = np.inf
    vs = list(flight.variables)
    vs[5] = dataclasses.replace(vs[5], vr=vs[4].vr, type=vs[4].type)
    with pytest.raises(ValueError) as e:
        native_blob.model_blob(bad, flight.terms, vs, description="x", fingerprint="xyz")
    text = str(e.value)
    for word in ("A: contains NaN or inf", "fingerprint", "duplicate value reference"):
        assert word in text, text


# --------------------------------------------------------------------------
# the matrix exponential against scipy (the Python side is truth)
# --------------------------------------------------------------------------


@pytest.mark.parametrize("h", [1e-6, 1e-4, 1e-3, 0.01, 0.1, 1.0])
def test_transition_matches_scipy_expm(flight, lib, h):
    """One step from a random state with zero input is Phi x: against
    discretise_zoh (scipy.linalg.expm).  h from 1e-6 s (low Pade degrees, no
    squaring) to 1 s (stiff bonds: ||A h|| ~ 1e7)."""
    m = Model(lib, flight.blob)
    c = Core(m)
    x = np.random.default_rng(1).normal(size=c.n)
    state = c.save()
    for i in range(c.n):
        state = edit_state(state, "x", i, x[i])
    assert c.load(state)[0] == EPW_OK
    np.testing.assert_array_equal(c.x, x)
    assert c.step([0.0, 0.0, 0.0], h) == EPW_OK
    Phi, _ = stepping.discretise_zoh(flight.system.A, flight.system.B, h)
    ref = Phi @ x
    rel = np.abs(c.x - ref).max() / np.abs(ref).max()
    print(f"AGREE Phi x at h = {h:g}: {rel:.3g} of max |Phi x|")
    assert rel <= REL_TOL


def _schedule(L, blob, p0):
    """60 steps of a sine input through new step sizes, a mount jump at step
    20 (an exact re-discretisation) and a small mount change at step 40 (the
    correction's hold integrals): the core after them and its outputs after
    each step."""
    c = Core(Model(L, blob))
    y = []
    for k in range(60):
        if k in (20, 40):
            p = p0.copy()
            p[0 if k == 20 else 9] = 1e12 if k == 20 else 1.1 * p0[9]
            c.set_mount(p)
        u = [np.sin(0.1 * k), 0.0, 0.0]
        assert c.step(u, (0.005, 0.0123, 0.02)[k % 3]) == EPW_OK
        y.append(c.outputs(u))
    return c, np.array(y)


def test_kernel_variants_give_the_same_bits(flight, lib, tmp_path):
    """The products of a discretisation have an AVX2 variant chosen at load
    time (matmul, rows_dot4): the core without the variants (EPW_NO_CLONES,
    the baseline SSE2 code every x86-64 runs) steps to the same bits through
    new step sizes, a mount jump (an exact re-discretisation) and a small
    mount change (the correction's hold integrals), in the dense form and
    from the modal one."""
    plain = _load(_compile(tmp_path / "libepw_core_plain.so", [NATIVE / "epw_core.c"],
                           extra=("-DEPW_NO_CLONES",)))
    p0 = np.array(flight.terms.p_ref, float)
    for blob in (flight.blob, modal_blob(flight)):     # the dense and the modal step
        xs = []
        for L in (lib, plain):
            c, _ = _schedule(L, blob, p0)
            assert c.count("discretisations") > 3 and c.count("rediscretisations") >= 1
            xs.append(c.x)
        np.testing.assert_array_equal(xs[0], xs[1])


def test_skipping_the_zero_columns_gives_the_same_bits(flight, lib, tmp_path):
    """The step's product [Phi | Gamma] z skips, per group of 4 rows, the
    columns where those rows are exact zeros (the gust states' rows: A is
    block triangular, nothing but the gust drives them).  The core built to
    take every column (EPW_FULL_ROWS, the product as it was) steps to the
    same bits, through new step sizes, a mount jump and a small mount change;
    the example does have that structure (its Phi is zero below the coupled
    states' columns), so the ranges are not all full."""
    full = _load(_compile(tmp_path / "libepw_core_full.so", [NATIVE / "epw_core.c"],
                          extra=("-DEPW_FULL_ROWS",)))
    A = np.asarray(flight.system.A)
    n = A.shape[0]
    corner = [k for k in range(1, n) if not np.any(A[k:, :k])]
    assert corner and n - min(corner) >= 8      # the trailing gust states
    p0 = np.array(flight.terms.p_ref, float)
    for blob in (flight.blob, modal_blob(flight)):   # the modal step's rows: [0 | Gamma_s]
        (ca, ya), (cb, yb) = (_schedule(L, blob, p0) for L in (lib, full))
        assert np.abs(ca.x).max() > 0.0
        np.testing.assert_array_equal(ca.x, cb.x)
        np.testing.assert_array_equal(ya, yb)


def test_cache_is_a_bounded_lru(flight, lib):
    """Twenty step sizes through the core's EPW_CACHE_ENTRIES = 16 slots: the
    last sixteen are kept (stepping at them computes nothing), the first was
    evicted (computed again); the slots' arrays have a fixed size, so the
    memory is bounded too."""
    c = Core(Model(lib, flight.blob))
    sizes = [0.001 * (1 + k) for k in range(20)]
    for h in sizes:
        assert c.step([1.0, 0.0, 0.0], h) == EPW_OK
    assert c.count("discretisations") == 20
    for h in sizes[-16:]:
        assert c.step([1.0, 0.0, 0.0], h) == EPW_OK
        assert c.work() == (0, 0.0)
    assert c.count("discretisations") == 20
    assert c.step([1.0, 0.0, 0.0], sizes[0]) == EPW_OK
    assert c.count("discretisations") == 21
    assert c.work()[0] == EPW_WORK_STEP_SIZE


def issue19_schedule(fm, n=120, seed=19):
    """Four step sizes, a mount input to an extreme allowed value every tenth
    step (the previous one back), a small change between: (u, h, mount)."""
    rng = np.random.default_rng(seed)
    names = list(fm.mount_names)
    p0 = np.array(fm.terms.p_ref, float)
    sched, p = [], p0.copy()
    for k in range(n):
        mount = None
        if k % 10 == 3:
            p = p0.copy()
            j = int(rng.integers(len(names)))
            p[j] = (float(rng.choice([0.0, 1e12])) if ".b_d" in names[j] else
                    1e10 if ".d_d" in names[j] else 1e7)
            mount = p
        elif k % 10 == 7:
            p = p.copy()
            p[9] *= 1.05
            mount = p
        h = (0.005, 0.01, 0.0123, 0.02)[int(rng.integers(4))]
        sched.append(([3.0 * np.sin(0.2 * k), 0.0, 0.0], h, mount))
    return sched


def test_cached_and_fresh_discretisations_agree(flight, lib, tmp_path):
    """The issue's worst case with the cache and with a core of one slot
    (EPW_CACHE_ENTRIES=1: every discretisation computed afresh): the same
    outputs to 1e-10 of each output's peak (in fact the same bits)."""
    fresh = _load(_compile(tmp_path / "libepw_core_fresh.so", [NATIVE / "epw_core.c"],
                           extra=("-DEPW_CACHE_ENTRIES=1",)))
    sched = issue19_schedule(flight)
    ys, counts = [], []
    for L in (lib, fresh):
        c = Core(Model(L, flight.blob))
        y = []
        for u, h, mount in sched:
            if mount is not None:
                c.set_mount(mount)
            assert c.step(u, h) == EPW_OK, c.message
            y.append(c.outputs(u))
        ys.append(np.array(y))
        counts.append(c.count("discretisations"))
    print(f"discretisations: {counts[0]} cached, {counts[1]} afresh over {len(sched)} steps")
    assert counts[1] > counts[0] + 20
    assert np.isfinite(ys[0]).all()
    peak = np.maximum(np.abs(ys[1]).max(axis=0), 1e-300)
    rel = float((np.abs(ys[0] - ys[1]) / peak).max())
    print(f"AGREE cached against fresh: {rel:.3g}")
    assert rel <= 1e-10


def test_last_work_and_prepare(flight, lib):
    """epw_core_prepare discretises ahead (the first step at that size is a
    plain one); epw_core_last_work names what a step computed beyond a plain
    step, with its processor time."""
    c = Core(Model(lib, flight.blob))
    u = [1.0, 0.0, 0.0]
    assert c.prepare(0.0) == EPW_ERROR and "not allowed" in c.message
    assert c.prepare(0.01) == EPW_OK
    assert c.count("discretisations") == 1
    assert c.step(u, 0.01) == EPW_OK and c.work() == (0, 0.0)
    assert c.count("discretisations") == 1
    assert c.step(u, 0.02) == EPW_OK
    bits, secs = c.work()
    assert bits == EPW_WORK_STEP_SIZE and secs > 0.0
    assert c.step(u, 0.02) == EPW_OK and c.work() == (0, 0.0)
    p = np.array(flight.terms.p_ref, float)
    p[0] = 1e12                                       # exact re-discretisation
    c.set_mount(p)
    assert c.step(u, 0.02) == EPW_OK and c.work()[0] == EPW_WORK_MOUNT
    assert c.count("rediscretisations") == 1
    assert c.step(u, 0.01) == EPW_OK and c.work()[0] == EPW_WORK_STEP_SIZE
    p[9] *= 1.05                                      # the correction's hold integrals
    c.set_mount(p)
    assert c.step(u, 0.01) == EPW_OK and c.work()[0] == EPW_WORK_MOUNT
    assert c.count("hold_integrals") == 1
    assert c.step(u, 0.01) == EPW_OK and c.work() == (0, 0.0)


# --------------------------------------------------------------------------
# stepping against DiscreteStepper
# --------------------------------------------------------------------------


def test_flight_gust(flight, lib):
    c, py = Core(Model(lib, flight.blob)), python_stepper(flight)
    yc, yp = lockstep(c, py, gust(300, 0.01))
    agree("flight V = 100 m/s, 1-cos gust, h = 10 ms", yc, yp)
    assert py.kind == "dense"
    assert c.count("discretisations") == 1


def test_taxi_runway(ground, lib):
    """On the ground with a runway bump under the nose gear, then the main gear
    (28.5 m behind, at 30 m/s); the Python stepper runs in its verified modal
    form here."""
    c, py = Core(Model(lib, ground.blob)), python_stepper(ground)
    h, n = 0.005, 600
    t = np.arange(n) * h

    def bump(s):
        return np.where((s >= 0) & (s < 0.2), 0.015 * (1 - np.cos(2 * np.pi * s / 0.2)), 0.0)
    sched = [([0.0, float(bn), float(bm)], h) for bn, bm in zip(bump(t - 0.1),
                                                               bump(t - 0.1 - 28.5 / 30.0))]
    yc, yp = lockstep(c, py, sched)
    agree(f"taxi V = 30 m/s, runway bumps, h = 5 ms (Python {py.kind})", yc, yp)


def test_taxi_runway_dense(ground, lib):
    c, py = Core(Model(lib, ground.blob)), python_stepper(ground, modal=False)
    rng = np.random.default_rng(3)
    sched = [([0.0, *rng.normal(scale=0.01, size=2)], 0.01) for _ in range(300)]
    yc, yp = lockstep(c, py, sched)
    agree("taxi, random runway, h = 10 ms (Python dense)", yc, yp)


def _mount_index(fm, name):
    return fm.mount_names.index(name)


def test_small_mount_change_is_corrected(flight, lib):
    """outer.d_d4 +5 % at step 40 and then a new value every step (±3 % at
    1.5 Hz): the low-rank correction, re-discretised when a value is held
    SETTLE_STEPS steps."""
    c, py = Core(Model(lib, flight.blob)), python_stepper(flight)
    i = _mount_index(flight, "outer.d_d4")
    p0 = flight.terms.p_ref.copy()
    h = 0.01

    def mount(k):
        p = p0.copy()
        if 40 <= k < 120:
            p[i] *= 1.05
        elif k >= 120:
            p[i] *= 1.0 + 0.03 * math.sin(2 * math.pi * 1.5 * k * h)
        return p
    yc, yp = lockstep(c, py, gust(260, h), mount)
    agree("flight, outer.d_d4 +5 % held then ±3 % every step", yc, yp)
    assert c.count("rediscretisations") == py.n_rediscretisations >= 1


def test_large_mount_jump_rediscretises(flight, lib):
    """Every bond stiffness and damping of both engines ×100 in one step."""
    c, py = Core(Model(lib, flight.blob)), python_stepper(flight)
    p1 = flight.terms.p_ref.copy()
    for e in range(2):
        p1[13 * e:13 * e + 12] *= 100.0
    yc, yp = lockstep(c, py, gust(150, 0.01), lambda k: p1 if k >= 20 else None)
    agree("flight, all bonds ×100 at step 20", yc, yp)
    assert c.count("rediscretisations") == py.n_rediscretisations == 1


def test_rotor_spin_up(flight, lib):
    """outer.H_p from 0 to its nominal value over 1 s."""
    p0 = flight.terms.p_ref.copy()
    i = _mount_index(flight, "outer.H_p")
    start = p0.copy()
    start[i] = 0.0
    c, py = Core(Model(lib, flight.blob)), python_stepper(flight)
    h = 0.01

    def mount(k):
        p = p0.copy()
        p[i] = p0[i] * min(k * h / 1.0, 1.0)
        return p
    yc, yp = lockstep(c, py, gust(200, h), mount)
    agree("flight, outer.H_p ramp 0 -> nominal over 1 s", yc, yp)
    assert c.count("rediscretisations") == py.n_rediscretisations > 1


def test_step_size_change_and_jitter(flight, lib):
    """10 ms, then 5 ms, then 10 ms with fmpy-like jitter h (1 ± 1e-12): the
    cache is hit for the jittered sizes."""
    c, py = Core(Model(lib, flight.blob)), python_stepper(flight)
    rng = np.random.default_rng(7)
    sched = gust(100, 0.01)
    sched += [(u, 0.005) for u, _ in gust(150, 0.005, amp=3.0)]
    sched += [(u, 0.01 * (1 + 1e-12 * rng.choice([-1.0, 0.0, 1.0]))) for u, _ in gust(150, 0.01)]
    yc, yp = lockstep(c, py, sched)
    agree("flight, h 10 -> 5 -> 10 ms jittered by 1e-12", yc, yp)
    assert c.count("discretisations") == 2 == py.n_discretisations


def test_non_uniform_steps(flight, lib):
    """A cycle of unequal steps: the delayed gust channels are time averages
    of the delayed held signal (the running-integral path)."""
    c, py = Core(Model(lib, flight.blob)), python_stepper(flight)
    hs = [0.01, 0.013, 0.007, 0.0171, 0.01]
    rng = np.random.default_rng(11)
    sched = [([float(rng.normal(scale=2.0)), 0.0, 0.0], hs[k % len(hs)]) for k in range(250)]
    yc, yp = lockstep(c, py, sched)
    agree("flight, non-uniform steps (5 sizes cycling)", yc, yp)


def test_tiny_steps_merge_the_history(lib):
    """Steps so short that the longest delay spans more than HISTORY_ROWS
    rows: the history drops and merges rows as InputHistory does (a small
    system without mount terms)."""
    s = small_system(delays=(0.0, 0.03, 0.05, 0.0))
    c = Core(Model(lib, small_blob(s)))
    py = stepping.DiscreteStepper(s, PHYS)
    h = 2.5e-6                       # 0.05 s / h = 20000 rows > 16384
    rng = np.random.default_rng(5)
    w = np.repeat(rng.normal(size=(300, 3)), 100, axis=0)
    sched = [(list(wk), h) for wk in w]
    yc, yp = lockstep(c, py, sched)
    agree("small system, 30000 steps of 2.5 us (history merged)", yc, yp)
    assert py.hist.N < stepping.HISTORY_ROWS
    assert np.isnan(py.hist.Hk[:py.hist.N]).any()          # rows were merged


def test_delays_with_direct_feedthrough(lib):
    """Fractional delays, a direct feedthrough D (outputs read the delayed
    held inputs at t, right-continuous) and unequal steps: a small system."""
    s = small_system(seed=4, delays=(0.0, 0.013, 0.05, 0.0271))
    c = Core(Model(lib, small_blob(s)))
    py = stepping.DiscreteStepper(s, PHYS)
    rng = np.random.default_rng(9)
    hs = [0.01] * 40 + [0.004, 0.0065, 0.01, 0.0023] * 30 + [0.005] * 40
    sched = [(list(rng.normal(size=3)), h) for h in hs]
    yc, yp = lockstep(c, py, sched)
    agree("small system, fractional delays, D != 0, unequal steps", yc, yp)


def test_singular_correction_rediscretises(lib):
    """A mount change for which the implicit correction system 1 - dp N0 is
    singular (dp = 1/N0, within REL_CHANGE_MAX of a large reference value):
    both sides discretise exactly at the new value instead."""
    s = small_system(seed=2)
    n = s.A.shape[0]
    rng = np.random.default_rng(12)
    E, F = rng.normal(size=(n, 1)), rng.normal(size=(n, 1))
    h = 0.01
    _, _, _, P1 = discretise._hold_integrals(s.A, np.zeros((n, 0)), E, h)
    N0 = float(F[:, 0] @ P1[:, 0])
    p_ref = np.array([100.0 / N0])
    terms = ss.MountTerms(names=("k",), p_ref=p_ref, column_param=np.array([0]),
                          order=np.array([2]), E=E, F=F, Ec=rng.normal(size=(3, 1)),
                          floor=np.array([1.0]))
    # fewer than SETTLE_STEPS steps after the change: only the singular system
    # re-discretises (the control, half the change, does not)
    for frac, redisc in ((1.0, 1), (0.5, 0)):
        c = Core(Model(lib, small_blob(s, terms)))
        py = stepping.DiscreteStepper(s, PHYS, terms=terms, rebuild=affine_rebuild(s, terms))
        p1 = p_ref + frac / N0
        yc, yp = lockstep(c, py, [([1.0, 0.0, 0.5], h)] * 30, lambda k: p1 if k == 10 else None)
        agree(f"small system, dp = {frac:g}/N0 (singular: {bool(redisc)})", yc, yp)
        assert c.count("rediscretisations") == py.n_rediscretisations == redisc


# --------------------------------------------------------------------------
# state, divergence, instances
# --------------------------------------------------------------------------


def _continue(core: Core, p_last, n=60, h=0.01, factor=1.0):
    ys = []
    for k in range(n):
        p = p_last.copy()
        p[9] *= factor * (1 + 0.002 * k)
        core.set_mount(p)
        assert core.step([math.sin(0.3 * k), 0.0, 0.0], h * (1 + 1e-12 * (k % 3 - 1))) == EPW_OK
        ys.append(core.outputs([0.5, 0, 0]))
    return np.array(ys)


def test_state_save_load_is_bit_exact(flight, lib):
    m = Model(lib, flight.blob)
    a = Core(m)
    p = flight.terms.p_ref.copy()
    for k in range(45):                       # mid-correction at the save
        p[9] = flight.terms.p_ref[9] * (1 + 0.01 * k)
        a.set_mount(p)
        assert a.step([2.0 if k < 20 else 0.0, 0.0, 0.0], 0.01 * (1 + 1e-12 * (k % 2))) == EPW_OK
    saved = a.save()
    b = Core(m)
    assert b.load(saved) == (EPW_OK, "ok")
    assert b.save() == saved
    np.testing.assert_array_equal(b.outputs([0.5, 0, 0]), a.outputs([0.5, 0, 0]))
    ya, yb = _continue(a, p), _continue(b, p)
    np.testing.assert_array_equal(ya, yb)
    assert a.count("rediscretisations") == b.count("rediscretisations")
    assert a.t == b.t and a.save() == b.save()


def test_corrupted_states_are_refused_and_change_nothing(flight, ground, lib):
    m = Model(lib, flight.blob)
    c = Core(m)
    for k in range(30):
        assert c.step([1.0, 0, 0], 0.01) == EPW_OK
    good = c.save()
    other = Core(Model(lib, ground.blob))
    other.step([0, 0.01, 0], 0.01)
    fields = state_fields(good)
    flipped = bytearray(good)
    flipped[fields["x"][0] + 8 * 3 + 2] ^= 0x04
    bad = {
        "flipped byte": (bytes(flipped), "checksum"),
        "truncated": (good[:-9], "bytes"),
        "empty": (b"", "shorter"),
        "wrong fingerprint": (other.save(), "another model"),
        "NaN in x": (edit_state(good, "x", 7, math.nan), "x[7]"),
        "NaN in the history": (edit_state(good, "W", 2, math.nan), "not finite"),
        "inf in p": (edit_state(good, "p", 1, math.inf), "p "),
        "mount out of range": (edit_state(good, "p", 0, -1.0), "outer.b_d1"),
        "history not contiguous": (edit_state(good, "T", 5, 123.0), "contiguous"),
        "negative step": (edit_state(good, "H", 4, -0.01), "H > 0"),
    }
    b = bytearray(good)
    struct.pack_into("<I", b, 100, fields["N"] + 1)      # uni_from beyond the rows
    bad["uni_from"] = (with_crc(bytes(b)), "uni_from")
    b = bytearray(good)
    b[0:8] = b"EPWSTATX"
    bad["magic"] = (with_crc(bytes(b)), "magic")
    for what, (data, word) in bad.items():
        rc, msg = c.load(data)
        assert rc == EPW_ERROR, what
        assert word in msg, f"{what}: {msg!r}"
        assert c.save() == good, f"{what}: the core changed"
    # and it steps on as if nothing had happened
    ref = Core(m)
    assert ref.load(good)[0] == EPW_OK
    for k in range(20):
        assert c.step([0.3, 0, 0], 0.01) == EPW_OK == ref.step([0.3, 0, 0], 0.01)
    np.testing.assert_array_equal(c.outputs([0.3, 0, 0]), ref.outputs([0.3, 0, 0]))


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
def test_divergence_is_discarded_with_the_state_unchanged(lib):
    s = small_system()
    A = s.A.copy()
    A[2, 2] = 40.0                                # a root at about +40 1/s
    s = dataclasses.replace(s, A=A)
    c = Core(Model(lib, small_blob(s)))
    py = stepping.DiscreteStepper(s, PHYS)
    k = 0
    while True:
        before = c.save()
        rc = c.step([1.0, 0.0, 1.0], 2.0)
        if rc != EPW_OK:
            break
        py.step([1.0, 0.0, 1.0], 2.0)
        k += 1
        assert k < 100
    assert rc == EPW_DISCARD and "non-finite" in c.message
    with pytest.raises(stepping.StepDiverged):
        py.step([1.0, 0.0, 1.0], 2.0)
    assert c.save() == before
    assert c.count("steps") == k
    for bad_h in (0.0, -1.0, math.nan, math.inf):
        assert c.step([1.0, 0.0, 1.0], bad_h) == EPW_ERROR
        assert c.save() == before


def test_two_cores_interleaved_are_independent(flight, lib):
    m = Model(lib, flight.blob)
    alone = []
    for seed in (1, 2):
        c = Core(m)
        rng = np.random.default_rng(seed)
        alone.append(np.array([(c.step([rng.normal(), 0, 0], 0.01 if seed == 1 else 0.005),
                                c.outputs([0, 0, 0]))[1] for _ in range(80)]))
    a, b = Core(m), Core(m)
    ra, rb = np.random.default_rng(1), np.random.default_rng(2)
    ya, yb = [], []
    pb = flight.terms.p_ref * 1.1
    for k in range(80):
        a.step([ra.normal(), 0, 0], 0.01)
        b.step([rb.normal(), 0, 0], 0.005)
        ya.append(a.outputs([0, 0, 0]))
        yb.append(b.outputs([0, 0, 0]))
        if k == 79:
            b.set_mount(pb)                       # touches b only
    np.testing.assert_array_equal(np.array(ya), alone[0])
    np.testing.assert_array_equal(np.array(yb), alone[1])
    np.testing.assert_array_equal(a.outputs([0, 0, 0]), alone[0][-1])


def test_reset_and_selected_rows(flight, lib):
    m = Model(lib, flight.blob)
    c = Core(m)
    run = gust(60, 0.01)
    first = [(c.step(u, h), c.outputs(u))[1] for u, h in run]
    c.set_mount(flight.terms.p_ref * 3.0)
    c.step([1, 0, 0], 0.01)
    c.reset(0.0)
    assert c.t == 0.0 and c.count("steps") == 0 and c.count("rediscretisations") == 0
    again = [(c.step(u, h), c.outputs(u))[1] for u, h in run]
    np.testing.assert_array_equal(np.array(first), np.array(again))
    rows = [59, 3, 3, 17]
    np.testing.assert_array_equal(c.outputs([1, 0, 0], rows), c.outputs([1, 0, 0])[rows])
    assert np.isnan(c.outputs([1, 0, 0], [60, -1])).all()


# --------------------------------------------------------------------------
# the core under AddressSanitizer and UndefinedBehaviorSanitizer
# --------------------------------------------------------------------------

DRIVER = r"""
/* exercises the core's paths for the sanitizers: parse (good and bad
   blobs), steps (uniform, jittered, non-uniform, tiny), the mount
   (correction, singular-free jumps, re-discretisation), outputs, states
   (good, corrupted, truncated), reset, two cores, divergence, free */
#include "epw_core.h"
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static unsigned char *slurp(const char *path, size_t *len)
{
    FILE *f = fopen(path, "rb");
    unsigned char *b;
    long k;
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    k = ftell(f);
    fseek(f, 0, SEEK_SET);
    b = (unsigned char *)malloc((size_t)k + 1);
    if (fread(b, 1, (size_t)k, f) != (size_t)k) { fclose(f); free(b); return NULL; }
    fclose(f);
    *len = (size_t)k;
    return b;
}

static int run(const char *path, int tiny)
{
    size_t len, i, k, P, ny, sz;
    unsigned char *blob = slurp(path, &len), *st, *bad;
    epw_model *m;
    epw_core *a, *b;
    char msg[256];
    double u[3] = {0, 0, 0}, *p, *y;
    int *rows, rc;
    if (!blob) return 1;
    /* corrupted blobs: every one refused */
    for (i = 0; i < len; i += len / 37 + 1) {
        bad = (unsigned char *)malloc(len);
        memcpy(bad, blob, len);
        bad[i] ^= 0x5a;
        if (epw_model_parse(bad, len, &m, msg, sizeof msg) == EPW_OK) { printf("accepted %lu\n", (unsigned long)i); return 1; }
        if (epw_model_parse(bad, i, &m, msg, sizeof msg) == EPW_OK) return 1;
        free(bad);
    }
    if (epw_model_parse(blob, len, &m, msg, 3) != EPW_OK) return 1;
    free(blob);              /* the model is a copy */
    P = epw_model_n_mount(m);
    ny = epw_model_n_outputs(m);
    p = (double *)calloc(P + 1, sizeof(double));
    y = (double *)calloc(ny + 2, sizeof(double));
    rows = (int *)calloc(ny + 2, sizeof(int));
    for (i = 0; i < ny; i++) rows[i] = (int)i;
    rows[ny] = (int)ny;
    rows[ny + 1] = -5;
    for (i = 0; i < epw_model_n_vars(m); i++) {
        const epw_var *v = epw_model_var(m, i);
        if (epw_model_find(m, v->type, v->vr) != v) return 1;
        if (v->kind == EPW_VAR_INPUT_MOUNT) p[v->index] = v->start;
    }
    a = epw_core_new(m, 0.0);
    b = epw_core_new(m, 1.0);
    for (k = 0; k < (tiny ? 30000u : 240u); k++) {
        double h = tiny ? 2.5e-6 : (k < 100 ? 0.01 : k < 150 ? 0.005 * (1 + 1e-12 * (double)(k % 3)) : 0.004 + 0.003 * (double)(k % 2));
        u[0] = sin(0.05 * (double)k);
        u[1] = 0.01 * cos(0.1 * (double)k);
        u[2] = 0.01 * sin(0.07 * (double)k);
        if (P && !tiny) {
            if (k == 50) p[3] *= 1.05;
            if (k > 60 && k < 120) p[9] *= 1.0 + 0.001 * sin((double)k);
            if (k == 200) for (i = 0; i < P; i++) p[i] *= 100.0;
            if (k == 220) for (i = 0; i < P; i++) p[i] /= 100.0;
            epw_core_set_mount(a, p);
        }
        rc = epw_core_step(a, u, h, msg, sizeof msg);
        if (rc != EPW_OK) { printf("step %lu: %s\n", (unsigned long)k, msg); return 1; }
        if (epw_core_step(b, u, 0.004, msg, sizeof msg) != EPW_OK) return 1;
        epw_core_outputs(a, u, rows, ny + 2, y);
        if (k % (tiny ? 7001u : 97u) == 0) {
            sz = epw_core_state_size(a);
            st = (unsigned char *)malloc(sz);
            if (epw_core_state_save(a, st, sz) != EPW_OK) return 1;
            if (epw_core_state_save(a, st, sz - 1) != EPW_ERROR) return 1;
            if (epw_core_state_load(b, st, sz, msg, sizeof msg) != EPW_OK) { printf("load: %s\n", msg); return 1; }
            for (i = 0; i < sz; i += sz / 29 + 1) {
                st[i] ^= 0x21;
                if (epw_core_state_load(b, st, sz, msg, sizeof msg) == EPW_OK) return 1;
                st[i] ^= 0x21;
                if (epw_core_state_load(b, st, i, msg, sizeof msg) == EPW_OK) return 1;
            }
            free(st);
        }
    }
    if (epw_core_step(a, u, -1.0, msg, sizeof msg) != EPW_ERROR) return 1;
    if (epw_core_step(a, u, NAN, msg, sizeof msg) != EPW_ERROR) return 1;
    epw_core_reset(a, 2.0);
    if (epw_core_step(a, u, 1e6, msg, sizeof msg) == EPW_ERROR) return 1;   /* a huge step */
    epw_core_free(a);
    epw_core_free(b);
    epw_model_free(m);
    free(p);
    free(y);
    free(rows);
    return 0;
}

int main(int argc, char **argv)
{
    int i;
    for (i = 1; i < argc; i++) {
        int tiny = strncmp(argv[i], "tiny:", 5) == 0;
        if (run(argv[i] + (tiny ? 5 : 0), tiny)) { printf("FAILED %s\n", argv[i]); return 1; }
    }
    printf("driver ok\n");
    return 0;
}
"""


def test_core_under_sanitizers(flight, ground, tmp_path):
    if _compiler() is None:
        pytest.skip("no C compiler")
    (tmp_path / "driver.c").write_text(DRIVER)
    exe = tmp_path / "driver"
    try:
        _compile(exe, [tmp_path / "driver.c", NATIVE / "epw_core.c"], shared=False,
                 extra=("-g", "-fsanitize=address,undefined", "-fno-omit-frame-pointer",
                        "-fno-sanitize-recover=all"))
    except AssertionError as exc:
        if "sanitize" in str(exc) and ("cannot find" in str(exc) or "unrecognized" in str(exc)):
            pytest.skip(f"the compiler has no sanitizer runtime: {exc}")
        raise
    blobs = []
    for name, fm in (("flight", flight), ("ground", ground)):
        path = tmp_path / f"{name}.blob"
        path.write_bytes(fm.blob)
        blobs.append(str(path))
    small = tmp_path / "small.blob"
    small.write_bytes(small_blob(small_system()))
    env = dict(os.environ, ASAN_OPTIONS="detect_leaks=1:abort_on_error=0:exitcode=99",
               UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1")
    res = subprocess.run([str(exe), *blobs, str(small), f"tiny:{small}"], capture_output=True,
                         text=True, env=env, timeout=600)
    out = res.stdout + res.stderr
    assert res.returncode == 0, out[-4000:]
    assert "driver ok" in res.stdout
    for word in ("AddressSanitizer", "LeakSanitizer", "runtime error", "UndefinedBehavior"):
        assert word not in out, out[-4000:]


ALLOC_DRIVER = r"""
/* counts the core's allocations (malloc, calloc, realloc wrapped by the
   linker): none in a plain step, a correction step with a new mount value,
   outputs or state save/load; some at a new step size */
#include "epw_core.h"
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static unsigned long n_alloc;
void *__real_malloc(size_t n);
void *__real_calloc(size_t n, size_t s);
void *__real_realloc(void *p, size_t n);
void *__wrap_malloc(size_t n) { n_alloc++; return __real_malloc(n); }
void *__wrap_calloc(size_t n, size_t s) { n_alloc++; return __real_calloc(n, s); }
void *__wrap_realloc(void *p, size_t n) { n_alloc++; return __real_realloc(p, n); }

int main(int argc, char **argv)
{
    FILE *f = fopen(argv[1], "rb");
    long len;
    unsigned char *blob, *st;
    epw_model *m;
    epw_core *c;
    char msg[256];
    double u[3] = {1.0, 0.0, 0.0}, y[64], *p;
    int rows[4] = {0, 5, 17, 59};
    size_t i, k, P, sz;
    unsigned long before;
    if (argc < 2 || !f) return 2;
    fseek(f, 0, SEEK_END);
    len = ftell(f);
    fseek(f, 0, SEEK_SET);
    blob = (unsigned char *)malloc((size_t)len);
    if (fread(blob, 1, (size_t)len, f) != (size_t)len) return 2;
    fclose(f);
    if (epw_model_parse(blob, (size_t)len, &m, msg, sizeof msg) != EPW_OK) return 2;
    P = epw_model_n_mount(m);
    p = (double *)calloc(P, sizeof(double));
    for (i = 0; i < epw_model_n_vars(m); i++) {
        const epw_var *v = epw_model_var(m, i);
        if (v->kind == EPW_VAR_INPUT_MOUNT) p[v->index] = v->start;
    }
    c = epw_core_new(m, 0.0);
    before = n_alloc;
    if (epw_core_step(c, u, 0.01, msg, sizeof msg) != EPW_OK) return 2;
    printf("first step: %lu allocations\n", n_alloc - before);
    sz = epw_core_state_size(c) + 1000000;
    st = (unsigned char *)malloc(sz);
    before = n_alloc;
    for (k = 0; k < 300; k++) {
        u[0] = (double)(k % 7);
        if (epw_core_step(c, u, 0.01 * (1.0 + 1e-12 * (double)(k % 3)), msg, sizeof msg)) return 2;
        epw_core_outputs(c, u, rows, 4, y);
    }
    printf("plain steps: %lu allocations\n", n_alloc - before);
    p[9] *= 1.02;
    epw_core_set_mount(c, p);
    if (epw_core_step(c, u, 0.01, msg, sizeof msg) != EPW_OK) return 2;
    before = n_alloc;
    for (k = 0; k < 20; k++) {
        p[9] *= 1.001;
        p[22] *= 1.0 + 0.001 * (double)k;
        epw_core_set_mount(c, p);
        if (epw_core_step(c, u, 0.01, msg, sizeof msg)) return 2;
        epw_core_outputs(c, u, rows, 4, y);
        sz = epw_core_state_size(c);
        if (epw_core_state_save(c, st, sz) || epw_core_state_load(c, st, sz, msg, sizeof msg))
            return 2;
    }
    printf("correction steps: %lu allocations\n", n_alloc - before);
    before = n_alloc;
    if (epw_core_step(c, u, 0.003, msg, sizeof msg) != EPW_OK) return 2;
    printf("new step size: %lu allocations\n", n_alloc - before);
    epw_core_free(c);
    epw_model_free(m);
    free(blob);
    free(st);
    free(p);
    return 0;
}
"""


@pytest.mark.parametrize("form", ["dense", "modal"])
def test_steps_allocate_nothing(flight, tmp_path, form):
    """Allocations only at parse, creation and new discretisations: none in
    plain steps (also jittered), correction steps with a new mount value
    every step, outputs, state save and load; with the blob's modal form too
    (its plain steps modal, the correction steps dense after the first
    mount change)."""
    if _compiler() is None:
        pytest.skip("no C compiler")
    (tmp_path / "alloc.c").write_text(ALLOC_DRIVER)
    exe = tmp_path / "alloc"
    try:
        _compile(exe, [tmp_path / "alloc.c", NATIVE / "epw_core.c"], shared=False,
                 extra=("-Wl,--wrap=malloc,--wrap=calloc,--wrap=realloc",))
    except AssertionError as exc:
        pytest.skip(f"the linker cannot wrap malloc (GNU ld --wrap): {exc}")
    blob = tmp_path / "flight.blob"
    blob.write_bytes(flight.blob if form == "dense" else modal_blob(flight))
    res = subprocess.run([str(exe), str(blob)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    counts = dict(line.split(": ") for line in res.stdout.splitlines())
    assert int(counts["first step"].split()[0]) > 0            # the wrapping works
    assert counts["plain steps"] == "0 allocations"
    assert counts["correction steps"] == "0 allocations"
    assert int(counts["new step size"].split()[0]) > 0
