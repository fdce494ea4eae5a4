"""Hypothesis strategies shared by the fuzz tests: hostile bytes, JSON-like trees and
near-valid messages (right keys, wrong values). The builders are cached: a strategy built inside a
``flatmap`` is then built once, not once per draw (the same examples, drawn several times faster)."""

from __future__ import annotations

import functools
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
    Origin,
    Plan,
    Setpoint,
    Status,
    Truth,
)

#: payloads fed to each kind of input, reported at the end of the run (tests/fuzz/conftest.py)
COUNT: Counter[str] = Counter()

ALL_MESSAGES: tuple[type[Message], ...] = (Goal, MapUpdate, Plan, NavState, CurrentEstimate, Setpoint,
                                           Event, Status, Truth, Origin)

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


@functools.cache
def trees(leaves: st.SearchStrategy[Any] = scalars, max_leaves: int = 16) -> st.SearchStrategy[Any]:
    """Arbitrary nested lists/maps of ``leaves``."""
    return st.recursive(
        leaves,
        lambda kids: st.one_of(st.lists(kids, max_size=6),
                               st.dictionaries(st.text(max_size=12), kids, max_size=6)),
        max_leaves=max_leaves,
    )


@functools.cache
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


@functools.cache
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
                "distance_to_go", "sim_time", "latitude", "longitude", "altitude"):
        return st.one_of(nasty_floats, nasty_ints, st.floats(0, 2e9), scalars)
    if name in ("level",):
        return st.one_of(st.sampled_from(["info", "warning", "error", "INFO", ""]), scalars)
    if name in ("data", "details"):
        return st.one_of(trees(max_leaves=10), scalars)
    return st.one_of(scalars, st.text(min_size=0, max_size=300), trees(max_leaves=6))


@functools.cache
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


# --------------------------------------------------------------------------- valid messages
@functools.cache
def coords(n: int, lo: float = -3.0, hi: float = 12.0) -> st.SearchStrategy[tuple[float, ...]]:
    return st.tuples(*[st.floats(lo, hi, allow_nan=False)] * n)


@functools.cache
def dims(n: int | None = None) -> st.SearchStrategy[int]:
    """2 or 3; with ``n``, mostly ``n`` and sometimes the other one (a wrong-dimension message)."""
    return st.sampled_from([2, 2, 2, 3] if n is None else [n, n, n, n, 5 - n])


stamps = st.one_of(st.floats(0.0, 2e9), st.just(1.7e9), st.floats(0.0, 1e12))
ids = st.one_of(st.none(), st.text(min_size=1, max_size=8), st.sampled_from(["g1", "g2", "dup"]))


@functools.cache
def goals(n: int | None = None) -> st.SearchStrategy[Goal]:
    @functools.cache
    def build(n: int) -> st.SearchStrategy[Goal]:
        return st.builds(Goal, stamp=stamps, position=coords(n), id=ids,
                         speed=st.one_of(st.none(), st.floats(1e-3, 20.0)))
    return dims(n).flatmap(build)


@functools.cache
def map_updates(n: int | None = None) -> st.SearchStrategy[MapUpdate]:
    @functools.cache
    def build(n: int) -> st.SearchStrategy[MapUpdate]:
        return (st.tuples(st.lists(coords(n), max_size=6), st.lists(coords(n), max_size=6))
                .filter(lambda ar: ar[0] or ar[1])
                .flatmap(lambda ar: st.builds(MapUpdate, stamp=stamps, add=st.just(ar[0]),
                                              remove=st.just(ar[1]), id=ids)))
    return dims(n).flatmap(build)


@functools.cache
def navs(n: int | None = None) -> st.SearchStrategy[NavState]:
    @functools.cache
    def build(n: int) -> st.SearchStrategy[NavState]:
        v = coords(n, -5.0, 5.0)
        return st.builds(NavState, stamp=stamps, position=coords(n, -1e6, 1e6) | coords(n),
                         velocity=v, attitude=coords(3, -4.0, 4.0), depth=st.floats(-10, 1e4),
                         armed=st.booleans(), mode=st.sampled_from(["GUIDED", "MANUAL", "x"]),
                         water_velocity=st.none() | v, commanded=st.none() | v,
                         link_ok=st.booleans())
    return dims(n).flatmap(build)


@functools.cache
def plans(n: int | None = None) -> st.SearchStrategy[Plan]:
    @functools.cache
    def build(n: int) -> st.SearchStrategy[Plan]:
        wp = st.one_of(coords(n), st.just((1.0,) * n))  # repeats make zero-length segments
        return st.builds(Plan, stamp=stamps, goal_id=st.sampled_from(["g1", "g2", "dup"]),
                         waypoints=st.lists(wp, min_size=1, max_size=8),
                         length=st.floats(0, 1e6), method=st.just("field"),
                         speed=st.floats(1e-3, 20.0), seq=st.integers(0, 3),
                         reason=st.sampled_from(["goal", "map"]), planning_ms=st.floats(0, 1e3))
    return dims(n).flatmap(build)


@functools.cache
def estimates(n: int | None = None) -> st.SearchStrategy[CurrentEstimate]:
    @functools.cache
    def build(n: int) -> st.SearchStrategy[CurrentEstimate]:
        return st.builds(CurrentEstimate, stamp=stamps, velocity=coords(n, -20.0, 20.0),
                         sigma=coords(n, 0.0, 1e3), samples=st.integers(0, 10**6),
                         valid=st.booleans())
    return dims(n).flatmap(build)


@functools.cache
def events() -> st.SearchStrategy[Event]:
    return st.builds(Event, stamp=stamps, source=st.sampled_from(["planner", "controller", "x"]),
                     kind=st.sampled_from(["goal_reached", "goal_cancelled", "no_path", "warning"]),
                     level=st.sampled_from(["info", "warning"]), message=st.text(max_size=20),
                     goal_id=st.none() | st.sampled_from(["g1", "g2", "dup"]))
