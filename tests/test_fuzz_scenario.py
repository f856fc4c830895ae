"""Fuzzing the scenario reader (issue 14): mutated shipped scenarios load or fail with one clean line.

Each test starts from a shipped scenario (``gcsplan/data/demo.toml``, ``examples/*.toml``) and
mutates it: bytes deleted, inserted or replaced; values replaced by TOML values of other types,
by huge, tiny, negative, NaN or infinite numbers, or scaled by powers of ten; keys added or
removed.  Loading must return a valid :class:`~gcsplan.scenario.Scenario` or raise
:class:`gcsplan.InputError` with a one-line message, never another exception.

The runs are reproducible: ``derandomize=True`` and no example database, so CI tries the same
examples every time; ``max_examples`` keeps the file under a minute (measured: about 15 s, 200 examples each).
"""

from __future__ import annotations

import datetime as dt
import math
import shutil
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gcsplan import InputError, load_scenario, parse_scenario
from gcsplan.scenario import Scenario

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = {
    "demo": ROOT / "gcsplan" / "data" / "demo.toml",
    "ridge-valley": ROOT / "examples" / "ridge-valley.toml",
    "seed-example": ROOT / "examples" / "seed-example.toml",
}
TEXTS = {name: path.read_text(encoding="utf-8") for name, path in SHIPPED.items()}
DATA = {name: tomllib.loads(text) for name, text in TEXTS.items()}

