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

from sim import plotstyle as ps

FIGURE = {1: 7, 2: 8, 3: 11, 4: 12}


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
        ncol = min(5, len(cols))
        nrow = -(-len(cols) // ncol)
        fig = plt.figure(figsize=(3.2 * ncol, 3.2 * nrow))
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
