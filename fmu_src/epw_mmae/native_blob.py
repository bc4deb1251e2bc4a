"""The model blob of the native FMU: the format, its writer and a checked reader.

The native runtime (``fmu_src/native/epw_core.c``) steps the model exported
here without Python: the continuous state space at the export (reference)
mount, the affine mount terms of :class:`epw_mmae.statespace.MountTerms` and
the FMU's variable table, in one checked binary layout.  This docstring is
the format's specification; ``epw_model_parse`` in C follows it exactly and
refuses anything else with a message naming what is wrong.

Layout (version 1)
------------------
All integers are unsigned little-endian unless noted, floats are IEEE 754
binary64 little-endian, matrices are row-major, strings are UTF-8 (no NUL
byte) preceded by their byte length.  A blob is a 128-byte header followed
by the payload, and nothing after it.

Header (offsets in bytes)::

      0  8  magic             b"EPWMODEL"
      8  4  version           1
     12  4  header_size       128
     16  4  n                 states                         (1 .. MAX_STATES)
     20  4  nu                input channels, columns of B   (0 .. MAX_CHANNELS)
     24  4  ny                outputs, rows of C             (0 .. MAX_OUTPUTS)
     28  4  n_phys            physical inputs                (0 .. MAX_PHYS)
     32  4  n_mount           mount parameters P             (0 .. MAX_MOUNT)
     36  4  n_cols            rank-one mount columns R       (0 .. MAX_COLS)
     40  4  n_vars            FMU variables                  (0 .. MAX_VARS)
     44  4  flags             bit 0: mount terms present (else P = R = 0);
                              bit 1: the modal form follows (below); others 0
     48  8  float_bytes       length of the float section
     56  8  int_bytes         length of the integer section
     64  8  str_bytes         length of the string section
     72  8  payload_bytes     float_bytes + int_bytes + str_bytes
     80  4  payload_crc       zlib.crc32 of the payload
     84  4  header_crc        zlib.crc32 of header bytes 0 .. 83
     88 40  reserved          zero

Payload, in this order:

1. Float section (8 bytes each):
   ``A`` (n, n), ``B`` (n, nu), ``C`` (ny, n), ``D`` (ny, nu),
   ``delays`` (nu) [s], ``E`` (n, R), ``F`` (n, R), ``Ec`` (ny, R),
   ``p_ref`` (P), ``floor`` (P), then per variable ``start`` (n_vars),
   ``lo`` (n_vars), ``hi`` (n_vars).  A, B, C, D, E, F, Ec, p_ref finite;
   delays finite and >= 0; floor finite and > 0; start finite; lo, hi not
   NaN (±inf allowed) with lo <= hi.
2. Integer section (4 bytes each): ``src`` (nu, int32: the physical input
   of each channel, 0 .. n_phys-1), ``column_param`` (R, int32: the mount
   parameter of each column, 0 .. P-1), then per variable ``vr`` (uint32),
   ``kind`` (int32, VAR_*), ``type`` (int32, TYPE_*), ``index`` (int32).
3. String section: ``description``, ``fingerprint`` (64 lowercase hex
   digits: the SHA-256 of the model), the ``n_phys`` physical input names,
   the ``P`` mount parameter names, the ``n_vars`` variable names, then per
   variable its string start value: a uint32 length and the bytes, length
   0xFFFFFFFF meaning none (exactly the String variables have one).

With flag bit 1, the modal form of A at the export mount
(:class:`epw_mmae.discretise.IntegratorSplitForm`, s = [pairs | real roots |
integrators], x = Pm s) closes the float section: ``Re λ`` and ``Im λ`` of
the pairs (n_pair each, Im > 0), the real roots (n_real), ``Pm`` (n, n),
``Pmi`` (n, n), ``Bs`` (n, nu), ``Rs`` (n_int, n − n_int), ``Cs`` (ny, n), all
finite; and the integer section ends with n_pair, n_real, n_int (int32,
2 n_pair + n_real + n_int = n, n_int < n).

Variable rules: names non-empty and unique; (type, vr) unique; kind
INPUT_PHYS: Real, index 0 .. n_phys-1; INPUT_MOUNT: Real, index 0 .. P-1;
OUTPUT: Real, index 0 .. ny-1; FIXED and CALCULATED: index -1.

Size limits: the MAX_* constants below, strings of at most MAX_STRING bytes
(the description MAX_DESCRIPTION), a blob of at most MAX_BLOB_BYTES.

The model it describes (see ``epw_core.h``)::

    x' = A(p) x + B u,    y = C(p) x + D u,    u_j(t) = w_src[j](t - delays[j]),
    A(p) = A + E diag(Δp[column_param]) Fᵀ,    C(p) = C + Ec diag(Δp[column_param]) Fᵀ,
    Δp = p - p_ref,

with ``w`` the physical inputs and ``p`` the mount parameters.
"""

