"""Figures in the style of the paper's Figs. 7-12: planned (CBNNP) vs travelled (BNNP) paths.

Imported only by ``python -m sim.paper --plot DIR``; needs the optional extra ``.[plot]`` (matplotlib).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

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
        for i, col in enumerate(cols):
            ax = fig.add_subplot(nrow, ncol, i + 1, projection="3d" if three_d else None)
            obs = np.argwhere(occ)
            cb, bn = runs["CBNNP"][i], runs["BNNP"][i]  # type: ignore[index]
            if three_d:
                ax.scatter(*obs.T, marker="^", color="k", s=30)
                ax.plot(*cb.travelled.T, color="tab:blue", lw=2, label=f"CBNNP {cb.cell}")
                ax.plot(*bn.travelled.T, color="tab:orange", lw=1.5, label=f"BNNP {bn.cell}")
            else:
                ax.imshow(occ.T, origin="lower", cmap="Greys", extent=(-0.5, occ.shape[0] - 0.5, -0.5,
                                                                       occ.shape[1] - 0.5))
                ax.plot(*cb.travelled.T, color="k", lw=2, label=f"CBNNP {cb.cell}")
                ax.plot(*bn.travelled.T, color="tab:orange", lw=1.5, label=f"BNNP {bn.cell}")
                ax.set_aspect("equal")
            ax.set_title(f"{t['header']}: {col}", fontsize=7)
            ax.legend(fontsize=6, loc="upper left")
        fig.suptitle(f"Table {n} runs (cf. paper Fig. {FIGURE[n]})")
        fig.tight_layout()
        path = outdir / f"fig{FIGURE[n]}_table{n}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written
