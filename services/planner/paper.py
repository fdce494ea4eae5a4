r"""Method ``paper``: Zhu & Yang's discrete-time bio-inspired neural network step rule, eqs. (1)-(3).

At the vehicle's neuron j, every neighbour i (8 in 2D, 26 in 3D) gets the activity

    (1)  a_i(t+1) = g(a_j(t) + exp(-||i - D||) + I_i)
    (2)  g(x) = -1 if x < 0 else k_g x,            0 < k_g <= 1 (default 0.5)
    (3)  I_i = -1 obstacle, 0 covered (already visited), +1 uncovered

with ||i - D|| the Euclidean distance from neighbour i to the destination D [cells].  The vehicle moves to the
neighbour with the highest activity, which becomes the new a_j.  Ties go to the first neighbour in the offset
table (``grid.OFFSETS``, lexicographic).  The paper is silent on corner cutting; here the ICD's move rule
applies: a move whose corner box holds an obstacle is not a candidate, and an obstacle is never entered.

Because a_j starts at 0 and the chosen neighbour is always free (so its argument is >= a_j >= 0), every a_j is
>= 0 and every free candidate's argument is >= 0; g is then strictly increasing on the candidates, so the
choice is "uncovered before covered, then nearest to D" whatever a_j and k_g are.  k_g only scales a.

The rule is greedy and can be trapped (dead ends, concave obstacles).  Trap handling: a step cap (default: the
number of free cells) and cycle detection -- the walk is deterministic given (cell, covered set) and the
covered set only grows, so arriving at a cell with the covered set unchanged since the last visit is a
cycle.  Either way the result is ``reached=False`` with a reason; a path that is not one is never returned.

This module imports only numpy and the standard library.
"""

from __future__ import annotations

import math
from collections.abc import Collection

import numpy as np

from services.planner.grid import COSTS, OFFSETS, Cell, move_valid
from services.planner.result import PlanResult, no_path


def g(x: float, k_g: float) -> float:
    """Transfer function, eq. (2)."""
    return -1.0 if x < 0.0 else k_g * x


def _is_covered(covered: Collection[Cell] | np.ndarray, cell: Cell) -> bool:
    if isinstance(covered, np.ndarray):
        return bool(covered[cell])
    return cell in covered


def neighbour_activities(
    occ: np.ndarray,
    pos: Cell,
    goal: Cell,
    covered: Collection[Cell] | np.ndarray,
    k_g: float = 0.5,
    a_j: float = 0.0,
) -> list[tuple[Cell, float]]:
    """Eq. (1) for every candidate neighbour of ``pos`` (valid moves only), in offset-table order.

    ``covered`` is a set of visited cells or a bool array shaped like ``occ``.
    """
    out = []
    for o in OFFSETS[occ.ndim]:
        i = tuple(int(p + d) for p, d in zip(pos, o, strict=False))
        if not move_valid(occ, pos, i):
            continue  # outside the map, an obstacle, or a corner-cutting move
        external = 0.0 if _is_covered(covered, i) else 1.0  # eq. (3); obstacles are never candidates
        dist_to_d = math.sqrt(sum((p - q) ** 2 for p, q in zip(i, goal, strict=False)))
        out.append((i, g(a_j + math.exp(-dist_to_d) + external, k_g)))
    return out


def paper_step(
    occ: np.ndarray,
    pos: Cell,
    goal: Cell,
    covered: Collection[Cell] | np.ndarray,
    k_g: float = 0.5,
    a_j: float = 0.0,
) -> Cell | None:
    """The next cell chosen by the network from ``pos`` (highest activity, eqs. (1)-(3)), or None if no
    neighbour can be entered."""
    best: Cell | None = None
    best_a = -math.inf
    for cell, a in neighbour_activities(occ, pos, goal, covered, k_g, a_j):
        if a > best_a:
            best, best_a = cell, a
    return best


def paper_plan(
    occ: np.ndarray, start: Cell, goal: Cell, k_g: float = 0.5, max_steps: int | None = None
) -> PlanResult:
    """Run the step rule from ``start`` until the goal, a trap, a cycle or the step cap (inputs validated by
    the caller: ``occ`` bool, ``start``/``goal`` free cells)."""
    n_free = int(np.count_nonzero(~occ))
    cap = n_free if max_steps is None else max_steps
    covered = np.zeros(occ.shape, dtype=bool)
    covered[start] = True
    n_covered = 1
    last_visit = {start: n_covered}
    path = [start]
    pos, a_j = start, 0.0
    costs = dict(
        zip((tuple(int(v) for v in o) for o in OFFSETS[occ.ndim]), COSTS[occ.ndim].tolist(), strict=False)
    )
    length = 0.0
    for _ in range(cap):
        if pos == goal:
            return PlanResult(
                reached=True,
                path=np.array(path, dtype=np.int64),
                length=length,
                method="paper",
            )
        acts = dict(neighbour_activities(occ, pos, goal, covered, k_g, a_j))
        nxt = paper_step(occ, pos, goal, covered, k_g, a_j)
        if nxt is None:
            return no_path(
                occ.ndim,
                "paper",
                f"paper method trapped at {pos}: no neighbour can be entered",
            )
        a_j = acts[nxt]
        length += costs[tuple(q - p for p, q in zip(pos, nxt, strict=False))]
        pos = nxt
        path.append(pos)
        if not covered[pos]:
            covered[pos] = True
            n_covered += 1
        elif last_visit.get(pos) == n_covered:
            return no_path(
                occ.ndim,
                "paper",
                f"paper method trapped: it cycles through {pos} without covering new cells",
            )
        last_visit[pos] = n_covered
    if pos == goal:
        return PlanResult(
            reached=True,
            path=np.array(path, dtype=np.int64),
            length=length,
            method="paper",
        )
    return no_path(
        occ.ndim,
        "paper",
        f"paper method did not reach the goal within {cap} steps",
    )
