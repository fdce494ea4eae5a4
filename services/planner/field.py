r"""Method ``field``: a distance-propagating neural activity field and its exact equilibrium solver.

The network
-----------
One neuron per grid cell (the paper's Figs. 2-3: 8 / 26 neighbours in the receptive field).  It belongs to the
family of Yang & Meng's shunting model and of Willms & Yang's distance-propagating dynamic system (Willms &
Yang 2006, "An efficient dynamic system for real-time robot-path planning"): activity is injected at the goal,
obstacle neurons stay at rest, and activity spreads to the neighbours attenuated by the connection length.
Synchronous, vectorised over every neuron, with ``d_ij`` the move length (1, sqrt2, sqrt3) [cells] and
``N(i)`` the neighbours j for which the move i -> j is valid (ICD move rule, no corner cutting)::

    x_goal(t)   = E                                                          (external excitation)
    x_i(t)      = 0                                  if i is an obstacle     (at rest)
    x_i(t + 1)  = max(0, max_{j in N(i)} (x_j(t) - d_ij))   otherwise        (lateral propagation)
    x(0)        = 0,   E = sqrt(ndim) * n_free + 1 > any finite path length

Equilibrium: ``x_i = E - D(i)`` for every cell reachable from the goal, with ``D`` the geodesic distance to
the goal under the move rules, and ``x_i = 0`` for unreachable cells and obstacles (induction on the number of
moves of a shortest path; it is reached after at most n_free + 1 sweeps).  The activity is therefore a
navigation function.  **Path rule**: from any free cell i, step to the neighbour j maximising ``x_j - d_ij``
(equivalently minimising ``D_j + d_ij = D_i``); ties go to the first neighbour in the offset table
(``grid.OFFSETS``) within a relative epsilon of 1e-12.  Every step lowers D by at least 1, so the climb
reaches the goal in at most ``D_i + 1`` steps, along a shortest path.

:meth:`NeuralField.iterate_network` runs exactly these sweeps (pure numpy).

The exact solver
----------------
The same update applied to one neuron at a time, in the order in which the neurons reach their equilibrium
value (ordered relaxations, i.e. Dijkstra's algorithm on D = E - x): a settled neuron j never changes again,
and each unsettled neighbour i keeps the tentative value ``min_j (D_j + d_ij)`` over its settled inputs.  The
distances D are the primary float array (not E - D, for precision); ``activity`` exposes ``E - D`` (0 where
unreachable).  The solver is *lazy and goal-directed but exact*: neurons are settled in order of
``D + h(start)`` with the consistent octile heuristic h (3D-octile in 3D), and it stops as soon as the
requested start is settled.  The open set and the per-cell state are kept, so a later start resumes the
search (re-keying the open set with the new heuristic; settled D are exact whatever the heuristic), and a
start that is already settled is answered by the climb alone (O(path length)).  :meth:`NeuralField.complete`
runs the solver to exhaustion: then every reachable neuron is settled and the field is the whole navigation
function.

Incremental updates (:meth:`NeuralField.update`)
------------------------------------------------
* Cells that become obstacles: distances can only grow.  Settled cells whose parent move became invalid (the
  cell itself is now an obstacle, or an obstacle entered the move's corner box) and all their descendants in
  the parent tree are affected; every other settled D is still exact (its parent chain is intact and no
  distance can shrink).  An affected cell with a valid move to a settled cell that gives its D (an
  equal-cost tie) keeps its D and subtree; the others are unsettled (``_kernels.invalidate``; docs/planner.md,
  "Incremental updates").  The open set is rebuilt around them and the search continues lazily.
* Cells that become free: distances can only shrink.  On a complete field, a decrease-propagation Dijkstra is
  seeded from the cells next to each freed cell (the endpoints of every newly valid move).  A partial field
  is reset instead (it is re-solved lazily from the goal on the next query): decreases inside the settled
  region would otherwise have to be chased through a frontier that no longer bounds them.
* A change of the goal cell itself resets the field (if the goal is now an obstacle every query reports
  "goal is an obstacle" until it is freed again).

Directed costs (``cost="time"`` / ``"energy"``)
-----------------------------------------------
``NeuralField(occ, goal, cost="time", speed=V, current=c, cell_size=h)`` solves the same equilibrium with the
directed move costs of :mod:`services.planner.costs` instead of the move length: ``D(i) = min_j cost(i -> j) +
D(j)`` (a move with no positive over-ground speed is not an input), from the goal over reversed edges, in
order of ``D + h`` with h the cheapest cost over the empty grid (``costs.heuristic_planes``: exact for a
uniform current; for a current field the planes of the per-direction bounds ``d / (V + max c.u)``; none for
energy in a field), admissible and consistent, lazy and resumable as above; the climb minimises ``cost(i -> j)
+ D_j``.  The distance field keeps its own kernels untouched.  Map updates on a directed field **reset** it
(re-solved lazily on the next query).  ``distance`` / ``total`` are then in the cost's unit (seconds for
time).  ``neighbours=16`` (2D, directed costs only) adds the moves of type (1, 2) (``grid.OFFSETS16``: allowed
when the four cells their segment crosses are free); the grid is then padded by two cells.

This module imports numpy and the standard library; the kernels live in ``_kernels`` and run plain or
compiled by numba as ``services.planner.kernels`` chooses (by map size, ``compile_above``; numba is imported
only for the compiled form).  It reads no clock: timing is the caller's (``api.plan(clock=...)``).  Solver
buffers can be reused across fields through a :class:`BufferPool` the caller owns.
"""