from __future__ import annotations

import math
import re
import struct
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "BLOB_MAGIC",
    "BLOB_VERSION",
    "HEADER_SIZE",
    "MAX_BLOB_BYTES",
    "MAX_CHANNELS",
    "MAX_COLS",
    "MAX_DESCRIPTION",
    "MAX_MOUNT",
    "MAX_OUTPUTS",
    "MAX_PHYS",
    "MAX_STATES",
    "MAX_STRING",
    "MAX_VARS",
    "TYPE_BOOLEAN",
    "TYPE_INTEGER",
    "TYPE_REAL",
    "TYPE_STRING",
    "VAR_CALCULATED",
    "VAR_FIXED",
    "VAR_INPUT_MOUNT",
    "VAR_INPUT_PHYS",
    "VAR_OUTPUT",
    "NativeVar",
    "model_blob",
    "parse_blob",
]

BLOB_MAGIC = b"EPWMODEL"
BLOB_VERSION = 1
HEADER_SIZE = 128
_HEAD = struct.Struct("<8sIIIIIIIIIIQQQQII")     # 88 bytes, then 40 reserved
FLAG_TERMS = 1
FLAG_MODAL = 2

# the codes of epw_core.h
VAR_INPUT_PHYS = 1
VAR_INPUT_MOUNT = 2
VAR_OUTPUT = 3
VAR_FIXED = 4
VAR_CALCULATED = 5
TYPE_REAL = 0
TYPE_INTEGER = 1
TYPE_BOOLEAN = 2
TYPE_STRING = 3
_KINDS = (VAR_INPUT_PHYS, VAR_INPUT_MOUNT, VAR_OUTPUT, VAR_FIXED, VAR_CALCULATED)
_TYPES = (TYPE_REAL, TYPE_INTEGER, TYPE_BOOLEAN, TYPE_STRING)

# size limits (the C reader has the same)
MAX_STATES = 4096
MAX_CHANNELS = 4096
MAX_OUTPUTS = 65536
MAX_PHYS = 256
MAX_MOUNT = 4096
MAX_COLS = 4096
MAX_VARS = 1 << 20
MAX_STRING = 65535
MAX_DESCRIPTION = 1 << 20
MAX_BLOB_BYTES = 1 << 29
_NO_STRING = 0xFFFFFFFF
_HEX64 = re.compile(r"[0-9a-f]{64}")


@dataclass(frozen=True)
class NativeVar:
    """One FMU variable of the native runtime (``epw_var`` in ``epw_core.h``).

    Attributes
    ----------
    name : str
        The FMU variable's name, e.g. ``"outer.d_d4"``.
    vr : int
        Value reference (unique per FMI type), 0 .. 2**32 - 1.
    kind : int
        ``VAR_*``: a physical input, a mount input, an output, a fixed or a
        calculated parameter.
    type : int
        ``TYPE_*``: the FMI type.
    index : int
        Physical input, mount parameter or output row (see ``kind``); -1 for
        fixed and calculated parameters.
    start : float
        Start value (Real, Integer or Boolean as a float; 0 for a String).
    lo, hi : float
        Allowed range of an input, ``-inf``/``inf`` if none.
    sstart : str or None
        Start value of a String variable, else None.
    """

    name: str
    vr: int
    kind: int
    type: int
    index: int
    start: float = 0.0
    lo: float = -math.inf
    hi: float = math.inf
    sstart: str | None = None