FUZZ = settings(derandomize=True, database=None, deadline=None, max_examples=200,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


# --------------------------------------------------------------------------- checking an outcome


def check_outcome(load) -> None:
    """``load()`` returns a valid scenario or raises a one-line InputError; anything else fails."""
    try:
        scenario = load()
    except InputError as exc:
        message = str(exc)
        assert message and "\n" not in message and "\r" not in message, repr(message)
        assert len(message) < 1000, message[:200]
        return
    assert isinstance(scenario, Scenario)
    assert all(math.isfinite(v) for v in (*scenario.start_xy_m, *scenario.goal_xy_m, scenario.unit_m))
    assert scenario.straight_distance_m > 0.0 and math.isfinite(scenario.straight_distance_m)
    assert scenario.max_length_m is None or math.isfinite(scenario.max_length_m)
    assert scenario.mission.max_items >= scenario.mission.minimum_items
    assert np.isfinite(scenario.threats.centres_m).all()
    # The field is finite at the ends (the planner starts there).
    ends = np.array([[scenario.start_xy_m[0], scenario.goal_xy_m[0]], [scenario.start_xy_m[1], scenario.goal_xy_m[1]]])
    with np.errstate(all="ignore"):
        assert np.isfinite(scenario.threats.value(ends)).all()


# --------------------------------------------------------------------------- a small TOML writer


def _toml_string(text: str) -> str:
    out = []
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def to_toml_value(value: Any) -> str:
    """``value`` (what tomllib returns) as a TOML inline value."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, (dt.datetime, dt.date, dt.time)):
        return value.isoformat()
    if isinstance(value, list):
        return "[" + ", ".join(to_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_toml_string(k)} = {to_toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(type(value))


def to_toml(data: dict[str, Any]) -> str:
    """A whole document: one ``key = inline value`` line per top-level key."""
    return "".join(f"{_toml_string(k)} = {to_toml_value(v)}\n" for k, v in data.items())


def test_the_writer_round_trips_the_shipped_scenarios():
    for data in DATA.values():
        assert tomllib.loads(to_toml(data)) == data


# --------------------------------------------------------------------------- mutations


def paths_of(value: Any, prefix: tuple = ()) -> list[tuple]:
    """Every key path (keys and list indices) inside ``value``, tables and arrays included."""
    out = []
    items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
    for k, v in items:
        out.append((*prefix, k))
        out.extend(paths_of(v, (*prefix, k)))
    return out


def container_paths(value: Any, prefix: tuple = ()) -> list[tuple]:
    """Key paths of the tables inside ``value`` (the root is ``()``)."""
    out = [prefix] if isinstance(value, dict) else []
    items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
    for k, v in items:
        out.extend(container_paths(v, (*prefix, k)))
    return out


def get_at(data: Any, path: tuple) -> Any:
    for k in path:
        data = data[k]
    return data


def copy(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: copy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [copy(v) for v in value]
    return value


SPECIAL_NUMBERS = (
    0, -1, 1, 2**63 - 1, -(2**63), 10**30, -(10**400), 0.0, -0.0, math.nan, math.inf, -math.inf, 1e308, -1e308, 1.7976931348623157e308,
    5e-324, -5e-324, 2.2250738585072014e-308, 1e300, 1e-300, 1e154, 1e-154, 1e16, -1e16, 0.5, 90.0, -90.0, 180.000001,
)
texts = st.text(alphabet=st.characters(exclude_categories=["Cs"]), max_size=40)
scalars = st.one_of(
    st.sampled_from(SPECIAL_NUMBERS),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    texts,
    st.sampled_from(["m", "km", "flat", "seed", "gaussian", "rational", "px4", "rtl", "terrain", "demo-terrain.asc",
                     "ridge-valley.asc", "missing.tif", "x" * 5000, "", "../", "\x00"]),
    st.booleans(),
    st.datetimes(min_value=dt.datetime(1, 1, 1), max_value=dt.datetime(9999, 1, 1)),
)
toml_values = st.recursive(
    scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(texts, inner, max_size=3)),
    max_leaves=6,
)


def load_text(name: str, text: str) -> Scenario:
    return parse_scenario(text, source=f"{name}.toml", base_dir=SHIPPED[name].parent)


@pytest.fixture(scope="module")
def shipped_copy(tmp_path_factory) -> Path:
    """A directory holding the shipped scenarios' terrain files, where mutated scenario files are written."""
    where = tmp_path_factory.mktemp("fuzz")
    for path in SHIPPED.values():
        for asc in path.parent.glob("*.asc"):
            shutil.copy(asc, where / asc.name)
    return where


byte_edits = st.lists(st.tuples(st.sampled_from(["delete", "insert", "replace"]), st.floats(0.0, 1.0),
                                st.integers(0, 255), st.integers(1, 8)), min_size=1, max_size=4)


@FUZZ
@given(name=st.sampled_from(sorted(SHIPPED)), edits=byte_edits)
def test_byte_mutations_load_or_fail_cleanly(shipped_copy, name, edits):
    data = bytearray(SHIPPED[name].read_bytes())
    for kind, where, byte, count in edits:
        k = min(int(where * len(data)), max(len(data) - 1, 0))
        if kind == "delete":
            del data[k:k + count]
        elif kind == "insert":
            data[k:k] = bytes([byte]) * count
        else:
            data[k:k + count] = bytes([byte]) * min(count, len(data) - k)
    path = shipped_copy / f"{name}.toml"
    path.write_bytes(bytes(data))
    check_outcome(lambda: load_scenario(path))


@FUZZ
@given(name=st.sampled_from(sorted(SHIPPED)), picks=st.lists(st.tuples(st.integers(0, 10**6), toml_values),
                                                             min_size=1, max_size=3))
def test_values_replaced_by_other_toml_values_load_or_fail_cleanly(name, picks):
    data = copy(DATA[name])
    for pick, value in picks:
        paths = paths_of(data)
        if not paths:
            break
        path = paths[pick % len(paths)]
        get_at(data, path[:-1])[path[-1]] = value
    check_outcome(lambda: load_text(name, to_toml(data)))


@FUZZ
@given(name=st.sampled_from(sorted(SHIPPED)),
       picks=st.lists(st.tuples(st.integers(0, 10**6),
                                st.one_of(st.sampled_from(SPECIAL_NUMBERS).map(lambda v: ("set", v)),
                                          st.integers(-320, 320).map(lambda e: ("scale", e)),
                                          st.just(("negate", None)))),
                      min_size=1, max_size=3),
       units=st.sampled_from([None, "km", 1e-6, 1e6, 1e150]))
def test_numbers_made_huge_tiny_negative_or_scaled_load_or_fail_cleanly(name, picks, units):
    data = copy(DATA[name])
    if units is not None:
        data["frame"]["units"] = units
    numeric = [p for p in paths_of(data) if isinstance(get_at(data, p), (int, float)) and not isinstance(get_at(data, p), bool)]
    for pick, (kind, arg) in picks:
        path = numeric[pick % len(numeric)]
        parent, key = get_at(data, path[:-1]), path[-1]
        old = parent[key]
        if kind == "set":
            parent[key] = arg
        elif kind == "scale":
            try:
                parent[key] = float(old) * 10.0**arg
            except OverflowError:
                parent[key] = math.inf
        else:
            parent[key] = -old
    check_outcome(lambda: load_text(name, to_toml(data)))


@FUZZ
@given(name=st.sampled_from(sorted(SHIPPED)),
       picks=st.lists(st.tuples(st.sampled_from(["add", "delete", "rename"]), st.integers(0, 10**6), texts, toml_values),
                      min_size=1, max_size=3))
def test_keys_added_removed_or_renamed_load_or_fail_cleanly(name, picks):
    data = copy(DATA[name])
    for kind, pick, key, value in picks:
        if kind == "add":
            tables = container_paths(data)
            get_at(data, tables[pick % len(tables)])[key] = value
            continue
        keyed = [p for p in paths_of(data) if isinstance(p[-1], str)]
        if not keyed:
            break
        path = keyed[pick % len(keyed)]
        parent = get_at(data, path[:-1])
        old = parent.pop(path[-1])
        if kind == "rename":
            parent[key] = old
    check_outcome(lambda: load_text(name, to_toml(data)))