from __future__ import annotations

import functools
import math
import weakref
from collections.abc import Iterable
from typing import Any

import numpy as np

from services.planner import _kernels, kernels, wave
from services.planner import costs as C
from services.planner.grid import (
    BOX_BITS,
    COSTS,
    NEED16,
    OFFSETS,
    OFFSETS16,
    Cell,
    as_cell,
    as_index,
    as_occupancy,
)
from services.planner.result import PlanningError, PlanResult, no_path

#: Relative tie tolerance of the climb (path rule).
TIE_EPS = 1e-12
#: Below this D [cells] a blocked cell's equal-cost move may tie within TIE_EPS, above it only exactly
#: (the bound up to which that keeps D exact: ``_kernels.invalidate``), by number of dimensions.
TIE_CAP = {2: 5e4, 3: 500.0}
#: sqrt(q) for the squared move lengths q of every neighbourhood (a climb's length counts its moves)
_ROOTS = tuple(math.sqrt(q) for q in range(6))

_STATE_DTYPES = (
    ("dist", np.float64),
    ("closed", np.uint8),
    ("parent", np.int8),
    ("hkey", np.float64),
    ("hg", np.float64),
    ("hnode", np.int32),
    ("hpos", np.int32),
    ("nxt", np.int32),
)


def _offc(table: np.ndarray) -> np.ndarray:
    """The move table as (dx, dy, dz) rows (dz = 0 in 2D): the kernels' heuristic offsets."""
    offc = np.zeros((len(table), 3), dtype=np.int64)
    offc[:, : table.shape[1]] = table
    return offc


#: The 2D valid-move table of the search kernel (every free-neighbour mask), and a stand-in in 3D.
_VALID8 = _kernels.valid_table(BOX_BITS[2])
_NO_TABLE = np.zeros(1, dtype=np.int64)


