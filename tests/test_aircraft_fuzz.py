"""A seeded fuzzer over the example aircraft file.

Each mutant is the example file (``fmu_src/epw_mmae/data/an124.toml``) with
one to three mutations: keys renamed, removed or added; types changed
(a string for a number, a table for an array, ...); signs flipped;
magnitudes changed (x1e-12, x1e12, 0, inf, nan, integers too large for a
float); array lengths and the number of engines or gear legs changed; or the
text cut or a line dropped.  The contract: every mutant gives either

- a valid mode table with finite numbers: ``load_aircraft`` succeeds and
  ``build_structural_model(ac, case).modes()`` has finite ``f_hz`` and
  ``zeta`` for every mode, computed without a numerical warning (overflow,
  an ill-conditioned solve) (``case`` is ``flight``, every fourth mutant
  ``ground``), or
- one :class:`~epw_mmae.AircraftError` with at least one problem,

never another exception, and never a hang: the batch runs in a subprocess
with a timeout.  The default batch is 200 mutants; ``EPW_FUZZ_N`` runs more
and ``EPW_FUZZ_SEED`` moves the seeds.  Nothing is printed unless a mutant
fails; then each failure is reported with its seed and its mutations.  To
replay one mutant::

    python tests/test_aircraft_fuzz.py --seed SEED --n 1 --show
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import random
import re
import subprocess
import sys
import tempfile
import traceback
import warnings
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:     # Python 3.10: the backport
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "fmu_src" / "epw_mmae" / "data" / "an124.toml"
DEFAULT_N = 200
DEFAULT_SEED = 20240601


# ------------------------------------------------------------------ TOML writer
_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(k: str) -> str:
    return k if _BARE_KEY.match(k) else json.dumps(k)


def _value(v) -> str:
    """A TOML value, inline (tables as inline tables)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"no TOML for {type(v).__name__}")


def to_toml(data: dict) -> str:
    """TOML text of a parsed document: one ``key = value`` line per top-level
    key, everything below inline (tomllib reads it back to the same data)."""
    return "".join(f"{_key(k)} = {_value(v)}\n" for k, v in data.items())


# ------------------------------------------------------------------ mutations
def _nodes(data):
    """Every (parent, key, value, path) below the document, parents first."""
    out = []
    stack = [(data, "")]
    while stack:
        parent, path = stack.pop()
        items = parent.items() if isinstance(parent, dict) else enumerate(parent)
        for k, v in items:
            p = f"{path}.{k}" if isinstance(parent, dict) and path else (
                str(k) if isinstance(parent, dict) else f"{path}[{k}]")
            out.append((parent, k, v, p))
            if isinstance(v, (dict, list)):
                stack.append((v, p))
    return out


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _pick(rng, nodes, test):
    cands = [n for n in nodes if test(n)]
    return rng.choice(cands) if cands else None


SPECIAL_FLOATS = (0.0, math.inf, -math.inf, math.nan, -0.0, 1e300, -1e300, 5e-324)
SPECIAL_INTS = (0, -1, 10**30, -(10**30), 10**400, 2**63)
SCALES = (1e-12, 1e12, 1e-3, 1e3)


def _new_number(rng, v):
    """A changed number: a scale, a sign, or a special value."""
    kind = rng.choice(("scale", "sign", "special"))
    if kind == "sign":
        return -v if v != 0 else -1.0
    if kind == "scale":
        s = rng.choice(SCALES)
        return int(v * s) if isinstance(v, int) and s > 1 else v * s
    return rng.choice(SPECIAL_INTS if isinstance(v, int) and rng.random() < 0.5
                      else SPECIAL_FLOATS)


def m_rename(rng, data, nodes):
    n = _pick(rng, nodes, lambda n: isinstance(n[0], dict))
    if n is None:
        return None
    parent, k, v, p = n
    new = rng.choice((k + "_", k[:-1] or "x", k.upper(), "_" + k))
    del parent[k]
    parent[new] = v
    return f"rename {p} -> {new}"


