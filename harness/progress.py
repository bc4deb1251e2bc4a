"""Progress of a stage: a bar on a terminal, one line in a log.

On a terminal (stderr a TTY) a stage shows tqdm's bar, redrawn in place.  In
a log or a pipe (CI, ``2> run.log``, a notebook's captured stderr) carriage-
return redraws are noise (the main job's log was 60 kB of them), so a stage
writes one line when it ends::

    tune fig1 grid: 160/160 points in 12.3 s

``EPW_PROGRESS=bars`` or ``=lines`` chooses either way whatever stderr is;
``=off`` shows nothing.
"""

from __future__ import annotations

import os
import sys
import time

__all__ = ["PROGRESS_ENV", "progress"]

PROGRESS_ENV = "EPW_PROGRESS"


class _StageLine:
    """The part of tqdm's interface the harness uses, writing one line at
    the end of the stage."""

    def __init__(self, iterable=None, total=None, desc="", unit="it", file=None):
        self.iterable = iterable
        self.total = total if total is not None else (
            len(iterable) if hasattr(iterable, "__len__") else None)
        self.desc, self.unit, self.n = desc, unit, 0
        self.file = file if file is not None else sys.stderr
        self._t0 = time.perf_counter()
        self._closed = False

    def __iter__(self):
        try:
            for x in self.iterable:
                yield x
                self.n += 1
        finally:
            self.close()

    def update(self, n: int = 1) -> None:
        self.n += n

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self.n == 0 and not self.total:
            return
        of = f"/{self.total}" if self.total is not None else ""
        print(f"{self.desc or 'stage'}: {self.n}{of} {self.unit}{'s' if self.unit else ''} in "
              f"{time.perf_counter() - self._t0:.1f} s", file=self.file, flush=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def _mode(file) -> str:
    m = os.environ.get(PROGRESS_ENV, "").strip().lower()
    if m in ("bars", "lines", "off"):
        return m
    isatty = getattr(file, "isatty", None)
    try:
        return "bars" if isatty is not None and isatty() else "lines"
    except (ValueError, OSError):       # a closed or detached stream
        return "lines"


def progress(iterable=None, *, total=None, desc: str = "", unit: str = "it",
             disable: bool = False, leave: bool = True, file=None, **kw):
    """A progress display of a stage: ``tqdm(...)`` on a terminal, one line
    at the end of the stage in a log (module notes).  Used as tqdm is: wrap
    an iterable, or ``with progress(total=n) as bar: bar.update()``."""
    file = file if file is not None else sys.stderr
    mode = "off" if disable else _mode(file)
    if mode == "bars":
        from tqdm import tqdm

        return tqdm(iterable, total=total, desc=desc, unit=unit, file=file, leave=leave, **kw)
    if mode == "off":
        from tqdm import tqdm

        return tqdm(iterable, total=total, disable=True)
    return _StageLine(iterable, total=total, desc=desc, unit=unit, file=file)