class BufferPool:
    """Per-cell solver buffers of fields that no longer exist, by cell count, for reuse by new fields.

    A new field on a map of the same size then reuses them instead of faulting in fresh pages.  The caller
    owns the pool and passes it to every :class:`NeuralField` that may use it (``NeuralField(..., pool=p)``);
    a field gives its buffers back when it is garbage-collected.  Only internal state goes here -- nothing a
    field hands out is a view of these arrays.  Not thread-safe: one owner (e.g. one ``MissionPlanner``).
    """

    def __init__(self, max_sizes: int = 2) -> None:
        self.max_sizes = max_sizes
        self._spare: dict[int, dict[str, np.ndarray]] = {}

    def take(self, n: int) -> dict[str, np.ndarray]:
        """A set of buffers for ``n`` padded cells: a kept one, or newly allocated."""
        bufs = self._spare.pop(n, None)
        return bufs if bufs is not None else _new_state(n)

    def give_back(self, n: int, bufs: dict[str, np.ndarray]) -> None:
        """Keep ``bufs`` for the next field of ``n`` cells (at most ``max_sizes`` sizes are kept)."""
        if n not in self._spare and len(self._spare) >= self.max_sizes:
            self._spare.pop(next(iter(self._spare)))
        if self.max_sizes > 0:
            self._spare[n] = bufs

    def clear(self) -> None:
        """Free every kept buffer; the next field allocates fresh ones."""
        self._spare.clear()


def _new_state(n: int) -> dict[str, np.ndarray]:
    bufs = {name: np.empty(n, dtype=dt) for name, dt in _STATE_DTYPES}
    bufs["hkeyi"] = bufs["hkey"].view(np.int64)  # the search's radix heap reads the keys' bit patterns
    return bufs


@functools.lru_cache(maxsize=8)
def _geometry(shape: tuple[int, ...], pad: int) -> tuple[Any, ...]:
    """Read-only constants of a padded grid (a memo: a plan's set-up on a small map is mostly this):
    padded shape (tuple and array), strides, flat move offsets, (dx, dy, dz) move rows, move costs and the
    inner slices.  pad 1: the 8 / 26 moves, pad 2: the 16 of 2D."""
    ndim = len(shape)
    table = OFFSETS[ndim] if pad == 1 else OFFSETS16
    pshape = tuple(s + 2 * pad for s in shape)
    strides = [1] * ndim
    for k in range(ndim - 2, -1, -1):
        strides[k] = strides[k + 1] * pshape[k + 1]
    off = table @ np.array(strides, dtype=np.int64)
    cost = COSTS[ndim] if pad == 1 else np.sqrt((table * table).sum(axis=1)).astype(float)
    inner = tuple(slice(pad, pad + s) for s in shape)
    return pshape, np.array(pshape, dtype=np.int64), tuple(strides), off, _offc(table), cost, inner


def _move_model(ndim: int, neighbours: int | None, cost: str) -> tuple[np.ndarray, np.ndarray, int]:
    """(offset table, corner/crossing rule bits, padding) of the neighbourhood: 8 (2D) / 26 (3D), or 16 in
    2D for a directed cost (the moves of type (1, 2) as well; padding 2)."""
    default = 8 if ndim == 2 else 26
    if neighbours is None or neighbours == default:
        return OFFSETS[ndim], BOX_BITS[ndim], 1
    if ndim == 2 and neighbours == 16 and not isinstance(neighbours, bool):
        if cost == "distance":
            raise PlanningError("neighbours=16 needs cost 'time' or 'energy'; the distance field has 8")
        return OFFSETS16, NEED16, 2
    raise PlanningError(f"neighbours={neighbours!r}; use {default}" + (" or 16" if ndim == 2 else "")
                        + f" for a {ndim}D map")