def m_remove(rng, data, nodes):
    n = _pick(rng, nodes, lambda n: isinstance(n[0], dict))
    if n is None:
        return None
    parent, k, _, p = n
    del parent[k]
    return f"remove {p}"


def m_add(rng, data, nodes):
    tables = [data] + [n[2] for n in nodes if isinstance(n[2], dict)]
    t = rng.choice(tables)
    name = rng.choice(("extra", "x", "wingspan", "mass2", "note2", "z"))
    v = rng.choice((1.0, "text", {"a": 1}, [1, 2, 3], True))
    t[name] = v
    return f"add key {name!r} = {v!r}"


def m_type(rng, data, nodes):
    n = _pick(rng, nodes, lambda n: not isinstance(n[2], str))
    if n is None:
        return None
    parent, k, v, p = n
    if _is_num(v):
        new = rng.choice((str(v), [v], {"value": v}, bool(v), f"{v} m"))
    elif isinstance(v, list):
        new = rng.choice(({str(i): x for i, x in enumerate(v)}, "[1, 2]", v[0] if v else 0,
                          [str(x) for x in v]))
    elif isinstance(v, dict):
        new = rng.choice(([v], "table", 1.0, list(v.values())))
    else:
        new = 1.0
    parent[k] = new
    return f"type {p}: {_short(v)} -> {_short(new)}"


def m_number(rng, data, nodes):
    n = _pick(rng, nodes, lambda n: _is_num(n[2]))
    if n is None:
        return None
    parent, k, v, p = n
    parent[k] = _new_number(rng, v)
    return f"number {p}: {v!r} -> {_short(parent[k])}"


def m_integer(rng, data, nodes):
    """An integer (element counts, n_modes, a bond number) set to another
    value, in or out of its range."""
    n = _pick(rng, nodes, lambda n: isinstance(n[2], int) and not isinstance(n[2], bool))
    if n is None:
        return None
    parent, k, v, p = n
    parent[k] = rng.choice((0, 1, 2, 3, 7, 50, 100, 200, 400, 401, 500, 501))
    return f"integer {p}: {v!r} -> {parent[k]!r}"


STRINGS = ("clamped", "free", "", "inner", "outer", "nose", "main", "wing_root", "a.b",
           "x" * 300, "\u00fcn\u00efcode", "original", "fig1")


def m_string(rng, data, nodes):
    """A string (names, the support, the fatigue section) set to another."""
    n = _pick(rng, nodes, lambda n: isinstance(n[2], str))
    if n is None:
        return None
    parent, k, v, p = n
    parent[k] = rng.choice(STRINGS)
    return f"string {p}: {_short(v)} -> {_short(parent[k])}"


def m_support(rng, data, nodes):
    """The aircraft clamped at the fuselage (a cantilevered wing), as it is,
    without its tail, or with the tail's mass axis off its elastic axis."""
    if not isinstance(data.get("settings"), dict):
        return None
    data["settings"]["support"] = "clamped"
    kind = rng.choice(("as it is", "without tail", "tail mass offset"))
    if kind == "without tail":
        data.pop("tail", None)
    elif kind == "tail mass offset" and isinstance(data.get("tail"), dict):
        data["tail"]["mass_offset"] = -0.2
    return f"settings.support = 'clamped' ({kind})"


def m_array(rng, data, nodes):
    """All numbers of an array scaled, negated or set to one special value."""
    n = _pick(rng, nodes, lambda n: isinstance(n[2], list) and n[2] and all(map(_is_num, n[2])))
    if n is None:
        return None
    parent, k, v, p = n
    kind = rng.choice(("scale", "sign", "special"))
    if kind == "scale":
        s = rng.choice(SCALES)
        parent[k] = [x * s for x in v]
    elif kind == "sign":
        parent[k] = [-x for x in v]
    else:
        s = rng.choice(SPECIAL_FLOATS)
        parent[k] = [s for _ in v]
    return f"array {p}: {kind} -> {_short(parent[k])}"