def _f64(a) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(a, dtype=np.float64))


def _check_variables(variables: Sequence[NativeVar], n_phys: int, P: int, ny: int) -> list[str]:
    problems = []
    names: set[str] = set()
    refs: set[tuple[int, int]] = set()
    for i, v in enumerate(variables):
        where = f"variable {i} ({v.name!r})"
        if not isinstance(v, NativeVar):
            problems.append(f"variable {i}: {type(v).__name__} is not a NativeVar")
            continue
        if not isinstance(v.name, str) or not v.name:
            problems.append(f"{where}: empty name")
        elif "\0" in v.name or len(v.name.encode("utf-8")) > MAX_STRING:
            problems.append(f"{where}: name has a NUL or is longer than {MAX_STRING} bytes")
        elif v.name in names:
            problems.append(f"{where}: duplicate name")
        names.add(v.name)
        if v.kind not in _KINDS:
            problems.append(f"{where}: kind {v.kind!r} (allowed: {list(_KINDS)})")
        if v.type not in _TYPES:
            problems.append(f"{where}: type {v.type!r} (allowed: {list(_TYPES)})")
        if not (isinstance(v.vr, int) and 0 <= v.vr <= 0xFFFFFFFF):
            problems.append(f"{where}: vr {v.vr!r} (allowed: 0 .. 2**32 - 1)")
        elif (v.type, v.vr) in refs:
            problems.append(f"{where}: duplicate value reference {v.vr} for its type")
        refs.add((v.type, v.vr))
        limit = {VAR_INPUT_PHYS: n_phys, VAR_INPUT_MOUNT: P, VAR_OUTPUT: ny}.get(v.kind)
        if limit is not None:
            if v.type != TYPE_REAL:
                problems.append(f"{where}: inputs and outputs are Real")
            if not (isinstance(v.index, int) and 0 <= v.index < limit):
                problems.append(f"{where}: index {v.index!r} (allowed: 0 .. {limit - 1})")
        elif v.kind in (VAR_FIXED, VAR_CALCULATED) and v.index != -1:
            problems.append(f"{where}: index {v.index!r} (parameters have -1)")
        for k in ("start", "lo", "hi"):
            x = getattr(v, k)
            if not isinstance(x, (int, float)) or math.isnan(x) or (
                    k == "start" and not math.isfinite(x)):
                problems.append(f"{where}: {k} = {x!r} is not allowed")
        if isinstance(v.lo, (int, float)) and isinstance(v.hi, (int, float)) and v.lo > v.hi:
            problems.append(f"{where}: lo {v.lo!r} > hi {v.hi!r}")
        if (v.type == TYPE_STRING) != isinstance(v.sstart, str):
            problems.append(f"{where}: a String variable has a string start value, others None")
        elif isinstance(v.sstart, str) and ("\0" in v.sstart
                                            or len(v.sstart.encode("utf-8")) > MAX_STRING):
            problems.append(f"{where}: string start has a NUL or is too long")
    return problems