class NeuralField:
    """The activity field of one goal on one map; answers ``path_from(start)`` for any start cell."""

    def __init__(self, occupancy: object, goal: object, *, pool: BufferPool | None = None,
                 cost: str = "distance", speed: object = None, current: object = None,
                 cell_size: object = 1.0, neighbours: int | None = None,
                 compile_above: int | None = None) -> None:
        occ = as_occupancy(occupancy)
        try:
            self._compile_above = None if compile_above is None else kernels.check_threshold(compile_above)
        except ValueError as exc:
            raise PlanningError(str(exc)) from None
        self._goal: Cell = as_cell(goal, occ, "goal")
        self._costname = C.check_kind(cost)
        table, need, pad = _move_model(occ.ndim, neighbours, cost)
        self._model: C.CostModel | None = None
        if cost != "distance":
            self._model = C.cost_model(cost, tuple(int(s) for s in occ.shape), speed=speed, current=current,
                                       cell_size=cell_size)
        self._ndim = occ.ndim
        self._shape = tuple(int(s) for s in occ.shape)
        self._pad = pad
        pshape, self._pshape, self._strides, self._off, self._offc, self._cost, self._inner = \
            _geometry(self._shape, pad)
        self._pshape_t = pshape
        self._table = table
        self._need = need
        self._vtab = _VALID8 if len(self._off) == 8 else _NO_TABLE
        self._cells = math.prod(self._shape)
        pocc = np.ones(pshape, dtype=np.uint8)
        pocc[self._inner] = occ
        self._pocc = pocc
        self._occ_flat = pocc.reshape(-1)
        n = self._occ_flat.shape[0]
        if pool is None:
            bufs = _new_state(n)
        else:
            bufs = pool.take(n)
            weakref.finalize(self, pool.give_back, n, bufs)
        self._dist = bufs["dist"]
        self._closed = bufs["closed"]
        self._parent = bufs["parent"]
        self._hkey = bufs["hkey"]
        self._hg = bufs["hg"]
        self._hnode = bufs["hnode"]
        self._hpos = bufs["hpos"]
        self._hkeyi = bufs["hkeyi"]
        self._nxt = bufs["nxt"]
        self._hsize = np.zeros(1, dtype=np.int64)
        self._counter = np.zeros(1, dtype=np.int64)
        #: The arguments every solver kernel starts with (arrays updated in place, never rebound).
        self._state = (
            self._occ_flat, self._off, self._cost, self._need, self._dist, self._closed, self._parent,
            self._hkey, self._hg, self._hnode, self._hpos, self._hsize,
        )
        self._complete = False
        self._directed: tuple[object, ...] = ()
        if self._model is not None:
            unit, step = C.move_tables(self._model, table)
            pcur = C.padded_current(self._model, pad)
            self._directed = (pcur, unit, step, self._model.speed, self._model.mode)
            along = None
            if not self._model.uniform and self._model.kind == "time" and self.compiled:
                # the compiled pass over the padded current (its zero rows only loosen the bound)
                along = np.empty(len(table))
                self._run("along_max", pcur, unit, along)
            self._planes = C.heuristic_planes(self._model, table, along)
            # per-direction lower bounds of a move's cost (a move that cannot improve is not evaluated)
            w = C.move_costs(self._model, table, along)
            self._wlow = np.where(np.isnan(w), 0.0, np.maximum(w, 0.0)) * (1.0 - 1e-9)
        self.reset()

    # -- state -------------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget every settled neuron: only the goal's excitation remains (x(0) = 0, x_goal = E)."""
        self._dist.fill(np.inf)
        self._closed.fill(0)
        self._parent.fill(-1)
        self._hpos.fill(-1)
        self._hsize[0] = 0
        self._complete = False
        g = self._flat(self._goal)
        if self._occ_flat[g] == 0:
            self._dist[g] = 0.0
            self._hkey[0] = 0.0
            self._hg[0] = 0.0
            self._hnode[0] = g
            self._hpos[g] = 0
            self._hsize[0] = 1

    def _flat(self, cell: Cell) -> int:
        return sum((c + self._pad) * s for c, s in zip(cell, self._strides, strict=True))

    def _unflat(self, flat: np.ndarray) -> np.ndarray:
        out = np.empty((len(flat), self._ndim), dtype=np.int64)
        rest = np.asarray(flat, dtype=np.int64)
        for k in range(self._ndim - 1, 0, -1):
            rest, out[:, k] = np.divmod(rest, self._pshape_t[k])
        out[:, 0] = rest
        out -= self._pad
        return out

    @property
    def goal(self) -> Cell:
        return self._goal

    @property
    def cost(self) -> str:
        """The planning cost: ``distance``, ``time`` or ``energy`` (services/planner/costs.py)."""
        return self._costname

    @property
    def cost_model(self) -> C.CostModel | None:
        """The validated current model of a directed field (None for ``distance``)."""
        return self._model

    @property
    def occupancy(self) -> np.ndarray:
        """The current map (read-only view, True = obstacle)."""
        view = self._pocc[self._inner].view(bool)
        view.setflags(write=False)
        return view

    @property
    def energy(self) -> float:
        """E, the goal's excitation: larger than any finite path length [cells] (a directed field: larger
        than its largest finite cost-to-goal, after completing it)."""
        if self._model is not None:
            d = self.distances
            fin = d[np.isfinite(d)]
            return float(fin.max()) + 1.0 if fin.size else 1.0
        n_free = int(np.count_nonzero(self._pocc[self._inner] == 0))
        return math.sqrt(self._ndim) * n_free + 1.0

    @property
    def is_complete(self) -> bool:
        return self._complete

    @property
    def expanded(self) -> int:
        """Neurons settled so far by the solver (cumulative, for diagnostics)."""
        return int(self._counter[0])

    @property
    def distances(self) -> np.ndarray:
        """D for every cell of the completed field [cells] (inf where unreachable or obstacle)."""
        self.complete()
        return self._dist.reshape(self._pshape_t)[self._inner].copy()

    @property
    def activity(self) -> np.ndarray:
        """Equilibrium activity x = E - D of the completed field (0 where unreachable or obstacle)."""
        d = self.distances
        return np.where(np.isfinite(d), self.energy - d, 0.0)

    # -- solver ------------------------------------------------------------------------------------------
    @property
    def compiled(self) -> bool:
        """Whether this field's next kernel call runs numba's compiled form (services/planner/kernels.py)."""
        return kernels.choose(self._cells, self._compile_above) is not kernels.PLAIN

    def _run(self, name: str, *args: object) -> Any:
        """Kernel ``name`` in the form :func:`kernels.choose` picks (plain while another process compiles
        it, :func:`kernels.instead`); the plain form gets memoryviews."""
        if kernels.instead(name, self._cells, self._compile_above):
            k: Any = kernels.PLAIN
        else:
            k = kernels.choose(self._cells, self._compile_above)
        if k is kernels.PLAIN:
            args = tuple(memoryview(a) if isinstance(a, np.ndarray) else a  # type: ignore[arg-type]
                         for a in args)
        return getattr(k, name)(*args)

    def _search(self, target: int) -> bool:
        if self._complete:
            return bool(self._closed[target]) if target >= 0 else True
        if target >= 0 and self._closed[target]:  # settled already: D is exact, the open set stays as it is
            return True
        if self._model is not None:
            st = self._state
            ok = self._run(
                "search_directed", st[0], st[1], st[3], *st[4:8], self._hkeyi, *st[8:], self._pshape,
                self._offc, target, self._counter, *self._directed, self._planes, self._wlow, self._nxt,
            )
        elif kernels.instead("search", self._cells, self._compile_above):
            # numba's search is being compiled by another process: the numpy bucketed Dijkstra meanwhile
            ok = wave.search(self._occ_flat, self._off, self._cost, self._need, self._dist, self._closed,
                             self._parent, self._hkey, self._hg, self._hnode, self._hpos, self._hsize,
                             self._counter, target)
        else:
            st = self._state
            ok = self._run("search", *st[:8], self._hkeyi, *st[8:], self._pshape, self._offc, target,
                           self._counter, self._vtab, self._nxt)
        if self._hsize[0] == 0:
            self._complete = True
        return bool(ok)

    def complete(self) -> None:
        """Run the solver to exhaustion: every reachable neuron settled (the whole navigation function)."""
        if not self._complete:
            self._search(-1)
            self._complete = True

    def distance(self, cell: object) -> float:
        """D(cell): shortest path length from ``cell`` to the goal [cells]; math.inf if unreachable."""
        c = self._cell(cell, "cell")
        if self._occ_flat[self._flat(c)]:
            return math.inf
        f = self._flat(c)
        return float(self._dist[f]) if self._search(f) else math.inf

    def _cell(self, value: object, name: str) -> Cell:
        """Validate a cell index against the map's shape (not its occupancy)."""
        return as_index(value, self._shape, name)

    def path_from(self, start: object) -> PlanResult:
        """Shortest path from ``start`` to the goal by climbing the activity (see the path rule above)."""
        s = self._cell(start, "start")
        if self._pocc[self._inner][s]:
            raise PlanningError(f"start {s} is inside an obstacle; choose a free cell")
        g = self._flat(self._goal)
        if self._occ_flat[g]:
            return no_path(self._ndim, "field", f"goal {self._goal} is an obstacle in the current map",
                           cost=self._costname)
        sf = self._flat(s)
        before = self.expanded
        if not self._search(sf):
            why = "they are not connected" if self._model is None else \
                "they are not connected by moves with a positive over-ground speed in this current"
            return no_path(self._ndim, "field", f"no path from {s} to {self._goal}: {why}",
                           cost=self._costname)
        if self._model is not None:
            return self._climb_directed(s, sf, before)
        cap = int(self._dist[sf]) + 3
        out = np.empty(cap, dtype=np.int64)
        k = self._run("climb", self._occ_flat, self._off, self._cost, self._need, self._dist, sf, TIE_EPS,
                      out)
        return self._climbed(s, out, k, before)

    def _climb_directed(self, s: Cell, sf: int, before: int) -> PlanResult:
        out = np.empty(int(np.count_nonzero(self._occ_flat == 0)) + 2, dtype=np.int64)
        k = self._run("climb_directed", self._occ_flat, self._off, self._need, self._dist, sf, TIE_EPS, out,
                      *self._directed)
        return self._climbed(s, out, k, before, total=float(self._dist[sf]))

    def _climbed(self, s: Cell, out: np.ndarray, k: int, before: int, total: float = math.nan) -> PlanResult:
        """The result of a climb that wrote ``k`` flat cells to ``out`` (``k <= 0``: it got stuck)."""
        if k <= 0:  # cannot happen for a settled start; never return a non-path
            raise RuntimeError(f"{self._costname} climb from {s} stopped after {-k} cells")
        path = self._unflat(out[:k])
        steps = path[1:] - path[:-1]
        # every step is a move of squared length 1, 2, 3 (or 5: the 16 moves): count them
        counts = np.bincount((steps * steps).sum(axis=1), minlength=6).tolist()
        length = math.fsum(n * _ROOTS[q] for q, n in enumerate(counts) if n)
        return PlanResult(reached=True, path=path, length=length, method="field",
                          expanded=self.expanded - before, cost=self._costname, total=total)

    # -- map changes -------------------------------------------------------------------------------------
    def update(self, cells: Iterable[object], blocked: bool | Iterable[bool]) -> None:
        """Apply map changes: ``cells`` (cell indices) get occupancy ``blocked`` (one bool for all, or one
        each); then repair the field incrementally (see the module docstring)."""
        cell_list = [self._cell(c, "changed cell") for c in cells]
        if isinstance(blocked, (bool, np.bool_)):
            flags = [bool(blocked)] * len(cell_list)
        else:
            flags = [bool(b) for b in blocked]
            if len(flags) != len(cell_list):
                raise PlanningError(f"update got {len(cell_list)} cells but {len(flags)} occupancy values")
        newly_blocked: list[int] = []
        newly_freed: list[int] = []
        for c, b in zip(cell_list, flags, strict=False):
            f = self._flat(c)
            if bool(self._occ_flat[f]) != b:
                self._occ_flat[f] = 1 if b else 0
                (newly_blocked if b else newly_freed).append(f)
        if not newly_blocked and not newly_freed:
            return
        g = self._flat(self._goal)
        if self._model is not None or g in newly_blocked or g in newly_freed \
                or (newly_freed and not self._complete):
            self.reset()
            return
        if newly_blocked:
            roots = self._around(newly_blocked)
            queue = np.empty(self._dist.shape[0], dtype=np.int64)
            qn = self._run(
                "invalidate", self._occ_flat, self._off, self._cost, self._need, self._dist, self._closed,
                self._parent, roots, queue, TIE_EPS, TIE_CAP[self._ndim],
            )
            self._run("rebuild_frontier", *self._state, queue, qn)
            if self._closed[g] == 0:  # a fresh field: only the goal's excitation is open
                self._dist[g] = 0.0
                n = int(self._hsize[0])
                if self._hpos[g] < 0:
                    self._hnode[n] = g
                    self._hpos[g] = n
                    self._hsize[0] = n + 1
            self._complete = self._hsize[0] == 0
        if newly_freed:
            self.complete()
            self._run("decrease", *self._state, self._around(newly_freed), self._counter)

    def _around(self, flats: list[int]) -> np.ndarray:
        """The changed cells and their neighbours (every endpoint of a move whose corner box they touch)."""
        base = np.asarray(flats, dtype=np.int64)
        allc = np.concatenate([base] + [base + o for o in self._off])
        allc = np.unique(allc)
        return allc[(allc >= 0) & (allc < self._dist.shape[0])]

    # -- the network itself ------------------------------------------------------------------------------
    def iterate_network(self, max_iters: int | None = None) -> tuple[np.ndarray, int]:
        """Run the network's synchronous dynamics from x(0) = 0 until it is stationary (pure numpy).

        Returns ``(x, sweeps)``.  Bounded by ``n_free + 1`` sweeps (the number of cells of the longest
        shortest path bounds the propagation); meant for small maps -- the solver gives the same equilibrium.
        """
        from services.planner.grid import valid_move_masks

        if self._model is not None:
            raise PlanningError("iterate_network runs the distance network; a directed field has no sweeps")
        occ = self._pocc[self._inner].astype(bool)
        n_free = int(np.count_nonzero(~occ))
        cap = n_free + 1 if max_iters is None else min(int(max_iters), n_free + 1)
        e = self.energy
        valid = valid_move_masks(occ)
        x = np.zeros(self._shape, dtype=np.float64)
        goal_free = not occ[self._goal]
        if goal_free:
            x[self._goal] = e
        xp = np.zeros(tuple(s + 2 for s in self._shape), dtype=np.float64)
        sweeps = 0
        for sweeps in range(1, cap + 1):  # noqa: B007 - the count is returned
            xp[self._inner] = x
            new = np.zeros_like(x)
            for m, (o, d) in enumerate(zip(OFFSETS[self._ndim], self._cost, strict=False)):
                nb = xp[tuple(slice(1 + k, 1 + k + s) for k, s in zip(o, self._shape, strict=False))]
                np.maximum(new, np.where(valid[m], nb - d, 0.0), out=new)
            new[occ] = 0.0
            if goal_free:
                new[self._goal] = e
            if np.array_equal(new, x):
                break
            x = new
        return x, sweeps