def m_length(rng, data, nodes):
    n = _pick(rng, nodes, lambda n: isinstance(n[2], list))
    if n is None:
        return None
    parent, k, v, p = n
    kind = rng.choice(("drop", "append", "empty", "double", "single"))
    if kind == "drop":
        new = v[:-1]
    elif kind == "append":
        new = v + [copy.deepcopy(v[-1])] if v else [1.0]
    elif kind == "empty":
        new = []
    elif kind == "double":
        new = v + copy.deepcopy(v)
    else:
        new = v[:1]
    parent[k] = new
    return f"length {p}: {len(v)} -> {len(new)} ({kind})"


def m_count(rng, data, nodes):
    """The number of engines or gear legs: one removed, duplicated (renamed
    or not), or many copies."""
    key = rng.choice(("engines", "gear"))
    arr = data.get(key)
    if not isinstance(arr, list) or not arr:
        return None
    kind = rng.choice(("remove", "duplicate", "duplicate renamed", "ten"))
    i = rng.randrange(len(arr))
    if kind == "remove":
        del arr[i]
    elif kind == "duplicate":
        arr.append(copy.deepcopy(arr[i]))
    elif kind == "duplicate renamed":
        e = copy.deepcopy(arr[i])
        if isinstance(e, dict):
            e["name"] = f"copy{i}"
        arr.append(e)
    else:
        for j in range(9):
            e = copy.deepcopy(arr[i])
            if isinstance(e, dict) and key == "engines":
                e["name"] = f"e{j}"
            arr.append(e)
    return f"count {key}: {kind} [{i}]"


def m_text(rng, text: str) -> tuple[str, str]:
    lines = text.splitlines(keepends=True)
    kind = rng.choice(("truncate", "drop line", "duplicate line"))
    if kind == "truncate":
        n = rng.randrange(len(text))
        return text[:n], f"text: truncated at character {n} of {len(text)}"
    i = rng.randrange(len(lines))
    if kind == "drop line":
        return "".join(lines[:i] + lines[i + 1:]), f"text: line {i + 1} dropped"
    return "".join(lines[:i + 1] + lines[i:]), f"text: line {i + 1} duplicated"


DATA_MUTATIONS = (m_rename, m_remove, m_add, m_type, m_number, m_number, m_array, m_length,
                  m_count, m_integer, m_string, m_support)


def _short(v, n: int = 50) -> str:
    r = repr(v)
    return r if len(r) <= n else r[:n - 3] + "..."


def mutant(seed: int) -> tuple[str, list[str], str]:
    """(TOML text, mutations, case) of mutant ``seed``."""
    rng = random.Random(seed)
    text = EXAMPLE.read_text(encoding="utf-8")
    case = "ground" if seed % 4 == 3 else "flight"
    if rng.random() < 0.05:
        text, what = m_text(rng, text)
        return text, [what], case
    data = tomllib.loads(text)
    done = []
    for _ in range(rng.choice((1, 1, 1, 1, 1, 1, 1, 2, 2, 3))):
        for _attempt in range(10):
            what = rng.choice(DATA_MUTATIONS)(rng, data, _nodes(data))
            if what:
                done.append(what)
                break
    return to_toml(data), done, case


