"""The aircraft file: a bounded, non-blocking read of a regular UTF-8 TOML
file, the built-in example, and overrides of a validated aircraft."""

from __future__ import annotations

import dataclasses
import os
import stat
import sys
from collections.abc import Mapping
from pathlib import Path

from .. import limits
from .checks import _problem_key, check, parse_aircraft
from .reader import _nesting_depth, _show
from .schema import Aircraft, AircraftError

try:
    import tomllib
except ModuleNotFoundError:     # Python 3.10: the backport (a dependency there)
    try:
        import tomli as tomllib
    except ModuleNotFoundError:
        raise ModuleNotFoundError(
            f"epw_mmae reads TOML with tomllib (Python 3.11+) or, on Python "
            f"{sys.version_info[0]}.{sys.version_info[1]}, its backport tomli, which is not "
            "installed: pip install tomli", name="tomli") from None


# --------------------------------------------------------------------------
# reading the file: a bounded, non-blocking read of a regular UTF-8 file
# --------------------------------------------------------------------------

_FILE_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"),
               (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
               (stat.S_ISSOCK, "a socket"))


def _file_kind(mode: int) -> str:
    """What a non-regular file is, in words (``a FIFO``, ``a directory``, ...)."""
    for test, name in _FILE_KINDS:
        if test(mode):
            return name
    return "a special file"


def _size_words(n_bytes: int) -> str:
    """A size in words: ``5 MB``, ``20 kB``, ``312 bytes`` (decimal units)."""
    if n_bytes >= 1_000_000:
        return f"{n_bytes / 1e6:.3g} MB"
    if n_bytes >= 1000:
        return f"{n_bytes / 1e3:.3g} kB"
    return f"{n_bytes} bytes"


def _too_large(n_bytes: int | None) -> str:
    lim = limits.AIRCRAFT_FILE_MAX_BYTES
    size = (f"is {_size_words(n_bytes)} ({n_bytes} bytes)" if n_bytes is not None
            else f"is more than {lim} bytes")
    return f"{size}, larger than the {_size_words(lim)} limit ({lim} bytes)"