def climb_activity(occupancy: object, activity: np.ndarray, start: object, goal: object) -> np.ndarray:
    """The path rule applied to any activity landscape (pure numpy; e.g. the network's own equilibrium).

    From ``start`` step to the valid neighbour j maximising ``x_j - d_ij`` (ties: first in offset order within
    ``TIE_EPS``) until the goal; raises ``PlanningError`` if the landscape has no uphill neighbour.
    """
    from services.planner.grid import neighbours

    occ = as_occupancy(occupancy)
    s = as_cell(start, occ, "start")
    g = as_cell(goal, occ, "goal")
    e = float(activity[g])
    dist = np.where(activity > 0, e - activity, np.inf)
    path = [s]
    c = s
    for _ in range(int(np.count_nonzero(~occ)) + 1):
        if c == g:
            return np.array(path, dtype=np.int64)
        nbs = [(nb, float(dist[nb]) + d) for nb, d in neighbours(occ, c) if math.isfinite(dist[nb])]
        if not nbs:
            break
        best = min(v for _, v in nbs)
        tol = best + TIE_EPS * max(1.0, float(dist[c]))
        c = next(nb for nb, v in nbs if v <= tol and dist[nb] < dist[c])
        path.append(c)
    raise PlanningError(f"activity landscape has no uphill path from {s} to {g}")