# ------------------------------------------------------------------ one run
def run_one(seed: int, folder: Path, outcomes: dict | None = None) -> dict | None:
    """Run mutant ``seed``; None when it keeps the contract, else a report.
    ``outcomes`` counts ``file error``, ``model error`` and ``modes``."""
    def count(what: str) -> None:
        if outcomes is not None:
            outcomes[what] = outcomes.get(what, 0) + 1

    import numpy as np
    from epw_mmae import AircraftError, build_structural_model, load_aircraft

    text, what, case = mutant(seed)
    path = folder / f"mutant_{seed}.toml"
    path.write_text(text, encoding="utf-8")
    report = {"seed": seed, "case": case, "mutations": what}
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                ac = load_aircraft(path)
            except AircraftError as exc:
                if not exc.problems or not str(exc):
                    return {**report, "failure": "AircraftError without problems"}
                count("file error")
                return None
            try:
                modes = build_structural_model(ac, case).modes()
            except AircraftError as exc:
                if not exc.problems:
                    return {**report, "failure": "AircraftError without problems"}
                count("model error")
                return None
        bad = [(m.label, m.f_hz, m.zeta) for m in modes
               if not (np.isfinite(m.f_hz) and np.isfinite(m.zeta))]
        if bad:
            return {**report, "failure": f"modes with non-finite numbers: {bad}"}
        # a mode table computed through overflow or an ill-conditioned solve
        # is nonsense, even when its numbers are finite
        numerical = [f"{w.category.__name__}: {w.message}" for w in caught
                     if issubclass(w.category, RuntimeWarning)]
        if numerical:
            return {**report, "failure": f"modes computed with numerical warnings: {numerical}"}
        count("modes")
        return None
    except Exception as exc:    # the contract is broken: report it
        return {**report, "failure": f"{type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc(limit=-6)}
    finally:
        path.unlink(missing_ok=True)


def run_batch(seed0: int, n: int, progress: Path | None,
              outcomes: dict | None = None) -> list[dict]:
    failures = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(seed0, seed0 + n):
            if progress is not None:
                progress.write_text(str(seed))
            r = run_one(seed, Path(tmp), outcomes)
            if r is not None:
                failures.append(r)
    return failures


# ------------------------------------------------------------------ the test
def _settings() -> tuple[int, int]:
    return int(os.environ.get("EPW_FUZZ_N", DEFAULT_N)), int(
        os.environ.get("EPW_FUZZ_SEED", DEFAULT_SEED))


def test_fuzzed_aircraft_files_give_modes_or_one_aircraft_error(tmp_path):
    n, seed0 = _settings()
    progress = tmp_path / "progress"
    out = tmp_path / "failures.json"
    # generous: under 0.1 s a mutant on average on the 2-core machine, 10 s at
    # most (a model at the size limit); a hang is what this catches, not slowness
    timeout = 60.0 + 1.0 * n
    cmd = [sys.executable, str(Path(__file__).resolve()), "--seed", str(seed0), "--n", str(n),
           "--progress", str(progress), "--out", str(out)]
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=ROOT,
                              env=env)
    except subprocess.TimeoutExpired:
        last = progress.read_text() if progress.exists() else "?"
        seed = int(last) if last.isdigit() else None
        what = mutant(seed)[1:] if seed is not None else "?"
        raise AssertionError(f"the fuzz batch did not finish in {timeout:.0f} s: mutant seed "
                             f"{last} (mutations, case: {what}) hangs or is far too slow") from None
    failures = json.loads(out.read_text()) if out.exists() else None
    assert proc.returncode == 0 and failures == [], (
        f"fuzz batch seeds {seed0} .. {seed0 + n - 1}: exit status {proc.returncode}\n"
        + (json.dumps(failures, indent=1) if failures else "")
        + f"\nstderr:\n{proc.stderr[-4000:]}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=DEFAULT_SEED)
    ap.add_argument("--n", type=int, default=DEFAULT_N)
    ap.add_argument("--progress", type=Path, default=None)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--show", action="store_true", help="print each mutant's mutations")
    ap.add_argument("--stats", action="store_true", help="print the count of each outcome")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT / "fmu_src"))
    if args.show:
        for seed in range(args.seed, args.seed + args.n):
            print(seed, *mutant(seed)[1:])
    outcomes: dict = {}
    failures = run_batch(args.seed, args.n, args.progress, outcomes)
    if args.stats:
        print(json.dumps({**outcomes, "failures": len(failures)}))
    if args.out is not None:
        args.out.write_text(json.dumps(failures, indent=1))
    if failures and args.out is None:
        print(json.dumps(failures, indent=1))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
