"""Property-based tests of the three file readers (issue 19, item 6): any
mutation of a valid aircraft, mount or campaign file gives either a valid
result or the reader's one error, never another exception.

Mutations are generated, not listed (hypothesis): a value anywhere in the
parsed document replaced by any value a TOML or JSON parser can give (huge
and tiny numbers, NaN, text, dates, lists, tables, nested), a key deleted or
an unknown one added, and, at the text level, bytes inserted, deleted or
changed before the file is read from disk.  What a valid result must satisfy
is checked too: a mount file that reads is one the FMU accepts (every value
within the FMU input's range).
"""

from __future__ import annotations

import copy
import datetime as dt
import json
import math
import os

import pytest
from epw_mmae import interface
from epw_mmae.aircraft import (
    AircraftError,
    example_path,
    load_aircraft,
    parse_aircraft,
    tomllib,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from harness.campaign.spec import CampaignError, default_campaign_path, parse_campaign
from harness.mount_file import (
    MountFileError,
    parse_mount,
    read_mount_file,
    save_mount,
)

# the same examples on every run (derandomize), so a failure in CI is
# reproducible; EPW_HYPOTHESIS_EXAMPLES=5000 (and EPW_HYPOTHESIS_SEED=random)
# searches harder on demand
N_EXAMPLES = int(os.environ.get("EPW_HYPOTHESIS_EXAMPLES", "150"))
SETTINGS = settings(max_examples=N_EXAMPLES, deadline=None,
                    derandomize=os.environ.get("EPW_HYPOTHESIS_SEED", "") != "random",
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

_EDGE_NUMBERS = st.sampled_from([0, -1, 1, -0.0, 5e-324, 1e-300, 1e300, 2 ** 63, 2 ** 70,
                                 -(2 ** 70), 10 ** 400, 1e12, 1e12 * (1 + 1e-15), 1e10 + 1,
                                 float("nan"), float("inf"), -float("inf")])
# what a JSON parser gives (json accepts NaN and Infinity) ...
_JSON_LEAF = st.one_of(
    st.none(), st.booleans(), _EDGE_NUMBERS,
    st.integers(min_value=-(2 ** 80), max_value=2 ** 80),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12), st.sampled_from(["", "original", "fig1", "fig2", "outer", "C", "up"]))
# ... and a TOML parser besides: dates and times
_TOML_LEAF = st.one_of(_JSON_LEAF, st.dates(), st.datetimes(), st.times())


def _values(leaf):
    return st.recursive(leaf, lambda ch: st.lists(ch, max_size=4)
                        | st.dictionaries(st.text(max_size=8), ch, max_size=4), max_leaves=12)


_VALUES = _values(_TOML_LEAF)
_JSON_VALUES = _values(_JSON_LEAF)


def _nodes(doc, out=None):
    """(container, key) of every value in a parsed document."""
    out = [] if out is None else out
    items = doc.items() if isinstance(doc, dict) else enumerate(doc)
    for k, v in list(items):
        out.append((doc, k))
        if isinstance(v, (dict, list)):
            _nodes(v, out)
    return out


@st.composite
def _mutated(draw, doc, values=_VALUES):
    doc = copy.deepcopy(doc)
    for _ in range(draw(st.integers(1, 3))):
        nodes = _nodes(doc)
        if not nodes:
            break
        parent, key = nodes[draw(st.integers(0, len(nodes) - 1))]
        op = draw(st.sampled_from(["replace", "replace", "replace", "delete", "add"]))
        if op == "replace":
            parent[key] = draw(values)
        elif op == "delete":
            if isinstance(parent, dict):
                del parent[key]
            else:
                parent.pop(key)
        elif isinstance(parent, dict):
            parent[draw(st.text(max_size=8))] = draw(values)
        else:
            parent.append(draw(values))
    return doc


@st.composite
def _mutated_bytes(draw, raw: bytes):
    b = bytearray(raw)
    for _ in range(draw(st.integers(1, 4))):
        i = draw(st.integers(0, len(b)))
        op = draw(st.sampled_from(["insert", "delete", "set"]))
        chunk = draw(st.binary(min_size=1, max_size=4)
                     | st.sampled_from([b"[", b"{", b"\"", b"=", b"\n", b"\xff", b"\0", b"[[",
                                        b"1e999", b"nan", b"-", b"\xc3"]))
        if op == "insert":
            b[i:i] = chunk
        elif op == "delete":
            del b[i:i + len(chunk)]
        else:
            b[i:i + len(chunk)] = chunk
    return bytes(b)


# --------------------------------------------------------------------------
# the aircraft file
# --------------------------------------------------------------------------

_AIRCRAFT_TEXT = example_path().read_bytes()
_AIRCRAFT = tomllib.loads(_AIRCRAFT_TEXT.decode())


@SETTINGS
@given(_mutated(_AIRCRAFT))
def test_aircraft_reader_any_mutation(data):
    try:
        ac = parse_aircraft(data, "mutant")
    except AircraftError as exc:
        assert exc.problems and all(isinstance(p, str) and p for p in exc.problems)
        return
    # accepted: every number of the mount within the FMU inputs' ranges
    for e in ac.engines:
        lo, hi = interface.mount_bounds("b_d1")
        assert all(lo <= b <= hi for b in e.mount.b_d)


@SETTINGS
@given(_mutated_bytes(_AIRCRAFT_TEXT))
def test_aircraft_file_any_bytes(tmp_path_factory, raw):
    p = tmp_path_factory.mktemp("ac") / "mutant.toml"
    p.write_bytes(raw)
    try:
        load_aircraft(p)
    except AircraftError as exc:
        assert exc.problems


# --------------------------------------------------------------------------
# the mount file
# --------------------------------------------------------------------------

@pytest.fixture(scope="module")
def mount_doc(tmp_path_factory):
    from epw_mmae.aircraft import example_aircraft
    from epw_mmae.engines import preset_inputs

    p = save_mount(tmp_path_factory.mktemp("mount") / "m.json",
                   preset_inputs(example_aircraft(), "fig2"),
                   meta={"scheme": "fig2", "quick": True, "engines": {"outer": {"b": 1, "d": 2}}})
    return p.read_bytes()


def _check_mount_result(inputs):
    for m in inputs.values():
        for k in range(6):
            lo, hi = interface.mount_bounds(f"b_d{k + 1}")
            assert lo <= m.b_d[k] <= hi and math.isfinite(m.b_d[k])
            lo, hi = interface.mount_bounds(f"d_d{k + 1}")
            assert lo <= m.d_d[k] <= hi and math.isfinite(m.d_d[k])
        lo, hi = interface.mount_bounds("H_p")
        assert lo <= m.H_p <= hi


@SETTINGS
@given(data=st.data())
def test_mount_reader_any_mutation(mount_doc, data):
    doc = data.draw(_mutated(json.loads(mount_doc), _JSON_VALUES))
    try:
        inputs, _ = parse_mount(doc, "mutant")
    except MountFileError as exc:
        assert exc.problems
        return
    _check_mount_result(inputs)


@SETTINGS
@given(data=st.data())
def test_mount_file_any_bytes(mount_doc, tmp_path_factory, data):
    raw = data.draw(_mutated_bytes(mount_doc))
    p = tmp_path_factory.mktemp("mb") / "mutant.json"
    p.write_bytes(raw)
    try:
        mf = read_mount_file(p)
    except MountFileError as exc:
        assert exc.problems
        return
    _check_mount_result(mf.inputs)


# --------------------------------------------------------------------------
# the campaign file
# --------------------------------------------------------------------------

_CAMPAIGN_PATH = default_campaign_path()
_CAMPAIGN = tomllib.loads(_CAMPAIGN_PATH.read_text(encoding="utf-8"))


@settings(SETTINGS, max_examples=max(1, 2 * N_EXAMPLES // 3))
@given(_mutated(_CAMPAIGN), st.booleans())
def test_campaign_reader_any_mutation(data, quick):
    try:
        parse_campaign(data, "mutant", base=_CAMPAIGN_PATH.parent, quick=quick)
    except CampaignError as exc:
        assert exc.problems and all(isinstance(p, str) and p for p in exc.problems)


def test_value_strategy_reaches_the_readers_types():
    """The generated values include what the readers must refuse: a check
    that the strategy above is not accidentally narrow."""
    from hypothesis import find

    assert isinstance(find(_VALUES, lambda v: isinstance(v, dt.date)), dt.date)
    assert find(_VALUES, lambda v: isinstance(v, int) and not isinstance(v, bool)
                and abs(v) > 2 ** 64) is not None
    assert find(_VALUES, lambda v: isinstance(v, list) and any(isinstance(x, dict) for x in v))
