"""Load-case campaigns: typed values out of the campaign file's nested
tables, every problem recorded by its key path, with the value and the
allowed range (the campaign file's :class:`Reader`)."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

__all__ = ["Reader"]

# --------------------------------------------------------------------------
# reading values with every problem collected
# --------------------------------------------------------------------------

def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _short(v: Any, limit: int = 60) -> str:
    """``repr(v)`` cut to about ``limit`` characters for a message."""
    r = repr(v)
    return r if len(r) <= limit else f"{r[:limit - 20]}... ({len(r)} characters)"


class Reader:
    """Typed values out of nested tables, problems recorded by key path."""

    def __init__(self):
        self.problems: list[str] = []

    def add(self, msg: str) -> None:
        self.problems.append(msg)

    def unknown(self, d: Mapping, allowed: Iterable[str], path: str) -> None:
        """Unknown keys of ``d``; a ``note`` (free text) must be text."""
        allowed = sorted(set(allowed))
        for k in d:
            if k not in allowed:
                self.add(f"{path}{k}: unknown key (allowed: {', '.join(allowed)})")
            elif k == "note" and not isinstance(d[k], str):
                self.add(f"{path}{k}: {_short(d[k])} is not a string (a note is text)")

    def table(self, d: Mapping, key: str, path: str, required: bool = False) -> dict:
        if key not in d:
            if required:
                self.add(f"{path}{key}: missing (a table is required)")
            return {}
        v = d[key]
        if not isinstance(v, dict):
            self.add(f"{path}{key}: {v!r} is not a table")
            return {}
        return v

    def number(self, d: Mapping, key: str, path: str, *, default=None, lo=None, hi=None,
               lo_open=False, hi_open=False, unit: str = "") -> float:
        if key not in d:
            if default is None:
                self.add(f"{path}{key}: missing (a number is required)")
                return float("nan")
            return float(default)
        return self.check_number(d[key], f"{path}{key}", lo, hi, lo_open, hi_open, unit)

    def check_number(self, v, name, lo=None, hi=None, lo_open=False, hi_open=False,
                     unit: str = "") -> float:
        u = f" {unit}" if unit else ""
        if not _is_number(v) or not math.isfinite(float(v)):
            self.add(f"{name}: {v!r} is not a finite number{_allowed(lo, hi, lo_open, hi_open, u)}")
            return float("nan")
        v = float(v)
        bad = ((lo is not None and (v < lo or (lo_open and v == lo)))
               or (hi is not None and (v > hi or (hi_open and v == hi))))
        if bad:
            self.add(f"{name}: {v!r}{u} is out of range{_allowed(lo, hi, lo_open, hi_open, u)}")
        return v

    def integer(self, d: Mapping, key: str, path: str, *, default=None, lo=None,
                hi=None) -> int:
        if key not in d:
            if default is None:
                self.add(f"{path}{key}: missing (an integer is required)")
                return 0
            return int(default)
        v = d[key]
        if isinstance(v, bool) or not isinstance(v, int):
            self.add(f"{path}{key}: {v!r} is not an integer{_allowed(lo, hi, False, False, '')}")
            return 0
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            self.add(f"{path}{key}: {v!r} is out of range{_allowed(lo, hi, False, False, '')}")
        return int(v)

    def boolean(self, d: Mapping, key: str, path: str, default: bool) -> bool:
        if key not in d:
            return default
        v = d[key]
        if not isinstance(v, bool):
            self.add(f"{path}{key}: {v!r} is not a boolean (allowed: true, false)")
            return default
        return v

    def string(self, d: Mapping, key: str, path: str, *, default=None, choices=None) -> str:
        if key not in d:
            if default is None:
                self.add(f"{path}{key}: missing (a string is required)")
                return ""
            return default
        v = d[key]
        if not isinstance(v, str):
            self.add(f"{path}{key}: {v!r} is not a string")
            return default or ""
        if choices is not None and v not in choices:
            self.add(f"{path}{key}: {v!r} is not allowed (allowed: {', '.join(choices)})")
        return v

    def number_list(self, d: Mapping, key: str, path: str, *, default=None, lo=None, hi=None,
                    lo_open=False, hi_open=False, unit="", min_len: int = 1) -> tuple:
        if key not in d:
            if default is None:
                self.add(f"{path}{key}: missing (a list of numbers is required)")
                return ()
            return tuple(default)
        v = d[key]
        if not isinstance(v, list):
            self.add(f"{path}{key}: {v!r} is not a list of numbers")
            return ()
        if len(v) < min_len:
            self.add(f"{path}{key}: {v!r} has fewer than {min_len} entries")
        out = [self.check_number(x, f"{path}{key}[{i}]", lo, hi, lo_open, hi_open, unit)
               for i, x in enumerate(v)]
        if len({x for x in out if math.isfinite(x)}) < len([x for x in out if math.isfinite(x)]):
            self.add(f"{path}{key}: {v!r} has repeated values")
        return tuple(out)

    def string_list(self, d: Mapping, key: str, path: str, *, default=None, choices=None,
                    min_len: int = 1) -> tuple:
        if key not in d:
            if default is None:
                self.add(f"{path}{key}: missing (a list of strings is required)")
                return ()
            return tuple(default)
        v = d[key]
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            self.add(f"{path}{key}: {v!r} is not a list of strings")
            return ()
        if len(v) < min_len:
            self.add(f"{path}{key}: {v!r} has fewer than {min_len} entries")
        if choices is not None:
            for i, x in enumerate(v):
                if x not in choices:
                    self.add(f"{path}{key}[{i}]: {x!r} is not allowed (allowed: "
                             f"{', '.join(choices)})")
        if len(set(v)) < len(v):
            self.add(f"{path}{key}: {v!r} has repeated entries")
        return tuple(v)


def _allowed(lo, hi, lo_open, hi_open, u) -> str:
    if lo is None and hi is None:
        return ""
    parts = []
    if lo is not None:
        parts.append(f"{'>' if lo_open else '>='} {lo:g}{u}")
    if hi is not None:
        parts.append(f"{'<' if hi_open else '<='} {hi:g}{u}")
    return f" (allowed: {' and '.join(parts)})"