def model_blob(system, terms, variables: Sequence[NativeVar], *, description: str,
               fingerprint: str, physical_inputs: Sequence[str] | None = None,
               modal=None) -> bytes:
    """The model blob of ``system`` with its mount ``terms`` and ``variables``.

    Parameters
    ----------
    system : LinearSystem or alike
        ``A, B, C, D, input_source, input_delays`` (as read by
        :class:`epw_mmae.stepping.DiscreteStepper`); with ``terms`` the system
        at ``terms.p_ref`` (the export mount).
    terms : MountTerms or None
        The affine mount structure (``names, p_ref, column_param, E, F, Ec,
        floor``); None: no mount inputs.
    variables : sequence of NativeVar
        The FMU's variable table.
    description : str
        Free text (aircraft, V, rho, on_ground, ...).
    fingerprint : str
        Hex SHA-256 identifying the model (64 lowercase hex digits).
    physical_inputs : sequence of str, optional
        Names and order of the physical inputs; default: the names of the
        ``VAR_INPUT_PHYS`` variables by index, or, without any, the distinct
        ``input_source`` names in order of appearance.
    modal : IntegratorSplitForm, optional
        The modal form of ``system`` (:func:`epw_mmae.discretise.integrator_split_form`):
        the core steps in it at the export mount; None: dense only.

    Returns
    -------
    bytes
        The blob (layout in the module docstring).

    Raises
    ------
    ValueError
        Every problem found (shapes, non-finite values, indices, sizes).
    """
    problems = []
    A, B, C, D = (_f64(getattr(system, k)) for k in ("A", "B", "C", "D"))
    delays = _f64(system.input_delays).reshape(-1)
    sources = tuple(system.input_source)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] < 1:
        raise ValueError(f"model_blob: A has shape {A.shape} (expected (n, n), n >= 1)")
    n = A.shape[0]
    nu = B.shape[1] if B.ndim == 2 else -1
    ny = C.shape[0] if C.ndim == 2 else -1
    if B.shape != (n, nu):
        problems.append(f"B: shape {B.shape}, expected ({n}, n_u)")
    if C.shape != (ny, n):
        problems.append(f"C: shape {C.shape}, expected (n_y, {n})")
    if D.shape != (max(ny, 0), max(nu, 0)):
        problems.append(f"D: shape {D.shape}, expected ({ny}, {nu})")
    if delays.shape != (max(nu, 0),) or len(sources) != max(nu, 0):
        problems.append(f"input_delays / input_source: {delays.shape[0]} / {len(sources)} "
                        f"entries, expected n_u = {nu}")
    if problems:
        raise ValueError("model_blob: " + "; ".join(problems))
    if physical_inputs is None:
        phys_vars = sorted((v.index, v.name) for v in variables
                           if getattr(v, "kind", None) == VAR_INPUT_PHYS)
        if phys_vars:
            physical_inputs = [nm for _, nm in phys_vars]
            if [i for i, _ in phys_vars] != list(range(len(phys_vars))):
                problems.append("the VAR_INPUT_PHYS variables' indices are not 0 .. n_phys-1")
        else:
            physical_inputs = list(dict.fromkeys(sources))
    physical_inputs = [str(s) for s in physical_inputs]
    n_phys = len(physical_inputs)
    unknown = sorted(set(sources) - set(physical_inputs))
    if unknown:
        problems.append(f"input_source: {unknown!r} are not physical inputs "
                        f"{physical_inputs!r}")
    src = np.array([physical_inputs.index(s) if s in physical_inputs else -1 for s in sources],
                   dtype="<i4")
    if terms is not None:
        E, F, Ec = _f64(terms.E), _f64(terms.F), _f64(terms.Ec)
        p_ref, floor = _f64(terms.p_ref).reshape(-1), _f64(terms.floor).reshape(-1)
        colp = np.asarray(terms.column_param).reshape(-1)
        mount_names = [str(s) for s in terms.names]
        P, R = p_ref.shape[0], colp.shape[0]
        for nm, M, shape in (("E", E, (n, R)), ("F", F, (n, R)), ("Ec", Ec, (ny, R)),
                             ("floor", floor, (P,))):
            if M.shape != shape:
                problems.append(f"terms.{nm}: shape {M.shape}, expected {shape}")
        if len(mount_names) != P:
            problems.append(f"terms.names: {len(mount_names)} names for {P} parameters")
        if colp.size and (colp.min() < 0 or colp.max() >= P):
            problems.append(f"terms.column_param: outside 0 .. {P - 1}")
        if floor.shape == (P,) and not (np.isfinite(floor).all() and (floor > 0).all()):
            problems.append("terms.floor: not all finite and > 0")
        if not np.isfinite(p_ref).all():
            problems.append("terms.p_ref: contains NaN or inf")
        flags = FLAG_TERMS
    else:
        E = F = np.zeros((n, 0))
        Ec = np.zeros((ny, 0))
        p_ref = floor = np.zeros(0)
        colp = np.zeros(0, np.intp)
        mount_names = []
        P = R = 0
        flags = 0
    for nm, M in (("A", A), ("B", B), ("C", C), ("D", D), ("E", E), ("F", F), ("Ec", Ec)):
        if M.size and not np.isfinite(M).all():
            problems.append(f"{nm}: contains NaN or inf")
    if delays.size and not (np.isfinite(delays).all() and (delays >= 0).all()):
        problems.append("input_delays: not all finite and >= 0 s")
    for nm, v, hi in (("n", n, MAX_STATES), ("n_u", nu, MAX_CHANNELS), ("n_y", ny, MAX_OUTPUTS),
                      ("n_phys", n_phys, MAX_PHYS), ("n_mount", P, MAX_MOUNT),
                      ("n_cols", R, MAX_COLS), ("n_vars", len(variables), MAX_VARS)):
        if v > hi:
            problems.append(f"{nm} = {v} exceeds the limit {hi}")
    if not isinstance(description, str) or "\0" in description or len(
            description.encode("utf-8")) > MAX_DESCRIPTION:
        problems.append(f"description: not a string without NUL of at most {MAX_DESCRIPTION} "
                        "bytes")
    if not (isinstance(fingerprint, str) and _HEX64.fullmatch(fingerprint)):
        problems.append(f"fingerprint {fingerprint!r}: not 64 lowercase hex digits")
    for nm in physical_inputs + mount_names:
        if not nm or "\0" in nm or len(nm.encode("utf-8")) > MAX_STRING:
            problems.append(f"input name {nm!r}: empty, with a NUL or too long")
    problems += _check_variables(variables, n_phys, P, ny)
    modal_floats, modal_ints = [], b""
    if modal is not None:
        lam_c = np.asarray(modal.lam_c, complex).reshape(-1)
        lam_r = np.asarray(modal.lam_r, float).reshape(-1)
        n_int = len(modal.integrators)
        modal_floats = [lam_c.real, lam_c.imag, lam_r] + [
            _f64(getattr(modal, k)) for k in ("Pm", "Pmi", "Bs", "Rs", "Cs")]
        for nm, M, shape in (("Pm", modal_floats[3], (n, n)), ("Pmi", modal_floats[4], (n, n)),
                             ("Bs", modal_floats[5], (n, nu)),
                             ("Rs", modal_floats[6], (n_int, n - n_int)),
                             ("Cs", modal_floats[7], (ny, n))):
            if M.shape != shape:
                problems.append(f"modal.{nm}: shape {M.shape}, expected {shape}")
        if 2 * lam_c.size + lam_r.size + n_int != n or n_int >= n:
            problems.append(f"modal: {lam_c.size} pairs, {lam_r.size} real roots and {n_int} "
                            f"integrators for {n} states")
        if not all(np.isfinite(M).all() for M in modal_floats) or not (lam_c.imag > 0).all():
            problems.append("modal: not all finite, or a pair's root with Im <= 0")
        modal_ints = np.array([lam_c.size, lam_r.size, n_int], dtype="<i4").tobytes()
        flags |= FLAG_MODAL
    if problems:
        raise ValueError("model_blob: invalid model:\n  - " + "\n  - ".join(problems))

    vs = list(variables)
    floats = b"".join(np.ascontiguousarray(a, dtype="<f8").tobytes() for a in (
        A, B, C, D, delays, E, F, Ec, p_ref, floor,
        np.array([float(v.start) for v in vs]), np.array([float(v.lo) for v in vs]),
        np.array([float(v.hi) for v in vs]), *modal_floats))
    ints = (src.astype("<i4").tobytes() + np.asarray(colp, dtype="<i4").tobytes()
            + np.array([v.vr for v in vs], dtype="<u4").tobytes()
            + np.array([v.kind for v in vs], dtype="<i4").tobytes()
            + np.array([v.type for v in vs], dtype="<i4").tobytes()
            + np.array([v.index for v in vs], dtype="<i4").tobytes() + modal_ints)

    def s(text: str | None) -> bytes:
        if text is None:
            return struct.pack("<I", _NO_STRING)
        b = text.encode("utf-8")
        return struct.pack("<I", len(b)) + b

    strs = b"".join([s(description), s(fingerprint)] + [s(x) for x in physical_inputs]
                    + [s(x) for x in mount_names] + [s(v.name) for v in vs]
                    + [s(v.sstart) for v in vs])
    payload = floats + ints + strs
    if HEADER_SIZE + len(payload) > MAX_BLOB_BYTES:
        raise ValueError(f"model_blob: {HEADER_SIZE + len(payload)} bytes exceed the limit "
                         f"{MAX_BLOB_BYTES}")
    head = _HEAD.pack(BLOB_MAGIC, BLOB_VERSION, HEADER_SIZE, n, nu, ny, n_phys, P, R, len(vs),
                      flags, len(floats), len(ints), len(strs), len(payload),
                      zlib.crc32(payload), 0)[:84]
    head += struct.pack("<I", zlib.crc32(head)) + bytes(HEADER_SIZE - 88)
    return head + payload


