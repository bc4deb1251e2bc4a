"""The FMU's saved state as bytes: a checked layout that cannot execute anything.

A state is a tree of plain values (numbers, text, booleans, lists, tables)
and float64 arrays.  Its bytes (little-endian):

=========  =======================================================
 8 bytes   magic ``EPWFMUST``
 uint32    format version (:data:`STATE_VERSION`)
 uint32    length of the JSON header [bytes], at most :data:`STATE_MAX_JSON`
 uint32    number of arrays
 uint64    total length [bytes], at most :data:`STATE_MAX_BYTES`
 JSON      ``{"format": ..., "arrays": [shape, ...], "state": tree}``, the
           arrays replaced by ``{"$array": k}`` and non-finite floats by
           ``{"$float": "nan"}``
 float64   the arrays, one after the other
 uint32    CRC-32 (zlib) of everything before it
=========  =======================================================

:func:`decode_state` checks the layout, the lengths and the checksum and
gives back the tree; what the tree holds is checked by whoever restores it
(:meth:`epw_mmae.component.Component.check_state`).  Never pickle: saved
states are files that people share.  No I/O here.
"""

from __future__ import annotations

import json
import math
import struct
import zlib

import numpy as np

__all__ = [
    "STATE_MAGIC",
    "STATE_MAX_BYTES",
    "STATE_MAX_JSON",
    "STATE_VERSION",
    "decode_state",
    "encode_state",
]

STATE_MAGIC = b"EPWFMUST"
STATE_VERSION = 1
_STATE_HEAD = struct.Struct("<8sIIIQ")
STATE_MAX_BYTES = 64 << 20
STATE_MAX_JSON = 1 << 20


def _flatten(obj, arrays):
    """JSON-able tree with the float arrays replaced by {"$array": k}."""
    if isinstance(obj, np.ndarray):
        arrays.append(np.ascontiguousarray(obj, dtype="<f8"))
        return {"$array": len(arrays) - 1}
    if isinstance(obj, dict):
        return {str(k): _flatten(v, arrays) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_flatten(v, arrays) for v in obj]
    if isinstance(obj, (float, np.floating)):
        obj = float(obj)
        return obj if math.isfinite(obj) else {"$float": repr(obj)}
    if isinstance(obj, (np.integer,)):
        return int(obj)
    return obj


def _unflatten(obj, arrays):
    if isinstance(obj, dict):
        if set(obj) == {"$array"}:
            k = obj["$array"]
            if not isinstance(k, int) or isinstance(k, bool) or not 0 <= k < len(arrays):
                raise ValueError(f"array reference {k!r} out of range")
            return arrays[k]
        if set(obj) == {"$float"}:
            if obj["$float"] not in ("nan", "inf", "-inf"):
                raise ValueError(f"float {obj['$float']!r}")
            return float(obj["$float"])
        return {k: _unflatten(v, arrays) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_unflatten(v, arrays) for v in obj]
    return obj


def encode_state(state: dict) -> bytes:
    """Bytes of a state tree (plain values and float64 arrays)."""
    arrays: list = []
    tree = _flatten(state, arrays)
    meta = {"format": "EnginePylonWing FMU state", "arrays": [list(a.shape) for a in arrays],
            "state": tree}
    js = json.dumps(meta, allow_nan=False, separators=(",", ":")).encode("utf-8")
    body = b"".join(a.tobytes() for a in arrays)
    total = _STATE_HEAD.size + len(js) + len(body) + 4
    head = _STATE_HEAD.pack(STATE_MAGIC, STATE_VERSION, len(js), len(arrays), total)
    blob = head + js + body
    return blob + struct.pack("<I", zlib.crc32(blob) & 0xFFFFFFFF)


def decode_state(data: bytes) -> dict:
    """The state tree of :func:`encode_state` bytes; ValueError says what is wrong."""
    if not isinstance(data, (bytes, bytearray)):
        # ValueError like every other refusal: the caller reports it as a bad state
        raise ValueError("not bytes")  # noqa: TRY004
    n = len(data)
    if n < _STATE_HEAD.size + 4:
        raise ValueError(f"{n} bytes is too short for an EnginePylonWing state")
    if n > STATE_MAX_BYTES:
        raise ValueError(f"{n} bytes is larger than the limit of {STATE_MAX_BYTES} bytes")
    magic, version, njs, narr, total = _STATE_HEAD.unpack_from(data, 0)
    if magic != STATE_MAGIC:
        raise ValueError("not an EnginePylonWing FMU state (wrong magic bytes)")
    if version != STATE_VERSION:
        raise ValueError(f"state format version {version} (this FMU reads version "
                         f"{STATE_VERSION})")
    if total != n:
        raise ValueError(f"the state says it is {total} bytes long, it is {n} (truncated?)")
    crc = struct.unpack_from("<I", data, n - 4)[0]
    if zlib.crc32(bytes(data[:n - 4])) & 0xFFFFFFFF != crc:
        raise ValueError("checksum mismatch: the state bytes are corrupted")
    if njs > STATE_MAX_JSON or _STATE_HEAD.size + njs > n - 4:
        raise ValueError(f"header length {njs} is out of range")
    try:
        meta = json.loads(bytes(data[_STATE_HEAD.size:_STATE_HEAD.size + njs]).decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise ValueError(f"the header is not valid JSON ({type(exc).__name__})") from None
    if not isinstance(meta, dict) or meta.get("format") != "EnginePylonWing FMU state":
        raise ValueError("the header does not describe an EnginePylonWing FMU state")
    shapes = meta.get("arrays")
    if not isinstance(shapes, list) or len(shapes) != narr:
        raise ValueError("the array table does not match the header")
    off = _STATE_HEAD.size + njs
    arrays = []
    for shp in shapes:
        if (not isinstance(shp, list) or len(shp) > 2
                or not all(isinstance(d, int) and not isinstance(d, bool) and 0 <= d <= 1 << 24
                           for d in shp)):
            raise ValueError(f"array shape {shp!r} is not allowed")
        count = 1
        for d in shp:
            count *= d
        end = off + 8 * count
        if end > n - 4:
            raise ValueError("the arrays run past the end of the state")
        arrays.append(np.frombuffer(bytes(data[off:end]), dtype="<f8").reshape(shp).astype(float))
        off = end
    if off != n - 4:
        raise ValueError("the arrays do not fill the state")
    return _unflatten(meta.get("state"), arrays)