def _read_text(path: Path) -> str:
    """The text of an aircraft file, read safely.

    Only a regular file is opened (checked with ``stat`` before opening, and
    on the open descriptor, opened non-blocking so that a FIFO swapped in
    between cannot block); at most ``limits.AIRCRAFT_FILE_MAX_BYTES`` + 1
    bytes are read; the bytes must be UTF-8 text without NUL characters.

    Raises
    ------
    AircraftError
        One problem naming the file and the cause.
    """
    name = str(path)
    lim = limits.AIRCRAFT_FILE_MAX_BYTES

    def fail(cause: str) -> AircraftError:
        return AircraftError([f"aircraft: {name!r} {cause}"], name)

    try:
        st = os.stat(path)
    except (OSError, ValueError) as exc:      # ValueError: a NUL character in the path
        raise fail(f"cannot be read ({getattr(exc, 'strerror', None) or exc})") from None
    if not stat.S_ISREG(st.st_mode):
        raise fail(f"is {_file_kind(st.st_mode)}, not a regular file")
    if st.st_size > lim:
        raise fail(_too_large(st.st_size))
    flags = (os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
             | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_BINARY", 0))
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        raise fail(f"cannot be read ({exc.strerror or exc})") from None
    chunks = []
    try:
        st = os.fstat(fd)     # the file opened, which may not be the one checked above
        if not stat.S_ISREG(st.st_mode):
            raise fail(f"is {_file_kind(st.st_mode)}, not a regular file")
        if st.st_size > lim:
            raise fail(_too_large(st.st_size))
        remaining = lim + 1
        while remaining > 0:
            chunk = os.read(fd, min(remaining, 1 << 16))
            if not chunk:
                break
            chunks.append(chunk)
            remaining -= len(chunk)
    except OSError as exc:
        raise fail(f"cannot be read ({exc.strerror or exc})") from None
    finally:
        os.close(fd)
    raw = b"".join(chunks)
    if len(raw) > lim:
        raise fail(_too_large(None))
    nul = raw.find(b"\0")
    if nul >= 0:
        raise fail(f"is not UTF-8 text (binary?): a NUL byte at offset {nul}")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise fail(f"is not UTF-8 text (binary?): byte 0x{raw[exc.start]:02x} at offset "
                   f"{exc.start} is not valid UTF-8") from None


def _bracket_depth(text: str) -> int:
    """Deepest nesting of ``[`` and ``{`` in TOML text, outside strings and
    comments (used to put a number on a file too deep for the parser)."""
    depth = deepest = 0
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c == "#":
            j = text.find("\n", i)
            i = n if j < 0 else j
        elif c in "\"'":
            quote = c * 3 if text.startswith(c * 3, i) else c
            i += len(quote)
            while i < n and not text.startswith(quote, i):
                if c == '"' and text[i] == "\\":
                    i += 1              # an escape in a basic string
                elif len(quote) == 1 and text[i] == "\n":
                    break               # an unterminated one-line string
                i += 1
            i += len(quote) - 1
        elif c in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif c in "]}":
            depth = max(depth - 1, 0)
        i += 1
    return deepest


def _parse_toml(text: str, name: str) -> dict:
    """Parse TOML text, its nesting at most ``limits.TOML_MAX_DEPTH`` levels.

    Raises
    ------
    AircraftError
        One problem naming the file and the cause.
    """
    lim = limits.TOML_MAX_DEPTH

    def fail(cause: str) -> AircraftError:
        return AircraftError([f"aircraft: {name!r} {cause}"], name)

    try:
        data = tomllib.loads(text)
    except RecursionError:
        depth = _bracket_depth(text)
        raise fail(f"nests {depth} levels deep (allowed: {lim})" if depth > lim else
                   f"nests too deeply for the TOML reader (allowed: {lim} levels)") from None
    except MemoryError:
        raise fail("is too large or too deeply nested to read (out of memory)") from None
    except ValueError as exc:     # TOMLDecodeError, or an integer of more than 4300 digits
        bom = (": it starts with a byte-order mark (save it as UTF-8 without BOM)"
               if text.startswith("\ufeff") else "")
        raise fail(f"is not valid TOML ({exc}){bom}") from None
    depth = _nesting_depth(data)
    if depth > lim:
        raise fail(f"nests {depth} levels deep (allowed: {lim})")
    return data


def load_aircraft(path: str | Path | None = None) -> Aircraft:
    """Read and validate an aircraft file.

    Parameters
    ----------
    path : str or Path, optional
        A TOML file; ``None`` or ``""`` for the built-in example
        (An-124-class half aircraft).  It must be a regular file (not a
        directory, FIFO or device) of at most
        ``limits.AIRCRAFT_FILE_MAX_BYTES`` bytes of UTF-8 text, nested at
        most ``limits.TOML_MAX_DEPTH`` levels deep.

    Raises
    ------
    AircraftError
        With every problem found, including an unreadable file.
    """
    if path is None or str(path) == "":
        return example_aircraft()
    p = Path(path)
    data = _parse_toml(_read_text(p), str(p))
    return parse_aircraft(data, str(p))


def example_path() -> Path:
    """Path of the built-in example aircraft file."""
    # relative to this file, not importlib.resources by package name: the FMU
    # loads the package under a private name of its own (fmu_src/EnginePylonWing.py)
    return Path(__file__).resolve().parents[1] / "data" / "an124.toml"


def example_aircraft() -> Aircraft:
    """The built-in An-124-class example (half aircraft, symmetric case)."""
    data = tomllib.loads(example_path().read_text(encoding="utf-8"))
    return parse_aircraft(data, "built-in example an124.toml")


def with_overrides(ac: Aircraft, *, fuel_fraction: float | None = None, n_modes: int | None = None,
                   engines: Mapping[str, Mapping[str, float]] | None = None) -> Aircraft:
    """A copy of ``ac`` with run-time settings changed, validated again.

    Parameters
    ----------
    fuel_fraction : float, optional
        Wing fuel fraction [1].
    n_modes : int, optional
        Retained elastic base modes.
    engines : mapping, optional
        ``{engine name: {"l_x1": ..., "l_x2": ..., "H_p": ..., "mass": ...}}``
        [m, m, N m s, kg].
    """
    changes = {}
    problems = []

    def number(name: str, v) -> float:
        try:
            return float(v)
        except (TypeError, ValueError, OverflowError):
            problems.append(f"{name}: {_show(v)} is not a number")
            return float("nan")

    if fuel_fraction is not None:
        changes["fuel_fraction"] = number("fuel_fraction", fuel_fraction)
    if n_modes is not None:
        changes["n_modes"] = n_modes
    if engines:
        new = []
        names = {e.name for e in ac.engines}
        for name in engines:
            if name not in names:
                problems.append(f"engines.{name}: no such engine (engines: {sorted(names)})")
        for e in ac.engines:
            ch = dict(engines.get(e.name, {}))
            bad = set(ch) - {"l_x1", "l_x2", "H_p", "mass"}
            for k in bad:
                problems.append(f"engines.{e.name}.{k}: cannot be overridden "
                                "(allowed: l_x1, l_x2, H_p, mass)")
                ch.pop(k)
            new.append(dataclasses.replace(
                e, **{k: number(f"engines.{e.name}.{k}", v) for k, v in ch.items()}))
        changes["engines"] = tuple(new)
    out = dataclasses.replace(ac, **changes)
    named = [_problem_key(p) for p in problems]
    problems += [p for p in check(out) if _problem_key(p) not in named]
    if problems:
        raise AircraftError(problems, "run-time settings")
    return out