class _Reader:
    def __init__(self, data: bytes, start: int, end: int, what: str):
        self.data, self.pos, self.end, self.what = data, start, end, what

    def take(self, count: int, what: str) -> bytes:
        if count < 0 or self.pos + count > self.end:
            raise ValueError(f"parse_blob: the {self.what} section ends inside {what}")
        b = self.data[self.pos:self.pos + count]
        self.pos += count
        return b

    def array(self, dtype: str, shape: tuple[int, ...], what: str) -> np.ndarray:
        count = int(np.prod(shape)) if shape else 1
        size = np.dtype(dtype).itemsize
        return np.frombuffer(self.take(count * size, what), dtype=dtype).reshape(shape).astype(
            dtype[1:] if dtype[0] == "<" else dtype)

    def string(self, what: str, limit: int = MAX_STRING, allow_none: bool = False):
        (k,) = struct.unpack("<I", self.take(4, what))
        if k == _NO_STRING and allow_none:
            return None
        if k > limit:
            raise ValueError(f"parse_blob: {what}: length {k} exceeds the limit {limit}")
        b = self.take(k, what)
        if b"\0" in b:
            raise ValueError(f"parse_blob: {what}: contains a NUL byte")
        try:
            return b.decode("utf-8")
        except UnicodeDecodeError:
            raise ValueError(f"parse_blob: {what}: not UTF-8") from None


