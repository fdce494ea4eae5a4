"""Hypothesis strategies shared by the fuzz tests: hostile bytes, JSON-like trees and
near-valid messages (right keys, wrong values)."""

from __future__ import annotations

import json
import math
from collections import Counter
from typing import Any

import msgpack
from hypothesis import strategies as st

from protocol.messages import (
    CurrentEstimate,
    Event,
    Goal,
    MapUpdate,
    Message,
    NavState,
    Plan,
    Setpoint,
    Status,
    Truth,
)

#: payloads fed to each kind of input, reported at the end of the run (tests/fuzz/conftest.py)
COUNT: Counter[str] = Counter()

ALL_MESSAGES: tuple[type[Message], ...] = (Goal, MapUpdate, Plan, NavState, CurrentEstimate, Setpoint,
                                           Event, Status, Truth)

# numbers a hostile sender may write: NaN, inf, huge, tiny, negative zero, bools, 64-bit ints
nasty_floats = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, -0.0, 1e6, 1e6 + 1]),
)
nasty_ints = st.one_of(st.integers(min_value=-(2**63), max_value=2**64 - 1),
                       st.sampled_from([0, 1, -1, 2**31, 2**63 - 1]))
scalars = st.one_of(st.none(), st.booleans(), nasty_ints, nasty_floats, st.text(max_size=40),
                    st.binary(max_size=40))
json_scalars = st.one_of(st.none(), st.booleans(), st.integers(min_value=-(2**63), max_value=2**63),
                         st.floats(allow_nan=False, allow_infinity=False), st.text(max_size=40))


def trees(leaves: st.SearchStrategy[Any] = scalars, max_leaves: int = 16) -> st.SearchStrategy[Any]:
    """Arbitrary nested lists/maps of ``leaves``."""
    return st.recursive(
        leaves,
        lambda kids: st.one_of(st.lists(kids, max_size=6),
                               st.dictionaries(st.text(max_size=12), kids, max_size=6)),
        max_leaves=max_leaves,
    )


def vector_values() -> st.SearchStrategy[Any]:
    """Values for a vector field: good, wrong length, wrong element types, non-finite, huge."""
    good = st.lists(st.floats(-1e3, 1e3), min_size=2, max_size=3)
    return st.one_of(
        good,
        st.lists(nasty_floats, min_size=0, max_size=5),
        st.lists(scalars, min_size=0, max_size=4),
        st.text(max_size=10).map(lambda s: s or "9,9"),
        st.just("9,9"),
        trees(max_leaves=8),
        scalars,
    )


def field_value(name: str) -> st.SearchStrategy[Any]:
    vectorish = {"position", "velocity", "attitude", "water_velocity", "commanded", "sigma",
                 "v_desired", "v_current", "v_plan", "current"}
    lists = {"add", "remove", "waypoints"}
    if name in vectorish:
        return vector_values()
    if name in lists:
        return st.one_of(st.lists(vector_values(), max_size=5), st.lists(st.lists(
            st.floats(-30, 30), min_size=2, max_size=2), min_size=1, max_size=5), scalars)
    if name in ("stamp", "speed", "length", "depth", "planning_ms", "uptime_s", "cross_track",
                "distance_to_go", "sim_time"):
        return st.one_of(nasty_floats, nasty_ints, st.floats(0, 2e9), scalars)
    if name in ("level",):
        return st.one_of(st.sampled_from(["info", "warning", "error", "INFO", ""]), scalars)
    if name in ("data", "details"):
        return st.one_of(trees(max_leaves=10), scalars)
    return st.one_of(scalars, st.text(min_size=0, max_size=300), trees(max_leaves=6))


def near_valid(cls: type[Message]) -> st.SearchStrategy[dict[str, Any]]:
    """Dicts with (mostly) the right keys of ``cls`` and arbitrary values; sometimes unknown
    keys, sometimes a wrong schema, sometimes a key missing."""
    names = [f for f in cls.__dataclass_fields__ if f != "KIND"]
    fields = st.fixed_dictionaries({}, optional={n: field_value(n) for n in names})
    extra = st.dictionaries(st.text(max_size=10), scalars, max_size=3)
    schema = st.one_of(st.just({}), st.fixed_dictionaries({"schema": st.one_of(st.just(1), scalars)}))
    return st.builds(lambda a, b, c: {**b, **a, **c}, fields, extra, schema)


def pack(obj: Any) -> bytes:
    return msgpack.packb(obj, use_bin_type=True)


def to_json(obj: Any) -> bytes | None:
    """JSON text of ``obj`` (NaN/Infinity written as the JS literals), or None when ``obj``
    has no JSON form (bytes)."""
    try:
        return json.dumps(obj, allow_nan=True).encode()
    except (TypeError, ValueError):
        return None
