"""The door every data file comes in by: a bounded, non-blocking read of a
regular UTF-8 file, and a TOML or JSON parse with its nesting bounded.

The aircraft file (:mod:`epw_mmae.aircraft`), the harness's mount files
(:mod:`harness.mount_file`) and campaign files (:mod:`harness.campaign.spec`)
are all read here, so that a FIFO, a directory, ``/dev/zero``, a 20 MB file,
bytes that are not UTF-8 or brackets nested ten thousand deep end the same
way whichever file it is: one :class:`InputError` naming the file and the
cause, raised before the parser sees the text.  Nothing here evaluates or
unpickles anything: TOML goes to :mod:`tomllib`, JSON to :mod:`json`, both
of which build plain dicts, lists, strings and numbers.

The errors of the readers derive from :class:`InputError`, so a command line
ends any bad input with one message and exit status 2 (``harness.__main__``).
"""

from __future__ import annotations

import json
import os
import stat
import sys
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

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

__all__ = ["InputError", "is_number", "nesting_depth", "parse_json", "parse_toml", "read_text",
           "show_json", "tomllib"]


class InputError(ValueError):
    """Every problem found in one input (a file, a table of settings),
    raised together.

    Attributes
    ----------
    problems : list of str
        One line per problem, each naming the key, its value and what is
        allowed.
    source : str
        The input, in words (``aircraft file '/x/a.toml'``, ...).
    """

    #: at most this many problems are kept; the rest are counted in one last line
    MAX_PROBLEMS = 100

    def __init__(self, problems: Iterable[str], source: str = "input"):
        problems = list(problems)
        n = len(problems)
        if n > self.MAX_PROBLEMS:
            problems = problems[:self.MAX_PROBLEMS] + [
                f"... and {n - self.MAX_PROBLEMS} more problem(s), not listed"]
        self.problems = problems
        self.source = source
        lines = "\n  - ".join(self.problems)
        super().__init__(f"{n} problem(s) in {source}:\n  - {lines}")

    def __reduce__(self):
        # pickled whole (e.g. from a worker process), not rebuilt from the message
        return type(self), (self.problems, self.source)


def is_number(v: Any) -> bool:
    """A parsed value is a number: an int or a float, not a bool."""
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def show_json(v: Any, limit: int = 60) -> str:
    """A parsed JSON value for a message, as JSON writes strings, booleans
    and null (``"outer.b_d1"``, ``true``, ``null``), numbers and containers as
    Python does; cut to about ``limit`` characters."""
    r = json.dumps(v) if isinstance(v, (str, bool)) or v is None else repr(v)
    return r if len(r) <= limit else f"{r[:limit - 20]}... ({len(r)} characters)"


# --------------------------------------------------------------------------
# reading: a bounded, non-blocking read of a regular UTF-8 file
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


def _too_large(n_bytes: int | None, lim: int) -> str:
    size = (f"is {_size_words(n_bytes)} ({n_bytes} bytes)" if n_bytes is not None
            else f"is more than {lim} bytes")
    return f"{size}, larger than the {_size_words(lim)} limit ({lim} bytes)"


def read_text(path: str | os.PathLike, max_bytes: int,
              fail: Callable[[str], Exception]) -> str:
    """The text of a data file, read safely.

    Only a regular file is opened (checked with ``stat`` before opening, and
    on the open descriptor, opened non-blocking so that a FIFO swapped in
    between cannot block); at most ``max_bytes`` + 1 bytes are read; the
    bytes must be UTF-8 text without NUL characters.

    Parameters
    ----------
    path : path
    max_bytes : int
        Largest size accepted [bytes].
    fail : callable
        ``fail(cause)`` returns the exception to raise, ``cause`` completing
        a sentence about the file (``"is a FIFO, not a regular file"``).
    """
    def read() -> bytes:
        try:
            st = os.stat(path)
        except (OSError, ValueError) as exc:      # ValueError: a NUL character in the path
            raise fail(f"cannot be read ({getattr(exc, 'strerror', None) or exc})") from None
        if not stat.S_ISREG(st.st_mode):
            raise fail(f"is {_file_kind(st.st_mode)}, not a regular file")
        if st.st_size > max_bytes:
            raise fail(_too_large(st.st_size, max_bytes))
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
            if st.st_size > max_bytes:
                raise fail(_too_large(st.st_size, max_bytes))
            remaining = max_bytes + 1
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
        return b"".join(chunks)

    raw = read()
    if len(raw) > max_bytes:
        raise fail(_too_large(None, max_bytes))
    nul = raw.find(b"\0")
    if nul >= 0:
        raise fail(f"is not UTF-8 text (binary?): a NUL byte at offset {nul}")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise fail(f"is not UTF-8 text (binary?): byte 0x{raw[exc.start]:02x} at offset "
                   f"{exc.start} is not valid UTF-8") from None


