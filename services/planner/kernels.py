"""Which form of the field's kernels runs: plain Python for small maps, numba's compiled form for large ones.

The kernels (``services.planner._kernels``) are one source in two forms with the same semantics and the same
results: run as written (no numba imported, no compilation, no LLVM in memory; about 100x slower per settled
cell) or compiled by numba (``_jit.compile_module``; a first compile takes seconds, loading numba's on-disk
cache about half a second in a new process, and numba with LLVM takes about 100 MiB).  A field of a map of
more than ``compile_above`` cells uses the compiled form, which is built (and numba imported) on that first
use; a map
of at most that many cells uses the plain form unless a warm-up (:func:`warm_up`, e.g. in a background thread
started at boot by the planner service) has compiled every kernel already.  The threshold, its measurement
and the memory it saves: docs/planner.md, "Cold start and memory".
"""

from __future__ import annotations

import types
from collections.abc import Callable

from services.planner import _kernels

#: Maps of more cells than this run the compiled kernels (``[planner] compile_above``, ``--compile-above``).
DEFAULT_COMPILE_ABOVE = 40_000

#: The plain form: the kernels as written.
PLAIN: types.ModuleType = _kernels

_ready = False  # set once warm_up has run every kernel compiled
#: names of compiled kernels another process is compiling into numba's cache (the planner service's cold
#: start, ``services.planner.service.compile_elsewhere``): meanwhile a field runs the distance search in
#: numpy (services/planner/wave.py) and the climb plain instead of waiting for them
elsewhere: set[str] = set()
#: while set, called by :func:`instead` before it answers: the planner service's wait for its warm-up's look
#: at numba's cache (until that look, :data:`elsewhere` is not yet filled)
verdict: Callable[[], object] | None = None
_K: types.SimpleNamespace | None = None  # the compiled form, once built
_warming = False  # warm_up has started


def check_threshold(value: object) -> int:
    """``compile_above`` as an int >= 0; ``ValueError`` naming what is wrong otherwise."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ValueError(f"compile_above = {value!r}; give a number of cells >= 0 (0: always compiled)")
    return value


def compiled() -> types.SimpleNamespace:
    """The compiled form (numba imported and the dispatchers built on the first call, thread-safely; each
    kernel is compiled, or loaded from numba's cache, on its first call)."""
    global _K
    if _K is None:
        from services.planner._compiled import K

        _K = K
    return _K


def loaded() -> bool:
    """Whether the compiled form has been built (numba is then in memory)."""
    import sys

    return "services.planner._compiled" in sys.modules


def ready() -> bool:
    """Whether :func:`warm_up` has compiled (or loaded) every kernel."""
    return _ready


def status() -> str:
    """``plain`` (numba not loaded), ``compiling`` (loaded, a warm-up under way or another process
    compiling, not every kernel compiled yet) or ``compiled`` (:func:`warm_up` done): the planner's status
    field ``kernels``."""
    if _ready:
        return "compiled"
    return "compiling" if _warming or loaded() or elsewhere else "plain"


def choose(cells: int, compile_above: int | None = None) -> types.ModuleType | types.SimpleNamespace:
    """The kernels a field of ``cells`` cells runs: compiled if it has more than ``compile_above`` cells
    (default :data:`DEFAULT_COMPILE_ABOVE`) or if they are warm already, else plain."""
    limit = DEFAULT_COMPILE_ABOVE if compile_above is None else compile_above
    if _ready or cells > limit:
        return compiled()
    return PLAIN


#: kernels a field runs another way while :data:`elsewhere` has them (the search: services/planner/wave.py)
INSTEAD = ("search", "climb")


def instead(name: str, cells: int, compile_above: int | None = None) -> bool:
    """Whether a field of ``cells`` cells should not call compiled kernel ``name`` now: it would run the
    compiled form (more than ``compile_above`` cells, or the kernels warm), and another process is
    compiling ``name`` (a first call would wait for it).  Needs no numba."""
    if name not in INSTEAD:
        return False
    limit = DEFAULT_COMPILE_ABOVE if compile_above is None else compile_above
    if cells <= limit and not _ready:
        return False  # the plain form anyway
    wait = verdict
    if wait is not None:  # a warm-up is looking at numba's cache
        wait()
    return name in elsewhere


def warm_up() -> None:
    """Compile (or load from numba's cache) every kernel, on tiny 2D fields (the 3D and directed variants
    have the same argument types); from then on every field runs them.  The planner service runs it in a
    background thread at boot when its map is above the threshold."""
    global _ready, _warming
    import numpy as np

    from services.planner.field import NeuralField

    if _ready:
        return
    _warming = True
    occ = np.zeros((5, 5), dtype=bool)
    f = NeuralField(occ, (0, 0), compile_above=0)
    f.path_from((4, 4))  # search, climb: what a goal needs, first
    f.update([(2, 2)], True)  # invalidate, rebuild_frontier
    f.complete()
    f.update([(2, 2)], False)  # decrease (on a complete field)
    t = NeuralField(occ, (0, 0), compile_above=0, cost="time", speed=1.0, current=(0.1, 0.0))
    t.path_from((4, 4))  # search_directed, climb_directed
    field = np.zeros((5, 5, 2))
    field[..., 0] = 0.1
    NeuralField(occ, (0, 0), compile_above=0, cost="time", speed=1.0, current=field)  # along_max
    _ready = True
