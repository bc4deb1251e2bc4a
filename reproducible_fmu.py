"""Reproducible FMU files: one packing for both FMUs (build_fmu.py, native_fmu.py).

The same commit, options and toolchain give the same ``.fmu``, byte for
byte, whatever the folder it is built in and the time it is built at:

* **Dates.**  One build date, :func:`source_date_epoch`: the environment's
  ``SOURCE_DATE_EPOCH`` (seconds since 1970-01-01 UTC, the convention of
  reproducible-builds.org), else the commit time of ``HEAD`` when the build's
  folder is the top of a git work tree, else none.  The modelDescription's
  ``generationDateAndTime`` is that date (:func:`fmi_date`), left out without
  one; every zip entry carries it too (:func:`zip_date_time`: UTC, clamped
  to the zip format's 1980-01-01 .. 2107-12-31, 1980-01-01 00:00:00 without a
  date).
* **The zip.**  :func:`write_zip`: the entries sorted by name, each a regular
  file with the permissions 0644 (made on "Unix", whatever the build's
  system), deflated at level 6; no directories, comments or extra fields;
  no Python bytecode (refused).
* **C.**  :func:`c_flags`: ``-ffile-prefix-map=DIR=.`` for each folder a
  compile reads (no build path in an object even if debug information or
  ``__FILE__`` were used), a deterministic build-id on linux64
  (``--build-id=sha1``, a hash of the linked content) and no time stamp in
  the win64 PE header (``--no-insert-timestamp``, and a fixed preferred base
  address: ``--disable-auto-image-base``).  The sources use neither
  ``__DATE__`` nor ``__TIME__``; each binary is one compiler call with its
  files in a fixed order.
* **GUID.**  :func:`guid_of` a SHA-256 of what defines the FMU (each
  builder says what goes in; never a date, a path or a computed float).
* **Manifest.**  :func:`write_manifest` writes ``<name>.fmu.json`` beside
  the FMU: version, commit (and whether the work tree was dirty), options,
  model fingerprint, GUID, toolchain, the SHA-256 of the file and of each
  member.  Built twice from the same commit, two manifests are equal too.

Computed floats (matrices, modes) are not written into a modelDescription:
they agree across CPUs and BLAS kernels to round-off, not to the bit
(``tests/test_determinism.py``), so across machines only the members that
carry them may differ (the native FMU's ``resources/model.bin`` and
``documentation/export.json``); ``tests/test_reproducible.py`` checks both
FMUs, and the native modelDescription across two BLAS kernels.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import re
import subprocess
import time
import zipfile
import zlib
from pathlib import Path

EPOCH_ENV = "SOURCE_DATE_EPOCH"
ZIP_MIN = (1980, 1, 1, 0, 0, 0)       # the earliest time a zip entry can hold
ZIP_MAX = (2107, 12, 31, 23, 59, 58)  # the latest (two-second resolution)
FILE_MODE = 0o100644                  # a regular file, rw-r--r--
ZIP_LEVEL = 6                         # zlib's default level, named
MANIFEST_SUFFIX = ".json"             # EnginePylonWing.fmu -> EnginePylonWing.fmu.json
BYTECODE = (".pyc", ".pyo")


class ReproducibilityError(RuntimeError):
    """A setting that makes the build not reproducible (a bad SOURCE_DATE_EPOCH,
    bytecode in the FMU); ``problems`` lists why (the builders hand them on
    in their own errors)."""

    def __init__(self, problems):
        self.problems = list(problems)
        super().__init__("; ".join(self.problems))


# --------------------------------------------------------------------------
# dates
# --------------------------------------------------------------------------

def _git(root: Path, *args: str, strip: bool = True) -> str | None:
    """``git -C root args`` stdout (stripped unless not ``strip``), None when
    git or the repository is not there."""
    try:
        r = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True,
                           timeout=30)
    except (OSError, subprocess.SubprocessError):
        return None
    if r.returncode != 0:
        return None
    return r.stdout.strip() if strip else r.stdout


def _in_git(root: Path) -> bool:
    """``root`` is the top of a git work tree (not merely inside some other repository)."""
    top = _git(root, "rev-parse", "--show-toplevel")
    return top is not None and Path(top).resolve() == Path(root).resolve()


def source_date_epoch(root: Path | str, environ=None) -> tuple[int | None, str]:
    """(the build date [s since 1970-01-01 UTC] or None, where it came from).

    ``SOURCE_DATE_EPOCH`` when set (a non-negative integer, else
    :class:`ReproducibilityError`); otherwise the commit time of ``HEAD``
    when ``root`` is the top of a git work tree; otherwise None.
    """
    environ = os.environ if environ is None else environ
    given = environ.get(EPOCH_ENV)
    if given is not None and given.strip() != "":
        if not re.fullmatch(r"\s*\d{1,12}\s*", given):
            raise ReproducibilityError([(f"{EPOCH_ENV}={given!r}: not a non-negative integer "
                                         "(seconds since 1970-01-01 00:00 UTC)")])
        return int(given), "environment"
    if _in_git(Path(root)):
        ct = _git(Path(root), "log", "-1", "--format=%ct", "HEAD")
        if ct and ct.isdigit():
            return int(ct), "git"
    return None, "none"


def fmi_date(epoch: int | None) -> str | None:
    """``generationDateAndTime`` of the modelDescription (xs:dateTime, UTC), None without a date."""
    if epoch is None:
        return None
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(epoch))


def zip_date_time(epoch: int | None) -> tuple[int, int, int, int, int, int]:
    """The time of every zip entry: ``epoch`` in UTC, clamped to what a zip holds."""
    if epoch is None:
        return ZIP_MIN
    t = tuple(time.gmtime(epoch)[:6])
    return max(ZIP_MIN, min(ZIP_MAX, t))


# --------------------------------------------------------------------------
# the zip
# --------------------------------------------------------------------------

def write_zip(path: Path | str, members: dict, epoch: int | None) -> Path:
    """Write ``members`` ({name: bytes}) as a zip file at ``path``, reproducibly
    (the module docstring), atomically (a ``.part`` file renamed)."""
    path = Path(path)
    bad = sorted(n for n in members
                 if n.endswith(BYTECODE) or "__pycache__" in n.split("/"))
    if bad:
        raise ReproducibilityError([f"{n}: Python bytecode is not shipped" for n in bad])
    date_time = zip_date_time(epoch)
    part = path.with_name(path.name + ".part")
    with zipfile.ZipFile(part, "w") as z:
        for name in sorted(members):
            info = zipfile.ZipInfo(name, date_time=date_time)
            info.create_system = 3                  # "Unix": the mode below is meaningful
            info.external_attr = FILE_MODE << 16
            info.compress_type = zipfile.ZIP_DEFLATED
            z.writestr(info, members[name], compress_type=zipfile.ZIP_DEFLATED,
                       compresslevel=ZIP_LEVEL)
    part.replace(path)
    return path


def read_members(path: Path | str) -> dict:
    """{name: bytes} of a zip file."""
    with zipfile.ZipFile(path) as z:
        return {i.filename: z.read(i.filename) for i in z.infolist() if not i.is_dir()}


# --------------------------------------------------------------------------
# C
# --------------------------------------------------------------------------

def c_flags(platform_: str, source_dirs=()) -> list[str]:
    """The reproducibility flags of a compile for ``platform_`` ("linux64"
    or "win64") reading from ``source_dirs``."""
    flags = [f"-ffile-prefix-map={Path(d)}=." for d in source_dirs]
    if platform_ == "linux64":
        flags.append("-Wl,--build-id=sha1")
    elif platform_ == "win64":
        # no time stamp in the PE header; a fixed preferred base address (by
        # default ld derives it from a hash of the output file's path)
        flags += ["-Wl,--no-insert-timestamp", "-Wl,--disable-auto-image-base"]
    else:
        raise ValueError(platform_)
    return flags


# --------------------------------------------------------------------------
# identity
# --------------------------------------------------------------------------

def guid_of(hex_digest: str) -> str:
    """A GUID ``{8-4-4-4-12}`` from the first 32 hex digits of a SHA-256."""
    x = hex_digest[:32].lower()
    if not re.fullmatch(r"[0-9a-f]{32}", x):
        raise ValueError(f"guid_of: {hex_digest!r} is not a hex digest")
    return "{" + f"{x[:8]}-{x[8:12]}-{x[12:16]}-{x[16:20]}-{x[20:32]}" + "}"


def git_state(root: Path | str, sources=()) -> dict:
    """``{"commit", "dirty", "dirty_sources"}`` of the work tree at ``root``
    (all None when it is not the top of a git work tree).  ``dirty``: any
    change or untracked (not ignored) file; ``dirty_sources``: those among
    ``sources`` (paths relative to ``root``, files or folders), the changes
    that make the FMU differ from the commit's."""
    root = Path(root)
    if not _in_git(root):
        return {"commit": None, "dirty": None, "dirty_sources": None}
    commit = _git(root, "rev-parse", "HEAD")
    # -z: "XY path\0", a rename "XY new\0old\0"; paths unquoted
    status = _git(root, "status", "--porcelain=v1", "-z", "--untracked-files=all",
                  strip=False)
    changed, fields = set(), (status or "").split("\0")
    i = 0
    while i < len(fields):
        entry = fields[i]
        i += 1
        if len(entry) > 3:
            changed.add(entry[3:])
            if entry[0] in "RC":
                i += 1                      # the rename's or copy's old path
    changed = sorted(changed)
    srcs = [str(s).rstrip("/") for s in sources]
    mine = [p for p in changed if any(p == s or p.startswith(s + "/") for s in srcs)]
    return {"commit": commit, "dirty": bool(changed) if status is not None else None,
            "dirty_sources": mine}