# --------------------------------------------------------------------------
# parsing, the nesting bounded
# --------------------------------------------------------------------------

def bracket_depth(text: str, toml: bool = True) -> int:
    """Deepest nesting of ``[`` and ``{`` in TOML (``toml``) or JSON text,
    outside strings (and TOML comments), measured in one pass without
    recursion, so a file too deep for a parser is refused before it is parsed."""
    depth = deepest = 0
    i, n = 0, len(text)
    quotes = "\"'" if toml else '"'
    while i < n:
        c = text[i]
        if toml and c == "#":
            j = text.find("\n", i)
            i = n if j < 0 else j
        elif c in quotes:
            quote = c * 3 if toml and text.startswith(c * 3, i) else c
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


def nesting_depth(data: Any) -> int:
    """Deepest nesting of tables and arrays in parsed data (the document
    itself is level 0, ``a = [[1]]`` is 2), with an explicit stack: any depth
    is measured without recursion."""
    deepest = 0
    stack = [(data, 0)]
    while stack:
        v, d = stack.pop()
        deepest = max(deepest, d)
        if isinstance(v, (dict, list)):
            for x in (v.values() if isinstance(v, dict) else v):
                if isinstance(x, (dict, list)):
                    stack.append((x, d + 1))
    return deepest


def _no_repeats(pairs: list[tuple[str, Any]]) -> dict:
    """A JSON object, a key given twice refused (json keeps the last one
    silently; TOML refuses it too)."""
    out: dict = {}
    for k, v in pairs:
        if k in out:
            raise ValueError(f"the key {k!r} is given twice in one object")
        out[k] = v
    return out


def _parse(text: str, max_depth: int, fail: Callable[[str], Exception], toml: bool) -> Any:
    kind = "TOML" if toml else "JSON"
    # the document's own braces count: JSON's top-level {} is level 1 of the
    # text and level 0 of the data, TOML's tables are not bracketed
    deepest = bracket_depth(text, toml) - (0 if toml else 1)
    if deepest > max_depth:
        raise fail(f"nests {deepest} levels deep (allowed: {max_depth})")
    try:
        data = tomllib.loads(text) if toml else json.loads(text, object_pairs_hook=_no_repeats)
    except RecursionError:
        raise fail(f"nests too deeply for the {kind} reader (allowed: {max_depth} "
                   "levels)") from None
    except MemoryError:
        raise fail("is too large or too deeply nested to read (out of memory)") from None
    except ValueError as exc:     # TOMLDecodeError, JSONDecodeError, an int of > 4300 digits
        bom = (": it starts with a byte-order mark (save it as UTF-8 without BOM)"
               if text.startswith("\ufeff") else "")
        raise fail(f"is not valid {kind} ({exc}){bom}") from None
    depth = nesting_depth(data)
    if depth > max_depth:
        raise fail(f"nests {depth} levels deep (allowed: {max_depth})")
    return data


def parse_toml(text: str, max_depth: int, fail: Callable[[str], Exception]) -> dict:
    """TOML text parsed (plain tables, arrays, strings, numbers), nested at
    most ``max_depth`` levels; ``fail(cause)`` gives the exception raised."""
    return _parse(text, max_depth, fail, toml=True)


def parse_json(text: str, max_depth: int, fail: Callable[[str], Exception]) -> Any:
    """JSON text parsed (plain objects, arrays, strings, numbers), nested at
    most ``max_depth`` levels; ``fail(cause)`` gives the exception raised.
    ``NaN`` and ``Infinity``, which :mod:`json` accepts, are parsed as floats
    and left to the reader's range checks."""
    return _parse(text, max_depth, fail, toml=False)


def file_failer(kind: str, path: str | os.PathLike,
                error: type[InputError] = InputError) -> Callable[[str], InputError]:
    """``fail(cause)`` for :func:`read_text`, :func:`parse_toml` and
    :func:`parse_json`: an ``error`` with the one problem
    ``"<kind>: '<path>' <cause>"``, its source ``"<kind> '<path>'"``."""
    name = str(Path(path))

    def fail(cause: str) -> InputError:
        return error([f"{kind}: {name!r} {cause}"], f"{kind} {name!r}")
    return fail
