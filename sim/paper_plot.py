"""Figures in the style of the paper's Figs. 7-12: planned (CBNNP) vs travelled (BNNP) paths.

Axes are in the paper's coordinates (1..10, i.e. cell index + 1).  Each panel shows the obstacles, the CBNNP
path (the network's optimal path, travelled exactly), the BNNP travelled trajectory and the BNNP chain of
neurons (the cells the network believed the vehicle in).

Imported only by ``python -m sim.paper --plot DIR``; needs the optional extra ``.[plot]`` (matplotlib).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from sim import plotstyle as ps
from sim.currents import direction_vector

FIGURE = {1: 7, 2: 8, 3: 11, 4: 12}


def _panels(n: int, size: float) -> tuple[Figure, int, int]:
    """A figure for ``n`` panels, at most five a row, ``size`` [in] each: (figure, rows, columns)."""
    ncol = min(5, n)
    nrow = -(-n // ncol)
    return plt.figure(figsize=(size * ncol, size * nrow)), nrow, ncol


def write_figures(tables: list[dict[str, object]], outdir: Path) -> list[Path]:
    """One PNG per table (a panel per column); returns the written paths."""
    outdir.mkdir(parents=True, exist_ok=True)
    written = []
    for t in tables:
        n = int(t["table"])  # type: ignore[call-overload]
        occ: np.ndarray = t["occupancy"]  # type: ignore[assignment]
        cols: list[str] = t["columns"]  # type: ignore[assignment]
        runs = t["runs"]
        three_d = occ.ndim == 3
        fig, nrow, ncol = _panels(len(cols), 3.2)
        obs = np.argwhere(occ) + 1
        start = np.array(t["start"]) + 1  # type: ignore[call-overload]
        goal = np.array(t["goal"]) + 1  # type: ignore[call-overload]
        for i, col in enumerate(cols):
            ax = fig.add_subplot(nrow, ncol, i + 1, projection="3d" if three_d else None)
            cb, bn = runs["CBNNP"][i], runs["BNNP"][i]  # type: ignore[index]
            if three_d:
                ax.scatter(*obs.T, marker="^", color="k", s=30)
            else:
                ps.draw_occupancy(ax, occ, offset=1.0)
                ax.set_aspect("equal")
            plan_style = {**ps.PLAN, "color": "tab:blue"} if three_d else ps.PLAN
            ax.plot(*(cb.travelled + 1).T, **plan_style, label=f"CBNNP {cb.cell}")
            ax.plot(*(bn.travelled + 1).T, **ps.TRUE_TRACK, label=f"BNNP {bn.cell}")
            ax.plot(*(bn.planned + 1).T, **ps.NEURONS, label="BNNP neurons")
            ax.plot(*start[:, None], **ps.START)
            ax.plot(*goal[:, None], **ps.GOAL)
            ax.set_title(f"{t['header']}: {col}", fontsize=7)
            ax.legend(fontsize=6, loc="upper left")
        fig.suptitle(f"Table {n} runs (cf. paper Fig. {FIGURE[n]})")
        fig.tight_layout()
        path = outdir / f"fig{FIGURE[n]}_table{n}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written


LOOP_ROWS: dict[str, dict[str, object]] = {
    "CBNNP": {**ps.TRUE_TRACK},
    "BNNP": {"color": "tab:purple", "lw": 1.5},
    "CBNNP-time": {"color": "tab:green", "lw": 1.2, "ls": "--"},
}


def write_loop_figures(tables: list[dict[str, object]], outdir: Path) -> list[Path]:
    """``python -m bench.paper_loop --plot DIR``: one PNG per table, a panel per column, of the closed-loop
    flights: the obstacles, the CBNNP goal's first plan, each row's true track, collisions (red X) and the
    true current (arrows, the same on the whole map). Axes in the paper's coordinates (cell index + 1).
    A table flown on ArduSub SITL (``t["loop"] == "ardusub"``) is written as ``loop_ardusub_fig*.png``."""
    outdir.mkdir(parents=True, exist_ok=True)
    written = []
    for t in tables:
        n = int(t["table"])  # type: ignore[call-overload]
        g = t["geometry"]
        occ: np.ndarray = g.occupancy  # type: ignore[attr-defined]
        shift = 1.0 - np.asarray(g.origin if g.origin is not None else [0.0] * occ.ndim)  # type: ignore
        cols: list[str] = t["columns"]  # type: ignore[assignment]
        flights: dict = t["flights"]  # type: ignore[assignment]
        currents = t["currents"]
        three_d = occ.ndim == 3
        fig, nrow, ncol = _panels(len(cols), 3.4)
        obs = np.argwhere(occ) + 1
        start = np.asarray(g.start) + shift  # type: ignore[attr-defined]
        goal = np.asarray(g.goal) + shift  # type: ignore[attr-defined]
        for i, col in enumerate(cols):
            ax = fig.add_subplot(nrow, ncol, i + 1, projection="3d" if three_d else None)
            if three_d:
                ax.scatter(*obs.T, marker="^", color="k", s=12, alpha=0.5)
            else:
                ps.draw_occupancy(ax, occ, offset=1.0)
                ax.set_aspect("equal")
            first = next((fs[i] for fs in flights.values() if fs[i] is not None and fs[i].plan), None)
            if first is not None:
                plan_style = {**ps.PLAN, "color": "tab:blue"} if three_d else ps.PLAN
                ax.plot(*(np.asarray(first.plan) + shift).T, **plan_style, label="plan")
            for row, fs in flights.items():
                f = fs[i]
                if f is None or not f.track:
                    continue
                ax.plot(*(np.asarray(f.track) + shift).T, **LOOP_ROWS.get(row, {}),
                        label=f"{row} {f.cell.mark}")
                if f.collisions:  # every true sample in contact with an obstacle
                    ax.plot(*(np.asarray(f.collisions) + shift).T, **ps.COLLISION)
            c = currents[i]  # type: ignore[index]
            u = _direction(c.direction_deg, c.elevation_deg, 3 if three_d else 2) * c.speed
            if three_d:
                ax.quiver(5.5, 5.5, 5.5, *(u / max(c.speed, 1e-9) * 3), color=ps.CURRENT["color"])
            else:
                xs, ys = np.meshgrid(np.arange(1.5, occ.shape[0], 2.0), np.arange(1.5, occ.shape[1], 2.0))
                ax.quiver(xs, ys, np.full(xs.shape, u[0]), np.full(ys.shape, u[1]),
                          **{**ps.CURRENT, "scale": max(c.speed, 0.05) / 0.8})
            ax.plot(*start[:, None], **ps.START)
            ax.plot(*goal[:, None], **ps.GOAL)
            ax.set_title(f"{t['header']}: {col}", fontsize=7)
            ax.legend(fontsize=5, loc="upper left")
        on = " on ArduSub SITL" if t.get("loop") == "ardusub" else ""
        fig.suptitle(f"Table {n}, closed loop{on} (cf. Fig. {FIGURE[n]}); arrows: current", fontsize=9)
        fig.tight_layout()
        kind = "loop_ardusub" if t.get("loop") == "ardusub" else "loop"
        path = outdir / f"{kind}_fig{FIGURE[n]}_table{n}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written


def _direction(direction_deg: float, elevation_deg: float, ndim: int) -> np.ndarray:
    """The current's unit vector (sim.currents.direction_vector's convention), in ``ndim`` dimensions."""
    if ndim == 3:
        return direction_vector(3, direction_deg, elevation_deg)
    return direction_vector(2, direction_deg)