def compiler_version(cc: str | None) -> str | None:
    """The first line of ``cc --version`` (None: no such compiler)."""
    if not cc:
        return None
    try:
        r = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return None
    lines = r.stdout.strip().splitlines()
    return lines[0] if r.returncode == 0 and lines else None


def _dist_version(name: str) -> str | None:
    from importlib import metadata
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def toolchain(cc: str | None, mingw_cc: str | None) -> dict:
    """The versions of what a build's bytes depend on."""
    return {"gcc": compiler_version(cc), "mingw_gcc": compiler_version(mingw_cc),
            "python": f"{platform.python_implementation()} {platform.python_version()}",
            "zlib": zlib.ZLIB_RUNTIME_VERSION,
            **{k: _dist_version(k) for k in ("numpy", "scipy", "pythonfmu", "fmpy")}}


def manifest_path(fmu: Path | str) -> Path:
    fmu = Path(fmu)
    return fmu.with_name(fmu.name + MANIFEST_SUFFIX)


def manifest(fmu: Path | str, **fields) -> dict:
    """The manifest of ``fmu``: ``fields`` (version, commit, options, ...)
    with the file's name, size and SHA-256 and each member's SHA-256."""
    fmu = Path(fmu)
    data = fmu.read_bytes()
    members = read_members(fmu)
    return {**fields, "file": fmu.name, "size": len(data),
            "sha256": hashlib.sha256(data).hexdigest(),
            "members": {n: hashlib.sha256(members[n]).hexdigest() for n in sorted(members)}}


def write_manifest(fmu: Path | str, **fields) -> Path:
    """Write :func:`manifest` to ``<fmu>.json`` (sorted keys, atomically)."""
    out = manifest_path(fmu)
    part = out.with_name(out.name + ".part")
    part.write_text(json.dumps(manifest(fmu, **fields), indent=1, sort_keys=True) + "\n",
                    encoding="utf-8")
    part.replace(out)
    return out