def parse_blob(data: bytes) -> dict[str, Any]:
    """Read and check a model blob (the layout of the module docstring).

    Returns
    -------
    dict
        ``version, n, nu, ny, n_phys, n_mount, n_cols, A, B, C, D, delays,
        src, E, F, Ec, p_ref, floor, column_param, physical_inputs,
        mount_names, variables`` (tuple of :class:`NativeVar`),
        ``description, fingerprint, has_terms``, and ``modal``: None, or the
        modal form's arrays (``lam_re, lam_im, lam_r, Pm, Pmi, Bs, Rs, Cs``).

    Raises
    ------
    ValueError
        The first problem found, named (size, magic, version, checksum, a
        dimension or value out of range, ...).
    """
    data = bytes(data)
    if len(data) < HEADER_SIZE:
        raise ValueError(f"parse_blob: {len(data)} bytes, shorter than the {HEADER_SIZE}-byte "
                         "header")
    if len(data) > MAX_BLOB_BYTES:
        raise ValueError(f"parse_blob: {len(data)} bytes exceed the limit {MAX_BLOB_BYTES}")
    (magic, version, hsize, n, nu, ny, n_phys, P, R, n_vars, flags, fb, ib, sb, pb, pcrc,
     hcrc) = _HEAD.unpack_from(data)
    if magic != BLOB_MAGIC:
        raise ValueError(f"parse_blob: magic {magic!r} (expected {BLOB_MAGIC!r}): not a model "
                         "blob")
    if version != BLOB_VERSION:
        raise ValueError(f"parse_blob: version {version} (this reader reads {BLOB_VERSION})")
    if zlib.crc32(data[:84]) != hcrc:
        raise ValueError("parse_blob: header checksum mismatch (the header is corrupted)")
    if hsize != HEADER_SIZE or any(data[88:HEADER_SIZE]):
        raise ValueError("parse_blob: header size or reserved bytes are not as specified")
    for nm, v, lo, hi in (("n", n, 1, MAX_STATES), ("nu", nu, 0, MAX_CHANNELS),
                          ("ny", ny, 0, MAX_OUTPUTS), ("n_phys", n_phys, 0, MAX_PHYS),
                          ("n_mount", P, 0, MAX_MOUNT), ("n_cols", R, 0, MAX_COLS),
                          ("n_vars", n_vars, 0, MAX_VARS)):
        if not lo <= v <= hi:
            raise ValueError(f"parse_blob: {nm} = {v} (allowed: {lo} .. {hi})")
    if flags & ~(FLAG_TERMS | FLAG_MODAL) or (not flags & FLAG_TERMS and (P or R)):
        raise ValueError(f"parse_blob: flags {flags:#x} do not match n_mount = {P}, "
                         f"n_cols = {R}")
    want_fb = 8 * (n * n + n * nu + ny * n + ny * nu + nu + 2 * n * R + ny * R + 2 * P
                   + 3 * n_vars)
    want_ib = 4 * (nu + R + 4 * n_vars)
    n_pair = n_real = n_int = 0
    if flags & FLAG_MODAL:
        want_ib += 12
        if ib != want_ib or HEADER_SIZE + fb + ib > len(data):
            raise ValueError(f"parse_blob: the integer section of {ib} bytes does not hold the "
                             f"modal form's sizes ({want_ib} bytes needed)")
        n_pair, n_real, n_int = struct.unpack_from("<iii", data, HEADER_SIZE + fb + ib - 12)
        if min(n_pair, n_real, n_int) < 0 or 2 * n_pair + n_real + n_int != n or n_int >= n:
            raise ValueError(f"parse_blob: modal form of {n_pair} pairs, {n_real} real roots "
                             f"and {n_int} integrators for {n} states")
        want_fb += 8 * (2 * n_pair + n_real + 2 * n * n + n * nu + n_int * (n - n_int) + ny * n)
    if fb != want_fb or ib != want_ib:
        raise ValueError(f"parse_blob: float/integer sections of {fb}/{ib} bytes, the "
                         f"dimensions need {want_fb}/{want_ib}")
    if pb != fb + ib + sb:
        raise ValueError("parse_blob: payload length is not the sum of its sections")
    if len(data) != HEADER_SIZE + pb:
        raise ValueError(f"parse_blob: {len(data)} bytes, the header says "
                         f"{HEADER_SIZE + pb} (truncated or with trailing bytes)")
    payload = data[HEADER_SIZE:]
    if zlib.crc32(payload) != pcrc:
        raise ValueError("parse_blob: payload checksum mismatch (the blob is corrupted)")

    f = _Reader(data, HEADER_SIZE, HEADER_SIZE + fb, "float")
    out: dict[str, Any] = {"version": version, "n": n, "nu": nu, "ny": ny, "n_phys": n_phys,
                           "n_mount": P, "n_cols": R, "has_terms": bool(flags & FLAG_TERMS)}
    for nm, shape in (("A", (n, n)), ("B", (n, nu)), ("C", (ny, n)), ("D", (ny, nu)),
                      ("delays", (nu,)), ("E", (n, R)), ("F", (n, R)), ("Ec", (ny, R)),
                      ("p_ref", (P,)), ("floor", (P,)), ("start", (n_vars,)),
                      ("lo", (n_vars,)), ("hi", (n_vars,))):
        out[nm] = f.array("<f8", shape, nm)
    out["modal"] = None
    if flags & FLAG_MODAL:
        md = {nm: f.array("<f8", shape, "modal " + nm) for nm, shape in (
            ("lam_re", (n_pair,)), ("lam_im", (n_pair,)), ("lam_r", (n_real,)), ("Pm", (n, n)),
            ("Pmi", (n, n)), ("Bs", (n, nu)), ("Rs", (n_int, n - n_int)), ("Cs", (ny, n)))}
        if not all(np.isfinite(v).all() for v in md.values()) or not (md["lam_im"] > 0).all():
            raise ValueError("parse_blob: the modal form is not all finite, or a pair's root "
                             "has Im <= 0")
        out["modal"] = md
    for nm in ("A", "B", "C", "D", "E", "F", "Ec", "p_ref"):
        if not np.isfinite(out[nm]).all():
            raise ValueError(f"parse_blob: {nm} contains NaN or inf")
    if not (np.isfinite(out["delays"]).all() and (out["delays"] >= 0).all()):
        raise ValueError("parse_blob: delays are not all finite and >= 0")
    if not (np.isfinite(out["floor"]).all() and (out["floor"] > 0).all()):
        raise ValueError("parse_blob: floor is not all finite and > 0")
    g = _Reader(data, HEADER_SIZE + fb, HEADER_SIZE + fb + ib, "integer")
    src = g.array("<i4", (nu,), "src")
    colp = g.array("<i4", (R,), "column_param")
    vr = g.array("<u4", (n_vars,), "vr")
    kind = g.array("<i4", (n_vars,), "kind")
    typ = g.array("<i4", (n_vars,), "type")
    index = g.array("<i4", (n_vars,), "index")
    if src.size and (src.min() < 0 or src.max() >= n_phys):
        raise ValueError(f"parse_blob: src outside 0 .. {n_phys - 1}")
    if colp.size and (colp.min() < 0 or colp.max() >= P):
        raise ValueError(f"parse_blob: column_param outside 0 .. {P - 1}")
    s = _Reader(data, HEADER_SIZE + fb + ib, HEADER_SIZE + pb, "string")
    out["description"] = s.string("description", MAX_DESCRIPTION)
    out["fingerprint"] = s.string("fingerprint")
    if not _HEX64.fullmatch(out["fingerprint"]):
        raise ValueError("parse_blob: fingerprint is not 64 lowercase hex digits")
    out["physical_inputs"] = tuple(s.string(f"physical input name {i}") for i in range(n_phys))
    out["mount_names"] = tuple(s.string(f"mount name {i}") for i in range(P))
    names = [s.string(f"name of variable {i}") for i in range(n_vars)]
    sstart = [s.string(f"string start of variable {i}", allow_none=True) for i in range(n_vars)]
    if s.pos != s.end:
        raise ValueError("parse_blob: bytes left over at the end of the string section")
    for nm in out["physical_inputs"] + out["mount_names"]:
        if not nm:
            raise ValueError("parse_blob: an input name is empty")
    variables = tuple(NativeVar(names[i], int(vr[i]), int(kind[i]), int(typ[i]), int(index[i]),
                                float(out["start"][i]), float(out["lo"][i]), float(out["hi"][i]),
                                sstart[i]) for i in range(n_vars))
    problems = _check_variables(variables, n_phys, P, ny)
    if problems:
        raise ValueError("parse_blob: " + problems[0])
    out.update(src=src, column_param=colp, variables=variables)
    for k in ("start", "lo", "hi"):
        del out[k]
    return out
